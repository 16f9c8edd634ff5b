"""Scenario files (TOML) and the bundled paper scenarios.

A scenario says what to run: the plant, the road, the actuator delay, the controller
and the simulation settings, for a vehicle with any number of corners. Bundled scenarios
(``qcar_mj/data/scenarios/*.toml``): ``paper-1``, ``paper-2``, ``paper-3`` (the paper's
section 4) and a ``-uncertain`` variant of each (plant m_s = 700 kg, controllers nominal
600 kg); ``half-bump``, ``full-bump``, ``full-one-sided-bump``, ``full-iso-c`` on the half
and full cars; ``quarter-free-decay``, ``full-free-decay-heave``,
``full-free-decay-roll``: passive free decays from an ``[initial]`` displacement on a flat
road (`qcar_mj.analysis.free_decay`). Tables and keys::

    name = "paper-2"                 # optional; default the file's stem
    description = "..."              # optional

    [vehicle]                        # the plant
    model = "quarter_car"            # quarter_car, half_car, full_car or an MJCF path
    m_s = 700.0                      # parameter overrides (qcar_mj.vehicle.params): m_s,
                                     # i_pitch, i_roll, i_yaw, k_arb_<axle>; m_u k_s1 k_n1
                                     # b_e b_c k_f b_f for every corner, or k_s1_fl = ...
    tyre = "linear"                  # or "unilateral": the wheel can leave the road
                                     # (qcar_mj.vehicle.params, VehicleParams.tyre)
    [vehicle.fl]                     # ... or per corner in a table: k_s1 = 20000.0
    [vehicle.disturbance]            # optional F_l on the sprung mass
    type = "none" | "sinusoidal" (amplitude_N, frequency_hz, phase_rad)
         | "coulomb" (force_N, smoothing_velocity_m_per_s)

    [road]                           # qcar_mj.inputs.road_config: flat, bump, sine, step,
                                     # csv, iso8608 on both tracks, or [road.left] and
                                     # [road.right]; speed_m_per_s for time-domain roads
    [delay]                          # qcar_mj.inputs.delay: none, constant, sinusoidal,
                                     # steps for every corner, or [delay.fl], ... per corner

    [controller]
    name = "smc"                     # default controller: smc, hinf, lqr, skyhook, passive
    delay_estimate = "true"          # "true" (the plant's h(t)), "none", or a [delay]-style
                                     # table (shared or per corner)
    nominal = { m_s = 600.0 }        # the controllers' nominal model: overrides of the
                                     # MODEL FILE's values (not of the plant's), as [vehicle]
    [controller.options.smc]         # options per controller (see qcar_mj.controllers)
    boundary_layer = 0.0

    [sim]
    duration_s = 5.0                 # s, a whole number of control periods
    control_rate_hz = 1000.0         # Hz
    timestep_s = 0.001               # s, longest physics step
    integrator = "rk4"               # rk4, euler, implicit, implicitfast
    split_at_jumps = true            # split steps at force/road/delay discontinuities
    force_limit_N = 5000.0           # optional actuator force limit, N
    max_displacement_m = 10.0        # divergence bounds
    max_velocity_m_per_s = 1000.0
    metrics_window_s = [0.0, 5.0]    # optional; default the whole run

    [initial]                        # optional: deviations from the static equilibrium
    heave_m = 0.05                   # at t = 0 (`qcar_mj.sim.settings.InitialState`):
    pitch_rad = 0.0                  # <dof>_<unit> (heave_m, pitch_rad, roll_rad: those
    roll_dot_rad_per_s = 0.0         # the vehicle has), <dof>_dot_<unit>_per_s; wheels
    zu_m = 0.0                       # zu_m, zu_dot_m_per_s (every wheel) or zu_fl_m,
    zu_dot_fl_m_per_s = 0.0          # zu_dot_fl_m_per_s, or [initial.fl] zu_m = ...

Every unknown table or key, and every bad value, is an `InputError` naming it; so is a
number outside its physical range (`qcar_mj.physical_ranges`, our choice), and a delay or
a delay estimate whose largest value is not shorter than the run (``[sim] duration_s``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from qcar_mj.checks import check_keys, finite, subtable, text
from qcar_mj.controllers.registry import (
    CONTROLLER_NAMES,
    FILE_SEPARATOR,
    OPTIONS,
    is_file_reference,
    make_controller,
)
from qcar_mj.errors import InputError
from qcar_mj.inputs.delay import (
    ConstantDelay,
    DelayProfile,
    NoDelay,
    SinusoidalDelay,
    StepDelay,
    delay_from_config,
)
from qcar_mj.inputs.road_config import tracks_from_config
from qcar_mj.inputs.roads import FlatRoad, Road
from qcar_mj.inputs.tracks import CornerRoads, Tracks, corner_roads
from qcar_mj.scenario_file import bundled_dir, bundled_scenarios, check_tables, read_scenario_file
from qcar_mj.sim.settings import InitialState, SimSettings
from qcar_mj.vehicle.disturbance import Disturbance, NoDisturbance, disturbance_from_config
from qcar_mj.vehicle.model import Vehicle, load_vehicle, resolve_model_path
from qcar_mj.vehicle.params import VehicleParams, parse_overrides

__all__ = [
    "PAPER_SCENARIOS",
    "Scenario",
    "bundled_dir",
    "bundled_scenarios",
    "load_scenario",
    "make_scenario",
    "parse_scenario",
]

PAPER_SCENARIOS = ("paper-1", "paper-2", "paper-3")
_SIM_KEYS = {f.name for f in dataclasses.fields(SimSettings)} | {"metrics_window_s"}


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A parsed scenario file (SI units throughout).

    ``delays`` and ``delay_estimates`` have one profile per corner of the model (the same
    object on every corner when the file gives one ``[delay]`` for all);
    ``initial_state`` is the ``[initial]`` table (at rest by default).
    """

    name: str
    description: str
    model: str
    plant_overrides: Mapping[str, Any]
    disturbance: Disturbance
    tracks: Tracks
    delays: tuple[DelayProfile, ...]
    controller: str
    delay_estimates: tuple[DelayProfile, ...]
    nominal_overrides: Mapping[str, Any]
    controller_options: Mapping[str, Mapping[str, Any]]
    settings: SimSettings
    metrics_window_s: tuple[float, float] | None
    source_text: str
    source_path: str
    model_params: VehicleParams
    initial_state: InitialState = dataclasses.field(default_factory=InitialState)

    @property
    def delay(self) -> DelayProfile:
        """The first corner's delay (every corner's when the file gives one)."""
        return self.delays[0]

    @property
    def delay_estimate(self) -> DelayProfile:
        """The first corner's delay estimate."""
        return self.delay_estimates[0]

    @property
    def road(self) -> Road:
        """The (left) track's profile: the road of a vehicle on its centre line."""
        return self.tracks.left

    def corner_roads(self) -> CornerRoads:
        """The road under each corner of the model."""
        return corner_roads(self.tracks, self.model_params.corners)

    def plant(self) -> Vehicle:
        """Compile the plant: the model file with the scenario's overrides."""
        return load_vehicle(self.model, self.plant_overrides)

    def nominal_params(self) -> VehicleParams:
        """The controllers' nominal model: the model file's values with ``nominal``."""
        return self.model_params.replace(**self.nominal_overrides)

    def options_for(self, controller: str) -> dict[str, Any]:
        """The ``[controller.options.<name>]`` table of one controller (may be empty)."""
        return dict(self.controller_options.get(controller, {}))


def make_scenario(
    name: str = "scenario",
    *,
    vehicle: str | Path = "quarter_car",
    overrides: Mapping[str, Any] | None = None,
    road: Road | Tracks | None = None,
    delay: DelayProfile | Sequence[DelayProfile] | None = None,
    controller: str = "smc",
    delay_estimate: DelayProfile | Sequence[DelayProfile] | str = "true",
    nominal: Mapping[str, Any] | None = None,
    controller_options: Mapping[str, Mapping[str, Any]] | None = None,
    disturbance: Disturbance | None = None,
    settings: SimSettings | None = None,
    metrics_window_s: tuple[float, float] | None = None,
    description: str = "",
    initial: InitialState | Mapping[str, Any] | None = None,
) -> Scenario:
    """A scenario from Python objects: what a scenario file says, with the same checks.

    Parameters
    ----------
    name
        the scenario's name (it names the run in results and recordings).
    vehicle
        a bundled model name (``quarter_car``, ``half_car``, ``full_car``) or an
        MJCF path (a vehicle of your own: `qcar_mj.vehicle.builder.write_model`).
    overrides
        plant parameter overrides (the ``[vehicle]`` keys: ``m_s``, ``k_s1``,
        ``k_s1_fl``, ``tyre``, ...; `qcar_mj.vehicle.params`).
    road
        one profile for every track, or `Tracks` (flat by default).
    delay
        the actuator delay: one profile for every corner or one per corner (none
        by default).
    controller
        the scenario's controller: a registered name or ``FILE.py:Class``.
    delay_estimate
        the controllers' ĥ: ``"true"`` (the plant's), ``"none"``, or
        profiles.
    nominal
        the controllers' nominal model: overrides of the model file's values.
    controller_options
        options per controller name.
    disturbance
        F_l on the sprung mass (none by default).
    settings
        duration, rates, timestep, integrator, limits (`SimSettings`).
    metrics_window_s
        (start, end) of the metrics (s); the whole run by default.
    description
        one line saying what the scenario is.
    initial
        the state at t = 0 as deviations from the static equilibrium: an
        `InitialState`, or the keys of a scenario file's ``[initial]`` table
        (``{"heave_m": 0.05}``, `InitialState.from_table`); at rest by default.

    Returns
    -------
    Scenario
        The scenario, checked as `parse_scenario` checks a file.

    Raises
    ------
    InputError
        a bad value, naming it (as for a scenario file).
    """
    model = str(vehicle)
    resolve_model_path(model)
    model_params = load_vehicle(model).params
    plant_overrides = dict(overrides or {})
    model_params.replace(**plant_overrides)  # names a bad key here
    corners = model_params.corner_names
    tracks = road if isinstance(road, Tracks) else Tracks(road if road is not None else FlatRoad())
    corner_roads(tracks, model_params.corners)
    delays = _profiles("delay", delay, len(corners))
    if isinstance(delay_estimate, str):
        if delay_estimate not in ("true", "none"):
            raise InputError(f'delay_estimate must be "true", "none" or profiles, got '
                             f"{delay_estimate!r}")  # fmt: skip
        estimates = delays if delay_estimate == "true" else (NoDelay(),) * len(corners)
    else:
        estimates = _profiles("delay_estimate", delay_estimate, len(corners))
    nominal_overrides = dict(nominal or {})
    nominal_params = model_params.replace(**nominal_overrides)
    options = {k: dict(v) for k, v in (controller_options or {}).items()}
    settings = settings or SimSettings()
    settings.check_steps(settings.timestep_s or float(load_vehicle(model).model.opt.timestep))
    _check_delays_within_run("delay", delays, corners, settings.duration_s)
    _check_delays_within_run("delay_estimate", estimates, corners, settings.duration_s)
    if metrics_window_s is not None:
        metrics_window_s = _metrics_window(list(metrics_window_s), settings.duration_s)
    for key in {controller, *options}:
        make_controller(key, nominal_params, estimates, options.get(key, {}))
    initial_state = _initial(initial, model_params)
    return Scenario(
        name=name, description=description, model=model, plant_overrides=plant_overrides,
        disturbance=disturbance if disturbance is not None else NoDisturbance(),
        tracks=tracks, delays=delays, controller=controller, delay_estimates=estimates,
        nominal_overrides=nominal_overrides, controller_options=options, settings=settings,
        metrics_window_s=metrics_window_s, source_text="", source_path="",
        model_params=model_params, initial_state=initial_state,
    )  # fmt: skip


def _initial(initial: InitialState | Mapping[str, Any] | None,
             params: VehicleParams) -> InitialState:  # fmt: skip
    """An initial state checked against the vehicle (its count of dofs and corners)."""
    if initial is None:
        return InitialState()
    if isinstance(initial, Mapping):
        return InitialState.from_table(initial, params.dofs, params.corner_names, "initial")
    if not isinstance(initial, InitialState):
        raise InputError(f"initial must be an InitialState or a mapping of [initial] keys, "
                         f"got {type(initial).__name__}")  # fmt: skip
    initial.arrays(len(params.dofs), params.n_corners)  # names a wrong count or NaN
    return initial


def _profiles(what: str, value: DelayProfile | Sequence[DelayProfile] | None,
              n_corners: int) -> tuple[DelayProfile, ...]:  # fmt: skip
    if value is None:
        return (NoDelay(),) * n_corners
    if isinstance(value, DelayProfile):
        return (value,) * n_corners
    profiles = tuple(value)
    if len(profiles) != n_corners or not all(isinstance(p, DelayProfile) for p in profiles):
        raise InputError(f"{what}: one DelayProfile or {n_corners} (one per corner)")
    return profiles


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A bundled scenario by name (``"paper-1"``) or a TOML file by path.

    Raises
    ------
    InputError
        an unknown name, a file that cannot be read as UTF-8 TOML
        (`qcar_mj.inputs.files`), or any bad table, key or value (named).
    """
    path, table, text = read_scenario_file(name_or_path)
    try:
        return parse_scenario(table, base_dir=path.parent, default_name=path.stem,
                              source_text=text, source_path=str(path))  # fmt: skip
    except InputError as exc:
        raise InputError(f"{path.name}: {exc}") from None


def parse_scenario(
    table: Mapping[str, Any],
    *,
    base_dir: Path | None = None,
    default_name: str = "scenario",
    source_text: str = "",
    source_path: str = "",
) -> Scenario:
    """Build a `Scenario` from a parsed TOML mapping (see the module docstring).

    Everything is checked here, before any run: types strictly (a boolean is not a
    number, a string is not a boolean), every key of every table, the options of every
    controller given options (also those not run), the run's size against the
    ``[sim]`` limits at the model's timestep, and the metrics window against the run.
    """
    check_tables(table)  # the checks that need no model (`qcar_mj.scenario_file`)
    name = text("scenario", "name", table.get("name", default_name), non_empty=True)
    description = text("scenario", "description", table.get("description", ""))
    base_dir = base_dir or Path.cwd()
    vehicle = dict(subtable(table, "vehicle"))
    model = text("[vehicle]", "model", vehicle.pop("model", "quarter_car"), non_empty=True)
    if model.endswith(".xml") and not Path(model).is_absolute():
        model = str(base_dir / model)
    disturbance_table = vehicle.pop("disturbance", None)
    if disturbance_table is not None and not isinstance(disturbance_table, Mapping):
        raise InputError("[vehicle] disturbance must be a table like [vehicle.disturbance]")
    disturbance = disturbance_from_config(disturbance_table)
    model_vehicle = load_vehicle(resolve_model_path(model))  # the file's own values
    model_params = model_vehicle.params
    plant_overrides = parse_overrides(vehicle, "[vehicle]")
    model_params.replace(**plant_overrides)  # names the bad key early
    corners = model_params.corner_names

    tracks = tracks_from_config(subtable(table, "road") or {"type": "flat"}, base_dir=base_dir)
    corner_roads(tracks, model_params.corners)  # a trailing axle without a speed fails here
    delays = _delays("[delay]", subtable(table, "delay"), corners)

    controller = dict(subtable(table, "controller"))  # its keys and name: check_tables
    controller_name = controller.get("name", "smc")
    if is_file_reference(controller_name):
        controller_name = _resolved_reference("[controller] name", controller_name, base_dir)
    estimate = controller.get("delay_estimate", "true")
    if isinstance(estimate, str) and estimate == "true":
        delay_estimates = delays
    elif isinstance(estimate, str) and estimate == "none":
        delay_estimates = (NoDelay(),) * len(corners)
    elif isinstance(estimate, Mapping):
        delay_estimates = _delays("[controller] delay_estimate", estimate, corners)
    else:
        raise InputError(
            f'[controller] delay_estimate must be "true", "none" or a table, got {estimate!r}'
        )
    nominal = controller.get("nominal", {})
    if not isinstance(nominal, Mapping):
        raise InputError("[controller] nominal must be a table of parameter overrides")
    nominal = parse_overrides(nominal, "[controller] nominal")
    nominal_params = model_params.replace(**nominal)
    options = controller.get("options", {})
    if not isinstance(options, Mapping):
        raise InputError("[controller] options must be a table of [controller.options.<name>]")
    resolved = {}
    for key, value in options.items():
        if is_file_reference(key):
            resolved[_resolved_reference(f"[controller.options] {key!r}", key, base_dir)] = value
        elif key not in OPTIONS:
            raise InputError(
                f"[controller.options] unknown controller '{key}' "
                f"(allowed: {', '.join(CONTROLLER_NAMES)}, or a class of your own as "
                "FILE.py:ClassName)"
            )
        else:
            resolved[key] = value
        if not isinstance(value, Mapping):
            raise InputError(f"[controller.options.{key}] must be a table of options")
    options = resolved
    if "delay_estimate_s" in options.get("smc", {}) and "delay_estimate" in controller:
        raise InputError(
            "[controller] delay_estimate and [controller.options.smc] delay_estimate_s both "
            "give the SMC's delay estimate: keep one"
        )
    for key, value in options.items():  # every controller given options, run or not
        try:
            make_controller(key, nominal_params, delay_estimates, value)
        except InputError as exc:
            raise InputError(f"[controller.options.{key}] {exc}") from None

    sim = dict(subtable(table, "sim"))
    check_keys("[sim]", sim, _SIM_KEYS)
    window = sim.pop("metrics_window_s", None)
    settings = SimSettings(**sim)
    settings.check_steps(settings.timestep_s or float(model_vehicle.model.opt.timestep))
    _check_delays_within_run("[delay]", delays, corners, settings.duration_s)
    if delay_estimates is not delays:
        _check_delays_within_run("[controller] delay_estimate", delay_estimates, corners,
                                 settings.duration_s)  # fmt: skip
    if "delay_estimate_s" in options.get("smc", {}):
        _check_delays_within_run("[controller.options.smc]", (ConstantDelay(
            options["smc"]["delay_estimate_s"]),), ("",), settings.duration_s,
            "delay_estimate_s")  # fmt: skip
    if window is not None:
        window = _metrics_window(window, settings.duration_s)
    initial = InitialState.from_table(subtable(table, "initial"), model_params.dofs, corners)
    return Scenario(
        name=name,
        description=description,
        model=model,
        plant_overrides=plant_overrides,
        disturbance=disturbance if disturbance is not None else NoDisturbance(),
        tracks=tracks,
        delays=delays,
        controller=controller_name,
        delay_estimates=delay_estimates,
        nominal_overrides=nominal,
        controller_options={k: dict(v) for k, v in options.items()},
        settings=settings,
        metrics_window_s=window,
        source_text=source_text,
        source_path=source_path,
        model_params=model_params,
        initial_state=initial,
    )


#: The names of the plant's delay tables (the others are the controllers' estimates).
_PLANT_DELAY = ("[delay]", "delay")


def _check_delays_within_run(where: str, profiles: Sequence[DelayProfile],
                             corners: Sequence[str], duration_s: float,
                             key: str | None = None) -> None:  # fmt: skip
    """Every profile's largest delay shorter than the run: an actuator (or an estimate)
    that only reaches commands from before the start never acts (the physical range of a
    delay, `qcar_mj.physical_ranges`, bounds it further by 10 s).

    Raises
    ------
    InputError
        naming the table (with its corner when the corners differ), the key and the run's
        ``[sim] duration_s``.
    """
    shared = all(p is profiles[0] for p in profiles)
    for corner, profile in zip(corners, profiles, strict=True):
        if profile.max_delay_s < duration_s:
            continue
        table = where
        if not shared and corner:  # "[delay.fl]", "[controller] delay_estimate.fl"
            table = f"{where[:-1]}.{corner}]" if where.endswith("]") else f"{where}.{corner}"
        raise InputError(
            f"{table} {key or _largest_delay_key(profile)} = {profile.max_delay_s:g} s is not "
            f"shorter than the run ([sim] duration_s = {duration_s:g} s): "
            + ("the actuator would never apply a command of the run" if where in _PLANT_DELAY
               else "the controller's estimate would reach only commands from before the start")
            + " (allowed: a delay below the run's duration)"
        )


def _largest_delay_key(profile: DelayProfile) -> str:
    """The key of a profile's table that sets its largest delay."""
    if isinstance(profile, ConstantDelay):
        return "delay_s"
    if isinstance(profile, SinusoidalDelay):
        return "mean_s + |amplitude_s|"
    if isinstance(profile, StepDelay):
        return f"delays_s[{profile.delays_s.index(profile.max_delay_s)}]"
    return "max_delay_s"


def _resolved_reference(where: str, reference: str, base_dir: Path | None) -> str:
    """A ``FILE.py:ClassName`` controller with its file taken from the scenario's folder
    (absolute, so the scenario runs from anywhere)."""
    file_name, _, class_name = reference.rpartition(FILE_SEPARATOR)
    path = Path(file_name)
    if not path.is_absolute():
        path = (base_dir or Path.cwd()) / path
    if not path.is_file():
        raise InputError(f"{where}: controller file not found: {path}")
    return f"{path.resolve()}{FILE_SEPARATOR}{class_name}"


def _metrics_window(window: Any, duration_s: float) -> tuple[float, float]:
    """[start, end] (s) with 0 <= start < end <= duration_s."""
    where = "[sim] metrics_window_s"
    if not isinstance(window, list) or len(window) != 2:
        raise InputError(f"{where} must be [start_s, end_s], got {window!r}")
    start, end = (finite("[sim]", f"metrics_window_s[{i}]", v) for i, v in enumerate(window))
    if not 0.0 <= start < end <= duration_s * (1 + 1e-12):
        raise InputError(
            f"{where} = [{start:g}, {end:g}] must lie within the run, 0 <= start < end <= "
            f"duration_s = {duration_s:g}"
        )
    return start, end


def _delays(
    where: str, table: Mapping[str, Any], corners: tuple[str, ...]
) -> tuple[DelayProfile, ...]:
    """One profile for every corner (a table with ``type``) or one table per corner."""
    if not table:
        return (NoDelay(),) * len(corners)
    if "type" in table:
        try:
            shared = delay_from_config(table)
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None
        return (shared,) * len(corners)
    unknown = [key for key in table if key not in corners]
    if unknown:
        raise InputError(
            f"{where}: '{unknown[0]}' is neither 'type' nor a corner "
            f"(corners: {', '.join(corners)})"
        )
    missing = [c for c in corners if c not in table]
    if missing:
        raise InputError(f"{where}: per-corner delays need every corner; missing '{missing[0]}'")
    out = []
    for corner in corners:
        if not isinstance(table[corner], Mapping):
            raise InputError(f"{where}.{corner} must be a table")
        try:
            out.append(delay_from_config(table[corner]))
        except InputError as exc:
            raise InputError(f"{where}.{corner}: {exc}") from None
    return tuple(out)

