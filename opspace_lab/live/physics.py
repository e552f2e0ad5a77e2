"""What the page's physics checkboxes ask of the arms (each off by default): the ghost twin (twin.py), the hand's
task-space inertia (Section 3.3, eq. (50)) and the task acceleration controller 5's torque null space leaks into the
task (eq. (48)). Shown is the lab's one set of switches, shared by its arms (a lesson's step keeps it); `observe`
is the per-arm math of a snapshot, run only for what is on, on the controller's own model (control.inertia).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..control.inertia import HandModel, ellipsoid, leak, null_command, task_inertia

LEAKING = 5  # the controller whose torque null space interferes with its task (Section 3.2.3, eq. (48))


@dataclass
class Shown:
    """Which of the physics views are on (the panel's checkboxes; ShowPhysics sets one)."""

    twin: bool = False  # a ghost twin per arm; the elbow plot shows the elbow's distance from it
    inertia: bool = False  # the hand's task-space inertia ellipsoid
    leak: bool = False  # controller 5's eq. (48) acceleration at the hand

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def set(self, what: str, on: bool) -> None:
        if what not in self.names():
            raise ValueError(f"physics view {what!r}: allowed {', '.join(self.names())}")
        setattr(self, what, bool(on))


@dataclass(frozen=True)
class Observed:
    """One arm's physics views at one instant (None: that view is off, or does not apply)."""

    inertia: np.ndarray | None  # (3,) [kg] Lambda's principal values, ascending (position part, eq. (50))
    axes: np.ndarray | None  # (3, 3) their directions as columns (world frame), a rotation
    leak: np.ndarray | None  # (3,) [m/s^2] eq. (48)'s hand acceleration (controller 5 only)


class Observer:
    """The math of one arm's run: its controller's pinocchio model on a data of its own (HandModel), made again
    for a new run (its model may differ: preset, parameter set, model error)."""

    def __init__(self):
        self._model, self._hand = None, None

    def observe(self, runner, shown: Shown) -> Observed:
        """At the plant's present state, on the controller's model (runner.model: not the plant's)."""
        if not (shown.inertia or shown.leak):
            return Observed(None, None, None)
        model = runner.model
        if model is not self._model:
            self._model, self._hand = model, HandModel(model.model, model.frame_id)
        assert self._hand is not None  # made with _model
        q, qd = runner.sim.q(), runner.sim.qd()
        values = axes = acc = None
        try:  # at a singular posture (J losing rank) nothing is shown: the snapshot, and the lab, go on
            M, J = self._hand.terms(q)
            if shown.inertia:
                values, axes = ellipsoid(task_inertia(M, J[:3]))
            if shown.leak and runner.controller == LEAKING:
                g, m = runner.gains, runner.task.m
                xi2 = null_command(q, qd, g.Kqd, g.alpha, g.Kw, g.q_rest)  # eq. (46)
                acc = leak(M, J[:m], xi2)[:3]  # eq. (48) in the task's m dimensions; the arrow: its position part
        except (ValueError, np.linalg.LinAlgError):
            return Observed(None, None, None)
        ok = lambda a: a is None or bool(np.all(np.isfinite(a)))  # noqa: E731
        return Observed(values, axes, acc) if ok(values) and ok(acc) else Observed(None, None, None)
