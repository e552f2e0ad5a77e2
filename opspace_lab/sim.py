"""The plant: MuJoCo simulation of the arm. The Simulation is the only owner (and writer) of MjData."""

from __future__ import annotations

import mujoco
import numpy as np

from .robot import Robot
from .spatial import quat_from_matrix

PHYSICS_RATE = 1080.0  # [Hz] SL's motor servo and simulation rate (SL_user.h)


class Simulation:
    """Headless physics in sim time. `step(tau)` clips to the commandable torques (the paper's watchdog counts
    saturation) and advances one physics step of 1 / PHYSICS_RATE s."""

    def __init__(self, robot: Robot, xml_path=None):
        self.robot = robot
        self.model = mujoco.MjModel.from_xml_path(str(xml_path or robot.scene_path))
        self.data = mujoco.MjData(self.model)
        m = self.model
        jid = [m.joint(name).id for name in robot.joint_names]
        self.qpos_adr = np.array([m.jnt_qposadr[j] for j in jid])
        self.dof_adr = np.array([m.jnt_dofadr[j] for j in jid])
        self.act_id = np.array([m.actuator(name).id for name in robot.joint_names])
        self.site_id = m.site(robot.hand_site).id
        self.tau_max = robot.torque_limits.copy()
        self.dt = float(m.opt.timestep)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def reset(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.qpos_adr] = q
        self.data.qvel[self.dof_adr] = 0.0 if qd is None else qd
        mujoco.mj_forward(self.model, self.data)

    def q(self) -> np.ndarray:
        return self.data.qpos[self.qpos_adr].copy()

    def qd(self) -> np.ndarray:
        return self.data.qvel[self.dof_adr].copy()

    def hand_position(self) -> np.ndarray:
        return self.data.site_xpos[self.site_id].copy()

    def hand_quat(self) -> np.ndarray:
        return quat_from_matrix(self.data.site_xmat[self.site_id].reshape(3, 3))

    def step(self, tau: np.ndarray) -> tuple[np.ndarray, bool]:
        """Apply tau [N m] (clipped to the limits) for one physics step; returns (applied torque, saturated)."""
        applied = np.clip(tau, -self.tau_max, self.tau_max)
        self.data.ctrl[self.act_id] = applied
        mujoco.mj_step(self.model, self.data)
        return applied, bool(np.any(applied != tau))
