import numpy as np
import pytest

from batbot.core.world.robot import Robot


@pytest.fixture(scope="session")
def robot() -> Robot:
    return Robot("paper")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20060101)
