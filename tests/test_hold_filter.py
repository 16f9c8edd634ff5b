"""qcar_mj.analysis.hold_filter: lsim's first-order-hold response, compiled, bit for bit."""

import numpy as np
import pytest
from scipy import signal

from qcar_mj.analysis import hold_filter, iso2631


def _lsim(system, u, t):
    """scipy's lsim itself, on the matrices (A, B, C, D)."""
    return np.asarray(signal.lsim(signal.StateSpace(*system), u, t, interp=True)[1], dtype=float)


def _record(n, seed):
    rng = np.random.default_rng(seed)
    return np.arange(n) * 1e-3, np.cumsum(rng.normal(size=n))


def test_compiled_loop_is_in_use_here():
    # numpy's own OpenBLAS is found and the self-check passes on this machine's wheels
    assert hold_filter.available()


@pytest.mark.parametrize("weighting", [iso2631.W_K, iso2631.W_E], ids=["W_k", "W_e"])
@pytest.mark.parametrize("n", [2, 3, 17, 10_001])
def test_equals_lsim_bit_for_bit(weighting, n):
    system = iso2631.weighting_matrices(weighting)
    t, u = _record(n, seed=n)
    assert np.array_equal(hold_filter.lsim_hold(system, u, t), _lsim(system, u, t))


def test_other_steps_and_zero_input():
    system = iso2631.weighting_matrices(iso2631.W_K)
    for dt in (1e-4, 2e-3, 0.01):
        t = np.arange(500) * dt
        u = np.sin(2 * np.pi * 3.0 * t) + 0.1 * t
        assert np.array_equal(hold_filter.lsim_hold(system, u, t), _lsim(system, u, t))
    t = np.arange(50) * 1e-3
    assert np.array_equal(hold_filter.lsim_hold(system, np.zeros(50), t),
                          _lsim(system, np.zeros(50), t))  # fmt: skip


def test_weighted_signal_uses_it_and_keeps_lsim_numbers():
    t, u = _record(3001, seed=7)
    system = iso2631.weighting_matrices(iso2631.W_K)
    later = t + 2.0
    assert np.array_equal(iso2631.weighted_signal(iso2631.W_K, later, u),
                          _lsim(system, u, later - later[0]))  # fmt: skip


def test_a_naive_loop_would_be_caught():
    """The comparison is sensitive: a plain left-to-right sum differs from lsim (~1e-16)."""
    system = iso2631.weighting_matrices(iso2631.W_K)
    t, u = _record(2001, seed=3)
    A, B, C, D = system
    Ad, bd0, bd1 = hold_filter.discretised(A, B, t[1] - t[0])
    bd0, bd1 = bd0[0], bd1[0]
    x = np.zeros((t.size, A.shape[0]))
    for i in range(1, t.size):
        for j in range(A.shape[0]):
            total = 0.0
            for k in range(A.shape[0]):
                total += x[i - 1, k] * Ad[k, j]
            x[i, j] = total + u[i - 1] * bd0[j] + u[i] * bd1[j]
    naive = np.squeeze(x @ C.T) + u * float(D[0, 0])
    reference = _lsim(system, u, t)
    assert not np.array_equal(naive, reference)
    np.testing.assert_allclose(naive, reference, rtol=0, atol=1e-12)


def test_lsim_loop_is_lsim():
    system = iso2631.weighting_matrices(iso2631.W_K)
    t, u = _record(1001, seed=13)
    assert np.array_equal(hold_filter.lsim_loop(system, u, t), _lsim(system, u, t))


def test_weighting_matrices_are_scipys_tf2ss_cascade():
    """The sections without scipy.signal: tf2ss's matrices, bit for bit."""
    for weighting in (iso2631.W_K, iso2631.W_E):
        for num, den in iso2631._sections(weighting):
            ours = iso2631._section_matrices(num, den)
            for mine, theirs in zip(ours, signal.tf2ss(num, den), strict=True):
                assert np.array_equal(mine, theirs)
        system = iso2631.weighting_system(weighting)
        for mine, theirs in zip(iso2631.weighting_matrices(weighting),
                                (system.A, system.B, system.C, system.D), strict=True):
            assert np.array_equal(mine, theirs)


def test_metrics_do_not_import_scipy_signal():
    import subprocess
    import sys

    code = ("import sys, numpy as np; from qcar_mj.analysis import iso2631; "
            "t = np.arange(100) * 1e-3; iso2631.wk_weighted_rms(t, np.sin(t)); "
            "print('scipy.signal' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)  # fmt: skip
    assert done.stdout.strip() == "False"


def test_without_numpy_blas_it_is_lsim(monkeypatch):
    monkeypatch.setattr(hold_filter, "_ADDRESS", None)
    hold_filter.available.cache_clear()
    try:
        assert not hold_filter.available()
        system = iso2631.weighting_matrices(iso2631.W_E)
        t, u = _record(300, seed=11)
        assert np.array_equal(hold_filter.lsim_hold(system, u, t), _lsim(system, u, t))
    finally:
        hold_filter.available.cache_clear()
