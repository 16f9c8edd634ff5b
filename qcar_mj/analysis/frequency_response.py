"""Analytic transmissibility H(jω) of the linearised vehicle, open or closed loop.

From `qcar_mj.controllers.linear_model.linear_vehicle` (ẋ = A x + B_u u + B_w w, w = ż_r
per corner; x = [p_q, p_t, v_q, v_u], read its docstring). Phasors: a signal y(t) =
Re(Y e^{jωt}); every input is a **road displacement** (m) or an **actuator force** (N),
and a gain is output units per input unit (m/s^2 per m, rad/s^2 per m, m per m, N per m;
per N for the actuator inputs).

Inputs. A road input is a displacement Z under the *reference corner* (the front-most
corner on the driven track) and a pattern r (C,) of the road under every corner relative
to it: 1 on a driven corner, -1 on the right track for ``road_anti_phase``, 0 on an
undriven track, times e^{-jω Δx / V} for a corner Δx behind the front axle at speed V (the
wheelbase delay, `qcar_mj.inputs.tracks`). ``road`` drives both tracks in phase (a quarter
or half car has one track); ``road_anti_phase``, ``road_left``, ``road_right`` need left
and right corners. ``actuator`` is the same force at every strut, ``actuator_<corner>``
one strut's (+ on the chassis, - on the wheel, as u).

Closed loop. u = ZOH(jω) e^{-jωh} K x with K (C, n) the controller's linear form
(`linear_gain`: ``lqr``, ``hinf`` u = K x; ``skyhook`` u_i = -c_sky,i ż_s,i - c_gnd,i ż_u,i,
linear in the state with ż_s = J v_q; ``passive`` K = 0), h a constant delay and
ZOH(jω) = (1 - e^{-jωT}) / (jωT) the hold of a controller sampled every T (the package's
controllers are: T = 1 / control rate; without it a skyhook loop at 1 kHz is off by
0.4 % at 1.2 Hz, the hold's ωT/2 phase). The accelerations are those sampled at the
control instants with the new command just applied, as the drivers record them: their
feedthrough of u carries no hold. A
controller with no linear form (``smc``: its switching terms; a Python law) is refused
(`qcar_mj.errors.InputError` naming it). With the actuator input f_a (C,):

    (jω I - A - ZOH e^{-jωh} B_u K) X = jω B_w r Z + B_u (K_d P r Z + f_a)

The last road term is the road's **warp** (the linear model's docstring: d = J p_q -
P (p_t + z_r)), which the design model drops and which a one-sided road on a full car
has (z_fl - z_fr - z_rl + z_rr ≠ 0); here it is kept, so the response is the linearised
plant's exactly. K_d P is read from A's wheel rows (A[v_u, p_t] m_u = -K_d P - diag k_f).

Outputs (phasors of X): ``zs_ddot`` (quarter car, m/s^2) or ``heave_acc``, ``pitch_acc``,
``roll_acc`` (jω v_q, those the vehicle has); ``zs_ddot_weighted`` / ``heave_acc_weighted``
(times W_k(jω) of ISO 2631-1, `qcar_mj.analysis.iso2631.wk_frequency_response`);
``suspension_deflection_<corner>`` (d = J p_q - P (p_t + r Z), m) and
``dynamic_tyre_load_<corner>`` (k_f p_t + b_f jω p_t, N: the decrease of the contact force
from its static value, the sign of the package's tyre load ratio).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from qcar_mj.analysis.iso2631 import wk_frequency_response
from qcar_mj.controllers.linear_form import linear_feedback
from qcar_mj.controllers.linear_model import linear_vehicle
from qcar_mj.errors import InputError
from qcar_mj.inputs.tracks import CENTRE_LINE_TOL_M
from qcar_mj.vehicle.params import QuarterCarParams, VehicleParams, as_vehicle

__all__ = [
    "ROAD_INPUTS",
    "FrequencyResponse",
    "has_tracks",
    "input_names",
    "linear_gain",
    "output_names",
    "output_units",
    "reference_corner",
    "road_pattern",
    "selected_signals",
    "transmissibility",
]

#: The road inputs (module docstring).
ROAD_INPUTS = ("road", "road_anti_phase", "road_left", "road_right")


def has_tracks(params: VehicleParams) -> bool:
    """Whether the vehicle has corners left (y > 0) and right (y < 0) of its centre line."""
    ys = [c.y_m for c in params.corners]
    return any(y > CENTRE_LINE_TOL_M for y in ys) and any(y < -CENTRE_LINE_TOL_M for y in ys)


def input_names(params: VehicleParams | QuarterCarParams) -> tuple[str, ...]:
    """The inputs a vehicle has: ``road`` (and the one-track inputs if it has left and
    right corners), ``actuator`` and, for several corners, ``actuator_<corner>``."""
    p = as_vehicle(params)
    roads = ROAD_INPUTS if has_tracks(p) else ("road",)
    actuators = ("actuator",) if p.n_corners == 1 else (
        "actuator", *(f"actuator_{c}" for c in p.corner_names))  # fmt: skip
    return (*roads, *actuators)


def output_names(params: VehicleParams | QuarterCarParams) -> tuple[str, ...]:
    """The outputs of a vehicle, in order (module docstring)."""
    p = as_vehicle(params)
    if p.n_corners == 1:
        body: tuple[str, ...] = ("zs_ddot", "zs_ddot_weighted")
    else:
        body = (*(f"{d}_acc" for d in p.dofs), "heave_acc_weighted")
    return (*body, *(f"suspension_deflection_{c}" for c in p.corner_names),
            *(f"dynamic_tyre_load_{c}" for c in p.corner_names))  # fmt: skip


def selected_signals(
    params: VehicleParams | QuarterCarParams,
    inputs: Sequence[str] | None,
    outputs: Sequence[str] | None,
) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The inputs and outputs asked for, checked against the vehicle's (`input_names`,
    `output_names`); None or empty for all of them.

    Raises
    ------
    InputError
        a name the vehicle does not have (named, with the ones it has).
    """
    all_inputs, all_outputs = input_names(params), output_names(params)
    inputs = tuple(inputs) if inputs else all_inputs
    outputs = tuple(outputs) if outputs else all_outputs
    for name in inputs:
        if name not in all_inputs:
            raise InputError(f"input '{name}': this vehicle has {', '.join(all_inputs)}")
    for name in outputs:
        if name not in all_outputs:
            raise InputError(f"output '{name}': this vehicle has {', '.join(all_outputs)}")
    return inputs, outputs


def output_units(output: str, input_name: str) -> str:
    """The unit of a gain, output units per input unit."""
    per = "N" if input_name.startswith("actuator") else "m"
    if output.startswith(("pitch_acc", "roll_acc")):
        top = "rad/s^2"
    elif output.startswith(("zs_ddot", "heave_acc")):
        top = "m/s^2"
    elif output.startswith("suspension_deflection"):
        top = "m"
    else:
        top = "N"
    return f"{top}/{per}"


def linear_gain(controller: object, params: VehicleParams | QuarterCarParams) -> np.ndarray:
    """The static state feedback K (C, n) of a built controller, u = K x (N; module
    docstring): its linear form (`qcar_mj.controllers.linear_form.linear_feedback`, the
    one place a controller's law is written as a matrix) when that has no states of its
    own.

    Raises
    ------
    InputError
        the controller has no linear form, or a dynamic one (``hinf-delay``): named,
        with which have one.
    """
    name = getattr(controller, "name", type(controller).__name__)
    try:
        form = linear_feedback(controller, linear_vehicle(as_vehicle(params)))
    except InputError:
        form = None
    if form is None or form.A_c.size:
        raise InputError(f"controller '{name}' has no linear form (u = K x): the analytic "
                         "rows need lqr, hinf, skyhook or passive; measure it on MuJoCo "
                         "only (sources mujoco)")  # fmt: skip
    return np.array(form.D_c, dtype=float)


def reference_corner(params: VehicleParams | QuarterCarParams, input_name: str) -> int:
    """The index of the corner whose road is the input's displacement: the front-most
    corner on the driven track (the right one for ``road_right``)."""
    p = as_vehicle(params)
    candidates = [
        i for i, c in enumerate(p.corners)
        if input_name != "road_right" or c.y_m < -CENTRE_LINE_TOL_M
    ]  # fmt: skip
    if input_name in ("road_left", "road_anti_phase"):
        candidates = [i for i in candidates if p.corners[i].y_m > CENTRE_LINE_TOL_M]
    return max(candidates, key=lambda i: p.corners[i].x_m)


def road_pattern(params: VehicleParams | QuarterCarParams, input_name: str,
                 omega_rad_per_s: float, speed_m_per_s: float | None) -> np.ndarray:  # fmt: skip
    """The road under every corner per unit road at the reference corner, (C,) complex.

    Raises
    ------
    InputError
        an input the vehicle does not have, or a trailing axle without a speed.
    """
    p = as_vehicle(params)
    if input_name not in ROAD_INPUTS or input_name not in input_names(p):
        raise InputError(f"input '{input_name}': this vehicle has the road inputs "
                         f"{', '.join(i for i in input_names(p) if i.startswith('road'))}")
    x_front = max(c.x_m for c in p.corners)
    out = np.zeros(p.n_corners, dtype=complex)
    for i, c in enumerate(p.corners):
        left = c.y_m > CENTRE_LINE_TOL_M
        right = c.y_m < -CENTRE_LINE_TOL_M
        if input_name == "road":
            sign = 1.0
        elif input_name == "road_anti_phase":
            sign = -1.0 if right else 1.0
        elif input_name == "road_left":
            sign = 1.0 if left else 0.0
        else:
            sign = 1.0 if right else 0.0
        lag_m = x_front - c.x_m
        if sign != 0.0 and lag_m > 0.0:
            if speed_m_per_s is None:
                raise InputError(f"input '{input_name}': corner '{c.name}' trails the front "
                                 f"axle by {lag_m:g} m: give the speed")  # fmt: skip
            out[i] = sign * np.exp(-1j * omega_rad_per_s * lag_m / speed_m_per_s)
        else:
            out[i] = sign
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """H(jω) of each (input, output) pair.

    Attributes
    ----------
    frequencies_hz
        (F,) the frequencies (Hz).
    inputs, outputs
        the names, in order.
    H
        (len(inputs), len(outputs), F) complex gains (output units per input unit,
        `output_units`).
    """

    frequencies_hz: np.ndarray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    H: np.ndarray

    def gain(self, input_name: str, output: str) -> np.ndarray:
        """|H| (F,)."""
        return np.abs(self.H[self.inputs.index(input_name), self.outputs.index(output)])

    def phase_deg(self, input_name: str, output: str) -> np.ndarray:
        """arg H in degrees, (-180, 180], (F,)."""
        return np.degrees(np.angle(self.H[self.inputs.index(input_name),
                                          self.outputs.index(output)]))  # fmt: skip


def transmissibility(
    params: VehicleParams | QuarterCarParams,
    frequencies_hz: Sequence[float] | np.ndarray,
    *,
    gain: np.ndarray | None = None,
    delay_s: float = 0.0,
    inputs: Sequence[str] | None = None,
    outputs: Sequence[str] | None = None,
    speed_m_per_s: float | None = None,
    control_period_s: float = 0.0,
) -> FrequencyResponse:
    """H(jω) of the linearised vehicle (module docstring).

    Parameters
    ----------
    params
        the plant (linearised here: the cubic term's slope is zero at rest, the
        damper's slope the mean (b_e + b_c) / 2, the tyre linear).
    frequencies_hz
        (F,) frequencies, each > 0 (Hz).
    gain
        (C, n) state feedback u = K x (`linear_gain`); None for open loop.
    delay_s
        a constant actuator delay h (s), e^{-jωh} on u.
    inputs, outputs
        names (`input_names`, `output_names`); None for all.
    speed_m_per_s
        V for the wheelbase delay (needed by a vehicle with a trailing axle).
    control_period_s
        T of a sampled controller held over each period (s): its zero-order hold
        (1 - e^{-jωT}) / (jωT) on u (≈ a delay T/2; 0 for a continuous controller).

    Returns
    -------
    FrequencyResponse
        H of shape (inputs, outputs, F).

    Raises
    ------
    InputError
        a frequency <= 0, a negative delay, an unknown input or output.
    """
    p = as_vehicle(params)
    model = linear_vehicle(p)
    freqs = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
    if not np.all(np.isfinite(freqs)) or np.any(freqs <= 0.0):
        raise InputError(f"frequencies must be > 0 Hz, got {freqs.tolist()}")
    if not (math.isfinite(delay_s) and delay_s >= 0.0):
        raise InputError(f"delay_s must be >= 0, got {delay_s!r}")
    inputs, outputs = selected_signals(p, inputs, outputs)
    n_c, n_d, n = model.n_corners, model.n_dofs, model.n_states
    K = np.zeros((n_c, n)) if gain is None else np.asarray(gain, dtype=float).reshape(n_c, n)
    m_u = np.array([c.m_u for c in p.corners])
    k_f = np.array([c.k_f for c in p.corners])
    b_f = np.array([c.b_f for c in p.corners])
    wheel_rows = slice(2 * n_d + n_c, n)
    tyre_cols = slice(n_d, n_d + n_c)
    kdp = -(model.A[wheel_rows, tyre_cols] * m_u[:, None] + np.diag(k_f))  # K_d P
    v_q = slice(n_d + n_c, 2 * n_d + n_c)
    wk = wk_frequency_response(freqs)
    H = np.zeros((len(inputs), len(outputs), len(freqs)), dtype=complex)
    eye = np.eye(n)
    for f_i, f in enumerate(freqs):
        w = 2.0 * math.pi * f
        hold = (1.0 - np.exp(-1j * w * control_period_s)) / (1j * w * control_period_s) if (
            control_period_s > 0.0) else 1.0  # fmt: skip
        system = 1j * w * eye - model.A - hold * np.exp(-1j * w * delay_s) * (model.B_u @ K)
        for i_in, name in enumerate(inputs):
            if name.startswith("road"):
                r = road_pattern(p, name, w, speed_m_per_s)
                rhs = 1j * w * (model.B_w @ r) + model.B_u @ (kdp @ r)
                force = np.zeros(n_c)
            else:
                r = np.zeros(n_c, dtype=complex)
                force = np.ones(n_c) if name == "actuator" else np.eye(n_c)[
                    p.corner_names.index(name.removeprefix("actuator_"))]  # fmt: skip
                rhs = model.B_u @ force
            X = np.linalg.solve(system, rhs.astype(complex))
            acc = 1j * w * X[v_q]
            if control_period_s > 0.0:  # sampled at t_k with u_k just applied (the drivers')
                acc = acc + (1.0 - hold) * np.exp(-1j * w * delay_s) * (model.B_u[v_q] @ (K @ X))
            p_t = X[tyre_cols]
            deflection = model.J @ X[:n_d] - model.P @ (p_t + r)
            tyre_load = k_f * p_t + b_f * 1j * w * p_t
            values: dict[str, complex] = {}
            if n_c == 1:
                values["zs_ddot"] = acc[0]
                values["zs_ddot_weighted"] = wk[f_i] * acc[0]
            else:
                for j, d in enumerate(p.dofs):
                    values[f"{d}_acc"] = acc[j]
                values["heave_acc_weighted"] = wk[f_i] * acc[p.dofs.index("heave")]
            for c, name_c in enumerate(p.corner_names):
                values[f"suspension_deflection_{name_c}"] = deflection[c]
                values[f"dynamic_tyre_load_{name_c}"] = tyre_load[c]
            for i_out, out in enumerate(outputs):
                H[i_in, i_out, f_i] = values[out]
    return FrequencyResponse(freqs, inputs, outputs, H)
