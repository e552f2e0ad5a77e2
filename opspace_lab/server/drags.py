"""Drags across the arms: a drag grabs one arm's link (a spring to the pointer, Arm.drag_start) and, mirrored,
pushes every other arm with the dragged arm's spring force of that same step, the same force in world
coordinates, at the same point of the same link in that link's coordinates: one push, N laws' answers."""

from __future__ import annotations


class Drags:
    def __init__(self, arms):
        self.arms = arms
        self.mirror = True  # a drag on one arm pushes every arm alike
        self.dragged: int | None = None  # the arm whose spring the others follow

    def start(self, client: int, body: str, grab, pointer, arm) -> None:
        if isinstance(arm, bool) or not isinstance(arm, int) or not 0 <= arm < len(self.arms):
            raise ValueError(f"drag on arm {arm!r}: allowed 0 to {len(self.arms) - 1}")
        self.end_mirrors("drag end (another drag began)")
        self.arms[arm].drag_start(client, body, grab, pointer)
        if not self.mirror:
            return
        row = self.arms[arm].runner.sim.perturbation()  # force, point, link, local point
        local = row[7:10].copy()
        self.dragged = arm
        for j, a in enumerate(self.arms):
            if j != arm:
                a.mirror_push(body, local, row[0:3])
                a.event(f"drag start (mirrored from arm {arm + 1}): {body} at ({local[0]:.3f}, {local[1]:.3f}, "
                        f"{local[2]:.3f}) m in its frame")

    def update(self, client: int, pointer) -> None:
        for a in (self.arms[self.dragged],) if self.dragged is not None else self.arms:
            a.drag_update(client, pointer)

    def end(self, client: int, why: str) -> None:
        for a in self.arms:
            a.drag_end(client, why)
        self.end_mirrors("drag end (mirrored)")

    def end_mirrors(self, text: str) -> None:
        if self.dragged is not None:
            for j, a in enumerate(self.arms):
                if j != self.dragged:
                    a.end_mirror(text)
            self.dragged = None

    def force_after(self, dragged) -> object:
        """After the dragged arm's step: its spring's force, for the others' step (None: no drag goes on)."""
        if dragged.drag_owner is None:
            self.end_mirrors("drag end (the dragged arm started over)")
            return None
        return dragged.runner.sim.push_state()[0]
