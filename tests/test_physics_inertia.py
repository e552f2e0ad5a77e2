"""control.inertia: the hand's task-space inertia (Section 3.3, eq. (50)) and controller 5's null-space leak
(eq. (48)), each against an independent computation: identities, the kinetic energy, MuJoCo's own M and Jacobian,
and pinocchio's forward dynamics (ABA) with and without the null-space torque."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import opspace_lab as osl
from opspace_lab.control import inertia as I
from tests.conftest import random_state
from tests.support import mujoco_m_j


@pytest.fixture(scope="module")
def hand(exact):
    return I.HandModel(exact.model, exact.frame_id)


def test_hand_model_is_mujocos_M_and_site_jacobian(robot, hand, rng):
    """HandModel's M and J (rows [linear; angular], world-aligned at the hand) equal MuJoCo's mj_fullM and
    mj_jacSite on the plant's file at 20 random postures (the exact model: same inertias)."""
    m = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
    d = mujoco.MjData(m)
    sid = m.site("hand").id
    for _ in range(20):
        q, _ = random_state(robot, rng)
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        M_mj, J_mj = mujoco_m_j(m, d, sid)
        M, J = hand.terms(q)
        assert np.allclose(M, M_mj, atol=1e-8) and np.allclose(J, J_mj, atol=1e-8)


def test_lambda_inverts_the_mobility_and_j_bar_is_a_right_inverse(robot, hand, rng):
    """Lambda J M^-1 J^T = I for the position rows (3x3) and the whole hand (6x6); J J-bar = I; Lambda is SPD."""
    for _ in range(20):
        q, _ = random_state(robot, rng)
        M, J = hand.terms(q)
        for Jm in (J[:3], J):
            L = I.task_inertia(M, Jm)
            k = Jm.shape[0]
            assert np.allclose(L @ Jm @ np.linalg.solve(M, Jm.T), np.eye(k), atol=1e-9)
            assert np.allclose(Jm @ I.consistent_pinv(M, Jm), np.eye(k), atol=1e-9)
            assert np.allclose(L, L.T) and np.linalg.eigvalsh(L).min() > 0


def test_kinetic_energy_of_a_hand_velocity_is_the_same_in_task_and_joint_space(robot, hand, rng):
    """For q-dot = J-bar x-dot (the range of the dynamically consistent pseudo-inverse), 1/2 x-dot^T Lambda x-dot =
    1/2 q-dot^T M q-dot with x-dot = J q-dot; a q-dot with a null-space part has more energy than its hand's."""
    for _ in range(20):
        q, _ = random_state(robot, rng)
        M, J = hand.terms(q)
        Jp = J[:3]
        L, Jbar = I.task_inertia(M, Jp), I.consistent_pinv(M, Jp)
        xd = rng.normal(size=3)
        qd = Jbar @ xd
        assert np.allclose(Jp @ qd, xd)
        assert 0.5 * xd @ L @ xd == pytest.approx(0.5 * qd @ M @ qd, rel=1e-9)
        extra = qd + I.pinv_null_torque(Jp, rng.normal(size=robot.n))  # same hand velocity, plus null motion
        assert np.allclose(Jp @ extra, xd)
        assert 0.5 * extra @ M @ extra > 0.5 * xd @ L @ xd


def test_ellipsoid_axes_rebuild_lambda_as_a_rotation(robot, hand, rng):
    """V diag(w) V^T = Lambda, V a proper rotation, w ascending and positive; rotation_wxyz gives V back."""
    for _ in range(10):
        q, _ = random_state(robot, rng)
        M, J = hand.terms(q)
        L = I.task_inertia(M, J[:3])
        w, V = I.ellipsoid(L)
        assert np.allclose(V @ np.diag(w) @ V.T, L) and np.linalg.det(V) == pytest.approx(1.0)
        assert np.all(np.diff(w) >= 0) and w[0] > 0
        qw = I.rotation_wxyz(V)
        R = pin.Quaternion(qw[0], qw[1], qw[2], qw[3]).toRotationMatrix()
        assert np.allclose(R, V, atol=1e-9)


def test_the_ellipsoid_refuses_a_wrong_shape_or_nan():
    with pytest.raises(ValueError, match="3x3"):
        I.ellipsoid(np.eye(2))
    with pytest.raises(ValueError, match="3x3"):
        I.ellipsoid(np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match=r"M must be \(n, n\)"):
        I.task_inertia(np.eye(7), np.ones((3, 6)))


def _hand_acceleration(model, data, frame_id, q, qd, tau) -> np.ndarray:
    """The hand's linear and angular classical acceleration (world-aligned) under torque tau, by ABA."""
    qdd = pin.aba(model, data, q, qd, tau)
    pin.forwardKinematics(model, data, q, qd, qdd)
    a = pin.getFrameClassicalAcceleration(model, data, frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return np.concatenate((a.linear, a.angular))


@pytest.mark.parametrize("rows", [3, 6])
def test_leak_is_the_forward_dynamics_difference_with_and_without_5s_null_torque(robot, exact, hand, rng, rows):
    """Eq. (48): the hand's acceleration by ABA with controller 5's torque minus with that torque less its null
    term (I - J^+ J) xi_2 equals leak(M, J, xi_2), for a position task (3 rows) and position + orientation (6),
    at 20 random states with the paper's gains for 5; and it is not zero (the interference eq. (48) is about)."""
    g = osl.paper_gains(5)
    data = exact.model.createData()
    biggest = 0.0
    for _ in range(20):
        q, qd = random_state(robot, rng)
        M, J = hand.terms(q)
        Jm = J[:rows]
        xi2 = I.null_command(q, qd, g.Kqd, g.alpha, g.Kw, g.q_rest)
        tau_task = rng.normal(scale=5.0, size=robot.n)  # any range torque and gravity: they cancel in the difference
        with_null = _hand_acceleration(exact.model, data, exact.frame_id, q, qd, tau_task + I.pinv_null_torque(Jm, xi2))
        without = _hand_acceleration(exact.model, data, exact.frame_id, q, qd, tau_task)
        got = I.leak(M, Jm, xi2)
        assert np.allclose(got, (with_null - without)[:rows], atol=1e-8 * max(1.0, np.abs(got).max()))
        biggest = max(biggest, float(np.linalg.norm(got[:3])))
    assert biggest > 0.1  # [m/s^2]: 5's null torque does move the hand


def test_a_dynamically_consistent_null_torque_leaks_nothing(robot, hand, rng):
    """J M^-1 (I - J^T J-bar^T) tau = 0 (eqs. (55), (58): the force laws' null space), while the same tau through
    5's projector (I - J^+ J) reaches the hand."""
    for _ in range(20):
        q, _ = random_state(robot, rng)
        M, J = hand.terms(q)
        tau = rng.normal(scale=10.0, size=robot.n)
        consistent = I.task_acceleration(M, J[:3], I.consistent_null_torque(M, J[:3], tau))
        assert np.abs(consistent).max() < 1e-9
        assert np.linalg.norm(I.leak(M, J[:3], tau)) > 1e-3


def test_null_command_is_eq_46(robot):
    """xi_2 = -K_qd q-dot - alpha K_w (q - q_rest): zero at rest in q_rest, each term by itself."""
    g = osl.paper_gains(5)
    z = np.zeros(robot.n)
    assert np.allclose(I.null_command(g.q_rest, z, g.Kqd, g.alpha, g.Kw, g.q_rest), 0.0)
    assert np.allclose(I.null_command(g.q_rest, np.ones(robot.n), g.Kqd, g.alpha, g.Kw, g.q_rest), -g.Kqd)
    assert np.allclose(I.null_command(g.q_rest + 1.0, z, g.Kqd, g.alpha, g.Kw, g.q_rest), -g.alpha * g.Kw)
