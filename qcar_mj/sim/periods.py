"""The single-run driver's period loop, compiled: one implementation for every run.

`qcar_mj.sim.simulate.simulate` prepares a run and calls `run_periods` for blocks of
control periods. Each period [t_k, t_{k+1}]:

1. measure the state at t_k (z_s = J q by the lever arms, summed in order; the wheels)
   and stop at a divergence (`first_beyond`); evaluate the roads under the corners;
2. run the controller: its compiled law (`qcar_mj.controllers.laws.corner_law`, the
   SMC's ∫ u dv from the corner's queue over its delay estimate), or a controller written
   in Python through its C function pointer (``LAW_PYTHON``); stop at a force beyond its
   bound; limit the force if a limit is set; push it into each corner's delay queue
   (`qcar_mj.inputs.delay_queue`, which the control callback reads);
3. evaluate the model once at t_k (``mj_forward``, callbacks included) and record the
   row: state, accelerations, road, commands, the applied force u(t_k - h(t_k)), the
   delay and the disturbance;
4. integrate to t_{k+1} with MuJoCo (`qcar_mj.sim.stepping.advance`, which locates the
   damper kinks and tyre events), in steps that end exactly at the instants inside the
   period where the applied force jumps (`qcar_mj.inputs.delay_queue.jump_times`), the
   road's derivatives jump or the delay jumps (the static breakpoints), so that RK4
   never steps across a discontinuity and keeps its order.

The batch engine (`qcar_mj.sim.batch`) shares steps 1 and 2 (`measure`, `first_beyond`,
the laws) and keeps its own stepping of many replicas.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)
from qcar_mj.controllers.laws import LAW_PYTHON, LAW_SMC, N_SMC_INTERNALS, corner_law
from qcar_mj.inputs.delay_kernel import DelayTable, delay_value_called
from qcar_mj.inputs.delay_queue import (
    MAX_JUMPS_PER_INTERVAL,
    QueueState,
    jump_times,
    queue_integral,
    queue_push,
)
from qcar_mj.inputs.python_functions import call_python_law
from qcar_mj.inputs.road_kernel import RoadTable, evaluate_all
from qcar_mj.inputs.search import bisect_left, bisect_right, sort_in_place
from qcar_mj.sim.borrow import borrowed
from qcar_mj.sim.stepping import StepperState, advance
from qcar_mj.vehicle import cabi
from qcar_mj.vehicle.laws import disturbance_force_N

__all__ = [
    "EVENT_MERGE_TOLERANCE_S",
    "QUANTITIES",
    "STOP_DONE",
    "STOP_FORCE",
    "STOP_NONE",
    "STOP_PYTHON",
    "STOP_QUEUE",
    "STOP_STATE",
    "Bounds",
    "DriverLaw",
    "DriverRoads",
    "Layout",
    "Record",
    "first_beyond",
    "measure",
    "run_periods",
]

#: Event instants closer than this are merged (s): far below any physics timestep.
EVENT_MERGE_TOLERANCE_S = 1e-12
# Stop codes of the compiled loop.
STOP_NONE, STOP_STATE, STOP_FORCE, STOP_DONE, STOP_PYTHON, STOP_QUEUE = range(6)
#: The quantities a divergence names, by group of `first_beyond` (then the force).
QUANTITIES = ("zs", "zu", "zs_dot", "zu_dot", "u")


class Layout(NamedTuple):
    """Where one vehicle is in the data: chassis qpos/dof addresses (D,), wheel qpos/dof
    addresses (C,), actuator ids (C,), and the lever arms J (C, D) of z_s = J q."""

    cq: np.ndarray
    cv: np.ndarray
    wq: np.ndarray
    wv: np.ndarray
    act: np.ndarray
    lever: np.ndarray


class Bounds(NamedTuple):
    """Divergence bounds and the force limit (SI): |z| (m), |ż| (m/s), |u| (N); the
    actuator force limit (N, NaN for none)."""

    displacement: float
    velocity: float
    force: float
    limit: float


class DriverLaw(NamedTuple):
    """The controller for the loop: a ``LAW_*`` kind, its parameters (`LawParams`), the
    delay rows of its estimates (C,) and, for ``LAW_PYTHON``, the address of its step."""

    kind: int
    corner: np.ndarray
    gain: np.ndarray
    j_pinv: np.ndarray
    estimate_rows: np.ndarray
    python_address: int


class DriverRoads(NamedTuple):
    """The roads: the table, the row of each corner's road (C,), scratch (R, 2)."""

    table: RoadTable
    index: np.ndarray
    values: np.ndarray


class Record(NamedTuple):
    """What the loop writes (SI): the rows (N, width) of `qcar_mj.sim.simulate`'s layout,
    the internal signals (N, I, C), the measurement at the latest instant (read by a
    Python controller: zs, zs_dot, zu, zu_dot, zr, zr_dot (C,), q, q_dot (D,)), the
    commands u (C,) and u after the limit, and ``info`` (3,): a stop's group, corner and
    value."""

    rows: np.ndarray
    internal_rows: np.ndarray
    zs: np.ndarray
    zs_dot: np.ndarray
    zu: np.ndarray
    zu_dot: np.ndarray
    zr: np.ndarray
    zr_dot: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    u: np.ndarray
    u_limited: np.ndarray
    info: np.ndarray


@numba.njit(cache=True, inline="always")
def measure(qpos: np.ndarray, qvel: np.ndarray, cq: np.ndarray, cv: np.ndarray,
            wq: np.ndarray, wv: np.ndarray, lever: np.ndarray, zs: np.ndarray,
            zs_dot: np.ndarray, zu: np.ndarray, zu_dot: np.ndarray) -> None:  # fmt: skip
    """z_s = J q, ż_s = J q̇ at each corner's strut (summed from the first dof on) and the
    wheels' z_u, ż_u (m, m/s), into the (C,) arrays."""
    n_c, n_d = lever.shape
    for c in range(n_c):
        a = lever[c, 0] * qpos[cq[0]]
        b = lever[c, 0] * qvel[cv[0]]
        for j in range(1, n_d):
            a += lever[c, j] * qpos[cq[j]]
            b += lever[c, j] * qvel[cv[j]]
        zs[c], zs_dot[c] = a, b
        zu[c], zu_dot[c] = qpos[wq[c]], qvel[wv[c]]


@numba.njit(cache=True, inline="always")
def first_beyond(zs: np.ndarray, zu: np.ndarray, zs_dot: np.ndarray, zu_dot: np.ndarray,
                 displacement: float, velocity: float) -> tuple[int, int, float]:  # fmt: skip
    """The first quantity beyond its bound (NaN included): positions (z_s, then z_u)
    against ``displacement`` (m), then velocities against ``velocity`` (m/s); (group,
    corner, value) with group an index of `QUANTITIES`, or (-1, -1, 0) if none."""
    for group in range(4):
        bound = displacement if group < 2 else velocity
        values = zs if group == 0 else (zu if group == 1 else (zs_dot if group == 2 else zu_dot))
        for c in range(values.shape[0]):
            value = values[c]
            if not -bound <= value <= bound:
                return group, c, value
    return -1, -1, 0.0


@numba.njit(cache=True)
def run_periods(
    k_begin: int, k_end: int, n_periods: int, period: float, m_addr: int, d_addr: int,
    qacc: np.ndarray, actuator_force: np.ndarray, layout: Layout, bounds: Bounds,
    law: DriverLaw, roads: DriverRoads, delays: DelayTable, queues: QueueState,
    static_events: np.ndarray, split: bool, max_step_s: float, integrator: int,
    stepper: StepperState, disturbance_kind: int, disturbance_params: np.ndarray,
    record: Record,
) -> tuple[int, int]:  # fmt: skip
    """Periods k_begin .. k_end - 1 (module docstring). Returns (next k, stop code); a
    stop's group, corner and value are in ``record.info``."""
    # The caller holds every array for the call: borrowed views take no references.
    (qacc, actuator_force, layout, law, roads, delays, queues, static_events, stepper,
     disturbance_params, record) = borrowed((qacc, actuator_force, layout, law, roads, delays,
                                             queues, static_events, stepper,
                                             disturbance_params, record))  # fmt: skip
    qpos, qvel = stepper.qpos, stepper.qvel
    cq, cv, wq, wv, act, lever = layout
    n_c, n_d = lever.shape
    zs, zs_dot, zu, zu_dot, zr, zr_dot = (record.zs, record.zs_dot, record.zu, record.zu_dot,
                                          record.zr, record.zr_dot)  # fmt: skip
    q, q_dot, u, u_lim, info = record.q, record.q_dot, record.u, record.u_limited, record.info
    internals = np.zeros(N_SMC_INTERNALS)
    found = np.empty(MAX_JUMPS_PER_INTERVAL)
    k = k_begin
    while k < k_end:
        t_k = k * period
        stepper.time[0] = t_k
        for j in range(n_d):
            q[j] = qpos[cq[j]]
            q_dot[j] = qvel[cv[j]]
        measure(qpos, qvel, cq, cv, wq, wv, lever, zs, zs_dot, zu, zu_dot)
        group, corner, value = first_beyond(zs, zu, zs_dot, zu_dot, bounds.displacement,
                                            bounds.velocity)  # fmt: skip
        if group >= 0:
            info[0], info[1], info[2] = group, corner, value
            return k, STOP_STATE
        evaluate_all(t_k, roads.table, roads.values)
        for c in range(n_c):
            zr[c] = roads.values[roads.index[c], 0]
            zr_dot[c] = roads.values[roads.index[c], 1]
        info[1] = k  # the period a Python function or the queue fails in
        if stepper.python_error[0]:
            return k, STOP_PYTHON
        if law.kind == LAW_PYTHON:
            if call_python_law(law.python_address, k) != 0 or stepper.python_error[0]:
                return k, STOP_PYTHON
        else:
            for c in range(n_c):
                u_integral = 0.0
                if law.kind == LAW_SMC:
                    window = delay_value_called(t_k, law.estimate_rows[c], delays, np.bool_(False))
                    u_integral = queue_integral(queues, c, t_k, window)
                u[c] = corner_law(law.kind, c, law.corner[c], zs, zs_dot, zu, zu_dot, zr, q_dot,
                                  u_integral, 0.0, 0.0, law.gain, law.j_pinv,
                                  internals)  # fmt: skip
                if law.kind == LAW_SMC:
                    for i in range(N_SMC_INTERNALS):
                        record.internal_rows[k, i, c] = internals[i]
            if stepper.python_error[0]:  # a delay estimate written in Python failed
                return k, STOP_PYTHON
        for c in range(n_c):
            if not abs(u[c]) <= bounds.force:
                info[0], info[1], info[2] = 4, c, u[c]
                return k, STOP_FORCE
        limit = bounds.limit
        for c in range(n_c):
            u_lim[c] = u[c] if limit != limit else min(max(u[c], -limit), limit)
        for c in range(n_c):
            queue_push(queues, c, t_k, u_lim[c])
        stepper.start[0] = t_k
        cabi.mj_forward(cabi.as_pointer(m_addr), cabi.as_pointer(d_addr))
        if stepper.python_error[0]:
            return k, STOP_PYTHON
        if queues.error[0]:
            return k, STOP_QUEUE
        row = record.rows[k]
        row[0] = t_k
        col = 1
        for j in range(n_d):
            row[col + j] = q[j]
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
            row[col + 8 * n_c + c] = delay_value_called(t_k, c, delays, np.bool_(False))
            force = 0.0
            if disturbance_kind != 0:
                force = disturbance_force_N(disturbance_kind, disturbance_params[0],
                                            disturbance_params[1], disturbance_params[2],
                                            t_k, zs_dot[c] - zu_dot[c])  # fmt: skip
            row[col + 9 * n_c + c] = force
        if stepper.python_error[0]:  # the row's delay, written in Python, failed
            return k, STOP_PYTHON
        if k == n_periods:
            return k + 1, STOP_DONE
        t_next = (k + 1) * period
        n_events = np.int64(0)  # not a literal 0: numba compiled jump_times twice for it
        if split:
            lo = bisect_right(static_events, 0, static_events.size,
                              t_k + EVENT_MERGE_TOLERANCE_S)  # fmt: skip
            hi = bisect_left(static_events, 0, static_events.size,
                             t_next - EVENT_MERGE_TOLERANCE_S)  # fmt: skip
            if hi - lo > found.size:
                raise ValueError("driver: more breakpoints in one control period than "
                                 "MAX_JUMPS_PER_INTERVAL")  # fmt: skip
            for i in range(lo, hi):
                found[n_events] = static_events[i]
                n_events += 1
            for c in range(n_c):
                n_events = jump_times(queues, c, t_k, t_next, c, delays, found, n_events)
        segment_start = t_k
        first = True
        if n_events:
            sort_in_place(found, np.int64(0), n_events)  # not a literal 0: one compile
            candidates = found[:n_events]
            last = t_k
            for event in candidates:
                if (event - last > EVENT_MERGE_TOLERANCE_S
                        and t_next - event > EVENT_MERGE_TOLERANCE_S):  # fmt: skip
                    advance(m_addr, d_addr, segment_start, event, max_step_s, stepper,
                            roads.table, integrator if first else -1)  # fmt: skip
                    first = False
                    segment_start = event
                    last = event
        advance(m_addr, d_addr, segment_start, t_next, max_step_s, stepper, roads.table,
                integrator if first else -1)  # fmt: skip
        if stepper.python_error[0]:
            return k + 1, STOP_PYTHON
        if queues.error[0]:
            return k + 1, STOP_QUEUE
        k += 1
    return k, STOP_NONE
