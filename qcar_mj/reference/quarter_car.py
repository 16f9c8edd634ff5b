"""The reference: the paper's eq. (2) written directly in numpy, integrated by SciPy.

This module shares no force-law code with the MuJoCo path: eq. (1)-(2) are written out
again here, from the paper, so that a slip in either implementation shows up as a
difference between the two. The inputs it shares are the definitions of the scenario
itself: the road z_r(t), the delay profile h(t), the disturbance F_l and the commands
the controller issued.

Exactness. `scipy.integrate.solve_ivp` (DOP853, tight tolerances) is integrated piecewise:
between the instants where the applied force u(t - h(t)) jumps (found here by root
finding on t - h(t) = t_k, independently of the delay queue), the road's breakpoints,
and the zero crossings of the suspension's relative velocity, where the damper switches
between b_e and b_c (located with solve_ivp's event finder). Within each piece the
right-hand side is smooth, so the reference is exact to its tolerance.

Unilateral tyre (``tyre="unilateral"``). The tyre carries the static load
W = (m_s + m_u) g at equilibrium (the coordinates are deviations from it, gravity is
left out), so its total contact force is W - (F_t + F_b) and may not become a pull:
while F_t + F_b > W the wheel is in the air and the tyre force in eq. (2) is W (the
static load it no longer carries), else F_t + F_b as for the linear tyre. The instants
where W - (F_t + F_b) changes sign (lift-off, touch-down) are located as a second
terminal solve_ivp event, so each piece has one tyre law and stays smooth.
"""

from __future__ import annotations

import bisect
import dataclasses
import itertools
from collections.abc import Sequence

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from qcar_mj.inputs.delay import DelayProfile, NoDelay
from qcar_mj.inputs.roads import Road
from qcar_mj.vehicle.disturbance import Disturbance, NoDisturbance
from qcar_mj.vehicle.params import QuarterCarParams

#: Default relative and absolute tolerances of the reference (-, m or m/s).
REFERENCE_RTOL = 1e-12
REFERENCE_ATOL = 1e-14
#: A damper event this close to the start of its piece means d' = 0 there (s); the
#: reference then steps over ``STALL_ESCAPE_S`` with the sign-chosen damper.
STALL_S = 1e-12
STALL_ESCAPE_S = 1e-4
#: Root-finding tolerance for the jump instants of the applied force (s).
JUMP_XTOL_S = 1e-15
#: Standard gravity g_n (m/s^2), CGPM 1901, for the unilateral tyre's static load.
G_N_M_PER_S2 = 9.80665
#: A tyre margin |W - F| below this (N) counts as lift-off or touch-down itself: the
#: side of the next piece is then chosen by the margin a moment later.
TYRE_MARGIN_ATOL_N = 1e-6
#: How far ahead that moment is (s), with the state extrapolated along the rhs.
TYRE_PROBE_S = 1e-9
#: The tyre laws the reference knows.
TYRE_LAWS = ("linear", "unilateral")


@dataclasses.dataclass(frozen=True)
class AnalyticSolution:
    """The reference sampled at ``t`` (arrays of shape (n,), SI)."""

    t: np.ndarray
    zs: np.ndarray
    zs_dot: np.ndarray
    zu: np.ndarray
    zu_dot: np.ndarray
    zs_ddot: np.ndarray
    zu_ddot: np.ndarray
    n_pieces: int
    #: lift-off and touch-down instants (s) of a unilateral tyre, in order
    tyre_events_s: tuple[float, ...] = ()


@dataclasses.dataclass(frozen=True)
class ForceSchedule:
    """A piecewise-constant applied force: ``levels_N[i]`` on [starts_s[i], starts_s[i+1])."""

    starts_s: np.ndarray
    levels_N: np.ndarray

    def at(self, t_s: float) -> float:
        """The force at t (right-continuous), N."""
        i = bisect.bisect_right(self.starts_s, t_s) - 1
        return float(self.levels_N[i]) if i >= 0 else 0.0


def applied_force_schedule(
    command_times_s: Sequence[float],
    commands_N: Sequence[float],
    delay: DelayProfile,
    end_s: float,
) -> ForceSchedule:
    """The force the actuator applies, u(t - h(t)), for zero-order-held commands.

    ``commands_N[k]`` is held on [t_k, t_{k+1}); before t_0 the command is 0 N. Between
    the delay's breakpoints t - h(t) is continuous and increasing (|h'| < 1), so each
    command arrives once per piece, at the root of s - h(s) = t_k.
    """
    times = np.asarray(command_times_s, dtype=float)
    values = np.asarray(commands_N, dtype=float)
    edges = [0.0, *[b for b in delay.breakpoints_s if 0.0 < b < end_s], end_s]
    starts, levels = [], []

    def command(read_time: float) -> float:
        i = int(np.searchsorted(times, read_time, side="right")) - 1
        return float(values[i]) if i >= 0 else 0.0

    def read_time(s: float) -> float:
        return s - delay.delay_s(s)

    for a, b in itertools.pairwise(edges):
        b_inner = b - 4 * np.finfo(float).eps * max(1.0, abs(b))  # left limit at b
        tau_a, tau_b = read_time(a), read_time(b_inner)
        starts.append(a)
        levels.append(command(tau_a))
        first = int(np.searchsorted(times, tau_a, side="right"))
        last = int(np.searchsorted(times, tau_b, side="right"))
        for k in range(first, last):
            t_k = float(times[k])
            s = brentq(lambda s, t_k=t_k: read_time(s) - t_k, a, b_inner, xtol=JUMP_XTOL_S)
            starts.append(s)
            levels.append(float(values[k]))
    return ForceSchedule(np.asarray(starts), np.asarray(levels))


def quarter_car_rhs(
    t: float,
    x: np.ndarray,
    p: QuarterCarParams,
    road: Road,
    u_h: float,
    disturbance: Disturbance,
    damping: float | None = None,
    static_tyre_load: float | None = None,
    airborne: bool | None = None,
) -> np.ndarray:
    """Eq. (2): the state derivative of x = [z_s, z_s', z_u, z_u'].

    ``u_h`` is the applied (delayed) actuator force (N). ``damping`` fixes the damper
    coefficient for a piece known to lie on one side of d' = 0 (None: choose by sign).
    ``static_tyre_load`` W (N) makes the tyre unilateral (None: the paper's linear
    tyre); ``airborne`` fixes its side for a piece (None: airborne where F_t + F_b > W).
    """
    x1, x2, x3, x4 = x
    z_r, z_r_dot = road(t)
    d = x1 - x3
    d_dot = x2 - x4
    if damping is None:
        damping = p.b_e if d_dot > 0 else p.b_c
    F_s = p.k_s1 * d + p.k_n1 * d**3
    F_d = damping * d_dot
    F_t = p.k_f * (x3 - z_r)
    F_b = p.b_f * (x4 - z_r_dot)
    F_l = disturbance(t, d_dot)
    psi = -F_s - F_d  # the nonlinear lumped suspension force of eq. (2)
    if static_tyre_load is None:
        return np.array([x2, (psi + u_h + F_l) / p.m_s, x4, (-psi - F_t - F_b - u_h) / p.m_u])
    tyre = F_t + F_b
    if airborne is None:
        airborne = tyre > static_tyre_load
    if airborne:  # off the road: the contact force W - tyre is 0, not a pull
        tyre = static_tyre_load
    return np.array([x2, (psi + u_h + F_l) / p.m_s, x4, (-psi - tyre - u_h) / p.m_u])


def tyre_margin_N(t: float, x: np.ndarray, p: QuarterCarParams, road: Road,
                  static_tyre_load: float) -> float:  # fmt: skip
    """W - (F_t + F_b) (N): the contact force of the unilateral tyre before the clip."""
    z_r, z_r_dot = road(t)
    return static_tyre_load - (p.k_f * (x[2] - z_r) + p.b_f * (x[3] - z_r_dot))


def integrate_reference(
    params: QuarterCarParams,
    road: Road,
    sample_times_s: np.ndarray,
    *,
    force: ForceSchedule | None = None,
    disturbance: Disturbance | None = None,
    initial_state: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    rtol: float = REFERENCE_RTOL,
    atol: float = REFERENCE_ATOL,
    tyre: str = "linear",
) -> AnalyticSolution:
    """Integrate eq. (2) and sample it at ``sample_times_s`` (increasing, from 0).

    Parameters
    ----------
    params
        the plant's parameters.
    road
        z_r(t), z_r'(t).
    sample_times_s
        where to report the solution, shape (n,).
    force
        the applied actuator force (default: none, the passive car).
    disturbance
        F_l (default none).
    initial_state
        [z_s, z_s', z_u, z_u'] at t = 0.
    rtol, atol
        solve_ivp tolerances.
    tyre
        ``"linear"`` (the paper's) or ``"unilateral"`` (module docstring), with
        the static load W = (m_s + m_u) g computed here.
    """
    if tyre not in TYRE_LAWS:
        raise ValueError(f"tyre must be one of {TYRE_LAWS}, got {tyre!r}")
    load = (params.m_s + params.m_u) * G_N_M_PER_S2 if tyre == "unilateral" else None
    tyre_events: list[float] = []
    disturbance = disturbance if disturbance is not None else NoDisturbance()
    samples = np.asarray(sample_times_s, dtype=float)
    end = float(samples[-1])
    force = force if force is not None else ForceSchedule(np.array([0.0]), np.array([0.0]))
    edges = sorted(
        {0.0, end}
        | {float(s) for s in force.starts_s if 0.0 < s < end}
        | {float(b) for b in road.breakpoints_s if 0.0 < b < end}
    )
    state = np.asarray(initial_state, dtype=float)
    out = np.empty((len(samples), 4))
    acc = np.empty((len(samples), 2))
    n_pieces = 0

    def damping_after(t: float, x: np.ndarray, u_h: float) -> tuple[float, float]:
        """Damper coefficient and crossing direction for the piece starting at (t, x)."""
        d_dot = x[1] - x[3]
        if abs(d_dot) <= 1e3 * atol:  # at a kink: the sign of d'' decides
            probe = quarter_car_rhs(t, x, params, road, u_h, disturbance, damping=0.0,
                                    static_tyre_load=load)  # fmt: skip
            d_dot = probe[1] - probe[3]
        return (params.b_e, -1.0) if d_dot > 0 else (params.b_c, 1.0)

    def tyre_side_after(t: float, x: np.ndarray, u_h: float) -> tuple[bool, float]:
        """Airborne or not, and the margin's crossing direction, for a piece from (t, x)."""
        margin = tyre_margin_N(t, x, params, road, load)
        if abs(margin) <= TYRE_MARGIN_ATOL_N:  # at lift-off or touch-down: look ahead
            dx = quarter_car_rhs(t, x, params, road, u_h, disturbance, static_tyre_load=load)
            margin = tyre_margin_N(t + TYRE_PROBE_S, x + TYRE_PROBE_S * dx, params, road, load)
        return (True, 1.0) if margin < 0 else (False, -1.0)

    for a, b in itertools.pairwise(edges):
        u_h = force.at(a)
        t0 = a
        while t0 < b:
            damping, direction = damping_after(t0, state, u_h)

            def rel_velocity(t, x, *args):
                return x[1] - x[3]

            rel_velocity.terminal = True
            rel_velocity.direction = direction
            events = [rel_velocity]
            airborne = None
            if load is not None:
                airborne, tyre_direction = tyre_side_after(t0, state, u_h)

                def margin_event(t, x, *args):
                    return tyre_margin_N(t, x, params, road, load)

                margin_event.terminal = True
                margin_event.direction = tyre_direction
                events.append(margin_event)
            sol = solve_ivp(
                quarter_car_rhs, (t0, b), state, method="DOP853", rtol=rtol, atol=atol,
                dense_output=True, events=events,
                args=(params, road, u_h, disturbance, damping, load, airborne),
            )  # fmt: skip
            if not sol.success:
                raise RuntimeError(f"reference integration failed at t = {t0}: {sol.message}")
            n_pieces += 1
            fired = next((j for j, times in enumerate(sol.t_events) if len(times)), None)
            if sol.status != 1:
                fired = None
            t1 = float(sol.t_events[fired][0]) if fired is not None else b
            if fired is not None and t1 - t0 <= STALL_S:
                # d' = 0 (or the margin) and stays there (a car at rest, or grazing): the
                # event fires at once. Step over a short stretch with the laws chosen by
                # sign instead.
                fired = None
                t1 = min(b, t0 + STALL_ESCAPE_S)
                sol = solve_ivp(
                    quarter_car_rhs, (t0, t1), state, method="DOP853", rtol=rtol, atol=atol,
                    dense_output=True, args=(params, road, u_h, disturbance, None, load, None),
                )  # fmt: skip
            elif fired == 1:
                tyre_events.append(t1)
            lo = np.searchsorted(samples, t0, side="left")
            hi = (
                np.searchsorted(samples, t1, side="right")
                if t1 >= b
                else np.searchsorted(samples, t1, side="left")
            )
            if hi > lo:
                pts = samples[lo:hi]
                out[lo:hi] = sol.sol(pts).T
                for j, (ts, xs) in enumerate(zip(pts, out[lo:hi], strict=True)):
                    dx = quarter_car_rhs(ts, xs, params, road, force.at(ts), disturbance,
                                         static_tyre_load=load)  # fmt: skip
                    acc[lo + j] = dx[1], dx[3]
            state = sol.y_events[fired][0] if fired is not None else sol.y[:, -1]
            t0 = t1
    return AnalyticSolution(
        t=samples, zs=out[:, 0], zs_dot=out[:, 1], zu=out[:, 2], zu_dot=out[:, 3],
        zs_ddot=acc[:, 0], zu_ddot=acc[:, 1], n_pieces=n_pieces,
        tyre_events_s=tuple(tyre_events),
    )  # fmt: skip


def replay(
    trajectory_t_s: np.ndarray,
    commands_N: np.ndarray,
    params: QuarterCarParams,
    road: Road,
    *,
    delay: DelayProfile | None = None,
    disturbance: Disturbance | None = None,
    **kwargs: float | str,
) -> AnalyticSolution:
    """Open-loop replay of a run: the commands it pushed (``u_limited``) delayed by h(t).

    The jump instants of the applied force are computed here from the commands and the
    delay profile, not taken from the MuJoCo run, so a delay error in the MuJoCo path
    shows up as a difference.
    """
    delay = delay if delay is not None else NoDelay()
    t = np.asarray(trajectory_t_s, dtype=float)
    schedule = applied_force_schedule(t, commands_N, delay, float(t[-1]))
    return integrate_reference(params, road, t, force=schedule, disturbance=disturbance, **kwargs)
