"""Lessons taught live (issue 26, item 3), headless: the Lab that serve runs, driven by the Lesson controls'
commands. A step sets the arms (their number changes from step to step), preset, task and gains; its actions
fire at their sim times and the live run is the run `lesson run` measures; every step is its own segments, named
after the lesson and the step; a watcher cannot step the lesson."""

import json

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.lessons import LESSONS, get_lesson
from opspace_lab.lessons.live import syllabus
from opspace_lab.lessons.runner import STEPS, run_step
from opspace_lab.live import commands
from opspace_lab.live.arm import RING
from opspace_lab.server.controls import BY_KEY, check
from opspace_lab.live.lab import Lab
from tests.support import Clock


@pytest.fixture(scope="module")
def robot():
    return osl.load_robot()


def _lab(robot, recordings=None, lesson=None):
    return Lab(robot, (5,), recordings=recordings, clock=Clock(), syllabus=syllabus(LESSONS), lesson=lesson)


def _post(lab, cmd):
    """A press on the page, a second after the last: past the Intake's REBUILD_INTERVAL."""
    lab.clock.t += 1.0
    lab.post(cmd)
    lab.tick(0)


def test_steps_set_the_arms_their_number_and_the_plant(robot):
    lab = _lab(robot)
    _post(lab, commands.StartLesson("robot_separates"))
    lesson = get_lesson("robot_separates")
    seen = []
    for delta in (0, 1, 1, 1, -1, -1, -1):  # Next past the last step and Back past the first stay at the ends
        if delta:
            _post(lab, commands.LessonStep(delta))
        st = lab.snapshot().status.course
        step = lesson.steps[st.step - 1]
        assert lab.controllers == step.controllers and len(lab.arms) == len(step.controllers)
        assert {a.settings.preset for a in lab.arms} == {step.preset} and lab.t == 0.0
        assert st.question == step.question and st.claims == tuple(c.text for c in step.claims)
        seen.append(st.step)
    assert seen == [1, 2, 3, 3, 2, 1, 1]
    assert [len(lesson.steps[i - 1].controllers) for i in (1, 2, 3)] == [7, 8, 7]  # the number changes
    _post(lab, commands.StartLesson(None))
    assert lab.course is None and lab.snapshot().status.course is None and lab.session.step == {}


def test_a_steps_gains_are_set_on_its_own_arms(robot):
    lab = _lab(robot, lesson="coupled_gains")
    _post(lab, commands.LessonStep(1))
    gains = {c: lab.arms[lab.controllers.index(c)].runner.gains for c in (2, 4)}
    assert gains[2].Kp[0] == 40.0 and gains[4].Kp[0] == 200.0 and gains[4].Kd[0] == pytest.approx(28.28)
    _post(lab, commands.LessonStep(-1))  # back: the paper's gains again
    assert lab.arms[0].runner.gains.Kp[0] != 40.0


def test_the_live_step_is_the_run_that_lesson_run_measures(robot):
    """null_space_compliance's push at 9 s, taught live in ticks of the live thread's size: bit for bit the
    headless run (lesson run's numbers are what the class sees)."""
    step = get_lesson("null_space_compliance").steps[0]
    lab = _lab(robot, lesson="null_space_compliance")
    n = int(round(step.duration / lab.arms[0].runner.sim.dt))
    elbows = {c: [] for c in step.controllers}
    while lab.arms[0].runner.k < n:
        k0 = lab.arms[0].runner.k
        lab.tick(min(STEPS, n - k0))
        for arm, c in zip(lab.arms, step.controllers):
            elbows[c].append(arm.log["elbow"][np.arange(k0, arm.runner.k) % RING].copy())
    pushes = [t for t, text in lab.arms[1].events if text.startswith("push start")]
    assert pushes == [pytest.approx(step.actions[0].at, abs=1e-9)]
    headless = run_step(robot, step)
    for c in step.controllers:
        assert np.array_equal(np.concatenate(elbows[c]), headless[c]["elbow"]), c


def test_a_held_pull_starts_and_ends_at_its_times(robot):
    lab = _lab(robot, lesson="integrator_windup")
    while lab.t < 4.2:
        lab.tick(STEPS)
    events = [(round(t, 3), text.split(":")[0]) for t, text in lab.arms[0].events if text.startswith("drag")]
    assert events == [(1.0, "drag start"), (4.0, "drag end (released)")]
    assert lab.arms[1].events and lab.drags.mirror  # controller 2's arm: the same force, mirrored (drags.py)


def test_a_drag_given_in_class_is_replayed_on_every_arm_at_its_time(robot):
    """null_space_compliance's step 2: the recorded drag's forces, the same on every arm (whatever each arm does
    under it), from the action's time, on the link and with the peak force the recording holds."""
    from opspace_lab.lessons.runner import replayed

    lab = _lab(robot, lesson="null_space_compliance")
    _post(lab, commands.LessonStep(1))
    at = lab.course.step.actions[0].at
    recorded = replayed(lab.course.step.actions[0].command.recording, at)
    forces = []
    while lab.t < recorded.t[-1] + 0.2:
        lab.tick(STEPS)
        forces.append([a.runner.sim.push_state()[0].copy() for a in lab.arms])
    forces = np.array(forces)  # (ticks, arms, 3)
    t = np.arange(1, len(forces) + 1) * STEPS * lab.arms[0].runner.sim.dt
    assert not forces[t < at - 0.05].any()  # nothing before the action's time
    during = (t > at + 0.1) & (t < recorded.t[-1] - 0.1)
    assert np.abs(forces[during]).max() > 5.0
    assert np.array_equal(forces[:, 0], forces[:, 1]) and np.array_equal(forces[:, 0], forces[:, 2])
    assert np.abs(forces).max() <= np.abs(recorded.force).max() + 1e-9
    assert all(any(text.startswith("replay of drag_elbow.rrd") for _, text in a.events) for a in lab.arms)


def test_every_step_is_its_own_segments_named_after_the_lesson_and_the_step(robot, tmp_path):
    lab = _lab(robot, tmp_path, lesson="model_error")
    lab.tick(STEPS)
    for _ in range(2):
        _post(lab, commands.LessonStep(1))
        lab.tick(STEPS)
    lab.stop()
    (index,) = tmp_path.glob("*/index.json")
    segments = json.loads(index.read_text())["segments"]
    steps = get_lesson("model_error").steps
    assert len(segments) == sum(len(s.controllers) for s in steps)  # no segment before the first step's
    for s in segments:
        step = steps[s["step"] - 1]
        assert s["lesson"] == "model_error" and s["step_title"] == step.title
        assert s["file"].startswith(f"{s['number']:03d}_model_error_s{s['step']}_a{s['arm']}_")
        assert s["controller"] == step.controllers[s["arm"] - 1] and s["knobs"] == step.knobs
        assert (index.parent / s["file"]).stat().st_size > 0 and not s["open"]


def test_bad_lesson_commands_are_refused_with_what_is_allowed(robot):
    lab = Lab(robot, (5,), recordings=None, clock=Clock())  # no syllabus
    _post(lab, commands.LessonStep(1))
    assert "no lesson is taught" in lab.messages[-1]
    lab = _lab(robot)
    _post(lab, commands.StartLesson("no_such_lesson"))
    assert "no_such_lesson" in lab.messages[-1] and "all_equal" in lab.messages[-1]
    assert lab.course is None and lab.controllers == (5,)
    ok, _, reason = check(BY_KEY["course_steps"], "Skip")
    assert not ok and "options" in reason


def test_a_watcher_cannot_step_the_lesson():
    from opspace_lab.server._viser_compat import GuiUpdateMessage
    from opspace_lab.server.gate import Gate

    refused = []
    control = BY_KEY["course_steps"]
    gate = Gate({"u": (control, None)}, set(), refused.append, token="lecture-token")
    gate._revert = lambda handle: None
    assert not gate.allows(7, GuiUpdateMessage("u", {"value": "Next"}))
    assert "watches" in refused[-1]
    gate.drivers.add(7)
    assert gate.allows(7, GuiUpdateMessage("u", {"value": "Next"}))
