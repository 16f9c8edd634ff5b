"""The validation cases: what MuJoCo is checked against the SciPy references on.

Fourteen fixed `ValidationCase`s: quarter cars (a)-(f) against
`qcar_mj.reference.quarter_car`, half and full cars (g)-(j) against
`qcar_mj.reference.multibody`, the unilateral tyre (l), (m), and the decoupling checks
(k1), (k2); and three `LinearisationCase`s (n1)-(n3): MuJoCo's own linearisation of the
bundled quarter, half and full car (with the anti-roll bars of case (h)) against the
analytic A of `qcar_mj.controllers.linear_model` (`qcar_mj.analysis.linearise`).
`default_cases` gives all seventeen; their tolerances, timesteps and the test values they
use (each labelled where it is our choice). Running them is `qcar_mj.reference.validate`'s.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import mujoco
import numpy as np

from qcar_mj.inputs.delay import DelayProfile, NoDelay, SinusoidalDelay
from qcar_mj.inputs.iso8608 import IsoRoad
from qcar_mj.inputs.roads import BumpRoad, FlatRoad, Road, SineRoad
from qcar_mj.inputs.tracks import CornerRoads, Tracks
from qcar_mj.vehicle.description import load_description
from qcar_mj.vehicle.params import (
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
    "LINEARISATION_RTOL",
    "RK4_MIN_ORDER",
    "STRONG_CUBIC_N_PER_M3",
    "TIMESTEPS_S",
    "TOLERANCE_M",
    "VALIDATION_CONTROL_RATE_HZ",
    "LinearisationCase",
    "PerCornerForce",
    "SteppedForce",
    "ValidationCase",
    "default_cases",
    "linearisation_cases",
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
#: Pass threshold of the linearisation cases (n1)-(n3): the row-wise relative difference
#: of MuJoCo's A from the analytic A (`qcar_mj.analysis.linearise.relative_difference`),
#: issue 16's 1e-9. Measured 4e-14 to 6e-14 (rounding); forward differences leave 4e-3
#: to 8e-3, a lever arm 5 % off far more.
LINEARISATION_RTOL = 1e-9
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

    Attributes
    ----------
    name, description
        as reported.
    params
        a `QuarterCarParams` (the quarter-car path: MuJoCo's ``quarter_car``
        model against `qcar_mj.reference.quarter_car`) or a `VehicleParams` (MuJoCo's
        ``model`` with these parameters against `qcar_mj.reference.multibody`); the
        geometry of a `VehicleParams` must be that of ``model``.
    road
        one profile, the left and right `Tracks`, or (MuJoCo side only, to break
        it) the road under each corner as a `CornerRoads`.
    duration_s
        simulated time (s).
    delay
        the actuator delay, one profile or (several corners) one per corner.
    force
        open-loop command at the control instants (N): one value, or one per
        corner (`PerCornerForce`); None for the passive car.
    control_rate_hz, timesteps_s, integrator, locate_damper_kinks
        of the MuJoCo runs.
    tolerance_m, min_order
        the pass criteria.
    model
        the bundled MJCF model of a `VehicleParams` case.
    model_edit
        called with the compiled MuJoCo model before each MuJoCo run, to
        break the MuJoCo side in a test (e.g. flip a tendon's ``wrap_prm``). It acts
        on what MuJoCo computes from the model (tendon lengths and velocities,
        actuator moments, and the anti-roll bars' wraps, which the plant reads when a
        run starts); the corner handles `load_vehicle` read before the edit are not
        refreshed. None: the model as loaded.
    compare_with
        ``"reference"`` (the SciPy reference), ``"quarter_cars"`` (case
        k1) or ``"half_car"`` (case k2).
    tyre
        the tyre law of both sides, ``"linear"`` or ``"unilateral"`` (it overrides
        a `VehicleParams`' own ``tyre``; not for the decoupling cases).
    locate_tyre_events
        of the MuJoCo runs (`SimSettings.locate_tyre_events`).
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
class LinearisationCase:
    """MuJoCo's linearisation of a bundled model against the analytic A (cases n).

    Attributes
    ----------
    name, description
        as reported.
    model
        the bundled MJCF model.
    overrides
        flat-key parameter overrides applied to it (e.g. anti-roll bars).
    centred
        centred differences (True; False only to show that forward ones fail).
    model_edit
        called with the compiled model before linearising, to break the MuJoCo
        side in a test (e.g. a tendon's ``wrap_prm``); the analytic side keeps the
        parameters read before the edit.
    tolerance
        pass threshold on the row-wise relative difference (dimensionless).
    """

    name: str
    description: str
    model: str
    overrides: tuple[tuple[str, float], ...] = ()
    centred: bool = True
    model_edit: Callable[[mujoco.MjModel], None] | None = None
    tolerance: float = LINEARISATION_RTOL


def linearisation_cases() -> tuple[LinearisationCase, ...]:
    """Cases (n1)-(n3): the bundled quarter, half and full car (the full car with the
    anti-roll bars of case (h), test values)."""
    bars = (("k_arb_f", CASE_H_K_ARB_FRONT_N_M_PER_RAD), ("k_arb_r", CASE_H_K_ARB_REAR_N_M_PER_RAD))
    what = ("MuJoCo's centred mjd_transitionFD linearisation of the bundled {} with the "
            "compiled callbacks, at the static equilibrium, against the analytic A")  # fmt: skip
    return (
        LinearisationCase("n1_quarter_car_linearisation", what.format("quarter car"),
                          "quarter_car"),
        LinearisationCase("n2_half_car_linearisation", what.format("half car"), "half_car"),
        LinearisationCase("n3_full_car_linearisation",
                          what.format("full car with the anti-roll bars of case (h) (k_arb_f "
                                      "= 20000, k_arb_r = 10000 N m/rad, test values)"),
                          "full_car", bars),
    )  # fmt: skip


def _bundled(model: str, **overrides: float) -> VehicleParams:
    """The parameters of a bundled vehicle description, with flat-key overrides."""
    return load_description(model).params.replace(**overrides)


def default_cases() -> tuple[ValidationCase | LinearisationCase, ...]:
    """The fixed validation set: (a)-(f) of issue #2 (quarter car), (g)-(k) (half and
    full cars), (l)-(m) (the unilateral tyre), (n1)-(n3) (the linearisation, issue 16,
    last so the earlier cases keep their places); the module docstring."""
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
    return quarter + _vehicle_cases() + _tyre_cases() + linearisation_cases()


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
