"""What the browser lab shows a class, on the lab's side: one fresh notice, the elbow's displacement from the
start of the present task cycle, the trace cleared at a task switch, a lesson for every controller."""

import numpy as np

import opspace_lab as osl
from opspace_lab.server import commands
from opspace_lab.control.catalog import CONTROLLERS, LESSONS
from opspace_lab.server.lab import NOTICE_LIFETIME, Lab
from opspace_lab.server.scoring import task_cycle
from tests.support import Clock


def _lab():
    clock = Clock()
    return Lab(osl.load_robot(), recordings=None, clock=clock), clock


def test_one_notice_at_a_time_and_none_when_stale():
    lab, clock = _lab()
    lab.notify("first")
    lab.notify("second")
    assert lab.notice() == "second"
    clock.t += NOTICE_LIFETIME + 0.1
    assert lab.notice() is None
    lab.tick(1)
    assert lab.snapshot().status["notice"] is None


def test_the_elbow_is_measured_from_the_start_of_each_task_cycle():
    """figure8_fast (period 2 s, its cycles from t = 2 s): right after a cycle starts the plotted displacement is
    about zero, though the elbow has moved by centimetres since t = 0."""
    lab, clock = _lab()
    lab.post(commands.SetTask("figure8_fast"))
    start, length = task_cycle(osl.get_task("figure8_fast"))
    assert (start, length) == (2.0, 2.0)
    for _ in range(int(4.1 * 1080 / 54)):
        lab.tick(54)
    H = lab.snapshot().arms[0].history
    t, elbow = H.t, H.elbow_displacement
    just_after = (t > 4.0) & (t < 4.04)
    assert just_after.any() and elbow[just_after].max() < 1e-3
    assert elbow[(t > 3.0) & (t < 4.0)].max() > 5e-3
    assert np.linalg.norm(lab.arm.runner.sim.elbow_position() - lab.snapshot().arms[0].elbow) < 1e-9


def test_a_task_switch_clears_the_trace():
    lab, clock = _lab()
    lab.tick(1080)
    assert len(lab.snapshot().arms[0].trace) > 20
    lab.post(commands.SetTask("star_slow_high"))
    lab.tick(1)
    assert len(lab.snapshot().arms[0].trace) <= 1


def test_every_controller_has_a_lesson_that_names_its_equations():
    assert set(LESSONS) == set(CONTROLLERS)
    for number, (does, tries) in LESSONS.items():
        assert "eq" in does.lower() and len(tries) > 20, number
