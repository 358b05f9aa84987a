"""K seeds of one config trained together in one process (``train.seeds_per_process=K``, docs/stacked.md).

One 3x256 network is too small to fill a core's matrix units or a GPU; K of them side by side are not.
The K seeds' actors are one :class:`caher.networks.StackedActor` and their 2K critics one
:class:`caher.networks.StackedCritics`, so one batched TD3 step (one optimiser step per network) updates
all K. Everything else stays per seed, as in a run of that seed alone: each seed is a full
:class:`caher.algos.OffPolicy` (replay buffer, normalisers, curiosity prioritiser and density model,
sampling generator, target-smoothing generator) and a :class:`caher.trainer.SeedRun` (run dir, status
file, checkpoint, policy file, MLflow run, progress). Demos are loaded once and their store is shared
read-only. The stacked weights and Adam moments are copied into each seed's own ``Agent`` before its
checkpoint and policy are written, so every seed dir holds a single-seed run's files.

The update is each seed's update, batched: its own batches (its replay, its generator), the min of its
twin targets with its own smoothing noise, its clipped TD target, its actor loss with eq. 17's action
term, its Adam moments (Adam and polyak are elementwise). The loss of the step is the sum of the seeds'
losses, so each seed's gradient is that of its own loss.
"""

from __future__ import annotations

import copy
import glob
import json
import logging
from pathlib import Path

import numpy as np
import torch

from . import checkpoint
from .agent import Agent, _adam, actor_loss, bc_loss, td_target
from .algos import OffPolicy
from .buffers import to_torch
from .collect import ProcessEpisodeBatch, StackedNumpyPolicy, explore_seed, run_episodes
from .config import Config
from .envs import EpisodeBatch, episode_batch, resolve_vector_mode
from .identity import CHECKPOINT_FILE, CONFIG_FILE, JOB_FILE, resumable
from .networks import StackedActor, StackedCritics
from .trainer import (Divergence, Progress, SeedRun, Stopwatch, StopSignal, eval_seed, guard_finite,
                      load_demos, outcome, process_setup, train_seed)

log = logging.getLogger("caher")


# -- configuration and run dirs ------------------------------------------------------------------------
def check_seeds_per_process(cfg: Config) -> None:
    """``ValueError`` in one line naming the fix for a ``train.seeds_per_process`` that cannot run."""
    k = cfg.train.seeds_per_process
    if k < 1:
        raise ValueError(f"train.seeds_per_process={k} must be at least 1: use 1 (one seed per process) or the "
                         "number of seeds to train together, e.g. train.seeds_per_process=3")
    if k > 1 and cfg.impl != "core":
        raise ValueError(f"train.seeds_per_process={k} is not supported by impl={cfg.impl} (algo={cfg.algo}): "
                         "use train.seeds_per_process=1 (only impl=core algos stack seeds)")


def seed_dir(run_dir: str | Path, seed: int) -> Path:
    """Seed ``seed``'s run dir in a K-seed job: ``run_dir`` with ``{seed}`` formatted, else ``run_dir/s<seed>``."""
    s = str(run_dir)
    return Path(s.replace("{seed}", str(seed))) if "{seed}" in s else Path(s) / f"s{seed}"


def seed_config(cfg: Config, seed: int) -> Config:
    """The job's config as seed ``seed``'s own: only ``seed`` (and a given MLflow run name) differ."""
    c = copy.deepcopy(cfg)
    c.seed = seed
    if cfg.mlflow.run_name:
        c.mlflow.run_name = f"{cfg.mlflow.run_name}-s{seed}"
    return c


def find_job(resume: str) -> dict | None:
    """The K-seed job that ``resume`` names ({"run_dir", "seeds"}), or None for a single-seed run dir.
    ``resume`` may be the job's run dir as given at its start (``run_dir/s<seed>`` layout or a ``{seed}``
    template) or any one of its seed dirs."""
    p = Path(resume)
    if "{seed}" not in resume and (p / CONFIG_FILE).is_file():
        if not (p / JOB_FILE).is_file():
            return None  # a single-seed run
        job = json.loads((p / JOB_FILE).read_text())
        return {"run_dir": job["run_dir"], "seeds": [int(s) for s in job["seeds"]]}
    pattern = resume.replace("{seed}", "*") if "{seed}" in resume else str(p / "s*")
    dirs = sorted(Path(d) for d in glob.glob(glob.escape(pattern).replace(glob.escape("*"), "*")))
    jobs = {}
    for d in dirs:
        if (d / JOB_FILE).is_file():
            job = json.loads((d / JOB_FILE).read_text())
            jobs[tuple(int(s) for s in job["seeds"])] = job
    if not jobs:
        raise FileNotFoundError(f"resume={resume}: no {CONFIG_FILE} there and no seed dirs of a K-seed job "
                                f"(<seed dir>/{JOB_FILE}): pass the run dir of an earlier caher-train run")
    if len(jobs) > 1:
        raise ValueError(f"resume={resume} holds {len(jobs)} K-seed jobs (seeds {'; '.join(map(str, jobs))}): "
                         "pass one seed dir of the job to resume")
    seeds = list(next(iter(jobs)))
    return {"run_dir": resume, "seeds": seeds}


# -- the stacked learner ---------------------------------------------------------------------------------
def _to_part(t: torch.Tensor, actor: bool) -> torch.Tensor:
    """A seed's own tensor in its stacked part's shape: an ``nn.Linear`` weight (out, in) becomes (1, in, out)."""
    if not actor:
        return t
    return t.t().unsqueeze(0) if t.dim() == 2 else t.view(1, 1, -1)


def _from_part(p: torch.Tensor, shape: torch.Size, actor: bool) -> torch.Tensor:
    out = p[0].t() if actor and len(shape) == 2 else p.reshape(shape)
    return torch.clone(out, memory_format=torch.contiguous_format)


def _stacked_params(mod) -> list:
    from .networks import StackedParam

    return [m for m in mod.modules() if isinstance(m, StackedParam)]


class StackedAgent:
    """The networks and optimisers of K seeds' ``caher.agent.Agent`` s, stacked; ``update`` is one TD3/DDPG
    step of all K (caher.agent.Agent.update, batched). ``pull`` copies the seeds' agents in (at start and
    after a restore), ``push`` copies the stacked state back (before checkpoints and policy files).

    ``bf16`` (``agent.precision=bf16``): ``bf16_mode="cast"`` casts the online networks' hidden weights to
    bfloat16 once per step (the cast is in the graph, so gradients reach the float32 masters) and keeps
    bfloat16 copies of the target networks, refreshed after each polyak step; ``"autocast"`` runs the
    hidden layers under autocast as the single-seed networks do (every weight cast at every use)."""

    def __init__(self, agents: list, bf16_mode: str = "cast"):
        a0 = agents[0]
        self.agents, self.k = agents, len(agents)
        self.cfg, self.spec, self.device, self.td3 = a0.cfg, a0.spec, a0.device, a0.td3
        self.action_l2, self.bc_weight, self.bc_qfilter = a0.action_l2, a0.bc_weight, a0.bc_qfilter
        self.bf16 = self.cfg.precision == "bf16"
        if bf16_mode not in ("cast", "autocast"):
            raise ValueError(f"bf16_mode={bf16_mode!r}: use cast or autocast")
        self.bf16_mode = bf16_mode
        auto = self.bf16 and bf16_mode == "autocast"
        self.cast = self.bf16 and bf16_mode == "cast"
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

    def parameters(self):
        for m in (self.actor, self.critic, self.actor_target, self.critic_target):
            yield from m.parameters()

    # -- bf16 copies ------------------------------------------------------------------------------------
    def _hidden(self, layers, grad: bool = True):
        """The hidden layers' (weight, bias) pairs in the step's dtype: bfloat16 casts (one per tensor per
        step) when ``cast``, else the parameters themselves (None)."""
        if not self.cast:
            return None
        if grad:
            return [(w.to(torch.bfloat16), b.to(torch.bfloat16)) for w, b in layers]
        with torch.no_grad():
            return [(w.to(torch.bfloat16), b.to(torch.bfloat16)) for w, b in layers]

    def _refresh_targets(self) -> None:
        self._actor_t16 = self._hidden(self.actor_target.hidden(), grad=False)
        self._critic_t16 = self._hidden(self.critic_target.hidden(), grad=False)

    # -- learning ---------------------------------------------------------------------------------------
    def smoothing_noise(self, shape) -> torch.Tensor:
        """Each seed's TD3 target noise from its own generator, drawn as its agent alone would (B, act_dim)."""
        return torch.stack([torch.randn(shape, generator=a.gen, device=self.device) for a in self.agents])

    def update(self, b: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One step of all K seeds on a (K, B, ...) batch; per-seed losses as (K,) tensors."""
        c = self.cfg
        x, x2, act = b["x"], b["x2"], b["action"]
        with torch.no_grad():
            a2 = self.actor_target(x2, self._actor_t16)
            if self.td3 and c.target_noise > 0:  # caher.agent.smoothed_target_action, per seed
                noise = self.smoothing_noise(a2.shape[1:]) * c.target_noise
                a2 = (a2 + noise.clamp(-c.target_noise_clip, c.target_noise_clip)).clamp(-1.0, 1.0)
            q_next = self.critic_target(x2, a2, self._critic_t16)  # (K, n, B)
            y = td_target(b["reward"], q_next.transpose(0, 1), c.gamma, c.clip_return)  # min over each seed's n
        q = self.critic(x, act, self._hidden(self.critic.hidden()))
        td = y.unsqueeze(1) - q
        loss_k = td.pow(2).sum(1).mean(-1)  # (K,): each seed's loss, as Agent.critic_loss
        self.critic_opt.zero_grad(set_to_none=True)
        loss_k.sum().backward()
        self.critic_opt.step()
        self.updates += 1
        info = {"critic_loss": loss_k.detach(), "q_mean": q[:, 0].detach().mean(-1)}
        if not self.td3 or self.updates % c.policy_delay == 0:
            pi = self.actor(x, self._hidden(self.actor.hidden()))
            self.critic.requires_grad_(False)  # frozen: backward computes action gradients only
            q1_hidden = self._hidden(self.critic.q1_hidden(), grad=False)
            q_pi = self.critic.q1(x, pi, q1_hidden)
            la = torch.stack([actor_loss(q, p, self.action_l2) for q, p in zip(q_pi.unbind(), pi.unbind())])
            d = b.get("is_demo")
            if self.bc_weight and d is not None and bool(d.any()):
                la_bc = self._bc(x, act, pi, q_pi, d, q1_hidden)
                la = la + self.bc_weight * la_bc
                info["bc_loss"] = la_bc.detach()
            self.actor_opt.zero_grad(set_to_none=True)
            la.sum().backward()
            self.critic.requires_grad_(True)
            self.actor_opt.step()
            if c.target_update == "delayed":  # Algorithm 1, line 26 (caher.agent.Agent.update)
                self.soft_update()
            info["actor_loss"] = la.detach()
        return info

    def _bc(self, x, act, pi, q_pi, d, q1_hidden) -> torch.Tensor:
        """caher.agent.bc_loss per seed on its demo rows (the same rows in every seed's batch when the
        demo:agent split is fixed; else each seed's own)."""
        if bool((d == d[:1]).all()):
            r = d[0]
            q_demo = self.critic.q1(x[:, r], act[:, r], q1_hidden).detach() if self.bc_qfilter else None
            return torch.stack([bc_loss(pi[k, r], act[k, r], None if q_demo is None else q_demo[k], q_pi[k, r].detach())
                                for k in range(self.k)])
        q_all = self.critic.q1(x, act, q1_hidden).detach() if self.bc_qfilter else None
        out = []
        for k in range(self.k):
            r = d[k]
            if not bool(r.any()):
                out.append(pi.new_zeros(()))
                continue
            out.append(bc_loss(pi[k, r], act[k, r], None if q_all is None else q_all[k, r], q_pi[k, r].detach()))
        return torch.stack(out)

    @torch.no_grad()
    def soft_update(self) -> None:
        tau = self.cfg.tau
        for online, target in ((self.actor, self.actor_target), (self.critic, self.critic_target)):
            torch._foreach_lerp_(list(target.parameters()), list(online.parameters()), tau)
        self._refresh_targets()

    end_cycle = Agent.end_cycle  # the one rule of agent.target_update=cycle, on this class's soft_update

    def collection_policy(self, owner) -> StackedNumpyPolicy:
        """A numpy snapshot of every seed's actor and normalisers, rows acted on by seed ``owner[i]``."""
        def f64(t):
            return t.detach().cpu().double().numpy()

        w = [(f64(wt), f64(b)[:, 0]) for wt, b in (layer.pair() for layer in self.actor.layers)]
        a = self.agents
        stats = [np.stack([getattr(ag, nm).mean for ag in a]).astype(np.float64) if at == "mean" else
                 np.stack([getattr(ag, nm).std for ag in a]).astype(np.float64)
                 for nm, at in (("o_norm", "mean"), ("o_norm", "std"), ("g_norm", "mean"), ("g_norm", "std"))]
        c = self.cfg
        return StackedNumpyPolicy(w, *stats, float(c.norm_clip), float(c.obs_clip), float(c.expl_noise), float(c.random_eps),
                                  np.asarray(owner, np.int64))


class SeedStack:
    """K seeds' ``OffPolicy`` s (replay, normalisers, prioritiser, generators) and their stacked learner."""

    def __init__(self, algos: list[OffPolicy], bf16_mode: str = "cast"):
        self.algos = algos
        self.agent = StackedAgent([a.agent for a in algos], bf16_mode)
        self.device = algos[0].device

    def train(self, n_updates: int) -> list[dict[str, float]]:
        """``n_updates`` steps of all K: each seed draws its cycle's batches from its own replay with its own
        generator and normalises them with its own statistics (as OffPolicy.train), then the steps run stacked."""
        if n_updates <= 0:
            return [{} for _ in self.algos]
        bs = self.algos[0].cfg.agent.batch_size
        parts = []
        for algo in self.algos:
            chunk = algo.replay.sample(bs, algo.rng, n_batches=n_updates)
            parts.append(algo.agent.prepare(to_torch(chunk, self.device, algo.replay.tensor_keys)))
        # (n_updates, K, B, ...): update i's batch is one contiguous (K, B, ...) block
        keys = ("x", "x2", "action", "reward", "is_demo")
        st = {k: torch.stack([p[k].view(n_updates, bs, *p[k].shape[1:]) for p in parts], 1) for k in keys}
        sums: dict[str, torch.Tensor] = {}
        counts: dict[str, int] = {}
        for i in range(n_updates):
            info = self.agent.update({k: v[i] for k, v in st.items()})
            for k in ("critic_loss", "actor_loss", "q_mean", "bc_loss"):
                if k in info:
                    sums[k] = sums.get(k, 0.0) + info[k]
                    counts[k] = counts.get(k, 0) + 1
        self.agent.end_cycle()
        sums = {k: v.cpu() for k, v in sums.items()}
        return [{**{k: float(v[j]) / counts[k] for k, v in sums.items()}, **algo.replay.stats()}
                for j, algo in enumerate(self.algos)]


# -- one seed's run (its own MLflow run: caher.tracking.Tracker holds it by run id, so K are open at once) --
class Seat(SeedRun):
    """One seed of a K-seed job: a ``SeedRun`` whose checkpoint was read before any run was opened."""

    def __init__(self, cfg: Config, run_dir: Path, algo: OffPolicy, device, demo_ident: dict, tuner):
        self.cfg, self.run_dir, self.algo, self.device = cfg, Path(run_dir), algo, device
        self.demo_ident, self.tuner = demo_ident, tuner
        self.rng = np.random.default_rng(cfg.seed)
        self.progress = Progress()
        self.history: list[dict] = []
        self.ck: dict | None = None

    def _load_checkpoint(self) -> dict:
        return self.ck if self.ck is not None else checkpoint.load(self.run_dir / CHECKPOINT_FILE)


# -- the K-seed trainer -----------------------------------------------------------------------------------
class StackedTrainer:
    """``caher.trainer.Trainer`` for K seeds at once: the same epoch (collect -> update -> refit -> evaluate
    -> log -> checkpoint), each step done for all K; each seed's files and MLflow run as in a run alone."""

    def __init__(self, cfg: Config, run_dir: str | Path, resume: bool = False, bf16_mode: str = "cast"):
        check_seeds_per_process(cfg)
        t = cfg.train
        self.cfg, self.k = cfg, t.seeds_per_process
        self.job_dir = str(run_dir)
        self.seeds = [cfg.seed + i for i in range(self.k)]
        self.dirs = [seed_dir(self.job_dir, s) for s in self.seeds]
        cks = self._read_checkpoints() if resume else [None] * self.k  # refused before anything is written
        self.tuner, self.device, env_id, self.spec, self.reward_fn = process_setup(cfg)
        self.n_envs = max(1, min(t.n_envs, t.episodes_per_epoch))
        demos, demo_ident = load_demos(cfg, self.spec)  # once, for every seed
        self.seats: list[Seat] = []
        shared = None
        for s, d, ck in zip(self.seeds, self.dirs, cks):
            c = seed_config(cfg, s)
            algo = OffPolicy(c, self.spec, self.reward_fn, self.device, demos, demo_store=shared)
            shared = algo.demo_store
            seat = Seat(c, d, algo, self.device, demo_ident, self.tuner)
            seat.ck = ck
            self.seats.append(seat)
        self.stack = SeedStack([seat.algo for seat in self.seats], bf16_mode)
        self.vector_mode = resolve_vector_mode(t.vector_env, self.k * self.n_envs)
        # K * n_envs envs (at least one evaluation chunk's 10): evaluation's K * eval_episodes go in chunks
        n = max(self.k * self.n_envs, min(t.eval_episodes, 10))
        if self.vector_mode == "process":
            self.envs = ProcessEpisodeBatch(env_id, n, cfg.task.max_episode_steps)
        elif self.vector_mode == "inline":
            self.envs = EpisodeBatch(env_id, n, cfg.task.max_episode_steps)
        else:
            self.envs = episode_batch(env_id, n, cfg.task.max_episode_steps, self.vector_mode)
        self.stop = StopSignal()
        self.history: list[list[dict]] = []
        try:
            for d in self.dirs:
                d.mkdir(parents=True, exist_ok=True)
            for seat in self.seats:
                seat._open(seat.cfg, env_id, resume)
                seat.ck = None
                job = {"format": "caher-job-v1", "run_dir": str(Path(self.job_dir).absolute()), "seeds": self.seeds}
                (seat.run_dir / JOB_FILE).write_text(json.dumps(job))
            self.stack.agent.pull()  # the restored agents (or the fresh ones) into the stacked networks
        except BaseException:
            self.envs.close()
            raise

    def _read_checkpoints(self) -> list[dict]:
        """Every seed's checkpoint; one clear error when they are not all at the same epoch."""
        cks = []
        for d in self.dirs:
            cks.append(checkpoint.load(d / CHECKPOINT_FILE) if resumable(d) else None)
        epochs = [None if ck is None else int(ck["progress"]["epoch"]) for ck in cks]
        if len(set(epochs)) > 1:
            at = ", ".join(f"seed {s}: {'no checkpoint' if e is None else f'epoch {e}'}" for s, e in zip(self.seeds, epochs))
            raise ValueError(f"resume={self.job_dir}: the seed dirs of this {self.k}-seed job are at different epochs "
                             f"({at}), so they cannot go on as one job: start the job again")
        if epochs[0] is None:
            raise checkpoint.CheckpointError(f"no checkpoint in the seed dirs of {self.job_dir}: "
                                             "pass the run dir of a job that finished at least one epoch")
        return cks

    # -- collection ---------------------------------------------------------------------------------------
    def _rollout(self, rows: list[tuple[int, int]], explore: list | None, record: bool, pol=None) -> dict:
        """Episodes for (seat index, env seed) rows in one batched rollout; ``explore``: per-row exploration seeds."""
        owner = [j for j, _ in rows]
        seeds = [s for _, s in rows]
        if isinstance(self.envs, ProcessEpisodeBatch):
            pol = pol or self.stack.agent.collection_policy(owner)
            pol.owner = np.asarray(owner, np.int64)
            return self.envs.rollout(pol, seeds, explore, record)
        pad = self.envs.n - len(rows) if self.vector_mode in ("sync", "async") else 0  # spare envs act too
        pol = pol or self.stack.agent.collection_policy(owner)
        pol.owner = np.asarray(owner + [owner[-1]] * pad, np.int64)
        return run_episodes(self.envs, pol, seeds, explore, record)

    def evaluate(self, epoch: int) -> list[dict]:
        n, cap = self.cfg.train.eval_episodes, self.envs.n
        rows = [(j, eval_seed(seat.cfg.seed, epoch, i, n)) for j, seat in enumerate(self.seats) for i in range(n)]
        pol = self.stack.agent.collection_policy([0])  # one snapshot for all chunks
        parts = [self._rollout(rows[a:a + cap], None, True, pol) for a in range(0, len(rows), cap)]
        ev = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        return [{k: v[j * n:(j + 1) * n] for k, v in ev.items()} for j in range(self.k)]

    def collect_and_update(self, watch: Stopwatch, bar) -> tuple[list, list]:
        """``caher.trainer.Trainer.collect_and_update`` for all K: each cycle, ``n_envs`` exploring episodes
        per seed in one rollout (each seed's env and exploration seeds), then the stacked updates."""
        t = self.cfg.train
        train_success = [[] for _ in self.seats]
        upd = [[] for _ in self.seats]
        for done in range(0, t.episodes_per_epoch, self.n_envs):
            if self.stop.requested:
                break
            k = min(self.n_envs, t.episodes_per_epoch - done)
            with watch("collect"):
                first = self.seats[0].progress.episodes
                rows = [(j, train_seed(seat.cfg.seed, first + i)) for j, seat in enumerate(self.seats) for i in range(k)]
                ex = [explore_seed(seat.cfg.seed, first + i) for seat in self.seats for i in range(k)]
                ep = self._rollout(rows, ex, False)
                for j, seat in enumerate(self.seats):
                    mine = {key: v[j * k:(j + 1) * k] for key, v in ep.items()}
                    seat.algo.observe(mine)
                    seat.progress.episodes += k
                    seat.progress.env_steps += k * self.spec.horizon
                    train_success[j].append(mine["success"])
            threads = self.tuner.choose() if self.tuner else None
            if threads:
                torch.set_num_threads(threads)
            with watch("update") as lap:
                infos = self.stack.train(t.updates_per_cycle)
            for j, info in enumerate(infos):
                guard_finite(info, f"a loss of seed {self.seeds[j]}")
                upd[j].append(info)
            for seat in self.seats:
                seat.algo.agent.updates = self.stack.agent.updates
            if threads and t.updates_per_cycle > 0:
                self.tuner.record(threads, lap.seconds / t.updates_per_cycle)
            bar.update(k)
        return train_success, upd

    def _guard_params(self) -> None:
        for prm in self.stack.agent.parameters():
            if not torch.isfinite(prm).all():
                raise Divergence("a network parameter is not finite: the run diverged; lower the learning rates or "
                                 "check the inputs")

    def run(self) -> dict:
        """Epochs until ``train.epochs`` or a stop signal, as ``Trainer.run``; returns the seeds' mean last metrics
        (``per_seed``: each seed's)."""
        t, p = self.cfg.train, self.seats[0].progress
        from tqdm import tqdm

        bar = tqdm(total=(t.epochs - p.epoch) * t.episodes_per_epoch, disable=not t.progress, unit="ep", dynamic_ncols=True,
                   mininterval=1.0, desc=f"{self.cfg.algo}/{self.cfg.task.name} x{self.k}")
        last = []
        try:
            with outcome(self.seats, self.stop, self.job_dir), self.stop:
                while p.epoch < t.epochs and not self.stop.requested:
                    epoch, watch = p.epoch + 1, Stopwatch()
                    train_success, upd = self.collect_and_update(watch, bar)
                    if self.stop.requested:
                        break  # mid-epoch: the last checkpoints are the resume point
                    with watch("refit"):
                        extra = [seat.algo.end_epoch() for seat in self.seats]  # Algorithm 1, line 27, per seed
                    with watch("eval"):
                        evs = self.evaluate(epoch)
                    self._guard_params()
                    self.stack.agent.push()  # each seed's weights into its own agent: checkpoints, policy files
                    elapsed = watch.elapsed()
                    last = []
                    for j, seat in enumerate(self.seats):
                        seat.progress.epoch = epoch
                        seat.progress.wall_time_s += elapsed
                        last.append(seat.epoch_metrics(evs[j], train_success[j], upd[j], extra[j], watch))
                    for j, seat in enumerate(self.seats):
                        seat.save_epoch(epoch, evs[j], last[j], watch)
                    self.history.append(last)
                    sr = [m["eval/success_rate"] for m in last]
                    bar.write(f"epoch {epoch}/{t.epochs}  eval {' '.join(f'{x:.2f}' for x in sr)} (seeds {self.seeds[0]}.."
                              f"{self.seeds[-1]})  steps {p.env_steps} per seed  {p.wall_time_s:.0f}s")
        finally:
            bar.close()
            self.envs.close()
        if not last:
            return {}
        out = {k: float(np.mean([m[k] for m in last])) for k in last[0] if all(k in m for m in last)}
        out["per_seed"] = last
        return out

