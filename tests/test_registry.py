"""One place per controller: the catalog row (number, name, label, family, equations, gains, lesson) is checked
when it is built, so a row without a lesson fails at import; each law class registers against its row; LAWS,
LESSONS, paper_gains and the README's table are derived from the rows; the table of names stays light."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.control import catalog as C
from opspace_lab.control import kernels, law
from opspace_lab.control.registry import LAWS

ROW5 = C.CONTROLLERS[5]


def _row(**changes) -> dict:
    """Controller 5's row as keyword arguments, with changes."""
    return {**{f.name: getattr(ROW5, f.name) for f in dataclasses.fields(ROW5)}, **changes}


@pytest.mark.parametrize("missing", ["does", "tries", "gains"])
def test_a_row_without_its_lesson_or_gains_is_refused_when_built(missing):
    """What happens at import of control.catalog, whose rows are built there: ValueError naming the field."""
    kwargs = _row()
    del kwargs[missing]
    with pytest.raises(ValueError, match=rf"controller 5 \('simplified_accel'\): {missing} must be"):
        C.ControllerInfo(**kwargs)


@pytest.mark.parametrize("field, value, message", [
    ("number", 0, "number must be an int >= 1"),
    ("name", "Simplified Accel", "name must be a lower-case identifier"),
    ("label", " ", "label must be the paper's name"),
    ("family", "impedance", "family must be one of velocity, acceleration, force"),
    ("equations", "(43)-(46)", "equations must be the paper's equations"),
    ("does", "A torque null space, as the paper recommends.", "does must be a sentence that names its equations"),
    ("gains", C.PaperGains(50.0, float("nan"), "torque"), r"gains.Ko must be a finite number > 0"),
    ("gains", C.PaperGains(50.0, 1000.0, "joint"), "gains.null_space must be one of velocity, torque, acceleration"),
])
def test_a_malformed_row_is_refused_naming_the_field(field, value, message):
    with pytest.raises(ValueError, match=message):
        C.ControllerInfo(**_row(**{field: value}))


def test_the_catalog_refuses_a_second_row_with_a_number_or_name():
    C.catalog(ROW5, C.CONTROLLERS[6])  # distinct: fine
    for clash in (_row(name="other_name"), _row(number=9)):
        with pytest.raises(ValueError, match="numbers and names must be unique"):
            C.catalog(ROW5, C.ControllerInfo(**clash))


def test_every_row_has_exactly_one_law_and_the_law_its_row():
    assert sorted(LAWS) == sorted(C.CONTROLLERS) == list(range(1, 9))
    for number, cls in LAWS.items():
        info = C.CONTROLLERS[number]
        assert cls.number == number and info.equations in cls.__doc__
        assert (cls.command is law.Controller.command) == (number in kernels.SHARED_PASS)


def _law(number, doc, **attrs):
    return type("Trial", (law.Controller,), {"number": number, "__doc__": doc, **attrs})


def test_register_refuses_a_law_that_does_not_match_a_row():
    with pytest.raises(ValueError, match="number 9 has no catalog row"):
        law.register(_law(9, "Controller 9, eqs. (1)-(2)."))
    with pytest.raises(ValueError, match=r"must name 'Controller 5' and cite .*'eqs. \(43\)-\(46\)'"):
        law.register(_law(5, "Controller 5, eq. (44)."))
    with pytest.raises(ValueError, match="controller 2 is not one kernels.law_on_pass computes"):
        law.register(_law(2, "Controller 2, eqs. (10)-(12), (23)."))
    with pytest.raises(ValueError, match="controller 5 is already SimplifiedAcceleration"):
        law.register(_law(5, "Controller 5, eqs. (43)-(46)."))
    with pytest.raises(ValueError, match="register takes a Controller subclass"):
        law.register(object)
    assert law.registered_laws() == LAWS  # nothing refused was filed


def test_a_row_without_a_law_is_refused(monkeypatch):
    monkeypatch.delitem(law._REGISTERED, 7)
    with pytest.raises(ValueError, match=r"controllers \[7\] have a catalog row but no registered law class"):
        law.registered_laws()


def test_lessons_and_gains_are_the_rows(robot):
    assert C.LESSONS == {n: (i.does, i.tries) for n, i in C.CONTROLLERS.items()}
    for number, info in C.CONTROLLERS.items():
        alpha, Kqd = C.NULL_SPACES[info.gains.null_space][:2]
        for setting, scale in (("high", 1.0), ("low", 0.5)):
            g = osl.paper_gains(number, setting, robot)
            np.testing.assert_array_equal(g.Kp, info.gains.Kp * scale)
            np.testing.assert_array_equal(g.Ko, info.gains.Ko * scale)
            damped = info.family != "velocity"
            np.testing.assert_array_equal(g.Kd, np.sqrt(info.gains.Kp * scale) if damped else 0.0)
            np.testing.assert_array_equal(g.Kqd, robot.joint_kd if Kqd is None else Kqd)
            np.testing.assert_array_equal(g.KN, info.gains.KN)
            assert g.alpha == alpha


def test_the_readme_table_has_a_row_per_controller():
    lines = C.table_markdown().splitlines()
    assert len(lines) == 2 + len(C.CONTROLLERS)
    for line, info in zip(lines[2:], C.CONTROLLERS.values()):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[:4] == [str(info.number), f"`{info.name}`", info.label, info.equations.removeprefix("eqs. ")]
        assert f"Kp = {info.gains.Kp:g}" in cells[4]


def test_the_table_of_names_is_light():
    """cli.py imports control.catalog at start: it must not load numpy, numba or pinocchio."""
    code = ("import sys, opspace_lab.control.catalog as c; assert len(c.CONTROLLERS) == 8; "
            "print(sorted(m for m in ('numpy', 'numba', 'pinocchio', 'mujoco') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
