"""A ninth built-in controller: registered in the catalog with its lesson, gains and law (a fixture that removes it
afterwards), it runs through run_experiment and the bench, and the tables give it a column of its own where the
paper has none ("-", and no part in rho). Nothing in the studies, the catalog's users or run_experiment needs the
set to be the paper's eight.

The toy is controller 5's row and law under number 9, its law computed in Python (kernels.law_on_pass(5, ...)):
the compiled step knows no law 9 (registry.COMPILED), so the runner steps it from Python (registry.PythonStepped),
and on the ideal plant it must do what 5 does."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.control import catalog, kernels, law, registry
from opspace_lab.control.law import Controller

NINTH = 9


class CopyOfFive(Controller):
    """Controller 9, a toy for the tests: controller 5's law, eqs. (43)-(46), under another number, computed from
    Python (the compiled step has no law 9)."""

    number = NINTH

    def command(self, q, qd, x_d, m, dt):
        if not self._was_reset:
            self.reset(q, qd)
        self.model.update(q, qd)
        return kernels.law_on_pass(5, *self.model.raw, x_d, m, self.gain_vector, q, qd)


def register_ninth(monkeypatch) -> catalog.ControllerInfo:
    """Controller 9 in the catalog (a row of its own: controller 5's gains, equations and lesson, another name),
    its lesson, and its law class registered (law.register checks it against the row); monkeypatch removes all of
    it when the test ends."""
    row = dataclasses.replace(catalog.CONTROLLERS[5], number=NINTH, name="copy_of_five",
                              label="A copy of controller 5 (a test's ninth built-in)")
    catalog.catalog(*catalog.CONTROLLERS.values(), row)  # numbers and names unique: the catalog's own check
    monkeypatch.setitem(catalog.CONTROLLERS, NINTH, row)
    monkeypatch.setitem(catalog.LESSONS, NINTH, row.lesson)
    monkeypatch.setattr(law, "_REGISTERED", dict(law._REGISTERED))
    law.register(CopyOfFive)
    monkeypatch.setitem(registry.LAWS, NINTH, CopyOfFive)
    return row


@pytest.fixture
def ninth(monkeypatch):
    return register_ninth(monkeypatch)


def test_the_ninth_is_a_built_in_while_registered_and_gone_after(monkeypatch, exact):
    with monkeypatch.context() as mp:
        row = register_ninth(mp)
        assert catalog.controller_info(9) is row and catalog.controller_info("copy_of_five") is row
        assert sorted(law.registered_laws()) == list(range(1, 10))
        ctrl = osl.make_controller(9, exact)
        assert isinstance(ctrl, registry.PythonStepped) and ctrl.info is row and 9 not in registry.COMPILED
        assert osl.paper_gains(9).as_dict() == osl.paper_gains(5).as_dict()
    assert NINTH not in catalog.CONTROLLERS and NINTH not in catalog.LESSONS
    assert sorted(law.registered_laws()) == list(range(1, 9))
    with pytest.raises(ValueError, match="unknown controller 9"):
        osl.make_controller(9, exact)


def test_a_row_the_catalog_refuses(ninth):
    with pytest.raises(ValueError, match="clashes with 5"):
        catalog.catalog(*catalog.CONTROLLERS.values(), dataclasses.replace(ninth, number=10, name="simplified_accel"))


def test_run_experiment_under_the_ninth_does_what_5_does(ninth):
    """Stepped from Python, the copy of 5 tracks as 5 does in the compiled step (ideal plant, a short run)."""
    five = osl.run_experiment("figure8_orient_slow", controller=5, duration=1.0)
    nine = osl.run_experiment("figure8_orient_slow", controller=9, duration=1.0)
    assert nine.controller == 9 and not nine.diverged and nine.settings["controller_name"] == "copy_of_five"
    np.testing.assert_allclose(nine.tau_cmd, five.tau_cmd, rtol=1e-9, atol=1e-9)
    assert nine.rms_position == pytest.approx(five.rms_position, rel=1e-9)
    assert nine.rms_orientation == pytest.approx(five.rms_orientation, rel=1e-9)


def test_bench_and_its_tables_give_the_ninth_a_column_the_paper_has_none_for(ninth):
    from opspace_lab.studies.bench import bench_json, report
    from opspace_lab.studies.family import bench
    from opspace_lab.studies.evidence import evidence
    from opspace_lab.studies.family import family_report

    rows = bench("ideal", controllers=None, tasks=["figure8_orient_slow"], seeds=[0], workers=1, progress=False)
    assert sorted(r["controller"] for r in rows) == list(range(1, 10))  # the default set: the catalog's nine
    by = {r["controller"]: r for r in rows}
    assert by[9]["rms_position_m"] == pytest.approx(by[5]["rms_position_m"], rel=1e-9)

    md = report(rows, list(range(1, 10)), "ideal")
    table1, table2 = (section.splitlines() for section in md.split("## Table")[1:])
    for lines in (table1, table2):
        head = next(line for line in lines if line.startswith("| task |"))
        assert head.split(" | ")[9] == "(9) copy_of_five"  # a ninth column
        row = next(line for line in lines if line.startswith("| Figure 8 w/ orient (slow) |"))
        cells = row.strip("|").split(" | ")
        assert cells[9].endswith("(-)") and cells[5].endswith("(*0.0166*)" if lines is table1 else "(0.0260)")
        rho_all = cells[-1].strip(" |")
        # rho over the paper's eight only: the same table without the ninth column gives the same rho
        eight = report([r for r in rows if r["controller"] != 9], list(range(1, 9)), "ideal")
        section = eight.split("## Table")[1 if lines is table1 else 2]
        assert next(line for line in section.splitlines() if line.startswith("| Figure 8 w/ orient (slow) |")
                    ).strip("|").split(" | ")[-1].strip(" |") == rho_all

    text, js = family_report(rows, "ideal")
    assert "(9)" in text and set(js["table1"]["figure8_orient_slow"]) == {str(c) for c in range(1, 10)}
    assert "9" not in js["evidence"]["table1"]["ours_over_paper"]["figure8_orient_slow"]
    measured = {"figure8_orient_slow": {c: by[c]["rms_position_m"] for c in by}}
    ev = evidence(measured)["table1"]["tasks"]["figure8_orient_slow"]
    ev8 = evidence({"figure8_orient_slow": {c: v for c, v in measured["figure8_orient_slow"].items() if c != 9}})
    assert ev["rho"] == ev8["table1"]["tasks"]["figure8_orient_slow"]["rho"]
    js = bench_json(rows, "ideal", {})
    assert 9 not in js["paper"]["table1"]["figure8_orient_slow"] and {r["controller"] for r in js["rows"]} >= {9}


def test_the_studies_that_compare_with_the_paper_leave_the_ninth_out_and_say_so(ninth):
    from opspace_lab.studies.effects import effects_table
    from opspace_lab.studies.fit_preset import fit_report, loss, paper_ran

    ran, left = paper_ran(tuple(catalog.CONTROLLERS))
    assert ran == tuple(range(1, 9)) and left == ["9"]
    found = {"task": "figure8_slow", "table": [{"level": 0.1, "loss": 0.5, "rho": 0.2,
                                                "rms_position_m": {c: 0.01 for c in ran}}],
             "chosen": 0.1, "stored": 0.15, "left_out": left}
    assert "left out (no value in the paper's Table 1): 9" in fit_report(found, None)
    with pytest.raises(KeyError):
        loss({9: 0.01})  # a fit to the paper has nothing to fit a ninth to
    result = {"tasks": ["figure8_slow"], "preset": "ideal", "effects": {"coulomb": [0.0]},
              "rows": [{"effect": "coulomb", "level": 0.0, "task": "figure8_slow", "controller": c,
                        "diverged": False, "rms_position_m": 0.001 * c} for c in catalog.CONTROLLERS]}
    lines = effects_table(result).splitlines()
    assert lines[2].endswith("| (8) | (9) |")  # a column of its own
    assert lines[-1].endswith("(8) 18.7")  # the paper's robot: its eight only


def test_the_live_lab_runs_the_ninth_beside_5_and_names_it_in_menus_and_commands(ninth):
    """A Lab of (5, 9): both arms step on one clock and the ninth's hand follows 5's (the same law); the panel's
    controller menu offers it, its lesson is its row's, and a command that names arm 0 switches that arm to 9;
    `--controllers all` is the catalog's set (nine, within MAX_ARMS or refused by name)."""
    from opspace_lab.live import commands
    from opspace_lab.live.lab import Lab
    from opspace_lab.live.laws import MAX_ARMS, parse_controllers
    from opspace_lab.server.controls import controller_choice, controller_choices

    lab = Lab(osl.load_robot(), (5, NINTH), recordings=None)
    lab.tick(540)
    a, b = lab.snapshot().arms
    assert a.t == b.t == pytest.approx(0.5) and np.abs(a.hand - b.hand).max() < 1e-9
    assert controller_choices()[-1] == controller_choice(NINTH) == "9: copy_of_five"
    assert b.status.controller == NINTH and "A copy of controller 5" in b.status.lesson
    lab.post(commands.SetController(NINTH, arm=0))
    lab.tick(10)
    assert [x.settings.controller for x in lab.arms] == [NINTH, NINTH]
    lab.stop()
    if len(catalog.CONTROLLERS) > MAX_ARMS:
        with pytest.raises(ValueError, match=f"at most {MAX_ARMS} arms"):
            parse_controllers("all")
    else:
        assert parse_controllers("all") == tuple(catalog.CONTROLLERS)
