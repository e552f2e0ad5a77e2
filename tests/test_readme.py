"""The README: its set-up lines are CI's, its CLI reference is the parser's, and every command in it runs."""

import os
import re
import shlex
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from opspace_lab.cli import reference_markdown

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


@pytest.fixture(scope="module")
def dask_address():
    """The README's Dask example names tcp://127.0.0.1:8786: a local cluster stands in for it."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        yield cluster.scheduler_address


def test_every_readme_command_runs(tmp_path, dask_address):
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}", MPLBACKEND="Agg")
    (tmp_path / "static_scenes").mkdir()
    for cmd in readme_commands():
        cmd = cmd.replace("tcp://127.0.0.1:8786", dask_address).replace("python -m", f"{shlex.quote(sys.executable)} -m")
        if cmd.startswith("opspace-lab serve"):
            proc = subprocess.Popen(cmd, shell=True, cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True, start_new_session=True)
            line = proc.stdout.readline()
            while line and "serving at" not in line:
                line = proc.stdout.readline()
            os.killpg(proc.pid, signal.SIGTERM)
            proc.communicate(timeout=30)
            assert "serving at" in line, cmd
            continue
        done = subprocess.run(cmd, shell=True, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
        assert done.returncode == 0, f"{cmd}\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
    assert list((tmp_path / "recordings").glob("*_step_c6_ideal.rrd"))
    assert (tmp_path / "bench.png").exists() and (tmp_path / "push.png").exists() and (tmp_path / "map.png").exists()
    assert (tmp_path / "static_scenes" / "star_fast_high_c6.html").exists()
