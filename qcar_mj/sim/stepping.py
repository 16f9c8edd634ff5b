"""Advancing MuJoCo over an interval without stepping across a discontinuity, compiled.

The driver (`qcar_mj.sim.periods`) already ends steps at the known instants where the
applied force, the road or the delay jump. Two discontinuities are not known in
advance, because they depend on the state:

- the piecewise damper switches between b_e and b_c where the suspension's relative
  velocity d' = z_s' - z_u' crosses zero. A step that contains such a kink has a local
  error O(h²) (b_e - b_c), which takes RK4 down to second order;
- a unilateral tyre's contact force max(0, W - F) has a kink where the margin W - F (N)
  changes sign, at lift-off and touch-down (`qcar_mj.vehicle.laws.tyre_margin_N`; F
  depends on the road at the step's end time).

`advance` locates these events: when an event function changes sign over a step, it
goes back and finds, by safeguarded regula falsi (Illinois) on the step length, the step
that ends where the function is zero, takes it, and carries on from there. Each located
event costs a few extra RK4 steps; with b_e = b_c and a linear tyre there is nothing to
locate. The steps are MuJoCo's own (``mj_step``, or its integrator alone for the first
step of a control period, whose ``mj_forward`` the driver has done: `advance`'s
``integrator`` argument), taken with the timestep written into ``mjModel`` directly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import mujoco
import numba
import numpy as np

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)
from qcar_mj.inputs.road_kernel import RoadTable, evaluate_shared
from qcar_mj.vehicle import cabi
from qcar_mj.vehicle.laws import tyre_margin_N

__all__ = [
    "INTEGRATOR_CODES",
    "KINK_MAX_ITERATIONS",
    "KINK_RATE_TOLERANCE_M_PER_S",
    "MIN_STEP_S",
    "TYRE_MARGIN_TOLERANCE_N",
    "StepperState",
    "advance",
    "new_stepper_state",
]

#: |d'| below this (m/s) counts as the kink itself: the crossing is located to about
#: this / |d''| seconds, far below any physics timestep.
KINK_RATE_TOLERANCE_M_PER_S = 1e-11
#: |W - F| below this (N) counts as lift-off or touch-down itself: with dF/dt of order
#: k_f |z_u'| ~ 1e5 N/s the instant is located to ~1e-12 s (like the damper's kink).
TYRE_MARGIN_TOLERANCE_N = 1e-7
#: Most regula-falsi iterations spent on one event.
KINK_MAX_ITERATIONS = 30
#: Steps shorter than this are not taken (s).
MIN_STEP_S = 1e-13
#: The integrator of a first step whose ``mj_forward`` is done: RK4, Euler, implicit.
INTEGRATOR_CODES = {"rk4": 0, "euler": 1, "implicit": 2, "implicitfast": 2}
#: Event counters: damper kinks, tyre events.
COUNT_KINKS, COUNT_TYRE = 0, 1


class StepperState(NamedTuple):
    """What `advance` reads and writes (SI).

    Attributes
    ----------
    timestep, time, start
        (1,) views of ``m.opt.timestep``, ``d.time`` and the
        plant's step start (s), written before each step.
    qpos, qvel
        the data's arrays; saved_q, saved_v: copies at a step's start.
    kink_dofs, kink_coefs, kink_count
        (K, W) per damper event, d' = Σ coef · qvel[dof].
    tyre_int
        (T, 3) per tyre event: wheel qpos address, wheel dof address, road row.
    tyre_float
        (T, 3): k_f (N/m), b_f (N s/m), W (N).
    tolerance
        (K + T,) an event value this small is the event itself.
    before, after, values
        (K + T,) event values at a step's start, end, and scratch.
    counts
        (2,) int64 damper kinks and tyre events located.
    python_error
        (1,) int64 nonzero once a Python function failed (stop at once).
    """

    timestep: np.ndarray
    time: np.ndarray
    start: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    saved_q: np.ndarray
    saved_v: np.ndarray
    kink_dofs: np.ndarray
    kink_coefs: np.ndarray
    kink_count: np.ndarray
    tyre_int: np.ndarray
    tyre_float: np.ndarray
    tolerance: np.ndarray
    before: np.ndarray
    after: np.ndarray
    values: np.ndarray
    counts: np.ndarray
    python_error: np.ndarray


def new_stepper_state(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    start: np.ndarray,
    kink_dofs: Sequence[Sequence[tuple[int, float]]],
    tyres: Sequence[tuple[int, int, int, float, float, float]],
    python_error: np.ndarray,
) -> StepperState:
    """The state of `advance` for ``data``.

    Parameters
    ----------
    start
        (1,) the plant's step start (s).
    kink_dofs
        ((dof, coef), ...) with d' = Σ coef · qvel[dof], per asymmetric damper
        whose kinks are located (empty to locate none).
    tyres
        (wheel qpos, wheel dof, road row, k_f, b_f, W) per unilateral tyre whose
        lift-off and touch-down are located.
    python_error
        (1,) int64, the flag of the run's Python functions.
    """
    width = max([len(c) for c in kink_dofs] + [1])
    count = np.array([len(c) for c in kink_dofs], dtype=np.int64)
    dofs = np.zeros((len(kink_dofs), width), dtype=np.int64)
    coefs = np.zeros((len(kink_dofs), width))
    for j, corner in enumerate(kink_dofs):
        for k, (dof, coef) in enumerate(corner):
            dofs[j, k], coefs[j, k] = dof, coef
    tyre_int = np.array([t[:3] for t in tyres], dtype=np.int64).reshape(-1, 3)
    tyre_float = np.array([t[3:] for t in tyres], dtype=float).reshape(-1, 3)
    n = len(kink_dofs) + len(tyres)
    tolerance = np.array([KINK_RATE_TOLERANCE_M_PER_S] * len(kink_dofs)
                         + [TYRE_MARGIN_TOLERANCE_N] * len(tyres))  # fmt: skip
    return StepperState(
        timestep=cabi.timestep_view(model), time=cabi.time_view(data), start=start,
        qpos=data.qpos, qvel=data.qvel, saved_q=np.zeros(model.nq), saved_v=np.zeros(model.nv),
        kink_dofs=dofs, kink_coefs=coefs, kink_count=count, tyre_int=tyre_int,
        tyre_float=tyre_float, tolerance=tolerance.reshape(n), before=np.zeros(n),
        after=np.zeros(n), values=np.zeros(n), counts=np.zeros(2, dtype=np.int64),
        python_error=python_error,
    )  # fmt: skip


@numba.njit(cache=True)
def _copy(source: np.ndarray, target: np.ndarray) -> None:
    """``target[:] = source`` (same size) element by element: a slice assignment compiles
    numba's broadcast checks and their formatted messages, seconds of compiling."""
    for i in range(target.size):
        target[i] = source[i]


@numba.njit(cache=True, inline="always")
def _py_max(x: float, y: float) -> float:
    """Python's max(x, y) for floats: x unless y > x (a NaN in x stays)."""
    return y if y > x else x


@numba.njit(cache=True, inline="always")
def _py_min(x: float, y: float) -> float:
    """Python's min(x, y) for floats: x unless y < x."""
    return y if y < x else x


# _event and _events are called, not inlined: each inlined copy (4 and 3 of them) carried
# the roads' code into advance and _locate, 9 s of a first run's compiling; inlined, runs
# were at most 3 % faster, within this machine's noise (README, Speed)
@numba.njit(cache=True)
def _event(j: int, t: float, qpos: np.ndarray, qvel: np.ndarray, kink_dofs: np.ndarray,
           kink_coefs: np.ndarray, kink_count: np.ndarray, tyre_int: np.ndarray,
           tyre_float: np.ndarray, roads: RoadTable) -> float:  # fmt: skip
    """Event function j at time t (s): a damper's d' (m/s), then a tyre's margin (N)."""
    n_kink = kink_count.shape[0]
    if j < n_kink:
        total = 0.0
        for k in range(kink_count[j]):
            total += kink_coefs[j, k] * qvel[kink_dofs[j, k]]
        return total
    i = j - n_kink
    # only a unilateral tyre's events read the road (the buffer is theirs alone)
    road = np.empty((roads.ints.shape[0], 2))
    z_r, z_r_dot = evaluate_shared(t, tyre_int[i, 2], roads, road)
    return tyre_margin_N(qpos[tyre_int[i, 0]], qvel[tyre_int[i, 1]], z_r, z_r_dot,
                         tyre_float[i, 0], tyre_float[i, 1], tyre_float[i, 2])


@numba.njit(cache=True)
def _events(t: float, qpos: np.ndarray, qvel: np.ndarray, kink_dofs: np.ndarray,
            kink_coefs: np.ndarray, kink_count: np.ndarray, tyre_int: np.ndarray,
            tyre_float: np.ndarray, roads: RoadTable, out: np.ndarray) -> None:  # fmt: skip
    for j in range(out.size):
        out[j] = _event(j, t, qpos, qvel, kink_dofs, kink_coefs, kink_count, tyre_int,
                        tyre_float, roads)  # fmt: skip


@numba.njit(cache=True, inline="always")
def _one_step(m_ptr, d_ptr, t_s: float, h_s: float, timestep: np.ndarray, time: np.ndarray,
              start: np.ndarray, first: bool, integrator: int) -> None:  # fmt: skip
    timestep[0] = h_s
    start[0] = t_s
    if first and integrator >= 0:  # the driver's mj_forward at t_s was this step's first stage
        if integrator == 0:
            cabi.mj_RungeKutta(m_ptr, d_ptr, 4)
        elif integrator == 1:
            cabi.mj_Euler(m_ptr, d_ptr)
        else:
            cabi.mj_implicit(m_ptr, d_ptr)
    else:
        cabi.mj_step(m_ptr, d_ptr)
    time[0] = t_s + h_s


@numba.njit(cache=True, inline="always")
def _crossing(before: np.ndarray, after: np.ndarray, tolerance: np.ndarray, skip: int) -> int:
    """The first event (other than ``skip``) that changed sign from a clear value."""
    for j in range(before.size):
        if j != skip and before[j] * after[j] < 0.0 and abs(before[j]) > tolerance[j]:
            return j
    return -1


@numba.njit(cache=True)
def _locate(m_ptr, d_ptr, t0: float, h: float, r0: float, r1: float, event: int,
            timestep: np.ndarray, time: np.ndarray, start: np.ndarray, qpos: np.ndarray,
            qvel: np.ndarray, saved_q: np.ndarray, saved_v: np.ndarray, kink_dofs: np.ndarray,
            kink_coefs: np.ndarray, kink_count: np.ndarray, tyre_int: np.ndarray,
            tyre_float: np.ndarray, tolerance: np.ndarray, python_error: np.ndarray,
            roads: RoadTable) -> float:  # fmt: skip
    """Step from (t0, saved state) to where event function ``event`` is zero; returns
    that time (s)."""
    lo, f_lo, hi, f_hi = 0.0, r0, h, r1
    side = 0
    s = h
    for _ in range(KINK_MAX_ITERATIONS):
        s = lo - f_lo * (hi - lo) / (f_hi - f_lo)
        s = _py_min(_py_max(s, lo + 1e-3 * (hi - lo)), hi - 1e-3 * (hi - lo))
        _copy(saved_q, qpos)
        _copy(saved_v, qvel)
        time[0] = t0
        _one_step(m_ptr, d_ptr, t0, s, timestep, time, start, False, -1)
        f = _event(event, t0 + s, qpos, qvel, kink_dofs, kink_coefs, kink_count, tyre_int,
                   tyre_float, roads)  # fmt: skip
        if abs(f) <= tolerance[event] or hi - lo <= MIN_STEP_S or python_error[0]:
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
    return t0 + s


@numba.njit(cache=True)
def advance(m_addr: int, d_addr: int, start_s: float, end_s: float, max_step_s: float,
            st: StepperState, roads: RoadTable, integrator: int) -> None:  # fmt: skip
    """Integrate from ``start_s`` (the data's time) to exactly ``end_s`` (s), in steps of at
    most ``max_step_s``, ending steps at the located events (module docstring).

    ``integrator`` >= 0 (`INTEGRATOR_CODES`): the driver's ``mj_forward`` at ``start_s``
    is the first step's first stage; -1: every step is a whole ``mj_step``.
    """
    # the state's arrays, taken once (each read of a tuple's array in a loop would take
    # and drop a reference)
    (timestep, time, start, qpos, qvel, saved_q, saved_v, kink_dofs, kink_coefs, kink_count,
     tyre_int, tyre_float, tolerance, before, after, values, counts, python_error) = st
    m_ptr = cabi.as_pointer(m_addr)
    d_ptr = cabi.as_pointer(d_addr)
    n_events = before.size
    n_kink = kink_count.shape[0]
    first = True
    t = start_s
    while end_s - t > MIN_STEP_S:
        n = max(1, math.ceil((end_s - t) / max_step_s - 1e-9))
        h = (end_s - t) / n
        carried = False  # the events at a step's end are the next step's start values
        for i in range(n):
            t_next = end_s if i == n - 1 else t + h
            if n_events == 0:
                _one_step(m_ptr, d_ptr, t, t_next - t, timestep, time, start, first, integrator)
                first = False
                t = t_next
                if python_error[0]:
                    return
                continue
            _copy(qpos, saved_q)
            _copy(qvel, saved_v)
            if carried:
                _copy(after, before)
            else:
                _events(t, saved_q, saved_v, kink_dofs, kink_coefs, kink_count, tyre_int,
                        tyre_float, roads, before)  # fmt: skip
            _one_step(m_ptr, d_ptr, t, t_next - t, timestep, time, start, first, integrator)
            first = False
            _events(t_next, qpos, qvel, kink_dofs, kink_coefs, kink_count, tyre_int,
                    tyre_float, roads, after)  # fmt: skip
            carried = True
            if python_error[0]:
                return
            crossing = _crossing(before, after, tolerance, -1)
            if crossing < 0:
                t = t_next
                continue
            t_kink = _locate(m_ptr, d_ptr, t, t_next - t, before[crossing], after[crossing],
                             crossing, timestep, time, start, qpos, qvel, saved_q, saved_v,
                             kink_dofs, kink_coefs, kink_count, tyre_int, tyre_float,
                             tolerance, python_error, roads)  # fmt: skip
            counts[COUNT_KINKS if crossing < n_kink else COUNT_TYRE] += 1
            # Another event may have crossed earlier in the same step: locate it instead
            # (stepping to the later one would straddle the earlier).
            while True:
                _events(t_kink, qpos, qvel, kink_dofs, kink_coefs, kink_count, tyre_int,
                        tyre_float, roads, values)  # fmt: skip
                earlier = _crossing(before, values, tolerance, crossing)
                if earlier < 0 or python_error[0]:
                    break
                counts[COUNT_KINKS if crossing < n_kink else COUNT_TYRE] -= 1  # located again
                crossing = earlier
                t_kink = _locate(m_ptr, d_ptr, t, t_kink - t, before[crossing],
                                 values[crossing], crossing, timestep, time, start, qpos, qvel,
                                 saved_q, saved_v, kink_dofs, kink_coefs, kink_count, tyre_int,
                                 tyre_float, tolerance, python_error, roads)  # fmt: skip
                counts[COUNT_KINKS if crossing < n_kink else COUNT_TYRE] += 1
            t = t_kink
            break  # re-plan the rest of the interval from the event
    time[0] = end_s
