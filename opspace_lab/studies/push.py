"""The compliance push test (the paper's Extension 5): push the elbow during the slow figure 8.

The paper's claims to check: task-space controllers keep the hand on its path while the elbow yields (the null
space is compliant); the velocity-based controllers feel stiff and overdamped in the null space.

Each controller runs `figure8_slow` twice on the same plant, without and with the push; the differences of the
two runs isolate the push's effect:
    elbow displacement  |elbow_push(t) - elbow_free(t)|   peak: null-space compliance [m]
    hand deviation      |p_push(t) - p_free(t)|           peak: task-space rejection [m]
    recovery time       from the end of the push until the elbow displacement stays below 10 % of its peak
"""

from __future__ import annotations

import numpy as np

from ..control.catalog import CONTROLLERS
from ..control.external import column, is_law, tag_of
from ..plant.knobs import as_knobs
from ..plant.presets import PUSH, Push
from ..run.parallel import run_all

TASK = "figure8_slow"
RECOVERED = 0.1  # fraction of the peak elbow displacement


def push_pair(spec: dict) -> dict:
    """Run one controller without and with the push; the metrics and (decimated) traces."""
    from ..run.experiment import run_experiment

    spec = dict(spec)
    push = spec.pop("push")
    free = run_experiment(TASK, **spec)
    pushed = run_experiment(TASK, push=push, **spec)
    return push_metrics(free, pushed, push, spec["controller"])


def push_metrics(free, pushed, push: Push, controller) -> dict:
    """The push test's measures from the two runs (RunResults) of one controller, without and with `push`."""
    n = min(len(free.t), len(pushed.t))
    t = pushed.t[:n]
    d_elbow = np.linalg.norm(pushed.elbow[:n] - free.elbow[:n], axis=1)
    d_hand = np.linalg.norm(pushed.p[:n] - free.p[:n], axis=1)
    after = t >= push.start
    peak_elbow = float(d_elbow[after].max()) if after.any() else 0.0
    end = push.start + push.duration
    above = np.nonzero((t >= end) & (d_elbow > RECOVERED * peak_elbow))[0]
    recovery = float(t[above[-1]] - end) if len(above) else 0.0
    if len(above) and above[-1] == n - 1:
        recovery = float("inf")  # not recovered by the end of the run
    step = 10
    peak_hand = float(d_hand[after].max()) if after.any() else 0.0
    return {
        "controller": tag_of(controller), "peak_elbow_m": peak_elbow, "peak_hand_m": peak_hand,
        "recovery_s": recovery, "diverged": bool(free.diverged or pushed.diverged),
        "applied_force_N": float(np.linalg.norm(pushed.push_force, axis=1).max()),
        "trace": {"t": t[::step].tolist(), "elbow": d_elbow[::step].tolist(), "hand": d_hand[::step].tolist()},
    }


def push_test(controllers=None, preset: str = "ideal", force: float | None = None, seed: int = 0,
              workers: int | None = None, progress: bool = True, knobs=None) -> list[dict]:
    """The push test for each controller (default: every built-in of the catalog); `force` [N] scales the scripted
    push's magnitude; knobs (a Knobs or a dict) on top of the preset."""
    controllers = tuple(CONTROLLERS) if controllers is None else controllers
    push = PUSH
    if force is not None:
        if not (np.isfinite(force) and force > 0):
            raise ValueError(f"push force must be a positive number [N], got {force!r}")
        push = Push(PUSH.body, PUSH.point, (float(force), 0.0, 0.0), PUSH.start, PUSH.duration)
    knobs = as_knobs(knobs).set()
    specs = [dict(controller=c, preset=preset, seed=seed, push=push, knobs=knobs) for c in controllers]
    return run_all(specs, workers=workers, progress=progress, fn=push_pair)


def push_table(rows: list[dict]) -> str:
    lines = ["| controller | peak elbow displacement [mm] | peak hand deviation [mm] | recovery [s] |",
             "|---|---|---|---|"]
    for r in rows:
        rec = "not recovered" if not np.isfinite(r["recovery_s"]) else f"{r['recovery_s']:.2f}"
        div = " (diverged)" if r["diverged"] else ""
        c = r["controller"]
        name = column(c) if is_law(c) else f"({c}) {CONTROLLERS[c].label}"
        lines.append(f"| {name}{div} | "
                     f"{1000 * r['peak_elbow_m']:.1f} | {1000 * r['peak_hand_m']:.2f} | {rec} |")
    return "\n".join(lines)


def push_plot(rows: list[dict], path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for r in rows:
        tr = r["trace"]
        name = column(r["controller"])
        a.plot(tr["t"], np.array(tr["elbow"]) * 1000, label=name, lw=1.3)
        b.plot(tr["t"], np.array(tr["hand"]) * 1000, label=name, lw=1.3)
    for ax in (a, b):
        ax.set_xlim(PUSH.start - 1.0, PUSH.start + 4.0)
        ax.axvspan(PUSH.start, PUSH.start + PUSH.duration, color="0.85", zorder=0)
        ax.grid(alpha=0.3)
    a.set_ylabel("elbow displacement [mm]")
    b.set_ylabel("hand deviation [mm]")
    b.set_xlabel("t [s]")
    a.set_title(f"Push test: {abs(PUSH.force[0]):g} N at the elbow during {TASK} (gray: the push)")
    a.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
