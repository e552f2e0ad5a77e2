"""What your own law sees and how the lab calls it: `LawState` (the `s` of `command(self, s)`), `Law` (the contract,
documented; subclassing it is optional), and `ExternalController`, the adapter that gives a law (run in a guest
process: control.guest) the built-in controllers' per-step interface (reset(q, qd), command(q, qd, x_d, m, dt)) on
one pinocchio pass of the controller's own model, and checks what it returns."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..model.dynamics import hand_terms
from .guest import GuestFailure, lease
from .kernels import orientation_error
from .law_spec import DEFAULT_GAINS_FROM, LawError, LawSpec
from .registry import make_controller
from .target import A_D, OMEGA_D, OMEGADOT_D, P_D, QUAT_D, V_D

if TYPE_CHECKING:
    from ..model.dynamics import ControllerModel
    from .gains import Gains


class LawState:
    """The state a law is given at each control step, all from the controller's own model (as the paper's
    controllers see it: a model that may be wrong, and the joints as the sensors read them). World frame, SI units,
    n = 7 joints; m = 3 (a position task) or 6 (position and orientation, tasks 7-8).

        t [s] sim time; dt [s] the control period (1/1080 s in `ideal`); m the task's dimension; n = 7
        q (n,) [rad], qd (n,) [rad/s]        the joints as sensed (noise, filter, delay of the preset)
        x (3,) [m], xd (3,) [m/s]            hand position and linear velocity, eq. (2): xd = J[:3] qd
        quat (4,) w x y z, omega (3,) [rad/s] hand orientation and angular velocity (omega = J[3:] qd)
        x_d, xd_d, xdd_d (3,)                the task's desired position [m], velocity [m/s], acceleration [m/s^2]
        quat_d (4,), omega_d, omegadot_d (3,) the desired orientation (w x y z) and its rates; None when m = 3
        e_o (3,)                              eq. (72)'s orientation error of quat against quat_d (zeros when m = 3);
                                              eq. (78) feeds back -Ko e_o
        J (6, n)                              the hand Jacobian, rows [linear; angular], eq. (3); a position task
                                              uses J[:m]
        Jdot_qd (6,) [m/s^2; rad/s^2]         J-dot q-dot, eq. (4)
        M (n, n) [kg m^2], h (n,) [N m]       eq. (1)'s inertia matrix and C(q, qd) + g(q)
        g (n,) [N m]                          the gravity torques g(q)
        gains                                 the Gains' fields: Kp, Kd, Ko, Ka (3,), Kqp, Kqd, Kw, q_rest, KN
                                              (n,), alpha: Section 6.1's for the class's `gains_from` controller,
                                              with the live lab's sliders applied (a plain namespace in the guest)
        null_cost_grad (n,) [rad]             eq. (9)'s gradient, K_w (q - q_rest)

    Every array is the law's own (a fresh copy each step): keep or change it as you like. The law runs in a guest
    process (control.guest), where `s` is a plain namespace with these attributes, made from the lab's LawState."""

    __slots__ = ("t", "dt", "m", "n", "q", "qd", "x", "xd", "quat", "omega", "x_d", "xd_d", "xdd_d", "quat_d",
                 "omega_d", "omegadot_d", "e_o", "J", "Jdot_qd", "M", "h", "gains", "null_cost_grad", "_g",
                 "_model")

    t: float
    dt: float
    m: int
    n: int
    q: np.ndarray
    qd: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    quat: np.ndarray
    omega: np.ndarray
    x_d: np.ndarray
    xd_d: np.ndarray
    xdd_d: np.ndarray
    quat_d: np.ndarray | None
    omega_d: np.ndarray | None
    omegadot_d: np.ndarray | None
    e_o: np.ndarray
    J: np.ndarray
    Jdot_qd: np.ndarray
    M: np.ndarray
    h: np.ndarray
    gains: Gains
    null_cost_grad: np.ndarray
    _g: np.ndarray | None
    _model: ControllerModel

    @property
    def g(self) -> np.ndarray:
        if self._g is None:
            self._g = self._model.gravity(self.q)
        return self._g

    def __repr__(self) -> str:
        return f"LawState(t={self.t:.4f} s, m={self.m}, q={np.round(self.q, 4).tolist()})"


class Law:
    """The own-controller contract (docs/own-controller.md). A class in a Python file, named on the command line
    as `--law FILE.py:ClassName`, built without arguments, with:

        command(self, s) -> tau    the joint torques [N m]: 7 finite numbers (a list or an array of shape (7,)),
                                   from s, a LawState, once per control step
        reset(self, s)             optional: called with the state the law starts from, just before its first
                                   command (at the start of a run, a fork, or a switch in the live lab): start
                                   any internal reference, filter or integrator there, for a bumpless start

    and the optional class attributes

        gains_from = 5             the built-in controller (1-8) whose Section 6.1 gains s.gains holds
        null_space = None          the null-space property it claims, which `opspace-lab check-law` measures:
                                   "projected" (eq. (46)'s (I - J^+ J) projection: no task force, eq. (48)'s
                                   interference allowed and reported) or "consistent" (dynamically consistent,
                                   eqs. (55), (60), (64): no task acceleration)

    Plain numpy is enough; subclassing this class is optional (the lab only calls the methods). A law that raises
    or returns a NaN stops its run with a message naming the control step and the value."""

    gains_from = DEFAULT_GAINS_FROM
    null_space = None

    def reset(self, s: LawState) -> None:
        pass

    def command(self, s: LawState):
        raise NotImplementedError("a law's command(self, s) returns its 7 joint torques [N m]")


class ExternalController:
    """A law from a file, with the Controller interface the Runner steps: `reset(q, qd)` marks a start (the law's
    own reset(s) runs at the next command, with that step's state and target), `command(q, qd, x_d, m, dt)` builds
    the LawState from one pinocchio pass (ControllerModel.update + hand_terms, as the built-in laws read it) and
    hands it to the law's guest (control.guest: its own process, a deadline per step), then checks the torque
    (LawError naming the step and the value; GuestFailure where the guest was late, exited or was killed)."""

    number = None  # not one of the paper's eight
    WINDOW = 540  # control steps over which `took` sums the law's own time in its guest (0.5 s at 1080 Hz)

    def __init__(self, spec: LawSpec, model, gains, clock=None):
        self.guest = lease(spec, model.n)
        self.info = self.guest.ready()  # its load: LawError naming what stopped it
        self.spec, self.model, self.gains, self.clock, self.n = spec, model, gains, clock, model.n
        self._fresh, self.steps = True, 0
        self._wall = np.zeros(self.WINDOW)  # [s] the law's own time in the guest, each of the last WINDOW steps
        self.took = 0.0  # [s] their sum

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        self._fresh, self.steps = True, 0

    def state(self, q, qd, x_d, m: int, dt: float) -> LawState:
        """The law's `s` at this step (one pinocchio pass of the controller's model)."""
        model, gains = self.model, self.gains
        s = LawState()
        s.q, s.qd = np.array(q, dtype=float), np.array(qd, dtype=float)
        model.update(s.q, s.qd)
        s.M, s.h, s.J, s.Jdot_qd, s.x, s.quat, twist = hand_terms(*model.raw, s.qd)
        s.xd, s.omega = twist[:3], twist[3:]
        s.t = self.clock() if self.clock is not None else self.steps * dt
        s.dt, s.m, s.n, s.gains, s._g, s._model = dt, m, self.n, gains, None, model
        target = np.array(x_d, dtype=float)
        s.x_d, s.xd_d, s.xdd_d = target[P_D], target[V_D], target[A_D]
        if m == 6:
            s.quat_d, s.omega_d, s.omegadot_d = target[QUAT_D], target[OMEGA_D], target[OMEGADOT_D]
            s.e_o = orientation_error(s.quat_d, s.quat)  # eq. (72)
        else:
            s.quat_d = s.omega_d = s.omegadot_d = None
            s.e_o = np.zeros(3)
        s.null_cost_grad = gains.Kw * (s.q - gains.q_rest)  # eq. (9)
        return s

    def command(self, q, qd, x_d, m: int, dt: float) -> np.ndarray:
        s = self.state(q, qd, x_d, m, dt)
        return self.call(s)

    def call(self, s: LawState) -> np.ndarray:
        """The law's reset (at a start) and command on `s` in its guest, its torque checked."""
        where = f"at control step {self.steps} (t = {s.t:.4f} s)"
        s.g  # noqa: B018 (computed here: the guest has no model to compute it from)
        tau = self.guest.command(s, self._fresh, where)
        i, elapsed = self.steps % self.WINDOW, self.guest.own  # the law's own time: not the machine's delays
        self.took += elapsed - self._wall[i]
        self._wall[i] = elapsed
        self._fresh = False
        self.steps += 1
        return checked_torque(tau, self.n, f"{self.spec.class_name}.command", where)

    def give_up(self, why: str) -> GuestFailure:
        """The lab stops waiting for this law (too slow for real time): its guest failed, with `why`."""
        self.guest.failed = failed = GuestFailure(f"{self.spec.class_name} {why}")
        self.guest.close()
        return failed

    def close(self) -> None:
        self.guest.close()


def checked_torque(out, n: int, who: str, where: str) -> np.ndarray:
    """`out` as a float array of shape (n,) with finite entries, or LawError naming the shape or the value."""
    try:
        tau = np.array(out, dtype=float)
    except (TypeError, ValueError):
        raise LawError(f"{who} returned {type(out).__name__} {str(out)[:60]!r} {where}: a torque is {n} numbers "
                       "[N m], one per joint") from None
    if tau.shape != (n,):
        raise LawError(f"{who} returned shape {tau.shape} {where}: a torque is {n} numbers [N m], one per joint "
                       f"(shape ({n},))")
    bad = np.flatnonzero(~np.isfinite(tau))
    if len(bad):
        raise LawError(f"{who} returned tau[{bad[0]}] = {tau[bad[0]]} {where}: every torque must be finite "
                       f"(tau = {np.array2string(tau, precision=3)})")
    return tau


def build_controller(key, model, gains, derivative_cutoff=None, anchored_reference=False, clock=None):
    """A built-in controller (registry.make_controller) or, for a LawSpec, the adapter that runs the law on the
    same pinocchio pass of `model`; clock() -> sim time [s] for the law's s.t."""
    if isinstance(key, LawSpec):
        return ExternalController(key, model, gains, clock)
    return make_controller(key, model, gains, derivative_cutoff, anchored_reference)


def first_call(spec: LawSpec, model) -> None:
    """A law's load ends with one call of its reset and command, in its guest, at the arm's default posture at rest
    with the target at the hand (the start of every run): a law that hangs, exits, raises or returns a wrong torque
    there is a LawError naming it before anything runs (the command line's exit 2)."""
    from .external import gains_for

    q, qd = model.robot.q_default, np.zeros(model.n)
    x_d = np.concatenate([model.terms(q, qd).p, np.zeros(6), [1.0, 0.0, 0.0, 0.0], np.zeros(6)])
    ctrl = ExternalController(spec, model, gains_for(spec, "high", model.robot))
    try:
        ctrl.command(q, qd, x_d, 3, 1.0 / 1080.0)
    except LawError as err:
        raise LawError(f"{spec}: its first call failed: {err}") from None
    finally:
        ctrl.close()
