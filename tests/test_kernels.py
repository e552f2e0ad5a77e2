"""Each compiled kernel equals its readable numpy form (tests/numpy_laws.py, from the paper's equations) on random
states of the exact model, for position (m = 3) and position-and-orientation (m = 6) tasks; the packed gains and
target are read back by name; every law's torque is checked for NaN/inf."""

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.control import kernels as K
from opspace_lab.control import linalg as L
from opspace_lab.control import target as T
from opspace_lab.control import work as W
from opspace_lab.model import packed, spatial
from opspace_lab.model.filters import FilteredDerivative
from tests import numpy_laws as N
from tests.conftest import random_state

TOL = dict(rtol=1e-10, atol=1e-10)  # [N m], [rad/s^2], ...: rounding only


def _targets(t, rng):
    p, v, a = t.p + rng.normal(size=3) * 0.05, rng.normal(size=3) * 0.1, rng.normal(size=3)
    quat = spatial.quat_mul(spatial.quat_from_axis_angle(rng.normal(size=3), 0.3), t.quat)
    return [osl.Target(p, v, a), osl.Target(p, v, a, quat=quat, omega=rng.normal(size=3) * 0.1,
                                            omegadot=rng.normal(size=3))]


def _cases(robot, model, rng, count=10, number=5):
    """(t, target, gains, packed gains, q, qd) on random states, both task dimensions, the paper's gains of
    controller `number` with K_N made non-zero (only controller 3 has one)."""
    g = osl.paper_gains(number).replace(KN=np.linspace(20.0, 80.0, robot.n))
    for _ in range(count):
        q, qd = random_state(robot, rng)
        t = model.terms(q, qd)
        for target in _targets(t, rng):
            yield t, target, g, K.gain_vector(g), q, qd


def test_lu_solve_equals_numpy_also_for_an_indefinite_matrix_and_refuses_a_singular_one(rng):
    for _ in range(20):
        A = rng.normal(size=(7, 7))  # indefinite in general: an inconsistent model's M can be
        B = rng.normal(size=(7, 3))
        np.testing.assert_allclose(L.lu_solve(A, B), np.linalg.solve(A, B), rtol=1e-10, atol=1e-12)
    with pytest.raises(np.linalg.LinAlgError):
        L.lu_solve(np.zeros((3, 3)), np.eye(3))


def test_pseudo_inverses_and_projection_equal_the_numpy_forms(robot, exact, rng):
    for _ in range(20):
        q, qd = random_state(robot, rng)
        t = exact.terms(q, qd)
        x = rng.normal(size=7)
        for m in (3, 6):
            J = t.J[:m]
            np.testing.assert_allclose(L.pinv(J), N.pinv(J), atol=1e-10)
            Jbar, Mbar = L.inertia_weighted_pinv(J, t.M)
            Jbar_np, Mbar_np = N.inertia_weighted_pinv(J, t.M)
            np.testing.assert_allclose(Jbar, Jbar_np, atol=1e-9)
            np.testing.assert_allclose(Mbar, Mbar_np, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(L.null_project(N.pinv(J), J, x), N.null_space(N.pinv(J), J) @ x, **TOL)
            np.testing.assert_allclose(L.matvec_t(J, x[:m]), J.T @ x[:m], rtol=0, atol=1e-14)


def test_the_packed_gains_read_back_by_name(robot):
    """task_gains and joint_gains give each Gains field back (every field distinct, so a shifted slice fails)."""
    n = robot.n
    g = osl.Gains(Kp=[1, 2, 3], Kd=[4, 5, 6], Ko=[7, 8, 9], Ka=[10, 11, 12], alpha=13.0,
                  Kqp=np.arange(n) + 100.0, Kqd=np.arange(n) + 200.0, Kw=np.arange(n) + 300.0,
                  q_rest=np.arange(n) + 400.0, KN=np.arange(n) + 500.0)
    gv = K.gain_vector(g)
    assert gv.shape == (13 + 5 * n,)
    for name, v in zip(packed.TASK_GAINS, K.task_gains(gv)):
        np.testing.assert_array_equal(v, getattr(g, name))
    *joint, alpha = K.joint_gains(gv)
    for name, v in zip(packed.JOINT_GAINS, joint, strict=True):
        np.testing.assert_array_equal(v, getattr(g, name))
    assert alpha == 13.0


def test_the_packed_target_reads_back_by_name(rng):
    quat = spatial.quat_from_axis_angle(rng.normal(size=3), 0.4)
    target = osl.Target(rng.normal(size=3), rng.normal(size=3), rng.normal(size=3), quat=quat,
                        omega=rng.normal(size=3), omegadot=rng.normal(size=3))
    x = target.vector()
    assert x.shape == (T.TARGET_SIZE,)
    for field, where in (("p", T.P_D), ("v", T.V_D), ("a", T.A_D), ("quat", T.QUAT_D), ("omega", T.OMEGA_D),
                         ("omegadot", T.OMEGADOT_D)):
        np.testing.assert_array_equal(x[where], getattr(target, field))
    fast = osl.Target.of_task(target.p, target.v, target.a, target.quat)
    np.testing.assert_array_equal(fast.vector()[:T.OMEGA_D.start], x[:T.OMEGA_D.start])


def test_references_null_command_and_orientation_error_equal_the_numpy_forms(robot, exact, rng):
    for t, target, g, gv, q, qd in _cases(robot, exact, rng, 20):
        m, x = target.m, target.vector()
        np.testing.assert_allclose(K.acceleration_reference(t.p, t.twist, t.quat, x, gv, m),
                                   N.acceleration_reference(t, target, g), rtol=0, atol=1e-12)
        np.testing.assert_allclose(K.velocity_reference(t.p, t.quat, x, gv, m), N.velocity_reference(t, target, g),
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(K.null_command(q, qd, gv), N.null_command(q, qd, g), rtol=0, atol=1e-12)
        if target.quat is not None:
            for sign in (1.0, -1.0):  # q and -q: the same orientation, the same error
                np.testing.assert_allclose(K.orientation_error(target.quat, sign * t.quat),
                                           spatial.orientation_error(target.quat, t.quat), atol=1e-15)


@pytest.mark.parametrize("number", sorted(N.SHARED_PASS_LAWS))
def test_each_law_4_to_8_equals_its_numpy_form(number, robot, exact, rng):
    """The kernel law_on_pass runs for `number`, on the terms, and on the model's pass (law_on_pass, as
    Controller.command calls it), against the paper's other form of the same law (numpy_laws)."""
    kernel = {4: K.simplified_acceleration_m, 5: K.simplified_acceleration, 6: K.gauss, 7: K.dynamical_decoupling,
              8: K.dynamical_decoupling_m}[number]
    for t, target, g, gv, q, qd in _cases(robot, exact, rng, 10, number):
        m, x = target.m, target.vector()
        expected = N.SHARED_PASS_LAWS[number](t, target, g, q, qd)
        buf = np.zeros(W.work_size(7))  # held here while the workspace's views are read
        w = W.terms_work(buf, t.M, t.h, t.J, t.dJdq, t.p, t.quat, t.twist, m)
        np.testing.assert_allclose(kernel(w, x, gv, q, qd), expected, **TOL)
        exact.update(q, qd)
        np.testing.assert_allclose(K.law_on_pass(number, *exact.raw, x, m, gv, q, qd), expected, **TOL)


def test_law_on_pass_refuses_a_law_it_does_not_compute(robot, exact):
    q, qd = robot.q_default.copy(), np.zeros(7)
    exact.update(q, qd)
    x = osl.Target(exact.terms(q, qd).p).vector()
    gv = K.gain_vector(osl.paper_gains(5))
    for number in (1, 2, 3, 9):
        with pytest.raises(ValueError, match="controllers 4-8 only"):
            K.law_on_pass(number, *exact.raw, x, 3, gv, q, qd)


def test_the_velocity_laws_equal_their_numpy_forms(robot, exact, rng):
    """Eq. (11)'s q_r-dot; controller 2's eq. (23) over two steps (eq. (12): zero, then the backward difference);
    controller 1's integration eq. (13) and servo eq. (14)."""
    dt = 1 / 540
    for t, target, g, gv, q, qd in _cases(robot, exact, rng, 10, 2):
        m, x = target.m, target.vector()
        qd_r = N.joint_velocity_reference(t, target, g, q)
        np.testing.assert_allclose(K.velocity_reference_joint(t.J[:m], t.p, t.quat, x, gv, q), qd_r, **TOL)
        mem, conf = FilteredDerivative(None).buffers(7, dt)
        exact.update(q, qd)
        tau0 = K.velocity_on_pass(*exact.raw, x, m, gv, q, qd, dt, mem, conf)
        np.testing.assert_allclose(tau0, t.h + g.Kqd * (qd_r - qd), **TOL)  # q_r-ddot = 0 on the first step
        q1 = q + 0.01 * rng.normal(size=7)
        t1 = exact.terms(q1, qd)
        qd_r1 = N.joint_velocity_reference(t1, target, g, q1)
        exact.update(q1, qd)
        tau1 = K.velocity_on_pass(*exact.raw, x, m, gv, q1, qd, dt, mem, conf)
        np.testing.assert_allclose(tau1, t1.M @ ((qd_r1 - qd_r) / dt) + t1.h + g.Kqd * (qd_r1 - qd), rtol=1e-9,
                                   atol=1e-8)  # a difference over dt: 540 times the rounding
        q_r = q + rng.normal(size=7) * 0.01
        mem, conf = FilteredDerivative(None).buffers(7, dt)
        exact.update_kinematics(q)
        q_r_next = q_r.copy()
        qd_r1, qdd_r1 = K.integrated_reference(*exact.kinematics, x, m, gv, q, dt, q_r_next, mem, conf)
        np.testing.assert_allclose(qd_r1, qd_r, **TOL)
        np.testing.assert_array_equal(qdd_r1, 0.0)
        np.testing.assert_allclose(q_r_next, q_r + qd_r1 * dt, rtol=0, atol=1e-15)  # eq. (13), in place
        tau_id = rng.normal(size=7)
        np.testing.assert_allclose(K.joint_pd(tau_id, q_r, qd_r, q, qd, gv), N.joint_pd(tau_id, q_r, qd_r, q, qd, g),
                                   **TOL)


def test_hsu_equals_its_numpy_form(robot, exact, rng):
    """Eqs. (34)-(35) with a given J^+-dot, and eq. (32) on the model's pass (J^+-dot = 0 on the first step)."""
    for t, target, g, gv, q, qd in _cases(robot, exact, rng, 10, 3):
        m, x = target.m, target.vector()
        J = t.J[:m]
        Jp_dot = rng.normal(size=(7, m))
        buf = np.zeros(W.work_size(7))  # held here while the workspace's views are read
        w = W.terms_work(buf, t.M, t.h, t.J, t.dJdq, t.p, t.quat, t.twist, m)
        w.Jp[:, :] = L.pinv(J)
        np.testing.assert_allclose(K.hsu_acceleration(w, x, gv, q, qd, Jp_dot),
                                   N.hsu_acceleration(t, target, g, q, qd, Jp_dot), **TOL)
        mem, conf = FilteredDerivative(None).buffers(7 * m, 1 / 540)
        exact.update(q, qd)
        tau = K.hsu_on_pass(*exact.raw, x, m, gv, q, qd, 1 / 540, mem, conf)
        np.testing.assert_allclose(tau, t.M @ N.hsu_acceleration(t, target, g, q, qd, np.zeros((7, m))) + t.h, **TOL)


def test_checked_passes_a_finite_torque_and_refuses_nan_and_inf():
    tau = np.arange(7.0)
    assert K.checked(tau) is tau
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(FloatingPointError, match="non-finite torque"):
            K.checked(np.r_[tau[:6], bad])


def test_quaternion_from_rotation_round_trips(rng):
    for _ in range(50):
        qt = spatial.quat_from_axis_angle(rng.normal(size=3), rng.uniform(-np.pi, np.pi))
        qt = qt if qt[0] >= 0 else -qt
        R = np.array([spatial.quat_mul(spatial.quat_mul(qt, np.r_[0.0, e]), spatial.quat_conj(qt))[1:]
                      for e in np.eye(3)]).T  # columns: the rotated unit vectors
        np.testing.assert_allclose(spatial.quat_from_rotation(R), qt, atol=1e-12)


def test_the_workspace_refuses_a_buffer_shorter_than_its_views():
    """The law workspace's views are unchecked pointers: work() refuses a buffer shorter than work_size(n)."""
    for n, m in ((7, 3), (7, 6), (4, 6)):
        W.work(np.zeros(W.work_size(n)), n, m)  # the size work_size gives is enough for every m
        with pytest.raises(ValueError, match="shorter than work_size"):
            W.work(np.zeros(W.work_size(n) - 1), n, 6)
