"""Building the compiled step: numba compiles it once per installation (about two to three minutes on two cores)
into its on-disk cache, part by part, saying which; every later process loads it in under a second.

    parts()            the compile in order, each (what, function): the stages' callees first (each law's
                       kernel with the types the step calls it with), then the stages, then a short workload that
                       compiles what Python calls directly (a switch's cross-fade, a task's target)
    build(progress)    compiles them here, calling progress(done, total, what) before each; one build at a time
                       per cache (a lock file beside it): a second waits for the first and then loads
    Builder            the same in a child process (`python -m opspace_lab.run.build`), read line by line: what
                       `serve` runs while its arms step the reference step (model.compiled), so the page stays
                       smooth; `done`, `failed` and `progress` say how far it is
    is_cached()        whether numba's cache already holds the stages (loading them, never compiling)

    prepare(choice)    the step of this process, chosen once, before its first run: compiled where the cache holds
                       it, else the reference step (model.compiled) or, for the grids, a build first
    take_over()        the compiled step in place of the reference step after a build elsewhere

The lab never waits for it: a cold process runs the reference step; `serve` takes the compiled step over when its
build is done (live/stepping.py), the grids (`bench`, `sweep`, ...) build first.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

from . import kernel, step

C1, C2, F2 = "float64[::1]", "float64[:,::1]", "float64[::1,:]"
_RAW = ", ".join((F2, C1, F2, F2, F2, C1, C2, C1))  # ControllerModel.raw as the step's fmat, vec and mat give it
# The law kernels' types as the compiled step calls them (kernel.law, kernel.reference_stage); a test checks that
# compiling the stages after them adds no other (tests/test_build.py).
SIGNATURES = {
    "law_on_pass_in": f"{C1}({C1}, int64, {_RAW}, {C1}, int64, {C1}, {C1}, {C1})",
    "velocity_on_pass_in": f"{C1}({C1}, {_RAW}, {C1}, int64, {C1}, {C1}, {C1}, float64, {C2}, {C1})",
    "hsu_on_pass_in": f"{C1}({C1}, {_RAW}, {C1}, int64, {C1}, {C1}, {C1}, float64, {C2}, {C1})",
}


def _law(name: str) -> Callable[[], object]:
    """Compile a law kernel for its argument types, as a tuple: numba's cache keys an entry by the signature as
    given, and a call from Python (a switch's cross-fade) looks the kernel up by its argument types."""
    from numba.core.sigutils import normalize_signature

    from ..control import kernels

    return lambda: getattr(kernels, name).compile(normalize_signature(SIGNATURES[name])[0])


def _stage(i: int) -> Callable[[], object]:
    return lambda: kernel.STAGES[i].compile(kernel._SIGNATURES[i])


def _python_calls() -> None:
    """What Python calls compiled outside the stages: a controller switch's cross-fade (each law's command from
    Python), a task's target, the recorder's quaternion; a few steps of a run per controller, switched once."""
    from ..control.gains import paper_gains
    from ..control.tasks import get_task
    from ..model.robot import load_robot
    from ..plant.presets import get_preset
    from .runner import Runner, StepLog

    robot = load_robot()
    for preset, task_name in (("sarcos", "figure8_slow"), ("ideal", "figure8_orient_fast")):
        task = get_task(task_name)
        runner = Runner(robot, get_preset(preset), 5, paper_gains(5, task.setting, robot), task)
        log = StepLog(64, robot.n)
        for number in range(1, 9):
            runner.set_controller(number, paper_gains(number, task.setting, robot))
            for k in range(4):
                runner.step(log, k)


def parts() -> list[tuple[str, Callable[[], object]]]:
    """The build in order, each (what it compiles, in the paper's terms; the call that compiles it)."""
    return [("the sensors (Section 6)", _stage(0)),
            ("controllers 4-8 (eqs. 38-66)", _law("law_on_pass_in")),
            ("controller 2 (eq. 23)", _law("velocity_on_pass_in")),
            ("controller 3 (eqs. 32-35)", _law("hsu_on_pass_in")),
            ("controller 1 (eqs. 11-14)", _stage(2)),
            ("the step: target, delay, actuator, log", _stage(1)),
            ("the calls from Python: switches, targets", _python_calls)]


def _lock_path() -> Path:
    """A file beside numba's cache of the step (its __pycache__, or NUMBA_CACHE_DIR's folder for it)."""
    cache = kernel.finish_stage._cache.cache_path
    return Path(cache) / "opspace-lab-build.lock"


class _Lock:
    """An exclusive lock on the build's file, held while compiling (fcntl; nothing where the cache is read-only)."""

    def __enter__(self):
        import fcntl

        try:
            self._file = open(_lock_path(), "w")  # held for the block
        except OSError:
            self._file = None
            return self
        fcntl.flock(self._file, fcntl.LOCK_EX)
        return self

    def __exit__(self, *exc):
        if self._file is not None:
            self._file.close()  # releases the lock


def build(progress: Callable[[int, int, str], None] | None = None) -> float:
    """Compile every part (or load it, where numba's cache has it) in this process; progress(done, total, what)
    before each part and (total, total, "") at the end. Returns the seconds it took."""
    from ..model import compiled

    if compiled.running() != compiled.COMPILED:
        raise RuntimeError("build() compiles: this process runs the reference step (model.compiled.use_reference)")
    step.first_use = step.first_use or {"step": compiled.COMPILED, "built": True, "seconds": 0.0}  # its runs'
    todo = parts()
    t0 = time.perf_counter()
    with _Lock():
        for i, (what, call) in enumerate(todo):
            if progress is not None:
                progress(i, len(todo), what)
            call()
    if progress is not None:
        progress(len(todo), len(todo), "")
    return time.perf_counter() - t0


def main() -> int:
    """`python -m opspace_lab.run.build`: the build, one line `done total what` before each part on stdout, and
    `total total` at the end."""
    build(lambda done, total, what: print(done, total, what, flush=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
