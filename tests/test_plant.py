"""The plant presets' effects are real and of the documented size (README, "Presets")."""

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.model.filters import Butterworth2, FilteredDerivative
from opspace_lab.model.params import load_params
from opspace_lab.plant.actuation import Actuator
from opspace_lab.plant.presets import PRESETS, Push, get_preset
from opspace_lab.plant.sensing import Sensing
from tests.conftest import random_state

SARCOS_M_DIFFERENCE = (0.058, 0.126)  # README: median and max relative difference of M(q), controller vs plant


def _plant_terms(robot, preset):
    """The plant's M(q) as a pinocchio model of the plant's own (physically valid) inertials."""
    from opspace_lab.model.params import make_physically_valid

    sim = osl.Simulation(robot, load_params(robot.params_dir / f"{preset.plant_params}.txt", robot.joint_names))
    model = osl.controller_model(robot)
    model.set_link_params({n: make_physically_valid(p) for n, p in
                           load_params(robot.params_dir / f"{preset.plant_params}.txt", robot.joint_names).items()})
    return sim, model


def test_sarcos_model_error_is_the_documented_size(robot, rng):
    """The controller's M(q) (SL's identified set) differs from the plant's (SL's other Jan 2012 identification)
    by the documented median and maximum, and the plant's model is MuJoCo's."""
    import mujoco

    pre = PRESETS["sarcos"]
    sim, plant_model = _plant_terms(robot, pre)
    ctrl_model = osl.controller_model(robot, pre.model_params)
    diffs = []
    d = mujoco.MjData(sim.model)
    for i in range(51):
        q = robot.q_default.copy() if i == 0 else random_state(robot, rng)[0]
        Mp = plant_model.terms(q, np.zeros(7)).M
        d.qpos[:] = q
        mujoco.mj_forward(sim.model, d)
        M_mj = np.zeros((7, 7))
        mujoco.mj_fullM(sim.model, d, M_mj)
        np.testing.assert_allclose(M_mj, Mp, atol=1e-10)  # the plant really has these inertials
        diffs.append(np.linalg.norm(ctrl_model.terms(q, np.zeros(7)).M - Mp) / np.linalg.norm(Mp))
    assert np.median(diffs) == pytest.approx(SARCOS_M_DIFFERENCE[0], abs=0.01)
    assert np.max(diffs) == pytest.approx(SARCOS_M_DIFFERENCE[1], abs=0.01)


def test_sensor_noise_has_the_stated_std():
    pre = get_preset("ideal").with_knobs(sensor_noise=2e-3)
    s = Sensing(pre, 7, 1 / 1080, np.random.default_rng(3))
    q = np.full(7, 0.3)
    s.reset(q, np.zeros(7))
    err = np.array([s.measure(q, np.zeros(7))[0] - q for _ in range(20000)])
    np.testing.assert_allclose(err.std(axis=0), 2e-3, rtol=0.03)
    assert abs(err.mean()) < 1e-4


def test_sarcos_sensing_filters_at_4_percent_of_nyquist():
    """SL's 2nd-order Butterworth: unit DC gain, -3 dB at 4 % of the 540 Hz Nyquist rate (21.6 Hz)."""
    f = Butterworth2(0.04, 1)

    def gain(hz):
        z = np.exp(1j * 2 * np.pi * hz / 1080.0)
        return abs((f.b[0] + f.b[1] / z + f.b[2] / z**2) / (1 + f.a[0] / z + f.a[1] / z**2))

    assert gain(0.0) == pytest.approx(1.0, abs=1e-12)
    assert gain(21.6) == pytest.approx(2**-0.5, rel=1e-6)
    assert gain(200.0) < 0.02
    x = np.ones(1)
    f.reset(np.zeros(1))
    y = [f(x)[0] for _ in range(400)]
    assert y[-1] == pytest.approx(1.0, abs=1e-6)  # the recursion realises the same filter


def test_filtered_derivative_of_a_ramp_is_its_slope():
    d = FilteredDerivative(10.8)
    out = [d(np.array([0.5 * k / 540.0]), 1 / 540.0)[0] for k in range(2000)]
    assert out[0] == 0.0 and out[-1] == pytest.approx(0.5, rel=1e-9)


def test_actuator_lag_step_response_has_the_stated_time_constant():
    tau_a, dt = PRESETS["sarcos"].actuator_tau, 1 / 1080
    act = Actuator(20 * dt, 1, dt)  # a lag of 20 steps: after 20 steps, 1 - 1/e of a unit step
    out = [act(np.ones(1))[0] for _ in range(20)]
    assert out[-1] == pytest.approx(1 - np.exp(-1), abs=1e-12)
    act = Actuator(tau_a, 1, dt)
    assert act(np.ones(1))[0] == pytest.approx(1 - np.exp(-dt / tau_a), abs=1e-12)
    assert Actuator(0.0, 1, dt)(np.ones(1))[0] == 1.0


def test_plant_friction_is_the_older_sets(robot):
    fr = load_params(robot.params_dir / "sl_oct2011_matlab.txt", robot.joint_names)
    sim = osl.Simulation(robot, friction=fr)
    qd = np.array([0.3, -0.2, 0.5, 0.1, -0.4, 0.2, 0.1])
    sim.reset(robot.q_default, qd)
    sim.step(np.zeros(7))
    visc = np.array([fr[j].viscous for j in robot.joint_names])
    coul = np.array([fr[j].coulomb for j in robot.joint_names])
    np.testing.assert_allclose(sim.data.qfrc_applied, -visc * qd - coul * np.tanh(10 * qd))
    np.testing.assert_allclose(visc, [0.1561, 0.23242, 0, 0.0263, 0, 0.07315, 0.09301])
    np.testing.assert_allclose(coul[[2, 4]], [0.01528, 0.04293])


def test_payload_adds_mass_at_the_hand(robot):
    """The cup: the plant's gravity torques grow by J_hand^T m g, the controller's model does not change."""
    import mujoco

    a, b = osl.Simulation(robot), osl.Simulation(robot, payload=0.5)
    assert b.model.body_subtreemass[0] - a.model.body_subtreemass[0] == pytest.approx(0.5)
    q = robot.q_default
    for s in (a, b):
        s.reset(q)
    J = osl.controller_model(robot).terms(q, np.zeros(7)).J[:3]
    np.testing.assert_allclose(b.data.qfrc_bias - a.data.qfrc_bias, J.T @ np.array([0, 0, 0.5 * 9.81]), atol=1e-6)
    assert mujoco.mj_name2id(b.model, mujoco.mjtObj.mjOBJ_BODY, "payload") >= 0


def test_model_error_is_seeded_valid_and_of_the_stated_size(robot):
    a = osl.controller_model(robot, "exact", model_error=0.2, seed=4).link_params()
    b = osl.controller_model(robot, "exact", model_error=0.2, seed=4).link_params()
    c = osl.controller_model(robot, "exact", model_error=0.2, seed=5).link_params()
    exact = osl.controller_model(robot).link_params()
    rel = []
    for n in robot.joint_names:
        assert a[n].is_physically_valid()
        np.testing.assert_array_equal(a[n].I_o, b[n].I_o)
        assert not np.allclose(a[n].I_o, c[n].I_o)
        if exact[n].m > 0.1:
            rel.append(abs(a[n].m - exact[n].m) / exact[n].m)
    assert 0.02 < np.mean(rel) < 0.4  # E|0.2 xi| = 0.16


def test_knob_validation():
    with pytest.raises(ValueError, match="unknown knob"):
        get_preset("ideal").with_knobs(gravity=1.0)
    with pytest.raises(ValueError, match="knob payload must be a finite number >= 0"):
        get_preset("ideal").with_knobs(payload=-1)
    with pytest.raises(ValueError, match=r"model_error is a relative error in \[0, 1\]"):
        get_preset("ideal").with_knobs(model_error=3)
    with pytest.raises(ValueError, match="unknown preset 'real'; allowed: ideal, sarcos"):
        get_preset("real")


def test_push_is_applied_where_and_when_stated(robot):
    """A scripted push: force on exactly the stated samples, at the stated point (the elbow joint)."""
    push = Push("R_EB", (0.0, 0.0, 0.0), (4.0, 0.0, -1.0), start=0.2, duration=0.1)
    res = osl.run_experiment("figure8_slow", controller=5, duration=0.5, push=push)
    on = np.array([push.active(t) for t in res.t])
    assert abs(on.sum() - 108) <= 1 and res.t[on][0] == pytest.approx(0.2, abs=1e-3)
    np.testing.assert_array_equal(res.push_force[on], np.tile([4.0, 0.0, -1.0], (on.sum(), 1)))
    np.testing.assert_array_equal(res.push_force[~on], 0.0)
    np.testing.assert_allclose(res.push_point[on], res.elbow[on], atol=1e-12)
    free = osl.run_experiment("figure8_slow", controller=5, duration=0.5)
    np.testing.assert_array_equal(free.q[res.t < 0.2 - 1e-9], res.q[res.t < 0.2 - 1e-9])
    assert np.abs(res.elbow[-1] - free.elbow[-1]).max() > 1e-4  # and it moved the arm


def test_xfrc_applied_is_the_wrench_of_the_push(robot):
    sim = osl.Simulation(robot)
    sim.reset(robot.q_default)
    sim.set_push("R_WR", (0.0, 0.0, 0.1), (0.0, 3.0, 0.0))
    sim.step(np.zeros(7))
    b = sim.model.body("R_WR").id
    wrench = sim.data.xfrc_applied[b]
    np.testing.assert_array_equal(wrench[:3], [0.0, 3.0, 0.0])
    sim.clear_push()
    assert not sim.data.xfrc_applied.any()
