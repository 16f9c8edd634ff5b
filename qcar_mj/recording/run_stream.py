"""One run streamed into a recording block by block: its time series sent as columns,
its 3D scene, its static context, and its status entries.

A `RunStream` is made by `qcar_mj.recording.stream.Recording.stream` and fed by
`qcar_mj.sim.simulate.simulate`'s ``on_block``: each block (a `Trajectory` of n samples,
per-corner arrays (n, C), chassis coordinates (n, D)) is sent with one ``send_columns``
call per entity (`qcar_mj.recording.layout`: deflections and displacements in mm,
accelerations m/s², forces N, delay ms; chassis heave mm, angles rad; the controller's
internals grouped by unit), at most one send per `SEND_INTERVAL_S` of wall time, and
flushed, so that a crash keeps what was sent. ``sample_rate_hz`` of the recording keeps
only the samples on that rate's grid; the 3D scene is written at its own frame rate
(`qcar_mj.recording.scene`).

The status entity ``runs/<run>/status`` (TextLog) says "started" with the first samples,
and how the run ended with its level: `RunStream.close` with the run's verdict (INFO kept
stability, WARN growing, ERROR unbounded, diverged or stopped) or its status, and
`RunStream.fail` (or the context manager, on an exception) with what stopped it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from types import TracebackType
from typing import Any, Protocol

import numpy as np
import rerun as rr

from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.analysis.verdict import Verdict
from qcar_mj.inputs.tracks import CornerRoads
from qcar_mj.recording import layout as lay
from qcar_mj.recording.content import context_markdown
from qcar_mj.recording.layout import (
    ANGLES,
    CORNER_COLOURS,
    HEAVE,
    LAST_WINDOW,
    QUANTITY_COLOURS,
    RUNS_ROOT,
    SUSPENSION,
    ZOOM_WINDOW_S,
    RunLayout,
    Series,
    controller_colour,
    controller_entities,
    entity_part,
    marked_label,
    palette,
    series_name,
    time_column,
)
from qcar_mj.recording.ranges import DataRanges
from qcar_mj.recording.scene import (
    RoadDrawing,
    SceneGeometry,
    log_road_relief,
    log_scene_label,
    log_static_scene,
    send_scene,
)
from qcar_mj.recording.sinks import RecordingSinks
from qcar_mj.recording.thinning import bucket_width_s, envelope_indices
from qcar_mj.sim.simulate import SimulationError, SimulationInterrupted

__all__ = [
    "LEVEL_ERROR",
    "LEVEL_INFO",
    "LEVEL_WARN",
    "SEND_INTERVAL_S",
    "RunHost",
    "RunStream",
    "failure_message",
]

#: Streaming: blocks arriving sooner than this after the previous send (wall-clock s)
#: wait and go out with the next one, so that the cost of recording does not grow with
#: the caller's block size; a killed process loses at most this much wall time of data.
SEND_INTERVAL_S = 0.1
#: Status-text levels.
LEVEL_INFO, LEVEL_WARN, LEVEL_ERROR = "INFO", "WARN", "ERROR"


class RunHost(Protocol):
    """What a `RunStream` needs of the recording that holds it
    (`qcar_mj.recording.stream.Recording` is one)."""

    #: ``"single"``, ``"study"`` or ``"validation"`` (`qcar_mj.recording.layout.LAYOUTS`)
    layout: str
    scene: SceneGeometry
    #: keep only the samples on this rate's grid (Hz); None keeps all
    sample_rate_hz: float | None

    @property
    def closed(self) -> bool: ...

    @property
    def series(self) -> tuple[Series, ...]: ...

    def send_blueprint(self, force: bool = False) -> None: ...

    def fit_scene(
        self, corners: tuple[tuple[str, float, float], ...], run_path: str | None = None
    ) -> None: ...

    def lane_position_m(self, run_path: str) -> tuple[float, float, float]: ...

    def view_spacing_m(self, run_path: str) -> float: ...

    def run_closed(self, run: RunStream) -> None: ...

    def record_metrics(self, run_path: str, metrics: Mapping[str, Any]) -> None: ...

    def record_validation(
        self, run_path: str, differences: Mapping[str, np.ndarray], t_s: np.ndarray
    ) -> None: ...


class RunStream:
    """One run being recorded block by block; get one from `Recording.stream`.

    ``on_block`` matches `qcar_mj.sim.simulate.simulate`'s ``on_block``. End the run with
    `close` (it ended, its status taken from the last block) or `fail` (it was stopped).
    As a context manager it does either, and lets the exception propagate.

    Parameters
    ----------
    recording
        the recording that holds the run (a `RunHost`).
    sinks
        where the recording's data goes (its `RecordingSinks`).
    layout
        what the blueprints know of the run; the run fills in what it finds
        (chassis angles, controller units).
    run_path, metadata, scenario_text, roads, send_interval_s
        as in `Recording.stream`.
    ranges
        where the data ranges of the series sent are tracked (the blueprints'
        y ranges, `qcar_mj.recording.ranges`); None tracks none.
    """

    def __init__(
        self,
        recording: RunHost,
        sinks: RecordingSinks,
        layout: RunLayout,
        run_path: str,
        metadata: Mapping[str, Any] | None,
        scenario_text: str | None,
        roads: CornerRoads | None,
        send_interval_s: float,
        ranges: DataRanges | None = None,
    ) -> None:
        self.recording = recording
        self.run_path = run_path
        self.root = f"{RUNS_ROOT}/{layout.entity_path}"
        self.layout = layout
        self._sinks = sinks
        self._ranges = ranges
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
        #: (entity, unit, signal names) of the internals (`layout.controller_entities`)
        self._internal_entities: list[tuple[str, str, tuple[str, ...]]] = []
        #: the run's controller colour (RGB, `layout.controller_colour`), set by the first
        #: samples (a validation case's controller is named in its metadata)
        self.colour: tuple[int, int, int] = controller_colour(layout.label)
        self._dofs: tuple[str, ...] = ()
        #: the bucket width (s) of a long run logged thinned, else None
        self._bucket_s: float | None = None
        self._last_window_from_s = math.nan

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
            self.fail(failure_message(exc))

    @property
    def n_samples(self) -> int:
        """Samples handed to the run so far (before any thinning to ``sample_rate_hz``)."""
        return self._n_samples

    @property
    def closed(self) -> bool:
        """The run has ended (`close` or `fail`)."""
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
        if self._sinks.failure is not None:  # nothing more reaches the file
            self._pending.clear()
            return
        block = (
            self._pending[0] if len(self._pending) == 1 else Trajectory.concatenate(self._pending)
        )
        self._send(block)  # if interrupted, the samples stay pending and are sent again
        self._pending.clear()
        self._sinks.flush()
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
        rec, stream, root = self.recording, self._sinks.stream, self.root
        kept = self._thin(block)
        self.layout.t_end_s = float(block.t[-1])
        if not self.layout.has_delay and np.any(block.delay != 0.0):
            self.layout.has_delay = True  # the single run's delay panel is drawn
        if len(kept):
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
                if series in rec.series:
                    table = si * series.factor if series.factor != 1.0 else si
                    self._send_series(series.entity, b.t, table)
            if len(b.dofs) > 1:
                self._send_series(HEAVE.entity, b.t, HEAVE.factor * b.q[:, :1])
                self._send_series(ANGLES.entity, b.t, b.q[:, 1:])
            for entity, _, names in self._internal_entities:
                table = np.hstack([b.internals[name] for name in names])
                self._send_series(entity, b.t, table)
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
            stream, root, [time_column(f.t)], rec.scene, self._corners, frames, self._road_drawing
        )

    def _send_series(self, entity: str, t_s: np.ndarray, table: np.ndarray) -> None:
        """One series entity's samples at ``t_s`` (s), in one call; a long run's thinned
        to its min/max envelope (`qcar_mj.recording.thinning`). Its data range is
        tracked for the blueprints' y ranges."""
        if self._bucket_s is not None:
            keep = envelope_indices(t_s, table, self._bucket_s)
            t_s, table = t_s[keep], table[keep]
        self._sinks.stream.send_columns(
            f"{self.root}/{entity}",
            indexes=[time_column(t_s)],
            columns=rr.Scalars.columns(scalars=table),
        )
        if self._ranges is not None:
            self._ranges.widen(self.run_path, entity, table)
            if entity == SUSPENSION.entity:  # the range of the "last 2 s" view
                last = t_s >= self._last_window_from_s - 1e-9  # none if not known (NaN)
                if last.any():
                    self._ranges.widen(self.run_path, entity + LAST_WINDOW, table[last])

    def record_metrics(self, metrics: Mapping[str, Any]) -> None:
        """`Recording.record_metrics` for this run."""
        self.recording.record_metrics(self.run_path, metrics)

    def record_validation(self, differences: Mapping[str, np.ndarray], t_s: np.ndarray) -> None:
        """`Recording.record_validation` for this run."""
        self.recording.record_validation(self.run_path, differences, t_s)

    def close(self, status: str | None = None, *, level: str | None = None,
              verdict: Verdict | None = None, note: str | None = None) -> None:  # fmt: skip
        """End the run: log how it ended and flush.

        ``note``: an INFO entry "note: ..." logged just before the last one (a single
        run's `qcar_mj.studies.run_window.duration_note`), so that how it ended stays last.

        With ``verdict`` (`qcar_mj.analysis.verdict.Verdict`) the entry is the verdict in
        its words at its level (INFO kept stability, WARN growing, ERROR the rest), and a
        run that lost stability (`Verdict.lost_stability`) is marked unstable
        (`set_stable`).
        Without, the status (default: the last block's): ``"completed"`` as INFO unless
        ``level`` says otherwise; anything else (a block still ``"running"``, a failure
        message) as WARN or ERROR.
        """
        if self._closed:
            return
        if note and not self.recording.closed and self._t_first_s is not None:
            self._log_status(self._t_last_s, f"note: {note}", LEVEL_INFO)
        if verdict is not None:
            self.set_stable(not verdict.lost_stability)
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
                self._sinks.flush()
        finally:
            self._closed = True
            recording.run_closed(self)
            if not recording.closed:
                recording.send_blueprint()

    @property
    def run_name(self) -> str:
        """How the run is named in its status entries: the parts of its path joined by
        " / " (``paper-2 / hinf``: scenario and controller), marked `UNSTABLE_MARK` once
        it lost stability."""
        name = " / ".join(self.run_path.split("/"))
        return marked_label(name, self.layout.stable)

    def _display_label(self, label: str) -> str:
        """``label`` as a shared view names the run (marked once it lost stability)."""
        return marked_label(label, self.layout.stable)

    def set_stable(self, stable: bool) -> None:
        """Whether the run kept stability (its ``layout.stable``): a run that lost it is
        left out of a study's shared plots (`layout.study_blueprint`), and its series
        names (where they carry the run's label) and its 3D label are marked
        `UNSTABLE_MARK`; what was already logged of them is logged again."""
        if stable == self.layout.stable:
            return
        self.layout.stable = stable
        if self._t_first_s is None or self.recording.closed or self._sinks.failure is not None:
            return  # nothing logged yet: the first samples log the names as they are
        self._log_names()
        log_scene_label(self._sinks.stream, self.root, self.recording.scene, self._corners,
                        self._display_label(self.layout.label), self.colour)  # fmt: skip

    def place_lane(self) -> None:
        """Log again where the car stands (its lane at the recording's spacing), once its
        scene is drawn (a longer vehicle joined the recording: `RunHost.fit_scene`)."""
        if self._t_first_s is None or self.recording.closed or self._sinks.failure is not None:
            return
        self._sinks.stream.log(
            f"{self.root}/scene",
            rr.Transform3D(translation=self.recording.lane_position_m(self.run_path)),
            static=True,
        )

    def _log_status(self, t_s: float, text: str, level: str) -> None:
        """A status entry "<run name>: <text>" at ``t_s`` (s), in the run's colour."""
        if self._sinks.failure is not None:
            return
        self._sinks.stream.send_columns(
            f"{self.root}/status",
            indexes=[time_column(np.array([t_s]))],
            columns=rr.TextLog.columns(
                text=[f"{self.run_name}: {text}"], level=[level], color=[self.colour]
            ),
        )

    def _start(self, block: Trajectory) -> None:
        """Static content, written with the first samples."""
        rec, stream, root = self.recording, self._sinks.stream, self.root
        self._internal_names = tuple(block.internals)
        self._t_first_s = float(block.t[0])
        metadata = self._metadata if self._metadata is not None else block.metadata
        settings = metadata.get("settings", {})
        rate = min(float(settings.get("control_rate_hz", math.inf)),
                   rec.sample_rate_hz or math.inf)  # fmt: skip
        self._bucket_s = bucket_width_s(float(settings.get("duration_s", math.nan)), rate)
        #: the samples from here on are the last `layout.ZOOM_WINDOW_S` of the run (s)
        self._last_window_from_s = float(settings.get("duration_s", math.nan)) - ZOOM_WINDOW_S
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
        self._road_drawing = (  # with a relief strip where the road would look flat
            RoadDrawing.from_corner_roads(self._roads, self._corners).with_relief(
                float(settings.get("duration_s", math.nan)), rec.scene
            )
            if self._roads is not None
            else None
        )
        if rec.layout == "validation":  # labelled by case: the colour is its controller's
            controller = metadata.get("controller", {})
            name = controller.get("name") if isinstance(controller, Mapping) else None
            self.colour = controller_colour(str(name or self.layout.label))
        self._dofs = tuple(block.dofs)
        if len(block.dofs) > 1:
            self.layout.has_chassis_angles = True
        units = dict(metadata.get("internal_units", {}))
        groups: dict[str, list[str]] = {}
        for name in self._internal_names:
            groups.setdefault(units.get(name, "no unit given"), []).append(name)
        self._internal_groups = groups
        self.layout.n_corners = block.n_corners
        self._internal_entities = controller_entities(tuple(groups.items()), block.n_corners)
        self._log_names()
        self.layout.controller_units = tuple(groups)
        self.layout.controller_signals = tuple((u, tuple(n)) for u, n in groups.items())
        rec.fit_scene(self._corners, self.run_path)
        if self._road_drawing is not None and rec.layout != "single":  # within its lane
            self._road_drawing = self._road_drawing.within(
                rec.view_spacing_m(self.run_path), self._corners, rec.scene
            )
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
            self._display_label(self.layout.label),
            rec.lane_position_m(self.run_path),
            self.colour,
        )
        log_road_relief(stream, root, rec.scene, self._corners, self._road_drawing)
        self._log_status(self._t_first_s, "started", LEVEL_INFO)
        rec.send_blueprint()

    def _log_names(self) -> None:
        """The names and colours (static ``SeriesLines``) of every series of the run; the
        names carry the run's label (marked once it lost stability) except in a single
        run, where the one run needs no name."""
        rec, stream, root = self.recording, self._sinks.stream, self.root
        label = self._display_label(self.layout.label) if rec.layout != "single" else ""
        for series in rec.series:
            stream.log(f"{root}/{series.entity}", self._lines(series, label), static=True)
            self.layout.set_columns(series.entity, len(self.corner_names))
        if len(self._dofs) > 1:
            stream.log(
                f"{root}/{HEAVE.entity}",
                rr.SeriesLines(
                    names=[series_name("heave z", "", label, HEAVE.unit)],
                    colors=[CORNER_COLOURS[0]],
                ),
                static=True,
            )
            angles = [
                series_name(f"{d} {'θ' if d == 'pitch' else 'φ'}", "", label, "rad")
                for d in self._dofs[1:]
            ]
            stream.log(
                f"{root}/{ANGLES.entity}",
                rr.SeriesLines(names=angles, colors=CORNER_COLOURS[: len(angles)]),
                static=True,
            )
            self.layout.set_columns(ANGLES.entity, len(angles))
        for entity, unit, names in self._internal_entities:
            labels = [series_name(n, c, label, unit) for n in names for c in self.corner_names]
            stream.log(
                f"{root}/{entity}",
                rr.SeriesLines(names=labels, colors=palette(len(labels))),
                static=True,
            )
            self.layout.set_columns(entity, len(labels))

    def _lines(self, series: Series, label: str) -> rr.SeriesLines:
        """Names and colours of a series' columns: corners in a single run, the run's
        controller colour (`colour`) in a study."""
        corners = self.corner_names
        names = [series_name(series.symbol, c, label, series.unit) for c in corners]
        rec = self.recording
        if rec.layout == "study":
            colours = [self.colour] * len(corners)
        elif len(corners) == 1 and series.entity in QUANTITY_COLOURS:
            colours = [QUANTITY_COLOURS[series.entity]]
        else:
            colours = palette(len(corners))
        return rr.SeriesLines(names=names, colors=colours)


def failure_message(exc: BaseException) -> str:
    """What stopped a run, from the exception that stopped it."""
    # SimulationError and SimulationInterrupted already say what and when.
    if isinstance(exc, SimulationError | SimulationInterrupted):
        return str(exc)
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted (KeyboardInterrupt)"
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
