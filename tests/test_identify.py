"""Identification, part 1: the regressor of eq. (80) against the plant, and OLS on noise-free data."""

import mujoco
import numpy as np

import opspace_lab as osl
from opspace_lab.identify import (
    ordinary_least_squares,
    params_to_vector,
    regressor,
    vector_to_params,
)
from opspace_lab.params import make_physically_valid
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
        params[n] = osl.params.LinkParams(params[n].m, params[n].mc, params[n].I_o, visc[i])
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
    ols = ordinary_least_squares(Y, tau)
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
    from opspace_lab.identify import theta_from_virtual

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
    from opspace_lab.identify import (
        PER_LINK,
        theta_from_virtual,
        theta_order_from_pinocchio,
        theta_order_to_pinocchio,
        virtual_from_theta,
    )
    from opspace_lab.params import load_params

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
