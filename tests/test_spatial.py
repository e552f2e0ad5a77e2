"""Quaternion conventions and the orientation error of eq. (72)."""

import mujoco
import numpy as np
import pytest

from opspace_lab.model.spatial import (
    orientation_error,
    quat_conj,
    quat_error_eq72,
    quat_from_axis_angle,
    quat_from_matrix,
    quat_mul,
    wxyz_from_xyzw,
    xyzw_from_wxyz,
)


def _random_quat(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def test_error_is_zero_at_the_target(rng):
    for _ in range(10):
        q = _random_quat(rng)
        np.testing.assert_allclose(quat_error_eq72(q, q), 0, atol=1e-15)
        np.testing.assert_allclose(orientation_error(q, -q), 0, atol=1e-15)


@pytest.mark.parametrize("axis", np.eye(3))
@pytest.mark.parametrize("phi", [1e-3, -0.05, 0.3])
def test_small_rotation_about_each_axis(axis, phi, rng):
    """Actual = desired turned by phi about world axis r: e_o = r sin(phi/2), pointing from desired to actual, so
    that omega_r = omega_d - K_o e_o (eq. (75)) turns the hand back."""
    qd = _random_quat(rng)
    q = quat_mul(quat_from_axis_angle(axis, phi), qd)  # world-frame rotation applied after qd
    np.testing.assert_allclose(quat_error_eq72(qd, q), axis * np.sin(phi / 2), atol=1e-12)
    np.testing.assert_allclose(orientation_error(qd, q), axis * np.sin(phi / 2), atol=1e-12)


def test_eq72_is_the_vector_part_of_q_times_conj_qd(rng):
    for _ in range(10):
        a, b = _random_quat(rng), _random_quat(rng)
        np.testing.assert_allclose(quat_error_eq72(a, b), quat_mul(b, quat_conj(a))[1:], atol=1e-14)


def test_sign_behaviour_q_versus_minus_q(rng):
    """Documented: raw eq. (72) flips sign with q -> -q; the fed-back error does not and turns the short way."""
    for _ in range(20):
        qd, q = _random_quat(rng), _random_quat(rng)
        np.testing.assert_allclose(quat_error_eq72(qd, -q), -quat_error_eq72(qd, q), atol=1e-15)
        e = orientation_error(qd, q)
        np.testing.assert_allclose(orientation_error(qd, -q), e, atol=1e-15)
        np.testing.assert_allclose(orientation_error(-qd, q), e, atol=1e-15)
        qe = quat_mul(q if q @ qd >= 0 else -q, quat_conj(qd))
        assert qe[0] >= 0  # |phi| <= pi: the short way
    # a rotation of 200 deg is fed back as -160 deg about the same axis
    qd = np.array([1.0, 0, 0, 0])
    q = quat_from_axis_angle([0, 0, 1], np.deg2rad(200))
    np.testing.assert_allclose(orientation_error(qd, q), [0, 0, -np.sin(np.deg2rad(80))], atol=1e-12)
    np.testing.assert_allclose(quat_error_eq72(qd, q), [0, 0, np.sin(np.deg2rad(100))], atol=1e-12)


def test_matrix_and_order_conversions_match_mujoco(rng):
    for _ in range(20):
        q = _random_quat(rng)
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, q)
        back = quat_from_matrix(R.reshape(3, 3))
        np.testing.assert_allclose(back, q if q[0] >= 0 else -q, atol=1e-12)
        np.testing.assert_allclose(wxyz_from_xyzw(xyzw_from_wxyz(q)), q)
        assert xyzw_from_wxyz(q)[3] == q[0]


def test_skew_is_eq73(rng):
    from opspace_lab.model.spatial import cross, skew

    for _ in range(5):
        a, b = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(skew(a) @ b, np.cross(a, b), atol=1e-14)
        np.testing.assert_allclose(cross(a, b), np.cross(a, b), atol=1e-14)
