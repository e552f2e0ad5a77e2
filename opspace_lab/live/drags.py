"""Drags across the arms: a drag grabs one arm's link (a spring to the pointer, Arm.drag_start) and, mirrored,
pushes every other arm with the dragged arm's spring force of that same step, the same force in world
coordinates, at the same point of the same link in that link's coordinates: one push, N laws' answers.

(The page scales a pointer before it posts a drag, 2/3 mm of the spring a pixel: server.pointer.drag_scale.) An arm
pulled far from its target is shown so (far_text), not reset: only a law that blows up resets, or one that leaves
the hand beyond FAR with nothing pulling it (arm.py)."""

from __future__ import annotations

PULLED_FAR = 0.1  # [m] a hand this far from its target under a force is "pulled far"
FAR = 0.5  # [m] (run.runner.MAX_TASK_ERROR) and this far without one: "far from its target"
PULL_GRACE = 2.0  # [s] after a push or drag ends, a hand beyond FAR is still the pull's doing; then a divergence


def far_text(error: float, pushed: bool) -> str | None:
    """What the arm's label adds where its hand is far from its target [m] (None: it is not)."""
    if pushed and error > PULLED_FAR:
        return f"pulled far ({error:.1f} m)"  # in tenths: a new label picture only every 0.1 m
    return f"far from its target ({error:.1f} m)" if error > FAR else None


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

    def step_mirrored(self, steps: int, advance) -> bool:
        """`steps` physics steps of every arm under a mirrored drag, step by step, the dragged arm first: its
        spring's force of each step, from its own state, pushes the others in the same step. advance(arm, 1):
        one step of one arm, False where the lab started over (then so does this)."""
        d = self.dragged
        for _ in range(steps):
            if not advance(self.arms[d], 1):
                return False
            force = self.force_after(self.arms[d])
            for j, a in enumerate(self.arms):
                if j != d:
                    if force is not None and a.runner.sim.push_active:
                        a.runner.sim.set_push_force(force)
                    if not advance(a, 1):
                        return False
        return True

    def force_after(self, dragged) -> object:
        """After the dragged arm's step: its spring's force, for the others' step (None: no drag goes on)."""
        if dragged.drag_owner is None:
            self.end_mirrors("drag end (the dragged arm started over)")
            return None
        return dragged.runner.sim.push_state()[0]
