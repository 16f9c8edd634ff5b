"""MuJoCo's RK4 step with its stage evaluations able to skip the position stage.

`mj_RungeKutta(m, d, 4)` evaluates its three later stages with a full
``mj_forwardSkip(m, d, mjSTAGE_NONE, 1)``: kinematics, centres of mass, the mass matrix
and its factor, every stage. In a model whose joints are all slide joints and that has
no tendons, actuators, flexes, contacts or constraints (the batch engine's quarter-car
replicas, `qcar_mj.sim.replicas`), nothing the velocity and acceleration stages read
from the position stage changes with the positions: the bodies never rotate, so the
motion axes (``cdof``) are fixed, the mass matrix is the constant Σ m axisᵀ axis
(MuJoCo's composite-inertia sums touch the masses only through products with zero
angular parts) and the bias forces are zero. The position stage computed once is then
valid for every later state, and `rk4_step` evaluates the stages with
``mj_forwardSkip(m, d, mjSTAGE_POS, 1)``: MuJoCo's own velocity stage (its passive
callback included), actuation and acceleration, about half of a stage's cost
(`scripts/bench_sweep.py`).

`rk4_step` is MuJoCo 4.0's `mj_RungeKutta` for N = 4 written out, operation for
operation (its Butcher tableau, the sums in its order, ``mj_integratePos`` for scalar
joints and ``mj_advance``'s final update, ``qacc`` and ``qacc_warmstart`` left as it
leaves them), so that with ``skip_stage = mjSTAGE_NONE`` it gives MuJoCo's numbers bit
for bit, and with ``mjSTAGE_POS`` on a model that `position_stage_is_constant` accepts
it gives them too. `tests/test_runge_kutta.py` compares every array of mjData after each
of 400 steps with MuJoCo's own (a MuJoCo release that changes its RK4 fails it), shows
that a hinge-jointed model changes when the stage is skipped (which is why the check
exists), and runs the batch both ways.
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numba
import numpy as np

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)
from qcar_mj.vehicle import cabi

__all__ = [
    "STAGE_NONE",
    "STAGE_POS",
    "RungeKuttaWork",
    "StepArrays",
    "new_work",
    "no_work",
    "position_stage_is_constant",
    "rk4_step",
    "step_arrays",
]

#: ``mjtStage`` values for ``mj_forwardSkip``: evaluate every stage / skip the position stage.
STAGE_NONE = int(mujoco.mjtStage.mjSTAGE_NONE)
STAGE_POS = int(mujoco.mjtStage.mjSTAGE_POS)

# MuJoCo's RK4 tableau (engine_forward.c: RK4_A, RK4_B).
_A = np.array([0.5, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0])
_B = np.array([1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0])


def position_stage_is_constant(model: mujoco.MjModel) -> bool:
    """Whether the position stage's results that the later stages read do not depend on
    the positions (module docstring): only slide joints; no tendons, actuators, flexes
    or sensors; contacts and constraints disabled."""
    disabled = int(model.opt.disableflags)
    return bool(
        model.njnt > 0
        and np.all(model.jnt_type == mujoco.mjtJoint.mjJNT_SLIDE)
        and model.ntendon == 0 and model.nu == 0 and model.na == 0
        and model.nflex == 0 and model.nsensor == 0 and model.neq == 0
        and disabled & mujoco.mjtDisableBit.mjDSBL_CONTACT
        and disabled & mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    )  # fmt: skip


class StepArrays(NamedTuple):
    """The ``mjData`` arrays the step reads and writes (views, `step_arrays`): time (1,),
    qpos (nq,), qvel (nv,), qacc (nv,), qacc_warmstart (nv,)."""

    time: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    qacc: np.ndarray
    qacc_warmstart: np.ndarray


def step_arrays(data: mujoco.MjData) -> StepArrays:
    """`StepArrays` of ``data`` (views: the step writes into the data)."""
    return StepArrays(cabi.time_view(data), data.qpos, data.qvel, data.qacc, data.qacc_warmstart)


class RungeKuttaWork(NamedTuple):
    """`rk4_step`'s work space: the stage positions Q (4, n) and velocities V (4, n), the
    stage accelerations F (4, n), and the tableau (A (9,) then B (4,)); n = nq = nv."""

    q: np.ndarray
    v: np.ndarray
    f: np.ndarray
    tableau: np.ndarray


def new_work(model: mujoco.MjModel) -> RungeKuttaWork:
    """A `RungeKuttaWork` for ``model``.

    Raises
    ------
    ValueError
        a model with activations or with joints that are not scalar: the step integrates
        positions as ``q += h q̇`` coordinate by coordinate (slide and hinge joints, whose
        qpos and dof addresses are the same, nq = nv).
    """
    if model.na != 0 or model.nq != model.nv or not np.all(
        (model.jnt_type == mujoco.mjtJoint.mjJNT_SLIDE)
        | (model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    ):
        raise ValueError("rk4_step: only models of slide and hinge joints without "
                         "activations")  # fmt: skip
    n = model.nv
    return RungeKuttaWork(np.zeros((4, n)), np.zeros((4, n)), np.zeros((4, n)),
                          np.concatenate([_A, _B]))  # fmt: skip


def no_work() -> RungeKuttaWork:
    """An empty `RungeKuttaWork`, for a caller that steps with MuJoCo's own RK4."""
    empty = np.zeros((4, 0))
    return RungeKuttaWork(empty, empty, empty, np.concatenate([_A, _B]))


@numba.njit(cache=True, nogil=True)
def rk4_step(m_addr: int, d_addr: int, arrays: StepArrays, h: float, skip_stage: int,
             work: RungeKuttaWork) -> None:  # fmt: skip
    """One RK4 step of MuJoCo's ``mj_RungeKutta(m, d, 4)`` from a state whose forward
    evaluation is done (``qacc`` valid), the stages evaluated with
    ``mj_forwardSkip(m, d, skip_stage, 1)``.

    ``m_addr``, ``d_addr``: the model's and data's addresses; ``arrays`` the data's
    (`step_arrays`); ``h`` the model's timestep (s); the work space of `new_work` (slide
    and hinge joints only). As MuJoCo 4.0 leaves them: ``qacc`` the step's weighted
    acceleration, ``qacc_warmstart`` the last stage's. Each coordinate's sums are
    MuJoCo's, term by term in its order (``mju_addToScl`` over the stages j, from 0).
    """
    time_view, qpos, qvel, qacc, qacc_warmstart = arrays
    q, v, f, tableau = work
    m_ptr = cabi.as_pointer(m_addr)
    d_ptr = cabi.as_pointer(d_addr)
    n = qvel.shape[0]
    t0 = time_view[0]
    for k in range(n):
        q[0, k] = qpos[k]
        v[0, k] = qvel[k]
        f[0, k] = qacc[k]
    for i in range(1, 4):
        c = 0.0  # C(i) = sum_j A(i, j)
        for j in range(i):
            c += tableau[(i - 1) * 3 + j]
        for k in range(n):
            dq = 0.0
            dv = 0.0
            for j in range(i):
                a = tableau[(i - 1) * 3 + j]
                dq += v[j, k] * a
                dv += f[j, k] * a
            q[i, k] = qpos[k] = q[0, k] + h * dq  # mj_integratePos: q += h q_dot
            v[i, k] = qvel[k] = v[0, k] + dv * h
        time_view[0] = t0 + c * h
        cabi.mj_forwardSkip(m_ptr, d_ptr, skip_stage, 1)
        for k in range(n):
            f[i, k] = qacc[k]
    # mj_advance from the initial state with the weighted increments
    for k in range(n):
        dq = 0.0
        dv = 0.0
        for j in range(4):
            b = tableau[9 + j]
            dq += v[j, k] * b
            dv += f[j, k] * b
        qvel[k] = v[0, k] + dv * h
        qpos[k] = q[0, k] + h * dq
        qacc_warmstart[k] = qacc[k]
        qacc[k] = dv
    time_view[0] = t0 + h
