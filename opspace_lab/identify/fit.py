"""Identification's fit step (Appendix B): OLS (An et al. 1988), the consistent NLS of eqs. (81)-(89) from OLS
and the convex projection of OLS, on the first part of collected data; each written as DIR/<estimate>.txt
(params.save_params), which the lab loads as a controller model, with DIR/fit.json."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Literal

import numpy as np

from ..model.dynamics import controller_model
from ..model.params import save_params
from ..model.robot import Robot, load_robot
from .consistent import convex_projection, nonlinear_least_squares, strictly_consistent
from .excitation import derivatives, load_log
from .regression import PER_LINK, ordinary_least_squares, regression, vector_to_params

ESTIMATES = ("ols", "consistent", "projected")
LABELS = {"ols": "OLS (An et al. 1988)", "consistent": "consistent: NLS on eqs. (81)-(89) from OLS",
          "projected": "consistent: convex projection of OLS", "truth": "plant's true parameters",
          "preset": "the preset's model"}
FIELD = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz", "viscous")  # pinocchio's order
DEFAULT_CUTOFF = 10.0  # [Hz] zero-phase low-pass for noisy data (below SL's 21.6 Hz sensor filter, above the motion)
UNSEEN_MASS = 1.0  # [kg] given to a link whose mass no torque depends on, so that its first moment has a COM


def fit(data: str | Path, out: str | Path, cutoff: float | None | Literal["auto"] = "auto", holdout: float = 0.25,
        robot: Robot | None = None) -> dict:
    """Fit the three estimates to the first (1 - holdout) of `data` (identify collect's .npz); write them to
    `out`/<estimate>.txt and `out`/fit.json. cutoff [Hz]: "auto" = none for noise-free data, else DEFAULT_CUTOFF."""
    robot = robot or load_robot()
    log = load_log(data)
    if not 0 < holdout < 1:
        raise ValueError(f"holdout is the held-out fraction of the data, in (0, 1), got {holdout!r}")
    if cutoff == "auto":
        cutoff = None if log.meta["plant"]["sensor_noise"] == 0 else DEFAULT_CUTOFF
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    samples, _ = derivatives(log, cutoff).split(1.0 - holdout)
    model = controller_model(robot)
    t0 = time.perf_counter()
    reg = regression(model, samples.q, samples.qd, samples.qdd, samples.tau)
    ols = ordinary_least_squares(reg)
    timings = {"regression_s": time.perf_counter() - t0}
    results = {}
    for name, fn in (("consistent", lambda: nonlinear_least_squares(reg, ols.phi)),
                     ("projected", lambda: convex_projection(reg, ols.phi))):
        t0 = time.perf_counter()
        results[name] = fn()
        timings[f"{name}_s"] = time.perf_counter() - t0
    phis = {"ols": representable(ols.phi, ols.unidentifiable),
            **{k: strictly_consistent(r.phi) for k, r in results.items()}}
    names = robot.joint_names
    for name, phi in phis.items():
        save_params(out / f"{name}.txt", vector_to_params(phi, names),
                    header=f"{LABELS[name]}, fitted by opspace-lab identify fit to {Path(data).name}\n"
                           f"(regression over {len(samples.t)} samples, cutoff {cutoff} Hz; Coulomb not estimated)"
                           + (f"\nmasses no torque depends on are set to {UNSEEN_MASS} kg" if name == "ols" else ""))
    param = [f"{names[i // PER_LINK]}.{FIELD[i % PER_LINK]}" for i in range(PER_LINK * robot.n)]
    summary = {
        "data": str(Path(data).resolve()), "cutoff_hz": cutoff, "holdout": holdout, "samples": len(samples.t),
        "rank": ols.rank, "parameters": len(ols.phi),
        "unidentifiable": [param[i] for i in ols.unidentifiable],
        "identifiable_alone": [param[i] for i in ols.identifiable],
        "fit_rms": {k: reg.rms(phi) for k, phi in phis.items()},
        "iterations": {k: r.iterations for k, r in results.items()},
        "converged": {k: r.converged for k, r in results.items()}, "timings": timings,
        "files": {name: str((out / f"{name}.txt").resolve()) for name in phis},
    }
    (out / "fit.json").write_text(json.dumps(summary, indent=2))
    return summary


def representable(phi: np.ndarray, unidentifiable) -> np.ndarray:
    """phi with every mass that no torque depends on set to UNSEEN_MASS: the torques do not change, and the first
    moment gets a centre of mass (pinocchio holds a link as m, c, I_c)."""
    phi = phi.copy()
    for i in unidentifiable:
        if i % PER_LINK == 0:
            phi[i] = UNSEEN_MASS
    return phi
