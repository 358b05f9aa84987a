"""The training loop: epochs of collection cycles and updates, deterministic evaluation, logging,
checkpoints. One ``Trainer`` runs one config; ``resume`` continues a run from its checkpoint into
the same MLflow run."""

from __future__ import annotations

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
from .config import Config
from .collect import ProcessEpisodeBatch, explore_seed, run_episodes
from .envs import TASKS, EnvSpec, EpisodeBatch, episode_batch, make_env, resolve_vector_mode, reward_fn
from .identity import CHECKPOINT_FILE, CONFIG_FILE, EVAL_FILE, POLICY_FILE, STATUS_FILE
from .tracking import Tracker, run_name, run_tags

log = logging.getLogger("caher")


def ema_step(prev: float | None, value: float, beta: float = 0.9) -> float:
    """One step of eq. 20, ``S'_t = beta * S'_{t-1} + (1 - beta) * S_t``, started at the first value
    (``prev=None``; no bias towards 0). The trainer's logged EMA and ``ema`` both use it."""
    return float(value) if prev is None else beta * prev + (1 - beta) * float(value)


def ema(values, beta: float = 0.9) -> np.ndarray:
    """Eq. 20 over a whole curve (what the reports smooth with)."""
    out, s = [], None
    for v in values:
        s = ema_step(s, v, beta)
        out.append(s)
    return np.asarray(out)


def rate(flags: np.ndarray) -> float:
    """Mean of 0/1 flags in float64: the float32 mean of nine 1s and one 0 is below 0.9."""
    return float(np.mean(flags, dtype=np.float64))


def action_jitter(actions: np.ndarray) -> float:
    """Mean squared difference of consecutive actions, over episodes, steps and action dims."""
    return float(np.mean(np.square(np.diff(actions, axis=1)))) if actions.shape[1] > 1 else 0.0


def train_seed(seed: int, episode: int) -> int:
    return seed * 1_000_003 + episode


def eval_seed(seed: int, epoch: int, i: int, n: int) -> int:
    return 2_000_000_000 + seed * 100_003 + epoch * n + i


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


class SeedRun:
    """What one seed's run keeps and writes: its config ``cfg``, ``run_dir``, algorithm ``algo``, generator
    ``rng``, ``progress``, MLflow run (``tracker``), checkpoint, policy file, status file and per-epoch
    metrics. ``Trainer`` is one of them plus the envs and the loop; caher.stacked holds K of them in one
    process. Attributes the methods read: ``cfg``, ``run_dir``, ``algo``, ``rng``, ``progress``,
    ``device``, ``demo_ident``, ``tuner``."""

    def _open(self, cfg: Config, env_id: str, resume: bool) -> None:
        """The MLflow run (new, or the resumed run's own) and, on resume, the checkpoint's state."""
        self.tracker = Tracker(cfg.mlflow.enabled, cfg.mlflow.tracking_uri, cfg.mlflow.experiment, spool_dir=self.run_dir)
        run_id, self.pending = None, None
        if resume:
            run_id = self._restore()
        self.tracker.start(run_id=run_id, run_name=cfg.mlflow.run_name or run_name(cfg),
                           tags=run_tags(cfg, env_id=env_id, run_dir=self.run_dir))
        if not resume:
            self.tracker.log_params(OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True, enum_to_str=True))
            self.tracker.log_params({"env_id": env_id, "device_resolved": str(self.device), **self.demo_ident})
        (self.run_dir / CONFIG_FILE).write_text(OmegaConf.to_yaml(OmegaConf.structured(cfg)))
        if resume:
            self._log_pending()

    # -- checkpoints ---------------------------------------------------------------------------
    def _load_checkpoint(self) -> dict:
        return checkpoint.load(self.run_dir / CHECKPOINT_FILE)

    def _restore(self) -> str | None:
        ck = self._load_checkpoint()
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
            "updates": getattr(getattr(self.algo, "agent", None), "updates", 0),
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
    """How a run ends, for each of its seeds (one in ``Trainer.run``, K in ``caher.stacked.StackedTrainer.run``):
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


def process_setup(cfg: Config):
    """What a training process sets up before its agents, for one seed (``Trainer``) or K (caher.stacked):
    torch threads (``train.torch_threads``; 0: a ``ThreadTuner`` that measures 1 against 2), the device, and
    the task's env id, spec and reward function, read from one probe env. Returns (tuner or None, device,
    env_id, spec, reward_fn)."""
    tuner = None
    if cfg.train.torch_threads > 0:
        torch.set_num_threads(cfg.train.torch_threads)
    else:
        tuner = ThreadTuner(min(os.cpu_count() or 1, 2))
    device = resolve_device(cfg.device)
    env_id = cfg.task.env_id or TASKS.get(cfg.task.name)
    probe = make_env(env_id, cfg.task.max_episode_steps)
    return tuner, device, env_id, EnvSpec.of(probe), reward_fn(probe)


class Trainer(SeedRun):
    def __init__(self, cfg: Config, run_dir: str | Path, resume: bool = False):
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        t = cfg.train
        self.tuner, self.device, env_id, self.spec, self.reward_fn = process_setup(cfg)
        self.n_envs = max(1, min(t.n_envs, t.episodes_per_epoch))
        demos, self.demo_ident = load_demos(cfg, self.spec)
        self.algo = algos.build(cfg, self.spec, self.reward_fn, self.device, demos)
        # Algorithms with a deterministic actor hand the collector a numpy snapshot of it, which
        # worker processes can run for whole episodes; others (GAIL) are asked per step.
        self.episode_policy = hasattr(self.algo, "collection_policy")
        self.vector_mode = resolve_vector_mode(t.vector_env, self.n_envs, episode_policy=self.episode_policy)
        n_eval = max(1, min(t.eval_episodes, 10))
        if self.vector_mode == "process":
            self.train_envs = ProcessEpisodeBatch(env_id, max(self.n_envs, n_eval), cfg.task.max_episode_steps)
        else:
            self.train_envs = episode_batch(env_id, self.n_envs, cfg.task.max_episode_steps, self.vector_mode)
        if self.vector_mode == "inline":
            self.eval_envs = EpisodeBatch(env_id, n_eval, cfg.task.max_episode_steps)
        else:  # the worker processes serve evaluation too
            self.eval_envs = self.train_envs
        self.rng = np.random.default_rng(cfg.seed)
        self.progress = Progress()
        self.history: list[dict] = []  # metrics of each epoch run by this process
        self.stop = StopSignal()
        try:
            self._open(cfg, env_id, resume)
        except BaseException:  # a refused resume or store: the collection workers must not outlive it
            self.close_envs()
            raise

    def close_envs(self) -> None:
        self.train_envs.close()
        if self.eval_envs is not self.train_envs:
            self.eval_envs.close()

    # -- the loop ------------------------------------------------------------------------------
    def collect(self, envs, seeds: list[int], first_episode: int | None = None, record: bool = False, pol=None) -> dict:
        """One episode per seed; exploring (training episodes numbered from ``first_episode``) or
        deterministic (``first_episode=None``). ``pol``: a collection policy snapshot to reuse."""
        if not self.episode_policy:
            explore = first_episode is not None
            return envs.rollout(lambda o, ag, g: self.algo.act(o, ag, g, explore=explore, rng=self.rng), seeds, record=record)
        pol = pol or self.algo.collection_policy()
        ex = None if first_episode is None else [explore_seed(self.cfg.seed, first_episode + i) for i in range(len(seeds))]
        if isinstance(envs, ProcessEpisodeBatch):
            return envs.rollout(pol, seeds, ex, record)
        return run_episodes(envs, pol, seeds, ex, record)

    def evaluate(self, epoch: int) -> dict:
        n, b = self.cfg.train.eval_episodes, self.eval_envs
        pol = self.algo.collection_policy() if self.episode_policy else None  # one snapshot for all chunks
        parts = []
        for start in range(0, n, b.n):
            seeds = [eval_seed(self.cfg.seed, epoch, i, n) for i in range(start, min(n, start + b.n))]
            parts.append(self.collect(b, seeds, record=True, pol=pol))
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    # -- one epoch, step by step ----------------------------------------------------------------
    def collect_and_update(self, watch: "Stopwatch", bar) -> tuple[list, list]:
        """The epoch's cycles: collect ``n_envs`` exploring episodes, store them, then
        ``updates_per_cycle`` gradient updates (Algorithm 1, lines 10-23). Stops early, between two
        cycles, when a stop signal arrived (the epoch is then redone on resume)."""
        t, p = self.cfg.train, self.progress
        train_success, upd = [], []
        for done in range(0, t.episodes_per_epoch, self.n_envs):
            if self.stop.requested:
                break
            k = min(self.n_envs, t.episodes_per_epoch - done)
            with watch("collect"):
                seeds = [train_seed(self.cfg.seed, p.episodes + i) for i in range(k)]
                ep = self.collect(self.train_envs, seeds, first_episode=p.episodes)
                self.algo.observe(ep)
                p.episodes += k
                p.env_steps += k * self.spec.horizon
                train_success.append(ep["success"])
            threads = self.tuner.choose() if self.tuner else None
            if threads:
                torch.set_num_threads(threads)
            with watch("update") as lap:
                upd.append(self.algo.train(t.updates_per_cycle))
            guard_finite(upd[-1], "a loss")
            if threads and t.updates_per_cycle > 0:
                self.tuner.record(threads, lap.seconds / t.updates_per_cycle)
            bar.update(k)
        return train_success, upd

    def run(self) -> dict:
        """Epochs of collect -> update -> refit -> evaluate -> log -> checkpoint, until ``train.epochs``
        or a stop signal (SIGTERM, SIGINT: the run ends after the current cycle, resumable from its
        last checkpoint)."""
        t, p = self.cfg.train, self.progress
        from tqdm import tqdm

        bar = tqdm(total=(t.epochs - p.epoch) * t.episodes_per_epoch, disable=not t.progress, unit="ep",
                   dynamic_ncols=True, mininterval=1.0, desc=f"{self.cfg.algo}/{self.cfg.task.name}")
        last = {}
        try:
            with outcome([self], self.stop, self.run_dir), self.stop:
                while p.epoch < t.epochs and not self.stop.requested:
                    epoch, watch = p.epoch + 1, Stopwatch()
                    train_success, upd = self.collect_and_update(watch, bar)
                    if self.stop.requested:
                        break  # mid-epoch: the last checkpoint is the resume point
                    with watch("refit"):
                        extra = self.algo.end_epoch()  # curiosity: refit the density (Algorithm 1, line 27)
                    with watch("eval"):
                        ev = self.evaluate(epoch)
                    guard_finite_params(self.algo)
                    p.epoch = epoch
                    p.wall_time_s += watch.elapsed()
                    last = self.epoch_metrics(ev, train_success, upd, extra, watch)
                    self.save_epoch(epoch, ev, last, watch)
                    self.history.append(last)
                    bar.set_postfix(epoch=epoch, success=f"{last['eval/success_rate']:.2f}", ema=f"{p.ema:.2f}")
                    bar.write(f"epoch {epoch}/{t.epochs}  eval {last['eval/success_rate']:.2f} (ema {p.ema:.2f})  "
                              f"train {last['train/success_rate']:.2f}  steps {p.env_steps}  {p.wall_time_s:.0f}s")
        finally:
            bar.close()
            self.close_envs()
        return last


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


def guard_finite_params(algo) -> None:
    """Once per epoch: every network parameter finite (one reduction per tensor)."""
    agent = getattr(algo, "agent", algo)
    params = [v for v in vars(agent).values() if isinstance(v, torch.nn.Parameter)]
    params += [prm for v in vars(agent).values() if isinstance(v, torch.nn.Module) for prm in v.parameters()]
    for prm in params:
        if not torch.isfinite(prm).all():
            raise Divergence("a network parameter is not finite: the run diverged; lower the learning rates or check the inputs")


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


def make_trainer(cfg: Config, run_dir: str | Path, resume: bool = False):
    """The trainer of ``cfg``: ``Trainer`` for one seed, ``caher.stacked.StackedTrainer`` for
    ``train.seeds_per_process`` > 1 (or an invalid value, which it refuses in one line)."""
    if cfg.train.seeds_per_process != 1:
        from .stacked import StackedTrainer

        return StackedTrainer(cfg, run_dir, resume)
    return Trainer(cfg, run_dir, resume)
