"""The 3D scene of a recorded run: the body, every wheel, spring, damper, actuator force
and the road under each track, scrolling by.

The car stays at its place (x of each corner fixed) and the road moves under it: each
frame draws every track's profile from behind the rear axle to ahead of the front axle,
z_r(x, t) = road(t + (x − x_front) / V), the height the front wheel will meet (or has
met) at that distance; the wheels ride on it. V is the road's own speed, or
`DRAWING_SPEED_M_PER_S` for a road defined in time (a stated drawing choice). The
vertical motion can be exaggerated by a stated factor (``motion_scale``; 1 = true
scale): every displacement and angle is multiplied by it, the geometry is not. The
geometry is a drawing (`SceneGeometry`), not the model's: only the corners' x and y are
the vehicle's.

The road the wheels ride on is drawn at the motion's scale (true scale, or exaggerated
with it). A road whose relief would still be a few pixels at that scale (an ISO road:
±15 mm rms seen from 6 m away) is drawn a second time beside each track, its height
alone multiplied by a stated factor (`RoadDrawing.with_relief`): the "road relief" strip,
in front of the car for the right (or only) track and behind it for the left one,
labelled "road relief ×N (height only)". The wheels ride on the first, not on it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import rerun as rr

from qcar_mj.inputs.roads import Road
from qcar_mj.inputs.tracks import CornerRoads

__all__ = [
    "ARROW_CLEARANCE_M",
    "CHASSIS_RGBA",
    "DAMPER_RGBA",
    "DAMPER_WIDTH_UI_POINTS",
    "DRAWING_SPEED_M_PER_S",
    "FORCE_RGBA",
    "FORCE_WIDTH_UI_POINTS",
    "LABEL_HEIGHT_M",
    "MAX_ARROW_M",
    "RELIEF_LABEL_DEPTH_M",
    "RELIEF_LABEL_RGB",
    "RELIEF_OFFSET_M",
    "RELIEF_RGBA",
    "RELIEF_TARGET_M",
    "RELIEF_VISIBLE_M",
    "ROAD_RGBA",
    "ROAD_WIDTH_UI_POINTS",
    "SPRING_COILS",
    "SPRING_HALF_WIDTH_M",
    "SPRING_RGBA",
    "SPRING_WIDTH_UI_POINTS",
    "WHEEL_RGBA",
    "RoadDrawing",
    "SceneGeometry",
    "body_quaternions",
    "log_road_relief",
    "log_scene_label",
    "log_static_scene",
    "relief_factor",
    "send_scene",
    "unit_spring",
]

#: Colours (RGBA), chosen to stand out on the viewer's dark background.
CHASSIS_RGBA = (90, 150, 235, 150)
WHEEL_RGBA = (175, 178, 188, 255)
ROAD_RGBA = (225, 200, 140, 255)
SPRING_RGBA = (250, 210, 60, 255)
DAMPER_RGBA = (90, 225, 225, 255)
#: White: the bodies wear their controller's colour (red for the SMC), an arrow must not.
FORCE_RGBA = (245, 245, 245, 255)
#: Line widths (UI points, so that zooming does not thicken them).
SPRING_WIDTH_UI_POINTS = 2.5
DAMPER_WIDTH_UI_POINTS = 6.0
ROAD_WIDTH_UI_POINTS = 3.0
FORCE_WIDTH_UI_POINTS = 4.0
#: How far above the body's top the run's label stands (m): seen from the views' raised
#: camera, a label nearer the body is drawn over its top face, the label's text in the
#: body's own colour (issue #18: "hinf" blue on blue); this high it stands on the dark
#: background.
LABEL_HEIGHT_M = 0.45
#: Windings and half width (m) of the drawn suspension spring.
SPRING_COILS = 8
SPRING_HALF_WIDTH_M = 0.06
#: The force arrows are clipped to this length (m): a diverging run's forces would
#: otherwise hide the cars.
MAX_ARROW_M = 0.4
#: How far in front of the wheel (towards the viewer, -y) the force arrows are drawn (m).
ARROW_CLEARANCE_M = 0.08
#: The speed at which a road defined in time (sine, step) is drawn (m/s): a drawing choice.
DRAWING_SPEED_M_PER_S = 10.0
#: Our choices for the road relief strip (module docstring): drawn when the road's peak
#: height at the motion's scale is below `RELIEF_VISIBLE_M` (a 0.1 m bump is seen; an ISO
#: class C road's 51 mm peak is not, among its ±15 mm), with the 1-2-5 factor that brings
#: the peak nearest below `RELIEF_TARGET_M`; `RELIEF_OFFSET_M` beside the track.
RELIEF_VISIBLE_M = 0.08
RELIEF_TARGET_M = 0.3
RELIEF_OFFSET_M = 0.55
#: How far below z = 0 the relief strip's label stands (m): under the strip's peaks.
RELIEF_LABEL_DEPTH_M = 0.35
RELIEF_RGBA = (240, 140, 90, 255)
RELIEF_LABEL_RGB = (240, 140, 90)


@dataclasses.dataclass(frozen=True)
class SceneGeometry:
    """Where the 3D view draws a vehicle (m, at static equilibrium), and how.

    Attributes
    ----------
    wheel_radius_m, wheel_half_width_m
        the wheel cylinders (axle along y).
    wheel_centre_height_m
        the wheel centre at z_u = 0 (on a road at z_r = 0).
    chassis_height_m
        the body's centre at heave 0; its box is ``chassis_half_height_m``
        high on each side, and reaches `chassis_margin_x_m` beyond the axles.
    strut_offset_x_m
        the spring is drawn this far ahead of the corner, the damper as
        far behind it, the actuator force arrows at the corner.
    road_margin_m
        how far the road is drawn beyond the axles; road_step_m its spacing.
    force_arrow_m_per_N
        the arrows' length per newton (1 kN -> 0.25 m).
    lane_spacing_m, row_spacing_m, lanes_per_row
        several cars in one view stand side
        by side across it (along x), ``lanes_per_row`` in a row, further rows below
        (along -z), never behind each other; ``lane_spacing_m`` is the most, for a
        full car: shorter cars stand their own length and ``lane_gap_m`` apart
        (`spacing_for_m`), so that a view of two quarter cars frames them large.
    motion_scale
        factor on every displacement and angle (1 = true scale).
    frame_rate_hz
        frames of the scene per second of simulated time (the plots keep
        every sample).
    """

    wheel_radius_m: float = 0.3
    wheel_half_width_m: float = 0.1
    wheel_centre_height_m: float = 0.3
    chassis_height_m: float = 1.0
    chassis_half_height_m: float = 0.1
    chassis_margin_x_m: float = 0.45
    chassis_min_half_width_m: float = 0.3
    strut_offset_x_m: float = 0.1
    road_margin_m: float = 1.5
    road_step_m: float = 0.15
    force_arrow_m_per_N: float = 2.5e-4
    lane_spacing_m: float = 4.2
    lane_gap_m: float = 1.3
    row_spacing_m: float = 1.8
    lanes_per_row: int = 6
    motion_scale: float = 1.0
    frame_rate_hz: float = 50.0

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
                raise ValueError(f"SceneGeometry: {field.name} must be > 0, got {value!r}")

    def half_size_m(
        self, corners: Sequence[tuple[str, float, float]]
    ) -> tuple[float, float, float]:
        """Half extents of the body box over the corners ``(name, x, y)`` (m)."""
        xs = [x for _, x, _ in corners]
        ys = [y for _, _, y in corners]
        half_x = max(map(abs, xs)) + self.chassis_margin_x_m
        half_y = max(
            self.chassis_min_half_width_m, max(map(abs, ys)) - 1.5 * self.wheel_half_width_m
        )
        return (half_x, half_y, self.chassis_half_height_m)

    def spacing_for_m(self, corners: Sequence[tuple[str, float, float]]) -> float:
        """The lane spacing (m) for cars no longer than one with these ``corners``: its
        body's length and `lane_gap_m`, at most `lane_spacing_m`."""
        return min(self.lane_spacing_m, 2.0 * self.half_size_m(corners)[0] + self.lane_gap_m)

    def lane_position_m(
        self, lane: int, spacing_m: float | None = None
    ) -> tuple[float, float, float]:
        """Where car number ``lane`` of a view stands (m), lanes ``spacing_m`` apart
        (default `lane_spacing_m`)."""
        row, column = divmod(lane, self.lanes_per_row)
        spacing = self.lane_spacing_m if spacing_m is None else spacing_m
        return (column * spacing, 0.0, -row * self.row_spacing_m)

    def lanes_extent_m(
        self,
        n: int,
        corners: Sequence[tuple[str, float, float]],
        first: int = 0,
        spacing_m: float | None = None,
    ) -> tuple[float, float, float, float]:
        """(centre x, centre z, width, height) of the ``n`` cars' lanes from lane
        ``first`` on, in one view (m), lanes ``spacing_m`` apart (`lane_position_m`)."""
        positions = [
            self.lane_position_m(lane, spacing_m) for lane in range(first, first + max(n, 1))
        ]
        xs = [p[0] for p in positions]
        zs = [p[2] for p in positions]
        car = 2.0 * self.half_size_m(corners)[0]
        width = max(xs) - min(xs) + car
        height = max(zs) - min(zs) + self.chassis_height_m + self.wheel_radius_m
        centre_z = (max(zs) + min(zs)) / 2 + 0.55
        return ((max(xs) + min(xs)) / 2, centre_z, width, height)


def unit_spring() -> np.ndarray:
    """A zig-zag from (0, 0, 0) to (0, 0, 1), shape (2 * SPRING_COILS + 3, 3) (m)."""
    n = 2 * SPRING_COILS
    z = np.concatenate(([0.0], np.linspace(0.1, 0.9, n + 1), [1.0]))
    x = np.zeros_like(z)
    x[1:-1] = SPRING_HALF_WIDTH_M * np.where(np.arange(n + 1) % 2 == 0, 1.0, -1.0)
    x[1], x[-2] = 0.0, 0.0
    return np.column_stack((x, np.zeros_like(z), z))


def body_quaternions(pitch_rad: np.ndarray, roll_rad: np.ndarray) -> np.ndarray:
    """xyzw quaternions (n, 4) of the body: pitch about y, then roll about x (the joint
    chain of the model), q = q_y(θ) q_x(φ)."""
    cy, sy = np.cos(0.5 * pitch_rad), np.sin(0.5 * pitch_rad)
    cx, sx = np.cos(0.5 * roll_rad), np.sin(0.5 * roll_rad)
    return np.column_stack((cy * sx, sy * cx, -sy * sx, cy * cx))


@dataclasses.dataclass(frozen=True, eq=False)
class RoadDrawing:
    """The road of each track as a function of distance along the car and time.

    ``tracks`` are (y of the track (m), the track's profile as met by its front-most
    corner, x of that corner (m), speed (m/s)).
    """

    tracks: tuple[tuple[float, Road, float, float], ...]
    #: the road relief strip's factor on heights (`with_relief`), None: no relief strip
    relief_scale: float | None = None
    #: how far the road is drawn beyond the axles (m; `within`), None: the geometry's
    margin_m: float | None = None

    def within(
        self, spacing_m: float, corners: Sequence[tuple[str, float, float]], geometry: SceneGeometry
    ) -> RoadDrawing:
        """This drawing with its road kept within a lane ``spacing_m`` wide (the roads of
        neighbouring cars, different in a validation, drawn over each other otherwise),
        at most ``geometry.road_margin_m`` beyond the axles."""
        xs = [x for _, x, _ in corners]
        room = 0.5 * (spacing_m - (max(xs) - min(xs))) - 0.05
        return dataclasses.replace(self, margin_m=max(0.3, min(geometry.road_margin_m, room)))

    def peak_height_m(self, duration_s: float, margin_m: float, step_m: float) -> float:
        """The largest |z_r| (m) any drawn strip shows over a run of ``duration_s`` (s),
        the strips reaching ``margin_m`` beyond the corners, sampled every ``step_m``."""
        peak = 0.0
        for _, road, _, speed in self.tracks:
            lead = 2.0 * margin_m / speed + 10.0 / speed  # behind the rear axle, ahead
            n = int(min(2e5, (duration_s + 2 * lead) * speed / step_m)) + 2
            z, _ = road.profile(np.linspace(-lead, duration_s + lead, n))
            finite = z[np.isfinite(z)]
            if finite.size:
                peak = max(peak, float(np.max(np.abs(finite))))
        return peak

    def with_relief(self, duration_s: float, geometry: SceneGeometry) -> RoadDrawing:
        """This drawing with a road relief strip (`relief_factor`) when its road would be
        hard to see at ``geometry.motion_scale`` over a run of ``duration_s`` (s)."""
        if not np.isfinite(duration_s) or duration_s <= 0:
            return self
        peak = self.peak_height_m(duration_s, geometry.road_margin_m, 0.5 * geometry.road_step_m)
        factor = relief_factor(peak, geometry.motion_scale)
        return dataclasses.replace(self, relief_scale=factor)

    @classmethod
    def from_corner_roads(
        cls, roads: CornerRoads, corners: Sequence[tuple[str, float, float]]
    ) -> RoadDrawing:
        """One track per side that has corners (the left one for a car on its centre line)."""
        by_side: dict[str, tuple[float, Road, float]] = {}
        for (_, x, y), road in zip(corners, roads.roads, strict=True):
            side = "right" if y < 0 else "left"
            base = getattr(road, "road", road)  # a trailing corner's road is a shifted one
            current = by_side.get(side)
            if current is None or x > current[2]:
                by_side[side] = (y, base, x)
        out = []
        for side in ("left", "right"):
            if side in by_side:
                y, road, x = by_side[side]
                ys = [cy for _, _, cy in corners if (cy < 0) == (side == "right")]
                y_track = float(np.mean(ys)) if ys else y
                speed = roads.tracks.speed_for(road) or DRAWING_SPEED_M_PER_S
                out.append((y_track, road, x, float(speed)))
        return cls(tuple(out))

    def strips(self, t_s: np.ndarray, x_m: np.ndarray, scale: float) -> np.ndarray:
        """Strip points (n_t, n_tracks, n_x, 3) at times ``t_s`` over positions ``x_m``."""
        out = np.empty((len(t_s), len(self.tracks), len(x_m), 3))
        for k, (y, road, x_front, speed) in enumerate(self.tracks):
            times = t_s[:, None] + (x_m[None, :] - x_front) / speed
            z, _ = road.profile(times)
            out[:, k, :, 0] = x_m
            out[:, k, :, 1] = y
            out[:, k, :, 2] = scale * z
        return out


def relief_factor(peak_m: float, motion_scale: float = 1.0) -> float | None:
    """The road relief strip's factor on heights for a road of peak height ``peak_m``
    (m) drawn at ``motion_scale``: None if the road is seen as drawn (``motion_scale ×
    peak_m >= RELIEF_VISIBLE_M``) or flat (0), else the 1, 2 or 5 × 10^k nearest below
    ``RELIEF_TARGET_M / peak_m`` (and above ``motion_scale``)."""
    if not peak_m > 0.0 or motion_scale * peak_m >= RELIEF_VISIBLE_M:
        return None
    ideal = RELIEF_TARGET_M / peak_m
    k = math.floor(math.log10(ideal))
    factor = max(m * 10.0**k for m in (1, 2, 5) if m * 10.0**k <= ideal * (1 + 1e-9))
    return factor if factor > motion_scale else None


def relief_track_y(track_y: float, half_width_m: float) -> float:
    """Where the relief strip of the track at ``track_y`` is drawn (y, m): `RELIEF_OFFSET_M`
    beyond the car's side on that track's side (in front of the car, -y, for a track on
    the right or the centre line)."""
    side = 1.0 if track_y > 0 else -1.0
    return side * (half_width_m + RELIEF_OFFSET_M)


def log_road_relief(
    stream: rr.RecordingStream,
    root: str,
    geometry: SceneGeometry,
    corners: Sequence[tuple[str, float, float]],
    road: RoadDrawing | None,
) -> None:
    """The road relief strip's style and label under ``<root>/scene`` (static), if the
    drawing has one (`RoadDrawing.with_relief`): the label, under the front strip's
    middle (the strip's ends may be outside the view), states its factor."""
    if road is None or road.relief_scale is None:
        return
    stream.log(
        f"{root}/scene/road_relief",
        rr.LineStrips3D.from_fields(
            colors=[RELIEF_RGBA], radii=rr.components.Radius.ui_points(ROAD_WIDTH_UI_POINTS)
        ),
        static=True,
    )
    xs = [x for _, x, _ in corners]
    half_width = _car_half_width_m(geometry, corners)
    y = relief_track_y(min(t[0] for t in road.tracks), half_width)
    stream.log(
        f"{root}/scene/road_relief_label",
        rr.Points3D(
            [(0.5 * (min(xs) + max(xs)), y, -RELIEF_LABEL_DEPTH_M)],
            radii=[0.0],
            labels=[f"road relief ×{road.relief_scale:g} (height only)"],
            colors=[RELIEF_LABEL_RGB],
            show_labels=True,
        ),
        static=True,
    )


def _car_half_width_m(
    geometry: SceneGeometry, corners: Sequence[tuple[str, float, float]]
) -> float:
    """Half the car's drawn width (m): its outermost wheel's outer face."""
    return max(abs(y) for _, _, y in corners) + geometry.wheel_half_width_m


def log_static_scene(
    stream: rr.RecordingStream,
    root: str,
    geometry: SceneGeometry,
    corners: Sequence[tuple[str, float, float]],
    label: str,
    lane_position_m: tuple[float, float, float],
    colour: tuple[int, int, int] | None = None,
) -> None:
    """The static parts of a run's scene under ``<root>/scene`` (drawn once).

    ``corners`` are (entity suffix, x, y) of each corner; ``label`` is shown above the body.
    ``colour`` (RGB) is the run's controller colour
    (`qcar_mj.recording.layout.controller_colour`): the body and the label's text wear
    it; None keeps `CHASSIS_RGBA`.
    """
    stream.log(f"{root}/scene", rr.Transform3D(translation=lane_position_m), static=True)
    half_size_m = geometry.half_size_m(corners)
    body = CHASSIS_RGBA if colour is None else (*colour[:3], CHASSIS_RGBA[3])
    stream.log(
        f"{root}/scene/chassis",
        rr.Boxes3D(half_sizes=[half_size_m], colors=[body], fill_mode="solid"),
        static=True,
    )
    log_scene_label(stream, root, geometry, corners, label, colour)
    stream.log(
        f"{root}/scene/road",
        rr.LineStrips3D.from_fields(
            colors=[ROAD_RGBA], radii=rr.components.Radius.ui_points(ROAD_WIDTH_UI_POINTS)
        ),
        static=True,
    )
    for suffix, _, _ in corners:
        stream.log(
            f"{root}/scene/wheel{suffix}",
            rr.Cylinders3D(
                lengths=[2.0 * geometry.wheel_half_width_m],
                radii=[geometry.wheel_radius_m],
                rotation_axis_angles=[rr.RotationAxisAngle(axis=(1.0, 0.0, 0.0), degrees=90.0)],
                colors=[WHEEL_RGBA],
                fill_mode="solid",
            ),
            static=True,
        )
        stream.log(
            f"{root}/scene/spring{suffix}",
            rr.LineStrips3D(
                [unit_spring()],
                colors=[SPRING_RGBA],
                radii=rr.components.Radius.ui_points(SPRING_WIDTH_UI_POINTS),
            ),
            static=True,
        )
        stream.log(
            f"{root}/scene/damper{suffix}",
            rr.LineStrips3D(
                [[(0.0, 0.0, 0.15), (0.0, 0.0, 0.85)]],
                colors=[DAMPER_RGBA],
                radii=rr.components.Radius.ui_points(DAMPER_WIDTH_UI_POINTS),
            ),
            static=True,
        )
        stream.log(
            f"{root}/scene/actuator{suffix}",
            rr.Arrows3D.from_fields(
                colors=[FORCE_RGBA], radii=rr.components.Radius.ui_points(FORCE_WIDTH_UI_POINTS)
            ),
            static=True,
        )


def log_scene_label(
    stream: rr.RecordingStream,
    root: str,
    geometry: SceneGeometry,
    corners: Sequence[tuple[str, float, float]],
    label: str,
    colour: tuple[int, int, int] | None = None,
) -> None:
    """The run's label ``<root>/scene/label`` (static; logging it again replaces it).

    It stands `LABEL_HEIGHT_M` above the body's rest height (a label on the body itself
    hides behind the spring of a quarter car). The viewer draws a label's text in the
    point's colour over its own dark label background: ``colour`` (RGB) is the run's
    controller colour, so the label and the run's series match; None leaves it to the
    viewer (which then picks a colour of its own, different from view to view). Motion
    drawn exaggerated (``geometry.motion_scale`` other than 1; the road under the wheels
    with it) is stated after the label.
    """
    half_size_m = geometry.half_size_m(corners)
    if geometry.motion_scale != 1.0:  # the drawing is not to scale: say so where it is seen
        label = f"{label} (motion and road ×{geometry.motion_scale:g})"
    stream.log(
        f"{root}/scene/label",
        rr.Points3D(
            [(0.0, 0.0, geometry.chassis_height_m + half_size_m[2] + LABEL_HEIGHT_M)],
            radii=[0.0],
            labels=[label],
            colors=None if colour is None else [colour],
            show_labels=True,
        ),
        static=True,
    )


def _send_strips(stream, entity: str, index, strips: np.ndarray) -> None:
    """Send ``strips`` (frames, tracks, points, 3) in m as one line strip per track at
    each frame of ``index``."""
    n, n_tracks, points, _ = strips.shape
    stream.send_columns(
        entity,
        indexes=index,
        columns=rr.LineStrips3D.columns(
            strips=list(strips.reshape(n * n_tracks, points, 3))
        ).partition(np.full(n, n_tracks)),
    )


def send_scene(
    stream: rr.RecordingStream,
    root: str,
    index: list,
    geometry: SceneGeometry,
    corners: Sequence[tuple[str, float, float]],
    frames: dict[str, np.ndarray],
    road: RoadDrawing | None,
) -> None:
    """The animated parts of the scene for the frames in ``index``.

    ``frames`` holds, at those frames: ``t`` (n,), ``heave``, ``pitch``, ``roll`` (n,) and
    per corner ``zs``, ``zu``, ``zr``, ``u_applied`` (n, C).
    """
    s = geometry.motion_scale
    t = frames["t"]
    n = len(t)
    zeros, ones = np.zeros(n), np.ones(n)
    stream.send_columns(
        f"{root}/scene/chassis",
        indexes=index,
        columns=rr.Transform3D.columns(
            translation=np.column_stack(
                (zeros, zeros, geometry.chassis_height_m + s * frames["heave"])
            ),
            quaternion=body_quaternions(s * frames["pitch"], s * frames["roll"]),
        ),
    )
    if road is not None:
        xs = np.array([x for _, x, _ in corners])
        margin = geometry.road_margin_m if road.margin_m is None else road.margin_m
        x_m = np.arange(
            xs.min() - margin, xs.max() + margin + 0.5 * geometry.road_step_m, geometry.road_step_m
        )
        strips = road.strips(t, x_m, s)
        _send_strips(stream, f"{root}/scene/road", index, strips)
        if road.relief_scale is not None:  # the same profile, its height alone scaled
            relief = strips * (road.relief_scale / s if s != 0 else 1.0)
            half_width = _car_half_width_m(geometry, corners)
            for k, (y, _, _, _) in enumerate(road.tracks):
                relief[:, k, :, 0] = x_m
                relief[:, k, :, 1] = relief_track_y(y, half_width)
            _send_strips(stream, f"{root}/scene/road_relief", index, relief)
    else:  # no road profile given: a short strip at each corner's road height
        segments = []
        for j, (_, x, y) in enumerate(corners):
            z = s * frames["zr"][:, j]
            segments.append(
                np.stack(
                    [np.column_stack((np.full(n, x + d), np.full(n, y), z)) for d in (-0.5, 0.5)],
                    axis=1,
                )
            )
        strips = np.stack(segments, axis=1)  # (n, C, 2, 3)
        stream.send_columns(
            f"{root}/scene/road",
            indexes=index,
            columns=rr.LineStrips3D.columns(strips=list(strips.reshape(-1, 2, 3))).partition(
                np.full(n, len(corners))
            ),
        )
    chassis_bottom = geometry.chassis_height_m - geometry.chassis_half_height_m
    dx = geometry.strut_offset_x_m
    for j, (suffix, x, y) in enumerate(corners):
        wheel_z = geometry.wheel_centre_height_m + s * frames["zu"][:, j]
        # the strut's top moves with the body as the tendon defines it: z - x θ + y φ
        top_z = chassis_bottom + s * frames["zs"][:, j]
        xx, yy = np.full(n, x), np.full(n, y)
        stream.send_columns(
            f"{root}/scene/wheel{suffix}",
            indexes=index,
            columns=rr.Transform3D.columns(translation=np.column_stack((xx, yy, wheel_z))),
        )
        for name, offset in ((f"spring{suffix}", dx), (f"damper{suffix}", -dx)):
            stream.send_columns(
                f"{root}/scene/{name}",
                indexes=index,
                columns=rr.Transform3D.columns(
                    translation=np.column_stack((xx + offset, yy, wheel_z)),
                    scale=np.column_stack((ones, ones, top_z - wheel_z)),
                ),
            )
        # +u pushes the body up at the strut and the wheel down (the actuator's tendon);
        # drawn on the viewer's side of the wheel so the wheel does not hide it.
        arrow = np.clip(
            frames["u_applied"][:, j] * geometry.force_arrow_m_per_N, -MAX_ARROW_M, MAX_ARROW_M
        )
        ya = yy - (geometry.wheel_half_width_m + ARROW_CLEARANCE_M)
        origins = np.empty((2 * n, 3))
        origins[0::2] = np.column_stack((xx, ya, top_z))
        origins[1::2] = np.column_stack((xx, ya, wheel_z))
        vectors = np.zeros((2 * n, 3))
        vectors[0::2, 2] = arrow
        vectors[1::2, 2] = -arrow
        stream.send_columns(
            f"{root}/scene/actuator{suffix}",
            indexes=index,
            columns=rr.Arrows3D.columns(origins=origins, vectors=vectors).partition(np.full(n, 2)),
        )
