"""Tests of qcar_mj.recording: recordings read back with `rerun.chunk.RrdReader`.

Every time series must equal the trajectory (× its unit factor) exactly (Scalars are
stored as float64), the 3D scene must be drawn from the trajectory, each layout must
store the views it promises, a streamed run must equal the same run recorded after the
fact, and a run stopped part-way (exception, divergence, Ctrl-C, a killed process) must
leave a file that ``rerun rrd verify`` accepts, holding the data up to the stop.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader
from rrd_contents import (
    all_queries,
    chunks,
    document,
    labelled_ticks,
    read_blueprint,
    read_columns,
    rerun_verify,
    scalars,
    series_names,
    status,
    status_entries,
    status_run_names,
)

from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.analysis.verdict import (
    DIVERGED,
    GROWING,
    KEPT_STABILITY,
    UNBOUNDED,
    VERDICTS,
    Verdict,
)
from qcar_mj.controllers import PassiveController
from qcar_mj.errors import InputError, ViewerError
from qcar_mj.inputs.roads import BumpRoad, FlatRoad
from qcar_mj.inputs.tracks import Tracks, corner_roads
from qcar_mj.recording import layout as lay
from qcar_mj.recording import ranges, sinks, viewer
from qcar_mj.recording import run_stream as rs
from qcar_mj.recording import scene as sc
from qcar_mj.recording.content import format_value, metrics_markdown, window_phrase
from qcar_mj.recording.layout import sim_time_ns
from qcar_mj.recording.scene import SceneGeometry
from qcar_mj.recording.stream import Recording, record_run
from qcar_mj.reference.differences import validation_differences
from qcar_mj.sim.settings import SimSettings
from qcar_mj.sim.simulate import DivergenceError, SimulationError, SimulationInterrupted, simulate
from qcar_mj.vehicle.model import load_vehicle

#: Short runs keep the suite fast: 0.5 s at 250 Hz is 126 samples.
SETTINGS = SimSettings(duration_s=0.5, control_rate_hz=250.0)
ROAD = BumpRoad(height_m=0.05, length_m=2.0, speed_m_per_s=10.0, start_s=0.05)
#: Samples per streamed block: several blocks per run, the last one shorter.
BLOCK = 17
#: The controller below fails at this time (s).
FAIL_AT_S = 0.2
#: What each per-corner series records, from a trajectory (SI, before the unit factor).
SERIES_SOURCES = {
    lay.SUSPENSION: lambda b: b.zs - b.zu,
    lay.TYRE: lambda b: b.zu - b.zr,
    lay.ACCELERATION: lambda b: b.zs_ddot,
    lay.FORCE_APPLIED: lambda b: b.u_applied,
    lay.FORCE_COMMAND: lambda b: b.u,
    lay.FORCE_LIMITED: lambda b: b.u_limited,
    lay.DISTURBANCE: lambda b: b.disturbance,
    lay.ROAD: lambda b: b.zr,
    lay.SPRUNG: lambda b: b.zs,
    lay.UNSPRUNG: lambda b: b.zu,
    lay.DELAY: lambda b: b.delay,
}
SCENE_PARTS = ("chassis", "label", "road", "wheel", "spring", "damper", "actuator")


@dataclasses.dataclass
class ProbeController:
    """A skyhook damper with internals in two units, that can fail on purpose.

    ``fail`` is None (never), an exception instance raised at FAIL_AT_S, or ``"diverge"``
    (a force that blows the car up at FAIL_AT_S).
    """

    gain_N_s_per_m: float = 800.0
    fail: object = None
    name: str = "probe"
    internal_names: tuple[str, ...] = ("z1", "V")
    internal_units: tuple[str, ...] = ("m/s", "m²/s²")

    def reset(self) -> None:
        self._last = np.zeros((2, 1))

    def __call__(self, measurement, history) -> np.ndarray:
        if self.fail is not None and measurement.t_s >= FAIL_AT_S:
            if self.fail == "diverge":
                return np.array([1e9])  # below MuJoCo's mjMAXVAL (1e10), which it would zero
            raise self.fail
        z1 = measurement.zs_dot
        self._last = np.vstack((z1, 0.5 * z1 * z1))
        return -self.gain_N_s_per_m * z1

    def internals(self) -> np.ndarray:
        return self._last

    def describe(self) -> dict:
        return {"name": self.name, "gain_N_s_per_m": self.gain_N_s_per_m}


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def trajectory(vehicle) -> Trajectory:
    return simulate(vehicle, ROAD, ProbeController(), settings=SETTINGS)


@pytest.fixture(scope="module")
def passive(vehicle) -> Trajectory:
    return simulate(vehicle, ROAD, PassiveController(), settings=SETTINGS)


@pytest.fixture(scope="module")
def full_car():
    vehicle = load_vehicle("full_car")
    tracks = Tracks(ROAD, FlatRoad())  # a bump under the left wheels only: the body rolls
    return vehicle, tracks, simulate(vehicle, tracks, PassiveController(), settings=SETTINGS)


def assert_series_equal(columns, root: str, run: Trajectory, series=tuple(SERIES_SOURCES)):
    for s in series:
        times, stored = scalars(columns, f"{root}/{s.entity}")
        np.testing.assert_array_equal(times, sim_time_ns(run.t), err_msg=s.entity)
        assert stored.dtype == np.float64
        np.testing.assert_array_equal(stored, s.factor * SERIES_SOURCES[s](run), err_msg=s.entity)


# -- one run ------------------------------------------------------------------------------


def test_sim_time_is_rounded_to_whole_nanoseconds():
    assert sim_time_ns(np.array([0.0, 0.003, 0.5, 10.0])).tolist() == [
        0, 3_000_000, 500_000_000, 10_000_000_000,
    ]  # fmt: skip


def test_a_run_writes_every_entity(trajectory):
    with Recording("one.rrd") as rec:
        rec.record_trajectory(trajectory, "bump/probe", metrics={"ise_suspension": 1.5e-4})
    columns = read_columns(Path("one.rrd"))
    root = "/runs/bump/probe"
    expected = [f"{root}/{s.entity}" for s in lay.SERIES]
    expected += [f"{root}/controller/m_per_s", f"{root}/controller/m2_per_s2"]
    expected += [f"{root}/{name}" for name in ("status", "context", "metrics", "scene")]
    expected += [f"{root}/scene/{part}" for part in SCENE_PARTS]
    expected += ["/summary/metrics/all"]
    assert not [entity for entity in expected if entity not in columns]
    assert not any("/validation" in entity for entity in columns)  # none was given
    assert f"{root}/{lay.ANGLES.entity}" not in columns  # a quarter car has no angles


def test_time_series_equal_the_trajectory_in_their_units(trajectory):
    with Recording("exact.rrd") as rec:
        rec.record_trajectory(trajectory, "run")
    columns = read_columns(Path("exact.rrd"))
    assert_series_equal(columns, "/runs/run", trajectory)
    # lengths in mm, the delay in ms: the trajectory's SI values times 1000
    assert lay.SUSPENSION.factor == lay.DELAY.factor == 1e3 and lay.SUSPENSION.unit == "mm"
    assert series_names(columns, "/runs/run/suspension_deflection") == ["z_s − z_u (mm)"]
    assert series_names(columns, "/runs/run/delay") == ["h (ms)"]
    # internals grouped by unit, one entity per unit
    _, z1 = scalars(columns, "/runs/run/controller/m_per_s")
    np.testing.assert_array_equal(z1, trajectory.internals["z1"])
    _, v = scalars(columns, "/runs/run/controller/m2_per_s2")
    np.testing.assert_array_equal(v, trajectory.internals["V"])
    assert series_names(columns, "/runs/run/controller/m2_per_s2") == ["V (m²/s²)"]


def test_the_scene_is_drawn_from_the_trajectory(trajectory):
    geometry = SceneGeometry(frame_rate_hz=50.0)
    with Recording("scene.rrd", scene=geometry) as rec:
        rec.record_trajectory(trajectory, "run")
    columns = read_columns(Path("scene.rrd"))
    frames = trajectory.take(slice(0, None, 5))  # 250 Hz samples, 50 Hz frames

    def translations(part: str) -> np.ndarray:
        data = columns[f"/runs/run/scene/{part}"]
        np.testing.assert_array_equal(data["sim_time"], sim_time_ns(frames.t))
        return np.array([row[0] for row in data["Transform3D:translation"]])

    f32 = np.float32
    chassis = geometry.chassis_height_m + frames.zs[:, 0]
    wheel = geometry.wheel_centre_height_m + frames.zu[:, 0]
    np.testing.assert_array_equal(translations("chassis")[:, 2], chassis.astype(f32))
    np.testing.assert_array_equal(translations("wheel")[:, 2], wheel.astype(f32))
    # the spring runs from the wheel centre to the body's underside
    spring_length = chassis - geometry.chassis_half_height_m - wheel
    scale = [row[0][2] for row in columns["/runs/run/scene/spring"]["Transform3D:scale"]]
    np.testing.assert_array_equal(scale, spring_length.astype(f32))
    np.testing.assert_array_equal(
        translations("spring")[:, 0], np.full(len(frames), f32(geometry.strut_offset_x_m))
    )
    # two arrows per frame: +u on the body, -u on the wheel, clipped to MAX_ARROW_M
    vectors = columns["/runs/run/scene/actuator"]["Arrows3D:vectors"]
    arrow = np.clip(frames.u_applied[:, 0] * geometry.force_arrow_m_per_N, -0.4, 0.4)
    np.testing.assert_array_equal([row[0][2] for row in vectors], arrow.astype(f32))
    np.testing.assert_array_equal([row[1][2] for row in vectors], (-arrow).astype(f32))
    assert np.any(arrow != 0.0)
    static = columns["/runs/run/scene/wheel"]["static"]
    assert static["Cylinders3D:radii"] == [f32(geometry.wheel_radius_m)]
    assert columns["/runs/run/scene/label"]["static"]["Points3D:labels"] == ["run"]


def test_exaggerated_motion_scales_every_displacement(trajectory):
    with Recording("x10.rrd", scene=SceneGeometry(motion_scale=10.0)) as rec:
        rec.record_trajectory(trajectory, "run")
    columns = read_columns(Path("x10.rrd"))
    rows = columns["/runs/run/scene/wheel"]["Transform3D:translation"]
    frames = trajectory.take(slice(0, None, 5))
    expected = SceneGeometry().wheel_centre_height_m + 10.0 * frames.zu[:, 0]
    np.testing.assert_array_equal([r[0][2] for r in rows], expected.astype(np.float32))
    # the plots keep true values
    assert_series_equal(columns, "/runs/run", trajectory, (lay.UNSPRUNG,))
    # and the label says the drawing is not to scale
    label = columns["/runs/run/scene/label"]["static"]["Points3D:labels"]
    assert label == ["run (motion and road ×10)"]


def test_the_single_run_layout(trajectory, full_car):
    for name, run in (("quarter", trajectory), ("full", full_car[2])):
        with Recording(f"{name}.rrd") as rec:
            rec.record_trajectory(run, "bump/probe", metrics={"rms_control": 1.0})
        blueprint = read_blueprint(Path(f"{name}.rrd"))
        (root,) = [c for c in [blueprint.containers[blueprint.root]]]
        columns = [blueprint.containers[c] for c in root.contents[1:]]
        assert root.kind == 2 and columns  # scene beside columns of plots
        for column in columns:
            assert column.kind == 3 and len(column.contents) <= lay.MAX_PLOTS_PER_COLUMN
        views = {v.name: v for v in blueprint.views.values()}
        assert views["Vehicle"].kind == "3D"
        assert views["Vehicle"].queries == ["+ /runs/bump/probe/scene/**"]
        assert views["Suspension deflection (mm)"].queries == [
            "+ /runs/bump/probe/suspension_deflection"
        ]
        assert {"Run status", "Metrics", "Run context"} <= set(views)
        # every plot's y axis shows two round values or more (issue #18: a lone "0")
        plots = [v for v in views.values() if v.kind == "TimeSeries"]
        assert len(plots) >= 5
        for v in plots:
            assert len(labelled_ticks(v.y_range, lay.plot_height_px(4))) >= 2, v.name
    assert "Body pitch θ and roll φ (rad)" in views  # the full car's
    assert "Controller internals (m/s)" not in views  # passive: no internals
    assert lay.DELAY.view_name not in views  # no delay: no delay panel


def _legend_checks(path: Path, grid_columns: int = 4) -> list[str]:
    """Each plot of a recording: its legend's entries (the names of the series it shows)
    and the share of its y range above its data; the views whose legend holds more
    than `lay.MAX_LEGEND_ENTRIES` rows or would cover the data are returned. A view in
    a column (Vertical) is one of len(contents) rows; in a grid, of at least
    ceil(n / grid_columns) (its height at most that: the room asked for at least)."""
    columns, blueprint = read_columns(path), read_blueprint(path)
    rows_of = {}
    for container in blueprint.containers.values():
        views = [c for c in container.contents if c.startswith("view/")]
        rows = len(views) if container.kind == 3 else -(-len(views) // grid_columns)
        rows_of.update({v: rows for v in views})
    bad = []
    for view_id, view in blueprint.views.items():
        if view.kind != "TimeSeries" or not view.queries or view.y_range is None:
            continue
        entities = [q.removeprefix("+ ") for q in view.queries]
        names = [n for e in entities for n in series_names(columns, e)]
        tops = [np.nanmax(scalars(columns, e)[1]) for e in entities]
        lo, hi = view.y_range
        above = (hi - max(tops)) / (hi - lo) * lay.plot_height_px(rows_of[view_id])
        if len(names) > lay.MAX_LEGEND_ENTRIES or above < lay.legend_height_px(len(names)):
            bad.append(f"{view.name}: {len(names)} entries, {above:.0f} px above the data")
    return bad


def test_every_legend_fits_above_the_data(trajectory, full_car):
    """Issue 18: the viewer draws a legend over the plot's top right corner; every plot
    keeps room above its data for it, and none has more entries than fit (the full
    car's internals, two signals × four corners in one plot, were cut at 6 of 8: one
    plot per signal, in a tab of their own)."""
    run = full_car[2]
    rng = np.random.default_rng(2)
    names = ("z1", "z3", "z2", "z4", "V")
    units = {"z1": "m", "z3": "m", "z2": "m/s", "z4": "m/s", "V": "m²/s²"}
    shape = (len(run), len(run.corners))
    with_internals = dataclasses.replace(
        run,
        internals={n: 1e-2 * rng.standard_normal(shape) for n in names},
        metadata={**run.metadata, "internal_units": units},
    )
    for name, one in (("quarter", trajectory), ("full", with_internals)):
        with Recording(f"{name}.rrd") as rec:
            rec.record_trajectory(one, "bump/probe")
        assert _legend_checks(Path(f"{name}.rrd")) == [], name
    views = {v.name: v for v in read_blueprint(Path("full.rrd")).views.values()}
    assert views["Controller internals z1 (m)"].queries == [
        "+ /runs/bump/probe/controller/m/z1"
    ]
    assert views["Controller internals V (m²/s²)"].queries == [
        "+ /runs/bump/probe/controller/m2_per_s2"
    ]
    assert read_blueprint(Path("full.rrd")).tabs()[:2] == ["Run", "Controller internals"]


def test_the_delay_panel_is_drawn_when_there_is_a_delay(trajectory):
    delayed = dataclasses.replace(trajectory, delay=np.full_like(trajectory.delay, 0.01))
    for name, run in (("none", trajectory), ("delayed", delayed)):
        with Recording(f"{name}.rrd") as rec:
            rec.record_trajectory(run, "bump/probe")
        views = {v.name for v in read_blueprint(Path(f"{name}.rrd")).views.values()}
        assert (lay.DELAY.view_name in views) == (name == "delayed"), name


def test_streamed_recording_equals_post_hoc(vehicle, trajectory):
    for send_interval_s, sends in ((0.0, "every block"), (rs.SEND_INTERVAL_S, "any"),
                                   (math.inf, "first and rest")):  # fmt: skip
        with Recording("streamed.rrd") as rec:
            with rec.stream("run", send_interval_s=send_interval_s) as run:
                streamed = simulate(vehicle, ROAD, ProbeController(), settings=SETTINGS,
                                    on_block=run.on_block, block_size=BLOCK)  # fmt: skip
        assert run.n_samples == len(streamed) == len(trajectory)
        with Recording("post_hoc.rrd") as rec:
            rec.record_trajectory(streamed, "run")
        a, b = read_columns(Path("streamed.rrd")), read_columns(Path("post_hoc.rrd"))
        assert a.keys() == b.keys()
        for entity in a.keys() - {"/__properties"}:  # differs only in the start time
            assert a[entity] == b[entity], entity
        n_chunks = sum(
            c.entity_path == "/runs/run/force_applied" and not c.is_static
            for c in chunks(Path("streamed.rrd"))
        )
        if sends == "every block":
            assert n_chunks == math.ceil(len(trajectory) / BLOCK)
        elif sends == "first and rest":
            assert n_chunks == 2


def test_ctrl_c_during_a_send_loses_no_samples(vehicle, monkeypatch):
    # Ctrl-C inside on_block: simulate hands the block over again with the rest.
    calls = {"n": 0}
    original = rs.RunStream._send

    def interrupted_send(self, block):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        original(self, block)

    monkeypatch.setattr(rs.RunStream, "_send", interrupted_send)
    with Recording("ctrl_c.rrd") as rec, pytest.raises(SimulationInterrupted) as caught:
        record_run(rec, "run", lambda on_block: simulate(
            vehicle, ROAD, ProbeController(), settings=SETTINGS, on_block=on_block,
            block_size=BLOCK), send_interval_s=0.0)  # fmt: skip
    partial = caught.value.trajectory
    columns = read_columns(Path("ctrl_c.rrd"))
    assert_series_equal(columns, "/runs/run", partial)
    text, level = status(columns, "/runs/run")[-1]
    assert "interrupted at t =" in text and level == "ERROR"


def test_sample_rate_keeps_the_samples_on_its_grid(trajectory):
    with Recording("thin.rrd", sample_rate_hz=50.0) as rec:
        rec.record_trajectory(trajectory, "run")
    columns = read_columns(Path("thin.rrd"))
    thinned = trajectory.take(slice(0, None, 5))
    assert_series_equal(columns, "/runs/run", thinned, (lay.SUSPENSION, lay.FORCE_APPLIED))
    text, _ = status(columns, "/runs/run")[-1]
    assert f"{len(trajectory)} samples" in text  # the status counts what the run made


def test_context_and_metrics_documents(trajectory):
    scenario = '[road]\ntype = "bump"\nheight_m = 0.05\n'
    with Recording("ctx.rrd") as rec:
        rec.record_trajectory(trajectory, "run", metrics={"ise_tyre": 2.5e-6, "rms_control": 12},
                              scenario_text=scenario)  # fmt: skip
    columns = read_columns(Path("ctx.rrd"))
    context = document(columns, "/runs/run/context")
    assert scenario.strip() in context
    assert "k_s1" in context and "probe" in context and "MuJoCo" in context
    metrics = document(columns, "/runs/run/metrics")
    assert "| ise_tyre (m^2 s) | 2.5e-06 |" in metrics
    assert "| rms_control (N) | 12 |" in metrics
    assert "window" not in metrics.splitlines()[0]  # the metrics do not say their window


def test_metrics_headings_state_the_window(trajectory):
    with Recording("window.rrd", layout="study") as rec:
        for label, duration in (("smc", 10.0), ("hinf", 10.0)):
            rec.record_trajectory(trajectory, f"paper-2/{label}", label=label, group="paper-2",
                                  metrics={"rms_control": 1.0, "duration_s": duration})  # fmt: skip
    columns = read_columns(Path("window.rrd"))
    assert document(columns, "/summary/metrics/paper-2").startswith(
        "# Metrics, paper-2, 10 s window")  # fmt: skip
    assert document(columns, "/runs/paper-2/smc/metrics").startswith(
        "# Metrics of `paper-2/smc`, 10 s window")  # fmt: skip
    assert window_phrase([{"duration_s": 5.0}, {"duration_s": 10.0}]) == ", windows 5–10 s"


def test_metrics_tables_are_transposed_with_units():
    text = metrics_markdown("M", {"smc": {"rms_control": 1.23456}, "hinf": {"rms_control": 2}},
                            lambda key: "N")  # fmt: skip
    assert "| metric (unit) | smc | hinf |" in text
    assert "| rms_control (N) | 1.235 | 2 |" in text
    assert format_value(float("nan")) == "nan" and format_value({"a": 1}) == '{"a": 1}'


def test_run_paths_with_spaces_and_non_ascii_are_recorded(trajectory):
    with Recording("names.rrd") as rec:
        rec.record_trajectory(trajectory, "Straße 1/my smc", metrics={"rms_control": 1.0})
        assert rec.runs == ("Straße 1/my smc",)
        rec.mark_stability("Straße 1/my smc", True)  # the path as given finds the run
    columns = read_columns(Path("names.rrd"))
    root = "/runs/" + "/".join(rr_part for rr_part in (
        lay.entity_part("Straße 1"), lay.entity_part("my smc")))  # fmt: skip
    assert_series_equal(columns, root, trajectory, (lay.SUSPENSION,))
    assert status(columns, root)[-1][0].startswith("completed")
    assert f"+ {root}/suspension_deflection" in all_queries(Path("names.rrd"))
    assert rerun_verify(Path("names.rrd")).returncode == 0


@pytest.mark.parametrize("bad", ["", "a//b", "/a", "a/", "a/ /b", "tab\there", "nl\n"])
def test_bad_run_paths_are_refused(bad):
    with Recording("bad.rrd") as rec, pytest.raises(InputError, match="run path"):
        rec.stream(bad)


def test_unknown_runs_and_repeated_runs_are_named(trajectory):
    with Recording("dup.rrd") as rec:
        rec.record_trajectory(trajectory, "a")
        with pytest.raises(InputError, match="'a' is already"):
            rec.record_trajectory(trajectory, "a")
        with pytest.raises(InputError, match="'b' is not in this recording"):
            rec.record_metrics("b", {})


# -- several runs: the study layout -------------------------------------------------------


def packed(rgb) -> int:
    """An RGB colour as Rerun stores it (0xRRGGBBAA, opaque)."""
    r, g, b = rgb
    return (r << 24) | (g << 16) | (b << 8) | 0xFF


def test_a_study_s_evidence_views_are_on_their_own_scales(trajectory):
    """Issue 18: an internals view took the union over the scenario's runs of the entity
    of its unit (the SMC's z2 of ±1 m/s on an axis of 0..25, another controller's signal
    in m/s); each is on its run's own range. The "last 2 s" view is on the range of its
    window (it was the viewer's own, under the legend), and the internals sit in a tab
    of their own within the evidence tab."""
    big = dataclasses.replace(
        trajectory, internals={k: 100.0 * v for k, v in trajectory.internals.items()}
    )
    with Recording("study.rrd", layout="study") as rec:
        for run, label in ((trajectory, "smc"), (big, "big")):
            rec.record_trajectory(run, f"bump/{label}", label=label, group="bump")
    blueprint = read_blueprint(Path("study.rrd"))
    evidence = blueprint.tab("bump: evidence")
    assert [blueprint.name_of(c) for c in blueprint.containers[evidence].contents] == [
        "bump: responses and inputs", "bump: controller internals"]  # fmt: skip
    views = {v.name: v for v in blueprint.views_under(evidence)}
    columns = read_columns(Path("study.rrd"))
    for label in ("smc", "big"):
        own = views[f"bump: {label} z1 (m/s)"]
        _, z1 = scalars(columns, f"/runs/bump/{label}/controller/m_per_s")
        lo, hi = own.y_range
        assert lo <= z1.min() and hi >= z1.max()
        assert hi - lo < 5 * np.ptp(z1), label  # not the other run's scale
    last = views[f"bump: {lay.SUSPENSION.view_name}, last {lay.ZOOM_WINDOW_S:g} s"]
    t, deflection = scalars(columns, "/runs/bump/smc/suspension_deflection")
    window = deflection[t >= sim_time_ns(np.array([SETTINGS.duration_s - lay.ZOOM_WINDOW_S]))]
    assert last.y_range is not None
    assert last.y_range[0] <= window.min() and last.y_range[1] >= window.max()


def test_a_study_compares_the_runs_of_a_scenario(trajectory, passive):
    # a run that grew: its body went 100 times as far (a stand-in for an unstable law)
    diverging = dataclasses.replace(passive, zs=100.0 * passive.zs, status="completed")
    with Recording("study.rrd", layout="study", sample_rate_hz=50.0) as rec:
        for run, label in ((trajectory, "smc"), (passive, "passive")):
            rec.record_trajectory(run, f"bump/{label}", label=label, group="bump",
                                  metrics={"rms_control": 1.0})  # fmt: skip
        rec.record_trajectory(diverging, "bump/hinf", label="hinf", group="bump")
        rec.mark_stability("bump/hinf", False)
        # marked by its verdict, as reproduce does
        lqr = rec.stream("bump/lqr", label="lqr", group="bump")
        lqr.on_block(dataclasses.replace(passive, zs=-50.0 * passive.zs))
        lqr.close(verdict=Verdict(UNBOUNDED, "travel 0.9 m > 0.5 m"))
        lqr.record_metrics({"rms_control": 2.0})
        rec.record_trajectory(passive, "sine/passive", label="passive", group="sine")
        rec.record_document("tables", "# Tables")
    columns = read_columns(Path("study.rrd"))
    # the paper's four figures, the road and delay behind them, the internals: no more (a
    # study of 30 runs must load quickly)
    entities = {e for e in columns if e.startswith("/runs/bump/smc/")}
    assert {e.rsplit("/", 1)[-1] for e in entities if "/scene" not in e} == {
        *(s.entity for s in lay.STUDY_SERIES), "status", "context", "metrics",
        *(lay.unit_slug(u) for u in set(trajectory.metadata["internal_units"].values()))
    }  # fmt: skip
    assert_series_equal(columns, "/runs/bump/smc", trajectory.take(slice(0, None, 5)),
                        lay.PAPER_FIGURE_SERIES)  # fmt: skip
    assert series_names(columns, "/runs/bump/smc/suspension_deflection") == [
        "z_s − z_u smc (mm)"
    ]
    # the runs that lost stability are named so wherever they are named
    for c in ("hinf", "lqr"):
        for s in lay.PAPER_FIGURE_SERIES:
            (name,) = series_names(columns, f"/runs/bump/{c}/{s.entity}")
            assert name == lay.series_name(s.symbol, "", f"{c} (unstable)", s.unit)
        assert columns[f"/runs/bump/{c}/scene/label"]["static"]["Points3D:labels"] == [
            f"{c} (unstable)"]  # fmt: skip
    # each car its own lane of the scenario's scene
    lanes = [columns[f"/runs/bump/{c}/scene"]["static"]["Transform3D:translation"][0]
             for c in ("smc", "passive", "hinf")]  # fmt: skip
    assert len({tuple(lane) for lane in lanes}) == 3
    table = document(columns, "/summary/metrics/bump")
    assert "| metric (unit) | smc | passive | lqr (unstable) |" in table
    assert document(columns, "/summary/tables") == "# Tables"

    blueprint = read_blueprint(Path("study.rrd"))
    assert blueprint.tabs() == ["Summary", "bump", "bump: evidence", "sine", "sine: evidence"]
    # the evidence: the first and last seconds, the road, each run's internals on its own
    evidence = {v.name: v for v in blueprint.views_under(blueprint.tab("bump: evidence"))}
    window = lay.ZOOM_WINDOW_S
    first = evidence[f"bump: {lay.SUSPENSION.view_name}, first {window:g} s"]
    last = evidence[f"bump: {lay.SUSPENSION.view_name}, last {window:g} s"]
    assert first.queries == last.queries == [f"+ /runs/bump/{c}/suspension_deflection"
                                             for c in ("smc", "passive")]  # fmt: skip
    assert evidence[f"bump: {lay.ROAD.view_name}"].queries == [
        f"+ /runs/bump/{c}/road" for c in ("smc", "passive")]  # fmt: skip
    for unit in set(trajectory.metadata["internal_units"].values()):
        names = [n for n, u in trajectory.metadata["internal_units"].items() if u == unit]
        own = evidence[f"bump: smc {', '.join(names)} ({unit})"]
        assert own.queries == [f"+ /runs/bump/smc/controller/{lay.unit_slug(unit)}"]
        assert len(labelled_ticks(own.y_range, lay.plot_height_px(3) - lay.TAB_BAR_PX)) >= 2
    assert not any("delay" in name for name in evidence)  # no delay: no delay view
    views = {v.name: v for v in blueprint.views_under(blueprint.tab("bump"))}
    shared = views["bump: Suspension deflection (mm)"]
    assert shared.queries == [f"+ /runs/bump/{c}/suspension_deflection"
                              for c in ("smc", "passive")]  # fmt: skip
    # the y range comes from the stable runs, and the viewer labels it
    stable = np.concatenate([SERIES_SOURCES[lay.SUSPENSION](r).ravel() for r in
                             (trajectory, passive)]) * 1e3  # fmt: skip
    lo, hi = shared.y_range
    assert lo <= stable.min() and hi >= stable.max()
    assert hi < 2.5 * stable.max() and lo > 2.5 * stable.min()
    assert len(labelled_ticks(shared.y_range, lay.plot_height_px(2))) >= 2
    # the unstable runs: the four figures on their own, rounded-out scale
    unstable = {name: v for name, v in views.items() if name.endswith(lay.UNSTABLE_VIEW)}
    assert len(unstable) == len(lay.PAPER_FIGURE_SERIES)
    own = unstable[f"bump: {lay.SUSPENSION.view_name}, {lay.UNSTABLE_VIEW}"]
    assert own.queries == [f"+ /runs/bump/{c}/suspension_deflection" for c in ("hinf", "lqr")]
    data = np.concatenate([scalars(columns, f"/runs/bump/{c}/suspension_deflection")[1].ravel()
                           for c in ("hinf", "lqr")])  # fmt: skip
    lo, hi = own.y_range
    assert lo <= data.min() < 0.0 < data.max() <= hi
    assert len(labelled_ticks(own.y_range, lay.plot_height_px(1, 3 / 8) - lay.TAB_BAR_PX)) >= 2
    # every plot has its legend (a maximised plot must be decodable on its own)
    assert all(v.legend_visible for v in views.values() if v.kind == "TimeSeries")
    # the cars two to a 3D view (in lane order), named with their marks
    cars = {name: v for name, v in views.items() if v.kind == "3D"}
    assert list(cars) == ["bump: cars smc & passive", "bump: cars hinf (unstable) & lqr (unstable)"]
    assert cars["bump: cars smc & passive"].queries == [
        "+ /runs/bump/smc/scene/**", "+ /runs/bump/passive/scene/**"]  # fmt: skip


def test_a_shared_plot_never_holds_an_unstable_run(trajectory, passive):
    with Recording("unstable.rrd", layout="study", sample_rate_hz=50.0) as rec:
        for group in ("bump", "sine"):
            for label, run in (("smc", trajectory), ("hinf", passive), ("passive", passive)):
                stream = rec.stream(f"{group}/{label}", label=label, group=group)
                stream.on_block(run)
                lost = label == "hinf" or (group == "sine" and label == "smc")
                stream.close(verdict=Verdict(GROWING if lost else KEPT_STABILITY, ""))
    blueprint = read_blueprint(Path("unstable.rrd"))
    unstable = {"/runs/bump/hinf/", "/runs/sine/hinf/", "/runs/sine/smc/"}
    shown_apart = set()
    for view in blueprint.views.values():
        if view.kind != "TimeSeries":  # the cars and the statuses show every run
            continue
        held = {run for run in unstable for q in view.queries if run in q}
        if view.name.endswith(lay.UNSTABLE_VIEW):
            shown_apart |= held
        else:
            assert not held, (view.name, held)
    assert shown_apart == unstable


def test_labels_series_and_statuses_wear_their_controller_colour(trajectory, passive):
    with Recording("colours.rrd", layout="study", sample_rate_hz=50.0) as rec:
        # the same controllers in another order in each tab: the colours stay
        for group, order in (("bump", ("smc", "hinf-delay", "mine")),
                             ("sine", ("mine", "hinf-delay", "smc"))):  # fmt: skip
            for label in order:
                rec.record_trajectory(passive, f"{group}/{label}", label=label, group=group)
    columns = read_columns(Path("colours.rrd"))
    for group in ("bump", "sine"):
        for label in ("smc", "hinf-delay", "mine"):
            root = f"/runs/{group}/{label}"
            colour = packed(lay.controller_colour(label))
            for s in lay.PAPER_FIGURE_SERIES:
                assert columns[f"{root}/{s.entity}"]["static"]["SeriesLines:colors"] == [colour]
            assert columns[f"{root}/scene/label"]["static"]["Points3D:colors"] == [colour]
            chassis = columns[f"{root}/scene/chassis"]["static"]["Boxes3D:colors"][0]
            assert chassis >> 8 == colour >> 8  # the body: the same RGB, translucent
            assert {c[0] for c in columns[f"{root}/status"]["TextLog:color"]} == {colour}
    assert lay.controller_colour("smc") == lay.RUN_COLOURS["smc"]
    assert len({lay.controller_colour(c) for c in lay.RUN_COLOURS}) == len(lay.RUN_COLOURS)


def test_lost_stability_is_the_ladder_s_growing_unbounded_diverged():
    lost = {word for word in VERDICTS if Verdict(word, "").lost_stability}
    assert lost == {GROWING, UNBOUNDED, DIVERGED}  # a run stopped by Ctrl-C did not lose it


def test_every_status_names_its_run(trajectory, passive):
    with Recording("named.rrd", layout="study", sample_rate_hz=50.0) as rec:
        rec.record_trajectory(passive, "paper-2/smc", label="smc", group="paper-2")
        stream = rec.stream("paper-2/hinf", label="hinf", group="paper-2")
        stream.on_block(passive)
        stream.close(verdict=Verdict(UNBOUNDED, "travel 0.562 m > 0.5 m"))
    columns = read_columns(Path("named.rrd"))
    assert set(status_run_names(columns, "/runs/paper-2/smc")) == {"paper-2 / smc"}
    entries = status_entries(columns, "/runs/paper-2/hinf")
    assert entries[0] == ("paper-2 / hinf: started", "INFO")
    assert entries[-1] == ("paper-2 / hinf (unstable): unbounded (travel 0.562 m > 0.5 m): "
                           f"{len(passive)} samples, t = 0 .. {passive.t[-1]:.6g} s", "ERROR")


def test_labelled_ranges_hold_the_data_and_show_two_round_values():
    height = lay.plot_height_px(lay.MAX_PLOTS_PER_COLUMN)  # a single run's plot, ~190 px
    # the single run's suspension deflection of issue #18: ±60 mm showed a lone "0"
    assert labelled_ticks((-60.0, 60.0), height) == [0.0]  # the check can fail
    lo, hi = ranges.labelled_range(-60.0, 60.0, height)
    assert lo <= -60.0 and hi >= 60.0
    assert labelled_ticks((lo, hi), height) == [-100.0, 0.0]
    rng = np.random.default_rng(3)
    for _ in range(300):
        scale = 10.0 ** rng.uniform(-9, 5)
        a, b = np.sort(rng.uniform(-1, 1, 2)) * scale
        for px in (140.0, 190.0, 400.0):
            lo, hi = ranges.labelled_range(a, b, px)
            assert lo <= a and hi >= b
            assert len(labelled_ticks((lo, hi), px)) >= 2, (a, b, px, lo, hi)
            assert hi - lo <= 4.5 * (b - a)  # the data fill a quarter of the plot or more
    assert ranges.labelled_range(0.0, 0.0, 190.0) == pytest.approx((-1.16, 1.16))  # constant
    with pytest.raises(ValueError, match="bad data range"):
        ranges.labelled_range(1.0, 0.0, 190.0)


# -- validation ---------------------------------------------------------------------------


def test_validation_differences_of_a_quarter_car(trajectory):
    reference = dataclasses.make_dataclass("Reference", ["t", "zs", "zu"])(
        trajectory.t, trajectory.zs[:, 0] + 1e-9, trajectory.zu[:, 0] - 2e-9
    )
    differences = validation_differences(trajectory, reference)
    assert set(differences) == {"zs", "zu"}
    with Recording("val.rrd", layout="validation") as rec:
        rec.record_trajectory(trajectory, "a_case", label="a", validation=differences)
    columns = read_columns(Path("val.rrd"))
    _, stored = scalars(columns, "/runs/a_case/validation/positions")
    np.testing.assert_array_equal(
        stored, 1e9 * np.column_stack((differences["zs"], differences["zu"]))
    )
    np.testing.assert_allclose(stored, [[-1.0, 2.0]] * len(trajectory), rtol=1e-6)
    assert series_names(columns, "/runs/a_case/validation/positions") == [
        "Δz_s (nm)", "Δz_u (nm)",
    ]  # fmt: skip
    assert "/runs/a_case/validation/corners" not in columns
    blueprint = read_blueprint(Path("val.rrd"))
    assert blueprint.tabs() == [
        lay.VALIDATION_SUMMARY, "Cars (by case letter)", "Cases: position differences"]  # fmt: skip
    view = blueprint.view("a_case: MuJoCo − SciPy, positions (nm)")
    assert view.queries == ["+ /runs/a_case/validation/positions"]
    with pytest.raises(ValueError, match="sampled"):
        validation_differences(trajectory, reference.__class__(trajectory.t[:-1], 0, 0))


def test_validation_of_a_full_car_keeps_the_worst_corner_and_each_corner(full_car):
    _, _, run = full_car
    rng = np.random.default_rng(1)
    reference = dataclasses.make_dataclass("Reference", ["t", "zs", "zu", "q"])(
        run.t, run.zs + 1e-9 * rng.standard_normal(run.zs.shape), run.zu, run.q - 3e-9
    )
    differences = validation_differences(run, reference)
    assert set(differences) == {"zs", "zu", "pitch", "roll"}
    with Recording("val.rrd", layout="validation") as rec:
        rec.record_trajectory(run, "h_case", label="h", validation=differences)
    columns = read_columns(Path("val.rrd"))
    _, worst = scalars(columns, "/runs/h_case/validation/positions")
    np.testing.assert_array_equal(worst[:, 0], 1e9 * np.max(np.abs(differences["zs"]), axis=1))
    np.testing.assert_array_equal(worst[:, 1], 0.0)
    _, each = scalars(columns, "/runs/h_case/validation/corners")
    np.testing.assert_array_equal(each[:, :4], 1e9 * differences["zs"])
    assert series_names(columns, "/runs/h_case/validation/corners")[:2] == [
        "Δz_s fl (nm)", "Δz_s fr (nm)",
    ]  # fmt: skip
    # the wheels' in a plot of their own (issue 18: 8 entries in one legend were cut at 6)
    assert len(series_names(columns, "/runs/h_case/validation/corners")) == 4
    _, wheels = scalars(columns, "/runs/h_case/validation/corners_zu")
    np.testing.assert_array_equal(wheels, 1e9 * differences["zu"])
    assert _legend_checks(Path("val.rrd")) == []
    _, angles = scalars(columns, "/runs/h_case/validation/angles")
    np.testing.assert_allclose(angles, 3.0, rtol=1e-6)  # nrad
    blueprint = read_blueprint(Path("val.rrd"))
    assert blueprint.tabs() == [
        lay.VALIDATION_SUMMARY, "Cars (by case letter)", "Cases: position differences",
        "Cases: body angle differences",
        "Cases: per-corner differences",
    ]  # fmt: skip


# -- failures -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("fail", "error", "says"),
    [
        (RuntimeError("sensor lost"), SimulationError, "RuntimeError: sensor lost"),
        ("diverge", DivergenceError, "diverged"),
        (KeyboardInterrupt(), SimulationInterrupted, "interrupted at t ="),
    ],
    ids=["exception", "divergence", "ctrl-c"],
)
def test_interrupted_run_leaves_a_valid_partial_file(vehicle, fail, error, says):
    with Recording("stopped.rrd") as rec:
        with pytest.raises(error) as caught:
            record_run(rec, "stopped", lambda on_block: simulate(
                vehicle, ROAD, ProbeController(fail=fail), settings=SETTINGS,
                on_block=on_block, block_size=BLOCK))  # fmt: skip
    partial = caught.value.trajectory
    assert 0 < len(partial) < SETTINGS.n_periods + 1
    result = rerun_verify(Path("stopped.rrd"))
    assert result.returncode == 0, result.stdout + result.stderr
    columns = read_columns(Path("stopped.rrd"))
    assert_series_equal(columns, "/runs/stopped", partial)
    entries = status(columns, "/runs/stopped")
    assert entries[0] == ("started", "INFO")
    text, level = entries[-1]
    assert text.startswith("stopped: ") and says in text and level == "ERROR"


def test_exception_inside_recording_closes_the_file(trajectory):
    with pytest.raises(ValueError, match="boom"), Recording("boom.rrd") as rec:
        run = rec.stream("run")
        run.on_block(trajectory)
        raise ValueError("boom")
    assert rerun_verify(Path("boom.rrd")).returncode == 0
    columns = read_columns(Path("boom.rrd"))
    assert status(columns, "/runs/run")[-1][0].startswith("stopped: ValueError: boom")
    assert rec.closed
    with pytest.raises(RuntimeError, match="closed"):
        rec.record_document("late", "text")


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_killed_process_leaves_the_flushed_blocks(tmp_path):
    # os._exit skips every finally: only what on_block flushed reaches the file.
    script = textwrap.dedent(
        """
        import os
        import numpy as np
        from qcar_mj.recording import Recording
        from qcar_mj.analysis.trajectory import ARRAYS, Trajectory

        def block(k):
            t = np.arange(k * 10, k * 10 + 10) * 1e-3
            return Trajectory(**{name: t.copy() for name in ARRAYS}, status="running")

        rec = Recording("killed.rrd")
        run = rec.stream("run", {}, send_interval_s=0.0)
        for k in range(3):
            run.on_block(block(k))
        os._exit(1)
        """
    )
    subprocess.run([sys.executable, "-c", script], cwd=tmp_path, check=False, timeout=60)
    # a file is renamed to its name when closed: a killed process leaves it under its
    # temporary name, holding what was flushed
    assert not (tmp_path / "killed.rrd").exists()
    (path,) = tmp_path.glob(".qcar-mj-partial-*-killed.rrd")
    times, stored = scalars(read_columns(path), "/runs/run/delay")
    np.testing.assert_array_equal(times, sim_time_ns(np.arange(30) * 1e-3))
    np.testing.assert_array_equal(stored[:, 0], np.arange(30) * 1e-3 * 1e3)  # ms
    result = rerun_verify(path, "--check-footers", "false")
    assert result.returncode == 0, result.stdout + result.stderr


def test_close_marks_what_ended_the_run_and_its_level(trajectory):
    running = dataclasses.replace(trajectory, status="running")
    with Recording("status.rrd") as rec:
        rec.record_trajectory(trajectory, "done")
        rec.record_trajectory(trajectory, "grew", status="completed, growing", level="WARN")
        rec.stream("open").on_block(running)  # never closed: the recording closes it
        with rec.stream("failed") as run:
            run.on_block(running)
            run.fail("power cut")
        changed = rec.stream("changed")
        changed.on_block(trajectory.take(slice(0, 3)))
        with pytest.raises(ValueError, match="internal signals changed"):
            changed.on_block(dataclasses.replace(trajectory.take(slice(3, 6)), internals={}))
    columns = read_columns(Path("status.rrd"))
    assert status(columns, "/runs/done")[-1] == (
        f"completed: {len(trajectory)} samples, t = 0 .. {trajectory.t[-1]:.6g} s", "INFO"
    )
    assert status(columns, "/runs/grew")[-1][1] == "WARN"
    text, level = status(columns, "/runs/open")[-1]
    assert "recording closed before the run ended" in text and level == "ERROR"
    assert status(columns, "/runs/failed")[-1][0].startswith("stopped: power cut")
    times = columns["/runs/failed/status"]["sim_time"]
    assert times[-1] == sim_time_ns(trajectory.t[-1:])[0]


def test_recording_needs_a_target_and_good_options():
    with pytest.raises(InputError, match="spawn"):
        Recording(None)
    with pytest.raises(InputError, match=r"\.rrd"):
        Recording("out.txt")
    with pytest.raises(InputError, match="layout must be one of single, study, validation"):
        Recording("x.rrd", layout="grid")
    with pytest.raises(InputError, match="sample_rate_hz must be > 0"):
        Recording("x.rrd", sample_rate_hz=0.0)
    with pytest.raises(ValueError, match="motion_scale must be > 0"):
        SceneGeometry(motion_scale=-1.0)


def test_view_errors_are_clear(monkeypatch):
    with pytest.raises(InputError, match="not found"):
        viewer.view("missing.rrd")
    Recording("empty.rrd").close()
    monkeypatch.setattr(viewer, "viewer_executable", lambda: None)
    with pytest.raises(ViewerError, match="rerun"):
        viewer.view("empty.rrd")


def test_empty_recording_is_valid_and_has_a_blueprint():
    Recording("empty.rrd").close()
    assert RrdReader("empty.rrd").blueprints()
    assert rerun_verify(Path("empty.rrd")).returncode == 0


def test_spawn_without_a_viewer_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(viewer, "viewer_executable", lambda: None)
    with pytest.raises(ViewerError, match="not found"):
        Recording(None, spawn=True)


def test_spawn_streams_to_the_viewer_it_started(monkeypatch):
    # --spawn used to start a viewer and send nothing to it: the stream must be the one
    # handed to rr.spawn.
    seen = {}
    monkeypatch.setenv("DISPLAY", ":0")  # a display, so that the viewer is started
    monkeypatch.setattr(viewer, "viewer_executable", lambda: "/bin/true")
    monkeypatch.setattr(viewer.rr, "spawn", lambda **kw: seen.update(kw))
    monkeypatch.setattr(sinks.rr, "GrpcSink", lambda *a, **k: sinks.rr.FileSink("live.rrd"))
    rec = Recording(None, spawn=True)
    rec.close()
    assert seen["recording"] is rec.rerun_stream


# -- a full car ---------------------------------------------------------------------------


def test_a_full_car_records_every_corner_and_the_body_angles(full_car):
    vehicle, tracks, run = full_car
    positions = [c for c in vehicle.params.corners]
    roads = corner_roads(tracks, positions)
    with Recording("full.rrd") as rec:
        rec.record_trajectory(run, "full", roads=roads)
    columns = read_columns(Path("full.rrd"))
    assert_series_equal(columns, "/runs/full", run)
    assert series_names(columns, "/runs/full/suspension_deflection") == [
        f"z_s − z_u {c} (mm)" for c in run.corners
    ]
    _, angles = scalars(columns, "/runs/full/chassis_angles")
    np.testing.assert_array_equal(angles[:, 1], run.chassis("roll"))
    _, heave = scalars(columns, "/runs/full/chassis_heave")
    np.testing.assert_array_equal(heave[:, 0], 1e3 * run.chassis("heave"))
    geometry = SceneGeometry()
    frames = run.take(slice(0, None, 5))
    rows = columns["/runs/full/scene/wheel_rr"]["Transform3D:translation"]
    rear_right = vehicle.params.corners[3]
    np.testing.assert_allclose(
        [row[0][:2] for row in rows], [[rear_right.x_m, rear_right.y_m]] * len(frames), rtol=1e-6
    )
    np.testing.assert_array_equal(
        [row[0][2] for row in rows],
        (geometry.wheel_centre_height_m + frames.zu[:, 3]).astype(np.float32),
    )
    # the body's quaternion: pitch about y, then roll about x (x y z w)
    quaternions = np.array([row[0] for row in columns["/runs/full/scene/chassis"]
                            ["Transform3D:quaternion"]])  # fmt: skip
    theta, phi = frames.chassis("pitch")[-1], frames.chassis("roll")[-1]
    expected = [np.cos(theta / 2) * np.sin(phi / 2), np.sin(theta / 2) * np.cos(phi / 2),
                -np.sin(theta / 2) * np.sin(phi / 2), np.cos(theta / 2) * np.cos(phi / 2)]
    np.testing.assert_allclose(quaternions[-1], expected, atol=1e-7)
    assert abs(phi) > 1e-4  # the one-sided bump rolled the body
    # two road strips (left with the bump, right flat), one frame each
    strips = columns["/runs/full/scene/road"]["LineStrips3D:strips"]
    assert all(len(row) == 2 for row in strips)
    for part in ("wheel", "spring", "damper", "actuator"):
        assert all(f"/runs/full/scene/{part}_{c}" in columns for c in run.corners)


def test_the_road_drawn_under_each_wheel_is_the_road_it_meets(full_car):
    vehicle, tracks, run = full_car
    corners = [(f"_{c.name}", c.x_m, c.y_m) for c in vehicle.params.corners]
    drawing = sc.RoadDrawing.from_corner_roads(corner_roads(tracks, vehicle.params.corners),
                                               corners)  # fmt: skip
    assert [y > 0 for y, *_ in drawing.tracks] == [True, False]
    for j, (_, x, y) in enumerate(corners):
        k = 0 if y > 0 else 1
        z = drawing.strips(run.t, np.array([x]), 1.0)[:, k, 0, 2]
        np.testing.assert_allclose(z, run.zr[:, j], atol=1e-12, err_msg=corners[j][0])
    assert np.ptp(run.zr[:, 2]) > 0.04  # the rear left wheel did cross the bump


def test_the_road_relief_factor():
    """A road seen as drawn gets no relief strip; an ISO class C road (51 mm peak) ×5."""
    assert sc.relief_factor(0.0515) == 5.0
    assert sc.relief_factor(0.01) == 20.0
    assert sc.relief_factor(0.1) is None  # the paper's bump: seen at true scale
    assert sc.relief_factor(0.0515, motion_scale=5.0) is None  # exaggerated with the motion
    assert sc.relief_factor(0.0) is None


def test_a_road_too_flat_to_see_is_drawn_beside_the_car_with_its_factor(vehicle):
    """Issue 18: the road under the wheels is drawn at the motion's scale (exaggerated with
    it); a road of 10 mm also as a relief strip ×20 in front of the car, labelled."""
    small = BumpRoad(height_m=0.01, length_m=2.0, speed_m_per_s=10.0, start_s=0.05)
    run = simulate(vehicle, small, PassiveController(), settings=SETTINGS)
    roads = corner_roads(Tracks(small), vehicle.params.corners)
    strips = {}
    for scale in (1.0, 10.0):
        with Recording(f"r{scale:g}.rrd", scene=SceneGeometry(motion_scale=scale)) as rec:
            rec.record_trajectory(run, "run", roads=roads)
        columns = read_columns(Path(f"r{scale:g}.rrd"))
        strips[scale] = np.array(columns["/runs/run/scene/road"]["LineStrips3D:strips"])
        if scale == 1.0:
            relief = np.array(columns["/runs/run/scene/road_relief"]["LineStrips3D:strips"])
            label = columns["/runs/run/scene/road_relief_label"]["static"]
        else:  # the road is exaggerated with the motion, and seen: no relief strip
            assert "/runs/run/scene/road_relief" not in columns
            assert columns["/runs/run/scene/label"]["static"]["Points3D:labels"] == [
                "run (motion and road ×10)"
            ]
    true_z = strips[1.0][..., 2]
    assert np.ptp(true_z) == pytest.approx(0.01, rel=0.05)
    np.testing.assert_allclose(strips[10.0][..., 2], 10.0 * true_z, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(relief[..., 2], 20.0 * true_z, rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(relief[..., 0], strips[1.0][..., 0])
    assert np.all(relief[..., 1] < -SceneGeometry().wheel_half_width_m)  # in front of it
    assert label["Points3D:labels"] == ["road relief ×20 (height only)"]


def test_lanes_stand_in_rows_and_the_extent_holds_them():
    geometry = SceneGeometry(lanes_per_row=4, lane_spacing_m=4.0, row_spacing_m=2.0)
    assert geometry.lane_position_m(0) == (0.0, 0.0, 0.0)
    assert geometry.lane_position_m(5) == (4.0, 0.0, -2.0)
    centre_x, _, width, height = geometry.lanes_extent_m(12, (("", 0.0, 0.0),))
    assert centre_x == 6.0 and width == 12.0 + 2 * geometry.chassis_margin_x_m
    assert height == 2 * 2.0 + geometry.chassis_height_m + geometry.wheel_radius_m
    # the lanes of one view from lane `first` on: a pair in the second row
    centre_x, centre_z, width, height = geometry.lanes_extent_m(2, (("", 0.0, 0.0),), first=6)
    assert (centre_x, width) == (10.0, 4.0 + 2 * geometry.chassis_margin_x_m)
    assert centre_z == -2.0 + 0.55 and height == geometry.chassis_height_m + geometry.wheel_radius_m


def test_cars_stand_apart_by_their_own_length(trajectory, full_car):
    """Issue 18: two quarter cars of a study stood a full car's spacing apart (4.2 m),
    small in their view; they stand their own length and `lane_gap_m` apart, and the
    camera frames them. A longer car joining a view moves the cars placed in it before;
    the next view keeps its own spacing."""
    geometry = SceneGeometry()
    quarter = geometry.spacing_for_m((("", 0.0, 0.0),))
    assert quarter == 2 * geometry.chassis_margin_x_m + geometry.lane_gap_m < 2.5
    with Recording("study.rrd", layout="study") as rec:
        for name in ("smc", "hinf"):
            rec.record_trajectory(trajectory, f"paper-1/{name}", label=name, group="paper-1")
    columns = read_columns(Path("study.rrd"))
    xs = [columns[f"/runs/paper-1/{n}/scene"]["static"]["Transform3D:translation"][0][0]
          for n in ("smc", "hinf")]  # fmt: skip
    assert xs == [0.0, pytest.approx(quarter)]
    (view,) = [v for v in read_blueprint(Path("study.rrd")).views.values() if v.kind == "3D"]
    assert view.name == "paper-1: cars smc & hinf"
    with Recording("mixed.rrd", layout="validation") as rec:
        rec.record_trajectory(trajectory, "a_case", label="a")
        rec.record_trajectory(trajectory, "b_case", label="b")
        rec.record_trajectory(full_car[2], "c_case", label="c")
        rec.record_trajectory(trajectory, "d_case", label="d")  # the next view's
    columns = read_columns(Path("mixed.rrd"))
    xs = [columns[f"/runs/{n}/scene"]["static"]["Transform3D:translation"][0][0]
          for n in ("a_case", "b_case", "c_case", "d_case")]  # fmt: skip
    spacing = geometry.lane_spacing_m  # the full car's: b moved when c came
    assert xs == [0.0, pytest.approx(spacing), pytest.approx(2 * spacing),
                  pytest.approx(3 * quarter)]  # fmt: skip
    cars = [v for v in read_blueprint(Path("mixed.rrd")).views.values() if v.kind == "3D"]
    assert len(cars) == 2


def test_the_roads_of_neighbouring_cars_do_not_overlap(trajectory):
    """Two quarter cars 2.2 m apart: each road is drawn within its own lane (they were
    drawn 1.5 m beyond the axle, over the neighbour's, a different road in a validation)."""
    roads = corner_roads(Tracks(ROAD), load_vehicle().params.corners)
    with Recording("two.rrd", layout="validation") as rec:
        for name in ("a_case", "b_case"):
            rec.record_trajectory(trajectory, name, roads=roads)
    columns = read_columns(Path("two.rrd"))
    spacing = SceneGeometry().spacing_for_m((("", 0.0, 0.0),))
    for name in ("a_case", "b_case"):
        strips = np.array(columns[f"/runs/{name}/scene/road"]["LineStrips3D:strips"])
        assert np.abs(strips[..., 0]).max() < spacing / 2, name


def test_a_3d_view_s_cars_stand_in_one_row():
    # each view frames consecutive lanes: they must not run over into the next row
    lanes = SceneGeometry().lanes_per_row
    assert lanes % lay.STUDY_CARS_PER_VIEW == 0 and lanes % lay.VALIDATION_CARS_PER_VIEW == 0
