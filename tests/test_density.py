import numpy as np
import pytest
import torch

from caher import checkpoint
from caher.algos import OffPolicy
from caher.buffers import EpisodeStore
from caher.density import (CuriosityPrioritiser, complementary_ranks, joint_rank_probabilities, per_part_rank_probabilities,
                           rank_probabilities,
                           trajectory_features)
from caher.envs import EnvSpec

pytestmark = pytest.mark.fast  # make test-fast


def test_rank_probabilities_sum_to_one_follow_rank_and_keep_common_positive():
    logp = np.array([-1.0, -5.0, -3.0, -3.0, 2.0])
    p = rank_probabilities(logp)
    assert np.isclose(p.sum(), 1.0)
    # rarest (lowest density) first; ties share a rank; the most common keeps p > 0
    assert p[1] > p[2] == p[3] > p[0] > p[4] > 0
    # dense ranks 1..4 of the complementary density, proportional
    np.testing.assert_allclose(p, np.array([2, 4, 3, 3, 1]) / 13)


def test_the_samplers_probabilities_are_eq_9_10_on_hand_densities():
    """What ``CuriosityPrioritiser.probs`` hands the sampler, against eq. 9-10 by hand: rho_i = p_i / sum_n p_n
    over R u D (eq. 9), dense ranks of 1 - rho from 1 (most common) up (eq. 10), P(i) = rank_i / sum of its part's."""
    p = {"agent": np.array([0.5, 0.1, 0.1, 0.2]), "demo": np.array([0.04, 0.04, 0.02])}
    # rho = p / 1.0; 1 - rho = agent [0.5, 0.9, 0.9, 0.8], demo [0.96, 0.96, 0.98]
    # -> dense ranks agent [1, 3, 3, 2], demo [4, 4, 5] (competition ranks would give the demos [5, 5, 7])
    pr = CuriosityPrioritiser()
    pr.logp, pr.size = {k: np.log(v) for k, v in p.items()}, {"agent": 4, "demo": 3}
    np.testing.assert_allclose(pr.probs("agent"), np.array([1, 3, 3, 2]) / 9, rtol=1e-15)
    np.testing.assert_allclose(pr.probs("demo"), np.array([4, 4, 5]) / 13, rtol=1e-15)
    # Densities of (T+1) x 3 features live far below float range: rho of these rounds to [0, 1, 0], so ranking
    # 1 - rho would tie the first and the third; the ranking on -log p keeps their order.
    pr.logp, pr.size = {"agent": np.array([-2000.0, -1000.0, -1500.0])}, {"agent": 3}
    pr._probs.clear()
    np.testing.assert_allclose(pr.probs("agent"), np.array([3, 1, 2]) / 6, rtol=1e-15)


def synthetic_store(n=60, outlier=7, seed=0):
    r = np.random.default_rng(seed)
    spec = EnvSpec("x", 2, 3, 4, 10)
    s = EpisodeStore(spec, n * 10)
    t = np.linspace(0, 1, 11)[None, :, None]
    ag = 0.1 * t * np.array([1.0, 0.5, 0.0]) + 0.005 * r.standard_normal((n, 11, 3))
    if outlier is not None:
        ag[outlier] = t[0] * np.array([-0.3, 0.4, 0.2]) + 0.3  # moves somewhere nobody else goes
    s.add({"observation": np.zeros((n, 11, 2), np.float32), "achieved_goal": ag.astype(np.float32),
           "desired_goal": np.zeros((n, 11, 3), np.float32), "action": np.zeros((n, 10, 4), np.float32)})
    return s


def test_outlier_trajectory_gets_highest_sampling_probability():
    store = synthetic_store()
    pr = CuriosityPrioritiser("bayesian", 3, max_fit=500, seed=0)  # default covariance: diag
    pr.insert("agent", np.arange(store.size), store)
    np.testing.assert_allclose(pr.probs("agent"), 1 / store.size)  # no model yet: uniform
    info = pr.refit({"agent": store})
    p = pr.probs("agent")
    assert np.isclose(p.sum(), 1.0) and p.min() > 0
    assert np.argmax(p) == 7
    # the refit scored every stored trajectory with the model it fitted, and reported its time
    assert pr.fits == 1 and set(info) == {"time/density_fit_s", "time/density_total_s"}
    np.testing.assert_array_equal(pr.logp["agent"], pr.model.score_samples(trajectory_features(store.ag)))
    assert 0 < info["time/density_fit_s"] <= info["time/density_total_s"]
    # a new trajectory is scored on insertion with the current model
    store2 = synthetic_store(n=60, outlier=3, seed=1)
    store.add({"observation": np.zeros((1, 11, 2), np.float32), "achieved_goal": store2.ag[3:4],
               "desired_goal": np.zeros((1, 11, 3), np.float32), "action": np.zeros((1, 10, 4), np.float32)})
    # the ring is full (capacity 60): slot 0 was overwritten with the new outlier
    pr.insert("agent", np.array([0]), store)
    p = pr.probs("agent")
    assert set(np.argsort(p)[-2:]) == {0, 7}


def test_features_flatten_whole_trajectory():
    ag = np.arange(2 * 51 * 3, dtype=np.float32).reshape(2, 51, 3)
    f = trajectory_features(ag)
    assert f.shape == (2, 153) and f[1, 0] == ag[1, 0, 0] and f[0, -1] == ag[0, -1, -1]


def test_full_covariance_would_rank_an_isolated_outlier_as_most_common():
    """Why the default covariance is diag: a full-covariance mixture gives the lone outlier a
    collapsed component and the highest density of all."""
    store = synthetic_store()
    pr = CuriosityPrioritiser("bayesian", 3, max_fit=500, seed=0, covariance="full")
    pr.insert("agent", np.arange(store.size), store)
    pr.refit({"agent": store})
    assert np.argmin(pr.probs("agent")) == 7


def test_fit_on_agent_only_fits_the_agent_store_and_still_ranks_demos():
    """Algorithm 1, line 27: the model is trained on R; demos are scored by it and sampled by rank."""
    agent = synthetic_store(outlier=7, seed=0)
    demo = synthetic_store(outlier=11, seed=2)
    demo.ag[:] += 1.0  # a cluster far from every agent trajectory
    pr = CuriosityPrioritiser("bayesian", 3, max_fit=500, seed=0, fit_on=("agent",))
    pr.insert("demo", np.arange(demo.size), demo)
    pr.insert("agent", np.arange(agent.size), agent)
    assert pr.model is None  # no fit before the agent store is refitted
    pr.refit({"agent": agent, "demo": demo})
    means = pr.model.means_.reshape(3, 11, 3)
    assert means.max() < 0.9  # fitted on the agent cluster alone, not pulled towards the demos
    assert np.argmax(pr.probs("agent")) == 7
    pd = pr.probs("demo")
    assert pd.shape == (demo.size,) and np.isclose(pd.sum(), 1.0) and pd.min() > 0
    # fitted on both stores, the mixture spends a component on the demo cluster
    both = CuriosityPrioritiser("bayesian", 3, max_fit=500, seed=0)
    both.refit({"agent": agent, "demo": demo})
    assert both.model.means_.max() > 0.9


def test_one_ranking_over_agent_and_demo_trajectories():
    """Eq. 9 normalises over the whole buffer R u D: ranks are computed jointly (from 1, so the most
    common trajectory keeps p > 0), then renormalised within each part, whose share of a batch is
    the demo:agent ratio's."""
    logp = {"agent": np.array([-1.0, -5.0, 2.0]), "demo": np.array([-5.0, -9.0, 2.0, 7.0])}
    p = joint_rank_probabilities(logp)
    # joint dense ranks of 1 - rho over all 7: 7 -> 1, 2 -> 2, -1 -> 3, -5 -> 4, -9 -> 5
    np.testing.assert_allclose(p["agent"], np.array([3, 4, 2]) / 9)
    np.testing.assert_allclose(p["demo"], np.array([4, 5, 2, 1]) / 12)
    # per-part ranking would give the agent part ranks [2, 3, 1]: not the same distribution
    assert not np.allclose(p["agent"], rank_probabilities(logp["agent"]))
    # an agent and a demo trajectory of equal density share a rank (here -5 and 2)
    ranks = {k: v * {"agent": 9, "demo": 12}[k] for k, v in p.items()}
    assert ranks["agent"][1] == ranks["demo"][0] == 4 and ranks["agent"][2] == ranks["demo"][2] == 2
    assert min(v.min() for v in p.values()) > 0


@pytest.mark.kernels
def test_prioritiser_ranks_demo_and_agent_stores_jointly():
    agent = synthetic_store(outlier=7, seed=0)
    demo = synthetic_store(outlier=11, seed=2)
    pr = CuriosityPrioritiser("bayesian", 3, max_fit=500, seed=0, fit_on=("agent",))
    pr.insert("demo", np.arange(demo.size), demo)
    pr.insert("agent", np.arange(agent.size), agent)
    pr.refit({"agent": agent, "demo": demo})
    # the demo store holds a copy of agent trajectory 5: the same density, up to rounding, and the same or the
    # next joint rank. Scored alone (one row) and within a batch, the GMM's log density runs other BLAS kernels:
    # on an AVX2-only CPU the two differ by 2e-15 relative (measured), on an AVX-512 one they agree; 1e-12 is
    # far above that and far below any real difference of densities.
    demo.ag[3] = agent.ag[5]
    pr.insert("demo", np.array([3]), demo)
    np.testing.assert_allclose(pr.logp["demo"][3], pr.logp["agent"][5], rtol=1e-12)
    pa, pd = pr.probs("agent"), pr.probs("demo")
    assert np.isclose(pa.sum(), 1.0) and np.isclose(pd.sum(), 1.0) and min(pa.min(), pd.min()) > 0
    joint = complementary_ranks(np.concatenate([pr.logp["agent"][: agent.size], pr.logp["demo"][: demo.size]]))
    ra, rd = joint[: agent.size], joint[agent.size:]
    np.testing.assert_allclose(pa, ra / ra.sum())
    np.testing.assert_allclose(pd, rd / rd.sum())
    assert abs(ra[5] - rd[3]) <= 1  # equal densities share a dense rank; a last-bit difference splits them by one
    # a new agent trajectory moves the demo part's probabilities too (one ranking)
    before = pd.copy()
    agent.add({"observation": np.zeros((1, 11, 2), np.float32), "achieved_goal": demo.ag[11:12] + 0.5,
               "desired_goal": np.zeros((1, 11, 3), np.float32), "action": np.zeros((1, 10, 4), np.float32)})
    pr.insert("agent", np.array([0]), agent)
    assert not np.allclose(pr.probs("demo"), before)


# ---------------------------------------------------------------------------------------------
# Curiosity wired through the algorithm (OffPolicy: observe -> insert, end_epoch -> refit, replay.sample)

SPEC = EnvSpec("x", 2, 3, 4, 10)


def reward(ag, g):
    return -(np.linalg.norm(ag - g, axis=-1) > 0.05).astype(np.float32)


def episodes(n, seed, outlier=None):
    """``n`` episodes whose achieved goals follow one path (plus noise); episode ``outlier`` goes elsewhere."""
    r = np.random.default_rng(seed + 100)
    return {"observation": r.normal(size=(n, 11, 2)).astype(np.float32),
            "achieved_goal": synthetic_store(n, outlier=outlier, seed=seed).ag,
            "desired_goal": np.repeat(r.normal(size=(n, 1, 3)), 11, 1).astype(np.float32),
            "action": r.uniform(-1, 1, (n, 10, 4)).astype(np.float32)}


def curious(*extra, demos=None):
    from experiments.train import compose

    cfg = compose(["algo=td3_caher", "demos.count=0", "mlflow.enabled=false", "agent.hidden=32", "agent.batch_size=32",
                   *extra])
    return OffPolicy(cfg, SPEC, reward, torch.device("cpu"), demos=demos)


def test_a_planted_rare_trajectory_is_replayed_at_the_rate_its_rank_implies():
    """End to end: the density fitted at the epoch's end (Algorithm 1, line 27) ranks the planted trajectory
    rarest, and Replay.sample draws its transitions with probability K / sum of ranks (eq. 10), not 1/K."""
    a = curious()
    a.observe(episodes(60, seed=0, outlier=7))
    assert a.end_epoch()  # refitted
    logp = a.prioritiser.logp["agent"][:60]
    assert np.argmin(logp) == 7
    # dense ranks of -log p by hand: 1 for the most common ... K for the rarest
    ranks = np.unique(-logp, return_inverse=True)[1] + 1
    p7 = ranks[7] / ranks.sum()
    assert ranks[7] == ranks.max() == 60 and p7 == pytest.approx(60 / 1830)
    n = 256 * 40
    b = a.replay.sample(256, np.random.default_rng(1), n_batches=40)
    hits = int((b["ep"] == 7).sum())
    sd = np.sqrt(n * p7 * (1 - p7))  # binomial std, 18 draws; uniform replay would give n/60 = 171, 9 sd away
    assert abs(hits - n * p7) < 4 * sd, (hits, n * p7, sd)


@pytest.mark.parametrize("fit", [[], ["caher.max_fit_trajectories=12", "caher.fit_demos=true"]], ids=["whole", "subsampled"])
def test_curiosity_state_survives_a_checkpoint_and_the_run_goes_on_identically(tmp_path, fit):
    """The prioritiser after a checkpoint round trip at an epoch's end (where the trainer saves, after the
    refit): same log densities and probabilities in both stores, a model that scores every trajectory as the
    original does, and the same next scores (Algorithm 1, line 13), batches and refit. Subsampled: the fit
    draws 12 of 38 trajectories, so the rebuilt model is the same only if the restore redraws that subsample."""
    demos = episodes(8, seed=5)
    a = curious(*fit, demos=demos)
    a.observe(episodes(30, seed=1, outlier=3))
    a.train(2)
    a.end_epoch()
    a.observe(episodes(2, seed=4))
    a.end_epoch()  # a second fit, so the generator has moved past the first subsample
    checkpoint.save(tmp_path / "ck.pt", {"algo": a.state_dict()})
    b = curious(*fit, demos=demos)
    b.load_state_dict(checkpoint.load(tmp_path / "ck.pt")["algo"])
    for part, store in (("agent", a.store), ("demo", a.demo_store)):
        np.testing.assert_array_equal(b.prioritiser.logp[part], a.prioritiser.logp[part])
        np.testing.assert_array_equal(b.prioritiser.probs(part), a.prioritiser.probs(part))
        feats = trajectory_features(store.ag[: store.size])
        np.testing.assert_array_equal(b.prioritiser.model.score_samples(feats), a.prioritiser.model.score_samples(feats))
    new = episodes(2, seed=3)
    a.observe(new)
    b.observe(new)
    np.testing.assert_array_equal(b.prioritiser.logp["agent"], a.prioritiser.logp["agent"])
    assert a.train(3) == b.train(3)
    a.end_epoch()
    b.end_epoch()
    np.testing.assert_array_equal(b.prioritiser.logp["agent"], a.prioritiser.logp["agent"])


def test_per_part_ranking_ranks_each_part_alone_and_changes_nothing_else():
    """caher.ranking=per_part: each part's probabilities are its own dense ranks (the joint ranking would
    give the agent part [3, 4, 2] / 9 on these densities); the densities, the refit and the demo:agent
    split of a batch are the same under both rankings."""
    logp = {"agent": np.array([-1.0, -5.0, 2.0]), "demo": np.array([-5.0, -9.0, 2.0, 7.0])}
    p = per_part_rank_probabilities(logp)
    np.testing.assert_allclose(p["agent"], np.array([2, 3, 1]) / 6)
    np.testing.assert_allclose(p["demo"], np.array([3, 4, 2, 1]) / 10)
    assert not np.allclose(p["agent"], joint_rank_probabilities(logp)["agent"])
    demos = episodes(30, seed=3, outlier=4)
    algos = {r: curious(f"caher.ranking={r}", "demos.ratio='1:1'", demos=demos) for r in ("joint", "per_part")}
    for a in algos.values():
        a.observe(episodes(60, seed=0, outlier=7))
        assert a.end_epoch()
    j, pp = algos["joint"].prioritiser, algos["per_part"].prioritiser
    for part in ("agent", "demo"):
        np.testing.assert_array_equal(j.logp[part], pp.logp[part])  # the same fit, the same densities
        np.testing.assert_allclose(pp.probs(part), rank_probabilities(pp.logp[part][: pp.size[part]]))
    assert not np.allclose(j.probs("demo"), pp.probs("demo"))
    batches = {r: a.replay.sample(64, np.random.default_rng(1)) for r, a in algos.items()}
    assert batches["joint"]["is_demo"].sum() == batches["per_part"]["is_demo"].sum() == 32  # ratio 1:1 in both


def test_an_unknown_ranking_fails_in_one_line():
    with pytest.raises(ValueError, match="caher.ranking='both' is unknown: use joint or per_part"):
        CuriosityPrioritiser(ranking="both")
