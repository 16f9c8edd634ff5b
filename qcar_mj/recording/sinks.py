"""Where a recording goes: a ``.rrd`` file and/or a live viewer, from opening to the end.

The file is written under a temporary name (`qcar_mj.outputs.temporary_path`) and
renamed over the target at `RecordingSinks.close`, so a reader never sees half a file
under the target's name. Where named pipes exist Rerun writes into the pipe of a
`qcar_mj.recording.file_pump.FilePump` (Rerun's own writer hangs after a failed write);
elsewhere Rerun writes the file itself. A live viewer (``spawn=True``) is started by
`qcar_mj.recording.viewer.spawn_viewer` and fed over gRPC.

A viewer that could open no window (no display: `qcar_mj.recording.viewer.no_display`)
is not started: a `QcarWarning` says so and the run goes on with the file only, or
with no sink at all (the data then goes to the null device, not into memory).
Every flush has a timeout: `LIVE_FLUSH_TIMEOUT_S` with a live viewer, which, once it
stops answering, is warned about once (a `QcarWarning`) and no longer waited for;
`FILE_FLUSH_TIMEOUT_S` for the file. A file that cannot be written (a full disk, a file
system gone, a flush that timed out) sets `RecordingSinks.failure`: the recording then
stops sending, the run goes on, the partial temporary file is removed at the close, and
the owner reports the failure (`qcar_mj.recording.stream.Recording.close` raises
`OutputError`). A process killed hard (SIGKILL, power loss) keeps the data flushed so
far under the temporary name, without an RRD footer: the viewer opens it, and ``rerun
rrd verify --check-footers false`` accepts it.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import warnings
from pathlib import Path
from typing import Any

import rerun as rr

from qcar_mj.errors import OutputError, QcarWarning
from qcar_mj.outputs import temporary_path
from qcar_mj.recording import viewer
from qcar_mj.recording.file_pump import FilePump, pipes_available

__all__ = [
    "FILE_FLUSH_TIMEOUT_S",
    "FULL_DISK_BYTES",
    "LIVE_FLUSH_TIMEOUT_S",
    "RecordingSinks",
]

#: Longest wait for a live viewer to take the data at a flush (s).
LIVE_FLUSH_TIMEOUT_S = 1.0
#: Longest wait for the file writer at a flush (s): a local disk takes milliseconds.
FILE_FLUSH_TIMEOUT_S = 10.0
#: Less free space than this (bytes) after a failed write is reported as a full disk.
FULL_DISK_BYTES = 1 << 20


class RecordingSinks:
    """The file and the live viewer that one `rerun.RecordingStream` writes to.

    Parameters
    ----------
    stream
        the recording stream (never Rerun's global one).
    path
        the ``.rrd`` file to write (its folder is created), or None.
    spawn
        start a live viewer and stream to it as well.
    default_blueprint
        the layout the sinks start with.

    Raises
    ------
    ViewerError
        ``spawn=True`` and the viewer cannot be started.
    OutputError
        the file cannot be opened.
    """

    def __init__(
        self,
        stream: rr.RecordingStream,
        path: Path | None,
        *,
        spawn: bool,
        default_blueprint: Any,
    ) -> None:
        self.stream = stream
        self.path = path
        self.live = spawn
        self._live_lost = False
        #: why the file could not be written (disk full, ...), or None: nothing more is
        #: then sent, and the partial file is removed at `close`
        self.failure: str | None = None
        self._writing: Path | None = None
        #: the thread that writes the file from Rerun's pipe (`file_pump`: Rerun's own
        #: writer hangs after a failed write), or None where there are no named pipes
        self._pump: FilePump | None = None
        sinks = []
        if spawn:
            reason = viewer.no_display() if viewer.viewer_executable() is not None else None
            if reason is None:
                viewer.spawn_viewer(stream)  # a viewer not installed: ViewerError
                sinks.append(rr.GrpcSink())
            else:
                self.live = False
                _no_live_view(f"no Rerun viewer could be reached ({reason})")
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            # written under a temporary name, renamed at `close` (`qcar_mj.outputs`)
            self._writing = temporary_path(path)
            if pipes_available():
                try:
                    self._pump = FilePump(self._writing)
                except OSError as exc:
                    raise OutputError(
                        f"recording {path} not written: {exc.strerror or exc}"
                    ) from None
                sinks.append(rr.FileSink(self._pump.pipe))
            else:
                sinks.append(rr.FileSink(self._writing))
        if not sinks:  # no viewer and no file: the data goes nowhere (not into memory)
            sinks.append(rr.FileSink(os.devnull))
        stream.set_sinks(*sinks, default_blueprint=default_blueprint)

    def flush(self) -> None:
        """Flush every sink, never for longer than a timeout.

        A live viewer that stops answering is warned about once and no longer waited for
        (the file, if any, keeps being written). A file that cannot be written (its
        writer stopped: disk full, file system gone; or a flush that timed out) sets
        `failure`: nothing more is sent, and the run goes on.
        """
        self._check_pump()
        if self.failure is not None or (self.live and self._live_lost):
            return
        timeout_s = LIVE_FLUSH_TIMEOUT_S if self.live else FILE_FLUSH_TIMEOUT_S
        try:
            self.stream.flush(timeout_sec=timeout_s)
        except RuntimeError as exc:
            if self.live and "File-writer" not in str(exc):
                self._live_lost = True
                _no_live_view(f"the Rerun viewer stopped receiving data ({exc})")
            else:
                self._writing_failed(str(exc))

    def close(self) -> None:
        """Disconnect, wait for the file's writer, and rename the complete file over the
        target (or remove what a failed write left). Sets `failure` if that fails."""
        self.stream.disconnect()
        self._join_pump()
        self._finish_file()

    def _join_pump(self) -> None:
        """Wait for the file's writer thread to write the end of the stream."""
        if self._pump is None:
            return
        if not self._pump.join(FILE_FLUSH_TIMEOUT_S) and self.failure is None:
            self._writing_failed(f"the file was not finished within {FILE_FLUSH_TIMEOUT_S} s")
        self._check_pump()

    def _check_pump(self) -> None:
        if self._pump is not None and self._pump.error is not None and self.failure is None:
            self._writing_failed(self._pump.error.strerror or str(self._pump.error))

    def _finish_file(self) -> None:
        """Rename the complete file over the target, or remove what a failed write left."""
        if self._writing is None:
            return
        if self.failure is not None:
            with contextlib.suppress(OSError):
                self._writing.unlink()
            return
        try:
            os.replace(self._writing, self.path)
        except OSError as exc:
            self.failure = f"recording {self.path} not written: {exc.strerror or exc}"

    def _writing_failed(self, error: str) -> None:
        reason = error
        if self.path is not None:
            with contextlib.suppress(OSError):
                if shutil.disk_usage(self.path.parent).free < FULL_DISK_BYTES:
                    reason = "no space left on the device"
        self.failure = f"recording {self.path} not written: {reason}"


def _no_live_view(reason: str) -> None:
    """Warn once (a `QcarWarning`: one line of the command line's) that the live view is
    gone and the run goes on."""
    warnings.warn(
        f"{reason}: the run goes on without the live view and its results are kept",
        QcarWarning,
        stacklevel=3,
    )
