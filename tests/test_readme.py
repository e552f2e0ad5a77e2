"""The README: its set-up lines are CI's, its CLI reference is the parser's, and every command in it runs."""

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from opspace_lab.cli import reference_markdown
from tests.conftest import LineReader, kill_group

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
BIN = Path(sys.executable).parent


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    test_cmd = next(line for line in ci if "pytest" in line)
    assert test_cmd in README.splitlines()


def test_readme_first_command_starts_the_lab():
    first = next(line for line in README.splitlines() if line.startswith("python3 -m venv .venv"))
    assert first.endswith(".venv/bin/opspace-lab serve")


def test_cli_reference_is_up_to_date():
    """Regenerate with: opspace-lab reference, between the cli-reference markers."""
    body = README.split("<!-- cli-reference:start -->\n", 1)[1].split("\n<!-- cli-reference:end -->", 1)[0]
    assert body.strip() == reference_markdown().strip()


def readme_commands() -> list[str]:
    """Every command the README gives: the lines of its sh blocks that call the lab, and the inline commands
    (with options, or `python -m opspace_lab...`), in the README's order, comments dropped."""
    cmds = []
    for block in re.findall(r"```sh\n(.*?)```", README, flags=re.S):
        for line in block.splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith(("opspace-lab ", "python -m opspace_lab")):
                cmds.append(line)
    for span in re.findall(r"`((?:opspace-lab|python -m opspace_lab)[^`]*)`", README):
        if ("[" not in span and " / " not in span and "\n" not in span and (" --" in span or span.startswith("python -m"))
                and span not in cmds):
            cmds.append(span)
    return cmds


def test_the_readme_gives_the_commands_we_expect():
    cmds = readme_commands()
    for needed in ("opspace-lab bench --preset sarcos", "opspace-lab push", "opspace-lab sweep", "opspace-lab run",
                   "opspace-lab inspect", "opspace-lab compare", "opspace-lab export-scene", "opspace-lab bench --perf",
                   "python -m opspace_lab.perf live"):
        assert any(c.startswith(needed) for c in cmds), needed


# The smallest arguments that exercise each command: at most 2 tasks x 2 controllers x 1 seed, 2 values of a
# sweep, 10 s of excitation, 50 postures, 1 browser for 2 s. The full grids are benchmarks (README), not tests.
SMALL = {
    "opspace-lab serve": {"--host": ["127.0.0.1"]},  # the lecture example binds every interface; here, loopback
    "opspace-lab bench": {"--tasks": ["step", "figure8_slow"], "--controllers": ["2", "5"], "--seeds": ["0"]},
    "opspace-lab push": {"--controllers": ["5", "7"]},
    "opspace-lab fit-preset": {"--levels": ["0.1", "0.15"], "--controllers": ["1", "7"], "--no-held-out": []},
    "opspace-lab effects": {"--effects": ["torque_bias"], "--levels": ["0", "0.1"], "--controllers": ["1", "7"]},
    "opspace-lab sweep": {"--values": 2, "--controllers": 2, "--tasks": 1, "--seeds": ["0"]},
    "opspace-lab identify collect": {"--duration": ["10"]},
    "python -m opspace_lab.perf soak": {"--minutes": ["0.3"]},
    "python -m opspace_lab.perf recordings": {"--runs": ["3"]},
    "python -m opspace_lab.perf readers": {"--minutes": ["1"]},
    "opspace-lab identify report": {"--tasks": 1, "--controllers": 2, "--postures": ["50"]},
    "python -m opspace_lab.perf live": {"--browsers": ["1"], "--seconds": ["2"]},
    "python -m opspace_lab.perf load": {"--clients": ["3"], "--seconds": ["2"]},
    "python -m opspace_lab.perf": {"--repeats": ["1"]},
}


def shrink(cmd: str) -> str:
    """`cmd` with the SMALL arguments: a list replaces the option's values, a number keeps that many of the
    command's own (or as many of the list's defaults). `bench --perf` and the single runs are small already."""
    rule = next((v for k, v in SMALL.items() if cmd == k or cmd.startswith(k + " ")), None)
    if rule is None or "--perf" in cmd.split():
        return cmd
    tokens = shlex.split(cmd)
    for opt, small in rule.items():
        if opt in tokens:
            i = tokens.index(opt)
            j = i + 1
            while j < len(tokens) and not tokens[j].startswith("-"):
                j += 1
            values = tokens[i + 1:j] if isinstance(small, int) else small
            tokens[i + 1:j] = values[:small] if isinstance(small, int) else values
        elif not isinstance(small, int):
            tokens += [opt, *small]
    return shlex.join(tokens)


def test_shrink_keeps_the_command_and_cuts_its_grid():
    assert shrink("opspace-lab bench --preset sarcos --json b.json") == (
        "opspace-lab bench --preset sarcos --json b.json --tasks step figure8_slow --controllers 2 5 --seeds 0")
    assert shrink("opspace-lab sweep --param Kp --values 25 50 100 --tasks step --controllers 6 --dask A") == (
        "opspace-lab sweep --param Kp --values 25 50 --tasks step --controllers 6 --dask A --seeds 0")
    assert shrink("opspace-lab bench --perf") == "opspace-lab bench --perf"
    assert shrink("python -m opspace_lab.perf live") == "python -m opspace_lab.perf live --browsers 1 --seconds 2"


@pytest.fixture(scope="module")
def dask_address():
    """The README's Dask example names tcp://127.0.0.1:8786: a local cluster stands in for it."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        yield cluster.scheduler_address


def test_every_readme_command_runs(tmp_path, dask_address, spawn):
    """Each command of the README, in its order and with the smallest arguments that exercise it, exits 0;
    `serve` starts serving and stops on SIGTERM. Each runs in its own process group, killed with its workers on
    a failure or a timeout."""
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}", MPLBACKEND="Agg")
    (tmp_path / "static_scenes").mkdir()
    for cmd in readme_commands():
        if cmd.startswith("python -m opspace_lab.perf live") and not shutil.which("/usr/bin/chromium"):
            if os.environ.get("OPSPACE_LAB_REQUIRE_BROWSER"):
                raise AssertionError(f"{cmd} needs /usr/bin/chromium")
            continue
        cmd = shrink(cmd).replace("tcp://127.0.0.1:8786", dask_address)
        cmd = cmd.replace("python -m", f"{shlex.quote(sys.executable)} -m")
        if cmd.startswith("opspace-lab serve"):
            proc = spawn(cmd, shell=True, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True)
            out = LineReader(proc.stdout)
            line = out.wait_for("serving at", timeout=300)
            kill_group(proc)
            assert line is not None, f"{cmd}\n{out.text()[-2000:]}"
            continue
        code, stdout, stderr = spawn.run(cmd, timeout=900, shell=True, cwd=tmp_path, env=env)
        assert code == 0, f"{cmd}\n{stdout[-2000:]}\n{stderr[-2000:]}"
    assert list((tmp_path / "recordings").glob("*_step_c6_ideal.rrd"))
    assert (tmp_path / "bench.png").exists() and (tmp_path / "push.png").exists() and (tmp_path / "map.png").exists()
    assert (tmp_path / "static_scenes" / "star_fast_high_c6.html").exists()
