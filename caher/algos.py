"""What the trainer drives: an algorithm behind the :class:`Algorithm` protocol, and the registry that
picks one by ``cfg.impl``: the core off-policy learner here (agent + replay + demos + prioritiser), or a
baseline's few overrides from ``baselines/``.
"""

from __future__ import annotations

from typing import Iterator, Protocol

import numpy as np
import torch

from .agent import LOGGED, Agent
from .buffers import EpisodeStore, Replay, to_torch
from .config import Config
from .envs import EnvSpec


class Algorithm(Protocol):
    """One seed's learner as ``caher.trainer.Trainer`` drives it. Built as ``cls(cfg, spec, reward_fn, device,
    demos)``; :class:`OffPolicy`, ``baselines.ddpgfd.DDPGfD`` and ``baselines.gail.GAIL`` implement it."""

    updates: int  # gradient steps so far (logged as ``updates``)

    def collection_policy(self):
        """A picklable numpy snapshot of the policy (``caher.collect.NumpyPolicy``) that collection runs for
        whole episodes, in worker processes too; None: collection asks ``act`` at every step."""

    def act(self, obs: np.ndarray, ag: np.ndarray, goal: np.ndarray, explore: bool,
            rng: np.random.Generator | None = None) -> np.ndarray:
        """Actions for a batch of steps: deterministic, or exploring with ``rng``."""

    def observe(self, ep: dict[str, np.ndarray]) -> None:
        """Store a cycle's episodes (Algorithm 1, lines 17-18)."""

    def train(self, n_updates: int) -> dict[str, float]:
        """A cycle's updates (Algorithm 1, lines 20-26); the metrics to log as ``train/<key>``."""

    def end_epoch(self) -> dict[str, float]:
        """Once per epoch, after the cycles (Algorithm 1, line 27); the metrics to log."""

    def parameters(self) -> Iterator[torch.Tensor]:
        """Every network parameter (checked finite once per epoch)."""

    def state_dict(self) -> dict: ...

    def load_state_dict(self, d: dict) -> None: ...

    def policy_state(self) -> dict:
        """The deterministic policy in ``caher.policy``'s format (``policy.pt``)."""


class LossMeans:
    """The mean of each logged loss (``caher.agent.LOGGED``) over a cycle's updates that report it; a stacked
    update reports (K,) tensors, one entry per seed."""

    def __init__(self):
        self.sums: dict[str, torch.Tensor] = {}
        self.counts: dict[str, int] = {}

    def add(self, info: dict) -> None:
        for k in LOGGED:
            if k in info:
                self.sums[k] = self.sums.get(k, 0.0) + info[k]
                self.counts[k] = self.counts.get(k, 0) + 1

    def of_seed(self, j: int = 0) -> dict[str, float]:
        return {k: float(v.cpu().reshape(-1)[j]) / self.counts[k] for k, v in self.sums.items()}


def update_cycle(agent: Agent, steps, after=None) -> LossMeans:
    """A cycle's gradient steps (Algorithm 1, lines 20-26) and then its end (``Agent.end_cycle``), for one seed's
    agent or K seeds' stacked one (caher.stacked): ``steps`` yields (context, prepared batch); ``after(context,
    info)`` sees each step's info (prioritised replay learns from it). The mean of each logged loss."""
    means = LossMeans()
    for ctx, tb in steps:
        info = agent.update(tb)
        if after is not None:
            after(ctx, info)
        means.add(info)
    agent.end_cycle()
    return means


class OffPolicy:
    """TD3/DDPG + HER (+ demos, + curiosity, + lambda_h, + action loss), all by config switches.

    Hooks for the baselines (``baselines/``): ``agent_cls`` (e.g. a critic loss of its own),
    ``replay_cls`` and ``make_replay`` (a sampler of its own; the replay's ``tensor_keys``, ``added``,
    ``after_update`` and ``stats`` hooks), ``make_prioritiser``, ``chunked``, and ``state_dict``.
    """

    agent_cls = Agent
    replay_cls = Replay
    chunked = True  # draw a cycle's batches in one call (see ``batches``)
    learners = Agent.learners  # agent.learner values this class runs (check_learner)

    def __init__(self, cfg: Config, spec: EnvSpec, reward_fn, device: torch.device, demos: dict | None = None,
                 demo_store: EpisodeStore | None = None):
        """``demo_store``: the demos already stored, shared read-only between the seeds of one process
        (caher.trainer); built from ``demos`` when None."""
        self.cfg, self.spec, self.device = cfg, spec, device
        if type(self) is OffPolicy and cfg.extra:
            raise ValueError(f"impl=core takes no extra.* settings (got {', '.join(cfg.extra)}): "
                             "use an algo whose impl reads them (ddpgfd, gail) or drop them")
        self.rng = np.random.default_rng(cfg.seed + 12345)
        self.agent = self.make_agent(cfg, spec, device)
        self.store = EpisodeStore(spec, cfg.replay.capacity)
        self.demo_store = None
        if demos is not None:
            n = demos["action"].shape[0]
            if demo_store is None:
                demo_store = EpisodeStore(spec, n * spec.horizon)
                demo_store.add(demos)
            self.demo_store = demo_store
            self.agent.update_normalizers(demos)
        self.prioritiser = self.make_prioritiser()
        if self.prioritiser is not None and self.demo_store is not None:
            self.prioritiser.insert("demo", np.arange(self.demo_store.size), self.demo_store)
            if self.cfg.caher.fit_demos:
                self.prioritiser.refit({"demo": self.demo_store})
        self.replay = self.make_replay(reward_fn)

    def make_prioritiser(self):
        if not self.cfg.caher.curiosity:
            return None
        from .density import CuriosityPrioritiser

        c = self.cfg.caher
        return CuriosityPrioritiser(c.density_model, c.n_components, c.max_fit_trajectories, seed=self.cfg.seed,
                                    covariance=c.covariance, fit_on=None if c.fit_demos else ("agent",), ranking=c.ranking)

    def make_replay(self, reward_fn):
        r, c = self.cfg.replay, self.cfg.caher
        return self.replay_cls(self.store, reward_fn, her=r.her, relabel_prob=r.relabel_prob, lambda_h=c.lambda_h,
                               demo_store=self.demo_store, ratio=self.cfg.demos.ratio, prioritiser=self.prioritiser,
                               relabel_demos=self.cfg.demos.relabel)

    # -- the Algorithm protocol -----------------------------------------------------------------
    @property
    def updates(self) -> int:
        return self.agent.updates

    def parameters(self):
        return self.agent.parameters()

    def act(self, obs, ag, goal, explore: bool, rng: np.random.Generator | None = None):
        """The collection policy's actions (what training and evaluation run): deterministic, or with
        ``explore`` the exploration rule :func:`caher.collect.explore` drawing from ``rng`` (one
        generator per row, or one for all rows)."""
        if explore and rng is None:
            raise ValueError("OffPolicy.act(explore=True) needs rng: a generator, or one per row "
                             "(training uses caher.collect.explore_seed per episode)")
        return self.collection_policy()(obs, goal, rng if explore else None)

    def collection_policy(self):
        """A numpy snapshot of the actor, normalisers and exploration rule for the collector."""
        from .collect import NumpyPolicy

        return NumpyPolicy.from_agent(self.agent)

    def observe(self, ep: dict[str, np.ndarray]) -> None:
        slots = self.store.add(ep)
        self.agent.update_normalizers(ep)
        if self.prioritiser is not None:
            self.prioritiser.insert("agent", slots, self.store)
        self.replay.added(slots)

    @classmethod
    def make_agent(cls, cfg: Config, spec: EnvSpec, device) -> Agent:
        """The learner of a run of ``cfg``: its networks, optimisers and the actor's loss terms."""
        return cls.agent_cls(cfg.agent, spec, device, action_l2=cfg.actor.action_l2, seed=cfg.seed,
                             bc_weight=cfg.actor.bc_weight, bc_qfilter=cfg.actor.bc_qfilter)

    def batches(self, n_updates: int):
        """A cycle's ``n_updates`` batches as (numpy batch, prepared tensors). With ``chunked`` all are drawn in
        one vectorised call, moved to the device and normalised once (the normalisers only change in
        ``observe``); without it, each when asked for, after the update before it (prioritised replay)."""
        bs = self.cfg.agent.batch_size
        if not self.chunked:
            for _ in range(n_updates):
                batch = self.replay.sample(bs, self.rng)
                yield batch, self.agent.prepare(to_torch(batch, self.device, self.replay.tensor_keys))
            return
        chunk = self.replay.sample(bs, self.rng, n_batches=n_updates)
        tensors = self.agent.prepare(to_torch(chunk, self.device, self.replay.tensor_keys))
        for i in range(n_updates):
            sl = slice(i * bs, (i + 1) * bs)
            yield {k: v[sl] for k, v in chunk.items()}, {k: v[sl] for k, v in tensors.items()}

    def train(self, n_updates: int) -> dict[str, float]:
        """``n_updates`` gradient steps (Algorithm 1, lines 20-26), then the end of the cycle (``Agent.end_cycle``)."""
        if n_updates <= 0:
            return {}
        means = update_cycle(self.agent, self.batches(n_updates), self.replay.after_update)
        return {**means.of_seed(), **self.replay.stats()}

    def end_epoch(self) -> dict[str, float]:
        """Once per epoch: refit the density model (curiosity) on the stored trajectories."""
        if self.prioritiser is None:
            return {}
        return self.prioritiser.refit({"agent": self.store, "demo": self.demo_store})

    def state_dict(self) -> dict:
        d = {"agent": self.agent.state_dict(), "store": self.store.state_dict(), "rng": self.rng.bit_generator.state}
        if self.prioritiser is not None:
            d["prioritiser"] = self.prioritiser.state_dict()
        return d

    def load_state_dict(self, d: dict) -> None:
        self.agent.load_state_dict(d["agent"])
        self.store.load_state_dict(d["store"])
        self.rng.bit_generator.state = d["rng"]
        if self.prioritiser is not None and "prioritiser" in d:
            self.prioritiser.load_state_dict(d["prioritiser"], {"agent": self.store, "demo": self.demo_store})

    def policy_state(self) -> dict:
        return self.agent.policy_state()


# The registry: ``impl`` name -> the class that runs it. Classes join with ``@register(name)`` where they are
# defined (the core's OffPolicy below; baselines/ddpgfd.py and baselines/gail.py, imported by the app,
# experiments/train.py; a user's module named in ``plugins``, docs/usage.md). Each class says which
# ``agent.learner`` values it implements (its ``learners``), and :func:`check_learner` refuses any other.
IMPLS: dict[str, type] = {}


def register(name: str):
    """Class decorator: ``impl=name`` runs this class (an :class:`Algorithm`, with its ``learners``)."""
    def join(cls):
        if IMPLS.get(name, cls) is not cls:
            raise ValueError(f"impl={name!r} is registered twice ({IMPLS[name].__module__}, {cls.__module__}): "
                             "give your class another name")
        IMPLS[name] = cls
        return cls
    return join


register("core")(OffPolicy)


def load_plugins(modules) -> None:
    """Import the modules named in ``plugins`` (their classes join the registry as they are imported)."""
    import importlib

    for m in modules or ():
        try:
            importlib.import_module(m)
        except ImportError as e:
            raise ValueError(f"plugins: cannot import {m!r} ({e}): put its folder on PYTHONPATH (caher-sweep's "
                             "defs_dir is) or fix the name") from None


def impl_class(name: str):
    """The class of ``impl=name``; ``ValueError`` naming the valid ones for an unknown name."""
    if name not in IMPLS:
        raise ValueError(f"impl={name!r} is unknown: use one of {', '.join(IMPLS)}, or name the module whose class "
                         f"joins with @caher.algos.register({name!r}) in plugins=[...]")
    return IMPLS[name]


def length_bound(cfg: Config) -> str | None:
    """Why ``cfg``'s training depends on ``train.epochs`` itself (a schedule over the whole run), so that the run
    resumed or extended to more epochs, or its first epochs, are not a run of those epochs: the class's own
    ``length_bound(cfg)`` where it has one; None (the core's methods): epoch e is the same in a run of any length."""
    own = getattr(impl_class(cfg.impl), "length_bound", None)
    return own(cfg) if own else None


def check_learner(cfg: Config):
    """The class that runs ``cfg.impl`` (``plugins`` imported first), after the one learner rule: ``ValueError``
    (one line naming every valid impl/learner pair) unless ``cfg.agent.learner`` is one of its ``learners``."""
    load_plugins(cfg.plugins)
    cls = impl_class(cfg.impl)
    learner = getattr(cfg.agent.learner, "value", cfg.agent.learner)
    if learner not in cls.learners:
        valid = "; ".join(f"impl={k} with agent.learner={' or '.join(impl_class(k).learners)}" for k in IMPLS)
        raise ValueError(f"impl={cfg.impl} does not run agent.learner={learner}: valid are {valid}")
    return cls


def build(cfg: Config, spec: EnvSpec, reward_fn, device: torch.device, demos: dict | None = None, **shared) -> Algorithm:
    """The algorithm of ``cfg.impl``; ``shared``: what a seed shares with the others of its process (``OffPolicy``'s
    ``demo_store``)."""
    return check_learner(cfg)(cfg, spec, reward_fn, device, demos, **shared)
