"""The live lab: the simulation thread that owns the run, in real time, fed only through its mailbox.

Every GUI action is a mailbox command; `tick()` drains the mailbox once, applies the commands, then advances the
physics. Controller, gain-setting and task changes are bumpless (the run goes on); a change of preset, model or
knob rebuilds the plant, and a reset or a divergence starts over at the default posture. Observers (the scene
sync, the plots) read `snapshot()`, a copy made under a lock.

Recording: one session folder per lab (`<recordings>/<UTC start>/`), one segment file `NNN_<task>_c<k>.rrd` from
each change of controller, task, gain setting, preset, model or knob, or reset, to the next; the physics goes on
through a bumpless change and the new segment starts from the current state. Gain edits, drags and pushes are
events inside a segment. `index.json` lists the segments (times, settings, RMS errors), rewritten at each change;
the session's files are held under a disk budget, beyond which recording stops (nothing written is deleted).
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..control.catalog import CONTROLLERS, controller_info
from ..control.gains import paper_gains
from ..control.tasks import FIGURE8, get_task
from ..model.robot import Robot
from ..model.spatial import orientation_error
from ..plant.presets import get_preset
from ..plant.simulation import PHYSICS_RATE
from ..record.writer import MAX_RECORDING_GB
from ..run.experiment import package_versions
from ..run.runner import Runner, StepLog
from ..studies.push import PUSH
from .mailbox import Mailbox

RING = 8192  # rows of the run's log kept for the recorder (7.6 s at 1080 Hz; sent every 0.15 s)
MAX_CATCH_UP = 0.1  # [s] of sim time run in one tick at most; beyond it the lab falls behind and says so
HISTORY = 10.0  # [s] of the live plots
PLOT_RATE = 30.0  # [Hz] samples of the live plots
TAU_JUMP_LIMIT = 0.5  # [N m] the most a switch may change the commanded torque from one step to the next
REBUILD_INTERVAL = 0.5  # [s] of wall time between two rebuilds (reset, plant change, recording on or off) at most;
                        # a burst is coalesced into its last command, applied when the interval has passed
REBUILDS = ("reset", "preset", "params", "knob", "record")
MIN_FREE_BYTES = 1e6  # recording stops while this much is still free on its disk: room for the last send and the
#                      footer, so that the file closes whole (a write cut off by a full disk leaves a torn frame)
NOTICE_LIFETIME = 12.0  # [s] of wall time a notice stays on the page
SCORE_ROWS = 108  # log rows between two updates of the leaderboard (0.1 s)
DIVERGE_AGAIN = 2.0  # [s] of sim time: a run that diverges this soon after a divergence reset restores the defaults
MAX_DRAG_REACH = 5.0  # [m] from the base: a drag point or pointer beyond it is refused


def task_cycle(task) -> tuple[float, float] | None:
    """(start, length) [s] of task time of a task's cycles, over which the live leaderboard takes its RMS: from the
    start of the task's window, a figure 8's period (after its ramp), a star's sixteen movements, the step's
    window (one cycle); None for holding the pose."""
    if task.name == "hold":
        return None
    lo, hi = task.window
    return lo, task.param if task.pattern == FIGURE8 else hi - lo


def _coalesce_key(cmd: tuple):
    """Commands of one key within a tick: only the last counts (slider floods, pointer moves)."""
    kind = cmd[0]
    if kind in ("gain", "knob"):
        return (kind, cmd[1])
    if kind == "drag_update":
        return (kind, cmd[1])
    if kind in ("speed", "drag_stiffness", "pause"):
        return (kind,)
    return None


def drag_point_ok(v) -> bool:
    """A drag point or pointer: three finite numbers (no strings, no bools) within MAX_DRAG_REACH of the base."""
    try:
        a = np.asarray(v)
    except (TypeError, ValueError):
        return False
    return (a.shape == (3,) and a.dtype.kind in "iuf" and bool(np.all(np.isfinite(a)))
            and float(np.abs(a).max()) <= MAX_DRAG_REACH)


log = logging.getLogger("opspace_lab.server")


def _new_folder(parent: Path, name: str) -> Path:
    """parent/name, or parent/name_2, _3, ... if taken: made here, so that no two sessions share one."""
    parent.mkdir(parents=True, exist_ok=True)
    for k in range(1, 1000):
        path = parent / (name if k == 1 else f"{name}_{k}")
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
    raise OSError(f"no free session folder name for {name} in {parent}")


class CommandIntake:
    """A mailbox drained once per tick, and the thread that ticks in real time (`mailbox`, `clock`, `_pending`,
    `_last_rebuild`, `_stop`, `tick`, `recover` and `_reanchor` are the owner's: a LiveLab or a SideBySide)."""

    def start(self) -> None:
        """Run in real time in a thread of its own."""
        self._reanchor()
        self._thread = threading.Thread(target=self._run, name="opspace-lab-sim", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            t0 = self.clock()
            try:
                self.tick()
            except Exception as err:  # never let the simulation thread die: report, start over
                self.recover(err)
            time.sleep(max(0.0, 0.002 - (self.clock() - t0)))

    def _due_commands(self) -> list[tuple]:
        """The mailbox's commands for this tick: floods coalesced to their last value (_coalesce_key), and
        rebuilds (REBUILDS) at most one per REBUILD_INTERVAL, a burst kept as its last command per kind until
        the interval has passed."""
        cmds = self.mailbox.drain()
        last = {}
        for i, cmd in enumerate(cmds):
            key = _coalesce_key(cmd)
            if key is not None:
                last[key] = i
        due = []
        for i, cmd in enumerate(cmds):
            key = _coalesce_key(cmd)
            if key is not None and last[key] != i:
                continue
            if cmd[0] in REBUILDS:
                rebuild_key = cmd[:2] if cmd[0] == "knob" else cmd[0]
                self._pending.pop(rebuild_key, None)  # keeps the pending commands in their order of arrival
                self._pending[rebuild_key] = cmd
                continue
            due.append(cmd)
        if self._pending and self.clock() - self._last_rebuild >= REBUILD_INTERVAL:
            pending, self._pending = list(self._pending.values()), {}
            if any(c[0] == "record" for c in pending):  # a toggle is not a rebuild of the plant: it goes first
                pending.sort(key=lambda c: c[0] != "record")
            due.extend(pending)
            self._last_rebuild = self.clock()
        return due


class Session:
    """One server's recordings: its folder (`<recordings>/<UTC start>/`, made at the first segment), the segments
    of every arm in the order they began (the index's entries), index.json, and the disk budget they share."""

    def __init__(self, recordings: Path | None, max_recording_gb: float = MAX_RECORDING_GB):
        self.recordings = recordings
        self.name = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        self.dir: Path | None = None
        self.segments: list[dict] = []
        self.max_bytes = float(max_recording_gb) * 1e9
        self.written = 0  # bytes of the closed segments
        self.over_budget = False
        self.open_files: dict[int, Path] = {}  # id(recording arm) -> its open segment's file

    def folder(self) -> Path:
        """The session's own folder, made now if need be: never one that another server started."""
        if self.dir is None:
            self.dir = _new_folder(self.recordings, self.name)
            self.name = self.dir.name
        return self.dir

    def open_bytes(self) -> int:
        total = 0
        for path in self.open_files.values():
            try:
                total += path.stat().st_size
            except OSError:
                pass
        return total

    def write_index(self) -> None:
        """index.json, replaced atomically (a reader never sees half a file)."""
        if self.dir is None:
            return
        doc = {"session": self.name, "segments": self.segments, "budget_gb": self.max_bytes / 1e9,
               "bytes": self.written + self.open_bytes()}
        tmp = self.dir / "index.json.tmp"
        try:
            tmp.write_text(json.dumps(doc, indent=1))
            os.replace(tmp, self.dir / "index.json")
        except OSError as err:  # a full disk: the segments' own settings still say what they hold
            log.error("session index not written: %s", err)


@dataclass
class LabSettings:
    """What the GUI controls. Gain overrides apply on top of the paper's gains at `setting`."""

    controller: int = 5
    task: str = "figure8_slow"
    preset: str = "ideal"
    params: str | None = None  # None: the preset's model
    setting: str = "high"
    gain_overrides: dict = field(default_factory=dict)
    knobs: dict = field(default_factory=dict)
    speed: float = 1.0  # real-time factor asked for (slow motion below 1)
    drag_stiffness: float = 300.0  # [N/m]
    drag_max_force: float = 40.0  # [N]


@dataclass
class Snapshot:
    t: float
    xpos: np.ndarray
    xquat: np.ndarray
    hand: np.ndarray
    hand_quat: np.ndarray
    target: np.ndarray
    target_quat: np.ndarray
    elbow: np.ndarray
    force: np.ndarray
    point: np.ndarray
    trace: np.ndarray  # (K, 3) recent hand positions
    path: np.ndarray  # (M, 3) the task's desired path
    history: np.ndarray  # (H, 4): t, |e_p| [m], |e_o|, elbow displacement [m]
    status: dict


class LiveLab(CommandIntake):
    """Owns the live run. Thread-safe entry points: `mailbox.post(...)`, `snapshot()`, `start()`, `stop()`."""

    def __init__(self, robot: Robot, recordings: str | Path | None = "recordings", clock=time.monotonic,
                 settings: LabSettings | None = None, max_recording_gb: float = MAX_RECORDING_GB,
                 session: Session | None = None, arm: int | None = None):
        """session: the recordings' session, shared by the arms of a side-by-side lab (None: its own); arm: this
        lab's index among them (None: a lab on its own)."""
        self.robot = robot
        self.mailbox = Mailbox()
        self.settings = settings or LabSettings()
        self.recordings = Path(recordings) if recordings else None
        self.record = recordings is not None
        self.rec = session or Session(self.recordings, max_recording_gb)
        self.arm = arm
        self._segment: dict | None = None  # this lab's open segment in the session's index
        self.last_cycle_rms: float | None = None  # [m] RMS position error over the last whole task cycle
        self.publish_period = 0.0  # [s] of wall time between two snapshots at least (0: at every tick)
        self._published = -1e9
        self.clock = clock
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.paused = False
        self.messages: deque = deque(maxlen=5)  # notices for the GUI
        self._notice_at = -1e9  # clock time of the latest
        self.events: list[tuple[float, str]] = []  # what the current run's recording was told (tests read it)
        self.recorder = None
        self.recording_path: Path | None = None
        self.drag_owner: int | None = None
        self._snapshot: Snapshot | None = None
        self._rtf = 1.0
        self.runs = 0
        self._last_rebuild = -1e9
        self._pending: dict = {}  # rebuild kind -> its latest command, waiting for REBUILD_INTERVAL
        self._new_run("start")
        self._publish()

    @property
    def session(self) -> str:
        return self.rec.name

    @property
    def session_dir(self) -> Path | None:
        return self.rec.dir

    @property
    def segments(self) -> list[dict]:
        return self.rec.segments

    # -- runs -------------------------------------------------------------------------------------------------
    def _gains(self, controller: int):
        """The paper's gains at the current setting, with the GUI's overrides (Kqd_scale scales the paper's Kqd)."""
        g = paper_gains(controller, self.settings.setting, self.robot)
        over = dict(self.settings.gain_overrides)
        if "Kqd_scale" in over:
            over["Kqd"] = g.Kqd * over.pop("Kqd_scale")
        return g.replace(**over) if over else g

    def _new_run(self, reason: str, at: tuple[float, float] | None = None) -> None:
        """Build the plant and controller from the settings, at the default posture; a new recording. at: (sim
        time, task start) to begin at instead of 0 (an arm of a side-by-side lab restarting on the shared clock)."""
        s = self.settings
        preset = get_preset(s.preset).with_knobs(**s.knobs)
        self._close_recorder(f"end: {reason}")  # the previous run, with its own log
        self.runner = Runner(self.robot, preset, s.controller, self._gains(s.controller), get_task(s.task), s.params)
        if at is not None:
            q0 = self.robot.q_default
            self.runner.start_at(q0, np.zeros_like(q0), *at)
        n = self.robot.n
        self.log = StepLog(RING, n)
        self.wall = np.zeros(RING)
        self.k_sent = 0
        self.saturated = 0
        self.elbow0 = self.runner.sim.elbow_position()  # the elbow at the start of the present task cycle
        self._elbow_cycle = None
        self.trace: deque = deque(maxlen=int(4 * 60))
        self.history: deque = deque(maxlen=int(HISTORY * PLOT_RATE))
        self._next_sample = 0.0
        self.path = self._task_path()
        self._anchor_wall = self.clock()
        self._anchor_sim = self.runner.t
        self.drag_owner = None
        self._cycle = (self.runner.task, -1, 0.0, 0, self.runner.k)  # task, cycle, sum |e_p|^2, rows, next k
        self.last_cycle_rms = None
        self.runs += 1
        self._after_divergence = reason == "reset after divergence"
        self.events = []
        self._rtf_mark = (self.clock(), 0.0)
        self._last_rebuild = self.clock()
        if self.record:
            self._open_recorder(reason)
        self._event(f"{reason}: {get_task(s.task).label} under controller {s.controller} "
                    f"({CONTROLLERS[s.controller].label}), preset {s.preset}")

    def _task_path(self) -> np.ndarray:
        r = self.runner
        T = r.task.duration if r.task.loop or r.task.name == "step" else max(r.task.duration, 8.0)
        return r.center + np.array([r.task.offset(t)[0] for t in np.arange(0.0, T, 0.02)])

    def _open_recorder(self, reason: str = "start") -> None:
        """A new segment file from the current state (sim time, posture, task phase)."""
        from ..model.geometry import visual_geoms
        from ..record.writer import RunRecorder

        s, r = self.settings, self.runner
        if self.rec.over_budget:
            self.record = False
            return self._notify(self._budget_text())
        number = len(self.segments) + 1
        try:
            folder = self.rec.folder()
        except OSError as err:
            return self._recording_failed(err)
        arm = "" if self.arm is None else f"a{self.arm + 1}_"
        path = folder / f"{number:03d}_{arm}{s.task}_c{s.controller}.rrd"
        segment = f"{self.session}/{number:03d}"
        settings = {"task": s.task, "task_label": r.task.label, "controller": s.controller,
                    "controller_name": CONTROLLERS[s.controller].name,
                    "controller_label": CONTROLLERS[s.controller].label, "preset": s.preset, "seed": 0,
                    "params": r.model.params_name, "window": [r.t, 1e9], "setting": s.setting,
                    "gain_overrides": dict(s.gain_overrides), "control_rate": PHYSICS_RATE / r.decim,
                    "physics_rate": PHYSICS_RATE, "live": True, "segment": segment, "started_by": reason,
                    "t_origin": r.t, "task_start": r.task_start, "task_center": r.center.tolist(),
                    "task_quat0": r.quat0.tolist(), "gains": r.gains.as_dict(), "knobs": dict(s.knobs),
                    "versions": package_versions()}
        if self.arm is not None:
            settings["arm"] = self.arm + 1
        try:
            self.recorder = RunRecorder(path, settings, joint_names=self.robot.joint_names, q_rest=self.robot.q_rest,
                                        tau_max=self.robot.torque_limits, bodies=r.sim.body_names,
                                        geoms=visual_geoms(r.sim.model), target_path=self.path,
                                        orientation=r.task.orientation, control_rate=PHYSICS_RATE / r.decim,
                                        clock=self.clock)
        except Exception as err:
            self.recorder = None
            return self._recording_failed(err)
        self.recording_path = path
        self.rec.open_files[id(self)] = path
        self.k_sent = r.k
        self._segment = {"file": path.name, "number": number, "task": s.task, "controller": s.controller,
                              "controller_name": CONTROLLERS[s.controller].name, "preset": s.preset,
                              "params": r.model.params_name, "setting": s.setting,
                              "gain_overrides": dict(s.gain_overrides), "knobs": dict(s.knobs),
                              "started_by": reason, "t_start": r.t, "t_end": None,
                              "wall_start": datetime.now(timezone.utc).isoformat(), "wall_end": None,
                              "rms_position_m": None, "rms_orientation": None, "events": 0, "bytes": 0,
                              "open": True}
        if self.arm is not None:
            self._segment["arm"] = self.arm + 1
        self.segments.append(self._segment)
        self.rec.write_index()

    def _budget_text(self) -> str:
        return (f"Recording stopped: this session's recordings reached their budget of "
                f"{self.rec.max_bytes / 1e9:g} GB (serve --max-recording-gb); nothing written was deleted.")

    def _roll_segment(self, reason: str) -> None:
        """End the current segment and start the next from the current state (a bumpless change)."""
        if self.recorder is not None:
            self._close_recorder(f"end: {reason}")
            if self.record:
                self._open_recorder(reason)

    def _recording_failed(self, err: Exception) -> None:
        """A recorder that raised (disk full, folder gone): recording stops with a notice, the run goes on;
        what was written stays as it is."""
        log.error("recording stopped: %s\n%s", err, traceback.format_exc())
        self._notify(f"Recording stopped ({type(err).__name__}: {err}); the simulation goes on. "
                     "Switch recording on again to retry.")
        rec, self.recorder, self.record = self.recorder, None, False
        self.recording_path = None
        self.rec.open_files.pop(id(self), None)
        if rec is not None:
            try:
                rec.close()
            except Exception:
                pass
            self._segment_closed(rec, "recording failed")

    def _segment_closed(self, rec, text: str) -> None:
        self.rec.open_files.pop(id(self), None)
        seg, self._segment = self._segment, None
        if seg is not None and seg["open"]:
            summary = rec.summary()
            try:
                size = rec.path.stat().st_size
            except OSError:
                size = 0
            self.rec.written += size
            seg.update(open=False, t_end=summary["t_end"], wall_end=datetime.now(timezone.utc).isoformat(),
                       rms_position_m=summary["rms_position_m"], rms_orientation=summary["rms_orientation"],
                       rows=summary["rows"], bytes=size, ended_by=text, events=seg["events"])
            self.rec.write_index()

    def _close_recorder(self, text: str) -> None:
        if self.recorder is not None:
            rec = self.recorder
            try:
                self._send_rows(self.runner.k)
                if self.recorder is None:  # sending failed
                    return
                rec.event(self.runner.t, text)
                if self._segment is not None:
                    self._segment["events"] += 1  # the end event: the index counts what the file holds
                rec.close()
            except Exception as err:
                return self._recording_failed(err)
            self.recorder = None
            self._segment_closed(rec, text)

    def _event(self, text: str, level: str = "INFO") -> None:
        self.events.append((self.runner.t, text))
        if self.recorder is not None and self._segment is not None:
            self._segment["events"] += 1
        if self.recorder is not None:
            try:
                self.recorder.event(self.runner.t, text, level)
            except Exception as err:
                self._recording_failed(err)

    def _notify(self, text: str) -> None:
        self.messages.append(text)
        self._notice_at = self.clock()

    def notice(self) -> str | None:
        """The latest notice while it is fresh (NOTICE_LIFETIME), else None: the page shows one at a time."""
        return self.messages[-1] if self.messages and self.clock() - self._notice_at < NOTICE_LIFETIME else None

    def _send_rows(self, k1: int) -> None:
        if self.recorder is None or k1 <= self.k_sent:
            return
        rows = np.arange(self.k_sent, k1)
        rows = rows[rows % self.runner.decim == 0]
        if len(rows):
            idx = rows % RING
            try:
                self.recorder.send(rows * self.runner.sim.dt, self.wall[idx], {n: v[idx] for n, v in self.log.items()})
            except Exception as err:
                self._recording_failed(err)
        self.k_sent = k1
        if self.recorder is None:
            return
        if self.rec.written + self.rec.open_bytes() >= self.rec.max_bytes:
            self.rec.over_budget = True
            self._stop_recording("end: the session's recording budget is reached", self._budget_text())
        elif self._free_bytes() < MIN_FREE_BYTES:  # stop while the file can still be closed whole
            self._stop_recording("end: the disk is almost full",
                                 f"Recording stopped: less than {MIN_FREE_BYTES / 1e6:g} MB free on the disk of "
                                 f"{self.session_dir}; what was recorded is kept and readable. Free some space and "
                                 "switch recording on again.")

    def _stop_recording(self, text: str, notice: str) -> None:
        self._close_recorder(text)
        self.record, self.recording_path = False, None
        log.warning(notice)
        self._notify(notice)

    def _free_bytes(self) -> float:
        try:
            return shutil.disk_usage(self.rec.dir).free
        except OSError:
            return float("inf")  # cannot tell: the recorder's own errors will say

    # -- commands ---------------------------------------------------------------------------------------------
    def _apply(self, cmd: tuple) -> None:
        kind, *args = cmd
        s, r = self.settings, self.runner
        if kind == "controller":  # a switch starts from the paper's gains of the new controller
            number = controller_info(args[0]).number
            s.controller, s.gain_overrides = number, {}
            r.set_controller(number, self._gains(number))
            self._restart_score()
            self._roll_segment(f"controller -> {number}")
            self._event(f"controller -> {number} ({CONTROLLERS[number].label})")
        elif kind == "task":
            task = get_task(args[0])
            s.task, s.gain_overrides = task.name, {}
            s.setting = task.setting if task.name != "hold" else s.setting
            r.set_controller(s.controller, self._gains(s.controller))
            r.set_task(task)
            self._restart_score()
            self.trace.clear()  # the previous task's trace goes with it
            self._elbow_cycle = None
            self.path = self._task_path()
            self._roll_segment(f"task -> {task.name}")
            self._event(f"task -> {task.name}")
        elif kind == "setting":
            if args[0] not in ("high", "low"):
                raise ValueError(f"unknown gain setting {args[0]!r}; allowed: high, low")
            s.setting, s.gain_overrides = args[0], {}
            r.set_controller(s.controller, self._gains(s.controller))
            self._restart_score()
            self._roll_segment(f"gain setting -> {args[0]}")
            self._event(f"gain setting -> {args[0]}")
        elif kind == "gain":
            name, value = args
            trial = dict(s.gain_overrides, **{name: value})
            old, s.gain_overrides = s.gain_overrides, trial
            try:
                gains = self._gains(s.controller)  # validates (Gains raises on NaN or negative values)
            except ValueError:
                s.gain_overrides = old
                raise
            r.set_controller(s.controller, gains)
            self._event(f"gain {name} -> {value}")
        elif kind in ("preset", "params", "knob"):
            if kind == "preset":
                s.preset = args[0]
            elif kind == "params":
                s.params = None if args[0] in (None, "preset's") else args[0]
            else:
                s.knobs[args[0]] = args[1]
            self._new_run(f"{kind} -> {' '.join(map(str, args))}")
        elif kind == "speed":
            s.speed = float(args[0])
            self._reanchor()
        elif kind == "pause":
            self.paused = bool(args[0])
            self._reanchor()
            self._event("paused" if self.paused else "resumed")
        elif kind == "reset":
            self._new_run("reset")
        elif kind == "record":
            on = bool(args[0])
            if on and not self.record:
                self.record = True
                self._open_recorder("recording on")
                self._event("recording on")
            elif not on and self.record:
                self._close_recorder("recording off")
                self.record = False
                self.recording_path = None
        elif kind == "push":
            r.push = replace(PUSH, start=r.t)
            self._event(f"push start: {PUSH.force} N at {PUSH.body} for {PUSH.duration} s")
        elif kind == "drag_start":
            client, body, grab_world, pointer = args
            sim = r.sim
            if body not in sim.body_names:
                raise ValueError(f"drag on {body!r}: not one of the arm's links ({', '.join(sim.body_names)})")
            if not (drag_point_ok(grab_world) and drag_point_ok(pointer)):
                raise ValueError(f"drag positions must be finite and within {MAX_DRAG_REACH:g} m of the base")
            b = sim.model.body(body).id
            R = sim.data.xmat[b].reshape(3, 3)
            local = R.T @ (np.asarray(grab_world) - sim.data.xpos[b])
            c = 2.0 * np.sqrt(s.drag_stiffness * 1.0)  # damping of a critically damped 1 kg point [N s/m]
            sim.set_spring(body, local, pointer, s.drag_stiffness, c, s.drag_max_force)
            self.drag_owner = client
            self._event(f"drag start: {body} at ({local[0]:.3f}, {local[1]:.3f}, {local[2]:.3f}) m in its frame, "
                        f"by client {client}")
        elif kind == "drag_update":
            client, pointer = args
            if client == self.drag_owner:
                if not drag_point_ok(pointer):
                    raise ValueError(f"drag pointer must be finite and within {MAX_DRAG_REACH:g} m of the base")
                r.sim.move_spring(pointer)
        elif kind in ("drag_end", "client_gone"):
            client = args[0]
            if client == self.drag_owner:
                r.sim.clear_push()
                self.drag_owner = None
                self._event(f"drag end ({'released' if kind == 'drag_end' else 'client disconnected'})")
        elif kind == "drag_stiffness":
            s.drag_stiffness = float(args[0])
        else:
            raise ValueError(f"unknown lab command {kind!r}")

    def _reanchor(self) -> None:
        self._anchor_wall, self._anchor_sim = self.clock(), self.runner.t

    # -- the loop ---------------------------------------------------------------------------------------------
    def tick(self, steps: int | None = None) -> int:
        """Drain the mailbox, then advance: `steps` physics steps, or as many as real time asks for."""
        self.apply_commands(self._due_commands())
        steps = self.steps_due() if steps is None else steps
        for _ in range(steps):
            if self.step_once():
                return steps
        self.finish_tick()
        return steps

    def apply_commands(self, cmds) -> None:
        for cmd in cmds:
            try:
                self._apply(cmd)
            except ValueError as err:  # a command the GUI let through but the lab cannot apply
                self._notify(f"refused: {err}")

    def steps_due(self) -> int:
        """The physics steps real time asks for now (at the speed asked for); at most MAX_CATCH_UP of sim time,
        beyond which the lab lets the rest go (and the real-time factor says so)."""
        if self.paused:
            return 0
        r = self.runner
        due = self._anchor_sim + (self.clock() - self._anchor_wall) * self.settings.speed - r.t
        steps = int(due / r.sim.dt)
        if steps * r.sim.dt > MAX_CATCH_UP:
            steps = int(MAX_CATCH_UP / r.sim.dt)
            self._reanchor()
        return steps

    def step_once(self) -> bool:
        """One physics step; True if the run diverged (reported, and started over)."""
        r = self.runner
        row = r.k % RING
        self.wall[row] = time.time()
        bad, message = r.step(self.log, row)
        if bad:
            self._event(f"diverged: {message}", "ERROR")
            if self.arm is not None:  # one arm of several: it starts over on the shared clock, the others go on
                self.settings.gain_overrides = {}
                self._notify(f"Arm {self.arm + 1} (controller {self.settings.controller}) diverged ({message}); it "
                             "starts over at the default posture with the paper's gains.")
                self._new_run("reset after divergence", at=((r.k + 1) * r.sim.dt, r.task_start))
            elif self._after_divergence and r.t < DIVERGE_AGAIN:  # the gains were not it: the plant or model is
                self._restore_defaults()
                self._notify(f"The arm diverged again right after a reset ({message}); the lab's defaults were "
                             "restored (preset, model, knobs, controller and task).")
                self._new_run("reset after divergence")
            else:
                restored = " and the paper's gains restored" if self.settings.gain_overrides else ""
                self.settings.gain_overrides = {}
                self._notify(f"The arm diverged ({message}); reset to the default posture{restored}.")
                self._new_run("reset after divergence")
            return True
        self.saturated += r.saturated_now
        if r.t >= self._next_sample:
            self._sample(row)
        return False

    def finish_tick(self) -> None:
        """After a tick's steps: the leaderboard, the recorder's scene and rows, the published snapshot."""
        r = self.runner
        if r.k - self._cycle[4] >= SCORE_ROWS:
            self._score()
        if self.recorder is not None and self.recorder.due():
            self._record_scene()
            if self.recorder is not None:
                self._send_rows(r.k)
        if self.clock() - self._published >= self.publish_period:
            self._publish()

    def _restart_score(self) -> None:
        """The leaderboard starts over (a new task, controller or gain setting): the next whole cycle counts."""
        self.last_cycle_rms = None
        self._cycle = (None, -1, 0.0, 0, self.runner.k)

    def _score(self) -> None:
        """The live leaderboard (Table 1, live): the RMS of |p_d - p| over each whole task cycle (task_cycle),
        from the log rows since the last call; `last_cycle_rms` is that of the last cycle completed."""
        r = self.runner
        task, index, total, count, k0 = self._cycle
        k1 = r.k
        cycle = task_cycle(r.task)
        if task is not r.task or cycle is None or k1 <= k0:
            self._cycle = (r.task, -1, 0.0, 0, k1)
            return
        start, length = cycle
        ks = np.arange(max(k0, k1 - RING), k1)
        rows = ks % RING
        e2 = np.sum((self.log["p_target"][rows] - self.log["p"][rows]) ** 2, axis=1)
        c = np.floor((ks * r.sim.dt - r.task_start - start) / length + 1e-9).astype(int)
        whole = int(round(length / r.sim.dt))
        for i in np.unique(c):
            if i != index:
                if index >= 0 and count >= whole - 1:  # the cycle just ended, seen from its start
                    self.last_cycle_rms = float(np.sqrt(total / count))
                index, total, count = i, 0.0, 0
            if i >= 0:
                total += float(e2[c == i].sum())
                count += int((c == i).sum())
        self._cycle = (task, index, total, count, k1)

    def _sample(self, row: int) -> None:
        """Plot and trace samples at PLOT_RATE, and the recorder's 3D scene."""
        r, L = self.runner, self.log
        self._next_sample = r.t + 1.0 / PLOT_RATE
        cycle = task_cycle(r.task)
        index = -1 if cycle is None else int((r.t - r.task_start - cycle[0]) // cycle[1])
        if index != self._elbow_cycle:  # a new task cycle: the elbow's displacement is measured from here
            self._elbow_cycle, self.elbow0 = index, L["elbow"][row].copy()
        p = L["p"][row]
        e_o = orientation_error(L["quat_target"][row], L["quat"][row]) if r.task.orientation else np.zeros(3)
        self.history.append((r.t, np.linalg.norm(L["p_target"][row] - p), np.linalg.norm(e_o),
                             np.linalg.norm(L["elbow"][row] - self.elbow0)))
        self.trace.append(p.copy())
        if self.recorder is not None:
            self._record_scene()

    def _record_scene(self) -> None:
        """The recorder's 3D scene, when its pose rate says a sample is due."""
        sim = self.runner.sim
        if self.recorder.pose_due(self.runner.t):
            xpos, xquat = sim.body_poses()
            force, point = sim.push_state()
            try:
                self.recorder.log_pose(self.runner.t, xpos, xquat, sim.hand_position(), sim.elbow_position(),
                                       (point, force) if force.any() else None)
            except Exception as err:
                self._recording_failed(err)

    def _publish(self) -> None:
        self._published = self.clock()
        r = self.runner
        sim = r.sim
        xpos, xquat = sim.body_poses()
        force, point = sim.push_state()
        target = r.target(r.t)
        now = self.clock()
        if now - self._rtf_mark[0] > 1.0:
            dt_wall = now - self._rtf_mark[0]
            self._rtf = max(0.0, (r.t - self._rtf_mark[1]) / dt_wall / max(self.settings.speed, 1e-9)) \
                if not self.paused else 1.0
            self._rtf_mark = (now, r.t)
        status = {"t": r.t, "rtf": self._rtf, "saturated": self.saturated, "paused": self.paused,
                  "controller": self.settings.controller, "task": self.settings.task, "preset": self.settings.preset,
                  "recording": str(self.recording_path) if self.record and self.recording_path else None,
                  "messages": list(self.messages), "notice": self.notice(), "runs": self.runs, "orientation": r.task.orientation,
                  "dragging": self.drag_owner is not None, "cycle_rms": self.last_cycle_rms}
        snap = Snapshot(r.t, xpos, xquat, sim.hand_position(), sim.hand_quat(), target.p,
                        target.quat if target.quat is not None else r.quat0, sim.elbow_position(), force, point,
                        np.array(self.trace) if self.trace else np.zeros((0, 3)), self.path,
                        np.array(self.history) if self.history else np.zeros((0, 4)), status)
        with self._lock:
            self._snapshot = snap

    def snapshot(self) -> Snapshot:
        """The latest published state (a copy: observers never touch the run)."""
        with self._lock:
            return self._snapshot

    def _restore_defaults(self) -> None:
        """The lab's default settings (controller 5, figure8_slow, ideal); the drag's stiffness is kept."""
        keep = self.settings
        self.settings = LabSettings(drag_stiffness=keep.drag_stiffness, drag_max_force=keep.drag_max_force)

    def recover(self, err: Exception) -> None:
        """After an exception in a tick: log it with its traceback, say so on the page, and start over at the
        lab's defaults (the paper's controller 5 on the slow figure 8, ideal preset). If even that fails, start
        over without recording."""
        log.error("simulation error, the lab resets to its defaults: %s\n%s", err, traceback.format_exc())
        self._notify(f"Simulation error ({type(err).__name__}: {err}); the lab was reset to its defaults.")
        self._restore_defaults()
        self.paused, self._pending = False, {}
        try:
            self._new_run("reset after an error")
        except Exception as err2:
            log.error("reset after an error failed (%s); starting over without recording", err2)
            self.recorder, self.record, self.recording_path = None, False, None
            self._new_run("reset after an error")

    def stop(self) -> None:
        """Stop the thread and finalise the recording."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._close_recorder("end: server stopped")


__all__ = ["LabSettings", "LiveLab", "Snapshot", "TAU_JUMP_LIMIT"]
