"""What the browser lab shows a class, on the lab's side: one fresh notice, how far a push moved the elbow (and
nothing else), the trace cleared at a task switch, a lesson for every controller."""

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.live import commands
from opspace_lab.control.catalog import CONTROLLERS, LESSONS
from opspace_lab.live.lab import NOTICE_LIFETIME, Lab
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
    assert lab.snapshot().status.notice is None


def _twins(task: str, controller: int, push_at: float, seconds: float):
    """Two one-arm labs in lockstep, the first pushed at `push_at` [s] (the lab's elbow push, 10 N for 0.5 s):
    (its plot History, the sample times, |elbow - the unpushed twin's elbow| at each)."""
    rob = osl.load_robot()
    a, b = (Lab(rob, (controller,), recordings=None, clock=Clock()) for _ in range(2))
    for lab in (a, b):
        lab.post(commands.SetTask(task))
    truth = []
    for i in range(int(seconds * 30)):  # one plot sample (36 steps, 1/30 s) a tick
        if i == int(push_at * 30):
            a.post(commands.Push(arm=commands.EVERY_ARM))
        a.tick(36)
        b.tick(36)
        truth.append((a.t, np.linalg.norm(a.arm.runner.sim.elbow_position() - b.arm.runner.sim.elbow_position())))
    t, d = np.array(truth).T
    return a.snapshot().arms[0].history, t, d


def test_the_elbow_plot_shows_how_far_the_push_moved_the_elbow_and_nothing_else():
    """figure8_slow under 5: 0 before the push, across cycle boundaries; through the push, within 0.5 mm of the
    elbow's distance from an unpushed twin's (how far the push moved it), its peak over 20 mm and at least 5x the
    plot's unpushed fluctuation; no step between samples larger than the push's own motion allows."""
    H, t, d = _twins("figure8_slow", 5, 20.0, 27.0)
    truth = np.interp(H.t, t, d)
    after = H.t > 20.0
    assert np.abs(H.elbow_displacement[after] - truth[after]).max() < 5e-4
    peak = H.elbow_displacement.max()
    assert peak > 0.02 and peak == pytest.approx(d.max(), abs=5e-4)
    before = H.elbow_displacement[~after]
    assert len(before) > 90 and np.all(before == 0.0)  # three cycle boundaries (8, 12, 16 s) inside: no jump
    settled = H.elbow_displacement[H.t > 24.0]  # the push's motion has died out: what remains is the residual
    assert peak > 5 * max(settled.max(), 1e-6)
    assert np.abs(np.diff(H.elbow_displacement)).max() < 0.3 * peak


def test_a_change_ends_the_elbow_measurement_and_a_star_is_measured_from_its_own_cycle():
    """star_fast_high (a loop of 8 s) under 6, pushed at 20 s, then switched to controller 7: the plot follows the
    push (within 0.5 mm of the twin's distance) and reads 0 after the switch until the next push."""
    H, t, d = _twins("star_fast_high", 6, 20.0, 23.0)
    truth = np.interp(H.t, t, d)
    after = H.t > 20.0
    assert np.abs(H.elbow_displacement[after] - truth[after]).max() < 5e-4 and H.elbow_displacement.max() > 0.01
    lab = Lab(osl.load_robot(), (6,), recordings=None, clock=Clock())
    for _ in range(40):
        lab.tick(36)
    lab.post(commands.Push(arm=commands.EVERY_ARM))
    for _ in range(10):
        lab.tick(36)
    assert lab.snapshot().arms[0].history.elbow_displacement[-1] > 1e-3
    lab.post(commands.SetController(7, arm=0))
    for _ in range(5):
        lab.tick(36)
    assert lab.snapshot().arms[0].history.elbow_displacement[-3:].max() == 0.0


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


def test_the_plots_ring_keeps_the_last_rows_in_order():
    """scoring.Ring: what a deque of the same length holds, oldest first, before and after it wraps, and empty
    after clear (the plots' history and the hand's trace)."""
    from collections import deque

    from opspace_lab.live.scoring import Ring

    ring, ref = Ring(5, 2), deque(maxlen=5)
    assert ring.array().shape == (0, 2)
    for i in range(13):
        ring.append((i, -i))
        ref.append((i, -i))
        np.testing.assert_array_equal(ring.array(), np.array(ref, float))
        assert len(ring) == len(ref)
    ring.clear()
    assert len(ring) == 0 and ring.array().shape == (0, 2)
