"""Physical parameters of a vehicle: a sprung body with its degrees of freedom and N corners.

The paper (shared/seed, section 4) says only that its parameters are "the same as
reference [32]" and prints none. The quarter-car defaults are the set commonly cited for
this model, Sun, Gao & Kaynak, IEEE/ASME Trans. Mechatronics 18(3), 2013: a documented
choice, not the paper's printed values. The half- and full-car sets are documented in
their vehicle descriptions (``qcar_mj/data/vehicles/*.toml``). The model files
(``models/*.xml``) are the source of truth; this module names, checks and overrides the
values, and derives what the controllers need from them.

Conventions (ISO 8855): x forward, y left, z up, origin at the sprung body's centre of
mass. The chassis coordinates are heave z (m, up), pitch θ (rad, right-handed about +y:
positive is **nose down**) and roll φ (rad, right-handed about +x: positive is **left side
up**, i.e. rolling to the right). A corner at (x_i, y_i) has the sprung vertical
displacement, linear in the angles as the suspension tendons define it,

    z_s,i = z - x_i θ + y_i φ        (lever arms: row i of `VehicleParams.lever_arms`)

and its suspension deflection is d_i = z_s,i - z_u,i (m, positive in extension).

Symbols per corner follow the paper's eq. (1):

=========  ======  ==============================================
key        unit    meaning
=========  ======  ==============================================
``m_s``    kg      sprung mass (the chassis; of a quarter car: its share of one corner)
``m_u``    kg      unsprung mass of the corner (wheel, hub, brake)
``k_s1``   N/m     linear suspension stiffness
``k_n1``   N/m^3   cubic suspension stiffness
``b_e``    N s/m   suspension damping in extension (d' > 0)
``b_c``    N s/m   suspension damping in compression (d' <= 0)
``k_f``    N/m     tyre stiffness
``b_f``    N s/m   tyre damping
=========  ======  ==============================================

and of the chassis: ``i_pitch``, ``i_roll``, ``i_yaw`` (kg m^2, principal inertias about
y, x, z through the centre of mass) and, per axle with an anti-roll bar, ``k_arb``
(N m/rad, the bar's torsional stiffness against the twist (d_left - d_right) / track).
Every value must lie in its physical range (`qcar_mj.physical_ranges`, our choice: a
1:10 model car to a 100 t truck), wherever it comes from.

The tyre model (``tyre``, one for every corner; `TYRE_MODELS`): ``"linear"`` (the
paper's, the default) or ``"unilateral"`` (the wheel can leave the road; see
`VehicleParams.static_tyre_loads_N` and `qcar_mj.vehicle.laws.wheel_force_N`).
It is stored in the MJCF as the numeric ``tyre_unilateral`` (1: unilateral; absent or 0:
linear) and is a string key of `VehicleParams.replace`, not of `flat_dict` (whose values
are numbers).

Flat keys (`VehicleParams.flat_dict`, overrides): the chassis keys ``m_s``, ``i_pitch``,
``i_roll``, ``i_yaw`` (the inertias only for the rotations the vehicle has); corner keys
bare for a one-corner vehicle, else with the corner as suffix (``k_s1_fl``); a bare corner
key in an override applies to every corner; ``k_arb_<axle>`` for anti-roll bars.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from qcar_mj.errors import InputError
from qcar_mj.physical_ranges import RANGES, check_range

__all__ = [
    "CHASSIS_DOFS",
    "CHASSIS_UNITS",
    "CORNER_COEFFICIENTS",
    "CORNER_KEYS",
    "DOF_SETS",
    "DOF_UNITS",
    "PARAMETER_KEYS",
    "STANDARD_GRAVITY_M_PER_S2",
    "TYRE_LINEAR",
    "TYRE_MODELS",
    "TYRE_UNILATERAL",
    "UNITS",
    "AntiRollBar",
    "CornerParams",
    "QuarterCarParams",
    "VehicleParams",
    "as_vehicle",
    "check_element_name",
    "lever_arm_rows",
    "load_overrides_toml",
    "parameter_unit",
    "parse_overrides",
    "with_overrides",
]

#: Standard acceleration of gravity g_n (m/s^2): 3rd CGPM (1901), ISO 80000-3.
STANDARD_GRAVITY_M_PER_S2 = 9.80665

#: Unit of each quarter-car / corner parameter, by key (SI).
UNITS: dict[str, str] = {
    "m_s": "kg",
    "m_u": "kg",
    "k_s1": "N/m",
    "k_n1": "N/m^3",
    "b_e": "N s/m",
    "b_c": "N s/m",
    "k_f": "N/m",
    "b_f": "N s/m",
}
#: Units of the chassis and geometry keys (SI).
CHASSIS_UNITS: dict[str, str] = {
    "m_s": "kg",
    "i_pitch": "kg m^2",
    "i_roll": "kg m^2",
    "i_yaw": "kg m^2",
    "x_m": "m",
    "y_m": "m",
    "k_arb": "N m/rad",
}

#: The chassis degrees of freedom, in joint-chain order (heave, then pitch, then roll).
CHASSIS_DOFS = ("heave", "pitch", "roll")
#: The vehicles qcar_mj models: quarter car, half car (pitch plane), full car.
DOF_SETS = (("heave",), ("heave", "pitch"), ("heave", "pitch", "roll"))
#: Units of the chassis coordinates.
DOF_UNITS = {"heave": "m", "pitch": "rad", "roll": "rad"}
#: Force-law coefficients stored per corner (the corner's ``<corner>_<key>`` numerics).
CORNER_COEFFICIENTS = ("k_s1", "k_n1", "b_e", "b_c", "k_f", "b_f")
#: Per-corner keys of the flat parameter mapping, in order.
CORNER_KEYS = ("m_u", *CORNER_COEFFICIENTS)
_INERTIA_OF_DOF = {"pitch": "i_pitch", "roll": "i_roll"}
#: The tyre models: the paper's linear tyre (it may pull the wheel down) and the
#: unilateral tyre (the contact force never pulls: the wheel lifts off instead).
TYRE_LINEAR, TYRE_UNILATERAL = "linear", "unilateral"
TYRE_MODELS = (TYRE_LINEAR, TYRE_UNILATERAL)


_STRICTLY_POSITIVE = ("m_s", "m_u", "k_s1", "k_f", "i_pitch", "i_roll", "i_yaw")
_NON_NEGATIVE = ("k_n1", "b_e", "b_c", "b_f", "k_arb")


def _number(name: str, value: object, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise InputError(f"parameter '{name}' must be a number in {unit}, got {value!r}")
    if not math.isfinite(value):
        raise InputError(f"parameter '{name}' must be finite, got {value!r}")
    return float(value)


def _check_coefficients(obj: object, label: str = "") -> None:
    """Normalise and check the eq. (1) fields of ``obj`` (a frozen dataclass)."""
    for key in ("m_u", *CORNER_COEFFICIENTS, *(("m_s",) if hasattr(obj, "m_s") else ())):
        object.__setattr__(obj, key, _ranged(key, getattr(obj, key), key, label))


def _ranged(name: str, value: object, key: str, label: str = "") -> float:
    """A number of the right sign (a mass, stiffness or inertia > 0, a damping >= 0)
    within the physical range of ``key`` (`qcar_mj.physical_ranges`, our choice)."""
    unit = RANGES[key].unit
    number = _number(name + label, value, unit)
    if key in _STRICTLY_POSITIVE and number <= 0.0:
        raise InputError(f"parameter '{name + label}' must be > 0 {unit}, got {number!r}")
    if key in _NON_NEGATIVE and number < 0.0:
        raise InputError(f"parameter '{name + label}' must be >= 0 {unit}, got {number!r}")
    return check_range(f"parameter '{name}'{label}", number, key)


@dataclasses.dataclass(frozen=True)
class QuarterCarParams:
    """Physical parameters of one quarter car (SI units; see the module table).

    Also the quarter-car equivalent of one corner of a bigger vehicle
    (`VehicleParams.quarter_car`): its ``m_s`` is then the corner's static share of the
    sprung mass. Defaults: Sun, Gao & Kaynak (2013), the usual reading of the paper's
    reference [32].
    """

    m_s: float = 600.0
    m_u: float = 60.0
    k_s1: float = 18_000.0
    k_n1: float = 1_000.0
    b_e: float = 2_500.0
    b_c: float = 2_200.0
    k_f: float = 200_000.0
    b_f: float = 1_000.0

    def __post_init__(self) -> None:
        _check_coefficients(self)

    def replace(self, **overrides: Any) -> QuarterCarParams:
        """A copy with ``overrides`` applied; unknown keys raise `InputError`."""
        return with_overrides(self, overrides)

    def as_dict(self) -> dict[str, float]:
        """The parameters as a plain mapping ``key -> value`` (SI)."""
        return dataclasses.asdict(self)

    def linearised(self) -> QuarterCarParams:
        """The linear model the baselines are designed on: k_n1 = 0, b_e = b_c = mean."""
        mean_damping = 0.5 * (self.b_e + self.b_c)
        return self.replace(k_n1=0.0, b_e=mean_damping, b_c=mean_damping)

    def vehicle(self, corner: str = "fl") -> VehicleParams:
        """The same quarter car as a one-corner, heave-only `VehicleParams`."""
        values = self.as_dict()
        m_s = values.pop("m_s")
        return VehicleParams(m_s=m_s, corners=(CornerParams(corner, **values),))


PARAMETER_KEYS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(QuarterCarParams))


def with_overrides(base: QuarterCarParams, overrides: Mapping[str, Any]) -> QuarterCarParams:
    """Apply ``overrides`` to a quarter car, checking every key and value.

    Raises
    ------
    InputError
        an unknown key (named, with the allowed keys) or an impossible value.
    """
    unknown = sorted(set(overrides) - set(PARAMETER_KEYS))
    if unknown:
        raise InputError(
            f"unknown vehicle parameter '{unknown[0]}' (allowed: {', '.join(PARAMETER_KEYS)})"
        )
    return dataclasses.replace(base, **dict(overrides))


def check_element_name(what: str, name: object) -> str:
    """``name`` if it can name MuJoCo elements (``suspension_<name>``, ...) and read
    back: letters, digits and '_', not starting with a digit; else `InputError` naming
    ``what``."""
    if not isinstance(name, str) or not name.isidentifier():
        raise InputError(
            f"{what} must be letters, digits and '_' (not starting with a digit), got {name!r}"
        )
    return name


@dataclasses.dataclass(frozen=True)
class CornerParams:
    """One suspension corner: where it is, its unsprung mass and its force laws (SI).

    Attributes
    ----------
    name
        the corner's name in the model (``fl``, ``r``, ...): letters, digits, ``_``.
    x_m, y_m
        position of the strut relative to the sprung centre of mass (m; x
        forward, y left).
    m_u, k_s1, k_n1, b_e, b_c, k_f, b_f
        see the module table.
    """

    name: str
    x_m: float = 0.0
    y_m: float = 0.0
    m_u: float = 60.0
    k_s1: float = 18_000.0
    k_n1: float = 1_000.0
    b_e: float = 2_500.0
    b_c: float = 2_200.0
    k_f: float = 200_000.0
    b_f: float = 1_000.0

    def __post_init__(self) -> None:
        check_element_name("corner name", self.name)
        _check_coefficients(self, f" of corner '{self.name}'")
        for key in ("x_m", "y_m"):
            object.__setattr__(
                self, key, _ranged(key, getattr(self, key), key, f" of corner '{self.name}'")
            )

    def coefficients(self) -> dict[str, float]:
        """``m_u`` and the force-law coefficients, by key (SI)."""
        return {key: getattr(self, key) for key in CORNER_KEYS}


@dataclasses.dataclass(frozen=True)
class AntiRollBar:
    """A torsion bar between the left and right corner of one axle.

    It resists the twist (d_left - d_right) / track (rad), track = y_left - y_right, with
    the torque k_N_m_per_rad × twist: on each corner a force ± k_arb twist / track
    along its suspension.
    """

    axle: str
    left: str
    right: str
    k_N_m_per_rad: float = 0.0

    def __post_init__(self) -> None:
        check_element_name("anti-roll axle name", self.axle)
        value = _ranged(f"k_arb_{self.axle}", self.k_N_m_per_rad, "k_arb")
        object.__setattr__(self, "k_N_m_per_rad", value)


@dataclasses.dataclass(frozen=True)
class VehicleParams:
    """A vehicle: the sprung body, its degrees of freedom, its corners and anti-roll bars.

    Attributes
    ----------
    m_s
        sprung mass (kg).
    corners
        the corners, in model order.
    dofs
        the chassis degrees of freedom, one of `DOF_SETS`.
    i_pitch, i_roll, i_yaw
        principal inertias of the sprung body about y, x, z
        (kg m^2). Only those of the rotations the vehicle has enter the dynamics
        (i_yaw through the pitch inertia of a rolled body: see
        `qcar_mj.reference.multibody`); all must be > 0 for MuJoCo.
    anti_roll_bars
        per axle, between a left and a right corner.
    tyre
        the tyre model of every corner, one of `TYRE_MODELS` (module docstring).
    """

    m_s: float
    corners: tuple[CornerParams, ...]
    dofs: tuple[str, ...] = ("heave",)
    i_pitch: float = 100.0
    i_roll: float = 100.0
    i_yaw: float = 100.0
    anti_roll_bars: tuple[AntiRollBar, ...] = ()
    tyre: str = TYRE_LINEAR

    def __post_init__(self) -> None:
        if self.tyre not in TYRE_MODELS:
            raise InputError(
                f"parameter 'tyre' must be one of {', '.join(TYRE_MODELS)}, got {self.tyre!r}"
            )
        object.__setattr__(self, "corners", tuple(self.corners))
        object.__setattr__(self, "dofs", tuple(self.dofs))
        object.__setattr__(self, "anti_roll_bars", tuple(self.anti_roll_bars))
        for key in ("m_s", "i_pitch", "i_roll", "i_yaw"):
            object.__setattr__(self, key, _ranged(key, getattr(self, key), key))
        inertias = {"i_roll": self.i_roll, "i_pitch": self.i_pitch, "i_yaw": self.i_yaw}
        for key, value in inertias.items():
            others = sum(v for k, v in inertias.items() if k != key)
            if value > others * (1.0 + 1e-12):
                raise InputError(
                    f"parameter '{key}' = {value!r} kg m^2 exceeds the sum of the other two "
                    f"principal inertias ({others!r}): no rigid body has such inertia "
                    "(MuJoCo refuses it); raise them too"
                )
        if self.dofs not in DOF_SETS:
            raise InputError(
                f"chassis dofs must be one of {', '.join(map(str, map(list, DOF_SETS)))}, "
                f"got {list(self.dofs)}"
            )
        if not self.corners:
            raise InputError("a vehicle needs at least one corner")
        names = [c.name for c in self.corners]
        duplicate = next((n for n in names if names.count(n) > 1), None)
        if duplicate is not None:
            raise InputError(f"corner '{duplicate}' is given twice")
        for bar in self.anti_roll_bars:
            for side in (bar.left, bar.right):
                if side not in names:
                    raise InputError(f"anti-roll bar '{bar.axle}': no corner named '{side}'")
            if "roll" not in self.dofs:
                raise InputError(f"anti-roll bar '{bar.axle}' needs a vehicle that rolls")
            if not self.corner(bar.left).y_m > self.corner(bar.right).y_m:
                raise InputError(
                    f"anti-roll bar '{bar.axle}': corner '{bar.left}' must be left of "
                    f"'{bar.right}' (larger y_m)"
                )
        rank = np.linalg.matrix_rank(self.lever_arms())
        if rank < len(self.dofs):
            raise InputError(
                f"the corners' positions do not support every chassis dof {list(self.dofs)} "
                "(the lever-arm matrix is rank deficient)"
            )

    # -- access --------------------------------------------------------------------------

    @property
    def corner_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.corners)

    @property
    def n_corners(self) -> int:
        return len(self.corners)

    def corner(self, name: str) -> CornerParams:
        """The corner called ``name``."""
        for corner in self.corners:
            if corner.name == name:
                return corner
        raise InputError(f"no corner named '{name}' (corners: {', '.join(self.corner_names)})")

    def index(self, name: str) -> int:
        """Position of corner ``name`` in `corners`."""
        return self.corner_names.index(self.corner(name).name)

    def lever_arms(self) -> np.ndarray:
        """J (C, D): z_s,i = sum_j J[i, j] q_j for the chassis coordinates q = dofs.

        Rows [1, -x_i, y_i] cut to the vehicle's dofs (module docstring). The suspension
        force F_i on the chassis is J[i]ᵀ F_i in generalised forces (N, N m, N m).
        """
        columns = {"heave": lambda c: 1.0, "pitch": lambda c: -c.x_m, "roll": lambda c: c.y_m}
        return np.array([[columns[d](c) for d in self.dofs] for c in self.corners])

    def inertia_of(self, dof: str) -> float:
        """The generalised mass of a chassis dof at rest: m_s, i_pitch or i_roll."""
        return self.m_s if dof == "heave" else getattr(self, _INERTIA_OF_DOF[dof])

    # -- derived -------------------------------------------------------------------------

    def static_corner_loads_N(self) -> np.ndarray:
        """Static load on each corner's suspension from the sprung weight (N), shape (C,).

        The rigid chassis on the linear suspension springs (with the anti-roll bars) and
        tyres, under gravity m_s g at its centre of mass: the spring forces k_s1 d_i at
        equilibrium. For a quarter car it is m_s g; for a half car m_s g b / (a + b) at
        the front; with several corners per axle the stiffnesses share the load.
        """
        stiffness = self.stiffness_matrix()
        n_dof = len(self.dofs)
        load = np.zeros(stiffness.shape[0])
        load[0] = -self.m_s * STANDARD_GRAVITY_M_PER_S2  # gravity on the heave coordinate
        x = np.linalg.solve(stiffness, load)
        deflection = self.lever_arms() @ x[:n_dof] - x[n_dof:]
        return -np.array([c.k_s1 for c in self.corners]) * deflection

    def static_tyre_loads_N(self) -> np.ndarray:
        """Static load each tyre carries (N), shape (C,).

        The tyre forces at rest under gravity (m_s g at the centre of mass, m_u,i g at each
        wheel) on the linear springs, anti-roll bars and tyres: W_i = -k_f,i z_u,i there.
        They balance the weights (Σ W_i = (m_s + Σ m_u,i) g) and both moments; with left-
        right symmetry W_i = (s_i + m_u,i) g (s_i: `static_sprung_shares_kg`), otherwise the
        bars and the wheels' settlement move load between corners (four supports are
        statically indeterminate). A quarter car gets (m_s + m_u) g (the bundled one:
        (600 + 60) kg × 9.80665 m/s² = 6472.389 N). The model has gravity off and
        its coordinates are deviations from the static equilibrium, where every tyre is
        already compressed by W_i / k_f and pushes up with W_i; the tyre force in the
        equations is the *dynamic* part only. The unilateral tyre bounds the total
        contact force W_i - (k_f (z_u - z_r) + b_f (ż_u - ż_r)) below by 0, i.e. the
        dynamic force may not pull the wheel down by more than W_i.
        """
        n_dof = len(self.dofs)
        m_u = np.array([c.m_u for c in self.corners])
        load = np.zeros(n_dof + self.n_corners)
        load[0] = -self.m_s * STANDARD_GRAVITY_M_PER_S2  # on the heave coordinate
        load[n_dof:] = -m_u * STANDARD_GRAVITY_M_PER_S2
        x = np.linalg.solve(self.stiffness_matrix(), load)
        tyre = -np.array([c.k_f for c in self.corners]) * x[n_dof:]
        # the shares of the total weight, so the loads sum to it without the solve's
        # rounding (one corner: exactly (m_s + m_u) g)
        return (self.m_s + float(m_u.sum())) * STANDARD_GRAVITY_M_PER_S2 * (tyre / tyre.sum())

    def static_sprung_shares_kg(self) -> np.ndarray:
        """Each corner's static share of the sprung mass (kg), shape (C,); sums to m_s.

        The static corner loads normalised to m_s (so a one-corner car gets m_s exactly).
        """
        loads = self.static_corner_loads_N()
        return self.m_s * (loads / loads.sum())

    def stiffness_matrix(self) -> np.ndarray:
        """The linear stiffness matrix (D + C, D + C) on q = [chassis dofs, z_u] (SI).

        Suspension springs k_s1 (the cubic term is zero at equilibrium), anti-roll bars
        and tyres (z_r = 0): the potential energy is ½ qᵀ K q.
        """
        n_dof, n = len(self.dofs), self.n_corners
        J = self.lever_arms()
        # deflection d = G q with G = [J, -I]
        G = np.hstack([J, -np.eye(n)])
        K = G.T @ np.diag([c.k_s1 for c in self.corners]) @ G
        for bar in self.anti_roll_bars:
            left, right = self.index(bar.left), self.index(bar.right)
            track = self.corners[left].y_m - self.corners[right].y_m
            twist = (G[left] - G[right]) / track
            K += bar.k_N_m_per_rad * np.outer(twist, twist)
        K[n_dof:, n_dof:] += np.diag([c.k_f for c in self.corners])
        return K

    def quarter_car(self, corner: str | int) -> QuarterCarParams:
        """The quarter-car equivalent of one corner: its static share of m_s, its own
        unsprung mass and force laws (the decentralised controllers' model)."""
        index = corner if isinstance(corner, int) else self.index(corner)
        c = self.corners[index]
        share = float(self.static_sprung_shares_kg()[index])
        return QuarterCarParams(m_s=share, **c.coefficients())

    def linearised(self) -> VehicleParams:
        """The linear model: k_n1 = 0, b_e = b_c = their mean, at every corner."""
        corners = []
        for c in self.corners:
            mean = 0.5 * (c.b_e + c.b_c)
            corners.append(dataclasses.replace(c, k_n1=0.0, b_e=mean, b_c=mean))
        return dataclasses.replace(self, corners=tuple(corners))

    # -- flat mapping and overrides ------------------------------------------------------

    def _suffix(self, corner: str) -> str:
        return "" if self.n_corners == 1 else f"_{corner}"

    def flat_dict(self) -> dict[str, float]:
        """Every parameter by flat key (module docstring), SI. A quarter car gives
        exactly the keys of `QuarterCarParams` in its order."""
        out: dict[str, float] = {"m_s": self.m_s}
        for dof in self.dofs[1:]:
            out[_INERTIA_OF_DOF[dof]] = getattr(self, _INERTIA_OF_DOF[dof])
        if len(self.dofs) == 3:
            out["i_yaw"] = self.i_yaw
        for c in self.corners:
            suffix = self._suffix(c.name)
            out.update({f"{key}{suffix}": value for key, value in c.coefficients().items()})
        for bar in self.anti_roll_bars:
            out[f"k_arb_{bar.axle}"] = bar.k_N_m_per_rad
        return out

    def as_dict(self) -> dict[str, Any]:
        """A JSON-able description: the flat parameters plus the geometry (SI)."""
        return {
            **self.flat_dict(),
            "dofs": list(self.dofs),
            "corners": {c.name: {"x_m": c.x_m, "y_m": c.y_m} for c in self.corners},
            "anti_roll_bars": {
                b.axle: {"left": b.left, "right": b.right} for b in self.anti_roll_bars
            },
        }

    def override_keys(self) -> tuple[str, ...]:
        """Every key `replace` accepts."""
        keys = ["m_s", "i_pitch", "i_roll", "i_yaw", *CORNER_KEYS]
        for c in self.corners:
            keys += [f"{key}_{c.name}" for key in CORNER_KEYS]
        keys += [f"k_arb_{b.axle}" for b in self.anti_roll_bars]
        keys.append("tyre")
        return tuple(dict.fromkeys(keys))

    def replace(self, **overrides: Any) -> VehicleParams:
        """A copy with flat-key ``overrides`` (a bare corner key sets every corner);
        ``tyre`` sets the tyre model (`TYRE_MODELS`).

        Raises
        ------
        InputError
            an unknown key (named, with the allowed keys) or a bad value.
        """
        allowed = self.override_keys()
        unknown = [key for key in overrides if key not in allowed]
        if unknown:
            raise InputError(
                f"unknown vehicle parameter '{unknown[0]}' (allowed: {', '.join(allowed)})"
            )
        chassis = {k: v for k, v in overrides.items()
                   if k in ("m_s", "i_pitch", "i_roll", "i_yaw", "tyre")}  # fmt: skip
        corners = []
        for c in self.corners:
            values = {k: v for k, v in overrides.items() if k in CORNER_KEYS}
            values.update(
                {k.removesuffix(f"_{c.name}"): v for k, v in overrides.items()
                 if k.endswith(f"_{c.name}") and k.removesuffix(f"_{c.name}") in CORNER_KEYS}
            )  # fmt: skip
            corners.append(dataclasses.replace(c, **values) if values else c)
        bars = tuple(
            dataclasses.replace(b, k_N_m_per_rad=overrides[f"k_arb_{b.axle}"])
            if f"k_arb_{b.axle}" in overrides
            else b
            for b in self.anti_roll_bars
        )
        return dataclasses.replace(self, **chassis, corners=tuple(corners), anti_roll_bars=bars)


def parameter_unit(key: str) -> str:
    """The unit of a flat parameter key (``k_s1``, ``k_s1_fl``, ``k_arb_f``, ``i_roll``)."""
    if key in UNITS:
        return UNITS[key]
    if key in CHASSIS_UNITS:
        return CHASSIS_UNITS[key]
    if key.startswith("k_arb_"):
        return CHASSIS_UNITS["k_arb"]
    base = next((k for k in CORNER_KEYS if key.startswith(k + "_")), None)
    if base is None:
        raise KeyError(f"no parameter '{key}'")
    return UNITS[base]


def as_vehicle(params: VehicleParams | QuarterCarParams) -> VehicleParams:
    """A `VehicleParams`; a `QuarterCarParams` becomes the one-corner, heave-only vehicle."""
    return params.vehicle() if isinstance(params, QuarterCarParams) else params


def parse_overrides(table: Mapping[str, Any], where: str = "[vehicle]") -> dict[str, Any]:
    """Flat overrides from a TOML table: flat keys, or one sub-table per corner
    (``[vehicle.fl] k_s1 = ...`` is ``k_s1_fl``).

    Raises
    ------
    InputError
        a sub-table that is not a mapping of numbers.
    """
    out: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, Mapping):
            for inner, number in value.items():
                if isinstance(number, Mapping):
                    raise InputError(f"{where}.{key}: '{inner}' must be a number, not a table")
                out[f"{inner}_{key}"] = number
        else:
            out[key] = value
    return out


def load_overrides_toml(path: str | Path) -> dict[str, Any]:
    """Read parameter overrides from a TOML file: a flat table of ``key = value``.

    A file with a ``[vehicle]`` table (a scenario file) is also accepted; its ``model``
    and ``disturbance`` keys are ignored here. Keys are checked when they are applied.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"parameter file not found: {path}") from None
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    if "vehicle" in table and isinstance(table["vehicle"], dict):
        table = {k: v for k, v in table["vehicle"].items() if k not in ("model", "disturbance")}
    return parse_overrides(table)


def lever_arm_rows(dofs: Sequence[str], x_m: float, y_m: float) -> list[float]:
    """One row of `VehicleParams.lever_arms` for a corner at (x_m, y_m)."""
    values = {"heave": 1.0, "pitch": -x_m, "roll": y_m}
    return [values[d] for d in dofs]
