"""`scipy.signal.lsim` with first-order hold, its time loop compiled: the same numbers.

lsim (``interp=True``) discretises a continuous state-space system exactly for an input
linear between the samples (the matrix exponential of the augmented system,
`discretised`) and then runs the recurrence x[i] = x[i-1] Ad + u[i-1] Bd0 + u[i] Bd1 in
a Python loop: 53 ms for a 10 s record at 1 kHz through the 8-state W_k filter, 3 s of
`qcar-mj reproduce`. `lsim_hold` builds Ad, Bd0, Bd1 with lsim's own code (kept once per
system and step) and runs the loop in numba. The products x[i-1] Ad are computed by the
very BLAS function numpy's matmul calls for them (``dgemv`` of the OpenBLAS that numpy
ships, bound through a linker symbol so numba's cache stays valid), and the sums in
lsim's order, so every sample is lsim's **bit for bit** (a naive loop differs by about
1e-16 of the signal; the tests compare with lsim itself).

`available` says whether this holds here. On first use the compiled loop is compared
bit for bit with lsim's loop (`lsim_loop`, its numpy code) on a short random record; if
numpy's BLAS cannot be found (another numpy build, another platform) or the comparison
fails, `lsim_hold` runs lsim's loop itself, so its result is lsim's in every case.
Neither needs ``scipy.signal`` (1.4 s of import).

A system is the tuple (A, B, C, D) of a SISO state-space model: shapes (s, s), (s, 1),
(1, s), (1, 1). ``u`` and ``t`` have shape (n,), ``t`` uniform from 0 (the caller's
checks, as in `qcar_mj.analysis.iso2631`).
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os

import llvmlite.binding as llvm
import numba
import numpy as np
from numba import types
from scipy import linalg

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)

__all__ = ["available", "discretised", "lsim_hold", "lsim_loop"]

System = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

_SYMBOL = "qcar_mj_numpy_cblas_dgemv"
_CBLAS_ROW_MAJOR, _CBLAS_TRANS = 101, 112
#: The self-check's record: samples, and the seed of its random input (our choice).
_CHECK_SAMPLES, _CHECK_SEED = 400, 2631


def _numpy_dgemv() -> int | None:
    """The address of ``cblas_dgemv`` (64-bit integers) in numpy's own OpenBLAS, or None."""
    folder = os.path.dirname(np.__file__)
    patterns = (os.path.join(folder + ".libs", "libscipy_openblas64_*"),
                os.path.join(folder, ".dylibs", "libscipy_openblas64_*"))
    candidates = sorted(path for pattern in patterns for path in glob.glob(pattern))
    for path in candidates:
        try:
            return ctypes.cast(ctypes.CDLL(path).scipy_cblas_dgemv64_, ctypes.c_void_p).value
        except (OSError, AttributeError):
            continue
    return None


_ADDRESS = _numpy_dgemv()
if _ADDRESS is not None:
    llvm.add_symbol(_SYMBOL, _ADDRESS)
# void cblas_dgemv(order, trans, M, N, alpha, A, lda, X, incX, beta, Y, incY)
_dgemv = types.ExternalFunction(_SYMBOL, types.void(
    types.intc, types.intc, types.int64, types.int64, types.float64, types.voidptr,
    types.int64, types.voidptr, types.int64, types.float64, types.voidptr,
    types.int64))  # fmt: skip


@numba.njit(cache=True)
def _recurrence(ad: np.ndarray, bd0: np.ndarray, bd1: np.ndarray, u: np.ndarray,
                x: np.ndarray) -> None:  # fmt: skip
    """x[i] = x[i-1] @ ad + u[i-1] * bd0 + u[i] * bd1 for i = 1 .. n-1 (x[0] given);
    ``ad`` (s, s) with unit column stride, ``bd0``, ``bd1`` (s,), ``u`` (n,), ``x`` (n, s)
    C-contiguous."""
    n, s = x.shape
    lda = ad.strides[0] // 8
    product = np.empty(s)
    for i in range(1, n):
        _dgemv(_CBLAS_ROW_MAJOR, _CBLAS_TRANS, s, s, 1.0, ad.ctypes.data, lda,
               x[i - 1].ctypes.data, 1, 0.0, product.ctypes.data, 1)  # fmt: skip
        for j in range(s):
            x[i, j] = product[j] + u[i - 1] * bd0[j] + u[i] * bd1[j]


def discretised(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, ...]:
    """lsim's (Ad, Bd0, Bd1) for ``interp=True`` and step ``dt`` (s), its code: Ad shape
    (s, s) (a view with the augmented matrix's row stride), Bd0 and Bd1 shape (1, s)."""
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    n_states, n_inputs = A.shape[0], B.shape[1]
    M = np.vstack([np.hstack([A * dt, B * dt, np.zeros((n_states, n_inputs))]),
                   np.hstack([np.zeros((n_inputs, n_states + n_inputs)), np.identity(n_inputs)]),
                   np.zeros((n_inputs, n_states + 2 * n_inputs))])  # fmt: skip
    expMT = linalg.expm(M.T)
    Ad = expMT[:n_states, :n_states]
    Bd1 = expMT[n_states + n_inputs:, :n_states]
    Bd0 = expMT[n_states:n_states + n_inputs, :n_states] - Bd1
    return Ad, Bd0, Bd1


@functools.lru_cache(maxsize=32)
def _discretised_cached(a: bytes, b: bytes, n_states: int, dt: float) -> tuple[np.ndarray, ...]:
    return discretised(np.frombuffer(a).reshape(n_states, n_states),
                       np.frombuffer(b).reshape(n_states, 1), dt)  # fmt: skip


def _parts(system: System, t: np.ndarray) -> tuple[np.ndarray, ...]:
    A, B = (np.ascontiguousarray(x, dtype=float) for x in system[:2])
    return _discretised_cached(A.tobytes(), B.tobytes(), A.shape[0], float(t[1] - t[0]))


def _output(system: System, xout: np.ndarray, u: np.ndarray) -> np.ndarray:
    """lsim's output from its states, in its words."""
    C, D = (np.asarray(x) for x in system[2:])
    return np.squeeze(xout @ C.T) + np.squeeze(u[:, np.newaxis] @ D.T)


def lsim_loop(system: System, u: np.ndarray, t: np.ndarray) -> np.ndarray:
    """lsim's output by lsim's own loop in numpy (its code, ``interp=True``), shape (n,)."""
    Ad, Bd0, Bd1 = _parts(system, t)
    U = np.asarray(u, dtype=float)[:, np.newaxis]
    xout = np.zeros((t.size, Ad.shape[0]))
    for i in range(1, t.size):
        xout[i] = xout[i - 1] @ Ad + U[i - 1] @ Bd0 + U[i] @ Bd1
    return _output(system, xout, U[:, 0])


def _compiled(system: System, u: np.ndarray, t: np.ndarray) -> np.ndarray:
    """lsim's output by the compiled loop, shape (n,)."""
    Ad, Bd0, Bd1 = _parts(system, t)
    u = np.ascontiguousarray(u, dtype=float)
    xout = np.zeros((t.size, Ad.shape[0]))
    _recurrence(Ad, np.ascontiguousarray(Bd0[0]), np.ascontiguousarray(Bd1[0]), u, xout)
    return _output(system, xout, u)


@functools.cache
def available() -> bool:
    """Whether the compiled loop is in use: numpy's BLAS found and the self-check (the
    compiled loop against `lsim_loop` on a random record, bit for bit) passed."""
    if _ADDRESS is None:
        return False
    rng = np.random.default_rng(_CHECK_SEED)
    t = np.arange(_CHECK_SAMPLES) * 1e-3
    u = np.cumsum(rng.normal(size=_CHECK_SAMPLES))
    # a third-order system in controllable canonical form (our choice of coefficients)
    system = (np.array([[-0.7, -5.0, -0.3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
              np.array([[1.0], [0.0], [0.0]]), np.array([[1.0, 2.0, 3.0]]), np.zeros((1, 1)))
    return bool(np.array_equal(_compiled(system, u, t), lsim_loop(system, u, t)))


def lsim_hold(system: System, u: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``scipy.signal.lsim(system, u, t, interp=True)``'s output, shape (n,) (unit of the
    system's output): compiled when `available`, else lsim's loop.

    ``system`` (A, B, C, D), SISO; ``t`` (s), shape (n,), n ≥ 2, uniform, ``t[0] == 0``;
    ``u`` shape (n,). A zero input gives lsim's zero-input output (zeros).
    """
    u = np.asarray(u, dtype=float)
    if not np.any(u):  # lsim's zero-input branch (its code): the state stays at rest
        xout = np.zeros((t.size, np.asarray(system[0]).shape[0]))
        return np.squeeze(xout @ np.asarray(system[2]).T)
    if not available():
        return lsim_loop(system, u, t)
    return _compiled(system, u, t)
