"""The family's error taken apart (issue 39): the `robot` family with one part of its error removed at a time,
each variant on every task, controller and seed, judged by the criteria fixed before it ran (docs/criteria.md).

    family            the family as it is
    plant_g           the controller's g(q) from the plant's own inertials; its M(q) and C(q, q-dot) still the
                      identified set's (run.plant_terms: exact, checked against MuJoCo)
    plant_M           the controller's M(q) from the plant's; its C + g still the identified set's
    plant_rigid_body  M, C and g from the plant's: no rigid-body model error
    no_friction       the plant's joint friction (viscous and Coulomb) removed
    ideal_sensing     no sensor noise, no Butterworth filter on q and q-dot, no filter on the numerical
                      derivatives, no delay (the actuator's lag and the 540 Hz rate kept)

Per variant (`summarize`): Table 1's rho per task and its mean over the held-out tasks, rho within 3-8, the
margins over the strongest trivial predictor with the seed spread (studies.evidence.agreement), Table 2's, the
split (held, group ratio), the fast/slow ratios and their median over the bad group (the speed dependence), and
Fig. 6's five smallest steady offsets; `verdicts` applies docs/criteria.md's rules against the family.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..control.tasks import TASKS
from ..plant.presets import Preset, get_preset
from .bench import PAPER_CONTROLLERS, PAPER_TABLE1, PAPER_TABLE2
from .evidence import BAD, FAST_SLOW, GOOD, agreement, evidence, mean_of
from .family import add_steady_offsets, cells, medians, seed_rhos, specs

VARIANTS: dict[str, dict] = {  # name -> the Preset fields it changes (docs/criteria.md's table)
    "family": {},
    "plant_g": {"model_from_plant": "g"},
    "plant_M": {"model_from_plant": "M"},
    "plant_rigid_body": {"model_from_plant": "all"},
    "no_friction": {"plant_friction": None},
    "ideal_sensing": {"sensor_noise": 0.0, "filter_cutoff": None, "derivative_cutoff": None, "delay": 0},
}
# docs/criteria.md's thresholds, fixed before the ablation ran
SPLIT_GONE_HELD = 2  # a variant that holds the split on at most this many of the 9 tasks ...
SPLIT_GONE_RATIO, SPLIT_GONE_TASKS = 1.5, 6  # ... and has a group ratio below 1.5 on at least 6 of 9 lost it
CONTRIBUTES = 2 / 3  # the median group ratio below 2/3 of the family's: the part contributes to the split
SPEED_S, SPEED_CELL, SPEED_CELLS = 1.2, 1.05, 15  # shows the speed dependence: S >= 1.2, 15 of 20 cells > 1.05


def variant(preset: str | Preset, name: str) -> Preset:
    """The preset with one part of its error removed (VARIANTS[name])."""
    if name not in VARIANTS:
        raise ValueError(f"unknown ablation variant {name!r}; allowed: {', '.join(VARIANTS)}")
    pre = get_preset(preset)
    return replace(pre, name=pre.name if name == "family" else f"{pre.name}_{name}", **VARIANTS[name])


def ablation_specs(preset="robot", variants=None, controllers=PAPER_CONTROLLERS, tasks=None, seeds=(0, 1, 2),
                   duration: float | None = None) -> list[dict]:
    """The specs of every variant's grid (family.specs), each labelled with its variant; duration: every run's
    sim time [s] (default: the task's)."""
    out = []
    for name in variants or VARIANTS:
        pre = variant(preset, name)
        for s in specs(pre, list(controllers), list(tasks or TASKS), list(seeds)):
            s["label"] = {**s.get("label", {}), "variant": name}
            if duration is not None:
                s["duration"] = float(duration)
            out.append(s)
    return out


def ablate(preset="robot", variants=None, controllers=PAPER_CONTROLLERS, tasks=None, seeds=(0, 1, 2),
           duration: float | None = None, workers: int | None = None, progress: bool = True) -> list[dict]:
    """Every variant's rows (run.parallel.run_all), each step row with its steady offset."""
    from ..run.parallel import run_all

    rows = run_all(ablation_specs(preset, variants, controllers, tasks, seeds, duration), workers=workers,
                   progress=progress)
    return add_steady_offsets(rows)


def group_ratio(row: dict) -> float:
    """The median error of {3, 4, 6, 7, 8} over that of {1, 2, 5} (controller -> value; nan if either is
    missing)."""
    bad, good = [row[c] for c in BAD if c in row], [row[c] for c in GOOD if c in row]
    return float(np.median(bad) / np.median(good)) if bad and good else float("nan")


def speed(measured: dict, paper: dict = PAPER_TABLE1) -> dict:
    """The bad group's fast/slow ratios (controller -> pair -> ratio), their median S and the count of cells
    above SPEED_CELL, and whether that shows the paper's speed dependence (docs/criteria.md)."""
    ratios = {f"{f}/{s}": {c: measured[f][c] / measured[s][c] for c in BAD if c in measured[f] and c in measured[s]}
              for f, s in FAST_SLOW if f in measured and s in measured and f in paper}
    cells_ = [v for row in ratios.values() for v in row.values() if np.isfinite(v)]
    S = float(np.median(cells_)) if cells_ else float("nan")
    above = sum(v > SPEED_CELL for v in cells_)
    shows = bool(cells_) and S >= SPEED_S and above >= SPEED_CELLS * len(cells_) / 20
    return {"ratios": ratios, "S": S, "cells_above": int(above), "cells": len(cells_), "shows": bool(shows)}


def five_smallest(steady: dict) -> list:
    """The five controllers of 1-8 with the smallest median steady offset, smallest first (controller -> m)."""
    return sorted((c for c in steady if c in PAPER_CONTROLLERS and np.isfinite(steady[c])),
                  key=lambda c: steady[c])[:5]


def summarize(rows: list[dict]) -> dict:
    """One variant's numbers (its rows): see the module docstring."""
    m1 = {t: {c: v for c, v in row.items() if c in PAPER_CONTROLLERS} for t, row in
          medians(cells(rows, "rms_position_m")).items()}
    m2 = {t: {c: v for c, v in row.items() if c in PAPER_CONTROLLERS} for t, row in
          medians(cells([r for r in rows if r["task"] in PAPER_TABLE2], "rms_orientation")).items()}
    ev = evidence(m1, m2 or None)
    tasks1 = ev["table1"]["tasks"]
    agree = {"table1": agreement(tasks1, seed_rhos(rows, "rms_position_m", PAPER_TABLE1),
                                 seed_rhos(rows, "rms_position_m", PAPER_TABLE1, True))}
    if "table2" in ev:
        agree["table2"] = agreement(ev["table2"]["tasks"], seed_rhos(rows, "rms_orientation", PAPER_TABLE2),
                                    seed_rhos(rows, "rms_orientation", PAPER_TABLE2, True),
                                    held=tuple(ev["table2"]["tasks"]))
    held = agree["table1"]["held_out"]
    steady = medians(cells(rows, "steady_offset_m")).get("step", {})
    ratio = {t: group_ratio(row) for t, row in m1.items()}
    return {
        "seeds": sorted({r["seed"] for r in rows}), "runs": len(rows),
        "diverged": sum(bool(r["diverged"]) for r in rows),
        "table1_median_m": {t: {str(c): v for c, v in row.items()} for t, row in m1.items()},
        "rho": {t: e["rho"] for t, e in tasks1.items()}, "mean_rho": mean_of([tasks1[t]["rho"] for t in held]),
        "rho_within": {t: e["rho_within"] for t, e in tasks1.items()},
        "mean_rho_within": mean_of([tasks1[t]["rho_within"] for t in held]),
        "mean_margin": mean_of([tasks1[t]["margin"] for t in held]),
        "evidence": ev, "agreement": agree,
        "split": {"held": {t: e["split_held"] for t, e in tasks1.items()},
                  "held_count": sum(bool(e["split_held"]) for e in tasks1.values()),
                  "five_below_bad_count": sum(bool(e["five_beats_bad"]) for e in tasks1.values()),
                  "group_ratio": ratio, "median_group_ratio": float(np.median(list(ratio.values())))},
        "speed": speed(m1),
        "fig6": {"steady_offset_m": {str(c): v for c, v in steady.items()}, "five_smallest": five_smallest(steady),
                 "five_is_smallest": bool(five_smallest(steady)[:1] == [5])},
    }


def split_verdict(v: dict, family: dict) -> str:
    """docs/criteria.md: 'makes', 'contributes' or 'does not matter' for the part a variant removes (v, family:
    summarize's)."""
    s = v["split"]
    low = sum(r < SPLIT_GONE_RATIO for r in s["group_ratio"].values())
    if s["held_count"] <= SPLIT_GONE_HELD and low >= SPLIT_GONE_TASKS:
        return "makes"
    if s["median_group_ratio"] < CONTRIBUTES * family["split"]["median_group_ratio"]:
        return "contributes"
    return "does not matter"


def speed_verdict(v: dict, family: dict) -> str:
    """docs/criteria.md: 'makes' (the family shows it, the variant not), 'masks' (the reverse) or 'neither'."""
    if family["speed"]["shows"] and not v["speed"]["shows"]:
        return "makes"
    if v["speed"]["shows"] and not family["speed"]["shows"]:
        return "masks"
    return "neither"


def summary(rows: list[dict]) -> dict:
    """variant -> summarize(its rows), with the verdicts against the `family` variant where it ran."""
    names = list(dict.fromkeys(r["variant"] for r in rows))
    out = {name: summarize([r for r in rows if r["variant"] == name]) for name in names}
    if "family" in out:
        for name, v in out.items():
            if name != "family":
                v["verdict"] = {"split": split_verdict(v, out["family"]), "speed": speed_verdict(v, out["family"])}
    return out


def _f(x, fmt="+.2f") -> str:
    return "n/a" if x is None or not np.isfinite(x) else format(x, fmt)


def markdown(summ: dict) -> str:
    """The variant table: mean rho and margin, agreement counts, the split, the speed dependence, Fig. 6."""
    first = next(iter(summ.values()), None)
    n = len(first["agreement"]["table1"]["held_out"]) if first else 0
    k = len(first["rho"]) if first else 0
    lines = [f"| variant | mean rho ({n} held-out) | mean margin | counts (of {n}) | rho within 3-8 | counts within | "
             f"split held (of {k}) | median group ratio | fast/slow S of 3-8 | cells > 1.05 | Fig. 6's five smallest "
             "| split / speed verdict |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, v in summ.items():
        a, s, sp = v["agreement"]["table1"], v["split"], v["speed"]
        verdict = v.get("verdict", {})
        lines.append(f"| {name} | {_f(v['mean_rho'])} | {_f(v['mean_margin'])} | {a['counts']} | "
                     f"{_f(v['mean_rho_within'])} | {a['counts_within']} | {s['held_count']} | "
                     f"{_f(s['median_group_ratio'], '.2f')} | {_f(sp['S'], '.2f')} | {sp['cells_above']} of "
                     f"{sp['cells']} | {', '.join(map(str, v['fig6']['five_smallest']))} | "
                     f"{verdict.get('split', '-')} / {verdict.get('speed', '-')} |")
    lines += ["", "Medians over the seeds. margin: rho - max(split, figure8_slow column, the paper's other tasks' "
              "mean); counts: tasks whose margin exceeds the seed spread (docs/criteria.md: an agreement needs 6 "
              "of 8); group ratio: median error of 3-8 over that of 1, 2, 5 (paper 1.91-2.91); S: the median "
              "fast/slow ratio of 3-8 (paper 1.34). Verdicts by docs/criteria.md against `family`."]
    return "\n".join(lines)


__all__ = ["VARIANTS", "ablate", "ablation_specs", "group_ratio", "markdown", "speed", "summarize", "summary",
           "variant"]
