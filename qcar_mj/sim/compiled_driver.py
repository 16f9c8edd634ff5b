"""The exact single-car driver's period loop, compiled: the same numbers, without Python.

`qcar_mj.sim.simulate.simulate` steps one control period at a time in Python: read the
state, call the controller, push into the delay queues, evaluate the model, record a
row, find the instants where the delayed force jumps, and step to the next period in
steps that end at them and at the damper's kinks. With compiled callbacks and a compiled
stepper that Python still costs several times a bare ``mj_step`` per period. This module
runs the whole loop in numba when every part has a compiled form (a controller with an
array law, `qcar_mj.controllers.array_laws`; roads, delays and the disturbance of
`qcar_mj.vehicle.compiled.CompiledPlant`), repeating the Python driver's arithmetic
operation for operation:

- the delay queues are `DelayedActuator`'s lists as arrays, pruned at the same pushes
  and rebased the same way, so the sliding-mode controller's integral ∫ u dv is the same
  number; the jump instants are `DelayedActuator.jump_times` and `simulate._events`,
  tolerances, arrival times and all;
- the laws return the controller's internal signals as its class records them;
- the rows are `simulate._RowLayout`'s, filled from the same ``mj_forward``;
- the lever-arm products z_s = J q (and the feedback laws' J⁺ (z_s - z_u)) are summed in
  the order of `qcar_mj.controllers.linear_model.ordered_product`, which the Python
  driver uses too (numpy's matmul has an order of its own).

Tests run every bundled scenario with every controller both ways and compare the
trajectories bit for bit; `simulate` falls back to Python for anything else.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from qcar_mj.controllers.array_laws import (
    LAW_FEEDBACK,
    LAW_PASSIVE,
    LAW_SKYHOOK,
    LAW_SMC,
    SMC_K1,
    SMC_K2,
    SMC_K3,
    SMC_K4,
    SMC_LAYER,
    SMC_M_S,
    SMC_M_U,
    SMC_PHI1,
    SMC_SIGN,
)
from qcar_mj.inputs.delay import STAGE_TIME_TOL_S
from qcar_mj.inputs.delay_arrays import DELAY_STEPS, _arrival, delay_value
from qcar_mj.inputs.delay_queue import _MIN_PRUNE_LEN
from qcar_mj.inputs.road_tables import evaluate
from qcar_mj.sim.stepping import _advance
from qcar_mj.vehicle import compiled
from qcar_mj.vehicle.compiled import DIST_COULOMB, DIST_SINUSOIDAL

#: Event instants closer than this are merged (s): `simulate.EVENT_MERGE_TOLERANCE_S`.
EVENT_MERGE_TOLERANCE_S = 1e-12
# Stop codes of the compiled loop.
STOP_NONE, STOP_STATE, STOP_FORCE, STOP_DONE = 0, 1, 2, 3
#: Most jump candidates one period may hold (per queue arrivals and breakpoints).
MAX_CANDIDATES = 256


# ----------------------------------------------------------------------------- queues


@numba.njit(cache=True, inline="always")
def _bisect_right(a, lo, hi, x):
    while lo < hi:
        mid = (lo + hi) // 2
        if x < a[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@numba.njit(cache=True, inline="always")
def _bisect_left(a, lo, hi, x):
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@numba.njit(cache=True)
def _push(q, t, u, times, values, cumulative, length, prune_len, pruned, history):
    """`DelayedActuator.push` then its `_prune`: the same lists, as rows of arrays."""
    n = length[q]
    if n > 0:
        if not t > times[q, n - 1]:
            raise ValueError("DelayedActuator.push: push times must be strictly increasing")
        cumulative[q, n] = cumulative[q, n - 1] + values[q, n - 1] * (t - times[q, n - 1])
    else:
        cumulative[q, n] = 0.0
    times[q, n] = t
    values[q, n] = u
    n += 1
    length[q] = n
    if n >= prune_len[q]:
        k = _bisect_right(times[q], 0, n, times[q, n - 1] - history[q]) - 1
        if k > 0:
            c0 = cumulative[q, k]
            for i in range(k, n):
                times[q, i - k] = times[q, i]
                values[q, i - k] = values[q, i]
                cumulative[q, i - k] = cumulative[q, i] - c0
            n -= k
            length[q] = n
            pruned[q] = 1
        prune_len[q] = max(_MIN_PRUNE_LEN, 2 * n)


@numba.njit(cache=True)
def _antiderivative(q, t, times, values, cumulative, length, pruned):
    n = length[q]
    if n == 0:
        return 0.0 * t
    i = _bisect_right(times[q], 0, n, t) - 1
    if i < 0:
        if pruned[q]:
            raise ValueError("DelayedActuator: a read older than the retained history")
        return 0.0 * (t - times[q, 0])
    return cumulative[q, i] + values[q, i] * (t - times[q, i])


@numba.njit(cache=True)
def _integral(q, t, window, times, values, cumulative, length, pruned):
    """`DelayedActuator.integral`."""
    if not window >= 0.0 or not math.isfinite(window):
        raise ValueError("DelayedActuator.integral: window_s must be finite and >= 0")
    if window == 0.0:
        return 0.0
    return _antiderivative(q, t, times, values, cumulative, length, pruned) - _antiderivative(
        q, t - window, times, values, cumulative, length, pruned
    )


@numba.njit(cache=True)
def _command_at(q, t, right, times, values, length, pruned):
    n = length[q]
    i = _bisect_right(times[q], 0, n, t) if right else _bisect_left(times[q], 0, n, t)
    if i:
        return values[q, i - 1]
    if pruned[q]:
        raise ValueError("DelayedActuator: a read older than the retained history")
    return 0.0


@numba.njit(cache=True)
def _jump_times(q, lo, hi, kind, off, cnt, p, heap, times, values, length, pruned, found,
                n_found):  # fmt: skip
    """`DelayedActuator.jump_times` of queue q on (lo, hi]: appended to ``found``."""
    if hi == lo:
        return n_found
    n = length[q]
    start = n_found
    # the profile's breakpoints in (lo, hi]: a step profile's times[1:]
    b0, b1 = 0, 0
    if kind == DELAY_STEPS:
        b0 = _bisect_right(heap, off + 1, off + cnt, lo)
        b1 = _bisect_right(heap, off + 1, off + cnt, hi)
    n_edges = 2
    for b in range(b0, b1):
        if heap[b] < hi:
            n_edges += 1
    a = lo
    e = 0
    bi = b0
    while e < n_edges - 1:
        if e < n_edges - 2:
            while not heap[bi] < hi:
                bi += 1
            b = heap[bi]
            bi += 1
        else:
            b = hi
        r_a = a - delay_value(a, kind, off, cnt, p, heap, False)
        r_b = b - delay_value(b, kind, off, cnt, p, heap, True)
        i0 = _bisect_right(times[q], 0, n, r_a)
        if i0 == 0 and pruned[q] and n:
            raise ValueError("DelayedActuator: a read older than the retained history")
        for i in range(i0, _bisect_right(times[q], 0, n, r_b)):
            if i > 0:
                previous = values[q, i - 1]
            else:
                previous = math.nan if pruned[q] else 0.0
            if values[q, i] == previous:
                continue
            s = _arrival(times[q, i], a, b, kind, off, cnt, p, heap) if b > a else math.nan
            if s == s:
                found[n_found] = s
                n_found += 1
        a = b
        e += 1
    for b in range(b0, b1):
        bp = heap[b]
        left = _command_at(q, bp - delay_value(bp, kind, off, cnt, p, heap, True), False,
                           times, values, length, pruned)  # fmt: skip
        right = _command_at(q, bp - delay_value(bp, kind, off, cnt, p, heap, False), True,
                            times, values, length, pruned)  # fmt: skip
        if left != right:
            found[n_found] = bp
            n_found += 1
    # tolerances: drop jumps just after lo, move those just before hi onto it, merge
    tol = STAGE_TIME_TOL_S
    segment = np.sort(found[start:n_found])
    m = start
    for s in segment:
        if s <= lo + tol:
            continue
        if s >= hi - tol:
            s = hi
        if m == start or s - found[m - 1] > tol:
            found[m] = s
            m += 1
    return m


# ----------------------------------------------------------------------------- laws


@numba.njit(cache=True, inline="always")
def _switch(z, phi, layer):
    if layer:
        v = z / phi
        return np.minimum(np.maximum(v, -1.0), 1.0) if v == v else v
    return np.sign(z)


@numba.njit(cache=True)
def _law(kind, c, p, zs, zs_dot, zu, zu_dot, zr, q_dot, u_integral, gain, j_pinv, out):
    """u (N) of corner c and, for smc, its internals into ``out`` (10,)."""
    if kind == LAW_PASSIVE:
        return 0.0
    if kind == LAW_SMC:
        m_s, m_u = p[SMC_M_S], p[SMC_M_U]
        k1, k2, k3, k4 = p[SMC_K1], p[SMC_K2], p[SMC_K3], p[SMC_K4]
        layer = p[SMC_LAYER] != 0.0
        y_d, y_d_dot = 0.0, 0.0
        z1 = zs[c] - y_d
        alpha1 = y_d_dot - k1 * _switch(z1, p[SMC_PHI1], layer)
        z2 = zs_dot[c] - alpha1 + u_integral / m_s
        z3 = zu[c]
        alpha2 = -k3 * _switch(z3, p[SMC_PHI1 + 2], layer)
        z4 = zu_dot[c] - alpha2 + p[SMC_SIGN] * u_integral / m_u
        u1 = m_s * (-z1 - k2 * _switch(z2, p[SMC_PHI1 + 1], layer))
        u2 = m_u * (z3 + k4 * _switch(z4, p[SMC_PHI1 + 3], layer))
        out[0], out[1], out[2], out[3] = z1, z2, z3, z4
        out[4] = 0.5 * (z1 * z1 + z2 * z2 + z3 * z3 + z4 * z4)
        out[5], out[6], out[7], out[8], out[9] = u_integral, u1, u2, alpha1, alpha2
        return u1 + u2
    if kind == LAW_SKYHOOK:
        return -p[0] * zs_dot[c] - p[1] * zu_dot[c]
    # state feedback: x = [J+ (zs - zu), zu - zr, q_dot, zu_dot] (`ordered_product` for
    # J+), u = K[c, 0] x[0] + K[c, 1] x[1] + ... in order (`StateFeedback.__call__`)
    n_d, n_c = j_pinv.shape
    j = 0
    u = 0.0
    for i in range(n_d):
        x = j_pinv[i, 0] * (zs[0] - zu[0])
        for m in range(1, n_c):
            x += j_pinv[i, m] * (zs[m] - zu[m])
        u = gain[c, j] * x if j == 0 else u + gain[c, j] * x
        j += 1
    for m in range(n_c):
        u = u + gain[c, j] * (zu[m] - zr[m])
        j += 1
    for i in range(n_d):
        u = u + gain[c, j] * q_dot[i]
        j += 1
    for m in range(n_c):
        u = u + gain[c, j] * zu_dot[m]
        j += 1
    return u


# ----------------------------------------------------------------------------- the loop


@numba.njit(cache=True)
def _periods(
    k_begin, k_end, n_periods, period, m_addr, d_addr, time_view, timestep, start, qpos,
    qvel, qacc, actuator_force, act, cq, cv, wq, wv, lever, road_ints, road_floats, road_heap,
    road_index, delay_ints, delay_floats, delay_heap, estimate_row, history, times, values,
    cumulative, length, prune_len, pruned, mirror_times, mirror_values, mirror_count,
    law_kind, law_corner, gain, j_pinv, dist_kind, dist_params, bounds, static_events,
    split, max_step_s, kink_dofs, kink_coefs, kink_count, integrator, saved_q, saved_v,
    before, after, rows, internal_rows, info,
):  # fmt: skip
    """`simulate`'s loop for periods k_begin .. k_end - 1 (module docstring).

    Returns (next k, stop code, kinks located); ``info`` gets the stop's group, corner
    and value.
    """
    n_c, n_d = lever.shape
    road_value = np.empty((road_ints.shape[0], 2))
    zs = np.empty(n_c)
    zs_dot = np.empty(n_c)
    zu = np.empty(n_c)
    zu_dot = np.empty(n_c)
    zr = np.empty(n_c)
    zr_dot = np.empty(n_c)
    q_dot = np.empty(n_d)
    u = np.empty(n_c)
    u_lim = np.empty(n_c)
    internals = np.zeros(10)
    found = np.empty(MAX_CANDIDATES)
    kinks = 0
    k = k_begin
    while k < k_end:
        t_k = k * period
        time_view[0] = t_k
        for j in range(n_d):
            q_dot[j] = qvel[cv[j]]
        for c in range(n_c):
            a = lever[c, 0] * qpos[cq[0]]
            b = lever[c, 0] * qvel[cv[0]]
            for j in range(1, n_d):
                a += lever[c, j] * qpos[cq[j]]
                b += lever[c, j] * qvel[cv[j]]
            zs[c], zs_dot[c] = a, b
            zu[c], zu_dot[c] = qpos[wq[c]], qvel[wv[c]]
        # divergence: zs, zu against the displacement bound, then zs_dot, zu_dot
        for group in range(4):
            bound = bounds[0] if group < 2 else bounds[1]
            for c in range(n_c):
                value = (zs, zu, zs_dot, zu_dot)[group][c]
                if not -bound <= value <= bound:
                    info[0], info[1], info[2] = group, c, value
                    return k, STOP_STATE, kinks
        for r in range(road_ints.shape[0]):
            z, zd = evaluate(t_k, road_ints[r, 0], road_ints[r, 1], road_ints[r, 2],
                             road_floats[r], road_heap)  # fmt: skip
            road_value[r, 0], road_value[r, 1] = z, zd
        for c in range(n_c):
            zr[c], zr_dot[c] = road_value[road_index[c], 0], road_value[road_index[c], 1]
        for c in range(n_c):
            u_integral = 0.0
            if law_kind == LAW_SMC:
                e = estimate_row[c]
                window = delay_value(t_k, delay_ints[e, 0], delay_ints[e, 1], delay_ints[e, 2],
                                     delay_floats[e], delay_heap, False)  # fmt: skip
                u_integral = _integral(c, t_k, window, times, values, cumulative, length, pruned)
            u[c] = _law(law_kind, c, law_corner[c], zs, zs_dot, zu, zu_dot, zr, q_dot,
                        u_integral, gain, j_pinv, internals)  # fmt: skip
            if law_kind == LAW_SMC:
                for i in range(10):
                    internal_rows[k, i, c] = internals[i]
        for c in range(n_c):
            if not abs(u[c]) <= bounds[2]:
                info[0], info[1], info[2] = 4, c, u[c]
                return k, STOP_FORCE, kinks
        for c in range(n_c):
            u_lim[c] = u[c] if bounds[3] != bounds[3] else min(max(u[c], -bounds[3]),
                                                                bounds[3])  # fmt: skip
        for c in range(n_c):
            _push(c, t_k, u_lim[c], times, values, cumulative, length, prune_len, pruned,
                  history)  # fmt: skip
            mirror_values[c, mirror_count[0]] = u_lim[c]
        mirror_times[mirror_count[0]] = t_k
        mirror_count[0] += 1
        start[0] = t_k
        compiled.mj_forward(compiled.as_pointer(m_addr), compiled.as_pointer(d_addr))
        row = rows[k]
        row[0] = t_k
        col = 1
        for j in range(n_d):
            row[col + j] = qpos[cq[j]]
            row[col + n_d + j] = q_dot[j]
            row[col + 2 * n_d + j] = qacc[cv[j]]
        col += 3 * n_d
        for c in range(n_c):
            row[col + c] = zu[c]
            row[col + n_c + c] = zu_dot[c]
            row[col + 2 * n_c + c] = qacc[wv[c]]
            row[col + 3 * n_c + c] = zr[c]
            row[col + 4 * n_c + c] = zr_dot[c]
            row[col + 5 * n_c + c] = u[c]
            row[col + 6 * n_c + c] = u_lim[c]
            row[col + 7 * n_c + c] = actuator_force[act[c]]
            e = c  # the corner's own delay row
            row[col + 8 * n_c + c] = delay_value(t_k, delay_ints[e, 0], delay_ints[e, 1],
                                                 delay_ints[e, 2], delay_floats[e], delay_heap,
                                                 False)  # fmt: skip
            rate = zs_dot[c] - zu_dot[c]
            if dist_kind == DIST_SINUSOIDAL:
                force = dist_params[0] * math.sin(2.0 * math.pi * dist_params[1] * t_k
                                                  + dist_params[2])  # fmt: skip
            elif dist_kind == DIST_COULOMB:
                force = -dist_params[0] * math.tanh(rate / dist_params[1])
            else:
                force = 0.0
            row[col + 9 * n_c + c] = force
        if k == n_periods:
            return k + 1, STOP_DONE, kinks
        t_next = (k + 1) * period
        n_events = 0
        if split:
            lo = _bisect_right(static_events, 0, static_events.size,
                               t_k + EVENT_MERGE_TOLERANCE_S)  # fmt: skip
            hi = _bisect_left(static_events, 0, static_events.size,
                              t_next - EVENT_MERGE_TOLERANCE_S)  # fmt: skip
            for i in range(lo, hi):
                found[n_events] = static_events[i]
                n_events += 1
            for c in range(n_c):
                n_events = _jump_times(c, t_k, t_next, delay_ints[c, 0], delay_ints[c, 1],
                                       delay_ints[c, 2], delay_floats[c], delay_heap, times,
                                       values, length, pruned, found, n_events)  # fmt: skip
        segment_start = t_k
        first = True
        if n_events:
            candidates = np.sort(found[:n_events])
            last = t_k
            for event in candidates:
                if (event - last > EVENT_MERGE_TOLERANCE_S
                        and t_next - event > EVENT_MERGE_TOLERANCE_S):  # fmt: skip
                    kinks += _advance(m_addr, d_addr, segment_start, event, max_step_s,
                                      timestep, time_view, start, qpos, qvel, kink_dofs,
                                      kink_coefs, kink_count, integrator if first else -1,
                                      saved_q, saved_v, before, after)  # fmt: skip
                    first = False
                    segment_start = event
                    last = event
        kinks += _advance(m_addr, d_addr, segment_start, t_next, max_step_s, timestep,
                          time_view, start, qpos, qvel, kink_dofs, kink_coefs, kink_count,
                          integrator if first else -1, saved_q, saved_v, before,
                          after)  # fmt: skip
        k += 1
    return k, STOP_NONE, kinks


# ----------------------------------------------------------------------------- set-up


class ExactLoop:
    """The arrays of `_periods` for one run (`prepare`)."""

    def __init__(self, **arrays) -> None:
        self.__dict__.update(arrays)

    def periods(self, k_begin: int, k_end: int, rows: np.ndarray, internal_rows: np.ndarray,
                info: np.ndarray) -> tuple[int, int, int]:  # fmt: skip
        a = self
        return _periods(
            k_begin, k_end, a.n_periods, a.period, a.m_addr, a.d_addr, a.time_view,
            a.timestep, a.start, a.qpos, a.qvel, a.qacc, a.actuator_force, a.act, a.cq, a.cv,
            a.wq, a.wv, a.lever, a.road_ints, a.road_floats, a.road_heap, a.road_index,
            a.delay_ints, a.delay_floats, a.delay_heap, a.estimate_row, a.history, a.times,
            a.values, a.cumulative, a.length, a.prune_len, a.pruned, a.mirror_times,
            a.mirror_values, a.mirror_count, a.law_kind, a.law_corner, a.gain, a.j_pinv,
            a.dist_kind, a.dist_params, a.bounds, a.static_events, a.split, a.max_step_s,
            a.kink_dofs, a.kink_coefs, a.kink_count, a.integrator, a.saved_q, a.saved_v,
            a.before, a.after, rows, internal_rows, info,
        )  # fmt: skip


def prepare(vehicle, data, plant, stepper, controller, queues, delays, disturbance,
            settings, static_events: list[float]) -> ExactLoop | None:  # fmt: skip
    """The compiled loop for this run, or None where it has no compiled form (then
    `simulate` runs its own loop): a controller without an array law, a delay profile
    without an array form."""
    from qcar_mj.controllers.array_laws import UnsupportedControllerError, law_of
    from qcar_mj.inputs.delay_arrays import UnsupportedDelayError, delay_rows
    from qcar_mj.inputs.tracks import unique_roads

    params = vehicle.params
    n_c, n_d = params.n_corners, len(params.dofs)
    try:
        law = law_of(controller, n_c, n_d)
        estimates = law.estimates or delays
        table = delay_rows([*delays, *estimates])
    except (UnsupportedControllerError, UnsupportedDelayError):
        return None
    n = settings.n_periods + 1
    dist_kind, dist = compiled.disturbance_row(disturbance)
    _distinct, index = unique_roads(plant_roads(plant))
    limit = settings.force_limit_N
    return ExactLoop(
        n_periods=settings.n_periods, period=settings.control_period_s,
        m_addr=vehicle.model._address, d_addr=data._address, time_view=stepper._time,
        timestep=stepper._timestep, start=plant.start, qpos=data.qpos, qvel=data.qvel,
        qacc=data.qacc, actuator_force=data.actuator_force,
        act=np.array([c.actuator_id for c in vehicle.corners], dtype=np.int64),
        cq=np.array(vehicle.chassis_qpos_adr, dtype=np.int64),
        cv=np.array(vehicle.chassis_dof_adr, dtype=np.int64),
        wq=np.array([c.wheel_qpos_adr for c in vehicle.corners], dtype=np.int64),
        wv=np.array([c.wheel_dof_adr for c in vehicle.corners], dtype=np.int64),
        lever=np.ascontiguousarray(params.lever_arms()), road_ints=plant.tables.roads.ints,
        road_floats=plant.tables.roads.floats, road_heap=plant.tables.roads.heap,
        road_index=np.array(index, dtype=np.int64), delay_ints=table.ints,
        delay_floats=table.floats, delay_heap=table.heap,
        estimate_row=np.arange(len(delays), 2 * len(delays), dtype=np.int64),
        history=np.array([q.history_s for q in queues.queues]), times=np.zeros((n_c, n)),
        values=np.zeros((n_c, n)), cumulative=np.zeros((n_c, n)),
        length=np.zeros(n_c, dtype=np.int64),
        prune_len=np.full(n_c, _MIN_PRUNE_LEN, dtype=np.int64),
        pruned=np.zeros(n_c, dtype=np.int64), mirror_times=plant.times,
        mirror_values=plant.values, mirror_count=plant.count, law_kind=law.kind,
        law_corner=np.ascontiguousarray(law.corner),
        gain=np.ascontiguousarray(law.gain) if law.kind == LAW_FEEDBACK
        else np.zeros((n_c, 2 * (n_d + n_c))),
        j_pinv=np.ascontiguousarray(law.j_pinv) if law.kind == LAW_FEEDBACK
        else np.ones((n_d, n_c)), dist_kind=dist_kind,
        dist_params=np.array([*dist, 0.0, 0.0, 0.0][:3]),
        bounds=np.array([settings.max_displacement_m, settings.max_velocity_m_per_s,
                         settings.max_force_N, math.nan if limit is None else limit]),
        static_events=np.array(static_events, dtype=float), split=settings.split_at_jumps,
        max_step_s=stepper.max_step_s, kink_dofs=stepper._dofs, kink_coefs=stepper._coefs,
        kink_count=stepper._count, integrator=stepper._integrator, saved_q=stepper._saved_q,
        saved_v=stepper._saved_v, before=stepper._before, after=stepper._after,
    )  # fmt: skip


def plant_roads(plant) -> tuple:
    """The road under each corner, as the compiled plant was built with."""
    return plant.roads
