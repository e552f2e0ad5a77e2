"""Lessons (issue 26): every lesson's claims hold when it runs on the lab's own Lab in sim time, the lecturer's
guide is what the definitions and that run give, and a claim can fail."""

from pathlib import Path

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.cli import main
from opspace_lab.lessons import LESSONS, get_lesson
from opspace_lab.lessons.guide import guide_markdown
from opspace_lab.lessons.model import Action, Choices, Claim, Step, first, if_claims, measure, most, ratio, worst
from opspace_lab.lessons.runner import StepResult, run_lesson
from opspace_lab.live.commands import EVERY_ARM, Push
from opspace_lab.live.lab import Lab

GUIDE = Path(__file__).resolve().parent.parent / "docs" / "lessons.md"


@pytest.fixture(scope="module")
def measured():
    robot = osl.load_robot()
    return {lesson.name: run_lesson(lesson, robot, out=lambda _: None) for lesson in LESSONS}


def test_every_claim_of_every_lesson_holds(measured):
    assert len(LESSONS) >= 8
    failed = [(name, c.text, c.value) for name, steps in measured.items() for step in steps for c in step
              if not c.holds]
    assert not failed, failed
    assert all(np.isfinite(c.value) for steps in measured.values() for step in steps for c in step)


ROOM = 0.10  # issue 39, item 5: every claim holds at least 10 % beyond its bound


def room(c) -> float:
    """How far a measured claim is beyond its bound, relative: value / bound - 1 for '>', bound / value - 1 for '<'."""
    if c.op == ">":
        return c.value / c.bound - 1
    return float("inf") if c.value <= 0 else c.bound / c.value - 1


def test_every_claim_holds_with_ten_percent_room(measured):
    """A claim at its bound holds by chance and the next change breaks it: each measured value is at least 10 %
    beyond its bound ('>': value >= 1.1 bound; '<': value <= bound / 1.1). Before issue 39, coupled_gains' 4 was
    20.02 mm against 20 and integrator_windup's 1 was 1.11 against 1.08."""
    tight = [(name, c.text, c.value, c.op, c.bound) for name, steps in measured.items() for step in steps
             for c in step if not room(c) >= ROOM]
    assert not tight, tight


def _second_order_mean_offset(kp: float, kd: float, step: float = 0.05, duration: float = 0.5) -> float:
    """[mm] the mean |e| over `duration` of e'' + kd e' + kp e = 0 from e(0) = step, e'(0) = 0 (closed form)."""
    r1, r2 = np.roots([1.0, kd, kp]).astype(complex)
    t = np.linspace(0.0, duration, 200_001)
    e = step * (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r2 - r1)
    return 1000 * float(np.abs(e.real).mean())


def test_coupled_gains_4_settles_as_its_closed_form_says(measured):
    """Controller 4 on the ideal plant is e'' + Kd e' + Kp e = 0 in task space (eq. (41)): its mean offset in the
    half second after the 50 mm step is the closed form's within 2 %, 20.1 mm at the paper's Kp 50, Kd 7.07 and
    14.1 mm at Kp 200, Kd 28.28. So the claims' bound of 18 mm is 10 % from each (before: 20 mm, the value itself)."""
    paper, raised = measured["coupled_gains"][0][1], measured["coupled_gains"][1][1]
    assert paper.value == pytest.approx(_second_order_mean_offset(50.0, np.sqrt(50.0)), rel=0.02)
    assert raised.value == pytest.approx(_second_order_mean_offset(200.0, 28.28), rel=0.02)
    assert _second_order_mean_offset(50.0, np.sqrt(50.0)) == pytest.approx(20.07, abs=0.01)


def test_the_guide_is_generated_from_the_definitions(measured):
    """Regenerate with: opspace-lab lesson guide -o docs/lessons.md"""
    assert GUIDE.read_text() == guide_markdown(LESSONS, measured)


def _series(elbow_offset: float):
    t = np.arange(0, 2.0, 0.001)
    z = np.zeros((len(t), 3))
    return {"t": t, "p": z, "p_target": z + [0.001, 0, 0], "elbow": z + [elbow_offset, 0, 0]}


def test_a_step_gives_each_arm_its_own_gains_headless_and_live():
    """coupled_gains step 2 sets Kp 40 on 2 and Kp 200, Kd 28.28 on 4: the headless run (commands posted in one
    tick, each naming its arm) and the live course (the browser's) give each arm its own gains; posted as the
    selected arm's gains, the two Kp's coalesced and 2 ran at its paper's Kp 10."""
    from opspace_lab.lessons.live import Course
    from opspace_lab.lessons.runner import start_step

    robot, lesson = osl.load_robot(), get_lesson("coupled_gains")
    step = lesson.steps[1]
    assert step.gains == {2: {"Kp": 40.0}, 4: {"Kp": 200.0, "Kd": 28.28}}
    headless = start_step(robot, step)
    live = Lab(robot, (5,), recordings=None)
    Course(lesson).enter(live, 1)
    for lab in (headless, live):
        assert [a.settings.controller for a in lab.arms] == [2, 4]
        assert [a.settings.gain_overrides for a in lab.arms] == [{"Kp": 40.0}, {"Kp": 200.0, "Kd": 28.28}]
        assert [float(a.runner.gains.Kp[0]) for a in lab.arms] == [40.0, 200.0]
        lab.stop()


def test_a_claim_can_fail():
    """Measures read what the arms did: an elbow the push moved 10 mm against one it moved 2 mm."""
    result = StepResult({5: _series(0.010), 1: _series(0.002)}, {5: _series(0.0), 1: _series(0.0)})
    m = ratio(measure("elbow_pushed", 5), measure("elbow_pushed", 1))
    assert m.of(result) == pytest.approx(5.0)
    assert Claim("x", m, ">", 3.0).check(result)[1] and not Claim("x", m, ">", 6.0).check(result)[1]
    assert worst("rms_position", (1, 5)).of(result) == pytest.approx(1.0)  # [mm]
    assert not Claim("x", measure("rms_position", 1), "<", 0.5).check(result)[1]


def test_a_step_is_checked_when_it_is_written():
    claim = Claim("x", measure("rms_position", 5), "<", 1.0)
    with pytest.raises(ValueError, match="no claims"):
        Step("s", "q", "l", (5,), ())
    with pytest.raises(ValueError, match="not one of its arms"):
        Step("s", "q", "l", (5,), (claim,), gains={6: {"Kp": 10.0}})
    with pytest.raises(ValueError, match="not one of its arms"):
        Step("s", "q", "l", (5,), (claim,), actions=(Action(1.0, Push(arm=EVERY_ARM), controller=1),))
    with pytest.raises(ValueError, match="unknown measure"):
        measure("wobble", 5)
    with pytest.raises(ValueError, match="comparison"):
        Claim("x", measure("rms_position", 5), ">=", 1.0)
    with pytest.raises(ValueError, match="unknown lesson"):
        get_lesson("no_such_lesson")


def test_lesson_list_names_every_lesson(capsys):
    assert main(["lesson", "list"]) == 0
    out = capsys.readouterr().out
    assert all(lesson.name in out for lesson in LESSONS)


def test_lesson_run_exits_1_when_a_claim_fails(monkeypatch, capsys):
    from opspace_lab import lessons
    from opspace_lab.lessons.model import Lesson

    impossible = Lesson("impossible", "A claim the arm cannot meet", "goal", "none", (
        Step("half a second", "q", "l", (5,), (Claim("tracks to a nanometre", measure("rms_position", 5), "<",
                                                     1e-6),), duration=0.5),))
    monkeypatch.setattr(lessons, "get_lesson", lambda name: impossible)
    assert main(["lesson", "run", "impossible"]) == 1
    out = capsys.readouterr().out
    assert "FAIL  tracks to a nanometre" in out and "0 of 1 claims hold" in out


ANSWERS = {  # lesson -> the letter its run decides for each step's question (docs/lessons.md says why, with numbers)
    "all_equal": "C", "robot_separates": "AAA", "null_space_compliance": "BC", "integrator_windup": "B",
    "gauss_gravity": "A", "coupled_gains": "BB", "orientation": "B", "model_error": "CAB"}


def test_every_step_offers_two_to_four_choices_and_its_run_decides_the_answer(measured):
    """Issue 40, item 1: every step's question has 2-4 choices, and the step's own run (lesson run's, the
    module's fixture) decides one of them by its rule: controller 5 tracks worst (C of 1, 4, 5, 8: 1.53 mm against
    0.06), the pushed elbow gives way most under 5 and the replayed drag under 6, only 1's hand is thrown off by
    the release (191x), 4 is the faster step at both gains (1.42x, 1.81x), 5's cup tilts most, and the model
    error splits 2 and 5 from 4, 6 and 8 on sarcos (2.19x) while on sarcos as identified all are alike."""
    assert set(ANSWERS) == {lesson.name for lesson in LESSONS}
    for lesson in LESSONS:
        got = ""
        for step, claims in zip(lesson.steps, measured[lesson.name]):
            assert step.choices is not None and 2 <= len(step.choices.labels) <= 4, step.title
            answer = claims.answer
            assert answer is not None and answer.labels == step.choices.labels and answer.why
            got += "ABCD"[answer.index]
        assert got == ANSWERS[lesson.name], (lesson.name, got)


def test_an_answer_follows_what_the_run_measured():
    """The same choices decide differently on different runs: the elbow pushed 10 mm under 5 and 2 mm under 1
    makes 5 the most compliant, swapped 1; 'first' takes the first choice whose claims hold; 'claims' the first
    choice while the step's claims hold."""
    pushed = most(("1", "5"), [measure("elbow_pushed", c) for c in (1, 5)])
    result = StepResult({5: _series(0.010), 1: _series(0.002)}, {5: _series(0.0), 1: _series(0.0)})
    swapped = StepResult({5: _series(0.002), 1: _series(0.010)}, {5: _series(0.0), 1: _series(0.0)})
    assert pushed.answer(result)[0] == 1 and pushed.answer(swapped)[0] == 0
    assert "1 2 mm, 5 10 mm" in pushed.answer(result)[1]
    apart = Claim("5 moved 3x", ratio(measure("elbow_pushed", 5), measure("elbow_pushed", 1)), ">", 3.0)
    rule = first(("5 gives way", "they are alike"), (apart,))
    assert rule.answer(result)[0] == 0 and rule.answer(swapped)[0] == 1
    assert if_claims(("yes", "no")).answer(result, (apart,))[0] == 0
    assert if_claims(("yes", "no")).answer(swapped, (apart,))[0] == 1


def test_choices_are_checked_when_they_are_written():
    m = measure("rms_position", 5)
    with pytest.raises(ValueError, match="2 to 4 choices"):
        most(("5",), [m])
    with pytest.raises(ValueError, match="2 to 4 choices"):
        most(tuple("abcde"), [m] * 5)
    with pytest.raises(ValueError, match="each label once"):
        most(("5", " 5"), [m, m])
    with pytest.raises(ValueError, match="1 to 40 characters"):
        most(("5", ""), [m, m])
    with pytest.raises(ValueError, match="one entry of `by` per label"):
        most(("1", "5"), [m])
    with pytest.raises(ValueError, match="rule 'wobble'"):
        Choices(("1", "5"), "wobble", (m, m))
    with pytest.raises(ValueError, match="one unit"):
        most(("1", "5"), [m, measure("rms_orientation", 5)])
    with pytest.raises(ValueError, match="two labels"):
        if_claims(("a", "b", "c"))
    with pytest.raises(ValueError, match="last one empty"):
        Choices(("a", "b"), "first", ((), (Claim("x", m, "<", 1.0),)))
    with pytest.raises(ValueError, match="must be a Choices"):
        Step("s", "q", "l", (5,), (Claim("x", m, "<", 1.0),), choices=("a", "b"))


def test_lesson_list_json_gives_every_step_its_question_and_lettered_choices(capsys):
    import json

    assert main(["lesson", "list", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["name"] for d in data] == [lesson.name for lesson in LESSONS]
    for d, lesson in zip(data, LESSONS):
        assert len(d["steps"]) == len(lesson.steps)
        for s, step in zip(d["steps"], lesson.steps):
            assert s["question"] == step.question and s["decided_by"]
            assert [(c["letter"], c["label"]) for c in s["choices"]] == list(zip("ABCD", step.choices.labels))
