"""Long runs logged as min/max envelopes (`qcar_mj.recording.thinning`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rrd_contents import read_columns, scalars

from qcar_mj.controllers import PassiveController
from qcar_mj.inputs.roads import BumpRoad
from qcar_mj.recording import layout as lay
from qcar_mj.recording import thinning as th
from qcar_mj.recording.layout import sim_time_ns
from qcar_mj.recording.stream import Recording
from qcar_mj.sim.settings import SimSettings
from qcar_mj.sim.simulate import simulate
from qcar_mj.vehicle.model import load_vehicle


def test_the_envelope_keeps_every_bucket_s_extrema_and_little_else():
    rng = np.random.default_rng(5)
    t = np.arange(10_000) * 1e-3
    values = rng.standard_normal((len(t), 3)).cumsum(axis=0)
    values[1234, 1] = np.nan  # a sample that is not finite is kept
    width = 0.05
    keep = th.envelope_indices(t, values, width)
    assert np.all(np.diff(keep) > 0)  # sorted, no repeats
    bucket = np.floor(t / width + 1e-9).astype(int)
    assert 1234 in keep
    for b in np.unique(bucket):
        inside = np.flatnonzero(bucket == b)
        kept = np.intersect1d(keep, inside)
        assert len(kept) <= 2 * values.shape[1] + 1
        for c in range(values.shape[1]):
            column = values[inside, c]
            assert np.nanmin(column) in values[kept, c] and np.nanmax(column) in values[kept, c]
    # the check can fail: plain decimation to the same count loses extrema
    every = np.arange(0, len(t), len(t) // len(keep))
    assert values[every, 0].max() < np.nanmax(values[:, 0])


def test_only_long_runs_are_thinned():
    assert th.bucket_width_s(10.0, 1000.0) is None  # the paper's 10 s at 1 kHz
    assert th.bucket_width_s(20.0, 1000.0) == 20.0 / th.MAX_BUCKETS_PER_RUN
    assert th.bucket_width_s(600.0, 1000.0) == 0.3
    assert th.bucket_width_s(float("nan"), 1000.0) is None


def test_a_long_run_is_recorded_as_its_envelope():
    settings = SimSettings(duration_s=60.0, control_rate_hz=250.0)
    road = BumpRoad(height_m=0.05, length_m=2.0, speed_m_per_s=10.0, start_s=0.05)
    run = simulate(load_vehicle(), road, PassiveController(), settings=settings)
    assert len(run) > th.THIN_ABOVE_SAMPLES
    with Recording("long.rrd") as rec:
        rec.record_trajectory(run, "long")
    columns = read_columns(Path("long.rrd"))
    times, stored = scalars(columns, f"/runs/long/{lay.SUSPENSION.entity}")
    assert len(times) <= 2 * th.MAX_BUCKETS_PER_RUN + 2  # one column: two per bucket
    assert len(times) < len(run) / 3
    truth = 1e3 * (run.zs - run.zu)[:, 0]
    # every stored sample is one of the run's, and its extrema are all there
    index = np.searchsorted(sim_time_ns(run.t), times)
    np.testing.assert_array_equal(stored[:, 0], truth[index])
    assert stored.max() == truth.max() and stored.min() == truth.min()
