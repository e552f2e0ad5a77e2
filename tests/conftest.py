import numpy as np
import pytest

import opspace_lab as osl


@pytest.fixture(scope="session")
def robot():
    return osl.load_robot()


@pytest.fixture(scope="session")
def exact(robot):
    return osl.controller_model(robot, "exact")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def random_state(robot, rng, speed=2.0):
    """A posture uniformly within the joint limits and a joint velocity in [-speed, speed] rad/s."""
    return rng.uniform(robot.q_min, robot.q_max), rng.uniform(-speed, speed, robot.n)
