"""Build a controller by name: `make_controller(name, nominal, delay_estimate, options)`.

Names and their options (a ``[controller]`` table of a scenario file, without ``name``):

``passive``
    no options. u = 0.
``smc`` (`qcar_mj.controllers.smc.SlidingModeController`, the paper's law)
    ``k1``, ``k2``, ``k3``, ``k4`` (the paper's 1; m/s, m/s^2, m/s, m/s^2),
    ``boundary_layer`` (a number or four numbers; off by default),
    ``delay_estimate_s`` (a constant estimate ĥ instead of ``delay_estimate``),
    ``z4_zu_sign`` (+1 as eq. (5) prints it, or -1 as eq. (7) uses it).
``hinf`` (`qcar_mj.controllers.hinf.HInfinityController`)
    ``gain`` (use this K instead of designing one: four numbers on
    [z_s - z_u, z_u - z_r, ż_s, ż_u] for a quarter car; for C corners and D chassis dofs
    C rows of 2 (D + C) numbers, on the state of `qcar_mj.controllers.linear_model`),
    ``suboptimality`` (design γ / γ_opt, default 1.05), and the limits below.
``hinf-delay`` (`qcar_mj.controllers.hinf_delay.DelayAwareHInfinityController`)
    the H∞ design of ``hinf`` on the plant with a Padé model of an input delay h_max:
    ``h_max_s`` (s, >= 0; default the largest declared bound ``max_delay_s`` of
    ``delay_estimate``, i.e. the scenario's peak delay with ``delay_estimate = "true"``;
    0 gives the delay-free ``hinf`` design), ``pade_order`` (an integer 1-6, default 2),
    ``suboptimality`` (default 1.05, as ``hinf``), and the limits below.
``lqr`` (`qcar_mj.controllers.lqr.LQRController`)
    the limits below.
``skyhook`` (`qcar_mj.controllers.skyhook.SkyhookController`)
    ``c_sky_N_s_per_m`` (instead of the derived one), ``damping_ratio`` (default 1/√2),
    ``c_ground_N_s_per_m`` (default 0).

Limits for ``hinf``, ``hinf-delay`` and ``lqr`` (`qcar_mj.controllers.linear_model.DesignLimits`):
``acceleration_limit_m_per_s2``, ``travel_limit_m``, ``tyre_deflection_limit_m``,
``force_ref_N``.

``hinf`` and ``lqr`` design one multivariable gain K (C x n) for any vehicle, on the
linearised model of `qcar_mj.controllers.linear_model`, and apply u = K x with
x = [J⁺ (zs - zu), zu - zr, q_dot, zu_dot] built from the `Measurement` (J the lever
arms, J⁺ their least-squares inverse; for a quarter car x = [z_s - z_u, z_u - z_r, ż_s,
ż_u]).

Only ``smc`` and ``hinf-delay`` use ``delay_estimate``; the other linear baselines and
skyhook are designed without delay (their delay margins are reported by their designs).
An unknown name, an unknown option or a bad value raises `qcar_mj.errors.InputError` naming it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from qcar_mj.controllers.base import Controller
from qcar_mj.controllers.hinf import GAMMA_SUBOPTIMALITY, HInfinityController
from qcar_mj.controllers.hinf_delay import (
    MAX_PADE_ORDER,
    PADE_ORDER,
    DelayAwareHInfinityController,
    peak_delay_s,
)
from qcar_mj.controllers.linear_model import DesignLimits
from qcar_mj.controllers.lqr import LQRController
from qcar_mj.controllers.open_loop import PassiveController
from qcar_mj.controllers.skyhook import SKYHOOK_DAMPING_RATIO, SkyhookController
from qcar_mj.controllers.smc import PAPER_GAINS, SlidingModeController
from qcar_mj.errors import InputError
from qcar_mj.inputs.delay import ConstantDelay, DelayProfile
from qcar_mj.vehicle.params import QuarterCarParams, VehicleParams, as_vehicle

_LIMIT_OPTIONS = {
    "acceleration_limit_m_per_s2": "acceleration_m_per_s2",
    "travel_limit_m": "travel_m",
    "tyre_deflection_limit_m": "tyre_deflection_m",
    "force_ref_N": "force_N",
}

#: Allowed options by controller name.
OPTIONS: dict[str, tuple[str, ...]] = {
    "passive": (),
    "smc": ("k1", "k2", "k3", "k4", "boundary_layer", "delay_estimate_s", "z4_zu_sign"),
    "hinf": ("gain", "suboptimality", *_LIMIT_OPTIONS),
    "hinf-delay": ("h_max_s", "pade_order", "suboptimality", *_LIMIT_OPTIONS),
    "lqr": tuple(_LIMIT_OPTIONS),
    "skyhook": ("c_sky_N_s_per_m", "damping_ratio", "c_ground_N_s_per_m"),
}
CONTROLLER_NAMES = tuple(OPTIONS)


def _number(name: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(
            f"controller '{name}': option '{key}' must be a finite number, got {value!r}"
        )
    return float(value)


def _numbers(name: str, key: str, value: Any, count: int | None = None) -> list[float]:
    if isinstance(value, str | bytes | Mapping) or not hasattr(value, "__iter__"):
        raise InputError(
            f"controller '{name}': option '{key}' must be a list of numbers, got {value!r}"
        )
    out = [_number(name, f"{key}[{i}]", v) for i, v in enumerate(value)]
    if count is not None and len(out) != count:
        raise InputError(
            f"controller '{name}': option '{key}' needs {count} numbers, got {len(out)}"
        )
    return out


def _limits(name: str, options: Mapping[str, Any]) -> DesignLimits | None:
    given = {}
    for key, field in _LIMIT_OPTIONS.items():
        if key in options:
            value = _number(name, key, options[key])
            if value <= 0.0:
                raise InputError(f"controller '{name}': option '{key}' must be > 0, got {value}")
            given[field] = value
    if not given:
        return None
    try:
        return DesignLimits(**given)
    except ValueError as exc:
        raise InputError(f"controller '{name}': {exc}") from None


def _gain(nominal: VehicleParams, value: Any) -> list[float] | list[list[float]]:
    """The ``gain`` option: n numbers for a quarter car, one row of n per corner else."""
    n = 2 * (len(nominal.dofs) + nominal.n_corners)
    if nominal.n_corners == 1:
        return _numbers("hinf", "gain", value, n)
    rows = _numbers_rows("hinf", "gain", value, nominal.n_corners)
    return [_numbers("hinf", f"gain[{i}]", row, n) for i, row in enumerate(rows)]


def _numbers_rows(name: str, key: str, value: Any, count: int) -> list[Any]:
    if isinstance(value, str | bytes | Mapping) or not hasattr(value, "__iter__"):
        raise InputError(
            f"controller '{name}': option '{key}' must be a list of {count} lists of numbers, "
            f"got {value!r}"
        )
    rows = list(value)
    if len(rows) != count:
        raise InputError(
            f"controller '{name}': option '{key}' needs {count} rows (one per corner), "
            f"got {len(rows)}"
        )
    return rows


def make_controller(
    name: str,
    nominal: VehicleParams | QuarterCarParams,
    delay_estimate: DelayProfile | Sequence[DelayProfile],
    options: Mapping[str, Any] | None = None,
) -> Controller:
    """A controller by ``name`` from the nominal parameters (module docstring).

    Args:
        name: ``"smc"``, ``"hinf"``, ``"hinf-delay"``, ``"lqr"``, ``"skyhook"`` or
            ``"passive"``.
        nominal: the controller's nominal vehicle (not necessarily the plant's); a
            `QuarterCarParams` is the one-corner vehicle.
        delay_estimate: the controller's delay estimate ĥ, one for every corner or one
            per corner (used by ``smc``; its peak is ``hinf-delay``'s default h_max).
        options: per-controller options (module docstring).

    Raises:
        InputError: unknown name, unknown option, bad value.
    """
    nominal = as_vehicle(nominal)
    options = dict(options or {})
    if name not in OPTIONS:
        raise InputError(f"unknown controller '{name}' (allowed: {', '.join(CONTROLLER_NAMES)})")
    allowed = OPTIONS[name]
    for key in options:
        if key not in allowed:
            raise InputError(
                f"controller '{name}': unknown option '{key}' "
                f"(allowed: {', '.join(allowed) or 'none'})"
            )
    try:
        if name == "passive":
            return PassiveController()
        if name == "smc":
            return _make_smc(nominal, delay_estimate, options)
        if name == "hinf":
            if "gain" in options:
                if len(options) > 1:
                    others = sorted(set(options) - {"gain"})
                    raise InputError(
                        f"controller 'hinf': option '{others[0]}' has no effect with 'gain'"
                    )
                return HInfinityController.from_gain(_gain(nominal, options["gain"]), nominal)
            return HInfinityController(
                nominal,
                _limits(name, options),
                _number(name, "suboptimality", options.get("suboptimality", GAMMA_SUBOPTIMALITY)),
            )
        if name == "hinf-delay":
            return _make_hinf_delay(nominal, delay_estimate, options)
        if name == "lqr":
            return LQRController(nominal, _limits(name, options))
        # skyhook
        ground = _number(name, "c_ground_N_s_per_m", options.get("c_ground_N_s_per_m", 0.0))
        if "c_sky_N_s_per_m" in options:
            if "damping_ratio" in options:
                raise InputError(
                    "controller 'skyhook': give 'c_sky_N_s_per_m' or 'damping_ratio', not both"
                )
            c_sky = _number(name, "c_sky_N_s_per_m", options["c_sky_N_s_per_m"])
            return SkyhookController(c_sky, ground)
        ratio = _number(name, "damping_ratio", options.get("damping_ratio", SKYHOOK_DAMPING_RATIO))
        if ratio < 0.0:
            raise InputError(
                f"controller 'skyhook': option 'damping_ratio' must be >= 0, got {ratio}"
            )
        return SkyhookController.from_params(nominal, ratio, ground)
    except InputError:
        raise
    except ValueError as exc:
        raise InputError(f"controller '{name}': {exc}") from None


def _make_smc(
    nominal: VehicleParams,
    delay_estimate: DelayProfile | Sequence[DelayProfile],
    options: Mapping[str, Any],
) -> SlidingModeController:
    name = "smc"
    gains = {
        key: _number(name, key, options.get(key, default))
        for key, default in zip(("k1", "k2", "k3", "k4"), PAPER_GAINS, strict=True)
    }
    layer: float | list[float] | None = None
    if "boundary_layer" in options:
        value = options["boundary_layer"]
        if isinstance(value, int | float) and not isinstance(value, bool):
            layer = _number(name, "boundary_layer", value)
        else:
            layer = _numbers(name, "boundary_layer", value, 4)
    if "delay_estimate_s" in options:
        estimate_s = _number(name, "delay_estimate_s", options["delay_estimate_s"])
        if estimate_s < 0.0:
            raise InputError(
                f"controller 'smc': option 'delay_estimate_s' must be >= 0 s, got {estimate_s}"
            )
        delay_estimate = ConstantDelay(estimate_s)
    sign = _number(name, "z4_zu_sign", options.get("z4_zu_sign", 1.0))
    return SlidingModeController(
        nominal, delay_estimate, boundary_layer=layer, z4_zu_sign=sign, **gains
    )


def _make_hinf_delay(
    nominal: VehicleParams,
    delay_estimate: DelayProfile | Sequence[DelayProfile],
    options: Mapping[str, Any],
) -> DelayAwareHInfinityController:
    name = "hinf-delay"
    if "h_max_s" in options:
        h_max = _number(name, "h_max_s", options["h_max_s"])
        if h_max < 0.0:
            raise InputError(f"controller '{name}': option 'h_max_s' must be >= 0 s, got {h_max}")
    else:
        h_max = peak_delay_s(delay_estimate)
    order = options.get("pade_order", PADE_ORDER)
    if (isinstance(order, bool) or not isinstance(order, int)
            or not 1 <= order <= MAX_PADE_ORDER):  # fmt: skip
        raise InputError(
            f"controller '{name}': option 'pade_order' must be an integer from 1 to "
            f"{MAX_PADE_ORDER}, got {order!r}"
        )
    ratio = _number(name, "suboptimality", options.get("suboptimality", GAMMA_SUBOPTIMALITY))
    if not ratio > 1.0:
        raise InputError(
            f"controller '{name}': option 'suboptimality' must be > 1, got {ratio}"
        )
    return DelayAwareHInfinityController(nominal, h_max, _limits(name, options), ratio, order)
