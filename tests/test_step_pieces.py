"""The compiled pieces of the closed-loop step (the speed work) against plain references: pinocchio's own frame
functions, a per-step numpy sensing loop, mj_step + mj_kinematics, the Target of a task, a clipped lag."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import opspace_lab as osl
from opspace_lab.control.tasks import HOLD, TASKS
from opspace_lab.model.dynamics import hand_terms
from opspace_lab.model.filters import Butterworth2
from opspace_lab.model.params import load_params
from opspace_lab.model.spatial import quat_from_matrix
from opspace_lab.plant.actuation import Actuator
from opspace_lab.plant.presets import Preset, get_preset
from opspace_lab.plant.sensing import NOISE_BLOCK, Sensing
from tests.conftest import random_state

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@pytest.mark.parametrize("diagnostic", [{}, {"mass_matrix_error": 0.2}, {"gravity_error": 0.2}])
def test_one_pass_read_in_place_is_pinocchios_frame_terms(robot, rng, diagnostic):
    """After each ControllerModel.update, hand_terms on the views in `raw` gives pinocchio's frame Jacobian,
    classical acceleration and placement, and the M or g that a diagnostic substitutes, for states in turn (the
    views follow pinocchio's buffers from pass to pass)."""
    model = osl.controller_model(robot, "sl_identified", **diagnostic)
    m, d, fid = model.model, model.model.createData(), model.frame_id
    for _ in range(20):
        q, qd = random_state(robot, rng)
        model.update(q, qd)
        M, h, J, dJdq, p, quat, twist = hand_terms(*model.raw, qd)
        pin.computeAllTerms(m, d, q, qd)
        pin.updateFramePlacement(m, d, fid)
        J_ref = pin.getFrameJacobian(m, d, fid, LWA)
        np.testing.assert_allclose(J, J_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dJdq, pin.getFrameClassicalAcceleration(m, d, fid, LWA).vector, rtol=0,
                                   atol=1e-11)
        np.testing.assert_allclose(p, d.oMf[fid].translation, rtol=0, atol=1e-14)
        np.testing.assert_allclose(quat_from_matrix(d.oMf[fid].rotation), quat, rtol=0, atol=1e-14)
        np.testing.assert_allclose(twist, J_ref @ qd, rtol=0, atol=1e-12)
        M_ref, h_ref = np.triu(d.M) + np.triu(d.M, 1).T, d.nle.copy()
        if diagnostic.get("mass_matrix_error"):
            Mu = pin.crba(model._diag, model._diag_data, q)
            M_ref = np.triu(Mu) + np.triu(Mu, 1).T
            assert np.abs(M - (np.triu(d.M) + np.triu(d.M, 1).T)).max() > 1e-4  # it does substitute
        if diagnostic.get("gravity_error"):
            g0 = pin.computeGeneralizedGravity(m, m.createData(), q)
            h_ref = h_ref - g0 + pin.computeGeneralizedGravity(model._diag, model._diag_data, q)
        np.testing.assert_allclose(M, M_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(h, h_ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("knobs", [{}, {"sensor_noise": 1e-3}], ids=["sarcos", "sarcos, 5x noise"])
def test_sensing_is_the_per_step_numpy_loop(robot, knobs):
    """Sensing (noise drawn NOISE_BLOCK rows at a time, compiled filters) gives what one draw per step and the
    Butterworth2 class give, over more than two noise blocks; without a filter, the noisy reading and its
    difference quotient."""
    for preset in (get_preset("sarcos").with_knobs(**knobs),
                   Preset("noise_only", "exact", sensor_noise=2e-4)):
        n, dt, steps = robot.n, 1 / 1080, 2 * NOISE_BLOCK + 300
        sensing = Sensing(preset, n, dt, np.random.default_rng(4))
        rng = np.random.default_rng(4)
        t = np.arange(steps) * dt
        q = robot.q_default + 0.3 * np.sin(2 * np.pi * np.outer(t, np.linspace(0.5, 2.0, n)))
        qd = np.gradient(q, dt, axis=0)
        sensing.reset(q[0], qd[0])
        fq = fqd = None
        if preset.filter_cutoff:
            fq, fqd = Butterworth2(preset.filter_cutoff, n), Butterworth2(preset.filter_cutoff, n)
            fq.reset(q[0])
            fqd.reset(qd[0])
        q_prev = q[0].copy()
        for k in range(steps):
            q_meas, qd_meas = sensing.measure(q[k], qd[k])
            noisy = q[k] + preset.sensor_noise * rng.standard_normal(n)
            raw = (noisy - q_prev) / dt
            q_prev = noisy
            want = (fq(noisy), fqd(raw)) if fq else (noisy, raw)
            np.testing.assert_allclose(sensing.reading, noisy, rtol=0, atol=1e-15)
            np.testing.assert_allclose(q_meas, want[0], rtol=0, atol=1e-12)
            np.testing.assert_allclose(qd_meas, want[1], rtol=0, atol=1e-8)


def test_the_plants_step_is_mj_step_then_kinematics(robot):
    """Simulation.step (mj_step2, then mj_step1 of the new state) gives the same states, bit for bit, as mj_step
    followed by mj_kinematics on a twin MjData, with the sarcos plant's friction, a torque bias and a push."""
    params = load_params(robot.params_dir / "sl_jan2012_constrained.txt", robot.joint_names)
    friction = load_params(robot.params_dir / "sl_oct2011_matlab.txt", robot.joint_names)
    sim = osl.Simulation(robot, params, 0.0, friction, np.full(robot.n, 0.1), 1.0)
    sim.reset(robot.q_default)
    sim.set_push(robot.elbow_body, np.array([0.0, 0.0, 0.05]), np.array([5.0, -3.0, 2.0]))
    m, d = sim.model, mujoco.MjData(sim.model)
    d.qpos[:], d.qvel[:] = sim.data.qpos, sim.data.qvel
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(0)
    for k in range(500):
        tau = rng.uniform(-1.2, 1.2) * robot.torque_limits * np.sin(0.01 * k + np.arange(robot.n))
        saturated = sim.step(tau)
        xfrc = sim.data.xfrc_applied.copy()  # the push's wrench this step applied
        d.ctrl[:] = np.clip(tau, -robot.torque_limits, robot.torque_limits)
        assert saturated == bool(np.any(np.abs(tau) > robot.torque_limits))
        qvel = d.qvel.copy()
        d.qfrc_applied[:] = -sim.viscous * qvel - sim.coulomb * np.tanh(10.0 * qvel) + sim.torque_bias
        d.xfrc_applied[:] = xfrc
        mujoco.mj_step(m, d)
        mujoco.mj_kinematics(m, d)
        assert np.array_equal(sim.data.qpos, d.qpos) and np.array_equal(sim.data.qvel, d.qvel)
        assert np.array_equal(sim.data.site_xpos, d.site_xpos) and np.array_equal(sim.applied, d.ctrl)
    assert np.abs(d.qvel).max() > 0.1  # it moved


def test_a_tasks_packed_target_is_its_targets_vector():
    center, quat = np.array([0.1, 0.2, 0.3]), np.array([0.5, 0.5, -0.5, 0.5])
    out = np.full(19, np.nan)
    for task in (*TASKS.values(), HOLD):
        for t in np.linspace(-0.1, task.duration + 0.3, 97):
            task.vector_into(out, t, center, quat)
            target = task.target(t, center, quat)
            assert np.array_equal(out, target.vector()), (task.name, t)
            assert target.m == task.m


def test_the_actuator_clips_the_command_then_lags():
    limits = np.array([1.0, 2.0])
    act = Actuator(0.0, 2, 1 / 1080, limits)
    np.testing.assert_array_equal(act(np.array([3.0, -1.0])), [1.0, -1.0])
    assert act.saturated
    np.testing.assert_array_equal(act(np.array([0.5, -2.0])), [0.5, -2.0])
    assert not act.saturated
    lag = Actuator(10 / 1080, 2, 1 / 1080, limits)
    lag.reset(np.array([5.0, 0.0]))  # starts at the clipped command
    np.testing.assert_array_equal(lag.tau, [1.0, 0.0])
    k = 1 - np.exp(-0.1)
    np.testing.assert_allclose(lag(np.array([-9.0, 1.0])), [1.0 + k * (-1.0 - 1.0), k * 1.0], rtol=1e-15)
    assert lag.saturated
