"""Performance metrics of a run: integral error criteria, ride comfort and road holding.

`compute_metrics` gathers them from a `Trajectory` (samples at ``t`` (s), shape (n,);
per-corner signals (n, C), chassis coordinates (n, D)), for every corner of the vehicle
and, for a vehicle with more than one corner, for the chassis. The criteria of one
signal over a window (ISE, ITSE, IAE, ITAE, RMS, peak: their integration, windows, time
weighting and NaN rules) are `qcar_mj.analysis.criteria`; the ISO 2631-1 frequency
weightings and the combined weighted acceleration are `qcar_mj.analysis.iso2631`.
Nothing here depends on MuJoCo.

Keys and units
--------------
Per corner (suspension deflection d = z_s − z_u, tyre deflection z_u − z_r, m):
ISE/ITSE/IAE/ITAE of both deflections, ``max_suspension_travel`` (peak |d|), sprung
acceleration at the corner (``rms_sprung_acc``, ``peak_sprung_acc``,
``rms_sprung_acc_wk``), ``peak_tyre_load_ratio``, applied force (``rms_control``,
``max_control``), command (``rms_control_command``, ``max_control_command``) and
``airborne_time_fraction`` (the tyre section below). The
**suffix rule** is that of `VehicleParams.flat_dict`: bare keys for a one-corner vehicle
(the quarter car: exactly `CONTRACT_METRIC_KEYS` then `EXTRA_METRIC_KEYS`, in that order),
else ``<key>_<corner>`` (``ise_suspension_fl``, ``max_suspension_travel_rr``). A vehicle
with more than one corner adds, for each chassis dof it has (heave, pitch, roll),
``rms_<dof>_acc``, ``peak_<dof>_acc`` and ``rms_<dof>_acc_wk`` (heave, W_k) or
``rms_<dof>_acc_we`` (pitch, roll, W_e), and ``rms_weighted_acc``, the combined value of
`qcar_mj.analysis.iso2631.combined_weighted_rms`. `metric_keys` gives the order,
`metric_unit` the unit of any key (`METRIC_UNITS` holds them without corner suffix):
heave and corner accelerations in m/s^2, pitch and roll accelerations in rad/s^2,
``rms_weighted_acc`` in m/s^2.

Windows
-------
Every metric is taken over the window [t_start_s, t_end_s], clipped to the record
(`qcar_mj.analysis.criteria`); ``duration_s`` is the length actually used, and a window
that does not overlap the record gives NaN for every metric (duration 0). The
frequency-weighted ones filter the whole record from its start (the filter's true
history) and take the RMS of the output over the window (`qcar_mj.analysis.iso2631`).

Tyre load
---------
The coordinates are deviations from static equilibrium (gravity is off in the MJCF), so
F_t + F_b = k_f (z_u − z_r) + b_f (ż_u − ż_r) is the *dynamic* tyre force of a corner,
positive when the tyre is extended (unloaded). `peak_tyre_load_ratio` is max |F_t + F_b|
over the corner's static tyre load W, the plant's (`VehicleParams.static_tyre_loads_N`:
the tyre forces at rest under gravity; (s + m_u) g on a left-right symmetric car, s the
corner's static share of the sprung mass; (m_s + m_u) g for a quarter car), the same W
at which the unilateral tyre lifts off. A value above 1 in extension means a
real wheel would leave the ground; the paper's linear tyre cannot, it pulls the wheel
down in tension instead, so the simulated motion past that point is that of a glued tyre.

With the unilateral tyre (``VehicleParams.tyre = "unilateral"``, read from ``params`` or
else ``trajectory.metadata["tyre"]``) the tyre passes min(F_t + F_b, W) on, so its
`peak_tyre_load_ratio` is max |min(F_t + F_b, W)| / W (at most 1 in extension). For
either tyre, ``airborne_time_fraction`` is the share of the window during which
F_t + F_b > W, i.e. the total contact force W − (F_t + F_b) is negative (the linear
tyre pulls the wheel down: a real wheel would be airborne) or zero with the wheel above
its contact (the unilateral tyre: it is airborne): the integral over the window of the
linear interpolant of the sampled indicator (1 airborne, 0 not), over the window's
length; it is resolved to about one sample per lift-off and touch-down.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from qcar_mj.analysis.criteria import iae, ise, itae, itse, peak, rms, window_duration_s
from qcar_mj.analysis.iso2631 import W_E, W_K, combined_weighted_rms, weighted_rms, wk_weighted_rms
from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.errors import InputError

__all__ = [
    "CHASSIS_CONTRACT_METRIC_KEYS",
    "CHASSIS_EXTRA_METRIC_KEYS",
    "CONTRACT_METRIC_KEYS",
    "CORNER_EXTRA_METRIC_KEYS",
    "CORNER_METRIC_KEYS",
    "EXTRA_METRIC_KEYS",
    "METRIC_UNITS",
    "STANDARD_GRAVITY_M_PER_S2",
    "Metrics",
    "airborne_indicator",
    "compute_metrics",
    "format_metrics_table",
    "is_quarter_car",
    "metric_keys",
    "metric_unit",
    "tyre_load_ratio",
]

#: Standard acceleration of gravity g_n (m/s^2): 3rd CGPM (1901), ISO 80000-3.
STANDARD_GRAVITY_M_PER_S2 = 9.80665

#: The metric keys of the DESIGN.md contract (``qcar-mj run --json``) for a quarter car,
#: in order; for several corners each is per corner, with the corner as suffix.
CONTRACT_METRIC_KEYS = (
    "ise_suspension", "itse_suspension", "iae_suspension", "itae_suspension",
    "ise_tyre", "itse_tyre", "iae_tyre", "itae_tyre",
    "rms_sprung_acc", "max_suspension_travel", "rms_control", "max_control",
)  # fmt: skip
#: Further per-corner metrics qcar_mj reports, in order.
CORNER_EXTRA_METRIC_KEYS = (
    "peak_sprung_acc", "rms_sprung_acc_wk", "peak_tyre_load_ratio",
    "rms_control_command", "max_control_command", "airborne_time_fraction",
)  # fmt: skip
#: Every per-corner metric (bare keys), in order.
CORNER_METRIC_KEYS = CONTRACT_METRIC_KEYS + CORNER_EXTRA_METRIC_KEYS
#: Further metrics of a quarter car, in order (the per-corner ones, then the duration).
EXTRA_METRIC_KEYS = (*CORNER_EXTRA_METRIC_KEYS, "duration_s")
#: Chassis metrics of the DESIGN.md contract, by dof (for a vehicle with several corners),
#: and the combined weighted acceleration after them.
CHASSIS_CONTRACT_METRIC_KEYS = {
    "heave": ("rms_heave_acc",), "pitch": ("rms_pitch_acc",), "roll": ("rms_roll_acc",),
}  # fmt: skip
#: Further chassis metrics, by dof.
CHASSIS_EXTRA_METRIC_KEYS = {
    "heave": ("peak_heave_acc", "rms_heave_acc_wk"),
    "pitch": ("peak_pitch_acc", "rms_pitch_acc_we"),
    "roll": ("peak_roll_acc", "rms_roll_acc_we"),
}
#: Unit of each metric, by key without corner suffix (SI; "-" for a ratio).
METRIC_UNITS: dict[str, str] = {
    "ise_suspension": "m^2 s",
    "itse_suspension": "m^2 s^2",
    "iae_suspension": "m s",
    "itae_suspension": "m s^2",
    "ise_tyre": "m^2 s",
    "itse_tyre": "m^2 s^2",
    "iae_tyre": "m s",
    "itae_tyre": "m s^2",
    "rms_sprung_acc": "m/s^2",
    "max_suspension_travel": "m",
    "rms_control": "N",
    "max_control": "N",
    "peak_sprung_acc": "m/s^2",
    "rms_sprung_acc_wk": "m/s^2",
    "peak_tyre_load_ratio": "-",
    "rms_control_command": "N",
    "max_control_command": "N",
    "airborne_time_fraction": "-",
    "duration_s": "s",
    "rms_heave_acc": "m/s^2",
    "peak_heave_acc": "m/s^2",
    "rms_heave_acc_wk": "m/s^2",
    "rms_pitch_acc": "rad/s^2",
    "peak_pitch_acc": "rad/s^2",
    "rms_pitch_acc_we": "rad/s^2",
    "rms_roll_acc": "rad/s^2",
    "peak_roll_acc": "rad/s^2",
    "rms_roll_acc_we": "rad/s^2",
    "rms_weighted_acc": "m/s^2",
}

_TYRE_PARAMETER_KEYS = ("m_s", "m_u", "k_f", "b_f")
#: Corner keys longest first, so that a suffixed key finds its own base.
_CORNER_KEYS_LONGEST_FIRST = tuple(sorted(CORNER_METRIC_KEYS, key=len, reverse=True))


def is_quarter_car(corners: Sequence[str], dofs: Sequence[str]) -> bool:
    """One corner and heave only: bare per-corner keys and no chassis keys."""
    return len(corners) == 1 and tuple(dofs) == ("heave",)


def metric_keys(corners: Sequence[str], dofs: Sequence[str] = ("heave",)) -> tuple[str, ...]:
    """Every key `compute_metrics` returns for these corners and chassis dofs, in order.

    A quarter car: `CONTRACT_METRIC_KEYS` then `EXTRA_METRIC_KEYS`. Otherwise: each
    contract corner key for every corner (``ise_suspension_fl``, ``ise_suspension_fr``,
    ...), the contract chassis keys of the dofs and ``rms_weighted_acc``, each further
    corner key for every corner, the further chassis keys, ``duration_s``.
    """
    if is_quarter_car(corners, dofs):
        return CONTRACT_METRIC_KEYS + EXTRA_METRIC_KEYS
    keys = [f"{key}{_suffix(corners, c)}" for key in CONTRACT_METRIC_KEYS for c in corners]
    keys += [key for dof in dofs for key in CHASSIS_CONTRACT_METRIC_KEYS[dof]]
    keys.append("rms_weighted_acc")
    keys += [f"{key}{_suffix(corners, c)}" for key in CORNER_EXTRA_METRIC_KEYS for c in corners]
    keys += [key for dof in dofs for key in CHASSIS_EXTRA_METRIC_KEYS[dof]]
    keys.append("duration_s")
    if len(set(keys)) != len(keys):
        raise InputError(f"corner names {list(corners)} make two metric keys the same")
    return tuple(keys)


def metric_unit(key: str) -> str:
    """The unit of a metric key, with or without a corner suffix (``max_control_rr``: N).

    Raises
    ------
    ValueError
        not a metric key.
    """
    if key in METRIC_UNITS:
        return METRIC_UNITS[key]
    for base in _CORNER_KEYS_LONGEST_FIRST:
        if key.startswith(f"{base}_") and key[len(base) + 1 :].isidentifier():
            return METRIC_UNITS[base]
    raise ValueError(f"unknown metric '{key}' (known: {', '.join(METRIC_UNITS)})")


def _suffix(corners: Sequence[str], corner: str) -> str:
    """The suffix rule of `VehicleParams.flat_dict`: none for one corner, else _<corner>."""
    return "" if len(corners) == 1 else f"_{corner}"


#: Per chassis dof: the weighting and the suffix of its weighted-RMS key.
_CHASSIS_WEIGHTING = {"heave": (W_K, "wk"), "pitch": (W_E, "we"), "roll": (W_E, "we")}


# --------------------------------------------------------------------------- tyre load


def _mapping_tyre_parameters(source: Any) -> dict[str, float]:
    """k_f, b_f and the static load W = (m_s + m_u) g of one corner's parameters."""
    mapping = source.as_dict() if hasattr(source, "as_dict") else source
    try:
        p = {key: float(mapping[key]) for key in _TYRE_PARAMETER_KEYS}
    except KeyError as missing:
        raise InputError(f"plant parameters lack {missing.args[0]!r}") from None
    return {"k_f": p["k_f"], "b_f": p["b_f"],
            "static_load_N": (p["m_s"] + p["m_u"]) * STANDARD_GRAVITY_M_PER_S2}  # fmt: skip


def _tyre_parameters(trajectory: Trajectory, params: Any) -> list[dict[str, float]]:
    """Per corner of ``trajectory``: k_f (N/m), b_f (N s/m) and the static tyre load W
    (N): from a `VehicleParams` its `static_tyre_loads_N` (the plant's), otherwise
    (m_s + m_u) g with m_s the corner's static sprung share."""
    source = params if params is not None else trajectory.metadata.get("params")
    corners = trajectory.corners
    if source is None:
        raise InputError(
            "the tyre load needs the plant parameters: the trajectory has no "
            "metadata['params']; pass params="
        )
    if hasattr(source, "quarter_car"):  # a VehicleParams: each corner's quarter car
        if tuple(source.corner_names) != corners:
            raise InputError(
                f"the parameters' corners {list(source.corner_names)} are not the "
                f"trajectory's {list(corners)}"
            )
        loads = source.static_tyre_loads_N()
        return [{"k_f": c.k_f, "b_f": c.b_f, "static_load_N": float(w)}
                for c, w in zip(source.corners, loads, strict=True)]  # fmt: skip
    if isinstance(source, Sequence) and not isinstance(source, str):
        if len(source) != len(corners):
            raise InputError(f"{len(source)} sets of corner parameters for {len(corners)} corners")
        return [_mapping_tyre_parameters(p) for p in source]
    if len(corners) != 1:
        raise InputError(
            f"the tyre load of {len(corners)} corners needs params= a VehicleParams (the "
            "static corner loads need the geometry) or one parameter set per corner"
        )
    return [_mapping_tyre_parameters(source)]


def tyre_load_ratio(trajectory: Trajectory, params: Any = None) -> np.ndarray:
    """Signed dynamic tyre load over static load per corner, (F_t + F_b) / W.

    F_t = k_f (z_u − z_r), F_b = b_f (ż_u − ż_r) (N), positive when the tyre unloads;
    W the static tyre load (N): `VehicleParams.static_tyre_loads_N`, the plant's, or
    (m_s + m_u) g for one corner's parameters (g = `STANDARD_GRAVITY_M_PER_S2`; m_s for a
    quarter car). A value above 1 means a real
    wheel would lift off (the model's linear tyre holds it in tension instead).

    Parameters
    ----------
    trajectory
        the run.
    params
        the *plant's* parameters: a `VehicleParams` with the trajectory's
        corners; for one corner also a `QuarterCarParams` or a mapping with ``m_s``,
        ``m_u``, ``k_f``, ``b_f``; or a sequence of those, one per corner, each
        ``m_s`` the corner's static sprung share. None reads
        ``trajectory.metadata["params"]`` (one corner only).

    Returns
    -------
    np.ndarray
        Shape (n, C), dimensionless, corners in the trajectory's order.

    Raises
    ------
    InputError
        no parameters given or found, one of the four missing, or parameters
        that do not fit the trajectory's corners.
    """
    out = np.empty_like(trajectory.zu)
    for i, p in enumerate(_tyre_parameters(trajectory, params)):
        force_n = p["k_f"] * trajectory.tyre_deflection_m[:, i] + p["b_f"] * (
            trajectory.zu_dot[:, i] - trajectory.zr_dot[:, i]
        )
        out[:, i] = force_n / p["static_load_N"]
    return out


def airborne_indicator(signed_ratio: np.ndarray) -> np.ndarray:
    """1 where the dynamic tyre force exceeds the static load (signed ratio > 1: the
    wheel is, or with the linear tyre would be, off the road), else 0; NaN stays NaN."""
    ratio = np.asarray(signed_ratio, dtype=float)
    return np.where(np.isnan(ratio), np.nan, (ratio > 1.0).astype(float))


def _tyre_law(trajectory: Trajectory, params: Any) -> str:
    """The plant's tyre law: ``params.tyre`` if it has one, else the trajectory's."""
    law = getattr(params, "tyre", None)
    return law if law is not None else str(trajectory.metadata.get("tyre", "linear"))


# --------------------------------------------------------------------------- the summary


@dataclasses.dataclass(frozen=True)
class Metrics:
    """The metrics of one run over one window: key -> value, in `metric_keys` order.

    Units by `metric_unit`. Suspension deflection is z_s − z_u, tyre deflection
    z_u − z_r (m); "control" is the force the actuator applied (``u_applied``),
    "control_command" the controller output ``u``. Criteria are those of the paper's
    Tables 1 and 2; the rest are usual ride (ISO 2631-1) and road-holding measures.

    A metric reads as an attribute (``metrics.rms_control``, ``metrics.ise_suspension_fl``)
    or by key (``metrics["rms_weighted_acc"]``); `as_dict` gives them all in order.

    Attributes
    ----------
    values
        (key, value) pairs, in order; a mapping is accepted and converted.
    corners, dofs
        the vehicle's corners and chassis dofs.
    """

    values: tuple[tuple[str, float], ...]
    corners: tuple[str, ...] = ("fl",)
    dofs: tuple[str, ...] = ("heave",)

    def __post_init__(self) -> None:
        items = self.values.items() if isinstance(self.values, Mapping) else self.values
        pairs = tuple((str(key), float(value)) for key, value in items)
        by_key = dict(pairs)
        if len(by_key) != len(pairs):
            raise ValueError("a metric key is given twice")
        object.__setattr__(self, "values", pairs)
        object.__setattr__(self, "corners", tuple(self.corners))
        object.__setattr__(self, "dofs", tuple(self.dofs))
        object.__setattr__(self, "_by_key", by_key)  # not a field: a lookup table

    def __getattr__(self, name: str) -> float:
        # Called only when normal lookup fails: a metric key, or a true AttributeError.
        by_key = self.__dict__.get("_by_key")
        if by_key is not None and name in by_key:
            return by_key[name]
        raise AttributeError(f"'{type(self).__name__}' object has no metric or attribute '{name}'")

    def __getitem__(self, key: str) -> float:
        return self._by_key[key]

    def __contains__(self, key: object) -> bool:
        return key in self._by_key

    def __iter__(self) -> Iterator[str]:
        return iter(self._by_key)

    def __len__(self) -> int:
        return len(self.values)

    def as_dict(self) -> dict[str, float]:
        """Every metric by key, in `metric_keys` order (a quarter car: `CONTRACT_METRIC_KEYS`
        then `EXTRA_METRIC_KEYS`)."""
        return dict(self.values)

    def replace(self, **changes: float) -> Metrics:
        """A copy with the metrics ``changes`` (by key) set, in the same order.

        Raises
        ------
        KeyError
            a key this `Metrics` does not have.
        """
        unknown = [key for key in changes if key not in self._by_key]
        if unknown:
            raise KeyError(f"no metric '{unknown[0]}'")
        values = tuple((key, changes.get(key, value)) for key, value in self.values)
        return dataclasses.replace(self, values=values)

    def corner(self, corner: str) -> dict[str, float]:
        """The per-corner metrics of one corner, by bare key (`CORNER_METRIC_KEYS`)."""
        if corner not in self.corners:
            raise KeyError(f"no corner '{corner}' (corners: {', '.join(self.corners)})")
        suffix = _suffix(self.corners, corner)
        return {key: self._by_key[f"{key}{suffix}"] for key in CORNER_METRIC_KEYS}


def _corner_metrics(
    t: np.ndarray,
    trajectory: Trajectory,
    tyre_ratio: np.ndarray,
    index: int,
    span: dict[str, float | None],
    time_origin_s: float,
    unilateral: bool = False,
    duration_s: float = math.nan,
) -> dict[str, float]:
    """The per-corner metrics of column ``index``, by bare key (`CORNER_METRIC_KEYS`)."""
    suspension = trajectory.suspension_deflection_m[:, index]
    tyre = trajectory.tyre_deflection_m[:, index]
    sprung_acc = trajectory.zs_ddot[:, index]
    applied = trajectory.u_applied[:, index]
    command = trajectory.u[:, index]
    ratio = tyre_ratio[:, index]
    # the unilateral tyre passes min(F, W) on: its load ratio is that of the clipped force
    transmitted = np.where(ratio > 1.0, 1.0, ratio) if unilateral else ratio
    airborne = iae(t, airborne_indicator(ratio), **span)
    return {
        "ise_suspension": ise(t, suspension, **span),
        "itse_suspension": itse(t, suspension, **span, time_origin_s=time_origin_s),
        "iae_suspension": iae(t, suspension, **span),
        "itae_suspension": itae(t, suspension, **span, time_origin_s=time_origin_s),
        "ise_tyre": ise(t, tyre, **span),
        "itse_tyre": itse(t, tyre, **span, time_origin_s=time_origin_s),
        "iae_tyre": iae(t, tyre, **span),
        "itae_tyre": itae(t, tyre, **span, time_origin_s=time_origin_s),
        "rms_sprung_acc": rms(t, sprung_acc, **span),
        "max_suspension_travel": peak(t, suspension, **span),
        "rms_control": rms(t, applied, **span),
        "max_control": peak(t, applied, **span),
        "peak_sprung_acc": peak(t, sprung_acc, **span),
        "rms_sprung_acc_wk": wk_weighted_rms(t, sprung_acc, **span),
        "peak_tyre_load_ratio": peak(t, transmitted, **span),
        "rms_control_command": rms(t, command, **span),
        "max_control_command": peak(t, command, **span),
        "airborne_time_fraction": airborne / duration_s if duration_s > 0.0 else math.nan,
    }


def _chassis_metrics(
    t: np.ndarray, trajectory: Trajectory, span: dict[str, float | None]
) -> dict[str, float]:
    """RMS, peak and weighted RMS of each chassis acceleration, and the combined value."""
    out: dict[str, float] = {}
    weighted: dict[str, float] = {}
    for dof in trajectory.dofs:
        acceleration = trajectory.chassis(f"{dof}_ddot")
        weighting, tag = _CHASSIS_WEIGHTING[dof]
        out[f"rms_{dof}_acc"] = rms(t, acceleration, **span)
        out[f"peak_{dof}_acc"] = peak(t, acceleration, **span)
        weighted[dof] = out[f"rms_{dof}_acc_{tag}"] = weighted_rms(
            weighting, t, acceleration, **span
        )
    out["rms_weighted_acc"] = combined_weighted_rms(
        weighted["heave"], weighted.get("pitch"), weighted.get("roll")
    )
    return out


def compute_metrics(
    trajectory: Trajectory,
    params: Any = None,
    window: tuple[float | None, float | None] | None = None,
    *,
    time_origin_s: float = 0.0,
) -> Metrics:
    """All metrics of ``trajectory`` over ``window``: per corner, and of the chassis for
    a vehicle with more than one corner (keys `metric_keys`, units `metric_unit`).

    Parameters
    ----------
    trajectory
        the run; a partial one (``status`` not ``"completed"``) is measured
        over the instants it has.
    params
        the plant's parameters for the tyre load (see `tyre_load_ratio`); None
        reads ``trajectory.metadata["params"]`` (one corner only).
    window
        ``(t_start_s, t_end_s)`` (s), either None for the record's own end;
        None for the whole run. Clipped to the record.
    time_origin_s
        origin of the weight t in ITSE and ITAE (s).

    Raises
    ------
    InputError
        no or unfitting plant parameters (see `tyre_load_ratio`).
    ValueError
        an empty window (t_start_s >= t_end_s).
    """
    t_start_s, t_end_s = (None, None) if window is None else window
    span = {"t_start_s": t_start_s, "t_end_s": t_end_s}
    t = trajectory.t
    corners, dofs = trajectory.corners, trajectory.dofs
    keys = metric_keys(corners, dofs)
    tyre_ratio = tyre_load_ratio(trajectory, params)
    unilateral = _tyre_law(trajectory, params) == "unilateral"
    duration = window_duration_s(t, t_start_s, t_end_s)
    values: dict[str, float] = {}
    for index, corner in enumerate(corners):
        suffix = _suffix(corners, corner)
        for key, value in _corner_metrics(
            t, trajectory, tyre_ratio, index, span, time_origin_s, unilateral, duration
        ).items():
            values[f"{key}{suffix}"] = value
    if not is_quarter_car(corners, dofs):
        values.update(_chassis_metrics(t, trajectory, span))
    values["duration_s"] = duration
    return Metrics(tuple((key, values[key]) for key in keys), corners=corners, dofs=dofs)


def format_metrics_table(rows: Mapping[str, Metrics], keys: Sequence[str] | None = None) -> str:
    """A Markdown table: one row per run (the mapping's keys), one column per metric.

    Parameters
    ----------
    rows
        label -> `Metrics`, in the order to print.
    keys
        metric keys to show, in order; None shows every key of the rows (in
        `Metrics.as_dict` order, first row first). A row without a key shows "–".

    Returns
    -------
    str
        The table, header with units (`metric_unit`), values to 4 significant figures,
        ending in a newline.

    Raises
    ------
    ValueError
        a key no row has.
    """
    tables = [metrics.as_dict() for metrics in rows.values()]
    known = list(dict.fromkeys(key for values in tables for key in values))
    keys = known if keys is None else list(keys)
    unknown = [key for key in keys if key not in known]
    if unknown:
        raise ValueError(f"unknown metric '{unknown[0]}' (known: {', '.join(known)})")
    lines = [
        "| run | " + " | ".join(f"{key} ({metric_unit(key)})" for key in keys) + " |",
        "|---|" + "---:|" * len(keys),
    ]
    for label, values in zip(rows, tables, strict=True):
        cells = (f"{values[k]:.4g}" if k in values else "–" for k in keys)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
