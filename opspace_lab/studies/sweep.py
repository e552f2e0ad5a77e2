"""Robustness maps: RMS error against one knob or gain, per controller, on any executor."""

from __future__ import annotations

import numpy as np

from ..control.catalog import CONTROLLERS
from ..control.external import column, order_key
from ..control.tasks import TASKS
from ..plant.presets import KNOBS, get_preset
from ..run.parallel import GAIN_NAMES, run_all

PARAMS = KNOBS + GAIN_NAMES


def sweep_specs(param: str, values, controllers, tasks, seeds, preset: str = "ideal") -> list[dict]:
    """Specs for controllers x tasks x values x seeds. param: a knob (the preset's, overridden) or a gain name
    (the paper's gains at the task's setting with that one replaced, for every controller)."""
    if param not in PARAMS:
        raise ValueError(f"unknown sweep parameter {param!r}; allowed: {', '.join(PARAMS)}")
    values = [float(v) for v in values]
    if not values:
        raise ValueError("a sweep needs at least one value")
    specs = []
    for task in tasks:
        for c in controllers:
            for v in values:
                for seed in seeds:
                    spec = dict(task=task, controller=c, preset=preset, seed=seed, label={"param": param, "value": v})
                    if param in KNOBS:
                        get_preset(preset).with_knobs(**{param: v})  # validate
                        spec["knobs"] = {param: v}
                    else:
                        spec["gain_changes"] = {param: v}
                    specs.append(spec)
    return specs


def sweep(param: str, values, controllers=None, tasks=("figure8_slow",), seeds=(0,),
          preset: str = "ideal", workers: int | None = None, dask: str | None = None, progress: bool = True
          ) -> list[dict]:
    """One row per run of sweep_specs; controllers: default every built-in of the catalog."""
    controllers = tuple(CONTROLLERS) if controllers is None else controllers
    return run_all(sweep_specs(param, values, controllers, tasks, seeds, preset), workers=workers, dask=dask,
                   progress=progress)


def sweep_plot(rows: list[dict], path) -> None:
    """RMS position error against the value, one line per controller, one panel per task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(dict.fromkeys(r["task"] for r in rows))
    param = rows[0]["param"]
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.5 * len(tasks), 4.2), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        for c in sorted({r["controller"] for r in rows}, key=order_key):
            pts: dict[float, list[float]] = {}  # the swept value -> the seeds' RMS position errors [m]
            for r in rows:
                if r["task"] == task and r["controller"] == c:
                    v = np.nan if r["diverged"] or r["rms_position_m"] is None else r["rms_position_m"]
                    pts.setdefault(r["value"], []).append(v)
            xs = sorted(pts)
            ax.plot(xs, [1000 * np.mean(pts[x]) for x in xs], "o-", label=column(c), lw=1.2)
        ax.set_title(TASKS[task].label)
        ax.set_xlabel(param)
        ax.set_ylabel("RMS position error [mm]")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Robustness map (gaps: diverged)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
