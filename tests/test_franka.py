"""The second robot, robots/franka_panda/: its descriptor against its MJCF, the MJCF's kinematics against Franka's
modified-DH table, MuJoCo against pinocchio on the same file, and its two parameter sets (README.md there gives
every number's source)."""

import mujoco
import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.model.geometry import visual_geoms
from opspace_lab.model.params import load_params, physical_problems
from opspace_lab.model.robot import ROBOTS, read_descriptor

# Franka's modified-DH parameters (Craig's convention), one row per frame i = 1..7 and the flange (8):
# (a_{i-1} [m], d_i [m], alpha_{i-1} [rad]); theta_i = q_i for the joints, 0 for the flange. As the README's table.
DH = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
    (0.0, 0.107, 0.0),  # the flange
)


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _t(x, y, z):
    T = np.eye(4)
    T[:3, 3] = x, y, z
    return T


def dh_frames(q):
    """The world poses (4x4) of DH frames 1..8 at q: T_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)."""
    T, out = np.eye(4), []
    for (a, d, alpha), theta in zip(DH, [*q, 0.0]):
        T = T @ _rx(alpha) @ _t(a, 0, 0) @ _rz(theta) @ _t(0, 0, d)
        out.append(T)
    return out


@pytest.fixture(scope="module")
def panda():
    return osl.load_robot("franka_panda")


@pytest.fixture(scope="module")
def mj(panda):
    return mujoco.MjModel.from_xml_path(str(panda.mjcf_path))


def test_the_panda_loads_and_its_names_are_the_mjcfs(panda, mj):
    assert "franka_panda" in ROBOTS and panda.label == "Franka Emika Panda"
    joints = tuple(mj.joint(j).name for j in range(mj.njnt))
    assert panda.joint_names == joints and panda.n == 7
    # each link's body bears its joint's name (the lab keys a link's parameters by it) and that joint turns it
    for j, name in enumerate(joints):
        assert mj.body(name).id == mj.jnt_bodyid[j] and mj.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
    assert [mj.actuator(a).name for a in range(mj.nu)] == list(joints)
    d = read_descriptor(panda.descriptor_path)
    assert mj.site(d["links"]["hand"]).id >= 0 and mj.body(panda.elbow_body).name == panda.push_body
    assert panda.joint_index(panda.wrist_joints) == (4, 5, 6)
    np.testing.assert_array_equal(mj.key(d["mjcf"]["default_posture"]).qpos, panda.q_default)
    # limits: the motors' control and force ranges are the torque limits, symmetric, and every posture lies inside
    np.testing.assert_array_equal(mj.actuator_ctrlrange[:, 1], panda.torque_limits)
    np.testing.assert_array_equal(mj.actuator_forcerange, mj.actuator_ctrlrange)
    np.testing.assert_array_equal(mj.actuator_ctrlrange[:, 0], -panda.torque_limits)
    assert np.all(panda.q_min < panda.q_max)
    vel = mj.numeric("velocity_limits").data
    assert vel.shape == (7,) and np.all(vel > 0)
    for q in (panda.q_default, panda.q_rest):
        assert np.all(q > panda.q_min) and np.all(q < panda.q_max)
    # the default posture: elbow bent (joint4 well away from both limits), the hand in front of the base, above it
    assert min(panda.q_default[3] - panda.q_min[3], panda.q_max[3] - panda.q_default[3]) > 0.5
    assert panda.task_center[0] > 0.2 and panda.task_center[2] > 0.2
    # every geom is a visual: no collision, no mass (the bodies' inertials are explicit); the views draw each link
    assert mj.ngeom >= 10 and not mj.geom_contype.any() and not mj.geom_conaffinity.any()
    drawn = {g.body for g in visual_geoms(mj)}
    assert set(joints) <= drawn and len(visual_geoms(mj)) == mj.ngeom


def test_the_mjcf_is_frankas_modified_dh_chain_at_random_postures(panda, mj):
    """Each body frame i is DH frame i and the hand site is the flange (frame 8), to 1e-9, at 50 random postures
    within the limits and at the default posture."""
    d = mujoco.MjData(mj)
    rng = np.random.default_rng(41)
    sid = mj.site(panda.hand_site).id
    worst = 0.0
    for q in [panda.q_default, *rng.uniform(panda.q_min, panda.q_max, (50, 7))]:
        d.qpos[:] = q
        mujoco.mj_kinematics(mj, d)
        frames = dh_frames(q)
        for name, T in zip(panda.joint_names, frames):
            b = mj.body(name).id
            worst = max(worst, np.abs(d.xpos[b] - T[:3, 3]).max(), np.abs(d.xmat[b].reshape(3, 3) - T[:3, :3]).max())
        worst = max(worst, np.abs(d.site_xpos[sid] - frames[7][:3, 3]).max(),
                    np.abs(d.site_xmat[sid].reshape(3, 3) - frames[7][:3, :3]).max())
    assert worst < 1e-9, worst


def _mujoco_terms(m, d, q, qd, sid):
    d.qpos[:], d.qvel[:] = q, qd
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jp, jr, sid)
    h, p = d.qfrc_bias.copy(), d.site_xpos[sid].copy()
    d.qvel[:] = 0
    mujoco.mj_forward(m, d)
    return dict(M=M, h=h, g=d.qfrc_bias.copy(), J=np.vstack((jp, jr)), p=p)


def test_mujoco_and_pinocchio_agree_on_the_panda_at_random_states(panda, mj):
    """M(q), g(q), C + g and the hand's Jacobian and position of MuJoCo and of pinocchio's model of the same file
    (the controller's `exact` model, the plant's own inertials) agree to 1e-8 at 50 random states."""
    model = osl.controller_model(panda)
    d = mujoco.MjData(mj)
    sid = mj.site(panda.hand_site).id
    rng = np.random.default_rng(7)
    for _ in range(50):
        q, qd = rng.uniform(panda.q_min, panda.q_max), rng.uniform(-2.0, 2.0, 7)
        ref = _mujoco_terms(mj, d, q, qd, sid)
        t = model.terms(q, qd)
        for key, want in ref.items():
            np.testing.assert_allclose(getattr(t, key), want, atol=1e-8, rtol=0, err_msg=key)
        assert np.linalg.eigvalsh(ref["M"]).min() > 0


def _mjcf_link(m, name):
    """(mass, COM, inertia about the COM in the body frame) of an MJCF body."""
    b = m.body(name).id
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, m.body_iquat[b])
    R = R.reshape(3, 3)
    return m.body_mass[b], m.body_ipos[b].copy(), R @ np.diag(m.body_inertia[b]) @ R.T


def test_the_identified_set_is_the_mjcfs_inertials_physically_valid_with_friction(panda, mj):
    gaz = load_params(panda.params_dir / "gaz2019_identified.txt", panda.joint_names)
    assert physical_problems(gaz) == []
    for name, lp in gaz.items():
        assert lp.is_physically_valid(), name
        m, c, I_c = _mjcf_link(mj, name)
        assert lp.m == pytest.approx(m, rel=1e-9)
        np.testing.assert_allclose(lp.c, c, atol=1e-9, rtol=0, err_msg=name)
        np.testing.assert_allclose(lp.I_c, I_c, atol=1e-9, rtol=0, err_msg=name)
        assert lp.viscous == 0.0 and lp.coulomb > 0  # the sigmoid friction, as its level (README.md, "Friction")
    # the plant with this set and its friction builds, and its friction is the set's
    sim = osl.Simulation(panda, params=gaz, friction=gaz)
    np.testing.assert_array_equal(sim.coulomb, [gaz[j].coulomb for j in panda.joint_names])
    assert sim.model.body_subtreemass[0] == pytest.approx(sum(p.m for p in gaz.values()), rel=1e-9)


def test_the_nominal_set_loads_as_the_controllers_model_and_differs_from_the_plant(panda, mj):
    """franka_description's set: positive masses and positive-definite COM inertias (what the house checks), the
    controller's model takes it, and its M and g differ from the plant's (the identified set's)."""
    nominal = load_params(panda.params_dir / "franka_nominal.txt", panda.joint_names)
    assert physical_problems(nominal) == []
    # link 4's COM inertia breaks the triangle inequality in the description itself (README.md): the others do not
    assert [n for n, lp in nominal.items() if not lp.is_physically_valid()] == ["joint4"]
    model, exact = osl.controller_model(panda, "franka_nominal"), osl.controller_model(panda)
    masses = [model.model.inertias[j].mass for j in range(1, 8)]
    np.testing.assert_allclose(masses, [nominal[n].m for n in panda.joint_names], rtol=1e-12)
    q = panda.q_default
    dM = np.linalg.norm(model.terms(q, np.zeros(7)).M - exact.terms(q, np.zeros(7)).M)
    assert dM / np.linalg.norm(exact.terms(q, np.zeros(7)).M) > 0.01
    assert np.linalg.norm(model.gravity(q) - exact.gravity(q)) > 0.1  # [N m]


def test_gravity_compensation_holds_the_panda_still(panda):
    """The plant (MuJoCo, frictionless) driven by pinocchio's g(q) of the same file stays at its start posture."""
    sim = osl.Simulation(panda)
    sim.reset(panda.q_default)
    model = osl.controller_model(panda)
    for _ in range(540):  # 0.5 s
        sim.step(model.gravity(sim.q()))
    assert np.abs(sim.q() - panda.q_default).max() < 1e-6
    assert np.abs(sim.qd()).max() < 1e-5


def test_under_ideal_the_runs_plant_and_controller_model_agree_at_random_postures(panda):
    """Issue 41, item 3 (first half): a run of the Panda under the `ideal` preset builds, and its plant (MuJoCo,
    the scene) and its controller's model (pinocchio) agree on M(q), g(q) and the hand Jacobian to 1e-8 at 30
    random postures within the limits."""
    from opspace_lab.plant.presets import PRESETS
    from opspace_lab.run.runner import Runner

    run = Runner(panda, PRESETS["ideal"], 5, osl.paper_gains(5), osl.get_task("figure8_slow"))
    np.testing.assert_array_equal(run.center, panda.task_center)
    m = run.sim.model
    d = mujoco.MjData(m)
    sid = m.site(panda.hand_site).id
    rng = np.random.default_rng(3)
    for _ in range(30):
        q = rng.uniform(panda.q_min, panda.q_max)
        ref = _mujoco_terms(m, d, q, np.zeros(7), sid)
        t = run.model.terms(q, np.zeros(7))
        for key in ("M", "g", "J"):
            np.testing.assert_allclose(getattr(t, key), ref[key], atol=1e-8, rtol=0, err_msg=key)
