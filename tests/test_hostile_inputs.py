"""Hostile inputs (issue 9): every bad input is answered by exit 2 and one line naming it.

The contract each bad input must meet (issue 9, rule 1), without assuming any wording:

- ``main(argv)`` returns 2 (an argparse error, raised as ``SystemExit(2)``, counts as 2);
- stderr is exactly one non-empty line starting with ``qcar-mj: error:`` and holds no
  ``Traceback``; stdout is empty;
- the line names the input at fault: each case lists the tokens that must appear in it
  (a tuple of alternatives where either one names it, e.g. the option or the file);
- no work started: nothing else is printed (the one-line rule) and no file or folder
  appears in the case's working directory (nor at the absolute paths it lists).

Every case runs in-process through ``qcar_mj.cli.main`` (capsys), so an unexpected
exception fails the case with its traceback. A SIGALRM timeout per case turns a hang
into a failure ("HANG: ..."), and the address-space limit is lowered to the process's
size plus `MEMORY_HEADROOM_BYTES` while a case runs, so that a run size the tool should
refuse ends in a MemoryError instead of taking the machine down. Cases that a correct
tool rejects at once cost milliseconds; a case the tool wrongly accepts runs the small
base scenario (0.05 s simulated), or is stopped by the timeout.

Groups (one test function each): scenario files; every key of every scenario table with
values of the wrong type, NaN/inf and out of range; the tables themselves (types, unknown
and misspelt keys, missing keys, contradictions, controller options, metrics windows,
delay estimates); run sizes beyond limits; CSV roads; models (MJCF files, vehicle
descriptions, ``model show``); command-line options. Then valid inputs that must be
accepted (spaces and non-ASCII names, a delay estimate longer than the plant's delay, the
base scenarios themselves), and a Hypothesis property test over scenario tables.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import io
import json
import math
import os
import re
import resource
import signal
import subprocess
import sys
import tempfile
import threading
import tomllib
import traceback
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from qcar_mj.cli import main

#: Seconds a case may take before it counts as a hang.
CASE_TIMEOUT_S = 20
#: ... for commands that would work for long if they accepted the input (validate,
#: reproduce): a correct tool rejects these before any run.
SLOW_COMMAND_TIMEOUT_S = 8
#: Address space a case may add to the process (bytes).
MEMORY_HEADROOM_BYTES = 4 << 30
REPO = Path(__file__).resolve().parent.parent
MODELS = REPO / "models"
VEHICLES = REPO / "qcar_mj" / "data" / "vehicles"
NAN, INF = math.nan, math.inf
ERROR_PREFIX = "qcar-mj: error:"
#: Files a case may leave behind without having "started work".
IGNORED_OUTPUTS = frozenset({"MUJOCO_LOG.TXT"})


class _Delete:
    def __repr__(self) -> str:
        return "DELETE"


#: A mutation value that removes the key.
DELETE = _Delete()
#: File contents that stand for a directory and a FIFO.
DIR = "<directory>"
FIFO = "<fifo>"


# --------------------------------------------------------------------------------------
# Guards: a per-case timeout and memory limit.


class CaseTimeout(BaseException):
    """SIGALRM: the case did not answer in time (a BaseException, so no `except
    Exception` in the code under test can swallow it)."""


_hang_stack: list[str] = []


def _on_alarm(signum, frame) -> None:
    _hang_stack[:] = traceback.format_stack(frame)[-4:]
    raise CaseTimeout


def _vm_size_bytes() -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


@pytest.fixture(autouse=True)
def _guard():
    """Every test: SIGALRM raises `CaseTimeout`; the address space is limited."""
    previous = signal.signal(signal.SIGALRM, _on_alarm)
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = _vm_size_bytes() + MEMORY_HEADROOM_BYTES
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    signal.alarm(3 * CASE_TIMEOUT_S)  # set-up and checks around the cases
    try:
        yield
    finally:
        signal.alarm(0)
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
        signal.signal(signal.SIGALRM, previous)


@contextlib.contextmanager
def _fifo_unblocker(paths: Sequence[Path], after_s: float) -> Iterator[None]:
    """Open the other end of each FIFO after ``after_s``: a reader or writer blocked on
    one (in a thread the alarm cannot reach) then returns instead of hanging the suite."""

    def release() -> None:
        for path in paths:
            for flags in (os.O_WRONLY | os.O_NONBLOCK, os.O_RDONLY | os.O_NONBLOCK):
                with contextlib.suppress(OSError):
                    os.close(os.open(path, flags))

    timer = threading.Timer(after_s, release)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()


def invoke(argv: Sequence[str], capsys, timeout_s: int = CASE_TIMEOUT_S) -> tuple[Any, str, str]:
    """``main(argv)`` with a timeout: (exit status, stdout, stderr)."""
    capsys.readouterr()
    signal.alarm(timeout_s)
    try:
        code = main(list(argv))
    except CaseTimeout:
        signal.alarm(0)
        err = capsys.readouterr().err
        pytest.fail(
            f"HANG: no answer within {timeout_s} s; stderr so far {err[-300:]!r}; "
            f"stopped in: {''.join(_hang_stack).strip()}",
            pytrace=False,
        )
    except SystemExit as exc:  # argparse
        code = exc.code
    finally:
        signal.alarm(3 * CASE_TIMEOUT_S)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _tree(root: Path) -> set[str]:
    """Every file and folder under ``root`` (relative), without following links."""
    found = set()
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            if name not in IGNORED_OUTPUTS:
                found.add(os.path.relpath(os.path.join(folder, name), root))
    return found


def _missing_names(line: str, names: Sequence[Any]) -> list[str]:
    missing = []
    for name in names:
        options = (name,) if isinstance(name, str) else tuple(name)
        if not any(option in line for option in options):
            missing.append(" or ".join(repr(o[:60]) for o in options))
    return missing


def expect_rejected(
    argv: Sequence[str],
    names: Sequence[Any],
    capsys,
    *,
    timeout_s: int = CASE_TIMEOUT_S,
    outside: Sequence[str] = (),
) -> None:
    """The contract of the module docstring; the failure message starts with the kind:
    TRACEBACK, ACCEPTED (exit 0), EXIT (another status), LINES (not one error line),
    UNNAMED (the line does not name the input), STDOUT, FILES (an output appeared)."""
    root = Path.cwd()
    before = _tree(root)
    code, out, err = invoke(argv, capsys, timeout_s)
    created = sorted(_tree(root) - before) + [p for p in outside if os.path.lexists(p)]
    lines = err.splitlines()
    detail = f"exit {code}; stderr {err[-1500:]!r}; stdout {out[:300]!r}; created {created}"
    if "Traceback" in err:
        pytest.fail(f"TRACEBACK: {detail}", pytrace=False)
    if code == 0:
        pytest.fail(f"ACCEPTED: {detail}", pytrace=False)
    if code != 2:
        pytest.fail(f"EXIT: {detail}", pytrace=False)
    if (
        len(lines) != 1
        or not lines[0].startswith(ERROR_PREFIX)
        or not lines[0][len(ERROR_PREFIX) :].strip()
    ):
        pytest.fail(f"LINES: {detail}", pytrace=False)
    missing = _missing_names(lines[0], names)
    if missing:
        pytest.fail(f"UNNAMED: needs {', '.join(missing)}; {detail}", pytrace=False)
    if out:
        pytest.fail(f"STDOUT: {detail}", pytrace=False)
    if created:
        pytest.fail(f"FILES: {detail}", pytrace=False)


# --------------------------------------------------------------------------------------
# A tiny TOML writer (tomllib only reads).

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_string(text: str) -> str:
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.match(key) else _toml_string(key)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        inner = ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items())
        return "{" + inner + "}"
    raise TypeError(f"no TOML for {value!r}")


def toml_dumps(table: Mapping[str, Any]) -> str:
    """A TOML document for ``table``: values first, then one ``[a.b]`` section per table."""
    lines: list[str] = []

    def emit(node: Mapping[str, Any], prefix: tuple[str, ...]) -> None:
        for key, value in node.items():
            if not isinstance(value, Mapping):
                lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
        for key, value in node.items():
            if isinstance(value, Mapping):
                path = (*prefix, key)
                lines.extend(["", "[" + ".".join(_toml_key(p) for p in path) + "]"])
                emit(value, path)

    emit(table, ())
    return "\n".join(lines) + "\n"


def mutate(base: Mapping[str, Any], changes: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of ``base`` with ``changes`` ({"a.b.c": value or DELETE}) applied."""
    table = copy.deepcopy(dict(base))
    for path, value in changes.items():
        keys = path.split(".")
        node = table
        for key in keys[:-1]:
            if not isinstance(node.get(key), dict):
                node[key] = {}
            node = node[key]
        if value is DELETE:
            node.pop(keys[-1], None)
        else:
            node[keys[-1]] = copy.deepcopy(value)
    return table


# --------------------------------------------------------------------------------------
# Base scenarios: each valid on its own (test_base_scenarios_are_accepted), so that a
# case differs from a valid input only by its one bad change.

ROAD_CSV = "distance_m,height_m\n0,0\n1,0.01\n2,0.0\n3,-0.01\n4,0\n5,0\n"
ROAD3_CSV = "distance_m,left_m,right_m\n0,0,0\n1,0.01,0\n2,0,0.01\n3,-0.01,0\n4,0,0\n5,0,0\n"
#: Files every scenario case finds in its working directory.
STANDARD_FILES = (("road.csv", ROAD_CSV), ("road3.csv", ROAD3_CSV))

QUARTER = {
    "name": "hostile",
    "vehicle": {"model": "quarter_car"},
    "road": {"type": "flat"},
    "controller": {"name": "passive"},
    "sim": {"duration_s": 0.05, "control_rate_hz": 1000.0},
}
FULL = mutate(QUARTER, {"vehicle.model": "full_car"})
BUMP = {"type": "bump", "height_m": 0.1, "length_m": 5.0, "speed_m_per_s": 12.5, "start_s": 0.0}
CONSTANT_DELAY = {"type": "constant", "delay_s": 0.01}

CONTEXTS: dict[str, dict[str, Any]] = {
    "quarter": QUARTER,
    "half": mutate(QUARTER, {"vehicle.model": "half_car"}),
    "full": FULL,
    "bump": mutate(QUARTER, {"road": BUMP}),
    "sine": mutate(
        QUARTER,
        {"road": {"type": "sine", "amplitude_m": 0.01, "frequency_hz": 3.0, "phase_rad": 0.0}},
    ),
    "step": mutate(
        QUARTER, {"road": {"type": "step", "height_m": 0.05, "start_s": 0.01, "rise_time_s": 0.02}}
    ),
    "csv": mutate(QUARTER, {"road": {"type": "csv", "path": "road.csv", "speed_m_per_s": 10.0}}),
    "csv_tracks": mutate(
        FULL, {"road": {"type": "csv", "path": "road3.csv", "speed_m_per_s": 10.0}}
    ),
    "iso": mutate(
        QUARTER,
        {
            "road": {
                "type": "iso8608",
                "road_class": "C",
                "speed_m_per_s": 20.0,
                "seed": 1,
                "n_min_cycles_per_m": 0.011,
                "n_max_cycles_per_m": 2.83,
                "n_components": 100,
                "fade_in_s": 0.0,
            }
        },
    ),
    "full_sine": mutate(
        FULL,
        {"road": {"type": "sine", "amplitude_m": 0.01, "frequency_hz": 3.0, "speed_m_per_s": 10.0}},
    ),
    "full_tracks": mutate(FULL, {"road": {"left": BUMP, "right": {"type": "flat"}}}),
    "constant": mutate(QUARTER, {"delay": CONSTANT_DELAY}),
    "sinusoidal": mutate(
        QUARTER,
        {
            "delay": {
                "type": "sinusoidal",
                "mean_s": 0.015,
                "amplitude_s": 0.01,
                "frequency_hz": 0.5,
                "phase_rad": 0.0,
            }
        },
    ),
    "steps": mutate(
        QUARTER, {"delay": {"type": "steps", "times_s": [0.0, 0.02], "delays_s": [0.01, 0.02]}}
    ),
    "corner_delays": mutate(
        FULL,
        {
            "delay": {
                "fl": CONSTANT_DELAY,
                "fr": CONSTANT_DELAY,
                "rl": {"type": "none"},
                "rr": {"type": "none"},
            }
        },
    ),
    "dist_sine": mutate(
        QUARTER,
        {
            "vehicle.disturbance": {
                "type": "sinusoidal",
                "amplitude_N": 10.0,
                "frequency_hz": 1.0,
                "phase_rad": 0.0,
            }
        },
    ),
    "dist_coulomb": mutate(
        QUARTER,
        {
            "vehicle.disturbance": {
                "type": "coulomb",
                "force_N": 10.0,
                "smoothing_velocity_m_per_s": 0.01,
            }
        },
    ),
    "smc": mutate(QUARTER, {"controller.name": "smc", "delay": CONSTANT_DELAY}),
    "hinf": mutate(QUARTER, {"controller.name": "hinf"}),
    "lqr": mutate(QUARTER, {"controller.name": "lqr"}),
    "skyhook": mutate(QUARTER, {"controller.name": "skyhook"}),
    "estimate": mutate(
        QUARTER,
        {
            "controller.name": "smc",
            "delay": CONSTANT_DELAY,
            "controller.delay_estimate": {"type": "constant", "delay_s": 0.01},
        },
    ),
    "sim_all": mutate(
        QUARTER,
        {
            "sim": {
                "duration_s": 0.05,
                "control_rate_hz": 1000.0,
                "timestep_s": 0.001,
                "integrator": "rk4",
                "split_at_jumps": True,
                "locate_damper_kinks": False,
                "force_limit_N": 5000.0,
                "max_displacement_m": 10.0,
                "max_velocity_m_per_s": 1000.0,
                "max_force_N": 1e9,
                "metrics_window_s": [0.0, 0.05],
            }
        },
    ),
    "options_all": mutate(
        QUARTER,
        {
            "controller.name": "smc",
            "controller.nominal": {"m_s": 600.0, "fl": {"k_s1": 18000.0}},
            "controller.options": {
                "smc": {
                    "k1": 1.0,
                    "k2": 1.0,
                    "k3": 1.0,
                    "k4": 1.0,
                    "boundary_layer": 0.01,
                    "z4_zu_sign": -1.0,
                },
                "hinf": {"suboptimality": 1.05},
                "lqr": {"travel_limit_m": 0.08},
                "skyhook": {"damping_ratio": 0.5},
            },
        },
    ),
    "vehicle_all": mutate(
        FULL,
        {
            "vehicle.m_s": 1200.0,
            "vehicle.k_s1_fl": 31000.0,
            "vehicle.k_arb_f": 1000.0,
            "vehicle.rl": {"m_u": 50.0},
        },
    ),
}


@pytest.fixture(scope="module", autouse=True)
def _compiled_once(tmp_path_factory):
    """Run every base scenario once before the cases, outside their timeouts: on a cold
    numba cache the first run compiles the driver (51.7 s wall on this machine, measured),
    and the per-case timeouts are there to catch hangs in the code under test, not that."""
    root = tmp_path_factory.mktemp("compile")
    _make_files(root, STANDARD_FILES)
    previous = Path.cwd()
    os.chdir(root)
    try:
        for name, table in sorted(CONTEXTS.items()):
            (root / "s.toml").write_text(toml_dumps(table), encoding="utf-8")
            out, err = io.StringIO(), io.StringIO()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = main(["run", "s.toml", "--json", "--quiet"])
            assert code == 0, f"base scenario {name!r}: exit {code}; {err.getvalue()[-500:]}"
    finally:
        os.chdir(previous)


@dataclasses.dataclass(frozen=True)
class Case:
    """One bad input: the command, what it must name, and the files it needs.

    ``table`` is written to ``s.toml`` and ``description`` to ``car.toml`` in the case's
    working directory; ``files`` maps names to contents (str, bytes, `DIR` or `FIFO`).
    """

    id: str
    argv: tuple[str, ...]
    names: tuple[Any, ...]
    table: Mapping[str, Any] | None = None
    description: Mapping[str, Any] | None = None
    files: tuple[tuple[str, Any], ...] = ()
    timeout_s: int = CASE_TIMEOUT_S
    outside: tuple[str, ...] = ()
    no_viewer: bool = False


def scenario_case(
    case_id: str,
    table: Mapping[str, Any],
    *names: Any,
    files: Sequence[tuple[str, Any]] = (),
    args: Sequence[str] = (),
    timeout_s: int = CASE_TIMEOUT_S,
) -> Case:
    return Case(
        case_id,
        ("run", "s.toml", *args),
        names,
        table=table,
        files=tuple(files),
        timeout_s=timeout_s,
    )


def _make_files(root: Path, files: Sequence[tuple[str, Any]]) -> list[Path]:
    """Create the case's files; returns the FIFOs."""
    fifos = []
    for name, content in files:
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if content is DIR:
            path.mkdir()
        elif content is FIFO:
            os.mkfifo(path)
            fifos.append(path)
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")
    return fifos


def run_case(case: Case, capsys, monkeypatch) -> None:
    root = Path.cwd()
    files = list(STANDARD_FILES) + list(case.files)
    if case.table is not None:
        files.append(("s.toml", toml_dumps(case.table)))
    if case.description is not None:
        files.append(("car.toml", toml_dumps(case.description)))
    fifos = _make_files(root, files)
    if case.no_viewer:

        def no_viewer(*args, **kwargs):
            raise AssertionError(f"VIEWER STARTED: {args[0] if args else kwargs}")

        monkeypatch.setattr(subprocess, "Popen", no_viewer)
    with _fifo_unblocker(fifos, case.timeout_s + 2):
        expect_rejected(
            case.argv, case.names, capsys, timeout_s=case.timeout_s, outside=case.outside
        )


def _ids(cases: Sequence[Case]) -> list[Case]:
    ids = [c.id for c in cases]
    duplicates = {i for i in ids if ids.count(i) > 1}
    assert not duplicates, f"duplicate case ids: {sorted(duplicates)}"
    return list(cases)


def _params(cases: Sequence[Case]):
    return pytest.mark.parametrize("case", _ids(cases), ids=lambda c: c.id)


# --------------------------------------------------------------------------------------
# Group 1: scenario files.

LONG_NAME = "x" * 295 + ".toml"  # 300 characters: beyond NAME_MAX (255)
LONG_PATH = "/".join(["d" * 200] * 25) + "/s.toml"  # beyond PATH_MAX (4096)
NESTED_ARRAYS = "a = " + "[" * 5000 + "]" * 5000 + "\n"
NESTED_TABLES = "a = " + "{b = " * 5000 + "1" + "}" * 5000 + "\n"
VALID_TEXT = toml_dumps(QUARTER)


def _file_cases() -> list[Case]:
    def file_case(case_id: str, content: Any, name: str = "bad.toml", *names: Any) -> Case:
        return Case(case_id, ("run", name), names or (name,), files=((name, content),))

    return [
        file_case("latin-1 text", "name = 'Straße'\n".encode("latin-1")),
        file_case("invalid utf-8 bytes", b'name = "\xff\xfe\xfa"\n'),
        file_case("utf-16 with bom", VALID_TEXT.encode("utf-16")),
        file_case("binary bytes", bytes(range(256)) * 8),
        file_case("nul byte in a string", b'name = "a\x00b"\n'),
        file_case("gzip bytes", b"\x1f\x8b\x08\x00" + bytes(64)),
        file_case("empty file", ""),
        file_case("only whitespace", "\n \n\t\n"),
        file_case("only comments", "# a scenario\n# with nothing in it\n"),
        file_case("invalid toml: bare equals", "= 1\n"),
        file_case("invalid toml: open table header", "[sim\nduration_s = 1.0\n"),
        file_case("invalid toml: missing value", "[sim]\nduration_s = \n"),
        file_case("invalid toml: duplicate key", "name = 'a'\nname = 'b'\n"),
        file_case("invalid toml: duplicate table", "[sim]\n[sim]\n"),
        file_case("invalid toml: unterminated string", 'name = "abc\n'),
        file_case("deeply nested arrays", NESTED_ARRAYS),
        file_case("deeply nested inline tables", NESTED_TABLES),
        file_case("deeply nested table header", "[" + ".".join(["a"] * 5000) + "]\nx = 1\n"),
        file_case(
            "integer literal of 5000 digits",
            VALID_TEXT + "[vehicle.fl]\nk_s1 = 1" + "0" * 5000 + "\n",
            "bad.toml",
            ("bad.toml", "k_s1"),
        ),
        Case("300-character file name", ("run", LONG_NAME), ("x" * 16,)),
        Case("path beyond PATH_MAX", ("run", LONG_PATH), (("s.toml", "d" * 16),)),
        Case("missing file", ("run", "missing.toml"), ("missing.toml",)),
        Case("missing folder", ("run", "nodir/s.toml"), ("nodir",)),
        file_case("a directory", DIR, "dir.toml"),
        file_case("a fifo", FIFO, "fifo.toml"),
        Case("a symlink to /dev/zero", ("run", "zero.toml"), ("zero.toml",)),
        file_case("wrong suffix .txt", VALID_TEXT, "scenario.txt"),
        file_case("wrong suffix .json", json.dumps(QUARTER), "scenario.json"),
        file_case("no suffix", VALID_TEXT, "scenario"),
        Case("unknown bundled name", ("run", "paper-9"), ("paper-9",)),
        Case("empty argument", ("run", ""), ("scenario",)),
    ]


@_params(_file_cases())
def test_scenario_file(case, capsys, monkeypatch):
    if case.id == "a symlink to /dev/zero":
        os.symlink("/dev/zero", "zero.toml")
    run_case(case, capsys, monkeypatch)


# --------------------------------------------------------------------------------------
# Group 2a: every key of every scenario table, with values it must refuse.

_NUMBER_BAD = (
    ("bool", True),
    ("string", "1.0"),
    ("list", [1.0]),
    ("table", {"value": 1.0}),
    ("nan", NAN),
    ("inf", INF),
)
BAD_VALUES: dict[str, tuple[tuple[str, Any], ...]] = {
    "number": _NUMBER_BAD,
    "positive": (*_NUMBER_BAD, ("zero", 0.0), ("negative", -1.0)),
    "nonnegative": (*_NUMBER_BAD, ("negative", -1.0)),
    "integer": (
        ("bool", True),
        ("float", 1.5),
        ("integral float", 7.0),
        ("string", "7"),
        ("list", [7]),
        ("table", {"value": 7}),
        ("nan", NAN),
    ),
    "string": (("int", 1), ("bool", True), ("list", ["C"]), ("table", {"value": "C"})),
    "bool": (
        ("string no", "no"),
        ("string false", "false"),
        ("int", 1),
        ("float", 0.0),
        ("list", [True]),
        ("table", {"value": True}),
    ),
    "numbers": (
        ("string", "0, 0.02"),
        ("scalar", 0.02),
        ("bools", [True, False]),
        ("strings", ["0", "0.02"]),
        ("nan", [NAN, 0.02]),
        ("inf", [0.0, INF]),
        ("nested", [[0.0], [0.02]]),
        ("table", {"value": [0.0, 0.02]}),
    ),
    "gain": (
        ("string", "1, 2, 3, 4"),
        ("scalar", 1.0),
        ("three numbers", [1.0, 2.0, 3.0]),
        ("bools", [True, False, True, False]),
        ("nan", [NAN, 0.0, 0.0, 0.0]),
        ("nested", [[1.0, 2.0, 3.0, 4.0]]),
        ("table", {"value": [1.0, 2.0, 3.0, 4.0]}),
    ),
}

#: (context, key path, kind, the name the message must hold, other changes)
KEYS: list[tuple[str, str, str, str, dict[str, Any]]] = []


def _key(context: str, path: str, kind: str, name: str | None = None, **also: Any) -> None:
    KEYS.append((context, path, kind, name or path.rsplit(".", 1)[-1], also))


for _k in ("m_s", "m_u", "k_s1", "k_f", "i_pitch", "i_roll", "i_yaw"):
    _key("quarter", f"vehicle.{_k}", "positive")
for _k in ("b_e", "b_c", "b_f"):
    _key("quarter", f"vehicle.{_k}", "nonnegative")
_key("quarter", "vehicle.k_n1", "number")
_key("quarter", "vehicle.k_s1_fl", "positive", "k_s1")
_key("quarter", "vehicle.fl.k_s1", "positive")
_key("quarter", "vehicle.fl.b_e", "nonnegative")
_key("half", "vehicle.i_pitch", "positive")
_key("half", "vehicle.k_s1_r", "positive", "k_s1")
_key("full", "vehicle.k_arb_f", "nonnegative")
_key("full", "vehicle.k_s1_rr", "positive", "k_s1")
_key("full", "vehicle.rl.m_u", "positive")
for _k in ("amplitude_N", "frequency_hz", "phase_rad"):
    _key("dist_sine", f"vehicle.disturbance.{_k}", "number")
_key("dist_coulomb", "vehicle.disturbance.force_N", "nonnegative")
_key("dist_coulomb", "vehicle.disturbance.smoothing_velocity_m_per_s", "positive")
_key("bump", "road.height_m", "number")
_key("bump", "road.length_m", "positive")
_key("bump", "road.speed_m_per_s", "positive")
_key("bump", "road.speed_km_per_h", "positive", **{"road.speed_m_per_s": DELETE})
_key("bump", "road.start_s", "number")
for _k in ("amplitude_m", "frequency_hz", "phase_rad"):
    _key("sine", f"road.{_k}", "number")
_key("step", "road.height_m", "number")
_key("step", "road.start_s", "number")
_key("step", "road.rise_time_s", "nonnegative")  # 0 is a true step
_key("csv", "road.path", "string")
_key("csv", "road.speed_m_per_s", "positive")
_key("csv", "road.speed_km_per_h", "positive", **{"road.speed_m_per_s": DELETE})
_key("csv_tracks", "road.speed_m_per_s", "positive")
_key("iso", "road.road_class", "string")
_key("iso", "road.speed_m_per_s", "positive")
_key("iso", "road.seed", "integer")
_key("iso", "road.n_min_cycles_per_m", "positive")
_key("iso", "road.n_max_cycles_per_m", "positive")
_key("iso", "road.n_components", "integer")
_key("iso", "road.fade_in_s", "nonnegative")
_key("full_sine", "road.speed_m_per_s", "positive")
_key("full_tracks", "road.left.height_m", "number")
_key("full_tracks", "road.left.length_m", "positive")
_key("full_tracks", "road.right.type", "string", "type")
_key("constant", "delay.delay_s", "nonnegative")
_key("sinusoidal", "delay.mean_s", "nonnegative")
for _k in ("amplitude_s", "frequency_hz", "phase_rad"):
    _key("sinusoidal", f"delay.{_k}", "number")
_key("steps", "delay.times_s", "numbers")
_key("steps", "delay.delays_s", "numbers")
_key("corner_delays", "delay.fl.delay_s", "nonnegative")
_key("estimate", "controller.delay_estimate.delay_s", "nonnegative", "delay_estimate")
_key("smc", "controller.nominal.m_s", "positive")
_key("smc", "controller.nominal.k_f", "positive")
_key("smc", "controller.nominal.fl.b_e", "nonnegative")
for _k in ("k1", "k2", "k3", "k4", "z4_zu_sign"):
    _key("smc", f"controller.options.smc.{_k}", "number")
_key("smc", "controller.options.smc.boundary_layer", "nonnegative")
_key("smc", "controller.options.smc.delay_estimate_s", "nonnegative")
_key("hinf", "controller.options.hinf.suboptimality", "number")
_key("hinf", "controller.options.hinf.gain", "gain")
_LIMITS = (
    "acceleration_limit_m_per_s2",
    "travel_limit_m",
    "tyre_deflection_limit_m",
    "force_ref_N",
)
for _k in _LIMITS:
    _key("hinf", f"controller.options.hinf.{_k}", "positive")
    _key("lqr", f"controller.options.lqr.{_k}", "positive")
for _k in ("c_sky_N_s_per_m", "damping_ratio", "c_ground_N_s_per_m"):
    _key("skyhook", f"controller.options.skyhook.{_k}", "nonnegative")
for _k in (
    "duration_s",
    "control_rate_hz",
    "timestep_s",
    "force_limit_N",
    "max_displacement_m",
    "max_velocity_m_per_s",
    "max_force_N",
):
    _key("quarter", f"sim.{_k}", "positive")
_key("quarter", "sim.integrator", "string")
_key("quarter", "sim.split_at_jumps", "bool")
_key("quarter", "sim.locate_damper_kinks", "bool")
for _k in ("heave_m", "heave_dot_m_per_s", "zu_m", "zu_dot_m_per_s", "zu_fl_m"):
    _key("quarter", f"initial.{_k}", "number")
_key("half", "initial.pitch_rad", "number")
_key("half", "initial.zu_dot_r_m_per_s", "number")
_key("full", "initial.roll_dot_rad_per_s", "number")
_key("full", "initial.rr.zu_m", "number", "zu_m")


def _key_cases() -> list[Case]:
    cases = []
    for context, path, kind, name, also in KEYS:
        for label, value in BAD_VALUES[kind]:
            table = mutate(CONTEXTS[context], {**also, path: value})
            cases.append(scenario_case(f"{context}:{path}={label}", table, name))
    return cases


@_params(_key_cases())
def test_scenario_key_value(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


# --------------------------------------------------------------------------------------
# Group 2a': every numeric key against its physical range (issue 20; the ranges are our
# choice, `qcar_mj.physical_ranges`): a value of the right type and sign that no car has
# (10 x the upper bound, a tenth of a positive lower bound, ±1e300) is refused naming the
# key, and where the range check is the one that answers, its upper bound is in the line.

#: (context, key path, key of RANGES, the name the message must hold, whether the line
#: for a value above the range shows the range (False where another check answers
#: first: a rate bound, the run's size, n_min < n_max), other changes)
RANGED: list[tuple[str, str, str, str, bool, dict[str, Any]]] = []


def _ranged(context: str, path: str, key: str, name: str | None = None, *,
            shows_range: bool = True, **also: Any) -> None:  # fmt: skip
    RANGED.append((context, path, key, name or path.rsplit(".", 1)[-1], shows_range, also))


for _k in ("m_s", "m_u", "k_s1", "k_n1", "b_e", "b_c", "k_f", "b_f"):
    _ranged("quarter", f"vehicle.{_k}", _k)
_ranged("quarter", "vehicle.fl.k_s1", "k_s1")
_ranged("quarter", "vehicle.k_s1_fl", "k_s1", "k_s1")
_ranged("half", "vehicle.i_pitch", "i_pitch")
_ranged("full", "vehicle.i_roll", "i_roll")
_ranged("full", "vehicle.i_yaw", "i_yaw")
_ranged("full", "vehicle.k_arb_f", "k_arb", "k_arb_f")
_ranged("full", "vehicle.rr.k_f", "k_f")
_ranged("smc", "controller.nominal.k_s1", "k_s1")
_ranged("smc", "controller.nominal.m_s", "m_s")
for _k in ("amplitude_N", "frequency_hz", "phase_rad"):
    _ranged("dist_sine", f"vehicle.disturbance.{_k}", f"disturbance.{_k}")
for _k in ("force_N", "smoothing_velocity_m_per_s"):
    _ranged("dist_coulomb", f"vehicle.disturbance.{_k}", f"disturbance.{_k}")
_ranged("quarter", "sim.duration_s", "sim.duration_s", shows_range=False)  # max_samples
_ranged("quarter", "sim.control_rate_hz", "sim.control_rate_hz", shows_range=False)
_ranged("quarter", "sim.timestep_s", "sim.timestep_s")
_ranged("quarter", "sim.force_limit_N", "sim.force_limit_N")
for _k in ("height_m", "length_m", "speed_m_per_s", "start_s"):
    _ranged("bump", f"road.{_k}", f"road.{_k}")
_ranged("bump", "road.speed_km_per_h", "road.speed_m_per_s", **{"road.speed_m_per_s": DELETE})
for _k in ("amplitude_m", "frequency_hz", "phase_rad"):
    _ranged("sine", f"road.{_k}", f"road.{_k}")
for _k in ("height_m", "start_s", "rise_time_s"):
    _ranged("step", f"road.{_k}", f"road.{_k}")
_ranged("csv", "road.speed_m_per_s", "road.speed_m_per_s")
_ranged("full_sine", "road.speed_m_per_s", "road.speed_m_per_s")
_ranged("full_tracks", "road.left.height_m", "road.height_m")
_ranged("iso", "road.speed_m_per_s", "road.speed_m_per_s")
_ranged("iso", "road.n_min_cycles_per_m", "road.n_min_cycles_per_m", shows_range=False)
_ranged("iso", "road.n_max_cycles_per_m", "road.n_max_cycles_per_m")
_ranged("iso", "road.fade_in_s", "road.fade_in_s")
_ranged("constant", "delay.delay_s", "delay.delay_s")
_ranged("corner_delays", "delay.fl.delay_s", "delay.delay_s")
_ranged("estimate", "controller.delay_estimate.delay_s", "delay.delay_s")
_ranged("sinusoidal", "delay.mean_s", "delay.mean_s")
# above 10 s the amplitude exceeds the mean (an earlier check), and the frequency the
# rate bound
_ranged("sinusoidal", "delay.amplitude_s", "delay.amplitude_s", shows_range=False)
_ranged("sinusoidal", "delay.frequency_hz", "delay.frequency_hz", shows_range=False)
_ranged("sinusoidal", "delay.phase_rad", "delay.phase_rad")
_ranged("smc", "controller.options.smc.delay_estimate_s", "delay.delay_s", "delay_estimate_s",
        **{"delay": DELETE})  # fmt: skip
for _k in _LIMITS:  # the design limits, shared by hinf, hinf-delay and lqr
    _ranged("hinf", f"controller.options.hinf.{_k}", f"options.{_k}")
    _ranged("lqr", f"controller.options.lqr.{_k}", f"options.{_k}")
_ranged("hinf", "controller.options.hinf.suboptimality", "options.suboptimality")
for _k in ("c_sky_N_s_per_m", "damping_ratio", "c_ground_N_s_per_m"):
    _ranged("skyhook", f"controller.options.skyhook.{_k}", f"options.{_k}")
for _k, _unit in (("heave_m", "m"), ("heave_dot_m_per_s", "m_per_s"), ("zu_fl_m", "m")):
    _ranged("quarter", f"initial.{_k}", f"initial.{_unit}")
_ranged("half", "initial.pitch_rad", "initial.rad")
_ranged("full", "initial.roll_dot_rad_per_s", "initial.rad_per_s")
_ranged("full", "initial.rr.zu_m", "initial.m", "zu_m")


def _outside(low: float, high: float) -> tuple[tuple[str, float], ...]:
    """Values outside [low, high]: above it, below it, and the issue's ±1e300."""
    below = low / 10.0 if low > 0 else (10.0 * low if low < 0 else -1.0)
    return (("above", 10.0 * high), ("below", below), ("1e300", 1e300), ("-1e300", -1e300))


def _range_cases() -> list[Case]:
    from qcar_mj.physical_ranges import RANGES

    cases = []
    for context, path, key, name, shows_range, also in RANGED:
        allowed = RANGES[key]
        for label, value in _outside(allowed.low, allowed.high):
            names = (name, f"{allowed.high:g}") if label == "above" and shows_range else (name,)
            table = mutate(CONTEXTS[context], {**also, path: value})
            cases.append(scenario_case(f"{context}:{path}={label}", table, *names))
    for path in ("delay.delays_s", "delay.times_s"):
        table = mutate(CONTEXTS["steps"], {path: [0.0, 1e300]})
        cases.append(scenario_case(f"steps:{path}=1e300", table, path.rsplit(".")[-1]))
    return cases


@_params(_range_cases())
def test_scenario_value_outside_its_physical_range(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


#: Delays no shorter than the run (issue 20): the actuator (or the controller's estimate)
#: would reach only commands from before the start. Each is within the 10 s range, so the
#: run-length check is the one that answers; the line names the key and duration_s.
RUN_LENGTH_CASES = [
    scenario_case(f"longer than the run: {case_id}", mutate(QUARTER, changes), *names)
    for case_id, changes, names in (
        ("constant = duration", {"delay": {"type": "constant", "delay_s": 0.05}},
         ("[delay]", "delay_s", "duration_s")),
        ("constant 5 s", {"delay": {"type": "constant", "delay_s": 5.0}},
         ("[delay]", "delay_s", "duration_s")),
        ("sinusoidal max", {"delay": {"type": "sinusoidal", "mean_s": 0.03,
                                      "amplitude_s": 0.02, "frequency_hz": 0.5}},
         ("[delay]", "mean_s + |amplitude_s|", "duration_s")),
        ("steps max", {"delay": {"type": "steps", "times_s": [0.0, 0.02],
                                 "delays_s": [0.01, 0.06]}},
         ("[delay]", "delays_s[1]", "duration_s")),
        ("one corner", {"vehicle.model": "full_car", "delay": {
            "fl": CONSTANT_DELAY, "fr": CONSTANT_DELAY, "rl": {"type": "none"},
            "rr": {"type": "constant", "delay_s": 0.1}}},
         ("[delay.rr]", "delay_s", "duration_s")),
        ("estimate table 2 s", {"controller.name": "smc",
                                "controller.delay_estimate": {"type": "constant", "delay_s": 2.0}},
         ("[controller] delay_estimate", "delay_s", "duration_s")),
        # the issue's case: an SMC estimate of 2 s and a plant without delay
        ("smc delay_estimate_s 2 s", {"controller.name": "smc",
                                      "controller.options.smc.delay_estimate_s": 2.0},
         ("delay_estimate_s", "duration_s")),
    )
]  # fmt: skip


@_params(RUN_LENGTH_CASES)
def test_a_delay_no_shorter_than_the_run_is_refused(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


def test_every_range_key_has_a_case_and_the_bounds_themselves_are_allowed():
    from qcar_mj.errors import InputError
    from qcar_mj.physical_ranges import RANGES, check_range

    scenario_keys = {k for k in RANGES if "." in k}
    vehicle_keys = {k for k in RANGES if "." not in k} - {"x_m", "y_m"}  # description cases
    tested = {key for _, _, key, _, _, _ in RANGED} | {"delay.delays_s", "delay.times_s"}
    tested |= {"drawing.length_m"}  # the description cases (test_vehicle_description)
    assert scenario_keys | vehicle_keys <= tested, sorted((scenario_keys | vehicle_keys) - tested)
    for key, allowed in RANGES.items():
        assert allowed.low < allowed.high, key
        assert check_range(key, allowed.low) == allowed.low
        assert check_range(key, allowed.high) == allowed.high
        for outside in (math.nextafter(allowed.low, -INF), math.nextafter(allowed.high, INF)):
            with pytest.raises(InputError, match=re.escape(f"{key} = {outside!r}")):
                check_range(key, outside)


# --------------------------------------------------------------------------------------
# Group 2b: the tables: their types, unknown and misspelt keys, missing keys, values that
# contradict each other, controller options, metrics windows and delay estimates.


def _table_cases() -> list[Case]:
    c = CONTEXTS
    cases: list[Case] = []

    def add(case_id: str, context: str, changes: Mapping[str, Any], *names: Any, **kw) -> None:
        cases.append(scenario_case(case_id, mutate(c[context], changes), *names, **kw))

    # top level
    for label, value in (("table", {"value": "x"}), ("list", ["x"]), ("int", 1), ("bool", True)):
        add(f"name={label}", "quarter", {"name": value}, "name")
        add(f"description={label}", "quarter", {"description": value}, "description")
    add("unknown top-level key nmae", "quarter", {"nmae": "x"}, "nmae")
    add("unknown top-level key Name", "quarter", {"Name": "x"}, "Name")
    add("unknown table [simulation]", "quarter", {"simulation": {"duration_s": 0.05}}, "simulation")
    add("unknown table [vehicles]", "quarter", {"vehicles": {"model": "full_car"}}, "vehicles")
    add("unknown table [Sim]", "quarter", {"Sim": {"duration_s": 0.05}}, "Sim")
    for table, label, value in (
        ("vehicle", "string", "full_car"),
        ("vehicle", "int", 1),
        ("road", "string", "bump"),
        ("road", "list", []),
        ("road", "int", 1),
        ("delay", "string", "constant"),
        ("delay", "list", []),
        ("delay", "number", 0.01),
        ("controller", "string", "smc"),
        ("controller", "list", []),
        ("sim", "bool", True),
        ("sim", "list", []),
    ):
        add(f"[{table}]={label}", "quarter", {table: value}, table)
    for label, value in (
        ("int", 5),
        ("string", "coulomb"),
        ("list", []),
        ("bool", True),
        ("list of tables", [{"type": "none"}]),
    ):
        add(
            f"[vehicle.disturbance]={label}",
            "quarter",
            {"vehicle.disturbance": value},
            "disturbance",
        )

    # `type` keys
    for table, context, unknown in (
        ("road", "bump", "bumpy"),
        ("delay", "constant", "linear"),
        ("vehicle.disturbance", "dist_sine", "sine"),
    ):
        for label, value in (
            ("list", ["x"]),
            ("table", {"value": "x"}),
            ("int", 1),
            ("bool", True),
            ("unknown", unknown),
            ("empty", ""),
        ):
            add(f"{table}.type={label}", context, {f"{table}.type": value}, "type")
        add(
            f"{table}.type missing",
            context,
            {f"{table}.type": DELETE},
            ("type", "delay_s", "height_m", "amplitude_N"),
        )
    add("road.type is a list of one known type", "bump", {"road.type": ["bump"]}, "type")
    add("delay.type is a list of one known type", "constant", {"delay.type": ["constant"]}, "type")

    # unknown and misspelt keys, in every table
    for case_id, context, path, name in (
        ("[vehicle] m_ss", "quarter", "vehicle.m_ss", "m_ss"),
        ("[vehicle] ks1", "quarter", "vehicle.ks1", "ks1"),
        ("[vehicle] M_s", "quarter", "vehicle.M_s", "M_s"),
        ("[vehicle] model_path", "quarter", "vehicle.model_path", "model_path"),
        ("[vehicle] k_s1_zz (no such corner)", "quarter", "vehicle.k_s1_zz", "zz"),
        ("[vehicle] k_arb_f on a quarter car", "quarter", "vehicle.k_arb_f", "k_arb_f"),
        ("[vehicle] k_arb_z (no such axle)", "full", "vehicle.k_arb_z", "k_arb_z"),
        ("[vehicle.fl] k_s", "quarter", "vehicle.fl.k_s", "k_s"),
        ("[vehicle.fl] model", "quarter", "vehicle.fl.model", "model"),
        ("[vehicle.zz] (no such corner)", "quarter", "vehicle.zz.k_s1", "zz"),
        ("[vehicle.rr] on a quarter car", "quarter", "vehicle.rr.k_s1", "rr"),
        (
            "[vehicle.disturbance] amplitude",
            "dist_sine",
            "vehicle.disturbance.amplitude",
            "amplitude",
        ),
        (
            "[vehicle.disturbance] sinusoidal with force_N",
            "dist_sine",
            "vehicle.disturbance.force_N",
            "force_N",
        ),
        (
            "[vehicle.disturbance] coulomb with frequency_hz",
            "dist_coulomb",
            "vehicle.disturbance.frequency_hz",
            "frequency_hz",
        ),
        ("[vehicle.disturbance] Type", "dist_sine", "vehicle.disturbance.Type", "Type"),
        ("[road] bump hieght_m", "bump", "road.hieght_m", "hieght_m"),
        ("[road] bump amplitude_m", "bump", "road.amplitude_m", "amplitude_m"),
        ("[road] flat height_m", "quarter", "road.height_m", "height_m"),
        ("[road] iso8608 class", "iso", "road.class", "class"),
        ("[road] csv file", "csv", "road.file", "file"),
        ("[road] step rise_s", "step", "road.rise_s", "rise_s"),
        ("[road] Type", "bump", "road.Type", "Type"),
        ("[road] beside left and right: centre", "full_tracks", "road.centre", "centre"),
        ("[road.left] hieght_m", "full_tracks", "road.left.hieght_m", "hieght_m"),
        ("[road.right] flat height_m", "full_tracks", "road.right.height_m", "height_m"),
        ("[delay] constant delay", "constant", "delay.delay", "delay"),
        ("[delay] constant mean_s", "constant", "delay.mean_s", "mean_s"),
        ("[delay] sinusoidal freq_hz", "sinusoidal", "delay.freq_hz", "freq_hz"),
        ("[delay] steps times", "steps", "delay.times", "times"),
        ("[delay] Type", "constant", "delay.Type", "Type"),
        ("[delay.fl] delay", "corner_delays", "delay.fl.delay", "delay"),
        ("[controller] nmae", "smc", "controller.nmae", "nmae"),
        ("[controller] controller", "smc", "controller.controller", "controller"),
        ("[controller] delay_estimates", "smc", "controller.delay_estimates", "delay_estimates"),
        ("[controller] option", "smc", "controller.option", "option"),
        ("[controller] nominal m_ss", "smc", "controller.nominal.m_ss", "m_ss"),
        ("[controller] nominal model", "smc", "controller.nominal.model", "model"),
        ("[controller] nominal zz (no such corner)", "smc", "controller.nominal.zz.k_s1", "zz"),
        ("[controller] nominal fl.k_s", "smc", "controller.nominal.fl.k_s", "k_s"),
        ("[sim] duraton_s", "quarter", "sim.duraton_s", "duraton_s"),
        ("[sim] Duration_s", "quarter", "sim.Duration_s", "Duration_s"),
        ("[sim] duration", "quarter", "sim.duration", "duration"),
        ("[sim] rate_hz", "quarter", "sim.rate_hz", "rate_hz"),
        ("[sim] timestep", "quarter", "sim.timestep", "timestep"),
        ("[sim] metrics_window", "quarter", "sim.metrics_window", "metrics_window"),
    ):
        add(f"unknown key {case_id}", context, {path: 1.0}, name)

    # missing keys
    for case_id, context, path, name in (
        ("step without height_m", "step", "road.height_m", "height_m"),
        ("step without rise_time_s", "step", "road.rise_time_s", "rise_time_s"),
        ("iso8608 without seed", "iso", "road.seed", "seed"),
        ("iso8608 without road_class", "iso", "road.road_class", "road_class"),
        ("iso8608 without a speed", "iso", "road.speed_m_per_s", "speed"),
        ("csv without path", "csv", "road.path", "path"),
        ("csv without a speed", "csv", "road.speed_m_per_s", "speed"),
        ("constant delay without delay_s", "constant", "delay.delay_s", "delay_s"),
        ("sinusoidal delay without amplitude_s", "sinusoidal", "delay.amplitude_s", "amplitude_s"),
        ("steps delay without delays_s", "steps", "delay.delays_s", "delays_s"),
        ("[road] left without right", "full_tracks", "road.right", "right"),
        ("[delay] per corner without rr", "corner_delays", "delay.rr", "rr"),
        ("sine on a full car without a speed", "full_sine", "road.speed_m_per_s", "speed"),
    ):
        add(f"missing {case_id}", context, {path: DELETE}, name)

    # values that contradict each other, or impossible values
    for case_id, context, changes, name in (
        ("bump with both speeds", "bump", {"road.speed_km_per_h": 45.0}, "speed"),
        ("full-car sine with both speeds", "full_sine", {"road.speed_km_per_h": 36.0}, "speed"),
        ("[road] type beside left and right", "full_tracks", {"road.type": "flat"}, "type"),
        ("[road] left is a string", "full_tracks", {"road.left": "bump"}, "left"),
        ("[road] right is a number", "full_tracks", {"road.right": 1}, "right"),
        (
            "[road.left] is a csv of two tracks",
            "full_tracks",
            {"road.left": {"type": "csv", "path": "road3.csv", "speed_m_per_s": 10.0}},
            ("road3.csv", "left"),
        ),
        ("iso8608 road_class Z", "iso", {"road.road_class": "Z"}, "road_class"),
        ("iso8608 road_class empty", "iso", {"road.road_class": ""}, "road_class"),
        ("iso8608 road_class CC", "iso", {"road.road_class": "CC"}, "road_class"),
        ("iso8608 seed -1", "iso", {"road.seed": -1}, "seed"),
        ("iso8608 n_components 0", "iso", {"road.n_components": 0}, "n_components"),
        ("iso8608 n_components -5", "iso", {"road.n_components": -5}, "n_components"),
        (
            "iso8608 n_min above n_max",
            "iso",
            {"road.n_min_cycles_per_m": 3.0, "road.n_max_cycles_per_m": 1.0},
            ("n_min_cycles_per_m", "n_max_cycles_per_m"),
        ),
        (
            "sinusoidal delay mean below amplitude",
            "sinusoidal",
            {"delay.mean_s": 0.005, "delay.amplitude_s": 0.01},
            ("mean_s", "amplitude_s"),
        ),
        (
            "sinusoidal delay rate >= 1",
            "sinusoidal",
            {"delay.amplitude_s": 0.01, "delay.frequency_hz": 20.0},
            ("frequency_hz", "amplitude_s", "rate"),
        ),
        ("steps delay decreasing times", "steps", {"delay.times_s": [0.02, 0.0]}, "times_s"),
        (
            "steps delay lengths differ",
            "steps",
            {"delay.delays_s": [0.01]},
            ("delays_s", "times_s"),
        ),
        ("steps delay negative delay", "steps", {"delay.delays_s": [0.01, -0.01]}, "delays_s"),
        (
            "steps delay empty lists",
            "steps",
            {"delay.times_s": [], "delay.delays_s": []},
            ("times_s", "delays_s"),
        ),
        ("[delay.rr] on a quarter car", "quarter", {"delay": {"rr": CONSTANT_DELAY}}, "rr"),
        ("[delay] fl is a number", "corner_delays", {"delay.fl": 1}, "fl"),
        ("[delay.fl] type bogus", "corner_delays", {"delay.fl.type": "bogus"}, "bogus"),
        ("[delay.fl] is a list", "corner_delays", {"delay.fl": [CONSTANT_DELAY]}, "fl"),
    ):
        add(case_id, context, changes, name)

    # [vehicle] model
    for label, value in (
        ("int", 1),
        ("bool", True),
        ("list", ["quarter_car"]),
        ("table", {"value": "quarter_car"}),
        ("empty", ""),
        ("unknown name", "no_such_car"),
    ):
        add(f"[vehicle] model={label}", "quarter", {"vehicle.model": value}, "model")

    # [controller] name, options
    for label, value, name in (
        ("int", 1, ("name", "controller")),
        ("bool", True, ("name", "controller")),
        ("list", ["smc"], ("name", "controller")),
        ("table", {"value": "smc"}, ("name", "controller")),
        ("empty", "", ("name", "controller")),
        ("unknown", "foo", "foo"),
    ):
        add(f"[controller] name={label}", "quarter", {"controller.name": value}, name)
    for case_id, context, changes, name in (
        ("options is a string", "smc", {"controller.options": "smc"}, "options"),
        ("options is a number", "smc", {"controller.options": 1}, "options"),
        ("options.smc is a number", "smc", {"controller.options.smc": 1}, "smc"),
        ("options.smc is a string", "smc", {"controller.options.smc": "k1"}, "smc"),
        ("options of an unknown controller", "smc", {"controller.options.smcc.k1": 1.0}, "smcc"),
        ("options.SMC (case)", "smc", {"controller.options.SMC.k1": 1.0}, "SMC"),
        ("smc option k5", "smc", {"controller.options.smc.k5": 1.0}, "k5"),
        ("smc option K1", "smc", {"controller.options.smc.K1": 1.0}, "K1"),
        ("smc z4_zu_sign 0", "smc", {"controller.options.smc.z4_zu_sign": 0.0}, "z4_zu_sign"),
        ("smc z4_zu_sign 2", "smc", {"controller.options.smc.z4_zu_sign": 2.0}, "z4_zu_sign"),
        ("smc z4_zu_sign 0.5", "smc", {"controller.options.smc.z4_zu_sign": 0.5}, "z4_zu_sign"),
        (
            "smc boundary_layer of two",
            "smc",
            {"controller.options.smc.boundary_layer": [0.1, 0.1]},
            "boundary_layer",
        ),
        (
            "smc boundary_layer of four negative",
            "smc",
            {"controller.options.smc.boundary_layer": [-0.1] * 4},
            "boundary_layer",
        ),
        ("hinf option gains", "hinf", {"controller.options.hinf.gains": [1.0] * 4}, "gains"),
        (
            "hinf suboptimality 0.5",
            "hinf",
            {"controller.options.hinf.suboptimality": 0.5},
            "suboptimality",
        ),
        (
            "hinf suboptimality 0",
            "hinf",
            {"controller.options.hinf.suboptimality": 0.0},
            "suboptimality",
        ),
        (
            "hinf gain with suboptimality",
            "hinf",
            {
                "controller.options.hinf.gain": [1.0] * 4,
                "controller.options.hinf.suboptimality": 1.1,
            },
            "suboptimality",
        ),
        (
            "lqr option travel_limit",
            "lqr",
            {"controller.options.lqr.travel_limit": 0.1},
            "travel_limit",
        ),
        ("skyhook option c_sky", "skyhook", {"controller.options.skyhook.c_sky": 1.0}, "c_sky"),
        (
            "skyhook c_sky and damping_ratio",
            "skyhook",
            {
                "controller.options.skyhook.c_sky_N_s_per_m": 1000.0,
                "controller.options.skyhook.damping_ratio": 0.5,
            },
            ("c_sky_N_s_per_m", "damping_ratio"),
        ),
        ("passive option k1", "quarter", {"controller.options.passive.k1": 1.0}, "k1"),
        # options for controllers that are not run (the scenario runs passive)
        ("not run: smc option k5", "quarter", {"controller.options.smc.k5": 1.0}, "k5"),
        ("not run: smc k1 string", "quarter", {"controller.options.smc.k1": "x"}, "k1"),
        (
            "not run: hinf option gains",
            "quarter",
            {"controller.options.hinf.gains": [1.0] * 4},
            "gains",
        ),
        (
            "not run: hinf gain of two",
            "quarter",
            {"controller.options.hinf.gain": [1.0, 2.0]},
            "gain",
        ),
        (
            "not run: lqr option travel_limit",
            "quarter",
            {"controller.options.lqr.travel_limit": 0.1},
            "travel_limit",
        ),
        (
            "not run: lqr travel_limit_m -1",
            "quarter",
            {"controller.options.lqr.travel_limit_m": -1.0},
            "travel_limit_m",
        ),
        (
            "not run: skyhook option c_sky",
            "quarter",
            {"controller.options.skyhook.c_sky": 1.0},
            "c_sky",
        ),
        (
            "not run: skyhook damping_ratio bool",
            "quarter",
            {"controller.options.skyhook.damping_ratio": True},
            "damping_ratio",
        ),
        (
            "not run: options of an unknown controller",
            "quarter",
            {"controller.options.smcc.k1": 1.0},
            "smcc",
        ),
    ):
        add(f"[controller] {case_id}", context, changes, name)
    add(
        "--controller lqr with a misspelt smc option",
        "smc",
        {"controller.options.smc.k5": 1.0},
        "k5",
        args=("--controller", "lqr"),
    )
    add(
        "--controller smc with a misspelt lqr option",
        "quarter",
        {"controller.options.lqr.travel_limit": 0.1},
        "travel_limit",
        args=("--controller", "smc"),
    )
    for label, value in (("string", "m_s = 600"), ("number", 600.0), ("list", [600.0])):
        add(f"[controller] nominal={label}", "smc", {"controller.nominal": value}, "nominal")

    # [sim] integrator and metrics window (the runs are 0.05 s)
    add("[sim] integrator rk5", "quarter", {"sim.integrator": "rk5"}, "integrator")
    add("[sim] integrator empty", "quarter", {"sim.integrator": ""}, "integrator")
    add(
        "[sim] duration not a whole number of periods",
        "quarter",
        {"sim.duration_s": 0.0505},
        "duration_s",
    )
    for label, value in (
        ("after the run", [1.0, 2.0]),
        ("ending after the run", [0.0, 1.0]),
        ("negative start", [-1.0, 0.02]),
        ("reversed", [0.03, 0.01]),
        ("empty", [0.02, 0.02]),
        ("one number", [0.02]),
        ("three numbers", [0.0, 0.01, 0.02]),
        ("a number", 0.02),
        ("strings", ["0", "0.02"]),
        ("booleans", [False, True]),
        ("nan end", [0.0, NAN]),
        ("nan start", [NAN, 0.02]),
        ("inf end", [0.0, INF]),
        ("nested lists", [[0.0], [0.02]]),
        ("table", {"start": 0.0, "end": 0.02}),
        ("string", "0, 0.02"),
    ):
        add(
            f"[sim] metrics_window_s {label}",
            "quarter",
            {"sim.metrics_window_s": value},
            "metrics_window_s",
        )

    # [controller] delay_estimate
    for label, value in (
        ("bool true", True),
        ("bool false", False),
        ("string yes", "yes"),
        ("string True", "True"),
        ("number", 0.01),
        ("list", [0.01]),
        ("type bogus", {"type": "bogus"}),
        ("negative delay", {"type": "constant", "delay_s": -1.0}),
        ("constant without delay_s", {"type": "constant"}),
        ("type is a list", {"type": ["constant"]}),
        ("corner rr the model does not have", {"rr": CONSTANT_DELAY}),
        ("corners fl and rr of a quarter car", {"fl": CONSTANT_DELAY, "rr": CONSTANT_DELAY}),
        ("corner fl is a number", {"fl": 0.01}),
    ):
        add(
            f"[controller] delay_estimate {label}",
            "smc",
            {"controller.delay_estimate": value},
            "delay_estimate",
        )
    add(
        "[controller] delay_estimate per corner without rr (full car)",
        "corner_delays",
        {
            "controller.name": "smc",
            "controller.delay_estimate": {
                "fl": CONSTANT_DELAY,
                "fr": CONSTANT_DELAY,
                "rl": CONSTANT_DELAY,
            },
        },
        "delay_estimate",
    )
    add(
        "[controller] delay_estimate table and smc delay_estimate_s",
        "estimate",
        {"controller.options.smc.delay_estimate_s": 0.02},
        "delay_estimate",
    )
    add(
        "[controller] delay_estimate none and smc delay_estimate_s",
        "smc",
        {"controller.delay_estimate": "none", "controller.options.smc.delay_estimate_s": 0.02},
        "delay_estimate",
    )
    return cases


@_params(_table_cases())
def test_scenario_table(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


# --------------------------------------------------------------------------------------
# Group 3: run sizes beyond any limit; the tool must refuse them before running (the
# limits are the tool's to state).

SIZE_CASES = [
    scenario_case("duration_s 1e9", mutate(QUARTER, {"sim.duration_s": 1e9}), "duration_s"),
    scenario_case("duration_s 1e7", mutate(QUARTER, {"sim.duration_s": 1e7}), "duration_s"),
    scenario_case("duration_s 1e300", mutate(QUARTER, {"sim.duration_s": 1e300}), "duration_s"),
    scenario_case(
        "control_rate_hz 1e7 for 10 s",
        mutate(QUARTER, {"sim.duration_s": 10.0, "sim.control_rate_hz": 1e7}),
        "control_rate_hz",
    ),
    scenario_case(
        "control_rate_hz 1e9 for 1 s",
        mutate(QUARTER, {"sim.duration_s": 1.0, "sim.control_rate_hz": 1e9}),
        "control_rate_hz",
    ),
    scenario_case(
        "control_rate_hz 1e300",
        mutate(QUARTER, {"sim.duration_s": 1.0, "sim.control_rate_hz": 1e300}),
        "control_rate_hz",
    ),
    scenario_case("timestep_s 1e-12", mutate(QUARTER, {"sim.timestep_s": 1e-12}), "timestep_s"),
    scenario_case("timestep_s 1e-10", mutate(QUARTER, {"sim.timestep_s": 1e-10}), "timestep_s"),
    scenario_case("timestep_s 5e-324", mutate(QUARTER, {"sim.timestep_s": 5e-324}), "timestep_s"),
    scenario_case(
        "iso8608 n_components 10**9",
        mutate(CONTEXTS["iso"], {"road.n_components": 10**9}),
        "n_components",
    ),
    scenario_case(
        "iso8608 n_components 2**40",
        mutate(CONTEXTS["iso"], {"road.n_components": 2**40}),
        "n_components",
    ),
    scenario_case(
        "two iso8608 tracks of 10**9 components",
        mutate(
            FULL,
            {
                "road": {
                    "left": {**CONTEXTS["iso"]["road"], "n_components": 10**9},
                    "right": {"type": "flat"},
                }
            },
        ),
        "n_components",
    ),
]


@_params(SIZE_CASES)
def test_run_size_limit(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


# --------------------------------------------------------------------------------------
# Group 4: roads from CSV files.


def _csv_cases() -> list[Case]:
    base = CONTEXTS["csv"]
    cases = []

    def add(case_id: str, name: str, content: Any, *names: Any, table=None) -> None:
        table = table or mutate(base, {"road.path": name})
        files = () if content is None else ((name, content),)
        cases.append(scenario_case(f"csv {case_id}", table, *(names or (name,)), files=files))

    add("missing file", "missing.csv", None)
    add("missing folder", "nodir/road.csv", None, "nodir")
    add("a directory", "roads.csv", DIR)
    add("/dev/zero", "/dev/zero", None)
    add("/dev/null", "/dev/null", None)
    add("a fifo", "fifo.csv", FIFO)
    add("empty file", "empty.csv", "")
    add("header only", "header.csv", "distance_m,height_m\n")
    add("comments only", "comments.csv", "# nothing\n# here\n")
    add("non-numeric cell", "text.csv", ROAD_CSV.replace("0.01", "abc"))
    add("one row", "one.csv", "distance_m,height_m\n0,0\n")
    add("three rows", "three.csv", "0,0\n1,0.01\n2,0\n")
    add("decreasing distances", "decreasing.csv", "0,0\n2,0.01\n1,0\n3,0\n4,0\n")
    add("repeated distance", "repeated.csv", "0,0\n1,0.01\n1,0\n3,0\n4,0\n")
    add("nan cell", "nan.csv", ROAD_CSV.replace("0.01", "nan"))
    add("inf cell", "inf.csv", ROAD_CSV.replace("0.01", "inf"))
    add("overflowing number", "huge.csv", ROAD_CSV.replace("0.01", "1e400"))
    add("one column", "onecol.csv", "0\n1\n2\n3\n4\n")
    add("four columns", "fourcol.csv", "0,0,0,0\n1,0,0,0\n2,0,0,0\n3,0,0,0\n4,0,0,0\n")
    add("rows of different widths", "ragged.csv", "0,0\n1,0.01,0\n2,0\n3,0\n4,0\n")
    add("binary bytes", "binary.csv", bytes(range(256)) * 4)
    add("latin-1 bytes", "latin1.csv", "# Straße\n0,0\n1,0\n2,0\n3,0\n".encode("latin-1"))
    add("semicolons", "semicolon.csv", ROAD_CSV.replace(",", ";"))
    add("empty cell", "emptycell.csv", "0,0\n1,\n2,0\n3,0\n4,0\n")
    add(
        "three columns for one track",
        "road3.csv",
        None,
        "road3.csv",
        table=mutate(CONTEXTS["full_tracks"], {"road.left": {**base["road"], "path": "road3.csv"}}),
    )
    add("empty path", "", None, ("path", "''", '""'))
    add("path with a nul character", "road\x00.csv", None, ("path", "road\x00.csv", "\\x00"))
    add("300-character name", "c" * 296 + ".csv", None, "c" * 16)
    return cases


@_params(_csv_cases())
def test_csv_road(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


# --------------------------------------------------------------------------------------
# Group 5: models: MJCF files given as [vehicle] model, vehicle descriptions for
# `qcar-mj model build`, and `qcar-mj model show`.


def _mjcf(model: str, edit) -> str:
    root = ET.parse(MODELS / f"{model}.xml").getroot()
    edit(root)
    return ET.tostring(root, encoding="unicode")


def _drop(*names: str, prefixes: tuple[str, ...] = ()):
    def edit(root: ET.Element) -> None:
        for parent in list(root.iter()):
            for child in list(parent):
                name = child.get("name", "")
                if name in names or name.startswith(prefixes):
                    parent.remove(child)

    return edit


def _corners_dropped(*corners: str, extra: tuple[str, ...] = ()):
    names = [
        f"{kind}_{c}" for c in corners for kind in ("wheel", "suspension", "actuator", "strut_top")
    ]
    return _drop(*names, *extra, prefixes=tuple(f"{c}_" for c in corners))


def _set(tag: str, which: str | None, /, **attributes: str):
    def edit(root: ET.Element) -> None:
        for element in root.iter(tag):
            if which is None or element.get("name") == which:
                element.attrib.update(attributes)
                if "size" in attributes and attributes["size"] == "":
                    del element.attrib["size"]

    return edit


def _append(parent_tag: str, xml: str):
    def edit(root: ET.Element) -> None:
        parent = root if root.tag == parent_tag else next(root.iter(parent_tag))
        parent.append(ET.fromstring(xml))

    return edit


MJCF_FILES = {
    "two_corners.xml": _mjcf(
        "full_car", _corners_dropped("rl", "rr", extra=("anti_roll_r", "anti_roll_r_k"))
    ),
    "left_side_only.xml": _mjcf(
        "full_car",
        _corners_dropped(
            "fr", "rr", extra=("anti_roll_f", "anti_roll_r", "anti_roll_f_k", "anti_roll_r_k")
        ),
    ),
    "front_only_half.xml": _mjcf("half_car", _corners_dropped("r")),
    "numeric_extra_sized.xml": _mjcf(
        "quarter_car", _set("numeric", "fl_k_s1", size="2", data="18000 5")
    ),
    "numeric_extra.xml": _mjcf("quarter_car", _set("numeric", "fl_k_s1", data="18000 5")),
    "numeric_extra_unsized.xml": _mjcf(
        "quarter_car", _set("numeric", "fl_k_s1", size="", data="18000 5")
    ),
    "numeric_nan.xml": _mjcf("quarter_car", _set("numeric", "fl_k_s1", data="nan")),
    "numeric_text.xml": _mjcf("quarter_car", _set("numeric", "fl_k_s1", data="stiff")),
    "numeric_negative.xml": _mjcf("quarter_car", _set("numeric", "fl_k_s1", data="-18000")),
    "numeric_missing.xml": _mjcf("quarter_car", _drop("fl_b_f")),
    "numeric_huge.xml": _mjcf("quarter_car", _set("numeric", "fl_k_s1", data="1e300")),
    "numeric_beyond_range.xml": _mjcf("quarter_car", _set("numeric", "fl_k_f", data="1e10")),
    "chassis_mass_huge.xml": _mjcf("quarter_car", _set("inertial", None, mass="1e300")),
    "anti_roll_two_values.xml": _mjcf(
        "full_car", _set("numeric", "anti_roll_f_k", size="2", data="0 5")
    ),
    "anti_roll_extra.xml": _mjcf("full_car", _set("numeric", "anti_roll_f_k", data="0 5")),
    "no_actuator.xml": _mjcf("quarter_car", _drop("actuator_fl")),
    "no_chassis.xml": _mjcf("quarter_car", _set("body", "chassis", name="body")),
    "gravity_on.xml": _mjcf("quarter_car", _set("option", None, gravity="0 0 -9.81")),
    "hinge_wheel.xml": _mjcf("quarter_car", _set("joint", "wheel_fl_z", type="hinge")),
    "masses_zero.xml": _mjcf("quarter_car", _set("inertial", None, mass="0")),
    "include_missing.xml": _mjcf("quarter_car", _append("mujoco", '<include file="nope.xml"/>')),
    "orphan_tendon.xml": _mjcf(
        "quarter_car",
        _append(
            "tendon", '<fixed name="suspension_zz"><joint joint="chassis_heave" coef="1"/></fixed>'
        ),
    ),
    "bare.xml": "<mujoco/>",
    "robot.xml": "<robot name='r'/>",
    "text.xml": "this is not XML\n",
    "empty.xml": "",
    "binary.xml": bytes(range(256)) * 4,
    "truncated.xml": (MODELS / "quarter_car.xml").read_text()[:2000],
}


#: What else the line must name for a file of `MJCF_FILES` (issue 20): the numeric at
#: fault, or the parameter and the upper bound of its physical range.
MJCF_NAMES: dict[str, tuple[Any, ...]] = {
    "numeric_extra_sized.xml": ("fl_k_s1",),
    "numeric_extra.xml": ("fl_k_s1", "size"),
    "numeric_missing.xml": ("fl_b_f",),
    "numeric_huge.xml": ("k_s1", "1e+08"),
    "numeric_beyond_range.xml": ("k_f", "1e+09"),
    "chassis_mass_huge.xml": (("m_s", "m_u"), "kg"),
    "anti_roll_two_values.xml": ("anti_roll_f_k",),
    "anti_roll_extra.xml": ("anti_roll_f_k", "size"),
}


def _model_cases() -> list[Case]:
    cases = []
    for name, content in MJCF_FILES.items():
        cases.append(
            scenario_case(
                f"model {name}",
                mutate(QUARTER, {"vehicle.model": name}),
                name,
                *MJCF_NAMES.get(name, ()),
                files=((name, content),),
            )
        )
    for case_id, name, content in (
        ("missing file", "missing.xml", None),
        ("missing folder", "nodir/car.xml", None),
        ("a directory", "dir.xml", DIR),
        ("a fifo", "fifo.xml", FIFO),
        ("/dev/zero", "/dev/zero", None),
        ("300-character name", "m" * 296 + ".xml", None),
    ):
        files = () if content is None else ((name, content),)
        cases.append(
            scenario_case(
                f"model {case_id}", mutate(QUARTER, {"vehicle.model": name}), name[:16], files=files
            )
        )
    for name in ("two_corners.xml", "numeric_extra.xml", "text.xml", "front_only_half.xml"):
        cases.append(
            Case(
                f"model show {name}",
                ("model", "show", name),
                (name,),
                files=((name, MJCF_FILES[name]),),
            )
        )
    cases.append(Case("model show missing.xml", ("model", "show", "missing.xml"), ("missing.xml",)))
    cases.append(
        Case("model show unknown name", ("model", "show", "no_such_car"), ("no_such_car",))
    )
    cases.append(Case("model show empty argument", ("model", "show", ""), ("model",)))
    return cases


@_params(_model_cases())
def test_model_file(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


QUARTER_DESC = tomllib.loads((VEHICLES / "quarter_car.toml").read_text())
FULL_DESC = tomllib.loads((VEHICLES / "full_car.toml").read_text())
BUILD = ("model", "build", "car.toml", "-o", "car.xml")


def _description_cases() -> list[Case]:
    cases = []

    def add(case_id: str, base: Mapping, changes: Mapping[str, Any], *names: Any) -> None:
        cases.append(
            Case(f"description {case_id}", BUILD, names, description=mutate(base, changes))
        )

    q, f = QUARTER_DESC, FULL_DESC
    add("unknown top-level key", q, {"nmae": "x"}, "nmae")
    add("unknown table", q, {"chasis": {"m_s": 1.0}}, "chasis")
    for label, value in (
        ("int", 5),
        ("table", {"value": "x"}),
        ("empty", ""),
        ("list", ["car"]),
        ("slash", "a/b"),
    ):
        add(f"name {label}", q, {"name": value}, "name")
    add("description int", q, {"description": 5}, "description")
    add("source list", q, {"source": ["x"]}, "source")
    add("[chassis] is a number", q, {"chassis": 1}, "chassis")
    add("[chassis] unknown key", q, {"chassis.mass": 600.0}, "mass")
    add("[chassis] without m_s", q, {"chassis.m_s": DELETE}, "m_s")
    for label, value in BAD_VALUES["positive"]:
        add(f"[chassis] m_s={label}", q, {"chassis.m_s": value}, "m_s")
    for label, value in (
        ("string", "heave"),
        ("unknown dof", ["yaw"]),
        ("no heave", ["pitch"]),
        ("empty", []),
        ("repeated", ["heave", "heave"]),
        ("numbers", [1]),
        ("table", {"value": "heave"}),
    ):
        add(f"[chassis] dofs {label}", q, {"chassis.dofs": value}, "dofs")
    for label, value in (("string", "861"), ("zero", 0.0), ("nan", NAN), ("bool", True)):
        add(f"[chassis] i_pitch={label}", f, {"chassis.i_pitch": value}, "i_pitch")
    add("[chassis] i_roll=negative", f, {"chassis.i_roll": -1.0}, "i_roll")
    add("[chassis] i_yaw=string", f, {"chassis.i_yaw": "x"}, "i_yaw")
    add("[chassis] without i_roll for roll", f, {"chassis.i_roll": DELETE}, "i_roll")
    add("[chassis] m_s_min above m_s", q, {"chassis.m_s_min": 650.0}, "m_s_min")
    add("[chassis] m_s_max below m_s", q, {"chassis.m_s_max": 550.0}, "m_s_max")
    add("[chassis] m_s_min string", q, {"chassis.m_s_min": "500"}, "m_s_min")
    add("[chassis] m_s_max nan", q, {"chassis.m_s_max": NAN}, "m_s_max")
    add("[corner_defaults] unknown key", f, {"corner_defaults.k_s": 1.0}, "k_s")
    add("[corner_defaults] x_m", f, {"corner_defaults.x_m": 1.0}, "x_m")
    add("[corner_defaults] k_n1 string", f, {"corner_defaults.k_n1": "x"}, "k_n1")
    add("[corners] empty", q, {"corners": {}}, "corners")
    add("[corners] is a list", q, {"corners": [1]}, "corners")
    add("[corners.fl] is a number", q, {"corners.fl": 1}, "fl")
    add("[corners.fl] unknown key", q, {"corners.fl.k_s": 1.0}, "k_s")
    add("[corners.fl] without k_f", q, {"corners.fl.k_f": DELETE}, "k_f")
    for label, value in BAD_VALUES["positive"]:
        add(f"[corners.fl] k_s1={label}", q, {"corners.fl.k_s1": value}, "k_s1")
    for label, value in (("zero", 0.0), ("string", "60"), ("inf", INF)):
        add(f"[corners.fl] m_u={label}", q, {"corners.fl.m_u": value}, "m_u")
    add("[corners.fl] b_e negative", q, {"corners.fl.b_e": -1.0}, "b_e")
    add("[corners.fl] b_f nan", q, {"corners.fl.b_f": NAN}, "b_f")
    add("[corners.fl] x_m string", q, {"corners.fl.x_m": "0"}, "x_m")
    add("[corners.fl] y_m nan", q, {"corners.fl.y_m": NAN}, "y_m")
    add("[corners.fl] k_s1 with 8 significant digits", q, {"corners.fl.k_s1": 18000.123}, "k_s1")
    add("corner name with a space", q, {"corners": {"f l": q["corners"]["fl"]}}, "f l")
    add("[anti_roll_bars.f] left is a number", f, {"anti_roll_bars.f.left": 1}, "left")
    add("[anti_roll_bars.f] unknown corner", f, {"anti_roll_bars.f.left": "zz"}, "zz")
    add(
        "[anti_roll_bars.f] left and right swapped",
        f,
        {"anti_roll_bars.f.left": "fr", "anti_roll_bars.f.right": "fl"},
        ("anti_roll_bars", "left", "right"),
    )
    add(
        "[anti_roll_bars.f] k negative",
        f,
        {"anti_roll_bars.f.k_N_m_per_rad": -1.0},
        "k_N_m_per_rad",
    )
    add("[anti_roll_bars.f] k string", f, {"anti_roll_bars.f.k_N_m_per_rad": "x"}, "k_N_m_per_rad")
    add("[anti_roll_bars.f] k nan", f, {"anti_roll_bars.f.k_N_m_per_rad": NAN}, "k_N_m_per_rad")
    add("[anti_roll_bars.f] unknown key", f, {"anti_roll_bars.f.stiffness": 1.0}, "stiffness")
    add("[anti_roll_bars.f] is a number", f, {"anti_roll_bars.f": 1}, "anti_roll_bars")
    add(
        "anti-roll bar on a car that does not roll",
        q,
        {"anti_roll_bars.f": {"left": "fl", "right": "fl", "k_N_m_per_rad": 0.0}},
        ("anti_roll_bars", "roll"),
    )
    add("[drawing] wheel_radius_m zero", q, {"drawing.wheel_radius_m": 0.0}, "wheel_radius_m")
    add("[drawing] wheel_radius_m string", q, {"drawing.wheel_radius_m": "0.3"}, "wheel_radius_m")
    add("[drawing] chassis_height_m nan", q, {"drawing.chassis_height_m": NAN}, "chassis_height_m")
    add("[drawing] unknown key", q, {"drawing.colour": "red"}, "colour")
    add("[sim] integrator rk5", q, {"sim.integrator": "rk5"}, "integrator")
    add("[sim] integrator number", q, {"sim.integrator": 4}, "integrator")
    for label, value in (
        ("string", "1ms"),
        ("zero", 0.0),
        ("negative", -0.001),
        ("nan", NAN),
        ("inf", INF),
        ("bool", True),
    ):
        add(f"[sim] timestep_s {label}", q, {"sim.timestep_s": value}, "timestep_s")
    add("[sim] unknown key", q, {"sim.duration_s": 1.0}, "duration_s")

    def file_case(case_id: str, content: Any, name: str = "car.toml") -> Case:
        return Case(
            f"description {case_id}",
            ("model", "build", name, "-o", "car.xml"),
            (name,),
            files=((name, content),),
        )

    cases += [
        file_case("file empty", ""),
        file_case("file only comments", "# a car\n"),
        file_case("file not UTF-8", b'name = "\xff"\n'),
        file_case("file binary", bytes(range(256))),
        file_case("file invalid TOML", "[chassis\n"),
        file_case("file deeply nested", NESTED_ARRAYS),
        file_case("file is a directory", DIR, "cars.toml"),
        file_case("file is a fifo", FIFO, "fifo.toml"),
        file_case("file wrong suffix", toml_dumps(QUARTER_DESC), "car.txt"),
        Case(
            "description file missing",
            ("model", "build", "missing.toml", "-o", "car.xml"),
            ("missing.toml",),
        ),
        Case(
            "description unknown bundled name",
            ("model", "build", "no_such_car", "-o", "car.xml"),
            ("no_such_car",),
        ),
    ]
    out_cases = (
        ("-o wrong suffix", "car.txt", (), ("car.txt",)),
        ("-o missing folder", "nodir/car.xml", (), ("nodir",)),
        ("-o existing file without --force", "taken.xml", (("taken.xml", "x"),), ("taken.xml",)),
        ("-o existing directory with --force", "d.xml", (("d.xml", DIR),), ("d.xml",)),
        ("-o under /proc", "/proc/qcar_hostile_car.xml", (), ("/proc",)),
        ("-o 300-character name", "o" * 296 + ".xml", (), ("o" * 16,)),
        ("-o empty", "", (), (("-o", "output", "model file"),)),
    )
    for case_id, out, files, names in out_cases:
        force = ("--force",) if case_id.endswith("with --force") else ()
        cases.append(
            Case(
                f"model build {case_id}",
                ("model", "build", "quarter_car", "-o", out, *force),
                names,
                files=files,
                outside=(out,) if out.startswith("/") else (),
            )
        )
    # physical ranges (issue 20, `qcar_mj.physical_ranges`): a value of the right sign that
    # no car has is refused at parse time, naming the key and the range's upper bound
    for path, value, names in (
        ("chassis.m_s", 1e300, ("m_s", "100000")),
        ("chassis.m_s_max", 1e9, ("m_s_max", "100000")),
        ("corners.fl.k_s1", 1e300, ("k_s1", "1e+08")),
        ("corners.fl.k_n1", 1e300, ("k_n1", "1e+10")),
        ("corners.fl.m_u", 1e5, ("m_u", "10000")),
        ("corners.fl.b_c", 1e7, ("b_c", "1e+06")),
        ("corners.fl.x_m", 1e3, ("x_m", "100")),
        ("sim.timestep_s", 10.0, ("timestep_s", "1 s")),
        ("drawing.wheel_radius_m", 1e3, ("wheel_radius_m", "100 m")),
    ):
        add(f"{path}={value:g} (beyond its range)", q, {path: value}, *names)
    for path, value, names in (
        ("chassis.i_roll", 1e300, ("i_roll", "1e+07")),
        ("corners.rl.y_m", -1e3, ("y_m", "-100")),
        ("corners.fr.b_f", 1e300, ("b_f", "1e+06")),
        ("anti_roll_bars.f.k_N_m_per_rad", 1e300, ("k_arb_f", "1e+08")),
    ):
        add(f"full {path}={value:g} (beyond its range)", f, {path: value}, *names)
    return cases


@_params(_description_cases())
def test_vehicle_description(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


# --------------------------------------------------------------------------------------
# Group 6: command-line options.

RUN = ("run", "s.toml")
PROC = "/proc/qcar_hostile"


def _cli_cases() -> list[Case]:
    cases = []

    def add(
        case_id: str,
        argv: Sequence[str],
        names: Sequence[Any],
        *,
        files=(),
        timeout_s: int = CASE_TIMEOUT_S,
        outside=(),
        no_viewer=False,
    ) -> None:
        cases.append(
            Case(
                case_id,
                tuple(argv),
                tuple(names),
                table=QUARTER,
                files=tuple(files),
                timeout_s=timeout_s,
                outside=tuple(outside),
                no_viewer=no_viewer,
            )
        )

    add("run --controller empty", (*RUN, "--controller", ""), ("controller",))
    add("run --controller unknown", (*RUN, "--controller", "foo"), ("foo",))
    for option, suffix in (("--save", ".npz"), ("--rrd", ".rrd")):
        add(f"run {option} wrong suffix", (*RUN, option, "run.txt"), ((option, "run.txt"),))
        add(f"run {option} no suffix", (*RUN, option, "run"), ((option, "run"),))
        add(
            f"run {option} into a missing folder",
            (*RUN, option, f"nodir/run{suffix}"),
            ((option, "nodir"),),
        )
        add(
            f"run {option} onto a directory",
            (*RUN, option, f"d{suffix}"),
            ((option, f"d{suffix}"),),
            files=((f"d{suffix}", DIR),),
        )
        add(
            f"run {option} under /proc",
            (*RUN, option, f"{PROC}{suffix}"),
            ((option, "/proc"),),
            outside=(f"{PROC}{suffix}",),
        )
        add(
            f"run {option} 300-character name",
            (*RUN, option, "a" * 296 + suffix),
            ((option, "a" * 16),),
        )
        add(f"run {option} empty", (*RUN, option, ""), ((option, option[2:]),))
        add(
            f"run {option} onto a file in place of a folder",
            (*RUN, option, f"file/run{suffix}"),
            ((option, "file"),),
            files=(("file", "x"),),
        )
    add(
        "run --save onto a fifo",
        (*RUN, "--save", "fifo.npz"),
        (("--save", "fifo.npz"),),
        files=(("fifo.npz", FIFO),),
    )
    for value in ("0", "nan", "-1", "inf", "-inf"):
        add(
            f"run --exaggerate {value}",
            (*RUN, "--rrd", "run.rrd", f"--exaggerate={value}"),
            ("--exaggerate",),
        )
    add(
        "validate --exaggerate 0",
        ("validate", "--exaggerate=0"),
        ("--exaggerate",),
        timeout_s=SLOW_COMMAND_TIMEOUT_S,
    )
    add(
        "reproduce --exaggerate nan",
        ("reproduce", "--exaggerate=nan"),
        ("--exaggerate",),
        timeout_s=SLOW_COMMAND_TIMEOUT_S,
    )
    for case_id, rrd, names, files, outside in (
        ("wrong suffix", "val.txt", ("val.txt",), (), ()),
        ("into a missing folder", "nodir/val.rrd", ("nodir",), (), ()),
        ("onto a directory", "d.rrd", ("d.rrd",), (("d.rrd", DIR),), ()),
        ("under /proc", f"{PROC}.rrd", ("/proc",), (), (f"{PROC}.rrd",)),
    ):
        add(
            f"validate --rrd {case_id}",
            ("validate", "--rrd", rrd),
            names,
            files=files,
            outside=outside,
            timeout_s=SLOW_COMMAND_TIMEOUT_S,
        )
    for case_id, argv, names, files, outside in (
        ("--out an existing file", ("--out", "taken"), ("taken",), (("taken", "x"),), ()),
        ("--out under /proc", ("--out", f"{PROC}_out"), ("/proc",), (), (f"{PROC}_out",)),
        ("--out 300-character name", ("--out", "r" * 300), ("r" * 16,), (), ()),
        ("--rrd wrong suffix", ("--rrd", "paper.txt"), ("paper.txt",), (), ()),
        ("--rrd into a missing folder", ("--rrd", "nodir/paper.rrd"), ("nodir",), (), ()),
        ("--rrd onto a directory", ("--rrd", "d.rrd"), ("d.rrd",), (("d.rrd", DIR),), ()),
    ):
        add(
            f"reproduce {case_id}",
            ("reproduce", *argv),
            names,
            files=files,
            outside=outside,
            timeout_s=SLOW_COMMAND_TIMEOUT_S,
        )
    for case_id, name, content in (
        ("missing file", "missing.rrd", None),
        ("a text file", "notes.txt", "hello\n"),
        ("a non-recording .rrd", "junk.rrd", "not a recording\n"),
        ("a directory", "d.rrd", DIR),
        ("a fifo", "fifo.rrd", FIFO),
        ("empty argument", "", None),
        ("an empty .rrd", "empty.rrd", ""),
    ):
        files = () if content is None else ((name, content),)
        add(f"view {case_id}", ("view", name), (name or "recording",), files=files, no_viewer=True)
    # argparse's own errors are errors of use too
    add("argparse: no command", (), ("command",))
    add("argparse: unknown command", ("runn",), ("runn",))
    add("argparse: run without a scenario", ("run",), ("scenario",))
    add("argparse: unknown option", (*RUN, "--bogus"), ("--bogus",))
    add("argparse: --exaggerate not a number", (*RUN, "--exaggerate", "abc"), ("--exaggerate",))
    add("argparse: model without a subcommand", ("model",), ("model",))
    return cases


@_params(_cli_cases())
def test_cli_option(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


# --------------------------------------------------------------------------------------
# Valid inputs that must be accepted.


def _accepted(argv: Sequence[str], capsys) -> tuple[str, str]:
    code, out, err = invoke(argv, capsys)
    assert code == 0, f"REFUSED: exit {code}; stderr {err[-1500:]!r}"
    assert "Traceback" not in err
    return out, err


@pytest.mark.parametrize("context", sorted(CONTEXTS))
def test_base_scenarios_are_accepted(context, capsys):
    """Each base of the cases above is valid: a case fails only for its one change."""
    _make_files(Path.cwd(), STANDARD_FILES)
    Path("s.toml").write_text(toml_dumps(CONTEXTS[context]), encoding="utf-8")
    out, _ = _accepted(["run", "s.toml", "--json"], capsys)
    assert json.loads(out)["status"] == "completed"


@pytest.mark.parametrize("name", ["Straße mit Leerzeichen — ü 日本", None])
def test_spaces_and_non_ascii_names_are_accepted_with_rrd_and_save(name, capsys):
    folder = Path("out dir ß")
    folder.mkdir()
    table = mutate(QUARTER, {"name": name if name is not None else DELETE})
    scenario = Path("my Straße 1.toml")
    scenario.write_text(toml_dumps(table), encoding="utf-8")
    rrd, npz = folder / "Straße run.rrd", folder / "Straße run.npz"
    out, _ = _accepted(
        ["run", str(scenario), "--json", "--rrd", str(rrd), "--save", str(npz)], capsys
    )
    assert json.loads(out)["scenario"] == (name if name is not None else "my Straße 1")
    assert rrd.stat().st_size > 0 and npz.stat().st_size > 0


def test_paths_with_spaces_everywhere_are_accepted(capsys):
    folder = Path("my folder ü")
    folder.mkdir()
    _accepted(["model", "build", "quarter_car", "-o", str(folder / "my car ß.xml")], capsys)
    (folder / "road file ß.csv").write_text(ROAD_CSV, encoding="utf-8")
    table = mutate(
        QUARTER,
        {
            "vehicle.model": "my car ß.xml",
            "road": {"type": "csv", "path": "road file ß.csv", "speed_m_per_s": 10.0},
        },
    )
    (folder / "scenario ß.toml").write_text(toml_dumps(table), encoding="utf-8")
    out, _ = _accepted(["run", str(folder / "scenario ß.toml"), "--json"], capsys)
    assert json.loads(out)["status"] == "completed"


@pytest.mark.parametrize(
    "plant_delay",
    [
        {"type": "none"},
        {"type": "constant", "delay_s": 0.005},
        {"type": "sinusoidal", "mean_s": 0.006, "amplitude_s": 0.004, "frequency_hz": 0.5},
    ],
    ids=["none", "constant 5 ms", "sinusoidal 2-10 ms"],
)
@pytest.mark.parametrize(
    "estimate",
    [
        {"controller.delay_estimate": {"type": "constant", "delay_s": 0.03}},
        {"controller.options.smc.delay_estimate_s": 0.03},
        {
            "controller.delay_estimate": {
                "type": "steps",
                "times_s": [0.0, 0.5],
                "delays_s": [0.01, 0.05],
            }
        },
    ],
    ids=["table", "smc option", "steps table"],
)
def test_a_delay_estimate_longer_than_the_plants_delay_is_accepted(plant_delay, estimate, capsys):
    """The queue's history must cover the controller's estimate too (issue 9, rule 6)."""
    changes = {
        "delay": plant_delay,
        "controller.name": "smc",
        "sim.duration_s": 1.5,
        "sim.control_rate_hz": 500.0,
        **estimate,
    }
    Path("s.toml").write_text(toml_dumps(mutate(QUARTER, changes)), encoding="utf-8")
    out, _ = _accepted(["run", "s.toml", "--json"], capsys)
    assert json.loads(out)["status"] == "completed"


def _one_warning_line(err: str) -> str:
    """The only line of stderr (with -q), which must be a warning of ours: no Python
    warning with its source path, no traceback."""
    lines = err.splitlines()
    assert len(lines) == 1, f"LINES: {lines}"
    assert lines[0].startswith("qcar-mj: warning: "), lines[0]
    assert "Warning" not in lines[0] and ".py:" not in lines[0], lines[0]
    return lines[0]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a display is X11/Wayland")
@pytest.mark.parametrize("rrd", [True, False], ids=["with --rrd", "no file"])
def test_spawn_without_a_display_is_one_line_and_keeps_the_results(rrd, capsys, monkeypatch):
    """Issue 20: no viewer can open a window, so none is started; one line of ours says
    so and the run's results (stdout, --save, --rrd) are kept: exit 0."""
    from qcar_mj.recording import viewer

    for key in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
        monkeypatch.delenv(key, raising=False)
    monkeypatch.setattr(viewer, "viewer_executable", lambda: "/bin/true")  # installed

    def spawn(**kwargs):
        raise AssertionError("VIEWER STARTED without a display")

    monkeypatch.setattr(viewer.rr, "spawn", spawn)
    Path("s.toml").write_text(toml_dumps(QUARTER), encoding="utf-8")
    files = ["--rrd", "r.rrd"] if rrd else []
    out, err = _accepted(["run", "s.toml", "--spawn", *files, "--save", "r.npz", "--json", "-q"],
                         capsys)  # fmt: skip
    line = _one_warning_line(err)
    assert "no Rerun viewer could be reached" in line and "DISPLAY" in line, line
    assert "results are kept" in line, line
    assert json.loads(out)["status"] == "completed"
    assert Path("r.npz").stat().st_size > 0
    assert Path("r.rrd").is_file() == rrd
    assert sorted(p.name for p in Path.cwd().iterdir() if p.name not in IGNORED_OUTPUTS) == (
        sorted(["s.toml", "r.npz", *(["r.rrd"] if rrd else [])])
    )


def test_a_viewer_that_stops_answering_is_one_line_and_the_run_goes_on(capsys, monkeypatch):
    """Issue 20: a viewer that was started but does not take the data (Rerun's flush
    times out) gives one line of ours, not Python's UserWarning with a source path."""
    from qcar_mj.recording import sinks, viewer

    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(viewer, "viewer_executable", lambda: "/bin/true")
    monkeypatch.setattr(viewer.rr, "spawn", lambda **kwargs: None)
    monkeypatch.setattr(sinks.rr, "GrpcSink", lambda *a, **k: sinks.rr.FileSink(os.devnull))

    def flush(self, *args, **kwargs):
        raise RuntimeError("Flush timed out - not all log messages were sent")

    monkeypatch.setattr(sinks.rr.RecordingStream, "flush", flush)
    Path("s.toml").write_text(toml_dumps(QUARTER), encoding="utf-8")
    out, err = _accepted(["run", "s.toml", "--spawn", "--json", "-q"], capsys)
    line = _one_warning_line(err)
    assert "stopped receiving data" in line and "Flush timed out" in line, line
    assert json.loads(out)["status"] == "completed"


def test_the_toml_writer_round_trips():
    table = {
        "a": 1,
        "b": [1.5, 'x"\\\n\x7f'],
        "c": {"d": {"e": True}, "f": {"g": [1]}},
        "weird key ß": {"": -0.0},
        "h": [{"i": 1}],
    }
    assert tomllib.loads(toml_dumps(table)) == table
    assert math.isnan(tomllib.loads(toml_dumps({"x": NAN}))["x"])


# --------------------------------------------------------------------------------------
# Group 7: a property test over scenario tables: any table runs or is rejected cleanly.

GRAMMAR: dict[tuple[str, ...], tuple[str, ...]] = {
    (): ("name", "description", "vehicle", "road", "delay", "controller", "sim"),
    ("vehicle",): (
        "model",
        "m_s",
        "m_u",
        "k_s1",
        "k_n1",
        "b_e",
        "b_c",
        "k_f",
        "b_f",
        "i_pitch",
        "i_roll",
        "i_yaw",
        "k_s1_fl",
        "k_arb_f",
        "fl",
        "disturbance",
    ),
    ("vehicle", "disturbance"): (
        "type",
        "amplitude_N",
        "frequency_hz",
        "phase_rad",
        "force_N",
        "smoothing_velocity_m_per_s",
    ),
    ("road",): (
        "type",
        "height_m",
        "length_m",
        "speed_m_per_s",
        "speed_km_per_h",
        "start_s",
        "amplitude_m",
        "frequency_hz",
        "phase_rad",
        "rise_time_s",
        "path",
        "road_class",
        "seed",
        "n_min_cycles_per_m",
        "n_max_cycles_per_m",
        "n_components",
        "fade_in_s",
        "left",
        "right",
    ),
    ("road", "left"): ("type", "height_m", "speed_m_per_s", "path", "road_class", "seed"),
    ("delay",): (
        "type",
        "delay_s",
        "mean_s",
        "amplitude_s",
        "frequency_hz",
        "phase_rad",
        "times_s",
        "delays_s",
        "fl",
        "fr",
        "rl",
        "rr",
    ),
    ("controller",): ("name", "delay_estimate", "nominal", "options"),
    ("controller", "nominal"): ("m_s", "k_s1", "fl", "model"),
    ("controller", "options", "smc"): (
        "k1",
        "k2",
        "k3",
        "k4",
        "boundary_layer",
        "delay_estimate_s",
        "z4_zu_sign",
    ),
    ("controller", "options", "hinf"): ("gain", "suboptimality", *_LIMITS),
    ("controller", "options", "lqr"): _LIMITS,
    ("controller", "options", "skyhook"): (
        "c_sky_N_s_per_m",
        "damping_ratio",
        "c_ground_N_s_per_m",
    ),
    ("sim",): (
        "duration_s",
        "control_rate_hz",
        "timestep_s",
        "integrator",
        "split_at_jumps",
        "locate_damper_kinks",
        "force_limit_N",
        "max_displacement_m",
        "max_velocity_m_per_s",
        "max_force_N",
        "metrics_window_s",
    ),
}
WORDS = (
    "bump",
    "flat",
    "sine",
    "step",
    "csv",
    "iso8608",
    "none",
    "constant",
    "sinusoidal",
    "steps",
    "coulomb",
    "smc",
    "hinf",
    "lqr",
    "skyhook",
    "passive",
    "true",
    "rk4",
    "euler",
    "implicit",
    "C",
    "A",
    "H",
    "quarter_car",
    "half_car",
    "full_car",
    "road.csv",
    "road3.csv",
    "missing.csv",
    "fl",
    "",
)
_scalars = st.one_of(
    st.booleans(),
    st.integers(-2, 50),
    st.sampled_from([0.0, -1.0, 1e-3, 0.01, 0.02, 0.5, 1.0, 3.0, 12.5, 600.0, 1e4, NAN, INF, -INF]),
    st.sampled_from(WORDS),
    st.text(st.characters(codec="utf-8", exclude_categories=("Cs", "Cc")), max_size=6),
)
_values = st.one_of(
    _scalars,
    st.lists(_scalars, max_size=4),
    st.dictionaries(st.sampled_from(["type", "delay_s", "k_s1", "m_s", "x"]), _scalars, max_size=3),
)
#: Durations a run may have when the example does not force 0.02 s: hostile, but short.
_durations = st.sampled_from(
    [True, False, "0.02", [0.02], {"value": 0.02}, NAN, INF, -1.0, 0, 0.0, 0.0201, 0.02, 1]
)


#: Every (table, key) pair of the grammar: a mutation picks one uniformly.
_PAIRS = tuple((where, key) for where, keys in sorted(GRAMMAR.items()) for key in keys)
_random_keys = st.text(
    st.characters(codec="utf-8", exclude_categories=("Cs", "Cc")), min_size=1, max_size=8
)


@st.composite
def scenario_tables(draw) -> dict[str, Any]:
    """A base scenario with one to three changes: a known key of a table of the grammar
    (mostly), a misspelt or a random one, set to a value of any TOML type, or removed."""
    table = copy.deepcopy(CONTEXTS[draw(st.sampled_from(sorted(CONTEXTS)))])
    for _ in range(draw(st.integers(1, 3))):
        where, key = draw(st.sampled_from(_PAIRS))
        spelling = draw(st.integers(0, 19))
        if spelling == 0:
            key += "x"
        elif spelling == 1:
            key = draw(_random_keys)
        node = table
        for part in where:
            if not isinstance(node.get(part), dict):
                node[part] = {}
            node = node[part]
        if draw(st.integers(0, 7)) == 0:
            node.pop(key, None)
        else:
            node[key] = draw(_durations if (where, key) == (("sim",), "duration_s") else _values)
    sim = table.get("sim")
    if isinstance(sim, dict) and draw(st.integers(0, 9)) > 0:
        sim["duration_s"] = 0.02  # most examples: a short run whatever else changed
    return table


@settings(
    max_examples=100,
    deadline=None,
    database=None,
    suppress_health_check=[
        HealthCheck.function_scoped_fixture,
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
    ],
)
@given(table=scenario_tables())
# Explicit examples: one per kind of value the strategy finds about one run in ten.
@example(table=mutate(QUARTER, {"sim.integrator": 4}))
@example(table=mutate(QUARTER, {"vehicle.disturbance": True}))
@example(table=mutate(CONTEXTS["constant"], {"delay.type": ["constant"]}))
@example(table=mutate(QUARTER, {"sim.metrics_window_s": [[0.0], [0.02]]}))
def test_any_scenario_table_runs_or_is_rejected_cleanly(table, capsys):
    """Any table built from the scenario grammar runs (exit 0 or 1 with the JSON report)
    or is rejected cleanly (exit 2, one line on stderr): never an exception. ``--quiet``:
    on a loaded machine a design that takes more than 4 s adds progress lines to stderr,
    which are not what this property is about."""
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        _make_files(root, STANDARD_FILES)
        path = root / "s.toml"
        path.write_text(toml_dumps(table), encoding="utf-8")
        previous = Path.cwd()
        os.chdir(root)
        try:
            code, out, err = invoke(["run", str(path), "--json", "--quiet"], capsys)
        finally:
            os.chdir(previous)
    detail = f"exit {code}; stderr {err[-1500:]!r}; stdout {out[:300]!r}"
    assert "Traceback" not in err, detail
    if code == 2:
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith(ERROR_PREFIX), detail
        assert not out, detail
    else:
        assert code in (0, 1), detail
        try:
            report = json.loads(out)
        except json.JSONDecodeError:
            pytest.fail(f"no JSON on stdout: {detail}")
        assert isinstance(report, dict) and "status" in report, detail
