"""Running a sweep's processes: the demo sets built first, the MLflow store opened once, then each job's
``caher-train`` command on this machine (a pool of processes) or through submitit (a SLURM cluster, or its
local executor), stoppable and resumable."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from caher import options
from caher.identity import RUN_FILES, resumable
from experiments.plan import ROOT, Job, Run, SweepError, override_value


class SweepStopped(Exception):
    """A stop signal ended the sweep (its runs resumable): printed as one line, exit code 128 + the signal
    (130 for Ctrl-C, 143 for SIGTERM)."""

    def __init__(self, message: str, signum: int = signal.SIGTERM):
        super().__init__(message)
        self.signum = signum


def stop_summary(results: list[dict], signum: int, not_started: int = 0, rerun: str = "") -> str:
    """What a stop left, in one line: the runs that finished, those cut off (resumed, or started again where
    they had no checkpoint yet, by the same command: ``rerun``, as the hint prints it) and those not started;
    real failures before the stop too."""
    done = sum(r["rc"] == 0 for r in results)
    waiting = not_started + sum(r.get("start") is None for r in results)
    failed = sum(bool(r.get("failed")) for r in results)
    cut = len(results) + not_started - done - waiting - failed
    name = signal.Signals(signum).name if signum in signal.Signals._value2member_map_ else f"signal {signum}"
    return (f"stopped by {name}: {done} finished, {cut} cut off (resume on rerun), {waiting} not started"
            + (f", {failed} failed before the stop" if failed else "") + "; rerun the same command to resume them"
            + (f": {rerun}" if rerun else ""))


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
          f"sweep.experiments={override_value(','.join(r.experiments))}", f"sweep.profile={profile}", f"run_dir={run_dir}",
          *([f"train.seeds_per_process={k}"] if k > 1 else [])]
    if data_dir:
        ov.append(f"demos.data_dir={data_dir}")
    if demo_path:
        ov.append(f"demos.path={demo_path}")
    if r.state == "extend" and not fresh:  # from another profile's run: its dir (a job: the folder of its seed dirs)
        ov.append(f"extend_from={r.source if k == 1 else r.source.parent}")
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




def launch(todo: list[Job], profile_name: str, jobs: int, launcher: str, tracking_uri: str, data_dir: str | None,
           demo_paths: dict[str, str], runs_dir: str, slurm: dict | None = None, rerun: str = "",
           after=None) -> list[dict]:
    """Run the jobs, ``jobs`` at a time, through ``launcher``; a result row per run. ``rerun``: the command that
    resumes them, for the hint a stop prints (caher-sweep's :func:`experiments.sweep.rerun_command`). ``after(job)``:
    called as each job ends well (caher-sweep's export_to), the line it returns printed."""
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
        elif after is not None and res["rc"] == 0:
            said = after(job)
            if said:
                bar.write(said)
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
            raise SweepStopped(stop_summary(results, local.signum, rerun=rerun), signum=local.signum)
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
    time_min = options.whole("slurm_time_min", o["slurm_time_min"], 1, "slurm_time_min=720")
    delay = options.whole("slurm_signal_delay_s", o["slurm_signal_delay_s"], 0, "slurm_signal_delay_s=300")
    if delay >= time_min * 60:
        raise SweepError(f"slurm_time_min={time_min}, slurm_signal_delay_s={delay}: the signal comes before the time "
                         "limit (slurm_signal_delay_s < 60 x slurm_time_min)")
    return {"partition": o["slurm_partition"], "time_min": time_min, "signal_delay_s": delay, "cpus": 1}


def torch_threads(jobs: int) -> int:
    """Torch threads per run, so that jobs x threads <= cores: 1 when the jobs fill the cores, else 0 (the
    trainer measures 1 and 2 threads and keeps the faster, since 2 threads are several times slower, not
    faster, when anything else holds the other core: caher.trainer.ThreadTuner)."""
    return 1 if (os.cpu_count() or 1) // jobs < 2 else 0


def _log_name(r: Run | Job) -> str:
    name = r.name if isinstance(r, Job) else r.key
    return name.replace("/", "_").replace(":", "-").replace("#", "_") + ".log"


