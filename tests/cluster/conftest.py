"""A real one-node SLURM cluster (tests/cluster/slurm-up) and the project-local PostgreSQL-backed MLflow tracking
server (experiments/server.py), each started once per test session and stopped after it by pid.

Tests marked ``slurm`` use the cluster. Where its programs (Debian's slurmctld, slurmd, slurm-client, slurmdbd,
munge, mariadb-server) are missing, or this is not root, they are skipped with the reason; in CI (``CI=true``)
that is a failure instead, since .ci/run installs them. Tests marked ``load`` run only when asked for
(``pytest -m load``)."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
PROGRAMS = ("munged", "mungekey", "slurmctld", "slurmd", "slurmdbd", "sbatch", "squeue", "scontrol", "scancel", "sacct",
            "sacctmgr", "mariadbd", "mariadb-install-db", "mariadb")
PACKAGES = "slurmctld slurmd slurm-client slurmdbd munge mariadb-server"


def pytest_collection_modifyitems(config, items):
    """``load`` tests only when the -m expression names them (pytest -m load): minutes of 32 runs at once."""
    if "load" in (config.option.markexpr or ""):
        return
    skip = pytest.mark.skip(reason="load test: run it by hand with pytest -m load (docs/robustness.md)")
    for item in items:
        if "load" in item.keywords:
            item.add_marker(skip)


def missing_programs() -> list[str]:
    return [p for p in PROGRAMS if not shutil.which(p) and not os.access(f"/usr/sbin/{p}", os.X_OK)]


def skip_or_fail(reason: str):
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"{reason} (CI=true: .ci/run installs them)", pytrace=False)
    pytest.skip(reason)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    """The cluster slurm-up started in ``dir``; its commands run with its ``SLURM_CONF``."""

    def __init__(self, d: Path, up_s: float):
        self.dir, self.up_s = d, up_s
        self.conf = d / "etc" / "slurm.conf"
        self.name = next(line.split("=", 1)[1] for line in self.conf.read_text().splitlines()
                         if line.startswith("ClusterName="))
        self.env = {**os.environ, "SLURM_CONF": str(self.conf), "PATH": f"{os.environ['PATH']}:/usr/sbin"}

    def cmd(self, *args, check=True, timeout=60) -> str:
        p = subprocess.run(list(map(str, args)), env=self.env, capture_output=True, text=True, timeout=timeout)
        if check and p.returncode != 0:
            raise AssertionError(f"{' '.join(map(str, args))} exited {p.returncode}: {p.stderr.strip()}")
        return p.stdout

    def queue(self) -> list[dict]:
        """The jobs slurmctld holds: id (array tasks as 12_3), state, reason, elapsed seconds, name."""
        out = self.cmd("squeue", "-h", "-r", "-o", "%i|%T|%r|%M|%j")
        jobs = []
        for line in out.splitlines():
            i, state, reason, elapsed, name = line.split("|")
            jobs.append({"id": i, "state": state, "reason": reason, "elapsed_s": _seconds(elapsed), "name": name})
        return jobs

    def releaser(self, time_limit: int | None = None) -> "Releaser":
        """A context manager that starts this cluster's requeued jobs again at once (:class:`Releaser`)."""
        return Releaser(self, time_limit)

    def accounting(self) -> list[dict]:
        """sacct's job records (one line a job or array task; steps left out)."""
        out = self.cmd("sacct", "-n", "-X", "-P", "-a", "-o", "JobID,State,ExitCode,Elapsed", "-S", "now-1days")
        return [dict(zip(("id", "state", "exit", "elapsed"), line.split("|"))) for line in out.splitlines() if line]


def _seconds(t: str) -> int:
    """squeue's %M: [days-][hours:]minutes:seconds."""
    days, _, rest = t.rpartition("-")
    parts = [int(x) for x in rest.split(":")]
    while len(parts) < 3:
        parts.insert(0, 0)
    return int(days or 0) * 86400 + parts[0] * 3600 + parts[1] * 60 + parts[2]


class Releaser:
    """Starts requeued jobs again at once. SLURM holds a requeued job for 120 s before it may start
    (Reason=BeginTime: Slurm's requeue hold); ``scontrol update jobid=N StartTime=now`` lifts it, about 2 s
    after the requeue (done in the same second, it killed the job: "Job credential revoked"). ``time_limit``:
    also sets the job's TimeLimit (minutes), for a job whose limit a test lowered."""

    def __init__(self, cluster: Cluster, time_limit: int | None = None, after_s: float = 2.0):
        self.cluster, self.time_limit, self.after_s = cluster, time_limit, after_s
        self.released: list[str] = []
        self._seen: dict[str, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=30)

    def _run(self):
        while not self._stop.wait(0.5):
            try:
                held = {j["id"] for j in self.cluster.queue() if j["state"] == "PENDING" and j["reason"] == "BeginTime"}
            except (AssertionError, subprocess.SubprocessError, ValueError):
                continue
            now = time.monotonic()
            for i in held:
                first = self._seen.setdefault(i, now)
                if now - first >= self.after_s:
                    extra = [f"TimeLimit={self.time_limit}"] if self.time_limit else []
                    self.cluster.cmd("scontrol", "update", f"jobid={i}", "StartTime=now", *extra, check=False)
                    self.released.append(i)
                    del self._seen[i]
            for i in set(self._seen) - held:
                del self._seen[i]


@pytest.fixture(scope="session")
def slurm_cluster():
    """The cluster, up once per session (about 10 s), stopped by slurm-down (by pid) after the last test."""
    missing = missing_programs()
    if missing:
        skip_or_fail(f"no SLURM here ({', '.join(missing)} missing): apt-get install --no-install-recommends {PACKAGES}")
    if os.geteuid() != 0:
        skip_or_fail("the test cluster runs its daemons as root (SlurmUser=root): run as root")
    d = Path(tempfile.mkdtemp(prefix="slurm-test-", dir="/tmp"))
    t0 = time.monotonic()
    up = subprocess.run([str(HERE / "slurm-up"), str(d)], capture_output=True, text=True, timeout=600)
    try:
        if up.returncode != 0:
            pytest.fail(f"slurm-up exited {up.returncode}:\n{up.stdout}\n{up.stderr}", pytrace=False)
        yield Cluster(d, time.monotonic() - t0)
    finally:
        down = subprocess.run([str(HERE / "slurm-down"), str(d), "--rm"], capture_output=True, text=True, timeout=300)
        assert down.returncode == 0, down.stdout + down.stderr


# -- the PostgreSQL-backed tracking server ------------------------------------------------------------------------
def _child_env() -> dict:
    return {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)}


class TrackingServer:
    """``make mlflow-server``'s server (experiments/server.py) in a state folder of its own, on free ports."""

    def __init__(self, state: Path):
        self.state, self.port, self.pg_port = state, free_port(), free_port()
        self.uri = f"http://127.0.0.1:{self.port}"

    def cli(self, *args, timeout=1200) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "experiments.server", *map(str, args)], capture_output=True,
                              text=True, cwd=ROOT, env=_child_env(), timeout=timeout)

    def start(self) -> float:
        """Start what is not running (all of it, or the MLflow server after stop_mlflow); seconds taken."""
        t0 = time.monotonic()
        # the MLflow server's first answer can take minutes on a machine busy with other work
        p = self.cli("start", "--dir", self.state, "--port", self.port, "--pg-port", self.pg_port, "--wait", 900)
        assert p.returncode == 0, p.stdout + p.stderr
        return time.monotonic() - t0

    def stop_mlflow(self) -> None:
        """The MLflow server alone (PostgreSQL stays): what runs see as the store gone."""
        p = self.cli("stop", "--dir", self.state, "--mlflow-only", timeout=120)
        assert p.returncode == 0, p.stdout + p.stderr

    def stop(self) -> None:
        p = self.cli("stop", "--dir", self.state, timeout=120)
        assert p.returncode == 0, p.stdout + p.stderr
        st = json.loads(self.cli("status", "--dir", self.state, timeout=60).stdout)
        assert not st["mlflow_running"] and not st["postgres_running"], st


@pytest.fixture(scope="session")
def tracking_server(tmp_path_factory):
    srv = TrackingServer(tmp_path_factory.mktemp("tracking") / "state")
    try:
        srv.started_s = srv.start()
        yield srv
    finally:
        srv.stop()
