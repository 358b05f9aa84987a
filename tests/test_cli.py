"""What a user meets first: caher-sweep --help, make help, the plan's wording, run names and tags in MLflow,
the runs view, and a sweep started from a folder outside the checkout with relative paths."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import mlflow
import pytest

from caher import tracking
from experiments import estimate, launch, plan, sweep

ROOT = Path(__file__).parents[1]
SWEEP = Path(sys.executable).parent / "caher-sweep"  # the console script a user runs


def caher_sweep(*args: str, cwd: Path = ROOT, timeout: int = 120) -> subprocess.CompletedProcess:
    cmd = [str(SWEEP)] if SWEEP.is_file() else [sys.executable, "-m", "experiments.sweep"]
    return subprocess.run([*cmd, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout)


# -- caher-sweep --help, make help ---------------------------------------------------------------
@pytest.mark.fast
def test_help_describes_every_option_and_lists_the_experiments_and_profiles():
    p = caher_sweep("--help")
    assert p.returncode == 0 and p.stderr == "", p.stderr
    text = p.stdout
    assert text.startswith("usage: caher-sweep EXPERIMENT")
    for key in sweep.OPTIONS:  # each option at the start of a line, with its text
        assert re.search(rf"^  {key}=\S+ +\S|^  {key}=\S+\n {{20,}}\S", text, re.M), key
    for name in plan.names("experiment") + ["all"]:
        assert re.search(rf"^  {name} +\S", text, re.M), name
    assert "Table 2 and Figures 4-5: the same with low-quality demos." in text
    for name in plan.names("profile"):
        desc = plan.load_yaml("profile", name)["description"]
        assert re.search(rf"^  {name} +{re.escape(desc[:30])}", text, re.M), name
    assert "reports/out/PROFILE/index.html" in text
    assert caher_sweep("-h").stdout == text and caher_sweep("table1", "--help").stdout == text
    bare = caher_sweep()  # nothing asked for: the same text, as an error
    assert bare.returncode == 2 and bare.stdout == "" and bare.stderr.strip() == text.strip()


@pytest.mark.fast
def test_every_option_has_a_help_line():
    assert set(sweep.HELP) == set(sweep.OPTIONS)
    assert all(shown and len(text) > 10 for shown, text in sweep.HELP.values())


@pytest.mark.fast
def test_make_help_lists_every_target():
    text = (ROOT / "Makefile").read_text().replace("\\\n", " ")
    targets = {t for line in text.splitlines() if line.startswith(".PHONY:") for t in line.split(":", 1)[1].split()}
    assert {"help", "test", "setup", "reproduce-table1", "report", "mlflow-ui"} <= targets
    p = subprocess.run(["make", "-s", "--no-print-directory", "help"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    listed = {m.group(1) for m in re.finditer(r"^  ([a-z0-9-]+) {2,}\S", p.stdout, re.M)}
    assert targets - {"help"} <= listed, sorted(targets - {"help"} - listed)
    assert listed <= targets, sorted(listed - targets)  # nothing listed that make does not know


# -- the plan ------------------------------------------------------------------------------------
@pytest.mark.parametrize("seconds, text", [(40, "about 40 s"), (90, "about 1.5 min"), (40 * 60, "about 40 min"),
                                           (7.8 * 3600, "about 7.8 h"), (11207 * 60, "about 7.8 days")])
@pytest.mark.fast
def test_durations_read_as_people_say_them(seconds, text):
    assert estimate.duration(seconds) == text
    assert estimate.duration(seconds, about=False) == text.removeprefix("about ")


def test_the_plan_says_seeds_in_words_the_demo_sets_it_builds_first_and_where_the_report_goes(tmp_path, capsys):
    data = tmp_path / "data"
    sweep.run_sweep(["table1", "profile=smoke", f"runs_dir={tmp_path}/runs", f"data_dir={data}", "dry_run=true"])
    out = capsys.readouterr().out
    assert "10 runs = 10 cells x 1 seed;" in out and "10 runs to train in 10 processes: one run each" in out
    assert re.search(r"\d+ at a time, launcher local: about [\d.]+ (s|min|h|days) for 10 runs", out), out
    flat = " ".join(out.split())  # the plan wraps a line that holds a long path
    built = re.search(r"first builds 2 demo sets in (\S+): (.*?) run dirs", flat)
    assert built and built.group(1) == str(data), out
    assert set(built.group(2).replace(",", " ").split()) == {
        "demos/smoke/push-high-20.npz", "demos/smoke/pick_and_place-high-20.npz"}
    assert "report: " in out and "reports/out/smoke/index.html" in out
    assert f"MLflow: experiment caher-smoke in sqlite:///{Path.cwd() / 'mlruns.db'}" in out
    # sets already there are not built again, and the plan says so
    for name in ("push-high-20.npz", "pick_and_place-high-20.npz"):
        (data / "demos" / "smoke").mkdir(parents=True, exist_ok=True)
        (data / "demos" / "smoke" / name).write_bytes(b"x")
    sweep.run_sweep(["table1", "profile=smoke", f"runs_dir={tmp_path}/runs", f"data_dir={data}", "dry_run=true"])
    out = capsys.readouterr().out
    assert "first builds" not in out and f"demo sets: the 2 it needs are in {data}" in out


@pytest.mark.fast
def test_a_missing_small_standard_set_names_the_2000_set_it_is_cut_from(tmp_path):
    ds = launch.DemoSet("push", "low", 200, tmp_path / "demos" / "push-low-200-seed0.npz")
    names = [p.name for p in ds.files_to_build()]
    assert names == ["push-low-2000-seed0.npz", "push-low-200-seed0.npz"]
    ds.path.parent.mkdir(parents=True)
    Path(ds.path.parent / names[0]).write_bytes(b"x")
    assert ds.files_to_build() == [ds.path]


@pytest.mark.fast
def test_relative_paths_are_made_absolute_against_the_folder_caher_sweep_runs_in(tmp_path, monkeypatch):
    monkeypatch.delenv("CAHER_DATA", raising=False)
    o = {"data_dir": None, "runs_dir": "r/../runs", "tracking_uri": "sqlite:///db/m.db"}
    sweep.absolute_paths(o, cwd=tmp_path)
    assert o == {"data_dir": str(tmp_path / "data"), "runs_dir": str(tmp_path / "runs"),
                 "tracking_uri": f"sqlite:///{tmp_path}/db/m.db"}
    monkeypatch.setenv("CAHER_DATA", "shared/demos")
    o = {"data_dir": None, "runs_dir": "/abs/runs", "tracking_uri": "http://127.0.0.1:5050"}
    sweep.absolute_paths(o, cwd=tmp_path)
    assert o == {"data_dir": str(tmp_path / "shared/demos"), "runs_dir": "/abs/runs", "tracking_uri": "http://127.0.0.1:5050"}


@pytest.mark.parametrize("uri, want", [
    ("sqlite:///mlruns.db", "sqlite:///{cwd}/mlruns.db"),
    ("sqlite:////abs/m.db", "sqlite:////abs/m.db"),
    ("sqlite:///:memory:", "sqlite:///:memory:"),
    ("file:./mlruns", "file://{cwd}/mlruns"),
    ("./mlruns", "{cwd}/mlruns"),
    ("http://host:5050", "http://host:5050"),
    ("postgresql://u:p@h:5433/db", "postgresql://u:p@h:5433/db"),
    ("databricks", "databricks"),
])
@pytest.mark.fast
def test_absolute_uri_changes_only_relative_file_stores(tmp_path, uri, want):
    assert tracking.absolute_uri(uri, tmp_path) == want.format(cwd=tmp_path)


# -- names, tags and the runs view in MLflow -----------------------------------------------------
def test_every_run_of_the_paper_plan_has_its_own_name(tmp_path):
    """235 runs (every experiment, 5 seeds): 235 names, each its cell and seed."""
    from experiments.train import compose

    runs = plan.plan_runs(plan.names("experiment"), "paper", tmp_path / "runs")
    cfgs = {}
    names = []
    for r in runs:
        if r.cell not in cfgs:
            cfgs[r.cell] = compose(r.overrides)
        cfg = cfgs[r.cell]
        cfg.seed = r.seed
        names.append(tracking.run_name(cfg))
        assert names[-1] == f"{r.cell}/s{r.seed}"
    assert len(runs) == 235 and len(set(names)) == 235


@pytest.mark.fast
def test_one_set_of_tags_all_caher(tmp_path):
    from experiments.train import compose

    cfg = compose(["algo=td3_caher", "task=push"])
    tags = tracking.run_tags(cfg, env_id="FetchPush-v4", run_dir=tmp_path)
    assert all(k.startswith("caher.") for k in tags)
    assert tags["caher.env_id"] == "FetchPush-v4" and tags["caher.run_dir"] == str(tmp_path)
    assert tags["caher.cell"] == "td3_caher/push/high/n2000/r1:1/l1" and tags["caher.algo"] == "td3_caher"
    assert "caher.env_id" not in tracking.run_tags(cfg)


@pytest.mark.fast
def test_a_new_experiment_gets_the_runs_view_and_a_view_saved_over_it_is_kept(tmp_path):
    uri = f"sqlite:///{tmp_path}/m.db"
    client = mlflow.tracking.MlflowClient(uri)
    exp = tracking.open_experiment(client, "caher-x", uri)
    exp = client.get_experiment(exp.experiment_id)
    view = json.loads(exp.tags[tracking.VIEW_TAG])
    state = json.loads(view["state"])
    assert view["name"] == "caher" and isinstance(view["createdAt"], int)
    assert "metrics.`eval/success_rate`" in state["selectedColumns"] and "tags.`caher.seed`" in state["selectedColumns"]
    assert state["columnOrder"][0] == "attributes.`Run Name`" and state["columnWidths"]["attributes.`Run Name`"] >= 300
    client.set_experiment_tag(exp.experiment_id, tracking.VIEW_TAG, "mine")
    tracking.open_experiment(client, "caher-x", uri)
    assert client.get_experiment(exp.experiment_id).tags[tracking.VIEW_TAG] == "mine"
    plain = tracking.open_experiment(client, "caher-x-reports", uri, view=False)
    assert tracking.VIEW_TAG not in client.get_experiment(plain.experiment_id).tags


# -- a sweep from another folder -----------------------------------------------------------------
def test_a_smoke_sweep_from_a_folder_outside_the_checkout_with_relative_paths(tmp_path, monkeypatch):
    """The runs train with the checkout as their working directory; every relative path (demo sets, run dirs,
    the store) is the user's folder's, and nothing is written in the checkout."""
    monkeypatch.delenv("CAHER_DATA", raising=False)
    work = tmp_path / "work"
    work.mkdir()
    p = caher_sweep("table1", "profile=smoke", "only=td3_caher", "jobs=2", "data_dir=mydata", "runs_dir=myruns",
                    "tracking_uri=sqlite:///store.db", cwd=work, timeout=600)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert "2 of 2 runs ended well" in p.stdout, p.stdout[-2000:]
    assert f"first builds 2 demo sets in {work / 'mydata'}" in " ".join(p.stdout.split())  # joined: the plan wraps
    assert sorted(f.name for f in (work / "mydata/demos/smoke").iterdir()) == ["pick_and_place-high-20.npz", "push-high-20.npz"]
    assert not [n for n in ("mydata", "myruns", "store.db") if (ROOT / n).exists()]  # nothing in the checkout
    cells = ["td3_caher/push/high/n2000/r1:1/l1", "td3_caher/pick_and_place/high/n2000/r1:1/l1"]
    for cell in cells:
        assert json.loads((work / "myruns/smoke" / cell.replace(":", "-") / "s0/status.json").read_text())["status"] == "FINISHED"
    mlflow.set_tracking_uri(f"sqlite:///{work}/store.db")
    df = mlflow.search_runs(experiment_names=["caher-smoke"])
    assert sorted(df["tags.mlflow.runName"]) == sorted(f"{c}/s0" for c in cells)
    assert set(df["status"]) == {"FINISHED"}
    assert set(df["params.demos.path"]) == {str(work / "mydata/demos/smoke" / f) for f in
                                             ("push-high-20.npz", "pick_and_place-high-20.npz")}
    assert not [c for c in df.columns if c.startswith("tags.") and c.split(".", 1)[1] in ("algo", "task", "run_dir", "env_id")]
    exp = mlflow.tracking.MlflowClient().get_experiment_by_name("caher-smoke")
    assert tracking.VIEW_TAG in exp.tags
