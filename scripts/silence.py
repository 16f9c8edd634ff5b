"""The longest silence of a command: run it, timestamp each stderr line, report the gap.

Usage::

    python scripts/silence.py [--log FILE] -- qcar-mj reproduce --quick --out /tmp/r

Each line (or carriage-return-separated bar update) the command writes on stderr is
timestamped as it arrives; the report gives the wall time, the number of lines, the
longest gap between two of them (counting the start and the end of the command as
lines) and where it was. stdout is discarded (it is the command's result, not progress).
Issue 17 asks for no gap longer than 5 s.
"""

from __future__ import annotations

import argparse
import itertools
import subprocess
import sys
import threading
import time

__all__ = ["longest_silence", "main"]


def longest_silence(command: list[str]) -> dict:
    """Run ``command`` and time its stderr.

    Parameters
    ----------
    command
        the program and its arguments.

    Returns
    -------
    dict
        ``wall_s`` (s), ``lines`` (count), ``longest_gap_s`` (s), ``after`` (the line
        before the longest gap, or ``"<start>"``), ``returncode`` and ``log`` (a list
        of (seconds since the start, line)).
    """
    started = time.perf_counter()
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    log: list[tuple[float, str]] = []

    def read() -> None:
        buffer = b""
        assert proc.stderr is not None
        while chunk := proc.stderr.read1(4096):
            buffer += chunk
            *parts, buffer = buffer.replace(b"\r", b"\n").split(b"\n")
            now = time.perf_counter() - started
            log.extend((now, p.decode(errors="replace")) for p in parts if p.strip())
        if buffer.strip():
            log.append((time.perf_counter() - started, buffer.decode(errors="replace")))

    reader = threading.Thread(target=read)
    reader.start()
    returncode = proc.wait()
    reader.join()
    wall = time.perf_counter() - started
    stamps = [(0.0, "<start>"), *log, (wall, "<end>")]
    gap, after = 0.0, "<start>"
    for (t0, line), (t1, _) in itertools.pairwise(stamps):
        if t1 - t0 > gap:
            gap, after = t1 - t0, line
    return {"wall_s": wall, "lines": len(log), "longest_gap_s": gap, "after": after,
            "returncode": returncode, "log": log}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--log", help="also write every timestamped stderr line here")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="the command (after --)")
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("give the command after --")
    result = longest_silence(command)
    if args.log:
        with open(args.log, "w", encoding="utf-8") as f:
            f.writelines(f"{t:8.2f}  {line}\n" for t, line in result["log"])
    print(f"{' '.join(command)}\n  wall {result['wall_s']:.1f} s, {result['lines']} stderr "
          f"lines, longest silence {result['longest_gap_s']:.1f} s after "
          f"{result['after'][:90]!r}, exit {result['returncode']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
