"""The ISO 8608 road's table: its derived error bound against the exact sum, its rate as
the exact derivative of its height, one road code for single runs and batches, and
single runs on ISO and measured (CSV) roads through compiled rows (no Python road)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import qcar_mj.sim.simulate as simulate_module
from qcar_mj.controllers.registry import make_controller
from qcar_mj.errors import InputError
from qcar_mj.experiment import build_controller
from qcar_mj.inputs.delay import NoDelay
from qcar_mj.inputs.iso8608 import (
    ISO_TABLE_MAX_SPACING_M,
    ISO_TABLE_TOLERANCE_M,
    IsoRoad,
    iso_fourth_derivative_bound,
    iso_table_error_bound,
    iso_table_spacing_m,
)
from qcar_mj.inputs.measured import MeasuredRoad
from qcar_mj.inputs.road_kernel import (
    KIND_CSV,
    KIND_ISO_TABLE,
    KIND_PYTHON,
    evaluate_times,
    road_rows,
    run_span_s,
)
from qcar_mj.inputs.tracks import ShiftedRoad, corner_roads
from qcar_mj.scenarios import load_scenario
from qcar_mj.sim.batch import BatchRun, run_batch
from qcar_mj.sim.settings import SimSettings
from qcar_mj.sim.simulate import simulate
from qcar_mj.vehicle.model import load_vehicle
from qcar_mj.vehicle.plant import Plant

#: The error the ISO table must keep to (m), the issue's requirement.
REQUIRED_M = 1e-10
#: Rounding allowed on top of the interpolation bound (m): the FFT, the carrier and the
#: interpolation's arithmetic on heights of a few cm (measured ≈ 1e-14 m).
ROUNDING_M = 1e-13
#: The time span of the bound checks (s): a 10 s run at 1 kHz control.
SPAN_S = run_span_s(10.0, 1e-3)

ROADS = {
    "C, 72 km/h": IsoRoad("C", 20.0, seed=1),
    "H, 72 km/h": IsoRoad("H", 20.0, seed=5),
    "C, 30 m/s, fade-in 0.5 s": IsoRoad("C", 30.0, seed=2, fade_in_s=0.5),
    "E, wide band, 300 components": IsoRoad("E", 12.5, seed=3, n_min_cycles_per_m=0.05,
                                            n_max_cycles_per_m=6.0, n_components=300),
}  # fmt: skip


def _table(road, span=SPAN_S):
    roads = road_rows([road], span)
    assert roads.table.ints[0, 0] == KIND_ISO_TABLE
    return roads.table


def _eval(table, t):
    t = np.ascontiguousarray(t, dtype=float)
    z, zd = np.empty_like(t), np.empty_like(t)
    evaluate_times(t, 0, table, z, zd)
    return z, zd


def _probe_times(road, table, n=20_000, seed=0):
    """Random times over the span, its two ends, the nodes and the midpoints of nodes."""
    lo, hi = SPAN_S
    v, dx = road.speed_m_per_s, table.floats[0, 4]
    rng = np.random.default_rng(seed)
    k = rng.integers(int(np.ceil(lo * v / dx)), int(hi * v / dx), 2000)
    return np.concatenate([rng.uniform(lo, hi, n), [lo, hi, 0.0, 10.0],
                           k * dx / v, (k + 0.5) * dx / v])  # fmt: skip


@pytest.mark.parametrize("name", list(ROADS))
def test_table_within_its_derived_bound_of_the_exact_sum(name):
    road = ROADS[name]
    table = _table(road)
    dx = float(table.floats[0, 4])
    assert dx <= iso_table_spacing_m(road) <= ISO_TABLE_MAX_SPACING_M
    height_bound, slope_bound = iso_table_error_bound(road, dx)
    assert height_bound <= ISO_TABLE_TOLERANCE_M < REQUIRED_M
    t = _probe_times(road, table)
    z, zd = _eval(table, t)
    z_exact, zd_exact = road.profile(t)
    error, rate_error = np.abs(z - z_exact).max(), np.abs(zd - zd_exact).max()
    assert error <= height_bound + ROUNDING_M
    assert error <= REQUIRED_M
    # the bound is not vacuous: the measured error is within two decades of it
    assert error >= height_bound / 100.0
    # ż_r = W V p' + W' p: within V × the slope bound, plus the fade-in's W' (<= 1.875 / T_f)
    # times the height bound
    fade_term = 1.875 / road.fade_in_s * height_bound if road.fade_in_s else 0.0
    assert rate_error <= road.speed_m_per_s * slope_bound + fade_term + 1e-12


def test_fourth_derivative_bound_bounds_the_sum():
    """M4 = Σ A (2πn)⁴ bounds the sum's fourth derivative (it is its value where all the
    cosines are 1); checked against finite differences of the exact sum."""
    road = IsoRoad("C", 1.0, seed=1, n_components=200)  # at 1 m/s, t is the distance x
    x, h = np.linspace(0.0, 50.0, 2001), 1e-2
    stencil = [road.profile(x + k * h)[0] for k in (-2, -1, 0, 1, 2)]
    fourth = (stencil[0] - 4 * stencil[1] + 6 * stencil[2] - 4 * stencil[3] + stencil[4]) / h**4
    m4 = iso_fourth_derivative_bound(road)
    assert np.abs(fourth).max() <= m4
    assert np.abs(fourth).max() >= m4 / 20.0


@pytest.mark.parametrize("name", list(ROADS))
def test_rate_is_the_exact_derivative_of_the_tables_height(name):
    """ż_r integrates to z_r: on sub-intervals of node intervals (the interpolant and the
    fade-in are polynomials there, of degree <= 8 in t) 5-point Gauss-Legendre of ż_r
    gives z_r(b) - z_r(a) to rounding: that of the distance V t (m, up to 8 ulp of the
    run's 10 s) times the slope, the only rounding above that of the heights."""
    road = ROADS[name]
    table = _table(road)
    v, dx = road.speed_m_per_s, float(table.floats[0, 4])
    rng = np.random.default_rng(1)
    k = rng.integers(0, int(9.9 * v / dx), 500)
    a, b = (k + 0.05) * dx / v, (k + 0.95) * dx / v
    nodes, weights = np.polynomial.legendre.leggauss(5)
    mid, half = (a + b) / 2, (b - a) / 2
    _, zd = _eval(table, (mid[:, None] + half[:, None] * nodes[None, :]).ravel())
    integral = half * (zd.reshape(-1, 5) @ weights)
    za, _ = _eval(table, a)
    zb, _ = _eval(table, b)
    rounding = 8 * np.finfo(float).eps * v * 10.0 * np.abs(zd).max() / v
    assert np.abs((zb - za) - integral).max() <= rounding + 1e-15


def test_outside_the_span_the_table_is_nan_not_an_extrapolation():
    road = ROADS["C, 72 km/h"]
    table = _table(road, (0.0, 1.0))
    z, zd = _eval(table, np.array([-1.0, 0.5, 2.0]))
    assert np.isnan(z[[0, 2]]).all() and np.isnan(zd[[0, 2]]).all()
    assert np.isfinite(z[1]) and np.isfinite(zd[1])


def test_two_tables_of_one_road_agree_bit_for_bit():
    """A node's values and the interval of a time depend on the road only, not on the span
    or the other rows, so a single run's table and a batch's give the same bits."""
    road = ROADS["C, 30 m/s, fade-in 0.5 s"]
    single = road_rows([road], run_span_s(10.0, 1e-3)).table
    batch = road_rows([IsoRoad("B", 10.0, seed=9), road], (-3.0, 25.0)).table
    t = np.random.default_rng(2).uniform(*run_span_s(10.0, 1e-3), 20_000)
    z1, zd1 = _eval(single, t)
    z2, zd2 = np.empty_like(t), np.empty_like(t)
    evaluate_times(t, 1, batch, z2, zd2)
    assert np.array_equal(z1, z2) and np.array_equal(zd1, zd2)


def test_a_too_large_table_falls_back_to_the_exact_sum_and_the_batch_refuses_it():
    road = ROADS["C, 72 km/h"]
    assert road.table_row((0.0, 1e4)).kind == KIND_PYTHON  # 200 km on a 1.4 mm grid
    assert road.table_row((0.0, 10.0)).kind == KIND_ISO_TABLE
    scenario = load_scenario("paper-2")
    plant = scenario.plant().params
    run = BatchRun(plant, corner_roads(road, plant.corners), scenario.delays,
                   build_controller(scenario, "passive"),
                   dataclasses.replace(scenario.settings, duration_s=1e4,
                                       max_samples=10_000_001),
                   scenario.disturbance, scenario.metrics_window_s)  # fmt: skip
    with pytest.raises(InputError, match="ISO 8608 road's table"):
        run_batch(scenario.model, [run])


SHORT = SimSettings(duration_s=0.5, control_rate_hz=1000.0, timestep_s=1e-3)


def _measured():
    x = 0.05 * np.arange(401)
    heights, _ = IsoRoad("C", 1.0, seed=1).profile(x)
    return MeasuredRoad(x, heights, 20.0)


@pytest.mark.parametrize(("road", "kind"), [
    (IsoRoad("C", 20.0, seed=1), KIND_ISO_TABLE),
    (_measured(), KIND_CSV),
])  # fmt: skip
def test_single_runs_on_iso_and_csv_roads_use_compiled_rows(monkeypatch, road, kind):
    built = []

    def spy(*args, **kwargs):
        built.append(road_rows(*args, **kwargs))
        return built[-1]

    def no_python(self, t_s):
        raise AssertionError("the run called the road's Python __call__")

    monkeypatch.setattr(simulate_module, "road_rows", spy)
    monkeypatch.setattr(type(road), "__call__", no_python)
    vehicle = load_vehicle("quarter_car")
    trajectory = simulate(vehicle, road, make_controller("lqr", vehicle.params, NoDelay()),
                          settings=SHORT)  # fmt: skip
    (roads,) = built
    assert not roads.has_python
    assert list(roads.table.ints[:, 0]) == [kind]
    # the recorded road is the table's, bit for bit
    z, zd = _eval(roads.table, trajectory.t)
    assert np.array_equal(trajectory.zr[:, 0], z) and np.array_equal(trajectory.zr_dot[:, 0], zd)


def test_full_car_on_iso_tracks_uses_tables_for_every_corner(monkeypatch):
    built = []

    def spy(*args, **kwargs):
        built.append(road_rows(*args, **kwargs))
        return built[-1]

    monkeypatch.setattr(simulate_module, "road_rows", spy)
    scenario = load_scenario("full-iso-c")
    roads = scenario.corner_roads()
    assert any(isinstance(r, ShiftedRoad) for r in roads.roads)
    vehicle = load_vehicle("full_car")
    simulate(vehicle, roads, make_controller("passive", vehicle.params, NoDelay()), settings=SHORT)
    (table,) = built
    assert not table.has_python
    assert set(table.table.ints[:, 0].tolist()) == {KIND_ISO_TABLE}


def test_a_plant_outside_a_run_tabulates_an_iso_road_over_its_span():
    road = ROADS["C, 72 km/h"]
    plant = Plant.for_vehicle(load_vehicle("quarter_car"), road, span_s=(0.0, 2.0))
    z, _ = _eval(plant.roads, np.array([1.5, 3.0]))
    assert abs(z[0] - road(1.5)[0]) <= REQUIRED_M and np.isnan(z[1])
