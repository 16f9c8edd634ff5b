"""Rerun recordings of runs: whole trajectories or streamed blocks, one ``.rrd`` file.

A `Recording` wraps one `rerun.RecordingStream` (never Rerun's global stream) that writes
a file, or feeds a live viewer (``spawn=True``; `qcar_mj.recording.sinks`). Each run goes
under its own entity root ``runs/<run_path>`` (e.g. ``runs/paper-1/smc``) and is written
by a `qcar_mj.recording.run_stream.RunStream`; `qcar_mj.recording.layout` says what is
written where and holds the three stored layouts (``layout="single"``, ``"study"``,
``"validation"``), which the recording re-sends as runs are added (a study's shared y
ranges: `qcar_mj.recording.ranges`). Per run::

    runs/<run>/<series>            Scalars (n, C): one quantity, one column per corner
                                   (`layout.SERIES`: deflections and displacements in mm,
                                   acceleration m/s², forces N, delay ms)
    runs/<run>/chassis_heave       Scalars (n, 1), mm; chassis_angles (n, D - 1), rad
    runs/<run>/controller/<unit>   Scalars: the controller's internals of that unit, or
                                   controller/<unit>/<signal> where signals × corners
                                   exceed 4 (`layout.controller_entities`)
    runs/<run>/validation/...      MuJoCo − SciPy differences (positions nm, angles nrad)
    runs/<run>/status              TextLog: "started", and how the run ended, with its
                                   level (the run's verdict: INFO kept stability, WARN
                                   growing, ERROR unbounded, diverged or stopped)
    runs/<run>/context             TextDocument (static): parameters, road, delay, ...
    runs/<run>/metrics             TextDocument (static): the run's metrics with units
    runs/<run>/scene/...           3D (`qcar_mj.recording.scene`)
    summary/...                    TextDocuments about several runs (tables, claims, ...)

All time series are on the ``sim_time`` timeline (a duration, t rounded to whole
nanoseconds: `layout.sim_time_ns`) and are written with ``send_columns``, one call per
entity per block, never one ``log`` call per sample. ``sample_rate_hz`` (optional) keeps
only the samples on that rate's grid (a study's many runs need not carry 1 kHz to the
viewer); the 3D scene is written at its own frame rate. The stream's ``log_time`` and
``log_tick`` timelines are off.

Failure safety: `Recording` closes its file in ``finally``, and a run that raises
part-way leaves a valid file holding everything up to the failure and a ``status`` entry
saying what stopped it (`record_run`, or `RunStream` as a context manager, or
`RunStream.fail`). Streamed blocks are sent and flushed as they arrive, at most one send
per `run_stream.SEND_INTERVAL_S` of wall time; a process killed hard (SIGKILL, power
loss) keeps the data sent so far but has no RRD footer (`qcar_mj.recording.sinks`).
"""

from __future__ import annotations

import dataclasses
import math
import uuid
from collections.abc import Callable, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import mujoco
import numpy as np
import rerun as rr

from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.errors import InputError, OutputError
from qcar_mj.inputs.tracks import CornerRoads
from qcar_mj.recording import layout as lay
from qcar_mj.recording.content import metrics_markdown, window_phrase
from qcar_mj.recording.layout import (
    LAYOUTS,
    RUNS_ROOT,
    SERIES,
    SUMMARY_ROOT,
    VALIDATION_ANGLES,
    VALIDATION_CORNERS,
    VALIDATION_POSITIONS,
    VALIDATION_WHEEL_CORNERS,
    RunLayout,
    Series,
    entity_part,
    palette,
    run_entity_path,
    series_name,
    time_column,
)
from qcar_mj.recording.ranges import DataRanges
from qcar_mj.recording.run_stream import SEND_INTERVAL_S, RunStream, failure_message
from qcar_mj.recording.scene import SceneGeometry
from qcar_mj.recording.sinks import RecordingSinks
from qcar_mj.version import __version__

__all__ = ["Recording", "record_run"]


class Recording:
    """One Rerun recording: a ``.rrd`` file, or a live viewer with ``spawn=True``.

    Use as a context manager; the file is flushed and closed on exit, also when the
    body raises (runs still open are then marked as stopped by that exception)::

        with Recording("out.rrd") as rec:
            rec.record_trajectory(trajectory, "bump/passive", metrics=metrics)

    Parameters
    ----------
    path
        the ``.rrd`` file to write; None only with ``spawn=True``.
    spawn
        start a live viewer and stream to it (as well as to ``path``, if given).
    layout
        ``"single"``, ``"study"`` or ``"validation"`` (`qcar_mj.recording.layout`).
    scene
        the 3D drawing (its ``motion_scale`` exaggerates the motion).
    sample_rate_hz
        keep only the samples on this rate's grid (Hz); None keeps all.
    application_id, recording_name, recording_id
        Rerun's names for the recording.

    Raises
    ------
    InputError
        no path and no spawn, a path that does not end in ``.rrd``, a bad
        layout or rate.
    ViewerError
        ``spawn=True`` and the viewer cannot be started.
    OutputError
        the file cannot be opened (`qcar_mj.recording.sinks`).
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
        #: the data ranges of the series sent: the blueprints' y ranges (`ranges`)
        self._ranges = DataRanges()
        self._groups_sent: set[str] | None = None
        self._blueprint_sent: tuple | None = None
        #: the corners of the largest vehicle seen: the 3D views are sized for it
        self._widest: tuple[tuple[str, float, float], ...] = (("", 0.0, 0.0),)
        #: run path -> the corners of its vehicle (the 3D views' spacing)
        self._corners_of: dict[str, tuple[tuple[str, float, float], ...]] = {}
        self._closed = False
        self.rerun_stream = rr.RecordingStream(
            application_id, recording_id=recording_id or str(uuid.uuid4())
        )
        self.rerun_stream.set_log_time_enabled(False)
        self.rerun_stream.set_log_tick_enabled(False)
        self._sinks = RecordingSinks(
            self.rerun_stream, self.path, spawn=spawn, default_blueprint=self._blueprint()
        )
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
        self.close(None if exc is None else failure_message(exc))

    # -- runs ----------------------------------------------------------------------------

    @property
    def runs(self) -> tuple[str, ...]:
        """Run paths in this recording, in the order they were added."""
        return tuple(self._runs)

    @property
    def series(self) -> tuple[Series, ...]:
        """What each run records: everything, or in a study the paper's four figures and
        the road and delay behind them (`layout.STUDY_SERIES`: 30 runs of everything
        load slowly)."""
        return lay.STUDY_SERIES if self.layout == "study" else SERIES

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

        Parameters
        ----------
        run_path
            where the run goes, under ``runs/`` (e.g. ``"paper-1/smc"``); its
            parts may hold spaces or non-ASCII characters.
        metadata
            the run's provenance (a `Trajectory.metadata`); None takes the
            first block's.
        label
            what names the run's series in a view shared by several runs (default
            the last part of the path, e.g. the controller).
        group
            the tab of a study (the scenario), or empty.
        scenario_text
            the scenario file, stored verbatim in the run's context.
        roads
            the road under each corner, for drawing the road profile in 3D.
        send_interval_s
            shortest wall-clock time between two sends (s).

        Raises
        ------
        InputError
            a malformed or already used run path.
        """
        self._check_open()
        entity_path = run_entity_path(run_path)
        if run_path in self._runs:
            raise InputError(f"run '{run_path}' is already in this recording")
        label = label or run_path.rsplit("/", 1)[-1]
        lane = sum(1 for r in self._runs.values() if r.group == group)
        layout = RunLayout(
            label=label, group=group, lane=lane, name=run_path, entity_path=entity_path
        )
        self._runs[run_path] = layout
        run = RunStream(self, self._sinks, layout, run_path, metadata, scenario_text, roads,
                        send_interval_s, self._ranges)  # fmt: skip
        self._streams[run_path] = run
        self._open_streams.append(run)
        self.send_blueprint()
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
        index = [time_column(t_s)]
        stream = self.rerun_stream
        signed, signed_names, worst, worst_names = [], [], [], []
        each: dict[str, tuple[list[str], np.ndarray]] = {}  # key -> its names, table
        for key, symbol in (("zs", "z_s"), ("zu", "z_u")):
            if key in differences:
                table = np.asarray(differences[key], dtype=float).reshape(len(t_s), -1)
                signed.append(table)
                names = [
                    series_name(f"Δ{symbol}", c, "", VALIDATION_POSITIONS.unit)
                    for c in corners[: table.shape[1]]
                ]
                signed_names += names
                each[key] = (names, table)
                worst.append(np.max(np.abs(table), axis=1))
                worst_names.append(f"max over corners |Δ{symbol}| ({VALIDATION_POSITIONS.unit})")
        if not signed:
            return

        def send(series: Series, names: list[str], table: np.ndarray) -> None:
            entity = f"{root}/{series.entity}"
            stream.log(entity, rr.SeriesLines(names=names, colors=palette(len(names))), static=True)
            layout.set_columns(series.entity, len(names))
            values = series.factor * table
            stream.send_columns(entity, indexes=index, columns=rr.Scalars.columns(scalars=values))
            self._ranges.widen(run_path, series.entity, values)

        if len(signed_names) == len(signed):  # one corner: its signed differences
            send(VALIDATION_POSITIONS, signed_names, np.column_stack(signed))
        else:
            send(VALIDATION_POSITIONS, worst_names, np.column_stack(worst))
            # the body's and the wheels' in two plots: each legend one row per corner
            for key, series in (("zs", VALIDATION_CORNERS), ("zu", VALIDATION_WHEEL_CORNERS)):
                if key in each:
                    send(series, *each[key])
            layout.has_validation_corners = True
        angles = [k for k in ("pitch", "roll") if k in differences]
        if angles:
            stream.log(
                f"{root}/{VALIDATION_ANGLES.entity}",
                rr.SeriesLines(
                    names=[f"Δ{a} ({VALIDATION_ANGLES.unit})" for a in angles],
                    colors=palette(len(angles)),
                ),
                static=True,
            )
            values = VALIDATION_ANGLES.factor * np.column_stack([differences[a] for a in angles])
            stream.send_columns(
                f"{root}/{VALIDATION_ANGLES.entity}",
                indexes=index,
                columns=rr.Scalars.columns(scalars=values),
            )
            self._ranges.widen(run_path, VALIDATION_ANGLES.entity, values)
            layout.set_columns(VALIDATION_ANGLES.entity, len(angles))
            layout.has_validation_angles = True
        layout.has_validation = True
        self._sinks.flush()
        self.send_blueprint()

    def record_metrics(
        self, run_path: str, metrics: Mapping[str, Any], note: str | None = None
    ) -> None:
        """Record a run's metrics (``runs/<run>/metrics``) and add its column to its
        group's table (``summary/metrics/<group>``), units by
        `qcar_mj.analysis.metrics.metric_unit`; each heading states the window
        (`content.window_phrase`, from the metrics' ``duration_s``). ``note``: a
        paragraph under the run's heading (a single run's
        `qcar_mj.studies.run_window.duration_note`)."""
        # Imported here, not at the top: metrics brings scipy.signal (the ISO 2631-1
        # filters), 0.4 s to import on an idle 2-core machine (measured), which
        # `qcar-mj view` and `validate --rrd` would pay for recordings that hold no metrics.
        from qcar_mj.analysis.metrics import metric_unit

        self._check_open()
        if self.failure is not None:  # the file cannot be written: stop sending
            return
        layout = self._layout(run_path)
        by_run = self._metrics.setdefault(layout.group, {})
        # a run that lost stability is marked in its table's column (mark it first)
        column = lay.marked_label(layout.label, layout.stable)
        by_run.pop(layout.label, None)
        by_run[column] = dict(metrics)
        self.rerun_stream.log(
            f"{RUNS_ROOT}/{layout.entity_path}/metrics",
            rr.TextDocument(
                metrics_markdown(
                    f"Metrics of `{run_path}`{window_phrase([metrics])}",
                    {column: metrics},
                    metric_unit,
                    note,
                ),
                media_type=rr.MediaType.MARKDOWN,
            ),
            static=True,
        )
        title = f"Metrics, {layout.group}" if layout.group else "Metrics"
        title += window_phrase(list(by_run.values()))
        self.rerun_stream.log(
            f"{SUMMARY_ROOT}/metrics/{entity_part(layout.group or 'all')}",
            rr.TextDocument(
                metrics_markdown(title, by_run, metric_unit), media_type=rr.MediaType.MARKDOWN
            ),
            static=True,
        )
        self._sinks.flush()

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
        self._sinks.flush()

    def mark_stability(self, run_path: str, stable: bool) -> None:
        """Whether a run kept stability (`RunStream.close` with a verdict marks it too):
        an unstable run leaves a study's shared plots and their y range, is shown on its
        own scale in views of its own, and its series names, status and 3D label are
        marked "(unstable)" (`RunStream.set_stable`)."""
        layout = self._layout(run_path)
        stream = self._streams.get(run_path)
        if stream is not None:
            stream.set_stable(stable)
        layout.stable = stable
        self.send_blueprint()

    # -- closing -------------------------------------------------------------------------

    def close(self, reason: str | None = None) -> None:
        """Flush and disconnect; runs still streaming are marked as stopped.

        Parameters
        ----------
        reason
            what stopped the still-open runs (default: "recording closed before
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
                self.send_blueprint(force=True)
                self._sinks.flush()
            finally:
                self._sinks.close()
        if self.failure is not None and reason is None:
            raise OutputError(self.failure)

    @property
    def failure(self) -> str | None:
        """Why the file could not be written (disk full, ...), or None: the recording then
        stops writing, the run goes on, and `close` raises `OutputError`."""
        return self._sinks.failure

    @property
    def closed(self) -> bool:
        """`close` has run: nothing more can be recorded."""
        return self._closed

    # -- internals -----------------------------------------------------------------------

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

    def _group_y_ranges(self, stable: bool = True) -> dict[tuple[str, str], tuple[float, float]]:
        """(group, series) -> the y range of a study's group over its stable runs (the
        shared plots), or with ``stable=False`` over its unstable runs (their own views);
        none in the other layouts."""
        if self.layout != "study":
            return {}
        return self._ranges.group_y_ranges(self._runs, stable=stable)

    def _run_y_ranges(self) -> dict[tuple[str, str], tuple[float, float]]:
        """(run entity path, series entity) -> data range, once no run is streaming (a
        live viewer scales the axes of a run still streaming itself); a study's are
        its groups' (`_group_y_ranges`)."""
        if self.layout == "study" or self._open_streams:
            return {}
        return {
            (r.entity_path, entity): span
            for path, r in self._runs.items()
            for entity, span in self._ranges.run_ranges(path).items()
        }

    def _internal_y_ranges(self) -> dict[tuple[str, str], tuple[float, float]]:
        """(run entity path, internals entity) -> the run's own data range (a study's
        evidence views of the controllers' internals)."""
        return {
            (r.entity_path, entity): span
            for path, r in self._runs.items()
            for entity, span in self._ranges.run_ranges(path).items()
            if entity.startswith(f"{lay.CONTROLLER_ROOT}/")
        }

    def _blueprint(self) -> Any:
        runs = {r.entity_path: r for r in self._runs.values()}

        def extents(n: int, per_view: int, group: str = "") -> list[lay.Extent]:
            """Where the cars of each 3D view of ``n`` cars, ``per_view`` a view, stand."""
            out = []
            for first in range(0, n, per_view):
                corners = self._view_corners(group, first)
                spacing = self.scene.spacing_for_m(corners)
                out.append(self.scene.lanes_extent_m(min(per_view, n - first), corners,
                                                     first, spacing))  # fmt: skip
            return out

        if self.layout == "study":
            sizes: dict[str, int] = {}
            for r in runs.values():
                sizes[r.group] = sizes.get(r.group, 0) + 1
            views = {g: extents(n, lay.STUDY_CARS_PER_VIEW, g) for g, n in sizes.items()}
            return lay.study_blueprint(runs, self._group_y_ranges(), views, self.active_tab,
                                       self._group_y_ranges(stable=False),
                                       self._internal_y_ranges())  # fmt: skip
        y_ranges = self._run_y_ranges()
        if self.layout == "validation":
            cars = extents(len(runs), lay.VALIDATION_CARS_PER_VIEW)
            return lay.validation_blueprint(runs, cars, self.active_tab, y_ranges)
        path = next(iter(runs), "run")
        layout = runs.get(path, RunLayout(label=path))
        own = {entity: span for (run, entity), span in y_ranges.items() if run == path}
        (car,) = extents(1, 1)
        return lay.single_run_blueprint(path, layout, car, own)

    # -- what the runs tell the recording (`RunHost`) -------------------------------------

    def send_blueprint(self, force: bool = False) -> None:
        """Send the layout if it changed since it was last sent (and the file can still be
        written); a study's and the validation's to a file only with their first run
        (a live viewer: a study's when a new tab opens, the validation's as it changes),
        and with ``force`` (at the close)."""
        if self.failure is not None:
            return
        # Each blueprint sent weighs ~5 kB per view in the file (measured: 40 views,
        # 220 kB; a study's ~480 views, MBs): to a file alone, a study's and the
        # validation's are sent with their first run (a file cut short keeps a layout)
        # and at the close; a live viewer gets a study's as each new tab (scenario) opens.
        if self.layout in ("study", "validation") and not force:
            if self._sinks.live and self.layout == "study":
                groups = {r.group for r in self._runs.values()}
                if groups == self._groups_sent:
                    return
                self._groups_sent = groups
            elif not self._sinks.live and self._blueprint_sent is not None:
                return
        # Building one costs ~4 ms: a layout that has not changed is not sent again.
        key = (
            tuple(dataclasses.astuple(r) for r in self._runs.values()),
            self._widest,
            tuple(sorted(self._group_y_ranges().items())) if self.layout == "study" else (),
            tuple(sorted(self._group_y_ranges(False).items())) if self.layout == "study" else (),
            tuple(sorted(self._run_y_ranges().items())),
            tuple(sorted(self._internal_y_ranges().items())) if self.layout == "study" else (),
        )
        if key == self._blueprint_sent:
            return
        self._blueprint_sent = key
        self.rerun_stream.send_blueprint(self._blueprint(), make_active=True, make_default=True)

    def _cars_per_view(self) -> int:
        return {"study": lay.STUDY_CARS_PER_VIEW,
                "validation": lay.VALIDATION_CARS_PER_VIEW}.get(self.layout, 1)  # fmt: skip

    def _view_of(self, layout: RunLayout) -> tuple[str, int]:
        """The 3D view a run's car is in: (its group, its view's first lane)."""
        per_view = self._cars_per_view()
        return (layout.group, layout.lane - layout.lane % per_view)

    def _view_corners(self, group: str, first: int) -> tuple[tuple[str, float, float], ...]:
        """The corners of the longest vehicle in one 3D view (its group, its first lane)
        so far: its cars stand by its length (`scene.SceneGeometry.spacing_for_m`)."""
        longest: tuple[tuple[str, float, float], ...] = (("", 0.0, 0.0),)
        for path, corners in self._corners_of.items():
            if self._view_of(self._runs[path]) == (group, first):
                if self.scene.half_size_m(corners)[0] > self.scene.half_size_m(longest)[0]:
                    longest = corners
        return longest

    def view_spacing_m(self, run_path: str) -> float:
        """How far apart the cars of a run's 3D view stand (m): as its longest vehicle
        needs (`scene.SceneGeometry.spacing_for_m`; quarter cars closer than full cars;
        a view shows only its own cars, so views of different spacings do not meet)."""
        view = self._view_of(self._runs[run_path])
        return self.scene.spacing_for_m(self._view_corners(*view))

    def lane_position_m(self, run_path: str) -> tuple[float, float, float]:
        """Where a run's car stands (m): its lane, `view_spacing_m` apart."""
        return self.scene.lane_position_m(self._runs[run_path].lane, self.view_spacing_m(run_path))

    def fit_scene(self, corners: tuple[tuple[str, float, float], ...],
                  run_path: str | None = None) -> None:  # fmt: skip
        """Size the 3D views for a vehicle with these corners ``(name, x m, y m)`` (the
        car of ``run_path``): if it is longer than every vehicle of its view so far,
        the cars of the view already placed move to the new spacing (their static lane
        transform logged again)."""
        if self.scene.half_size_m(corners)[0] > self.scene.half_size_m(self._widest)[0]:
            self._widest = corners
        if run_path is None or run_path not in self._runs:
            return
        view = self._view_of(self._runs[run_path])
        before = self._view_corners(*view)
        self._corners_of[run_path] = corners
        if self.scene.half_size_m(corners)[0] > self.scene.half_size_m(before)[0]:
            for path, stream in self._streams.items():
                if path != run_path and self._view_of(self._runs[path]) == view:
                    stream.place_lane()

    def run_closed(self, run: RunStream) -> None:
        """A run has ended: the recording no longer closes it."""
        if run in self._open_streams:
            self._open_streams.remove(run)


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
