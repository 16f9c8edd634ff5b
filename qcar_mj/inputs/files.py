"""Reading the user's input files: scenario, vehicle and sweep TOML, model XML, road CSV.

Every reader here checks the path before opening it, so that a bad path is one
`InputError` naming the file instead of a traceback or a hang: a missing file, a folder,
a FIFO or device (opening a FIFO blocks until a writer comes; ``/dev/zero`` never ends),
a name the file system refuses (too long, a bad character), a file larger than the
reader's limit, text that is not UTF-8, TOML that does not parse or nests too deeply.
`bundled_or_path` is the one rule for "a bundled name or a path" of every loader.
"""

from __future__ import annotations

import errno
import os
import stat
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from qcar_mj.errors import InputError

__all__ = [
    "MAX_CSV_BYTES",
    "MAX_TEXT_BYTES",
    "bundled_or_path",
    "check_readable",
    "parse_toml",
    "read_text",
    "read_toml",
    "shown",
]

#: Largest TOML or XML file read (bytes): far above any real scenario or model.
MAX_TEXT_BYTES = 10 * 2**20
#: Largest CSV road profile read (bytes): about 4 million rows of two columns.
MAX_CSV_BYTES = 200 * 2**20


def check_readable(path: str | os.PathLike[str], what: str, max_bytes: int) -> Path:
    """``path`` as a `Path` if it is a regular file of at most ``max_bytes`` bytes.

    Raises
    ------
    InputError
        naming ``what`` and the path: missing, a folder, not a regular file,
        too large, or an error of the file system (its message).
    """
    path = Path(path)
    if not str(path).strip() or str(path) == ".":
        raise InputError(f"{what}: an empty path")
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise InputError(f"{what} not found: {shown(path)}") from None
    except OSError as exc:
        raise InputError(f"{what} {shown(path)}: {_reason(exc)}") from None
    except ValueError:  # a NUL character
        raise InputError(f"{what} {str(path)!r}: the path holds a NUL character") from None
    if stat.S_ISDIR(info.st_mode):
        raise InputError(f"{what} {shown(path)} is a folder, not a file")
    if not stat.S_ISREG(info.st_mode):
        raise InputError(f"{what} {shown(path)} is not a regular file (a FIFO, socket or device)")
    if info.st_size > max_bytes:
        raise InputError(
            f"{what} {shown(path)} is {info.st_size / 2**20:.1f} MiB, more than the "
            f"{max_bytes / 2**20:.0f} MiB a {what} may have"
        )
    return path


def read_text(path: str | os.PathLike[str], what: str, max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of a file (a leading byte-order mark is dropped).

    Raises
    ------
    InputError
        as `check_readable`, or the file is not UTF-8 text.
    """
    path = check_readable(path, what, max_bytes)
    try:
        with open(path, "rb") as file:
            data = file.read(max_bytes + 1)  # the file may have grown since the check
    except OSError as exc:
        raise InputError(f"{what} {shown(path)}: {_reason(exc)}") from None
    if len(data) > max_bytes:
        raise InputError(f"{what} {shown(path)} is larger than {max_bytes / 2**20:.0f} MiB")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        bad = data[exc.start : exc.start + 1]
        raise InputError(
            f"{what} {shown(path)} is not UTF-8 text (byte {exc.start}: {bad!r})"
        ) from None


def read_toml(path: str | os.PathLike[str], what: str) -> tuple[dict[str, Any], str]:
    """(the parsed table, the text) of a TOML file.

    Raises
    ------
    InputError
        as `read_text`, or the text is not valid TOML (the parser's message,
        with its line and column), or it nests too deeply to parse.
    """
    text = read_text(path, what)
    return parse_toml(text, f"{what} {shown(Path(path))}"), text


def parse_toml(text: str, where: str) -> dict[str, Any]:
    """A TOML text parsed, errors as `InputError` naming ``where``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{where}: not valid TOML: {exc}") from None
    except RecursionError:
        raise InputError(f"{where}: not valid TOML: arrays or tables nested too deeply") from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        raise InputError(f"{where}: not valid TOML: {exc}") from None


def bundled_or_path(
    name_or_path: str | os.PathLike[str],
    suffix: str,
    bundled_dir: Path,
    what: str,
    bundled_names: Callable[[], tuple[str, ...]],
) -> Path:
    """A bundled file by its name (``"paper-1"``), or a path ending in ``suffix``.

    Raises
    ------
    InputError
        an empty name, an unknown bundled name (listing the bundled ones),
        or a name that is neither.
    """
    if isinstance(name_or_path, str) and not name_or_path.strip():
        raise InputError(f"{what}: an empty name (give a bundled name or a {suffix} path)")
    path = Path(name_or_path)
    if path.suffix == suffix:
        return path
    name = str(name_or_path)
    candidate = bundled_dir / f"{name}{suffix}"
    if "/" in name or os.sep in name or not _exists(candidate):
        raise InputError(
            f"unknown {what} '{name}' (bundled: {', '.join(bundled_names())}; or give a path "
            f"to a {suffix} file)"
        )
    return candidate


def _exists(path: Path) -> bool:
    try:
        return path.is_file()
    except OSError:  # e.g. a name too long for the file system
        return False


def _reason(exc: OSError) -> str:
    if exc.errno == errno.ENAMETOOLONG:
        return "the file name is too long"
    return exc.strerror or str(exc)


def shown(path: str | os.PathLike[str]) -> str:
    """A path short enough for a one-line message."""
    text = str(path)
    return text if len(text) <= 120 else f"{text[:60]}…{text[-40:]}"
