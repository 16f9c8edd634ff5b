"""Designs made once per process (`qcar_mj.controllers.design_cache`)."""

import numpy as np

from qcar_mj.controllers.design_cache import remembered
from qcar_mj.controllers.hinf import design_hinf
from qcar_mj.controllers.lqr import design_lqr
from qcar_mj.vehicle.params import QuarterCarParams


def test_a_design_asked_again_is_a_copy_of_the_first_bit_for_bit():
    """The second design of the same vehicle is not designed again, equals a fresh design
    (the undecorated function) exactly, and is the caller's own copy."""
    nominal = QuarterCarParams(m_s=611.0)  # a vehicle no other test designs on
    before = design_hinf.cache_info().hits
    first = design_hinf(nominal, None, 1.07)
    first.K[0, 0] = 1e9  # changing one copy changes no other
    second = design_hinf(nominal, None, 1.07)
    assert design_hinf.cache_info().hits == before + 1
    fresh = design_hinf.__wrapped__(nominal, None, 1.07)
    assert np.array_equal(second.K, fresh.K) and second.K[0, 0] != 1e9
    assert second.gamma_design == fresh.gamma_design
    assert second.delay_margin == fresh.delay_margin
    other = design_hinf(QuarterCarParams(m_s=612.0), None, 1.07)
    assert not np.array_equal(other.K, fresh.K)
    lqr = design_lqr(nominal)
    assert np.array_equal(lqr.K, design_lqr.__wrapped__(nominal).K)


def test_unhashable_arguments_design_anew():
    calls = []

    @remembered
    def design(values):
        calls.append(1)
        return [sum(values)]

    assert design((1.0, 2.0)) == design((1.0, 2.0)) == [3.0]
    assert len(calls) == 1
    assert design([1.0, 2.0]) == design([1.0, 2.0]) == [3.0]
    assert len(calls) == 3
