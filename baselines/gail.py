"""GAIL: generative adversarial imitation learning (Ho & Ermon 2016, arXiv:1606.03476), with a
compact PPO (Schulman et al. 2017, arXiv:1707.06347) as its policy optimiser.

* **Discriminator** ``D(x, a) = sigmoid(f(x, a))``, ``x = normalised observation || goal``, is the
  probability that a transition comes from the demonstrations. It is an MLP
  (``caher.networks.MLP``, ``agent.hidden`` x ``agent.layers``) trained with the logistic loss,
  demos labelled 1 and the agent's current rollout labelled 0 (Ho & Ermon eq. 17 with the labels
  swapped), plus an optional gradient penalty ``gp * (||grad_x,a f||_2 - 1)^2`` on random
  interpolates between demo and agent transitions (Gulrajani et al. 2017; ``extra.grad_penalty``,
  0 disables it).
* **Reward** of an agent transition: ``r = -log(1 - D(x, a)) = softplus(f(x, a))`` (non-negative,
  large where the transition looks expert-like). The env's sparse reward is not used: GAIL learns
  from the demos alone. Fetch episodes are all 50 steps long (time limit only), so a positive
  per-step reward brings no survival bias.
* **Policy**: Gaussian ``N(mu(x), diag(sigma^2))`` whose mean ``mu`` *is* the core's tanh
  ``caher.networks.Actor`` and whose ``log sigma`` is a learnt state-independent vector. The env
  gets the sample clipped to [-1, 1]; the log-probability is that of the unclipped sample (kept
  from ``act`` until ``observe``, which raises if they do not match the episode's actions).
  Deterministic evaluation uses ``mu``, and ``policy_state()``
  exports ``mu`` with the normalisers in the ``caher/policy.py`` format, as every algorithm does.
* **Value** ``V(x)``: ``caher.networks.MLP``. Advantages by GAE(gamma, lambda); the last state of
  each (time-limit) episode is bootstrapped with ``V(s_T)``.
* **PPO**: clipped surrogate, ``ppo_epochs`` passes of minibatches of ``minibatch`` transitions
  per rollout, advantages normalised per minibatch, gradient norm clipped; value by MSE with its
  own Adam (``agent.lr_critic``), policy with ``agent.lr_actor``. With ``target_kl`` > 0 the passes
  stop, before the minibatch step that would follow, once that minibatch's approximate KL to the
  rollout's policy exceeds ``1.5 * target_kl`` (the early stop of SB3's PPO ``target_kl`` and of
  Spinning Up's PPO), a trust region in the spirit of the TRPO step GAIL was published with. The stop ends
  the value's steps too, unless ``value_after_kl_stop`` (then the value goes on alone over the planned passes,
  as Spinning Up's PPO trains its value for ``train_v_iters`` whatever the policy's early stop). With
  ``bc_coef`` > 0 each policy step adds ``bc_coef`` times a behaviour-cloning loss on demo transitions.
* **Inputs** are normalised by the core's ``Normalizer`` (observation and desired goal; see
  ``PPOAgent.update_normalizers`` for why no achieved goals), fitted on the
  demos at start and on each rollout *after* its PPO update, so the policy that collected a
  rollout is exactly the one whose log-probabilities PPO starts from.

Schedule within the shared trainer: ``observe(ep)`` appends each cycle's episodes to an
on-policy buffer; ``train(n)`` does nothing until ``rollout_episodes`` episodes (capped at
``train.episodes_per_epoch``, so every epoch updates at least once) are gathered, then runs
``disc_steps`` discriminator steps, computes the rewards with the updated D, runs PPO, refits the
normalisers and empties the buffer. ``n`` (``train.updates_per_cycle``) is not used except that
``n <= 0`` skips training; ``updates`` counts PPO minibatch steps. ``train()`` reports
``critic_loss`` (value loss), ``actor_loss`` (clipped-surrogate policy loss), ``q_mean`` (mean
value), ``disc_loss`` (logistic loss), ``disc_gp`` (gradient penalty, unweighted), ``disc_acc``
(on the demo + agent batches, before each D step), ``disc_expert`` and ``disc_agent`` (mean D on
each), ``gail_reward`` (mean reward of the rollout), ``entropy``, ``approx_kl`` (before each
minibatch step that ran), ``clip_frac``, ``ppo_frac`` (share of the planned minibatch steps that ran: 1
without a KL stop), ``value_frac`` (with ``value_after_kl_stop``: the same share for the value's steps),
``bc_loss`` (with ``bc_coef`` > 0: the BC term, mean over the policy steps), ``policy_std`` and, in the run's first iteration only, ``bc_mse_start`` and
``bc_mse_end`` (the BC start's MSE to the demo actions before and after it, with ``bc_steps`` > 0)
(all logged as ``train/<key>``).

Why a PPO of our own and not SB3's: the ``imitation`` library cannot be installed beside
gymnasium 1.x and its GAIL rejects dict observations; SB3's PPO installs, but it owns the env loop
(``VecEnv`` + its rollout buffer), so it could not run inside ``caher.trainer``'s epochs of
collection cycles, shared seeds, evaluator and MLflow metrics, and its policy would not export the
``caher/policy.py`` format. The PPO here is ~100 lines on the shared networks and plugs into the
same ``act/observe/train`` interface.

``replay.*``, ``demos.ratio``, ``agent.expl_noise``/``random_eps``/``tau``/``batch_size`` are
not used by GAIL (its D batches are ``disc_batch`` demo + ``disc_batch`` agent transitions).

Defaults (``DEFAULTS``; ``experiments/conf/algo/gail.yaml`` repeats them):

================  =======  ==================================================================
key               default  source
================  =======  ==================================================================
rollout_episodes  20       1000 steps per PPO iteration (5 per 100-episode epoch); PPO uses
                           2048 (PPO Table 3), halved for more iterations per epoch
ppo_epochs        10       PPO Table 3 (MuJoCo): 10 epochs
minibatch         64       PPO Table 3: minibatch 64
clip              0.2      PPO Table 3 / sec. 6.1: epsilon = 0.2
gae_lambda        0.95     PPO Table 3: lambda = 0.95
entropy_coef      0.0      PPO sec. 6.1 (MuJoCo: no entropy bonus)
max_grad_norm     0.5      OpenAI baselines ppo2 default
init_std          0.5      our choice: actions live in [-1, 1]; std 1 would mostly clip
disc_steps        50       our choice (Ho & Ermon's Alg. 1 takes one gradient step per
                           iteration): 50 steps of 256 see the 1000-step rollout ~13 times.
                           Measured on Reach: with 5 steps D stays ~0.5 on demos and rollouts
                           alike for the first iterations (reward std over a rollout ~0.025,
                           mean 0.66), so PPO's normalised advantages are mostly value noise;
                           with 50, D(demo) 0.47 -> 0.72, D(agent) 0.41 -> 0.26 over 6
                           iterations (accuracy 0.95, reward std ~0.18), never saturated
disc_batch        256      our choice: = agent.batch_size of the off-policy presets
disc_lr           3e-4     Adam, as PPO's learning rate (Ho & Ermon use Adam, rate unstated)
grad_penalty      10.0     Gulrajani et al. 2017 (lambda = 10), common in GAIL codebases
target_kl         0.0      0 = no KL stop, the behaviour of runs saved before the key existed;
                           the preset sets 0.01: OpenAI baselines' GAIL (TRPO) max_kl 0.01.
                           Without it PPO's per-rollout KL grew from 0.07 to 2.2 on Push while
                           the policy std collapsed (docs/presets.md#gail)
bc_steps          0        (not in the preset: ``+extra.bc_steps=10000`` turns it on) Adam steps
                           of behaviour cloning of the policy mean on the demos before
                           the first rollout (0 = none). OpenAI baselines' GAIL offers it as
                           ``--pretrained`` with ``BC_max_iter`` 1e4; its own Adam at
                           ``agent.lr_actor``, MSE of mu(x) to the demo actions (``bc_std``);
                           value and discriminator are not touched
bc_batch          128      demo transitions per BC step (OpenAI baselines' behavior_clone:
                           ``optim_batch_size`` 128)
bc_std            false    true: BC as baselines' behavior_clone does it, on a sampled action, so
                           it shrinks log sigma too; false: the mean alone
value_after_kl_   false    true: once the KL stop ends the policy's minibatch steps, the value
stop                       function goes on with its own minibatch steps over the rest of the
                           planned passes (openai/spinningup ppo.py: the policy's ``train_pi_iters``
                           stop early at the KL limit, the value's ``train_v_iters`` always run
                           in full). false: the stop ends both, as SB3's PPO ``target_kl`` does
                           (runs saved before the key existed)
bc_coef           0.0      weight of a behaviour-cloning term kept in every PPO policy step:
                           ``loss_pi + bc_coef * mean ||mu(x_d) - a_d||^2 / act_dim`` on
                           ``bc_batch`` demo transitions drawn anew each step (the BC loss added to
                           the policy-gradient loss, as Jena, Liu & Sycara's BC+GAIL, CoRL 2020,
                           and DAPG, Rajeswaran et al. 2018, arXiv:1709.10087, do; both anneal
                           the weight, here it is constant); 0 = off. It keeps a behaviour-cloning
                           start (``bc_steps``) from being undone by the adversarial updates
================  =======  ==================================================================

and in the preset ``agent.learner=ppo``, ``agent.lr_actor=agent.lr_critic=3e-4`` (PPO Table 3),
``agent.gamma=0.98`` (the shared value; PPO's 0.99 is for 1000-step MuJoCo episodes), 2000
high-quality demos.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

from caher.algos import register
from caher.envs import EnvSpec
from caher.networks import MLP, Actor
from caher.normalizer import Normalizer, network_input
from caher.policy import policy_state

from baselines.common import parse_extra

DEFAULTS = {
    "rollout_episodes": 20,
    "ppo_epochs": 10,
    "minibatch": 64,
    "clip": 0.2,
    "gae_lambda": 0.95,
    "entropy_coef": 0.0,
    "max_grad_norm": 0.5,
    "init_std": 0.5,
    "disc_steps": 50,
    "disc_batch": 256,
    "disc_lr": 3e-4,
    "grad_penalty": 10.0,
    "target_kl": 0.0,
    "bc_steps": 0,
    "bc_batch": 128,
    "bc_std": False,
    "value_after_kl_stop": False,
    "bc_coef": 0.0,
}

EP_KEYS = ("observation", "achieved_goal", "desired_goal", "action", "raw_action")


def gail_reward(logits: torch.Tensor) -> torch.Tensor:
    """``-log(1 - D)`` with ``D = sigmoid(logits)``, computed stably as ``softplus(logits)``."""
    return F.softplus(logits)


def gae(rewards: torch.Tensor, values: torch.Tensor, last_value: torch.Tensor, gamma: float, lam: float):
    """GAE over (E, T) rewards/values with the value of the state after the last step (truncation).

    Returns ``(advantages, returns)``, both (E, T)."""
    E, T = rewards.shape
    adv = torch.zeros_like(rewards)
    nxt_v, run = last_value, torch.zeros(E, device=rewards.device)
    for t in range(T - 1, -1, -1):
        delta = rewards[:, t] + gamma * nxt_v - values[:, t]
        run = delta + gamma * lam * run
        adv[:, t] = run
        nxt_v = values[:, t]
    return adv, adv + values


def gaussian_log_prob(a: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    return (-0.5 * ((a - mean) / log_std.exp()).pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


class PPOAgent:
    """Networks, normalisers and optimisers of GAIL's policy, value and discriminator."""

    def __init__(self, cfg, spec: EnvSpec, device: torch.device, opts: dict, seed: int = 0):
        self.cfg, self.spec, self.device, self.opts = cfg, spec, device, opts
        inp = spec.obs_dim + spec.goal_dim
        torch.manual_seed(seed)
        bf16 = cfg.precision == "bf16"  # agent.precision: hidden layers of all three nets, as the core's
        self.actor = Actor(inp, spec.act_dim, cfg.hidden, cfg.layers, bf16=bf16).to(device)
        self.log_std = torch.nn.Parameter(torch.full((spec.act_dim,), math.log(opts["init_std"]), device=device))
        self.value = MLP(inp, 1, cfg.hidden, cfg.layers, bf16=bf16).to(device)
        self.disc = MLP(inp + spec.act_dim, 1, cfg.hidden, cfg.layers, bf16=bf16).to(device)
        self.actor_opt = torch.optim.Adam([*self.actor.parameters(), self.log_std], lr=cfg.lr_actor)
        self.value_opt = torch.optim.Adam(self.value.parameters(), lr=cfg.lr_critic)
        self.disc_opt = torch.optim.Adam(self.disc.parameters(), lr=opts["disc_lr"])
        self.o_norm = Normalizer(spec.obs_dim, cfg.norm_eps, cfg.norm_clip)
        self.g_norm = Normalizer(spec.goal_dim, cfg.norm_eps, cfg.norm_clip)
        self.updates = 0

    def update_normalizers(self, ep: dict[str, np.ndarray]) -> None:
        """Statistics of what the nets see, as the original HER code's normalisers: observations
        and desired goals. The core also feeds achieved goals because HER relabels goals with them;
        GAIL never relabels, so its goal inputs are desired goals only (demos' and rollouts')."""
        c = self.cfg.obs_clip
        self.o_norm.update(np.clip(ep["observation"], -c, c))
        self.g_norm.update(np.clip(ep["desired_goal"], -c, c))

    def inputs(self, obs, goal) -> torch.Tensor:
        """``s||g`` by the core's one input rule, :func:`caher.normalizer.network_input`."""
        obs = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        goal = torch.as_tensor(goal, dtype=torch.float32, device=self.device)
        return network_input(obs, goal, self.o_norm.stats(obs), self.g_norm.stats(goal), self.cfg.obs_clip)

    def disc_logits(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return self.disc(torch.cat([x, a], -1)).squeeze(-1)

    _NETS = ("actor", "value", "disc", "actor_opt", "value_opt", "disc_opt")

    def state_dict(self) -> dict:
        d = {k: getattr(self, k).state_dict() for k in self._NETS}
        d.update(log_std=self.log_std.detach().cpu().clone(), o_norm=self.o_norm.state_dict(),
                 g_norm=self.g_norm.state_dict(), updates=self.updates)
        return d

    def load_state_dict(self, d: dict) -> None:
        for k in self._NETS:
            getattr(self, k).load_state_dict(d[k])
        with torch.no_grad():
            self.log_std.copy_(d["log_std"])
        self.o_norm.load_state_dict(d["o_norm"])
        self.g_norm.load_state_dict(d["g_norm"])
        self.updates = int(d["updates"])

    def policy_state(self) -> dict:
        """The Gaussian's mean as a ``caher.policy`` deterministic policy."""
        return policy_state(self.actor, self.o_norm, self.g_norm, self.cfg, self.spec)


@register("gail")
class GAIL:
    """GAIL with PPO behind the trainer's protocol, ``caher.algos.Algorithm``; one seed per process."""

    learners = ("ppo",)  # agent.learner values this class runs (caher.algos.check_learner)

    def __init__(self, cfg, spec: EnvSpec, reward_fn, device: torch.device, demos: dict | None = None):
        self.opts = o = parse_extra(cfg.extra, DEFAULTS, "gail")
        for k in ("rollout_episodes", "ppo_epochs", "minibatch", "disc_batch", "bc_batch"):
            if o[k] < 1:
                raise ValueError(f"extra.{k}={o[k]} must be >= 1")
        if o["init_std"] <= 0 or o["clip"] <= 0 or min(o["grad_penalty"], o["disc_steps"], o["target_kl"],
                                                       o["bc_steps"], o["bc_coef"]) < 0:
            raise ValueError("extra.init_std and extra.clip must be > 0, extra.grad_penalty, extra.disc_steps, "
                             "extra.target_kl, extra.bc_steps and extra.bc_coef >= 0")
        if demos is None:
            raise ValueError("impl=gail imitates demonstrations: set demos.count (e.g. demos.count=2000) or demos.path")
        self.cfg, self.spec, self.device = cfg, spec, device
        self.rng = np.random.default_rng(cfg.seed + 12345)
        self.gen = torch.Generator(device=device)
        self.gen.manual_seed(cfg.seed)
        self.agent = PPOAgent(cfg.agent, spec, device, o, seed=cfg.seed)
        T = spec.horizon
        self.demo_obs = demos["observation"][:, :T].reshape(-1, spec.obs_dim).astype(np.float32)
        self.demo_goal = demos["desired_goal"][:, :T].reshape(-1, spec.goal_dim).astype(np.float32)
        self.demo_act = demos["action"].reshape(-1, spec.act_dim).astype(np.float32)
        self.agent.update_normalizers(demos)
        self.bc_loss = (self.behaviour_clone(o["bc_steps"], o["bc_batch"], cfg.seed, o["bc_std"])
                        if o["bc_steps"] else None)
        # the BC term's demo minibatches: a stream of its own, so the run's other draws are as without it
        self.bc_rng = np.random.default_rng([cfg.seed, 11]) if o["bc_coef"] else None
        self.rollout_episodes = max(1, min(o["rollout_episodes"], cfg.train.episodes_per_epoch))
        self.buffer: list[dict[str, np.ndarray]] = []
        self._pending: list[np.ndarray] = []  # unclipped sampled actions of the rollout in progress

    def behaviour_clone(self, steps: int, batch: int, seed: int, with_std: bool = False) -> tuple[float, float]:
        """Fit the policy to the demo actions by ``steps`` Adam steps of ``batch`` demo transitions (OpenAI
        baselines gail/behavior_clone.py, run before GAIL when ``--pretrained``). ``with_std=False``: the mean
        alone, ``min E ||mu(x) - a_demo||^2``. ``with_std=True``: baselines' own loss, the squared error of a
        *sampled* action ``mu(x) + sigma * eps`` (their ``loss = mean(square(ac - pi.ac))`` with
        ``stochastic=True``), whose expectation ``||mu - a||^2 + ||sigma||^2`` also shrinks log sigma. Its own
        Adam and random streams, so PPO's optimiser and the run's RNGs start as without it. Returns the
        mean's MSE over all demo transitions before and after."""
        ag = self.agent
        x = ag.inputs(self.demo_obs, self.demo_goal)
        a = torch.as_tensor(self.demo_act, device=self.device)
        params = [*ag.actor.parameters(), *([ag.log_std] if with_std else [])]
        opt = torch.optim.Adam(params, lr=self.cfg.agent.lr_actor)
        rng = np.random.default_rng([seed, 7])
        gen = torch.Generator(device=self.device)
        gen.manual_seed(seed + 7)
        with torch.no_grad():
            before = float(F.mse_loss(ag.actor(x), a))
        for _ in range(steps):
            i = torch.as_tensor(rng.integers(0, len(a), min(batch, len(a))), device=self.device)
            pred = ag.actor(x[i])
            if with_std:
                pred = pred + ag.log_std.exp() * torch.randn(pred.shape, generator=gen, device=self.device)
            loss = F.mse_loss(pred, a[i])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        with torch.no_grad():
            return before, float(F.mse_loss(ag.actor(x), a))

    def bc_term(self) -> torch.Tensor:
        """The behaviour-cloning term of a PPO policy step (``extra.bc_coef`` > 0): the mean's squared error to
        the demo actions, ``mean ||mu(x_d) - a_d||^2 / act_dim`` (the loss of :meth:`behaviour_clone`), on
        ``bc_batch`` demo transitions drawn from ``bc_rng``, with the current normalisers."""
        ag, n = self.agent, min(self.opts["bc_batch"], len(self.demo_act))
        j = self.bc_rng.integers(0, len(self.demo_act), n)
        xd = ag.inputs(self.demo_obs[j], self.demo_goal[j])
        return F.mse_loss(ag.actor(xd), torch.as_tensor(self.demo_act[j], device=self.device))

    # -- acting --------------------------------------------------------------------------------
    def collection_policy(self) -> None:
        return None  # a stochastic policy whose samples PPO needs: the trainer asks ``act`` at every step

    @torch.no_grad()
    def act(self, obs, ag, goal, explore: bool, rng: np.random.Generator | None = None) -> np.ndarray:
        mean = self.agent.actor(self.agent.inputs(obs, goal)).cpu().numpy()
        if not explore:
            return mean.astype(np.float32)
        rng = rng if rng is not None else self.rng
        std = self.agent.log_std.detach().exp().cpu().numpy()
        raw = (mean + std * rng.standard_normal(mean.shape)).astype(np.float32)
        self._pending.append(raw)
        return np.clip(raw, -1.0, 1.0)

    def observe(self, ep: dict[str, np.ndarray]) -> None:
        """Buffer the cycle's episodes with the unclipped actions ``act`` sampled for them.

        PPO's ratio needs the log-probability of the action actually sampled; the env got it
        clipped, so a log-probability on ``ep["action"]`` would be wrong wherever it was clipped.
        Raises if the pending samples are not this episode batch's (T calls of ``act(explore=True)``
        with at least its k rows each; a vector env's spare envs add rows after the k kept ones)."""
        k, T = ep["action"].shape[:2]
        pending, self._pending = self._pending, []
        shapes = sorted({p.shape[0] for p in pending})
        if len(pending) != T or not shapes or shapes[0] < k or len(shapes) > 1:
            raise ValueError(f"GAIL.observe: got {len(pending)} pending sampled steps (rows {shapes}) for an episode "
                             f"batch of {k} x {T} steps: every training step must come from act(..., explore=True) on "
                             f"these episodes, and observe() must follow each batch; PPO cannot use clipped actions")
        raw = np.stack([p[:k] for p in pending], 1)
        if not np.allclose(np.clip(raw, -1.0, 1.0), ep["action"], atol=1e-6):
            bad = int((~np.isclose(np.clip(raw, -1.0, 1.0), ep["action"], atol=1e-6)).any(-1).sum())
            raise ValueError(f"GAIL.observe: {bad} of {k * T} buffered actions are not the clipped raw samples act() "
                             f"returned for them; PPO would compute log-probabilities on the wrong actions")
        self.buffer.append({
            "observation": ep["observation"], "achieved_goal": ep["achieved_goal"],
            "desired_goal": ep["desired_goal"], "action": ep["action"], "raw_action": raw,
        })

    @property
    def buffered(self) -> int:
        return sum(b["action"].shape[0] for b in self.buffer)

    # -- discriminator -------------------------------------------------------------------------
    def disc_step(self, x_agent: torch.Tensor, a_agent: torch.Tensor) -> dict[str, float]:
        """One logistic-loss step of D on ``disc_batch`` demo vs ``disc_batch`` agent transitions
        (agent ones drawn from ``x_agent, a_agent``); accuracy is measured before the step."""
        ag, n = self.agent, self.opts["disc_batch"]
        i = self.rng.integers(0, len(self.demo_act), n)
        j = torch.as_tensor(self.rng.integers(0, x_agent.shape[0], n), device=self.device)
        xd = ag.inputs(self.demo_obs[i], self.demo_goal[i])
        ad = torch.as_tensor(self.demo_act[i], device=self.device)
        xa, aa = x_agent[j], a_agent[j]
        ld, la = ag.disc_logits(xd, ad), ag.disc_logits(xa, aa)
        bce = F.binary_cross_entropy_with_logits(ld, torch.ones_like(ld)) + \
            F.binary_cross_entropy_with_logits(la, torch.zeros_like(la))
        loss, pen = bce, torch.zeros(())
        gp = self.opts["grad_penalty"]
        if gp > 0:
            eps = torch.rand(n, 1, generator=self.gen, device=self.device)
            mix = (eps * torch.cat([xd, ad], -1) + (1 - eps) * torch.cat([xa, aa], -1)).requires_grad_(True)
            g, = torch.autograd.grad(ag.disc(mix).sum(), mix, create_graph=True)
            pen = (g.norm(dim=-1) - 1).pow(2).mean()
            loss = bce + gp * pen
        ag.disc_opt.zero_grad(set_to_none=True)
        loss.backward()
        ag.disc_opt.step()
        with torch.no_grad():
            acc = 0.5 * ((ld > 0).float().mean() + (la < 0).float().mean())
            return {"disc_loss": float(bce), "disc_gp": float(pen), "disc_acc": float(acc),
                    "disc_expert": float(torch.sigmoid(ld).mean()), "disc_agent": float(torch.sigmoid(la).mean())}

    @torch.no_grad()
    def reward(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return gail_reward(self.agent.disc_logits(x, a))

    # -- PPO -----------------------------------------------------------------------------------
    def _rollout_tensors(self):
        ag, T = self.agent, self.spec.horizon
        cat = {k: np.concatenate([b[k] for b in self.buffer]) for k in EP_KEYS}
        E = cat["action"].shape[0]
        g = cat["desired_goal"]
        x_all = ag.inputs(cat["observation"].reshape(-1, self.spec.obs_dim), g.reshape(-1, self.spec.goal_dim))
        x_all = x_all.reshape(E, T + 1, -1)
        dev = self.device
        return (x_all[:, :T].reshape(E * T, -1), x_all[:, T],
                torch.as_tensor(cat["action"].reshape(E * T, -1), device=dev),
                torch.as_tensor(cat["raw_action"].reshape(E * T, -1), device=dev), cat, E)

    def train(self, n_updates: int) -> dict[str, float]:
        if n_updates <= 0 or self.buffered < self.rollout_episodes:
            return {}
        o, ag, T = self.opts, self.agent, self.spec.horizon
        first = ag.updates == 0
        x, x_last, a_env, a_raw, cat, E = self._rollout_tensors()
        stats: dict[str, list[float]] = {}

        def add(d):
            for k, v in d.items():
                stats.setdefault(k, []).append(v)

        for _ in range(o["disc_steps"]):
            add(self.disc_step(x, a_env))
        with torch.no_grad():
            r = self.reward(x, a_env).reshape(E, T)
            v = ag.value(x).squeeze(-1).reshape(E, T)
            v_last = ag.value(x_last).squeeze(-1)
            adv, ret = gae(r, v, v_last, self.cfg.agent.gamma, o["gae_lambda"])
            adv, ret = adv.reshape(-1), ret.reshape(-1)
            old_logp = gaussian_log_prob(a_raw, ag.actor(x), ag.log_std)
        N, mb = E * T, min(o["minibatch"], E * T)
        params = [*ag.actor.parameters(), ag.log_std]
        planned, kl_stop = o["ppo_epochs"] * (N // mb), 1.5 * o["target_kl"]
        value_on = o["value_after_kl_stop"]  # after the KL stop, the value's steps go on (Spinning Up's PPO)
        steps, value_steps, stopped = 0, 0, False
        for _ in range(o["ppo_epochs"]):
            if stopped and not value_on:
                break
            perm = torch.as_tensor(self.rng.permutation(N), device=self.device)
            for s in range(0, N - mb + 1, mb):
                i = perm[s:s + mb]
                if not stopped:
                    logp = gaussian_log_prob(a_raw[i], ag.actor(x[i]), ag.log_std)
                    with torch.no_grad():
                        lr_ = logp.detach() - old_logp[i]
                        kl = float(((lr_.exp() - 1) - lr_).mean())
                    if kl_stop and kl > kl_stop:
                        stopped = True  # SB3 PPO.train: stop once approx_kl > 1.5 * target_kl, before this step
                        if not value_on:
                            break
                policy_step = not stopped
                if policy_step:
                    ratio = (logp - old_logp[i]).exp()
                    A = adv[i]
                    A = (A - A.mean()) / (A.std() + 1e-8) if mb > 1 else A
                    pg = -torch.min(ratio * A, ratio.clamp(1 - o["clip"], 1 + o["clip"]) * A).mean()
                    entropy = (ag.log_std + 0.5 * math.log(2 * math.pi * math.e)).sum()
                    loss_pi = pg - o["entropy_coef"] * entropy
                    if o["bc_coef"]:
                        loss_bc = self.bc_term()
                        loss_pi = loss_pi + o["bc_coef"] * loss_bc
                    ag.actor_opt.zero_grad(set_to_none=True)
                    loss_pi.backward()
                    torch.nn.utils.clip_grad_norm_(params, o["max_grad_norm"])
                    ag.actor_opt.step()
                vpred = ag.value(x[i]).squeeze(-1)
                loss_v = F.mse_loss(vpred, ret[i])
                ag.value_opt.zero_grad(set_to_none=True)
                loss_v.backward()
                torch.nn.utils.clip_grad_norm_(ag.value.parameters(), o["max_grad_norm"])
                ag.value_opt.step()
                value_steps += 1
                if not policy_step:  # a value step alone, after the KL stop
                    add({"critic_loss": float(loss_v.detach())})
                    continue
                ag.updates += 1
                steps += 1
                add({"actor_loss": float(pg.detach()), "critic_loss": float(loss_v.detach()),
                     "q_mean": float(vpred.detach().mean()), "entropy": float(entropy.detach()), "approx_kl": kl,
                     "clip_frac": float(((ratio.detach() - 1).abs() > o["clip"]).float().mean())})
                if o["bc_coef"]:
                    add({"bc_loss": float(loss_bc.detach())})
        for b in self.buffer:
            ag.update_normalizers(b)
        self.buffer = []
        out = {k: float(np.mean(v)) for k, v in stats.items()}
        out["gail_reward"] = float(r.mean())
        out["ppo_frac"] = steps / planned
        if value_on:
            out["value_frac"] = value_steps / planned  # share of the planned value steps that ran: 1
        out["policy_std"] = float(ag.log_std.detach().exp().mean())
        if first and self.bc_loss is not None:  # the run's first PPO iteration: what the BC start did
            out["bc_mse_start"], out["bc_mse_end"] = self.bc_loss
        return out

    # -- rest of the protocol -------------------------------------------------------------------
    def end_epoch(self) -> dict[str, float]:
        return {}

    @property
    def updates(self) -> int:
        return self.agent.updates

    def parameters(self):
        ag = self.agent
        return [*ag.actor.parameters(), ag.log_std, *ag.value.parameters(), *ag.disc.parameters()]

    def state_dict(self) -> dict:
        buf = {k: torch.from_numpy(np.concatenate([b[k] for b in self.buffer])) for k in EP_KEYS} if self.buffer else {}
        d = {"agent": self.agent.state_dict(), "rng": self.rng.bit_generator.state, "gen": self.gen.get_state(),
             "buffer": buf}
        if self.bc_rng is not None:
            d["bc_rng"] = self.bc_rng.bit_generator.state
        return d

    def load_state_dict(self, d: dict) -> None:
        self.agent.load_state_dict(d["agent"])
        self.rng.bit_generator.state = d["rng"]
        self.gen.set_state(d["gen"])
        if self.bc_rng is not None and "bc_rng" in d:
            self.bc_rng.bit_generator.state = d["bc_rng"]
        self.buffer = [{k: v.numpy() for k, v in d["buffer"].items()}] if d.get("buffer") else []
        self._pending = []

    def policy_state(self) -> dict:
        return self.agent.policy_state()
