"""A lesson taught live, in the browser: the lab set as each step says, the step's actions at their sim times, the
step's question, what to look at and its claims on every page.

    opspace-lab serve --lesson NAME     the lab opens at the lesson's first step; the panel's Lesson folder has
                                        every lesson in its menu and Back, Again and Next

Each step starts the lab over at t = 0 with the step's arms (their number may change from one step to the next:
Lab.set_arms), preset, task, knobs and gains, and its recording segments are named after the lesson and the step
(`NNN_<lesson>_s<step>_a<arm>_<task>_c<k>.rrd`; index.json says which). The step waits for the class: it is held
at t = 0 (the lab paused) until the instructor presses *Run the step* (RunStep), so a page that joins late still
sees the whole step, and the class votes on its question meanwhile (server.vote); *Again* sets it up anew and holds
it again (a new vote: the class may predict again after talking it over). The step's actions (the elbow push, a
held pull and its release, any lab command) fire at the start of the first tick at or after their sim time, as
`lesson run` fires them (runner.act), so the class sees what the headless run measured; at its duration the lab
holds again (state "ran"). With `measure`, entering a step runs it headless in a thread of its own (runner.
run_lesson_step: lesson run's run, the same run as the live one, while the class votes) for the answer its
choices' rule decides, kept for the server's life. The steps are the instructor's: the Lesson controls are
controls, and a watcher's press is refused by the gate like any other.
"""

from __future__ import annotations

import logging
import threading
from functools import partial

from ..live.lab import Lab
from ..live.status import CourseStatus
from .model import Lesson
from .runner import StepResult as _StepResult
from .runner import act, decide, run_step, step_settings

log = logging.getLogger("opspace_lab.lessons")


class Course:
    """One lesson's steps on a Lab: `enter(lab, i)` sets the lab as step i says; `status()` is what the page
    shows (published in the lab's snapshot)."""

    def __init__(self, lesson: Lesson, measure: bool = False):
        """measure: run each step headless when it is entered, for its question's answer (serve does)."""
        self.lesson, self.index, self.measure = lesson, 0, measure
        self.entry = 0  # steps entered so far (each a new vote)
        self.lab: Lab | None = None  # the lab the steps are taught on (its clock says the step's state)
        self.answers: dict[int, str] = {}  # step index -> its answer's text, once measured (or why not)
        self._measuring: set[int] = set()

    @property
    def step(self):
        return self.lesson.steps[self.index]

    def enter(self, lab: Lab, index: int) -> None:
        steps = self.lesson.steps
        if not 0 <= index < len(steps):
            raise ValueError(f"lesson {self.lesson.name!r} has steps 1 to {len(steps)}, not {index + 1}")
        self.index, step = index, steps[index]
        lab.session.step = {"lesson": self.lesson.name, "step": index + 1, "step_title": step.title}
        lab.set_arms(step.controllers, step_settings(step))
        for controller, gains in step.gains.items():
            arm = lab.arms[lab.controllers.index(controller)]
            for name, value in gains.items():
                arm.set_gain(name, float(value))
        lab.schedule = [(a.at, partial(act, a=a)) for a in sorted(step.actions, key=lambda a: a.at)]
        lab.schedule.append((step.duration, self._hold_at_end))
        self.entry, self.lab = self.entry + 1, lab
        lab.set_paused(True)  # held at t = 0 until Run: the class votes meanwhile
        lab.notify(f"Lesson: {self.lesson.title}, step {index + 1} of {len(steps)}: {step.title}. Held at its "
                   "start: the class predicts, then Run the step.")
        if self.measure and step.choices is not None:
            self._measure(lab, index)

    def run(self, lab: Lab) -> None:
        """Run the step held at its start (RunStep); one that ran is replayed with Again."""
        if self.state() == "ran":
            raise ValueError("the step has run: press Again to set it up anew, or Next")
        lab.set_paused(False)
        lab.notify(f"Step {self.index + 1} runs ({self.step.duration:g} s).")

    def _hold_at_end(self, lab: Lab) -> None:
        lab.set_paused(True)
        lab.notify(f"Step {self.index + 1} has run: held at its end. Reveal shows the class's prediction beside "
                   "the answer; Again replays it, Next goes on.")

    def state(self) -> str:
        """"waiting" (held at t = 0), "running", or "ran" (its duration reached)."""
        lab = self.lab
        if lab is None or (lab.t <= 0.0 and lab.paused):
            return "waiting"
        return "ran" if lab.t >= self.step.duration - 1e-9 else "running"

    def _measure(self, lab: Lab, index: int) -> None:
        """The step's answer from lesson run's own run of it, in a thread (once per step for the server's life)."""
        if index in self.answers or index in self._measuring:
            return
        self._measuring.add(index)
        step, robot = self.lesson.steps[index], lab.robot

        def measure() -> None:
            try:
                result = _StepResult(run_step(robot, step), run_step(robot, step, actions=False)
                                     if step.actions else {})
                answer = decide(step, result)
                self.answers[index] = answer.text() if answer is not None else "no choices"
            except Exception as err:  # a failed measurement is said, never raised into the server
                log.error("the answer of %s step %d was not measured: %s", self.lesson.name, index + 1, err)
                self.answers[index] = f"not measured ({type(err).__name__}: {err})"
            finally:
                self._measuring.discard(index)

        threading.Thread(target=measure, name=f"opspace-lab-answer-{index + 1}", daemon=True).start()

    def go(self, lab: Lab, delta: int) -> None:
        """The next (+1) or previous (-1) step, or this one again (0); at either end it stays."""
        self.enter(lab, min(max(self.index + delta, 0), len(self.lesson.steps) - 1))

    def status(self) -> CourseStatus:
        step = self.step
        return CourseStatus(lesson=self.lesson.name, title=self.lesson.title, section=self.lesson.section,
                            step=self.index + 1, steps=len(self.lesson.steps), step_title=step.title,
                            question=step.question, look_at=step.look_at, claims=tuple(c.text for c in step.claims),
                            actions=tuple((a.at, type(a.command).__name__) for a in step.actions),
                            choices=() if step.choices is None else step.choices.labels, state=self.state(),
                            entry=self.entry, answer=self.answers.get(self.index), duration=step.duration)


def syllabus(lessons, measure: bool = False) -> dict[str, Course]:
    """name -> its Course: what `serve` offers in the lesson menu (measure: each step's answer measured when it
    is entered, as serve does)."""
    return {lesson.name: Course(lesson, measure) for lesson in lessons}
