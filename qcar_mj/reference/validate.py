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

import mujoco
import numpy as np

from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.controllers.open_loop import OpenLoopForce, PassiveController
from qcar_mj.inputs.delay import DelayProfile, NoDelay, SinusoidalDelay
from qcar_mj.inputs.iso8608 import IsoRoad
from qcar_mj.inputs.roads import BumpRoad, FlatRoad, Road, SineRoad
from qcar_mj.inputs.tracks import CornerRoads, Tracks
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
    TYRE_UNILATERAL,
    QuarterCarParams,
    VehicleParams,
)

__all__ = [
    "CASE_H_K_ARB_FRONT_N_M_PER_RAD",
    "CASE_H_K_ARB_REAR_N_M_PER_RAD",
    "CASE_L_AMPLITUDE_M",
    "CASE_L_FREQUENCY_HZ",
    "CASE_M_BUMP_HEIGHT_M",
    "CASE_M_BUMP_LENGTH_M",
    "COMPARE_HALF_CAR",
    "COMPARE_QUARTER_CARS",
    "COMPARE_REFERENCE",
    "DECOUPLING_TOLERANCE_M",
    "RK4_MIN_ORDER",
    "STRONG_CUBIC_N_PER_M3",
    "TIMESTEPS_S",
    "TOLERANCE_M",
    "VALIDATION_CONTROL_RATE_HZ",
    "CaseResult",
    "Comparison",
    "PerCornerForce",
    "SteppedForce",
    "ValidationCase",
    "default_cases",
    "format_table",
    "observed_order",
    "run_case",
    "run_validation",
]

#: Pass threshold on the largest |MuJoCo - reference| at the default timestep (m).
TOLERANCE_M = 1e-6
#: Observed order required under RK4 on the smooth cases.
RK4_MIN_ORDER = 3.5
#: Timesteps of the convergence study (s); the last is the default timestep.
TIMESTEPS_S = (0.004, 0.002, 0.001)
#: Control rate of the validation runs (Hz): commands and samples every 4 ms.
VALIDATION_CONTROL_RATE_HZ = 250.0
#: Cubic stiffness that makes the spring strongly nonlinear at ~5 cm deflection (N/m^3):
#: k_n1 d^2 = 5e6 * 0.05^2 = 12.5 kN/m, comparable with k_s1 = 18 kN/m.
STRONG_CUBIC_N_PER_M3 = 5.0e6
#: Pass threshold of the decoupling cases (k1), (k2) at the default timestep (m): both
#: sides are RK4 on the same equations (in other coordinates), so they differ only by
#: rounding and where their step grids differ (the half car also ends steps at the other
#: axle's breakpoints and damper kinks: 4e-11 m at 1 ms, 2e-8 m at 4 ms, measured in k1;
#: k2's grids are the same, 1e-16 m): a thousand times below `TOLERANCE_M`, and far below
#: what a coupling term would leave (a 5 % pitch-inertia error leaves 5e-3 m).
DECOUPLING_TOLERANCE_M = 1e-9
#: Anti-roll bar stiffnesses of case (h) (N m/rad): TEST VALUES, not from a source (the
#: bundled full car has none). The front bar nearly doubles the front axle's roll
#: stiffness from its springs, k_s1 t² / 2 = 23.1 kN m/rad, the rear one adds 40 % to
#: the rear's 25.1 kN m/rad, so the bars carry a large share of the roll moment.
CASE_H_K_ARB_FRONT_N_M_PER_RAD = 20_000.0
CASE_H_K_ARB_REAR_N_M_PER_RAD = 10_000.0
#: Road of case (l): the paper's scenario-3 road z_r = 0.2 sin(6 pi t) m (eq. 24), on
#: which the passive default car's linear tyre pulls about 29 % of the time (our choice of
#: a road that lifts the wheel off; the paper states no tyre law beyond the linear one).
CASE_L_AMPLITUDE_M = 0.2
CASE_L_FREQUENCY_HZ = 3.0
#: Bump of case (m), under the left wheels only (the right track flat): the paper's height
#: H = 0.1 m and speed 45 km/h (eq. 23) but 1 m long instead of 5 m (OUR CHOICE of an
#: obstacle that lifts a wheel off: on the paper's 5 m bump no wheel of the bundled full
#: car leaves the road; on this one the front and rear left wheels each leave it once).
CASE_M_BUMP_HEIGHT_M = 0.1
CASE_M_BUMP_LENGTH_M = 1.0
#: What a case is compared with (`ValidationCase.compare_with`).
COMPARE_REFERENCE = "reference"
COMPARE_QUARTER_CARS = "quarter_cars"
COMPARE_HALF_CAR = "half_car"
_COMPARISONS = (COMPARE_REFERENCE, COMPARE_QUARTER_CARS, COMPARE_HALF_CAR)


@dataclasses.dataclass(frozen=True)
class SteppedForce:
    """A seeded, discontinuous open-loop force: a square wave plus random steps (N).

    ``u(t_k) = square_N * sign(sin(2 pi f t_k)) + random_N * N(0, 1)_k``, one random draw
    per control instant k = round(t / period), the same for every run with this seed.
    """

    period_s: float
    duration_s: float
    square_N: float = 800.0
    square_frequency_hz: float = 1.5
    random_N: float = 200.0
    seed: int = 8608

    def __post_init__(self) -> None:
        n = round(self.duration_s / self.period_s) + 1
        draws = np.random.default_rng(self.seed).standard_normal(n)
        object.__setattr__(self, "_draws", draws)

    def __call__(self, t_s: float) -> float:
        k = round(t_s / self.period_s)
        square = math.copysign(
            self.square_N, math.sin(2 * math.pi * self.square_frequency_hz * t_s)
        )
        return square + self.random_N * float(self._draws[k])


@dataclasses.dataclass(frozen=True)
class PerCornerForce:
    """One open-loop force signal per corner: u_i(t_k) = forces[i](t_k) (N), shape (C,)."""

    forces: tuple[Callable[[float], float], ...]

    def __call__(self, t_s: float) -> np.ndarray:
        return np.array([force(t_s) for force in self.forces])


@dataclasses.dataclass(frozen=True)
class ValidationCase:
    """One MuJoCo-versus-reference comparison (SI units).

    Attributes:
        name, description: as reported.
        params: a `QuarterCarParams` (the quarter-car path: MuJoCo's ``quarter_car``
            model against `qcar_mj.reference.quarter_car`) or a `VehicleParams` (MuJoCo's
            ``model`` with these parameters against `qcar_mj.reference.multibody`); the
            geometry of a `VehicleParams` must be that of ``model``.
        road: one profile, the left and right `Tracks`, or (MuJoCo side only, to break
            it) the road under each corner as a `CornerRoads`.
        duration_s: simulated time (s).
        delay: the actuator delay, one profile or (several corners) one per corner.
        force: open-loop command at the control instants (N): one value, or one per
            corner (`PerCornerForce`); None for the passive car.
        control_rate_hz, timesteps_s, integrator, locate_damper_kinks: of the MuJoCo runs.
        tolerance_m, min_order: the pass criteria.
        model: the bundled MJCF model of a `VehicleParams` case.
        model_edit: called with the compiled MuJoCo model before each MuJoCo run, to
            break the MuJoCo side in a test (e.g. flip a tendon's ``wrap_prm``). It acts
            on what MuJoCo computes from the model (tendon lengths and velocities,
            actuator moments, and the anti-roll bars' wraps, which the plant reads when a
            run starts); the corner handles `load_vehicle` read before the edit are not
            refreshed. None: the model as loaded.
        compare_with: ``"reference"`` (the SciPy reference), ``"quarter_cars"`` (case
            k1) or ``"half_car"`` (case k2).
        tyre: the tyre law of both sides, ``"linear"`` or ``"unilateral"`` (it overrides
            a `VehicleParams`' own ``tyre``; not for the decoupling cases).
        locate_tyre_events: of the MuJoCo runs (`SimSettings.locate_tyre_events`).
    """

    name: str
    description: str
    params: QuarterCarParams | VehicleParams
    road: Road | Tracks | CornerRoads
    duration_s: float
    delay: DelayProfile | tuple[DelayProfile, ...] = dataclasses.field(default_factory=NoDelay)
    force: Callable[[float], float | np.ndarray] | None = None
    control_rate_hz: float = VALIDATION_CONTROL_RATE_HZ
    timesteps_s: tuple[float, ...] = TIMESTEPS_S
    integrator: str = "rk4"
    locate_damper_kinks: bool = True
    tolerance_m: float = TOLERANCE_M
    min_order: float | None = None
    model: str = "quarter_car"
    model_edit: Callable[[mujoco.MjModel], None] | None = None
    compare_with: str = COMPARE_REFERENCE
    tyre: str = TYRE_LINEAR
    locate_tyre_events: bool = True

    def __post_init__(self) -> None:
        if self.compare_with not in _COMPARISONS:
            raise ValueError(
                f"compare_with must be one of {_COMPARISONS}, got {self.compare_with!r}"
            )
        if self.tyre != TYRE_LINEAR and self.compare_with != COMPARE_REFERENCE:
            raise ValueError(f"case '{self.name}': the decoupling cases have the linear "
                             "tyre only")  # fmt: skip

    @property
    def default_timestep_s(self) -> float:
        return self.timesteps_s[-1]

    @property
    def vehicle_params(self) -> VehicleParams:
        """The case's vehicle as a `VehicleParams` (a quarter car: its one corner)."""
        return self.params.vehicle() if isinstance(self.params, QuarterCarParams) else self.params


@dataclasses.dataclass(frozen=True)
class CaseResult:
    """The outcome of one case; one entry per timestep unless said otherwise.

    Attributes:
        errors_zs_m, errors_zu_m: largest |Δz_s|, |Δz_u| over the instants and the corners (m).
        order: observed order of the larger of the two (None if not computed).
        reference_error_estimate_m: the reference against a 100x looser one (m); None
            when the comparison is with another MuJoCo run.
        dofs, errors_dofs: the chassis dofs and, per dof, the largest |Δq| at each
            timestep (heave m, pitch rad, roll rad).
        corners, errors_zs_corners_m, errors_zu_corners_m: the corners and the largest
            |Δz_s|, |Δz_u| of each at the default timestep (m).
        compared_with: what MuJoCo was compared with, in words.
        kinks_mujoco, kinks_reference: damper kinks (zero crossings of ḋ with b_e != b_c)
            the MuJoCo run located at the default timestep and the multibody reference
            ended a piece at (None where not counted: the quarter-car reference, cases k).
        tyre, tyre_events_mujoco, tyre_events_reference: the tyre law and, for a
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


def _bundled(model: str, **overrides: float) -> VehicleParams:
    """The parameters of a bundled vehicle description, with flat-key overrides."""
    return load_description(model).params.replace(**overrides)


def default_cases() -> tuple[ValidationCase, ...]:
    """The fixed validation set: (a)-(f) of issue #2 (quarter car), (g)-(k) (half and
    full cars), (l)-(m) (the unilateral tyre); the module docstring."""
    base = QuarterCarParams()
    mean_damping = 0.5 * (base.b_e + base.b_c)
    bump = BumpRoad()
    delayed_period = 1.0 / VALIDATION_CONTROL_RATE_HZ
    quarter = (
        ValidationCase(
            "a_linear_bump",
            "linear passive car (k_n1 = 0, b_e = b_c) on the paper's bump, eq. (23)",
            base.replace(k_n1=0.0, b_e=mean_damping, b_c=mean_damping),
            bump,
            2.0,
            min_order=RK4_MIN_ORDER,
        ),
        ValidationCase(
            "b_cubic_sine",
            "strong cubic spring, symmetric damper, sine road 0.05 sin(2 pi 1.5 t) m",
            base.replace(k_n1=STRONG_CUBIC_N_PER_M3, b_e=mean_damping, b_c=mean_damping),
            SineRoad(amplitude_m=0.05, frequency_hz=1.5),
            2.0,
            min_order=RK4_MIN_ORDER,
        ),
        ValidationCase(
            "c_nonlinear_asymmetric_bump",
            "strong cubic spring and asymmetric damper (b_e = 4000, b_c = 1000 N s/m) on the bump",
            base.replace(k_n1=STRONG_CUBIC_N_PER_M3, b_e=4000.0, b_c=1000.0),
            bump,
            2.0,
            min_order=RK4_MIN_ORDER,
        ),
        ValidationCase(
            "d_delayed_force_replay",
            "replay of a discontinuous force through h(t) = 15 + 10 sin(pi t) ms, flat road "
            "(symmetric damper, so the order shows the step splitting at force jumps)",
            base.replace(b_e=mean_damping, b_c=mean_damping),
            FlatRoad(),
            2.0,
            delay=SinusoidalDelay(mean_s=0.015, amplitude_s=0.010, frequency_hz=0.5),
            force=SteppedForce(period_s=delayed_period, duration_s=2.0),
            min_order=RK4_MIN_ORDER,
        ),
        ValidationCase(
            "e_iso8608_road",
            "default parameters on an ISO 8608 class C road at 20 m/s (seed 1)",
            base,
            IsoRoad(road_class="C", speed_m_per_s=20.0, seed=1),
            2.0,
            min_order=RK4_MIN_ORDER,
        ),
        ValidationCase(
            "f_default_bump",
            "default parameters (Sun, Gao & Kaynak 2013) on the paper's bump",
            base,
            bump,
            2.0,
            min_order=RK4_MIN_ORDER,
        ),
    )
    return quarter + _vehicle_cases() + _tyre_cases()


def _tyre_cases() -> tuple[ValidationCase, ...]:
    """Cases (l), (m): the unilateral tyre on roads that lift a wheel off."""
    full = _bundled("full_car").replace(
        k_arb_f=CASE_H_K_ARB_FRONT_N_M_PER_RAD, k_arb_r=CASE_H_K_ARB_REAR_N_M_PER_RAD
    )
    short_bump = BumpRoad(height_m=CASE_M_BUMP_HEIGHT_M, length_m=CASE_M_BUMP_LENGTH_M)
    return (
        ValidationCase(
            "l_unilateral_tyre_lift_off",
            "default parameters, unilateral tyre (static load (m_s + m_u) g = 6472.4 N), "
            "passive, on scenario 3's road 0.2 sin(6 pi t) m (eq. 24): the wheel leaves "
            "the road and lands again every 1/3 s (12 events in 2 s)",
            QuarterCarParams(),
            SineRoad(amplitude_m=CASE_L_AMPLITUDE_M, frequency_hz=CASE_L_FREQUENCY_HZ),
            2.0,
            min_order=RK4_MIN_ORDER,
            tyre=TYRE_UNILATERAL,
        ),
        ValidationCase(
            "m_full_car_unilateral_lift_off",
            "full car of case (h) (anti-roll bars 20000/10000 N m/rad, test values), "
            "unilateral tyres (static loads 3254.9 N front, 3167.5 N rear), passive, a "
            "0.1 m x 1 m cosine bump at 45 km/h (our choice) on the left track only (right "
            "flat): the front and rear left wheels each leave the road and land (4 events)",
            full, Tracks(short_bump, FlatRoad()), 2.0, min_order=RK4_MIN_ORDER,
            model="full_car", tyre=TYRE_UNILATERAL,
        ),
    )


def _vehicle_cases() -> tuple[ValidationCase, ...]:
    """Cases (g)-(k): the bundled half and full cars (their geometry), module docstring."""
    bump = BumpRoad()
    half = _bundled("half_car")
    full = _bundled("full_car")
    period = 1.0 / VALIDATION_CONTROL_RATE_HZ
    # (j): symmetric dampers (the mean of b_e and b_c at each corner), so that the order
    # shows the step splitting at the force jumps; one force signal per corner.
    symmetric = {}
    for c in full.corners:
        symmetric[f"b_e_{c.name}"] = symmetric[f"b_c_{c.name}"] = 0.5 * (c.b_e + c.b_c)
    # One h(t) shared by the four corners (that of case (d)), so all corners' forces jump
    # at the same instants, one per control period as in (d). With a different h(t) per
    # corner there are four jump instants per 4 ms period and the steps the driver ends
    # there, not the timestep, set the step lengths at 4 and 2 ms: the observed order
    # over 4/2/1 ms then bends to 3.1 although every step is fourth order (3.8 over
    # 1/0.5/0.25 ms, measured). tests/test_validate.py checks per-corner delays
    # (time-varying, constant and stepped) for accuracy at the default timestep.
    shared_delay = SinusoidalDelay(mean_s=0.015, amplitude_s=0.010, frequency_hz=0.5)
    corner_forces = PerCornerForce(
        tuple(
            SteppedForce(period_s=period, duration_s=2.0, square_frequency_hz=f, seed=seed)
            for f, seed in ((1.5, 1), (1.1, 2), (1.9, 3), (0.7, 4))
        )
    )
    # (k1): dynamic index i_pitch / (m_s a b) = 1 makes the front and rear independent.
    front, rear = half.corners
    dynamic_index_one = half.m_s * front.x_m * -rear.x_m
    return (
        ValidationCase(
            "g_half_car_bump",
            "bundled half car (heave, pitch) on the paper's bump; the rear axle meets it "
            "wheelbase / speed later",
            half, bump, 2.0, min_order=RK4_MIN_ORDER, model="half_car",
        ),
        ValidationCase(
            "h_full_car_one_sided_bump",
            "bundled full car, anti-roll bars k_arb_f = 20000, k_arb_r = 10000 N m/rad (test "
            "values), the bump on the left track only (right flat): heave, pitch and roll",
            full.replace(
                k_arb_f=CASE_H_K_ARB_FRONT_N_M_PER_RAD, k_arb_r=CASE_H_K_ARB_REAR_N_M_PER_RAD
            ),
            Tracks(bump, FlatRoad()), 2.0, min_order=RK4_MIN_ORDER, model="full_car",
        ),
        ValidationCase(
            "i_full_car_iso8608_tracks",
            "bundled full car on two independent ISO 8608 class C tracks (seeds 1 left, 2 "
            "right) at 20 m/s (1 s: the 1000-component road dominates the cost)",
            full,
            Tracks(IsoRoad("C", speed_m_per_s=20.0, seed=1), IsoRoad("C", 20.0, seed=2)),
            1.0, min_order=RK4_MIN_ORDER, model="full_car",
        ),
        ValidationCase(
            "j_full_car_delayed_forces",
            "full car, symmetric dampers, flat road; replay of a discontinuous force per "
            "corner (square wave 1.5/1.1/1.9/0.7 Hz + seeded steps, seeds 1-4) through one "
            "shared h(t) = 15 + 10 sin(pi t) ms",
            full.replace(**symmetric), FlatRoad(), 2.0, delay=shared_delay,
            force=corner_forces, min_order=RK4_MIN_ORDER, model="full_car",
        ),
        ValidationCase(
            "k1_half_car_decouples",
            "half car with i_pitch = m_s a b (dynamic index 1; i_yaw = i_pitch + i_roll) on "
            "the bump against two MuJoCo quarter cars (m_s b/(a+b) front, m_s a/(a+b) rear "
            "on the road wheelbase / speed later)",
            # i_yaw does not enter a half car; MuJoCo needs a physical inertia (the
            # triangle inequality), so it follows the perpendicular-axis rule.
            half.replace(i_pitch=dynamic_index_one, i_yaw=dynamic_index_one + half.i_roll),
            bump, 2.0, model="half_car",
            tolerance_m=DECOUPLING_TOLERANCE_M, compare_with=COMPARE_QUARTER_CARS,
        ),
        ValidationCase(
            "k2_full_car_reduces_to_half_car",
            "full car without anti-roll bars on identical tracks (the bump) against its half "
            "car (half_car_of) on MuJoCo; the roll stays 0",
            full.replace(k_arb_f=0.0, k_arb_r=0.0), Tracks(bump), 2.0, model="full_car",
            tolerance_m=DECOUPLING_TOLERANCE_M, compare_with=COMPARE_HALF_CAR,
        ),
    )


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
    cases: Sequence[ValidationCase] | None = None,
    progress: Callable[[CaseResult], None] | None = None,
    on_default_run: Callable[[ValidationCase, Trajectory, object], None] | None = None,
) -> tuple[CaseResult, ...]:
    """Run every case (default: `default_cases`); see `run_case` for ``on_default_run``."""
    results = []
    for case in cases or default_cases():
        result = run_case(case, on_default_run=on_default_run)
        if progress is not None:
            progress(result)
        results.append(result)
    return tuple(results)


def format_table(results: Sequence[CaseResult]) -> str:
    """A Markdown table of the results: errors (z_s and z_u over all corners, each chassis
    dof), observed order, the larger z error at each timestep, verdict and run time."""
    lines = [
        "| case | max err z_s (m) | max err z_u (m) | heave (m) | pitch (rad) | roll (rad) "
        "| order | errors at " + " / ".join(f"{1e3 * h:g}" for h in results[0].timesteps_s)
        + " ms | passed | s |",
        "|---|---|---|---|---|---|---|---|---|---|",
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
            f"{worst} | {'yes' if r.passed else 'NO'} | {r.elapsed_s:.1f} |"
        )
    return "\n".join(lines)
