"""The compiled laws' workspace: every array a law computes during a control step, as named views of one
preallocated buffer, so that a law allocates nothing per step (each small array numba makes costs about 0.04 us,
and a law made two dozen of them).

    buffer = np.zeros(work_size(n))    once, by the law's owner (run.runner.bind, or a fresh one per call)
    w = work(buffer, n, m)             in compiled code: the views (no allocation, no reference counting), m = 3
                                       or 6 task dimensions; the owner keeps `buffer` alive while they are used

Work's fields, by what they hold (n joints, m task dimensions):
    M (n, n), h (n,), J6 (6, n), dJdq6 (6,), p (3,), quat (4,), twist (6,)   the terms (model.dynamics.hand_terms)
    J (m, n), dJdq (m,)                                                       their task rows (views of J6, dJdq6)
    R (3, 3), acc (6,)                                                        the hand's rotation, J_world-dot q-dot
    xr (m,), e (m,), e_o (3,)                       x_r-dot or x_r-ddot, x_r-ddot - J-dot q-dot, eq. (72)'s error
    JJt (m, m), X (m, n), Jp (n, m)                 J J^T, (J J^T)^-1 J and J^+ (control.linalg.pinv_into)
    a (n, n), MinvJt (n, m), JMJ (m, m), Jbar (n, m), Mbar (m, m)   eq. (50) (inertia_weighted_pinv_into)
    F (m,), y (m,), y2 (m,)                          task-space vectors: a force, J x, J-bar^T tau_null
    u, v, z, tau (n,)                                joint-space vectors: the null command, q_r-ddot, a projection,
                                                     the torque
    d (n m,), dd (n m,)                              a numerical derivative (eq. (12), or J^+-dot of controller 3)
                                                     and its filtered value
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import carray, njit, types
from numba.core import cgutils
from numba.extending import intrinsic

Work = namedtuple("Work", ["M", "h", "J6", "dJdq6", "p", "quat", "twist", "J", "dJdq", "R", "acc", "xr", "e",
                           "e_o", "JJt", "X", "Jp", "a", "MinvJt", "JMJ", "Jbar", "Mbar", "F", "y", "y2", "u",
                           "v", "z", "tau", "d", "dd"])


@njit(cache=True, nogil=True)
def work_size(n):
    """The buffer's length for n joints (the largest task, m = 6)."""
    m = 6
    return (n * n + n + 6 * n + 6 + 3 + 4 + 6 + 9 + 6 + m + m + 3 + m * m + m * n + n * m + n * n + n * m + m * m
            + n * m + m * m + 3 * m + 4 * n + 2 * n * m)


@intrinsic
def pointer(typingctx, address):
    """An int64 address as a void pointer (the one cast from a number to memory)."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)
    return types.voidptr(types.int64), codegen


@njit(cache=True, nogil=True, inline="always")
def work(buf, n, m):
    """Work's views of buf (work_size(n) long) for n joints and m task dimensions. The views are made from buf's
    address (numba.carray): they hold no reference to it, which costs nothing per view, so the caller keeps buf
    alive while they are used and copies out what it returns."""
    base, o = buf.ctypes.data, 0

    def take(o, size):
        return carray(pointer(base + 8 * o), (size,), dtype=np.float64), o + size

    def take2(o, rows, cols):
        return carray(pointer(base + 8 * o), (rows, cols), dtype=np.float64), o + rows * cols

    M, o = take2(o, n, n)
    h, o = take(o, n)
    J6, o = take2(o, 6, n)
    dJdq6, o = take(o, 6)
    p, o = take(o, 3)
    quat, o = take(o, 4)
    twist, o = take(o, 6)
    R, o = take2(o, 3, 3)
    acc, o = take(o, 6)
    xr, o = take(o, m)
    e, o = take(o, m)
    e_o, o = take(o, 3)
    JJt, o = take2(o, m, m)
    X, o = take2(o, m, n)
    Jp, o = take2(o, n, m)
    a, o = take2(o, n, n)
    MinvJt, o = take2(o, n, m)
    JMJ, o = take2(o, m, m)
    Jbar, o = take2(o, n, m)
    Mbar, o = take2(o, m, m)
    F, o = take(o, m)
    y, o = take(o, m)
    y2, o = take(o, m)
    u, o = take(o, n)
    v, o = take(o, n)
    z, o = take(o, n)
    tau, o = take(o, n)
    d, o = take(o, n * m)
    dd, o = take(o, n * m)
    if o > buf.shape[0]:  # the views are unchecked pointers: never past the buffer (work_size and the takes agree)
        raise ValueError("the law workspace is shorter than work_size(n)")
    return Work(M, h, J6, dJdq6, p, quat, twist, J6[:m], dJdq6[:m], R, acc, xr, e, e_o, JJt, X, Jp, a, MinvJt, JMJ,
                Jbar, Mbar, F, y, y2, u, v, z, tau, d, dd)


@njit(cache=True, nogil=True)
def terms_work(buf, M, h, J6, dJdq6, p, quat, twist, m):
    """A Work on buf (work_size(n), kept alive by the caller) holding given terms (model.dynamics.RigidBodyTerms'
    M, h, J, dJdq, p, quat, twist): a law called on terms computed elsewhere (the tests' numpy forms)."""
    n = M.shape[0]
    w = work(buf, n, m)
    w.M[:, :], w.J6[:, :] = M, J6
    w.h[:], w.dJdq6[:], w.p[:], w.quat[:], w.twist[:] = h, dJdq6, p, quat, twist
    return w
