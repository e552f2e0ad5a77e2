"""The robot description: paths, joint names, limits and postures, read once from the MJCF.

The MJCF is the single source of these numbers (robots/<name>/README.md gives their provenance); this module
only resolves them into arrays so that nothing downstream hard-codes a joint count or an index.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

ROBOTS_DIR = Path(__file__).resolve().parents[2] / "robots"
ROBOTS = ("sarcos_master_arm",)


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Robot:
    """What the lab knows of a robot, in controller vector order (SL order: SFE, SAA, HR, EB, WR, WFE, WAA)."""

    name: str
    mjcf_path: Path  # the arm alone (the plant and the controller models load it)
    scene_path: Path  # the arm with floor and lights
    params_dir: Path  # parameter files (params/<set>.txt)
    joint_names: tuple[str, ...]
    q_min: np.ndarray  # (n,) [rad]
    q_max: np.ndarray  # (n,) [rad]
    q_default: np.ndarray  # (n,) [rad] start posture of every task
    q_rest: np.ndarray  # (n,) [rad] q_rest of eq. (9)
    rest_weights: np.ndarray  # (n,) diagonal of K_w in eq. (9)
    torque_limits: np.ndarray  # (n,) [N m] commandable torque
    joint_kp: np.ndarray  # (n,) [N m/rad] SL joint servo K_q,p
    joint_kd: np.ndarray  # (n,) [N m s/rad] SL joint servo K_q,d
    hand_site: str = "hand"
    elbow_body: str = "R_EB"  # its origin is the elbow joint: the point whose motion shows the null space

    @property
    def n(self) -> int:
        return len(self.joint_names)


def load_robot(name: str = "sarcos_master_arm") -> Robot:
    """Load a robot of robots/ by name (once per process: a Robot is frozen, so every caller shares it)."""
    if name not in ROBOTS:
        raise ValueError(f"unknown robot {name!r}; allowed: {', '.join(ROBOTS)}")
    return _load_robot(name)


@lru_cache(maxsize=None)
def _load_robot(name: str) -> Robot:
    folder = ROBOTS_DIR / name
    mjcf = folder / f"{name}.xml"
    m = mujoco.MjModel.from_xml_path(str(mjcf))
    names = tuple(m.joint(j).name for j in range(m.njnt))
    act_joint = [names[m.actuator_trnid[a, 0]] for a in range(m.nu)]
    if act_joint != list(names):
        raise ValueError(f"{mjcf}: actuators must drive the joints in order {names}, got {act_joint}")
    return Robot(
        name=name,
        mjcf_path=mjcf,
        scene_path=folder / "scene.xml",
        params_dir=folder / "params",
        joint_names=names,
        q_min=_frozen(m.jnt_range[:, 0]),
        q_max=_frozen(m.jnt_range[:, 1]),
        q_default=_frozen(m.key("default").qpos),
        q_rest=_frozen(m.key("rest").qpos),
        rest_weights=_frozen(m.numeric("rest_weights").data),
        torque_limits=_frozen(m.actuator_ctrlrange[:, 1]),
        joint_kp=_frozen(m.numeric("joint_kp").data),
        joint_kd=_frozen(m.numeric("joint_kd").data),
    )
