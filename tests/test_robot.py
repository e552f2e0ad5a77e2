"""The MJCF plant: it compiles, steps cleanly, and reproduces the reference's self-check numbers."""

import mujoco
import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.model.params import load_params, make_physically_valid


def test_scene_steps_one_second_without_warnings(robot):
    """The scene compiles and a second of simulation under gravity raises no MuJoCo warning."""
    m = mujoco.MjModel.from_xml_path(str(robot.scene_path))
    d = mujoco.MjData(m)
    d.qpos[:] = robot.q_default
    for _ in range(int(round(1.0 / m.opt.timestep))):
        mujoco.mj_step(m, d)
    assert all(w.number == 0 for w in d.warning), [w.number for w in d.warning]
    assert np.all(np.isfinite(d.qpos))


def test_physics_rate_is_sl_servo_rate(robot):
    m = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
    assert 1.0 / m.opt.timestep == pytest.approx(1080.0)
    assert osl.Simulation(robot).dt == pytest.approx(1 / 1080)


def test_reference_self_check_at_zero_posture(robot):
    """Reference, 'Self-check at q = 0': hand site, SFE axis and anchor."""
    m = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.site("hand").xpos, [0.3184, -0.0081, -0.3673], atol=5e-5)
    np.testing.assert_allclose(d.xaxis[m.joint("R_SFE").id], [0.7071, 0, 0.7071], atol=5e-5)
    np.testing.assert_allclose(d.xanchor[m.joint("R_SFE").id], [0.2828, 0, 0.2828], atol=5e-5)


@pytest.mark.parametrize("params", ["sl_identified", "exact"])
def test_reference_gravity_torques_at_zero_posture(robot, params):
    """g(0) with the identified set is (-0.562, -4.643, 0, -0.795, 0, 0.936, 0.451) N m; the plant's valid variant
    keeps every mass and COM but gives massless links 1 g at their origin, so it agrees to 1e-3 N m."""
    t = osl.controller_model(robot, params).terms(np.zeros(7), np.zeros(7))
    np.testing.assert_allclose(t.g, [-0.562, -4.643, 0, -0.795, 0, 0.936, 0.451], atol=1e-3)


def test_plant_inertials_are_the_valid_variant_of_the_sl_set(robot):
    """Every body's <inertial> equals make_physically_valid(SL identified row), and is physically valid."""
    sl = load_params(robot.params_dir / "sl_identified.txt", robot.joint_names)
    m = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
    plant = osl.controller_model(robot, "exact").link_params()
    for name in robot.joint_names:
        want = make_physically_valid(sl[name])
        b = m.body(name)
        assert b.mass[0] == pytest.approx(want.m, rel=1e-9)
        np.testing.assert_allclose(b.ipos, want.c, atol=1e-10)
        np.testing.assert_allclose(plant[name].I_o, want.I_o, atol=1e-10)
        assert plant[name].is_physically_valid()
        if sl[name].m > 0:
            assert want.m == sl[name].m and np.allclose(want.mc, sl[name].mc)


def test_visual_geoms_neither_collide_nor_weigh(robot):
    m = mujoco.MjModel.from_xml_path(str(robot.scene_path))
    arm = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
    assert arm.ngeom >= 10  # capsules, housings, hand, pedestal
    for g in range(arm.ngeom):
        assert arm.geom_contype[g] == 0 and arm.geom_conaffinity[g] == 0
    sl = load_params(robot.params_dir / "sl_identified.txt", robot.joint_names)
    total = sum(make_physically_valid(p).m for p in sl.values())
    assert m.body_subtreemass[0] == pytest.approx(total, rel=1e-12)


def test_robot_description(robot):
    assert robot.joint_names == ("R_SFE", "R_SAA", "R_HR", "R_EB", "R_WR", "R_WFE", "R_WAA")
    np.testing.assert_allclose(robot.q_default, [0, -0.3, 0, 1.57, 0, 0, 0])
    np.testing.assert_allclose(robot.q_rest, [0, -0.4, 0, 1.57, 0, 0, 0])
    np.testing.assert_allclose(robot.rest_weights, [3, 9, 3, 3, 10, 20, 9])
    np.testing.assert_allclose(robot.torque_limits, [99.6, 99.6, 50.9, 50.9, 50.9, 22.6, 22.6])
    for q in (robot.q_default, robot.q_rest):
        assert np.all(q >= robot.q_min) and np.all(q <= robot.q_max)
    with pytest.raises(ValueError, match="unknown robot 'puma'"):
        osl.load_robot("puma")


def test_simulation_readings_describe_one_instant(robot):
    """After a step, the hand pose the plant reports is the forward kinematics of the joint angles it reports."""
    sim = osl.Simulation(robot)
    sim.reset(robot.q_default)
    model = osl.controller_model(robot)
    for _ in range(50):
        sim.step(np.full(7, 3.0))
    t = model.terms(sim.q(), sim.qd())
    np.testing.assert_allclose(sim.hand_position(), t.p, atol=1e-12)
    np.testing.assert_allclose(sim.hand_quat(), t.quat, atol=1e-12)
