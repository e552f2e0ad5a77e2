"""Parameter identification, the first part of Appendix B: the regressor of eq. (80) and ordinary least squares.

Per link, 11 parameters, linear in the torques (eq. (80)): m, m c (3), the inertia about the joint frame's origin
(6) and viscous friction. tau = Y(q, q-dot, q-ddot) phi, with Y from pinocchio's joint-torque regressor (its 10
inertial columns per link) and one column q-dot_i for each joint's viscous friction.

Still to come (the issue stays open): excitation, the physically consistent estimate through the virtual
parameters of eqs. (81)-(89), the convex projection, and the report.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .dynamics import ControllerModel
from .params import LinkParams

PER_LINK = 11  # eq. (80): m, mcx, mcy, mcz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz, viscous (pinocchio's inertial order)


def regressor(model: ControllerModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Y (n, 11 n) with tau = Y phi: pinocchio's inertial regressor, plus a viscous-friction column per joint."""
    n = model.n
    Y_in = pin.computeJointTorqueRegressor(model.model, model.data, q, qd, qdd)  # (n, 10 n)
    Y = np.zeros((n, PER_LINK * n))
    for i in range(n):
        Y[:, PER_LINK * i:PER_LINK * i + 10] = Y_in[:, 10 * i:10 * i + 10]
        Y[i, PER_LINK * i + 10] = qd[i]
    return Y


def params_to_vector(params: dict[str, LinkParams], joint_names) -> np.ndarray:
    """The stacked phi of eq. (80) from link parameters (inertia about the joint origin, as SL stores it)."""
    out = []
    for name in joint_names:
        p = params[name]
        I = p.I_o
        out += [p.m, *p.mc, I[0, 0], I[0, 1], I[1, 1], I[0, 2], I[1, 2], I[2, 2], p.viscous]
    return np.array(out)


def vector_to_params(phi: np.ndarray, joint_names) -> dict[str, LinkParams]:
    out = {}
    for i, name in enumerate(joint_names):
        m, cx, cy, cz, ixx, ixy, iyy, ixz, iyz, izz, visc = phi[PER_LINK * i:PER_LINK * (i + 1)]
        I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        out[name] = LinkParams(float(m), np.array([cx, cy, cz]), I, float(visc))
    return out


@dataclass(frozen=True)
class OLSResult:
    phi: np.ndarray  # (11 n,) minimum-norm least-squares estimate (An et al. 1988)
    rank: int  # number of identifiable combinations
    unidentifiable: np.ndarray  # indices of parameters whose regressor column is zero on the data
    residual_rms: float  # [N m]


def ordinary_least_squares(Y: np.ndarray, tau: np.ndarray, rtol: float = 1e-10) -> OLSResult:
    """phi = argmin |Y phi - tau|, minimum norm; Y stacked (K n, 11 n), tau (K n,)."""
    if Y.ndim != 2 or tau.shape != (Y.shape[0],):
        raise ValueError(f"regressor {Y.shape} and torques {tau.shape} do not match: need (K, P) and (K,)")
    phi, _, rank, sv = np.linalg.lstsq(Y, tau, rcond=rtol)
    zero = np.nonzero(np.linalg.norm(Y, axis=0) <= rtol * np.linalg.norm(Y))[0]
    res = Y @ phi - tau
    return OLSResult(phi, int(rank), zero, float(np.sqrt(np.mean(res**2))))


# -- Appendix B: the virtual parameters -------------------------------------------------------------------------
# theta (eq. (80)): [m, mc_x, mc_y, mc_z, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz, d], inertia about the joint origin.


def theta_from_virtual(v: np.ndarray) -> np.ndarray:
    """Eqs. (81)-(89) for one link: any 11 virtual parameters give positive mass and friction and a positive
    semi-definite COM inertia I_c = L L^T, L = [[v5, 0, 0], [v6, v8, 0], [v7, v9, v10]] (a Cholesky factor), moved
    to the joint origin by the parallel-axis theorem."""
    v = np.asarray(v, float)
    m = v[0] ** 2
    cx, cy, cz = v[1], v[2], v[3]
    return np.array([
        m,  # (81)
        m * cx, m * cy, m * cz,  # (82)
        v[4] ** 2 + m * (cy**2 + cz**2),  # (83)
        v[4] * v[5] - m * cx * cy,  # (84)
        v[4] * v[6] - m * cx * cz,  # (85)
        v[5] ** 2 + v[7] ** 2 + m * (cx**2 + cz**2),  # (86)
        v[5] * v[6] + v[7] * v[8] - m * cy * cz,  # (87)
        v[6] ** 2 + v[8] ** 2 + v[9] ** 2 + m * (cx**2 + cy**2),  # (88)
        v[10] ** 2,  # (89)
    ])


def virtual_from_theta(theta: np.ndarray) -> np.ndarray:
    """The inverse of eqs. (81)-(89) on a consistent link (m > 0, I_c positive definite, d >= 0)."""
    m, mcx, mcy, mcz, ixx, ixy, ixz, iyy, iyz, izz, d = np.asarray(theta, float)
    if not m > 0 or d < 0:
        raise ValueError(f"no virtual parameters for mass {m} and friction {d}: need m > 0, d >= 0")
    c = np.array([mcx, mcy, mcz]) / m
    I_o = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    I_c = I_o - m * (c @ c * np.eye(3) - np.outer(c, c))
    try:
        L = np.linalg.cholesky(I_c)
    except np.linalg.LinAlgError:
        raise ValueError(f"no virtual parameters: the COM inertia is not positive definite, eigenvalues "
                         f"{np.linalg.eigvalsh(I_c)}") from None
    return np.array([np.sqrt(m), *c, L[0, 0], L[1, 0], L[2, 0], L[1, 1], L[2, 1], L[2, 2], np.sqrt(d)])


def theta_order_from_pinocchio(phi_link: np.ndarray) -> np.ndarray:
    """pinocchio's order (I_xx, I_xy, I_yy, I_xz, I_yz, I_zz) -> eq. (80)'s (I_xx, I_xy, I_xz, I_yy, I_yz, I_zz)."""
    return np.asarray(phi_link)[[0, 1, 2, 3, 4, 5, 7, 6, 8, 9, 10]]


theta_order_to_pinocchio = theta_order_from_pinocchio  # the swap of I_xz and I_yy is its own inverse
