"""The controllers' laws, compiled once: what the drivers, the batch and the classes call.

A controller with a compiled law is a row of numbers (`LawParams`: its kind, per-corner
parameters, a gain) and `corner_law` evaluates it for one corner of one vehicle; the
single-run driver and the batch engine call it at every control instant, and the
controller classes' ``__call__`` (`vehicle_law`, from Python) call it too, so each law is
written once:

- ``LAW_PASSIVE``: u = 0;
- ``LAW_SMC`` (`qcar_mj.controllers.smc`, eq. (5), (9), (11)), reference y_d, ẏ_d:
  z_1 = z_s - y_d, α_1 = ẏ_d - k_1 sw(z_1), z_2 = ż_s - α_1 + u_int / m̂_s, z_3 = z_u,
  α_2 = -k_3 sw(z_3), z_4 = ż_u - α_2 + σ u_int / m̂_u,
  u = m̂_s (-z_1 - k_2 sw(z_2)) + m̂_u (z_3 + k_4 sw(z_4)), sw = sgn or sat(· / φ_i);
  its internal signals (z_1 .. z_4, V, u_int, u_1, u_2, α_1, α_2) are written out;
- ``LAW_SKYHOOK`` (`qcar_mj.controllers.skyhook`): u = -c_sky ż_s - c_gnd ż_u;
- ``LAW_FEEDBACK`` (``hinf``, ``lqr``: `qcar_mj.controllers.linear_model.StateFeedback`):
  u = K x, x = [J⁺ (z_s - z_u), z_u - z_r, q̇, ż_u], summed from the first state on.

A controller whose law is Python (a user's class, ``hinf-delay`` with its Padé states,
an open-loop force) has no law here: the single-run driver calls it through a C
function pointer (``LAW_PYTHON``, `qcar_mj.inputs.python_functions`) and the batch
engine refuses it. Which controller has which law is the registry's
(`qcar_mj.controllers.registry`).
"""

from __future__ import annotations

import dataclasses

import numba
import numpy as np

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)

__all__ = [
    "LAW_FEEDBACK",
    "LAW_FLOAT_WIDTH",
    "LAW_PASSIVE",
    "LAW_PYTHON",
    "LAW_SKYHOOK",
    "LAW_SMC",
    "N_SMC_INTERNALS",
    "LawParams",
    "corner_law",
    "vehicle_law",
]

LAW_PASSIVE, LAW_SMC, LAW_SKYHOOK, LAW_FEEDBACK, LAW_PYTHON = range(5)
# Per-corner float columns. smc: m_s, m_u, k1, k2, k3, k4, φ1..φ4, boundary layer on (1/0),
# z4 sign. skyhook: c_sky, c_ground.
SMC_M_S, SMC_M_U, SMC_K1, SMC_K2, SMC_K3, SMC_K4, SMC_PHI1, SMC_LAYER, SMC_SIGN = (
    0, 1, 2, 3, 4, 5, 6, 10, 11,
)  # fmt: skip
LAW_FLOAT_WIDTH = 12
#: The sliding-mode law's internal signals, in `corner_law`'s order.
N_SMC_INTERNALS = 10


@dataclasses.dataclass(frozen=True, eq=False)
class LawParams:
    """One vehicle's compiled law.

    Attributes
    ----------
    kind
        a ``LAW_*`` code.
    corner
        (C, `LAW_FLOAT_WIDTH`) per-corner parameters.
    gain
        (C, n) the state-feedback gain K (zeros (C, 0) for the other laws).
    j_pinv
        (D, C) J⁺ of the feedback state (zeros (0, C) for the other laws).
    estimates
        the SMC's delay estimates ĥ, one profile per corner (None otherwise).
    name
        the controller's name.
    """

    kind: int
    corner: np.ndarray
    gain: np.ndarray
    j_pinv: np.ndarray
    estimates: tuple | None
    name: str

    @classmethod
    def empty(cls, kind: int, n_corners: int, n_dofs: int, name: str) -> LawParams:
        """A law without parameters yet (the registry's law builders fill them in)."""
        return cls(kind, np.zeros((n_corners, LAW_FLOAT_WIDTH)), np.zeros((n_corners, 0)),
                   np.zeros((n_dofs, n_corners)) if kind == LAW_FEEDBACK
                   else np.zeros((0, n_corners)), None, name)  # fmt: skip


@numba.njit(cache=True, inline="always")
def _switch(z: float, phi: float, layer: bool) -> float:
    if layer:
        v = z / phi
        return -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
    return np.sign(z)


@numba.njit(cache=True)
def corner_law(kind: int, c: int, p: np.ndarray, zs: np.ndarray, zs_dot: np.ndarray,
               zu: np.ndarray, zu_dot: np.ndarray, zr: np.ndarray, q_dot: np.ndarray,
               u_integral: float, y_d: float, y_d_dot: float, gain: np.ndarray,
               j_pinv: np.ndarray, internals: np.ndarray) -> float:  # fmt: skip
    """u (N) of corner ``c`` of one vehicle (module docstring).

    The arrays are that vehicle's: zs, zs_dot, zu, zu_dot, zr (C,) (m, m/s), q_dot (D,);
    ``p`` is corner c's parameter row, ``u_integral`` (N s) its queue's ∫_{t-ĥ}^{t} u dv
    and (y_d, ẏ_d) the SMC's reference (m, m/s). The SMC writes its internal signals into
    ``internals`` (`N_SMC_INTERNALS`,).
    """
    if kind == LAW_PASSIVE:
        return 0.0
    if kind == LAW_SMC:
        m_s, m_u = p[SMC_M_S], p[SMC_M_U]
        k1, k2, k3, k4 = p[SMC_K1], p[SMC_K2], p[SMC_K3], p[SMC_K4]
        layer = p[SMC_LAYER] != 0.0
        z1 = zs[c] - y_d
        alpha1 = y_d_dot - k1 * _switch(z1, p[SMC_PHI1], layer)
        z2 = zs_dot[c] - alpha1 + u_integral / m_s
        z3 = zu[c]
        alpha2 = -k3 * _switch(z3, p[SMC_PHI1 + 2], layer)
        z4 = zu_dot[c] - alpha2 + p[SMC_SIGN] * u_integral / m_u
        u1 = m_s * (-z1 - k2 * _switch(z2, p[SMC_PHI1 + 1], layer))
        u2 = m_u * (z3 + k4 * _switch(z4, p[SMC_PHI1 + 3], layer))
        internals[0], internals[1], internals[2], internals[3] = z1, z2, z3, z4
        internals[4] = 0.5 * (z1 * z1 + z2 * z2 + z3 * z3 + z4 * z4)
        internals[5], internals[6], internals[7] = u_integral, u1, u2
        internals[8], internals[9] = alpha1, alpha2
        return u1 + u2
    if kind == LAW_SKYHOOK:
        return -p[0] * zs_dot[c] - p[1] * zu_dot[c]
    # state feedback: x = [J⁺ (zs - zu), zu - zr, q_dot, zu_dot], u = K x from the first
    # state on (J⁺ (zs - zu) in the order of `linear_model.ordered_product`)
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


@numba.njit(cache=True)
def vehicle_law(kind: int, p: np.ndarray, zs: np.ndarray, zs_dot: np.ndarray, zu: np.ndarray,
                zu_dot: np.ndarray, zr: np.ndarray, q_dot: np.ndarray, u_integral: np.ndarray,
                y_d: float, y_d_dot: float, gain: np.ndarray, j_pinv: np.ndarray,
                internals: np.ndarray) -> np.ndarray:  # fmt: skip
    """`corner_law` for every corner: u (C,) (N); the SMC's internals into ``internals``
    (`N_SMC_INTERNALS`, C)."""
    n = zs.shape[0]
    u = np.empty(n)
    scratch = np.zeros(N_SMC_INTERNALS)
    for c in range(n):
        u[c] = corner_law(kind, c, p[c], zs, zs_dot, zu, zu_dot, zr, q_dot, u_integral[c], y_d,
                          y_d_dot, gain, j_pinv, scratch)  # fmt: skip
        if kind == LAW_SMC:
            internals[:, c] = scratch
    return u
