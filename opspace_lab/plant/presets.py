"""What makes the simulated arm "real": the plant presets and their effects (Sections 5, 6.2 and 7).

The paper's controllers, all equal in its simulator, separated on the robot because of model error, noisy
numerical derivatives and actuator dynamics. A `Preset` fixes each of those effects from a documented source
(docs/results.md, "Presets"); the knobs (knobs.Knobs: model_error, payload, control_rate, sensor_noise, the torque
errors and the diagnostics) change one on top, checked here (`Preset.with_knobs`, their one validator).

    sensing.py    q + noise -> 2nd-order Butterworth (SL's SensorFilter.cf: 4 % of Nyquist); q-dot by backward
                  difference of the noisy q, filtered the same way (SL has no velocity sensors on this arm)
    actuation.py  the delay (tick k's torque applied from tick k + 1) and the first-order lag of the applied
                  torque behind the (clipped) command

Also here: `Push`, a scripted force on a link of the plant.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..model.robot import load_robot
from .knobs import knob_fields
from .simulation import PHYSICS_RATE

ROBOT = load_robot()  # the presets' robot: its descriptor names the wrist joints and the push's body, point, force


@dataclass(frozen=True)
class Preset:
    """A plant and the controller's model of it. Every value's source is in the presets table of docs/results.md."""

    name: str
    model_params: str  # the controller model's parameter set ("exact" = the plant's own)
    plant_params: str | None = None  # None: the MJCF's inertials; else a set of params/, made physically valid
    plant_friction: str | None = None  # a set of params/ whose viscous and Coulomb friction the plant's joints get
    sensor_noise: float = 0.0  # [rad] std of the joint angle noise
    filter_cutoff: float | None = None  # Butterworth cutoff as a fraction of the Nyquist rate; None = no filter
    actuator_tau: float = 0.0  # [s] first-order lag of the applied torque
    delay: int = 0  # control ticks between measurement and the torque it produces
    derivative_cutoff: float | None = None  # [Hz] low-pass on the controllers' numerical derivatives
    control_rate: float = PHYSICS_RATE  # [Hz]
    model_error: float = 0.0  # relative error of the controller model's inertial parameters (seeded)
    payload: float = 0.0  # [kg] a point mass at the hand, in the plant only
    torque_bias: tuple = ()  # [N m] a constant joint torque on the plant, per joint (empty: none)
    mass_matrix_error: float = 0.0  # diagnostic: a relative error of only the M the controller sees
    gravity_error: float = 0.0  # diagnostic: a relative error of only the g the controller sees
    coulomb_scale: float = 1.0  # a scale on the plant's Coulomb friction (of plant_friction)
    anchored_reference: bool = False  # controller 1 restarts eq. (13) at the measured q each step: the variant of
    #                                   SL's impedance_test_task.c (sschaal2/panda4User, a 2019 port to the Panda arm),
    #                                   not SL_go_cart_task.c's (the printed law); False in every preset
    plant_members: tuple = ()  # a family of plants (plant.family): the sets of params/ a seed draws the plant from
    unknown_physics: float = 0.0  # a family: how far the plant moves from its member into the sets' hull [0, 1]
    model_from_plant: str = ""  # an ablation (studies.ablate, run.plant_terms): "g", "M" or "all" of the controller's
    #                             model from the plant's own inertials; "" in every preset

    def with_knobs(self, **knobs) -> Preset:
        """This preset with some knobs set (None = keep; `with_knobs(**Knobs(...).set())`). Unknown knobs are an
        error.

        model_error [0, 1], payload [kg], control_rate [Hz] > 0, sensor_noise [rad], actuator_lag [s] (the
        actuator's first-order lag) and coulomb (a scale on the plant's Coulomb friction) take a finite number
        >= 0; torque_bias [N m] one finite number for every joint or one per joint, of either sign: a constant
        torque error of the plant's actuators (a hydraulic force loop's offset, seal friction, hose torque).
        mass_matrix_error and gravity_error [0, 1] are diagnostics that perturb only the M, or only the g, the
        controller sees: no real model error produces either alone."""
        unknown = set(knobs) - set(KNOBS)
        if unknown:
            raise ValueError(f"unknown knob(s) {sorted(unknown)}; allowed: {', '.join(KNOBS)}")
        changes: dict[str, Any] = {}  # Preset field -> value: a float, or torque_bias's tuple of floats
        for k, v in knobs.items():
            if v is None:
                continue
            if k == "torque_bias":
                bias = np.atleast_1d(np.asarray(v, dtype=float))
                if bias.ndim != 1 or not np.all(np.isfinite(bias)):
                    raise ValueError(f"knob torque_bias must be one finite number or one per joint [N m], got {v!r}")
                changes["torque_bias"] = tuple(float(b) for b in bias)
                continue
            v = float(v)
            if not np.isfinite(v) or v < 0 or (k == "control_rate" and v == 0):
                bound = "> 0" if k == "control_rate" else ">= 0"
                raise ValueError(f"knob {k} must be a finite number {bound}, got {v}")
            if k in ("model_error", "mass_matrix_error", "gravity_error") and v > 1:
                raise ValueError(f"knob {k} is a relative error in [0, 1], got {v}")
            changes[_FIELD.get(k, k)] = v
        return replace(self, **changes)

    def plant_bias(self, n: int) -> np.ndarray:
        """torque_bias as (n,) [N m]."""
        bias = np.asarray(self.torque_bias, dtype=float)
        if bias.size == 0:
            return np.zeros(n)
        if bias.size == 1:
            return np.full(n, float(bias[0]))
        if bias.shape != (n,):
            raise ValueError(f"knob torque_bias has {bias.size} values; give one, or one per joint ({n})")
        return bias


KNOBS = tuple(f.name for f in knob_fields())  # the knobs' names, in knobs.Knobs' order
_FIELD = {"coulomb": "coulomb_scale", "actuator_lag": "actuator_tau"}  # knob -> the Preset field it sets

PRESETS = {
    "ideal": Preset("ideal", model_params="exact"),
    "sarcos": Preset(
        "sarcos",
        model_params="sl_identified",  # what SL's controllers used on the robot
        plant_params="sl_jan2012_constrained",  # SL's other identification of Jan 2012: M(q) 8 % (max 13 %) apart
        plant_friction="sl_oct2011_matlab",  # the older set's realistic friction (viscous 0.03-0.23 N m s/rad)
        sensor_noise=1.8e-4,  # [rad] quantisation of a 12-bit reading over the ~2.5 rad joint range (LSB/sqrt(12))
        filter_cutoff=0.04,  # SensorFilter.cf: 4 % of Nyquist for q, qd (21.6 Hz at 1080 Hz)
        actuator_tau=0.001,  # [s] hydraulic torque-loop lag; docs/results.md (and CHANGELOG.md: how it was fixed)
        derivative_cutoff=10.8,  # [Hz] SensorFilter.cf: accelerations at 2 % of Nyquist (10.8 Hz at 1080 Hz)
        delay=1,  # one task-servo tick
        control_rate=540.0,  # SL_user.h: task servo at 540 Hz
    ),  # controller 1 as printed (anchored_reference False, as in every preset: docs/family.md)
}


# FITTED, not sourced: the size of a constant torque error on the three wrist joints (the descriptor's joints.wrist:
# R_WR, R_WFE, R_WAA), chosen
# by `opspace-lab fit-preset` (studies.fit_preset) to match the paper's Table 1 on ONE task, figure8_slow; the
# other eight tasks are held out, and docs/results.md ("A fitted preset") gives their rho and our / paper
# ratio. No measurement of the Sarcos force loops' offsets is published.
SARCOS_FIT_WRIST_BIAS = 0.15  # [N m]
PRESETS["sarcos_fit"] = replace(PRESETS["sarcos"], name="sarcos_fit",
                                torque_bias=tuple(SARCOS_FIT_WRIST_BIAS if j in ROBOT.wrist_joints else 0.0
                                                  for j in ROBOT.joint_names))


# The family of plants `robot` (plant.family; docs/family.md). Every choice was made before any of its tables was
# computed, from the sources alone, and none is fitted:
# - the controller's model: `sl_identified`, the set SL's controllers ran with on the robot (as in `sarcos`);
# - the members: every other identification in SL's two LinkParameters.cf made under the physical constraints
#   (masterUser/config/'s Jan 2012 second block; Old_Backup/'s Oct 2011 first and matlab blocks); Old_Backup/'s third,
#   unconstrained, is no body (plant.family refuses it). No member is left out for what it does to a table;
# - the unknown physics: lambda = 1/2, the plant at most halfway from its member toward a point of the hull of all
#   four constrained identifications: the sets disagree by their spread (10-20 % in M(q)), so the truth is taken
#   to lie within it, and the member stays the identification the plant is nearest to;
# - sensing, actuation, rates and friction: those of `sarcos` (SL's SensorFilter.cf, SL_user.h, the Oct 2011
#   matlab set's friction); controller 1 as printed (eq. (13) integrated from its own previous reference).
PRESETS["robot"] = replace(
    PRESETS["sarcos"], name="robot", plant_params=None, anchored_reference=False,
    plant_members=("sl_jan2012_constrained", "sl_oct2011_constrained", "sl_oct2011_matlab"), unknown_physics=0.5)


def get_preset(name: str | Preset) -> Preset:
    if isinstance(name, Preset):
        return name
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; allowed: {', '.join(PRESETS)}")
    return PRESETS[name]


@dataclass(frozen=True)
class Push:
    """A scripted push on the plant: `force` [N] (world frame) at a point fixed on `body` (`point`, body frame
    [m]) during [start, start + duration) of sim time [s]."""

    body: str
    point: tuple[float, float, float]
    force: tuple[float, float, float]
    start: float
    duration: float

    def active(self, t: float) -> bool:
        return self.start <= t < self.start + self.duration


# The scripted push of the paper's compliance test (Extension 5; studies.push, the lab's Push button): where and how
# hard from the robot's descriptor (robot.toml's [push]: 10 N lateral, +x, away from the body, at the elbow joint),
# for 0.5 s, mid-figure.
PUSH = Push(body=ROBOT.push_body, point=ROBOT.push_point, force=ROBOT.push_force, start=6.0, duration=0.5)


@dataclass(frozen=True, eq=False)
class PushReplay:
    """The pushes and drags of a recording, applied again as forces: each recorded row (sim time t [s], link,
    point in the link's frame [m], world force [N]) holds for one control period `dt` [s]; between rows, and at
    a row whose link is None (the end of a push), nothing pushes. A drag's force is replayed as recorded, not
    its spring: the same force at the same point of the same link, whatever the arm does under it."""

    t: np.ndarray  # (K,)
    link: tuple  # (K,) body names, None where nothing pushed
    local: np.ndarray  # (K, 3)
    force: np.ndarray  # (K, 3)
    dt: float
    source: str = ""  # the recording it came from

    def at(self, t: float):
        """(link, local point, force) acting at sim time t, or None."""
        i = int(np.searchsorted(self.t, t + 1e-9, side="right")) - 1
        if i < 0 or self.link[i] is None or t - self.t[i] > self.dt - 1e-9:
            return None
        return self.link[i], self.local[i], self.force[i]

    def apply(self, sim, t: float) -> None:
        a = self.at(t)
        if a is None:
            if sim.push_active:
                sim.clear_push()
        else:
            sim.set_push(*a)
