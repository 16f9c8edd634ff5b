"""What a qcar_mj recording holds where, and the blueprints (layouts) stored with it.

Every run goes under ``runs/<run>`` (`run_entity_path`); each quantity of it is one
Scalars entity with one column per corner (`SERIES`, named by `series_name`, coloured by
`palette` and the colour tables; a controller's one colour, in every view and
recording, is `controller_colour`), all on the ``sim_time`` timeline (`sim_time_ns`,
`time_column`), so a view shows one quantity in one unit. Documents (context, metrics,
summaries) are text entities, one per view. Three layouts (`LAYOUTS`) answer three
questions:

- `single_run_blueprint` (``qcar-mj run --rrd``): everything about one run — the 3D
  scene, the status, context and metrics, and two columns of plots; a run of more than
  eight plots has its controller internals in a second tab.
- `study_blueprint` (``qcar-mj reproduce``): a summary tab (our Tables 1–2 beside the
  paper's, the claims and their verdicts, the Lyapunov audit), then per scenario a tab in
  which the controllers are compared on the same axes — the paper's four figures
  (suspension and tyre deflection, sprung acceleration, actuator force), the y range set
  from the runs that kept stability so that a diverging run does not flatten the others,
  the cars `STUDY_CARS_PER_VIEW` to a 3D view — and an evidence tab (the first and last
  `ZOOM_WINDOW_S`, the road, the delay; in a sub-tab the controllers' internals: the
  SMC's V(t) and switches). A run that lost stability is in none of the shared plots but in views of
  its own (on the unstable runs' own scale), and is marked "(unstable)" wherever it is
  named.
- `validation_blueprint` (``qcar-mj validate --rrd``): a summary tab with the validation
  table and the cars, one plot per case of its position differences MuJoCo − SciPy (for
  a car of several corners, the worst corner's |Δ|), then tabs of the body-angle and
  per-corner signed differences of the half and full cars.

Every plot's y range is one the viewer labels (`ranges.labelled_range`, for the plot's
height at `WINDOW_HEIGHT_PX`: `plot_height_px`) with room above the data for its legend
(`legend_height_px`); every plot has its legend, of at most `MAX_LEGEND_ENTRIES` rows in
a single run and the validation (`controller_entities` splits what would hold more).
"""

from __future__ import annotations

import dataclasses
import re
import zlib
from collections.abc import Mapping, Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from qcar_mj.errors import InputError
from qcar_mj.recording.ranges import labelled_range, union

__all__ = [
    "ACCELERATION",
    "ANGLES",
    "CARS_TAB_ASPECT",
    "CONTROLLER_ROOT",
    "CORNER_COLOURS",
    "DELAY",
    "DISTURBANCE",
    "EXTRA_COLOURS",
    "FORCE_APPLIED",
    "FORCE_COMMAND",
    "FORCE_LIMITED",
    "HEAVE",
    "LAST_WINDOW",
    "LAYOUTS",
    "LEGEND_FRAME_PX",
    "LEGEND_ROW_PX",
    "MAX_LEGEND_ENTRIES",
    "MAX_PLOTS_PER_COLUMN",
    "MIN_DATA_SHARE",
    "NS_PER_S",
    "PAPER_FIGURE_SERIES",
    "QUANTITY_COLOURS",
    "ROAD",
    "RUNS_ROOT",
    "RUN_COLOURS",
    "SERIES",
    "SPRUNG",
    "STUDY_CARS_PER_VIEW",
    "STUDY_SERIES",
    "SUMMARY_ROOT",
    "SUSPENSION",
    "TAB_BAR_PX",
    "TIMELINE",
    "TYRE",
    "UNSPRUNG",
    "UNSTABLE_MARK",
    "UNSTABLE_VIEW",
    "VALIDATION_ANGLES",
    "VALIDATION_CARS_PER_VIEW",
    "VALIDATION_CORNERS",
    "VALIDATION_POSITIONS",
    "VALIDATION_ROOT",
    "VALIDATION_SUMMARY",
    "VALIDATION_WHEEL_CORNERS",
    "VIEWPORT_CHROME_PX",
    "VIEW_CHROME_PX",
    "WINDOW_HEIGHT_PX",
    "ZOOM_WINDOW_S",
    "Extent",
    "RunLayout",
    "Series",
    "controller_colour",
    "controller_entities",
    "entity_part",
    "evidence_tab",
    "legend_height_px",
    "marked_label",
    "palette",
    "plot_height_px",
    "run_entity_path",
    "series_name",
    "sim_time_ns",
    "single_run_blueprint",
    "study_blueprint",
    "time_column",
    "unit_slug",
    "validation_blueprint",
]

#: The stored layouts: one run, a study of many runs in tabs, the validation cases.
LAYOUTS = ("single", "study", "validation")
#: Name of the simulation-time timeline (a duration, ns).
TIMELINE = "sim_time"
#: Nanoseconds per second: sim_time holds round(t * NS_PER_S).
NS_PER_S = 1_000_000_000
#: Entity roots of the runs and of the documents about several runs.
RUNS_ROOT = "runs"
SUMMARY_ROOT = "summary"
#: Most plots stacked in one column (issue #8: readable at the stored size).
MAX_PLOTS_PER_COLUMN = 4
#: Cars in one 3D view of a study and of the validation (our choice, issue #18: six
#: small cars side by side could not be read); further cars are in further views, in
#: tabs. Both divide `scene.SceneGeometry.lanes_per_row` (6): a view's cars stand in
#: one row.
STUDY_CARS_PER_VIEW = 2
VALIDATION_CARS_PER_VIEW = 3
#: Width / height of a 3D view that fills a tab of the window (val.rrd's cars): 1600 px
#: by 1000 less the chrome, about 1.8.
CARS_TAB_ASPECT = 1.8
#: The window height a reviewer opens a recording in (px): the y ranges are chosen so
#: that the viewer labels every axis at this size (`plot_height_px`, `ranges`).
WINDOW_HEIGHT_PX = 1000
#: Our estimates, measured on screenshots at 1600 × 1000: the viewer's top bar and
#: collapsed time panel, a view's title bar and x-axis labels, a tab bar (px).
VIEWPORT_CHROME_PX = 70
VIEW_CHROME_PX = 45
TAB_BAR_PX = 25
#: A legend's height (px) at 1600 × 1000, measured on screenshots: its frame and one row
#: per entry (`legend_height_px`). The viewer (0.41) draws a legend in a corner over the
#: plot: each plot's y range keeps that much room above its data (`_readable`).
LEGEND_FRAME_PX = 14.0
LEGEND_ROW_PX = 22.0
#: Most entries in one plot's legend (our choice): a single-run plot (187 px at 1000 px)
#: keeps half its height for the data beside a legend of four rows; a quantity of more
#: columns (the full car's controller internals: 2 signals × 4 corners) is split into
#: one plot per signal (`controller_entities`).
MAX_LEGEND_ENTRIES = 4
#: The plot area left to the data beside a legend is at least this share of the plot.
MIN_DATA_SHARE = 0.4


@dataclasses.dataclass(frozen=True)
class Series:
    """One Scalars entity of a run: a quantity with one column per corner.

    Attributes
    ----------
    entity
        the entity name under ``runs/<run>/``.
    symbol
        how the series are named (``z_s − z_u``), followed by the corner and the
        run's label where they are needed, and the unit.
    unit
        the unit of every column.
    title
        the view title (the unit is appended).
    """

    entity: str
    symbol: str
    unit: str
    title: str
    #: recorded value = factor × the trajectory's SI value (mm for lengths: a suspension
    #: moves by centimetres, and the viewer labels an axis of ±0.07 with a lone "0").
    factor: float = 1.0

    @property
    def view_name(self) -> str:
        return f"{self.title} ({self.unit})"


SUSPENSION = Series("suspension_deflection", "z_s − z_u", "mm", "Suspension deflection", 1e3)
TYRE = Series("tyre_deflection", "z_u − z_r", "mm", "Tyre deflection", 1e3)
ACCELERATION = Series("sprung_acceleration", "z̈_s", "m/s²", "Sprung acceleration")
FORCE_APPLIED = Series("force_applied", "u(t − h)", "N", "Actuator force applied")
FORCE_COMMAND = Series("force_command", "u", "N", "Controller output")
FORCE_LIMITED = Series("force_limited", "u limited", "N", "Command after the force limit")
DISTURBANCE = Series("disturbance", "F_l", "N", "Disturbance")
ROAD = Series("road", "z_r", "mm", "Road under the wheel", 1e3)
SPRUNG = Series("sprung_displacement", "z_s", "mm", "Sprung displacement", 1e3)
UNSPRUNG = Series("unsprung_displacement", "z_u", "mm", "Wheel displacement", 1e3)
DELAY = Series("delay", "h", "ms", "Actuator delay", 1e3)
HEAVE = Series("chassis_heave", "heave z", "mm", "Body heave", 1e3)
ANGLES = Series("chassis_angles", "", "rad", "Body pitch θ and roll φ")
#: Every per-corner series a run records, in the order they are written.
SERIES = (
    SUSPENSION,
    TYRE,
    ACCELERATION,
    FORCE_APPLIED,
    FORCE_COMMAND,
    FORCE_LIMITED,
    DISTURBANCE,
    ROAD,
    SPRUNG,
    UNSPRUNG,
    DELAY,
)
#: The paper's figures (2-5, 7-10, 11-14) in that order: what a study compares.
PAPER_FIGURE_SERIES = (SUSPENSION, TYRE, ACCELERATION, FORCE_APPLIED)
#: What each run of a study records: the paper's figures, and the inputs behind them (the
#: road, the delay h(t)) for its evidence tab; the controller's internals besides.
STUDY_SERIES = (*PAPER_FIGURE_SERIES, ROAD, DELAY)
#: The windows (s) of a study's zoomed views (our choice): the bump and the transient
#: from the start, the steady state (a limit cycle, or its absence) at the end.
ZOOM_WINDOW_S = 2.0
#: The data range of a series over the run's last `ZOOM_WINDOW_S` is kept under its
#: entity's name with this suffix (`ranges.DataRanges`; the "last 2 s" view's y range).
LAST_WINDOW = "@last"
#: Controller internals go to ``controller/<unit slug>``, one entity per unit.
CONTROLLER_ROOT = "controller"
#: MuJoCo − SciPy differences of a validation case go to ``validation/<kind>``.
VALIDATION_ROOT = "validation"
VALIDATION_POSITIONS = Series("validation/positions", "Δ", "nm", "MuJoCo − SciPy, positions", 1e9)
VALIDATION_ANGLES = Series("validation/angles", "Δ", "nrad", "MuJoCo − SciPy, body angles", 1e9)
#: Per-corner signed position differences of a car with C > 1 corners (the positions entity
#: then holds the worst corner's |Δ|, which keeps the case grid's legends to two lines):
#: the body's z_s and the wheels' z_u in two entities, so that each legend holds C rows
#: (in one, the 8 of a full car were cut at 6).
VALIDATION_CORNERS = Series(
    "validation/corners", "Δz_s", "nm", "MuJoCo − SciPy, body z_s per corner", 1e9
)
VALIDATION_WHEEL_CORNERS = Series(
    "validation/corners_zu", "Δz_u", "nm", "MuJoCo − SciPy, wheel z_u per corner", 1e9
)


#: Run paths: parts without '/' or control characters, joined by '/'; each part is made
#: entity-safe by `entity_part` (spaces and non-ASCII names are fine).
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")
#: Colours (RGB) of the controllers (`controller_colour`: the one source of a controller's
#: colour in plots, 3D bodies, labels and statuses), and of corners in a single run.
RUN_COLOURS = {
    "smc": (230, 85, 75),
    "hinf": (80, 145, 240),
    "lqr": (95, 200, 110),
    "skyhook": (240, 180, 60),
    "passive": (215, 215, 225),  # light: its label text must stand out on a dark box
    "hinf-delay": (70, 210, 210),
}
EXTRA_COLOURS = ((190, 110, 230), (240, 120, 190), (150, 150, 90), (70, 210, 210))
#: The validation's first tab: the table of every number ``validate`` prints.
VALIDATION_SUMMARY = "Summary: MuJoCo against the SciPy references"
#: The title's end of a study's views of the runs that lost stability.
UNSTABLE_VIEW = "unstable runs (own scale)"
#: What the name of a run that lost stability (`Verdict.lost_stability`) carries in its
#: series names, status entries and 3D label.
UNSTABLE_MARK = "(unstable)"
CORNER_COLOURS = ((80, 145, 240), (240, 180, 60), (95, 200, 110), (230, 85, 75))
#: Colours of the quantities that share a view in a one-corner run.
QUANTITY_COLOURS = {
    "force_command": (240, 180, 60),
    "force_applied": (80, 145, 240),
    "road": (200, 175, 120),
    "sprung_displacement": (80, 145, 240),
    "unsprung_displacement": (240, 120, 60),
}


def sim_time_ns(t_s: np.ndarray) -> np.ndarray:
    """The ``sim_time`` values (int64 ns) written for sample times ``t_s`` (s), shape (n,).

    Rounded to the nearest nanosecond; Rerun's own float conversion truncates, which
    would put t = 0.003 s at 2 999 999 ns.
    """
    return np.round(np.asarray(t_s, dtype=float) * NS_PER_S).astype(np.int64)


def time_column(t_s: np.ndarray) -> rr.TimeColumn:
    """The ``sim_time`` index column of samples at ``t_s`` (s), shape (n,)."""
    return rr.TimeColumn(TIMELINE, duration=sim_time_ns(t_s).astype("timedelta64[ns]"))


def entity_part(name: str) -> str:
    """An entity-path part for a name: Rerun's own escaping (spaces, non-ASCII are kept)."""
    return rr.escape_entity_path_part(name)


def run_entity_path(run_path: str) -> str:
    """The entity path (under ``runs/``) of a run path: parts separated by '/', none
    empty, no control characters; each escaped for Rerun (`entity_part`).

    Raises
    ------
    InputError
        a run path that is not such a text.
    """
    if not isinstance(run_path, str) or not run_path or _CONTROL.search(run_path):
        raise InputError(
            f"bad run path {run_path!r}: a non-empty text without control "
            "characters, parts separated by '/' (e.g. 'paper-1/smc')"
        )
    parts = run_path.split("/")
    if any(not p.strip() for p in parts):
        raise InputError(f"bad run path {run_path!r}: an empty part between '/'")
    return "/".join(entity_part(p) for p in parts)


def series_name(symbol: str, corner: str, label: str, unit: str) -> str:
    """A series name: symbol, corner, run label, unit — those that are given."""
    parts = [p for p in (symbol, corner, label) if p]
    return f"{' '.join(parts)} ({unit})"


def evidence_tab(group: str) -> str:
    """The name of a study's evidence tab of one scenario (`study_blueprint`)."""
    return f"{group}: evidence"


def marked_label(label: str, stable: bool) -> str:
    """How a run's label names it: marked `UNSTABLE_MARK` if it lost stability (an empty
    label stays empty)."""
    return label if stable or not label else f"{label} {UNSTABLE_MARK}"


def controller_colour(name: str) -> tuple[int, int, int]:
    """The colour (RGB) of a controller, the same in every view of every recording: its
    entry of `RUN_COLOURS`, else one of `EXTRA_COLOURS` chosen by the name alone (CRC-32),
    so that it does not depend on the order in which runs are recorded."""
    if name in RUN_COLOURS:
        return RUN_COLOURS[name]
    return EXTRA_COLOURS[zlib.crc32(name.encode("utf-8")) % len(EXTRA_COLOURS)]


def palette(n: int) -> list[tuple[int, int, int]]:
    """``n`` colours (RGB): the corner colours, then the others, repeating."""
    colours = list(CORNER_COLOURS) + list(EXTRA_COLOURS) + list(RUN_COLOURS.values())
    return [colours[i % len(colours)] for i in range(n)]


def unit_slug(unit: str) -> str:
    """An entity-path-safe name for a unit (``m/s`` -> ``m_per_s``)."""
    slug = unit.replace("/", "_per_").replace("²", "2").replace(" ", "_").replace("(", "")
    slug = slug.replace(")", "").replace("+", "plus")
    return "".join(ch for ch in slug if ch.isalnum() or ch == "_") or "unitless"


@dataclasses.dataclass
class RunLayout:
    """What the blueprints need to know of one run.

    ``name`` is the run path as given, ``entity_path`` the same escaped for Rerun (the
    key of the mappings the blueprints take); ``label`` names its series in shared views.
    """

    label: str
    group: str = ""
    has_chassis_angles: bool = False
    controller_units: tuple[str, ...] = ()
    #: the controller's internal signals by unit: ((unit, (name, ...)), ...)
    controller_signals: tuple[tuple[str, tuple[str, ...]], ...] = ()
    #: the last sample time sent (s)
    t_end_s: float = 0.0
    has_validation_angles: bool = False
    has_validation: bool = False
    has_validation_corners: bool = False
    stable: bool = True
    #: the run has an actuator delay h(t) other than 0 (else no delay panel is drawn)
    has_delay: bool = False
    lane: int = 0
    name: str = ""
    entity_path: str = ""
    #: ((series entity, its number of columns: legend entries), ...) as logged
    series_columns: tuple[tuple[str, int], ...] = ()
    #: corners of the run's vehicle (columns of each per-corner series)
    n_corners: int = 1

    def columns(self, entity: str) -> int:
        """How many columns (legend entries) the run's ``entity`` has (1 if not said)."""
        return dict(self.series_columns).get(entity, 1)

    def set_columns(self, entity: str, n: int) -> None:
        """Record that the run's ``entity`` has ``n`` columns."""
        table = dict(self.series_columns)
        table[entity] = int(n)
        self.series_columns = tuple(table.items())


def controller_entities(
    signals: Sequence[tuple[str, Sequence[str]]], n_corners: int = 1
) -> list[tuple[str, str, tuple[str, ...]]]:
    """Where a run's controller internals go: (entity, unit, signal names) each.

    One entity per unit, ``controller/<unit slug>`` (`unit_slug`), holding its signals'
    columns (signal × corner); a unit whose columns would exceed `MAX_LEGEND_ENTRIES`
    (a car of several corners) is split into one entity per signal,
    ``controller/<unit slug>/<signal>``, so that each plot's legend fits.
    """
    out = []
    for unit, names in signals:
        base = f"{CONTROLLER_ROOT}/{unit_slug(unit)}"
        if len(names) * n_corners <= MAX_LEGEND_ENTRIES or len(names) == 1:
            out.append((base, unit, tuple(names)))
        else:
            out += [(f"{base}/{entity_part(n)}", unit, (n,)) for n in names]
    return out


def legend_height_px(entries: int) -> float:
    """The height (px) of a legend of ``entries`` rows (0 for none)."""
    return LEGEND_FRAME_PX + LEGEND_ROW_PX * entries if entries > 0 else 0.0


# -------------------------------------------------------------------------- blueprints


def _plot(
    name: str,
    contents: Sequence[str],
    y_range: tuple[float, float] | None = None,
    legend: bool = True,
    window_s: tuple[float, float] | None = None,
) -> rrb.TimeSeriesView:
    """A time-series view; the legend in the top right corner: the responses of the
    paper's scenarios have settled near 0, in the middle, by then (the bump and its
    transient are on the left), and the y ranges are about symmetric. ``window_s``:
    show only the samples of that time window (s), on an x axis of that window."""
    time_ranges = axis_x = None
    if window_s is not None:
        start, end = (rrb.TimeRangeBoundary.absolute(seconds=t) for t in window_s)
        time_ranges = rrb.VisibleTimeRange(TIMELINE, start=start, end=end)
        axis_x = rrb.TimeAxis(view_range=rrb.TimeRange(start=start, end=end))
    return rrb.TimeSeriesView(
        name=name,
        origin="/",
        contents=[f"+ /{path}" for path in contents] or ["- /**"],
        axis_y=rrb.ScalarAxis(range=y_range, zoom_lock=False) if y_range is not None else None,
        plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightTop, visible=legend),
        axis_x=axis_x,
        time_ranges=time_ranges,
    )


def _time_panel() -> rrb.TimePanel:
    """The time panel on ``sim_time``, collapsed to its one row of controls: expanded,
    it and its streams tree take a quarter of a 1000 px window's height (issue #18)."""
    return rrb.TimePanel(timeline=TIMELINE, state="collapsed")


def plot_height_px(rows: float, share: float = 1.0) -> float:
    """The height (px) of the plot area of one of ``rows`` views stacked in ``share`` of
    the window's height (`WINDOW_HEIGHT_PX`, less the chrome estimates)."""
    return (WINDOW_HEIGHT_PX - VIEWPORT_CHROME_PX) * share / rows - VIEW_CHROME_PX


def _readable(
    data_range: tuple[float, float] | None, height_px: float, entries: int = 0
) -> tuple[float, float] | None:
    """The y range of a plot ``height_px`` high showing ``data_range``, which the viewer
    labels (`ranges.labelled_range`), with room above the data for a legend of
    ``entries`` rows (`legend_height_px`; the viewer draws it over the plot's top right
    corner): the data's range is labelled on the height the legend leaves (at least
    `MIN_DATA_SHARE`), and the top extended by the legend's height at the same scale,
    so the labels stay as far apart. None (the viewer's own) when there is no data."""
    if data_range is None:
        return None
    legend = legend_height_px(entries)
    data_px = max(height_px - legend, MIN_DATA_SHARE * height_px)
    lo, hi = labelled_range(data_range[0], data_range[1], data_px)
    return lo, hi + (hi - lo) * (height_px - data_px) / data_px


def _columns(views: Sequence[rrb.View]) -> list[rrb.Vertical]:
    """Views stacked in columns of at most `MAX_PLOTS_PER_COLUMN`."""
    out = []
    for i in range(0, len(views), MAX_PLOTS_PER_COLUMN):
        out.append(rrb.Vertical(*views[i : i + MAX_PLOTS_PER_COLUMN]))
    return out


#: (centre x, centre z, width, height) of the cars of a 3D view (m).
Extent = tuple[float, float, float, float]


def _scene(
    name: str, paths: Sequence[str], extent: Extent, aspect: float = 1.0
) -> rrb.Spatial3DView:
    """The 3D view looking at the cars from the side (-y), across their lanes; ``aspect``:
    the view's width / height on screen (the validation's cars fill the window, 1.8)."""
    centre_x, centre_z, width, height = extent
    # far enough for the cars' whole width in a view about as wide as it is high (issue #18:
    # at 0.8 x the width, a pair's outer ends and a full car's wheels were cut off); a
    # wider view holds that width nearer
    distance = max(2.6, 1.1 * max(width / max(aspect, 1.0), 2.2 * height))
    return rrb.Spatial3DView(
        name=name,
        origin="/",
        contents=[f"+ /{RUNS_ROOT}/{path}/scene/**" for path in paths] or ["- /**"],
        background=rrb.Background(color=(28, 31, 38)),
        eye_controls=rrb.EyeControls3D(
            position=(centre_x, -distance, centre_z + 0.35 * distance),
            look_target=(centre_x, 0.0, centre_z),
            eye_up=(0.0, 0.0, 1.0),
        ),
    )


def _scenes(
    prefix: str,
    paths: Sequence[str],
    labels: Sequence[str],
    extents: Sequence[Extent],
    per_view: int,
    tabs_name: str | None = None,
    aspect: float = 1.0,
) -> rrb.View | rrb.Tabs:
    """The cars of ``paths`` (named by ``labels``) ``per_view`` to a 3D view, in tabs
    (named ``tabs_name``) when there are several views; ``extents``: one per view."""
    views = [
        _scene(
            f"{prefix}{' & '.join(labels[i : i + per_view])}",
            paths[i : i + per_view],
            extent,
            aspect,
        )
        for i, extent in zip(range(0, len(paths), per_view), extents, strict=False)
    ]
    if not views:
        return _scene(prefix.strip(), [], (0.0, 0.0, 1.0, 1.0))
    return views[0] if len(views) == 1 else rrb.Tabs(*views, name=tabs_name)


def _signals_title(names: Sequence[str]) -> str:
    """" V" in a view title when the entity holds one signal (of a split unit,
    `controller_entities`, or alone in its unit), else ""."""
    return f" {names[0]}" if len(names) == 1 else ""


def _documents(name: str, entity: str) -> rrb.TextDocumentView:
    return rrb.TextDocumentView(name=name, origin=f"/{entity}", contents=[f"+ /{entity}"])


def single_run_blueprint(
    run_path: str,
    layout: RunLayout,
    extent: Extent,
    y_ranges: Mapping[str, tuple[float, float]] | None = None,
) -> rrb.Blueprint:
    """Everything about one run (module docstring).

    ``y_ranges``: series entity (under the run's root, e.g. ``controller/m``) -> its data
    range; a plot's y range holds those of its entities and is labelled
    (`ranges.labelled_range`). Without (a run still streaming), the viewer's own.
    """
    root = f"{RUNS_ROOT}/{run_path}"
    y_ranges = y_ranges or {}
    specs: list[tuple[str, list[str]]] = [
        (SUSPENSION.view_name, [SUSPENSION.entity]),
        (TYRE.view_name, [TYRE.entity]),
        (ACCELERATION.view_name, [ACCELERATION.entity]),
    ]
    if layout.has_chassis_angles:  # several corners: one quantity per view
        specs += [
            (ANGLES.view_name, [ANGLES.entity]),
            (FORCE_APPLIED.view_name, [FORCE_APPLIED.entity]),
            (FORCE_COMMAND.view_name, [FORCE_COMMAND.entity]),
        ]
    else:
        specs += [
            ("Road, body and wheel (mm)", [s.entity for s in (ROAD, SPRUNG, UNSPRUNG)]),
            ("Actuator force (N)", [s.entity for s in (FORCE_COMMAND, FORCE_APPLIED)]),
        ]
    if layout.has_delay:  # a panel without data is left out
        specs.append((DELAY.view_name, [DELAY.entity]))
    internals = [
        (f"Controller internals{_signals_title(names)} ({unit})", [entity])
        for entity, unit, names in controller_entities(
            layout.controller_signals, layout.n_corners
        )
    ]
    # Up to two columns of plots beside the scene, as tall as they can be; more (a full
    # car's internals, one plot per signal; a quarter car's SMC: five units) put the
    # internals in a tab of their own, across the window's width.
    tabbed = len(specs) + len(internals) > 2 * MAX_PLOTS_PER_COLUMN
    if tabbed:
        internals = internals[: 3 * MAX_PLOTS_PER_COLUMN]
    else:
        specs, internals = specs + internals, []

    def plots_of(specs: Sequence[tuple[str, list[str]]], height: float) -> list[rrb.View]:
        return [
            _plot(
                name,
                [f"{root}/{e}" for e in entities],
                _readable(
                    union(y_ranges.get(e) for e in entities),
                    height,
                    sum(layout.columns(e) for e in entities),
                ),
            )
            for name, entities in specs
        ]

    rows = min(-(-len(specs) // 2), MAX_PLOTS_PER_COLUMN)
    top_bar = TAB_BAR_PX if tabbed else 0.0
    responses = plots_of(specs, plot_height_px(rows) - top_bar / rows)
    columns = [rrb.Vertical(*responses[i : i + rows]) for i in range(0, len(responses), rows)]
    texts = rrb.Tabs(
        rrb.TextLogView(name="Run status", origin=f"/{root}", contents=[f"+ /{root}/status"]),
        _documents("Metrics", f"{root}/metrics"),
        _documents("Run context", f"{root}/context"),
    )
    run = rrb.Horizontal(
        rrb.Vertical(_scene("Vehicle", [run_path], extent), texts, row_shares=[3, 2]),
        *columns,
        column_shares=[4, 3, 3][: 1 + len(columns)],
        name="Run",
    )
    if not tabbed:
        return rrb.Blueprint(run, _time_panel(), collapse_panels=True)
    grid_columns = 2 if len(internals) <= 4 else 3 if len(internals) <= 6 else 4
    grid_rows = -(-len(internals) // grid_columns)
    height = plot_height_px(grid_rows) - TAB_BAR_PX / grid_rows
    own = rrb.Grid(
        *plots_of(internals, height),
        grid_columns=grid_columns,
        name="Controller internals",
    )
    return rrb.Blueprint(rrb.Tabs(run, own), _time_panel(), collapse_panels=True)


def study_blueprint(
    runs: Mapping[str, RunLayout],
    y_ranges: Mapping[tuple[str, str], tuple[float, float]],
    extents: Mapping[str, Sequence[Extent]],
    active_tab: int = 0,
    unstable_y_ranges: Mapping[tuple[str, str], tuple[float, float]] | None = None,
    run_y_ranges: Mapping[tuple[str, str], tuple[float, float]] | None = None,
) -> rrb.Blueprint:
    """The summary tab, then one tab per group of runs (module docstring).

    A run that lost stability (``layout.stable`` false) is in none of the shared plots:
    the paper's four figures of the group's unstable runs are views of their own, in
    tabs beside the metrics, each on the unstable runs' own y range.

    Parameters
    ----------
    runs
        run path -> layout; ``layout.group`` is the tab (the scenario).
    y_ranges
        (group, series entity) -> y range from the stable runs of the group.
    extents
        group -> where its cars stand in each of its 3D views (`STUDY_CARS_PER_VIEW`
        cars each, in lane order).
    active_tab
        the tab shown first (0: the summary).
    unstable_y_ranges
        (group, series entity) -> y range from the unstable runs of the group.
    run_y_ranges
        (run path, series entity) -> y range of one run (its internals' views).
    """
    unstable_y_ranges = unstable_y_ranges or {}
    summary = rrb.Horizontal(
        _documents("Tables 1–2: ours / the paper's", f"{SUMMARY_ROOT}/tables"),
        rrb.Vertical(
            _documents("The paper's claims", f"{SUMMARY_ROOT}/claims"),
            _documents("Lyapunov audit", f"{SUMMARY_ROOT}/lyapunov"),
        ),
        name="Summary",
        column_shares=[5, 4],
    )
    tabs: list[rrb.Container] = [summary]
    groups: dict[str, list[str]] = {}
    for path, layout in runs.items():
        groups.setdefault(layout.group, []).append(path)
    for group, paths in groups.items():
        stable = [p for p in paths if runs[p].stable]
        unstable = [p for p in paths if not runs[p].stable]
        # Two by two, so each plot is tall enough for its legend; each has its legend
        # (a reviewer maximising one plot must still be able to decode it).
        plots: list[rrb.View] = [
            _plot(
                f"{group}: {series.view_name}",
                [f"{RUNS_ROOT}/{p}/{series.entity}" for p in stable],
                _readable(
                    y_ranges.get((group, series.entity)),
                    plot_height_px(2),
                    sum(runs[p].columns(series.entity) for p in stable),
                ),
            )
            for series in PAPER_FIGURE_SERIES
        ]
        texts: list[rrb.View] = [
            _documents(
                f"{group}: metrics",
                f"{SUMMARY_ROOT}/metrics/{rr.escape_entity_path_part(group or 'all')}",
            ),
            rrb.TextLogView(
                name=f"{group}: run status",
                origin="/",
                contents=[f"+ /{RUNS_ROOT}/{p}/status" for p in paths],
            ),
        ]
        side: list[rrb.View | rrb.Container] = [
            _scenes(
                f"{group}: cars ",
                paths,
                [marked_label(runs[p].label, runs[p].stable) for p in paths],
                extents[group],
                STUDY_CARS_PER_VIEW,
            ),
            rrb.Tabs(*texts),
        ]
        if unstable:
            side.append(
                rrb.Tabs(
                    *(
                        _plot(
                            f"{group}: {series.view_name}, {UNSTABLE_VIEW}",
                            [f"{RUNS_ROOT}/{p}/{series.entity}" for p in unstable],
                            _readable(
                                unstable_y_ranges.get((group, series.entity)),
                                plot_height_px(1, 3 / 8) - TAB_BAR_PX,
                                sum(runs[p].columns(series.entity) for p in unstable),
                            ),
                        )
                        for series in PAPER_FIGURE_SERIES
                    )
                )
            )
        tabs.append(
            rrb.Horizontal(
                rrb.Vertical(*side, row_shares=[3, 2, 3][: len(side)]),
                rrb.Grid(*plots, grid_columns=2),
                name=group,
                column_shares=[2, 3],
            )
        )
        tabs.append(_evidence_tab(group, paths, runs, y_ranges, run_y_ranges or {}))
    return rrb.Blueprint(
        rrb.Tabs(*tabs, active_tab=min(active_tab, len(tabs) - 1)),
        _time_panel(),
        collapse_panels=True,
    )


def _evidence_tab(
    group: str,
    paths: Sequence[str],
    runs: Mapping[str, RunLayout],
    y_ranges: Mapping[tuple[str, str], tuple[float, float]],
    run_y_ranges: Mapping[tuple[str, str], tuple[float, float]],
) -> rrb.Grid | rrb.Tabs:
    """A scenario's tab "<group>: evidence": the suspension deflection of the stable runs
    in the first and the last `ZOOM_WINDOW_S`, the road and the delay h(t) under the
    stable runs (the scenario's, the same for all; the delay only if there is one), and
    the controllers' internal signals, one view per run and unit (the SMC's V(t), its
    switches α and the variables z1..z4; a run that lost stability's views are its own,
    named `UNSTABLE_VIEW`), each on the run's own range (``run_y_ranges``: (run entity
    path, series entity) -> range). With internals, the tab holds two: "<group>:
    responses and inputs" and "<group>: controller internals"."""
    stable = [p for p in paths if runs[p].stable]
    end_s = max((runs[p].t_end_s for p in paths), default=0.0)

    def legend(entity: str) -> int:
        return sum(runs[p].columns(entity) for p in stable)

    # (name, contents, data range, time window, legend entries)
    specs: list[
        tuple[str, list[str], tuple[float, float] | None, tuple[float, float] | None, int]
    ]
    specs = [
        (
            f"{group}: {SUSPENSION.view_name}, first {ZOOM_WINDOW_S:g} s",
            [f"{RUNS_ROOT}/{p}/{SUSPENSION.entity}" for p in stable],
            y_ranges.get((group, SUSPENSION.entity)),
            (0.0, ZOOM_WINDOW_S),
            legend(SUSPENSION.entity),
        ),
        (  # the range of the samples in the window (`LAST_WINDOW`)
            f"{group}: {SUSPENSION.view_name}, last {ZOOM_WINDOW_S:g} s",
            [f"{RUNS_ROOT}/{p}/{SUSPENSION.entity}" for p in stable],
            y_ranges.get((group, SUSPENSION.entity + LAST_WINDOW)),
            (max(0.0, end_s - ZOOM_WINDOW_S), end_s),
            legend(SUSPENSION.entity),
        ),
        (
            f"{group}: {ROAD.view_name}",
            [f"{RUNS_ROOT}/{p}/{ROAD.entity}" for p in stable],
            y_ranges.get((group, ROAD.entity)),
            None,
            legend(ROAD.entity),
        ),
    ]
    if any(runs[p].has_delay for p in paths):
        specs.append(
            (
                f"{group}: {DELAY.view_name} h(t)",
                [f"{RUNS_ROOT}/{p}/{DELAY.entity}" for p in stable],
                y_ranges.get((group, DELAY.entity)),
                None,
                legend(DELAY.entity),
            )
        )
    n_inputs = len(specs)
    for p in paths:
        for entity, unit, names in controller_entities(
            runs[p].controller_signals, runs[p].n_corners
        ):
            # the run's own range: another controller's internals of the same unit share
            # the entity's name, not its scale
            span = run_y_ranges.get((p, entity))
            apart = "" if runs[p].stable else f", {UNSTABLE_VIEW}"
            specs.append(
                (
                    f"{group}: {runs[p].label} {', '.join(names)} ({unit}){apart}",
                    [f"{RUNS_ROOT}/{p}/{entity}"],
                    span,
                    None,
                    runs[p].columns(entity),
                )
            )
    # The responses and inputs in a 2 x 2 grid, the internals in a grid of their own
    # beside it (sub-tabs): in one grid of 3 x 4 a legend of six runs covered the data.
    inputs, internals = specs[:n_inputs], specs[n_inputs:]

    def grid(specs: Sequence, name: str, tabs: int) -> rrb.Grid:
        columns = 2 if len(specs) <= 4 else 3
        rows = -(-len(specs) // columns)
        height = plot_height_px(rows) - tabs * TAB_BAR_PX / rows
        plots = [
            _plot(name, contents, _readable(span, height, entries), window_s=window)
            for name, contents, span, window, entries in specs
        ]
        return rrb.Grid(*plots, grid_columns=columns, name=name)

    if not internals:
        return grid(inputs, evidence_tab(group), 1)
    return rrb.Tabs(
        grid(inputs, f"{group}: responses and inputs", 2),
        grid(internals, f"{group}: controller internals", 2),
        name=evidence_tab(group),
    )


def validation_blueprint(
    runs: Mapping[str, RunLayout],
    extents: Sequence[Extent],
    active_tab: int = 0,
    y_ranges: Mapping[tuple[str, str], tuple[float, float]] | None = None,
) -> rrb.Blueprint:
    """The summary tab and one plot per case (module docstring).

    ``y_ranges``: (run entity path, series entity) -> its data range, from which each
    case's plot gets a labelled y range (`ranges.labelled_range`).
    """
    paths = list(runs)
    y_ranges = y_ranges or {}
    # The table of every number validate prints needs the window's width: the cars are
    # in a tab of their own.
    summary = _documents(VALIDATION_SUMMARY, f"{SUMMARY_ROOT}/validation")
    cars = _scenes(
        "Cases ",
        paths,
        [runs[p].label for p in paths],
        extents,
        VALIDATION_CARS_PER_VIEW,
        tabs_name="Cars (by case letter)",
        aspect=CARS_TAB_ASPECT,
    )
    # (no container of a single child: the viewer's JSON gives its contents as one text,
    # which tools reading it take apart character by character)
    name = "Cars (by case letter)"
    cars_tab = cars if isinstance(cars, rrb.Tabs) else rrb.Horizontal(cars, name=name)

    def grid(series: Series, has: str, name: str, tabs: int = 1) -> rrb.Grid | None:
        """One plot per case: three to a row, four beyond nine cases (14 cases in rows of
        three were plots of 136 px, the legend's rows left the data 78)."""
        cases = [p for p in paths if getattr(runs[p], has)]
        if not cases:
            return None
        columns = 3 if len(cases) <= 9 else 4
        rows = -(-len(cases) // columns)
        height = plot_height_px(rows) - tabs * TAB_BAR_PX / rows
        plots = [
            _plot(
                f"{runs[p].name or p}: {series.view_name}",
                [f"{RUNS_ROOT}/{p}/{series.entity}"],
                _readable(
                    y_ranges.get((p, series.entity)), height, runs[p].columns(series.entity)
                ),
            )
            for p in cases
        ]
        return rrb.Grid(*plots, grid_columns=columns, name=name)

    tabs: list[rrb.Container | rrb.View] = [summary, cars_tab]
    tabs.append(
        grid(VALIDATION_POSITIONS, "has_validation", "Cases: position differences")
        or rrb.Grid(name="Cases: position differences")
    )
    angles = grid(VALIDATION_ANGLES, "has_validation_angles", "Cases: body angle differences")
    if angles is not None:
        tabs.append(angles)
    # per corner: the bodies' and the wheels' in two sub-tabs (a legend a row per corner)
    each = ((VALIDATION_CORNERS, "body z_s"), (VALIDATION_WHEEL_CORNERS, "wheel z_u"))
    corners = [
        grid(series, "has_validation_corners", f"Cases: per-corner {what} differences", 2)
        for series, what in each
    ]
    if corners[0] is not None:
        tabs.append(rrb.Tabs(*corners, name="Cases: per-corner differences"))
    return rrb.Blueprint(
        rrb.Tabs(*tabs, active_tab=min(active_tab, len(tabs) - 1)),
        _time_panel(),
        collapse_panels=True,
    )
