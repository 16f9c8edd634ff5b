"""The sweep file: reading and checking a sweep TOML into a `SweepSpec`.

A sweep file names a base scenario and axes over any of its keys. This module reads the
file (with the checks every input file gets), checks every table and key, and returns
the parsed `SweepSpec`; it resolves nothing (`qcar_mj.studies.sweeps.plan` does).

Sweep file::

    [sweep]
    name = "mass-delay-map"           # optional; default the file's stem
    description = "..."
    base = "paper-2"                  # a bundled scenario or a .toml path (relative to this file)
    controllers = ["smc", "hinf"]     # optional; default the base scenario's controller
    map = ["vehicle.m_s", "delay.amplitude_s"]   # optional: the stability map's axes
    metrics = ["itae_suspension", "rms_sprung_acc"]   # optional: for the figures
    batch_size = 250                  # optional: runs per batch (`BATCH_SIZE_RUNS`)
    max_runs = 100000                 # optional: the most runs the sweep may plan (`MAX_RUNS`)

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
``controller.options.smc.k1``, ``sim.duration_s``, ``initial.heave_m``,
``initial.fl.zu_m``, ...). Values are in the scenario
file's units (SI: kg, N/m, N s/m, s, Hz). Grid axes combine as a product (in file
order), then the random samples, then the controllers.

Sizes are bounded before anything is allocated: the number of runs (grid points ×
samples × controllers, counted from the file's numbers) at most ``[sweep] max_runs``
(`MAX_RUNS` unless the file says, itself at most `MAX_RUNS_LIMIT`), a range's point
count and the samples likewise, and at most `MAX_AXES` swept keys. The name becomes a
folder name (``qcar_mj_sweep_<name>``): one path component, without control
characters. Every number of the sweep that
the paper does not print (ranges, seeds, sample counts, batch sizes) is our choice, said
so in the bundled files.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from qcar_mj.checks import check_keys
from qcar_mj.errors import InputError
from qcar_mj.inputs.files import MAX_TEXT_BYTES, bundled_or_path, check_readable, read_toml
from qcar_mj.scenarios import bundled_dir, bundled_scenarios

__all__ = [
    "BATCH_SIZE_RUNS",
    "DEFAULT_METRICS",
    "MAX_AXES",
    "MAX_NAME_BYTES",
    "MAX_RUNS",
    "MAX_RUNS_LIMIT",
    "GridAxis",
    "RandomAxis",
    "SweepSpec",
    "bundled_sweeps",
    "bundled_sweeps_dir",
    "finite_number",
    "load_sweep",
    "parse_sweep",
]

#: Runs per batch unless the sweep says otherwise: our choice. A batch amortises the
#: model build and the compiled call over its replicas (about 0.3 ms of building per
#: quarter-car replica); smaller batches spread better over workers, show progress in
#: finer steps and lose less when a worker dies.
BATCH_SIZE_RUNS = 250
#: The metrics of the report's figures and tables unless ``[sweep] metrics`` says: these
#: keys on a quarter car, the same quantities at the first corner on a car with several
#: (``itae_suspension_fl``, ...; our choice: `qcar_mj.studies.sweeps.plan` resolves them).
DEFAULT_METRICS = ("itae_suspension", "rms_sprung_acc", "max_suspension_travel", "rms_control")
#: The most runs a sweep may plan unless ``[sweep] max_runs`` says (our choice. Planning
#: measured 1.4 ms per run for the bundled monte-carlo on a quiet machine and 15 ms per
#: distinct scenario under a load of 13 on 2 cores, about 6 kB each: 100 000 runs plan in
#: minutes to half an hour and a few hundred MB).
MAX_RUNS = 100_000
#: The largest ``[sweep] max_runs`` accepted (our choice: 10 M planned runs need tens of
#: GB before the first batch; split such a study into several sweeps).
MAX_RUNS_LIMIT = 10_000_000
#: The most swept keys (grid and random axes together) a sweep may have (our choice; a
#: full car has about 60 parameters; scipy's Sobol sampler stops at 21 201 dimensions).
MAX_AXES = 1000
#: The longest sweep name (bytes): the default folder ``qcar_mj_sweep_<name>`` and its
#: temporary files must stay within a file system's 255-byte names.
MAX_NAME_BYTES = 200
_DEFAULT_FOLDER_PREFIX = "qcar_mj_sweep_"

_SWEEP_KEYS = {"name", "description", "base", "controllers", "map", "metrics", "batch_size",
               "max_runs"}  # fmt: skip
_TOP_KEYS = {"sweep", "set", "grid", "random"}
_GRID_KEYS = {"key", "keys", "values", "range"}
_RANDOM_KEYS = {"samples", "seed", "method", "axis"}
_AXIS_KEYS = {"key", "distribution", "low", "high", "mean", "std", "relative"}
_DISTRIBUTIONS = ("uniform", "normal", "log-uniform")
_METHODS = ("independent", "latin-hypercube", "sobol")
_SCENARIO_TABLES = ("vehicle", "road", "delay", "controller", "sim", "initial")


@dataclasses.dataclass(frozen=True)
class GridAxis:
    """Keys set together, and their value tuples (one per point).

    Attributes
    ----------
    keys
        the dotted scenario keys this axis sets (one, or several moving together).
    values
        one tuple per grid point, one value per key, in the scenario file's
        units (SI).
    """

    keys: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]


@dataclasses.dataclass(frozen=True)
class RandomAxis:
    """One randomly sampled key: its distribution and parameters.

    Attributes
    ----------
    key
        the dotted scenario key.
    distribution
        ``"uniform"``, ``"normal"`` or ``"log-uniform"``.
    low, high
        bounds of a uniform or log-uniform axis (the key's unit, SI).
    mean, std
        of a normal axis (the key's unit, SI).
    relative
        instead of the above, a fraction of the base value: ±relative × base
        (uniform, log-uniform) or std = relative × |base| (normal); dimensionless.
    """

    key: str
    distribution: str
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None
    relative: float | None = None


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep file (module docstring), checked but not resolved.

    Attributes
    ----------
    name
        ``[sweep] name``, default the file's stem.
    description
        ``[sweep] description`` (may be empty).
    source
        the sweep file's path, as text.
    base
        the base scenario as given (a relative ``.toml`` path made relative to the
        sweep file).
    base_path
        the base scenario's file.
    controllers
        the controllers' registry names, or None for the base scenario's.
    fixed
        ``[set]``: dotted key -> value, applied to the base scenario.
    grid
        the ``[[grid]]`` axes, in file order.
    random_axes
        the ``[[random.axis]]`` axes (empty without ``[random]``).
    samples
        random samples (0 without ``[random]``).
    seed
        the random seed, or None.
    method
        ``"independent"``, ``"latin-hypercube"`` or ``"sobol"``.
    map_axes
        the one or two grid keys of the stability map (may be empty).
    metrics
        the metric keys of the report's figures and tables; empty when the file
        gives none (`plan_sweep` then puts the vehicle's defaults in its plan's spec,
        `DEFAULT_METRICS`).
    batch_size
        runs per batch (`BATCH_SIZE_RUNS` unless the file says).
    max_runs
        the most runs the sweep may plan (`MAX_RUNS` unless the file says).
    """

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
    max_runs: int = MAX_RUNS

    @property
    def axis_keys(self) -> tuple[str, ...]:
        """Every swept key, in column order."""
        return (*(k for g in self.grid for k in g.keys), *(a.key for a in self.random_axes))

    @property
    def default_folder(self) -> str:
        """The results folder when none is given: ``qcar_mj_sweep_<name>``."""
        return f"{_DEFAULT_FOLDER_PREFIX}{self.name}"


def bundled_sweeps_dir() -> Path:
    """The folder of the bundled sweep files (``qcar_mj/data/sweeps``)."""
    return Path(str(resources.files("qcar_mj") / "data" / "sweeps"))


def bundled_sweeps() -> tuple[str, ...]:
    """Names of the bundled sweep files (``delay-margin``, ...)."""
    return tuple(sorted(p.stem for p in bundled_sweeps_dir().glob("*.toml")))


def _where(path: Path) -> str:
    """How an error message names the sweep file."""
    return path.name


def finite_number(where: str, value: Any) -> float:
    """``value`` as a float if it is a finite int or float (bools refused), else an
    `InputError` saying ``"<where> must be a finite number"``."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _dotted(where: str, key: Any) -> str:
    """``key`` if it is a dotted key of a scenario table (and not the controller's name)."""
    if not isinstance(key, str) or not key or any(not part for part in key.split(".")):
        raise InputError(f"{where}: a key must be a dotted scenario key like 'vehicle.m_s', "
                         f"got {key!r}")  # fmt: skip
    if key.split(".")[0] not in _SCENARIO_TABLES:
        raise InputError(f"{where}: key '{key}' must start with one of "
                         f"{', '.join(_SCENARIO_TABLES)}")  # fmt: skip
    if key in ("controller.name",):
        raise InputError(f"{where}: sweep controllers with [sweep] controllers, not '{key}'")
    return key


def _range_values(where: str, spec: Any, max_runs: int) -> list[float]:
    """The values of ``range = {start, stop, num | step}`` (the key's unit), refused
    before they are made when they would be more than ``max_runs``."""
    check_keys(where, spec, {"start", "stop", "num", "step"})
    start = finite_number(f"{where} start", spec.get("start"))
    stop = finite_number(f"{where} stop", spec.get("stop"))
    if ("num" in spec) == ("step" in spec):
        raise InputError(f"{where}: give exactly one of 'num' and 'step'")
    if "num" in spec:
        num = spec["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise InputError(f"{where}: num must be an integer >= 1, got {num!r}")
        if num > max_runs:
            raise InputError(f"{where}: num = {num} is more than [sweep] max_runs = {max_runs}")
        return np.linspace(start, stop, num).tolist()
    step = finite_number(f"{where} step", spec["step"])
    if not step > 0 or stop < start:
        raise InputError(f"{where}: need step > 0 and stop >= start")
    ratio = (stop - start) / step  # may overflow to inf (a tiny step over a wide range)
    if not ratio + 1 <= max_runs:
        raise InputError(f"{where}: step = {step!r} makes {ratio + 1:.3g} points, more than "
                         f"[sweep] max_runs = {max_runs}")  # fmt: skip
    count = math.floor(ratio + 1e-9) + 1
    return [start + i * step for i in range(count)]


def _parse_grid(where: str, table: Any, max_runs: int) -> GridAxis:
    """One ``[[grid]]`` table (a range of at most ``max_runs`` points)."""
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
        values = [(v,) for v in _range_values(f"{where} range", table["range"], max_runs)]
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
    """One ``[[random.axis]]`` table."""
    check_keys(where, table, _AXIS_KEYS)
    key = _dotted(where, table.get("key"))
    distribution = table.get("distribution", "uniform")
    if distribution not in _DISTRIBUTIONS:
        raise InputError(f"{where}: distribution must be one of {', '.join(_DISTRIBUTIONS)}, "
                         f"got {distribution!r}")  # fmt: skip
    numbers = {k: finite_number(f"{where} {k}", table[k])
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

    Raises
    ------
    InputError
        a missing file, bad TOML, an unknown table or key, a bad value; the
        message names the file and the key.
    """
    path = bundled_or_path(name_or_path, ".toml", bundled_sweeps_dir(), "sweep", bundled_sweeps)
    table, _ = read_toml(path, "sweep file")  # the checks every input file gets (#9)
    try:
        return parse_sweep(table, path)
    except InputError as exc:
        raise InputError(f"{_where(path)}: {exc}") from None


def parse_sweep(table: Mapping[str, Any], path: Path) -> SweepSpec:
    """A sweep file's content (a TOML table, or the same mapping built in Python) as a
    `SweepSpec`.

    Parameters
    ----------
    table
        the file's tables (``sweep``, ``set``, ``grid``, ``random``).
    path
        the file it stands for: a relative base scenario path is taken relative
        to its folder, and its stem is the default name (it need not exist).

    Raises
    ------
    InputError
        an unknown table or key, or a bad value; the message names the
        table and key, not the file (`load_sweep` adds that).
    """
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
    name = _sweep_name(head.get("name", path.stem))
    max_runs = head.get("max_runs", MAX_RUNS)
    if (isinstance(max_runs, bool) or not isinstance(max_runs, int)
            or not 1 <= max_runs <= MAX_RUNS_LIMIT):  # fmt: skip
        raise InputError(f"[sweep] max_runs must be an integer from 1 to {MAX_RUNS_LIMIT}, "
                         f"got {max_runs!r}")  # fmt: skip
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
    if len(grid_tables) > MAX_AXES:
        raise InputError(f"[[grid]]: {len(grid_tables)} axes, more than {MAX_AXES}")
    grid = tuple(_parse_grid(f"[[grid]] #{i + 1}", g, max_runs)
                 for i, g in enumerate(grid_tables))  # fmt: skip
    random_axes: tuple[RandomAxis, ...] = ()
    samples, seed, method = 0, None, "independent"
    if "random" in table:
        rand = table["random"]
        check_keys("[random]", rand, _RANDOM_KEYS)
        samples = rand.get("samples")
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise InputError(f"[random] samples must be an integer >= 1, got {samples!r}")
        if samples > max_runs:
            raise InputError(f"[random] samples = {samples} is more than [sweep] max_runs = "
                             f"{max_runs}")  # fmt: skip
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
        if len(axes) + len(grid) > MAX_AXES:
            raise InputError(f"[[random.axis]]: {len(axes)} random axes and {len(grid)} grid "
                             f"axes, more than {MAX_AXES} in all")  # fmt: skip
        random_axes = tuple(_parse_random_axis(f"[[random.axis]] #{i + 1}", a)
                            for i, a in enumerate(axes))  # fmt: skip
    _check_run_count(grid, samples, controllers, max_runs)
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
    metrics = head.get("metrics", [])
    if (not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics)
            or ("metrics" in head and not metrics)):  # fmt: skip
        raise InputError("[sweep] metrics must be a non-empty list of metric keys")
    batch_size = head.get("batch_size", BATCH_SIZE_RUNS)
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise InputError(f"[sweep] batch_size must be an integer >= 1, got {batch_size!r}")
    return SweepSpec(
        name=name, description=str(head.get("description", "")),
        source=str(path), base=base, base_path=base_path, controllers=controllers,
        fixed=fixed, grid=grid, random_axes=random_axes, samples=samples, seed=seed,
        method=method, map_axes=map_axes, metrics=tuple(metrics), batch_size=batch_size,
        max_runs=max_runs,
    )  # fmt: skip


def _sweep_name(name: Any) -> str:
    """``[sweep] name`` if it can be a folder name's tail: one path component (no ``/``
    or ``\\``, not ``.`` or ``..``), no control characters, at most `MAX_NAME_BYTES`."""
    if not isinstance(name, str) or not name.strip():
        raise InputError(f"[sweep] name must be a non-empty string, got {name!r}")
    if ("/" in name or "\\" in name or name in (".", "..")
            or any(ord(ch) < 0x20 or ord(ch) == 0x7F for ch in name)):  # fmt: skip
        raise InputError(f"[sweep] name {name!r} must be one folder name (no '/', '\\', "
                         "'..' or control characters): it names the results folder")  # fmt: skip
    if len(name.encode()) > MAX_NAME_BYTES:
        raise InputError(f"[sweep] name is {len(name.encode())} bytes, more than "
                         f"{MAX_NAME_BYTES}")  # fmt: skip
    return name


def _check_run_count(grid: tuple[GridAxis, ...], samples: int,
                     controllers: tuple[str, ...] | None, max_runs: int) -> None:  # fmt: skip
    """Refuse a sweep of more than ``max_runs`` runs, counted before any is made (the
    base scenario's one controller when ``controllers`` is None)."""
    sizes = [len(g.values) for g in grid]
    runs = math.prod(sizes) * max(samples, 1) * (len(controllers) if controllers else 1)
    if runs > max_runs:
        parts = " × ".join([*(str(n) for n in sizes), f"{max(samples, 1)} samples",
                            f"{len(controllers) if controllers else 1} controllers"])  # fmt: skip
        raise InputError(f"the sweep has {runs:,} runs ({parts}), more than [sweep] max_runs "
                         f"= {max_runs}; raise max_runs (at most {MAX_RUNS_LIMIT}) or split "
                         "the sweep")  # fmt: skip

