"""Episode collection with whole episodes run inside worker processes.

Stepping envs in other processes one step at a time (Gymnasium's ``AsyncVectorEnv``) costs a
round trip per step; here each worker gets the policy once per rollout, runs its envs' whole
episodes itself and returns the arrays: one round trip per cycle. The policy travels as plain
numpy weights (:class:`NumpyPolicy`); exploration noise comes from per-episode generators
(:func:`explore_seed`), so a run's trajectories do not depend on how episodes are spread over
processes (``train.vector_env=inline`` gives exactly the same arrays, tested).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
from dataclasses import dataclass

import numpy as np

from .envs import EnvSpec, EpisodeBatch, make_env
from .normalizer import network_input


def explore_seed(seed: int, episode: int) -> list[int]:
    """Seed of the exploration-noise generator of training episode ``episode``."""
    return [int(seed), int(episode), 7]


def explore(a: np.ndarray, rngs, expl_noise: float, random_eps: float) -> np.ndarray:
    """The exploration rule of training, the only one: Algorithm 1, line 12's ``a + N(0, sigma)``
    (``sigma = expl_noise``, clipped to [-1, 1]) and the HER code's uniformly random action with
    probability ``random_eps``. Row ``i`` of the deterministic actions ``a`` draws from its own
    generator ``rngs[i]``, always in this order: ``standard_normal(act_dim)``, ``uniform(-1, 1,
    act_dim)``, ``random()`` (the coin); so an episode's noise does not depend on the rows beside it.
    One generator instead of a list serves every row, in row order."""
    if isinstance(rngs, np.random.Generator):
        rngs = [rngs] * a.shape[0]
    out = np.empty_like(a)
    for i, r in enumerate(rngs):
        noisy = np.clip(a[i] + expl_noise * r.standard_normal(a.shape[1]), -1.0, 1.0)
        rand = r.uniform(-1.0, 1.0, a.shape[1])
        out[i] = rand if r.random() < random_eps else noisy
    return out


@dataclass
class NumpyPolicy:
    """The deterministic tanh actor with its input normalisation, plus the exploration rule; what
    training collects and evaluates with, and what ``OffPolicy.act`` runs.

    Computed in float64 and rounded to float32, so the same weights give the same actions in any
    process whatever BLAS kernel a batch size selects.
    """

    weights: list[tuple[np.ndarray, np.ndarray]]  # (in, out) matrices and biases, hidden layers then output
    o_mean: np.ndarray
    o_std: np.ndarray
    g_mean: np.ndarray
    g_std: np.ndarray
    norm_clip: float
    obs_clip: float
    expl_noise: float = 0.0
    random_eps: float = 0.0

    @staticmethod
    def from_agent(agent) -> NumpyPolicy:
        """Snapshot of an :class:`caher.agent.Agent`'s actor and normalisers (CPU copies)."""
        lin = [m for m in agent.actor.net if hasattr(m, "weight")]
        w = [(m.weight.detach().cpu().double().numpy().T.copy(), m.bias.detach().cpu().double().numpy().copy()) for m in lin]
        c = agent.cfg
        return NumpyPolicy(w, agent.o_norm.mean.astype(np.float64), agent.o_norm.std.astype(np.float64),
                           agent.g_norm.mean.astype(np.float64), agent.g_norm.std.astype(np.float64),
                           float(c.norm_clip), float(c.obs_clip), float(c.expl_noise), float(c.random_eps))

    def deterministic(self, obs: np.ndarray, goal: np.ndarray) -> np.ndarray:
        h = network_input(obs, goal, (self.o_mean, self.o_std, self.norm_clip), (self.g_mean, self.g_std, self.norm_clip),
                          self.obs_clip)
        for W, b in self.weights[:-1]:
            h = np.maximum(h @ W + b, 0.0)
        W, b = self.weights[-1]
        return np.tanh(h @ W + b).astype(np.float32)

    def __call__(self, obs: np.ndarray, goal: np.ndarray, rngs=None) -> np.ndarray:
        """Actions for a batch; with ``rngs`` (one generator per row, or one for all) the exploration
        rule :func:`explore`."""
        a = self.deterministic(obs, goal)
        return a if rngs is None else explore(a, rngs, self.expl_noise, self.random_eps)


@dataclass
class StackedNumpyPolicy:
    """The collection policies of K seeds as one: row ``i`` of a batch is acted on by seed
    ``owner[i]``'s actor and normalisers, and explores from its own generator, so each row gets
    exactly what that seed's :class:`NumpyPolicy` would give it (tests/test_stacked.py). One
    batched matmul per layer and step serves every seed: the rows are grouped by seed into a
    zero-padded (seeds, rows, in) block."""

    weights: list[tuple[np.ndarray, np.ndarray]]  # (S, in, out) float64 matrices and (S, out) biases
    o_mean: np.ndarray  # (S, obs_dim) float64, and so on
    o_std: np.ndarray
    g_mean: np.ndarray
    g_std: np.ndarray
    norm_clip: float
    obs_clip: float
    expl_noise: float
    random_eps: float
    owner: np.ndarray  # (rows,) seed index of each row

    def for_rows(self, idx) -> StackedNumpyPolicy:
        """The policy of rows ``idx`` alone, with only the seeds they use (what a worker is sent)."""
        own = self.owner[np.asarray(idx)]
        used = np.unique(own)
        return StackedNumpyPolicy([(W[used], b[used]) for W, b in self.weights], self.o_mean[used], self.o_std[used],
                                  self.g_mean[used], self.g_std[used], self.norm_clip, self.obs_clip, self.expl_noise,
                                  self.random_eps, np.searchsorted(used, own))

    def deterministic(self, obs: np.ndarray, goal: np.ndarray) -> np.ndarray:
        own = self.owner
        if len(own) != len(obs):
            raise ValueError(f"a stacked policy for {len(own)} rows got {len(obs)}")
        # per-row statistics: the same elementwise rule as NumpyPolicy.deterministic
        h = network_input(obs, goal, (self.o_mean[own], self.o_std[own], self.norm_clip),
                          (self.g_mean[own], self.g_std[own], self.norm_clip), self.obs_clip)
        order = np.argsort(own, kind="stable")
        counts = np.bincount(own, minlength=len(self.o_mean))
        pos = np.empty(len(own), np.int64)
        pos[order] = np.arange(len(own)) - np.repeat(np.cumsum(counts) - counts, counts)
        x = np.zeros((len(counts), int(counts.max()), h.shape[1]))
        x[own, pos] = h
        for W, b in self.weights[:-1]:
            x = np.maximum(x @ W + b[:, None, :], 0.0)
        W, b = self.weights[-1]
        return np.tanh(x @ W + b[:, None, :])[own, pos].astype(np.float32)

    def __call__(self, obs: np.ndarray, goal: np.ndarray, rngs=None) -> np.ndarray:
        a = self.deterministic(obs, goal)
        return a if rngs is None else explore(a, rngs, self.expl_noise, self.random_eps)


_CONTROLLER = None


def _one_blas_thread():
    """Context limiting numpy's BLAS to one thread: the policy's matmuls are tiny, and idle
    OpenBLAS threads spin-wait on the cores the physics and the updates need."""
    global _CONTROLLER
    from threadpoolctl import ThreadpoolController

    if _CONTROLLER is None:
        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.limit(limits=1, user_api="blas")


def run_episodes(batch: EpisodeBatch, policy: NumpyPolicy, seeds, explore_seeds=None, record: bool = False) -> dict:
    """One episode per seed on ``batch`` (lock step); exploring when ``explore_seeds`` are given."""
    rngs = None if explore_seeds is None else [np.random.default_rng(s) for s in explore_seeds]
    with _one_blas_thread():
        return batch.rollout(lambda o, ag, g: policy(o, g, rngs), list(seeds), record=record)


def _worker(conn, env_id: str, n: int, max_episode_steps: int | None, inherited=()) -> None:
    # Close the parent's ends of every pipe this fork inherited, so that when the parent dies
    # (even by SIGKILL) recv() below sees EOF and the worker exits instead of lingering.
    for c in inherited:
        c.close()
    # A stop signal to the whole process group (Ctrl-C, SLURM preemption) is the trainer's to handle:
    # it finishes the current cycle with these workers, then closes them.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    batch = EpisodeBatch(env_id, n, max_episode_steps)
    conn.send(("ready", None))
    while True:
        try:
            msg = conn.recv()
        except EOFError:  # the parent is gone
            break
        if msg is None:
            break
        try:
            conn.send(("ok", run_episodes(batch, *msg)))
        except Exception as e:  # reported to the parent, which raises it
            conn.send(("error", f"{type(e).__name__}: {e}"))
    batch.close()


# Worker processes do tiny matmuls and physics: one BLAS/OpenMP thread each (for spawn).
_SINGLE_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}


class ProcessEpisodeBatch:
    """``workers`` processes, each with its own envs, running whole episodes of a :class:`NumpyPolicy`.

    ``rollout`` splits the seeds into contiguous chunks, one per worker, and returns the arrays in
    seed order, exactly as :func:`run_episodes` on one :class:`EpisodeBatch` would.
    """

    def __init__(self, env_id: str, n: int, max_episode_steps: int | None = None, workers: int | None = None):
        self.workers = max(1, min(n, workers or os.cpu_count() or 1))
        self.n = n
        per = -(-n // self.workers)
        # fork: instant start and no re-import of the caller's main module (spawn would need an
        # `if __name__ == "__main__"` guard in every script). Workers never call torch, so the
        # parent's OpenMP pool is not touched after the fork.
        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        self.conns, self.procs = [], []
        saved = {k: os.environ.get(k) for k in _SINGLE_THREAD}
        os.environ.update(_SINGLE_THREAD)
        try:
            for _ in range(self.workers):
                parent, child = ctx.Pipe()
                inherited = [*self.conns, parent] if ctx.get_start_method() == "fork" else []
                p = ctx.Process(target=_worker, args=(child, env_id, per, max_episode_steps, inherited), daemon=True)
                p.start()
                child.close()
                self.conns.append(parent)
                self.procs.append(p)
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        for c in self.conns:
            self._recv(c)
        probe = make_env(env_id, max_episode_steps)
        self.spec = EnvSpec.of(probe)
        probe.close()

    def _recv(self, conn):
        try:
            status, payload = conn.recv()
        except EOFError:
            raise RuntimeError("an episode worker process died: "
                               "rerun with train.vector_env=inline to see its error") from None
        if status == "error":
            raise RuntimeError(f"episode worker failed: {payload}")
        return payload

    def rollout(self, policy: NumpyPolicy, seeds, explore_seeds=None, record: bool = False) -> dict:
        k = len(seeds)
        if not 0 < k <= self.n:
            raise ValueError(f"{k} seeds for a batch of {self.n} envs")
        chunks = [c for c in np.array_split(np.arange(k), min(self.workers, k)) if len(c)]
        for conn, idx in zip(self.conns, chunks):
            ex = None if explore_seeds is None else [explore_seeds[i] for i in idx]
            pol = policy.for_rows(idx) if hasattr(policy, "for_rows") else policy  # a stacked policy: its rows' seeds
            conn.send((pol, [int(seeds[i]) for i in idx], ex, record))
        parts = [self._recv(conn) for conn, _ in zip(self.conns, chunks)]
        return {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}

    def close(self) -> None:
        for c in self.conns:
            try:
                c.send(None)
            except (BrokenPipeError, OSError):
                pass
        for p in self.procs:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
        self.conns, self.procs = [], []
