"""A run's recording, one path for batch runs (run_experiment) and the live lab's segments alike: the settings a
recording starts with, the recorder, the 3D poses and the control-step rows handed to it, and the one RMS error.

    run_settings   the settings dict (what ran: task, controller, preset, model, rates, gains, knobs, the task's
                   frame and phase, versions), the live lab's or a batch run's own fields merged last
    target_path    the task's desired hand path [m] for the 3D scene
    open_recorder  a RunRecorder for a Runner (the arm's joints, links and shapes; the task's orientation part)
    log_pose       the links' poses at the recorder's pose rate, with the push arrow while a force acts
    send_rows      control-step rows of the run's log (a batch log, or the live lab's ring) to the recorder
    rms            sqrt(mean |e_i|^2): Table 1 (e = p_d - p) and Table 2 (e = e_o of eq. (72)); RunningRms the
                   same over rows that come in batches (a recording's summary, a live task cycle)
"""

from __future__ import annotations

from dataclasses import asdict
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..control.external import describe
from ..plant.simulation import PHYSICS_RATE
from ..record.metrics import RunningRms, rms


def package_versions() -> dict:
    """Versions of the lab and of the libraries that shape its numbers (read once per process)."""
    return dict(_versions())


@lru_cache(maxsize=1)
def _versions() -> tuple:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("opspace-lab", "mujoco", "pin", "numpy", "rerun-sdk"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return tuple(out.items())


def run_settings(runner, *, preset: str, seed: int, setting: str | None, knobs: dict, window,
                 extra: dict | None = None) -> dict:
    """The settings a recording of `runner` starts with (JSON-able). preset: its name; setting: the paper's gain
    setting the live lab's gains start from ("high", "low"; None: no such key, as in a batch run, whose `gains`
    say what ran; a comparison's label names a setting given); knobs: the knobs set (Knobs.set());
    window: [lo, hi] sim time [s] of the RMS errors. `extra` is merged last (a batch run's duration, push, fork
    and replay; a live segment's live, segment, started_by, t_origin, arm, gain_overrides)."""
    settings = {
        "task": runner.task.name, "task_label": runner.task.label,
        **describe(runner.controller),  # controller, controller_name, controller_label (and a law's file: law)
        "preset": preset, "seed": seed,
        "params": runner.model.params_name, "control_rate": PHYSICS_RATE / runner.decim,
        "physics_rate": 1.0 / runner.sim.dt, "window": list(window), "gains": runner.gains.as_dict(),
        "plant": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(runner.preset).items()},
        "knobs": {k: (np.asarray(v).tolist() if isinstance(v, (np.ndarray, tuple, list)) else v)
                  for k, v in knobs.items()},
        "task_center": runner.center.tolist(), "task_quat0": runner.quat0.tolist(), "task_start": runner.task_start,
        "versions": package_versions(),
    }
    if setting is not None:
        settings["setting"] = setting
    settings.update(extra or {})
    return settings


def target_path(runner, T: float, dt: float = 0.01) -> np.ndarray:
    """(K, 3) [m] the task's desired hand path over task time [0, T) every dt [s], in the world frame."""
    offsets = [runner.task.offset(t)[0] for t in np.arange(0.0, T, dt)]
    return runner.center + np.reshape(np.array(offsets, dtype=float), (-1, 3))


def open_recorder(path: str | Path, runner, settings: dict, *, robot, target_path: np.ndarray | None,
                  clock=None):
    """A RunRecorder writing `path` for `runner`'s arm and task, starting with `settings` (run_settings); the
    recorder's wall clock is `clock` (default time.monotonic)."""
    from ..model.geometry import visual_geoms
    from ..record.writer import RunRecorder

    sim = runner.sim
    return RunRecorder(path, settings, joint_names=robot.joint_names, q_rest=robot.q_rest,
                       tau_max=robot.torque_limits, bodies=sim.body_names, geoms=visual_geoms(sim.model),
                       target_path=target_path, orientation=runner.task.orientation,
                       control_rate=PHYSICS_RATE / runner.decim, **({} if clock is None else {"clock": clock}))


def log_pose(recorder, sim, t: float) -> None:
    """The links' poses, hand and elbow at sim time t [s] when the recorder's pose rate says one is due, with the
    push arrow (its world point and force) while a force acts."""
    if recorder.pose_due(t):
        xpos, xquat = sim.body_poses()
        force, point = sim.push_state()
        recorder.log_pose(t, xpos, xquat, sim.hand_position(), sim.elbow_position(),
                          (point, force) if force.any() else None)


def send_rows(recorder, log, wall: np.ndarray, *, dt: float, decim: int, k_from: int, k_to: int, k0: int = 0,
              ring: int | None = None) -> int:
    """Hand the control-step rows of physics steps k_from <= k < k_to (those with k % decim == 0, at sim time
    k dt) to the recorder. The log's row of step k: k % ring in a ring log of `ring` rows (the live lab); k - k0
    when ring is None (a batch run's log, which starts at step k0). wall: each row's wall clock [s]. Returns k_to
    (the next step to send)."""
    first = k_from + (-k_from) % decim  # the first control step at or after k_from
    if first >= k_to:
        return k_to
    ks = np.arange(first, k_to, decim)
    r0 = first % ring if ring is not None else first - k0
    r1 = r0 + (len(ks) - 1) * decim
    # rows in one stretch of the log (all but a ring's wrap): views, of which the recorder copies what it keeps
    rows = slice(r0, r1 + 1, decim) if ring is None or r1 < ring else ks % ring
    recorder.send(ks * dt, wall[rows], {name: log[name][rows] for name in recorder.FIELDS})
    return k_to


__all__ = ["RunningRms", "log_pose", "open_recorder", "package_versions", "rms", "run_settings", "send_rows",
           "target_path"]
