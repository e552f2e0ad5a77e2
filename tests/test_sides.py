"""Side by side: several arms, one controller each, on one sim clock; the same task, pushes and drags; one segment
per arm in one session; a live leaderboard that is Table 1's RMS."""

import json
import time

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.live import commands
from opspace_lab.cli import main
from opspace_lab.record.reader import read_recording, recorded_pushes
from opspace_lab.live.lab import REBUILD_INTERVAL, Lab, parse_controllers
from opspace_lab.live.scoring import leaderboard
from tests.conftest import wait_for
from tests.support import Clock


def _sides(tmp_path, controllers=(1, 5, 6)):
    clock = Clock()
    return Lab(osl.load_robot(), controllers, recordings=tmp_path, clock=clock), clock


def _run(sides, clock, seconds: float) -> None:
    for _ in range(int(round(seconds / 0.05))):
        clock.t += REBUILD_INTERVAL
        sides.tick(54)


def test_controllers_are_parsed_and_refused_by_name():
    assert parse_controllers(["all"]) == tuple(range(1, 9))
    assert parse_controllers(["1", "5", "6"]) == (1, 5, 6)
    with pytest.raises(ValueError, match="at most once"):
        parse_controllers(["5", "5"])
    with pytest.raises(ValueError, match="9"):
        parse_controllers(["9"])


def test_a_drag_on_one_arm_pushes_every_arm_with_the_same_force(tmp_path):
    """Mirrored drag: every arm's recording shows the dragged arm's spring force, step for step, on the same link
    at the same point in its frame; with the mirror off, only the dragged arm is pushed."""
    sides, clock = _sides(tmp_path)
    _run(sides, clock, 0.3)
    sim = sides.arms[1].runner.sim
    grab = sim.data.xpos[sim.model.body("R_EB").id].copy()
    sides.post(commands.DragStart(7, "R_EB", grab, grab + np.array([0.0, 0.0, 0.08]), 1))
    _run(sides, clock, 0.3)
    sides.post(commands.DragUpdate(7, grab + np.array([0.05, 0.0, 0.08])))
    _run(sides, clock, 0.3)
    sides.post(commands.DragEnd(7))
    _run(sides, clock, 0.2)
    sides.stop()
    pushes = []
    for seg in json.loads((sides.session.dir / "index.json").read_text())["segments"]:
        rec = read_recording(sides.session.dir / seg["file"], entities=("/perturbation/**",))
        pushes.append((seg["arm"], recorded_pushes(rec)))
    assert sorted(a for a, _ in pushes) == [1, 2, 3]
    source = dict(pushes)[2]
    on = np.array([name is not None for name in source["link"]])
    assert on.sum() > 300 and np.abs(source["force"][on]).max() > 1.0  # the spring pulled
    for arm, p in pushes:
        assert np.array_equal(p["t"], source["t"])  # one clock
        assert tuple(p["link"]) == tuple(source["link"])  # the same link, over the same steps
        np.testing.assert_allclose(p["force"], source["force"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(p["local"][on], source["local"][on], rtol=0, atol=1e-12)
    # the arms moved differently under the same force (three laws), so their hands are not in one place
    hands = [a.runner.sim.hand_position() for a in sides.arms]
    assert np.linalg.norm(hands[0] - hands[1]) > 1e-5


def test_mirror_off_pushes_one_arm_and_push_all_lands_on_one_instant(tmp_path):
    sides, clock = _sides(tmp_path, (2, 7))
    sides.post(commands.SetMirror(False))
    _run(sides, clock, 0.1)
    sim = sides.arms[0].runner.sim
    grab = sim.data.xpos[sim.model.body("R_EB").id].copy()
    sides.post(commands.DragStart(3, "R_EB", grab, grab + np.array([0.0, 0.05, 0.0]), 0))
    _run(sides, clock, 0.1)
    assert sides.arms[0].runner.sim.push_active and not sides.arms[1].runner.sim.push_active
    sides.post(commands.DragEnd(3))
    sides.post(commands.Push(arm=commands.EVERY_ARM))
    _run(sides, clock, 0.1)
    starts = {a.runner.push.start for a in sides.arms}
    assert len(starts) == 1 and all(a.runner.push.active(a.runner.t) for a in sides.arms)
    assert len({a.runner.t for a in sides.arms}) == 1
    sides.stop()


def test_controller_and_gains_go_to_the_arm_they_name_and_the_task_to_all(tmp_path):
    sides, clock = _sides(tmp_path, (1, 5, 6))
    sides.post(commands.SetTask("star_slow_high"))  # a task change starts every arm from the paper's gains
    sides.post(commands.SelectArm(0))  # the panel's selection routes nothing
    sides.post(commands.SetController(8, arm=2))
    sides.post(commands.SetGain("Kp", 50.0, arm=2))
    sides.post(commands.SelectArm(99))  # refused, named
    sides.post(commands.SetGain("Kd", 9.0, arm=3))  # no arm 4 in a row of three: refused, named
    _run(sides, clock, 0.2)
    assert [a.settings.controller for a in sides.arms] == [1, 5, 8]
    assert sides.arms[2].settings.gain_overrides == {"Kp": 50.0} and not sides.arms[0].settings.gain_overrides
    assert {a.settings.task for a in sides.arms} == {"star_slow_high"}
    assert any("arm 99" in m for m in sides.messages) and any("arm 3: allowed 0 to 2" in m for m in sides.messages)
    sides.stop()
    index = json.loads((sides.session.dir / "index.json").read_text())["segments"]
    assert {(g["arm"], g["controller"]) for g in index} >= {(1, 1), (2, 5), (3, 6), (3, 8)}
    assert main(["compare", str(sides.session.dir), "--task", "star_slow_high", "-o",
                 str(tmp_path / "merged.rrd")]) == 0


def test_the_leaderboard_is_table_1s_rms_over_one_cycle(tmp_path):
    """Ideal preset, figure8_fast, no push: after two cycles the leaderboard's RMS of each arm is that of
    run_experiment (the same task and controller, two cycles) within 5 %."""
    sides, clock = _sides(tmp_path / "r", (2, 5))
    task = osl.get_task("figure8_fast")
    sides.post(commands.SetTask("figure8_fast"))
    _run(sides, clock, task.duration + 0.2)
    sides.stop()
    for arm in sides.arms:
        assert arm.score.last is not None
        ref = osl.run_experiment("figure8_fast", controller=arm.settings.controller).rms_position
        assert arm.score.last == pytest.approx(ref, rel=0.05)
    board = leaderboard(sides.arms)
    assert board[0][2] <= board[1][2]
    sides.arms[0].set_controller(7)  # another law on that arm: its score starts over
    assert sides.arms[0].score.last is None and sides.arms[1].score.last is not None


def test_a_diverging_arm_starts_over_on_the_shared_clock(tmp_path):
    """An unstable law (Kp far beyond stability) resets its arm on the shared clock, and the notice says which arm,
    which law and what blew up."""
    sides, clock = _sides(tmp_path, (4, 5))
    _run(sides, clock, 0.2)
    sides.post(commands.SetGain("Kp", 5e6, arm=0))  # far beyond stability
    sides.post(commands.SetGain("Kd", 0.0, arm=0))
    _run(sides, clock, 1.0)
    a, b = sides.arms
    diverged = [m for m in sides.messages if "unstable" in m]
    assert diverged and all(m.startswith("Arm 1 (4 simplified accel m): its law went unstable (") for m in diverged)
    assert all("joint speed" in m or "non-finite" in m or "controller failed" in m for m in diverged), diverged
    assert a.runner.t == b.runner.t and a.settings.gain_overrides == {}
    sides.stop()


def test_the_clock_slows_down_where_the_machine_cannot_keep_up(tmp_path):
    """A real-time factor below SLOW_BELOW at two checks running lowers every arm's speed to what was kept, with a
    notice; one low check (a burst) does not, nor any in the CONNECT_GRACE after a browser connects."""
    from opspace_lab.live.pacing import CONNECT_GRACE, SLOW_CHECK

    sides, clock = _sides(tmp_path, (5, 6))
    sides.post(commands.ClientJoined())  # a browser's first scene: no slow-down for a while
    for _ in range(2):
        sides.pacing.rtf = 0.6
        clock.t += SLOW_CHECK + 0.1
        sides.tick()
    assert sides.pacing.speed == 1.0 and not sides.pacing.slowed
    clock.t += CONNECT_GRACE
    sides.pacing.rtf = 0.6  # what the last second measured
    clock.t += SLOW_CHECK + 0.1
    sides.tick()
    assert sides.pacing.speed == 1.0  # once is a burst
    sides.pacing.rtf = 0.6
    clock.t += SLOW_CHECK + 0.1
    sides.tick()
    assert sides.pacing.speed == 0.6
    assert "Clock slowed to 0.60x" in sides.pacing.speed_text()
    clock.t += SLOW_CHECK + 0.1
    sides.pacing.rtf = 0.95  # behind by a little: the page warns, the clock stays
    sides.tick()
    assert sides.pacing.speed == 0.6
    clock.t += SLOW_CHECK + 0.1
    sides.pacing.rtf = 1.0  # kept up: back toward the speed asked for, by half at a time
    sides.tick()
    assert sides.pacing.speed == 0.9 and sides.pacing.slowed
    clock.t += SLOW_CHECK + 0.1
    sides.pacing.rtf = 1.0
    sides.tick()
    assert sides.pacing.speed == 1.0 and not sides.pacing.slowed
    sides.post(commands.SetSpeed(1.0))
    for _ in range(2):
        sides.pacing.rtf = 0.6
        clock.t += SLOW_CHECK + 0.1
        sides.tick()
    assert sides.pacing.speed == 0.6
    sides.post(commands.SetSpeed(0.5))  # the GUI asks for less: that is the speed, and nothing is slowed
    clock.t += SLOW_CHECK + 0.1
    sides.pacing.rtf = 1.0
    sides.tick()
    assert sides.pacing.speed == 0.5 and not sides.pacing.slowed
    sides.stop()


def test_a_drag_over_the_websocket_pushes_all_three_arms(tmp_path):
    """In process, viser's protocol: one drag on arm 1's elbow link; every arm's recording holds the same force
    series on the same link, and the page's scene has one label per arm; a click on an arm selects it."""
    from opspace_lab.server import serve, shutdown
    from tests.support import Client, free_port as _free_port

    app, lab, server = serve("127.0.0.1", _free_port(), recordings=tmp_path, block=False,
                             controllers=["1", "5", "6"])
    try:
        assert [s.label.text for s in app.scenes] == ["1 velocity integrated", "5 simplified accel", "6 gauss"]
        assert len({tuple(s.offset) for s in app.scenes}) == 3  # in a row, none on another
        c = Client(server.get_port())
        assert wait_for(lambda: len(server.get_clients()) == 1)
        sim = lab.arms[0].runner.sim
        b = sim.model.body("R_EB").id
        grab = sim.data.xpos[b] + app.scenes[0].offset  # where the browser sees it
        for bad in (9, -1, None):  # no arm's instance: ignored, as are the phases that follow it
            c.drag("start", "/arms/R_EB", grab, grab + np.array([0.0, 0.0, 0.08]), instance=bad)
            c.drag("end", "/arms/R_EB", grab, grab, instance=bad)
        c.drag("start", "/arms/R_EB", grab, grab + np.array([0.0, 0.0, 0.08]), instance=0)
        assert wait_for(lambda: all(a.runner.sim.push_active for a in lab.arms))
        starts = [t for a in lab.arms for _, t in a.events if t.startswith("drag start:")]
        assert len(starts) == 1, starts  # the one on arm 1's instance (and its mirrors on the others)
        assert wait_for(lambda: lab.arms[0].runner.t > 1.0)
        c.drag("end", "/arms/R_EB", grab, grab, instance=0)
        assert wait_for(lambda: not any(a.runner.sim.push_active for a in lab.arms))
        c.send({"type": "SceneNodeClickMessage", "name": "/arms/R_WR", "instance_index": 2,
                "ray_origin": [0.0, 2.0, 0.0], "ray_direction": [0.0, -1.0, 0.0], "screen_pos": [0.5, 0.5],
                "modifier": None, "owner": ""})
        assert wait_for(lambda: lab.selected == 2)  # a click on arm 3 selects it, and the panel shows it
        assert wait_for(lambda: app.arm.value == "arm 3" and app.controller.value == "6: gauss")
        c.close()
    finally:
        shutdown(app, lab, server)
    series = []
    for seg in json.loads((lab.session.dir / "index.json").read_text())["segments"]:
        p = recorded_pushes(read_recording(lab.session.dir / seg["file"], entities=("/perturbation/**",)))
        on = np.array([name == "R_EB" for name in p["link"]])
        series.append((p["t"][on], p["force"][on]))
    assert len(series) == 3 and len(series[0][0]) > 100
    t0, f0 = series[0]
    assert np.abs(f0).max() > 1.0
    for t, f in series[1:]:
        assert np.array_equal(t, t0)
        np.testing.assert_allclose(f, f0, rtol=0, atol=1e-12)


def test_the_3d_view_is_sent_less_often_before_the_clock_is_slowed():
    """Physics first: a real-time factor below 0.97 lowers the side-by-side scene rate (by 0.7 at each check, to
    MIN_SCENE_RATE at least) and the status says so; kept up (0.99), it goes back up 2 Hz a check, to
    SIDE_SCENE_RATE at most; a paused lab changes nothing. One arm's view starts at SCENE_RATE."""
    from opspace_lab.live.pacing import MIN_SCENE_RATE, RATE_CHECK, SCENE_RATE, SIDE_SCENE_RATE, Pacing

    assert Pacing(1, 0.0).scene_rate == SCENE_RATE
    p, now = Pacing(2, 0.0), [0.0]
    assert p.scene_rate == SIDE_SCENE_RATE

    def check(rtf, paused=False):
        now[0] += RATE_CHECK + 0.1
        p.rtf = rtf
        p.adapt_view(now[0], paused)

    check(0.5)
    assert p.scene_rate == pytest.approx(0.7 * SIDE_SCENE_RATE)
    for _ in range(5):
        check(0.5)
    assert p.scene_rate == MIN_SCENE_RATE
    check(0.5, paused=True)
    check(1.0, paused=True)
    assert p.scene_rate == MIN_SCENE_RATE
    check(0.98)  # between the two thresholds: stays
    assert p.scene_rate == MIN_SCENE_RATE
    assert f"3D view at {MIN_SCENE_RATE:.0f} Hz to keep the physics in real time" in p.status(1.0, False, False, 0)
    check(1.0)
    assert p.scene_rate == MIN_SCENE_RATE + 2.0
    for _ in range(10):
        check(1.0)
    assert p.scene_rate == SIDE_SCENE_RATE
    assert "3D view at" not in p.status(1.0, False, False, 0)


def test_arms_stepped_in_blocks_run_as_arms_stepped_in_turn(tmp_path):
    """Without a mirrored drag a tick runs each arm's steps in one go (Lab._step_all); the arms are independent, so
    every row of every arm's log equals, bit for bit, the lab that steps them in turn, one step a tick."""
    blocks, _ = _sides(tmp_path / "a", (1, 3, 6))
    turns, _ = _sides(tmp_path / "b", (1, 3, 6))
    for lab in (blocks, turns):
        lab.post(commands.Push(arm=commands.EVERY_ARM))  # the scripted elbow push, from the first tick on
    for _ in range(4):
        blocks.tick(90)
    for _ in range(360):
        turns.tick(1)
    for a, b in zip(blocks.arms, turns.arms):
        assert a.runner.k == b.runner.k == 360
        np.testing.assert_array_equal(a.log.rows[:360], b.log.rows[:360])
    assert np.abs(blocks.arms[1].log["force"][:360]).max() > 0.0  # the push acted within the blocks


def test_the_lab_makes_a_snapshot_when_one_is_wanted(tmp_path):
    """The simulation thread publishes a snapshot when the page asks (fresh_snapshot: one made after the call) and
    otherwise every PUBLISH_PERIOD at most often; a paused lab still answers."""
    from opspace_lab.live.published import PUBLISH_PERIOD

    sides = Lab(osl.load_robot(), (5, 6), recordings=None)
    made = []
    publish = sides._publish
    sides._publish = lambda: (made.append(time.monotonic()), publish())
    sides.start()
    try:
        before = sides.snapshot()
        fresh = sides.fresh_snapshot(timeout=30.0)
        assert fresh is not before and fresh.t >= before.t
        made.clear()  # nobody asks now: one a PUBLISH_PERIOD at most (a busy machine makes them further apart)
        assert wait_for(lambda: len(made) >= 4, timeout=60.0)
        assert min(np.diff(made[:4])) >= PUBLISH_PERIOD
        sides.paused = True
        t_paused = sides.fresh_snapshot(timeout=30.0).t
        again = sides.fresh_snapshot(timeout=30.0)
        assert again.t == t_paused and again.status.paused
    finally:
        sides.stop()


def test_every_arm_is_drawn_by_its_instance_of_the_batched_hands_targets_and_cups(tmp_path):
    """The row draws all arms' hand frames, targets and cups as one node each (scene.ArmRow): instance i is arm i's,
    where its snapshot has it plus the arm's place in the row; a cup shows only on an arm whose task has an
    orientation, at 0.05 m along its hand's z axis, and its goal frame 0.12 m above the hand."""
    import viser

    from opspace_lab.server.scene import ArmRow

    lab, _ = _sides(tmp_path, (1, 5, 6))
    lab.arms[1].set_task("figure8_orient_slow")  # one arm of three with an orientation task
    lab.tick(300)
    server = viser.ViserServer(host="127.0.0.1", port=0)
    try:
        row = ArmRow(server, [a.runner.sim for a in lab.arms], [1, 5, 6])
        snaps = lab.snapshot().arms
        row.update(snaps)
        for i, (scene, s) in enumerate(zip(row.arms, snaps)):
            np.testing.assert_allclose(row.hands.batched_positions[i], s.hand + scene.offset, atol=1e-6)
            np.testing.assert_allclose(np.abs(row.hands.batched_wxyzs[i] @ s.hand_quat), 1.0, atol=1e-6)
            np.testing.assert_allclose(row.targets.batched_positions[i], s.target + scene.offset, atol=1e-6)
        assert row.cups.visible and row.cup_goals.visible
        np.testing.assert_array_equal(row.cups.batched_scales, [0.0, 1.0, 0.0])
        s, o = snaps[1], row.arms[1].offset
        hand_z = lab.arms[1].runner.sim.hand_xmat.reshape(3, 3)[:, 2]  # MuJoCo's, at the snapshot's step
        np.testing.assert_allclose(row.cups.batched_positions[1], s.hand + o + 0.05 * hand_z, atol=1e-6)
        np.testing.assert_allclose(row.cup_goals.batched_positions[1], s.hand + o + (0, 0, 0.12), atol=1e-6)
        assert row.arms[1].cup_label.visible and not row.arms[0].cup_label.visible
        lab.arms[1].set_task("figure8_slow")
        lab.tick(10)
        row.update(lab.snapshot().arms)
        assert not row.cups.visible and not row.cup_goals.visible
    finally:
        server.stop()
        lab.stop()


def test_the_task_menu_shows_a_task_the_lab_set_itself(tmp_path):
    """A task set by the lab, not by this page's menu (a lesson's step, another page): the menu follows, as the
    controller's does."""
    from opspace_lab.server import serve, shutdown
    from tests.support import free_port as _free_port

    app, lab, server = serve("127.0.0.1", _free_port(), recordings=None, block=False, controllers=["1", "5"])
    try:
        assert wait_for(lambda: app.task.value == "figure8_slow")
        lab.post(commands.SetTask("star_slow_high"))
        assert wait_for(lambda: app.task.value == "star_slow_high")
        assert wait_for(lambda: [a.settings.task for a in lab.arms] == ["star_slow_high"] * 2)
    finally:
        shutdown(app, lab, server)
