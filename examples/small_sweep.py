"""A small sweep into pandas: plant sprung mass x constant delay for two controllers, 2 s.

The grid (500-700 kg, 0 and 40 ms) is our choice for the example. The sweep's worker
processes import this file again: the work stays under ``if __name__ == "__main__"``.
"""

import tempfile

import qcar_mj as qm

SWEEP = {  # a sweep file's tables as a mapping (or a .toml path, or a bundled name)
    "sweep": {"name": "mass-delay-small", "base": "paper-1", "controllers": ["smc", "lqr"]},
    "set": {"sim.duration_s": 2.0, "delay.type": "constant"},
    "grid": [{"key": "vehicle.m_s", "values": [500.0, 600.0, 700.0]},
             {"key": "delay.delay_s", "values": [0.0, 0.04]}],
}

if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as folder:
        table = qm.sweep(SWEEP, folder, workers=1)
    print(table.attrs["sweep"]["runs"], "runs,", table.attrs["sweep"]["failed"], "failed")
    print(table.pivot_table(index=["controller", "vehicle.m_s"], columns="delay.delay_s",
                            values="itae_suspension"))
    print(table.groupby("controller")["verdict"].value_counts())
