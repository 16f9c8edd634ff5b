"""A SIGTERM or Ctrl-C that is not lost when its exception is.

A signal handler raises in whatever Python code is running, and an exception raised in
a ctypes callback (numba's compiler calls one while it writes its cache) is printed and
dropped ("Exception ignored on calling ctypes callback function"): the command would go
on as if no signal had come. The handlers therefore also `note` the signal here, and
long loops (a sweep's batches) call `raise_if_pending` between their steps, so the
signal takes effect at the next one whatever swallowed its first exception.
"""

from __future__ import annotations

import signal

__all__ = ["clear", "note", "pending", "raise_if_pending"]

_pending: dict[str, int | None] = {"signal": None}


def note(signum: int) -> None:
    """Record that ``signum`` arrived (called by the signal handlers)."""
    _pending["signal"] = signum


def clear() -> None:
    """Forget a recorded signal (a command starts)."""
    _pending["signal"] = None


def pending() -> int | None:
    """The signal recorded since the last `clear`, or None."""
    return _pending["signal"]


def raise_if_pending() -> None:
    """Raise KeyboardInterrupt if a signal was recorded (its message says which)."""
    signum = _pending["signal"]
    if signum is not None:
        raise KeyboardInterrupt("terminated (SIGTERM)" if signum == signal.SIGTERM
                                else "interrupted")  # fmt: skip
