"""The nine benchmark tasks of Section 6.1: geometry, timing, and derivatives consistent with positions."""

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.control import tasks as T

C = np.array([0.3, 0.2, -0.1])
Q = np.array([1.0, 0, 0, 0])


def test_nine_tasks_in_paper_order():
    assert [t.number for t in osl.TASKS.values()] == list(range(1, 10))
    assert [t.name for t in osl.TASKS.values() if t.orientation] == ["figure8_orient_slow", "figure8_orient_fast"]
    assert [t.name for t in osl.TASKS.values() if t.setting == "low"] == ["star_slow_low", "star_fast_low"]
    with pytest.raises(ValueError, match="unknown task 'circle'; allowed: figure8_slow"):
        osl.get_task("circle")


@pytest.mark.parametrize("name", [n for n in osl.TASKS if n != "step"])
def test_velocity_and_acceleration_are_derivatives(name):
    """Central differences of p_d reproduce v_d, and of v_d reproduce a_d, along the whole run."""
    task, h = osl.TASKS[name], 1e-5
    for t in np.linspace(0.01, task.duration - 0.01, 157):
        a, b, c = task.target(t - h, C, Q), task.target(t, C, Q), task.target(t + h, C, Q)
        np.testing.assert_allclose((c.p - a.p) / (2 * h), b.v, atol=1e-5)
        np.testing.assert_allclose((c.v - a.v) / (2 * h), b.a, atol=1e-3)


@pytest.mark.parametrize("name", list(osl.TASKS))
def test_starts_at_the_centre_at_rest_in_the_x_z_plane(name):
    task = osl.TASKS[name]
    t0 = task.target(0.0, C, Q)
    np.testing.assert_allclose(t0.p, C)
    np.testing.assert_allclose(np.concatenate((t0.v, t0.a)), 0, atol=1e-12)
    ys = [task.target(t, C, Q).p[1] for t in np.linspace(0, task.duration, 50)]
    np.testing.assert_allclose(ys, C[1])
    assert (task.target(0.3, C, Q).quat is not None) == task.orientation


@pytest.mark.parametrize("name,period", [("figure8_slow", 4.0), ("figure8_fast", 2.0)])
def test_figure8_size_and_period(name, period):
    """0.225 m tall and wide (Section 6.1), one cycle per period after the ramp."""
    task = osl.TASKS[name]
    ts = np.linspace(period, task.duration, 4001)
    P = np.array([task.target(t, C, Q).p for t in ts]) - C
    assert np.ptp(P[:, 0]) == pytest.approx(0.225, rel=1e-4)
    assert np.ptp(P[:, 2]) == pytest.approx(0.225, rel=1e-4)
    np.testing.assert_allclose(task.target(period + 0.3, C, Q).p, task.target(2 * period + 0.3, C, Q).p, atol=1e-12)
    assert task.window == (period, 3 * period)


@pytest.mark.parametrize("name,movement", [("star_slow_high", 1.0), ("star_fast_low", 0.5)])
def test_star_eight_directions_out_and_back(name, movement):
    task = osl.TASKS[name]
    assert task.duration == 16 * movement
    tips = np.array([task.target((2 * k + 1) * movement, C, Q).p - C for k in range(8)])
    np.testing.assert_allclose(np.linalg.norm(tips, axis=1), T.STAR_AMPLITUDE, atol=1e-12)
    angles = np.degrees(np.arctan2(tips[:, 2], tips[:, 0]))
    np.testing.assert_allclose(np.diff(angles) % 360, 315)  # 45 deg clockwise each
    for k in range(0, 16, 2):  # every outward movement starts at the centre, at rest
        tk = task.target(k * movement, C, Q)
        np.testing.assert_allclose(tk.p, C, atol=1e-12)
        np.testing.assert_allclose(tk.v, 0, atol=1e-12)


def test_step_is_a_pure_5cm_horizontal_step():
    task = osl.TASKS["step"]
    before, after = task.target(T.STEP_TIME - 1e-9, C, Q), task.target(T.STEP_TIME, C, Q)
    np.testing.assert_allclose(after.p - before.p, [0.05, 0, 0])
    np.testing.assert_allclose(np.concatenate((after.v, after.a)), 0)
