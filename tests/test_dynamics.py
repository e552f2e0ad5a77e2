"""The controller's pinocchio model against MuJoCo on the plant, and its Jacobians against finite differences."""

import mujoco
import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.model.spatial import orientation_error
from tests.conftest import random_state


def _mujoco_terms(m, d, q, qd, sid):
    d.qpos[:] = q
    d.qvel[:] = qd
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jp, jr, sid)
    jdp, jdr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacDot(m, d, jdp, jdr, d.site_xpos[sid], m.site_bodyid[sid])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, d.site_xmat[sid])
    h = d.qfrc_bias.copy()
    d.qvel[:] = 0
    mujoco.mj_forward(m, d)
    return dict(M=M, h=h, g=d.qfrc_bias.copy(), J=np.vstack((jp, jr)), dJdq=np.concatenate((jdp @ qd, jdr @ qd)),
                p=d.site_xpos[sid].copy(), quat=quat if quat[0] >= 0 else -quat)


def test_exact_model_matches_mujoco_at_100_random_states(robot, exact, rng):
    """M, h = C + g, g, J, J-dot q-dot and the hand pose agree to 1e-8 within the joint limits."""
    m = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
    d = mujoco.MjData(m)
    sid = m.site("hand").id
    for _ in range(100):
        q, qd = random_state(robot, rng)
        ref = _mujoco_terms(m, d, q, qd, sid)
        t = exact.terms(q, qd)
        for key, want in ref.items():
            np.testing.assert_allclose(getattr(t, key), want, atol=1e-8, rtol=0, err_msg=key)
        np.testing.assert_allclose(t.twist, t.J @ qd, atol=1e-12)


def test_jacobian_matches_finite_differences(robot, exact, rng):
    """Linear rows: dp/dq; angular rows: the world-frame rotation rate, from e_o of eq. (72) (= r sin(phi/2))."""
    eps = 1e-6
    for _ in range(10):
        q, _ = random_state(robot, rng)
        t0 = exact.terms(q, np.zeros(7))
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = eps
            tp, tm = exact.terms(q + dq, np.zeros(7)), exact.terms(q - dq, np.zeros(7))
            np.testing.assert_allclose((tp.p - tm.p) / (2 * eps), t0.J[:3, i], atol=1e-7)
            w = (orientation_error(tm.quat, tp.quat)) * 2 / (2 * eps)
            np.testing.assert_allclose(w, t0.J[3:, i], atol=1e-6)


def test_jdot_qdot_matches_finite_differences(robot, exact, rng):
    """J-dot q-dot = d/dt (J(q(t))) q-dot along q(t) = q + t q-dot."""
    eps = 1e-6
    for _ in range(10):
        q, qd = random_state(robot, rng)
        Jp = exact.terms(q + eps * qd, qd).J
        Jm = exact.terms(q - eps * qd, qd).J
        np.testing.assert_allclose((Jp - Jm) / (2 * eps) @ qd, exact.terms(q, qd).dJdq, atol=1e-6)


def test_inverse_dynamics_is_eq1(robot, exact, rng):
    """RNEA(q, qd, qdd) = M qdd + C + g."""
    q, qd = random_state(robot, rng)
    qdd = rng.normal(size=7)
    t = exact.terms(q, qd)
    np.testing.assert_allclose(exact.inverse_dynamics(q, qd, qdd), t.M @ qdd + t.h, atol=1e-10)


def test_sl_identified_model_differs_from_plant_but_keeps_gravity(robot, rng):
    """The raw SL set: same gravity torques as the plant (masses and COMs kept, up to the 1 g links), a different
    M(q), still positive definite (the reference: smallest eigenvalue about 6e-3)."""
    sl, ex = osl.controller_model(robot, "sl_identified"), osl.controller_model(robot, "exact")
    for _ in range(20):
        q, qd = random_state(robot, rng)
        a, b = sl.terms(q, qd), ex.terms(q, qd)
        np.testing.assert_allclose(a.g, b.g, atol=2e-3)
        assert np.linalg.norm(a.M - b.M) / np.linalg.norm(b.M) > 1e-3
        assert np.linalg.eigvalsh(a.M).min() > 0
    assert not all(p.is_physically_valid() for p in sl.link_params().values())


def test_parameter_file_errors_name_the_problem(robot, tmp_path):
    bad = tmp_path / "bad.txt"
    text = (robot.params_dir / "sl_identified.txt").read_text()
    bad.write_text("\n".join(line for line in text.splitlines() if not line.startswith("R_WAA")))
    with pytest.raises(ValueError, match="missing rows for joints R_WAA"):
        osl.controller_model(robot, bad)
    bad.write_text(text.replace("R_EB   0.184753", "R_EB  "))
    with pytest.raises(ValueError, match="joint R_EB has 10 values, expected 11"):
        osl.controller_model(robot, bad)
    bad.write_text(text.replace("3.357057", "nan"))
    with pytest.raises(ValueError, match="non-finite"):
        osl.controller_model(robot, bad)
    with pytest.raises(ValueError, match="does not exist"):
        osl.controller_model(robot, tmp_path / "nope.txt")
    with pytest.raises(ValueError, match="unknown parameter set 'best'; allowed: exact, sl_identified"):
        osl.controller_model(robot, "best")
