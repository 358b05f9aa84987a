"""``caher-sweep``: the paper's experiments as resumable grids of ``caher-train`` runs.

Usage (``key=value`` options after the experiment)::

    caher-sweep table1 profile=quick jobs=2             # Table 1, 3 seeds, two runs at a time
    caher-sweep all profile=smoke                         # every experiment, CI-sized
    caher-sweep ratio profile=paper launcher=slurm        # on a SLURM cluster through submitit
    caher-sweep table1 profile=quick dry_run=true         # print the plan only
    caher-sweep table1 profile=paper device=cuda          # on a GPU: each cell's seeds in one process
    caher-sweep --help                                    # every experiment, profile and option

An experiment (``experiments/sweeps/<name>.yaml``) is data: the methods, the tasks and the grid axes
(override keys and their values). A profile (``experiments/sweeps/profiles/<name>.yaml``) holds the
seeds, epochs and eval episodes. Each run is keyed by its cell (``caher.identity.cell_key`` of its
composed config) and seed; its run dir follows from the key (``<runs_dir>/<profile>/<cell>/s<seed>``),
so a rerun finds it and skips it (finished), resumes it from its checkpoint into the same MLflow
run (cut off), restarts it (failed), or reports it (finished with a config the grid no longer
asks for; ``rerun_changed=true`` reruns it). Cells shared by several experiments are one set of runs.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from omegaconf import OmegaConf

# What makes two configs the same run (comparable: all keys but caher.identity.VOLATILE) and a run dir's files
from caher.identity import (CONFIG_FILE, DEFAULT_TRACKING_URI, JOB_FILE, RUN_FILES, SPOOL_DIR, STATUS_FILE, comparable,
                            resumable)

BUILTIN = Path(__file__).parent / "sweeps"
HERE = BUILTIN  # option defs_dir: read before the built-in experiments and profiles/ (see _folders)
ROOT = Path(__file__).resolve().parents[1]
LAUNCHERS = ("local", "slurm", "submitit_local")
OPTIONS = {"profile": "quick", "defs_dir": None, "jobs": "0", "launcher": "local", "runs_dir": "runs", "data_dir": None,
           "tracking_uri": DEFAULT_TRACKING_URI, "rerun_changed": "false", "dry_run": "false",
           "slurm_partition": None, "slurm_time_min": "720", "slurm_signal_delay_s": "300",
           "only": None, "seeds_per_job": None, "device": None, "precision": None,
           "probe": "true", "committed": None}
DEVICES = ("cpu", "cuda", "auto")
PRECISIONS = ("fp32", "bf16")
# What `caher-sweep --help` says of each option: (the value shown, what it does). Relative paths are made
# absolute against the folder caher-sweep is run from, once, before anything else reads them.
HELP = {
    "profile": ("quick", "seeds, epochs and eval episodes: one of the profiles above"),
    "jobs": ("0", "processes at a time; 0 = one per core"),
    "launcher": ("local", "local (processes on this machine), slurm (a SLURM cluster, through submitit), "
                          "submitit_local (submitit's local executor, to try the cluster path here)"),
    "runs_dir": ("runs", "run dirs: <runs_dir>/<profile>/<cell>/s<seed>, the sweep's logs in "
                         "<runs_dir>/<profile>/_logs"),
    "data_dir": ("data", "demonstration sets, built here first if missing (default: $CAHER_DATA, else data)"),
    "tracking_uri": (DEFAULT_TRACKING_URI, "the MLflow store; runs go to its experiment caher-<profile>"),
    "defs_dir": ("DIR", "experiments (<name>.yaml), profiles (profiles/<name>.yaml), algo presets (algo/<name>.yaml) "
                        "and Python modules of your own, beside the built-in ones (a file of DIR replaces the built-in "
                        "one of its name; docs/usage.md, \"Your own method\")"),
    "only": ("ALGO,...", "only these methods of the experiment, e.g. only=td3_caher,ddpgfd"),
    "seeds_per_job": ("K", "a cell's seeds K at a time in one process (impl=core methods; docs/stacked.md); "
                           "default: the profile's, or every seed with device=cuda"),
    "device": ("cpu|cuda|auto", "where the runs train (default: each preset's, cpu)"),
    "precision": ("fp32|bf16", "every run's arithmetic (agent.precision); bf16 only where the CPU or GPU "
                               "has bf16 units (default: the profile's)"),
    "rerun_changed": ("false", "true reruns finished runs whose config the grid no longer asks for"),
    "dry_run": ("false", "true prints the plan and starts nothing"),
    "probe": ("true", "false skips the few-second speed probe of this machine that scales the plan's estimate"),
    "committed": ("CSV,...", "tidy CSVs (caher-report export; a folder stands for every runs.csv under it) whose "
                             "finished runs count as done: a grid split over machines trains only what they lack"),
    "slurm_partition": ("NAME", "launcher=slurm: the partition (default: the cluster's)"),
    "slurm_time_min": ("720", "launcher=slurm: minutes a job may run before it is requeued from its checkpoint"),
    "slurm_signal_delay_s": ("300", "launcher=slurm: seconds before the time limit that SLURM signals the job to stop "
                                    "at a safe point and requeue itself (SLURM may send it up to 60 s earlier); with "
                                    "slurm_time_min <= 10 submitit counts every such signal, preemptions too, as a "
                                    "timeout, and requeues a job at most 3 times"),
}


class SweepError(Exception):
    """Bad input: printed as one line, exit code 2."""


class SweepStopped(Exception):
    """A stop signal ended the sweep (its runs resumable): printed as one line, exit code 128 + the signal
    (130 for Ctrl-C, 143 for SIGTERM)."""

    def __init__(self, message: str, signum: int = signal.SIGTERM):
        super().__init__(message)
        self.signum = signum


def stop_summary(results: list[dict], signum: int, not_started: int = 0) -> str:
    """What a stop left, in one line: the runs that finished, those cut off (resumed, or started again where
    they had no checkpoint yet, by the same command) and those not started; real failures before the stop too."""
    done = sum(r["rc"] == 0 for r in results)
    waiting = not_started + sum(r.get("start") is None for r in results)
    failed = sum(bool(r.get("failed")) for r in results)
    cut = len(results) + not_started - done - waiting - failed
    name = signal.Signals(signum).name if signum in signal.Signals._value2member_map_ else f"signal {signum}"
    return (f"stopped by {name}: {done} finished, {cut} cut off (resume on rerun), {waiting} not started"
            + (f", {failed} failed before the stop" if failed else "") + "; rerun the same command to resume them")


def _folders(kind: str) -> list[Path]:
    """Where experiments (or profiles) are read from: a ``defs_dir`` first, then the built-in ones, so that a
    file of the defs_dir replaces the built-in one of its name and adds to the rest."""
    return [d / "profiles" if kind == "profile" else d for d in dict.fromkeys((HERE, BUILTIN))]


def names(kind: str) -> list[str]:
    return sorted({p.stem for folder in _folders(kind) for p in folder.glob("*.yaml")})


def yaml_path(kind: str, name: str) -> Path:
    valid = names(kind)
    if name not in valid:
        from caher.validate import did_you_mean

        extra = ["all"] if kind == "experiment" else []
        raise SweepError(f"unknown {kind} {name!r}: use one of {', '.join(valid + extra)}"
                         f"{did_you_mean(name, valid + extra)}")
    return next(f / f"{name}.yaml" for f in _folders(kind) if (f / f"{name}.yaml").is_file())


def load_yaml(kind: str, name: str) -> dict:
    """An experiment's or a profile's YAML; a profile is checked against its typed schema (experiments.profiles),
    so that a typo in one fails here, in one line."""
    path = yaml_path(kind, name)
    d = yaml.safe_load(path.read_text())
    if kind == "profile":
        from experiments.profiles import ProfileError, from_dict

        try:
            from_dict(d or {}, str(path))
        except ProfileError as e:
            raise SweepError(str(e)) from None
    return d


# -- the grid ----------------------------------------------------------------------------------
def search_path() -> list[str]:
    """A ``defs_dir`` with an ``algo/`` folder adds its presets to the built-in ones (a user's own method,
    docs/usage.md): Hydra's search path, passed to every compose and every ``caher-train`` of the sweep."""
    return [f"hydra.searchpath=[file://{HERE}]"] if (HERE / "algo").is_dir() else []


@functools.lru_cache(maxsize=None)
def composed(overrides: tuple[str, ...]):
    """The typed config of these overrides, composed once a plan (plan_runs clears it: presets and profiles are
    read anew by each plan)."""
    from experiments.train import compose

    return compose(list(overrides))


def preset_uses_demos(algo: str) -> bool:
    d = composed((*search_path(), f"algo={algo}")).demos
    return bool(d.path) or d.count > 0


def algo_task(overrides: list[str]) -> tuple[str, str]:
    """The algo and task that a cell's key begins with (caher.identity.cell_key), from its overrides' group
    choices alone: the algo a preset names and the task a task file names, each composed once."""
    search = tuple(search_path())
    choice = dict(o.split("=", 1) for o in overrides if o.startswith(("algo=", "task=")))
    return composed((*search, f"algo={choice['algo']}")).algo, composed((*search, f"task={choice['task']}")).task.name


def cell_overrides(exp: dict) -> list[list[str]]:
    """Every grid point of an experiment as a list of Hydra overrides. Demo axes apply only to the
    methods whose preset uses demos, so ``ddpg`` and ``ddpg_her`` get one cell per task."""
    out, seen = [], set()
    axes = exp.get("axes") or {}
    for algo in exp["methods"]:
        keys = [k for k in axes if not (k.startswith("demos.") and not preset_uses_demos(algo))]
        for task in exp["tasks"]:
            for values in itertools.product(*(axes[k] for k in keys)):
                ov = [*search_path(), f"algo={algo}", f"task={task}"] + [f"{k}={_quote(v)}" for k, v in zip(keys, values)]
                if tuple(ov) not in seen:
                    seen.add(tuple(ov))
                    out.append(ov)
    return out


def _quote(v) -> str:
    s = str(v)
    return f"'{s}'" if any(c in s for c in ":,") else s


@dataclass
class Run:
    cell: str
    seed: int
    overrides: list[str]  # the cell's overrides + the profile's (no seed, no run dir)
    epochs: int
    algo: str
    impl: str = "core"  # the class that runs it (caher.algos): only impl=core stacks seeds in one process
    experiments: list[str] = field(default_factory=list)
    run_dir: Path = Path()
    state: str = "start"  # finished | committed | resume | start | restart | changed
    done_epochs: int = 0
    why: str = ""
    device: str | None = None  # the sweep's device= option (where it runs: not part of the cell)

    @property
    def key(self) -> str:
        return f"{self.cell}#s{self.seed}"

    def config(self):
        """The config caher-train composes for this run: its cell's under the profile, composed once a plan, with
        its seed (no preset interpolates the seed: tests/test_sweep.py checks that the two agree)."""
        return dataclasses.replace(composed(tuple(self.overrides)), seed=self.seed)


@dataclass
class Job:
    """One process: one run, or K consecutive seeds of one cell trained together (``train.seeds_per_process``,
    caher/stacked.py), whose seed dirs are the runs' own dirs (``<cell dir>/s<seed>``)."""
    runs: list[Run]

    @property
    def first(self) -> Run:
        return self.runs[0]

    @property
    def resume(self) -> bool:
        return self.first.state == "resume"

    @property
    def name(self) -> str:
        r = self.first
        return r.key if len(self.runs) == 1 else f"{r.cell}#s{r.seed}-{self.runs[-1].seed}"


def _job_seeds(run_dir: Path) -> tuple[int, ...] | None:
    """The seeds of the K-seed job that made this run dir (its ``job.json``), or None for a single-seed run."""
    f = run_dir / JOB_FILE
    if not f.is_file():
        return None
    return tuple(int(x) for x in json.loads(f.read_text())["seeds"])


def group_jobs(todo: list[Run], seeds_per_job: int) -> list[Job]:
    """The processes that run ``todo``: runs to resume as the jobs that made them (one process per K-seed job),
    runs to start in chunks of up to ``seeds_per_job`` consecutive seeds of one cell (impl=core cells only;
    the others one run per process). Order: the first run's place in ``todo`` (seed-major)."""
    jobs: list[Job] = []
    by_job: dict[tuple, Job] = {}
    fresh: dict[str, list[Run]] = {}
    for r in todo:
        if r.state == "resume":
            seeds = _job_seeds(r.run_dir)
            if seeds and len(seeds) > 1:
                key = (r.cell, seeds)
                if key not in by_job:
                    by_job[key] = Job([])
                    jobs.append(by_job[key])
                by_job[key].runs.append(r)
                continue
            jobs.append(Job([r]))
        elif seeds_per_job > 1 and r.impl == "core":
            fresh.setdefault(r.cell, []).append(r)
        else:
            jobs.append(Job([r]))
    for runs in fresh.values():
        runs.sort(key=lambda r: r.seed)
        chunk: list[Run] = []
        for r in runs:
            if chunk and (len(chunk) == seeds_per_job or r.seed != chunk[-1].seed + 1):
                jobs.append(Job(chunk))
                chunk = []
            chunk.append(r)
        if chunk:
            jobs.append(Job(chunk))
    order = {id(r): i for i, r in enumerate(todo)}
    return sorted(jobs, key=lambda j: order[id(j.first)])


def plan_runs(experiments: list[str], profile_name: str, runs_dir: str | Path, data_dir: str | None = None) -> list[Run]:
    """The runs of these experiments under a profile, shared cells once, each with its state."""
    from caher.identity import cell_key

    composed.cache_clear()  # presets and profiles are read anew by each plan
    profile = load_yaml("profile", profile_name)
    exps = {name: load_yaml("experiment", name) for name in experiments}
    every = {name: load_yaml("experiment", name) for name in names("experiment")}
    member: dict[str, set[str]] = {}  # cell -> every experiment (of all, not just these) holding it
    cells: dict[str, tuple[list[str], str]] = {}
    # Another grid's cell can be one of these only with the same algo and task (the key's first two parts):
    # the others are not composed, which is most of a plan's time for a grid of its own.
    wanted = {algo_task(ov) for name in exps for ov in cell_overrides(exps[name])}
    for name, exp in every.items():
        for ov in cell_overrides(exp):
            if name not in exps and algo_task(ov) not in wanted:
                continue
            cfg = composed(tuple(ov))  # the same overrides in two grids (their shared cells): once
            key = cell_key(cfg)
            member.setdefault(key, set()).add(name)
            if name in exps and key not in cells:
                cells[key] = (ov, cfg.algo, cfg.impl)
    runs = []
    # Seed-major, so that every cell has a run early in a sweep that is cut off.
    tasks = profile.get("tasks")  # a profile may train some tasks only (e.g. long: Push)
    for seed, (key, (ov, algo, impl)) in itertools.product(profile["seeds"], cells.items()):
        if tasks is not None and key.split("/")[1] not in tasks:
            continue
        epochs = int(profile["epochs"][key.split("/")[1]])
        prof = [f"train.epochs={epochs}", f"train.eval_episodes={profile['eval_episodes']}", *profile.get("overrides", [])]
        r = Run(cell=key, seed=int(seed), overrides=[*ov, *prof], epochs=epochs, algo=algo, impl=str(impl),
                experiments=sorted(member[key]))
        r.run_dir = Path(runs_dir) / profile_name / key.replace(":", "-") / f"s{seed}"
        runs.append(r)
    for r in runs:
        classify(r, data_dir)
    return runs


def classify(r: Run, data_dir: str | None = None) -> None:
    """Set ``r.state`` from its run dir: the trainer's ``status.json`` and saved ``config.yaml``."""
    from caher.tracking import flatten
    from experiments.train import load_saved

    status_file, saved = r.run_dir / STATUS_FILE, r.run_dir / CONFIG_FILE
    if not status_file.is_file() or not saved.is_file():
        r.state = "start"
        return
    st = json.loads(status_file.read_text())
    r.done_epochs = int(st.get("epoch", 0))
    want = comparable(r.config())
    have = comparable(OmegaConf.to_object(load_saved(saved)))
    if want != have:
        w, h = flatten(want), flatten(have)
        diff = sorted(k for k in w.keys() | h.keys() if w.get(k) != h.get(k))
        r.state, r.why = "changed", ", ".join(diff[:4]) + (" ..." if len(diff) > 4 else "")
    elif st.get("status") == "FAILED":
        r.state, r.why = "restart", st.get("reason", "failed")
    elif st.get("status") == "FINISHED" and r.done_epochs >= r.epochs:
        # A run that ended while its store was away keeps what the store did not take in its spool, and stays
        # RUNNING there: resuming it (nothing left to train) sends the rest and ends its MLflow run.
        from caher.tracking import Spool

        waiting = Spool(r.run_dir / SPOOL_DIR).pending()
        r.state = "resume" if waiting and resumable(r.run_dir) else "finished"
        if r.state == "resume":
            r.why = f"{len(waiting)} MLflow records wait in its {SPOOL_DIR}"
    elif resumable(r.run_dir):
        r.state = "resume"
    else:
        r.state = "start"


def mark_committed(runs: list[Run], paths: str, profile_name: str) -> None:
    """Runs with nothing in their run dir (state ``start``) that the tidy CSVs ``paths`` (comma-separated files,
    or folders standing for every runs.csv under them) hold as FINISHED, in this profile, with the same
    :func:`caher.identity.config_digest` and at least the epochs asked for: state ``committed``, not trained
    again. So a grid whose parts ran on machines that are gone, each part's CSV committed, finishes on this
    one; ``caher-report build --from`` those CSVs and this store's export gives the whole report."""
    import pandas as pd

    from caher.identity import config_digest

    files: list[Path] = []
    for part in filter(None, (x.strip() for x in paths.split(","))):
        p = Path(part).expanduser()
        found = sorted(p.rglob("runs.csv")) if p.is_dir() else [p] if p.is_file() else []
        if not found:
            raise SweepError(f"committed={part}: no such CSV{' under it' if p.is_dir() else ''}; name tidy CSVs "
                             "(caher-report export) or a folder holding runs.csv files")
        files += found
    done: dict[tuple[str, str], int] = {}  # (run name, config digest) -> epochs reached
    for f in files:
        df = pd.read_csv(f, dtype=str)
        need = {"run_name", "profile", "status", "epoch"}
        if not need <= set(df.columns):
            raise SweepError(f"committed={f}: not a tidy CSV (it lacks {', '.join(sorted(need - set(df.columns)))}); "
                             "name the runs.csv that caher-report export writes")
        if "config_digest" not in df.columns:
            continue  # an export from before runs carried their digest: nothing in it can be matched
        df = df[(df["profile"] == profile_name) & (df["status"] == "FINISHED")].dropna(subset=["config_digest"])
        for (name, digest), g in df.groupby(["run_name", "config_digest"]):
            done[name, digest] = max(done.get((name, digest), 0), int(pd.to_numeric(g["epoch"]).max()))
    names = {n for n, _ in done}
    for r in runs:
        name = f"{r.cell}/s{r.seed}"
        if r.state != "start" or name not in names:
            continue  # what this machine's run dir holds comes first
        digest = config_digest(r.config())
        if done.get((name, digest), 0) >= r.epochs:
            r.state = "committed"


# -- running -----------------------------------------------------------------------------------
def command(r: Run | Job, profile: str, threads: int, tracking_uri: str, data_dir: str | None, demo_path: str | None,
            fresh: bool = False, resume: bool = False) -> list[str]:
    """The ``caher-train`` command of a run or a job: resuming it (its state is ``resume``, or ``resume=True``)
    or starting it (``fresh=True`` whatever its state). A K-seed job starts as its first seed with
    ``train.seeds_per_process=K`` and the run dir template ``<cell dir>/s{seed}``; it resumes from its first
    seed dir (caher.trainer.find_job finds the rest)."""
    job = r if isinstance(r, Job) else Job([r])
    r, k = job.first, len(job.runs)
    base = [sys.executable, "-m", "experiments.train"]
    common = ["train.progress=false", f"train.torch_threads={threads}", "hydra.output_subdir=null",
              f"hydra.run.dir={r.run_dir if k == 1 else r.run_dir.parent}", *([f"device={r.device}"] if r.device else [])]
    if resume or (r.state == "resume" and not fresh):
        return [*base, f"resume={r.run_dir}", f"train.epochs={r.epochs}", *common]
    run_dir = str(r.run_dir) if k == 1 else f"'{r.run_dir.parent}/s{{seed}}'"
    ov = [*r.overrides, f"seed={r.seed}", f"mlflow.tracking_uri={tracking_uri}", f"mlflow.experiment=caher-{profile}",
          f"sweep.experiments={_quote(','.join(r.experiments))}", f"sweep.profile={profile}", f"run_dir={run_dir}",
          *([f"train.seeds_per_process={k}"] if k > 1 else [])]
    if data_dir:
        ov.append(f"demos.data_dir={data_dir}")
    if demo_path:
        ov.append(f"demos.path={demo_path}")
    return [*base, *ov, *common]


class LocalJobs:
    """The local launcher's running ``caher-train`` processes. A stop signal to caher-sweep (SIGTERM, or
    SIGINT from outside its terminal's process group) is passed on to each of them, which stops at its next
    cycle boundary, resumable from its last checkpoint; jobs not started yet are not started."""

    def __init__(self):
        self.procs: set[subprocess.Popen] = set()
        self.stopped = threading.Event()
        self.stopped_at, self.signum = float("inf"), signal.SIGTERM
        self.lock = threading.Lock()

    def execute(self, cmd: list[str], log_path: str) -> dict:
        """Run one ``caher-train`` command, its output to ``log_path``; start/end times and exit code."""
        Path(log_path).parent.mkdir(parents=True, exist_ok=True)
        t0 = time.time()
        with open(log_path, "a") as log, self.lock:
            if self.stopped.is_set():
                return {"start": None, "end": t0, "rc": 128 + signal.SIGTERM, "error": "not started: caher-sweep was stopped"}
            p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
            self.procs.add(p)
        try:
            rc = p.wait()
        finally:
            with self.lock:
                self.procs.discard(p)
        return {"start": t0, "end": time.time(), "rc": rc}

    def stop(self, signum, frame) -> None:
        if not self.stopped.is_set():
            self.stopped_at, self.signum = time.time(), signum
        self.stopped.set()
        for p in list(self.procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)  # caher-train stops at the next cycle boundary (PREEMPTED)


def remove_run_dir(d: Path) -> None:
    """Delete a run dir for a fresh start, and nothing else: it must be a folder that holds only what a
    caher-train run writes (or nothing), at least three levels below the file system's root; anything else
    raises instead of being deleted."""
    d = Path(d)
    if not d.exists():
        return
    r = d.resolve()
    names = {p.name for p in r.iterdir()} if r.is_dir() else set()
    if (not r.is_dir() or len(r.parts) < 4 or r == Path.cwd().resolve() or r in Path.cwd().resolve().parents
            or (names and not names & set(RUN_FILES))):
        raise SweepError(f"refusing to delete {d}: it does not look like a caher-train run dir "
                         f"(none of {', '.join(RUN_FILES)} in it)")
    shutil.rmtree(r)


class TrainJob:
    """One run as a submitit job that survives preemption (submitit docs, "Checkpointing"): on the
    scheduler's preemption or timeout signal submitit calls :meth:`checkpoint`, which stops the training
    process at its next safe point (SIGTERM: the trainer saves nothing new and its last epoch's
    checkpoint stands) and hands submitit this job again to requeue; the requeued job resumes the run
    from its checkpoint into the same MLflow run (``resume_cmd``), or starts it anew if it was stopped
    before its first checkpoint."""

    def __init__(self, start_cmd: list[str], resume_cmd: list[str], run_dirs: list[str], log_path: str):
        if isinstance(run_dirs, (str, Path)):
            raise TypeError("TrainJob(run_dirs=...) takes a list of run dirs, not one path")
        self.start_cmd, self.resume_cmd, self.log_path = start_cmd, resume_cmd, log_path
        self.run_dirs = [str(d) for d in run_dirs]
        self.requeues = 0
        self._proc = None

    def command(self) -> list[str]:
        if resumable(Path(self.run_dirs[0])):  # a K-seed job checkpoints all its seeds together
            return self.resume_cmd
        for d in map(Path, self.run_dirs):
            remove_run_dir(d)  # stopped before its first checkpoint: nothing to resume
        return self.start_cmd

    def __call__(self) -> dict:
        Path(self.log_path).parent.mkdir(parents=True, exist_ok=True)
        t0 = time.time()
        with open(self.log_path, "a") as log:
            self._proc = subprocess.Popen(self.command(), stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
            rc = self._proc.wait()
        return {"start": t0, "end": time.time(), "rc": rc, "requeues": self.requeues}

    def checkpoint(self, *args, **kwargs):
        import signal

        import submitit

        proc, self._proc = self._proc, None
        if proc is not None:
            # This runs in submitit's signal handler, which interrupted __call__'s proc.wait(); that call
            # holds the Popen's wait lock, so the child is reaped here with os.waitpid, not proc.wait/poll.
            try:
                proc.send_signal(signal.SIGTERM)  # caher-train stops at the next cycle boundary (PREEMPTED)
                deadline = time.time() + 600
                while os.waitpid(proc.pid, os.WNOHANG)[0] == 0:
                    if time.time() > deadline:
                        os.kill(proc.pid, signal.SIGKILL)
                        deadline = float("inf")
                    time.sleep(0.2)
            except (ChildProcessError, ProcessLookupError):
                pass  # already ended and reaped
        with open(self.log_path, "a") as log:
            log.write(f"caher-sweep: preempted; requeued ({self.requeues + 1}), resumes from the last checkpoint\n")
        self.requeues += 1
        return submitit.helpers.DelayedSubmission(self)


def smoke_demo_path(data_dir: str | Path, task: str, quality: str, cap: int) -> Path:
    return Path(data_dir) / "demos" / "smoke" / f"{task}-{quality}-{cap}.npz"


@dataclass(frozen=True)
class DemoSet:
    """A demo set that runs need: a standard one (``caher.demos.ensure_standard`` builds it; 20 and 200 are cut
    from the 2000 set), or, where the profile caps demo counts (``demo_cap``), a set of ``cap`` episodes."""
    task: str
    quality: str
    count: int
    path: Path
    capped: bool = False

    def files_to_build(self) -> list[Path]:
        """What building it writes: nothing if it is there, else its file (and the 2000 set a 20 or 200 set is
        cut from, if that is missing too)."""
        if self.path.is_file():
            return []
        if self.capped or self.count not in (20, 200):
            return [self.path]
        from caher.demos import standard_path

        base = self.path.with_name(standard_path(".", self.task, self.quality, 2000).name)
        return [self.path] if base.is_file() else [base, self.path]


def demo_sets(runs: list[Run], profile: dict, data_dir: str | Path) -> tuple[list[DemoSet], dict[str, str]]:
    """The demo sets these runs need, each once, and a demos.path per run key where the profile caps demo
    counts (the grid's count stays in the cell key)."""
    from caher.demos import standard_path

    cap = profile.get("demo_cap")
    sets: dict[DemoSet, None] = {}
    by_cell: dict[tuple, DemoSet | None] = {}  # demo settings do not depend on the seed
    paths: dict[str, str] = {}
    for r in runs:
        key = tuple(r.overrides)
        if key not in by_cell:
            cfg = r.config()
            d, task = cfg.demos, cfg.task.name
            quality = getattr(d.quality, "value", d.quality)
            if d.path or d.count <= 0:
                by_cell[key] = None
            elif cap:
                by_cell[key] = DemoSet(task, quality, int(cap), smoke_demo_path(data_dir, task, quality, cap), capped=True)
            else:
                by_cell[key] = DemoSet(task, quality, int(d.count), standard_path(data_dir, task, quality, d.count))
        ds = by_cell[key]
        if ds is not None:
            sets[ds] = None
            if ds.capped:
                paths[r.key] = str(ds.path)
    return list(sets), paths


def build_demo_sets(sets: list[DemoSet], workers: int) -> None:
    """Build the missing ones before any run starts (runs building the same set at once would race)."""
    from caher import demos as demo_lib

    for ds in sets:
        if ds.capped:
            if not ds.path.is_file():
                eps, meta = demo_lib.generate(ds.task, ds.quality, ds.count, seed=0, workers=1)
                demo_lib.save(ds.path, eps, meta)
        else:
            demo_lib.ensure_standard(ds.path.parent.parent, ds.task, ds.quality, ds.count, workers=workers, log=print)


def prepare_demos(runs: list[Run], profile: dict, data_dir: str | Path, workers: int) -> dict[str, str]:
    """Build every demo set the runs need; a demos.path per run key where the profile caps demo counts."""
    sets, paths = demo_sets(runs, profile, data_dir)
    build_demo_sets(sets, workers)
    return paths


def init_store(tracking_uri: str, experiment: str) -> None:
    """Create the store's schema and the experiment once, before parallel runs open it: two processes
    creating a new SQLite store at once race on its tables (one fails with 'table ... already exists')."""
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    import logging

    logging.getLogger("alembic").setLevel(logging.WARNING)
    import mlflow

    from caher.tracking import open_experiment, redact

    mlflow.set_tracking_uri(tracking_uri)
    try:
        open_experiment(mlflow.tracking.MlflowClient(tracking_uri), experiment, tracking_uri)
    except Exception as e:
        raise SweepError(f"cannot open MLflow store {redact(tracking_uri)!r} ({str(e).splitlines()[0]}): fix tracking_uri=") from None


def epoch_seconds(profile: dict, here: dict | None) -> dict[str, float]:
    """The profile's seconds per epoch by algo (key ``default`` for the rest), scaled from the CPU they were
    measured on (``probe_ref``) to this machine's probe ``here`` (experiments/probe.py); as written without either."""
    per = {k: float(v) for k, v in profile.get("epoch_s", {}).items()}
    per.setdefault("default", 60.0)
    ref = profile.get("probe_ref") or {}
    if not (here and "update_ms" in ref):
        return per
    from experiments.probe import scale

    shares = profile.get("update_share", {})
    return {a: scale(v, float(shares.get(a, shares.get("default", 0.5))), here, ref) for a, v in per.items()}


def estimate_s(procs: list[Job], profile: dict, jobs: int, here: dict | None = None) -> float:
    """Seconds for these processes, ``jobs`` at a time: seconds per epoch of one run (:func:`epoch_seconds`), times
    K x ``stacked_epoch_cost`` for a K-seed job (seconds per seed-epoch in such a job over one run's; 1 when unmeasured)."""
    per = epoch_seconds(profile, here)
    total = 0.0
    for job in procs:
        r, k = job.first, len(job.runs)
        epoch_s = per.get(r.algo, per["default"]) * (k * float(profile.get("stacked_epoch_cost", 1.0)) if k > 1 else 1)
        total += profile.get("start_s", 0) + (r.epochs - (r.done_epochs if r.state == "resume" else 0)) * epoch_s
    return total / max(1, jobs)


def estimate_basis(profile: dict, here: dict | None) -> str:
    """Where the estimate's epoch times come from, in words."""
    ref = profile.get("probe_ref")
    if not ref:
        return "epoch times from the profile; the CPU they were measured on is not recorded"
    if "update_ms" not in ref:
        return f"epoch times measured on {ref.get('cpu', 'an unnamed CPU')}, not scaled to this machine (no probe there)"
    if not here:
        return f"epoch times measured on {ref.get('cpu', 'an unnamed CPU')} (this machine not probed: probe=false)"
    return (f"epoch times measured on {ref.get('cpu', 'an unnamed CPU')}, scaled to this machine ({here['cpu']}): "
            f"updates {ref['update_ms'] / here['update_ms']:.2f}x, env steps {ref['step_ms'] / here['step_ms']:.2f}x as fast")


def duration(seconds: float, about: bool = True) -> str:
    """A time as people say it: ``about 40 s``, ``about 1.5 min``, ``about 40 min``, ``about 7.8 h``, ``about 3.2 days``."""
    s = max(0.0, float(seconds))
    m, h, d = s / 60, s / 3600, s / 86400
    text = (f"{s:.0f} s" if s < 60 else f"{m:.1f} min" if m < 10 else f"{m:.0f} min" if m < 90
            else f"{h:.1f} h" if h < 36 else f"{d:.1f} days")
    return f"about {text}" if about else text


def print_plan(runs: list[Run], experiments: list[str], profile_name: str, profile: dict, jobs: int, launcher: str,
               rerun_changed: bool, seeds_per_job: int = 1, here: dict | None = None) -> list[Job]:
    counts = {s: sum(r.state == s for r in runs) for s in ("finished", "committed", "resume", "start", "restart", "changed")}
    todo = [r for r in runs if r.state in ("resume", "start", "restart") or (rerun_changed and r.state == "changed")]
    cells = len({r.cell for r in runs})
    committed = f" ({counts['committed']} in committed CSVs)" if counts["committed"] else ""
    print(f"caher-sweep {','.join(experiments)} profile={profile_name} ({profile.get('description', '')})")
    print(f"  {len(runs)} runs = {_plural(cells, 'cell')} x {_plural(len(profile['seeds']), 'seed')}; "
          f"finished {counts['finished'] + counts['committed']}{committed}, "
          f"to resume {counts['resume']}, to start {counts['start']}, "
          f"failed to restart {counts['restart']}, "
          f"changed {counts['changed']}{' (to rerun)' if rerun_changed else ' (kept; rerun_changed=true reruns them)'}")
    if profile.get("demo_cap"):
        print(f"  demo counts capped at {profile['demo_cap']} episodes in this profile (the grid's count stays in the cell key)")
    for r in runs:
        if r.state == "changed":
            print(f"  changed: {r.key}: {r.why}")
        if r.state == "restart":
            print(f"  failed, restarting: {r.key}: {r.why}")
    procs = group_jobs(todo, seeds_per_job)
    if not procs:
        print("  nothing to train")
        return procs
    stacks = [j for j in procs if len(j.runs) > 1]
    stacked = sum(len(j.runs) for j in stacks)
    how = (f"{len(stacks)} train{'s' if len(stacks) == 1 else ''} a cell's seeds together ({stacked} runs, up to "
           f"{seeds_per_job} a process), "
           f"{len(procs) - len(stacks)} one run each (seeds_per_job=1: every seed alone)" if stacks
           else f"one run each{' (seeds_per_job stacks only impl=core cells)' if seeds_per_job > 1 else ''}")
    print(f"  {_plural(len(todo), 'run')} to train in {len(procs)} process{'' if len(procs) == 1 else 'es'}: {how}")
    est = estimate_s(procs, profile, jobs, here)
    dev = next((r.device for r in runs if r.device), None)
    print(f"  {jobs} at a time, launcher {launcher}{f', device={dev}' if dev else ''}: {duration(est)} for "
          f"{_plural(len(todo), 'run')}{' (from CPU epoch times)' if dev == 'cuda' else ''}")
    print(f"  estimate: {estimate_basis(profile, here)}")
    return procs


def launch(todo: list[Job], profile_name: str, jobs: int, launcher: str, tracking_uri: str, data_dir: str | None,
           demo_paths: dict[str, str], runs_dir: str, slurm: dict | None = None) -> list[dict]:
    from tqdm import tqdm

    threads = torch_threads(jobs) if launcher == "local" else max(1, int((slurm or {}).get("cpus", 1)))
    for job in todo:
        for r in job.runs:
            if r.state in ("start", "restart", "changed"):
                remove_run_dir(r.run_dir)  # a fresh start; the old MLflow run keeps its status
    # A K-seed job's seeds share one demo set (loaded once): the first seed's capped path serves them all.
    cmds = [(job, command(job, profile_name, threads, tracking_uri, data_dir, demo_paths.get(job.first.key)))
            for job in todo]
    log_dir = Path(runs_dir) / profile_name / "_logs"
    journal = Path(runs_dir) / profile_name / "sweep.jsonl"
    journal.parent.mkdir(parents=True, exist_ok=True)
    results = []
    bar = tqdm(total=sum(len(j.runs) for j in todo), unit="run", desc=f"sweep {profile_name}", dynamic_ncols=True)

    local = LocalJobs()

    def stopped(res: dict) -> bool:  # not started, or still running when the stop signal came
        return local.stopped.is_set() and (res.get("start") is None or res.get("end", 0) >= local.stopped_at)

    def record(job: Job, res: dict) -> None:
        failed = res["rc"] != 0 and not stopped(res)  # a stop's cut-off and unstarted runs are not failures
        for r in job.runs:
            row = {"key": r.key, "run_dir": str(r.run_dir), "state": r.state, "job": job.name, **res, "failed": failed}
            results.append(row)
            with open(journal, "a") as f:
                f.write(json.dumps(row) + "\n")
        if failed:
            log = log_dir / _log_name(job)
            lines = [x for x in log.read_text(errors="replace").splitlines() if x.strip()] if log.is_file() else []
            bar.write(f"failed (exit {res['rc']}): {job.name}: {lines[-1][:200] if lines else res.get('error', '')}; log {log}")
        bar.update(len(job.runs))

    if launcher == "local":
        main = threading.current_thread() is threading.main_thread()  # only there can a handler be set
        old = {sig: signal.signal(sig, local.stop) for sig in (signal.SIGTERM, signal.SIGINT)} if main else {}
        try:
            with ThreadPoolExecutor(max_workers=jobs) as pool:
                futs = {pool.submit(local.execute, cmd, str(log_dir / _log_name(job))): job for job, cmd in cmds}
                for f in as_completed(futs):
                    record(futs[f], f.result())
        finally:
            for sig, handler in old.items():
                signal.signal(sig, handler)
        if local.stopped.is_set():
            bar.close()
            raise SweepStopped(stop_summary(results, local.signum), signum=local.signum)
    else:
        import submitit

        # A folder of its own for each sweep: submitit names its files by job id, and a cluster's job ids start
        # again at 1 with a fresh state dir, so a folder reused on a new cluster hands back an old job's result
        # (seen on the one-node test cluster of tests/cluster).
        folder = Path(runs_dir) / profile_name / "_submitit" / f"{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
        if launcher == "slurm":
            ex = submitit.AutoExecutor(folder=folder, cluster="slurm")
            s = slurm or {}
            # signal_delay_s: the preemption/timeout signal comes early enough for a cycle to end
            ex.update_parameters(timeout_min=int(s.get("time_min", 720)), cpus_per_task=threads,
                                 slurm_partition=s.get("partition"), slurm_array_parallelism=jobs,
                                 slurm_signal_delay_s=int(s.get("signal_delay_s", 300)))
        else:
            ex = submitit.AutoExecutor(folder=folder, cluster="local")
            ex.update_parameters(timeout_min=60)
        with ex.batch():
            handles = []
            for job, _ in cmds:
                demo = demo_paths.get(job.first.key)
                handles.append((job, ex.submit(TrainJob(
                    command(job, profile_name, threads, tracking_uri, data_dir, demo, fresh=True),
                    command(job, profile_name, threads, tracking_uri, data_dir, demo, resume=True),
                    [str(r.run_dir) for r in job.runs], str(log_dir / _log_name(job))))))
        for job, h in handles:
            try:
                res = h.result()
            except Exception as e:  # the job itself died (node failure, timeout)
                res = {"start": None, "end": time.time(), "rc": -1, "error": str(e).splitlines()[0] if str(e) else ""}
            record(job, res)
    bar.close()
    return results


def slurm_settings(o: dict[str, str | None]) -> dict:
    """The SLURM job settings of the options, checked before anything starts: the partition, the time limit
    in minutes and the seconds before it that SLURM sends the stop-and-requeue signal (sbatch --signal)."""
    try:
        time_min, delay = int(o["slurm_time_min"]), int(o["slurm_signal_delay_s"])
    except ValueError:
        raise SweepError(f"slurm_time_min={o['slurm_time_min']}, slurm_signal_delay_s={o['slurm_signal_delay_s']}: "
                         "use whole numbers, e.g. slurm_time_min=720 slurm_signal_delay_s=300") from None
    if time_min < 1 or not 0 <= delay < time_min * 60:
        raise SweepError(f"slurm_time_min={time_min}, slurm_signal_delay_s={delay}: the time limit is at least 1 "
                         "minute and the signal comes before it (0 <= slurm_signal_delay_s < 60 x slurm_time_min)")
    return {"partition": o["slurm_partition"], "time_min": time_min, "signal_delay_s": delay, "cpus": 1}


def torch_threads(jobs: int) -> int:
    """Torch threads per run, so that jobs x threads <= cores: 1 when the jobs fill the cores, else 0 (the
    trainer measures 1 and 2 threads and keeps the faster, since 2 threads are several times slower, not
    faster, when anything else holds the other core: caher.trainer.ThreadTuner)."""
    return 1 if (os.cpu_count() or 1) // jobs < 2 else 0


def _log_name(r: Run | Job) -> str:
    name = r.name if isinstance(r, Job) else r.key
    return name.replace("/", "_").replace(":", "-").replace("#", "_") + ".log"


# -- the command line ------------------------------------------------------------------------
def _first_comment(path: Path) -> str:
    """An experiment's one-line description: its YAML's first comment line, up to its last full stop."""
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            text = line.lstrip("# ").strip()
            return text if text.endswith(".") or ". " not in text else text[:text.rindex(". ") + 1]
    return ""


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def usage() -> str:
    """``caher-sweep --help``: the command line, every experiment and profile with what it is, every option."""
    exps = [(e, _first_comment(yaml_path("experiment", e))) for e in names("experiment")]
    exps.append(("all", "every experiment above; the cells they share run once"))
    exps.append(("decide", "add seeds where they decide the paper's claims: caher-sweep decide committed=FOLDER "
                           "max_seeds=20 budget_h=12 [dry_run=true] (docs/reports.md)"))
    profs = []
    for name in names("profile"):
        p = load_yaml("profile", name)
        epochs = p.get("epochs") or {}
        ep = (_plural(next(iter(epochs.values())), "epoch") if len(set(epochs.values())) == 1
              else " / ".join(f"{v} {k}" for k, v in epochs.items()) + " epochs")
        profs.append((name, f"{p.get('description', '')} ({_plural(len(p['seeds']), 'seed')}, {ep})"))
    opts = [(f"{k}={HELP[k][0]}", HELP[k][1]) for k in OPTIONS]
    width = 24

    def rows(items):  # argparse's layout: a name too long for its column puts the text on the next line
        import textwrap

        out = []
        for a, b in items:
            text = textwrap.wrap(b, 100 - width - 2)
            first = f"  {a:<{width}}" if len(a) < width else f"  {a}\n{' ' * (width + 2)}"
            out.append(first + f"\n{' ' * (width + 2)}".join(text))
        return "\n".join(out)

    where = "" if HERE == BUILTIN else f" (built-in and {HERE})"
    return f"""usage: caher-sweep EXPERIMENT[,EXPERIMENT...]|all [key=value ...]

The paper's experiments as resumable grids of caher-train runs. It prints its plan (runs, what is finished,
the demo sets it builds first, an estimate), builds the demo sets, then trains the runs; a rerun of the same
command skips finished runs, resumes cut-off ones from their checkpoint and restarts failed ones.

experiments{where}:
{rows(exps)}

profiles (profile=NAME):
{rows(profs)}

options (key=value; relative paths are read from the folder you run caher-sweep in):
{rows(opts)}

examples:
  caher-sweep table1 profile=smoke                # every method once, in seconds per run: the plumbing works
  caher-sweep table1 profile=quick dry_run=true   # the plan of the quick Table 1, nothing started
  caher-sweep table1 profile=quick jobs=2         # the quick Table 1, two processes at a time
  caher-sweep all profile=paper launcher=slurm    # the paper's scale on a SLURM cluster

Then caher-report build --profile PROFILE (make report PROFILE=... in the checkout) writes the tables and
figures to reports/out/PROFILE/index.html; the runs are in MLflow (make mlflow-ui)."""


def wants_help(argv: list[str]) -> bool:
    """``-h`` or ``--help`` anywhere, or ``help`` in the experiment's place."""
    return argv[:1] == ["help"] or any(a in ("-h", "--help") for a in argv)


def flag(value: str, key: str = "") -> bool:
    """A yes/no option's value (rerun_changed=, dry_run=, probe=); anything else is refused (``dry_run=ture``
    must not start the sweep)."""
    v = str(value).lower()
    if v in ("1", "true", "yes", "on"):
        return True
    if v in ("0", "false", "no", "off"):
        return False
    from caher.validate import did_you_mean

    raise SweepError(f"{key or 'option'}={value}: use true or false{did_you_mean(v, ('true', 'false'))}")


def parse(argv: list[str]) -> tuple[list[str], dict[str, str]]:
    if not argv or "=" in argv[0] or argv[0].startswith("-"):
        raise SweepError(f"name an experiment first: caher-sweep <{'|'.join(names('experiment'))}|all> profile=... "
                         "(caher-sweep --help says what each experiment, profile and option is)")
    opts = dict(OPTIONS)
    for a in argv[1:]:
        k, sep, v = a.partition("=")
        if not sep or k not in OPTIONS:
            from caher.validate import did_you_mean

            raise SweepError(f"unknown option {a!r}{did_you_mean(k, OPTIONS)}: use key=value with key one of "
                             f"{', '.join(OPTIONS)} (caher-sweep --help says what each does)")
        opts[k] = v
    global HERE
    HERE = Path(os.path.abspath(Path(opts["defs_dir"]).expanduser())) if opts["defs_dir"] else BUILTIN
    if not HERE.is_dir():
        raise SweepError(f"defs_dir={HERE} is not a directory: point it to a folder of your experiment, profile "
                         "(profiles/) and algo preset (algo/) YAMLs")
    if opts["defs_dir"]:  # its Python modules (a class of your own, named in plugins=[...]) import here and in every run
        sys.path.insert(0, str(HERE))
        os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(HERE), os.environ.get("PYTHONPATH", "")) if p)
    exp = argv[0]
    experiments = names("experiment") if exp == "all" else exp.split(",")
    for e in experiments:
        load_yaml("experiment", e)
    return experiments, opts


def precision_of(r: Run) -> str:
    """The run's ``agent.precision`` (the last override that sets it; the schema's fp32 otherwise)."""
    return next((o.split("=", 1)[1] for o in reversed(r.overrides) if o.startswith("agent.precision=")), "fp32")


def check_precision(runs: list[Run], device: str | None) -> None:
    """bf16 on a CPU without bf16 matrix units is refused before anything starts (caher.hardware)."""
    from caher.hardware import check_precision as check

    bf16 = [r for r in runs if precision_of(r) == "bf16"]
    if not bf16:
        return
    try:
        check("bf16", device or "cpu")
    except ValueError as e:
        raise SweepError(f"{len(bf16)} runs ask for bf16: {e}; in a sweep, precision=fp32") from None


def absolute_paths(o: dict[str, str | None], cwd: Path | None = None) -> None:
    """``data_dir`` (default ``$CAHER_DATA``, else ``data``), ``runs_dir`` and an ``sqlite:///`` or file store in
    ``tracking_uri`` made absolute against ``cwd`` (the folder caher-sweep runs in), once, before anything reads
    them: the runs train with the checkout as their working directory (``execute``), where a relative path
    would name another folder. ``defs_dir`` is made absolute where it is read (``parse``)."""
    from caher.tracking import absolute_uri

    base = Path(cwd) if cwd is not None else Path.cwd()

    def absolute(p: str) -> str:
        return os.path.abspath(base / Path(p).expanduser())

    o["data_dir"] = absolute(o["data_dir"] or os.environ.get("CAHER_DATA") or "data")
    o["runs_dir"] = absolute(o["runs_dir"])
    o["tracking_uri"] = absolute_uri(o["tracking_uri"], base)


def print_where(sets: list[DemoSet], o: dict[str, str | None]) -> None:
    """The plan's last lines: the demo sets built before any run starts, and where the runs, their MLflow
    records and the report go."""
    from caher.tracking import absolute_uri, redact

    data, profile, uri = Path(o["data_dir"]), o["profile"], o["tracking_uri"]
    build = [f for ds in sets for f in ds.files_to_build()]
    rel = [str(f.relative_to(data)) if f.is_relative_to(data) else str(f) for f in dict.fromkeys(build)]
    if rel:
        import textwrap

        print(textwrap.fill(f"first builds {_plural(len(rel), 'demo set')} in {data}: {', '.join(rel)}", 110,
                            initial_indent="  ", subsequent_indent="    ", break_on_hyphens=False))
    elif sets:
        print(f"  demo sets: the {len(sets)} it needs are in {data}")
    print(f"  run dirs: {Path(o['runs_dir']) / profile}/<cell>/s<seed>")
    at_home = Path.cwd().resolve() == ROOT and uri == absolute_uri(DEFAULT_TRACKING_URI, ROOT)
    ui = ("make mlflow-ui shows it" if at_home else f"mlflow ui --backend-store-uri {uri} shows it"
          if uri.startswith(("sqlite:", "file:", "/")) else "")
    print(f"  MLflow: experiment caher-{profile} in {redact(uri)}" + (f" ({ui})" if ui else ""))
    out = Path("reports/out") / profile if at_home else Path.cwd() / "reports" / "out" / profile
    report = (f"make report PROFILE={profile}" if at_home
              else f"caher-report build --profile {profile} --tracking-uri {redact(uri)} --out {out}")
    print(f"  report: {report} writes {out / 'index.html'}")


def check_choice(key: str, value: str, valid, what: str | None = None) -> None:
    """``SweepError`` naming the valid values, and the closest one, for a value outside them."""
    if value not in valid:
        from caher.validate import did_you_mean

        raise SweepError(f"{what or f'{key}={value}'}: use one of {', '.join(valid)}{did_you_mean(value, valid)}")


def run_sweep(argv: list[str]) -> list[dict]:
    experiments, o = parse(argv)
    profile = load_yaml("profile", o["profile"])
    check_choice("launcher", o["launcher"], LAUNCHERS, f"unknown launcher {o['launcher']!r}")
    try:
        jobs = int(o["jobs"]) or (os.cpu_count() or 1)
    except ValueError:
        raise SweepError(f"jobs={o['jobs']!r} is not a number: use jobs=N with N >= 1 (0 = one per core)") from None
    if jobs < 1:
        raise SweepError(f"jobs={jobs}: use jobs=N with N >= 1 (0 = one per core)")
    absolute_paths(o)
    slurm = slurm_settings(o)
    data_dir = o["data_dir"]
    rerun_changed, dry_run = flag(o["rerun_changed"], "rerun_changed"), flag(o["dry_run"], "dry_run")
    probe_on = flag(o["probe"], "probe")
    # Every value checked before the plan is composed, and the plan before anything is built or started.
    device = o["device"]
    if device is not None:
        check_choice("device", device, DEVICES)
    if o["precision"] is not None:
        check_choice("precision", o["precision"], PRECISIONS)
    # A GPU runs a cell's seeds best stacked (one small network leaves most of it idle, docs/stacked.md):
    # with device=cuda a cell's seeds are one process unless seeds_per_job says otherwise.
    spj = (o["seeds_per_job"] if o["seeds_per_job"] is not None
           else len(profile["seeds"]) if device == "cuda" else profile.get("seeds_per_job", 1))
    try:
        seeds_per_job = int(spj)
    except ValueError:
        seeds_per_job = 0
    if seeds_per_job < 1:
        raise SweepError(f"seeds_per_job={spj}: use a whole number >= 1 (1 = one seed per process; e.g. 3 trains "
                         "a cell's 3 seeds in one process)")
    try:
        runs = plan_runs(experiments, o["profile"], o["runs_dir"], data_dir)
    except Exception as e:  # a preset (of a defs_dir) or a profile's override that Hydra refuses: one line
        from hydra.errors import HydraException
        from omegaconf.errors import OmegaConfBaseException

        if not isinstance(e, (HydraException, OmegaConfBaseException)):
            raise
        from caher.validate import compose_error

        raise SweepError(f"composing the grid's runs: {compose_error(e)}") from None
    if o["only"]:  # a subset of the methods, e.g. only=ddpgfd,gail to rerun two of them
        from caher.validate import did_you_mean

        keep = set(o["only"].split(","))
        have = sorted({r.algo for r in runs})
        unknown = keep - set(have)
        if unknown:
            raise SweepError(f"only={o['only']}: {', '.join(sorted(unknown))} not in this sweep"
                             f"{did_you_mean(sorted(unknown)[0], have)}; use some of {', '.join(have)}")
        runs = [r for r in runs if r.algo in keep]
    if device is not None:
        if device == "cuda" and o["launcher"] == "local" and not dry_run:
            import torch

            if not torch.cuda.is_available():
                raise SweepError("device=cuda but torch sees no CUDA device here: use device=cpu, or run on a GPU "
                                 "machine (launcher=slurm sends the runs to the cluster's)")
        for r in runs:
            r.device = device
    if o["precision"] is not None:  # every run's arithmetic (agent.precision), after the profile's overrides
        for r in runs:
            r.overrides.append(f"agent.precision={o['precision']}")
    check_precision(runs, device)
    if o["committed"]:  # after every override of the runs' configs, which the digest covers
        mark_committed(runs, o["committed"], o["profile"])
    here = None
    if probe_on and "update_ms" in (profile.get("probe_ref") or {}) and o["launcher"] == "local":
        from experiments.probe import probe

        here = probe(precision_of(runs[0]) if runs else "fp32")  # a few seconds: this machine's speed, for the estimate
    todo = print_plan(runs, experiments, o["profile"], profile, jobs, o["launcher"], rerun_changed, seeds_per_job, here)
    sets, demo_paths = demo_sets([r for job in todo for r in job.runs], profile, data_dir)
    print_where(sets, o)
    if dry_run or not todo:
        return []
    try:
        init_store(o["tracking_uri"], f"caher-{o['profile']}")
        build_demo_sets(sets, workers=os.cpu_count() or 1)  # each set written whole or not at all
    except KeyboardInterrupt:
        raise SweepStopped(stop_summary([], signal.SIGINT, sum(len(j.runs) for j in todo)), signal.SIGINT) from None
    t0 = time.time()
    results = launch(todo, o["profile"], jobs, o["launcher"], o["tracking_uri"], o["data_dir"], demo_paths,
                     o["runs_dir"], slurm)
    failed = [r for r in results if r["rc"] != 0]
    took = duration(time.time() - t0, about=False)
    print(f"caher-sweep: {len(results) - len(failed)} of {len(results)} runs ended well in {took}"
          + (f"; {len(failed)} failed (rerun the same command to restart them)" if failed else ""))
    return results


def main() -> None:
    argv = sys.argv[1:]
    if not argv or wants_help(argv):
        defs = next((a.partition("=")[2] for a in argv if a.startswith("defs_dir=")), "")
        global HERE
        HERE = Path(defs).expanduser().absolute() if defs and Path(defs).is_dir() else BUILTIN
        # with no arguments the same text, as an error (exit 2): nothing was asked for
        print(usage(), file=sys.stdout if argv else sys.stderr)
        sys.exit(0 if argv else 2)
    try:
        results = run_sweep(argv)
    except SweepStopped as e:
        print(f"caher-sweep: {e}", file=sys.stderr)
        sys.exit(128 + e.signum)
    except KeyboardInterrupt:  # Ctrl-C before the plan was printed: nothing was built or started
        print("caher-sweep: stopped by SIGINT before any run started: 0 finished, 0 cut off, nothing built",
              file=sys.stderr)
        sys.exit(128 + signal.SIGINT)
    except SweepError as e:
        print(f"caher-sweep: error: {e}", file=sys.stderr)
        sys.exit(2)
    if any(r["rc"] != 0 for r in results):
        sys.exit(1)


if __name__ == "__main__":
    main()
