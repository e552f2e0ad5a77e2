"""Identification (Appendix B): the regressor of eq. (80) against the plant, the excitation and its derivatives,
OLS, the virtual parameters of eqs. (81)-(89), the consistent NLS and the convex projection, and their files."""

import mujoco
import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.live import commands
from opspace_lab.identify.regression import (
    ordinary_least_squares,
    params_to_vector,
    regression_from_rows,
    regressor,
    vector_to_params,
)
from opspace_lab.model.params import LinkParams, make_physically_valid
from tests.conftest import random_state


def _plant_data(robot, rng, samples=150):
    """Noise-free (q, q-dot, q-ddot, tau) of the ideal plant (MuJoCo, with joint damping as viscous friction)."""
    m = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
    visc = np.array([0.2, 0.3, 0.05, 0.1, 0.02, 0.07, 0.09])
    m.dof_damping[:] = visc
    d = mujoco.MjData(m)
    rows = []
    for _ in range(samples):
        q, qd = random_state(robot, rng, 1.5)
        qdd = rng.normal(size=7) * 3
        d.qpos[:], d.qvel[:], d.qacc[:] = q, qd, qdd
        mujoco.mj_inverse(m, d)
        rows.append((q, qd, qdd, d.qfrc_inverse.copy()))
    return rows, visc


def test_regressor_times_true_parameters_is_the_plants_inverse_dynamics(robot, exact, rng):
    rows, visc = _plant_data(robot, rng, 30)
    params = {n: p for n, p in exact.link_params().items()}
    for i, n in enumerate(robot.joint_names):
        params[n] = LinkParams(params[n].m, params[n].mc, params[n].I_o, visc[i])
    phi = params_to_vector(params, robot.joint_names)
    for q, qd, qdd, tau in rows:
        np.testing.assert_allclose(regressor(exact, q, qd, qdd) @ phi, tau, atol=1e-9)
    back = vector_to_params(phi, robot.joint_names)
    np.testing.assert_allclose(params_to_vector(back, robot.joint_names), phi)


def test_ols_predicts_noise_free_torques_to_machine_precision(robot, exact, rng):
    rows, _ = _plant_data(robot, rng)
    fit, held = rows[:120], rows[120:]
    Y = np.vstack([regressor(exact, q, qd, qdd) for q, qd, qdd, _ in fit])
    tau = np.concatenate([t for *_, t in fit])
    ols = ordinary_least_squares(regression_from_rows(Y, tau))
    assert ols.residual_rms < 1e-9
    assert ols.rank < Y.shape[1]  # a serial arm's inertial parameters are not all identifiable
    assert 0 in ols.unidentifiable  # the first link's mass does not enter its torques
    for q, qd, qdd, t in held:
        np.testing.assert_allclose(regressor(exact, q, qd, qdd) @ ols.phi, t, atol=1e-8)
    # OLS gives no guarantee of physical validity: its minimum-norm estimate is rarely a valid set
    est = vector_to_params(ols.phi, robot.joint_names)
    assert not all(p.is_physically_valid() for p in est.values())
    assert all(make_physically_valid(p).is_physically_valid() for p in est.values())


def test_virtual_parameters_always_give_a_consistent_link(rng):
    """Property test of eqs. (81)-(89): random virtual vectors -> m > 0, d >= 0, positive semi-definite COM
    inertia, and theta is the parallel-axis image of that COM inertia."""
    from opspace_lab.identify.consistent import theta_from_virtual

    for _ in range(500):
        v = rng.normal(size=11) * rng.choice([0.01, 0.3, 3.0])
        t = theta_from_virtual(v)
        m, c = t[0], t[1:4] / t[0]
        assert m > 0 and t[10] >= 0
        I_o = np.array([[t[4], t[5], t[6]], [t[5], t[7], t[8]], [t[6], t[8], t[9]]])
        I_c = I_o - m * (c @ c * np.eye(3) - np.outer(c, c))
        assert np.linalg.eigvalsh(I_c).min() >= -1e-12 * max(1.0, np.abs(I_c).max())
        L = np.array([[v[4], 0, 0], [v[5], v[7], 0], [v[6], v[8], v[9]]])
        np.testing.assert_allclose(I_c, L @ L.T, atol=1e-10 * max(1.0, np.abs(I_c).max()))


def test_virtual_parameters_round_trip_on_valid_sets(robot, rng):
    from opspace_lab.identify.consistent import (
        theta_from_virtual,
        theta_order_from_pinocchio,
        theta_order_to_pinocchio,
        virtual_from_theta,
    )
    from opspace_lab.identify.regression import PER_LINK
    from opspace_lab.model.params import load_params

    sl = load_params(robot.params_dir / "sl_jan2012_constrained.txt", robot.joint_names)
    phi = params_to_vector({n: make_physically_valid(p) for n, p in sl.items()}, robot.joint_names)
    for i in range(7):
        theta = theta_order_from_pinocchio(phi[PER_LINK * i:PER_LINK * (i + 1)])
        v = virtual_from_theta(theta)
        np.testing.assert_allclose(theta_from_virtual(v), theta, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(theta_order_to_pinocchio(theta), phi[PER_LINK * i:PER_LINK * (i + 1)])
    raw = params_to_vector(sl, robot.joint_names)  # a massless link has no virtual parameters
    import pytest

    with pytest.raises(ValueError, match="need m > 0"):
        virtual_from_theta(theta_order_from_pinocchio(raw[:PER_LINK]))


def test_virtual_jacobian_matches_finite_differences(rng):
    from opspace_lab.identify.consistent import theta_from_virtual, virtual_jacobian

    for _ in range(20):
        v = rng.normal(size=11)
        h = 1e-6
        fd = np.array([(theta_from_virtual(v + h * e) - theta_from_virtual(v - h * e)) / (2 * h)
                       for e in np.eye(11)]).T
        np.testing.assert_allclose(virtual_jacobian(v), fd, atol=1e-8)


# -- excitation ---------------------------------------------------------------------------------------------------

def test_excitation_trajectory_is_smooth_within_limits_and_its_derivatives_are_right(robot):
    from opspace_lab.identify.excitation import LIMIT_MARGIN, excitation_trajectory

    traj = excitation_trajectory(robot, 30.0, seed=3)
    ts = np.arange(0.0, 30.0, 0.01)
    q = np.array([traj(t)[0] for t in ts])
    span = robot.q_max - robot.q_min
    assert np.all(q >= robot.q_min + 0.99 * LIMIT_MARGIN * span) and np.all(q <= robot.q_max - 0.99 * LIMIT_MARGIN * span)
    assert np.ptp(q, axis=0).min() > 0.3 * span.min()  # every joint moves
    np.testing.assert_allclose(traj(0.0)[0], robot.q_default)
    assert np.abs(traj(0.0)[1]).max() == 0 and np.abs(traj(0.0)[2]).max() == 0  # starts at rest
    h = 1e-5
    for t in (1.3, 7.77, 19.2, 28.0):
        q0, qd, qdd = traj(t)
        np.testing.assert_allclose((traj(t + h)[0] - traj(t - h)[0]) / (2 * h), qd, atol=1e-6)
        np.testing.assert_allclose((traj(t + h)[1] - traj(t - h)[1]) / (2 * h), qdd, atol=1e-4)


def test_zero_phase_filter_has_no_lag():
    from opspace_lab.identify.excitation import zero_phase

    t = np.arange(0, 10, 1 / 1080)
    x = np.sin(2 * np.pi * 1.0 * t)[:, None] + 0.1 * np.sin(2 * np.pi * 200 * t)[:, None]
    y = zero_phase(x, 10.0 / 540.0)
    mid = slice(1080, -1080)
    np.testing.assert_allclose(y[mid, 0], np.sin(2 * np.pi * t[mid]), atol=2e-3)  # 1 Hz passes, unshifted


@pytest.fixture(scope="module")
def ideal_fit(robot, exact):
    """Noise-free excitation data of the ideal plant with a 0.8 kg payload (so the truth is not the MJCF's)."""
    from opspace_lab.identify.consistent import nonlinear_least_squares
    from opspace_lab.identify.excitation import collect, derivatives
    from opspace_lab.identify.regression import regression

    log = collect("ideal", 12.0, seed=1, payload=0.8)
    fit, held = derivatives(log, None).split(0.75)
    reg = regression(exact, fit.q, fit.qd, fit.qdd, fit.tau)
    hreg = regression(exact, held.q, held.qd, held.qdd, held.tau)
    ols = ordinary_least_squares(reg)
    return log, reg, hreg, ols, nonlinear_least_squares(reg, ols.phi)


def test_noise_free_derivatives_are_exact_and_the_plant_truth_includes_the_payload(robot, ideal_fit):
    log, reg, hreg, *_ = ideal_fit
    truth = params_to_vector(log.truth, robot.joint_names)
    assert log.truth["R_WAA"].m > 0.8 and log.meta["limit_contacts"] == 0
    assert reg.rms(truth) < 1e-9 and hreg.rms(truth) < 1e-9  # [N m], torques up to ~25 N m


def test_both_estimators_predict_noise_free_torques_to_near_machine_precision(robot, ideal_fit):
    from opspace_lab.identify.consistent import link_validity, strictly_consistent

    log, reg, hreg, ols, nls = ideal_fit
    assert ols.rank == 52 and len(ols.unidentifiable) > 0
    assert hreg.rms(ols.phi) < 1e-9
    assert nls.converged and hreg.rms(nls.phi) < 1e-9
    final = strictly_consistent(nls.phi)
    assert hreg.rms(final) < 1e-7
    assert all(link_validity(final[11 * i:11 * i + 11])["consistent"] for i in range(robot.n))
    assert not all(link_validity(ols.phi[11 * i:11 * i + 11])["consistent"] for i in range(robot.n))


def test_convex_projection_is_strictly_inside_the_set_and_fits_noise_free_data(robot, ideal_fit):
    """The barrier method's iterates stay strictly inside every link's LMI; on exact data it reaches 1e-5 N m (its
    ridge, not its gap, limits it; the NLS gets to 1e-9 on the same data)."""
    from opspace_lab.identify.consistent import consistency_lmi, convex_projection

    _, reg, hreg, ols, nls = ideal_fit
    proj = convex_projection(reg, ols.phi)
    assert proj.converged and hreg.rms(proj.phi) < 1e-5
    for i in range(robot.n):
        p = proj.phi[11 * i:11 * i + 11]
        assert np.linalg.eigvalsh(consistency_lmi(p)).min() > 0 and p[10] > 0


@pytest.fixture(scope="module")
def noisy_fit(tmp_path_factory):
    """The case Appendix B warns of: 5 s of excitation on the sarcos plant with 2 mrad joint noise."""
    from opspace_lab.identify.excitation import collect, save_log
    from opspace_lab.identify.fit import fit

    d = tmp_path_factory.mktemp("noisy")
    save_log(d / "data.npz", collect("sarcos", 5.0, seed=0, sensor_noise=2e-3))
    return d, fit(d / "data.npz", d / "fit")


def test_with_noise_ols_goes_indefinite_where_the_consistent_estimates_stay_valid(robot, noisy_fit):
    from opspace_lab.identify.consistent import link_validity
    from opspace_lab.identify.report import min_mass_matrix_eigenvalue
    from opspace_lab.model.params import load_params

    _, summary = noisy_fit
    eig = {k: min_mass_matrix_eigenvalue(robot, path, 500)[0] for k, path in summary["files"].items()}
    assert eig["ols"] < 0  # OLS: M(q) not positive definite somewhere within the limits
    for k in ("consistent", "projected"):
        phi = params_to_vector(load_params(summary["files"][k], robot.joint_names), robot.joint_names)
        assert all(link_validity(phi[11 * i:11 * i + 11])["consistent"] for i in range(robot.n)), k
        assert eig[k] > 0, k
    ols = params_to_vector(load_params(summary["files"]["ols"], robot.joint_names), robot.joint_names)
    assert not any(link_validity(ols[11 * i:11 * i + 11])["consistent"] for i in range(robot.n))
    # the projection is the global optimum of the consistent fit: no worse than the NLS, which may stop short
    assert summary["fit_rms"]["projected"] <= summary["fit_rms"]["consistent"] * (1 + 1e-6)
    assert summary["fit_rms"]["ols"] < summary["fit_rms"]["projected"]  # OLS fits its data best, by definition


def test_ols_model_destabilises_a_controller_the_consistent_model_runs(noisy_fit):
    _, summary = noisy_fit
    with_ols = osl.run_experiment("step", 5, preset="sarcos", params=summary["files"]["ols"])
    with_consistent = osl.run_experiment("step", 5, preset="sarcos", params=summary["files"]["consistent"])
    assert with_ols.diverged and not with_consistent.diverged
    assert with_consistent.rms_position < 0.02


def test_identify_cli_collect_fit_report(tmp_path, capsys):
    import json

    from opspace_lab.cli import main

    assert main(["identify", "collect", "--preset", "ideal", "--duration", "6", "-o", str(tmp_path / "d.npz")]) == 0
    assert main(["identify", "fit", str(tmp_path / "d.npz"), "-o", str(tmp_path / "fit")]) == 0
    fit = json.loads((tmp_path / "fit" / "fit.json").read_text())
    assert fit["cutoff_hz"] is None and fit["fit_rms"]["consistent"] < 1e-7
    assert main(["identify", "report", str(tmp_path / "fit"), "--tasks", "step", "--controllers", "5",
                 "--postures", "50", "--workers", "1", "--json", str(tmp_path / "r.json")]) == 0
    rep = json.loads((tmp_path / "r.json").read_text())
    assert set(rep["estimates"]) == {"truth", "preset", "ols", "consistent", "projected"}
    assert rep["estimates"]["truth"]["base_param_error"] == 0.0
    assert rep["estimates"]["consistent"]["base_param_error"] < 1e-6
    assert all(e["bench"][0]["task"] == "step" for e in rep["estimates"].values())
    assert "Identification report" in capsys.readouterr().out
    assert main(["identify", "fit", str(tmp_path / "missing.npz")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_fitted_files_load_in_the_model_and_the_lab(robot, noisy_fit, tmp_path):
    from opspace_lab.live.lab import REBUILD_INTERVAL, Lab

    _, summary = noisy_fit
    for path in summary["files"].values():
        osl.controller_model(robot, params=path)  # every estimate loads, the indefinite OLS one too
    clock = [0.0]
    lab = Lab(robot, recordings=None, clock=lambda: clock[0])
    clock[0] += REBUILD_INTERVAL  # a model change rebuilds the plant: at most one per interval
    lab.post(commands.SetParams(summary["files"]["consistent"]))
    lab.tick(50)
    assert lab.arm.runner.model.params_name == summary["files"]["consistent"]
    lab.stop()
