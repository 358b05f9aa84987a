"""MLflow stores: a SQLite store keeps its artifacts beside the database, not in the working directory."""

from __future__ import annotations

from pathlib import Path

from caher.tracking import Tracker, artifact_root


def test_sqlite_store_keeps_artifacts_beside_its_database(tmp_path, monkeypatch):
    cwd, store = tmp_path / "cwd", tmp_path / "store"
    cwd.mkdir()
    store.mkdir()
    monkeypatch.chdir(cwd)  # MLflow's own default would put artifacts in ./mlruns here
    uri = f"sqlite:///{store}/mlruns.db"
    tr = Tracker(True, uri, "artifacts-here", spool_dir=None)
    tr.start(run_name="a")
    f = tmp_path / "note.txt"
    f.write_text("x")
    tr.log_artifact(f)
    tr.end()
    found = list((store / "mlruns").rglob("note.txt"))
    assert len(found) == 1 and found[0].read_text() == "x"
    assert not (cwd / "mlruns").exists()
    exp = tr.client.get_experiment(tr.experiment_id)
    assert exp.artifact_location == (store / "mlruns").as_uri()


def test_sweep_creates_the_experiment_with_the_same_root(tmp_path, monkeypatch):
    from experiments.sweep import init_store
    import mlflow

    monkeypatch.chdir(tmp_path)
    uri = f"sqlite:///{tmp_path}/db/s.db"
    Path(tmp_path / "db").mkdir()
    init_store(uri, "swept")
    exp = mlflow.tracking.MlflowClient(uri).get_experiment_by_name("swept")
    assert exp.artifact_location == artifact_root(uri) == (tmp_path / "db" / "mlruns").as_uri()


def test_other_stores_keep_the_servers_default():
    assert artifact_root("http://127.0.0.1:5000") is None
    assert artifact_root("postgresql://u@localhost/db") is None
