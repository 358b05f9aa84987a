"""Episode storage and the one sampling interface every algorithm uses.

``EpisodeStore`` keeps whole fixed-length episodes (a ring, capacity counted in transitions).
``sample_transitions`` draws (episode, step) pairs - uniformly or by per-episode probabilities -
and applies HER. ``Replay`` mixes the agent store and an optional demo store at an exact ratio.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import torch

from .envs import EnvSpec
from .her import future_indices, hindsight_rewards, relabel_goals


class EpisodeStore:
    """Ring buffer of episodes: ``obs``/``ag`` (E, T+1, .), ``g`` (E, T, goal_dim), ``act`` (E, T, .)."""

    def __init__(self, spec: EnvSpec, capacity_transitions: int):
        self.spec = spec
        self.T = spec.horizon
        self.max_episodes = max(1, capacity_transitions // self.T)
        E, T = self.max_episodes, self.T
        self.obs = np.zeros((E, T + 1, spec.obs_dim), np.float32)
        self.ag = np.zeros((E, T + 1, spec.goal_dim), np.float32)
        self.g = np.zeros((E, T, spec.goal_dim), np.float32)
        self.act = np.zeros((E, T, spec.act_dim), np.float32)
        self.size = 0  # episodes stored
        self.next = 0  # ring position
        self.added = 0  # episodes ever added

    def add(self, ep: dict[str, np.ndarray]) -> np.ndarray:
        """Store episodes (dict as returned by ``EpisodeBatch.rollout``); returns their slots."""
        k = ep["action"].shape[0]
        idx = (self.next + np.arange(k)) % self.max_episodes
        self.obs[idx] = ep["observation"]
        self.ag[idx] = ep["achieved_goal"]
        self.g[idx] = ep["desired_goal"][:, : self.T]
        self.act[idx] = ep["action"]
        self.next = int((self.next + k) % self.max_episodes)
        self.size = int(min(self.size + k, self.max_episodes))
        self.added += k
        return idx

    @property
    def transitions(self) -> int:
        return self.size * self.T

    def state_dict(self) -> dict:
        n = self.size
        return {
            "obs": torch.from_numpy(self.obs[:n].copy()),
            "ag": torch.from_numpy(self.ag[:n].copy()),
            "g": torch.from_numpy(self.g[:n].copy()),
            "act": torch.from_numpy(self.act[:n].copy()),
            "size": self.size,
            "next": self.next,
            "added": self.added,
        }

    def load_state_dict(self, d: dict) -> None:
        n = int(d["size"])
        for name in ("obs", "ag", "g", "act"):
            getattr(self, name)[:n] = d[name].numpy()
        self.size, self.next, self.added = n, int(d["next"]), int(d["added"])


def sample_transitions(
    store: EpisodeStore,
    n: int,
    rng: np.random.Generator,
    reward_fn,
    her: bool = True,
    relabel_prob: float = 0.8,
    lambda_h: float = 1.0,
    episode_probs: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Draw ``n`` transitions: episode uniformly or by ``episode_probs``, step uniformly, then HER
    (see ``gather_transitions``)."""
    if episode_probs is None:
        ep = rng.integers(0, store.size, n)
    else:
        ep = rng.choice(store.size, size=n, p=episode_probs)
    t = rng.integers(0, store.T, n)
    return gather_transitions(store, ep, t, rng, reward_fn, her, relabel_prob, lambda_h)


def gather_transitions(store: EpisodeStore, ep: np.ndarray, t: np.ndarray, rng: np.random.Generator, reward_fn,
                       her: bool = True, relabel_prob: float = 0.8, lambda_h: float = 1.0) -> dict[str, np.ndarray]:
    """The transitions at (episode ``ep``, step ``t``), HER-relabelled with ``relabel_prob``.

    Returned arrays: ``obs``, ``goal``, ``action``, ``reward``, ``next_obs``, ``relabelled`` (bool),
    ``ep`` and ``t`` (where each came from).
    """
    goal = store.g[ep, t]
    if her:
        mask, ft = future_indices(rng, t, store.T, relabel_prob)
        goal = relabel_goals(goal, store.ag[ep, ft], mask)
    else:
        mask = np.zeros(len(ep), bool)
    reward = hindsight_rewards(reward_fn, store.ag[ep, t + 1], goal, mask, lambda_h)
    return {
        "obs": store.obs[ep, t],
        "goal": goal,
        "action": store.act[ep, t],
        "reward": reward,
        "next_obs": store.obs[ep, t + 1],
        "relabelled": mask,
        "ep": ep,
        "t": t,
    }


def parse_ratio(ratio: str) -> Fraction:
    """``"d:a"`` -> the demo share d/(d+a) of each batch. ``"1:0"`` is demos only."""
    try:
        d, a = (int(x) for x in str(ratio).split(":"))
    except ValueError:
        raise ValueError(f"demos.ratio={ratio!r} is not of the form 'demo:agent' with whole numbers, "
                         "e.g. demos.ratio=1:1") from None
    if d < 0 or a < 0:
        raise ValueError(f"demos.ratio={ratio!r} has a negative part: use non-negative parts, e.g. demos.ratio=1:1")
    if d + a == 0:
        raise ValueError(f"demos.ratio={ratio!r} gives a batch no rows: at least one part must be positive, "
                         "e.g. demos.ratio=1:1 (or 0:1 for agent data only)")
    return Fraction(d, d + a)


def split_batch(batch_size: int, ratio: str) -> tuple[int, int]:
    """Exact (demo, agent) counts per batch for a ``"d:a"`` ratio (demo count rounded down)."""
    share = parse_ratio(ratio)
    n_demo = int(batch_size * share)
    return n_demo, batch_size - n_demo


class Replay:
    """Agent store R plus optional demo store D behind one ``sample(batch_size)``.

    Each batch holds exactly ``split_batch(batch_size, ratio)`` demo/agent transitions (demo
    transitions first, marked by ``is_demo``): the demo:agent ratio (the paper's 1:1) fixes how
    much each part is sampled. Both are relabelled by the same HER rule. Within a part, episodes
    are drawn by ``prioritiser.probs(part)`` when set: for curiosity, the part's trajectories'
    ranks in ONE ranking over R u D (eq. 9-10), renormalised within the part (caher.density).
    """

    # Batch keys the agent's update reads, moved to the device by ``to_torch`` (the others, e.g.
    # ``ep``/``t``/``relabelled``, stay on the host); a sampler that adds fields extends it.
    tensor_keys: tuple[str, ...] = ("obs", "goal", "action", "reward", "next_obs", "is_demo")

    def __init__(self, store: EpisodeStore, reward_fn, *, her=True, relabel_prob=0.8, lambda_h=1.0,
                 demo_store: EpisodeStore | None = None, ratio: str | None = "1:1", prioritiser=None,
                 relabel_demos: bool = True):
        """``ratio=None``: no fixed demo:agent split, for a subclass whose ``sample`` draws both stores
        by its own rule (prioritised replay)."""
        self.store, self.demo_store = store, demo_store
        self.reward_fn = reward_fn
        self.her, self.relabel_prob, self.lambda_h = her, relabel_prob, lambda_h
        self.ratio = ratio
        self.prioritiser = prioritiser
        self.relabel_demos = relabel_demos
        if demo_store is not None and ratio is not None:
            parse_ratio(ratio)

    def _sample(self, store, n, rng, which):
        probs = self.prioritiser.probs(which) if self.prioritiser is not None else None
        return sample_transitions(store, n, rng, self.reward_fn, self.her_for(which), self.relabel_prob, self.lambda_h, probs)

    def her_for(self, which: str) -> bool:
        """Whether transitions of store ``which`` ("agent" or "demo") are relabelled."""
        return self.her and (which != "demo" or self.relabel_demos)

    def sample(self, batch_size: int, rng: np.random.Generator, n_batches: int = 1) -> dict[str, np.ndarray]:
        """``n_batches`` consecutive batches of ``batch_size`` in one call (one vectorised draw);
        every batch slice ``[i*batch_size:(i+1)*batch_size]`` has the exact demo:agent split."""
        total = batch_size * n_batches
        if self.demo_store is None or self.demo_store.size == 0:
            b = self._sample(self.store, total, rng, "agent")
            b["is_demo"] = np.zeros(total, bool)
            return b
        n_demo, n_agent = split_batch(batch_size, self.ratio)
        if self.store.size == 0:
            n_demo, n_agent = batch_size, 0
        parts = []
        if n_demo:
            parts.append(self._sample(self.demo_store, n_demo * n_batches, rng, "demo"))
        if n_agent:
            parts.append(self._sample(self.store, n_agent * n_batches, rng, "agent"))
        out = {}
        for k in parts[0]:
            blocks = [p[k].reshape(n_batches, -1, *p[k].shape[1:]) for p in parts]
            out[k] = np.concatenate(blocks, axis=1).reshape(total, *parts[0][k].shape[1:])
        out["is_demo"] = np.tile(np.arange(batch_size) < n_demo, n_batches)
        return out

    def added(self, slots: np.ndarray) -> None:
        """Hook called after new agent episodes were stored in ``slots``; no-op here (prioritised
        replay gives their transitions the largest priority)."""

    def after_update(self, batch: dict, info: dict) -> None:
        """Hook for samplers that learn from the update (prioritised replay); no-op here."""

    def stats(self) -> dict[str, float]:
        """Sampler metrics logged with the training losses (none here)."""
        return {}


def to_torch(batch: dict[str, np.ndarray], device: torch.device,
             keys: tuple[str, ...] = Replay.tensor_keys) -> dict[str, torch.Tensor]:
    """The ``keys`` of a sampled batch as tensors on ``device`` (the sampler's ``tensor_keys``)."""
    return {k: torch.as_tensor(batch[k], device=device) for k in keys}
