import numpy as np
import pytest

from batbot.core.config import ExperimentConfig, load_config
from batbot.core.paths import DATA_DIR
from batbot.core.world.robot import Robot


@pytest.fixture(scope="session")
def robot() -> Robot:
    return Robot("paper")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20060101)


@pytest.fixture(scope="session")
def paper() -> ExperimentConfig:
    """The paper's experiment config as shipped (data/configs/paper.toml)."""
    return load_config(DATA_DIR / "configs" / "paper.toml")
