"""The robot description: paths, joint names, limits, postures and the links the lab acts on, read once from the
robot's descriptor (robots/<name>/robot.toml) and its MJCF.

The MJCF is the single source of what it holds (joints, limits, torque limits, keyframes, the servo gains as
numerics); the descriptor names those elements and holds the rest (the hand site, the elbow, the scripted push,
the wrist joints, what each joint does). robots/<name>/README.md gives the provenance of every value. This module
only resolves them into arrays and names, so that nothing downstream hard-codes a joint count, an index or a link.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import mujoco
import numpy as np

ROBOTS_DIR = Path(__file__).resolve().parents[2] / "robots"
DESCRIPTOR = "robot.toml"  # robots/<name>/robot.toml
# Every robot of robots/: the folders with a descriptor.
ROBOTS = tuple(sorted(p.parent.name for p in ROBOTS_DIR.glob(f"*/{DESCRIPTOR}")))

# The descriptor's keys: section -> key -> what its value must be ("str", "names": a list of strings, "vector": 3
# numbers, "table": a table of strings); "" is the top level. All are required; any other key is an error.
SCHEMA: dict[str, dict[str, str]] = {
    "": {"label": "str"},
    "files": {"mjcf": "str", "scene": "str", "params": "str"},
    "mjcf": {"default_posture": "str", "rest_posture": "str", "rest_weights": "str", "joint_kp": "str",
             "joint_kd": "str"},
    "links": {"hand": "str", "elbow": "str"},
    "push": {"body": "str", "point": "vector", "force": "vector"},
    "joints": {"wrist": "names", "motion": "table"},
}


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
    hand_site: str  # the operational point of every task (an MJCF site)
    elbow_body: str  # its origin is the elbow joint: the point whose motion shows the null space
    label: str  # what reports and views call it
    descriptor_path: Path  # robots/<name>/robot.toml
    task_center: np.ndarray  # (3,) [m] the hand at q_default: the centre of every task's pattern
    push_body: str  # the scripted push (plant.presets.PUSH): the body, ...
    push_point: tuple[float, float, float]  # ... the point in its frame [m], ...
    push_force: tuple[float, float, float]  # ... and the force, world frame [N]
    wrist_joints: tuple[str, ...]  # the wrist joints' names (a wrist torque bias acts on them)
    joint_motion: tuple[str, ...]  # (n,) what each joint does

    @property
    def n(self) -> int:
        return len(self.joint_names)

    def joint_index(self, names) -> tuple[int, ...]:
        """The controller vector indices of the joints `names` (ValueError naming one the robot does not have)."""
        out = []
        for name in names:
            if name not in self.joint_names:
                raise ValueError(f"robot {self.name!r} has no joint {name!r}; joints: {', '.join(self.joint_names)}")
            out.append(self.joint_names.index(name))
        return tuple(out)


def load_robot(name: str = "sarcos_master_arm") -> Robot:
    """Load a robot of robots/ by name (once per process: a Robot is frozen, so every caller shares it)."""
    if name not in ROBOTS:
        raise ValueError(f"unknown robot {name!r}; allowed: {', '.join(ROBOTS)}")
    return _load_robot(name)


def read_descriptor(path: str | Path) -> dict:
    """The descriptor at `path`, checked against SCHEMA: ValueError naming a missing key, an unknown one
    ("links.elbw") or a value of the wrong kind. The names in it are checked against the MJCF by load_robot."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ValueError(f"robot descriptor {path}: {err}") from None
    top = {k: v for k, v in data.items() if not isinstance(v, dict)}
    sections = {"": top, **{k: v for k, v in data.items() if isinstance(v, dict)}}
    for section, table in sections.items():
        if section not in SCHEMA:
            raise ValueError(f"robot descriptor {path}: unknown key {section!r}; allowed at the top level: "
                             f"{', '.join([*SCHEMA[''], *(f'[{s}]' for s in SCHEMA if s)])}")
        for key, value in table.items():
            where = f"{section}.{key}" if section else key
            kind = SCHEMA[section].get(key)
            if kind is None:
                raise ValueError(f"robot descriptor {path}: unknown key {where!r}; allowed in "
                                 f"{'[' + section + ']' if section else 'the top level'}: "
                                 f"{', '.join(SCHEMA[section])}")
            if not _is_kind(value, kind):
                raise ValueError(f"robot descriptor {path}: {where} must be {_KINDS[kind]}, got {value!r}")
    for section, keys in SCHEMA.items():
        for key in keys:
            if key not in sections.get(section, {}):
                where = f"{section}.{key}" if section else key
                raise ValueError(f"robot descriptor {path}: missing key {where!r}")
    return data


_KINDS = {"str": "a non-empty string", "names": "a list of names (strings)", "vector": "3 numbers",
          "table": "a table of strings"}


def _is_kind(value, kind: str) -> bool:
    if kind == "str":
        return isinstance(value, str) and bool(value.strip())
    if kind == "names":
        return isinstance(value, list) and all(isinstance(v, str) and v for v in value)
    if kind == "vector":
        return (isinstance(value, list) and len(value) == 3
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in value))
    return isinstance(value, dict) and all(isinstance(v, str) and v for v in value.values())


def _vector3(v) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def _named(m: mujoco.MjModel, kind: str, name: str, key: str, where: Path):
    """m.<kind>(name), or ValueError naming the descriptor's key and what the MJCF lacks."""
    try:
        return getattr(m, kind)(name)
    except KeyError:
        raise ValueError(f"robot descriptor {where}: {key} = {name!r}: the MJCF has no {kind} of that name") from None


@cache
def _load_robot(name: str) -> Robot:
    return robot_from(ROBOTS_DIR / name)


def robot_from(folder: str | Path) -> Robot:
    """The Robot of a folder holding a descriptor (robot.toml) and the files it names, each name checked against
    the MJCF (ValueError naming the descriptor's key). load_robot loads those of robots/ once each."""
    folder = Path(folder)
    name = folder.name
    where = folder / DESCRIPTOR
    desc = read_descriptor(where)
    files, names_in, links, push, joints = (desc[s] for s in ("files", "mjcf", "links", "push", "joints"))
    mjcf = folder / files["mjcf"]
    for key in ("mjcf", "scene", "params"):
        if not (folder / files[key]).exists():
            raise ValueError(f"robot descriptor {where}: files.{key} = {files[key]!r}: no such file or folder")
    m = mujoco.MjModel.from_xml_path(str(mjcf))
    names = tuple(m.joint(j).name for j in range(m.njnt))
    act_joint = [names[m.actuator_trnid[a, 0]] for a in range(m.nu)]
    if act_joint != list(names):
        raise ValueError(f"{mjcf}: actuators must drive the joints in order {names}, got {act_joint}")
    default, rest = (_named(m, "key", names_in[k], f"mjcf.{k}", where) for k in ("default_posture", "rest_posture"))
    numeric = {k: _named(m, "numeric", names_in[k], f"mjcf.{k}", where).data
               for k in ("rest_weights", "joint_kp", "joint_kd")}
    site = _named(m, "site", links["hand"], "links.hand", where)
    for key, body in (("links.elbow", links["elbow"]), ("push.body", push["body"])):
        _named(m, "body", body, key, where)
    for joint in joints["wrist"]:
        if joint not in names:
            raise ValueError(f"robot descriptor {where}: joints.wrist names {joint!r}, not a joint of the MJCF "
                             f"({', '.join(names)})")
    motion = joints["motion"]
    if set(motion) != set(names):
        odd = sorted(set(motion) ^ set(names))
        raise ValueError(f"robot descriptor {where}: joints.motion must name each joint of the MJCF once "
                         f"({', '.join(names)}); wrong: {', '.join(odd)}")
    d = mujoco.MjData(m)
    d.qpos[:] = default.qpos
    mujoco.mj_kinematics(m, d)  # the hand at the default posture: where every task is centred
    return Robot(
        name=name,
        mjcf_path=mjcf,
        scene_path=folder / files["scene"],
        params_dir=folder / files["params"],
        joint_names=names,
        q_min=_frozen(m.jnt_range[:, 0]),
        q_max=_frozen(m.jnt_range[:, 1]),
        q_default=_frozen(default.qpos),
        q_rest=_frozen(rest.qpos),
        rest_weights=_frozen(numeric["rest_weights"]),
        torque_limits=_frozen(m.actuator_ctrlrange[:, 1]),
        joint_kp=_frozen(numeric["joint_kp"]),
        joint_kd=_frozen(numeric["joint_kd"]),
        hand_site=links["hand"],
        elbow_body=links["elbow"],
        label=desc["label"],
        descriptor_path=where,
        task_center=_frozen(d.site_xpos[site.id]),
        push_body=push["body"],
        push_point=_vector3(push["point"]),
        push_force=_vector3(push["force"]),
        wrist_joints=tuple(joints["wrist"]),
        joint_motion=tuple(motion[j] for j in names),
    )
