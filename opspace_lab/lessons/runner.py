"""A lesson run headless, in sim time: each step on the live lab's own `Lab` (the same arms, commands and clock as
in the browser), beside its twin without the step's actions where a claim needs one, every claim measured.

    opspace-lab lesson run NAME     each claim with its number and PASS or FAIL, and the answer of the step's
                                    question that the run decides; exit 0 only when all claims hold
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..control.tasks import get_task
from ..live import commands
from ..live.arm import RING, ArmSettings
from ..live.lab import Lab
from ..model.robot import Robot, load_robot
from ..plant.presets import PushReplay
from .model import LETTERS, Action, Lesson, Pull, Release, Replay, Step

HERE = Path(__file__).resolve().parent

STEPS = 54  # physics steps a tick, as the live lab's thread takes them (0.05 s at 1080 Hz)
PULL_CLIENT = -1  # the drags a lesson holds are no browser's
SERIES = ("p", "p_target", "quat", "quat_target", "elbow", "q", "qd", "tau")


@dataclass
class StepResult:
    """controller -> its arm's series over the step (t and SERIES, one row a physics step); twin: the same
    without the step's actions (empty where it has none)."""

    arms: dict[int, dict[str, np.ndarray]]
    twin: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)


@dataclass
class ClaimResult:
    text: str
    measure: str
    value: float
    unit: str
    op: str
    bound: float
    holds: bool

    def line(self) -> str:
        verdict = "PASS" if self.holds else "FAIL"
        return f"  {verdict}  {self.text}: {self.value:.3g} {self.unit} ({self.op} {self.bound:g}; {self.measure})"


@dataclass
class AnswerResult:
    """The step's question answered by its run: the right choice's index among `labels` and what decided it."""

    labels: tuple[str, ...]
    index: int
    why: str

    @property
    def label(self) -> str:
        return self.labels[self.index]

    def text(self) -> str:
        """"B: 4; (offset ...) = 1.42 x > 1.1": the right choice by its letter (as the page's Predict buttons name
        it) and what decided it."""
        return f"{LETTERS[self.index]}: {self.label}; {self.why}"

    def line(self) -> str:
        return f"  ANSWER  {self.text()}"


class StepClaims(list):
    """A step's ClaimResults (a list, as before) with the answer its run decides (None: no choices)."""

    answer: AnswerResult | None = None


def decide(step: Step, result: StepResult) -> AnswerResult | None:
    """The right choice of the step's question, by its Choices' rule, from the step's run (None: no choices)."""
    decided = step.answer(result)
    if decided is None or step.choices is None:
        return None
    return AnswerResult(step.choices.labels, *decided)


def act(lab: Lab, a: Action) -> None:
    """An action's command now; a Pull becomes a drag grabbing its link where it is (a Release, its end)."""
    cmd = a.command
    if isinstance(cmd, Pull):
        arm = lab.controllers.index(a.controller)
        sim = lab.arms[arm].runner.sim
        grab = tuple(float(x) for x in sim.data.xpos[sim.model.body(cmd.body).id])
        cmd = commands.DragStart(PULL_CLIENT, cmd.body, grab, tuple(np.add(grab, cmd.lift)), arm)
        lab.post(cmd)
    elif isinstance(cmd, Release):
        lab.post(commands.DragEnd(PULL_CLIENT))
    elif isinstance(cmd, Replay):
        lab.post(commands.ReplayPushes(replayed(cmd.recording, lab.t), arm=arm_of(lab, a.controller)))
    elif isinstance(cmd, commands.ArmCommand):
        lab.post(replace(cmd, arm=arm_of(lab, a.controller)))
    else:
        lab.post(cmd)


def arm_of(lab: Lab, controller: int | None) -> commands.ArmIndex:
    """The index of the arm that runs `controller` in the lab's row (None: every arm)."""
    return commands.EVERY_ARM if controller is None else lab.controllers.index(controller)


@lru_cache(maxsize=8)
def _recorded(name: str):
    from ..run.experiment import push_replay

    return push_replay(HERE / name)[0]


def replayed(name: str, t: float) -> PushReplay:
    """The pushes and drags of recording `name` (beside the lessons), their first at sim time t."""
    r = _recorded(name)
    return replace(r, t=r.t - r.t[0] + t)


def step_settings(step: Step) -> ArmSettings:
    """What every arm of a step starts with (its controller its own): the step's task at the task's gain setting,
    preset and knobs."""
    return ArmSettings(task=step.task, preset=step.preset, setting=get_task(step.task).setting,
                       knobs=dict(step.knobs))


def start_step(robot: Robot, step: Step, recordings=None, lab: Lab | None = None) -> Lab:
    """A Lab set as the step says (a fresh one, or `lab` set anew: the browser's case), at t = 0."""
    if lab is None:
        lab = Lab(robot, step.controllers, recordings=recordings, settings=step_settings(step))
        lab.tick(0)
    for controller, gains in step.gains.items():
        for name, value in gains.items():
            lab.post(commands.SetGain(name, float(value), arm=arm_of(lab, controller)))
    lab.tick(0)
    return lab


def run_step(robot: Robot, step: Step, actions: bool = True) -> dict[int, dict[str, np.ndarray]]:
    """controller -> series of the step's run (with or without its actions)."""
    lab = start_step(robot, step)
    arms = lab.arms
    rows: dict[int, dict[str, list[np.ndarray]]] = {c: {k: [] for k in ("t", *SERIES)} for c in step.controllers}
    due = sorted(step.actions, key=lambda a: a.at) if actions else []
    n_steps = int(round(step.duration / arms[0].runner.sim.dt))
    k = 0
    while k < n_steps:
        while due and due[0].at <= lab.t + 1e-9:
            act(lab, due.pop(0))
        k0 = arms[0].runner.k
        lab.tick(min(STEPS, n_steps - k))
        k1 = arms[0].runner.k
        for arm, c in zip(arms, step.controllers):
            if arm.runner.k != k1:
                raise RuntimeError(f"controller {c} diverged or restarted in step {step.title!r}: "
                                   f"{[m for m in lab.messages][-1:]}")
            idx = np.arange(k0, k1) % RING
            rows[c]["t"].append(np.arange(k0, k1) * arm.runner.sim.dt)
            for name in SERIES:
                key = "tau_cmd" if name == "tau" else name
                rows[c][name].append(arm.log[key][idx].copy())
        k += k1 - k0
    lab.stop()
    return {c: {name: np.concatenate(v) for name, v in series.items()} for c, series in rows.items()}


def run_lesson_step(robot: Robot, step: Step) -> tuple[StepResult, StepClaims]:
    """The step's run (beside its twin where it has actions), every claim measured and its question answered."""
    result = StepResult(run_step(robot, step), run_step(robot, step, actions=False) if step.actions else {})
    claims = StepClaims()
    for claim in step.claims:
        value, holds = claim.check(result)
        claims.append(ClaimResult(claim.text, claim.measure.label(), value, claim.measure.unit, claim.op,
                                  claim.bound, holds))
    claims.answer = decide(step, result)
    return result, claims


def run_lesson(lesson: Lesson, robot: Robot | None = None, out=print) -> list[StepClaims]:
    """Every step in sim time; each claim printed with its number and PASS or FAIL, then the question's answer."""
    robot = robot or load_robot()
    out(f"{lesson.title} ({lesson.section})")
    results = []
    for i, step in enumerate(lesson.steps, start=1):
        out(f" step {i}: {step.title} ({step.preset}, {step.task}, controllers "
            f"{' '.join(map(str, step.controllers))}, {step.duration:g} s)")
        _, claims = run_lesson_step(robot, step)
        for c in claims:
            out(c.line())
        if claims.answer is not None:
            out(claims.answer.line())
        results.append(claims)
    return results
