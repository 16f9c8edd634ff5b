"""One progress reporter for every long command: never silent for more than 5 s.

A command opens a `Reporter` for its duration (`reporting`); the work inside announces
what it is doing with `task` (what, how many units in all) and `Task.advance`. On a
terminal each task is a tqdm bar on stderr; otherwise (a pipe, a log file) a plain line
``qcar-mj: <what>: <done>/<total> <unit> (<percent>), <elapsed> s, ETA <eta> s``, at
most one every `INTERVAL_S` / 2 (and the last). A background thread (the heartbeat)
keeps either alive through a long single step: when nothing was written for
`INTERVAL_S` it writes ``qcar-mj: still <what>: ...`` (a plain line) or redraws the bar
(its elapsed time moves). So a command that works longer than 5 s writes a line at
least every 5 s, except while one C call holds the GIL that long (matplotlib drawing
one figure, numba compiling one function): the heartbeat cannot run then.

Outside `reporting` (the Python API, the tests) `task` returns a task that does nothing,
so library code calls it unconditionally. ``--quiet`` opens a reporter that writes
nothing. Only stderr is written: ``--json`` output on stdout stays one JSON object.
"""

from __future__ import annotations

import contextlib
import math
import sys
import threading
import time
from collections.abc import Iterator
from typing import IO, Any

__all__ = ["INTERVAL_S", "Reporter", "Task", "active", "line", "reporting", "task"]

#: Longest time (s) between two progress lines: under issue 17's 5 s, with room for the
#: heartbeat's tick and for the start-up before the reporter exists.
INTERVAL_S = 4.0
#: Shortest time between two plain lines of updates, as a share of the interval: an
#: update after a step that held the GIL (matplotlib drawing, numba compiling: the
#: heartbeat cannot speak then) is written if half the interval has passed.
_UPDATE_SHARE = 0.5
#: How often (s) the heartbeat looks at the clock.
_TICK_S = 0.25


def _seconds(value: float) -> str:
    """A duration for a progress line: ``42 s``, ``3 min 05 s``."""
    if not math.isfinite(value):
        return "?"
    value = max(0.0, value)
    if value < 100.0:
        return f"{value:.0f} s"
    minutes, seconds = divmod(round(value), 60)
    return f"{minutes} min {seconds:02d} s"


class Task:
    """One thing a command is doing: ``done`` of ``total`` units (total None: unknown).

    Made by `Reporter.task` (or the module's `task`); use it as a context manager, or
    call `close`. Its methods are cheap when the reporter is quiet or absent.
    """

    def __init__(self, reporter: Reporter | None, what: str, total: float | None,
                 unit: str) -> None:  # fmt: skip
        self.reporter = reporter
        self.what = what
        self.total = total
        self.unit = unit
        self.done: float = 0.0
        self.detail = ""
        self.started = time.perf_counter()
        self.bar: Any = None
        self.finished_shown = False  # its line at done == total is written once

    def advance(self, units: float = 1.0, detail: str | None = None) -> None:
        """``units`` more done; ``detail`` (optional) says which, in the line."""
        self.set(self.done + units, detail)

    def set(self, done: float, detail: str | None = None) -> None:
        """``done`` units done in all."""
        self.done = done
        if detail is not None:
            self.detail = detail
        if self.reporter is not None:
            self.reporter._updated(self)

    def status(self, still: bool = False) -> str:
        """The plain line of this task now (``still``: the heartbeat's wording)."""
        elapsed = time.perf_counter() - self.started
        parts = [f"{'still ' if still else ''}{self.what}"]
        if self.total:
            count = (f"{self.done:.0f}/{self.total:.0f}" if float(self.total).is_integer()
                     else f"{self.done:.3g}/{self.total:.3g}")  # fmt: skip
            fraction = min(1.0, self.done / self.total)
            eta = elapsed * (1.0 - fraction) / fraction if fraction > 0 else math.inf
            parts.append(f": {count}{' ' + self.unit if self.unit else ''} "
                         f"({100 * fraction:.0f} %), {_seconds(elapsed)}, ETA {_seconds(eta)}")
        else:
            parts.append(f": {_seconds(elapsed)}")
        if self.detail:
            parts.append(f" ({self.detail})")
        return "qcar-mj: " + "".join(parts)

    def close(self) -> None:
        """The task is over (its bar closes)."""
        if self.reporter is not None:
            self.reporter._closed(self)
            self.reporter = None

    def __enter__(self) -> Task:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Reporter:
    """Writes the progress of the open tasks on ``stream`` (module docstring).

    Parameters
    ----------
    stream
        where the lines go (default ``sys.stderr``).
    quiet
        write nothing at all.
    tty
        bars (True) or plain lines (False); default: whether ``stream`` is a terminal.
    interval_s
        longest silence, and shortest time between two plain lines of a task (s).
    """

    def __init__(self, stream: IO[str] | None = None, *, quiet: bool = False,
                 tty: bool | None = None, interval_s: float = INTERVAL_S) -> None:  # fmt: skip
        self.stream = stream if stream is not None else sys.stderr
        self.quiet = quiet
        if tty is None:
            isatty = getattr(self.stream, "isatty", None)
            tty = bool(isatty()) if isatty is not None else False
        self.tty = tty
        self.interval_s = interval_s
        self._tasks: list[Task] = []
        self._lock = threading.RLock()
        self._last = time.perf_counter()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # what the work calls
    def task(self, what: str, total: float | None = None, unit: str = "", *,
             announce: bool = True) -> Task:  # fmt: skip
        """A new task (nested in the open ones); its first line is written now, unless
        not ``announce`` (then only the heartbeat speaks for it, after `interval_s`: a
        command's own task, silent when the command is quick)."""
        new = Task(None if self.quiet else self, what, total, unit)
        if self.quiet:
            return new
        with self._lock:
            self._tasks.append(new)
            if not announce:
                self._last = time.perf_counter()
            elif self.tty:
                from tqdm import tqdm  # 0.05 s of import: only when a bar is drawn

                first = not any(t.bar is not None for t in self._tasks)
                whole = total is not None and float(total).is_integer()
                new.bar = tqdm(total=int(total) if whole else total, desc=what,
                               unit=unit or "it", file=self.stream,
                               leave=first, dynamic_ncols=True)  # fmt: skip
            else:
                self._write(new.status())
        self._start_heartbeat()
        return new

    def line(self, text: str) -> None:
        """A line of the command's own (a finished run, ...), written between the bars."""
        if self.quiet:
            return
        with self._lock:
            if self.tty and self._tasks:
                from tqdm import tqdm

                tqdm.write(text, file=self.stream)
                self._last = time.perf_counter()
            else:
                self._write(text)

    def close(self) -> None:
        """Stop the heartbeat and close every open task."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        for open_task in list(self._tasks):
            open_task.close()

    # what the tasks call
    def _updated(self, changed: Task) -> None:
        with self._lock:
            if changed.bar is not None:
                done = changed.done
                changed.bar.n = int(done) if float(done).is_integer() else done
                if changed.detail:
                    changed.bar.set_postfix_str(changed.detail, refresh=False)
                changed.bar.refresh()
                self._last = time.perf_counter()
            else:
                finished = bool(changed.total) and changed.done >= changed.total
                if time.perf_counter() - self._last >= _UPDATE_SHARE * self.interval_s or (
                        finished and not changed.finished_shown):  # fmt: skip
                    self._write(changed.status())
                    changed.finished_shown = finished

    def _closed(self, done: Task) -> None:
        with self._lock:
            if done in self._tasks:
                self._tasks.remove(done)
            if done.bar is not None:
                done.bar.close()

    def _write(self, text: str) -> None:
        print(text, file=self.stream, flush=True)
        self._last = time.perf_counter()

    def _start_heartbeat(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._heartbeat, name="qcar-mj progress",
                                            daemon=True)  # fmt: skip
            self._thread.start()

    def _heartbeat(self) -> None:
        while not self._stop.wait(_TICK_S):
            with self._lock:
                if not self._tasks or time.perf_counter() - self._last < self.interval_s:
                    continue
                current = self._tasks[-1]
                bars = [t.bar for t in self._tasks if t.bar is not None]
                if bars:
                    for bar in bars:
                        bar.refresh()  # the elapsed time moves
                    self._last = time.perf_counter()
                else:
                    self._write(current.status(still=True))


_active: list[Reporter] = []


def active() -> Reporter | None:
    """The reporter of the running command, or None (the API, the tests)."""
    return _active[-1] if _active else None


@contextlib.contextmanager
def reporting(quiet: bool = False, stream: IO[str] | None = None,
              tty: bool | None = None) -> Iterator[Reporter]:  # fmt: skip
    """A `Reporter` active for the ``with`` block (`task` and `line` then write)."""
    reporter = Reporter(stream, quiet=quiet, tty=tty)
    _active.append(reporter)
    try:
        yield reporter
    finally:
        _active.remove(reporter)
        reporter.close()


def task(what: str, total: float | None = None, unit: str = "", *,
         announce: bool = True) -> Task:  # fmt: skip
    """A task of the active reporter (`Reporter.task`), or one that writes nothing."""
    reporter = active()
    if reporter is None:
        return Task(None, what, total, unit)
    return reporter.task(what, total, unit, announce=announce)


def line(text: str) -> None:
    """A line of the command's own through the active reporter; nothing without one."""
    reporter = active()
    if reporter is not None:
        reporter.line(text)
