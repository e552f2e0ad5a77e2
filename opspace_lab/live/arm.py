"""One arm of the live lab: its plant and controller (a run.Runner), its ring log, what the commands do to it, what
happens when its law diverges, and the snapshot the page draws it from.

Controller, gain-setting and task changes are bumpless (the run goes on, a new recording segment starts from the
current state); a change of preset, model or knob rebuilds the plant, and a reset starts over at the default
posture. A rebuild that fails (a value the plant cannot take, a parameter file gone) keeps the previous run and
its recording going, and says why. Only the simulation thread calls an Arm.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..control.external import gains_for
from ..control.gains import Gains
from ..control.guest import GuestFailure
from ..control.law_state import ExternalController
from ..control.tasks import get_task
from ..model.robot import Robot
from ..plant.presets import PUSH, get_preset
from ..run.runner import Runner, StepLog
from .commands import MAX_DRAG_REACH, drag_point_ok
from .drags import PULL_GRACE, far_text
from .laws import FALLBACK, LawTable, display, is_law
from .physics import Observer, Shown
from .scoring import CycleScore, PlotHistory
from .session import ArmRecording, Session
from .status import ArmStatus, Snapshot
from .twin import Twin

RING = 8192  # rows of the run's log kept for the recorder (7.6 s at 1080 Hz; sent every 1 s, SEND_PERIOD)
SCORE_ROWS = 108  # log rows between two updates of the leaderboard (0.1 s)
DIVERGE_AGAIN = 2.0  # [s] of sim time: an arm that diverges this soon after its divergence reset asks the lab for
#                      its defaults (the gains were not it: the plant or the model is)
SETTINGS = ("high", "low")
SHOWN_GAINS = ("Kp", "Kd", "Ko", "Ka", "alpha")  # the panel's sliders (first value of a vector gain)
SLOW_SHARE = 1.0  # a law's guest taking longer than real time over a window of steps is replaced (live)


@dataclass
class ArmSettings:
    """What the GUI controls of one arm. Gain overrides apply on top of the paper's gains at `setting`."""

    controller: int | str = 5  # 1-8, or a loaded law's tag "law:ClassName" (laws.LawTable)
    task: str = "figure8_slow"
    preset: str = "ideal"
    params: str | None = None  # None: the preset's model
    setting: str = "high"
    gain_overrides: dict[str, float] = field(default_factory=dict)  # gain name (or Kqd_scale) -> value
    knobs: dict[str, object] = field(default_factory=dict)  # plant.knobs.Knobs field -> value
    drag_stiffness: float = 300.0  # [N/m]
    drag_max_force: float = 40.0  # [N]
    c1_anchored: bool = False  # controller 1's reference restarted at the measured q each tick
    #                            (Preset.anchored_reference)


class Arm:
    def __init__(self, robot: Robot, index: int, settings: ArmSettings, session: Session, record: bool, clock,
                 notify, laws: LawTable | None = None, shown: Shown | None = None):
        """index: 0-based, in the lab's row; notify(text): the lab's notice; clock: the lab's wall clock; laws:
        the laws the operator loaded (serve --law), which settings.controller may name by tag; shown: the lab's
        physics views (live/physics.py), shared by its arms."""
        self.robot, self.index, self.settings, self.clock, self._notify = robot, index, settings, clock, notify
        self.shown, self.observer = shown or Shown(), Observer()
        self.twin: Twin | None = None  # the ghost twin while Shown.twin is on (a built-in law's arm)
        self.laws = laws or LawTable()
        self.initial_controller = settings.controller
        self.events: list[tuple[float, str]] = []  # what the current run's recording was told (tests read it)
        self.runs = 0
        self.drag_owner: int | None = None
        self.replaced: int | str | None = None  # the law FALLBACK replaced (replace_law): a rebuild restores it
        self.recording = ArmRecording(session, self, record)
        self.new_run("start")

    @property
    def label(self) -> str:
        return display(self.settings.controller).replace("_", " ")

    def notify(self, text: str) -> None:
        self._notify(text)

    def event(self, text: str, level: str = "INFO") -> None:
        self.events.append((self.runner.t, text))
        self.recording.event(self.runner.t, text, level)

    # -- runs -------------------------------------------------------------------------------------------------
    def gains(self, controller):
        """The paper's gains at the current setting, with the GUI's overrides (Kqd_scale scales the paper's Kqd)."""
        g = gains_for(self.laws.key(controller), self.settings.setting, self.robot)
        over = dict(self.settings.gain_overrides)
        if "Kqd_scale" in over:
            over["Kqd"] = g.Kqd * over.pop("Kqd_scale")
        return g.replace(**over) if over else g

    def _runner(self, at: tuple[float, float] | None) -> Runner:
        s = self.settings
        preset = replace(get_preset(s.preset).with_knobs(**s.knobs), anchored_reference=s.c1_anchored)
        runner = Runner(self.robot, preset, self.laws.key(s.controller),
                        self.gains(s.controller), get_task(s.task), s.params)
        if at is not None:
            runner.start_at(self.robot.q_default, np.zeros(self.robot.n), *at)
        return runner

    def new_run(self, reason: str, at: tuple[float, float] | None = None) -> None:
        """The plant and controller built from the settings, at the default posture; a new recording segment.
        at: (sim time, task start) to begin at instead of 0 (an arm restarting on the lab's clock)."""
        runner = self._runner(at)  # raises before anything of the present run is touched
        self.recording.close(f"end: {reason}")  # the previous run, with its own log
        self.runner = runner
        self.twin = Twin(self._runner(at)) if self._twinned() else None  # one run with its arm's, step for step
        self.log, self.wall = StepLog(RING, self.robot.n), np.zeros(RING)
        self.saturated = 0
        self.plots = PlotHistory()
        self.score = CycleScore(runner.k)
        self.path = self._task_path()
        self.drag_owner = None
        self._pulled_until = -1.0  # [s] sim time until which the arm counts as pulled (step)
        self._shown: tuple[Gains, dict[str, float]] | None = None  # the panel's values of Gains: _shown_gains
        self.runs += 1
        self.events = []
        self.started = runner.t
        self._after_divergence = reason == "reset after divergence"
        if self.recording.on:
            self.recording.open(reason)
        s = self.settings
        self.event(f"{reason}: {get_task(s.task).label} under controller {self.laws.title(s.controller)}, "
                   f"preset {s.preset}")

    def _task_path(self) -> np.ndarray:
        r = self.runner
        T = r.task.duration if r.task.loop or r.task.name == "step" else max(r.task.duration, 8.0)
        return r.center + np.array([r.task.offset(t)[0] for t in np.arange(0.0, T, 0.02)])

    def rebuild(self, reason: str, preset: str | None = None, params=..., knob: tuple | None = None,
                c1_anchored: bool | None = None) -> None:
        """A new plant from changed settings (or the same, for a reset), at t = 0; if it cannot be built, the
        settings and the run stay as they were and the error says why."""
        s, old = self.settings, replace(self.settings, knobs=dict(self.settings.knobs))
        if self.replaced is not None:  # a fresh guest for the law FALLBACK stood in for
            s.controller, self.replaced = self.replaced, None
        if preset is not None:
            s.preset = preset
        if params is not ...:
            s.params = params
        if knob is not None:
            s.knobs[knob[0]] = knob[1]
        if c1_anchored is not None:
            s.c1_anchored = c1_anchored
        try:
            self.new_run(reason)
        except Exception as err:
            self.settings = old
            raise ValueError(f"{reason}: {err}; the run goes on as it was") from err

    # -- commands (commands.py) -------------------------------------------------------------------------------
    def set_controller(self, key) -> None:
        """A switch starts from the paper's gains of the new controller (a number, or a loaded law's tag)."""
        c = self.laws.choose(key)
        s = self.settings
        s.controller, s.gain_overrides, self.replaced = c, {}, None
        self._set_law(self.laws.key(c), self.gains(c))
        self._bumpless(f"controller -> {c}", f"controller -> {self.laws.title(c)}")

    def set_setting(self, setting: str) -> None:
        if setting not in SETTINGS:
            raise ValueError(f"unknown gain setting {setting!r}; allowed: {', '.join(SETTINGS)}")
        s = self.settings
        s.setting, s.gain_overrides = setting, {}
        self._set_law(self.laws.key(s.controller), self.gains(s.controller))
        self._bumpless(f"gain setting -> {setting}")

    def set_gain(self, name: str, value: float) -> None:
        s = self.settings
        old, s.gain_overrides = s.gain_overrides, dict(s.gain_overrides, **{name: value})
        try:
            gains = self.gains(s.controller)  # validates (Gains raises on NaN or negative values)
        except (ValueError, TypeError) as err:
            s.gain_overrides = old
            raise ValueError(str(err)) from None
        self._set_law(self.laws.key(s.controller), gains)
        self.plots.elbow.changed()
        self.event(f"gain {name} -> {value}")

    def set_task(self, name: str) -> None:
        task = get_task(name)
        s = self.settings
        s.task, s.gain_overrides = task.name, {}
        s.setting = task.setting if task.name != "hold" else s.setting
        self._set_law(self.laws.key(s.controller), self.gains(s.controller))
        self.runner.set_task(task)
        if self.twin is not None:
            self.twin.runner.set_task(task)
        self.plots.clear_trace()  # the previous task's trace goes with it
        self.path = self._task_path()
        self._bumpless(f"task -> {task.name}")

    def _set_law(self, key, gains: Gains) -> None:
        """A bumpless switch of law or gains, on the arm and, in the same call, its twin (which goes on unpushed)."""
        self.runner.set_controller(key, gains)
        if self.twin is not None:
            self.twin.runner.set_controller(key, gains)
        self._twin_for_law()

    def _twinned(self) -> bool:
        """Whether the arm has a twin: while Shown.twin is on, under a built-in law (an own law's guest is a process
        of its own: no second one is started for a twin)."""
        return self.shown.twin and isinstance(self.settings.controller, int)

    def _twin_for_law(self) -> None:
        """A twin forked from the arm's present state where it should have one and has none (the checkbox turned
        on, a switch from an own law to a built-in), none where it should not."""
        if not self._twinned():
            self.twin = None
        elif self.twin is None:
            self.twin = Twin(self._runner(None))
            self.twin.fork(self.runner)

    def shown_changed(self) -> None:
        """A physics checkbox changed (ShowPhysics): the twin made or dropped."""
        self._twin_for_law()

    def _bumpless(self, reason: str, text: str | None = None) -> None:
        """After a bumpless change: the leaderboard starts over, a new segment from here, the elbow's push
        measurement ends (the unpushed motion changes: scoring.PushDisplacement)."""
        self.score.restart(self.runner.k)
        self.plots.elbow.changed()
        self.recording.roll(reason)
        self.event(text or reason)

    def push(self) -> None:
        self.runner.push = replace(PUSH, start=self.runner.t)
        self.event(f"push start: {PUSH.force} N at {PUSH.body} for {PUSH.duration} s")

    def drag_start(self, client: int, body: str, grab, pointer) -> None:
        sim, s = self.runner.sim, self.settings
        if body not in sim.body_names:
            raise ValueError(f"drag on {body!r}: not one of the arm's links ({', '.join(sim.body_names)})")
        if not (drag_point_ok(grab) and drag_point_ok(pointer)):
            raise ValueError(f"drag positions must be finite and within {MAX_DRAG_REACH:g} m of the base")
        b = sim.model.body(body).id
        local = sim.data.xmat[b].reshape(3, 3).T @ (np.asarray(grab, float) - sim.data.xpos[b])
        c = 2.0 * np.sqrt(s.drag_stiffness * 1.0)  # damping of a critically damped 1 kg point [N s/m]
        sim.set_spring(body, local, pointer, s.drag_stiffness, c, s.drag_max_force)
        self.drag_owner = client
        self.event(f"drag start: {body} at ({local[0]:.3f}, {local[1]:.3f}, {local[2]:.3f}) m in its frame, "
                   f"by client {client}")

    def drag_update(self, client: int, pointer) -> None:
        if client == self.drag_owner:
            if not drag_point_ok(pointer):
                raise ValueError(f"drag pointer must be finite and within {MAX_DRAG_REACH:g} m of the base")
            self.runner.sim.move_spring(pointer)

    def drag_end(self, client: int, why: str) -> None:
        if client == self.drag_owner:
            self.runner.sim.clear_push()
            self.drag_owner = None
            self.event(f"drag end ({why})")

    def mirror_push(self, body: str, local, force) -> None:
        """The same force as the dragged arm's, at the same point of the same link (a mirrored drag)."""
        self.runner.sim.set_push(body, local, force)

    def end_mirror(self, text: str) -> None:
        self.runner.sim.clear_push()
        self.event(text)

    # -- the loop ---------------------------------------------------------------------------------------------
    def run(self, steps: int, realtime: bool = False) -> tuple[int, str | None]:
        """Up to `steps` physics steps in one go (the tick's, or one under a mirrored drag): (the steps taken, the
        divergence message of the last one or None). The run stops at a divergence (reported in the recording),
        and, in real time, where a law's guest takes longer than real time (too_slow)."""
        r, plots, log, wall, twin = self.runner, self.plots, self.log, self.wall, self.twin
        guest = r.ctrl if realtime and isinstance(r.ctrl, ExternalController) else None
        budget = SLOW_SHARE * ExternalController.WINDOW * r.sim.dt * r.decim  # [s] of its answers in a window
        sim, step, dt, clock = r.sim, r.step, r.sim.dt, time.time
        far = None  # the runner's far_is_divergence as last set here
        pose_at = self.recording.next_pose()  # the recorder's link poses at its POSE_RATE
        for i in range(steps):
            k = r.k
            t, row = k * dt, k % RING
            wall[row] = clock()
            if sim.push_active:  # pulled: a hand far from its target is shown (drags.far_text), not a divergence
                self._pulled_until = t + PULL_GRACE
            if (t > self._pulled_until) is not far:
                r.far_is_divergence = far = t > self._pulled_until
            bad, message = step(log, row)
            if twin is not None:  # the same step of the unpushed twin (twin.py)
                twin.step(r)
            if bad:
                self.event(f"diverged: {message}", "ERROR")
                return i + 1, message
            if r.saturated_now:
                self.saturated += 1
            if guest is not None and guest.took > budget:
                message = str(guest.give_up(self.too_slow(guest)))
                self.event(f"diverged: {message}", "ERROR")
                return i + 1, message
            t_next = (k + 1) * dt  # r.t after the step
            if t_next >= plots.next_t:  # plots.due(r.t)
                plots.sample(log, row, t_next, r.task, r.task_start)
                if twin is not None:
                    twin.sample(t_next, log["elbow"][row])
            if t_next >= pose_at - 1e-12:  # the recorder's pose_due(r.t)
                self.recording.pose()
                pose_at = self.recording.next_pose()
        return steps, None

    def restart_after_divergence(self, message: str) -> bool:
        """The divergence policy: the arm starts over at the default posture with the paper's gains, on the lab's
        clock. Where it diverged again within DIVERGE_AGAIN of such a restart: a law arm runs laws.FALLBACK, any
        other returns False (the lab's defaults). A law whose guest failed (late, exited, killed: GuestFailure)
        runs FALLBACK at once."""
        r = self.runner
        failed = r.ctrl.guest.failed if isinstance(r.ctrl, ExternalController) else None
        if isinstance(failed, GuestFailure):
            self.replace_law(str(failed))
            return True
        if self._after_divergence and r.t - self.started < DIVERGE_AGAIN:
            if not is_law(self.settings.controller):
                return False
            self.notify(f"Arm {self.index + 1}: {self.label} failed again ({message}); it runs controller "
                        f"{FALLBACK} now (choose {self.label} in Controller to try it again).")
            self.settings.controller, self.settings.gain_overrides = FALLBACK, {}
            self.new_run("law failed again", at=((r.k + 1) * r.sim.dt, r.task_start))
            return True
        restored = " and the paper's gains restored" if self.settings.gain_overrides else ""
        self.settings.gain_overrides = {}
        self.notify(f"Arm {self.index + 1} ({self.label}): its law went unstable ({message}); it starts over at "
                    f"the default posture{restored}.")
        self.new_run("reset after divergence", at=((r.k + 1) * r.sim.dt, r.task_start))
        return True

    def replace_law(self, what: str) -> None:
        """The law's guest failed or is too slow for real time: FALLBACK runs the arm from the default posture on
        the lab's clock, and the notice names the law, the step and what happened; a reset (or choosing the law
        again) starts a fresh guest."""
        r, law = self.runner, self.settings.controller
        self.notify(f"Arm {self.index + 1}: {what}. Controller {FALLBACK} runs the arm now (Reset, or {law} in "
                    "Controller, starts a fresh guest).")
        self.event(f"law replaced: {what}", "ERROR")
        self.replaced = law
        self.settings.controller, self.settings.gain_overrides = FALLBACK, {}
        self.new_run("law replaced", at=((r.k + 1) * r.sim.dt, r.task_start))

    def too_slow(self, ctrl: ExternalController) -> str:
        """What to say of a law that took longer than SLOW_SHARE of real time over its last ExternalController.WINDOW
        control steps (or fewer, since its start), computing or asleep in its guest (the machine's delays, its waits
        for a CPU, not counted): the lab cannot keep real time beside it."""
        r, steps = self.runner, max(1, min(ctrl.steps, ctrl.WINDOW))
        period = r.sim.dt * r.decim
        return (f"took {1e3 * ctrl.took:.0f} ms for its last {steps} control steps (t = {r.t:.3f} s), "
                f"{1e3 * ctrl.took / steps:.2f} ms a step against its {1e3 * period:.2f} ms control period: the lab "
                "cannot keep real time beside it")

    def close(self) -> None:
        """The arm's guest, if its law has one, killed now (the lab stops)."""
        if isinstance(self.runner.ctrl, ExternalController):
            self.runner.ctrl.close()

    def finish_tick(self, send: bool) -> None:
        """After a tick's steps: the leaderboard; the recorder's scene and rows where `send` (the lab sends every
        arm's in the same tick, once one of them is due: their code and tables are then warm in the caches)."""
        r = self.runner
        if r.k - self.score.k >= SCORE_ROWS:
            self.score.update(self.log, r.k, RING, r.task, r.task_start, r.sim.dt)
        if send:
            self.recording.pose()
            self.recording.send(r.k)

    def _shown_gains(self, gains: Gains) -> dict[str, float]:
        """The panel's gains of the running law, made anew only when its Gains are (a switch, a gain change)."""
        if self._shown is None or self._shown[0] is not gains:
            shown = {n: float(np.atleast_1d(getattr(gains, n))[0]) for n in SHOWN_GAINS}
            shown["Kqd_scale"] = float(self.settings.gain_overrides.get("Kqd_scale", 1.0))
            self._shown = (gains, shown)
        return dict(self._shown[1])

    def snapshot(self) -> Snapshot:
        r, sim = self.runner, self.runner.sim
        xpos, xquat = sim.body_poses()
        force, point = sim.push_state()
        target = r.target(r.t)
        s = self.settings
        status = ArmStatus(
            controller=s.controller, label=self.label, lesson=self.laws.lesson(s.controller), task=s.task,
            preset=s.preset, setting=s.setting, recording=str(self.recording.path) if self.recording.path else None,
            orientation=r.task.orientation, dragging=self.drag_owner is not None, cycle_rms=self.score.last,
            runs=self.runs, saturated=self.saturated,
            far=far_text(float(np.linalg.norm(target.p - sim.hand_position())), bool(force.any())),
            gains=self._shown_gains(r.gains))
        twin, seen = self.twin, self.observer.observe(r, self.shown)  # the physics views: None where off
        twin_xpos, twin_xquat = twin.runner.sim.body_poses() if twin is not None else (None, None)
        return Snapshot(r.t, xpos, xquat, sim.hand_position(), sim.hand_quat(), target.p,
                        target.quat if target.quat is not None else r.quat0, sim.elbow_position(), force, point,
                        self.plots.trace_points(), self.path, self.plots.history(), status, twin_xpos=twin_xpos,
                        twin_xquat=twin_xquat, twin_gap=twin.gap() if twin is not None else None,
                        inertia=seen.inertia, inertia_axes=seen.axes, leak=seen.leak)
