"""A full car on an ISO 8608 class C road at 20 m/s, three controllers, their ride metrics.

The two tracks are independent roads of the class (seeds 1 and 2); seeds, class, speed
and the 3 s window are our choice for the example.
"""

import qcar_mj as qm

left, right = (qm.IsoRoad("C", speed_m_per_s=20.0, seed=s, fade_in_s=0.5) for s in (1, 2))
scenario = qm.make_scenario("full-car-iso-c", vehicle="full_car", road=qm.Tracks(left, right),
                            settings=qm.SimSettings(duration_s=3.0))
for controller in ("passive", "skyhook", "lqr"):
    result = qm.run(scenario, controller)
    m = result.metrics
    travel = max(m[f"max_suspension_travel_{c}"] for c in ("fl", "fr", "rl", "rr"))
    print(f"{controller:8} {result.verdict.word:15} ISO 2631 a_v {m.rms_weighted_acc:.3f} m/s²  "
          f"pitch {m.rms_pitch_acc:.3f} rad/s²  roll {m.rms_roll_acc:.3f} rad/s²  "
          f"worst travel {travel:.3f} m")
frame = result.to_pandas()  # one row per control instant, per-corner columns suffixed _fl ...
print(frame[["heave", "pitch", "roll", "zs_fl", "u_fl"]].describe().loc[["mean", "std"]])
