"""Stage one: the MLflow store (alone, through its client, so a shared tracking server works as well as a
local SQLite file) gathered into one tidy table, one row per (run, epoch). Every table and Figures 2-13
are rendered from that table; it is also what ``caher-report export`` writes as CSV."""

from __future__ import annotations

import logging
import os
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from caher.identity import DEFAULT_TRACKING_URI, Cell, column_of_reading_metric, reading_columns
from caher.tracking import sqlite_path

from .paper import MAKE_TARGET

DEFAULT_URI = DEFAULT_TRACKING_URI  # the store caher-train and caher-sweep write to when given none
REPORT_TAG = "caher.report"

# Tidy columns and their types. Run-level columns repeat on every epoch row of the run. The cell's key and one
# column per axis of its record (caher.identity.Cell: algo, task, demo_quality, demo_count, ratio, action_l2).
RUN_COLUMNS = {
    "run_id": "str", "run_name": "str", "mlflow_experiment": "str", "status": "str",
    "cell": "str", **Cell.column_types(), "experiments": "str", "profile": "str", "seed": "int64",
    "git_commit": "str", "git_dirty": "str", "cpu": "str", "config_digest": "str",
    "demo_success_rate": "float64", "epochs_planned": "float64", "episodes_per_epoch": "float64",
    "eval_episodes": "float64", "seeds_per_process": "float64",
}
# tag -> column (caher.tracking.run_tags is the contract; the cell's tags are its record's, Cell.tags)
TAGS = {**Cell.tag_columns(), "caher.experiment": "experiments", "caher.profile": "profile", "caher.seed": "seed",
        "caher.git_commit": "git_commit", "caher.git_dirty": "git_dirty",
        "caher.cpu": "cpu",  # the machine the run trained on, where the run records it (else empty)
        "caher.config_digest": "config_digest"}  # caher.identity.config_digest (caher-sweep committed=); else empty
PARAMS = {"demos.success_rate": "demo_success_rate", "train.epochs": "epochs_planned",
          "train.episodes_per_epoch": "episodes_per_epoch", "train.eval_episodes": "eval_episodes",
          "train.seeds_per_process": "seeds_per_process"}
# metric (logged at step=epoch by caher.trainer) -> column
METRICS = {"eval/success_rate": "success", "eval/success_rate_ema": "success_ema_logged",
           "eval/final_distance": "final_distance", "eval/action_jitter": "action_jitter",
           "train/success_rate": "train_success", "env_steps": "env_steps", "episodes": "episodes",
           "updates": "updates", "wall_time_s": "wall_time_s"}
EPOCH_COLUMNS = {"epoch": "int64", **{c: "float64" for c in METRICS.values()}}
COLUMNS = {**RUN_COLUMNS, **EPOCH_COLUMNS}
class ReportError(RuntimeError):
    """A one-line error for the user (exit 2, no traceback)."""


def experiment_name(profile: str) -> str:
    return f"caher-{profile}"


def what_to_run(profile: str, experiment: str = "table1") -> str:
    return f"run `make {MAKE_TARGET[experiment]} PROFILE={profile}` first"


def normalize(df: pd.DataFrame) -> pd.DataFrame:
    """The tidy table with every column of ``COLUMNS`` in its type and a stable row order, whether it
    came from the store or from a CSV (so both give the same tables)."""
    df = df.copy()
    mids = reading_columns(df.columns)  # an epoch's readings between its cycles, only where runs logged them
    unkeyed = Cell.unkeyed_columns()  # a cell axis added after these runs: the value they had
    for col, typ in {**COLUMNS, **dict.fromkeys(mids, "float64")}.items():
        if col not in df:
            df[col] = unkeyed.get(col, "" if typ == "str" else np.nan)
        if typ == "str":
            df[col] = df[col].fillna("").astype(str)
        elif typ == "int64":
            df[col] = pd.to_numeric(df[col], errors="coerce").fillna(-1).astype("int64")
        else:
            df[col] = pd.to_numeric(df[col], errors="coerce").astype("float64")
    return df[[*COLUMNS, *mids]].sort_values(["cell", "seed", "run_id", "epoch"]).reset_index(drop=True)


def write_csv(df: pd.DataFrame, path: str | Path) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    normalize(df).to_csv(path, index=False, float_format="%.10g")


def is_finished(status: pd.Series) -> pd.Series:
    """Which runs count as finished: status FINISHED, or none (a CSV exported before runs carried a status)."""
    return status.isin(["FINISHED", ""])


def merge_export(old: pd.DataFrame, new: pd.DataFrame) -> tuple[pd.DataFrame, int]:
    """An export written over an existing CSV: ``new`` (this store's runs) with the runs of ``old`` that it lacks,
    and how many of those were kept. A run of ``old`` is dropped where ``new`` has the same run id, or a run of
    the same profile, cell and seed (trained again) that is finished, or any such run where ``old``'s is not
    finished; the rest (a grid's parts trained on other machines) stay."""
    key = ["profile", "cell", "seed"]

    def keys(df):
        return set(map(tuple, df[key].drop_duplicates().itertuples(index=False)))

    done, any_ = keys(new[is_finished(new["status"])]), keys(new)
    row_key = pd.Series(list(map(tuple, old[key].itertuples(index=False))), index=old.index)
    again = row_key.isin(done) | (row_key.isin(any_) & ~is_finished(old["status"]))
    keep = old[~old["run_id"].isin(set(new["run_id"])) & ~again]
    if keep.empty:
        return new, 0
    return pd.concat([keep, new], ignore_index=True), keep["run_id"].nunique()


def in_experiment(df: pd.DataFrame, name: str) -> pd.Series:
    """Rows whose ``caher.experiment`` list names ``name`` (a cell shared by two grids is one run in both)."""
    return df["experiments"].str.split(",").apply(lambda xs: name in [x.strip() for x in xs])


def export(profile: str | None, uri: str, out: str | Path, experiment: str | None = None, unfinished: bool = False,
           replace: bool = False, from_csv: list[str] | None = None) -> str:
    """``caher-report export``: this store's runs of ``profile`` (of the grid ``experiment`` only; finished ones
    unless ``unfinished``) written to the tidy CSV ``out``, with the runs the CSV held that this store lacks
    (:func:`merge_export`) unless ``replace``. With ``from_csv`` (tidy CSVs or results folders) their runs'
    union stands in for the store: runs trained again elsewhere replace, by the same rule, a committed CSV's
    runs of their cells and seeds. Returns what it wrote, in words."""
    if from_csv:
        df, skipped = read_union(csv_files(from_csv), finished=not unfinished)
        if profile:
            df = df[df["profile"] == profile]
        info = {"skipped": skipped}
    else:
        df, info = gather(profile, uri, unfinished=unfinished)
    if experiment:
        grids = sorted({g for v in df["experiments"] for g in str(v).split(",") if g})
        df = df[in_experiment(df, experiment)]
        if df.empty:
            raise ReportError(f"--experiment {experiment}: no runs of that grid in {experiment_name(profile)}; "
                              f"it has {', '.join(grids) or 'none'}")
    kept = 0
    if Path(out).exists() and not replace:
        df, kept = merge_export(read_csv(out), df)
    write_csv(df, out)
    skipped = ", ".join(f"{n} {s}" for s, n in sorted(info["skipped"].items())) or "none"
    by = df.groupby("status")["run_id"].nunique()
    runs = ", ".join(f"{n} {s.lower()}" for s, n in sorted(by.items()))
    return (f"{runs} runs, {len(df)} (run, epoch) rows -> {out} (skipped: {skipped})"
            + (f"\n  of them {kept} kept from the CSV already there, which this store does not hold (--replace drops them)"
               if kept else ""))


def read_csv(path: str | Path) -> pd.DataFrame:
    if not Path(path).exists():
        raise ReportError(f"no such CSV: {path} (write one with `caher-report export --profile PROFILE -o {path}`)")
    dtype = {c: str for c, t in COLUMNS.items() if t == "str"}
    df = pd.read_csv(path, dtype=dtype, keep_default_na=False, na_values={c: [""] for c, t in COLUMNS.items() if t != "str"})
    missing = [c for c in ("run_id", "algo", "task", "seed", "epoch", "success") if c not in df]
    if missing:
        raise ReportError(f"{path} is not a caher-report export (missing columns {', '.join(missing)})")
    return normalize(df)


def _client(uri: str):
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    logging.getLogger("alembic").setLevel(logging.WARNING)
    logging.getLogger("mlflow").setLevel(logging.WARNING)
    path = sqlite_path(uri)
    if path is not None and not path.exists():  # opening it would create an empty store
        return None
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri)


def _runs(client, experiment_id: str) -> list:
    from mlflow.entities import ViewType

    out, token = [], None
    while True:
        page = client.search_runs([experiment_id], run_view_type=ViewType.ACTIVE_ONLY, max_results=1000, page_token=token)
        out.extend(page)
        token = page.token
        if not token:
            return out


def gather(profile: str, uri: str = DEFAULT_URI, unfinished: bool = False) -> tuple[pd.DataFrame, dict]:
    """(tidy table of the profile's FINISHED runs, info) where info counts the runs skipped by status; with
    ``unfinished`` every run with the epochs it has logged, its ``status`` column saying how it stands (what a
    run cut off by the end of a machine has logged then survives in a CSV). The report's own runs (tag
    ``caher.report=true``) are left out."""
    name = experiment_name(profile)
    client = _client(uri)
    if client is None:
        raise ReportError(f"no MLflow store at {uri}, so no runs in experiment {name}: {what_to_run(profile)}")
    exp = client.get_experiment_by_name(name)
    if exp is None:
        raise ReportError(f"no finished runs in experiment {name} at {uri} (no such experiment): {what_to_run(profile)}")
    rows, skipped = [], {}
    unkeyed = Cell.unkeyed_columns()  # a cell axis added after a run: the value it had (its tag lacking)
    for run in _runs(client, exp.experiment_id):
        tags, params = run.data.tags, run.data.params
        if tags.get(REPORT_TAG) == "true" or "caher.cell" not in tags:
            continue
        if run.info.status != "FINISHED" and not unfinished:
            skipped[run.info.status] = skipped.get(run.info.status, 0) + 1
            continue
        base = {"run_id": run.info.run_id, "run_name": run.info.run_name or "", "mlflow_experiment": name,
                "status": run.info.status}
        base.update({col: tags.get(tag, unkeyed.get(col, "")) for tag, col in TAGS.items()})
        base.update({col: params.get(p) for p, col in PARAMS.items()})
        if base["demo_success_rate"] in (None, "None"):
            base["demo_success_rate"] = None
        per_epoch: dict[int, dict] = {}
        mids = {k: col for k in run.data.metrics if (col := column_of_reading_metric(k))}
        for key, col in {**METRICS, **mids}.items():
            for m in client.get_metric_history(run.info.run_id, key):
                per_epoch.setdefault(int(m.step), {})[col] = m.value
        for epoch in sorted(per_epoch):
            rows.append({**base, "epoch": epoch, **per_epoch[epoch]})
    if not rows:
        extra = f" ({', '.join(f'{n} {s}' for s, n in sorted(skipped.items()))} skipped)" if skipped else ""
        raise ReportError(f"no finished runs in experiment {name} at {uri}{extra}: {what_to_run(profile)}")
    return normalize(pd.DataFrame(rows)), {"skipped": skipped, "uri": uri, "experiment": name}


def eval_states(uri: str, runs: dict[str, int]) -> dict[str, dict[str, np.ndarray]]:
    """The evaluation episodes' states (``eval/epoch_NNNN.npz``, logged by caher.trainer) of each run at
    the given epoch, or at its last logged epoch where that one is missing. Runs without such an artifact
    are left out."""
    client = _client(uri)
    out = {}
    if client is None:
        return out
    import mlflow

    for run_id, epoch in runs.items():
        names = [a.path for a in client.list_artifacts(run_id, "eval") if a.path.endswith(".npz")]
        if not names:
            continue
        want = f"eval/epoch_{epoch:04d}.npz"
        path = want if want in names else sorted(names)[-1]
        with tempfile.TemporaryDirectory() as d:
            local = mlflow.artifacts.download_artifacts(run_id=run_id, artifact_path=path, dst_path=d, tracking_uri=uri)
            with np.load(local) as z:
                out[run_id] = {k: z[k] for k in z.files} | {"epoch": int(Path(path).stem.split("_")[-1])}
    return out


def csv_files(args: list[str]) -> list[Path]:
    """The CSVs named, a folder standing for every runs.csv under it."""
    out = []
    for a in args:
        p = Path(a)
        if p.is_dir():
            found = sorted(p.rglob("runs.csv"))
            if not found:
                raise ReportError(f"no runs.csv under {a}: name a tidy CSV (caher-report export) or a results folder")
            out += found
        else:
            out.append(p)
    return out


def read_union(paths: list[Path], finished: bool = False) -> tuple[pd.DataFrame, dict[str, int]]:
    """The union of several tidy CSVs' runs, and how many runs of each status other than FINISHED it left out.
    A run in two files (same run_id) counts once; two runs of the same cell and seed are an error, since every
    table takes one run per cell and seed. Runs not finished (``export --unfinished``) are left out with
    ``finished``, else kept where no finished run has their cell and seed."""
    frames = [read_csv(p).assign(_file=str(p)) for p in paths]
    df = pd.concat(frames, ignore_index=True).drop_duplicates(["run_id", "epoch"])
    agg = {"cell": ("cell", "first"), "seed": ("seed", "first"), "file": ("_file", "first")}
    if "status" in df:
        agg["status"] = ("status", "first")
    runs = df.groupby("run_id").agg(**agg)
    skipped: dict[str, int] = {}
    if "status" in runs:
        done = is_finished(runs["status"])
        if finished:
            skipped = {str(k): int(v) for k, v in runs[~done]["status"].value_counts().items()}
            drop = ~done
        else:
            key = runs["cell"].astype(str) + "/" + runs["seed"].astype(str)
            drop = ~done & key.isin(set(key[done]))
        df, runs = df[~df["run_id"].isin(runs.index[drop])], runs[~drop]
    dup = runs[runs.duplicated(["cell", "seed"], keep=False)]
    if len(dup):
        (cell, seed), g = next(iter(dup.groupby(["cell", "seed"])))
        raise ReportError(f"cell {cell} seed {seed} has two runs ({' and '.join(sorted(set(g['file'])))}): a report takes "
                          f"one run per cell and seed; pass CSVs of different runs")
    return df.drop(columns="_file"), skipped
