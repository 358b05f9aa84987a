"""What identifies a run, and what its run dir holds: the one place every part of caher reads them from.

* :func:`cell_key` (+ the seed) names a run: its MLflow run name and tags (:mod:`caher.tracking`) and its
  run dir under a sweep (``<runs_dir>/<profile>/<cell>/s<seed>``, experiments/sweep.py);
* :data:`VOLATILE` — keys that do not identify a run: a sweep compares a run's saved config with the one its
  grid asks for without them (:func:`comparable`), and :func:`config_digest` fingerprints what is left, so that
  a run exported to a tidy CSV can be matched to a grid's run on another machine;
* :data:`RESUMABLE` — keys a resumed run may change (``caher-train resume=``, :func:`caher.validate.check_resume`);
  every one of them is also in :data:`VOLATILE`, so that a run resumed with one of them is still the same run;
* :data:`LEGACY_DEFAULTS` — keys added after runs were saved without them, set to how those runs behaved;
* :data:`UNDIGESTED_AT` — keys added after runs were digested without them, left out of the digest at that value;
* the names of an epoch's readings of success between its cycles (``train.evals_per_epoch`` > 1): the
  trainer's MLflow metrics and the tidy table's columns (:func:`reading_metric`, :func:`reading_column`);
* the run dir's file names (``*_FILE``) and :data:`DEFAULT_TRACKING_URI`, the MLflow store of every command
  that is given none (``caher-train``, ``caher-sweep``, ``caher-tune``, ``caher-report``; the Makefile's
  ``make mlflow-ui`` repeats it, since make cannot import it).

Plain data and pure functions, no imports of torch or MLflow: the reports read it too.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

# -- the MLflow store ---------------------------------------------------------------------------------------
DEFAULT_TRACKING_URI = "sqlite:///mlruns.db"  # relative: caher-train anchors it to the folder it starts in

# -- a run dir's files (caher.trainer writes them; caher-sweep and resume read them) ------------------------
CONFIG_FILE = "config.yaml"  # the run's full config, as trained: what resume continues and a sweep compares
STATUS_FILE = "status.json"  # how far it got (status, epoch, MLflow run id): a sweep skips, resumes or restarts by it
CHECKPOINT_FILE = "checkpoint.pt"  # caher.checkpoint: the state resume starts from, after every checkpoint_every epochs
POLICY_FILE = "policy.pt"  # caher.policy: the actor and normalisers alone, for evaluation and rendering
EVAL_FILE = "eval_last.npz"  # the last evaluation's states (in MLflow as eval/epoch_<n>.npz, Figures 14-15)
JOB_FILE = "job.json"  # in each seed dir of a K-seed job (caher.trainer): the job's run dir and seeds
LOG_FILE = "train.log"  # Hydra's job log (``<hydra.job.name>.log``, the run dir being Hydra's output dir)
SPOOL_DIR = "mlflow-spool"  # what the MLflow store did not take yet (caher.tracking.Spool)
HYDRA_DIR = ".hydra"  # Hydra's config copy, written by a new run (a resumed run keeps its start's)
# caher.checkpoint's files beside a checkpoint: the one kept before it, and the checksum of each
PREV_SUFFIX = ".prev"
CHECKSUM_SUFFIX = ".sha256"
# Any one of these in a folder marks it as a caher-train run dir, which a sweep may delete for a fresh start.
RUN_FILES = (STATUS_FILE, CONFIG_FILE, CHECKPOINT_FILE, JOB_FILE, LOG_FILE)

# -- which config keys identify a run -----------------------------------------------------------------------
# Keys a resumed run may change; everything else comes from the run's saved config.
RESUMABLE = ("train.epochs", "train.progress", "train.torch_threads", "train.vector_env", "device")
# Keys whose value may differ between the saved and the wanted config of the same run without it being another
# run: where it runs, how it is logged, and how far it goes (train.epochs: a run with fewer epochs than the
# profile asks is resumed to reach them; train.seeds_per_process: a seed stacked with others gives its curve
# alone, bit for bit at fp32, docs/stacked.md). Every RESUMABLE key is one (a resume must not make another run).
VOLATILE = ("run_dir", "resume", "device", "mlflow", "sweep", "train.progress", "train.torch_threads",
            "train.vector_env", "train.epochs", "train.seeds_per_process", "demos.data_dir", "demos.path")
# Keys added after runs were saved without them, with the value that matches how those runs
# behaved (the new default differs), so that resuming an older run does not change its method.
LEGACY_DEFAULTS = {"caher.fit_demos": True}
# Keys added after runs were digested without them, left out of :func:`comparable` at the value every run had
# before (so those runs' digests, committed in CSVs, stay theirs); another value makes another run.
UNDIGESTED_AT = {"train.evals_per_epoch": 1}

# -- an epoch's readings between its cycles (train.evals_per_epoch > 1) -------------------------------------
# Reading i of an epoch is logged with the epoch as eval/mid<i>/success_rate and eval/mid<i>/env_steps
# (caher.trainer); the tidy table (reports.gather) holds them as success_mid<i> and env_steps_mid<i>, which
# reports.stats reads. Metric leaf -> column stem, success first:
READINGS = {"success_rate": "success", "env_steps": "env_steps"}
_READING_METRIC = re.compile(r"eval/mid(\d+)/(%s)" % "|".join(READINGS))
_READING_COLUMN = re.compile(r"(%s)_mid(\d+)" % "|".join(READINGS.values()))


def reading_metric(part: int, leaf: str) -> str:
    """The MLflow metric of reading ``part`` of an epoch: ``leaf`` is a key of :data:`READINGS`."""
    assert leaf in READINGS, leaf
    return f"eval/mid{part}/{leaf}"


def reading_column(part: int, stem: str) -> str:
    """The tidy table's column of reading ``part``: ``stem`` is a value of :data:`READINGS`."""
    assert stem in READINGS.values(), stem
    return f"{stem}_mid{part}"


def column_of_reading_metric(metric: str) -> str | None:
    """The tidy table's column for an MLflow metric of a reading, or None for any other metric."""
    m = _READING_METRIC.fullmatch(metric)
    return None if m is None else reading_column(int(m[1]), READINGS[m[2]])


def reading_columns(columns) -> list[str]:
    """The readings' columns among ``columns``, by reading, success before env steps."""
    order = list(READINGS.values())
    found = [(int(m[2]), order.index(m[1]), c) for c in columns if (m := _READING_COLUMN.fullmatch(str(c)))]
    return [c for *_, c in sorted(found)]


def reading_parts(columns) -> list[int]:
    """The readings (``i`` of ``success_mid<i>``) among ``columns``, in order."""
    return sorted({int(m[2]) for c in columns if (m := _READING_COLUMN.fullmatch(str(c))) and m[1] == "success"})


def fmt_number(x: float) -> str:
    """1.0 -> '1', 0.5 -> '0.5': numbers in cell keys read as written in the presets."""
    return f"{float(x):g}"


def cell_key(cfg) -> str:
    """The run's grid cell as a stable, readable key: ``algo/task/quality/n<count>/r<ratio>/l<action_l2>``
    (``td3_caher/push/high/n2000/r1:1/l1``). A run without demos has quality ``none``, count 0 and
    ratio ``-``, so ``ddpg`` and ``ddpg_her`` cells are the same whatever demo set a grid names."""
    d = cfg.demos
    has_demos = bool(d.path) or d.count > 0
    quality = getattr(d.quality, "value", d.quality) if has_demos else "none"
    ratio = d.ratio if has_demos else "-"
    return f"{cfg.algo}/{cfg.task.name}/{quality}/n{d.count if has_demos else 0}/r{ratio}/l{fmt_number(cfg.actor.action_l2)}"


def comparable(cfg) -> dict:
    """``cfg`` (a :class:`caher.config.Config`) as a plain dict without its :data:`VOLATILE` keys: two configs of
    the same run compare equal."""
    from omegaconf import OmegaConf

    d = OmegaConf.to_container(OmegaConf.structured(cfg), resolve=False, enum_to_str=True)
    for key in VOLATILE:
        node, *rest = key.split(".")
        if rest:
            d.get(node, {}).pop(rest[0], None)
        else:
            d.pop(node, None)
    for key, value in UNDIGESTED_AT.items():
        node, leaf = key.split(".")
        if d.get(node, {}).get(leaf, value) == value:
            d.get(node, {}).pop(leaf, None)
    return d


def config_digest(cfg) -> str:
    """A 16-hex-digit fingerprint of :func:`comparable` ``(cfg)``: equal for two configs of the same run, on any
    machine (paths, device and logging are VOLATILE). The trainer tags each run with it (``caher.config_digest``,
    the tidy CSV's ``config_digest``), and ``caher-sweep committed=`` counts a committed run as done by it."""
    text = json.dumps(comparable(cfg), sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def prev_file(path: str | Path) -> Path:
    """The file :mod:`caher.checkpoint` keeps before the latest ``path``."""
    path = Path(path)
    return path.with_name(path.name + PREV_SUFFIX)


def resumable(run_dir: str | Path) -> bool:
    """A checkpoint to resume from: the latest, or the one kept before it, which caher-train falls back to when
    the latest is cut off or corrupt (caher.checkpoint.load)."""
    ck = Path(run_dir) / CHECKPOINT_FILE
    return ck.is_file() or prev_file(ck).is_file()
