"""The training loop: epochs of collection cycles and updates, deterministic evaluation, logging,
checkpoints, for K seeds of one config in one process (``train.seeds_per_process``, K = 1 by default;
docs/stacked.md). Each seed is a ``SeedRun`` (its algorithm, run dir, MLflow run, checkpoint); the
algorithms train as one ``caher.stacked.SeedStack`` (K > 1: their networks stacked; K = 1: the algorithm alone,
any impl). ``resume`` continues a run from its checkpoints into the same MLflow runs.

One gradient step of a run, from ``caher-train`` (experiments/train.py): ``Trainer.run`` ->
``collect_and_update`` -> ``SeedStack.train`` (caher/stacked.py) -> K = 1: ``OffPolicy.train`` -> ``update_cycle``
(caher/algos.py) -> ``Agent.update`` (caher/agent.py); K > 1: ``update_cycle`` -> ``Agent.update`` on the stacked
networks.
"""

from __future__ import annotations

import copy
import glob
import json
import logging
import os
import signal
import threading
import time
from collections import defaultdict
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from . import algos, checkpoint
from .agent import resolve_device
from .collect import ProcessEpisodeBatch, explore_seed, run_episodes
from .config import Config, TrainConfig
from .envs import TASKS, EnvSpec, EpisodeBatch, episode_batch, make_env, resolve_vector_mode, reward_fn
from .identity import (CHECKPOINT_FILE, CONFIG_FILE, EVAL_FILE, JOB_FILE, POLICY_FILE, STATUS_FILE, reading_metric,
                       resumable)
from .smoothing import ema_step
from .schedule import action_jitter, cycle_sizes, eval_seed, mid_cycles, rate, train_seed
from .stacked import SeedStack
from .tracking import Tracker, TrackingError, run_name, run_tags
from .validate import check_seeds_per_process

log = logging.getLogger("caher")


class ThreadTuner:
    """Chooses torch's intra-op thread count for each cycle of updates from measured speed.

    On 2 cores, 2 threads make an update ~1.5x faster on an idle machine but several times slower
    when another process holds the other core (OpenMP threads spin-wait), so the choice is
    measured, not assumed: each option is tried once, then the fastest is used, re-probing the
    other options every ``probe_every`` cycles. Results do not depend on the choice (the update's
    matmuls are bitwise equal across thread counts; tests/test_train.py checks a whole run).
    """

    def __init__(self, max_threads: int, probe_every: int = 25):
        self.options = list(range(1, max(1, max_threads) + 1))
        self.cost: dict[int, float] = {}
        self.probe_every = probe_every
        self.cycle = 0

    def choose(self) -> int:
        self.cycle += 1
        untried = [n for n in self.options if n not in self.cost]
        if untried:
            return untried[0]
        best = min(self.options, key=self.cost.__getitem__)
        others = [n for n in self.options if n != best]
        if others and self.cycle % self.probe_every == 0:
            return others[(self.cycle // self.probe_every) % len(others)]
        return best

    def record(self, n: int, seconds_per_update: float) -> None:
        old = self.cost.get(n)
        self.cost[n] = seconds_per_update if old is None else 0.5 * old + 0.5 * seconds_per_update


@dataclass
class Progress:
    epoch: int = 0  # epochs completed
    episodes: int = 0
    env_steps: int = 0
    wall_time_s: float = 0.0
    ema: float | None = None


def load_demos(cfg: Config, spec: EnvSpec) -> tuple[dict | None, dict]:
    """The run's demonstrations (or None) and what identifies them for logging."""
    d = cfg.demos
    if not d.path and d.count <= 0:
        return None, {}
    from . import demos as demo_lib
    from .demos import minari_io

    if d.path and minari_io.names_minari(d.path):  # a Minari dataset id or folder (caher/demos/minari_io.py)
        eps, meta = minari_io.load(d.path, env_spec=spec)
        path, sha = meta["minari_path"], minari_io.dataset_hash(d.path)
    else:
        if d.path:
            path = Path(d.path)
            if not path.exists():
                raise FileNotFoundError(f"demos.path={d.path} does not exist: build it with `caher-demos ... out={d.path}` or drop demos.path to use a standard set")
        else:
            path = demo_lib.ensure_standard(d.data_dir, cfg.task.name, getattr(d.quality, "value", d.quality), d.count, env_spec=spec, log=log.info)
        eps, meta = demo_lib.load(path, env_spec=spec)
        sha = demo_lib.dataset_hash(path)
    n = eps["action"].shape[0]
    if d.path and 0 < d.count < n:
        eps = demo_lib.subset(eps, d.count)
    ident = {
        "demos.file": str(path),
        "demos.sha256": sha,
        "demos.success_rate": float(np.mean(eps["success"])),
        "demos.n_episodes": int(eps["action"].shape[0]),
        "demos.file_success_rate": meta.get("success_rate"),
        "demos.controller": meta.get("controller"),
        "demos.quality": meta.get("quality"),
    }
    return eps, ident


# -- a K-seed job's run dirs -------------------------------------------------------------------------
def seed_dir(run_dir: str | Path, seed: int) -> Path:
    """Seed ``seed``'s run dir in a K-seed job: ``run_dir`` with ``{seed}`` formatted, else ``run_dir/s<seed>``."""
    s = str(run_dir)
    return Path(s.replace("{seed}", str(seed))) if "{seed}" in s else Path(s) / f"s{seed}"


def seed_runs(cfg: Config, run_dir: str | Path) -> tuple[list[tuple[Config, Path]], dict | None]:
    """Each seed's config and run dir, and the job file each seed dir gets (None: none). K = 1 is a run alone: its
    config and ``run_dir`` as given, no job file (committed runs' dirs and config digests stay as they are).
    K > 1: seed ``s`` runs ``seed_config`` in ``seed_dir``, whose job file names the job (any seed dir resumes it)."""
    seeds = [cfg.seed + i for i in range(cfg.train.seeds_per_process)]
    if len(seeds) == 1:
        return [(cfg, Path(run_dir))], None
    job = {"format": "caher-job-v1", "run_dir": str(Path(run_dir).absolute()), "seeds": seeds}
    return [(seed_config(cfg, s), seed_dir(run_dir, s)) for s in seeds], job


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
    return {"run_dir": resume, "seeds": list(next(iter(jobs)))}


def extend_dirs(cfg: Config) -> list[Path]:
    """The run dirs that a run with ``extend_from`` goes on from, one a seed: ``extend_from`` itself for a run
    alone, ``seed_dir(extend_from, seed)`` for each seed of a K-seed job (a sweep's ``<cell dir>/s<seed>``,
    whether those runs trained alone or stacked)."""
    seeds = [cfg.seed + i for i in range(cfg.train.seeds_per_process)]
    return [Path(cfg.extend_from)] if len(seeds) == 1 else [seed_dir(cfg.extend_from, s) for s in seeds]


def read_checkpoints(dirs: list[Path], seeds: list[int], job_dir, option: str = "resume") -> list[dict]:
    """Every seed's checkpoint, read before anything is written; one clear error when they are not all at the
    same epoch (a kill between two seeds' writes). ``option``: the command-line key that named them."""
    cks = [checkpoint.load(d / CHECKPOINT_FILE) if resumable(d) else None for d in dirs]
    epochs = [None if ck is None else int(ck["progress"]["epoch"]) for ck in cks]
    if len(set(epochs)) > 1:
        at = ", ".join(f"seed {s}: {'no checkpoint' if e is None else f'epoch {e}'}" for s, e in zip(seeds, epochs))
        raise ValueError(f"{option}={job_dir}: the seed dirs of this {len(dirs)}-seed job are at different epochs "
                         f"({at}), so they cannot go on as one job: start the job again")
    if epochs[0] is None:
        checkpoint.load(dirs[0] / CHECKPOINT_FILE)  # none anywhere: its error names where it looked
    return cks


# -- one seed's run (its own MLflow run: caher.tracking.Tracker holds it by run id, so K are open at once) ----
class SeedRun:
    """What one seed's run keeps and writes: its config ``cfg``, ``run_dir``, algorithm ``algo``, generator
    ``rng`` (GAIL's exploration), ``progress``, MLflow run (``tracker``), checkpoint, policy file, status file
    and per-epoch metrics (``history``). ``ck``: the checkpoint it resumes from (None: a new run)."""

    def __init__(self, cfg: Config, run_dir: Path, algo, ck: dict | None, device, demo_ident: dict, tuner,
                 extends: bool = False):
        self.cfg, self.run_dir, self.algo, self.ck, self.extends = cfg, Path(run_dir), algo, ck, extends
        self.device, self.demo_ident, self.tuner = device, demo_ident, tuner
        self.rng = np.random.default_rng(cfg.seed)
        self.progress = Progress()
        self.history: list[dict] = []

    def open(self, env_id: str) -> None:
        """The MLflow run (new, or the resumed run's own) and, from a checkpoint, its state. A run that extends
        another (``extend_from``) starts from that run's checkpoint in an MLflow run of its own, in its own
        experiment, with the other run's metrics up to the checkpoint's epoch copied into it (the other run is
        left as it was): its history is the one a run trained to here without a stop logs, as resume is exact."""
        cfg, restored = self.cfg, self.ck is not None
        self.tracker = Tracker(cfg.mlflow.enabled, cfg.mlflow.tracking_uri, cfg.mlflow.experiment, spool_dir=self.run_dir)
        run_id, self.pending = None, None
        if restored:
            run_id = self._restore(self.ck)
            self.ck = None
        source, run_id = (run_id, None) if self.extends else (None, run_id)
        if self.extends and self.tracker.enabled and not source:
            raise TrackingError(f"extend_from={cfg.extend_from}: that run logged to no MLflow run, so its epochs "
                                "cannot be copied: extend it with mlflow.enabled=false, or extend a run that logged")
        self.tracker.start(run_id=run_id, run_name=cfg.mlflow.run_name or run_name(cfg),
                           tags=run_tags(cfg, env_id=env_id, run_dir=self.run_dir))
        if run_id is None:
            self.tracker.log_params(OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True, enum_to_str=True))
            self.tracker.log_params({"env_id": env_id, "device_resolved": str(self.device), **self.demo_ident})
        if source:
            self.tracker.copy_history(source, upto=self.progress.epoch, option=f"extend_from={cfg.extend_from}")
        (self.run_dir / CONFIG_FILE).write_text(OmegaConf.to_yaml(OmegaConf.structured(cfg)))
        if restored:
            self._log_pending()

    # -- checkpoints ---------------------------------------------------------------------------
    def _restore(self, ck: dict) -> str | None:
        self.algo.load_state_dict(ck["algo"])
        self.rng.bit_generator.state = ck["rng"]
        torch.set_rng_state(ck["torch_rng"])
        self.progress = Progress(**ck["progress"])
        self.pending = ck.get("epoch_metrics")
        log.info("resuming %s from epoch %d", self.run_dir, self.progress.epoch)
        return ck.get("mlflow_run_id")

    def _log_pending(self) -> None:
        """A kill between an epoch's checkpoint and its metric log leaves that epoch unlogged: log
        it from the checkpoint, once (the store is asked whether the step is there)."""
        m, epoch = self.pending, self.progress.epoch
        if not m or not self.tracker.enabled:
            return
        steps = {x.step for x in self.tracker.client.get_metric_history(self.tracker.run_id, "env_steps")}
        if epoch not in steps:
            self.tracker.log_metrics(m, step=epoch)

    def _write_status(self, status: str, reason: str = "") -> None:
        """``status.json`` beside the checkpoint: how far the run got, for sweeps to skip or resume it."""
        st = {"status": status, "epoch": self.progress.epoch, "epochs": self.cfg.train.epochs,
              "mlflow_run_id": self.tracker.run_id, **({"reason": reason} if reason else {})}
        tmp = self.run_dir / (STATUS_FILE + ".tmp")
        tmp.write_text(json.dumps(st))
        os.replace(tmp, self.run_dir / STATUS_FILE)

    def _save(self, epoch_metrics: dict | None = None) -> None:
        state = {
            "epoch_metrics": epoch_metrics,
            "format": "caher-ckpt-v1",
            "algo": self.algo.state_dict(),
            "rng": self.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "progress": vars(self.progress).copy(),
            "mlflow_run_id": self.tracker.run_id,
            "config": OmegaConf.to_yaml(OmegaConf.structured(self.cfg)),
        }
        checkpoint.save(self.run_dir / CHECKPOINT_FILE, state)
        checkpoint.save(self.run_dir / POLICY_FILE, self.algo.policy_state())
        self.tracker.log_artifact(self.run_dir / POLICY_FILE)

    def epoch_metrics(self, ev: dict, train_success: list, upd: list, extra: dict, watch: "Stopwatch") -> dict:
        p = self.progress
        success = rate(ev["success"])
        p.ema = ema_step(p.ema, success, self.cfg.train.ema_beta)
        m = {
            "eval/success_rate": success,
            "eval/success_rate_ema": p.ema,
            "eval/action_jitter": action_jitter(ev["action"]),
            "eval/final_distance": float(np.mean(np.linalg.norm(ev["achieved_goal"][:, -1] - ev["desired_goal"][:, -1], axis=-1))),
            "train/success_rate": rate(np.concatenate(train_success)),
            "env_steps": p.env_steps,
            "episodes": p.episodes,
            "updates": self.algo.updates,
            "time/collect_s": watch.total["collect"],
            "time/update_s": watch.total["update"],
            "time/eval_s": watch.total["eval"],
            "time/refit_s": watch.total["refit"],
        }
        for key in {k for u in upd for k in u}:
            m[f"train/{key}"] = float(np.mean([u[key] for u in upd if key in u]))
        m.update(extra)
        if self.tuner and self.tuner.cost:
            m["torch_threads"] = min(self.tuner.cost, key=self.tuner.cost.__getitem__)
        return m

    def save_epoch(self, epoch: int, ev: dict, m: dict, watch: "Stopwatch") -> None:
        """Eval states to the run dir and MLflow, then checkpoint (with the epoch's metrics, for a kill
        before the metric log), the metric log, and the status file."""
        with watch("log"):
            np.savez_compressed(self.run_dir / EVAL_FILE, **{k: ev[k] for k in EVAL_ARRAYS})
            # As an artifact too, so reports (Figures 14-15) read the store alone: eval/epoch_0001.npz, ...
            self.tracker.log_artifact_as(self.run_dir / EVAL_FILE, f"eval/epoch_{epoch:04d}.npz")
        m["time/log_s"] = watch.total["log"]  # the checkpoint write is not in it
        m["wall_time_s"] = self.progress.wall_time_s
        saved = epoch % self.cfg.train.checkpoint_every == 0 or epoch == self.cfg.train.epochs
        if saved:
            self._save(m)
        self.tracker.log_metrics(m, step=epoch)
        if saved:
            self._write_status("RUNNING")


@contextmanager
def outcome(seats: list[SeedRun], stop: "StopSignal", resume_at: Path):
    """How a run ends, for each of its seeds (``Trainer.run``):
    FINISHED, with the config and the last eval states as artifacts; PREEMPTED after a stop signal
    (resumable from the last checkpoint, tag ``caher.stopped_by``); KILLED by Ctrl-C; FAILED with the reason
    (tag ``caher.failure``). Each seed's ``status.json`` says which, and its MLflow run ends with it."""
    status = "FAILED"
    try:
        yield
        if stop.requested:
            status = "KILLED"
            for s in seats:
                s._write_status("PREEMPTED", reason=f"stopped by {stop.signame} after epoch {s.progress.epoch}")
                s.tracker.set_tags({"caher.stopped_by": stop.signame})
            log.warning("%s: stopped after epoch %d; resume with resume=%s", stop.signame, seats[0].progress.epoch, resume_at)
        else:
            for s in seats:
                s.tracker.log_artifact(s.run_dir / CONFIG_FILE)
                if (s.run_dir / EVAL_FILE).exists():
                    s.tracker.log_artifact(s.run_dir / EVAL_FILE)
            status = "FINISHED"
            for s in seats:
                s._write_status(status)
    except KeyboardInterrupt:
        status = "KILLED"
        for s in seats:
            s._write_status(status)
        raise
    except Exception as e:
        reason = f"{type(e).__name__}: {e}"[:500]
        for s in seats:
            s._write_status(status, reason=reason)
            s.tracker.set_tags({"caher.failure": reason})
        raise
    finally:
        for s in seats:
            s.tracker.end(status)


class Trainer:
    """K seeds (``train.seeds_per_process``) of ``cfg``, seeds ``cfg.seed`` .. ``cfg.seed + K - 1``, in one loop:
    each epoch's step done for all K, each seed's files and MLflow run as in a run alone. K = 1 writes to
    ``run_dir``; K > 1 to each seed's ``seed_dir(run_dir, seed)`` (impl=core only). ``bf16_mode``: see
    ``caher.stacked.StackedAgent``."""

    def __init__(self, cfg: Config, run_dir: str | Path, resume: bool = False, bf16_mode: str = "cast"):
        check_seeds_per_process(cfg)
        t = cfg.train
        self.cfg, self.k, self.job_dir = cfg, t.seeds_per_process, str(run_dir)
        runs, self.job = seed_runs(cfg, run_dir)
        self.seeds = [c.seed for c, _ in runs]
        # before anything is written: this run's own checkpoints (resume), another run's (extend_from), or none
        extends = bool(cfg.extend_from) and not resume
        cks = (read_checkpoints([d for _, d in runs], self.seeds, run_dir) if resume
               else read_checkpoints(extend_dirs(cfg), self.seeds, cfg.extend_from, "extend_from") if extends
               else [None] * self.k)
        if extends and int(cks[0]["progress"]["epoch"]) >= t.epochs:
            raise ValueError(f"extend_from={cfg.extend_from}: that run has {cks[0]['progress']['epoch']} epochs "
                             f"already and train.epochs={t.epochs}: ask for more epochs than it has")
        # the process: torch threads (0: a ThreadTuner that measures 1 against 2), device, the task from a probe env
        self.tuner = None
        if t.torch_threads > 0:
            torch.set_num_threads(t.torch_threads)
        else:
            self.tuner = ThreadTuner(min(os.cpu_count() or 1, 2))
        self.device = resolve_device(cfg.device)
        env_id = cfg.task.env_id or TASKS.get(cfg.task.name)
        probe = make_env(env_id, cfg.task.max_episode_steps)
        self.spec, self.reward_fn = EnvSpec.of(probe), reward_fn(probe)
        self.cycles = cycle_sizes(t)
        demos, self.demo_ident = load_demos(cfg, self.spec)  # once, for every seed
        first = algos.build(runs[0][0], self.spec, self.reward_fn, self.device, demos)
        # the other seeds share the first one's demo store, read-only
        rest = [algos.build(c, self.spec, self.reward_fn, self.device, demos, demo_store=first.demo_store) for c, _ in runs[1:]]
        self.seats = [SeedRun(c, d, a, ck, self.device, self.demo_ident, self.tuner, extends)
                      for (c, d), a, ck in zip(runs, [first, *rest], cks)]
        self.stack = SeedStack([s.algo for s in self.seats], bf16_mode)
        self.episode_policy = self.stack.policy([0]) is not None  # else the algorithm acts step by step (GAIL)
        self.vector_mode = resolve_vector_mode(t.vector_env, self.k * self.cycles[0], episode_policy=self.episode_policy)
        self.train_envs, self.eval_envs = self._make_envs(env_id)
        self.stop = StopSignal()
        try:
            for seat in self.seats:
                seat.run_dir.mkdir(parents=True, exist_ok=True)
                seat.open(env_id)
                if self.job:  # a K-seed job: any seed dir resumes it
                    (seat.run_dir / JOB_FILE).write_text(json.dumps(self.job))
            self.stack.pull()  # the restored agents (or the fresh ones) into the stacked networks
        except BaseException:  # a refused resume or store: the collection workers must not outlive it
            self.close_envs()
            raise

    # The first seed's (K = 1: the run's own), for callers that run one seed.
    algo = property(lambda self: self.seats[0].algo)
    tracker = property(lambda self: self.seats[0].tracker)
    history = property(lambda self: self.seats[0].history)

    def _make_envs(self, env_id: str):
        """(training envs, evaluation envs): K * n_envs envs collect, evaluation goes in chunks of at most 10
        episodes. Worker processes serve both; a vector env evaluates on the training envs, and inline evaluation
        has envs of its own, as in a run alone."""
        steps, n = self.cfg.task.max_episode_steps, self.k * self.cycles[0]
        n_eval = max(1, min(self.cfg.train.eval_episodes, 10))
        if self.vector_mode == "process":
            envs = ProcessEpisodeBatch(env_id, max(n, n_eval), steps)
            return envs, envs
        envs = episode_batch(env_id, n, steps, self.vector_mode)
        return envs, EpisodeBatch(env_id, n_eval, steps) if self.vector_mode == "inline" else envs

    def close_envs(self) -> None:
        self.train_envs.close()
        if self.eval_envs is not self.train_envs:
            self.eval_envs.close()

    # -- collection ------------------------------------------------------------------------------
    def rollout(self, envs, rows: list[tuple[int, int]], explore: list | None, record: bool) -> dict:
        """Episodes for (seed index, env seed) ``rows`` in one batched rollout, each row acted on by its seed's
        policy; ``explore``: the rows' exploration seeds (``caher.collect.explore_seed``), None: deterministic."""
        owner, seeds = [j for j, _ in rows], [s for _, s in rows]
        pad = envs.n - len(rows) if self.vector_mode in ("sync", "async") else 0  # a vector env's spare envs act too
        pol = self.stack.policy(owner + owner[-1:] * pad)
        if pol is None:  # one seed whose algorithm acts step by step, exploring from its run's generator
            seat = self.seats[0]
            return envs.rollout(lambda o, ag, g: seat.algo.act(o, ag, g, explore=explore is not None, rng=seat.rng),
                                seeds, record=record)
        if isinstance(envs, ProcessEpisodeBatch):
            return envs.rollout(pol, seeds, explore, record)
        return run_episodes(envs, pol, seeds, explore, record)

    def evaluate(self, epoch: int, part: int = 0) -> list[dict]:
        """Each seed's ``eval_episodes`` deterministic episodes (``eval_seed``), all seeds' in chunks of the
        evaluation envs: at the epoch's end, or its reading ``part`` between cycles. The policies act without
        noise and nothing is stored, so training goes on as without it."""
        n, b = self.cfg.train.eval_episodes, self.eval_envs
        rows = [(j, eval_seed(seat.cfg.seed, epoch, i, n, part)) for j, seat in enumerate(self.seats) for i in range(n)]
        parts = [self.rollout(b, rows[a:a + b.n], None, record=True) for a in range(0, len(rows), b.n)]
        ev = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        return [{k: v[j * n:(j + 1) * n] for k, v in ev.items()} for j in range(self.k)]

    # -- one epoch, step by step ----------------------------------------------------------------
    def collect_and_update(self, epoch: int, watch: "Stopwatch", bar) -> tuple[list, list, list]:
        """The epoch's cycles: collect each cycle's exploring episodes for every seed in one rollout (each
        seed's env and exploration seeds), store them, then ``updates_per_cycle`` gradient updates of every
        seed (Algorithm 1, lines 10-23); after the cycles of ``mid_cycles``, a reading of success. Stops early,
        between two cycles, when a stop signal arrived (the epoch is then redone on resume). Returns, per seed,
        the cycles' success flags, update metrics and readings' metrics."""
        t = self.cfg.train
        train_success, upd, mid = [[] for _ in self.seats], [[] for _ in self.seats], [{} for _ in self.seats]
        readings = mid_cycles(t)
        for done, k in enumerate(self.cycles, start=1):
            if self.stop.requested:
                break
            with watch("collect"):
                first = self.seats[0].progress.episodes
                rows = [(j, train_seed(seat.cfg.seed, first + i)) for j, seat in enumerate(self.seats) for i in range(k)]
                ex = [explore_seed(seat.cfg.seed, first + i) for seat in self.seats for i in range(k)]
                ep = self.rollout(self.train_envs, rows, ex, record=False)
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
            if threads and t.updates_per_cycle > 0:
                self.tuner.record(threads, lap.seconds / t.updates_per_cycle)
            bar.update(k)
            if done in readings and not self.stop.requested:
                part = readings[done]
                with watch("eval"):
                    evs = self.evaluate(epoch, part)
                for j, seat in enumerate(self.seats):
                    mid[j][reading_metric(part, "success_rate")] = rate(evs[j]["success"])
                    mid[j][reading_metric(part, "env_steps")] = seat.progress.env_steps
        return train_success, upd, mid

    def guard_params(self) -> None:
        """Once per epoch: every network parameter finite (one reduction per tensor)."""
        for prm in self.stack.parameters():
            if not torch.isfinite(prm).all():
                raise Divergence("a network parameter is not finite: the run diverged; lower the learning rates or "
                                 "check the inputs")

    def run(self) -> dict:
        """Epochs of collect -> update -> refit -> evaluate -> log -> checkpoint, until ``train.epochs`` or a stop
        signal (SIGTERM, SIGINT: the run ends after the current cycle, resumable from its last checkpoint).
        Returns the last epoch's metrics: the seeds' means (K = 1: the run's own), and ``per_seed``: each seed's."""
        t, p = self.cfg.train, self.seats[0].progress
        from tqdm import tqdm

        bar = tqdm(total=(t.epochs - p.epoch) * t.episodes_per_epoch, disable=not t.progress, unit="ep", dynamic_ncols=True,
                   mininterval=1.0, desc=f"{self.cfg.algo}/{self.cfg.task.name} x{self.k}")
        last = []
        try:
            with outcome(self.seats, self.stop, self.job_dir), self.stop:
                while p.epoch < t.epochs and not self.stop.requested:
                    epoch, watch = p.epoch + 1, Stopwatch()
                    train_success, upd, mid = self.collect_and_update(epoch, watch, bar)
                    if self.stop.requested:
                        break  # mid-epoch: the last checkpoints are the resume point
                    with watch("refit"):
                        extra = [seat.algo.end_epoch() for seat in self.seats]  # curiosity: Algorithm 1, line 27
                    with watch("eval"):
                        evs = self.evaluate(epoch)
                    self.guard_params()
                    self.stack.push()  # each seed's weights into its own agent: checkpoints, policy files
                    elapsed = watch.elapsed()
                    last = []
                    for j, seat in enumerate(self.seats):
                        seat.progress.epoch = epoch
                        seat.progress.wall_time_s += elapsed
                        last.append(seat.epoch_metrics(evs[j], train_success[j], upd[j], {**extra[j], **mid[j]}, watch))
                    for j, seat in enumerate(self.seats):
                        seat.save_epoch(epoch, evs[j], last[j], watch)
                        seat.history.append(last[j])
                    bar.write(f"epoch {epoch}/{t.epochs}  eval {_2f(m['eval/success_rate'] for m in last)}"
                              f" (ema {_2f(s.progress.ema for s in self.seats)})"
                              f"  train {_2f(m['train/success_rate'] for m in last)}  steps {p.env_steps} per seed  {p.wall_time_s:.0f}s")
        finally:
            bar.close()
            self.close_envs()
        if not last:
            return {}
        return {**{k: float(np.mean([m[k] for m in last])) for k in last[0] if all(k in m for m in last)}, "per_seed": last}



def _2f(values) -> str:
    return " ".join(f"{v:.2f}" for v in values)


EVAL_ARRAYS = ("object_pos", "object_velp", "action", "achieved_goal", "desired_goal", "success")


class Stopwatch:
    """Seconds per named part of an epoch: ``with watch("update") as lap: ...``; ``lap.seconds``."""

    class Lap:
        seconds = 0.0

    def __init__(self):
        self.start = time.perf_counter()
        self.total: dict[str, float] = defaultdict(float)

    @contextmanager
    def __call__(self, name: str):
        lap, t0 = Stopwatch.Lap(), time.perf_counter()
        try:
            yield lap
        finally:
            lap.seconds = time.perf_counter() - t0
            self.total[name] += lap.seconds

    def elapsed(self) -> float:
        return time.perf_counter() - self.start


class Divergence(RuntimeError):
    """NaN or inf in a loss or a parameter: the run stops FAILED, the reason in its tags."""


def guard_finite(info: dict, what: str) -> None:
    bad = [k for k, v in info.items() if isinstance(v, (int, float)) and not np.isfinite(v)]
    if bad:
        raise Divergence(f"{what} is not finite ({', '.join(f'{k}={info[k]}' for k in bad)}): the run diverged; "
                         f"lower the learning rates or check the inputs")


class StopSignal:
    """While active, SIGTERM (SLURM preemption), SIGUSR2 (the signal submitit has SLURM send before a
    preemption or the time limit) and SIGINT only set ``requested``; the trainer stops at the next cycle
    boundary. A second SIGINT interrupts at once (KeyboardInterrupt)."""

    def __init__(self):
        self.requested, self.signame, self.signum, self._old = False, "", 0, {}

    def _handle(self, signum, frame):
        if self.requested and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.requested, self.signame, self.signum = True, signal.Signals(signum).name, signum

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGTERM, signal.SIGINT, getattr(signal, "SIGUSR2", None)):
                if sig is not None:
                    self._old[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}
        return False
