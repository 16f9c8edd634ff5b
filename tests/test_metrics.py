"""Metrics against closed-form values.

Each integral criterion is checked on a signal whose integral is known exactly; the
ISO 2631-1 W_k and W_e filters against their defining products of factors, evaluated here
independently, against the standard's tabulated W_k factors and hand-computed W_e
magnitudes, and, applied in the time domain, on pure sines. Per-corner and chassis
metrics of constructed half- and full-car trajectories are checked against hand values;
the quarter car against a frozen copy of the code before the multi-corner metrics, bit
for bit.
"""

import dataclasses
import math
import pickle

import numpy as np
import pytest

from qcar_mj.analysis import criteria, iso2631, metrics
from qcar_mj.analysis.trajectory import ARRAYS, Trajectory
from qcar_mj.errors import InputError
from qcar_mj.vehicle.params import QuarterCarParams

CONTRACT_KEYS = {
    "ise_suspension", "itse_suspension", "iae_suspension", "itae_suspension",
    "ise_tyre", "itse_tyre", "iae_tyre", "itae_tyre",
    "rms_sprung_acc", "max_suspension_travel", "rms_control", "max_control",
}  # fmt: skip
EXTRA_KEYS = {
    "peak_sprung_acc", "rms_sprung_acc_wk", "peak_tyre_load_ratio",
    "rms_control_command", "max_control_command", "airborne_time_fraction", "duration_s",
}  # fmt: skip
#: The quarter car's keys, in the order of `qcar-mj run --json` before the multi-corner
#: metrics (the DESIGN contract: unchanged).
QUARTER_CAR_KEYS_IN_ORDER = (
    "ise_suspension", "itse_suspension", "iae_suspension", "itae_suspension",
    "ise_tyre", "itse_tyre", "iae_tyre", "itae_tyre",
    "rms_sprung_acc", "max_suspension_travel", "rms_control", "max_control",
    "peak_sprung_acc", "rms_sprung_acc_wk", "peak_tyre_load_ratio",
    "rms_control_command", "max_control_command", "airborne_time_fraction", "duration_s",
)  # fmt: skip

DURATION_S = 2.0
STEP_S = 1e-4
AMPLITUDE = -0.03  # m; negative so |A| and A differ
SLOPE = 0.05  # m/s
SINE_HZ = 2.0  # four whole periods in DURATION_S

CRITERIA = {
    "ise": criteria.ise,
    "itse": criteria.itse,
    "iae": criteria.iae,
    "itae": criteria.itae,
}


def _time(duration_s=DURATION_S, step_s=STEP_S):
    return np.linspace(0.0, duration_s, round(duration_s / step_s) + 1)


def _constant(t):
    return np.full_like(t, AMPLITUDE)


def _ramp(t):
    return SLOPE * t


def _sine(t):
    return AMPLITUDE * np.sin(2.0 * np.pi * SINE_HZ * t)


A, T, a = abs(AMPLITUDE), DURATION_S, SLOPE
CLOSED_FORM = [
    # (signal, criterion, exact value, relative tolerance of the trapezoid here)
    (_constant, "ise", A**2 * T, 1e-12),
    (_constant, "itse", A**2 * T**2 / 2, 1e-12),
    (_constant, "iae", A * T, 1e-12),
    (_constant, "itae", A * T**2 / 2, 1e-12),
    (_ramp, "ise", a**2 * T**3 / 3, 1e-7),
    (_ramp, "itse", a**2 * T**4 / 4, 1e-7),
    (_ramp, "iae", a * T**2 / 2, 1e-12),
    (_ramp, "itae", a * T**3 / 3, 1e-7),
    (_sine, "ise", A**2 * T / 2, 1e-9),
    (_sine, "itse", A**2 * T**2 / 4, 1e-9),
    (_sine, "iae", 2 * A * T / math.pi, 1e-6),
    (_sine, "itae", A * T**2 / math.pi, 1e-6),
]


@pytest.mark.parametrize(
    ("make_signal", "criterion", "expected", "rel"),
    CLOSED_FORM,
    ids=[f"{c[0].__name__[1:]}-{c[1]}" for c in CLOSED_FORM],
)
def test_criterion_closed_form(make_signal, criterion, expected, rel):
    t = _time()
    assert CRITERIA[criterion](t, make_signal(t)) == pytest.approx(expected, rel=rel)


@pytest.mark.parametrize("criterion", list(CRITERIA))
def test_criterion_non_uniform_sampling_exact_for_linear_integrand(criterion):
    """On a random grid the trapezoid is still exact where the integrand is linear."""
    rng = np.random.default_rng(1)
    t = np.concatenate(([0.0], np.sort(rng.uniform(0.0, T, 500)), [T]))
    expected = {"ise": A**2 * T, "itse": A**2 * T**2 / 2, "iae": A * T, "itae": A * T**2 / 2}
    value = CRITERIA[criterion](t, _constant(t))
    assert value == pytest.approx(expected[criterion], rel=1e-12)


def test_sine_non_uniform_sampling():
    rng = np.random.default_rng(2)
    t = np.concatenate(([0.0], np.sort(rng.uniform(0.0, T, 40_000)), [T]))
    assert criteria.ise(t, _sine(t)) == pytest.approx(A**2 * T / 2, rel=1e-5)
    assert criteria.rms(t, _sine(t)) == pytest.approx(A / math.sqrt(2), rel=1e-5)


@pytest.mark.parametrize(
    ("t_start_s", "t_end_s"),
    [(0.23, 0.71), (0.0, 0.35), (0.5, 2.0), (0.1001, 1.9999)],
)
def test_window_edges_interpolated_on_coarse_grid(t_start_s, t_end_s):
    """Edges between samples: exact for a ramp (linear integrand of IAE), any grid."""
    t = _time(step_s=0.1)
    value = criteria.iae(t, _ramp(t), t_start_s=t_start_s, t_end_s=t_end_s)
    assert value == pytest.approx(a * (t_end_s**2 - t_start_s**2) / 2, rel=1e-12)


def test_window_time_weight_is_absolute_unless_origin_given():
    t = _time()
    t1, t2 = 0.5, 1.5
    absolute = criteria.itse(t, _constant(t), t_start_s=t1, t_end_s=t2)
    shifted = criteria.itae(t, _constant(t), t_start_s=t1, t_end_s=t2, time_origin_s=t1)
    assert absolute == pytest.approx(A**2 * (t2**2 - t1**2) / 2, rel=1e-12)
    assert shifted == pytest.approx(A * (t2 - t1) ** 2 / 2, rel=1e-12)


def test_window_clipped_to_record():
    t = _time()
    whole = criteria.ise(t, _sine(t))
    assert criteria.ise(t, _sine(t), t_start_s=-5.0, t_end_s=100.0) == whole
    assert criteria.ise(t, _sine(t), t_start_s=1.0, t_end_s=100.0) == pytest.approx(whole / 2)


@pytest.mark.parametrize("function", [*CRITERIA.values(), criteria.rms, criteria.peak])
def test_window_outside_record_is_nan(function):
    t = _time()
    assert math.isnan(function(t, _sine(t), t_start_s=3.0, t_end_s=4.0))


def test_empty_window_and_bad_input_raise():
    t = _time()
    with pytest.raises(ValueError, match="empty window"):
        criteria.ise(t, _sine(t), t_start_s=1.0, t_end_s=1.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        criteria.ise(t[::-1], _sine(t))
    with pytest.raises(ValueError, match="shape"):
        criteria.ise(t, _sine(t)[:-1])


@pytest.mark.parametrize("amplitude", [1.0, -2.5])
def test_rms_and_peak_of_sine(amplitude):
    t = _time()  # samples include the crests t = (k + 1/4) / SINE_HZ
    x = amplitude * np.sin(2.0 * np.pi * SINE_HZ * t)
    assert criteria.rms(t, x) == pytest.approx(abs(amplitude) / math.sqrt(2), rel=1e-9)
    assert criteria.peak(t, x) == pytest.approx(abs(amplitude), rel=1e-12)
    assert criteria.rms(t, np.full_like(t, amplitude)) == pytest.approx(abs(amplitude))


def test_nan_propagates_without_error():
    t = _time()
    x = _sine(t)
    x[100] = np.nan
    assert math.isnan(criteria.ise(t, x))
    assert math.isnan(criteria.peak(t, x))
    assert math.isnan(iso2631.wk_weighted_rms(t, x))


# --------------------------------------------------------------------------- W_k


def _wk_reference(frequency_hz):
    """|W_k| from the factors of ISO 2631-1:1997 Annex A, written out independently."""
    s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
    w1, w2, w3, w4, w5, w6 = (2 * np.pi * f for f in (0.4, 100.0, 12.5, 12.5, 2.37, 3.35))
    q1 = q2 = 1 / np.sqrt(2)
    q4, q5, q6 = 0.63, 0.91, 0.91
    high_pass = 1 / (1 + w1 / (q1 * s) + (w1 / s) ** 2)
    low_pass = 1 / (1 + s / (q2 * w2) + (s / w2) ** 2)
    transition = (1 + s / w3) / (1 + s / (q4 * w4) + (s / w4) ** 2)
    step = (1 + s / (q5 * w5) + (s / w5) ** 2) / (1 + s / (q6 * w6) + (s / w6) ** 2)
    return high_pass * low_pass * transition * step * (w5 / w6) ** 2


FREQUENCIES_HZ = [0.1, 0.5, 1.0, 2.37, 3.35, 6.3, 12.5, 16.0, 50.0, 100.0, 400.0]


@pytest.mark.parametrize("frequency_hz", FREQUENCIES_HZ)
def test_wk_response_matches_formula(frequency_hz):
    response = iso2631.wk_frequency_response(frequency_hz)
    reference = _wk_reference(frequency_hz)
    assert abs(response - reference) <= 1e-9 * abs(reference)


# ISO 2631-1:1997 Table 3, W_k weighting factors (x 1000 in the standard) at the nominal
# one-third-octave frequencies; rounded to 3 decimals there, hence the tolerance.
ISO_TABLE_WK = [
    (0.5, 0.418), (1.0, 0.482), (2.0, 0.531), (4.0, 0.967), (6.3, 1.054),
    (8.0, 1.036), (12.5, 0.902), (16.0, 0.768), (31.5, 0.405), (80.0, 0.132),
]  # fmt: skip


@pytest.mark.parametrize(("frequency_hz", "factor"), ISO_TABLE_WK)
def test_wk_magnitude_matches_iso_table(frequency_hz, factor):
    assert abs(iso2631.wk_frequency_response(frequency_hz)) == pytest.approx(factor, abs=1e-3)


def test_wk_system_is_stable_eighth_order():
    system = iso2631.wk_weighting_system()
    assert system.A.shape == (8, 8)
    assert np.all(np.linalg.eigvals(system.A).real < 0.0)


SETTLE_S = 8.0  # > 14 time constants of the slowest (0.4 Hz high-pass) mode


@pytest.mark.parametrize("frequency_hz", [0.5, 1.0, 4.0, 6.3, 16.0])
def test_wk_weighted_rms_of_sine(frequency_hz):
    """a_w of A sin(2π f t) is |W_k(f)| A/√2 once the start-up transient has gone."""
    amplitude = 1.7
    t = np.arange(0.0, 14.0 + 1e-9, 1e-3)  # the default 1 kHz control rate
    acc = amplitude * np.sin(2 * np.pi * frequency_hz * t)
    periods = math.floor((t[-1] - SETTLE_S) * frequency_hz)
    value = iso2631.wk_weighted_rms(
        t, acc, t_start_s=SETTLE_S, t_end_s=SETTLE_S + periods / frequency_hz
    )
    expected = abs(_wk_reference(frequency_hz)) * amplitude / math.sqrt(2)
    assert value == pytest.approx(expected, rel=2e-3)


def test_wk_weighted_rms_non_uniform_sampling():
    rng = np.random.default_rng(3)
    t = np.concatenate(([0.0], np.sort(rng.uniform(0.0, 12.0, 12_000)), [12.0]))
    acc = np.sin(2 * np.pi * 5.0 * t)
    value = iso2631.wk_weighted_rms(t, acc, t_start_s=SETTLE_S, t_end_s=12.0)
    assert value == pytest.approx(abs(_wk_reference(5.0)) / math.sqrt(2), rel=5e-3)


# --------------------------------------------------------------------------- trajectories


def _trajectory(t, params=None, **arrays):
    values = {name: np.zeros_like(t) for name in ARRAYS}
    values.update(t=t, **arrays)
    metadata = {} if params is None else {"params": params}
    return Trajectory(**values, metadata=metadata)


PARAMS = QuarterCarParams()
STATIC_LOAD_N = (PARAMS.m_s + PARAMS.m_u) * 9.80665


def test_tyre_load_ratio_closed_form():
    t = _time(step_s=1e-3)
    rate = 2e-3  # m/s, wheel rising while the road falls
    trajectory = _trajectory(
        t, PARAMS.as_dict(), zu=rate * t, zu_dot=np.full_like(t, rate),
        zr=-rate * t, zr_dot=np.full_like(t, -rate),
    )  # fmt: skip
    ratio = metrics.tyre_load_ratio(trajectory)
    expected = (PARAMS.k_f * 2 * rate * t + PARAMS.b_f * 2 * rate) / STATIC_LOAD_N
    assert ratio.shape == (len(t), 1)  # (n, C), like the trajectory's corner arrays
    np.testing.assert_allclose(ratio[:, 0], expected, rtol=1e-12)
    result = metrics.compute_metrics(trajectory)
    assert result.peak_tyre_load_ratio == pytest.approx(expected[-1], rel=1e-12)
    assert metrics.STANDARD_GRAVITY_M_PER_S2 == 9.80665


def test_tyre_load_ratio_params_argument_overrides_metadata():
    t = _time(step_s=1e-2)
    trajectory = _trajectory(t, {"m_s": 1.0, "m_u": 1.0, "k_f": 1.0, "b_f": 1.0},
                             zu=np.full_like(t, 0.01))  # fmt: skip
    ratio = metrics.tyre_load_ratio(trajectory, PARAMS)
    np.testing.assert_allclose(ratio[:, 0], PARAMS.k_f * 0.01 / STATIC_LOAD_N, rtol=1e-12)


def test_tyre_load_ratio_needs_parameters():
    t = _time(step_s=1e-2)
    with pytest.raises(InputError, match="params"):
        metrics.compute_metrics(_trajectory(t))
    with pytest.raises(InputError, match="k_f"):
        metrics.tyre_load_ratio(_trajectory(t, {"m_s": 1.0, "m_u": 1.0, "b_f": 1.0}))


def _constant_trajectory():
    t = _time(step_s=1e-3)
    return _trajectory(
        t, PARAMS.as_dict(),
        zs=np.full_like(t, 0.02), zu=np.full_like(t, 0.005), zr=np.full_like(t, 0.01),
        zs_ddot=np.full_like(t, -0.3), u=np.full_like(t, 150.0),
        u_applied=np.full_like(t, -80.0),
    )  # fmt: skip


def test_compute_metrics_on_constant_trajectory():
    result = metrics.compute_metrics(_constant_trajectory()).as_dict()
    s, y = 0.015, 0.005  # suspension and (absolute) tyre deflection, m
    expected = {
        "ise_suspension": s**2 * T, "itse_suspension": s**2 * T**2 / 2,
        "iae_suspension": s * T, "itae_suspension": s * T**2 / 2,
        "ise_tyre": y**2 * T, "itse_tyre": y**2 * T**2 / 2,
        "iae_tyre": y * T, "itae_tyre": y * T**2 / 2,
        "rms_sprung_acc": 0.3, "peak_sprung_acc": 0.3, "max_suspension_travel": s,
        "rms_control": 80.0, "max_control": 80.0,
        "rms_control_command": 150.0, "max_control_command": 150.0,
        "peak_tyre_load_ratio": PARAMS.k_f * y / STATIC_LOAD_N, "duration_s": T,
    }  # fmt: skip
    for key, value in expected.items():
        assert result[key] == pytest.approx(value, rel=1e-12), key
    # A constant is removed by the band-limiting high-pass: only the decaying
    # start-up transient is left.
    assert 0.0 < result["rms_sprung_acc_wk"] < 0.3


def test_compute_metrics_window_clipped_for_partial_run():
    result = metrics.compute_metrics(_constant_trajectory(), window=(1.5, 10.0))
    assert result.duration_s == pytest.approx(0.5)
    assert result.ise_suspension == pytest.approx(0.015**2 * 0.5, rel=1e-12)
    missed = metrics.compute_metrics(_constant_trajectory(), window=(5.0, None))
    assert missed.duration_s == 0.0
    assert math.isnan(missed.ise_suspension)


def test_metric_keys_and_units():
    keys = list(metrics.compute_metrics(_constant_trajectory()).as_dict())
    assert keys == [*QUARTER_CAR_KEYS_IN_ORDER]
    assert set(keys) == CONTRACT_KEYS | EXTRA_KEYS
    assert set(metrics.CONTRACT_METRIC_KEYS) == CONTRACT_KEYS
    assert keys == list(metrics.metric_keys(("fl",), ("heave",)))
    assert {metrics.metric_unit(key) for key in keys} <= set(metrics.METRIC_UNITS.values())
    assert set(keys) <= set(metrics.METRIC_UNITS)
    assert metrics.METRIC_UNITS["itse_suspension"] == "m^2 s^2"
    assert metrics.METRIC_UNITS["peak_tyre_load_ratio"] == "-"


def test_format_metrics_table():
    result = metrics.compute_metrics(_constant_trajectory())
    table = metrics.format_metrics_table({"s1 / smc": result, "s1 / hinf": result})
    lines = table.splitlines()
    assert len(lines) == 4
    assert lines[0].startswith("| run | ise_suspension (m^2 s) |")
    assert lines[1] == "|---|" + "---:|" * len(QUARTER_CAR_KEYS_IN_ORDER)
    assert lines[2].startswith("| s1 / smc | 0.00045 |")
    short = metrics.format_metrics_table({"x": result}, keys=["max_control"])
    assert short.splitlines()[-1] == "| x | 80 |"
    with pytest.raises(ValueError, match="unknown metric"):
        metrics.format_metrics_table({"x": result}, keys=["nope"])


# --------------------------------------------------------------------------- W_e


def _we_magnitude_by_hand(frequency_hz):
    """|W_e| from ISO 2631-1:1997 Annex A, Table A.2 (f1 = 0.4 Hz, f2 = 100 Hz,
    f3 = f4 = 1 Hz, Q4 = 0.63, Butterworth band limits, no upward step), as real
    magnitudes of the three factors: |H_h| = 1/sqrt(1 + (f1/f)^4), |H_l| =
    1/sqrt(1 + (f/f2)^4), |H_t| = sqrt(1 + (f/f3)^2) / sqrt((1 - (f/f4)^2)^2 + (f/(Q4 f4))^2).
    """
    f = np.asarray(frequency_hz, dtype=float)
    f1, f2, f3, f4, q4 = 0.4, 100.0, 1.0, 1.0, 0.63
    high_pass = 1 / np.sqrt(1 + (f1 / f) ** 4)
    low_pass = 1 / np.sqrt(1 + (f / f2) ** 4)
    transition = np.sqrt(1 + (f / f3) ** 2) / np.sqrt(
        (1 - (f / f4) ** 2) ** 2 + (f / (q4 * f4)) ** 2
    )
    return high_pass * low_pass * transition


@pytest.mark.parametrize("frequency_hz", FREQUENCIES_HZ)
def test_we_magnitude_matches_hand_formula(frequency_hz):
    magnitude = abs(iso2631.we_frequency_response(frequency_hz))
    assert magnitude == pytest.approx(_we_magnitude_by_hand(frequency_hz), rel=1e-9)


# |W_e| worked out by hand to 3 decimals. At 1 Hz, for instance: |H_t(j ω4)| = √2 Q4 =
# 0.8910, |H_h| = 1/|1 − 0.4² − j √2 0.4| = 0.9874, |H_l| = 1 − 5e-9: 0.880.
HAND_WE = [(0.5, 0.862), (1.0, 0.880), (2.0, 0.512), (4.0, 0.253)]


@pytest.mark.parametrize(("frequency_hz", "factor"), HAND_WE)
def test_we_magnitude_hand_values(frequency_hz, factor):
    assert abs(iso2631.we_frequency_response(frequency_hz)) == pytest.approx(factor, abs=5e-4)
    one_hz = 0.63 * math.sqrt(2) / math.hypot(1 - 0.4**2, math.sqrt(2) * 0.4)
    assert abs(iso2631.we_frequency_response(1.0)) == pytest.approx(one_hz, rel=1e-7)


def test_we_constants_and_system():
    assert (iso2631.WE_F1_HZ, iso2631.WE_F2_HZ, iso2631.WE_F3_HZ, iso2631.WE_F4_HZ) == (
        0.4, 100.0, 1.0, 1.0,
    )  # fmt: skip
    assert iso2631.WE_Q1 == iso2631.WE_Q2 == 1 / math.sqrt(2)
    assert iso2631.WE_Q4 == 0.63
    assert not iso2631.W_E.has_upward_step and iso2631.W_K.has_upward_step
    system = iso2631.we_weighting_system()
    assert system.A.shape == (6, 6)  # three second-order sections, no upward step
    assert np.all(np.linalg.eigvals(system.A).real < 0.0)
    with pytest.raises(ValueError, match="f5"):
        iso2631.FrequencyWeighting("bad", 0.4, 0.7, 100.0, 0.7, 1.0, 1.0, 0.63, f5_hz=2.0)


@pytest.mark.parametrize("frequency_hz", [0.5, 1.0, 2.0, 4.0])
def test_we_weighted_rms_of_sine(frequency_hz):
    """a_w of A sin(2π f t) (rad/s^2) is |W_e(f)| A/√2 once the transient has gone."""
    amplitude = 0.9
    t = np.arange(0.0, 14.0 + 1e-9, 1e-3)
    acc = amplitude * np.sin(2 * np.pi * frequency_hz * t)
    periods = math.floor((t[-1] - SETTLE_S) * frequency_hz)
    value = iso2631.we_weighted_rms(
        t, acc, t_start_s=SETTLE_S, t_end_s=SETTLE_S + periods / frequency_hz
    )
    expected = _we_magnitude_by_hand(frequency_hz) * amplitude / math.sqrt(2)
    assert value == pytest.approx(expected, rel=2e-3)


def test_weighting_builder_takes_the_constants():
    """W_k and W_e are the one builder fed two sets of constants."""
    assert np.array_equal(iso2631.wk_weighting_system().A, iso2631.weighting_system(iso2631.W_K).A)
    custom = iso2631.FrequencyWeighting("W_e", 0.4, 1 / math.sqrt(2), 100.0, 1 / math.sqrt(2),
                                        1.0, 1.0, 0.63)  # fmt: skip
    f = np.array([0.3, 1.0, 7.0])
    np.testing.assert_array_equal(
        iso2631.weighting_frequency_response(custom, f), iso2631.we_frequency_response(f)
    )


# --------------------------------------------------------------------------- combined


def test_comfort_factors():
    assert iso2631.COMFORT_K_Z == 1.0
    assert iso2631.COMFORT_K_RX_M_PER_RAD == 0.63  # roll, about x
    assert iso2631.COMFORT_K_RY_M_PER_RAD == 0.40  # pitch, about y


def test_combined_weighted_rms_formula():
    a_z, a_pitch, a_roll = 0.3, 0.5, 0.2  # m/s^2, rad/s^2, rad/s^2
    full = iso2631.combined_weighted_rms(a_z, a_pitch, a_roll)
    assert full == pytest.approx(math.sqrt(0.3**2 + (0.40 * 0.5) ** 2 + (0.63 * 0.2) ** 2))
    assert iso2631.combined_weighted_rms(a_z, a_pitch) == pytest.approx(math.hypot(0.3, 0.2))
    assert iso2631.combined_weighted_rms(a_z) == pytest.approx(0.3)
    assert iso2631.combined_weighted_rms(0.0, None, 1.0) == pytest.approx(0.63)
    assert math.isnan(iso2631.combined_weighted_rms(math.nan, 0.1, 0.1))


# --------------------------------------------------------------------------- several corners

# A constructed full car: corners at (±a front/rear, ±w), left-right symmetric, so each
# corner's static share of the sprung mass is m_s b / (2 (a + b)) at the front and
# m_s a / (2 (a + b)) at the rear (moment balance about the axles).
FULL_M_S, FULL_A_M, FULL_B_M, FULL_W_M = 1000.0, 1.2, 1.5, 0.75
G = 9.80665


def _full_car_params(dofs=("heave", "pitch", "roll")):
    from qcar_mj.vehicle.params import CornerParams, VehicleParams

    def corner(name, x, y, m_u, k_f, b_f):
        return CornerParams(name, x_m=x, y_m=y, m_u=m_u, k_s1=30_000.0, k_f=k_f, b_f=b_f)

    a, b, w = FULL_A_M, FULL_B_M, FULL_W_M
    if "roll" not in dofs:
        corners = (corner("f", a, 0.0, 60.0, 200_000.0, 500.0),
                   corner("r", -b, 0.0, 90.0, 220_000.0, 700.0))  # fmt: skip
    else:
        corners = (
            corner("fl", a, w, 30.0, 180_000.0, 100.0),
            corner("fr", a, -w, 30.0, 180_000.0, 100.0),
            corner("rl", -b, w, 45.0, 190_000.0, 200.0),
            corner("rr", -b, -w, 45.0, 190_000.0, 200.0),
        )  # fmt: skip
    return VehicleParams(m_s=FULL_M_S, corners=corners, dofs=dofs)


def _static_shares_by_hand(params):
    a, b = FULL_A_M, FULL_B_M
    per_axle = 1 if "roll" not in params.dofs else 2
    front = FULL_M_S * b / (a + b) / per_axle
    rear = FULL_M_S * a / (a + b) / per_axle
    return [front if c.x_m > 0 else rear for c in params.corners]


# Signals (window [WINDOW_START_S, WINDOW_END_S] inside a 0-15 s record): per corner i
# (scale c = i + 1) constants z_s = 0.02 c, z_u = 0.005 c, z_r = 0, u = 150 c,
# u_applied = -80 c and the sprung acceleration 0.3 c sin(2π 2.5 t); the chassis heave,
# pitch and roll accelerations are sines at 5, 1 and 2 Hz. The window holds whole
# periods of each, and the 1 ms grid holds their crests.
WINDOW_START_S, WINDOW_END_S, RECORD_END_S = 8.0, 14.0, 15.0
CORNER_ACC_HZ = 2.5
CHASSIS = {"heave": (0.8, 5.0), "pitch": (0.6, 1.0), "roll": (0.4, 2.0)}  # amplitude, Hz


def _vehicle_trajectory(params):
    t = np.linspace(0.0, RECORD_END_S, round(RECORD_END_S / 1e-3) + 1)
    n, corners = len(t), params.corner_names
    scale = np.arange(1.0, len(corners) + 1.0)
    ones = np.ones((n, 1))
    arrays = {name: np.zeros((n, len(corners))) for name in ARRAYS if name != "t"}
    arrays.update(
        zs=0.02 * scale * ones, zu=0.005 * scale * ones, u=150.0 * scale * ones,
        u_applied=-80.0 * scale * ones,
        zs_ddot=0.3 * scale * np.sin(2 * np.pi * CORNER_ACC_HZ * t)[:, None],
    )  # fmt: skip
    q_ddot = np.column_stack(
        [CHASSIS[d][0] * np.sin(2 * np.pi * CHASSIS[d][1] * t) for d in params.dofs]
    )
    rest = np.zeros_like(q_ddot)
    return Trajectory(t=t, **arrays, corners=corners, dofs=params.dofs, q=rest, q_dot=rest,
                      q_ddot=q_ddot)  # fmt: skip


def _wk_magnitude(frequency_hz):
    return abs(_wk_reference(frequency_hz))


def _expected_vehicle_metrics(params):
    """Every metric of `_vehicle_trajectory` over the window, by hand."""
    t1, t2 = WINDOW_START_S, WINDOW_END_S
    span, span2 = t2 - t1, (t2**2 - t1**2) / 2
    out = {}
    shares = _static_shares_by_hand(params)
    for i, corner in enumerate(params.corners):
        c = i + 1.0
        d, y, acc = 0.015 * c, 0.005 * c, 0.3 * c  # deflections (m), amplitude (m/s^2)
        values = {
            "ise_suspension": d**2 * span, "itse_suspension": d**2 * span2,
            "iae_suspension": d * span, "itae_suspension": d * span2,
            "ise_tyre": y**2 * span, "itse_tyre": y**2 * span2,
            "iae_tyre": y * span, "itae_tyre": y * span2,
            "rms_sprung_acc": acc / math.sqrt(2), "max_suspension_travel": d,
            "rms_control": 80.0 * c, "max_control": 80.0 * c,
            "peak_sprung_acc": acc,
            "rms_sprung_acc_wk": _wk_magnitude(CORNER_ACC_HZ) * acc / math.sqrt(2),
            "peak_tyre_load_ratio": corner.k_f * y / ((shares[i] + corner.m_u) * G),
            "rms_control_command": 150.0 * c, "max_control_command": 150.0 * c,
            # a constant tyre extension: airborne throughout where it exceeds the load
            "airborne_time_fraction": float(corner.k_f * y > (shares[i] + corner.m_u) * G),
        }  # fmt: skip
        out.update({f"{key}_{corner.name}": value for key, value in values.items()})
    weighted = {}
    for dof in params.dofs:
        amplitude, frequency_hz = CHASSIS[dof]
        out[f"rms_{dof}_acc"] = amplitude / math.sqrt(2)
        out[f"peak_{dof}_acc"] = amplitude
        if dof == "heave":
            weighted[dof] = out["rms_heave_acc_wk"] = (
                _wk_magnitude(frequency_hz) * amplitude / math.sqrt(2)
            )
        else:
            weighted[dof] = out[f"rms_{dof}_acc_we"] = (
                _we_magnitude_by_hand(frequency_hz) * amplitude / math.sqrt(2)
            )
    out["rms_weighted_acc"] = math.sqrt(
        weighted["heave"] ** 2 + (0.40 * weighted.get("pitch", 0.0)) ** 2
        + (0.63 * weighted.get("roll", 0.0)) ** 2
    )  # fmt: skip
    out["duration_s"] = span
    return out


WEIGHTED_KEYS = ("rms_sprung_acc_wk", "rms_heave_acc_wk", "rms_pitch_acc_we", "rms_roll_acc_we",
                 "rms_weighted_acc")  # fmt: skip


def _is_weighted(key):
    return any(key == k or key.startswith(f"{k}_") for k in WEIGHTED_KEYS)


@pytest.mark.parametrize("dofs", [("heave", "pitch", "roll"), ("heave", "pitch")])
def test_vehicle_metrics_by_hand(dofs):
    params = _full_car_params(dofs)
    result = metrics.compute_metrics(
        _vehicle_trajectory(params), params, window=(WINDOW_START_S, WINDOW_END_S)
    ).as_dict()
    expected = _expected_vehicle_metrics(params)
    assert set(result) == set(expected)  # every metric has its hand value
    for key, value in expected.items():
        # Weighted: first-order hold and start-up transient (see the W_k tests); peaks:
        # the crests are samples; the rest is the trapezoid on constants or whole periods.
        rel = 2e-3 if _is_weighted(key) else 1e-9
        assert result[key] == pytest.approx(value, rel=rel), key


def test_full_car_keys_suffix_rule_and_order():
    params = _full_car_params()
    result = metrics.compute_metrics(_vehicle_trajectory(params), params)
    keys = list(result.as_dict())
    corners = ("fl", "fr", "rl", "rr")
    assert keys == list(metrics.metric_keys(corners, params.dofs))
    assert keys[:4] == ["ise_suspension_fl", "ise_suspension_fr", "ise_suspension_rl",
                        "ise_suspension_rr"]  # fmt: skip
    contract = [f"{k}_{c}" for k in CONTRACT_KEYS_IN_ORDER for c in corners]
    contract += ["rms_heave_acc", "rms_pitch_acc", "rms_roll_acc", "rms_weighted_acc"]
    assert keys[: len(contract)] == contract
    extras = [f"{k}_{c}" for k in QUARTER_CAR_KEYS_IN_ORDER[12:-1] for c in corners]
    extras += ["peak_heave_acc", "rms_heave_acc_wk", "peak_pitch_acc", "rms_pitch_acc_we",
               "peak_roll_acc", "rms_roll_acc_we", "duration_s"]  # fmt: skip
    assert keys[len(contract) :] == extras
    assert not set(keys) & set(QUARTER_CAR_KEYS_IN_ORDER[:-1])  # no bare corner key
    assert result.corner("rr") == {k: result[f"{k}_rr"] for k in QUARTER_CAR_KEYS_IN_ORDER[:-1]}


CONTRACT_KEYS_IN_ORDER = QUARTER_CAR_KEYS_IN_ORDER[:12]


def test_half_car_has_no_roll_keys():
    params = _full_car_params(("heave", "pitch"))
    keys = metrics.compute_metrics(_vehicle_trajectory(params), params).as_dict()
    assert "rms_roll_acc" not in keys and "rms_pitch_acc_we" in keys
    assert "max_suspension_travel_f" in keys and "max_suspension_travel_r" in keys


def test_several_corners_heave_only_vehicle():
    from qcar_mj.vehicle.params import CornerParams, VehicleParams

    params = VehicleParams(
        m_s=500.0, corners=(CornerParams("a", x_m=1.0), CornerParams("b", x_m=-1.0))
    )
    t = _time(step_s=1e-3)
    arrays = {name: np.zeros((len(t), 2)) for name in ARRAYS if name != "t"}
    arrays["zs_ddot"] = np.column_stack([np.sin(2 * np.pi * SINE_HZ * t)] * 2)
    trajectory = Trajectory(t=t, **arrays, corners=("a", "b"), q=arrays["zs"][:, :1],
                            q_dot=arrays["zs"][:, :1], q_ddot=arrays["zs_ddot"][:, :1])  # fmt: skip
    result = metrics.compute_metrics(trajectory, params).as_dict()
    assert result["rms_heave_acc"] == pytest.approx(1 / math.sqrt(2), rel=1e-9)
    assert result["rms_weighted_acc"] == result["rms_heave_acc_wk"]  # k_z = 1, no rotations
    assert "rms_pitch_acc" not in result and "rms_sprung_acc_b" in result


def test_metric_unit_strips_corner_suffix():
    unit = metrics.metric_unit
    assert unit("max_control_rr") == "N"
    assert unit("ise_suspension_fl") == "m^2 s"
    assert unit("itae_tyre_r") == "m s^2"
    assert unit("rms_sprung_acc_wk_fl") == "m/s^2"
    assert unit("rms_control_command_front_left") == "N"
    assert unit("peak_tyre_load_ratio_f") == "-"
    assert unit("rms_pitch_acc_we") == "rad/s^2"
    assert unit("peak_roll_acc") == "rad/s^2"
    assert unit("rms_heave_acc_wk") == "m/s^2"
    assert unit("rms_weighted_acc") == "m/s^2"
    assert unit("duration_s") == "s"
    for bad in ("nope", "rms_pitch_acc_fl", "max_control_", "duration_s_fl"):
        with pytest.raises(ValueError, match="unknown metric"):
            unit(bad)
    params = _full_car_params()
    for key in metrics.compute_metrics(_vehicle_trajectory(params), params).as_dict():
        assert unit(key) in {"m^2 s", "m^2 s^2", "m s", "m s^2", "m/s^2", "rad/s^2", "m", "N",
                             "-", "s"}  # fmt: skip


def test_windowing_applies_to_every_metric():
    """Nothing after the window end reaches any metric; before the window start, only
    the weighted ones see the record (the filter runs from the record's start)."""
    params = _full_car_params()
    base = _vehicle_trajectory(params)
    window = (WINDOW_START_S, WINDOW_END_S)  # both on samples
    reference = metrics.compute_metrics(base, params, window).as_dict()
    rng = np.random.default_rng(7)

    def perturbed(mask):
        changes = {}
        for name in ("zs", "zs_dot", "zs_ddot", "zu", "zu_dot", "zr", "zr_dot", "u",
                     "u_applied", "q_ddot"):  # fmt: skip
            array = getattr(base, name).copy()
            array[mask] += rng.normal(0.0, 5.0, array[mask].shape)
            changes[name] = array
        return dataclasses.replace(base, **changes)

    after = metrics.compute_metrics(perturbed(base.t > WINDOW_END_S), params, window).as_dict()
    for key, value in reference.items():
        assert after[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
    # Just before the window, where the weighting filters still remember it.
    just_before = (base.t > WINDOW_START_S - 0.5) & (base.t < WINDOW_START_S)
    before = metrics.compute_metrics(perturbed(just_before), params, window)
    for key, value in reference.items():
        if _is_weighted(key):
            assert before[key] != pytest.approx(value, rel=1e-3), key
        else:
            assert before[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key


def test_vehicle_window_outside_record_is_nan():
    params = _full_car_params()
    result = metrics.compute_metrics(_vehicle_trajectory(params), params, (20.0, 30.0))
    values = result.as_dict()
    assert values.pop("duration_s") == 0.0
    assert all(math.isnan(v) for v in values.values())


# --------------------------------------------------------------------------- tyre load, corners


def test_static_share_of_one_corner_is_m_s_exactly():
    vehicle = PARAMS.vehicle()
    assert vehicle.static_sprung_shares_kg()[0] == PARAMS.m_s  # exactly, not approximately
    t = _time(step_s=1e-3)
    rng = np.random.default_rng(4)
    trajectory = _trajectory(t, zu=rng.normal(0, 0.01, t.shape), zu_dot=rng.normal(0, 0.1, t.shape))
    np.testing.assert_array_equal(
        metrics.tyre_load_ratio(trajectory, vehicle), metrics.tyre_load_ratio(trajectory, PARAMS)
    )


def test_static_shares_of_full_car_by_hand():
    for dofs in (("heave", "pitch", "roll"), ("heave", "pitch")):
        params = _full_car_params(dofs)
        np.testing.assert_allclose(
            params.static_sprung_shares_kg(), _static_shares_by_hand(params), rtol=1e-12
        )


def test_tyre_load_ratio_per_corner_with_damping():
    params = _full_car_params()
    t = _time(step_s=1e-3)
    n = len(t)
    rate = np.array([1e-3, 2e-3, 3e-3, 4e-3])  # m/s, each wheel rising
    arrays = {name: np.zeros((n, 4)) for name in ARRAYS if name != "t"}
    arrays.update(zu=t[:, None] * rate, zu_dot=np.ones((n, 1)) * rate)
    q = np.zeros((n, 3))
    trajectory = Trajectory(t=t, **arrays, corners=params.corner_names, dofs=params.dofs,
                            q=q, q_dot=q, q_ddot=q)  # fmt: skip
    ratio = metrics.tyre_load_ratio(trajectory, params)
    shares = _static_shares_by_hand(params)
    for i, c in enumerate(params.corners):
        expected = (c.k_f * rate[i] * t + c.b_f * rate[i]) / ((shares[i] + c.m_u) * G)
        np.testing.assert_allclose(ratio[:, i], expected, rtol=1e-12)
    per_corner = [params.quarter_car(i) for i in range(4)]
    # (s + m_u) g per corner against the plant's static equilibrium: equal on this
    # left-right symmetric car up to the solve's rounding
    np.testing.assert_allclose(metrics.tyre_load_ratio(trajectory, per_corner), ratio,
                               rtol=1e-14)  # fmt: skip


def test_tyre_load_parameters_must_fit_the_corners():
    params = _full_car_params()
    trajectory = _vehicle_trajectory(params)
    with pytest.raises(InputError, match="VehicleParams"):
        metrics.tyre_load_ratio(dataclasses.replace(trajectory, metadata={"params": {}}))
    with pytest.raises(InputError, match="not the trajectory's"):
        metrics.tyre_load_ratio(trajectory, _full_car_params(("heave", "pitch")))
    with pytest.raises(InputError, match="3 sets"):
        metrics.tyre_load_ratio(trajectory, [PARAMS] * 3)


# --------------------------------------------------------------------------- Metrics


def test_metrics_attribute_and_key_access():
    result = metrics.compute_metrics(_constant_trajectory())
    assert result.rms_control == result["rms_control"] == 80.0
    assert result.max_suspension_travel == pytest.approx(0.015)
    assert result.ise_suspension == result.as_dict()["ise_suspension"]
    assert "rms_control" in result and len(result) == len(QUARTER_CAR_KEYS_IN_ORDER)
    assert list(result) == list(QUARTER_CAR_KEYS_IN_ORDER)
    with pytest.raises(AttributeError, match="no metric"):
        _ = result.rms_heave_acc  # a quarter car has no chassis keys
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.rms_control = 1.0
    with pytest.raises(KeyError):
        result.corner("rr")
    params = _full_car_params()
    full = metrics.compute_metrics(_vehicle_trajectory(params), params)
    assert full.max_suspension_travel_rr == full["max_suspension_travel_rr"]
    assert full.corners == ("fl", "fr", "rl", "rr") and full.dofs == params.dofs


def test_metrics_value_semantics():
    one = metrics.Metrics({"a": 1.0, "b": 2})
    assert one.as_dict() == {"a": 1.0, "b": 2.0}
    assert one == metrics.Metrics((("a", 1.0), ("b", 2.0)))
    assert hash(one) == hash(metrics.Metrics({"a": 1.0, "b": 2.0}))
    copy = pickle.loads(pickle.dumps(one))
    assert copy == one and copy.b == 2.0
    mutable = one.as_dict()
    mutable["a"] = 5.0
    assert one.a == 1.0  # as_dict is a copy
    with pytest.raises(ValueError, match="twice"):
        metrics.Metrics((("a", 1.0), ("a", 2.0)))
    changed = one.replace(b=7.0)
    assert list(changed.as_dict().items()) == [("a", 1.0), ("b", 7.0)] and one.b == 2.0
    with pytest.raises(KeyError, match="no metric 'c'"):
        one.replace(c=1.0)


def test_format_metrics_table_several_corners_and_mixed_rows():
    params = _full_car_params()
    full = metrics.compute_metrics(_vehicle_trajectory(params), params)
    quarter = metrics.compute_metrics(_constant_trajectory())
    table = metrics.format_metrics_table(
        {"full": full, "quarter": quarter}, keys=["max_control_rr", "rms_pitch_acc", "max_control"]
    )
    lines = table.splitlines()
    assert lines[0] == "| run | max_control_rr (N) | rms_pitch_acc (rad/s^2) | max_control (N) |"
    assert lines[2] == "| full | 320 | 0.4243 | – |"
    assert lines[3] == "| quarter | – | – | 80 |"
    whole = metrics.format_metrics_table({"full": full}).splitlines()[0]
    assert whole.count("|") == len(full) + 2


# --------------------------------------------------------------------------- quarter car as before

# A frozen copy of the one-corner code before the multi-corner metrics (commit d792f47):
# the W_k filter built as it was, and the criteria of column 0. The quarter car's metrics
# must equal these to the bit, in this order.


def _old_wk_sections():
    w1, w2, w3, w4, w5, w6 = (2.0 * math.pi * f for f in (0.4, 100.0, 12.5, 12.5, 2.37, 3.35))
    q1 = q2 = 1.0 / math.sqrt(2.0)
    q4, q5, q6 = 0.63, 0.91, 0.91
    return [
        ([1.0, 0.0, 0.0], [1.0, w1 / q1, w1**2]),
        ([w2**2], [1.0, w2 / q2, w2**2]),
        ([w4**2 / w3, w4**2], [1.0, w4 / q4, w4**2]),
        ([1.0, w5 / q5, w5**2], [1.0, w6 / q6, w6**2]),
    ]


def _old_wk_system():
    from scipy import signal

    a, b, c, d = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    for num, den in _old_wk_sections():
        a2, b2, c2, d2 = signal.tf2ss(num, den)
        a = np.block([[a, np.zeros((a.shape[0], a2.shape[1]))], [b2 @ c, a2]])
        b = np.vstack([b, b2 @ d])
        c = np.hstack([d2 @ c, c2])
        d = d2 @ d
    return signal.StateSpace(a, b, c, d)


def _old_wk_weighted(t, a):
    from scipy import signal

    if t.size < 2:
        return np.zeros_like(a)
    system = _old_wk_system()
    steps = np.diff(t)
    if np.allclose(steps, steps[0]):
        _, a_w, _ = signal.lsim(system, a, t - t[0], interp=True)
        return np.asarray(a_w, dtype=float)
    span_s = t[-1] - t[0]
    grid = np.linspace(0.0, span_s, math.ceil(span_s / float(np.median(steps))) + 1)
    _, a_w_grid, _ = signal.lsim(system, np.interp(grid, t - t[0], a), grid, interp=True)
    return np.interp(t - t[0], grid, a_w_grid)


def _old_tyre_load_ratio(trajectory, params):
    p = params.quarter_car(0) if hasattr(params, "quarter_car") else params
    p = p.as_dict() if hasattr(p, "as_dict") else p
    tr = trajectory
    force_n = p["k_f"] * tr.tyre_deflection_m[:, 0] + p["b_f"] * (tr.zu_dot[:, 0] - tr.zr_dot[:, 0])
    return force_n / ((p["m_s"] + p["m_u"]) * 9.80665)


def _old_quarter_car_metrics(trajectory, params, window, time_origin_s=0.0):
    """The old `compute_metrics(...).as_dict()` of a one-corner trajectory."""
    t_start_s, t_end_s = (None, None) if window is None else window
    span = {"t_start_s": t_start_s, "t_end_s": t_end_s}
    t = trajectory.t
    tr = trajectory
    ratio = _old_tyre_load_ratio(trajectory, params)
    suspension = tr.suspension_deflection_m[:, 0]
    tyre = tr.tyre_deflection_m[:, 0]
    lo = t[0] if t_start_s is None else max(float(t_start_s), t[0])
    hi = t[-1] if t_end_s is None else min(float(t_end_s), t[-1])
    m, origin = metrics, {"time_origin_s": time_origin_s}
    return {
        "ise_suspension": m.ise(t, suspension, **span),
        "itse_suspension": m.itse(t, suspension, **span, **origin),
        "iae_suspension": m.iae(t, suspension, **span),
        "itae_suspension": m.itae(t, suspension, **span, **origin),
        "ise_tyre": m.ise(t, tyre, **span),
        "itse_tyre": m.itse(t, tyre, **span, **origin),
        "iae_tyre": m.iae(t, tyre, **span),
        "itae_tyre": m.itae(t, tyre, **span, **origin),
        "rms_sprung_acc": m.rms(t, tr.zs_ddot[:, 0], **span),
        "max_suspension_travel": m.peak(t, suspension, **span),
        "rms_control": m.rms(t, tr.u_applied[:, 0], **span),
        "max_control": m.peak(t, tr.u_applied[:, 0], **span),
        "peak_sprung_acc": m.peak(t, tr.zs_ddot[:, 0], **span),
        "rms_sprung_acc_wk": m.rms(t, _old_wk_weighted(t, tr.zs_ddot[:, 0]), **span),
        "peak_tyre_load_ratio": m.peak(t, ratio, **span),
        "rms_control_command": m.rms(t, tr.u[:, 0], **span),
        "max_control_command": m.peak(t, tr.u[:, 0], **span),
        "duration_s": float(hi - lo) if lo <= hi else 0.0,
    }


def _bits(values):
    """Keys and exact bit patterns, in order (NaN compares equal to NaN here); the
    metric added after the old code (``airborne_time_fraction``) is left out."""
    return [(key, float(value).hex()) for key, value in values.items()
            if not key.startswith("airborne_time_fraction")]  # fmt: skip


def test_wk_system_is_the_old_one_to_the_bit():
    new, old = iso2631.wk_weighting_system(), _old_wk_system()
    for name in ("A", "B", "C", "D"):
        assert np.array_equal(getattr(new, name), getattr(old, name)), name


QUARTER_WINDOWS = [None, (1.0, 4.0), (0.2537, None), (None, 2.0), (0.5, 30.0), (6.0, 7.0)]


@pytest.mark.parametrize("window", QUARTER_WINDOWS)
@pytest.mark.parametrize("uniform", [True, False])
def test_quarter_car_bit_identical_on_random_signals(window, uniform):
    rng = np.random.default_rng(11)
    t = _time(5.0, 1e-3)
    if not uniform:
        t = np.sort(np.concatenate(([0.0, 5.0], rng.uniform(0.0, 5.0, 4000))))
    names = ("zs", "zs_dot", "zs_ddot", "zu", "zu_dot", "zr", "zr_dot", "u", "u_applied")
    arrays = {name: rng.normal(0.0, 0.05, t.shape).cumsum() for name in names}
    trajectory = _trajectory(t, **arrays)
    for params in (PARAMS, PARAMS.vehicle()):
        new = metrics.compute_metrics(trajectory, params, window, time_origin_s=0.1)
        old = _old_quarter_car_metrics(trajectory, params, window, time_origin_s=0.1)
        assert _bits(new.as_dict()) == _bits(old)
        # The signals behind the peaks and weighted RMS, sample by sample.
        ratio = metrics.tyre_load_ratio(trajectory, params)[:, 0]
        np.testing.assert_array_equal(ratio, _old_tyre_load_ratio(trajectory, params))
    np.testing.assert_array_equal(
        iso2631.wk_weighted_acceleration(t, arrays["zs_ddot"]),
        _old_wk_weighted(t, arrays["zs_ddot"]),
    )


def test_quarter_car_bit_identical_on_a_mujoco_run():
    """A real run (paper-2: delayed actuator, the paper's controller), before and after."""
    from qcar_mj.experiment import run_scenario
    from qcar_mj.scenarios import load_scenario

    outcome = run_scenario(load_scenario("paper-2"), "smc")
    trajectory, plant = outcome.trajectory, outcome.plant_params
    assert _bits(outcome.metrics.as_dict()) == _bits(
        _old_quarter_car_metrics(trajectory, plant, None)
    )
    for window in QUARTER_WINDOWS:
        new = metrics.compute_metrics(trajectory, plant, window)
        assert _bits(new.as_dict()) == _bits(_old_quarter_car_metrics(trajectory, plant, window))
    assert outcome.metrics.rms_control == outcome.metrics.as_dict()["rms_control"]


def test_weighted_signal_is_filtered_once_per_record_and_window_independent(monkeypatch):
    """A record's weighted signal is kept by a digest of its bytes: asked again (another metrics
    window of the same run) it is not filtered again and equals the first bit for bit; a
    record differing in one sample is filtered anew; the caller's copy is its own."""
    t = np.linspace(0.0, 2.0, 2001)
    acc = np.sin(2.0 * math.pi * 4.0 * t)
    monkeypatch.setattr(iso2631, "_RECENT", {})
    calls = []
    filtered = iso2631._filtered
    monkeypatch.setattr(iso2631, "_filtered", lambda *a: calls.append(1) or filtered(*a))
    first = iso2631.weighted_signal(iso2631.W_K, t, acc)
    first[0] = 99.0  # the caller's copy
    again = iso2631.weighted_signal(iso2631.W_K, t, acc.copy())
    assert len(calls) == 1
    assert np.array_equal(again, filtered(iso2631.W_K, t, acc))
    other = acc.copy()
    other[1000] = np.nextafter(other[1000], np.inf)
    iso2631.weighted_signal(iso2631.W_K, t, other)
    assert len(calls) == 2
    expected = iso2631.rms(t, filtered(iso2631.W_K, t, acc), t_end_s=1.0)
    assert iso2631.wk_weighted_rms(t, acc, t_end_s=1.0) == expected
    assert len(calls) == 2
