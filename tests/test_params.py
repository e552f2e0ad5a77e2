"""Inertial parameter algebra: the parallel-axis theorem and physical validity (Appendix B's constraints)."""

import numpy as np

from opspace_lab.model.params import (
    LinkParams,
    from_com,
    load_params,
    make_physically_valid,
    save_params,
    second_moment,
)


def _random_valid(rng):
    """A random physically valid link: PSD second moment, positive mass, COM within 0.2 m."""
    A = rng.normal(size=(3, 3)) * 0.05
    sigma = A @ A.T + 1e-5 * np.eye(3)
    m = rng.uniform(0.1, 5)
    return from_com(m, rng.uniform(-0.2, 0.2, 3), np.trace(sigma) * np.eye(3) - sigma, rng.uniform(0, 1))


def test_parallel_axis_round_trip(rng):
    for _ in range(20):
        p = _random_valid(rng)
        q = from_com(p.m, p.c, p.I_c, p.viscous)
        np.testing.assert_allclose(q.I_o, p.I_o, atol=1e-14)
        np.testing.assert_allclose(q.mc, p.m * p.c, atol=1e-14)
        assert p.is_physically_valid()


def test_projection_keeps_mass_and_com_and_is_valid(rng):
    for _ in range(50):
        p = LinkParams(rng.uniform(0.1, 3), rng.normal(size=3) * 0.1, rng.normal(size=(3, 3)) * 0.01)
        p = LinkParams(p.m, p.mc, 0.5 * (p.I_o + p.I_o.T))
        v = make_physically_valid(p)
        assert v.is_physically_valid()
        assert v.m == p.m
        np.testing.assert_allclose(v.c, p.c, atol=1e-14)
        assert np.linalg.eigvalsh(second_moment(v.I_c)).min() >= 1e-6 * (1 - 1e-9)


def test_projection_leaves_a_valid_set_unchanged(rng):
    p = _random_valid(rng)
    np.testing.assert_allclose(make_physically_valid(p).I_o, p.I_o, atol=1e-12)


def test_save_load_round_trip(robot, tmp_path):
    sl = load_params(robot.params_dir / "sl_identified.txt", robot.joint_names)
    save_params(tmp_path / "x.txt", sl, header="round trip")
    back = load_params(tmp_path / "x.txt", robot.joint_names)
    for name in robot.joint_names:
        np.testing.assert_allclose(back[name].I_o, sl[name].I_o, atol=1e-15)
        assert back[name].m == sl[name].m
