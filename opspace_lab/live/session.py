"""A live lab's recordings: one session folder per server, one segment file per arm and stretch of one setting.

    Session       the folder (`<recordings>/<UTC start>/`, made at the first segment), the segments of every arm in
                  the order they began (index.json's entries, rewritten atomically at each change), and the disk
                  budget they share
    ArmRecording  one arm's open segment `NNN_a<arm>_<task>_c<k>.rrd` (`NNN_<lesson>_s<step>_a<arm>_...` while a
                  lesson is taught): opened from the arm's current state (sim time, posture, task phase)
                  through run.recording, the batch runs' one recording path; events, poses and the ring log's
                  rows go in; closing writes its summary into the index. A recorder that
                  fails (disk full, folder gone) stops recording with a notice, the run goes on, what was written
                  stays; the budget and a nearly full disk stop it while the file can still be closed whole.
No threads here: the simulation thread calls every method.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import traceback
from datetime import UTC, datetime
from pathlib import Path

from ..control.external import file_part, short_name
from ..record.writer import MAX_RECORDING_GB
from ..run import recording

MIN_FREE_BYTES = 1e6  # recording stops while this much is still free on its disk: room for the last send and the
#                      footer, so that the file closes whole (a write cut off by a full disk leaves a torn frame)
log = logging.getLogger("opspace_lab.live")


def new_folder(parent: Path, name: str) -> Path:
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


class Session:
    def __init__(self, recordings: Path | None, max_recording_gb: float = MAX_RECORDING_GB):
        self.recordings = Path(recordings) if recordings else None
        self.name = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
        self.dir: Path | None = None
        self.segments: list[dict] = []
        self.max_bytes = float(max_recording_gb) * 1e9
        self.written = 0  # bytes of the closed segments
        self.over_budget = False
        self.open_files: dict[int, Path] = {}  # arm index -> its open segment's file
        self.step: dict[str, object] = {}  # a lesson's step taught: {"lesson", "step", "step_title"}, in each segment

    def folder(self) -> Path:
        """The session's own folder, made now if need be: never one that another server started."""
        if self.dir is None:
            if self.recordings is None:
                raise ValueError("this lab records nothing (recordings=None): it has no session folder")
            self.dir = new_folder(self.recordings, self.name)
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

    def full(self) -> bool:
        return self.written + self.open_bytes() >= self.max_bytes

    def free_bytes(self) -> float:
        if self.dir is None:
            return float("inf")  # no folder yet: nothing written
        try:
            return shutil.disk_usage(self.dir).free
        except OSError:
            return float("inf")  # cannot tell: the recorder's own errors will say

    def budget_text(self) -> str:
        return (f"Recording stopped: this session's recordings reached their budget of {self.max_bytes / 1e9:g} GB "
                "(serve --max-recording-gb); nothing written was deleted.")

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


class ArmRecording:
    """Arm `arm.index`'s segments in `session`. `on`: recording is asked for; `recorder`: the open segment's."""

    def __init__(self, session: Session, arm, on: bool):
        self.session, self.arm, self.on = session, arm, on and session.recordings is not None
        self.recorder = None
        self.path: Path | None = None
        self.segment: dict[str, object] | None = None
        self.k_sent = 0

    # -- segments ---------------------------------------------------------------------------------------------
    def open(self, reason: str) -> None:
        """A new segment file from the arm's current state."""
        arm, sess = self.arm, self.session
        s, r = arm.settings, arm.runner
        if sess.over_budget:
            self.on = False
            return arm.notify(sess.budget_text())
        number = len(sess.segments) + 1
        try:
            folder = sess.folder()
        except OSError as err:
            return self.failed(err)
        step = f"{sess.step['lesson']}_s{sess.step['step']}_" if sess.step else ""  # a lesson's step: its name
        path = folder / f"{number:03d}_{step}a{arm.index + 1}_{s.task}_{file_part(s.controller)}.rrd"  # c5, law-MyLaw
        settings = recording.run_settings(
            r, preset=s.preset, seed=0, setting=s.setting, knobs=dict(s.knobs), window=[r.t, 1e9],
            extra={"live": True, "segment": f"{sess.name}/{number:03d}", "started_by": reason, "t_origin": r.t,
                   "gain_overrides": dict(s.gain_overrides), "arm": arm.index + 1, "c1_anchored": s.c1_anchored,
                   **sess.step})
        try:
            self.recorder = recording.open_recorder(path, r, settings, robot=arm.robot, target_path=arm.path,
                                                    clock=arm.clock)
        except Exception as err:
            self.recorder = None
            return self.failed(err)
        self.path, self.k_sent = path, r.k
        sess.open_files[arm.index] = path
        self.segment = {"file": path.name, "number": number, "arm": arm.index + 1, "task": s.task,
                        "controller": s.controller, "controller_name": short_name(s.controller),
                        "preset": s.preset,
                        "params": r.model.params_name, "setting": s.setting,
                        "gain_overrides": dict(s.gain_overrides), "knobs": dict(s.knobs), "started_by": reason,
                        "t_start": r.t, "t_end": None, "wall_start": datetime.now(UTC).isoformat(),
                        "wall_end": None, "rms_position_m": None, "rms_orientation": None, "events": 0,
                        "bytes": 0, "open": True, **sess.step}
        sess.segments.append(self.segment)
        sess.write_index()

    def roll(self, reason: str) -> None:
        """End the open segment and start the next from the current state (a bumpless change)."""
        if self.recorder is not None:
            self.close(f"end: {reason}")
            if self.on:
                self.open(reason)

    def close(self, text: str, last_rows: bool = True) -> None:
        """End the open segment with an event; last_rows=False leaves the rows not yet sent out (a disk nearly
        full: the file closes whole rather than torn by a write that does not fit)."""
        rec = self.recorder
        if rec is None:
            return
        try:
            if last_rows:
                self._write(self.arm.runner.k)
            if self.recorder is None:  # sending failed
                return
            rec.event(self.arm.runner.t, text)
            if self.segment is not None:
                self.segment["events"] += 1  # the end event: the index counts what the file holds
            rec.close()
        except Exception as err:
            return self.failed(err)
        self.recorder = None
        self._closed(rec, text)

    def switch(self, on: bool, reason: str) -> None:
        """Recording on or off."""
        if on and not self.on and self.session.recordings is not None:
            self.on = True
            self.open(reason)
        elif not on and self.on:
            self.close("recording off")
            self.on, self.path = False, None

    def _closed(self, rec, text: str) -> None:
        sess = self.session
        sess.open_files.pop(self.arm.index, None)
        seg, self.segment = self.segment, None
        if seg is not None and seg["open"]:
            summary = rec.summary()
            try:
                size = rec.path.stat().st_size
            except OSError:
                size = 0
            sess.written += size
            seg.update(open=False, t_end=summary["t_end"], wall_end=datetime.now(UTC).isoformat(),
                       rms_position_m=summary["rms_position_m"], rms_orientation=summary["rms_orientation"],
                       rows=summary["rows"], bytes=size, ended_by=text, events=seg["events"])
            sess.write_index()

    # -- what goes in -----------------------------------------------------------------------------------------
    def event(self, t: float, text: str, level: str = "INFO") -> None:
        if self.recorder is None:
            return
        if self.segment is not None:
            self.segment["events"] += 1
        try:
            self.recorder.event(t, text, level)
        except Exception as err:
            self.failed(err)

    def pose(self) -> None:
        """The 3D scene, when the recorder's pose rate says a sample is due."""
        if self.recorder is None:
            return
        try:
            recording.log_pose(self.recorder, self.arm.runner.sim, self.arm.runner.t)
        except Exception as err:
            self.failed(err)

    def next_pose(self) -> float:
        """[s] sim time from which the recorder's next link poses are due; infinity while nothing records."""
        return self.recorder.next_pose if self.recorder is not None else float("inf")

    def due(self) -> bool:
        return self.recorder is not None and self.recorder.due()

    def send(self, k1: int) -> None:
        """The ring log's control-step rows up to step k1, between two checks of the budget and the disk: the one
        before stops the recording whole when another program filled the disk since the last send (a send of 1 s
        of rows can be larger than what is left), the one after when this send reached the budget."""
        if self.recorder is not None and k1 > self.k_sent and self._room():
            self._write(k1)
            if self.recorder is not None:
                self._room()

    def _write(self, k1: int) -> None:
        arm = self.arm
        if self.recorder is None or k1 <= self.k_sent:
            return
        try:
            recording.send_rows(self.recorder, arm.log, arm.wall, dt=arm.runner.sim.dt, decim=arm.runner.decim,
                                k_from=self.k_sent, k_to=k1, ring=len(arm.wall))
        except Exception as err:
            self.failed(err)
        self.k_sent = k1

    def _room(self) -> bool:
        """Whether the recording may go on: it stops, closed whole, at the session's budget or near a full disk."""
        sess = self.session
        if sess.full():
            sess.over_budget = True
            self._stop("end: the session's recording budget is reached", sess.budget_text())
        elif sess.free_bytes() < MIN_FREE_BYTES:  # stop while the file can still be closed whole
            self._stop("end: the disk is almost full",
                       f"Recording stopped: less than {MIN_FREE_BYTES / 1e6:g} MB free on the disk of {sess.dir}; "
                       "what was recorded is kept and readable. Free some space and switch recording on again.")
        return self.recorder is not None

    def _stop(self, text: str, notice: str) -> None:
        self.close(text, last_rows=False)
        self.on, self.path = False, None
        log.warning(notice)
        self.arm.notify(notice)

    def failed(self, err: Exception) -> None:
        """A recorder that raised: recording stops with a notice, the run goes on; what was written stays."""
        log.error("Recording stopped: %s\n%s", err, traceback.format_exc())
        self.arm.notify(f"Recording stopped ({type(err).__name__}: {err}); the simulation goes on. "
                        "Switch recording on again to retry.")
        rec, self.recorder, self.on, self.path = self.recorder, None, False, None
        self.session.open_files.pop(self.arm.index, None)
        if rec is not None:
            try:
                rec.close()
            except Exception:
                pass
            self._closed(rec, "recording failed")


__all__ = ["ArmRecording", "MIN_FREE_BYTES", "Session"]
