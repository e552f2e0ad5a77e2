"""Evidence that can fail, beside every rank agreement with the paper's Tables 1 and 2 (issue 24).

A Spearman rho between our ordering of the eight controllers and the paper's says little by itself: the paper's
tables are dominated by one split, {1, 2, 5} good and {3, 4, 6, 7, 8} bad, which any model that separates those
two groups reproduces. So beside each rho:

    baseline_f8   rho of the paper's own figure8_slow column used as the prediction of another task's column
                  (what a lab that got only figure8_slow right, and said nothing else, would score)
    baseline_split  rho of the binary prediction {1, 2, 5} = 0, {3, ..., 8} = 1 (tied within each group)
    baseline_loo  rho of the mean of the paper's other tasks' columns (leave one out: for task k the mean over
                  j != k of the same table's columns, controller by controller)
    margin        rho - max(the defined baselines): an agreement counts on a task when it exceeds the seed
                  spread (the standard deviation of the per-seed rho; docs/criteria.md)
    rho_within    rho over {3, 4, 6, 7, 8} only: the order inside the bad group, which the split cannot predict
    fast/slow     per controller, the fast task's error over the slow one's (the paper's speed dependence)
    ours/paper    every cell's ratio

All of it is computed from a `measured` table (task -> controller -> value [m]; inf: diverged), so the same
functions serve a single preset's means and a family's medians. Only the controllers the paper ran (its tables'
keys, bench.PAPER_CONTROLLERS) enter: a ninth built-in or an own law has no paper value to agree with.
"""

from __future__ import annotations

import numpy as np

from .bench import PAPER_CONTROLLERS, PAPER_TABLE1, PAPER_TABLE2, spearman

GOOD, BAD = (1, 2, 5), (3, 4, 6, 7, 8)  # the paper's two groups (Section 6.2)
SPLIT = {c: 0.0 if c in GOOD else 1.0 for c in PAPER_CONTROLLERS}
FAST_SLOW = (("figure8_fast", "figure8_slow"), ("star_fast_high", "star_slow_high"),
             ("star_fast_low", "star_slow_low"), ("figure8_orient_fast", "figure8_orient_slow"))


def _rho(values: dict, reference: dict, controllers) -> float:
    cs = [c for c in controllers if c in values and c in reference]
    return spearman([values[c] for c in cs], [reference[c] for c in cs])


def paper_column(paper: dict, task: str) -> dict[int, float]:
    """controller -> the paper's value in `task` (a copy of the table's row)."""
    return dict(paper[task])


def loo_column(paper: dict, task: str) -> dict[int, float]:
    """controller -> the mean of the paper's other tasks' values (every task of `paper` but `task` that has the
    controller): the leave-one-out predictor of `task`'s column."""
    others = [row for t, row in paper.items() if t != task]
    cs = sorted({c for row in others for c in row})
    return {c: float(np.mean([row[c] for row in others if c in row])) for c in cs}


def baselines(paper: dict, task: str, controllers=PAPER_CONTROLLERS, within: bool = False) -> dict[str, float]:
    """The trivial predictors' rho against the paper's column of `task`, over `controllers` (within: over those
    in BAD, where the split is tied and left out): split, f8 (Table 1's figure8_slow column; nan for that task of
    Table 1, its own column) and loo (loo_column). Pure: the paper's numbers alone."""
    ref = paper_column(paper, task)
    cs = [c for c in controllers if c in ref and (c in BAD or not within)]
    own = task == "figure8_slow" and paper is PAPER_TABLE1
    out = {} if within else {"split": _rho(SPLIT, ref, cs)}
    out["f8"] = float("nan") if own else _rho(paper_column(PAPER_TABLE1, "figure8_slow"), ref, cs)
    out["loo"] = _rho(loo_column(paper, task), ref, cs)
    return out


def margin(rho: float, base: dict | list) -> float:
    """rho - max(the defined baselines); nan where rho or every baseline is undefined."""
    vals = [v for v in (base.values() if isinstance(base, dict) else base) if np.isfinite(v)]
    return float(rho - max(vals)) if vals and np.isfinite(rho) else float("nan")


def seed_spread(values) -> float:
    """The standard deviation (ddof 1) of the per-seed values; nan for fewer than two."""
    v = [x for x in values if np.isfinite(x)]
    return float(np.std(v, ddof=1)) if len(v) > 1 else float("nan")


def task_evidence(measured: dict, paper: dict = PAPER_TABLE1, controllers=PAPER_CONTROLLERS) -> dict:
    """task -> {rho, rho_within, baseline_f8, baseline_split, baseline_loo, margin, and the within ones}: each over
    the `controllers` the task's row and the paper's have (the within-group ones over those in BAD); nan where
    undefined (fewer than three, a tie)."""
    out = {}
    for task, row in measured.items():
        if task not in paper:
            continue
        ref = paper_column(paper, task)
        cs = [c for c in controllers if c in row and c in ref]
        within = [c for c in cs if c in BAD]
        base, base_w = baselines(paper, task, cs), baselines(paper, task, cs, within=True)
        rho, rho_w = _rho(row, ref, cs), _rho(row, ref, within)
        out[task] = {
            "rho": rho, "rho_within": rho_w,
            "baseline_f8": base["f8"], "baseline_split": base["split"], "baseline_loo": base["loo"],
            "baseline_f8_within": base_w["f8"], "baseline_loo_within": base_w["loo"],
            "margin": margin(rho, base), "margin_within": margin(rho_w, base_w),
            "split_held": _below([row[c] for c in cs if c in GOOD], [row[c] for c in within]),
            "five_beats_bad": _below([row[5]] if 5 in row else [], [row[c] for c in within]),
        }
    return out


def agreement(tasks: dict, per_seed: dict, per_seed_within: dict | None = None, held: tuple = ()) -> dict:
    """The criterion of docs/criteria.md over task_evidence's `tasks` and the per-seed rhos (task -> list): per
    task its margin, seed spread and whether it counts (margin > spread), and the count over the `held` tasks
    (default: all but figure8_slow), for the whole table and within BAD."""
    held = held or tuple(t for t in tasks if t != "figure8_slow")
    out: dict = {"tasks": {}, "held_out": list(held)}
    for t, e in tasks.items():
        s, sw = seed_spread(per_seed.get(t, [])), seed_spread((per_seed_within or {}).get(t, []))
        out["tasks"][t] = {"margin": e["margin"], "seed_spread": s, "counts": _counts(e["margin"], s),
                           "margin_within": e["margin_within"], "seed_spread_within": sw,
                           "counts_within": _counts(e["margin_within"], sw)}
    for key in ("counts", "counts_within"):
        out[key] = sum(bool(out["tasks"][t][key]) for t in held if t in out["tasks"])
    return out


def _counts(m: float, s: float) -> bool:
    """margin > seed spread (one seed: spread 0)."""
    return bool(np.isfinite(m) and m > (s if np.isfinite(s) else 0.0))


def _below(a: list, b: list) -> bool | None:
    """Every value of a below every value of b (None when either is empty)."""
    return None if not a or not b else bool(max(a) < min(b))


def fast_slow(measured: dict, paper: dict = PAPER_TABLE1, controllers=PAPER_CONTROLLERS) -> dict:
    """'fast/slow' -> controller -> {ours, paper}: the fast task's error over the slow one's, for the controllers
    the paper ran."""
    out = {}
    for fast, slow in FAST_SLOW:
        if fast in measured and slow in measured and fast in paper:
            out[f"{fast}/{slow}"] = {c: {"ours": measured[fast][c] / measured[slow][c],
                                         "paper": paper[fast][c] / paper[slow][c]}
                                     for c in controllers if c in measured[fast] and c in measured[slow]
                                     and c in paper[fast] and c in paper[slow]}
    return out


def ratios(measured: dict, paper: dict = PAPER_TABLE1) -> dict:
    """task -> controller -> ours / paper, for the controllers the paper ran."""
    return {t: {c: v / paper[t][c] for c, v in row.items() if c in paper[t]}
            for t, row in measured.items() if t in paper}


def mean_of(values) -> float:
    """Mean over the defined values (nan if none)."""
    v = [x for x in values if np.isfinite(x)]
    return float(np.mean(v)) if v else float("nan")


def _f(x: float, fmt: str = "+.2f") -> str:
    return "n/a" if not np.isfinite(x) else format(x, fmt)


def evidence_markdown(ev: dict, title: str) -> str:
    """The per-task evidence table and the means over tasks."""
    lines = [f"### {title}: rank agreement beside the trivial baselines", "",
             "| task | rho | paper's figure8_slow as predictor | binary split | paper's other tasks' mean | "
             "margin | rho within {3,4,6,7,8} | figure8_slow within | others' mean within | margin within | "
             "{1,2,5} all below {3,...,8} | 5 below {3,...,8} |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    keys = ("rho", "baseline_f8", "baseline_split", "baseline_loo", "margin", "rho_within", "baseline_f8_within",
            "baseline_loo_within", "margin_within")
    for task, e in ev.items():
        lines.append(f"| {task} | " + " | ".join(_f(e[k]) for k in keys) + f" | {_yes(e['split_held'])} | "
                     f"{_yes(e['five_beats_bad'])} |")
    held = [t for t in ev if t != "figure8_slow"]
    m = {k: mean_of([ev[t][k] for t in held]) for k in keys}
    count = {k: f"{sum(bool(e[k]) for e in ev.values())} of {len(ev)} tasks" for k in ("split_held", "five_beats_bad")}
    lines.append("| mean over the other tasks | " + " | ".join(_f(m[k]) for k in keys) + f" | "
                 f"{count['split_held']} | {count['five_beats_bad']} |")
    return "\n".join(lines)


def _yes(v) -> str:
    return "-" if v is None else ("yes" if v else "no")


def fast_slow_markdown(fs: dict) -> str:
    if not fs:
        return ""
    controllers = sorted({c for row in fs.values() for c in row})
    lines = ["### The paper's speed dependence: fast / slow error, ours (paper's)", "",
             "| tasks | " + " | ".join(f"({c})" for c in controllers) + " |", "|---|" + "---|" * len(controllers)]
    for pair, row in fs.items():
        lines.append(f"| {pair} | " + " | ".join(
            f"{_f(row[c]['ours'], '.2f')} ({row[c]['paper']:.2f})" if c in row else "-" for c in controllers) + " |")
    return "\n".join(lines)


def ratio_markdown(rat: dict) -> str:
    controllers = sorted({c for row in rat.values() for c in row})
    lines = ["### Ours / paper, per cell", "", "| task | " + " | ".join(f"({c})" for c in controllers) + " |",
             "|---|" + "---|" * len(controllers)]
    for task, row in rat.items():
        lines.append(f"| {task} | " + " | ".join(_f(row.get(c, np.nan), ".2f") for c in controllers) + " |")
    return "\n".join(lines)


def evidence(measured1: dict, measured2: dict | None = None, controllers=PAPER_CONTROLLERS) -> dict:
    """The JSON of all of it, for Table 1 (and Table 2 where given)."""
    out = {"table1": {"tasks": task_evidence(measured1, PAPER_TABLE1, controllers),
                      "fast_slow": fast_slow(measured1, PAPER_TABLE1, controllers),
                      "ours_over_paper": ratios(measured1, PAPER_TABLE1)}}
    if measured2:
        out["table2"] = {"tasks": task_evidence(measured2, PAPER_TABLE2, controllers),
                         "fast_slow": fast_slow(measured2, PAPER_TABLE2, controllers),
                         "ours_over_paper": ratios(measured2, PAPER_TABLE2)}
    return out


def evidence_text(ev: dict, label: str) -> str:
    parts = [evidence_markdown(ev["table1"]["tasks"], f"Table 1, {label}"),
             fast_slow_markdown(ev["table1"]["fast_slow"]), ratio_markdown(ev["table1"]["ours_over_paper"])]
    if "table2" in ev:
        parts += [evidence_markdown(ev["table2"]["tasks"], f"Table 2, {label}"),
                  fast_slow_markdown(ev["table2"]["fast_slow"])]
    return "\n\n".join(p for p in parts if p)
