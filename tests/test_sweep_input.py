"""caher-sweep's command line checked before anything is built or started (one line naming the key, the bad
value and the fix, with "did you mean"), and a stop (Ctrl-C) that says what it left."""

import json
import os
import shlex
import signal
import subprocess
import sys
import time

import pytest
import yaml

from experiments import launch, plan, sweep


def _tiny_defs(tmp_path, epochs=1, seeds=(0,)):
    """One tiny experiment (td3_her on reach, no demos) and one tiny profile, in a defs_dir."""
    d = tmp_path / "defs"
    (d / "profiles").mkdir(parents=True)
    (d / "tiny.yaml").write_text(yaml.safe_dump({"methods": ["td3_her"], "tasks": ["reach"], "axes": {}}))
    (d / "profiles" / "tiny.yaml").write_text(yaml.safe_dump({
        "seeds": list(seeds), "epochs": {"reach": epochs}, "eval_episodes": 2, "demo_cap": 20,
        "overrides": ["train.episodes_per_epoch=2", "train.updates_per_cycle=5"], "epoch_s": {"default": 2}}))
    return d


@pytest.mark.fast
@pytest.mark.parametrize("args, needle", [
    (["tabel1", "profile=smoke"], "did you mean table1?"),
    (["table1", "profile=quik"], "did you mean quick?"),
    (["table1", "profil=smoke"], "did you mean profile?"),
    (["table1", "profile=smoke", "launcher=loca"], "did you mean local?"),
    (["table1", "profile=smoke", "device=gpu"], "device=gpu: use one of cpu, cuda, auto"),
    (["table1", "profile=smoke", "precision=bf61"], "did you mean bf16?"),
    (["table1", "profile=smoke", "only=td3_caer", "dry_run=true"], "did you mean td3_caher?"),
    # a yes/no value that is neither: dry_run=ture must not start the sweep (only=... stops it if unchecked)
    (["table1", "profile=smoke", "dry_run=ture", "only=none"], "dry_run=ture: use true or false"),
    (["table1", "profile=smoke", "probe=maybe", "only=none"], "probe=maybe: use true or false"),
    (["table1", "profile=smoke", "seeds_per_job=x", "only=none"], "seeds_per_job=x: use a whole number"),
    (["table1", "profile=smoke", "jobs=two"], "jobs=two: use a whole number >= 0"),
])
def test_bad_input_is_refused_in_one_line_before_anything_is_written(tmp_path, run_python, args, needle):
    t0 = time.monotonic()
    p = run_python("-m", "experiments.sweep", *args, f"runs_dir={tmp_path}/runs", f"data_dir={tmp_path}/data",
                   f"tracking_uri=sqlite:///{tmp_path}/m.db", cwd=tmp_path, timeout=300)
    lines = [x for x in p.stderr.splitlines() if x.strip()]
    assert p.returncode == 2 and len(lines) == 1 and lines[0].startswith("caher-sweep: error: "), p.stderr[-2000:]
    assert needle in lines[0], lines[0]
    assert list(tmp_path.iterdir()) == [] and p.stdout == "", p.stdout[-2000:]  # no plan, no run dir, no store
    assert time.monotonic() - t0 < 120


@pytest.mark.fast
def test_a_grid_axis_the_cell_record_lacks_is_refused_at_plan_time_in_one_line(tmp_path, monkeypatch, capsys):
    """Two settings of an axis outside caher.identity.Cell would share one cell name and run dir: the plan refuses
    the grid, naming the axis, before anything is written."""
    monkeypatch.setattr(plan, "HERE", plan.HERE)  # caher-sweep sets it from defs_dir: put back afterwards
    d = _tiny_defs(tmp_path)
    grid = yaml.safe_load((d / "tiny.yaml").read_text())
    (d / "tiny.yaml").write_text(yaml.safe_dump({**grid, "axes": {"train.updates_per_cycle": [20, 40]}}))
    monkeypatch.setattr(sys, "argv", ["caher-sweep", "tiny", "profile=tiny", f"defs_dir={d}", "dry_run=true",
                                      f"runs_dir={tmp_path}/runs", f"data_dir={tmp_path}/data"])
    with pytest.raises(SystemExit) as e:
        sweep.main()
    lines = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert e.value.code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("caher-sweep: error: tiny: grid axis 'train.updates_per_cycle' is not part of a run's cell")
    assert not (tmp_path / "runs").exists() and not (tmp_path / "data").exists()
    (d / "tiny.yaml").write_text(yaml.safe_dump({**grid, "axes": {"actor.action_l2": [0, 1]}}))  # a cell axis
    keys = {r.cell for r in plan.plan_runs(["tiny"], "tiny", tmp_path / "runs")}
    assert keys == {"td3_her/reach/none/n0/r-/l0", "td3_her/reach/none/n0/r-/l1"}


@pytest.mark.fast
def test_ctrl_c_while_the_demo_sets_are_built_says_nothing_started(tmp_path, monkeypatch, capsys):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(launch, "init_store", lambda *a: None)
    monkeypatch.setattr(launch, "build_demo_sets", interrupted)
    monkeypatch.setattr(sys, "argv", ["caher-sweep", "table1", "profile=smoke", "only=td3_caher", "probe=false",
                                      f"runs_dir={tmp_path}/runs", f"data_dir={tmp_path}/data"])
    with pytest.raises(SystemExit) as e:
        try:
            sweep.main()
        except KeyboardInterrupt:
            pytest.fail("the KeyboardInterrupt escaped caher-sweep (a traceback)")
    err = capsys.readouterr().err
    assert e.value.code == 128 + signal.SIGINT, err
    assert "stopped by SIGINT: 0 finished, 0 cut off (resume on rerun), 2 not started" in err
    assert "Traceback" not in err


@pytest.mark.fast
def test_the_hints_carry_the_users_own_folders_and_work_from_another_folder(tmp_path, monkeypatch, capsys):
    """The resume and restart hints name the user's command with its own defs_dir=, data_dir=, runs_dir= and
    committed=, made absolute (relative paths are the folder caher-sweep ran in): copied into a shell in another
    folder, it plans the same runs in the same places. With committed= CSVs the report hint builds from them and
    an export of this store (make report would read the store alone)."""
    work, elsewhere = tmp_path / "work", tmp_path / "elsewhere"
    elsewhere.mkdir()
    d = _tiny_defs(work)
    (d / "tiny.yaml").write_text(yaml.safe_dump({"methods": ["td3_caher"], "tasks": ["push"], "axes": {}}))  # demos
    prof = yaml.safe_load((d / "profiles" / "tiny.yaml").read_text())
    (d / "profiles" / "tiny.yaml").write_text(yaml.safe_dump({**prof, "epochs": {"push": 1}}))
    (work / "done.csv").write_text("run_name,profile,status,epoch,config_digest\n")
    monkeypatch.chdir(work)
    monkeypatch.delenv("CAHER_DATA", raising=False)
    monkeypatch.setattr(plan, "HERE", plan.HERE)  # parse sets these for the defs_dir: put back after the test
    monkeypatch.setattr(sys, "path", list(sys.path))
    monkeypatch.setenv("PYTHONPATH", os.environ.get("PYTHONPATH", ""))
    monkeypatch.setattr(launch, "init_store", lambda *a: None)

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(launch, "build_demo_sets", interrupted)
    given = ["tiny", "profile=tiny", "jobs=1", "probe=false", "defs_dir=defs", "data_dir=mydata", "runs_dir=myruns",
             "tracking_uri=sqlite:///my.db", "committed=done.csv"]
    monkeypatch.setattr(sys, "argv", ["caher-sweep", *given])
    with pytest.raises(SystemExit):
        sweep.main()
    err = capsys.readouterr().err
    assert "rerun the same command to resume them: caher-sweep tiny " in err, err
    words = shlex.split(err.split("to resume them: ", 1)[1])
    opts = dict(w.split("=", 1) for w in words[2:])
    assert words[:2] == ["caher-sweep", "tiny"] and opts == {
        "profile": "tiny", "jobs": "1", "probe": "false", "defs_dir": str(work / "defs"), "data_dir": str(work / "mydata"),
        "runs_dir": str(work / "myruns"), "tracking_uri": f"sqlite:///{work}/my.db", "committed": str(work / "done.csv")}

    monkeypatch.setattr(launch, "build_demo_sets", lambda *a, **k: None)
    monkeypatch.setattr(launch, "launch", lambda todo, *a, **k: [{"rc": 1, "key": r.key} for j in todo for r in j.runs])
    monkeypatch.chdir(elsewhere)
    sweep.run_sweep([*words[1:]])  # the hint, copied into another folder
    out = capsys.readouterr().out
    flat = " ".join(out.split())  # the plan wraps a line that holds a long path
    assert f"run dirs: {work / 'myruns'}/tiny/<cell>/s<seed>" in flat and f"demo set in {work / 'mydata'}" in flat, out
    report = next(line for line in out.splitlines() if line.startswith("  report: "))
    mine = work / "myruns" / "tiny" / "runs.csv"
    assert report.startswith(f"  report: caher-report export --profile tiny --tracking-uri sqlite:///{work}/my.db -o {mine} "
                             f"&& caher-report build --profile tiny --from {work / 'done.csv'} {mine} --out "), report
    assert out.rstrip().endswith(f"1 failed (rerun the same command to restart them: {shlex.join(words)})"), out[-500:]


def test_ctrl_c_during_a_sweep_says_what_finished_was_cut_off_and_did_not_start(tmp_path, run_python):
    """SIGINT to the sweep's process group (Ctrl-C in its terminal) while the first of two runs trains: the
    line says 1 cut off and 1 not started, with no traceback and no "failed"; the cut-off run's log has no
    traceback either, and the same command resumes it and starts the other."""
    d = _tiny_defs(tmp_path, epochs=40, seeds=(0, 1))
    args = ["-m", "experiments.sweep", "tiny", "profile=tiny", "jobs=1", f"defs_dir={d}", f"runs_dir={tmp_path}/runs",
            f"tracking_uri=sqlite:///{tmp_path}/m.db", f"data_dir={tmp_path}/data"]
    proc = run_python(*args, popen=dict(stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                        start_new_session=True))
    status = tmp_path / "runs/tiny/td3_her/reach/none/n0/r-/l0/s0/status.json"
    deadline = time.time() + 300
    while time.time() < deadline and not (status.is_file() and json.loads(status.read_text())["epoch"] >= 1):
        time.sleep(0.2)
    assert status.is_file(), proc.stdout.read() if proc.poll() is not None else "no status.json"
    os.killpg(proc.pid, signal.SIGINT)  # the terminal's Ctrl-C: the sweep and its caher-train at once
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 128 + signal.SIGINT, out[-2000:]
    assert "stopped by SIGINT: 0 finished, 1 cut off (resume on rerun), 1 not started" in out, out[-2000:]
    assert "Traceback" not in out and "failed (exit" not in out, out[-2000:]
    logs = list((tmp_path / "runs/tiny/_logs").glob("*.log"))
    assert logs and not [f for f in logs if "Traceback" in f.read_text()]
    assert json.loads(status.read_text())["status"] == "PREEMPTED"
    p = run_python(*args, "dry_run=true", timeout=300, check=True)
    assert "to resume 1, to start 1" in p.stdout, p.stdout
