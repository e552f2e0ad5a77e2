"""Comparing recorded runs: a table of their settings and RMS errors, and one merged recording that rerun's own
viewer opens with each run's errors [mm] as a labelled line of its own colour and the hand traces framed on the
task plane. Inputs are files or session folders (all segments of one task); they are read one at a time and
only the entities the comparison draws, so memory holds one run's error series at a time."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rerun.components import MarkerShapeLike

from .reader import METRICS, NORM, Recording, cut_note, read_recording
from .writer import check_output, open_stream, plane_eye, release_streams

# Distinct colours, one per run (tab10, then a few more); a ninth run and beyond cycle
PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
           (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))
TRACE_POINTS = 20000  # the most points of one run's hand trace in the merged file
SEND_ROWS = 200_000  # rows of a series per send to the merged file
LEGEND_ROWS = 9  # the most runs one position-error plot lists: rerun's legend box holds 13 rows at 1366x768
#                  (308 px, measured; it scrolls beyond, hiding the rest), less the two marks' rows and a spare


def gather(inputs: list[str | Path], task: str | None = None) -> list[Path]:
    """The .rrd files named, with each folder's segments in their order; a folder of several tasks needs `task`."""
    files: list[Path] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            segs = sorted(p.glob("*.rrd"))
            if not segs:
                raise ValueError(f"{p}: a folder with no .rrd recordings")
            tasks = {f: read_recording(f, entities=(), views=False).settings["task"] for f in segs}
            names = sorted(set(tasks.values()))
            if task is None and len(names) > 1:
                raise ValueError(f"{p}: its segments are of several tasks ({', '.join(names)}); choose one with "
                                 "--task")
            files += [f for f in segs if task is None or tasks[f] == task]
        elif p.is_file():
            files.append(p)
        else:
            raise ValueError(f"{p}: no such file or folder")
    if not files:
        raise ValueError(f"no recordings of task {task!r} in {', '.join(map(str, inputs))}")
    return files


def short_labels(settings: list[dict]) -> list[str]:
    """What each line is called in the legend: "c5", and where several runs share a controller only what tells
    them apart (their arm "a8", preset, gain setting, knobs, seed, segment "#009", fork), so that every run of an
    eight-arm session has a legend entry of its own that fits beside the plot at 1366x768."""
    labels = [f"c{s['controller']}" for s in settings]
    for base in set(labels):
        group = [i for i, label in enumerate(labels) if label == base]
        if len(group) < 2:
            continue
        for key, show in (("arm", lambda v: f"a{v}"), ("preset", str), ("setting", str),
                          ("knobs", lambda v: ",".join(f"{k}={x}" for k, x in (v or {}).items())),
                          ("seed", lambda v: f"seed {v}"), ("forked_from", lambda v: "fork" if v else ""),
                          ("segment", lambda v: f"#{str(v).rsplit('/', 1)[-1]}")):
            values = [settings[i].get(key) for i in group]
            if len({json.dumps(v, sort_keys=True) for v in values}) > 1:
                for i, v in zip(group, values):
                    labels[i] = f"{labels[i]} {show(v)}".strip()
            if len({labels[i] for i in group}) == len(group):
                break
    return labels


def perturbations(rec: Recording) -> list[tuple[float, str]]:
    """The pushes and drags a run was told of (its events, mirrored drags too): (sim time [s], "push" or "drag")."""
    kinds = (("push start", "push"), ("drag start", "drag"))
    return [(float(t), kind) for t, _, text in rec.events for start, kind in kinds if str(text).startswith(start)]


def y_top(files: list[Path], heads: list[Recording]) -> float | None:
    """The error plot's top [mm]: the largest error within 2 s after a push or drag began, or the 99th percentile
    of all errors if that is larger, plus 15 %: the pushes show, a start-up transient (a reset arm starting far
    from its path) does not squash them; None: no push or drag anywhere, the plot scales itself."""
    if not any(perturbations(h) for h in heads):
        return None
    top = 0.0
    for f, head in zip(files, heads):
        rec = read_recording(f, entities=("/errors/position",), views=False, norms_only=True)
        if "/errors/position" not in rec.series:
            continue
        t, v = rec.series["/errors/position"]
        e = 1e3 * v[:, NORM]
        top = max(top, float(np.percentile(e, 99)))
        for t0, _ in perturbations(head):
            window = (t >= t0) & (t <= t0 + 2.0)
            top = max(top, float(e[window].max(initial=0.0)))
        del rec
    return 1.15 * top if top > 0 else None


def run_label(rec: Recording) -> str:
    """What a line in the comparison is called: controller number and short name, preset, and what tells
    this run from the others (segment, seed, gain setting, knobs, fork)."""
    s = rec.settings
    parts = [f"c{s['controller']} {s.get('controller_name', '')}".strip(), s["preset"]]
    if s.get("segment"):
        parts.append(f"seg {s['segment']}")
    else:
        parts.append(f"seed {s['seed']}")
    if s.get("setting"):
        parts.append(f"{s['setting']} gains")
    if s.get("knobs"):
        parts.append(", ".join(f"{k}={v}" for k, v in s["knobs"].items()))
    if s.get("forked_from"):
        parts.append(f"fork of {s['forked_from']}")
    elif s.get("replayed_from"):
        parts.append(f"pushes of {s['replayed_from']}")
    return " · ".join(parts)


def legend_groups(settings: list[dict]) -> list[list[int]]:
    """The runs of each position-error plot, so that every run's line is listed in a plot's legend: all in one up
    to LEGEND_ROWS; beyond, a session of several arms by the lab's rows of four arms (1-4, 5-8), others in
    consecutive runs, each plot at most LEGEND_ROWS."""
    n = len(settings)
    if n <= LEGEND_ROWS:
        return [list(range(n))]
    rows: dict[int, list[int]] = {}
    for i, s in enumerate(settings):
        rows.setdefault((int(s["arm"]) - 1) // 4 if s.get("arm") else 0, []).append(i)
    groups = []
    for row in (rows[k] for k in sorted(rows)):
        size = -(-len(row) // -(-len(row) // LEGEND_ROWS))  # balanced, none over LEGEND_ROWS
        groups += [row[j:j + size] for j in range(0, len(row), size)]
    return groups


def compare_blueprint(keys: list[str], orientation: bool, center, top: float | None = None,
                      groups: list[list[int]] | None = None, titles: list[str] | None = None) -> rrb.Blueprint:
    """The merged file's layout: the traces square onto the task plane over the runs' table on the left, the error
    plots the window's height on the right: one position-error plot per group of runs (legend_groups, titled by
    `titles`), its legend at the top right (off the start-up transients), the range up to `top` [mm] where given
    (y_top), the pushes and drags marked in each; on the orientation tasks the orientation error under them with
    no legend of its own (the same runs in the same colours)."""
    groups = groups or [list(range(len(keys)))]
    titles = titles or [""] * len(groups)
    axis = rrb.ScalarAxis(range=(0.0, top)) if top else None
    whole = rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                                                  end=rrb.TimeRangeBoundary.infinite()))  # every run, whole
    marks = ["+ /position_error/push", "+ /position_error/drag"] if top else []
    plots = [rrb.TimeSeriesView(origin="/position_error", axis_y=axis, axis_x=whole,
                                name="hand position error |p_d - p| [mm]" + (f", {title}" if title else "")
                                + ("  (marks: ▼ push, ◆ drag)" if top else ""),
                                contents=[f"+ /position_error/{keys[i]}" for i in group] + marks,
                                plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightTop))
             for group, title in zip(groups, titles)]
    if orientation:
        plots.append(rrb.TimeSeriesView(origin="/orientation_error", plot_legend=rrb.PlotLegend(visible=False),
                                        name="orientation error [deg] (2 asin |e_o|, eq. (72))", axis_x=whole))
    traces = rrb.Spatial3DView(origin="/traces", name="hand traces on the task plane (grey band: desired)",
                               eye_controls=plane_eye(center), line_grid=rrb.LineGrid3D(visible=False))
    table = rrb.TextDocumentView(origin="/table", name="runs")
    shares = [2] * len(groups) + [1] * orientation
    return rrb.Blueprint(rrb.Horizontal(rrb.Vertical(traces, table, row_shares=[3, 2]),
                                        rrb.Vertical(*plots, row_shares=shares), column_shares=[2, 3]),
                         collapse_panels=True)


def _group_title(settings: list[dict], group: list[int], several: bool) -> str:
    """What a position-error plot of several holds: its arms ("arms 1-4") or its runs ("runs 1-9")."""
    if not several:
        return ""
    if all(settings[i].get("arm") for i in group):
        arms = sorted({int(settings[i]["arm"]) for i in group})
        return f"arms {arms[0]}-{arms[-1]}" if len(arms) > 1 else f"arm {arms[0]}"
    return f"runs {group[0] + 1}-{group[-1] + 1}"


def compare(inputs: list[str | Path], out: str | Path | None = None, task: str | None = None
            ) -> tuple[str, Path | None]:
    """Tabulate recorded runs of one task and (if `out`) write one recording overlaying them, each run's clock
    started at its origin (0 for batch runs and their forks, a segment's start for live segments)."""
    if len(inputs) < 1:
        raise ValueError("compare needs at least one recording or session folder")
    files = gather(inputs, task)
    if out is not None:
        out = Path(out)
        if out.suffix != ".rrd":
            raise ValueError(f"-o {out}: the merged recording must be a .rrd file")
        if any(f.resolve() == out.resolve() for f in files):
            raise ValueError(f"-o {out} is one of the inputs: compare never overwrites a recording it reads")
    heads = [read_recording(f, entities=(), views=False) for f in files]
    tasks = {r.settings["task"] for r in heads}
    if len(tasks) > 1:
        which = ", ".join(f"{r.path.name} is {r.settings['task']}" for r in heads)
        raise ValueError(f"cannot compare runs of different tasks ({which}): their errors are not comparable")
    orientation = any(r.settings.get("orientation", False) for r in heads)
    merged = None
    if out is not None:
        check_output(out, "-o")  # a folder, or where no file can be created: said here, not at the first write
        out.parent.mkdir(parents=True, exist_ok=True)
        center = heads[0].settings.get("task_center") or [0.404, 0.363, 0.011]
        keys = [f"run{i:02d}" for i in range(len(files))]
        top = y_top(files, heads)
        settings = [h.settings for h in heads]
        groups = legend_groups(settings)
        titles = [_group_title(settings, g, len(groups) > 1) for g in groups]
        merged = open_stream(out, f"compare_{out.stem}", compare_blueprint(keys, orientation, center, top, groups,
                                                                          titles))
    rows = ["| run | label | controller | preset | model | from [s] | to [s] | RMS position [mm] | RMS orientation "
            "| saturated | diverged | invalid |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    labels: list[str] = []
    notes: list[str] = []  # the runs that are not whole: truncated (torn) or not finalised, up to when they read
    short = short_labels([h.settings for h in heads])
    marked: set[tuple[str, float]] = set()  # (kind, time) of the marks sent (_send_marks)
    try:
        for i, f in enumerate(files):
            key, color = f"run{i:02d}", PALETTE[i % len(PALETTE)]
            entities = METRICS + ("/hand/position",) + (("/world/target_path",) if i == 0 else ())
            rec = read_recording(f, entities=entities, views=False, norms_only=True)
            label = short[i]
            labels.append(run_label(rec))
            s, m = rec.settings, rec.metrics()
            t = rec.series.get("/errors/position", (np.zeros(1),))[0]
            o = "-" if m["rms_orientation"] is None else f"{m['rms_orientation']:.6f}"
            rows.append(f"| {key} | {label} | {s['controller']} {s.get('controller_name', '')} | {s['preset']} "
                        f"| {s.get('params')} | {t[0]:.3f} | {t[-1]:.3f} | {1e3 * m['rms_position_m']:.3f} | {o} "
                        f"| {m['saturated']} | {m['diverged']} | {m['invalid']} |")
            if cut_note(rec):
                notes.append(f"note: {key} ({f.name}): {cut_note(rec)}")
            if merged is not None:
                _send_run(merged, rec, key, label, color, i == 0)
                _send_marks(merged, rec, top, marked)
            del rec
    finally:
        table = f"task: {heads[0].settings['task']}\n" + "\n".join(rows + notes)
        if merged is not None:
            merged.log("table", rr.TextDocument(table, media_type="text/markdown"), static=True)
            merged.send_property("compare", rr.AnyValues(inputs=json.dumps([str(f) for f in files]),
                                                          labels=json.dumps(labels), task=heads[0].settings["task"]))
            merged.flush()
            merged.disconnect()
            del merged
            release_streams()
    return table, out


def _send_run(merged: rr.RecordingStream, rec: Recording, key: str, label: str, color, first: bool) -> None:
    """One run's lines: errors in mm (and degrees) on its own clock, its hand trace, in its colour."""
    t0 = rec.t_origin
    for entity, name, scale in (("/errors/position", "position_error", 1e3),
                                ("/errors/orientation", "orientation_error", None)):
        if entity not in rec.series:
            continue
        t, v = rec.series[entity]
        merged.log(f"{name}/{key}", rr.SeriesLines(names=[label], colors=[color], widths=[2.0]), static=True)
        for a in range(0, len(t), SEND_ROWS):  # in slices, flushed as they go: memory holds one slice
            x = v[a:a + SEND_ROWS, NORM]
            y = x * scale if scale else np.degrees(2.0 * np.arcsin(np.clip(x, 0.0, 1.0)))
            merged.send_columns(f"{name}/{key}", indexes=[rr.TimeColumn("sim_time", duration=t[a:a + SEND_ROWS] - t0)],
                                columns=rr.Scalars.columns(scalars=y))
            merged.flush()
    if "/hand/position" in rec.series:
        p = rec.series["/hand/position"][1]
        p = p[np.linspace(0, len(p) - 1, min(len(p), TRACE_POINTS)).astype(int)]
        merged.log(f"traces/{key}", rr.LineStrips3D([p], colors=[color], radii=rr.Radius.ui_points([1.5]),
                                                    labels=[label], show_labels=False), static=True)
    if first and "/world/target_path" in rec.series:
        merged.log("traces/desired", rr.LineStrips3D([rec.series["/world/target_path"][1]], colors=[(200, 200, 200)],
                                                     radii=rr.Radius.ui_points([4.0])), static=True)


MARKS: dict[str, tuple[MarkerShapeLike, tuple[int, int, int]]] = {  # marker shape, colour (no run's)
    "push": ("down", (20, 20, 20)), "drag": ("diamond", (20, 20, 20))}


def _send_marks(merged: rr.RecordingStream, rec: Recording, top: float | None,
                marked: set[tuple[str, float]]) -> None:
    """A run's pushes and drags as marks along the top of the error plot (one series per kind for all runs: a
    mirrored drag marks once; `marked` holds the (kind, time) already sent), on the run's own clock."""
    if top is None:
        return
    for kind, (shape, color) in MARKS.items():
        t = np.array(sorted({round(t0 - rec.t_origin, 3) for t0, k in perturbations(rec) if k == kind}
                            - {t for k, t in marked if k == kind}))
        marked.update((kind, x) for x in t)
        if len(t):
            merged.log(f"position_error/{kind}", rr.SeriesPoints(names=[kind], colors=[color], markers=[shape],
                                                               marker_sizes=[6.0]), static=True)
            merged.send_columns(f"position_error/{kind}", indexes=[rr.TimeColumn("sim_time", duration=t)],
                                columns=rr.Scalars.columns(scalars=np.full(len(t), 0.96 * top)))
