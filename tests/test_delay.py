"""Tests of qcar_mj.inputs.delay: delay profiles, the command queue, and MuJoCo's native delay."""

import bisect
import json
import math
import random

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.linalg import expm
from scipy.optimize import brentq

from qcar_mj.inputs.delay import (
    STAGE_TIME_TOL_S,
    CallableDelay,
    ConstantDelay,
    DelayBoundsError,
    DelayProfile,
    NoDelay,
    SinusoidalDelay,
    StepDelay,
    delay_from_config,
)
from qcar_mj.inputs.delay_queue import DelayedActuator, QueueHistoryError

T_C_S = 0.01  # control period of the queue tests (s)


def _queue(profile: DelayProfile, values, period_s: float = T_C_S, **kwargs) -> DelayedActuator:
    q = DelayedActuator(profile, **kwargs)
    for k, u in enumerate(values):
        q.push(k * period_s, u)
    return q


def _held(times, values, t, initial=0.0):
    """Reference ZOH by linear scan: the last push at or before t."""
    out = initial
    for tk, uk in zip(times, values, strict=True):
        if tk <= t:
            out = uk
    return out


def _values(n: int, seed: int, repeat_prob: float = 0.3) -> list[float]:
    """Pseudo-random commands (N), some equal to their predecessor."""
    rng = random.Random(seed)
    out: list[float] = []
    for _ in range(n):
        if out and rng.random() < repeat_prob:
            out.append(out[-1])
        else:
            out.append(round(rng.uniform(-100.0, 100.0), 3))
    return out


# --------------------------------------------------------------------------- ZOH queue


def test_zoh_command_at_between_and_at_instants():
    q = _queue(NoDelay(), [1.0, 2.0, 3.0], initial_u_N=-5.0)
    assert q.command_at(-1.0) == -5.0  # before the first push: the initial value
    assert q.command_at(-1e-12) == -5.0
    assert q.command_at(0.0) == 1.0  # right-continuous: at t_0 already u_0
    assert q.command_at(0.0, side="left") == -5.0
    assert q.command_at(0.005) == 1.0
    assert q.command_at(0.005, side="left") == 1.0
    assert q.command_at(0.01) == 2.0
    assert q.command_at(0.01, side="left") == 1.0
    assert q.command_at(0.02) == 3.0
    assert q.command_at(0.02, side="left") == 2.0
    assert q.command_at(5.0) == 3.0  # later than the latest push: held
    assert q.times_s == (0.0, 0.01, 0.02)
    assert q.commands_N == (1.0, 2.0, 3.0)
    assert q.latest_time_s == 0.02
    assert len(q) == 3


def test_default_initial_value_is_zero_and_empty_queue_holds_it():
    q = DelayedActuator(ConstantDelay(0.02))
    assert q.initial_u_N == 0.0
    assert q.command_at(3.0) == 0.0
    assert q.applied_at(3.0) == 0.0
    assert q.integral(3.0, 1.0) == 0.0
    assert q.latest_time_s is None
    q.push(1.0, 4.0)
    assert q.applied_at(1.0199) == 0.0
    assert q.applied_at(1.02) == 4.0


def test_invalid_side_is_rejected():
    q = _queue(NoDelay(), [1.0])
    with pytest.raises(ValueError, match="side"):
        q.command_at(0.0, side="middle")
    with pytest.raises(ValueError, match="side"):
        q.applied_at(0.0, side="up")


# --------------------------------------------------------------------------- applied_at


def test_constant_delay_applied_equals_command_at_shifted_time():
    h = 0.025
    q = _queue(ConstantDelay(h), _values(50, seed=1))
    for t in np.linspace(-0.05, 0.6, 1301).tolist():
        assert q.applied_at(t) == q.command_at(t - h)
        assert q.applied_at(t, side="left") == q.command_at(t - h, side="left")


def test_sinusoidal_delay_applied_matches_direct_computation():
    prof = SinusoidalDelay(mean_s=0.015, amplitude_s=0.010, frequency_hz=5.0, phase_rad=0.3)
    vals = _values(60, seed=2)
    times = [k * T_C_S for k in range(60)]
    q = _queue(prof, vals)
    for t in np.linspace(0.0, 0.65, 977).tolist():
        h = 0.015 + 0.010 * math.sin(2.0 * math.pi * 5.0 * t + 0.3)
        assert prof.delay_s(t) == pytest.approx(h, abs=1e-15)
        assert prof.read_time_s(t) == pytest.approx(t - h, abs=1e-15)
        assert q.applied_at(t) == _held(times, vals, t - h)
    assert prof.max_delay_s == pytest.approx(0.025)
    assert prof.max_rate == pytest.approx(2.0 * math.pi * 5.0 * 0.010)
    assert prof.rate(0.1) == pytest.approx(
        0.010 * 2.0 * math.pi * 5.0 * math.cos(2.0 * math.pi * 5.0 * 0.1 + 0.3)
    )


def test_step_delay_read_time_jumps_back_and_reapplies_commands():
    prof = StepDelay(times_s=[0.0, 0.1, 0.2], delays_s=[0.012, 0.034, 0.005])
    assert prof.breakpoints_s == (0.1, 0.2)
    assert prof.delay_s(-1.0) == 0.012  # before times_s[0]: delays_s[0]
    assert prof.delay_s(0.1) == 0.034 and prof.left_delay_s(0.1) == 0.012
    assert prof.rate(0.1) == 0.0 and prof.max_rate == 0.0 and prof.max_delay_s == 0.034
    q = _queue(prof, [float(k) for k in range(40)])  # u_k = k at t_k = k * 10 ms
    # Just before 0.1 s the read time is 0.088 s; at 0.1 s it jumps back to 0.066 s.
    assert q.applied_at(0.0999) == 8.0
    assert q.applied_at(0.1, side="left") == 8.0
    assert q.applied_at(0.1) == 6.0
    # u_6 is applied again: it was applied on [0.072, 0.082) and is again on [0.1, 0.104).
    assert q.applied_at(0.075) == 6.0
    assert q.applied_at(0.103) == 6.0
    assert q.applied_at(0.105) == 7.0
    # At 0.2 s h drops from 34 ms to 5 ms: the read time skips from 0.166 s to 0.195 s,
    # so u_17 and u_18 are never applied.
    assert q.applied_at(0.2, side="left") == 16.0
    assert q.applied_at(0.2) == 19.0


def test_applied_at_stage_first_stage_after_jump_last_stage_before():
    # Times accumulated like MuJoCo's d.time (not exactly k * 1 ms), push every step,
    # constant delay 3 ms: the applied force jumps at every step boundary.
    dt, h = 0.001, 0.003
    q = DelayedActuator(ConstantDelay(h))
    t, starts = 0.0, []
    for k in range(400):
        starts.append(t)
        q.push(t, float(k + 1))
        t += dt
    starts.append(t)
    for k in range(3, 399):
        t0, t1 = starts[k], starts[k + 1]
        expected = float(k - 3 + 1)  # u_{k-3} on the whole step [t_k, t_{k+1}]
        assert q.applied_at_stage(t0, t0) == expected
        assert q.applied_at_stage(t0 + 0.5 * dt, t0) == expected
        assert q.applied_at_stage(t1, t0) == expected
        # A stage time off the step start by rounding is still the first stage.
        assert q.applied_at_stage(t0 + 1e-15, t0) == expected


def test_applied_at_stage_uses_new_delay_at_a_breakpoint_step_start():
    prof = StepDelay(times_s=[0.0, 0.1], delays_s=[0.01, 0.03])
    q = _queue(prof, [float(k) for k in range(40)])
    t_b = 0.1 - 1e-16  # the driver's d.time lands on the breakpoint up to rounding
    assert q.applied_at_stage(t_b, t_b) == 7.0
    assert q.applied_at_stage(0.1, 0.095) == 8.0  # last stage of the step before it


# --------------------------------------------------------------------------- arrival times


def test_arrival_time_constant_and_none():
    prof = ConstantDelay(0.02)
    assert prof.arrival_time_s(0.05, 0.06, 0.08) == 0.05 + 0.02
    assert prof.arrival_time_s(0.05, 0.07, 0.08) is None  # reached at lo: not in (lo, hi]
    assert prof.arrival_time_s(0.05, 0.06, 0.0699) is None
    assert NoDelay().arrival_time_s(0.05, 0.04, 0.05) == 0.05
    assert NoDelay().arrival_time_s(0.05, 0.05, 0.06) is None
    steps = StepDelay(times_s=[0.0, 1.0], delays_s=[0.01, 0.04])
    assert steps.arrival_time_s(1.0, 1.0, 1.1) == pytest.approx(1.04, abs=1e-15)
    assert steps.arrival_time_s(0.5, 0.0, 1.0) == pytest.approx(0.51, abs=1e-15)
    assert steps.arrival_time_s(0.995, 0.0, 1.0) is None  # would arrive after the breakpoint


@settings(max_examples=200, deadline=None)
@given(
    t_push=st.floats(0.0, 20.0),
    mean=st.floats(0.005, 0.05),
    frac=st.floats(-1.0, 1.0),
    freq=st.floats(0.0, 20.0),
    phase=st.floats(-math.pi, math.pi),
)
def test_arrival_time_sinusoidal_is_the_first_crossing(t_push, mean, frac, freq, phase):
    amp = frac * mean
    if 2.0 * math.pi * freq * abs(amp) >= 0.95:
        amp = math.copysign(0.9 / (2.0 * math.pi * max(freq, 1e-9)), amp)
    prof = SinusoidalDelay(mean, amp, freq, phase)
    lo, hi = t_push - 1e-3, t_push + prof.max_delay_s + 0.01
    s = prof.arrival_time_s(t_push, lo, hi)
    assert s is not None and lo < s <= hi
    assert abs(prof.read_time_s(s) - t_push) <= 1e-12
    probe = s - 1e-9
    assert prof.read_time_s(probe) < t_push  # the first such s (read time is increasing)
    # Not reached, or already reached, outside the interval.
    assert prof.arrival_time_s(t_push, lo, s - 1e-9) is None
    assert prof.arrival_time_s(t_push, s + 1e-9, hi + 1.0) is None
    # The same crossing through a CallableDelay (generic solver with finite differences).
    fn = CallableDelay(prof.delay_s, max_delay_s=prof.max_delay_s, max_rate=prof.max_rate)
    s2 = fn.arrival_time_s(t_push, lo, hi)
    assert s2 is not None and abs(s2 - s) <= 1e-12


# --------------------------------------------------------------------------- jump times


def _assert_jumps_match_grid(q: DelayedActuator, lo: float, hi: float, n: int = 20001):
    jumps = q.jump_times(lo, hi)
    assert jumps == sorted(jumps) and all(lo < s <= hi for s in jumps)
    grid = np.linspace(lo, hi, n).tolist()
    vals = [q.applied_at(s) for s in grid]
    for i in range(1, n):
        inside = bisect.bisect_right(jumps, grid[i]) - bisect.bisect_right(jumps, grid[i - 1])
        assert inside <= 1, "grid too coarse to separate the jumps"
        changed = vals[i] != vals[i - 1]
        assert changed == (inside == 1), (grid[i - 1], grid[i], jumps)
    return jumps


@pytest.mark.parametrize(
    "profile",
    [
        NoDelay(),
        ConstantDelay(0.023),
        SinusoidalDelay(mean_s=0.015, amplitude_s=0.010, frequency_hz=5.0),
        SinusoidalDelay(mean_s=0.02, amplitude_s=-0.015, frequency_hz=9.0, phase_rad=1.0),
        StepDelay(times_s=[0.0, 0.1034, 0.2071, 0.3], delays_s=[0.01, 0.035, 0.004, 0.004]),
        CallableDelay(lambda t: 0.02 + 0.01 * math.cos(13.0 * t), max_delay_s=0.03, max_rate=0.2),
    ],
    ids=["none", "constant", "sinusoidal", "fast-sinusoidal", "steps", "callable"],
)
def test_jump_times_against_fine_sampling(profile):
    q = _queue(profile, _values(45, seed=3))
    n_jumps = 0
    for lo, hi in [(0.0, 0.1), (0.0987, 0.2123), (0.2123, 0.3456), (0.33, 0.4321)]:
        n_jumps += len(_assert_jumps_match_grid(q, lo, hi))
    assert n_jumps > 20  # the check is not vacuous


def test_jump_times_skips_repeated_values_and_includes_breakpoints():
    q = _queue(ConstantDelay(0.02), [1.0, 1.0, 2.0, 2.0, 2.0, 3.0])
    assert q.jump_times(0.0, 0.1) == pytest.approx([0.02, 0.04, 0.07], abs=1e-15)
    # Initial 0 -> u_0 = 0 is no jump.
    assert _queue(ConstantDelay(0.02), [0.0, 1.0]).jump_times(0.0, 0.1) == pytest.approx([0.03])
    # h jumps up at 0.1: read time goes back from 0.09 to 0.07, u changes 9 -> 7 there.
    steps = _queue(StepDelay([0.0, 0.1], [0.01, 0.03]), [float(k) for k in range(20)])
    jumps = steps.jump_times(0.095, 0.125)
    assert jumps == pytest.approx([0.1, 0.11, 0.12], abs=1e-15)
    # A breakpoint where the applied value does not change is not a jump.
    flat = _queue(StepDelay([0.0, 0.1], [0.01, 0.03]), [5.0] * 20, initial_u_N=5.0)
    assert flat.jump_times(0.0, 0.2) == []
    assert q.jump_times(0.05, 0.05) == []


def test_jump_times_snaps_to_interval_ends():
    q = _queue(ConstantDelay(0.02), [1.0, 2.0, 3.0])
    t_arr = 0.01 + 0.02  # arrival of u_1
    eps = 0.3 * STAGE_TIME_TOL_S
    # A jump just before hi is reported at hi; one just after lo is dropped (the step
    # starting at lo already sees it), so a jump is never split off by a tiny step.
    assert q.jump_times(0.0, t_arr + eps) == pytest.approx([0.02, t_arr + eps], abs=0.0)
    assert q.jump_times(t_arr - eps, 0.1) == pytest.approx([0.04], abs=1e-15)
    assert q.jump_times(t_arr - 3 * STAGE_TIME_TOL_S, 0.1) == pytest.approx([t_arr, 0.04])


def test_jump_times_does_not_know_future_pushes():
    # h >= 0: the force on (t_k, t_{k+1}) depends only on pushes up to t_k, and a push
    # made later arrives no earlier than its own time.
    prof = SinusoidalDelay(0.015, 0.010, 5.0)
    q = _queue(prof, _values(10, seed=4, repeat_prob=0.0))
    lo, hi = q.latest_time_s, q.latest_time_s + T_C_S
    before = q.jump_times(lo, hi)
    assert before
    q.push(hi, 1234.5)
    assert q.jump_times(lo, hi) == before
    assert prof.arrival_time_s(hi, lo, hi) is None


# --------------------------------------------------------------------------- integral / z_u


def _exact_integral(times, values, initial, a, b):
    starts = [-math.inf, *times]
    ends = [*times, math.inf]
    total = 0.0
    for s, e, u in zip(starts, ends, [initial, *values], strict=True):
        lo, hi = max(a, s), min(b, e)
        if hi > lo:
            total += u * (hi - lo)
    return total


@settings(max_examples=150, deadline=None)
@given(
    steps=st.lists(
        st.tuples(st.floats(1e-4, 0.05), st.floats(-500.0, 500.0)), min_size=1, max_size=40
    ),
    t0=st.floats(-1.0, 1.0),
    initial=st.floats(-50.0, 50.0),
    a_frac=st.floats(-0.3, 1.3),
    width=st.floats(0.0, 1.5),
)
def test_integral_matches_exact_sum(steps, t0, initial, a_frac, width):
    q = DelayedActuator(NoDelay(), initial_u_N=initial)
    times, values, t = [], [], t0
    for dt, u in steps:
        q.push(t, u)
        times.append(t)
        values.append(u)
        t += dt
    span = t - t0
    a = t0 + a_frac * span
    b = a + width * span
    got = q.integral(b, b - a)
    want = _exact_integral(times, values, initial, a, b)
    scale = 1.0 + 500.0 * (abs(b - t0) + abs(a - t0) + span)
    assert got == pytest.approx(want, abs=1e-12 * scale)


def test_integral_against_quad_and_edge_cases():
    vals = _values(30, seed=5)
    q = _queue(NoDelay(), vals, initial_u_N=2.0)
    a, b = -0.037, 0.2345
    pts = [t for t in q.times_s if a < t < b]
    ref, _ = quad(q.command_at, a, b, points=pts, limit=200, epsabs=1e-12)
    assert q.integral(b, b - a) == pytest.approx(ref, abs=1e-9)
    assert q.integral(0.1234, 0.0) == 0.0  # zero window
    assert q.integral(-0.5, 0.25) == pytest.approx(2.0 * 0.25)  # before the first push
    assert q.integral(0.055, 0.01) == pytest.approx(0.005 * vals[4] + 0.005 * vals[5])
    assert q.integral(1.0, 0.3) == pytest.approx(0.3 * vals[-1])  # after the latest push
    # z_u of eq. (5) with a delay estimate = integral over [t - ĥ(t), t].
    est = SinusoidalDelay(0.02, 0.01, 1.0)
    t = 0.2
    assert q.z_u(t, est) == q.integral(t, est.delay_s(t))
    with pytest.raises(ValueError, match="window_s"):
        q.integral(0.1, -0.01)


# --------------------------------------------------------------------------- history


def test_pruning_bounds_memory_and_refuses_old_reads():
    dt = 0.001
    q = DelayedActuator(ConstantDelay(0.01), history_s=0.05)
    full = DelayedActuator(ConstantDelay(0.01), history_s=math.inf)
    for k in range(6000):
        u = math.sin(0.01 * k) * 100.0
        q.push(k * dt, u)
        full.push(k * dt, u)
    assert len(q) < 3000 and len(full) == 6000
    t_last = q.latest_time_s
    for t in np.linspace(t_last - 0.05, t_last + 0.01, 301).tolist():
        assert q.command_at(t) == full.command_at(t)
        assert q.applied_at(t + 0.01) == full.applied_at(t + 0.01)
        assert q.integral(t, t - (t_last - 0.05)) == pytest.approx(
            full.integral(t, t - (t_last - 0.05)), abs=1e-9
        )
    with pytest.raises(QueueHistoryError, match="older than the retained history"):
        q.command_at(0.5)
    with pytest.raises(QueueHistoryError, match="older than"):
        q.applied_at(0.51)
    with pytest.raises(QueueHistoryError):
        q.integral(t_last, 5.0)
    with pytest.raises(QueueHistoryError):
        q.jump_times(1.0, 1.001)
    assert issubclass(QueueHistoryError, ValueError)


def test_history_shorter_than_max_delay_is_rejected():
    with pytest.raises(ValueError, match="history_s"):
        DelayedActuator(ConstantDelay(0.1), history_s=0.05)


# --------------------------------------------------------------------------- errors


def test_push_errors():
    q = _queue(NoDelay(), [1.0, 2.0])
    with pytest.raises(ValueError, match="strictly increasing"):
        q.push(0.01, 3.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        q.push(0.005, 3.0)
    with pytest.raises(ValueError, match="u_N must be finite"):
        q.push(0.02, math.nan)
    with pytest.raises(ValueError, match="u_N must be finite"):
        q.push(0.02, math.inf)
    with pytest.raises(ValueError, match="t_s must be finite"):
        q.push(math.nan, 1.0)
    assert q.commands_N == (1.0, 2.0)  # failed pushes leave the queue unchanged
    with pytest.raises(ValueError, match="NaN"):
        q.command_at(math.nan)


def test_callable_delay_out_of_bounds_is_an_error_not_a_clamp():
    prof = CallableDelay(lambda t: 0.01 if t < 1.0 else 0.125, max_delay_s=0.05, max_rate=0.5)
    assert prof.delay_s(0.5) == 0.01
    with pytest.raises(DelayBoundsError, match=r"t = 2\.0 s\) = 0\.125 s.*max_delay_s = 0\.05"):
        prof.delay_s(2.0)
    neg = CallableDelay(lambda t: -0.001, max_delay_s=0.05, max_rate=0.5)
    with pytest.raises(DelayBoundsError, match=r"= -0\.001 s is outside"):
        neg.delay_s(1.0)
    nan = CallableDelay(lambda t: math.nan, max_delay_s=0.05, max_rate=0.5)
    with pytest.raises(DelayBoundsError, match="nan"):
        nan.delay_s(0.0)
    # The queue propagates it: the applied force is never computed with a bad delay.
    q = _queue(prof, [1.0, 2.0])
    with pytest.raises(DelayBoundsError):
        q.applied_at(2.0)
    with pytest.raises(DelayBoundsError):
        q.applied_at_stage(2.0, 2.0)
    # Rate bound: declared 0.5, actual 1.0 (finite difference) or 0.8 (rate_fn).
    steep = CallableDelay(lambda t: 0.01 + t, max_delay_s=0.05, max_rate=0.5)
    with pytest.raises(DelayBoundsError, match="max_rate"):
        steep.rate(0.02)
    fast = CallableDelay(lambda t: 0.01, max_delay_s=0.05, max_rate=0.5, rate_fn=lambda t: 0.8)
    with pytest.raises(DelayBoundsError, match=r"dh/dt\(t = 0\.0 s\) = 0\.8"):
        fast.rate(0.0)
    ok = CallableDelay(lambda t: 0.02 + 0.01 * math.sin(t), max_delay_s=0.03, max_rate=0.01)
    assert ok.rate(0.3) == pytest.approx(0.01 * math.cos(0.3), abs=1e-9)
    assert ok.rate(0.0) == pytest.approx(0.01, abs=1e-7)  # forward difference at t = 0
    assert issubclass(DelayBoundsError, ValueError)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: ConstantDelay(-0.01), "ConstantDelay: delay_s must be >= 0"),
        (lambda: ConstantDelay(math.nan), "ConstantDelay: delay_s must be finite"),
        (lambda: ConstantDelay("abc"), "ConstantDelay: delay_s must be a number"),
        (lambda: SinusoidalDelay(0.01, 0.02, 1.0), r"mean_s - \|amplitude_s\|"),
        (lambda: SinusoidalDelay(0.2, 0.1, 2.0), r"2\*pi\*frequency_hz\*\|amplitude_s\|"),
        (lambda: SinusoidalDelay(0.02, 0.01, -1.0), "frequency_hz must be >= 0"),
        (lambda: SinusoidalDelay(math.nan, 0.01, 1.0), "mean_s must be finite"),
        (lambda: SinusoidalDelay(0.02, 0.01, 1.0, math.inf), "phase_rad must be finite"),
        (lambda: StepDelay([0.0, 1.0, 1.0], [0.01, 0.02, 0.03]), "times_s must be strictly"),
        (lambda: StepDelay([0.0, 2.0, 1.0], [0.01, 0.02, 0.03]), "times_s must be strictly"),
        (lambda: StepDelay([0.0, 1.0], [0.01, -0.02]), r"delays_s\[1\] must be >= 0"),
        (lambda: StepDelay([0.0, math.nan], [0.01, 0.02]), r"times_s\[1\] must be finite"),
        (lambda: StepDelay([0.0, 1.0], [0.01]), "same length"),
        (lambda: StepDelay([], []), "times_s must not be empty"),
        (lambda: CallableDelay(abs, max_delay_s=0.1, max_rate=1.0), "max_rate must be < 1"),
        (lambda: CallableDelay(abs, max_delay_s=-0.1, max_rate=0.5), "max_delay_s must be >= 0"),
        (lambda: CallableDelay(abs, max_delay_s=0.1, max_rate=math.nan), "max_rate must be"),
        (lambda: CallableDelay(0.1, max_delay_s=0.1, max_rate=0.5), "fn must be callable"),
        (lambda: DelayedActuator(ConstantDelay(0.1), initial_u_N=math.nan), "initial_u_N"),
        (lambda: DelayedActuator(0.1), "profile must be a DelayProfile"),
    ],
)
def test_invalid_constructor_arguments_name_the_field(make, match):
    with pytest.raises(ValueError, match=match):
        make()


# --------------------------------------------------------------------------- configuration


def test_delay_from_config_builds_each_type():
    assert delay_from_config({"type": "none"}) == NoDelay()
    assert delay_from_config({"type": "constant", "delay_s": 0.02}) == ConstantDelay(0.02)
    sin = delay_from_config(
        {"type": "sinusoidal", "mean_s": 0.015, "amplitude_s": 0.010, "frequency_hz": 0.5}
    )
    assert sin == SinusoidalDelay(0.015, 0.010, 0.5, 0.0)
    steps = delay_from_config(
        {"type": "steps", "times_s": [0, 1, 2], "delays_s": [0.01, 0.02, 0.005]}
    )
    assert steps == StepDelay((0.0, 1.0, 2.0), (0.01, 0.02, 0.005))
    assert steps.breakpoints_s == (1.0, 2.0)
    for prof in (NoDelay(), ConstantDelay(0.02), sin, steps):
        desc = json.loads(json.dumps(prof.describe()))
        assert desc["max_delay_s"] == prof.max_delay_s and desc["max_rate"] == prof.max_rate
        config = {k: v for k, v in desc.items() if k not in ("max_delay_s", "max_rate")}
        assert delay_from_config(config) == prof  # describe() carries the config keys
    cd = CallableDelay(lambda t: 0.01, max_delay_s=0.02, max_rate=0.1)
    assert json.loads(json.dumps(cd.describe()))["type"] == "callable"


@pytest.mark.parametrize(
    ("table", "match"),
    [
        (
            {"type": "sinusoidal", "mean": 0.01, "amplitude_s": 0.0, "frequency_hz": 1.0},
            r"delay: unknown key 'mean' for type 'sinusoidal' \(allowed: 'type', 'mean_s', "
            r"'amplitude_s', 'frequency_hz', 'phase_rad'\)",
        ),
        ({"type": "constant", "delay_s": 0.02, "phase_rad": 0.0}, "unknown key 'phase_rad'"),
        ({"type": "gaussian"}, "delay: unknown type 'gaussian'"),
        ({"delay_s": 0.02}, "delay: missing key 'type'"),
        ({"type": "constant"}, "delay: missing key 'delay_s' for type 'constant'"),
        ({"type": "constant", "delay_s": "0.02"}, "key 'delay_s' must be a number"),
        ({"type": "constant", "delay_s": True}, "key 'delay_s' must be a number"),
        ({"type": "constant", "delay_s": -0.02}, "delay_s must be >= 0"),
        ({"type": "steps", "times_s": "0 1", "delays_s": [0.01]}, "'times_s' must be a list"),
        ({"type": "steps", "times_s": [0, "x"], "delays_s": [0.0, 0.1]}, r"'times_s\[1\]'"),
    ],
)
def test_delay_from_config_errors_name_the_key(table, match):
    with pytest.raises(ValueError, match=match):
        delay_from_config(table)


# --------------------------------------------------------------------------- MuJoCo native delay
#
# Measured semantics of MuJoCo 4.0.1's native actuator delay
# (<motor nsample="N" delay="h" interp="zoh"/>), integrator RK4, timestep dt:
#   * model.actuator_history[i] = [nsample, interp], model.actuator_historyadr[i] is the
#     offset in mjData.history, model.actuator_delay[i] = h; the block of one scalar
#     actuator is 2 + 2 * nsample numbers (user slot, cursor, nsample times, nsample values).
#   * mj_resetData fills the buffer with value 0 at times -nsample*dt, ..., -dt.
#   * The ctrl u_k set before mj_step at t_k is inserted with timestamp t_k *after* the
#     step, so during that step the buffer holds u_0 .. u_{k-1} only.
#   * At every RK4 stage time tau in {t_k, t_k + dt/2, t_k + dt/2, t_k + dt} the engine
#     applies mj_readCtrl(tau): the sample with the largest timestamp <= tau - h (exact
#     match within mjMINVAL = 1e-15 s counts), clamped to the newest (u_{k-1}) and oldest
#     samples. So for h = n dt with n >= 2 stages 1-3 apply u_{k-n} and stage 4 applies
#     u_{k-n+1}: the *right* limit of u(t - h) at every stage, i.e. our
#     applied_at(tau, side="right"). For h = dt the newest sample is u_{k-1} at every
#     stage, which equals our applied_at_stage (the proper ZOH); for h < dt the same
#     (minimum effective delay one timestep). h > nsample*dt clamps silently to the
#     oldest sample.
#   * Consequence: under RK4 the native delay is a first-order method for a ZOH-delayed
#     input (its last stage sees the next command); applied_at_stage with steps split at
#     jump_times keeps fourth order (test_split_steps_are_fourth_order below).
#   * The timestep here is dyadic (2**-10 s) so that k*dt, stage times and n*dt are exact
#     floats: with dt = 1 ms, d.time drifts from k*dt and after ~1 s the 1e-15 s match
#     tolerance of MuJoCo's buffer misses some samples at stage 4, while ours is exact.

DT_DYADIC_S = 2.0**-10
N_SAMPLE = 8


def _three_oscillators_xml(dt: float, native_delay_s: float) -> str:
    """Bodies a, b, c: 1 kg on a 400 N/m spring with 2 N s/m damping, a motor each."""
    bodies = "".join(
        f'<body name="{n}"><joint name="j{n}" type="slide" axis="0 0 1" stiffness="400" '
        f'damping="2"/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/></body>'
        for n in "abc"
    )
    return f"""
<mujoco>
  <option timestep="{dt!r}" integrator="RK4" gravity="0 0 0"><flag contact="disable"/></option>
  <worldbody>{bodies}</worldbody>
  <actuator>
    <motor name="ours" joint="ja"/>
    <motor name="native" joint="jb" nsample="{N_SAMPLE}" delay="{native_delay_s!r}" interp="zoh"/>
    <motor name="other" joint="jc"/>
  </actuator>
</mujoco>"""


def _run_against_native(n_delay: int, ours: str, other_shift: int, n_steps: int = 600):
    """Native delay n_delay*dt on body b; our queue on a (same h) and c (h shifted).

    ``ours`` selects the reading: "right" = applied_at(d.time, "right") at every stage,
    "stage" = applied_at_stage(d.time, step start). Returns qpos history (n_steps, 3) and
    the largest stage-wise difference between mj_readCtrl and our value for body a.
    """
    dt = DT_DYADIC_S
    m = mujoco.MjModel.from_xml_string(_three_oscillators_xml(dt, n_delay * dt))
    d = mujoco.MjData(m)
    q_a = DelayedActuator(ConstantDelay(n_delay * dt))
    q_c = DelayedActuator(ConstantDelay((n_delay + other_shift) * dt))
    rng = np.random.default_rng(12345)
    commands = rng.uniform(-10.0, 10.0, n_steps).tolist()
    step_start = [0.0]
    read_diff = [0.0]
    res = np.zeros(1)

    def read(q: DelayedActuator, t: float) -> float:
        if ours == "right":
            return q.applied_at(t, side="right")
        return q.applied_at_stage(t, step_start[0])

    def control(m, d):
        t = d.time
        d.ctrl[0] = read(q_a, t)
        d.ctrl[2] = read(q_c, t)
        native = float(mujoco.mj_readCtrl(m, d, 1, t, res, 0)[0])
        read_diff[0] = max(read_diff[0], abs(native - d.ctrl[0]))

    out = np.empty((n_steps, 3))
    mujoco.set_mjcb_control(control)
    try:
        for k, u in enumerate(commands):
            t_k = d.time
            q_a.push(t_k, u)
            q_c.push(t_k, u)
            d.ctrl[1] = u
            step_start[0] = t_k
            mujoco.mj_step(m, d)
            out[k] = d.qpos
    finally:
        mujoco.set_mjcb_control(None)
    return out, read_diff[0]


def test_native_delay_model_fields():
    m = mujoco.MjModel.from_xml_string(_three_oscillators_xml(DT_DYADIC_S, 5 * DT_DYADIC_S))
    assert m.actuator_history.tolist() == [[0, 0], [N_SAMPLE, 0], [0, 0]]
    assert m.actuator_historyadr.tolist() == [-1, 0, -1]
    assert m.actuator_delay.tolist() == [0.0, 5 * DT_DYADIC_S, 0.0]
    assert m.nhistory == 2 + 2 * N_SAMPLE
    d = mujoco.MjData(m)
    times = d.history[2 : 2 + N_SAMPLE]
    assert times.tolist() == [-(N_SAMPLE - i) * DT_DYADIC_S for i in range(N_SAMPLE)]
    assert not d.history[2 + N_SAMPLE :].any()
    d.ctrl[1] = 7.0
    mujoco.mj_step(m, d)  # the sample is written after the step, stamped with its start
    assert 0.0 in d.history[2 : 2 + N_SAMPLE].tolist()
    assert 7.0 in d.history[2 + N_SAMPLE :].tolist()


@pytest.mark.parametrize("n_delay", [2, 5])
def test_native_delay_equals_right_limit_at_every_stage(n_delay):
    out, read_diff = _run_against_native(n_delay, ours="right", other_shift=1)
    assert read_diff == 0.0  # same force at every stage
    amplitude = np.abs(out[:, 1]).max()
    assert amplitude > 1e-3
    assert np.abs(out[:, 0] - out[:, 1]).max() <= 1e-12 * amplitude
    # Teeth: our delay one timestep longer does not agree.
    assert np.abs(out[:, 2] - out[:, 1]).max() > 3e-4 * amplitude


def test_native_delay_one_step_shifted_the_other_way_disagrees():
    out, _ = _run_against_native(5, ours="right", other_shift=-1)
    amplitude = np.abs(out[:, 1]).max()
    assert np.abs(out[:, 2] - out[:, 1]).max() > 3e-4 * amplitude


def test_native_delay_is_not_the_proper_zoh_for_two_or_more_steps():
    # Native stage 4 applies the next sample; applied_at_stage (ZOH held over the whole
    # step) does not, so the trajectories differ at order dt.
    out, read_diff = _run_against_native(5, ours="stage", other_shift=0)
    amplitude = np.abs(out[:, 1]).max()
    assert read_diff > 0.0
    assert np.abs(out[:, 0] - out[:, 1]).max() > 3e-4 * amplitude


def test_native_one_step_delay_equals_applied_at_stage():
    # h = dt: the newest buffered sample u_{k-1} at every stage == proper ZOH delay.
    out, read_diff = _run_against_native(1, ours="stage", other_shift=1)
    amplitude = np.abs(out[:, 1]).max()
    assert read_diff == 0.0
    assert np.abs(out[:, 0] - out[:, 1]).max() <= 1e-12 * amplitude
    assert np.abs(out[:, 2] - out[:, 1]).max() > 3e-4 * amplitude


# --------------------------------------------------------------------------- split steps

_K_N_M, _C_N_S_M, _M_KG = 400.0, 2.0, 1.0
_SINGLE_XML = """
<mujoco>
  <option timestep="0.001" integrator="RK4" gravity="0 0 0"><flag contact="disable"/></option>
  <worldbody>
    <body><joint name="j" type="slide" axis="0 0 1" stiffness="400" damping="2"/>
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/></body>
  </worldbody>
  <actuator><motor joint="j"/></actuator>
</mujoco>"""


def _exact_oscillator(profile: DelayProfile, times, values, t_end):
    """Exact x(t_k) of m x'' + c x' + k x = u(t - h(t)) via matrix exponentials.

    The arrivals are found independently with scipy's brentq.
    """
    arrivals = [
        brentq(
            lambda s, tp=tp: s - profile.delay_s(s) - tp,
            tp,
            tp + profile.max_delay_s + 1e-6,
            xtol=1e-15,
            rtol=1e-15,
        )
        for tp in times
    ]
    a = np.array(
        [[0.0, 1.0, 0.0], [-_K_N_M / _M_KG, -_C_N_S_M / _M_KG, 1.0 / _M_KG], [0.0, 0.0, 0.0]]
    )
    x, t, out = np.zeros(3), 0.0, {}
    for p in sorted({*arrivals, *times, t_end}):
        if p > t_end:
            break
        mid = 0.5 * (t + p)
        x[2] = _held(times, values, mid - profile.delay_s(mid))
        x = expm(a * (p - t)) @ x
        t = p
        out[p] = x[0]
    return [out[tp] for tp in times[1:]] + [out[t_end]]


def _simulate_split(profile: DelayProfile, values, t_c: float, dt: float, split: bool):
    m = mujoco.MjModel.from_xml_string(_SINGLE_XML)
    d = mujoco.MjData(m)
    q = DelayedActuator(profile)
    step_start = [0.0]

    def control(m, d):
        d.ctrl[0] = q.applied_at_stage(d.time, step_start[0])

    n_sub = round(t_c / dt)
    out = []
    mujoco.set_mjcb_control(control)
    try:
        for k, u in enumerate(values):
            t_k, t_next = k * t_c, (k + 1) * t_c
            q.push(t_k, u)
            targets = {t_k + j * dt for j in range(1, n_sub)} | {t_next}
            if split:
                targets |= set(q.jump_times(t_k, t_next))
            for target in sorted(targets):
                if target - d.time <= STAGE_TIME_TOL_S:
                    continue
                m.opt.timestep = target - d.time
                step_start[0] = d.time
                mujoco.mj_step(m, d)
            out.append(float(d.qpos[0]))
    finally:
        mujoco.set_mjcb_control(None)
    return np.array(out)


def test_split_steps_are_fourth_order():
    profile = SinusoidalDelay(mean_s=0.015, amplitude_s=0.010, frequency_hz=5.0)
    t_c, n = 0.01, 60
    values = np.random.default_rng(7).uniform(-10.0, 10.0, n).tolist()
    times = [k * t_c for k in range(n)]
    exact = np.array(_exact_oscillator(profile, times, values, n * t_c))
    err = {
        (dt, split): np.abs(_simulate_split(profile, values, t_c, dt, split) - exact).max()
        for dt in (0.002, 0.001)
        for split in (True, False)
    }
    scale = np.abs(exact).max()
    assert err[0.001, True] < 1e-7 * scale
    assert err[0.002, True] / err[0.001, True] > 12.0  # ~16 for fourth order
    assert err[0.001, False] > 1e3 * err[0.001, True]  # without splitting: first order


@pytest.mark.parametrize("profile", [
    NoDelay(), ConstantDelay(0.02),
    SinusoidalDelay(mean_s=0.015, amplitude_s=0.010, frequency_hz=5.0, phase_rad=0.3),
    StepDelay(times_s=[0.0, 0.1, 0.2], delays_s=[0.012, 0.034, 0.005]),
    CallableDelay(lambda t: 0.01 + 0.005 * math.sin(t), max_delay_s=0.015, max_rate=0.005,
                  rate_fn=lambda t: 0.005 * math.cos(t)),
], ids=["none", "constant", "sine", "steps", "callable"])  # fmt: skip
def test_arrays_of_delays_and_rates_are_the_scalar_methods_bit_for_bit(profile):
    """`delay_s_array` and `rate_array` (one compiled call for the Lyapunov audit's 10 001
    instants) give exactly `delay_s` and `rate` at each instant, breakpoints included; the
    comparison sees a one-ulp change."""
    t = np.concatenate([np.linspace(0.0, 0.3, 301), [0.1, 0.2, np.nextafter(0.1, 0.0)]])
    delays = profile.delay_s_array(t)
    rates = profile.rate_array(t.reshape(2, -1)).reshape(-1)
    assert np.array_equal(delays, [profile.delay_s(float(s)) for s in t])
    assert np.array_equal(rates, [profile.rate(float(s)) for s in t])
    nudged = delays.copy()
    nudged[150] = np.nextafter(nudged[150], 1.0)
    assert not np.array_equal(nudged, [profile.delay_s(float(s)) for s in t])
