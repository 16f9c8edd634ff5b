"""Opening recordings in the Rerun viewer (the ``rerun`` command of rerun-sdk)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import rerun as rr

from qcar_mj.errors import InputError, ViewerError
from qcar_mj.inputs.files import check_readable

__all__ = [
    "MAX_RRD_BYTES",
    "RRD_MAGIC",
    "check_recording_file",
    "no_display",
    "spawn_viewer",
    "view",
    "viewer_executable",
]

#: What every .rrd file starts with ("RRF" and the format version).
RRD_MAGIC = b"RRF"
#: A recording larger than this is refused by `view` (bytes).
MAX_RRD_BYTES = 64 * 2**30

_NO_VIEWER = (
    "the Rerun viewer ('rerun' command) was not found: install rerun-sdk in this "
    "environment, or copy the .rrd file to a machine with a display and run 'rerun FILE'"
)


def view(path: str | Path, *, wait: bool = True) -> subprocess.Popen:
    """Open a saved recording in the Rerun viewer (the ``rerun`` command).

    Parameters
    ----------
    path
        a ``.rrd`` file.
    wait
        block until the viewer is closed.

    Raises
    ------
    InputError
        the file does not exist, or is not a Rerun recording.
    ViewerError
        the viewer is not installed or could not start.
    """
    path = check_recording_file(path)
    executable = viewer_executable()
    if executable is None:
        raise ViewerError(_NO_VIEWER)
    try:
        process = subprocess.Popen([executable, str(path)])
    except OSError as exc:
        raise ViewerError(f"could not start the Rerun viewer {executable}: {exc}") from exc
    if wait and process.wait() != 0:
        raise ViewerError(
            f"the Rerun viewer exited with status {process.returncode} (no display? open "
            f"{path} with 'rerun {path}' on a machine with one)"
        )
    return process


def check_recording_file(path: str | Path) -> Path:
    """``path`` if it is a readable ``.rrd`` file that starts as Rerun's files do.

    Raises
    ------
    InputError
        naming the file: missing, not ``.rrd``, not a regular file, empty, or
        without Rerun's header.
    """
    path = Path(path)
    if path.suffix != ".rrd":
        raise InputError(f"a recording must be a .rrd file: {path}")
    path = check_readable(path, "recording", MAX_RRD_BYTES)
    try:
        with open(path, "rb") as file:
            header = file.read(4)
    except OSError as exc:
        raise InputError(f"recording {path}: {exc.strerror or exc}") from None
    if not header.startswith(RRD_MAGIC):
        what = "empty" if not header else "not a Rerun recording (no RRF header)"
        raise InputError(f"recording {path} is {what}")
    return path


def spawn_viewer(recording: rr.RecordingStream) -> None:
    """Start a viewer process listening on Rerun's default port for ``recording``.

    The recording must be passed: without it (and with no global recording) Rerun
    ignores the call ("Rerun is disabled - spawn() call ignored").
    """
    executable = viewer_executable()
    if executable is None:
        raise ViewerError(_NO_VIEWER)
    try:
        rr.spawn(connect=False, executable_path=executable, recording=recording)
    except Exception as exc:
        raise ViewerError(f"could not start the Rerun viewer {executable}: {exc}") from exc


def no_display() -> str | None:
    """Why a viewer started here could open no window, or None where it may.

    On Linux and the BSDs a window needs X11 (``DISPLAY``) or Wayland
    (``WAYLAND_DISPLAY``, ``WAYLAND_SOCKET``); without any of them the viewer exits at
    once ("neither WAYLAND_DISPLAY nor WAYLAND_SOCKET nor DISPLAY is set") and every
    flush to it times out. Elsewhere (macOS, Windows) there is always a desktop.
    """
    if not (sys.platform.startswith("linux") or "bsd" in sys.platform):
        return None
    if any(os.environ.get(key) for key in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")):
        return None
    return "no display: DISPLAY, WAYLAND_DISPLAY and WAYLAND_SOCKET are unset"


def viewer_executable() -> str | None:
    """The ``rerun`` command: next to this Python (a virtual environment), else on PATH."""
    beside = Path(sys.executable).parent / "rerun"
    if beside.is_file():
        return str(beside)
    return shutil.which("rerun")
