"""caher-sweep launcher=slurm through a real SLURM (tests/cluster/slurm-up: one node, real sbatch, slurmdbd
accounting) with the project-local PostgreSQL-backed MLflow tracking server as the store: Table 1's smoke sweep
to the end, a rerun that starts nothing and the report from the store; and a sweep whose jobs hit a real time
limit, are preempted (scancel --signal=USR2), are cancelled outright and lose the tracking server for a while,
which after a resubmit equals an undisturbed sweep metric for metric."""

from __future__ import annotations

import json
import math
import random
import re
import subprocess
import time
from pathlib import Path

import mlflow
import pytest
import yaml

pytestmark = pytest.mark.slurm

# Metrics that time the run (they differ between any two runs); every other metric must match exactly.
TIMING = re.compile(r"^(time/|wall_time_s$)")


def sweep_args(tmp_path: Path, uri: str, *args: str) -> list[str]:
    return ["-m", "experiments.sweep", *args, f"runs_dir={tmp_path}/runs", f"data_dir={tmp_path}/data",
            f"tracking_uri={uri}"]


def journal(runs_dir: Path, profile: str) -> list[dict]:
    path = runs_dir / profile / "sweep.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def store_runs(uri: str, experiment: str) -> list:
    client = mlflow.tracking.MlflowClient(uri)
    exp = client.get_experiment_by_name(experiment)
    return client.search_runs([exp.experiment_id], max_results=1000) if exp else []


def histories(uri: str, run) -> dict[str, list[tuple[int, float]]]:
    client = mlflow.tracking.MlflowClient(uri)
    return {k: sorted((m.step, m.value) for m in client.get_metric_history(run.info.run_id, k)) for k in run.data.metrics}


def test_table1_smoke_through_sbatch_to_the_end_a_rerun_starts_nothing_and_the_report_is_built(
        slurm_cluster, tracking_server, run_python, tmp_path):
    env = {"SLURM_CONF": str(slurm_cluster.conf)}
    uri = tracking_server.uri
    args = sweep_args(tmp_path, uri, "table1", "profile=smoke", "launcher=slurm", "jobs=2")
    before = {a["id"] for a in slurm_cluster.accounting()}
    t0 = time.monotonic()
    p = run_python(*args, cwd=tmp_path, env=env, timeout=1800, check=True)
    took = time.monotonic() - t0
    assert "10 runs = 10 cells x 1 seed" in p.stdout and "launcher slurm" in p.stdout, p.stdout
    assert "caher-sweep: 10 of 10 runs ended well" in p.stdout, p.stdout[-3000:]
    # every run was a job of this cluster, and its accounting says so (sacct answers: slurmdbd)
    jobs = [a for a in slurm_cluster.accounting() if a["id"] not in before]
    assert len(jobs) == 10 and {a["state"] for a in jobs} == {"COMPLETED"}, jobs
    assert all(re.fullmatch(r"\d+_\d+", a["id"]) for a in jobs), jobs  # one job array
    rows = journal(tmp_path / "runs", "smoke")
    assert len(rows) == 10 and all(r["rc"] == 0 for r in rows)
    runs = store_runs(uri, "caher-smoke")
    assert len(runs) == 10 and {r.info.status for r in runs} == {"FINISHED"}
    assert {r.data.tags["caher.algo"] for r in runs} == {"gail", "ddpg", "ddpg_her", "ddpgfd", "td3_caher"}
    for r in runs:
        assert [s for s, _ in histories(uri, r)["env_steps"]] == [1], r.data.tags["caher.cell"]

    t1 = time.monotonic()
    again = run_python(*args, cwd=tmp_path, env=env, timeout=600, check=True)
    rerun_s = time.monotonic() - t1
    assert "finished 10, to resume 0, to start 0" in again.stdout and "nothing to train" in again.stdout, again.stdout
    assert len([a for a in slurm_cluster.accounting() if a["id"] not in before]) == 10  # nothing submitted
    assert len(store_runs(uri, "caher-smoke")) == 10

    out = tmp_path / "report"
    rep = run_python("-m", "reports.cli", "build", "--profile", "smoke", "--tracking-uri", uri, "--out", out, "--no-log",
                     cwd=tmp_path, timeout=900, check=True)
    index = (out / "index.md").read_text()
    assert "finished runs: 10" in index and "experiment caher-smoke" in index, index[:2000]
    assert (out / "index.html").is_file() and (out / "table1.md").is_file(), rep.stdout
    table = (out / "table1.md").read_text()
    assert "DDPGfD" in table and "GAIL" in table
    print(f"\n[slurm] cluster up {slurm_cluster.up_s:.1f} s, tracking server {tracking_server.started_s:.1f} s; "
          f"table1 smoke through sbatch {took:.0f} s, rerun {rerun_s:.0f} s, report {time.monotonic() - t1 - rerun_s:.0f} s")


# -- faults -----------------------------------------------------------------------------------------------------
SEED = 2024  # the moments of the faults
DELAY_S = 100  # slurm_signal_delay_s of the fault sweep (its time limit: 10 min, never reached by itself)
PROFILE = "faults"
OVERRIDES = ["train.episodes_per_epoch=4", "train.updates_per_cycle=40"]


def fault_defs(d: Path, epochs_long: int, epochs_short: int) -> Path:
    """Two experiments: ``long`` (td3_her on Push: the run that hits the time limit, is preempted and loses the
    store as it ends) and ``short`` (td3_her and ddpg_her on Reach: one cancelled outright, one undisturbed)."""
    (d / "profiles").mkdir(parents=True, exist_ok=True)
    (d / "faults_long.yaml").write_text(yaml.safe_dump({"methods": ["td3_her"], "tasks": ["push"], "axes": {}}))
    (d / "faults_short.yaml").write_text(yaml.safe_dump({"methods": ["td3_her", "ddpg_her"], "tasks": ["reach"],
                                                         "axes": {}}))
    (d / "profiles" / f"{PROFILE}.yaml").write_text(yaml.safe_dump({
        "description": "the fault test's", "seeds": [0], "epochs": {"push": epochs_long, "reach": epochs_short},
        "eval_episodes": 2, "overrides": OVERRIDES, "epoch_s": {"default": 2}}))
    return d


def epoch_seconds(run_python, tmp_path: Path) -> float:
    """Seconds per epoch of the long run's config here (a 3-epoch run): the run that meets the time limit must
    still be training when the signal comes, up to 30 s after the limit is set (slurmctld checks limits every
    30 s)."""
    uri = f"sqlite:///{tmp_path}/calibrate.db"
    run_python("-m", "experiments.train", "algo=td3_her", "task=push", "train.epochs=3", "train.eval_episodes=2",
               *OVERRIDES, "train.progress=false", "train.torch_threads=1", f"mlflow.tracking_uri={uri}",
               f"hydra.run.dir={tmp_path}/calibrate", cwd=tmp_path, timeout=600, check=True)
    (run,) = store_runs(uri, "caher")
    wall = [v for _, v in histories(uri, run)["wall_time_s"]]
    return (wall[2] - wall[0]) / 2


def status(run_dir: Path) -> dict:
    for _ in range(20):
        try:
            return json.loads((run_dir / "status.json").read_text())
        except FileNotFoundError:
            return {}
        except ValueError:  # being replaced
            time.sleep(0.05)
    return {}


def epoch(run_dir: Path) -> int:
    return int(status(run_dir).get("epoch", 0))


def job_id(run_dir: Path) -> str | None:
    """The SLURM job (array task, as squeue names it: 12_0) whose caher-train trains ``run_dir`` now."""
    for q in Path("/proc").iterdir():
        if not q.name.isdigit():
            continue
        try:
            cmd = (q / "cmdline").read_bytes().split(b"\0")
            env = dict(x.split(b"=", 1) for x in (q / "environ").read_bytes().split(b"\0") if b"=" in x)
        except OSError:
            continue
        if b"experiments.train" in cmd and any(str(run_dir).encode() in a for a in cmd) and b"SLURM_ARRAY_JOB_ID" in env:
            return f"{env[b'SLURM_ARRAY_JOB_ID'].decode()}_{env[b'SLURM_ARRAY_TASK_ID'].decode()}"
    return None


def resumed_from(log: Path, run_dir: Path) -> list[int]:
    """The epochs caher-train said it resumed ``run_dir`` from, in order (caher.trainer: "resuming DIR from epoch N")."""
    text = log.read_text(errors="replace") if log.is_file() else ""
    return [int(m) for m in re.findall(rf"resuming {re.escape(str(run_dir))} from epoch (\d+)", text)]


def wait_until(what: str, cond, timeout: float, proc=None, step: float = 0.2):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = cond()
        if v:
            return v
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the sweep ended (exit {proc.returncode}) before {what}")
        time.sleep(step)
    raise AssertionError(f"timed out waiting for {what}")


def test_a_sweep_through_time_limit_preemption_cancel_and_store_outage_equals_an_undisturbed_one(
        slurm_cluster, tracking_server, run_python, tmp_path, monkeypatch):
    """One sweep of three runs on the cluster, faults at moments drawn from a fixed seed:

    * the long run meets a real time limit (its limit lowered with scontrol; slurmctld sends the signal
      slurm_signal_delay_s before it), is requeued from its checkpoint, then is preempted
      (scancel --signal=USR2) and requeued again; both times it resumes from its checkpoint, not epoch 1, within
      the same sweep; the tracking server is stopped before its last epochs and started only after it ended;
    * one short run is cancelled outright (scancel): its job ends, the sweep reports it;
    * the other short run is undisturbed.

    A resubmit (the same caher-sweep) resumes the cancelled run and sends the long run's waiting records; then
    every run equals the same sweep run undisturbed (launcher=local), metric for metric, each epoch once, and no
    run is left RUNNING."""
    from experiments import launch, plan

    rng = random.Random(SEED)
    t_start = time.monotonic()
    epoch_s = epoch_seconds(run_python, tmp_path)
    a1 = rng.randint(1, 2)  # the long run's epoch when its time limit is lowered
    a2 = rng.randint(1, 2)  # epochs after its resume when it is preempted
    o1 = rng.randint(1, 2)  # epochs before its end when the store goes away
    b1 = rng.randint(2, 4)  # the cancelled run's epoch
    lag = [rng.uniform(0, 1.0) for _ in range(4)]  # within the epoch, seconds after it was seen
    outage_s = rng.uniform(4, 10)  # at least this long, and until the long run ended
    # long enough that the time limit's signal (up to 30 s after the limit is set) finds it training
    epochs_long = a1 + a2 + o1 + 3 + math.ceil(35 / max(epoch_s, 0.2))
    epochs_short = 8
    d = fault_defs(tmp_path / "defs", epochs_long, epochs_short)
    monkeypatch.setattr(plan, "HERE", d)
    planned = plan.plan_runs(["faults_long", "faults_short"], PROFILE, tmp_path / "runs")
    by_algo_task = {(r.algo, r.cell.split("/")[1]): r for r in planned}
    long_dir = by_algo_task["td3_her", "push"].run_dir
    cancel_dir = by_algo_task["td3_her", "reach"].run_dir
    quiet_dir = by_algo_task["ddpg_her", "reach"].run_dir
    log_dir = tmp_path / "runs" / PROFILE / "_logs"
    long_log = log_dir / launch._log_name(by_algo_task["td3_her", "push"])
    common = ["faults_long,faults_short", f"profile={PROFILE}", f"defs_dir={d}", "jobs=2", "probe=false"]

    # the undisturbed sweep
    ref = tmp_path / "ref"
    run_python("-m", "experiments.sweep", *common, "launcher=local", f"runs_dir={ref}/runs", f"data_dir={tmp_path}/data",
               f"tracking_uri=sqlite:///{ref}/mlruns.db", cwd=tmp_path, timeout=1800, check=True)
    t_ref = time.monotonic()

    # the same sweep through SLURM, with faults
    env = {"SLURM_CONF": str(slurm_cluster.conf)}
    uri = tracking_server.uri
    args = sweep_args(tmp_path, uri, *common, "launcher=slurm", "slurm_time_min=10", f"slurm_signal_delay_s={DELAY_S}")
    out_file = open(tmp_path / "sweep.out", "w")
    proc = run_python(*args, cwd=tmp_path, env=env, popen=dict(stdout=out_file, stderr=subprocess.STDOUT, text=True))
    events: list[str] = []
    try:
        with slurm_cluster.releaser(time_limit=10) as releaser:
            # the cancel: the short td3_her run, at epoch b1
            cancelled = wait_until("the cancel's epoch", lambda: epoch(cancel_dir) >= b1 and job_id(cancel_dir), 900, proc)
            time.sleep(lag[0])
            slurm_cluster.cmd("scancel", cancelled)
            events.append(f"cancelled {cancelled} at epoch {epoch(cancel_dir)}")

            # the time limit: lowered to the next whole minute at least 50 s away; the signal is due at once
            # (DELAY_S before it) and comes at slurmctld's next time-limit check (every 30 s)
            long_job = wait_until("the time limit's epoch", lambda: epoch(long_dir) >= a1 and job_id(long_dir), 900, proc)
            time.sleep(lag[1])
            (j,) = [x for x in slurm_cluster.queue() if x["id"] == long_job]
            limit = math.ceil((j["elapsed_s"] + 50) / 60)
            slurm_cluster.cmd("scontrol", "update", f"jobid={long_job}", f"TimeLimit={limit}")
            at_limit = epoch(long_dir)
            events.append(f"time limit of {long_job} set to {limit} min at {j['elapsed_s']} s, epoch {at_limit}")
            wait_until("the resume after the time limit", lambda: len(resumed_from(long_log, long_dir)) >= 1, 600, proc)
            first_resume = resumed_from(long_log, long_dir)[0]
            events.append(f"resumed from epoch {first_resume}")

            # the preemption, a2 epochs after the resume
            wait_until("the preemption's epoch", lambda: epoch(long_dir) >= first_resume + a2 and job_id(long_dir), 900, proc)
            time.sleep(lag[2])
            at_preempt = epoch(long_dir)
            slurm_cluster.cmd("scancel", "--signal=USR2", job_id(long_dir) or long_job)
            events.append(f"USR2 to {long_job} at epoch {at_preempt}")
            wait_until("the resume after the preemption", lambda: len(resumed_from(long_log, long_dir)) >= 2, 600, proc)

            # the outage: o1 epochs before the long run's end, the other runs done; until it ended
            wait_until("the outage's epoch", lambda: epoch(long_dir) >= epochs_long - o1 and status(quiet_dir).get(
                "status") == "FINISHED" and job_id(cancel_dir) is None, 900, proc)
            time.sleep(lag[3])
            t_out = time.monotonic()
            tracking_server.stop_mlflow()
            events.append(f"tracking server stopped at epoch {epoch(long_dir)} of {epochs_long}")
            wait_until("the long run's end", lambda: status(long_dir).get("status") == "FINISHED", 900, proc)
            time.sleep(max(0.0, outage_s - (time.monotonic() - t_out)))
            restart_s = tracking_server.start()
            events.append(f"tracking server back after {time.monotonic() - t_out:.0f} s ({restart_s:.0f} s to start)")
            proc.wait(timeout=900)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        out_file.close()
    out = (tmp_path / "sweep.out").read_text()
    t_first = time.monotonic()
    print("\n[faults] " + "; ".join(events) + f"; released {releaser.released}")
    assert proc.returncode == 1 and "2 of 3 runs ended well" in out, out[-3000:]
    rows = {Path(r["run_dir"]): r for r in journal(tmp_path / "runs", PROFILE)}
    # the long run: requeued twice from its checkpoint (time limit, preemption), finished within this sweep
    assert rows[long_dir]["rc"] == 0 and rows[long_dir]["requeues"] == 2, rows[long_dir]
    resumes = resumed_from(long_log, long_dir)
    assert len(resumes) == 2 and resumes[0] >= at_limit >= 1 and resumes[1] >= at_preempt > resumes[0], (resumes, events)
    text = long_log.read_text()
    assert "preempted; requeued (1)" in text and "preempted; requeued (2)" in text
    assert status(long_dir)["status"] == "FINISHED" and (long_dir / "mlflow-spool").is_dir()  # its end waits
    long_err = "".join(f.read_text() for f in (tmp_path / "runs" / PROFILE / "_submitit").glob(
        f"*/{long_job}_0_log.err"))
    assert long_err.count("Caught signal SIGUSR2") == 2, long_err[-2000:]
    # the cancelled run: its job ended, counted as failed, resumable
    assert rows[cancel_dir]["rc"] != 0 and status(cancel_dir)["epoch"] < epochs_short
    acct = {a["id"]: a["state"] for a in slurm_cluster.accounting()}
    assert acct[cancelled].startswith("CANCELLED"), acct
    assert rows[quiet_dir]["rc"] == 0

    # the resubmit
    again = run_python(*args, cwd=tmp_path, env=env, timeout=1800, check=True)
    t_again = time.monotonic()
    assert "to resume 2, to start 0" in again.stdout and "2 of 2 runs ended well" in again.stdout, again.stdout[-3000:]
    assert resumed_from(log_dir / launch._log_name(by_algo_task["td3_her", "reach"]), cancel_dir)[-1] >= b1

    # equal to the undisturbed sweep, metric for metric, each epoch once; nothing RUNNING, nothing waiting
    want = {(r.data.tags["caher.cell"], r.data.tags["caher.seed"]): r for r in store_runs(f"sqlite:///{ref}/mlruns.db",
                                                                                        f"caher-{PROFILE}")}
    have = store_runs(uri, f"caher-{PROFILE}")
    assert len(want) == 3 and len(have) == 3, [(r.data.tags["caher.cell"], r.info.status) for r in have]
    dirs = {status(x)["mlflow_run_id"]: x for x in (long_dir, cancel_dir, quiet_dir)}
    for r in have:
        key = (r.data.tags["caher.cell"], r.data.tags["caher.seed"])
        assert r.info.status == "FINISHED", key
        run_dir = dirs[r.info.run_id]
        assert not (run_dir / "mlflow-spool").exists(), key
        got, ref_h = histories(uri, r), histories(f"sqlite:///{ref}/mlruns.db", want[key])
        assert set(got) == set(ref_h), key
        n = epochs_long if run_dir == long_dir else epochs_short
        for k in got:
            assert [s for s, _ in got[k]] == list(range(1, n + 1)), (key, k)  # each epoch once
            if not TIMING.match(k):
                assert got[k] == ref_h[k], (key, k)
    print(f"[faults] epoch {epoch_s:.2f} s, long run {epochs_long} epochs; undisturbed sweep {t_ref - t_start:.0f} s "
          f"(with the calibration), faulted sweep {t_first - t_ref:.0f} s, resubmit {t_again - t_first:.0f} s")
