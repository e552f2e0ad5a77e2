"""The fitted preset `sarcos_fit`, reproduced: `sarcos` plus a constant torque error on the three wrist joints,
its size FITTED to the paper's Table 1 on ONE task, figure8_slow; the other eight tasks are held out.

    search      b over LEVELS [N m] (the same b on each wrist joint), all eight controllers on figure8_slow, seed 0;
                the loss is the mean over controllers of log(ours / paper)^2 (size and ordering together; a
                diverged run counts as infinitely far), and the b with the least loss is chosen
    held out    with the chosen b: the eight other tasks, all controllers, seed 0: per task the Spearman rho of
                ours against the paper's ordering, per controller the mean of ours / paper

`opspace-lab fit-preset` runs both and says whether the search still picks the value stored in
plant.presets.SARCOS_FIT_WRIST_BIAS. This is a fit, not a source: `sarcos` stays the sourced preset.
"""

from __future__ import annotations

import math
from typing import TypedDict

import numpy as np

from ..control.tasks import TASKS
from ..plant.presets import SARCOS_FIT_WRIST_BIAS
from ..run.parallel import run_all
from .bench import PAPER_CONTROLLERS, PAPER_TABLE1, spearman
from .effects import knob_value
from .evidence import baselines, margin

FIT_TASK = "figure8_slow"
LEVELS = tuple(round(0.05 * k, 2) for k in range(11))  # [N m] 0 ... 0.5


def loss(rms: dict[int, float | None], task: str = FIT_TASK) -> float:
    """Mean over controllers of log(ours / paper)^2; inf if any diverged. Every controller of `rms` must be one the
    paper ran (a fit to the paper: KeyError naming any other)."""
    terms = []
    for c, v in rms.items():
        if v is None or not math.isfinite(v) or v <= 0:
            return math.inf
        terms.append(math.log(v / PAPER_TABLE1[task][c]) ** 2)
    return float(np.mean(terms))


def paper_ran(controllers) -> tuple[tuple, list]:
    """(the controllers the paper ran, the others): a fit to Table 1 has nothing to fit a ninth built-in or an own
    law to, so those are left out (and the report says so)."""
    ran = tuple(c for c in controllers if c in PAPER_TABLE1[FIT_TASK])
    return ran, [str(getattr(c, "tag", c)) for c in controllers if c not in ran]


class LevelRow(TypedDict):
    """One level of the search: b [N m], its loss, the runs' RMS position errors [m] by controller (None:
    diverged) and their Spearman rho against the paper's ordering."""

    level: float
    loss: float
    rms_position_m: dict[int, float | None]
    rho: float


class HeldOutTask(TypedDict):
    """One held-out task under `sarcos_fit`: rho, the RMS position errors [m] (None: diverged), the invalid runs."""

    rho: float
    baselines: dict[str, float]  # the trivial predictors' rho (studies.evidence.baselines): split, f8, loo
    margin: float  # rho - max(baselines) (docs/criteria.md; one seed: no seed spread)
    rms_position_m: dict[int, float | None]
    invalid: list[int]


def _rms(rows, key="rms_position_m") -> dict:
    return {r["controller"]: (None if r["diverged"] else r[key]) for r in rows}


def search(levels=LEVELS, controllers=PAPER_CONTROLLERS, workers: int | None = None, progress: bool = True) -> dict:
    """The loss of each level on FIT_TASK, and the chosen level; controllers: those the paper ran (any other is
    left out: `left_out`)."""
    controllers, left_out = paper_ran(controllers)
    specs = [dict(task=FIT_TASK, controller=c, preset="sarcos", seed=0,
                  knobs={"torque_bias": knob_value("torque_bias", b)}, label={"level": float(b)})
             for b in levels for c in controllers]
    rows = run_all(specs, workers=workers, progress=progress)
    table: list[LevelRow] = []
    for b in levels:
        sel = [r for r in rows if r["level"] == float(b)]
        rms = _rms(sel)
        table.append({"level": float(b), "loss": loss(rms), "rms_position_m": rms,
                      "rho": spearman([rms[c] if rms[c] is not None else math.inf for c in controllers],
                                      [PAPER_TABLE1[FIT_TASK][c] for c in controllers])})
    best = min(table, key=lambda r: r["loss"])
    return {"task": FIT_TASK, "levels": [float(b) for b in levels], "table": table, "chosen": best["level"],
            "stored": SARCOS_FIT_WRIST_BIAS, "left_out": left_out}


def held_out(controllers=PAPER_CONTROLLERS, workers: int | None = None, progress: bool = True) -> dict:
    """`sarcos_fit` on the eight tasks it was not fitted to: rho per task, ours / paper per controller, for the
    controllers the paper ran."""
    controllers, _ = paper_ran(controllers)
    tasks = [t for t in TASKS if t != FIT_TASK]
    specs = [dict(task=t, controller=c, preset="sarcos_fit", seed=0) for t in tasks for c in controllers]
    rows = run_all(specs, workers=workers, progress=progress)
    per_task: dict[str, HeldOutTask] = {}
    ratios: dict[int, list[float]] = {c: [] for c in controllers}  # ours / paper, per controller, over the tasks
    for t in tasks:
        rms = _rms([r for r in rows if r["task"] == t])
        vals = [rms[c] if rms[c] is not None else math.inf for c in controllers]
        rho = spearman(vals, [PAPER_TABLE1[t][c] for c in controllers])
        base = baselines(PAPER_TABLE1, t, controllers)
        per_task[t] = {"rho": rho, "baselines": base, "margin": margin(rho, base), "rms_position_m": rms,
                       "invalid": [r["controller"] for r in rows if r["task"] == t and r.get("invalid")]}
        for c in controllers:
            if rms[c] is not None:
                ratios[c].append(rms[c] / PAPER_TABLE1[t][c])
    return {"tasks": tasks, "per_task": per_task,
            "mean_rho": float(np.nanmean([v["rho"] for v in per_task.values()])),
            "ratio_ours_over_paper": {c: (float(np.mean(v)) if v else None) for c, v in ratios.items()},
            "diverged": {t: [c for c, v in d["rms_position_m"].items() if v is None] for t, d in per_task.items()}}


def fit_report(found: dict, held: dict | None) -> str:
    controllers = list(found["table"][0]["rms_position_m"]) if found["table"] else []
    lines = [f"sarcos + b [N m] on each wrist joint, fitted on {found['task']} to the paper's Table 1 "
             "(loss: mean over controllers of log(ours / paper)^2)", "",
             "| b [N m] | loss | rho | " + " | ".join(f"({c}) [mm]" for c in controllers) + " |",
             "|---|---|---|" + "---|" * len(controllers)]
    for r in found["table"]:
        cells = ["div." if v is None else f"{1000 * v:.1f}" for v in r["rms_position_m"].values()]
        lines.append(f"| {r['level']:g} | {r['loss']:.3f} | {r['rho']:+.2f} | " + " | ".join(cells) + " |")
    if found.get("left_out"):
        lines += ["", f"left out (no value in the paper's Table 1): {', '.join(found['left_out'])}"]
    same = "the same as" if abs(found["chosen"] - found["stored"]) < 1e-12 else "DIFFERENT from"
    lines += ["", f"chosen b = {found['chosen']:g} N m, {same} the stored SARCOS_FIT_WRIST_BIAS = "
                  f"{found['stored']:g} N m"]
    if held:
        lines += ["", "Held out (`sarcos_fit`, the eight other tasks, seed 0):", "",
                  "| task | rho | strongest trivial predictor | margin | diverged | invalid |",
                  "|---|---|---|---|---|---|"]
        for t, d in held["per_task"].items():
            defined = {k: v for k, v in d["baselines"].items() if np.isfinite(v)}
            best = max(defined, key=lambda k: defined[k]) if defined else None
            lines.append(f"| {t} | {d['rho']:+.2f} | {f'{best} {defined[best]:+.2f}' if best else 'n/a'} | "
                         f"{d['margin']:+.2f} | {d.get('diverged', held['diverged'][t]) or '-'} | "
                         f"{d['invalid'] or '-'} |")
        lines += ["", f"mean rho over the held-out tasks {held['mean_rho']:+.2f} (mean margin over the strongest "
                  f"trivial predictor {np.nanmean([d['margin'] for d in held['per_task'].values()]):+.2f}, "
                  "docs/criteria.md); ours / paper per controller: "
                  + ", ".join(f"({c}) {v:.2f}" if v is not None else f"({c}) -"
                              for c, v in held["ratio_ours_over_paper"].items())]
    return "\n".join(lines)


__all__ = ["FIT_TASK", "LEVELS", "fit_report", "held_out", "loss", "search"]
