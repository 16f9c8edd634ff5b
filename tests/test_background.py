"""qcar_mj.background: a call in a forked child, its value, its errors, its progress."""

import io
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from qcar_mj import background, progress

pytestmark = pytest.mark.skipif(not background.fork_available(), reason="no fork here")


def _add(a, b):
    return a + b


def _report_and_return(n):
    with progress.task("child work", n, "steps") as work:
        for i in range(n):
            work.advance(detail=f"step {i + 1}")
    progress.line("child says hello")
    return os.getpid()


def _raise_value_error():
    raise ValueError("bad input in the child: k_s1 = -1")


class _Unpicklable(Exception):
    def __init__(self, a, b):  # pickling re-creates it with one argument: fails
        super().__init__(f"{a}-{b}")


def _raise_unpicklable():
    raise _Unpicklable(1, 2)


def _kill_self():
    os.kill(os.getpid(), signal.SIGKILL)


def _sleep(seconds):
    time.sleep(seconds)


def test_value_comes_back_from_another_process():
    job = background.start("sum", _add, 2, b=3)
    assert job.pid is not None and job.pid != os.getpid()
    assert job.result() == 5
    assert job.pid is None  # reaped


def test_exception_is_raised_here_as_itself():
    job = background.start("failing", _raise_value_error)
    with pytest.raises(ValueError, match="k_s1 = -1"):
        job.result()


def test_unpicklable_exception_comes_back_as_text():
    job = background.start("odd failure", _raise_unpicklable)
    with pytest.raises(background.BackgroundError, match=r"odd failure: .*unpickled"):
        job.result()


def test_child_killed_without_result_is_named():
    job = background.start("killed", _kill_self)
    with pytest.raises(background.BackgroundError, match=r"killed: .*SIGKILL and no result"):
        job.result()


def test_progress_of_the_child_is_written_by_the_parent():
    stream = io.StringIO()
    with progress.reporting(stream=stream, tty=False):
        child_pid = background.start("with progress", _report_and_return, 3).result()
    text = stream.getvalue()
    assert child_pid != os.getpid()
    assert "qcar-mj: child work: 0/3 steps" in text
    assert "qcar-mj: child work: 3/3 steps (100 %)" in text and "(step 3)" in text
    assert "child says hello" in text


def test_quiet_silences_the_child_too():
    stream = io.StringIO()
    with progress.reporting(quiet=True, stream=stream):
        background.start("quiet", _report_and_return, 3).result()
    assert stream.getvalue() == ""


def test_cancel_kills_the_child():
    job = background.start("sleeper", _sleep, 60)
    pid = job.pid
    job.cancel()
    assert job.pid is None
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_without_fork_the_call_runs_here(monkeypatch):
    monkeypatch.setenv("QCAR_MJ_NO_FORK", "1")
    job = background.start("in process", _report_and_return, 1)
    assert job.pid is None
    assert job.result() == os.getpid()


def test_child_dies_with_its_parent(tmp_path):
    """A SIGKILLed parent leaves no child running (PR_SET_PDEATHSIG)."""
    script = textwrap.dedent("""
        import os, signal, sys, time
        from qcar_mj import background
        job = background.start("sleeper", time.sleep, 60)
        print(job.pid, flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    child = int(done.stdout.split()[0])
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    os.kill(child, signal.SIGKILL)
    pytest.fail(f"child {child} outlived its SIGKILLed parent")
