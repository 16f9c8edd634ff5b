"""MuJoCo's own linearisation of a vehicle model as it runs.

The compiled model file is linearised with the package's compiled callbacks installed
(`qcar_mj.vehicle.plant.Plant.for_vehicle`: eq. (1)'s forces through the passive
callback, the delayed actuators through the control callback), at the static
equilibrium, on a flat road, with zero actuator command, by MuJoCo's
`mujoco.mjd_transitionFD` (finite differences of one step). The state is MuJoCo's
x = [qpos, qvel] of the slide and hinge joints (chassis heave m, pitch rad, roll rad;
each wheel's z_u m) and B is per actuator (N of ``ctrl``).

**Static equilibrium.** The bundled models have gravity off and their coordinates are
deviations from the static equilibrium (the static sag is taken up: every tyre already
carries its static load W_i, `VehicleParams.static_tyre_loads_N`, and the force laws
give only the dynamic part). So the equilibrium is qpos = qpos0 = 0, qvel = 0: the
linearisation point is MuJoCo's reset state, and `linearise` checks that qacc = 0
there (`EQUILIBRIUM_TOL_PER_S2`).

**From the discrete transition to the continuous A, exactly.** `mjd_transitionFD`
differentiates one step x' = f(x, u). The model is stepped with MuJoCo's semi-implicit
Euler integrator (the file's own integrator, RK4, is replaced on a copy of the model)::

    v' = v + h a(q, v, u),      q' = q + h v'

so the velocity rows of the transition are ∂v'/∂q = h ∂a/∂q, ∂v'/∂v = I + h ∂a/∂v,
∂v'/∂u = h ∂a/∂u, and the continuous state matrix follows without any truncation error
in h::

    A = [[0, I], [(∂v'/∂q) / h, (∂v'/∂v - I) / h]],     B = [[0], [(∂v'/∂u) / h]]

(the position rows of A are exact: q̇ = v for slide and hinge joints). This holds only
if MuJoCo's Euler is the explicit update above: Euler integrates joint damping
implicitly when the model has any (``dof_damping`` > 0, and tendon damping), so
`linearise` refuses a model with native damping (the suspension's damping is eq. (1)'s,
in the passive callback) and also sets the ``eulerdamp`` disable flag on its copy.
What remains is the finite-difference error of ∂a/∂x itself, which with centred
differences is O(eps²) times the third derivative: the cubic spring gives
k_n1 eps² (1e-9 N/m against k_s1 ~ 2e4 N/m at eps = 1e-6), the rotated body's inertia
(i_yaw - i_pitch) eps² relative; both far below the validation's 1e-9.

**Why centred differences.** The piecewise damper F_d = b_e ḋ (ḋ > 0) else b_c ḋ has
no derivative at ḋ = 0, the equilibrium: its slope is b_e on one side and b_c on the
other. A forward difference perturbs every velocity in the + direction: the chassis
velocity's column sees b_e (ḋ = +eps), the wheel velocity's column b_c (ḋ = -eps), so
the damping matrix it gives is asymmetric and belongs to no physical damper; the
bundled cars' damping ratios then come out wrong by several per cent (measured: see
docs/frequency_modes.md, from -6 % to +7.6 % on the bundled cars). The centred
difference gives the mean slope (b_e + b_c) / 2 in every column, which is also the
first-harmonic (describing-function) equivalent damping of the piecewise damper in a
sinusoidal motion of any amplitude, and what the analytic model
(`qcar_mj.controllers.linear_model`) uses. ``centred=False`` is offered so a test can
show that forward differences fail the comparison.

**B** is found with the passive callback only: with the control callback installed the
actuator's ``ctrl`` is overwritten at every stage by the delay queue (empty: 0 N), so
MuJoCo's perturbation of ``ctrl`` would not reach the model. B is the motor on the
suspension tendon (+u on the chassis, -u on the wheel); the delay is not part of it.

**Comparison with the analytic model.** `Linearisation.analytic_transform` is the
matrix T with x_analytic = T x_mujoco: the analytic state [p_q, p_t, v_q, v_u] of
`linear_vehicle` is p_q = q - J⁺ z_u, p_t = z_u - z_r = z_u (flat road), v_q = q̇,
v_u = ż_u, with J the lever arms of the *parameters* (not MuJoCo's tendons: a broken
tendon then shows). `Linearisation.in_analytic_state` gives (T A T⁻¹, T B) and
`relative_difference` the row-wise relative difference.
"""

from __future__ import annotations

import copy
import dataclasses

import mujoco
import numpy as np

from qcar_mj.errors import InputError
from qcar_mj.vehicle.cabi import registered
from qcar_mj.vehicle.callbacks import installed
from qcar_mj.vehicle.model import Vehicle
from qcar_mj.vehicle.params import VehicleParams
from qcar_mj.vehicle.plant import Plant, passive_callback

__all__ = [
    "EQUILIBRIUM_TOL_PER_S2",
    "FD_EPS",
    "LINEARISATION_TIMESTEP_S",
    "Linearisation",
    "analytic_transform",
    "linearise",
    "relative_difference",
]

#: Perturbation of `mjd_transitionFD` (state units: m, rad, m/s, rad/s; N for ctrl): our
#: choice, MuJoCo's usual 1e-6. Centred differences are then exact to ~1e-12 relative
#: on the quarter car (rounding of h a over eps), measured against the analytic A.
FD_EPS = 1e-6
#: Timestep of the linearised Euler step (s): our choice, the bundled files' 1 ms. The
#: recovered continuous A does not depend on it (module docstring) beyond rounding.
LINEARISATION_TIMESTEP_S = 1e-3
#: |qacc| at the linearisation point above which it is not an equilibrium (1/s^2 units).
EQUILIBRIUM_TOL_PER_S2 = 1e-9


@dataclasses.dataclass(frozen=True, eq=False)
class Linearisation:
    """MuJoCo's linearisation ẋ = A x + B u at the static equilibrium (module docstring).

    Attributes
    ----------
    A
        (2 nv, 2 nv) continuous state matrix on x = [qpos, qvel] in MuJoCo's joint
        order (1/s and 1/s^2 blocks, SI).
    B
        (2 nv, nu) per actuator (m/s^2 per N, rad/s^2 per N m... in the velocity rows).
    coordinates
        (nv,) the joint of each coordinate: ``chassis_heave``, ``chassis_pitch``,
        ``chassis_roll``, ``wheel_<corner>_z``.
    actuators
        (nu,) the actuators' names (``actuator_<corner>``).
    analytic_transform
        (2 nv, 2 nv) T with x_analytic = T x (`analytic_transform`).
    actuator_order
        (C,) the actuator index of each corner of ``params``, in its corner order.
    params
        the parameters the model holds (`qcar_mj.vehicle.model.Vehicle.params`).
    centred
        centred (True) or forward (False) differences.
    eps, timestep_s
        the perturbation and the Euler step used.
    """

    A: np.ndarray
    B: np.ndarray
    coordinates: tuple[str, ...]
    actuators: tuple[str, ...]
    analytic_transform: np.ndarray
    actuator_order: tuple[int, ...]
    params: VehicleParams
    centred: bool
    eps: float
    timestep_s: float

    @property
    def state_names(self) -> tuple[str, ...]:
        """The coordinates, then their rates (``<joint>_dot``)."""
        return (*self.coordinates, *(f"{c}_dot" for c in self.coordinates))

    def in_analytic_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(T A T⁻¹, T B) on the state of `qcar_mj.controllers.linear_model`, B's columns
        in the parameters' corner order: shapes (n, n), (n, C)."""
        T = self.analytic_transform
        A = T @ self.A @ np.linalg.inv(T)
        B = T @ self.B[:, list(self.actuator_order)]
        return A, B


def analytic_transform(vehicle: Vehicle) -> np.ndarray:
    """T (2 nv, 2 nv) with x_analytic = T x_mujoco on a flat road (module docstring).

    Rows in the analytic order [p_q (D), p_t (C), v_q (D), v_u (C)]; columns MuJoCo's
    [qpos, qvel]. J⁺ is that of ``vehicle.params`` (its positions x_m, y_m).

    Raises
    ------
    InputError
        a model whose joints are not exactly the chassis dofs and one wheel per corner.
    """
    p = vehicle.params
    model = vehicle.model
    n_d, n_c = len(p.dofs), p.n_corners
    nv = n_d + n_c
    if model.nv != nv or model.nq != nv:
        raise InputError(f"{vehicle.path}: linearise needs the chassis dofs and one wheel per "
                         f"corner as its only joints ({nv}), the model has nv = {model.nv}")
    J = p.lever_arms()
    J_pinv = np.linalg.solve(J.T @ J, J.T)
    # the MuJoCo dof of each ordered coordinate [q (D), z_u (C)]
    dof_of = [*vehicle.chassis_dof_adr, *(c.wheel_dof_adr for c in vehicle.corners)]
    S = np.zeros((nv, nv))  # ordered = S @ mujoco
    S[np.arange(nv), dof_of] = 1.0
    L = np.eye(nv)
    L[:n_d, n_d:] = -J_pinv
    T = np.zeros((2 * nv, 2 * nv))
    T[:nv, :nv] = L @ S
    T[nv:, nv:] = S
    return T


def relative_difference(reference: np.ndarray, other: np.ndarray) -> float:
    """max over rows i of max_j |other_ij - reference_ij| / max_j |reference_ij|.

    Each row is measured against its own largest entry, so a small but nonzero entry
    (a pitch lever arm in a heave row) counts as much as in its own row and rows of
    different units (1/s, 1/s^2) are not mixed; rows of zeros in ``reference`` count by
    the absolute difference. Dimensionless.
    """
    reference, other = np.asarray(reference, dtype=float), np.asarray(other, dtype=float)
    if reference.shape != other.shape:
        raise ValueError(f"shapes differ: {reference.shape} and {other.shape}")
    scale = np.max(np.abs(reference), axis=1)
    scale[scale == 0.0] = 1.0
    return float(np.max(np.max(np.abs(other - reference), axis=1) / scale))


def _check_no_native_damping(vehicle: Vehicle) -> None:
    model = vehicle.model
    for name, values in (("dof_damping", model.dof_damping),
                         ("tendon_damping", model.tendon_damping)):  # fmt: skip
        if np.any(np.asarray(values) != 0.0):
            raise InputError(f"{vehicle.path}: linearise needs no native damping ({name} is "
                             "set): MuJoCo's Euler would integrate it implicitly and A "
                             "could not be recovered exactly")  # fmt: skip


def _transition(model: mujoco.MjModel, data: mujoco.MjData, eps: float, centred: bool,
                ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    n = 2 * model.nv + model.na
    A = np.zeros((n, n))
    B = np.zeros((n, model.nu))
    mujoco.mjd_transitionFD(model, data, eps, int(centred), A, B, None, None)
    return A, B


def linearise(vehicle: Vehicle, *, centred: bool = True, eps: float = FD_EPS,
              timestep_s: float = LINEARISATION_TIMESTEP_S) -> Linearisation:  # fmt: skip
    """MuJoCo's linearisation of ``vehicle`` at its static equilibrium (module docstring).

    Parameters
    ----------
    vehicle
        a compiled vehicle (`qcar_mj.vehicle.model.load_vehicle`); its model is not
        changed (a copy is stepped with Euler at ``timestep_s``).
    centred
        centred differences (the default; module docstring, "Why centred"); False:
        forward differences, which misrepresent the piecewise damper.
    eps
        the finite-difference perturbation (state units, N for ctrl).
    timestep_s
        the Euler step of the differentiated transition (s).

    Returns
    -------
    Linearisation
        A (2 nv, 2 nv), B (2 nv, nu) continuous, with the transform to the analytic state.

    Raises
    ------
    InputError
        a model with native damping or joints other than the vehicle's, or one whose
        reset state is not an equilibrium.
    """
    if not (eps > 0.0 and timestep_s > 0.0):
        raise InputError(f"linearise: eps and timestep_s must be > 0, got {eps}, {timestep_s}")
    _check_no_native_damping(vehicle)
    T = analytic_transform(vehicle)
    model = copy.copy(vehicle.model)
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    model.opt.timestep = timestep_s
    data = mujoco.MjData(model)
    mujoco.mj_resetData(model, data)  # qpos0 = 0: the static equilibrium (docstring)
    nv = model.nv
    plant = Plant.for_vehicle(dataclasses.replace(vehicle, model=model))
    with plant.installed(data):
        mujoco.mj_forward(model, data)
        worst = float(np.max(np.abs(data.qacc), initial=0.0))
        A_d, _ = _transition(model, data, eps, centred)
    if worst > EQUILIBRIUM_TOL_PER_S2:
        raise InputError(f"{vehicle.path}: the reset state is not an equilibrium "
                         f"(|qacc| = {worst:.3g})")  # fmt: skip
    # B with the passive callback alone: the control callback would overwrite ctrl.
    with registered(data, passive=plant.passive):
        with installed(data, passive=passive_callback()):
            _, B_d = _transition(model, data, eps, centred)
    h = timestep_s
    A = np.zeros((2 * nv, 2 * nv))
    A[:nv, nv:] = np.eye(nv)
    A[nv:, :nv] = A_d[nv : 2 * nv, :nv] / h
    A[nv:, nv:] = (A_d[nv : 2 * nv, nv : 2 * nv] - np.eye(nv)) / h
    B = np.zeros((2 * nv, model.nu))
    B[nv:] = B_d[nv : 2 * nv] / h
    coordinates = tuple(model.joint(int(model.dof_jntid[i])).name for i in range(nv))
    actuators = tuple(model.actuator(i).name for i in range(model.nu))
    return Linearisation(
        A=A, B=B, coordinates=coordinates, actuators=actuators, analytic_transform=T,
        actuator_order=tuple(c.actuator_id for c in vehicle.corners), params=vehicle.params,
        centred=centred, eps=eps, timestep_s=timestep_s,
    )  # fmt: skip
