"""A lesson as a static scene, to play in a browser without Python: every step one after another, each on the
lab that `serve --lesson` runs (lessons.live.Course: its arms, preset, task, gains and actions at their sim
times), the step's title and question as a card over the arms.

    opspace-lab export-scene --lesson NAME -o static_scenes      writes lesson_NAME.viser, lesson_NAME.html and
                                                                 static_scenes/lessons.html, the lessons' index
The index lists every lesson whose scene is in the folder, with each step's question and what the class should
see (the claims `lesson run` checks).
"""

from __future__ import annotations

import html
from pathlib import Path

import viser

from ..live.lab import Lab
from ..model.robot import Robot, load_robot
from ..server.export import FPS, free_port
from ..server.labels import FACING, card
from ..server.layout import LABEL_Z, MID_Y, camera, offsets
from ..server.scene import ArmRow
from .catalog import LESSONS
from .live import Course
from .model import Lesson

CARD_LINE = 0.1  # [m] of scene height per line of the step's card
LIFT, BACK = 0.25, 1.2  # the camera: raised this much [m] and this much farther than layout.camera, the card in view
INK = (40, 40, 40)


def _step_card(server, lesson: Lesson, index: int, n: int):
    step = lesson.steps[index]
    lines = (f"{lesson.title}: step {index + 1} of {len(lesson.steps)}", step.title, step.question)
    img = card(lines, INK)
    h = CARD_LINE * len(lines)
    top = offsets(n)[:, 2].max() + LABEL_Z + 0.3 + h / 2  # over the arms' labels
    x = offsets(n)[:, 0].mean()
    return server.scene.add_image("/lesson/step", img, render_width=h * img.shape[1] / img.shape[0],
                                  render_height=h, format="png", wxyz=FACING, position=(x, MID_Y, top))


def export_lesson(lesson: Lesson, folder: str | Path = "static_scenes", fps: float = FPS / 2,
                  robot: Robot | None = None) -> tuple[Path, Path]:
    """lesson_NAME.viser and lesson_NAME.html in `folder`, and the folder's lessons.html anew."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    robot = robot or load_robot()
    course = Course(lesson)
    lab = Lab(robot, lesson.steps[0].controllers, recordings=None, syllabus={lesson.name: course},
              lesson=lesson.name)
    widest = max(len(s.controllers) for s in lesson.steps)
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        recorders = (server.get_scene_serializer(), server.get_scene_serializer())  # one for each file
        row, note = None, None
        for index, step in enumerate(lesson.steps):
            if index:
                course.enter(lab, index)
            if row is not None and note is not None:
                row.remove()
                note.remove()
            row = ArmRow(server, [lab.arms[0].runner.sim] * len(lab.arms), list(lab.controllers))
            note = _step_card(server, lesson, index, len(lab.arms))
            (x, y, z), (lx, ly, lz) = camera(widest)  # one camera for the whole lesson: its widest step in view
            server.initial_camera.position = (x, MID_Y + BACK * (y - MID_Y), z + LIFT)
            server.initial_camera.look_at = (lx, ly, lz + LIFT)
            dt = lab.arms[0].runner.sim.dt
            steps, frame = max(1, int(round(1.0 / (fps * dt)))), 0
            while lab.t < step.duration - 1e-9:
                lab.tick(steps)
                with server.atomic():
                    row.update(lab.snapshot().arms, frame % 3 == 0)
                for r in recorders:
                    r.insert_sleep(steps * dt)
                frame += 1
        out = folder / f"lesson_{lesson.name}"
        viser_path, html_path = out.with_suffix(".viser"), out.with_suffix(".html")
        viser_path.write_bytes(recorders[0].serialize())
        html_path.write_text(recorders[1].as_html())
    finally:
        server.stop()
    write_index(folder)
    return viser_path, html_path


def write_index(folder: str | Path) -> Path:
    """folder/lessons.html: every lesson whose scene is there, each step's question and claims."""
    folder = Path(folder)
    parts = []
    for lesson in LESSONS:
        if not (folder / f"lesson_{lesson.name}.html").exists():
            continue
        steps = "".join(
            f"<li><b>{html.escape(s.title)}</b> ({s.preset}, {s.task}, controllers "
            f"{' '.join(map(str, s.controllers))}, {s.duration:g} s): {html.escape(s.question)}<br>"
            f"<i>the class should see:</i> {html.escape('; '.join(c.text for c in s.claims))}</li>"
            for s in lesson.steps)
        parts.append(f'<h2><a href="lesson_{lesson.name}.html">{html.escape(lesson.title)}</a></h2>'
                     f"<p>{html.escape(lesson.goal)} <small>({html.escape(lesson.section)}; "
                     f"<code>opspace-lab lesson run {lesson.name}</code> checks each claim)</small></p>"
                     f"<ol>{steps}</ol>")
    path = folder / "lessons.html"
    path.write_text(
        '<!doctype html>\n<html lang="en"><head><meta charset="utf-8"><title>opspace-lab: lessons</title>'
        "<style>body { font-family: system-ui, sans-serif; max-width: 52em; margin: 2em auto; padding: 0 1em; "
        "color: #222; } a { color: #1560bd; } li { margin: .4em 0; }</style></head><body>"
        "<h1>Lessons: the paper taught in steps</h1><p>Each page plays a lesson's steps one after another in the "
        "browser from disk (drag to orbit, the bar at the bottom to scrub). Made with <code>opspace-lab "
        "export-scene --lesson NAME -o static_scenes</code>; taught live with <code>opspace-lab serve --lesson "
        "NAME</code>.</p>" + "".join(parts) + "</body></html>\n")
    return path
