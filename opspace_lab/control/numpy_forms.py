"""The reference step's numpy forms of the kernels it spends most time in (model.compiled.numpy_form): the same
arithmetic by whole-array numpy calls, where the kernel's element loops run as Python at about 0.1 us an element.
Everything else of the reference step is the kernels' own Python. tests/test_build.py checks each form against
its kernel on random inputs, and the two steps against each other over whole runs.

    lu_solve_in, pinv_into, inertia_weighted_pinv_into   Section 2's J^+ and eq. (50)'s J-bar, M-bar (LAPACK's
                                                          gesv, as the kernel's LU with partial pivoting)
    matvec_into, matvec_t_into                            A x and A^T x
    hand_kinematics_into, hand_terms_into                 eqs. (1)-(4) at the hand from pinocchio's pass
    work                                                  the law's workspace views, made once per buffer
"""

from __future__ import annotations

import numpy as np

from ..model import dynamics
from ..model.compiled import numpy_form
from ..model.spatial import quat_from_rotation_into
from . import linalg
from . import work as workspace


@numpy_form(linalg.lu_solve_in)
def lu_solve_in(a, x):
    x[...] = np.linalg.solve(a, x)


@numpy_form(linalg.matvec_into)
def matvec_into(A, x, out):
    return np.dot(A, x, out=out)


@numpy_form(linalg.matvec_t_into)
def matvec_t_into(A, x, out):
    return np.dot(A.T, x, out=out)


@numpy_form(linalg.pinv_into)
def pinv_into(J, JJt, X, Jp):
    """J^+ = J^T (J J^T)^-1 (Section 2)."""
    np.dot(J, J.T, out=JJt)
    X[...] = np.linalg.solve(JJt, J)
    Jp[...] = X.T
    return Jp


@numpy_form(linalg.inertia_weighted_pinv_into)
def inertia_weighted_pinv_into(J, M, a, MinvJt, JMJ, Jbar, Mbar):
    """J-bar = M^-1 J^T (J M^-1 J^T)^-1, M-bar = (J M^-1 J^T)^-1 (eq. (50))."""
    MinvJt[...] = np.linalg.solve(M, J.T)
    np.dot(J, MinvJt, out=JMJ)
    Mbar[...] = np.linalg.solve(JMJ, np.eye(JMJ.shape[0]))
    np.dot(MinvJt, Mbar, out=Jbar)


def _skew(v):
    return np.array(((0.0, -v[2], v[1]), (v[2], 0.0, -v[0]), (-v[1], v[0], 0.0)))


@numpy_form(dynamics.hand_kinematics_into)
def hand_kinematics_into(J_world, R_joint, p_joint, R_frame, p_frame, J, p, R, quat):
    """p = p_joint + R_joint p_frame, R = R_joint R_frame, J = [v_O + omega x p; omega] column by column."""
    p[...] = p_joint + R_joint @ p_frame
    np.dot(R_joint, R_frame, out=R)
    J[:3] = J_world[:3] - _skew(p) @ J_world[3:]  # omega x p = -[p]x omega
    J[3:] = J_world[3:]
    quat_from_rotation_into(R, quat)


_UPPER: dict[int, np.ndarray] = {}  # n -> the mask of an (n, n) matrix's upper triangle


@numpy_form(dynamics.hand_terms_into)
def hand_terms_into(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, qd, M, h, J, dJdq, p,
                    quat, twist, R, acc):
    """M from CRBA's upper triangle, h = nle, the hand's J, p, quat, twist J q-dot and J-dot q-dot (eq. (4))."""
    n = M_upper.shape[0]
    upper = _UPPER.get(n)
    if upper is None:
        upper = _UPPER[n] = np.triu(np.ones((n, n), bool))
    np.copyto(M, np.where(upper, M_upper, M_upper.T))
    h[...] = nle
    hand_kinematics_into(J_world, R_joint, p_joint, R_frame, p_frame, J, p, R, quat)
    np.dot(J, qd, out=twist)
    np.dot(dJ_world, qd, out=acc)
    a, al, v, w = acc[:3], acc[3:], twist[:3], twist[3:]
    dJdq[0] = a[0] + al[1] * p[2] - al[2] * p[1] + w[1] * v[2] - w[2] * v[1]
    dJdq[1] = a[1] + al[2] * p[0] - al[0] * p[2] + w[2] * v[0] - w[0] * v[2]
    dJdq[2] = a[2] + al[0] * p[1] - al[1] * p[0] + w[0] * v[1] - w[1] * v[0]
    dJdq[3:] = al


_WORK: dict[tuple[int, int, int], object] = {}  # (buffer address, n, m) -> its views (control.work.Work)
_work_views = workspace.work.py_func


@numpy_form(workspace.work)
def work(buf, n, m):
    """control.work.work's views of buf, made once per buffer (a buffer is the run's, kept while it is bound)."""
    key = (buf.ctypes.data, n, m)
    views = _WORK.get(key)
    if views is None:
        if len(_WORK) > 256:
            _WORK.clear()
        views = _WORK[key] = _work_views(buf, n, m)
    return views
