"""The first minute (issue 37): a cold numba cache runs the reference step at once (model.compiled: the compiled
functions as the Python they are written in), the compiled step is built part by part (run.build) and taken over
without a bump; the two steps agree."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.control.gains import paper_gains
from opspace_lab.control.tasks import get_task
from opspace_lab.live.lab import Lab
from opspace_lab.model import compiled
from opspace_lab.plant.presets import get_preset
from opspace_lab.run import build
from opspace_lab.run.runner import Runner, StepLog
from opspace_lab.run.step import Progress, bar, prepare
from tests.conftest import wait_for
from tests.support import Clock

OPSPACE_LAB = str(Path(sys.executable).parent / "opspace-lab")
EXAMPLE_LAW = str(Path(__file__).resolve().parents[1] / "examples" / "07_own_controller_5.py") + \
    ":SimplifiedAcceleration"


def _cold(tmp_path, **extra) -> dict:
    """The environment of a process on a fresh install: numba's cache empty (a folder of its own), the step left
    to the lab (auto)."""
    import os

    cache = tmp_path / "numba-cache"
    cache.mkdir(exist_ok=True)
    return {**os.environ, "NUMBA_CACHE_DIR": str(cache), "OPSPACE_LAB_STEP": "auto", **extra}


def _compiled_files(tmp_path) -> list[Path]:
    return sorted((tmp_path / "numba-cache").rglob("*.nbc"))


CASES = [("ideal", "figure8_orient_fast", {}), ("sarcos", "star_fast_high", {}),
         ("sarcos", "figure8_slow", {"sensor_noise": 1e-3, "control_rate": 360, "actuator_lag": 0.004}),
         ("ideal", "figure8_slow", {"mass_matrix_error": 0.2})]


def _runner(robot, number, preset, task, knobs):
    spec = get_task(task)
    return Runner(robot, get_preset(preset).with_knobs(**knobs), number, paper_gains(number, spec.setting, robot),
                  spec)


def _steps(runner, log, rows) -> int | None:
    """Step the rows; the step at which the run diverged (None: it did not)."""
    for k in rows:
        if runner.step(log, k)[0]:
            return k
    return None


@pytest.mark.parametrize("preset,task,knobs", CASES, ids=["ideal-orient", "sarcos-star", "noise-360Hz",
                                                           "diagnostic-M"])
@pytest.mark.parametrize("number", sorted(osl.CONTROLLERS))
def test_the_reference_step_is_the_compiled_step_and_takes_over_without_a_bump(robot, number, preset, task, knobs):
    """600 steps on the compiled step, against 300 on the reference step and 300 more after the compiled step
    took over the same runner (what serve does when its build ends): every log column agrees to 1e-9 of its
    scale, for every controller, with sensing and noise, a delay, the actuator's lag, orientation and a
    diagnostic model; both stop at the same step where one diverges."""
    prepare()
    a, b = _runner(robot, number, preset, task, knobs), _runner(robot, number, preset, task, knobs)
    la, lb = StepLog(600, robot.n), StepLog(600, robot.n)
    stop_a = _steps(a, la, range(600))
    compiled.use_reference()
    try:
        assert compiled.running() == compiled.REFERENCE
        stop_b = _steps(b, lb, range(300))
    finally:
        compiled.use_compiled()
    if stop_b is None:
        stop_b = _steps(b, lb, range(300, 600))  # the same runner, its tables and state, now compiled
    assert stop_a == stop_b  # both diverge at the same step, if at all (controller 1 at 360 Hz does)
    rows = slice(0, 600 if stop_a is None else stop_a + 1)
    scale = np.maximum(np.nanmax(np.abs(la.rows[rows]), axis=0), 1.0)
    assert np.all(np.abs(la.rows[rows] - lb.rows[rows]) <= 1e-9 * scale), np.abs(la.rows - lb.rows).max()


def test_the_python_forms_are_put_back_everywhere(robot):
    """use_reference replaces every compiled dispatcher of the loaded lab by its Python (and numba's casts by
    theirs); use_compiled puts back every one, in every module, including one imported while the reference step
    ran."""
    from numba.core.registry import CPUDispatcher

    prepare()

    def dispatchers():
        return {(name, key) for name, mod in list(sys.modules.items()) if name.startswith("opspace_lab.")
                for key, value in vars(mod).items() if isinstance(value, CPUDispatcher)}

    before = dispatchers()
    assert len(before) > 50
    compiled.use_reference()
    try:
        assert dispatchers() == set()
        import opspace_lab.studies.effects  # noqa: F401 (a module imported while the reference step runs)
    finally:
        compiled.use_compiled()
    assert dispatchers() >= before
    assert compiled.running() == compiled.COMPILED


def test_a_cold_cache_runs_the_reference_step_at_once_and_compiles_nothing(tmp_path, spawn, robot):
    """A short command on a fresh install (numba's cache empty): `run --json` runs the reference step, says so
    (its JSON and one line on stderr naming `opspace-lab compile`), writes no compiled function into the cache,
    and measures what the compiled step measures (RMS to 1e-9 m)."""
    rc, out, err = spawn.run([OPSPACE_LAB, "run", "--task", "step", "--controller", "6", "--json"], 600,
                             env=_cold(tmp_path))
    assert rc == 0, err
    cold = json.loads(out)
    assert cold["step"] == "reference"
    assert "runs the reference step" in err and "opspace-lab compile" in err
    assert _compiled_files(tmp_path) == []
    prepare()
    warm = osl.run_experiment("step", controller=6, preset="ideal")
    assert compiled.running() == compiled.COMPILED
    assert cold["rms_position_m"] == pytest.approx(warm.rms_position, abs=1e-9)


@pytest.mark.parametrize("command", [["check-law", EXAMPLE_LAW], ["lesson", "run", "coupled_gains"],
                                     ["push", "--controllers", "4", "7"]], ids=["check-law", "lesson", "push"])
def test_short_commands_on_a_cold_cache_run_the_reference_step(tmp_path, spawn, command):
    """A grader's check-law, a lesson and the push test on a fresh install: each passes on the reference step
    and compiles nothing (their warm and cold times: docs/performance.md)."""
    rc, out, err = spawn.run([OPSPACE_LAB, *command], 900, env=_cold(tmp_path))
    assert rc == 0, (out[-2000:], err[-2000:])
    assert "runs the reference step" in err
    assert _compiled_files(tmp_path) == []


def test_the_step_choice_is_checked(tmp_path, spawn):
    rc, out, err = spawn.run([OPSPACE_LAB, "run", "--task", "step"], 120,
                             env=_cold(tmp_path, OPSPACE_LAB_STEP="fast"))
    assert rc == 2 and "OPSPACE_LAB_STEP='fast': allowed auto, compiled, reference" in err


class _Finished:
    """A Builder whose build is over (ok, or failed with `failed`)."""

    def __init__(self, failed: str = ""):
        import threading

        self.failed, self.seconds, self.progress = failed, 123.0, Progress(7, 7, "")
        self.finished = threading.Event()
        self.finished.set()

    @property
    def ok(self):
        return not self.failed

    def stop(self):
        pass


def test_the_live_lab_says_which_step_and_takes_the_compiled_one_over(robot):
    """A lab started on the reference step while a build runs says so on its status line, with the build's
    progress; when the build is done its next tick takes the compiled step over (the notice says so) and the
    arms go on from where they were."""
    prepare()
    clock = Clock()
    compiled.use_reference()
    try:
        lab = Lab(robot, (5, 7), recordings=None, clock=clock)
        running = _Finished()
        running.finished.clear()
        running.progress = Progress(3, 7, "controller 3 (eqs. 32-35)")
        lab.stepping.builder = running
        lab.tick(200)
        status = lab.snapshot().status
        assert status.step == "reference"
        assert "Reference step (Python) while compiling 3 of 7: controller 3 (eqs. 32-35)." in status.text
        t, hand = lab.t, lab.arms[1].runner.sim.hand_position().copy()
        running.finished.set()
        lab.tick(1)
    finally:
        compiled.use_compiled()
    status = lab.snapshot().status
    assert status.step == "compiled" and "Reference step" not in status.text
    assert status.notice.startswith("Compiled: full speed (numba built the closed-loop step in 123 s)")
    assert lab.t == pytest.approx(t + robot_dt(lab)) and np.linalg.norm(lab.arms[1].runner.sim.hand_position()
                                                                         - hand) < 1e-3
    lab.stop()


def robot_dt(lab) -> float:
    return lab.arms[0].runner.sim.dt


def test_a_failed_build_is_said_and_the_arms_go_on(robot):
    prepare()
    compiled.use_reference()
    try:
        lab = Lab(robot, (5,), recordings=None, clock=Clock())
        lab.stepping.builder = _Finished("the build exited 1: MemoryError")
        lab.tick(20)
        status = lab.snapshot().status
        assert status.step == "reference" and "could not be built (the build exited 1: MemoryError)" in status.notice
        assert lab.t > 0
    finally:
        compiled.use_compiled()
    lab.stop()


def test_the_build_progress_bar():
    assert bar(3, 7, "controller 3 (eqs. 32-35)") == "[#########...........] 3 of 7: controller 3 (eqs. 32-35)"
    assert bar(7, 7, "") == "[####################] 7 of 7: done"


def test_a_cold_serve_moves_the_arm_at_once_and_takes_the_compiled_step_over(tmp_path, spawn):
    """`serve` on an empty cache: its URL and a moving arm come before the compile ends (the page's status line
    says "Reference step (Python) while compiling", its clock passes t = 1 s), the terminal shows the build part
    by part, and when it ends the page says "Compiled: full speed" and the arm goes on. The cache it built then
    holds each law kernel once, with the types the step calls it with, and every command loads it."""
    import re

    from tests.conftest import LineReader, kill_group
    from tests.support import Client, free_port

    port = free_port()
    proc = spawn([sys.executable, "-m", "opspace_lab", "serve", "--port", str(port), "--no-record"],
                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=_cold(tmp_path))
    out = LineReader(proc.stdout)
    assert out.wait_for("opspace-lab serving at", timeout=300), out.text()
    assert "the reference step (Python) from the start" in out.text()
    client = Client(port, keep=True)

    def texts():
        return [v.replace("\\", "") for m in list(client.received) if m.get("type") == "GuiUpdateMessage"
                for v in m.get("updates", {}).values() if isinstance(v, str)]  # the status line's markdown, unescaped

    def clock() -> float:
        found = [float(x) for v in texts() for x in re.findall(r"t = (\d+\.\d) s", v)]
        return max(found, default=0.0)

    assert wait_for(lambda: clock() >= 1.0 and any("while compiling" in v for v in texts()), timeout=300)
    assert not any("Compiled: full speed" in v for v in texts())  # it moved before the build was done
    assert out.wait_for("  compiling [", timeout=60)
    assert wait_for(lambda: any("Compiled: full speed" in v for v in texts()), timeout=1500), out.text()
    t = clock()
    assert wait_for(lambda: clock() > t + 1.0, timeout=120)  # the arm goes on, compiled
    text = out.text()
    assert "compiled: full speed" in text
    parts = [line.split("] ", 1)[1] for line in text.splitlines() if line.startswith("  compiling [")]
    assert [p.split(":")[0] for p in parts] == [f"{i} of 7" for i in range(7)], parts  # part by part, in order
    client.close()
    kill_group(proc)
    # what it built: each law kernel compiled once, for the types of build.SIGNATURES (neither the stages nor the
    # calls from Python compiled it again: one entry in its cache index); a build now loads everything
    env = _cold(tmp_path)
    probe = ("import json\nfrom opspace_lab.control import kernels as K\nfrom opspace_lab.run import build\n"
             "entries = {n: len(getattr(K, n)._cache._cache_file._load_index()) for n in build.SIGNATURES}\n"
             "build.build()\nprint(json.dumps([entries, {n: sum(getattr(K, n).stats.cache_misses.values()) "
             "for n in build.SIGNATURES}]))")
    rc, out_, err = spawn.run([sys.executable, "-c", probe], 600, env=env)
    assert rc == 0, err
    assert json.loads(out_) == [{name: 1 for name in build.SIGNATURES}, {name: 0 for name in build.SIGNATURES}]
    rc, out_, err = spawn.run([OPSPACE_LAB, "compile"], 600, env=env)
    assert rc == 0 and "the compiled step (ready" in out_, err
    rc, out_, err = spawn.run([OPSPACE_LAB, "run", "--task", "step", "--json"], 600, env=env)
    assert rc == 0 and json.loads(out_)["step"] == "compiled", err


@pytest.mark.parametrize("m", [3, 6])
def test_the_numpy_forms_equal_their_kernels(robot, exact, rng, m):
    """Each numpy form of the reference step (control/numpy_forms.py) gives its kernel's numbers, to rounding, on
    random arms states and matrices: J^+ (Section 2), J-bar and M-bar (eq. (50)), the solves and products, the
    hand's terms (eqs. (1)-(4)), and the same workspace views."""
    from opspace_lab.control import linalg, numpy_forms, work
    from opspace_lab.model import dynamics
    from tests.conftest import random_state

    assert set(compiled._FORMS) == {linalg.lu_solve_in, linalg.matvec_into, linalg.matvec_t_into, linalg.pinv_into,
                                    linalg.inertia_weighted_pinv_into, dynamics.hand_kinematics_into,
                                    dynamics.hand_terms_into, work.work}
    n = robot.n
    for _ in range(10):
        q, qd = random_state(robot, rng)
        exact.update(q, qd)
        raw = exact.raw
        outs = []
        for f in (dynamics.hand_terms, None):
            if f is not None:
                outs.append(f(*raw, qd))
            else:
                M, h, J, dJdq, p, quat, twist = (np.empty((n, n)), np.empty(n), np.empty((6, n)), np.empty(6),
                                                 np.empty(3), np.empty(4), np.empty(6))
                numpy_forms.hand_terms_into(*raw, qd, M, h, J, dJdq, p, quat, twist, np.empty((3, 3)), np.empty(6))
                outs.append((M, h, J, dJdq, p, quat, twist))
        for a, b in zip(*outs):
            np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12)
        M, J = outs[0][0], outs[0][2][:m]
        np.testing.assert_allclose(numpy_forms.pinv_into(J, np.empty((m, m)), np.empty((m, n)), np.empty((n, m))),
                                   linalg.pinv(J), rtol=1e-9, atol=1e-12)
        Jbar, Mbar = np.empty((n, m)), np.empty((m, m))
        numpy_forms.inertia_weighted_pinv_into(J, M, np.empty((n, n)), np.empty((n, m)), np.empty((m, m)), Jbar,
                                               Mbar)
        ref = linalg.inertia_weighted_pinv(J, M)
        np.testing.assert_allclose(Jbar, ref[0], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(Mbar, ref[1], rtol=1e-9, atol=1e-9)
        x, b = rng.normal(size=n), rng.normal(size=(n, 2))
        np.testing.assert_allclose(numpy_forms.matvec_into(M, x, np.empty(n)), M @ x, rtol=1e-12)
        np.testing.assert_allclose(numpy_forms.matvec_t_into(J, x[:m], np.empty(n)), linalg.matvec_t(J, x[:m]),
                                   rtol=1e-12, atol=1e-14)
        solved = b.copy()
        numpy_forms.lu_solve_in(M.copy(), solved)
        np.testing.assert_allclose(solved, linalg.lu_solve(M, b), rtol=1e-9)
    buf = np.zeros(work.work_size(n))
    mine, theirs = numpy_forms.work(buf, n, m), work.work.py_func  # the views of the same memory, field by field
    compiled.use_reference()
    try:
        views = theirs(buf, n, m)
    finally:
        compiled.use_compiled()
    for a, b in zip(mine, views):
        assert a.shape == b.shape and a.ctypes.data == b.ctypes.data
