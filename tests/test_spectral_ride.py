"""Spectral ride: the ISO integral against the line sum, the spectral validation case, and
the command's bad input."""

from __future__ import annotations

import json

import pytest

from qcar_mj.cli import main
from qcar_mj.reference.frequency_cases import spectral_case


def test_spectral_case_passes_and_has_teeth():
    result = spectral_case()
    assert result.passed, result.details
    assert result.max_relative_error < 1e-6  # against the same window's linear steady state
    broken = spectral_case(prediction_overrides={"b_f": 0.0})  # the tyre's damping dropped
    assert not broken.passed and broken.details["max_sigmas"] > 3.0


def test_smc_has_measured_rows_only(capsys):
    assert main(["response", "quarter_car", "--iso-class", "B", "--controller", "smc",
                 "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["spectral_ride"]
    assert all(r["predicted"] is None and r["measured"] > 0 for r in rows)


@pytest.mark.parametrize("args, words", [
    (["--iso-class", "Z"], "ISO 8608 class"),
    (["--iso-class", "C", "--speed-kmh", "-3"], "speed"),
])
def test_bad_input_exits_2(capsys, args, words):
    assert main(["response", "quarter_car", *args]) == 2
    assert words in capsys.readouterr().err
