"""The passive car (u = 0) and an open-loop force signal (for validation)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from qcar_mj.controllers.base import CommandHistory, Measurement
from qcar_mj.controllers.catalog import described
from qcar_mj.controllers.entry import ControllerEntry
from qcar_mj.controllers.laws import LAW_PASSIVE, LawParams

__all__ = ["ENTRY", "OpenLoopForce", "PassiveController"]


@dataclasses.dataclass
class PassiveController:
    """u = 0 at every corner: the passive suspension."""

    name: str = "passive"
    internal_names: tuple[str, ...] = ()

    def reset(self) -> None:
        pass

    def __call__(self, measurement: Measurement, history: CommandHistory) -> np.ndarray:
        return np.zeros_like(measurement.zs)  # the law u = 0 (`LAW_PASSIVE`)

    def law(self, n_corners: int, n_dofs: int) -> LawParams:
        return LawParams.empty(LAW_PASSIVE, n_corners, n_dofs, self.name)

    def internals(self) -> np.ndarray:
        return np.zeros((0, 0))

    def describe(self) -> dict:
        return {"name": self.name}


ENTRY = ControllerEntry(
    name="passive",
    description=described("passive"),
    cls=PassiveController,
    options=(),
    build=lambda nominal, delay_estimate, options: PassiveController(),
    law=lambda controller, n_corners, n_dofs: controller.law(n_corners, n_dofs),
)


@dataclasses.dataclass
class OpenLoopForce:
    """u(t_k) = force(t_k): a force signal that ignores the state (N).

    ``force`` is called at the control instants only (the queues hold it in between) and
    returns one value for every corner or one per corner.
    """

    force: Callable[[float], float | np.ndarray]
    name: str = "open_loop"
    internal_names: tuple[str, ...] = ()

    def reset(self) -> None:
        pass

    def __call__(self, measurement: Measurement, history: CommandHistory) -> np.ndarray:
        value = np.asarray(self.force(measurement.t_s), dtype=float)
        return np.broadcast_to(value, measurement.zs.shape).copy()

    def internals(self) -> np.ndarray:
        return np.zeros((0, 0))

    def describe(self) -> dict:
        return {"name": self.name, "force": getattr(self.force, "__name__", repr(self.force))}
