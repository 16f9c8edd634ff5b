"""Tests of the delay-aware H∞ design (qcar_mj.controllers.hinf_delay) and of the H∞
delay-margin table (qcar_mj.controllers.hinf_margins)."""

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from qcar_mj.controllers import make_controller
from qcar_mj.controllers.base import Measurement
from qcar_mj.controllers.delay_margin import (
    DynamicStateFeedback,
    delay_margin,
    delayed_closed_loop_poles,
    delayed_dynamic_closed_loop_poles,
    dynamic_delay_margin,
    pade_delay,
)
from qcar_mj.controllers.hinf import design_hinf
from qcar_mj.controllers.hinf_delay import (
    DelayAwareHInfinityController,
    design_hinf_delay,
    zoh_pade_step,
)
from qcar_mj.controllers.hinf_margins import (
    ISSUE_DESIGN_B_F_N_S_PER_M,
    ISSUE_PLANT_M_S_KG,
    ISSUE_SUBOPTIMALITIES,
    hinf_delay_margin,
    hinf_margin_table,
)
from qcar_mj.controllers.registry import entry, law_of
from qcar_mj.errors import InputError
from qcar_mj.experiment import run_scenario
from qcar_mj.inputs.delay import ConstantDelay, NoDelay, SinusoidalDelay
from qcar_mj.scenarios import load_scenario
from qcar_mj.vehicle.params import QuarterCarParams

#: Scenario 2's delay h(t) = 15 + 10 sin(pi t) ms: its peak (s).
PAPER_2_PEAK_DELAY_S = 0.025


@pytest.fixture(scope="module")
def paper2_controller() -> DelayAwareHInfinityController:
    scenario = load_scenario("paper-2")
    c = make_controller("hinf-delay", scenario.nominal_params(), scenario.delay_estimates, {})
    assert isinstance(c, DelayAwareHInfinityController)
    return c


def test_default_h_max_is_the_scenarios_peak_delay(paper2_controller):
    design = paper2_controller.design
    assert design.h_max_s == PAPER_2_PEAK_DELAY_S
    assert design.pade_order == 2
    assert design.K_xi.shape == (1, 2)
    # per-corner estimates: the largest bound
    c = make_controller("hinf-delay", QuarterCarParams(), [ConstantDelay(0.01)], {})
    assert c.design.h_max_s == 0.01


def test_delay_margin_covers_scenario_2s_peak_delay(paper2_controller):
    margin = paper2_controller.delay_margin()
    assert margin.stable_without_delay
    assert margin.delay_s >= PAPER_2_PEAK_DELAY_S
    # the number this repository reports (README): 67.1 ms
    assert margin.delay_s == pytest.approx(0.0671, abs=5e-4)


def test_delay_margin_is_confirmed_by_the_pade_closed_loop(paper2_controller):
    """Independent check: the true delay by an 8th-order Padé approximant, the
    controller's own dynamics as they are, eigenvalues of the whole loop."""
    d = paper2_controller.design
    A, B, c = d.model.A, d.model.B_u, d.controller
    tau = d.delay_margin.delay_s
    for delay in (0.0, 0.5 * PAPER_2_PEAK_DELAY_S, PAPER_2_PEAK_DELAY_S, 0.97 * tau):
        assert np.all(delayed_dynamic_closed_loop_poles(A, B, c, delay).real < 0.0), delay
    assert np.any(delayed_dynamic_closed_loop_poles(A, B, c, 1.03 * tau).real > 0.0)


def test_dynamic_margin_of_a_static_law_is_the_static_margin():
    design = design_hinf(QuarterCarParams())
    m = design.model
    static = DynamicStateFeedback(np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((1, 0)), design.K)
    dynamic = dynamic_delay_margin(m.A, m.B_u, static)
    assert dynamic.delay_s == pytest.approx(design.delay_margin.delay_s, rel=1e-9)
    poles = delayed_dynamic_closed_loop_poles(m.A, m.B_u, static, 0.02)
    ref = delayed_closed_loop_poles(m.A, m.B_u, design.K, 0.02)
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(ref), rtol=1e-9)


@pytest.mark.parametrize("h_design_s", [0.0, 0.001])
def test_a_design_for_too_small_a_delay_fails_the_margin_check(h_design_s):
    """Teeth: the delay-free design (13.5 ms) and one designed for 1 ms do not reach
    scenario 2's 25 ms, so the check above discriminates."""
    design = design_hinf_delay(QuarterCarParams(), h_design_s)
    assert design.delay_margin.stable_without_delay
    assert design.delay_margin.delay_s < PAPER_2_PEAK_DELAY_S


def test_h_max_zero_is_the_delay_free_hinf_design():
    free = design_hinf(QuarterCarParams())
    c = make_controller("hinf-delay", QuarterCarParams(), NoDelay(), {})
    assert np.array_equal(c.K_x, free.K)
    assert c.K_xi.shape == (1, 0)
    assert c.internal_names == ()
    assert c.delay_margin().delay_s == free.delay_margin.delay_s


def test_augmented_plant_applies_the_pade_delay():
    """The augmented model's transfer from command to outputs is the plant's times the
    Padé approximant, at any frequency (the augmentation is the delay model, nothing
    else); the similarity scaling of the Padé states does not change it."""
    d = design_hinf_delay(QuarterCarParams(), 0.025)
    p, m = d.plant, d.model
    A_p, B_p, C_p, D_p = pade_delay(0.025, 2)
    C_e_free = p.C_e[:, : m.n_states]
    D_e_free = p.D_e @ np.linalg.inv(np.kron(np.eye(1), D_p))
    for w in (0.3, 10.0, 60.0, 500.0):
        s = 1j * w
        pade = (C_p @ np.linalg.solve(s * np.eye(2) - A_p, B_p) + D_p)[0, 0]
        aug = p.C_e @ np.linalg.solve(s * np.eye(p.A.shape[0]) - p.A, p.B_u) + p.D_e
        free = C_e_free @ np.linalg.solve(s * np.eye(m.n_states) - m.A, m.B_u) + D_e_free
        np.testing.assert_allclose(aug, free * pade, rtol=1e-9, atol=1e-12)
        assert abs(pade) == pytest.approx(1.0, rel=1e-12)  # all-pass


def test_pade_order_two_is_converged_and_one_is_not():
    margins = {n: design_hinf_delay(QuarterCarParams(), 0.025, pade_order=n).delay_margin.delay_s
               for n in (1, 2, 3)}  # fmt: skip
    assert margins[2] == pytest.approx(margins[3], rel=0.01)
    assert abs(margins[1] - margins[3]) > 0.1 * margins[3]


def _measurements(n: int, seed: int = 3):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.5e-3, 2e-3, n))  # uneven instants
    return t, rng.normal(scale=[0.02, 0.4, 0.002, 0.4, 0.01], size=(n, 5))


def test_pade_states_are_the_pade_model_run_on_the_commands(paper2_controller):
    """An independent integration (solve_ivp) of the Padé model driven by the commands
    the controller returned, held between instants, gives the controller's ξ and u."""
    c = paper2_controller
    c.reset()
    times, values = _measurements(40)
    us, estimates = [], []
    for t, (zs, zs_dot, zu, zu_dot, zr) in zip(times, values, strict=True):
        us.append(float(c(Measurement.quarter_car(t, zs, zs_dot, zu, zu_dot, zr, 0.0), None)[0]))
        estimates.append(float(c.internals()[0, 0]))
    p = c.design.plant
    xi = np.zeros(2)
    for k, t in enumerate(times):
        if k:
            u_held = us[k - 1]
            sol = solve_ivp(lambda _t, y, u=u_held: p.A_p @ y + p.B_p[:, 0] * u,
                            (times[k - 1], t), xi, rtol=1e-12,
                            atol=1e-12 * max(1.0, abs(u_held)), method="DOP853")  # fmt: skip
            xi = sol.y[:, -1]
        zs, zs_dot, zu, zu_dot, zr = values[k]
        x = np.array([zs - zu, zu - zr, zs_dot, zu_dot])
        u_ref = float(c.K_x[0] @ x + c.K_xi[0] @ xi)
        assert us[k] == pytest.approx(u_ref, rel=1e-7, abs=1e-6), k
        assert estimates[k] == pytest.approx(float(p.C_p[0] @ xi + p.D_p[0, 0] * us[k]),
                                             rel=1e-7, abs=1e-6)  # fmt: skip
    # reset forgets the states: the same inputs give the same outputs
    c.reset()
    again = [float(c(Measurement.quarter_car(t, *v[:4], v[4], 0.0), None)[0])
             for t, v in zip(times, values, strict=True)]  # fmt: skip
    assert again == us


def test_zoh_step_is_exact_for_a_held_input():
    A_p, B_p, _, _ = pade_delay(0.02, 2)
    phi, gamma = zoh_pade_step(A_p, B_p, 1e-3)
    sol = solve_ivp(lambda _t, y: A_p @ y + B_p[:, 0] * 3.0, (0, 1e-3), [0.5, -0.2],
                    rtol=1e-13, atol=1e-14, method="DOP853")  # fmt: skip
    np.testing.assert_allclose(phi @ [0.5, -0.2] + gamma * 3.0, sol.y[:, -1], rtol=1e-9)


@pytest.mark.parametrize("scenario", ["half-bump", "full-bump"])
def test_several_corners_design_and_margin(scenario):
    s = load_scenario(scenario)
    c = make_controller("hinf-delay", s.nominal_params(), s.delay_estimates,
                        {"h_max_s": PAPER_2_PEAK_DELAY_S})  # fmt: skip
    n_c = s.nominal_params().n_corners
    assert c.K_x.shape[0] == n_c and c.K_xi.shape == (n_c, 2 * n_c)
    d = c.design
    assert d.gamma_optimal >= d.gamma_optimal_delay_free * (1 - 1e-5)
    assert d.delay_margin.delay_s >= PAPER_2_PEAK_DELAY_S
    A, B = d.model.A, d.model.B_u
    assert np.all(delayed_dynamic_closed_loop_poles(A, B, d.controller,
                                                    PAPER_2_PEAK_DELAY_S).real < 0)  # fmt: skip
    json.dumps(c.describe())


@pytest.mark.parametrize(
    ("options", "needle"),
    [
        ({"h_max_s": -0.01}, "'h_max_s'"),
        ({"h_max_s": "25ms"}, "'h_max_s'"),
        ({"h_max_s": math.inf}, "'h_max_s'"),
        ({"pade_order": 0}, "'pade_order'"),
        ({"pade_order": 1.5}, "'pade_order'"),
        ({"pade_order": 7}, "'pade_order'"),
        ({"pade_order": True}, "'pade_order'"),
        ({"suboptimality": 1.0}, "'suboptimality'"),
        ({"suboptimality": "x"}, "'suboptimality'"),
        ({"travel_limit_m": -1.0}, "travel_limit_m"),
        ({"gain": [1, 2, 3, 4]}, "'gain'"),
    ],
)
def test_registry_refuses_bad_options_by_name(options, needle):
    with pytest.raises(InputError, match=needle) as info:
        make_controller("hinf-delay", QuarterCarParams(), NoDelay(), options)
    assert "hinf-delay" in str(info.value)


def test_registry_options_reach_the_design():
    c = make_controller("hinf-delay", QuarterCarParams(), SinusoidalDelay(0.015, 0.01, 0.5),
                        {"h_max_s": 0.03, "pade_order": 3, "suboptimality": 1.2,
                         "travel_limit_m": 0.1})  # fmt: skip
    d = c.design
    assert (d.h_max_s, d.pade_order, d.limits.travel_m) == (0.03, 3, 0.1)
    assert d.gamma_design == pytest.approx(1.2 * d.gamma_optimal, rel=1e-12)


def test_no_compiled_law(paper2_controller):
    """The batch engine refuses it (the exact driver runs it: the paper-2 runs below)."""
    assert law_of(paper2_controller, 1, 1) is None
    assert "dynamic law" in entry("hinf-delay").no_law_reason


@pytest.fixture(scope="module")
def paper2_runs():
    s = load_scenario("paper-2")
    return {name: run_scenario(s, name) for name in ("hinf-delay", "hinf")}


def test_paper_2_delay_aware_design_stays_stable_where_hinf_does_not(paper2_runs):
    """On the nonlinear MuJoCo plant with scenario 2's time-varying delay: the delay-free
    design's oscillation grows (its margin 13.5 ms < 25 ms), the delay-aware one's dies
    out after the bump."""
    aware, free = paper2_runs["hinf-delay"], paper2_runs["hinf"]
    assert aware.status == "completed" and free.status == "completed"
    for run in (aware, free):
        assert run.trajectory.internals.keys() >= (
            {"pade_applied_force"} if run is aware else set()
        )
    t = aware.trajectory.t
    late = t > 4.0  # the bump is over by 1 s

    def defl(run) -> np.ndarray:
        return np.abs(run.trajectory.suspension_deflection_m.reshape(len(t), -1))

    assert np.max(defl(aware)[late]) < 1e-6  # m: decayed (3e-11 m over 4-5 s)
    assert np.max(defl(free)[late]) > 0.05  # m: grown (0.13 m over 4-5 s)
    assert aware.metrics.as_dict()["ise_tyre"] < 0.1 * free.metrics.as_dict()["ise_tyre"]


# ----------------------------------------------------------------- the margin table


def test_margin_of_the_default_design_is_hinfs_own():
    case = hinf_delay_margin(1.05, 1000.0, 600.0)
    assert case.delay_margin_s == design_hinf(QuarterCarParams()).delay_margin.delay_s
    assert case.delay_margin_s < PAPER_2_PEAK_DELAY_S
    json.dumps(case.as_dict())


def test_margin_cases_of_the_audit():
    """The audit's numbers: 83 ms at 1.2 γ_opt, 150 ms with b_f = 0 in the design."""
    assert hinf_delay_margin(1.2, 1000.0, 600.0).delay_margin_s == pytest.approx(0.0831, abs=5e-4)
    assert hinf_delay_margin(1.05, 0.0, 600.0).delay_margin_s == pytest.approx(0.1496, abs=5e-4)


def test_margin_depends_on_the_plant_mass_not_the_design():
    a, b = hinf_delay_margin(1.05, 1000.0, 600.0), hinf_delay_margin(1.05, 1000.0, 700.0)
    assert a.gamma_optimal == b.gamma_optimal  # the same design
    assert a.delay_margin_s != b.delay_margin_s


def test_margin_table_layout_and_delay_aware_rows():
    rows = hinf_margin_table(suboptimalities=(1.01,), h_max_s=PAPER_2_PEAK_DELAY_S,
                             design_b_f_N_s_per_m=(1000.0,))  # fmt: skip
    assert [r.plant_m_s_kg for r in rows] == list(ISSUE_PLANT_M_S_KG)
    assert all(r.delay_margin_s >= PAPER_2_PEAK_DELAY_S for r in rows)
    assert all(r.h_max_s == PAPER_2_PEAK_DELAY_S for r in rows)
    assert len(ISSUE_SUBOPTIMALITIES) * len(ISSUE_DESIGN_B_F_N_S_PER_M) == 10
    one = hinf_delay_margin(1.01, 1000.0, 650.0, h_max_s=PAPER_2_PEAK_DELAY_S)
    assert dataclasses.astuple(one) == dataclasses.astuple(rows[1])


def test_static_margin_unchanged_by_the_generic_search():
    """delay_margin is _margin_of_loop on the same eigenvalues: a known loop's value."""
    k = 2.0
    margin = delay_margin(np.array([[-1.0]]), np.array([[1.0]]), np.array([-k]))
    w = math.sqrt(k**2 - 1.0)
    assert margin.delay_s == pytest.approx((math.pi - math.atan(w)) / w, rel=1e-10)
