"""``caher-train``: train one agent on one task from a Hydra-composed, schema-checked config.

Examples::

    caher-train algo=td3_her task=push train.epochs=1 train.episodes_per_epoch=10
    caher-train resume=runs/td3_her-push-s0/2026-12-14_10-00-00   # continue a killed run
    caher-train algo=td3_caher seed=0 train.seeds_per_process=3 run_dir=runs/cell   # seeds 0-2 in one process: runs/cell/s0..
    caher-train algo=td3_caher train.seeds_per_process=3 'run_dir="runs/cell-{seed}"'  # or a template (quoted for Hydra)
    caher-train resume=runs/cell/s0   # resume a K-seed job by any of its seed dirs (or its run_dir)
    caher-train algo=td3_her train.epochs=30 extend_from=runs/td3_her-push-s0/2026-12-14_10-00-00 mlflow.experiment=long
                                      # a new run that goes on from that finished 12-epoch run, its epochs copied
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from caher.config import Config, register
# the keys a resumed run may change, and the old behaviour of keys a saved config predates
from caher.identity import CONFIG_FILE, HYDRA_DIR, LEGACY_DEFAULTS, RESUMABLE

log = logging.getLogger("caher")


def load_saved(path: Path) -> DictConfig:
    """A run's saved config over the schema, keys it predates set to their old behaviour."""
    saved = OmegaConf.load(path)
    for key, old in LEGACY_DEFAULTS.items():
        if OmegaConf.select(saved, key, default=None) is None:
            OmegaConf.update(saved, key, old, force_add=True)
    return OmegaConf.merge(OmegaConf.structured(Config), saved)


def resolve(cfg: DictConfig, overrides: list[str] | None = None) -> tuple[Config, Path, bool]:
    """Turn the composed config into a typed ``Config``, its run dir, and whether it resumes. ``overrides``: the
    command line's ``key=value`` (default: Hydra's, of this job), which a resume checks and applies."""
    if cfg.resume:
        from caher.trainer import find_job, seed_dir

        job = find_job(str(cfg.resume))  # a K-seed job (train.seeds_per_process > 1): its first seed's config
        run_dir = Path(job["run_dir"]) if job else Path(cfg.resume)
        saved = seed_dir(job["run_dir"], job["seeds"][0]) / CONFIG_FILE if job else run_dir / CONFIG_FILE
        if not saved.is_file():
            raise FileNotFoundError(f"resume={cfg.resume}: no {CONFIG_FILE} there; "
                                    "pass the run dir of an earlier caher-train run")
        base = load_saved(saved)
        if overrides is None:
            overrides = HydraConfig.get().overrides.task if HydraConfig.initialized() else []
        from caher.validate import check_resume

        check_resume(base, cfg, overrides, cfg.resume)  # before anything is written; RESUMABLE keys pass
        started_for = int(base.train.epochs)
        for o in overrides:
            key = o.split("=", 1)[0].lstrip("+~")
            if key in RESUMABLE:
                OmegaConf.update(base, key, OmegaConf.select(cfg, key), merge=False)
        base.resume = str(run_dir)
        base.run_dir = job["run_dir"] if job else str(run_dir)
        if job and OmegaConf.select(base, "train.seeds_per_process") != len(job["seeds"]):
            raise ValueError(f"resume={cfg.resume}: {saved} is not the first seed of a {len(job['seeds'])}-seed job: "
                             "pass the job's run dir")
        config = OmegaConf.to_object(base)
        if config.train.epochs != started_for:
            from caher.algos import length_bound

            reason = length_bound(config)
            if reason:
                raise ValueError(f"resume={cfg.resume}: {reason}, so this run, started for {started_for} epochs, "
                                 f"would be another run at train.epochs={config.train.epochs}: resume it with "
                                 f"train.epochs={started_for}, or start a new run")
        return config, run_dir, True
    run_dir = Path(cfg.run_dir) if cfg.run_dir else Path(HydraConfig.get().runtime.output_dir)
    cfg.run_dir = str(run_dir)
    anchor_paths(cfg)
    config = OmegaConf.to_object(cfg)
    if config.extend_from:
        check_extend(config, run_dir)
    return config, run_dir, False


def check_extend(config: Config, run_dir: Path) -> None:
    """A new run with ``extend_from`` goes on from runs of its own config and seeds (caher.identity.comparable:
    only where and how far it runs, and how it is logged, may differ): one line naming what differs otherwise."""
    from caher.algos import length_bound
    from caher.identity import VOLATILE, comparable
    from caher.tracking import flatten
    from caher.trainer import extend_dirs, seed_runs

    for (seed_cfg, own), src in zip(seed_runs(config, run_dir)[0], extend_dirs(config)):
        if Path(own).absolute() == src.absolute():
            raise ValueError(f"extend_from={src} is this run's own dir: go on in it with resume={src}")
        saved = src / CONFIG_FILE
        if not saved.is_file():
            raise FileNotFoundError(f"extend_from={config.extend_from}: no {CONFIG_FILE} in {src}; name the run dir of "
                                    "an earlier caher-train run (a K-seed job: the folder of its s<seed> dirs)")
        want, have = flatten(comparable(seed_cfg)), flatten(comparable(OmegaConf.to_object(load_saved(saved))))
        diff = sorted(k for k in want.keys() | have.keys() if want.get(k) != have.get(k))
        if diff:
            raise ValueError(f"extend_from={src}: that run differs from this one in {', '.join(diff[:4])}"
                             f"{' ...' if len(diff) > 4 else ''}; extend a run of the same config and seed (only "
                             f"{', '.join(VOLATILE)} may differ)")
    reason = length_bound(config)
    if reason:
        raise ValueError(f"extend_from={config.extend_from}: {reason}, so a run extended to train.epochs="
                         f"{config.train.epochs} is not the run trained straight there: start this one anew")


def anchor_paths(cfg: DictConfig) -> None:
    """A new run's store and demo paths made absolute before its config is saved, so that ``resume=`` from any
    folder finds the same MLflow store (a relative ``sqlite:///mlruns.db`` is read from the working directory)
    and the same demo files (a relative ``demos.data_dir`` would build the set again elsewhere)."""
    from caher.demos.minari_io import names_minari
    from caher.tracking import sqlite_path

    db = sqlite_path(cfg.mlflow.tracking_uri)
    if db is not None and not db.is_absolute():
        cfg.mlflow.tracking_uri = f"sqlite:///{db.resolve()}"
    for key in ("demos.data_dir", "demos.path"):
        v = OmegaConf.select(cfg, key)
        if key == "demos.path" and v and names_minari(v) and not Path(v).exists():
            continue  # a Minari dataset id, looked up in Minari's root, not a path (caher/demos/minari_io.py)
        if v and not Path(v).is_absolute():
            OmegaConf.update(cfg, key, str(Path(v).resolve()), merge=False)


def _hydra_run_dir(resume, run_dir, default) -> str:
    """Hydra's own output folder (``hydra.run.dir``): the run dir itself, so that Hydra writes nothing outside it
    (``resume=`` dir, else ``run_dir``, else the default ``runs/<algo>-<task>-s<seed>/<time>``); for a K-seed
    job's ``{seed}`` template, the folder that holds its seed dirs."""
    d = str(resume or run_dir or default)
    return str(Path(d).parent) if "{seed}" in d else d


OmegaConf.register_new_resolver("caher_run_dir", _hydra_run_dir, replace=True)
# Hydra's config copy (.hydra/) goes into a new run's dir; a resumed run keeps the one its start wrote.
OmegaConf.register_new_resolver("caher_hydra_subdir", lambda resume: None if resume else HYDRA_DIR, replace=True)


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def app(cfg: DictConfig) -> float:
    from caher.checkpoint import CheckpointError
    from caher.tracking import TrackingError
    from caher.rundir import claim
    from caher.trainer import Trainer, seed_runs
    from caher.validate import check_hardware, check_tracking, validate

    join_baselines()
    try:
        config, run_dir, resume = resolve(cfg)
        validate(config)
        check_hardware(config)
        for _, d in seed_runs(config, run_dir)[0]:
            claim(d)  # one process per run dir: a second caher-train here is refused before it writes
        if config.mlflow.enabled:
            check_tracking(config.mlflow.tracking_uri)
        trainer = Trainer(config, run_dir, resume=resume)
        metrics = trainer.run()
    except (FileNotFoundError, ValueError, CheckpointError, TrackingError) as e:
        # One clear line; Hydra would print a stack trace instead.
        print(f"caher-train: error: {e}", file=sys.stderr)
        sys.exit(2)
    log.info("run dir: %s", run_dir)
    if trainer.stop.requested:  # stopped by a signal at a safe point: not finished (the shell's 128 + signal)
        sys.exit(128 + trainer.stop.signum)
    return float(metrics.get("eval/success_rate", 0.0))


def compose_dict(overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """The composed config of these overrides, before it is typed (no run dir, no Hydra job)."""
    from hydra import compose as hydra_compose, initialize_config_module

    register()
    with initialize_config_module(config_module="experiments.conf", version_base="1.3"):
        cfg = hydra_compose(config_name="config", overrides=list(overrides))
    join_baselines()
    return cfg


def join_baselines() -> None:
    """impl=ddpgfd and impl=gail join the registry (caher.algos.IMPLS) once a command line has composed: they
    import torch, which a refused command line (a typo) never needs."""
    import baselines.ddpgfd  # noqa: F401
    import baselines.gail  # noqa: F401


def compose(overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """The typed config ``caher-train`` would build from these overrides (no run dir, no Hydra job)."""
    return OmegaConf.to_object(compose_dict(overrides))


def precheck(argv: list[str]) -> None:
    """The command line checked before Hydra makes the run dir, so that a refused run writes nothing: composed
    (an unknown preset, key or value: one line with "did you mean"), then the checks ``app`` makes before it
    trains (values, hardware, a resume's overrides, a missing demos.path, the MLflow store). Raises
    ``ValueError`` or ``FileNotFoundError`` in one line. Hydra's own flags (``--help``, ``--cfg``, ``-m``...)
    are left to Hydra."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from caher.demos.minari_io import names_minari
    from caher.validate import check_hardware, check_tracking, compose_error, validate

    if any(a.startswith("-") for a in argv):
        return
    try:
        cfg = compose_dict(argv)
        if cfg.resume:
            config = resolve(cfg, [a for a in argv if not a.lstrip("+~").startswith("hydra")])[0]
        else:
            config = OmegaConf.to_object(cfg)
    except (HydraException, OmegaConfBaseException) as e:
        raise ValueError(compose_error(e)) from None
    validate(config)
    check_hardware(config)
    path = config.demos.path
    if path and not cfg.resume and not Path(path).exists() and not names_minari(path):
        raise FileNotFoundError(f"demos.path={path} does not exist: build it with `caher-demos ... out={path}` "
                                "or drop demos.path to use a standard set")
    if config.mlflow.enabled:
        check_tracking(config.mlflow.tracking_uri)


def main() -> None:
    register()
    try:
        precheck(sys.argv[1:])
    except (FileNotFoundError, ValueError) as e:
        print(f"caher-train: error: {e}", file=sys.stderr)
        sys.exit(2)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        app()
    except KeyboardInterrupt:  # Ctrl-C before training started, or a second one: the run dir says KILLED
        print("caher-train: interrupted (SIGINT); resume=<run dir> continues from its last checkpoint, if any",
              file=sys.stderr)
        sys.exit(128 + 2)


if __name__ == "__main__":
    main()
