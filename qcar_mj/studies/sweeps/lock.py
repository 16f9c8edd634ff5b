"""One sweep at a time in a results folder: ``DIR/sweep.lock``.

A sweep holds an exclusive ``flock`` on ``DIR/sweep.lock`` while it runs, and the file
says which sweep holds it (its name, hash and process id, JSON). A second sweep into the
same folder that finds the lock held reads who holds it: a *different* sweep (another
name or another hash: another plan) is refused naming the first, before it writes
anything; the *same* sweep (same hash) goes on beside it, as two identical sweeps always
could (both compute the same rows; each writes whole tables, and the rows one of them
did not see are run again by the next resume). The lock is the kernel's: it is released
when the holder exits, however it exits (SIGKILL included), so a stale file never blocks
a folder; the file itself stays (it is a few bytes). Without ``fcntl`` (not POSIX) no
lock is taken.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from pathlib import Path

from qcar_mj.errors import InputError, OutputError

__all__ = ["LOCK", "folder_lock"]

#: The lock file's name in the sweep's folder.
LOCK = "sweep.lock"


def _holder(path: Path) -> dict:
    """What the lock file says about its holder (empty if it says nothing readable)."""
    try:
        with open(path, "rb") as handle:
            text = handle.read(4096)
        holder = json.loads(text)
    except (OSError, ValueError):
        return {}
    return holder if isinstance(holder, dict) else {}


@contextlib.contextmanager
def folder_lock(folder: Path, name: str, digest: str) -> Iterator[None]:
    """Hold ``folder/sweep.lock`` for the sweep ``name`` (hash ``digest``) while the
    block runs.

    Raises
    ------
    InputError
        a different sweep holds the folder; the message names it and its process.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    path = folder / LOCK
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
    except OSError as exc:
        raise OutputError(f"lock file {str(path)!r} not made: {exc.strerror or exc}") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(path)
            if holder.get("sweep_hash") == digest and holder.get("sweep") == name:
                yield  # the same sweep, run twice at once: both may go on
                return
            raise InputError(f"--out {str(folder)!r} is in use by sweep {holder.get('sweep')!r} "
                             f"(process {holder.get('pid')}, hash {holder.get('sweep_hash')}); "
                             "wait for it to finish or choose another --out") from None  # fmt: skip
        text = json.dumps({"sweep": name, "sweep_hash": digest, "pid": os.getpid()}).encode()
        with contextlib.suppress(OSError):  # who holds it is for messages (a full disk: none)
            os.ftruncate(fd, 0)
            os.pwrite(fd, text, 0)
        yield
    finally:
        os.close(fd)  # releases the lock
