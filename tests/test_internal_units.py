"""Every internal signal a bundled controller writes has a unit (the recording groups
the signals by unit and titled hinf-delay's Padé force "no unit given")."""

from __future__ import annotations

import pytest

from qcar_mj.controllers.catalog import CONTROLLER_NAMES
from qcar_mj.controllers.registry import make_controller
from qcar_mj.inputs.delay import ConstantDelay
from qcar_mj.vehicle.model import load_vehicle


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_every_internal_signal_has_a_unit(name):
    params = load_vehicle("quarter_car").params
    controller = make_controller(name, params, (ConstantDelay(0.015),))
    names = tuple(getattr(controller, "internal_names", ()))
    units = tuple(getattr(controller, "internal_units", ()))
    assert len(units) == len(names), (name, names, units)
    assert all(isinstance(u, str) and u for u in units)
