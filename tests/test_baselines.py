"""Baselines of Tables 1-2 (DDPG, DDPG+HER, DDPGfD, GAIL): each runs a tiny epoch through the
shared trainer on both tasks and logs the standard metrics; DDPGfD's priorities and n-step targets,
and GAIL's discriminator and reward, are checked on hand-made data."""

import copy
import subprocess
import sys
from pathlib import Path

import mlflow
import numpy as np
import pytest
import torch

from baselines.ddpgfd import DDPGfD, NStepAgent, PrioritisedReplay, SumTree, n_step_fields
from baselines.gail import GAIL, gae, gail_reward
from caher import checkpoint, policy
from caher.agent import td_target
from caher.algos import OffPolicy, build
from caher.buffers import EpisodeStore, to_torch
from caher.config import AgentConfig
from caher.envs import EnvSpec, EpisodeBatch, make_env, reward_fn
from caher.trainer import Trainer, load_demos
from experiments.train import compose

ROOT = Path(__file__).parents[1]
TINY = ["train.epochs=1", "train.episodes_per_epoch=2", "train.updates_per_cycle=3", "train.eval_episodes=1",
        "train.progress=false"]
STANDARD = ("eval/success_rate", "eval/success_rate_ema", "eval/final_distance", "train/success_rate",
            "train/critic_loss", "train/actor_loss", "train/q_mean", "env_steps", "episodes", "updates", "wall_time_s")
USES_DEMOS = {"ddpgfd", "gail"}


@pytest.fixture(scope="module")
def demo_files(tmp_path_factory):
    """Three scripted high-quality demos per task (the standard 2000-episode sets are not built here)."""
    from caher import demos

    d = tmp_path_factory.mktemp("demos")
    out = {}
    for task in ("push", "pick_and_place"):
        eps, meta = demos.generate(task, "high", 3, seed=0)
        out[task] = demos.save(d / f"{task}-high-3.npz", eps, meta)
    return out


def env_with_root() -> dict:
    """The environment for a subprocess started outside the repository: the repository importable."""
    import os

    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    return env


def cfg_for(algo, task, demo_files, *extra):
    ov = [f"algo={algo}", f"task={task}", *TINY, "mlflow.enabled=false", *extra]
    if algo in USES_DEMOS:
        ov.append(f"demos.path={demo_files[task]}")
    return compose(ov)


# ---------------------------------------------------------------------------------------------
# Every algorithm through the shared trainer


@pytest.mark.parametrize("task", ["push", "pick_and_place"])
@pytest.mark.parametrize("algo", ["ddpg", "ddpg_her", "ddpgfd", "gail"])
def test_tiny_epoch_logs_standard_metrics(algo, task, demo_files, tmp_path):
    cfg = cfg_for(algo, task, demo_files)
    assert cfg.impl == {"ddpgfd": "ddpgfd", "gail": "gail"}.get(algo, "core")
    tr = Trainer(cfg, tmp_path)
    tr.run()
    (m,) = tr.history
    for k in STANDARD:
        assert k in m and np.isfinite(m[k]), k
    assert m["env_steps"] == 2 * 50 and m["episodes"] == 2
    if algo != "gail":
        assert m["updates"] == 3
    else:  # 10 PPO epochs x 1 minibatch of 64, fewer where the preset's KL stop ends them
        assert 1 <= m["updates"] <= 10 and m["train/ppo_frac"] == m["updates"] / 10
    if algo == "ddpgfd":
        assert 0 < m["train/demo_share"] < 1
    if algo == "gail":
        for k in ("train/disc_loss", "train/disc_acc", "train/gail_reward", "train/entropy"):
            assert k in m, k
    # the policy file is the shared format, and the checkpoint restores into a fresh algorithm
    pol = policy.load(tmp_path / "policy.pt")
    env = make_env(cfg.task.env_id)
    obs, _ = env.reset(seed=1)
    np.testing.assert_allclose(pol.act(obs), tr.algo.act(obs["observation"][None], obs["achieved_goal"][None],
                                                        obs["desired_goal"][None], explore=False)[0], atol=1e-5)
    env.close()
    ck = checkpoint.load(tmp_path / "checkpoint.pt")
    fresh = build(cfg, tr.spec, tr.reward_fn, tr.device, load_demos(cfg, tr.spec)[0])
    trained = tr.algo.state_dict()
    with pytest.raises(AssertionError):  # a fresh algorithm differs from the trained one ...
        assert_same_state(fresh.state_dict(), trained)
    fresh.load_state_dict(ck["algo"])
    # ... and after the checkpoint round trip every parameter, optimiser moment and counter is the trained one's,
    # read off the objects themselves too (a tensor missing from state_dict would be missing on both sides)
    assert_same_state(fresh.state_dict(), trained)
    assert_same_state(live_state(fresh), live_state(tr.algo))
    assert fresh.agent.updates == tr.algo.agent.updates
    opts = ("actor_opt", "value_opt", "disc_opt") if algo == "gail" else ("actor_opt", "critic_opt")
    for name in opts:
        assert len(getattr(tr.algo.agent, name).state) > 0, name  # the moments compared above exist


def live_state(algo) -> dict:
    """What the algorithm's agent holds, from its attributes: nets, optimisers (moments included), loose tensors
    (GAIL's log_std), normaliser statistics, generators; and DDPGfD's whole sum tree."""
    from caher.normalizer import Normalizer

    out = {}
    for k, v in vars(algo.agent).items():
        if k.startswith("_"):  # per-update scratch, not state
            continue
        if isinstance(v, (torch.nn.Module, torch.optim.Optimizer)):
            out[k] = v.state_dict()
        elif isinstance(v, torch.Tensor):
            out[k] = v.detach()
        elif isinstance(v, Normalizer):
            out[k] = (v.mean, v.std, v.count)
        elif isinstance(v, torch.Generator):
            out[k] = v.get_state()
    if hasattr(getattr(algo, "replay", None), "tree"):
        out["per_tree"] = algo.replay.tree.tree
    return out


def assert_same_state(a, b, path="state"):
    """Nested state dicts equal: tensors and arrays bitwise, everything else by ==."""
    if isinstance(a, dict):
        assert set(a) == set(b), (path, set(a) ^ set(b))
        for k in a:
            assert_same_state(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_state(x, y, f"{path}[{i}]")
    elif isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b), path
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=path)
    else:
        assert a == b, (path, a, b)


def test_cli_ddpgfd_logs_to_mlflow_and_bad_extra_key_is_one_line(tmp_path, demo_files):
    def cli(*args):
        cmd = [sys.executable, "-m", "experiments.train", *args, f"mlflow.tracking_uri=sqlite:///{tmp_path}/mlruns.db"]
        # run from tmp_path: MLflow's default artifact root (./mlruns) and Hydra's outputs resolve there
        return subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, env=env_with_root(), timeout=600)

    p = cli("algo=ddpgfd", "task=push", f"demos.path={demo_files['push']}", *TINY, f"hydra.run.dir={tmp_path}/run")
    assert p.returncode == 0, p.stderr[-3000:]
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/mlruns.db")
    df = mlflow.search_runs(experiment_names=["caher"])
    assert len(df) == 1 and df["params.impl"][0] == "ddpgfd" and df["params.extra.n_step"][0] == "10"
    for k in (*STANDARD, "train/demo_share", "train/per_beta"):
        assert f"metrics.{k}" in df.columns, k
    p = cli("algo=ddpgfd", "task=push", f"demos.path={demo_files['push']}", "+extra.nstep=3", *TINY,
            f"hydra.run.dir={tmp_path}/bad")
    assert p.returncode == 2
    assert "extra.nstep" in p.stderr and "extra.n_step" in p.stderr and "Traceback" not in p.stderr


# ---------------------------------------------------------------------------------------------
# Presets say what they run (docs/presets.md)


@pytest.mark.fast
def test_td3_caher_bc_explores_with_gaussian_noise_only_and_td3_caher_also_uniformly():
    """Algorithm 1, line 12: a ~ pi(s||g) + N(0, sigma), no uniformly random actions: td3_caher_bc. td3_caher adds the
    HER code's random_eps 0.3, which its 5-seed screen chose (docs/presets.md)."""
    for algo, eps in (("td3_caher", 0.3), ("td3_caher_bc", 0.0)):
        cfg = compose([f"algo={algo}"])
        assert cfg.agent.random_eps == eps and cfg.agent.expl_noise > 0, algo
        assert cfg.actor.action_l2 == 1.0 and cfg.caher.curiosity and cfg.caher.lambda_h == 0.5, algo
    a = OffPolicy(compose(["algo=td3_caher_bc", "demos.count=0", "mlflow.enabled=false"]), SPEC, dist_reward,
                  torch.device("cpu"))
    obs, goal = np.zeros((4000, SPEC.obs_dim), np.float32), np.zeros((4000, SPEC.goal_dim), np.float32)
    mean = a.act(obs, None, goal, explore=False)
    noise = a.act(obs, None, goal, explore=True, rng=np.random.default_rng(0)) - mean
    # Gaussian noise of std 0.2 (clipped at +-1): no action of a uniform draw's spread
    assert np.std(noise) == pytest.approx(0.2, rel=0.05) and np.abs(noise).max() < 1.2


@pytest.mark.fast
def test_td3_ablation_presets_differ_from_td3_caher_only_by_the_named_switches():
    """td3_her < td3_her_demos < td3_caher: each differs from the next by the switches its header names."""
    from omegaconf import OmegaConf

    from caher.tracking import flatten

    flat = {a: flatten(OmegaConf.to_container(OmegaConf.structured(compose([f"algo={a}"]))))
            for a in ("td3_caher", "td3_her_demos", "td3_her")}

    def diff(a, b):
        return {k for k in flat[a] if flat[a][k] != flat[b][k]}

    assert diff("td3_her_demos", "td3_caher") == {"algo", "caher.curiosity", "caher.lambda_h", "actor.action_l2"}
    assert diff("td3_her", "td3_her_demos") == {"algo", "demos.count"}


@pytest.mark.parametrize("algo", ["ddpg", "ddpg_her"])
@pytest.mark.fast
def test_ddpg_presets_use_the_her_code_defaults(algo):
    """openai/baselines her, experiment/config.py: action_l2 1, random_eps 0.3, noise_eps 0.2, polyak 0.95 once per
    cycle (her.py: update_target_net after the cycle's batches), norm eps 0.01 / clip 5, clip_obs 200, returns
    clipped, lr 1e-3, batch 256, gamma 1 - 1/T."""
    cfg = compose([f"algo={algo}", "demos.count=0", "mlflow.enabled=false"])
    a = cfg.agent
    assert cfg.actor.action_l2 == 1.0 and a.random_eps == 0.3 and a.expl_noise == 0.2 and a.tau == 0.05
    assert a.target_update == "cycle"
    assert (a.norm_eps, a.norm_clip, a.obs_clip, a.clip_return) == (0.01, 5.0, 200.0, True)
    assert (a.lr_actor, a.lr_critic, a.batch_size, a.gamma, a.hidden, a.layers) == (1e-3, 1e-3, 256, 0.98, 256, 3)
    assert a.learner == "ddpg" and cfg.replay.her == (algo == "ddpg_her") and cfg.replay.relabel_prob == 0.8
    assert cfg.train.n_envs == 2 and cfg.train.episodes_per_epoch == 100
    core = OffPolicy(cfg, SPEC, dist_reward, torch.device("cpu"))
    assert core.agent.action_l2 == 1.0 and not core.agent.td3


# ---------------------------------------------------------------------------------------------
# Relabelling switches

SPEC = EnvSpec("FetchPush-v4", 6, 3, 4, 5)


def dist_reward(ag, g):
    return -(np.linalg.norm(ag - g, axis=-1) > 0.05).astype(np.float32)


def random_episodes(n, rng, T=5, spec=SPEC):
    return {
        "observation": rng.normal(size=(n, T + 1, spec.obs_dim)).astype(np.float32),
        "achieved_goal": rng.normal(size=(n, T + 1, spec.goal_dim)).astype(np.float32),
        "desired_goal": np.repeat(rng.normal(size=(n, 1, spec.goal_dim)), T + 1, 1).astype(np.float32),
        "action": rng.uniform(-1, 1, (n, T, spec.act_dim)).astype(np.float32),
    }


@pytest.mark.parametrize("algo, relabels", [("ddpg", False), ("ddpg_her", True), ("ddpgfd", False)])
@pytest.mark.fast
def test_only_her_presets_relabel_goals(algo, relabels, rng, demo_files):
    cfg = compose([f"algo={algo}", "demos.count=0", "mlflow.enabled=false"])
    algo_ = (DDPGfD if cfg.impl == "ddpgfd" else OffPolicy)(cfg, SPEC, dist_reward, torch.device("cpu"))
    algo_.observe(random_episodes(8, rng))
    b = algo_.replay.sample(512, rng)
    assert b["relabelled"].any() == relabels
    if not relabels:
        np.testing.assert_array_equal(b["goal"], algo_.store.g[b["ep"], b["t"]])
        np.testing.assert_array_equal(b["reward"], dist_reward(algo_.store.ag[b["ep"], b["t"] + 1], b["goal"]))


# ---------------------------------------------------------------------------------------------
# DDPGfD


def make_per(rng, n_demo=4, n_agent=4, **kw):
    demo = EpisodeStore(SPEC, n_demo * SPEC.horizon)
    demo.add(random_episodes(n_demo, rng))
    store = EpisodeStore(SPEC, 100 * SPEC.horizon)
    kw = {"alpha": 0.5, "beta0": 0.4, "beta_steps": 10, "eps": 1e-3, "eps_demo": 1.0, "n_step": 3, **kw}
    rep = PrioritisedReplay(store, dist_reward, demo_store=demo, gamma=0.9, **kw)
    rep.added(store.add(random_episodes(n_agent, rng)))
    return rep


@pytest.mark.fast
def test_sum_tree_samples_proportionally(rng):
    t = SumTree(6)
    t.update(np.arange(6), np.array([1.0, 0.0, 3.0, 0.0, 0.0, 4.0]))
    assert t.total == 8.0
    freq = np.bincount(t.find(rng.random(80_000) * t.total), minlength=6) / 80_000
    np.testing.assert_allclose(freq, [1 / 8, 0, 3 / 8, 0, 0, 4 / 8], atol=0.01)
    t.update(np.array([2, 2]), np.array([0.0, 0.0]))  # duplicates: last write wins
    assert t.total == 5.0 and 2 not in t.find(rng.random(1000) * t.total)


@pytest.mark.fast
def test_demo_transitions_keep_higher_priority_at_equal_td_error(rng):
    rep = make_per(rng)
    b = rep.sample(64, rng)
    assert b["is_demo"].any() and (~b["is_demo"]).any()
    td = torch.full((64,), 0.5)
    rep.after_update(b, {"td_error": td})
    leaves = rep.tree.leaves[b["idx"]]
    # Vecerik et al.'s p = delta^2 + lambda_3 |grad_a Q|^2 + eps + eps_D (lambda_3 = 0 here)
    np.testing.assert_allclose(leaves[b["is_demo"]], (0.25 + 1e-3 + 1.0) ** 0.5)
    np.testing.assert_allclose(leaves[~b["is_demo"]], (0.25 + 1e-3) ** 0.5)
    assert leaves[b["is_demo"]].min() > leaves[~b["is_demo"]].max()
    # Same TD error everywhere: demo transitions are drawn more often per transition.
    all_idx = np.arange(rep.n_valid)
    is_demo = all_idx < rep.n_demo
    rep.after_update({"idx": all_idx, "is_demo": is_demo}, {"td_error": np.full(rep.n_valid, 0.5)})
    s = rep.sample(20_000, rng)
    per_demo = s["is_demo"].mean() / is_demo.mean()
    per_agent = (~s["is_demo"]).mean() / (~is_demo).mean()
    assert per_demo / per_agent == pytest.approx(((1.251) / 0.251) ** 0.5, rel=0.05)
    # importance weights: (p_min / p_i)^beta, the largest equal to 1
    w_agent, w_demo = s["weights"][~s["is_demo"]], s["weights"][s["is_demo"]]
    np.testing.assert_allclose(w_agent, 1.0)
    beta = rep.beta0 + (1 - rep.beta0) * 1 / 10  # one batch drawn before this one, beta_steps = 10
    np.testing.assert_allclose(w_demo, ((0.251 / 1.251) ** 0.5) ** beta, rtol=1e-5)
    # a new agent episode enters at the largest priority seen
    slots = rep.store.add(random_episodes(1, rng))
    rep.added(slots)
    assert rep.tree.leaves[rep.n_demo + slots[0] * 5] == pytest.approx(1.251 ** 0.5)


@pytest.mark.fast
def test_priority_adds_lambda_3_times_the_squared_action_gradient(rng):
    """Vecerik et al. sec. IV: p_i = delta_i^2 + lambda_3 |grad_a Q(s_i, a_i)|^2 + eps + eps_D."""
    rep = make_per(rng, lambda_3=0.5)
    b = rep.sample(64, rng)
    td, g2 = rng.normal(size=64), rng.uniform(0, 4, 64)
    rep.after_update(b, {"td_error": torch.tensor(td), "action_grad_sq": torch.tensor(g2)})
    expected = (td**2 + 0.5 * g2 + 1e-3 + 1.0 * b["is_demo"]) ** 0.5
    last = {i: k for k, i in enumerate(b["idx"])}  # a transition drawn twice keeps its last write
    np.testing.assert_allclose(rep.tree.leaves[list(last)], expected[list(last.values())], rtol=1e-6)
    with pytest.raises(KeyError, match="action_grad_sq"):
        rep.after_update(b, {"td_error": torch.tensor(td)})


@pytest.mark.fast
def test_n_step_agent_reports_the_critics_action_gradient_at_the_stored_action(rng):
    ag = NStepAgent(AgentConfig(learner="ddpg"), SPEC, torch.device("cpu"))
    ag.lambda_3 = 1.0
    B = 16
    b = {"obs": torch.randn(B, 6), "goal": torch.randn(B, 3), "action": torch.rand(B, 4) * 2 - 1,
         "reward": -torch.ones(B), "next_obs": torch.randn(B, 6), "n_reward": -torch.rand(B) * 3,
         "n_next_obs": torch.randn(B, 6), "n_discount": torch.full((B,), 0.98**3), "weights": torch.rand(B)}
    x = ag.inputs(b["obs"], b["goal"])
    a = b["action"].clone().requires_grad_(True)
    (g,) = torch.autograd.grad(ag.critic(x, a)[0].sum(), a)  # before the update's critic step
    loss_l3, aux = ag.critic_loss(b)
    torch.testing.assert_close(aux["action_grad_sq"], g.pow(2).sum(-1))
    ag.lambda_3 = 0.0
    loss_0, aux0 = ag.critic_loss(b)
    assert "action_grad_sq" not in aux0
    torch.testing.assert_close(loss_l3.detach(), loss_0.detach())  # the loss itself does not change
    ag.lambda_3 = 1.0
    info = ag.update(b)
    torch.testing.assert_close(info["action_grad_sq"], g.pow(2).sum(-1))


def hand_made_store():
    """One episode, T = 5: the achieved goal is on the goal after steps 2 and 3 only, so the
    rewards of steps 0..4 are [-1, -1, 0, 0, -1]."""
    st = EpisodeStore(SPEC, 5)
    far, goal = np.array([1.0, 0, 0]), np.zeros(3)
    ag = np.stack([far, far, far, goal, goal, far]).astype(np.float32)
    st.add({"observation": np.arange(6, dtype=np.float32)[None, :, None].repeat(6, 2),
            "achieved_goal": ag[None], "desired_goal": np.zeros((1, 6, 3), np.float32),
            "action": np.zeros((1, 5, 4), np.float32)})
    return st


@pytest.mark.fast
def test_n_step_fields_on_hand_made_episode():
    st = hand_made_store()
    t = np.arange(5)
    ep = np.zeros(5, int)
    f = n_step_fields(st, ep, t, st.g[ep, t], np.zeros(5, bool), dist_reward, n=3, gamma=0.9)
    # t=0: -1 - 0.9 + 0;  t=1: -1 + 0 + 0;  t=2: 0 + 0 - 0.81;  t=3 (2 steps left): 0 - 0.9;  t=4: -1
    np.testing.assert_allclose(f["n_reward"], [-1.9, -1.0, -0.81, -0.9, -1.0], rtol=1e-6)
    np.testing.assert_allclose(f["n_next_obs"][:, 0], [3, 4, 5, 5, 5])  # obs_t == t here
    np.testing.assert_allclose(f["n_discount"], [0.729, 0.729, 0.729, 0.81, 0.9], rtol=1e-6)
    y = td_target(torch.tensor(f["n_reward"]), torch.full((1, 5), -2.0), 0.9, discount=torch.tensor(f["n_discount"]))
    np.testing.assert_allclose(y.numpy(), f["n_reward"] - 2.0 * f["n_discount"], rtol=1e-6)
    # the replay's batches carry the same fields
    rep = PrioritisedReplay(st, dist_reward, demo_store=None, gamma=0.9, n_step=3)
    rep.added(np.array([0]))
    b = rep.sample(64, np.random.default_rng(0))
    np.testing.assert_allclose(b["n_reward"], f["n_reward"][b["t"]], rtol=1e-6)
    np.testing.assert_allclose(b["n_discount"], f["n_discount"][b["t"]], rtol=1e-6)


@pytest.mark.fast
def test_n_step_returns_of_relabelled_transitions_by_hand():
    """DDPGfD + HER with lambda_h = 0.5: the n-step return of a relabelled transition sums the hindsight rewards
    lambda_h * r(s_{t+k+1}, g^h) of the SAME hindsight goal (eq. 12), a real one the real rewards; the critic
    loss then uses yn = n_reward + gamma^n' Q'(s_{t+n'}) (Vecerik et al. sec. IV-A), clipped to [-1/(1-gamma), 0].
    One episode, T = 5, achieved goals s_0..s_5 = A B G G A B, desired goal D reached nowhere (real r = -1)."""
    A, B, G, D = [1.0, 0, 0], [0, 1.0, 0], [0, 0, 0.0], [5.0, 5.0, 5.0]
    st = EpisodeStore(SPEC, 5)
    st.add({"observation": np.arange(6, dtype=np.float32)[None, :, None].repeat(6, 2),
            "achieved_goal": np.array([[A, B, G, G, A, B]], np.float32),
            "desired_goal": np.array([[D] * 6], np.float32), "action": np.zeros((1, 5, 4), np.float32)})
    # n = 3, gamma = 0.9; hindsight rewards of steps 0..4 for goal A: 0.5 * [-1, -1, -1, 0, -1], for B:
    # 0.5 * [0, -1, -1, -1, 0], for G: 0.5 * [-1, 0, 0, -1, -1]; n-step sums over steps t..t+n'-1, n' = min(3, 5 - t)
    hand = {  # (goal, t) -> (1-step reward, n-step reward)
        ("A", 0): (-0.5, -1.355), ("A", 1): (-0.5, -0.95), ("A", 2): (-0.5, -0.905), ("A", 3): (0.0, -0.45),
        ("B", 0): (0.0, -0.855), ("B", 1): (-0.5, -1.355), ("B", 2): (-0.5, -0.95), ("B", 3): (-0.5, -0.5),
        ("B", 4): (0.0, 0.0), ("G", 0): (-0.5, -0.5), ("G", 1): (0.0, -0.405), ("G", 2): (0.0, -0.855),
        ("D", 0): (-1.0, -2.71), ("D", 1): (-1.0, -2.71), ("D", 2): (-1.0, -2.71), ("D", 3): (-1.0, -1.9),
        ("D", 4): (-1.0, -1.0),
    }
    disc = np.array([0.729, 0.729, 0.729, 0.81, 0.9])  # gamma^n'
    rep = PrioritisedReplay(st, dist_reward, her=True, relabel_prob=0.5, lambda_h=0.5, gamma=0.9, n_step=3)
    rep.added(np.array([0]))
    b = rep.sample(256, np.random.default_rng(0))
    names = {tuple(v): k for k, v in zip("ABGD", (A, B, G, D))}
    keys = [(names[tuple(g.tolist())], int(t)) for g, t in zip(b["goal"], b["t"])]
    assert {k[0] for k in keys} == set("ABGD") and all((k[0] == "D") != h for k, h in zip(keys, b["relabelled"]))
    np.testing.assert_allclose(b["reward"], [hand[k][0] for k in keys], rtol=1e-6)
    np.testing.assert_allclose(b["n_reward"], [hand[k][1] for k in keys], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(b["n_discount"], disc[b["t"]], rtol=1e-6)
    np.testing.assert_array_equal(b["n_next_obs"][:, 0], np.minimum(b["t"] + 3, 5))
    # the critic loss on this batch, with Q' = -2 everywhere and Q = 0: mean(w [y1^2 + lambda_n yn^2]), w = 1
    ag = NStepAgent(AgentConfig(learner="ddpg", gamma=0.9), SPEC, torch.device("cpu"))
    with torch.no_grad():
        for net, value in ((ag.critic_target, -2.0), (ag.critic, 0.0)):
            net.out.weight.zero_()
            net.out.bias.fill_(value)
    y1 = np.clip([hand[k][0] - 0.9 * 2 for k in keys], -10, 0)
    yn = np.clip([hand[k][1] - disc[t] * 2 for k, t in zip(keys, b["t"])], -10, 0)
    np.testing.assert_array_equal(b["weights"], 1.0)
    loss, _ = ag.critic_loss(to_torch(b, torch.device("cpu"), rep.tensor_keys))
    assert loss.item() == pytest.approx(np.mean(y1**2 + yn**2), rel=1e-6)


@pytest.mark.fast
def test_n_step_critic_loss_is_one_step_plus_lambda_n_step(rng):
    ag = NStepAgent(AgentConfig(learner="ddpg"), SPEC, torch.device("cpu"))
    B = 16
    b = {"obs": torch.randn(B, 6), "goal": torch.randn(B, 3), "action": torch.rand(B, 4) * 2 - 1,
         "reward": -torch.ones(B), "next_obs": torch.randn(B, 6), "n_reward": -torch.rand(B) * 3,
         "n_next_obs": torch.randn(B, 6), "n_discount": torch.full((B,), 0.98**3), "weights": torch.rand(B)}
    ag.lambda_n = 0.0
    one_step, _ = ag.critic_loss(b)
    ag.lambda_n = 0.7
    loss, aux = ag.critic_loss(b)
    with torch.no_grad():
        xn = ag.inputs(b["n_next_obs"], b["goal"])
        yn = (b["n_reward"] + b["n_discount"] * ag.critic_target(xn, ag.actor_target(xn))[0]).clamp(-50, 0)
        q = ag.critic(ag.inputs(b["obs"], b["goal"]), b["action"])[0]
        n_term = (b["weights"] * (yn - q) ** 2).mean()
    torch.testing.assert_close(loss.detach(), one_step.detach() + 0.7 * n_term)
    assert aux["td_error"].shape == (B,)


@pytest.mark.fast
def test_ddpgfd_priorities_survive_a_weights_only_checkpoint(rng, demo_files, tmp_path):
    cfg = compose(["algo=ddpgfd", "demos.count=0", "mlflow.enabled=false", "train.updates_per_cycle=2"])
    a = DDPGfD(cfg, SPEC, dist_reward, torch.device("cpu"), demos=random_episodes(3, rng))
    a.observe(random_episodes(2, rng))
    a.train(4)
    checkpoint.save(tmp_path / "ck.pt", {"algo": a.state_dict()})
    b = DDPGfD(cfg, SPEC, dist_reward, torch.device("cpu"), demos=random_episodes(3, rng))
    b.load_state_dict(checkpoint.load(tmp_path / "ck.pt")["algo"])
    np.testing.assert_array_equal(a.replay.tree.tree, b.replay.tree.tree)
    assert b.replay.samples == 4 and b.replay.max_priority == a.replay.max_priority


def test_ddpgfd_updates_leave_no_denormal_weights(rng):
    """The L2 terms drive dead units' weights into float32 denormals, which make CPU matmuls many times
    slower (updates slowed ~5x over 5 Push epochs); DDPGfD.train flushes them and runs with flush-to-zero."""
    from baselines.ddpgfd import FLOAT32_TINY, _agent_tensors, flush_denormals_

    cfg = compose(["algo=ddpgfd", "demos.count=0", "mlflow.enabled=false"])
    a = DDPGfD(cfg, SPEC, dist_reward, torch.device("cpu"), demos=random_episodes(3, rng))
    a.observe(random_episodes(2, rng))
    a.train(2)  # creates the Adam moments

    def denormals():
        return sum(int(((t != 0) & (t.abs() < FLOAT32_TINY)).sum()) for t in _agent_tensors(a.agent))

    with torch.no_grad():
        for t in _agent_tensors(a.agent):
            t.view(-1)[::7] = 1e-40
    assert denormals() > 1000
    a.train(3)
    assert denormals() == 0
    # flush-to-zero is switched back off afterwards (PyTorch's default): denormals exist again
    assert (torch.tensor([1e-30]) * torch.tensor([1e-10])).item() > 0
    x = torch.tensor([1e-40, -1e-39, 1e-37, 0.0, 1.0])
    assert flush_denormals_([x]) == 2 and x.tolist() == [0.0, 0.0, pytest.approx(1e-37), 0.0, 1.0]


@pytest.mark.fast
def test_ddpgfd_rejects_unknown_extra_key_naming_valid_ones():
    cfg = compose(["algo=ddpgfd", "demos.count=0", "+extra.bogus=1"])
    with pytest.raises(ValueError, match=r"extra\.bogus.*extra\.n_step"):
        DDPGfD(cfg, SPEC, dist_reward, torch.device("cpu"))


# ---------------------------------------------------------------------------------------------
# GAIL


@pytest.fixture(scope="module")
def gail_push(demo_files):
    from caher import demos

    cfg = compose(["algo=gail", "task=push", f"demos.path={demo_files['push']}", "mlflow.enabled=false"])
    env = make_env("FetchPush-v4")
    spec = EnvSpec.of(env)
    eps, _ = demos.load(demo_files["push"], env_spec=spec)
    g = GAIL(cfg, spec, reward_fn(env), torch.device("cpu"), eps)
    env.close()
    return g, spec


def test_gail_discriminator_separates_demos_from_random_transitions(gail_push):
    g, spec = gail_push
    batch = EpisodeBatch("FetchPush-v4", 2)
    r = np.random.default_rng(0)
    ep = batch.rollout(lambda o, ag, goal: r.uniform(-1, 1, (o.shape[0], 4)), [11, 12])
    batch.close()
    T = spec.horizon
    x = g.agent.inputs(ep["observation"][:, :T].reshape(-1, spec.obs_dim), ep["desired_goal"][:, :T].reshape(-1, 3))
    a = torch.as_tensor(ep["action"].reshape(-1, 4))
    for _ in range(60):
        g.disc_step(x, a)
    with torch.no_grad():
        xd = g.agent.inputs(g.demo_obs, g.demo_goal)
        ad = torch.as_tensor(g.demo_act)
        acc = 0.5 * ((g.agent.disc_logits(xd, ad) > 0).float().mean() + (g.agent.disc_logits(x, a) < 0).float().mean())
    assert acc > 0.9
    # reward = -log(1 - D), D = sigmoid(logit) = P(demo): higher on demo transitions
    with torch.no_grad():
        assert g.reward(xd, ad).mean() > g.reward(x, a).mean()


# -log(1 - D) for D = sigmoid(l), by hand: l = -2: D = 0.1192029, -log(0.8807971) = 0.1269280; l = 0: log 2;
# l = 0.5: D = 0.6224593, -log(0.3775407) = 0.9740770; l = 3: -log(0.0474259) = 3.0485874; l = 30: 30 + 9e-14
HAND_LOGITS = [-2.0, 0.0, 0.5, 3.0, 30.0]
HAND_REWARDS = [0.1269280, 0.6931472, 0.9740770, 3.0485874, 30.0]


@pytest.mark.fast
def test_gail_reward_is_minus_log_one_minus_d_on_hand_values(gail_push):
    """Ho & Ermon's reward with D = P(demo), r = -log(1 - D(x, a)): the pure function, and GAIL.reward through
    a discriminator whose logit is known (output layer zeroed, bias l)."""
    torch.testing.assert_close(gail_reward(torch.tensor(HAND_LOGITS)), torch.tensor(HAND_REWARDS), rtol=1e-6, atol=1e-7)
    g, spec = gail_push
    x, a = torch.randn(6, spec.obs_dim + spec.goal_dim), torch.rand(6, spec.act_dim) * 2 - 1
    disc = g.agent.disc
    try:
        for logit, r in zip(HAND_LOGITS, HAND_REWARDS):
            g.agent.disc = copy.deepcopy(disc)
            with torch.no_grad():
                g.agent.disc[-1].weight.zero_()
                g.agent.disc[-1].bias.fill_(logit)
            torch.testing.assert_close(g.reward(x, a), torch.full((6,), r), rtol=1e-6, atol=1e-7)
    finally:
        g.agent.disc = disc


@pytest.mark.fast
def test_gail_acts_by_gaussian_around_the_tanh_actor_and_keeps_raw_samples(gail_push):
    g, spec = gail_push
    r = np.random.default_rng(1)
    obs, goal = r.normal(size=(5000, spec.obs_dim)).astype(np.float32), r.normal(size=(5000, 3)).astype(np.float32)
    mean = g.act(obs, None, goal, explore=False)
    assert np.abs(mean).max() <= 1
    g._pending = []
    a = g.act(obs, None, goal, explore=True, rng=r)
    raw = g._pending[-1]
    g._pending = []
    np.testing.assert_array_equal(a, np.clip(raw, -1, 1))
    assert np.std(raw - mean) == pytest.approx(g.opts["init_std"], rel=0.05)


@pytest.mark.fast
def test_gail_observe_fails_loudly_when_raw_actions_do_not_match(gail_push):
    g, spec = gail_push
    r = np.random.default_rng(2)
    T, k = spec.horizon, 2
    obs, goal = r.normal(size=(3, spec.obs_dim)).astype(np.float32), r.normal(size=(3, 3)).astype(np.float32)
    g._pending = []
    acts = [g.act(obs, None, goal, explore=True, rng=r) for _ in range(T)]  # 3 rows: a spare env's row last
    ep = {"observation": np.zeros((k, T + 1, spec.obs_dim), np.float32), "achieved_goal": np.zeros((k, T + 1, 3), np.float32),
          "desired_goal": np.zeros((k, T + 1, 3), np.float32), "action": np.stack([a[:k] for a in acts], 1)}
    saved = g._pending
    g.observe(ep)  # matches (rows beyond k are a vector env's dropped spare envs)
    np.testing.assert_array_equal(g.buffer[-1]["raw_action"], np.stack([p[:k] for p in saved], 1))
    g.buffer.pop()
    g._pending = list(saved)
    bad = dict(ep, action=ep["action"].copy())
    bad["action"][1, 7] += 0.5
    with pytest.raises(ValueError, match="not the clipped raw samples"):
        g.observe(bad)
    with pytest.raises(ValueError, match=r"got 0 pending sampled steps"):
        g.observe(ep)  # nothing sampled for it (observe cleared the pending samples)
    g._pending = list(saved[:-1])
    with pytest.raises(ValueError, match="pending sampled steps"):
        g.observe(ep)
    assert g._pending == []


@pytest.mark.fast
def test_gail_goal_normaliser_sees_desired_goals_only(gail_push, demo_files):
    """No relabelling in GAIL, so its goal inputs (and statistics) are desired goals only."""
    from caher import demos

    g, spec = gail_push
    eps, _ = demos.load(demo_files["push"], env_spec=spec)
    fresh = GAIL(compose(["algo=gail", "task=push", f"demos.path={demo_files['push']}"]), spec, dist_reward,
                 torch.device("cpu"), eps)
    np.testing.assert_allclose(fresh.agent.g_norm.mean, eps["desired_goal"].reshape(-1, 3).mean(0), rtol=1e-5)


def push_gail(demo_files, *overrides) -> GAIL:
    """A GAIL on Push with the fixture's 3 demos and these config overrides."""
    from caher import demos

    env = make_env("FetchPush-v4")
    spec, rew = EnvSpec.of(env), reward_fn(env)
    env.close()
    eps, _ = demos.load(demo_files["push"], env_spec=spec)
    return GAIL(compose(["algo=gail", "task=push", f"demos.path={demo_files['push']}", *overrides]), spec, rew,
                torch.device("cpu"), eps)


def uniform_rollout(seed: int, first_env_seed: int) -> list[dict[str, np.ndarray]]:
    """20 Push episodes of uniform random actions as GAIL buffers them (uniform actions: clipping leaves them, so
    the raw actions are the actions)."""
    batch = EpisodeBatch("FetchPush-v4", 2)
    r = np.random.default_rng(seed)
    eps = [batch.rollout(lambda o, ag, goal: r.uniform(-1, 1, (o.shape[0], 4)),
                         [first_env_seed + 2 * k, first_env_seed + 1 + 2 * k]) for k in range(10)]
    batch.close()
    return [{**{k: ep[k] for k in ("observation", "achieved_goal", "desired_goal", "action")},
             "raw_action": ep["action"]} for ep in eps]


def test_gail_target_kl_stops_the_ppo_passes_before_a_step_past_it(demo_files):
    """extra.target_kl=t: every minibatch step that runs starts within 1.5 t of the rollout's policy (SB3's PPO
    early stop) and the passes end early; t=0 runs all ppo_epochs x N/minibatch steps and drifts past 1.5 t."""
    rollout = uniform_rollout(3, 20)
    out = {}
    for t in (0.0, 0.01):
        g = push_gail(demo_files, f"extra.target_kl={t}")
        g.buffer = list(rollout)
        out[t] = (g.train(1), g.updates)
    planned = 10 * (1000 // 64)
    (full, n_full), (kl, n_kl) = out[0.0], out[0.01]
    assert n_full == planned and full["ppo_frac"] == 1 and full["approx_kl"] > 0.015
    assert 1 <= n_kl < planned and kl["ppo_frac"] == n_kl / planned and kl["approx_kl"] <= 0.015


@pytest.mark.fast
def test_gae_on_hand_made_rewards():
    adv, ret = gae(torch.tensor([[1.0, 1.0]]), torch.tensor([[0.5, 0.0]]), torch.tensor([2.0]), gamma=0.5, lam=1.0)
    # t=1: 1 + 0.5*2 - 0 = 2;  t=0: delta 1 + 0.5*0 - 0.5 = 0.5, + 0.5*2 = 1.5
    torch.testing.assert_close(adv, torch.tensor([[1.5, 2.0]]))
    torch.testing.assert_close(ret, torch.tensor([[2.0, 2.0]]))


@pytest.mark.fast
def test_gail_needs_demos():
    cfg = compose(["algo=gail", "demos.count=0"])
    with pytest.raises(ValueError, match="demos"):
        GAIL(cfg, SPEC, dist_reward, torch.device("cpu"))


def test_gail_bc_start_fits_the_policy_mean_to_the_demo_actions_and_nothing_else(demo_files):
    """extra.bc_steps=n: n Adam steps on ||mu(x) - a_demo||^2 before the first rollout shrink the mean's MSE to
    the demo actions; log sigma, value and discriminator stay as at bc_steps=0 (same seed), and the first PPO
    iteration logs the two MSEs."""
    g = {n: push_gail(demo_files, f"+extra.bc_steps={n}") for n in (0, 300)}
    x = g[0].agent.inputs(g[0].demo_obs, g[0].demo_goal)
    a = torch.as_tensor(g[0].demo_act)
    with torch.no_grad():
        mse = {n: float(torch.nn.functional.mse_loss(g[n].agent.actor(x), a)) for n in g}
    before, after = g[300].bc_loss
    assert g[0].bc_loss is None and before == pytest.approx(mse[0], rel=1e-5) and after == pytest.approx(mse[300])
    assert after < 0.5 * before
    for k in ("value", "disc"):
        assert_same_state(getattr(g[0].agent, k).state_dict(), getattr(g[300].agent, k).state_dict(), k)
    torch.testing.assert_close(g[0].agent.log_std, g[300].agent.log_std)
    rollout = uniform_rollout(5, 40)
    logs = []
    for _ in range(2):
        g[300].buffer = list(rollout)
        logs.append(g[300].train(1))
    assert (logs[0]["bc_mse_start"], logs[0]["bc_mse_end"]) == (before, after) and "bc_mse_end" not in logs[1]


def test_gail_bc_with_std_is_baselines_sampled_action_loss_and_shrinks_log_std(demo_files):
    """extra.bc_std=true: the BC loss is on mu(x) + sigma * eps (OpenAI baselines' behavior_clone), so log sigma
    falls from init_std as the mean's MSE does; without it log sigma stays at init_std."""
    g = {b: push_gail(demo_files, "+extra.bc_steps=300", f"+extra.bc_std={str(b).lower()}") for b in (False, True)}
    std = {b: g[b].agent.log_std.detach().exp() for b in g}
    torch.testing.assert_close(std[False], torch.full((4,), 0.5))
    assert (std[True] < 0.5 * 0.95).all()  # Adam moves log sigma by at most ~lr per step: 300 x 3e-4
    assert g[True].bc_loss[1] < 0.5 * g[True].bc_loss[0]


def test_gail_ppo_step_climbs_a_known_reward(demo_files):
    """The whole policy step (GAE, normalised advantages, clipped surrogate, KL stop) ascends its reward: with D's
    reward replaced by -||a - 0.5||^2 (disc_steps=0), a few PPO iterations on the policy's own rollouts move the
    mean action toward 0.5 on every dimension."""
    g = push_gail(demo_files, "extra.disc_steps=0")
    g.reward = lambda x, a: -((a - 0.5) ** 2).sum(-1)
    x = g.agent.inputs(g.demo_obs, g.demo_goal)

    def gap():
        with torch.no_grad():
            return (g.agent.actor(x) - 0.5).abs().mean(0)

    before = gap()
    batch = EpisodeBatch("FetchPush-v4", 2)
    for it in range(4):
        while g.buffered < g.rollout_episodes:
            g.observe(batch.rollout(lambda o, ag, goal: g.act(o, ag, goal, explore=True), [100 + it * 20 + g.buffered,
                                                                                          101 + it * 20 + g.buffered]))
        assert g.train(1)["gail_reward"] < 0
    batch.close()
    assert (gap() < before - 0.05).all(), (before, gap())
