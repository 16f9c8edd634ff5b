"""Tests of qcar_mj.inputs.roads: values against hand computation, derivatives against finite
differences and closed forms, scalar against vectorised path, CSV and config errors."""

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.interpolate import CubicSpline

from qcar_mj.errors import InputError
from qcar_mj.inputs import road_config
from qcar_mj.inputs.iso8608 import IsoRoad, iso8608_band_rms_m, iso8608_displacement_psd_m3
from qcar_mj.inputs.measured import MeasuredRoad
from qcar_mj.inputs.road_config import road_from_config
from qcar_mj.inputs.roads import BumpRoad, FlatRoad, SineRoad, SmoothStepRoad

# A small measured table: 11 points over 20 m, driven at 10 m/s (t from 0 to 2 s).
TABLE_DISTANCE_M = np.linspace(0.0, 20.0, 11)
TABLE_HEIGHT_M = np.array([0.0, 0.01, 0.03, 0.02, -0.01, 0.0, 0.04, 0.05, 0.02, 0.0, 0.01])
TABLE_SPEED_M_PER_S = 10.0

ROADS = {
    "flat": FlatRoad(),
    "bump": BumpRoad(height_m=0.1, length_m=5.0, speed_m_per_s=12.5, start_s=0.5),
    "sine": SineRoad(amplitude_m=0.2, frequency_hz=3.0, phase_rad=0.3),
    "step": SmoothStepRoad(height_m=0.05, start_s=1.0, rise_time_s=0.5),
    "step_down": SmoothStepRoad(height_m=-0.08, start_s=0.2, rise_time_s=0.1),
    "measured": MeasuredRoad(TABLE_DISTANCE_M, TABLE_HEIGHT_M, TABLE_SPEED_M_PER_S),
    "iso": IsoRoad("C", speed_m_per_s=12.5, seed=7),
    "iso_fade": IsoRoad("D", speed_m_per_s=20.0, seed=3, n_components=300, fade_in_s=0.5),
}
ROAD_IDS = list(ROADS)

# Finite-difference step (s). The central difference has error h² |z'''| / 6; the
# fastest road component here is 2.83 cycles/m at 20 m/s (356 rad/s), so with h = 1e-6 s
# the truncation error is below 1e-8 of the derivative scale, and round-off is ~1e-10.
FD_STEP_S = 1e-6
FD_RTOL = 1e-6


def _times_away_from_breakpoints(road, t_s):
    bp = np.asarray(road.breakpoints_s, dtype=float)
    if bp.size == 0:
        return t_s
    keep = np.min(np.abs(t_s[:, None] - bp[None, :]), axis=1) > 10 * FD_STEP_S
    return t_s[keep]


GRID_S = np.linspace(-0.5, 2.5, 601)


# ----------------------------------------------------------------- common interface


@pytest.mark.parametrize("name", ROAD_IDS)
def test_scalar_path_equals_vectorised_path(name):
    road = ROADS[name]
    t = np.concatenate([GRID_S, np.asarray(road.breakpoints_s, dtype=float)])
    z_vec, zd_vec = road.profile(t)
    scalar = [road(float(ti)) for ti in t]
    for value in scalar[0]:
        assert type(value) is float
    z_sc = np.array([s[0] for s in scalar])
    zd_sc = np.array([s[1] for s in scalar])
    z_scale = max(np.max(np.abs(z_vec)), 1e-3)
    zd_scale = max(np.max(np.abs(zd_vec)), 1e-3)
    np.testing.assert_allclose(z_sc, z_vec, rtol=0, atol=1e-13 * z_scale)
    np.testing.assert_allclose(zd_sc, zd_vec, rtol=0, atol=1e-13 * zd_scale)


@pytest.mark.parametrize("name", ROAD_IDS)
def test_derivative_matches_central_difference(name):
    road = ROADS[name]
    t = _times_away_from_breakpoints(road, GRID_S)
    _, zd = road.profile(t)
    z_plus, _ = road.profile(t + FD_STEP_S)
    z_minus, _ = road.profile(t - FD_STEP_S)
    fd = (z_plus - z_minus) / (2 * FD_STEP_S)
    scale = max(np.max(np.abs(zd)), 1e-3)
    np.testing.assert_allclose(zd, fd, rtol=0, atol=FD_RTOL * scale)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    name=st.sampled_from(["bump", "sine", "step", "measured", "iso_fade"]),
    t_s=st.floats(min_value=-1.0, max_value=3.0, allow_nan=False),
)
def test_derivative_matches_central_difference_at_random_times(name, t_s):
    road = ROADS[name]
    if road.breakpoints_s and min(abs(t_s - b) for b in road.breakpoints_s) < 10 * FD_STEP_S:
        return
    _, zd = road(t_s)
    z_plus, _ = road(t_s + FD_STEP_S)
    z_minus, _ = road(t_s - FD_STEP_S)
    scale = max(np.max(np.abs(road.profile(GRID_S)[1])), 1e-3)
    assert zd == pytest.approx((z_plus - z_minus) / (2 * FD_STEP_S), abs=FD_RTOL * scale)


@pytest.mark.parametrize("name", ROAD_IDS)
def test_profile_keeps_the_shape_of_its_input(name):
    road = ROADS[name]
    t = np.linspace(0.0, 2.0, 12).reshape(3, 4)
    z, zd = road.profile(t)
    assert z.shape == zd.shape == (3, 4)
    z0, zd0 = road.profile(np.float64(0.7))
    assert z0.shape == zd0.shape == ()
    assert float(z0) == pytest.approx(road(0.7)[0], abs=1e-15)


@pytest.mark.parametrize("name", ROAD_IDS)
def test_breakpoints_are_sorted_floats_and_road_is_frozen(name):
    road = ROADS[name]
    bp = road.breakpoints_s
    assert isinstance(bp, tuple)
    assert all(type(b) is float for b in bp)
    assert list(bp) == sorted(bp)
    field = dataclasses.fields(road)[0].name if dataclasses.fields(road) else "height_m"
    with pytest.raises((dataclasses.FrozenInstanceError, AttributeError)):
        setattr(road, field, 1.0)


@pytest.mark.parametrize("name", ROAD_IDS)
def test_describe_is_json_and_round_trips_through_the_config(name):
    road = ROADS[name]
    desc = road.describe()
    assert json.loads(json.dumps(desc)) == desc
    assert desc["type"] == type(road).type_name
    if isinstance(road, MeasuredRoad):
        return  # provenance record, not a [road] table
    rebuilt = road_from_config(desc)
    assert rebuilt == road
    np.testing.assert_array_equal(rebuilt.profile(GRID_S)[0], road.profile(GRID_S)[0])


# ------------------------------------------------------------------------------ flat


def test_flat_road_is_zero():
    z, zd = FlatRoad().profile(GRID_S)
    assert not np.any(z) and not np.any(zd)
    assert FlatRoad()(1.0) == (0.0, 0.0)
    assert FlatRoad().breakpoints_s == ()


# ------------------------------------------------------------------------------ bump


def test_bump_hand_values():
    road = ROADS["bump"]  # H 0.1 m, L 5 m, V 12.5 m/s: L/V = 0.4 s, ω = 2πV/L = 5π rad/s
    omega = 5 * math.pi
    assert road(0.6) == pytest.approx((0.05, 0.05 * omega), abs=1e-15)  # quarter way
    assert road(0.7) == pytest.approx((0.1, 0.0), abs=1e-15)  # peak H at the middle
    assert road(0.8) == pytest.approx((0.05, -0.05 * omega), abs=1e-15)
    z, zd = road(0.55)  # phase π/4
    assert z == pytest.approx(0.05 * (1 - math.sqrt(0.5)), rel=1e-14)
    assert zd == pytest.approx(0.05 * omega * math.sqrt(0.5), rel=1e-14)


def test_bump_is_zero_outside_and_breakpoints_bracket_it():
    road = ROADS["bump"]
    assert road.breakpoints_s == pytest.approx((0.5, 0.9), abs=1e-15)
    assert road.duration_s == pytest.approx(0.4)
    t = np.linspace(-1.0, 3.0, 4001)
    z, zd = road.profile(t)
    outside = (t < 0.5) | (t > 0.9)
    assert not np.any(z[outside]) and not np.any(zd[outside])
    assert np.all(z[~outside] >= 0.0)
    assert np.max(z) == pytest.approx(0.1, abs=1e-12)
    # z and ż are continuous at both ends (C1); z̈ jumps by H/2 ω², hence the breakpoints.
    for t_b in road.breakpoints_s:
        for eps in (1e-9, -1e-9):
            z_b, zd_b = road(t_b + eps)
            assert abs(z_b) < 1e-12 and abs(zd_b) < 1e-7


def test_paper_bump_defaults_eq_23():
    road = BumpRoad()
    assert (road.height_m, road.length_m, road.start_s) == (0.1, 5.0, 0.0)
    assert road.speed_m_per_s == pytest.approx(45 / 3.6, rel=1e-15)
    assert road.breakpoints_s == pytest.approx((0.0, 0.4))
    t = np.linspace(0.0, 0.4, 9)
    expected = 0.05 * (1 - np.cos(2 * np.pi * 12.5 / 5.0 * t))  # eq. (23), t0 = 0
    np.testing.assert_allclose(road.profile(t)[0], expected, rtol=0, atol=1e-15)


# ------------------------------------------------------------------------------ sine


def test_sine_default_is_eq_24():
    road = SineRoad()  # z_r = 0.2 sin(6π t)
    assert road(0.0) == pytest.approx((0.0, 1.2 * math.pi), abs=1e-14)
    assert road(1 / 12) == pytest.approx((0.2, 0.0), abs=1e-14)
    assert road(1 / 36) == pytest.approx((0.1, 1.2 * math.pi * math.sqrt(3) / 2), abs=1e-14)
    assert road(0.25) == pytest.approx((-0.2, 0.0), abs=1e-14)
    t = np.linspace(0.0, 2.0, 101)
    z, zd = road.profile(t)
    np.testing.assert_allclose(z, 0.2 * np.sin(6 * np.pi * t), rtol=0, atol=1e-15)
    np.testing.assert_allclose(zd, 1.2 * np.pi * np.cos(6 * np.pi * t), rtol=0, atol=1e-14)
    assert road.breakpoints_s == ()


def test_sine_phase():
    road = SineRoad(amplitude_m=0.1, frequency_hz=2.0, phase_rad=math.pi / 2)
    assert road(0.0) == pytest.approx((0.1, 0.0), abs=1e-15)
    assert road(0.125) == pytest.approx((0.0, -0.1 * 4 * math.pi), abs=1e-14)


# ------------------------------------------------------------------------------ step


def test_step_hand_values():
    road = ROADS["step"]  # H 0.05 m from t0 = 1 s over T = 0.5 s
    assert road(0.9) == (0.0, 0.0)
    assert road(1.0) == (0.0, 0.0)
    assert road(1.25) == pytest.approx((0.025, 0.05 * 1.875 / 0.5), rel=1e-14)  # s = 1/2
    # s = 1/4: S = 10/64 - 15/256 + 6/1024, S' = 30 (1/16)(9/16)
    s_val, ds = 10 / 64 - 15 / 256 + 6 / 1024, 30 * (1 / 16) * (9 / 16)
    assert road(1.125) == pytest.approx((0.05 * s_val, 0.05 * ds / 0.5), rel=1e-14)
    assert road(1.5) == (0.05, 0.0)
    assert road(7.0) == (0.05, 0.0)
    assert road.breakpoints_s == (1.0, 1.5)


@pytest.mark.parametrize("name", ["step", "step_down"])
def test_step_is_c2_at_its_ends(name):
    road = ROADS[name]
    h, rise = road.height_m, road.rise_time_s
    eps = 1e-6 * rise
    for t_b, level in ((road.start_s, 0.0), (road.start_s + rise, h)):
        (z_l, zd_l), (z_b, zd_b), (z_r, zd_r) = road(t_b - eps), road(t_b), road(t_b + eps)
        # Values: a quintic with zero first and second derivative at the end differs from
        # the end level by O(ε³); the first derivative by O(ε²); so z̈ -> 0 from both sides.
        for z_val in (z_l, z_b, z_r):
            assert abs(z_val - level) <= 20 * abs(h) * (eps / rise) ** 3 + 1e-16
        for zd_val in (zd_l, zd_b, zd_r):
            assert abs(zd_val) <= 60 * abs(h) / rise * (eps / rise) ** 2
        zdd_scale = abs(h) / rise**2
        assert abs(zd_r - zd_l) / (2 * eps) <= 1e-4 * zdd_scale


@pytest.mark.parametrize("name", ["step", "step_down"])
def test_step_is_monotone(name):
    road = ROADS[name]
    t = np.linspace(road.start_s - 0.1, road.start_s + road.rise_time_s + 0.1, 2001)
    z, zd = road.profile(t)
    sign = math.copysign(1.0, road.height_m)
    assert np.all(sign * np.diff(z) >= 0.0)
    assert np.all(sign * zd >= 0.0)
    assert z[0] == 0.0 and z[-1] == road.height_m


def test_step_with_zero_rise_time_is_a_true_step():
    road = SmoothStepRoad(height_m=0.02, start_s=0.3, rise_time_s=0.0)
    assert road.breakpoints_s == (0.3,)
    assert road(0.29) == (0.0, 0.0)
    assert road(0.3) == (0.02, 0.0)
    z, zd = road.profile(np.array([0.29, 0.3, 0.31]))
    np.testing.assert_array_equal(z, [0.0, 0.02, 0.02])
    np.testing.assert_array_equal(zd, 0.0)


# -------------------------------------------------------------------------- measured


def _write_csv(path, rows, header="distance_m,height_m"):
    lines = [header] if header is not None else []
    lines += [",".join(str(v) for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_csv_interpolates_the_points_and_holds_the_ends(tmp_path):
    rows = list(zip(TABLE_DISTANCE_M.tolist(), TABLE_HEIGHT_M.tolist(), strict=True))
    road = MeasuredRoad.from_csv(_write_csv(tmp_path / "p.csv", rows), speed_m_per_s=10.0)
    assert road.source == str(tmp_path / "p.csv")
    t_knots = TABLE_DISTANCE_M / 10.0
    np.testing.assert_allclose(road.profile(t_knots)[0], TABLE_HEIGHT_M, rtol=0, atol=1e-15)
    for t_i, h_i in zip(t_knots, TABLE_HEIGHT_M, strict=True):
        assert road(float(t_i))[0] == pytest.approx(h_i, abs=1e-15)
    # the default "pchip": every knot is a breakpoint (z̈_r jumps there)
    np.testing.assert_allclose(road.breakpoints_s, t_knots, rtol=1e-15)
    assert road.breakpoints_s[0] == 0.0 and road.breakpoints_s[-1] == 2.0
    z, zd = road.profile(np.array([-5.0, -0.1, 2.1, 100.0]))
    np.testing.assert_array_equal(z, [0.0, 0.0, 0.01, 0.01])
    np.testing.assert_array_equal(zd, 0.0)
    assert road(-1.0) == (0.0, 0.0) and road(3.0) == (0.01, 0.0)


def test_measured_road_is_the_clamped_spline_in_distance_when_asked():
    road = MeasuredRoad(TABLE_DISTANCE_M, TABLE_HEIGHT_M, TABLE_SPEED_M_PER_S,
                        interpolation="spline")  # fmt: skip
    assert road.breakpoints_s == (0.0, 2.0)
    reference = CubicSpline(TABLE_DISTANCE_M, TABLE_HEIGHT_M, bc_type="clamped")
    t = np.linspace(0.001, 1.999, 777)
    z, zd = road.profile(t)
    x = TABLE_SPEED_M_PER_S * t
    np.testing.assert_allclose(z, reference(x), rtol=0, atol=1e-15)
    np.testing.assert_allclose(zd, TABLE_SPEED_M_PER_S * reference(x, 1), rtol=0, atol=1e-13)
    # Clamped ends: ż -> 0 continuously at the table ends, so z_r is C1 across them.
    for t_b in road.breakpoints_s:
        assert abs(road(t_b - 1e-9)[1]) < 1e-6 and abs(road(t_b + 1e-9)[1]) < 1e-6


def test_measured_road_starts_where_the_table_starts():
    road = MeasuredRoad([5.0, 6.0, 7.0, 8.0], [0.1, 0.2, 0.0, 0.3], speed_m_per_s=2.0)
    assert road.breakpoints_s == (2.5, 3.0, 3.5, 4.0)
    assert road(3.0) == pytest.approx((0.2, road(3.0)[1]))
    assert road(0.0) == (0.1, 0.0)


def test_csv_without_header_with_comments_and_blank_lines(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("# measured 2024\n0, 0.0\n\n1, 0.1\n2,0.0\n3 ,0.2\n", encoding="utf-8")
    road = MeasuredRoad.from_csv(path, speed_m_per_s=1.0)
    np.testing.assert_array_equal(road.distance_m, [0, 1, 2, 3])
    np.testing.assert_array_equal(road.height_m, [0.0, 0.1, 0.0, 0.2])
    assert road(1.0)[0] == 0.1


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (None, "not found"),
        ("distance_m,height_m\n0,0\n1,0\n2,0\n", "at least 4 data rows, got 3"),
        ("distance_m,height_m\n0,0\n1,0\n1,0.1\n2,0\n3,0\n", "line 4: distance must be strictly"),
        ("distance_m,height_m\n0,0\n2,0\n1,0.1\n3,0\n", "line 4: distance must be strictly"),
        ("distance_m,height_m\n0,0\n1,nan\n2,0\n3,0\n", "line 3: column 2 (height_m) is nan"),
        ("distance_m,height_m\n0,0\n1,0,5\n2,0\n3,0\n", "line 3: expected 2 comma-separated"),
        ("distance_m,height_m\n0,0\n1\n2,0\n3,0\n", "line 3: expected 2 comma-separated"),
        ("distance_m,height_m\n0,0\n1,abc\n2,0\n3,0\n", "line 3: not a number"),
        ("distance_m;height_m\n0;0\n1;0\n2;0\n3;0\n", "line 2: not a number"),
    ],
)
def test_csv_errors_name_the_file_and_the_problem(tmp_path, content, problem):
    path = tmp_path / "profile.csv"
    if content is not None:
        path.write_text(content, encoding="utf-8")
    with pytest.raises(InputError, match=r"profile\.csv") as info:
        MeasuredRoad.from_csv(path, speed_m_per_s=10.0)
    assert problem in str(info.value)


def test_csv_bad_speed_is_named(tmp_path):
    path = _write_csv(tmp_path / "p.csv", [(0, 0), (1, 0), (2, 0), (3, 0)])
    with pytest.raises(ValueError, match=r"p\.csv.*speed_m_per_s"):
        MeasuredRoad.from_csv(path, speed_m_per_s=0.0)


@pytest.mark.parametrize(
    ("distance", "height", "speed", "field"),
    [
        ([0, 1, 2], [0, 0, 0], 1.0, "at least 4"),
        ([0, 1, 2, 3], [0, 0, 0], 1.0, "same length"),
        ([0, 1, 1, 3], [0, 0, 0, 0], 1.0, "distance_m must be strictly increasing"),
        ([0, 1, np.nan, 3], [0, 0, 0, 0], 1.0, "distance_m[2] is not finite"),
        ([0, 1, 2, 3], [0, np.inf, 0, 0], 1.0, "height_m[1] is not finite"),
        ([0, 1, 2, 3], [0, 0, 0, 0], -1.0, "speed_m_per_s"),
        ([0, 1, 2, 3], [0, 0, 0, 0], np.nan, "speed_m_per_s"),
        ([[0, 1, 2, 3]], [[0, 0, 0, 0]], 1.0, "1-D"),
    ],
)
def test_measured_road_rejects_bad_tables(distance, height, speed, field):
    with pytest.raises(ValueError, match="MeasuredRoad") as info:
        MeasuredRoad(distance, height, speed)
    assert field in str(info.value)


def test_measured_road_arrays_are_read_only_copies_and_hash_tracks_the_table():
    distance = np.arange(5.0)
    height = np.zeros(5)
    road = MeasuredRoad(distance, height, 1.0)
    height[2] = 1.0  # the caller's array is copied
    assert road.height_m[2] == 0.0
    with pytest.raises(ValueError):
        road.height_m[2] = 1.0
    other = MeasuredRoad(distance, height, 1.0)
    assert road.describe()["table_sha256"] != other.describe()["table_sha256"]
    assert road.describe()["n_points"] == 5


# ------------------------------------------------------------------------------ ISO


def test_iso_same_seed_same_road_different_seed_different_road():
    t = np.linspace(0.0, 5.0, 501)
    a = IsoRoad("C", 12.5, seed=11, n_components=200)
    b = IsoRoad("C", 12.5, seed=11, n_components=200)
    c = IsoRoad("C", 12.5, seed=12, n_components=200)
    assert a == b and a != c
    np.testing.assert_array_equal(a.profile(t)[0], b.profile(t)[0])
    assert np.max(np.abs(a.profile(t)[0] - c.profile(t)[0])) > 0.1 * a.rms_height_m()


@pytest.mark.parametrize("n_components", [1, 3])
def test_iso_hand_values(n_components):
    # The sum written out for a few components, from the documented recipe.
    road_class, speed, seed, n_min, n_max = "B", 15.0, 5, 0.05, 1.05
    road = IsoRoad(road_class, speed, seed, n_min, n_max, n_components=n_components)
    dn = (n_max - n_min) / n_components
    n_i = [n_min + (i + 0.5) * dn for i in range(n_components)]
    amp = [math.sqrt(2 * 64e-6 * (n / 0.1) ** -2 * dn) for n in n_i]
    phase = np.random.default_rng(seed).uniform(0.0, 2 * math.pi, n_components).tolist()
    for t in (0.0, 0.37, 2.0):
        z = sum(
            a * math.cos(2 * math.pi * n * speed * t + p)
            for a, n, p in zip(amp, n_i, phase, strict=True)
        )
        zd = sum(
            -a * 2 * math.pi * n * speed * math.sin(2 * math.pi * n * speed * t + p)
            for a, n, p in zip(amp, n_i, phase, strict=True)
        )
        assert road(t) == pytest.approx((z, zd), rel=1e-12, abs=1e-18)
    assert road.rms_height_m() == pytest.approx(math.sqrt(sum(a * a / 2 for a in amp)), rel=1e-14)


def test_iso_components_follow_the_psd():
    road = ROADS["iso"]
    n = road.spatial_frequencies_cycles_per_m
    dn = (2.83 - 0.011) / 1000
    assert n.shape == (1000,)
    np.testing.assert_allclose(np.diff(n), dn, rtol=1e-9)
    assert n[0] == pytest.approx(0.011 + dn / 2) and n[-1] == pytest.approx(2.83 - dn / 2)
    psd = iso8608_displacement_psd_m3("C", n)
    np.testing.assert_allclose(road.amplitudes_m**2 / (2 * dn), psd, rtol=1e-12)
    assert iso8608_displacement_psd_m3("C", 0.1) == pytest.approx(256e-6)
    assert np.all((road.phases_rad >= 0) & (road.phases_rad < 2 * np.pi))


@pytest.mark.parametrize("road_class", list("ABCDEFGH"))
def test_iso_synthesised_rms_matches_the_analytic_band_rms(road_class):
    road = IsoRoad(road_class, 12.5, seed=0)
    analytic = iso8608_band_rms_m(road_class)
    # Midpoint rule on n⁻² underestimates the variance by ≈ Δn² / (12 n_min²).
    dn = (2.83 - 0.011) / 1000
    expected_ratio = math.sqrt(1 - dn**2 / (12 * 0.011**2))
    assert road.rms_height_m() < analytic
    assert road.rms_height_m() / analytic == pytest.approx(expected_ratio, abs=5e-4)
    assert road.rms_height_m() == pytest.approx(analytic, rel=0.005)


def test_iso_band_rms_closed_form_matches_numerical_integral():
    for road_class in "ACH":
        for n_min, n_max in ((0.011, 2.83), (0.05, 0.5)):
            integral, _ = quad(
                lambda n, rc=road_class: float(iso8608_displacement_psd_m3(rc, n)),
                n_min,
                n_max,
                epsabs=0,
                epsrel=1e-12,
                limit=200,
            )
            assert iso8608_band_rms_m(road_class, n_min, n_max) == pytest.approx(
                math.sqrt(integral), rel=1e-10
            )
    # Class C on the default band, by hand: sqrt(256e-6 · 0.01 · (1/0.011 - 1/2.83)).
    assert iso8608_band_rms_m("C") == pytest.approx(
        math.sqrt(256e-6 * 0.1**2 * (1 / 0.011 - 1 / 2.83)), rel=1e-14
    )
    assert iso8608_band_rms_m("C") == pytest.approx(0.01522572, rel=1e-6)


@pytest.mark.parametrize(("lower", "upper"), list(zip("ABCDEFG", "BCDEFGH", strict=True)))
def test_each_iso_class_doubles_the_rms(lower, upper):
    assert iso8608_band_rms_m(upper) / iso8608_band_rms_m(lower) == pytest.approx(2.0, rel=1e-14)
    a = IsoRoad(lower, 10.0, seed=1, n_components=100)
    b = IsoRoad(upper, 10.0, seed=1, n_components=100)
    assert b.rms_height_m() / a.rms_height_m() == pytest.approx(2.0, rel=1e-14)


def test_iso_time_average_matches_the_rms():
    # Statistical check with a fixed seed: 10 km of road (the lowest beat between
    # neighbouring components, Δn = 0.014 cycle/m, repeats 140 times in the window).
    speed = 20.0
    road = IsoRoad("D", speed, seed=2024, n_components=200)
    t = np.arange(0.0, 500.0, 0.01)
    z, zd = road.profile(t)
    rms2 = road.rms_height_m() ** 2
    assert np.mean(z**2) == pytest.approx(rms2, rel=0.03)
    assert abs(np.mean(z)) < 0.05 * road.rms_height_m()
    omega = 2 * np.pi * road.spatial_frequencies_cycles_per_m * speed
    assert np.mean(zd**2) == pytest.approx(np.sum((road.amplitudes_m * omega) ** 2) / 2, rel=0.03)


def test_iso_fade_in():
    faded = ROADS["iso_fade"]
    plain = dataclasses.replace(faded, fade_in_s=0.0)
    assert faded.breakpoints_s == (0.0, 0.5) and plain.breakpoints_s == ()
    t_before = np.linspace(-1.0, 0.0, 11)
    z, zd = faded.profile(t_before)
    assert not np.any(z) and not np.any(zd)
    t_after = np.linspace(0.5, 3.0, 51)
    np.testing.assert_array_equal(faded.profile(t_after)[0], plain.profile(t_after)[0])
    np.testing.assert_array_equal(faded.profile(t_after)[1], plain.profile(t_after)[1])
    # Halfway through the fade the smootherstep weight is 1/2 and its slope 1.875 / T_f.
    z_p, zd_p = plain(0.25)
    assert faded(0.25) == pytest.approx((0.5 * z_p, 1.875 / 0.5 * z_p + 0.5 * zd_p), rel=1e-12)
    # z and ż are continuous at both ends of the fade: over 2ε they change by about
    # 2ε ż and 2ε z̈ (z̈ bounded by Σ A_i ω_i²).
    eps = 1e-9
    omega = 2 * np.pi * faded.spatial_frequencies_cycles_per_m * faded.speed_m_per_s
    zd_bound = np.sum(faded.amplitudes_m * omega)
    zdd_bound = np.sum(faded.amplitudes_m * omega**2) * 10  # fade terms add w'z, w''z
    for t_b in faded.breakpoints_s:
        z_l, zd_l = faded(t_b - eps)
        z_r, zd_r = faded(t_b + eps)
        assert abs(z_r - z_l) <= 2 * eps * zd_bound
        assert abs(zd_r - zd_l) <= 2 * eps * zdd_bound


# ------------------------------------------------------------------- constructor checks


@pytest.mark.parametrize(
    ("factory", "field"),
    [
        (lambda: BumpRoad(length_m=0.0), "length_m"),
        (lambda: BumpRoad(length_m=-5.0), "length_m"),
        (lambda: BumpRoad(speed_m_per_s=0.0), "speed_m_per_s"),
        (lambda: BumpRoad(speed_m_per_s=-1.0), "speed_m_per_s"),
        (lambda: BumpRoad(height_m=-0.1), "height_m"),
        (lambda: BumpRoad(height_m=math.nan), "height_m"),
        (lambda: BumpRoad(start_s=math.inf), "start_s"),
        (lambda: BumpRoad(height_m="0.1"), "height_m"),
        (lambda: SineRoad(amplitude_m=math.nan), "amplitude_m"),
        (lambda: SineRoad(frequency_hz=0.0), "frequency_hz"),
        (lambda: SineRoad(phase_rad=math.nan), "phase_rad"),
        (lambda: SmoothStepRoad(0.1, 0.0, -0.1), "rise_time_s"),
        (lambda: SmoothStepRoad(math.nan, 0.0, 0.1), "height_m"),
        (lambda: SmoothStepRoad(0.1, math.nan, 0.1), "start_s"),
        (lambda: IsoRoad("I", 10.0, 0), "road_class"),
        (lambda: IsoRoad("c", 10.0, 0), "road_class"),
        (lambda: IsoRoad("C", 0.0, 0), "speed_m_per_s"),
        (lambda: IsoRoad("C", math.nan, 0), "speed_m_per_s"),
        (lambda: IsoRoad("C", 10.0, -1), "seed"),
        (lambda: IsoRoad("C", 10.0, 1.5), "seed"),
        (lambda: IsoRoad("C", 10.0, True), "seed"),
        (
            lambda: IsoRoad("C", 10.0, 0, n_min_cycles_per_m=2.0, n_max_cycles_per_m=1.0),
            "n_min_cycles_per_m",
        ),
        (lambda: IsoRoad("C", 10.0, 0, n_min_cycles_per_m=0.0), "n_min_cycles_per_m"),
        (lambda: IsoRoad("C", 10.0, 0, n_max_cycles_per_m=math.nan), "n_max_cycles_per_m"),
        (lambda: IsoRoad("C", 10.0, 0, n_components=0), "n_components"),
        (lambda: IsoRoad("C", 10.0, 0, n_components=10.0), "n_components"),
        (lambda: IsoRoad("C", 10.0, 0, fade_in_s=-1.0), "fade_in_s"),
        (lambda: iso8608_band_rms_m("Z"), "road_class"),
        (lambda: iso8608_band_rms_m("C", 1.0, 1.0), "n_min_cycles_per_m"),
    ],
)
def test_constructors_reject_non_physical_inputs_naming_the_field(factory, field):
    with pytest.raises(ValueError, match=field):
        factory()


# ------------------------------------------------------------------------ from config


def test_config_builds_every_type(tmp_path):
    _write_csv(tmp_path / "p.csv", [(0, 0), (1, 0.1), (2, 0), (3, 0.05)])
    assert road_from_config({"type": "flat"}) == FlatRoad()
    assert road_from_config(
        {"type": "bump", "height_m": 0.1, "length_m": 5.0, "speed_km_per_h": 45}
    ) == BumpRoad(0.1, 5.0, 12.5)
    assert road_from_config({"type": "bump"}) == BumpRoad()
    assert road_from_config({"type": "sine", "amplitude_m": 0.2, "frequency_hz": 3}) == SineRoad()
    assert road_from_config(
        {"type": "step", "height_m": 0.05, "start_s": 1, "rise_time_s": 0.5}
    ) == SmoothStepRoad(0.05, 1.0, 0.5)
    iso = road_from_config(
        {"type": "iso8608", "road_class": "C", "speed_km_per_h": 72, "seed": 3, "n_components": 50}
    )
    assert iso == IsoRoad("C", 20.0, 3, n_components=50)
    measured = road_from_config(
        {"type": "csv", "path": "p.csv", "speed_m_per_s": 2.0}, base_dir=tmp_path
    )
    assert isinstance(measured, MeasuredRoad)
    assert measured.source == str(tmp_path / "p.csv")
    assert measured.breakpoints_s == (0.0, 0.5, 1.0, 1.5)
    assert measured(0.5)[0] == pytest.approx(0.1, abs=1e-15)


def test_config_csv_paths(tmp_path):
    (tmp_path / "sub").mkdir()
    _write_csv(tmp_path / "sub" / "p.csv", [(0, 0), (1, 0.1), (2, 0), (3, 0.05)])
    # relative, no base_dir: against the working directory (tmp_path, see conftest.py)
    road = road_from_config({"type": "csv", "path": "sub/p.csv", "speed_m_per_s": 1.0})
    assert road(1.0)[0] == pytest.approx(0.1, abs=1e-15)
    # absolute: base_dir is ignored
    absolute = str(tmp_path / "sub" / "p.csv")
    road = road_from_config(
        {"type": "csv", "path": absolute, "speed_m_per_s": 1.0}, base_dir="/nonexistent"
    )
    assert road.source == absolute
    with pytest.raises(ValueError, match=r"road: road profile file not found: .*missing\.csv"):
        road_from_config({"type": "csv", "path": "missing.csv", "speed_m_per_s": 1.0}, tmp_path)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"type": "bump", "hieght_m": 0.1}, "unknown key 'hieght_m' for type 'bump' (allowed:"),
        ({"type": "flat", "height_m": 0.1}, "unknown key 'height_m' for type 'flat'"),
        (
            {"type": "bump", "speed_m_per_s": 10, "speed_km_per_h": 36},
            "only one of 'speed_m_per_s' and 'speed_km_per_h'",
        ),
        ({"type": "bumpy"}, "unknown type 'bumpy'"),
        ({"type": 3}, "unknown type 3"),
        ({"height_m": 0.1}, "missing key 'type'"),
        ({"type": "step", "height_m": 0.1, "start_s": 0}, "missing key 'rise_time_s'"),
        ({"type": "iso8608", "road_class": "C", "speed_m_per_s": 10}, "missing key 'seed'"),
        ({"type": "csv", "path": "p.csv"}, "missing key 'speed_m_per_s' or 'speed_km_per_h'"),
        ({"type": "bump", "height_m": math.nan}, "key 'height_m' for type 'bump' must be finite"),
        ({"type": "bump", "height_m": "0.1"}, "key 'height_m' for type 'bump' must be a number"),
        ({"type": "bump", "height_m": True}, "key 'height_m' for type 'bump' must be a number"),
        ({"type": "sine", "frequency_hz": math.inf}, "key 'frequency_hz'"),
        (
            {"type": "bump", "speed_km_per_h": -45},
            "key 'speed_km_per_h' for type 'bump' must be > 0",
        ),
        ({"type": "bump", "length_m": -5}, "length_m must be > 0"),
        (
            {"type": "iso8608", "road_class": "C", "speed_m_per_s": 10, "seed": 1.0},
            "key 'seed' for type 'iso8608' must be an integer",
        ),
        (
            {"type": "iso8608", "road_class": "X", "speed_m_per_s": 10, "seed": 1},
            "road_class must be one of",
        ),
        (
            {"type": "csv", "path": 5, "speed_m_per_s": 1},
            "key 'path' for type 'csv' must be a string",
        ),
    ],
)
def test_config_errors_name_the_key(table, message):
    # InputError (a ValueError) is what the command line turns into exit status 2.
    with pytest.raises(InputError, match=r"^road: ") as info:
        road_from_config(table)
    assert message in str(info.value)


def test_module_docstring_lists_every_config_type_and_key():
    doc = road_config.__doc__
    for road_type, (_, kinds, _) in road_config._CONFIG_KEYS.items():
        assert f'type = "{road_type}"' in doc
        for key in kinds:
            if key != "speed_m_per_s":
                assert f"``{key}``" in doc
    assert "speed_km_per_h" in doc
