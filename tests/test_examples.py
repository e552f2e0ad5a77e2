"""The examples (examples/NN_*.py): each one's docstring and length, and each one run short as a user runs it (a
subprocess in its own process group, a temporary folder as its working directory), with a check of what it
prints that could fail: a number read back against the run it came from, the paper's table or a recording."""

from __future__ import annotations

import ast
import math
import re
import socket
import subprocess
import sys
import urllib.request
from pathlib import Path

import pytest

from tests.conftest import LineReader, kill_group, wait_for

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCRIPTS = sorted(EXAMPLES.glob("[0-9][0-9]_*.py"))  # a new NN_*.py is picked up here
MAX_LINES = {"05_minimal_viser_arm.py": 75}  # what a viser user reads first stays short
DEFAULT_MAX_LINES = 110
PHYSICS_RATE = 1080  # [Hz] the ideal preset's control rate too: one error row a physics step
TIMEOUT = 300  # [s] per example run, on a busy machine (each takes a few seconds alone)


def run(spawn, cwd: Path, script: str, *args: str) -> str:
    rc, out, err = spawn.run([sys.executable, str(EXAMPLES / script), *args], TIMEOUT, cwd=cwd)
    assert rc == 0, f"{script} {' '.join(args)} exited {rc}:\n{out[-3000:]}\n{err[-3000:]}"
    return out


def number(pattern: str, text: str) -> float:
    """The number the regular expression's first group catches in `text` (fails the test if none)."""
    m = re.search(pattern, text)
    assert m, f"no match for {pattern!r} in:\n{text}"
    return float(m.group(1))


def test_the_examples_are_there():
    names = [p.name for p in SCRIPTS]
    for n in ("01_run_experiment.py", "02_table1_row.py", "03_push_and_record.py", "04_fork_a_recording.py",
              "05_minimal_viser_arm.py"):
        assert n in names
        assert f"python examples/{n}" in (EXAMPLES / "README.md").read_text()
    for n in ("06_three_arms_headless.py", "07_own_controller_5.py", "08_naive_law.py"):
        assert n in (EXAMPLES / "README.md").read_text()


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: p.name)
def test_docstring_and_length(path):
    text = path.read_text()
    limit = MAX_LINES.get(path.name, DEFAULT_MAX_LINES)
    assert len(text.splitlines()) < limit, f"{path.name}: {len(text.splitlines())} lines, keep it under {limit}"
    doc = ast.get_docstring(ast.parse(text))
    assert doc, f"{path.name} has no module docstring"
    title, *rest = doc.splitlines()
    assert title.strip() and title[0].isupper() and not title.endswith(".") and len(title) <= 60, title
    assert rest and rest[0] == "", f"{path.name}: a blank line after the title, then what it shows"
    assert f"python examples/{path.name}" in doc, f"{path.name}: its docstring shows the command that runs it"
    assert "argparse" in text and re.search(r'"--(duration|seconds)"', text), f"{path.name}: a short-run option"


def check_01(spawn, tmp_path):
    from opspace_lab import run_experiment
    from opspace_lab.studies.bench import PAPER_TABLE1, PAPER_TABLE2

    out = run(spawn, tmp_path, "01_run_experiment.py", "--task", "figure8_orient_slow", "--controller", "7",
              "--duration", "2")
    rms = number(r"RMS position error\s+([\d.]+) mm", out)
    rms_o = number(r"RMS orientation error\s+([\d.]+)", out)
    res = run_experiment("figure8_orient_slow", controller=7, duration=2.0)
    assert rms == pytest.approx(1e3 * res.rms_position, abs=1e-3)  # the printed mm are the run's metres
    assert rms_o == pytest.approx(res.rms_orientation, abs=1e-5)
    # the ideal plant does better than the paper's robot (Section 6: in simulation all do excellently)
    assert 0 < rms < 1e3 * PAPER_TABLE1["figure8_orient_slow"][7] and rms_o < PAPER_TABLE2["figure8_orient_slow"][7]
    assert f"saturated   0 of {2 * PHYSICS_RATE + 1} control steps" in out


def check_02(spawn, tmp_path):
    from opspace_lab.studies.bench import PAPER_TABLE1

    out = run(spawn, tmp_path, "02_table1_row.py", "--duration", "1.5")
    rows = re.findall(r"^\| (\d) \w+ \| ([\d.]+|inf) \| ([\d.]+) \|$", out, re.M)
    assert [int(c) for c, _, _ in rows] == list(range(1, 9)), out
    for c, measured, paper in rows:
        assert float(paper) == pytest.approx(1e3 * PAPER_TABLE1["figure8_slow"][int(c)])  # the paper's row
        assert 0 < float(measured) < float(paper), f"controller {c}: the ideal plant beats the robot"
    rho = re.search(r"Spearman rho .*: (n/a|[+-][\d.]+)", out)
    assert rho and (rho.group(1) == "n/a" or -1 <= float(rho.group(1)) <= 1), out


def check_03(spawn, tmp_path, duration: float = 2.0):
    from opspace_lab.record.reader import read_recording

    out = run(spawn, tmp_path, "03_push_and_record.py", "--duration", str(duration), "--push-at", "0.5")
    path = tmp_path / "elbow_push_c7.rrd"
    rec = read_recording(path, entities=("/errors/position", "/perturbation/force"))
    rows = len(rec.series["/errors/position"][0])
    assert rec.steps() == round(duration * PHYSICS_RATE) + 1 and rec.finalised  # every control step, closed
    grid = -(-rec.steps() // 18)  # rows at 60 Hz (blocks of 18 steps), and one more at an event or window bound
    assert grid <= rows <= grid + len(rec.events) + 2
    assert len(rec.series["/perturbation/force"][0]) == round(0.5 * PHYSICS_RATE) + 1  # the push and its end
    assert [round(t, 3) for t, _, text in rec.events if text.startswith("push")] == [0.5, 1.0]
    assert f"recorded    {rows} rows of /errors/position" in out
    assert f"open it with:  rerun {path.name}" in out.splitlines()[-1]
    elbow, hand = number(r"peak elbow displacement\s+([\d.]+) mm", out), number(r"peak hand deviation\s+([\d.]+)", out)
    assert elbow > 2 * hand > 0, "under controller 7 the elbow yields, the hand stays near its path (Extension 5)"


def check_04(spawn, tmp_path):
    check_03(spawn, tmp_path)
    out = run(spawn, tmp_path, "04_fork_a_recording.py", "elbow_push_c7.rrd", "--at", "0.5", "--controller", "5")
    assert "from elbow_push_c7.rrd@0.500000 to 2.00 s" in out  # a joints row (30 Hz) at 0.5 s
    recorded = number(r"recorded, controller 7\s+RMS ([\d.]+) mm", out)
    own = number(r"fork under controller 7\s+RMS ([\d.]+) mm", out)
    other = number(r"fork under controller 5\s+RMS ([\d.]+) mm", out)
    assert own == recorded, "a fork under its own controller (ideal) repeats the recording"
    assert number(r"within ([\d.]+) mm of the recording's", out) < 0.01
    assert math.isfinite(other) and abs(other - recorded) > 0.1, "another controller does otherwise"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def answers(url: str) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=2) as r:
            return r.status == 200 and b"<html" in r.read(4096).lower()
    except OSError:
        return False


def check_05(spawn, tmp_path, seconds: float = 4.0):
    port = free_port()
    proc = spawn([sys.executable, str(EXAMPLES / "05_minimal_viser_arm.py"), "--port", str(port), "--seconds",
                  str(seconds)], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = LineReader(proc.stdout)
    try:
        line = lines.wait_for("viser: http://", timeout=TIMEOUT)
        assert line, lines.text()
        url = line.split("viser: ")[1].strip()
        served = {}

        def up() -> bool:
            served["http"] = answers(url)  # only a running process answers
            return served["http"] or proc.poll() is not None

        assert wait_for(up, timeout=TIMEOUT) and served["http"], f"no HTTP answer at {url}:\n{lines.text()}"
        assert proc.wait(TIMEOUT) == 0, lines.text()
    except BaseException:
        kill_group(proc, grace=2.0)
        raise
    assert wait_for(lambda: "RMS hand error" in lines.text(), timeout=10), lines.text()
    out = lines.text()
    assert f"{seconds:.2f} s of sim time" in out  # seconds x 30 frames x 36 physics steps of 1/1080 s
    rms = number(r"RMS hand error ([\d.]+) mm", out)
    assert 0 < rms < 1.0, out  # controller 6, ideal: 0.06 mm on figure8_slow (README); the paper's robot 21.8 mm


def check_06(spawn, tmp_path):
    """Three arms on one clock: a leaderboard sorted by the RMS of one whole figure-8 cycle, each the RMS that
    run_experiment gives the same controller over that cycle (within 5 %, the live leaderboard's own test bound),
    and the elbow pushed under every arm."""
    out = run(spawn, tmp_path, "06_three_arms_headless.py", "--seconds", "4.5", "--push-at", "-1")
    assert "4.50 s of sim time on one clock" in out
    rows = re.findall(r"^\s+(\d)\s+(\d)\s+(\d) \w+\s+([\d.]+) mm", out, flags=re.M)
    assert len(rows) == 3, out
    rms = [float(r[3]) for r in rows]
    assert rms == sorted(rms) and [r[0] for r in rows] == ["1", "2", "3"]
    import opspace_lab as osl

    task = osl.get_task("figure8_fast")
    for _, _, c, shown in rows:  # the cycle from t = 2 s to 4 s of the task, as run_experiment's window [2, 4]
        ref = osl.run_experiment("figure8_fast", controller=int(c), duration=task.window[1]).rms_position
        assert float(shown) == pytest.approx(1000 * ref, rel=0.05), (c, shown, ref)
    pushed = run(spawn, tmp_path, "06_three_arms_headless.py", "--seconds", "4.5")
    elbows = [float(x) for x in re.findall(r"([\d.]+) mm\s*$", pushed, flags=re.M)]
    assert len(elbows) == 3 and min(elbows) > 5.0, pushed  # a 10 N push moves every elbow by millimetres


def check_07(spawn, tmp_path):
    """Controller 5 in plain numpy against the own-controller contract: on all of figure8_slow its hand within
    1e-9 m of the built-in controller 5's, the two RMS errors equal to the printed digits and to run_experiment's."""
    import opspace_lab as osl

    out = run(spawn, tmp_path, "07_own_controller_5.py")
    assert "figure8_slow, preset ideal, 12.00 s of sim time" in out
    assert number(r"apart by at most (\S+) m", out) < 1e-9
    mine, built_in = number(r"this file's law\s+RMS ([\d.]+) mm", out), number(r"controller 5 RMS ([\d.]+) mm", out)
    assert mine == built_in == pytest.approx(1e3 * osl.run_experiment("figure8_slow", controller=5).rms_position,
                                             abs=1e-6)


def check_08(spawn, tmp_path):
    """The naive J^T PD law's report card: it holds the arm (g), misses the figure 8 by more than Table 1's best
    robot value (no M, no C) and its elbow never comes back from the push (no null space)."""
    out = run(spawn, tmp_path, "08_naive_law.py", "--duration", "2")
    assert re.search(r"^  PASS  holds the arm at rest against gravity", out, re.M), out
    rms = number(r"  FAIL  tracks figure8_slow in ideal \(RMS\): ([\d.]+) mm", out)
    assert rms > 8.0 and "the elbow does not come back" in out and "4 of 6 passed" in out
    short = number(r"figure8_slow under law:NaiveJacobianTranspose\s+RMS\s+([\d.]+) mm", out)
    assert 0 < short < rms  # 2 s of the ramp-up against the card's whole figure 8


SMOKE = {"01_run_experiment.py": check_01, "02_table1_row.py": check_02, "03_push_and_record.py": check_03,
         "04_fork_a_recording.py": check_04, "05_minimal_viser_arm.py": check_05,
         "06_three_arms_headless.py": check_06, "07_own_controller_5.py": check_07, "08_naive_law.py": check_08}


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: p.name)
def test_runs_short(path, spawn, tmp_path):
    check = SMOKE.get(path.name)
    if check is None:
        pytest.fail(f"{path.name}: no short run in tests/test_examples.py's SMOKE; add its arguments and a check "
                    "of what it prints")
    check(spawn, tmp_path)
