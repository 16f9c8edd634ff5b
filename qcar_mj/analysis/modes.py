"""Modal analysis of a vehicle's state matrix: frequencies, damping, shapes and names.

A mode is one eigenvalue λ of a state matrix A (1/s) with its eigenvector, one entry per
conjugate pair (the one with Im λ > 0) and one per real eigenvalue (an overdamped
mode)::

    natural frequency   f_n = |λ| / 2π          (Hz)
    damped frequency    f_d = |Im λ| / 2π       (Hz)
    damping ratio       ζ   = -Re λ / |λ|       (1 for a real stable eigenvalue)

**Shape.** The physical displacements of the eigenvector: every state matrix here has
the velocities of the chassis dofs q (heave m, pitch rad, roll rad) and of each wheel
z_u among its states, so the displacements are q = q̇ / λ, z_u = ż_u / λ (for the
analytic state x = [p_q, p_t, v_q, v_u] of `qcar_mj.controllers.linear_model`: q = v_q / λ,
z_u = v_u / λ). To compare a rotation with a displacement fairly, a chassis rotation is
measured by the vertical displacement it causes at the farthest corner, |J_ij| q_j with
max_i |J_ij| (pitch: the largest |x_i|, roll: the largest |y_i|); heave and wheels are
in metres. The shape maps each coordinate (``heave``, ``pitch``, ``roll``, ``zu`` for a
quarter car or ``zu_<corner>``) to that amplitude divided by the largest one, with the
sign of its phase relative to the largest component (+ within ±90°, - beyond): the
largest is exactly 1.

**Name** (`mode_name`), from the shape: if a chassis coordinate is the largest, the mode is
``heave``, ``pitch`` or ``roll``; otherwise it is a wheel hop, named by the axle of the
largest wheel: ``wheel hop`` on a quarter car, ``wheel hop f`` / ``wheel hop r`` on a
half car (an axle with one corner: the corner's name), and on a full car ``wheel hop f
in phase`` or ``wheel hop f anti-phase`` by the signs of the two wheels of that axle
(axles are the corners with the same x_m; an axle's name is the common prefix of its
corners' names, ``f`` for ``fl``, ``fr``). A real (overdamped) eigenvalue adds
`` (overdamped)``; a name that repeats within one source gets `` 2``, `` 3`` in order of
frequency.

`analytic_modes` (the linear model's A), `mujoco_modes` (MuJoCo's own linearisation,
`qcar_mj.analysis.linearise`), `closed_loop_modes` (A + B_u K of a linear controller,
without and with a Padé model of a constant delay) and `compare_modes` (the two sources
side by side) build on `modes_of`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from qcar_mj.analysis.linearise import Linearisation, linearise, relative_difference
from qcar_mj.controllers.delay_margin import DynamicStateFeedback, closed_loop_matrix, pade_delay
from qcar_mj.controllers.linear_model import LinearVehicle, linear_vehicle
from qcar_mj.vehicle.model import Vehicle
from qcar_mj.vehicle.params import QuarterCarParams, VehicleParams, as_vehicle

__all__ = [
    "CLOSED_LOOP_PADE_ORDER",
    "CONTINUATION_STEPS",
    "DEFAULT_DELAY_S",
    "DELAY_MODE_NAME",
    "REAL_EIGENVALUE_RTOL",
    "SOURCE_ANALYTIC",
    "SOURCE_CLOSED_LOOP",
    "SOURCE_CLOSED_LOOP_DELAY",
    "SOURCE_MUJOCO",
    "ModalAnalysis",
    "Mode",
    "ModeComparison",
    "analytic_modes",
    "closed_loop_modes",
    "compare_modes",
    "coordinate_names",
    "modal_analysis",
    "mode_name",
    "modes_of",
    "mujoco_modes",
]

SOURCE_ANALYTIC = "analytic"
SOURCE_MUJOCO = "mujoco"
SOURCE_CLOSED_LOOP = "closed_loop"
SOURCE_CLOSED_LOOP_DELAY = "closed_loop_delay"
#: An eigenvalue with |Im λ| <= this times |λ| is real (an overdamped mode).
REAL_EIGENVALUE_RTOL = 1e-9
#: Order of the Padé model of the constant delay in `closed_loop_modes` (per actuator,
#: `qcar_mj.controllers.delay_margin.pade_delay`): our choice, 4. At 15 ms the vehicle's
#: closed-loop modes (quarter and half car under hinf, full car under lqr) agree with
#: orders 6 and 8 in every printed digit (f_n to 1e-4 Hz, ζ to 1e-4); order 2 is off by
#: up to 0.2 % in f_n and 0.0023 in ζ (measured).
CLOSED_LOOP_PADE_ORDER = 4
#: The constant delay of the delayed closed-loop modes when none is given (s): OUR CHOICE,
#: 15 ms, the mean of the paper's delay profile h(t) = 15 + 10 sin(πt) ms (scenario 2).
DEFAULT_DELAY_S = 0.015
#: Steps of the continuations that name the closed-loop modes (`closed_loop_modes`): our
#: choice. Measured: every name is the same with 20, 50 and 100 steps on the three bundled
#: cars under passive, skyhook, lqr, hinf and hinf-delay, without and with a 15 ms delay.
CONTINUATION_STEPS = 50
#: Name of a closed-loop mode that belongs to the delay model or to a dynamic
#: controller's own states rather than to the vehicle (`closed_loop_modes`).
DELAY_MODE_NAME = "delay/controller state"


@dataclasses.dataclass(frozen=True)
class Mode:
    """One mode (module docstring).

    Attributes
    ----------
    source
        ``analytic``, ``mujoco``, ``closed_loop`` or ``closed_loop_delay``.
    name
        from the shape (module docstring), e.g. ``heave``, ``wheel hop f in phase``.
    eigenvalue
        λ (1/s), Im λ >= 0.
    shape
        coordinate -> normalised amplitude (dimensionless, the largest 1).
    """

    source: str
    name: str
    eigenvalue: complex
    shape: Mapping[str, float]

    @property
    def natural_frequency_hz(self) -> float:
        """|λ| / 2π (Hz)."""
        return abs(self.eigenvalue) / (2.0 * math.pi)

    @property
    def damped_frequency_hz(self) -> float:
        """|Im λ| / 2π (Hz)."""
        return abs(self.eigenvalue.imag) / (2.0 * math.pi)

    @property
    def damping_ratio(self) -> float:
        """-Re λ / |λ| (dimensionless; < 0: unstable)."""
        return -self.eigenvalue.real / abs(self.eigenvalue)

    def as_dict(self) -> dict:
        """The ``qcar-mj modes --json`` entry (DESIGN.md), with the eigenvalue as
        [Re, Im] (1/s)."""
        return {
            "source": self.source,
            "name": self.name,
            "natural_frequency_hz": self.natural_frequency_hz,
            "damped_frequency_hz": self.damped_frequency_hz,
            "damping_ratio": self.damping_ratio,
            "eigenvalue_per_s": [self.eigenvalue.real, self.eigenvalue.imag],
            "shape": dict(self.shape),
        }


def coordinate_names(params: VehicleParams | QuarterCarParams) -> tuple[str, ...]:
    """The shape's coordinates: the chassis dofs, then ``zu`` (one corner) or
    ``zu_<corner>`` per corner."""
    p = as_vehicle(params)
    wheels = ("zu",) if p.n_corners == 1 else tuple(f"zu_{c}" for c in p.corner_names)
    return (*p.dofs, *wheels)


def _axles(params: VehicleParams) -> list[tuple[str, tuple[int, ...]]]:
    """(name, corner indices) per axle: the corners with the same x_m, in corner order."""
    groups: dict[float, list[int]] = {}
    for i, c in enumerate(params.corners):
        groups.setdefault(round(c.x_m, 9), []).append(i)
    axles = []
    for k, members in enumerate(groups.values()):
        names = [params.corners[i].name for i in members]
        prefix = names[0]
        for other in names[1:]:  # the common prefix of the corner names
            while not other.startswith(prefix):
                prefix = prefix[:-1]
        axles.append((prefix or f"axle {k + 1}", tuple(members)))
    return axles


def mode_name(params: VehicleParams | QuarterCarParams, amplitudes: np.ndarray,
              signs: np.ndarray) -> str:  # fmt: skip
    """The name of a mode from its fair amplitudes (D + C,) and signs (module docstring)."""
    p = as_vehicle(params)
    n_d = len(p.dofs)
    largest = int(np.argmax(amplitudes))
    if largest < n_d:
        return p.dofs[largest]
    if p.n_corners == 1:
        return "wheel hop"
    wheel = largest - n_d
    for axle, members in _axles(p):
        if wheel in members:
            if len(members) != 2:
                return f"wheel hop {axle}"
            a, b = (signs[n_d + i] for i in members)
            return f"wheel hop {axle} {'in phase' if a == b else 'anti-phase'}"
    raise AssertionError("a wheel on no axle")  # pragma: no cover


def _fair_scales(params: VehicleParams) -> np.ndarray:
    """Per coordinate: the vertical displacement per unit of it at the farthest corner."""
    J = params.lever_arms()
    return np.concatenate([np.max(np.abs(J), axis=0), np.ones(params.n_corners)])


def modes_of(A: np.ndarray, velocity_rows: Sequence[int], params: VehicleParams | QuarterCarParams,
             source: str) -> tuple[Mode, ...]:  # fmt: skip
    """The modes of a state matrix, sorted by natural frequency (module docstring).

    Parameters
    ----------
    A
        (n, n) state matrix (1/s).
    velocity_rows
        (D + C,) the state index of each chassis dof's rate and each wheel's ż_u,
        in the order of `coordinate_names`.
    params
        the vehicle (dofs, corners and their positions, for the shape and names).
    source
        the `Mode.source` of every mode.
    """
    p = as_vehicle(params)
    eigenvalues, vectors = np.linalg.eig(np.asarray(A, dtype=float))
    names = coordinate_names(p)
    scales = _fair_scales(p)
    rows = list(velocity_rows)
    found = []
    for lam, vec in zip(eigenvalues, vectors.T, strict=True):
        real = abs(lam.imag) <= REAL_EIGENVALUE_RTOL * abs(lam)
        if not real and lam.imag < 0.0:
            continue  # the conjugate of a pair already counted
        lam = complex(lam.real, 0.0) if real else complex(lam)
        displacement = vec[rows] / lam if lam != 0 else vec[rows]
        fair = displacement * scales
        ref = fair[int(np.argmax(np.abs(fair)))]
        magnitude = np.abs(fair) / abs(ref)
        phase = np.angle(fair / ref) if abs(ref) > 0 else np.zeros(len(fair))
        signs = np.where(np.cos(phase) >= 0.0, 1.0, -1.0)
        name = mode_name(p, magnitude, signs) + (" (overdamped)" if real else "")
        shape = {n: float(s * m) for n, s, m in zip(names, signs, magnitude, strict=True)}
        found.append(Mode(source, name, lam, shape))
    found.sort(key=lambda m: (abs(m.eigenvalue), m.eigenvalue.real))
    return _unique_names(found)


def _unique_names(modes: Sequence[Mode]) -> tuple[Mode, ...]:
    seen: dict[str, int] = {}
    out = []
    for m in modes:
        seen[m.name] = seen.get(m.name, 0) + 1
        count = seen[m.name]
        out.append(m if count == 1 else dataclasses.replace(m, name=f"{m.name} {count}"))
    return tuple(out)


def _analytic_velocity_rows(model: LinearVehicle) -> list[int]:
    n_d, n_c = model.n_dofs, model.n_corners
    return list(range(n_d + n_c, 2 * (n_d + n_c)))


def analytic_modes(params: VehicleParams | QuarterCarParams) -> tuple[Mode, ...]:
    """The modes of `linear_vehicle(params).A` (source ``analytic``), by frequency."""
    model = linear_vehicle(params)
    return modes_of(model.A, _analytic_velocity_rows(model), model.params, SOURCE_ANALYTIC)


def mujoco_modes(vehicle: Vehicle | Linearisation, centred: bool = True) -> tuple[Mode, ...]:
    """The modes of MuJoCo's own linearisation (source ``mujoco``), by frequency.

    ``vehicle``: a compiled vehicle (linearised here with ``centred``) or a
    `Linearisation` already made. The A used is MuJoCo's, in MuJoCo's coordinates (the
    shape reads its joint velocities directly).
    """
    lin = vehicle if isinstance(vehicle, Linearisation) else linearise(vehicle, centred=centred)
    p = lin.params
    nv = len(lin.coordinates)
    joint_of = {dof: f"chassis_{dof}" for dof in p.dofs}
    joint_of.update({f"zu_{c}" if p.n_corners > 1 else "zu": f"wheel_{c}_z"
                     for c in p.corner_names})  # fmt: skip
    rows = [nv + lin.coordinates.index(joint_of[name]) for name in coordinate_names(p)]
    return modes_of(lin.A, rows, p, SOURCE_MUJOCO)


def _delayed_matrix(A: np.ndarray, B: np.ndarray, feedback: DynamicStateFeedback,
                    delay_s: float, pade_order: int) -> np.ndarray:  # fmt: skip
    """The closed loop on [x, ξ, η] with a [N/N] Padé model η of the delay per actuator."""
    n = A.shape[0]
    A_p, B_p, C_p, D_p = pade_delay(delay_s, pade_order)
    eye = np.eye(B.shape[1])
    A_d, B_d, C_d, D_d = (np.kron(eye, M) for M in (A_p, B_p, C_p, D_p))
    c, k, m = feedback, feedback.A_c.shape[0], A_d.shape[0]
    u_of = np.hstack([c.D_c, c.C_c, np.zeros((B.shape[1], m))])
    return np.vstack([
        np.hstack([A, np.zeros((n, k)), B @ C_d]) + B @ D_d @ u_of,
        np.hstack([c.B_c, c.A_c, np.zeros((k, m))]),
        np.hstack([np.zeros((m, n + k)), A_d]) + B_d @ u_of,
    ])  # fmt: skip


def _continue(names: Sequence[str], start: Sequence[complex], path, rows: Sequence[int],
              params: VehicleParams, source: str) -> tuple[Mode, ...]:  # fmt: skip
    """Follow the modes ``start`` (named ``names``) along the matrices of ``path``: at each
    step every followed mode goes to the nearest new one (least total |Δλ|/|λ|), and at
    the end keeps its name; the rest are `DELAY_MODE_NAME`."""
    current = list(start)
    found: tuple[Mode, ...] = ()
    chosen: list[int] = []
    for matrix in path:
        found = modes_of(matrix, rows, params, source)
        cost = np.array([[abs(f.eigenvalue - lam) / abs(lam) for f in found] for lam in current])
        _, chosen_array = linear_sum_assignment(cost)
        chosen = chosen_array.tolist()
        current = [found[i].eigenvalue for i in chosen]
    name_of = dict(zip(chosen, names, strict=True))
    vehicle = [dataclasses.replace(m, name=name_of[i]) for i, m in enumerate(found) if i in name_of]
    others = _unique_names([dataclasses.replace(m, name=DELAY_MODE_NAME)
                            for i, m in enumerate(found) if i not in name_of])  # fmt: skip
    return tuple(sorted((*vehicle, *others), key=lambda m: (abs(m.eigenvalue), m.eigenvalue.real)))


def closed_loop_modes(
    params: VehicleParams | QuarterCarParams,
    feedback: DynamicStateFeedback,
    delay_s: float = 0.0,
    pade_order: int = CLOSED_LOOP_PADE_ORDER,
) -> tuple[Mode, ...]:
    """The modes of the linear model under a linear controller (source ``closed_loop``,
    or ``closed_loop_delay`` with ``delay_s`` > 0), by frequency.

    Parameters
    ----------
    feedback
        the controller's linear form on the analytic state (a static gain has no
        states: ``A_c`` (0, 0), ``D_c`` = K (C, n)).
    delay_s
        a constant delay (s) on every actuator, through a [N/N] Padé model per
        actuator (N = ``pade_order``); 0: none.

    Names. A static gain's closed loop A + B_u K has the vehicle's number of modes, each
    named from its shape. A controller's own states and the Padé states add modes, and a
    delay can change which coordinate dominates a mode; so these closed loops are reached
    by continuation from A + B_u D_c, whose modes are named from their shapes: the
    controller's dynamics are switched in (C_c scaled from 0 to 1) and then the delay
    grown from 0 to ``delay_s``, in `CONTINUATION_STEPS` steps each, every mode followed
    to its nearest successor (`scipy.optimize.linear_sum_assignment` on |Δλ|/|λ|). A
    followed mode keeps the name it started with (its shape is its own); the others are
    `DELAY_MODE_NAME`.
    """
    model = linear_vehicle(params)
    A, B, p = model.A, model.B_u, model.params
    rows = _analytic_velocity_rows(model)
    static = modes_of(A + B @ feedback.D_c, rows, p, SOURCE_CLOSED_LOOP)
    if feedback.A_c.shape[0] == 0 and delay_s == 0.0:
        return static
    names = [m.name for m in static]
    steps = np.linspace(0.0, 1.0, CONTINUATION_STEPS + 1)[1:]
    path = [closed_loop_matrix(A, B, dataclasses.replace(feedback, C_c=s * feedback.C_c))
            for s in steps] if feedback.A_c.shape[0] else [A + B @ feedback.D_c]  # fmt: skip
    undelayed = _continue(names, [m.eigenvalue for m in static], path, rows, p,
                          SOURCE_CLOSED_LOOP)  # fmt: skip
    if delay_s == 0.0:
        return undelayed
    followed = [m for m in undelayed if m.name != DELAY_MODE_NAME]
    path = [_delayed_matrix(A, B, feedback, s * delay_s, pade_order) for s in steps]
    return _continue([m.name for m in followed], [m.eigenvalue for m in followed], path, rows,
                     p, SOURCE_CLOSED_LOOP_DELAY)  # fmt: skip


@dataclasses.dataclass(frozen=True)
class ModeComparison:
    """The modes of two sources, matched by name.

    Attributes
    ----------
    analytic, mujoco
        each source's modes, by frequency.
    pairs
        (analytic, mujoco) matched by name (by frequency order where the names
        differ).
    """

    analytic: tuple[Mode, ...]
    mujoco: tuple[Mode, ...]
    pairs: tuple[tuple[Mode, Mode], ...]

    @property
    def relative_differences(self) -> tuple[float, ...]:
        """|λ_mujoco - λ_analytic| / |λ_analytic| per pair (dimensionless)."""
        return tuple(abs(m.eigenvalue - a.eigenvalue) / abs(a.eigenvalue) for a, m in self.pairs)

    @property
    def max_relative_difference(self) -> float:
        """The largest of `relative_differences`: it bounds the relative differences of
        the natural frequency and the damping ratio's too (both are smooth in λ)."""
        return max(self.relative_differences)


def compare_modes(analytic: Sequence[Mode], mujoco: Sequence[Mode]) -> ModeComparison:
    """Match two sources' modes by name (else by frequency order)."""
    by_name = {m.name: m for m in mujoco}
    if len(analytic) == len(mujoco) and all(a.name in by_name for a in analytic):
        pairs = tuple((a, by_name[a.name]) for a in analytic)
    else:
        pairs = tuple(zip(analytic, mujoco, strict=False))
    return ModeComparison(tuple(analytic), tuple(mujoco), pairs)


@dataclasses.dataclass(frozen=True)
class ModalAnalysis:
    """What ``qcar-mj modes`` reports for one vehicle (and controller).

    Attributes
    ----------
    model
        the model file (or description) analysed.
    comparison
        the analytic and MuJoCo modes matched (`compare_modes`).
    A_relative_difference
        `qcar_mj.analysis.linearise.relative_difference` of MuJoCo's A (in the
        analytic state) against the analytic A (dimensionless).
    controller
        the controller's name, or None.
    closed_loop, closed_loop_delay
        the closed-loop modes without and with the delay (empty without a controller).
    delay_s, pade_order
        the constant delay of ``closed_loop_delay`` (s) and its Padé order.
    """

    model: str
    comparison: ModeComparison
    A_relative_difference: float
    controller: str | None = None
    closed_loop: tuple[Mode, ...] = ()
    closed_loop_delay: tuple[Mode, ...] = ()
    delay_s: float | None = None
    pade_order: int | None = None

    @property
    def modes(self) -> tuple[Mode, ...]:
        """Every mode: analytic, MuJoCo, then the closed loop's."""
        c = self.comparison
        return (*c.analytic, *c.mujoco, *self.closed_loop, *self.closed_loop_delay)

    @property
    def max_relative_difference(self) -> float:
        """`ModeComparison.max_relative_difference` (dimensionless)."""
        return self.comparison.max_relative_difference

    def as_json(self) -> dict:
        """The ``qcar-mj modes --json`` object (DESIGN.md): ``modes`` (each MuJoCo mode
        also with its ``relative_difference`` to the analytic one of its name) and
        ``max_relative_difference``, with the model, controller and delay."""
        difference = {id(m): d for (_, m), d in zip(self.comparison.pairs,
                                                    self.comparison.relative_differences,
                                                    strict=True)}  # fmt: skip
        entries = []
        for mode in self.modes:
            entry = mode.as_dict()
            if id(mode) in difference:
                entry["relative_difference"] = difference[id(mode)]
            entries.append(entry)
        return {
            "model": self.model,
            "modes": entries,
            "max_relative_difference": self.max_relative_difference,
            "max_relative_difference_A": self.A_relative_difference,
            "controller": self.controller,
            "delay_s": self.delay_s,
            "pade_order": self.pade_order,
        }

    def format_text(self) -> str:
        """Tables: the two sources side by side with their difference; the closed loop
        without and with the delay side by side."""
        lines = [f"modes of {self.model} (f_n = |λ|/2π, f_d = |Im λ|/2π, ζ = -Re λ/|λ|)", "",
                 f"{'mode':<26} {'analytic f_n':>12} {'f_d':>8} {'ζ':>7}   "
                 f"{'mujoco f_n':>10} {'f_d':>8} {'ζ':>7}   {'|Δλ|/|λ|':>9}"]  # fmt: skip
        for (a, m), d in zip(self.comparison.pairs, self.comparison.relative_differences,
                             strict=True):  # fmt: skip
            lines.append(f"{a.name:<26} {a.natural_frequency_hz:9.4f} Hz "
                         f"{a.damped_frequency_hz:8.4f} {a.damping_ratio:7.4f}   "
                         f"{m.natural_frequency_hz:7.4f} Hz "
                         f"{m.damped_frequency_hz:8.4f} {m.damping_ratio:7.4f}   {d:9.2e}")
        lines.append(f"largest relative difference: modes {self.max_relative_difference:.2e}, "
                     f"A {self.A_relative_difference:.2e}")  # fmt: skip
        if self.controller is not None:
            lines += ["", f"closed loop with {self.controller} (analytic model): without delay, "
                      f"and with a constant {1e3 * (self.delay_s or 0.0):g} ms delay "
                      f"([{self.pade_order}/{self.pade_order}] Padé)",
                      f"{'mode':<26} {'f_n':>12} {'f_d':>8} {'ζ':>7}   {'delayed f_n':>11} "
                      f"{'f_d':>8} {'ζ':>7}"]  # fmt: skip
            delayed = {m.name: m for m in self.closed_loop_delay}
            shown = set()
            for m in self.closed_loop:
                d = delayed.get(m.name)
                shown.add(m.name)
                right = ("" if d is None else f"{d.natural_frequency_hz:8.4f} Hz "
                         f"{d.damped_frequency_hz:8.4f} {d.damping_ratio:7.4f}")  # fmt: skip
                lines.append(f"{m.name:<26} {m.natural_frequency_hz:9.4f} Hz "
                             f"{m.damped_frequency_hz:8.4f} {m.damping_ratio:7.4f}   {right}")
            for d in self.closed_loop_delay:
                if d.name not in shown:
                    lines.append(f"{d.name:<26} {'':>12} {'':>8} {'':>7}   "
                                 f"{d.natural_frequency_hz:8.4f} Hz {d.damped_frequency_hz:8.4f} "
                                 f"{d.damping_ratio:7.4f}")  # fmt: skip
        return "\n".join(lines)


def modal_analysis(vehicle: Vehicle, feedback: DynamicStateFeedback | None = None,
                   controller: str | None = None, delay_s: float = DEFAULT_DELAY_S,
                   pade_order: int = CLOSED_LOOP_PADE_ORDER) -> ModalAnalysis:  # fmt: skip
    """The modes of ``vehicle`` from both sources and, with ``feedback`` (the linear form
    of the controller named ``controller``), of its closed loop without and with a
    constant delay ``delay_s`` (s; 0: no delayed rows)."""
    lin = linearise(vehicle)
    model = linear_vehicle(vehicle.params)
    A_mj, _ = lin.in_analytic_state()
    comparison = compare_modes(analytic_modes(vehicle.params), mujoco_modes(lin))
    result = ModalAnalysis(str(vehicle.path), comparison, relative_difference(model.A, A_mj))
    if feedback is None:
        return result
    delayed = (closed_loop_modes(vehicle.params, feedback, delay_s, pade_order)
               if delay_s > 0 else ())  # fmt: skip
    return dataclasses.replace(
        result, controller=controller, closed_loop=closed_loop_modes(vehicle.params, feedback),
        closed_loop_delay=delayed, delay_s=delay_s, pade_order=pade_order,
    )  # fmt: skip
