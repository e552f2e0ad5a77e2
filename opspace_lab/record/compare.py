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

from .blocks import MAX, MIN
from .palette import PALETTE as PALETTE  # noqa: F401  (compare's legend colours, read by the tests)
from .palette import controller_color
from .reader import METRICS, NORM, Recording, cut_note, read_recording, read_settings, stats_key
from .writer import check_output, open_stream, plane_eye, release_streams

TRACE_POINTS = 20000  # the most points of one run's hand trace in the merged file
PLOT_POINTS = 4000  # the most samples of one run's error series in the merged file (envelope)
LEGEND_ROWS = 9  # the most runs one position-error plot lists: rerun's legend box holds 13 rows at 1366x768
#                  (308 px, measured; it scrolls beyond, hiding the rest), less the two marks' rows and a spare
OVERLAY = 4  # the most controllers one position-error plot overlays; more: one plot per controller


def gather(inputs: list[str | Path], task: str | None = None) -> list[Path]:
    """The .rrd files named, with each folder's segments in their order; a folder of several tasks needs `task`."""
    files: list[Path] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            segs = sorted(p.glob("*.rrd"))
            if not segs:
                raise ValueError(f"{p}: a folder with no .rrd recordings")
            tasks = {f: read_settings(f)["task"] for f in segs}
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


def run_top(t: np.ndarray, mm: np.ndarray, pushes: list[tuple[float, str]]) -> float:
    """One run's share of the error plot's top [mm] (y_top): its 99th percentile, or its largest error within 2 s
    after a push or drag began if that is larger."""
    top = float(np.percentile(mm, 99)) if len(mm) else 0.0
    for t0, _ in pushes:
        top = max(top, float(mm[(t >= t0) & (t <= t0 + 2.0)].max(initial=0.0)))
    return top


def y_top(files: list[Path], heads: list[Recording]) -> float | None:
    """The error plot's top [mm]: the largest error within 2 s after a push or drag began, or the 99th percentile
    of all errors if that is larger, plus 15 %: the pushes show, a start-up transient (a reset arm starting far
    from its path) does not squash them; None: no push or drag anywhere, the plot scales itself. (compare takes
    the same figure in its one pass over the files.)"""
    if not any(perturbations(h) for h in heads):
        return None
    top = 0.0
    for f, head in zip(files, heads):
        rec = read_recording(f, entities=("/errors/position",), views=False, norms_only=True)
        if "/errors/position" in rec.series:
            t, mm = extremes(rec, "/errors/position")
            top = max(top, run_top(t, 1e3 * mm, perturbations(head)))
        del rec
    return 1.15 * top if top > 0 else None


def envelope(t: np.ndarray, y: np.ndarray, points: int = PLOT_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """At most about `points` samples of a series for a plot a screen wide: every sample where it has fewer,
    else each bin's smallest and largest (in their time order), so that every peak and trough is drawn as it was
    (a plot 800 pixels wide shows no more; a ten-minute run at 1080 Hz is 648,000 samples)."""
    n = len(y)
    if n <= points:
        return t, y
    k = -(-2 * n // points)  # samples per bin: two kept of each
    m = n // k * k
    bins = y[:m].reshape(-1, k)
    base = np.arange(0, m, k)
    keep = np.concatenate([base + bins.argmin(axis=1), base + bins.argmax(axis=1), [0, n - 1]])
    if m < n:
        tail = y[m:]
        keep = np.concatenate([keep, [m + int(tail.argmin()), m + int(tail.argmax())]])
    keep = np.unique(keep)
    return t[keep], y[keep]


def extremes(rec: Recording, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """An error series' norms as envelope() takes them: each block's smallest and largest |e| at the block's
    time, in turn (the file's block statistics: every control step's peak), or the samples of a file before
    them."""
    t, v = rec.series[entity]
    stats = rec.series.get(stats_key(entity))
    if stats is None:
        return t, v[:, NORM]
    return np.repeat(t, 2), stats[1][:, [MIN, MAX]].ravel()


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


def plot_groups(settings: list[dict]) -> list[list[int]]:
    """The runs of each position-error plot: all in one where they are of at most OVERLAY controllers and at most
    LEGEND_ROWS runs (their lines overlay); else one plot per controller, in the controllers' order (eight
    overlaid lines are one tangle; side by side on one scale each reads and they still compare), a controller of
    more than LEGEND_ROWS runs split so that each plot's legend lists all of its own."""
    n = len(settings)
    controllers = [str(s["controller"]) for s in settings]
    if len(set(controllers)) <= OVERLAY and n <= LEGEND_ROWS:
        return [list(range(n))]
    def order(c: str) -> tuple[int, str]:
        return (int(c), "") if c.isdigit() else (10**6, c)
    groups = []
    for c in sorted(set(controllers), key=order):
        runs = [i for i in range(n) if controllers[i] == c]
        size = -(-len(runs) // -(-len(runs) // LEGEND_ROWS))  # balanced, none over LEGEND_ROWS
        groups += [runs[j:j + size] for j in range(0, len(runs), size)]
    return groups


def compare_blueprint(keys: list[str], orientation: bool, center, top: float | None = None,
                      groups: list[list[int]] | None = None, titles: list[str] | None = None) -> rrb.Blueprint:
    """The merged file's layout: the traces square onto the task plane over the runs' table on the left, the error
    plots the window's height on the right: one position-error plot per group of runs (plot_groups, titled by
    `titles`; several in a grid of two columns), its legend at the top right, the range up to `top` [mm] where
    given (y_top: the same scale in every plot), the pushes and drags marked in each; on the orientation tasks the
    orientation error under them with no legend of its own (the same runs in the same colours)."""
    groups = groups or [list(range(len(keys)))]
    titles = titles or [""] * len(groups)
    axis = rrb.ScalarAxis(range=(0.0, top)) if top else None
    whole = rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                                                  end=rrb.TimeRangeBoundary.infinite()))  # every run, whole
    marks = ["+ /position_error/push", "+ /position_error/drag"] if top else []
    one = len(groups) == 1
    plots = [rrb.TimeSeriesView(origin="/position_error", axis_y=axis, axis_x=whole,
                                name=("hand position error |p_d - p| [mm]" + (f", {title}" if title else "")
                                      + ("  (marks: ▼ push, ◆ drag)" if top else "")) if one
                                else f"{title}: |p_d - p| [mm]",
                                contents=[f"+ /position_error/{keys[i]}" for i in group] + marks,
                                plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightTop))
             for group, title in zip(groups, titles)]
    errors = plots[0] if one else rrb.Grid(*plots, grid_columns=2)
    right = [errors]
    if orientation:
        right.append(rrb.TimeSeriesView(origin="/orientation_error", plot_legend=rrb.PlotLegend(visible=False),
                                        name="orientation error [deg] (2 asin |e_o|, eq. (72))", axis_x=whole))
    traces = rrb.Spatial3DView(origin="/traces", name="hand traces on the task plane (grey band: desired)",
                               eye_controls=plane_eye(center), line_grid=rrb.LineGrid3D(visible=False))
    table = rrb.TextDocumentView(origin="/table", name="runs")
    shares = [2 if one else 4] + [1] * orientation
    return rrb.Blueprint(rrb.Horizontal(rrb.Vertical(traces, table, row_shares=[3, 2] if one else [1, 1]),
                                        rrb.Vertical(*right, row_shares=shares), column_shares=[2, 3]),
                         collapse_panels=True)


def _group_title(settings: list[dict], group: list[int], several: bool) -> str:
    """What a position-error plot of several holds: its controller ("c5 simplified_accel"), its arms where a
    controller's runs are split ("c5 arms 1-4"), or nothing where there is one plot."""
    if not several:
        return ""
    s = settings[group[0]]
    title = f"c{s['controller']} {s.get('controller_name', '')}".strip()
    if len(group) < sum(str(x["controller"]) == str(s["controller"]) for x in settings):
        title += f" runs {group[0] + 1}-{group[-1] + 1}"
    return title


class Lines:
    """What the merged file draws of one run, taken in the one pass over its file (memory holds one run's series
    at a time and these few thousand samples of each): its errors' envelopes on its own clock [mm, deg], its hand
    trace, the desired path (of the first run), its pushes and drags, and its share of the plot's top."""

    def __init__(self, rec: Recording, first: bool):
        t0 = rec.t_origin
        self.position = self.orientation = self.trace = self.path = None
        self.top = 0.0
        self.pushes = [(t - t0, kind) for t, kind in perturbations(rec)]
        if "/errors/position" in rec.series:
            t, mm = extremes(rec, "/errors/position")
            self.top = run_top(t - t0, 1e3 * mm, self.pushes)
            self.position = envelope(t - t0, 1e3 * mm)
        if "/errors/orientation" in rec.series:
            t, v = extremes(rec, "/errors/orientation")
            self.orientation = envelope(t - t0, np.degrees(2.0 * np.arcsin(np.clip(v, 0.0, 1.0))))
        if "/hand/position" in rec.series:
            p = rec.series["/hand/position"][1]
            self.trace = p[np.linspace(0, len(p) - 1, min(len(p), TRACE_POINTS)).astype(int)]
        if first and "/world/target_path" in rec.series:
            self.path = rec.series["/world/target_path"][1]


def table_row(key: str, label: str, rec: Recording) -> tuple[str, str]:
    """A run's row in the printed table (every column) and in the merged file's (seven, to fit the left third of
    a 1366-pixel screen: the label, controller, preset and model, span, RMS errors and what went wrong)."""
    s, m = rec.settings, rec.metrics()
    t = rec.span() or (0.0, 0.0)
    o = "-" if m["rms_orientation"] is None else f"{m['rms_orientation']:.6f}"
    full = (f"| {key} | {label} | {s['controller']} {s.get('controller_name', '')} | {s['preset']} "
            f"| {s.get('params')} | {t[0]:.3f} | {t[-1]:.3f} | {1e3 * m['rms_position_m']:.3f} | {o} "
            f"| {m['saturated']} | {m['diverged']} | {m['invalid']} |")
    model = "" if s.get("params") in (None, "exact") else f" ({s.get('params')})"
    flags = ", ".join([f"sat {m['saturated']}"] * bool(m["saturated"]) + ["diverged"] * bool(m["diverged"])
                      + ["invalid"] * bool(m["invalid"])) or "-"
    o = "-" if m["rms_orientation"] is None else f"{m['rms_orientation']:.4f}"
    short = (f"| {label} | {s['controller']} {s.get('controller_name', '')} | {s['preset']}{model} "
             f"| {t[0]:.1f}-{t[-1]:.1f} | {1e3 * m['rms_position_m']:.2f} | {o} | {flags} |")
    return full, short


HEAD = ("| run | label | controller | preset | model | from [s] | to [s] | RMS position [mm] | RMS orientation "
        "| saturated | diverged | invalid |", "|---|---|---|---|---|---|---|---|---|---|---|---|")
SHORT_HEAD = ("| run | controller | preset | t [s] | RMS pos. [mm] | RMS orient. | flags |",
              "|---|---|---|---|---|---|---|")


def compare(inputs: list[str | Path], out: str | Path | None = None, task: str | None = None
            ) -> tuple[str, Path | None]:
    """Tabulate recorded runs of one task and (if `out`) write one recording overlaying them, each run's clock
    started at its origin (0 for batch runs and their forks, a segment's start for live segments). Each file is
    read once (its settings first, then the series the comparison needs); the merged file is written after, from
    the few thousand samples of each run that a plot shows (Lines), its layout first."""
    if len(inputs) < 1:
        raise ValueError("compare needs at least one recording or session folder")
    files = gather(inputs, task)
    if out is not None:
        out = Path(out)
        if out.suffix != ".rrd":
            raise ValueError(f"-o {out}: the merged recording must be a .rrd file")
        if any(f.resolve() == out.resolve() for f in files):
            raise ValueError(f"-o {out} is one of the inputs: compare never overwrites a recording it reads")
    settings = [read_settings(f) for f in files]  # each file's start: its whole is read once, below
    if len({s["task"] for s in settings}) > 1:
        which = ", ".join(f"{f.name} is {s['task']}" for f, s in zip(files, settings))
        raise ValueError(f"cannot compare runs of different tasks ({which}): their errors are not comparable")
    if out is not None:
        check_output(out, "-o")  # a folder, or where no file can be created: said here, not at the first write
    short = short_labels(settings)
    rows, brief, labels, lines = list(HEAD), list(SHORT_HEAD), [], []
    notes: list[str] = []  # the runs that are not whole: truncated (torn) or not finalised, up to when they read
    for i, f in enumerate(files):
        entities = METRICS + ("/hand/position",) + (("/world/target_path",) if i == 0 else ())
        rec = read_recording(f, entities=entities, views=False, norms_only=True, one_pass=True)
        labels.append(run_label(rec))
        full, row = table_row(f"run{i:02d}", short[i], rec)
        rows.append(full)
        brief.append(row)
        if cut_note(rec):
            notes.append(f"note: run{i:02d} ({f.name}): {cut_note(rec)}")
        if out is not None:
            lines.append(Lines(rec, i == 0))
        del rec
    task_name = settings[0]["task"]
    table = f"task: {task_name}\n" + "\n".join(rows + notes)
    if out is not None:
        marks = "" if not any(x.pushes for x in lines) else "; marks: ▼ push, ◆ drag"
        doc = f"task: {task_name}; colour: the controller's, as in the lab{marks}\n" + "\n".join(brief + notes)
        _write_merged(out, files, settings, short, labels, lines, doc)
    return table, out


def _write_merged(out: Path, files: list[Path], settings: list[dict], short: list[str], labels: list[str],
                  lines: list[Lines], doc: str) -> None:
    """The merged recording: its layout first (so the viewer lays the views out before any data comes), then each
    run's lines in its controller's colour, the pushes and drags, the table and what it compared."""
    out.parent.mkdir(parents=True, exist_ok=True)
    center = settings[0].get("task_center") or [0.404, 0.363, 0.011]
    keys = [f"run{i:02d}" for i in range(len(files))]
    groups = plot_groups(settings)
    # the plots' top (y_top): where there are pushes, or several plots (one scale, so that they compare)
    top = 1.15 * max(x.top for x in lines) if any(x.pushes for x in lines) or len(groups) > 1 else None
    top = top if top else None
    titles = [_group_title(settings, g, len(groups) > 1) for g in groups]
    orientation = any(s.get("orientation", False) for s in settings)
    merged = open_stream(out, f"compare_{out.stem}", compare_blueprint(keys, orientation, center, top, groups,
                                                                      titles))
    marked: set[tuple[str, float]] = set()  # (kind, time) of the marks sent (_send_marks)
    try:
        for key, label, s, x in zip(keys, short, settings, lines):
            _send_run(merged, x, key, label, controller_color(s["controller"]))
            _send_marks(merged, x, top, marked)
    finally:
        merged.log("table", rr.TextDocument(doc, media_type="text/markdown"), static=True)
        merged.send_property("compare", rr.AnyValues(inputs=json.dumps([str(f) for f in files]),
                                                      labels=json.dumps(labels), task=settings[0]["task"]))
        merged.flush()
        merged.disconnect()
        del merged
        release_streams()


def _send_run(merged: rr.RecordingStream, x: Lines, key: str, label: str, color) -> None:
    """One run's lines: errors in mm (and degrees) on its own clock, its hand trace, in its colour."""
    for name, series in (("position_error", x.position), ("orientation_error", x.orientation)):
        if series is None:
            continue
        t, y = series
        merged.log(f"{name}/{key}", rr.SeriesLines(names=[label], colors=[color], widths=[2.0]), static=True)
        merged.send_columns(f"{name}/{key}", indexes=[rr.TimeColumn("sim_time", duration=t)],
                            columns=rr.Scalars.columns(scalars=y))
    if x.trace is not None:
        merged.log(f"traces/{key}", rr.LineStrips3D([x.trace], colors=[color], radii=rr.Radius.ui_points([1.5]),
                                                    labels=[label], show_labels=False), static=True)
    if x.path is not None:
        merged.log("traces/desired", rr.LineStrips3D([x.path], colors=[(200, 200, 200)],
                                                     radii=rr.Radius.ui_points([4.0])), static=True)


MARKS: dict[str, tuple[MarkerShapeLike, tuple[int, int, int]]] = {  # marker shape, colour (no run's)
    "push": ("down", (20, 20, 20)), "drag": ("diamond", (20, 20, 20))}


def _send_marks(merged: rr.RecordingStream, x: Lines, top: float | None, marked: set[tuple[str, float]]) -> None:
    """A run's pushes and drags as marks along the top of the error plot (one series per kind for all runs: a
    mirrored drag marks once; `marked` holds the (kind, time) already sent), on the run's own clock."""
    if top is None:
        return
    for kind, (shape, color) in MARKS.items():
        t = np.array(sorted({round(t0, 3) for t0, k in x.pushes if k == kind} - {t for k, t in marked if k == kind}))
        marked.update((kind, v) for v in t)
        if len(t):
            merged.log(f"position_error/{kind}", rr.SeriesPoints(names=[kind], colors=[color], markers=[shape],
                                                               marker_sizes=[6.0]), static=True)
            merged.send_columns(f"position_error/{kind}", indexes=[rr.TimeColumn("sim_time", duration=t)],
                                columns=rr.Scalars.columns(scalars=np.full(len(t), 0.96 * top)))
