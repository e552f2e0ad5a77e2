"""Mutation testing of the science (issue 39, item 6): each mutant breaks one thing of the paper in the laws, the
orientation error, the tasks or the presets, and the tests must say so.

    .venv/bin/python -m tests.mutants --list               # the mutants, and whether each applies to the sources
    .venv/bin/python -m tests.mutants --out DIR [NAME ...]  # run them (all, or those named), one after another
    .venv/bin/python -m tests.mutants --report DIR          # the score table (markdown) of the results in DIR

A mutant is a list of text substitutions (file, old, new); `old` must occur exactly once in the file (after the
mutant's earlier substitutions), or the mutant refuses to apply (tests/test_mutation_list.py checks every one on
the current sources, so that the list cannot rot silently). Each mutant runs in a throwaway clone of the
committed HEAD (`git clone`, never a worktree: nothing of the shared .git is touched) with its own numba cache
(NUMBA_CACHE_DIR in the clone's folder: the compile cache of the working tree stays valid), the clone's package
first on PYTHONPATH (the venv holds the working tree in editable mode; the run checks which one it imported), under
`nice -n 10`, with this venv's python.

Stage 1 runs the tests that check a property of the paper or of its sources (PROPERTY_TESTS, fastest first,
`-x`: the first failing test is the killer); a mutant that survives them runs stage 2, the comparisons with the
project's own copies (COPIES: an equation restated in a test, the kernels against tests/numpy_laws.py, a preset's
runs against the stored tables), which do not count as a property.
Each test is labelled (KINDS): paper (an identity, a closed form, a bound or a lesson claim of the paper), source
(a value checked against its documented source, not the paper), generic (a contract any law must meet), restated
(an equation written again in the test: run in stage 2) or copy. The score
is the share of mutants killed by a paper test. Each mutant recompiles the laws (2-4 min on a busy two-core
machine): the whole run takes 1.5-2 hours (docs/mutations.md has the table and the score).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
K = "opspace_lab/control/kernels.py"
TASKS = "opspace_lab/control/tasks.py"
PRESETS = "opspace_lab/plant/presets.py"
LAW = "opspace_lab/control/law.py"


@dataclass(frozen=True)
class Mutant:
    name: str
    what: str  # what it breaks, with the paper's equation
    subs: tuple[tuple[str, str, str], ...]  # (file, old, new), applied in order
    first: tuple[str, ...] = ()  # tests to run before the rest: the cheapest that should kill it

    @property
    def part(self) -> str:
        """laws, tasks or presets: which tests run first (FIRST) and which copy is compared (COPIES)."""
        files = {f for f, _, _ in self.subs}
        return "tasks" if files == {TASKS} else "presets" if files == {PRESETS} else "laws"


def _swap(a: int, fa: str, b: int, fb: str) -> tuple[tuple[str, str, str], ...]:
    """The dispatch of law_on_pass_in with controllers a and b exchanged (a's number runs b's law and back)."""
    return ((K, f"number == {a}:\n        tau = {fa}(", f"number == {b}:\n        tau = {fa}("),
            (K, f"number == {b}:\n        tau = {fb}(", f"number == {a}:\n        tau = {fb}("))


C1, C3 = ("tests/test_closed_form.py::test_controller1_winds_up_when_the_arm_is_held",
          "tests/test_closed_form.py::test_controller3_null_space_follows_eq35")  # 1's and 3's own tests
_CROSS = ("(dy * ez - dz * ey)", "(dz * ex - dx * ez)", "(dx * ey - dy * ex)")

MUTANTS = (
    Mutant("swap_4_8", "controllers 4 and 8 exchanged in the dispatch (J^+ for J-bar: eqs. (39), (64))",
           _swap(4, "simplified_acceleration_m", 8, "dynamical_decoupling_m")),
    Mutant("swap_5_6", "controllers 5 and 6 exchanged in the dispatch (eq. (44) for eq. (55))",
           _swap(5, "simplified_acceleration", 6, "gauss")),
    Mutant("swap_6_7", "controllers 6 and 7 exchanged in the dispatch (C + g in task or joint space)",
           _swap(6, "gauss", 7, "dynamical_decoupling")),
    Mutant("eq72_yuan_sign", "eq. (72)'s cross term with Yuan's sign (footnote 3 undone)",
           tuple((K, f"+ {c}", f"- {c}") for c in _CROSS)),
    Mutant("eq72_cross_dropped", "eq. (72) without its cross term [eps_d x] eps",
           tuple((K, f" + {c}", "") for c in _CROSS)),
    Mutant("eq72_no_hemisphere", "eq. (72) on q as given: no choice of q or -q (the same orientation, eq. (71))",
           ((K, "quat[3] < 0.0:\n        sgn = -1.0", "quat[3] < -2.0:\n        sgn = -1.0"),)),
    Mutant("eq77_kd_sign", "eq. (77)'s damping with the wrong sign",
           ((K, "Kd[i] * (v_d[i] - twist[i])", "Kd[i] * (twist[i] - v_d[i])"),)),
    Mutant("eq77_feedforward_dropped", "eq. (77) without the target acceleration p_d-ddot",
           ((K, "pdd_r[i] = a_d[i] + Kd[i]", "pdd_r[i] = Kd[i]"),)),
    Mutant("eq78_ka_dropped", "eq. (78) without the angular damping K_a (omega_d - omega)",
           ((K, "omegadot_d[i] + Ka[i] * (omega_d[i] - omega[i]) - Ko", "omegadot_d[i] - Ko"),)),
    Mutant("eq78_ko_sign", "eq. (78)'s orientation stiffness with the wrong sign",
           ((K, "(omega_d[i] - omega[i]) - Ko[i] * e_o[i]", "(omega_d[i] - omega[i]) + Ko[i] * e_o[i]"),)),
    Mutant("eq74_kp_sign", "eq. (74)'s position gain with the wrong sign",
           ((K, "pd_r[i] = v_d[i] + Kp[i] * (p_d[i] - p[i])", "pd_r[i] = v_d[i] - Kp[i] * (p_d[i] - p[i])"),)),
    Mutant("eq75_feedforward_dropped", "eq. (75) without the target angular velocity omega_d",
           ((K, "omega_r[i] = omega_d[i] - Ko[i] * e_o[i]", "omega_r[i] = -Ko[i] * e_o[i]"),)),
    Mutant("jdot_qdot_sign", "x_r-ddot + J-dot q-dot for x_r-ddot - J-dot q-dot (eqs. (39), (45), (56), (59), (65))",
           ((K, "w.e[i] = w.xr[i] - w.dJdq[i]", "w.e[i] = w.xr[i] + w.dJdq[i]"),)),
    Mutant("eq40_posture_sign", "the null-space term climbs the cost: + alpha grad g (eqs. (40), (46), (60), (66))",
           ((K, "-Kqd[i] * qd[i] - alpha * Kw[i]", "-Kqd[i] * qd[i] + alpha * Kw[i]"),)),
    Mutant("eq40_damping_dropped", "the null-space term without its damping -K_qd q-dot",
           ((K, "out[i] = -Kqd[i] * qd[i] - alpha", "out[i] = -alpha"),)),
    Mutant("m_in_5_null_space", "controller 5's null-space torque premultiplied by M (eq. (43) -> eq. (42))",
           ((K, "    null = null_project_into(Jp, w.J, xi2, w.y, w.z)\n    tau = matvec_into(w.M, qdd_r, w.tau)\n"
                "    for i in range(tau.shape[0]):  # eq. (43)\n        tau[i] = tau[i] + w.h[i] + null[i]",
             "    null = null_project_into(Jp, w.J, xi2, w.y, w.z)\n    for i in range(qdd_r.shape[0]):\n"
             "        qdd_r[i] += null[i]\n    tau = matvec_into(w.M, qdd_r, w.tau)\n"
             "    for i in range(tau.shape[0]):  # eq. (43)\n        tau[i] = tau[i] + w.h[i]"),)),
    Mutant("eq53_gbar_dropped", "controller 6 without J-bar^T (C + g) in its task force (eqs. (51)-(53))",
           ((K, "F[i] += Jbar_h[i]", "F[i] += 0.0 * Jbar_h[i]"),)),
    Mutant("eq58_projection_dropped", "controller 7's null torque not projected: (I - J^T J-bar^T) dropped",
           ((K, "w.h[i] + JtF[i] + tau_null[i] - removed[i]", "w.h[i] + JtF[i] + tau_null[i]"),)),
    Mutant("eq35_kn_sign", "controller 3's null-space velocity feedback K_N with the wrong sign (eq. (35))",
           ((K, "- alpha * Kw[i] * qd[i] - KN[i] * null_v[i]", "- alpha * Kw[i] * qd[i] + KN[i] * null_v[i]"),),
           first=(C3,)),
    Mutant("eq35_jplus_dot_dropped", "controller 3's xi_2 without J^+-dot J (q-dot - xi_1) (eq. (35))",
           ((K, "xi2[i] = xi2[i] - alpha * Kw[i] * qd[i]", "xi2[i] = 0.0 * xi2[i] - alpha * Kw[i] * qd[i]"),),
           first=(C3,)),
    Mutant("eq11_null_sign", "eq. (11)'s null-space term climbs the cost: + alpha (I - J^+ J) grad g",
           ((K, "out[i] = out[i] - alpha * null[i]", "out[i] = out[i] + alpha * null[i]"),)),
    Mutant("eq13_not_integrated", "controller 1's q_r never integrated (eq. (13) dropped)",
           ((K, "q_r[i] += qd_r[i] * dt", "q_r[i] += 0.0 * qd_r[i] * dt"),),
           first=(C1,)),
    Mutant("eq14_kqp_dropped", "controller 1's joint stiffness K_qp (q_r - q) dropped (eq. (14))",
           ((K, " + Kqp[i] * (q_r[i] - q[i])", ""),),
           first=(C1,)),
    Mutant("eq23_kqd_dropped", "controller 2's joint damping K_qd (q_r-dot - q-dot) dropped (eq. (23))",
           ((K, "tau[i] += Kqd[i] * (qd_r[i] - qd[i])", "tau[i] += 0.0 * Kqd[i] * (qd_r[i] - qd[i])"),)),
    Mutant("anchored_always", "controller 1's reference anchored at the measured q every tick in every preset "
           "(eq. (13) as printed undone)",
           ((LAW, "self.anchored_reference = bool(anchored_reference)", "self.anchored_reference = True"),),
           first=(C1,)),
    Mutant("figure8_wide", "the figure 8 twice as wide as tall (Section 6.1: 0.225 m each)",
           ((TASKS, "a, b = FIGURE8_SIZE / 2.0, FIGURE8_SIZE / 2.0", "a, b = FIGURE8_SIZE, FIGURE8_SIZE / 2.0"),)),
    Mutant("star_four_directions", "the star's movements 90 deg apart (Section 6.1: eight directions)",
           ((TASKS, "(k // 2) * math.pi / 4", "(k // 2) * math.pi / 2"),)),
    Mutant("star_low_is_high", "star_slow_low at the high gains (Section 6.1's low-gain tasks)",
           ((TASKS, '1.0, "low"),', '1.0, "high"),'),)),
    Mutant("ideal_model_error", "the ideal preset's model 10 % off its plant (the perfect model of Section 3 gone)",
           ((PRESETS, 'Preset("ideal", model_params="exact")',
             'Preset("ideal", model_params="exact", model_error=0.1)'),)),
    Mutant("sarcos_model_is_plant", "the sarcos preset's controller model equal to its plant (no model error: "
           "model_from_plant='all', M, C and g from the plant's own inertials; the preset stays valid)",
           ((PRESETS, "control_rate=540.0,  # SL_user.h: task servo at 540 Hz",
             'control_rate=540.0,  # SL_user.h: task servo at 540 Hz\n        model_from_plant="all",'),)),
    Mutant("sarcos_no_delay", "the sarcos preset without its one-tick delay",
           ((PRESETS, "delay=1,  # one task-servo tick", "delay=0,  # one task-servo tick"),)),
)

# Stage 1: the tests of properties, the paper's first, fastest first (a mutant compiles what the first calls)
PROPERTY_TESTS = (
    "tests/test_closed_form.py",
    "tests/test_spatial.py",
    "tests/test_tasks.py",
    "tests/test_controllers.py",
    "tests/test_closed_loop.py",
    "tests/test_lessons.py::test_every_claim_of_every_lesson_holds",
    "tests/test_plant.py",  # the presets' documented sources: after the paper's properties
)
# A task's or a preset's mutant first runs the tests of its part (they do not wait for the laws to compile)
FIRST = {"laws": (), "tasks": ("tests/test_tasks.py",),
         "presets": ("tests/test_closed_loop.py", "tests/test_lessons.py::test_every_claim_of_every_lesson_holds")}
# Stage 2, the comparisons with the code's own copies: the kernels against the project's numpy copies of the laws;
# a preset's runs against the stored tables (tests/data/reference_tables.json)
# Tests that restate an equation (the expected value written from the paper's equation in the test) are no
# property of the paper either: stage 1 leaves them out, stage 2 runs them with the copies.
RESTATED = ("tests/test_closed_form.py::test_the_task_references_are_eqs_74_to_79",
            "tests/test_closed_form.py::test_controller1_held_torque_is_eq14_written_out",
            "tests/test_controllers.py::test_velocity_controllers_follow_their_reference",  # eqs. (11), (23)
            "tests/test_controllers.py::test_controller1_integrates_its_reference",  # eqs. (13), (14)
            "tests/test_controllers.py::test_controller1_anchored_starts_every_integration_at_the_measured_q")
COPIES = {"laws": (*RESTATED, "tests/test_kernels.py"), "tasks": ("tests/test_kernels.py",),
          "presets": ("tests/test_speed_invariance.py",)}
COPY_TESTS = tuple(dict.fromkeys(t for tests in COPIES.values() for t in tests))


def selection(mutant: Mutant) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(stage 1, stage 2) for a mutant: its part's tests first, then every property test; then its copies."""
    first = (*mutant.first, *FIRST[mutant.part])
    return (*first, *(t for t in PROPERTY_TESTS if t not in first)), COPIES[mutant.part]

# What each test checks: paper (identity, closed form, bound or lesson claim of the paper), source (a value against
# its documented, non-paper source), generic (a contract of any law), restated (an equation written again in the
# test), copy (against the code's own copy or stored output).
# The longest matching prefix of a test's id wins.
KINDS = {
    "tests/test_closed_form.py": "paper",
    "tests/test_closed_form.py::test_the_task_references": "restated",
    "tests/test_closed_form.py::test_controller1_held_torque": "restated",
    "tests/test_controllers.py::test_velocity_controllers_follow": "restated",
    "tests/test_controllers.py::test_controller1_integrates": "restated",
    "tests/test_controllers.py::test_controller1_anchored": "restated",
    "tests/test_spatial.py": "paper",
    "tests/test_tasks.py": "paper",
    "tests/test_controllers.py": "paper",
    "tests/test_controllers.py::test_registry": "generic",
    "tests/test_controllers.py::test_contract": "generic",
    "tests/test_controllers.py::test_bad_input": "generic",
    "tests/test_plant.py": "source",
    "tests/test_closed_loop.py": "paper",
    "tests/test_closed_loop.py::test_control_rate_and_bad": "generic",
    "tests/test_closed_loop.py::test_results_are_deterministic": "generic",
    "tests/test_closed_loop.py::test_unstable_gains": "generic",
    "tests/test_lessons.py": "paper",
    "tests/test_kernels.py": "copy",
    "tests/test_speed_invariance.py": "copy",
}


def kind_of(test_id: str) -> str:
    best = max((p for p in KINDS if test_id.startswith(p)), key=len, default="")
    return KINDS.get(best, "unknown")


def mutated(mutant: Mutant, read=lambda f: (ROOT / f).read_text()) -> dict[str, str]:
    """The mutated text of each file the mutant touches; ValueError unless each `old` occurs exactly once."""
    texts: dict[str, str] = {}
    for file, old, new in mutant.subs:
        text = texts[file] if file in texts else read(file)
        count = text.count(old)
        if count != 1:
            raise ValueError(f"mutant {mutant.name}: {old!r} occurs {count} times in {file}, not once")
        texts[file] = text.replace(old, new)
    return texts


def _pytest(clone: Path, cache: Path, tests, deselect=()) -> tuple[int, str]:
    env = dict(os.environ, PYTHONPATH=str(clone), NUMBA_CACHE_DIR=str(cache), PYTHONDONTWRITEBYTECODE="1")
    cmd = ["nice", "-n", "10", sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-x", "-q", "-rfE",
           *[t for t in tests if (clone / t.split("::")[0]).exists()], *(f"--deselect={d}" for d in deselect)]
    proc = subprocess.run(cmd, cwd=clone, env=env, capture_output=True, text=True)
    return proc.returncode, proc.stdout + proc.stderr


def _killer(output: str) -> tuple[str | None, bool]:
    """The first failing test's id, and whether it erred (at setup: the mutant refused, not a property seen)."""
    m = re.search(r"^(FAILED|ERROR) (\S+)", output, re.M)
    return (m.group(2), m.group(1) == "ERROR") if m else (None, False)


def run_mutant(mutant: Mutant, out: Path) -> dict:
    """Clone HEAD, apply the mutant, run stage 1 (and stage 2 if it survives); the result is written to out."""
    d = Path(tempfile.mkdtemp(prefix=f"mutant_{mutant.name}_"))
    try:
        clone, cache = d / "c", d / "cache"
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=clone, capture_output=True, text=True,
                              check=True).stdout.strip()
        for file, text in mutated(mutant, lambda f: (clone / f).read_text()).items():
            (clone / file).write_text(text)
        env = dict(os.environ, PYTHONPATH=str(clone))
        where = subprocess.run([sys.executable, "-c", "import opspace_lab; print(opspace_lab.__file__)"], cwd=clone,
                               env=env, capture_output=True, text=True, check=True).stdout.strip()
        if not where.startswith(str(clone)):
            raise RuntimeError(f"the clone's package was not imported: {where}")
        t0 = time.monotonic()
        result = {"name": mutant.name, "what": mutant.what, "head": head, "killer": None, "kind": None}
        for stage, tests in enumerate(selection(mutant), start=1):
            rc, output = _pytest(clone, cache, tests, RESTATED if stage == 1 else ())
            killer, erred = _killer(output)
            if rc != 0:
                result.update(killer=killer or f"pytest exit {rc}", stage=stage,
                              kind=kind_of(killer) if killer and not erred else "error", tail=output[-1500:])
                break
        result["seconds"] = round(time.monotonic() - t0)
    finally:
        shutil.rmtree(d, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{mutant.name}.json").write_text(json.dumps(result, indent=1))
    return result


def report(out: Path) -> str:
    """The score table (markdown) of the results in out, in the order of MUTANTS."""
    rows = {json.loads(p.read_text())["name"]: json.loads(p.read_text()) for p in out.glob("*.json")}
    lines = ["| mutant | what it breaks | killed by | kind | commit |", "|---|---|---|---|---|"]
    for m in MUTANTS:
        r = rows.get(m.name)
        if r is None:
            lines.append(f"| {m.name} | {m.what} | (not run) | | |")
            continue
        lines.append(f"| {m.name} | {m.what} | {r['killer'] or 'survived'} | {r['kind'] or '-'} | {r['head']} |")
    ran = [rows[m.name] for m in MUTANTS if m.name in rows]
    paper = sum(r["kind"] == "paper" for r in ran)
    lines.append("")
    lines.append(f"{paper} of {len(ran)} mutants run are killed by a test of a property of the paper "
                 f"({100 * paper / max(len(ran), 1):.1f} %); {len(MUTANTS)} mutants defined.")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.mutants", description=__doc__.split("\n\n")[0])
    p.add_argument("names", nargs="*", help="mutants to run (default: all)")
    p.add_argument("--list", action="store_true", help="list the mutants and check that each applies")
    p.add_argument("--out", type=Path, help="folder for the results (one JSON file a mutant)")
    p.add_argument("--report", type=Path, help="print the score table of the results in this folder")
    args = p.parse_args(argv)
    if args.list:
        for m in MUTANTS:
            mutated(m)
            print(f"{m.name:28s} {m.what}")
        return 0
    if args.report:
        print(report(args.report))
        return 0
    if not args.out:
        p.error("--out DIR is needed to run mutants")
    known = {m.name: m for m in MUTANTS}
    unknown = [n for n in args.names if n not in known]
    if unknown:
        p.error(f"unknown mutant(s) {unknown}; allowed: {', '.join(known)}")
    for m in [known[n] for n in args.names] if args.names else MUTANTS:
        r = run_mutant(m, args.out)
        print(f"{m.name}: {r['killer'] or 'SURVIVED'} ({r['kind']}, {r['seconds']} s)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
