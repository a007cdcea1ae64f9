import numpy as np
import pytest

import rrnn


@pytest.fixture(scope="session")
def iiwa():
    return rrnn.Robot.iiwa14()


@pytest.fixture
def rng():
    return np.random.default_rng(20221)
