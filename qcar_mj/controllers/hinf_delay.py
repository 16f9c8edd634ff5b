"""Delay-aware H∞ state feedback: the delay-free design of `hinf` on the plant with a Padé
model of an input delay h_max, in the spirit of the paper's ref. [35].

Ref. [35] (Du & Zhang, J. Sound Vib. 301 (2007)) designs a memoryless H∞ state feedback
for a quarter car with an actuator delay by delay-dependent matrix inequalities (an SDP
solver). qcar_mj has no SDP solver; this module takes the other classical route: the
delay e^{-s h_max} of each actuator is replaced by its [N/N] Padé approximant (a
finite-dimensional, all-pass, non-minimum-phase model of the delay), the plant is
augmented with its states, and the same Riccati γ-iteration as `hinf` designs a state
feedback on the augmented state. The controller knows its own command, so it runs the
Padé model on it and reconstructs the Padé states itself; the gain is then implementable
from the same measurements as `hinf` plus the controller's memory of what it sent.

Method (every choice labelled "our choice" is ours, not the paper's or ref. [35]'s).

1. Plant and outputs: exactly those of `qcar_mj.controllers.hinf` (`linear_vehicle` of
   the nominal vehicle, `hinf.design_outputs`: z̈_s, z_s - z_u, z_u - z_r per corner over
   the same `DesignLimits`, the effort outputs when D_e' D_e is singular), written in
   terms of the force the actuator *applies*, u_a. So the H∞ objective is the same as
   the delay-free design's and the two are compared on one footing.
2. Delay model: per corner u_a ≈ C_p ξ + D_p u, ξ̇ = A_p ξ + B_p u (`delay_margin.pade_delay`,
   order N, delay h_max), u the commanded force. Augmented plant on x_a = [x, ξ_1, ..., ξ_C]::

       A_a = [[A, B_u C_P], [0, A_P]],   B_a = [B_u D_P; B_P],   B_wa = [B_w; 0]
       C_ea = [C_e, D_e C_P],            D_ea = D_e D_P

   with A_P = I_C ⊗ A_p etc.; D_p = ±1, so D_ea' D_ea = D_e' D_e and the problem is
   regular exactly when the delay-free one is.
3. γ-iteration (`hinf.optimal_gamma`) and the central gain at `hinf.GAMMA_SUBOPTIMALITY`
   × γ_opt (1.05, our choice, the *same* margin as the delay-free design so only the delay
   model differs): u = K x_a = K_x x + K_ξ ξ.
4. Implementation: ξ is driven by the controller's own commands, held between control
   instants, so it is advanced exactly (zero-order-hold discretisation of the Padé model
   over the elapsed time) at every call: ξ(t_k) = Φ ξ(t_{k-1}) + Γ u_{k-1}. ξ = 0 at the
   first call (the queue's command before t_0 is 0 N in every bundled scenario). The
   states follow the command the controller returned (before any ``force_limit_N`` clip;
   the bundled scenarios set none).
5. Delay margin: of the *dynamic* controller ξ̇ = (A_p + B_p K_ξ) ξ + B_p K_x x,
   u = K_ξ ξ + K_x x on the linear plant with a true constant delay τ on every actuator
   and none inside the controller (`delay_margin.dynamic_delay_margin`): stable for all
   0 <= τ < τ_max. Designed for h_max, it is not guaranteed ≥ h_max; it is computed and
   reported (and a test asserts it for scenario 2).

Padé order N = 2 (`PADE_ORDER`, our choice): on the quarter car at h_max = 25 ms and
γ = 1.05 γ_opt, the delay margin is 54.8 ms with N = 1, 67.1 ms with N = 2 and 67.6 ms
with N = 3: N = 1 is not converged (its phase lag at the 50-60 rad/s wheel-hop band is
74° against the delay's 86°), N = 2 is within 1 % of N = 3, and each order adds a
state per corner.

h_max: the ``h_max_s`` argument; the registry defaults it to the largest declared bound
(`DelayProfile.max_delay_s`) of the controller's delay estimates, i.e. the scenario's
peak delay when ``delay_estimate = "true"``. With h_max = 0 there is no delay to model:
the design is then the delay-free `hinf` design itself (the same K) and says so.

What it does not cover: the margin is for a *constant* delay on the linear model; the
scenarios' delay varies in time (|dh/dt| <= 0.0314 in paper-2), for which a constant-delay
margin is a necessary condition, not a proof (ref. [35]'s LMIs cover that case).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.linalg import expm

from qcar_mj.controllers.base import CommandHistory, Measurement
from qcar_mj.controllers.catalog import described
from qcar_mj.controllers.delay_margin import (
    DelayMargin,
    DynamicStateFeedback,
    dynamic_delay_margin,
    pade_delay,
)
from qcar_mj.controllers.design_cache import remembered
from qcar_mj.controllers.entry import ControllerEntry, Option, option_number
from qcar_mj.controllers.hinf import (
    GAMMA_SUBOPTIMALITY,
    HInfinityDesign,
    design_hinf,
    design_outputs,
    hinf_norm,
    optimal_gamma,
    solve_hinf_riccati,
    suboptimality_option,
)
from qcar_mj.controllers.linear_model import (
    DesignLimits,
    LinearVehicle,
    OutputScales,
    gain_summary,
    limit_options,
    limits_from_options,
    linear_vehicle,
    nominal_dict,
    state_from_measurement,
)
from qcar_mj.errors import InputError
from qcar_mj.vehicle.params import QuarterCarParams, VehicleParams

__all__ = [
    "ENTRY",
    "MAX_DESIGN_DELAY_S",
    "MAX_PADE_ORDER",
    "MIN_DESIGN_DELAY_S",
    "PADE_ORDER",
    "DelayAwareHInfinityController",
    "DelayAwareHInfinityDesign",
    "PadeAugmentedPlant",
    "augmented_plant",
    "build",
    "design_hinf_delay",
    "peak_delay_s",
    "zoh_pade_step",
]

#: Order of the Padé approximant of the delay (our choice; module docstring).
PADE_ORDER = 2
#: Highest Padé order accepted (each adds a state per corner; 3 is already converged).
MAX_PADE_ORDER = 6
#: Range of a designed-for delay h_max > 0 (s, our choice): 0.1 ms (a tenth of the
#: bundled timestep; the Padé poles at ~2N / h_max are then ~10^4-10^5 rad/s) to 1 s
#: (forty times the largest delay of the bundled scenarios, 25 ms). Outside it the Padé
#: model's poles overflow the arithmetic (h_max = 1e-300) or sit numerically on the
#: imaginary axis (1e6 s: the H∞-norm bisection looped for ever).
MIN_DESIGN_DELAY_S = 1e-4
MAX_DESIGN_DELAY_S = 1.0


@dataclasses.dataclass(frozen=True, eq=False)
class PadeAugmentedPlant:
    """The design plant with the Padé delay model (module docstring, step 2).

    Attributes
    ----------
    A, B_u, B_w
        (n + C N, ·) augmented state, command and road-velocity matrices.
    C_e, D_e
        performance outputs on the augmented state and the command.
    A_p, B_p, C_p, D_p
        the one-corner Padé model of the delay ``h_max_s``, (N, N),
        (N, 1), (1, N), (1, 1): `pade_delay`'s realisation with ξ scaled by
        1 / t, t = |B_p| / |B_u[:, 0]| (the same transfer function; `augmented_plant`).
    h_max_s
        the modelled delay (s).
    order
        N.
    """

    A: np.ndarray
    B_u: np.ndarray
    B_w: np.ndarray
    C_e: np.ndarray
    D_e: np.ndarray
    A_p: np.ndarray
    B_p: np.ndarray
    C_p: np.ndarray
    D_p: np.ndarray
    h_max_s: float
    order: int


def augmented_plant(
    model: LinearVehicle, C_e: np.ndarray, D_e: np.ndarray, h_max_s: float, order: int
) -> PadeAugmentedPlant:
    """The plant ``model`` with outputs (C_e, D_e) in the applied force, augmented with an
    [order/order] Padé model of a delay ``h_max_s`` (s) on every actuator."""
    A_p, B_p, C_p, D_p = pade_delay(h_max_s, order)
    # A similarity ξ -> ξ / t (the same delay model): the Padé input rows get the size of
    # the plant's force-input rows. Unscaled, |B_p| ~ 1/h_max made ‖H‖ of the Riccati
    # Hamiltonian ~1e10, and its imaginary-axis test (relative to ‖H‖) then took the
    # full car's slowest modes (|Re| 3.7 1/s) for imaginary ones at every γ.
    t = np.linalg.norm(B_p) / np.linalg.norm(model.B_u[:, :1])
    B_p, C_p = B_p / t, C_p * t
    eye = np.eye(model.n_corners)
    A_P, B_P, C_P, D_P = (np.kron(eye, M) for M in (A_p, B_p, C_p, D_p))
    n, k = model.n_states, A_P.shape[0]
    A = np.block([[model.A, model.B_u @ C_P], [np.zeros((k, n)), A_P]])
    B_u = np.vstack([model.B_u @ D_P, B_P])
    B_w = np.vstack([model.B_w, np.zeros((k, model.B_w.shape[1]))])
    return PadeAugmentedPlant(
        A=A, B_u=B_u, B_w=B_w, C_e=np.hstack([C_e, D_e @ C_P]), D_e=D_e @ D_P,
        A_p=A_p, B_p=B_p, C_p=C_p, D_p=D_p, h_max_s=float(h_max_s), order=int(order),
    )  # fmt: skip


@dataclasses.dataclass(frozen=True, eq=False)
class DelayAwareHInfinityDesign:
    """The delay-aware H∞ design (module docstring); forces in N, SI throughout.

    Attributes
    ----------
    K_x
        (C, n) gain on the plant state x (units `LinearVehicle.gain_units`).
    K_xi
        (C, C N) gain on the Padé states (N per N s^0: ξ has the units of a force
        times the realisation's scaling; zeros (C, 0) with h_max = 0).
    h_max_s
        the delay designed for (s).
    pade_order
        N (0 with h_max = 0).
    gamma_optimal, gamma_design
        γ_opt and the design γ on the augmented model
        (s/m; e dimensionless, w in m/s); with h_max = 0 those of `hinf`.
    gamma_achieved
        closed-loop H∞ norm from ż_r to e on the augmented (Padé) model.
    gamma_optimal_delay_free
        γ_opt of the delay-free problem (the same outputs).
    closed_loop_poles
        eigenvalues of the augmented closed loop (1/s).
    controller
        the implementable dynamic state feedback x -> u.
    delay_margin
        of ``controller`` on the nominal linear plant with a true delay.
    limits, scales, control_effort_output, model
        as in `hinf.HInfinityDesign`.
    plant
        the augmented design plant (None with h_max = 0).
    """

    K_x: np.ndarray
    K_xi: np.ndarray
    h_max_s: float
    pade_order: int
    gamma_optimal: float
    gamma_design: float
    gamma_achieved: float
    gamma_optimal_delay_free: float
    closed_loop_poles: np.ndarray
    controller: DynamicStateFeedback
    delay_margin: DelayMargin
    limits: DesignLimits
    scales: OutputScales
    control_effort_output: str
    model: LinearVehicle
    plant: PadeAugmentedPlant | None

    @property
    def params(self) -> VehicleParams:
        """The (linearised) nominal vehicle designed on."""
        return self.model.params

    def as_dict(self) -> dict:
        """JSON-able summary."""
        method = (
            f"state-feedback H-infinity on the plant with a [{self.pade_order}/"
            f"{self.pade_order}] Pade model of a {self.h_max_s * 1e3:.6g} ms input delay, "
            "Riccati gamma-iteration"
            if self.pade_order
            else "state-feedback H-infinity, Riccati gamma-iteration (h_max = 0: the "
            "delay-free design)"
        )
        return {
            **gain_summary(method, self.K_x, self.closed_loop_poles, self.delay_margin,
                           self.model, self.scales),
            "K_pade": self.K_xi.tolist(),
            "h_max_s": self.h_max_s,
            "pade_order": self.pade_order,
            "gamma_optimal": self.gamma_optimal,
            "gamma_design": self.gamma_design,
            "gamma_achieved": self.gamma_achieved,
            "gamma_optimal_delay_free": self.gamma_optimal_delay_free,
            "control_effort_output": self.control_effort_output,
        }  # fmt: skip


def _from_delay_free(design: HInfinityDesign) -> DelayAwareHInfinityDesign:
    n_c, n = design.K.shape
    controller = DynamicStateFeedback(
        np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n_c, 0)), design.K.copy()
    )
    return DelayAwareHInfinityDesign(
        K_x=design.K, K_xi=np.zeros((n_c, 0)), h_max_s=0.0, pade_order=0,
        gamma_optimal=design.gamma_optimal, gamma_design=design.gamma_design,
        gamma_achieved=design.gamma_achieved,
        gamma_optimal_delay_free=design.gamma_optimal,
        closed_loop_poles=design.closed_loop_poles, controller=controller,
        delay_margin=design.delay_margin, limits=design.limits, scales=design.scales,
        control_effort_output=design.control_effort_output, model=design.model, plant=None,
    )  # fmt: skip


@remembered
def design_hinf_delay(
    nominal: VehicleParams | QuarterCarParams,
    h_max_s: float,
    limits: DesignLimits | None = None,
    suboptimality: float = GAMMA_SUBOPTIMALITY,
    pade_order: int = PADE_ORDER,
) -> DelayAwareHInfinityDesign:
    """The delay-aware H∞ design for an input delay ``h_max_s`` (s) on every actuator
    (module docstring). ``h_max_s = 0`` gives the delay-free `hinf.design_hinf` design.

    Raises
    ------
    ValueError
        h_max_s < 0 or not finite, suboptimality <= 1, pade_order not an
        integer in 1..`MAX_PADE_ORDER`.
    """
    if not (isinstance(h_max_s, int | float) and _designable_delay(h_max_s)):
        raise ValueError(
            f"h_max_s must be 0 or from {MIN_DESIGN_DELAY_S:g} to {MAX_DESIGN_DELAY_S:g} s, "
            f"got {h_max_s!r}"
        )
    if not suboptimality > 1.0:
        raise ValueError(f"suboptimality must be > 1, got {suboptimality!r}")
    if (isinstance(pade_order, bool) or not isinstance(pade_order, int)
            or not 1 <= pade_order <= MAX_PADE_ORDER):  # fmt: skip
        raise ValueError(
            f"pade_order must be an integer from 1 to {MAX_PADE_ORDER}, got {pade_order!r}"
        )
    if h_max_s == 0.0:
        return _from_delay_free(design_hinf(nominal, limits, suboptimality))
    limits = limits or DesignLimits()
    model = linear_vehicle(nominal)
    C_e, D_e, scales, why = design_outputs(model, limits)
    free_gamma = optimal_gamma(model.A, model.B_u, model.B_w, C_e, D_e)
    plant = augmented_plant(model, C_e, D_e, float(h_max_s), pade_order)
    gamma_opt = optimal_gamma(plant.A, plant.B_u, plant.B_w, plant.C_e, plant.D_e)
    gamma = suboptimality * gamma_opt
    sol = solve_hinf_riccati(plant.A, plant.B_u, plant.B_w, plant.C_e, plant.D_e, gamma)
    assert sol.admissible and sol.K is not None, sol.reason
    K = sol.K
    n = model.n_states
    K_x, K_xi = K[:, :n].copy(), K[:, n:].copy()
    eye = np.eye(model.n_corners)
    A_P, B_P = np.kron(eye, plant.A_p), np.kron(eye, plant.B_p)
    controller = DynamicStateFeedback(A_P + B_P @ K_xi, B_P @ K_x, K_xi, K_x)
    A_cl = plant.A + plant.B_u @ K
    return DelayAwareHInfinityDesign(
        K_x=K_x, K_xi=K_xi, h_max_s=float(h_max_s), pade_order=pade_order,
        gamma_optimal=gamma_opt, gamma_design=gamma,
        gamma_achieved=hinf_norm(A_cl, plant.B_w, plant.C_e + plant.D_e @ K),
        gamma_optimal_delay_free=free_gamma, closed_loop_poles=np.linalg.eigvals(A_cl),
        controller=controller,
        delay_margin=dynamic_delay_margin(model.A, model.B_u, controller),
        limits=limits, scales=scales, control_effort_output=why, model=model, plant=plant,
    )  # fmt: skip


def zoh_pade_step(A_p: np.ndarray, B_p: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(Φ, Γ): the Padé model advanced exactly over ``dt_s`` (s) with its input held,
    ξ(t + dt) = Φ ξ(t) + Γ u; shapes (N, N), (N,)."""
    k = A_p.shape[0]
    block = np.zeros((k + 1, k + 1))
    block[:k, :k] = A_p
    block[:k, k] = B_p[:, 0]
    E = expm(block * dt_s)
    return E[:k, :k], E[:k, k]


class DelayAwareHInfinityController:
    """u = K_x x + K_ξ ξ (N per corner): the delay-aware H∞ law (module docstring).

    x is the state of `qcar_mj.controllers.linear_model` (as for ``hinf``; needs z_r);
    ξ (C, N) the Padé states, advanced at every call over the time since the previous
    call with the command returned then (`zoh_pade_step`, cached per interval length).
    Internal signal ``pade_applied_force`` (N per corner): the Padé model's estimate
    C_p ξ + D_p u of the force the actuator applies at this instant, u(t - h_max).
    """

    name = "hinf-delay"

    def __init__(
        self,
        nominal: VehicleParams | QuarterCarParams,
        h_max_s: float,
        limits: DesignLimits | None = None,
        suboptimality: float = GAMMA_SUBOPTIMALITY,
        pade_order: int = PADE_ORDER,
    ) -> None:
        self.design = design_hinf_delay(nominal, h_max_s, limits, suboptimality, pade_order)
        self.nominal = nominal
        self.K_x = self.design.K_x
        self.K_xi = self.design.K_xi
        self.J_pinv = self.design.model.J_pinv
        plant = self.design.plant
        self.internal_names: tuple[str, ...] = ("pade_applied_force",) if plant else ()
        self.internal_units: tuple[str, ...] = ("N",) if plant else ()
        n_c = self.K_x.shape[0]
        self._order = self.design.pade_order
        self._A_p = plant.A_p if plant else np.zeros((0, 0))
        self._B_p = plant.B_p if plant else np.zeros((0, 1))
        self._C_p = plant.C_p[0] if plant else np.zeros(0)
        self._D_p = float(plant.D_p[0, 0]) if plant else 1.0
        self._steps: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._n_c = n_c
        self.reset()

    def reset(self) -> None:
        self.xi = np.zeros((self._n_c, self._order))
        self._t_prev: float | None = None
        self._u_prev = np.zeros(self._n_c)
        self._estimate = np.zeros(self._n_c)

    def _advance(self, t_s: float) -> None:
        if self._t_prev is None or self._order == 0:
            return
        dt = t_s - self._t_prev
        if dt < 0.0:
            raise ValueError(f"hinf-delay: time went backwards ({self._t_prev} -> {t_s} s)")
        step = self._steps.get(dt)
        if step is None:
            step = self._steps[dt] = zoh_pade_step(self._A_p, self._B_p, dt)
        phi, gamma = step
        self.xi = self.xi @ phi.T + np.outer(self._u_prev, gamma)

    def __call__(self, measurement: Measurement, history: CommandHistory) -> np.ndarray:
        self._advance(measurement.t_s)
        x = state_from_measurement(measurement, self.J_pinv)
        u = self.K_x @ x
        if self._order:
            u = u + self.K_xi @ self.xi.reshape(-1)
            self._estimate = self.xi @ self._C_p + self._D_p * u
        self._t_prev = float(measurement.t_s)
        self._u_prev = u.copy()
        return u

    def internals(self) -> np.ndarray:
        if not self._order:
            return np.zeros((0, self._n_c))
        return self._estimate[None, :].copy()

    def delay_margin(self) -> DelayMargin:
        """Delay margin of the dynamic law on the nominal linear model (s)."""
        return self.design.delay_margin

    def describe(self) -> dict:
        return {
            "name": self.name,
            "K": self.design.model.gain_dict(self.K_x),
            "design": self.design.as_dict(),
            "nominal_params": nominal_dict(self.nominal),
        }


def _designable_delay(h_s: float) -> bool:
    """h_s (s) is 0 (delay-free) or within [`MIN_DESIGN_DELAY_S`, `MAX_DESIGN_DELAY_S`]."""
    return h_s == 0.0 or (math.isfinite(h_s) and MIN_DESIGN_DELAY_S <= h_s <= MAX_DESIGN_DELAY_S)


def peak_delay_s(delay_estimate: object) -> float:
    """The largest declared bound ``max_delay_s`` (s) of a delay profile or a sequence of
    them (one per corner): the registry's default h_max."""
    profiles: Sequence = (
        delay_estimate if isinstance(delay_estimate, Sequence) else (delay_estimate,)
    )
    return max(float(p.max_delay_s) for p in profiles)


def build(nominal: VehicleParams, delay_estimate: object,
          options: Mapping[str, Any]) -> DelayAwareHInfinityController:  # fmt: skip
    """The ``hinf-delay`` of a scenario: h_max given or the estimate's peak."""
    name = "hinf-delay"
    given = "h_max_s" in options
    h_max = option_number(name, "h_max_s", options["h_max_s"]) if given else (
        peak_delay_s(delay_estimate))  # fmt: skip
    if not _designable_delay(h_max):
        raise InputError(
            f"controller '{name}': option 'h_max_s' "
            f"{'' if given else '(default: the delay estimate peak) '}must be 0 or from "
            f"{MIN_DESIGN_DELAY_S:g} to {MAX_DESIGN_DELAY_S:g} s, got {h_max!r}"
        )
    order = options.get("pade_order", PADE_ORDER)
    if (isinstance(order, bool) or not isinstance(order, int)
            or not 1 <= order <= MAX_PADE_ORDER):  # fmt: skip
        raise InputError(
            f"controller '{name}': option 'pade_order' must be an integer from 1 to "
            f"{MAX_PADE_ORDER}, got {order!r}"
        )
    ratio = suboptimality_option(name, options)
    limits = limits_from_options(name, options)
    try:
        return DelayAwareHInfinityController(nominal, h_max, limits, ratio, order)
    except (ValueError, FloatingPointError) as exc:
        raise InputError(
            f"controller '{name}': no design for h_max_s = {h_max:g} s, pade_order = {order}, "
            f"suboptimality = {ratio:g}: {exc}"
        ) from None


ENTRY = ControllerEntry(
    name="hinf-delay",
    description=described("hinf-delay"),
    cls=DelayAwareHInfinityController,
    options=(
        Option("h_max_s", "s", "the delay designed for (default: the delay estimate's peak)"),
        Option("pade_order", "1", "the Padé approximant's order, 1-6 (default 2)"),
        Option("suboptimality", "1", "design γ / γ_opt (default 1.05, our choice)"),
        *limit_options(),
    ),
    build=build,
    no_law_reason="a dynamic law: its Padé states are memory (advanced in Python with "
    "numpy's matrix products), which the compiled laws do not carry",
)
