"""A controller's linear form on the analytic state: the law as a `DynamicStateFeedback`.

For the closed-loop modes (`qcar_mj.analysis.modes.closed_loop_modes`) a controller must
be linear in the state x = [p_q, p_t, v_q, v_u] of `qcar_mj.controllers.linear_model`:

- ``passive``: u = 0 (K = 0);
- ``lqr``, ``hinf`` and every `StateFeedback`: u = K x (its ``K``, (C, n));
- ``skyhook``: u_i = -c_sky,i ż_s,i - c_gnd,i ż_u,i with ż_s = J v_q, so
  K = [0, 0, -diag(c_sky) J, -diag(c_gnd)];
- ``hinf-delay``: its dynamic law ξ̇ = A_c ξ + B_c x, u = C_c ξ + D_c x (its design's
  ``controller``).

Anything else (the sliding-mode controller, whose sgn and internal states make it
nonlinear; a class of the user's own) has no linear form: `linear_feedback` raises
`InputError` naming it.
"""

from __future__ import annotations

import numpy as np

from qcar_mj.controllers.delay_margin import DynamicStateFeedback
from qcar_mj.controllers.hinf_delay import DelayAwareHInfinityController
from qcar_mj.controllers.linear_model import LinearVehicle, StateFeedback
from qcar_mj.controllers.open_loop import PassiveController
from qcar_mj.controllers.skyhook import SkyhookController
from qcar_mj.errors import InputError

__all__ = ["linear_feedback", "static_feedback"]


def static_feedback(K: np.ndarray) -> DynamicStateFeedback:
    """u = K x as a `DynamicStateFeedback` with no states; K (C, n)."""
    K = np.asarray(K, dtype=float)
    m, n = K.shape
    return DynamicStateFeedback(A_c=np.zeros((0, 0)), B_c=np.zeros((0, n)),
                                C_c=np.zeros((m, 0)), D_c=K)  # fmt: skip


def linear_feedback(controller: object, model: LinearVehicle) -> DynamicStateFeedback:
    """The linear form of a built controller on ``model``'s state (module docstring).

    Raises
    ------
    InputError
        a controller with no linear form (named).
    """
    n_c, n_d, n = model.n_corners, model.n_dofs, model.n_states
    if type(controller) is PassiveController:
        return static_feedback(np.zeros((n_c, n)))
    if type(controller) is SkyhookController:
        K = np.zeros((n_c, n))
        sky = np.broadcast_to(controller.c_sky_N_s_per_m, (n_c,))
        ground = np.broadcast_to(controller.c_ground_N_s_per_m, (n_c,))
        K[:, n_d + n_c : 2 * n_d + n_c] = -np.diag(sky) @ model.J
        K[:, 2 * n_d + n_c :] = -np.diag(ground)
        return static_feedback(K)
    if type(controller) is DelayAwareHInfinityController:
        return controller.design.controller
    own_law = type(controller).__call__ is StateFeedback.__call__  # not a subclass's own law
    if isinstance(controller, StateFeedback) and own_law:
        return static_feedback(np.asarray(controller.K, dtype=float).reshape(n_c, n))
    name = getattr(controller, "name", type(controller).__name__)
    raise InputError(f"controller '{name}' has no linear form u = K x (linear ones: passive, "
                     "lqr, hinf, hinf-delay, skyhook)")  # fmt: skip
