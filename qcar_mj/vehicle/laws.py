"""The force laws of the paper's eq. (1), compiled once: every path calls these.

All forces in newtons; deflection d = z_s - z_u (m), positive in extension, its rate
d' (m/s). The MuJoCo passive callback (`qcar_mj.vehicle.plant`), the stepper's event
functions (`qcar_mj.sim.stepping`), the single-run driver's record and the batch engine
evaluate these functions; the independent references (`qcar_mj.reference`) write the
laws out again from the paper, which is the check.

- suspension: F_s + F_d = k_s1 d + k_n1 d³ + c d', c = b_e in extension (d' > 0), b_c
  in compression: a cubic spring and a piecewise-linear damper (`suspension_force_N`);
- tyre: F_t + F_b = k_f (z_u - z_r) + b_f (ż_u - ż_r), the paper's linear tyre (it may
  pull); a unilateral tyre passes at most its static load W on, min(F_t + F_b, W), so
  its contact force W - min(...) = max(0, W - F_t - F_b) never pulls (`wheel_force_N`,
  `tyre_margin_N`: W - (F_t + F_b), which changes sign at lift-off and touch-down);
- the bounded disturbance F_l on the sprung mass (`disturbance_force_N`): none, a
  sinusoid A sin(2π f t + φ), or Coulomb-like strut friction -F_c tanh(d' / v_s);
- an anti-roll bar: -k_arb (d_left - d_right) / t² along its tendon
  (`anti_roll_force_N`, gain k_arb / t²).
"""

from __future__ import annotations

import math

import numba

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)

__all__ = [
    "DISTURBANCE_COULOMB",
    "DISTURBANCE_NONE",
    "DISTURBANCE_SINUSOIDAL",
    "anti_roll_force_N",
    "disturbance_force_N",
    "suspension_force_N",
    "tyre_margin_N",
    "wheel_force_N",
]

#: Disturbance kinds: none; sinusoidal (A N, f Hz, φ rad); Coulomb (F_c N, v_s m/s).
DISTURBANCE_NONE, DISTURBANCE_SINUSOIDAL, DISTURBANCE_COULOMB = 0, 1, 2


@numba.njit(cache=True, inline="always")
def suspension_force_N(k_s1: float, k_n1: float, b_e: float, b_c: float, deflection_m: float,
                       rate_m_per_s: float) -> float:  # fmt: skip
    """F_s + F_d = k_s1 d + k_n1 d³ + (b_e if d' > 0 else b_c) d' (N), along d."""
    damping = b_e if rate_m_per_s > 0.0 else b_c
    return (k_s1 * deflection_m + k_n1 * deflection_m * deflection_m * deflection_m
            + damping * rate_m_per_s)  # fmt: skip


@numba.njit(cache=True, inline="always")
def wheel_force_N(suspension_N: float, z_u_m: float, z_u_dot_m_per_s: float, z_r_m: float,
                  z_r_dot_m_per_s: float, k_f: float, b_f: float,
                  static_load_N: float) -> float:  # fmt: skip
    """The dynamic force on the wheel (N, up): the suspension's F_s + F_d minus the tyre's.

    ``static_load_N`` W: NaN for the paper's linear tyre (F_t + F_b passed on whole), a
    number for the unilateral tyre (at most W passed on: airborne beyond it).
    """
    if static_load_N != static_load_N:  # linear, in its own order of operations
        return (suspension_N - k_f * (z_u_m - z_r_m)
                - b_f * (z_u_dot_m_per_s - z_r_dot_m_per_s))  # fmt: skip
    tyre = k_f * (z_u_m - z_r_m) + b_f * (z_u_dot_m_per_s - z_r_dot_m_per_s)
    return suspension_N - (tyre if tyre < static_load_N else static_load_N)


@numba.njit(cache=True, inline="always")
def tyre_margin_N(z_u_m: float, z_u_dot_m_per_s: float, z_r_m: float, z_r_dot_m_per_s: float,
                  k_f: float, b_f: float, static_load_N: float) -> float:  # fmt: skip
    """W - (F_t + F_b) (N): a unilateral tyre's contact force before the clip (> 0 in
    contact, < 0 airborne)."""
    return static_load_N - (k_f * (z_u_m - z_r_m) + b_f * (z_u_dot_m_per_s - z_r_dot_m_per_s))


@numba.njit(cache=True, inline="always")
def disturbance_force_N(kind: int, p0: float, p1: float, p2: float, t_s: float,
                        rate_m_per_s: float) -> float:  # fmt: skip
    """F_l (N) on the sprung mass at one corner (module docstring; parameters by kind)."""
    if kind == DISTURBANCE_SINUSOIDAL:
        return p0 * math.sin(2.0 * math.pi * p1 * t_s + p2)
    if kind == DISTURBANCE_COULOMB:
        return -p0 * math.tanh(rate_m_per_s / p1)
    return 0.0


@numba.njit(cache=True, inline="always")
def anti_roll_force_N(gain_N_per_m: float, length_m: float) -> float:
    """The bar's force along its tendon, -k_arb / t² (d_left - d_right) (N)."""
    return -gain_N_per_m * length_m
