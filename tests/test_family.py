"""The family of plants (plant.family, the `robot` preset) and its evidence (studies.family, studies.evidence)."""

import json
from dataclasses import replace

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from opspace_lab.cli import main
from opspace_lab.model.dynamics import _set_inertias
from opspace_lab.model.params import LinkParams, load_params
from opspace_lab.plant import family
from opspace_lab.plant.presets import PRESETS
from opspace_lab.plant.simulation import Simulation
from opspace_lab.studies.bench import PAPER_TABLE1
from opspace_lab.studies.evidence import (
    agreement,
    baselines,
    fast_slow,
    loo_column,
    margin,
    mean_of,
    seed_spread,
    task_evidence,
)
from opspace_lab.studies.family import add_steady_offsets, static_prediction

ROBOT = PRESETS["robot"]
MEMBERS = ("sl_jan2012_constrained", "sl_oct2011_constrained", "sl_oct2011_matlab")


def _plant_terms(robot, params, q):
    """(g(q), M(q)) of a plant built from `params` (MuJoCo)."""
    sim = Simulation(robot, params)
    sim.reset(q)
    mujoco.mj_forward(sim.model, sim.data)
    M = np.zeros((robot.n, robot.n))
    mujoco.mj_fullM(sim.model, sim.data, M)
    return sim.data.qfrc_bias.copy(), M


def test_the_robot_preset_is_sourced_not_fitted():
    sarcos = PRESETS["sarcos"]
    assert ROBOT.model_params == "sl_identified" and ROBOT.plant_members == MEMBERS
    assert ROBOT.plant_params is None and ROBOT.torque_bias == () and ROBOT.model_error == 0.0
    assert not ROBOT.anchored_reference  # controller 1 as printed
    for field in ("sensor_noise", "filter_cutoff", "actuator_tau", "derivative_cutoff", "delay", "control_rate",
                  "plant_friction"):
        assert getattr(ROBOT, field) == getattr(sarcos, field), field
    assert ROBOT.unknown_physics == 0.5


def test_a_seed_draws_the_member_and_the_unknown_physics(robot):
    assert [family.member(ROBOT, s) for s in range(6)] == list(MEMBERS) * 2
    w0, w1 = family.weights(ROBOT, 0), family.weights(ROBOT, 1)
    assert w0.shape == (4,) and w0.sum() == pytest.approx(1.0) and (w0 > 0).all()
    np.testing.assert_array_equal(w0, family.weights(ROBOT, 0))  # deterministic
    assert np.abs(w0 - w1).max() > 0.05
    for s in range(6):
        coef = family.coefficients(ROBOT, s)
        assert sum(coef.values()) == pytest.approx(1.0) and min(coef.values()) >= 0
        assert coef[family.member(ROBOT, s)] >= 1 - ROBOT.unknown_physics
    # the same member at two seeds: two different plants (the seed is not only the sensor noise)
    q = robot.q_default
    _, M0 = _plant_terms(robot, family.plant_params(robot, ROBOT, 0), q)
    _, M3 = _plant_terms(robot, family.plant_params(robot, ROBOT, 3), q)
    assert family.member(ROBOT, 0) == family.member(ROBOT, 3)
    assert np.linalg.norm(M0 - M3) / np.linalg.norm(M0) > 0.01


def test_every_draw_is_physically_valid_and_its_dynamics_the_same_mix_of_the_sets(robot, rng):
    """M(q) and g(q) are linear in (m, m c, I_o): the plant's are the coefficients' mix of the valid sets'."""
    for s in range(3):
        params = family.plant_params(robot, ROBOT, s)
        assert all(lp.is_physically_valid() for lp in params.values())
        coef = family.coefficients(ROBOT, s)
        for q in (robot.q_default, rng.uniform(robot.q_min, robot.q_max)):
            g, M = _plant_terms(robot, params, q)
            g_mix, M_mix = 0.0, 0.0
            for name, c in coef.items():
                gk, Mk = _plant_terms(robot, family.valid_set(robot, name), q)
                g_mix, M_mix = g_mix + c * gk, M_mix + c * Mk
            np.testing.assert_allclose(g, g_mix, atol=1e-9)
            np.testing.assert_allclose(M, M_mix, atol=1e-9)


def test_each_members_plant_keeps_the_identified_gravity(robot, rng):
    """The valid version keeps the first moments of the massless shoulder links (make_physically_valid drops
    them: 3.6 N m of the matlab set's R_SAA torque), so the plant's g(q) is the identified set's."""
    model = pin.buildModelFromMJCF(str(robot.mjcf_path))
    data = model.createData()
    for name in MEMBERS:
        raw = load_params(robot.params_dir / f"{name}.txt", robot.joint_names)
        _set_inertias(model, {n: LinkParams(1e-12, lp.mc, lp.I_o) if lp.m <= 0 else lp for n, lp in raw.items()})
        for q in (robot.q_default, rng.uniform(robot.q_min, robot.q_max)):
            g, _ = _plant_terms(robot, family.valid_set(robot, name), q)
            np.testing.assert_allclose(g, pin.computeGeneralizedGravity(model, data, q), atol=1e-6)
    assert family.fixed_origin_links(str(robot.mjcf_path), robot.joint_names) == {"R_SFE", "R_SAA"}


def test_pinning_a_member_and_bad_members(robot):
    pinned = family.pin(ROBOT, "sl_oct2011_constrained")
    assert pinned.name == "robot_oct2011_constrained"
    assert all(family.member(pinned, s) == "sl_oct2011_constrained" for s in range(3))
    np.testing.assert_array_equal(family.weights(pinned, 4), family.weights(ROBOT, 4))  # same unknown physics
    with pytest.raises(ValueError, match="unknown plant member 'sl_identified' of preset 'robot'; allowed: "
                                         "sl_jan2012_constrained"):
        family.pin(ROBOT, "sl_identified")
    with pytest.raises(ValueError, match="preset 'sarcos' is not one"):
        family.pin(PRESETS["sarcos"], "sl_oct2011_matlab")
    bad = replace(ROBOT, name="bad", plant_members=("sl_oct2011_unconstrained",))
    with pytest.raises(ValueError, match="'sl_oct2011_unconstrained' is not a physically constrained identification: "
                                         "link R_HR: viscous friction -0.135977"):
        family.plant_params(robot, bad, 0)
    with pytest.raises(ValueError, match="unknown_physics must be in"):
        family.check_family(robot, replace(ROBOT, unknown_physics=1.5))


def test_a_preset_that_is_not_a_family_gets_its_set_unchanged(robot):
    sarcos = PRESETS["sarcos"]
    got = family.plant_params(robot, sarcos, 5)
    raw = load_params(robot.params_dir / "sl_jan2012_constrained.txt", robot.joint_names)
    for name in robot.joint_names:
        np.testing.assert_array_equal(got[name].I_o, raw[name].I_o)
    assert family.plant_params(robot, PRESETS["ideal"], 0) is None


def test_the_baselines_are_the_papers_own_numbers():
    paper = {t: dict(row) for t, row in PAPER_TABLE1.items()}
    ev = task_evidence(paper)
    held = [t for t in ev if t != "figure8_slow"]
    assert mean_of([ev[t]["baseline_f8"] for t in held]) == pytest.approx(0.80, abs=0.005)
    assert mean_of([ev[t]["baseline_split"] for t in held]) == pytest.approx(0.83, abs=0.005)
    assert all(ev[t]["rho"] == pytest.approx(1.0) for t in ev)
    assert np.isnan(ev["figure8_slow"]["baseline_f8"])
    # the paper's figure8_slow column as "measured": rho is exactly the first baseline
    f8 = {t: paper["figure8_slow"] for t in paper}
    for t, e in task_evidence(f8).items():
        if t != "figure8_slow":
            assert e["rho"] == pytest.approx(e["baseline_f8"]) and e["rho_within"] == pytest.approx(
                e["baseline_f8_within"])
    fs = fast_slow(paper)["figure8_fast/figure8_slow"]
    assert fs[5]["paper"] == pytest.approx(0.0258 / 0.0080) and fs[5]["ours"] == fs[5]["paper"]


def test_the_leave_one_out_predictor_and_the_margin_by_hand():
    toy = {"a": {1: 1.0, 2: 2.0}, "b": {1: 3.0, 2: 6.0}, "c": {1: 5.0, 2: 4.0}}
    assert loo_column(toy, "a") == {1: 4.0, 2: 5.0} and loo_column(toy, "b") == {1: 3.0, 2: 3.0}
    assert margin(0.9, {"split": 0.85, "f8": float("nan"), "loo": 0.95}) == pytest.approx(-0.05)
    assert margin(0.9, [0.5, 0.7]) == pytest.approx(0.2)
    assert np.isnan(margin(float("nan"), [0.5])) and np.isnan(margin(0.5, {"f8": float("nan")}))
    assert seed_spread([0.5, 0.7]) == pytest.approx(np.sqrt(0.02)) and np.isnan(seed_spread([0.5]))
    # eight controllers: a task whose column is the mean of the others' has loo rho 1, and the split's rho is
    # the point-biserial of ranks 1-8 against the tied split (5 of 8 bad, {1, 2, 5} ranked first)
    col = {c: float(r) for c, r in zip((1, 2, 5, 3, 4, 6, 7, 8), range(1, 9))}
    paper = {"x": col, "y": {c: 2 * v for c, v in col.items()}, "z": {c: 0.0 for c in col}}
    b = baselines(paper, "x")
    assert b["loo"] == pytest.approx(1.0) and b["split"] == pytest.approx(np.sqrt(15 / 21))  # 0.845
    assert baselines(paper, "x", within=True)["loo"] == pytest.approx(1.0)  # f8: Table 1's figure8_slow column
    ev = task_evidence({"x": col}, paper)["x"]  # the paper's own column as the measurement: rho 1, margin 0
    assert ev["rho"] == pytest.approx(1.0) and ev["margin"] == pytest.approx(0.0)
    assert ev["margin"] == pytest.approx(ev["rho"] - max(ev["baseline_split"], ev["baseline_loo"]))
    reversed_ = {c: -v for c, v in col.items()}
    assert task_evidence({"x": reversed_}, paper)["x"]["margin"] == pytest.approx(-2.0)  # rho -1, loo 1


def test_the_papers_own_leave_one_out_scores_above_the_other_baselines():
    ev = task_evidence({t: dict(row) for t, row in PAPER_TABLE1.items()})
    held = [t for t in ev if t != "figure8_slow"]
    assert mean_of([ev[t]["baseline_loo"] for t in held]) == pytest.approx(0.85, abs=0.005)  # the issue's +0.85
    assert all(ev[t]["margin"] == pytest.approx(1.0 - max(ev[t]["baseline_split"], ev[t]["baseline_loo"],
                                                         ev[t]["baseline_f8"] if t != "figure8_slow" else -1))
               for t in ev)
    assert ev["star_fast_high"]["baseline_loo"] > max(ev["star_fast_high"]["baseline_f8"],
                                                      ev["star_fast_high"]["baseline_split"])
    # the criterion: margin above the seed spread, counted over the held-out tasks
    tasks = {"figure8_slow": {"margin": 0.5, "margin_within": 0.5}, "a": {"margin": 0.10, "margin_within": -0.1},
             "b": {"margin": 0.10, "margin_within": 0.3}, "c": {"margin": -0.01, "margin_within": 0.3}}
    a = agreement(tasks, {"a": [0.1, 0.3], "b": [0.8, 0.8], "c": [0.9]}, {"b": [0.1, 0.5]})
    assert a["held_out"] == ["a", "b", "c"] and a["counts"] == 1 and a["counts_within"] == 2
    assert a["tasks"]["a"]["seed_spread"] == pytest.approx(np.sqrt(0.02)) and not a["tasks"]["a"]["counts"]
    assert a["tasks"]["b"]["counts"] and not a["tasks"]["c"]["counts"]  # equal seeds: spread 0; a loss
    assert a["tasks"]["b"]["counts_within"]  # 0.3 > std(0.1, 0.5) = 0.283
    assert np.isnan(a["tasks"]["c"]["seed_spread_within"]) and a["tasks"]["c"]["counts_within"]  # no seeds: 0
    a = agreement(tasks, {"b": [0.0, 0.3]})  # std 0.212 > 0.10: b no longer counts; a, without seeds, does
    assert a["counts"] == 1 and not a["tasks"]["b"]["counts"] and a["tasks"]["a"]["counts"]


def test_steady_offset_and_the_static_prediction(robot, exact):
    rows = [{"task": "step", "controller": 7, "seed": 0, "diverged": False,
             "trajectory": {"t": [0.0, 2.6, 3.0], "p": [[0, 0, 0], [0.01, 0, 0], [0.03, 0, 0]],
                            "p_target": [[0, 0, 0], [0.05, 0, 0], [0.05, 0, 0]]}}]
    assert add_steady_offsets(rows)[0]["steady_offset_m"] == pytest.approx(0.03)
    assert "trajectory" not in rows[0]
    bias = np.array([0, 0, 0, 0, 0.2, 0.2, 0.2])
    pre = replace(PRESETS["ideal"], torque_bias=tuple(bias))
    t = exact.terms(robot.q_default, np.zeros(robot.n))
    expected = np.linalg.norm(t.J[:3] @ np.linalg.solve(t.M, bias))
    assert static_prediction(pre, 0)["response"] == pytest.approx(expected, rel=1e-6)


def test_bench_takes_the_family_a_pinned_member_and_controller_1_anchored(tmp_path, capsys):
    out = tmp_path / "f.json"
    assert main(["bench", "--preset", "robot", "--plant", "sl_oct2011_matlab", "--tasks", "step",
                 "--controllers", "1", "7", "--seeds", "0", "1", "--workers", "1", "--c1-anchored",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "preset `robot_oct2011_matlab`" in text and "paper's figure8_slow as predictor" in text
    assert "| (1a) |" in text and "The paper: controller 5 had the smallest steady-state tracking error" in text
    js = json.loads(out.read_text())
    assert {r["member"] for r in js["rows"]} == {"sl_oct2011_matlab"}
    anchored = [r for r in js["rows"] if r.get("c1_anchored")]
    assert len(anchored) == 2 and all(r["controller"] == 1 for r in anchored)
    assert all(isinstance(r["steady_offset_m"], float) for r in js["rows"])
    f6 = js["evidence"]["fig6"]
    assert set(f6) == {"1", "7", "1a"} and "predicted" in f6["7"] and "predicted" not in f6["1"]
    printed = [r for r in js["rows"] if r["controller"] == 1 and not r.get("c1_anchored")]
    assert printed[0]["rms_position_m"] != anchored[0]["rms_position_m"]  # the two laws differ


def test_family_flags_refuse_what_does_not_fit(capsys):
    assert main(["run", "--preset", "sarcos", "--plant", "sl_oct2011_matlab", "--task", "step"]) == 2
    assert "preset 'sarcos' is not one" in capsys.readouterr().err
    assert main(["run", "--preset", "robot", "--controller", "5", "--c1-anchored", "--task", "step"]) == 2
    assert "--c1-anchored is a variant of controller 1" in capsys.readouterr().err


def test_the_family_grid_is_identical_on_a_process_pool_and_a_dask_cluster():
    from distributed import LocalCluster

    from opspace_lab.run.parallel import run_all
    from opspace_lab.studies.family import specs

    grid = specs("robot", [1, 5], ["step"], [0, 1], c1_anchored=True)
    assert [s["label"]["member"] for s in grid] == [MEMBERS[0], MEMBERS[1]] * 3
    pool = add_steady_offsets(run_all(grid, workers=2, progress=False))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        on_dask = add_steady_offsets(run_all(grid, dask=cluster.scheduler_address, progress=False))
    assert pool == on_dask
    assert pool[0]["rms_position_m"] != pool[1]["rms_position_m"]  # two members, two plants


def test_effects_and_run_take_a_pinned_member(capsys):
    assert main(["effects", "--preset", "robot", "--plant", "sl_oct2011_matlab", "--effects", "torque_bias",
                 "--levels", "0", "--controllers", "5", "--workers", "1", "--tasks", "step"]) == 0
    assert "preset `robot_oct2011_matlab`" in capsys.readouterr().out
    assert main(["run", "--preset", "robot", "--plant", "sl_oct2011_constrained", "--controller", "1",
                 "--c1-anchored", "--task", "step", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["preset"] == "robot_oct2011_constrained_c1anchored" and out["settings"]["plant"]["anchored_reference"]


def test_effects_and_family_predict_the_same_static_offset_and_the_runs_settle_there():
    """studies.effects.predicted_offset and studies.family's Fig. 6 prediction are one computation (studies.static:
    d = g_plant - g_model - bias, the controller model's J and M): on `sarcos` with 0.2 N m on each wrist joint both
    give the same number for 4 and 7 (30.0 mm), and the step runs settle there within 3 % (measured 29.94 and
    30.06 mm at seed 0). The plant's M gives 22.0 mm, 27 % under what the runs measure: it would fail here."""
    from opspace_lab.studies.effects import knob_value, predicted_offset
    from opspace_lab.studies.family import bench, fig6
    from opspace_lab.studies.static import static_offset

    pre = PRESETS["sarcos"].with_knobs(torque_bias=knob_value("torque_bias", 0.2))
    rows = bench(pre, controllers=(4, 7), tasks=("step",), seeds=(0,), workers=1, progress=False)
    f6 = fig6(rows, pre)
    for c in (4, 7):
        effects_says = predicted_offset(0.2, c, "sarcos")
        assert f6[c]["predicted"]["median"] == pytest.approx(effects_says, rel=1e-12)
        assert f6[c]["measured"]["median"] == pytest.approx(effects_says, rel=0.03)
    assert 0.029 < predicted_offset(0.2, 4, "sarcos") < 0.031
    assert static_offset(np.eye(3), 2 * np.eye(3), np.array([0.0, 3.0, 4.0]), Kp=5.0) == pytest.approx(0.5)
