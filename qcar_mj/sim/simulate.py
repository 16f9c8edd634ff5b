"""One run of one vehicle: model, road, delay, controller and settings in, `Trajectory` out.

`simulate` prepares the compiled pieces of a run and steps it in blocks of control
periods through the one compiled driver loop (`qcar_mj.sim.periods`), between which
Python reports progress, streams blocks to a recording and takes Ctrl-C:

- the roads under the corners as a compiled road table (`qcar_mj.inputs.road_kernel`),
  the delay of each corner and the controller's delay estimates as a delay table
  (`qcar_mj.inputs.delay_kernel`), and one delay queue per corner
  (`qcar_mj.inputs.delay_queue`) that the driver pushes into and the control callback
  reads;
- the plant's compiled callbacks (`qcar_mj.vehicle.plant`): eq. (1)'s forces at every
  integrator stage, the delayed commands;
- the controller's compiled law, or, for a controller written in Python, a C function
  pointer that calls it once per control instant with a `Measurement` and the queues as
  its history (`qcar_mj.inputs.python_functions`: the one way Python code enters the
  compiled path; roads and delay profiles written in Python enter the same way).

A divergent run (NaN, Inf, or a state or force beyond the stated bounds) raises
`DivergenceError`, carrying the trajectory up to the last good instant; any other
failure raises `SimulationError` (Ctrl-C: `SimulationInterrupted`) with the same.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from qcar_mj import interrupts
from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.controllers.base import Controller, Measurement
from qcar_mj.controllers.laws import LAW_PYTHON, LAW_SMC, N_SMC_INTERNALS
from qcar_mj.controllers.registry import law_of
from qcar_mj.errors import InputError, SimulationError
from qcar_mj.inputs.delay import DelayProfile, NoDelay
from qcar_mj.inputs.delay_kernel import delay_rows
from qcar_mj.inputs.delay_queue import (
    DEFAULT_HISTORY_MARGIN_S,
    MAX_JUMPS_PER_INTERVAL,
    ActuatorQueues,
    QueueHistoryError,
    new_queue_state,
)
from qcar_mj.inputs.python_functions import PYTHON_CONTROLLER, PythonErrors
from qcar_mj.inputs.road_kernel import road_rows, run_span_s
from qcar_mj.inputs.roads import Road
from qcar_mj.inputs.tracks import CornerRoads, Tracks, corner_roads, unique_roads
from qcar_mj.sim import periods as loop
from qcar_mj.sim.settings import InitialState, SimSettings
from qcar_mj.sim.stepping import COUNT_KINKS, COUNT_TYRE, INTEGRATOR_CODES, new_stepper_state
from qcar_mj.vehicle.disturbance import Disturbance, NoDisturbance
from qcar_mj.vehicle.model import INTEGRATORS, Vehicle
from qcar_mj.vehicle.params import TYRE_LINEAR, TYRE_UNILATERAL
from qcar_mj.vehicle.plant import Plant
from qcar_mj.version import __version__

__all__ = [
    "DivergenceError",
    "SimulationError",
    "SimulationInterrupted",
    "divergence_message",
    "simulate",
]

#: The unit of each quantity a divergence names (`qcar_mj.sim.periods.QUANTITIES`).
QUANTITY_UNITS = {"zs": "m", "zu": "m", "zs_dot": "m/s", "zu_dot": "m/s", "u": "N"}


def divergence_message(group: int, corner_suffix: str, value: float, t_s: float,
                       settings: SimSettings) -> tuple[str, str]:  # fmt: skip
    """(quantity, message) of a divergence of `qcar_mj.sim.periods.QUANTITIES` [group]
    at one corner, with the bound it passed: the one wording of every path (the exact
    driver's status and exception, the batch's rows)."""
    base = loop.QUANTITIES[group]
    bound = (settings.max_displacement_m if group < 2 else
             settings.max_velocity_m_per_s if group < 4 else settings.max_force_N)  # fmt: skip
    quantity = base + corner_suffix
    unit = QUANTITY_UNITS[base]
    what = "controller output " if base == "u" else ""
    return quantity, (f"diverged at t = {t_s:.6g} s: {what}{quantity} = {value:.6g} {unit}, "
                      f"beyond its bound {bound:g} {unit}")  # fmt: skip


class DivergenceError(SimulationError):
    """A state became NaN/Inf or left its bound; says when and which quantity."""

    def __init__(
        self, message: str, time_s: float, trajectory: Trajectory, quantity: str, value: float
    ) -> None:
        super().__init__(message, time_s, trajectory)
        self.quantity = quantity
        self.value = value


class SimulationInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run; ``trajectory`` holds it up to the last good instant."""

    def __init__(self, time_s: float, trajectory: Trajectory) -> None:
        super().__init__(f"interrupted at t = {time_s:.6g} s")
        self.time_s = time_s
        self.trajectory = trajectory


def simulate(
    vehicle: Vehicle,
    road: Road | Tracks | CornerRoads,
    controller: Controller,
    *,
    delay: DelayProfile | Sequence[DelayProfile] | None = None,
    settings: SimSettings | None = None,
    disturbance: Disturbance | None = None,
    initial_state: InitialState | None = None,
    progress: Callable[[float], None] | None = None,
    on_block: Callable[[Trajectory], None] | None = None,
    block_size: int = 1000,
) -> Trajectory:
    """Run one vehicle on its road under one controller (module docstring).

    Parameters
    ----------
    vehicle
        a compiled vehicle (`qcar_mj.vehicle.model.load_vehicle`), any corners.
    road
        one profile for every track, the left/right `Tracks`, or the road under
        each corner (`qcar_mj.inputs.tracks.corner_roads`); trailing axles meet the
        profile wheelbase / speed later.
    controller
        called at each control instant (`qcar_mj.controllers.Controller`),
        returns one force per corner (N).
    delay
        the actuator delay h(t) between controller and actuator: one profile for
        every corner or one per corner (none by default).
    settings
        duration, rates, timestep, integrator, limits.
    disturbance
        F_l on the sprung mass at each corner (none by default).
    initial_state
        deviations from equilibrium at t = 0.
    progress
        called with the fraction done (0..1) about a hundred times.
    on_block
        called with each new block of ``block_size`` samples as a
        `Trajectory` (for streaming to a recording), and with the last, shorter
        block when the run ends, also when it stops early (before the exception).
    block_size
        samples per block (the compiled loop returns to Python after each).

    Returns
    -------
    Trajectory
        The trajectory at every control instant, t = 0 .. duration inclusive.

    Raises
    ------
    DivergenceError, SimulationError, SimulationInterrupted
        the run stopped early;
        the exception carries the partial trajectory.
    """
    settings = settings or SimSettings()
    params = vehicle.params
    n_corners, n_dofs = len(vehicle.corners), len(params.dofs)
    roads = road if isinstance(road, CornerRoads) else corner_roads(road, params.corners)
    if roads.corners != vehicle.corner_names:
        raise InputError(
            f"the roads are for corners {list(roads.corners)}, the vehicle has "
            f"{list(vehicle.corner_names)}"
        )
    delays = _per_corner(delay, n_corners)
    disturbance = disturbance if disturbance is not None else NoDisturbance()
    initial_state = initial_state or InitialState()
    model = vehicle.model
    settings.check_steps(settings.timestep_s or float(model.opt.timestep))
    if block_size < 1:
        raise InputError(f"block_size must be >= 1, got {block_size!r}")
    n_periods = settings.n_periods
    period = settings.control_period_s
    data = mujoco.MjData(model)
    errors = PythonErrors()  # what Python roads, delays or a Python controller raise

    distinct, road_index = unique_roads(roads.roads)
    road_table = road_rows(distinct, run_span_s(settings.duration_s, period), errors=errors)
    law = law_of(controller, n_corners, n_dofs)
    estimates = (law.estimates if law is not None and law.estimates else None) or delays
    delay_table = delay_rows([*delays, *estimates], errors)
    # The history covers the longest look-back of any reader: the plant's delay and the
    # controller's estimate (the SMC integrates its own output over [t - ĥ, t]).
    look_back_s = float(getattr(controller, "history_needed_s", 0.0))
    queue_state = new_queue_state(
        [max(p.max_delay_s, look_back_s) + DEFAULT_HISTORY_MARGIN_S for p in delays],
        n_periods + 1,
    )
    history = ActuatorQueues.over(delays, delay_table, queue_state)
    plant = Plant(vehicle, road_table.table, road_index, delay_table.table, queue_state,
                  disturbance)  # fmt: skip
    controller.reset()

    saved_options = (model.opt.timestep, model.opt.integrator)
    if settings.timestep_s is not None:
        model.opt.timestep = settings.timestep_s
    if settings.integrator is not None:
        model.opt.integrator = INTEGRATORS[settings.integrator.lower()]
    max_step_s = float(model.opt.timestep)
    integrator = next(k for k, v in INTEGRATORS.items() if v == model.opt.integrator)
    kink_dofs = [
        [*zip(c.sprung_dofs, c.sprung_coefs, strict=True), (c.wheel_dof_adr, -1.0)]
        for c, p in zip(vehicle.corners, params.corners, strict=True)
        if settings.locate_damper_kinks and p.b_e != p.b_c
    ]
    tyres = [(h.wheel_qpos_adr, h.wheel_dof_adr, h.road, h.coefficients[4], h.coefficients[5],
              h.static_load_N) for h in plant.corners
             if params.tyre == TYRE_UNILATERAL and settings.locate_tyre_events]  # fmt: skip
    q0, q0_dot, zu0, zu0_dot = initial_state.arrays(n_dofs, n_corners)
    metadata = _metadata(vehicle, roads, controller, delays, disturbance, settings, max_step_s)
    if not initial_state.at_rest:  # absent: from rest (recordings of such runs unchanged)
        metadata["initial_state"] = initial_state.describe(params.dofs, vehicle.corner_names)

    layout = loop.Layout(
        cq=np.array(vehicle.chassis_qpos_adr, dtype=np.int64),
        cv=np.array(vehicle.chassis_dof_adr, dtype=np.int64),
        wq=np.array([c.wheel_qpos_adr for c in vehicle.corners], dtype=np.int64),
        wv=np.array([c.wheel_dof_adr for c in vehicle.corners], dtype=np.int64),
        act=plant.actuators, lever=np.ascontiguousarray(params.lever_arms()),
    )  # fmt: skip
    data.qpos[layout.cq], data.qvel[layout.cv] = q0, q0_dot
    data.qpos[layout.wq], data.qvel[layout.wv] = zu0, zu0_dot

    internal_names = tuple(controller.internal_names)
    suffixes = [f"_{c}" if n_corners > 1 else "" for c in vehicle.corner_names]
    rows_layout = _RowLayout(n_dofs, n_corners)
    record = loop.Record(
        rows=np.empty((n_periods + 1, rows_layout.width)),
        internal_rows=np.empty((n_periods + 1, len(internal_names), n_corners)),
        **{name: np.zeros(n_corners) for name in ("zs", "zs_dot", "zu", "zu_dot", "zr",
                                                   "zr_dot")},
        q=np.zeros(n_dofs), q_dot=np.zeros(n_dofs), u=np.zeros(n_corners),
        u_limited=np.zeros(n_corners), info=np.zeros(3),
    )  # fmt: skip
    if law is not None and law.kind == LAW_SMC and internal_names and (
        len(internal_names) != N_SMC_INTERNALS
    ):
        raise InputError(f"controller '{controller.name}': {len(internal_names)} internal "
                         f"signals, its law writes {N_SMC_INTERNALS}")  # fmt: skip
    step = _python_step(controller, record, history, period, n_corners, internal_names,
                        errors) if law is None else None  # fmt: skip

    def floats(name: str, empty: tuple[int, int]) -> np.ndarray:
        return np.zeros(empty) if law is None else np.ascontiguousarray(getattr(law, name), float)

    driver_law = loop.DriverLaw(
        kind=LAW_PYTHON if law is None else law.kind,
        corner=floats("corner", (n_corners, 1)),
        gain=floats("gain", (n_corners, 0)),
        j_pinv=floats("j_pinv", (0, n_corners)),
        estimate_rows=np.arange(n_corners, 2 * n_corners, dtype=np.int64),
        python_address=0 if step is None else step.address,
    )  # fmt: skip
    static_events = np.array(sorted(
        set(roads.breakpoints_s) | {b for profile in delays for b in profile.breakpoints_s}
    ), dtype=float)  # fmt: skip
    _check_events_per_period(static_events, period)
    dist_kind, dist_params = disturbance.row()
    limit = settings.force_limit_N
    # floats whatever the file wrote (an integer ``force_limit_N = 1`` typed the driver's
    # arguments anew: 24 s of compiling, measured)
    bounds = loop.Bounds(float(settings.max_displacement_m), float(settings.max_velocity_m_per_s),
                         float(settings.max_force_N),
                         math.nan if limit is None else float(limit))  # fmt: skip
    driver_roads = loop.DriverRoads(road_table.table, np.array(road_index, dtype=np.int64),
                                    np.zeros((max(1, len(distinct)), 2)))  # fmt: skip

    n_rows = 0  # rows filled
    flushed = 0  # rows already handed to on_block

    def build(start: int, stop: int, status: str) -> Trajectory:
        return rows_layout.trajectory(
            record.rows[start:stop], record.internal_rows[start:stop], internal_names,
            layout.lever, vehicle.corner_names, params.dofs, metadata, status,
        )  # fmt: skip

    def flush(status: str) -> None:
        nonlocal flushed
        if on_block is not None and n_rows > flushed:
            end = n_rows
            on_block(build(flushed, end, status))
            flushed = end

    def partial(status: str) -> Trajectory:
        flush(status)
        return build(0, n_rows, status)

    t_k = 0.0
    try:
        stepper = new_stepper_state(model, data, plant.start, kink_dofs, tyres, errors.flag)
        with plant.installed(data):
            k = 0
            while True:
                k, stop = loop.run_periods(
                    k, min(k + block_size, n_periods + 1), n_periods, period,
                    model._address, data._address, data.qacc, data.actuator_force, layout,
                    bounds, driver_law, driver_roads, delay_table.table, queue_state,
                    static_events, settings.split_at_jumps, max_step_s,
                    INTEGRATOR_CODES[integrator], stepper, dist_kind,
                    np.array(dist_params, dtype=float), record,
                )  # fmt: skip
                n_rows = k
                t_k = min(k, n_periods) * period
                if stop in (loop.STOP_PYTHON, loop.STOP_QUEUE):
                    t_k = float(record.info[1]) * period  # the period that failed
                if stop == loop.STOP_PYTHON or errors.failed:
                    exc = errors.errors[0][1] if errors.errors else RuntimeError(
                        "a Python function failed")  # fmt: skip
                    if isinstance(exc, KeyboardInterrupt):
                        raise exc
                    if isinstance(exc, _WrongForces):
                        raise SimulationError(str(exc), t_k,
                                              partial("failed: wrong number of forces"))
                    raise exc
                if stop == loop.STOP_QUEUE:
                    raise QueueHistoryError("delay queue: a read older than the retained "
                                            "history")  # fmt: skip
                if stop in (loop.STOP_STATE, loop.STOP_FORCE):
                    group, corner, value = (int(record.info[0]), int(record.info[1]),
                                            float(record.info[2]))  # fmt: skip
                    quantity, message = divergence_message(group, suffixes[corner], value, t_k,
                                                           settings)  # fmt: skip
                    raise DivergenceError(message, t_k, partial(message), quantity, value)
                # a Ctrl-C or SIGTERM whose exception was swallowed (an LLVM object's
                # __del__ during garbage collection) stops the run here
                interrupts.raise_if_pending()
                if progress is not None:
                    progress(min(n_rows, n_periods) / n_periods)
                if on_block is not None and n_rows - flushed >= block_size:
                    flush("running")
                if stop == loop.STOP_DONE:
                    break
    except SimulationError:
        raise
    except KeyboardInterrupt:
        raise SimulationInterrupted(t_k, partial(f"interrupted at t = {t_k:.6g} s")) from None
    except Exception as exc:
        message = f"run failed at t = {t_k:.6g} s: {type(exc).__name__}: {exc}"
        raise SimulationError(message, t_k, partial(message)) from exc
    finally:
        model.opt.timestep, model.opt.integrator = saved_options
    if progress is not None:
        progress(1.0)
    result = partial("completed")
    diagnostics = {"damper_kinks_located": int(stepper.counts[COUNT_KINKS])}
    if params.tyre != TYRE_LINEAR:
        diagnostics["tyre_events_located"] = int(stepper.counts[COUNT_TYRE])
    return dataclasses.replace(result, diagnostics=diagnostics)


class _WrongForces(Exception):
    """A Python controller returned the wrong number of forces."""


class _PythonStep:
    """A controller written in Python as the driver's C function: at instant k it reads
    the measurement the loop wrote, calls the controller, and writes its forces and
    internal signals back; an exception is recorded and stops the loop."""

    def __init__(self, controller: Controller, record: loop.Record, history: ActuatorQueues,
                 period: float, n_corners: int, internal_names: tuple[str, ...],
                 errors: PythonErrors) -> None:  # fmt: skip
        self.controller, self.record, self.history = controller, record, history
        self.period, self.n_corners, self.errors = period, n_corners, errors
        self.has_internals = bool(internal_names)

        def step(k: int) -> int:
            t_k = k * period
            try:
                r = record
                measurement = Measurement(t_k, r.zs.copy(), r.zs_dot.copy(), r.zu.copy(),
                                          r.zu_dot.copy(), r.zr.copy(), r.zr_dot.copy(),
                                          r.q.copy(), r.q_dot.copy())  # fmt: skip
                u = np.asarray(controller(measurement, history), dtype=float).reshape(-1)
                if u.shape != (n_corners,):
                    raise _WrongForces(f"controller '{controller.name}' returned {u.size} "
                                       f"forces for {n_corners} corners")  # fmt: skip
                r.u[:] = u
                if self.has_internals:
                    r.internal_rows[k] = controller.internals()
                return 0
            except BaseException as exc:
                errors.record(t_k, exc)
                return 1

        self._pointer = PYTHON_CONTROLLER(step)
        self.address = ctypes.cast(self._pointer, ctypes.c_void_p).value


def _check_events_per_period(events_s: np.ndarray, period_s: float) -> None:
    """`InputError` if one control period holds more road and delay breakpoints (s) than
    the stepper can end steps at (half of `MAX_JUMPS_PER_INTERVAL`; the other half is
    left to the delay queues' jumps), e.g. a dense measured profile at a low control
    rate."""
    if events_s.size == 0:
        return
    _, counts = np.unique(np.floor(events_s / period_s), return_counts=True)
    if counts.max() > MAX_JUMPS_PER_INTERVAL // 2:
        raise InputError(
            f"road or delay: {int(counts.max())} breakpoints (a measured profile's knots, "
            f"a delay's jumps) in one control period of {period_s:g} s, more than the "
            f"{MAX_JUMPS_PER_INTERVAL // 2} the stepper ends steps at: raise [sim] "
            "control_rate_hz, or use a coarser table"
        )


def _python_step(controller, record, history, period, n_corners, internal_names,
                 errors) -> _PythonStep:  # fmt: skip
    return _PythonStep(controller, record, history, period, n_corners, internal_names, errors)


class _RowLayout:
    """Columns of the per-instant buffer: t, q, q', q'', then the per-corner blocks."""

    CORNER_BLOCKS = ("zu", "zu_dot", "zu_ddot", "zr", "zr_dot", "u", "u_limited", "u_applied",
                     "delay", "disturbance")  # fmt: skip

    def __init__(self, n_dofs: int, n_corners: int) -> None:
        self.d, self.c = n_dofs, n_corners
        self.width = 1 + 3 * n_dofs + len(self.CORNER_BLOCKS) * n_corners

    def trajectory(
        self,
        rows: np.ndarray,
        internal_rows: np.ndarray,
        internal_names: tuple[str, ...],
        lever_arms: np.ndarray,
        corners: tuple[str, ...],
        dofs: tuple[str, ...],
        metadata: dict,
        status: str,
    ) -> Trajectory:
        d, c = self.d, self.c
        q, q_dot, q_ddot = (rows[:, 1 + i * d : 1 + (i + 1) * d] for i in range(3))
        blocks = {}
        base = 1 + 3 * d
        for j, name in enumerate(self.CORNER_BLOCKS):
            blocks[name] = rows[:, base + j * c : base + (j + 1) * c].copy()
        return Trajectory(
            t=rows[:, 0].copy(), corners=corners, dofs=dofs,
            q=q.copy(), q_dot=q_dot.copy(), q_ddot=q_ddot.copy(),
            zs=q @ lever_arms.T, zs_dot=q_dot @ lever_arms.T, zs_ddot=q_ddot @ lever_arms.T,
            **blocks,
            internals={n: internal_rows[:, i, :].copy() for i, n in enumerate(internal_names)},
            metadata=metadata, status=status,
        )  # fmt: skip


def _per_corner(
    delay: DelayProfile | Sequence[DelayProfile] | None, n_corners: int
) -> tuple[DelayProfile, ...]:
    if delay is None:
        return (NoDelay(),) * n_corners
    if isinstance(delay, DelayProfile):
        return (delay,) * n_corners
    delays = tuple(delay)
    if len(delays) != n_corners or not all(isinstance(p, DelayProfile) for p in delays):
        raise InputError(f"delay: need one profile or {n_corners} (one per corner)")
    return delays


def _metadata(
    vehicle: Vehicle,
    roads: CornerRoads,
    controller: Controller,
    delays: tuple[DelayProfile, ...],
    disturbance: Disturbance,
    settings: SimSettings,
    max_step_s: float,
) -> dict:
    shared = all(p is delays[0] for p in delays)
    return {
        "qcar_mj_version": __version__,
        "mujoco_version": mujoco.__version__,
        "model": str(vehicle.path),
        "corners": list(vehicle.corner_names),
        "dofs": list(vehicle.params.dofs),
        "params": vehicle.params.flat_dict(),
        "tyre": vehicle.params.tyre,
        "static_tyre_loads_N": vehicle.params.static_tyre_loads_N().tolist(),
        "geometry": {c.name: {"x_m": c.x_m, "y_m": c.y_m} for c in vehicle.params.corners},
        "road": roads.describe(),
        "delay": delays[0].describe()
        if shared
        else {
            "type": "per_corner",
            "corners": {c: p.describe() for c, p in zip(vehicle.corner_names, delays, strict=True)},
        },
        "controller": controller.describe(),
        "internal_units": dict(
            zip(controller.internal_names, getattr(controller, "internal_units", ()), strict=False)
        ),
        "disturbance": disturbance.describe(),
        "settings": dataclasses.asdict(settings),
        "timestep_s": max_step_s,
        "integrator": next(
            (k for k, v in INTEGRATORS.items() if v == vehicle.model.opt.integrator), "?"
        ),
    }
