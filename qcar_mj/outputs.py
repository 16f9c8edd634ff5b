"""Writing output files so that no reader ever sees half of one.

`check_output` is called on every output path before any work starts: the name is
valid (its suffix, its length), its folder exists and a file can be created in it.
`atomic_output` then writes a file under a temporary name in the same folder, unique to
the process, and renames it over the target only when it is complete (``os.replace`` is
atomic on one file system). A write that fails removes the temporary file and raises
`OutputError`, one line naming the file and the reason. Two processes writing the same
output therefore never interleave: each writes its own temporary files, and the last to
finish a file wins, whole.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

from qcar_mj.errors import InputError, OutputError
from qcar_mj.inputs.files import shown

__all__ = [
    "MAX_NAME_BYTES",
    "TEMPORARY_PREFIX",
    "atomic_output",
    "check_folder",
    "check_output",
    "temporary_path",
    "write_text",
]

#: Longest file name (bytes) accepted: the limit of ext4, xfs, btrfs, tmpfs.
MAX_NAME_BYTES = 255
#: What temporary names start with (so that a folder listing shows what they are).
TEMPORARY_PREFIX = ".qcar-mj-partial-"


def check_output(path: str | os.PathLike[str], what: str, suffix: str) -> Path:
    """``path`` checked as an output: its suffix, name length and a writable folder.

    Raises
    ------
    InputError
        naming ``what`` and the path.
    """
    path = Path(path)
    if path.suffix != suffix:
        raise InputError(f"{what} must end in {suffix}: {str(path)!r}")
    if len(path.name.encode()) > MAX_NAME_BYTES - len(TEMPORARY_PREFIX) - 24:
        raise InputError(
            f"{what} name is too long ({len(path.name.encode())} bytes): {shown(path)}"
        )
    check_folder(path.parent, f"the folder of the {what}")
    try:
        info = os.stat(path) if os.path.lexists(path) else None
    except OSError as exc:
        raise InputError(f"{what} {path}: {_reason(exc)}") from None
    except ValueError:
        raise InputError(f"{what} {str(path)!r}: the path holds a NUL character") from None
    if info is not None and stat.S_ISDIR(info.st_mode):
        raise InputError(f"{what} {path} is a folder")
    if info is not None and not stat.S_ISREG(info.st_mode):
        raise InputError(f"{what} {path} exists and is not a regular file (a FIFO or device)")
    return path


def check_folder(folder: str | os.PathLike[str], what: str, *, create: bool = False) -> Path:
    """A folder that exists (or is created, with ``create``) and accepts a new file.

    Raises
    ------
    InputError
        naming ``what``: missing, not a folder, or not writable (the file
        system's reason: read-only, permission denied, ...).
    """
    folder = Path(folder)
    try:
        if create:
            folder.mkdir(parents=True, exist_ok=True)
        if not folder.exists():
            raise InputError(f"{what} does not exist: {folder}")
        if not folder.is_dir():
            raise InputError(f"{what} is not a folder: {folder}")
        handle, probe = tempfile.mkstemp(prefix=TEMPORARY_PREFIX, dir=folder)
        os.close(handle)
        os.unlink(probe)
    except FileExistsError:
        raise InputError(f"{what} is not a folder: {folder}") from None
    except OSError as exc:
        raise InputError(f"{what} cannot be written: {folder}: {_reason(exc)}") from None
    return folder


def temporary_path(path: Path) -> Path:
    """A name beside ``path``, unique to this process, with the same suffix."""
    token = f"{os.getpid()}-{secrets.token_hex(4)}"
    return path.with_name(f"{TEMPORARY_PREFIX}{token}-{path.name}")


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str], what: str) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path``.

    Raises
    ------
    OutputError
        writing (an ``OSError`` inside the block) or renaming failed; the
        temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    temporary = temporary_path(path)
    try:
        yield temporary
        os.replace(temporary, path)
    except OSError as exc:
        _remove(temporary)
        raise OutputError(f"{what} {path} not written: {_reason(exc)}") from None
    except BaseException:
        _remove(temporary)
        raise


def write_text(path: str | os.PathLike[str], text: str, what: str) -> Path:
    """Write a UTF-8 text file atomically (`atomic_output`)."""
    with atomic_output(path, what) as temporary:
        temporary.write_text(text, encoding="utf-8")
    return Path(path)


def _remove(path: Path) -> None:
    with contextlib.suppress(OSError):
        path.unlink()


def _reason(exc: OSError) -> str:
    if exc.errno == errno.ENAMETOOLONG:
        return "the file name is too long"
    if exc.errno == errno.ENOSPC:
        return "no space left on the device"
    return exc.strerror or str(exc)
