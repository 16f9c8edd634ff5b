"""The result of a run: arrays sampled at every control instant, per corner and chassis.

In memory every per-corner array has shape (n, C) (n instants, C corners, in the
vehicle's corner order) and the chassis coordinates shape (n, D) (D dofs: heave m, pitch
rad, roll rad, those the vehicle has). A quarter car is the case C = D = 1.

The ``.npz`` file is a contract other tools rely on (shared/DESIGN.md): ``t``; the
quarter-car names ``zs``, ``zs_dot``, ``zs_ddot``, ``zu``, ``zu_dot``, ``zr``, ``zr_dot``,
``u`` (controller output), ``u_applied`` (force the actuator applied) and ``delay``
(h(t), s) — 1-D for a quarter car, (n, C) for several corners; ``corners`` (the corner
names in order) and the chassis coordinates ``heave``, ``pitch``, ``roll`` (those the
vehicle has), each with ``_dot`` and ``_ddot``. qcar_mj adds ``zu_ddot``, ``u_limited``
(the command after the actuator force limit, which enters the delay queue) and
``disturbance`` (F_l at each corner), and controllers with internal signals add them as
``internal_<name>``. ``metadata_json`` is a 0-d string with the run's provenance
(parameters, road, delay, controller, settings, versions, status).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from qcar_mj.errors import InputError
from qcar_mj.outputs import atomic_output

__all__ = ["ARRAYS", "CONTRACT_ARRAYS", "CORNER_ARRAYS", "EXTRA_ARRAYS", "UNITS", "Trajectory"]

#: The per-corner arrays of the DESIGN.md contract, with ``t`` first.
CONTRACT_ARRAYS = (
    "t", "zs", "zs_dot", "zs_ddot", "zu", "zu_dot", "zr", "zr_dot", "u", "u_applied", "delay",
)  # fmt: skip
#: Further per-corner arrays every trajectory carries.
EXTRA_ARRAYS = ("zu_ddot", "u_limited", "disturbance")
#: Every per-corner array, shape (n, C).
CORNER_ARRAYS = (*CONTRACT_ARRAYS[1:], *EXTRA_ARRAYS)
#: Every array of a trajectory by contract name, quarter-car style (for old callers).
ARRAYS = CONTRACT_ARRAYS + EXTRA_ARRAYS
#: Units of each per-corner array, and of the chassis coordinates, for recordings.
UNITS = {
    "t": "s", "zs": "m", "zs_dot": "m/s", "zs_ddot": "m/s^2", "zu": "m", "zu_dot": "m/s",
    "zu_ddot": "m/s^2", "zr": "m", "zr_dot": "m/s", "u": "N", "u_applied": "N",
    "u_limited": "N", "delay": "s", "disturbance": "N",
    "heave": "m", "heave_dot": "m/s", "heave_ddot": "m/s^2",
    "pitch": "rad", "pitch_dot": "rad/s", "pitch_ddot": "rad/s^2",
    "roll": "rad", "roll_dot": "rad/s", "roll_ddot": "rad/s^2",
}  # fmt: skip

_INTERNAL_PREFIX = "internal_"
_METADATA_KEY = "metadata_json"
_CORNERS_KEY = "corners"
_CHASSIS_SUFFIXES = ("", "_dot", "_ddot")


@dataclasses.dataclass(frozen=True, eq=False)
class Trajectory:
    """A run sampled at the control instants t_k = k T_c (SI).

    Attributes
    ----------
    t
        (n,) instants (s).
    zs, ..., disturbance
        (n, C) per corner (`CORNER_ARRAYS`); (n,) is accepted for a
        single corner. States, road and
        accelerations are those at t_k; ``u`` is the controller output computed at
        t_k and ``u_applied`` the actuator force just after t_k, u(t_k - h(t_k))
        (right limit).
    corners
        the corner names, C of them (by default one corner ``fl``: a quarter car).
    dofs
        the chassis dofs, D of them (by default heave).
    q, q_dot, q_ddot
        (n, D) chassis coordinates and their derivatives; a quarter
        car's default to z_s and its derivatives.
    internals
        name -> (n, C) controller signals.
    status
        ``"completed"`` or what stopped the run early (the arrays then end at
        the last good instant).
    metadata
        the run's provenance, known before it starts.
    diagnostics
        what the driver counted while stepping (e.g. ``damper_kinks_located``).
    """

    t: np.ndarray
    zs: np.ndarray
    zs_dot: np.ndarray
    zs_ddot: np.ndarray
    zu: np.ndarray
    zu_dot: np.ndarray
    zr: np.ndarray
    zr_dot: np.ndarray
    u: np.ndarray
    u_applied: np.ndarray
    delay: np.ndarray
    zu_ddot: np.ndarray
    u_limited: np.ndarray
    disturbance: np.ndarray
    corners: tuple[str, ...] = ("fl",)
    dofs: tuple[str, ...] = ("heave",)
    q: np.ndarray | None = None
    q_dot: np.ndarray | None = None
    q_ddot: np.ndarray | None = None
    internals: Mapping[str, np.ndarray] = dataclasses.field(default_factory=dict)
    metadata: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    status: str = "completed"
    diagnostics: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1:
            raise ValueError(f"trajectory time 't' must be 1-D, got shape {t.shape}")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "corners", tuple(self.corners))
        object.__setattr__(self, "dofs", tuple(self.dofs))
        n, c, d = len(t), len(self.corners), len(self.dofs)
        for name, source in (("q", "zs"), ("q_dot", "zs_dot"), ("q_ddot", "zs_ddot")):
            array = getattr(self, name)
            if array is None:
                if (c, self.dofs) != (1, ("heave",)):
                    raise ValueError(f"trajectory needs '{name}' for dofs {list(self.dofs)}")
                array = getattr(self, source)  # a quarter car's heave is its z_s
            object.__setattr__(self, name, np.asarray(array, dtype=float).reshape(n, d))
        for name in CORNER_ARRAYS:
            array = np.asarray(getattr(self, name), dtype=float)
            if array.shape == (n,) and c == 1:
                array = array.reshape(n, 1)
            if array.shape != (n, c):
                raise ValueError(
                    f"trajectory array '{name}' has shape {array.shape}, need ({n}, {c})"
                )
            object.__setattr__(self, name, array)
        internals = {}
        for name, array in self.internals.items():
            array = np.asarray(array, dtype=float)
            if array.shape == (n,) and c == 1:
                array = array.reshape(n, 1)
            if array.shape != (n, c):
                raise ValueError(
                    f"internal signal '{name}' has shape {array.shape}, need ({n}, {c})"
                )
            internals[name] = array
        object.__setattr__(self, "internals", internals)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def n_corners(self) -> int:
        return len(self.corners)

    @property
    def completed(self) -> bool:
        """True if the run reached its end time."""
        return self.status == "completed"

    @property
    def suspension_deflection_m(self) -> np.ndarray:
        """z_s - z_u per corner (m), (n, C), positive in extension."""
        return self.zs - self.zu

    @property
    def tyre_deflection_m(self) -> np.ndarray:
        """z_u - z_r per corner (m), (n, C)."""
        return self.zu - self.zr

    def chassis(self, name: str) -> np.ndarray:
        """A chassis coordinate by name (``heave``, ``pitch_dot``, ``roll_ddot``, ...), (n,)."""
        for suffix, array in (("_ddot", self.q_ddot), ("_dot", self.q_dot), ("", self.q)):
            base = name.removesuffix(suffix) if suffix else name
            if (not suffix or name.endswith(suffix)) and base in self.dofs:
                return array[:, self.dofs.index(base)]
        raise KeyError(f"no chassis coordinate '{name}' (dofs: {', '.join(self.dofs)})")

    def corner_index(self, corner: str | int) -> int:
        """The column of a corner given by name or index."""
        if isinstance(corner, int):
            if not -self.n_corners <= corner < self.n_corners:
                raise IndexError(f"corner index {corner} out of range")
            return corner % self.n_corners
        return self.corners.index(corner)

    def take(self, index: np.ndarray | slice) -> Trajectory:
        """The instants ``index`` (a slice or boolean/integer array) of this trajectory."""
        return dataclasses.replace(
            self,
            t=self.t[index],
            **{name: getattr(self, name)[index] for name in ("q", "q_dot", "q_ddot")},
            **{name: getattr(self, name)[index] for name in CORNER_ARRAYS},
            internals={k: v[index] for k, v in self.internals.items()},
        )

    @classmethod
    def concatenate(cls, blocks: Sequence[Trajectory]) -> Trajectory:
        """Consecutive blocks of one run as one (status, metadata of the last block)."""
        last = blocks[-1]
        stack = {name: np.concatenate([getattr(b, name) for b in blocks])
                 for name in ("t", "q", "q_dot", "q_ddot", *CORNER_ARRAYS)}  # fmt: skip
        return dataclasses.replace(
            last, **stack,
            internals={k: np.concatenate([b.internals[k] for b in blocks]) for k in last.internals},
        )  # fmt: skip

    def arrays(self) -> dict[str, np.ndarray]:
        """Every array by its file name (the module docstring's layout)."""
        squeeze = self.n_corners == 1
        out: dict[str, np.ndarray] = {"t": self.t}
        for name in CORNER_ARRAYS:
            array = getattr(self, name)
            out[name] = array[:, 0] if squeeze else array
        out[_CORNERS_KEY] = np.array(self.corners)
        for i, dof in enumerate(self.dofs):
            for suffix, array in zip(_CHASSIS_SUFFIXES, (self.q, self.q_dot, self.q_ddot),
                                     strict=True):  # fmt: skip
                out[dof + suffix] = array[:, i]
        for name, array in self.internals.items():
            out[_INTERNAL_PREFIX + name] = array[:, 0] if squeeze else array
        return out

    def columns(self) -> dict[str, np.ndarray]:
        """Every signal as a 1-D array of length n, by column name: the `arrays` names,
        per-corner ones suffixed ``_<corner>`` when the vehicle has several corners (a
        quarter car's keep the plain names), the chassis coordinates as they are."""
        suffixes = [""] if self.n_corners == 1 else [f"_{c}" for c in self.corners]
        out: dict[str, np.ndarray] = {"t": self.t}
        for name in CORNER_ARRAYS:
            array = getattr(self, name)
            for i, suffix in enumerate(suffixes):
                out[name + suffix] = array[:, i]
        if self.n_corners > 1 or self.dofs != ("heave",):
            for i, dof in enumerate(self.dofs):
                for suffix, array in zip(_CHASSIS_SUFFIXES, (self.q, self.q_dot, self.q_ddot),
                                         strict=True):  # fmt: skip
                    out[dof + suffix] = array[:, i]
        for name, array in self.internals.items():
            for i, suffix in enumerate(suffixes):
                out[_INTERNAL_PREFIX + name + suffix] = array[:, i]
        return out

    def to_pandas(self):  # -> pandas.DataFrame (pandas is imported only when asked for)
        """The trajectory as a `pandas.DataFrame`, one row per control instant, indexed by
        ``t`` (s), with the columns of `columns` (units: `UNITS`)."""
        # Imported here: pandas costs about 0.4 s to import (measured, 2-core machine),
        # which every command would pay while only this method needs it.
        import pandas as pd

        columns = self.columns()
        t = columns.pop("t")
        return pd.DataFrame(columns, index=pd.Index(t, name="t"))

    def save(self, path: str | Path) -> Path:
        """Write a ``.npz`` file (arrays as above plus ``metadata_json``), atomically:
        under a temporary name, renamed when complete (`qcar_mj.outputs`).

        Raises
        ------
        InputError
            the name does not end in ``.npz``.
        OutputError
            the file could not be written (it is then left as it was).
        """
        path = Path(path)
        if path.suffix != ".npz":
            raise InputError(f"trajectory file must end in .npz: {path}")
        meta = {**self.metadata, "status": self.status, "diagnostics": dict(self.diagnostics)}
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_output(path, "trajectory file") as temporary, open(temporary, "wb") as file:
            np.savez(file, **self.arrays(), **{_METADATA_KEY: np.array(json.dumps(meta))})
        return path

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a file written by `save`."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"trajectory file not found: {path}")
        with np.load(path, allow_pickle=False) as data:
            missing = [name for name in ("t", *CORNER_ARRAYS) if name not in data.files]
            if missing:
                raise InputError(f"{path}: not a qcar_mj trajectory (missing {missing[0]!r})")
            corners = (
                tuple(str(c) for c in data[_CORNERS_KEY]) if _CORNERS_KEY in data.files else ("fl",)
            )
            dofs = tuple(d for d in ("heave", "pitch", "roll") if d in data.files) or ("heave",)
            chassis = {}
            for suffix, key in zip(_CHASSIS_SUFFIXES, ("q", "q_dot", "q_ddot"), strict=True):
                if f"heave{suffix}" in data.files:
                    chassis[key] = np.column_stack([data[d + suffix] for d in dofs])
                else:  # a quarter car written before the chassis arrays existed
                    chassis[key] = data["zs" + suffix]
            arrays = {name: data[name] for name in ("t", *CORNER_ARRAYS)}
            internals = {
                k.removeprefix(_INTERNAL_PREFIX): data[k]
                for k in data.files
                if k.startswith(_INTERNAL_PREFIX)
            }
            meta = json.loads(str(data[_METADATA_KEY])) if _METADATA_KEY in data.files else {}
        status = meta.pop("status", "completed")
        diagnostics = meta.pop("diagnostics", {})
        return cls(**arrays, corners=corners, dofs=dofs, **chassis, internals=internals,
                   metadata=meta, status=status, diagnostics=diagnostics)  # fmt: skip
