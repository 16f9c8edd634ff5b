"""Planning a sweep: every combination of its axes resolved into a scenario and a
controller, checked, and keyed.

`plan_sweep` turns a `SweepSpec` into a `SweepPlan`: the grid's product (in file order),
then the random samples, then the controllers, each a fully resolved scenario built and
checked by `qcar_mj.scenarios.parse_scenario` as ``qcar-mj run`` builds it, with its
controller built as ``run`` builds it, before any run starts. Each run is keyed by a hash
of everything that determines its result (`run_description`, `run_id_of`), which is how
a second run of the same sweep into the same folder resumes. What the batch engine cannot
run (a controller law without an array form, a road or delay without a compiled form) is
refused here.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import json
import math
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from qcar_mj.analysis.metrics import is_quarter_car, metric_keys
from qcar_mj.controllers.registry import CONTROLLER_NAMES, OPTIONS, is_file_reference
from qcar_mj.errors import InputError
from qcar_mj.experiment import build_controller
from qcar_mj.inputs.files import read_toml
from qcar_mj.scenarios import Scenario, parse_scenario
from qcar_mj.sim.batch import check_batchable
from qcar_mj.studies.sweeps.spec import DEFAULT_METRICS, RandomAxis, SweepSpec, finite_number
from qcar_mj.vehicle.model import resolve_model_path
from qcar_mj.vehicle.params import TYRE_LINEAR
from qcar_mj.version import __version__

__all__ = [
    "ENGINE",
    "PlannedRun",
    "SweepPlan",
    "plan_sweep",
    "run_description",
    "run_id_of",
]

#: Tag of the engine that computed a row: part of the run key, so rows of another
#: engine are not mistaken for this one's.
ENGINE = "qcar_mj.sim.batch/1"


@dataclasses.dataclass(frozen=True, eq=False)
class PlannedRun:
    """One run of a sweep, resolved.

    Attributes
    ----------
    index
        position in the plan (rows are written in this order).
    run_id
        hash of the resolved scenario, the controller and the versions.
    controller
        the controller's name.
    sample
        the random sample's number, or None.
    axis_values
        swept key -> value (the row's axis columns; the scenario file's
        units, SI).
    scenario
        the resolved scenario.
    built
        the controller, built as ``qcar-mj run`` builds it (shared between runs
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
        """The controllers of the runs, in plan order, each once."""
        return tuple(dict.fromkeys(r.controller for r in self.runs))

    @functools.cached_property
    def digest(self) -> str:
        """The sweep's hash: the first 20 hex digits of the SHA-256 of its run ids in plan
        order (two plans with the same runs have the same digest; any edit changes it)."""
        return hashlib.sha256(",".join(r.run_id for r in self.runs).encode()).hexdigest()[:20]


def _set_dotted(table: dict, key: str, value: Any) -> None:
    """Set ``table[a][b][c] = value`` for the key ``"a.b.c"``, making missing tables."""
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
    return finite_number(f"the base value of '{key}'", node)


def _relative_base(axis: RandomAxis, base: float, where: str) -> float:
    """``base`` if a relative axis around it makes a distribution: a width (a base value
    other than 0) and, for a log-uniform axis, positive bounds (a base value > 0)."""
    if axis.distribution == "log-uniform" and not base > 0:
        raise InputError(f"{where}: [[random.axis]] '{axis.key}': a log-uniform axis relative "
                         f"to the base value needs a base value > 0, and it is {base!r}; give "
                         "low and high")  # fmt: skip
    if base == 0:
        raise InputError(f"{where}: [[random.axis]] '{axis.key}': relative to a base value of "
                         f"0 the {axis.distribution} axis has no width; give "
                         + ("mean and std" if axis.distribution == "normal" else "low and high"))
    return base


def _samples(spec: SweepSpec, bases: Sequence[float]) -> np.ndarray:
    """(samples, axes) values of the random axes."""
    from scipy import stats  # here: 0.7 s of import that a grid sweep does not need

    n, d = spec.samples, len(spec.random_axes)
    if spec.method == "independent":
        unit = np.random.default_rng(spec.seed).random((n, d))
    elif spec.method == "latin-hypercube":
        unit = stats.qmc.LatinHypercube(d=d, seed=spec.seed).random(n)
    else:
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
    """The SHA-256 of a file's bytes (hex), cached while its mtime stays."""
    path = Path(path)
    return _digest(str(path.resolve()), path.stat().st_mtime_ns)


@functools.lru_cache(maxsize=32)
def _digest(path: str, mtime_ns: int) -> str:
    """`_file_digest`'s cached worker (``mtime_ns`` is part of the cache key, in ns)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def run_description(scenario: Scenario, controller: str) -> dict[str, Any]:
    """Everything that determines a run's result (what the run id hashes)."""
    model_path = resolve_model_path(scenario.model)
    plant = scenario.model_params.replace(**scenario.plant_overrides)
    # the initial state only when there is one: the ids of the runs from rest (every
    # sweep before [initial] existed) stay what they were, so their folders resume
    initial = {} if scenario.initial_state.at_rest else {"initial": scenario.initial_state.describe(
        scenario.model_params.dofs, scenario.model_params.corner_names)}  # fmt: skip
    # the tyre law likewise only when it is not the paper's linear tyre (it is no number
    # of the flat parameters, and a unilateral run must not share a linear run's id)
    tyre = {} if plant.tyre == TYRE_LINEAR else {"tyre": plant.tyre}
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
        **initial,
        **tyre,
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

    Raises
    ------
    InputError
        an axis value or key that makes no valid scenario, or a controller
        name or option the registry refuses; the message names the axis and value.
    """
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
        if is_file_reference(name):
            raise InputError(f"{where}: [sweep] controllers: '{name}' cannot run in a batch: "
                             "a class of your own has no compiled law (run it with "
                             "qcar-mj run)")  # fmt: skip
        if name not in CONTROLLER_NAMES:
            raise InputError(f"{where}: [sweep] controllers: unknown controller '{name}' "
                             f"(allowed: {', '.join(CONTROLLER_NAMES)})")  # fmt: skip
    bases = [_relative_base(a, _base_value(base, base_table, a.key), where)
             if a.relative is not None else math.nan for a in spec.random_axes]  # fmt: skip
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
                        built[key] = build_controller(scenario, name)
                    except InputError as exc:
                        raise InputError(f"{where}: {label}: {exc}") from None
                runs.append(PlannedRun(
                    index=len(runs), run_id=run_id_of(description), controller=name,
                    sample=s if spec.random_axes else None,
                    axis_values=dict(assignments), scenario=scenario, built=built[key],
                ))  # fmt: skip
    spec = _with_metrics(spec, runs, where)
    _check_distinct(runs, where)
    _check_axis_kinds(spec, runs, where)
    _check_batchable(runs, where)
    return SweepPlan(spec, tuple(runs))


def _vehicles(runs: Sequence[PlannedRun]) -> list[tuple[tuple[str, ...], tuple[str, ...]]]:
    """The (corner names, chassis dofs) of the plan's vehicles, each once, in plan order."""
    return list(dict.fromkeys((r.scenario.model_params.corner_names, r.scenario.model_params.dofs)
                              for r in runs))  # fmt: skip


def _with_metrics(spec: SweepSpec, runs: Sequence[PlannedRun], where: str) -> SweepSpec:
    """``spec`` with its metrics checked against the plan's vehicles, or, when the file
    names none, `DEFAULT_METRICS` as each vehicle has them: the key itself on a quarter
    car, the first corner's (``itae_suspension_fl``) on a car with several (our choice)."""
    vehicles = _vehicles(runs)
    known: dict[str, None] = {}
    for corners, dofs in vehicles:
        known.update(dict.fromkeys(metric_keys(corners, dofs)))
    if not spec.metrics:
        defaults: dict[str, None] = {}
        for corners, dofs in vehicles:
            suffix = "" if is_quarter_car(corners, dofs) or len(corners) == 1 else f"_{corners[0]}"
            defaults.update(dict.fromkeys(f"{m}{suffix}" for m in DEFAULT_METRICS))
        return dataclasses.replace(spec, metrics=tuple(m for m in defaults if m in known))
    unknown_metrics = [m for m in spec.metrics if m not in known]
    if unknown_metrics:
        raise InputError(f"{where}: [sweep] metrics: unknown metric '{unknown_metrics[0]}' "
                         f"(e.g. {', '.join(list(known)[:6])}, ...)")  # fmt: skip
    return spec


def _label(run: PlannedRun) -> str:
    """How a message names a run: its axes' values and its controller."""
    axes = ", ".join(f"axis '{k}' = {v!r}" for k, v in run.axis_values.items())
    return f"{axes or 'the base scenario'} (controller {run.controller})"


def _check_distinct(runs: Sequence[PlannedRun], where: str) -> None:
    """Refuse two runs that resolve to the same run (one run id), naming both points."""
    first: dict[str, PlannedRun] = {}
    for run in runs:
        other = first.setdefault(run.run_id, run)
        if other is not run:
            raise InputError(f"{where}: {_label(other)} and {_label(run)} resolve to the same "
                             "run (an axis value that changes nothing?)")  # fmt: skip


def _kind(value: Any) -> str:
    """The kind of an axis value, as a table column holds it."""
    if isinstance(value, bool):
        return "true/false"
    if isinstance(value, int | float):
        return "number"
    if isinstance(value, str):
        return "text"
    return "table or list"  # written as its JSON text


def _check_axis_kinds(spec: SweepSpec, runs: Sequence[PlannedRun], where: str) -> None:
    """Refuse an axis whose values mix kinds (a number and a text, ...): a column of the
    results table holds one."""
    for key in spec.axis_keys:
        kinds = dict.fromkeys(_kind(r.axis_values[key]) for r in runs if key in r.axis_values)
        if len(kinds) > 1:
            raise InputError(f"{where}: axis '{key}': its values mix kinds ({' and '.join(kinds)});"
                             " give them one")  # fmt: skip


def _check_batchable(runs: Sequence[PlannedRun], where: str) -> None:
    """Refuse, before any work, what the batch engine cannot run
    (`qcar_mj.sim.batch.check_batchable`)."""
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

