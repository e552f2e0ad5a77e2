"""The packed arrays' layouts (model.packed, issue 38): each covers its array with no gap and no overlap, packing and
reading back by name round-trip on both sides of the compiled boundary, and the compiled step slices them by name:
no slice bound in it is a literal."""

import ast
from pathlib import Path

import numpy as np
import pytest
from numba import njit

import opspace_lab as osl
from opspace_lab.control import kernels as K
from opspace_lab.model import packed as P
from opspace_lab.model import spatial
from opspace_lab.run import kernel
from opspace_lab.run.runner import LOG_FIELDS, StepLog

PKG = Path(osl.__file__).resolve().parent
LAYOUTS = (P.SPATIAL, P.TARGET, P.GAINS, P.LOG_ROW)
STEP_MODULES = ("control/kernels.py", "run/kernel.py", "run/runner.py")  # the compiled step: every line of them
STEP_KERNELS = ("control/tasks.py", "model/dynamics.py")  # the step's other compiled functions (their njit ones)
PACKED_SLOTS = ("X_D", "GAINS", "ROWS", "PERTURBATION")  # run.kernel's slots of the packed arrays


@pytest.mark.parametrize("n", (1, 3, 7))
def test_every_layout_covers_its_array_with_no_gap_and_no_overlap(n):
    for layout in LAYOUTS:
        covered = np.zeros(layout.size(n), int)
        end = 0
        for name, size in layout.fields:
            s = layout.slice(name, n)
            assert s.start == end and s.stop - s.start == (n if size == "n" else size), (layout.name, name)
            covered[s] += 1
            end = s.stop
        assert end == layout.size(n) and (covered == 1).all(), layout.name
    assert (P.SPATIAL.size(), P.TARGET.size(), P.GAINS.size(n), P.LOG_ROW.size(n)) == (6, 19, 13 + 5 * n, 4 * n + 27)


def test_the_named_slices_are_the_layouts_and_fixed_where_the_kernels_take_them_as_constants():
    assert (P.LINEAR, P.ANGULAR) == (slice(0, 3), slice(3, 6))
    assert [P.P_D, P.V_D, P.A_D, P.QUAT_D, P.OMEGA_D, P.OMEGADOT_D] == [P.TARGET.slice(f) for f in P.TARGET.names]
    assert [P.KP, P.KD, P.KO, P.KA] == [P.GAINS.slice(g) for g in P.TASK_GAINS]
    assert P.GAINS.slice("alpha") == slice(P.ALPHA, P.ALPHA + 1)
    assert [P.KQP, P.KQD, P.KW, P.Q_REST, P.KN] == [P.GAINS.span(g) for g in P.JOINT_GAINS]
    assert P.ROW_PERTURBATION.size_n == 0 and P.PERTURBATION_SIZE == 10  # Simulation.perturbation's (10,)
    assert LOG_FIELDS == P.LOG_ROW.fields
    with pytest.raises(ValueError, match="number of joints"):
        P.GAINS.slice("Kqp")  # an n-dependent field without n
    with pytest.raises(ValueError, match="before"):
        P.LOG_ROW.span("local", "force")


@njit(cache=False)
def _compiled_bounds(span, n):
    s = P.at(span, n)
    return s.start, s.stop, P.length(span, n)


@njit(cache=False)
def _compiled_joints(span, size):
    return P.joints(span, size)


@pytest.mark.parametrize("n", (1, 7))
def test_the_compiled_spans_agree_with_the_python_slices(n):
    for layout in (P.GAINS, P.LOG_ROW):
        for first in layout.names:
            for last in layout.names[layout.names.index(first):]:
                s = layout.slice(first, n, last)
                span = layout.span(first, last)
                assert _compiled_bounds(span, n) == (s.start, s.stop, s.stop - s.start), (layout.name, first, last)
        assert _compiled_joints(layout.whole, layout.size(n)) == n


def _distinct_gains(n):
    return osl.Gains(Kp=[1, 2, 3], Kd=[4, 5, 6], Ko=[7, 8, 9], Ka=[10, 11, 12], alpha=13.0,
                     Kqp=np.arange(n) + 100.0, Kqd=np.arange(n) + 200.0, Kw=np.arange(n) + 300.0,
                     q_rest=np.arange(n) + 400.0, KN=np.arange(n) + 500.0)


@pytest.mark.parametrize("n", (2, 7))
def test_the_packed_gains_read_back_by_name_in_python_and_in_the_kernels(n):
    g = _distinct_gains(n)
    gv = K.gain_vector(g)
    fields = P.GAINS.read(gv, n)
    for name in P.GAINS.names:
        np.testing.assert_array_equal(fields[name], np.atleast_1d(getattr(g, name)))
    for name, v in zip(P.TASK_GAINS, K.task_gains(gv), strict=True):
        np.testing.assert_array_equal(v, getattr(g, name))
    *joint, alpha = K.joint_gains(gv)
    for name, v in zip(P.JOINT_GAINS, joint, strict=True):
        np.testing.assert_array_equal(v, getattr(g, name))
    assert alpha == g.alpha
    np.testing.assert_array_equal(P.GAINS.pack(fields, n), gv)


def test_the_packed_target_reads_back_by_name():
    rng = np.random.default_rng(38)
    quat = spatial.quat_from_axis_angle(rng.normal(size=3), 0.4)
    attribute = dict(p_d="p", v_d="v", a_d="a", quat_d="quat", omega_d="omega", omegadot_d="omegadot")
    full = osl.Target(rng.normal(size=3), rng.normal(size=3), rng.normal(size=3), quat=quat,
                      omega=rng.normal(size=3), omegadot=rng.normal(size=3))
    for name, v in P.TARGET.read(full.vector()).items():
        np.testing.assert_array_equal(v, getattr(full, attribute[name]))
    np.testing.assert_array_equal(P.TARGET.pack({f: getattr(full, a) for f, a in attribute.items()}), full.vector())
    for quat_or_none in (quat, None):  # the tasks' fast path, with and without an orientation
        fast = osl.Target.of_task(full.p, full.v, full.a, quat_or_none)
        fields = P.TARGET.read(fast.vector())
        for name in ("p_d", "v_d", "a_d"):
            np.testing.assert_array_equal(fields[name], getattr(full, attribute[name]))
        np.testing.assert_array_equal(fields["quat_d"], quat if quat_or_none is not None else np.zeros(4))
        assert not fields["omega_d"].any() and not fields["omegadot_d"].any()
        task = osl.get_task("figure8_orient_slow" if quat_or_none is not None else "figure8_slow")
        out = np.full(P.TARGET_SIZE, np.nan)
        task.vector_into(out, 1.3, full.p, quat)  # the compiled writer of the same layout
        np.testing.assert_array_equal(out, task.target(1.3, full.p, quat).vector())


def test_the_log_row_writes_each_field_where_the_step_log_reads_it(robot):
    n = robot.n
    log = StepLog(3, n)
    assert log.rows.shape == (3, P.LOG_ROW.size(n)) and tuple(log) == P.LOG_ROW.names
    q, qd, tau, applied = (np.arange(n) + k * 10.0 for k in (1, 2, 3, 4))
    x_d = np.arange(P.TARGET_SIZE) + 100.0
    x_d[P.QUAT_D] = spatial.quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.3)
    hand, elbow, perturbation = np.array([0.1, 0.2, 0.3]), np.array([7.0, 8, 9]), np.arange(10) + 50.0
    kernel.log_row(log.rows, 1, q, qd, tau, applied, hand, np.eye(3).ravel(), x_d, True, np.ones(4), elbow,
                   perturbation)
    row = {name: v[1] for name, v in log.items()}
    for name, want in (("q", q), ("qd", qd), ("tau_cmd", tau), ("tau", applied), ("p", hand),
                       ("p_target", x_d[P.P_D]), ("quat", [1, 0, 0, 0]), ("quat_target", x_d[P.QUAT_D]),
                       ("elbow", elbow)):
        np.testing.assert_array_equal(row[name], want, err_msg=name)
    np.testing.assert_array_equal(log.rows[1, P.LOG_ROW.slice("force", n, "local")], perturbation)
    assert np.isnan(log.rows[[0, 2]]).all()


def _literal(node) -> bool:
    return node is not None and any(isinstance(c, ast.Constant) and isinstance(c.value, int) and
                                    not isinstance(c.value, bool) for c in ast.walk(node))


def literal_slices(tree) -> list[str]:
    """The slices of `tree` with an integer literal in a bound (x[9:13], r[c + 3:c + 6], x[:3]) and the calls of
    run.kernel's vec/mat on a packed slot with one in a size (vec(ptr, X_D, 19))."""
    bad = [ast.unparse(s) for s in ast.walk(tree) if isinstance(s, ast.Subscript)
           and any(isinstance(e, ast.Slice) and (_literal(e.lower) or _literal(e.upper) or _literal(e.step))
                   for e in ([s.slice] if not isinstance(s.slice, ast.Tuple) else s.slice.elts))]
    bad += [ast.unparse(c) for c in ast.walk(tree) if isinstance(c, ast.Call) and isinstance(c.func, ast.Name)
            and c.func.id in ("vec", "mat") and len(c.args) > 2 and isinstance(c.args[1], ast.Name)
            and c.args[1].id in PACKED_SLOTS and any(_literal(a) for a in c.args[2:])]
    return bad


def _compiled_functions(tree):
    return [f for f in ast.walk(tree) if isinstance(f, ast.FunctionDef)
            and any("njit" in ast.unparse(d) for d in f.decorator_list)]


def test_no_slice_bound_in_the_compiled_step_is_a_literal():
    bad = {}
    for rel in STEP_MODULES:
        bad[rel] = literal_slices(ast.parse((PKG / rel).read_text()))
    for rel in STEP_KERNELS:
        bad[rel] = [s for f in _compiled_functions(ast.parse((PKG / rel).read_text())) for s in literal_slices(f)]
    assert not any(bad.values()), bad


def test_the_literal_check_catches_planted_offsets():
    planted = ast.parse("def f(r, x_d, c, n, ptr):\n"
                        "    r[c + 3:c + 6] = x_d[0:3]\n"
                        "    r[:, 2 * n:3 * n] = x_d[9:]\n"
                        "    g = vec(ptr, GAINS, 13 + 5 * n)\n"
                        "    ok = r[at(ROW_P, n)], x_d[P_D], r[:n], vec(ptr, Q, 3)\n")
    assert literal_slices(planted) == ["r[c + 3:c + 6]", "x_d[0:3]", "r[:, 2 * n:3 * n]", "x_d[9:]",
                                       "vec(ptr, GAINS, 13 + 5 * n)"]
