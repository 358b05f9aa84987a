"""Bad input fails before training, in one line that names the fix, with exit code 2 and no traceback
(caher.validate). Hydra's own config errors (unknown key, wrong type) exit 1: see tests/test_train.py."""

import hashlib
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import mlflow
import pytest

ROOT = Path(__file__).parents[1]
TINY = ["train.epochs=1", "train.episodes_per_epoch=4", "train.updates_per_cycle=5", "train.eval_episodes=2",
        "train.progress=false", "train.torch_threads=1"]


def run(module, args, cwd, timeout=300):
    """``python -m module args`` in ``cwd`` (a tmp dir: a SQLite store's artifacts go to ``./mlruns`` there)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)}
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=timeout)


def assert_refused(p, needle):
    assert p.returncode == 2, p.stderr[-2000:]
    assert "Traceback" not in p.stderr, p.stderr[-2000:]
    lines = [x for x in p.stderr.splitlines() if x.strip()]
    assert lines and lines[-1].startswith("caher-") and needle in lines[-1], p.stderr[-2000:]


BAD = [
    ("demos.ratio=a:b", "demos.ratio='a:b'"),
    ("demos.ratio=0:0", "demos.ratio='0:0' gives a batch no rows: at least one part must be positive"),
    ("demos.ratio=-1:1", "demos.ratio='-1:1' has a negative part"),
    ("demos.count=-5", "use demos.count=0 for no demos"),
    ("train.epochs=0", "train.epochs=0 must be at least 1"),
    ("train.episodes_per_epoch=-2", "train.episodes_per_epoch=-2 must be at least 1"),
    ("train.eval_episodes=-1", "train.eval_episodes=-1 must be at least 1"),
    ("caher.lambda_h=0", "caher.lambda_h=0.0 is outside (0, 1]"),
    ("caher.lambda_h=1.5", "caher.lambda_h=1.5 is outside (0, 1]"),
    ("replay.relabel_prob=1.2", "replay.relabel_prob=1.2 is outside [0, 1]"),
    ("replay.relabel_prob=-0.1", "replay.relabel_prob=-0.1 is outside [0, 1]"),
    ("agent.policy_delay=0", "agent.policy_delay=0 must be at least 1"),
    ("agent.learner=ppo", "impl=core does not run agent.learner=ppo"),
]


@pytest.fixture(scope="module")
def refused(request, tmp_path_factory):
    """The selected BAD commands, three at a time (each one is mostly interpreter start-up): {bad: (process, dir)}."""
    from concurrent.futures import ThreadPoolExecutor

    selected = {i.callspec.params.get("bad") for i in request.session.items
                if i.module is request.module and getattr(i, "callspec", None)} - {None}  # other files' "bad" params are lists

    def one(bad):
        d = tmp_path_factory.mktemp("bad")
        return bad, (run("experiments.train", ["algo=td3_her", "task=reach", *TINY, bad, f"hydra.run.dir={d}/run",
                                               f"mlflow.tracking_uri=sqlite:///{d}/mlruns.db"], d), d)

    with ThreadPoolExecutor(3) as pool:
        return dict(pool.map(one, [b for b, _ in BAD if b in selected]))


@pytest.mark.parametrize("bad, needle", BAD)
def test_bad_value_is_refused_before_training(refused, bad, needle):
    p, d = refused[bad]
    assert_refused(p, needle)
    assert not (d / "mlruns.db").exists() and not (d / "run" / "checkpoint.pt").exists()


@pytest.mark.parametrize("server", ["refusing", "silent"])
def test_unreachable_tracking_server_fails_fast(tmp_path, server):
    with socket.socket() as s:  # closed after the test, on failure too
        s.bind(("127.0.0.1", 0))
        uri = f"http://127.0.0.1:{s.getsockname()[1]}"
        if server == "silent":
            s.listen(8)  # connections are accepted by the kernel, no reply ever comes
        else:
            s.close()  # nothing listens there
        t0 = time.monotonic()
        p = run("experiments.train", ["algo=td3_her", "task=reach", *TINY, f"hydra.run.dir={tmp_path}/run",
                                      f"mlflow.tracking_uri={uri}"], tmp_path)
    assert_refused(p, f"mlflow.tracking_uri={uri} does not answer")
    assert "make mlflow-server" in p.stderr
    assert time.monotonic() - t0 < 90  # MLflow's own client would retry for minutes


@pytest.mark.parametrize("bad, needle", [("agent.policy_delay=0", "agent.policy_delay=0 must be at least 1"),
                                         ("tracking_uri=http://127.0.0.1:9", "does not answer")])
def test_tune_refuses_bad_input_before_any_trial(tmp_path, bad, needle):
    p = run("experiments.tune", ["trials=1", "task=reach", f"storage=sqlite:///{tmp_path}/optuna.db", "demos.count=0", *TINY,
                                 f"runs_dir={tmp_path}/runs", f"tracking_uri=sqlite:///{tmp_path}/mlruns.db", bad], tmp_path)
    assert_refused(p, needle)
    assert not (tmp_path / "optuna.db").exists()


# -- resume ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def earlier_run(tmp_path_factory):
    """One finished tiny run: its dir, its store, and what must survive a refused resume."""
    d = tmp_path_factory.mktemp("earlier")
    store = f"sqlite:///{d}/mlruns.db"
    p = run("experiments.train", ["algo=td3_her", "task=reach", *TINY, f"hydra.run.dir={d}/run",
                                  f"mlflow.tracking_uri={store}"], d)
    assert p.returncode == 0, p.stderr[-3000:]
    return d / "run", store, snapshot(d / "run", store)


def snapshot(run_dir: Path, store: str) -> dict:
    mlflow.set_tracking_uri(store)
    client = mlflow.tracking.MlflowClient()
    (r,) = mlflow.search_runs(experiment_names=["caher"], output_format="list")
    metrics = {k: sorted((m.step, m.value, m.timestamp) for m in client.get_metric_history(r.info.run_id, k))
               for k in r.data.metrics}
    files = {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in sorted(run_dir.glob("*.pt*"))}
    assert "checkpoint.pt" in files and "policy.pt" in files
    return {"run": (r.info.run_id, r.info.status), "metrics": metrics, "files": files}


@pytest.mark.parametrize("override, needle", [
    ("agent.tau=0.1", "agent.tau=0.1 conflicts with the run's saved agent.tau=0.05: drop the override or start a new run"),
    ("task=push", "task=push conflicts with the run's saved task=reach: drop the override or start a new run"),
    ("seed=3", "seed=3 conflicts with the run's saved seed=0: drop the override or start a new run"),
    ("train.epochs=0", "train.epochs=0 must be at least 1"),  # a resumable key, still validated
])
def test_resume_with_conflicting_override_is_refused_and_the_run_is_intact(tmp_path, earlier_run, override, needle):
    run_dir, store, before = earlier_run
    p = run("experiments.train", [f"resume={run_dir}", override, f"hydra.run.dir={tmp_path}/h",
                                  f"mlflow.tracking_uri={store}"], tmp_path)
    assert_refused(p, needle)
    assert snapshot(run_dir, store) == before


def test_resume_dir_that_is_not_a_run_is_refused(tmp_path, earlier_run):
    run_dir, store, before = earlier_run
    (tmp_path / "empty").mkdir()
    p = run("experiments.train", [f"resume={tmp_path}/empty", "train.epochs=2", f"hydra.run.dir={tmp_path}/h"], tmp_path)
    assert_refused(p, "no config.yaml there and no seed dirs of a K-seed job")
    assert snapshot(run_dir, store) == before


def test_resume_with_same_values_and_resumable_keys_still_works(tmp_path, earlier_run):
    """The conflict check must not refuse what resume allows: same values, RESUMABLE keys."""
    run_dir, store, before = earlier_run
    # same values as saved, and RESUMABLE keys with new values (the run has its epoch: nothing to train)
    p = run("experiments.train", [f"resume={run_dir}", "algo=td3_her", "task=reach", "agent.tau=0.05", "train.epochs=1",
                                  "train.progress=true", "train.torch_threads=2", "device=cpu", "train.vector_env=inline",
                                  f"hydra.run.dir={tmp_path}/h", f"mlflow.tracking_uri={store}"], run_dir.parent)
    assert p.returncode == 0, p.stderr[-3000:]
    after = snapshot(run_dir, store)
    assert after == before  # nothing to do: no epoch run, nothing logged twice
