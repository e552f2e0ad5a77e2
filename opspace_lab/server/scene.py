"""The arm's 3D scene in viser: links, base, hand frame, target, desired path, hand trace, push arrow and the
paper's cup. Shared by the live lab and the static-scene export; `update` takes the arms' Snapshots."""

from __future__ import annotations

import numpy as np
import viser

from ..model.geometry import visual_geoms
from ..model.spatial import quat_conj, quat_mul
from ..plant.simulation import Simulation
from .labels import HEIGHT, ArmLabel, label_text
from .layout import ROW, ROW_HEIGHT, SPACING, camera, offsets
from .meshes import body_mesh
from .plots import arm_color

FIXED = (175, 175, 180)  # the pedestal and shoulder strut: fixed, neutral
PATH = (185, 185, 185)
TRACE = (235, 90, 0)
TINT = 0.75  # an arm's links: this much of its plot colour, the rest white (light enough to show their shading)


def arm_label(arm: int, controller) -> str:
    """What stands above arm `arm` (0-based): its controller's number and short name (an own law's class name);
    the arm itself is told by its colour (labels.label_text)."""
    return label_text(controller)


def tint(arm: int) -> tuple[int, int, int]:
    """Arm `arm`'s links: its plot colour (plots.arm_color), lightened."""
    return tuple(int(round(TINT * c + (1 - TINT) * 255)) for c in arm_color(arm))


class ArmRow:
    """The lab's scene: the arms in rows of four (layout.offsets), the first on the left as the camera sees them
    (frame_arms), each tinted in its plot colour and labelled centred over it in that colour (labels.ArmLabel);
    one ArmScene per arm for its base, hand, target, path, trace, push and cup, and the links of all the arms as
    one batched mesh per body with one instance per arm (`links`, instance i = arm i).
    Two messages per body and frame move every arm's link, where a node per link and arm would send two per link
    and arm: the scene's messages are what each browser costs the server."""

    def __init__(self, server: viser.ViserServer, sims, controllers):
        n = len(sims)
        frame_arms(server, n)
        self.arms = [ArmScene(server, sim, f"/arm{i + 1}", o, floor=n == 1)
                     for i, (sim, o) in enumerate(zip(sims, offsets(n)))]
        self.offsets = np.array([a.offset for a in self.arms])
        for i, (scene, c) in enumerate(zip(self.arms, controllers)):
            scene.label = ArmLabel(server.scene, scene.prefix, arm_color(i), HEIGHT if n > 1 else HEIGHT / 2)
            scene.label.show((arm_label(i, c),))
        self.floors = []
        for z in sorted(set(self.offsets[:, 2])) if n > 1 else ():  # a floor under each row
            self.floors.append(server.scene.add_grid(f"/floor{int(round(z / ROW_HEIGHT))}", width=min(n, ROW) * SPACING + 0.6,
                                  height=1.6, position=(float(self.offsets[:, 0].mean()) + 0.18, 0.2, z - 1.0),
                                  cell_size=0.1))
        geoms = visual_geoms(sims[0].model)
        self.links = {}
        for body in sims[0].body_names:
            v, f, c = body_mesh([g for g in geoms if g.body == body])
            self.links[body] = server.scene.add_batched_meshes_simple(
                f"/arms/{body}", v, f, batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
                batched_positions=self.offsets.copy(), batched_colors=np.array([tint(i) for i in range(n)]),
                lod="off")

    def remove(self) -> None:
        """Every node of the row, for a row of another number of arms (a lesson's step: app.LabApp.rearm)."""
        for h in [*self.links.values(), *self.floors]:
            h.remove()
        for a in self.arms:
            a.remove()

    def update(self, snaps, trace: bool = True) -> None:
        """Every arm from its Snapshot (call inside `server.atomic()` to send one message)."""
        xpos = np.stack([s.xpos for s in snaps])  # (arms, bodies, 3) in each arm's own frame
        xquat = np.stack([s.xquat for s in snaps])
        for j, h in enumerate(self.links.values()):
            h.batched_positions = xpos[:, j] + self.offsets
            h.batched_wxyzs = xquat[:, j]
        for i, (scene, snap) in enumerate(zip(self.arms, snaps)):
            scene.update(snap, trace)
            far = snap.status.get("far")
            scene.label.show((arm_label(i, snap.status["controller"]),) + ((far,) if far else ()))


def frame_arms(server: viser.ViserServer, arms: int = 1) -> None:
    """The camera at load (layout.camera): in front of the arms (the first on the left), facing the task plane,
    all of them in view left of the GUI panel."""
    server.initial_camera.position, server.initial_camera.look_at = camera(arms)
    server.initial_camera.up_direction = (0.0, 0.0, 1.0)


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
        self.hand = sc.add_frame(f"{prefix}/hand", axes_length=0.07, axes_radius=0.004)
        self.target = sc.add_icosphere(f"{prefix}/target", radius=0.018, color=(30, 190, 60))
        # the desired path as a wide light band, the hand's trace a thin line on it: both stay visible
        self.path = sc.add_line_segments(f"{prefix}/path", np.zeros((1, 2, 3)), PATH, thickness=0.008)
        self.trace = sc.add_line_segments(f"{prefix}/trace", np.zeros((1, 2, 3)), TRACE, thickness=0.0025)
        self.arrow = sc.add_arrows(f"{prefix}/push", np.zeros((1, 2, 3)), (220, 30, 30), shaft_radius=0.006,
                                   head_radius=0.016, head_length=0.03, visible=False)
        # The paper's cup of water (Extension 4): on the hand, with a frame at the desired orientation.
        self.cup = sc.add_cylinder(f"{prefix}/hand/cup", radius=0.03, height=0.07, color=(90, 150, 230),
                                   position=(0.0, 0.0, 0.05), visible=False)
        self.cup_goal = sc.add_frame(f"{prefix}/cup_goal", axes_length=0.05, axes_radius=0.002, visible=False)
        self.cup_label = sc.add_label(f"{prefix}/cup_goal/tilt", "", position=(0.0, 0.0, 0.09), visible=False)
        self._path, self._trace_n = None, 0  # the path drawn, the trace's segments coloured
        self._shown = (False, False)  # (push arrow, cup) visible, as made above

    def remove(self) -> None:
        """Every node of the arm's (viser removes a node's children with it: all stand under `prefix`)."""
        for h in (self.frame, self.floor):
            if h is not None:
                h.remove()

    def update(self, snap, trace: bool = True) -> None:
        """Set every node from an arm's Snapshot (call inside `server.atomic()` to send one message)."""
        self.hand.position, self.hand.wxyz = snap.hand, snap.hand_quat
        self.target.position = snap.target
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
        orient = snap.status["orientation"]
        if (pushing, orient) != self._shown:  # set where they change (viser's own check costs more than this)
            self._shown = (pushing, orient)
            self.arrow.visible = pushing
            self.cup.visible = self.cup_goal.visible = self.cup_label.visible = orient
        if orient:
            self.cup_goal.position, self.cup_goal.wxyz = snap.hand + np.array([0, 0, 0.12]), snap.target_quat
            self.cup_label.text = f"cup tilt {tilt_degrees(snap.hand_quat, snap.target_quat):.2f} deg"


def tilt_degrees(quat: np.ndarray, quat_d: np.ndarray) -> float:
    """The angle [deg] between the hand's orientation and the desired one (the cup's tilt)."""
    err = quat_mul(quat, quat_conj(quat_d))
    return float(np.degrees(2 * np.arccos(min(1.0, abs(err[0])))))
