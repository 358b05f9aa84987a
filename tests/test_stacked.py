"""K seeds in one process (train.seeds_per_process: caher.trainer.Trainer's K-seed loop, caher/stacked.py's stacked
learner): each seed as if run alone."""

import json
import os
import signal
import subprocess
import time

import mlflow
import numpy as np
import pytest
import torch

from caher import checkpoint, policy

VOLATILE = ("time/", "wall_time_s", "torch_threads")  # clocks and the measured thread choice
TINY = ["task=push", "train.epochs=2", "train.episodes_per_epoch=2", "train.updates_per_cycle=5", "train.eval_episodes=2",
        "train.progress=false", "train.torch_threads=1"]


def config(tmp_path, demos, *more, algo="td3_caher"):
    from experiments.train import compose

    extra = ["caher.fit_demos=true", "caher.max_fit_trajectories=8"] if algo == "td3_caher" else []
    uri = f"mlflow.tracking_uri=sqlite:///{tmp_path}/mlruns.db"
    return compose([f"algo={algo}", f"demos.path={demos}", *TINY, *extra, uri, *more])


def curves(history: list[dict]) -> list[dict]:
    return [{k: v for k, v in m.items() if not k.startswith(VOLATILE)} for m in history]


def run_job(tmp_path, demos, run_dir, *more, algo="td3_caher"):
    from caher.trainer import Trainer

    cfg = config(tmp_path, demos, *more, algo=algo)
    tr = Trainer(cfg, run_dir)
    tr.run()
    return tr


def run_alone(tmp_path, demos, run_dir, seed, *more, algo="td3_caher"):
    from caher.trainer import Trainer

    tr = Trainer(config(tmp_path, demos, f"seed={seed}", *more, algo=algo), run_dir)
    tr.run()
    return tr


def actor_weights(run_dir):
    return policy.load(run_dir)  # loads as a single-seed policy


# Stacked against alone is two code paths whose matmuls may run other kernels: a K-seed baddbmm against one
# seed's addmm. On a CPU with AVX-512/AMX (oneDNN, MKL) they agreed bit for bit; with AVX2 kernels (an AVX2-only
# AMD EPYC, or ATEN_CPU_CAPABILITY=avx2 DNNL_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2 elsewhere) they
# differ in the last bits, and the differences grow with the updates. Measured on this test's 10 updates with
# AVX2 kernels (a 2-core AMD EPYC), the largest over td3_caher, td3_caher_bc and ddpg_her: 1.6e-7 absolute in
# a metric, 3.1e-5 in a weight and 6.8e-6 in an Adam moment (both td3_caher: with TD3's tau 0.005 they grew
# from 3.6e-6 and 3.2e-8 at tau 0.05; relative differences are large only on entries near zero). The
# tolerances hold those with a margin of about 10x and stay far below what another seed, batch or noise draw
# gives (weights 1e-1 apart: checked at the end of the test). Counts and generator states stay exact.
STACKED_RTOL = 1e-3
STACKED_ATOL = {"metric": 2e-6, "weight": 3e-4, "adam": 7e-5}


def assert_curves_close(got: list[dict], want: list[dict], what) -> None:
    """Same metrics, same epochs; counts exact, floats to STACKED_RTOL."""
    assert len(got) == len(want), what
    for g, w in zip(got, want):
        assert set(g) == set(w), what
        for k in g:
            if isinstance(w[k], float) and not float(w[k]).is_integer():
                assert g[k] == pytest.approx(w[k], rel=STACKED_RTOL, abs=STACKED_ATOL["metric"]), (what, k)
            else:
                assert g[k] == w[k], (what, k)


def assert_tensor_close(a: torch.Tensor, b: torch.Tensor, atol: float, what) -> None:
    if not torch.is_floating_point(a):
        assert torch.equal(a, b), what
        return
    torch.testing.assert_close(b, a, rtol=STACKED_RTOL, atol=atol, msg=lambda m: f"{what}: {m}")


@pytest.mark.kernels
@pytest.mark.parametrize("algo,switches", [("td3_caher", ()), ("td3_caher_bc", ()), ("ddpg_her", ()),
                                           ("td3_caher", ("agent.target_update=cycle", "caher.ranking=per_part"))])
def test_a_seed_of_a_k_seed_job_equals_that_seed_run_alone_at_fp32(tmp_path, demos, monkeypatch, algo, switches):
    """Each seed's curve, checkpointed networks and Adam moments in a K=2 job (seeds 3, 4) are those of the seed
    run alone, to the kernels' rounding (STACKED_RTOL): Adam and polyak are elementwise, and each seed draws its
    batches, smoothing noise, env and exploration seeds from its own generators, so only the matmul kernels may
    differ. Update counts and generator states are exact."""
    monkeypatch.chdir(tmp_path)
    # 3 eval episodes per seed: the job's 6 go through its 3 evaluation envs (as a run alone's) in two chunks
    job = run_job(tmp_path, demos, tmp_path / "job", "seed=3", "train.seeds_per_process=2", "train.vector_env=inline",
                  "train.eval_episodes=3", *switches, algo=algo)
    assert job.train_envs.n == 4 and job.eval_envs.n == 3
    for j, seed in enumerate((3, 4)):
        alone = run_alone(tmp_path, demos, tmp_path / f"alone{seed}", seed, "train.vector_env=inline",
                          "train.eval_episodes=3", *switches, algo=algo)
        got = curves(job.seats[j].history)
        assert_curves_close(got, curves(alone.history), seed)
        assert got[-1]["train/critic_loss"] > 0 and len(got) == 2
        a = checkpoint.load(tmp_path / f"alone{seed}" / "checkpoint.pt")["algo"]["agent"]
        b = checkpoint.load(tmp_path / "job" / f"s{seed}" / "checkpoint.pt")["algo"]["agent"]
        for net in ("actor", "critic", "actor_target", "critic_target"):
            for key in a[net]:
                assert_tensor_close(a[net][key], b[net][key], STACKED_ATOL["weight"], (seed, net, key))
        for opt in ("actor_opt", "critic_opt"):
            for i, st in a[opt]["state"].items():
                for key in ("exp_avg", "exp_avg_sq", "step"):
                    assert_tensor_close(st[key], b[opt]["state"][i][key], STACKED_ATOL["adam"], (seed, opt, i, key))
        assert a["updates"] == b["updates"] == 2 * 5
        assert torch.equal(a["gen"], b["gen"])
    # what a real difference looks like: the job's two seeds' actors, far outside the tolerance
    w3, w4 = (checkpoint.load(tmp_path / "job" / f"s{s}" / "checkpoint.pt")["algo"]["agent"]["actor"] for s in (3, 4))
    assert max(float((w3[k] - w4[k]).abs().max()) for k in w3) > 100 * STACKED_ATOL["weight"]


def test_k3_job_gives_three_mlflow_runs_with_the_tags_params_and_metrics_of_single_seed_runs(tmp_path, demos, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run_job(tmp_path, demos, tmp_path / "job", "train.seeds_per_process=3", "mlflow.experiment=job", "sweep.profile=quick")
    run_alone(tmp_path, demos, tmp_path / "alone", 0, "mlflow.experiment=alone", "sweep.profile=quick")
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/mlruns.db")
    job = mlflow.search_runs(experiment_names=["job"]).sort_values("tags.caher.seed").reset_index(drop=True)
    alone = mlflow.search_runs(experiment_names=["alone"])
    assert len(job) == 3 and list(job["status"]) == ["FINISHED"] * 3
    assert list(job["tags.caher.seed"]) == ["0", "1", "2"] and list(job["params.seed"]) == ["0", "1", "2"]
    assert list(job["tags.mlflow.runName"]) == [f"{job['tags.caher.cell'][0]}/s{s}" for s in range(3)]
    assert job["tags.caher.cell"][0].startswith("td3_caher/push/")
    assert list(job["tags.caher.run_dir"]) == [str(tmp_path / "job" / f"s{s}") for s in range(3)]
    cols = lambda df, pre: {c for c in df.columns if c.startswith(pre)}  # noqa: E731
    assert cols(job, "metrics.") == cols(alone, "metrics.") and "metrics.eval/success_rate" in cols(job, "metrics.")
    assert cols(job, "params.") == cols(alone, "params.")
    tags = {c for c in cols(alone, "tags.") if not c.startswith("tags.mlflow.log-model")}
    assert tags <= cols(job, "tags.")
    per_seed = ("tags.caher.seed", "tags.caher.run_dir", "tags.caher.config_digest")  # the digest covers the seed
    shared = [c for c in tags if c.startswith("tags.caher.") and c not in per_seed] + ["tags.mlflow.user"]
    for col in shared:
        assert set(job[col]) == {alone[col][0]}, col
    digest = job["tags.caher.config_digest"]  # seed 0 of the job is the lone seed-0 run; seeds_per_process is volatile
    assert digest[0] == alone["tags.caher.config_digest"][0] and digest.nunique() == 3
    for key in ("train.seeds_per_process",):  # the one param that says how it ran
        assert list(job[f"params.{key}"]) == ["3"] * 3 and alone[f"params.{key}"][0] == "1"
    client = mlflow.tracking.MlflowClient()
    for rid in job["run_id"]:
        assert sorted(m.step for m in client.get_metric_history(rid, "env_steps")) == [1, 2]
        arts = {a.path for a in client.list_artifacts(rid)} | {a.path for a in client.list_artifacts(rid, "eval")}
        assert {"policy.pt", "config.yaml", "eval_last.npz", "eval/epoch_0001.npz", "eval/epoch_0002.npz"} <= arts
    for s in range(3):  # each seed dir holds a single-seed run's files
        d = tmp_path / "job" / f"s{s}"
        st = json.loads((d / "status.json").read_text())
        assert st == {"status": "FINISHED", "epoch": 2, "epochs": 2, "mlflow_run_id": job["run_id"][s]}
        assert {"config.yaml", "eval_last.npz", "policy.pt", "checkpoint.pt"} <= {p.name for p in d.iterdir()}
        assert f"seed: {s}\n" in (d / "config.yaml").read_text()
        obs = {"observation": np.zeros(25, np.float32), "desired_goal": np.zeros(3, np.float32)}
        assert actor_weights(d).act(obs).shape == (4,)


def test_each_seed_of_a_k_seed_job_is_reproducible_across_reruns(tmp_path, demos, monkeypatch):
    """The same K=2 job twice (worker processes collecting, the default): every seed's curve and policy equal."""
    monkeypatch.chdir(tmp_path)
    a = run_job(tmp_path, demos, tmp_path / "a-{seed}", "train.seeds_per_process=2", "train.vector_env=process",
                "mlflow.enabled=false")
    b = run_job(tmp_path, demos, tmp_path / "b-{seed}", "train.seeds_per_process=2", "train.vector_env=process",
                "mlflow.enabled=false")
    assert [curves(s.history) for s in a.seats] == [curves(s.history) for s in b.seats]
    assert curves(a.seats[0].history) != curves(a.seats[1].history)  # the seeds differ
    for s in (0, 1):
        assert (tmp_path / f"a-{s}" / "status.json").is_file()  # {seed} formatted, no s<seed> subdir
        pa, pb = (checkpoint.load(tmp_path / f"{x}-{s}" / "policy.pt", what="policy") for x in "ab")
        assert all(torch.equal(pa["actor"][k], pb["actor"][k]) for k in pa["actor"])


@pytest.mark.fast
def test_stacked_collection_policy_gives_each_row_its_seeds_actions(tmp_path, demos, rng):
    """One batched policy call for rows of K seeds in any order equals each seed's own NumpyPolicy on its rows,
    exploration included (per-row generators), also when a worker gets only some rows (for_rows)."""
    from caher.algos import OffPolicy
    from caher.collect import NumpyPolicy
    from caher.envs import EnvSpec, EpisodeBatch, reward_fn
    from caher.stacked import SeedStack

    eb = EpisodeBatch("FetchPush-v4", 3)
    spec, rf = EnvSpec.of(eb.envs[0]), reward_fn(eb.envs[0])
    algos = [OffPolicy(config(tmp_path, demos, f"seed={s}", "demos.count=0", "demos.path=null", algo="td3_her"), spec, rf,
                       torch.device("cpu")) for s in range(3)]
    for j, a in enumerate(algos):  # different statistics per seed
        a.observe(eb.rollout(lambda o, ag, g: rng.uniform(-1, 1, (len(o), 4)), [10 * j, 10 * j + 1, 10 * j + 2]))
    eb.close()
    stack = SeedStack(algos)
    owner = np.array([2, 0, 0, 1, 2, 2, 1])
    obs, goal = rng.normal(size=(7, 25)).astype(np.float32) * 3, rng.normal(size=(7, 3)).astype(np.float32)
    pol = stack.agent.collection_policy(owner)
    single = [NumpyPolicy.from_agent(a.agent) for a in algos]
    want = np.stack([single[o].deterministic(obs[i:i + 1], goal[i:i + 1])[0] for i, o in enumerate(owner)])
    np.testing.assert_array_equal(pol.deterministic(obs, goal), want)
    assert len({tuple(want[i]) for i in (1, 3, 4)}) == 3  # three seeds, three actors
    sub = pol.for_rows([3, 4, 5])
    np.testing.assert_array_equal(sub.deterministic(obs[3:6], goal[3:6]), want[3:6])
    assert len(sub.weights[0][0]) == 2  # only the seeds of those rows travel to the worker
    seeds = [[7, i, 7] for i in range(7)]
    got = pol(obs, goal, [np.random.default_rng(s) for s in seeds])
    exp = np.stack([single[o](obs[i:i + 1], goal[i:i + 1], [np.random.default_rng(seeds[i])])[0]
                    for i, o in enumerate(owner)])
    np.testing.assert_array_equal(got, exp)


def test_bad_seeds_per_process_fails_in_one_line(tmp_path, demos, run_python):
    from caher.validate import check_seeds_per_process

    with pytest.raises(ValueError, match="at least 1"):
        check_seeds_per_process(config(tmp_path, demos, "train.seeds_per_process=0"))
    with pytest.raises(ValueError, match="not supported by impl=ddpgfd.*use train.seeds_per_process=1"):
        check_seeds_per_process(config(tmp_path, demos, "train.seeds_per_process=2", algo="ddpgfd"))
    p = run_python("-m", "experiments.train", "algo=gail", "train.seeds_per_process=2", *TINY, f"hydra.run.dir={tmp_path}/g",
                   f"mlflow.tracking_uri=sqlite:///{tmp_path}/mlruns.db", cwd=tmp_path, timeout=300)
    assert p.returncode == 2 and "not supported by impl=gail" in p.stderr and "Traceback" not in p.stderr


def test_seed_dirs_at_different_epochs_refuse_resume_in_one_line(tmp_path, demos, monkeypatch, run_python):
    import shutil

    monkeypatch.chdir(tmp_path)
    run_job(tmp_path, demos, tmp_path / "job", "train.seeds_per_process=2", "train.epochs=1", "train.vector_env=inline",
            "mlflow.enabled=false")
    s1 = tmp_path / "job" / "s1"
    keep = {p.name: p.read_bytes() for p in s1.iterdir() if p.is_file()}
    run_alone(tmp_path, demos, tmp_path / "other", 1, "train.vector_env=inline", "mlflow.enabled=false")  # one epoch further
    for name in ("checkpoint.pt", "checkpoint.pt.sha256"):
        shutil.copy(tmp_path / "other" / name, s1 / name)
    ck = checkpoint.load(s1 / "checkpoint.pt")
    assert ck["progress"]["epoch"] == 2
    p = run_python("-m", "experiments.train", f"resume={tmp_path / 'job'}", "train.epochs=3", f"hydra.run.dir={tmp_path}/h",
                   cwd=tmp_path, timeout=300)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr[-2000:]
    assert "different epochs (seed 0: epoch 1, seed 1: epoch 2)" in p.stderr
    assert {q.name: q.read_bytes() for q in s1.iterdir() if q.is_file() and q.name not in keep} == {}


def cli(tmp_path, *args):
    """caher-train's command line (for the run_python fixture) with the test's store ``tmp_path/mlruns.db``."""
    return ["-m", "experiments.train", *args, f"mlflow.tracking_uri=sqlite:///{tmp_path}/mlruns.db"]


def history(run_id, volatile=VOLATILE):
    client = mlflow.tracking.MlflowClient()
    keys = [k for k in client.get_run(run_id).data.metrics if not (volatile and k.startswith(volatile))]
    return {k: sorted((m.step, m.value) for m in client.get_metric_history(run_id, k)) for k in keys}


@pytest.mark.kernels
def test_sigkill_mid_epoch_then_resume_of_a_k_seed_job_is_exact(tmp_path, demos, run_python):
    """A K=2 job SIGKILLed in epoch 2 and resumed by its run dir logs every metric of every seed once, equal to
    an uninterrupted job's; the seed dirs' files are single-seed files."""
    args = ["algo=td3_caher", f"demos.path={demos}", "caher.fit_demos=true", "caher.max_fit_trajectories=8", "task=push",
            "train.epochs=3", "train.episodes_per_epoch=4", "train.updates_per_cycle=5", "train.eval_episodes=2",
            "train.progress=false", "train.torch_threads=1", "train.seeds_per_process=2", "seed=5"]
    run_python(*cli(tmp_path, *args, "mlflow.experiment=whole", f"run_dir={tmp_path}/whole", f"hydra.run.dir={tmp_path}/hw"),
               cwd=tmp_path, check=True)
    # Kill halfway through epoch 2 on any machine: half of epoch 2's wall time in the uninterrupted job.
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/mlruns.db")
    wall = dict(history(mlflow.search_runs(experiment_names=["whole"])["run_id"][0], volatile=())["wall_time_s"])
    into_epoch_2 = (wall[2] - wall[1]) / 2
    job = tmp_path / "killed"
    proc = run_python(*cli(tmp_path, *args, "mlflow.experiment=killed", f"hydra.run.dir={job}"), cwd=tmp_path,
                      popen=dict(start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    status = [job / "s5" / "status.json", job / "s6" / "status.json"]
    deadline = time.time() + 300
    while time.time() < deadline and not all(s.is_file() and json.loads(s.read_text())["epoch"] >= 1 for s in status):
        time.sleep(0.02)
    time.sleep(into_epoch_2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    epochs = [json.loads(s.read_text())["epoch"] for s in status]
    assert epochs[0] == epochs[1] < 3, "the job ended before the kill"
    run_python(*cli(tmp_path, f"resume={job}", f"hydra.run.dir={tmp_path}/h"), cwd=tmp_path, check=True)
    a = mlflow.search_runs(experiment_names=["whole"]).sort_values("tags.caher.seed").reset_index(drop=True)
    b = mlflow.search_runs(experiment_names=["killed"]).sort_values("tags.caher.seed").reset_index(drop=True)
    assert len(b) == 2 and list(b["status"]) == ["FINISHED"] * 2 and list(b["tags.caher.seed"]) == ["5", "6"]
    for i in range(2):
        ha, hb = history(a["run_id"][i]), history(b["run_id"][i])
        assert set(ha) == set(hb) and {"eval/success_rate", "eval/final_distance", "train/critic_loss"} <= set(ha)
        for key in ha:
            assert [s for s, _ in hb[key]] == [1, 2, 3], (key, hb[key])  # each epoch once
            assert hb[key] == ha[key], key  # bit for bit
    assert history(a["run_id"][0]) != history(a["run_id"][1])
    for s in (5, 6):
        assert json.loads((job / f"s{s}" / "status.json").read_text())["status"] == "FINISHED"


def test_bf16_cast_once_per_step_matches_autocast_and_differs_from_fp32(tmp_path, demos, rng):
    """agent.precision=bf16 in a stacked job casts each hidden weight to bfloat16 once per step instead of at each
    use (autocast). Both round the same float32 weights to the same bfloat16 values and run the same bfloat16
    matmuls, so after 30 updates of 2 seeds their networks are equal bit for bit here; fp32's are 1e-2 away."""
    from caher.algos import OffPolicy
    from caher.envs import EnvSpec, EpisodeBatch, reward_fn
    from caher.stacked import SeedStack

    eb = EpisodeBatch("FetchPush-v4", 4)
    spec, rf = EnvSpec.of(eb.envs[0]), reward_fn(eb.envs[0])
    eps = [eb.rollout(lambda o, ag, g: rng.uniform(-1, 1, (len(o), 4)), list(range(4 * j, 4 * j + 4))) for j in range(2)]
    eb.close()
    torch.set_num_threads(1)

    def trained(precision, mode):
        algos = [OffPolicy(config(tmp_path, demos, f"seed={s}", "demos.count=0", "demos.path=null",
                                  f"agent.precision={precision}", algo="td3_her"), spec, rf, torch.device("cpu"))
                 for s in range(2)]
        for a, e in zip(algos, eps):
            a.observe(e)
        stack = SeedStack(algos, bf16_mode=mode)
        for _ in range(3):
            stack.train(10)
        stack.agent.push()
        return [torch.cat([p.flatten() for p in a.agent.actor.parameters()]) for a in algos]

    cast, auto, fp32 = trained("bf16", "cast"), trained("bf16", "autocast"), trained("fp32", "cast")
    for c, a, f in zip(cast, auto, fp32):
        assert torch.equal(c, a)
        assert (c - f).abs().max() > 1e-3
