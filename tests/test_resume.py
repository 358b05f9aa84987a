"""Exact resume: a run SIGKILLed mid-epoch and resumed logs every metric once, equal to an uninterrupted run's."""

import json
import os
import signal
import subprocess
import time

import mlflow
import pytest

from caher.identity import STATUS_FILE

# Every logged metric but the clocks (time/*, wall_time_s) and the measured thread choice.
VOLATILE = ("time/", "wall_time_s", "torch_threads")
ALGOS = {
    # curiosity on, fits subsampled (8 of 4 agent + 6 demo trajectories at the first refit): the resumed density model must be the same
    "td3_caher": ["algo=td3_caher", "caher.fit_demos=true", "caher.max_fit_trajectories=8"],
    "ddpgfd": ["algo=ddpgfd"],
    "gail": ["algo=gail", "extra.rollout_episodes=2"],
}


def train_args(tmp_path, algo, demos, run_dir, experiment, *more):
    """caher-train's arguments of a 3-epoch run of ``algo`` on Push, in MLflow experiment ``experiment``."""
    return [*ALGOS[algo], "task=push", f"demos.path={demos}",
            "train.epochs=3", "train.episodes_per_epoch=4", "train.updates_per_cycle=5", "train.eval_episodes=2",
            "train.progress=false", "train.torch_threads=1", f"mlflow.tracking_uri=sqlite:///{tmp_path}/mlruns.db",
            f"mlflow.experiment={experiment}", f"hydra.run.dir={run_dir}", *more]


def history(run_id, volatile=VOLATILE):
    client = mlflow.tracking.MlflowClient()
    keys = [k for k in client.get_run(run_id).data.metrics if not (volatile and k.startswith(volatile))]
    return {k: sorted((m.step, m.value) for m in client.get_metric_history(run_id, k)) for k in keys}


@pytest.mark.kernels
@pytest.mark.parametrize("algo", list(ALGOS))
def test_sigkill_mid_epoch_then_resume_equals_an_uninterrupted_run(tmp_path, demos, algo, run_python):
    run_python("-m", "experiments.train", *train_args(tmp_path, algo, demos, tmp_path / "whole", "whole"), cwd=tmp_path,
               check=True)
    # Kill halfway through epoch 2 on any machine: half of epoch 2's wall time in the uninterrupted run (a fixed
    # sleep outlived the whole run on a fast CPU).
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/mlruns.db")
    wall = dict(history(mlflow.search_runs(experiment_names=["whole"])["run_id"][0], volatile=())["wall_time_s"])
    into_epoch_2 = (wall[2] - wall[1]) / 2
    run_dir = tmp_path / "killed"
    proc = run_python("-m", "experiments.train", *train_args(tmp_path, algo, demos, run_dir, "killed"), cwd=tmp_path,
                      popen=dict(start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    status = run_dir / STATUS_FILE
    deadline = time.time() + 300
    while time.time() < deadline and not (status.is_file() and json.loads(status.read_text())["epoch"] >= 1):
        time.sleep(0.02)
    time.sleep(into_epoch_2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert json.loads(status.read_text())["epoch"] < 3, "the run ended before the kill"
    run_python("-m", "experiments.train", f"resume={run_dir}", f"hydra.run.dir={tmp_path}/h", cwd=tmp_path, check=True)
    a = mlflow.search_runs(experiment_names=["whole"])
    b = mlflow.search_runs(experiment_names=["killed"])
    assert len(b) == 1 and b["status"][0] == "FINISHED"
    ha, hb = history(a["run_id"][0]), history(b["run_id"][0])
    assert set(ha) == set(hb) and {"eval/success_rate", "eval/final_distance", "train/critic_loss"} <= set(ha)
    for key in ha:
        assert [s for s, _ in hb[key]] == [1, 2, 3], (key, hb[key])  # each epoch once
        assert hb[key] == ha[key], key  # bit for bit


@pytest.mark.kernels
def test_the_same_config_and_seed_give_the_same_curve_whatever_the_threads_and_collection_mode(tmp_path, demos,
                                                                                                 run_python):
    """Determinism on CPU: every logged metric of td3_caher (curiosity, subsampled fits) is bit for bit the
    same with 1 or 2 torch threads (or the thread tuner's choice) and with episodes collected inline, in
    worker processes or in gymnasium's vector envs. (Another mujoco version, CUDA or bf16 change the
    numbers: README, "Determinism".)"""
    ways = {"1 thread, inline": ["train.torch_threads=1", "train.vector_env=inline"],
            "2 threads, worker processes": ["train.torch_threads=2", "train.vector_env=process"],
            "tuned threads, sync vector env": ["train.torch_threads=0", "train.vector_env=sync"]}
    for i, (name, ov) in enumerate(ways.items()):
        base = [a for a in train_args(tmp_path, "td3_caher", demos, tmp_path / f"w{i}", f"way{i}")
                if not a.startswith("train.torch_threads=")]
        p = run_python("-m", "experiments.train", *base, *ov, cwd=tmp_path)
        assert p.returncode == 0, (name, p.stderr[-2000:])
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/mlruns.db")
    hist = [history(mlflow.search_runs(experiment_names=[f"way{i}"])["run_id"][0]) for i in range(len(ways))]
    assert {"eval/success_rate", "eval/final_distance", "train/critic_loss", "train/actor_loss"} <= set(hist[0])
    for name, h in zip(list(ways)[1:], hist[1:]):
        assert set(h) == set(hist[0]), name
        for key in hist[0]:
            assert h[key] == hist[0][key], (name, key)
