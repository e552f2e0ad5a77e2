"""Tables 1 and 2 over a family of plants (plant.family), per member and pooled over seeds, with the spread
(median, min-max) beside the paper, the evidence that can fail (studies.evidence) and Fig. 6's signature.

Fig. 6 and Section 6.2: "The simplified acceleration-based control (controller 5) achieved the smallest
steady-state tracking error." The steady offset here is the mean |p_d - p| over the last STEADY_WINDOW of the step
task. Its mechanism for the controllers that resist a static torque error d only through their task-space gains
(3, 4, 6, 7, 8): e'' + Kd e' + Kp e = -J M^-1 d, so the hand settles |J M^-1 d| / Kp off (tests/test_plant_errors);
here d = g_plant(q) - g_model(q) - bias at the default posture, per seed, with the model's M
(`studies.static.static_prediction`, which studies.effects uses too).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..control.catalog import CONTROLLERS
from ..control.gains import paper_gains
from ..control.tasks import TASKS
from ..plant.family import draw, is_family
from ..plant.presets import Preset, get_preset
from ..run.parallel import grid_specs
from .bench import PAPER_TABLE1, PAPER_TABLE2, spearman
from .evidence import BAD, agreement, evidence, evidence_markdown, fast_slow_markdown, mean_of, ratio_markdown
from .static import static_prediction

STEADY_WINDOW = 0.5  # [s] the end of the step task (2 s after the step) over which the steady offset is taken
FIG6 = "controller 5 had the smallest steady-state tracking error (Section 6.2, Fig. 6)"


def anchored(preset) -> Preset:
    """The preset with controller 1 integrating eq. (13) from the measured q every tick (SL's comparison task)."""
    pre = get_preset(preset)
    return replace(pre, name=f"{pre.name}_c1anchored", anchored_reference=True)


def specs(preset, controllers, tasks, seeds, knobs=None, c1_anchored: bool = False, record=None, trajectory_tasks=()):
    """The grid's specs (parallel.grid_specs), each step run keeping its trajectory (for the steady offset), each
    run of a family labelled with its member; with c1_anchored, controller 1 once more with the anchored
    reference (labelled c1_anchored) where the preset does not anchor it already."""
    pre = get_preset(preset)
    out = grid_specs(pre, controllers, tasks, seeds, knobs, record, trajectory_tasks=trajectory_tasks)
    if c1_anchored and 1 in controllers and not pre.anchored_reference:
        extra = grid_specs(anchored(pre), [1], tasks, seeds, knobs, record)
        for s in extra:
            s["label"] = {"c1_anchored": True}
        out += extra
    for s in out:
        if s["task"] == "step":
            s["keep_trajectory"] = True
        if is_family(pre):
            s["label"] = {**s.get("label", {}), "member": draw(pre, s["seed"])["member"]}
    return out


def add_steady_offsets(rows: list[dict], keep_trajectories: bool = False) -> list[dict]:
    """Each step row gets steady_offset_m (the mean |p_d - p| over the last STEADY_WINDOW; None if diverged);
    the step trajectories are dropped unless kept."""
    for r in rows:
        if r["task"] != "step" or "trajectory" not in r:
            continue
        tr = r["trajectory"] if keep_trajectories else r.pop("trajectory")
        t, p, pt = (np.asarray(tr[k]) for k in ("t", "p", "p_target"))
        late = t >= t[-1] - STEADY_WINDOW
        r["steady_offset_m"] = None if r["diverged"] else float(np.linalg.norm(pt[late] - p[late], axis=1).mean())
    return rows


def column(r: dict):
    return "1a" if r.get("c1_anchored") else r["controller"]


def cells(rows: list[dict], key: str) -> dict:
    """task -> column -> values over seeds (inf: diverged)."""
    out: dict = {}
    for r in rows:
        v = r.get(key)
        if key not in r or (v is None and not r["diverged"]):
            continue
        out.setdefault(r["task"], {}).setdefault(column(r), []).append(np.inf if r["diverged"] or v is None else v)
    return out


def invalid_counts(rows: list[dict]) -> dict:
    """(task, column) -> how many seeds' runs the watchdog flagged (experiment.WATCHDOG_SHARE)."""
    out: dict = {}
    for r in rows:
        if r.get("invalid"):
            out[(r["task"], column(r))] = out.get((r["task"], column(r)), 0) + 1
    return out


def medians(table: dict) -> dict:
    return {t: {c: float(np.median(v)) for c, v in row.items()} for t, row in table.items()}


def spread(values) -> dict:
    v = np.asarray(values, float)
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max()), "n": int(v.size),
            "diverged": int(np.sum(~np.isfinite(v)))}


def seed_rhos(rows: list[dict], key: str, paper: dict, within: bool = False) -> dict:
    """task -> the per-seed rho over the controllers the paper ran (each seed's own ordering against the
    paper's; within: over those of BAD only); a controller the paper has no value for is left out."""
    by_task: dict = {}
    for r in rows:
        if r["task"] in paper and column(r) != "1a" and r["controller"] in paper[r["task"]] \
                and (r["controller"] in BAD or not within):
            v = np.inf if r["diverged"] or r.get(key) is None else r[key]
            by_task.setdefault(r["task"], {}).setdefault(r["seed"], {})[r["controller"]] = v
    out = {}
    for task, by_seed in by_task.items():
        rhos = [spearman([v[c] for c in sorted(v)], [paper[task][c] for c in sorted(v)]) for v in by_seed.values()]
        out[task] = [x for x in rhos if np.isfinite(x)]
    return out


def fig6(rows: list[dict], preset) -> dict:
    """column -> steady offset spread [m]; for BAD also the prediction |J M^-1 d| / Kp over the same seeds and
    the per-seed ratio measured / predicted."""
    step_rows = [r for r in rows if r["task"] == "step" and "steady_offset_m" in r]
    seeds = sorted({r["seed"] for r in step_rows})
    response = {s: static_prediction(preset, s)["response"] for s in seeds}
    out = {}
    for c, v in cells(step_rows, "steady_offset_m").get("step", {}).items():
        entry = {"measured": spread(v)}
        if c in BAD:
            Kp = paper_gains(c, "high").Kp[0]
            entry["predicted"] = spread([response[s] / Kp for s in seeds])
            entry["measured_over_predicted"] = spread([
                (np.inf if r["steady_offset_m"] is None else r["steady_offset_m"]) / (response[r["seed"]] / Kp)
                for r in step_rows if column(r) == c])
        out[c] = entry
    return out


def _mm(s: dict) -> str:
    if s["diverged"] == s["n"]:
        return "div."
    div = f" ({s['diverged']}/{s['n']} div.)" if s["diverged"] else ""
    lo, hi = s["min"], s["max"]
    hi_s = "div." if not np.isfinite(hi) else f"{1000 * hi:.1f}"
    return f"{1000 * s['median']:.1f} [{1000 * lo:.1f}-{hi_s}]{div}"


def _column_order(c) -> tuple:
    """The built-ins by number, then controller 1 anchored ("1a")."""
    return (1, 0) if c == "1a" else (0, c)


def _paper_cell(ref: dict, c) -> str:
    """The paper's value of column c [x 1000] ("1a": controller 1's), "-" where the paper has none."""
    v = ref.get(1 if c == "1a" else c)
    return "-" if v is None else f"{1000 * v:.1f}"


def spread_table(table: dict, paper: dict, title: str, rhos: dict, invalid: dict | None = None) -> str:
    """Rows: tasks; cells: median [min-max] over seeds, the paper's value in parentheses [mm] ("-" for a controller
    the paper did not run), "k inv." where the watchdog flagged k seeds' runs; rho of the medians over the
    controllers the paper ran and the per-seed rho's median [min, max]."""
    invalid = invalid or {}
    cols = sorted({c for row in table.values() for c in row}, key=_column_order)
    alt = "1a" in cols  # controller 1 anchored: the rho with it in place of the printed 1 as well
    lines = [f"| {title} | " + " | ".join(f"({c})" for c in cols) + " | rho | per-seed rho |"
             + (" rho, 1a for 1 |" if alt else ""), "|---|" + "---|" * (len(cols) + 2 + alt)]
    for task, row in table.items():
        if task not in paper:
            continue
        ref = paper[task]
        inv = {c: f" {invalid[(task, c)]} inv." if (task, c) in invalid else "" for c in cols}
        cells_ = [f"{_mm(spread(row[c]))}{inv[c]} ({_paper_cell(ref, c)})" if c in row else "-" for c in cols]
        med = {c: float(np.median(row[c])) for c in row if c != "1a" and c in ref}
        rho = spearman([med[c] for c in sorted(med)], [ref[c] for c in sorted(med)])
        sr = rhos.get(task, [])
        per = f"{np.median(sr):+.2f} [{min(sr):+.2f}, {max(sr):+.2f}]" if sr else "n/a"
        shown = "n/a" if np.isnan(rho) else f"{rho:+.2f}"
        line = f"| {TASKS[task].label} | " + " | ".join(cells_) + f" | {shown} | {per} |"
        if alt and "1a" in row:
            med_a = {**med, 1: float(np.median(row["1a"]))}
            rho_a = spearman([med_a[c] for c in sorted(med_a)], [ref[c] for c in sorted(med_a)])
            line += f" {'n/a' if np.isnan(rho_a) else f'{rho_a:+.2f}'} |"
        lines.append(line)
    return "\n".join(lines)


def fig6_markdown(f6: dict) -> str:
    if not f6:
        return ""
    lines = ["### Fig. 6: steady offset after the step [mm], median [min-max] over seeds", "",
             "| controller | measured | predicted: abs(J M^-1 d) / Kp | measured / predicted, per seed |",
             "|---|---|---|---|"]
    for c in sorted(f6, key=_column_order):
        e = f6[c]
        ratio = e.get("measured_over_predicted")
        ratio = f"{ratio['median']:.2f} [{ratio['min']:.2f}-{ratio['max']:.2f}]" if ratio else "-"
        lines.append(f"| ({c}) | {_mm(e['measured'])} | {_mm(e['predicted']) if 'predicted' in e else '-'} | "
                     f"{ratio} |")
    order = sorted((c for c in f6 if c != "1a"), key=lambda c: f6[c]["measured"]["median"])
    rank5 = f", controller 5 ranks {order.index(5) + 1} of {len(order)}" if 5 in order else ""
    lines += ["", f"The paper: {FIG6}. Here the smallest median steady offset: controller {order[0]}{rank5}. "
              "d = g_plant - g_model - bias at the default posture, M and J the controller's model's."]
    return "\n".join(lines)


def agreement_line(agree: dict) -> str:
    """The criterion of docs/criteria.md, counted: on how many held-out tasks the margin over the strongest
    trivial predictor exceeds the seed spread."""
    parts = []
    for table, a in agree.items():
        n = len(a["held_out"])
        parts.append(f"{table.replace('table', 'Table ')}: margin > seed spread on {a['counts']} of {n} held-out "
                     f"tasks ({a['counts_within']} of {n} within 3-8)")
    return ("Agreement beyond the strongest trivial predictor (docs/criteria.md: it counts on at least 6 of 8 "
            "held-out tasks of Table 1, both of Table 2): " + "; ".join(parts) + ".")


def group_report(rows: list[dict], label: str) -> tuple[str, dict]:
    """Text and JSON of one group of rows (a member, or the family pooled)."""
    t1, t2 = cells(rows, "rms_position_m"), cells([r for r in rows if r["task"] in PAPER_TABLE2], "rms_orientation")
    m1 = {t: {c: v for c, v in row.items() if c != "1a"} for t, row in medians(t1).items()}
    m2 = {t: {c: v for c, v in row.items() if c != "1a"} for t, row in medians(t2).items()}
    ev = evidence(m1, m2 or None)
    r1, r2 = seed_rhos(rows, "rms_position_m", PAPER_TABLE1), seed_rhos(rows, "rms_orientation", PAPER_TABLE2)
    agree = {"table1": agreement(ev["table1"]["tasks"], r1, seed_rhos(rows, "rms_position_m", PAPER_TABLE1, True))}
    if "table2" in ev:
        agree["table2"] = agreement(ev["table2"]["tasks"], r2, seed_rhos(rows, "rms_orientation", PAPER_TABLE2, True),
                                    held=tuple(ev["table2"]["tasks"]))
    seeds = sorted({r["seed"] for r in rows})
    text = [f"## Table 1 over {label} ({len(seeds)} seeds): RMS position error [mm], median [min-max] (paper)", "",
            spread_table(t1, PAPER_TABLE1, "task", r1, invalid_counts(rows))]
    if t2:
        text += ["", f"## Table 2 over {label}: RMS |e_o| (eq. (72)) x 1000, median [min-max] (paper x 1000)", "",
                 spread_table(t2, PAPER_TABLE2, "task", r2, invalid_counts(rows))]
    text += ["", evidence_markdown(ev["table1"]["tasks"], f"Table 1, {label}"), "", agreement_line(agree),
             "", fast_slow_markdown(ev["table1"]["fast_slow"])]
    js = {"seeds": seeds, "invalid": {f"{t}/{c}": k for (t, c), k in invalid_counts(rows).items()},
          "table1": {t: {str(c): spread(v) for c, v in row.items()} for t, row in t1.items()},
          "table2": {t: {str(c): spread(v) for c, v in row.items()} for t, row in t2.items()},
          "per_seed_rho": {"table1": r1, "table2": r2}, "evidence": ev, "agreement": agree,
          "mean_rho": mean_of([e["rho"] for t, e in ev["table1"]["tasks"].items() if t != "figure8_slow"])}
    return "\n".join(text), js


def family_report(rows: list[dict], preset) -> tuple[str, dict]:
    """The pooled report (with the full evidence and Fig. 6) and one per member, as text and JSON: the built-in
    controllers (and 1a), an own law's rows left out; a controller the paper did not run (a ninth built-in) has its
    column, with "-" for the paper's value, and no part in the rank agreements or the evidence."""
    pre = get_preset(preset)
    rows = [r for r in rows if isinstance(r["controller"], int) and not isinstance(r["controller"], bool)]
    members = sorted({r["member"] for r in rows if "member" in r})
    text, js = group_report(rows, f"`{pre.name}`" + (f" pooled over its members {', '.join(members)}"
                                                     if len(members) > 1 else ""))
    ev = js["evidence"]
    text += "\n\n" + ratio_markdown(ev["table1"]["ours_over_paper"])
    if "table2" in ev:
        text += "\n\n" + evidence_markdown(ev["table2"]["tasks"], f"Table 2, `{pre.name}`")
    f6 = fig6(rows, pre)
    js["fig6"] = {str(c): e for c, e in f6.items()}
    text += "\n\n" + fig6_markdown(f6)
    js["members"] = {}
    if len(members) > 1:
        for name in members:
            t, j = group_report([r for r in rows if r.get("member") == name], f"member `{name}`")
            text += "\n\n" + t
            js["members"][name] = j
    return text, js


__all__ = ["add_steady_offsets", "family_report", "fig6", "specs", "static_prediction"]


def bench(preset="ideal", controllers=None, tasks=None, seeds=(0, 1, 2), knobs=None, workers: int | None = None,
          dask: str | None = None, c1_anchored: bool = False, record=None, trajectory_tasks=(),
          progress: bool = True) -> list[dict]:
    """The bench's rows (the grid `opspace-lab bench` runs): every task (default: all nine) under every controller
    (default: every built-in of the catalog, CONTROLLERS; laws as LawSpecs) and seed, each step row with its steady
    offset. `bench.report(rows, controllers, preset)` and `family_report(rows, preset)`
    make Tables 1 and 2 of them. A controller registered while this process runs (a test's) is unknown to worker
    processes: run those with workers=1."""
    from ..run.parallel import run_all

    controllers = list(CONTROLLERS) if controllers is None else list(controllers)
    tasks = list(TASKS) if tasks is None else list(tasks)
    grid = specs(preset, controllers, tasks, list(seeds), knobs, c1_anchored, record, trajectory_tasks=trajectory_tasks)
    rows = run_all(grid, workers=workers, dask=dask, progress=progress)
    return add_steady_offsets(rows, keep_trajectories=bool(trajectory_tasks))
