"""How a run ended, in one word and its figure: the stability ladder, written once.

Every report of a run (``qcar-mj run``, its ``--json``, a sweep's results table,
``qcar-mj reproduce``'s tables and report, the recordings' status entries) takes its
verdict from `judge`, in these words (shared/DESIGN.md contracts):

================  ===========================================================  =====
word              when                                                         level
================  ===========================================================  =====
kept stability    completed, the late/earlier peak deflection ratio at most    INFO
                  `GROWTH_RATIO_LIMIT` and the travel within
                  `PLAUSIBLE_TRAVEL_LIMIT_M`
growing           completed, the ratio above `GROWTH_RATIO_LIMIT`              WARN
unbounded         completed, the travel beyond `PLAUSIBLE_TRAVEL_LIMIT_M`      ERROR
diverged          stopped at a divergence (NaN, Inf, a state or force beyond   ERROR
                  its bound)
stopped           stopped before its end for another reason (Ctrl-C, SIGTERM,  ERROR
                  a failure)
================  ===========================================================  =====

The rungs are tried from the bottom up: a run that stopped is "stopped" whatever its
state, a divergence is "diverged", a completed run beyond the travel limit is
"unbounded" even if its ratio is small. Each verdict carries its figure (the ratio, the
travel, the divergence), so ``str(verdict)`` reads e.g. ``growing (late/earlier peak
deflection ratio 1.68)``.

The growth ratio (`growth_ratio`) is the peak |z_s - z_u| of the worst corner over the
run's final fifth divided by the peak over the fifth before; the batch engine
accumulates the same two peaks as it runs (`qcar_mj.analysis.batch_metrics`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = [
    "DIVERGED",
    "GROWING",
    "GROWTH_RATIO_LIMIT",
    "KEPT_STABILITY",
    "LEVELS",
    "LOST_STABILITY",
    "PLAUSIBLE_TRAVEL_LIMIT_M",
    "STOPPED",
    "UNBOUNDED",
    "VERDICTS",
    "Verdict",
    "growth_ratio",
    "judge",
]

KEPT_STABILITY = "kept stability"
GROWING = "growing"
UNBOUNDED = "unbounded"
DIVERGED = "diverged"
STOPPED = "stopped"
#: Every verdict word, from the best to the worst.
VERDICTS = (KEPT_STABILITY, GROWING, UNBOUNDED, DIVERGED, STOPPED)
#: The verdicts of a run that lost stability (recordings mark it "(unstable)").
LOST_STABILITY = (GROWING, UNBOUNDED, DIVERGED)
#: The level of each verdict in a recording's status entry (Rerun's text-log levels).
LEVELS = {KEPT_STABILITY: "INFO", GROWING: "WARN", UNBOUNDED: "ERROR", DIVERGED: "ERROR",
          STOPPED: "ERROR"}  # fmt: skip

#: A completed run whose peak deflection in its final fifth exceeds this many times the
#: peak in the fifth before is "growing": our choice (the paper defines no stability
#: test); a decaying or steady response stays near or below 1.
GROWTH_RATIO_LIMIT = 1.2
#: A suspension travel beyond this (m) is "unbounded": our choice, far beyond any real
#: strut's stroke (about 0.1-0.2 m on a passenger car), so the linear force laws are no
#: longer a model of the car.
PLAUSIBLE_TRAVEL_LIMIT_M = 0.5
#: Fewer samples than this give no growth ratio (inf).
MIN_GROWTH_SAMPLES = 10


@dataclasses.dataclass(frozen=True)
class Verdict:
    """How a run ended.

    Attributes
    ----------
    word
        one of `VERDICTS`.
    figure
        the number behind it, in words with its unit (e.g. ``late/earlier peak
        deflection ratio 1.68``, ``travel 0.562 m > 0.5 m``, or the divergence
        message).
    """

    word: str
    figure: str

    def __post_init__(self) -> None:
        if self.word not in VERDICTS:
            raise ValueError(f"verdict: unknown word {self.word!r} (allowed: {VERDICTS})")

    @property
    def level(self) -> str:
        """``INFO``, ``WARN`` or ``ERROR`` (`LEVELS`)."""
        return LEVELS[self.word]

    @property
    def kept_stability(self) -> bool:
        return self.word == KEPT_STABILITY

    @property
    def lost_stability(self) -> bool:
        """The run lost stability: `GROWING`, `UNBOUNDED` or `DIVERGED` (a run
        `STOPPED` for another reason did not)."""
        return self.word in LOST_STABILITY

    def __str__(self) -> str:
        return f"{self.word} ({self.figure})" if self.figure else self.word


def growth_ratio(deflection_m: np.ndarray, diverged: bool = False) -> float:
    """Late over earlier peak deflection of the worst corner (module docstring).

    Parameters
    ----------
    deflection_m
        (n,) or (n, C) suspension deflection z_s - z_u (m) over the run.
    diverged
        the run stopped at a divergence (the ratio is then inf).

    Returns
    -------
    float
        The ratio (1), inf for a diverged run or one of fewer than `MIN_GROWTH_SAMPLES`
        samples, 0 for a run at rest.
    """
    deflection = np.asarray(deflection_m, dtype=float)
    n = deflection.shape[0]
    if diverged or n < MIN_GROWTH_SAMPLES:
        return math.inf
    worst = np.abs(deflection).reshape(n, -1).max(axis=1)
    last = worst[n - n // 5 :].max()
    before = worst[n - 2 * (n // 5) : n - n // 5].max()
    return float(last / before) if before > 0 else (math.inf if last > 0 else 0.0)


def judge(
    *,
    status: str = "completed",
    diverged: bool = False,
    stopped: bool = False,
    growth_ratio: float,
    max_travel_m: float,
) -> Verdict:
    """The verdict of a run (module docstring).

    Parameters
    ----------
    status
        ``"completed"`` or the message of what stopped the run (the figure of a
        diverged or stopped verdict).
    diverged
        the run stopped at a divergence.
    stopped
        the run stopped before its end for another reason.
    growth_ratio
        late/earlier peak deflection ratio (`growth_ratio`).
    max_travel_m
        the largest suspension travel of any corner over the metrics
        window (m).
    """
    if stopped:
        return Verdict(STOPPED, status)
    if diverged:
        return Verdict(DIVERGED, status)
    if max_travel_m > PLAUSIBLE_TRAVEL_LIMIT_M:
        return Verdict(UNBOUNDED, f"travel {max_travel_m:.3g} m > {PLAUSIBLE_TRAVEL_LIMIT_M:g} m")
    figure = f"late/earlier peak deflection ratio {growth_ratio:.3g}"
    return Verdict(GROWING if growth_ratio > GROWTH_RATIO_LIMIT else KEPT_STABILITY, figure)
