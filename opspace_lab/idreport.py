"""Identification end to end (Appendix B): fit the estimates to collected data, write them as parameter files the
lab loads, and report what each does to the model and to the controllers.

    fit     OLS (An et al. 1988), the consistent NLS of eqs. (81)-(89) from OLS, and the convex projection of OLS,
            on the first part of the data; each written as DIR/<estimate>.txt (params.save_params), with fit.json
    report  per estimate and for the plant's truth and the preset's own model: torque RMS on the held-out part,
            base-parameter error against the plant, min eigenvalue of M(q) over random postures within the limits,
            validity per link, and a bench subset with the estimate as the controllers' model
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from .dynamics import controller_model, resolve_params
from .excitation import derivatives, load_log
from .identify import (
    PER_LINK,
    convex_projection,
    link_validity,
    nonlinear_least_squares,
    ordinary_least_squares,
    params_to_vector,
    regression,
    strictly_consistent,
    vector_to_params,
)
from .params import load_params, save_params
from .robot import Robot, load_robot

ESTIMATES = ("ols", "consistent", "projected")
LABELS = {"ols": "OLS (An et al. 1988)", "consistent": "consistent: NLS on eqs. (81)-(89) from OLS",
          "projected": "consistent: convex projection of OLS", "truth": "plant's true parameters",
          "preset": "the preset's model"}
FIELD = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz", "viscous")  # pinocchio's order
DEFAULT_CUTOFF = 10.0  # [Hz] zero-phase low-pass for noisy data (below SL's 21.6 Hz sensor filter, above the motion)
UNSEEN_MASS = 1.0  # [kg] given to a link whose mass no torque depends on, so that its first moment has a COM


def fit(data: str | Path, out: str | Path, cutoff: float | None | str = "auto", holdout: float = 0.25,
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


def min_mass_matrix_eigenvalue(robot: Robot, params, postures: int = 2000, seed: int = 0) -> tuple[float, np.ndarray]:
    """The smallest eigenvalue of M(q) [kg m^2] over random postures uniform within the joint limits, and where."""
    import pinocchio as pin

    model = controller_model(robot, params)
    Q = np.random.default_rng([seed, 82]).uniform(robot.q_min, robot.q_max, size=(postures, robot.n))
    eig = np.array([np.linalg.eigvalsh(pin.crba(model.model, model.data, q))[0] for q in Q])
    return float(eig.min()), Q[int(eig.argmin())]


def report(fit_dir: str | Path, tasks=("figure8_slow", "step"), controllers=tuple(range(1, 9)), postures: int = 2000,
           workers: int | None = None, robot: Robot | None = None, progress: bool = False) -> dict:
    """The numbers of the module docstring, as a dict (see report_markdown)."""
    from .bench import grid_specs
    from .parallel import run_all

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
    for key, e in est.items():
        lines.append(f"| {e['label']} | {e['held_out_rms']:.4f} | {100 * e['base_param_error']:.1f} % | "
                     f"{e['min_eig_M']:.3g} | {len(e['consistent_links'])}/{e['links']} | "
                     f"{len(e['density_links'])}/{e['links']} |")
    tasks = sorted({b["task"] for e in est.values() for b in e.get("bench", [])})
    ctrls = sorted({b["controller"] for e in est.values() for b in e.get("bench", [])})
    for task in tasks:
        lines += ["", f"### Bench: {task}, RMS position error [m] with each model as the controllers' (div. = "
                      "diverged)", "", "| model | " + " | ".join(f"({c})" for c in ctrls) + " |",
                  "|---|" + "---|" * len(ctrls)]
        for key, e in est.items():
            cells = {b["controller"]: ("div." if b["diverged"] else f"{b['rms_position_m']:.4f}")
                     for b in e["bench"] if b["task"] == task}
            lines.append(f"| {e['label']} | " + " | ".join(cells.get(c, "") for c in ctrls) + " |")
    return "\n".join(lines) + "\n"
