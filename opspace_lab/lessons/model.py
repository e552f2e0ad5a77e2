"""What a lesson is made of, as data: steps that set the lab, actions at sim times, and claims with a number.

    Lesson   a name, a title, the goal, the paper's section and its steps
    Step     what the lab runs (controllers side by side, preset, task, knobs, gains per controller, how long),
             the actions it schedules, the question for the class and its choices, what to look at, and the claims
    Choices  the question's two to four answers (the class votes on them before the step runs) and the rule by
             which the step's own measurement decides the right one (most, least, first, claims)
    Action   a lab command (live.commands) at a sim time of the step, for one controller's arm or all
    Claim    the expected observation, written so that it can fail: a Measure, a comparison and a bound
    Measure  a number the lab measures from the step's run: per controller, or a ratio of two

A measure that needs the unperturbed motion (how far a push moved the elbow) compares the step's run with its
twin, the same step without its actions, stepped beside it: the displacement the push caused and nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..live.commands import Command
from ..model.spatial import orientation_errors
from ..record.metrics import rms

OPS = {">": np.greater, "<": np.less}


@dataclass(frozen=True)
class Measure:
    """kind: one of KINDS (per controller) or "ratio" (args: two Measures); window: [t0, t1] [s] of the step."""

    kind: str
    args: tuple
    window: tuple[float, float] | None = None

    def label(self) -> str:
        if self.kind == "ratio":
            a, b = self.args
            return f"({a.label()}) / ({b.label()})"
        if self.kind in ("worst", "best"):
            kind, controllers = self.args
            return f"{self.kind} of {Measure(kind, ('/'.join(map(str, controllers)),), self.window).label()}"
        (c,) = self.args
        when = "" if self.window is None else f" over {self.window[0]:g}-{self.window[1]:g} s"
        return f"{KINDS[self.kind][0]} under {c}{when}"

    @property
    def unit(self) -> str:
        if self.kind in ("worst", "best"):
            return KINDS[self.args[0]][1]
        return "x" if self.kind == "ratio" else KINDS[self.kind][1]

    def of(self, result) -> float:
        if self.kind == "ratio":
            a, b = (m.of(result) for m in self.args)
            return a / b if b > 0 else float("inf")
        if self.kind in ("worst", "best"):
            kind, controllers = self.args
            values = [Measure(kind, (c,), self.window).of(result) for c in controllers]
            return max(values) if self.kind == "worst" else min(values)
        (c,) = self.args
        run, twin = result.arms[c], result.twin.get(c) if result.twin else None
        w = _window(run["t"] - run["t"][0], self.window)
        return float(KINDS[self.kind][2](run, twin, w))


def _window(t, window) -> np.ndarray:
    if window is None:
        return np.ones(len(t), bool)
    return (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)


def _rms_position(run, twin, w):  # [mm] Table 1's measure over the window
    return 1000 * rms(run["p_target"][w] - run["p"][w])


def _rms_orientation(run, twin, w):  # [deg] the angle of eq. (72)'s |e_o| (= sin of half the error angle)
    e = np.linalg.norm(orientation_errors(run["quat_target"][w], run["quat"][w]), axis=1)
    return np.degrees(2 * np.arcsin(np.clip(np.sqrt(np.mean(e ** 2)), 0.0, 1.0)))


def _pushed(name):  # [mm] the most the step's actions moved `name` away from its twin's motion
    def measure(run, twin, w):
        if twin is None:
            raise ValueError("a push measure needs a step with actions (its twin runs without them)")
        n = min(len(run["t"]), len(twin["t"]))
        d = np.linalg.norm(run[name][:n] - twin[name][:n], axis=1)
        return 1000 * d[w[:n]].max()
    return measure


def _drift(name):  # [mm] how far `name` moved over the window, start to end
    def measure(run, twin, w):
        x = run[name][w]
        return 1000 * np.linalg.norm(x[-1] - x[0])
    return measure


def _offset(run, twin, w):  # [mm] the mean distance of the hand from its target over the window
    return 1000 * np.linalg.norm(run["p_target"][w] - run["p"][w], axis=1).mean()


KINDS = {  # kind -> (what it is, unit, the function of (run, twin, window))
    "rms_position": ("RMS hand position error", "mm", _rms_position),
    "rms_orientation": ("RMS orientation error", "deg", _rms_orientation),
    "elbow_pushed": ("elbow displacement by the push", "mm", _pushed("elbow")),
    "hand_pushed": ("hand displacement by the push", "mm", _pushed("p")),
    "elbow_drift": ("elbow drift", "mm", _drift("elbow")),
    "offset": ("mean hand offset from the target", "mm", _offset),
}


def measure(kind: str, controller: int, window: tuple[float, float] | None = None) -> Measure:
    if kind not in KINDS:
        raise ValueError(f"unknown measure {kind!r}; allowed: {', '.join(KINDS)}")
    return Measure(kind, (controller,), window)


def ratio(a: Measure, b: Measure) -> Measure:
    return Measure("ratio", (a, b))


def worst(kind: str, controllers, window=None) -> Measure:
    """The largest of a measure over several controllers."""
    return Measure("worst", (measure(kind, controllers[0]).kind, tuple(controllers)), window)


def best(kind: str, controllers, window=None) -> Measure:
    """The smallest of a measure over several controllers."""
    return Measure("best", (measure(kind, controllers[0]).kind, tuple(controllers)), window)


@dataclass(frozen=True)
class Pull:
    """A drag held on `body` of one arm: the spring to a pointer `lift` [m] from where the link is when the pull
    starts (the runner makes it a DragStart there); Release ends it."""

    body: str
    lift: tuple[float, float, float]


@dataclass(frozen=True)
class Release:
    """The end of a Pull."""


@dataclass(frozen=True)
class Replay:
    """A drag given in class, replayed from its recording (a file beside the lessons, `recording`): the same force
    at the same point of the same link, step by step as recorded (plant.presets.PushReplay), on every arm of the
    step (or on `Action.controller`'s), its first recorded push at the action's time."""

    recording: str


@dataclass(frozen=True)
class Claim:
    """What the class should see, as a number that can fail: `measure` `op` `bound`."""

    text: str
    measure: Measure
    op: str
    bound: float

    def __post_init__(self):
        if self.op not in OPS:
            raise ValueError(f"claim {self.text!r}: comparison {self.op!r}; allowed: {', '.join(OPS)}")

    def check(self, result) -> tuple[float, bool]:
        value = self.measure.of(result)
        return value, bool(OPS[self.op](value, self.bound))


MIN_CHOICES, MAX_CHOICES = 2, 4  # answers a step's question offers the class
MAX_CHOICE_TEXT = 40  # [characters] of one answer (the page shows them as A, B, C, D beside the Predict buttons)
RULES = ("most", "least", "first", "claims")
LETTERS = "ABCD"  # each choice's button on the page, in order


@dataclass(frozen=True)
class Choices:
    """The answers the class chooses between, and how the step's run decides which is right (`answer`):

        most / least  `by[i]`: choice i's Measure; the choice with the largest (smallest) number is right
        first         `by[i]`: a tuple of Claims; the first choice whose claims all hold is right (the last
                      choice's tuple is empty: it is right when none before it is)
        claims        two choices: the first is right when every claim of the step holds, else the second
    """

    labels: tuple[str, ...]
    rule: str
    by: tuple = ()

    def __post_init__(self):
        labels = self.labels
        if not (isinstance(labels, tuple) and MIN_CHOICES <= len(labels) <= MAX_CHOICES):
            raise ValueError(f"choices {labels!r}: a question offers {MIN_CHOICES} to {MAX_CHOICES} choices "
                             f"(a tuple of labels)")
        for label in labels:
            if not isinstance(label, str) or not 0 < len(label.strip()) <= MAX_CHOICE_TEXT:
                raise ValueError(f"choice {label!r}: a label is text of 1 to {MAX_CHOICE_TEXT} characters")
        folded = [label.strip().casefold() for label in labels]
        if len(set(folded)) != len(folded):
            raise ValueError(f"choices {labels!r}: each label once (two read alike)")
        if self.rule not in RULES:
            raise ValueError(f"choices {labels!r}: rule {self.rule!r}; allowed: {', '.join(RULES)}")
        if self.rule == "claims":
            if len(labels) != 2 or self.by:
                raise ValueError(f"choices {labels!r}: the rule 'claims' takes two labels and nothing in `by` "
                                 "(the first is right when the step's claims hold)")
            return
        if len(self.by) != len(labels):
            raise ValueError(f"choices {labels!r}: rule {self.rule!r} needs one entry of `by` per label, "
                             f"got {len(self.by)}")
        if self.rule in ("most", "least"):
            if not all(isinstance(m, Measure) for m in self.by):
                raise ValueError(f"choices {labels!r}: rule {self.rule!r} takes one Measure per label")
            if len({m.unit for m in self.by}) != 1:
                raise ValueError(f"choices {labels!r}: rule {self.rule!r} compares measures of one unit, got "
                                 f"{sorted({m.unit for m in self.by})}")
        elif not (all(isinstance(c, tuple) and all(isinstance(x, Claim) for x in c) for c in self.by)
                  and self.by[-1] == ()):
            raise ValueError(f"choices {labels!r}: rule 'first' takes a tuple of Claims per label, the last one "
                             "empty (right when no choice before it is)")

    def answer(self, result, claims=()) -> tuple[int, str]:
        """(the index of the right choice, what decided it) from the step's run; `claims`: the step's."""
        if self.rule == "claims":
            values = [c.check(result) for c in claims]
            held = all(ok for _, ok in values)
            why = "; ".join(f"{c.measure.label()} = {v:.3g} {c.measure.unit} ({c.op} {c.bound:g}: "
                            f"{'holds' if ok else 'fails'})" for c, (v, ok) in zip(claims, values))
            return (0 if held else 1), why
        if self.rule == "first":
            for i, tests in enumerate(self.by):
                checked = [(c, *c.check(result)) for c in tests]
                if all(ok for _, _, ok in checked):
                    why = "; ".join(f"{c.measure.label()} = {v:.3g} {c.measure.unit} {c.op} {c.bound:g}"
                                    for c, v, _ in checked) or "no choice before it holds"
                    return i, why
            raise AssertionError("unreachable: the last choice of rule 'first' always holds")
        values = [m.of(result) for m in self.by]
        pick = max if self.rule == "most" else min
        best = values.index(pick(values))
        why = f"{self.by[0].label().split(' under ')[0]}: " + ", ".join(
            f"{label} {v:.3g} {self.by[0].unit}" for label, v in zip(self.labels, values))
        return best, why

    def lettered(self) -> tuple[str, ...]:
        """"A: label", "B: label", ... as the page lists them beside its Predict buttons."""
        return tuple(f"{LETTERS[i]}: {label}" for i, label in enumerate(self.labels))


def most(labels, measures) -> Choices:
    """The choice whose measure is largest is right."""
    return Choices(tuple(labels), "most", tuple(measures))


def least(labels, measures) -> Choices:
    """The choice whose measure is smallest is right."""
    return Choices(tuple(labels), "least", tuple(measures))


def first(labels, *tests) -> Choices:
    """The first choice whose claims all hold is right; the last label needs none (its tuple is added)."""
    return Choices(tuple(labels), "first", (*(tuple(t) for t in tests), ()))


def if_claims(labels) -> Choices:
    """Two choices: the first is right when the step's claims hold, else the second."""
    return Choices(tuple(labels), "claims")


@dataclass(frozen=True)
class Action:
    """A lab command at sim time `at` [s] of the step; `controller`: the arm it is for, by the controller that arm
    runs (an ArmCommand, a Pull or a Replay: the runner names that arm's index in the command), None: every arm
    (or the lab, as the command's kind says)."""

    at: float
    command: Command | Pull | Release | Replay
    controller: int | None = None


@dataclass(frozen=True)
class Step:
    title: str
    question: str  # for the class, before they look
    look_at: str  # where on the page
    controllers: tuple[int, ...]
    claims: tuple[Claim, ...]
    task: str = "figure8_slow"
    preset: str = "ideal"
    duration: float = 8.0  # [s] of sim time
    knobs: dict[str, float] = field(default_factory=dict)
    gains: dict[int, dict[str, float]] = field(default_factory=dict)  # controller -> {gain: value} on the paper's
    actions: tuple[Action, ...] = ()
    choices: Choices | None = None  # the question's answers and the rule that decides them (every lesson's
    #                                 step has them: tests/test_lessons.py)

    def __post_init__(self):
        if not self.claims:
            raise ValueError(f"step {self.title!r}: a step claims what the class will see (no claims given)")
        for c in [*self.gains, *(a.controller for a in self.actions if a.controller is not None)]:
            if c not in self.controllers:
                raise ValueError(f"step {self.title!r}: controller {c} is not one of its arms {self.controllers}")
        if self.choices is not None and not isinstance(self.choices, Choices):
            raise ValueError(f"step {self.title!r}: choices must be a Choices (most, least, first, if_claims), "
                             f"not {type(self.choices).__name__}")

    def answer(self, result) -> tuple[int, str] | None:
        """(the index of the right choice, what decided it) from the step's run (None: the step has no choices)."""
        return None if self.choices is None else self.choices.answer(result, self.claims)


@dataclass(frozen=True)
class Lesson:
    name: str  # on the command line: opspace-lab lesson run NAME
    title: str
    goal: str
    section: str  # the paper's section and equations
    steps: tuple[Step, ...]
