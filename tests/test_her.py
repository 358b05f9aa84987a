import numpy as np
import pytest

from caher.buffers import EpisodeStore, Replay, sample_transitions, split_batch
from caher.envs import EnvSpec, EpisodeBatch, reward_fn
from caher.her import future_indices, hindsight_rewards

pytestmark = pytest.mark.fast  # make test-fast


def random_episodes(batch, n, seed=0):
    r = np.random.default_rng(seed)
    return batch.rollout(lambda o, ag, g: r.uniform(-1, 1, (len(o), 4)), list(range(seed, seed + n)))


def test_future_indices_are_later_in_same_episode_and_fraction(rng):
    T = 50
    t = rng.integers(0, T, 200_000)
    mask, ft = future_indices(rng, t, T, 0.8)
    assert np.all(ft >= t + 1) and np.all(ft <= T)
    assert abs(mask.mean() - 0.8) < 0.005
    # every future step is reachable: from t = T-1 the only choice is T
    assert set(np.unique(ft[t == T - 1])) == {T}
    assert len(np.unique(ft[t == 0])) == T


def test_sampled_transitions_relabel_from_same_episode_and_rewards_match(push_env, rng):
    b = EpisodeBatch("FetchPush-v4", 4)
    spec = b.spec
    store = EpisodeStore(spec, 1000)
    ep = random_episodes(b, 4)
    store.add(ep)
    f = reward_fn(push_env)
    s = sample_transitions(store, 5000, rng, f, her=True, relabel_prob=0.8)
    assert abs(s["relabelled"].mean() - 0.8) < 0.03
    e, t, m = s["ep"], s["t"], s["relabelled"]
    # relabelled goals are achieved goals of the same episode strictly after step t
    for i in np.flatnonzero(m)[:500]:
        later = store.ag[e[i], t[i] + 1:]
        assert np.any(np.all(later == s["goal"][i], axis=1))
    assert np.all(s["goal"][~m] == store.g[e[~m], t[~m]])
    np.testing.assert_array_equal(s["obs"], store.obs[e, t])
    np.testing.assert_array_equal(s["next_obs"], store.obs[e, t + 1])
    expected = push_env.unwrapped.compute_reward(store.ag[e, t + 1], s["goal"], None)
    np.testing.assert_array_equal(s["reward"], expected.astype(np.float32))
    # by hand: 0 within 5 cm of the goal, else -1 (Fetch's sparse reward on the achieved goal after the step)
    near = np.linalg.norm(store.ag[e, t + 1] - s["goal"], axis=-1) <= 0.05
    np.testing.assert_array_equal(s["reward"], np.where(near, 0.0, -1.0).astype(np.float32))
    # relabelled to the very next achieved goal: always a success, reward exactly 0
    to_next = m & np.all(s["goal"] == store.ag[e, t + 1], axis=1)
    assert to_next.sum() >= 100 and np.all(s["reward"][to_next] == 0.0)
    b.close()


def test_no_her_samples_only_original_goals(rng):
    b = EpisodeBatch("FetchPush-v4", 2)
    store = EpisodeStore(b.spec, 1000)
    store.add(random_episodes(b, 2))
    s = sample_transitions(store, 2000, rng, reward_fn(b.envs[0]), her=False)
    assert not s["relabelled"].any()
    np.testing.assert_array_equal(s["goal"], store.g[s["ep"], s["t"]])
    b.close()


def test_lambda_h_scales_relabelled_rewards_only():
    def f(ag, g):
        return -(np.linalg.norm(ag - g, axis=-1) > 0.05).astype(np.float32)

    ag = np.zeros((6, 3), np.float32)
    g = np.array([[1, 0, 0]] * 3 + [[0, 0, 0]] * 3, np.float32)
    mask = np.array([True, False, True, False, True, False])
    r = hindsight_rewards(f, ag, g, mask, lambda_h=0.5)
    np.testing.assert_array_equal(r, [-0.5, -1.0, -0.5, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(hindsight_rewards(f, ag, g, mask, 1.0), f(ag, g))


def test_lambda_h_through_the_sampler_on_a_hand_made_store(rng):
    """Eq. 12 through Replay.sample (agent and demo parts, HER on both): a hindsight transition gets
    lambda_h * r(s_{t+1}, g^h), a real one r(s_{t+1}, g). One episode, T = 5, desired goal G; achieved goals
    s_0..s_5 = A B G G A B, so the real rewards of steps 0..4 are -1 0 0 -1 -1, and a hindsight goal
    g^h = s_k (k in t+1..T) is reached iff s_k is the goal achieved after the step, s_{t+1} = B G G A B."""
    spec = EnvSpec("x", 2, 3, 4, 5)
    A, B, G = [1.0, 0, 0], [0, 1.0, 0], [0, 0, 0.0]
    ep = {"observation": np.zeros((1, 6, 2), np.float32), "achieved_goal": np.array([[A, B, G, G, A, B]], np.float32),
          "desired_goal": np.zeros((1, 6, 3), np.float32), "action": np.zeros((1, 5, 4), np.float32)}
    stores = []
    for _ in range(2):
        st = EpisodeStore(spec, 5)
        st.add(ep)
        stores.append(st)

    def dist_reward(ag, g):
        return -(np.linalg.norm(ag - g, axis=-1) > 0.05).astype(np.float32)

    rep = Replay(stores[0], dist_reward, her=True, relabel_prob=0.5, lambda_h=0.5, demo_store=stores[1], ratio="1:1")
    b = rep.sample(256, rng, n_batches=20)
    t, h = b["t"], b["relabelled"]
    real = np.array([-1.0, 0.0, 0.0, -1.0, -1.0])[t]
    after = np.array([B, G, G, A, B])[t]
    hindsight = np.where(np.all(b["goal"] == after, axis=1), 0.0, -0.5)
    np.testing.assert_array_equal(b["reward"], np.where(h, hindsight, real).astype(np.float32))
    np.testing.assert_array_equal(b["goal"][~h], np.zeros((int((~h).sum()), 3)))
    assert np.all(b["reward"][h & (t == 4)] == 0.0)  # from t = T-1 the only future goal is s_T = s_{t+1}
    for part in (b["is_demo"], ~b["is_demo"]):  # every case in both parts: hindsight 0 and -0.5, real 0 and -1
        assert {(bool(x), float(r)) for x, r in zip(h[part], b["reward"][part])} == {
            (True, 0.0), (True, -0.5), (False, 0.0), (False, -1.0)}


def test_ring_buffer_capacity_in_transitions():
    spec = EnvSpec("x", 2, 3, 4, 10)
    store = EpisodeStore(spec, 35)  # 3 episodes of 10 steps
    assert store.max_episodes == 3
    for i in range(5):
        ep = {"observation": np.full((1, 11, 2), i, np.float32), "achieved_goal": np.zeros((1, 11, 3), np.float32),
              "desired_goal": np.zeros((1, 11, 3), np.float32), "action": np.zeros((1, 10, 4), np.float32)}
        store.add(ep)
    assert store.size == 3 and store.added == 5
    assert sorted(store.obs[:, 0, 0].tolist()) == [2, 3, 4]  # the oldest two were overwritten


def test_batch_mixing_counts_are_exact(rng):
    spec = EnvSpec("x", 2, 3, 4, 10)

    def store_of(v, n):
        s = EpisodeStore(spec, 1000)
        s.add({"observation": np.full((n, 11, 2), v, np.float32), "achieved_goal": np.zeros((n, 11, 3), np.float32),
               "desired_goal": np.zeros((n, 11, 3), np.float32), "action": np.zeros((n, 10, 4), np.float32)})
        return s

    f = lambda ag, g: np.zeros(len(ag), np.float32)  # noqa: E731
    for ratio, n_demo in (("7:1", 224), ("3:1", 192), ("1:1", 128), ("1:3", 64), ("1:7", 32)):
        assert split_batch(256, ratio) == (n_demo, 256 - n_demo)
        rep = Replay(store_of(0.0, 5), f, demo_store=store_of(1.0, 3), ratio=ratio)
        b = rep.sample(256, rng)
        assert (b["obs"][:, 0] == 1.0).sum() == n_demo == b["is_demo"].sum()
        no_demo_her = Replay(store_of(0.0, 5), f, demo_store=store_of(1.0, 3), ratio=ratio, relabel_demos=False)
        nb = no_demo_her.sample(256, rng)
        n_agent = 256 - n_demo
        assert not nb["relabelled"][nb["is_demo"]].any()
        assert abs(nb["relabelled"][~nb["is_demo"]].mean() - 0.8) < 4 * np.sqrt(0.8 * 0.2 / n_agent)  # 4 binomial sd
        many = rep.sample(256, rng, n_batches=4)  # one draw for a cycle of updates
        for i in range(4):
            sl = slice(i * 256, (i + 1) * 256)
            assert (many["obs"][sl, 0] == 1.0).sum() == n_demo == many["is_demo"][sl].sum()
            np.testing.assert_array_equal(many["obs"][sl, 0] == 1.0, many["is_demo"][sl])


def test_curiosity_replay_keeps_the_exact_split_and_draws_each_part_by_joint_rank(rng):
    """One ranking over R u D (eq. 9-10), each part renormalised; the demo:agent ratio fixes the parts' shares."""
    from caher.density import CuriosityPrioritiser

    spec = EnvSpec("x", 2, 3, 4, 10)

    def store_of(v, n):
        s = EpisodeStore(spec, n * 10)
        obs = np.full((n, 11, 2), v, np.float32) + np.arange(n, dtype=np.float32)[:, None, None]
        s.add({"observation": obs, "achieved_goal": np.zeros((n, 11, 3), np.float32),
               "desired_goal": np.zeros((n, 11, 3), np.float32), "action": np.zeros((n, 10, 4), np.float32)})
        return s

    agent, demo = store_of(0.0, 2), store_of(10.0, 3)
    pr = CuriosityPrioritiser()
    pr.insert("agent", np.arange(2), agent)
    pr.insert("demo", np.arange(3), demo)
    pr.logp = {"agent": np.array([0.0, -2.0]), "demo": np.array([-2.0, 5.0, -4.0])}  # joint ranks [2, 3] and [3, 1, 4]
    pr._probs.clear()
    rep = Replay(agent, lambda ag, g: np.zeros(len(ag), np.float32), her=False, demo_store=demo, ratio="1:3",
                 prioritiser=pr)
    b = rep.sample(256, rng, n_batches=200)
    assert b["is_demo"].sum() == 64 * 200 and np.all(b["obs"][b["is_demo"], 0] >= 10)
    np.testing.assert_allclose(np.bincount(b["ep"][~b["is_demo"]], minlength=2) / (192 * 200), [2 / 5, 3 / 5], atol=0.01)
    np.testing.assert_allclose(np.bincount(b["ep"][b["is_demo"]], minlength=3) / (64 * 200), [3 / 8, 1 / 8, 4 / 8], atol=0.01)
