"""The readers on an hour of live session: `opspace-lab inspect` and `compare` on the file one long segment
writes, their time and peak memory, each in a process of its own (`readers`)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import TypedDict


class ReadersReport(TypedDict):
    """What `readers` measures: the file's size, the minutes of session it holds and the seconds it took to write;
    inspect's and compare's (wall seconds, peak RSS MB, exit code); the size of compare's merged file."""

    file_GB: float
    minutes: float
    write_s: float
    inspect: tuple[float, float, int]
    compare: tuple[float, float, int]
    merged_GB: float


def hour_file(path, minutes: float = 60.0, control_rate: float = 1080.0, controller: int = 5,
              arm: int | None = None, seed: int = 0) -> dict:
    """Write the recording one `minutes`-long live segment makes (an orientation task, the lab's series, rates
    and sends: SEND_PERIOD of rows at a time on a clock that runs at real time, the 3D scene included) from
    synthetic rows, as fast as the recorder takes them: what the reader benchmarks read. `controller` and `arm`
    (side by side, 1-8) are what its settings say. Returns its size."""
    import numpy as np

    from ..control.gains import paper_gains
    from ..control.tasks import get_task
    from ..model.robot import load_robot
    from ..plant.knobs import Knobs
    from ..plant.presets import get_preset
    from ..record.writer import POSE_RATE, SEND_PERIOD
    from ..run.recording import open_recorder, run_settings
    from ..run.runner import LOG_FIELDS, Runner

    robot = load_robot()
    task, knobs = get_task("figure8_orient_slow"), Knobs(control_rate=control_rate).set()
    runner = Runner(robot, get_preset("ideal").with_knobs(**knobs), controller,
                    paper_gains(controller, task.setting, robot), task)
    sim = runner.sim  # at the default posture
    n = robot.n
    settings = run_settings(runner, preset="ideal", seed=0, setting=task.setting, knobs=knobs, window=[0.0, 1e9],
                            extra={"live": True, "segment": f"synthetic/{arm or 1:03d}", "started_by": "start",
                                   "t_origin": 0.0, **({"arm": arm} if arm else {})})
    now = [0.0]
    rec = open_recorder(path, runner, settings, robot=robot, target_path=None, clock=lambda: now[0])
    rng = np.random.default_rng(seed)
    block = int(round(SEND_PERIOD * control_rate))  # the rows of one send, as the live lab sends them
    widths = {name: n if w == "n" else w for name, w in LOG_FIELDS}
    xpos, xquat = sim.body_poses()
    t_end = 60.0 * minutes
    for b in range(int(round(t_end * control_rate / block))):
        t = (b * block + np.arange(block)) / control_rate
        rows = {name: rng.normal(0.0, 0.01, (block, w)) for name, w in widths.items()}
        rows["p_target"] = np.c_[0.4 + 0.1 * np.sin(t), np.full(block, 0.36), 0.1 * np.sin(2 * t)]
        rows["p"] = rows["p_target"] + rng.normal(0, 1e-3, (block, 3))
        rows["quat"] = rows["quat_target"] = np.tile([1.0, 0, 0, 0], (block, 1))
        rows["quat"][:, 1] = 1e-3 * np.sin(t)
        rows["link"] = np.full((block, 1), -1.0)
        for tp in np.arange(t[0], t[-1], 1.0 / POSE_RATE):
            rec.log_pose(float(tp), xpos, xquat, rows["p"][0], rows["elbow"][0])
        now[0] = float(t[-1])  # the recorder's clock: sim time, at real time
        rec.send(t, 1.7e9 + t, rows)
    rec.close()
    return {"path": str(path), "bytes": Path(path).stat().st_size, "minutes": minutes}


def _child_peak(cmd: list[str]) -> tuple[float, float, int]:
    """(wall seconds, peak RSS MB, exit code) of a command run to its end."""
    import os
    import subprocess

    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    _, status, usage = os.wait4(proc.pid, 0)
    return time.monotonic() - t0, usage.ru_maxrss / 1024.0, os.waitstatus_to_exitcode(status)


def readers(minutes: float = 60.0) -> ReadersReport:
    """`opspace-lab inspect` and `compare` on the file `minutes` of live session write (one segment)."""
    import subprocess
    import sys

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "hour.rrd"
        t0 = time.monotonic()  # written in a child: this process stays small, and a child's peak RSS is its own
        subprocess.run([sys.executable, "-c", f"from opspace_lab.perf.reading import hour_file; "
                        f"hour_file({str(path)!r}, {minutes!r})"], check=True)
        write_s = time.monotonic() - t0
        exe = [sys.executable, "-m", "opspace_lab.cli"]
        file_GB = path.stat().st_size / 1e9
        inspect = _child_peak(exe + ["inspect", str(path)])
        compare = _child_peak(exe + ["compare", str(path), "-o", str(Path(tmp) / "merged.rrd")])
        merged_GB = (Path(tmp) / "merged.rrd").stat().st_size / 1e9
    return {"file_GB": file_GB, "minutes": minutes, "write_s": write_s, "inspect": inspect, "compare": compare,
            "merged_GB": merged_GB}
