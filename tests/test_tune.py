"""caher-tune: an Optuna study in an RDB storage that a second tuner (or a killed one) continues."""

from pathlib import Path

import optuna
import pytest

from caher.identity import CHECKPOINT_FILE

TINY = ["task=reach", "algo=td3_her", "train.epochs=2", "train.episodes_per_epoch=2", "train.eval_episodes=2",
        "train.torch_threads=1"]


def test_study_lives_in_the_rdb_storage_and_a_second_tuner_continues_it(tmp_path, run_python):
    def tune(trials):
        return run_python("-m", "experiments.tune", f"trials={trials}", f"storage=sqlite:///{tmp_path}/optuna.db",
                          "study=t", f"runs_dir={tmp_path}/runs", f"tracking_uri=sqlite:///{tmp_path}/mlruns.db", *TINY,
                          check=True)

    tune(2)
    study = optuna.load_study(study_name="t", storage=f"sqlite:///{tmp_path}/optuna.db")
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(done) == 2
    assert all(0.0 <= t.value <= 1.0 and set(t.params) == {"lr", "tau", "updates_per_cycle", "expl_noise"} for t in done)
    assert len({t.params["lr"] for t in done}) == 2  # the sampler proposed two configs
    assert all(Path(t.user_attrs["run_dir"], CHECKPOINT_FILE).is_file() for t in done)
    p = tune(3)  # asks for 3 in all: runs one more
    study = optuna.load_study(study_name="t", storage=f"sqlite:///{tmp_path}/optuna.db")
    assert len([t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]) == 3
    assert "3 trials" in p.stdout


@pytest.mark.fast  # exits before any trial, before optuna is imported
def test_bad_option_is_one_line(run_python):
    p = run_python("-m", "experiments.tune", "trails=3", timeout=300)
    assert p.returncode == 2 and "unknown option 'trails'" in p.stderr and "Traceback" not in p.stderr
