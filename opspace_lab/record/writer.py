"""Every run to a rerun `.rrd` recording: errors, joints, the arm in 3D, events and settings.

One explicit `rr.RecordingStream` per run (never the global stream), timeline `sim_time`, plus `wall_time`, the
wall clock at which each row was logged (what a reader uses to see how fresh a killed run's file is). The run
loop keeps every row in its own log anyway; every SEND_PERIOD of wall time it hands the new rows to the recorder,
which sends them as one Arrow batch (one chunk per entity) and flushes the file, so a killed process loses at
most that much. The 3D scene (link poses, hand trace) is buffered at POSE_RATE and sent with the same batches.

Entity layout (all vectors in world coordinates, SI units):

    /joints/{q, qd, tau_cmd, tau}          (n,) per control step
    /hand/{position, target}               (3,)
    /errors/position/{vector, norm}        p_d - p and |p_d - p| [m]
    /errors/orientation/{vector, norm}     e_o of eq. (72) and its norm (orientation tasks only)
    /nullspace/{posture_error, elbow}      q - q_rest [rad], elbow position [m]
    /perturbation/{force, point}           applied push [N] and its point [m]
    /flags/saturated                       (n,) 1 where the joint's torque was clipped
    /world/arm/<body>, /world/base         link poses (POSE_RATE) with their visual geoms (static)
    /world/{target_path, hand_trace, hand, elbow, push}
    /events                                text log: start, switches, pushes, divergence, reset, end
    /__properties/settings                 the run's full settings (`json`) and its key fields
"""

from __future__ import annotations

import json
import time
from collections import deque
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from ..model.geometry import VisualGeom
from ..model.spatial import orientation_errors, xyzw_from_wxyz

APP_ID = "opspace_lab"
SEND_PERIOD = 0.15  # [s] wall: buffered rows are sent and the file flushed at least this often. Each
#                    send_columns call costs ~0.2 ms whatever its length, so batches are made as long as the
#                    0.25 s loss bound allows: a killed run loses at most SEND_PERIOD plus one send.
POSE_RATE = 60.0  # [Hz] sim time, link poses and 3D markers
TRACE_RATE = 10.0  # [Hz] sim time, hand-trace line updates
TRACE_WINDOW = 8.0  # [s] of hand trace drawn behind the hand

JOINT_SERIES = ("joints/q", "joints/qd", "joints/tau_cmd", "joints/tau", "nullspace/posture_error", "flags/saturated")


def default_path(directory: str | Path, task: str, controller: int, preset: str) -> Path:
    """recordings/<UTC timestamp>_<task>_c<controller>_<preset>.rrd, made unique."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S.%fZ")
    path = directory / f"{stamp}_{task}_c{controller}_{preset}.rrd"
    k = 1
    while path.exists():
        k += 1
        path = directory / f"{stamp}_{task}_c{controller}_{preset}_{k}.rrd"
    return path


def default_blueprint(orientation: bool = True) -> rrb.Blueprint:
    """The layout a recording opens with: the arm in 3D beside the error, torque and null-space plots."""
    plots = [rrb.TimeSeriesView(origin="/errors/position/norm", name="position error |p_d - p| [m]")]
    if orientation:
        plots.append(rrb.TimeSeriesView(origin="/errors/orientation/norm", name="orientation error |e_o|, eq. (72)"))
    plots += [
        rrb.TimeSeriesView(origin="/joints/tau", name="joint torques [N m]"),
        rrb.TimeSeriesView(origin="/nullspace/posture_error", name="null-space posture error q - q_rest [rad]"),
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial3DView(origin="/world", name="Sarcos Master Arm"),
                         rrb.TextLogView(origin="/events", name="events"), row_shares=[4, 1]),
            rrb.Vertical(*plots),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def compare_blueprint(labels: list[str], orientation: bool) -> rrb.Blueprint:
    """Several runs overlaid: their errors in the same plots (time-aligned on sim_time), traces in one 3D view."""
    pos = rrb.TimeSeriesView(origin="/runs", name="position error |p_d - p| [m]",
                             contents=[f"/runs/{lb}/errors/position/norm" for lb in labels])
    views = [pos]
    if orientation:
        views.append(rrb.TimeSeriesView(origin="/runs", name="orientation error |e_o|, eq. (72)",
                                        contents=[f"/runs/{lb}/errors/orientation/norm" for lb in labels]))
    traces = rrb.Spatial3DView(
        origin="/runs", name="hand traces",
        contents=[f"/runs/{labels[0]}/world/target_path"] + [f"/runs/{lb}/world/hand_trace" for lb in labels],
    )
    return rrb.Blueprint(rrb.Horizontal(traces, rrb.Vertical(*views), column_shares=[1, 1]), collapse_panels=True)


def _ns(t: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(t) * 1e9).astype(np.int64)


def arrow_batch(t: np.ndarray, columns, wall: np.ndarray | None = None) -> pa.RecordBatch:
    """Many entities' columns of the same rows as ONE Arrow record batch, which rerun splits into one chunk per
    entity (`Chunk.from_record_batch`): the chunks `send_columns` writes, at a fraction of the cost of one
    `send_columns` call per entity (~0.2 ms each, whatever their length).

    columns: (entity, archetype, component, component type, values (K, w), vector) with `vector` False for
    Scalars (w float64 values per row) and True for one w-vector per row (float32, e.g. a translation).
    Timelines: sim_time [s], and wall_time [s since the epoch] if given.
    """
    k = len(t)
    idx = {b"rerun:kind": b"index"}
    fields = [pa.field("sim_time", pa.duration("ns"), metadata={**idx, b"rerun:index_name": b"sim_time"})]
    arrays = [pa.array(_ns(t), type=pa.duration("ns"))]
    if wall is not None:
        fields.append(pa.field("wall_time", pa.timestamp("ns"), metadata={**idx, b"rerun:index_name": b"wall_time"}))
        arrays.append(pa.array(_ns(wall), type=pa.timestamp("ns")))
    for entity, archetype, component, ctype, values, vector in columns:
        w = values.shape[1]
        flat = np.ascontiguousarray(values, dtype=np.float32 if vector else np.float64).ravel()
        if vector:
            inner = pa.FixedSizeListArray.from_arrays(
                pa.array(flat), type=pa.list_(pa.field("item", pa.float32(), nullable=False), w))
            arr = pa.ListArray.from_arrays(pa.array(np.arange(k + 1, dtype=np.int32)), inner)
        else:
            arr = pa.ListArray.from_arrays(pa.array(np.arange(0, k * w + 1, w, dtype=np.int32)), pa.array(flat))
        arrays.append(arr)
        fields.append(pa.field(f"/{entity}:{component}", arr.type, metadata={
            b"rerun:kind": b"data", b"rerun:archetype": f"rerun.archetypes.{archetype}".encode(),
            b"rerun:component": component.encode(), b"rerun:component_type": f"rerun.components.{ctype}".encode(),
            b"rerun:entity_path": f"/{entity}".encode()}))
    return pa.RecordBatch.from_arrays(arrays, schema=pa.schema(fields))


def _scalars(entity: str, values: np.ndarray):
    return (entity, "Scalars", "Scalars:scalars", "Scalar", values, False)


def _log_geoms(rec: rr.RecordingStream, path: str, geoms: list[VisualGeom]) -> None:
    for i, g in enumerate(geoms):
        color = (np.asarray(g.rgba) * 255).astype(np.uint8)
        quat = [xyzw_from_wxyz(g.quat)]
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
    """Writes one run. Use as a context manager, or call close(): the file is finalised (footer) on close."""

    def __init__(self, path: str | Path, settings: dict, *, joint_names, q_rest: np.ndarray, tau_max: np.ndarray,
                 bodies: list[str],
                 geoms: list[VisualGeom], target_path: np.ndarray | None = None, orientation: bool = True,
                 clock=time.monotonic):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(APP_ID, recording_id=self.path.stem, send_properties=True)
        self.rec.save(str(self.path), default_blueprint=default_blueprint(orientation))
        self._clock = clock
        self._q_rest = np.asarray(q_rest, float)
        self._tau_max = np.asarray(tau_max, float)
        self.bodies = list(bodies)
        self._pose_t: list[float] = []
        self._pose: list[tuple] = []
        self._trace: deque = deque()  # the hand's last TRACE_WINDOW seconds, at POSE_RATE
        self._trace_t: deque = deque()
        self._strips_t: list[float] = []  # snapshots of the trace, sent with the next batch
        self._strips: list[np.ndarray] = []
        self._next_pose = 0.0
        self._next_trace = 0.0
        self._last_send = clock()
        self.closed = False
        self.orientation = orientation
        self._send_settings(settings)
        names = list(joint_names)
        for entity in JOINT_SERIES:
            self.rec.log(entity, rr.SeriesLines(names=names), static=True)
        for body in {g.body for g in geoms}:
            _log_geoms(self.rec, "world/base" if body == "world" else f"world/arm/{body}",
                       [g for g in geoms if g.body == body])
        if target_path is not None:
            self.rec.log("world/target_path", rr.LineStrips3D([target_path], colors=[[150, 150, 150]],
                                                              radii=[0.002]), static=True)

    def _send_settings(self, settings: dict) -> None:
        flat = {k: v for k, v in settings.items() if isinstance(v, (str, int, float, bool)) and v is not None}
        self.rec.send_property("settings", rr.AnyValues(json=json.dumps(settings, sort_keys=True), **flat))

    # -- the run's rows ------------------------------------------------------------------------------------
    def due(self) -> bool:
        """Whether buffered rows should be sent now (every SEND_PERIOD of wall time)."""
        return self._clock() - self._last_send > SEND_PERIOD

    def send(self, t: np.ndarray, wall: np.ndarray, rows: dict[str, np.ndarray]) -> None:
        """Send control-step rows (K,) of the run's log (names as in run.runner.LOG_FIELDS), with what is
        buffered of the 3D scene, and flush the file."""
        series = [_scalars(e, v) for e, v in self._series(rows)]
        self.rec.send_record_batch(arrow_batch(t, series, wall=wall))
        self._send_scene()

    def pose_due(self, t: float) -> bool:
        return t >= self._next_pose - 1e-12

    def log_pose(self, t: float, xpos: np.ndarray, xquat: np.ndarray, hand: np.ndarray, elbow: np.ndarray,
                 push: tuple | None = None) -> None:
        """Link poses (len(bodies), 3) and quaternions (w x y z) in world coordinates, at POSE_RATE; the recorder
        keeps the arrays it is given."""
        self._next_pose = t + 1.0 / POSE_RATE
        self._pose_t.append(t)
        self._pose.append((xpos, xquat, hand, elbow))
        self._trace.append(hand)
        self._trace_t.append(t)
        while self._trace_t[0] < t - TRACE_WINDOW:
            self._trace_t.popleft()
            self._trace.popleft()
        if t >= self._next_trace - 1e-12:
            self._next_trace = t + 1.0 / TRACE_RATE
            self._strips_t.append(t)
            self._strips.append(np.array(self._trace))
        if push is not None:
            self.rec.set_time("sim_time", duration=t)
            point, force = push
            self.rec.log("world/push", rr.Arrows3D(origins=[point], vectors=[force * 0.005], colors=[[220, 30, 30]]))

    def event(self, t: float, text: str, level: str = "INFO") -> None:
        """A text log entry at sim time t (controller or gain change, push, divergence, reset, ...)."""
        self.rec.set_time("sim_time", duration=t)
        self.rec.log("events", rr.TextLog(text, level=level))

    # -- sending ------------------------------------------------------------------------------------------
    def _send_scene(self) -> None:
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
            strips = rr.LineStrips3D.columns(strips=self._strips, colors=[[230, 90, 30]] * len(self._strips),
                                             radii=[0.003] * len(self._strips))
            self.rec.send_columns("world/hand_trace", indexes=[rr.TimeColumn("sim_time", duration=self._strips_t)],
                                  columns=strips.partition(lengths=[1] * len(self._strips)))
            self._strips_t, self._strips = [], []
        self.rec.flush()
        self._last_send = self._clock()

    def _series(self, r: dict[str, np.ndarray]):
        """(entity, (K, width) values) of a batch of rows: the layout in the module docstring."""
        e_p = r["p_target"] - r["p"]
        out = [("joints/q", r["q"]), ("joints/qd", r["qd"]), ("joints/tau_cmd", r["tau_cmd"]), ("joints/tau", r["tau"]),
               ("hand/position", r["p"]), ("hand/target", r["p_target"]), ("errors/position/vector", e_p),
               ("errors/position/norm", np.linalg.norm(e_p, axis=1)[:, None])]
        if self.orientation:
            e_o = orientation_errors(r["quat_target"], r["quat"])  # eq. (72)
            out += [("errors/orientation/vector", e_o), ("errors/orientation/norm", np.linalg.norm(e_o, axis=1)[:, None])]
        out += [("nullspace/posture_error", r["q"] - self._q_rest), ("nullspace/elbow", r["elbow"]),
                ("perturbation/force", r["force"]), ("perturbation/point", r["point"]),
                ("flags/saturated", (np.abs(r["tau_cmd"]) > self._tau_max).astype(float))]
        return out

    def close(self, summary: dict | None = None) -> None:
        """Send what is buffered, store the summary, write the footer. Safe to call twice."""
        if self.closed:
            return
        self.closed = True
        self._send_scene()
        if summary is not None:
            clean = {k: v for k, v in summary.items() if isinstance(v, (str, int, float, bool))}
            self.rec.send_property("summary", rr.AnyValues(**clean))
        self.rec.flush()
        self.rec.disconnect()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
