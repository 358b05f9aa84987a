"""One TD3/DDPG update with switches; the losses are pure functions so tests hit them directly.

TD3 = twin critics (min of the target critics), target policy smoothing, delayed actor/target
updates. DDPG = one critic, no smoothing, actor every step. Both: obs/goal normalisation, TD
targets clipped to the return range [-1/(1-gamma), 0], optional action-L2 term in the actor loss.
"""

from __future__ import annotations

import copy

import numpy as np
import torch

from .config import AgentConfig, Learner
from .envs import EnvSpec
from .networks import Actor, Critics
from .normalizer import Normalizer, network_input
from .policy import policy_state


def smoothed_target_action(pi_next: torch.Tensor, noise_std: float, noise_clip: float, gen=None) -> torch.Tensor:
    """TD3 target policy smoothing: ``clip(pi'(s') + clip(N(0, std), -c, c), -1, 1)``."""
    if noise_std <= 0:
        return pi_next
    noise = torch.randn(pi_next.shape, generator=gen, device=pi_next.device) * noise_std
    return (pi_next + noise.clamp(-noise_clip, noise_clip)).clamp(-1.0, 1.0)


def td_target(reward: torch.Tensor, q_next: torch.Tensor, gamma: float, clip_return: bool = True) -> torch.Tensor:
    """``r + gamma * min_i Q'_i(s', a~)`` over the leading critic axis of ``q_next`` (n, B).

    With ``clip_return`` the target is clipped to [-1/(1-gamma), 0], the range of returns of
    rewards in [-1, 0].
    """
    y = reward + gamma * q_next.min(0).values
    if clip_return:
        y = y.clamp(-1.0 / (1.0 - gamma), 0.0)
    return y


def actor_loss(q_pi: torch.Tensor, pi: torch.Tensor, action_l2: float) -> torch.Tensor:
    """``-mean Q1(s, pi(s)) + lambda * mean(pi(s)^2)`` (eq. 17); gradient of the second term is
    ``2 * lambda * pi / numel``."""
    loss = -q_pi.mean()
    if action_l2:
        # eq. 17 as the HER code's action_l2: mean over the batch AND the 4 action dims = lambda/4 * ||pi||^2 per sample
        loss = loss + action_l2 * pi.pow(2).mean()
    return loss


def bc_loss(pi: torch.Tensor, a_demo: torch.Tensor, q_demo: torch.Tensor | None = None,
            q_pi: torch.Tensor | None = None) -> torch.Tensor:
    """Behaviour cloning on demo rows, ``mean_i ||pi(s_i) - a_i||^2 * 1[Q(s_i, a_i) > Q(s_i, pi(s_i))]``
    (Nair et al. 2018's Q-filter; no filter when ``q_demo`` is None). Not part of the paper's method."""
    sq = (pi - a_demo).pow(2).sum(-1)
    if q_demo is not None:
        sq = sq * (q_demo > q_pi).to(sq.dtype)
    return sq.mean()


def resolve_device(name: str) -> torch.device:
    name = getattr(name, "value", name)
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device=cuda but no CUDA device is available: use device=cpu or device=auto")
    return torch.device(name)


def _adam(params, lr, weight_decay=0.0):
    try:
        return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay, fused=True)
    except (RuntimeError, TypeError):
        return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay, foreach=True)


class Agent:
    """Networks, normalisers and optimisers of one off-policy actor-critic learner: TD3 or DDPG
    (``agent.learner``; anything else raises)."""

    learners = (Learner.td3.value, Learner.ddpg.value)  # what ``agent.learner`` may be (caher.algos.check_learner)

    def __init__(self, cfg: AgentConfig, spec: EnvSpec, device: torch.device, action_l2: float = 0.0, seed: int = 0,
                 bc_weight: float = 0.0, bc_qfilter: bool = True):
        self.cfg, self.spec, self.device = cfg, spec, device
        learner = Learner(cfg.learner).value
        if learner not in self.learners:
            raise ValueError(f"agent.learner={learner}: the off-policy agent runs agent.learner=td3 or ddpg "
                             "(ppo is GAIL's, impl=gail)")
        self.td3 = learner == Learner.td3.value
        self.action_l2 = action_l2
        self.bc_weight, self.bc_qfilter = bc_weight, bc_qfilter
        inp = spec.obs_dim + spec.goal_dim
        torch.manual_seed(seed)
        bf16 = cfg.precision == "bf16"
        self.actor = Actor(inp, spec.act_dim, cfg.hidden, cfg.layers, bf16=bf16).to(device)
        self.critic = Critics(inp, spec.act_dim, cfg.hidden, cfg.layers, n=2 if self.td3 else 1, bf16=bf16).to(device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = _adam(self.actor.parameters(), cfg.lr_actor)
        self.critic_opt = _adam(self.critic.parameters(), cfg.lr_critic, cfg.weight_decay)
        self.o_norm = Normalizer(spec.obs_dim, cfg.norm_eps, cfg.norm_clip)
        self.g_norm = Normalizer(spec.goal_dim, cfg.norm_eps, cfg.norm_clip)
        self.gen = torch.Generator(device=device)
        self.gen.manual_seed(seed)
        self.updates = 0

    # -- inputs ---------------------------------------------------------------------------------
    def update_normalizers(self, ep: dict[str, np.ndarray]) -> None:
        c = self.cfg.obs_clip
        self.o_norm.update(np.clip(ep["observation"], -c, c))
        # Relabelled goals are achieved goals, so both feed the goal statistics.
        self.g_norm.update(np.concatenate([ep["desired_goal"].reshape(-1, self.spec.goal_dim),
                                           ep["achieved_goal"].reshape(-1, self.spec.goal_dim)]))

    def inputs(self, obs: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Network input ``s||g`` by the one input rule, :func:`caher.normalizer.network_input`."""
        return network_input(obs, goal, self.o_norm.stats(obs), self.g_norm.stats(goal), self.cfg.obs_clip)

    # Acting is not here: training, evaluation and ``OffPolicy.act`` all run the numpy snapshot
    # :class:`caher.collect.NumpyPolicy` of this actor and its exploration rule (one rule, one place).

    # -- learning -------------------------------------------------------------------------------
    def prepare(self, b: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Add normalised network inputs ``x`` (s||g) and ``x2`` (s'||g) to a batch (or chunk)."""
        b = dict(b)
        b["x"], b["x2"] = self.inputs(b["obs"], b["goal"]), self.inputs(b["next_obs"], b["goal"])
        return b

    def critic_loss(self, b: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        """Squared TD error of every critic against the shared target. Subclasses add terms."""
        if "x" not in b:
            b = self.prepare(b)
        x, x2 = b["x"], b["x2"]
        with torch.no_grad():
            a2 = self.actor_target(x2)
            if self.td3:
                a2 = smoothed_target_action(a2, self.cfg.target_noise, self.cfg.target_noise_clip, self.gen)
            y = td_target(b["reward"], self.critic_target(x2, a2), self.cfg.gamma, self.cfg.clip_return)
        q = self.critic(x, b["action"])
        td = y.unsqueeze(0) - q
        w = b.get("weights")
        per_sample = td.pow(2).sum(0)  # sum over critics: each critic fits y
        loss = (per_sample * w).mean() if w is not None else per_sample.mean()
        return loss, {"q": q[0].detach(), "td_error": td[0].detach(), "x": x}

    def update(self, b: dict[str, torch.Tensor]) -> dict:
        """One gradient step of the critics, and of the actor and targets every ``policy_delay``."""
        loss_c, aux = self.critic_loss(b)
        self.critic_opt.zero_grad(set_to_none=True)
        loss_c.backward()
        self.critic_opt.step()
        self.updates += 1
        info = {"critic_loss": loss_c.detach(), "q_mean": aux["q"].mean(), "td_error": aux["td_error"]}
        if not self.td3 or self.updates % self.cfg.policy_delay == 0:
            x = aux["x"]
            pi = self.actor(x)
            # Frozen critic: backward then computes action gradients only, not critic weight grads.
            self.critic.requires_grad_(False)
            q_pi = self.critic.q1(x, pi)
            loss_a = actor_loss(q_pi, pi, self.action_l2)
            if self.bc_weight and "is_demo" in b and bool(b["is_demo"].any()):
                d = b["is_demo"]
                q_demo = self.critic.q1(x[d], b["action"][d]).detach() if self.bc_qfilter else None
                loss_bc = bc_loss(pi[d], b["action"][d], q_demo, q_pi[d].detach())
                loss_a = loss_a + self.bc_weight * loss_bc
                info["bc_loss"] = loss_bc.detach()
            self.actor_opt.zero_grad(set_to_none=True)
            loss_a.backward()
            self.critic.requires_grad_(True)
            self.actor_opt.step()
            if self.cfg.target_update == "delayed":  # Algorithm 1, line 26
                self.soft_update()
            info["actor_loss"] = loss_a.detach()
        return info

    def end_cycle(self) -> None:
        """After a cycle's updates: the polyak step of ``agent.target_update=cycle`` (the HER code's
        ``update_target_net`` after each cycle's batches); nothing for ``delayed``."""
        if self.cfg.target_update == "cycle":
            self.soft_update()

    @torch.no_grad()
    def soft_update(self) -> None:
        tau = self.cfg.tau
        for online, target in ((self.actor, self.actor_target), (self.critic, self.critic_target)):
            tp, op = list(target.parameters()), list(online.parameters())
            torch._foreach_lerp_(tp, op, tau)

    # -- state ----------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {
            "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(), "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
            "o_norm": self.o_norm.state_dict(), "g_norm": self.g_norm.state_dict(),
            "gen": self.gen.get_state(), "updates": self.updates,
        }

    def load_state_dict(self, d: dict) -> None:
        for k in ("actor", "critic", "actor_target", "critic_target", "actor_opt", "critic_opt"):
            getattr(self, k).load_state_dict(d[k])
        self.o_norm.load_state_dict(d["o_norm"])
        self.g_norm.load_state_dict(d["g_norm"])
        self.gen.set_state(d["gen"])
        self.updates = int(d["updates"])

    def policy_state(self) -> dict:
        """What ``caher.policy.load`` needs: actor weights, normaliser statistics, shapes."""
        return policy_state(self.actor, self.o_norm, self.g_norm, self.cfg, self.spec)
