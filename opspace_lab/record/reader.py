"""Reading recordings back, column-wise and only what is asked for: a run's settings, series, events and
metrics; `inspect` (RMS over the run and over each interval between its events). Comparing is in compare.py."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader

from . import blocks as _blocks
from ._rerun_compat import torn_prefix, warned_no_footer
from .guard import cut_short, segment_file

# What `inspect` and the metrics need: the full-rate error norms, the sparse saturation rows, events, settings.
METRICS = ("/errors/position", "/errors/orientation", "/flags/saturated")
# The layout before segments (opspace-lab 0.1 of the first round) kept each error's norm apart: read as the norm
OLD_NORMS = {"/errors/position": "/errors/position/norm", "/errors/orientation": "/errors/orientation/norm"}
NORM = -1  # the column of an error series that holds its norm: (x, y, z, norm), or (norm,) read with norms_only
ERROR_STATS = "ErrorBlock:stats"  # the errors' block statistics (blocks.py), beside their samples since issue 43


def stats_key(entity: str) -> str:
    """Where Recording.series keeps an error series' block statistics (blocks.STATS, one row per sample row)."""
    return f"{entity}:stats"


@dataclass
class Recording:
    """What one .rrd holds of the entities read, as numpy arrays (times in seconds of sim time)."""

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
        name = s.get("segment")
        return name if name else f"c{s['controller']}_{s['preset']}_s{s['seed']}"

    @property
    def t_origin(self) -> float:
        """Where this run's clock starts for a comparison: 0 for a batch run and its forks, a live segment's
        start (so that segments overlay from their starts)."""
        return float(self.settings.get("t_origin", 0.0))

    @property
    def rate(self) -> float:
        return float(self.settings.get("control_rate") or 1080.0)

    def span(self, entity: str = "/errors/position") -> tuple[float, float] | None:
        """(first, last) sim time [s] of the control steps an error series covers (its blocks' last steps
        counted); None: none recorded."""
        t = self.series.get(entity, (np.zeros(0),))[0]
        if not len(t):
            return None
        stats = self.series.get(stats_key(entity))
        return float(t[0]), float(_blocks.ends(t, stats[1], self.rate)[-1] if stats is not None else t[-1])

    def extent(self) -> tuple[float, float]:
        """span() of the position errors, or a ValueError naming the file where it holds none (a fork or a
        replay starts from a recorded run)."""
        span = self.span()
        if span is None:
            raise ValueError(f"{self.path}: no control steps recorded (no /errors/position rows)")
        return span

    def steps(self, entity: str = "/errors/position") -> int:
        """The control steps an error series covers (its rows, or its blocks' steps)."""
        stats = self.series.get(stats_key(entity))
        if stats is not None:
            return int(np.sum(stats[1][:, _blocks.STEPS]))
        return len(self.series.get(entity, ((),))[0])

    def _rms_of(self, entity: str, lo: float, hi: float, whole: bool) -> tuple[float, int]:
        """(RMS of |e|, control steps) of an error series over [lo, hi] (whole: all of it); from the blocks'
        statistics where the file has them (exact at block starts: blocks.sums), else its samples."""
        t, e = self.series[entity]
        stats = self.series.get(stats_key(entity))
        if stats is not None:
            lo, hi = (-np.inf, np.inf) if whole else (lo, hi)
            total, n = _blocks.sums(t, stats[1], e[:, NORM], self.rate, lo, hi)
            return (float(np.sqrt(total / n)) if n else float("nan")), n
        a, b = (0, len(t)) if whole else _span(t, lo, hi)
        return _rms(e[a:b, NORM]), b - a

    def metrics(self, lo: float | None = None, hi: float | None = None) -> dict:
        """RMS errors recomputed from the recorded errors over the task's window (Tables 1 and 2), or over
        [lo, hi] of sim time (the series are sorted in time: a window is a slice, no copy); of every control
        step, from the errors' block statistics (blocks.py) or, in a file before them, the samples."""
        w_lo, w_hi = self.settings.get("window", [0.0, np.inf])
        lo, hi = (w_lo if lo is None else lo), (w_hi if hi is None else hi)
        window = (lo, hi) == (w_lo, w_hi)
        span = self.span()
        out = {"samples": 0, "sim_time_s": span[1] if span else 0.0, "rms_position_m": float("nan"),
               "rms_orientation": None}
        if span is not None:
            out["rms_position_m"], out["samples"] = self._rms_of("/errors/position", lo, hi, False)
            if out["samples"] == 0 and window:  # a run cut shorter than its window: all of it
                out["rms_position_m"], out["samples"] = self._rms_of("/errors/position", lo, hi, True)
        if "/errors/orientation" in self.series:
            rms_o, n_o = self._rms_of("/errors/orientation", lo, hi, False)
            if n_o == 0 and window:
                rms_o, n_o = self._rms_of("/errors/orientation", lo, hi, True)
            out["rms_orientation"] = rms_o
        sat_t, _ = self.series.get("/flags/saturated", (np.zeros(0), np.zeros((0, 1))))
        a, b = _span(sat_t, lo, hi)
        out["saturated"] = b - a  # sparse rows: one per control step with a clipped torque
        out["diverged"] = any(text.startswith("diverged") for _, _, text in self.events)
        out["invalid"] = any(text.startswith("invalid") for _, _, text in self.events)  # the run's watchdog said so
        return out

    def intervals(self) -> list[tuple[float, float, str]]:
        """The run split at its events (gain edits, drags, pushes...): (start, end, the event that opened it)."""
        span = self.span()
        if span is None:
            return []
        t0, t1 = span
        marks = [(ti, text) for ti, _, text in self.events if t0 < ti < t1 and not text.startswith("end")]
        starts = [(t0, "start")] + marks
        return [(a, starts[i + 1][0] if i + 1 < len(starts) else t1, text) for i, (a, text) in enumerate(starts)]


def _span(t: np.ndarray, lo: float, hi: float) -> tuple[int, int]:
    """The index range of a sorted time array within [lo, hi] (1 ns of slack)."""
    return int(np.searchsorted(t, lo - 1e-9, "left")), int(np.searchsorted(t, hi + 1e-9, "right"))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.dot(x, x) / len(x))) if len(x) else float("nan")


def _ns_to_s(col: pa.Array) -> np.ndarray:
    return col.cast(pa.int64()).to_numpy(zero_copy_only=False) * 1e-9  # a new array (the product)


def _values(col: pa.Array, rows: int) -> np.ndarray:
    """A list column of equal-width rows as a (rows, width) float array, without Python objects (a list of
    fixed-size binary values, the errors' block statistics: little-endian float64s)."""
    flat = col.flatten()
    if pa.types.is_fixed_size_binary(flat.type):
        w = flat.type.byte_width
        raw = np.frombuffer(flat.buffers()[1], dtype=np.uint8)[flat.offset * w:(flat.offset + len(flat)) * w]
        return np.frombuffer(raw.tobytes(), dtype="<f8").astype(float).reshape(rows, -1)
    while pa.types.is_list(flat.type) or pa.types.is_fixed_size_list(flat.type):
        flat = flat.flatten()
    # a copy: a zero-copy view would keep the chunk's whole Arrow memory alive for as long as the series
    return np.array(flat.to_numpy(zero_copy_only=False), dtype=float).reshape(rows, -1)


def _open(path: Path) -> tuple[RrdReader, list, bool, Path | None]:
    """(reader, recording stores, finalised, the temporary copy read instead of a torn file). A file whose last
    message was cut off (a disk that filled while it was written) is read up to its last whole message, from a
    copy of that prefix in the system's temporary folder: the recording itself is never changed."""
    copy = None
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                reader = RrdReader(str(path))
                stores = reader.recordings()
            except Exception as err:
                torn = torn_prefix(err)  # the bytes of its whole messages, from rerun's error text
                if torn is None:
                    raise
                fd, name = tempfile.mkstemp(suffix=".rrd")
                copy = Path(name)
                with open(path, "rb") as src, os.fdopen(fd, "wb") as dst:
                    shutil.copyfileobj(src, dst)
                    dst.truncate(torn)
                reader = RrdReader(str(copy))
                stores = reader.recordings()
        # rerun warns when a file has no footer: the writer never closed it (killed, or still writing)
        finalised = copy is None and not warned_no_footer(caught)
    except Exception as err:  # the reader's own errors vary with the damage
        if copy is not None:
            copy.unlink(missing_ok=True)
        raise ValueError(f"{path}: not a readable rerun recording ({err})") from None
    if not stores:
        raise ValueError(f"{path}: not a readable rerun recording (it holds no recording)")
    return reader, stores, finalised, copy


def read_recording(path: str | Path, entities: tuple[str, ...] = METRICS, views: bool = True,
                   wall: bool = False, norms_only: bool = False, one_pass: bool = False) -> Recording:
    """Read a lab recording: its settings, events and the named entities (entity-path filter expressions), chunk
    by chunk, so that memory holds only what was asked for (and each series once: chunks come in time order, so
    they are joined without sorting copies where they are). `wall`: also the wall clock of the position-error
    rows. norms_only: of the error series keep only their norms (what the RMS errors need: a quarter of the
    memory). one_pass: one pass over the file, not two, each series' chunks kept as they come and joined at the
    end (twice the series' memory while joining: for compare, which reads the errors' 60 Hz blocks and the 30 Hz
    hand, a few MB a run; rerun's reader scans the whole file in each pass). ValueError if the file is not a
    readable rerun file or not the lab's."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    reader, stores, finalised, copy = _open(path)
    content = list(entities) + [OLD_NORMS[e] for e in entities if e in OLD_NORMS] + ["/events", "/__properties/**"]
    try:
        # two passes: count each series' rows, then fill arrays of that size chunk by chunk (no per-chunk arrays
        # kept, so the memory a series takes is the series, 8 bytes a row and column and 8 for its time)
        rows = None if one_pass else _row_counts(reader, stores[0], [c for c in content
                                                                     if c not in ("/events", "/__properties/**")])
        series, walls, events, props = _fill(reader, stores[0], content, rows, wall, norms_only)
        blueprint_views = [v for bp in reader.blueprints() for v in _views(reader, bp)] if views else []
    except Exception as err:
        raise ValueError(f"{path}: not a readable rerun recording ({err})") from None
    finally:
        del reader
        if copy is not None:
            copy.unlink(missing_ok=True)
    if "settings" not in props or "json" not in props["settings"]:
        raise _not_ours(path)
    for entity, old in OLD_NORMS.items():  # a recording of the earlier layout: its norms are the error series
        if entity not in series and old in series:
            series[entity] = series.pop(old)
    events.sort(key=lambda e: e[0])
    return Recording(path, _settings(path, props["settings"]["json"]), props.get("summary", {}), series, walls,
                     events, blueprint_views, finalised, {"torn": copy is not None})


def read_settings(path: str | Path) -> dict:
    """A lab recording's settings alone, read from the file's start (the writer sends them first): a small
    fraction of a pass over the file, which any other entity needs (rerun's reader scans the whole file whatever
    the filter: measured, the events alone take as long as every chunk). The same errors as read_recording."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    reader, stores, _, copy = _open(path)
    try:
        text = _settings_text(reader, stores[0])
    except Exception as err:
        raise ValueError(f"{path}: not a readable rerun recording ({err})") from None
    finally:
        if copy is not None:
            copy.unlink(missing_ok=True)
    if text is None:
        raise _not_ours(path)
    return _settings(path, text)


def _settings_text(reader, store) -> str | None:
    """The settings' JSON, from the first chunk of the settings property; None if there is none."""
    for ch in reader.stream(store=store).filter(content=["/__properties/**"]):
        if ch.entity_path.endswith("/settings"):
            batch = ch.to_record_batch()
            return batch.column("json").to_pylist()[0][0] if "json" in batch.schema.names else None
    return None


def _not_ours(path: Path) -> ValueError:
    return ValueError(f"{path}: a rerun file, but not an opspace-lab recording (no settings property); "
                      "inspect and compare read the files that `opspace-lab run --record` and `serve` write")


SETTINGS_KEYS = ("task", "controller", "preset", "seed")  # what inspect and compare read of every recording


def _settings(path: Path, text) -> dict:
    """A recording's settings, with the keys inspect and compare need; else a ValueError naming the file."""
    try:
        settings = json.loads(text)
    except (TypeError, ValueError):
        settings = None
    missing = [k for k in SETTINGS_KEYS if not isinstance(settings, dict) or k not in settings]
    if missing:
        raise ValueError(f"{path}: its settings lack {', '.join(missing)}: not a recording the lab wrote, or "
                         "one whose settings were edited")
    return settings


def _index_segments(index: Path) -> list[dict]:
    """index.json's segments, each with the keys a session's table shows; else a ValueError naming the file."""
    try:
        doc = json.loads(index.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise ValueError(f"{index}: not a session index ({type(err).__name__}: {err})") from None
    segs = doc.get("segments") if isinstance(doc, dict) else None
    keys = ("file", "task", "controller", "preset")
    if not isinstance(segs, list) or not all(isinstance(g, dict) and all(k in g for k in keys) for g in segs):
        raise ValueError(f"{index}: not a session index of the lab (it needs a 'segments' list whose entries "
                         f"name {', '.join(keys)})")
    return segs


def _num(v) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else 0.0


class _Parts:
    """One pass's series: each entity's chunks as they come (times, values, the errors' wall clock), joined."""

    def __init__(self):
        self.t: dict[str, list] = {}
        self.v: dict[str, list] = {}
        self.walls: list[np.ndarray] = []

    def add(self, entity: str, t: np.ndarray, v: np.ndarray, batch, wall: bool) -> None:
        self.t.setdefault(entity, []).append(t)
        self.v.setdefault(entity, []).append(np.array(v))
        if wall and "wall_time" in batch.schema.names and entity in ("/errors/position", OLD_NORMS["/errors/position"]):
            self.walls.append(_ns_to_s(batch.column("wall_time")))

    def joined(self):
        """(times, values, rows) of each entity and the wall clock, as _fill's arrays."""
        t = {e: np.concatenate(x) for e, x in self.t.items()}
        v = {e: np.concatenate(x) for e, x in self.v.items()}  # with the errors' statistics (stats_key)
        walls = np.concatenate(self.walls) if self.walls else np.zeros(0)
        return t, v, {e: len(x) for e, x in t.items()}, walls


def _row_counts(reader, store, entities) -> dict[str, int]:
    """Rows of each named entity's temporal chunks, from a pass over them (the footer's manifest would be quicker,
    but holds a row and some 80 columns per chunk: 270 MB for an hour of live session)."""
    rows: dict[str, int] = {}
    if entities:
        for ch in reader.stream(store=store).filter(content=list(entities), has_timeline="sim_time"):
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    return rows


def _fill(reader, store, content, rows: dict[str, int] | None, wall: bool, norms_only: bool = False):
    """The second pass: scalar series into preallocated arrays (rows None: the only pass, their chunks joined at
    the end); events, properties and static paths as found."""
    if rows is None:
        rows, parts = {}, _Parts()
    else:
        parts = None
    t_of: dict[str, np.ndarray] = {}
    v_of: dict[str, np.ndarray] = {}
    at: dict[str, int] = {}
    walls = np.zeros((rows.get("/errors/position", 0) or rows.get(OLD_NORMS["/errors/position"], 0)) if wall else 0)
    events: list[tuple[float, str, str]] = []
    props: dict[str, dict] = {}
    statics: dict[str, tuple] = {}
    for ch in reader.stream(store=store).filter(content=content):
        batch = ch.to_record_batch()
        names = batch.schema.names
        entity = ch.entity_path
        if entity.startswith("/__properties/"):
            props[entity.rsplit("/", 1)[1]] = {n: batch.column(n).to_pylist()[0][0] for n in names
                                               if not n.startswith("rerun.")}
        elif "Scalars:scalars" in names and "sim_time" in names:
            k = batch.num_rows
            v = _values(batch.column("Scalars:scalars"), k)
            if norms_only and entity.startswith("/errors/"):
                v = v[:, NORM:]
            st = _values(batch.column(ERROR_STATS), k) if ERROR_STATS in names else None
            if parts is not None:
                parts.add(entity, _ns_to_s(batch.column("sim_time")), v, batch, wall)
                if st is not None:
                    parts.v.setdefault(stats_key(entity), []).append(st)
                continue
            if entity not in t_of:
                t_of[entity], v_of[entity], at[entity] = np.empty(rows[entity]), np.empty((rows[entity], v.shape[1])), 0
            i = at[entity]
            t_of[entity][i:i + k] = _ns_to_s(batch.column("sim_time"))
            v_of[entity][i:i + k] = v
            if st is not None:
                v_of.setdefault(stats_key(entity), np.empty((rows[entity], st.shape[1])))[i:i + k] = st
            if wall and "wall_time" in names and entity in ("/errors/position", OLD_NORMS["/errors/position"]):
                walls[i:i + k] = _ns_to_s(batch.column("wall_time"))
            at[entity] = i + k
        elif "TextLog:text" in names:
            t = _ns_to_s(batch.column("sim_time"))
            levels = batch.column("TextLog:level").to_pylist()
            for ti, lv, tx in zip(t, levels, batch.column("TextLog:text").to_pylist()):
                events.append((float(ti), lv[0] if lv else "", tx[0]))
        elif "LineStrips3D:strips" in names and "sim_time" not in names:  # a static path
            statics[entity] = (np.zeros(1), np.asarray(batch.column("LineStrips3D:strips").to_pylist()[0][0], float))
        del batch, ch
    if parts is not None:
        t_of, v_of, at, walls = parts.joined()
    series = dict(statics)
    shared = None
    for entity in t_of:
        t, v = t_of[entity][:at[entity]], v_of[entity][:at[entity]]
        st = v_of[stats_key(entity)][:at[entity]] if stats_key(entity) in v_of else None
        if len(t) > 1 and not np.all(t[1:] >= t[:-1]):
            order = np.argsort(t, kind="stable")
            t, v, st = t[order], v[order], (None if st is None else st[order])
        if shared is not None and len(shared) == len(t) and np.array_equal(shared, t):
            t = shared  # the error series share their rows: one time array for them
        shared = t if entity.startswith("/errors/") else shared
        series[entity] = (t, v)
        if st is not None:
            series[stats_key(entity)] = (t, st)
    return series, (np.sort(walls) if len(walls) else walls), events, props


def state_at(rec: Recording, t: float) -> dict:
    """The recorded state to fork from at sim time t: the last joints row at or before t (they are kept at the
    series rate), its joint velocities, and the task's start (its phase is t - task_start). Needs a recording
    read with "/joints/q" and "/joints/qd"."""
    missing = (np.zeros(0), np.zeros((0, 0)))  # a series not recorded
    tq, q = rec.series.get("/joints/q", missing)
    tqd, qd = rec.series.get("/joints/qd", missing)
    if not len(tq):
        raise ValueError(f"{rec.path}: no joint positions recorded")
    lo, hi = float(tq[0]), float(tq[-1])
    if not lo - 1e-9 <= t <= hi + 1e-9:
        raise ValueError(f"fork time {t:g} s is outside the recording's {lo:.3f}-{hi:.3f} s of sim time")
    i = int(np.searchsorted(tq, t + 1e-9, side="right")) - 1
    j = int(np.argmin(np.abs(tqd - tq[i])))
    return {"q": q[i], "qd": qd[j], "t": float(tq[i]), "task_start": float(rec.settings.get("task_start", 0.0))}


def recorded_pushes(rec: Recording) -> dict:
    """The pushes and drags of a recording: sim times (K,), link names (None where a push ended), points in the
    link frames (K, 3), world forces (K, 3) and the control period. Needs "/perturbation/**" read."""
    bodies = rec.settings.get("bodies")
    if "/perturbation/link" not in rec.series or not bodies:
        return {"t": np.zeros(0), "link": (), "local": np.zeros((0, 3)), "force": np.zeros((0, 3)),
                "dt": 1.0 / float(rec.settings.get("control_rate", 1080.0))}
    t, link = rec.series["/perturbation/link"]
    names = tuple(bodies[int(i)] if i >= 0 else None for i in link[:, 0])
    return {"t": t, "link": names, "local": rec.series["/perturbation/local"][1],
            "force": rec.series["/perturbation/force"][1], "dt": 1.0 / float(rec.settings["control_rate"])}


def _views(reader: RrdReader, store) -> list[tuple[str, str, str]]:
    out = []
    for ch in reader.stream(store=store):
        b = ch.to_record_batch()
        if "ViewBlueprint:class_identifier" in b.schema.names:
            out.append((_first_string(b, "ViewBlueprint:class_identifier"),
                        _first_string(b, "ViewBlueprint:display_name"), _first_string(b, "ViewBlueprint:space_origin")))
    return out


def _first_string(batch, name: str) -> str:
    """The first string of a record batch's column `name` ("" where the column is absent or empty)."""
    return (batch.column(name).to_pylist()[0] or [""])[0] if name in batch.schema.names else ""


def inspect_text(rec: Recording) -> str:
    """A run's settings and summary metrics, as a user checks them before comparing."""
    s, m, short = rec.settings, rec.metrics(), cut_note(rec)
    g = s.get("gains", {})
    lines = [
        f"recording   {rec.path}" + (f"   (segment {s['segment']} of a live session)" if s.get("segment") else ""),
        f"task        {s['task']} ({s.get('task_label', '')})",
        f"controller  {s['controller']}: {s.get('controller_label', s.get('controller_name', ''))}",
        f"preset      {s['preset']}   model: {s.get('params')}   seed: {s['seed']}"
        + (f"   knobs: {s['knobs']}" if s.get("knobs") else ""),
        f"rates       control {s.get('control_rate')} Hz, physics {_num(s.get('physics_rate')):.0f} Hz",
        "gains       " + ", ".join(f"{k}={_fmt(g[k])}" for k in ("Kp", "Kd", "Ko", "Ka", "alpha") if k in g),
        f"samples     {rec.steps()} control steps to {m['sim_time_s']:.3f} s of "
        f"sim time, {m['samples']} in the RMS window" + (f"   ({short})" if short else ""),
        f"RMS position error     {m['rms_position_m']:.6f} m  ({1e3 * m['rms_position_m']:.3f} mm)" + _window(s),
    ]
    if m["rms_orientation"] is not None:
        deg = np.degrees(2.0 * np.arcsin(min(1.0, m["rms_orientation"])))
        lines.append(f"RMS orientation error  {m['rms_orientation']:.6f} (|e_o| of eq. (72), no unit: about "
                     f"{deg:.3f} deg)")
    lines.append(f"saturated   {m['saturated']} control steps;  diverged: {m['diverged']};  invalid: {m['invalid']}"
                 + ("  (the watchdog: over 5 % of the control steps at a torque limit)" if m["invalid"] else ""))
    if s.get("forked_from"):
        lines.append(f"forked from {s['forked_from']}")
    if s.get("replayed_from"):
        lines.append(f"pushes from {s['replayed_from']}")
    lines.append(f"events      {len(rec.events)}")
    spans = rec.intervals()
    if len(spans) > 1 or rec.events:
        orient = m["rms_orientation"] is not None
        lines.append("intervals   between the events (sim time [s], RMS position [mm]"
                     + (", RMS orientation" if orient else "") + "):")
        for a, b, text in spans:
            mi = rec.metrics(a, b)
            o = f"  {mi['rms_orientation']:.5f}" if orient and mi["rms_orientation"] is not None else ""
            lines.append(f"  {a:9.3f} - {b:9.3f}  {1e3 * mi['rms_position_m']:8.3f}{o}   after: {text}")
    return "\n".join(lines)


def cut_note(rec: Recording) -> str:
    """"" for a whole recording, else what is cut off and up to when it reads (guard.cut_short), with the end its
    session's index gives a live segment."""
    live = rec.settings.get("live") and not (rec.finalised and not rec.extra.get("torn"))
    return cut_short(rec, _index_end(rec.path) if live else None)


def _index_end(path: Path) -> float | None:
    """A live segment's end as its session's index.json says (None: no index there, or no end in it)."""
    try:
        ends = [g.get("t_end") for g in _index_segments(path.parent / "index.json") if g["file"] == path.name]
    except ValueError:
        return None
    return float(ends[0]) if ends and isinstance(ends[0], (int, float)) else None


def _window(s: dict) -> str:
    lo, hi = s.get("window", [0.0, 1e9])
    if s.get("live"):
        return "  over the segment"
    return f"  over the task's window {lo:g}-{hi:g} s (Tables 1 and 2)"


def session_text(folder: str | Path) -> str:
    """A live session's folder: its segments, from index.json (or from the files' own settings without one). An
    entry naming a file outside the folder is a bad index (ValueError); a segment the index does not vouch for
    (open, or a size other than the index's) is read from its file, and one that is not whole says so."""
    folder = Path(folder)
    index = folder / "index.json"
    notes: list[str] = []
    if index.is_file():
        segs = [_indexed_segment(folder, index, g, notes) for g in _index_segments(index)]
    else:
        segs = [_file_segment(f, notes) for f in sorted(folder.glob("*.rrd"))]
    if not segs:
        raise ValueError(f"{folder}: a folder with no segments (.rrd files or index.json)")
    lines = [f"session     {folder}  ({len(segs)} segments" + ("" if index.is_file() else ", no index.json") + ")",
             "| segment | task | controller | preset | from [s] | to [s] | RMS position [mm] | started by |",
             "|---|---|---|---|---|---|---|---|"]
    for g in segs:
        rms = g.get("rms_position_m")
        lines.append(f"| {g['file']} | {g['task']} | {g['controller']} {g.get('controller_name', '')} | {g['preset']} "
                     f"| {_num(g.get('t_start')):.3f} | {_num(g.get('t_end')):.3f} | "
                     f"{'-' if rms is None else f'{1e3 * _num(rms):.3f}'} | {g.get('started_by', '')} |")
    return "\n".join(lines + notes)


def _indexed_segment(folder: Path, index: Path, g: dict, notes: list[str]) -> dict:
    """An index entry's row: the index's own figures where its closed segment's file has the size it wrote, else
    what the file holds (a note says when it is not whole, or missing)."""
    path = segment_file(folder, index, g["file"])
    if not path.is_file():
        notes.append(f"note        {g['file']}: no such file in the session folder (the index's figures)")
        return g
    if not g.get("open") and g.get("bytes") and path.stat().st_size == g["bytes"]:
        return g
    end = _num(g["t_end"]) if isinstance(g.get("t_end"), (int, float)) else None
    return {**g, **_file_segment(path, notes, end), "file": g["file"], "started_by": g.get("started_by", "")}


def _file_segment(f: Path, notes: list[str], end: float | None = None) -> dict:
    """A segment's row from its file's own settings and errors (a note for one that is not whole)."""
    rec = read_recording(f, views=False, norms_only=True)
    span = rec.span()
    short = cut_short(rec, end)
    if short:
        notes.append(f"note        {f.name}: {short}")
    return {"file": f.name, "task": rec.settings["task"], "controller": rec.settings["controller"],
            "controller_name": rec.settings.get("controller_name", ""), "preset": rec.settings["preset"],
            "t_start": span[0] if span else 0.0, "t_end": span[1] if span else 0.0,
            "rms_position_m": rec.metrics()["rms_position_m"] if span else None,
            "started_by": rec.settings.get("started_by", "?")}


def _fmt(v) -> str:
    if isinstance(v, list) and v and all(x == v[0] for x in v):
        return f"{v[0]:g}"
    return str(v)


