"""The control laws for arrays of corners (and of replicas), compiled with numba.

The same laws as the single-car classes, written once for arrays: `law_of` reads the
parameters of a built controller (`make_controller`: the design, the gains, the nominal
model are those of the single-car class) into a `LawParams` row, and `corner_law`
evaluates the law for one corner with the operations of the class's ``__call__`` in the
same order (a test checks them bit for bit):

- ``passive``: u = 0;
- ``smc`` (`SlidingModeController`, eq. (5), (9), (11)), zero reference: z_1 = z_s,
  α_1 = -k_1 sw(z_1), z_2 = ż_s - α_1 + u_int / m̂_s, z_3 = z_u, α_2 = -k_3 sw(z_3),
  z_4 = ż_u - α_2 + σ u_int / m̂_u, u = m̂_s (-z_1 - k_2 sw(z_2)) + m̂_u (z_3 + k_4 sw(z_4)),
  sw = sgn or sat(· / φ_i);
- ``skyhook`` (`SkyhookController`): u = -c_sky ż_s - c_gnd ż_u;
- ``hinf``, ``lqr`` (`StateFeedback`): u = K x, x = [J⁺ (z_s - z_u), z_u - z_r, q̇, ż_u],
  summed from the first state on as the class does.

A controller of another kind (a user's class, a subclass of these, `OpenLoopForce`, the
dynamic ``hinf-delay`` law, whose Padé states are memory these laws do not carry) has no
array law (`UnsupportedControllerError`): the exact single-car driver then runs its own
Python loop, and sweeps refuse it before any run.
"""

from __future__ import annotations

import dataclasses

import numba
import numpy as np

from qcar_mj.controllers.base import Controller
from qcar_mj.controllers.hinf import HInfinityController
from qcar_mj.controllers.hinf_delay import DelayAwareHInfinityController
from qcar_mj.controllers.lqr import LQRController
from qcar_mj.controllers.open_loop import PassiveController
from qcar_mj.controllers.skyhook import SkyhookController
from qcar_mj.controllers.smc import SlidingModeController, zero_reference
from qcar_mj.errors import InputError

__all__ = [
    "LAW_FEEDBACK",
    "LAW_PASSIVE",
    "LAW_SKYHOOK",
    "LAW_SMC",
    "LawParams",
    "UnsupportedControllerError",
    "corner_law",
    "law_of",
]

LAW_PASSIVE, LAW_SMC, LAW_SKYHOOK, LAW_FEEDBACK = range(4)
_KINDS = {"passive": LAW_PASSIVE, "smc": LAW_SMC, "skyhook": LAW_SKYHOOK,
          "hinf": LAW_FEEDBACK, "lqr": LAW_FEEDBACK}  # fmt: skip
# Per-corner float columns. smc: m_s, m_u, k1, k2, k3, k4, φ1..φ4, boundary layer on (1/0),
# z4 sign. skyhook: c_sky, c_ground.
SMC_M_S, SMC_M_U, SMC_K1, SMC_K2, SMC_K3, SMC_K4, SMC_PHI1, SMC_LAYER, SMC_SIGN = (
    0, 1, 2, 3, 4, 5, 6, 10, 11,
)  # fmt: skip
LAW_FLOAT_WIDTH = 12


class UnsupportedControllerError(InputError):
    """A controller without an array law."""


@dataclasses.dataclass(frozen=True, eq=False)
class LawParams:
    """One vehicle's law in arrays.

    Attributes:
        kind: a ``LAW_*`` code.
        corner: (C, `LAW_FLOAT_WIDTH`) per-corner parameters.
        gain: (C, n) the state-feedback gain K (zeros (C, 0) for the other laws).
        j_pinv: (D, C) J⁺ of the feedback state (zeros (0, C) for the other laws).
        estimates: the SMC's delay estimates ĥ, one profile per corner (None otherwise).
        name: the controller's name.
    """

    kind: int
    corner: np.ndarray
    gain: np.ndarray
    j_pinv: np.ndarray
    estimates: tuple | None
    name: str


def law_of(controller: Controller, n_corners: int, n_dofs: int) -> LawParams:
    """The array law of a built single-car controller (module docstring).

    Raises:
        UnsupportedControllerError: a controller of another kind, or an SMC with a
            reference other than zero.
    """
    corner = np.zeros((n_corners, LAW_FLOAT_WIDTH))
    gain = np.zeros((n_corners, 0))
    j_pinv = np.zeros((0, n_corners))
    estimates = None
    name = getattr(controller, "name", type(controller).__name__)
    # exact classes only: a subclass may change the law (its own __call__)
    kind_of = type(controller)
    if kind_of is PassiveController:
        kind = LAW_PASSIVE
    elif kind_of is SlidingModeController:
        if controller.reference is not zero_reference:
            raise UnsupportedControllerError("an smc with a non-zero reference has no array law")
        kind = LAW_SMC
        s = controller.settings
        corner[:, SMC_M_S] = s.m_s_kg
        corner[:, SMC_M_U] = s.m_u_kg
        corner[:, SMC_K1 : SMC_K4 + 1] = s.gains
        if s.boundary_layer is not None:
            corner[:, SMC_PHI1 : SMC_PHI1 + 4] = s.boundary_layer
            corner[:, SMC_LAYER] = 1.0
        corner[:, SMC_SIGN] = s.z4_zu_sign
        estimates = tuple(controller.delay_estimates)
    elif kind_of is SkyhookController:
        kind = LAW_SKYHOOK
        corner[:, 0] = np.broadcast_to(controller.c_sky_N_s_per_m, (n_corners,))
        corner[:, 1] = np.broadcast_to(controller.c_ground_N_s_per_m, (n_corners,))
    elif kind_of in (LQRController, HInfinityController):
        kind = LAW_FEEDBACK
        gain = np.ascontiguousarray(controller.K, dtype=float).reshape(n_corners, -1)
        j_pinv = np.ascontiguousarray(controller.J_pinv, dtype=float).reshape(n_dofs, n_corners)
    elif kind_of is DelayAwareHInfinityController:
        raise UnsupportedControllerError(
            f"controller '{name}' has no array law: it is a dynamic law (its Padé states "
            "are memory the array laws do not carry); run it with the exact driver "
            f"(qcar-mj run; supported here: {', '.join(_KINDS)})"
        )
    else:
        raise UnsupportedControllerError(
            f"controller '{name}' has no array law (supported: {', '.join(_KINDS)})"
        )
    return LawParams(kind, corner, gain, j_pinv, estimates, name)


@numba.njit(cache=True, inline="always")
def _switch(z: float, phi: float, layer: bool) -> float:
    if layer:
        v = z / phi
        return -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
    return np.sign(z)


@numba.njit(cache=True)
def smc_corner(zs: float, zs_dot: float, zu: float, zu_dot: float, u_integral: float,
               p: np.ndarray) -> float:  # fmt: skip
    """The paper's u (N) for one corner (`SlidingModeController.__call__`, y_d = 0)."""
    m_s, m_u = p[SMC_M_S], p[SMC_M_U]
    k1, k2, k3, k4 = p[SMC_K1], p[SMC_K2], p[SMC_K3], p[SMC_K4]
    layer = p[SMC_LAYER] != 0.0
    y_d, y_d_dot = 0.0, 0.0
    z1 = zs - y_d
    alpha1 = y_d_dot - k1 * _switch(z1, p[SMC_PHI1], layer)
    z2 = zs_dot - alpha1 + u_integral / m_s
    z3 = zu
    alpha2 = -k3 * _switch(z3, p[SMC_PHI1 + 2], layer)
    z4 = zu_dot - alpha2 + p[SMC_SIGN] * u_integral / m_u
    u1 = m_s * (-z1 - k2 * _switch(z2, p[SMC_PHI1 + 1], layer))
    u2 = m_u * (z3 + k4 * _switch(z4, p[SMC_PHI1 + 3], layer))
    return u1 + u2


@numba.njit(cache=True)
def corner_law(kind: int, c: int, p: np.ndarray, zs: np.ndarray, zs_dot: np.ndarray,
               zu: np.ndarray, zu_dot: np.ndarray, zr: np.ndarray, q_dot: np.ndarray,
               u_integral: float, gain: np.ndarray, j_pinv: np.ndarray) -> float:  # fmt: skip
    """u (N) of corner ``c`` of one vehicle; the arrays are that vehicle's (C,) / (D,)."""
    if kind == LAW_PASSIVE:
        return 0.0
    if kind == LAW_SMC:
        return smc_corner(zs[c], zs_dot[c], zu[c], zu_dot[c], u_integral, p)
    if kind == LAW_SKYHOOK:
        return -p[0] * zs_dot[c] - p[1] * zu_dot[c]
    # state feedback: x = [J⁺ (zs - zu), zu - zr, q_dot, zu_dot]
    n_dofs, n_corners = j_pinv.shape[0], zs.shape[0]
    u = 0.0
    j = 0
    for i in range(n_dofs):
        x = j_pinv[i, 0] * (zs[0] - zu[0])
        for m in range(1, n_corners):
            x += j_pinv[i, m] * (zs[m] - zu[m])
        u = gain[c, j] * x if j == 0 else u + gain[c, j] * x
        j += 1
    for m in range(n_corners):
        u = gain[c, j] * (zu[m] - zr[m]) if j == 0 else u + gain[c, j] * (zu[m] - zr[m])
        j += 1
    for i in range(n_dofs):
        u = u + gain[c, j] * q_dot[i]
        j += 1
    for m in range(n_corners):
        u = u + gain[c, j] * zu_dot[m]
        j += 1
    return u
