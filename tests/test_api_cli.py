"""The public API resolves, and the command line runs and reports errors clearly."""

import json

import opspace_lab as osl
from opspace_lab.cli import main


def test_all_names_resolve():
    for name in osl.__all__:
        assert getattr(osl, name) is not None


def test_run_prints_json(capsys):
    assert main(["run", "--task", "step", "--controller", "gauss", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["controller"] == 6 and out["task"] == "step" and not out["diverged"]
    assert 0.005 < out["rms_position_m"] < 0.02
    assert out["settings"]["gains"]["Kp"] == [50.0, 50.0, 50.0]


def test_run_prints_text(capsys):
    assert main(["run", "--task", "figure8_orient_fast", "--controller", "5", "--gains", "low"]) == 0
    out = capsys.readouterr().out
    assert "RMS position error" in out and "RMS orientation error" in out


def test_bad_controller_exits_2_with_message(capsys):
    assert main(["run", "--task", "step", "--controller", "11"]) == 2
    assert "unknown controller 11; allowed: 1 (velocity_integrated)" in capsys.readouterr().err
