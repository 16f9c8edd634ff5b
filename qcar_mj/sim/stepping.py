"""Advancing MuJoCo over an interval without stepping across a discontinuity.

The driver (`qcar_mj.sim.simulate`) already ends steps at the known instants where the
applied force, the road or the delay jump. One discontinuity is not known in advance:
the piecewise damper switches between b_e and b_c where the suspension's relative
velocity d' = z_s' - z_u' crosses zero, a state-dependent event. A step that contains
such a kink has a local error O(h^2) (b_e - b_c), which takes RK4 down to second order.
`IntervalStepper` locates these crossings: when d' changes sign over a step, it goes
back and finds, by safeguarded regula falsi (Illinois) on the step length, the step that
ends where d' = 0, takes it, and carries on from there. Each located kink costs a few
extra RK4 steps; with b_e = b_c there is no kink and nothing is located.

A unilateral tyre (`qcar_mj.vehicle.params.VehicleParams.tyre`) adds a second kind of
kink: its contact force max(0, W - F) has a kink where the margin W - F (N) changes sign,
at lift-off and touch-down (F the linear tyre's dynamic force, which depends on the road
at the step's end time). `IntervalStepper` locates these the same way, from the plant's
`tyre_margins_N`; they are counted in ``tyre_events_located``. The compiled stepper does
not know them: a unilateral tyre runs the Python callbacks and this stepper
(`qcar_mj.vehicle.compiled.CompiledPlant` refuses it).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Sequence

import mujoco
import numba
import numpy as np

from qcar_mj.vehicle import compiled

#: |d'| below this (m/s) counts as the kink itself: the crossing is located to about
#: this / |d''| seconds, far below any physics timestep.
KINK_RATE_TOLERANCE_M_PER_S = 1e-11
#: |W - F| below this (N) counts as lift-off or touch-down itself: with dF/dt of order
#: k_f |z_u'| ~ 1e5 N/s the instant is located to ~1e-12 s (like the damper's kink).
TYRE_MARGIN_TOLERANCE_N = 1e-7
#: Most regula-falsi iterations spent on one kink.
KINK_MAX_ITERATIONS = 30
#: Steps shorter than this are not taken (s).
MIN_STEP_S = 1e-13


class IntervalStepper:
    """Steps ``data`` from one instant to another in steps no longer than ``max_step_s``.

    Args:
        model, data: the MuJoCo model and data (callbacks installed by the caller).
        plant: has ``step_start_s``, read by the control callback (set before each step).
        max_step_s: the longest step (s).
        kink_dofs: ((dof, coef), ...) with d' = sum(coef * qvel[dof]) for each suspension
            whose damper is asymmetric; empty to not locate kinks.
        locate_tyre_events: also end steps at the lift-off and touch-down of a
            unilateral tyre (the plant's ``tyre_margins_N``; nothing for a linear tyre).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        plant: object,
        max_step_s: float,
        kink_dofs: Sequence[Sequence[tuple[int, float]]] = (),
        locate_tyre_events: bool = False,
    ) -> None:
        self.model, self.data, self.plant = model, data, plant
        self.max_step_s = max_step_s
        self.kink_dofs = tuple(tuple(c) for c in kink_dofs)
        loads = getattr(plant, "static_tyre_loads_N", None) if locate_tyre_events else None
        self._n_tyre = 0 if loads is None else len(loads)
        #: the event functions' tolerances: damper rates (m/s), then tyre margins (N)
        self._tolerances = (KINK_RATE_TOLERANCE_M_PER_S,) * len(self.kink_dofs) + (
            TYRE_MARGIN_TOLERANCE_N,) * self._n_tyre  # fmt: skip
        #: how many damper kinks and tyre events were located (diagnostics and tests)
        self.kinks_located = 0
        self.tyre_events_located = 0

    def _rates(self, qvel: list[float] | None = None, t_s: float = 0.0,
               qpos: list[float] | None = None) -> list[float]:
        """d' of each kinked corner (m/s), from ``qvel`` (default the data's), then, with
        tyre events, each corner's tyre margin W - F (N) at time ``t_s`` (from ``qpos``,
        default the data's)."""
        if qvel is None:
            qvel = self.data.qvel.tolist()
        rates = [sum(coef * qvel[dof] for dof, coef in corner) for corner in self.kink_dofs]
        if self._n_tyre:
            if qpos is None:
                qpos = self.data.qpos.tolist()
            rates += self.plant.tyre_margins_N(t_s, qpos, qvel)
        return rates

    def _step(self, t_s: float, h_s: float) -> None:
        self.model.opt.timestep = h_s
        self.plant.step_start_s = t_s
        mujoco.mj_step(self.model, self.data)
        self.data.time = t_s + h_s

    def advance(self, start_s: float, end_s: float) -> None:
        """Integrate from ``start_s`` (the data's time) to exactly ``end_s``."""
        t = start_s
        while end_s - t > MIN_STEP_S:
            n = max(1, math.ceil((end_s - t) / self.max_step_s - 1e-9))
            h = (end_s - t) / n
            # the event values at a step's end are those at the next step's start
            carried: list[float] | None = None
            for i in range(n):
                t_next = end_s if i == n - 1 else t + h
                if not self._tolerances:
                    self._step(t, t_next - t)
                    t = t_next
                    continue
                tol = self._tolerances
                # Python lists: cheaper to take every step than array copies.
                saved = (self.data.qpos.tolist(), self.data.qvel.tolist())
                before = carried if carried is not None else self._rates(saved[1], t, saved[0])
                self._step(t, t_next - t)
                after = carried = self._rates(None, t_next)
                crossing = next(
                    (j for j, (r0, r1) in enumerate(zip(before, after, strict=True))
                     if r0 * r1 < 0.0 and abs(r0) > tol[j]),
                    None,
                )  # fmt: skip
                if crossing is None:
                    t = t_next
                    continue
                t_kink = self._locate(
                    t, t_next - t, saved, before[crossing], after[crossing], crossing
                )
                # Another corner may have crossed earlier in the same step: locate it
                # instead (stepping to the later kink would straddle the earlier one).
                while True:
                    rates = self._rates(None, t_kink)
                    earlier = next(
                        (j for j, (r0, r1) in enumerate(zip(before, rates, strict=True))
                         if j != crossing and r0 * r1 < 0.0
                         and abs(r0) > tol[j]),
                        None,
                    )  # fmt: skip
                    if earlier is None:
                        break
                    self._count(crossing, -1)  # the later kink is located again from there
                    crossing = earlier
                    t_kink = self._locate(
                        t, t_kink - t, saved, before[crossing], rates[crossing], crossing
                    )
                t = t_kink
                break  # re-plan the rest of the interval from the kink
        self.data.time = end_s

    def _locate(
        self,
        t0: float,
        h: float,
        saved: tuple[list[float], list[float]],
        r0: float,
        r1: float,
        corner: int,
    ) -> float:
        """Step from (t0, saved) to where corner's d' = 0; returns that time (s)."""
        lo, f_lo, hi, f_hi = 0.0, r0, h, r1
        side = 0
        s = h
        for _ in range(KINK_MAX_ITERATIONS):
            s = lo - f_lo * (hi - lo) / (f_hi - f_lo)
            s = min(max(s, lo + 1e-3 * (hi - lo)), hi - 1e-3 * (hi - lo))
            self.data.qpos[:], self.data.qvel[:] = saved
            self.data.time = t0
            self._step(t0, s)
            f = self._rates(None, t0 + s)[corner]
            if abs(f) <= self._tolerances[corner] or hi - lo <= MIN_STEP_S:
                break
            if f * f_lo > 0.0:
                lo, f_lo = s, f
                if side == -1:
                    f_hi *= 0.5  # Illinois: the stale end loses weight
                side = -1
            else:
                hi, f_hi = s, f
                if side == 1:
                    f_lo *= 0.5
                side = 1
        self._count(corner, 1)
        return t0 + s

    def _count(self, event: int, change: int) -> None:
        """Count a located event: a damper kink, or (after them) a tyre event."""
        if event < len(self.kink_dofs):
            self.kinks_located += change
        else:
            self.tyre_events_located += change


# ----------------------------------------------------------------------------- compiled


@numba.njit(cache=True, inline="always")
def _py_max(x: float, y: float) -> float:
    """Python's max(x, y) for floats: x unless y > x (NaN in x stays)."""
    return y if y > x else x


@numba.njit(cache=True, inline="always")
def _py_min(x: float, y: float) -> float:
    """Python's min(x, y) for floats: x unless y < x."""
    return y if y < x else x


@numba.njit(cache=True, inline="always")
def _rate(qvel, dofs, coefs, count, j) -> float:
    total = 0.0
    for k in range(count[j]):
        total += coefs[j, k] * qvel[dofs[j, k]]
    return total


@numba.njit(cache=True, inline="always")
def _one_step(m_ptr, d_ptr, t_s, h_s, timestep, time_view, start, first, integrator):
    timestep[0] = h_s
    start[0] = t_s
    if first and integrator >= 0:  # the driver's mj_forward at t_s was this step's first stage
        if integrator == 0:
            compiled.mj_RungeKutta(m_ptr, d_ptr, 4)
        elif integrator == 1:
            compiled.mj_Euler(m_ptr, d_ptr)
        else:
            compiled.mj_implicit(m_ptr, d_ptr)
    else:
        compiled.mj_step(m_ptr, d_ptr)
    time_view[0] = t_s + h_s


@numba.njit(cache=True)
def _advance(m_addr, d_addr, start_s, end_s, max_step_s, timestep, time_view, start, qpos,
             qvel, dofs, coefs, count, integrator, saved_q, saved_v, before,
             after) -> int:  # fmt: skip
    """`IntervalStepper.advance` with the same arithmetic; returns the kinks located."""
    m_ptr = compiled.as_pointer(m_addr)
    d_ptr = compiled.as_pointer(d_addr)
    n_kink = count.shape[0]
    kinks = 0
    first = True
    t = start_s
    while end_s - t > MIN_STEP_S:
        n = max(1, math.ceil((end_s - t) / max_step_s - 1e-9))
        h = (end_s - t) / n
        for i in range(n):
            t_next = end_s if i == n - 1 else t + h
            if n_kink == 0:
                _one_step(m_ptr, d_ptr, t, t_next - t, timestep, time_view, start, first,
                          integrator)  # fmt: skip
                first = False
                t = t_next
                continue
            saved_q[:] = qpos
            saved_v[:] = qvel
            for j in range(n_kink):
                before[j] = _rate(saved_v, dofs, coefs, count, j)
            _one_step(m_ptr, d_ptr, t, t_next - t, timestep, time_view, start, first,
                      integrator)  # fmt: skip
            first = False
            for j in range(n_kink):
                after[j] = _rate(qvel, dofs, coefs, count, j)
            crossing = -1
            for j in range(n_kink):
                if before[j] * after[j] < 0.0 and abs(before[j]) > KINK_RATE_TOLERANCE_M_PER_S:
                    crossing = j
                    break
            if crossing < 0:
                t = t_next
                continue
            t_kink = _locate(m_ptr, d_ptr, t, t_next - t, before[crossing], after[crossing],
                             crossing, timestep, time_view, start, qpos, qvel, saved_q,
                             saved_v, dofs, coefs, count)  # fmt: skip
            kinks += 1
            while True:
                earlier = -1
                for j in range(n_kink):
                    rate = _rate(qvel, dofs, coefs, count, j)
                    if (j != crossing and before[j] * rate < 0.0
                            and abs(before[j]) > KINK_RATE_TOLERANCE_M_PER_S):  # fmt: skip
                        earlier = j
                        break
                if earlier < 0:
                    break
                kinks -= 1  # the later kink is located again from there
                crossing = earlier
                rate = _rate(qvel, dofs, coefs, count, crossing)
                t_kink = _locate(m_ptr, d_ptr, t, t_kink - t, before[crossing], rate, crossing,
                                 timestep, time_view, start, qpos, qvel, saved_q, saved_v, dofs,
                                 coefs, count)  # fmt: skip
                kinks += 1
            t = t_kink
            break  # re-plan the rest of the interval from the kink
    time_view[0] = end_s
    return kinks


@numba.njit(cache=True)
def _locate(m_ptr, d_ptr, t0, h, r0, r1, corner, timestep, time_view, start, qpos, qvel,
            saved_q, saved_v, dofs, coefs, count) -> float:  # fmt: skip
    """`IntervalStepper._locate`, the same arithmetic."""
    lo, f_lo, hi, f_hi = 0.0, r0, h, r1
    side = 0
    s = h
    for _ in range(KINK_MAX_ITERATIONS):
        s = lo - f_lo * (hi - lo) / (f_hi - f_lo)
        s = _py_min(_py_max(s, lo + 1e-3 * (hi - lo)), hi - 1e-3 * (hi - lo))
        qpos[:] = saved_q
        qvel[:] = saved_v
        time_view[0] = t0
        _one_step(m_ptr, d_ptr, t0, s, timestep, time_view, start, False, -1)
        f = _rate(qvel, dofs, coefs, count, corner)
        if abs(f) <= KINK_RATE_TOLERANCE_M_PER_S or hi - lo <= MIN_STEP_S:
            break
        if f * f_lo > 0.0:
            lo, f_lo = s, f
            if side == -1:
                f_hi *= 0.5
            side = -1
        else:
            hi, f_hi = s, f
            if side == 1:
                f_lo *= 0.5
            side = 1
    return t0 + s


class CompiledStepper:
    """`IntervalStepper` compiled: the same steps (and the same kinks located, bit for
    bit) without Python per step, for a plant whose callbacks are compiled
    (`qcar_mj.vehicle.compiled.CompiledPlant`, whose step start it writes).

    ``advance(start, end, forward_done=True)`` reuses the driver's ``mj_forward`` at
    ``start`` as the first step's first stage (``mj_step`` is ``mj_forward`` then the
    integrator), saving one evaluation of the model per control period.
    """

    def __init__(self, model, data, plant, max_step_s: float,
                 kink_dofs: Sequence[Sequence[tuple[int, float]]] = ()) -> None:  # fmt: skip
        from qcar_mj.vehicle.model import INTEGRATORS

        self.model, self.data, self.plant = model, data, plant
        self.max_step_s = max_step_s
        layout = compiled.data_layout(data)
        offset = compiled.timestep_offset(model)
        self._timestep = np.ctypeslib.as_array(
            (ctypes.c_double * 1).from_address(model._address + 8 * offset))
        self._time = np.ctypeslib.as_array(
            (ctypes.c_double * 1).from_address(data._address + 8 * layout.offsets[0]))
        width = max([len(c) for c in kink_dofs] + [1])
        self._count = np.array([len(c) for c in kink_dofs], dtype=np.int64)
        self._dofs = np.zeros((len(kink_dofs), width), dtype=np.int64)
        self._coefs = np.zeros((len(kink_dofs), width))
        for j, corner in enumerate(kink_dofs):
            for k, (dof, coef) in enumerate(corner):
                self._dofs[j, k], self._coefs[j, k] = dof, coef
        names = {v: k for k, v in INTEGRATORS.items()}
        self._integrator = {"rk4": 0, "euler": 1, "implicit": 2, "implicitfast": 2}[
            names[int(model.opt.integrator)]]  # fmt: skip
        self._saved_q, self._saved_v = np.zeros(model.nq), np.zeros(model.nv)
        self._before, self._after = np.zeros(len(kink_dofs)), np.zeros(len(kink_dofs))
        self.kinks_located = 0

    def advance(self, start_s: float, end_s: float, forward_done: bool = False) -> None:
        """Integrate from ``start_s`` (the data's time) to exactly ``end_s``."""
        self.kinks_located += _advance(
            self.model._address, self.data._address, start_s, end_s, self.max_step_s,
            self._timestep, self._time, self.plant.start, self.data.qpos, self.data.qvel,
            self._dofs, self._coefs, self._count, self._integrator if forward_done else -1,
            self._saved_q, self._saved_v, self._before, self._after,
        )  # fmt: skip
