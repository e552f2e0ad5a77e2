"""Identification's report (Appendix B): per estimate, for the plant's truth and for the preset's own model:
torque RMS on the held-out part of the data, base-parameter error against the plant, min eigenvalue of M(q) over
random postures within the limits, validity per link, and a bench subset with the estimate as the controllers'
model."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..control.catalog import CONTROLLERS
from ..control.external import order_key
from ..model.dynamics import controller_model, resolve_params
from ..model.params import load_params, save_params
from ..model.robot import Robot, load_robot
from ..run.parallel import grid_specs, run_all
from .consistent import link_validity
from .excitation import derivatives, load_log
from .fit import ESTIMATES, LABELS
from .regression import PER_LINK, params_to_vector, regression


def min_mass_matrix_eigenvalue(robot: Robot, params, postures: int = 2000, seed: int = 0) -> tuple[float, np.ndarray]:
    """The smallest eigenvalue of M(q) [kg m^2] over random postures uniform within the joint limits, and where."""
    import pinocchio as pin

    model = controller_model(robot, params)
    Q = np.random.default_rng([seed, 82]).uniform(robot.q_min, robot.q_max, size=(postures, robot.n))
    eig = np.array([np.linalg.eigvalsh(pin.crba(model.model, model.data, q))[0] for q in Q])
    return float(eig.min()), Q[int(eig.argmin())]


def report(fit_dir: str | Path, tasks=("figure8_slow", "step"), controllers=None, postures: int = 2000,
           workers: int | None = None, robot: Robot | None = None, progress: bool = False) -> dict:
    """The numbers of the module docstring, as a dict (see report_markdown); the bench subset under `controllers`
    (default: every built-in of the catalog)."""
    controllers = tuple(CONTROLLERS) if controllers is None else tuple(controllers)
    robot = robot or load_robot()
    fit_dir = Path(fit_dir)
    try:
        summary = json.loads((fit_dir / "fit.json").read_text())
    except (OSError, ValueError) as err:
        raise ValueError(f"{fit_dir} holds no identify fit (fit.json): {err}") from None
    log = load_log(summary["data"])
    fitted, held = derivatives(log, summary["cutoff_hz"]).split(1.0 - summary["holdout"])
    model = controller_model(robot)
    reg = regression(model, held.q, held.qd, held.qdd, held.tau)
    names = robot.joint_names
    truth = params_to_vector(log.truth, names)
    _, sv, Vt = np.linalg.svd(regression(model, fitted.q, fitted.qd, fitted.qdd, fitted.tau).R)
    row = Vt[sv > 1e-10 * sv[0]]  # the base-parameter directions of the fitted data
    preset = log.meta["preset"]
    models = {"truth": None, "preset": log.meta["plant"]["model_params"],
              **{k: summary["files"][k] for k in ESTIMATES}}
    out = {"preset": preset, "data": summary["data"], "held_out_samples": len(held.t), "estimates": {}}
    for key, params in models.items():
        if key == "truth":
            phi = truth
            params = _write_truth(fit_dir, log.truth)
        else:
            path = resolve_params(robot, params)
            p = load_params(path, names) if path else controller_model(robot, params).link_params()
            phi = params_to_vector(p, names)
        valid = [link_validity(phi[PER_LINK * i:PER_LINK * (i + 1)]) for i in range(robot.n)]
        eig, where = min_mass_matrix_eigenvalue(robot, params, postures)
        out["estimates"][key] = {
            "label": LABELS[key], "params": str(params), "links": robot.n, "held_out_rms": reg.rms(phi),
            "base_param_error": float(np.linalg.norm(row @ (phi - truth)) / np.linalg.norm(row @ truth)),
            "min_eig_M": eig, "min_eig_M_at": where.tolist(),
            "consistent_links": [n for n, v in zip(names, valid) if v["consistent"]],
            "density_links": [n for n, v in zip(names, valid) if v["density"]],
        }
    knobs = {k: log.meta["plant"][k] for k in ("sensor_noise", "payload")}
    specs, keys = [], []
    for key, est in out["estimates"].items():
        for spec in grid_specs(preset, controllers, tasks, [0], knobs):
            spec["params"] = est["params"] if key != "preset" else None
            specs.append(spec)
            keys.append(key)
    rows = run_all(specs, workers=workers, progress=progress)
    for key, r in zip(keys, rows):
        out["estimates"][key].setdefault("bench", []).append(
            {k: r[k] for k in ("task", "controller", "rms_position_m", "rms_orientation", "diverged")})
    return out


def _write_truth(fit_dir: Path, truth: dict) -> Path:
    path = fit_dir / "truth.txt"
    save_params(path, truth, header="the plant's true parameters (identify report writes them, for comparison)")
    return path


def report_markdown(rep: dict) -> str:
    est = rep["estimates"]
    lines = [f"## Identification report: preset `{rep['preset']}`, {rep['held_out_samples']} held-out samples", "",
             "| model | held-out torque RMS [N m] | base-parameter error | min eig M(q) [kg m^2] | consistent links "
             "| density-realisable links |", "|---|---|---|---|---|---|"]
    for e in est.values():
        lines.append(f"| {e['label']} | {e['held_out_rms']:.4f} | {100 * e['base_param_error']:.1f} % | "
                     f"{e['min_eig_M']:.3g} | {len(e['consistent_links'])}/{e['links']} | "
                     f"{len(e['density_links'])}/{e['links']} |")
    tasks = sorted({b["task"] for e in est.values() for b in e.get("bench", [])})
    ctrls = sorted({b["controller"] for e in est.values() for b in e.get("bench", [])}, key=order_key)
    for task in tasks:
        lines += ["", f"### Bench: {task}, RMS position error [m] with each model as the controllers' (div. = "
                      "diverged)", "", "| model | " + " | ".join(f"({c})" for c in ctrls) + " |",
                  "|---|" + "---|" * len(ctrls)]
        for e in est.values():
            cells = {b["controller"]: ("div." if b["diverged"] else f"{b['rms_position_m']:.4f}")
                     for b in e["bench"] if b["task"] == task}
            lines.append(f"| {e['label']} | " + " | ".join(cells.get(c, "") for c in ctrls) + " |")
    return "\n".join(lines) + "\n"
