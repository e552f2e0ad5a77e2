"""The arm's visual geoms as triangle meshes (pure functions): what viser draws for each body."""

from __future__ import annotations

import numpy as np

from ..model.geometry import VisualGeom


def _rot(quat_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = quat_wxyz
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def lathe(profile: np.ndarray, segments: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A solid of revolution about z from a profile of (radius, z) points, bottom to top; closed at both ends
    by the profile's own end radii (use radius 0 there for a closed shape)."""
    ang = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    verts = np.concatenate([np.column_stack([r * ring, np.full(segments, z)]) for r, z in profile])
    faces = []
    for i in range(len(profile) - 1):
        a, b = i * segments, (i + 1) * segments
        for j in range(segments):
            j2 = (j + 1) % segments
            faces += [[a + j, a + j2, b + j2], [a + j, b + j2, b + j]]
    # caps
    bottom, top = len(verts), len(verts) + 1
    verts = np.vstack([verts, [0, 0, profile[0][1]], [0, 0, profile[-1][1]]])
    last = (len(profile) - 1) * segments
    for j in range(segments):
        j2 = (j + 1) % segments
        faces += [[bottom, j2, j], [top, last + j, last + j2]]
    return verts, np.array(faces, dtype=np.int32)


def sphere(radius: float) -> tuple[np.ndarray, np.ndarray]:
    """A sphere about the origin (lathe of a half circle)."""
    th = np.linspace(-np.pi / 2, np.pi / 2, 10)[1:-1]
    return lathe(np.column_stack([radius * np.cos(th), radius * np.sin(th)]))


def cylinder(radius: float, half_length: float, sharp: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A cylinder about z, centred. sharp: each rim's ring twice (one for the cap, one for the side), so that the
    side's vertex normals are not averaged with the caps' (a cup; the links keep their softer look)."""
    r, h = radius, half_length
    if not sharp:
        return lathe(np.array([[r, -h], [r, h]]))
    return lathe(np.array([[0.0, -h], [r, -h], [r, -h], [r, h], [r, h], [0.0, h]]))


def primitive(g: VisualGeom) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (in the geom's own frame) and faces of one geom."""
    if g.kind == "box":
        hx, hy, hz = g.size
        v = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], dtype=np.int32)
        return v.astype(float), f
    if g.kind == "cylinder":
        return cylinder(*g.size)
    if g.kind == "sphere":
        return sphere(g.size[0])
    if g.kind == "capsule":
        r, h = g.size
        th = np.linspace(0, np.pi / 2, 6)
        lower = np.column_stack([r * np.sin(th), -h - r * np.cos(th)])[1:]
        upper = np.column_stack([r * np.cos(th), h + r * np.sin(th)])[:-1]
        return lathe(np.vstack([lower, upper]))
    raise ValueError(f"no mesh for geom kind {g.kind!r}")


def body_mesh(geoms: list[VisualGeom]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All geoms of one body merged in the body's frame: vertices (V, 3), faces (F, 3), mean color (3,) 0-255."""
    verts, faces, n = [], [], 0
    for g in geoms:
        v, f = primitive(g)
        verts.append(v @ _rot(g.quat).T + g.pos)
        faces.append(f + n)
        n += len(v)
    color = np.mean([g.rgba[:3] for g in geoms], axis=0) * 255
    return np.vstack(verts), np.vstack(faces), color.astype(np.uint8)
