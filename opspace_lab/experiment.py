"""run_experiment: one task under one controller on the plant, with the metrics of Tables 1 and 2."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .controllers import controller_info, make_controller
from .dynamics import controller_model
from .gains import Gains, paper_gains
from .robot import Robot, load_robot
from .sim import PHYSICS_RATE, Simulation
from .spatial import orientation_error
from .tasks import get_task

# Divergence: the run is stopped and reported, never left spinning in NaN.
MAX_JOINT_SPEED = 50.0  # [rad/s] far beyond the arm's hydraulics
MAX_TASK_ERROR = 0.5  # [m] beyond any tracking error of a working controller


@dataclass(frozen=True)
class Preset:
    """How the plant and the controller's model differ ("ideal": not at all)."""

    name: str
    params: str  # the controller model's parameter set


PRESETS = {"ideal": Preset("ideal", params="exact")}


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
    tau: np.ndarray  # (N, n) [N m] applied (after the torque limits)
    window: np.ndarray  # (N,) bool, the samples the RMS errors are taken over (the task's window, or the whole
    #                     run when a shortened run ends before the window begins)
    rms_position: float  # [m] RMS of |p_d - p| over the window (Table 1); nan if diverged
    rms_orientation: float | None  # RMS of |e_o| of eq. (72) (Table 2); None for position-only tasks
    saturated: int  # control steps with at least one joint torque-limited
    diverged: bool
    message: str = ""
    settings: dict = field(default_factory=dict)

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
            "message": self.message,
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
) -> RunResult:
    """Run `task` under `controller` (1-8 or name) from the default posture and measure its errors.

    gains: the paper's (Section 6.1) at the task's setting unless given. params: overrides the preset's model.
    control_rate [Hz]: the controller's rate, a divisor of the 1080 Hz physics rate (torque held in between).
    """
    info = controller_info(controller)
    spec = get_task(task)
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; allowed: {', '.join(PRESETS)}")
    pre = PRESETS[preset]
    robot = robot or load_robot()
    gains = gains if gains is not None else paper_gains(info.number, spec.setting, robot)
    model = controller_model(robot, params or pre.params)
    ctrl = make_controller(info.number, model, gains)
    sim = Simulation(robot)
    decim = _decimation(control_rate, sim.dt)
    T = spec.duration if duration is None else float(duration)
    if not T > 0:
        raise ValueError(f"duration must be > 0 [s], got {duration!r}")

    sim.reset(robot.q_default)
    center, quat0 = sim.hand_position(), sim.hand_quat()
    N = int(round(T / sim.dt)) + 1
    n = robot.n
    log = {k: np.full((N, s), np.nan) for k, s in (("p", 3), ("pt", 3), ("quat", 4), ("qt", 4), ("q", n),
                                                    ("qd", n), ("tau", n))}
    t_log = np.arange(N) * sim.dt
    saturated, diverged, message = 0, False, ""
    ctrl.reset(sim.q(), sim.qd())
    tau = np.zeros(n)
    k = 0
    for k in range(N):
        t = k * sim.dt
        q, qd = sim.q(), sim.qd()
        p = sim.hand_position()
        target = spec.target(t, center, quat0)
        if k % decim == 0:
            try:
                with np.errstate(all="raise"):
                    tau = ctrl.torque(q, qd, target, sim.dt * decim)
            except (np.linalg.LinAlgError, FloatingPointError) as err:
                diverged, message = True, f"controller failed at t = {t:.3f} s: {err}"
        if not diverged:
            err_p = np.linalg.norm(target.p - p)
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.all(np.isfinite(tau))):
                diverged, message = True, f"non-finite state or torque at t = {t:.3f} s"
            elif np.abs(qd).max() > MAX_JOINT_SPEED:
                diverged, message = True, f"joint speed {np.abs(qd).max():.1f} rad/s > {MAX_JOINT_SPEED} at t = {t:.3f} s"
            elif err_p > MAX_TASK_ERROR:
                diverged, message = True, f"hand error {err_p:.3f} m > {MAX_TASK_ERROR} m at t = {t:.3f} s"
        log["p"][k], log["pt"][k], log["quat"][k], log["q"][k], log["qd"][k] = p, target.p, sim.hand_quat(), q, qd
        log["qt"][k] = quat0 if target.quat is None else target.quat
        if diverged:
            break
        applied, sat = sim.step(tau)
        log["tau"][k] = applied
        saturated += bool(sat and k % decim == 0)
    end = k + 1
    t_log = t_log[:end]
    log = {key: v[:end] for key, v in log.items()}
    window = (t_log >= spec.window[0] - 1e-9) & (t_log <= spec.window[1] + 1e-9)
    if not window.any():  # a run cut shorter than the task's window: measure all of it
        window[:] = True
    if diverged:
        rms_p, rms_o = float("nan"), (float("nan") if spec.orientation else None)
    else:
        rms_p = float(np.sqrt(np.mean(np.sum((log["pt"][window] - log["p"][window]) ** 2, axis=1))))
        rms_o = None
        if spec.orientation:
            e_o = np.array([orientation_error(a, b) for a, b in zip(log["qt"][window], log["quat"][window])])
            rms_o = float(np.sqrt(np.mean(np.sum(e_o**2, axis=1))))
    settings = {
        "task": spec.name, "controller": info.number, "controller_name": info.name, "preset": preset,
        "seed": seed, "params": model.params_name, "control_rate": PHYSICS_RATE / decim if control_rate is None
        else float(control_rate), "physics_rate": 1.0 / sim.dt, "gains": gains.as_dict(),
    }
    return RunResult(
        task=spec.name, controller=info.number, preset=preset, seed=seed, gains=gains, t=t_log, p=log["p"],
        p_target=log["pt"], quat=log["quat"], quat_target=log["qt"], q=log["q"], qd=log["qd"], tau=log["tau"],
        window=window, rms_position=rms_p, rms_orientation=rms_o, saturated=saturated, diverged=diverged,
        message=message, settings=settings,
    )


def _decimation(control_rate, dt: float) -> int:
    """Physics steps per control step."""
    if control_rate is None:
        return 1
    rate = float(control_rate)
    if not np.isfinite(rate) or rate <= 0:
        raise ValueError(f"control_rate must be a positive number [Hz], got {control_rate!r}")
    ratio = 1.0 / (dt * rate)
    k = int(round(ratio))
    if k < 1 or abs(ratio - k) > 1e-6:
        raise ValueError(f"control_rate {rate:g} Hz must divide the physics rate {1 / dt:g} Hz (e.g. 1080, 540, 360)")
    return k
