"""Load: 32 runs sent at once to the PostgreSQL-backed MLflow tracking server (experiments/server.py), as local
processes (the SLURM node here has 2 CPUs: 32 jobs would run two at a time). Every run must finish, with every
epoch logged once, and a connection error must never be lost silently: a run that could not reach the store says
so in its log and sends what waited once the store answers, so nothing is left in its spool.

Run by hand (minutes, not in CI): ``.venv/bin/python -m pytest -m load -s tests/cluster/test_load.py``."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import mlflow
import pytest

pytestmark = pytest.mark.load

ROOT = Path(__file__).resolve().parents[2]
N_RUNS = int(os.environ.get("CAHER_LOAD_RUNS", "32"))
EPOCHS = 3
TINY = [f"train.epochs={EPOCHS}", "train.episodes_per_epoch=2", "train.updates_per_cycle=5", "train.eval_episodes=2",
        "train.progress=false", "train.torch_threads=1", "train.vector_env=inline"]
EXPECTED = {"eval/success_rate", "train/critic_loss", "env_steps", "updates", "wall_time_s"}
OUTAGE = "does not take records"  # caher.tracking: the store did not take a record; it waits in the spool
RESENT = "answers again: sent the"  # caher.tracking: what waited was sent


def test_32_runs_at_once_on_the_tracking_server_all_finish_each_epoch_once_no_error_lost(tracking_server, tmp_path):
    uri = tracking_server.uri
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)}
    logs = [tmp_path / f"r{i}.log" for i in range(N_RUNS)]
    t0 = time.monotonic()
    procs = []
    for i in range(N_RUNS):
        with open(logs[i], "w") as log:
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "experiments.train", "algo=td3_her", "task=reach", f"seed={i}", *TINY,
                 f"mlflow.tracking_uri={uri}", "mlflow.experiment=caher-load", f"hydra.run.dir={tmp_path}/r{i}"],
                cwd=tmp_path, env=env, stdout=log, stderr=subprocess.STDOUT))
    try:
        codes = [p.wait(timeout=3600) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    took = time.monotonic() - t0
    texts = [f.read_text(errors="replace") for f in logs]
    bad = [(i, c, texts[i][-1500:]) for i, c in enumerate(codes) if c != 0]
    assert not bad, bad[:3]
    client = mlflow.tracking.MlflowClient(uri)
    runs = client.search_runs([client.get_experiment_by_name("caher-load").experiment_id], max_results=1000)
    assert len(runs) == N_RUNS and {r.info.status for r in runs} == {"FINISHED"}
    assert sorted(int(r.data.tags["caher.seed"]) for r in runs) == list(range(N_RUNS))
    for r in runs:
        assert EXPECTED <= set(r.data.metrics), EXPECTED - set(r.data.metrics)
        for key in r.data.metrics:
            steps = [m.step for m in client.get_metric_history(r.info.run_id, key)]
            assert sorted(steps) == list(range(1, EPOCHS + 1)), (r.data.tags["caher.seed"], key, steps)
    # an error reaching the store is said, and what waited was sent: nothing left in a spool, nothing set aside
    spooled = [i for i, t in enumerate(texts) if OUTAGE in t]
    for i in spooled:
        assert RESENT in texts[i], texts[i][-2000:]
    for i in range(N_RUNS):
        assert not (tmp_path / f"r{i}" / "mlflow-spool").exists(), i
        assert "Traceback" not in texts[i], texts[i][-2000:]
    print(f"\n[load] {N_RUNS} runs x {EPOCHS} epochs at once on {uri}: all finished in {took:.0f} s; "
          f"{len(spooled)} waited for the store at some point and sent their records after")
