"""GAIL's fair-baseline settings (baselines/gail.py, preset gail_fair): the discriminator steps a round are the
setting's, the value goes on training after the KL stop when asked, and a behaviour-cloning term weighted by
extra.bc_coef is in every PPO policy step. Each test fails with its behaviour removed; at their defaults the
settings leave GAIL as it was (the committed runs' digests are checked in tests/test_baseline_presets.py)."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import torch

from baselines.gail import GAIL
from caher.envs import EnvSpec, EpisodeBatch, make_env, reward_fn
from experiments.train import compose

ROOT = Path(__file__).resolve().parents[1]
SCREEN = f"hydra.searchpath=[file://{ROOT / 'experiments' / 'presets_screen'}]"
PLANNED = 10 * (1000 // 64)  # ppo_epochs x minibatches of a 1000-step rollout


@pytest.fixture(scope="module")
def push():
    """(demo file, env spec, reward function) for Push with three scripted high-quality demos."""
    import tempfile

    from caher import demos

    env = make_env("FetchPush-v4")
    spec, rew = EnvSpec.of(env), reward_fn(env)
    env.close()
    with tempfile.TemporaryDirectory() as d:
        eps, meta = demos.generate("push", "high", 3, seed=0)
        path = demos.save(Path(d) / "push-high-3.npz", eps, meta)
        eps, _ = demos.load(path, env_spec=spec)
        yield str(path), spec, rew, eps


@pytest.fixture(scope="module")
def rollout():
    """20 Push episodes of uniform random actions as GAIL buffers them (uniform actions are their own raw samples)."""
    batch = EpisodeBatch("FetchPush-v4", 2)
    r = np.random.default_rng(3)
    eps = [batch.rollout(lambda o, ag, goal: r.uniform(-1, 1, (o.shape[0], 4)), [20 + 2 * k, 21 + 2 * k])
           for k in range(10)]
    batch.close()
    return [{**{k: ep[k] for k in ("observation", "achieved_goal", "desired_goal", "action")}, "raw_action": ep["action"]}
            for ep in eps]


def gail(push, *overrides, algo="gail") -> GAIL:
    path, spec, rew, eps = push
    return GAIL(compose([SCREEN, f"algo={algo}", "task=push", f"demos.path={path}", "mlflow.enabled=false", *overrides]),
                spec, rew, torch.device("cpu"), eps)


def adam_steps(opt: torch.optim.Optimizer) -> int:
    """Steps an Adam has taken (0 before its first)."""
    st = [s["step"] for s in opt.state.values() if "step" in s]
    return int(st[0]) if st else 0


@pytest.mark.parametrize("k", [0, 2, 5])
def test_the_discriminator_takes_disc_steps_steps_a_round(push, rollout, k):
    """extra.disc_steps=k: k Adam steps of D per PPO iteration, and no more (the gail preset's 50, gail_fair's 2)."""
    g = gail(push, f"extra.disc_steps={k}", "extra.target_kl=0.01")
    for rounds in (1, 2):
        g.buffer = list(rollout)
        out = g.train(1)
        assert adam_steps(g.agent.disc_opt) == k * rounds
        assert ("disc_acc" in out) == (k > 0)


def test_the_value_keeps_training_after_the_kl_stop_only_when_asked(push, rollout):
    """With the KL stop (target_kl 0.01): by default it ends the value's steps with the policy's (SB3's PPO, the
    committed runs); with extra.value_after_kl_stop=true the policy stops at the same step and the value takes
    every planned minibatch step (openai/spinningup's PPO)."""
    out, n_pi, n_v = {}, {}, {}
    for on in (False, True):
        g = gail(push, "extra.target_kl=0.01", f"+extra.value_after_kl_stop={str(on).lower()}")
        g.buffer = list(rollout)
        out[on] = g.train(1)
        n_pi[on], n_v[on] = g.updates, adam_steps(g.agent.value_opt)
    assert 1 <= n_pi[False] < PLANNED and out[False]["ppo_frac"] < 1  # the stop did stop the policy
    assert n_v[False] == n_pi[False] and "value_frac" not in out[False]
    assert n_pi[True] == n_pi[False] and out[True]["ppo_frac"] == out[False]["ppo_frac"]
    assert n_v[True] == PLANNED and out[True]["value_frac"] == 1
    assert adam_steps(g.agent.actor_opt) == n_pi[True]


def test_without_a_kl_stop_the_setting_changes_nothing(push, rollout):
    """extra.value_after_kl_stop only acts after a stop: with target_kl 0 both forms run the same steps, bit for bit."""
    states = []
    for on in (False, True):
        g = gail(push, "extra.target_kl=0", f"+extra.value_after_kl_stop={str(on).lower()}", "extra.ppo_epochs=2")
        g.buffer = list(rollout)
        g.train(1)
        states.append(g.agent.state_dict())
    for key in ("actor", "value"):
        for name, t in states[0][key].items():
            torch.testing.assert_close(states[1][key][name], t, rtol=0, atol=0, msg=f"{key}.{name}")


def first_actor_grads(g: GAIL, rollout) -> list[torch.Tensor]:
    """The actor's gradient at the first PPO policy step of one iteration on ``rollout``."""
    seen: list[list[torch.Tensor]] = []

    def hook(opt, args, kwargs):
        if not seen:
            seen.append([p.grad.detach().clone() for p in g.agent.actor.parameters()])

    handle = g.agent.actor_opt.register_step_pre_hook(hook)
    g.buffer = list(rollout)
    g.train(1)
    handle.remove()
    return seen[0]


def test_the_bc_term_is_in_every_policy_step_weighted_by_bc_coef(push, rollout):
    """extra.bc_coef=c: each PPO policy step's actor gradient is the surrogate's plus c x the gradient of the mean's
    squared error to bc_batch demo actions (drawn from the BC stream): the difference to c = 0 is exactly c x that
    BC gradient, twice as large at 2c, and the step logs bc_loss."""
    common = ("extra.disc_steps=0", "extra.max_grad_norm=1e9", "extra.target_kl=0", "extra.ppo_epochs=1")
    g0 = gail(push, *common)
    base = first_actor_grads(g0, rollout)
    grads, logs = {}, {}
    for c in (0.5, 1.0):
        g = gail(push, *common, f"+extra.bc_coef={c}")
        # the gradient of the first BC batch on the actor before the step: the same draw, then the stream put back
        state, saved = copy.deepcopy(g.bc_rng.bit_generator.state), g.agent.actor
        g.agent.actor = copy.deepcopy(saved)
        g.bc_term().backward()
        want = [p.grad.detach().clone() for p in g.agent.actor.parameters()]
        g.agent.actor, g.bc_rng.bit_generator.state = saved, state
        grads[c] = first_actor_grads(g, rollout)
        for got, b, w in zip(grads[c], base, want):
            torch.testing.assert_close(got - b, c * w, rtol=1e-3, atol=1e-6)
        g.buffer = list(rollout)
        logs[c] = g.train(1)
    assert max(float((w - b).abs().max()) for w, b in zip(grads[1.0], base)) > 1e-4  # the term is not negligible
    for a, b, z in zip(grads[0.5], grads[1.0], base):
        torch.testing.assert_close(b - z, 2 * (a - z), rtol=1e-3, atol=1e-6)
    assert all(logs[c]["bc_loss"] > 0 for c in logs)


def test_the_bc_term_holds_the_policy_at_the_demos_against_a_reward_that_pulls_away(push, rollout):
    """Behaviour: PPO on a reward that pulls every action toward 0.5 moves a cloned mean away from the demo actions;
    the same iterations with the BC term (bc_coef 1) leave it much nearer to them."""
    mse = {}
    for c in (0.0, 1.0):
        g = gail(push, "+extra.bc_steps=300", "extra.disc_steps=0", "extra.target_kl=0", f"+extra.bc_coef={c}")
        g.reward = lambda x, a: -((a - 0.5) ** 2).sum(-1)
        for _ in range(3):
            g.buffer = list(rollout)
            g.train(1)
        with torch.no_grad():  # the demos as the policy sees them now (the rollouts moved the normalisers)
            x = g.agent.inputs(g.demo_obs, g.demo_goal)
            mse[c] = float(torch.nn.functional.mse_loss(g.agent.actor(x), torch.as_tensor(g.demo_act)))
    assert mse[1.0] < 0.25 * mse[0.0], mse  # measured: 0.017 against 0.147


def test_a_negative_bc_coef_is_refused_in_one_line(push):
    with pytest.raises(ValueError, match="bc_coef"):
        gail(push, "+extra.bc_coef=-1")


def test_the_bc_stream_is_checkpointed(push, rollout):
    """A resumed run draws the BC term's demo batches where it stopped."""
    g = gail(push, "+extra.bc_coef=1.0")
    g.buffer = list(rollout)
    g.train(1)
    d = g.state_dict()
    h = gail(push, "+extra.bc_coef=1.0")
    h.load_state_dict(d)
    assert h.bc_rng.integers(0, 1 << 30) == g.bc_rng.integers(0, 1 << 30)
    assert "bc_rng" not in gail(push).state_dict()  # runs without the term keep their checkpoint's keys


def test_gail_fair_combines_the_three_settings_on_the_gail_preset():
    from baselines.common import parse_extra
    from baselines.gail import DEFAULTS

    fair, base = (parse_extra(compose([SCREEN, f"algo={a}"]).extra, DEFAULTS, "gail") for a in ("gail_fair", "gail"))
    changed = {k: v for k, v in fair.items() if base[k] != v}
    assert changed == {"disc_steps": 2, "value_after_kl_stop": True, "bc_steps": 10000, "bc_coef": 1.0}, changed
