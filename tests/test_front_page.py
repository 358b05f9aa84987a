"""The front page matches the code: the README's profile table and make help list every profile folder's
profiles with a time on 2 cores (measured or the plan's estimate, labelled), every profile the README and the
docs name is in the table, the table's epochs are the profiles'; and make refuses a variable no target knows."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = (ROOT / "experiments/sweeps/profiles", ROOT / "experiments/presets_screen/profiles")
HAS_MAKE = subprocess.run(["which", "make"], capture_output=True).returncode == 0


def profiles() -> dict[str, dict]:
    return {f.stem: yaml.safe_load(f.read_text()) for d in FOLDERS for f in sorted(d.glob("*.yaml"))}


def table_rows() -> dict[str, list[str]]:
    """The README's profile table: name -> its cells."""
    text = (ROOT / "README.md").read_text()
    head = text.index("| profile | seeds | epochs |")
    rows = {}
    for line in text[head:].splitlines()[2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0].strip("`")] = cells
    return rows


@pytest.mark.fast
def test_the_readme_table_lists_every_profile_with_a_labelled_time_on_2_cores():
    rows = table_rows()
    assert set(profiles()) <= set(rows), sorted(set(profiles()) - set(rows))
    assert set(rows) <= set(profiles()), sorted(set(rows) - set(profiles()))  # no row for a profile that is gone
    for name, cells in rows.items():
        assert re.search(r"\b(measured|estimate)\b", cells[-1]), (name, cells[-1])


@pytest.mark.fast
def test_every_profile_the_readme_and_the_docs_name_is_in_the_table():
    named = set()
    for f in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        named |= set(re.findall(r"\b(?:profile|PROFILE)=([a-z][a-z0-9_]*)", f.read_text()))
        named |= set(re.findall(r"`([a-z][a-z0-9_]*)` profile\b", f.read_text()))
    assert named - {"quik", "fast"} <= set(table_rows()), sorted(named - set(table_rows()))


@pytest.mark.fast
def test_the_tables_seeds_and_epochs_are_the_profiles():
    rows = table_rows()
    for name, p in profiles().items():
        seeds, epochs = rows[name][1], rows[name][2]
        assert seeds == str(len(p["seeds"])), (name, seeds)
        tasks = p.get("tasks") or list(p["epochs"])
        want = {str(p["epochs"][t]) for t in tasks}
        assert want <= set(re.findall(r"\d+", epochs.split("(")[0])), (name, epochs, want)


@pytest.mark.fast
@pytest.mark.skipif(not HAS_MAKE, reason="no make")
def test_make_help_lists_every_profile_with_its_time():
    p = subprocess.run(["make", "-s", "--no-print-directory", "help"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    for name in profiles():
        line = re.search(rf"^ +{name} +\S.*$", p.stdout, re.M)
        assert line and re.search(r"\b(measured|estimate)\b", line.group(0)), name
    assert re.search(r"PG=(system\|wheel|wheel\|system)", p.stdout)


def make_n(*args) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKEOVERRIDES", "MAKELEVEL")}
    # --no-print-directory: under a make of its own (make test) a sub-make prints the folder it enters
    return subprocess.run(["make", "--no-print-directory", "-n", "-W", ".venv/.setup-stamp", *args], cwd=ROOT,
                          capture_output=True, text=True, env=env, timeout=60)


@pytest.mark.fast
@pytest.mark.skipif(not HAS_MAKE, reason="no make")
@pytest.mark.parametrize("args, closest", [(["reproduce-table1", "PROFIL=smoke"], "PROFILE"),
                                           (["mlflow-server", "PGDIR=/tmp/x"], "PG_DIR"),
                                           (["train", "arg=algo=ddpg"], None)])
def test_make_refuses_a_variable_no_target_knows_naming_the_known_ones(args, closest):
    p = make_n(*args)
    assert p.returncode != 0 and p.stdout == "", p.stdout  # nothing run, not even printed
    err = p.stderr.strip()
    bad = args[1].split("=")[0]
    assert f"unknown variable {bad}" in err and "PROFILE" in err and "JOBS" in err, err
    if closest:
        assert f"did you mean {closest}?" in err, err


@pytest.mark.fast
@pytest.mark.skipif(not HAS_MAKE, reason="no make")
def test_make_takes_every_variable_the_makefile_reads_and_the_docs_use():
    text = (ROOT / "Makefile").read_text()
    known = set(re.search(r"^KNOWN_VARS := (.*?)(?<!\\)$", text, re.M | re.S).group(1).replace("\\\n", " ").split())
    assert set(re.findall(r"^([A-Z_]+) \?=", text, re.M)) <= known
    used = set()
    for f in [ROOT / "README.md", ROOT / ".ci/run", *sorted((ROOT / "docs").glob("*.md"))]:
        if f.is_file():
            for cmd in re.findall(r"\bmake [a-z][a-z0-9-]*((?: [A-Z_]+=\S+)+)", f.read_text()):
                used |= set(re.findall(r" ([A-Z_]+)=", cmd))
    assert used <= known, sorted(used - known)
    for args in (["reproduce-table1", "PROFILE=smoke", "JOBS=2", "LAUNCHER=local", "SEEDS_PER_JOB=1", "DEVICE=cpu",
                  "TRACKING_URI=sqlite:////tmp/x.db", "ARGS=only=ddpg"],
                 ["mlflow-server", "PG=wheel", "PG_DIR=/tmp/pg", "PG_PORT=5999", "MLFLOW_SERVER_PORT=5998", "HOST=127.0.0.1"],
                 ["tune", "TRIALS=2", "STORAGE=sqlite:////tmp/o.db"], ["mlflow-ui", "MLFLOW_PORT=5997"]):
        p = make_n(*args)
        assert p.returncode == 0, (args, p.stderr)
    assert "--pg wheel" in make_n("mlflow-server", "PG=wheel").stdout
