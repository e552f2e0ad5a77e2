"""The live lab's commands and controls: every command declares where it acts, every control names the command
it posts, floods coalesce, rebuilds are throttled, a failed rebuild leaves the run as it was, and one Lab serves
one arm or eight alike."""

import dataclasses
import inspect
import json

import pytest

import opspace_lab as osl
from opspace_lab.live import commands
from opspace_lab.live.commands import COMMANDS, REBUILD_INTERVAL, Command
from opspace_lab.server.controls import CONTROLS, Control
from opspace_lab.live.lab import Lab
from opspace_lab.live.session import Session
from tests.support import Clock


def _lab(tmp_path=None, controllers=(5,)):
    clock = Clock()
    return Lab(osl.load_robot(), controllers, recordings=tmp_path, clock=clock), clock


def test_every_command_is_registered_and_names_what_it_acts_on():
    """Each command is a frozen dataclass of one kind (the lab, every arm, or one arm by its index); an ArmCommand
    cannot be made without naming its arm."""
    defined = {c for _, c in inspect.getmembers(commands, inspect.isclass)
               if issubclass(c, Command) and c not in (Command, *commands.KINDS)}
    assert defined == set(COMMANDS)
    for c in COMMANDS:
        assert dataclasses.is_dataclass(c) and c.__dataclass_params__.frozen, c
        assert sum(issubclass(c, kind) for kind in commands.KINDS) == 1, c
        base = next(kind for kind in commands.KINDS if issubclass(c, kind))
        assert c.apply is not base.apply, c  # each says what it does
    with pytest.raises(TypeError, match="arm"):
        commands.SetGain("Kp", 40.0)  # noqa: the missing arm is the point
    assert commands.SetGain("Kp", 40.0, arm=1).coalesce_key() != commands.SetGain("Kp", 40.0, arm=2).coalesce_key()


def test_commands_for_several_arms_in_one_tick_land_on_the_arms_they_name():
    """Per-arm gains, controllers and settings for three arms posted in one tick, interleaved with the panel's
    selection of yet another arm (which routes nothing): each arm's settings read back as its commands said, an
    EVERY_ARM command reaches all, and a flood of one gain on one arm keeps another arm's value of it."""
    lab = Lab(osl.load_robot(), (2, 4, 5, 6), recordings=None, clock=Clock())
    lab.post(commands.SelectArm(3))
    lab.post(commands.SetGain("Kp", 40.0, arm=0))
    lab.post(commands.SetGain("Kp", 200.0, arm=1))
    lab.post(commands.SetGain("Kd", 28.28, arm=1))
    lab.post(commands.SelectArm(0))
    lab.post(commands.SetGain("alpha", 3.0, arm=commands.EVERY_ARM))
    for v in (10.0, 20.0, 30.0):
        lab.post(commands.SetGain("Kp", v, arm=2))
    lab.tick(1)
    over = [a.settings.gain_overrides for a in lab.arms]
    assert over == [{"Kp": 40.0, "alpha": 3.0}, {"Kp": 200.0, "Kd": 28.28, "alpha": 3.0},
                    {"alpha": 3.0, "Kp": 30.0}, {"alpha": 3.0}], over
    assert [float(a.runner.gains.Kp[0]) for a in lab.arms[:3]] == [40.0, 200.0, 30.0]
    assert lab.selected == 0
    lab.post(commands.SetSetting("low", arm=3))
    lab.post(commands.SetController(8, arm=1))
    lab.tick(1)
    assert [a.settings.controller for a in lab.arms] == [2, 8, 5, 6]
    assert [a.settings.setting for a in lab.arms] == ["high", "high", "high", "low"]
    lab.stop()


def test_a_control_row_without_a_command_cannot_be_built():
    with pytest.raises(TypeError):
        Control("x", "Run", "X", "slider")  # noqa: the missing argument is the point
    with pytest.raises(TypeError, match="command"):
        Control("x", "Run", "X", "slider", "not callable")
    with pytest.raises(ValueError, match="unknown kind"):
        Control("x", "Run", "X", "knob", commands.Reset)


def test_every_control_posts_a_command_for_its_values():
    for c in CONTROLS:
        values = c.options or ([c.lo, c.hi] if c.kind in ("slider", "number") else [True, False])
        for v in values[:3]:
            assert isinstance(c.command(v, 0), Command), (c.key, v)


def test_a_lab_takes_only_commands():
    lab, _ = _lab()
    with pytest.raises(TypeError, match="not a lab command"):
        lab.post(("controller", 3))


def test_a_flood_counts_as_its_last_value_and_rebuilds_are_throttled(tmp_path):
    lab, clock = _lab(tmp_path)
    for v in range(1, 201):
        lab.post(commands.SetGain("Kp", float(v), arm=0))
    lab.tick(1)
    assert lab.arm.runner.gains.Kp[0] == 200.0
    assert sum(text.startswith("gain Kp") for _, text in lab.arm.events) == 1
    clock.t += REBUILD_INTERVAL
    for k in range(10):
        lab.post(commands.SetKnob("payload", 0.1 * k))
        lab.post(commands.Reset())
    lab.tick(1)
    assert lab.arm.runs == 3 and lab.arm.settings.knobs == {"payload": pytest.approx(0.9)}  # a knob, a reset
    lab.post(commands.Reset())
    lab.tick(1)
    assert lab.arm.runs == 3  # within the interval: pending
    clock.t += REBUILD_INTERVAL
    lab.tick(1)
    assert lab.arm.runs == 4
    lab.stop()


def test_a_rebuild_that_fails_keeps_the_run_and_its_recording(tmp_path):
    lab, clock = _lab(tmp_path)
    lab.tick(200)
    path, runs, t = lab.arm.recording.path, lab.arm.runs, lab.t
    clock.t += REBUILD_INTERVAL
    lab.post(commands.SetKnob("payload", -1.0))
    lab.post(commands.SetPreset("no_such_preset"))
    lab.tick(10)
    assert any("payload" in m and "goes on as it was" in m for m in lab.messages), list(lab.messages)
    clock.t += REBUILD_INTERVAL
    lab.tick(10)
    assert any("no_such_preset" in m for m in lab.messages), list(lab.messages)
    assert lab.arm.runs == runs and lab.arm.recording.path == path and lab.t > t
    assert lab.arm.settings.knobs == {} and lab.arm.settings.preset == "ideal"
    clock.t += REBUILD_INTERVAL
    lab.post(commands.Reset())  # and the next rebuild works
    lab.tick(1)
    assert lab.arm.runs == runs + 1
    lab.stop()
    index = json.loads((lab.session.dir / "index.json").read_text())["segments"]
    assert [g["started_by"] for g in index] == ["start", "reset"] and not any(g["open"] for g in index)


def test_one_lab_for_one_arm_or_eight():
    """The same class, the same snapshot: eight arms in lockstep on one clock, one leaderboard row each."""
    for controllers in ((5,), tuple(range(1, 9))):
        lab, _ = _lab(None, controllers)
        lab.post(commands.SetTask("figure8_fast"))
        lab.tick(108)
        snap = lab.snapshot()
        assert len(snap.arms) == len(controllers) and {a.t for a in snap.arms} == {snap.t}
        assert [a.status.controller for a in snap.arms] == list(controllers)
        assert [a.status.task for a in snap.arms] == ["figure8_fast"] * len(controllers)
        assert sorted(r[1] for r in snap.status.leaderboard) == sorted(controllers)
        lab.stop()


def test_the_session_index_is_rewritten_whole_and_the_budget_is_shared(tmp_path):
    """Without a lab or a thread: the folder is made at the first segment, index.json is valid JSON after each
    write, and open files count against the budget."""
    s = Session(tmp_path, max_recording_gb=1e-6)  # 1 kB
    assert s.dir is None and not s.full()
    folder = s.folder()
    s.segments.append({"file": "001_a1_x_c5.rrd"})
    s.write_index()
    assert json.loads((folder / "index.json").read_text())["segments"] == [{"file": "001_a1_x_c5.rrd"}]
    (folder / "001_a1_x_c5.rrd").write_bytes(b"0" * 2000)
    s.open_files[0] = folder / "001_a1_x_c5.rrd"
    assert s.full() and "budget of 1e-06 GB" in s.budget_text()
    assert not (folder / "index.json.tmp").exists()


def test_controller_1s_anchored_reference_is_a_named_option_of_the_lab(tmp_path):
    """Issue 24 item 5: the printed eq. (13) by default; the anchored variant one control away, and recorded as
    such (in the segment's settings and its plant)."""
    lab, clock = _lab(tmp_path, (1,))
    assert lab.arm.runner.preset.anchored_reference is False
    lab.tick(540)
    clock.t += REBUILD_INTERVAL
    lab.post(commands.SetC1Reference(True))
    lab.tick(540)
    assert lab.arm.runner.preset.anchored_reference is True and lab.arm.settings.c1_anchored
    lab.stop()
    index = json.loads((lab.session.dir / "index.json").read_text())["segments"]
    assert index[-1]["started_by"] == "controller 1's reference -> anchored"
    from opspace_lab.record.reader import read_recording

    first, second = (read_recording(lab.session.dir / g["file"]) for g in index)
    assert second.settings["c1_anchored"] is True and first.settings["c1_anchored"] is False
    assert second.settings["plant"]["anchored_reference"] is True
