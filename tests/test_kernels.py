"""The compiled kernels equal the readable numpy forms they replace (control.law, model.spatial), on random states
of the exact model, for position (m = 3) and position-and-orientation (m = 6) tasks."""

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.control import kernels as K
from opspace_lab.control.law import acceleration_reference, inertia_weighted_pinv, pinv, velocity_reference
from opspace_lab.model import spatial
from tests.conftest import random_state


def _targets(t, rng):
    p, v, a = t.p + rng.normal(size=3) * 0.05, rng.normal(size=3) * 0.1, rng.normal(size=3)
    quat = spatial.quat_mul(spatial.quat_from_axis_angle(rng.normal(size=3), 0.3), t.quat)
    return [osl.Target(p, v, a), osl.Target(p, v, a, quat=quat, omega=rng.normal(size=3) * 0.1,
                                            omegadot=rng.normal(size=3))]


def test_lu_solve_equals_numpy_also_for_an_indefinite_matrix_and_refuses_a_singular_one(rng):
    for _ in range(20):
        A = rng.normal(size=(7, 7))  # indefinite in general: an inconsistent model's M can be
        B = rng.normal(size=(7, 3))
        np.testing.assert_allclose(K.lu_solve(A, B), np.linalg.solve(A, B), rtol=1e-10, atol=1e-12)
    with pytest.raises(np.linalg.LinAlgError):
        K.lu_solve(np.zeros((3, 3)), np.eye(3))


def test_pseudo_inverses_equal_the_numpy_forms(robot, exact, rng):
    for _ in range(20):
        q, qd = random_state(robot, rng)
        t = exact.terms(q, qd)
        for m in (3, 6):
            J = t.J[:m]
            np.testing.assert_allclose(K.pinv(J), pinv(J), atol=1e-10)
            Jbar, Mbar = K.inertia_weighted_pinv(J, t.M)
            Jbar_np, Mbar_np = inertia_weighted_pinv(J, t.M)
            np.testing.assert_allclose(Jbar, Jbar_np, atol=1e-9)
            np.testing.assert_allclose(Mbar, Mbar_np, rtol=1e-9, atol=1e-9)


def test_references_and_orientation_error_equal_the_numpy_forms(robot, exact, rng):
    for _ in range(20):
        q, qd = random_state(robot, rng)
        t = exact.terms(q, qd)
        g = osl.paper_gains(5)
        gv = K.gain_vector(g)
        for target in _targets(t, rng):
            m = target.m
            np.testing.assert_allclose(K.acceleration_reference(t.p, t.twist, t.quat, target.vector(), gv, m),
                                       acceleration_reference(t, target, g), atol=1e-12)
            np.testing.assert_allclose(K.velocity_reference(t.p, t.quat, target.vector(), gv, m),
                                       velocity_reference(t, target, g), atol=1e-12)
            if target.quat is not None:
                for sign in (1.0, -1.0):  # q and -q: the same orientation, the same error
                    np.testing.assert_allclose(K.orientation_error(target.quat, sign * t.quat),
                                               spatial.orientation_error(target.quat, t.quat), atol=1e-15)


def test_quaternion_from_rotation_round_trips(rng):
    for _ in range(50):
        qt = spatial.quat_from_axis_angle(rng.normal(size=3), rng.uniform(-np.pi, np.pi))
        qt = qt if qt[0] >= 0 else -qt
        R = np.array([spatial.quat_mul(spatial.quat_mul(qt, np.r_[0.0, e]), spatial.quat_conj(qt))[1:]
                      for e in np.eye(3)]).T  # columns: the rotated unit vectors
        np.testing.assert_allclose(spatial.quat_from_rotation(R), qt, atol=1e-12)
