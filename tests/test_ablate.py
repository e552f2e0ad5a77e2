"""The family's error taken apart (studies.ablate, run.plant_terms, `opspace-lab ablate`; issue 39, item 1)."""

import json
from dataclasses import fields, replace

import mujoco
import numpy as np
import pytest

from opspace_lab.cli import build_parser, main, reference_markdown
from opspace_lab.control.gains import paper_gains
from opspace_lab.control.tasks import get_task
from opspace_lab.plant.presets import PRESETS
from opspace_lab.run.plant_terms import from_plant
from opspace_lab.run.runner import Runner
from opspace_lab.studies.ablate import (
    VARIANTS,
    five_smallest,
    group_ratio,
    speed,
    speed_verdict,
    split_verdict,
    variant,
)
from opspace_lab.studies.bench import PAPER_TABLE1

ROBOT = PRESETS["robot"]


def _runner(robot, pre, seed=1):
    return Runner(robot, pre, 4, paper_gains(4, "high"), get_task("step"), seed=seed)


def _mujoco_terms(sim, q, qd):
    """The plant's M(q), g(q) and C(q, qd) + g(q) from MuJoCo itself."""
    d = mujoco.MjData(sim.model)
    d.qpos[sim.qpos_adr], d.qvel[:] = q, 0.0
    mujoco.mj_forward(sim.model, d)
    M = np.zeros((sim.model.nv, sim.model.nv))
    mujoco.mj_fullM(sim.model, d, M)
    g = d.qfrc_bias[sim.dof_adr].copy()
    d.qvel[sim.dof_adr] = qd
    mujoco.mj_forward(sim.model, d)
    return M[np.ix_(sim.dof_adr, sim.dof_adr)], g, d.qfrc_bias[sim.dof_adr].copy()


@pytest.mark.parametrize("terms", ["g", "M", "all"])
def test_the_model_given_the_plants_terms_is_the_plant_there_and_the_identified_set_elsewhere(robot, terms):
    """plant_g: g(q) the plant's to 1e-9 N m, M and C exactly the identified model's; plant_M: M the plant's, C + g
    the model's; all: M and C + g the plant's, at random states of seed 1's plant (an Oct 2011 member)."""
    split = _runner(robot, replace(ROBOT, model_from_plant=terms))
    ident = _runner(robot, ROBOT).model
    model, rng = split.model, np.random.default_rng(3)
    for _ in range(4):
        q, qd = robot.q_default + 0.3 * rng.standard_normal(robot.n), rng.standard_normal(robot.n)
        M_p, g_p, h_p = _mujoco_terms(split.sim, q, qd)
        t, t0 = model.terms(q, qd), ident.terms(q, qd)
        g, g0 = model.gravity(q), ident.gravity(q)
        assert np.abs(g0 - g_p).max() > 0.1  # the family's error is there to remove
        if terms in ("g", "all"):
            np.testing.assert_allclose(g, g_p, atol=1e-9)
        else:
            np.testing.assert_array_equal(g, g0)
        np.testing.assert_allclose(t.M, M_p if terms in ("M", "all") else t0.M, atol=1e-9)
        coriolis, coriolis0 = t.h - g, t0.h - g0
        np.testing.assert_allclose(coriolis, h_p - g_p if terms == "all" else coriolis0, atol=1e-9)
        # controller 1's RNEA at its reference: M qdd + C + g of the same terms
        qdd = rng.standard_normal(robot.n)
        np.testing.assert_allclose(model.inverse_dynamics(q, qd, qdd), t.M @ qdd + t.h, atol=1e-8)


def test_from_plant_refuses_an_unknown_term_and_a_diagnostic(robot):
    runner = _runner(robot, ROBOT)
    with pytest.raises(ValueError, match="model_from_plant must be one of 'g', 'M', 'all'.*got 'C'"):
        from_plant(runner.model, runner.sim, "C")
    with pytest.raises(ValueError, match="cannot be combined with the mass_matrix_error or gravity_error"):
        _runner(robot, replace(ROBOT, model_from_plant="g", gravity_error=0.1))


def test_each_variant_changes_only_its_part():
    base = {f.name: getattr(ROBOT, f.name) for f in fields(ROBOT)}
    for name, changes in VARIANTS.items():
        v = variant("robot", name)
        now = {f.name: getattr(v, f.name) for f in fields(v)}
        changed = {k for k in base if now[k] != base[k]} - {"name"}
        assert changed == {k for k in changes if changes[k] != base[k]}, name
        assert v.plant_members == ROBOT.plant_members and v.unknown_physics == ROBOT.unknown_physics
    assert variant("robot", "ideal_sensing").actuator_tau == ROBOT.actuator_tau > 0  # actuation is not sensing
    assert variant("robot", "family") == ROBOT
    with pytest.raises(ValueError, match="unknown ablation variant 'nope'; allowed: family, plant_g"):
        variant("robot", "nope")
    help_text = reference_markdown()
    assert all(name in help_text for name in VARIANTS)  # the literal --variants help names every variant
    assert build_parser().parse_args(["ablate"]).preset == "robot"


def test_the_criteria_functions_on_tables_known_by_hand():
    assert group_ratio({1: 1.0, 2: 2.0, 5: 3.0, 3: 4.0, 4: 4.0, 6: 6.0, 7: 8.0, 8: 9.0}) == pytest.approx(3.0)
    assert np.isnan(group_ratio({3: 1.0}))
    paper = speed({t: dict(row) for t, row in PAPER_TABLE1.items()})
    assert paper["S"] == pytest.approx(1.3387, abs=1e-4) and paper["cells"] == 20 and paper["shows"]
    assert paper["cells_above"] == 18  # all but 1.032 and 1.035 (the third is 1.053)
    flat = speed({t: {c: 0.01 for c in range(1, 9)} for t in PAPER_TABLE1})
    assert flat["S"] == pytest.approx(1.0) and not flat["shows"]
    assert five_smallest({1: 0.0, 2: 5e-3, 5: 3e-3, 3: 0.03, 4: 0.02, 6: 0.04, 9: 1e-9}) == [1, 5, 2, 4, 3]

    def summ(held, ratio, shows):
        return {"split": {"held_count": held, "group_ratio": {t: ratio for t in range(9)},
                          "median_group_ratio": ratio}, "speed": {"shows": shows}}

    family = summ(7, 4.0, False)
    assert split_verdict(summ(1, 1.2, False), family) == "makes"
    assert split_verdict(summ(3, 1.2, False), family) == "contributes"  # held on 3: not gone, but 1.2 < 2.67
    assert split_verdict(summ(7, 3.0, False), family) == "does not matter"
    assert speed_verdict(summ(1, 1.0, True), family) == "masks"
    assert speed_verdict(summ(1, 1.0, False), summ(7, 4.0, True)) == "makes"
    assert speed_verdict(summ(1, 1.0, False), family) == "neither"


def test_ablate_small_the_plants_g_removes_the_static_offset(tmp_path, capsys):
    """The CLI on two tasks, five controllers, one seed and 2.5 s a run: its JSON per variant, and the property
    the ablation exists to show: with the plant's g the bad group's offset after the step is gone (family 20+ mm),
    while friction and sensing leave it within 5 %."""
    out = tmp_path / "a.json"
    assert main(["ablate", "--tasks", "step", "figure8_fast", "--controllers", "1", "3", "4", "5", "7",
                 "--seeds", "1", "--duration", "2.5", "--workers", "2", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| plant_g |" in text and "split / speed verdict" in text
    js = json.loads(out.read_text())
    assert list(js["variants"]) == list(VARIANTS) and js["settings"]["duration"] == 2.5
    assert len(js["rows"]) == 6 * 2 * 5 and {r["variant"] for r in js["rows"]} == set(VARIANTS)
    for v in js["variants"].values():
        assert set(v["rho"]) == {"step", "figure8_fast"} and "mean_rho" in v and "rho_within" in v
        e = v["evidence"]["table1"]["tasks"]["step"]
        assert e["margin"] == pytest.approx(e["rho"] - max(e["baseline_split"], e["baseline_f8"], e["baseline_loo"]))
        assert "figure8_fast/figure8_slow" not in v["speed"]["ratios"]  # figure8_slow did not run
        assert len(v["fig6"]["five_smallest"]) == 5
    offset = {name: v["fig6"]["steady_offset_m"] for name, v in js["variants"].items()}
    for c in ("3", "4", "7"):
        assert offset["family"][c] > 0.02 and offset["plant_g"][c] < 1e-3, c
        for name in ("no_friction", "ideal_sensing"):
            assert offset[name][c] == pytest.approx(offset["family"][c], rel=0.05), (name, c)
    assert js["variants"]["plant_g"]["verdict"]["split"] in ("makes", "contributes")


def test_with_the_plants_m_the_closed_form_predicts_the_offset(robot):
    """plant_M leaves d = g_plant - g_model: the step settles |J M^-1 d| / Kp off with M the plant's (now the
    controller's own), measured 0.85-0.93 of it for 4 on seeds 1 and 2 (the Oct 2011 members; the family's model
    M predicts 51-60 mm for offsets of 29-32 mm)."""
    from opspace_lab.studies.ablate import ablate
    from opspace_lab.studies.static import static_offset, static_prediction

    rows = ablate(tasks=["step"], controllers=[4], seeds=[1, 2], variants=["plant_M"], workers=1, progress=False)
    Kp = paper_gains(4, "high").Kp[0]
    for r in rows:
        model = _runner(robot, variant("robot", "plant_M"), r["seed"]).model
        t = model.terms(robot.q_default, np.zeros(robot.n))
        d = np.array(static_prediction(ROBOT, r["seed"])["d"])
        predicted = static_offset(t.J, t.M, d, Kp)
        assert 0.75 < r["steady_offset_m"] / predicted < 1.05, (r["seed"], r["steady_offset_m"], predicted)
        assert static_prediction(ROBOT, r["seed"])["response"] / Kp > 2.5 * predicted  # the model's M: 3.6x, 5.4x
