"""MuJoCo − reference differences of one run, sample by sample.

What a validation case records (`qcar_mj.recording.stream.Recording.record_validation`):
the MuJoCo run minus the other side of the comparison (a SciPy reference or the MuJoCo
runs a decoupling case is compared with, `qcar_mj.reference.validate`), sampled at the
same control instants. `qcar_mj.reference.validate.run_case` reports the largest of
these; this gives the whole signal.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qcar_mj.analysis.trajectory import Trajectory

__all__ = ["validation_differences"]


def validation_differences(trajectory: Trajectory, reference: Any) -> dict[str, np.ndarray]:
    """MuJoCo − SciPy differences of the positions in ``reference`` (SI).

    Parameters
    ----------
    trajectory
        the MuJoCo run, n samples, C corners.
    reference
        an object with ``t`` (n,) equal to ``trajectory.t`` (s) and ``zs``,
        ``zu`` (m) sampled at those instants, (n,) for a quarter car or (n, C), and
        optionally ``q`` (n, D) (m, rad) (an `AnalyticSolution`, a
        `MultibodySolution`, a validation `Comparison`).

    Returns
    -------
    dict[str, np.ndarray]
        ``zs``, ``zu``: (n, C) in m (those ``reference`` has); ``pitch``, ``roll``: (n,)
        in rad where the vehicle has them and ``reference`` has ``q``.

    Raises
    ------
    ValueError
        ``reference`` is not sampled at the trajectory's times.
    """
    if not np.array_equal(np.asarray(reference.t), trajectory.t):
        raise ValueError("the reference must be sampled at the trajectory's times")
    n = len(trajectory)
    out = {
        key: getattr(trajectory, key)
        - np.asarray(getattr(reference, key), dtype=float).reshape(n, -1)
        for key in ("zs", "zu")
        if hasattr(reference, key)
    }
    q = getattr(reference, "q", None)
    if q is not None:
        q = np.asarray(q, dtype=float).reshape(n, -1)
        for i, dof in enumerate(trajectory.dofs):
            if dof != "heave" and i < q.shape[1]:
                out[dof] = trajectory.q[:, i] - q[:, i]
    return out
