"""Sweeps and Monte Carlo: many resolved scenarios, run by the batch engine, one row each.

A sweep file (TOML) names a base scenario and axes over any of its keys; every
combination is a fully resolved scenario, built and checked by
`qcar_mj.scenarios.parse_scenario` as ``qcar-mj run`` builds it, before any run starts.
The runs go, in batches of replicas (`qcar_mj.sim.batch`), to a pool of workers
(`concurrent.futures` processes by default, or threads, or Dask), and every finished run
is a row of ``DIR/results.parquet`` and ``DIR/results.csv``, written atomically after
every batch. A run that diverges is a row (its status says when and which quantity); a
batch whose worker dies is retried once and otherwise recorded as failed rows. Re-running
the same sweep into the same folder resumes: rows are keyed by a hash of the resolved
scenario, the controller and the package version, and the runs already in the table are
not run again.

Sweep file::

    [sweep]
    name = "mass-delay-map"           # optional; default the file's stem
    description = "..."
    base = "paper-2"                  # a bundled scenario or a .toml path (relative to this file)
    controllers = ["smc", "hinf"]     # optional; default the base scenario's controller
    map = ["vehicle.m_s", "delay.amplitude_s"]   # optional: the stability map's axes
    metrics = ["itae_suspension", "rms_sprung_acc"]   # optional: for the figures
    batch_size = 250                  # optional: runs per batch (our default, below)

    [set]                             # optional: fixed changes to the base scenario
    "delay.type" = "constant"

    [[grid]]                          # a grid axis: every value with every other axis
    key = "vehicle.m_s"               # a dotted scenario key ...
    values = [500.0, 600.0, 700.0]    # ... and its values, or a range:
    # range = {start = 0.0, stop = 0.03, num = 13}      (num points, both ends included)
    # range = {start = 0.0, stop = 0.03, step = 0.0025} (stop included when it is hit)

    [[grid]]                          # keys that move together (one value tuple per point)
    keys = ["delay.mean_s", "delay.amplitude_s"]
    values = [[0.0, 0.0], [0.005, 0.005]]

    [random]                          # random samples (joint over its axes)
    samples = 1000
    seed = 1
    method = "latin-hypercube"        # "independent" (default), "latin-hypercube", "sobol"
    [[random.axis]]
    key = "vehicle.k_s1"
    distribution = "uniform"          # "uniform" (low, high), "normal" (mean, std),
    relative = 0.2                    # "log-uniform" (low, high); or relative = r: ±r
                                      # around the base value (uniform, log-uniform) or
                                      # std = r × base (normal)

Dotted keys are a scenario file's tables and keys (``vehicle.m_s``, ``vehicle.fl.k_s1``,
``road.seed``, ``road.left.seed``, ``delay.delay_s``, ``controller.nominal.m_s``,
``controller.options.smc.k1``, ``sim.duration_s``, ...). Grid axes combine as a product
(in file order), then the random samples, then the controllers. Every number of the
sweep that the paper does not print (ranges, seeds, sample counts, batch sizes) is our
choice, said so in the bundled files.
"""

from __future__ import annotations

import concurrent.futures as cf
import copy
import dataclasses
import functools
import hashlib
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from qcar_mj.analysis.verdict import KEPT_STABILITY, STOPPED
from qcar_mj.checks import check_keys
from qcar_mj.errors import InputError
from qcar_mj.inputs.files import MAX_TEXT_BYTES, bundled_or_path, check_readable, read_toml
from qcar_mj.outputs import atomic_output
from qcar_mj.scenarios import Scenario, bundled_dir, bundled_scenarios, parse_scenario
from qcar_mj.version import __version__

__all__ = [
    "BATCH_SIZE_RUNS",
    "SweepPlan",
    "SweepResult",
    "SweepSpec",
    "bundled_sweeps",
    "load_sweep",
    "plan_sweep",
    "run_sweep",
]

#: Runs per batch unless the sweep says otherwise: our choice. A batch amortises the
#: model build and the compiled call over its replicas (about 0.3 ms of building per
#: quarter-car replica); smaller batches spread better over workers, show progress in
#: finer steps and lose less when a worker dies.
BATCH_SIZE_RUNS = 250
#: A batch model holds at most this many dofs (MuJoCo allocates per model; 4000 full cars,
#: 28 000 dofs, failed to allocate on the project's machine).
MAX_BATCH_DOFS = 4000
#: Tag of the engine that computed a row: part of the run key, so rows of another
#: engine are not mistaken for this one's.
ENGINE = "qcar_mj.sim.batch/1"
#: A failed batch is tried this many times in all.
BATCH_ATTEMPTS = 2
#: How often the pool is polled while waiting (s): Ctrl-C is seen within this.
POLL_S = 0.5
RESULTS_PARQUET = "results.parquet"
RESULTS_CSV = "results.csv"
REPORT = "sweep.md"

_SWEEP_KEYS = {"name", "description", "base", "controllers", "map", "metrics", "batch_size"}
_TOP_KEYS = {"sweep", "set", "grid", "random"}
_GRID_KEYS = {"key", "keys", "values", "range"}
_RANDOM_KEYS = {"samples", "seed", "method", "axis"}
_AXIS_KEYS = {"key", "distribution", "low", "high", "mean", "std", "relative"}
_DISTRIBUTIONS = ("uniform", "normal", "log-uniform")
_METHODS = ("independent", "latin-hypercube", "sobol")
_SCENARIO_TABLES = ("vehicle", "road", "delay", "controller", "sim")
#: The columns every row has, in order, before the axes and the metrics.
LEAD_COLUMNS = (
    "run", "run_id", "sweep", "controller", "sample", "status", "verdict", "kept_stability",
    "diverged", "diverged_at_s", "diverged_quantity", "growth_ratio", "max_travel_m",
    "samples", "failed", "error", "qcar_mj_version",
)  # fmt: skip


# ----------------------------------------------------------------------------- the file


@dataclasses.dataclass(frozen=True)
class GridAxis:
    """Keys set together, and their value tuples (one per point)."""

    keys: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]


@dataclasses.dataclass(frozen=True)
class RandomAxis:
    """One randomly sampled key: its distribution and parameters (SI, absolute or
    relative to the base value)."""

    key: str
    distribution: str
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None
    relative: float | None = None


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep file (module docstring)."""

    name: str
    description: str
    source: str
    base: str
    base_path: Path
    controllers: tuple[str, ...] | None
    fixed: Mapping[str, Any]
    grid: tuple[GridAxis, ...]
    random_axes: tuple[RandomAxis, ...]
    samples: int
    seed: int | None
    method: str
    map_axes: tuple[str, ...]
    metrics: tuple[str, ...]
    batch_size: int

    @property
    def axis_keys(self) -> tuple[str, ...]:
        """Every swept key, in column order."""
        return (*(k for g in self.grid for k in g.keys), *(a.key for a in self.random_axes))


def bundled_sweeps_dir() -> Path:
    return Path(str(resources.files("qcar_mj") / "data" / "sweeps"))


def bundled_sweeps() -> tuple[str, ...]:
    """Names of the bundled sweep files (``delay-margin``, ...)."""
    return tuple(sorted(p.stem for p in bundled_sweeps_dir().glob("*.toml")))


def _where(path: Path) -> str:
    return path.name


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{where} must be a finite number, got {value!r}")
    return float(value)



def _dotted(where: str, key: Any) -> str:
    if not isinstance(key, str) or not key or any(not part for part in key.split(".")):
        raise InputError(f"{where}: a key must be a dotted scenario key like 'vehicle.m_s', "
                         f"got {key!r}")  # fmt: skip
    if key.split(".")[0] not in _SCENARIO_TABLES:
        raise InputError(f"{where}: key '{key}' must start with one of "
                         f"{', '.join(_SCENARIO_TABLES)}")  # fmt: skip
    if key in ("controller.name",):
        raise InputError(f"{where}: sweep controllers with [sweep] controllers, not '{key}'")
    return key


def _range_values(where: str, spec: Any) -> list[float]:
    check_keys(where, spec, {"start", "stop", "num", "step"})
    start = _number(f"{where} start", spec.get("start"))
    stop = _number(f"{where} stop", spec.get("stop"))
    if ("num" in spec) == ("step" in spec):
        raise InputError(f"{where}: give exactly one of 'num' and 'step'")
    if "num" in spec:
        num = spec["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise InputError(f"{where}: num must be an integer >= 1, got {num!r}")
        return np.linspace(start, stop, num).tolist()
    step = _number(f"{where} step", spec["step"])
    if not step > 0 or stop < start:
        raise InputError(f"{where}: need step > 0 and stop >= start")
    count = math.floor((stop - start) / step + 1e-9) + 1
    return [start + i * step for i in range(count)]


def _parse_grid(where: str, table: Any) -> GridAxis:
    check_keys(where, table, _GRID_KEYS)
    if ("key" in table) == ("keys" in table):
        raise InputError(f"{where}: give exactly one of 'key' and 'keys'")
    if ("values" in table) == ("range" in table):
        raise InputError(f"{where}: give exactly one of 'values' and 'range'")
    keys = [table["key"]] if "key" in table else table["keys"]
    if isinstance(keys, str) or not isinstance(keys, list) or not keys:
        raise InputError(f"{where}: 'keys' must be a list of dotted keys")
    keys = tuple(_dotted(where, k) for k in keys)
    if "range" in table:
        if len(keys) != 1:
            raise InputError(f"{where}: a range sets one key")
        values = [(v,) for v in _range_values(f"{where} range", table["range"])]
    else:
        raw = table["values"]
        if not isinstance(raw, list) or not raw:
            raise InputError(f"{where}: 'values' must be a non-empty list")
        if len(keys) == 1:
            values = [(v,) for v in raw]
        else:
            values = []
            for i, v in enumerate(raw):
                if not isinstance(v, list) or len(v) != len(keys):
                    raise InputError(f"{where}: values[{i}] must list one value per key "
                                     f"({len(keys)})")  # fmt: skip
                values.append(tuple(v))
    return GridAxis(keys, tuple(values))


def _parse_random_axis(where: str, table: Any) -> RandomAxis:
    check_keys(where, table, _AXIS_KEYS)
    key = _dotted(where, table.get("key"))
    distribution = table.get("distribution", "uniform")
    if distribution not in _DISTRIBUTIONS:
        raise InputError(f"{where}: distribution must be one of {', '.join(_DISTRIBUTIONS)}, "
                         f"got {distribution!r}")  # fmt: skip
    numbers = {k: _number(f"{where} {k}", table[k])
               for k in ("low", "high", "mean", "std", "relative") if k in table}  # fmt: skip
    relative = numbers.get("relative")
    if distribution in ("uniform", "log-uniform"):
        if relative is None:
            if set(numbers) != {"low", "high"}:
                raise InputError(f"{where}: a {distribution} axis needs 'low' and 'high' "
                                 "(or 'relative')")  # fmt: skip
            if not numbers["low"] < numbers["high"]:
                raise InputError(f"{where}: need low < high")
            if distribution == "log-uniform" and numbers["low"] <= 0:
                raise InputError(f"{where}: a log-uniform axis needs low > 0")
        elif set(numbers) != {"relative"} or not 0 < relative < 1:
            raise InputError(f"{where}: 'relative' must be alone and in (0, 1)")
    else:
        if relative is None and set(numbers) != {"mean", "std"}:
            raise InputError(f"{where}: a normal axis needs 'mean' and 'std' (or 'relative')")
        if relative is not None and (set(numbers) != {"relative"} or not relative > 0):
            raise InputError(f"{where}: 'relative' must be alone and > 0")
        if relative is None and not numbers["std"] > 0:
            raise InputError(f"{where}: need std > 0")
    return RandomAxis(key, distribution, numbers.get("low"), numbers.get("high"),
                      numbers.get("mean"), numbers.get("std"), relative)  # fmt: skip


def load_sweep(name_or_path: str | Path) -> SweepSpec:
    """A bundled sweep by name (``"delay-margin"``) or a sweep file by path.

    Raises:
        InputError: a missing file, bad TOML, an unknown table or key, a bad value; the
            message names the file and the key.
    """
    path = bundled_or_path(name_or_path, ".toml", bundled_sweeps_dir(), "sweep", bundled_sweeps)
    table, _ = read_toml(path, "sweep file")  # the checks every input file gets (#9)
    try:
        return _parse_sweep(table, path)
    except InputError as exc:
        raise InputError(f"{_where(path)}: {exc}") from None


def _parse_sweep(table: Mapping[str, Any], path: Path) -> SweepSpec:
    check_keys("sweep file", table, _TOP_KEYS)
    head = table.get("sweep")
    if not isinstance(head, Mapping):
        raise InputError("[sweep] table missing")
    check_keys("[sweep]", head, _SWEEP_KEYS)
    base = head.get("base")
    if not isinstance(base, str) or not base:
        raise InputError("[sweep] base must name a scenario (bundled or a .toml path)")
    if base.endswith(".toml") and not Path(base).is_absolute():
        base = str(path.parent / base)  # relative to the sweep file
    try:
        base_path = bundled_or_path(base, ".toml", bundled_dir(), "scenario", bundled_scenarios)
        check_readable(base_path, "scenario file", MAX_TEXT_BYTES)
    except InputError as exc:
        raise InputError(f"[sweep] base: {exc}") from None
    controllers = head.get("controllers")
    if controllers is not None:
        if isinstance(controllers, str) or not isinstance(controllers, list) or not controllers:
            raise InputError("[sweep] controllers must be a non-empty list of names")
        if len(set(controllers)) != len(controllers):
            raise InputError("[sweep] controllers: a name is given twice")
        controllers = tuple(str(c) for c in controllers)
    fixed = table.get("set", {})
    check_keys("[set]", fixed, set(fixed) if isinstance(fixed, Mapping) else set())
    fixed = {_dotted("[set]", k): v for k, v in fixed.items()}
    grid_tables = table.get("grid", [])
    if not isinstance(grid_tables, list):
        raise InputError("[[grid]] must be an array of tables")
    grid = tuple(_parse_grid(f"[[grid]] #{i + 1}", g) for i, g in enumerate(grid_tables))
    random_axes: tuple[RandomAxis, ...] = ()
    samples, seed, method = 0, None, "independent"
    if "random" in table:
        rand = table["random"]
        check_keys("[random]", rand, _RANDOM_KEYS)
        samples = rand.get("samples")
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise InputError(f"[random] samples must be an integer >= 1, got {samples!r}")
        seed = rand.get("seed")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
            raise InputError(f"[random] seed must be an integer >= 0, got {seed!r}")
        method = rand.get("method", "independent")
        if method not in _METHODS:
            raise InputError(f"[random] method must be one of {', '.join(_METHODS)}, "
                             f"got {method!r}")  # fmt: skip
        axes = rand.get("axis", [])
        if not isinstance(axes, list) or not axes:
            raise InputError("[random] needs at least one [[random.axis]]")
        random_axes = tuple(_parse_random_axis(f"[[random.axis]] #{i + 1}", a)
                            for i, a in enumerate(axes))  # fmt: skip
    keys = [k for g in grid for k in g.keys] + [a.key for a in random_axes]
    twice = next((k for k in keys if keys.count(k) > 1 or k in fixed), None)
    if twice is not None:
        raise InputError(f"key '{twice}' is set twice (in [set] or by two axes)")
    map_axes = head.get("map")
    if map_axes is None:
        map_axes = tuple(g.keys[0] for g in grid[:2])
    else:
        if not isinstance(map_axes, list) or not 1 <= len(map_axes) <= 2:
            raise InputError("[sweep] map must list one or two grid keys")
        owner = {k: i for i, g in enumerate(grid) for k in g.keys}
        for key in map_axes:
            if key not in owner:
                raise InputError(f"[sweep] map: '{key}' is not a grid axis")
        if len(map_axes) == 2 and owner[map_axes[0]] == owner[map_axes[1]]:
            raise InputError("[sweep] map: the two keys move together (one grid axis)")
        map_axes = tuple(map_axes)
    metrics = head.get("metrics", ["itae_suspension", "rms_sprung_acc", "max_suspension_travel",
                                   "rms_control"])  # fmt: skip
    if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
        raise InputError("[sweep] metrics must be a list of metric keys")
    batch_size = head.get("batch_size", BATCH_SIZE_RUNS)
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise InputError(f"[sweep] batch_size must be an integer >= 1, got {batch_size!r}")
    return SweepSpec(
        name=str(head.get("name", path.stem)), description=str(head.get("description", "")),
        source=str(path), base=base, base_path=base_path, controllers=controllers,
        fixed=fixed, grid=grid, random_axes=random_axes, samples=samples, seed=seed,
        method=method, map_axes=map_axes, metrics=tuple(metrics), batch_size=batch_size,
    )  # fmt: skip


# ----------------------------------------------------------------------------- the plan


@dataclasses.dataclass(frozen=True, eq=False)
class PlannedRun:
    """One run of a sweep, resolved.

    Attributes:
        index: position in the plan (rows are written in this order).
        run_id: hash of the resolved scenario, the controller and the versions.
        controller: the controller's name.
        sample: the random sample's number, or None.
        axis_values: swept key -> value (the row's axis columns).
        scenario: the resolved scenario.
        built: the controller, built as ``qcar-mj run`` builds it (shared between runs
            with the same nominal model, options and, for smc, delay estimate).
    """

    index: int
    run_id: str
    controller: str
    sample: int | None
    axis_values: Mapping[str, Any]
    scenario: Scenario
    built: object


@dataclasses.dataclass(frozen=True, eq=False)
class SweepPlan:
    """Every run of a sweep, resolved and checked."""

    spec: SweepSpec
    runs: tuple[PlannedRun, ...]

    @property
    def controllers(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(r.controller for r in self.runs))


def _set_dotted(table: dict, key: str, value: Any) -> None:
    parts = key.split(".")
    node = table
    for i, part in enumerate(parts[:-1]):
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        elif not isinstance(child, dict):
            raise InputError(f"'{'.'.join(parts[: i + 1])}' is not a table")
        node = child
    node[parts[-1]] = value


def _base_value(scenario: Scenario, table: Mapping[str, Any], key: str) -> float:
    """The base value of a swept key, for a relative random axis."""
    parts = key.split(".")
    if parts[0] == "vehicle" and len(parts) in (2, 3):
        flat = parts[1] if len(parts) == 2 else f"{parts[2]}_{parts[1]}"
        values = scenario.model_params.replace(**scenario.plant_overrides).flat_dict()
        if flat in values:
            return values[flat]
    if parts[:2] == ["controller", "nominal"] and len(parts) in (3, 4):
        flat = parts[2] if len(parts) == 3 else f"{parts[3]}_{parts[2]}"
        values = scenario.nominal_params().flat_dict()
        if flat in values:
            return values[flat]
    node: Any = table
    for part in parts:
        if not isinstance(node, Mapping) or part not in node:
            raise InputError(f"a relative axis needs a base value, and '{key}' has none")
        node = node[part]
    return _number(f"the base value of '{key}'", node)


def _samples(spec: SweepSpec, bases: Sequence[float]) -> np.ndarray:
    """(samples, axes) values of the random axes."""
    from scipy import stats

    n, d = spec.samples, len(spec.random_axes)
    if spec.method == "independent":
        unit = np.random.default_rng(spec.seed).random((n, d))
    elif spec.method == "latin-hypercube":
        unit = stats.qmc.LatinHypercube(d=d, seed=spec.seed).random(n)
    else:
        import warnings

        with warnings.catch_warnings():  # a count that is not a power of two is allowed
            warnings.simplefilter("ignore", UserWarning)
            unit = stats.qmc.Sobol(d=d, scramble=True, seed=spec.seed).random(n)
    out = np.empty((n, d))
    for j, (axis, base) in enumerate(zip(spec.random_axes, bases, strict=True)):
        u = unit[:, j]
        if axis.distribution == "uniform":
            lo, hi = ((base * (1 - axis.relative), base * (1 + axis.relative))
                      if axis.relative is not None else (axis.low, axis.high))  # fmt: skip
            out[:, j] = lo + (hi - lo) * u
        elif axis.distribution == "log-uniform":
            lo, hi = ((base * (1 - axis.relative), base * (1 + axis.relative))
                      if axis.relative is not None else (axis.low, axis.high))  # fmt: skip
            out[:, j] = np.exp(math.log(lo) + (math.log(hi) - math.log(lo)) * u)
        else:
            mean, std = ((base, abs(base) * axis.relative) if axis.relative is not None
                         else (axis.mean, axis.std))  # fmt: skip
            out[:, j] = stats.norm.ppf(u, loc=mean, scale=std)
    return out


def _plain(value: Any) -> Any:
    """A JSON-able value for the hash (numpy scalars as floats, tuples as lists)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _file_digest(path: str | Path) -> str:
    path = Path(path)
    return _digest(str(path.resolve()), path.stat().st_mtime_ns)


@functools.lru_cache(maxsize=32)
def _digest(path: str, mtime_ns: int) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def run_description(scenario: Scenario, controller: str) -> dict[str, Any]:
    """Everything that determines a run's result (what the run id hashes)."""
    from qcar_mj.vehicle.model import resolve_model_path

    model_path = resolve_model_path(scenario.model)
    plant = scenario.model_params.replace(**scenario.plant_overrides)
    return _plain({
        "qcar_mj": __version__,
        "engine": ENGINE,
        "model": {"file": model_path.name, "sha256": _file_digest(model_path)},
        "plant": plant.flat_dict(),
        "nominal": scenario.nominal_params().flat_dict(),
        "roads": scenario.corner_roads().describe(),
        "delays": [p.describe() for p in scenario.delays],
        "delay_estimates": [p.describe() for p in scenario.delay_estimates],
        "disturbance": scenario.disturbance.describe(),
        "controller": controller,
        "controller_options": scenario.options_for(controller),
        "settings": dataclasses.asdict(scenario.settings),
        "metrics_window_s": scenario.metrics_window_s,
    })  # fmt: skip


def _controller_key(description: Mapping[str, Any]) -> str:
    """What a built controller depends on: its name, options and nominal model, and for
    the sliding-mode controller (the only one that uses it) the delay estimate."""
    keys = ["nominal", "controller", "controller_options"]
    if description["controller"] == "smc":
        keys.append("delay_estimates")
    return json.dumps({k: description[k] for k in keys}, sort_keys=True, default=repr)


def run_id_of(description: Mapping[str, Any]) -> str:
    """The first 20 hex digits of the SHA-256 of the description's canonical JSON."""
    text = json.dumps(description, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def plan_sweep(spec: SweepSpec) -> SweepPlan:
    """Resolve every combination of the sweep into a scenario and a controller.

    Raises:
        InputError: an axis value or key that makes no valid scenario, or a controller
            name or option the registry refuses; the message names the axis and value.
    """
    from qcar_mj.controllers.registry import CONTROLLER_NAMES, OPTIONS

    where = Path(spec.source).name
    try:  # the checks every input file gets (size, kind, UTF-8, nesting)
        base_table, _ = read_toml(spec.base_path, "base scenario")
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
    for key, value in spec.fixed.items():
        try:
            _set_dotted(base_table, key, value)
        except InputError as exc:
            raise InputError(f"{where}: [set] '{key}': {exc}") from None
    cache: dict[str, Scenario] = {}

    def resolve(table: dict, label: str) -> Scenario:
        text = json.dumps(table, sort_keys=True, default=repr)
        if text not in cache:
            try:
                cache[text] = parse_scenario(
                    table, base_dir=spec.base_path.parent, default_name=spec.base_path.stem,
                    source_path=str(spec.base_path),
                )  # fmt: skip
            except InputError as exc:
                raise InputError(f"{where}: {label}: {exc}") from None
        return cache[text]

    if spec.controllers is None or any(a.relative is not None for a in spec.random_axes):
        # the base scenario itself, with [set] (axes may be needed to make it whole)
        base = resolve(copy.deepcopy(base_table), "[set]" if spec.fixed else "base scenario")
    controllers = spec.controllers or (base.controller,)
    for name in controllers:
        if name not in CONTROLLER_NAMES:
            raise InputError(f"{where}: [sweep] controllers: unknown controller '{name}' "
                             f"(allowed: {', '.join(CONTROLLER_NAMES)})")  # fmt: skip
    bases = [_base_value(base, base_table, a.key) if a.relative is not None else math.nan
             for a in spec.random_axes]  # fmt: skip
    sampled = _samples(spec, bases) if spec.random_axes else np.zeros((1, 0))
    points: list[tuple[tuple[str, Any], ...]] = [()]
    for axis in spec.grid:
        points = [(*p, *zip(axis.keys, values, strict=True)) for p in points
                  for values in axis.values]  # fmt: skip
    runs: list[PlannedRun] = []
    built: dict[str, object] = {}
    for point in points:
        for s in range(sampled.shape[0]):
            assignments = list(point) + [(a.key, float(sampled[s, j]))
                                         for j, a in enumerate(spec.random_axes)]  # fmt: skip
            table = copy.deepcopy(base_table)
            for key, value in assignments:
                try:
                    _set_dotted(table, key, value)
                except InputError as exc:
                    raise InputError(f"{where}: axis '{key}' = {value!r}: {exc}") from None
            label = ", ".join(f"axis '{k}' = {v!r}" for k, v in assignments) or "base scenario"
            scenario = resolve(table, label)
            for name in controllers:
                options = scenario.options_for(name)
                unknown = [k for k in options if k not in OPTIONS[name]]
                if unknown:
                    raise InputError(f"{where}: {label}: controller '{name}': unknown option "
                                     f"'{unknown[0]}'")  # fmt: skip
                description = run_description(scenario, name)
                key = _controller_key(description)
                if key not in built:  # the same validation as `run`: build it once
                    try:
                        from qcar_mj.experiment import build_controller

                        built[key] = build_controller(scenario, name)
                    except InputError as exc:
                        raise InputError(f"{where}: {label}: {exc}") from None
                runs.append(PlannedRun(
                    index=len(runs), run_id=run_id_of(description), controller=name,
                    sample=s if spec.random_axes else None,
                    axis_values=dict(assignments), scenario=scenario, built=built[key],
                ))  # fmt: skip
    from qcar_mj.analysis.metrics import metric_keys

    known = set()
    for run in runs:
        params = run.scenario.model_params
        known |= set(metric_keys(params.corner_names, params.dofs))
    unknown_metrics = [m for m in spec.metrics if m not in known]
    if unknown_metrics:
        raise InputError(f"{where}: [sweep] metrics: unknown metric '{unknown_metrics[0]}' "
                         f"(e.g. {', '.join(sorted(known)[:6])}, ...)")  # fmt: skip
    ids = [r.run_id for r in runs]
    if len(set(ids)) != len(ids):
        raise InputError(f"{where}: two combinations resolve to the same scenario "
                         "(an axis that changes nothing?)")  # fmt: skip
    _check_batchable(runs, where)
    return SweepPlan(spec, tuple(runs))


def _check_batchable(runs: Sequence[PlannedRun], where: str) -> None:
    """Refuse, before any work, what the batch engine cannot run
    (`qcar_mj.sim.batch.check_batchable`)."""
    from qcar_mj.sim.batch import check_batchable

    seen: set[tuple[int, int]] = set()
    for run in runs:
        key = (id(run.built), id(run.scenario))
        if key in seen:
            continue
        seen.add(key)
        scenario = run.scenario
        params = scenario.nominal_params()
        try:
            check_batchable(run.built, scenario.corner_roads().roads,
                            [*scenario.delays, *scenario.delay_estimates],
                            scenario.disturbance, params.n_corners, len(params.dofs))
        except InputError as exc:
            raise InputError(f"{where}: the batch engine cannot run this: {exc}") from None


# ----------------------------------------------------------------------------- running


@dataclasses.dataclass(frozen=True, eq=False)
class BatchJob:
    """What a worker receives: the model and the runs (picklable)."""

    number: int
    model: str
    indices: tuple[int, ...]
    runs: tuple  # of qcar_mj.sim.batch.BatchRun


#: Modules a worker needs, imported once by the fork server its workers are forked from.
WORKER_PRELOAD = ["qcar_mj.studies.sweep", "qcar_mj.sim.batch"]


def worker_context():
    """The multiprocessing context of the process pool: a fork server that has imported
    qcar_mj (and loaded numba's cached code) once, so a worker (and a pool rebuilt after
    a worker died) starts in milliseconds; on platforms without fork servers, spawn."""
    import multiprocessing

    try:
        context = multiprocessing.get_context("forkserver")
    except ValueError:
        return multiprocessing.get_context("spawn")
    context.set_forkserver_preload(WORKER_PRELOAD)
    return context


def _worker_init() -> None:  # pragma: no cover - runs in the workers
    """Workers leave Ctrl-C to the parent, which stops them."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_job(job: BatchJob) -> list[dict[str, Any]]:
    """Run one batch (in a worker): one result mapping per run, in the job's order."""
    from qcar_mj.sim.batch import run_batch

    cpu0 = time.process_time()
    outcomes = run_batch(job.model, list(job.runs))
    cpu = (time.process_time() - cpu0) / max(1, len(outcomes))  # the worker's CPU, per run
    return [{
        "status": o.status, "verdict": o.verdict.word, "diverged": o.diverged,
        "diverged_at_s": o.diverged_at_s,
        "diverged_quantity": o.diverged_quantity or "", "growth_ratio": o.growth_ratio,
        "max_travel_m": o.max_travel_m, "samples": o.samples, "metrics": o.metrics.as_dict(),
        "worker_cpu_s": cpu,
    } for o in outcomes]  # fmt: skip


def _jobs(plan: SweepPlan, todo: Sequence[PlannedRun], batch_size: int,
          workers: int) -> list[BatchJob]:  # fmt: skip
    """Runs grouped by what a batch must share, in plan order, cut into batches."""
    from qcar_mj.sim.batch import BatchRun

    groups: dict[tuple, list[PlannedRun]] = {}
    for run in todo:
        s = run.scenario.settings
        key = (run.scenario.model, run.controller, s.duration_s, s.control_rate_hz, s.timestep_s,
               s.integrator)  # fmt: skip
        groups.setdefault(key, []).append(run)
    interned: dict[str, object] = {}

    def intern(obj: Any) -> Any:  # one object per distinct road or profile: smaller pickles
        key = f"{type(obj).__name__}:{json.dumps(obj.describe(), sort_keys=True, default=repr)}"
        return interned.setdefault(key, obj)

    jobs: list[BatchJob] = []
    for (model, *_), runs in groups.items():
        n_dofs = len(runs[0].scenario.model_params.dofs) + runs[0].scenario.model_params.n_corners
        size = max(1, min(batch_size, MAX_BATCH_DOFS // n_dofs,
                          math.ceil(len(runs) / max(1, workers))))  # fmt: skip
        for start in range(0, len(runs), size):
            chunk = runs[start : start + size]
            batch_runs = []
            for run in chunk:
                sc = run.scenario
                roads = sc.corner_roads()
                batch_runs.append(BatchRun(
                    params=sc.model_params.replace(**sc.plant_overrides),
                    roads=dataclasses.replace(roads, roads=tuple(intern(r) for r in roads.roads)),
                    delays=tuple(intern(p) for p in sc.delays), controller=run.built,
                    settings=sc.settings, disturbance=sc.disturbance,
                    metrics_window_s=sc.metrics_window_s,
                ))  # fmt: skip
            jobs.append(BatchJob(len(jobs), model, tuple(r.index for r in chunk),
                                 tuple(batch_runs)))  # fmt: skip
    return jobs


class _Pool:
    """A pool of workers behind one interface: submit, wait for the next result, stop."""

    def __init__(self, spec: str | Callable[[], cf.Executor], workers: int) -> None:
        self.spec, self.workers = spec, workers
        self.client = self.cluster = None
        self.executor: cf.Executor | None = None
        self.kind = "callable" if callable(spec) else str(spec)
        self._start()

    def _start(self) -> None:
        spec = self.spec
        if callable(spec):
            self.executor = spec()
        elif spec == "process":
            self.executor = cf.ProcessPoolExecutor(
                max_workers=self.workers, mp_context=worker_context(), initializer=_worker_init,
            )  # fmt: skip
        elif spec == "thread":
            self.executor = cf.ThreadPoolExecutor(max_workers=self.workers)
        elif spec == "serial":
            self.executor = None
        elif spec == "dask-local" or spec.startswith("dask://") or spec.startswith("tcp://"):
            try:
                from distributed import Client, LocalCluster
            except ImportError:
                raise InputError("--executor dask needs the extra: pip install "
                                 '"qcar_mj[dask]"') from None  # fmt: skip
            if spec == "dask-local":
                self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                            processes=True, dashboard_address=None)  # fmt: skip
                self.client = Client(self.cluster)
            else:
                address = spec.replace("dask://", "tcp://", 1)
                try:
                    self.client = Client(address, timeout=30)
                except OSError as exc:
                    raise InputError(f"--executor: cannot reach the Dask scheduler at "
                                     f"{address}: {exc}") from None  # fmt: skip
        else:
            raise InputError(f"--executor: unknown executor '{spec}' (process, thread, serial, "
                             "dask-local, dask://HOST:PORT)")  # fmt: skip

    @property
    def restartable(self) -> bool:
        return self.kind == "process" or callable(self.spec)

    def restart(self) -> None:
        """A fresh pool after a worker died (a broken process pool takes all its futures)."""
        self.stop(kill=True)
        self._start()

    @property
    def window(self) -> int:
        """How many jobs to keep submitted at once (the rest wait in the parent)."""
        return 1 if self.executor is None and self.client is None else 2 * self.workers

    def submit(self, job: BatchJob):
        if self.client is not None:
            return self.client.submit(run_job, job, pure=False)
        if self.executor is None:
            future: cf.Future = cf.Future()
            future.job = job  # run when waited for, so rows are written as they come
            return future
        return self.executor.submit(run_job, job)

    def wait(self, futures: Sequence) -> list:
        """The futures done within `POLL_S` (maybe none)."""
        if self.executor is None and self.client is None:
            future = futures[0]
            try:
                future.set_result(run_job(future.job))
            except Exception as exc:  # the serial pool records it like the others
                future.set_exception(exc)
            return [future]
        if self.client is not None:
            from distributed import wait

            try:
                done, _ = wait(list(futures), timeout=POLL_S, return_when="FIRST_COMPLETED")
            except TimeoutError:
                return []
            return list(done)
        done, _ = cf.wait(list(futures), timeout=POLL_S, return_when=cf.FIRST_COMPLETED)
        return list(done)

    def stop(self, kill: bool = False) -> None:
        if self.client is not None:
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()
            self.client = self.cluster = None
        if self.executor is not None:
            if kill and isinstance(self.executor, cf.ProcessPoolExecutor):
                processes = list(getattr(self.executor, "_processes", {}).values())
                self.executor.shutdown(wait=False, cancel_futures=True)
                for process in processes:  # the workers this pool started, by handle
                    if process.is_alive():
                        process.terminate()
                for process in processes:
                    process.join(timeout=5)
            else:
                self.executor.shutdown(wait=not kill, cancel_futures=kill)
            self.executor = None


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """What a sweep gave (the rows are in ``table``)."""

    name: str
    runs: int
    completed: int
    diverged: int
    failed: int
    resumed: int
    stale_dropped: int
    interrupted: bool
    table: Path
    csv: Path
    report: Path
    elapsed_s: float
    cpu_s: float  # this process's and the workers' CPU time spent on the runs (s)
    workers: int
    executor: str

    def as_json(self) -> dict[str, Any]:
        return {
            "sweep": self.name, "runs": self.runs, "completed": self.completed,
            "diverged": self.diverged, "failed": self.failed, "resumed": self.resumed,
            "stale_rows_dropped": self.stale_dropped, "interrupted": self.interrupted,
            "table": str(self.table), "csv": str(self.csv), "report": str(self.report),
            "elapsed_s": self.elapsed_s, "cpu_s": self.cpu_s, "workers": self.workers,
            "executor": self.executor,
        }  # fmt: skip


def _row(plan: SweepPlan, run: PlannedRun, result: Mapping[str, Any] | None,
         error: str = "") -> dict[str, Any]:  # fmt: skip
    row: dict[str, Any] = {
        "run": run.index, "run_id": run.run_id, "sweep": plan.spec.name,
        "controller": run.controller, "sample": run.sample,
        "qcar_mj_version": __version__,
    }
    for key in plan.spec.axis_keys:
        value = run.axis_values.get(key)
        row[key] = json.dumps(value, sort_keys=True) if isinstance(value, dict | list) else value
    if result is None:
        row.update(status=f"failed: {error}", verdict=STOPPED, kept_stability=False,
                   diverged=False, diverged_at_s=None, diverged_quantity="",
                   growth_ratio=math.nan, max_travel_m=math.nan, samples=0, failed=True,
                   error=error)  # fmt: skip
        return row
    row.update({k: v for k, v in result.items() if k not in ("metrics", "worker_cpu_s")})
    row.update(kept_stability=result["verdict"] == KEPT_STABILITY, failed=False, error="")
    row.update(result["metrics"])
    return row


def _columns(plan: SweepPlan, rows: Sequence[Mapping[str, Any]]) -> list[str]:
    axis = list(plan.spec.axis_keys)
    seen = dict.fromkeys([*LEAD_COLUMNS, *axis])
    for row in rows:
        for key in row:
            seen.setdefault(key, None)
    return list(seen)


def write_table(plan: SweepPlan, rows: Sequence[Mapping[str, Any]], out_dir: Path) -> None:
    """Write the rows (sorted by run) as Parquet and CSV, each through a temporary file."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    ordered = sorted(rows, key=lambda r: r["run"])
    columns = _columns(plan, ordered)
    table = pa.table({c: [r.get(c) for r in ordered] for c in columns})
    for name, write in ((RESULTS_PARQUET, lambda t, p: pq.write_table(t, p)),
                        (RESULTS_CSV, lambda t, p: pacsv.write_csv(t, p))):  # fmt: skip
        with atomic_output(out_dir / name, "results table") as temporary:
            write(table, temporary)


def read_rows(out_dir: Path) -> list[dict[str, Any]]:
    """The rows of a folder's results table (empty if there is none)."""
    import pyarrow.parquet as pq

    path = out_dir / RESULTS_PARQUET
    if not path.is_file():
        return []
    try:
        return pq.read_table(path).to_pylist()
    except Exception as exc:  # a truncated or foreign file: say which, do not guess
        raise InputError(f"{path}: cannot read the results table: {exc}") from None


@contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt in the main thread, so finished rows are kept
    (unless a handler is already installed, e.g. the CLI's, which does the same)."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGTERM) not in (signal.SIG_DFL, None)):
        yield
        return

    def handler(signum, frame):  # pragma: no cover - exercised by a subprocess test
        raise KeyboardInterrupt("terminated")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _cpu_s() -> float:
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def run_sweep(
    plan: SweepPlan,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    executor: str | Callable[[], cf.Executor] = "process",
    batch_size: int | None = None,
    progress: bool = False,
    report: bool = True,
) -> SweepResult:
    """Run the plan's runs not yet in ``out_dir``'s table, writing rows as batches finish.

    Args:
        plan: from `plan_sweep`.
        out_dir: the folder of ``results.parquet``, ``results.csv`` and ``sweep.md``.
        workers: worker processes (threads); default one per core.
        executor: ``"process"`` (concurrent.futures), ``"thread"``, ``"serial"``,
            ``"dask-local"`` or ``"dask://HOST:PORT"``, or a callable returning a
            `concurrent.futures.Executor`.
        batch_size: runs per batch (default the sweep's).
        progress: show a progress bar (tqdm) on stderr.
        report: write ``sweep.md`` and its figures.

    A Ctrl-C or SIGTERM stops the workers and keeps every row already written; the
    result then says ``interrupted`` (and the caller exits 130).
    """
    started, cpu0 = time.perf_counter(), _cpu_s()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    workers = workers or os.cpu_count() or 1
    by_id = {run.run_id: run for run in plan.runs}
    existing = read_rows(out)
    kept = {r["run_id"]: r for r in existing if r.get("run_id") in by_id and not r.get("failed")}
    stale = sum(1 for r in existing if r.get("run_id") not in by_id)
    rows: dict[str, dict[str, Any]] = {}
    for run_id, row in kept.items():
        row = dict(row)
        row["run"] = by_id[run_id].index  # the plan's order, should the file have moved
        rows[run_id] = row
    todo = [run for run in plan.runs if run.run_id not in rows]
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), unit="run", desc=plan.spec.name, file=sys.stderr)
    interrupted = False
    pool = None
    worker_cpu = [0.0]
    with _sigterm_as_interrupt():
        try:
            jobs = _jobs(plan, todo, batch_size or plan.spec.batch_size, workers)
            write_table(plan, list(rows.values()), out)  # the kept rows, stale ones dropped
            if jobs:
                pool = _Pool(executor, workers)
                _drive(plan, pool, jobs, rows, out, bar, worker_cpu)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            if bar is not None:
                bar.close()
            if pool is not None:
                pool.stop(kill=True)
        write_table(plan, list(rows.values()), out)
        own = _cpu_s() - cpu0
        if isinstance(executor, str) and executor in ("serial", "thread"):
            worker_cpu[0] = 0.0  # the runs' CPU is this process's own
        return _finish(plan, rows, kept, stale, interrupted, out, started, own + worker_cpu[0],
                       workers, executor, report)


def _finish(plan, rows, kept, stale, interrupted, out, started, cpu_s, workers, executor,
            report) -> SweepResult:  # fmt: skip
    elapsed = time.perf_counter() - started
    result_rows = list(rows.values())
    result = SweepResult(
        name=plan.spec.name, runs=len(plan.runs),
        completed=sum(1 for r in result_rows if not r["failed"]),
        diverged=sum(1 for r in result_rows if r.get("diverged")),
        failed=sum(1 for r in result_rows if r["failed"]), resumed=len(kept),
        stale_dropped=stale, interrupted=interrupted, table=out / RESULTS_PARQUET,
        csv=out / RESULTS_CSV, report=out / REPORT, elapsed_s=elapsed,
        cpu_s=cpu_s, workers=workers,
        executor=executor if isinstance(executor, str) else "callable",
    )  # fmt: skip
    if report:
        from qcar_mj.studies.sweep_report import write_sweep_report

        try:
            write_sweep_report(plan, result_rows, out, result)
        except KeyboardInterrupt:  # the rows are written; the report is what stopped
            result = dataclasses.replace(result, interrupted=True)
    return result


def _drive(plan: SweepPlan, pool: _Pool, jobs: Sequence[BatchJob],
           rows: dict[str, dict[str, Any]], out: Path, bar,
           worker_cpu: list[float]) -> None:  # fmt: skip
    """Submit the jobs, collect results, retry a failed batch once, write after each.

    A worker that dies breaks a process pool: every job it holds fails with it. The pool
    is rebuilt; the jobs it was running become suspects and run again one at a time,
    alone in the pool, so a job that breaks it alone is the one whose worker died: it
    is retried once and then recorded as failed rows, and the others are not blamed.
    """
    attempts = {job.number: 0 for job in jobs}
    queue: list[BatchJob] = list(jobs)
    suspects: list[BatchJob] = []
    pending: dict[Any, BatchJob] = {}
    running: dict[int, bool] = {}

    def submit(job: BatchJob) -> None:
        attempts[job.number] += 1
        try:
            pending[pool.submit(job)] = job
        except cf.process.BrokenProcessPool as exc:
            # a worker died since the last wait: the pool refuses new jobs at once. This
            # one never ran (not an attempt); it is handled with the jobs the pool lost.
            attempts[job.number] -= 1
            refused: cf.Future = cf.Future()
            refused.set_exception(exc)
            pending[refused] = job

    def fail(job: BatchJob, error: str) -> None:
        for index in job.indices:
            run = plan.runs[index]
            rows[run.run_id] = _row(plan, run, None, error)
        if bar is not None:
            bar.update(len(job.indices))

    while queue or suspects or pending:
        if suspects:
            if not pending:
                submit(suspects.pop(0))
        else:
            while queue and len(pending) < pool.window:
                submit(queue.pop(0))
        for future, job in pending.items():
            state = getattr(future, "running", None)
            running[job.number] = bool(state()) if callable(state) else True
        alone = len(pending) == 1
        broken: list[BatchJob] = []
        for future in pool.wait(list(pending)):
            job = pending.pop(future)
            try:
                results = future.result()
            except cf.process.BrokenProcessPool:
                broken.append(job)
                continue
            except Exception as exc:  # the batch raised, or a Dask worker died
                if attempts[job.number] < BATCH_ATTEMPTS:
                    queue.append(job)
                else:
                    fail(job, f"{type(exc).__name__}: {exc}")
                    write_table(plan, list(rows.values()), out)
                continue
            for index, result in zip(job.indices, results, strict=True):
                run = plan.runs[index]
                rows[run.run_id] = _row(plan, run, result)
                worker_cpu[0] += result["worker_cpu_s"]
            if bar is not None:
                bar.update(len(job.indices))
            write_table(plan, list(rows.values()), out)
        if not broken:
            continue
        lost = broken + list(pending.values())
        pending.clear()
        if pool.restartable:
            pool.restart()
        for job in lost:
            if not pool.restartable:
                fail(job, "a worker died (the pool broke)")
            elif alone and job in broken:  # it broke the pool on its own
                if attempts[job.number] < BATCH_ATTEMPTS:
                    suspects.insert(0, job)
                else:
                    fail(job, "a worker died running this batch, twice")
            else:
                attempts[job.number] -= 1  # not attributed: it ran beside the culprit
                (suspects if running.get(job.number, True) else queue).append(job)
        write_table(plan, list(rows.values()), out)
