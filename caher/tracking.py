"""MLflow logging: resolved config as params, per-epoch metrics at ``step=epoch``, artifacts."""

from __future__ import annotations

import logging
import os
from pathlib import Path


def flatten(d: dict, prefix: str = "") -> dict[str, str]:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(flatten(v, key + "."))
        else:
            out[key] = str(v)
    return out


class Tracker:
    """Thin wrapper over one MLflow run; a no-op when disabled."""

    def __init__(self, enabled: bool, tracking_uri: str, experiment: str):
        self.enabled = enabled
        self.run_id: str | None = None
        if not enabled:
            return
        os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
        logging.getLogger("alembic").setLevel(logging.WARNING)
        import mlflow

        self.mlflow = mlflow
        mlflow.set_tracking_uri(tracking_uri)
        try:
            mlflow.set_experiment(experiment)
        except Exception as e:
            raise RuntimeError(f"cannot open MLflow store {tracking_uri!r} ({e}): fix mlflow.tracking_uri or use mlflow.enabled=false") from None

    def start(self, run_id: str | None = None, run_name: str | None = None, tags: dict | None = None) -> str | None:
        if not self.enabled:
            return None
        run = self.mlflow.start_run(run_id=run_id, run_name=None if run_id else run_name, tags=None if run_id else tags)
        self.run_id = run.info.run_id
        return self.run_id

    def log_params(self, params: dict) -> None:
        if not self.enabled:
            return
        flat = flatten(params)
        existing = self.mlflow.get_run(self.run_id).data.params
        new = {k: v[:6000] for k, v in flat.items() if k not in existing}
        items = list(new.items())
        for i in range(0, len(items), 90):
            self.mlflow.log_params(dict(items[i:i + 90]))

    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        if self.enabled:
            self.mlflow.log_metrics({k: float(v) for k, v in metrics.items()}, step=step)

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        if self.enabled:
            self.mlflow.log_artifact(str(path), artifact_path)

    def set_tags(self, tags: dict) -> None:
        if self.enabled:
            self.mlflow.set_tags(tags)

    def end(self, status: str = "FINISHED") -> None:
        if self.enabled and self.run_id:
            self.mlflow.end_run(status=status)
