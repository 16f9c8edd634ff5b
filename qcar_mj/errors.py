"""Exceptions of qcar_mj.

`InputError` marks an error of use (a bad key, an impossible parameter, a missing file):
the command line turns it into exit status 2 and a one-line message, with no traceback.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "CallbackConflictError",
    "InputError",
    "OutputError",
    "QcarWarning",
    "SimulationError",
    "ViewerError",
    "one_line",
]


def one_line(text: object) -> str:
    """``text`` as one line of a message: every character that is not printable (a
    newline, a tab, an escape, ...) written as its Python escape (``\\n``, ``\\t``,
    ``\\x1b``), so a path or value holding one cannot split the line. ``text`` may be any
    object (an exception: its ``str``). The command line writes every message through
    it."""
    return "".join(ch if ch.isprintable() else ch.encode("unicode_escape").decode("ascii")
                   for ch in str(text))  # fmt: skip


class InputError(ValueError):
    """Bad input from the user: the message names the key, file or value at fault."""


class CallbackConflictError(RuntimeError):
    """A MuJoCo callback is installed that qcar_mj did not install, or compiling was
    attempted while qcar_mj's callbacks are installed."""


class ViewerError(RuntimeError):
    """The Rerun viewer is not installed or could not be started."""


class QcarWarning(UserWarning):
    """Something the user should know that does not stop the work (no Rerun viewer could
    be reached, ...): the command line prints it as one line ``qcar-mj: warning: ...``,
    without Python's source path; from Python it is an ordinary warning."""


class OutputError(RuntimeError):
    """An output file could not be written (disk full, folder gone, ...): the command
    line reports it in one line and exits 1, after keeping whatever else it could."""


class SimulationError(RuntimeError):
    """A run stopped early; ``trajectory`` holds it up to the last good instant.

    Defined here rather than in `qcar_mj.sim.simulate` (which re-exports it) so that the
    command line can catch it without importing the simulator.

    Attributes
    ----------
    time_s
        the simulated time it stopped at (s).
    trajectory
        the run up to then (a `qcar_mj.analysis.trajectory.Trajectory`).
    """

    def __init__(self, message: str, time_s: float, trajectory: Any) -> None:
        super().__init__(message)
        self.time_s = time_s
        self.trajectory = trajectory
