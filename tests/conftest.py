import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")

import baselines.ddpgfd  # noqa: E402,F401  impl=ddpgfd and impl=gail join caher.algos' registry, as in caher-train
import baselines.gail  # noqa: E402,F401

ROOT = Path(__file__).resolve().parents[1]


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def pytest_sessionstart(session):
    """A SIGTERM (a CI timeout, ``kill PID``) ends the run as Ctrl-C does: pytest then runs the fixtures'
    teardowns, which stop the MLflow servers, PostgreSQL and SLURM daemons that tests start in sessions of their
    own. Without it those outlive the run."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _interrupt)


def _child_env(env: dict | None) -> dict:
    """This process's environment with the checkout first on PYTHONPATH (a child started in a temporary folder
    imports this checkout), then ``env``'s variables set, or removed where their value is None."""
    out = dict(os.environ)
    out["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    for k, v in (env or {}).items():
        if v is None:
            out.pop(k, None)
        else:
            out[k] = v
    return out


@pytest.fixture(scope="session")
def run_python():
    """``run_python(*args, cwd=ROOT, env=None, timeout=600, check=False, popen=None)``: ``python args`` with this
    checkout importable from any ``cwd`` (``run_python("-m", "experiments.train", ...)`` is caher-train,
    ``experiments.sweep`` caher-sweep, ``experiments.tune`` caher-tune); ``env`` sets (value None: removes)
    variables of this process's environment. It returns the ended process, text stdout and stderr captured;
    ``check=True`` fails the test, with the tail of its output, on a non-zero exit. ``popen={...}`` (Popen's
    keyword arguments: stdout=, start_new_session=...) starts it instead and returns the ``Popen``."""
    def run(*args, cwd=ROOT, env: dict | None = None, timeout: float = 600, check: bool = False,
            popen: dict | None = None):
        cmd = [sys.executable, *map(str, args)]
        if popen is not None:
            return subprocess.Popen(cmd, cwd=cwd, env=_child_env(env), **popen)
        p = subprocess.run(cmd, cwd=cwd, env=_child_env(env), capture_output=True, text=True, timeout=timeout)
        if check and p.returncode != 0:
            raise AssertionError(f"python {' '.join(cmd[1:3])} ... exited {p.returncode}:\n{p.stdout[-2000:]}\n"
                                 f"{p.stderr[-3000:]}")
        return p

    return run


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
