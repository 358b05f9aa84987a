import os

import numpy as np
import pytest

os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")

import baselines.ddpgfd  # noqa: E402,F401  impl=ddpgfd and impl=gail join caher.algos' registry, as in caher-train
import baselines.gail  # noqa: E402,F401


@pytest.fixture(scope="session")
def push_env():
    from caher.envs import make_env

    env = make_env("FetchPush-v4")
    yield env
    env.close()


@pytest.fixture
def rng():
    return np.random.default_rng(0)


@pytest.fixture(scope="session")
def demos(tmp_path_factory):
    """A 6-episode high-quality Push demo file (seed 11), for tiny runs with demos."""
    from caher.demos import generate, save

    path = tmp_path_factory.mktemp("demos") / "push-6.npz"
    eps, meta = generate("push", "high", 6, seed=11)
    save(path, eps, meta)
    return path
