"""MuJoCo against the SciPy references, with observed convergence orders.

Each `ValidationCase` is run by MuJoCo (`qcar_mj.sim.simulate`) at several timesteps and
compared with an independent solution sampled at the control instants:

- quarter cars (cases (a)-(f), ``params`` a `QuarterCarParams`): the SciPy reference of
  eq. (2), `qcar_mj.reference.quarter_car`;
- half and full cars (cases (g)-(j), ``params`` a `VehicleParams`): the SciPy reference
  of the hand-derived multibody equations, `qcar_mj.reference.multibody`;
- the unilateral tyre (``tyre="unilateral"``): case (l), a quarter car whose wheel leaves
  the road, against the quarter-car reference's own unilateral law and lift-off events;
  case (m), a full car whose left wheels leave the road behind a one-sided bump, against
  the multibody reference's own unilateral law, static loads and lift-off events;
- decoupling (case (k1), ``compare_with="quarter_cars"``): a half car of dynamic index 1
  against two quarter cars run by MuJoCo's quarter-car path; (case (k2),
  ``compare_with="half_car"``): a full car on identical tracks without anti-roll bars
  against its half car (`qcar_mj.vehicle.description.half_car_of`) run by MuJoCo.

The linearisation cases (n1)-(n3) (`LinearisationCase`) compare MuJoCo's own
linearisation (`qcar_mj.analysis.linearise`) with the analytic A of
`qcar_mj.controllers.linear_model`: `run_linearisation_case`, a `LinearisationResult`
with the row-wise relative difference of A and of the modes' eigenvalues
(``max_error_zs``, ``max_error_zu`` and ``order`` are null in the JSON: no trajectory).

The largest differences over the control instants are reported: in z_s and z_u (m; for
several corners the largest over the corners, also given per corner) and in each chassis
coordinate (heave m, pitch rad, roll rad), with the observed order of convergence, the
slope of log(error) against log(timestep). A case passes when its error at the default
timestep is within the tolerance and, where a minimum order is set, the observed order
reaches it.

`run_case` takes a second case for the MuJoCo side, so a test can break one side only
(drop the cubic term, shift the delay, give the rear axle the front's road, or edit the
compiled MuJoCo model through ``model_edit``) and see the check fail.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from qcar_mj.analysis.linearise import linearise, relative_difference
from qcar_mj.analysis.modes import analytic_modes, compare_modes, mujoco_modes
from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.controllers.linear_model import linear_vehicle
from qcar_mj.controllers.open_loop import OpenLoopForce, PassiveController
from qcar_mj.inputs.roads import Road
from qcar_mj.inputs.tracks import CornerRoads, Tracks
from qcar_mj.reference.cases import (
    COMPARE_HALF_CAR,
    COMPARE_QUARTER_CARS,
    COMPARE_REFERENCE,
    LinearisationCase,
    ValidationCase,
    default_cases,
)
from qcar_mj.reference.multibody import (
    MultibodySolution,
    corner_road_inputs,
    replay_multibody,
)
from qcar_mj.reference.quarter_car import REFERENCE_RTOL, replay
from qcar_mj.sim.settings import SimSettings
from qcar_mj.sim.simulate import simulate
from qcar_mj.vehicle.description import half_car_of, load_description
from qcar_mj.vehicle.model import build_vehicle, load_vehicle
from qcar_mj.vehicle.params import (
    DOF_UNITS,
    TYRE_LINEAR,
    QuarterCarParams,
    VehicleParams,
)

__all__ = [
    "CaseResult",
    "Comparison",
    "LinearisationResult",
    "format_table",
    "observed_order",
    "run_case",
    "run_linearisation_case",
    "run_validation",
]


@dataclasses.dataclass(frozen=True)
class CaseResult:
    """The outcome of one case; one entry per timestep unless said otherwise.

    Attributes
    ----------
    errors_zs_m, errors_zu_m
        largest |Δz_s|, |Δz_u| over the instants and the corners (m).
    order
        observed order of the larger of the two (None if not computed).
    reference_error_estimate_m
        the reference against a 100x looser one (m); None
        when the comparison is with another MuJoCo run.
    dofs, errors_dofs
        the chassis dofs and, per dof, the largest |Δq| at each
        timestep (heave m, pitch rad, roll rad).
    corners, errors_zs_corners_m, errors_zu_corners_m
        the corners and the largest
        |Δz_s|, |Δz_u| of each at the default timestep (m).
    compared_with
        what MuJoCo was compared with, in words.
    kinks_mujoco, kinks_reference
        damper kinks (zero crossings of ḋ with b_e != b_c)
        the MuJoCo run located at the default timestep and the multibody reference
        ended a piece at (None where not counted: the quarter-car reference, cases k).
    tyre, tyre_events_mujoco, tyre_events_reference
        the tyre law and, for a
        unilateral tyre, the lift-offs and touch-downs the MuJoCo run located at the
        default timestep and those the reference found (else None; the JSON has
        these keys only for a unilateral case).
    """

    name: str
    description: str
    timesteps_s: tuple[float, ...]
    errors_zs_m: tuple[float, ...]
    errors_zu_m: tuple[float, ...]
    order: float | None
    min_order: float | None
    tolerance_m: float
    reference_error_estimate_m: float | None
    elapsed_s: float
    dofs: tuple[str, ...] = ("heave",)
    errors_dofs: tuple[tuple[float, ...], ...] = ()
    corners: tuple[str, ...] = ("fl",)
    errors_zs_corners_m: tuple[float, ...] = ()
    errors_zu_corners_m: tuple[float, ...] = ()
    compared_with: str = "SciPy reference (quarter_car.py)"
    kinks_mujoco: int | None = None
    kinks_reference: int | None = None
    tyre: str = TYRE_LINEAR
    tyre_events_mujoco: int | None = None
    tyre_events_reference: int | None = None

    @property
    def max_error_zs(self) -> float:
        """Largest |z_s(MuJoCo) - z_s(reference)| at the default timestep (m), all corners."""
        return self.errors_zs_m[-1]

    @property
    def max_error_zu(self) -> float:
        return self.errors_zu_m[-1]

    @property
    def max_error_dofs(self) -> dict[str, float]:
        """Largest |Δq| of each chassis dof at the default timestep (m or rad)."""
        return {dof: errors[-1] for dof, errors in zip(self.dofs, self.errors_dofs, strict=True)}

    @property
    def passed(self) -> bool:
        within = max(self.max_error_zs, self.max_error_zu) <= self.tolerance_m
        ordered = self.min_order is None or (
            self.order is not None and self.order >= self.min_order
        )
        return within and ordered

    def as_json(self) -> dict:
        out = {
            "name": self.name,
            "description": self.description,
            "max_error_zs": self.max_error_zs,
            "max_error_zu": self.max_error_zu,
            "order": self.order,
            "passed": self.passed,
            "min_order": self.min_order,
            "tolerance_m": self.tolerance_m,
            "timesteps_s": list(self.timesteps_s),
            "errors_zs_m": list(self.errors_zs_m),
            "errors_zu_m": list(self.errors_zu_m),
            "reference_error_estimate_m": self.reference_error_estimate_m,
            "elapsed_s": self.elapsed_s,
            "compared_with": self.compared_with,
            "dofs": list(self.dofs),
            "dof_units": {dof: DOF_UNITS[dof] for dof in self.dofs},
            "errors_dofs": {
                dof: list(errors) for dof, errors in zip(self.dofs, self.errors_dofs, strict=True)
            },
            "corners": list(self.corners),
            "damper_kinks_mujoco": self.kinks_mujoco,
            "damper_kinks_reference": self.kinks_reference,
        }
        for key, values in (("zs", self.errors_zs_corners_m), ("zu", self.errors_zu_corners_m)):
            out[f"max_error_{key}_by_corner"] = dict(zip(self.corners, values, strict=True))
        for dof, value in self.max_error_dofs.items():
            out[f"max_error_{dof}"] = value
        if self.tyre != TYRE_LINEAR:
            out["tyre"] = self.tyre
            out["tyre_events_mujoco"] = self.tyre_events_mujoco
            out["tyre_events_reference"] = self.tyre_events_reference
        return out


@dataclasses.dataclass(frozen=True)
class LinearisationResult:
    """The outcome of a linearisation case (n1)-(n3).

    Attributes
    ----------
    max_relative_error
        row-wise relative difference of MuJoCo's A (in the analytic state) from
        the analytic A (`qcar_mj.analysis.linearise.relative_difference`).
    max_relative_error_B
        the same for B_u (per actuator).
    max_relative_difference_modes
        the largest |Δλ|/|λ| over the modes matched by name.
    tolerance
        the pass threshold on ``max_relative_error``.
    """

    name: str
    description: str
    max_relative_error: float
    max_relative_error_B: float
    max_relative_difference_modes: float
    tolerance: float
    centred: bool
    elapsed_s: float
    dofs: tuple[str, ...]
    corners: tuple[str, ...]
    compared_with: str = "analytic A (controllers/linear_model.py)"

    max_error_zs = None
    max_error_zu = None
    order = None
    min_order = None

    @property
    def max_error_dofs(self) -> dict[str, float]:
        return {}

    @property
    def passed(self) -> bool:
        worst = max(self.max_relative_error, self.max_relative_error_B)
        return bool(np.isfinite(worst) and worst <= self.tolerance)

    def as_json(self) -> dict:
        return {
            "name": self.name,
            "description": self.description,
            "max_error_zs": None,
            "max_error_zu": None,
            "order": None,
            "passed": self.passed,
            "max_relative_error": self.max_relative_error,
            "max_relative_error_B": self.max_relative_error_B,
            "max_relative_difference_modes": self.max_relative_difference_modes,
            "tolerance": self.tolerance,
            "centred": self.centred,
            "elapsed_s": self.elapsed_s,
            "compared_with": self.compared_with,
            "dofs": list(self.dofs),
            "corners": list(self.corners),
        }


def run_linearisation_case(case: LinearisationCase) -> LinearisationResult:
    """MuJoCo's linearisation of ``case.model`` (edited by ``case.model_edit``) against
    the analytic model of the parameters it holds."""
    started = time.perf_counter()
    vehicle = load_vehicle(case.model, overrides=dict(case.overrides) or None)
    params = vehicle.params  # read before any edit: the analytic side stays true
    if case.model_edit is not None:
        case.model_edit(vehicle.model)
    lin = linearise(vehicle, centred=case.centred)
    A, B = lin.in_analytic_state()
    analytic = linear_vehicle(params)
    comparison = compare_modes(analytic_modes(params), mujoco_modes(lin))
    return LinearisationResult(
        name=case.name, description=case.description,
        max_relative_error=relative_difference(analytic.A, A),
        max_relative_error_B=relative_difference(analytic.B_u, B),
        max_relative_difference_modes=comparison.max_relative_difference,
        tolerance=case.tolerance, centred=case.centred,
        elapsed_s=time.perf_counter() - started, dofs=params.dofs, corners=params.corner_names,
    )  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Comparison:
    """The other side of a comparison sampled at the MuJoCo run's instants (SI).

    ``t`` (n,); ``q`` (n, D) chassis coordinates; ``zs``, ``zs_dot``, ``zu``, ``zu_dot``
    (n, C) per corner, in the MuJoCo vehicle's corner order.
    """

    t: np.ndarray
    q: np.ndarray
    zs: np.ndarray
    zs_dot: np.ndarray
    zu: np.ndarray
    zu_dot: np.ndarray


def observed_order(timesteps_s: Sequence[float], errors_m: Sequence[float]) -> float | None:
    """Least-squares slope of log(error) against log(timestep); None if any error is 0."""
    errors = np.asarray(errors_m, dtype=float)
    if len(errors) < 2 or np.any(errors <= 0.0) or not np.all(np.isfinite(errors)):
        return None
    slope, _ = np.polyfit(np.log(np.asarray(timesteps_s)), np.log(errors), 1)
    return float(slope)


def _settings(case: ValidationCase, timestep_s: float) -> SimSettings:
    return SimSettings(
        duration_s=case.duration_s, control_rate_hz=case.control_rate_hz,
        timestep_s=timestep_s, integrator=case.integrator,
        locate_damper_kinks=case.locate_damper_kinks,
        locate_tyre_events=case.locate_tyre_events,
    )  # fmt: skip


def _mujoco_run(case: ValidationCase, timestep_s: float, controller) -> Trajectory:
    """The MuJoCo side of ``case`` at one timestep."""
    if isinstance(case.params, QuarterCarParams):
        overrides = case.params.as_dict()
        if case.tyre != TYRE_LINEAR:
            overrides["tyre"] = case.tyre
        vehicle = load_vehicle(overrides=overrides)
    else:
        p = case.params
        # flat_dict leaves out the inertias of rotations the vehicle lacks; MuJoCo's body
        # needs all three to be a physical inertia.
        overrides = {**p.flat_dict(), "i_pitch": p.i_pitch, "i_roll": p.i_roll, "i_yaw": p.i_yaw}
        if case.tyre != TYRE_LINEAR:
            overrides["tyre"] = case.tyre
        vehicle = load_vehicle(case.model, overrides=overrides)
        _check_geometry(case, vehicle.params)
    if case.model_edit is not None:
        case.model_edit(vehicle.model)
    return simulate(
        vehicle, case.road, controller, delay=case.delay, settings=_settings(case, timestep_s)
    )


def _check_geometry(case: ValidationCase, loaded: VehicleParams) -> None:
    """The case's vehicle must be the model's: same dofs, corners and positions."""
    p = case.params
    same = loaded.dofs == p.dofs and loaded.corner_names == p.corner_names and all(
        abs(a.x_m - b.x_m) <= 1e-12 and abs(a.y_m - b.y_m) <= 1e-12
        for a, b in zip(loaded.corners, p.corners, strict=True)
    )
    if not same:
        raise ValueError(f"case '{case.name}': the geometry of its params is not {case.model}'s")


def _reference_roads(case: ValidationCase) -> tuple[Road, ...]:
    """The road under each corner for the reference side, mapped by the reference's own
    `corner_road_inputs` (a `CornerRoads` is taken as it is)."""
    road, params = case.road, case.vehicle_params
    if isinstance(road, CornerRoads):
        return road.roads
    if isinstance(road, Tracks):
        return corner_road_inputs(road.left, road.right, road.speed_m_per_s, params)
    return corner_road_inputs(road, None, None, params)


def _as_columns(array: np.ndarray) -> np.ndarray:
    array = np.asarray(array, dtype=float)
    return array.reshape(len(array), -1)


def _reference(case: ValidationCase, run: Trajectory, rtol: float):
    """The SciPy reference replaying ``run``'s commands through ``case``'s delays."""
    if isinstance(case.params, QuarterCarParams):
        return replay(
            run.t, run.u_limited[:, 0], case.params, case.road, delay=case.delay, rtol=rtol,
            tyre=case.tyre,
        )
    return replay_multibody(
        run.t, run.u_limited, case.params, _reference_roads(case), delays=case.delay, rtol=rtol,
        tyre=case.tyre,
    )


def _quarter_cars(case: ValidationCase, timestep_s: float) -> Comparison:
    """Case k1's other side: each corner of a dynamic-index-1 half car as a MuJoCo quarter
    car with its static share of the sprung mass, on its own corner's road."""
    p = case.params
    if p.dofs != ("heave", "pitch") or p.n_corners != 2:
        raise ValueError(f"case '{case.name}': needs a half car with two corners")
    front, rear = p.corners
    wheelbase = front.x_m - rear.x_m
    if not (wheelbase > 0 and math.isclose(p.i_pitch, p.m_s * front.x_m * -rear.x_m)):
        raise ValueError(f"case '{case.name}': needs i_pitch = m_s a b, front corner first")
    shares = (p.m_s * -rear.x_m / wheelbase, p.m_s * front.x_m / wheelbase)
    runs = []
    for corner, share, road in zip(p.corners, shares, _reference_roads(case), strict=True):
        quarter = QuarterCarParams(m_s=share, **corner.coefficients())
        vehicle = load_vehicle("quarter_car", overrides=quarter.as_dict())
        runs.append(simulate(vehicle, road, PassiveController(),
                             settings=_settings(case, timestep_s)))  # fmt: skip
    zs = np.column_stack([r.zs[:, 0] for r in runs])
    zs_dot = np.column_stack([r.zs_dot[:, 0] for r in runs])
    # z_s,f = z - x_f θ, z_s,r = z - x_r θ solved for z and θ.
    theta = (zs[:, 1] - zs[:, 0]) / wheelbase
    heave = (-rear.x_m * zs[:, 0] + front.x_m * zs[:, 1]) / wheelbase
    return Comparison(
        t=runs[0].t, q=np.column_stack([heave, theta]), zs=zs, zs_dot=zs_dot,
        zu=np.column_stack([r.zu[:, 0] for r in runs]),
        zu_dot=np.column_stack([r.zu_dot[:, 0] for r in runs]),
    )  # fmt: skip


def _half_car(case: ValidationCase, timestep_s: float) -> Comparison:
    """Case k2's other side: the full car's half car (`half_car_of`) run by MuJoCo on the
    left track, each full-car corner compared with its axle's corner, the roll with 0."""
    p = case.params
    road = case.road
    if isinstance(road, Tracks):
        if road.right is not None and road.right is not road.left:
            raise ValueError(f"case '{case.name}': needs identical left and right tracks")
        road = Tracks(road.left, speed_m_per_s=road.speed_m_per_s)
    description = dataclasses.replace(load_description(case.model), params=p)
    half = half_car_of(description)
    vehicle = build_vehicle(half)
    run = simulate(vehicle, road, PassiveController(), settings=_settings(case, timestep_s))
    axle = {c: bar.axle for bar in p.anti_roll_bars for c in (bar.left, bar.right)}
    columns = [half.params.corner_names.index(axle[c]) for c in p.corner_names]
    return Comparison(
        t=run.t, q=np.column_stack([run.q, np.zeros(len(run.t))]),
        zs=run.zs[:, columns], zs_dot=run.zs_dot[:, columns],
        zu=run.zu[:, columns], zu_dot=run.zu_dot[:, columns],
    )  # fmt: skip


def _max_abs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Largest |a - b| over the instants, per column (shape (columns,))."""
    return np.max(np.abs(_as_columns(a) - _as_columns(b)), axis=0)


def run_case(
    case: ValidationCase,
    mujoco_case: ValidationCase | None = None,
    *,
    on_default_run: Callable[[ValidationCase, Trajectory, object], None] | None = None,
) -> CaseResult:
    """Compare MuJoCo (running ``mujoco_case``, default ``case``) with the other side of
    ``case`` (its reference, or the MuJoCo runs of cases k1, k2) at every timestep.

    The reference replays what the MuJoCo run commanded, through the case's own delays:
    its force jump instants are found independently of the MuJoCo queues.
    ``on_default_run`` receives the MuJoCo run at the default timestep and the other side
    (an `AnalyticSolution`, a `MultibodySolution` or a `Comparison`), e.g. to record
    their difference (`qcar_mj.reference.differences.validation_differences`).
    """
    started = time.perf_counter()
    mj = mujoco_case or case
    if mj.force is not None and case.compare_with != COMPARE_REFERENCE:
        raise ValueError(f"case '{case.name}': the decoupling cases are passive")
    controller = OpenLoopForce(mj.force) if mj.force is not None else PassiveController()
    errors_zs, errors_zu, errors_q = [], [], []
    corner_zs = corner_zu = kinks_mujoco = tyre_events_mujoco = None
    reference = reference_check = None
    for timestep in case.timesteps_s:
        run = _mujoco_run(mj, timestep, controller)
        if case.compare_with == COMPARE_QUARTER_CARS:
            other = _quarter_cars(case, timestep)
        elif case.compare_with == COMPARE_HALF_CAR:
            other = _half_car(case, timestep)
        else:
            if reference is None:
                reference = _reference(case, run, REFERENCE_RTOL)
                reference_check = _reference(case, run, REFERENCE_RTOL * 100)
            other = reference
        if timestep == case.default_timestep_s:
            kinks_mujoco = run.diagnostics.get("damper_kinks_located")
            tyre_events_mujoco = run.diagnostics.get("tyre_events_located")
            if on_default_run is not None:
                on_default_run(case, run, other)
        other_q = getattr(other, "q", None)
        if other_q is None:  # a quarter car's heave is its z_s
            other_q = other.zs
        per_corner_zs, per_corner_zu = _max_abs(run.zs, other.zs), _max_abs(run.zu, other.zu)
        errors_zs.append(float(np.max(per_corner_zs)))
        errors_zu.append(float(np.max(per_corner_zu)))
        errors_q.append(_max_abs(run.q, other_q))
        corner_zs, corner_zu = per_corner_zs, per_corner_zu
    worst = np.maximum(errors_zs, errors_zu)
    estimate = None
    if reference is not None:
        estimate = float(
            max(np.max(np.abs(reference.zs - reference_check.zs)),
                np.max(np.abs(reference.zu - reference_check.zu)))
        )  # fmt: skip
    params = case.vehicle_params
    compared_with = {
        COMPARE_QUARTER_CARS: "MuJoCo quarter cars (quarter_car model)",
        COMPARE_HALF_CAR: "MuJoCo half car (half_car_of)",
    }.get(case.compare_with)
    if compared_with is None:
        compared_with = "SciPy reference (" + (
            "quarter_car.py)" if isinstance(case.params, QuarterCarParams) else "multibody.py)"
        )
    return CaseResult(
        name=case.name,
        description=case.description,
        timesteps_s=tuple(case.timesteps_s),
        errors_zs_m=tuple(errors_zs),
        errors_zu_m=tuple(errors_zu),
        order=observed_order(case.timesteps_s, worst) if reference is not None else None,
        min_order=case.min_order,
        tolerance_m=case.tolerance_m,
        reference_error_estimate_m=estimate,
        elapsed_s=time.perf_counter() - started,
        dofs=params.dofs,
        errors_dofs=tuple(tuple(float(e[j]) for e in errors_q) for j in range(len(params.dofs))),
        corners=params.corner_names,
        errors_zs_corners_m=tuple(float(e) for e in corner_zs),
        errors_zu_corners_m=tuple(float(e) for e in corner_zu),
        compared_with=compared_with,
        kinks_mujoco=kinks_mujoco if isinstance(reference, MultibodySolution) else None,
        kinks_reference=reference.n_kinks if isinstance(reference, MultibodySolution) else None,
        tyre=case.tyre,
        tyre_events_mujoco=tyre_events_mujoco if case.tyre != TYRE_LINEAR else None,
        tyre_events_reference=len(reference.tyre_events_s)
        if case.tyre != TYRE_LINEAR and reference is not None else None,
    )


def run_validation(
    cases: Sequence[ValidationCase | LinearisationCase] | None = None,
    progress: Callable[[CaseResult | LinearisationResult], None] | None = None,
    on_default_run: Callable[[ValidationCase, Trajectory, object], None] | None = None,
) -> tuple[CaseResult | LinearisationResult, ...]:
    """Run every case (default: `default_cases`); see `run_case` for ``on_default_run``
    (not called for the linearisation cases, which have no run)."""
    results: list[CaseResult | LinearisationResult] = []
    for case in cases or default_cases():
        if isinstance(case, LinearisationCase):
            result: CaseResult | LinearisationResult = run_linearisation_case(case)
        else:
            result = run_case(case, on_default_run=on_default_run)
        if progress is not None:
            progress(result)
        results.append(result)
    return tuple(results)


def format_table(results: Sequence[CaseResult | LinearisationResult]) -> str:
    """A Markdown table of the results: errors (z_s and z_u over all corners, each chassis
    dof), observed order (with its minimum), the larger z error at each timestep, the
    tolerance on the z errors, verdict and run time; then
    one of the linearisation cases (relative differences of A, B and the eigenvalues)."""
    linear = [r for r in results if isinstance(r, LinearisationResult)]
    results = [r for r in results if not isinstance(r, LinearisationResult)]
    tables = [_trajectory_table(results)] if results else []
    if linear:
        rows = [f"| {r.name} | {r.max_relative_error:.2e} | {r.max_relative_error_B:.2e} | "
                f"{r.max_relative_difference_modes:.2e} | {r.tolerance:g} | "
                f"{'yes' if r.passed else 'NO'} | {r.elapsed_s:.1f} |" for r in linear]  # fmt: skip
        tables.append("\n".join([
            "| case | rel. diff. A | rel. diff. B | modes max Δλ/λ | tolerance | passed | s |",
            "|---|---|---|---|---|---|---|", *rows]))  # fmt: skip
    return "\n\n".join(tables)


def _trajectory_table(results: Sequence[CaseResult]) -> str:
    lines = [
        "| case | max err z_s (m) | max err z_u (m) | heave (m) | pitch (rad) | roll (rad) "
        "| order | errors at "
        + " / ".join(f"{1e3 * h:g}" for h in results[0].timesteps_s)
        + " ms | tolerance (m) | passed | s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        order = "—" if r.order is None else f"{r.order:.2f}"
        if r.min_order is not None:
            order += f" (≥ {r.min_order})"
        worst = " / ".join(
            f"{max(a, b):.2e}" for a, b in zip(r.errors_zs_m, r.errors_zu_m, strict=True)
        )
        dofs = r.max_error_dofs
        chassis = " | ".join(
            f"{dofs[d]:.2e}" if d in dofs else "—" for d in ("heave", "pitch", "roll")
        )
        lines.append(
            f"| {r.name} | {r.max_error_zs:.2e} | {r.max_error_zu:.2e} | {chassis} | {order} | "
            f"{worst} | {r.tolerance_m:g} | {'yes' if r.passed else 'NO'} | {r.elapsed_s:.1f} |"
        )
    return "\n".join(lines)
