"""Collection backends: the Gymnasium vector envs give exactly the in-process lock-step arrays."""

import numpy as np
import pytest

from caher.envs import EpisodeBatch, VectorEpisodeBatch, episode_batch, resolve_vector_mode


def scripted(actions):
    """A policy that replays ``actions[t, :k]`` and so ignores its inputs."""
    step = [0]

    def act(o, ag, g):
        a = actions[step[0], : len(o)]
        step[0] += 1
        return a

    return act


@pytest.mark.parametrize("mode", ["sync", "async"])
@pytest.mark.fast
def test_vector_rollout_equals_inline_rollout(mode):
    acts = np.random.default_rng(0).uniform(-1, 1, (50, 3, 4)).astype(np.float32)
    ref = EpisodeBatch("FetchPush-v4", 2).rollout(scripted(acts), [11, 12], record=True)
    venv = VectorEpisodeBatch("FetchPush-v4", 3, mode=mode)
    try:
        got = venv.rollout(scripted(acts), [11, 12], record=True)  # one spare env, dropped
        assert set(got) == set(ref)
        for k in ref:
            assert got[k].shape == ref[k].shape, k
            np.testing.assert_array_equal(got[k], ref[k], err_msg=k)
        assert np.abs(got["object_velp"]).max() > 0  # the random arm does move the block
        again = venv.rollout(scripted(acts), [11, 12])  # a second rollout resets cleanly
        np.testing.assert_array_equal(again["observation"], ref["observation"])
    finally:
        venv.close()


@pytest.mark.fast
def test_vector_mode_resolution_and_bad_mode():
    assert resolve_vector_mode("auto", 1) == "inline"
    assert resolve_vector_mode("sync", 4) == "sync"
    with pytest.raises(ValueError, match="train.vector_env"):
        episode_batch("FetchPush-v4", 2, mode="threads")


def test_collection_backend_does_not_change_a_run(tmp_path):
    """inline lock step, episode worker processes and the async vector env (train + eval) give the same run."""
    from omegaconf import OmegaConf

    from caher.config import Config
    from caher.trainer import Trainer

    curves = []
    for mode in ("inline", "process", "async"):
        cfg = OmegaConf.structured(Config(algo="td3_her"))
        cfg.train.epochs, cfg.train.episodes_per_epoch, cfg.train.eval_episodes = 2, 4, 3
        cfg.train.updates_per_cycle, cfg.train.torch_threads, cfg.train.vector_env = 5, 1, mode
        cfg.train.progress, cfg.mlflow.enabled = False, False
        tr = Trainer(OmegaConf.to_object(cfg), tmp_path / mode)
        assert tr.vector_mode == mode
        tr.run()
        curves.append([(m["train/critic_loss"], m["eval/final_distance"], m["eval/action_jitter"]) for m in tr.history])
    assert curves[0] == curves[1] == curves[2]


@pytest.mark.fast
def test_numpy_collection_policy_matches_the_torch_actor_and_explores_per_episode():
    import torch

    from caher.agent import Agent
    from caher.collect import NumpyPolicy
    from caher.config import AgentConfig
    from caher.envs import EnvSpec

    ag = Agent(AgentConfig(), EnvSpec("x", 25, 3, 4, 50), torch.device("cpu"))
    r = np.random.default_rng(0)
    ag.o_norm.update(r.normal(1.0, 2.0, (500, 25)))
    ag.g_norm.update(r.normal(0.5, 0.1, (500, 3)))
    obs, goal = r.normal(1.0, 2.0, (7, 25)).astype(np.float32), r.normal(0.5, 0.1, (7, 3)).astype(np.float32)
    pol = NumpyPolicy.from_agent(ag)
    with torch.no_grad():
        torch_actions = ag.actor(ag.inputs(torch.as_tensor(obs), torch.as_tensor(goal))).numpy()
    np.testing.assert_allclose(pol(obs, goal), torch_actions, atol=1e-5)
    np.testing.assert_array_equal(pol(obs[:3], goal[:3]), pol(obs, goal)[:3])  # rows independent of batch size
    gens = [np.random.default_rng([0, i, 7]) for i in range(7)]
    a = pol(obs, goal, gens)
    assert np.all(np.abs(a) <= 1) and not np.allclose(a, pol(obs, goal))
    b = pol(obs[2:3], goal[2:3], [np.random.default_rng([0, 2, 7])])  # episode 2 alone draws the same noise
    np.testing.assert_array_equal(a[2:3], b)


@pytest.mark.fast
def test_the_exploration_rule_draws_noise_then_uniform_then_coin_per_row():
    """caher.collect.explore, the one exploration rule (training's, and OffPolicy.act's): row i draws from its
    generator standard_normal(d), uniform(-1, 1, d), random() in this order, and takes the uniform action when
    the coin is below random_eps, else clip(a + expl_noise * noise, -1, 1) (Algorithm 1, line 12; HER code)."""
    import torch

    from caher.algos import OffPolicy
    from caher.collect import explore
    from caher.envs import EnvSpec
    from experiments.train import compose

    a = np.array([[0.0, 0.5, -0.9, 0.99]] * 40, np.float32)
    out = explore(a, [np.random.default_rng([3, i]) for i in range(40)], 0.2, 0.3)
    expected, coins = np.empty_like(a), []
    for i in range(40):
        r = np.random.default_rng([3, i])
        noise, rand, coin = r.standard_normal(4), r.uniform(-1, 1, 4), r.random()
        expected[i] = rand if coin < 0.3 else np.clip(a[i] + 0.2 * noise, -1, 1)
        coins.append(coin < 0.3)
    np.testing.assert_array_equal(out, expected)
    assert 0 < sum(coins) < 40  # both branches taken
    one = np.random.default_rng(5)  # one generator serves the rows in order
    np.testing.assert_array_equal(explore(a[:3], np.random.default_rng(5), 0.2, 0.3),
                                  np.stack([explore(a[i:i + 1], [one], 0.2, 0.3)[0] for i in range(3)]))
    # OffPolicy.act runs this rule on the collection policy's actions
    spec = EnvSpec("x", 25, 3, 4, 50)
    algo = OffPolicy(compose(["algo=ddpg_her", "mlflow.enabled=false"]), spec, None, torch.device("cpu"))
    obs, goal = np.random.default_rng(0).normal(size=(6, 25)), np.random.default_rng(1).normal(size=(6, 3))
    pol = algo.collection_policy()
    gens = [np.random.default_rng([9, i]) for i in range(6)]
    np.testing.assert_array_equal(algo.act(obs, None, goal, explore=True, rng=gens),
                                  explore(pol(obs, goal), [np.random.default_rng([9, i]) for i in range(6)], 0.2, 0.3))
    np.testing.assert_array_equal(algo.act(obs, None, goal, explore=False), pol(obs, goal))
    with pytest.raises(ValueError, match="needs rng"):
        algo.act(obs, None, goal, explore=True)


@pytest.mark.fast
def test_process_workers_return_inline_arrays_in_seed_order():
    import torch

    from caher.agent import Agent
    from caher.collect import NumpyPolicy, ProcessEpisodeBatch, run_episodes
    from caher.config import AgentConfig

    batch = EpisodeBatch("FetchPush-v4", 3)
    pol = NumpyPolicy.from_agent(Agent(AgentConfig(), batch.spec, torch.device("cpu")))
    seeds, ex = [21, 22, 23], [[0, i, 7] for i in range(3)]
    ref = run_episodes(batch, pol, seeds, ex, record=True)
    workers = ProcessEpisodeBatch("FetchPush-v4", 4, workers=2)
    procs = list(workers.procs)
    try:
        got = workers.rollout(pol, seeds, ex, record=True)
        for k in ref:
            np.testing.assert_array_equal(got[k], ref[k], err_msg=k)
        one = workers.rollout(pol, seeds[1:2], ex[1:2])  # fewer seeds than workers
        np.testing.assert_array_equal(one["observation"], ref["observation"][1:2])
    finally:
        workers.close()
    assert len(procs) == 2 and not any(p.is_alive() for p in procs)


@pytest.mark.fast
def test_making_an_env_prints_nothing_but_other_notices_and_warnings_stay(run_python):
    """gymnasium-robotics' start-up notice about the Adroit envs (unused here) is dropped where caher is imported;
    a warning raised after it still shows, and another notice of the table stays."""
    code = ("import warnings, caher.envs as e; e.make_env('FetchReach-v4').close(); "
            "warnings.warn('still shown')")
    p = run_python("-c", code, timeout=300, check=True)
    assert [x for x in p.stderr.splitlines() if x.strip() and "warnings.warn" not in x] == \
        ["<string>:1: UserWarning: still shown"], p.stderr
    import caher
    from farama_notifications import notifications

    table = notifications.setdefault("gymnasium_robotics", {})
    table.update({"0.0.1": "AdroitHandDoor-v1 rewards changed ...", "0.0.2": "another notice"})
    caher._drop_adroit_notice()
    assert "0.0.1" not in table and table.pop("0.0.2") == "another notice"
