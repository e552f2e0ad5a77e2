"""A lesson taught live, in the browser: the lab set as each step says, the step's actions at their sim times, the
step's question, what to look at and its claims on every page.

    opspace-lab serve --lesson NAME     the lab opens at the lesson's first step; the panel's Lesson folder has
                                        every lesson in its menu and Back, Again and Next

Each step starts the lab over at t = 0 with the step's arms (their number may change from one step to the next:
Lab.set_arms), preset, task, knobs and gains, and its recording segments are named after the lesson and the step
(`NNN_<lesson>_s<step>_a<arm>_<task>_c<k>.rrd`; index.json says which). The step's actions (the elbow push, a
held pull and its release, any lab command) fire at the start of the first tick at or after their sim time, as
`lesson run` fires them (runner.act), so the class sees what the headless run measured. The steps are the
instructor's: the Lesson controls are controls, and a watcher's press is refused by the gate like any other.
"""

from __future__ import annotations

from functools import partial

from ..live.lab import Lab
from ..live.status import CourseStatus
from .model import Lesson
from .runner import act, step_settings


class Course:
    """One lesson's steps on a Lab: `enter(lab, i)` sets the lab as step i says; `status()` is what the page
    shows (published in the lab's snapshot)."""

    def __init__(self, lesson: Lesson):
        self.lesson, self.index = lesson, 0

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
        lab.notify(f"Lesson: {self.lesson.title}, step {index + 1} of {len(steps)}: {step.title}")

    def go(self, lab: Lab, delta: int) -> None:
        """The next (+1) or previous (-1) step, or this one again (0); at either end it stays."""
        self.enter(lab, min(max(self.index + delta, 0), len(self.lesson.steps) - 1))

    def status(self) -> CourseStatus:
        step = self.step
        return CourseStatus(lesson=self.lesson.name, title=self.lesson.title, section=self.lesson.section,
                            step=self.index + 1, steps=len(self.lesson.steps), step_title=step.title,
                            question=step.question, look_at=step.look_at, claims=tuple(c.text for c in step.claims),
                            actions=tuple((a.at, type(a.command).__name__) for a in step.actions))


def syllabus(lessons) -> dict[str, Course]:
    """name -> its Course: what `serve` offers in the lesson menu."""
    return {lesson.name: Course(lesson) for lesson in lessons}
