"""The lecturer's guide, generated from the lessons' definitions (docs/lessons.md), so that it never drifts from
what `lesson run` checks: each lesson's goal, the paper's section, its steps (what the lab runs, the question, what
to look at, the actions) and every claim with the number this lab measured for it."""

from __future__ import annotations

from .model import LETTERS, Lesson, Pull, Release, Replay


def _action(a) -> str:
    cmd = a.command
    who = f" on controller {a.controller}'s arm" if a.controller is not None else ""
    if isinstance(cmd, Pull):
        what = f"a held pull on {cmd.body}, {1000 * max(map(abs, cmd.lift)):.0f} mm away"
    elif isinstance(cmd, Release):
        what = "let go"
    elif isinstance(cmd, Replay):
        what = f"a drag given in class, replayed from its recording ({cmd.recording})"
    else:
        what = type(cmd).__name__
    return f"at {a.at:g} s: {what}{who}"


def lesson_markdown(lesson: Lesson, measured: list | None = None) -> str:
    """One lesson's section; measured: per step, the ClaimResults of a run (None: claims without numbers)."""
    lines = [f"## {lesson.title}", "", f"`opspace-lab lesson run {lesson.name}` · in the browser: `serve --lesson "
             f"{lesson.name}` · {lesson.section}", "",
             lesson.goal, ""]
    for i, step in enumerate(lesson.steps, start=1):
        lines += [f"**Step {i}: {step.title}.** {step.preset} preset, task {step.task}, controllers "
                  f"{', '.join(map(str, step.controllers))}, {step.duration:g} s"
                  + (f", knobs {step.knobs}" if step.knobs else "")
                  + (f", gains {step.gains}" if step.gains else "") + ".", "",
                  f"- Ask: {step.question}"]
        if step.choices is not None:
            answer = getattr(measured[i - 1], "answer", None) if measured is not None else None
            lines.append(f"- Choices (the class votes before the step runs): {'; '.join(step.choices.lettered())}."
                         + (f" Measured answer: {answer.text()}." if answer is not None else ""))
        lines += [f"- Look at: {step.look_at}"]
        lines += [f"- Then, {_action(a)}" for a in step.actions]
        for j, claim in enumerate(step.claims):
            got = ""
            if measured is not None:
                r = measured[i - 1][j]
                got = f" Measured: {r.value:.3g} {r.unit}, {'PASS' if r.holds else 'FAIL'}."
            lines.append(f"- Expect: {claim.text} ({claim.measure.label()} {claim.op} {claim.bound:g} "
                         f"{claim.measure.unit}).{got}")
        lines.append("")
    return "\n".join(lines)


def guide_markdown(lessons, measured: dict | None = None) -> str:
    """The whole guide; measured: lesson name -> per-step ClaimResults."""
    head = ["# Lessons: a lecturer's guide", "",
            "Generated from `opspace_lab/lessons/catalog.py` by `opspace-lab lesson guide` (a test checks that this "
            "page is what the definitions give). Each claim is checked by `opspace-lab lesson run NAME`, which "
            "prints the number and PASS or FAIL, on this lab's Lab in sim time; the numbers below are from such a "
            "run (seed 0).", "",
            "To teach one in the browser: `serve --lesson NAME` opens the lab at the lesson's first "
            "step (the panel's Lesson menu offers every lesson). Every page shows the step's question, what to "
            "look at and what the class should see; the instructor steps with Back, Again and Next (with "
            "`--token`, a watcher's press is refused) and every page follows. Each step starts the lab over with "
            "its own arms (their number may change), preset, task, knobs and gains, held at t = 0 while the class "
            "votes on the question's choices (each watching page's *Predict* buttons; the instructor sees the "
            "tally come in), runs when the instructor presses *Run the step*, fires its actions at their "
            "sim times as `lesson run` does, holds at its end, and is recorded as its own segments, "
            "`NNN_<lesson>_s<step>_a<arm>_<task>_c<k>.rrd` (index.json names the lesson and the step). "
            "*Reveal* then shows every page the tally beside the measured answer (the choice that `lesson run`'s "
            "run of the step decides, below), and the step's recording holds the question, the tally and the "
            "answer. `export-scene --lesson NAME` writes the lesson as a static scene, listed in "
            "`static_scenes/lessons.html`.", ""]
    head += [f"- [{lesson.title}](#{_anchor(lesson.title)}): `{lesson.name}`" for lesson in lessons] + [""]
    body = [lesson_markdown(lesson, (measured or {}).get(lesson.name)) for lesson in lessons]
    return "\n".join(head + body).rstrip() + "\n"


def _anchor(title: str) -> str:
    return "".join(ch for ch in title.lower().replace(" ", "-") if ch.isalnum() or ch in "-_")


def lessons_json(lessons) -> list[dict]:
    """The lessons as data (`opspace-lab lesson list --json`): each with its steps, each step's question, its
    choices lettered as the Predict buttons show them, and the rule by which the step's run decides the answer."""
    return [{"name": lesson.name, "title": lesson.title, "section": lesson.section, "goal": lesson.goal,
             "steps": [{"step": i, "title": step.title, "question": step.question, "look_at": step.look_at,
                        "controllers": list(step.controllers), "preset": step.preset, "task": step.task,
                        "duration_s": step.duration,
                        "choices": [] if step.choices is None else [
                            {"letter": LETTERS[k], "label": label} for k, label in enumerate(step.choices.labels)],
                        "decided_by": None if step.choices is None else _rule(step.choices),
                        "claims": [c.text for c in step.claims]}
                       for i, step in enumerate(lesson.steps, start=1)]} for lesson in lessons]


def _rule(choices) -> str:
    """How the step's run decides its answer, in words."""
    if choices.rule == "claims":
        return "the first choice when every claim of the step holds, else the second"
    if choices.rule == "first":
        return "the first choice whose test holds: " + "; ".join(
            f"{LETTERS[k]} when " + (" and ".join(f"{c.measure.label()} {c.op} {c.bound:g}" for c in tests)
                                     or "none before it holds") for k, tests in enumerate(choices.by))
    return (f"the choice with the {'largest' if choices.rule == 'most' else 'smallest'} "
            f"{choices.by[0].label().split(' under ')[0]}")
