"""Live sessions recorded for comparison: one segment file per setting, a session index, events inside segments,
a disk budget, faults (a full disk), no leaked threads; forks and push replays of recordings."""

import json
import os
import shutil
import socket
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.cli import main
from opspace_lab.record.reader import read_recording, stats_key
from opspace_lab.record.writer import SERIES_RATE
from opspace_lab.live import commands
from opspace_lab.live.commands import REBUILD_INTERVAL
from opspace_lab.live.lab import Lab
from tests.conftest import LineReader, wait_for
from tests.support import Clock


def _lab(tmp_path, **kw):
    clock = Clock()
    lab = Lab(osl.load_robot(), recordings=tmp_path, clock=clock, **kw)
    return lab, clock


def _run(lab, clock, seconds: float) -> None:
    """Advance the lab by `seconds` of sim time in ticks of 50 ms (each a rebuild interval later)."""
    for _ in range(int(round(seconds / 0.05))):
        clock.t += REBUILD_INTERVAL
        lab.tick(54)


def _drag(lab, clock, body="R_EB", lift=(0.0, 0.0, 0.08), seconds=0.6):
    sim = lab.arm.runner.sim
    grab = sim.data.xpos[sim.model.body(body).id].copy()
    lab.post(commands.DragStart(7, body, grab, grab + np.asarray(lift), 0))
    _run(lab, clock, seconds / 2)
    lab.post(commands.DragUpdate(7, grab + np.asarray(lift) + np.array([0.04, 0.0, 0.0])))
    _run(lab, clock, seconds / 2)
    lab.post(commands.DragEnd(7))


def test_each_setting_is_a_segment_and_the_index_lists_them(tmp_path):
    """A new segment at every change of controller, task, gain setting, knob and at reset; gain edits and drags
    are events inside one. The index's RMS equals the file's, the segments tile sim time, and inspect splits a
    segment at its events."""
    lab, clock = _lab(tmp_path)
    _run(lab, clock, 0.5)
    lab.post(commands.SetGain("Kp", 80.0, arm=0))
    _run(lab, clock, 0.3)
    _drag(lab, clock)
    _run(lab, clock, 0.3)
    for command in (commands.SetController(1, arm=0), commands.SetSetting("low", arm=0), commands.SetTask("star_slow_high"),
                    commands.SetKnob("payload", 0.3), commands.Reset()):
        lab.post(command)
        _run(lab, clock, 0.4)
    lab.stop()
    index = json.loads((lab.session.dir / "index.json").read_text())
    segs = index["segments"]
    assert [g["started_by"] for g in segs] == ["start", "controller -> 1", "gain setting -> low",
                                              "task -> star_slow_high", "knob -> payload 0.3", "reset"]
    assert [g["file"] for g in segs] == ["001_a1_figure8_slow_c5.rrd", "002_a1_figure8_slow_c1.rrd",
                                         "003_a1_figure8_slow_c1.rrd", "004_a1_star_slow_high_c1.rrd",
                                         "005_a1_star_slow_high_c1.rrd", "006_a1_star_slow_high_c1.rrd"]
    assert sorted(p.name for p in lab.session.dir.iterdir()) == sorted([g["file"] for g in segs] + ["index.json"])
    assert lab.session.dir.parent == tmp_path and not any(g["open"] for g in segs)
    for a, b in zip(segs[:3], segs[1:4]):  # bumpless changes: the physics goes on into the next segment
        assert b["t_start"] == pytest.approx(a["t_end"] + 1 / 1080, abs=1e-9)
    assert segs[4]["t_start"] == 0.0 and segs[5]["t_start"] == 0.0  # a plant rebuild and a reset start over
    first = read_recording(lab.session.dir / segs[0]["file"], entities=("/errors/position",
                                                                        "/perturbation/**"))
    assert first.metrics()["rms_position_m"] == pytest.approx(segs[0]["rms_position_m"], rel=1e-9)
    texts = [t for _, _, t in first.events]
    assert "gain Kp -> 80.0" in texts and any(t.startswith("drag start: R_EB") for t in texts)
    assert "drag end (released)" in texts and texts[-1] == "end: controller -> 1"
    force_t, force = first.series["/perturbation/force"]
    assert np.linalg.norm(force, axis=1).max() > 1.0  # the drag's force, at every control step it acted
    spans = first.intervals()
    assert [text.split(":")[0] for _, _, text in spans] == ["start", "gain Kp -> 80.0", "drag start",
                                                             "drag end (released)"]
    t, e = first.series["/errors/position"]
    _, stats = first.series[stats_key("/errors/position")]
    a, b, _ = spans[2]  # the drag's interval: each bound an event, so a block starts there (blocks.py) ...
    assert np.isclose(t, a, atol=1e-9).any() and np.isclose(t, b, atol=1e-9).any()
    w = (t >= a - 1e-9) & (t < b - 1e-9)  # ... and its RMS is its whole blocks' and the first step at b
    at_b = e[np.isclose(t, b, atol=1e-9), 3]
    exact = np.sqrt((stats[w, 2].sum() + at_b[0] ** 2) / (stats[w, 3].sum() + 1))
    assert first.metrics(a, b)["rms_position_m"] == pytest.approx(exact, rel=1e-12)
    assert first.metrics(a, b)["samples"] == round((b - a) * 1080) + 1  # every control step of [a, b]
    assert first.metrics(a, b)["rms_position_m"] > 2 * first.metrics(*spans[1][:2])["rms_position_m"]
    second = read_recording(lab.session.dir / segs[1]["file"])
    assert second.settings["controller"] == 1 and second.settings["t_origin"] == pytest.approx(segs[1]["t_start"])


def test_inspect_reports_rms_per_interval_between_events(tmp_path, capsys):
    lab, clock = _lab(tmp_path)
    _run(lab, clock, 0.4)
    _drag(lab, clock)
    _run(lab, clock, 0.3)
    lab.stop()
    path = lab.session.dir / "001_a1_figure8_slow_c5.rrd"
    rec = read_recording(path)
    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert "segment " in out and "intervals   between the events" in out
    for a, b, text in rec.intervals():
        assert f"{a:9.3f} - {b:9.3f}  {1e3 * rec.metrics(a, b)['rms_position_m']:8.3f}" in out
        assert text in out


def test_the_disk_budget_stops_recording_with_a_notice_and_keeps_the_files(tmp_path):
    lab, clock = _lab(tmp_path, max_recording_gb=0.0006)  # 600 kB: about two seconds of session
    wait_ok = wait_for(lambda: (_run(lab, clock, 0.5), not lab.arm.recording.on)[1], timeout=300)
    assert wait_ok, "recording never stopped at the budget"
    assert any("reached their budget of 0.0006 GB" in m for m in lab.messages)
    files = sorted(lab.session.dir.glob("*.rrd"))
    assert files and sum(f.stat().st_size for f in files) < 1.25 * 0.0006e9  # the last send and the footer beyond it
    for f in files:
        assert read_recording(f).finalised
    t = lab.arm.runner.t
    _run(lab, clock, 0.3)
    assert lab.arm.runner.t > t  # the simulation goes on
    lab.post(commands.SetRecording(True))
    _run(lab, clock, 0.3)
    assert not lab.arm.recording.on and sorted(lab.session.dir.glob("*.rrd")) == files  # refused: the budget is spent
    lab.stop()


def test_twenty_recorded_runs_leave_no_threads_behind(tmp_path):
    """In a process of its own (a stream that failed earlier in a process turns the sweep off there)."""
    code = ("import os, sys, opspace_lab as osl\n"
            "counts = []\n"
            "for i in range(20):\n"
            f"    osl.run_experiment('step', controller=5, duration=0.05, record={str(tmp_path)!r} + f'/r{{i}}.rrd')\n"
            "    counts.append(len(os.listdir('/proc/self/task')))\n"
            "print(counts)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    counts = json.loads(out.stdout.strip().splitlines()[-1])
    assert counts[-1] <= counts[0] + 2, counts


def _tmpfs(path: Path, size: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    if not shutil.which("mount") or os.geteuid() != 0:
        return False
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True).returncode == 0


@pytest.fixture
def small_disk(tmp_path):
    disk = tmp_path / f"disk_{uuid.uuid4().hex[:6]}"
    if not _tmpfs(disk, "3m"):
        pytest.skip("cannot mount a tmpfs here (needs root and CAP_SYS_ADMIN); the budget test covers the stop")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], capture_output=True)


def test_a_full_disk_stops_recording_with_a_notice_and_the_simulation_goes_on(small_disk):
    lab, clock = _lab(small_disk)
    assert wait_for(lambda: (_run(lab, clock, 0.5), not lab.arm.recording.on)[1], timeout=300), "the disk never filled"
    assert any(m.startswith("Recording stopped") for m in lab.messages), list(lab.messages)
    t = lab.arm.runner.t
    _run(lab, clock, 0.5)
    assert lab.arm.runner.t > t and np.all(np.isfinite(lab.arm.runner.sim.q()))
    lab.post(commands.Reset())  # a reset still works
    _run(lab, clock, 0.2)
    assert lab.arm.runs == 2
    lab.stop()
    files = sorted(lab.session.dir.glob("*.rrd"))
    rows = [read_recording(f).steps() for f in files]
    assert rows[0] > 1000, rows  # what was written before the disk filled reads back (control steps)


def test_serve_on_a_full_disk_exits_0_on_sigterm(small_disk, spawn):
    import signal

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    proc = spawn([sys.executable, "-m", "opspace_lab.cli", "serve", "--port", str(port), "--recordings",
                  str(small_disk)],
                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = LineReader(proc.stdout)
    assert out.wait_for("opspace-lab serving at", timeout=180), out.text()
    assert out.wait_for("Recording stopped", timeout=300), out.text()  # the log line
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(120) == 0, out.text()
    for f in small_disk.glob("*/*.rrd"):
        read_recording(f)  # readable, whatever it holds


def test_a_fork_under_its_own_controller_reproduces_the_run_after_T(tmp_path, capsys):
    src = tmp_path / "a.rrd"
    assert main(["run", "--task", "figure8_slow", "--controller", "5", "--duration", "3", "--record", str(src)]) == 0
    fork = tmp_path / "f.rrd"
    assert main(["run", "--from", f"{src}@1.23", "--record", str(fork)]) == 0  # its controller, preset and task
    a = read_recording(src, entities=("/hand/position", "/errors/position"))
    f = read_recording(fork, entities=("/hand/position", "/errors/position"))
    assert f.settings["forked_from"] == f"a.rrd@{np.floor(1.23 * SERIES_RATE) / SERIES_RATE:.6f}"
    assert f.settings["controller"] == 5
    ta, pa = a.series["/hand/position"]
    tf, pf = f.series["/hand/position"]
    assert tf[0] == pytest.approx(np.floor(1.23 * SERIES_RATE) / SERIES_RATE)  # the last joints row before T
    i = int(np.searchsorted(ta, tf[0] - 1e-9))
    n = min(len(ta) - i, len(tf))
    assert n >= int(1.7 * SERIES_RATE)  # to the recording's end, 3 s
    np.testing.assert_allclose(ta[i:i + n], tf[:n], atol=1e-9)  # aligned on sim time
    assert np.abs(pa[i:i + n] - pf[:n]).max() < 1e-3
    merged = tmp_path / "m.rrd"  # compare lays the fork on its original: the same sim time axis
    assert main(["compare", str(src), str(fork), "-o", str(merged)]) == 0
    from tests.support import merged_series as _merged_series

    series, _ = _merged_series(merged)
    assert series["/position_error/run00"][0][0] == 0.0
    assert series["/position_error/run01"][0][0] == pytest.approx(tf[0], abs=1e-9)
    other = tmp_path / "f3.rrd"  # under another controller it goes its own way from the same state
    assert main(["run", "--from", f"{src}@1.23", "--controller", "3", "--preset", "sarcos", "--record",
                 str(other)]) == 0
    assert read_recording(other).settings["controller"] == 3
    capsys.readouterr()
    assert main(["run", "--from", f"{src}@99", "--controller", "3"]) == 2
    assert "fork time 99 s is outside the recording's 0.000-3.000 s" in capsys.readouterr().err
    assert main(["run", "--from", f"{src}", "--controller", "3"]) == 2
    assert "expected REC.rrd@T" in capsys.readouterr().err


def test_a_push_given_by_hand_replays_under_the_same_controller_within_1_mm(tmp_path):
    lab, clock = _lab(tmp_path)
    _run(lab, clock, 0.3)
    _drag(lab, clock, seconds=0.8)
    _run(lab, clock, 0.5)
    lab.stop()
    seg = lab.session.dir / "001_a1_figure8_slow_c5.rrd"
    out = tmp_path / "replay.rrd"
    assert main(["run", "--replay-push", str(seg), "--record", str(out)]) == 0
    entities = ("/hand/position", "/nullspace/elbow", "/perturbation/**")
    a, r = read_recording(seg, entities=entities), read_recording(out, entities=entities)
    assert r.settings["replayed_from"] == seg.name
    for e in ("/hand/position", "/nullspace/elbow"):
        (ta, pa), (tr, pr) = a.series[e], r.series[e]
        n = min(len(ta), len(tr))
        assert n >= 0.95 * len(ta)
        np.testing.assert_allclose(ta[:n], tr[:n], atol=1e-9)
        assert np.abs(pa[:n] - pr[:n]).max() < 1e-3, e
    fa, fr = a.series["/perturbation/force"][1], r.series["/perturbation/force"][1]
    assert np.linalg.norm(fa, axis=1).max() > 1.0 and np.abs(fa - fr).max() < 1e-9
    other = tmp_path / "replay_c1.rrd"  # the same push under controller 1
    assert main(["run", "--replay-push", str(seg), "--controller", "1", "--record", str(other)]) == 0
    o = read_recording(other, entities=entities)
    assert np.abs(o.series["/perturbation/force"][1] - fa).max() < 1e-9  # the same force, another arm under it


def test_a_disk_filled_by_another_program_stops_recording_and_the_file_still_reads(small_disk):
    """Another program takes the last bytes while a segment is written: recording stops with a notice before its
    next send (or, should that send not fit, when it fails), the run goes on, and the file reads back all it was
    sent before the disk filled, up to its last whole message where the file's end did not fit either."""
    lab, clock = _lab(small_disk)
    _run(lab, clock, 1.0)
    sent, every = lab.arm.recording.k_sent, lab.arm.recording.recorder._blocks.every
    free = shutil.disk_usage(small_disk).free
    with open(small_disk / "filler", "wb") as f:  # leave about one send's room
        f.write(b"\0" * max(0, free - 20_000))
    assert wait_for(lambda: (_run(lab, clock, 0.2), not lab.arm.recording.on)[1], timeout=300), "recording never stopped"
    assert any(m.startswith("Recording stopped") for m in lab.messages), list(lab.messages)
    t = lab.arm.runner.t
    _run(lab, clock, 0.5)
    assert lab.arm.runner.t > t
    (small_disk / "filler").unlink()  # space again: recording can be switched on, and nothing waits on the old file
    lab.post(commands.SetRecording(True))
    _run(lab, clock, 1.0)
    assert lab.arm.recording.on and lab.arm.recording.path.name.startswith("002_")
    lab.stop()
    rec = read_recording(lab.session.dir / "001_a1_figure8_slow_c5.rrd")
    assert sent >= 900 and rec.steps() >= sent - every  # what was sent before the disk filled (less the held block)
    assert read_recording(lab.session.dir / lab.session.segments[-1]["file"]).finalised


def test_compare_takes_a_session_folder_one_task_at_a_time(tmp_path, capsys):
    lab, clock = _lab(tmp_path)
    _run(lab, clock, 0.4)
    lab.post(commands.SetController(6, arm=0))
    _run(lab, clock, 0.4)
    lab.post(commands.SetTask("star_slow_high"))
    _run(lab, clock, 0.3)
    lab.stop()
    assert main(["compare", str(lab.session.dir)]) == 2
    assert "several tasks (figure8_slow, star_slow_high); choose one with --task" in capsys.readouterr().err
    out = tmp_path / "m.rrd"
    assert main(["compare", str(lab.session.dir), "--task", "figure8_slow", "-o", str(out)]) == 0
    table = capsys.readouterr().out
    assert "| c5 | 5 simplified_accel | ideal |" in table and "| c6 | 6 gauss | ideal |" in table
    assert "star" not in table.split("\n", 1)[1]
    from tests.support import merged_series as _merged_series

    series, styles = _merged_series(out)
    t0, _ = series["/position_error/run00"]
    t1, _ = series["/position_error/run01"]
    assert t0[0] == 0.0 and t1[0] == 0.0  # each segment on its own clock: they overlay from their starts
    assert styles["/position_error/run01"][0] == "c6"  # short labels (compare.short_labels)


def test_two_sessions_started_in_the_same_second_keep_their_own_folders(tmp_path, monkeypatch):
    from opspace_lab.live import session as lab_module

    made = []
    real = lab_module.new_folder
    monkeypatch.setattr(lab_module, "new_folder", lambda parent, name: made.append(name) or real(parent, "same"))
    a, ca = _lab(tmp_path)
    b, cb = _lab(tmp_path)  # both servers ask for the folder "same"
    _run(a, ca, 0.2)
    _run(b, cb, 0.2)
    a.stop()
    b.stop()
    assert len(made) == 2 and (a.session.dir.name, b.session.dir.name) == ("same", "same_2")
    for lab in (a, b):
        assert [p.name for p in sorted(lab.session.dir.glob("*.rrd"))] == ["001_a1_figure8_slow_c5.rrd"]
        assert read_recording(lab.session.dir / "001_a1_figure8_slow_c5.rrd").settings["segment"] == (
            lab.session.dir.name + "/001")


def test_inspect_on_a_session_folder_lists_its_segments(tmp_path, capsys):
    lab, clock = _lab(tmp_path)
    _run(lab, clock, 0.3)
    lab.post(commands.SetController(2, arm=0))
    _run(lab, clock, 0.3)
    lab.stop()
    assert main(["inspect", str(lab.session.dir)]) == 0
    out = capsys.readouterr().out
    index = json.loads((lab.session.dir / "index.json").read_text())["segments"]
    for g in index:
        assert f"| {g['file']} | figure8_slow | {g['controller']} " in out
        assert f"{1e3 * g['rms_position_m']:.3f}" in out
        assert g["events"] == len(read_recording(lab.session.dir / g["file"]).events)  # the index counts them all


def test_a_fork_goes_on_receiving_the_pushes_its_original_received_after_T(tmp_path, capsys):
    from dataclasses import replace

    from opspace_lab.studies.push import PUSH

    src = tmp_path / "pushed.rrd"
    osl.run_experiment("figure8_slow", 5, duration=5.0, push=replace(PUSH, start=3.0), record=src)
    texts = [t for _, _, t in read_recording(src).events]
    assert any(t.startswith("push start:") for t in texts) and "push end" in texts  # the push is an event
    fork = tmp_path / "f.rrd"
    assert main(["run", "--from", f"{src}@2.0", "--record", str(fork)]) == 0
    assert "forked from pushed.rrd@2.000000" in capsys.readouterr().out
    a = read_recording(src, entities=("/hand/position",))
    f = read_recording(fork, entities=("/hand/position",))
    (ta, pa), (tf, pf) = a.series["/hand/position"], f.series["/hand/position"]
    i = int(np.searchsorted(ta, tf[0] - 1e-9))
    n = min(len(ta) - i, len(tf))
    assert np.abs(pa[i:i + n] - pf[:n]).max() < 1e-3  # the push at 3 s included: the same trajectory
    assert f.settings["replayed_from"] == "pushed.rrd"


def test_serve_exits_0_on_sigterm_after_another_program_filled_its_disk(small_disk, spawn):
    import signal

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    proc = spawn([sys.executable, "-m", "opspace_lab.cli", "serve", "--port", str(port), "--recordings",
                  str(small_disk)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = LineReader(proc.stdout)
    assert out.wait_for("opspace-lab serving at", timeout=180), out.text()
    assert wait_for(lambda: any(f.stat().st_size > 100_000 for f in small_disk.glob("*/*.rrd")), timeout=180)
    free = shutil.disk_usage(small_disk).free
    with open(small_disk / "filler", "wb") as f:
        f.write(b"\0" * max(0, free - 20_000))
    assert out.wait_for("Recording stopped", timeout=300), out.text()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(120) == 0, out.text()


def test_a_live_segment_holds_the_link_poses_at_pose_rate_and_they_are_the_plant_kinematics(tmp_path):
    """The live lab records the 3D scene at the recorder's POSE_RATE, as its settings say (it recorded them at the
    plots' 30 Hz before), and each pose is MuJoCo's forward kinematics of the joint angles at that step."""
    import mujoco
    from rerun.chunk import RrdReader

    from opspace_lab.record.writer import POSE_RATE

    lab, clock = _lab(tmp_path)
    _run(lab, clock, 2.0)
    q_log = {k: lab.arm.log["q"][k % len(lab.arm.wall)].copy() for k in range(lab.arm.runner.k)}
    lab.stop()
    (path,) = lab.session.dir.glob("*.rrd")
    assert read_recording(path).settings["series_rates"]["world"] == POSE_RATE  # what the file says it holds
    m = mujoco.MjModel.from_xml_path(str(lab.robot.scene_path))
    d = mujoco.MjData(m)
    reader = RrdReader(str(path))
    times = []
    for ch in reader.stream(store=reader.recordings()[0]):
        rb = ch.to_record_batch()
        if ch.entity_path != "/world/arm/R_WAA" or "Transform3D:translation" not in rb.schema.names:
            continue
        t = rb.column("sim_time").cast("int64").to_numpy() * 1e-9
        for ti, p in zip(t, np.array(rb.column("Transform3D:translation").to_pylist())[:, 0]):
            d.qpos[:] = q_log[int(round(ti * 1080))]
            mujoco.mj_kinematics(m, d)
            np.testing.assert_allclose(p, d.body("R_WAA").xpos, atol=1e-6)
        times += list(t)
    times = np.sort(times)
    rate = (len(times) - 1) / (times[-1] - times[0])
    assert abs(rate - POSE_RATE) < 0.02 * POSE_RATE, (rate, POSE_RATE)
