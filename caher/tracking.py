"""MLflow logging: resolved config as params, per-epoch metrics at ``step=epoch``, artifacts; store opening
retried for runs that start together, and a local queue for what a store that went away did not take."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import random
import shutil
import time
from pathlib import Path

from . import hardware
from .identity import SPOOL_DIR, Cell, config_digest  # Cell: the run's name and tags below

try:
    import fcntl
except ImportError:  # not on Windows: no schema lock there, the retries remain
    fcntl = None


def flatten(d: dict, prefix: str = "") -> dict[str, str]:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(flatten(v, key + "."))
        else:
            out[key] = str(v)
    return out


def git_state(paths: tuple[str, ...] = ()) -> tuple[str, bool]:
    """(commit, dirty) of the source tree this package was imported from; ('unknown', False) outside git.
    ``paths``: git pathspecs dirt counts in (default: the whole tree)."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10)
        if commit.returncode != 0:
            return "unknown", False
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", *paths], cwd=root,
                               capture_output=True, text=True, timeout=10)
        return commit.stdout.strip(), bool(dirty.stdout.strip())
    except (OSError, subprocess.SubprocessError):
        return "unknown", False


def run_name(cfg) -> str:
    """A run's MLflow name: its cell key and seed (``td3_caher/push/high/n2000/r1:1/l1/s0``), the same path as
    its run dir under a sweep's ``<runs_dir>/<profile>``, so it is unique in its experiment (``caher-<profile>``)
    and says in the runs list which cell it is."""
    return f"{Cell.of(cfg)}/s{cfg.seed}"


def run_tags(cfg, env_id: str | None = None, run_dir: str | Path | None = None) -> dict[str, str]:
    """The tag contract that sweeps and reports share (README, "Runs in MLflow"): one place derives it, one
    tag per fact (``caher.*`` only); ``env_id`` and ``run_dir`` where the trainer knows them. The cell's tags are
    its record's (caher.identity.Cell.tags: ``caher.cell`` and one per axis), so that a new axis is tagged too."""
    commit, dirty = git_state()
    return {
        **Cell.of(cfg).tags(),
        "caher.seed": str(cfg.seed),
        "caher.experiment": cfg.sweep.experiments,
        "caher.profile": cfg.sweep.profile,
        "caher.git_commit": commit,
        "caher.git_dirty": str(dirty).lower(),
        "caher.cpu": hardware.describe(),  # the machine's CPU and kernel set: results are exact only on the same one
        "caher.config_digest": config_digest(cfg),  # the run's config less VOLATILE keys (caher-sweep committed=)
        **({"caher.env_id": env_id} if env_id else {}),
        **({"caher.run_dir": str(run_dir)} if run_dir is not None else {}),
    }


class TrackingError(RuntimeError):
    """The MLflow store cannot be opened or written at start (one line, for ``caher-train`` to print)."""


log = logging.getLogger("caher")

# Errors another try can fix, when opening a store or writing to it: processes that open a new SQLite store
# at the same moment race on its schema ("table ... already exists"), two that create the same experiment
# race on its unique name (SQLite "UNIQUE constraint failed", PostgreSQL "duplicate key value", MLflow's
# RESOURCE_ALREADY_EXISTS from a server), a busy SQLite file ("database is locked"), and PostgreSQL's
# serialization failures and deadlocks (PostgreSQL docs, "Serialization Failure Handling": retry them).
TRANSIENT = ("already exists", "database is locked", "unique constraint failed", "duplicate key value",
             "resource_already_exists", "deadlock", "could not serialize", "temporarily_unavailable")
ATTEMPTS = 8
# MLflow error codes that no retry fixes: a queued record refused with one of them is set aside, not resent.
PERMANENT = {"INVALID_PARAMETER_VALUE", "RESOURCE_DOES_NOT_EXIST", "PERMISSION_DENIED", "UNAUTHENTICATED",
             "BAD_REQUEST", "INVALID_STATE", "ENDPOINT_NOT_FOUND"}
# With a local queue a failed HTTP request should cost seconds, not the MLflow client's default of 7
# retries with backoff factor 2 (about 4 minutes, MLflow docs, environment variables); set only where unset.
SHORT_HTTP = {"MLFLOW_HTTP_REQUEST_MAX_RETRIES": "2", "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR": "1",
              "MLFLOW_HTTP_REQUEST_TIMEOUT": "60"}


def _first_line(e: BaseException) -> str:
    s = str(e).strip()
    return s.splitlines()[0][:300] if s else type(e).__name__


def _transient(e: BaseException) -> bool:
    s = str(e).lower()
    return any(t in s for t in TRANSIENT)


def _permanent(e: BaseException) -> bool:
    return getattr(e, "error_code", None) in PERMANENT


def _is_http(uri: str) -> bool:
    return uri.startswith(("http://", "https://"))


def _retry(fn, *args, **kwargs):
    """``fn(*args, **kwargs)``, tried again after a short random pause on a transient error (random, so that
    processes that collided once do not collide again in lock step)."""
    for attempt in range(1, ATTEMPTS + 1):
        try:
            return fn(*args, **kwargs)
        except Exception as e:
            if attempt == ATTEMPTS or not _transient(e):
                raise
            delay = random.uniform(0.05, 0.25) * attempt
            log.info("MLflow store busy (%s); try %d of %d in %.2f s", _first_line(e), attempt + 1, ATTEMPTS, delay)
            time.sleep(delay)


@contextlib.contextmanager
def _store_lock(uri: str):
    """For an ``sqlite:///`` store: an exclusive ``flock`` on the database's folder while the store is opened,
    so that processes starting together create a new schema one at a time. flock(2) locks are separate from
    the POSIX (fcntl) locks SQLite takes on the database file itself (flock(2), "Notes"; SQLite docs, "File
    Locking And Concurrency"), and the folder, not a lock file, is locked so that nothing is left beside it."""
    path = sqlite_path(uri)
    fd = None
    if path is not None and fcntl is not None:
        try:
            fd = os.open(Path(path).parent, os.O_RDONLY)
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:
            if fd is not None:
                os.close(fd)
            fd = None
    try:
        yield
    finally:
        if fd is not None:
            os.close(fd)  # closing the descriptor releases the lock


def redact(uri: str) -> str:
    """``uri`` as it may be printed or logged: a password in it replaced by ``***``
    (``postgresql://caher:***@127.0.0.1:5433/optuna``)."""
    from urllib.parse import urlsplit, urlunsplit

    try:
        u = urlsplit(str(uri))
        if u.password is None:
            return str(uri)
        host = u.netloc.rsplit("@", 1)[1]
        return urlunsplit(u._replace(netloc=f"{u.username}:***@{host}"))
    except ValueError:
        return str(uri)


STEP_METRIC = "env_steps"  # a metric every epoch logs (caher.trainer.Trainer.epoch_metrics)


def safe_artifact_path(name: str) -> str:
    """``name`` if it is a relative path that stays inside the run's artifact folder, else ``ValueError``
    (an absolute name or a ``..`` part would write outside it)."""
    p = Path(str(name))
    if p.is_absolute() or ".." in p.parts or str(name).startswith("~"):
        raise ValueError(f"artifact name {name!r} leaves the run's artifact folder: use a relative path "
                         "without '..' (e.g. eval/epoch_0001.npz)")
    return str(name)


def absolute_uri(uri: str, cwd: str | Path | None = None) -> str:
    """``uri`` with a relative file path in it made absolute against ``cwd`` (the working directory): an
    ``sqlite:///`` database, a ``file:`` URI or a bare path (MLflow's file store); any other URI (a server,
    PostgreSQL) as it is. A process started in another folder then opens the same store."""
    base = Path(cwd) if cwd is not None else Path.cwd()
    s = str(uri)
    path = sqlite_path(s)
    if path is not None:
        return s if path.is_absolute() else f"sqlite:///{os.path.abspath(base / path)}"
    if s.startswith("file:"):
        rest = s[len("file:"):]
        return s if rest.startswith("/") else Path(os.path.abspath(base / rest)).as_uri()
    if "://" not in s and (s.startswith((".", "~")) or "/" in s):  # a bare path; not "databricks"
        return os.path.abspath(base / Path(s).expanduser())
    return s


def sqlite_path(uri: str) -> Path | None:
    """The database file of an ``sqlite:///`` URI (relative to the working directory, as MLflow reads it)."""
    return Path(uri[len("sqlite:///"):]) if uri.startswith("sqlite:///") and ":memory:" not in uri else None


def artifact_root(uri: str) -> str | None:
    """Where a new experiment of this store keeps its artifacts: ``<database folder>/mlruns`` for an
    ``sqlite:///`` store, so that a store in a temporary folder keeps its artifacts there too (MLflow's
    default is ``./mlruns`` of the working directory, mlflow/store/tracking/__init__.py
    DEFAULT_LOCAL_FILE_AND_ARTIFACT_PATH); the server's own default (None) for any other store."""
    path = sqlite_path(uri)
    return (path.resolve().parent / "mlruns").as_uri() if path is not None else None


def open_experiment(client, name: str, uri: str, view: bool = True):
    """The experiment ``name`` of the store behind ``client``, created with :func:`artifact_root` if missing
    (a creation race lost to another process is a transient error: it is read again); with ``view``, given
    the runs-table view :data:`VIEW_ID` if it has none (:func:`add_runs_view`)."""
    def get_or_create():
        exp = client.get_experiment_by_name(name)
        if exp is None:
            client.create_experiment(name, artifact_location=artifact_root(uri))
            exp = client.get_experiment_by_name(name)
        return exp

    exp = _retry(get_or_create)
    if view and exp is not None:
        add_runs_view(client, exp)
    return exp


# The MLflow UI's runs table shows the run name, its time and source, and no metric or tag until they are
# picked under "Columns"; a server cannot choose other default columns. Since MLflow 3.15 the table's
# saved views ("Views" on the experiment page, shareable by URL: ``#/experiments/<id>/runs?viewStateShareKey=
# <view id>``) are experiment tags ``mlflow.sharedViewState.<view id>`` holding {"name", "createdAt",
# "updatedAt", "state"}, "state" being the JSON of the table's UI state (selectedColumns, columnOrder,
# columnWidths; column ids as ``metrics.`<key>```), read in mlflow/server/js (experiment page, saved views),
# which fills what a state leaves out with its defaults. An older MLflow keeps the tag and ignores it.
VIEW_ID = "caher"
VIEW_TAG = f"mlflow.sharedViewState.{VIEW_ID}"
VIEW_COLUMNS = ("metrics.`eval/success_rate`", "metrics.`eval/success_rate_ema`", "metrics.`wall_time_s`",
                "tags.`caher.algo`", "tags.`caher.task`", "tags.`caher.demo_quality`", "tags.`caher.demo_count`",
                "tags.`caher.ratio`", "tags.`caher.action_l2`", "tags.`caher.seed`", "tags.`caher.experiment`")
RUN_NAME_COLUMN = "attributes.`Run Name`"


def runs_view() -> str:
    """The experiment tag's value of the view :data:`VIEW_ID`: every run's name (its cell and seed) in full, its
    success curve's last values and wall time, and the cell's parts as tag columns."""
    state = {"selectedColumns": list(VIEW_COLUMNS), "columnOrder": [RUN_NAME_COLUMN, *VIEW_COLUMNS],
             "columnWidths": {RUN_NAME_COLUMN: 340, **{c: 150 for c in VIEW_COLUMNS}}}
    now = int(time.time() * 1000)
    return json.dumps({"name": VIEW_ID, "createdAt": now, "updatedAt": now, "state": json.dumps(state)})


def add_runs_view(client, exp) -> None:
    """Give ``exp`` the view :data:`VIEW_ID` if it has none (one a user saved over it is kept). Best effort:
    a store that refuses it (a server's permissions) leaves the runs as they are."""
    if VIEW_TAG in (exp.tags or {}):
        return
    try:
        _retry(client.set_experiment_tag, exp.experiment_id, VIEW_TAG, runs_view())
    except Exception as e:
        log.info("MLflow store did not take the runs view %r of experiment %s (%s)", VIEW_ID, exp.name, _first_line(e))


class Spool:
    """What the store did not take, in order, in a folder of the run dir: ``queue.jsonl`` (one record a line,
    fsynced), ``sent`` (the last record sent), ``files/`` (copies of artifacts, which the run overwrites),
    ``rejected.jsonl`` (records the store refused for good)."""

    def __init__(self, d: Path):
        self.dir = d
        self.queue = d / "queue.jsonl"
        self.sent_file = d / "sent"

    def _records(self) -> list[dict]:
        if not self.queue.is_file():
            return []
        out = []
        for line in self.queue.read_text().splitlines():
            try:
                out.append(json.loads(line))
            except ValueError:  # a line cut off by a kill while it was written
                continue
        return out

    def _sent(self) -> int:
        try:
            return int(self.sent_file.read_text().strip() or 0)
        except (OSError, ValueError):
            return 0

    def pending(self) -> list[dict]:
        sent = self._sent()
        return [r for r in self._records() if r["seq"] > sent]

    def append(self, rec: dict, src: str | Path | None = None) -> None:
        records, sent = self._records(), self._sent()
        if rec["kind"] == "metrics" and any(r["seq"] > sent and r["kind"] == "metrics" and r["run_id"] == rec["run_id"]
                                            and r["step"] == rec["step"] and r["metrics"] == rec["metrics"] for r in records):
            return  # already queued (a resumed run logging the checkpoint's last epoch again)
        seq = max([sent, *(r["seq"] for r in records)]) + 1
        rec = {**rec, "seq": seq}
        self.dir.mkdir(parents=True, exist_ok=True)
        if src is not None:
            rel = Path("files") / f"{seq:08d}" / Path(src).name
            (self.dir / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, self.dir / rel)
            rec["file"] = str(rel)
        with open(self.queue, "ab") as f:
            if f.tell() and not self.queue.read_bytes().endswith(b"\n"):
                f.write(b"\n")  # end a line cut off by a kill, so that this record stays readable
            f.write((json.dumps(rec) + "\n").encode())
            f.flush()
            os.fsync(f.fileno())

    def mark(self, seq: int) -> None:
        tmp = self.sent_file.with_name("sent.tmp")
        tmp.write_text(str(seq))
        os.replace(tmp, self.sent_file)

    def reject(self, rec: dict, e: BaseException) -> None:
        with open(self.dir / "rejected.jsonl", "a") as f:
            f.write(json.dumps({**rec, "error": _first_line(e)}) + "\n")
        self.mark(rec["seq"])

    def clear(self) -> None:
        """All sent: remove the queue (first: a kill after it leaves only the marker, which is harmless)."""
        self.queue.unlink(missing_ok=True)
        self.sent_file.unlink(missing_ok=True)
        shutil.rmtree(self.dir / "files", ignore_errors=True)
        try:
            self.dir.rmdir()  # kept if it holds rejected.jsonl
        except OSError:
            pass


class Tracker:
    """Thin wrapper over one MLflow run; a no-op when disabled.

    Opening the store is retried on the errors of processes that start together (``TRANSIENT``), with an
    ``sqlite:///`` store's schema created under a lock. With ``spool_dir`` (the run dir), metrics, tags and
    artifacts the store does not take (server gone, SQLite busy) wait in ``<spool_dir>/mlflow-spool`` and are
    sent in order, once, at the next log call that finds the store answering, or when a resumed run starts;
    training goes on meanwhile. Metrics keep the timestamp of their first try, so a record sent again after a
    lost reply is the same row, which MLflow's SQL store keeps once (its metrics' primary key is key,
    timestamp, step, run, value). Without ``spool_dir`` a failed write raises, as before.
    """

    def __init__(self, enabled: bool, tracking_uri: str, experiment: str, spool_dir: str | Path | None = None):
        self.enabled = enabled
        self.run_id: str | None = None
        self.logged_steps: set[int] = set()  # steps of a resumed run that the store has (see start)
        self.uri = tracking_uri
        self.spool = Spool(Path(spool_dir) / SPOOL_DIR) if enabled and spool_dir is not None else None
        self._down = False  # an outage already warned about
        if not enabled:
            return
        os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
        if self.spool is not None and _is_http(tracking_uri):
            for k, v in SHORT_HTTP.items():
                os.environ.setdefault(k, v)
        logging.getLogger("alembic").setLevel(logging.WARNING)
        import mlflow

        mlflow.set_tracking_uri(tracking_uri)
        try:
            with _store_lock(tracking_uri):
                exp = open_experiment(mlflow.tracking.MlflowClient(tracking_uri), experiment, tracking_uri)
            if exp is None:
                raise RuntimeError(f"experiment {experiment!r} not found after creating it")
        except Exception as e:
            raise TrackingError(f"cannot open MLflow store {redact(tracking_uri)!r} ({_first_line(e)}): "
                                "fix mlflow.tracking_uri or use mlflow.enabled=false") from None
        # New runs start in this experiment by id, not in "the active one" (mlflow.set_experiment is not
        # called: when two processes create an experiment at once, the loser's set_experiment returns without
        # making it active, mlflow/tracking/fluent.py, RESOURCE_ALREADY_EXISTS branch).
        self.experiment_id = exp.experiment_id
        self.client = mlflow.tracking.MlflowClient(tracking_uri)

    def start(self, run_id: str | None = None, run_name: str | None = None, tags: dict | None = None) -> str | None:
        if not self.enabled:
            return None
        # Through the client by run id, never MLflow's fluent "active run": a process may hold several runs
        # at once (caher.stacked: one per seed), and the fluent API keeps one per process.
        try:
            if run_id:
                _retry(self.client.update_run, run_id, status="RUNNING")
                run = _retry(self.client.get_run, run_id)
            else:
                from mlflow.tracking.context.registry import resolve_tags  # what a fluent start adds: user, source, git

                run = _retry(self.client.create_run, self.experiment_id, tags=resolve_tags(tags or {}), run_name=run_name)
        except Exception as e:
            raise TrackingError(f"cannot {'resume' if run_id else 'start'} the MLflow run in {redact(self.uri)!r} "
                                f"({_first_line(e)}): fix mlflow.tracking_uri or use mlflow.enabled=false") from None
        self.run_id = run.info.run_id
        if run_id:
            # Epochs this run has logged already: a run resumed from an older checkpoint than its last
            # (the latest was cut off; caher.checkpoint falls back to the one before) redoes them, and
            # each epoch's metrics are logged once (the redone values are the same: resume is exact).
            self.logged_steps = {m.step for m in _retry(self.client.get_metric_history, self.run_id, STEP_METRIC)}
        if self.spool is not None and self.spool.pending():
            self._flush()  # what an earlier process of this run could not send
        return self.run_id

    def copy_history(self, source: str, upto: int, option: str = "extend_from") -> None:
        """Every metric of the MLflow run ``source`` (in this store) at the steps up to ``upto`` into this run,
        with their timestamps, and the tag ``caher.extends`` naming it; ``source`` itself is not changed."""
        if not self.enabled:
            return
        from mlflow.entities import Metric

        try:
            keys = list(_retry(self.client.get_run, source).data.metrics)
        except Exception as e:
            raise TrackingError(f"{option}: the MLflow run {source} that it extends is not in {redact(self.uri)!r} "
                                f"({_first_line(e)}): extend it with the store it logged to (mlflow.tracking_uri)") from None
        rows = [Metric(k, m.value, m.timestamp, m.step) for k in keys
                for m in _retry(self.client.get_metric_history, source, k) if m.step <= upto]
        for i in range(0, len(rows), 1000):  # MLflow's most metrics a batch
            _retry(self.client.log_batch, self.run_id, metrics=rows[i:i + 1000], synchronous=True)
        self.logged_steps |= {m.step for m in rows if m.key == STEP_METRIC}
        _retry(self.client.set_tag, self.run_id, "caher.extends", source)

    def log_params(self, params: dict) -> None:
        if not self.enabled:
            return
        flat = flatten(params)
        existing = _retry(self.client.get_run, self.run_id).data.params
        new = {k: v[:6000] for k, v in flat.items() if k not in existing}
        items = list(new.items())
        from mlflow.entities import Param

        for i in range(0, len(items), 90):
            _retry(self.client.log_batch, self.run_id, params=[Param(k, str(v)) for k, v in items[i:i + 90]],
                   synchronous=True)

    # -- records that may wait in the spool -----------------------------------------------------
    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        if self.enabled and int(step) in self.logged_steps:
            log.info("epoch %d is in MLflow run %s already: not logged again", step, self.run_id)
            return
        if self.enabled:
            self._deliver({"kind": "metrics", "run_id": self.run_id, "step": int(step), "ts": int(time.time() * 1000),
                           "metrics": {k: float(v) for k, v in metrics.items()}})

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        if artifact_path is not None:
            safe_artifact_path(artifact_path)
        if self.enabled:
            self._deliver({"kind": "artifact", "run_id": self.run_id, "artifact_path": artifact_path}, src=Path(path))

    def log_artifact_as(self, path: str | Path, name: str) -> None:
        """Log ``path`` under the artifact path ``name`` (its directory part and a new file name)."""
        safe_artifact_path(name)
        if not self.enabled:
            return
        import tempfile

        with tempfile.TemporaryDirectory() as d:
            dst = Path(d) / Path(name).name
            shutil.copyfile(path, dst)
            parent = str(Path(name).parent)
            self._deliver({"kind": "artifact", "run_id": self.run_id, "artifact_path": None if parent == "." else parent},
                          src=dst)

    def set_tags(self, tags: dict) -> None:
        if self.enabled:
            self._deliver({"kind": "tags", "run_id": self.run_id, "tags": {k: str(v) for k, v in tags.items()}})

    def end(self, status: str = "FINISHED") -> None:
        if not (self.enabled and self.run_id):
            return
        if self.spool is not None:
            self._flush()
        try:
            _retry(self.client.set_terminated, self.run_id, status)
        except Exception as e:
            if self.spool is None:
                raise
            log.warning("MLflow store %s did not take the end of run %s (%s): it stays RUNNING there; "
                        "caher-train resume=<run dir> sends what waits in %s and sets its status",
                        redact(self.uri), self.run_id, _first_line(e), self.spool.dir)
            # a record of its own, so that the spool shows the run unfinished in the store even when every
            # metric got there (caher-sweep resumes a finished run whose spool holds records)
            self.spool.append({"kind": "end", "run_id": self.run_id, "status": status})
            return
        left = len(self.spool.pending()) if self.spool is not None else 0
        if left:
            log.warning("%d MLflow records of run %s still wait in %s: caher-train resume=<run dir> sends them",
                        left, self.run_id, self.spool.dir)

    def _send(self, rec: dict, src: Path | None = None) -> None:
        from mlflow.entities import Metric, RunTag

        kind, run_id = rec["kind"], rec["run_id"]
        if kind == "metrics":
            self.client.log_batch(run_id, metrics=[Metric(k, v, rec["ts"], rec["step"]) for k, v in rec["metrics"].items()],
                                  synchronous=True)
        elif kind == "artifact":
            local = src if src is not None else self.spool.dir / safe_artifact_path(rec["file"])
            self.client.log_artifact(run_id, str(local), rec["artifact_path"])
        elif kind == "tags":
            self.client.log_batch(run_id, tags=[RunTag(k, v) for k, v in rec["tags"].items()], synchronous=True)
        elif kind == "end":
            pass  # nothing to send: the resumed run that flushes it ends its MLflow run itself
        else:
            raise ValueError(f"unknown spool record kind {kind!r}")

    def _deliver(self, rec: dict, src: Path | None = None) -> None:
        """Send ``rec`` now; with a spool, queue it instead when the store does not take it (or older
        records still wait: order is kept)."""
        if self.spool is None:
            _retry(self._send, rec, src)
            return
        if self._flush():
            try:
                _retry(self._send, rec, src)
                return
            except Exception as e:
                if _permanent(e):
                    raise
                self._outage(e)
        self.spool.append(rec, src)

    def _answers(self) -> bool:
        """A quick look before resending: an HTTP server must answer ``/health`` within 3 s."""
        if not _is_http(self.uri):
            return True
        import urllib.error
        import urllib.request

        try:
            with urllib.request.urlopen(self.uri.rstrip("/") + "/health", timeout=3):
                return True
        except urllib.error.HTTPError:
            return True
        except (OSError, ValueError):
            return False

    def _flush(self) -> bool:
        """Send the queued records in order; True when none is left."""
        pending = self.spool.pending()
        if not pending:
            return True
        if not self._answers():
            return False
        for rec in pending:
            try:
                self._send(rec)
            except Exception as e:
                if not _permanent(e):
                    self._outage(e)
                    return False
                log.error("MLflow store %s refused a queued %s record for good (%s): set aside in %s",
                          redact(self.uri), rec["kind"], _first_line(e), self.spool.dir / "rejected.jsonl")
                self.spool.reject(rec, e)
                continue
            self.spool.mark(rec["seq"])
        self.spool.clear()
        log.warning("MLflow store %s answers again: sent the %d queued records", redact(self.uri), len(pending))
        self._down = False
        return True

    def _outage(self, e: BaseException) -> None:
        if not self._down:
            log.warning("MLflow store %s does not take records (%s): training goes on; they wait in %s and are "
                        "sent when it answers again (or when the run is resumed)", redact(self.uri), _first_line(e), self.spool.dir)
        self._down = True
