"""Numbers a scenario writes as integers reach the compiled driver as floats: one
signature of the period loop whatever the file spells (an integer ``force_limit_N = 1``
typed the driver anew, 24 s of compiling on this machine, measured)."""

from __future__ import annotations

from pathlib import Path

import pytest

from qcar_mj.cli import main
from qcar_mj.sim import periods

SCENARIO = """name = "typed"
[vehicle]
model = "quarter_car"
[road]
type = "bump"
height_m = 0.1
length_m = 5.0
speed_m_per_s = 12.5
start_s = 0.0
[controller]
name = "{controller}"
[sim]
duration_s = 0.05
control_rate_hz = 1000.0
{extra}
"""


def _run(tmp_path: Path, controller: str, extra: str, capsys) -> None:
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(controller=controller, extra=extra), encoding="utf-8")
    assert main(["run", str(path), "--json", "--quiet"]) == 0, capsys.readouterr().err


@pytest.mark.parametrize("controller", ["passive", "lqr"])
def test_integers_in_the_file_compile_nothing_new(tmp_path, capsys, controller):
    _run(tmp_path, controller, "force_limit_N = 1000.0\nmax_displacement_m = 10.0", capsys)
    signatures = list(periods.run_periods.signatures)
    _run(tmp_path, controller, "force_limit_N = 1000\nmax_displacement_m = 10", capsys)
    assert list(periods.run_periods.signatures) == signatures
