"""Reading recordings back: a run's settings, series, events and metrics; `inspect` and `compare`."""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr
from rerun.chunk import RrdReader

from .writer import APP_ID, compare_blueprint


@dataclass
class Recording:
    """What one .rrd holds, as numpy arrays (times in seconds of sim time)."""

    path: Path
    settings: dict
    summary: dict
    series: dict[str, tuple[np.ndarray, np.ndarray]]  # entity -> (t (K,), values (K, width))
    wall_time: np.ndarray  # (K,) [s since the epoch] when each row of errors/position/norm was logged
    events: list[tuple[float, str, str]]  # (sim time, level, text)
    views: list[tuple[str, str, str]]  # the default blueprint's views: (kind, name, origin)
    finalised: bool
    extra: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        s = self.settings
        return f"c{s['controller']}_{s['preset']}_s{s['seed']}"

    def metrics(self) -> dict:
        """RMS errors recomputed from the recorded errors over the task's window (Tables 1 and 2)."""
        t, e = self.series.get("/errors/position/norm", (np.zeros(0), np.zeros((0, 1))))
        lo, hi = self.settings.get("window", [0.0, np.inf])
        w = (t >= lo - 1e-9) & (t <= hi + 1e-9)
        if not w.any():
            w = np.ones_like(t, dtype=bool)
        out = {"samples": int(len(t)), "sim_time_s": float(t[-1]) if len(t) else 0.0,
               "rms_position_m": float(np.sqrt(np.mean(e[w, 0] ** 2))) if len(t) else float("nan"),
               "rms_orientation": None}
        if "/errors/orientation/norm" in self.series:
            t_o, e_o = self.series["/errors/orientation/norm"]
            w_o = (t_o >= lo - 1e-9) & (t_o <= hi + 1e-9)
            out["rms_orientation"] = float(np.sqrt(np.mean(e_o[w_o if w_o.any() else slice(None), 0] ** 2)))
        sat_t, sat = self.series.get("/flags/saturated", (np.zeros(0), np.zeros((0, 1))))
        out["saturated"] = int(np.count_nonzero(sat.any(axis=1))) if len(sat_t) else 0
        out["diverged"] = any(text.startswith("diverged") for _, _, text in self.events)
        out["invalid"] = any(text.startswith("invalid") for _, _, text in self.events)  # the run's watchdog said so
        return out


def _ns_to_s(col: pa.Array) -> np.ndarray:
    return col.cast(pa.int64()).to_numpy(zero_copy_only=False) * 1e-9


def read_recording(path: str | Path) -> Recording:
    """Read a lab recording; ValueError if the file is not a readable rerun file or not the lab's."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            reader = RrdReader(str(path))
        # rerun warns when a file has no footer: the writer never closed it (killed, or still writing)
        finalised = not any("no footer" in str(w.message) for w in caught)
        stores = reader.recordings()
        chunks = list(reader.stream(store=stores[0])) if stores else []
        views = [v for bp in reader.blueprints() for v in _views(reader, bp)]
    except Exception as err:  # the reader's own errors vary with the damage
        raise ValueError(f"{path}: not a readable rerun recording ({err})") from None
    if not stores:
        raise ValueError(f"{path}: not a readable rerun recording (it holds no recording)")
    parts: dict[str, list] = {}
    wall: list[np.ndarray] = []
    events: list[tuple[float, str, str]] = []
    props: dict[str, dict] = {}
    for ch in chunks:
        batch = ch.to_record_batch()
        names = batch.schema.names
        entity = ch.entity_path
        if entity.startswith("/__properties/"):
            props[entity.rsplit("/", 1)[1]] = {n: batch.column(n).to_pylist()[0][0] for n in names
                                               if not n.startswith("rerun.")}
        elif "Scalars:scalars" in names and "sim_time" in names:
            t = _ns_to_s(batch.column("sim_time"))
            v = np.array(batch.column("Scalars:scalars").to_pylist(), dtype=float)
            parts.setdefault(entity, []).append((t, v.reshape(len(t), -1)))
            if "wall_time" in names and entity == "/errors/position/norm":
                wall.append(_ns_to_s(batch.column("wall_time")))
        elif "TextLog:text" in names:
            t = _ns_to_s(batch.column("sim_time"))
            for ti, lv, tx in zip(t, batch.column("TextLog:level").to_pylist(), batch.column("TextLog:text").to_pylist()):
                events.append((float(ti), lv[0] if lv else "", tx[0]))
    if "settings" not in props or "json" not in props["settings"]:
        raise ValueError(f"{path}: a rerun file, but not an opspace-lab run (no settings property)")
    series = {}
    for entity, lst in parts.items():
        t = np.concatenate([a for a, _ in lst])
        v = np.concatenate([b for _, b in lst])
        order = np.argsort(t, kind="stable")
        series[entity] = (t[order], v[order])
    events.sort(key=lambda e: e[0])
    return Recording(path, json.loads(props["settings"]["json"]), props.get("summary", {}), series,
                     np.sort(np.concatenate(wall)) if wall else np.zeros(0), events, views, finalised)


def _views(reader: RrdReader, store) -> list[tuple[str, str, str]]:
    out = []
    for ch in reader.stream(store=store):
        b = ch.to_record_batch()
        if "ViewBlueprint:class_identifier" in b.schema.names:
            get = lambda n: (b.column(n).to_pylist()[0] or [""])[0] if n in b.schema.names else ""  # noqa: E731
            out.append((get("ViewBlueprint:class_identifier"), get("ViewBlueprint:display_name"),
                        get("ViewBlueprint:space_origin")))
    return out


def inspect_text(rec: Recording) -> str:
    """A run's settings and summary metrics, as a user checks them before comparing."""
    s, m = rec.settings, rec.metrics()
    g = s.get("gains", {})
    lines = [
        f"recording   {rec.path}",
        f"task        {s['task']} ({s.get('task_label', '')})",
        f"controller  {s['controller']}: {s.get('controller_label', s.get('controller_name', ''))}",
        f"preset      {s['preset']}   model: {s.get('params')}   seed: {s['seed']}",
        f"rates       control {s.get('control_rate')} Hz, physics {s.get('physics_rate'):.0f} Hz",
        "gains       " + ", ".join(f"{k}={_fmt(g[k])}" for k in ("Kp", "Kd", "Ko", "Ka", "alpha") if k in g),
        f"samples     {m['samples']} over {m['sim_time_s']:.3f} s of sim time"
        + ("" if rec.finalised else "   (not finalised: the run was killed; data up to its last flush)"),
        f"RMS position error     {m['rms_position_m']:.6f} m",
    ]
    if m["rms_orientation"] is not None:
        lines.append(f"RMS orientation error  {m['rms_orientation']:.6f} (norm of eq. (72))")
    lines.append(f"saturated   {m['saturated']} control steps;  diverged: {m['diverged']};  invalid: {m['invalid']}"
                 + ("  (the watchdog: over 5 % of the control steps at a torque limit)" if m["invalid"] else ""))
    lines.append(f"events      {len(rec.events)}: " + "; ".join(t for _, _, t in rec.events[:6]))
    return "\n".join(lines)


def _fmt(v) -> str:
    if isinstance(v, list) and v and all(x == v[0] for x in v):
        return f"{v[0]:g}"
    return str(v)


def compare(paths: list[str | Path], out: str | Path | None = None) -> tuple[str, Path | None]:
    """Read runs of one task, tabulate their settings and RMS errors, and (if `out`) write one recording with
    each run under /runs/<label>/ and a blueprint overlaying their errors and hand traces."""
    if len(paths) < 1:
        raise ValueError("compare needs at least one recording")
    recs = [read_recording(p) for p in paths]
    tasks = {r.settings["task"] for r in recs}
    if len(tasks) > 1:
        which = ", ".join(f"{r.path.name} is {r.settings['task']}" for r in recs)
        raise ValueError(f"cannot compare runs of different tasks ({which}): their errors are not comparable")
    labels: list[str] = []
    for r in recs:
        label = r.label
        k = 2
        while label in labels:
            label, k = f"{r.label}_{k}", k + 1
        labels.append(label)
    rows = ["| run | controller | preset | model | seed | RMS position [m] | RMS orientation | saturated | diverged |",
            "|---|---|---|---|---|---|---|---|---|"]
    for label, r in zip(labels, recs):
        s, m = r.settings, r.metrics()
        o = "-" if m["rms_orientation"] is None else f"{m['rms_orientation']:.6f}"
        rows.append(f"| {label} | {s['controller']} {s.get('controller_name', '')} | {s['preset']} | {s.get('params')} "
                    f"| {s['seed']} | {m['rms_position_m']:.6f} | {o} | {m['saturated']} | {m['diverged']} |")
    table = f"task: {recs[0].settings['task']}\n" + "\n".join(rows)
    if out is None:
        return table, None
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    orientation = any("/errors/orientation/norm" in r.series for r in recs)
    merged = rr.RecordingStream(APP_ID, recording_id=f"compare_{out.stem}")
    merged.save(str(out), default_blueprint=compare_blueprint(labels, orientation))
    merged.send_property("compare", rr.AnyValues(inputs=json.dumps([str(r.path) for r in recs]),
                                                  labels=json.dumps(labels), task=recs[0].settings["task"]))
    for label, r in zip(labels, recs):
        reader = RrdReader(str(r.path))
        for ch in reader.stream(store=reader.recordings()[0]):
            if ch.entity_path.startswith("/__properties"):
                continue
            merged.send_chunks(ch.with_entity_path(f"/runs/{label}{ch.entity_path}"))
        merged.log(f"runs/{label}/settings", rr.TextDocument(json.dumps(r.settings, indent=2),
                                                              media_type="text/plain"), static=True)
    merged.flush()
    merged.disconnect()
    return table, out
