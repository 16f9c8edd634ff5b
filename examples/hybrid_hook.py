"""A controller of your own on the quarter car: a hybrid skyhook / groundhook law.

    u_i = -(a c_sky ż_s,i + (1 - a) c_gnd ż_u,i)     (Ahmadian & Pare's hybrid damping)

Run it from Python (below) or from the command line, with the file and class name:

    qcar-mj run paper-1 --controller examples/hybrid_hook.py:HybridHook

Gains and blend are our choice for the example, not tuned.
"""

import numpy as np

import qcar_mj as qm


class HybridHook:
    """The `qcar_mj.Controller` protocol: name, internal_names, reset, __call__,
    internals, describe."""

    name = "hybrid-hook"
    internal_names = ("sky_part",)
    internal_units = ("N",)

    def __init__(self, c_sky_N_s_per_m=2500.0, c_gnd_N_s_per_m=1500.0, blend=0.7):
        self.c_sky, self.c_gnd, self.blend = c_sky_N_s_per_m, c_gnd_N_s_per_m, blend
        self._sky = np.zeros(1)

    def reset(self):
        self._sky = np.zeros(1)

    def __call__(self, m: qm.Measurement, history) -> np.ndarray:  # one force per corner (N)
        self._sky = -self.blend * self.c_sky * m.zs_dot
        return self._sky - (1.0 - self.blend) * self.c_gnd * m.zu_dot

    def internals(self):
        return self._sky[None, :]

    def describe(self):
        return {"name": self.name, "c_sky": self.c_sky, "c_gnd": self.c_gnd, "blend": self.blend}


if __name__ == "__main__":
    for controller in (HybridHook(), "skyhook", "passive"):
        result = qm.run("paper-1", controller)
        m = result.metrics
        print(f"{result.controller:12} {result.verdict.word:15} RMS z̈_s {m.rms_sprung_acc:.3f} "
              f"m/s², peak travel {m.max_suspension_travel * 1e3:.1f} mm")
