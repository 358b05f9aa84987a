"""End-to-end: the Hydra app, MLflow logging, checkpoints, resume, policies, clear errors (bad input before
training: tests/test_bad_input.py)."""

import subprocess

import mlflow
import numpy as np
import pytest

from caher import policy
from caher.envs import make_env

TINY = ["train.epochs=1", "train.episodes_per_epoch=4", "train.updates_per_cycle=5", "train.eval_episodes=2",
        "train.progress=false"]


@pytest.fixture
def cli(run_python, tmp_path):
    """``cli(args, check=True)``: caher-train with ``args`` and the test's store ``tmp_path/mlruns.db``, started in
    tmp_path, so that whatever resolves against the working dir (MLflow's default artifact root ./mlruns beside
    an sqlite store, Hydra's runs/ when no hydra.run.dir is given) stays in the test's dir."""
    def run(args, check=True):
        return run_python("-m", "experiments.train", *args, f"mlflow.tracking_uri=sqlite:///{tmp_path}/mlruns.db",
                          cwd=tmp_path, check=check)
    return run


def runs(tmp_path):
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/mlruns.db")
    return mlflow.search_runs(experiment_names=["caher"])


def test_push_epoch_end_to_end_logs_metrics_checkpoint_and_policy(tmp_path, cli):
    run_dir = tmp_path / "run"
    cli(["algo=td3_her", "task=push", *TINY, f"hydra.run.dir={run_dir}"])
    df = runs(tmp_path)
    assert len(df) == 1
    for m in ("eval/success_rate", "eval/success_rate_ema", "train/success_rate", "train/critic_loss",
              "train/actor_loss", "train/q_mean", "env_steps", "updates", "wall_time_s"):
        assert f"metrics.{m}" in df.columns, m
    assert df["metrics.env_steps"][0] == 4 * 50
    assert df["metrics.updates"][0] == 2 * 5
    assert df["params.algo"][0] == "td3_her" and df["params.task.env_id"][0] == "FetchPush-v4"
    assert (run_dir / "checkpoint.pt").is_file() and (run_dir / "policy.pt").is_file()
    # the policy acts on goal-env observation dicts without Hydra or MLflow
    pol = policy.load(run_dir / "policy.pt")
    env = make_env("FetchPush-v4")
    obs, _ = env.reset(seed=3)
    a = pol.act(obs)
    assert a.shape == (4,) and np.all(np.abs(a) <= 1)
    env.close()


def test_resume_continues_into_same_mlflow_run(tmp_path, cli):
    run_dir = tmp_path / "run"
    cli(["algo=ddpg_her", "task=reach", *TINY, f"hydra.run.dir={run_dir}"])
    first = runs(tmp_path)
    cli([f"resume={run_dir}", "train.epochs=2", f"hydra.run.dir={tmp_path}/resume-hydra"])
    df = runs(tmp_path)
    assert len(df) == 1 and df["run_id"][0] == first["run_id"][0]
    client = mlflow.tracking.MlflowClient()
    steps = sorted(m.step for m in client.get_metric_history(df["run_id"][0], "env_steps"))
    vals = sorted(m.value for m in client.get_metric_history(df["run_id"][0], "env_steps"))
    assert steps == [1, 2] and vals == [200, 400]
    assert df["status"][0] == "FINISHED"


def test_corrupt_checkpoint_gives_one_clear_line(tmp_path, cli):
    run_dir = tmp_path / "run"
    cli(["algo=td3_her", "task=reach", *TINY, f"hydra.run.dir={run_dir}"])
    (run_dir / "checkpoint.pt").write_bytes(b"not a checkpoint")
    p = cli([f"resume={run_dir}", "train.epochs=2", f"hydra.run.dir={tmp_path}/h2"], check=False)
    assert p.returncode == 2
    assert "corrupt" in p.stderr and "Traceback" not in p.stderr
    assert (run_dir / "policy.pt").is_file()  # nothing saved is lost


def test_td3_caher_with_demos_logs_dataset_identity(tmp_path, demos, cli):
    from caher.demos import dataset_hash

    cli(["algo=td3_caher", "task=push", f"demos.path={demos}", *TINY, f"hydra.run.dir={tmp_path}/run"])
    df = runs(tmp_path)
    assert df["params.demos.sha256"][0] == dataset_hash(demos)
    assert float(df["params.demos.success_rate"][0]) == 1.0
    assert df["params.caher.curiosity"][0] == "True" and df["params.caher.lambda_h"][0] == "0.5"
    # one density refit in the epoch (Algorithm 1, line 27), timed inside the epoch's refit lap
    from caher import checkpoint

    assert checkpoint.load(tmp_path / "run" / "checkpoint.pt")["algo"]["prioritiser"]["fits"] == 1
    assert 0 < df["metrics.time/density_fit_s"][0] <= df["metrics.time/refit_s"][0]


def test_logged_success_ema_is_the_ema_of_the_logged_success_curve(tmp_path, monkeypatch):
    """Eq. 20 as logged: each epoch's eval/success_rate_ema equals caher.smoothing.ema of the logged
    eval/success_rate curve, exactly, at train.ema_beta = 0.7 (not the default). Evaluation's success flags
    are planted so that the curve, 0.25 0.75 0, moves the EMA: 0.25, 0.7*0.25 + 0.3*0.75 = 0.4, 0.7*0.4 = 0.28."""
    from caher.smoothing import ema
    from caher.trainer import Trainer
    from experiments.train import compose

    monkeypatch.chdir(tmp_path)  # MLflow's default artifact root, ./mlruns beside an sqlite store: in tmp_path
    uri = f"sqlite:///{tmp_path}/mlruns.db"
    cfg = compose(["algo=td3_her", "task=reach", "train.epochs=3", "train.episodes_per_epoch=2", "train.updates_per_cycle=2",
                   "train.eval_episodes=4", "train.progress=false", "train.torch_threads=1", "train.vector_env=inline",
                   "train.ema_beta=0.7", f"mlflow.tracking_uri={uri}"])
    flags = iter([[1, 0, 0, 0], [1, 1, 1, 0], [0, 0, 0, 0]])
    evaluate = Trainer.evaluate

    def planted(self, epoch):
        (ev,) = evaluate(self, epoch)  # the one seed's episodes
        ev["success"] = np.array(next(flags), ev["success"].dtype)
        return [ev]

    monkeypatch.setattr(Trainer, "evaluate", planted)
    Trainer(cfg, tmp_path / "run").run()
    run_id = runs(tmp_path)["run_id"][0]
    client = mlflow.tracking.MlflowClient()

    def logged(key):
        return [m.value for m in sorted(client.get_metric_history(run_id, key), key=lambda m: m.step)]

    curve = logged("eval/success_rate")
    assert curve == [0.25, 0.75, 0.0]
    assert logged("eval/success_rate_ema") == ema(curve, 0.7).tolist()
    assert logged("eval/success_rate_ema") == pytest.approx([0.25, 0.4, 0.28], abs=1e-12)


def test_td3_caher_bc_is_td3_caher_plus_filtered_bc_and_logs_it(tmp_path, demos):
    from omegaconf import OmegaConf

    from caher.tracking import flatten
    from caher.trainer import Trainer
    from experiments.train import compose

    cfg_base, cfg_bc = compose(["algo=td3_caher"]), compose(["algo=td3_caher_bc"])
    base, bc = (flatten(OmegaConf.to_container(OmegaConf.structured(c))) for c in (cfg_base, cfg_bc))
    assert {k for k in base if base[k] != bc[k]} == {"algo", "actor.bc_weight", "agent.random_eps"}
    assert cfg_bc.actor.bc_weight > 0 and cfg_bc.agent.random_eps == 0 and cfg_bc.actor.bc_qfilter  # Gaussian only
    cfg = compose(["algo=td3_caher_bc", "task=push", f"demos.path={demos}", *TINY, "mlflow.enabled=false"])
    tr = Trainer(cfg, tmp_path)
    tr.run()
    assert np.isfinite(tr.history[0]["train/bc_loss"])


def test_td3_caher_resumes_with_curiosity_state(tmp_path, demos, cli):
    """The resumed prioritiser is the saved one: its rebuilt density model scores every stored agent and demo
    trajectory as the run's model did at its refit (the saved log densities), and its sampling probabilities
    are the joint dense ranks of those densities (eq. 9-10) renormalised per part."""
    import torch

    from caher import checkpoint
    from caher.algos import build
    from caher.density import trajectory_features
    from caher.envs import EnvSpec, reward_fn
    from caher.trainer import load_demos
    from experiments.train import load_saved
    from omegaconf import OmegaConf

    run_dir = tmp_path / "run"
    cli(["algo=td3_caher", "task=push", f"demos.path={demos}", *TINY, f"hydra.run.dir={run_dir}"])
    saved = checkpoint.load(run_dir / "checkpoint.pt")["algo"]
    cfg = OmegaConf.to_object(load_saved(run_dir / "config.yaml"))
    env = make_env(cfg.task.env_id)
    spec = EnvSpec.of(env)
    algo = build(cfg, spec, reward_fn(env), torch.device("cpu"), load_demos(cfg, spec)[0])
    env.close()
    algo.load_state_dict(saved)
    pr = algo.prioritiser
    assert pr.fits == 1 and pr.model is not None
    stores = {"agent": algo.store, "demo": algo.demo_store}
    logp = {k: saved["prioritiser"]["logp"][k].numpy()[: s.size] for k, s in stores.items()}
    assert len(logp["agent"]) == 4 and len(logp["demo"]) == 6
    for part, store in stores.items():
        np.testing.assert_allclose(pr.model.score_samples(trajectory_features(store.ag[: store.size])), logp[part],
                                   rtol=1e-9)
    joint = np.concatenate([logp["agent"], logp["demo"]])
    ranks = np.unique(-joint, return_inverse=True)[1] + 1  # dense, 1 = most common
    ra, rd = ranks[:4], ranks[4:]
    np.testing.assert_allclose(pr.probs("agent"), ra / ra.sum(), rtol=1e-12)
    np.testing.assert_allclose(pr.probs("demo"), rd / rd.sum(), rtol=1e-12)
    cli([f"resume={run_dir}", "train.epochs=2", f"hydra.run.dir={tmp_path}/h2"])
    df = runs(tmp_path)
    assert len(df) == 1 and df["metrics.env_steps"][0] == 2 * 4 * 50 and df["status"][0] == "FINISHED"


def test_killed_run_continues_from_last_checkpoint(tmp_path, cli, run_python):
    import os
    import signal
    import time

    run_dir = tmp_path / "run"
    args = ["algo=td3_her", "task=reach", "train.epochs=30", "train.episodes_per_epoch=4", "train.updates_per_cycle=5",
            "train.eval_episodes=2", "train.progress=false", "train.vector_env=process", f"hydra.run.dir={run_dir}",
            f"mlflow.tracking_uri=sqlite:///{tmp_path}/mlruns.db"]
    p = run_python("-m", "experiments.train", *args, cwd=tmp_path,
                   popen=dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    deadline = time.time() + 300
    while not (run_dir / "checkpoint.pt").exists() and time.time() < deadline and p.poll() is None:
        time.sleep(0.2)
    time.sleep(1.0)

    def workers():  # the run's episode worker processes (forked, so they share its command line)
        out = subprocess.run(["pgrep", "-f", str(run_dir)], capture_output=True, text=True).stdout.split()
        return {int(x) for x in out} - {p.pid}

    assert len(workers()) >= 1  # one episode worker process per core
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    deadline = time.time() + 10
    while workers() and time.time() < deadline:  # they see their pipe close and exit
        time.sleep(0.1)
    assert not workers()
    from caher import checkpoint

    done = checkpoint.load(run_dir / "checkpoint.pt")["progress"]["epoch"]
    assert 1 <= done < 30
    cli([f"resume={run_dir}", "train.epochs=" + str(done + 1), f"hydra.run.dir={tmp_path}/h2"])
    df = runs(tmp_path)
    assert len(df) == 1 and df["status"][0] == "FINISHED"
    client = mlflow.tracking.MlflowClient()
    steps = sorted({m.step for m in client.get_metric_history(df["run_id"][0], "env_steps")})
    assert steps[-1] == done + 1 and df["metrics.env_steps"][0] == (done + 1) * 4 * 50


@pytest.mark.fast
def test_resuming_a_run_saved_before_fit_demos_keeps_its_density_fit(tmp_path):
    """Runs saved before ``caher.fit_demos`` existed fitted on demos too; resume must not switch them."""
    from omegaconf import OmegaConf

    from caher.config import Config
    from experiments.train import load_saved

    cfg = OmegaConf.to_container(OmegaConf.structured(Config))
    cfg["caher"]["curiosity"] = True
    del cfg["caher"]["fit_demos"]
    OmegaConf.save(OmegaConf.create(cfg), tmp_path / "old.yaml")
    assert load_saved(tmp_path / "old.yaml").caher.fit_demos is True
    cfg["caher"]["fit_demos"] = False
    OmegaConf.save(OmegaConf.create(cfg), tmp_path / "new.yaml")
    assert load_saved(tmp_path / "new.yaml").caher.fit_demos is False
    assert OmegaConf.structured(Config).caher.fit_demos is False  # new runs: Algorithm 1, line 27


def test_sigterm_to_the_process_group_stops_at_a_safe_point_and_the_resumed_curve_is_exact(tmp_path, cli,
                                                                                              run_python):
    import json
    import os
    import signal
    import time

    args = ["algo=td3_her", "task=reach", "train.epochs=3", "train.episodes_per_epoch=6", "train.updates_per_cycle=5",
            "train.eval_episodes=2", "train.progress=false", "train.torch_threads=1", "train.vector_env=process"]
    run_dir = tmp_path / "run"
    uri = f"sqlite:///{tmp_path}/mlruns.db"
    proc = run_python("-m", "experiments.train", *args, f"hydra.run.dir={run_dir}", f"mlflow.tracking_uri={uri}",
                      cwd=tmp_path,
                      popen=dict(stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True))
    status = run_dir / "status.json"
    deadline = time.time() + 300
    while time.time() < deadline and not (status.is_file() and json.loads(status.read_text())["epoch"] >= 1):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGTERM)  # as SLURM preempts: the trainer and its collection workers
    out = proc.communicate(timeout=300)[0]
    assert proc.returncode == 128 + signal.SIGTERM, out[-2000:]  # not finished: a sweep must not count it done
    st = json.loads(status.read_text())
    assert st["status"] == "PREEMPTED" and 1 <= st["epoch"] < 3, (st, out[-2000:])
    assert "Traceback" not in out
    df = runs(tmp_path)
    assert df["status"][0] == "KILLED" and df["tags.caher.stopped_by"][0] == "SIGTERM"
    cli([f"resume={run_dir}", f"hydra.run.dir={tmp_path}/resume-hydra"])
    cli([*args, f"hydra.run.dir={tmp_path}/whole", "mlflow.experiment=whole"])
    client = mlflow.tracking.MlflowClient()
    resumed = runs(tmp_path)
    whole = mlflow.search_runs(experiment_names=["whole"])
    assert len(resumed) == 1 and resumed["status"][0] == "FINISHED"
    for key in ("eval/success_rate", "eval/final_distance", "train/critic_loss", "train/actor_loss", "env_steps"):
        a = [(m.step, m.value) for m in sorted(client.get_metric_history(resumed["run_id"][0], key), key=lambda m: m.step)]
        b = [(m.step, m.value) for m in sorted(client.get_metric_history(whole["run_id"][0], key), key=lambda m: m.step)]
        assert a == b and [s for s, _ in a] == [1, 2, 3], key


def test_a_diverged_run_fails_with_the_reason_in_a_tag(tmp_path, cli):
    p = cli(["algo=td3_her", "task=reach", *TINY, "agent.lr_critic=1e30", "agent.lr_actor=1e30",
             f"hydra.run.dir={tmp_path}/run"], check=False)
    assert p.returncode != 0
    df = runs(tmp_path)
    assert df["status"][0] == "FAILED" and "not finite" in df["tags.caher.failure"][0]
    import json

    assert json.loads((tmp_path / "run" / "status.json").read_text())["status"] == "FAILED"


def test_help_names_the_app_and_only_real_choices(run_python):
    p = run_python("-m", "experiments.train", "--help", timeout=120)
    assert p.returncode == 0 and p.stdout.startswith("caher-train: ")
    assert "powered by Hydra" not in p.stdout and "schema" not in p.stdout.split("== Config ==")[0]
    assert "task: pick_and_place, push, reach\n" in p.stdout


def test_readings_between_cycles_leave_training_as_it_was_and_reach_the_tidy_table(tmp_path, monkeypatch):
    """train.evals_per_epoch=2: one more reading of success halfway through each epoch, on episodes of its own
    seeds, for each of 2 stacked seeds; every epoch metric (losses, success, env steps) is what the run gives
    with one evaluation an epoch, and the readings reach caher-report's tidy table with their env steps."""
    from caher.schedule import eval_seed
    from caher.trainer import Trainer
    from experiments.train import compose
    from reports import gather, stats

    monkeypatch.chdir(tmp_path)
    uri = f"sqlite:///{tmp_path}/mlruns.db"
    base = ["algo=td3_her", "task=reach", "train.epochs=2", "train.episodes_per_epoch=4", "train.n_envs=2",
            "train.updates_per_cycle=3", "train.eval_episodes=2", "train.progress=false", "train.torch_threads=1",
            "train.vector_env=inline", "train.seeds_per_process=2"]
    seen = []
    evaluate = Trainer.evaluate

    def spy(self, epoch, part=0):
        seen.append((epoch, part))
        return evaluate(self, epoch, part)

    monkeypatch.setattr(Trainer, "evaluate", spy)
    once = Trainer(compose([*base, "mlflow.enabled=false"]), tmp_path / "once")
    once.run()
    assert seen == [(1, 0), (2, 0)]
    seen.clear()
    twice = Trainer(compose([*base, "train.evals_per_epoch=2", f"mlflow.tracking_uri={uri}",
                              "mlflow.experiment=caher-tiny"]), tmp_path / "twice")
    twice.run()
    assert seen == [(1, 1), (1, 0), (2, 1), (2, 0)]  # after the first of the epoch's 2 cycles, then at its end
    assert eval_seed(0, 1, 0, 2, part=1) not in {eval_seed(s, e, i, 2) for s in (0, 1) for e in (1, 2) for i in (0, 1)}
    volatile = ("time/", "wall_time_s", "torch_threads")
    for a, b in zip(once.seats, twice.seats):
        for ma, mb in zip(a.history, b.history):
            mid = {k for k in mb if k.startswith("eval/mid")}
            assert mid == {"eval/mid1/success_rate", "eval/mid1/env_steps"}
            assert {k: v for k, v in ma.items() if not k.startswith(volatile)} == \
                {k: v for k, v in mb.items() if not k.startswith(volatile) and k not in mid}
        assert [m["eval/mid1/env_steps"] for m in b.history] == [100, 300]  # 2 episodes of 50 steps, then 4 more
    df, _ = gather.gather("tiny", uri)
    assert sorted(df["env_steps_mid1"]) == [100, 100, 300, 300] and df["success_mid1"].between(0, 1).all()
    path = tmp_path / "runs.csv"
    gather.write_csv(df, path)
    back = gather.read_csv(path)
    assert list(back.columns[-2:]) == ["success_mid1", "env_steps_mid1"]
    c = stats.curves(back, stats.StatsConfig())
    r, rs = c.all_readings()
    assert r.shape == (2, 2, 2) and rs[0].tolist() == [[100, 200], [300, 400]]
