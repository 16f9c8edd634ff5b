"""One call run in a forked child process beside the caller's own work.

`qcar-mj reproduce` has two independent halves of about equal cost: the exact runs
(recorded, in this process) and the range sweeps (batches, no recording). On two cores
they take about half the wall time when run side by side. `start` forks the process
(the compiled code, the designs made so far and the imported modules come along, so
the child starts at once) and runs the call in the child; `Background.result` waits for
it and returns its value, or raises its exception, here.

The child's progress goes through this process's reporter: the child's tasks
(`qcar_mj.progress`) are forwarded over a pipe and shown as tasks of the active
reporter, so the lines (or bars) of both halves come from one writer and ``--quiet``
holds for both. The child:

- dies with this process (``PR_SET_PDEATHSIG``: a killed ``reproduce`` leaves nothing
  running) and is killed if this process leaves `result` by an exception (Ctrl-C);
- never writes to a recording and exits by ``os._exit`` (no atexit handler, no buffer
  flushed twice);
- raises nothing here that it did not raise itself: its exception is pickled back and
  re-raised (a `KeyboardInterrupt` as one); an exception that cannot be pickled comes
  back as `BackgroundError` with its text and traceback; a child that ends without a
  result (a signal, a crash) gives `BackgroundError` naming how it ended.

Where fork is not the platform's way (not Linux), or ``QCAR_MJ_NO_FORK`` is set in the
environment, nothing is forked: the call runs in this process when `result` is called,
with the same value.
"""

from __future__ import annotations

import ctypes
import os
import pickle
import signal
import sys
import threading
import traceback
from collections.abc import Callable
from multiprocessing.connection import Connection, Pipe
from typing import Any

from qcar_mj import progress

__all__ = ["Background", "BackgroundError", "fork_available", "start"]

_PR_SET_PDEATHSIG = 1


class BackgroundError(RuntimeError):
    """The forked call failed in a way that cannot be raised here as itself."""


def fork_available() -> bool:
    """Whether `start` forks (Linux, and ``QCAR_MJ_NO_FORK`` not set)."""
    return sys.platform.startswith("linux") and not os.environ.get("QCAR_MJ_NO_FORK")


class _ForwardingReporter(progress.Reporter):
    """The child's reporter: every task event goes over the pipe, nothing is written."""

    def __init__(self, connection: Connection) -> None:
        super().__init__(open(os.devnull, "w"), tty=False)  # closed at exit
        self._connection = connection
        self._ids: dict[int, int] = {}

    def _send(self, *message: Any) -> None:
        with self._lock:
            self._connection.send(message)

    def task(self, what: str, total: float | None = None, unit: str = "", *,
             announce: bool = True) -> progress.Task:  # fmt: skip
        new = progress.Task(self, what, total, unit)
        self._ids[id(new)] = len(self._ids)
        self._send("open", self._ids[id(new)], what, total, unit, announce)
        return new

    def line(self, text: str) -> None:
        self._send("line", text)

    def _updated(self, changed: progress.Task) -> None:
        self._send("set", self._ids[id(changed)], changed.done, changed.detail)

    def _closed(self, done: progress.Task) -> None:
        self._send("close", self._ids[id(done)])


class Background:
    """A call running in a forked child (or deferred, without fork): `start` makes it."""

    def __init__(self, what: str, function: Callable[..., Any], args: tuple, kwargs: dict
                 ) -> None:  # fmt: skip
        self.what = what
        self._call = (function, args, kwargs)
        self._pid: int | None = None
        self._outcome: tuple[str, Any] | None = None
        self._reader: threading.Thread | None = None
        if fork_available():
            self._fork()

    @property
    def pid(self) -> int | None:
        """The child's process id while it runs (None: not forked, or reaped)."""
        return self._pid

    # ------------------------------------------------------------------ the parent
    def result(self) -> Any:
        """The call's value (waits for the child); its exception is raised here."""
        if self._pid is None:
            function, args, kwargs = self._call
            return function(*args, **kwargs)
        try:
            assert self._reader is not None
            self._reader.join()
            _, status = os.waitpid(self._pid, 0)
            self._pid = None
        except BaseException:
            self.cancel()
            raise
        return self._unpack(status)

    def cancel(self) -> None:
        """Kill the child (if still running) and reap it."""
        if self._pid is not None:
            try:
                os.kill(self._pid, signal.SIGKILL)
                os.waitpid(self._pid, 0)
            except (ProcessLookupError, ChildProcessError):
                pass
            self._pid = None

    def _unpack(self, status: int) -> Any:
        if self._outcome is None:
            ended = (f"signal {signal.Signals(os.WTERMSIG(status)).name}"
                     if os.WIFSIGNALED(status)
                     else f"exit status {os.waitstatus_to_exitcode(status)}")  # fmt: skip
            raise BackgroundError(f"{self.what}: the forked process ended with {ended} and "
                                  "no result")  # fmt: skip
        kind, value = self._outcome
        if kind == "value":
            return value
        if kind == "raised":
            raise value
        raise BackgroundError(f"{self.what}: {value}")

    def _fork(self) -> None:
        receive, send = Pipe(duplex=False)
        parent_pid = os.getpid()
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        pid = os.fork()
        if pid == 0:  # the child: never returns
            receive.close()
            self._child(send, parent_pid)
        send.close()
        self._pid = pid
        self._reader = threading.Thread(target=self._read, args=(receive,),
                                        name=f"qcar-mj {self.what}", daemon=True)  # fmt: skip
        self._reader.start()

    def _read(self, receive: Connection) -> None:
        """Mirror the child's tasks in the active reporter until its outcome arrives."""
        reporter = progress.active()
        tasks: dict[int, progress.Task] = {}
        try:
            while True:
                try:
                    message = receive.recv()
                except (EOFError, OSError):
                    return
                kind = message[0]
                if kind == "open":
                    _, key, what, total, unit, announce = message
                    tasks[key] = (progress.Task(None, what, total, unit) if reporter is None
                                  else reporter.task(what, total, unit, announce=announce))
                elif kind == "set":
                    _, key, done, detail = message
                    tasks[key].set(done, detail or None)
                elif kind == "close":
                    tasks.pop(message[1]).close()
                elif kind == "line":
                    if reporter is not None:
                        reporter.line(message[1])
                else:  # the outcome: ("value" | "raised", pickled) or ("failed", text)
                    self._outcome = _outcome(kind, message[1])
                    return
        finally:
            for left in tasks.values():
                left.close()
            receive.close()

    # ------------------------------------------------------------------ the child
    def _child(self, send: Connection, parent_pid: int) -> None:
        code = 0
        try:
            _die_with_parent(parent_pid)
            progress._active[:] = [_ForwardingReporter(send)]
            function, args, kwargs = self._call
            try:
                outcome = ("value", function(*args, **kwargs))
            except BaseException as error:  # everything goes back
                outcome = ("raised", error)
            try:
                send.send((outcome[0], pickle.dumps(outcome[1])))
            except Exception:  # an unpicklable value or exception
                text = "".join(traceback.format_exception(outcome[1])) if outcome[0] == "raised" \
                    else f"its value ({type(outcome[1]).__name__}) cannot be pickled"
                send.send(("failed", text))
            send.close()
        except BaseException:  # the pipe broke: the parent is gone
            code = 1
        finally:
            os._exit(code)


def _outcome(kind: str, payload: Any) -> tuple[str, Any]:
    """The child's outcome message as (kind, value); a payload that cannot be unpickled
    here is a failure with its reason."""
    if kind == "failed":
        return kind, payload
    try:
        return kind, pickle.loads(payload)
    except Exception as error:  # e.g. an exception class's own __init__
        return "failed", f"its {'exception' if kind == 'raised' else 'value'} could not be " \
            f"unpickled ({type(error).__name__}: {error})"


def _die_with_parent(parent_pid: int) -> None:
    """Ask the kernel to SIGKILL this (child) process when its parent dies."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)


def start(what: str, function: Callable[..., Any], *args: Any, **kwargs: Any) -> Background:
    """Run ``function(*args, **kwargs)`` in a forked child now (module docstring);
    ``what`` names it in messages. Call `Background.result` for its value."""
    return Background(what, function, args, kwargs)
