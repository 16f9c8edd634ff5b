"""Exceptions of qcar_mj.

`InputError` marks an error of use (a bad key, an impossible parameter, a missing file):
the command line turns it into exit status 2 and a one-line message, with no traceback.
"""

from __future__ import annotations

__all__ = [
    "CallbackConflictError",
    "InputError",
    "OutputError",
    "ViewerError",
]


class InputError(ValueError):
    """Bad input from the user: the message names the key, file or value at fault."""


class CallbackConflictError(RuntimeError):
    """A MuJoCo callback is installed that qcar_mj did not install, or compiling was
    attempted while qcar_mj's callbacks are installed."""


class ViewerError(RuntimeError):
    """The Rerun viewer is not installed or could not be started."""


class OutputError(RuntimeError):
    """An output file could not be written (disk full, folder gone, ...): the command
    line reports it in one line and exits 1, after keeping whatever else it could."""
