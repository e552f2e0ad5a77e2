"""The physics views drawn (the panel's checkboxes, live/physics.py; each off by default): every arm's ghost twin as
a translucent copy of its links, the hand's task-space inertia as an ellipsoid, and controller 5's null-space leak
as an arrow at the hand. Like the arms' links (scene.ArmRow), each is one batched node with one instance per arm,
made the first time a snapshot carries it: a view never turned on costs nothing, one turned off is hidden.

    ellipsoid   centred at the hand, its axes Lambda's eigenvectors, its semi-axes INERTIA_SCALE [m per kg] times
                Lambda's eigenvalues [kg] (the position part, (J_p M^-1 J_p^T)^-1 of eq. (50), on the controller's
                model). Lambda, not its inverse (the mobility): the long axis is where the hand is heaviest, the
                direction in which a push moves it least, and Lambda is eq. (50)'s M-bar, with which the force
                laws 6-8 turn the task acceleration into a force (eq. (53)). At the default posture 1.5, 2.1 and 5.8
                kg: semi-axes of 4.6, 6.2 and 17 cm.
    leak        from the hand, LEAK_SCALE [m per m/s^2] times eq. (48)'s hand acceleration (at most LEAK_MAX long,
                its direction kept): about 0.07 m/s^2 (3.5 cm) on the slow figure 8, 0.26 on the fast one.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..control.inertia import rotation_wxyz
from ..model.geometry import visual_geoms
from .meshes import body_mesh, sphere

GHOST = (50, 55, 75)  # the twins' links: a translucent dark slate, a shadow told from every tinted arm
GHOST_OPACITY = 0.45
GHOST_SCALE = 1.03  # the ghost's links a little larger than the arm's about each link's frame: where the two
#                     coincide the ghost is a film over the arm, not a surface at the arm's own depth (z-fighting)
ELLIPSOID = (240, 170, 0)  # gold: no controller's colour (record.palette)
ELLIPSOID_OPACITY = 0.4
INERTIA_SCALE = 0.03  # [m per kg] of the ellipsoid's semi-axes
INERTIA_MAX = 0.4  # [m] the longest semi-axis drawn (13 kg): near a singular posture Lambda grows without bound
LEAK = (20, 20, 20)  # the leak's arrow: near black (a push's arrow is red)
LEAK_SCALE = 0.5  # [m per m/s^2]
LEAK_MAX = 0.3  # [m] the longest arrow drawn


def leak_arrow(hand: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """(2, 3): from the hand, LEAK_SCALE times the acceleration, capped at LEAK_MAX along it."""
    d = LEAK_SCALE * np.asarray(acc, float)
    n = float(np.linalg.norm(d))
    if n > LEAK_MAX:
        d *= LEAK_MAX / n
    return np.stack([hand, hand + d])


class PhysicsView:
    """The row's physics nodes: `twins` (one batched mesh per body, instance i = arm i, as ArmRow.links),
    `ellipsoids` (one batched unit sphere, scaled per axis), `leaks` (one arrows node, an arrow per leaking arm)."""

    def __init__(self, server, sim, offsets: np.ndarray, colors):
        """colors(rgb, n): n instances' colours as a single node would show rgb (scene.instance_colors)."""
        self.scene, self.sim, self.offsets, self.colors = server.scene, sim, np.asarray(offsets, float), colors
        self.twins: dict[str, Any] = {}  # body -> its batched mesh (viser's handles)
        self.ellipsoids: Any = None
        self.leaks: Any = None

    def _made_twins(self) -> dict:
        if not self.twins:
            n, rest = len(self.offsets), np.tile([1.0, 0.0, 0.0, 0.0], (len(self.offsets), 1))
            geoms = visual_geoms(self.sim.model)
            for body in self.sim.body_names:
                v, f, _ = body_mesh([g for g in geoms if g.body == body])
                self.twins[body] = self.scene.add_batched_meshes_simple(
                    f"/physics/twins/{body}", v, f, batched_wxyzs=rest, batched_positions=self.offsets.copy(),
                    batched_colors=self.colors(GHOST, n), opacity=GHOST_OPACITY, lod="off",
                    cast_shadow=False, receive_shadow=False)
        return self.twins

    def _made_ellipsoids(self):
        if self.ellipsoids is None:
            n = len(self.offsets)
            self.ellipsoids = self.scene.add_batched_meshes_simple(
                "/physics/inertia", *sphere(1.0), np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), self.offsets.copy(),
                batched_scales=np.zeros((n, 3)), batched_colors=self.colors(ELLIPSOID, n),
                opacity=ELLIPSOID_OPACITY, lod="off", cast_shadow=False, receive_shadow=False)
        return self.ellipsoids

    def _made_leaks(self):
        if self.leaks is None:
            self.leaks = self.scene.add_arrows("/physics/leak", np.zeros((1, 2, 3)), LEAK, shaft_radius=0.005,
                                               head_radius=0.013, head_length=0.025)
        return self.leaks

    def update(self, snaps) -> None:
        """Each view from the arms' Snapshots (inside the row's `server.atomic()`): shown where a snapshot carries
        it, hidden where none does."""
        self._twins(snaps)
        self._ellipsoids(snaps)
        self._leaks(snaps)

    def _twins(self, snaps) -> None:
        on = [s.twin_xpos is not None for s in snaps]
        if not any(on):
            for h in self.twins.values():
                if h.visible:
                    h.visible = False
            return
        twins = self._made_twins()
        xpos = np.stack([s.twin_xpos if s.twin_xpos is not None else s.xpos for s in snaps])
        xquat = np.stack([s.twin_xquat if s.twin_xquat is not None else s.xquat for s in snaps])
        scales = GHOST_SCALE * np.array(on, float)  # an arm without a twin (an own law): its instance at scale 0
        for j, h in enumerate(twins.values()):
            h.batched_positions = xpos[:, j] + self.offsets
            h.batched_wxyzs = xquat[:, j]
            h.batched_scales = scales
            if not h.visible:
                h.visible = True

    def _ellipsoids(self, snaps) -> None:
        on = [s.inertia is not None for s in snaps]
        if not any(on):
            if self.ellipsoids is not None and self.ellipsoids.visible:
                self.ellipsoids.visible = False
            return
        h = self._made_ellipsoids()
        n = len(snaps)
        scales, wxyz = np.zeros((n, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        for i, s in enumerate(snaps):
            if s.inertia is not None:
                scales[i], wxyz[i] = np.minimum(INERTIA_SCALE * s.inertia, INERTIA_MAX), rotation_wxyz(s.inertia_axes)
        h.batched_positions = np.stack([s.hand for s in snaps]) + self.offsets
        h.batched_wxyzs, h.batched_scales = wxyz, scales
        if not h.visible:
            h.visible = True

    def _leaks(self, snaps) -> None:
        arrows = [leak_arrow(s.hand + o, s.leak) for s, o in zip(snaps, self.offsets) if s.leak is not None]
        if not arrows:
            if self.leaks is not None and self.leaks.visible:
                self.leaks.visible = False
            return
        h = self._made_leaks()
        h.points = np.array(arrows, dtype=np.float32)
        if not h.visible:
            h.visible = True

    def remove(self) -> None:
        for h in [*self.twins.values(), self.ellipsoids, self.leaks]:
            if h is not None:
                h.remove()
