"""The arm's 3D scene in viser: links, base, hand frame, target, desired path, hand trace, push arrow and the
paper's cup. Shared by the live lab and the static-scene export; `update` takes the arms' Snapshots."""

from __future__ import annotations

import numpy as np
import viser

from ..model.geometry import visual_geoms
from ..model.spatial import quat_conj, quat_mul
from ..plant.simulation import Simulation
from ..record.palette import PEDESTAL, controller_color, lighten
from .labels import HEIGHT, ArmLabel, label_text
from .layout import ROW, ROW_HEIGHT, SPACING, camera, offsets
from .meshes import body_mesh, cylinder, sphere
from .physics import PhysicsView

FIXED = PEDESTAL  # the pedestal and shoulder strut: fixed, neutral (no controller's colour is near it)
TARGET = (30, 190, 60)
CUP = (90, 150, 230)
CUP_Z = 0.05  # [m] the cup's centre along the hand's z axis
GOAL_Z = 0.12  # [m] the cup's goal frame above the hand (in the world's z)
LABEL_UP = 0.09  # [m] the tilt label along the goal frame's z axis
PATH = (185, 185, 185)
TRACE = (235, 90, 0)
TINT = 0.8  # an arm's links: this much of its controller's colour, the rest white (light enough to show shading)


def arm_label(arm: int, controller) -> str:
    """What stands above arm `arm` (0-based): its controller's number and short name (an own law's class name);
    the arm itself is told by its colour (labels.label_text)."""
    return label_text(controller)


def tint(controller) -> tuple[int, int, int]:
    """The links of an arm under `controller`: its colour (palette.controller_color), lightened, as drawn."""
    return lighten(controller_color(controller), TINT)


class ArmRow:
    """The lab's scene: the arms in rows of four (layout.offsets), the first on the left as the camera sees them
    (frame_arms), each tinted in its controller's colour (palette.controller_color: the same controller the same
    colour in every row, lesson and view; a switch recolours the arm) and labelled centred over it in that colour
    (labels.ArmLabel); one ArmScene per arm for its base, path, trace, push and cup label; the links of all the
    arms as one batched mesh per body with one instance per arm (`links`, instance i = arm i), and so their hand
    frames, targets and cups (`hands`, `targets`, `cups`, `cup_goals`).
    Two messages per body and frame move every arm's link, where a node per link and arm would send two per link
    and arm: the scene's messages are what each browser costs the server (and each node's update costs the
    scene thread about 60 us of viser's checks)."""

    def __init__(self, server: viser.ViserServer, sims, controllers):
        n = len(sims)
        frame_arms(server, n)
        self.arms = [ArmScene(server, sim, f"/arm{i + 1}", o, floor=n == 1)
                     for i, (sim, o) in enumerate(zip(sims, offsets(n)))]
        self.offsets = np.array([a.offset for a in self.arms])
        self.controllers = list(controllers)  # each arm's controller as its colour shows it
        for i, (scene, c) in enumerate(zip(self.arms, controllers)):
            scene.label = ArmLabel(server.scene, scene.prefix, controller_color(c), HEIGHT if n > 1 else HEIGHT / 2)
            scene.label.show((arm_label(i, c),))
        self.floors = []
        for z in sorted(set(self.offsets[:, 2])) if n > 1 else ():  # a floor under each row
            self.floors.append(server.scene.add_grid(
                f"/floor{int(round(z / ROW_HEIGHT))}", width=min(n, ROW) * SPACING + 0.6, height=1.6,
                position=(float(self.offsets[:, 0].mean()) + 0.18, 0.2, z - 1.0), cell_size=0.1))
        geoms = visual_geoms(sims[0].model)
        sc, rest = server.scene, np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        self.links = {}
        for body in sims[0].body_names:
            v, f, c = body_mesh([g for g in geoms if g.body == body])
            self.links[body] = sc.add_batched_meshes_simple(
                f"/arms/{body}", v, f, batched_wxyzs=rest, batched_positions=self.offsets.copy(),
                batched_colors=self.link_colors(), lod="off")
        # every arm's hand frame, target and cup as one node each, one instance per arm (as the links)
        self.hands = sc.add_batched_axes("/arms/hands", rest, self.offsets.copy(), axes_length=0.07,
                                         axes_radius=0.004)
        self.targets = sc.add_batched_meshes_simple("/arms/targets", *sphere(0.018), rest, self.offsets.copy(),
                                                    batched_colors=instance_colors(TARGET, n), lod="off")
        # The paper's cup of water (Extension 4) on each hand, with a frame at the desired orientation: shown
        # for the arms whose task has an orientation (the others' instances at scale 0)
        self.cups = sc.add_batched_meshes_simple("/arms/cups", *cylinder(0.03, 0.035, sharp=True),
                                                 rest, self.offsets.copy(), batched_scales=np.zeros(n),
                                                 batched_colors=instance_colors(CUP, n), lod="off", visible=False)
        self.cup_goals = sc.add_batched_axes("/arms/cup_goals", rest, self.offsets.copy(), np.zeros(n),
                                             axes_length=0.05, axes_radius=0.002, visible=False)
        self.physics = PhysicsView(server, sims[0], self.offsets, instance_colors)  # made when shown

    def link_colors(self) -> np.ndarray:
        """(arms, 3) uint8: each arm's tint as a single node shows it (instance_colors)."""
        return np.concatenate([instance_colors(tint(c), 1) for c in self.controllers])

    def recolor(self, controllers) -> None:
        """The arms whose controller changed (a switch) in their new controller's colour: links and label."""
        if list(controllers) == self.controllers:
            return
        self.controllers = list(controllers)
        colors = self.link_colors()
        for h in self.links.values():
            h.batched_colors = colors
        for scene, c in zip(self.arms, controllers):
            assert scene.label is not None  # every arm of a row has its label
            scene.label.recolor(controller_color(c))

    def remove(self) -> None:
        """Every node of the row, for a row of another number of arms (a lesson's step: app.LabApp.rearm)."""
        for h in [*self.links.values(), *self.floors, self.hands, self.targets, self.cups, self.cup_goals]:
            h.remove()
        self.physics.remove()
        for a in self.arms:
            a.remove()

    def update(self, snaps, trace: bool = True) -> None:
        """Every arm from its Snapshot (call inside `server.atomic()` to send one message)."""
        self.recolor([s.status.controller for s in snaps])
        xpos = np.stack([s.xpos for s in snaps])  # (arms, bodies, 3) in each arm's own frame
        xquat = np.stack([s.xquat for s in snaps])
        for j, h in enumerate(self.links.values()):
            h.batched_positions = xpos[:, j] + self.offsets
            h.batched_wxyzs = xquat[:, j]
        hand, quat = np.stack([s.hand for s in snaps]) + self.offsets, np.stack([s.hand_quat for s in snaps])
        self.hands.batched_positions, self.hands.batched_wxyzs = hand, quat
        self.targets.batched_positions = np.stack([s.target for s in snaps]) + self.offsets
        orient = np.array([s.status.orientation for s in snaps])
        if orient.any():
            shown = orient.astype(float)
            self.cups.batched_positions, self.cups.batched_wxyzs = hand + along_z(quat, CUP_Z), quat
            self.cup_goals.batched_positions = hand + (0.0, 0.0, GOAL_Z)
            self.cup_goals.batched_wxyzs = np.stack([s.target_quat for s in snaps])
            self.cups.batched_scales = self.cup_goals.batched_scales = shown
        if self.cups.visible != orient.any():
            self.cups.visible = self.cup_goals.visible = bool(orient.any())
        self.physics.update(snaps)
        for i, (scene, snap) in enumerate(zip(self.arms, snaps)):
            scene.update(snap, trace)
            far = snap.status.far
            assert scene.label is not None  # every arm of a row has its label (ArmRow)
            scene.label.show((arm_label(i, snap.status.controller),) + ((far,) if far else ()))


def frame_arms(server: viser.ViserServer, arms: int = 1) -> None:
    """The camera at load (layout.camera): in front of the arms (the first on the left), facing the task plane,
    all of them in view left of the GUI panel."""
    server.initial_camera.position, server.initial_camera.look_at = camera(arms)
    server.initial_camera.up = (0.0, 0.0, 1.0)  # (was `up_direction`, a name viser does not read: mypy)


class ArmScene:
    """One arm's nodes but its links (the ArmRow draws every arm's links): base, hand, target, path, trace, push
    arrow and cup. prefix: their common parent node, placed at `offset` [m] in the scene (the arms stand in a row;
    each plant is its own); `label` (labels.ArmLabel) is set by the ArmRow."""

    def __init__(self, server: viser.ViserServer, sim: Simulation, prefix: str, offset=(0.0, 0.0, 0.0),
                 floor: bool = True):
        sc = self.server = server.scene
        self.prefix, self.offset = prefix, np.asarray(offset, float)
        self.floor = (sc.add_grid("/floor", width=3.0, height=3.0, position=(0.0, 0.0, -1.0), cell_size=0.1)
                      if floor else None)
        sc.set_up_direction("+z")
        self.frame = sc.add_frame(prefix, position=tuple(self.offset), show_axes=False)
        self.label: ArmLabel | None = None
        geoms = visual_geoms(sim.model)
        v, f, c = body_mesh([g for g in geoms if g.body == "world"])
        sc.add_mesh_simple(f"{prefix}/base", v, f, color=FIXED)  # neutral: the fixed parts cannot be dragged
        # the desired path as a wide light band, the hand's trace a thin line on it: both stay visible
        self.path = sc.add_line_segments(f"{prefix}/path", np.zeros((1, 2, 3)), PATH, thickness=0.008)
        self.trace = sc.add_line_segments(f"{prefix}/trace", np.zeros((1, 2, 3)), TRACE, thickness=0.0025)
        self.arrow = sc.add_arrows(f"{prefix}/push", np.zeros((1, 2, 3)), (220, 30, 30), shaft_radius=0.006,
                                   head_radius=0.016, head_length=0.03, visible=False)
        self.cup_label = sc.add_label(f"{prefix}/tilt", "", visible=False)  # the cup's tilt (ArmRow's cups)
        self._path, self._trace_n = None, 0  # the path drawn, the trace's segments coloured
        self._shown = (False, False)  # (push arrow, cup) visible, as made above

    def remove(self) -> None:
        """Every node of the arm's (viser removes a node's children with it: all stand under `prefix`)."""
        for h in (self.frame, self.floor):
            if h is not None:
                h.remove()

    def update(self, snap, trace: bool = True) -> None:
        """Set the arm's own nodes from its Snapshot (call inside `server.atomic()` to send one message); its
        links, hand, target and cup are the ArmRow's."""
        if self._path is not snap.path:
            self._path = P = snap.path
            self.path.points = np.stack([P[:-1], P[1:]], axis=1).astype(np.float32)
            self.path.colors = np.tile(np.array(PATH, np.uint8), (len(P) - 1, 2, 1))
        if trace and len(snap.trace) > 1:
            T = snap.trace
            if len(T) - 1 != self._trace_n:  # the colours once per length: the trace's length is mostly its ring's
                self._trace_n = len(T) - 1
                self.trace.colors = np.tile(np.array(TRACE, np.uint8), (self._trace_n, 2, 1))
            self.trace.points = np.stack([T[:-1], T[1:]], axis=1).astype(np.float32)
        pushing = bool(snap.force.any())
        if pushing:
            self.arrow.points = np.array([[snap.point, snap.point + 0.01 * snap.force]], dtype=np.float32)
        orient = snap.status.orientation
        if (pushing, orient) != self._shown:  # set where they change (viser's own check costs more than this)
            self._shown = (pushing, orient)
            self.arrow.visible = pushing
            self.cup_label.visible = orient
        if orient:  # above the cup's goal frame, along its z axis
            self.cup_label.position = snap.hand + (0.0, 0.0, GOAL_Z) + along_z(snap.target_quat[None], LABEL_UP)[0]
            self.cup_label.text = f"cup tilt {tilt_degrees(snap.hand_quat, snap.target_quat):.2f} deg"


def along_z(quat: np.ndarray, d: float) -> np.ndarray:
    """d times the z axis of each rotation (K, 4) w x y z: (K, 3), the third column of its matrix."""
    w, x, y, z = quat.T
    return d * np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)


def instance_colors(rgb, n: int) -> np.ndarray:
    """n instances of a batched mesh in the colour `rgb` (0-255) as a single node shows it: viser's client reads
    instance colours as linear and shows them sRGB-encoded (paler), so they go in decoded (IEC 61966-2-1)."""
    c = np.asarray(rgb, float) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return np.tile(np.round(255 * lin).astype(np.uint8), (n, 1))


def tilt_degrees(quat: np.ndarray, quat_d: np.ndarray) -> float:
    """The angle [deg] between the hand's orientation and the desired one (the cup's tilt)."""
    err = quat_mul(quat, quat_conj(quat_d))
    return float(np.degrees(2 * np.arccos(min(1.0, abs(err[0])))))
