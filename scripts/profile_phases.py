"""Wall and CPU time of every progress task of a ``qcar-mj`` command, in start order.

    python scripts/profile_phases.py reproduce --json --out /tmp/r > /dev/null

Runs the command in this process (its arguments as ``qcar-mj``'s) with each
`qcar_mj.progress` task timed from its start to its close: wall seconds and this
process's CPU seconds (user + system, with its finished children's; a pool's workers
are not in it). Tasks nest (a sweep inside "the range sweeps"); the time outside every
task is the total minus the top-level rows. The table goes to stderr at exit, as lines
``PHASE <start s> <wall s> <CPU s> <task>`` after one ``PHASES`` line of totals.
"""

from __future__ import annotations

import atexit
import resource
import sys
import time

T0 = time.perf_counter()


def cpu_s() -> float:
    """This process's and its finished children's user + system CPU time (s)."""
    own, children = (resource.getrusage(who) for who in (resource.RUSAGE_SELF,
                                                          resource.RUSAGE_CHILDREN))  # fmt: skip
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def main() -> int:
    """Time the tasks of ``qcar-mj <argv>`` and print them at exit."""
    import qcar_mj.progress as progress

    rows: list[tuple[str, float, float, float]] = []
    init, close = progress.Task.__init__, progress.Task.close

    def timed_init(self, *args, **kwargs) -> None:
        init(self, *args, **kwargs)
        self._timed = (time.perf_counter(), cpu_s())

    def timed_close(self) -> None:
        started = getattr(self, "_timed", None)
        if started is not None:
            rows.append((self.what, time.perf_counter() - started[0], cpu_s() - started[1],
                         started[0] - T0))  # fmt: skip
            self._timed = None
        close(self)

    progress.Task.__init__, progress.Task.close = timed_init, timed_close
    from qcar_mj.cli import main as cli

    imported = time.perf_counter()

    def report() -> None:
        print(f"PHASES import {imported - T0:.2f} s; total wall {time.perf_counter() - T0:.1f} s, "
              f"cpu {cpu_s():.1f} s", file=sys.stderr)  # fmt: skip
        for what, wall, cpu, start in sorted(rows, key=lambda r: r[3]):
            print(f"PHASE {start:7.1f} {wall:7.2f} {cpu:7.2f}  {what[:90]}", file=sys.stderr)

    atexit.register(report)
    return cli(sys.argv[1:])


if __name__ == "__main__":  # the guard matters: a process pool's workers import __main__
    sys.exit(main())
