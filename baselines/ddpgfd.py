"""DDPGfD: DDPG from demonstrations (Vecerik et al. 2017, "Leveraging Demonstrations for Deep
Reinforcement Learning on Robotics Problems with Sparse Rewards", arXiv:1707.08817).

What it changes relative to the core ``OffPolicy`` (``algo=ddpg``), each a small override:

* **One prioritised replay** (:class:`PrioritisedReplay`, a ``caher.buffers.Replay`` subclass)
  over the agent's transitions *and* the demo transitions. Demos are kept permanently (their own
  ``EpisodeStore``, never overwritten); agent episodes live in the usual ring. Sampling is
  proportional prioritised replay (Schaul et al. 2016, sec. 3.3): ``P(i) = p_i^alpha / sum_k
  p_k^alpha`` with DDPGfD's priority (Vecerik et al. sec. IV)
  ``p_i = delta_i^2 + lambda_3 |grad_a Q(s_i, a_i)|^2 + eps + eps_D * [i is a demo]``: ``delta_i``
  is the 1-step TD error of the last update that used transition ``i``, the second term the
  squared action gradient of the (first) critic at the stored action (the paper writes
  ``grad_a Q(s_i, a_i | theta^Q)``; computed on the critic forward pass of the critic loss, before
  its step). ``eps_D`` is DDPGfD's demo bonus, so a demo transition always keeps a higher priority
  than an agent transition with the same two terms. New transitions get the largest priority seen
  so far (Schaul et al., Alg. 1).
  Importance weights ``w_i = (N * P(i))^-beta / max_j w_j`` (normalised by the largest weight over
  the whole buffer), with ``beta`` annealed linearly from ``beta0`` to 1 over the run.
  A vectorised numpy sum tree makes one sample + one priority update O(B log N); for the
  200k-transition buffer (100k agent + 2000 demos x 50) it costs well under 1 ms per update
  (a full ``cumsum`` per update would be ~1 ms on this machine).
* **1-step + n-step critic loss** (:class:`NStepAgent`, overriding hooks of ``Agent.update``):
  ``L = sum_i w_i [(y1_i - Q_i)^2 + lambda_n (yn_i - Q_i)^2]`` with
  ``yn = sum_{k<n'} gamma^k r_{t+k} + gamma^{n'} Q'(s_{t+n'}, pi'(s_{t+n'}))``,
  ``n' = min(n, T - t)`` (episodes end at the time limit, never terminate: the truncated n-step
  return bootstraps from the last state), both targets clipped to ``[-1/(1-gamma), 0]`` as in the
  core. The batch carries ``n_reward`` (the discounted reward sum), ``n_next_obs`` and
  ``n_discount`` (``gamma^{n'}``).
* **L2 regularisation** of the critic (``agent.weight_decay``, Adam's L2 term) and of the actor
  (``extra.actor_l2``), DDPGfD's ``lambda_2 L_reg`` (sec. IV-A eq. for ``L_Critic``).
* **HER** relabelling is a switch, ``replay.her`` (off in the preset, as in DDPGfD; on gives
  "DDPGfD + HER"). With HER the n-step rewards use the same relabelled goal as the 1-step reward.

``demos.ratio`` is **not used**: DDPGfD draws demo and agent transitions from one prioritised
buffer, so the demo share of a batch follows the priorities (logged each epoch as
``train/demo_share``). Curiosity (``caher.curiosity``) is rejected: the priorities are PER's.

Defaults (``DEFAULTS`` below; ``experiments/conf/algo/ddpgfd.yaml`` repeats them). The DDPGfD
paper gives the form of the loss and of the priority but few numbers; where it gives none we use
those of DQfD (Hester et al. 2018, "Deep Q-learning from Demonstrations", sec. 4), the method
DDPGfD transfers to DDPG:

==============  =======  ====================================================================
key             default  source
==============  =======  ====================================================================
n_step          10       DQfD sec. 4 (n = 10); DDPGfD sec. IV-A uses n-step returns
lambda_n        1.0      DQfD lambda_1 = 1 (weight of the n-step loss)
per_alpha       0.4      DQfD sec. 4 (alpha = 0.4)
per_beta0       0.6      DQfD sec. 4 (beta_0 = 0.6), annealed to 1 (Schaul et al. sec. 3.4)
per_beta_steps  0        updates over which beta reaches 1; 0 = the whole run (from cfg.train)
per_eps         0.001    DQfD eps_a = 0.001 (agent transitions)
per_eps_demo    1.0      DQfD eps_d = 1.0 (demo bonus; DDPGfD's eps_D)
actor_l2        1e-5     DQfD lambda_3 = 1e-5 (L2); DDPGfD regularises actor and critic
lambda_3        1.0      DDPGfD's weight of |grad_a Q|^2 in the priority. No value of the
                         paper's could be found: 1.0 is our choice (also medipixel/rl_algorithms'
                         DDPGfD configs, whose priority term is Q(s, pi(s))^2, not the gradient)
==============  =======  ====================================================================

lambda_n, per_eps, per_eps_demo and actor_l2 match the defaults of public DQfD re-implementations
that follow the paper (chainerrl-based DQfD scripts); n_step, per_alpha and per_beta0 could not
be checked against the DQfD text here (see experiments/conf/algo/ddpgfd.yaml).

and in the preset: ``agent.learner=ddpg`` (DDPGfD is DDPG), ``agent.weight_decay=1e-5`` (critic
L2, as ``actor_l2``), ``replay.her=false``, 2000 high-quality demos (the paper's Tables 1-2).
Names: DQfD's lambda_3 is its L2 weight (``actor_l2`` / ``agent.weight_decay`` here); DDPGfD's
lambda_3 is the priority weight of the action gradient (``lambda_3`` here).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from caher.agent import Agent, td_target
from caher.algos import OffPolicy, register
from caher.buffers import EpisodeStore, Replay, gather_transitions
from caher.her import hindsight_rewards
from caher.schedule import cycle_sizes

from baselines.common import parse_extra

DEFAULTS = {
    "n_step": 10,
    "lambda_n": 1.0,
    "per_alpha": 0.4,
    "per_beta0": 0.6,
    "per_beta_steps": 0,
    "per_eps": 1e-3,
    "per_eps_demo": 1.0,
    "actor_l2": 1e-5,
    "lambda_3": 1.0,
}


# ---------------------------------------------------------------------------------------------
# Sum tree


class SumTree:
    """Sums of non-negative leaf values in a flat binary tree (leaves at ``[size, 2*size)``).

    ``update`` and ``find`` are vectorised over a batch of indices/values: one numpy op per tree
    level, so a batch of B costs O(B log N) with ~log2(N) small numpy calls.
    """

    def __init__(self, n: int):
        self.n = int(n)
        self.size = 1 << max(0, math.ceil(math.log2(max(1, self.n))))
        self.depth = int(math.log2(self.size))
        self.tree = np.zeros(2 * self.size, np.float64)

    @property
    def total(self) -> float:
        return float(self.tree[1])

    @property
    def leaves(self) -> np.ndarray:
        return self.tree[self.size:self.size + self.n]

    def update(self, idx: np.ndarray, values: np.ndarray) -> None:
        pos = np.asarray(idx, np.int64) + self.size
        self.tree[pos] = values
        for _ in range(self.depth):
            pos = pos >> 1
            self.tree[pos] = self.tree[2 * pos] + self.tree[2 * pos + 1]

    def rebuild(self) -> None:
        """Recompute every inner node from the leaves."""
        lo = self.size
        while lo > 1:
            hi = lo
            lo >>= 1
            self.tree[lo:hi] = self.tree[2 * lo:2 * hi:2] + self.tree[2 * lo + 1:2 * hi:2]

    def find(self, u: np.ndarray) -> np.ndarray:
        """Leaf index ``i`` with ``cumsum[i-1] <= u < cumsum[i]`` for each ``u`` in ``[0, total)``."""
        u = np.array(u, np.float64)
        pos = np.ones(u.shape, np.int64)
        for _ in range(self.depth):
            left = 2 * pos
            lv = self.tree[left]
            right = u >= lv
            u = np.where(right, u - lv, u)
            pos = left + right
        idx = pos - self.size
        # Float round-off can end on an empty leaf (a zero subtree, or padding past n): take the
        # nearest non-empty leaf to its left instead.
        bad = self.tree[pos] <= 0
        if bad.any():
            nz = np.flatnonzero(self.leaves > 0)
            idx[bad] = nz[np.maximum(np.searchsorted(nz, idx[bad], side="right") - 1, 0)]
        return idx


# ---------------------------------------------------------------------------------------------
# n-step transitions


def n_step_fields(store: EpisodeStore, ep: np.ndarray, t: np.ndarray, goal: np.ndarray, mask: np.ndarray,
                  reward_fn, n: int, gamma: float, lambda_h: float = 1.0) -> dict[str, np.ndarray]:
    """``n_reward = sum_{k<n'} gamma^k r(ag_{t+k+1}, goal)``, ``n_next_obs = obs_{t+n'}``,
    ``n_discount = gamma^{n'}`` with ``n' = min(n, T - t)`` (the return is cut at the episode end
    and bootstraps from the last state: Fetch episodes are truncated, not terminated)."""
    T = store.T
    B = len(ep)
    steps = t[:, None] + np.arange(n)[None, :]  # (B, n): steps t..t+n-1
    valid = steps < T
    nxt = np.minimum(steps, T - 1) + 1  # achieved goal after each step
    r = hindsight_rewards(reward_fn, store.ag[ep[:, None], nxt].reshape(B * n, -1), np.repeat(goal, n, 0),
                          np.repeat(mask, n), lambda_h).reshape(B, n)
    disc = gamma ** np.arange(n, dtype=np.float64)
    n_eff = np.minimum(n, T - t)
    return {
        "n_reward": (r * disc * valid).sum(1).astype(np.float32),
        "n_next_obs": store.obs[ep, t + n_eff],
        "n_discount": (gamma ** n_eff.astype(np.float64)).astype(np.float32),
    }


# ---------------------------------------------------------------------------------------------
# Prioritised replay


class PrioritisedReplay(Replay):
    """Proportional prioritised replay over demo transitions ``[0, Nd)`` and agent ones after.

    Global index ``i < Nd``: demo episode ``i // T``, step ``i % T``; ``i >= Nd``: agent slot
    ``(i - Nd) // T``. Batches carry ``idx`` (global indices, for ``after_update``), ``weights``
    (importance weights) and the n-step fields besides the core keys; demo transitions come first.
    """

    tensor_keys = Replay.tensor_keys + ("weights", "n_reward", "n_next_obs", "n_discount")

    def __init__(self, store: EpisodeStore, reward_fn, *, her=False, relabel_prob=0.8, lambda_h=1.0,
                 demo_store: EpisodeStore | None = None, gamma=0.98, n_step=10, alpha=0.4, beta0=0.6,
                 beta_steps=1, eps=1e-3, eps_demo=1.0, lambda_3=0.0, relabel_demos=True):
        # ratio=None: no fixed demo:agent split, the priorities decide each batch's demo share.
        super().__init__(store, reward_fn, her=her, relabel_prob=relabel_prob, lambda_h=lambda_h,
                         demo_store=demo_store, ratio=None, prioritiser=None, relabel_demos=relabel_demos)
        self.T = store.T
        self.n_demo = demo_store.size * self.T if demo_store is not None else 0
        self.tree = SumTree(self.n_demo + store.max_episodes * self.T)
        self.gamma, self.n_step = float(gamma), int(n_step)
        self.alpha, self.beta0, self.beta_steps = float(alpha), float(beta0), max(1, int(beta_steps))
        self.eps, self.eps_demo, self.lambda_3 = float(eps), float(eps_demo), float(lambda_3)
        self.max_priority = 1.0  # raw p = delta^2 + lambda_3 |grad_a Q|^2 + eps (+ eps_D), before the alpha power
        self.samples = 0  # batches drawn, for the beta schedule
        self.demo_drawn = 0
        self.drawn = 0
        if self.n_demo:
            self.tree.update(np.arange(self.n_demo), np.full(self.n_demo, self.max_priority**self.alpha))

    # -- priorities ----------------------------------------------------------------------------
    def added(self, slots: np.ndarray) -> None:
        """New agent episodes in ``slots``: their transitions get the largest priority so far."""
        idx = (self.n_demo + np.asarray(slots)[:, None] * self.T + np.arange(self.T)[None]).ravel()
        self.tree.update(idx, np.full(idx.shape, self.max_priority**self.alpha))

    def priorities(self, td_error: np.ndarray, is_demo: np.ndarray, action_grad_sq: np.ndarray | float = 0.0) -> np.ndarray:
        """Raw priorities ``delta^2 + lambda_3 |grad_a Q|^2 + eps + eps_D * is_demo`` (Vecerik et al.
        sec. IV; before the ``alpha`` power). ``action_grad_sq`` is ``|grad_a Q(s_i, a_i)|^2``."""
        return (np.square(td_error) + self.lambda_3 * np.asarray(action_grad_sq, np.float64) + self.eps
                + self.eps_demo * np.asarray(is_demo, np.float64))

    @property
    def beta(self) -> float:
        return self.beta0 + (1.0 - self.beta0) * min(1.0, self.samples / self.beta_steps)

    @property
    def n_valid(self) -> int:
        return self.n_demo + self.store.size * self.T

    # -- sampling ------------------------------------------------------------------------------
    def _gather(self, which: str, ep: np.ndarray, t: np.ndarray, rng) -> dict[str, np.ndarray]:
        store = self.demo_store if which == "demo" else self.store
        out = gather_transitions(store, ep, t, rng, self.reward_fn, self.her_for(which), self.relabel_prob, self.lambda_h)
        out.update(n_step_fields(store, ep, t, out["goal"], out["relabelled"], self.reward_fn, self.n_step, self.gamma,
                                 self.lambda_h))
        return out

    def sample(self, batch_size: int, rng: np.random.Generator, n_batches: int = 1) -> dict[str, np.ndarray]:
        """One prioritised batch (demo transitions first). ``n_batches > 1`` concatenates batches
        drawn from the *same* priorities (the core's chunked interface); ``DDPGfD.train`` draws one
        batch per update so that each sees the priorities of the update before it."""
        if n_batches > 1:
            bs = [self.sample(batch_size, rng) for _ in range(n_batches)]
            return {k: np.concatenate([b[k] for b in bs]) for k in bs[0]}
        total = self.tree.total
        # Stratified: one draw in each of batch_size equal slices of [0, total) (Schaul et al. B.2.1).
        u = (np.arange(batch_size) + rng.random(batch_size)) * (total / batch_size)
        idx = self.tree.find(np.minimum(u, np.nextafter(total, 0)))
        demo = idx < self.n_demo
        idx = np.concatenate([idx[demo], idx[~demo]])
        nd = int(demo.sum())
        parts = []
        if nd:
            parts.append(self._gather("demo", idx[:nd] // self.T, idx[:nd] % self.T, rng))
        if nd < batch_size:
            j = idx[nd:] - self.n_demo
            parts.append(self._gather("agent", j // self.T, j % self.T, rng))
        out = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]} if len(parts) > 1 else parts[0]
        out["is_demo"] = np.arange(batch_size) < nd
        out["idx"] = idx
        # w_i = (N P(i))^-beta / max_j (N P(j))^-beta = (p_min / p_i)^beta  (p = leaf = priority^alpha)
        p = self.tree.leaves[idx]
        p_min = self.tree.leaves[: self.n_valid].min()
        out["weights"] = np.power(p_min / p, self.beta).astype(np.float32)
        self.samples += 1
        self.demo_drawn += nd
        self.drawn += batch_size
        return out

    def after_update(self, batch: dict, info: dict) -> None:
        def host(v):
            return (v.detach().cpu().numpy() if isinstance(v, torch.Tensor) else np.asarray(v)).astype(np.float64)

        if self.lambda_3 and "action_grad_sq" not in info:
            raise KeyError("PrioritisedReplay with lambda_3 > 0 needs info['action_grad_sq'] (|grad_a Q|^2 per sample, "
                           "NStepAgent computes it when its lambda_3 > 0)")
        g2 = host(info["action_grad_sq"]) if self.lambda_3 else 0.0
        p = self.priorities(host(info["td_error"]), batch["is_demo"], g2)
        self.max_priority = max(self.max_priority, float(p.max()))
        self.tree.update(batch["idx"], p**self.alpha)

    def stats(self) -> dict[str, float]:
        """Demo share of the batches drawn since the last call, and the current beta."""
        out = {"demo_share": self.demo_drawn / self.drawn if self.drawn else 0.0, "per_beta": self.beta}
        self.demo_drawn = self.drawn = 0
        return out

    # -- state ---------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"leaves": torch.from_numpy(self.tree.leaves.copy()), "max_priority": self.max_priority,
                "samples": self.samples}

    def load_state_dict(self, d: dict) -> None:
        leaves = d["leaves"].numpy()
        if leaves.shape[0] != self.tree.n:
            raise ValueError(f"prioritised replay of {leaves.shape[0]} transitions in the checkpoint, "
                             f"{self.tree.n} here: resume with the run's own demos and replay.capacity")
        self.tree.leaves[:] = leaves
        self.tree.rebuild()
        self.max_priority, self.samples = float(d["max_priority"]), int(d["samples"])


# ---------------------------------------------------------------------------------------------
# Agent with the n-step loss


class NStepAgent(Agent):
    """DDPG/TD3 agent whose critic loss adds ``lambda_n`` times the n-step TD loss and, when
    ``lambda_3 > 0``, reports ``|grad_a Q1(s_i, a_i)|^2`` per sample (``action_grad_sq``) for DDPGfD's
    priority. Three hooks of ``Agent.update``; the step itself is the core's."""

    lambda_n: float = 1.0
    lambda_3: float = 0.0

    def targets(self, b):
        """The 1-step target and ``yn = n_reward + n_discount * min_i Q'_i(s_{t+n'}, .)``, clipped alike, from one
        pass of the target networks over both bootstrap states."""
        if not (self.lambda_n and "n_reward" in b):
            return super().targets(b)
        B, g, clip = b["x2"].shape[0], self.cfg.gamma, self.cfg.clip_return
        q2 = self.target_q(torch.cat([b["x2"], self.inputs(b["n_next_obs"], b["goal"])]))
        return (td_target(b["reward"], q2[:, :B], g, clip),
                td_target(b["n_reward"], q2[:, B:], g, clip, discount=b["n_discount"]))

    def critic_terms(self, td, q, more):
        per_sample = super().critic_terms(td, q, more)
        for yn in more:  # the n-step target, when there is one
            per_sample = per_sample + self.lambda_n * (yn.unsqueeze(0) - q).pow(2).sum(0)
        return per_sample

    def critic_values(self, x, action, aux):
        if not self.lambda_3:
            return super().critic_values(x, action, aux)
        action = action.detach().requires_grad_(True)
        q = super().critic_values(x, action, aux)
        # grad_a Q1(s_i, a_i) of every row in one backward pass to the action input (no weight grads)
        (g,) = torch.autograd.grad(q[0].sum(), action, retain_graph=True)
        aux["action_grad_sq"] = g.pow(2).sum(-1)
        return q


# ---------------------------------------------------------------------------------------------
# Denormal weights

FLOAT32_TINY = float(np.finfo(np.float32).tiny)  # smallest normal float32, 1.18e-38


@torch.no_grad()
def flush_denormals_(tensors) -> int:
    """Set every float entry with ``0 < |x| < 1.18e-38`` (a float32 denormal) to 0, in place;
    returns how many were set.

    Why: the L2 terms (``agent.weight_decay``, ``extra.actor_l2``) enter Adam as gradient
    ``lambda_2 * w``. A weight of a dead ReLU unit gets no other gradient, so Adam shrinks it
    geometrically (once ``|lambda_2 w| << eps`` each step is about ``lr * lambda_2 * w / eps``)
    into the denormal range, where it stays; polyak copies it into the target nets. CPU matmuls on
    denormal operands are many times slower, so updates slowed down epoch after epoch (~14k
    denormal weights and Adam moments after 5 Push epochs, ~20 ms -> ~100 ms per update).
    Flushing them changes no computed value above 1e-38."""
    n = 0
    for t in tensors:
        if t.is_floating_point():
            bad = (t != 0) & (t.abs() < FLOAT32_TINY)
            k = int(bad.sum())
            if k:
                t.masked_fill_(bad, 0.0)
                n += k
    return n


def _agent_tensors(agent):
    """Parameters of the online and target nets and the Adam moments of both optimisers."""
    for net in (agent.actor, agent.critic, agent.actor_target, agent.critic_target):
        yield from net.parameters()
    for opt in (agent.actor_opt, agent.critic_opt):
        for st in opt.state.values():
            yield from (v for k, v in st.items() if k in ("exp_avg", "exp_avg_sq"))


# ---------------------------------------------------------------------------------------------
# The algorithm


def total_updates(cfg) -> int:
    """Gradient updates of the whole run: its epochs' cycles (``caher.schedule.cycle_sizes``) times theirs."""
    t = cfg.train
    return max(1, t.epochs * len(cycle_sizes(t)) * t.updates_per_cycle)


@register("ddpgfd")
class DDPGfD(OffPolicy):
    """``OffPolicy`` with :class:`NStepAgent`, :class:`PrioritisedReplay` and actor L2."""

    agent_cls = NStepAgent
    replay_cls = PrioritisedReplay
    chunked = False  # PER samples by the priorities the previous update just wrote

    def __init__(self, cfg, spec, reward_fn, device, demos=None):
        self.opts = parse_extra(cfg.extra, DEFAULTS, "ddpgfd")
        o = self.opts
        if o["n_step"] < 1:
            raise ValueError(f"extra.n_step={o['n_step']} must be >= 1 (1 = 1-step returns only)")
        if not 0.0 <= o["per_alpha"] <= 1.0 or not 0.0 <= o["per_beta0"] <= 1.0:
            raise ValueError("extra.per_alpha and extra.per_beta0 must lie in [0, 1]")
        if o["per_eps"] <= 0 or o["per_eps_demo"] < 0 or o["lambda_3"] < 0:
            raise ValueError("extra.per_eps must be > 0, extra.per_eps_demo and extra.lambda_3 >= 0")
        if cfg.caher.curiosity:
            raise ValueError("impl=ddpgfd samples by its own TD-error priorities: set caher.curiosity=false")
        super().__init__(cfg, spec, reward_fn, device, demos)
        self.agent.lambda_n, self.agent.lambda_3 = o["lambda_n"], o["lambda_3"]
        if o["actor_l2"]:
            self.agent.actor_opt = torch.optim.Adam(self.agent.actor.parameters(), lr=cfg.agent.lr_actor,
                                                    weight_decay=o["actor_l2"])

    @staticmethod
    def length_bound(cfg) -> str | None:
        """PER's beta reaches 1 at the run's last update (``per_beta_steps`` 0: :func:`total_updates`), so
        a run's length shapes every epoch of it (caher.algos.length_bound)."""
        if parse_extra(cfg.extra, DEFAULTS, "ddpgfd")["per_beta_steps"]:
            return None
        return "DDPGfD anneals PER's beta over the whole run's updates (extra.per_beta_steps=0)"

    def make_prioritiser(self):
        return None

    def make_replay(self, reward_fn):
        o, r = self.opts, self.cfg.replay
        return self.replay_cls(self.store, reward_fn, her=r.her, relabel_prob=r.relabel_prob,
                               lambda_h=self.cfg.caher.lambda_h, demo_store=self.demo_store,
                               gamma=self.cfg.agent.gamma, n_step=o["n_step"], alpha=o["per_alpha"],
                               beta0=o["per_beta0"], beta_steps=o["per_beta_steps"] or total_updates(self.cfg),
                               eps=o["per_eps"], eps_demo=o["per_eps_demo"], lambda_3=o["lambda_3"],
                               relabel_demos=self.cfg.demos.relabel)

    def train(self, n_updates: int) -> dict[str, float]:
        """The core's updates with CPU flush-to-zero on (see :func:`flush_denormals_`): arithmetic
        results below 1.18e-38 become 0 and denormal inputs count as 0. The switch is per thread,
        so the stored weights and Adam moments are also flushed once per cycle (what other intra-op
        threads or a checkpoint left behind). Restored to PyTorch's default (off) afterwards."""
        if n_updates <= 0 or not (self.opts["actor_l2"] or self.cfg.agent.weight_decay):
            return super().train(n_updates)
        flush_denormals_(_agent_tensors(self.agent))
        torch.set_flush_denormal(True)
        try:
            return super().train(n_updates)
        finally:
            torch.set_flush_denormal(False)

    def state_dict(self) -> dict:
        d = super().state_dict()
        d["per"] = self.replay.state_dict()
        return d

    def load_state_dict(self, d: dict) -> None:
        super().load_state_dict(d)
        self.replay.load_state_dict(d["per"])
