"""A test run stopped by SIGTERM still runs its fixtures' teardowns (tests/conftest.py), so the servers that tests
start in sessions of their own (MLflow, PostgreSQL, the SLURM daemons) stop with it."""

import signal
import subprocess
import time

import pytest

INNER = '''
import os, pathlib, time
import pytest

@pytest.fixture
def server():
    yield
    pathlib.Path(os.environ["STOPPED"]).write_text("torn down")

def test_runs_until_stopped(server):
    pathlib.Path(os.environ["READY"]).write_text("ready")
    time.sleep(120)
'''


@pytest.mark.fast
def test_sigterm_runs_the_fixtures_teardowns(tmp_path, run_python):
    (tmp_path / "test_inner.py").write_text(INNER)
    ready, stopped = tmp_path / "ready", tmp_path / "stopped"
    proc = run_python("-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "tests.conftest", "test_inner.py",
                      cwd=tmp_path, env={"READY": str(ready), "STOPPED": str(stopped)},
                      popen={"stdout": subprocess.PIPE, "stderr": subprocess.STDOUT, "text": True})
    try:
        deadline = time.monotonic() + 300
        while not ready.exists():
            assert proc.poll() is None and time.monotonic() < deadline, proc.stdout.read() if proc.poll() else "no start"
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert stopped.read_text() == "torn down", out
    assert proc.returncode not in (0, -signal.SIGTERM), out
