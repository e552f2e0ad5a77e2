"""One contract over every registered controller, and each controller's equations checked on the exact model."""

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.control.registry import LAWS
from opspace_lab.model import spatial
from tests.conftest import random_state
from tests.numpy_laws import acceleration_reference, grad_cost, inertia_weighted_pinv, pinv

NUMBERS = sorted(LAWS)  # everything registered


def _targets(t, rng):
    """A position target and a pose target near the hand, with random velocity and acceleration."""
    p = t.p + rng.normal(size=3) * 0.01
    v, a = rng.normal(size=3) * 0.1, rng.normal(size=3)
    dq = spatial.quat_from_axis_angle(rng.normal(size=3), 0.05)
    quat = spatial.quat_mul(dq, t.quat)
    return [osl.Target(p, v, a), osl.Target(p, v, a, quat=quat, omega=rng.normal(size=3) * 0.1,
                                            omegadot=rng.normal(size=3))]


def test_registry_numbers_and_names(exact):
    assert NUMBERS == list(range(1, 9))
    for n, info in osl.CONTROLLERS.items():
        assert info.number == n and osl.make_controller(n, exact).info is info
        assert osl.controller_info(info.name) is info and osl.controller_info(str(n)) is info
        assert info.label


@pytest.mark.parametrize("number", NUMBERS)
def test_contract_finite_shape_deterministic(number, robot, exact, rng):
    """Finite torques of shape (7,); two fresh controllers fed the same sequence command the same torques."""
    states = [random_state(robot, rng, 0.5) for _ in range(5)]
    for m in (3, 6):
        outs = []
        for _ in range(2):
            ctrl = osl.make_controller(number, exact, osl.paper_gains(number, "high", robot))
            ctrl.reset(*states[0])
            seq = []
            for q, qd in states:
                target = _targets(exact.terms(q, qd), np.random.default_rng(1))[m == 6]
                tau = ctrl.torque(q, qd, target, 1 / 1080)
                assert tau.shape == (7,) and np.all(np.isfinite(tau))
                seq.append(tau)
            outs.append(np.array(seq))
        np.testing.assert_array_equal(outs[0], outs[1])


@pytest.mark.parametrize("number", NUMBERS)
def test_contract_a_non_finite_torque_raises(number, robot, exact):
    """Every law checks its torque: a NaN or inf reaching it (here through the packed target that the runner
    hands to `command` unchecked) raises FloatingPointError instead of reaching the arm."""
    q, qd = robot.q_default.copy(), np.zeros(7)
    t = exact.terms(q, qd)
    for m, target in ((3, osl.Target(t.p)), (6, osl.Target(t.p, quat=t.quat))):
        for bad in (np.nan, np.inf):
            ctrl = osl.make_controller(number, exact)
            ctrl.reset(q, qd)
            x_d = target.vector().copy()
            x_d[0] = bad
            with pytest.raises(FloatingPointError, match="non-finite torque"):
                ctrl.command(q, qd, x_d, m, 1 / 1080)


@pytest.mark.parametrize("number", NUMBERS)
@pytest.mark.parametrize("orientation", [False, True])
def test_gravity_compensation_at_rest(number, orientation, robot, exact):
    """At the rest posture, at rest, with zero task error, every controller commands gravity compensation, except
    the Gauss controller, which by eq. (56) compensates gravity only in operational space: tau = J^T J-bar^T g."""
    q, qd = robot.q_rest.copy(), np.zeros(7)
    t = exact.terms(q, qd)
    target = osl.Target(t.p, quat=t.quat) if orientation else osl.Target(t.p)
    ctrl = osl.make_controller(number, exact)
    ctrl.reset(q, qd)
    for _ in range(3):  # also after the numerical derivatives of controllers 1-3 have a history
        tau = ctrl.torque(q, qd, target, 1 / 1080)
    if number == 6:
        J = t.J[: target.m]
        Jbar, _ = inertia_weighted_pinv(J, t.M)
        np.testing.assert_allclose(tau, J.T @ (Jbar.T @ t.g), atol=1e-9)
        assert np.linalg.norm(tau - t.g) > 1e-3  # and that is genuinely not g
    else:
        np.testing.assert_allclose(tau, t.g, atol=1e-9)


def _closed_loop(ctrl, exact, q, qd, target):
    """The joint and task accelerations the plant (= the exact model) would have under the controller's torque."""
    t = exact.terms(q, qd)
    tau = ctrl.torque(q, qd, target, 1 / 1080)
    qdd = np.linalg.solve(t.M, tau - t.h)
    J, dJdq = t.J[: target.m], t.dJdq[: target.m]
    return t, qdd, J @ qdd + dJdq


@pytest.mark.parametrize("number", [3, 4, 6, 7, 8])
def test_task_space_linearisation(number, robot, exact, rng):
    """Eqs. (30), (41), (57), (61), (67): with a perfect model the hand's acceleration is exactly x_r-ddot, hence
    e'' + Kd e' + Kp e = 0, in both position-only and position + orientation tasks."""
    for _ in range(10):
        q, qd = random_state(robot, rng, 1.0)
        for target in _targets(exact.terms(q, qd), rng):
            ctrl = osl.make_controller(number, exact)
            ctrl.reset(q, qd)
            t, _, xdd = _closed_loop(ctrl, exact, q, qd, target)
            np.testing.assert_allclose(xdd, acceleration_reference(t, target, ctrl.gains), atol=1e-8)


def test_controller5_interference_is_eq48(robot, exact, rng):
    """Eq. (48): under controller 5 the task error is driven by J M^-1 (I - J^+ J)(-K_qd q-dot - alpha grad g)."""
    for _ in range(10):
        q, qd = random_state(robot, rng, 1.0)
        for target in _targets(exact.terms(q, qd), rng):
            ctrl = osl.make_controller(5, exact)
            t, _, xdd = _closed_loop(ctrl, exact, q, qd, target)
            g = ctrl.gains
            J = t.J[: target.m]
            xi2 = -g.Kqd * qd - g.alpha * grad_cost(q, g)
            rhs = J @ np.linalg.solve(t.M, xi2 - pinv(J) @ (J @ xi2))
            np.testing.assert_allclose(xdd - acceleration_reference(t, target, g), rhs, atol=1e-8)
            assert np.linalg.norm(rhs) > 1e-6


def test_null_space_dynamics_eq62_and_eq68(robot, exact, rng):
    """Eq. (62) for controller 7 and eq. (68) for controller 8 hold at random states."""
    for _ in range(10):
        q, qd = random_state(robot, rng, 1.0)
        target = _targets(exact.terms(q, qd), rng)[0]
        for number in (7, 8):
            ctrl = osl.make_controller(number, exact)
            t, qdd, _ = _closed_loop(ctrl, exact, q, qd, target)
            g = ctrl.gains
            J = t.J[:3]
            Jbar, _ = inertia_weighted_pinv(J, t.M)
            stiff = g.alpha * g.Kw * (q - g.q_rest)
            if number == 7:
                res = (np.eye(7) - J.T @ Jbar.T) @ (t.M @ qdd + g.Kqd * qd + stiff)
            else:
                res = (np.eye(7) - Jbar @ J) @ (qdd + g.Kqd * qd + stiff)
            np.testing.assert_allclose(res, 0, atol=1e-8)


def test_velocity_controllers_follow_their_reference(robot, exact, rng):
    """Controllers 1, 2: q_r-dot is eq. (11); controller 2's torque is eq. (23) with q_r-ddot by eq. (12)."""
    q, qd = random_state(robot, rng, 0.5)
    t = exact.terms(q, qd)
    target = _targets(t, rng)[0]
    ctrl = osl.make_controller(2, exact)
    ctrl.reset(q, qd)
    dt = 1 / 1080
    tau0 = ctrl.torque(q, qd, target, dt)
    g = ctrl.gains
    J = t.J[:3]
    Jp = pinv(J)
    grad = grad_cost(q, g)
    qd_r = Jp @ (target.v + g.Kp * (target.p - t.p)) - g.alpha * (np.eye(7) - Jp @ J) @ grad
    np.testing.assert_allclose(tau0, t.h + g.Kqd * (qd_r - qd), atol=1e-9)  # q_r-ddot = 0 on the first step
    q1 = q + qd * dt
    t1 = exact.terms(q1, qd)
    tau1 = ctrl.torque(q1, qd, target, dt)
    J1 = t1.J[:3]
    Jp1 = pinv(J1)
    grad1 = grad_cost(q1, g)
    qd_r1 = Jp1 @ (target.v + g.Kp * (target.p - t1.p)) - g.alpha * (np.eye(7) - Jp1 @ J1) @ grad1
    np.testing.assert_allclose(tau1, t1.M @ ((qd_r1 - qd_r) / dt) + t1.h + g.Kqd * (qd_r1 - qd), atol=1e-7)


def test_controller1_integrates_its_reference(robot, exact):
    """Eq. (13): after a step, q_r = q_0 + q_r-dot dt, and the joint PD acts on q_r - q (eq. (14))."""
    q, qd = robot.q_default.copy(), np.zeros(7)
    t = exact.terms(q, qd)
    ctrl = osl.make_controller(1, exact)
    ctrl.reset(q, qd)
    target = osl.Target(t.p + np.array([0.01, 0, 0]))
    ctrl.torque(q, qd, target, 0.01)
    np.testing.assert_allclose(ctrl.q_r, q + ctrl.qd_r * 0.01)
    assert np.linalg.norm(ctrl.q_r - q) > 1e-4


def test_paper_gains(robot):
    """Section 6.1 and footnote 4."""
    g1, g5, g3 = osl.paper_gains(1), osl.paper_gains(5), osl.paper_gains(3)
    assert g1.Kp[0] == 10 and g1.Ko[0] == 50
    assert g5.Kp[0] == 50 and g5.Ko[0] == 1000 and g5.Kd[0] == pytest.approx(np.sqrt(50))
    assert g5.Ka[0] == pytest.approx(np.sqrt(1000))
    assert g3.Ko[0] == 400 and g3.Ka[0] == pytest.approx(20) and np.all(g3.KN == 50)
    lo = osl.paper_gains(6, "low")
    assert lo.Kp[0] == 25 and lo.Ko[0] == 500 and lo.Kd[0] == pytest.approx(5)
    assert osl.paper_gains(2, "low").Kp[0] == 5
    for n in (4, 8):
        assert np.all(osl.paper_gains(n).Kqd == 50)
    for n in (1, 2, 5, 6, 7):
        np.testing.assert_array_equal(osl.paper_gains(n).Kqd, robot.joint_kd)
    np.testing.assert_array_equal(g1.Kqp, robot.joint_kp)
    np.testing.assert_array_equal(g5.Kw, robot.rest_weights)


def test_bad_input_raises_value_error_naming_the_value(robot, exact):
    with pytest.raises(ValueError, match=r"unknown controller 9; allowed: 1 \(velocity_integrated\)"):
        osl.make_controller(9, exact)
    with pytest.raises(ValueError, match="unknown controller 'khatib'"):
        osl.controller_info("khatib")
    g = osl.paper_gains(5)
    with pytest.raises(ValueError, match="gain Kp must be finite"):
        g.replace(Kp=float("nan"))
    with pytest.raises(ValueError, match="gain Kqd must be >= 0"):
        g.replace(Kqd=-np.ones(7))
    with pytest.raises(ValueError, match="gain alpha must be a finite number >= 0"):
        g.replace(alpha=-1)
    with pytest.raises(ValueError, match="gain Kw must be > 0"):
        g.replace(Kw=np.zeros(7))
    with pytest.raises(ValueError, match=r"gain Kp must be a scalar or have shape \(3,\), got shape \(2,\)"):
        g.replace(Kp=[1, 2])
    with pytest.raises(ValueError, match="unknown gain"):
        g.replace(Kx=1.0)
    with pytest.raises(ValueError, match="unknown gain setting 'medium'"):
        osl.paper_gains(5, "medium")
    ctrl = osl.make_controller(5, exact)
    target = osl.Target(np.zeros(3))
    with pytest.raises(ValueError, match=r"q must be a numpy array of shape \(7,\), got \(6,\)"):
        ctrl.torque(np.zeros(6), np.zeros(7), target, 0.001)
    with pytest.raises(ValueError, match="dt must be > 0"):
        ctrl.torque(robot.q_default.copy(), np.zeros(7), target, 0.0)
    with pytest.raises(ValueError, match=r"Target.p must have shape \(3,\)"):
        osl.Target(np.zeros(4))
    with pytest.raises(ValueError, match="unit quaternion"):
        osl.Target(np.zeros(3), quat=np.array([1.0, 1, 0, 0]))


def test_controller1_anchored_starts_every_integration_at_the_measured_q(robot, exact):
    """anchored_reference (SL's comparison task on the robot): each step's eq. (13) starts at the measured q, so
    after a second step at another q, q_r = q_2 + q_r-dot dt, not the first step's q_r + q_r-dot dt, and eq. (14)'s
    K_qp term is K_qp q_r-dot dt (one step's motion, not eq. (15)'s integral of the task error)."""
    q1, qd = robot.q_default.copy(), np.zeros(7)
    q2 = q1 + 0.01
    dt = 1.0 / 540
    target = osl.Target(exact.terms(q1, qd).p + np.array([0.01, 0, 0]))
    anchored, literal = osl.make_controller(1, exact, anchored_reference=True), osl.make_controller(1, exact)
    for ctrl in (anchored, literal):
        ctrl.reset(q1, qd)
        ctrl.torque(q1, qd, target, dt)
    q_r1, qd_r1 = literal.q_r.copy(), anchored.qd_r.copy()
    tau = anchored.torque(q2, qd, target, dt)
    literal.torque(q2, qd, target, dt)
    np.testing.assert_allclose(anchored.q_r, q2 + anchored.qd_r * dt, rtol=0, atol=1e-15)
    np.testing.assert_allclose(literal.q_r, q_r1 + literal.qd_r * dt, rtol=0, atol=1e-15)
    assert np.abs(anchored.q_r - literal.q_r).max() > 5e-3
    g, qd_r = anchored.gains, anchored.qd_r
    tau_id = exact.inverse_dynamics(anchored.q_r, qd_r, (qd_r - qd_r1) / dt)  # eq. (12) unfiltered here
    np.testing.assert_allclose(tau, tau_id + g.Kqd * (qd_r - qd) + g.Kqp * qd_r * dt, rtol=0, atol=1e-9)
