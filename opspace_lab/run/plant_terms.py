"""The controller's model given some of the plant's own rigid-body terms: the ablation of a family's model error
(studies.ablate; Preset.model_from_plant).

The plant is MuJoCo's, its inertials those of the compiled MjModel (a family's seed's draw, made valid as every
plant is); the controller's model is pinocchio's with the preset's `model_params`. `from_plant` gives the model,
term by term, the plant's own parameters (read back from the MjModel, so exactly what the plant simulates):

    "g"    g(q) from the plant: wherever the controller reads gravity (C + g of every law, g(q) of an own law,
           controller 1's RNEA at its reference); M(q) and C(q, q-dot) stay the model's
    "M"    M(q) from the plant (every law's M, controller 1's RNEA's M q_r-ddot); C + g stay the model's
    "all"  M, C and g from the plant: the model's inertials replaced by the plant's

"g" and "M" use ControllerModel's one-term replacement (the one the gravity_error and mass_matrix_error
diagnostics use: a second pinocchio model whose g or M is written over the pass's own), here with the plant's
parameters in place of a perturbed copy; pinocchio's M, C and g of one set of inertials are exact, so the split is
exact: M_model, C_model + g_plant for "g" (tests/test_ablate.py checks each against MuJoCo at random states).
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..model.dynamics import ControllerModel, _mjcf_model, _set_inertias
from ..model.params import LinkParams, from_com

TERMS = ("g", "M", "all")


def plant_inertials(sim) -> dict[str, LinkParams]:
    """joint name -> the plant's link parameters as its compiled MjModel holds them (mass, COM and the inertia
    about the COM in the body frame, from body_inertia's principal moments and body_iquat)."""
    m = sim.model
    out = {}
    for name in sim.robot.joint_names:
        b = int(m.jnt_bodyid[m.joint(name).id])
        flat = np.zeros(9)
        mujoco.mju_quat2Mat(flat, m.body_iquat[b])
        R = flat.reshape(3, 3)
        I_c = R @ np.diag(m.body_inertia[b]) @ R.T
        out[name] = from_com(float(m.body_mass[b]), m.body_ipos[b].copy(), 0.5 * (I_c + I_c.T))
    return out


def from_plant(model: ControllerModel, sim, terms: str) -> ControllerModel:
    """`model` with its `terms` ("g", "M" or "all") from the plant of `sim` (in place; returned)."""
    if terms not in TERMS:
        raise ValueError(f"model_from_plant must be one of {', '.join(map(repr, TERMS))} (or '' for none), "
                         f"got {terms!r}")
    if model._diag is not None:
        raise ValueError("model_from_plant replaces a term of the model: it cannot be combined with the "
                         "mass_matrix_error or gravity_error diagnostics")
    plant = plant_inertials(sim)
    if terms == "all":
        model.set_link_params(plant)
    else:
        diag = _mjcf_model(model.robot.mjcf_path)
        _set_inertias(diag, plant)
        model._diag, model._diag_data = diag, diag.createData()
        model._diag_M, model._diag_g = terms == "M", terms == "g"
    model.params_name += f" ({'M, C and g' if terms == 'all' else terms} from the plant)"
    return model


__all__ = ["TERMS", "from_plant", "plant_inertials"]
