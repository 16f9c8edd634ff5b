"""A recording file written by Python from a pipe that Rerun's file writer fills.

Rerun's own file writer, once a write fails (a full disk, a file system gone), blocks
forever in the next flush or disconnect of its stream, and in the stream's destructor
(measured with rerun 0.41 on a 64 kB tmpfs: 5 of 8 disconnects hung). So Rerun writes to a
named pipe instead, which never fills a disk, and a Python thread copies the bytes to the
file: a failed write is an ``OSError`` here, after which the thread goes on reading and
dropping the bytes, so Rerun never waits on it. The bytes reach the file as Rerun flushes
them, so a process killed mid-run leaves what it had flushed.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import threading
from pathlib import Path

__all__ = [
    "CHUNK_BYTES",
    "FilePump",
    "pipes_available",
]

#: bytes read from the pipe at a time
CHUNK_BYTES = 1 << 16


def pipes_available() -> bool:
    """Named pipes exist on this platform (POSIX); elsewhere Rerun writes the file."""
    return hasattr(os, "mkfifo")


class FilePump:
    """Copies what Rerun writes into ``pipe`` to ``path``, in a daemon thread.

    Parameters
    ----------
    path
        the file to write (created or truncated).

    Raises
    ------
    OSError
        the file cannot be opened.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        #: the first write error (a full disk, ...), or None
        self.error: OSError | None = None
        self.bytes_written = 0
        self._file = open(path, "wb")  # closed by the thread
        self._folder = Path(tempfile.mkdtemp(prefix="qcar-mj-pipe-"))
        self.pipe = self._folder / "recording.rrd"
        os.mkfifo(self.pipe, 0o600)
        self._thread = threading.Thread(target=self._copy, name="qcar-mj-rrd-file", daemon=True)
        self._thread.start()

    def _copy(self) -> None:
        try:
            with open(self.pipe, "rb", buffering=0) as source:
                while chunk := source.read(CHUNK_BYTES):
                    if self.error is not None:
                        continue  # keep reading: Rerun must never wait on a full disk
                    try:
                        self._file.write(chunk)
                        self._file.flush()
                        self.bytes_written += len(chunk)
                    except OSError as exc:
                        self.error = exc
        finally:
            try:
                self._file.close()
            except OSError as exc:
                self.error = self.error or exc

    def join(self, timeout_s: float) -> bool:
        """Wait for the end of the pipe (Rerun disconnected) and the file to be closed;
        False if that took longer than ``timeout_s``."""
        self._thread.join(timeout_s)
        done = not self._thread.is_alive()
        if done:
            with contextlib.suppress(OSError):
                shutil.rmtree(self._folder)
        return done
