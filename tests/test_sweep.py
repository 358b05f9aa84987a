"""caher-sweep: plans, skip/resume/restart, parallel jobs, submitit, shared cells, tags, bad input."""

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import mlflow
import pytest
import yaml

from experiments import launch, plan, sweep

TAGS = ("caher.experiment", "caher.profile", "caher.cell", "caher.seed", "caher.algo", "caher.task",
        "caher.demo_quality", "caher.demo_count", "caher.ratio", "caher.action_l2", "caher.git_commit",
        "caher.git_dirty")


def defs(tmp_path, epochs=1, seeds=(0, 1), methods=("td3_her",), counts=None):
    """A folder with one tiny experiment ("tiny": methods x push/reach) and one tiny profile."""
    d = tmp_path / "defs"
    (d / "profiles").mkdir(parents=True, exist_ok=True)
    exp = {"methods": list(methods), "tasks": ["reach", "push"], "axes": {}}
    if counts:
        exp["axes"] = {"demos.count": counts}
    (d / "tiny.yaml").write_text(yaml.safe_dump(exp))
    prof = {"seeds": list(seeds), "epochs": {"push": epochs, "reach": epochs}, "eval_episodes": 2, "demo_cap": 20,
            "overrides": ["train.episodes_per_epoch=2", "train.updates_per_cycle=5"], "epoch_s": {"default": 2}}
    (d / "profiles" / "tiny.yaml").write_text(yaml.safe_dump(prof))
    return d


@pytest.fixture
def sweep_cli(run_python, tmp_path):
    """``sweep_cli(*args, check=True, **popen)``: caher-sweep with the test's runs dir, store and data dir in tmp_path;
    with Popen keyword arguments (``start_new_session=True``), started and returned, stdout and stderr in one pipe."""
    def run(*args, check=True, **popen):
        cmd = ["-m", "experiments.sweep", *args, f"runs_dir={tmp_path}/runs", f"tracking_uri=sqlite:///{tmp_path}/mlruns.db",
               f"data_dir={tmp_path}/data"]
        if popen:
            return run_python(*cmd, popen=dict(stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **popen))
        return run_python(*cmd, timeout=900, check=check)
    return run


def store_runs(tmp_path, experiment="caher-tiny"):
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/mlruns.db")
    return mlflow.search_runs(experiment_names=[experiment])


def journal(tmp_path, profile="tiny"):
    path = tmp_path / "runs" / profile / "sweep.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def test_two_cells_two_seeds_run_two_at_once_with_tags_and_a_rerun_starts_nothing(tmp_path, sweep_cli):
    d = defs(tmp_path)
    p = sweep_cli("tiny", "profile=tiny", "jobs=2", f"defs_dir={d}")
    assert "4 runs = 2 cells x 2 seeds" in p.stdout and "to start 4" in p.stdout
    df = store_runs(tmp_path)
    assert len(df) == 4 and set(df["status"]) == {"FINISHED"}
    assert set(df["tags.caher.cell"]) == {"td3_her/reach/none/n0/r-/l0", "td3_her/push/none/n0/r-/l0"}
    assert sorted(df["tags.caher.seed"]) == ["0", "0", "1", "1"]
    for tag in TAGS:
        assert df[f"tags.{tag}"].notna().all() and (df[f"tags.{tag}"] != "").all(), tag
    assert set(df["tags.caher.profile"]) == {"tiny"} and set(df["tags.caher.experiment"]) == {"tiny"}
    # the run dir follows from the key
    assert (tmp_path / "runs/tiny/td3_her/push/none/n0/r-/l0/s1/status.json").is_file()
    # JOBS=2: two runs were going at the same time
    spans = sorted((j["start"], j["end"]) for j in journal(tmp_path))
    assert len(spans) == 4
    assert any(b[0] < a[1] for a, b in zip(spans, spans[1:])), spans
    # the second sweep finds every run finished and starts nothing
    again = sweep_cli("tiny", "profile=tiny", "jobs=2", f"defs_dir={d}")
    assert "finished 4, to resume 0, to start 0" in again.stdout
    assert len(journal(tmp_path)) == 4 and len(store_runs(tmp_path)) == 4
    # a changed grid is reported, not silently reused; rerun_changed=true reruns it
    prof = yaml.safe_load((d / "profiles/tiny.yaml").read_text())
    prof["eval_episodes"] = 3
    (d / "profiles/tiny.yaml").write_text(yaml.safe_dump(prof))
    changed = sweep_cli("tiny", "profile=tiny", f"defs_dir={d}", "dry_run=true")
    assert "changed 4" in changed.stdout and "train.eval_episodes" in changed.stdout


def test_runs_finished_in_a_committed_csv_are_not_trained_again_on_another_machine(tmp_path, sweep_cli, run_python,
                                                                                  capsys):
    """committed=: a grid's runs exported on one machine (caher-report export) count as done on another, by
    config digest; a changed config, a missing seed or too few epochs are trained."""
    import pandas as pd

    d = defs(tmp_path, seeds=(0, 1))
    (d / "tiny.yaml").write_text(yaml.safe_dump({"methods": ["td3_her"], "tasks": ["reach"], "axes": {}}))
    sweep_cli("tiny", "profile=tiny", "jobs=2", f"defs_dir={d}")
    csv = tmp_path / "results" / "runs.csv"
    run_python("-m", "reports.cli", "export", "--profile", "tiny", "--tracking-uri", f"sqlite:///{tmp_path}/mlruns.db",
               "-o", str(csv), check=True)
    df = pd.read_csv(csv, dtype=str)
    assert df["config_digest"].str.fullmatch(r"[0-9a-f]{16}").all() and df.groupby("seed")["config_digest"].nunique().eq(1).all()

    def elsewhere(*args):  # a machine with an empty runs dir and store (its plans in this process)
        capsys.readouterr()
        sweep.run_sweep(["tiny", "profile=tiny", f"defs_dir={d}", "dry_run=true", "probe=false",
                         f"runs_dir={tmp_path}/other", f"tracking_uri=sqlite:///{tmp_path}/other.db",
                         f"data_dir={tmp_path}/data", *args])
        return capsys.readouterr().out

    assert "to start 2" in elsewhere()
    out = elsewhere(f"committed={tmp_path / 'results'}")
    assert "finished 2 (2 in committed CSVs)" in out and "to start 0" in out and "nothing to train" in out
    df[df["seed"] == "0"].to_csv(tmp_path / "seed0.csv", index=False)
    assert "finished 1 (1 in committed CSVs), to resume 0, to start 1" in elsewhere(f"committed={tmp_path}/seed0.csv")
    prof = yaml.safe_load((d / "profiles/tiny.yaml").read_text())
    prof["epochs"] = {"reach": 2, "push": 2}  # more epochs than the committed runs reached
    (d / "profiles/tiny.yaml").write_text(yaml.safe_dump(prof))
    assert "to start 2" in elsewhere(f"committed={csv}")
    prof["epochs"], prof["eval_episodes"] = {"reach": 1, "push": 1}, 3  # another run
    (d / "profiles/tiny.yaml").write_text(yaml.safe_dump(prof))
    assert "to start 2" in elsewhere(f"committed={csv}")
    bad = run_python("-m", "experiments.sweep", "tiny", "profile=tiny", f"defs_dir={d}", "dry_run=true",
                     f"committed={tmp_path}/nothing.csv", check=False)
    assert bad.returncode == 2 and "committed=" in bad.stderr and "no such CSV" in bad.stderr


def test_a_run_killed_mid_sweep_resumes_into_the_same_mlflow_run_each_epoch_logged_once(tmp_path, sweep_cli):
    d = defs(tmp_path, epochs=3, seeds=(0,))
    (d / "tiny.yaml").write_text(yaml.safe_dump({"methods": ["td3_her"], "tasks": ["reach"], "axes": {}}))
    proc = sweep_cli("tiny", "profile=tiny", "jobs=1", f"defs_dir={d}", start_new_session=True)
    status = tmp_path / "runs/tiny/td3_her/reach/none/n0/r-/l0/s0/status.json"
    deadline = time.time() + 300
    while time.time() < deadline and not (status.is_file() and json.loads(status.read_text())["epoch"] >= 1):
        time.sleep(0.2)
    assert status.is_file(), proc.stdout.read() if proc.poll() is not None else "no status.json"
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its training run, at once
    proc.wait()
    first = json.loads(status.read_text())
    assert first["epoch"] < 3, "the run ended before the kill: make it longer"
    p = sweep_cli("tiny", "profile=tiny", "jobs=1", f"defs_dir={d}")
    assert "to resume 1" in p.stdout
    df = store_runs(tmp_path)
    assert len(df) == 1 and df["run_id"][0] == first["mlflow_run_id"] and df["status"][0] == "FINISHED"
    client = mlflow.tracking.MlflowClient()
    for key in ("env_steps", "eval/success_rate", "train/critic_loss"):
        steps = [m.step for m in client.get_metric_history(df["run_id"][0], key)]
        assert sorted(steps) == [1, 2, 3], (key, steps)


def test_sigterm_to_the_sweep_alone_stops_its_runs_resumable_and_starts_no_more(tmp_path, sweep_cli):
    """A kill of caher-sweep alone (not its process group: a scheduler's or a shell's kill PID) is passed on to
    its caher-train processes, which stop at a cycle boundary (PREEMPTED), none left running; jobs not yet
    started do not start; the same command resumes."""
    d = defs(tmp_path, epochs=40, seeds=(0, 1))
    (d / "tiny.yaml").write_text(yaml.safe_dump({"methods": ["td3_her"], "tasks": ["reach"], "axes": {}}))
    proc = sweep_cli("tiny", "profile=tiny", "jobs=1", f"defs_dir={d}", start_new_session=True)
    cell = tmp_path / "runs/tiny/td3_her/reach/none/n0/r-/l0"
    status = cell / "s0/status.json"
    deadline = time.time() + 300
    while time.time() < deadline and not (status.is_file() and json.loads(status.read_text())["epoch"] >= 1):
        time.sleep(0.2)
    assert status.is_file(), proc.stdout.read() if proc.poll() is not None else "no status.json"
    def trainers():  # caher-train and the collection workers it forked, still alive
        return [q.name for q in Path("/proc").iterdir() if q.name.isdigit() and "experiments.train" in _cmdline(q)
                and str(cell) in _cmdline(q) and "zombie" not in _status(q)]

    assert trainers()
    proc.send_signal(signal.SIGTERM)  # the sweep's pid only
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 128 + signal.SIGTERM, out[-2000:]
    last = out.splitlines()[-1]
    assert "rerun the same command to resume them: caher-sweep tiny " in last and f" defs_dir={d} " in last, last
    assert f" runs_dir={tmp_path}/runs " in last, last
    deadline = time.time() + 30
    while trainers() and time.time() < deadline:
        time.sleep(0.5)
    assert not trainers()
    st = json.loads(status.read_text())
    assert st["status"] == "PREEMPTED" and st["epoch"] < 40
    assert not (cell / "s1").exists()  # the second seed's job was not started
    p = sweep_cli("tiny", "profile=tiny", "jobs=1", f"defs_dir={d}", "dry_run=true")
    assert "to resume 1, to start 1" in p.stdout, p.stdout


def test_submitit_local_executor_runs_one_grid_point_end_to_end(tmp_path, sweep_cli):
    d = defs(tmp_path, seeds=(0,))
    (d / "tiny.yaml").write_text(yaml.safe_dump({"methods": ["ddpg"], "tasks": ["reach"], "axes": {}}))
    p = sweep_cli("tiny", "profile=tiny", "launcher=submitit_local", f"defs_dir={d}")
    assert "1 of 1 runs ended well" in p.stdout
    df = store_runs(tmp_path)
    assert len(df) == 1 and df["status"][0] == "FINISHED" and df["tags.caher.cell"][0].startswith("ddpg/reach/none/n0/r-/l")
    assert list((tmp_path / "runs/tiny/_submitit").glob("*/*_result.pkl"))  # a folder of this sweep's own


def test_cells_shared_by_table1_and_table2_are_planned_once(tmp_path, capsys):
    sweep.run_sweep(["table1,table2", "profile=smoke", f"runs_dir={tmp_path}/runs", "dry_run=true"])
    out = capsys.readouterr().out
    # 10 cells in table1, 10 in table2, ddpg and ddpg_her x 2 tasks shared
    assert "16 runs = 16 cells x 1 seed;" in out
    runs = plan.plan_runs(["table1", "table2"], "smoke", tmp_path / "runs")
    by_cell = {r.cell: r for r in runs}
    assert len(by_cell) == len(runs) == 16
    assert by_cell["ddpg_her/push/none/n0/r-/l1"].experiments == ["table1", "table2"]
    assert by_cell["td3_caher/push/low/n2000/r1:1/l1"].experiments == ["demos", "ratio", "table2"]
    assert by_cell["gail/push/low/n2000/r1:1/l0"].experiments == ["table2"]
    # td3_caher 2000 high 1:1 lambda=1 is in four experiments, one set of runs
    assert by_cell["td3_caher/pick_and_place/high/n2000/r1:1/l1"].experiments == ["demos", "lambda", "ratio", "table1"]


def test_a_plan_composes_each_run_as_caher_train_would_and_skips_cells_no_grid_of_it_can_share(tmp_path, monkeypatch):
    """A run's config is its cell's under the profile, composed once, with its seed: the same as composing its
    overrides with ``seed=``. The cells of other grids are composed only where they may be one of the plan's
    (same algo and task): a grid of one's own composes none of the built-in grids' cells."""
    from experiments import train

    runs = plan.plan_runs(["table1"], "quick", tmp_path / "runs")
    for r in runs:
        if r.seed == 2 and r.algo in ("td3_caher", "ddpgfd", "gail"):
            assert r.config() == train.compose([*r.overrides, f"seed={r.seed}"]), r.key
    assert {r.config().seed for r in runs} == {0, 1, 2}
    d = defs(tmp_path, seeds=(0,))
    monkeypatch.setattr(plan, "HERE", d)
    composed = []
    real = train.compose
    monkeypatch.setattr(train, "compose", lambda ov=(): composed.append(list(ov)) or real(ov))
    plan.composed.cache_clear()
    runs = plan.plan_runs(["tiny"], "tiny", tmp_path / "runs")
    assert sorted(r.cell for r in runs) == ["td3_her/push/none/n0/r-/l0", "td3_her/reach/none/n0/r-/l0"]
    cells = [ov for ov in composed if any(o.startswith("algo=") for o in ov) and any(o.startswith("task=") for o in ov)
             and not any(o.startswith("train.") for o in ov)]  # a cell's overrides alone, not a run's
    assert len(cells) == 2 and all("algo=td3_her" in ov for ov in cells), cells


def test_a_defs_dir_copy_of_a_grid_with_fewer_axis_values_plans_those_cells_of_the_full_grid(tmp_path, monkeypatch):
    """A grid trained in parts: a defs_dir copy of a grid under the same name, with fewer demo counts, replaces
    that grid, and its runs are the full grid's runs for those counts (same run dirs and config digests, so a
    committed CSV of either counts for the other) tagged with the grid's name, so an export of the grid holds
    them. (Here the "built-in" folder is a tiny grid's, so that no preset grid is composed.)"""
    from caher.identity import config_digest

    full_dir = defs(tmp_path / "full", seeds=(0,), methods=("td3_caher",), counts=[20, 200])
    part_dir = defs(tmp_path / "part", seeds=(0,), methods=("td3_caher",), counts=[20])
    monkeypatch.setattr(plan, "BUILTIN", full_dir)
    monkeypatch.setattr(plan, "HERE", full_dir)
    full = {r.key: r for r in plan.plan_runs(["tiny"], "tiny", tmp_path / "runs")}
    assert {k.split("/")[3] for k in full} == {"n20", "n200"} and len(full) == 4
    monkeypatch.setattr(plan, "HERE", part_dir)
    part = plan.plan_runs(["tiny"], "tiny", tmp_path / "runs")
    assert len(part) == 2 and {r.cell.split("/")[3] for r in part} == {"n20"}
    for r in part:
        assert r.experiments == ["tiny"] and r.run_dir == full[r.key].run_dir
        assert config_digest(r.config()) == config_digest(full[r.key].config()), r.key


@pytest.mark.parametrize("args, needle", [
    pytest.param(["tabel1", "profile=smoke"],
                 "unknown experiment 'tabel1': use one of demos, lambda, ratio, table1, table2, all", marks=pytest.mark.fast),
    pytest.param(["table1", "profile=fast"],
                 "unknown profile 'fast': use one of curves, curves_k3, long, paper, plateau, quick, smoke", marks=pytest.mark.fast),
    pytest.param(["table1", "profile=smoke", "launcher=ray"],
                 "launcher=ray: use one of local, slurm, submitit_local", marks=pytest.mark.fast),
    pytest.param(["table1", "profil=smoke"], "unknown option 'profil' (did you mean profile?)", marks=pytest.mark.fast),
    (["table1", "profile=smoke", "device=gpu"], "device=gpu: use one of cpu, cuda, auto"),  # after the plan: seconds
])
def test_bad_input_is_one_line_listing_the_valid_choices(tmp_path, args, needle, sweep_cli):
    p = sweep_cli(*args, check=False)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [f"caher-sweep: error: {p.stderr.split('error: ', 1)[1].strip()}"]
    assert needle in p.stderr and "Traceback" not in p.stderr


def test_submitit_local_preemption_requeues_the_job_and_it_resumes_into_the_same_run(tmp_path, monkeypatch):
    """The scheduler's preemption signal (USR2, which SLURM sends to the job's tasks) reaches the job's task
    under submitit's local executor; TrainJob.checkpoint stops the run at a safe point and requeues it, the
    local controller starts the task again, and it resumes the run from its checkpoint into the same MLflow
    run, each epoch logged once. (LocalJob._interrupt signals the controller, which does not forward USR2 in
    submitit 1.5, so the test signals the task itself.)"""
    import submitit

    d = defs(tmp_path, epochs=4, seeds=(0,))
    (d / "tiny.yaml").write_text(yaml.safe_dump({"methods": ["td3_her"], "tasks": ["reach"], "axes": {}}))
    monkeypatch.setattr(plan, "HERE", d)
    uri = f"sqlite:///{tmp_path}/mlruns.db"
    (r,) = plan.plan_runs(["tiny"], "tiny", tmp_path / "runs", str(tmp_path / "data"))
    launch.init_store(uri, "caher-tiny")
    log = tmp_path / "run.log"
    job = launch.TrainJob(launch.command(r, "tiny", 1, uri, str(tmp_path / "data"), None, fresh=True),
                          launch.command(r, "tiny", 1, uri, str(tmp_path / "data"), None, resume=True),
                          [str(r.run_dir)], str(log))
    ex = submitit.AutoExecutor(folder=tmp_path / "submitit", cluster="local")
    ex.update_parameters(timeout_min=15)
    handle = ex.submit(job)
    status = r.run_dir / "status.json"
    deadline = time.time() + 300
    while time.time() < deadline and not (status.is_file() and json.loads(status.read_text())["epoch"] >= 1):
        time.sleep(0.2)
    first = json.loads(status.read_text())
    assert first["epoch"] < 4, "the run ended before the preemption: make it longer"
    tasks = [int(q.name) for q in Path("/proc").iterdir() if q.name.isdigit() and _cmdline(q).endswith(
        f"submitit.core._submit {tmp_path / 'submitit'}")]
    assert len(tasks) == 1, tasks
    os.kill(tasks[0], signal.SIGUSR2)  # the preemption signal, to the job's task as SLURM sends it
    res = handle.result()
    assert res["rc"] == 0 and res["requeues"] == 1, (res, log.read_text()[-2000:])
    text = log.read_text()
    assert "preempted; requeued (1)" in text and "resuming" in text
    st = json.loads(status.read_text())
    assert st["status"] == "FINISHED" and st["epoch"] == 4 and st["mlflow_run_id"] == first["mlflow_run_id"]
    df = store_runs(tmp_path)
    assert len(df) == 1 and df["status"][0] == "FINISHED" and df["tags.caher.stopped_by"][0] == "SIGTERM"
    client = mlflow.tracking.MlflowClient()
    for key in ("env_steps", "eval/success_rate", "train/critic_loss"):
        steps = [m.step for m in client.get_metric_history(df["run_id"][0], key)]
        assert sorted(steps) == [1, 2, 3, 4], (key, steps)


def _status(proc_dir: Path) -> str:
    try:
        return (proc_dir / "status").read_text()
    except OSError:
        return "zombie"  # gone


def _cmdline(proc_dir: Path) -> str:
    try:
        return (proc_dir / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        return ""


def test_seeds_per_job_trains_a_cells_seeds_in_one_process_and_resumes_the_job_as_one(tmp_path, sweep_cli):
    d = defs(tmp_path, epochs=1, seeds=(0, 1, 2))
    (d / "tiny.yaml").write_text(yaml.safe_dump({"methods": ["td3_her"], "tasks": ["reach"], "axes": {}}))
    p = sweep_cli("tiny", "profile=tiny", "jobs=1", "seeds_per_job=2", f"defs_dir={d}")
    assert "3 runs to train in 2 processes: 1 trains a cell's seeds together (2 runs, up to 2 a process)" in p.stdout, p.stdout
    df = store_runs(tmp_path)
    assert len(df) == 3 and set(df["status"]) == {"FINISHED"} and sorted(df["tags.caher.seed"]) == ["0", "1", "2"]
    cell = tmp_path / "runs/tiny/td3_her/reach/none/n0/r-/l0"
    assert json.loads((cell / "s0/job.json").read_text())["seeds"] == [0, 1]
    assert not (cell / "s2/job.json").exists()  # the odd seed out ran alone
    assert sorted(j["job"] for j in journal(tmp_path)) == sorted(["td3_her/reach/none/n0/r-/l0#s0-1"] * 2
                                                                  + ["td3_her/reach/none/n0/r-/l0#s2"])
    # one more epoch asked for: the 2-seed job resumes as one process, into the same MLflow runs
    prof = yaml.safe_load((d / "profiles/tiny.yaml").read_text())
    prof["epochs"] = {"push": 2, "reach": 2}
    (d / "profiles/tiny.yaml").write_text(yaml.safe_dump(prof))
    again = sweep_cli("tiny", "profile=tiny", "jobs=1", "seeds_per_job=2", f"defs_dir={d}")
    assert "to resume 3" in again.stdout and "3 runs to train in 2 processes" in again.stdout, again.stdout
    df2 = store_runs(tmp_path)
    assert len(df2) == 3 and set(df2["run_id"]) == set(df["run_id"]) and set(df2["status"]) == {"FINISHED"}
    client = mlflow.tracking.MlflowClient()
    for run_id in df2["run_id"]:
        assert sorted(m.step for m in client.get_metric_history(run_id, "env_steps")) == [1, 2]


def test_device_cuda_stacks_a_cells_seeds_and_reaches_every_command(tmp_path, capsys):
    """device=cuda: a cell's seeds in one process by default (seeds_per_job says otherwise), device= on the start
    and on the resume command; no device= leaves the profile's grouping and the commands as they were."""
    sweep.run_sweep(["table1", "profile=paper", "device=cuda", f"runs_dir={tmp_path}/runs", "dry_run=true"])
    out = capsys.readouterr().out
    assert "6 train a cell's seeds together (30 runs, up to 5 a process)" in out and "device=cuda" in out
    sweep.run_sweep(["table1", "profile=paper", "device=cuda", "seeds_per_job=1", f"runs_dir={tmp_path}/runs", "dry_run=true"])
    assert "50 runs to train in 50 processes: one run each" in capsys.readouterr().out
    sweep.run_sweep(["table1", "profile=paper", f"runs_dir={tmp_path}/runs", "dry_run=true"])
    assert "device=" not in capsys.readouterr().out  # (the tmp path's name holds "device")
    r = plan.plan_runs(["table1"], "paper", tmp_path / "runs")[0]
    assert not any(a.startswith("device=") for a in launch.command(r, "paper", 1, "sqlite:///m.db", None, None, fresh=True))
    r.device = "cuda"
    for how in ({"fresh": True}, {"resume": True}):
        assert "device=cuda" in launch.command(r, "paper", 1, "sqlite:///m.db", None, None, **how)


def test_device_cuda_without_a_gpu_is_one_line(tmp_path, sweep_cli):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    p = sweep_cli("table1", "profile=smoke", "device=cuda", check=False)
    assert p.returncode == 2 and "device=cuda but torch sees no CUDA device here" in p.stderr and "Traceback" not in p.stderr


def test_seeds_per_job_bad_value_is_one_line(tmp_path, sweep_cli):
    p = sweep_cli("table1", "profile=smoke", "seeds_per_job=0", "dry_run=true", check=False)
    assert p.returncode == 2 and "seeds_per_job='0'" not in p.stderr and "seeds_per_job=0: use a whole number >= 1" in p.stderr


@pytest.mark.fast
def test_only_a_run_dir_is_ever_deleted(tmp_path):
    """A fresh start deletes the old run dir; anything that is not one (a path's parent, a folder of other
    files, a one-path argument where a list is due) is refused, never deleted."""
    run = tmp_path / "a" / "b" / "s0"
    run.mkdir(parents=True)
    (run / "status.json").write_text("{}")
    launch.remove_run_dir(run)
    assert not run.exists()
    other = tmp_path / "a" / "keep"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(plan.SweepError, match="does not look like a caher-train run dir"):
        launch.remove_run_dir(other)
    assert (other / "notes.txt").read_text() == "mine"
    with pytest.raises(plan.SweepError):
        launch.remove_run_dir(Path("/"))
    with pytest.raises(TypeError, match="takes a list of run dirs"):
        launch.TrainJob(["x"], ["y"], str(run), str(tmp_path / "log"))
