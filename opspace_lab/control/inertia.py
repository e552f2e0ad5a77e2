"""The hand's task-space inertia (Section 3.3, eq. (50)) and the task acceleration that controller 5's torque null
space leaks into the task (eq. (48)), as pure functions of the controller's own model: numpy on M and J, and one
pinocchio pass (crba, the hand frame's Jacobian) on a data of its own, so that the step's pass is never touched.

    task_inertia          Lambda = (J M^-1 J^T)^-1, eq. (50)'s M-bar: the inertia felt at the hand   (m, m)
    consistent_pinv       J-bar = M^-1 J^T Lambda, the dynamically consistent (M-weighted) pseudo-inverse of eq. (56)
    pinv                  J^+ = J^T (J J^T)^-1 (Section 2): controller 5's, eq. (45)
    pinv_null_torque      (I - J^+ J) xi: controller 5's torque null space, eq. (43)
    consistent_null_torque (I - J^T J-bar^T) tau_null: the force laws' torque null space, eqs. (55), (58)
    null_command          xi_2 = -K_qd q-dot - alpha grad g, grad g = K_w (q - q_rest): eqs. (9), (46)
    task_acceleration     J M^-1 tau: the task acceleration [m/s^2; rad/s^2] a joint torque tau adds, eq. (48)'s
                          left factor (M q-ddot = tau + ... gives x-ddot = J q-ddot + J-dot q-dot)
    leak                  eq. (48): J M^-1 (I - J^+ J) xi_2, what 5's null-space torque adds to the hand's
                          acceleration (zero for a dynamically consistent projector)
    ellipsoid             the eigen-decomposition of a symmetric 3x3 (Lambda's position block): the axes to draw
    HandModel             M and the hand's J (world-aligned, rows [linear; angular], as the laws' eq. (3)) at q

Sign of eq. (48): with e = x_d - x its right-hand side is what drives e-ddot + K_d e-dot + K_p e, so the hand's own
acceleration gains J M^-1 (I - J^+ J) xi_2, the opposite sign; the paper prints grad g there as K_w (q_rest - q),
which with xi_2 of eq. (46) reads K_w (q - q_rest) (eq. (9)). `leak` returns the hand's acceleration, the arrow's.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def _check(M: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    M, J = np.asarray(M, float), np.asarray(J, float)
    n = M.shape[0]
    if M.shape != (n, n) or J.ndim != 2 or J.shape[1] != n or J.shape[0] > n:
        raise ValueError(f"M must be (n, n) and J (m, n) with m <= n, got M {M.shape} and J {J.shape}")
    return M, J


def task_inertia(M: np.ndarray, J: np.ndarray) -> np.ndarray:
    """Lambda = (J M^-1 J^T)^-1 [kg for position rows] (m, m), eq. (50) (symmetrised: it is SPD)."""
    M, J = _check(M, J)
    L = np.linalg.inv(J @ np.linalg.solve(M, J.T))
    return 0.5 * (L + L.T)


def consistent_pinv(M: np.ndarray, J: np.ndarray) -> np.ndarray:
    """J-bar = M^-1 J^T (J M^-1 J^T)^-1 (n, m): the inertia-weighted pseudo-inverse of eq. (56)."""
    M, J = _check(M, J)
    MinvJt = np.linalg.solve(M, J.T)
    return MinvJt @ np.linalg.inv(J @ MinvJt)


def pinv(J: np.ndarray) -> np.ndarray:
    """J^+ = J^T (J J^T)^-1 (n, m) of a full-row-rank J, Section 2 (controller 5's, eq. (45))."""
    J = np.asarray(J, float)
    return np.linalg.solve(J @ J.T, J).T


def pinv_null_torque(J: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """(I - J^+ J) xi (n,): controller 5's null-space torque, eq. (43)."""
    J = np.asarray(J, float)
    return xi - pinv(J) @ (J @ xi)


def consistent_null_torque(M: np.ndarray, J: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """(I - J^T J-bar^T) tau (n,): the dynamically consistent torque null space of eqs. (55), (58)."""
    J = np.asarray(J, float)
    return tau - J.T @ (consistent_pinv(M, J).T @ tau)


def null_command(q, qd, Kqd, alpha: float, Kw, q_rest) -> np.ndarray:
    """xi_2 = -K_qd q-dot - alpha K_w (q - q_rest) (n,) [N m for controller 5], eqs. (9), (46)."""
    return -np.asarray(Kqd) * qd - alpha * np.asarray(Kw) * (np.asarray(q) - q_rest)


def task_acceleration(M: np.ndarray, J: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """J M^-1 tau (m,): the hand's task acceleration that a joint torque tau adds (M q-ddot = tau + ...)."""
    M, J = _check(M, J)
    return J @ np.linalg.solve(M, tau)


def leak(M: np.ndarray, J: np.ndarray, xi2: np.ndarray) -> np.ndarray:
    """Eq. (48): J M^-1 (I - J^+ J) xi_2 (m,) [m/s^2; rad/s^2], the task acceleration controller 5's null-space
    torque adds to the hand (the hand's, the negative of eq. (48)'s right-hand side in e = x_d - x)."""
    return task_acceleration(M, J, pinv_null_torque(J, xi2))


def ellipsoid(L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(eigenvalues (3,) ascending, eigenvectors (3, 3) as columns, a right-handed rotation) of a symmetric 3x3:
    the ellipsoid's principal values and axes."""
    L = np.asarray(L, float)
    if L.shape != (3, 3) or not np.all(np.isfinite(L)):
        raise ValueError(f"an ellipsoid needs a finite symmetric 3x3, got shape {L.shape}")
    w, V = np.linalg.eigh(0.5 * (L + L.T))
    if np.linalg.det(V) < 0:
        V[:, 2] = -V[:, 2]
    return w, V


def rotation_wxyz(R: np.ndarray) -> np.ndarray:
    """A rotation matrix (3, 3) as a unit quaternion w x y z (w >= 0), for the drawing's instance."""
    q = pin.Quaternion(np.asarray(R, float)).coeffs()  # x y z w (pinocchio)
    wxyz = np.array([q[3], q[0], q[1], q[2]])
    return wxyz if wxyz[0] >= 0 else -wxyz


class HandModel:
    """M (n, n) and the hand's J (6, n), world-aligned at the hand site, rows [linear; angular] (eq. (3)), of a
    pinocchio model (the controller's: its inertial parameters, not the plant's) on a data of its own."""

    def __init__(self, model: pin.Model, frame_id: int):
        self.model, self.frame_id = model, int(frame_id)
        self.data = model.createData()

    def terms(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M, J) at q: CRBA (upper triangle mirrored) and the frame Jacobian in LOCAL_WORLD_ALIGNED."""
        m, d = self.model, self.data
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        J = pin.getFrameJacobian(m, d, self.frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return M, J.copy()
