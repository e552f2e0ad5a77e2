"""The static hand offset of a controller that resists a plant torque error d only through its task-space gains
(3, 4, 6, 7, 8), one computation for every study that predicts it (studies.effects, studies.family).

The laws scale their task-space feedback by the controller's model of M: at rest J^T Lambda_model Kp e = d - N^T xi
with J M_model^-1 N^T = 0, so e'' + Kd e' + Kp e = -J M_model^-1 d and the hand settles |J M_model^-1 d| / Kp off
(tests/test_plant_errors.py). The M is the model's, not the plant's: at the default posture of `sarcos` with
0.2 N m on each wrist joint the bias alone gives 28.8 mm through the model's M and 22.0 mm through the plant's; d
with `sarcos`'s own gravity mismatch too gives 30.0 mm, and the step runs settle 27.8-30.1 mm off (3-8, seed 0;
tests/test_family.py).
"""

from __future__ import annotations

import numpy as np

from ..plant.family import plant_params
from ..plant.presets import Preset, get_preset


def static_offset(J: np.ndarray, M: np.ndarray, d: np.ndarray, Kp: float = 1.0) -> float:
    """|J_p M^-1 d| / Kp: [m] for Kp [1/s^2], [m/s^2] for Kp = 1 (J_p: the position rows, J's first three).
    Pure: J (3 or 6 x n), M (n x n), d (n)."""
    return float(np.linalg.norm(np.asarray(J)[:3] @ np.linalg.solve(np.asarray(M), np.asarray(d)))) / float(Kp)


def static_prediction(preset: str | Preset, seed: int = 0) -> dict:
    """At the default posture: d = g_plant - g_model - bias (the plant's static torque the controller's gravity
    term does not cancel, with the preset's torque bias), and `response` = static_offset(J, M, d) with the
    controller model's J and M: the steady offset times Kp."""
    import mujoco

    from ..model.dynamics import controller_model
    from ..model.robot import load_robot
    from ..plant.simulation import Simulation

    pre, robot = get_preset(preset), load_robot()
    sim = Simulation(robot, plant_params(robot, pre, seed), pre.payload)
    q = robot.q_default
    sim.reset(q)
    mujoco.mj_forward(sim.model, sim.data)
    model = controller_model(robot, pre.model_params, pre.model_error, seed)
    terms = model.terms(q, np.zeros(robot.n))
    dtau = sim.data.qfrc_bias[sim.dof_adr] - model.gravity(q) - pre.plant_bias(robot.n)
    return {"d": dtau.tolist(), "response": static_offset(terms.J, terms.M, dtau)}


__all__ = ["static_offset", "static_prediction"]
