"""The paper's force laws and the delayed actuators as MuJoCo callbacks, for N corners.

`Plant.passive` is MuJoCo's passive callback: at every integrator stage it evaluates,
at the stage time ``d.time`` MuJoCo passes, the road under each corner z_r,i(t),
ż_r,i(t), each corner's cubic spring, piecewise damper, tyre spring and damper and the
disturbance F_l, and adds them to ``qfrc_passive``. `Plant.control` is the control
callback: it sets each corner's actuator ``ctrl`` to the delayed command u_i(t - h_i(t))
read from that corner's queue at the stage time. Evaluating them at the stage time (not
freezing them over a step) is what keeps RK4 fourth order (shared/MUJOCO_RERUN_FACTS.md).

Eq. (1) in generalised forces, per corner i with deflection d_i and rate d_i':
    chassis dofs += J_i (F_l - F_s - F_d)     (J_i: the tendon's lever arms 1, -x_i, y_i)
    wheel i      += F_s + F_d - F_t - F_b
(a unilateral tyre, ``VehicleParams.tyre``, passes min(F_t + F_b, W_i) on instead of
F_t + F_b, W_i the corner's static tyre load: `qcar_mj.vehicle.forces.unilateral_tyre_force_N`)
and the actuator adds +u_i along the tendon (J_i u_i on the chassis, -u_i on the wheel).
An anti-roll bar on axle A with torsional stiffness k_arb (N m/rad) and track t adds the
torque -k_arb (d_left - d_right) / t, i.e. the force -k_arb (d_left - d_right) / t² along
the tendon ``anti_roll_A`` whose length is d_left - d_right (`qcar_mj.vehicle.builder`).

The expressions are those of `qcar_mj.vehicle.forces`, inlined: this runs four times per
RK4 step and a Python call costs about as much as the arithmetic.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco

from qcar_mj.inputs.delay_queue import DelayedActuator
from qcar_mj.inputs.roads import Road
from qcar_mj.inputs.tracks import unique_roads
from qcar_mj.vehicle.forces import Disturbance, NoDisturbance
from qcar_mj.vehicle.model import Vehicle
from qcar_mj.vehicle.params import TYRE_UNILATERAL


class Plant:
    """Callbacks for one vehicle with its roads, disturbance and actuator queues.

    Args:
        vehicle: the compiled vehicle.
        roads: the road under each corner, in corner order (one road for all corners is
            accepted too).
        actuators: one delay queue per corner, in corner order.
        disturbance: F_l on the sprung mass at each corner (none by default).

    The force-law coefficients are read from the vehicle's model when the plant is
    built; change the model afterwards and build a new plant.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        roads: Sequence[Road] | Road,
        actuators: Sequence[DelayedActuator],
        disturbance: Disturbance | None = None,
    ) -> None:
        n = len(vehicle.corners)
        if isinstance(roads, Road):
            roads = (roads,) * n
        if len(roads) != n:
            raise ValueError(f"{n} corners need as many roads, got {len(roads)}")
        if len(actuators) != n:
            raise ValueError(f"{n} corners need as many actuator queues, got {len(actuators)}")
        self.vehicle = vehicle
        self.roads = tuple(roads)
        self._distinct_roads, road_index = unique_roads(self.roads)
        self.actuators = tuple(actuators)
        self.disturbance = disturbance if disturbance is not None else NoDisturbance()
        self._has_disturbance = not isinstance(self.disturbance, NoDisturbance)
        data = vehicle.model.numeric_data
        self._corners = tuple(
            (
                c.tendon_id,
                c.wheel_qpos_adr,
                c.wheel_dof_adr,
                tuple(zip(c.sprung_dofs, c.sprung_coefs, strict=True)),
                road,
                *(float(data[c.numeric_adr[k]]) for k in ("k_s1", "k_n1", "b_e", "b_c")),
                *(float(data[c.numeric_adr[k]]) for k in ("k_f", "b_f")),
            )
            for c, road in zip(vehicle.corners, road_index, strict=True)
        )
        self._actuator_ids = tuple(c.actuator_id for c in vehicle.corners)
        self._bars = tuple(_anti_roll_handles(vehicle))
        #: the static tyre load W_i of each corner (N) when the tyre is unilateral, else None
        self.static_tyre_loads_N: tuple[float, ...] | None = None
        if vehicle.params.tyre == TYRE_UNILATERAL:
            self.static_tyre_loads_N = tuple(vehicle.params.static_tyre_loads_N().tolist())
        #: per corner: W_i for the unilateral tyre, None for the linear one
        self._corner_loads = self.static_tyre_loads_N or (None,) * len(self._corners)
        #: start time (s) of the step being integrated; set by the driver before mj_step
        self.step_start_s = 0.0

    def passive(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """MuJoCo passive callback: add eq. (1)'s forces to ``d.qfrc_passive``."""
        t = d.time
        road_values = [road(t) for road in self._distinct_roads]
        lengths = d.ten_length.tolist()
        rates = d.ten_velocity.tolist()
        qpos = d.qpos.tolist()
        qvel = d.qvel.tolist()
        qfrc = d.qfrc_passive
        disturbance, has_disturbance = self.disturbance, self._has_disturbance
        for (tendon, wheel_q, wheel_v, sprung, road, k_s1, k_n1, b_e, b_c, k_f, b_f), load in zip(
            self._corners, self._corner_loads, strict=True
        ):
            z_r, z_r_dot = road_values[road]
            deflection = lengths[tendon]
            rate = rates[tendon]
            suspension = (
                k_s1 * deflection
                + k_n1 * deflection * deflection * deflection
                + (b_e if rate > 0.0 else b_c) * rate
            )
            sprung_force = -suspension
            if has_disturbance:
                sprung_force += disturbance(t, rate)
            for dof, coef in sprung:
                qfrc[dof] += coef * sprung_force
            if load is None:  # the linear tyre, in its own exact arithmetic
                qfrc[wheel_v] += (
                    suspension - k_f * (qpos[wheel_q] - z_r) - b_f * (qvel[wheel_v] - z_r_dot)
                )
            else:  # unilateral: the tyre passes at most its static load W on
                tyre = k_f * (qpos[wheel_q] - z_r) + b_f * (qvel[wheel_v] - z_r_dot)
                qfrc[wheel_v] += suspension - (tyre if tyre < load else load)
        for tendon, gain, wraps in self._bars:
            force = -gain * lengths[tendon]
            for dof, coef in wraps:
                qfrc[dof] += coef * force

    def tyre_margins_N(self, t: float, qpos: list[float], qvel: list[float]) -> list[float]:
        """W_i - (F_t + F_b) of each corner at (t, qpos, qvel) (N): the unilateral tyre's
        contact force before the clip; it changes sign at lift-off and touch-down.
        Empty for the linear tyre."""
        if self.static_tyre_loads_N is None:
            return []
        values = [road(t) for road in self._distinct_roads]
        out = []
        for (_, wheel_q, wheel_v, _, road, *_, k_f, b_f), load in zip(
            self._corners, self.static_tyre_loads_N, strict=True
        ):
            z_r, z_r_dot = values[road]
            out.append(load - (k_f * (qpos[wheel_q] - z_r) + b_f * (qvel[wheel_v] - z_r_dot)))
        return out

    def control(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """MuJoCo control callback: ctrl_i = u_i(t - h_i(t)) from each corner's queue.

        The driver splits steps at force jumps, so the first RK4 stage of a step must
        see the value after a jump at the step's start and the later stages, up to the
        step's end, the value before the next one (`DelayedActuator.applied_at_stage`).
        """
        t = d.time
        start = self.step_start_s
        ctrl = d.ctrl
        for actuator_id, queue in zip(self._actuator_ids, self.actuators, strict=True):
            ctrl[actuator_id] = queue.applied_at_stage(t, start)


def _anti_roll_handles(vehicle: Vehicle) -> list[tuple[int, float, tuple[tuple[int, float], ...]]]:
    """(tendon id, k_arb / track² in N/m, ((dof, coef), ...)) of each anti-roll bar."""
    model = vehicle.model
    out = []
    for bar in vehicle.params.anti_roll_bars:
        tendon = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, f"anti_roll_{bar.axle}")
        track = vehicle.params.corner(bar.left).y_m - vehicle.params.corner(bar.right).y_m
        first, count = int(model.tendon_adr[tendon]), int(model.tendon_num[tendon])
        wraps = tuple(
            (int(model.jnt_dofadr[model.wrap_objid[w]]), float(model.wrap_prm[w]))
            for w in range(first, first + count)
        )
        out.append((tendon, bar.k_N_m_per_rad / (track * track), wraps))
    return out
