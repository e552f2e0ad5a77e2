"""Parameter identification (Appendix B): the regressor of eq. (80) and ordinary least squares.

Per link, 11 parameters, linear in the torques (eq. (80)): m, m c (3), the inertia about the joint frame's origin
(6) and viscous friction. tau = Y(q, q-dot, q-ddot) phi, with Y from pinocchio's joint-torque regressor (its 10
inertial columns per link) and one column q-dot_i for each joint's viscous friction.

Here: the regressor, its QR-compressed form and ordinary least squares (An et al. 1988) with the identifiability
of each parameter. The physically consistent estimates are in `consistent`, the data come from `excitation`, the
files from `fit` and the report from `report`. Pure functions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
import pinocchio as pin

from ..model.dynamics import ControllerModel
from ..model.params import LinkParams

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


def link_vector(p: LinkParams) -> np.ndarray:
    I_o = p.I_o
    return np.array([p.m, *p.mc, I_o[0, 0], I_o[0, 1], I_o[1, 1], I_o[0, 2], I_o[1, 2], I_o[2, 2], p.viscous])


def link_params(phi_link: np.ndarray) -> LinkParams:
    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz, visc = phi_link
    I_o = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    return LinkParams(float(m), np.array([hx, hy, hz]), I_o, float(visc))


def params_to_vector(params: dict[str, LinkParams], joint_names) -> np.ndarray:
    """The stacked phi of eq. (80) from link parameters (inertia about the joint origin, as SL stores it)."""
    return np.concatenate([link_vector(params[name]) for name in joint_names])


def vector_to_params(phi: np.ndarray, joint_names) -> dict[str, LinkParams]:
    return {name: link_params(phi[PER_LINK * i:PER_LINK * (i + 1)]) for i, name in enumerate(joint_names)}


@dataclass(frozen=True, eq=False)
class Regression:
    """The stacked regression |Y phi - tau|^2 of eq. (80), kept in compressed form: with Y = Q R (thin QR over all
    samples), |Y phi - tau|^2 = |R phi - z|^2 + rss_perp, z = Q^T tau. Every estimator below needs only this."""

    R: np.ndarray  # (P, P) upper triangular
    z: np.ndarray  # (P,)
    rss_perp: float  # [N^2 m^2] the part of |tau|^2 no phi can explain
    rows: int  # number of torque values (samples x joints)

    def mse(self, phi: np.ndarray) -> float:
        """Mean squared torque residual [N^2 m^2] of phi on the data."""
        r = self.R @ phi - self.z
        return float((r @ r + self.rss_perp) / self.rows)

    def rms(self, phi: np.ndarray) -> float:
        return float(np.sqrt(self.mse(phi)))


def regression(model: ControllerModel, q, qd, qdd, tau, chunk: int = 1000) -> Regression:
    """Stack Y(q_k, q_k', q_k'') over the samples (rows of q, qd, qdd, tau), QR-compressed chunk by chunk."""
    P = PER_LINK * model.n
    Rz = np.zeros((0, P + 1))
    for k0 in range(0, len(q), chunk):
        rows = [np.hstack((regressor(model, *x), t[:, None]))
                for *x, t in zip(q[k0:k0 + chunk], qd[k0:k0 + chunk], qdd[k0:k0 + chunk], tau[k0:k0 + chunk])]
        Rz = _r_factor(np.vstack([Rz] + rows))
    if Rz.shape[0] < P + 1:
        raise ValueError(f"{len(q)} samples give {len(q) * model.n} torque values: need at least {P + 1}")
    return _compressed(Rz, len(q) * model.n)


def _r_factor(A: np.ndarray) -> np.ndarray:
    """The R factor of A's QR: np.linalg.qr(A, mode="r"), which returns R alone (numpy's stubs type every mode's
    result as a QRResult of Q and R)."""
    return cast(np.ndarray, np.linalg.qr(A, mode="r"))


def _compressed(Rz: np.ndarray, rows: int) -> Regression:
    """The Regression of the R factor of [Y tau]."""
    P = Rz.shape[1] - 1
    return Regression(Rz[:P, :P], Rz[:P, P], float(Rz[P, P] ** 2), rows)


def regression_from_rows(Y: np.ndarray, tau: np.ndarray) -> Regression:
    """The same from an explicit stacked Y (K n, P) and tau (K n,)."""
    if Y.ndim != 2 or tau.shape != (Y.shape[0],) or Y.shape[0] <= Y.shape[1]:
        raise ValueError(f"regressor {Y.shape} and torques {tau.shape} do not match: need (K, P), (K,), K > P")
    return _compressed(_r_factor(np.hstack((Y, tau[:, None]))), Y.shape[0])


@dataclass(frozen=True, eq=False)
class OLSResult:
    phi: np.ndarray  # (11 n,) minimum-norm least-squares estimate (An et al. 1988)
    rank: int  # number of identifiable combinations (the base parameters)
    unidentifiable: np.ndarray  # indices of parameters that no torque depends on (zero regressor column)
    identifiable: np.ndarray  # indices of parameters the data determine on their own (not only in combinations)
    residual_rms: float  # [N m]


def ordinary_least_squares(reg: Regression, rtol: float = 1e-10) -> OLSResult:
    """phi = argmin |Y phi - tau|, minimum norm, with the identifiability of each parameter: parameter j is
    identifiable iff e_j lies in the row space of Y, i.e. has no component in its null space."""
    U, s, Vt = np.linalg.svd(reg.R)
    keep = s > rtol * s[0]
    phi = Vt[keep].T @ ((U[:, keep].T @ reg.z) / s[keep])
    null = Vt[~keep]
    col = np.linalg.norm(reg.R, axis=0)
    zero = np.nonzero(col <= rtol * col.max())[0]
    alone = np.nonzero(np.linalg.norm(null, axis=0) < 1e-6)[0]
    return OLSResult(phi, int(keep.sum()), zero, alone, reg.rms(phi))
