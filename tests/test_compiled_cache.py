"""numba's cache keys a compiled function on its own file only; model.compiled.refresh makes a module's cached
functions follow the files they compile in (the laws inline control.linalg, model.dynamics, ...)."""

import subprocess
import sys
import textwrap

CALLER = """
from numba import njit
from helper import value
from opspace_lab.model.compiled import refresh

@njit(cache=True)
def read():
    return value()

refresh(__name__, "helper")
print(read())
"""


def _run(folder) -> str:
    out = subprocess.run([sys.executable, "-c", "import caller"], cwd=folder, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def _helper(folder, value: int) -> None:
    (folder / "helper.py").write_text(textwrap.dedent(f"""
        from numba import njit

        @njit(cache=True)
        def value():
            return {value}
        """))


def test_a_cached_function_follows_an_edited_helper_in_another_file(tmp_path):
    (tmp_path / "caller.py").write_text(CALLER)
    _helper(tmp_path, 1)
    assert _run(tmp_path) == "1"
    assert _run(tmp_path) == "1"  # from the cache: the stamp matches
    _helper(tmp_path, 2)  # caller.py untouched: numba alone would load the cached read() that returns 1
    assert _run(tmp_path) == "2"


def test_one_compile_per_install_is_shared_by_every_command(spawn):
    """After `opspace-lab compile` (it builds where the cache is cold, or finds the step there), a grader's
    `check-law`, a lesson and a run of an own law load it from numba's cache, left to choose (auto): none of them
    compiles or falls back to the reference step (each a process of its own, as a class runs them)."""
    import os
    from pathlib import Path

    opspace_lab = str(Path(sys.executable).parent / "opspace-lab")
    law = str(Path(__file__).resolve().parents[1] / "examples" / "07_own_controller_5.py") + ":SimplifiedAcceleration"
    rc, out, err = spawn.run([opspace_lab, "compile"], 1200)
    assert rc == 0 and "the compiled step" in out, err
    auto = {**os.environ, "OPSPACE_LAB_STEP": "auto"}
    for command in (["check-law", law], ["lesson", "run", "coupled_gains"], ["run", "--task", "step", "--law", law]):
        rc, out, err = spawn.run([opspace_lab, *command], 1200, env=auto)
        assert rc == 0 and "compil" not in err and "reference step" not in err, (command, err)
