"""The MJCF plant: it compiles, steps cleanly, and reproduces the reference's self-check numbers."""

import re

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


# -- the descriptor (robots/<name>/robot.toml) ----------------------------------------------------------------
def _descriptor_copy(robot, tmp_path, edit=None):
    """A folder with the robot's files and its descriptor, `edit(text) -> text` applied to the descriptor."""
    import shutil

    folder = tmp_path / robot.name
    shutil.copytree(robot.mjcf_path.parent, folder)
    path = folder / "robot.toml"
    if edit:
        path.write_text(edit(path.read_text()))
    return folder


def test_the_descriptor_is_complete_and_documented(robot):
    """Every key of the schema is in the descriptor, and robots/<name>/README.md names each one with its source."""
    import tomllib

    from opspace_lab.model.robot import SCHEMA, read_descriptor

    assert robot.descriptor_path == robot.mjcf_path.parent / "robot.toml"
    data = read_descriptor(robot.descriptor_path)
    raw = tomllib.loads(robot.descriptor_path.read_text())
    readme = (robot.mjcf_path.parent / "README.md").read_text()
    for section, keys in SCHEMA.items():
        for key in keys:
            where = f"{section}.{key}" if section else key
            assert key in (data[section] if section else data), where
            assert f"`{where}`" in readme, f"README.md does not name {where}"
    assert raw == data  # nothing added or dropped on the way


def test_every_name_in_the_descriptor_is_in_the_mjcf(robot):
    """The MJCF (read here directly) has each keyframe, numeric, site, body and joint the descriptor names, and the
    Robot holds what the MJCF has under those names."""
    from opspace_lab.model.robot import read_descriptor

    d = read_descriptor(robot.descriptor_path)
    m = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
    joints = [m.joint(j).name for j in range(m.njnt)]
    np.testing.assert_array_equal(m.key(d["mjcf"]["default_posture"]).qpos, robot.q_default)
    np.testing.assert_array_equal(m.key(d["mjcf"]["rest_posture"]).qpos, robot.q_rest)
    for key in ("rest_weights", "joint_kp", "joint_kd"):
        np.testing.assert_array_equal(m.numeric(d["mjcf"][key]).data, getattr(robot, key))
    assert m.site(d["links"]["hand"]).name == robot.hand_site == "hand"
    for body in (d["links"]["elbow"], d["push"]["body"]):
        assert m.body(body).name == body
    assert set(d["joints"]["wrist"]) <= set(joints) and set(d["joints"]["motion"]) == set(joints)
    assert robot.joint_motion[robot.joint_names.index("R_EB")] == "elbow flexion/extension"
    assert robot.joint_index(robot.wrist_joints) == (4, 5, 6)
    for key in ("mjcf", "scene", "params"):
        assert (robot.mjcf_path.parent / d["files"][key]).exists()


def test_the_task_centre_is_the_hand_at_the_default_posture(robot):
    """Robot.task_center is where the runner centres every task: the hand site at q_default (bitwise)."""
    from opspace_lab.plant.presets import PRESETS
    from opspace_lab.run.runner import Runner

    sim = osl.Simulation(robot)
    sim.reset(robot.q_default)
    np.testing.assert_array_equal(sim.hand_position(), robot.task_center)
    runner = Runner(robot, PRESETS["ideal"], 5, osl.paper_gains(5), osl.get_task("figure8_slow"))
    np.testing.assert_array_equal(runner.center, robot.task_center)


def test_the_push_and_the_wrist_come_from_the_descriptor(robot):
    from opspace_lab.plant.presets import PRESETS, PUSH
    from opspace_lab.studies.effects import WRIST, knob_value

    assert (PUSH.body, PUSH.point, PUSH.force) == (robot.push_body, robot.push_point, robot.push_force)
    assert (PUSH.body, PUSH.point, PUSH.force) == ("R_EB", (0.0, 0.0, 0.0), (10.0, 0.0, 0.0))
    bias = PRESETS["sarcos_fit"].torque_bias
    assert [j for j, b in zip(robot.joint_names, bias) if b] == list(robot.wrist_joints)
    assert WRIST == (4, 5, 6) and np.flatnonzero(knob_value("torque_bias", 0.1)).tolist() == [4, 5, 6]


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace('elbow = "R_EB"', 'elbow = "R_EB"\nelbw = "R_EB"'), "unknown key 'links.elbw'"),
    (lambda t: t + '\n[camera]\neye = "front"\n', "unknown key 'camera'"),
    (lambda t: 'colour = "red"\n' + t, "unknown key 'colour'"),
    (lambda t: t + 'R_XX = "nothing"\n', "joints.motion must name each joint of the MJCF once"),
    (lambda t: t.replace('hand = "hand"', '# hand = "hand"'), "missing key 'links.hand'"),
    (lambda t: t.replace('hand = "hand"', 'hand = "palm"'), "links.hand = 'palm': the MJCF has no site"),
    (lambda t: t.replace('body = "R_EB"', 'body = "R_XX"'), "push.body = 'R_XX': the MJCF has no body"),
    (lambda t: t.replace('default_posture = "default"', 'default_posture = "home"'),
     "mjcf.default_posture = 'home': the MJCF has no key"),
    (lambda t: t.replace('"R_WR", "R_WFE"', '"R_WR", "R_WXX"'), "joints.wrist names 'R_WXX'"),
    (lambda t: t.replace("point = [0.0, 0.0, 0.0]", "point = [0.0, 0.0]"), "push.point must be 3 numbers"),
    (lambda t: t.replace('label = "Sarcos Master Arm"', "label = 7"), "label must be a non-empty string"),
])
def test_a_wrong_descriptor_is_an_error_naming_the_key(robot, tmp_path, edit, message):
    from opspace_lab.model.robot import robot_from

    folder = _descriptor_copy(robot, tmp_path, edit)
    with pytest.raises(ValueError, match=re.escape(message)):
        robot_from(folder)


def test_a_copy_of_the_descriptor_loads_the_same_robot(robot, tmp_path):
    from opspace_lab.model.robot import robot_from

    other = robot_from(_descriptor_copy(robot, tmp_path))
    for f in ("joint_names", "hand_site", "elbow_body", "label", "push_body", "push_point", "push_force",
              "wrist_joints", "joint_motion"):
        assert getattr(other, f) == getattr(robot, f), f
    for f in ("q_min", "q_max", "q_default", "q_rest", "rest_weights", "torque_limits", "joint_kp", "joint_kd",
              "task_center"):
        np.testing.assert_array_equal(getattr(other, f), getattr(robot, f))
