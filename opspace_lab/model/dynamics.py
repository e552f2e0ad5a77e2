"""The controller's rigid-body model (pinocchio), eqs. (1)-(4), loaded from the plant's own MJCF.

A controller never sees MuJoCo: it gets `terms(q, qd)`, the quantities of eq. (1) and of the hand's kinematics
(eqs. (2)-(4)) evaluated on its own model, whose inertial parameters may differ from the plant's:

    "exact"          the plant's own inertials (the same MJCF): the paper's ideal numerical simulation;
    "sl_identified"  SL's identified set, verbatim (physically inconsistent, as Appendix B warns);
    another name     any other set in robots/<robot>/params/ (see `param_sets(robot)`);
    a path           any parameter file in the SL format (opspace_lab.params).

`model_error` > 0 perturbs the set itself, seeded, in its linear parameters (params.perturb: a valid set stays
valid; continuous at 0). `mass_matrix_error` and `gravity_error` are diagnostics: they perturb only the M, or only
the g, that the controller sees (from a perturbed copy of the model); no real model error produces either alone.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import pinocchio as pin
from numba import njit

from .compiled import refresh
from .packed import ANGULAR, LINEAR
from .params import LinkParams, load_params, perturb
from .robot import Robot
from .spatial import quat_from_rotation_into


def param_sets(robot: Robot) -> tuple[str, ...]:
    """The named parameter sets of a robot: "exact" and every params/<name>.txt."""
    return ("exact",) + tuple(sorted(p.stem for p in robot.params_dir.glob("*.txt")))


def resolve_params(robot: Robot, params: str | Path) -> Path | None:
    """The file of a named set or a path; None for "exact"."""
    if params == "exact":
        return None
    if isinstance(params, str) and (robot.params_dir / f"{params}.txt").is_file():
        return robot.params_dir / f"{params}.txt"
    if isinstance(params, (str, Path)) and (Path(params).suffix or Path(params).exists()):
        return Path(params)
    raise ValueError(f"unknown parameter set {params!r}; allowed: {', '.join(param_sets(robot))} or a file path")


def params_file(robot: Robot, params: str | Path) -> Path:
    """The file of a named set or a path, where one is needed (a plant's set, its friction): "exact" names none."""
    path = resolve_params(robot, params)
    if path is None:
        raise ValueError(f"parameter set {params!r} names no file; allowed: {', '.join(param_sets(robot)[1:])} or a "
                         "file path")
    return path


class RigidBodyTerms:
    """Eq. (1) and the hand's kinematics at one state, on the controller's model (world frame, SI units).

    M (n, n) [kg m^2] inertia matrix; h (n,) [N m] C(q, qd) + g(q); J (6, n) hand Jacobian, rows [linear; angular],
    world-aligned at the hand site, eq. (3); dJdq (6,) J-dot q-dot [m/s^2; rad/s^2], eq. (4); p (3,) [m] hand
    position, eq. (2); quat (4,) hand orientation, w x y z; twist (6,) J q-dot = [p-dot; omega]. g (n,) [N m], the
    gravity torques, is computed when first read (no law needs it every step)."""

    __slots__ = ("M", "h", "J", "dJdq", "p", "quat", "twist", "_g", "_gravity")

    def __init__(self, M, h, J, dJdq, p, quat, twist, g=None, gravity=None):
        self.M, self.h, self.J, self.dJdq, self.p, self.quat, self.twist = M, h, J, dJdq, p, quat, twist
        self._g, self._gravity = g, gravity

    @property
    def g(self) -> np.ndarray:
        if self._g is None:
            self._g = self._gravity()
        return self._g


@njit(cache=True, nogil=True, inline="always")
def hand_kinematics_into(J_world, R_joint, p_joint, R_frame, p_frame, J, p, R, quat):
    """The hand's pose and Jacobian from pinocchio's joint placements and world-frame joint Jacobians, into J (6,
    n), p (3,), R (3, 3) and quat (4,): p = p_joint + R_joint p_frame, R = R_joint R_frame (eq. (2); quaternion
    w x y z, w >= 0), and J at the hand, world-aligned (eq. (3)): a column [v_O; omega] of J_world is the twist
    at the world origin, so the hand point moves at v_O + omega x p."""
    n = J_world.shape[1]
    for i in range(3):
        p[i] = p_joint[i] + R_joint[i, 0] * p_frame[0] + R_joint[i, 1] * p_frame[1] + R_joint[i, 2] * p_frame[2]
        for j in range(3):
            R[i, j] = R_joint[i, 0] * R_frame[0, j] + R_joint[i, 1] * R_frame[1, j] + R_joint[i, 2] * R_frame[2, j]
    for j in range(n):
        wx, wy, wz = J_world[3, j], J_world[4, j], J_world[5, j]
        J[0, j] = J_world[0, j] + wy * p[2] - wz * p[1]
        J[1, j] = J_world[1, j] + wz * p[0] - wx * p[2]
        J[2, j] = J_world[2, j] + wx * p[1] - wy * p[0]
        J[3, j], J[4, j], J[5, j] = wx, wy, wz
    quat_from_rotation_into(R, quat)


@njit(cache=True, nogil=True, inline="always")
def hand_terms_into(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, qd, M, h, J, dJdq, p,
                    quat, twist, R, acc):
    """Eq. (1) and eqs. (2)-(4) at the hand, from one pinocchio pass (computeAllTerms), into M (n, n), h (n,),
    J (6, n), dJdq (6,), p (3,), quat (4,), twist (6,) as RigidBodyTerms holds them (R (3, 3) and acc (6,)
    scratch): M (CRBA fills its upper triangle), h = C + g (RNEA's nle), J, p, quat (hand_kinematics_into), the
    twist J q-dot and J-dot q-dot, the hand's classical acceleration at zero q-ddot: with the world-origin
    spatial acceleration [a_O; alpha] = J_world-dot q-dot and velocity [v_O; omega] = J_world q-dot,
    J-dot q-dot = [a_O + alpha x p + omega x p-dot; alpha] (eq. (4))."""
    n = M_upper.shape[0]
    for i in range(n):
        for j in range(n):
            M[i, j] = M_upper[i, j] if j >= i else M_upper[j, i]
        h[i] = nle[i]
    hand_kinematics_into(J_world, R_joint, p_joint, R_frame, p_frame, J, p, R, quat)
    for i in range(6):
        twist[i] = 0.0
        acc[i] = 0.0  # [a_O; alpha]
        for j in range(n):
            twist[i] += J[i, j] * qd[j]
            acc[i] += dJ_world[i, j] * qd[j]
    a, al, v = acc[LINEAR], acc[ANGULAR], twist[LINEAR]  # packed.SPATIAL: [linear; angular]
    wx, wy, wz = twist[3], twist[4], twist[5]  # omega
    dJdq[0] = a[0] + al[1] * p[2] - al[2] * p[1] + wy * v[2] - wz * v[1]
    dJdq[1] = a[1] + al[2] * p[0] - al[0] * p[2] + wz * v[0] - wx * v[2]
    dJdq[2] = a[2] + al[0] * p[1] - al[1] * p[0] + wx * v[1] - wy * v[0]
    dJdq[ANGULAR] = al


@njit(cache=True, nogil=True)
def hand_terms(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, qd):
    """M, h, J, dJdq, p, quat, twist of hand_terms_into, on fresh arrays."""
    n = M_upper.shape[0]
    M, h, J, dJdq, p, quat, twist = (np.empty((n, n)), np.empty(n), np.empty((6, n)), np.empty(6), np.empty(3),
                                     np.empty(4), np.empty(6))
    hand_terms_into(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, qd, M, h, J, dJdq, p, quat,
                    twist, np.empty((3, 3)), np.empty(6))
    return M, h, J, dJdq, p, quat, twist


def _set_inertias(model, params: dict[str, LinkParams]) -> None:
    """Each link's (m, c, I_c) into a pinocchio model's joint inertias."""
    for name, lp in params.items():
        if lp.m == 0 and np.any(lp.mc != 0):
            raise ValueError(f"link {name}: mass 0 with first moment {lp.mc}: give it a mass (any value, if the "
                             "data do not determine it) so that the first moment has a centre of mass")
        inertia = pin.Inertia.Zero()  # the attribute setters take what pin.Inertia(...) would refuse
        inertia.mass, inertia.lever, inertia.inertia = lp.m, lp.c, lp.I_c
        model.inertias[model.getJointId(name)] = inertia


@lru_cache(maxsize=8)
def _parsed_mjcf(path: str) -> pin.Model:
    return pin.buildModelFromMJCF(path)


def _mjcf_model(path: Path) -> pin.Model:
    """A pinocchio model of the MJCF (a copy of the one parsed earlier in this process: its inertias get set)."""
    return _parsed_mjcf(str(path)).copy()


class ControllerModel:
    """A pinocchio model of the robot with a chosen inertial parameter set."""

    def __init__(self, robot: Robot, params: str | Path = "exact", model_error: float = 0.0, seed: int = 0,
                 mass_matrix_error: float = 0.0, gravity_error: float = 0.0):
        self.robot = robot
        self.model = _mjcf_model(robot.mjcf_path)
        if tuple(self.model.names[1:]) != robot.joint_names:
            raise ValueError(f"pinocchio joint order {tuple(self.model.names[1:])} != {robot.joint_names}")
        path = resolve_params(robot, params)
        self.params_name = str(params)
        if path is not None:
            self.set_link_params(load_params(path, robot.joint_names))
        if model_error:
            rng = np.random.default_rng([seed, 7])
            self.set_link_params({name: perturb(lp, model_error, rng) for name, lp in self.link_params().items()})
            self.params_name += f" +{model_error:g} error (seed {seed})"
        self._diag = None  # the diagnostics: a perturbed copy whose M or g replaces the model's own
        if mass_matrix_error or gravity_error:
            if mass_matrix_error and gravity_error:
                raise ValueError("mass_matrix_error and gravity_error are diagnostics of one term each: set one")
            self._diag_M, self._diag_g = mass_matrix_error > 0, gravity_error > 0
            rng = np.random.default_rng([seed, 8])
            e = mass_matrix_error or gravity_error
            self._diag = _mjcf_model(robot.mjcf_path)
            _set_inertias(self._diag, {name: perturb(lp, e, rng) for name, lp in self.link_params().items()})
            self._diag_data = self._diag.createData()
            self.params_name += (f" (diagnostic: only M perturbed by {mass_matrix_error:g})" if self._diag_M
                                 else f" (diagnostic: only g perturbed by {gravity_error:g})")
        self.data = self.model.createData()
        self.frame_id = self.model.getFrameId(robot.hand_site)
        if self.frame_id >= self.model.nframes:
            raise ValueError(f"{robot.mjcf_path}: no frame named {robot.hand_site!r} (the hand site)")
        self.n = self.model.nv
        self._gravity_data = self.model.createData()  # g(q) on demand leaves the step's data untouched
        frame = self.model.frames[self.frame_id]
        joint = self.data.oMi[frame.parentJoint]
        # views of pinocchio's data (its buffers stay in place: each pass overwrites them) and the hand frame's
        # fixed placement on its joint: the arguments of hand_terms and hand_kinematics_into
        self.raw = (self.data.M, self.data.nle, self.data.J, self.data.dJ, joint.rotation, joint.translation,
                    frame.placement.rotation.copy(), frame.placement.translation.copy())
        self.kinematics = (self.data.J, joint.rotation, joint.translation) + self.raw[6:]

    def set_link_params(self, params: dict[str, LinkParams]) -> None:
        """Replace each link's inertia (joint frame = pinocchio joint frame, since every joint sits at its body's
        origin). Any set is taken, physically consistent or not (an OLS estimate need not be: that is the point of
        Appendix B), except a massless link with a first moment, which no (m, c, I_c) form can hold."""
        _set_inertias(self.model, params)

    def link_params(self) -> dict[str, LinkParams]:
        """The model's inertial parameters in SL form (first moments and inertia about the joint origin)."""
        from .params import from_com

        return {
            name: from_com(self.model.inertias[j].mass, self.model.inertias[j].lever, self.model.inertias[j].inertia)
            for j, name in enumerate(self.robot.joint_names, start=1)
        }

    def update(self, q: np.ndarray, qd: np.ndarray) -> None:
        """One pinocchio pass at (q, qd): computeAllTerms (forward kinematics with q-dot and zero q-ddot, the
        joint Jacobians and their time variation, CRBA and RNEA), a diagnostic's M or g written over it in place.
        `raw` then holds, as views of pinocchio's data, what hand_terms reads."""
        pin.computeAllTerms(self.model, self.data, q, qd)
        if self._diag is not None:
            self._diagnostic(q)

    def update_kinematics(self, q: np.ndarray) -> None:
        """Joint placements and Jacobians only (what hand_kinematics_into reads): controller 1's pass."""
        pin.computeJointJacobians(self.model, self.data, q)

    def terms(self, q: np.ndarray, qd: np.ndarray) -> RigidBodyTerms:
        """M, C + g, J, J-dot q-dot and the hand pose at (q, qd), from one pinocchio pass (update). g(q) is
        computed only where it is read."""
        self.update(q, qd)
        M, h, J, dJdq, p, quat, twist = hand_terms(*self.raw, qd)
        q = q.copy()  # for g(q), if it is read
        return RigidBodyTerms(M, h, J, dJdq, p, quat, twist, gravity=lambda: self.gravity(q))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q) [N m] as the controller sees it."""
        if self._diag is not None and self._diag_g:
            return pin.computeGeneralizedGravity(self._diag, self._diag_data, q).copy()
        return pin.computeGeneralizedGravity(self.model, self._gravity_data, q).copy()

    def _diagnostic(self, q) -> None:
        """Only M (mass_matrix_error) or only g (gravity_error) from the perturbed copy, over the pass's own."""
        if self._diag_M:
            self.data.M[:] = pin.crba(self._diag, self._diag_data, q)
            return
        g0 = pin.computeGeneralizedGravity(self.model, self._gravity_data, q).copy()
        self.data.nle[:] = self.data.nle - g0 + pin.computeGeneralizedGravity(self._diag, self._diag_data, q)

    def terms_pass(self):
        """update's pinocchio call for the compiled step to bind once (run.runner): (computeAllTerms, model, data),
        called as f(model, data, q, qd); None with a diagnostic (update then writes its M or g over the pass)."""
        return (pin.computeAllTerms, self.model, self.data) if self._diag is None else None

    def reference_pass(self):
        """Controller 1's two pinocchio calls, for the compiled step to bind once (run.runner): (kinematics, rnea,
        model, data, tau) where kinematics(model, data, q) is update_kinematics and rnea(model, data, q, qd, qdd)
        inverse_dynamics without a diagnostic, leaving its torque in `tau` (pinocchio's data.tau, a view that
        stays in place); rnea and tau None with a diagnostic, whose M or g inverse_dynamics adds."""
        plain = self._diag is None
        return (pin.computeJointJacobians, pin.rnea if plain else None, self.model, self.data,
                self.data.tau if plain else None)

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """M(q) qdd + C(q, qd) + g(q) by Newton-Euler (RNEA), O(n); with a diagnostic, its M or its g."""
        tau = pin.rnea(self.model, self.data, q, qd, qdd).copy()
        if self._diag is None:
            return tau
        if self._diag_M:  # M_diag qdd + C + g = RNEA + (M_diag - M) qdd
            Md = pin.crba(self._diag, self._diag_data, q)
            Mn = pin.crba(self.model, self._gravity_data, q)
            return tau + (np.triu(Md) + np.triu(Md, 1).T - np.triu(Mn) - np.triu(Mn, 1).T) @ qdd
        return tau - pin.computeGeneralizedGravity(self.model, self._gravity_data, q) \
            + pin.computeGeneralizedGravity(self._diag, self._diag_data, q)


def controller_model(robot: Robot, params: str | Path = "exact", model_error: float = 0.0, seed: int = 0,
                     mass_matrix_error: float = 0.0, gravity_error: float = 0.0) -> ControllerModel:
    """The controller's own model of `robot` with the inertial parameters `params` (see the module docstring)."""
    return ControllerModel(robot, params, model_error, seed, mass_matrix_error, gravity_error)


# numba's cache follows the sources these kernels compile in (model.compiled)
refresh(__name__, "opspace_lab.model.packed", "opspace_lab.model.spatial")
