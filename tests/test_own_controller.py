"""Your own controller (issue 27): the contract's state `s`, a law from a file run by the one Runner step, its
errors named by step and value, check-law's report card on examples 07 and 08, `--law` in run, bench, the studies
and serve, and the live lab beside the paper's controllers (a law arm moves and records; no browser names a file)."""

import hashlib
import json
import os
import re
import sys
from pathlib import Path

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.control.external import LawError, LawSpec, parse_law
from opspace_lab.control.law_state import ExternalController
from opspace_lab.live import commands
from opspace_lab.live.lab import REBUILD_INTERVAL, TAU_JUMP_LIMIT, Lab
from opspace_lab.studies import law_card
from tests.conftest import wait_for
from tests.support import Client, Clock, free_port

ROOT = Path(__file__).resolve().parents[1]
EX07 = ROOT / "examples" / "07_own_controller_5.py"
EX08 = ROOT / "examples" / "08_naive_law.py"
LAW5 = f"{EX07}:SimplifiedAcceleration"
NAIVE = f"{EX08}:NaiveJacobianTranspose"
BIN = Path(sys.executable).parent


def law_file(tmp_path, source: str, name: str = "mine.py") -> Path:
    path = tmp_path / name
    path.write_text("import numpy as np\n\n" + source)
    return path


def cli(spawn, *args, timeout: float = 600) -> tuple[int, str, str]:
    return spawn.run([str(BIN / "opspace-lab"), *args], timeout)


@pytest.fixture
def deadline():
    """Set the guests' deadline [s] for one test (those started after), restored after it."""
    from opspace_lab.control import guest

    before, env = guest.LIMITS[0], os.environ.get(guest.ENV)
    yield lambda seconds: guest.set_limits(deadline=seconds)
    guest.LIMITS[0] = before
    if env is None:
        os.environ.pop(guest.ENV, None)
    else:
        os.environ[guest.ENV] = env


# -- the contract ----------------------------------------------------------------------------------------------
def test_the_state_a_law_sees_is_its_models_at_the_sensed_state(tmp_path, robot, rng, deadline):
    """s holds ControllerModel.terms at the sensed (q, qd): M, h, J, J-dot q-dot, the hand's pose, xd = J[:3] qd,
    omega = J[3:] qd, g(q), eq. (9)'s gradient K_w (q - q_rest), the target's parts and eq. (72)'s e_o, the gains;
    copies. The law runs in its guest process: what it was given is what it saved there."""
    seen = tmp_path / "seen.npz"
    path = law_file(tmp_path, "class Spy:\n    def command(self, s):\n"
                              f"        np.savez({str(seen)!r}, **{{k: np.asarray(v) for k, v in vars(s).items()"
                              " if k != 'gains'}, **{'gains_' + k: np.asarray(v) for k, v in vars(s.gains).items()})\n"
                              "        s.q[:] = 0.0\n        return s.g\n")
    model, gains = osl.controller_model(robot), osl.paper_gains(5)
    deadline(5.0)  # np.savez writes a file: slower than a control step's deadline
    ctrl = ExternalController(parse_law(f"{path}:Spy"), model, gains, clock=lambda: 1.25)
    q, qd = robot.q_default + rng.normal(0, 0.2, 7), rng.normal(0, 1, 7)
    quat_d = np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])
    x_d = np.concatenate([[0.3, 0.1, 0.2], [0.1, 0.0, -0.1], [1.0, 2.0, 3.0], quat_d, [0.0, 0.1, 0.0],
                          [0.2, 0.0, 0.0]])
    tau = ctrl.command(q, qd, x_d, 6, 1 / 1080)
    s = np.load(seen)
    ref = model.terms(q, qd)
    for name, want in (("M", ref.M), ("h", ref.h), ("J", ref.J), ("Jdot_qd", ref.dJdq), ("x", ref.p),
                       ("quat", ref.quat), ("xd", ref.J[:3] @ qd), ("omega", ref.J[3:] @ qd),
                       ("g", model.gravity(q)), ("null_cost_grad", gains.Kw * (q - gains.q_rest)),
                       ("x_d", x_d[:3]), ("xd_d", x_d[3:6]), ("xdd_d", x_d[6:9]), ("quat_d", quat_d),
                       ("omega_d", x_d[13:16]), ("omegadot_d", x_d[16:19]),
                       ("e_o", osl.orientation_error(quat_d, ref.quat))):
        np.testing.assert_allclose(s[name], want, atol=1e-12, err_msg=name)
    assert (float(s["t"]), float(s["dt"]), int(s["m"]), int(s["n"])) == (1.25, 1 / 1080, 6, 7)
    assert np.array_equal(tau, s["g"])
    for name in ("Kp", "Kd", "Ko", "Ka", "alpha", "Kqp", "Kqd", "Kw", "q_rest", "KN"):
        np.testing.assert_array_equal(s[f"gains_{name}"], getattr(gains, name), err_msg=name)
    assert q.any() and ctrl.state(q, qd, x_d, 3, 1 / 1080).quat_d is None  # the law zeroed its own copy of q
    ctrl.close()


def test_example_07_reproduces_the_built_in_controller_5():
    """Controller 5 in plain numpy against the contract: the hand within 1e-9 m of the built-in's on
    figure8_slow (all of it), and on the orientation task (m = 6) for 2 s."""
    law = parse_law(LAW5)
    for task, duration in (("figure8_slow", None), ("figure8_orient_slow", 2.0)):
        mine, built_in = (osl.run_experiment(task, controller=c, duration=duration) for c in (law, 5))
        assert not mine.diverged and mine.controller == "law:SimplifiedAcceleration", mine.message
        assert np.abs(mine.p - built_in.p).max() < 1e-9, task
        assert np.abs(mine.quat - built_in.quat).max() < 1e-9, task
        assert mine.rms_position == pytest.approx(built_in.rms_position, rel=1e-9)


# -- errors ----------------------------------------------------------------------------------------------------
def test_a_law_that_raises_stops_its_run_naming_the_step_and_its_line(tmp_path):
    path = law_file(tmp_path, "class Bad:\n    def __init__(self):\n        self.k = 0\n\n"
                              "    def command(self, s):\n        self.k += 1\n"
                              "        return s.g if self.k < 4 else s.g + undefined_name\n")
    res = osl.run_experiment("figure8_slow", controller=parse_law(f"{path}:Bad"), duration=0.5)
    assert res.diverged and len(res.t) == 4  # stopped in the step it raised
    assert "Bad.command raised NameError: name 'undefined_name' is not defined (mine.py, line 9:" in res.message
    assert "at control step 3 (t = 0.0028 s)" in res.message and "Traceback" not in res.message


def test_a_nan_or_a_wrong_shape_is_named_with_its_value(tmp_path):
    path = law_file(tmp_path, "class Nan:\n    def command(self, s):\n        tau = s.g.copy()\n"
                              "        tau[4] = np.nan if s.t > 0.005 else tau[4]\n        return tau\n\n\n"
                              "class Six:\n    def command(self, s):\n        return s.g[:6]\n\n\n"
                              "class Words:\n    def command(self, s):\n        return 'torque'\n")
    res = osl.run_experiment("hold", controller=parse_law(f"{path}:Nan"), duration=0.1)
    assert res.diverged and "Nan.command returned tau[4] = nan at control step 6 (t = 0.0056 s)" in res.message
    res = osl.run_experiment("hold", controller=parse_law(f"{path}:Six"), duration=0.1)
    assert "returned shape (6,) at control step 0" in res.message and "shape (7,)" in res.message
    res = osl.run_experiment("hold", controller=parse_law(f"{path}:Words"), duration=0.1)
    assert "Words.command returned str 'torque' at control step 0" in res.message


@pytest.mark.parametrize("source, spec, match", [
    ("", "missing.py:X", "no such file"),
    ("", "mine.txt:X", "is not a Python file"),
    ("def f(:\n", "mine.py:X", r"mine.py, line 3: SyntaxError"),
    ("raise RuntimeError('no')\n", "mine.py:X", r"importing it raised RuntimeError: no \(mine.py, line 3"),
    ("class A:\n    pass\n", "mine.py:B", r"no class 'B'; classes in it: A"),
    ("class A:\n    pass\n", "mine.py:A", r"no method command\(self, s\)"),
    ("class A:\n    gains_from = 9\n    def command(self, s):\n        return s.g\n", "mine.py:A", "gains_from = 9"),
    ("class A:\n    null_space = 'yes'\n    def command(self, s):\n        return s.g\n", "mine.py:A", "null_space"),
    ("class A:\n    pass\n", "mine.py:A:B", "is not a Python file"),
])
def test_a_bad_file_or_class_is_refused_before_anything_runs(tmp_path, source, spec, match):
    law_file(tmp_path, source)
    with pytest.raises(LawError, match=match):
        parse_law(str(tmp_path / spec))


def test_a_law_that_needs_arguments_is_refused_when_built(tmp_path, robot):
    path = law_file(tmp_path, "class A:\n    def __init__(self, k):\n        self.k = k\n\n"
                              "    def command(self, s):\n        return s.g\n")
    with pytest.raises(LawError, match=r"A\(\) raised TypeError.*built without arguments"):
        osl.run_experiment("hold", controller=parse_law(f"{path}:A"), duration=0.1)


# -- check-law -------------------------------------------------------------------------------------------------
def card_lines(out: str) -> dict[str, tuple[str, str]]:
    """check name -> (PASS / FAIL / ----, its number's text)."""
    return {m.group(2): (m.group(1), m.group(3)) for m in re.finditer(r"^  (PASS|FAIL|----)  ([^:]+): (.*)$", out,
                                                                        flags=re.M)}


def test_check_law_passes_example_07_with_the_numbers_of_controller_5(spawn):
    rc, out, err = cli(spawn, "check-law", LAW5)
    assert rc == 0, out + err
    lines = card_lines(out)
    graded = {k: v for k, v in lines.items() if v[0] != "----"}
    assert len(graded) == 7 and all(v[0] == "PASS" for v in graded.values()), out
    assert lines["answers within its deadline (250 ms a control step)"][0] == "PASS"  # its guest (control.guest)
    rms = osl.run_experiment("figure8_slow", controller=5).rms_position
    assert f"{1e3 * rms:.2f} mm" in lines["tracks figure8_slow in ideal (RMS)"][1]
    null = lines["null space (projected), eq. (48)-type interference"][1]
    force, accel = (float(x) for x in re.search(r"task force ratio (\S+), task acceleration ratio (\S+) ", null).groups())
    assert force < 1e-6 < 0.01 < accel  # no task force (eq. (46)); eq. (48)'s interference is there
    assert "its first torque 0 N m" in lines["bumpless start from the lab's state"][1]
    assert lines["runs in real time at 1080 Hz"][0] == "----"  # wall time: shown, never graded


def test_check_law_shows_what_the_naive_law_lacks(spawn, tmp_path):
    rc, out, err = cli(spawn, "check-law", NAIVE, "--json", str(tmp_path / "card.json"))
    assert rc == 1, out + err  # a graded check failed
    lines = card_lines(out)
    assert lines["holds the arm at rest against gravity"][0] == "PASS"  # it has g(q)
    state, text = lines["tracks figure8_slow in ideal (RMS)"]
    assert state == "FAIL" and float(re.match(r"([\d.]+) mm", text).group(1)) > 8.0  # no M, no C
    assert lines["survives the elbow push"][0] == "FAIL" and "does not come back" in lines["survives the elbow push"][1]
    assert lines["null space (not claimed), eq. (48)-type interference"][0] == "----"
    assert "the torque does not change" in lines["null space (not claimed), eq. (48)-type interference"][1]
    assert "4 of 6 passed" in out and json.loads((tmp_path / "card.json").read_text())["checks"][2]["passed"] is False


def test_check_law_on_a_raising_law_names_the_step_never_a_traceback(tmp_path, spawn):
    path = law_file(tmp_path, "class Oops:\n    def command(self, s):\n        return s.g + nope\n")
    rc, out, err = cli(spawn, "check-law", f"{path}:Oops")
    assert rc == 1 and "Traceback" not in out + err, out + err
    lines = card_lines(out)
    assert all(v[0] != "PASS" for v in lines.values() if v[0] != "----"), out
    assert "Oops.command raised NameError: name 'nope' is not defined (mine.py, line 5" in \
        lines["finite torques of the right shape"][1]
    assert "at control step 0" in lines["holds the arm at rest against gravity"][1]
    rc, out, err = cli(spawn, "check-law", f"{tmp_path}/mine.py:Nope")
    assert rc == 2 and err.strip() == "opspace-lab: error: mine.py has no class 'Nope'; classes in it: Oops"


CONTROLLER_7 = """class Decoupled:
    '''Controller 7, eqs. (58)-(60), in numpy: a dynamically consistent null space.'''

    null_space = "consistent"

    def command(self, s):
        g, J, Mi = s.gains, s.J[:3], np.linalg.inv(s.M)
        Mbar = np.linalg.inv(J @ Mi @ J.T)
        Jbar = Mi @ J.T @ Mbar
        F = Mbar @ (s.xdd_d + g.Kd * (s.xd_d - s.xd) + g.Kp * (s.x_d - s.x) - s.Jdot_qd[:3])
        tau_null = -g.Kqd * s.qd - g.alpha * s.null_cost_grad
        return s.h + J.T @ F + (np.eye(7) - J.T @ Jbar.T) @ tau_null


class FiveCallsItConsistent:
    null_space = "consistent"

    def command(self, s):
        J = s.J[:3]
        Jp = J.T @ np.linalg.inv(J @ J.T)
        return s.h + (np.eye(7) - Jp @ J) @ (-s.gains.alpha * s.null_cost_grad)
"""


def test_a_null_space_claim_is_measured_against_eq_48(tmp_path):
    """'consistent' holds for controller 7's null space (J M^-1 dtau = 0) and not for controller 5's (I - J^+ J)
    projection, whose task acceleration is eq. (48)'s interference."""
    path = law_file(tmp_path, CONTROLLER_7)
    good = law_card.null_space(parse_law(f"{path}:Decoupled"))
    bad = law_card.null_space(parse_law(f"{path}:FiveCallsItConsistent"))
    assert good.passed is True and bad.passed is False, (good, bad)
    ratio = lambda c: float(re.search(r"task acceleration ratio (\S+) ", c.value).group(1))  # noqa: E731
    assert ratio(good) < 1e-9 and ratio(bad) > 0.01


def test_bumpless_start_fails_a_law_that_does_not_start_its_state_from_the_arm(tmp_path):
    """A law that low-passes its torque from zero bumps at a restart; the same law started by reset(s) at the
    arm's state does not."""
    path = law_file(tmp_path, """class Lagged:
    def __init__(self):
        self.tau = np.zeros(7)

    def command(self, s):
        J = s.J[:3]
        Jp = J.T @ np.linalg.inv(J @ J.T)
        now = s.M @ Jp @ (s.xdd_d + 7.0 * (s.xd_d - s.xd) + 50.0 * (s.x_d - s.x) - s.Jdot_qd[:3]) + s.h
        self.tau = self.tau + 0.5 * (now - self.tau)
        return self.tau


class Started(Lagged):
    def reset(self, s):
        J = s.J[:3]
        Jp = J.T @ np.linalg.inv(J @ J.T)
        self.tau = s.M @ Jp @ (s.xdd_d + 7.0 * (s.xd_d - s.xd) + 50.0 * (s.x_d - s.x) - s.Jdot_qd[:3]) + s.h
""")
    bumped, started = (law_card.bumpless(parse_law(f"{path}:{n}")) for n in ("Lagged", "Started"))
    assert bumped.passed is False and started.passed is True, (bumped, started)
    jump = lambda c: float(re.search(r"first torque (\S+) N m", c.value).group(1))  # noqa: E731
    assert jump(bumped) > 5 * TAU_JUMP_LIMIT and jump(started) < TAU_JUMP_LIMIT


# -- --law in the commands -------------------------------------------------------------------------------------
def test_run_law_names_it_in_its_result_and_recording(tmp_path, spawn):
    rc, out, err = cli(spawn, "run", "--law", LAW5, "--task", "step", "--json", "--record", str(tmp_path))
    assert rc == 0, err
    res = json.loads(out)
    law = res["settings"]["law"]
    assert res["controller"] == "law:SimplifiedAcceleration" and law["class"] == "SimplifiedAcceleration"
    assert law["file"] == str(EX07) and law["sha256"] == hashlib.sha256(EX07.read_bytes()).hexdigest()
    assert res["rms_position_m"] == pytest.approx(osl.run_experiment("step", controller=5).rms_position, rel=1e-9)
    from opspace_lab.record.reader import read_recording

    (path,) = tmp_path.glob("*_step_law-SimplifiedAcceleration_ideal.rrd")
    rec = read_recording(path)
    assert rec.settings["controller"] == "law:SimplifiedAcceleration" and rec.settings["law"] == law
    assert rec.summary["law"] == "law:SimplifiedAcceleration" and rec.finalised
    rc, out, err = cli(spawn, "run", "--law", LAW5, "--controller", "6")
    assert rc == 2 and "in place of --controller" in err


def test_bench_gives_a_law_a_column_beside_the_controllers(spawn):
    rc, out, err = cli(spawn, "bench", "--tasks", "figure8_slow", "--controllers", "5", "6", "--law", LAW5,
                       "--seeds", "0", "--workers", "1")
    assert rc == 0, err
    head, _, row = out.splitlines()[2:5]
    assert head == "| task | (5) simplified_accel | (6) gauss | (law) SimplifiedAcceleration | rho |"
    cells = [c.strip() for c in row.split("|")[2:5]]
    assert cells[2].split()[0].strip("*") == cells[0].split()[0].strip("*") and cells[2].endswith("(-)")  # = 5's


def test_push_sweep_and_effects_take_a_law():
    from opspace_lab.studies.effects import effects, effects_table
    from opspace_lab.studies.push import push_table, push_test
    from opspace_lab.studies.sweep import sweep

    law = parse_law(LAW5)
    rows = push_test([5, law], workers=1, progress=False)
    assert rows[1]["controller"] == "law:SimplifiedAcceleration"
    assert rows[1]["peak_elbow_m"] == pytest.approx(rows[0]["peak_elbow_m"], rel=1e-9)
    assert "| (law) SimplifiedAcceleration |" in push_table(rows)
    swept = sweep("Kp", [25.0], [law], workers=1, progress=False)
    assert swept[0]["controller"] == "law:SimplifiedAcceleration" and not swept[0]["diverged"]
    five = sweep("Kp", [25.0], [5], workers=1, progress=False)
    assert swept[0]["rms_position_m"] == pytest.approx(five[0]["rms_position_m"], rel=1e-9)  # its gains are 5's
    result = effects({"model_error": (0.1,)}, [law], preset="ideal", workers=1, progress=False)
    assert "(law) SimplifiedAcceleration" in effects_table(result)


# -- the live lab ----------------------------------------------------------------------------------------------
def test_serve_runs_a_law_arm_beside_controller_5_and_records_it(tmp_path):
    """serve --controllers 5 --law: a second arm labelled with the class name; over viser's websocket the scripted
    push lands on both; the law arm's segment records the same motion as controller 5's (07 is controller 5)."""
    from opspace_lab.record.reader import read_recording
    from opspace_lab.record.writer import SERIES_RATE
    from opspace_lab.server import serve, shutdown

    app, lab, server = serve("127.0.0.1", free_port(), recordings=tmp_path, block=False,
                             controllers=["5", parse_law(LAW5)])
    try:
        assert [a.status.label for a in lab.snapshot().arms] == ["5 simplified accel", "SimplifiedAcceleration"]
        assert app.controller.options[-1] == "law:SimplifiedAcceleration"
        c = Client(server.get_port())
        assert wait_for(lambda: len(server.get_clients()) == 1)
        assert wait_for(lambda: lab.snapshot().t > 1.0)
        c.gui(app.push, True)
        assert wait_for(lambda: all(any(t.startswith("push start") for _, t in a.events) for a in lab.arms))
        t_push = next(t for t, x in lab.arms[1].events if x.startswith("push start"))
        assert wait_for(lambda: lab.snapshot().t > t_push + 1.0)
        moved = lab.snapshot().arms[1]
        assert np.linalg.norm(moved.hand - moved.target) < 0.01  # on the moving figure 8
        c.close()
    finally:
        shutdown(app, lab, server)
    index = json.loads((lab.session.dir / "index.json").read_text())["segments"]
    assert [(g["file"], g["controller"]) for g in index] == [
        ("001_a1_figure8_slow_c5.rrd", 5), ("002_a2_figure8_slow_law-SimplifiedAcceleration.rrd",
                                            "law:SimplifiedAcceleration")]
    five, mine = (read_recording(lab.session.dir / g["file"], entities=("/joints/q",)) for g in index)
    assert mine.settings["law"]["class"] == "SimplifiedAcceleration" and mine.finalised
    n = min(len(five.series["/joints/q"][0]), len(mine.series["/joints/q"][0]))
    q5, q = five.series["/joints/q"][1][:n], mine.series["/joints/q"][1][:n]
    assert n > 1.5 * SERIES_RATE  # more than 1.5 s of the joints' rows (the run is over 2 s long)
    assert np.ptp(q, axis=0).max() > 0.05 and np.abs(q5 - q).max() < 1e-9
    assert [t for t, _, x in mine.events if x.startswith("push start")] == \
        [t for t, _, x in five.events if x.startswith("push start")]


def test_no_browser_value_names_a_file(tmp_path):
    """The Controller menu takes the eight and the loaded laws' tags only: a path, or a tag of a law not loaded,
    is refused and no file is opened; a loaded law's tag switches the selected arm to it."""
    from opspace_lab.server import serve, shutdown

    marker = tmp_path / "opened"
    evil = law_file(tmp_path, f"open({str(marker)!r}, 'w').close()\n\nclass Evil:\n    def command(self, s):\n"
                              "        return s.g\n", "evil.py")
    app, lab, server = serve("127.0.0.1", free_port(), recordings=None, block=False,
                             controllers=["5", parse_law(LAW5)])
    try:
        c = Client(server.get_port())
        assert wait_for(lambda: len(server.get_clients()) == 1)
        for value in (f"{evil}:Evil", f"law:{evil}:Evil", "law:Evil", str(evil)):
            c.gui(app.controller, value)
            assert wait_for(lambda: "not one of its 9 options" in app.notice.content), value
            app.notice.content = ""
        lab.post(commands.SetController(f"law:{evil}:Evil", arm=0))  # past the gate, the lab refuses it too
        assert wait_for(lambda: any("is not a law this lab loaded" in m for m in lab.messages))
        c.gui(app.controller, "law:SimplifiedAcceleration")
        assert wait_for(lambda: lab.snapshot().arms[0].status.controller == "law:SimplifiedAcceleration")
        c.close()
    finally:
        shutdown(app, lab, server)
    assert not marker.exists()


def test_a_law_arm_that_fails_again_runs_controller_5_and_the_others_go_on(tmp_path):
    path = law_file(tmp_path, "class Broken:\n    def command(self, s):\n"
                              "        return s.g if s.t < 0.5 else s.g + np.nan\n")
    clock = Clock()
    lab = Lab(osl.load_robot(), ["6", parse_law(f"{path}:Broken")], recordings=None, clock=clock)
    for _ in range(60):  # 3 s of sim time
        clock.t += REBUILD_INTERVAL
        lab.tick(54)
    assert lab.arms[1].settings.controller == 5 and lab.arms[0].settings.controller == 6
    assert lab.arms[0].runs == 1  # the other arm was never reset
    assert any("Broken failed again" in m and "runs controller 5" in m for m in lab.messages), list(lab.messages)


def test_serve_law_from_the_command_line(spawn, tmp_path):
    from tests.conftest import LineReader, kill_group
    import subprocess

    proc = spawn([str(BIN / "opspace-lab"), "serve", "--port", str(free_port()), "--no-record", "--controllers",
                  "5", "--law", LAW5], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = LineReader(proc.stdout)
    assert out.wait_for("serving at", timeout=300), out.text()
    kill_group(proc)
    rc, _, err = cli(spawn, "serve", "--controllers", "all", "--law", LAW5)
    assert rc == 2 and "at most seven beside --law" in err
    assert LawSpec(str(EX07), "SimplifiedAcceleration") == parse_law(LAW5)
