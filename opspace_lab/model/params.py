"""Inertial parameter sets of the arm: SL's file format, COM form and physical validity.

SL (and the paper's Appendix B, eq. (80)) parameterise each link in its joint frame by

    m, m c (first moment), I_o (inertia tensor about the JOINT ORIGIN), viscous friction,

which is linear in the regressor. Rigid-body libraries want the COM form (m, c, I_c) with the parallel-axis
theorem I_o = I_c + m (|c|^2 E - c c^T). A set is *physically valid* when m > 0 and the COM inertia is the
inertia of some mass distribution: its second-moment matrix Sigma = tr(I_c)/2 E - I_c is positive
semi-definite (equivalently I_c is PD and satisfies the triangle inequalities A + B >= C that MuJoCo checks).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

FIELDS = ("m", "mcx", "mcy", "mcz", "i11", "i12", "i13", "i22", "i23", "i33", "viscous")
OPTIONAL = ("coulomb",)  # a 12th column: Coulomb friction [N m], as tanh(10 qd) * coulomb (SL's model)
MIN_MASS = 1e-3  # [kg] what a zero-mass link of a regrouped estimate is given to become a body
MIN_SIGMA_EIG = 1e-6  # [kg m^2] smallest eigenvalue of the second-moment matrix after projection


@dataclass(frozen=True)
class LinkParams:
    """One link's parameters in its joint frame (the MJCF body frame of that joint)."""

    m: float  # [kg]
    mc: np.ndarray  # (3,) [kg m] first moment
    I_o: np.ndarray  # (3, 3) [kg m^2] inertia about the joint origin
    viscous: float = 0.0  # [N m s/rad]
    coulomb: float = 0.0  # [N m]

    @property
    def c(self) -> np.ndarray:
        """COM in the joint frame [m]; a massless link has its COM at the origin."""
        return self.mc / self.m if self.m > 0 else np.zeros(3)

    @property
    def I_c(self) -> np.ndarray:
        """Inertia about the COM, by the parallel-axis theorem: I_c = I_o - m (|c|^2 E - c c^T)."""
        c = self.c
        return self.I_o - self.m * (c @ c * np.eye(3) - np.outer(c, c))

    def is_physically_valid(self, tol: float = 0.0) -> bool:
        """m > 0 and Sigma = tr(I_c)/2 E - I_c is PSD (the density exists)."""
        if not self.m > 0:
            return False
        return bool(np.linalg.eigvalsh(second_moment(self.I_c)).min() >= -tol)


def second_moment(I_c: np.ndarray) -> np.ndarray:
    """Sigma = int r r^T dm = tr(I)/2 E - I: the inverse of I = tr(Sigma) E - Sigma."""
    return 0.5 * np.trace(I_c) * np.eye(3) - I_c


def from_com(m: float, c: np.ndarray, I_c: np.ndarray, viscous: float = 0.0, coulomb: float = 0.0) -> LinkParams:
    """COM form -> joint-frame form (parallel-axis theorem)."""
    c = np.asarray(c, float)
    I_o = np.asarray(I_c, float) + m * (c @ c * np.eye(3) - np.outer(c, c))
    return LinkParams(float(m), m * c, I_o, float(viscous), float(coulomb))


def make_physically_valid(p: LinkParams) -> LinkParams:
    """Closest valid link that keeps the mass and the COM (hence the gravity torques).

    A massless link gets MIN_MASS at its joint origin; the COM inertia is projected onto the valid set by clipping
    the eigenvalues of Sigma at MIN_SIGMA_EIG and mapping back with I = tr(Sigma) E - Sigma.
    """
    m = p.m if p.m > 0 else MIN_MASS
    c = p.c
    w, V = np.linalg.eigh(second_moment(p.I_c))
    sigma = (V * np.maximum(w, MIN_SIGMA_EIG)) @ V.T
    I_c = np.trace(sigma) * np.eye(3) - sigma
    return from_com(m, c, 0.5 * (I_c + I_c.T), p.viscous, p.coulomb)


def make_physically_valid_keeping_first_moment(p: LinkParams) -> LinkParams:
    """make_physically_valid, except that a massless link with a first moment h != 0 keeps h.

    SL's regrouped estimates leave R_SFE and R_SAA massless with first moments of up to 0.7 kg m (Oct 2011 matlab);
    make_physically_valid puts 1 g at the joint origin and so drops h, which changes that set's R_SAA gravity torque
    by 3.6 N m at the default posture. Here the inertia about the origin I_o is projected as make_physically_valid
    projects it (its second moment Sigma_o = tr(I_o)/2 E - I_o with eigenvalues clipped at MIN_SIGMA_EIG), and the link
    gets the mass m = max(MIN_MASS, 2 h^T Sigma_o^-1 h) at c = h / m, which makes the pseudo-inertia
    [[Sigma_o, h], [h^T, m]] positive definite (the COM's second moment Sigma_o - h h^T / m keeps at least half of
    Sigma_o in every direction of Sigma_o's metric). The mass can be large (a near-flat Sigma_o): it never acts
    where the link's origin is a fixed point, as both shoulder links' is (plant.family checks it), since a body
    turning about a fixed point moves by h and I_o alone."""
    if p.m > 0 or not np.any(p.mc):
        return make_physically_valid(p)
    w, V = np.linalg.eigh(second_moment(0.5 * (p.I_o + p.I_o.T)))
    sigma_o = (V * np.maximum(w, MIN_SIGMA_EIG)) @ V.T
    h = p.mc
    m = max(MIN_MASS, 2.0 * float(h @ np.linalg.solve(sigma_o, h)))
    sigma_c = sigma_o - np.outer(h, h) / m
    return make_physically_valid(from_com(m, h / m, np.trace(sigma_c) * np.eye(3) - sigma_c, p.viscous, p.coulomb))


def perturb(p: LinkParams, eps: float, rng: np.random.Generator, tries: int = 20) -> LinkParams:
    """The link with a relative error of size eps in its linear parameters (m, m c, I_o about the joint origin,
    the identified quantities of eq. (80)): m (1 + eps xi), m c + eps |m c| / sqrt(3) xi, each entry of I_o
    scaled by (1 + eps xi) (symmetrically), xi ~ N(0, 1); friction unchanged. Continuous at eps = 0.

    A physically valid p stays valid: a draw that is not is drawn again (at most `tries` times), and then the
    error is halved until it is (near eps = 0 every draw is valid, so this changes nothing there). A set that is
    not valid to begin with (SL's raw identification) is perturbed as it is: the error is the knob's, not a
    projection's."""
    valid = p.is_physically_valid()
    for attempt in range(tries + 30):
        scale = eps if attempt < tries else eps * 0.5 ** (attempt - tries + 1)
        xi = rng.standard_normal(10)
        m = p.m * (1.0 + scale * xi[0])
        mc = p.mc + scale * np.linalg.norm(p.mc) / np.sqrt(3.0) * xi[1:4]
        E = np.zeros((3, 3))
        E[np.triu_indices(3)] = xi[4:10]
        E = E + np.triu(E, 1).T
        out = LinkParams(float(m), mc, p.I_o * (1.0 + scale * E), p.viscous, p.coulomb)
        if not valid or out.is_physically_valid():
            return out
    return p


MAX_FILE_BYTES = 100_000  # a parameter file is 7 rows of numbers


def load_params(path: str | Path, joint_names: tuple[str, ...]) -> dict[str, LinkParams]:
    """Read an SL-style parameter file: one row per joint `name m mcx mcy mcz i11 i12 i13 i22 i23 i33 viscous`.

    Lines starting with '#' are comments. Every joint in `joint_names` must have exactly one row.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"parameter file {str(path)!r} does not exist; give 'exact', 'sl_identified' or a file path")
    if path.stat().st_size > MAX_FILE_BYTES:
        raise ValueError(f"parameter file {str(path)!r} is {path.stat().st_size / 1e6:.1f} MB; a parameter set is "
                         f"a few hundred bytes (at most {MAX_FILE_BYTES // 1000} kB taken)")
    try:
        text = path.read_text(encoding="utf-8")
    except (UnicodeDecodeError, OSError) as err:
        raise ValueError(f"parameter file {str(path)!r} is not a readable text file ({type(err).__name__})") from None
    rows: dict[str, LinkParams] = {}
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, *vals = line.split()
        if name not in joint_names:
            raise ValueError(f"{path.name}:{lineno}: unknown joint {name!r}; allowed: {', '.join(joint_names)}")
        if len(vals) not in (len(FIELDS), len(FIELDS) + len(OPTIONAL)):
            raise ValueError(
                f"{path.name}:{lineno}: joint {name} has {len(vals)} values, expected {len(FIELDS)}: "
                f"{' '.join(FIELDS)} (and optionally {' '.join(OPTIONAL)})"
            )
        try:
            v = np.array([float(x) for x in vals])
        except ValueError as err:
            raise ValueError(f"{path.name}:{lineno}: joint {name}: {err}") from None
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{path.name}:{lineno}: joint {name} has non-finite values")
        if name in rows:
            raise ValueError(f"{path.name}:{lineno}: joint {name} appears twice")
        i11, i12, i13, i22, i23, i33 = v[4:10]
        I_o = np.array([[i11, i12, i13], [i12, i22, i23], [i13, i23, i33]])
        rows[name] = LinkParams(float(v[0]), v[1:4].copy(), I_o, float(v[10]), float(v[11]) if len(v) > 11 else 0.0)
    missing = [n for n in joint_names if n not in rows]
    if missing:
        raise ValueError(f"{path.name}: missing rows for joints {', '.join(missing)} "
                         f"(every joint needs {' '.join(FIELDS)})")
    return {n: rows[n] for n in joint_names}


def physical_problems(params: dict[str, LinkParams]) -> list[str]:
    """What makes a set physically inconsistent in the paper's sense (Appendix B): per link, a mass that is not
    positive, a COM inertia I_c that is not positive definite, or negative viscous friction. Empty: consistent."""
    problems = []
    for name, lp in params.items():
        if not lp.m > 0:
            problems.append(f"link {name}: mass {lp.m:g} kg is not positive")
            continue
        eig = np.linalg.eigvalsh(0.5 * (lp.I_c + lp.I_c.T)).min()
        if not eig > 0:
            problems.append(f"link {name}: inertia about the COM is not positive definite (smallest eigenvalue "
                            f"{eig:.3g} kg m^2)")
        if lp.viscous < 0:
            problems.append(f"link {name}: viscous friction {lp.viscous:g} N m s/rad is negative")
    return problems


def save_params(path: str | Path, params: dict[str, LinkParams], header: str = "") -> None:
    """Write a set in the format `load_params` reads."""
    lines = [f"# {h}" for h in header.splitlines()] + ["# name " + " ".join(FIELDS + OPTIONAL)]
    for name, p in params.items():
        I_o = p.I_o
        vals = [p.m, *p.mc, I_o[0, 0], I_o[0, 1], I_o[0, 2], I_o[1, 1], I_o[1, 2], I_o[2, 2], p.viscous, p.coulomb]
        lines.append(name + " " + " ".join(f"{x: .9e}" for x in vals))
    Path(path).write_text("\n".join(lines) + "\n")
