"""run_experiment: one task under one controller on the plant, with the metrics of Tables 1 and 2; its recording
goes through run.recording, the path the live lab's segments take too."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..control.external import controller_key, gains_for, tag_of
from ..control.gains import Gains
from ..control.tasks import Task, get_task
from ..model.robot import Robot, load_robot
from ..model.spatial import orientation_error, orientation_errors
from ..plant.knobs import Knobs, as_knobs
from ..plant.presets import PRESETS, Preset, Push, PushReplay, get_preset
from .recording import log_pose, open_recorder, package_versions, rms, run_settings, send_rows, target_path
from .runner import LOG_FIELDS, Runner, StepLog

__all__ = ["LOG_FIELDS", "PRESETS", "RunResult", "WATCHDOG_SHARE", "package_versions", "run_experiment"]

# Section 6: "none of the actuators reached its torque ... limits ... our control systems has specialized
# watchdogs to report any form of saturation effects". A run that spends more than this share of its control steps
# at a torque limit did not run the law the table names (it ran a saturated one): it is reported `invalid`.
WATCHDOG_SHARE = 0.05



@dataclass(frozen=True, eq=False)
class RunResult:
    task: str
    controller: int | str  # a built-in's number (catalog.CONTROLLERS), or "law:ClassName" (control.external)
    preset: str | Preset  # as run_experiment was given it: a name, or a Preset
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
    preset: str | Preset = "ideal",
    seed: int = 0,
    gains: Gains | None = None,
    params: str | None = None,
    duration: float | None = None,
    robot: Robot | None = None,
    record: bool | str | Path = False,
    knobs: Knobs | dict | None = None,
    push: Push | None = None,
    start: dict | None = None,
    replay: PushReplay | None = None,
) -> RunResult:
    """Run `task` under `controller` (a built-in's number or name, catalog.CONTROLLERS; or a LawSpec: your own law,
    control.external) from the default posture and measure its errors.

    preset: "ideal", "sarcos" or "sarcos_fit" (opspace_lab.plant); knobs (plant.knobs.Knobs, or a dict of its
    fields) override the preset's: model_error, payload [kg], control_rate [Hz] (a divisor of the 1080 Hz physics
    rate; torque held in between), sensor_noise [rad], the plant's torque errors torque_bias [N m] (one value or
    one per joint), coulomb (a scale on its Coulomb friction) and actuator_lag [s], and the diagnostics
    mass_matrix_error and gravity_error (checked by Preset.with_knobs).
    gains: the paper's (Section 6.1) at the task's setting unless given. params: overrides the preset's model.
    seed: the noise and model-error draws. push: a scripted push on the plant.
    record: False; True (a new file in ./recordings); a directory; or a path ending in .rrd.
    start: a recorded state to start from (`fork_start`): q, qd, t, task_start, and its origin "from", t_origin;
    the run then goes from t for `duration` seconds (default: to start["t_end"]). replay: pushes and drags to
    apply again (`push_replay`).
    """
    run = _prepare(task, controller, preset, seed, gains, params, duration, robot, knobs, push, start, replay)
    recorder = _open_run_recorder(record, run) if record else None
    _simulate(run, recorder)
    result = _result(run, recorder)
    if recorder:
        _close_run_recorder(recorder, run, result)
    return result


@dataclass(eq=False)
class _Run:
    """A batch run's state, shared by run_experiment's steps."""

    runner: Runner
    spec: Task
    preset: str | Preset  # as given (a name or a Preset): what RunResult.preset reports
    seed: int
    gains: Gains
    T: float  # [s] of sim time to run
    t_start: float  # [s] sim time of the first step
    k0: int  # the first physics step
    settings: dict
    robot: Robot
    log: dict[str, np.ndarray] | None = None  # the run's log (StepLog), cut to its `end` rows at the end
    wall: np.ndarray | None = None  # (N,) [s] wall clock of each row, for the recording
    end: int = 0  # rows run
    k_sent: int = 0  # the next physics step to send to the recorder
    saturated: int = 0
    diverged: bool = False
    message: str = ""


def _prepare(task, controller, preset, seed, gains, params, duration, robot, knobs, push, start, replay) -> _Run:
    """The plant, controller and task clock (Runner), the run's length and its settings."""
    key = controller_key(controller)  # a built-in's number, or a LawSpec (control.external: a law from a file)
    spec = get_task(task)
    knob_set = as_knobs(knobs).set()
    pre = get_preset(preset).with_knobs(**knob_set)
    robot = robot or load_robot()
    gains = gains if gains is not None else gains_for(key, spec.setting, robot)
    runner = Runner(robot, pre, key, gains, spec, params, seed, push, replay)
    t_start = 0.0
    if start is not None:
        runner.start_at(start["q"], start["qd"], start["t"], start["task_start"])
        t_start = runner.t
        T = (start["t_end"] - t_start) if duration is None else float(duration)
    else:
        T = spec.duration if duration is None else float(duration)
    if not T > 0:
        raise ValueError(f"duration must be > 0 [s], got {duration!r}")
    window = start.get("window", spec.window) if start else spec.window
    settings = run_settings(runner, preset=pre.name, seed=seed, setting=None, knobs=knob_set, window=window,
                            extra={"duration": T, "push": asdict(push) if push else None,
                                   "t_origin": 0.0 if start is None else start.get("t_origin", 0.0),
                                   "forked_from": None if start is None else start.get("from"),
                                   "replayed_from": None if replay is None else replay.source})
    return _Run(runner, spec, preset, seed, gains, T, t_start, runner.k, settings, robot)


def _simulate(run: _Run, recorder) -> None:
    """Step the run for its T seconds or to a divergence, logging every step and recording as it goes."""
    runner, k0 = run.runner, run.k0
    sim, decim = runner.sim, runner.decim
    N = int(round(run.T / sim.dt)) + 1
    log = run.log = StepLog(N, run.robot.n)
    wall = run.wall = np.zeros(N)
    run.k_sent = k0
    k = 0
    try:
        if recorder:
            s, origin = run.settings, run.settings["forked_from"]
            recorder.event(run.t_start, f"start: {s['task_label']} under controller {s['controller']} "
                                        f"({s['controller_label']}), preset {run.preset}"
                                        + (f", forked from {origin}" if origin else ""))
        if not recorder:  # the loop alone (a batch run's set-up and result are the rest of its cost)
            k = _steps(run, log, N)
        for k in range(N if recorder else 0):
            t = (k0 + k) * sim.dt
            if recorder:
                wall[k] = time.time()
                log_pose(recorder, sim, t)
            pushed = sim.push_active
            run.diverged, run.message = runner.step(log, k)
            if recorder and sim.push_active != pushed:  # a scripted or replayed push began or ended
                recorder.event(t, _push_event(sim) if sim.push_active else "push end")
            if run.diverged:
                if recorder:
                    recorder.event(t, f"diverged: {run.message}", level="ERROR")
                break
            run.saturated += runner.saturated_now
            if recorder and recorder.due():
                run.k_sent = send_rows(recorder, log, wall, dt=sim.dt, decim=decim, k_from=run.k_sent,
                                       k_to=k0 + k + 1, k0=k0)
    except BaseException as exc:  # KeyboardInterrupt, SystemExit (SIGTERM): finalise the recording first
        if recorder:
            send_rows(recorder, log, wall, dt=sim.dt, decim=decim, k_from=run.k_sent, k_to=k0 + k, k0=k0)
            recorder.event((k0 + k) * sim.dt, f"interrupted: {type(exc).__name__}", level="WARN")
            recorder.close()
        raise
    run.end = k + 1
    run.log = {key: v[:run.end] for key, v in log.items()}


def _steps(run: _Run, log, N: int) -> int:
    """Steps 0..N-1 of an unrecorded run, to the end or a divergence; the last step run."""
    step, runner, saturated = run.runner.step, run.runner, 0
    for k in range(N):
        diverged, message = step(log, k)
        if diverged:
            run.diverged, run.message = diverged, message
            break
        saturated += runner.saturated_now
    run.saturated += saturated
    return k


def _result(run: _Run, recorder) -> RunResult:
    """The run's RunResult: its log, the RMS errors over the window (Tables 1 and 2), the watchdog."""
    runner, log, end, spec = run.runner, run.log, run.end, run.spec
    assert log is not None  # _simulate ran
    t_log = (run.k0 + np.arange(end)) * runner.sim.dt
    lo, hi = run.settings["window"]
    window = (t_log >= lo - 1e-9) & (t_log <= hi + 1e-9)
    if not window.any():  # a run cut shorter than the task's window: measure all of it
        window[:] = True
    control_steps = (end + runner.decim - 1) // runner.decim
    err_M, err_g = model_vs_plant(runner, log["q"][np.linspace(0, end - 1, min(end, MODEL_SAMPLES)).astype(int)])
    invalid = not run.diverged and run.saturated > WATCHDOG_SHARE * control_steps
    if run.diverged:
        rms_p, rms_o = float("nan"), (float("nan") if spec.orientation else None)
    else:
        rms_p = rms(log["p_target"][window] - log["p"][window])
        rms_o = rms(orientation_errors(log["quat_target"][window], log["quat"][window])) if spec.orientation \
            else None
    return RunResult(
        task=spec.name, controller=tag_of(runner.controller), preset=run.preset, seed=run.seed, gains=run.gains,
        t=t_log,
        p=log["p"], p_target=log["p_target"], quat=log["quat"], quat_target=log["quat_target"], q=log["q"],
        qd=log["qd"], tau_cmd=log["tau_cmd"], tau=log["tau"], elbow=log["elbow"], push_force=log["force"],
        push_point=log["point"], window=window, rms_position=rms_p, rms_orientation=rms_o,
        saturated=run.saturated, diverged=run.diverged, message=run.message, settings=run.settings,
        recording=recorder.path if recorder else None, control_steps=control_steps, invalid=invalid,
        model_error_M=err_M, model_error_g=err_g,
    )


def _open_run_recorder(record, run: _Run):
    """The run's recorder: record True (a new file in ./recordings), a directory, or a path ending in .rrd."""
    from ..record.writer import default_path

    s = run.settings
    if record is True:
        path = default_path(Path.cwd() / "recordings", run.spec.name, s["controller"], s["preset"])
    elif str(record).endswith(".rrd"):
        path = Path(record)
    else:
        path = default_path(record, run.spec.name, s["controller"], s["preset"])
    return open_recorder(path, run.runner, s, robot=run.robot,
                         target_path=target_path(run.runner, run.T + run.t_start))


def _close_run_recorder(recorder, run: _Run, result: RunResult) -> None:
    """The last rows, the watchdog's and the end's events, and the summary; the file is finalised."""
    runner = run.runner
    assert run.log is not None and run.wall is not None  # _simulate ran
    send_rows(recorder, run.log, run.wall, dt=runner.sim.dt, decim=runner.decim, k_from=run.k_sent,
              k_to=run.k0 + run.end, k0=run.k0)
    t_end = float(result.t[-1])
    if result.invalid:
        recorder.event(t_end, f"invalid: {100 * result.saturated / result.control_steps:.1f} % of the control "
                              f"steps at a torque limit (the watchdog allows {100 * WATCHDOG_SHARE:g} %)",
                       level="WARN")
    recorder.event(t_end, "end" if not result.diverged else "end (diverged)")
    recorder.close(summary=result.summary())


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
    t_end = rec.extent()[1]  # the last control step recorded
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
    t = rec.extent()  # the first and last control steps recorded
    start = state_at(rec, t[0])
    start.update({"t_origin": rec.t_origin, "t_end": t[1],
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
        errs_g.append(np.linalg.norm(t.h - g_p) / max(float(np.linalg.norm(g_p)), 1e-12))
    return (float(np.mean(errs_M)), float(np.mean(errs_g))) if errs_M else (float("nan"), float("nan"))


def _push_event(sim) -> str:
    row = sim.perturbation()
    body = sim.body_names[int(row[6])] if row[6] >= 0 else "?"
    return (f"push start: {np.linalg.norm(row[:3]):.1f} N at {body} "
            f"({row[7]:.3f}, {row[8]:.3f}, {row[9]:.3f}) m in its frame")
