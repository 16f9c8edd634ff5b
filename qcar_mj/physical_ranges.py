"""The physical range of every numeric input: one table, checked where a value is parsed.

A value can be a finite number of the right sign and still be no car's: ``k_s1 = 1e300``
made the controllers' linear models singular (a ``LinAlgError`` deep in a design), a
``delay_s = 1e300`` ran an actuator that never acts. Each numeric key of a vehicle (the
vehicle description, a model file's values, a scenario's ``[vehicle]`` overrides and
``[controller] nominal``) and of a scenario (``[road]``, ``[delay]``,
``[vehicle.disturbance]``, ``[sim]``, ``[initial]``) has a range here, key → (low, high,
unit, why), and so has each length of a vehicle description's ``[drawing]``;
`check_range` refuses a value outside it with one line naming the key, the
value and the range. The checks run when the value is parsed (the dataclasses' own
checks: `qcar_mj.vehicle.params`, `qcar_mj.sim.settings`, `qcar_mj.inputs.roads`,
`qcar_mj.inputs.delay`, `qcar_mj.vehicle.disturbance`), so before any design or run.

**Every range is our choice** (the paper prints none): wide enough for anything from a
1:10 model car to a mining truck, so that no real vehicle is refused and no valid run
changes, narrow enough that the numbers stay far from overflow and from singular
designs. ``why`` says what each bound stands for. Keys are the scenario grammar's:
vehicle parameters bare (``k_s1`` also stands for ``k_s1_fl`` and ``[vehicle.fl]
k_s1``), the others by table (``road.height_m``, ``delay.delay_s``). Not ranged, and
why: the divergence bounds ``[sim] max_displacement_m``, ``max_velocity_m_per_s``,
``max_force_N`` (detector thresholds, not properties of a car: any positive value is a
valid choice), ``[sim] max_samples``/``max_steps`` (limits of the run's size with their
own check), the integer ISO 8608 keys (``seed``, ``n_components``: own checks) and the
controllers' design weights without a physical meaning (the SMC's gains ``k1`` … ``k4``,
``boundary_layer``, ``z4_zu_sign``, an explicit ``gain``, ``pade_order``).
"""

from __future__ import annotations

import dataclasses
import math

from qcar_mj.errors import InputError

__all__ = ["RANGES", "PhysicalRange", "check_range"]


@dataclasses.dataclass(frozen=True)
class PhysicalRange:
    """The closed interval [low, high] (in ``unit``) a key's value must lie in.

    Attributes
    ----------
    low, high
        the bounds, inclusive (SI, in ``unit``).
    unit
        the key's unit.
    why
        what the bounds stand for (our choice, module docstring).
    """

    low: float
    high: float
    unit: str
    why: str

    def text(self) -> str:
        """The range as written in messages and the README: ``0.1 to 1e+05 kg``."""
        return f"{self.low:g} to {self.high:g} {self.unit}".rstrip()


_MASS = "a 1:10 model car's corner share (about 0.4 kg) to a 100 t mining truck"
_WHEEL = "a model car's wheel (about 30 g) to a mining truck's wheel and axle (a few t)"
_SPRING = "a model car's spring (a few 100 N/m) to a rail bogie's (about 1e7 N/m)"
_CUBIC = "0 (linear) to 1e10 N/m^3: 1e7 N at 0.1 m of deflection, a hard bump stop"
_DAMPER = "0 (none) to 1e6 N s/m, ten times a heavy truck's damper"
_TYRE = "a model car's tyre (about 1e3 N/m) to a steel wheel on a rail (about 1e9 N/m)"
_INERTIA = "a model car's chassis (about 1e-2 kg m^2) to a 100 t truck's (about 1e6)"
_POSITION = "100 m either side of the centre of mass: longer than any road train"
_ARB = "0 (none) to 1e8 N m/rad, a hundred times a heavy truck's bar"
_TIME = "a million seconds (11.6 days) either way"
_DELAY = "10 s: far beyond any actuator or network delay (milliseconds to a fraction of a s)"
_PHASE = "1000 rad (159 turns) either way; beyond it sin loses digits to the phase"
_FREQUENCY = "0 to 1 kHz, above any suspension dynamics (wheel hop 10-20 Hz)"
_FORCE = "0 to 1e7 N, the weight of a 1000 t load"
_HEIGHT = "2 m up or down: a wall taller than any wheel (a kerb is 0.15 m)"
_SPEED = "1 mm/s to 350 m/s, beyond the land speed record (ThrustSSC, 341 m/s)"
_SPATIAL = "1e-4 to 1e3 cycles/m: wavelengths of 10 km down to 1 mm"
_DISPLACEMENT = "1 m from the equilibrium: beyond any suspension's travel"
_ANGLE = "1 rad (57 degrees) either way: a car rolled further is on its side"
_VELOCITY = "100 m/s (360 km/h) either way, vertically"
_RATE = "100 rad/s either way (16 turns a second)"

#: key -> its physical range (module docstring); every bound is our choice.
RANGES: dict[str, PhysicalRange] = {
    # the vehicle (qcar_mj.vehicle.params; descriptions, model files, overrides)
    "m_s": PhysicalRange(0.1, 1e5, "kg", _MASS),
    "m_u": PhysicalRange(0.01, 1e4, "kg", _WHEEL),
    "k_s1": PhysicalRange(10.0, 1e8, "N/m", _SPRING),
    "k_n1": PhysicalRange(0.0, 1e10, "N/m^3", _CUBIC),
    "b_e": PhysicalRange(0.0, 1e6, "N s/m", _DAMPER),
    "b_c": PhysicalRange(0.0, 1e6, "N s/m", _DAMPER),
    "k_f": PhysicalRange(100.0, 1e9, "N/m", _TYRE),
    "b_f": PhysicalRange(0.0, 1e6, "N s/m", _DAMPER),
    "i_pitch": PhysicalRange(1e-4, 1e7, "kg m^2", _INERTIA),
    "i_roll": PhysicalRange(1e-4, 1e7, "kg m^2", _INERTIA),
    "i_yaw": PhysicalRange(1e-4, 1e7, "kg m^2", _INERTIA),
    "x_m": PhysicalRange(-100.0, 100.0, "m", _POSITION),
    "y_m": PhysicalRange(-100.0, 100.0, "m", _POSITION),
    "k_arb": PhysicalRange(0.0, 1e8, "N m/rad", _ARB),
    # a vehicle description's [drawing] (every length of it; not in the dynamics)
    "drawing.length_m": PhysicalRange(
        1e-3, 100.0, "m", "1 mm to 100 m: a model car's wheel to a road train's length"
    ),
    # [vehicle.disturbance] (qcar_mj.vehicle.disturbance)
    "disturbance.amplitude_N": PhysicalRange(0.0, 1e7, "N", _FORCE),
    "disturbance.frequency_hz": PhysicalRange(0.0, 1e3, "Hz", _FREQUENCY),
    "disturbance.phase_rad": PhysicalRange(-1e3, 1e3, "rad", _PHASE),
    "disturbance.force_N": PhysicalRange(0.0, 1e7, "N", _FORCE),
    "disturbance.smoothing_velocity_m_per_s": PhysicalRange(
        1e-9, 10.0, "m/s", "1 nm/s (a true Coulomb step) to 10 m/s (no friction left)"
    ),
    # [sim] (qcar_mj.sim.settings; also a vehicle description's [sim] timestep_s)
    "sim.duration_s": PhysicalRange(1e-6, 1e6, "s", "1 us to 11.6 days"),
    "sim.control_rate_hz": PhysicalRange(
        0.1, 1e6, "Hz", "0.1 Hz to 1 MHz, beyond any actuator's bandwidth"
    ),
    "sim.timestep_s": PhysicalRange(
        1e-7, 1.0, "s", "0.1 us (1e7 steps a second) to 1 s, the wheel hop's period tenfold"
    ),
    "sim.force_limit_N": PhysicalRange(1e-3, 1e7, "N", "1 mN to the weight of 1000 t"),
    # [road] (qcar_mj.inputs.roads, qcar_mj.inputs.road_config, qcar_mj.inputs.iso8608)
    "road.height_m": PhysicalRange(-2.0, 2.0, "m", _HEIGHT),
    "road.amplitude_m": PhysicalRange(0.0, 2.0, "m", _HEIGHT),
    "road.length_m": PhysicalRange(1e-3, 1e4, "m", "1 mm (a seam) to 10 km"),
    "road.frequency_hz": PhysicalRange(0.0, 1e3, "Hz", _FREQUENCY),
    "road.phase_rad": PhysicalRange(-1e3, 1e3, "rad", _PHASE),
    "road.start_s": PhysicalRange(-1e6, 1e6, "s", _TIME),
    "road.rise_time_s": PhysicalRange(0.0, 1e6, "s", _TIME),
    "road.speed_m_per_s": PhysicalRange(1e-3, 350.0, "m/s", _SPEED),
    "road.n_min_cycles_per_m": PhysicalRange(1e-4, 1e3, "cycles/m", _SPATIAL),
    "road.n_max_cycles_per_m": PhysicalRange(1e-4, 1e3, "cycles/m", _SPATIAL),
    "road.fade_in_s": PhysicalRange(0.0, 1e6, "s", _TIME),
    # [delay] and [controller] delay_estimate (qcar_mj.inputs.delay); every profile's
    # largest delay is also bounded by the run's duration (qcar_mj.scenarios)
    "delay.delay_s": PhysicalRange(0.0, 10.0, "s", _DELAY),
    "delay.mean_s": PhysicalRange(0.0, 10.0, "s", _DELAY),
    "delay.amplitude_s": PhysicalRange(-10.0, 10.0, "s", _DELAY),
    "delay.frequency_hz": PhysicalRange(0.0, 1e3, "Hz", _FREQUENCY),
    "delay.phase_rad": PhysicalRange(-1e3, 1e3, "rad", _PHASE),
    "delay.times_s": PhysicalRange(-1e6, 1e6, "s", _TIME),
    "delay.delays_s": PhysicalRange(0.0, 10.0, "s", _DELAY),
    # [controller.options.<name>] with a physical meaning: the design limits of hinf,
    # hinf-delay and lqr (qcar_mj.controllers.linear_model.LIMIT_OPTIONS), skyhook's
    # gains (as a damper's) and damping ratio, the H-infinity designs' suboptimality
    "options.acceleration_limit_m_per_s2": PhysicalRange(
        1e-2, 1e3, "m/s^2", "1 milli-g to 100 g (ISO 2631 comfort is about 1 m/s^2)"
    ),
    "options.travel_limit_m": PhysicalRange(
        1e-3, 10.0, "m", "1 mm to 10 m of suspension stroke (a car's is about 0.1 m)"
    ),
    "options.tyre_deflection_limit_m": PhysicalRange(
        1e-4, 1.0, "m", "0.1 mm to 1 m of tyre deflection (a car's is about 1 cm)"
    ),
    "options.force_ref_N": PhysicalRange(1.0, 1e7, "N", "1 N to the weight of 1000 t"),
    "options.c_sky_N_s_per_m": PhysicalRange(0.0, 1e6, "N s/m", _DAMPER),
    "options.c_ground_N_s_per_m": PhysicalRange(0.0, 1e6, "N s/m", _DAMPER),
    "options.damping_ratio": PhysicalRange(
        0.0, 10.0, "1", "0 to 10, far past critical damping (1)"
    ),
    "options.suboptimality": PhysicalRange(
        1.0, 100.0, "1", "gamma up to 100 gamma_opt: beyond it the design is no H-infinity one"
    ),
    # [initial] (qcar_mj.sim.settings.InitialState): by the unit of the key
    "initial.m": PhysicalRange(-1.0, 1.0, "m", _DISPLACEMENT),
    "initial.rad": PhysicalRange(-1.0, 1.0, "rad", _ANGLE),
    "initial.m_per_s": PhysicalRange(-100.0, 100.0, "m/s", _VELOCITY),
    "initial.rad_per_s": PhysicalRange(-100.0, 100.0, "rad/s", _RATE),
}


def check_range(name: str, value: float, key: str | None = None) -> float:
    """``value`` if it lies in the range of ``key`` (default ``name``), else an error.

    Parameters
    ----------
    name
        how the message names the input (``"parameter 'k_s1_fl'"``,
        ``"[delay] delay_s"``).
    value
        the value, already a finite float (SI, in the key's unit).
    key
        the key of `RANGES` (``"k_s1"``, ``"delay.delay_s"``); default ``name``.

    Returns
    -------
    float
        ``value``.

    Raises
    ------
    InputError
        ``value`` outside the range, or not a number: one line naming ``name``, the
        value and the range (our choice, and what it stands for).
    """
    allowed = RANGES[key or name]
    if not (isinstance(value, int | float) and math.isfinite(value)
            and allowed.low <= value <= allowed.high):  # fmt: skip
        raise InputError(
            f"{name} = {value!r} {allowed.unit} is outside its physical range "
            f"{allowed.text()} (our choice: {allowed.why})"
        )
    return value
