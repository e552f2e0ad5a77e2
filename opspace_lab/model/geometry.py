"""The arm's visual geometry, read from the MJCF once: what the 3D views (rerun, viser) draw for each body."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

KINDS = {
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
}


@dataclass(frozen=True, eq=False)
class VisualGeom:
    """One primitive in its body's frame. size: capsule/cylinder (radius, half-length along local z), box
    (half-sizes), sphere (radius,)."""

    body: str  # "world" for the base
    kind: str  # "capsule", "cylinder", "box", "sphere"
    size: np.ndarray
    pos: np.ndarray  # (3,) [m] in the body frame
    quat: np.ndarray  # (4,) w x y z, in the body frame
    rgba: np.ndarray  # (4,)


def visual_geoms(model: mujoco.MjModel) -> list[VisualGeom]:
    """Every capsule, cylinder, box or sphere of the model except planes (the floor is drawn by each viewer)."""
    out = []
    for g in range(model.ngeom):
        kind = KINDS.get(int(model.geom_type[g]))
        if kind is None:
            continue
        body = model.body(model.geom_bodyid[g]).name
        n = {"capsule": 2, "cylinder": 2, "box": 3, "sphere": 1}[kind]
        mat = model.geom_matid[g]
        rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
        out.append(VisualGeom(body or "world", kind, model.geom_size[g, :n].copy(), model.geom_pos[g].copy(),
                              model.geom_quat[g].copy(), np.array(rgba, dtype=float)))
    return out


def arm_bodies(model: mujoco.MjModel) -> list[str]:
    """Names of the moving bodies (those with a joint), in tree order."""
    return [model.body(b).name for b in range(1, model.nbody) if model.body_jntnum[b] > 0]
