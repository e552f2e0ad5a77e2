"""Tables 1 and 2 regenerated beside the paper's, with rank agreement, JSON and the paper-style figures."""

from __future__ import annotations

import numpy as np

from ..control.external import column, is_law, order_key
from ..control.tasks import TASKS

# Nakanishi et al. (2008), Table 1: RMS position error [m], mean of three runs on the robot, as printed: its columns
# are the paper's controllers 1-8, in order.
_TABLE1 = {
    "figure8_slow": (0.0100, 0.0090, 0.0312, 0.0256, 0.0080, 0.0218, 0.0191, 0.0187),
    "figure8_fast": (0.0144, 0.0144, 0.0322, 0.0317, 0.0258, 0.0293, 0.0325, 0.0291),
    "star_slow_high": (0.0072, 0.0090, 0.0323, 0.0265, 0.0074, 0.0180, 0.0178, 0.0133),
    "star_fast_high": (0.0117, 0.0125, 0.0351, 0.0309, 0.0144, 0.0240, 0.0246, 0.0221),
    "star_slow_low": (0.0153, 0.0188, 0.0662, 0.0451, 0.0155, 0.0570, 0.0405, 0.0343),
    "star_fast_low": (0.0209, 0.0223, 0.0685, 0.0518, 0.0197, 0.0600, 0.0439, 0.0396),
    "figure8_orient_slow": (0.0087, 0.0087, 0.0216, 0.0177, 0.0166, 0.0194, 0.0188, 0.0251),
    "figure8_orient_fast": (0.0160, 0.0155, 0.0314, 0.0390, 0.0380, 0.0396, 0.0405, 0.0387),
    "step": (0.0096, 0.0105, 0.0317, 0.0292, 0.0123, 0.0201, 0.0198, 0.0198),
}
# Table 2: RMS of |e_o| (eq. (72)) in the figure 8 tasks with orientation, columns as Table 1's.
_TABLE2 = {
    "figure8_orient_slow": (0.0219, 0.0240, 0.0751, 0.0296, 0.0260, 0.0311, 0.0307, 0.0274),
    "figure8_orient_fast": (0.0259, 0.0299, 0.0814, 0.0428, 0.0429, 0.0455, 0.0443, 0.0393),
}
PAPER_CONTROLLERS = (1, 2, 3, 4, 5, 6, 7, 8)  # the paper's columns: the numbers of its controllers (Section 3)


def _by_number(printed: dict) -> dict[str, dict[int, float]]:
    return {task: dict(zip(PAPER_CONTROLLERS, row, strict=True)) for task, row in printed.items()}


# task -> controller number -> the paper's value. A controller the paper did not run (a ninth built-in, an own law)
# has no key: the tables show "-" in its paper cell and leave it out of every rank agreement with the paper.
PAPER_TABLE1: dict[str, dict[int, float]] = _by_number(_TABLE1)
PAPER_TABLE2: dict[str, dict[int, float]] = _by_number(_TABLE2)
FIGURE_TASKS = ("figure8_slow", "star_fast_high", "star_fast_low", "step")  # the paper's Figs. 3-6


def mean_table(rows: list[dict], key: str) -> dict[str, dict[int, float]]:
    """task -> controller -> mean over seeds of `key` (inf if any seed diverged)."""
    out: dict[str, dict[int, list]] = {}
    for r in rows:
        v = r[key]
        out.setdefault(r["task"], {}).setdefault(r["controller"], []).append(
            np.inf if r["diverged"] or v is None else v)
    return {t: {c: float(np.mean(v)) for c, v in cs.items()} for t, cs in out.items()}


def ranks(values) -> np.ndarray:
    """Ranks 1..n with ties averaged (inf ranks last)."""
    v = np.asarray(values, float)
    order = np.argsort(v, kind="stable")
    r = np.empty(len(v))
    r[order] = np.arange(1, len(v) + 1)
    for x in np.unique(v):
        tie = v == x
        r[tie] = r[tie].mean()
    return r


def spearman(a, b) -> float:
    """Spearman's rank correlation of two orderings (nan if fewer than 3 or constant)."""
    if len(a) < 3:
        return float("nan")
    ra, rb = ranks(a), ranks(b)
    if ra.std() == 0 or rb.std() == 0:
        return float("nan")
    return float(np.corrcoef(ra, rb)[0, 1])


def invalid_cells(rows: list[dict]) -> set[tuple[str, int]]:
    """(task, controller) where any seed's run was invalid (the watchdog: experiment.WATCHDOG_SHARE)."""
    return {(r["task"], r["controller"]) for r in rows if r.get("invalid")}


def _mark(values: list[float], invalid=None) -> list[str]:
    """Format values, best in bold and second in italics (as the paper's tables), among the valid ones; an
    invalid cell (the watchdog) is marked "inv." and ranks with the others but wins no mark."""
    invalid = invalid or [False] * len(values)
    finite = sorted(set(v for v, bad in zip(values, invalid) if np.isfinite(v) and not bad))
    out = []
    for v, bad in zip(values, invalid):
        s = "div." if not np.isfinite(v) else (f"{v:.4f}" if v >= 1e-3 else f"{v:.1e}")
        if bad:
            s += " inv."
        elif finite and v == finite[0]:
            s = f"**{s}**"
        elif len(finite) > 1 and v == finite[1]:
            s = f"*{s}*"
        out.append(s)
    return out


def paper_marks(paper_row: dict) -> dict:
    """controller -> the paper's cell as its table prints it: best in bold, second in italics, over its own
    columns."""
    return dict(zip(paper_row, _mark(list(paper_row.values()))))


def markdown_table(measured: dict, paper: dict, title: str, controllers, invalid=frozenset()) -> str:
    """Rows: tasks; cells: measured (paper); marks on each by its own ranking; last column: Spearman rho over the
    controllers the paper has a value for. A controller without one (a ninth built-in, an own law) shows "-" in
    parentheses and is left out of rho. invalid: (task, controller) cells the watchdog flagged."""
    head = "| " + title + " | " + " | ".join(column(c) for c in controllers) + " | rho |"
    lines = [head, "|" + "---|" * (len(controllers) + 2)]
    for task, row in measured.items():
        vals = [row[c] for c in controllers]
        ours = _mark(vals, [(task, c) in invalid for c in controllers])
        ref = paper.get(task, {})
        theirs = paper_marks(ref)  # the paper's marks are its own, over all its controllers
        shared = [c for c in controllers if _in_paper(c, ref)]
        rho = spearman([row[c] for c in shared], [ref[c] for c in shared]) if shared else float("nan")
        cells = [f"{o} ({theirs[c] if _in_paper(c, ref) else '-'})" for o, c in zip(ours, controllers)]
        shown = "n/a" if np.isnan(rho) else f"{rho:+.2f}"
        lines.append(f"| {TASKS[task].label} | " + " | ".join(cells) + f" | {shown} |")
    return "\n".join(lines)


def _in_paper(c, paper_row: dict) -> bool:
    """Whether the paper has a value for controller `c` (a built-in's number; never an own law's tag)."""
    return not is_law(c) and c in paper_row


def report(rows: list[dict], controllers, preset: str) -> str:
    t1 = mean_table(rows, "rms_position_m")
    text = [f"## Table 1: RMS position error [m], preset `{preset}` (paper's value in parentheses)", "",
            markdown_table(t1, PAPER_TABLE1, "task", controllers, invalid_cells(rows))]
    orient = [r for r in rows if r["task"] in PAPER_TABLE2]
    if orient:
        t2 = mean_table(orient, "rms_orientation")
        text += ["", f"## Table 2: RMS orientation error |e_o| (eq. (72)), preset `{preset}`", "",
                 markdown_table(t2, PAPER_TABLE2, "task", controllers, invalid_cells(rows))]
    text += ["", "Bold: best, italics: second (measured, and the paper's in parentheses). rho: Spearman rank "
             "correlation between the paper's and the measured ordering of the controllers the paper ran (n/a: fewer "
             "than three, or a tie throughout); (-): no value in the paper; div.: diverged; inv.: "
             "invalid, more than 5 % of the control steps at a torque limit (the paper's watchdog)."]
    return "\n".join(text)


ROW_KEYS = ("task", "controller", "seed", "rms_position_m", "rms_orientation", "saturated", "diverged", "invalid")
OPTIONAL_ROW_KEYS = ("steady_offset_m", "member", "c1_anchored")  # the step's steady offset; a family's member;
#                                                                   controller 1 with the anchored reference


def bench_json(rows: list[dict], preset: str, settings: dict) -> dict:
    return {
        "preset": preset, "settings": settings,
        "rows": [{k: r[k] for k in ROW_KEYS + OPTIONAL_ROW_KEYS if k in r} for r in rows],
        "paper": {name: {t: dict(row) for t, row in table.items()}
                  for name, table in (("table1", PAPER_TABLE1), ("table2", PAPER_TABLE2))},
    }


def plot(rows: list[dict], path, preset: str) -> None:
    """Like Figs. 3-6: per controller a panel, target in gray, actual solid, in the task (x-z) plane; for the
    step task the transient over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    traj = {(r["task"], r["controller"]): r["trajectory"] for r in rows if "trajectory" in r}
    tasks = [t for t in FIGURE_TASKS if any(k[0] == t for k in traj)]
    if not tasks:
        raise ValueError("nothing to plot: none of the paper's figure tasks "
                         f"({', '.join(FIGURE_TASKS)}) was in the bench")
    controllers = sorted({c for _, c in traj}, key=order_key)
    ncol = 4
    nrow_per = int(np.ceil(len(controllers) / ncol))
    fig, axes = plt.subplots(nrow_per * len(tasks), ncol, figsize=(3.4 * ncol, 3.1 * nrow_per * len(tasks)),
                             squeeze=False)
    for ti, task in enumerate(tasks):
        for i, c in enumerate(controllers):
            ax = axes[ti * nrow_per + i // ncol][i % ncol]
            tr = traj.get((task, c))
            if tr is None:
                ax.axis("off")
                continue
            t, p, pt = np.array(tr["t"]), np.array(tr["p"]), np.array(tr["p_target"])
            if task == "step":
                ax.plot(t, (pt[:, 0] - pt[0, 0]) * 100, color="0.6", lw=2.5, label="target")
                ax.plot(t, (p[:, 0] - pt[0, 0]) * 100, color="C0", lw=1.3, label="actual")
                ax.set_xlabel("t [s]")
                ax.set_ylabel("x [cm]")
            else:
                c0 = pt[0]
                ax.plot((pt[:, 0] - c0[0]) * 100, (pt[:, 2] - c0[2]) * 100, color="0.6", lw=2.5, label="target")
                ax.plot((p[:, 0] - c0[0]) * 100, (p[:, 2] - c0[2]) * 100, color="C0", lw=1.1, label="actual")
                ax.set_aspect("equal")
                ax.set_xlabel("x [cm]")
                ax.set_ylabel("z [cm]")
            ax.set_title(f"{TASKS[task].label}: {column(c)}", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        for j in range(len(controllers), nrow_per * ncol):
            axes[ti * nrow_per + j // ncol][j % ncol].axis("off")
    axes[0][0].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Tracking, preset '{preset}': target gray, actual solid", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.985))
    fig.savefig(path, dpi=110)
    plt.close(fig)


__all__ = ["PAPER_CONTROLLERS", "PAPER_TABLE1", "PAPER_TABLE2", "bench_json", "markdown_table", "plot",
           "report", "spearman"]
