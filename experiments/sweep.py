"""``caher-sweep``: the paper's experiments as resumable grids of ``caher-train`` runs.

Usage (``key=value`` options after the experiment)::

    caher-sweep table1 profile=quick jobs=2             # Table 1, 3 seeds, two runs at a time
    caher-sweep all profile=smoke                         # every experiment, CI-sized
    caher-sweep ratio profile=paper launcher=slurm        # on a SLURM cluster through submitit
    caher-sweep table1 profile=quick dry_run=true         # print the plan only
    caher-sweep table1 profile=paper device=cuda          # on a GPU: each cell's seeds in one process

An experiment (``experiments/sweeps/<name>.yaml``) is data: the methods, the tasks and the grid axes
(override keys and their values). A profile (``experiments/sweeps/profiles/<name>.yaml``) holds the
seeds, epochs and eval episodes. Each run is keyed by its cell (``caher.tracking.cell_key`` of its
composed config) and seed; its run dir follows from the key (``<runs_dir>/<profile>/<cell>/s<seed>``),
so a rerun finds it and skips it (finished), resumes it from its checkpoint into the same MLflow
run (cut off), restarts it (failed), or reports it (finished with a config the grid no longer
asks for; ``rerun_changed=true`` reruns it). Cells shared by several experiments are one set of runs.
"""

from __future__ import annotations

import itertools
import json
import os
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from omegaconf import OmegaConf

BUILTIN = Path(__file__).parent / "sweeps"
HERE = BUILTIN  # where experiments and profiles/ are read from (option defs_dir)
ROOT = Path(__file__).resolve().parents[1]
LAUNCHERS = ("local", "slurm", "submitit_local")
# Keys whose value may differ between the saved and the wanted config of the same run without it
# being another run: where it runs, how it is logged, and how far it goes (train.epochs: a run with
# fewer epochs than the profile asks is resumed to reach them; train.seeds_per_process: a seed stacked with
# others gives its curve alone, bit for bit at fp32, docs/stacked.md).
VOLATILE = ("run_dir", "resume", "device", "mlflow", "sweep", "train.progress", "train.torch_threads",
            "train.vector_env", "train.epochs", "train.seeds_per_process", "demos.data_dir", "demos.path")
OPTIONS = {"profile": "quick", "defs_dir": None, "jobs": "0", "launcher": "local", "runs_dir": "runs", "data_dir": None,
           "tracking_uri": "sqlite:///mlruns.db", "rerun_changed": "false", "dry_run": "false",
           "slurm_partition": None, "slurm_time_min": "720",
           "only": None, "seeds_per_job": None, "device": None, "precision": None}
DEVICES = ("cpu", "cuda", "auto")
PRECISIONS = ("fp32", "bf16")


class SweepError(Exception):
    """Bad input: printed as one line, exit code 2."""


def names(kind: str) -> list[str]:
    folder = HERE / "profiles" if kind == "profile" else HERE
    return sorted(p.stem for p in folder.glob("*.yaml"))


def load_yaml(kind: str, name: str) -> dict:
    valid = names(kind)
    if name not in valid:
        extra = ", all" if kind == "experiment" else ""
        raise SweepError(f"unknown {kind} {name!r}: use one of {', '.join(valid)}{extra}")
    folder = HERE / "profiles" if kind == "profile" else HERE
    return yaml.safe_load((folder / f"{name}.yaml").read_text())


# -- the grid ----------------------------------------------------------------------------------
def preset_uses_demos(algo: str) -> bool:
    preset = yaml.safe_load((ROOT / "experiments" / "conf" / "algo" / f"{algo}.yaml").read_text()) or {}
    return int((preset.get("demos") or {}).get("count", 0)) > 0


def cell_overrides(exp: dict) -> list[list[str]]:
    """Every grid point of an experiment as a list of Hydra overrides. Demo axes apply only to the
    methods whose preset uses demos, so ``ddpg`` and ``ddpg_her`` get one cell per task."""
    out, seen = [], set()
    axes = exp.get("axes") or {}
    for algo in exp["methods"]:
        keys = [k for k in axes if not (k.startswith("demos.") and not preset_uses_demos(algo))]
        for task in exp["tasks"]:
            for values in itertools.product(*(axes[k] for k in keys)):
                ov = [f"algo={algo}", f"task={task}"] + [f"{k}={_quote(v)}" for k, v in zip(keys, values)]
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
    state: str = "start"  # finished | resume | start | restart | changed
    done_epochs: int = 0
    why: str = ""
    device: str | None = None  # the sweep's device= option (where it runs: not part of the cell)

    @property
    def key(self) -> str:
        return f"{self.cell}#s{self.seed}"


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
    f = run_dir / "job.json"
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
    from experiments.train import compose

    from caher.tracking import cell_key

    profile = load_yaml("profile", profile_name)
    exps = {name: load_yaml("experiment", name) for name in experiments}
    every = {name: load_yaml("experiment", name) for name in names("experiment")}
    member: dict[str, set[str]] = {}  # cell -> every experiment (of all, not just these) holding it
    cells: dict[str, tuple[list[str], str]] = {}
    for name, exp in every.items():
        for ov in cell_overrides(exp):
            cfg = compose(ov)
            key = cell_key(cfg)
            member.setdefault(key, set()).add(name)
            if name in exps and key not in cells:
                cells[key] = (ov, cfg.algo, cfg.impl)
    runs = []
    # Seed-major, so that every cell has a run early in a sweep that is cut off.
    for seed, (key, (ov, algo, impl)) in itertools.product(profile["seeds"], cells.items()):
        epochs = int(profile["epochs"][key.split("/")[1]])
        prof = [f"train.epochs={epochs}", f"train.eval_episodes={profile['eval_episodes']}", *profile.get("overrides", [])]
        r = Run(cell=key, seed=int(seed), overrides=[*ov, *prof], epochs=epochs, algo=algo, impl=str(impl),
                experiments=sorted(member[key]))
        r.run_dir = Path(runs_dir) / profile_name / key.replace(":", "-") / f"s{seed}"
        runs.append(r)
    for r in runs:
        classify(r, data_dir)
    return runs


def comparable(cfg) -> dict:
    d = OmegaConf.to_container(OmegaConf.structured(cfg), resolve=False, enum_to_str=True)
    for key in VOLATILE:
        node, *rest = key.split(".")
        if rest:
            d.get(node, {}).pop(rest[0], None)
        else:
            d.pop(node, None)
    return d


def classify(r: Run, data_dir: str | None = None) -> None:
    """Set ``r.state`` from its run dir: the trainer's ``status.json`` and saved ``config.yaml``."""
    from caher.tracking import flatten
    from experiments.train import compose, load_saved

    status_file, saved = r.run_dir / "status.json", r.run_dir / "config.yaml"
    if not status_file.is_file() or not saved.is_file():
        r.state = "start"
        return
    st = json.loads(status_file.read_text())
    r.done_epochs = int(st.get("epoch", 0))
    want = comparable(compose([*r.overrides, f"seed={r.seed}"]))
    have = comparable(OmegaConf.to_object(load_saved(saved)))
    if want != have:
        w, h = flatten(want), flatten(have)
        diff = sorted(k for k in w.keys() | h.keys() if w.get(k) != h.get(k))
        r.state, r.why = "changed", ", ".join(diff[:4]) + (" ..." if len(diff) > 4 else "")
    elif st.get("status") == "FAILED":
        r.state, r.why = "restart", st.get("reason", "failed")
    elif st.get("status") == "FINISHED" and r.done_epochs >= r.epochs:
        r.state = "finished"
    elif resumable(r.run_dir):
        r.state = "resume"
    else:
        r.state = "start"


# -- running -----------------------------------------------------------------------------------
def command(r: Run | Job, profile: str, threads: int, tracking_uri: str, data_dir: str | None, demo_path: str | None,
            fresh: bool = False, resume: bool = False) -> list[str]:
    """The ``caher-train`` command of a run or a job: resuming it (its state is ``resume``, or ``resume=True``)
    or starting it (``fresh=True`` whatever its state). A K-seed job starts as its first seed with
    ``train.seeds_per_process=K`` and the run dir template ``<cell dir>/s{seed}``; it resumes from its first
    seed dir (caher.stacked.find_job finds the rest)."""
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


def execute(cmd: list[str], log_path: str) -> dict:
    """Run one ``caher-train`` command, its output to ``log_path``; start/end times and exit code."""
    Path(log_path).parent.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    with open(log_path, "a") as log:
        rc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT).returncode
    return {"start": t0, "end": time.time(), "rc": rc}


RUN_FILES = ("status.json", "config.yaml", "checkpoint.pt", "job.json", "train.log")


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


def resumable(run_dir: Path) -> bool:
    """A checkpoint to resume from: the latest, or the one kept before it (caher.checkpoint.prev_path),
    which caher-train falls back to when the latest is cut off or corrupt."""
    from caher.checkpoint import prev_path

    ck = run_dir / "checkpoint.pt"
    return ck.is_file() or prev_path(ck).is_file()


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


def smoke_demo_path(data_dir: str, task: str, quality: str, cap: int) -> Path:
    return Path(data_dir) / "demos" / "smoke" / f"{task}-{quality}-{cap}.npz"


def prepare_demos(runs: list[Run], profile: dict, data_dir: str, workers: int) -> dict[str, str]:
    """Build every demo set the runs need before any run starts (runs building the same set at
    once would race). Returns a demos.path per run key where the profile caps demo counts."""
    from experiments.train import compose

    from caher import demos as demo_lib

    cap = profile.get("demo_cap")
    paths: dict[str, str] = {}
    built: set[tuple] = set()
    for r in runs:
        if r.state in ("finished", "changed"):
            continue
        cfg = compose([*r.overrides, f"seed={r.seed}"])
        d = cfg.demos
        if d.path or d.count <= 0:
            continue
        quality = getattr(d.quality, "value", d.quality)
        if cap:
            p = smoke_demo_path(data_dir, cfg.task.name, quality, cap)
            if (cfg.task.name, quality, cap) not in built and not p.is_file():
                eps, meta = demo_lib.generate(cfg.task.name, quality, cap, seed=0, workers=1)
                demo_lib.save(p, eps, meta)
            built.add((cfg.task.name, quality, cap))
            paths[r.key] = str(p)
        elif (cfg.task.name, quality, d.count) not in built:
            demo_lib.ensure_standard(data_dir, cfg.task.name, quality, d.count, workers=workers, log=print)
            built.add((cfg.task.name, quality, d.count))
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


def estimate_s(procs: list[Job], profile: dict, jobs: int) -> float:
    """Seconds for these processes, ``jobs`` at a time: the profile's seconds per epoch of one run, times
    K x ``stacked_epoch_cost`` (seconds per seed-epoch in a K-seed job over one run's; 1 when unmeasured)."""
    per = profile.get("epoch_s", {})
    total = 0.0
    for job in procs:
        r, k = job.first, len(job.runs)
        epoch_s = per.get(r.algo, per.get("default", 60)) * (k * float(profile.get("stacked_epoch_cost", 1.0)) if k > 1 else 1)
        total += profile.get("start_s", 0) + (r.epochs - (r.done_epochs if r.state == "resume" else 0)) * epoch_s
    return total / max(1, jobs)


def print_plan(runs: list[Run], experiments: list[str], profile_name: str, profile: dict, jobs: int, launcher: str,
               rerun_changed: bool, seeds_per_job: int = 1) -> list[Job]:
    counts = {s: sum(r.state == s for r in runs) for s in ("finished", "resume", "start", "restart", "changed")}
    todo = [r for r in runs if r.state in ("resume", "start", "restart") or (rerun_changed and r.state == "changed")]
    cells = len({r.cell for r in runs})
    print(f"caher-sweep {','.join(experiments)} profile={profile_name} ({profile.get('description', '')})")
    print(f"  {len(runs)} runs = {cells} cells x {len(profile['seeds'])} seeds; finished {counts['finished']}, "
          f"to resume {counts['resume']}, to start {counts['start']}, failed to restart {counts['restart']}, "
          f"changed {counts['changed']}{' (to rerun)' if rerun_changed else ' (kept; rerun_changed=true reruns them)'}")
    if profile.get("demo_cap"):
        print(f"  demo counts capped at {profile['demo_cap']} episodes in this profile (the grid's count stays in the cell key)")
    for r in runs:
        if r.state == "changed":
            print(f"  changed: {r.key}: {r.why}")
        if r.state == "restart":
            print(f"  failed, restarting: {r.key}: {r.why}")
    procs = group_jobs(todo, seeds_per_job)
    stacked = sum(len(j.runs) for j in procs if len(j.runs) > 1)
    print(f"  {len(procs)} processes for {len(todo)} runs" + (f" ({stacked} runs in {sum(len(j.runs) > 1 for j in procs)} "
          f"stacked-seed jobs of up to {seeds_per_job} seeds; seeds_per_job=1 runs one seed per process)" if stacked
          else f" (one seed per process{'; seeds_per_job stacks only impl=core cells' if seeds_per_job > 1 else ''})"))
    est = estimate_s(procs, profile, jobs)
    dev = next((r.device for r in runs if r.device), None)
    print(f"  launcher {launcher}, {jobs} at a time{f', device={dev}' if dev else ''}; estimated {est / 60:.0f} min for "
          f"{len(todo)} runs{' (from CPU epoch times)' if dev == 'cuda' else ''}")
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

    def record(job: Job, res: dict) -> None:
        for r in job.runs:
            row = {"key": r.key, "run_dir": str(r.run_dir), "state": r.state, "job": job.name, **res}
            results.append(row)
            with open(journal, "a") as f:
                f.write(json.dumps(row) + "\n")
        if res["rc"] != 0:
            log = log_dir / _log_name(job)
            lines = [x for x in log.read_text(errors="replace").splitlines() if x.strip()] if log.is_file() else []
            bar.write(f"failed (exit {res['rc']}): {job.name}: {lines[-1][:200] if lines else res.get('error', '')}; log {log}")
        bar.update(len(job.runs))

    if launcher == "local":
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            futs = {pool.submit(execute, cmd, str(log_dir / _log_name(job))): job for job, cmd in cmds}
            for f in as_completed(futs):
                record(futs[f], f.result())
    else:
        import submitit

        folder = Path(runs_dir) / profile_name / "_submitit"
        if launcher == "slurm":
            ex = submitit.AutoExecutor(folder=folder, cluster="slurm")
            s = slurm or {}
            # slurm_signal_delay_s: the preemption/timeout signal comes early enough for a cycle to end
            ex.update_parameters(timeout_min=int(s.get("time_min", 720)), cpus_per_task=threads,
                                 slurm_partition=s.get("partition"), slurm_array_parallelism=jobs,
                                 slurm_signal_delay_s=300)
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


def torch_threads(jobs: int) -> int:
    """Torch threads per run, so that jobs x threads <= cores: 1 when the jobs fill the cores, else 0 (the
    trainer measures 1 and 2 threads and keeps the faster, since 2 threads are several times slower, not
    faster, when anything else holds the other core: caher.trainer.ThreadTuner)."""
    return 1 if (os.cpu_count() or 1) // jobs < 2 else 0


def _log_name(r: Run | Job) -> str:
    name = r.name if isinstance(r, Job) else r.key
    return name.replace("/", "_").replace(":", "-").replace("#", "_") + ".log"


# -- the command line ------------------------------------------------------------------------
def flag(value: str) -> bool:
    """A yes/no option's value (rerun_changed=, dry_run=)."""
    return value.lower() in ("1", "true", "yes")


def parse(argv: list[str]) -> tuple[list[str], dict[str, str]]:
    if not argv or "=" in argv[0] or argv[0].startswith("-"):
        raise SweepError(f"name an experiment first: caher-sweep <{'|'.join(names('experiment'))}|all> profile=... "
                         f"(options: {', '.join(OPTIONS)})")
    opts = dict(OPTIONS)
    for a in argv[1:]:
        k, sep, v = a.partition("=")
        if not sep or k not in OPTIONS:
            raise SweepError(f"unknown option {a!r}: use key=value with key one of {', '.join(OPTIONS)}")
        opts[k] = v
    global HERE
    HERE = Path(opts["defs_dir"]) if opts["defs_dir"] else BUILTIN
    if not HERE.is_dir():
        raise SweepError(f"defs_dir={HERE} is not a directory: point it to a folder of experiment YAMLs (with profiles/)")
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
    dev = device or "cpu"
    if dev == "auto":
        import torch

        dev = "cuda" if torch.cuda.is_available() else "cpu"
    try:
        check("bf16", dev)
    except ValueError as e:
        raise SweepError(f"{len(bf16)} runs ask for bf16: {e}; in a sweep, precision=fp32") from None


def run_sweep(argv: list[str]) -> list[dict]:
    experiments, o = parse(argv)
    profile = load_yaml("profile", o["profile"])
    if o["launcher"] not in LAUNCHERS:
        raise SweepError(f"unknown launcher {o['launcher']!r}: use one of {', '.join(LAUNCHERS)}")
    try:
        jobs = int(o["jobs"]) or (os.cpu_count() or 1)
    except ValueError:
        raise SweepError(f"jobs={o['jobs']!r} is not a number: use jobs=N with N >= 1 (0 = one per core)") from None
    if jobs < 1:
        raise SweepError(f"jobs={jobs}: use jobs=N with N >= 1 (0 = one per core)")
    data_dir = o["data_dir"] or os.environ.get("CAHER_DATA", "data")
    rerun_changed, dry_run = flag(o["rerun_changed"]), flag(o["dry_run"])
    runs = plan_runs(experiments, o["profile"], o["runs_dir"], data_dir)
    if o["only"]:  # a subset of the methods, e.g. only=ddpgfd,gail to rerun two of them
        keep = set(o["only"].split(","))
        unknown = keep - {r.algo for r in runs}
        if unknown:
            raise SweepError(f"only={o['only']}: {', '.join(sorted(unknown))} not in this sweep; use some of "
                             f"{', '.join(sorted({r.algo for r in runs}))}")
        runs = [r for r in runs if r.algo in keep]
    device = o["device"]
    if device is not None:
        if device not in DEVICES:
            raise SweepError(f"device={device}: use one of {', '.join(DEVICES)}")
        if device == "cuda" and o["launcher"] == "local" and not dry_run:
            import torch

            if not torch.cuda.is_available():
                raise SweepError("device=cuda but torch sees no CUDA device here: use device=cpu, or run on a GPU "
                                 "machine (launcher=slurm sends the runs to the cluster's)")
        for r in runs:
            r.device = device
    if o["precision"] is not None:  # every run's arithmetic (agent.precision), after the profile's overrides
        if o["precision"] not in PRECISIONS:
            raise SweepError(f"precision={o['precision']}: use one of {', '.join(PRECISIONS)}")
        for r in runs:
            r.overrides.append(f"agent.precision={o['precision']}")
    check_precision(runs, device)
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
    todo = print_plan(runs, experiments, o["profile"], profile, jobs, o["launcher"], rerun_changed, seeds_per_job)
    if dry_run or not todo:
        return []
    init_store(o["tracking_uri"], f"caher-{o['profile']}")
    demo_paths = prepare_demos([r for job in todo for r in job.runs], profile, data_dir, workers=os.cpu_count() or 1)
    slurm = {"partition": o["slurm_partition"], "time_min": o["slurm_time_min"], "cpus": 1}
    t0 = time.time()
    results = launch(todo, o["profile"], jobs, o["launcher"], o["tracking_uri"], o["data_dir"], demo_paths,
                     o["runs_dir"], slurm)
    failed = [r for r in results if r["rc"] != 0]
    print(f"caher-sweep: {len(results) - len(failed)} of {len(results)} runs ended well in {(time.time() - t0) / 60:.1f} min"
          + (f"; {len(failed)} failed (rerun the same command to restart them)" if failed else ""))
    return results


def main() -> None:
    try:
        results = run_sweep(sys.argv[1:])
    except SweepError as e:
        print(f"caher-sweep: error: {e}", file=sys.stderr)
        sys.exit(2)
    if any(r["rc"] != 0 for r in results):
        sys.exit(1)


if __name__ == "__main__":
    main()
