"""The stepping loop: model, road, delay, controller and settings in, `Trajectory` out.

One control period [t_k, t_{k+1}] at a time:

1. read the state at t_k and call the controller; limit the force if a limit is set;
   push the command into the delay queue;
2. evaluate the model once at t_k (``mj_forward``, callbacks included) to record the
   accelerations and the applied force u(t_k - h(t_k));
3. integrate to t_{k+1} with MuJoCo, in steps no longer than the physics timestep,
   split exactly at the instants inside the period where the applied force jumps, the
   road's derivatives jump, or the delay jumps, so that RK4 never steps across a
   discontinuity and keeps its order (MuJoCo lets the timestep change between steps).

A divergent run (NaN, Inf, or a state beyond the stated bounds) raises
`DivergenceError`, carrying the trajectory up to the last good instant; any other
failure raises `SimulationError` (Ctrl-C: `SimulationInterrupted`) with the same.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.checks import boolean, choice, integer, positive, text
from qcar_mj.controllers.base import Controller, Measurement
from qcar_mj.controllers.linear_model import ordered_product
from qcar_mj.errors import InputError
from qcar_mj.inputs.delay import DelayProfile, NoDelay
from qcar_mj.inputs.delay_queue import DEFAULT_HISTORY_MARGIN_S, ActuatorQueues, DelayedActuator
from qcar_mj.inputs.roads import Road
from qcar_mj.inputs.tracks import CornerRoads, Tracks, corner_roads, unique_roads
from qcar_mj.sim import compiled_driver
from qcar_mj.sim.stepping import CompiledStepper, IntervalStepper
from qcar_mj.vehicle import callbacks, compiled
from qcar_mj.vehicle.forces import Disturbance, NoDisturbance
from qcar_mj.vehicle.model import INTEGRATORS, Vehicle
from qcar_mj.vehicle.params import TYRE_LINEAR
from qcar_mj.vehicle.plant import Plant
from qcar_mj.version import __version__

#: The largest run accepted by default (`SimSettings.max_samples`, ``max_steps``): 1000 s
#: at 1 kHz control (≈ 150 MB of trajectory for a quarter car, 4× for a full car) and
#: 10⁴ s of 1 ms physics steps.
MAX_SAMPLES = 1_000_001
MAX_STEPS = 10_000_000
#: Events closer than this are merged (s): far below any physics timestep.
EVENT_MERGE_TOLERANCE_S = 1e-12


@dataclasses.dataclass(frozen=True)
class SimSettings:
    """How to run (SI units).

    Attributes:
        duration_s: end time; a whole number of control periods.
        control_rate_hz: controller calls per second (the output is held in between).
        timestep_s: longest physics step; None keeps the model file's.
        integrator: ``"rk4"``, ``"euler"``, ``"implicit"``, ``"implicitfast"``; None
            keeps the file's.
        split_at_jumps: split steps at force, road and delay discontinuities.
        locate_damper_kinks: end a step where the suspension's relative velocity crosses
            zero and the damper switches between b_e and b_c (`qcar_mj.sim.stepping`).
        locate_tyre_events: with a unilateral tyre (``VehicleParams.tyre``), end a step
            where a wheel lifts off or touches down (the kink of its contact force).
        force_limit_N: actuator force limit |u| <= limit applied before the delay
            queue (None: unlimited).
        max_displacement_m, max_velocity_m_per_s: divergence bounds on |z_s|, |z_u| and
            |z_s'|, |z_u'|; a quarter car beyond them is not a suspension any more.
        max_force_N: divergence bound on the controller output |u|; MuJoCo itself
            replaces a ctrl above 1e10 by zero with only a warning, which would hide it.
        max_samples, max_steps: the largest run accepted, in samples (control periods
            + 1) and in physics steps (duration / timestep, before any splitting); a run
            beyond them is refused before it starts (raise them to allow it).
    """

    duration_s: float = 5.0
    control_rate_hz: float = 1000.0
    timestep_s: float | None = None
    integrator: str | None = None
    split_at_jumps: bool = True
    locate_damper_kinks: bool = True
    locate_tyre_events: bool = True
    force_limit_N: float | None = None
    max_displacement_m: float = 10.0
    max_velocity_m_per_s: float = 1000.0
    max_force_N: float = 1e9
    max_samples: int = MAX_SAMPLES
    max_steps: int = MAX_STEPS

    def __post_init__(self) -> None:
        for name in (
            "duration_s", "control_rate_hz", "max_displacement_m", "max_velocity_m_per_s",
            "max_force_N",
        ):  # fmt: skip
            positive("sim", name, getattr(self, name))
        for name in ("timestep_s", "force_limit_N"):
            if getattr(self, name) is not None:
                positive("sim", name, getattr(self, name))
        for name in ("split_at_jumps", "locate_damper_kinks", "locate_tyre_events"):
            boolean("sim", name, getattr(self, name))
        for name in ("max_samples", "max_steps"):
            if integer("sim", name, getattr(self, name)) < 1:
                raise InputError(f"sim: {name} must be >= 1, got {getattr(self, name)!r}")
        if self.integrator is not None:
            choice("sim", "integrator", text("sim", "integrator", self.integrator).lower(),
                   tuple(INTEGRATORS))  # fmt: skip
        periods = self.duration_s * self.control_rate_hz
        if periods + 1 > self.max_samples:
            raise InputError(
                f"sim: duration_s × control_rate_hz = {self.duration_s:g} s × "
                f"{self.control_rate_hz:g} Hz is {periods + 1:.3g} samples, more than "
                f"max_samples = {self.max_samples} (raise [sim] max_samples to allow it)"
            )
        if abs(periods - round(periods)) > 1e-6 * max(1.0, periods):
            raise InputError(
                f"sim: duration_s = {self.duration_s} is not a whole number of control "
                f"periods (1/{self.control_rate_hz} s)"
            )
        if self.timestep_s is not None:
            self.check_steps(self.timestep_s)

    def check_steps(self, timestep_s: float) -> None:
        """Refuse a run of more than ``max_steps`` physics steps of ``timestep_s`` (s).

        Raises:
            InputError: naming duration_s, timestep_s and max_steps.
        """
        steps = self.duration_s / timestep_s
        if steps > self.max_steps:
            raise InputError(
                f"sim: duration_s / timestep_s = {self.duration_s:g} s / {timestep_s:g} s is "
                f"{steps:.3g} physics steps, more than max_steps = {self.max_steps} "
                "(raise [sim] max_steps to allow it)"
            )

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def n_periods(self) -> int:
        return round(self.duration_s * self.control_rate_hz)


class SimulationError(RuntimeError):
    """A run stopped early; ``trajectory`` holds it up to the last good instant."""

    def __init__(self, message: str, time_s: float, trajectory: Trajectory) -> None:
        super().__init__(message)
        self.time_s = time_s
        self.trajectory = trajectory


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


@dataclasses.dataclass(frozen=True)
class InitialState:
    """Initial deviations from equilibrium (SI); zero by default.

    ``q``, ``q_dot``: chassis coordinates (heave m, pitch rad, roll rad: the vehicle's
    dofs), ``zu``, ``zu_dot``: each corner's wheel (m, m/s). ``zs``, ``zs_dot`` are a
    quarter car's heave and its rate, for short (they set ``q[0]``, ``q_dot[0]``).
    """

    zs: float = 0.0
    zs_dot: float = 0.0
    zu: float | Sequence[float] = 0.0
    zu_dot: float | Sequence[float] = 0.0
    q: Sequence[float] | None = None
    q_dot: Sequence[float] | None = None

    def arrays(self, n_dofs: int, n_corners: int) -> tuple[np.ndarray, ...]:
        """(q (D,), q_dot (D,), zu (C,), zu_dot (C,))."""
        q = np.zeros(n_dofs) if self.q is None else np.asarray(self.q, dtype=float)
        q_dot = np.zeros(n_dofs) if self.q_dot is None else np.asarray(self.q_dot, dtype=float)
        if self.q is None:
            q[0] = self.zs
        if self.q_dot is None:
            q_dot[0] = self.zs_dot
        zu = np.broadcast_to(np.asarray(self.zu, dtype=float), (n_corners,)).copy()
        zu_dot = np.broadcast_to(np.asarray(self.zu_dot, dtype=float), (n_corners,)).copy()
        if q.shape != (n_dofs,) or q_dot.shape != (n_dofs,):
            raise InputError(f"initial state: q and q_dot need {n_dofs} values")
        return q, q_dot, zu, zu_dot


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
    callbacks_mode: str = "auto",
) -> Trajectory:
    """Run one vehicle on its road under one controller.

    Args:
        vehicle: a compiled vehicle (`qcar_mj.vehicle.model.load_vehicle`), any corners.
        road: one profile for every track, the left/right `Tracks`, or the road under
            each corner (`qcar_mj.inputs.tracks.corner_roads`); trailing axles meet the
            profile wheelbase / speed later.
        controller: called at each control instant (`qcar_mj.controllers.Controller`),
            returns one force per corner.
        delay: the actuator delay h(t) between controller and actuator: one profile for
            every corner or one per corner (none by default).
        settings: duration, rates, timestep, integrator, limits.
        disturbance: F_l on the sprung mass at each corner (none by default).
        initial_state: deviations from equilibrium at t = 0.
        progress: called with the fraction done (0..1) about a hundred times.
        on_block: called with each new block of ``block_size`` samples as a
            `Trajectory` (for streaming to a recording), and with the last, shorter
            block when the run ends, also when it stops early (before the exception).
        block_size: samples per block.
        callbacks_mode: ``"auto"`` steps with the compiled callbacks
            (`qcar_mj.vehicle.compiled.CompiledPlant`: the same forces bit for bit) when
            every road, delay and disturbance has a compiled form and the Python ones
            otherwise (an ISO 8608 road's exact sum, a `CallableDelay`, a user's road);
            ``"python"`` always the Python callbacks; ``"compiled"`` refuses to fall back.
            A unilateral tyre has no compiled form: ``"auto"`` runs it in Python.

    Returns:
        The trajectory at every control instant, t = 0 .. duration inclusive.

    Raises:
        DivergenceError, SimulationError, SimulationInterrupted: the run stopped early;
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
    data = mujoco.MjData(model)
    # The history covers the longest look-back of any reader: the plant's delay and the
    # controller's estimate (the SMC integrates its own output over [t - ĥ, t]).
    look_back_s = float(getattr(controller, "history_needed_s", 0.0))
    queues = ActuatorQueues(
        [
            DelayedActuator(
                profile,
                history_s=max(profile.max_delay_s, look_back_s) + DEFAULT_HISTORY_MARGIN_S,
            )
            for profile in delays
        ]
    )
    if callbacks_mode not in ("auto", "python", "compiled"):
        raise InputError(f"callbacks_mode must be auto, python or compiled, not {callbacks_mode!r}")
    plant: Plant | compiled.CompiledPlant = Plant(vehicle, roads.roads, queues.queues, disturbance)
    if callbacks_mode != "python":
        try:
            compiled.data_layout(data)
            plant = compiled.CompiledPlant(vehicle, roads.roads, queues.queues, disturbance,
                                           settings.n_periods + 1)  # fmt: skip
        except compiled.CompiledUnavailableError:
            if callbacks_mode == "compiled":
                raise
    distinct_roads, road_index = unique_roads(roads.roads)
    controller.reset()

    saved_options = (model.opt.timestep, model.opt.integrator)
    if settings.timestep_s is not None:
        model.opt.timestep = settings.timestep_s
    if settings.integrator is not None:
        model.opt.integrator = INTEGRATORS[settings.integrator.lower()]
    max_step_s = float(model.opt.timestep)
    kink_dofs = [
        [*zip(c.sprung_dofs, c.sprung_coefs, strict=True), (c.wheel_dof_adr, -1.0)]
        for c, p in zip(vehicle.corners, params.corners, strict=True)
        if settings.locate_damper_kinks and p.b_e != p.b_c
    ]
    if isinstance(plant, compiled.CompiledPlant):
        stepper: IntervalStepper | CompiledStepper = CompiledStepper(
            model, data, plant, max_step_s, kink_dofs
        )
    else:
        stepper = IntervalStepper(model, data, plant, max_step_s, kink_dofs,
                                  locate_tyre_events=settings.locate_tyre_events)  # fmt: skip
    metadata = _metadata(vehicle, roads, controller, delays, disturbance, settings, max_step_s)

    chassis_q, chassis_v = list(vehicle.chassis_qpos_adr), list(vehicle.chassis_dof_adr)
    wheel_q = [c.wheel_qpos_adr for c in vehicle.corners]
    wheel_v = [c.wheel_dof_adr for c in vehicle.corners]
    actuators = [c.actuator_id for c in vehicle.corners]
    lever_arms = params.lever_arms()
    q0, q0_dot, zu0, zu0_dot = initial_state.arrays(n_dofs, n_corners)
    data.qpos[chassis_q], data.qvel[chassis_v] = q0, q0_dot
    data.qpos[wheel_q], data.qvel[wheel_v] = zu0, zu0_dot

    period = settings.control_period_s
    n_periods = settings.n_periods
    limit = settings.force_limit_N
    z_bound, v_bound = settings.max_displacement_m, settings.max_velocity_m_per_s
    u_bound = settings.max_force_N
    static_events = sorted(
        set(roads.breakpoints_s) | {b for profile in delays for b in profile.breakpoints_s}
    )
    internal_names = tuple(controller.internal_names)
    suffixes = [f"_{c}" if n_corners > 1 else "" for c in vehicle.corner_names]
    layout = _RowLayout(n_dofs, n_corners)
    rows = np.empty((n_periods + 1, layout.width))
    internal_rows = np.empty((n_periods + 1, len(internal_names), n_corners))
    progress_every = max(1, n_periods // 100)
    n_rows = 0  # rows filled
    flushed = 0  # rows already handed to on_block

    def build(start: int, stop: int, status: str) -> Trajectory:
        return layout.trajectory(
            rows[start:stop], internal_rows[start:stop], internal_names, lever_arms,
            vehicle.corner_names, params.dofs, metadata, status,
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

    mirror = plant.push if isinstance(plant, compiled.CompiledPlant) else None
    compiled_stepper = isinstance(stepper, CompiledStepper)
    exact = None
    if compiled_stepper:
        exact = compiled_driver.prepare(vehicle, data, plant, stepper, controller, queues,
                                        delays, disturbance, settings, static_events)  # fmt: skip
    t_k = 0.0
    try:
        with (plant.installed(data) if isinstance(plant, compiled.CompiledPlant)
              else callbacks.installed(data, passive=plant.passive, control=plant.control)):
            info = np.zeros(3)
            k = 0
            while exact is not None:  # the compiled loop, a block of periods per call
                k, stop, kinks = exact.periods(k, min(k + block_size, n_periods + 1), rows,
                                               internal_rows, info)  # fmt: skip
                stepper.kinks_located += kinks
                n_rows = k
                t_k = min(k, n_periods) * period
                if stop == compiled_driver.STOP_STATE:
                    group, corner, value = int(info[0]), int(info[1]), float(info[2])
                    name = ("zs", "zu", "zs_dot", "zu_dot")[group] + suffixes[corner]
                    bound = z_bound if group < 2 else v_bound
                    raise DivergenceError(
                        f"run diverged at t = {t_k:.6g} s: {name} = {value:.6g} (bound {bound:g})",
                        t_k, partial(f"diverged at t = {t_k:.6g} s: {name} = {value:.6g}"),
                        name, value,
                    )  # fmt: skip
                if stop == compiled_driver.STOP_FORCE:
                    corner, value = int(info[1]), float(info[2])
                    message = (f"controller output u{suffixes[corner]} = {value:.6g} N at "
                               f"t = {t_k:.6g} s")  # fmt: skip
                    if math.isfinite(value):
                        message += f" (bound {u_bound:g} N)"
                    raise DivergenceError(message, t_k, partial(message), "u" + suffixes[corner],
                                          value)  # fmt: skip
                if progress is not None:
                    progress(min(n_rows, n_periods) / n_periods)
                if on_block is not None and n_rows - flushed >= block_size:
                    flush("running")
                if stop == compiled_driver.STOP_DONE:
                    break
            for k in range(n_periods + 1 if exact is None else 0):
                t_k = k * period
                data.time = t_k
                qpos = data.qpos.tolist()
                qvel = data.qvel.tolist()
                q = np.array([qpos[i] for i in chassis_q])
                q_dot = np.array([qvel[i] for i in chassis_v])
                zu = np.array([qpos[i] for i in wheel_q])
                zu_dot = np.array([qvel[i] for i in wheel_v])
                zs, zs_dot = ordered_product(lever_arms, q), ordered_product(lever_arms, q_dot)
                positions = (("zs", zs.tolist()), ("zu", zu.tolist()))
                velocities = (("zs_dot", zs_dot.tolist()), ("zu_dot", zu_dot.tolist()))
                bad = _divergence(positions, velocities, z_bound, v_bound, suffixes)
                if bad is not None:
                    name, value, bound = bad
                    raise DivergenceError(
                        f"run diverged at t = {t_k:.6g} s: {name} = {value:.6g} (bound {bound:g})",
                        t_k, partial(f"diverged at t = {t_k:.6g} s: {name} = {value:.6g}"),
                        name, value,
                    )  # fmt: skip
                values = [r(t_k) for r in distinct_roads]
                zr = np.array([values[i][0] for i in road_index])
                zr_dot = np.array([values[i][1] for i in road_index])
                measurement = Measurement(t_k, zs, zs_dot, zu, zu_dot, zr, zr_dot, q, q_dot)
                u = np.asarray(controller(measurement, queues), dtype=float).reshape(-1)
                if u.shape != (n_corners,):
                    raise SimulationError(
                        f"controller '{controller.name}' returned {u.size} forces for "
                        f"{n_corners} corners", t_k, partial("failed: wrong number of forces"),
                    )  # fmt: skip
                if not np.all(np.abs(u) <= u_bound):  # also NaN
                    i = int(np.flatnonzero(~(np.abs(u) <= u_bound))[0])
                    message = f"controller output u{suffixes[i]} = {u[i]:.6g} N at t = {t_k:.6g} s"
                    if math.isfinite(u[i]):
                        message += f" (bound {u_bound:g} N)"
                    raise DivergenceError(message, t_k, partial(message), "u" + suffixes[i], u[i])
                u_limited = u if limit is None else np.clip(u, -limit, limit)
                pushed = u_limited.tolist()
                queues.push(t_k, pushed)
                if mirror is not None:
                    mirror(t_k, pushed)
                plant.step_start_s = t_k
                mujoco.mj_forward(model, data)
                acc = data.qacc.tolist()
                force = data.actuator_force.tolist()
                rates = (zs_dot - zu_dot).tolist()
                rows[k] = [
                    t_k, *q.tolist(), *q_dot.tolist(), *[acc[i] for i in chassis_v],
                    *zu.tolist(), *zu_dot.tolist(), *[acc[i] for i in wheel_v], *zr.tolist(),
                    *zr_dot.tolist(), *u.tolist(), *u_limited.tolist(),
                    *[force[i] for i in actuators], *[p.delay_s(t_k) for p in delays],
                    *[disturbance(t_k, r) for r in rates],
                ]  # the order of _RowLayout
                if internal_names:
                    internal_rows[k] = controller.internals()
                n_rows = k + 1
                if progress is not None and k % progress_every == 0:
                    progress(k / n_periods)
                if on_block is not None and n_rows - flushed >= block_size:
                    flush("running")
                if k == n_periods:
                    break
                t_next = (k + 1) * period
                if settings.split_at_jumps:
                    events = _events(t_k, t_next, static_events, queues)
                else:
                    events = [t_next]
                start = t_k
                for end in events:
                    if compiled_stepper:  # the mj_forward above is its first stage
                        stepper.advance(start, end, forward_done=start == t_k)
                    else:
                        stepper.advance(start, end)
                    start = end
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
    diagnostics = {"damper_kinks_located": stepper.kinks_located}
    if params.tyre != TYRE_LINEAR:
        diagnostics["tyre_events_located"] = stepper.tyre_events_located
    return dataclasses.replace(result, diagnostics=diagnostics)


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


def _divergence(
    positions: Sequence[tuple[str, list[float]]],
    velocities: Sequence[tuple[str, list[float]]],
    z_bound: float,
    v_bound: float,
    suffixes: Sequence[str],
) -> tuple[str, float, float] | None:
    """The first quantity beyond its bound (name with the corner suffix, value, bound)."""
    for group, bound in ((positions, z_bound), (velocities, v_bound)):
        for name, values in group:
            for i, value in enumerate(values):
                if not -bound <= value <= bound:  # also NaN
                    return name + suffixes[i], value, bound
    return None


def _events(
    start_s: float, end_s: float, static_events: list[float], queues: ActuatorQueues
) -> list[float]:
    """Sorted instants in (start, end] to land a step on; ``end`` is always last."""
    lo = bisect.bisect_right(static_events, start_s + EVENT_MERGE_TOLERANCE_S)
    hi = bisect.bisect_left(static_events, end_s - EVENT_MERGE_TOLERANCE_S)
    candidates = static_events[lo:hi]
    candidates.extend(queues.jump_times(start_s, end_s))
    if not candidates:
        return [end_s]
    events = []
    last = start_s
    for event in sorted(candidates):
        if event - last > EVENT_MERGE_TOLERANCE_S and end_s - event > EVENT_MERGE_TOLERANCE_S:
            events.append(event)
            last = event
    events.append(end_s)
    return events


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
