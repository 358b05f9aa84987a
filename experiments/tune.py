"""``caher-tune``: an Optuna study over a few of ``td3_caher``'s hyperparameters.

Usage (``key=value``; anything else with a dot is a ``caher-train`` override for every trial)::

    caher-tune trials=20 storage=sqlite:///optuna.db task=push train.epochs=3
    caher-tune trials=20 storage=postgresql://user@127.0.0.1:5432/optuna   # workers on many machines

Objective: the mean eval success over the last ``last`` epochs of a short run. The study lives in an
RDB storage (SQLite by default), so several workers, here or elsewhere, share one study, and a killed
tuner resumes it: a rerun counts the trials already complete and runs the rest. Trials are plain
``caher-train`` configs (``experiments.train.compose``), logged to MLflow like any run.
"""

from __future__ import annotations

import sys
from pathlib import Path

from caher import options
from caher.identity import DEFAULT_TRACKING_URI
from caher.options import OptionError as TuneError  # bad input: one line, exit code 2
from caher.tracking import redact

OPTIONS = {"trials": "10", "storage": "sqlite:///optuna.db", "study": None, "algo": "td3_caher", "task": "push",
           "last": "2", "seed": "0", "runs_dir": "runs/tune", "tracking_uri": DEFAULT_TRACKING_URI}
# The defaults of a short run, for a trial's score to arrive in minutes (overridable).
SHORT = ["train.epochs=3", "train.eval_episodes=20", "train.progress=false"]


def space(trial) -> list[str]:
    """The searched hyperparameters, as caher-train overrides."""
    lr = trial.suggest_float("lr", 1e-4, 3e-3, log=True)
    return [f"agent.lr_actor={lr}", f"agent.lr_critic={lr}",
            f"agent.tau={trial.suggest_float('tau', 0.005, 0.1, log=True)}",
            f"train.updates_per_cycle={trial.suggest_categorical('updates_per_cycle', [20, 40, 100])}",
            f"agent.expl_noise={trial.suggest_float('expl_noise', 0.05, 0.4)}"]


def parse(argv: list[str]) -> tuple[dict[str, str], list[str]]:
    """(options, the dotted caher-train overrides for every trial, in order)."""
    _, opts, overrides = options.parse(argv, OPTIONS, dotted=True)
    for key, low in (("trials", 1), ("last", 1), ("seed", 0)):
        options.whole(key, opts[key], low, f"{key}={OPTIONS[key]}")
    return opts, overrides


def tune(argv: list[str]):
    import optuna
    from optuna.storages import RDBStorage, RetryFailedTrialCallback

    from caher.trainer import Trainer
    from experiments.train import compose

    o, overrides = parse(argv)
    n, last = int(o["trials"]), int(o["last"])
    name = o["study"] or f"{o['algo']}-{o['task']}"
    from caher.validate import check_tracking, validate

    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from caher.validate import compose_error

    try:  # bad values fail here, in one line, not in every trial
        validate(compose([f"algo={o['algo']}", f"task={o['task']}", *SHORT, *overrides]))
        check_tracking(o["tracking_uri"])
    except (HydraException, OmegaConfBaseException) as e:  # an unknown algo, task or key: with did you mean
        raise TuneError(compose_error(e)) from None
    except ValueError as e:
        raise TuneError(str(e)) from None
    try:
        # A heartbeat marks the trials of a killed worker failed; the callback queues them again.
        storage = RDBStorage(o["storage"], heartbeat_interval=30, grace_period=90,
                             failed_trial_callback=RetryFailedTrialCallback(max_retry=1))
    except Exception as e:
        raise TuneError(f"cannot open the study storage {redact(o['storage'])!r} ({str(e).splitlines()[0]}): fix storage=") from None
    study = optuna.create_study(study_name=name, storage=storage, direction="maximize", load_if_exists=True,
                                sampler=optuna.samplers.TPESampler(seed=int(o["seed"])))

    def objective(trial) -> float:
        cfg = compose([f"algo={o['algo']}", f"task={o['task']}", f"seed={o['seed']}", *SHORT, *overrides, *space(trial),
                       f"mlflow.tracking_uri={o['tracking_uri']}", "mlflow.experiment=caher-tune",
                       f"mlflow.run_name={name}-t{trial.number}"])
        cfg.run_dir = str(Path(o["runs_dir"]) / name / f"trial{trial.number:04d}")
        trainer = Trainer(cfg, cfg.run_dir)
        trainer.run()
        hist = trainer.history
        score = sum(m["eval/success_rate"] for m in hist[-last:]) / len(hist[-last:])
        trial.set_user_attr("run_dir", cfg.run_dir)
        return score

    done = sum(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
    if done < n:
        study.optimize(objective, n_trials=n - done)
    print(f"caher-tune: study {name} in {redact(o['storage'])}: {len(study.trials)} trials; best {study.best_value:.3f} with {study.best_params}")
    return study


def main() -> None:
    if options.wants_help(sys.argv[1:]):
        print(__doc__.strip())
        print(f"\noptions (key=value): {', '.join(f'{k}={v}' for k, v in OPTIONS.items())}")
        return
    try:
        tune(sys.argv[1:])
    except TuneError as e:
        print(f"caher-tune: error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
