"""MLflow stores: a SQLite store keeps its artifacts beside the database, not in the working directory."""

from __future__ import annotations

from pathlib import Path

import pytest

from caher.tracking import Tracker, artifact_root

pytestmark = pytest.mark.fast  # make test-fast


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
    from experiments.launch import init_store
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


def test_a_resumed_run_logs_each_epoch_once(tmp_path, monkeypatch):
    """Resumed from the checkpoint before its last (caher.checkpoint's fallback), a run redoes an epoch it
    logged already: the store keeps one value per epoch."""
    monkeypatch.chdir(tmp_path)
    uri = f"sqlite:///{tmp_path}/mlruns.db"
    tr = Tracker(True, uri, "once")
    run_id = tr.start(run_name="r")
    for epoch in (1, 2):
        tr.log_metrics({"env_steps": 100 * epoch, "eval/success_rate": 0.1 * epoch}, step=epoch)
    tr.end("KILLED")
    again = Tracker(True, uri, "once")
    assert again.start(run_id=run_id) == run_id and again.logged_steps == {1, 2}
    again.log_metrics({"env_steps": 200, "eval/success_rate": 0.2}, step=2)  # redone epoch 2
    again.log_metrics({"env_steps": 300, "eval/success_rate": 0.3}, step=3)
    again.end()
    for key in ("env_steps", "eval/success_rate"):
        steps = sorted(m.step for m in again.client.get_metric_history(run_id, key))
        assert steps == [1, 2, 3], (key, steps)


def test_artifact_names_cannot_leave_the_artifact_folder(tmp_path, monkeypatch):
    import pytest

    monkeypatch.chdir(tmp_path)
    tr = Tracker(True, f"sqlite:///{tmp_path}/mlruns.db", "names")
    tr.start(run_name="r")
    f = tmp_path / "x.npz"
    f.write_text("x")
    for bad in ("../../x.npz", "/tmp/x.npz", "eval/../../x.npz"):
        with pytest.raises(ValueError, match="leaves the run's artifact folder"):
            tr.log_artifact_as(f, bad)
    with pytest.raises(ValueError, match="leaves the run's artifact folder"):
        tr.log_artifact(f, "../up")
    tr.log_artifact_as(f, "eval/epoch_0001.npz")  # a plain name is fine
    tr.end()
    assert len(list((tmp_path / "mlruns").rglob("epoch_0001.npz"))) == 1
    assert not (tmp_path / "x.npz.copy").exists() and len(list(tmp_path.parent.glob("x.npz"))) == 0


def test_an_end_the_store_did_not_take_waits_in_the_spool_until_the_run_is_resumed(tmp_path):
    """The store took every metric but not the run's end: the spool still holds a record (so caher-sweep resumes
    the finished run), and the resumed run clears it and ends its MLflow run itself."""
    from caher.tracking import Spool

    uri = f"sqlite:///{tmp_path}/s.db"
    tr = Tracker(True, uri, "end-waits", spool_dir=tmp_path / "run")
    run_id = tr.start(run_name="r")
    tr.log_metrics({"m": 1.0}, step=1)
    real = tr.client.set_terminated

    def refused(*a, **k):
        raise ConnectionError("Connection refused")

    tr.client.set_terminated = refused
    tr.end()  # warns, no exception
    spool = Spool(tmp_path / "run" / "mlflow-spool")
    assert [r["kind"] for r in spool.pending()] == ["end"]
    assert tr.client.get_run(run_id).info.status == "RUNNING"
    tr.client.set_terminated = real
    tr2 = Tracker(True, uri, "end-waits", spool_dir=tmp_path / "run")
    assert tr2.start(run_id=run_id) == run_id and not spool.dir.exists()
    tr2.end()
    assert tr2.client.get_run(run_id).info.status == "FINISHED"
    assert [m.step for m in tr2.client.get_metric_history(run_id, "m")] == [1]
