"""LQR state feedback on the linearised vehicle (a second linear baseline).

Method. The same state as the H∞ design (`qcar_mj.controllers.linear_model`; for a
quarter car x = [z_s - z_u, z_u - z_r, ż_s, ż_u]) and the same normalised outputs at
every corner: sprung acceleration at the strut, suspension deflection and tyre
deflection, each divided by its limit, plus a control-effort output u_i / F_i per
corner, all with unit weight (Bryson's rule). The cost

    J = ∫ e' e dt,   e = C_e x + D_e u
      = ∫ (x' Q x + 2 x' N u + u' R u) dt,  Q = C_e' C_e,  N = C_e' D_e,  R = D_e' D_e

has the cross term N because z̈_s contains u. R > 0 whatever the vehicle: the effort
outputs alone give R >= diag(1 / F_i^2) (checked, `LQRDesign.R`). The gain is u = K x,
K = -R^-1 (B_u' X + N') (C x n), with X the stabilising solution of the Riccati
equation A' X + X A - (X B_u + N) R^-1 (B_u' X + N') + Q = 0
(scipy.linalg.solve_continuous_are with ``s=N``). The control-effort scale F_i defaults
to each corner's static sprung load (`linear_model.static_sprung_loads_N`: a force an
actuator able to carry the corner must reach; m_s g for a quarter car).
The design ignores the delay; `LQRDesign.delay_margin` reports what the linear loop
tolerates, the same delay on every actuator.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.linalg import solve_continuous_are

from qcar_mj.controllers.catalog import described
from qcar_mj.controllers.delay_margin import DelayMargin, delay_margin
from qcar_mj.controllers.design_cache import remembered
from qcar_mj.controllers.entry import ControllerEntry
from qcar_mj.controllers.linear_model import (
    DesignLimits,
    LinearVehicle,
    OutputScales,
    StateFeedback,
    gain_summary,
    is_regular,
    limit_options,
    limits_from_options,
    linear_vehicle,
    nominal_dict,
    normalised_outputs,
    output_scales,
)
from qcar_mj.vehicle.params import QuarterCarParams, VehicleParams

__all__ = [
    "ENTRY",
    "LQRController",
    "LQRDesign",
    "design_lqr",
    "lqr_cost",
]


@dataclasses.dataclass(frozen=True, eq=False)
class LQRDesign:
    """Result of the LQR design.

    Attributes
    ----------
    K
        (C, n) gain, u = K x (units `LinearVehicle.gain_units`).
    X
        (n, n) Riccati solution.
    Q, N, R
        the cost matrices, shapes (n, n), (n, C), (C, C).
    closed_loop_poles
        (n,) eigenvalues of A + B_u K (1/s).
    delay_margin
        the largest constant delay, the same on every actuator, the linear
        loop tolerates.
    limits
        the limits as given.
    scales
        the output normalisation used (force scales filled in).
    model
        the linear model designed on (its ``params``: the linearised nominal).
    """

    K: np.ndarray
    X: np.ndarray
    Q: np.ndarray
    N: np.ndarray
    R: np.ndarray
    closed_loop_poles: np.ndarray
    delay_margin: DelayMargin
    limits: DesignLimits
    scales: OutputScales
    model: LinearVehicle

    @property
    def params(self) -> VehicleParams:
        """The (linearised) nominal vehicle designed on."""
        return self.model.params

    def as_dict(self) -> dict:
        return gain_summary(
            "LQR with acceleration cross term (solve_continuous_are, s=N)", self.K,
            self.closed_loop_poles, self.delay_margin, self.model, self.scales,
        )  # fmt: skip


def lqr_cost(
    nominal: VehicleParams | QuarterCarParams, limits: DesignLimits
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Q, N, R) of the cost in the module docstring (force scales as in `design_lqr`)."""
    model = linear_vehicle(nominal)
    C_e, D_e = normalised_outputs(model, output_scales(model, limits, effort=True))
    return C_e.T @ C_e, C_e.T @ D_e, D_e.T @ D_e


@remembered
def design_lqr(
    nominal: VehicleParams | QuarterCarParams, limits: DesignLimits | None = None
) -> LQRDesign:
    """The LQR gain for ``nominal`` (module docstring)."""
    model = linear_vehicle(nominal)
    limits = limits or DesignLimits()
    scales = output_scales(model, limits, effort=True)
    C_e, D_e = normalised_outputs(model, scales)
    Q, N, R = C_e.T @ C_e, C_e.T @ D_e, D_e.T @ D_e
    if not is_regular(D_e):  # cannot happen with the effort outputs; a guard, not a hope
        raise ValueError("design_lqr: R = D_e' D_e is not positive definite")
    X = solve_continuous_are(model.A, model.B_u, Q, R, s=N)
    K = -np.linalg.solve(R, model.B_u.T @ X + N.T)
    return LQRDesign(
        K=K,
        X=X,
        Q=Q,
        N=N,
        R=R,
        closed_loop_poles=np.linalg.eigvals(model.A + model.B_u @ K),
        delay_margin=delay_margin(model.A, model.B_u, K),
        limits=limits,
        scales=scales,
        model=model,
    )


class LQRController(StateFeedback):
    """u = K x, K from `design_lqr` on the nominal vehicle (N)."""

    name = "lqr"

    def __init__(
        self, nominal: VehicleParams | QuarterCarParams, limits: DesignLimits | None = None
    ) -> None:
        self.nominal = nominal
        self.design = design_lqr(nominal, limits)
        self.model = self.design.model
        self.K = self.design.K.copy()
        self.J_pinv = self.model.J_pinv

    def describe(self) -> dict:
        return {
            "name": self.name,
            "design": self.design.as_dict(),
            "nominal_params": nominal_dict(self.nominal),
        }


ENTRY = ControllerEntry(
    name="lqr",
    description=described("lqr"),
    cls=LQRController,
    options=limit_options(),
    build=lambda nominal, delay_estimate, options: LQRController(
        nominal, limits_from_options("lqr", options)),
    law=lambda controller, n_corners, n_dofs: controller.law(n_corners, n_dofs),
)
