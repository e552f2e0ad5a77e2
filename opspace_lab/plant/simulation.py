"""The plant: MuJoCo simulation of the arm. The Simulation is the only owner (and writer) of MjData."""

from __future__ import annotations

import copy
import pickle

import mujoco
import numpy as np
import numpy.typing as npt
from numba import njit

from ..model.geometry import arm_bodies
from ..model.robot import Robot
from ..model.spatial import cross, quat_from_matrix

PHYSICS_RATE = 1080.0  # [Hz] SL's motor servo and simulation rate (SL_user.h)


def build_plant_model(robot: Robot, params: dict | None = None, payload: float = 0.0) -> mujoco.MjModel:
    """The scene's MjModel, with other inertial parameters (made physically valid) and a payload at the hand: a
    copy of the one compiled for the same scene, parameters and payload earlier in this process (compiling the
    scene, its meshes included, costs more than a short run's steps)."""
    key = (str(robot.scene_path), pickle.dumps(sorted((params or {}).items())), float(payload))
    model = _PLANT_MODELS.get(key)
    if model is None:
        model = _PLANT_MODELS[key] = _compile_plant_model(robot, params, payload)
    return copy.copy(model)


_PLANT_MODELS: dict = {}  # (scene, parameters, payload) -> the compiled MjModel, never handed out itself


def _compile_plant_model(robot: Robot, params: dict | None, payload: float) -> mujoco.MjModel:
    if not params and not payload:
        return mujoco.MjModel.from_xml_path(str(robot.scene_path))
    from ..model.params import make_physically_valid

    spec = mujoco.MjSpec.from_file(str(robot.scene_path))
    for name, lp in (params or {}).items():
        v = make_physically_valid(lp)
        body = spec.body(name)
        I_c = v.I_c  # [kg m^2] about the COM
        body.mass, body.ipos, body.iquat = v.m, v.c, [1.0, 0.0, 0.0, 0.0]
        body.fullinertia = [I_c[0, 0], I_c[1, 1], I_c[2, 2], I_c[0, 1], I_c[0, 2], I_c[1, 2]]
    if payload:
        site = spec.site(robot.hand_site)
        parent = spec.body(robot.joint_names[-1])
        cup = parent.add_body(name="payload", pos=site.pos)
        r = 0.03  # [m] a solid sphere's inertia for the cup (its mass is what matters)
        cup.mass, cup.explicitinertial, cup.ipos = payload, True, [0.0, 0.0, 0.0]
        cup.inertia = [0.4 * payload * r * r] * 3
    return spec.compile()


@njit(cache=True, nogil=True)
def clip(v: float, limit: float) -> tuple[float, bool]:
    """v clipped to [-limit, limit] (the DAC's range), and whether it was clipped."""
    if v > limit:
        return limit, True
    if v < -limit:
        return -limit, True
    return v, False


@njit(cache=True, nogil=True)
def actuate(tau, tau_max, ctrl, qvel, viscous, coulomb, bias, qfrc, passive) -> bool:
    """What a step applies, written in place: tau clipped to the DAC's range into ctrl, and the passive joint
    torques (SL's friction model, -d q-dot - c tanh(10 q-dot), and the plant's torque bias) into qfrc when
    `passive`. Returns whether tau was clipped."""
    saturated = False
    for i in range(tau.shape[0]):
        ctrl[i], c = clip(tau[i], tau_max[i])
        saturated |= c
        if passive:
            qfrc[i] = -viscous[i] * qvel[i] - coulomb[i] * np.tanh(10.0 * qvel[i]) + bias[i]
    return saturated


def _as_slice(index: np.ndarray, what: str, path) -> slice:
    """The slice of a run of consecutive indices (MuJoCo numbers a chain's joints in order)."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    raise ValueError(f"{path}: the arm's {what} must be consecutive in the model, got {index.tolist()}")


def _read_only(view: np.ndarray) -> np.ndarray:
    view.setflags(write=False)
    return view


class Simulation:
    """Headless physics in sim time. `step(tau)` clips to the commandable torques (the paper's watchdog counts
    saturation) and advances one physics step of 1 / PHYSICS_RATE s."""

    def __init__(self, robot: Robot, params: dict | None = None, payload: float = 0.0, friction: dict | None = None,
                 torque_bias: np.ndarray | None = None, coulomb_scale: float = 1.0):
        """params: link parameters (opspace_lab.params) to replace the MJCF's inertials with (made physically
        valid); payload: a point mass [kg] at the hand site (the paper's cup of water); friction: link parameters
        whose viscous and Coulomb terms act on the joints, the Coulomb terms scaled by coulomb_scale;
        torque_bias (n,) [N m]: a constant joint torque added to what the actuators apply (a torque error of the
        plant that no controller knows of)."""
        self.robot = robot
        self.model = build_plant_model(robot, params, payload)
        self.data = mujoco.MjData(self.model)
        m = self.model
        jid = [m.joint(name).id for name in robot.joint_names]
        self.qpos_adr = np.array([m.jnt_qposadr[j] for j in jid])
        self.dof_adr = np.array([m.jnt_dofadr[j] for j in jid])
        self.act_id = np.array([m.actuator(name).id for name in robot.joint_names])
        self._qpos, self._dof, self._act = (_as_slice(a, what, robot.mjcf_path) for a, what in (
            (self.qpos_adr, "joint positions"), (self.dof_adr, "joint velocities"), (self.act_id, "actuators")))
        self.site_id = m.site(robot.hand_site).id
        self.tau_max = robot.torque_limits.copy()
        self.dt = float(m.opt.timestep)
        self.body_names = arm_bodies(m)
        self.body_ids = np.array([m.body(b).id for b in self.body_names])
        self._link_index = {int(b): i for i, b in enumerate(self.body_ids)}  # MuJoCo body id -> body_names index
        self.elbow_id = m.body(robot.elbow_body).id
        self._push_body = -1
        self._push_local = np.zeros(3)
        self._push_force = np.zeros(3)
        self.viscous = np.zeros(robot.n)
        self.coulomb = np.zeros(robot.n)
        if friction:
            self.viscous = np.array([friction[j].viscous for j in robot.joint_names])
            self.coulomb = coulomb_scale * np.array([friction[j].coulomb for j in robot.joint_names])
        self.torque_bias = np.zeros(robot.n) if torque_bias is None else np.asarray(torque_bias, dtype=float)
        if self.torque_bias.shape != (robot.n,) or not np.all(np.isfinite(self.torque_bias)):
            raise ValueError(f"torque_bias must be {robot.n} finite values [N m], got {torque_bias!r}")
        self._passive = bool(self.viscous.any() or self.coulomb.any() or self.torque_bias.any())
        self._spring: tuple[np.ndarray, float, float, float] | None = None  # anchor, stiffness, damping, max force
        self._fresh = False  # the push force of the coming step is computed (perturbation() before step())
        self._jacp = np.zeros((3, self.model.nv))
        self._no_push = (np.zeros(3), np.zeros(3))
        self._no_perturbation = np.r_[np.zeros(6), -1.0, np.zeros(3)]  # the caller copies it (never writes it)
        for a in self._no_push:
            a.setflags(write=False)
        d = self.data
        # Live views of the state (MjData's buffers stay in place): what the runner's step reads, never writes.
        # They change with every step; copy what must outlast one (q(), qd(), hand_position(), ...). Not flagged
        # read-only: numba takes a read-only array at twice the cost, and these cross into it at every step.
        self.q_now, self.qd_now = d.qpos[self._qpos], d.qvel[self._dof]
        self.hand_xpos, self.hand_xmat = d.site_xpos[self.site_id], d.site_xmat[self.site_id]
        self.elbow_xpos = d.xpos[self.elbow_id]
        self._ctrl, self._qvel, self._qfrc = d.ctrl[self._act], d.qvel[self._dof], d.qfrc_applied[self._dof]
        self.applied = _read_only(d.ctrl[self._act])  # the torque of the last step [N m], as clipped

    @property
    def time(self) -> float:
        return float(self.data.time)

    def reset(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.clear_push()
        self.data.qpos[self.qpos_adr] = q
        self.data.qvel[self.dof_adr] = 0.0 if qd is None else qd
        mujoco.mj_forward(self.model, self.data)

    def q(self) -> np.ndarray:
        return self.data.qpos[self._qpos].copy()

    def qd(self) -> np.ndarray:
        return self.data.qvel[self._dof].copy()

    def hand_position(self) -> np.ndarray:
        return self.data.site_xpos[self.site_id].copy()

    def hand_quat(self) -> np.ndarray:
        return quat_from_matrix(self.data.site_xmat[self.site_id])

    def elbow_position(self) -> np.ndarray:
        return self.data.xpos[self.elbow_id].copy()

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (nb, 3) and orientations (nb, 4, w x y z) of the moving bodies."""
        return self.data.xpos[self.body_ids].copy(), self.data.xquat[self.body_ids].copy()

    def set_push(self, body: str, point_local: npt.ArrayLike, force: npt.ArrayLike) -> None:
        """Push `body` with `force` [N] (world frame) at a point fixed on it (`point_local`, body frame [m])."""
        if self._push_body >= 0:
            self.data.xfrc_applied[self._push_body] = 0.0
        self._spring = None
        self._fresh = False
        self._push_body = self.model.body(body).id
        self._push_local = np.asarray(point_local, float).copy()
        self._push_force = np.asarray(force, float).copy()

    def set_push_force(self, force: np.ndarray) -> None:
        """The force [N] (world frame) of the present push from the coming step on (a mirrored drag's)."""
        self._push_force = np.asarray(force, float).copy()

    def set_spring(self, body: str, point_local: np.ndarray, anchor: np.ndarray, stiffness: float,
                   damping: float, max_force: float) -> None:
        """Drag-to-perturb: a spring-damper from a point fixed on `body` to the world point `anchor`, computed at
        every physics step: F = k (anchor - x) - c x-dot, |F| capped at max_force [N]."""
        self.set_push(body, point_local, np.zeros(3))
        self._spring = (np.asarray(anchor, float).copy(), float(stiffness), float(damping), float(max_force))

    def move_spring(self, anchor: np.ndarray) -> None:
        if self._spring is not None:
            self._spring = (np.asarray(anchor, float).copy(),) + self._spring[1:]
            self._fresh = False

    def clear_push(self) -> None:
        self._spring = None
        if self._push_body >= 0:
            self.data.xfrc_applied[self._push_body] = 0.0
        self._push_body = -1
        self._push_force = np.zeros(3)

    @property
    def push_active(self) -> bool:
        return self._push_body >= 0

    def push_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The push force [N] of the last or coming step and its world point [m] (read-only zeros when none)."""
        if self._push_body < 0:
            return self._no_push
        b = self._push_body
        return self._push_force.copy(), self.data.xpos[b] + self.data.xmat[b].reshape(3, 3) @ self._push_local

    def perturbation(self) -> np.ndarray:
        """What the coming step applies, as one row (10,): force [N] (world), its world point [m], the link (index
        into body_names, -1 for none) and the point in the link's frame [m]. A drag spring's force is computed
        here from the present state, so the row is exactly the force the step applies (what a replay needs)."""
        if self._push_body < 0:
            return self._no_perturbation  # shared: the caller copies it into its log
        self._update_push()
        row = np.empty(10)
        row[0:3], row[3:6] = self.push_state()
        row[6] = self._link_index.get(self._push_body, -1)
        row[7:10] = self._push_local
        return row

    def _update_push(self) -> None:
        """The drag spring's force from the present state (a fixed push keeps its force)."""
        if self._spring is not None and not self._fresh:
            _, point = self.push_state()
            anchor, k, c, fmax = self._spring
            mujoco.mj_jac(self.model, self.data, self._jacp, None, point, self._push_body)
            force = k * (anchor - point) - c * (self._jacp @ self.data.qvel)
            norm = np.sqrt(force @ force)
            self._push_force = force * (fmax / norm) if norm > fmax else force
        self._fresh = True

    def _apply_push(self) -> None:
        """xfrc_applied is a world-frame wrench at the body's COM: torque = (point - COM) x force."""
        b = self._push_body
        self._update_push()
        _, point = self.push_state()
        self.data.xfrc_applied[b, :3] = self._push_force
        self.data.xfrc_applied[b, 3:] = cross(point - self.data.xipos[b], self._push_force)

    def step(self, tau: np.ndarray) -> bool:
        """Apply tau [N m] (clipped to the limits: `applied`) for one physics step; returns whether it was
        clipped."""
        saturated = actuate(tau, self.tau_max, self._ctrl, self._qvel, self.viscous, self.coulomb,
                                     self.torque_bias, self._qfrc, self._passive)
        self.advance()
        return saturated

    def advance(self) -> None:
        """One physics step of what `actuate` wrote into MjData (the runner's compiled step writes it there
        itself), with the present push."""
        if self._push_body >= 0:
            self._apply_push()
        # mj_step in its two halves, shifted: mj_step2 (actuation, acceleration, integration) of this state, whose
        # position and velocity stages mj_step1 computed at the end of the previous step (or mj_forward at a reset),
        # then mj_step1 of the new state, so that every reading (q, hand pose, link poses) describes one instant.
        mujoco.mj_step2(self.model, self.data)
        self._fresh = False
        mujoco.mj_step1(self.model, self.data)
