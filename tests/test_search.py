"""The compiled bisection and the in-place sort of `qcar_mj.inputs.search`."""

import bisect

import numpy as np
import pytest

from qcar_mj.inputs.search import bisect_left, bisect_right, sort_in_place


@pytest.mark.parametrize("seed", range(5))
def test_bisection_is_pythons_on_a_sub_range(seed):
    rng = np.random.default_rng(seed)
    a = np.sort(rng.integers(0, 6, size=12).astype(float))  # repeats on purpose
    for x in [*rng.uniform(-1.0, 7.0, size=20), *a, np.nan]:
        for lo, hi in [(0, a.size), (3, 9), (5, 5)]:
            assert bisect_right(a, lo, hi, x) == bisect.bisect_right(a, x, lo, hi)
            assert bisect_left(a, lo, hi, x) == bisect.bisect_left(a, x, lo, hi)


@pytest.mark.parametrize("seed", range(5))
def test_sort_in_place_sorts_only_its_range(seed):
    rng = np.random.default_rng(seed)
    values = np.round(rng.uniform(0.0, 1.0, size=30), 1)  # repeats on purpose
    for lo, hi in [(0, 30), (4, 17), (9, 10), (12, 12)]:
        a = values.copy()
        sort_in_place(a, lo, hi)
        np.testing.assert_array_equal(a[lo:hi], np.sort(values[lo:hi]))
        np.testing.assert_array_equal(a[:lo], values[:lo])
        np.testing.assert_array_equal(a[hi:], values[hi:])
