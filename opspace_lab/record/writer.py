"""Every run to a rerun `.rrd` recording: errors, joints, the arm in 3D, events and settings.

One explicit `rr.RecordingStream` per run (never the global stream), timeline `sim_time`, plus `wall_time`, the
wall clock at which each row was logged (what a reader uses to see how fresh a killed run's file is). The run
loop keeps every row in its own log anyway; every SEND_PERIOD of wall time it hands the new rows to the recorder,
which sends them as Arrow batches (one chunk per entity) and flushes the file, so a killed process loses at most
that much. The 3D scene (link poses, hand trace) is buffered at POSE_RATE and sent with the same batches.

Rates (issue 43: an arm-hour of live session about 0.2 GB, a third of what the errors at the control rate took):
the errors at ERROR_RATE, each row a block of control steps with its first sample and the block's statistics
(blocks.py: min, max, sum of squares and steps of |e|, so that the RMS errors and compare's peaks are those of
every control step), sent every SEND_PERIOD; joints, hand and null space at SERIES_RATE, link poses at POSE_RATE
(the lab's own 3D view's rate), pushes and torque saturation at every control step where they happen (sparse
rows), all sent every SCENE_PERIOD (each chunk costs about 1 kB of framing, so the slow series go in fewer, longer
chunks). The file's settings say the rates.

Entity layout (all vectors in world coordinates, SI units):

    /errors/position                       (4,) p_d - p [m] and |p_d - p| of a block's first step, and
                                           ErrorBlock:stats (4,) its min, max, sum of squares, steps of |p_d - p|
                                                                                 ERROR_RATE and at each cut, wall_time
    /errors/orientation                    (4,) e_o of eq. (72) and |e_o|, and its ErrorBlock:stats
                                                                                 the same rows (orientation tasks)
    /joints/{q, qd, tau_cmd, tau}          (n,)                                  SERIES_RATE
    /hand/{position, target}               (3,)                                  SERIES_RATE
    /nullspace/{posture_error, elbow}      q - q_rest [rad], elbow position [m]  SERIES_RATE
    /perturbation/{force, point, local, link}  push or drag force [N], its world point [m], the point in the link's
                                           frame [m], the link (index into the settings' `bodies`; -1 ends a push)
                                                                                 every control step while pushed
    /flags/saturated                       (n,) 1 where the joint's torque was clipped   steps with a clipped torque
    /world/arm/<body>, /world/base         link poses (POSE_RATE) with their visual geoms (static)
    /world/{target_path, hand_trace, hand, elbow, push}   the trace: a short strip every 1 / TRACE_RATE s, shown
                                           for the last TRACE_WINDOW s by the blueprint's visible time range
    /events                                text log: start, switches, gain edits, drags, pushes, divergence, end
    /__properties/settings                 the run's full settings (`json`) and its key fields
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from datetime import UTC, datetime
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from ._rerun_compat import save_with_blueprint, sweep_orphaned_streams
from ._rerun_compat import set_aside as _set_aside
from .blocks import STATS, Blocks
from .metrics import RunningRms

if TYPE_CHECKING:
    from ..model.geometry import VisualGeom

APP_ID = "opspace_lab"
SEND_PERIOD = 1.0  # [s] wall: the errors are sent and the file flushed at least this often: a killed run loses at
#                   most this much of them. Each chunk costs about 1.2 kB of framing whatever its rows (measured,
#                   issue 43): at 0.15 s the errors' framing alone was 0.1 GB an arm-hour
SCENE_PERIOD = 3.0  # [s] wall: the slower series (joints, hand, null space, pushes, saturation, 3D scene: some 25
#                    entities, a chunk each) are sent this often: a killed run loses at most this much of them
FLUSH_TIMEOUT = 10.0  # [s] the longest a flush may wait on the file: a disk that fails (full, gone) can wedge
#                     rerun's file writer, and a flush without a limit would then block the run forever
ERROR_RATE = 60.0  # [Hz] sim time, the errors' rows (blocks of control steps: nothing the RMS or a peak needs lost)
SERIES_RATE = 30.0  # [Hz] sim time, joints, hand and null-space series: forks start from a row of them
POSE_RATE = 30.0  # [Hz] sim time, link poses and 3D markers: the lab's own 3D view of one arm (live.pacing)
TRACE_RATE = 10.0  # [Hz] sim time, hand-trace strips
TRACE_WINDOW = 8.0  # [s] of hand trace drawn behind the hand
MAX_RECORDING_GB = 15.0  # the default disk budget of a live session's recordings: an arm-hour on an orientation
#                         task is about 0.17 GB (measured, issue 43), so a two-hour lecture of eight arms, 3 GB
TRACE_COLOR = (230, 90, 30)
AXIS_COLORS = [(214, 39, 40), (44, 160, 44), (31, 119, 180), (20, 20, 20)]  # x, y, z red green blue; the norm black
JOINT_COLORS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
                (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)]  # one distinct colour a joint
PATH_COLOR = (120, 120, 120)

JOINT_SERIES = ("joints/q", "joints/qd", "joints/tau_cmd", "joints/tau", "nullspace/posture_error", "flags/saturated")


def default_path(directory: str | Path, task: str, controller, preset: str) -> Path:
    """recordings/<UTC timestamp>_<task>_c<controller>_<preset>.rrd (an own law "law:MyLaw": _law-MyLaw_), made
    unique."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S.%fZ")
    who = str(controller).replace(":", "-") if str(controller).startswith("law:") else f"c{controller}"
    path = directory / f"{stamp}_{task}_{who}_{preset}.rrd"
    k = 1
    while path.exists():
        k += 1
        path = directory / f"{stamp}_{task}_{who}_{preset}_{k}.rrd"
    return path


def check_output(path: str | Path, what: str = "", folder: bool = False) -> Path:
    """Where a recording (or another output) is to be written, checked before the work rather than at the first
    write (rerun's writer fails there with a traceback, "Failed to create file"): not a folder (folder=True: not a
    file), and a file can be created in the nearest folder at or above it that exists (the writer makes the
    missing ones); a file there already can be written. A ValueError naming the value and what is wrong; the
    path, if it is one to write."""
    p = Path(path)
    name = f"{what} {str(path)!r}".strip()
    if not folder and p.is_dir():
        raise ValueError(f"{name} is a folder; give a file path")
    if folder and p.exists() and not p.is_dir():
        raise ValueError(f"{name} is a file, not a folder")
    above = p if folder else p.parent
    while not above.exists() and above != above.parent:
        above = above.parent
    if not above.is_dir():
        raise ValueError(f"{name}: {str(above)!r} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".opspace-lab-probe-", dir=above)
    except OSError as err:
        raise ValueError(f"{name}: no file can be created in {str(above)!r} ({err.strerror or err})") from None
    os.close(fd)
    os.unlink(probe)
    if p.is_file() and not os.access(p, os.W_OK):
        raise ValueError(f"{name} cannot be written (permission denied)")
    return p


def _flat(values: dict) -> dict:
    """The scalar fields of a dict, as a recording's property columns. An own law's "controller" ("law:Name", not
    a number) goes in a column "law" of its own: a column keeps one type in a process (rerun drops the value)."""
    flat = {k: v for k, v in values.items() if isinstance(v, (str, int, float, bool)) and v is not None}
    if isinstance(flat.get("controller"), str):
        flat["law"] = flat.pop("controller")
    return flat


def arm_eye(center) -> rrb.EyeControls3D:
    """A camera that frames the whole arm (shoulder at about 0.3 m height, hand 0.36 m out) and the task around
    `center`, from the front right and above, z up."""
    c = np.asarray(center, float)
    look = 0.5 * (c + np.array([0.28, 0.0, 0.28]))  # between the shoulder and the task
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=look + np.array([0.8, 0.8, 0.4]),
                             look_target=look, eye_up=[0.0, 0.0, 1.0])


def plane_eye(center, span: float = 0.25) -> rrb.EyeControls3D:
    """A camera square onto the task plane (x-z, through `center`, seen from the hand's side, +y), at a distance
    that fits a task `span` [m] wide."""
    c = np.asarray(center, float)
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=c + np.array([0.0, 1.6 * span, 0.0]),
                             look_target=c, eye_up=[0.0, 0.0, 1.0])


def trace_window() -> rrb.VisibleTimeRange:
    return rrb.VisibleTimeRange("sim_time", start=rrb.TimeRangeBoundary.cursor_relative(seconds=-TRACE_WINDOW),
                                end=rrb.TimeRangeBoundary.cursor_relative())


def default_blueprint(orientation: bool = True, center=(0.404, 0.363, 0.011)) -> rrb.Blueprint:
    """The layout a recording opens with: the whole arm and the task in 3D beside the error, torque and
    null-space plots."""
    legend = rrb.PlotLegend(corner=rrb.Corner2D.RightTop)
    plots = [rrb.TimeSeriesView(origin="/errors/position", name="position error p_d - p and |p_d - p| [m]",
                                plot_legend=legend)]
    if orientation:
        plots.append(rrb.TimeSeriesView(origin="/errors/orientation", name="orientation error e_o, |e_o|, eq. (72)",
                                        plot_legend=legend))
    plots += [
        rrb.TimeSeriesView(origin="/joints/tau", name="joint torques [N m]", plot_legend=legend),
        rrb.TimeSeriesView(origin="/nullspace/posture_error", name="null-space posture error q - q_rest [rad]",
                           plot_legend=legend),
    ]
    arm = rrb.Spatial3DView(origin="/world", name="Sarcos Master Arm", eye_controls=arm_eye(center),
                            time_ranges=trace_window())
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(arm, rrb.TextLogView(origin="/events", name="events"), row_shares=[4, 1]),
            rrb.Vertical(*plots),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def open_stream(path: str | Path, recording_id: str, blueprint: rrb.Blueprint) -> rr.RecordingStream:
    """A recording stream saving to `path` with `blueprint` as the file's default layout.

    What `rec.save(path, default_blueprint=...)` does, except that the blueprint's own stream is disconnected
    once its content is taken: save() leaves it open, and each open stream holds two OS threads (its batcher
    and its sink) for the life of the process (measured with rerun-sdk 0.41: 20 recorded runs, 2 -> 42
    threads). With release_streams() after close, a process that records many runs keeps a flat thread count.
    """
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id, send_properties=True)
    try:
        save_with_blueprint(rec, path, APP_ID, blueprint)
    except RuntimeError as err:  # rerun's "Failed to create file: <reason>, path: ...": an OSError naming the path
        if not str(err).startswith("Failed to create file"):
            raise
        reason = str(err).removeprefix("Failed to create file: ").split(", path:")[0]
        raise OSError(f"cannot create the recording {str(path)!r} ({reason})") from None
    return rec


def release_streams() -> None:
    """Free the OS threads of closed recording streams: rerun keeps two threads (its batcher and its sink) per
    stream until a sweep destroys the orphaned ones (what `rr.init` does), so a process that records many runs
    sweeps after each. The sweep flushes every stream without a time limit, so once a file has failed (its
    writer may be wedged) the process stops sweeping: two threads per later recording are the price of never
    hanging on a dead disk."""
    sweep_orphaned_streams()


def _ns(t: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(t) * 1e9).astype(np.int64)


def arrow_batch(t: np.ndarray, columns, wall: np.ndarray | None = None) -> pa.RecordBatch:
    """Many entities' columns of the same rows as ONE Arrow record batch, which rerun splits into one chunk per
    entity (`Chunk.from_record_batch`): the chunks `send_columns` writes, at a fraction of the cost of one
    `send_columns` call per entity (~0.2 ms each, whatever their length).

    columns: (entity, archetype, component, component type, values (K, w), vector) with `vector` False for
    Scalars (w float64 values per row) and True for one w-vector per row (float32, e.g. a translation).
    Timelines: sim_time [s], and wall_time [s since the epoch] if given. The schema of a set of columns is made
    once (_schema), the arrays over the values' own buffers: a send of the errors costs tens of us, not hundreds.
    """
    k = len(t)
    schema = _schema(tuple((e, a, c, ct, v.shape[1], vec) for e, a, c, ct, v, vec in columns), wall is not None)
    fields = iter(schema)
    arrays = [pa.Array.from_buffers(next(fields).type, k, [None, pa.py_buffer(_ns(t))])]
    if wall is not None:
        arrays.append(pa.Array.from_buffers(next(fields).type, k, [None, pa.py_buffer(_ns(wall))]))
    for (_, _, _, _, values, vector), field in zip(columns, fields):
        if vector == "stats":  # one struct of the named statistics per row (_error_stats)
            arrays.append(_stats_array(field.type, values))
            continue
        w = values.shape[1]
        flat = np.ascontiguousarray(values, dtype=np.float32 if vector else np.float64).ravel()
        inner = pa.Array.from_buffers(field.type.value_type if not vector else field.type.value_type.value_type,
                                      len(flat), [None, pa.py_buffer(flat)])
        if vector:
            inner = pa.Array.from_buffers(field.type.value_type, k, [None], children=[inner])
            offsets = np.arange(k + 1, dtype=np.int32)
        else:
            offsets = np.arange(0, k * w + 1, w, dtype=np.int32)
        arrays.append(pa.Array.from_buffers(field.type, k, [None, pa.py_buffer(offsets)], children=[inner]))
    return pa.RecordBatch.from_arrays(arrays, schema=schema)


@lru_cache(maxsize=256)
def _schema(columns: tuple, wall: bool) -> pa.Schema:
    """arrow_batch's schema: the timelines, then one list column per (entity, archetype, component, component
    type, width, vector) with rerun's metadata."""
    idx = {b"rerun:kind": b"index"}
    fields = [pa.field("sim_time", pa.duration("ns"), metadata={**idx, b"rerun:index_name": b"sim_time"})]
    if wall:
        fields.append(pa.field("wall_time", pa.timestamp("ns"), metadata={**idx, b"rerun:index_name": b"wall_time"}))
    for entity, archetype, component, ctype, w, vector in columns:
        kind = (pa.list_(pa.binary(8 * len(STATS))) if vector == "stats"
                else pa.list_(pa.list_(pa.field("item", pa.float32(), nullable=False), w)) if vector
                else pa.list_(pa.float64()))
        fields.append(pa.field(f"/{entity}:{component}", kind, metadata={
            b"rerun:kind": b"data", b"rerun:archetype": _qualified("archetypes", archetype),
            b"rerun:component": component.encode(), b"rerun:component_type": _qualified("components", ctype),
            b"rerun:entity_path": f"/{entity}".encode()}))
    return pa.schema(fields)


def _qualified(kind: str, name: str) -> bytes:
    """rerun's own archetype or component type ("Scalars": rerun.archetypes.Scalars), or the lab's own, named in
    full ("opspace_lab.ErrorBlock")."""
    return (name if "." in name else f"rerun.{kind}.{name}").encode()


def _scalars(entity: str, values: np.ndarray):
    return (entity, "Scalars", "Scalars:scalars", "Scalar", values, False)


ERROR_STATS = "ErrorBlock:stats"  # the errors' block statistics (blocks.STATS), a component of the lab's own


def _error_stats(entity: str, stats: np.ndarray):
    """The errors' block statistics (blocks.STATS, float64 little-endian, in that order) as one 32-byte value a
    row: a type rerun's viewer does not plot (it drew a list of floats, and even a struct's fields, as more lines
    in the error plot, measured: the steps, 18, set its scale)."""
    return (entity, "opspace_lab.ErrorBlock", ERROR_STATS, "opspace_lab.ErrorStats", stats, "stats")


def _stats_array(kind: pa.DataType, values: np.ndarray) -> pa.Array:
    """(K, 4) statistics as rerun's list column of one fixed-size binary value per row."""
    k = len(values)
    raw = np.ascontiguousarray(values, dtype="<f8")
    inner = pa.Array.from_buffers(kind.value_type, k, [None, pa.py_buffer(raw)])
    return pa.Array.from_buffers(kind, k, [None, pa.py_buffer(np.arange(k + 1, dtype=np.int32))], children=[inner])


def _log_geoms(rec: rr.RecordingStream, path: str, geoms: list[VisualGeom]) -> None:
    from ..model.spatial import xyzw_from_wxyz  # imported where a run is written (the readers need no numba)

    for i, g in enumerate(geoms):
        color = (np.asarray(g.rgba) * 255).astype(np.uint8)
        quat = [xyzw_from_wxyz(g.quat)]
        arch: rr.Capsules3D | rr.Cylinders3D | rr.Boxes3D | rr.Ellipsoids3D
        if g.kind == "capsule":
            axis = _rotate(g.quat, np.array([0.0, 0.0, 1.0]))
            start = g.pos - axis * g.size[1]
            arch = rr.Capsules3D(lengths=[2 * g.size[1]], radii=[g.size[0]], translations=[start], quaternions=quat,
                                 colors=[color])
        elif g.kind == "cylinder":
            arch = rr.Cylinders3D(lengths=[2 * g.size[1]], radii=[g.size[0]], centers=[g.pos], quaternions=quat,
                                  colors=[color], fill_mode="solid")
        elif g.kind == "box":
            arch = rr.Boxes3D(half_sizes=[g.size], centers=[g.pos], quaternions=quat, colors=[color],
                              fill_mode="solid")
        else:
            arch = rr.Ellipsoids3D(half_sizes=[[g.size[0]] * 3], centers=[g.pos], colors=[color], fill_mode="solid")
        rec.log(f"{path}/geom{i}", arch, static=True)


def _rotate(quat_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, u = quat_wxyz[0], quat_wxyz[1:]
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


class RunRecorder:
    """Writes one run (or one segment of a live session). Use as a context manager, or call close(): the file is
    finalised (footer) on close, and close() returns the segment's summary (rows, sim times, RMS errors)."""

    FIELDS = ("p", "p_target", "quat", "quat_target", "q", "qd", "tau_cmd", "tau", "elbow", "link", "force", "point",
              "local")  # the log's columns that `send` reads (run.recording.send_rows copies only these)

    def __init__(self, path: str | Path, settings: dict, *, joint_names, q_rest: np.ndarray, tau_max: np.ndarray,
                 bodies: list[str], geoms: list[VisualGeom], target_path: np.ndarray | None = None,
                 orientation: bool = True, control_rate: float = 1080.0, clock=time.monotonic):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.every = max(1, int(round(control_rate / SERIES_RATE)))  # control rows per SERIES_RATE row
        every_error = max(1, int(round(control_rate / ERROR_RATE)))  # control rows per block of the errors
        window = [float(w) for w in settings.get("window", [])[:2] if abs(float(w)) < 1e8]
        self._blocks = Blocks(every_error, control_rate, cuts=window)  # blocks start at the window's bounds
        self.bodies = list(bodies)
        settings = dict(settings, bodies=self.bodies, orientation=orientation, series_rates={
            "errors": control_rate / every_error, "error blocks": every_error,
            "error stats": f"{ERROR_STATS}: {', '.join(STATS)} of the norm over each row's control steps",
            "error cuts": "a row also starts at each event and at the window's bounds",
            "joints, hand, nullspace": control_rate / self.every, "world": POSE_RATE,
            "perturbation, flags": "every control step where a push acts or a torque is clipped"})
        center = settings.get("task_center")
        if center is None and target_path is not None:
            center = target_path.mean(axis=0)
        self.rec = open_stream(self.path, self.path.stem, default_blueprint(orientation, *(
            [center] if center is not None else [])))
        self._clock = clock
        self._q_rest = np.asarray(q_rest, float)
        self._tau_max = np.asarray(tau_max, float)
        self._pose_t: list[float] = []
        self._pose: list[tuple] = []
        self._trace: list[np.ndarray] = []  # hand positions since the last strip
        self._strips_t: list[float] = []  # strips waiting for the next batch
        self._strips: list[np.ndarray] = []
        self._next_pose = 0.0
        self._next_trace = 0.0
        self._rows = 0  # control rows received
        self._pushed = False  # whether the last row received had a push acting
        self._rms_p, self._rms_o = RunningRms(), RunningRms()  # the summary's RMS errors (metrics.rms)
        self._t0: float | None = None  # sim time [s] of the first and last rows received
        self._t1: float | None = None
        self._last_send = self._last_scene = clock()
        self._slow: list[tuple] = []  # the slower series' batches, sent every SCENE_PERIOD
        self.closed = False
        self.failed = False
        self.orientation = orientation
        self.settings = settings
        try:
            self._write_statics(settings, joint_names, geoms, target_path)
        except Exception:  # e.g. a full disk at the first write: set the stream aside as close() would
            self.failed = self.closed = True
            _set_aside(self.rec)
            raise

    def _write_statics(self, settings, joint_names, geoms, target_path) -> None:
        """Settings, series styles, the arm's shapes and the desired path, flushed first."""
        self._send_settings(settings)
        names = list(joint_names)
        for entity in JOINT_SERIES:
            self.rec.log(entity, rr.SeriesLines(names=names, colors=JOINT_COLORS[:len(names)]), static=True)
        self.rec.log("errors/position", rr.SeriesLines(names=["x", "y", "z", "|p_d - p|"], colors=AXIS_COLORS,
                                                        widths=[1.0, 1.0, 1.0, 2.5]), static=True)
        if self.orientation:
            self.rec.log("errors/orientation", rr.SeriesLines(names=["x", "y", "z", "|e_o|"], colors=AXIS_COLORS,
                                                               widths=[1.0, 1.0, 1.0, 2.5]), static=True)
        for body in {g.body for g in geoms}:
            _log_geoms(self.rec, "world/base" if body == "world" else f"world/arm/{body}",
                       [g for g in geoms if g.body == body])
        if target_path is not None:
            self.rec.log("world/target_path", rr.LineStrips3D([target_path], colors=[PATH_COLOR],
                                                              radii=rr.Radius.ui_points([1.5])), static=True)
        self._flush()  # settings and statics first in the file: a file cut short still says what it holds

    def _send_settings(self, settings: dict) -> None:
        json_text = json.dumps(settings, sort_keys=True)
        self.rec.send_property("settings", rr.AnyValues(json=json_text, **_flat(settings)))

    # -- the run's rows ------------------------------------------------------------------------------------
    def due(self) -> bool:
        """Whether buffered rows should be sent now (every SEND_PERIOD of wall time)."""
        return self._clock() - self._last_send > SEND_PERIOD

    def send(self, t: np.ndarray, wall: np.ndarray, rows: dict[str, np.ndarray]) -> None:
        """Send control-step rows (K,) of the run's log (names as in run.runner.LOG_FIELDS): the errors now,
        the rest with the 3D scene every SCENE_PERIOD; flush the file. The rows may be views of the log: what is
        kept for later is copied."""
        t = np.asarray(t, float)
        K = len(t)
        if K == 0:
            return
        e_p = rows["p_target"] - rows["p"]
        n_p = np.sqrt(np.sum(e_p**2, axis=1))
        self._rms_p.add(e_p)
        self._t0 = float(t[0]) if self._t0 is None else self._t0
        self._t1 = float(t[-1])
        errors = [np.c_[e_p, n_p]]
        if self.orientation:
            from ..model.spatial import orientation_errors

            e_o = orientation_errors(rows["quat_target"], rows["quat"])  # eq. (72)
            n_o = np.sqrt(np.sum(e_o**2, axis=1))
            self._rms_o.add(e_o)
            errors.append(np.c_[e_o, n_o])
        self._send_blocks(self._blocks.add(t, np.asarray(wall, float), errors))
        dec = np.nonzero((self._rows + np.arange(K)) % self.every == 0)[0]
        self._rows += K
        if len(dec):
            r = {k: v[dec] for k, v in rows.items() if k in ("q", "qd", "tau_cmd", "tau", "p", "p_target", "elbow")}
            self._slow.append((t[dec], [(e, v) for e, v in (
                ("joints/q", r["q"]), ("joints/qd", r["qd"]), ("joints/tau_cmd", r["tau_cmd"]),
                ("joints/tau", r["tau"]), ("hand/position", r["p"]), ("hand/target", r["p_target"]),
                ("nullspace/posture_error", r["q"] - self._q_rest), ("nullspace/elbow", r["elbow"]))]))
        pushed = rows["link"][:, 0] >= 0
        ends = ~pushed & np.concatenate(([self._pushed], pushed[:-1]))  # the first row after a push: link -1
        keep = np.nonzero(pushed | ends)[0]
        self._pushed = bool(pushed[-1])
        if len(keep):
            self._slow.append((t[keep], [(f"perturbation/{k}", rows[k][keep]) for k in ("force", "point", "local",
                                                                                        "link")]))
        sat = np.abs(rows["tau_cmd"]) > self._tau_max
        clipped = np.nonzero(sat.any(axis=1))[0]
        if len(clipped):
            self._slow.append((t[clipped], [("flags/saturated", sat[clipped].astype(float))]))
        if self._clock() - self._last_scene > SCENE_PERIOD:
            self._send_scene()
        else:
            self._flush()
        self._last_send = self._clock()

    def _send_blocks(self, blocks: tuple | None) -> None:
        """The errors' whole blocks (blocks.Blocks): each row its first sample (what the viewer plots) and its
        statistics, the position's with the wall clock of its first step."""
        if blocks is None:
            return
        t, wall, series = blocks
        for entity, (first, stats), clock in zip(("errors/position", "errors/orientation"), series, (wall, None)):
            self.rec.send_record_batch(arrow_batch(t, [_scalars(entity, first), _error_stats(entity, stats)],
                                                   wall=clock))

    def pose_due(self, t: float) -> bool:
        return t >= self.next_pose - 1e-12

    @property
    def next_pose(self) -> float:
        """[s] sim time from which the next link poses are due (POSE_RATE)."""
        return self._next_pose

    def log_pose(self, t: float, xpos: np.ndarray, xquat: np.ndarray, hand: np.ndarray, elbow: np.ndarray,
                 push: tuple | None = None) -> None:
        """Link poses (len(bodies), 3) and quaternions (w x y z) in world coordinates, at POSE_RATE; the recorder
        keeps the arrays it is given."""
        self._next_pose = t + 1.0 / POSE_RATE
        self._pose_t.append(t)
        self._pose.append((xpos, xquat, hand, elbow))
        self._trace.append(hand)
        if t >= self._next_trace - 1e-12:  # a strip from the last strip's end to here
            self._next_trace = t + 1.0 / TRACE_RATE
            if len(self._trace) > 1:
                self._strips_t.append(t)
                self._strips.append(np.array(self._trace))
            self._trace = [hand]
        if push is not None:
            self.rec.set_time("sim_time", duration=t)
            point, force = push
            self.rec.log("world/push", rr.Arrows3D(origins=[point], vectors=[force * 0.005], colors=[[220, 30, 30]]))

    def event(self, t: float, text: str, level: str = "INFO") -> None:
        """A text log entry at sim time t (controller or gain change, push, divergence, reset, ...); the errors'
        next block starts there (the RMS between events is exact)."""
        self._blocks.cut(t)
        self.rec.set_time("sim_time", duration=t)
        self.rec.log("events", rr.TextLog(text, level=level))

    # -- sending ------------------------------------------------------------------------------------------
    def _send_scene(self) -> None:
        """The slower series, joined per entity into one batch each, and the 3D scene; flush the file."""
        groups: dict[tuple, list] = {}
        for t, cols in self._slow:  # batches of the same entities join into one chunk each
            groups.setdefault(tuple(e for e, _ in cols), []).append((t, cols))
        for batches in groups.values():
            t = np.concatenate([b[0] for b in batches])
            cols = [_scalars(e, np.concatenate([b[1][i][1] for b in batches])) for i, (e, _) in
                    enumerate(batches[0][1])]
            self.rec.send_record_batch(arrow_batch(t, cols))
        self._slow = []
        if self._pose_t:
            xpos = np.array([p[0] for p in self._pose])  # (K, nb, 3)
            xquat = np.array([p[1] for p in self._pose])[:, :, [1, 2, 3, 0]]  # (K, nb, 4) x y z w for rerun
            cols = []
            for i, body in enumerate(self.bodies):
                cols.append((f"world/arm/{body}", "Transform3D", "Transform3D:translation", "Translation3D",
                             xpos[:, i], True))
                cols.append((f"world/arm/{body}", "Transform3D", "Transform3D:quaternion", "RotationQuat",
                             xquat[:, i], True))
            for j, name in ((2, "hand"), (3, "elbow")):
                cols.append((f"world/{name}", "Points3D", "Points3D:positions", "Position3D",
                             np.array([p[j] for p in self._pose]), True))
            self.rec.send_record_batch(arrow_batch(np.array(self._pose_t), cols))
            self._pose_t, self._pose = [], []
        if self._strips_t:
            n = len(self._strips)
            strips = rr.LineStrips3D.columns(strips=self._strips, colors=[TRACE_COLOR] * n,
                                             radii=rr.Radius.ui_points([3.0] * n))
            self.rec.send_columns("world/hand_trace", indexes=[rr.TimeColumn("sim_time", duration=self._strips_t)],
                                  columns=strips.partition(lengths=[1] * n))
            self._strips_t, self._strips = [], []
        self._flush()
        self._last_send = self._last_scene = self._clock()

    def _flush(self) -> None:
        try:
            self.rec.flush(timeout_sec=FLUSH_TIMEOUT)
        except Exception:
            self.failed = True  # the file's writer is gone: close() will not wait on it again
            raise

    def summary(self) -> dict:
        """What the index of a session says of this segment: rows, sim times, RMS errors over it."""
        n = self._rows
        return {"rows": n, "t_start": self._t0, "t_end": self._t1,
                "rms_position_m": self._rms_p.value if n else None,
                "rms_orientation": self._rms_o.value if n and self.orientation else None}

    def close(self, summary: dict | None = None) -> dict:
        """Send what is buffered, store the summary, write the footer, release the stream's threads. Safe to
        call twice; returns summary(). After a failed write the stream is set aside without waiting on it
        (its two threads are then left: waiting on a wedged writer would block the run)."""
        if self.closed:
            return self.summary()
        self.closed = True
        rec = self.rec
        try:
            if not self.failed:
                self._send_blocks(self._blocks.flush())
                self._send_scene()
                if summary is not None:
                    rec.send_property("summary", rr.AnyValues(**_flat(summary)))
                self._flush()
        except Exception:
            self.failed = True  # whatever failed, the stream is not waited on again
            raise
        finally:
            del self.rec
            if self.failed:  # set aside, never flushed again (nor at exit: rerun's exit handler flushes all)
                _set_aside(rec)
            else:
                rec.disconnect()
                del rec
                release_streams()
        return self.summary()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
