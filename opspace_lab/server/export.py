"""Static scenes: a run's 3D scene recorded with viser's scene serializer, to play in a browser without Python.

    opspace-lab export-scene --task figure8_slow --controller 5 -o static_scenes/figure8_slow_c5
    opspace-lab export-scene --task figure8_slow --controllers all --push-at 6 -o static_scenes/side_by_side

writes NAME.viser (viser's recording) and NAME.html (one self-contained file: viser's client with the scene
inside; open it from disk). The run is the live lab's, stepped in sim time, one frame every 1 / fps seconds.
"""

from __future__ import annotations

import socket
from pathlib import Path

import viser

from ..control.catalog import controller_info
from ..control.tasks import get_task
from ..live.arm import ArmSettings
from ..live.commands import EVERY_ARM, Push
from ..live.lab import Lab
from ..model.robot import Robot, load_robot
from ..plant.presets import get_preset
from .scene import ArmRow

FPS = 30.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def export_scene(task: str, controller, out: str | Path, preset: str = "ideal", duration: float | None = None,
                 push_at: float | None = None, fps: float = FPS, robot: Robot | None = None,
                 controllers=None) -> tuple[Path, Path]:
    """Record `task` under `controller` as NAME.viser and NAME.html; push_at [s]: the scripted push then (on every
    arm); controllers: side by side, one arm per controller (serve --controllers), in place of `controller`."""
    spec, info = get_task(task), controller_info(controller)
    get_preset(preset)
    if not (fps > 0 and fps <= 60):
        raise ValueError(f"fps must be in (0, 60], got {fps!r}")
    T = spec.duration if duration is None else float(duration)
    if not T > 0:
        raise ValueError(f"duration must be > 0 [s], got {duration!r}")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    robot = robot or load_robot()
    lab = Lab(robot, controllers or (info.number,), recordings=None,
              settings=ArmSettings(task=spec.name, preset=preset, setting=spec.setting))
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        recorders = (server.get_scene_serializer(), server.get_scene_serializer())  # one for each file
        row = ArmRow(server, [a.runner.sim for a in lab.arms], [a.settings.controller for a in lab.arms])
        dt = lab.arms[0].runner.sim.dt
        steps = max(1, int(round(1.0 / (fps * dt))))
        pushed, frame = False, 0
        while lab.t < T:
            if push_at is not None and not pushed and lab.t >= push_at:
                lab.post(Push(arm=EVERY_ARM))
                pushed = True
            lab.tick(steps)  # stepped in sim time: a snapshot after every tick
            with server.atomic():
                row.update(lab.snapshot().arms, frame % 3 == 0)
            for r in recorders:
                r.insert_sleep(steps * dt)
            frame += 1
        viser_path, html_path = out.with_suffix(".viser"), out.with_suffix(".html")
        viser_path.write_bytes(recorders[0].serialize())
        html_path.write_text(recorders[1].as_html())
    finally:
        server.stop()
    return viser_path, html_path
