"""Closed loop on the ideal preset: the analytic error dynamics against the simulation, and tracking bounds."""

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.control import tasks as T
from opspace_lab.model import compiled


def _second_order_step(s, e0, Kp, Kd):
    """Solution of e'' + Kd e' + Kp e = 0 from e(0) = e0, e'(0) = 0 (underdamped: Kd = sqrt(Kp) < 2 sqrt(Kp))."""
    wn = np.sqrt(Kp)
    z = Kd / (2 * wn)
    wd = wn * np.sqrt(1 - z**2)
    return e0 * np.exp(-z * wn * s) * (np.cos(wd * s) + z * wn / wd * np.sin(wd * s))


# How closely each law follows e'' + Kd e' + Kp e = 0 after the step, along x: every one of 3, 4, 6, 7 and 8 within
# 0.134 mm of it (measured; the rest is the discrete-time loop at 1080 Hz), so 0.3 mm, 0.6 % of the 5 cm step.
STEP_TOLERANCE = 3e-4  # [m]


@pytest.mark.parametrize("number", [3, 4, 6, 7, 8])
def test_step_follows_the_analytic_error_dynamics(number, step):
    """Eqs. (30), (41), (57), (61), (67) in closed loop: after the 5 cm step the simulated task error follows
    e'' + Kd e' + Kp e = 0 along x (to STEP_TOLERANCE); y and z stay at zero. On the compiled and the reference
    step alike."""
    res = osl.run_experiment("step", controller=number, preset="ideal")
    assert compiled.running() == step
    assert not res.diverged and res.saturated == 0
    g = res.gains
    s = res.t - T.STEP_TIME
    after = s >= 0
    e = res.p_target - res.p
    analytic = _second_order_step(s[after], T.STEP_SIZE, g.Kp[0], g.Kd[0])
    dev = np.abs(e[after, 0] - analytic).max()
    assert dev < STEP_TOLERANCE, dev
    assert np.abs(e[after, 1:]).max() < 0.05 * T.STEP_SIZE
    assert np.abs(e[~after]).max() < 1e-3  # held still before the step


@pytest.mark.parametrize("task", ["figure8_slow", "star_slow_high"])
@pytest.mark.parametrize("number", sorted(osl.CONTROLLERS))
def test_every_controller_tracks_within_5mm(task, number):
    res = osl.run_experiment(task, controller=number, preset="ideal")
    assert not res.diverged, res.message
    assert res.rms_position < 0.005
    # and the reported RMS is the RMS of the logged error over the window
    e = res.position_error[res.window]
    assert res.rms_position == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-12)


@pytest.mark.parametrize("task", ["figure8_orient_slow", "figure8_orient_fast"])
@pytest.mark.parametrize("number", sorted(osl.CONTROLLERS))
def test_orientation_tasks_hold_the_hand_orientation(task, number, step):
    """RMS of |e_o| (eq. (72)) below 0.01 while the hand draws the figure 8, on the compiled and the reference
    step."""
    res = osl.run_experiment(task, controller=number, preset="ideal")
    assert not res.diverged, res.message
    assert res.rms_orientation < 0.01
    assert res.rms_position < 0.01
    np.testing.assert_allclose(res.quat_target, np.broadcast_to(res.quat_target[0], res.quat_target.shape))


def test_unstable_gains_are_reported_not_raised():
    """Absurd gains make the arm diverge: the run stops and says so, with no exception and no NaN result."""
    g = osl.paper_gains(5).replace(Kp=5e6, Kd=0.0)
    res = osl.run_experiment("step", controller=5, gains=g)
    assert res.diverged and res.message
    assert np.isnan(res.rms_position)
    assert len(res.t) < int(T.STEP_TIME * 1080) + 1080


def test_control_rate_and_bad_experiment_input():
    res = osl.run_experiment("step", controller=6, knobs={"control_rate": 540}, duration=1.0)
    assert res.settings["control_rate"] == 540 and not res.diverged
    with pytest.raises(ValueError, match="control_rate 1000 Hz must divide the physics rate 1080 Hz"):
        osl.run_experiment("step", controller=6, knobs={"control_rate": 1000})
    with pytest.raises(ValueError, match="unknown preset 'real'; allowed: ideal"):
        osl.run_experiment("step", preset="real")
    with pytest.raises(ValueError, match="unknown task"):
        osl.run_experiment("eight")
    with pytest.raises(ValueError, match="duration must be > 0"):
        osl.run_experiment("step", duration=-1)


def test_results_are_deterministic():
    a = osl.run_experiment("figure8_fast", controller=3, duration=1.0)
    b = osl.run_experiment("figure8_fast", controller=3, duration=1.0)
    np.testing.assert_array_equal(a.p, b.p)
    np.testing.assert_array_equal(a.tau, b.tau)
