"""Recordings: what is written reads back equal to the run, survives kills, and compares across runs."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.cli import main
from opspace_lab.record.reader import read_recording, stats_key
from opspace_lab.record.writer import ERROR_RATE, POSE_RATE, SEND_PERIOD, SERIES_RATE
from tests.conftest import wait_for
from tests.support import merged_series as _merged_series


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "orient.rrd"
    res = osl.run_experiment("figure8_orient_fast", controller=5, duration=1.5, record=path)
    return res, read_recording(path, entities=("/**",))


def test_errors_in_the_file_equal_the_run_at_every_step(recorded):
    """The errors at ERROR_RATE keep every control step's information that a comparison reads: each row is a
    block of control steps (every 18th step, and one more start at each event and window bound), holding the
    block's first sample (x, y, z, norm) as the run had it, and the block's smallest and largest norm, sum of
    squared norms and steps equal to the run's own over those steps; so the RMS read back is the run's."""
    res, rec = recorded
    rate = rec.settings["series_rates"]
    every = rate["error blocks"]
    assert every == 18 and rate["errors"] == pytest.approx(1080 / every) == ERROR_RATE
    window = rec.settings["window"]
    cuts = [t for t, _, text in rec.events if not text.startswith("end")] + [w for w in window if w < 1e8]
    for entity, norm, parts in (("/errors/position", res.position_error, res.p_target - res.p),
                                ("/errors/orientation", np.linalg.norm(res.orientation_error, axis=1),
                                 res.orientation_error)):
        t, first = rec.series[entity]
        _, stats = rec.series[stats_key(entity)]
        idx = np.searchsorted(res.t, t - 1e-9)
        np.testing.assert_allclose(res.t[idx], t, atol=1e-9)
        regular = set(range(0, len(res.t), every))
        assert regular <= set(idx.tolist()), entity  # a row at every 18th step ...
        extra = [res.t[i] for i in set(idx.tolist()) - regular]  # ... and at a cut
        assert all(min(abs(x - c) for c in cuts) < 1.5 / 1080 for x in extra), (extra, cuts)
        np.testing.assert_allclose(first[:, 3], norm[idx], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(first[:, :3], parts[idx], atol=1e-14)
        np.testing.assert_array_equal(stats[:, 3], np.diff(np.append(idx, len(res.t))))
        np.testing.assert_allclose(stats[:, 0], np.minimum.reduceat(norm, idx), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(stats[:, 1], np.maximum.reduceat(norm, idx), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(stats[:, 2], np.add.reduceat(norm**2, idx), rtol=1e-12, atol=1e-30)
    assert rec.span() == pytest.approx((res.t[0], res.t[-1]), abs=1e-9) and rec.steps() == len(res.t)
    every = int(round(1080 / SERIES_RATE))  # the joints, hand and null space at the series rate
    t_q, q = rec.series["/joints/q"]
    np.testing.assert_allclose(t_q, res.t[::every], atol=1e-9)
    np.testing.assert_array_equal(q, res.q[::every])
    _, tau = rec.series["/joints/tau"]
    np.testing.assert_array_equal(tau, res.tau[::every])
    _, tau_cmd = rec.series["/joints/tau_cmd"]
    np.testing.assert_array_equal(tau_cmd, res.tau_cmd[::every])
    _, post = rec.series["/nullspace/posture_error"]
    np.testing.assert_allclose(post, res.q[::every] - osl.load_robot().q_rest, atol=1e-15)
    assert rec.metrics()["rms_position_m"] == pytest.approx(res.rms_position, rel=1e-12)
    assert rec.metrics()["rms_orientation"] == pytest.approx(res.rms_orientation, rel=1e-12)
    assert rec.settings["series_rates"]["joints, hand, nullspace"] == pytest.approx(1080 / every)


def test_settings_blueprint_and_3d_scene_are_stored(recorded):
    res, rec = recorded
    assert {k: v for k, v in rec.settings.items() if k not in ("bodies", "orientation", "series_rates")} \
        == res.settings
    assert rec.settings["gains"]["Ko"] == [1000.0] * 3 and rec.settings["versions"]["mujoco"].startswith("4.0")
    assert rec.finalised
    names = {name for _, name, _ in rec.views}
    assert {"Sarcos Master Arm", "position error p_d - p and |p_d - p| [m]", "orientation error e_o, |e_o|, eq. (72)",
            "joint torques [N m]", "null-space posture error q - q_rest [rad]"} <= names
    assert ("3D", "Sarcos Master Arm", "/world") in rec.views
    assert rec.summary["rms_position_m"] == pytest.approx(res.rms_position)
    assert [text.split(":")[0] for _, _, text in rec.events] == ["start", "end"]


def test_position_only_runs_get_no_orientation_plot(tmp_path):
    res = osl.run_experiment("step", controller=3, duration=0.2, record=tmp_path / "p.rrd")
    rec = read_recording(res.recording)
    names = {name for _, name, _ in rec.views}
    assert "position error p_d - p and |p_d - p| [m]" in names and not any("orientation" in n for n in names)
    assert "/errors/orientation" not in rec.series and rec.metrics()["rms_orientation"] is None


def test_divergence_is_an_event_and_the_file_is_kept(tmp_path):
    g = osl.paper_gains(5).replace(Kp=5e6, Kd=0.0)
    res = osl.run_experiment("step", controller=5, gains=g, record=tmp_path)
    rec = read_recording(res.recording)
    assert res.diverged and rec.finalised and rec.metrics()["diverged"]
    assert any(level == "ERROR" and text.startswith("diverged") for _, level, text in rec.events)
    assert res.recording.parent == tmp_path and res.recording.name.endswith("_step_c5_ideal.rrd")


def _start_run(path, spawn):
    code = ("import sys; from opspace_lab.cli import main; "
            f"sys.exit(main(['run', '--task', 'star_slow_low', '--controller', '5', '--duration', '600', "
            f"'--record', {str(path)!r}]))")  # 10 minutes of sim time: still running when the signal comes
    return spawn([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _rows(path) -> int:
    try:
        return len(read_recording(path).series.get("/errors/position", ([],))[0])
    except ValueError:  # not written yet, or caught mid-write
        return 0


def _wait_for_rows(path, proc, rows: int) -> int:
    """Wait until the file holds more than `rows` rows (the run still going); the count then."""
    assert wait_for(lambda: proc.poll() is not None or _rows(path) > rows), "no data reached the file"
    assert proc.poll() is None, proc.stderr.read().decode()
    return _rows(path)


def test_sigkill_keeps_everything_flushed_before_the_kill(tmp_path, spawn):
    """Killed mid-run without a chance to react, the file still reads, with at least every row it held before
    the kill, in order and finite. (How much wall time a kill loses is a benchmark: about SEND_PERIOD, see
    README "Recordings".)"""
    path = tmp_path / "killed.rrd"
    proc = _start_run(path, spawn)
    seen = _wait_for_rows(path, proc, 1000)
    seen = _wait_for_rows(path, proc, seen)  # and one more flush after it
    t_kill = time.time()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(60)
    rec = read_recording(path, wall=True)
    assert not rec.finalised
    print(f"SIGKILL: the file's last row was logged {t_kill - rec.wall_time.max():.3f} s before the kill "
          f"(SEND_PERIOD {SEND_PERIOD} s)")
    t, e = rec.series["/errors/position"]
    assert len(t) >= seen
    assert np.all(np.diff(t) > 0) and np.all(np.isfinite(e))


def test_sigterm_finalises_the_file(tmp_path, spawn):
    """SIGTERM mid-run: the file is finalised, and its rows reach the sim time at which the run was interrupted
    (everything buffered was written on the way out)."""
    path = tmp_path / "terminated.rrd"
    proc = _start_run(path, spawn)
    seen = _wait_for_rows(path, proc, 1000)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(60) == 128 + signal.SIGTERM, proc.stderr.read().decode()
    rec = read_recording(path)
    assert rec.finalised
    t_end, _, text = rec.events[-1]
    assert text == "interrupted: SystemExit"
    t = rec.series["/errors/position"][0]
    last = rec.span()[1]  # the last control step the errors' blocks cover
    assert len(t) >= seen and t_end - last <= 2 / 540 + 1e-9  # the last step is within a control step or two
    rec = read_recording(path, entities=("/errors/position", "/joints/q", "/joints/tau", "/nullspace/elbow"))
    n = -(-rec.steps() // int(round(1080 / SERIES_RATE)))
    assert all(len(rec.series[e][0]) == n for e in ("/joints/q", "/joints/tau", "/nullspace/elbow"))


def test_compare_overlays_labelled_runs_in_mm_each_in_its_colour(tmp_path, capsys):
    a = osl.run_experiment("step", controller=6, duration=1.0, record=tmp_path / "a.rrd")
    b = osl.run_experiment("step", controller=2, duration=1.0, record=tmp_path / "b.rrd")
    out = tmp_path / "merged.rrd"
    assert main(["compare", str(a.recording), str(b.recording), "-o", str(out)]) == 0
    table = capsys.readouterr().out
    assert "| run00 | c6 | 6 gauss | ideal |" in table and "| run01 | c2 | 2 velocity | ideal |" in table
    assert f"{1e3 * a.rms_position:.3f}" in table
    series, styles = _merged_series(out)
    for key, res in (("run00", a), ("run01", b)):  # each line: every block's least and largest error, in mm
        t, mm = series[f"/position_error/{key}"]
        starts = np.unique(np.searchsorted(res.t, t - 1e-9))
        np.testing.assert_allclose(res.t[starts], np.unique(np.round(t, 9)), atol=1e-9)
        e = 1e3 * res.position_error
        lo, hi = np.minimum.reduceat(e, starts), np.maximum.reduceat(e, starts)
        block = np.searchsorted(res.t[starts], t - 1e-9)
        assert np.all(np.isclose(mm, lo[block], rtol=1e-12) | np.isclose(mm, hi[block], rtol=1e-12))
        assert len(starts) >= 0.9 * ERROR_RATE * 1.0 and mm.max() == pytest.approx(e.max(), rel=1e-12)
        assert mm.min() == pytest.approx(e.min(), rel=1e-12, abs=1e-12)
    assert styles["/position_error/run00"][0] == "c6"  # short: compare.short_labels
    assert styles["/position_error/run00"][1] != styles["/position_error/run01"][1]  # distinct colours
    views = read_views(out)
    assert ("TimeSeries", "hand position error |p_d - p| [mm]", "/position_error") in views
    assert any(kind == "3D" and origin == "/traces" for kind, _, origin in views)


def read_views(path):
    from rerun.chunk import RrdReader

    from opspace_lab.record.reader import _views

    reader = RrdReader(str(path))
    return _views(reader, reader.blueprints()[0])


def test_compare_refuses_bad_input(tmp_path, capsys):
    a = osl.run_experiment("step", controller=6, duration=0.3, record=tmp_path / "a.rrd")
    c = osl.run_experiment("figure8_slow", controller=6, duration=0.3, record=tmp_path / "c.rrd")
    assert main(["compare", str(a.recording), str(c.recording)]) == 2
    assert "cannot compare runs of different tasks (a.rrd is step, c.rrd is figure8_slow)" in capsys.readouterr().err
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"\x00not a recording" * 10)
    assert main(["compare", str(a.recording), str(junk)]) == 2
    assert "junk.rrd: not a readable rerun recording" in capsys.readouterr().err
    foreign = tmp_path / "foreign.rrd"
    import rerun as rr

    other = rr.RecordingStream("someone_else", recording_id="x")
    other.save(str(foreign))
    other.log("points", rr.Points3D([[0, 0, 0]]))
    other.disconnect()
    assert main(["inspect", str(foreign)]) == 2
    assert "foreign.rrd: a rerun file, but not an opspace-lab recording" in capsys.readouterr().err
    assert main(["compare", str(a.recording), str(foreign), "-o", str(tmp_path / "m.rrd")]) == 2
    assert "not an opspace-lab recording" in capsys.readouterr().err
    before = a.recording.read_bytes()
    assert main(["compare", str(a.recording), str(tmp_path / "a2.rrd"), "-o", str(a.recording)]) == 2
    assert main(["compare", str(a.recording), str(tmp_path / "a.rrd"), "-o", str(tmp_path / "." / "a.rrd")]) == 2
    assert "is one of the inputs: compare never overwrites" in capsys.readouterr().err
    assert a.recording.read_bytes() == before
    truncated = tmp_path / "trunc.rrd"
    truncated.write_bytes(a.recording.read_bytes()[:200])
    assert main(["inspect", str(truncated)]) == 2
    assert "trunc.rrd" in capsys.readouterr().err


def test_inspect_prints_settings_and_metrics(recorded, capsys):
    res, rec = recorded
    assert main(["inspect", str(rec.path)]) == 0
    out = capsys.readouterr().out
    assert "controller  5: Simplified acceleration control var. 2" in out
    assert f"RMS position error     {res.rms_position:.6f} m" in out
    assert "RMS orientation error" in out


def test_link_poses_in_the_file_are_the_plant_kinematics(recorded):
    """The 3D view's link transforms equal MuJoCo's forward kinematics of the recorded joint angles."""
    import mujoco
    from rerun.chunk import RrdReader

    res, rec = recorded
    robot = osl.load_robot()
    m = mujoco.MjModel.from_xml_path(str(robot.scene_path))
    d = mujoco.MjData(m)
    reader = RrdReader(str(rec.path))
    found = 0
    for ch in reader.stream(store=reader.recordings()[0]):
        if ch.entity_path != "/world/arm/R_WAA":
            continue
        rb = ch.to_record_batch()
        if "Transform3D:translation" not in rb.schema.names:
            continue
        t = rb.column("sim_time").cast("int64").to_numpy() * 1e-9
        xyz = np.array(rb.column("Transform3D:translation").to_pylist())[:, 0]
        for ti, p in zip(t, xyz):
            k = int(round(ti * 1080))
            d.qpos[:] = res.q[k]
            mujoco.mj_kinematics(m, d)
            np.testing.assert_allclose(p, d.body("R_WAA").xpos, atol=1e-6)
            found += 1
    assert found >= 1.5 * POSE_RATE * 0.9  # POSE_RATE over the 1.5 s run
    _, hand = rec.series["/hand/position"]
    np.testing.assert_array_equal(hand, res.p[::int(round(1080 / SERIES_RATE))])


def test_record_true_writes_to_recordings_in_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = osl.run_experiment("step", controller=7, duration=0.1, record=True)
    assert res.recording.parent == tmp_path / "recordings"
    assert res.recording.name.endswith("_step_c7_ideal.rrd") and res.recording.name[:8].isdigit()


def test_a_torn_file_reads_up_to_its_last_whole_message_and_is_left_as_it_is(recorded, tmp_path, capsys):
    """What a disk that fills mid-write leaves: a file cut inside a message. It reads, without its tail."""
    _, rec = recorded
    data = rec.path.read_bytes()
    torn = tmp_path / "torn.rrd"
    cut = int(0.5 * len(data))  # the footer (a manifest row per chunk) is 40 % of this short file: cut before it
    torn.write_bytes(data[:cut])
    back = read_recording(torn)
    assert back.extra["torn"] and not back.finalised
    t = back.series["/errors/position"][0]
    full = rec.series["/errors/position"][0]
    assert 0 < len(t) <= len(full) and np.array_equal(t, full[: len(t)])
    assert rec.summary and not back.summary  # the tail (the summary written at close) is what was lost
    assert torn.read_bytes() == data[:cut]  # never changed
    assert main(["inspect", str(torn)]) == 0 and "(torn: its last write was cut off" in capsys.readouterr().out


def test_inspect_and_compare_start_without_the_lab_models(recorded, tmp_path):
    """Reading a recording needs neither pinocchio, MuJoCo nor numba (their memory is most of a reader's)."""
    _, rec = recorded
    code = ("import sys; from opspace_lab.cli import main; "
            f"assert main(['inspect', {str(rec.path)!r}]) == 0; "
            f"assert main(['compare', {str(rec.path)!r}, '-o', {str(tmp_path / 'm.rrd')!r}]) == 0; "
            "print(sorted(m for m in ('pinocchio', 'mujoco', 'numba') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_a_recording_of_the_earlier_layout_still_reads(tmp_path, capsys):
    """Files written before segments kept each error's norm under .../norm: inspect and compare read them."""
    import json

    import rerun as rr

    path = tmp_path / "old.rrd"
    rec = rr.RecordingStream("opspace_lab", recording_id="old")
    rec.save(str(path))
    settings = {"task": "step", "controller": 5, "preset": "ideal", "seed": 0, "window": [0.0, 1e9],
                "control_rate": 1080.0, "physics_rate": 1080.0}
    rec.send_property("settings", rr.AnyValues(json=json.dumps(settings)))
    t = np.arange(100) / 1080.0
    e = 1e-3 * (1 + np.sin(t))
    rec.send_columns("errors/position/norm", indexes=[rr.TimeColumn("sim_time", duration=t)],
                     columns=rr.Scalars.columns(scalars=e))
    rec.flush()
    rec.disconnect()
    back = read_recording(path)
    assert back.metrics()["rms_position_m"] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-12)
    assert main(["inspect", str(path)]) == 0 and "100 control steps" in capsys.readouterr().out


def test_an_arrow_batch_is_the_one_pyarrow_builds_from_lists():
    """writer.arrow_batch (a cached schema, arrays over the values' buffers) against the same columns built with
    pyarrow's own list constructors: equal schema with rerun's metadata, equal values, valid; one row and many."""
    import pyarrow as pa

    from opspace_lab.record.writer import arrow_batch

    rng = np.random.default_rng(3)
    for k in (1, 162):
        t = np.arange(k) / 1080.0
        wall = 1.7e9 + t
        e, xyz = rng.normal(size=(k, 4)), rng.normal(size=(k, 3))
        cols = [("errors/position", "Scalars", "Scalars:scalars", "Scalar", e, False),
                ("world/hand", "Points3D", "Points3D:positions", "Position3D", xyz, True)]
        got = arrow_batch(t, cols, wall=wall)
        got.validate(full=True)
        ns = lambda x: np.round(x * 1e9).astype(np.int64)  # noqa: E731
        scalars = pa.ListArray.from_arrays(pa.array(np.arange(0, 4 * k + 1, 4, dtype=np.int32)), pa.array(e.ravel()))
        vec = pa.FixedSizeListArray.from_arrays(pa.array(xyz.astype(np.float32).ravel()),
                                                type=pa.list_(pa.field("item", pa.float32(), nullable=False), 3))
        points = pa.ListArray.from_arrays(pa.array(np.arange(k + 1, dtype=np.int32)), vec)
        assert got.column(0).equals(pa.array(ns(t), type=pa.duration("ns")))
        assert got.column(1).equals(pa.array(ns(wall), type=pa.timestamp("ns")))
        assert got.column(2).equals(scalars) and got.column(3).equals(points)
        meta = got.schema.field(3).metadata
        assert meta[b"rerun:entity_path"] == b"/world/hand" and meta[b"rerun:archetype"] == b"rerun.archetypes.Points3D"
        assert got.schema.field(1).metadata[b"rerun:index_name"] == b"wall_time"
