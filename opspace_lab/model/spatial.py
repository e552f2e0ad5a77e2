"""Quaternions and the orientation error of Section 4: the ONLY place where quaternion order converts.

The lab's convention is MuJoCo's and the paper's (eq. (69)): a = [eta, eps] = [w, x, y, z], scalar first.
Angular velocities are expressed in world coordinates (the paper's footnote 3).
"""

from __future__ import annotations

import numpy as np
from numba import njit


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (np.cross costs ~10 us in axis handling; this ~1 us)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def skew(v: np.ndarray) -> np.ndarray:
    """[v x] of eq. (73): skew(v) @ u == cross(v, u)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def wxyz_from_xyzw(q: np.ndarray) -> np.ndarray:
    """pinocchio / rerun order (x y z w) -> the lab's (w x y z)."""
    return np.array([q[3], q[0], q[1], q[2]])


def xyzw_from_wxyz(q: np.ndarray) -> np.ndarray:
    """The lab's order (w x y z) -> pinocchio / rerun order (x y z w)."""
    return np.array([q[1], q[2], q[3], q[0]])


@njit(cache=True, nogil=True, inline="always")
def quat_from_rotation_into(R: np.ndarray, q: np.ndarray) -> np.ndarray:
    """q <- the unit quaternion (w x y z, w >= 0) of the rotation matrix R (3, 3) (Shepperd's method: the largest
    of the four squared components is taken first, numerically safe); returns q."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q[0], q[1], q[2], q[3] = 0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    else:
        i = 0
        if R[1, 1] > R[i, i]:
            i = 1
        if R[2, 2] > R[i, i]:
            i = 2
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    norm = np.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    for c in range(4):
        q[c] /= norm
    if q[0] < 0.0:
        for c in range(4):
            q[c] = -q[c]
    return q


@njit(cache=True, nogil=True)
def quat_from_rotation(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> unit quaternion (w x y z) with w >= 0 (quat_from_rotation_into)."""
    return quat_from_rotation_into(R, np.empty(4))


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3), or its 9 entries row by row (MuJoCo's xmat) -> unit quaternion (w x y z), w >= 0."""
    return quat_from_rotation(np.reshape(R, (3, 3)))


def quat_from_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Eqs. (70)-(71): eta = cos(phi/2), eps = r sin(phi/2)."""
    r = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate(([np.cos(angle / 2.0)], r * np.sin(angle / 2.0)))


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b (w x y z): the rotation b, then a, for world-frame composition."""
    wa, va = a[0], a[1:]
    wb, vb = b[0], b[1:]
    return np.concatenate(([wa * wb - va @ vb], wa * vb + wb * va + cross(va, vb)))


def quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_error_eq72(quat_d: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """e_o = eta_d eps - eta eps_d + [eps_d x] eps, eq. (72), exactly as written.

    It equals the vector part of quat * conj(quat_d), the rotation from the desired to the actual orientation in
    world coordinates: about r sin(phi/2) for an error of phi about r. It is bilinear in the two quaternions, so
    it flips sign when either one is replaced by its negative (the same orientation).
    """
    eta_d, eps_d = quat_d[0], quat_d[1:]
    eta, eps = quat[0], quat[1:]
    return eta_d * eps - eta * eps_d + cross(eps_d, eps)


def orientation_error(quat_d: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Eq. (72) with the sign of `quat` chosen so that eta_d eta + eps_d . eps >= 0.

    The lab's controllers feed this one back (eqs. (75) and (78)). It is invariant to quat -> -quat and to
    quat_d -> -quat_d, and it always turns the hand the short way (|phi| <= pi); where the raw eq. (72) would
    take the long way round, the two differ only in sign. Its norm is the paper's Table 2 metric.
    """
    if quat_d @ quat < 0.0:
        quat = -quat
    return quat_error_eq72(quat_d, quat)


def orientation_errors(quat_d: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """`orientation_error` for K pairs at once: (K, 4), (K, 4) -> (K, 3)."""
    sign = np.where(np.einsum("ij,ij->i", quat_d, quat) < 0.0, -1.0, 1.0)[:, None]
    q = quat * sign
    return quat_d[:, :1] * q[:, 1:] - q[:, :1] * quat_d[:, 1:] + np.cross(quat_d[:, 1:], q[:, 1:])
