"""extend_from: a new run that goes on from a finished shorter run of the same config, in its own MLflow run,
equal to a run trained that far without a stop; and caher-sweep's extend_from=PROFILE, which plans it."""

import json

import mlflow
import pandas as pd
import pytest
import yaml

from caher.identity import STATUS_FILE
from tests.test_resume import history, train_args
from tests.test_sweep import sweep_cli  # noqa: F401  (the fixture)


def runs_of(tmp_path, experiment):
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/mlruns.db")
    return mlflow.search_runs(experiment_names=[experiment])


@pytest.mark.kernels
def test_a_run_extended_from_a_shorter_one_equals_a_run_trained_straight_and_leaves_the_shorter_one(tmp_path, demos,
                                                                                                    run_python):
    def train(run_dir, experiment, epochs, *more, check=True):
        args = [a for a in train_args(tmp_path, "td3_caher", demos, tmp_path / run_dir, experiment, *more)
                if not a.startswith("train.epochs=")]
        return run_python("-m", "experiments.train", *args, f"train.epochs={epochs}", cwd=tmp_path, check=check)

    train("whole", "whole", 3)
    train("short", "short", 2)
    train("long", "long", 3, f"extend_from={tmp_path / 'short'}")
    whole, short, long = (runs_of(tmp_path, e) for e in ("whole", "short", "long"))
    assert len(long) == 1 and long["status"][0] == "FINISHED"
    assert long["tags.caher.extends"][0] == short["run_id"][0]
    assert long["tags.caher.config_digest"][0] == whole["tags.caher.config_digest"][0]
    hw, hl, hs = history(whole["run_id"][0]), history(long["run_id"][0]), history(short["run_id"][0])
    assert set(hl) == set(hw) and "eval/success_rate" in hl
    for key in hw:
        assert [s for s, _ in hl[key]] == [1, 2, 3], (key, hl[key])  # the copied epochs once, then its own
        assert hl[key] == hw[key], key  # bit for bit: resume is exact
        assert [s for s, _ in hs[key]] == [1, 2], key  # the run it extends is as it was
    assert json.loads((tmp_path / "short" / STATUS_FILE).read_text())["epoch"] == 2
    # another seed's run, a run with as many epochs as asked, and the run's own dir: one line each, nothing written
    for more, epochs, needle in ((["seed=1"], 3, "differs from this one in seed"),
                                 ([], 2, "has 2 epochs already and train.epochs=2"),
                                 ([], 3, "this run's own dir")):
        run_dir = "short" if needle == "this run's own dir" else "bad"
        p = train(run_dir, "bad", epochs, f"extend_from={tmp_path / 'short'}", *more, check=False)
        assert p.returncode == 2 and needle in p.stderr, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert not (tmp_path / "bad" / STATUS_FILE).exists()


def test_a_ddpgfd_run_whose_length_shapes_its_schedule_is_neither_resumed_nor_extended_to_more_epochs(
        tmp_path, demos, run_python):
    """DDPGfD anneals PER's beta over the whole run, so its first epochs differ between runs of 1 and 2 epochs."""
    args = [a for a in train_args(tmp_path, "ddpgfd", demos, tmp_path / "one", "one") if not a.startswith("train.epochs=")]
    run_python("-m", "experiments.train", *args, "train.epochs=1", cwd=tmp_path, check=True)
    for how in ([f"resume={tmp_path / 'one'}"], [*args, f"extend_from={tmp_path / 'one'}", f"run_dir={tmp_path / 'two'}"]):
        p = run_python("-m", "experiments.train", *how, "train.epochs=2", f"hydra.run.dir={tmp_path / 'h'}", cwd=tmp_path)
        assert p.returncode == 2 and "anneals PER's beta over the whole run" in p.stderr, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert json.loads((tmp_path / "one" / STATUS_FILE).read_text())["epoch"] == 1
    # with a schedule of a length of its own, a run is the same whatever train.epochs says
    from caher.algos import length_bound
    from experiments.train import compose

    assert "PER's beta" in length_bound(compose(["algo=ddpgfd", "task=push"]))
    assert length_bound(compose(["algo=ddpgfd", "task=push", "extra.per_beta_steps=100"])) is None
    assert length_bound(compose(["algo=td3_caher", "task=push"])) is None


def test_a_sweep_extends_another_profiles_shorter_runs_as_one_stacked_job_and_exports_it(tmp_path, sweep_cli):
    d = tmp_path / "defs"
    (d / "profiles").mkdir(parents=True)
    (d / "tiny.yaml").write_text(yaml.safe_dump({"methods": ["td3_her"], "tasks": ["reach"], "axes": {}}))
    for name, epochs in (("short", 1), ("long", 2)):
        prof = {"seeds": [0, 1], "epochs": {"reach": epochs}, "eval_episodes": 2, "seeds_per_job": 2,
                "overrides": ["train.episodes_per_epoch=2", "train.updates_per_cycle=5"], "epoch_s": {"default": 2}}
        (d / "profiles" / f"{name}.yaml").write_text(yaml.safe_dump(prof))
    sweep_cli("tiny", "profile=short", f"defs_dir={d}")
    plan = sweep_cli("tiny", "profile=long", f"defs_dir={d}", "extend_from=short", "dry_run=true", "probe=false")
    assert "to extend 2, to start 0" in plan.stdout and "2 runs to train in 1 process" in plan.stdout, plan.stdout
    (tmp_path / "results" / "tiny").mkdir(parents=True)  # a run of another machine that the export keeps
    pd.DataFrame([dict(run_id="elsewhere", algo="td3_her", task="reach", seed=7, epoch=1, success=0.5,
                       profile="long", cell="td3_her/reach/none/n0/r1:1/l0", status="FINISHED")]).to_csv(
        tmp_path / "results" / "tiny" / "runs.csv", index=False)
    done = sweep_cli("tiny", "profile=long", f"defs_dir={d}", "extend_from=short", f"export_to={tmp_path / 'results'}")
    assert "3 finished runs, 5 (run, epoch) rows ->" in done.stdout and "of them 1 kept" in done.stdout, done.stdout
    csv = pd.read_csv(tmp_path / "results" / "tiny" / "runs.csv")  # the job's runs, exported as it ended
    assert sorted(csv.groupby("run_id")["epoch"].max()) == [1, 2, 2] and set(csv["profile"]) == {"long"}
    short, long = runs_of(tmp_path, "caher-short"), runs_of(tmp_path, "caher-long")
    assert len(long) == 2 and set(long["status"]) == {"FINISHED"}
    for _, row in long.iterrows():
        src = short[short["tags.caher.seed"] == row["tags.caher.seed"]]["run_id"].iloc[0]
        assert row["tags.caher.extends"] == src and row["tags.caher.profile"] == "long"
        hl, hs = history(row["run_id"]), history(src)
        for key in hs:
            assert [s for s, _ in hl[key]] == [1, 2] and hl[key][0] == hs[key][0], key
            assert [s for s, _ in hs[key]] == [1], key
    again = sweep_cli("tiny", "profile=long", f"defs_dir={d}", "extend_from=short", "dry_run=true", "probe=false")
    assert "finished 2, to resume 0, to start 0" in again.stdout, again.stdout
    bad = sweep_cli("tiny", "profile=long", f"defs_dir={d}", "extend_from=nothing", "dry_run=true", check=False)
    assert bad.returncode == 2 and "extend_from=nothing: no run dirs in" in bad.stderr, bad.stderr
