"""A vehicle built from Python: a stiffer, heavier quarter car, its MJCF model, one run.

The numbers are our choice for the example (a light van's corner), not from a source.
"""

import tempfile
from pathlib import Path

import qcar_mj as qm

van = qm.parse_description({
    "name": "van_corner",
    "chassis": {"dofs": ["heave"], "m_s": 850.0, "i_pitch": 1.0, "i_roll": 1.0, "i_yaw": 1.0},
    "corners": {"fl": {"x_m": 0.0, "y_m": 0.0, "m_u": 75.0, "k_s1": 40_000.0, "k_n1": 2000.0,
                       "b_e": 3500.0, "b_c": 2800.0, "k_f": 250_000.0, "b_f": 500.0}},
})
with tempfile.TemporaryDirectory() as folder:
    model = qm.build_model(van, Path(folder) / "van.xml")
    print(qm.load_vehicle(model).params.quarter_car(0))
    scenario = qm.make_scenario("van-bump", vehicle=model, road=qm.BumpRoad(),
                                delay=qm.ConstantDelay(0.01))
    for controller in ("passive", "smc"):
        result = qm.run(scenario, controller)
        print(f"{controller:8} {result.verdict}: ISE suspension "
              f"{result.metrics.ise_suspension:.3g} {result.metrics_units['ise_suspension']}")
