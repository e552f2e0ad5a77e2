"""Linear algebra on the laws' small matrices (7 x 7, 7 x 3, 7 x 6), compiled (numba): the pseudo-inverses of
Section 2 and eq. (50) and the null-space projection.

Solves use LU with partial pivoting (as LAPACK's gesv does), so an indefinite model M (an inconsistent identified
set, Appendix B) is solved as before, not refused; a singular one raises LinAlgError. Each function has an `_into`
form that writes into arrays it is given (the compiled step's law workspace: no allocation per step) and a form
that allocates them, with the same arithmetic in the same order (bit for bit the same numbers). The readable
numpy forms these equal are in tests/numpy_laws.py (tests/test_kernels.py compares them).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_OPT = dict(cache=True, nogil=True)
_INLINE = dict(_OPT, inline="always")  # compiled into its caller: no call, no reference counting of its arrays


@njit(**_INLINE)
def lu_solve_in(a, x):
    """x <- X with A X = B, in place: a (k, k) holds A and is overwritten by its elimination, x (k, r) holds B:
    Gaussian elimination with partial pivoting."""
    k, r = a.shape[0], x.shape[1]
    for j in range(k):
        p = j
        for i in range(j + 1, k):
            if abs(a[i, j]) > abs(a[p, j]):
                p = i
        if a[p, j] == 0.0:
            raise np.linalg.LinAlgError("Singular matrix")
        if p != j:
            for c in range(k):
                a[j, c], a[p, c] = a[p, c], a[j, c]
            for c in range(r):
                x[j, c], x[p, c] = x[p, c], x[j, c]
        for i in range(j + 1, k):
            f = a[i, j] / a[j, j]
            for c in range(j + 1, k):
                a[i, c] -= f * a[j, c]
            for c in range(r):
                x[i, c] -= f * x[j, c]
    for j in range(k - 1, -1, -1):
        for c in range(r):
            s = x[j, c]
            for i in range(j + 1, k):
                s -= a[j, i] * x[i, c]
            x[j, c] = s / a[j, j]


@njit(**_OPT)
def lu_solve(A, B):
    """X with A X = B, A (k, k), B (k, r) (lu_solve_in on copies)."""
    x = B.copy()
    lu_solve_in(A.copy(), x)
    return x


@njit(**_INLINE)
def matvec_into(A, x, out):
    """out <- A x; returns out."""
    for i in range(A.shape[0]):
        s = 0.0
        for j in range(A.shape[1]):
            s += A[i, j] * x[j]
        out[i] = s
    return out


@njit(**_INLINE)
def matvec_t_into(A, x, out):
    """out <- A^T x; returns out."""
    for j in range(A.shape[1]):
        s = 0.0
        for i in range(A.shape[0]):
            s += A[i, j] * x[i]
        out[j] = s
    return out


@njit(**_OPT)
def matvec_t(A, x):
    """A^T x."""
    return matvec_t_into(A, x, np.zeros(A.shape[1]))


@njit(**_INLINE)
def pinv_into(J, JJt, X, Jp):
    """Jp <- J^+ = J^T (J J^T)^-1 of a full-row-rank J (m, n), Section 2: (n, m); JJt (m, m) and X (m, n) are
    scratch (X ends as (J J^T)^-1 J). Returns Jp."""
    m, n = J.shape
    for i in range(m):
        for j in range(m):
            s = 0.0
            for c in range(n):
                s += J[i, c] * J[j, c]
            JJt[i, j] = s
    X[:, :] = J
    lu_solve_in(JJt, X)
    for i in range(n):
        for j in range(m):
            Jp[i, j] = X[j, i]
    return Jp


@njit(**_OPT)
def pinv(J):
    """J^+ (pinv_into on fresh arrays): (n, m)."""
    m, n = J.shape
    return pinv_into(J, np.zeros((m, m)), np.empty((m, n)), np.empty((n, m)))


@njit(**_INLINE)
def inertia_weighted_pinv_into(J, M, a, MinvJt, JMJ, Jbar, Mbar):
    """Jbar <- J-bar = M^-1 J^T (J M^-1 J^T)^-1 and Mbar <- M-bar = (J M^-1 J^T)^-1, eq. (50): (n, m), (m, m); a
    (n, n), MinvJt (n, m) and JMJ (m, m) are scratch (MinvJt ends as M^-1 J^T)."""
    m, n = J.shape
    a[:, :] = M
    for i in range(n):
        for j in range(m):
            MinvJt[i, j] = J[j, i]
    lu_solve_in(a, MinvJt)
    for i in range(m):
        for j in range(m):
            s = 0.0
            for c in range(n):
                s += J[i, c] * MinvJt[c, j]
            JMJ[i, j] = s
    for i in range(m):
        for j in range(m):
            Mbar[i, j] = 1.0 if i == j else 0.0
    lu_solve_in(JMJ, Mbar)
    for i in range(n):
        for j in range(m):
            s = 0.0
            for c in range(m):
                s += MinvJt[i, c] * Mbar[c, j]
            Jbar[i, j] = s


@njit(**_OPT)
def inertia_weighted_pinv(J, M):
    """J-bar and M-bar of eq. (50) (inertia_weighted_pinv_into on fresh arrays): (n, m), (m, m)."""
    m, n = J.shape
    Jbar, Mbar = np.empty((n, m)), np.empty((m, m))
    inertia_weighted_pinv_into(J, M, np.empty((n, n)), np.empty((n, m)), np.empty((m, m)), Jbar, Mbar)
    return Jbar, Mbar


@njit(**_INLINE)
def null_project_into(Jp, J, x, y, out):
    """out <- (I - J^+ J) x: the part of x in the null space of J (eqs. (11), (34), (43)); with J-bar for J^+,
    (64); y (m,) is scratch (J x). Returns out."""
    matvec_into(J, x, y)
    matvec_into(Jp, y, out)
    for i in range(x.shape[0]):
        out[i] = x[i] - out[i]
    return out


@njit(**_OPT)
def null_project(Jp, J, x):
    """(I - J^+ J) x (null_project_into on fresh arrays)."""
    return null_project_into(Jp, J, x, np.empty(J.shape[0]), np.empty(x.shape[0]))
