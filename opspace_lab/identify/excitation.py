"""Identification data (Appendix B): exciting motion on a plant preset, recorded as the real robot would be.

The paper estimated its model from 40 min of data "in response to sufficiently exciting desired trajectories of
pseudorandom motor commands (including sine waves of various frequencies at the joint level and discrete endpoint
movements at various speeds)". Here the desired joint trajectory is the sum of

  * discrete movements: minimum-jerk moves between random postures (so the hand makes discrete point-to-point
    movements through the workspace), each lasting one of MOVE_DURATIONS, with a random pause after it;
  * sines: per joint, SINES sinusoids of random frequency in SINE_BAND and random phase, faded in over 2 s once
    the first movement has left the start posture;

kept inside the joint limits with a margin (the movements' postures are drawn from the limits shrunk by the sines'
amplitude). SL's joint servo tracks it: tau = ID_model(q_d, q_d', q_d'') + K_p (q_d - q) + K_d (q_d' - q'), with
the preset's controller model for the feed-forward, through the preset's sensing, delay and actuator lag.

What is logged is what the robot logs: the joint angle readings (noise included) and the applied torque, at the
physics rate. `derivatives` then makes q, q', q'' as an identification does offline: a zero-phase (forward and
backward) Butterworth low-pass of the readings and the torques alike, and central differences. With no noise and
no filter the differences are exact: MuJoCo's semi-implicit Euler step is q'_{k+1} = q'_k + h q''_k,
q_{k+1} = q_k + h q'_{k+1}.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import mujoco
import numpy as np

from ..control.tasks import min_jerk
from ..model.dynamics import controller_model
from ..model.filters import Butterworth2
from ..model.params import LinkParams, from_com
from ..model.robot import Robot, load_robot
from ..plant.actuation import Actuator, DelayLine
from ..plant.presets import Preset, get_preset
from ..plant.sensing import Sensing
from ..plant.simulation import Simulation
from ..run.runner import MAX_JOINT_SPEED, decimation, param_set

MOVE_DURATIONS = (0.5, 1.0, 2.0)  # [s] the discrete movements' speeds
MAX_PAUSE = 0.5  # [s] rest after each movement, uniform in [0, MAX_PAUSE]
SINES = 3  # sinusoids per joint
SINE_BAND = (0.1, 1.0)  # [Hz]
SINE_SHARE = 0.2  # the sines' summed amplitude, as a fraction of each joint's range
LIMIT_MARGIN = 0.08  # fraction of each joint's range kept free at both limits
FADE_IN = 2.0  # [s]
MIN_DURATION = 5.0  # [s]
DEFAULT_DURATION = 60.0  # [s] of robot time (the paper used 40 min)
DEFAULT_RATE = 108.0  # [Hz] samples kept for the regression (every 10th physics step)


@dataclass(frozen=True)
class ExcitationTrajectory:
    """q_d(t), q_d'(t), q_d''(t): discrete movements plus faded-in sines (module docstring), seeded."""

    q0: np.ndarray  # (n,) start posture (at rest)
    moves: tuple  # ((t0, T, q_from, q_to), ...)
    amp: np.ndarray  # (n, SINES) [rad]
    omega: np.ndarray  # (n, SINES) [rad/s]
    phase: np.ndarray  # (n, SINES)
    fade_start: float  # [s] the end of the first movement: the sines fade in from there

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, qd, qdd = self._moves(t)
        e, ed, edd = min_jerk((t - self.fade_start) / FADE_IN)
        ed, edd = ed / FADE_IN, edd / FADE_IN**2
        arg = self.omega * t + self.phase
        s = (self.amp * np.sin(arg)).sum(1)
        sd = (self.amp * self.omega * np.cos(arg)).sum(1)
        sdd = -(self.amp * self.omega**2 * np.sin(arg)).sum(1)
        return q + e * s, qd + ed * s + e * sd, qdd + edd * s + 2 * ed * sd + e * sdd

    def _moves(self, t: float):
        zero = np.zeros_like(self.q0)
        q = self.q0
        for t0, T, q_from, q_to in self.moves:
            if t < t0:
                return q, zero, zero
            if t < t0 + T:
                s, sd, sdd = min_jerk((t - t0) / T)
                dq = q_to - q_from
                return q_from + s * dq, sd / T * dq, sdd / T**2 * dq
            q = q_to
        return q, zero, zero


def excitation_trajectory(robot: Robot, duration: float, seed: int = 0) -> ExcitationTrajectory:
    rng = np.random.default_rng([seed, 80])
    span = robot.q_max - robot.q_min
    amp = rng.dirichlet(np.ones(SINES), robot.n) * (SINE_SHARE * span)[:, None]
    lo = robot.q_min + LIMIT_MARGIN * span + amp.sum(1)
    hi = robot.q_max - LIMIT_MARGIN * span - amp.sum(1)
    q0 = robot.q_default.copy()  # may lie outside the box: the sines fade in once the first movement is done
    moves, t, q = [], 0.5, q0
    while t < duration:
        T = float(rng.choice(MOVE_DURATIONS))
        q_to = rng.uniform(lo, hi)
        moves.append((t, T, q, q_to))
        t, q = t + T + rng.uniform(0.0, MAX_PAUSE), q_to
    omega = 2 * np.pi * rng.uniform(*SINE_BAND, size=(robot.n, SINES))
    phase = rng.uniform(0.0, 2 * np.pi, size=(robot.n, SINES))
    return ExcitationTrajectory(q0, tuple(moves), amp, omega, phase, moves[0][0] + moves[0][1])


def plant_truth(sim: Simulation) -> dict[str, LinkParams]:
    """The plant's own eq. (80) parameters per link (joint frame = body frame), with the bodies welded to a link
    (the payload) lumped into it, and the joints' viscous friction."""
    m = sim.model
    names = sim.robot.joint_names
    ids = {m.body(n).id: n for n in names}
    acc = {n: LinkParams(0.0, np.zeros(3), np.zeros((3, 3))) for n in names}  # the sums over each joint's bodies
    for b in range(1, m.nbody):
        owner, R, p = b, np.eye(3), np.zeros(3)  # pose of body b in its owner's frame
        while owner not in ids and owner > 0:
            Rb = np.zeros(9)
            mujoco.mju_quat2Mat(Rb, m.body_quat[owner])
            p = m.body_pos[owner] + Rb.reshape(3, 3) @ p
            R = Rb.reshape(3, 3) @ R
            owner = m.body_parentid[owner]
        if owner not in ids or m.body_mass[b] == 0:
            continue
        Ri = np.zeros(9)
        mujoco.mju_quat2Mat(Ri, m.body_iquat[b])
        Ri = R @ Ri.reshape(3, 3)
        lp = from_com(m.body_mass[b], p + R @ m.body_ipos[b], Ri @ np.diag(m.body_inertia[b]) @ Ri.T)
        a = acc[ids[owner]]
        acc[ids[owner]] = LinkParams(a.m + lp.m, a.mc + lp.mc, a.I_o + lp.I_o)
    return {n: LinkParams(a.m, a.mc, a.I_o, float(sim.viscous[i])) for i, (n, a) in enumerate(acc.items())}


@dataclass(frozen=True, eq=False)
class ExcitationLog:
    """Raw identification data at the physics rate, and how it was made."""

    dt: float  # [s]
    q: np.ndarray  # (N, n) [rad] joint angle readings (with the preset's noise)
    tau: np.ndarray  # (N, n) [N m] applied joint torques
    contact: np.ndarray  # (N,) bool: a joint limit pushed back (those samples are unusable)
    truth: dict  # the plant's parameters (plant_truth), for the report
    meta: dict


def collect(preset: str | Preset = "sarcos", duration: float = DEFAULT_DURATION, seed: int = 0,
            robot: Robot | None = None, **knobs) -> ExcitationLog:
    """Drive the preset's plant along the excitation trajectory for `duration` seconds of robot time."""
    if not np.isfinite(duration) or duration < MIN_DURATION:
        raise ValueError(f"duration must be a number of seconds >= {MIN_DURATION}, got {duration!r}")
    robot = robot or load_robot()
    pre = (preset if isinstance(preset, Preset) else get_preset(preset)).with_knobs(**knobs)
    sim = Simulation(robot, param_set(robot, pre.plant_params), pre.payload, param_set(robot, pre.plant_friction),
                     pre.plant_bias(robot.n), pre.coulomb_scale)
    model = controller_model(robot, pre.model_params, pre.model_error, seed)
    traj = excitation_trajectory(robot, duration, seed)
    decim = decimation(pre.control_rate, sim.dt)
    N = int(round(duration / sim.dt))
    n = robot.n
    sim.reset(traj.q0)
    sensing = Sensing(pre, n, sim.dt, np.random.default_rng([seed, 81]))
    sensing.reset(sim.q(), sim.qd())
    actuator = Actuator(pre.actuator_tau, n, sim.dt, sim.tau_max)
    kp, kd = robot.joint_kp, robot.joint_kd
    q_log, tau_log, contact = np.zeros((N, n)), np.zeros((N, n)), np.zeros(N, bool)
    delay = DelayLine(pre.delay)
    tau_cmd = np.zeros(n)
    for k in range(N):
        q_true = sim.q()
        q_meas, qd_meas = sensing.measure(q_true, sim.qd())
        q_log[k] = sensing.reading
        if k % decim == 0:
            q_d, qd_d, qdd_d = traj(k * sim.dt)
            tau_new = model.inverse_dynamics(q_d, qd_d, qdd_d) + kp * (q_d - q_meas) + kd * (qd_d - qd_meas)
            if k == 0:
                actuator.reset(tau_new)
            tau_cmd = delay(tau_new)
        tau_log[k] = actuator(tau_cmd)  # clipped to the limits: what the step applies
        sim.step(tau_log[k])
        contact[k] = sim.data.nefc > 0
        if not np.isfinite(sim.qd()).all() or np.abs(sim.qd()).max() > MAX_JOINT_SPEED:
            raise RuntimeError(f"the excitation diverged at t = {k * sim.dt:.3f} s on preset {pre.name}")
    meta = {"preset": pre.name, "plant": asdict(pre), "duration": duration, "seed": seed,
            "physics_rate": 1.0 / sim.dt, "samples": N, "limit_contacts": int(contact.sum()),
            "torque_saturated": int(np.sum(np.any(np.abs(tau_log) >= sim.tau_max - 1e-12, axis=1)))}
    return ExcitationLog(sim.dt, q_log, tau_log, contact, plant_truth(sim), meta)


def save_log(path: str | Path, log: ExcitationLog) -> Path:
    """An .npz with the readings, torques, contact flags, the plant's true parameters and the metadata."""
    from .regression import params_to_vector

    path = Path(path)
    names = tuple(log.truth)
    np.savez_compressed(path, dt=log.dt, q=log.q, tau=log.tau, contact=log.contact,
                        truth=params_to_vector(log.truth, names), joint_names=np.array(names),
                        meta=json.dumps(log.meta))
    return path


def load_log(path: str | Path) -> ExcitationLog:
    from .regression import vector_to_params

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"excitation data {str(path)!r} does not exist; make it with `opspace-lab identify collect`")
    try:
        z = np.load(path, allow_pickle=False)
        names = tuple(str(s) for s in z["joint_names"])
        return ExcitationLog(float(z["dt"]), z["q"], z["tau"], z["contact"], vector_to_params(z["truth"], names),
                             json.loads(str(z["meta"])))
    except (KeyError, ValueError, OSError) as err:
        raise ValueError(f"{path} is not excitation data from `opspace-lab identify collect`: {err}") from None


def zero_phase(x: np.ndarray, cutoff: float) -> np.ndarray:
    """Forward-backward Butterworth2 (cutoff: fraction of Nyquist) along axis 0: no phase lag, the magnitude
    response squared. The ends are padded by odd reflection so that the filter starts near steady state."""
    pad = min(len(x) - 1, int(3.0 / cutoff))
    x = np.concatenate((2 * x[0] - x[pad:0:-1], x, 2 * x[-1] - x[-2:-pad - 2:-1]))
    for _ in range(2):
        f = Butterworth2(cutoff, x.shape[1])
        f.reset(x[0])
        x = np.array([f(row) for row in x])[::-1]
    return x[pad:len(x) - pad]


@dataclass(frozen=True, eq=False)
class Samples:
    """q, q', q'', tau at the regression's rate (the rows of eq. (80)'s regression)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray

    def split(self, fraction: float) -> tuple[Samples, Samples]:
        """The first `fraction` of the samples in time, and the rest (held out)."""
        k = int(round(fraction * len(self.t)))
        head = Samples(self.t[:k], self.q[:k], self.qd[:k], self.qdd[:k], self.tau[:k])
        return head, Samples(self.t[k:], self.q[k:], self.qd[k:], self.qdd[k:], self.tau[k:])


def derivatives(log: ExcitationLog, cutoff_hz: float | None, rate: float = DEFAULT_RATE,
                trim: float = 1.0) -> Samples:
    """q, q', q'' by central differences of the (zero-phase filtered) readings, and tau filtered alike, kept at
    `rate` [Hz]; `trim` [s] at both ends (the filter's edges) and the samples near a joint-limit contact dropped.

    cutoff_hz None: no filter (noise-free data: the differences are then exact)."""
    h = log.dt
    q, tau = log.q, log.tau
    if cutoff_hz is not None:
        nyquist = 0.5 / h
        if not 0 < cutoff_hz < nyquist:
            raise ValueError(f"cutoff must be in (0, {nyquist:g}) Hz, got {cutoff_hz!r}")
        q, tau = zero_phase(q, cutoff_hz / nyquist), zero_phase(tau, cutoff_hz / nyquist)
    step = int(round(1.0 / (rate * h)))
    if step < 1:
        raise ValueError(f"rate must be at most the physics rate {1 / h:g} Hz, got {rate!r}")
    k = np.arange(max(1, int(trim / h)), len(q) - 1 - int(trim / h), step)
    near = np.convolve(log.contact, np.ones(2 * int(0.1 / h) + 1), mode="same") > 0  # 0.1 s around a contact
    k = k[~near[k]]
    qd = (q[k] - q[k - 1]) / h
    qdd = (q[k + 1] - 2 * q[k] + q[k - 1]) / h**2
    return Samples(k * h, q[k], qd, qdd, tau[k])
