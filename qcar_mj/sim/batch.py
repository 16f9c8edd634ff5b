"""The batch engine: many runs of one vehicle stepped together, as replicas in one MjModel.

A sweep runs the same vehicle many times with other masses, coefficients, roads, delays
or gains. `run_batch` builds one MjModel holding every run as a replica of the vehicle
file (`qcar_mj.sim.replicas.replica_model`: the file's own MjSpec, each replica with its
own masses and coefficients applied as `qcar_mj.vehicle.model.load_vehicle` applies
overrides, read back and checked after compiling), and steps them together: one compiled
passive callback for all replicas (`qcar_mj.vehicle.plant`), one compiled loop per block of
control periods that measures every replica (`qcar_mj.sim.periods.measure`, as the
single-run driver does), runs its controller (the compiled laws of
`qcar_mj.controllers.laws`), pushes the command into its delay queues (ring buffers,
`qcar_mj.inputs.delay_ring`) and calls MuJoCo's C functions directly. A replica is a
vehicle: quarter, half and full cars all work. A replica that diverges is parked (its
forces off, its state at rest) and reported as diverged at that instant, with the
quantity, exactly as the single-car driver words it; the others go on.

Exactness (what differs from the exact single-car driver `qcar_mj.sim.simulate`). The
single-car driver ends steps at every force jump of the delayed actuator, at road and
delay breakpoints, and (`qcar_mj.sim.stepping`) at every damper kink it locates. A batch
cannot end a step for one replica only, so it never splits a step (which is also what
keeps it close to MuJoCo's native-spring speed). Instead:

- the delayed force over each step is applied as the force **linear in time with the
  same impulse and first moment** as the exact piecewise-constant force
  (`qcar_mj.inputs.delay_ring.force_pieces`, `linear_force`: both moments computed
  exactly from the pieces between the arrivals of the pushes). RK4 integrates a force
  linear in time exactly, so each step changes velocity and position as the staircase
  would, up to the spring coupling within the step (third order in h). Holding the mean
  force instead (exact impulse only) put the position off by up to Δu h² / (8 m) per
  jump and disagreed with the exact driver by 2 % on an unstable H∞ run; the linear
  force by 6.5e-6. The force is applied by the passive callback along the suspension
  tendon's coefficients (the batch model has no tendons or motors: `qcar_mj.sim.replicas`);
- the recorded accelerations are those at the sample instant with the force just after
  it, as the exact driver records them: MuJoCo's first RK4 stage gives them with the
  step's initial linear force, and the difference M⁻¹ Jᵀ (u(t⁺) - α) is added
  (``mj_solveM``);
- a damper kink (d' = 0 inside a step), a unilateral tyre's lift-off or touch-down and a
  road or delay breakpoint inside a step are stepped across: RK4 loses its order there,
  as it does in the exact driver with ``locate_damper_kinks = false``.

The differences this makes are measured, on every bundled scenario with every controller,
by ``scripts/bench_sweep.py --agreement`` (the README's table); a test checks a small
batch. With no delay, no damper asymmetry and no road breakpoint the batch gives the
single-car driver's numbers to rounding.

Harmonic sums. `run_batch_harmonics` also accumulates, per replica and over a window of
its control instants, Σ y, Σ y cos ωt, Σ y sin ωt and Σ y² of a few signals
(`qcar_mj.analysis.batch_harmonics`: deflection, tyre deflection, sprung acceleration,
dynamic tyre load per corner, each chassis dof's acceleration), read at the same place and
with the same values as the metrics: a steady-state sine fit (`qcar_mj.studies.response`)
or a window's mean square (`qcar_mj.analysis.spectral_ride`) without a trajectory, in
memory that does not grow with the run. Without it nothing changes (`run_batch`'s numbers
are the same bit for bit; a test compares them).

MuJoCo's position stage. Replicas whose joints are all slide joints (the quarter car) keep
what MuJoCo's position stage computes (motion axes, mass matrix and its factor) constant:
it is computed once, and every evaluation after it skips the stage (RK4 by
`qcar_mj.sim.runge_kutta.rk4_step`, MuJoCo's RK4 written out with that skip; Euler and
implicit from the skipping evaluation). That halves MuJoCo's part of a car-step, and the
results are the same bit for bit as with every stage evaluated (tests, for each
integrator). Half and full cars (hinge joints) evaluate every stage, with MuJoCo's own RK4.

Determinism. Every replica's arithmetic is its own (MuJoCo's per-body pipeline, the
per-corner laws and queues, per-replica metrics): the result of a run does not depend on
the other runs in its batch, on its place in it, or on the process that ran it (a test
checks batches of different sizes and orders bit for bit).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import mujoco
import numba
import numpy as np

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)
from qcar_mj.analysis.batch_harmonics import accumulate_harmonics, new_harmonic_sums
from qcar_mj.analysis.batch_metrics import (
    CORNER_SIGNALS,
    MetricLayout,
    accumulate,
    growth_ratio_from_row,
    metrics_from_row,
    tyre_rows,
    weighting_matrices,
)
from qcar_mj.analysis.result import RunResult, max_travel_m
from qcar_mj.analysis.verdict import judge
from qcar_mj.controllers.base import Controller
from qcar_mj.controllers.entry import ControllerEntry
from qcar_mj.controllers.laws import LAW_SMC, N_SMC_INTERNALS, LawParams, corner_law
from qcar_mj.controllers.registry import entries, law_of
from qcar_mj.errors import InputError
from qcar_mj.inputs.delay import DelayProfile
from qcar_mj.inputs.delay_kernel import DelayTable, delay_rows, delay_value
from qcar_mj.inputs.delay_ring import (
    MAX_PIECES,
    antiderivative,
    force_pieces,
    last_at_or_before,
    linear_force,
    ring_length,
    ring_push,
    start_index,
)
from qcar_mj.inputs.road_kernel import KIND_PYTHON, RoadTable, evaluate_all, road_rows, run_span_s
from qcar_mj.inputs.roads import Road
from qcar_mj.inputs.tracks import CornerRoads
from qcar_mj.sim.borrow import borrowed
from qcar_mj.sim.periods import first_beyond, measure
from qcar_mj.sim.replicas import replica_model
from qcar_mj.sim.runge_kutta import (
    STAGE_NONE,
    STAGE_POS,
    RungeKuttaWork,
    StepArrays,
    new_work,
    no_work,
    position_stage_is_constant,
    rk4_step,
    step_arrays,
)
from qcar_mj.sim.settings import InitialState, SimSettings
from qcar_mj.sim.simulate import divergence_message
from qcar_mj.sim.stepping import INTEGRATOR_CODES
from qcar_mj.vehicle import cabi, callbacks, plant
from qcar_mj.vehicle.disturbance import Disturbance, NoDisturbance
from qcar_mj.vehicle.model import (
    INTEGRATORS,
)
from qcar_mj.vehicle.params import VehicleParams

__all__ = [
    "BatchRun",
    "check_batchable",
    "run_batch",
    "run_batch_harmonics",
]

#: Control periods per compiled call: between calls Python may take a Ctrl-C.
PERIODS_PER_CALL = 500

# Replica status codes.
RUNNING, COMPLETED, DIVERGED_STATE, DIVERGED_FORCE = range(4)


@dataclasses.dataclass(frozen=True, eq=False)
class BatchRun:
    """One run of a batch, resolved (SI units).

    Attributes
    ----------
    params
        the plant's parameters (the model file's with the run's overrides).
    roads
        the road under each corner (`qcar_mj.inputs.tracks.corner_roads`).
    delays
        the actuator delay of each corner.
    controller
        the run's controller, built as for a single run (`make_controller`);
        its array law is used.
    settings
        duration, rates, timestep, integrator, limits and bounds.
    disturbance
        F_l on the sprung mass at each corner.
    metrics_window_s
        the metrics window, None for the whole run.
    scenario
        the scenario's name, for the result.
    initial_state
        the deviations from the static equilibrium at t = 0 (at rest by default).
    """

    params: VehicleParams
    roads: CornerRoads
    delays: tuple[DelayProfile, ...]
    controller: Controller
    settings: SimSettings
    disturbance: Disturbance = dataclasses.field(default_factory=NoDisturbance)
    metrics_window_s: tuple[float | None, float | None] | None = None
    scenario: str = ""
    initial_state: InitialState = dataclasses.field(default_factory=InitialState)


# ----------------------------------------------------------------------------- the loop


class BatchLayout(NamedTuple):
    """Where the replicas are: chassis qpos/dof addresses (R, D), wheel qpos/dof
    addresses (R, C), the lever arms (C, D); per corner row g (replica r, corner c,
    g = r C + c) its sprung dofs and lever arms (G, 3), their count (G,), its delay and
    delay-estimate rows (G,)."""

    cq: np.ndarray
    cv: np.ndarray
    wq: np.ndarray
    wv: np.ndarray
    lever: np.ndarray
    sprung_dof: np.ndarray
    sprung_coef: np.ndarray
    n_sprung: np.ndarray
    delay_row: np.ndarray
    estimate_row: np.ndarray


class BatchLaw(NamedTuple):
    """The replicas' compiled law: its kind, per corner row g its parameters (G, W), per
    replica the gain (R, C, n) and J⁺ (R, D, C)."""

    kind: int
    corner: np.ndarray
    gain: np.ndarray
    j_pinv: np.ndarray


class BatchState(NamedTuple):
    """Per replica: status (R, 4) (code, quantity group, corner, instant k), the value a
    divergence passed (R,), the rows accumulated (R,); the bounds (R, 4): |z| (m), |ż|
    (m/s), |u| (N), the force limit (N, NaN for none); the parked flag (R,) the plant
    reads (`qcar_mj.vehicle.plant.PlantTables.active`)."""

    status: np.ndarray
    status_value: np.ndarray
    n_rows: np.ndarray
    bounds: np.ndarray
    active: np.ndarray


class BatchForces(NamedTuple):
    """Per corner row (G,): the command u, after the limit, the force just after the
    step start, and the step's linear force alpha + beta (t - start) the plant applies;
    the step start (1,); the acceleration correction's input and output (nv,)."""

    u_cmd: np.ndarray
    u_lim: np.ndarray
    u_start: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    start: np.ndarray
    corr_in: np.ndarray
    corr_out: np.ndarray


class BatchMetrics(NamedTuple):
    """The accumulators (R, width), the tyre rows (R, C, 4) and the weighting filters'
    matrices (`qcar_mj.analysis.batch_metrics`); the harmonic sums (R, S, 4) and their
    windows (R, 3) (`qcar_mj.analysis.batch_harmonics`; windows of shape (0, 3): none)."""

    acc: np.ndarray
    tyre: np.ndarray
    mats: np.ndarray
    vecs: np.ndarray
    harmonics: np.ndarray
    harmonic_spec: np.ndarray


class BatchScratch(NamedTuple):
    """The loop's work space, fresh for each call (`new_scratch`): per corner the
    measured zs, ż_s, z_u, ż_u (C,); per replica and corner the road (R, C) and its rate;
    the measurements of every corner row (4, G); the chassis rates (D,); the SMC's
    internals; each road row's value (roads, 2); per delay row the window's start, its
    push, the first push of the step and the step's force pieces (`MAX_PIECES`); a
    replica's metric inputs (C, 6) and (max(D, 1),), the metrics' work space and the
    chassis accelerations (D,)."""

    zs: np.ndarray
    zs_dot: np.ndarray
    zu: np.ndarray
    zu_dot: np.ndarray
    zr: np.ndarray
    zr_dot: np.ndarray
    meas: np.ndarray
    q_dot: np.ndarray
    internals: np.ndarray
    road_value: np.ndarray
    window_at: np.ndarray
    window_index: np.ndarray
    first_index: np.ndarray
    piece_count: np.ndarray
    piece_index: np.ndarray
    piece_w0: np.ndarray
    piece_w1: np.ndarray
    corner_values: np.ndarray
    dof_values: np.ndarray
    metric_scratch: np.ndarray
    dof_acc: np.ndarray


def new_scratch(n_rep: int, n_corners: int, n_dofs: int, n_roads: int,
                n_delays: int) -> BatchScratch:  # fmt: skip
    """A fresh `BatchScratch` for ``n_rep`` replicas of ``n_corners`` and ``n_dofs``."""
    n_g = n_rep * n_corners
    n_metric_dofs = 0 if (n_corners == 1 and n_dofs == 1) else n_dofs
    return BatchScratch(
        np.empty(n_corners), np.empty(n_corners), np.empty(n_corners), np.empty(n_corners),
        np.empty((n_rep, n_corners)), np.empty((n_rep, n_corners)), np.empty((4, n_g)),
        np.empty(n_dofs), np.zeros(N_SMC_INTERNALS), np.empty((n_roads, 2)),
        np.empty(n_delays), np.empty(n_delays, dtype=np.int64),
        np.empty(n_delays, dtype=np.int64), np.empty(n_delays, dtype=np.int64),
        np.empty((n_delays, MAX_PIECES), dtype=np.int64), np.empty((n_delays, MAX_PIECES)),
        np.empty((n_delays, MAX_PIECES)), np.empty((n_corners, 6)),
        np.empty(max(n_metric_dofs, 1)), np.empty(16 + CORNER_SIGNALS * n_corners + 2 * n_dofs),
        np.empty(n_dofs),
    )  # fmt: skip


@numba.njit(cache=True, nogil=True)
def _park(r: int, layout: BatchLayout, qpos: np.ndarray, qvel: np.ndarray,
          active: np.ndarray) -> None:  # fmt: skip
    """A diverged replica: its forces off, its state at rest."""
    active[r] = 0
    for j in range(layout.cq.shape[1]):
        qpos[layout.cq[r, j]] = 0.0
        qvel[layout.cv[r, j]] = 0.0
    for c in range(layout.wq.shape[1]):
        qpos[layout.wq[r, c]] = 0.0
        qvel[layout.wv[r, c]] = 0.0


@numba.njit(cache=True, nogil=True)
def _run_periods(
    k_begin: int, k_end: int, n_periods: int, period: float, n_sub: int, integrator: int,
    m_ptr: int, d_ptr: int, step: StepArrays, layout: BatchLayout, law: BatchLaw,
    roads: RoadTable,
    road_index: np.ndarray, delays: DelayTable, values: np.ndarray, cumulative: np.ndarray,
    state: BatchState, forces: BatchForces, metrics: BatchMetrics, scratch: BatchScratch,
    skip_stage: int, rk: RungeKuttaWork,
) -> int:  # fmt: skip
    """Step control periods k_begin .. k_end - 1 (module docstring); returns the next k.

    ``skip_stage``: the stage MuJoCo's evaluations skip (`qcar_mj.sim.runge_kutta`:
    ``STAGE_POS`` when the position stage is constant and done, then RK4 is
    `rk4_step` with ``rk`` its work space; ``STAGE_NONE`` otherwise, RK4 MuJoCo's own).
    ``step``: the data's time, qpos, qvel, qacc (and warm start) arrays.

    The queues are ring buffers (`qcar_mj.inputs.delay_ring`: ``values``, ``cumulative``
    (L, G)) and the metrics accumulate as the run goes (`qcar_mj.analysis.batch_metrics`),
    so memory does not grow with the run; what depends only on a road or a delay profile
    (the road's height, the delay's pieces) is computed once per row, not per corner.
    """
    # The caller holds every array for the call, work space included: borrowed views take
    # no references (`qcar_mj.sim.borrow`; each passed or unpacked tuple of arrays, and
    # each array the kernel allocated and hands to a function, otherwise costs an atomic
    # increment and decrement per array: allocated here, the work space took about 9 %
    # of a car-step in such pairs).
    (step, layout, law, roads, road_index, delays, values, cumulative, state, forces, metrics,
     scratch, rk) = borrowed((step, layout, law, roads, road_index, delays, values, cumulative,
                              state, forces, metrics, scratch, rk))  # fmt: skip
    time_view, qpos, qvel, qacc = step.time, step.qpos, step.qvel, step.qacc
    n_rep, n_dofs = layout.cq.shape
    n_corners = layout.lever.shape[0]
    n_g = layout.delay_row.shape[0]
    n_delays = delays.ints.shape[0]
    lever = layout.lever
    h = period / n_sub
    mp = cabi.as_pointer(m_ptr)
    dp = cabi.as_pointer(d_ptr)
    status, status_value, n_rows, bounds, active = state
    u_cmd, u_lim, u_start, alpha, beta, start, corr_in, corr_out = forces
    (zs, zs_dot, zu, zu_dot, zr, zr_dot, meas, q_dot, internals, road_value, window_at,
     window_index, first_index, piece_count, piece_index, piece_w0, piece_w1, corner_values,
     dof_values, metric_scratch, dof_acc) = scratch  # fmt: skip
    ring = values.shape[0]
    n_metric_dofs = 0 if (n_corners == 1 and n_dofs == 1) else n_dofs
    with_harmonics = metrics.harmonic_spec.shape[0] > 0
    k = k_begin
    while k < k_end:
        t = k * period
        time_view[0] = t
        evaluate_all(t, roads, road_value)
        if law.kind == LAW_SMC:
            i_t = last_at_or_before(k, t, period, ring)
            for e in range(n_delays):
                window = delay_value(t, e, delays, False)
                window_at[e] = t - window if window != 0.0 else math.nan
                if window != 0.0:
                    window_index[e] = last_at_or_before(k, t - window, period, ring)
        for r in range(n_rep):
            if active[r] == 0:
                continue
            base = r * n_corners
            measure(qpos, qvel, layout.cq[r], layout.cv[r], layout.wq[r], layout.wv[r], lever,
                    zs, zs_dot, zu, zu_dot)  # fmt: skip
            for c in range(n_corners):
                g = base + c
                meas[0, g], meas[1, g], meas[2, g], meas[3, g] = zs[c], zu[c], zs_dot[c], zu_dot[c]
                zr[r, c] = road_value[road_index[g], 0]
                zr_dot[r, c] = road_value[road_index[g], 1]
            group, corner, value = first_beyond(zs, zu, zs_dot, zu_dot, bounds[r, 0],
                                                bounds[r, 1])  # fmt: skip
            if group >= 0:
                status_value[r] = value
                status[r, 0], status[r, 1], status[r, 2], status[r, 3] = (
                    DIVERGED_STATE, group, corner, k,
                )  # fmt: skip
                _park(r, layout, qpos, qvel, active)
                continue
            for j in range(n_dofs):
                q_dot[j] = qvel[layout.cv[r, j]]
            for c in range(n_corners):
                g = base + c
                u_integral = 0.0
                if law.kind == LAW_SMC:
                    e = layout.estimate_row[g]
                    if window_at[e] == window_at[e]:  # a window of nonzero length
                        u_integral = antiderivative(g, k, i_t, t, period, values, cumulative) - (
                            antiderivative(g, k, window_index[e], window_at[e], period, values,
                                           cumulative)
                        )  # fmt: skip
                u_cmd[g] = corner_law(law.kind, c, law.corner[g], zs, zs_dot, zu, zu_dot, zr[r],
                                      q_dot, u_integral, 0.0, 0.0, law.gain[r], law.j_pinv[r],
                                      internals)  # fmt: skip
            bad = -1
            for c in range(n_corners):
                if not abs(u_cmd[base + c]) <= bounds[r, 2]:
                    bad = c
                    status_value[r] = u_cmd[base + c]
                    break
            if bad >= 0:
                status[r, 0], status[r, 1], status[r, 2], status[r, 3] = (
                    DIVERGED_FORCE, 4, bad, k,
                )  # fmt: skip
                _park(r, layout, qpos, qvel, active)
                continue
            limit = bounds[r, 3]
            for c in range(n_corners):  # (a parked replica keeps its last, unused, entries)
                u = u_cmd[base + c]
                if limit == limit:  # a force limit is set
                    u = min(max(u, -limit), limit)
                u_lim[base + c] = u
        ring_push(k, period, u_lim, values, cumulative)
        n_pushed = k + 1
        for s in range(n_sub):
            a = t + s * h
            b = t + period if s == n_sub - 1 else a + h
            if s > 0:
                time_view[0] = a
            start[0] = a
            for e in range(n_delays):
                if s == 0:
                    first_index[e] = start_index(n_pushed, a, e, delays, period, ring)
                piece_count[e] = force_pieces(n_pushed, a, b, e, delays, period, ring,
                                              piece_index[e], piece_w0[e], piece_w1[e])  # fmt: skip
            for g in range(n_g):
                if active[g // n_corners] == 0:
                    alpha[g] = beta[g] = 0.0
                    continue
                e = layout.delay_row[g]
                if s == 0:
                    i = first_index[e]
                    u_start[g] = values[i & (ring - 1), g] if i >= 0 else 0.0
                i0_moment = 0.0
                i1_moment = 0.0
                for m in range(piece_count[e]):
                    i = piece_index[e, m]
                    value = values[i & (ring - 1), g] if i >= 0 else 0.0
                    i0_moment += value * piece_w0[e, m]
                    i1_moment += value * piece_w1[e, m]
                alpha[g], beta[g] = linear_force(i0_moment, i1_moment, b - a)
            cabi.mj_forwardSkip(mp, dp, skip_stage, 0)  # (STAGE_NONE, 0): mj_forward
            if s == 0:
                for i in range(corr_in.shape[0]):
                    corr_in[i] = 0.0
                for g in range(n_g):
                    if active[g // n_corners] == 0:
                        continue
                    du = u_start[g] - alpha[g]
                    if du != 0.0:
                        for j in range(layout.n_sprung[g]):
                            corr_in[layout.sprung_dof[g, j]] += layout.sprung_coef[g, j] * du
                        corr_in[layout.wv[g // n_corners, g % n_corners]] -= du
                cabi.mj_solveM(mp, dp, cabi.as_pointer(corr_out.ctypes.data),
                               cabi.as_pointer(corr_in.ctypes.data), 1)
                for r in range(n_rep):
                    if active[r] == 0:
                        continue
                    base = r * n_corners
                    for c in range(n_corners):
                        g = base + c
                        zs_ddot = 0.0
                        for j in range(n_dofs):
                            dof = layout.cv[r, j]
                            term = lever[c, j] * (qacc[dof] + corr_out[dof])
                            zs_ddot = term if j == 0 else zs_ddot + term
                        corner_values[c, 0] = meas[0, g] - meas[1, g]
                        corner_values[c, 1] = meas[1, g] - zr[r, c]
                        corner_values[c, 2] = zs_ddot
                        corner_values[c, 3] = u_start[g]
                        corner_values[c, 4] = u_cmd[g]
                        corner_values[c, 5] = meas[3, g] - zr_dot[r, c]
                    for j in range(n_metric_dofs):
                        dof = layout.cv[r, j]
                        dof_values[j] = qacc[dof] + corr_out[dof]
                    accumulate(metrics.acc[r], k, t, n_periods + 1, n_corners, n_metric_dofs,
                               corner_values, dof_values, metrics.tyre[r], metrics.mats,
                               metrics.vecs, metric_scratch)  # fmt: skip
                    if with_harmonics:
                        for j in range(n_dofs):
                            dof = layout.cv[r, j]
                            dof_acc[j] = qacc[dof] + corr_out[dof]
                        accumulate_harmonics(metrics.harmonics[r], metrics.harmonic_spec[r], k,
                                             t, corner_values, metrics.tyre[r], dof_acc)
                    n_rows[r] = k + 1
                if k == n_periods:
                    break
            if integrator == 0 and skip_stage == STAGE_POS:
                rk4_step(m_ptr, d_ptr, step, h, skip_stage, rk)
            elif integrator == 0:
                cabi.mj_RungeKutta(mp, dp, 4)
            elif integrator == 1:
                cabi.mj_Euler(mp, dp)
            else:
                cabi.mj_implicit(mp, dp)
        if k == n_periods:
            for r in range(n_rep):
                if active[r] != 0:
                    status[r, 0] = COMPLETED
            return k + 1
        k += 1
    return k


# ----------------------------------------------------------------------------- running


def _key(obj: Road | DelayProfile) -> str:
    return json.dumps(obj.describe(), sort_keys=True, default=repr)


def _check_same(runs: Sequence[BatchRun]) -> SimSettings:
    first = runs[0].settings
    for run in runs:
        s = run.settings
        shared = ("duration_s", "control_rate_hz", "timestep_s", "integrator")
        if any(getattr(s, f) != getattr(first, f) for f in shared):
            raise InputError("a batch's runs must share duration, rates, timestep and integrator")
        if run.controller.name != runs[0].controller.name:
            raise InputError("a batch's runs must share the controller")
    return first


def _entry_of(controller: Controller) -> ControllerEntry | None:
    return next((e for e in entries() if type(controller) is e.cls), None)


def check_batchable(controller: Controller, roads: Sequence[Road],
                    delays: Sequence[DelayProfile], disturbance: Disturbance,
                    n_corners: int, n_dofs: int) -> None:  # fmt: skip
    """Refuse what the batch engine cannot run: a controller without a compiled law (its
    entry's reason), a road or delay profile written in Python (no GIL in the batch's
    threads), a disturbance without a compiled row.

    Raises
    ------
    InputError
        naming the controller, road, delay or disturbance and why.
    """
    if law_of(controller, n_corners, n_dofs) is None:
        found = _entry_of(controller)
        why = (found.no_law_reason if found is not None and found.no_law_reason else
               "it is written in Python (or, for smc, has a reference signal)")  # fmt: skip
        raise InputError(f"controller '{controller.name}' cannot run in a batch: it has no "
                         f"compiled law ({why}); run it alone with qcar-mj run")  # fmt: skip
    for road in roads:
        if road.table_row((0.0, 0.0)).kind == KIND_PYTHON:
            name = getattr(road, "type_name", type(road).__name__)
            raise InputError(f"road type '{name}' is written in Python: the batch engine "
                             "evaluates compiled roads only (flat, bump, sine, step, csv, "
                             "iso8608)")  # fmt: skip
    for profile in delays:
        if profile.compiled_row() is None:
            raise InputError(f"delay profile {type(profile).__name__} is written in Python: the "
                             "batch engine reads compiled profiles only (none, constant, "
                             "sinusoidal, steps)")  # fmt: skip
    if not hasattr(disturbance, "row"):
        raise InputError(f"disturbance {disturbance!r} has no compiled row")


def run_batch(model: str | Path, runs: Sequence[BatchRun], *, threads: int = 1
              ) -> list[RunResult]:  # fmt: skip
    """Run ``runs`` together as replicas of ``model`` (module docstring).

    Parameters
    ----------
    model
        a bundled model name or an MJCF path, the file every run's parameters
        come from.
    runs
        the runs; they share the settings' duration, control rate, timestep and
        integrator, and the controller's kind.
    threads
        step the runs as this many batches in as many threads at once (the
        compiled loop releases the GIL); the results are the same whatever the count.

    Returns
    -------
    list[RunResult]
        One `RunResult` per run, in order (no trajectory: the metrics accumulate as
        the runs go).

    Raises
    ------
    InputError
        runs that cannot share a batch, or a controller, road, delay or
        disturbance the batch cannot run (`check_batchable`).
    cabi.CompiledUnavailableError
        the compiled callbacks cannot be used here.
    """
    if not runs:
        return []
    if threads > 1 and len(runs) > 1:
        size = math.ceil(len(runs) / threads)
        parts = [runs[i : i + size] for i in range(0, len(runs), size)]
        with concurrent.futures.ThreadPoolExecutor(max_workers=len(parts)) as pool:
            done = list(pool.map(lambda part: run_batch(model, part), parts))
        return [outcome for part in done for outcome in part]
    return _run_batch(model, runs, None)[0]


def run_batch_harmonics(model: str | Path, runs: Sequence[BatchRun],
                        windows: np.ndarray) -> tuple[list[RunResult], np.ndarray]:  # fmt: skip
    """`run_batch` that also accumulates each run's harmonic sums
    (`qcar_mj.analysis.batch_harmonics`).

    Parameters
    ----------
    model, runs
        as for `run_batch` (one thread).
    windows
        (R, 3) per run: ω (rad/s), the first and one past the last control instant
        k of its fit window.

    Returns
    -------
    tuple[list[RunResult], numpy.ndarray]
        The results, and the sums (R, 4 C + D, 4): Σ y, Σ y cos ω t, Σ y sin ω t, Σ y²
        of each signal (`qcar_mj.analysis.batch_harmonics.harmonic_signal_names`).
    """
    windows = np.ascontiguousarray(windows, dtype=float)
    if windows.shape != (len(runs), 3):
        raise InputError(f"harmonic windows: expected shape ({len(runs)}, 3), got "
                         f"{windows.shape}")  # fmt: skip
    results, sums = _run_batch(model, runs, windows)
    return results, sums


def _run_batch(model: str | Path, runs: Sequence[BatchRun], windows: np.ndarray | None
               ) -> tuple[list[RunResult], np.ndarray]:  # fmt: skip
    """The batch in this thread; harmonic sums if ``windows`` (R, 3) is given."""
    settings = _check_same(runs)
    base_params = runs[0].params
    n_corners, n_dofs = base_params.n_corners, len(base_params.dofs)
    for run in runs:
        check_batchable(run.controller, run.roads.roads, run.delays, run.disturbance,
                        n_corners, n_dofs)  # fmt: skip
    n_rep = len(runs)
    model_obj, index = replica_model(model, [run.params for run in runs])
    lever = np.ascontiguousarray(base_params.lever_arms())
    period = settings.control_period_s
    n_periods = settings.n_periods
    timestep = settings.timestep_s if settings.timestep_s is not None else float(
        model_obj.opt.timestep
    )  # fmt: skip
    n_sub = max(1, math.ceil(period / timestep - 1e-9))
    model_obj.opt.timestep = period / n_sub
    integrator = (settings.integrator or next(
        k for k, v in INTEGRATORS.items() if v == model_obj.opt.integrator)).lower()  # fmt: skip
    model_obj.opt.integrator = INTEGRATORS[integrator]

    # roads and delays, deduplicated by value
    road_keys: dict[str, int] = {}
    roads: list[Road] = []
    delay_keys: dict[str, int] = {}
    profiles: list[DelayProfile] = []

    # Runs of a sweep share their controller, road and delay objects: each distinct one
    # has its law built and its key written once (by identity: the runs hold them).
    keys: dict[int, str] = {}

    def key_of(obj: Road | DelayProfile) -> str:
        if id(obj) not in keys:
            keys[id(obj)] = _key(obj)
        return keys[id(obj)]

    def road_row(road: Road) -> int:
        key = key_of(road)
        if key not in road_keys:
            road_keys[key] = len(roads)
            roads.append(road)
        return road_keys[key]

    def delay_row(profile: DelayProfile) -> int:
        key = key_of(profile)
        if key not in delay_keys:
            delay_keys[key] = len(profiles)
            profiles.append(profile)
        return delay_keys[key]

    n_g = n_rep * n_corners
    corner_handles, bar_handles = [], []
    sprung_dof = np.zeros((n_g, 3), dtype=np.int64)
    sprung_coef = np.zeros((n_g, 3))
    n_sprung = np.zeros(n_g, dtype=np.int64)
    delay_of, estimate_of, road_of = (np.zeros(n_g, dtype=np.int64) for _ in range(3))
    cq = np.zeros((n_rep, n_dofs), dtype=np.int64)
    cv = np.zeros((n_rep, n_dofs), dtype=np.int64)
    wq = np.zeros((n_rep, n_corners), dtype=np.int64)
    wv = np.zeros((n_rep, n_corners), dtype=np.int64)
    bounds = np.zeros((n_rep, 4))
    laws = []
    laws_by_controller: dict[int, LawParams | None] = {}
    tyre = np.zeros((n_rep, n_corners, 4))  # W (N), k_f, b_f, unilateral: `tyre_rows`
    for r, (run, rep) in enumerate(zip(runs, index, strict=True)):
        if run.roads.corners != base_params.corner_names:
            raise InputError("a run's roads are for other corners than the model's")
        cq[r], cv[r] = rep.chassis_qpos, rep.chassis_dof
        s = run.settings
        bounds[r] = (s.max_displacement_m, s.max_velocity_m_per_s, s.max_force_N,
                     math.nan if s.force_limit_N is None else s.force_limit_N)  # fmt: skip
        if id(run.controller) not in laws_by_controller:
            laws_by_controller[id(run.controller)] = law_of(run.controller, n_corners, n_dofs)
        law = laws_by_controller[id(run.controller)]
        laws.append(law)
        estimates = law.estimates or run.delays
        tyre[r] = tyre_rows(run.params)
        for c in range(n_corners):
            g = r * n_corners + c
            handle = dataclasses.replace(rep.corners[c], replica=r,
                                         road=road_row(run.roads.roads[c]),
                                         disturbance=run.disturbance)  # fmt: skip
            corner_handles.append(handle)
            wq[r, c], wv[r, c] = handle.wheel_qpos_adr, handle.wheel_dof_adr
            road_of[g] = handle.road
            delay_of[g], estimate_of[g] = delay_row(run.delays[c]), delay_row(estimates[c])
            n_sprung[g] = len(handle.sprung)
            for j, (dof, coef) in enumerate(handle.sprung):
                sprung_dof[g, j], sprung_coef[g, j] = dof, coef
        bar_handles.extend(dataclasses.replace(b, replica=r) for b in rep.bars)
    if len({law.kind for law in laws}) != 1:
        raise InputError("a batch's runs must share the controller")

    end_s = settings.duration_s
    road_table = road_rows(roads, run_span_s(end_s, period)).table
    if np.any(road_table.ints[:, 0] == KIND_PYTHON):  # an ISO table too large to build
        raise InputError("an ISO 8608 road's table would exceed its size limit "
                         "(qcar_mj.inputs.iso8608.ISO_TABLE_MAX_NODES): run it alone")
    tables = plant.plant_tables(corner_handles, bar_handles, n_rep)
    delays = delay_rows(profiles).table

    data = mujoco.MjData(model_obj)
    for r, run in enumerate(runs):  # each replica from its own initial state
        q0, q0_dot, zu0, zu0_dot = run.initial_state.arrays(n_dofs, n_corners)
        data.qpos[cq[r]], data.qvel[cv[r]] = q0, q0_dot
        data.qpos[wq[r]], data.qvel[wv[r]] = zu0, zu0_dot
    n_metric_dofs = 0 if (n_corners == 1 and n_dofs == 1) else n_dofs
    acc = MetricLayout(n_corners, n_metric_dofs).new_rows(
        n_rep, [run.metrics_window_s for run in runs])  # fmt: skip
    mats, vecs = weighting_matrices(period)
    longest = max([p.max_delay_s for p in profiles] + [0.0]) + 2.0 * period
    ring = ring_length(longest, period)
    values = np.zeros((ring, n_g))
    cumulative = np.zeros((ring, n_g))
    layout = BatchLayout(cq, cv, wq, wv, lever, sprung_dof, sprung_coef, n_sprung, delay_of,
                         estimate_of)  # fmt: skip
    batch_law = BatchLaw(
        laws[0].kind, np.ascontiguousarray(np.concatenate([law.corner for law in laws])),
        np.ascontiguousarray(np.stack([law.gain for law in laws])),
        np.ascontiguousarray(np.stack([law.j_pinv for law in laws])),
    )  # fmt: skip
    state = BatchState(np.zeros((n_rep, 4), dtype=np.int64), np.zeros(n_rep),
                       np.zeros(n_rep, dtype=np.int64), bounds, tables.active)  # fmt: skip
    forces = BatchForces(*(np.zeros(n_g) for _ in range(5)), np.zeros(1),
                         np.zeros(model_obj.nv), np.zeros(model_obj.nv))  # fmt: skip
    harmonics = new_harmonic_sums(n_rep if windows is not None else 0, n_corners, n_dofs)
    spec = windows if windows is not None else np.zeros((0, 3))
    metrics = BatchMetrics(acc, tyre, mats, vecs, harmonics, spec)
    road_values = np.zeros((max(1, road_table.ints.shape[0]), 2))
    context = plant.passive_context(model_obj, tables, road_table, road_values,
                                    (forces.alpha, forces.beta, forces.start))  # fmt: skip
    code = INTEGRATOR_CODES[integrator]

    arrays = (step_arrays(data), layout, batch_law, road_table, road_of, delays, values,
              cumulative, state, forces, metrics)
    # A model of slide joints only keeps its position stage's results (`qcar_mj.sim.
    # runge_kutta`): computed once here, then every evaluation skips the stage.
    skip_stage = STAGE_POS if position_stage_is_constant(model_obj) else STAGE_NONE
    if skip_stage == STAGE_POS:
        mujoco.mj_fwdPosition(model_obj, data)
    rk = new_work(model_obj) if skip_stage == STAGE_POS else no_work()
    n_roads, n_delays = road_table.ints.shape[0], delays.ints.shape[0]
    # The loop is compiled (or loaded) first, by a call that steps nothing, and the passive
    # callback after it. A cold cache's first batch then compiles its own kernels while a
    # single-run driver in a parallel process (reproduce's parent) compiles the callback
    # and the laws and roads they share, and each takes the other's from numba's cache
    # instead of compiling it twice at the same time.
    _run_periods(0, 0, n_periods, period, n_sub, code, model_obj._address, data._address,
                 *arrays, new_scratch(n_rep, n_corners, n_dofs, n_roads, n_delays), skip_stage,
                 rk)  # fmt: skip
    with cabi.registered(data, passive=context):
        with callbacks.installed(data, passive=plant.passive_callback()):
            k = 0
            while k <= n_periods:
                k = _run_periods(
                    k, min(k + PERIODS_PER_CALL, n_periods + 1), n_periods, period, n_sub,
                    code, model_obj._address, data._address, *arrays,
                    new_scratch(n_rep, n_corners, n_dofs, n_roads, n_delays), skip_stage, rk,
                )  # fmt: skip
    del context

    results = []
    corners = base_params.corner_names
    suffixes = ["" if n_corners == 1 else f"_{c}" for c in corners]
    for r, run in enumerate(runs):
        n = int(state.n_rows[r])
        metrics_r = metrics_from_row(acc[r], corners, base_params.dofs)
        code_r = int(state.status[r, 0])
        diverged = code_r in (DIVERGED_STATE, DIVERGED_FORCE)
        at = quantity = None
        status_text = "completed"
        if diverged:
            at = int(state.status[r, 3]) * period
            quantity, status_text = divergence_message(
                int(state.status[r, 1]), suffixes[int(state.status[r, 2])],
                float(state.status_value[r]), at, run.settings,
            )  # fmt: skip
        elif code_r != COMPLETED:
            raise RuntimeError(f"batch: replica {r} neither completed nor diverged")
        growth = growth_ratio_from_row(acc[r], diverged)
        travel = max_travel_m(metrics_r)
        verdict = judge(status=status_text, diverged=diverged, growth_ratio=growth,
                        max_travel_m=travel)  # fmt: skip
        results.append(RunResult(
            scenario=run.scenario, controller=run.controller.name, metrics=metrics_r,
            verdict=verdict, status=status_text, samples=n, growth_ratio=growth,
            max_travel_m=travel, diverged_at_s=at, diverged_quantity=quantity,
        ))  # fmt: skip
    return results, harmonics
