"""A family of plants: SL's own identifications of the one arm as the robot's unknown truth (Sections 6.2 and 7:
the controllers that use the inertia matrix "degrade rapidly in the face of modeling errors").

SL kept five identifications of the Sarcos Master arm (robots/sarcos_master_arm/params/, README there): the one
its controllers used (`sl_identified`, Jan 2012 "works the best", raw), and four others. A family preset
(`Preset.plant_members` not empty) keeps the controller's model at its `model_params` and builds the plant, per
seed s, from two draws:

    member           plant_members[s % K] (any K consecutive seeds draw each member once), unless the preset
                     pins one (`Preset.plant_params`; `pin`)
    unknown physics  the plant moves from its member by lambda = `Preset.unknown_physics` toward a point of the
                     convex hull of all the physically constrained identifications (`hull`: the model's set and
                     the members), with weights w ~ Dirichlet(1, ..., 1) drawn from the seed:

                         theta = (1 - lambda) theta_member + lambda sum_k w_k theta_k

where theta is each link's linear parameter vector of eq. (80) (m, m c, I_o about the joint origin) of the set's
physically valid version (`valid_set`: params.make_physically_valid, the plant's projection everywhere in the lab,
but keeping the first moment of a massless shoulder link, which that one drops). The valid
bodies form a convex set in theta (the pseudo-inertia [[Sigma_o, m c], [(m c)^T, m]], Sigma_o = tr(I_o)/2 E - I_o,
is linear in theta and positive semi-definite exactly for a valid body), so every draw is a valid body, and its
M(q) and g(q) are the same combination of the sets' own (both are linear in theta). The draws use their own
random stream, rng([seed, FAMILY_STREAM]), apart from the sensor noise's (rng(seed)) and model_error's.
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np

from ..model.dynamics import params_file, resolve_params
from ..model.params import LinkParams, load_params, make_physically_valid_keeping_first_moment
from ..model.robot import Robot
from .presets import Preset

FAMILY_STREAM = 9  # the family's random stream: rng([seed, 9]) (sensing uses rng(seed), model_error [seed, 7])


def is_family(preset: Preset) -> bool:
    return bool(preset.plant_members)


def member(preset: Preset, seed: int) -> str:
    """The plant member of `seed`: the pinned one, else plant_members[seed % K]."""
    if not is_family(preset):
        raise ValueError(f"preset {preset.name!r} is not a family of plants (it has no plant_members)")
    return preset.plant_params or preset.plant_members[int(seed) % len(preset.plant_members)]


def hull(preset: Preset) -> tuple[str, ...]:
    """The identifications whose convex hull the unknown physics draws from: the model's set and the members."""
    return tuple(dict.fromkeys((preset.model_params, *preset.plant_members)))


def weights(preset: Preset, seed: int) -> np.ndarray:
    """(len(hull),) Dirichlet(1, ..., 1) weights of the seed's point of the hull (sum 1)."""
    return np.random.default_rng([int(seed), FAMILY_STREAM]).dirichlet(np.ones(len(hull(preset))))


def coefficients(preset: Preset, seed: int) -> dict[str, float]:
    """set name -> its coefficient in the seed's plant (non-negative, sum 1)."""
    lam = preset.unknown_physics
    coef = {name: lam * float(w) for name, w in zip(hull(preset), weights(preset, seed))}
    coef[member(preset, seed)] += 1.0 - lam
    return coef


def draw(preset: Preset, seed: int) -> dict:
    """What the seed drew (for tables and recordings): member, lambda, the hull's weights."""
    return {"member": member(preset, seed), "unknown_physics": preset.unknown_physics,
            "weights": {n: float(w) for n, w in zip(hull(preset), weights(preset, seed))}}


@lru_cache(maxsize=32)
def _valid_set(path: str, joints: tuple[str, ...], fixed: frozenset) -> tuple[tuple[str, LinkParams], ...]:
    out = []
    for name, lp in load_params(path, joints).items():
        if lp.m <= 0 and np.any(lp.mc) and name not in fixed:
            raise ValueError(f"{path}: link {name} is massless with a first moment, and its origin moves: no mass "
                             "can be given to it without changing the torques")
        out.append((name, make_physically_valid_keeping_first_moment(lp)))
    return tuple(out)


@lru_cache(maxsize=4)
def fixed_origin_links(mjcf_path: str, joints: tuple[str, ...]) -> frozenset:
    """The links whose joint origin stays put in the world at every posture (the shoulder's R_SFE and R_SAA)."""
    import mujoco

    model = mujoco.MjModel.from_xml_path(mjcf_path)
    data = mujoco.MjData(model)
    ids = [model.body(j).id for j in joints]
    rng = np.random.default_rng(0)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    xpos = []
    for _ in range(5):
        data.qpos[:] = rng.uniform(lo, hi)
        mujoco.mj_kinematics(model, data)
        xpos.append(data.xpos[ids].copy())
    spread = np.ptp(np.array(xpos), axis=0).max(axis=1)  # (links,)
    return frozenset(j for j, s in zip(joints, spread) if s < 1e-12)


def valid_set(robot: Robot, name: str) -> dict[str, LinkParams]:
    """The physically valid version of a named set as a family's plant gets it: per link
    params.make_physically_valid_keeping_first_moment (the first moment of a massless link kept, which only a link
    turning about a fixed point allows: checked)."""
    fixed = fixed_origin_links(str(robot.mjcf_path), robot.joint_names)
    return dict(_valid_set(str(resolve_params(robot, name)), robot.joint_names, fixed))


def mix(sets: dict[str, dict[str, LinkParams]], coef: dict[str, float]) -> dict[str, LinkParams]:
    """sum_k coef_k theta_k per link, in the linear parameters (m, m c, I_o); friction from the first set (the
    plant's friction is Preset.plant_friction's, not these)."""
    first = next(iter(sets.values()))
    out = {}
    for link in first:
        m = sum(c * sets[k][link].m for k, c in coef.items())
        mc = sum(c * sets[k][link].mc for k, c in coef.items())
        I_o = sum(c * sets[k][link].I_o for k, c in coef.items())
        out[link] = LinkParams(float(m), np.asarray(mc, float), np.asarray(I_o, float), first[link].viscous,
                               first[link].coulomb)
    return out


def plant_params(robot: Robot, preset: Preset, seed: int = 0) -> dict[str, LinkParams] | None:
    """The link parameters the plant of `preset` gets at `seed` (None: the MJCF's own inertials). A preset that is
    not a family: its plant_params set as it is (the Simulation makes it valid); a family: the seed's draw."""
    if not is_family(preset):
        return load_params(params_file(robot, preset.plant_params), robot.joint_names) \
            if preset.plant_params else None
    check_family(robot, preset)
    coef = coefficients(preset, seed)
    return mix({name: valid_set(robot, name) for name in coef}, coef)


MAX_COM_INERTIA_DEFECT = 1e-4  # [kg m^2] how far below zero a member's COM inertia may be (rounding in SL's file)


@lru_cache(maxsize=32)
def _member_problems(path: str, joints: tuple[str, ...]) -> tuple[str, ...]:
    problems = []
    for name, lp in load_params(path, joints).items():
        if lp.viscous < 0:
            problems.append(f"link {name}: viscous friction {lp.viscous:g} N m s/rad is negative")
        if lp.m > 0:
            eig = float(np.linalg.eigvalsh(0.5 * (lp.I_c + lp.I_c.T)).min())
            if eig < -MAX_COM_INERTIA_DEFECT:
                problems.append(f"link {name}: inertia about the COM has the eigenvalue {eig:.3g} kg m^2")
    return tuple(problems)


def check_family(robot: Robot, preset: Preset) -> None:
    """A family's members must be physically constrained identifications (as SL's own, up to the rounding of its
    file: a massless link, a COM inertia at most MAX_COM_INERTIA_DEFECT below zero); a set like SL's
    unconstrained one (negative viscous friction, COM inertias of -27 kg m^2) is refused, naming its problems."""
    lam = preset.unknown_physics
    if not (np.isfinite(lam) and 0.0 <= lam <= 1.0):
        raise ValueError(f"preset {preset.name!r}: unknown_physics must be in [0, 1], got {lam!r}")
    for name in hull(preset):
        problems = _member_problems(str(resolve_params(robot, name)), robot.joint_names)
        if problems:
            raise ValueError(f"preset {preset.name!r}: set {name!r} is not a physically constrained "
                             f"identification: {'; '.join(problems[:2])}")


def pin(preset: Preset, name: str) -> Preset:
    """The family with its plant member pinned to `name` (the unknown physics is still the seed's)."""
    if not is_family(preset):
        raise ValueError(f"--plant pins a member of a family of plants; preset {preset.name!r} is not one "
                         f"(families: {', '.join(families()) or 'none'})")
    if name not in preset.plant_members:
        raise ValueError(f"unknown plant member {name!r} of preset {preset.name!r}; allowed: "
                         f"{', '.join(preset.plant_members)}")
    return replace(preset, name=f"{preset.name}_{name.removeprefix('sl_')}", plant_params=name)


def families() -> tuple[str, ...]:
    from .presets import PRESETS

    return tuple(n for n, p in PRESETS.items() if is_family(p))
