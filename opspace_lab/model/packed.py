"""The packed arrays of the compiled step, each declared once as a table of named fields (name, size), a size an
int or "n" (the joints): every offset and length follows from the order. Both sides of the compiled boundary read
these tables: Python packs, splits and checks by them (control.kernels.gain_vector, control.target.Target,
run.runner.StepLog), and the kernels slice by the slices and spans made from them here, never by a literal.

    SPATIAL  (6,)          [linear; angular]: the hand's twist [p-dot; omega] = J q-dot (eq. (3)), J-dot q-dot
                           (eq. (4)), x_r-dot and x_r-ddot of eqs. (10) and (26) where m = 6 (m = 3: linear alone)
    TARGET   (19,)         Target.vector(): p_d, v_d, a_d (3,), quat_d (4,: w x y z; zeros for a position task),
                           omega_d, omegadot_d (3,): x_d, x_d-dot, x_d-ddot of Section 2 with Section 4's orientation
    GAINS    (13 + 5 n,)   gain_vector: Kp, Kd, Ko, Ka (3,), alpha (1,: eq. (9)'s step), Kqp, Kqd, Kw, q_rest,
                           KN (n,) (Section 6.1; control.gains)
    LOG_ROW  (4 n + 27,)   a step's log row (run.runner.LOG_FIELDS): q, qd, tau_cmd, tau (n,), p, p_target (3,),
                           quat, quat_target (4,), elbow, force, point (3,), link (1,), local (3,)

A field of fixed offset and size is also a plain slice (P_D, KP, LINEAR, ...), a constant in compiled code. A field
whose offset or size depends on n is a Span (start_n, start, size_n, size): it begins at start_n n + start and is
size_n n + size long, also a constant in compiled code; there `at(span, n)` is its slice for n joints and
`length(span, n)` its length (both inlined: the same arithmetic as the literal offsets they replace).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit


class Span(NamedTuple):
    """Where a field lies in its array: offset start_n n + start, length size_n n + size (n joints)."""

    start_n: int
    start: int
    size_n: int
    size: int


class Layout:
    """A packed float64 array: its fields (name, size) in order, a size an int or "n"; spans, slices and packing
    by name."""

    def __init__(self, name: str, fields: tuple):
        self.name, self.fields = name, tuple(fields)
        self.spans, start_n, start = {}, 0, 0
        for field, size in self.fields:
            size_n, size_c = (1, 0) if size == "n" else (0, int(size))
            self.spans[field] = Span(start_n, start, size_n, size_c)
            start_n, start = start_n + size_n, start + size_c
        self.whole = Span(0, 0, start_n, start)  # the array itself

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(field for field, _ in self.fields)

    def span(self, first: str, last: str | None = None) -> Span:
        """The span of a field, or of the run of fields from `first` through `last`."""
        a, b = self.spans[first], self.spans[last or first]
        if self.names.index(last or first) < self.names.index(first):
            raise ValueError(f"{self.name}: {last} comes before {first}")
        return Span(a.start_n, a.start, b.start_n + b.size_n - a.start_n, b.start + b.size - a.start)

    def size(self, n: int | None = None) -> int:
        """The array's length for n joints (n may be left out where no field depends on it)."""
        return _bounds(self.whole, n, self.name)[1]

    def slice(self, first: str, n: int | None = None, last: str | None = None) -> slice:
        """The slice of a field (or of first .. last) for n joints (n may be left out for a fixed one)."""
        return slice(*_bounds(self.span(first, last), n, f"{self.name}.{first}"))

    def read(self, array: np.ndarray, n: int | None = None) -> dict[str, np.ndarray]:
        """name -> view of `array` (the layout's length for n joints): the fields, by name."""
        if array.shape[-1] != self.size(n):
            raise ValueError(f"a {self.name} array is {self.size(n)} long here, got shape {array.shape}")
        return {field: array[..., self.slice(field, n)] for field in self.names}

    def pack(self, values: dict, n: int | None = None) -> np.ndarray:
        """A new array of the fields' values by name (every field given; a scalar fills its field)."""
        missing = set(self.names) - set(values)
        if missing:
            raise ValueError(f"{self.name}: no value for {sorted(missing)}")
        out = np.empty(self.size(n))
        for field in self.names:
            out[self.slice(field, n)] = values[field]
        return out


def _bounds(span: Span, n: int | None, what: str) -> tuple[int, int]:
    if n is None:
        if span.start_n or span.size_n:
            raise ValueError(f"{what} depends on the number of joints n: give it")
        n = 0
    start = span.start_n * n + span.start
    return start, start + span.size_n * n + span.size


@njit(cache=True, nogil=True, inline="always")
def at(span, n):
    """span's slice of its array for n joints (compiled code)."""
    start = span.start_n * n + span.start
    return slice(start, start + span.size_n * n + span.size)


@njit(cache=True, nogil=True, inline="always")
def length(span, n):
    """span's length for n joints (compiled code)."""
    return span.size_n * n + span.size


@njit(cache=True, nogil=True, inline="always")
def joints(span, size):
    """The n for which the array span covers is `size` long (compiled code): the packed gains' n."""
    return (size - span.size) // span.size_n


# -- the layouts -------------------------------------------------------------------------------------------------
SPATIAL = Layout("spatial vector", (("linear", 3), ("angular", 3)))
LINEAR, ANGULAR = SPATIAL.slice("linear"), SPATIAL.slice("angular")

TARGET = Layout("target", (("p_d", 3), ("v_d", 3), ("a_d", 3), ("quat_d", 4), ("omega_d", 3), ("omegadot_d", 3)))
P_D, V_D, A_D, QUAT_D, OMEGA_D, OMEGADOT_D = (TARGET.slice(f) for f in TARGET.names)
TARGET_SIZE = TARGET.size()

TASK_GAINS = ("Kp", "Kd", "Ko", "Ka")  # (3,) each, first
JOINT_GAINS = ("Kqp", "Kqd", "Kw", "q_rest", "KN")  # (n,) each, after alpha
GAINS = Layout("gains", tuple((g, 3) for g in TASK_GAINS) + (("alpha", 1),) + tuple((g, "n") for g in JOINT_GAINS))
KP, KD, KO, KA = (GAINS.slice(g) for g in TASK_GAINS)
ALPHA = GAINS.slice("alpha").start  # alpha, the step on the cost gradient of eq. (9): one number
KQP, KQD, KW, Q_REST, KN = (GAINS.span(g) for g in JOINT_GAINS)
GAINS_ALL = GAINS.whole  # the packed gains' length: length(GAINS_ALL, n); their n: joints(GAINS_ALL, size)

LOG_ROW = Layout("log row", (("q", "n"), ("qd", "n"), ("tau_cmd", "n"), ("tau", "n"), ("p", 3), ("p_target", 3),
                             ("quat", 4), ("quat_target", 4), ("elbow", 3), ("force", 3), ("point", 3), ("link", 1),
                             ("local", 3)))
# force, point, link, local: the perturbation the step applies (plant.simulation.Simulation.perturbation, (10,)),
# link -1 for none
(ROW_Q, ROW_QD, ROW_TAU_CMD, ROW_TAU, ROW_P, ROW_P_TARGET, ROW_QUAT, ROW_QUAT_TARGET, ROW_ELBOW) = (
    LOG_ROW.span(f) for f in ("q", "qd", "tau_cmd", "tau", "p", "p_target", "quat", "quat_target", "elbow"))
ROW_PERTURBATION = LOG_ROW.span("force", "local")
ROW_ALL = LOG_ROW.whole  # the row's length: length(ROW_ALL, n)
PERTURBATION_SIZE = ROW_PERTURBATION.size  # (10,): no field of it depends on n
