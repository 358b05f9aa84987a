"""Bad input fails before training, in one line that names the fix (caher.validate, caher.trainer.load_demos,
experiments.train.resolve on resume); Hydra's own config errors (an unknown key or preset, a value of the wrong
type) fail at compose. Each check is tested in-process; one subprocess per exit-code contract shows how
caher-train reports them: ours as one line ``caher-train: error: ...``, exit 2, Hydra's with exit 1; neither
with a traceback. (caher-tune's exit 2: tests/test_tune.py.)"""

import re
import socket
import time

import pytest
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from caher.identity import CHECKPOINT_FILE, CONFIG_FILE
from caher.validate import check_tracking, validate
from experiments.train import compose, resolve

TINY = ["train.epochs=1", "train.episodes_per_epoch=4", "train.updates_per_cycle=5", "train.eval_episodes=2",
        "train.progress=false", "train.torch_threads=1"]
BASE = ["algo=td3_her", "task=reach", *TINY]


def one_line(e: pytest.ExceptionInfo) -> str:
    msg = str(e.value)
    assert "\n" not in msg, msg
    return msg


# -- values the method cannot run with: caher.validate.validate ------------------------------------------
BAD = [
    ("demos.ratio=a:b", "demos.ratio='a:b'"),
    ("demos.ratio=0:0", "demos.ratio='0:0' gives a batch no rows: at least one part must be positive"),
    ("demos.ratio=-1:1", "demos.ratio='-1:1' has a negative part"),
    ("demos.count=-5", "use demos.count=0 for no demos"),
    ("train.epochs=0", "train.epochs=0 must be at least 1"),
    ("train.episodes_per_epoch=-2", "train.episodes_per_epoch=-2 must be at least 1"),
    ("train.eval_episodes=-1", "train.eval_episodes=-1 must be at least 1"),
    # 4 episodes an epoch, 2 side by side: 2 cycles, so at most 2 readings
    ("train.evals_per_epoch=0", "train.evals_per_epoch=0 must be between 1 and the epoch's 2 collection cycles"),
    ("train.evals_per_epoch=3", "train.evals_per_epoch=3 must be between 1 and the epoch's 2 collection cycles"),
    ("caher.lambda_h=0", "caher.lambda_h=0.0 is outside (0, 1]"),
    ("caher.lambda_h=1.5", "caher.lambda_h=1.5 is outside (0, 1]"),
    ("replay.relabel_prob=1.2", "replay.relabel_prob=1.2 is outside [0, 1]"),
    ("replay.relabel_prob=-0.1", "replay.relabel_prob=-0.1 is outside [0, 1]"),
    ("agent.policy_delay=0", "agent.policy_delay=0 must be at least 1"),
    ("agent.learner=ppo", "impl=core does not run agent.learner=ppo"),
    ("seed=-1", "seed=-1 is negative"),  # numpy refused it only after the demo sets were built
    ("train.n_envs=0", "train.n_envs=0 must be at least 1"),
    ("agent.batch_size=0", "agent.batch_size=0 must be at least 1"),
    ("replay.capacity=0", "replay.capacity=0 must be at least 1"),
    ("train.updates_per_cycle=-1", "train.updates_per_cycle=-1 must be at least 0"),
]


@pytest.mark.fast
@pytest.mark.parametrize("bad, needle", BAD)
def test_bad_value_is_refused_in_one_line(bad, needle):
    cfg = compose([*BASE, bad])
    with pytest.raises(ValueError, match=re.escape(needle)) as e:
        validate(cfg)
    one_line(e)


@pytest.mark.fast
@pytest.mark.parametrize("algo", ["td3_her", "td3_caher", "ddpg", "ddpgfd", "gail"])
def test_the_presets_pass(algo):
    validate(compose([f"algo={algo}", *TINY]))


@pytest.mark.fast
@pytest.mark.parametrize("bad, needle", [
    ("algo=nope", "Could not find 'algo/nope'"),
    ("task=nope", "Could not find 'task/nope'"),
    ("train.epoch=3", "Could not override 'train.epoch'"),  # a typo'd key
    ("device=gpu", "device=gpu"),  # a value outside the schema's enum
])
def test_hydra_refuses_unknown_keys_presets_and_values_at_compose(bad, needle):
    with pytest.raises(ConfigCompositionException, match=re.escape(needle)):
        compose([*BASE, bad])


# -- demo files: caher.trainer.load_demos ----------------------------------------------------------------
@pytest.mark.fast
def test_a_missing_demo_file_is_one_line_naming_how_to_build_it(tmp_path):
    from caher.trainer import load_demos

    cfg = compose(["algo=td3_caher", "task=push", *TINY, f"demos.path={tmp_path}/nope.npz"])
    with pytest.raises(FileNotFoundError, match=r"nope\.npz does not exist: build it with `caher-demos") as e:
        load_demos(cfg, None)  # refused before the env's spec is read
    one_line(e)


@pytest.mark.fast
def test_demos_of_another_task_are_refused_naming_theirs(demos):
    from caher.envs import EnvSpec, make_env
    from caher.trainer import load_demos

    cfg = compose(["algo=td3_caher", "task=pick_and_place", *TINY, f"demos.path={demos}"])
    env = make_env(cfg.task.env_id)
    try:
        with pytest.raises(ValueError, match="was made for FetchPush-v4 but this run uses FetchPickAndPlace-v4: "
                                             "pass a matching demos.path") as e:
            load_demos(cfg, EnvSpec.of(env))
    finally:
        env.close()
    one_line(e)


# -- the MLflow store: caher.validate.check_tracking -----------------------------------------------------
@pytest.mark.fast
def test_a_tracking_server_that_refuses_fails_at_once():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        uri = f"http://127.0.0.1:{s.getsockname()[1]}"
    # closed: nothing listens there
    t0 = time.monotonic()
    with pytest.raises(ValueError, match=re.escape(f"mlflow.tracking_uri={uri} does not answer (")) as e:
        check_tracking(uri)
    assert "make mlflow-server" in one_line(e) and time.monotonic() - t0 < 10  # no retries: MLflow's take minutes


@pytest.mark.fast
def test_a_silent_tracking_server_fails_after_its_tries():
    with socket.socket() as s:  # closed after the test, on failure too
        s.bind(("127.0.0.1", 0))
        s.listen(8)  # connections are accepted by the kernel, no reply ever comes
        uri = f"http://127.0.0.1:{s.getsockname()[1]}"
        t0 = time.monotonic()
        with pytest.raises(ValueError, match=re.escape(f"mlflow.tracking_uri={uri} does not answer within 2 x 0.2 s")):
            check_tracking(uri, timeout=0.2, tries=2)
    assert 0.4 <= time.monotonic() - t0 < 10


@pytest.mark.fast
def test_an_sqlite_store_in_a_missing_folder_is_refused(tmp_path):
    with pytest.raises(ValueError, match=re.escape(f"folder {tmp_path}/no does not exist: create it")):
        check_tracking(f"sqlite:///{tmp_path}/no/mlruns.db")
    check_tracking(f"sqlite:///{tmp_path}/mlruns.db")  # the folder is there: MLflow creates the file


@pytest.mark.fast
@pytest.mark.parametrize("bad, needle", [("agent.policy_delay=0", "agent.policy_delay=0 must be at least 1"),
                                         ("tracking_uri=http://127.0.0.1:9", "does not answer"),
                                         ("algo=td3_caer", "did you mean td3_caher?"),
                                         ("train.epoch=2", "did you mean train.epochs?"),
                                         ("trails=3", "did you mean trials?"),
                                         ("trials=0", "trials=0: use a whole number >= 1"),
                                         ("last=x", "last=x: use a whole number >= 1")])
def test_tune_refuses_bad_input_before_any_trial(tmp_path, bad, needle):
    from experiments.tune import TuneError, tune

    with pytest.raises(TuneError, match=re.escape(needle)) as e:
        tune(["trials=1", "task=reach", f"storage=sqlite:///{tmp_path}/optuna.db", "demos.count=0", *TINY,
              f"runs_dir={tmp_path}/runs", f"tracking_uri=sqlite:///{tmp_path}/mlruns.db", bad])
    one_line(e)
    assert not (tmp_path / "optuna.db").exists()


# -- resume: experiments.train.resolve, then validate, as caher-train runs them ---------------------------
@pytest.fixture
def saved_run(tmp_path):
    """A run dir as resume reads it: the config.yaml that caher.trainer writes (td3_her on reach, seed 0)."""
    run = tmp_path / "run"
    run.mkdir()
    (run / CONFIG_FILE).write_text(OmegaConf.to_yaml(OmegaConf.structured(compose([*BASE, f"run_dir={run}"]))))
    return run


def resume(run_dir, *overrides):
    """The config of ``caher-train resume=<run_dir> overrides...``, checked as caher-train checks it."""
    args = [f"resume={run_dir}", *overrides]
    config, _, resumed = resolve(OmegaConf.structured(compose(args)), args)
    assert resumed
    validate(config)
    return config


@pytest.mark.fast
@pytest.mark.parametrize("override, needle", [
    ("agent.tau=0.1", "agent.tau=0.1 conflicts with the run's saved agent.tau=0.005: drop the override or start a new run"),
    ("task=push", "task=push conflicts with the run's saved task=reach: drop the override or start a new run"),
    ("seed=3", "seed=3 conflicts with the run's saved seed=0: drop the override or start a new run"),
    ("train.epochs=0", "train.epochs=0 must be at least 1"),  # a resumable key, still validated
])
def test_resume_with_a_conflicting_override_is_refused(saved_run, override, needle):
    with pytest.raises(ValueError, match=re.escape(needle)) as e:
        resume(saved_run, override)
    one_line(e)


@pytest.mark.fast
def test_resume_dir_that_is_not_a_run_is_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no config.yaml there and no seed dirs of a K-seed job"):
        resume(tmp_path / "empty", "train.epochs=2")


@pytest.mark.fast
def test_resume_takes_the_saved_config_with_same_values_and_resumable_keys(saved_run):
    """The conflict check must not refuse what resume allows: values equal to the saved ones, and the
    RESUMABLE keys (caher.identity), which resume applies; everything else is the run's saved config."""
    cfg = resume(saved_run, "algo=td3_her", "task=reach", "agent.tau=0.005", "train.epochs=3", "train.progress=true",
                 "train.torch_threads=2", "device=cpu", "train.vector_env=inline")
    assert (cfg.train.epochs, cfg.train.progress, cfg.train.torch_threads, cfg.device, cfg.train.vector_env) == \
        (3, True, 2, "cpu", "inline")
    alone = resume(saved_run, "train.epochs=2")  # the composed defaults (td3_caher on push) do not leak in
    assert (alone.algo, alone.task.name, alone.train.episodes_per_epoch, alone.agent.tau) == ("td3_her", "reach", 4, 0.005)
    assert alone.resume == alone.run_dir == str(saved_run)


# -- how caher-train reports them: one subprocess per exit code -------------------------------------------
@pytest.mark.fast  # exits before training: start-up and one check
def test_caher_train_prints_a_refusal_as_one_line_with_exit_2_and_writes_nothing(tmp_path, run_python):
    p = run_python("-m", "experiments.train", *BASE, "agent.policy_delay=0", f"hydra.run.dir={tmp_path}/run",
                   f"mlflow.tracking_uri=sqlite:///{tmp_path}/mlruns.db", cwd=tmp_path, timeout=300)
    assert p.returncode == 2, p.stderr[-2000:]
    assert "Traceback" not in p.stderr, p.stderr[-2000:]
    lines = [x for x in p.stderr.splitlines() if x.strip()]
    assert lines[-1] == "caher-train: error: agent.policy_delay=0 must be at least 1: use 1 (actor updated with every " \
                        "critic update) or TD3's 2", p.stderr[-2000:]
    assert not (tmp_path / "mlruns.db").exists() and not (tmp_path / "run" / CHECKPOINT_FILE).exists()


@pytest.mark.fast  # exits at compose: start-up only
@pytest.mark.parametrize("bad, fix", [
    ("seed=-1", "seed=0"),  # refused before the 2000-demo set is built (minutes)
    ("algo=td3_caer", "did you mean td3_caher?"),
    ("task=pushh", "did you mean push?"),
    ("train.epoch=3", "did you mean train.epochs?"),  # a typo'd key
    ("seeed=3", "did you mean seed?"),
    ("device=gpu", "expected one of [auto, cpu, cuda]"),
    ("demos.path=/nonexistent/d.npz", "caher-demos"),
    ("mlflow.tracking_uri=sqlite:////nonexistent/m.db", "fix mlflow.tracking_uri"),
])
def test_caher_train_refuses_bad_input_before_the_run_dir_in_one_line(tmp_path, run_python, bad, fix):
    """Checked before Hydra makes the run dir: one line naming the override and the fix, exit 2; no run dir
    (Hydra's default, runs/<algo>-<task>-s<seed>/<time> in the working folder), no demo set, no MLflow store."""
    t0 = time.monotonic()
    p = run_python("-m", "experiments.train", bad, f"demos.data_dir={tmp_path}/data", cwd=tmp_path, timeout=300)
    lines = [x for x in p.stderr.splitlines() if x.strip()]
    assert p.returncode == 2 and len(lines) == 1, p.stderr[-2000:]
    assert lines[0].startswith("caher-train: error: ") and bad.split("=")[0] in lines[0] and fix in lines[0], lines
    assert list(tmp_path.iterdir()) == [], list(tmp_path.iterdir())  # no runs/, outputs/, data/ or mlruns.db
    assert time.monotonic() - t0 < 120


@pytest.mark.fast
def test_a_command_line_that_does_not_compose_is_refused_without_loading_torch(run_python):
    # a typo is answered at start-up, not after torch's import (seconds); a composed one gets the registry's impls
    probe = ("import sys\nfrom experiments.train import main\nsys.argv = ['caher-train', {arg!r}]\n"
             "try:\n    main()\nexcept SystemExit as e:\n    print('exit', e.code)\n"
             "print('torch', 'torch' in sys.modules)\n")
    p = run_python("-c", probe.format(arg="seeed=3"), timeout=300)
    assert p.stdout.split() == ["exit", "2", "torch", "False"] and "did you mean seed?" in p.stderr, p.stdout + p.stderr
    p = run_python("-c", "from experiments.train import compose\nfrom caher.algos import IMPLS\n"
                         "compose(['algo=ddpgfd'])\nprint(sorted(IMPLS))", check=True, timeout=300)
    assert p.stdout.split() == ["['core',", "'ddpgfd',", "'gail']"], p.stdout


# -- caher-demos: every value checked before a set is built -----------------------------------------------
@pytest.mark.fast
@pytest.mark.parametrize("args, needle", [
    (["standrd"], "did you mean standard?"),
    (["standard", "countz=20"], "did you mean counts?"),
    (["standard", "tasks=push,pick_and_plac"], "did you mean pick_and_place?"),  # before push's sets are built
    (["standard", "counts=2000,300"], "did you mean 200?"),
    (["standard", "qualities=high,lo"], "did you mean low?"),
    (["task=pussh", "out=x.npz"], "did you mean push?"),
    (["quality=hgh", "out=x.npz"], "did you mean high?"),
    (["count=-1", "out=x.npz"], "count=-1: use a whole number >= 1"),
    (["seed=-2", "out=x.npz"], "seed=-2: use a whole number >= 0"),
    (["workers=0", "out=x.npz"], "workers=0: use a whole number >= 1"),
    (["progress=maybe", "out=x.npz"], "progress=maybe: use true or false"),
    (["export-minari", "count=21"], "count=21 is not a standard set"),
    (["export-minari", "path=nope.npz"], "path=nope.npz does not exist"),
])
def test_caher_demos_refuses_bad_values_before_building(tmp_path, monkeypatch, capsys, args, needle):
    from caher.demos import cli, dataset

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(dataset, "generate", lambda *a, **k: pytest.fail("generation started"))
    argv = [*args, f"data_dir={tmp_path}/data"] if args[0] != "info" else args
    assert cli.main(argv) == 2
    err = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert len(err) == 1 and needle in err[0], err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.fast
def test_export_minari_of_a_subset_says_first_that_it_builds_the_2000_set_and_how_long(tmp_path, monkeypatch, capsys):
    from caher.demos import cli, dataset

    def stop(*a, **k):
        raise dataset.DemoDataError("stopped here by the test")

    monkeypatch.setattr(dataset, "ensure_standard", stop)
    assert cli.main(["export-minari", "count=20", f"data_dir={tmp_path}/data"]) == 2
    out = capsys.readouterr().out
    assert "2000" in out and re.search(r"\d+(\.\d+)? (s|min)", out) and "out=<file.npz>" in out, out
