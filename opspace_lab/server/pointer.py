"""A browser's pointer on the arms' links (the gate has let the message through): a click selects the arm and
names the link; a drag pulls the link with a spring toward the pointer, its end moving M_PER_PX a pixel of the
pointer's motion on the screen (drag_scale), in the arm's own frame (each arm is drawn at its offset in the row).
Only commands come out (the lab's mailbox).

What a pixel means: the spring's end moves M_PER_PX (2/3 mm) a pixel whatever the view, its distance and the
window's size, so a pixel of drag stretches the spring 2/3 mm and, at the default drag stiffness of 300 N/m, pulls
N_PER_PX = 0.2 N: a casual 50 px drag pulls at most 10 N, the size of the lab's elbow push (plant.presets.PUSH, the
robot's [push]: 10 N for 0.5 s, the compliance test of the paper's Extension 5), less as the link gives way under
it. (Before: the pointer's own displacement at the grab point, scaled to the one-arm view's distance: 2.5 mm a
pixel at 1366x768, a 50 px drag 37 N and 8-137 mm of hand motion.)"""

from __future__ import annotations

import math

import numpy as np

from ..live import commands as cmd

M_PER_PX = 1.0 / 1500.0  # [m] the spring's end per pixel of the pointer's motion on the screen
DEFAULT_STIFFNESS = 300.0  # [N/m] the drag stiffness a lab starts with (live.arm.ArmSettings, the panel's slider)
N_PER_PX = DEFAULT_STIFFNESS * M_PER_PX  # [N] a pixel's pull at the default stiffness: 0.2 N
FOV = math.radians(75.0)  # [rad] viser's vertical field of view, for a camera that has not said its own
HEIGHT = 768  # [px] a window's height, for a camera that has not said its own


def pixel_size(camera_position, grab, fov: float = FOV, height: float = HEIGHT) -> float:
    """[m] one pixel of the screen at the grabbed point, seen from `camera_position` with vertical field of view
    `fov` [rad] on a window `height` pixels tall (a pinhole: 2 d tan(fov / 2) / height at distance d)."""
    d = float(np.linalg.norm(np.asarray(camera_position, float) - np.asarray(grab, float)))
    if not (np.isfinite(d) and d > 0 and 0 < fov < math.pi and height > 0):
        raise ValueError(f"pixel size: distance {d!r} m, fov {fov!r} rad and height {height!r} px must be "
                         "positive (fov under pi)")
    return 2.0 * d * math.tan(fov / 2.0) / float(height)


def drag_scale(camera_position, grab, fov: float = FOV, height: float = HEIGHT) -> float:
    """The factor from the pointer's displacement at the grabbed point to the spring's: M_PER_PX per pixel."""
    return M_PER_PX / pixel_size(camera_position, grab, fov, height)


def client_scale(client, grab) -> float:
    """drag_scale for a viser client's camera (its position, fov and window height, where it has said them)."""
    if client is None:
        return drag_scale((0.0, 0.0, 1.25), (0.0, 0.0, 0.0))  # the one-arm view's distance (layout.camera)
    cam = client.camera
    fov = float(getattr(cam, "fov", FOV) or FOV)
    height = float(getattr(cam, "image_height", HEIGHT) or HEIGHT)
    try:
        return drag_scale(cam.position, grab, fov, height)
    except ValueError:  # a camera at the grabbed point: no scale to take
        return drag_scale((0.0, 0.0, 1.25), (0.0, 0.0, 0.0))


def scaled_pointer(grab, pointer, scale: float) -> tuple[float, float, float]:
    """Where the spring pulls: the grabbed point plus the pointer's displacement times `scale`."""
    g = np.asarray(grab, float)
    x, y, z = (float(v) for v in g + scale * (np.asarray(pointer, float) - g))
    return x, y, z


class Pointer:
    def __init__(self, lab, server, say, select):
        """say(text): the panel's notice (a click names the link); select(arm): the panel's selection (a click
        selects the arm it lands on)."""
        self.lab, self.server, self.say, self.select = lab, server, say, select
        self.row = None
        self.drags: dict[int, tuple] = {}  # client -> (arm, grab point, drag scale) of its drag

    def wire(self, row) -> None:
        """Every link of `row` (scene.ArmRow) clickable and draggable; drags of an earlier row end here."""
        self.row = row
        self.drags.clear()
        for body, handle in row.links.items():
            self._clickable(handle, body)  # viser outlines a clickable link under the pointer
            self._draggable(handle, body)

    def forget(self, client_id: int) -> None:
        self.drags.pop(client_id, None)

    def _arm_of(self, event) -> int | None:
        """The arm of a link event: its batched mesh's instance (None: not one of the arms')."""
        i = event.instance_index
        return i if isinstance(i, int) and not isinstance(i, bool) and 0 <= i < len(self.row.arms) else None

    def _clickable(self, handle, body: str) -> None:
        @handle.on_click
        def _(event) -> None:
            arm = self._arm_of(event)
            if arm is None:
                return
            self.select(arm)
            robot = self.lab.robot  # a link is named by the joint that turns it (robots/<name>/robot.toml)
            motion = dict(zip(robot.joint_names, robot.joint_motion)).get(body)
            what = f"**{body}**, the link its {motion} joint turns" if motion else f"**{body}**"
            self.say(f"Arm {arm + 1}, {what}: press on it and drag to push the arm (a spring pulls it along).")

    def _draggable(self, handle, body: str) -> None:
        @handle.on_drag
        async def _(event) -> None:  # async: viser keeps the phases of one drag in order
            if event.phase == "start":
                arm = self._arm_of(event)
                if arm is None:
                    return
                client = self.server.get_clients().get(event.client_id)  # M_PER_PX a pixel on its screen
                scale = client_scale(client, event.start_position)
                self.drags[event.client_id] = arm, event.start_position, scale
                offset = self.row.arms[arm].offset  # scene positions -> the arm's own (each stands at its offset)
                end = scaled_pointer(event.start_position, event.end_position, scale)
                self.lab.post(cmd.DragStart(event.client_id, body, tuple(np.array(event.start_position) - offset),
                                            tuple(np.array(end) - offset), arm))
            elif event.client_id not in self.drags:
                return
            elif event.phase == "update":
                arm, start, scale = self.drags[event.client_id]
                end = scaled_pointer(start, event.end_position, scale)
                self.lab.post(cmd.DragUpdate(event.client_id, tuple(np.array(end) - self.row.arms[arm].offset)))
            else:
                self.drags.pop(event.client_id, None)
                self.lab.post(cmd.DragEnd(event.client_id))
