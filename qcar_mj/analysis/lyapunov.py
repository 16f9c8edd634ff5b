"""Audit of the paper's Lyapunov argument, eq. (6)-(22), on a recorded closed-loop run.

The paper's finite-time proof needs the lumped terms ω_1 .. ω_4 of eq. (8) to stay
below the gains: |ω_i| < w_i < k_i (condition (14)). Then V̇ <= -√2 θ V^{1/2} (eq. (21))
and z reaches 0 within T_r <= |z(0)| / min_i (k_i - w_i) (eq. (22)). The paper never
checks (14) for its gains k_i = 1. `audit` does, with numbers, from a `Trajectory` of
`qcar_mj.controllers.smc.SlidingModeController`.

Two sets of ω are evaluated at every control instant t_k, both from the TRUE plant
signals in the trajectory (states, road z_r, ż_r, disturbance F_L, applied force
u_h = ``u_applied``), the plant's parameters and the delay profile's rate ḣ(t):

``omega`` (eq. (8) as printed). With ψ = -F_s - F_d (plant parameters, eq. (2)),
F_t = k_f (z_u - z_r), F_b = b_f (ż_u - ż_r), the controller's ``u_integral`` (the
paper's "z_u", N s) and u_1, u_2 from the recorded internals::

    ω_1 = -z_u / m̂_s
    ω_2 = (ψ + F_L) / m_s - α̇_1 + ḣ u_h / m̂_s + u_2 / m̂_s
    ω_3 =  z_u / m̂_u
    ω_4 = (-ψ - F_t - F_b) / m_u - α̇_2 - ḣ u_h / m̂_u - u_1 / m̂_u

m_s, m_u are the plant's masses where a term comes from the dynamics (ẋ_2, ẋ_4) and
m̂_s, m̂_u the controller's nominal ones where it comes from the controller's own
definitions (z_u / m̂ and u_i = m̂ (...)). The paper has one m_s; with nominal = plant
the two readings agree.

``omega_effective`` (what the proof actually needs). The values that make eq. (10)
an identity for the controller as built (its nominal masses, its delay estimate ĥ,
its ``z4_zu_sign`` σ, the force limit if any): ω_1 = ż_1 - z_2 - α_1 + ẏ_d,
ω_2 = ż_2 - u_1/m̂_s, ω_3 = ż_3 - z_4 - α_2, ω_4 = ż_4 + u_2/m̂_u, i.e. with
ż_u = u(t) - (1 - dĥ/dt) u(t - ĥ(t)) of the held, limited command::

    ω_1 = -z_u / m̂_s
    ω_2 = (ψ + u_h + F_L) / m_s - α̇_1 + ż_u / m̂_s - u_1 / m̂_s
    ω_3 = -σ z_u / m̂_u
    ω_4 = (-ψ - F_t - F_b - u_h) / m_u - α̇_2 + σ ż_u / m̂_u + u_2 / m̂_u

With nominal = plant, ĥ = h, no force limit and σ = -1 these equal ``omega`` exactly
(the paper's derivation uses z_4 = x_4 - α_2 - z_u/m_u). With eq. (5) as printed
(σ = +1) ω_4 differs by 2 ż_u / m̂_u: the u_2 term then enters ż_4 with the sign that
*increases* |z_4|, and eq. (12) does not follow from eq. (10).

α̇_1, α̇_2 are central finite differences (``numpy.gradient``) of the recorded
``alpha1``, ``alpha2``. With sgn, α_1 = ẏ_d - k_1 sgn(z_1) jumps by 2 k_1 at every
sign change of z_1: α̇_1 is a Dirac impulse there, the finite difference shows it as
about k_1 / T_c, and no finite w_2 bounds ω_2 (likewise ω_4 at sign changes of z_3).
The audit counts those switches and also gives max |ω_i| between them.

Also reported: the measured time after which V (eq. (6)) stays below a threshold, the
fraction of control periods with V non-increasing, and the bound T_r of eq. (22) with
w_i = the observed max |ω_i| (None, with the reason, whenever some k_i <= w_i).

Why (14) can never hold, for any gains (`StructuralBound`). ω_2 contains u_2 / m̂_s with
u_2 = m̂_u (z_3 + k_4 sgn z_4): at every sign change of z_4 it jumps by 2 (m̂_u/m̂_s) k_4
while no other term of ω_2 depends on sgn z_4, so w_2 >= (m̂_u/m̂_s) k_4. Likewise ω_4
contains -u_1 / m̂_u with u_1 = m̂_s (-z_1 - k_2 sgn z_2), so w_4 >= (m̂_s/m̂_u) k_2. Then
(14) asks k_4 > w_4 >= (m̂_s/m̂_u) k_2 > (m̂_s/m̂_u) w_2 >= k_4: a contradiction. The audit
shows the two lower bounds beside the measured max |u_2/m̂_s| and |u_1/m̂_u|.

Why V = 0 is not invariant under road input. V = 0 means z_s = z_u = 0 and ż_s = ż_u = 0
(α = 0 there). Staying there needs z̈_s = 0, i.e. u_h = 0, and z̈_u = 0, i.e.
u_h = k_f z_r + b_f ż_r, both at once: impossible while k_f z_r + b_f ż_r ≠ 0. The audit
reports the largest road forcing (k_f z_r + b_f ż_r) / m_u and the share of the window
in which it is not zero. (14) is only sufficient: its failure does not by itself prove
that V cannot reach zero; that is measured separately (V, and a boundary-layer variant
in the reproduction, which converges although (14) fails).
"""

from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Mapping
from typing import Any

import numpy as np

from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.controllers.smc import GAIN_UNITS, SlidingModeController, SmcSettings
from qcar_mj.inputs.delay import STAGE_TIME_TOL_S, DelayProfile, delay_from_config
from qcar_mj.vehicle.params import QuarterCarParams, VehicleParams

__all__ = [
    "ALPHA_JUMP_FRACTION",
    "DEFAULT_V_THRESHOLD",
    "OMEGA_UNITS",
    "REQUIRED_INTERNALS",
    "RESIDUAL_WINDOW_S",
    "ROAD_FORCE_TOL_N",
    "BoundCheck",
    "LyapunovAudit",
    "ReachingBound",
    "StructuralBound",
    "audit",
    "delay_from_metadata",
    "reaching_time_bound",
]

#: Default threshold on V for the measured settling time (V in mixed units squared:
#: m^2 and (m/s)^2, as eq. (6) adds them).
DEFAULT_V_THRESHOLD = 1e-6
#: A change of α_i by more than this fraction of its gain k within one control period
#: counts as a switch (a sgn flip changes α by 2 k, a flip to or from 0 by k).
ALPHA_JUMP_FRACTION = 0.5
#: Road forcing below this (N) counts as "the road is still" (our choice: 1 mN).
ROAD_FORCE_TOL_N = 1e-3
#: The final stretch of a run over which the residual |z_s| amplitude is measured (s).
RESIDUAL_WINDOW_S = 1.0
#: Keys of a profile's describe() that are derived, not parameters of the profile.
_DERIVED_DELAY_KEYS = ("max_delay_s", "max_rate")

REQUIRED_INTERNALS = SlidingModeController.internal_names
OMEGA_UNITS = ("m/s", "m/s^2", "m/s", "m/s^2")


@dataclasses.dataclass(frozen=True)
class BoundCheck:
    """Condition (14) for one i: k_i > w_i = max |ω_i| over the audited window.

    Attributes
    ----------
    index
        i (1..4).
    gain
        k_i (unit: `GAIN_UNITS[i-1]`, the same as ω_i's).
    max_abs
        w_i, the largest |ω_i| seen.
    time_of_max_s
        when it was seen (s).
    max_abs_between_switches
        largest |ω_i| at instants whose α̇ finite difference
        is not touched by an α switch (equal to max_abs for i = 1, 3); None if
        there are no such instants.
    holds
        k_i > max_abs.
    fraction_below
        fraction of instants with |ω_i| < k_i.
    """

    index: int
    gain: float
    max_abs: float
    time_of_max_s: float
    max_abs_between_switches: float | None
    holds: bool
    fraction_below: float

    def as_dict(self) -> dict:
        return {**dataclasses.asdict(self), "unit": OMEGA_UNITS[self.index - 1]}


@dataclasses.dataclass(frozen=True)
class ReachingBound:
    """T_r of eq. (22): |z(t_0)| / min_i (k_i - w_i) (s), or None with the reason."""

    time_s: float | None
    reason: str

    def as_dict(self) -> dict:
        return {"time_s": self.time_s, "reason": self.reason}


@dataclasses.dataclass(frozen=True)
class StructuralBound:
    """The lower bounds on w_2, w_4 that make (14) infeasible for any gains (module doc).

    Attributes
    ----------
    w2_lower
        (m̂_u/m̂_s) k_4 (m/s^2); u2_over_ms_max: measured max |u_2 / m̂_s|.
    w4_lower
        (m̂_s/m̂_u) k_2 (m/s^2); u1_over_mu_max: measured max |u_1 / m̂_u|.
    contradiction
        the chain k_4 > w_4 >= (m̂_s/m̂_u) k_2 > (m̂_s/m̂_u) w_2 >= k_4
        (always true: the ratio of the two bounds is 1).
    """

    w2_lower: float
    u2_over_ms_max: float
    w4_lower: float
    u1_over_mu_max: float
    contradiction: bool = True

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True, eq=False)
class LyapunovAudit:
    """What the trajectory says about the assumptions of eq. (8)-(22).

    Arrays are over the audited window t >= t0 (n instants).

    Attributes
    ----------
    t_s
        (n,) instants (s).
    omega
        (n, 4) ω_1 .. ω_4 of eq. (8) (units `OMEGA_UNITS`).
    omega_effective
        (n, 4) the ω that make eq. (10) exact for the controller as built.
    checks, checks_effective
        condition (14) per i, for each set.
    alpha_switches
        (number of α_1 switches, number of α_2 switches) in the window.
    omega_terms
        largest |term| of eq. (8)'s ω_2 and ω_4, by term (for the report).
    z0
        (4,) z_1 .. z_4 at t0.
    t0_s
        start of the window (s).
    V
        (n,) recorded V.
    v_threshold
        the threshold of the settling time.
    settle_time_s
        first instant after which V stays below the threshold (s,
        absolute), or None if V ends above it.
    v_nonincreasing_fraction
        fraction of periods with V_{k+1} <= V_k.
    reaching_bound, reaching_bound_effective
        T_r of eq. (22) for each set.
    settings
        the controller settings audited; delay, delay_estimate: the profiles.
    """

    t_s: np.ndarray
    omega: np.ndarray
    omega_effective: np.ndarray
    checks: tuple[BoundCheck, ...]
    checks_effective: tuple[BoundCheck, ...]
    alpha_switches: tuple[int, int]
    omega_terms: Mapping[str, Mapping[str, float]]
    z0: np.ndarray
    t0_s: float
    V: np.ndarray
    v_threshold: float
    settle_time_s: float | None
    v_nonincreasing_fraction: float
    reaching_bound: ReachingBound
    reaching_bound_effective: ReachingBound
    settings: SmcSettings
    delay: DelayProfile
    delay_estimate: DelayProfile
    structural: StructuralBound | None = None
    road_forcing_max_m_per_s2: float = math.nan
    road_active_fraction: float = math.nan
    residual_zs_amplitude_m: float = math.nan
    final_v_velocity_share: float = math.nan
    residual_abs_z2_m_per_s: float = math.nan

    @property
    def condition_14_holds(self) -> bool:
        """All four k_i > max |ω_i| (eq. (8) as printed)."""
        return all(c.holds for c in self.checks)

    def as_json(self) -> dict[str, Any]:
        """A JSON-able dict of the scalar results (no per-instant arrays)."""
        return {
            "t0_s": self.t0_s,
            "t_end_s": float(self.t_s[-1]),
            "n_instants": len(self.t_s),
            "controller": self.settings.as_dict(),
            "delay": self.delay.describe(),
            "delay_estimate": self.delay_estimate.describe(),
            "condition_14_holds": self.condition_14_holds,
            "checks": [c.as_dict() for c in self.checks],
            "condition_14_holds_effective": all(c.holds for c in self.checks_effective),
            "checks_effective": [c.as_dict() for c in self.checks_effective],
            "alpha_switches": {"alpha1": self.alpha_switches[0], "alpha2": self.alpha_switches[1]},
            "omega_terms_max_abs": {k: dict(v) for k, v in self.omega_terms.items()},
            "z0": self.z0.tolist(),
            "V_max": float(np.max(self.V)),
            "V_final": float(self.V[-1]),
            "v_threshold": self.v_threshold,
            "settle_time_s": self.settle_time_s,
            "v_nonincreasing_fraction": self.v_nonincreasing_fraction,
            "reaching_bound_eq22": self.reaching_bound.as_dict(),
            "reaching_bound_eq22_effective": self.reaching_bound_effective.as_dict(),
            "structural_bound": None if self.structural is None else self.structural.as_dict(),
            "road_forcing_max_m_per_s2": self.road_forcing_max_m_per_s2,
            "road_active_fraction": self.road_active_fraction,
            "residual_zs_amplitude_m": self.residual_zs_amplitude_m,
            "final_v_velocity_share": self.final_v_velocity_share,
            "residual_abs_z2_m_per_s": self.residual_abs_z2_m_per_s,
        }

    def format_markdown(self) -> str:
        """A report section: condition (14), the switches, V and T_r."""
        k = self.settings.gains
        lines = [
            "### Lyapunov audit of the sliding-mode controller (eq. (6)-(22))",
            "",
            f"Window {self.t0_s:g} s to {self.t_s[-1]:g} s ({len(self.t_s)} control instants); "
            f"gains k = ({', '.join(f'{g:g}' for g in k)}) "
            f"({', '.join(GAIN_UNITS)}); delay {self.delay.describe()['type']}, "
            f"estimate {self.delay_estimate.describe()['type']}; "
            f"z4_zu_sign = {self.settings.z4_zu_sign:+g}.",
            "",
            "| i | k_i | max abs ω_i, eq. (8) | between α switches | (14) holds | "
            "share of instants with abs ω_i < k_i | max abs ω_i, effective | "
            "(14) holds, effective |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for c, e in zip(self.checks, self.checks_effective, strict=True):
            between = (
                "-" if c.max_abs_between_switches is None else f"{c.max_abs_between_switches:.4g}"
            )
            lines.append(
                f"| {c.index} | {c.gain:g} {OMEGA_UNITS[c.index - 1]} | {c.max_abs:.4g} "
                f"(t = {c.time_of_max_s:.4g} s) | {between} | {'yes' if c.holds else 'NO'} | "
                f"{100 * c.fraction_below:.1f} % | {e.max_abs:.4g} | "
                f"{'yes' if e.holds else 'NO'} |"
            )
        lines += [
            "",
            f"α_1 switched {self.alpha_switches[0]} times and α_2 {self.alpha_switches[1]} times: "
            "with sgn each switch makes α̇ an impulse (a finite difference shows it as "
            "about k/T_c), so w_2, w_4 are unbounded whenever a sign flips.",
            "",
            "Largest terms of eq. (8): "
            + "; ".join(
                f"ω_{name[-1]}: " + ", ".join(f"{t} {v:.3g}" for t, v in terms.items())
                for name, terms in self.omega_terms.items()
            )
            + ".",
            "",
            f"V(t0) = {self.V[0]:.4g}, max V = {np.max(self.V):.4g}, final V = {self.V[-1]:.4g}; "
            f"V non-increasing in {100 * self.v_nonincreasing_fraction:.1f} % of the periods.",
            "V stays below "
            f"{self.v_threshold:g} from "
            + (
                f"t = {self.settle_time_s:.4g} s."
                if self.settle_time_s is not None
                else "no instant of the run (it never settles)."
            ),
            "",
            "Bound of eq. (22) with w_i = observed max abs ω_i: "
            + _bound_text(self.reaching_bound)
            + "; with the effective ω: "
            + _bound_text(self.reaching_bound_effective)
            + ".",
        ]
        if self.structural is not None:
            b = self.structural
            lines += [
                "",
                "**(14) is infeasible for any gains.** ω_2 holds u_2/m̂_s and ω_4 holds "
                "−u_1/m̂_u, which jump with sgn z_4 and sgn z_2, so w_2 ≥ (m̂_u/m̂_s) k_4 = "
                f"{b.w2_lower:.4g} m/s² (measured max abs u_2/m̂_s = {b.u2_over_ms_max:.4g}) and "
                f"w_4 ≥ (m̂_s/m̂_u) k_2 = {b.w4_lower:.4g} m/s² (measured max abs u_1/m̂_u = "
                f"{b.u1_over_mu_max:.4g}); then k_4 > w_4 ≥ (m̂_s/m̂_u) k_2 > (m̂_s/m̂_u) w_2 "
                "≥ k_4, a contradiction.",
            ]
        if math.isfinite(self.road_forcing_max_m_per_s2):
            lines += [
                "",
                "**V = 0 is not invariant while the road moves**: it needs u_h = 0 and "
                "u_h = k_f z_r + b_f ż_r at once; here (k_f z_r + b_f ż_r)/m_u reaches "
                f"{self.road_forcing_max_m_per_s2:.4g} m/s² and is non-zero in "
                f"{100 * self.road_active_fraction:.1f} % of the window.",
                "",
                f"Residual motion over the last {RESIDUAL_WINDOW_S:g} s: max abs z_s = "
                f"{1e3 * self.residual_zs_amplitude_m:.3g} mm, mean abs z_2 = "
                f"{self.residual_abs_z2_m_per_s:.3g} m/s (k_1 = {k[0]:g} m/s); the velocity "
                f"terms ½z_2² + ½z_4² are {100 * self.final_v_velocity_share:.1f} % of the "
                "final V (V is mostly the relay's velocity error, not displacement).",
            ]
        return "\n".join(lines) + "\n"


def _bound_text(bound: ReachingBound) -> str:
    if bound.time_s is None:
        return f"undefined ({bound.reason})"
    return f"T_r = {bound.time_s:.4g} s"


def delay_from_metadata(metadata: Mapping[str, Any]) -> DelayProfile:
    """Rebuild the run's delay profile from ``trajectory.metadata["delay"]``."""
    table = metadata.get("delay")
    if not isinstance(table, Mapping):
        raise ValueError("audit: the trajectory has no delay metadata; pass delay=...")
    table = {k: v for k, v in table.items() if k not in _DERIVED_DELAY_KEYS}
    try:
        return delay_from_config(table)
    except ValueError as exc:
        raise ValueError(
            f"audit: cannot rebuild the delay from the trajectory metadata ({exc}); pass delay=..."
        ) from None


def _corner_view(trajectory: Trajectory, corner: int) -> types.SimpleNamespace:
    """One corner of a trajectory with 1-D arrays (and internals) under the same names."""
    j = trajectory.corner_index(corner)
    names = ("zs", "zs_dot", "zu", "zu_dot", "zr", "zr_dot", "u", "u_limited", "u_applied",
             "disturbance")  # fmt: skip
    return types.SimpleNamespace(
        t=trajectory.t,
        internals={k: v[:, j] for k, v in trajectory.internals.items()},
        **{name: getattr(trajectory, name)[:, j] for name in names},
    )


def _held(t: np.ndarray, u: np.ndarray, read_s: np.ndarray, initial: float = 0.0) -> np.ndarray:
    """Zero-order-held command u(read⁺) (right limit), ``initial`` before t[0].

    The right limit is read ``STAGE_TIME_TOL_S`` after the read time, as the actuator
    does at the start of a step, so a read time that lands on a push instant within
    rounding gives that push's command on either side of it.
    """
    idx = np.searchsorted(t, read_s + STAGE_TIME_TOL_S, side="right") - 1
    return np.where(idx >= 0, u[np.clip(idx, 0, None)], initial)


def _jumps(alpha: np.ndarray, gain: float) -> np.ndarray:
    """Periods k -> k+1 in which α switched (|Δα| > ALPHA_JUMP_FRACTION · k_i), shape (n-1,)."""
    if gain <= 0.0:
        return np.zeros(len(alpha) - 1, dtype=bool)
    return np.abs(np.diff(alpha)) > ALPHA_JUMP_FRACTION * gain


def _count_switches(alpha: np.ndarray, gain: float) -> int:
    return int(np.count_nonzero(_jumps(alpha, gain)))


def _switch_mask(alpha: np.ndarray, gain: float) -> np.ndarray:
    """Instants whose central difference of α spans a switch, shape (n,)."""
    jump = _jumps(alpha, gain)
    mask = np.zeros(len(alpha), dtype=bool)
    mask[:-1] |= jump
    mask[1:] |= jump
    return mask


def _checks(
    omega: np.ndarray, t: np.ndarray, gains: tuple[float, ...], masks: tuple[np.ndarray | None, ...]
) -> tuple[BoundCheck, ...]:
    out = []
    for i in range(4):
        a = np.abs(omega[:, i])
        j = int(np.argmax(a))
        mask = masks[i]
        if mask is None:
            between: float | None = float(a[j])
        else:
            keep = a[~mask]
            between = float(np.max(keep)) if keep.size else None
        out.append(
            BoundCheck(
                index=i + 1,
                gain=gains[i],
                max_abs=float(a[j]),
                time_of_max_s=float(t[j]),
                max_abs_between_switches=between,
                holds=bool(gains[i] > a[j]),
                fraction_below=float(np.mean(a < gains[i])),
            )
        )
    return tuple(out)


def reaching_time_bound(
    z0: np.ndarray, gains: tuple[float, ...], bounds: tuple[float, ...]
) -> ReachingBound:
    """Eq. (22): sqrt(Σ z_i(0)^2) / min_i (k_i - w_i), or None if some k_i <= w_i."""
    failing = [i + 1 for i in range(4) if not gains[i] > bounds[i]]
    if failing:
        detail = ", ".join(
            f"k_{i} = {gains[i - 1]:g} <= w_{i} = {bounds[i - 1]:.4g}" for i in failing
        )
        return ReachingBound(None, f"condition (14) fails: {detail}")
    theta = min(g - w for g, w in zip(gains, bounds, strict=True))
    norm = float(np.sqrt(np.sum(np.asarray(z0, dtype=float) ** 2)))
    return ReachingBound(norm / theta, f"theta = min(k_i - w_i) = {theta:.4g}")


def audit(
    trajectory: Trajectory,
    plant_params: QuarterCarParams | VehicleParams,
    controller: SlidingModeController | SmcSettings,
    *,
    delay: DelayProfile | None = None,
    delay_estimate: DelayProfile | None = None,
    v_threshold: float = DEFAULT_V_THRESHOLD,
    t0_s: float | None = None,
    corner: int = 0,
) -> LyapunovAudit:
    """Evaluate eq. (8) and (14)-(22) on a sliding-mode run (module docstring).

    Parameters
    ----------
    trajectory
        a run of the sliding-mode controller (its internals recorded).
    plant_params
        the TRUE plant parameters (``vehicle.params``). For a vehicle with
        several corners the audited corner is read as a quarter car with its static
        share of the sprung mass, which is exact only at dynamic index 1.
    controller
        the controller (or its settings) that produced the run.
    delay
        the true actuator delay; None rebuilds it from the trajectory metadata.
    delay_estimate
        the controller's ĥ; None takes the controller's, or ``delay``
        if only settings are given.
    v_threshold
        V level for the measured settling time.
    t0_s
        start of the audited window (s); None for the first instant. z(t0) is
        the z(0) of eq. (22).
    corner
        which corner (index) to audit.

    Raises
    ------
    ValueError
        missing internals, an empty window, no way to get the delay.
    """
    missing = [name for name in REQUIRED_INTERNALS if name not in trajectory.internals]
    if missing:
        raise ValueError(
            f"audit: trajectory lacks the sliding-mode internals {missing} "
            "(was it run with SlidingModeController?)"
        )
    if isinstance(controller, SlidingModeController):
        settings = controller.settings
        if delay_estimate is None:
            delay_estimate = controller.delay_estimates[corner]
    else:
        settings = controller
    if delay is None:
        delay = delay_from_metadata(trajectory.metadata)
    if delay_estimate is None:
        delay_estimate = delay
    if not (math.isfinite(v_threshold) and v_threshold > 0.0):
        raise ValueError(f"audit: v_threshold must be > 0, got {v_threshold!r}")

    tr = _corner_view(trajectory, corner)
    t_all = tr.t
    if len(t_all) < 3:
        raise ValueError("audit: need at least 3 instants")
    internal = {name: np.asarray(tr.internals[name], dtype=float) for name in REQUIRED_INTERNALS}
    # Finite differences and held commands use the whole run, then the window is cut.
    alpha1_dot = np.gradient(internal["alpha1"], t_all)
    alpha2_dot = np.gradient(internal["alpha2"], t_all)
    k1, _, k3, _ = settings.gains
    switch1 = _switch_mask(internal["alpha1"], k1)
    switch2 = _switch_mask(internal["alpha2"], k3)

    p = plant_params.quarter_car(corner) if hasattr(plant_params, "quarter_car") else plant_params
    deflection = tr.zs - tr.zu
    rate = tr.zs_dot - tr.zu_dot
    spring = p.k_s1 * deflection + p.k_n1 * deflection**3
    damper = np.where(rate > 0.0, p.b_e, p.b_c) * rate
    psi = -spring - damper
    tyre = p.k_f * (tr.zu - tr.zr)
    tyre_damper = p.b_f * (tr.zu_dot - tr.zr_dot)
    f_l = tr.disturbance
    u_h = tr.u_applied
    h_dot = delay.rate_array(t_all)
    h_hat = delay_estimate.delay_s_array(t_all)
    h_hat_dot = delay_estimate.rate_array(t_all)
    u_held_hat = _held(t_all, tr.u_limited, t_all - h_hat)
    zu_int_dot = tr.u_limited - (1.0 - h_hat_dot) * u_held_hat

    ms_hat, mu_hat = settings.m_s_kg[corner], settings.m_u_kg[corner]
    sigma = settings.z4_zu_sign
    zu_int = internal["u_integral"]
    u1, u2 = internal["u1"], internal["u2"]

    terms2 = {
        "(psi+F_L)/m_s": (psi + f_l) / p.m_s,
        "-alpha1_dot": -alpha1_dot,
        "h_dot*u_h/m_s": h_dot * u_h / ms_hat,
        "u_2/m_s": u2 / ms_hat,
    }
    terms4 = {
        "-psi/m_u": -psi / p.m_u,
        "-(F_t+F_b)/m_u": -(tyre + tyre_damper) / p.m_u,
        "-alpha2_dot": -alpha2_dot,
        "-h_dot*u_h/m_u": -h_dot * u_h / mu_hat,
        "-u_1/m_u": -u1 / mu_hat,
    }
    omega = np.column_stack(
        [-zu_int / ms_hat, sum(terms2.values()), zu_int / mu_hat, sum(terms4.values())]
    )
    omega_eff = np.column_stack(
        [
            -zu_int / ms_hat,
            (psi + u_h + f_l) / p.m_s - alpha1_dot + zu_int_dot / ms_hat - u1 / ms_hat,
            -sigma * zu_int / mu_hat,
            (-psi - tyre - tyre_damper - u_h) / p.m_u
            - alpha2_dot
            + sigma * zu_int_dot / mu_hat
            + u2 / mu_hat,
        ]
    )

    start = 0 if t0_s is None else int(np.searchsorted(t_all, t0_s, side="left"))
    if start >= len(t_all) - 1:
        raise ValueError(f"audit: t0_s = {t0_s!r} s leaves fewer than 2 instants")
    window = slice(start, None)
    t = t_all[window]
    gains = settings.gains
    masks = (None, switch1[window], None, switch2[window])
    checks = _checks(omega[window], t, gains, masks)
    checks_eff = _checks(omega_eff[window], t, gains, masks)
    jumps1 = _count_switches(internal["alpha1"][window], k1)
    jumps2 = _count_switches(internal["alpha2"][window], k3)

    z0 = np.array([internal[f"z{i}"][start] for i in range(1, 5)])
    V = internal["V"][window]
    above = np.nonzero(V >= v_threshold)[0]
    if above.size == 0:
        settle: float | None = float(t[0])
    elif above[-1] == len(V) - 1:
        settle = None
    else:
        settle = float(t[above[-1] + 1])
    nonincreasing = float(np.mean(np.diff(V) <= 0.0))

    ms_over_mu = ms_hat / mu_hat
    k2, k4 = settings.gains[1], settings.gains[3]
    structural = StructuralBound(
        w2_lower=k4 / ms_over_mu,
        u2_over_ms_max=float(np.max(np.abs(u2[window] / ms_hat))),
        w4_lower=ms_over_mu * k2,
        u1_over_mu_max=float(np.max(np.abs(u1[window] / mu_hat))),
    )
    road_force = p.k_f * tr.zr + p.b_f * tr.zr_dot
    road_w = np.abs(road_force[window])
    last = t >= t[-1] - RESIDUAL_WINDOW_S
    z = np.column_stack([internal[f"z{i}"][window] for i in range(1, 5)])
    v_end = 0.5 * float(np.sum(z[-1] ** 2))
    velocity_share = 0.5 * float(z[-1, 1] ** 2 + z[-1, 3] ** 2) / v_end if v_end > 0 else 0.0

    omega_terms = {
        "omega2": {name: float(np.max(np.abs(v[window]))) for name, v in terms2.items()},
        "omega4": {name: float(np.max(np.abs(v[window]))) for name, v in terms4.items()},
    }
    return LyapunovAudit(
        t_s=t.copy(),
        omega=omega[window].copy(),
        omega_effective=omega_eff[window].copy(),
        checks=checks,
        checks_effective=checks_eff,
        alpha_switches=(jumps1, jumps2),
        omega_terms=omega_terms,
        z0=z0,
        t0_s=float(t[0]),
        V=V.copy(),
        v_threshold=float(v_threshold),
        settle_time_s=settle,
        v_nonincreasing_fraction=nonincreasing,
        reaching_bound=reaching_time_bound(z0, gains, tuple(c.max_abs for c in checks)),
        reaching_bound_effective=reaching_time_bound(
            z0, gains, tuple(c.max_abs for c in checks_eff)
        ),
        settings=settings,
        delay=delay,
        delay_estimate=delay_estimate,
        structural=structural,
        road_forcing_max_m_per_s2=float(np.max(road_w)) / p.m_u,
        road_active_fraction=float(np.mean(road_w > ROAD_FORCE_TOL_N)),
        residual_zs_amplitude_m=float(np.max(np.abs(tr.zs[window][last]))),
        final_v_velocity_share=velocity_share,
        residual_abs_z2_m_per_s=float(np.mean(np.abs(z[last, 1]))),
    )
