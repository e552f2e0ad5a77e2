"""The physics views on the headless Lab (live/twin.py, live/physics.py): a ghost twin per arm that only a push or
a drag separates from its arm, reset with its arm, never dragged; the snapshot's inertia ellipsoid and controller
5's leak only while their checkbox is on, from the controller's own model (not the plant's)."""

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.control import inertia as I
from opspace_lab.live import commands
from opspace_lab.live.lab import Lab
from tests.support import Clock, mujoco_m_j

QUIET = 1e-9  # [m] the most an unpushed arm may be from its twin: one run, step for step (measured: 0.0)


def _lab(controllers=(1, 5, 6), preset=None):
    lab = Lab(osl.load_robot(), controllers, recordings=None, clock=Clock())
    if preset is not None:
        lab.post(commands.SetPreset(preset))
        lab.tick(1)
        assert lab.snapshot().arms[0].status.preset == preset
    return lab


def _run(lab, seconds: float) -> None:
    for _ in range(int(round(seconds * 30))):  # a plot sample (36 steps) a tick
        lab.tick(36)


def _gap(arm) -> float:
    """|elbow - twin's elbow| [m] read off the two plants."""
    return float(np.linalg.norm(arm.runner.sim.elbow_position() - arm.twin.runner.sim.elbow_position()))


def test_off_by_default_and_off_costs_nothing():
    """No twin, no ellipsoid, no arrow in a new lab's snapshots, and no twin stepped."""
    lab = _lab()
    _run(lab, 0.5)
    for a, s in zip(lab.arms, lab.snapshot().arms):
        assert a.twin is None
        assert all(getattr(s, f) is None for f in ("twin_xpos", "twin_xquat", "twin_gap", "inertia",
                                                  "inertia_axes", "leak"))


def test_a_push_moves_the_arm_away_from_its_twin_and_without_one_the_gap_stays_zero():
    """Twin on from the start (ideal): 3 s unpushed, every arm within QUIET of its twin, the elbow plot's gap 0;
    the elbow push at 3 s: under 5 the gap peaks over 10 mm, the plotted gap equals the plants' distance, and the
    twin itself was never pushed."""
    lab = _lab()
    lab.post(commands.ShowPhysics("twin", True))
    _run(lab, 3.0)
    for a, s in zip(lab.arms, lab.snapshot().arms):
        assert _gap(a) < QUIET and s.twin_gap.shape[1] >= 80 and np.abs(s.twin_gap[1]).max() < QUIET
        assert a.twin.runner.k == a.runner.k
    lab.post(commands.Push(arm=commands.EVERY_ARM))
    peak = np.zeros(len(lab.arms))
    for _ in range(45):
        lab.tick(36)
        peak = np.maximum(peak, [_gap(a) for a in lab.arms])
        assert not any(a.twin.runner.sim.push_active for a in lab.arms)
    snaps = lab.snapshot().arms
    for s, p in zip(snaps, peak):
        assert np.array_equal(s.twin_gap[0], s.history.t[-s.twin_gap.shape[1]:])  # the plots' own sample times
        assert s.twin_gap[1].max() == pytest.approx(p, rel=0.05)  # the plants' distance, read once a tick
        assert s.twin_xpos.shape == s.xpos.shape and not np.allclose(s.twin_xpos, s.xpos)
    assert peak[1] > 0.010  # controller 5: its compliant null space gives way (docs/lab.md: 28.6 mm peak)


def test_a_twin_turned_on_mid_run_is_a_fork_of_its_arm_even_under_sarcos():
    """Turned on at 2 s under sarcos (noise, delay, filters, actuator lag): 2 s later every arm is within QUIET of
    its twin (its delay line, sensors, noise stream and law state were forked with it); off drops it."""
    lab = _lab(controllers=(1, 3, 5, 8), preset="sarcos")
    _run(lab, 2.0)
    lab.post(commands.ShowPhysics("twin", True))
    _run(lab, 2.0)
    for a in lab.arms:
        assert a.twin is not None and _gap(a) < QUIET and a.twin.forks == 0
    lab.post(commands.ShowPhysics("twin", False))
    lab.tick(36)
    assert all(a.twin is None for a in lab.arms) and lab.snapshot().arms[0].twin_gap is None


def test_the_twin_follows_its_arms_switches_and_is_reset_with_it():
    """A controller switch and a gain change reach the twin in the same call (it stays within QUIET); a reset, a
    restart after divergence and a new row of arms (a lesson's step) make the twin anew at its arm's state."""
    lab = _lab()
    lab.post(commands.ShowPhysics("twin", True))
    _run(lab, 1.0)
    lab.post(commands.SetController(6, arm=1))
    lab.post(commands.SetGain("Kp", 30.0, arm=0))
    _run(lab, 1.0)
    assert lab.arms[1].twin.runner.controller == 6 and lab.arms[0].twin.runner.gains.Kp[0] == 30.0
    assert all(_gap(a) < QUIET for a in lab.arms)
    lab.post(commands.Push(arm=commands.EVERY_ARM))
    _run(lab, 0.5)
    assert _gap(lab.arms[1]) > 1e-3
    old = lab.arms[1].twin
    lab.arms[1].restart_after_divergence("a test's divergence")
    a = lab.arms[1]
    assert a.twin is not old and a.twin.runner.k == a.runner.k and _gap(a) < QUIET
    lab.clock.t += 1.0  # past the rebuild interval
    lab.post(commands.Reset())
    lab.tick(1)
    assert all(a.twin.runner.k == a.runner.k and _gap(a) < QUIET for a in lab.arms)
    lab.set_arms((2, 5), lab.arms[0].settings)  # what a lesson's step does
    _run(lab, 0.5)
    assert len(lab.arms) == 2 and all(a.twin is not None and _gap(a) < QUIET for a in lab.arms)


def test_a_drag_is_never_mirrored_to_a_twin():
    """A mirrored drag pulls every arm; no twin feels it, and the arms move away from their twins."""
    lab = _lab()
    lab.post(commands.ShowPhysics("twin", True))
    _run(lab, 0.5)
    elbow = lab.arms[0].runner.sim.elbow_position()
    lab.post(commands.DragStart(1, "R_EB", tuple(elbow), tuple(elbow + (0.0, 0.1, 0.0)), 0))
    _run(lab, 0.5)
    assert all(a.runner.sim.push_active and not a.twin.runner.sim.push_active for a in lab.arms)
    assert all(_gap(a) > 1e-3 for a in lab.arms)
    lab.post(commands.DragEnd(1))
    lab.tick(36)


def _plant_lambda(sim) -> np.ndarray:
    """The plant's own Lambda (position part) from MuJoCo: mj_fullM and mj_jacSite at its present state."""
    M, J = mujoco_m_j(sim.model, sim.data, sim.site_id)
    return np.linalg.inv(J[:3] @ np.linalg.solve(M, J[:3].T))


def test_the_ellipsoid_and_the_leak_are_carried_only_while_on_and_from_the_controllers_model():
    """Inertia on: every arm's snapshot has Lambda's principal values and axes, equal (ideal: the model is exact)
    to MuJoCo's plant's Lambda within 1e-6; with the model 20 % wrong they are the controller's model's, not the
    plant's. Leak on: only the arm of controller 5 carries it, and it equals eq. (48) at the plant's state. Off:
    neither."""
    lab = _lab()
    lab.post(commands.ShowPhysics("inertia", True))
    _run(lab, 1.0)
    for a, s in zip(lab.arms, lab.snapshot().arms):
        assert s.leak is None and s.twin_xpos is None
        L = s.inertia_axes @ np.diag(s.inertia) @ s.inertia_axes.T
        assert np.allclose(L, _plant_lambda(a.runner.sim), rtol=1e-6, atol=1e-6)
    lab.post(commands.ShowPhysics("leak", True))
    _run(lab, 0.5)
    snaps = lab.snapshot().arms
    assert [s.leak is not None for s in snaps] == [False, True, False]
    five = lab.arms[1].runner
    q, qd, g = five.sim.q(), five.sim.qd(), five.gains
    M, J = I.HandModel(five.model.model, five.model.frame_id).terms(q)
    want = I.leak(M, J[:3], I.null_command(q, qd, g.Kqd, g.alpha, g.Kw, g.q_rest))
    assert np.allclose(snaps[1].leak, want) and np.linalg.norm(want) > 1e-3
    lab.clock.t += 1.0
    lab.post(commands.SetKnob("model_error", 0.2))
    lab.tick(1)
    _run(lab, 0.5)
    a, s = lab.arms[0], lab.snapshot().arms[0]
    L = s.inertia_axes @ np.diag(s.inertia) @ s.inertia_axes.T
    M, J = I.HandModel(a.runner.model.model, a.runner.model.frame_id).terms(a.runner.sim.q())
    assert np.allclose(L, I.task_inertia(M, J[:3]))
    assert np.abs(L - _plant_lambda(a.runner.sim)).max() > 0.01 * np.abs(L).max()  # not the plant's
    for what in ("inertia", "leak"):
        lab.post(commands.ShowPhysics(what, False))
    lab.tick(36)
    assert all(s.inertia is None and s.leak is None for s in lab.snapshot().arms)


def test_show_physics_refuses_an_unknown_view():
    lab = _lab(controllers=(5,))
    lab.post(commands.ShowPhysics("gravity", True))
    lab.tick(1)
    assert "physics view 'gravity': allowed twin, inertia, leak" in lab.messages[-1]


def test_a_singular_jacobian_shows_no_ellipsoid_and_the_lab_goes_on():
    """Where J loses rank (Lambda unbounded), the snapshot carries no ellipsoid or leak rather than failing the tick:
    the observer's model pass returning a rank-2 J gives None for both, and the next ticks run."""
    lab = _lab(controllers=(5,))
    for what in ("inertia", "leak"):
        lab.post(commands.ShowPhysics(what, True))
    _run(lab, 0.2)
    arm = lab.arms[0]
    assert lab.snapshot().arms[0].inertia is not None
    hand = arm.observer._hand
    terms = hand.terms

    def singular(q):
        M, J = terms(q)
        J[2] = J[0]  # two equal rows: J J^T and J M^-1 J^T singular
        return M, J

    hand.terms = singular
    seen = arm.observer.observe(arm.runner, lab.shown)
    assert seen.inertia is None and seen.axes is None and seen.leak is None
    t = lab.t
    _run(lab, 0.2)
    assert lab.t > t and lab.snapshot().arms[0].inertia is None and not lab.messages
