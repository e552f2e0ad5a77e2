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


class _SlowStage:
    """A stage that takes a while to compile (as a fresh install's do, about 90 s here) and counts a cache miss."""

    def __init__(self, name: str, seconds: float):
        self.__name__, self.seconds = name, seconds
        self.stats = type("Stats", (), {"cache_misses": {}})()

    def compile(self, sig):
        import time

        time.sleep(self.seconds)
        self.stats.cache_misses[sig] = 1


def test_a_first_bind_that_compiles_says_so_while_it_waits_and_what_it_compiled_after(monkeypatch, capsys):
    from opspace_lab.run import kernel

    monkeypatch.setattr(kernel, "first_use", None)
    monkeypatch.setattr(kernel, "SAY_COMPILING", 0.05)
    monkeypatch.setattr(kernel, "STAGES", (_SlowStage("slow_stage", 2.0),))
    used = kernel.ensure_compiled()
    err = capsys.readouterr().err
    assert "compiling the closed-loop step" in err  # said while it compiled
    assert "compiled slow_stage (numba) in" in err  # and what, after
    assert used["compiled"] == ["slow_stage"] and used["seconds"] >= 2.0
    monkeypatch.setattr(kernel, "first_use", None)
    monkeypatch.setattr(kernel, "SAY_COMPILING", 60.0)  # a load that ends before the threshold, however busy the machine
    monkeypatch.setattr(kernel, "STAGES", (_SlowStage("quick_stage", 0.0),))
    kernel.ensure_compiled()
    assert "compiling" not in capsys.readouterr().err  # nothing while a load is quick


def test_one_compile_per_install_is_shared_by_every_command(spawn):
    """After one command has the closed-loop step compiled (here `run`: it compiles where the cache is cold, or
    loads), a grader's `check-law`, a lesson and a run of an own law load it from numba's cache: none of them says
    it is compiling (each a process of its own, as a class runs them)."""
    from pathlib import Path

    opspace_lab = str(Path(sys.executable).parent / "opspace-lab")
    law = str(Path(__file__).resolve().parents[1] / "examples" / "07_own_controller_5.py") + ":SimplifiedAcceleration"
    rc, out, err = spawn.run([opspace_lab, "run", "--task", "step"], 1200)
    assert rc == 0, err
    for command in (["check-law", law], ["lesson", "run", "coupled_gains"], ["run", "--task", "step", "--law", law]):
        rc, out, err = spawn.run([opspace_lab, *command], 1200)
        assert rc == 0 and "compil" not in err, (command, err)
