"""run_experiment: one task under one controller on the plant, with the metrics of Tables 1 and 2."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..control.catalog import controller_info
from ..control.gains import Gains, paper_gains
from ..control.tasks import get_task
from ..model.robot import Robot, load_robot
from ..model.spatial import orientation_error, orientation_errors
from ..plant.presets import PRESETS, Push, PushReplay, get_preset
from ..plant.simulation import PHYSICS_RATE
from .runner import LOG_FIELDS, Runner, StepLog

__all__ = ["LOG_FIELDS", "PRESETS", "RunResult", "WATCHDOG_SHARE", "run_experiment"]

# Section 6: "none of the actuators reached its torque ... limits ... our control systems has specialized
# watchdogs to report any form of saturation effects". A run that spends more than this share of its control steps
# at a torque limit did not run the law the table names (it ran a saturated one): it is reported `invalid`.
WATCHDOG_SHARE = 0.05



@dataclass(frozen=True, eq=False)
class RunResult:
    task: str
    controller: int
    preset: str
    seed: int
    gains: Gains
    t: np.ndarray  # (N,) [s]
    p: np.ndarray  # (N, 3) [m] hand position
    p_target: np.ndarray  # (N, 3)
    quat: np.ndarray  # (N, 4) w x y z
    quat_target: np.ndarray  # (N, 4) (the start orientation for position-only tasks)
    q: np.ndarray  # (N, n) [rad]
    qd: np.ndarray  # (N, n) [rad/s]
    tau_cmd: np.ndarray  # (N, n) [N m] commanded by the controller
    tau: np.ndarray  # (N, n) [N m] applied: clipped to the torque limits, then through the actuator's lag
    elbow: np.ndarray  # (N, 3) [m] elbow position: the null space made visible
    push_force: np.ndarray  # (N, 3) [N] external push on the arm (zero when none)
    push_point: np.ndarray  # (N, 3) [m] where it is applied
    window: np.ndarray  # (N,) bool, the samples the RMS errors are taken over (the task's window, or the whole
    #                     run when a shortened run ends before the window begins)
    rms_position: float  # [m] RMS of |p_d - p| over the window (Table 1); nan if diverged
    rms_orientation: float | None  # RMS of |e_o| of eq. (72) (Table 2); None for position-only tasks
    saturated: int  # control steps with at least one joint torque-limited
    diverged: bool
    message: str = ""
    control_steps: int = 0  # control steps run
    model_error_M: float = float("nan")  # mean over the run of |M_model - M_plant|_F / |M_plant|_F at its states
    model_error_g: float = float("nan")  # mean over the run of |g_model - g_plant| / |g_plant|
    invalid: bool = False  # the watchdog: more than WATCHDOG_SHARE of the control steps at a torque limit
    settings: dict = field(default_factory=dict)
    recording: Path | None = None  # the .rrd file, if the run was recorded

    @property
    def position_error(self) -> np.ndarray:
        """(N,) [m] |p_d - p|."""
        return np.linalg.norm(self.p_target - self.p, axis=1)

    @property
    def orientation_error(self) -> np.ndarray:
        """(N, 3) e_o of eq. (72) at every sample."""
        return np.array([orientation_error(qd, q) for qd, q in zip(self.quat_target, self.quat)])

    def summary(self) -> dict:
        return {
            "task": self.task, "controller": self.controller, "preset": self.preset, "seed": self.seed,
            "rms_position_m": None if np.isnan(self.rms_position) else self.rms_position,
            "rms_orientation": self.rms_orientation, "saturated": self.saturated, "diverged": self.diverged,
            "invalid": self.invalid, "control_steps": self.control_steps, "message": self.message,
            "model_error_M": self.model_error_M, "model_error_g": self.model_error_g,
        }


def run_experiment(
    task: str,
    controller=5,
    preset: str = "ideal",
    seed: int = 0,
    gains: Gains | None = None,
    params: str | None = None,
    control_rate: float | None = None,
    duration: float | None = None,
    robot: Robot | None = None,
    record: bool | str | Path = False,
    model_error: float | None = None,
    payload: float | None = None,
    sensor_noise: float | None = None,
    push: Push | None = None,
    torque_bias=None,
    coulomb: float | None = None,
    actuator_lag: float | None = None,
    mass_matrix_error: float | None = None,
    gravity_error: float | None = None,
    start: dict | None = None,
    replay: PushReplay | None = None,
) -> RunResult:
    """Run `task` under `controller` (1-8 or name) from the default posture and measure its errors.

    preset: "ideal" or "sarcos" (opspace_lab.plant); the knobs model_error, payload [kg], control_rate [Hz] (a
    divisor of the 1080 Hz physics rate; torque held in between), sensor_noise [rad], and the plant's torque
    errors torque_bias [N m] (one value or one per joint), coulomb (a scale on its Coulomb friction) and
    actuator_lag [s] override the preset's (Preset.with_knobs).
    gains: the paper's (Section 6.1) at the task's setting unless given. params: overrides the preset's model.
    seed: the noise and model-error draws. push: a scripted push on the plant.
    record: False; True (a new file in ./recordings); a directory; or a path ending in .rrd.
    start: a recorded state to start from (`fork_start`): q, qd, t, task_start, and its origin "from", t_origin;
    the run then goes from t for `duration` seconds (default: to start["t_end"]). replay: pushes and drags to
    apply again (`push_replay`).
    """
    info = controller_info(controller)
    spec = get_task(task)
    knobs = {k: v for k, v in dict(
        model_error=model_error, payload=payload, control_rate=control_rate, sensor_noise=sensor_noise,
        torque_bias=torque_bias, coulomb=coulomb, actuator_lag=actuator_lag, mass_matrix_error=mass_matrix_error,
        gravity_error=gravity_error).items() if v is not None}
    pre = get_preset(preset).with_knobs(**knobs)
    robot = robot or load_robot()
    gains = gains if gains is not None else paper_gains(info.number, spec.setting, robot)
    runner = Runner(robot, pre, info.number, gains, spec, params, seed, push, replay)
    sim, decim = runner.sim, runner.decim
    t_start = 0.0
    if start is not None:
        runner.start_at(start["q"], start["qd"], start["t"], start["task_start"])
        t_start = runner.t
        T = (start["t_end"] - t_start) if duration is None else float(duration)
    else:
        T = spec.duration if duration is None else float(duration)
    if not T > 0:
        raise ValueError(f"duration must be > 0 [s], got {duration!r}")
    k0 = runner.k
    center, quat0 = runner.center, runner.quat0
    settings = {
        "task": spec.name, "task_label": spec.label, "controller": info.number, "controller_name": info.name,
        "controller_label": info.label, "preset": pre.name, "seed": seed, "params": runner.model.params_name,
        "control_rate": PHYSICS_RATE / decim, "physics_rate": 1.0 / sim.dt, "duration": T,
        "window": list(start.get("window", spec.window) if start else spec.window), "gains": gains.as_dict(), "plant": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(pre).items()},
        "push": asdict(push) if push else None, "versions": package_versions(), "knobs": _plain(knobs),
        "task_center": center.tolist(), "task_quat0": quat0.tolist(), "task_start": runner.task_start,
        "t_origin": 0.0 if start is None else start.get("t_origin", 0.0),
        "forked_from": None if start is None else start.get("from"),
        "replayed_from": None if replay is None else replay.source,
    }
    recorder = _open_recorder(record, settings, robot, sim, spec, center, T + t_start) if record else None

    N = int(round(T / sim.dt)) + 1
    log = StepLog(N, robot.n)
    wall = np.zeros(N)  # [s] wall clock of each row, for the recording
    saturated, diverged, message = 0, False, ""
    k, k_sent = 0, 0
    try:
        if recorder:
            origin = f", forked from {start['from']}" if start and start.get("from") else ""
            recorder.event(t_start, f"start: {spec.label} under controller {info.number} ({info.label}), preset "
                                    f"{preset}{origin}")
        for k in range(N):
            t = (k0 + k) * sim.dt
            if recorder:
                wall[k] = time.time()
                if recorder.pose_due(t):
                    xpos, xquat = sim.body_poses()
                    force, point = sim.push_state()
                    recorder.log_pose(t, xpos, xquat, sim.hand_position(), sim.elbow_position(),
                                      (point, force) if force.any() else None)
            pushed = runner.sim.push_active
            diverged, message = runner.step(log, k)
            if recorder and runner.sim.push_active != pushed:  # a scripted or replayed push began or ended
                recorder.event(t, _push_event(runner.sim) if runner.sim.push_active else "push end")
            if diverged:
                if recorder:
                    recorder.event(t, f"diverged: {message}", level="ERROR")
                break
            saturated += runner.saturated_now
            if recorder and recorder.due():
                k_sent = _send_rows(recorder, log, wall, sim.dt, decim, k_sent, k + 1, k0)
    except BaseException as exc:  # KeyboardInterrupt, SystemExit (SIGTERM): finalise the recording first
        if recorder:
            _send_rows(recorder, log, wall, sim.dt, decim, k_sent, k, k0)
            recorder.event((k0 + k) * sim.dt, f"interrupted: {type(exc).__name__}", level="WARN")
            recorder.close()
        raise
    end = k + 1
    t_log = (k0 + np.arange(end)) * sim.dt
    log = {key: v[:end] for key, v in log.items()}
    lo, hi = settings["window"]
    window = (t_log >= lo - 1e-9) & (t_log <= hi + 1e-9)
    if not window.any():  # a run cut shorter than the task's window: measure all of it
        window[:] = True
    control_steps = (end + decim - 1) // decim
    err_M, err_g = model_vs_plant(runner, log["q"][np.linspace(0, end - 1, min(end, MODEL_SAMPLES)).astype(int)])
    invalid = not diverged and saturated > WATCHDOG_SHARE * control_steps
    if diverged:
        rms_p, rms_o = float("nan"), (float("nan") if spec.orientation else None)
    else:
        rms_p = float(np.sqrt(np.mean(np.sum((log["p_target"][window] - log["p"][window]) ** 2, axis=1))))
        rms_o = None
        if spec.orientation:
            e_o = orientation_errors(log["quat_target"][window], log["quat"][window])
            rms_o = float(np.sqrt(np.mean(np.sum(e_o**2, axis=1))))
    result = RunResult(
        task=spec.name, controller=info.number, preset=preset, seed=seed, gains=gains, t=t_log, p=log["p"],
        p_target=log["p_target"], quat=log["quat"], quat_target=log["quat_target"], q=log["q"], qd=log["qd"],
        tau_cmd=log["tau_cmd"], tau=log["tau"], elbow=log["elbow"], push_force=log["force"],
        push_point=log["point"], window=window, rms_position=rms_p, rms_orientation=rms_o, saturated=saturated,
        diverged=diverged, message=message, settings=settings, recording=recorder.path if recorder else None,
        control_steps=control_steps, invalid=invalid, model_error_M=err_M, model_error_g=err_g,
    )
    if recorder:
        _send_rows(recorder, log, wall, sim.dt, decim, k_sent, end, k0)
        if invalid:
            recorder.event(t_log[-1], f"invalid: {100 * saturated / control_steps:.1f} % of the control steps at a "
                                      f"torque limit (the watchdog allows {100 * WATCHDOG_SHARE:g} %)", level="WARN")
        recorder.event(t_log[-1], "end" if not diverged else "end (diverged)")
        recorder.close(summary=result.summary())
    return result


def fork_start(spec: str, task: str | None = None) -> tuple[dict, dict, PushReplay | None]:
    """`REC.rrd@T` -> (start, the recording's settings, its pushes after T): the state at sim time T of REC
    (joints at the series rate: the last row at or before T), to continue under any controller, with the pushes
    and drags REC received after T applied again (None if none). The task stays REC's (its phase goes on) unless
    another is named, which then starts at T."""
    from ..record.reader import read_recording, recorded_pushes, state_at

    path, sep, at = str(spec).rpartition("@")
    if not sep or not path:
        raise ValueError(f"--from {spec!r}: expected REC.rrd@T, a recording and a sim time [s]")
    try:
        t = float(at)
    except ValueError:
        raise ValueError(f"--from {spec!r}: the time after @ must be a number of seconds, got {at!r}") from None
    rec = read_recording(path, entities=("/joints/q", "/joints/qd", "/errors/position", "/perturbation/**"),
                         views=False, norms_only=True)
    start = state_at(rec, t)
    s = rec.settings
    t_end = float(rec.series["/errors/position"][0][-1])
    if task is not None and task != s["task"]:
        start["task_start"] = start["t"]
    start.update({"from": f"{Path(path).name}@{start['t']:.6f}", "t_origin": rec.t_origin, "t_end": t_end,
                  "window": s.get("window", [0.0, 1e9])})
    p = recorded_pushes(rec)
    later = p["t"] >= start["t"] - 1e-9
    replay = None
    if later.any():  # the pushes the recording goes on to receive after T, applied again
        replay = PushReplay(p["t"][later], tuple(np.array(p["link"], dtype=object)[later]), p["local"][later],
                            p["force"][later], p["dt"], source=Path(path).name)
    return start, s, replay


def push_replay(path: str | Path) -> tuple[PushReplay, dict, dict]:
    """The pushes and drags of recording `path` -> (replay, start, its settings): the replay starts from the
    recording's first state, so that the same forces meet the same arm."""
    from ..record.reader import read_recording, recorded_pushes, state_at

    rec = read_recording(path, entities=("/joints/q", "/joints/qd", "/errors/position", "/perturbation/**"),
                         views=False, norms_only=True)
    p = recorded_pushes(rec)
    if not len(p["t"]):
        raise ValueError(f"{path}: no pushes or drags recorded to replay")
    t = rec.series["/errors/position"][0]
    start = state_at(rec, float(t[0]))
    start.update({"t_origin": rec.t_origin, "t_end": float(t[-1]),
                  "window": rec.settings.get("window", [0.0, 1e9])})
    replay = PushReplay(p["t"], p["link"], p["local"], p["force"], p["dt"], source=Path(path).name)
    return replay, start, rec.settings


MODEL_SAMPLES = 20  # states of a run at which the model's M and g are compared with the plant's


def model_vs_plant(runner, qs: np.ndarray) -> tuple[float, float]:
    """How far the controller's model is from the plant at the run's states: the means of |dM|_F / |M|_F and
    |dg| / |g|, the plant's M and g from MuJoCo itself (a copy of its data at q, at rest)."""
    import mujoco

    sim, model = runner.sim, runner.model
    m = sim.model
    d = mujoco.MjData(m)
    M = np.zeros((m.nv, m.nv))
    idx = sim.dof_adr
    errs_M, errs_g = [], []
    for q in qs:
        if not np.all(np.isfinite(q)):
            continue
        d.qpos[sim.qpos_adr] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        M_p, g_p = M[np.ix_(idx, idx)], d.qfrc_bias[idx]
        t = model.terms(q, np.zeros(len(q)))
        errs_M.append(np.linalg.norm(t.M - M_p) / np.linalg.norm(M_p))
        errs_g.append(np.linalg.norm(t.h - g_p) / max(np.linalg.norm(g_p), 1e-12))
    return (float(np.mean(errs_M)), float(np.mean(errs_g))) if errs_M else (float("nan"), float("nan"))


def _send_rows(recorder, log, wall, dt, decim, r0, r1, k0=0) -> int:
    """Hand the control-step rows r0 <= r < r1 of the run's log (step k0 + r) to the recorder; returns r1."""
    rows = np.arange(r0, r1)
    rows = rows[(k0 + rows) % decim == 0]
    if len(rows):
        recorder.send((k0 + rows) * dt, wall[rows], {name: v[rows] for name, v in log.items()})
    return r1


def _push_event(sim) -> str:
    row = sim.perturbation()
    body = sim.body_names[int(row[6])] if row[6] >= 0 else "?"
    return (f"push start: {np.linalg.norm(row[:3]):.1f} N at {body} "
            f"({row[7]:.3f}, {row[8]:.3f}, {row[9]:.3f}) m in its frame")


def _plain(d: dict) -> dict:
    return {k: (np.asarray(v).tolist() if isinstance(v, (np.ndarray, tuple, list)) else v) for k, v in d.items()}


def _open_recorder(record, settings, robot, sim, spec, center, T):
    from ..model.geometry import visual_geoms
    from ..record.writer import RunRecorder, default_path

    if record is True:
        path = default_path(Path.cwd() / "recordings", spec.name, settings["controller"], settings["preset"])
    elif str(record).endswith(".rrd"):
        path = Path(record)
    else:
        path = default_path(record, spec.name, settings["controller"], settings["preset"])
    path_xyz = center + np.array([spec.offset(t)[0] for t in np.arange(0.0, T, 0.01)])
    return RunRecorder(path, settings, joint_names=robot.joint_names, q_rest=robot.q_rest,
                       tau_max=robot.torque_limits, bodies=sim.body_names,
                       geoms=visual_geoms(sim.model), target_path=path_xyz, orientation=spec.orientation,
                       control_rate=settings["control_rate"])


def package_versions() -> dict:
    """Versions of the lab and of the libraries that shape its numbers."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("opspace-lab", "mujoco", "pin", "numpy", "rerun-sdk"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


