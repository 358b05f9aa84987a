"""K seeds' learners as one (``train.seeds_per_process=K``, docs/stacked.md): ``SeedStack``, what the trainer's
K-seed loop (caher.trainer.Trainer) trains; K = 1 a stack of one, its algorithm alone.

One 3x256 network is too small to fill a core's matrix units or a GPU; K of them side by side are not.
The K seeds' actors are one :class:`caher.networks.StackedActor` and their 2K critics one
:class:`caher.networks.StackedCritics`, so one batched TD3 step (one optimiser step per network) updates
all K. Everything else stays per seed, as in a run of that seed alone: each seed is a full
:class:`caher.algos.OffPolicy` (replay buffer, normalisers, curiosity prioritiser and density model,
sampling generator, target-smoothing generator). The stacked weights and Adam moments are copied into each
seed's own ``Agent`` before its checkpoint and policy are written (``push``), so every seed dir holds a
single-seed run's files.

The update is ``caher.agent.Agent.update`` itself, on (K, B, ...) batches: each seed's own batches (its
replay, its generator), the min of its twin targets with its own smoothing noise, its clipped TD target,
its actor loss with eq. 17's action term, its Adam moments (Adam and polyak are elementwise). The loss of
the step is the sum of the seeds' losses, so each seed's gradient is that of its own loss.
"""

from __future__ import annotations

import copy
from typing import Iterator

import numpy as np
import torch

from .agent import Agent, _adam, bc_loss
from .algos import Algorithm, update_cycle
from .collect import StackedNumpyPolicy
from .networks import StackedActor, StackedCritics, StackedParam


def _to_part(t: torch.Tensor, actor: bool) -> torch.Tensor:
    """A seed's own tensor in its stacked part's shape: an ``nn.Linear`` weight (out, in) becomes (1, in, out)."""
    if not actor:
        return t
    return t.t().unsqueeze(0) if t.dim() == 2 else t.view(1, 1, -1)


def _from_part(p: torch.Tensor, shape: torch.Size, actor: bool) -> torch.Tensor:
    out = p[0].t() if actor and len(shape) == 2 else p.reshape(shape)
    return torch.clone(out, memory_format=torch.contiguous_format)


def _stacked_params(mod) -> list[StackedParam]:
    return [m for m in mod.modules() if isinstance(m, StackedParam)]


class StackedAgent(Agent):
    """The networks and optimisers of K seeds' ``caher.agent.Agent`` s, stacked; ``update`` (inherited) is one
    TD3/DDPG step of all K, through the network calls below. ``pull`` copies the seeds' agents in (at start and
    after a restore), ``push`` copies the stacked state back (before checkpoints and policy files).

    ``bf16`` (``agent.precision=bf16``): ``bf16_mode="cast"`` casts the online networks' hidden weights to
    bfloat16 once per use in the step (the cast is in the graph, so gradients reach the float32 masters) and
    keeps bfloat16 copies of the target networks, refreshed after each polyak step; ``"autocast"`` runs the
    hidden layers under autocast as the single-seed networks do (every weight cast at every use)."""

    def __init__(self, agents: list[Agent], bf16_mode: str = "cast"):
        a0 = agents[0]
        self.agents, self.k = agents, len(agents)
        self.cfg, self.spec, self.device, self.td3 = a0.cfg, a0.spec, a0.device, a0.td3
        self.action_l2, self.bc_weight, self.bc_qfilter = a0.action_l2, a0.bc_weight, a0.bc_qfilter
        if bf16_mode not in ("cast", "autocast"):
            raise ValueError(f"bf16_mode={bf16_mode!r}: use cast or autocast")
        bf16 = self.cfg.precision == "bf16"
        auto, self.cast = bf16 and bf16_mode == "autocast", bf16 and bf16_mode == "cast"
        c, s, n = self.cfg, self.spec, a0.critic.n
        inp = s.obs_dim + s.goal_dim
        self.actor = StackedActor(self.k, inp, s.act_dim, c.hidden, c.layers, autocast=auto).to(self.device)
        self.critic = StackedCritics(self.k, inp, s.act_dim, c.hidden, c.layers, n=n, autocast=auto).to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = _adam(self.actor.parameters(), c.lr_actor)
        self.critic_opt = _adam(self.critic.parameters(), c.lr_critic, c.weight_decay)
        self.updates = 0
        self.pull()

    # -- stacked <-> per seed ------------------------------------------------------------------------
    def _maps(self):
        """(stacked module, per-seed attribute, stacked optimiser, per-seed optimiser attribute, is an actor)."""
        return [(self.actor, "actor", self.actor_opt, "actor_opt", True),
                (self.critic, "critic", self.critic_opt, "critic_opt", False),
                (self.actor_target, "actor_target", None, None, True),
                (self.critic_target, "critic_target", None, None, False)]

    @torch.no_grad()
    def pull(self) -> None:
        """The seeds' agents (weights, targets, Adam moments, update count) into the stacked networks."""
        for mod, name, opt, opt_name, actor in self._maps():
            seed_params = [list(getattr(a, name).parameters()) for a in self.agents]
            for i, sp in enumerate(_stacked_params(mod)):
                srcs = [ps[i] for ps in seed_params]
                for (param, rows), src in zip(sp.seed_tensors(), srcs):
                    (param if rows is None else param[rows]).copy_(_to_part(src, actor))
                if opt is None:
                    continue
                states = [getattr(a, opt_name).state.get(src) for a, src in zip(self.agents, srcs)]
                for param, _ in sp.seed_tensors():
                    opt.state.pop(param, None)
                if any(not st for st in states):
                    continue  # no step yet (a fresh run)
                for (param, rows), st in zip(sp.seed_tensors(), states):
                    mine = opt.state.setdefault(param, {"step": st["step"].clone(), "exp_avg": torch.zeros_like(param),
                                                        "exp_avg_sq": torch.zeros_like(param)})
                    for key in ("exp_avg", "exp_avg_sq"):
                        (mine[key] if rows is None else mine[key][rows]).copy_(_to_part(st[key], actor))
        self.updates = int(self.agents[0].updates)
        self._refresh_targets()

    @torch.no_grad()
    def push(self) -> None:
        """The stacked state back into each seed's own agent (before its checkpoint and policy file)."""
        for mod, name, opt, opt_name, actor in self._maps():
            seed_params = [list(getattr(a, name).parameters()) for a in self.agents]
            for i, sp in enumerate(_stacked_params(mod)):
                for k, (param, rows) in enumerate(sp.seed_tensors()):
                    src = seed_params[k][i]
                    part = param if rows is None else param[rows]
                    src.copy_(_from_part(part, src.shape, actor))
                    st = opt.state.get(param) if opt is not None else None
                    if st:
                        getattr(self.agents[k], opt_name).state[src] = {
                            "step": st["step"].clone(),
                            **{key: _from_part(st[key] if rows is None else st[key][rows], src.shape, actor)
                               for key in ("exp_avg", "exp_avg_sq")}}
        for a in self.agents:
            a.updates = self.updates

    # -- bf16 copies ------------------------------------------------------------------------------------
    def _hidden(self, layers, grad: bool = True):
        """The hidden layers' (weight, bias) pairs in the step's dtype: bfloat16 casts when ``cast``, else
        None (the networks use their parameters)."""
        if not self.cast:
            return None
        with torch.set_grad_enabled(grad and torch.is_grad_enabled()):
            return [(w.to(torch.bfloat16), b.to(torch.bfloat16)) for w, b in layers]

    def _refresh_targets(self) -> None:
        self._actor_t16 = self._hidden(self.actor_target.hidden(), grad=False)
        self._critic_t16 = self._hidden(self.critic_target.hidden(), grad=False)

    # -- the networks as Agent.update calls them: all K seeds, (K, B, ...) tensors ------------------------
    def pi(self, x, target=False):
        return self.actor_target(x, self._actor_t16) if target else self.actor(x, self._hidden(self.actor.hidden()))

    def q(self, x, a, target=False):
        if target:
            return self.critic_target(x, a, self._critic_t16)
        return self.critic(x, a, self._hidden(self.critic.hidden()))

    def q1(self, x, a):
        return self.critic.q1(x, a, self._hidden(self.critic.q1_hidden(), grad=False))

    def noise(self, shape):
        """Each seed's TD3 target noise from its own generator, drawn as its agent alone would (B, act_dim)."""
        return torch.stack([a.noise(shape[1:]) for a in self.agents])

    def per_seed(self, fn, *tensors, **kw):
        return torch.stack([fn(*ts, **kw) for ts in zip(*(t.unbind() for t in tensors))])

    def bc_term(self, b, pi, q_pi):
        """caher.agent.bc_loss per seed on the demo rows, the same rows of every seed's batch (the demo:agent
        split is fixed, caher.buffers.split_batch)."""
        x, act, r = b["x"], b["action"], b["is_demo"][0]
        q_demo = self.q1(x[:, r], act[:, r]).detach() if self.bc_qfilter else None
        return torch.stack([bc_loss(pi[k, r], act[k, r], None if q_demo is None else q_demo[k], q_pi[k, r].detach())
                            for k in range(self.k)])

    @torch.no_grad()
    def soft_update(self) -> None:
        super().soft_update()
        self._refresh_targets()

    def collection_policy(self, owner) -> StackedNumpyPolicy:
        """A numpy snapshot of every seed's actor and normalisers, row ``i`` acted on by seed ``owner[i]``."""
        def f64(t):
            return t.detach().cpu().double().numpy()

        w = [(f64(wt), f64(b)[:, 0]) for wt, b in (layer.pair() for layer in self.actor.layers)]
        a = self.agents
        stats = [np.stack(v).astype(np.float64) for v in ([g.o_norm.mean for g in a], [g.o_norm.std for g in a],
                                                          [g.g_norm.mean for g in a], [g.g_norm.std for g in a])]
        c = self.cfg
        return StackedNumpyPolicy(w, *stats, float(c.norm_clip), float(c.obs_clip), float(c.expl_noise), float(c.random_eps),
                                  np.asarray(owner, np.int64))


class SeedStack:
    """What the trainer's loop (caher.trainer.Trainer) drives: its K seeds' algorithms as one. K > 1: their
    ``OffPolicy`` s (replay, normalisers, prioritiser, generators) and their stacked learner ``agent``. K = 1 is a
    stack of one: ``agent`` is None and the seed's algorithm (any ``Algorithm``) trains alone on its own networks,
    since batched and single matmuls differ in the last bits on AVX2 CPUs and a stacked seed alone is slower
    (docs/stacked.md)."""

    def __init__(self, algos: list[Algorithm], bf16_mode: str = "cast"):
        self.algos = algos
        self.agent = StackedAgent([a.agent for a in algos], bf16_mode) if len(algos) > 1 else None

    def train(self, n_updates: int) -> list[dict[str, float]]:
        """A cycle's ``n_updates`` updates of every seed (Algorithm 1, lines 20-26); each seed's loss means and
        replay statistics. Stacked, each seed draws its cycle's batches from its own replay with its own generator
        and normalises them with its own statistics (``OffPolicy.batches``), then the steps run stacked."""
        if self.agent is None:
            return [self.algos[0].train(n_updates)]
        if n_updates <= 0:
            return [{} for _ in self.algos]
        keys = ("x", "x2", "action", "reward", "is_demo")
        per_seed = [[tb for _, tb in algo.batches(n_updates)] for algo in self.algos]
        stacked = ((None, {k: torch.stack([b[i][k] for b in per_seed]) for k in keys}) for i in range(n_updates))
        means = update_cycle(self.agent, stacked)
        for algo in self.algos:
            algo.agent.updates = self.agent.updates
        return [{**means.of_seed(j), **algo.replay.stats()} for j, algo in enumerate(self.algos)]

    def policy(self, owner: list[int]):
        """The collection policy, row ``i`` of a step's batch acted on by seed ``owner[i]`` (None: the one seed's
        algorithm acts step by step)."""
        return self.algos[0].collection_policy() if self.agent is None else self.agent.collection_policy(owner)

    def parameters(self) -> Iterator[torch.Tensor]:
        """Every trained parameter (checked finite once per epoch)."""
        return (self.algos[0] if self.agent is None else self.agent).parameters()

    def pull(self) -> None:
        """The seeds' own agents' state into the stacked networks (at start, after a restore)."""
        if self.agent is not None:
            self.agent.pull()

    def push(self) -> None:
        """The stacked state back into each seed's own agent (before its checkpoint and policy file)."""
        if self.agent is not None:
            self.agent.push()
