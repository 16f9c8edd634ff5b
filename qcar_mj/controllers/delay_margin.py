"""Delay margin of a linear state feedback u = K x with the same constant delay on every input.

Plant ẋ = A x + B u(t - τ) with m inputs (one per corner), control u = K x. Breaking the
loop at the plant inputs gives the loop transfer (negative-feedback convention)

    L(s) = -K (sI - A)^-1 B   (m x m),         closed loop: det(I + L(s) e^{-sτ}) = 0.

A root reaches the imaginary axis at s = jω exactly when -e^{jωτ} is an eigenvalue λ of
L(jω): |λ| = 1 and ωτ = arg λ + π (mod 2π). So the crossovers are the frequencies ω_c at
which an eigenvalue of L(jω) has magnitude 1 (for one input: the gain crossovers
|L(jω_c)| = 1), the phase margin of each is arg λ + π, and the delay margin is the
smallest τ = ((arg λ + π) mod 2π) / ω_c over all crossovers. The first crossing can
only go from the left half-plane to the right (all roots are in the left one before
it), so the closed loop is stable for 0 <= τ < τ_max and unstable just above. With no
crossover the margin is infinite.

Crossovers are found on a logarithmic grid where the number of eigenvalues outside the
unit circle changes, and refined by root finding on the magnitudes sorted in descending
order (each a continuous function of ω, whatever the ordering of the eigenvalues); with
one input this is |L(jω)| - 1 itself. A crossing and a re-crossing within one grid
interval, like a tangency, are not seen.

`delayed_closed_loop_poles` is the independent cross-check: the delay of every input
replaced by a Padé approximant of order n and the eigenvalues of the resulting
finite-dimensional closed loop.

Dynamic controllers. `dynamic_delay_margin` is the same computation for a dynamic state
feedback ξ̇ = A_c ξ + B_c x, u = C_c ξ + D_c x (`DynamicStateFeedback`, e.g. the
delay-aware H∞ design of `qcar_mj.controllers.hinf_delay`, whose ξ are Padé states
driven by its own command), with L(s) = -(C_c (sI - A_c)^-1 B_c + D_c) (sI - A)^-1 B;
`delayed_dynamic_closed_loop_poles` is its Padé cross-check. The static
`delay_margin` runs the same search (`_margin_of_loop`) on the same numbers as before.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import brentq

__all__ = [
    "CROSSOVER_GRID_POINTS",
    "CROSSOVER_SEARCH_RAD_S",
    "STABILITY_TOL_PER_S",
    "DelayMargin",
    "DynamicStateFeedback",
    "closed_loop_matrix",
    "delay_margin",
    "delayed_closed_loop_poles",
    "delayed_dynamic_closed_loop_poles",
    "dynamic_delay_margin",
    "is_hurwitz",
    "loop_eigenvalues",
    "loop_transfer",
    "loop_transfer_matrix",
    "pade_delay",
    "resolvents",
]

#: Frequency grid for the crossover search (rad/s): wide enough for any suspension
#: loop (the wheel-hop mode is near 60 rad/s; 1e6 rad/s is far above any actuator).
CROSSOVER_SEARCH_RAD_S = (1e-3, 1e6)
#: Points of the logarithmic crossover grid; crossovers are refined by root finding.
CROSSOVER_GRID_POINTS = 20_001
#: Real-part margin (1/s) below which a closed-loop pole counts as stable.
STABILITY_TOL_PER_S = 1e-9


@dataclasses.dataclass(frozen=True)
class DelayMargin:
    """The largest constant input delay the linear closed loop tolerates.

    Attributes
    ----------
    delay_s
        τ_max (s); ``math.inf`` without gain crossover; 0 if the loop is
        unstable without delay.
    crossovers_rad_s
        gain crossover frequencies ω_c (rad/s), ascending: where
        |L(jω)| = 1, or with several inputs an eigenvalue λ of L(jω) has |λ| = 1.
    phase_margins_rad
        the phase margin arg λ + π at each crossover (rad, in
        (-π, π]); the delay that puts a root at jω_c is (margin mod 2π) / ω_c.
    critical_rad_s
        the crossover that sets τ_max (rad/s), or None.
    stable_without_delay
        whether A + B K is Hurwitz.
    """

    delay_s: float
    crossovers_rad_s: tuple[float, ...]
    phase_margins_rad: tuple[float, ...]
    critical_rad_s: float | None
    stable_without_delay: bool

    def as_dict(self) -> dict:
        """JSON-able form (an infinite margin is reported as None)."""
        return {
            "delay_s": self.delay_s if math.isfinite(self.delay_s) else None,
            "crossovers_rad_s": list(self.crossovers_rad_s),
            "phase_margins_deg": [math.degrees(p) for p in self.phase_margins_rad],
            "critical_rad_s": self.critical_rad_s,
            "stable_without_delay": self.stable_without_delay,
        }


def _as_loop(A, B, K) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A (n, n), B (n, m) and K (m, n) as float arrays (a 1-D B or K is one input)."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    B = B.reshape(-1, 1) if B.ndim == 1 else B
    K = np.asarray(K, dtype=float).reshape(B.shape[1], A.shape[0])
    return A, B, K


def resolvents(A: np.ndarray, B: np.ndarray, omega_rad_s: np.ndarray) -> np.ndarray:
    """(jωI - A)^-1 B at each ω (rad/s) of ``omega_rad_s`` (1-D), shape (len(ω), n, m);
    A (n, n), B (n, m), real.

    One stacked `numpy.linalg.solve`: LAPACK's zgesv on each ω's matrix, as a loop of
    solves would call it (the same numbers bit for bit, tested), without a Python call
    per ω (20 001 of them per delay margin: 0.33 s of the 0.36 s of an H∞ design).
    """
    eye = np.eye(A.shape[0])
    matrices = (1j * omega_rad_s)[:, None, None] * eye - A
    return np.linalg.solve(matrices, np.broadcast_to(B, (omega_rad_s.size, *B.shape)))


def loop_transfer(A: np.ndarray, B: np.ndarray, K: np.ndarray, omega_rad_s) -> np.ndarray:
    """L(jω) = -K (jωI - A)^-1 B at each ω (rad/s) of a one-input loop; A (n, n),
    B (n, 1), K (n,) or (1, n). Shape (len(ω),)."""
    A = np.asarray(A, dtype=float)
    b = np.asarray(B, dtype=float).reshape(-1, 1)
    k = -np.asarray(K, dtype=float).reshape(-1)
    omega = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
    resolved = resolvents(A, b, omega)[..., 0]
    out = np.empty(omega.shape, dtype=complex)
    for i in range(omega.size):
        out[i] = k @ resolved[i]
    return out


def loop_transfer_matrix(A: np.ndarray, B: np.ndarray, K: np.ndarray, omega_rad_s) -> np.ndarray:
    """L(jω) = -K (jωI - A)^-1 B (m x m) at each ω (rad/s); B (n, m), K (m, n).
    Shape (len(ω), m, m)."""
    A, B, K = _as_loop(A, B, K)
    omega = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
    resolved = resolvents(A, B, omega)
    K = -K
    out = np.empty((omega.size, B.shape[1], B.shape[1]), dtype=complex)
    for i in range(omega.size):
        out[i] = K @ resolved[i]
    return out


def loop_eigenvalues(A: np.ndarray, B: np.ndarray, K: np.ndarray, omega_rad_s) -> np.ndarray:
    """Eigenvalues of L(jω) at each ω (rad/s), shape (len(ω), m) (unordered)."""
    A, B, K = _as_loop(A, B, K)
    if B.shape[1] == 1:
        return loop_transfer(A, B, K, omega_rad_s)[:, None]
    return np.linalg.eigvals(loop_transfer_matrix(A, B, K, omega_rad_s))


def is_hurwitz(matrix: np.ndarray, tol: float = STABILITY_TOL_PER_S) -> bool:
    """All eigenvalues strictly in the left half-plane (real part < -tol)."""
    return bool(np.all(np.linalg.eigvals(matrix).real < -tol))


def delay_margin(A: np.ndarray, B: np.ndarray, K: np.ndarray) -> DelayMargin:
    """The delay margin of u = K x on ẋ = A x + B u(t - τ), the same τ on every input
    (module docstring); B (n, m), K (m, n)."""
    A, B, K = _as_loop(A, B, K)
    stable = is_hurwitz(A + B @ K)
    return _margin_of_loop(lambda w: loop_eigenvalues(A, B, K, w), stable)


@dataclasses.dataclass(frozen=True, eq=False)
class DynamicStateFeedback:
    """A dynamic state feedback from the plant state x to the command u (SI)::

        ξ̇ = A_c ξ + B_c x,      u = C_c ξ + D_c x

    A_c (k, k), B_c (k, n), C_c (m, k), D_c (m, n); k = 0 is the static gain u = D_c x.
    Its transfer from x to u is C(s) = C_c (sI - A_c)^-1 B_c + D_c.
    """

    A_c: np.ndarray
    B_c: np.ndarray
    C_c: np.ndarray
    D_c: np.ndarray

    def transfer(self, omega_rad_s) -> np.ndarray:
        """C(jω) at each ω (rad/s), shape (len(ω), m, n)."""
        omega = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
        k = self.A_c.shape[0]
        out = np.empty((omega.size, *self.D_c.shape), dtype=complex)
        if not k:
            out[:] = 0.0 + self.D_c
            return out
        resolved = resolvents(self.A_c, self.B_c, omega)
        for i in range(omega.size):
            out[i] = self.C_c @ resolved[i] + self.D_c
        return out


def closed_loop_matrix(
    A: np.ndarray, B: np.ndarray, controller: DynamicStateFeedback
) -> np.ndarray:
    """The undelayed closed loop of ``controller`` on ẋ = A x + B u, on [x, ξ]
    ((n + k) x (n + k), 1/s)."""
    c = controller
    return np.block([[A + B @ c.D_c, B @ c.C_c], [c.B_c, c.A_c]])


def dynamic_delay_margin(
    A: np.ndarray, B: np.ndarray, controller: DynamicStateFeedback
) -> DelayMargin:
    """The delay margin of a dynamic state feedback on ẋ = A x + B u(t - τ), the same τ
    on every input and none inside the controller (it knows its own command).

    The loop broken at the plant inputs is L(s) = -C(s) (sI - A)^-1 B, strictly proper
    because (sI - A)^-1 B is, so the crossover argument of the module docstring holds
    as it is: stable at τ = 0 (`closed_loop_matrix` Hurwitz), the first imaginary-axis
    crossing as τ grows is at a crossover of an eigenvalue of L(jω) through |λ| = 1.
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    B = B.reshape(-1, 1) if B.ndim == 1 else B
    stable = is_hurwitz(closed_loop_matrix(A, B, controller))

    def eigenvalues(omega_rad_s) -> np.ndarray:
        omega = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
        gains = controller.transfer(omega)
        resolved = resolvents(A, B, omega)
        loops = np.stack([-g @ r for g, r in zip(gains, resolved, strict=True)])
        return np.linalg.eigvals(loops)

    return _margin_of_loop(eigenvalues, stable)


def _margin_of_loop(eigenvalues_of, stable: bool) -> DelayMargin:
    """The delay margin from ``eigenvalues_of(ω)`` (eigenvalues of L(jω), shape
    (len(ω), m)) and whether the undelayed loop is stable (module docstring)."""
    lo, hi = CROSSOVER_SEARCH_RAD_S
    log_grid = np.linspace(math.log(lo), math.log(hi), CROSSOVER_GRID_POINTS)

    def magnitudes(log_w: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Eigenvalues of L at exp(log_w), by descending magnitude, and the magnitudes."""
        w = np.exp(log_w) if isinstance(log_w, np.ndarray) else math.exp(log_w)
        eigenvalues = eigenvalues_of(w)
        order = np.argsort(-np.abs(eigenvalues), axis=-1, kind="stable")
        eigenvalues = np.take_along_axis(eigenvalues, order, axis=-1)
        return eigenvalues, np.abs(eigenvalues)

    _, grid_magnitudes = magnitudes(log_grid)
    above = np.sum(grid_magnitudes > 1.0, axis=-1)  # eigenvalues outside the unit circle
    found: list[tuple[float, float]] = []  # (ω_c, phase margin)
    for i in np.nonzero(above[:-1] != above[1:])[0]:
        for k in range(min(above[i], above[i + 1]), max(above[i], above[i + 1])):
            # the (k+1)-th largest |λ| (a continuous function of ω) crosses 1 in here
            def excess(log_w: float, k: int = k) -> float:
                return float(magnitudes(log_w)[1][0, k]) - 1.0

            if grid_magnitudes[i, k] == 1.0:
                log_w = log_grid[i]
            else:
                log_w = brentq(excess, log_grid[i], log_grid[i + 1], xtol=1e-14)
            w = math.exp(log_w)
            crossing = magnitudes(log_w)[0][0, k]
            phase = float(np.angle(crossing)) + math.pi
            found.append((w, math.remainder(phase, 2.0 * math.pi)))  # in [-π, π]
    found.sort()
    crossovers = [w for w, _ in found]
    margins = [pm for _, pm in found]
    if not stable:
        return DelayMargin(0.0, tuple(crossovers), tuple(margins), None, False)
    best, critical = math.inf, None
    for w, pm in zip(crossovers, margins, strict=True):
        tau = (pm % (2.0 * math.pi)) / w
        if tau < best:
            best, critical = tau, w
    return DelayMargin(best, tuple(crossovers), tuple(margins), critical, True)


def pade_delay(delay_s: float, order: int) -> tuple[np.ndarray, ...]:
    """State space (A_d, B_d, C_d, D_d) of the [n/n] Padé approximant of e^{-sτ}.

    Coefficients c_k = (2n-k)! n! / ((2n)! k! (n-k)!): e^{-s} ≈ Σ c_k (-s)^k / Σ c_k s^k.
    Realised in the normalised variable sτ (controllable canonical form) and rescaled,
    which keeps it well conditioned for small τ. Shapes (n, n), (n, 1), (1, n), (1, 1).
    """
    if order < 1:
        raise ValueError(f"pade_delay: order must be >= 1, got {order}")
    if not delay_s > 0.0:
        raise ValueError(f"pade_delay: delay_s must be > 0, got {delay_s}")
    n = order
    c = np.array(
        [
            math.factorial(2 * n - k)
            * math.factorial(n)
            / (math.factorial(2 * n) * math.factorial(k) * math.factorial(n - k))
            for k in range(n + 1)
        ]
    )
    num = c * (-1.0) ** np.arange(n + 1)  # ascending powers of s̃ = sτ
    den = c
    # Monic denominator, descending powers.
    a = den[::-1] / den[-1]
    bnum = num[::-1] / den[-1]
    d = bnum[0]
    resid = bnum[1:] - d * a[1:]  # numerator of the strictly proper part, descending
    A_n = np.zeros((n, n))
    A_n[0, :] = -a[1:]
    A_n[1:, :-1] = np.eye(n - 1)
    B_n = np.zeros((n, 1))
    B_n[0, 0] = 1.0
    C_n = resid.reshape(1, n)
    return A_n / delay_s, B_n / delay_s, C_n, np.array([[d]])


def delayed_closed_loop_poles(
    A: np.ndarray, B: np.ndarray, K: np.ndarray, delay_s: float, order: int = 8
) -> np.ndarray:
    """Eigenvalues (1/s) of ẋ = A x + B u(t - τ), u = K x, with the same τ on each of the
    m inputs, each by its own Padé approximant of ``order``; B (n, m), K (m, n)."""
    A, B, k = _as_loop(A, B, K)
    if delay_s == 0.0:
        return np.linalg.eigvals(A + B @ k)
    A_p, B_p, C_p, D_p = pade_delay(delay_s, order)
    eye = np.eye(B.shape[1])
    A_d, B_d, C_d, D_d = (np.kron(eye, M) for M in (A_p, B_p, C_p, D_p))
    top = np.hstack([A + B @ D_d @ k, B @ C_d])
    bottom = np.hstack([B_d @ k, A_d])
    return np.linalg.eigvals(np.vstack([top, bottom]))


def delayed_dynamic_closed_loop_poles(
    A: np.ndarray, B: np.ndarray, controller: DynamicStateFeedback, delay_s: float,
    order: int = 8,
) -> np.ndarray:
    """Eigenvalues (1/s) of ẋ = A x + B u(t - τ) under a `DynamicStateFeedback` (which
    sees its own undelayed u), the delay of each of the m inputs by its own Padé
    approximant of ``order``: the independent check of `dynamic_delay_margin`."""
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    B = B.reshape(-1, 1) if B.ndim == 1 else B
    if delay_s == 0.0:
        return np.linalg.eigvals(closed_loop_matrix(A, B, controller))
    c = controller
    n, k = A.shape[0], c.A_c.shape[0]
    A_p, B_p, C_p, D_p = pade_delay(delay_s, order)
    eye = np.eye(B.shape[1])
    A_d, B_d, C_d, D_d = (np.kron(eye, M) for M in (A_p, B_p, C_p, D_p))
    # states [x, ξ, η]: u = D_c x + C_c ξ, applied force C_d η + D_d u
    u_of = np.hstack([c.D_c, c.C_c, np.zeros((B.shape[1], A_d.shape[0]))])
    rows_x = np.hstack([A, np.zeros((n, k)), B @ C_d]) + B @ D_d @ u_of
    rows_xi = np.hstack([c.B_c, c.A_c, np.zeros((k, A_d.shape[0]))])
    rows_eta = np.hstack([np.zeros((A_d.shape[0], n + k)), A_d]) + B_d @ u_of
    return np.linalg.eigvals(np.vstack([rows_x, rows_xi, rows_eta]))
