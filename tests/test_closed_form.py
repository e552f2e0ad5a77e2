"""The closed-loop forms the paper derives for each law, checked on the laws as the runs call them, with every
reference written here from the paper's equations (no numpy copy of a law: tests/test_kernels.py does that).

With a perfect model (the plant = the exact model) each law's torque gives q-ddot = M^-1 (tau - C - g); the paper
states what that joint acceleration does in the task space and in the null space, per controller:

    3: J q-ddot = x_r-ddot - J-dot q-dot (30);  (I - J^+ J) q-ddot = (I - J^+ J) xi_2 of (35), J^+-dot numerical
    4: J q-ddot = x_r-ddot - J-dot q-dot (41);  (I - J^+ J)(q-ddot - xi_2) = 0 (39), xi_2 of (40)
    5: J q-ddot + J-dot q-dot - x_r-ddot = J M^-1 (I - J^+ J) xi_2 (47)-(48): the interference
    6: J q-ddot = x_r-ddot - J-dot q-dot (57);  (I - J^T J-bar^T)(M q-ddot + C + g - tau_null) = 0 (55): C + g
       compensated in the task space only (Section 3.3.2)
    7: J q-ddot = x_r-ddot - J-dot q-dot (61);  (I - J^T J-bar^T)(M q-ddot - tau_null) = 0 (62)
    8: J q-ddot = x_r-ddot - J-dot q-dot (67);  (I - J-bar J)(q-ddot - q0-ddot) = 0 (68)

Each null-space form holds for its own law and fails for the others (tested too): a swap of two laws in the
dispatch, M moved in or out of a null space, or a projection dropped breaks one. The orientation error (72) is
checked by footnote 3's reason for its sign: the angular velocities are in world coordinates, so a hand turned
by phi about a world axis r from its target has e_o = r sin(phi/2) and eq. (75)'s omega_r = -K_o e_o turns it back
about r; with Yuan's (1988) sign e_o is r in the target's own frame and the hand is turned about another axis.
The velocity laws' reference (11) maps into x_r-dot (10) and descends the cost g of eq. (9) in the null space;
controller 1's eq. (13) integrates (the windup of Section 3.1.1).
"""

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.control import kernels as K
from opspace_lab.model import spatial
from tests.conftest import random_state

ATOL = 1e-8  # [m/s^2, rad/s^2, N m]: rounding of 7x7 solves on the exact model


def _pinv(J):
    """J^+ = J^T (J J^T)^-1 (Section 2)."""
    return J.T @ np.linalg.inv(J @ J.T)


def _jbar(J, M):
    """J-bar = M^-1 J^T (J M^-1 J^T)^-1 (eq. (50))."""
    MiJt = np.linalg.solve(M, J.T)
    return MiJt @ np.linalg.inv(J @ MiJt)


def _e_o(quat_d, quat):
    """Eq. (72)'s error as footnote 3 has it: the vector part of quat * conj(quat_d), of the one of +-quat nearer
    quat_d (a rotation of at most pi; +-quat are one orientation, eqs. (70)-(71))."""
    e = spatial.quat_mul(quat, spatial.quat_conj(quat_d))
    return e[1:] if e[0] >= 0 else -e[1:]


def _xdd_r(t, target, g):
    """x_r-ddot of eqs. (77)-(79), from the paper."""
    pdd = target.a + g.Kd * (target.v - t.twist[:3]) + g.Kp * (target.p - t.p)
    if target.m == 3:
        return pdd
    wd = target.omegadot + g.Ka * (target.omega - t.twist[3:]) - g.Ko * _e_o(target.quat, t.quat)
    return np.concatenate((pdd, wd))


def _xd_r(t, target, g):
    """x_r-dot of eqs. (74)-(76), from the paper."""
    pd = target.v + g.Kp * (target.p - t.p)
    if target.m == 3:
        return pd
    return np.concatenate((pd, target.omega - g.Ko * _e_o(target.quat, t.quat)))


def _targets(t, rng):
    """A position target and a pose target near the hand (the pose turned 0.3 rad about a random axis), with
    random velocities and accelerations."""
    p, v, a = t.p + rng.normal(size=3) * 0.02, rng.normal(size=3) * 0.1, rng.normal(size=3)
    quat = spatial.quat_mul(spatial.quat_from_axis_angle(rng.normal(size=3), 0.3), t.quat)
    return [osl.Target(p, v, a), osl.Target(p, v, a, quat=quat, omega=rng.normal(size=3) * 0.3,
                                            omegadot=rng.normal(size=3))]


def _states(robot, exact, rng, count=8):
    for _ in range(count):
        q, qd = random_state(robot, rng, 1.0)
        t = exact.terms(q, qd)
        for target in _targets(t, rng):
            yield q, qd, t, target


def _xi2(q, qd, g):
    """xi_2 = -K_qd q-dot - alpha grad g, grad g = K_w (q - q_rest) (eqs. (9), (40), (46), (60), (66))."""
    return -g.Kqd * qd - g.alpha * g.Kw * (q - g.q_rest)


def _null_residuals(t, q, qd, qdd, m, g):
    """The residual of each of the null-space forms (39), (55), (62), (68) for the joint acceleration qdd."""
    J, M = t.J[:m], t.M
    Jbar, xi2 = _jbar(J, M), _xi2(q, qd, g)
    N_kin, N_dyn_t, N_dyn = np.eye(7) - _pinv(J) @ J, np.eye(7) - J.T @ Jbar.T, np.eye(7) - Jbar @ J
    return {4: N_kin @ (qdd - xi2), 6: N_dyn_t @ (M @ qdd + t.h - xi2), 7: N_dyn_t @ (M @ qdd - xi2),
            8: N_dyn @ (qdd - xi2)}


def _qdd(number, exact, q, qd, t, target):
    ctrl = osl.make_controller(number, exact)
    ctrl.reset(q, qd)
    tau = ctrl.torque(q, qd, target, 1 / 1080)
    return np.linalg.solve(t.M, tau - t.h), ctrl.gains


def _turned(quat_d, axis, phi):
    """quat_d turned by phi about the world axis `axis` (applied after quat_d: a world-frame rotation)."""
    return spatial.quat_mul(spatial.quat_from_axis_angle(axis, phi), quat_d)


def test_eq72_measures_the_error_in_world_coordinates_footnote_3(rng):
    """Footnote 3: eq. (72)'s sign of [eps_d x] eps makes e_o the error in world coordinates: a hand turned by
    phi about the world axis r from any target has e_o = r sin(phi/2), and so does its -quat (the same
    orientation, eqs. (70)-(71)); Yuan's sign would give the axis in the target's frame, R_d^T r sin(phi/2)."""
    for _ in range(50):
        quat_d = spatial.quat_from_axis_angle(rng.normal(size=3), rng.uniform(0.5, 3.0))
        r = rng.normal(size=3)
        r /= np.linalg.norm(r)
        phi = rng.uniform(0.2, 2.5) * rng.choice((-1.0, 1.0))
        quat = _turned(quat_d, r, phi)
        for sign in (1.0, -1.0):
            np.testing.assert_allclose(K.orientation_error(quat_d, sign * quat), r * np.sin(phi / 2), atol=1e-12)
        np.testing.assert_allclose(K.orientation_error(quat_d, quat_d), 0, atol=1e-15)
        local = spatial.quat_mul(spatial.quat_conj(quat_d), quat)[1:]  # Yuan's sign: the target's frame
        assert np.linalg.norm(local - r * np.sin(phi / 2)) > 1e-3  # which a wrong sign would give instead


def test_eq75_turns_the_hand_back_about_its_own_world_axis(rng):
    """Eqs. (72), (75): integrating the hand's orientation under omega = omega_r = -K_o e_o (omega_d = 0, world
    coordinates) brings it back to the target about the axis it was turned about, the angle obeying
    phi' = -K_o sin(phi/2) (e_o = r sin(phi/2)): after 1 s at K_o = 5 from 2 rad, phi is the closed form's."""
    Ko, dt = 5.0, 1e-4
    target_gains = K.gain_vector(osl.paper_gains(5).replace(Ko=np.full(3, Ko)))
    for _ in range(3):
        quat_d = spatial.quat_from_axis_angle(rng.normal(size=3), rng.uniform(1.0, 3.0))
        r = rng.normal(size=3)
        r /= np.linalg.norm(r)
        quat, phi = _turned(quat_d, r, 2.0), 2.0
        x_d = osl.Target(np.zeros(3), quat=quat_d).vector()
        for _ in range(int(1.0 / dt)):
            omega = K.velocity_reference(np.zeros(3), quat, x_d, target_gains, 6)[3:]  # eq. (75)
            quat = spatial.quat_mul(spatial.quat_from_axis_angle(omega, np.linalg.norm(omega) * dt), quat)
            phi += -Ko * np.sin(phi / 2) * dt
        e = spatial.quat_mul(quat, spatial.quat_conj(quat_d))
        e = e if e[0] >= 0 else -e
        angle = 2 * np.arctan2(np.linalg.norm(e[1:]), e[0])
        assert angle == pytest.approx(phi, rel=1e-3)
        np.testing.assert_allclose(e[1:] / np.linalg.norm(e[1:]), r, atol=1e-6)  # about the same world axis


def _moving_target(t, c, quat0, axis, rate):
    """A target that moves: p_d = c + A sin(w t) per axis, and turns about `axis` at `rate` [rad/s] (omega_d)."""
    A, w = np.array([0.05, 0.03, -0.04]), 2 * np.pi / np.array([2.0, 1.5, 2.5])
    p, v, a = c + A * np.sin(w * t), A * w * np.cos(w * t), -A * w**2 * np.sin(w * t)
    quat = spatial.quat_mul(spatial.quat_from_axis_angle(axis, rate * t), quat0)
    return osl.Target(p, v, a, quat=quat, omega=rate * axis, omegadot=np.zeros(3))


def _angle_about(quat, quat_d, axis):
    """The signed angle of quat from quat_d about `axis` (the rotation quat * conj(quat_d), taken about it)."""
    e = spatial.quat_mul(quat, spatial.quat_conj(quat_d))
    e = e if e[0] >= 0 else -e
    return 2 * np.arctan2(e[1:] @ axis, e[0])


def _spin(quat, omega, dt):
    """quat turned by the world angular velocity omega for dt."""
    return spatial.quat_mul(spatial.quat_from_axis_angle(omega, np.linalg.norm(omega) * dt), quat)


def test_the_acceleration_reference_closes_the_loop_as_eq41(rng):
    """Eqs. (41), (77)-(79) in closed loop: a hand that accelerates as x_r-ddot (what every law 3, 4, 6-8 makes
    it do with a perfect model) tracks a moving, turning target with the error of e'' + Kd e' + Kp e = 0 along
    each axis, from 2 cm off at the target's speed, whatever the target does (the feed-forward cancels it), and
    turns back about the target's own axis as phi'' = -Ka phi' - Ko sin(phi/2) (e_o of eq. (72))."""
    g = osl.paper_gains(5)
    gv, Kp, Kd, Ko, Ka = K.gain_vector(g), g.Kp[0], g.Kd[0], g.Ko[0], g.Ka[0]
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    c, quat0, rate, dt = np.array([0.3, 0.2, -0.1]), spatial.quat_from_axis_angle(rng.normal(size=3), 1.0), 0.8, 1e-4
    x = _moving_target(0.0, c, quat0, axis, rate)
    e0 = np.array([0.02, -0.01, 0.015])
    p, v = x.p - e0, x.v.copy()
    quat, omega, phi, phid = _turned(x.quat, axis, 0.3), x.omega.copy(), 0.3, 0.0
    for k in range(int(1.0 / dt)):
        x = _moving_target(k * dt, c, quat0, axis, rate)
        xdd = K.acceleration_reference(p, np.concatenate((v, omega)), quat, x.vector(), gv, 6)
        v += xdd[:3] * dt
        p += v * dt
        omega += xdd[3:] * dt
        quat = _spin(quat, omega, dt)
        phid += (-Ka * phid - Ko * np.sin(phi / 2)) * dt
        phi += phid * dt
    x = _moving_target(int(1.0 / dt) * dt, c, quat0, axis, rate)
    s = int(1.0 / dt) * dt
    wn, z = np.sqrt(Kp), Kd / (2 * np.sqrt(Kp))
    wd = wn * np.sqrt(1 - z**2)
    closed = e0 * np.exp(-z * wn * s) * (np.cos(wd * s) + z * wn / wd * np.sin(wd * s))
    np.testing.assert_allclose(x.p - p, closed, rtol=0, atol=2e-5)
    assert _angle_about(quat, x.quat, axis) == pytest.approx(phi, abs=2e-4)
    assert abs(phi) < 0.3 * 0.05  # and it did turn back


def test_the_velocity_reference_closes_the_loop_as_eq10(rng):
    """Eqs. (10), (74)-(76) in closed loop: a hand that moves at x_r-dot (what the velocity laws 1 and 2 servo it
    to) follows a moving, turning target with e' = -Kp e, e = e0 exp(-Kp t), and turns back about the target's
    axis as phi' = -Ko sin(phi/2), whatever the target's own motion (the feed-forward p_d-dot, omega_d)."""
    g = osl.paper_gains(1)
    gv, Kp, Ko = K.gain_vector(g), g.Kp[0], g.Ko[0]
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    c, quat0, rate, dt = np.array([0.3, 0.2, -0.1]), spatial.quat_from_axis_angle(rng.normal(size=3), 1.0), 0.8, 1e-4
    x = _moving_target(0.0, c, quat0, axis, rate)
    e0 = np.array([0.02, -0.01, 0.015])
    p, quat, phi = x.p - e0, _turned(x.quat, axis, 0.3), 0.3
    steps = int(0.2 / dt)
    for k in range(steps):
        x = _moving_target(k * dt, c, quat0, axis, rate)
        xd = K.velocity_reference(p, quat, x.vector(), gv, 6)
        p = p + xd[:3] * dt
        quat = _spin(quat, xd[3:], dt)
        phi += -Ko * np.sin(phi / 2) * dt
    x = _moving_target(steps * dt, c, quat0, axis, rate)
    np.testing.assert_allclose(x.p - p, e0 * np.exp(-Kp * steps * dt), rtol=0, atol=2e-5)
    assert _angle_about(quat, x.quat, axis) == pytest.approx(phi, abs=2e-3)
    assert abs(phi) < 0.3 * 0.05


def test_the_task_references_are_eqs_74_to_79(exact, robot, rng):
    """x_r-dot (74)-(76) and x_r-ddot (77)-(79) as the laws compute them, with target velocities, accelerations
    and angular velocities not zero (the feed-forward terms), against the paper's equations written here."""
    for _, _, t, target in _states(robot, exact, rng, 6):
        g = osl.paper_gains(5)
        gv, x = K.gain_vector(g), target.vector()
        np.testing.assert_allclose(K.velocity_reference(t.p, t.quat, x, gv, target.m), _xd_r(t, target, g),
                                   rtol=0, atol=1e-10)
        np.testing.assert_allclose(K.acceleration_reference(t.p, t.twist, t.quat, x, gv, target.m),
                                   _xdd_r(t, target, g), rtol=0, atol=1e-10)


def test_eq11_maps_into_the_task_and_descends_the_cost_in_the_null_space(robot, exact, rng):
    """Eq. (11): J q_r-dot = x_r-dot of eq. (10) (J J^+ = I), and the null-space part of q_r-dot is
    -alpha (I - J^+ J) grad g, along which the cost g of eq. (9) decreases: grad g . q_r-dot_null < 0."""
    for q, _, t, target in _states(robot, exact, rng):
        g = osl.paper_gains(1)
        m = target.m
        J = t.J[:m]
        qd_r = K.velocity_reference_joint(J, t.p, t.quat, target.vector(), K.gain_vector(g), q)
        N, grad = np.eye(7) - _pinv(J) @ J, g.Kw * (q - g.q_rest)
        assert grad @ (N @ qd_r) < 0  # the null-space motion descends the cost
        np.testing.assert_allclose(J @ qd_r, _xd_r(t, target, g), rtol=0, atol=1e-9)
        np.testing.assert_allclose(N @ qd_r, -g.alpha * N @ grad, rtol=0, atol=1e-9)


@pytest.mark.parametrize("number", [4, 6, 7, 8])
def test_task_and_null_space_dynamics_are_each_laws_own(number, robot, exact, rng):
    """Eqs. (41)/(39), (57)/(55), (61)/(62), (67)/(68): the hand's acceleration is x_r-ddot (so e'' + Kd e' + Kp e
    = 0), and the law's own null-space form holds, at random states, for position and pose targets; every other
    law's null-space form fails there (so two laws exchanged, or a projector changed, are seen)."""
    for q, qd, t, target in _states(robot, exact, rng):
        m = target.m
        qdd, g = _qdd(number, exact, q, qd, t, target)
        np.testing.assert_allclose(t.J[:m] @ qdd + t.dJdq[:m], _xdd_r(t, target, g), rtol=0, atol=ATOL)
        res = _null_residuals(t, q, qd, qdd, m, g)
        np.testing.assert_allclose(res.pop(number), 0, rtol=0, atol=ATOL)
        for other, r in res.items():
            assert np.abs(r).max() > 1e-3, (number, other)


def test_controller5_task_error_is_driven_by_its_null_space_torque(robot, exact, rng):
    """Eqs. (47)-(48): controller 5's hand acceleration is x_r-ddot plus J M^-1 (I - J^+ J) xi_2, which is not
    zero: its null-space torque interferes with the task (the M the paper leaves out of its null space)."""
    for q, qd, t, target in _states(robot, exact, rng):
        m = target.m
        qdd, g = _qdd(5, exact, q, qd, t, target)
        J = t.J[:m]
        interference = J @ np.linalg.solve(t.M, (np.eye(7) - _pinv(J) @ J) @ _xi2(q, qd, g))
        np.testing.assert_allclose(J @ qdd + t.dJdq[:m] - _xdd_r(t, target, g), interference, rtol=0, atol=ATOL)
        assert np.linalg.norm(interference) > 1e-3
        np.testing.assert_allclose(np.linalg.solve(t.M, (np.eye(7) - _pinv(J) @ J) @ _xi2(q, qd, g)),
                                   qdd - _pinv(J) @ (_xdd_r(t, target, g) - t.dJdq[:m]), rtol=0, atol=ATOL)


def test_controller3_null_space_follows_eq35(robot, exact, rng):
    """Eqs. (30), (34)-(35): on its second step (J^+-dot the backward difference of J^+ over the step), controller
    3's hand acceleration is x_r-ddot and its null-space acceleration (I - J^+ J) q-ddot is (I - J^+ J) xi_2 with
    xi_2 = J^+-dot J (q-dot - xi_1) + xi_1-dot - K_N (I - J^+ J)(q-dot - xi_1), xi_1 = -alpha grad g."""
    dt = 1 / 1080
    for _ in range(6):
        q0, qd = random_state(robot, rng, 1.0)
        q = q0 + qd * dt
        t0, t = exact.terms(q0, qd), exact.terms(q, qd)
        for target in _targets(t, rng):
            m = target.m
            ctrl = osl.make_controller(3, exact)
            ctrl.reset(q0, qd)
            ctrl.torque(q0, qd, target, dt)
            qdd = np.linalg.solve(t.M, ctrl.torque(q, qd, target, dt) - t.h)
            g, J = ctrl.gains, t.J[:m]
            Jp, N = _pinv(J), np.eye(7) - _pinv(J) @ J
            np.testing.assert_allclose(J @ qdd + t.dJdq[:m], _xdd_r(t, target, g), rtol=0, atol=1e-7)
            xi1, xi1_dot = -g.alpha * g.Kw * (q - g.q_rest), -g.alpha * g.Kw * qd
            Jp_dot = (Jp - _pinv(t0.J[:m])) / dt
            xi2 = Jp_dot @ J @ (qd - xi1) + xi1_dot - g.KN * (N @ (qd - xi1))
            np.testing.assert_allclose(N @ qdd, N @ xi2, rtol=0, atol=1e-6)
            assert np.abs(N @ (g.KN * (N @ (qd - xi1)))).max() > 1e-2  # K_N's term is there to be seen


def test_controller1_winds_up_when_the_arm_is_held(robot, exact):
    """Section 3.1.1: eq. (13) integrates q_r-dot, so with the arm held still (constrained) away from its target
    q_r runs away from q step by step, and the torque grows with it, step by step: windup."""
    q, qd = robot.q_default.copy(), np.zeros(7)
    t = exact.terms(q, qd)
    ctrl = osl.make_controller(1, exact)
    ctrl.reset(q, qd)
    target = osl.Target(t.p + np.array([0.02, 0.0, 0.0]))
    dt = 1 / 540
    gaps, pulls = [], []
    for _ in range(60):
        tau = ctrl.torque(q, qd, target, dt)
        gaps.append(np.linalg.norm(ctrl.q_r - q))
        pulls.append(np.linalg.norm(tau - t.g))
    np.testing.assert_allclose(np.diff(gaps), np.diff(gaps)[0], rtol=1e-6)  # q_r-dot the same each step, held
    assert gaps[0] > 1e-4 and gaps[-1] == pytest.approx(60 * gaps[0], rel=1e-6)
    assert np.all(np.diff(pulls) > 0)


def test_controller1_held_torque_is_eq14_written_out(robot, exact):
    """Eq. (14) written out, held as above: tau = M(q_r) q_r-ddot + C + g at q_r + K_qd (q_r-dot - q-dot) +
    K_qp (q_r - q), q_r-ddot = 0 once q_r-dot repeats (a restated equation: tests/mutants.py runs it with the
    copies, not as a property)."""
    q, qd = robot.q_default.copy(), np.zeros(7)
    ctrl = osl.make_controller(1, exact)
    ctrl.reset(q, qd)
    target = osl.Target(exact.terms(q, qd).p + np.array([0.02, 0.0, 0.0]))
    for _ in range(10):
        tau = ctrl.torque(q, qd, target, 1 / 540)
    g = ctrl.gains
    np.testing.assert_allclose(tau - exact.inverse_dynamics(ctrl.q_r, ctrl.qd_r, np.zeros(7)),
                               g.Kqd * ctrl.qd_r + g.Kqp * (ctrl.q_r - q), rtol=0, atol=1e-9)
