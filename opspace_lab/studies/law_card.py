"""`opspace-lab check-law FILE.py:ClassName`: a report card of your own law from the paper's own properties, each
PASS or FAIL with its number, all on the `ideal` preset (the law's model is the plant's own):

    finite torques    at the lab's start state and at seeded random states: 7 finite numbers each
    holds at rest     the `hold` task for HOLD_SECONDS: the hand ends within HOLD_LIMIT of its start, at rest
    tracks            figure8_slow's RMS position error (Table 1's measure) within TRACK_LIMIT, the best of the
                      paper's eight on the robot
    survives the push the push test's elbow push (Extension 5, studies.push): no divergence, and the elbow comes
                      back (within 10 % of its peak displacement) before the run ends
    bumpless start    restarted from the lab's state mid-figure (reset(s), as a fork or a switch in the lab starts
                      it), its first torque is the running law's within BUMP_LIMIT
    null space        for a law that claims one (`null_space`): "projected" (eq. (46)'s (I - J^+ J): the
                      null-space goal's torque exerts no task force, J^+T dtau = 0; eq. (48)'s interference
                      J M^-1 dtau reported) or "consistent" (eqs. (55), (60), (64): J M^-1 dtau = 0)
    deadline          every answer of a tracking run within the guest's deadline (control.guest: the live lab
                      replaces a law that misses it); its round trip's median and maximum
    real time         a closed-loop step's wall time against the 1080 Hz tick (a benchmark: shown, not graded)

The law runs in a guest process (control.guest), as everywhere: a law that raises, returns a NaN, exits (SystemExit,
KeyboardInterrupt, os._exit), hangs or misses its deadline fails the checks that reach it, with the message naming
the step and the cause (control.external.LawError), and a check never waits on it longer than its deadline."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TypedDict

import numpy as np

from ..control.external import LawError, LawSpec, gains_for, load_law
from ..control.law_state import ExternalController
from ..control.tasks import get_task
from ..model.dynamics import controller_model
from ..model.robot import load_robot
from ..plant.presets import get_preset
from ..run.experiment import run_experiment
from ..run.runner import Runner, StepLog
from .bench import PAPER_TABLE1
from .push import PUSH, push_metrics

HOLD_SECONDS, HOLD_LIMIT, HOLD_SPEED = 3.0, 1e-3, 1e-3  # [s], [m], [m/s] where the hand ends, how fast it moves
TRACK_TASK = "figure8_slow"
TRACK_LIMIT = min(PAPER_TABLE1[TRACK_TASK].values())  # [m] 8.0 mm: controller 5 on the robot, Table 1
BUMP_AT, BUMP_LIMIT = 3.0, 0.5  # [s] into figure8_slow; [N m], the live lab's TAU_JUMP_LIMIT for a switch
NULL_STATES, NULL_SHIFT, NULL_TOL = 20, 0.3, 1e-6  # states, q_rest shift [rad], numerical zero of a ratio
RANDOM_STATES = 16
TICK = 1.0 / 1080.0  # [s] the control period at 1080 Hz


@dataclass
class Check:
    """One line of the card: passed True / False, or None where nothing is claimed (shown, not graded)."""

    name: str
    passed: bool | None
    value: str


def _fresh(spec: LawSpec, setting: str = "high"):
    robot = load_robot()
    return robot, ExternalController(spec, controller_model(robot), gains_for(spec, setting, robot))


def finite_torques(spec: LawSpec) -> Check:
    """The lab's start state (default posture at rest, the target at the hand) and seeded random states, with a
    position target (m = 3) and an orientation one (m = 6)."""
    name = "finite torques of the right shape"
    robot, ctrl = _fresh(spec)
    rng = np.random.default_rng(0)
    q0, p0 = robot.q_default, ctrl.model.terms(robot.q_default, np.zeros(robot.n))
    states = [(q0, np.zeros(robot.n))] + [(q0 + rng.normal(0, 0.3, robot.n), rng.normal(0, 1.0, robot.n))
                                          for _ in range(RANDOM_STATES)]
    top = 0.0
    for i, (q, qd) in enumerate(states):
        for m in (3, 6):
            x_d = np.concatenate([p0.p + (0.02 * rng.normal(size=3) if i else 0.0), np.zeros(6), p0.quat,
                                  np.zeros(6)])
            ctrl.reset(q, qd)
            try:
                tau = ctrl.command(q, qd, x_d, m, TICK)
            except LawError as err:
                return Check(name, False, f"state {i} of {len(states)} (m = {m}): {err}")
            top = max(top, float(np.abs(tau).max()))
    return Check(name, True, f"{2 * len(states)} calls (the start state, {RANDOM_STATES} random; m = 3 and 6): "
                             f"shape ({robot.n},), |tau| <= {top:.1f} N m")


def holds(spec: LawSpec) -> Check:
    """The `hold` task from the default posture at rest: where the hand ends after HOLD_SECONDS, and how fast it
    still moves (the null space may move the posture on the way: 1, 2 and 5 take the hand 2-4 mm off and back)."""
    name = "holds the arm at rest against gravity"
    res = run_experiment("hold", controller=spec, duration=HOLD_SECONDS)
    if res.diverged:
        return Check(name, False, f"diverged: {res.message}")
    err = res.position_error
    speed = float(np.linalg.norm(res.p[-1] - res.p[-2]) / (res.t[-1] - res.t[-2]))
    ok = err[-1] <= HOLD_LIMIT and speed <= HOLD_SPEED
    return Check(name, bool(ok), f"after {HOLD_SECONDS:g} s the hand is {1e3 * err[-1]:.3f} mm off its start, moving "
                                 f"{1e3 * speed:.3f} mm/s (limits {1e3 * HOLD_LIMIT:g} mm, {1e3 * HOLD_SPEED:g} mm/s; "
                                 f"at most {1e3 * err.max():.2f} mm off on the way)")


def tracks_and_push(spec: LawSpec) -> list[Check]:
    """figure8_slow with and without the push test's push: its RMS, and the push's measures."""
    free = run_experiment(TRACK_TASK, controller=spec)
    name = f"tracks {TRACK_TASK} in ideal (RMS)"
    limit = f"limit {1e3 * TRACK_LIMIT:.1f} mm: the best of the eight on the robot, Table 1"
    if free.diverged:
        track = Check(name, False, f"diverged: {free.message}")
    else:
        track = Check(name, free.rms_position <= TRACK_LIMIT, f"{1e3 * free.rms_position:.2f} mm ({limit})")
    name = "survives the elbow push"
    pushed = run_experiment(TRACK_TASK, controller=spec, push=PUSH)
    if free.diverged or pushed.diverged:
        return [track, Check(name, False, f"diverged: {(pushed if pushed.diverged else free).message}")]
    r = push_metrics(free, pushed, PUSH, spec)
    back = np.isfinite(r["recovery_s"])
    text = (f"{PUSH.force[0]:g} N at the elbow for {PUSH.duration:g} s: elbow {1e3 * r['peak_elbow_m']:.1f} mm, hand "
            f"{1e3 * r['peak_hand_m']:.1f} mm; the elbow " + (f"back in {r['recovery_s']:.2f} s" if back else
                                                              "does not come back (no posture control?)"))
    return [track, Check(name, bool(back), text)]


class _Seen(TypedDict, total=False):
    """What the running law was given at its last call, and its torque (bumpless)."""

    q: np.ndarray
    qd: np.ndarray
    x_d: np.ndarray
    dt: float
    tau: np.ndarray


def bumpless(spec: LawSpec) -> Check:
    """The running law's torque at BUMP_AT against a fresh instance's first, reset at that step's state."""
    name = "bumpless start from the lab's state"
    robot, fresh = _fresh(spec)
    task = get_task(TRACK_TASK)
    runner = Runner(robot, get_preset("ideal"), spec, gains_for(spec, task.setting, robot), task)
    seen: _Seen = {}
    running = runner.ctrl.command

    def spy(q, qd, x_d, m, dt):  # what the running law is given and returns
        seen.update(q=q.copy(), qd=qd.copy(), x_d=x_d.copy(), dt=dt, tau=running(q, qd, x_d, m, dt))
        return seen["tau"]

    runner.ctrl.command = spy
    k_at = int(round(BUMP_AT / runner.sim.dt))
    log = StepLog(1, robot.n)
    for _ in range(k_at + 1):
        bad, message = runner.step(log, 0)
        if bad:
            return Check(name, False, f"diverged before t = {BUMP_AT:g} s: {message}")
    fresh.clock = lambda: k_at * runner.sim.dt
    fresh.reset(seen["q"], seen["qd"])
    try:
        first = fresh.command(seen["q"], seen["qd"], seen["x_d"], task.m, seen["dt"])
    except LawError as err:
        return Check(name, False, str(err))
    jump = float(np.abs(first - seen["tau"]).max())
    return Check(name, jump <= BUMP_LIMIT, f"restarted at t = {BUMP_AT:g} s of {TRACK_TASK}: its first torque "
                                           f"{jump:.3g} N m from the running law's (limit {BUMP_LIMIT:g} N m)")


def null_space(spec: LawSpec) -> Check:
    """The null-space goal moved (q_rest + a seeded shift, and eq. (9)'s gradient with it) at states of the
    tracking run: dtau, the torque it changes; its task force J^+T dtau and its task acceleration J M^-1 dtau
    (eq. (48)'s right-hand side), each relative to its largest possible size (ratios in [0, 1])."""
    claim = load_law(spec).null_space
    name = f"null space ({claim or 'not claimed'}), eq. (48)-type interference"
    robot, ctrl = _fresh(spec)
    task = get_task(TRACK_TASK)
    res = run_experiment(TRACK_TASK, controller=spec, duration=NULL_STATES * 0.4)
    rows = np.linspace(0, len(res.t) - 1, NULL_STATES).astype(int)
    center, quat0 = np.array(res.settings["task_center"]), np.array(res.settings["task_quat0"])
    rng = np.random.default_rng(1)
    moved, force, accel = [], [], []
    try:
        for i in rows:
            q, qd = res.q[i], res.qd[i]
            x_d = task.target(float(res.t[i]), center, quat0).vector()
            s1 = ctrl.state(q, qd, x_d, task.m, TICK)
            s2 = ctrl.state(q, qd, x_d, task.m, TICK)
            s2.gains = ctrl.gains.replace(q_rest=ctrl.gains.q_rest + NULL_SHIFT * rng.choice((-1.0, 1.0), robot.n))
            s2.null_cost_grad = s2.gains.Kw * (q - s2.gains.q_rest)  # eq. (9)
            ctrl.reset(q, qd)
            tau1 = ctrl.call(s1)
            ctrl.reset(q, qd)
            dtau = ctrl.call(s2) - tau1
            J = s1.J[:task.m]
            qdd = np.linalg.solve(s1.M, dtau)
            Jp = np.linalg.pinv(J)
            moved.append(np.linalg.norm(dtau))
            force.append(np.linalg.norm(Jp.T @ dtau) / max(float(np.linalg.norm(Jp, 2) * np.linalg.norm(dtau)), 1e-300))
            accel.append(np.linalg.norm(J @ qdd) / max(float(np.linalg.norm(J, 2) * np.linalg.norm(qdd)), 1e-300))
    except LawError as err:
        return Check(name, False if claim else None, str(err))
    acts, f, a = min(moved) > 1e-9, max(force), max(accel)
    text = (f"at {NULL_STATES} states, q_rest moved {NULL_SHIFT:g} rad: |dtau| >= {min(moved):.3g} N m; task force "
            f"ratio {f:.2g}, task acceleration ratio {a:.2g} (J M^-1 dtau, eq. (48))" if acts else
            f"at {NULL_STATES} states, q_rest moved {NULL_SHIFT:g} rad: the torque does not change (no null-space "
            "command: nothing holds the posture, eq. (9)'s goal is not used)")
    if claim == "projected":
        return Check(name, bool(acts and f <= NULL_TOL), text)
    if claim == "consistent":
        return Check(name, bool(acts and a <= NULL_TOL), text)
    return Check(name, None, text)


def real_time(spec: LawSpec, steps: int = 2000) -> list[Check]:
    """`steps` closed-loop steps (Runner.step: sensing, the model's pass, the law in its guest, the plant): every
    answer within the guest's deadline (graded: the live lab replaces a law that misses it), and the median step
    against the 1080 Hz tick (shown)."""
    task = get_task(TRACK_TASK)
    robot = load_robot()
    runner = Runner(robot, get_preset("ideal"), spec, gains_for(spec, task.setting, robot), task)
    guest, deadline = runner.ctrl.guest, runner.ctrl.guest.limits.deadline
    log = StepLog(steps, robot.n)
    times, answers = np.empty(steps), np.zeros(steps)
    name = f"answers within its deadline ({1e3 * deadline:g} ms a control step)"
    for k in range(steps):
        t0 = time.perf_counter()
        bad, message = runner.step(log, k)
        times[k], answers[k] = time.perf_counter() - t0, guest.elapsed
        if bad:
            return [Check(name, False, message), Check("runs in real time at 1080 Hz", None, "(did not run)")]
    runner.ctrl.close()
    step = float(np.median(times))
    fits = "fits" if step <= TICK else "does NOT fit"
    return [Check(name, True, f"{steps} steps: its round trip median {1e6 * np.median(answers):.0f} us, at most "
                              f"{1e6 * answers.max():.0f} us"),
            Check("runs in real time at 1080 Hz", None, f"a closed-loop step {1e6 * step:.0f} us {fits} in the "
                                                        f"{1e6 * TICK:.0f} us tick (measured on this machine, now: "
                                                        "shown, not graded)")]


def card(spec: LawSpec) -> list[Check]:
    """Every check of the card, in its order."""
    return [finite_torques(spec), holds(spec), *tracks_and_push(spec), bumpless(spec), null_space(spec),
            *real_time(spec)]


def card_text(spec: LawSpec, checks: list[Check]) -> str:
    info = load_law(spec)
    head = (f"check-law {spec}: gains of controller {info.gains_from}, null space "
            f"{info.null_space or 'not claimed'}; preset ideal; run in a guest process")
    lines = [head] + [f"  {'----' if c.passed is None else ('PASS' if c.passed else 'FAIL')}  {c.name}: {c.value}"
                      for c in checks]
    graded = [c for c in checks if c.passed is not None]
    lines.append(f"{sum(bool(c.passed) for c in graded)} of {len(graded)} passed")
    return "\n".join(lines)
