"""Reading qcar_mj recordings back for the tests, with `rerun.chunk.RrdReader` only.

`read_columns` gives every entity's components (temporal rows sorted by ``sim_time``,
static ones under ``"static"``); `read_blueprint` gives the newest stored layout as views
and containers, so tests can check what a reviewer sees without a viewer.
"""

from __future__ import annotations

import dataclasses
import subprocess
import uuid
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from qcar_mj.recording import viewer


def chunks(path: Path):
    """The recording's chunks (works with and without an RRD footer)."""
    reader = RrdReader(path)
    (store,) = reader.recordings()
    return reader.stream(store=store).to_chunks()


def _columns(chunk) -> dict[str, list]:
    batch = chunk.to_record_batch()
    out = {}
    for name, column in zip(batch.schema.names, batch.columns, strict=True):
        if name == "rerun.controls.RowId":
            continue
        if pa.types.is_duration(column.type) or pa.types.is_timestamp(column.type):
            column = column.cast(pa.int64())
        out[name] = column.to_pylist()
    return out


def read_columns(path: Path) -> dict[str, dict[str, list]]:
    """entity path -> column name -> values, temporal rows sorted by sim_time (int64 ns).

    Static rows go under the key ``"static"`` of the entity: {entity: {"static": {...}}}.
    """
    temporal: dict[str, list[dict]] = {}
    static: dict[str, dict] = {}
    for chunk in chunks(path):
        columns = _columns(chunk)
        if chunk.is_static:
            static.setdefault(chunk.entity_path, {}).update({k: v[-1] for k, v in columns.items()})
        else:
            temporal.setdefault(chunk.entity_path, []).append(columns)
    out: dict[str, dict[str, list]] = {}
    for entity, parts in temporal.items():
        names = sorted({name for part in parts for name in part})
        merged = {name: [v for part in parts for v in part.get(name, [None] * len(
            part["sim_time"]))] for name in names}  # fmt: skip
        order = np.argsort(merged["sim_time"], kind="stable")
        out[entity] = {name: [values[i] for i in order] for name, values in merged.items()}
    for entity, columns in static.items():
        out.setdefault(entity, {})["static"] = columns
    return out


def scalars(columns: dict[str, dict[str, list]], entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(sim_time ns (n,), values (n, k)) of a Scalars entity."""
    data = columns[entity]
    return np.array(data["sim_time"], dtype=np.int64), np.array(data["Scalars:scalars"])


def series_names(columns, entity: str) -> list[str]:
    return columns[entity]["static"]["SeriesLines:names"]


def status_entries(columns, run_entity: str) -> list[tuple[str, str]]:
    """(text, level) of each status entry of a run, in time order, as stored: each text
    begins with the run's name, "paper-2 / hinf: ..." (`status_run_names`)."""
    data = columns[f"{run_entity}/status"]
    return [(t[0], lv[0]) for t, lv in zip(data["TextLog:text"], data["TextLog:level"],
                                           strict=True)]  # fmt: skip


def status_run_names(columns, run_entity: str) -> list[str]:
    """The run name that begins each status entry of a run (the text before ": ")."""
    return [text.split(": ", 1)[0] for text, _ in status_entries(columns, run_entity)]


def status(columns, run_entity: str) -> list[tuple[str, str]]:
    """(text after the run's name, level) of each status entry of a run, in time order."""
    entries = status_entries(columns, run_entity)
    assert all(": " in text for text, _ in entries), entries
    return [(text.split(": ", 1)[1], level) for text, level in entries]


def document(columns, entity: str) -> str:
    return columns[entity]["static"]["TextDocument:text"][0]


@dataclasses.dataclass
class View:
    name: str
    kind: str  # "TimeSeries", "3D", "TextDocument", "TextLog"
    queries: list[str]
    y_range: tuple[float, float] | None
    legend_visible: bool | None


@dataclasses.dataclass
class Container:
    kind: int  # rerun's ContainerKind: 1 tabs, 2 horizontal, 3 vertical, 4 grid
    name: str | None
    contents: list[str]  # "view/<id>" or "container/<id>"
    active_tab: str | None


@dataclasses.dataclass
class Blueprint:
    root: str
    views: dict[str, View]
    containers: dict[str, Container]

    def name_of(self, item: str) -> str | None:
        """The name of a container or view ("container/<id>", "view/<id>")."""
        return (self.containers.get(item) or self.views[item]).name

    def tabs(self) -> list[str]:
        """Names of the root tabs (containers or views)."""
        return [self.name_of(c) for c in self.containers[self.root].contents]

    def views_under(self, item: str) -> list[View]:
        """The views inside a container (or the view itself), depth first."""
        if item.startswith("view/"):
            return [self.views[item]]
        return [v for child in self.containers[item].contents for v in self.views_under(child)]

    def tab(self, name: str) -> str:
        (item,) = [c for c in self.containers[self.root].contents if self.name_of(c) == name]
        return item

    def view(self, name: str) -> View:
        (view,) = [v for v in self.views.values() if v.name == name]
        return view


def read_blueprint(path: Path) -> Blueprint:
    """The newest blueprint stored in the file (a recording re-sends its layout as runs
    are added; the newest has the greatest log_time)."""
    reader = RrdReader(path)
    entries = reader.blueprints()
    assert entries, "no blueprint in the file"
    best = None
    for entry in entries:
        rows: dict[str, dict] = {}
        newest = 0
        for chunk in reader.stream(store=entry).to_chunks():
            columns = _columns(chunk)
            newest = max([newest, *columns.get("log_time", [0])])
            rows.setdefault(chunk.entity_path.lstrip("/"), {}).update(
                {k: v[-1] for k, v in columns.items()}
            )
        if best is None or newest > best[0]:
            best = (newest, rows)
    rows = best[1]
    views, containers = {}, {}
    for entity, row in rows.items():
        parts = entity.split("/")
        if parts[0] == "view" and len(parts) == 2:
            key = entity
            sub = {k: v for e, r in rows.items() if e.startswith(key + "/") for k, v in r.items()}
            y_range = sub.get("ScalarAxis:range")
            views[key] = View(
                name=(row.get("ViewBlueprint:display_name") or [None])[0],
                kind=row["ViewBlueprint:class_identifier"][0],
                queries=[q for q in (sub.get("ViewContents:query") or [])],
                y_range=tuple(y_range[0]) if y_range else None,
                legend_visible=(sub.get("PlotLegend:visible") or [None])[0],
            )
        elif parts[0] == "container":
            active = row.get("ContainerBlueprint:active_tab")
            containers[entity] = Container(
                kind=row["ContainerBlueprint:container_kind"][0],
                name=(row.get("ContainerBlueprint:display_name") or [None])[0],
                contents=list(row.get("ContainerBlueprint:contents") or []),
                active_tab=active[0] if active else None,
            )
    root = rows["viewport"]["ViewportBlueprint:root_container"][0]  # the UUID's 16 bytes
    root = f"container/{uuid.UUID(bytes=bytes(root))}"
    return Blueprint(root=root, views=views, containers=containers)


#: The viewer (Rerun 0.41, egui_plot) labels y grid lines at multiples of 10^k at full
#: contrast when they are this far apart on screen (px; fainter from 20 px, none below:
#: seen at 1600 x 1000), and a label within half its text height of the plot's edge is
#: clipped or left out.
VIEWER_LABEL_SPACING_PX = 30.0
VIEWER_LABEL_HALF_HEIGHT_PX = 7.0


def labelled_ticks(y_range: tuple[float, float], height_px: float) -> list[float]:
    """The y values the viewer writes on an axis showing ``y_range`` on ``height_px``:
    the multiples of the smallest 10^k at least `VIEWER_LABEL_SPACING_PX` apart, not
    within `VIEWER_LABEL_HALF_HEIGHT_PX` of an edge (a model of what was seen)."""
    lo, hi = y_range
    per_px = (hi - lo) / height_px
    step = 10.0 ** np.ceil(np.log10(VIEWER_LABEL_SPACING_PX * per_px))
    edge = VIEWER_LABEL_HALF_HEIGHT_PX * per_px
    first, last = np.ceil((lo + edge) / step), np.floor((hi - edge) / step)
    return [float(k * step) + 0.0 for k in np.arange(first, last + 1)]


def all_queries(path: Path) -> list[str]:
    return [q for v in read_blueprint(path).views.values() for q in v.queries]


def rerun_verify(path: Path, *extra: str) -> subprocess.CompletedProcess:
    executable = viewer.viewer_executable()
    if executable is None:
        pytest.skip("the rerun command is not installed")
    return subprocess.run(
        [executable, "rrd", "verify", *extra, str(path)], capture_output=True, text=True
    )
