import os

import numpy as np
import pytest

os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")


@pytest.fixture(scope="session")
def push_env():
    from caher.envs import make_env

    env = make_env("FetchPush-v4")
    yield env
    env.close()


@pytest.fixture
def rng():
    return np.random.default_rng(0)
