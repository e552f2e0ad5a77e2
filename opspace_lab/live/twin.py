"""An arm's ghost twin: the same law, gains, task, plant and model on the same clock, with nothing pushing or dragging
it, stepped beside its arm one physics step for one (Arm.run), so that the distance between the arm's elbow and the
twin's is what the pushes and drags did and nothing else (the lessons measure a push the same way, against a twin
run without the step's actions: lessons/runner.py).

A twin made with its arm's run (a start, reset, rebuild, restart after divergence, a lesson's step) is built from
the same settings at the same state, so without a push the two are one run, step for step (gap 0). A twin made
while its arm runs (the checkbox turned on) is a fork: the arm's plant state, its delay line, actuator, sensors'
filters and noise stream and its law's references and filters, copied (Twin.fork); only a switch's cross-fade in
progress is not. A bumpless change (controller, gains, gain setting, task) is applied to the twin in the same
call, as to its arm: it never inherits a push. A twin that diverges alone is forked again from its arm.
Pure bookkeeping of one run.Runner: only the simulation thread calls it.
"""

from __future__ import annotations

import numpy as np

from ..run.runner import Runner, StepLog
from .scoring import HISTORY, PLOT_RATE, Ring

ROWS = 16  # the twin's own log: a ring of a few rows (nothing records it; the step writes its row there)


def _copy_arrays(src: object, dst: object) -> None:
    """Each writable array attribute of src into dst's of the same name and shape, in place (a law's references,
    a filter's memory: what the compiled step binds stays bound)."""
    for name, a in vars(src).items():
        b = getattr(dst, name, None)
        if isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape and b.flags.writeable:
            b[...] = a


class Twin:
    """runner: the twin's own Runner (Arm._runner); `gap` samples, at the plots' rate, |elbow - twin's elbow| [m]."""

    def __init__(self, runner: Runner):
        self.runner = runner
        self.log = StepLog(ROWS, runner.robot.n)
        self.gaps = Ring(int(HISTORY * PLOT_RATE), 2)  # t [s], |e - e_twin| [m]
        self.forks = 0  # times it was forked from its arm again after diverging alone

    def fork(self, arm: Runner) -> None:
        """Start at `arm`'s present state: its plant's q, q-dot and clock, task phase, and the step's state (delay
        line, actuator, sensing and its noise stream, the law's references and derivative filters)."""
        r, sim = self.runner, arm.sim
        r.start_at(sim.q(), sim.qd(), arm.t, arm.task_start)
        for a, b in ((arm._pending, r._pending), (arm.counters, r.counters), (arm.tau, r.tau),
                     (arm.tau_new, r.tau_new), (arm.actuator.tau, r.actuator.tau), (arm._reference, r._reference)):
            b[...] = a
        _copy_arrays(arm.sensing, r.sensing)
        r.sensing._row = arm.sensing._row
        r.sensing.rng.bit_generator.state = arm.sensing.rng.bit_generator.state
        _copy_arrays(arm.ctrl, r.ctrl)
        d0, d1 = arm.ctrl.derivative, r.ctrl.derivative
        if d0.mem is not None:
            d1.mem, d1.conf, d1._key = d0.mem.copy(), d0.conf.copy(), d0._key
        q_meas, qd_meas = arm._last_meas
        r._last_meas = (q_meas.copy(), qd_meas.copy())

    def step(self, arm: Runner) -> None:
        """One physics step, at its arm's step (its k before the arm's step); diverged alone: forked again."""
        r = self.runner
        bad, _ = r.step(self.log, r.k % ROWS)
        if bad:
            self.forks += 1
            self.fork(arm)

    def elbow(self) -> np.ndarray:
        """The twin's elbow [m] as its last step logged it (the row its arm's log holds for the same step)."""
        return self.log["elbow"][(self.runner.k - 1) % ROWS]

    def sample(self, t: float, elbow: np.ndarray) -> None:
        """A plot sample at sim time t: the arm's elbow (its log's row of the same step) against the twin's."""
        self.gaps.append((t, float(np.linalg.norm(elbow - self.elbow()))))

    def gap(self) -> np.ndarray:
        """(2, H): the sample times [s] and the elbow's distance from the twin's [m], oldest first."""
        return self.gaps.array().T.copy()
