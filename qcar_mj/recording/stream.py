"""Rerun recordings of runs: whole trajectories or streamed blocks, one ``.rrd`` file.

A `Recording` wraps one `rerun.RecordingStream` (never Rerun's global stream) that writes
a file, or feeds a live viewer (``spawn=True``). Each run goes under its own entity root
``runs/<run_path>`` (e.g. ``runs/paper-1/smc``); `qcar_mj.recording.layout` says what is
written where and holds the three stored layouts (``layout="single"``, ``"study"``,
``"validation"``). Per run::

    runs/<run>/<series>            Scalars (n, C): one quantity, one column per corner
                                   (`layout.SERIES`: deflections and displacements in mm,
                                   acceleration m/s², forces N, delay ms)
    runs/<run>/chassis_heave       Scalars (n, 1), mm; chassis_angles (n, D - 1), rad
    runs/<run>/controller/<unit>   Scalars: the controller's internals of that unit
    runs/<run>/validation/...      MuJoCo − SciPy differences (positions nm, angles nrad)
    runs/<run>/status              TextLog: "started", and how the run ended, with its
                                   level (the run's verdict: INFO kept stability, WARN
                                   growing, ERROR unbounded, diverged or stopped)
    runs/<run>/context             TextDocument (static): parameters, road, delay, ...
    runs/<run>/metrics             TextDocument (static): the run's metrics with units
    runs/<run>/scene/...           3D (`qcar_mj.recording.scene`)
    summary/...                    TextDocuments about several runs (tables, claims, ...)

All time series are on the ``sim_time`` timeline (a duration, t rounded to whole
nanoseconds: `sim_time_ns`) and are written with ``send_columns``, one call per entity per
block, never one ``log`` call per sample. ``sample_rate_hz`` (optional) keeps only the
samples on that rate's grid (a study's many runs need not carry 1 kHz to the viewer); the
3D scene is written at its own frame rate. The stream's ``log_time`` and ``log_tick``
timelines are off.

Failure safety: `Recording` closes its file in ``finally``, and a run that raises
part-way leaves a valid file holding everything up to the failure and a ``status`` entry
saying what stopped it (`record_run`, or `RunStream` as a context manager, or
`RunStream.fail`). Streamed blocks are sent and flushed as they arrive, at most one send
per `SEND_INTERVAL_S` of wall time; a process killed hard (SIGKILL, power loss) keeps the
data sent so far but has no RRD footer: the viewer opens it, and ``rerun rrd verify
--check-footers false`` accepts it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import re
import shutil
import time
import uuid
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import mujoco
import numpy as np
import rerun as rr

from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.analysis.verdict import Verdict
from qcar_mj.errors import InputError, OutputError
from qcar_mj.inputs.tracks import CornerRoads
from qcar_mj.outputs import temporary_path
from qcar_mj.recording import layout as lay
from qcar_mj.recording.content import context_markdown, format_value, metrics_markdown
from qcar_mj.recording.file_pump import FilePump, pipes_available
from qcar_mj.recording.layout import (
    ANGLES,
    CONTROLLER_ROOT,
    HEAVE,
    RUNS_ROOT,
    SERIES,
    SUMMARY_ROOT,
    TIMELINE,
    VALIDATION_ANGLES,
    VALIDATION_CORNERS,
    VALIDATION_POSITIONS,
    RunLayout,
    Series,
    unit_slug,
)
from qcar_mj.recording.scene import RoadDrawing, SceneGeometry, log_static_scene, send_scene
from qcar_mj.recording.viewer import spawn_viewer
from qcar_mj.sim.simulate import SimulationError, SimulationInterrupted
from qcar_mj.version import __version__

#: Run paths: parts without '/' or control characters, joined by '/'; each part is made
#: entity-safe by `entity_part` (spaces and non-ASCII names are fine).
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")
#: Streaming: blocks arriving sooner than this after the previous send (wall-clock s)
#: wait and go out with the next one, so that the cost of recording does not grow with
#: the caller's block size; a killed process loses at most this much wall time of data.
SEND_INTERVAL_S = 0.1
#: Longest wait for a live viewer to take the data at a flush (s).
LIVE_FLUSH_TIMEOUT_S = 1.0
#: Longest wait for the file writer at a flush (s): a local disk takes milliseconds.
FILE_FLUSH_TIMEOUT_S = 10.0
#: Less free space than this (bytes) after a failed write is reported as a full disk.
FULL_DISK_BYTES = 1 << 20
#: Status-text levels.
LEVEL_INFO, LEVEL_WARN, LEVEL_ERROR = "INFO", "WARN", "ERROR"
#: Colours (RGB) of the runs of a study, by controller, and of corners in a single run.
RUN_COLOURS = {
    "smc": (230, 85, 75),
    "hinf": (80, 145, 240),
    "lqr": (95, 200, 110),
    "skyhook": (240, 180, 60),
    "passive": (185, 185, 195),
}
EXTRA_COLOURS = ((190, 110, 230), (70, 210, 210), (240, 120, 190), (150, 150, 90))
CORNER_COLOURS = ((80, 145, 240), (240, 180, 60), (95, 200, 110), (230, 85, 75))
#: Colours of the quantities that share a view in a one-corner run.
QUANTITY_COLOURS = {
    "force_command": (240, 180, 60),
    "force_applied": (80, 145, 240),
    "road": (200, 175, 120),
    "sprung_displacement": (80, 145, 240),
    "unsprung_displacement": (240, 120, 60),
}
LAYOUTS = ("single", "study", "validation")


def sim_time_ns(t_s: np.ndarray) -> np.ndarray:
    """The ``sim_time`` values (int64 ns) written for sample times ``t_s`` (s), shape (n,).

    Rounded to the nearest nanosecond; Rerun's own float conversion truncates, which
    would put t = 0.003 s at 2 999 999 ns.
    """
    return np.round(np.asarray(t_s, dtype=float) * lay.NS_PER_S).astype(np.int64)


def entity_part(name: str) -> str:
    """An entity-path part for a name: Rerun's own escaping (spaces, non-ASCII are kept)."""
    return rr.escape_entity_path_part(name)


class Recording:
    """One Rerun recording: a ``.rrd`` file, or a live viewer with ``spawn=True``.

    Use as a context manager; the file is flushed and closed on exit, also when the
    body raises (runs still open are then marked as stopped by that exception)::

        with Recording("out.rrd") as rec:
            rec.record_trajectory(trajectory, "bump/passive", metrics=metrics)

    Args:
        path: the ``.rrd`` file to write; None only with ``spawn=True``.
        spawn: start a live viewer and stream to it (as well as to ``path``, if given).
        layout: ``"single"``, ``"study"`` or ``"validation"`` (`qcar_mj.recording.layout`).
        scene: the 3D drawing (its ``motion_scale`` exaggerates the motion).
        sample_rate_hz: keep only the samples on this rate's grid; None keeps all.
        application_id, recording_name, recording_id: Rerun's names for the recording.

    Raises:
        InputError: no path and no spawn, a path that does not end in ``.rrd``, a bad
            layout or rate.
        ViewerError: ``spawn=True`` and the viewer cannot be started.
    """

    def __init__(
        self,
        path: str | Path | None,
        *,
        spawn: bool = False,
        layout: str = "single",
        scene: SceneGeometry | None = None,
        sample_rate_hz: float | None = None,
        application_id: str = "qcar_mj",
        recording_name: str | None = None,
        recording_id: str | None = None,
    ) -> None:
        if path is None and not spawn:
            raise InputError("a recording needs a .rrd path or spawn=True")
        self.path = Path(path) if path is not None else None
        if self.path is not None and self.path.suffix != ".rrd":
            raise InputError(f"recording file must end in .rrd: {self.path}")
        if layout not in LAYOUTS:
            raise InputError(
                f"recording layout must be one of {', '.join(LAYOUTS)}, got {layout!r}"
            )
        if sample_rate_hz is not None and not (
            math.isfinite(sample_rate_hz) and sample_rate_hz > 0
        ):
            raise InputError(f"recording sample_rate_hz must be > 0, got {sample_rate_hz!r}")
        self.layout = layout
        #: the tab a study or validation layout shows first (0: its summary)
        self.active_tab = 0
        self.scene = scene or SceneGeometry()
        self.sample_rate_hz = sample_rate_hz
        self._runs: dict[str, RunLayout] = {}
        self._streams: dict[str, RunStream] = {}
        self._open_streams: list[RunStream] = []
        self._metrics: dict[str, dict[str, Mapping[str, Any]]] = {}
        self._data_ranges: dict[tuple[str, str], tuple[float, float]] = {}
        self._groups_sent: set[str] | None = None
        self._blueprint_sent: tuple | None = None
        #: the corners of the largest vehicle seen: the 3D views are sized for it
        self._widest: tuple[tuple[str, float, float], ...] = (("", 0.0, 0.0),)
        self._closed = False
        self.rerun_stream = rr.RecordingStream(
            application_id, recording_id=recording_id or str(uuid.uuid4())
        )
        self.rerun_stream.set_log_time_enabled(False)
        self.rerun_stream.set_log_tick_enabled(False)
        self._live = spawn
        self._live_lost = False
        sinks = []
        if spawn:
            spawn_viewer(self.rerun_stream)
            sinks.append(rr.GrpcSink())
        #: why the file could not be written (disk full, ...), or None: the recording
        #: then stops writing, the run goes on, and `close` raises `OutputError`
        self.failure: str | None = None
        self._writing: Path | None = None
        #: the thread that writes the file from Rerun's pipe (`file_pump`: Rerun's own
        #: writer hangs after a failed write), or None where there are no named pipes
        self._pump: FilePump | None = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # written under a temporary name, renamed at `close` (`qcar_mj.outputs`)
            self._writing = temporary_path(self.path)
            if pipes_available():
                try:
                    self._pump = FilePump(self._writing)
                except OSError as exc:
                    raise OutputError(
                        f"recording {self.path} not written: {exc.strerror or exc}"
                    ) from None
                sinks.append(rr.FileSink(self._pump.pipe))
            else:
                sinks.append(rr.FileSink(self._writing))
        self.rerun_stream.set_sinks(*sinks, default_blueprint=self._blueprint())
        if recording_name is not None:
            self.rerun_stream.send_recording_name(recording_name)
        self.rerun_stream.send_property(
            "qcar_mj",
            rr.AnyValues(
                qcar_mj_version=__version__,
                mujoco_version=mujoco.__version__,
                rerun_version=rr.__version__,
            ),
        )
        self.rerun_stream.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    # -- context manager -----------------------------------------------------------------

    def __enter__(self) -> Recording:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close(None if exc is None else _failure_message(exc))

    # -- runs ----------------------------------------------------------------------------

    @property
    def runs(self) -> tuple[str, ...]:
        """Run paths in this recording, in the order they were added."""
        return tuple(self._runs)

    @property
    def series(self) -> tuple[Series, ...]:
        """What each run records: everything, or in a study the paper's four figures
        (a study's views show only those, and 30 runs of everything load slowly)."""
        return lay.PAPER_FIGURE_SERIES if self.layout == "study" else SERIES

    def stream(
        self,
        run_path: str = "run",
        metadata: Mapping[str, Any] | None = None,
        *,
        label: str | None = None,
        group: str = "",
        scenario_text: str | None = None,
        roads: CornerRoads | None = None,
        send_interval_s: float = SEND_INTERVAL_S,
    ) -> RunStream:
        """Start a run whose samples arrive in blocks (`RunStream.on_block`).

        Args:
            run_path: where the run goes, under ``runs/`` (e.g. ``"paper-1/smc"``); its
                parts may hold spaces or non-ASCII characters.
            metadata: the run's provenance (a `Trajectory.metadata`); None takes the
                first block's.
            label: what names the run's series in a view shared by several runs (default
                the last part of the path, e.g. the controller).
            group: the tab of a study (the scenario), or empty.
            scenario_text: the scenario file, stored verbatim in the run's context.
            roads: the road under each corner, for drawing the road profile in 3D.
            send_interval_s: shortest wall-clock time between two sends (s).

        Raises:
            InputError: a malformed or already used run path.
        """
        self._check_open()
        entity_path = _check_run_path(run_path)
        if run_path in self._runs:
            raise InputError(f"run '{run_path}' is already in this recording")
        label = label or run_path.rsplit("/", 1)[-1]
        lane = sum(1 for r in self._runs.values() if r.group == group)
        self._runs[run_path] = RunLayout(
            label=label, group=group, lane=lane, name=run_path, entity_path=entity_path
        )
        run = RunStream(self, run_path, metadata, scenario_text, roads, send_interval_s)
        self._streams[run_path] = run
        self._open_streams.append(run)
        self._send_blueprint()
        return run

    def record_trajectory(
        self,
        trajectory: Trajectory,
        run_path: str = "run",
        *,
        label: str | None = None,
        group: str = "",
        metrics: Mapping[str, Any] | None = None,
        scenario_text: str | None = None,
        validation: Mapping[str, np.ndarray] | None = None,
        roads: CornerRoads | None = None,
        status: str | None = None,
        level: str | None = None,
    ) -> None:
        """Record a whole run (its status included) under ``runs/<run_path>``.

        ``validation``: MuJoCo − SciPy differences
        (`qcar_mj.reference.differences.validation_differences`); ``status``
        and ``level`` as in `RunStream.close`. Other arguments as `stream`.
        """
        run = self.stream(
            run_path,
            trajectory.metadata,
            label=label,
            group=group,
            scenario_text=scenario_text,
            roads=roads,
        )
        run.on_block(trajectory)
        if validation:
            self.record_validation(run_path, validation, trajectory.t)
        if metrics is not None:
            self.record_metrics(run_path, metrics)
        run.close(status or trajectory.status, level=level)

    def record_validation(
        self, run_path: str, differences: Mapping[str, np.ndarray], t_s: np.ndarray
    ) -> None:
        """Record MuJoCo − SciPy differences of a run at times ``t_s`` (s), shape (n,).

        ``differences``: ``zs``, ``zu`` (n, C) or (n,) in m, and ``pitch``, ``roll`` (n,)
        in rad where the vehicle has them
        (`qcar_mj.reference.differences.validation_differences`).
        """
        self._check_open()
        if self.failure is not None:  # the file cannot be written: stop sending
            return
        layout = self._layout(run_path)
        root = f"{RUNS_ROOT}/{layout.entity_path}"
        t_s = np.asarray(t_s, dtype=float)
        corners = self._corner_names(run_path)
        index = [_time_column(t_s)]
        stream = self.rerun_stream
        signed, signed_names, worst, worst_names = [], [], [], []
        for key, symbol in (("zs", "z_s"), ("zu", "z_u")):
            if key in differences:
                table = np.asarray(differences[key], dtype=float).reshape(len(t_s), -1)
                signed.append(table)
                signed_names += [
                    _name(f"Δ{symbol}", c, "", VALIDATION_POSITIONS.unit)
                    for c in corners[: table.shape[1]]
                ]
                worst.append(np.max(np.abs(table), axis=1))
                worst_names.append(f"max over corners |Δ{symbol}| ({VALIDATION_POSITIONS.unit})")
        if not signed:
            return

        def send(series: Series, names: list[str], table: np.ndarray) -> None:
            entity = f"{root}/{series.entity}"
            stream.log(
                entity, rr.SeriesLines(names=names, colors=_palette(len(names))), static=True
            )
            stream.send_columns(
                entity, indexes=index, columns=rr.Scalars.columns(scalars=series.factor * table)
            )

        if len(signed_names) == len(signed):  # one corner: its signed differences
            send(VALIDATION_POSITIONS, signed_names, np.column_stack(signed))
        else:
            send(VALIDATION_POSITIONS, worst_names, np.column_stack(worst))
            send(VALIDATION_CORNERS, signed_names, np.hstack(signed))
            layout.has_validation_corners = True
        angles = [k for k in ("pitch", "roll") if k in differences]
        if angles:
            stream.log(
                f"{root}/{VALIDATION_ANGLES.entity}",
                rr.SeriesLines(
                    names=[f"Δ{a} ({VALIDATION_ANGLES.unit})" for a in angles],
                    colors=_palette(len(angles)),
                ),
                static=True,
            )
            stream.send_columns(
                f"{root}/{VALIDATION_ANGLES.entity}",
                indexes=index,
                columns=rr.Scalars.columns(
                    scalars=VALIDATION_ANGLES.factor
                    * np.column_stack([differences[a] for a in angles])
                ),
            )
            layout.has_validation_angles = True
        layout.has_validation = True
        self._flush()
        self._send_blueprint()

    def record_metrics(self, run_path: str, metrics: Mapping[str, Any]) -> None:
        """Record a run's metrics (``runs/<run>/metrics``) and add its column to its
        group's table (``summary/metrics/<group>``)."""
        from qcar_mj.analysis.metrics import metric_unit

        self._check_open()
        if self.failure is not None:  # the file cannot be written: stop sending
            return
        layout = self._layout(run_path)
        by_run = self._metrics.setdefault(layout.group, {})
        by_run[layout.label] = dict(metrics)
        self.rerun_stream.log(
            f"{RUNS_ROOT}/{layout.entity_path}/metrics",
            rr.TextDocument(
                metrics_markdown(f"Metrics of `{run_path}`", {layout.label: metrics}, metric_unit),
                media_type=rr.MediaType.MARKDOWN,
            ),
            static=True,
        )
        title = f"Metrics, {layout.group}" if layout.group else "Metrics"
        self.rerun_stream.log(
            f"{SUMMARY_ROOT}/metrics/{entity_part(layout.group or 'all')}",
            rr.TextDocument(
                metrics_markdown(title, by_run, metric_unit), media_type=rr.MediaType.MARKDOWN
            ),
            static=True,
        )
        self._flush()

    def record_document(self, name: str, markdown: str) -> None:
        """A static markdown document at ``summary/<name>`` (the study's and the
        validation's summaries: ``tables``, ``claims``, ``lyapunov``, ``validation``)."""
        self._check_open()
        if self.failure is not None:  # the file cannot be written: stop sending
            return
        self.rerun_stream.log(
            f"{SUMMARY_ROOT}/{name}",
            rr.TextDocument(markdown, media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
        self._flush()

    def mark_stability(self, run_path: str, stable: bool) -> None:
        """Whether a study's run kept stability: unstable runs leave the shared y range
        and get a view of their own."""
        self._layout(run_path).stable = stable
        self._send_blueprint()

    # -- closing -------------------------------------------------------------------------

    def close(self, reason: str | None = None) -> None:
        """Flush and disconnect; runs still streaming are marked as stopped.

        Args:
            reason: what stopped the still-open runs (default: "recording closed before
                the run ended"). Idempotent.
        """
        if self._closed:
            return
        try:
            for run in list(self._open_streams):
                run.fail(reason or "recording closed before the run ended")
        finally:
            self._closed = True
            try:
                self._send_blueprint(force=True)
                self._flush()
            finally:
                self.rerun_stream.disconnect()
                self._join_pump()
                self._finish_file()
        if self.failure is not None and reason is None:
            raise OutputError(self.failure)

    def _join_pump(self) -> None:
        """Wait for the file's writer thread to write the end of the stream."""
        if self._pump is None:
            return
        if not self._pump.join(FILE_FLUSH_TIMEOUT_S) and self.failure is None:
            self._writing_failed(f"the file was not finished within {FILE_FLUSH_TIMEOUT_S} s")
        self._check_pump()

    def _check_pump(self) -> None:
        if self._pump is not None and self._pump.error is not None and self.failure is None:
            self._writing_failed(self._pump.error.strerror or str(self._pump.error))

    def _finish_file(self) -> None:
        """Rename the complete file over the target, or remove what a failed write left."""
        if self._writing is None:
            return
        if self.failure is not None:
            with contextlib.suppress(OSError):
                self._writing.unlink()
            return
        try:
            os.replace(self._writing, self.path)
        except OSError as exc:
            self.failure = f"recording {self.path} not written: {exc.strerror or exc}"

    @property
    def closed(self) -> bool:
        return self._closed

    # -- internals -----------------------------------------------------------------------

    def _flush(self) -> None:
        """Flush every sink, never for longer than a timeout.

        A live viewer that stops answering is warned about once and no longer waited for
        (the file, if any, keeps being written). A file that cannot be written (its
        writer stopped: disk full, file system gone; or a flush that timed out) sets
        `failure`: nothing more is sent, and the run goes on.
        """
        self._check_pump()
        if self.failure is not None or (self._live and self._live_lost):
            return
        timeout_s = LIVE_FLUSH_TIMEOUT_S if self._live else FILE_FLUSH_TIMEOUT_S
        try:
            self.rerun_stream.flush(timeout_sec=timeout_s)
        except RuntimeError as exc:
            if self._live and "File-writer" not in str(exc):
                self._live_lost = True
                warnings.warn(f"the Rerun viewer is not receiving data: {exc}", stacklevel=3)
            else:
                self._writing_failed(str(exc))

    def _writing_failed(self, error: str) -> None:
        reason = error
        if self.path is not None:
            with contextlib.suppress(OSError):
                if shutil.disk_usage(self.path.parent).free < FULL_DISK_BYTES:
                    reason = "no space left on the device"
        self.failure = f"recording {self.path} not written: {reason}"

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the recording is closed")

    def _layout(self, run_path: str) -> RunLayout:
        try:
            return self._runs[run_path]
        except KeyError:
            raise InputError(f"run '{run_path}' is not in this recording") from None

    def _corner_names(self, run_path: str) -> tuple[str, ...]:
        stream = self._streams.get(run_path)
        return stream.corner_names if stream is not None else ("",)

    def _blueprint(self) -> Any:
        runs = {r.entity_path: r for r in self._runs.values()}

        def extent(n: int) -> lay.Extent:
            return self.scene.lanes_extent_m(n, self._widest)

        if self.layout == "study":
            sizes: dict[str, int] = {}
            for r in runs.values():
                sizes[r.group] = sizes.get(r.group, 0) + 1
            extents = {group: extent(n) for group, n in sizes.items()}
            return lay.study_blueprint(runs, self._group_y_ranges(), extents, self.active_tab)
        if self.layout == "validation":
            return lay.validation_blueprint(runs, extent(len(runs)), self.active_tab)
        path = next(iter(runs), "run")
        layout = runs.get(path, RunLayout(label=path))
        return lay.single_run_blueprint(path, layout, extent(1))

    def _send_blueprint(self, force: bool = False) -> None:
        if self.failure is not None:
            return
        # A study's blueprint grows with every run and weighs ~100 kB: it is sent when a
        # new tab (scenario) opens and at the close, not after every run.
        if self.layout == "study" and not force:
            groups = {r.group for r in self._runs.values()}
            if groups == self._groups_sent:
                return
            self._groups_sent = groups
        # Building one costs ~4 ms: a layout that has not changed is not sent again.
        key = (
            tuple(dataclasses.astuple(r) for r in self._runs.values()),
            self._widest,
            tuple(sorted(self._group_y_ranges().items())) if self.layout == "study" else (),
        )
        if key == self._blueprint_sent:
            return
        self._blueprint_sent = key
        self.rerun_stream.send_blueprint(self._blueprint(), make_active=True, make_default=True)

    def _widen(self, run_path: str, entity: str, values: np.ndarray) -> None:
        """Grow a run's data range of one series (the blueprint's y ranges come from the
        stable runs' ranges)."""
        finite = values[np.isfinite(values)]
        if not finite.size:
            return
        lo, hi = float(finite.min()), float(finite.max())
        old = self._data_ranges.get((run_path, entity))
        if old is not None:
            lo, hi = min(lo, old[0]), max(hi, old[1])
        self._data_ranges[(run_path, entity)] = (lo, hi)

    def _group_y_ranges(self) -> dict[tuple[str, str], tuple[float, float]]:
        """(group, series) -> the y range of the group's stable runs, rounded out to 1, 2
        or 5 × 10^k (the viewer labels its axis at round values)."""
        out: dict[tuple[str, str], tuple[float, float]] = {}
        for (run_path, entity), (lo, hi) in self._data_ranges.items():
            layout = self._runs.get(run_path)
            if layout is None or not layout.stable:
                continue
            key = (layout.group, entity)
            if key in out:
                lo, hi = min(lo, out[key][0]), max(hi, out[key][1])
            out[key] = (lo, hi)
        return {key: (-_nice(-lo), _nice(hi)) for key, (lo, hi) in out.items()}

    def _stream_closed(self, run: RunStream) -> None:
        if run in self._open_streams:
            self._open_streams.remove(run)


class RunStream:
    """One run being recorded block by block; get one from `Recording.stream`.

    ``on_block`` matches `qcar_mj.sim.simulate.simulate`'s ``on_block``. End the run with
    `close` (it ended, its status taken from the last block) or `fail` (it was stopped).
    As a context manager it does either, and lets the exception propagate.
    """

    def __init__(
        self,
        recording: Recording,
        run_path: str,
        metadata: Mapping[str, Any] | None,
        scenario_text: str | None,
        roads: CornerRoads | None,
        send_interval_s: float,
    ) -> None:
        self.recording = recording
        self.run_path = run_path
        self.root = f"{RUNS_ROOT}/{recording._runs[run_path].entity_path}"
        self.layout = recording._runs[run_path]
        self._metadata = metadata
        self._scenario_text = scenario_text
        self._roads = roads
        self._internal_names: tuple[str, ...] | None = None
        self._n_samples = 0
        self._t_first_s: float | None = None
        self._t_last_s: float | None = None
        self._last_status: str | None = None
        self._closed = False
        self.send_interval_s = send_interval_s
        self._pending: list[Trajectory] = []
        self._last_send_s = -math.inf
        self._next_frame_s = -math.inf
        self.corner_names: tuple[str, ...] = ("",)
        self._corners: tuple[tuple[str, float, float], ...] = ()
        self._road_drawing: RoadDrawing | None = None
        self._internal_groups: dict[str, list[str]] = {}

    def __enter__(self) -> RunStream:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._closed:
            return
        if exc is None:
            self.close()
        else:
            self.fail(_failure_message(exc))

    @property
    def n_samples(self) -> int:
        """Samples handed to the run so far (before any thinning to ``sample_rate_hz``)."""
        return self._n_samples

    @property
    def closed(self) -> bool:
        return self._closed

    def on_block(self, block: Trajectory) -> None:
        """Record the next samples of the run (a `Trajectory` of n >= 0 samples).

        The samples are sent (one ``send_columns`` call per entity) and flushed, so that
        a crash leaves them on disk, unless the previous send was less than
        ``send_interval_s`` ago: then they wait for the next block, `close` or `fail`.
        """
        if self._closed:
            raise RuntimeError(f"run '{self.run_path}' is closed")
        self._last_status = block.status
        if self._t_last_s is not None and len(block) and block.t[0] <= self._t_last_s:
            # Samples handed over again (simulate re-sends a block whose on_block call
            # was interrupted by Ctrl-C): they are already pending or sent.
            block = block.take(block.t > self._t_last_s)
        if len(block) == 0:
            return
        if self._t_first_s is None:
            self._start(block)
        if tuple(block.internals) != self._internal_names:
            raise ValueError(
                f"run '{self.run_path}': internal signals changed from "
                f"{self._internal_names} to {tuple(block.internals)}"
            )
        self._pending.append(block)
        self._n_samples += len(block)
        self._t_last_s = float(block.t[-1])
        if time.perf_counter() - self._last_send_s >= self.send_interval_s:
            self._send_pending()

    def _send_pending(self) -> None:
        if not self._pending:
            return
        if self.recording.failure is not None:  # nothing more reaches the file
            self._pending.clear()
            return
        block = (
            self._pending[0] if len(self._pending) == 1 else Trajectory.concatenate(self._pending)
        )
        self._send(block)  # if interrupted, the samples stay pending and are sent again
        self._pending.clear()
        self.recording._flush()
        self._last_send_s = time.perf_counter()

    def _thin(self, block: Trajectory) -> Trajectory:
        rate = self.recording.sample_rate_hz
        if rate is None or len(block) == 0:
            return block
        k = np.round(block.t * rate)
        keep = np.abs(block.t * rate - k) <= 1e-6  # samples on the rate's grid
        return block.take(keep)

    def _send(self, block: Trajectory) -> None:
        """Every time series and 3D animation of ``block``, one call per entity."""
        rec, stream, root = self.recording, self.recording.rerun_stream, self.root
        kept = self._thin(block)
        if len(kept):
            index = [_time_column(kept.t)]
            b = kept
            values = {
                lay.SUSPENSION: b.zs - b.zu,
                lay.TYRE: b.zu - b.zr,
                lay.ACCELERATION: b.zs_ddot,
                lay.FORCE_APPLIED: b.u_applied,
                lay.FORCE_COMMAND: b.u,
                lay.FORCE_LIMITED: b.u_limited,
                lay.DISTURBANCE: b.disturbance,
                lay.ROAD: b.zr,
                lay.SPRUNG: b.zs,
                lay.UNSPRUNG: b.zu,
                lay.DELAY: b.delay,
            }
            for series, si in values.items():
                if series not in rec.series:
                    continue
                table = si * series.factor if series.factor != 1.0 else si
                stream.send_columns(
                    f"{root}/{series.entity}",
                    indexes=index,
                    columns=rr.Scalars.columns(scalars=table),
                )
                if rec.layout == "study":  # only a study's blueprint reads the ranges
                    rec._widen(self.run_path, series.entity, table)
            if len(b.dofs) > 1:
                stream.send_columns(
                    f"{root}/{HEAVE.entity}",
                    indexes=index,
                    columns=rr.Scalars.columns(scalars=HEAVE.factor * b.q[:, :1]),
                )
                stream.send_columns(
                    f"{root}/{ANGLES.entity}",
                    indexes=index,
                    columns=rr.Scalars.columns(scalars=b.q[:, 1:]),
                )
            for unit, names in self._internal_groups.items():
                table = np.hstack([b.internals[name] for name in names])
                stream.send_columns(
                    f"{root}/{CONTROLLER_ROOT}/{unit_slug(unit)}",
                    indexes=index,
                    columns=rr.Scalars.columns(scalars=table),
                )
        # 3D frames at the scene's own rate
        frame_dt = 1.0 / rec.scene.frame_rate_hz
        pick = []
        for i, t in enumerate(block.t):
            if t >= self._next_frame_s - 1e-9:
                pick.append(i)
                self._next_frame_s = t + frame_dt
        if not pick:
            return
        f = block.take(np.array(pick))
        dofs = f.dofs
        zeros = np.zeros(len(f))
        frames = {
            "t": f.t,
            "heave": f.q[:, 0],
            "pitch": f.q[:, dofs.index("pitch")] if "pitch" in dofs else zeros,
            "roll": f.q[:, dofs.index("roll")] if "roll" in dofs else zeros,
            "zs": f.zs,
            "zu": f.zu,
            "zr": f.zr,
            "u_applied": f.u_applied,
        }
        send_scene(
            stream, root, [_time_column(f.t)], rec.scene, self._corners, frames, self._road_drawing
        )

    def record_metrics(self, metrics: Mapping[str, Any]) -> None:
        """`Recording.record_metrics` for this run."""
        self.recording.record_metrics(self.run_path, metrics)

    def record_validation(self, differences: Mapping[str, np.ndarray], t_s: np.ndarray) -> None:
        """`Recording.record_validation` for this run."""
        self.recording.record_validation(self.run_path, differences, t_s)

    def close(self, status: str | None = None, *, level: str | None = None,
              verdict: Verdict | None = None) -> None:  # fmt: skip
        """End the run: log how it ended and flush.

        With ``verdict`` (`qcar_mj.analysis.verdict.Verdict`) the entry is the verdict in
        its words at its level (INFO kept stability, WARN growing, ERROR the rest).
        Without, the status (default: the last block's): ``"completed"`` as INFO unless
        ``level`` says otherwise; anything else (a block still ``"running"``, a failure
        message) as WARN or ERROR.
        """
        if self._closed:
            return
        if verdict is not None:
            self._finish(f"{verdict}: {self._describe_samples()}", verdict.level)
            return
        status = status or self._last_status or "completed"
        if status.startswith("completed"):
            self._finish(f"{status}: {self._describe_samples()}", level or LEVEL_INFO)
        elif status == "running":
            self._finish(
                f"stopped: recording ended before the run did ({self._describe_samples()})",
                LEVEL_WARN,
            )
        else:
            self._finish(f"stopped: {status} ({self._describe_samples()})", level or LEVEL_ERROR)

    def fail(self, message: str) -> None:
        """End the run as stopped by ``message`` (e.g. the exception's text) and flush."""
        if self._closed:
            return
        self._finish(f"stopped: {message} ({self._describe_samples()})", LEVEL_ERROR)

    # -- internals -----------------------------------------------------------------------

    def _describe_samples(self) -> str:
        if self._t_first_s is None:
            return "no samples recorded"
        return f"{self._n_samples} samples, t = {self._t_first_s:.6g} .. {self._t_last_s:.6g} s"

    def _finish(self, text: str, level: str) -> None:
        recording = self.recording
        try:
            if not recording.closed:
                self._send_pending()
                t = self._t_last_s if self._t_last_s is not None else 0.0
                self._log_status(t, text, level)
                recording._flush()
        finally:
            self._closed = True
            recording._stream_closed(self)
            if not recording.closed:
                recording._send_blueprint()

    def _log_status(self, t_s: float, text: str, level: str) -> None:
        if self.recording.failure is not None:
            return
        self.recording.rerun_stream.send_columns(
            f"{self.root}/status",
            indexes=[_time_column(np.array([t_s]))],
            columns=rr.TextLog.columns(text=[text], level=[level]),
        )

    def _start(self, block: Trajectory) -> None:
        """Static content, written with the first samples."""
        rec, stream, root = self.recording, self.recording.rerun_stream, self.root
        self._internal_names = tuple(block.internals)
        self._t_first_s = float(block.t[0])
        metadata = self._metadata if self._metadata is not None else block.metadata
        positions = metadata.get("geometry", {})
        several = block.n_corners > 1
        self.corner_names = block.corners if several else ("",)
        self._corners = tuple(
            (
                f"_{entity_part(c)}" if several else "",
                float(positions.get(c, {}).get("x_m", 0.0)),
                float(positions.get(c, {}).get("y_m", 0.0)),
            )
            for c in block.corners
        )
        self._road_drawing = (
            RoadDrawing.from_corner_roads(self._roads, self._corners)
            if self._roads is not None
            else None
        )
        label = self.layout.label if rec.layout != "single" else ""
        for series in rec.series:
            stream.log(f"{root}/{series.entity}", self._lines(series, label), static=True)
        if len(block.dofs) > 1:
            stream.log(
                f"{root}/{HEAVE.entity}",
                rr.SeriesLines(
                    names=[_name("heave z", "", label, HEAVE.unit)], colors=[CORNER_COLOURS[0]]
                ),
                static=True,
            )
            angles = [
                _name(f"{d} {'θ' if d == 'pitch' else 'φ'}", "", label, "rad")
                for d in block.dofs[1:]
            ]
            stream.log(
                f"{root}/{ANGLES.entity}",
                rr.SeriesLines(names=angles, colors=CORNER_COLOURS[: len(angles)]),
                static=True,
            )
            self.layout.has_chassis_angles = True
        units = dict(metadata.get("internal_units", {}))
        groups: dict[str, list[str]] = {}
        for name in self._internal_names if rec.layout != "study" else ():
            groups.setdefault(units.get(name, "no unit given"), []).append(name)
        self._internal_groups = groups
        for unit, names in groups.items():
            labels = [_name(n, c, label, unit) for n in names for c in self.corner_names]
            stream.log(
                f"{root}/{CONTROLLER_ROOT}/{unit_slug(unit)}",
                rr.SeriesLines(names=labels, colors=_palette(len(labels))),
                static=True,
            )
        self.layout.controller_units = tuple(groups)
        if rec.scene.half_size_m(self._corners)[0] > rec.scene.half_size_m(rec._widest)[0]:
            rec._widest = self._corners
        stream.log(
            f"{root}/context",
            rr.TextDocument(
                context_markdown(self.run_path, metadata, self._scenario_text),
                media_type=rr.MediaType.MARKDOWN,
            ),
            static=True,
        )
        log_static_scene(
            stream,
            root,
            rec.scene,
            self._corners,
            self.layout.label,
            rec.scene.lane_position_m(self.layout.lane),
        )
        self._log_status(self._t_first_s, "started", LEVEL_INFO)
        rec._send_blueprint()

    def _lines(self, series: Series, label: str) -> rr.SeriesLines:
        """Names and colours of a series' columns: corners in a single run, the run's
        controller colour in a study."""
        corners = self.corner_names
        names = [_name(series.symbol, c, label, series.unit) for c in corners]
        rec = self.recording
        if rec.layout == "study":
            colour = (
                RUN_COLOURS.get(self.layout.label)
                or EXTRA_COLOURS[self.layout.lane % len(EXTRA_COLOURS)]
            )
            colours = [colour] * len(corners)
        elif len(corners) == 1 and series.entity in QUANTITY_COLOURS:
            colours = [QUANTITY_COLOURS[series.entity]]
        else:
            colours = _palette(len(corners))
        return rr.SeriesLines(names=names, colors=colours)


def record_run(
    recording: Recording,
    run_path: str,
    run: Callable[[Callable[[Trajectory], None]], Trajectory],
    **stream_kwargs: Any,
) -> Trajectory:
    """Stream a simulation into ``recording`` and mark how it ended.

    ``run`` is called with the ``on_block`` callable to hand to `simulate`, e.g.
    ``record_run(rec, "bump/smc", lambda on_block: simulate(..., on_block=on_block))``.
    If it raises (`DivergenceError`, `SimulationError`, `SimulationInterrupted`, or
    anything else), the run's status entry says what stopped it, the file stays valid,
    and the exception propagates. ``stream_kwargs`` go to `Recording.stream`.
    """
    with recording.stream(run_path, **stream_kwargs) as stream:
        return run(stream.on_block)


# -- helpers -------------------------------------------------------------------------------


def _name(symbol: str, corner: str, label: str, unit: str) -> str:
    """A series name: symbol, corner, run label, unit — those that are given."""
    parts = [p for p in (symbol, corner, label) if p]
    return f"{' '.join(parts)} ({unit})"


def _nice(value: float) -> float:
    """The smallest 1, 2 or 5 × 10^k at or above ``value`` (0 stays 0; negatives go
    towards 0: -_nice(-lo) is a lower bound)."""
    if value <= 0.0:
        return 0.0 if value == 0.0 else -_floor_nice(-value)
    k = math.floor(math.log10(value))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10.0**k >= value * (1.0 - 1e-12):
            return m * 10.0**k
    return 10.0 ** (k + 1)


def _floor_nice(value: float) -> float:
    """The largest 1, 2 or 5 × 10^k at or below ``value`` > 0."""
    k = math.floor(math.log10(value))
    for m in (5.0, 2.0, 1.0):
        if m * 10.0**k <= value * (1.0 + 1e-12):
            return m * 10.0**k
    return 10.0 ** (k - 1)


def _palette(n: int) -> list[tuple[int, int, int]]:
    colours = list(CORNER_COLOURS) + list(EXTRA_COLOURS) + list(RUN_COLOURS.values())
    return [colours[i % len(colours)] for i in range(n)]


def _time_column(t_s: np.ndarray) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, duration=sim_time_ns(t_s).astype("timedelta64[ns]"))


def _check_run_path(run_path: str) -> str:
    """The entity path of a run path: parts separated by '/', none empty, no control
    characters; each escaped for Rerun."""
    if not isinstance(run_path, str) or not run_path or _CONTROL.search(run_path):
        raise InputError(
            f"bad run path {run_path!r}: a non-empty text without control "
            "characters, parts separated by '/' (e.g. 'paper-1/smc')"
        )
    parts = run_path.split("/")
    if any(not p.strip() for p in parts):
        raise InputError(f"bad run path {run_path!r}: an empty part between '/'")
    return "/".join(entity_part(p) for p in parts)


def _failure_message(exc: BaseException) -> str:
    """What stopped a run, from the exception that stopped it."""
    # SimulationError and SimulationInterrupted already say what and when.
    if isinstance(exc, SimulationError | SimulationInterrupted):
        return str(exc)
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted (KeyboardInterrupt)"
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


__all__ = [
    "LEVEL_ERROR",
    "LEVEL_INFO",
    "LEVEL_WARN",
    "Recording",
    "RunStream",
    "SceneGeometry",
    "entity_part",
    "format_value",
    "record_run",
    "sim_time_ns",
]
