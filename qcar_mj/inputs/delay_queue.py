"""The delayed-actuator queue, compiled once: held commands read through a delay h(t).

The actuator of eq. (4) applies u_h(t) = u(t - h(t)) of commands held between control
instants (zero-order hold, right-continuous; `qcar_mj.inputs.delay`). A queue keeps the
push instants t_k (s), the commands u_k (N) and their running integral ∫ u dv (N s) as
arrays (`QueueState`, one row per queue: per corner of a vehicle), and these compiled
functions are the only implementation of its reads, used by the MuJoCo control callback
at every integrator stage, by the single-run driver and, through `ActuatorQueues` and
`DelayedActuator`, from Python (a controller reading its own past output):

- `queue_push` appends u_k at t_k and drops, in amortised O(1), the pushes older than
  the queue's history (a prefix, when the queue has doubled: its length stays bounded);
- `command_at` is u(t) or its left limit u(t⁻); `applied_at` is u(t - h(t)) (or its left
  limit in t);
- `applied_at_stage` is what the control callback applies at an integrator stage: within
  `STAGE_TIME_TOL_S` of the step start the value just *after* it, otherwise the value
  just *before* the stage time. If the driver ends steps at the instants of
  `jump_times`, every stage of a step sees the same, correct force and RK4 keeps its
  order;
- `queue_integral` is the exact ∫_{t-w}^{t} u dv in O(log n) (the paper's z_u of eq. (5));
- `jump_times` lists the instants in (lo, hi] where u(s - h(s)) jumps: the arrivals of
  pushes whose value differs from the one before (solved on the profile, `arrival`) and
  the profile's breakpoints where the applied value changes.

A read older than the retained history is an error (`QueueHistoryError` from Python; the
control callback, which cannot raise, sets the state's ``error`` flag, which the driver
checks). Reads later than the latest push return the latest command (it is held).

MuJoCo's native delay (``<motor ... delay="h" interp="zoh"/>``, measured on MuJoCo 4.0.1,
tests/test_delay.py) is *not* the same thing under RK4: it reads the ring buffer at every
stage time with the right limit, so the last stage of a step already applies the next
sample, and the ctrl written before the current step is never read (minimum effective
delay one timestep). It is first order in the timestep for a ZOH-delayed command.

The batch engine keeps a different queue on purpose (`qcar_mj.inputs.delay_ring`: ring
buffers on shared push instants, the force over a step as its exact moments), tested
against this one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal, NamedTuple

import numba
import numpy as np

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)
from qcar_mj.checks import finite
from qcar_mj.inputs.delay import STAGE_TIME_TOL_S, DelayProfile
from qcar_mj.inputs.delay_kernel import (
    DELAY_PYTHON,
    DELAY_STEPS,
    Delays,
    DelayTable,
    arrival,
    delay_rows,
    delay_value,
    delay_value_called,
)
from qcar_mj.inputs.search import bisect_left, bisect_right, sort_in_place

__all__ = [
    "DEFAULT_HISTORY_MARGIN_S",
    "MAX_JUMPS_PER_INTERVAL",
    "MIN_PRUNE_LENGTH",
    "ActuatorQueues",
    "DelayQueue",
    "DelayedActuator",
    "QueueHistoryError",
    "QueueState",
    "applied_at",
    "applied_at_stage",
    "command_at",
    "jump_times",
    "new_queue_state",
    "queue_integral",
    "queue_push",
]

Side = Literal["right", "left"]

#: Default extra history (s) kept beyond the profile's ``max_delay_s``, e.g. for z_u with a
#: delay estimate larger than the true delay.
DEFAULT_HISTORY_MARGIN_S = 1.0
#: A queue is not pruned before it holds this many pushes.
MIN_PRUNE_LENGTH = 1024
#: Most jump instants one interval may hold (arrivals and breakpoints, every queue).
MAX_JUMPS_PER_INTERVAL = 256
#: Initial capacity (pushes) of a queue made from Python (it grows as needed).
_PYTHON_CAPACITY = 2 * MIN_PRUNE_LENGTH

#: What `read_index` returns for a read older than the retained history.
TOO_OLD = -2


class QueueHistoryError(ValueError):
    """A read older than the history a queue still retains."""


class QueueState(NamedTuple):
    """Q queues as arrays (module docstring); ``cap`` pushes each.

    Attributes
    ----------
    times
        (Q, cap) push instants t_k (s), strictly increasing along each row.
    values
        (Q, cap) commands u_k (N).
    cumulative
        (Q, cap) ∫_{times[q, 0]}^{times[q, k]} u dv (N s).
    length
        (Q,) int64 pushes retained.
    prune_length
        (Q,) int64 the length at which the queue is pruned next.
    pruned
        (Q,) int64 1 once older pushes were dropped.
    history
        (Q,) how far back (s) before the latest push reads must succeed.
    initial
        (Q,) the command before the first push (N).
    error
        (1,) int64 set by `applied_at_stage` on a read older than the history.
    """

    times: np.ndarray
    values: np.ndarray
    cumulative: np.ndarray
    length: np.ndarray
    prune_length: np.ndarray
    pruned: np.ndarray
    history: np.ndarray
    initial: np.ndarray
    error: np.ndarray


def new_queue_state(history_s: Sequence[float], capacity: int,
                    initial_u_N: Sequence[float] | None = None) -> QueueState:  # fmt: skip
    """Empty queues, one per ``history_s`` entry (s), each for ``capacity`` pushes."""
    n = len(history_s)
    return QueueState(
        times=np.zeros((n, capacity)), values=np.zeros((n, capacity)),
        cumulative=np.zeros((n, capacity)), length=np.zeros(n, dtype=np.int64),
        prune_length=np.full(n, MIN_PRUNE_LENGTH, dtype=np.int64),
        pruned=np.zeros(n, dtype=np.int64), history=np.array(history_s, dtype=float),
        initial=np.zeros(n) if initial_u_N is None else np.array(initial_u_N, dtype=float),
        error=np.zeros(1, dtype=np.int64),
    )  # fmt: skip


# ----------------------------------------------------------------------------- compiled


@numba.njit(cache=True, inline="always")
def queue_push(qs: QueueState, q: int, t: float, u: float) -> None:
    """Append command ``u`` (N), held from ``t`` (s) on, to queue ``q``; prune."""
    n = qs.length[q]
    times, values, cumulative = qs.times[q], qs.values[q], qs.cumulative[q]
    if n >= times.size:
        raise ValueError("delay queue: more pushes than its capacity")
    if n > 0:
        if not t > times[n - 1]:
            raise ValueError("delay queue: push times must be strictly increasing")
        cumulative[n] = cumulative[n - 1] + values[n - 1] * (t - times[n - 1])
    else:
        cumulative[n] = 0.0
    times[n] = t
    values[n] = u
    n += 1
    qs.length[q] = n
    if n >= qs.prune_length[q]:
        # keep the last push at or before the cutoff: it holds the value there
        k = bisect_right(times, 0, n, times[n - 1] - qs.history[q]) - 1
        if k > 0:
            c0 = cumulative[k]
            for i in range(k, n):
                times[i - k] = times[i]
                values[i - k] = values[i]
                cumulative[i - k] = cumulative[i] - c0
            n -= k
            qs.length[q] = n
            qs.pruned[q] = 1
        qs.prune_length[q] = max(MIN_PRUNE_LENGTH, 2 * n)


@numba.njit(cache=True, inline="always")
def read_index(qs: QueueState, q: int, t: float, right: bool) -> int:
    """The index of the command held at ``t`` (its left limit unless ``right``): -1 the
    initial command, `TOO_OLD` a read older than the retained history."""
    n = qs.length[q]
    if right:
        i = bisect_right(qs.times[q], 0, n, t)
    else:
        i = bisect_left(qs.times[q], 0, n, t)
    if i:
        return i - 1
    return TOO_OLD if qs.pruned[q] else -1


@numba.njit(cache=True, inline="always")
def _value(qs: QueueState, q: int, i: int) -> float:
    return qs.values[q, i] if i >= 0 else qs.initial[q]


@numba.njit(cache=True, inline="always")
def command_at(qs: QueueState, q: int, t: float, right: bool) -> float:
    """Held command u(t) (N) of queue ``q`` at ``t`` (s), or its left limit u(t⁻)."""
    i = read_index(qs, q, t, right)
    if i == TOO_OLD:
        raise ValueError("delay queue: a read older than the retained history")
    return _value(qs, q, i)


@numba.njit(cache=True, inline="always")
def applied_at(qs: QueueState, q: int, t: float, e: int, delays: DelayTable,
               right: bool) -> float:  # fmt: skip
    """Applied force u(t - h(t)) (N) of queue ``q`` through delay row ``e``; its left
    limit in t (read time t - h(t⁻), left limit of u) unless ``right``."""
    if right:
        return command_at(qs, q, t - delay_value_called(t, e, delays, np.bool_(False)), True)
    return command_at(qs, q, t - delay_value_called(t, e, delays, np.bool_(True)), False)


@numba.njit(cache=True, inline="always")
def applied_at_stage(qs: QueueState, q: int, t: float, start: float, e: int,
                     delays: DelayTable) -> float:  # fmt: skip
    """The applied force (N) for an integrator stage at ``t`` of a step from ``start``
    (module docstring). A read older than the history sets ``qs.error`` and gives 0."""
    tol = STAGE_TIME_TOL_S
    if -tol <= t - start <= tol:
        stage = t + tol
        i = read_index(qs, q, stage - delay_value(stage, e, delays, False), True)
    else:
        stage = t - tol
        i = read_index(qs, q, stage - delay_value(stage, e, delays, True), False)
    if i == TOO_OLD:
        qs.error[0] = 1
        return 0.0
    return _value(qs, q, i)


@numba.njit(cache=True, inline="always")
def _antiderivative(qs: QueueState, q: int, t: float) -> float:
    """∫_{times[0]}^{t} u(v) dv (N s); any fixed origin works for differences."""
    n = qs.length[q]
    if n == 0:
        return qs.initial[q] * t
    i = bisect_right(qs.times[q], 0, n, t) - 1
    if i < 0:
        if qs.pruned[q]:
            raise ValueError("delay queue: a read older than the retained history")
        return qs.initial[q] * (t - qs.times[q, 0])
    return qs.cumulative[q, i] + qs.values[q, i] * (t - qs.times[q, i])


# queue_integral and jump_times are called, not inlined: the driver calls them once per
# control period (not per RK4 stage), where a call costs nothing measurable, and their
# inlined copies were 2-3 s of a first run's compiling (README, Speed)
@numba.njit(cache=True)
def queue_integral(qs: QueueState, q: int, t: float, window: float) -> float:
    """Exact ∫_{t - window}^{t} u(v) dv (N s) of queue ``q``; ``window`` (s) >= 0."""
    if not window >= 0.0 or not math.isfinite(window):
        raise ValueError("delay queue: an integral's window must be finite and >= 0")
    if window == 0.0:
        return 0.0
    return _antiderivative(qs, q, t) - _antiderivative(qs, q, t - window)


@numba.njit(cache=True)
def jump_times(qs: QueueState, q: int, lo: float, hi: float, e: int, delays: DelayTable,
               found: np.ndarray, n_found: int) -> int:  # fmt: skip
    """The instants in (lo, hi] (s) where queue ``q``'s applied force jumps, appended to
    ``found`` from ``n_found`` on, sorted; returns the new count (module docstring).

    Jumps within `STAGE_TIME_TOL_S` after ``lo`` are dropped and those within it before
    ``hi`` moved onto ``hi``. Only pushes already made are known: the list is complete
    for (t_k, t_{k+1}] after pushing u_k.
    """
    if hi == lo:
        return n_found
    n = qs.length[q]
    times, values = qs.times[q], qs.values[q]
    start = n_found
    kind = delays.ints[e, 0]
    heap = delays.heap
    off, cnt = delays.ints[e, 1], delays.ints[e, 2]
    # the profile's breakpoints in (lo, hi]: heap[off + 1 : off + cnt]
    b0, b1 = 0, 0
    if kind == DELAY_STEPS or kind == DELAY_PYTHON:
        b0 = bisect_right(heap, off + 1, off + cnt, lo)
        b1 = bisect_right(heap, off + 1, off + cnt, hi)
    n_edges = 2
    for b in range(b0, b1):
        if heap[b] < hi:
            n_edges += 1
    a = lo
    bi = b0
    for edge in range(n_edges - 1):
        if edge < n_edges - 2:
            while not heap[bi] < hi:
                bi += 1
            b = heap[bi]
            bi += 1
        else:
            b = hi
        r_a = a - delay_value_called(a, e, delays, np.bool_(False))
        r_b = b - delay_value_called(b, e, delays, np.bool_(True))
        i0 = bisect_right(times, 0, n, r_a)
        if i0 == 0 and qs.pruned[q] and n:
            raise ValueError("delay queue: a read older than the retained history")
        for i in range(i0, bisect_right(times, 0, n, r_b)):
            previous = values[i - 1] if i > 0 else (math.nan if qs.pruned[q] else qs.initial[q])
            if values[i] == previous:
                continue
            s = arrival(times[i], a, b, e, delays) if b > a else math.nan
            if s == s:
                if n_found >= found.size:
                    raise ValueError("delay queue: more jumps in one interval than "
                                     "MAX_JUMPS_PER_INTERVAL")  # fmt: skip
                found[n_found] = s
                n_found += 1
        a = b
    for b in range(b0, b1):
        bp = heap[b]
        if applied_at(qs, q, bp, e, delays, False) != applied_at(qs, q, bp, e, delays, True):
            if n_found >= found.size:
                raise ValueError("delay queue: more jumps in one interval than "
                                 "MAX_JUMPS_PER_INTERVAL")  # fmt: skip
            found[n_found] = bp
            n_found += 1
    # tolerances: drop jumps just after lo, move those just before hi onto it, merge
    tol = STAGE_TIME_TOL_S
    sort_in_place(found, start, n_found)
    segment = found[start:n_found]
    m = start
    for s in segment:
        if s <= lo + tol:
            continue
        if s >= hi - tol:
            s = hi
        if m == start or s - found[m - 1] > tol:
            found[m] = s
            m += 1
    return m


# ----------------------------------------------------------------------------- Python


class _Store:
    """A `QueueState` with its delay table, read and written from Python: grows as
    needed unless its capacity is fixed (a driver's)."""

    def __init__(self, profiles: Sequence[DelayProfile], delays: Delays, state: QueueState,
                 growable: bool) -> None:  # fmt: skip
        self.profiles, self.delays, self.state, self.growable = (
            tuple(profiles), delays, state, growable)  # fmt: skip
        self.found = np.empty(MAX_JUMPS_PER_INTERVAL)

    def grow(self) -> None:
        s = self.state
        capacity = 2 * s.times.shape[1]
        grown = [np.zeros((s.times.shape[0], capacity)) for _ in range(3)]
        for new, old in zip(grown, (s.times, s.values, s.cumulative), strict=True):
            new[:, : old.shape[1]] = old
        self.state = s._replace(times=grown[0], values=grown[1], cumulative=grown[2])


class DelayedActuator:
    """Time-stamped queue of held commands u_k (N) read through a delay profile.

    The reads are the compiled functions of this module (module docstring); a queue made
    directly has a state of its own, one of a driver's `ActuatorQueues` reads the
    driver's.

    Parameters
    ----------
    profile
        the actuator delay h(t).
    initial_u_N
        the command before the first push (N); the paper's system starts at
        rest with no prior actuation, hence 0.
    history_s
        how far back (s) before the latest push commands must stay readable;
        default ``profile.max_delay_s + DEFAULT_HISTORY_MARGIN_S``; ``math.inf`` keeps
        everything. Must be >= ``profile.max_delay_s``. Older pushes are dropped in
        amortised O(1), and a read older than what is retained raises
        `QueueHistoryError`.

    Reads later than the latest push return the latest command (it is held). Because
    h >= 0, the applied force on (t_k, t_{k+1}) and its left limit at t_{k+1} depend only on
    pushes at times <= t_k: push u_k at t_k before stepping over [t_k, t_{k+1}].
    """

    def __init__(
        self, profile: DelayProfile, initial_u_N: float = 0.0, history_s: float | None = None
    ) -> None:
        if not isinstance(profile, DelayProfile):
            raise ValueError(f"DelayedActuator: profile must be a DelayProfile, got {profile!r}")
        if history_s is None:
            history_s = profile.max_delay_s + DEFAULT_HISTORY_MARGIN_S
        history_s = float(history_s)
        if not history_s >= profile.max_delay_s:  # also rejects NaN
            raise ValueError(
                f"DelayedActuator: history_s = {history_s!r} s must be >= the profile's "
                f"max_delay_s = {profile.max_delay_s!r} s"
            )
        initial = finite("DelayedActuator", "initial_u_N", initial_u_N)
        state = new_queue_state([history_s], _PYTHON_CAPACITY, [initial])
        self._store = _Store([profile], delay_rows([profile]), state, growable=True)
        self._q = 0

    @classmethod
    def _of(cls, store: _Store, q: int) -> DelayedActuator:
        queue = cls.__new__(cls)
        queue._store, queue._q = store, q
        return queue

    # ------------------------------------------------------------------ properties
    @property
    def profile(self) -> DelayProfile:
        """The delay profile h(t)."""
        return self._store.profiles[self._q]

    @property
    def initial_u_N(self) -> float:
        """Command before the first push (N)."""
        return float(self._store.state.initial[self._q])

    @property
    def history_s(self) -> float:
        """Retained history before the latest push (s)."""
        return float(self._store.state.history[self._q])

    @property
    def times_s(self) -> tuple[float, ...]:
        """Retained push instants (s), shape (n,)."""
        s = self._store.state
        return tuple(s.times[self._q, : s.length[self._q]].tolist())

    @property
    def commands_N(self) -> tuple[float, ...]:
        """Retained commands (N), shape (n,), aligned with :attr:`times_s`."""
        s = self._store.state
        return tuple(s.values[self._q, : s.length[self._q]].tolist())

    @property
    def latest_time_s(self) -> float | None:
        """Time of the latest push (s), or None before the first push."""
        n = int(self._store.state.length[self._q])
        return float(self._store.state.times[self._q, n - 1]) if n else None

    def __len__(self) -> int:
        return int(self._store.state.length[self._q])

    def _history_error(self, t_s: float) -> QueueHistoryError:
        times = self.times_s
        return QueueHistoryError(
            f"DelayedActuator: read at t = {t_s!r} s is older than the retained history "
            f"(earliest retained push {times[0] if times else None!r} s, history_s = "
            f"{self.history_s!r} s)"
        )

    def _read(self, fn, t_s: float, *args):
        """``fn(state, q, t_s, *args)``, its errors as this class's."""
        store = self._store
        try:
            value = fn(store.state, self._q, t_s, *args)
        except ValueError as exc:
            store.delays.errors.raise_first()  # a profile written in Python failed first
            if "retained history" in str(exc):
                raise self._history_error(t_s) from None
            raise
        store.delays.errors.raise_first()
        if store.state.error[0]:
            store.state.error[0] = 0
            raise self._history_error(t_s)
        return value

    # ------------------------------------------------------------------ writing
    def push(self, t_s: float, u_N: float) -> None:
        """Append command ``u_N`` (N), held from ``t_s`` (s) on; times strictly increase."""
        t = finite("DelayedActuator.push", "t_s", t_s)
        u = float(u_N)
        if not math.isfinite(u):
            raise ValueError(
                f"DelayedActuator.push: u_N must be finite, got {u!r} at t_s = {t!r} s"
            )
        store, q = self._store, self._q
        n = int(store.state.length[q])
        if n and not t > float(store.state.times[q, n - 1]):
            raise ValueError(
                f"DelayedActuator.push: push times must be strictly increasing, got "
                f"t_s = {t!r} s after {float(store.state.times[q, n - 1])!r} s"
            )
        if n >= store.state.times.shape[1]:
            if not store.growable:
                raise ValueError("DelayedActuator.push: the queue is full")
            store.grow()
        queue_push(store.state, q, t, u)

    # ------------------------------------------------------------------ reading
    def command_at(self, t_s: float, side: Side = "right") -> float:
        """Held command u(t) (N) at ``t_s`` (s).

        ``side="right"``: u(t), at exactly t = t_k this is u_k. ``side="left"``: the left
        limit u(t⁻), at exactly t_k this is u_{k-1} (the initial value for k = 0).
        """
        if t_s != t_s:
            raise ValueError("DelayedActuator: read time is NaN")
        if side not in ("right", "left"):
            raise ValueError(f"side must be 'right' or 'left', got {side!r}")
        return self._read(command_at, float(t_s), side == "right")

    def applied_at(self, t_s: float, side: Side = "right") -> float:
        """Applied force u_h(t) = u(t - h(t)) (N) at ``t_s`` (s), exact (no tolerance).

        ``side="left"`` is the left limit in t: the read time t - h(t⁻) with the left limit
        of u, so at a jump of the applied force it gives the value before the jump.
        Do not use it for integrator stages at computed jump instants: there t - h(t) lands
        within rounding of the push time, on either side; use :meth:`applied_at_stage`.
        """
        if side not in ("right", "left"):
            raise ValueError(f"side must be 'right' or 'left', got {side!r}")
        return self._read(applied_at, float(t_s), self._q, self._store.delays.table,
                          side == "right")  # fmt: skip

    def applied_at_stage(self, t_s: float, step_start_s: float) -> float:
        """Applied force (N) for an integrator stage at ``t_s`` of a step from
        ``step_start_s`` (module docstring)."""
        return self._read(applied_at_stage, float(t_s), float(step_start_s), self._q,
                          self._store.delays.table)  # fmt: skip

    def integral(self, t_s: float, window_s: float) -> float:
        """Exact ∫_{t - window}^{t} u(v) dv (N·s) of the held command, O(log n).

        ``window_s`` (s) must be >= 0; the window may start before the first push (the
        initial value counts there) or end after the latest push (it is held).
        """
        w = float(window_s)
        if not w >= 0.0 or not math.isfinite(w):
            raise ValueError(
                f"DelayedActuator.integral: window_s must be finite and >= 0, got {w!r}"
            )
        return self._read(queue_integral, float(t_s), w)

    def z_u(self, t_s: float, delay_estimate: DelayProfile) -> float:
        """The paper's z_u = ∫_{t-ĥ(t)}^{t} u(v) dv (N·s), eq. (5), with ĥ = ``delay_estimate``."""
        return self.integral(t_s, delay_estimate.delay_s(t_s))

    def jump_times(self, lo_s: float, hi_s: float) -> list[float]:
        """Sorted instants s in (lo_s, hi_s] (s) where the applied force u(s - h(s)) jumps
        (module docstring)."""
        lo, hi = float(lo_s), float(hi_s)
        if hi < lo:
            raise ValueError(f"jump_times: hi_s = {hi!r} s must be >= lo_s = {lo!r} s")
        found = self._store.found
        n = self._read(jump_times, lo, hi, self._q, self._store.delays.table, found, 0)
        return found[:n].tolist()


class ActuatorQueues:
    """One `DelayedActuator` per corner, read and written together (arrays of shape (C,)).

    This is the ``history`` a controller sees (`qcar_mj.controllers.base.CommandHistory`).
    Made from queues (each with its own state) or, by a driver (`over`), as views of the
    driver's one state, which the compiled loop pushes into.
    """

    def __init__(self, queues: Sequence[DelayedActuator]) -> None:
        if not queues:
            raise ValueError("ActuatorQueues: need at least one queue")
        for queue in queues:
            if not isinstance(queue, DelayedActuator):
                raise ValueError(f"ActuatorQueues: need DelayedActuator queues, got {queue!r}")
        self.queues = tuple(queues)

    @classmethod
    def over(cls, profiles: Sequence[DelayProfile], delays: Delays,
             state: QueueState) -> ActuatorQueues:  # fmt: skip
        """Views of an existing state and delay table (a driver's: queue q is read
        through delay row q)."""
        store = _Store(profiles, delays, state, growable=False)
        return cls([DelayedActuator._of(store, q) for q in range(len(store.profiles))])

    def __len__(self) -> int:
        return len(self.queues)

    def __getitem__(self, index: int) -> DelayedActuator:
        return self.queues[index]

    def push(self, t_s: float, u_N: Sequence[float]) -> None:
        """Push each corner's command ``u_N[i]`` (N), held from ``t_s`` (s)."""
        for queue, u in zip(self.queues, u_N, strict=True):
            queue.push(t_s, u)

    def integral(self, t_s: float, windows_s: Sequence[float]) -> np.ndarray:
        """∫_{t - window_i}^{t} u_i(v) dv of each corner (N s), shape (C,)."""
        return np.array([q.integral(t_s, w) for q, w in zip(self.queues, windows_s, strict=True)])

    def jump_times(self, lo_s: float, hi_s: float) -> list[float]:
        """Every corner's jump instants in (lo_s, hi_s] (s), unsorted, with repeats."""
        out: list[float] = []
        for queue in self.queues:
            out.extend(queue.jump_times(lo_s, hi_s))
        return out


#: Alias: the same class under the queue's other name.
DelayQueue = DelayedActuator
