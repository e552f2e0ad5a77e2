"""Linear algebra on the laws' small matrices (7 x 7, 7 x 3, 7 x 6), compiled (numba): the pseudo-inverses of
Section 2 and eq. (50) and the null-space projection.

Solves use LU with partial pivoting (as LAPACK's gesv does), so an indefinite model M (an inconsistent identified
set, Appendix B) is solved as before, not refused; a singular one raises LinAlgError. The readable numpy forms
these equal are in tests/numpy_laws.py (tests/test_kernels.py compares them).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_OPT = dict(cache=True, nogil=True)


@njit(**_OPT)
def lu_solve(A, B):
    """X with A X = B, A (k, k), B (k, r): Gaussian elimination with partial pivoting."""
    k, r = A.shape[0], B.shape[1]
    a = A.copy()
    x = B.copy()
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
    return x


@njit(**_OPT)
def matvec(A, x):
    """A x."""
    out = np.zeros(A.shape[0])
    for i in range(A.shape[0]):
        s = 0.0
        for j in range(A.shape[1]):
            s += A[i, j] * x[j]
        out[i] = s
    return out


@njit(**_OPT)
def matvec_t(A, x):
    """A^T x."""
    out = np.zeros(A.shape[1])
    for j in range(A.shape[1]):
        s = 0.0
        for i in range(A.shape[0]):
            s += A[i, j] * x[i]
        out[j] = s
    return out


@njit(**_OPT)
def pinv(J):
    """J^+ = J^T (J J^T)^-1 of a full-row-rank J (m, n), Section 2: (n, m)."""
    m, n = J.shape
    JJt = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            s = 0.0
            for c in range(n):
                s += J[i, c] * J[j, c]
            JJt[i, j] = s
    return lu_solve(JJt, J.copy()).T.copy()


@njit(**_OPT)
def inertia_weighted_pinv(J, M):
    """J-bar = M^-1 J^T (J M^-1 J^T)^-1 and M-bar = (J M^-1 J^T)^-1, eq. (50): (n, m), (m, m)."""
    m, n = J.shape
    MinvJt = lu_solve(M, J.T.copy())  # (n, m)
    JMJ = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            s = 0.0
            for c in range(n):
                s += J[i, c] * MinvJt[c, j]
            JMJ[i, j] = s
    Mbar = lu_solve(JMJ, np.eye(m))
    Jbar = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            s = 0.0
            for c in range(m):
                s += MinvJt[i, c] * Mbar[c, j]
            Jbar[i, j] = s
    return Jbar, Mbar


@njit(**_OPT)
def null_project(Jp, J, x):
    """(I - J^+ J) x: the part of x in the null space of J (eqs. (11), (34), (43)); with J-bar for J^+, (64)."""
    return x - matvec(Jp, matvec(J, x))
