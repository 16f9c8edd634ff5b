"""H∞ state feedback, the stand-in for the paper's comparison controller (ref. [35]).

Reference [35] is Du & Zhang, "H∞ control of active vehicle suspensions with actuator
time delay", J. Sound Vib. 301 (2007): a memoryless state feedback u = K x on
x = [z_s - z_u, z_u - z_r, ż_s, ż_u] with the road velocity ż_r as disturbance w, the
sprung acceleration z̈_s as the performance output and suspension and tyre deflection
as constrained outputs, designed by delay-dependent matrix inequalities. The paper does
not print its K. This module designs the delay-free counterpart with NumPy/SciPy only
(no LMI solver, no Slycot, no python-control) and reports how much constant delay the
result tolerates, so the comparison with a delayed actuator is an honest one. The same
method designs one multivariable gain for a half or full car.

Method.

1. Plant: the linearised model of `qcar_mj.controllers.linear_model` built from the
   controller's *nominal* vehicle, ẋ = A x + B_u u + B_w w, with one force u_i and one
   road velocity w_i = ż_r,i per corner (the w_i treated as independent; the road's
   warp is not in the model: `linear_model`).
2. Performance output e = C_e x + D_e u (`linear_model.normalised_outputs`): z̈_s,
   z_s - z_u and z_u - z_r at every corner, each divided by its limit (`DesignLimits`:
   ISO 2631-1 acceleration, 0.08 m stroke, tyre lift-off deflection), so they are
   weighed alike in "fractions of the limit". No output is tuned. D_e ≠ 0 because z̈_s
   contains u; e has no direct term in w. The problem is regular if R = D_e' D_e > 0:
   true for one and two corners, where J M_q⁻¹ Jᵀ is invertible; with four corners on
   three chassis dofs the warp pattern of forces (Jᵀ u = 0) accelerates no strut and R
   is singular. Then (and whenever R is singular, `linear_model.REGULARITY_RTOL`) the effort
   outputs u_i / F_i are added, F_i each corner's static sprung load as in the LQR
   design, and the design says so (``control_effort_output``). A ``force_N`` limit adds
   them in any case.
3. For a given γ, the state-feedback H∞ Riccati equation in general form (cross term
   S = C_e' D_e from the acceleration output), written after the change of variables
   u = -R^-1 S' x + v that removes the cross term:

       Ã = A - B_u R^-1 S',   Q̃ = C_e' (I - D_e R^-1 D_e') C_e
       Ã' X + X Ã + X (γ^-2 B_w B_w' - B_u R^-1 B_u') X + Q̃ = 0,
       K = -R^-1 (B_u' X + S')   (C x n).

   X is taken from the stable invariant subspace of the Hamiltonian
   [[Ã, γ^-2 B_w B_w' - B_u R^-1 B_u'], [-Q̃, -Ã']] (ordered real Schur form). γ is
   admissible iff the Hamiltonian has no imaginary-axis eigenvalue, the subspace is a
   graph (U_11 invertible), X = X' >= 0 and A + B_u K is Hurwitz.
4. γ-iteration: bisection between 0 and an admissible γ (the closed-loop norm of the
   γ = ∞ (LQR/H2) solution, which bounds γ_opt from above) to a relative width of
   `GAMMA_BISECTION_RTOL`; γ_opt is its upper end. The gain is computed at
   γ = `GAMMA_SUBOPTIMALITY` × γ_opt, because the central gain blows up as γ → γ_opt.
5. Reported: γ_opt, the design γ, the achieved closed-loop H∞ norm from w to e
   (Hamiltonian bisection, Boyd-Balakrishnan; the largest singular value over
   frequency for several corners), K, the closed-loop poles, and the delay margin of
   the *linear* loop with the same delay on every actuator
   (`qcar_mj.controllers.delay_margin`).

A gain from elsewhere (e.g. a published K) is accepted by `HInfinityController.from_gain`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy.linalg import schur, solve_continuous_are

from qcar_mj.controllers.catalog import described
from qcar_mj.controllers.delay_margin import DelayMargin, delay_margin, is_hurwitz
from qcar_mj.controllers.design_cache import remembered
from qcar_mj.controllers.entry import (
    ControllerEntry,
    Option,
    option_number,
    option_numbers,
    option_rows,
)
from qcar_mj.controllers.linear_model import (
    STATE_NAMES,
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
from qcar_mj.errors import InputError
from qcar_mj.physical_ranges import RANGES, check_range
from qcar_mj.vehicle.params import QuarterCarParams, VehicleParams

__all__ = [
    "ENTRY",
    "GAMMA_BISECTION_RTOL",
    "GAMMA_SUBOPTIMALITY",
    "HINF_NORM_RTOL",
    "IMAGINARY_AXIS_RTOL",
    "MAX_DOUBLINGS",
    "MAX_GRAPH_CONDITION",
    "MAX_SUBOPTIMALITY",
    "PSD_RTOL",
    "HInfinityController",
    "HInfinityDesign",
    "RiccatiSolution",
    "build",
    "closed_loop",
    "design_hinf",
    "design_outputs",
    "hinf_norm",
    "optimal_gamma",
    "solve_hinf_riccati",
    "suboptimality_option",
]

#: Design γ over the optimum: a 5 % suboptimal central controller, the usual choice to
#: keep the gain finite and well conditioned (the central gain diverges at γ_opt).
GAMMA_SUBOPTIMALITY = 1.05
#: Largest design γ over the optimum (our choice, `qcar_mj.physical_ranges`): far beyond
#: it the design is the γ = ∞ (H2) one to within rounding, and 1e300 overflowed γ² in the
#: Riccati step.
MAX_SUBOPTIMALITY = RANGES["options.suboptimality"].high
#: Most doublings of an upper bound before a bisection gives up (2^200 ≈ 1.6e60 times
#: the start): a bound that doubling does not reach is a numerical failure (the
#: Hamiltonian test at the imaginary axis), and without this limit it reached inf and
#: looped for ever (h_max_s = 1e6 s).
MAX_DOUBLINGS = 200
#: Relative width at which the γ bisection stops.
GAMMA_BISECTION_RTOL = 1e-6
#: Relative tolerance of the H∞-norm bisection (Hamiltonian test).
HINF_NORM_RTOL = 1e-8
#: |Re λ| below this (relative to the Hamiltonian's norm) counts as on the imaginary axis.
IMAGINARY_AXIS_RTOL = 1e-9
#: Largest condition number of U_11 for which the stable subspace counts as a graph.
MAX_GRAPH_CONDITION = 1e12
#: Allowed negative eigenvalue of X, relative to its largest (rounding).
PSD_RTOL = 1e-9


@dataclasses.dataclass(frozen=True, eq=False)
class RiccatiSolution:
    """The H∞ Riccati equation at one γ: X (n, n), the gain K (C, n), admissibility."""

    gamma: float
    admissible: bool
    reason: str
    X: np.ndarray | None
    K: np.ndarray | None


@dataclasses.dataclass(frozen=True, eq=False)
class HInfinityDesign:
    """Result of the γ-iteration (gains in N per unit of each state, module docstring).

    Attributes
    ----------
    K
        (C, n) state-feedback gain, u = K x, units `LinearVehicle.gain_units`.
    gamma_optimal
        infimum of admissible γ from the bisection (s/m: e is
        dimensionless, w in m/s).
    gamma_design
        the γ the Riccati equation was solved at.
    gamma_achieved
        closed-loop H∞ norm from ż_r to e with this K (<= gamma_design).
    X
        (n, n) Riccati solution at gamma_design.
    closed_loop_poles
        (n,) eigenvalues of A + B_u K (1/s).
    delay_margin
        the largest constant delay, the same on every actuator, the linear
        loop tolerates.
    limits
        the limits as given.
    scales
        the output normalisation used (with the force scales if any).
    control_effort_output
        why the u_i / F_i outputs are in e, or that they are not.
    model
        the linear model designed on (its ``params``: the linearised nominal).
    """

    K: np.ndarray
    gamma_optimal: float
    gamma_design: float
    gamma_achieved: float
    X: np.ndarray
    closed_loop_poles: np.ndarray
    delay_margin: DelayMargin
    limits: DesignLimits
    scales: OutputScales
    control_effort_output: str
    model: LinearVehicle

    @property
    def params(self) -> VehicleParams:
        """The (linearised) nominal vehicle designed on."""
        return self.model.params

    def as_dict(self) -> dict:
        """JSON-able summary."""
        return {
            **gain_summary(
                "state-feedback H-infinity, Riccati gamma-iteration", self.K,
                self.closed_loop_poles, self.delay_margin, self.model, self.scales,
            ),
            "gamma_optimal": self.gamma_optimal,
            "gamma_design": self.gamma_design,
            "gamma_achieved": self.gamma_achieved,
            "control_effort_output": self.control_effort_output,
        }  # fmt: skip


def hinf_norm(A: np.ndarray, B: np.ndarray, C: np.ndarray, rtol: float = HINF_NORM_RTOL) -> float:
    """H∞ norm of C (sI - A)^-1 B for Hurwitz A (no feedthrough), by Hamiltonian bisection.

    γ > ||G||∞ iff [[A, B B'/γ], [-C' C/γ, -A']] has no imaginary eigenvalue
    (Boyd, Balakrishnan & Kabamba 1989).
    """
    A, B, C = (np.asarray(M, dtype=float) for M in (A, B, C))
    if not is_hurwitz(A):
        return math.inf
    BB, CC = B @ B.T, C.T @ C

    def above(gamma: float) -> bool:
        H = np.block([[A, BB / gamma], [-CC / gamma, -A.T]])
        eig = np.linalg.eigvals(H)
        tol = IMAGINARY_AXIS_RTOL * max(1.0, np.linalg.norm(H, 2))
        return not np.any(np.abs(eig.real) < tol)

    # Lower bound: the gain at DC and at the lightly damped poles' frequencies.
    probes = np.concatenate([[0.0], np.abs(np.linalg.eigvals(A).imag)])
    eye = np.eye(A.shape[0])
    lo = max(np.linalg.norm(C @ np.linalg.solve(1j * w * eye - A, B), 2) for w in probes)
    hi = max(2.0 * lo, 1e-300)
    hi = _doubled_until(above, hi, "the H∞ norm")
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if above(mid):
            hi = mid
        else:
            lo = mid
    return hi


def _doubled_until(holds: Callable[[float], bool], start: float, what: str) -> float:
    """The first of start, 2 start, 4 start, ... (at most `MAX_DOUBLINGS` doublings) at
    which ``holds``; ValueError naming ``what`` if none does or the bound overflows."""
    bound = float(start)  # a Python float overflows to inf without a warning
    for _ in range(MAX_DOUBLINGS):
        if not math.isfinite(bound):
            break
        if holds(bound):
            return bound
        bound *= 2.0
    raise ValueError(
        f"no upper bound on {what} found by doubling {start:.3g} {MAX_DOUBLINGS} times "
        "(the problem is numerically ill-posed)"
    )


def suboptimality_option(name: str, options: Mapping[str, Any]) -> float:
    """The ``suboptimality`` option of controller ``name`` (default
    `GAMMA_SUBOPTIMALITY`), checked to lie in (1, `MAX_SUBOPTIMALITY`] (the lower bound
    open: the design needs γ > γ_opt)."""
    ratio = option_number(name, "suboptimality", options.get("suboptimality", GAMMA_SUBOPTIMALITY))
    if not ratio > 1.0:
        raise InputError(f"controller '{name}': option 'suboptimality' must be > 1, got {ratio!r}")
    return check_range(f"controller '{name}': option 'suboptimality'", ratio,
                       "options.suboptimality")  # fmt: skip


def solve_hinf_riccati(
    A: np.ndarray,
    B_u: np.ndarray,
    B_w: np.ndarray,
    C_e: np.ndarray,
    D_e: np.ndarray,
    gamma: float,
) -> RiccatiSolution:
    """The state-feedback H∞ Riccati equation at ``gamma`` (module docstring, step 3)."""
    R = D_e.T @ D_e
    S = C_e.T @ D_e
    R_inv = np.linalg.inv(R)
    A_t = A - B_u @ R_inv @ S.T
    Q_t = C_e.T @ (np.eye(C_e.shape[0]) - D_e @ R_inv @ D_e.T) @ C_e
    Q_t = 0.5 * (Q_t + Q_t.T)
    G = B_w @ B_w.T / gamma**2 - B_u @ R_inv @ B_u.T
    n = A.shape[0]
    H = np.block([[A_t, G], [-Q_t, -A_t.T]])
    tol = IMAGINARY_AXIS_RTOL * max(1.0, np.linalg.norm(H, 2))
    eig = np.linalg.eigvals(H)
    if np.any(np.abs(eig.real) < tol):
        return RiccatiSolution(
            gamma, False, "Hamiltonian has imaginary-axis eigenvalues", None, None
        )
    _, U, sdim = schur(H, output="real", sort="lhp")
    if sdim != n:
        return RiccatiSolution(gamma, False, f"stable subspace has dimension {sdim}", None, None)
    U11, U21 = U[:n, :n], U[n:, :n]
    if np.linalg.cond(U11) > MAX_GRAPH_CONDITION:
        return RiccatiSolution(
            gamma, False, "stable subspace is not a graph (U11 singular)", None, None
        )
    X = np.linalg.solve(U11.T, U21.T).T  # X = U21 U11^-1
    X = 0.5 * (X + X.T)
    eig_x = np.linalg.eigvalsh(X)
    if eig_x[0] < -PSD_RTOL * max(1.0, abs(eig_x[-1])):
        return RiccatiSolution(
            gamma, False, f"X not positive semidefinite ({eig_x[0]:.3g})", X, None
        )
    K = -R_inv @ (B_u.T @ X + S.T)
    if not is_hurwitz(A + B_u @ K):
        return RiccatiSolution(gamma, False, "A + B_u K is not Hurwitz", X, K)
    return RiccatiSolution(gamma, True, "admissible", X, K)


def closed_loop(
    model: LinearVehicle, C_e: np.ndarray, D_e: np.ndarray, K: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A + B_u K, B_w, C_e + D_e K): the closed loop from ż_r to e."""
    k = np.asarray(K, dtype=float).reshape(model.n_corners, model.n_states)
    return model.A + model.B_u @ k, model.B_w, C_e + D_e @ k


def design_outputs(
    model: LinearVehicle, limits: DesignLimits
) -> tuple[np.ndarray, np.ndarray, OutputScales, str]:
    """(C_e, D_e, scales, why): the normalised outputs of the H∞ design (module
    docstring, step 2), with the control-effort outputs if R would be singular."""
    scales = output_scales(model, limits)
    C_e, D_e = normalised_outputs(model, scales)
    if scales.force_N is not None:
        return C_e, D_e, scales, "given: u_i / force_N (the force_N limit is set)"
    if is_regular(D_e):
        return C_e, D_e, scales, "none: D_e' D_e > 0 without it"
    rank = np.linalg.matrix_rank(D_e.T @ D_e)
    scales = output_scales(model, limits, effort=True)
    C_e, D_e = normalised_outputs(model, scales)
    why = (
        f"added automatically: D_e' D_e of the acceleration outputs is singular (rank "
        f"{rank} for {model.n_corners} actuators on {model.n_dofs} chassis dofs), so "
        "u_i / (static sprung load of corner i) is in e"
    )
    return C_e, D_e, scales, why


def optimal_gamma(
    A: np.ndarray, B_u: np.ndarray, B_w: np.ndarray, C_e: np.ndarray, D_e: np.ndarray
) -> float:
    """γ_opt of the state-feedback problem (A, B_u, B_w, C_e, D_e) by bisection (module
    docstring, step 4): the upper end of the final bracket, relative width
    `GAMMA_BISECTION_RTOL`, started from the closed-loop norm of the γ = ∞ (H2 / LQR)
    gain. B_u (n, m), B_w (n, q), C_e (p, n), D_e (p, m) with D_e' D_e > 0."""
    # Upper bound on γ_opt: the closed-loop norm of the γ = ∞ (H2 / LQR) gain.
    R = D_e.T @ D_e
    S = C_e.T @ D_e
    X2 = solve_continuous_are(A, B_u, C_e.T @ C_e, R, s=S)
    K2 = -np.linalg.solve(R, B_u.T @ X2 + S.T)
    hi = hinf_norm(A + B_u @ K2, B_w, C_e + D_e @ K2) * (1.0 + 1e-3)
    hi = _doubled_until(lambda g: solve_hinf_riccati(A, B_u, B_w, C_e, D_e, g).admissible,
                        hi, "γ_opt")  # fmt: skip
    lo = 0.0
    while hi - lo > GAMMA_BISECTION_RTOL * hi:
        mid = 0.5 * (lo + hi)
        if solve_hinf_riccati(A, B_u, B_w, C_e, D_e, mid).admissible:
            hi = mid
        else:
            lo = mid
    return hi


@remembered
def design_hinf(
    nominal: VehicleParams | QuarterCarParams,
    limits: DesignLimits | None = None,
    suboptimality: float = GAMMA_SUBOPTIMALITY,
) -> HInfinityDesign:
    """γ-iteration and the gain at ``suboptimality`` × γ_opt (module docstring)."""
    if not suboptimality > 1.0:
        raise ValueError(f"design_hinf: suboptimality must be > 1, got {suboptimality!r}")
    limits = limits or DesignLimits()
    model = linear_vehicle(nominal)
    C_e, D_e, scales, why = design_outputs(model, limits)
    A, B_u, B_w = model.A, model.B_u, model.B_w
    gamma_opt = optimal_gamma(A, B_u, B_w, C_e, D_e)
    gamma = suboptimality * gamma_opt
    sol = solve_hinf_riccati(A, B_u, B_w, C_e, D_e, gamma)
    assert sol.admissible and sol.K is not None and sol.X is not None, sol.reason
    A_cl, B_cl, C_cl = closed_loop(model, C_e, D_e, sol.K)
    return HInfinityDesign(
        K=sol.K,
        gamma_optimal=gamma_opt,
        gamma_design=gamma,
        gamma_achieved=hinf_norm(A_cl, B_cl, C_cl),
        X=sol.X,
        closed_loop_poles=np.linalg.eigvals(A_cl),
        delay_margin=delay_margin(A, B_u, sol.K),
        limits=limits,
        scales=scales,
        control_effort_output=why,
        model=model,
    )


class HInfinityController(StateFeedback):
    """u = K x, K (C, n) on the state of `qcar_mj.controllers.linear_model` (N; for a
    quarter car x = [z_s - z_u, z_u - z_r, ż_s, ż_u], K in `GAIN_UNITS`).

    Built from the controller's nominal vehicle by `design_hinf`, or from a given
    gain by `from_gain`. Needs z_r (``Measurement.zr``): tyre deflection is a state.
    The design ignores the actuator delay; `design.delay_margin` says how much constant
    delay the linear loop tolerates.
    """

    name = "hinf"

    def __init__(
        self,
        nominal: VehicleParams | QuarterCarParams,
        limits: DesignLimits | None = None,
        suboptimality: float = GAMMA_SUBOPTIMALITY,
    ) -> None:
        self.design: HInfinityDesign | None = design_hinf(nominal, limits, suboptimality)
        self.model: LinearVehicle | None = self.design.model
        self.K = self.design.K.copy()
        self.J_pinv = self.design.model.J_pinv
        self.nominal: VehicleParams | QuarterCarParams | None = nominal

    @classmethod
    def from_gain(
        cls,
        K: Sequence[float] | Sequence[Sequence[float]] | np.ndarray,
        nominal: VehicleParams | QuarterCarParams | None = None,
    ) -> HInfinityController:
        """A controller with a given gain (no design is run): K (C, n) on the state of
        the ``nominal`` vehicle (units `LinearVehicle.gain_units`); without ``nominal``,
        or for a quarter car, also four numbers on [z_s - z_u, z_u - z_r, ż_s, ż_u]."""
        model = linear_vehicle(nominal) if nominal is not None else None
        n_c, n = (model.n_corners, model.n_states) if model is not None else (1, 4)
        gain = np.asarray(K, dtype=float)
        if gain.shape not in ((n_c, n), *(((n,),) if n_c == 1 else ())):
            raise ValueError(
                f"HInfinityController.from_gain: K must be {n_c} x {n} finite numbers "
                f"(one row per corner), got {K!r}"
            )
        if not np.all(np.isfinite(gain)):
            raise ValueError(f"HInfinityController.from_gain: K must be finite, got {K!r}")
        self = cls.__new__(cls)
        self.design = None
        self.model = model
        self.K = gain.reshape(n_c, n)
        self.J_pinv = model.J_pinv if model is not None else np.ones((1, 1))
        self.nominal = nominal
        return self

    def delay_margin(self) -> DelayMargin | None:
        """Delay margin of K on the nominal linear model (None without nominal params)."""
        if self.design is not None:
            return self.design.delay_margin
        if self.model is None:
            return None
        return delay_margin(self.model.A, self.model.B_u, self.K)

    def describe(self) -> dict:
        if self.model is not None:
            gain = self.model.gain_dict(self.K)
        else:
            gain = dict(zip(STATE_NAMES, self.K[0].tolist(), strict=True))
        out: dict = {"name": self.name, "K": gain}
        if self.design is not None:
            out["design"] = self.design.as_dict()
        else:
            out["design"] = "gain given directly"
            margin = self.delay_margin()
            if margin is not None:
                out["delay_margin"] = margin.as_dict()
        if self.nominal is not None:
            out["nominal_params"] = nominal_dict(self.nominal)
        return out


def _gain_option(nominal: VehicleParams, value: Any) -> list[float] | list[list[float]]:
    """The ``gain`` option: n numbers for a quarter car, one row of n per corner else."""
    n = 2 * (len(nominal.dofs) + nominal.n_corners)
    if nominal.n_corners == 1:
        return option_numbers("hinf", "gain", value, n)
    rows = option_rows("hinf", "gain", value, nominal.n_corners)
    return [option_numbers("hinf", f"gain[{i}]", row, n) for i, row in enumerate(rows)]


def build(nominal: VehicleParams, delay_estimate: object,
          options: Mapping[str, Any]) -> HInfinityController:  # fmt: skip
    """The ``hinf`` of a scenario: designed, or with the given gain."""
    if "gain" in options:
        if len(options) > 1:
            others = sorted(set(options) - {"gain"})
            raise InputError(f"controller 'hinf': option '{others[0]}' has no effect with 'gain'")
        return HInfinityController.from_gain(_gain_option(nominal, options["gain"]), nominal)
    ratio = suboptimality_option("hinf", options)
    limits = limits_from_options("hinf", options)
    try:
        return HInfinityController(nominal, limits, ratio)
    except (ValueError, FloatingPointError) as exc:
        raise InputError(f"controller 'hinf': no design for suboptimality = {ratio:g}: {exc}"
                         ) from None  # fmt: skip


ENTRY = ControllerEntry(
    name="hinf",
    description=described("hinf"),
    cls=HInfinityController,
    options=(
        Option("gain", "N/m, N s/m", "use this K instead of designing one (four numbers for "
               "a quarter car; C rows of 2 (D + C) numbers)"),
        Option("suboptimality", "1", "design γ / γ_opt (default 1.05, our choice)"),
        *limit_options(),
    ),
    build=build,
    law=lambda controller, n_corners, n_dofs: controller.law(n_corners, n_dofs),
)
