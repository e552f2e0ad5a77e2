"""The plant's torque errors (torque_bias, coulomb, actuator_lag) and the watchdog that marks a saturated run
invalid: each knob reaches the plant and only the plant, and its effect has the size its mechanism predicts."""

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.cli import main
from opspace_lab.plant.presets import get_preset
from opspace_lab.record.reader import read_recording
from opspace_lab.run.experiment import WATCHDOG_SHARE
from opspace_lab.studies.bench import report


def test_knobs_are_checked_and_set_the_plant():
    pre = get_preset("sarcos").with_knobs(torque_bias=[0, 0, 0, 0, 0.2, 0.2, 0.2], coulomb=2.0, actuator_lag=0.003)
    assert pre.torque_bias == (0, 0, 0, 0, 0.2, 0.2, 0.2) and pre.coulomb_scale == 2.0 and pre.actuator_tau == 0.003
    np.testing.assert_array_equal(get_preset("ideal").with_knobs(torque_bias=-0.1).plant_bias(7), np.full(7, -0.1))
    for bad in ({"torque_bias": float("nan")}, {"coulomb": -1.0}, {"actuator_lag": float("inf")}):
        with pytest.raises(ValueError, match=list(bad)[0]):
            get_preset("ideal").with_knobs(**bad)
    with pytest.raises(ValueError, match="one per joint"):
        get_preset("ideal").with_knobs(torque_bias=[0.1, 0.2]).plant_bias(7)


def test_a_wrist_torque_bias_leaves_the_steady_hand_offset_that_the_task_space_loop_predicts(exact):
    """Controllers 4, 7 and 8 resist a plant torque error d only through their task-space gains: with the exact
    model, e'' + Kd e' + Kp e = -J M^-1 d, so at rest the hand is off by J M^-1 d / Kp (the mechanism the issue
    describes). Controller 5's torque null space holds the wrist more directly, and controller 1's integrated
    joint reference takes the bias up entirely."""
    d = np.zeros(7)
    d[4:] = 0.2  # [N m] on the three wrist joints
    for c in (4, 7, 8):
        r = osl.run_experiment("step", controller=c, duration=6.0, knobs={"torque_bias": d})
        t = exact.terms(r.q[-1], np.zeros(7))
        predicted = (t.J @ np.linalg.solve(t.M, d))[:3] / osl.paper_gains(c).Kp[0]
        np.testing.assert_allclose(r.p_target[-1] - r.p[-1], -predicted, atol=1e-5)  # 10 um of ~22 mm
        assert np.linalg.norm(predicted) > 0.01
    five = osl.run_experiment("step", controller=5, duration=6.0, knobs={"torque_bias": d})
    one = osl.run_experiment("step", controller=1, duration=6.0, knobs={"torque_bias": d})
    assert np.linalg.norm(five.p_target[-1] - five.p[-1]) < 0.3 * np.linalg.norm(predicted)
    assert np.linalg.norm(one.p_target[-1] - one.p[-1]) < 1e-4


def test_coulomb_scale_reaches_the_plant_friction():
    from opspace_lab.run.runner import Runner

    robot = osl.load_robot()
    base = get_preset("sarcos")
    a = Runner(robot, base, 5, osl.paper_gains(5), osl.get_task("step"))
    b = Runner(robot, base.with_knobs(coulomb=3.0), 5, osl.paper_gains(5), osl.get_task("step"))
    assert np.any(a.sim.coulomb > 0)
    np.testing.assert_allclose(b.sim.coulomb, 3.0 * a.sim.coulomb)
    assert a.model.params_name == b.model.params_name  # the controller's model is untouched


def test_actuator_lag_knob_sets_the_actuator():
    slow = osl.run_experiment("step", controller=5, duration=1.0, knobs={"actuator_lag": 0.01})
    fast = osl.run_experiment("step", controller=5, duration=1.0)
    k = int(0.52 * 1080)  # 20 ms after the step: the lagged torque lags the command
    assert np.abs(slow.tau[k] - slow.tau_cmd[k]).max() > np.abs(fast.tau[k] - fast.tau_cmd[k]).max() + 1e-3


def test_the_watchdog_marks_a_saturated_run_invalid_in_the_result_the_table_and_the_recording(tmp_path):
    # Hsu et al.'s controller with a 10 ms actuator lag on the sarcos plant: a torque-saturated limit cycle
    res = osl.run_experiment("step", controller=3, preset="sarcos", knobs={"actuator_lag": 0.01}, record=tmp_path)
    assert res.saturated > WATCHDOG_SHARE * res.control_steps and res.invalid and not res.diverged
    assert "invalid" in read_recording(res.recording).metrics() and read_recording(res.recording).metrics()["invalid"]
    ok = osl.run_experiment("step", controller=5)
    assert not ok.invalid and ok.saturated <= WATCHDOG_SHARE * ok.control_steps
    rows = [{"task": "step", "controller": 5, "seed": 0, "rms_position_m": res.rms_position, "rms_orientation": None,
             "saturated": res.saturated, "diverged": False, "invalid": True},
            {"task": "step", "controller": 6, "seed": 0, "rms_position_m": ok.rms_position, "rms_orientation": None,
             "saturated": 0, "diverged": False, "invalid": False}]
    table = report(rows, [5, 6], "ideal")
    assert " inv." in table and "inv.: invalid" in table


def test_cli_takes_the_torque_knobs(capsys):
    assert main(["run", "--task", "step", "--controller", "2", "--torque-bias", "0.1", "--coulomb", "2",
                 "--actuator-lag", "0.002", "--json"]) == 0
    out = capsys.readouterr().out
    assert '"invalid": false' in out
    assert main(["run", "--task", "step", "--torque-bias", "nan"]) == 2


def test_the_effects_prediction_on_the_plant_equals_the_controller_models_on_the_ideal_plant(exact):
    """studies.effects.predicted_offset uses the controller model's M and hand Jacobian (studies.static); on the
    ideal plant (no gravity mismatch) it must equal the same closed form on pinocchio's exact model."""
    from opspace_lab.studies.effects import WRIST, predicted_offset

    robot = osl.load_robot()
    t = exact.terms(robot.q_default, np.zeros(7))
    d = np.zeros(7)
    d[list(WRIST)] = 0.2
    expected = np.linalg.norm((t.J @ np.linalg.solve(t.M, d))[:3]) / osl.paper_gains(7).Kp[0]
    assert predicted_offset(0.2, 7, "ideal", robot) == pytest.approx(expected, rel=1e-9)


def test_effects_command_writes_json_and_a_figure_and_measures_the_offset(tmp_path, capsys):
    """A small effects study: the wrist bias raises controller 7's error to about its predicted offset and leaves
    controller 1's; the JSON holds every run and the predictions, the figure is drawn."""
    import json

    assert main(["effects", "--effects", "torque_bias", "--levels", "0", "0.2", "--controllers", "1", "7",
                 "--preset", "ideal", "--workers", "1", "--json", str(tmp_path / "e.json"),
                 "--plot", str(tmp_path / "e.png")]) == 0
    out = json.loads((tmp_path / "e.json").read_text())
    rms = {(r["controller"], r["level"]): r["rms_position_m"] for r in out["rows"]}
    pred = out["predicted_offset_m"]["7"]["0.2"]
    assert rms[(7, 0.2)] > 0.5 * pred and rms[(7, 0.2)] > 10 * rms[(7, 0.0)]
    assert abs(rms[(1, 0.2)] - rms[(1, 0.0)]) < 0.1 * pred
    assert (tmp_path / "e.png").stat().st_size > 10_000 and "torque_bias" in capsys.readouterr().out


def test_sarcos_fit_is_sarcos_plus_the_fitted_wrist_bias_only():
    from dataclasses import fields

    from opspace_lab.plant.presets import PRESETS, SARCOS_FIT_WRIST_BIAS

    fit, src = PRESETS["sarcos_fit"], PRESETS["sarcos"]
    differ = {f.name for f in fields(fit) if getattr(fit, f.name) != getattr(src, f.name)}
    assert differ == {"name", "torque_bias"}
    assert fit.torque_bias == (0.0, 0.0, 0.0, 0.0) + (SARCOS_FIT_WRIST_BIAS,) * 3 and src.torque_bias == ()


def test_the_fit_loss_and_the_stored_value_is_the_searchs_choice_among_its_neighbours():
    from opspace_lab.plant.presets import SARCOS_FIT_WRIST_BIAS
    from opspace_lab.studies.bench import PAPER_TABLE1
    from opspace_lab.studies.fit_preset import FIT_TASK, LEVELS, loss, search

    assert loss(dict(PAPER_TABLE1[FIT_TASK])) == 0.0
    assert loss({1: None, 2: 0.01}) == float("inf")
    i = LEVELS.index(SARCOS_FIT_WRIST_BIAS)
    found = search(LEVELS[i - 1:i + 2], workers=2, progress=False)
    assert found["chosen"] == SARCOS_FIT_WRIST_BIAS


@pytest.mark.parametrize("controller", range(1, 9))
def test_model_error_is_continuous_at_zero(controller):
    """A model error of 1e-6 of the named set itself (sarcos: SL's raw identification) changes the RMS by less
    than 1e-6 m, and the reported model-vs-plant errors of M and g by almost nothing."""
    a = osl.run_experiment("figure8_slow", controller=controller, preset="sarcos")
    b = osl.run_experiment("figure8_slow", controller=controller, preset="sarcos", knobs={"model_error": 1e-6})
    assert a.diverged == b.diverged
    if not a.diverged:
        assert abs(a.rms_position - b.rms_position) < 1e-6
    assert abs(a.model_error_M - b.model_error_M) < 1e-5 and abs(a.model_error_g - b.model_error_g) < 1e-5
    assert 0.03 < a.model_error_M < 0.2 and 0.01 < a.model_error_g < 0.1  # SL's two identifications differ


def test_the_diagnostic_knobs_perturb_only_the_m_or_only_the_g_the_controller_sees(robot, exact):
    rng = np.random.default_rng(3)
    only_M = osl.controller_model(robot, "exact", mass_matrix_error=0.2)
    only_g = osl.controller_model(robot, "exact", gravity_error=0.2)
    for _ in range(5):
        q, qd = rng.uniform(robot.q_min, robot.q_max), rng.normal(size=7)
        t0, tM, tg = exact.terms(q, qd), only_M.terms(q, qd), only_g.terms(q, qd)
        assert np.abs(tM.M - t0.M).max() > 1e-3 and np.allclose(tM.h, t0.h)
        assert np.allclose(tg.M, t0.M) and np.abs(tg.g - t0.g).max() > 1e-3
        np.testing.assert_allclose(tg.h - tg.g, t0.h - t0.g, atol=1e-12)  # C(q, qd) untouched
        qdd = rng.normal(size=7)
        np.testing.assert_allclose(only_M.inverse_dynamics(q, qd, qdd), tM.M @ qdd + tM.h, atol=1e-9)
        np.testing.assert_allclose(only_g.inverse_dynamics(q, qd, qdd), tg.M @ qdd + tg.h, atol=1e-9)
    with pytest.raises(ValueError, match="set one"):
        osl.controller_model(robot, "exact", mass_matrix_error=0.1, gravity_error=0.1)
    r = osl.run_experiment("step", controller=7, knobs={"gravity_error": 0.2})
    assert r.model_error_M < 1e-12 < r.model_error_g


def test_controller1_runs_every_task_with_the_robots_sensing_as_sl_ran_it():
    """With SL's sensing (21.6 Hz filter on q and q-dot), controller 1 as SL's 2019 comparison task runs it (eq. (13)
    restarted at the measured q every tick: `anchored_reference`, a named option, off in every preset) tracks all
    nine tasks in `sarcos` and `sarcos_fit`, within 20 mm and without saturating. Eq. (13) as printed, integrating
    from its own previous q_r, diverges on the orientation tasks with the same sensing: eq. (15)'s integral of the
    task error acts through K_qp on filtered positions (the mechanism; docs/family.md, "Controller 1")."""
    from dataclasses import replace

    from opspace_lab.control.tasks import TASKS
    from opspace_lab.plant.presets import PRESETS

    for preset in ("sarcos", "sarcos_fit"):
        assert not PRESETS[preset].anchored_reference  # the printed law by default
        for task in TASKS:
            res = osl.run_experiment(task, controller=1, preset=replace(PRESETS[preset], anchored_reference=True))
            assert not res.diverged and not res.invalid, (preset, task, res.message)
            assert res.rms_position < 0.020, (preset, task, res.rms_position)
    literal = replace(PRESETS["sarcos"], anchored_reference=False)
    assert osl.run_experiment("figure8_orient_slow", controller=1, preset=literal).diverged
