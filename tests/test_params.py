"""Inertial parameter algebra: the parallel-axis theorem and physical validity (Appendix B's constraints)."""

import numpy as np

from opspace_lab.model.params import (
    LinkParams,
    from_com,
    load_params,
    make_physically_valid,
    make_physically_valid_keeping_first_moment,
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


SL_BLOCKS = {  # every identification of SL's (wonjsohn/sarcos) two LinkParameters.cf, by the file and block it names
    "sl_identified": ("masterUser/config/LinkParameters.cf", "first", "Jan 10, 2012: SVD physically constraint with metric, with reduced data set from inital data collection -- works the best"),
    "sl_jan2012_constrained": ("masterUser/config/LinkParameters.cf", "second", "Jan 10, 2012: SVD physically constraint with metric"),
    "sl_oct2011_constrained": ("masterUser/config/Old_Backup/LinkParameters.cf", "first", "Oct 31, 2011: SVD physically constraint with metric"),
    "sl_oct2011_matlab": ("masterUser/config/Old_Backup/LinkParameters.cf", "second", "Oct 31, 2011: SVD physically constraint with metric using matlab optimization"),
    "sl_oct2011_unconstrained": ("masterUser/config/Old_Backup/LinkParameters.cf", "third", "Oct 31, 2011: SVD physically unconstraint"),
}


def test_every_sl_identification_is_a_file_with_its_provenance(robot):
    """Each file's header names SL's file, the block's place in it and its comment verbatim (checked against
    wonjsohn/sarcos at 979c5fb: the Oct 31, 2011 blocks are in Old_Backup/), and dates it against the paper."""
    for name, (sl_file, nth, block) in SL_BLOCKS.items():
        path = robot.params_dir / f"{name}.txt"
        header = " ".join(line[2:] for line in path.read_text().splitlines() if line.startswith("# "))
        assert f'Source: wonjsohn/sarcos, {sl_file}, its {nth} block, "{block}"' in header, name
        assert "after the paper (IJRR 27(6), June 2008)" in header, name
        assert set(load_params(path, robot.joint_names)) == set(robot.joint_names)
    oct1 = load_params(robot.params_dir / "sl_oct2011_constrained.txt", robot.joint_names)
    assert oct1["R_HR"].m == 6.802438 and oct1["R_HR"].coulomb == 0.000334  # values read back
    free = load_params(robot.params_dir / "sl_oct2011_unconstrained.txt", robot.joint_names)
    assert free["R_HR"].viscous == -0.135977 and free["R_WR"].I_o[2, 2] == -0.016493


def test_a_massless_link_keeps_its_first_moment(robot, rng):
    """make_physically_valid_keeping_first_moment: a valid body with the same first moment (the gravity torque of
    a link about a fixed point), where make_physically_valid drops it; a link with mass is projected as before."""
    matlab = load_params(robot.params_dir / "sl_oct2011_matlab.txt", robot.joint_names)
    for name in ("R_SFE", "R_SAA"):
        p = matlab[name]
        assert p.m == 0 and np.linalg.norm(p.mc) > 0.2
        v = make_physically_valid_keeping_first_moment(p)
        assert v.is_physically_valid() and v.m > 0
        np.testing.assert_allclose(v.mc, p.mc, rtol=1e-12)
        assert np.linalg.norm(make_physically_valid(p).mc) < 1e-12  # the lab's projection drops it
    for _ in range(20):
        h = rng.normal(size=3) * 0.1
        A = rng.normal(size=(3, 3)) * 0.05
        p = LinkParams(0.0, h, A @ A.T)
        v = make_physically_valid_keeping_first_moment(p)
        assert v.is_physically_valid()
        np.testing.assert_allclose(v.mc, h, rtol=1e-10)
    q = _random_valid(rng)
    np.testing.assert_array_equal(make_physically_valid_keeping_first_moment(q).I_o, make_physically_valid(q).I_o)
