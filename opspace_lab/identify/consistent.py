"""Physically consistent identification (Appendix B): the virtual parameters of eqs. (81)-(89), nonlinear least
squares on them started from OLS, and the convex projection of OLS onto the consistent set (Ting et al. 2006):
an LMI per link solved by a log-det barrier method. Pure functions on a `regression.Regression`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.params import MIN_MASS, LinkParams, from_com
from .regression import PER_LINK, Regression, link_params, link_vector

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


# pinocchio's order (I_xx, I_xy, I_yy, I_xz, I_yz, I_zz) <-> eq. (80)'s (I_xx, I_xy, I_xz, I_yy, I_yz, I_zz): the
# swap of I_yy and I_xz is its own inverse.
_TO_PIN = np.array([0, 1, 2, 3, 4, 5, 7, 6, 8, 9, 10])


def theta_order_from_pinocchio(phi_link: np.ndarray) -> np.ndarray:
    return np.asarray(phi_link)[_TO_PIN]


theta_order_to_pinocchio = theta_order_from_pinocchio


def virtual_jacobian(v: np.ndarray) -> np.ndarray:
    """d theta / d v (11, 11) of eqs. (81)-(89), analytic (the Gauss-Newton step needs it)."""
    v = np.asarray(v, float)
    a, (cx, cy, cz) = v[0], v[1:4]
    m, dm = a * a, 2 * a
    J = np.zeros((11, 11))
    J[0, 0] = dm  # (81)
    for i, c in enumerate((cx, cy, cz)):  # (82)
        J[1 + i, 0], J[1 + i, 1 + i] = dm * c, m
    # (83)-(88): theta = (L L^T)_ij + m (|c|^2 delta_ij - c_i c_j), rows I_xx, I_xy, I_xz, I_yy, I_yz, I_zz
    L_index = np.array([[4, -1, -1], [5, 7, -1], [6, 8, 9]])  # which v is L[r, k] (-1: zero)
    c = np.array([cx, cy, cz])
    for row, (i, j) in zip(range(4, 10), ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
        for k in range(3):  # (L L^T)_ij = sum_k L[i, k] L[j, k]
            li, lj = L_index[i, k], L_index[j, k]
            if li >= 0 and lj >= 0:
                J[row, li] += v[lj]
                J[row, lj] += v[li]
        par = (c @ c) * (i == j) - c[i] * c[j]
        J[row, 0] = dm * par
        for k in range(3):
            J[row, 1 + k] = m * (2 * c[k] * (i == j) - c[j] * (k == i) - c[i] * (k == j))
    J[10, 10] = 2 * v[10]  # (89)
    return J


def phi_from_virtual(V: np.ndarray) -> np.ndarray:
    """The stacked phi (pinocchio order, as the regressor) of stacked virtual parameters, eqs. (81)-(89) per link."""
    return np.concatenate([theta_from_virtual(v)[_TO_PIN] for v in np.reshape(V, (-1, PER_LINK))])


def virtual_from_phi(phi: np.ndarray) -> np.ndarray:
    return np.concatenate([virtual_from_theta(p[_TO_PIN]) for p in np.reshape(phi, (-1, PER_LINK))])


def consistent_start(phi: np.ndarray, min_friction: float = 1e-6, max_com: float = 0.5,
                     min_eig: float = 1e-6) -> np.ndarray:
    """A set consistent in the paper's sense near any phi (e.g. OLS), the NLS's starting point: per link the mass
    at least params.MIN_MASS, the COM kept (within max_com [m] of the joint), the COM inertia's eigenvalues at
    least min_eig times its largest (and 1e-9 kg m^2), the friction at least min_friction. A consistent link
    is kept as it is."""
    out = []
    for p in np.reshape(phi, (-1, PER_LINK)):
        if link_validity(p)["consistent"] and p[10] >= min_friction:
            out.append(p)
            continue
        lp = link_params(p)
        m = max(lp.m, MIN_MASS)
        c = lp.mc / m
        c *= min(1.0, max_com / max(float(np.linalg.norm(c)), 1e-300))
        w, U = np.linalg.eigh(LinkParams(m, m * c, lp.I_o).I_c)
        w = np.maximum(w, max(min_eig * w.max(), 1e-9))
        out.append(link_vector(from_com(m, c, (U * w) @ U.T, max(lp.viscous, min_friction))))
    return np.concatenate(out)


@dataclass(frozen=True, eq=False)
class FitResult:
    phi: np.ndarray  # (11 n,) the estimate, pinocchio order
    residual_rms: float  # [N m] on the fitted data
    iterations: int
    converged: bool


def nonlinear_least_squares(reg: Regression, phi_start: np.ndarray, max_iter: int = 2000) -> FitResult:
    """The consistent estimate of Appendix B: min over virtual parameters v of |Y phi(v) - tau|^2, phi(v) by
    eqs. (81)-(89), by Levenberg-Marquardt from the consistent set nearest phi_start (see consistent_start).
    Every iterate is physically consistent by construction."""
    V = virtual_from_phi(consistent_start(phi_start))
    nl = len(V) // PER_LINK

    def residual(V):
        return reg.R @ phi_from_virtual(V) - reg.z

    r = residual(V)
    cost, mu, quiet, it = r @ r, 1e-3, 0, 0
    for it in range(1, max_iter + 1):
        Jv = np.zeros((len(V), len(V)))
        for i in range(nl):
            s = slice(PER_LINK * i, PER_LINK * (i + 1))
            Jv[s, s] = virtual_jacobian(V[s])[_TO_PIN]
        J = reg.R @ Jv
        A, g = J.T @ J, J.T @ r
        D = np.diag(A).max()  # Levenberg's damping mu D E: Marquardt's diag(A) lets the directions the data
        while True:  # barely see take huge steps into the parametrisation's curvature, and the fit stalls
            step = np.linalg.solve(A + mu * D * np.eye(len(V)), -g)
            r_new = residual(V + step)
            c_new = r_new @ r_new
            if c_new < cost:
                break
            mu *= 4.0
            if mu > 1e16:  # no step along which the cost still decreases: a minimum
                return FitResult(phi_from_virtual(V), reg.rms(phi_from_virtual(V)), it, True)
        gain = cost - c_new
        V, r, cost, mu = V + step, r_new, c_new, max(mu / 3.0, 1e-12)
        quiet = quiet + 1 if gain <= 1e-13 * (cost + reg.rss_perp) else 0
        if quiet >= 5:
            return FitResult(phi_from_virtual(V), reg.rms(phi_from_virtual(V)), it, True)
    return FitResult(phi_from_virtual(V), reg.rms(phi_from_virtual(V)), it, False)


# -- the convex projection ----------------------------------------------------------------------------------------
# A link is consistent in the paper's sense (m > 0, I_c positive definite, d >= 0) iff d >= 0 and the linear matrix
# inequality  [[I_o, S(h)], [S(h)^T, m E]] > 0  holds (S(h) the cross-product matrix of h = m c): its Schur
# complement is I_o - S(h) S(h)^T / m = I_o - m (|c|^2 E - c c^T) = I_c. The constraint set is convex.

_LMI_BASIS = np.zeros((10, 6, 6))  # the 6x6 matrix as sum_j phi_j B_j over a link's 10 inertial parameters
_LMI_BASIS[0, 3:, 3:] = np.eye(3)
for _j, (_a, _b) in enumerate(((2, 1), (0, 2), (1, 0))):  # S(h) = [[0, -hz, hy], [hz, 0, -hx], [-hy, hx, 0]]
    _B = np.zeros((3, 3))
    _B[_a, _b], _B[_b, _a] = 1.0, -1.0
    _LMI_BASIS[1 + _j, :3, 3:], _LMI_BASIS[1 + _j, 3:, :3] = _B, _B.T
for _j, (_a, _b) in enumerate(((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))):  # pinocchio's inertia order
    _LMI_BASIS[4 + _j, _a, _b] = _LMI_BASIS[4 + _j, _b, _a] = 1.0


def consistency_lmi(phi_link: np.ndarray) -> np.ndarray:
    """[[I_o, S(h)], [S(h)^T, m E]] of one link (pinocchio order): positive definite iff m > 0 and I_c > 0."""
    return np.tensordot(np.asarray(phi_link)[:10], _LMI_BASIS, axes=1)


def _barrier(phi: np.ndarray):
    """-sum log det LMI_i - sum log d_i, its gradient and Hessian; None outside the set."""
    P = len(phi)
    val, grad, hess = 0.0, np.zeros(P), np.zeros((P, P))
    for i in range(P // PER_LINK):
        s = PER_LINK * i
        d = phi[s + 10]
        try:
            C = np.linalg.cholesky(consistency_lmi(phi[s:s + 10]))
        except np.linalg.LinAlgError:
            return None
        if not d > 0:
            return None
        X = np.linalg.inv(C).T @ np.linalg.inv(C)  # LMI^-1
        XB = np.einsum("ab,jbc->jac", X, _LMI_BASIS)
        val -= 2.0 * np.log(np.diag(C)).sum() + np.log(d)
        grad[s:s + 10] = -np.einsum("jaa->j", XB)
        hess[s:s + 10, s:s + 10] = np.einsum("jab,kba->jk", XB, XB)
        grad[s + 10], hess[s + 10, s + 10] = -1.0 / d, 1.0 / d**2
    return val, grad, hess


def convex_projection(reg: Regression, phi_ols: np.ndarray, rel_gap: float = 1e-9, ridge: float = 1e-9,
                      rtol: float = 1e-10) -> FitResult:
    """The projection of the OLS estimate onto the consistent set (Ting et al. 2006), in the metric the data give
    it: min |Y phi - tau|^2 / rows + r |N^T (phi - phi_ols)|^2 subject to every link's LMI and d >= 0, where
    |Y phi - tau|^2 = |Y (phi - phi_ols)|^2 + const and N spans the directions no torque sees: the small ridge r
    (ridge times the mean curvature of the fit) picks one optimum among them, and bounds the barrier problem.
    Convex, solved by a log-det barrier method: Newton with backtracking for t = 10^k, until the duality gap
    nu / t is below rel_gap times the cost (or 1e-22 times the mean squared torque)."""
    _, sv, Vt = np.linalg.svd(reg.R)
    N = Vt[sv <= rtol * sv[0]].T
    H0 = 2.0 * reg.R.T @ reg.R / reg.rows
    r = ridge * np.trace(H0) / len(phi_ols)
    H0 = H0 + 2.0 * r * N @ N.T

    def f(phi):
        e = N.T @ (phi - phi_ols)
        return reg.mse(phi) + r * e @ e

    phi = consistent_start(phi_ols, min_eig=1e-2)  # well inside: Newton's steps are long there
    nu = 7 * (len(phi) // PER_LINK)  # the barrier's parameter: 6 per LMI + 1 per friction
    floor = 1e-22 * (reg.z @ reg.z + reg.rss_perp) / reg.rows
    t, newton = nu / f(phi), 0
    bv, bg, bh = _barrier(phi)
    while True:
        for _ in range(100):
            g = t * (2.0 * reg.R.T @ (reg.R @ phi - reg.z) / reg.rows + 2.0 * r * N @ (N.T @ (phi - phi_ols))) + bg
            H = t * H0 + bh
            D = 1.0 / np.sqrt(np.diag(H))  # Jacobi scaling: t H0 and the barrier's curvature span many decades
            step = -D * np.linalg.solve(D[:, None] * H * D, D * g)
            dec = -g @ step  # the Newton decrement, squared
            if dec < 1e-14:
                break
            F0, a = t * f(phi) + bv, 1.0
            while a > 1e-20:
                b = _barrier(phi + a * step)
                if b is not None and t * f(phi + a * step) + b[0] <= F0 - 0.25 * a * dec:
                    break
                a *= 0.5
            if a <= 1e-20:
                break
            phi, newton, (bv, bg, bh) = phi + a * step, newton + 1, b
        if nu / t <= max(rel_gap * f(phi), floor):
            return FitResult(phi, reg.rms(phi), newton, True)
        t *= 10.0


def link_validity(phi_link: np.ndarray) -> dict:
    """Physical validity of one link (pinocchio order): the paper's (m > 0, I_c positive definite, d >= 0) and
    the stronger realisability by a mass density (params.LinkParams.is_physically_valid)."""
    m, d = phi_link[0], phi_link[10]
    lmi_min = float(np.linalg.eigvalsh(consistency_lmi(phi_link)).min())
    ic_min = float(np.linalg.eigvalsh(link_params(phi_link).I_c).min()) if m > 0 else float("nan")
    return {"mass": float(m), "com_inertia_min_eig": ic_min, "friction": float(d),
            "consistent": bool(m > 0 and ic_min > 0 and d >= 0), "lmi_min_eig": lmi_min,
            "density": bool(m > 0 and d >= 0 and link_params(phi_link).is_physically_valid())}


def strictly_consistent(phi: np.ndarray, min_mass: float = MIN_MASS, min_eig: float = 1e-9) -> np.ndarray:
    """A consistent estimate moved off the boundary of the set, where noisy data put it (a COM inertia singular
    to rounding, a zero mass): per link the mass raised to min_mass [kg] with the first moment and I_o kept
    (which only grows I_c), then I_c's eigenvalues raised to min_eig [kg m^2], the friction to >= 0. The torques
    change only where the fit sat on the boundary, by about the floors times the motion."""
    out = []
    for p in np.reshape(phi, (-1, PER_LINK)):
        lp = link_params(p)
        lp = LinkParams(max(lp.m, min_mass), lp.mc, lp.I_o, max(lp.viscous, 0.0))
        w, U = np.linalg.eigh(lp.I_c)
        I_o = lp.I_o + (U * (np.maximum(w, min_eig) - w)) @ U.T
        out.append(link_vector(LinkParams(lp.m, lp.mc, 0.5 * (I_o + I_o.T), lp.viscous)))
    return np.concatenate(out)
