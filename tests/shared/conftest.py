import numpy as np
import pytest

from amoebot.shared.robot import load_robot


@pytest.fixture(scope="session")
def robot():
    return load_robot()


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture
def random_shapes(robot, rng):
    """random_shapes(n) -> (n, 3) shapes uniformly inside the robot's shape limits."""

    def make(n):
        return robot.r_min + rng.uniform(size=(n, 3)) * (robot.r_max - robot.r_min)

    return make
