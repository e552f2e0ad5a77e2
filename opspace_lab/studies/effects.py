"""What separates the controllers: one effect at a time over a range of levels, all eight controllers, on top of a
preset (`opspace-lab effects`). The effects are the knobs by which a simulated arm differs from its model:

    model_error    relative error of the controller model's inertial parameters (seeded, physically valid)
    torque_bias    a constant torque error of the plant's three wrist joints [N m] (a force loop's offset, seal
                   friction, hose torque: unsourced in size, see docs/results.md, "What separates the controllers")
    coulomb        a scale on the plant's Coulomb friction (the preset's, from SL's identified set)
    actuator_lag   the first-order lag of the plant's actuators [s]
    sensor_noise   the joint angle noise [rad]
    mass_matrix_error, gravity_error   diagnostics: only the M, or only the g, the controller sees is perturbed
                   (no real model error does either alone; they show which term a controller depends on)

For torque_bias the mechanism has a closed form: a controller that resists a plant torque error d only through
its task-space gains (3, 4, 6, 7, 8) settles with the hand off by |J M^-1 d| / Kp (e'' + Kd e' + Kp e = -J M^-1 d,
tests/test_plant_errors.py); `predicted_offset` gives it at the default posture with the controller model's M, as
the laws' static balance has it and studies.family computes it (studies.static).
"""

from __future__ import annotations

import numpy as np

from ..control.catalog import CONTROLLERS
from ..control.external import column, is_law, order_key
from ..control.gains import paper_gains
from ..control.tasks import TASKS
from ..model.robot import Robot, load_robot
from ..plant.presets import Preset, get_preset
from ..run.parallel import run_all
from .bench import PAPER_TABLE1
from .static import static_prediction

_ROBOT = load_robot()
WRIST = _ROBOT.joint_index(_ROBOT.wrist_joints)  # the joints a wrist torque_bias acts on (the descriptor's
#                                                  joints.wrist: R_WR, R_WFE, R_WAA)
EFFECTS: dict[str, tuple[float, ...]] = {
    "model_error": (0.0, 0.1, 0.2, 0.4),
    "torque_bias": (0.0, 0.05, 0.1, 0.2),
    "coulomb": (0.0, 1.0, 2.0, 4.0),
    "actuator_lag": (0.0, 0.001, 0.003, 0.01),
    "sensor_noise": (0.0, 1.8e-4, 5e-4, 1e-3),
    "mass_matrix_error": (0.0, 0.1, 0.2, 0.4),
    "gravity_error": (0.0, 0.1, 0.2, 0.4),
}
UNITS = {"model_error": "relative", "torque_bias": "N m on each wrist joint", "coulomb": "x the preset's",
         "actuator_lag": "s", "sensor_noise": "rad", "mass_matrix_error": "relative, diagnostic",
         "gravity_error": "relative, diagnostic"}
TASK_SPACE_ONLY = (3, 4, 6, 7, 8)  # the controllers the closed form describes


def knob_value(effect: str, level: float, n: int | None = None):
    """The knob an effect's level sets: torque_bias acts on the wrist joints only (n: the robot's joints)."""
    if effect == "torque_bias":
        bias = np.zeros(_ROBOT.n if n is None else n)
        bias[list(WRIST)] = level
        return bias.tolist()
    return float(level)


def effect_specs(effects: dict[str, tuple[float, ...]], controllers, tasks, seeds, preset: str | Preset) -> list[dict]:
    """One run per (effect, level, task, controller, seed), each with that one knob set on top of the preset."""
    specs = []
    for effect, levels in effects.items():
        if effect not in EFFECTS:
            raise ValueError(f"unknown effect {effect!r}; allowed: {', '.join(EFFECTS)}")
        for level in levels:
            get_preset(preset).with_knobs(**{effect: knob_value(effect, level)})  # validate before any run
            for task in tasks:
                for c in controllers:
                    for seed in seeds:
                        specs.append(dict(task=task, controller=c, preset=preset, seed=seed,
                                          knobs={effect: knob_value(effect, level)},
                                          label={"effect": effect, "level": float(level)}))
    return specs


def predicted_offset(level: float, controller, preset: str | Preset = "sarcos", robot: Robot | None = None,
                     setting: str = "high", seed: int = 0) -> float:
    """|J M^-1 d| / Kp [m] at the default posture with the controller model's J and M (studies.static, as
    studies.family): d = g_plant - g_model - bias of the preset with torque_bias `level` on each wrist joint, as
    the effects runs set it. The steady hand offset of a controller that resists d only through its task-space
    gains (TASK_SPACE_ONLY); a family's plant drawn by `seed`."""
    robot = robot or load_robot()
    pre = get_preset(preset).with_knobs(torque_bias=knob_value("torque_bias", level, robot.n))
    return float(static_prediction(pre, seed)["response"] / paper_gains(controller, setting, robot).Kp[0])


def effects(effects: dict[str, tuple[float, ...]] | None = None, controllers=None, tasks=("figure8_slow",),
            seeds=(0,), preset: str | Preset = "sarcos", workers: int | None = None, dask: str | None = None,
            progress: bool = True) -> dict:
    """Rows of every run, and for torque_bias the predicted steady offsets (controller -> level -> [m]). controllers:
    default every built-in of the catalog. preset: a name or a Preset (a family's member pinned, plant.family.pin);
    a family's plant is drawn by each seed."""
    effects = effects or EFFECTS
    controllers = tuple(CONTROLLERS) if controllers is None else controllers
    rows = run_all(effect_specs(effects, controllers, tasks, seeds, preset), workers=workers, dask=dask,
                   progress=progress)
    out = {"preset": get_preset(preset).name, "tasks": list(tasks), "seeds": list(seeds),
           "effects": {k: list(v) for k, v in effects.items()},
           "units": {k: UNITS[k] for k in effects}, "rows": rows, "predicted_offset_m": {}}
    if "torque_bias" in effects:
        robot, setting = load_robot(), TASKS[tasks[0]].setting
        out["predicted_offset_m"] = {c: {lv: predicted_offset(lv, c, preset, robot, setting, seeds[0])
                                         for lv in effects["torque_bias"]} for c in controllers
                                     if c in TASK_SPACE_ONLY}
    return out


def _mean_rms(rows, effect, task, c) -> tuple[list[float], list[float]]:
    pts: dict[float, list] = {}
    for r in rows:
        if r["effect"] == effect and r["task"] == task and r["controller"] == c:
            v = np.nan if r["diverged"] or r["rms_position_m"] is None else r["rms_position_m"]
            pts.setdefault(r["level"], []).append(v)
    xs = sorted(pts)
    return xs, [float(np.mean(pts[x])) for x in xs]


def effects_table(result: dict) -> str:
    """Markdown: per effect and level, each controller's RMS position error [mm] on the first task."""
    task = result["tasks"][0]
    controllers = sorted({r["controller"] for r in result["rows"]}, key=order_key)
    lines = [f"RMS position error [mm], {TASKS[task].label}, preset `{result['preset']}`, one effect at a time",
             "", "| effect | level | " + " | ".join(column(c) if is_law(c) else f"({c})" for c in controllers)
             + " |",
             "|---|---|" + "---|" * len(controllers)]
    for effect in result["effects"]:
        levels = result["effects"][effect]
        cols = {c: dict(zip(*_mean_rms(result["rows"], effect, task, c))) for c in controllers}
        for lv in levels:
            cells = ["div." if not np.isfinite(cols[c].get(lv, np.nan)) else f"{1000 * cols[c][lv]:.1f}"
                     for c in controllers]
            lines.append(f"| {effect} | {lv:g} | " + " | ".join(cells) + " |")
    paper = PAPER_TABLE1.get(task, {})  # a controller the paper did not run (an own law, a ninth) has no value
    lines += ["", "Paper's robot (Table 1): " + ", ".join(
        f"({c}) {1000 * paper[c]:.1f}" for c in controllers if not is_law(c) and c in paper)]
    return "\n".join(lines)


def effects_plot(result: dict, path) -> None:
    """One panel per effect: RMS against level, one line per controller, the paper's robot values marked at the
    right edge; for torque_bias each TASK_SPACE_ONLY controller's predicted steady offset dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    task = result["tasks"][0]
    controllers = sorted({r["controller"] for r in result["rows"]}, key=order_key)
    names = list(result["effects"])
    colours = plt.get_cmap("tab10")
    fig, axes = plt.subplots(1, len(names), figsize=(4.3 * len(names), 4.4), squeeze=False)
    for ax, effect in zip(axes[0], names):
        levels = result["effects"][effect]
        for c in controllers:
            xs, ys = _mean_rms(result["rows"], effect, task, c)
            colour = colours(8) if is_law(c) else colours(c - 1)  # an own law: the ninth colour
            ax.plot(xs, [1000 * y for y in ys], "o-", color=colour, lw=1.4, ms=3.5, label=column(c))
            if is_law(c):
                continue
            if c in PAPER_TABLE1.get(task, {}):  # the robot's value, at the right edge
                ax.plot([levels[-1] * 1.04 if levels[-1] else 1.0], [1000 * PAPER_TABLE1[task][c]], "<",
                        color=colours(c - 1), ms=7, clip_on=False)
            pred = result["predicted_offset_m"].get(c, result["predicted_offset_m"].get(str(c)))
            if effect == "torque_bias" and pred:
                lv = sorted(float(k) for k in pred)
                ax.plot(lv, [1000 * pred[k if k in pred else str(k)] for k in lv], "--", color=colours(c - 1),
                        lw=1.0)
        ax.set_title(f"{effect} [{result['units'][effect]}]", fontsize=10)
        ax.set_xlabel("level")
        ax.set_ylabel("RMS position error [mm]")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{TASKS[task].label}, preset {result['preset']}: one effect at a time (triangles: the paper's "
                 "robot; dashed: predicted steady offset |J M^-1 d| / Kp)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
