"""A student's law runs as a guest (issue 36): in a process of its own, stepped through a shared block with a
deadline per control step. Whatever it does after a good start (sleeps, loops, exits, raises KeyboardInterrupt,
quits the interpreter, crashes, allocates without end, returns NaN, computes too long), a batch run stops naming the
law, the step and the cause; the live lab replaces it by controller 5 on its arm and the other arm goes on; a load
that hangs, exits or raises a BaseException is one line and exit 2; check-law fails it (exit 1) without waiting on
it; `run` exits 1; SIGTERM stops a server whose guest hangs, and leaves no guest behind."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.control import guest
from opspace_lab.control.external import LawError, parse_law
from opspace_lab.live import commands
from opspace_lab.live.lab import Lab
from tests.conftest import LineReader, wait_for
from tests.support import free_port

DATA = Path(__file__).resolve().parent / "data"
BAD = Path(guest.__file__).resolve().parents[1] / "perf" / "misbehaving_laws.py"
BIN = Path(sys.executable).parent


def law(name: str):
    return parse_law(f"{BAD}:{name}")


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS")) / 1024.0


@pytest.fixture
def limits():
    """Set the guests' limits for one test (those started after it), restored after."""
    before, env = guest.LIMITS[0], os.environ.get(guest.ENV)
    yield guest.set_limits
    guest.LIMITS[0] = before
    if env is None:
        os.environ.pop(guest.ENV, None)
    else:
        os.environ[guest.ENV] = env


@pytest.mark.parametrize("name, says", [
    ("Blocks", "it slept or waited"),
    ("Loops", "did not answer within 250 ms of its own CPU time"),
    ("Exits", "Exits.command raised SystemExit: 3 (misbehaving_laws.py, line 46: sys.exit(3))"),
    ("Interrupts", "Interrupts.command raised KeyboardInterrupt (misbehaving_laws.py, line 53"),
    ("Quits", "Quits exited with status 7"),
    ("Crashes", "Crashes was stopped by SIGSEGV: a crash in native code"),
    ("Allocates", "Allocates.command raised MemoryError"),
    ("Nan", "Nan.command returned tau[0] = nan"),
])
def test_a_batch_run_stops_where_its_law_misbehaves_naming_the_step_and_the_cause(name, says):
    """After a good start (t <= 0.05 s), the run stops in the step the law failed, the message naming the law,
    the step and what happened; the lab's own process does not grow with the law's allocations."""
    before = rss_mb()
    res = osl.run_experiment("hold", controller=law(name), duration=0.5)
    assert res.diverged and says in res.message, res.message
    assert "at control step" in res.message and "Traceback" not in res.message
    assert 0.05 < res.t[-1] < 0.5  # it ran well first
    assert rss_mb() - before < 150.0  # 300 MB a call were the guest's, not the lab's


def test_the_guest_is_gone_after_its_failure_and_its_block_and_folder_with_it():
    ctrl_guests = []
    g = guest.Guest(law("Quits"), 7)
    g.ready()
    ctrl_guests.append((g.proc, g.block_path, g.workdir))
    g.close()
    proc, block, folder = ctrl_guests[0]
    assert proc.poll() is not None and not Path(block).exists() and not Path(folder).exists()


@pytest.mark.parametrize("how, says", [
    ("loop", "did not load within 3 s (bad_imports.py:Law: a loop or a wait at import?)"),
    ("exit", "importing it raised SystemExit: 3"),
    ("interrupt", "importing it raised KeyboardInterrupt"),
    ("base", "importing it raised Odd: not an Exception"),
    ("quit", "exited with status 9 while loading"),
])
def test_a_law_that_hangs_exits_or_raises_at_import_is_refused_in_bounded_time(how, says, monkeypatch, limits):
    monkeypatch.setenv("BAD_IMPORT", how)
    limits(load_timeout=3.0)
    with pytest.raises(LawError) as err:
        parse_law(f"{DATA / 'bad_imports.py'}:Law")
    assert says in str(err.value) and "\n" not in str(err.value), err.value


def test_the_command_line_says_one_line_and_exits_2_for_a_load_that_hangs_or_exits(spawn):
    for how, says in (("loop", "did not load within 2 s"), ("exit", "importing it raised SystemExit: 3")):
        env = dict(os.environ, BAD_IMPORT=how, OPSPACE_LAB_LAW_LOAD_TIMEOUT="2")
        for command in (["check-law", f"{DATA / 'bad_imports.py'}:Law"],
                        ["run", "--task", "step", "--law", f"{DATA / 'bad_imports.py'}:Law"]):
            rc, out, err = spawn.run([str(BIN / "opspace-lab"), *command], 300, env=env)
            assert rc == 2 and says in err and len(err.strip().splitlines()) == 1, (command, rc, out, err)
            assert "Traceback" not in out + err


def test_check_law_fails_a_law_that_exits_and_run_exits_1(spawn):
    """check-law grades a law that raises SystemExit mid-run: FAIL on the checks it reaches, exit 1, no traceback;
    `run` exits 1 with the message on stderr."""
    rc, out, err = spawn.run([str(BIN / "opspace-lab"), "check-law", f"{BAD}:Exits"], 900)
    assert rc == 1 and "FAIL  holds the arm at rest against gravity" in out and "raised SystemExit: 3" in out
    assert "FAIL  answers within its deadline" in out and "Traceback" not in out + err
    rc, out, err = spawn.run([str(BIN / "opspace-lab"), "run", "--task", "step", "--law", f"{BAD}:Loops"], 600)
    assert rc == 1 and "run diverged" in err and "did not answer within 250 ms" in err, (out, err)


def test_check_law_grades_the_deadline_of_a_good_law():
    from opspace_lab.studies.law_card import real_time

    deadline, shown = real_time(law("Good"), steps=300)
    assert deadline.passed is True and "its round trip median" in deadline.value and shown.passed is None


@pytest.mark.parametrize("name, says", [
    ("Loops", "of its own CPU time"),
    ("Blocks", "it slept or waited"),
    ("Exits", "raised SystemExit: 3"),
    ("Quits", "exited with status 7"),
    ("Sleeps", "the lab cannot keep real time beside it"),
    ("Slow", "the lab cannot keep real time beside it"),
])
def test_the_live_lab_replaces_a_misbehaving_law_by_5_and_the_other_arm_goes_on(name, says, monkeypatch):
    """In real time (the lab's own thread): the law's arm runs controller 5 after a notice naming the arm, the
    law, the step and what happened; the other arm's clock never stops for longer than a guest may be waited for
    (control.guest.MAX_WAIT), and it goes on at the lab's pace after; a reset gives the law a fresh guest."""
    monkeypatch.setenv("BAD_LAW_AFTER", "0.5")
    lab = Lab(osl.load_robot(), (5, law(name)), recordings=None)
    gaps, last = [], None
    lab.start()
    try:
        def replaced() -> bool:
            nonlocal last
            snap = lab.snapshot()
            now = time.monotonic()
            if last is None or snap.t != last[1]:
                if last is not None:
                    gaps.append(now - last[0])
                last = (now, snap.t)
            return lab.arms[1].settings.controller == 5
        assert wait_for(replaced, 300.0, poll=0.01)
        notice = [m for m in lab.messages if name in m][-1]
        assert notice.startswith(f"Arm 2: {name}") and says in notice and "Controller 5 runs the arm now" in notice
        t_replaced = lab.t
        assert wait_for(lambda: lab.t > t_replaced + 1.0, 300.0)
        assert max(gaps, default=0.0) < guest.MAX_WAIT + 1.0, gaps  # never waited on the guest past its bounds
        assert lab.arms[0].settings.controller == 5 and lab.arms[0].runs == 1  # the other arm: untouched
        lab.post(commands.Reset())
        assert wait_for(lambda: lab.arms[1].settings.controller == f"law:{name}" and lab.t > 0.1, 300.0)
    finally:
        lab.stop()


def test_a_law_kept_warm_is_switched_to_without_waiting_for_a_process():
    """The live lab keeps one loaded guest of each law ready: a switch to the law takes it (no start in the
    simulation thread), and a new spare is started beside."""
    spec = law("Good")
    lab = Lab(osl.load_robot(), (5, spec), recordings=None)
    lab.tick(10)
    key = (spec.path, spec.class_name, 7)
    assert wait_for(lambda: key in guest._SPARES and guest._SPARES[key].ready() is not None, 60.0)
    spare = guest._SPARES[key]
    lab.post(commands.SetController(spec.tag, arm=0))
    lab.tick(10)
    assert lab.arms[0].runner.ctrl.guest is spare and lab.arms[0].settings.controller == spec.tag
    assert wait_for(lambda: key in guest._SPARES and guest._SPARES[key] is not spare, 60.0)
    lab.stop()


def test_sigterm_stops_a_server_whose_guest_hangs_and_no_guest_is_left(spawn, tmp_path):
    """A law that loops from t = 0.5 s: SIGTERM to the server ends it in order (recordings closed), and every
    guest of its law file is gone after it."""
    law_file = tmp_path / "hangs.py"
    law_file.write_text(BAD.read_text())
    port = free_port()
    env = dict(os.environ, BAD_LAW_AFTER="0.5")
    proc = spawn([str(BIN / "opspace-lab"), "serve", "--port", str(port), "--recordings", str(tmp_path / "rec"),
                  "--controllers", "5", "--law", f"{law_file}:Loops"], stdout=subprocess.PIPE,
                 stderr=subprocess.STDOUT, text=True, env=env)
    out = LineReader(proc.stdout)
    assert out.wait_for("opspace-lab serving at", timeout=300), out.text()

    def guests() -> list[int]:
        found = []
        for entry in Path("/proc").iterdir():
            try:
                if entry.name.isdigit() and str(law_file).encode() in (entry / "cmdline").read_bytes():
                    found.append(int(entry.name))
            except OSError:
                pass
        return found

    assert wait_for(lambda: len(guests()) >= 1, 60.0)
    time.sleep(1.0)  # the law loops now (sim time 0.5 s in), and is being replaced
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    took = time.monotonic() - t0
    assert proc.returncode == 0 and "recordings of this session" in out.text(), out.text()  # in order
    assert wait_for(lambda: not guests(), 10.0), guests()
    print(f"SIGTERM to exit with a looping guest: {took:.2f} s")
    assert np.isfinite(took)


def test_a_law_that_hangs_or_exits_at_its_first_call_is_refused_at_load(spawn):
    """The load ends with one call at the start state (control.law_state.first_call): `run` and `serve` with a law
    that loops or exits from t = 0 say so in one line and exit 2, before anything runs or serves."""
    env = dict(os.environ, BAD_LAW_AFTER="-1")
    for name, says in (("Loops", "did not answer within 250 ms of its own CPU time"), ("Exits", "raised SystemExit: 3")):
        for command in (["run", "--task", "step", "--law", f"{BAD}:{name}"],
                        ["serve", "--port", str(free_port()), "--law", f"{BAD}:{name}"]):
            rc, out, err = spawn.run([str(BIN / "opspace-lab"), *command], 300, env=env)
            assert rc == 2 and "its first call failed" in err and says in err, (command, rc, out, err)
            assert len(err.strip().splitlines()) == 1 and "serving at" not in out


def test_a_guest_killed_between_two_steps_is_a_failure_of_its_law_not_of_the_lab():
    """The guest dies while the lab is between two steps (killed from outside): the next step is a GuestFailure
    naming how it ended, never an OSError of a broken pipe."""
    from opspace_lab.control.law_state import ExternalController

    robot = osl.load_robot()
    model = osl.controller_model(robot)
    c = ExternalController(law("Good"), model, osl.paper_gains(5))
    q, qd = robot.q_default, np.zeros(7)
    x_d = np.concatenate([model.terms(q, qd).p, np.zeros(6), [1.0, 0.0, 0.0, 0.0], np.zeros(6)])
    c.command(q, qd, x_d, 3, 1 / 1080)
    os.killpg(c.guest.proc.pid, signal.SIGKILL)
    c.guest.proc.wait(timeout=10)
    with pytest.raises(guest.GuestFailure, match="was stopped by SIGKILL"):
        c.command(q, qd, x_d, 3, 1 / 1080)
