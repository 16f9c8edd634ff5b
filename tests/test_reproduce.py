"""The claims checker on constructed tables, and the whole reproduction end to end."""

import dataclasses
import json

import numpy as np
import pytest

from qcar_mj.analysis.metrics import Metrics, metric_keys
from qcar_mj.analysis.result import RunResult
from qcar_mj.analysis.trajectory import ARRAYS, Trajectory
from qcar_mj.analysis.verdict import growth_ratio
from qcar_mj.cli import main
from qcar_mj.studies.reproduce import CRITERIA, PAPER_TABLES, check_claims

SCENARIOS = ("paper-1", "paper-2", "paper-3")


def _trajectory(deflection: np.ndarray) -> Trajectory:
    t = np.linspace(0.0, 5.0, len(deflection))
    arrays = {name: np.zeros_like(t) for name in ARRAYS}
    arrays.update(t=t, zs=deflection)
    return Trajectory(**arrays)


DECAYING = _trajectory(np.exp(-np.linspace(0, 5, 501)) * np.sin(np.linspace(0, 60, 501)))
GROWING = _trajectory(np.exp(np.linspace(0, 5, 501)) * np.sin(np.linspace(0, 60, 501)))


def _metrics(scale: float, control: float) -> Metrics:
    values = dict.fromkeys(metric_keys(("fl",)), scale)
    values.update(rms_control=control, max_suspension_travel=0.05)
    return Metrics(values)


def _outcome(scale=1.0, control=100.0, trajectory=DECAYING, diverged=False, metrics=None):
    if diverged:
        trajectory = dataclasses.replace(trajectory, status="diverged at t = 3 s")
    return RunResult.of_trajectory(trajectory, metrics or _metrics(scale, control),
                                   scenario="s", controller="c", diverged=diverged)  # fmt: skip


def _paper_like():
    """Runs in which every claim of the paper holds."""
    out = {}
    for s in SCENARIOS:
        out[(s, "smc")] = _outcome(scale=1.0, control=100.0)
        out[(s, "hinf")] = _outcome(scale=2.0, control=300.0,
                                    trajectory=GROWING if s == "paper-2" else DECAYING)  # fmt: skip
    return out


def _claims(outcomes):
    return {c.key: c for c in check_claims(outcomes, SCENARIOS)}


def test_all_claims_hold_on_a_paper_like_table():
    claims = _claims(_paper_like())
    assert all(c.held for c in claims.values()), claims
    assert "24 of 24" in claims["smc_lower_errors_than_hinf"].evidence


def test_lower_errors_claim_fails_when_one_cell_is_worse():
    outcomes = _paper_like()
    worse = outcomes[("paper-3", "smc")].metrics.replace(itae_tyre=5.0)
    outcomes[("paper-3", "smc")] = _outcome(metrics=worse)
    claim = _claims(outcomes)["smc_lower_errors_than_hinf"]
    assert not claim.held and "paper-3 tyre ITAE" in claim.evidence and "23 of 24" in claim.evidence


def test_instability_claim_fails_when_hinf_keeps_stability():
    outcomes = _paper_like()
    outcomes[("paper-2", "hinf")] = _outcome(scale=2.0, control=300.0, trajectory=DECAYING)
    assert not _claims(outcomes)["hinf_unstable_under_delay"].held
    # a divergence counts as lost stability
    outcomes[("paper-2", "hinf")] = _outcome(scale=2.0, control=300.0, trajectory=DECAYING,
                                             diverged=True)  # fmt: skip
    assert _claims(outcomes)["hinf_unstable_under_delay"].held


def test_effort_and_delay_claims_fail_when_violated():
    outcomes = _paper_like()
    outcomes[("paper-1", "smc")] = _outcome(1.0, control=500.0)
    outcomes[("paper-2", "smc")] = _outcome(1.05, control=100.0)
    claims = _claims(outcomes)
    assert not claims["smc_less_control_effort"].held
    assert not claims["smc_unchanged_by_delay"].held and "5.00 %" in claims[
        "smc_unchanged_by_delay"].evidence  # fmt: skip


def test_a_huge_bounded_oscillation_has_not_kept_stability():
    big = _trajectory(2.0 * np.sin(np.linspace(0, 60, 501)))  # steady, but 2 m of travel
    outcome = _outcome(trajectory=big, metrics=_metrics(1.0, 100.0).replace(
        max_suspension_travel=2.0))  # fmt: skip
    assert outcome.growth_ratio <= 1.2
    assert not outcome.kept_stability and outcome.verdict.word == "unbounded"
    assert str(outcome.verdict) == "unbounded (travel 2 m > 0.5 m)"


def test_a_run_status_level_follows_its_stability():
    kept = _outcome(trajectory=DECAYING).verdict
    assert (kept.word, kept.level) == ("kept stability", "INFO")
    assert str(kept).startswith("kept stability (late/earlier peak deflection ratio 0.")
    growing = _outcome(trajectory=GROWING).verdict
    assert growing.level == "WARN" and str(growing).startswith("growing (late/earlier peak")
    diverged = _outcome(diverged=True).verdict
    assert (diverged.word, diverged.level) == ("diverged", "ERROR")
    assert str(diverged) == "diverged (diverged at t = 3 s)"


def test_growth_ratio():
    assert growth_ratio(DECAYING.suspension_deflection_m) < 1.0
    assert growth_ratio(GROWING.suspension_deflection_m) > 2.0
    assert growth_ratio(DECAYING.suspension_deflection_m, diverged=True) == np.inf
    assert _outcome(diverged=True).growth_ratio == np.inf


def test_window_bounds_from_the_paper_tables():
    from qcar_mj.studies.reproduce import window_bounds

    bounds = {(b["deflection"], b["controller"], b["scenario"]): b for b in window_bounds()}
    assert bounds[("suspension", "hinf", "paper-1")]["IAE²/ISE"] == pytest.approx(8.10, abs=0.01)
    assert bounds[("suspension", "hinf", "paper-2")]["ITSE/ISE"] == pytest.approx(7.45, abs=0.01)


def test_effort_is_partly_held_when_only_the_peak_is_lower():
    outcomes = _paper_like()
    for s in SCENARIOS:
        m = outcomes[(s, "smc")].metrics
        outcomes[(s, "smc")] = _outcome(metrics=m.replace(rms_control=500.0, max_control=50.0))
        h = outcomes[(s, "hinf")]
        outcomes[(s, "hinf")] = _outcome(metrics=h.metrics.replace(max_control=1000.0),
                                         trajectory=h.trajectory)  # fmt: skip
    claim = _claims(outcomes)["smc_less_control_effort"]
    assert claim.verdict == "partly held" and not claim.held


def test_claims_against_several_hinf_variants():
    outcomes = _paper_like()
    for s in SCENARIOS:
        outcomes[(s, "hinf-x")] = _outcome(scale=0.5, control=300.0)
    claims = {c.key: c for c in check_claims(outcomes, SCENARIOS, hinf_variants=("hinf", "hinf-x"))}
    assert claims["smc_lower_errors_than_hinf"].held
    assert not claims["smc_lower_errors_than_hinf_vs_hinf-x"].held


def test_paper_tables_are_transcribed():
    assert PAPER_TABLES["suspension"][("hinf", "paper-3")] == (136.72, 1.11e3, 26.796, 186.67)
    assert PAPER_TABLES["tyre"][("smc", "paper-3")] == (0.0633, 0.2411, 0.6790, 3.0848)
    assert len(CRITERIA) == 4


def test_figures_are_drawn_per_paper_figure(tmp_path):
    pytest.importorskip("matplotlib")
    from qcar_mj.studies.figures import draw_scenario_figures

    paths = draw_scenario_figures("paper-2", {"a": DECAYING, "b": GROWING}, tmp_path)
    assert [p.name for p in paths] == [
        "fig07_suspension_deflection_paper-2.png", "fig08_tyre_deflection_paper-2.png",
        "fig09_sprung_acceleration_paper-2.png", "fig10_control_force_paper-2.png",
    ]  # fmt: skip
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)


@pytest.mark.slow
def test_reproduce_end_to_end(tmp_path, capsys, monkeypatch):
    from qcar_mj.studies import figures

    # Without matplotlib the report says how to get the figures (drawing is tested above).
    monkeypatch.setattr(figures, "figures_available", lambda: False)
    out = tmp_path / "rep"
    assert main(["reproduce", "--out", str(out), "--json", "--quick"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["tables"]) == {"suspension", "tyre"}
    for deflection in ("suspension", "tyre"):
        for scenario in SCENARIOS:
            assert set(result["tables"][deflection][scenario]) == {
                "smc", "hinf", "hinf-delay", "lqr", "skyhook", "passive"}  # fmt: skip
    keys = {c["key"] for c in result["claims"]}
    assert {"smc_lower_errors_than_hinf", "hinf_unstable_under_delay", "smc_less_control_effort",
            "smc_unchanged_by_delay", "smc_finite_time_stability"} <= keys  # fmt: skip
    assert all(isinstance(c["held"], bool) for c in result["claims"])
    assert all(c["verdict"] in ("held", "not held", "partly held") for c in result["claims"])
    assert all(c["flips"] in (True, False, None) and c["range"] for c in result["claims"])
    assert "smc_more_robust_than_baselines" in keys
    assert result["window_s"] == 2.0 and result["tables_short_window"]["suspension"]
    assert {c["key"] for c in result["claims_z4_zu_sign_minus_1"]} >= {"smc_finite_time_stability"}
    assert result["claims_parameter_set_b"] and result["ranges"]["hinf_variants"]
    tyres = {c["controller"]: c for c in result["unilateral_tyre"]}
    assert set(tyres) == {"smc", "hinf", "hinf-delay", "lqr", "skyhook", "passive"}
    assert all(c["scenario"] == "paper-3" and c["unilateral"]["tyre"] == "unilateral"
               for c in tyres.values())  # fmt: skip
    assert {"smc_lower_errors_than_hinf_vs_hinf-delay",
            "hinf_unstable_under_delay_vs_hinf-delay"} <= keys  # the delay-aware design too
    report = (out / "report.md").read_text()
    assert "Table 1" in report and "Table 2" in report and "NOT held" in report
    for section in ("Why 10 s windows", "Verdict ranges", "Both z_4 signs",
                    "A second parameter set", "Scenario 3 and the linear tyre", "Automatika",
                    "The delay-aware H∞ baseline (`hinf-delay`)"):
        assert section in report
    assert "| paper-3 | smc | " in report and "not available" not in report  # the tyres
    assert 'pip install "qcar_mj[plots]"' in report
    rrd = out / "paper.rrd"
    assert 1e6 < rrd.stat().st_size < 20e6  # issue #8: 60 MB loaded for minutes
    _check_the_study_recording(rrd, result)


def _check_the_study_recording(rrd, result) -> None:
    """paper.rrd: the summary documents, a tab per scenario, every run's verdict."""
    from rrd_contents import document, read_blueprint, read_columns, status

    from qcar_mj.studies.reproduce import CONTROLLERS

    scenarios = list(dict.fromkeys(r["scenario"] for r in result["runs"]))
    assert len(scenarios) == 6  # the paper's three, nominal and with uncertainty
    columns = read_columns(rrd)
    tables = document(columns, "/summary/tables")
    assert "## Table 1" in tables and "## Table 2" in tables
    ours = result["tables"]["suspension"]["paper-3"]["hinf"]["ise"]
    assert f"| {ours:.3g} / 137 |" in tables  # ours beside the paper's 136.72
    assert "NOT held" in document(columns, "/summary/claims")
    assert "condition (14)" in document(columns, "/summary/lyapunov").lower()
    # each audit and the claims name the tab that shows their evidence
    assert "tab “paper-1: evidence”" in document(columns, "/summary/lyapunov")
    assert "“<scenario>: evidence”" in document(columns, "/summary/claims")
    for scenario in scenarios:
        for controller in CONTROLLERS:
            text, level = status(columns, f"/runs/{scenario}/{controller}")[-1]
            kept = text.startswith("kept stability (")
            assert (level == "INFO") == kept, text
            # the tables' verdict column says the same as the run's status
            word = text.split(" (")[0]
            assert f"| {scenario} {controller} | {word} |" in tables, text
    # (--quick's 2 s windows end before H∞'s growth shows: the WARN and ERROR levels are
    # checked on constructed runs, test_a_run_status_level_follows_its_stability)
    blueprint = read_blueprint(rrd)
    assert blueprint.tabs() == ["Summary", *(t for s in scenarios for t in (s, f"{s}: evidence"))]
    for scenario in scenarios:
        names = {v.name for v in blueprint.views_under(blueprint.tab(scenario))}
        assert f"{scenario}: Suspension deflection (mm)" in names
        # the evidence of the Lyapunov and limit-cycle claims: the SMC's V(t) and switches
        evidence = {v.name for v in blueprint.views_under(blueprint.tab(f"{scenario}: evidence"))}
        assert any(n.startswith(f"{scenario}: smc V (") for n in evidence), evidence
        assert any("alpha1, alpha2" in n for n in evidence), evidence


def test_range_sweeps_beside_the_runs_give_the_same_reproduction(tmp_path, monkeypatch):
    """The range sweeps in a forked child (the default) and in this process: equal JSON."""
    from qcar_mj import background
    from qcar_mj.studies.ranges import QUICK
    from qcar_mj.studies.report_text import as_json
    from qcar_mj.studies.reproduce import reproduce

    def small(folder):
        return reproduce(("paper-1", "paper-2"), ("smc", "hinf"), uncertain=False,
                         variants=False, tyres=False, window_s=1.0, short_window_s=None,
                         hinf_variants=(), ranges_dir=str(folder), range_settings=QUICK)

    assert background.fork_available()
    forked = as_json(small(tmp_path / "forked"))
    monkeypatch.setenv("QCAR_MJ_NO_FORK", "1")
    here = as_json(small(tmp_path / "here"))
    assert forked["ranges"]["hinf_variants"] and forked == here
