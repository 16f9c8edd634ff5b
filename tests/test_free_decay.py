"""Free decay (issue 16, item 4): the modes identified from a released vehicle against
the analytic linear model's eigenvalues (`qcar_mj.analysis.free_decay`)."""

import json

import numpy as np
import pytest

import qcar_mj as qm
from qcar_mj.analysis.free_decay import (
    analytic_eigenvalues,
    compare_with_eigenvalues,
    identify_free_decay,
)
from qcar_mj.cli import main

#: A linear vehicle's free decay is a sum of exponentials: identified to this (relative)
#: in natural frequency and damping ratio. Measured 1e-12..1.2e-6 (RK4 at 1 ms: the
#: sampled map's eigenvalues differ from e^{λh} by O((λh)^5)); 1e-4 as the issue asks.
LINEAR_RTOL = 1e-4


def _linear_overrides(params):
    """Linear forces: no cubic term, b_e = b_c = their mean (the analytic model's slope)."""
    out = {"k_n1": 0.0}
    for c in params.corners:
        tag = "" if params.n_corners == 1 else f"_{c.name}"
        mean = 0.5 * (c.b_e + c.b_c)
        out[f"b_e{tag}"] = out[f"b_c{tag}"] = mean
    return out


def _free_decay(vehicle, initial, overrides=None, duration_s=4.0):
    scenario = qm.make_scenario(
        "decay", vehicle=vehicle, overrides=overrides, controller="passive", initial=initial,
        settings=qm.SimSettings(duration_s=duration_s, timestep_s=0.001),
    )  # fmt: skip
    return qm.run(scenario)


def _worst(rows):
    """The largest relative difference of the paired modes, and how many were paired."""
    paired = [r for r in rows if not np.isnan(r.analytic_frequency_hz)]
    worst = max(max(abs(r.frequency_relative_difference), abs(r.damping_relative_difference))
                for r in paired)  # fmt: skip
    return worst, len(paired)


@pytest.mark.parametrize(
    ("vehicle", "initial", "n_modes"),
    [
        ("quarter_car", {"heave_m": 0.05}, 2),  # body and wheel hop
        ("quarter_car", {"zu_m": 0.01}, 2),
        ("full_car", {"heave_m": 0.01}, 4),  # heave, pitch, in-phase wheel hop f and r
        ("full_car", {"roll_rad": 0.005}, 3),  # roll, anti-phase wheel hop f and r
    ],
)
def test_a_linear_vehicle_gives_the_analytic_eigenvalues(vehicle, initial, n_modes):
    params = qm.load_vehicle(vehicle).params
    result = _free_decay(vehicle, initial, _linear_overrides(params))
    decay = identify_free_decay(result)
    assert decay.residual < 1e-6  # a sum of exponentials (angles: 1e-8 of geometry)
    assert len(decay.modes) == n_modes  # the rank gap: only the excited modes
    worst, paired = _worst(compare_with_eigenvalues(decay, analytic_eigenvalues(params)))
    assert paired == n_modes and worst < LINEAR_RTOL


def test_a_heavier_sprung_mass_is_seen():
    """Teeth: the same check on a run of a 10 % heavier sprung mass fails against the
    unaltered vehicle's eigenvalues (body frequency 1/sqrt(1.1): -4.7 %)."""
    params = qm.load_vehicle("quarter_car").params
    overrides = {**_linear_overrides(params), "m_s": 1.1 * params.m_s}
    decay = identify_free_decay(_free_decay("quarter_car", {"heave_m": 0.05}, overrides))
    worst, _ = _worst(compare_with_eigenvalues(decay, analytic_eigenvalues(params)))
    assert worst > 100 * LINEAR_RTOL
    heavier = analytic_eigenvalues(params.replace(m_s=1.1 * params.m_s))
    assert _worst(compare_with_eigenvalues(decay, heavier))[0] < LINEAR_RTOL


def _bracket(params):
    """(f_n, zeta) of the linear models with b = b_c and b = b_e at every corner."""
    out = []
    for which in ("b_c", "b_e"):
        values = {}
        for c in params.corners:
            tag = "" if params.n_corners == 1 else f"_{c.name}"
            values[f"b_e{tag}"] = values[f"b_c{tag}"] = getattr(c, which)
        lam = analytic_eigenvalues(params.replace(**values))
        out.append((np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam)))
    return out


@pytest.mark.parametrize(
    ("scenario", "bracketed"),
    [
        ("quarter-free-decay", 2),  # body and wheel hop
        ("full-free-decay-roll", 3),  # heave, roll, pitch (the damper couples them in)
    ],
)
def test_the_bundled_nonlinear_car_lies_between_its_damper_slopes(scenario, bracketed):
    """The bundled damper has b_e in extension and b_c in compression: the identified
    modes lie between the linear models with b_c and with b_e everywhere (the first
    harmonic of a bilinear damper is the mean slope), and the chassis modes stay within
    0.2 % of the analytic (mean-slope) frequency and 0.5 % of its damping ratio
    (measured: 6e-4, 1e-3). The full car's wheel hops are not bounded here: they come in
    close pairs (10.19/10.33 Hz, 13.09/13.20 Hz) that the switching damper couples
    (docs/free_decay.md)."""
    result = qm.run(scenario)
    params = result.plant_params
    lam = analytic_eigenvalues(params)
    (f_c, z_c), (f_e, z_e) = _bracket(params)
    rows = compare_with_eigenvalues(identify_free_decay(result), lam)
    inside = 0
    for row in rows:
        if np.isnan(row.analytic_frequency_hz) or (params.n_corners > 1
                                                   and row.analytic_frequency_hz > 5.0):
            continue
        j = int(np.argmin(np.abs(np.abs(lam) / (2 * np.pi) - row.analytic_frequency_hz)))
        f, z = row.mode.frequency_hz, row.mode.damping_ratio
        assert min(f_c[j], f_e[j]) <= f <= max(f_c[j], f_e[j]), row
        assert min(z_c[j], z_e[j]) <= z <= max(z_c[j], z_e[j]), row
        if row.analytic_frequency_hz < 5.0:
            assert abs(row.frequency_relative_difference) < 2e-3, row
            assert abs(row.damping_relative_difference) < 5e-3, row
        inside += 1
    assert inside == bracketed


def test_the_damper_makes_no_amplitude_dependence():
    """The piecewise damper is homogeneous (F(a v) = a F(v)) and the cubic term is
    3 k_n1 d^2 = 30 N/m at 10 cm against k_s1 = 18000 N/m: the modes of a 1 cm and a
    10 cm release agree to 1e-3 (the asymmetry's effect does not scale away with the
    amplitude: it is the same at every amplitude)."""
    small = identify_free_decay(_free_decay("quarter_car", {"heave_m": 0.01}))
    large = identify_free_decay(_free_decay("quarter_car", {"heave_m": 0.10}))
    lam = analytic_eigenvalues(qm.load_vehicle("quarter_car").params)
    pairs = [[r for r in compare_with_eigenvalues(d, lam) if not np.isnan(r.analytic_frequency_hz)]
             for d in (small, large)]  # fmt: skip
    assert len(pairs[0]) == len(pairs[1]) == 2
    for a, b in zip(*pairs, strict=True):
        assert a.mode.frequency_hz == pytest.approx(b.mode.frequency_hz, rel=1e-3)
        assert a.mode.damping_ratio == pytest.approx(b.mode.damping_ratio, rel=1e-3)


def test_a_run_that_is_not_a_free_decay_is_refused():
    with pytest.raises(qm.InputError, match="not a free decay: the road moves"):
        identify_free_decay(qm.run(qm.make_scenario(
            "bump", road=qm.BumpRoad(0.01, 5.0, 12.5), controller="passive",
            settings=qm.SimSettings(duration_s=0.5))))  # fmt: skip
    with pytest.raises(qm.InputError, match="no coordinate moves"):
        identify_free_decay(_free_decay("quarter_car", {}, duration_s=0.5))
    with pytest.raises(qm.InputError, match="unknown coordinate 'roll'"):
        identify_free_decay(_free_decay("quarter_car", {"heave_m": 0.01}, duration_s=0.5),
                            coordinates=["roll"])  # fmt: skip


def test_the_decay_command(capsys):
    assert main(["decay", "quarter-free-decay", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scenario"] == "quarter-free-decay" and out["initial_state"]["heave_m"] == 0.05
    body = max(out["modes"], key=lambda m: m["energy_share"])
    assert body["coordinate"] == "heave" and body["analytic_frequency_hz"] == pytest.approx(
        0.8497, abs=1e-4)  # fmt: skip
    assert abs(body["frequency_relative_difference"]) < 2e-3
    assert main(["decay", "paper-1"]) == 2  # starts at rest
    assert "[initial]" in capsys.readouterr().err
