"""caher-report on synthetic MLflow stores (reports.synthetic: hand-made runs, no training). Everything is
written under tmp_path."""

import numpy as np
import pandas as pd
import pytest

from reports import synthetic, tables
from reports.cli import main
from reports.gather import normalize
from reports.paper import FIGURES
from reports.stats import NO, UNSURE, YES, StatsConfig, curves, ema, ema_bias_corrected

CFG = StatsConfig(reps=500)
PROFILE = "synthetic"


def hand_frame(raws: dict[int, list[float]], wall_per_epoch: dict[int, float], algo="td3_caher", task="push") -> pd.DataFrame:
    """A tidy table of one Table 1 cell with the given raw success per seed."""
    rows = []
    for seed, raw in raws.items():
        for e, v in enumerate(raw, start=1):
            rows.append({"run_id": f"r{seed}", "algo": algo, "task": task, "demo_quality": "high", "demo_count": 2000,
                         "ratio": "1:1", "action_l2": "1", "experiments": "table1", "seed": seed, "cell": algo,
                         "epoch": e, "success": v, "env_steps": 5000.0 * e, "wall_time_s": wall_per_epoch[seed] * e})
    return normalize(pd.DataFrame(rows))


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    d = tmp_path_factory.mktemp("store")
    uri = f"sqlite:///{d / 'mlruns.db'}"
    n = synthetic.fill_store(uri, PROFILE, seeds=(0, 1), epochs=12, eval_episodes=20)
    return uri, n


@pytest.fixture(scope="module")
def built(store, tmp_path_factory):
    uri, _ = store
    out = tmp_path_factory.mktemp("out")
    assert main(["build", "--profile", PROFILE, "--tracking-uri", uri, "--out", str(out / "store"), "--reps", "300"]) == 0
    return out / "store"


def test_ema_is_eq20_by_hand():
    # S'_1 = S_1, S'_t = 0.9 S'_{t-1} + 0.1 S_t
    np.testing.assert_allclose(ema([0.0, 1.0, 1.0, 0.5], 0.9), [0.0, 0.1, 0.19, 0.221])
    # bias-corrected: s_t = 0.9 s_{t-1} + 0.1 x_t from s_0 = 0, divided by 1 - 0.9^t
    np.testing.assert_allclose(ema_bias_corrected([1.0, 0.0], 0.9), [1.0, 0.09 / 0.19])
    # the report's curves are smoothed by it
    c = curves(hand_frame({0: [0.0, 1.0, 1.0, 0.5]}, {0: 60.0}), CFG)
    np.testing.assert_allclose(c.smooth[0], [0.0, 0.1, 0.19, 0.221])


def test_best_performance_and_learning_time_known_curve():
    # raw success 0 then 1 for 29 epochs on both seeds: smoothed S'_t = 1 - 0.9^(t-1), best at t = 30,
    # 1 - 0.9^29 = 0.95290; within 0.01 of it first at t = 29 (0.9^28 = 0.0523 <= 0.9^29 + 0.01 < 0.9^27).
    raw = [0.0] + [1.0] * 29
    df = hand_frame({0: raw, 1: raw}, {0: 60.0, 1: 120.0})
    t, _ = tables.method_table(df, "table1", CFG)
    row = t.numbers.set_index("method").loc["td3_caher"]
    assert row["push.best_ema"] == pytest.approx(1 - 0.9 ** 29)
    assert row["push.best_raw"] == 1.0
    assert row["push.best_epoch"] == 29
    assert row["push.time_min"] == pytest.approx((29 * 60 + 29 * 120) / 2 / 60)  # 43.5 min, seed mean
    assert row["push.time_steps"] == 29 * 5000
    assert row["push.paper_best"] == 1.00 and row["push.paper_time_min"] == 241
    assert row["push.seeds"] == 2 and row["push.epochs"] == 30
    # the same seeds as one 2-seed process (caher.stacked): both log the process's clock, 120 s per epoch;
    # the learning time is its share per seed, 60 s per epoch
    stacked = hand_frame({0: raw, 1: raw}, {0: 120.0, 1: 120.0}).assign(seeds_per_process=2.0)
    t, _ = tables.method_table(stacked, "table1", CFG)
    assert t.numbers.set_index("method").loc["td3_caher", "push.time_min"] == pytest.approx(29 * 60 / 60)


def _claims(table, **kw):
    kw = {"eval_episodes": 100, **kw}  # less binomial noise than 20: the equivalence band is narrow
    df = synthetic.frame(synthetic.records(seeds=(0, 1, 2, 3, 4), epochs=15, only={"table1", "table2", "ratio"}, **kw))
    _, g1 = tables.method_table(df, "table1", CFG)
    _, g2 = tables.method_table(df, "table2", CFG)
    if table == "table1":
        claims = tables.table1_claims(g1, CFG)
    elif table == "table2":
        claims = tables.table2_claims(g1, g2, CFG)
    else:
        claims = tables.ratio_claims(tables.grid_table(df, "ratio", CFG)[1], CFG)
    return {c.text: c.answer for c in claims}


def test_claims_flip_with_the_ordering():
    gail_ddpg = "Push: GAIL > DDPG in best performance"
    ours_fd = "Pick-and-place: Ours (TD3+CAHER) ≥ DDPGfD in best performance"
    paper = _claims("table1", half={"td3_caher": 2.5})
    assert paper[gail_ddpg] == YES and paper[ours_fd] == YES
    flipped = _claims("table1", level={"gail": 0.2, "ddpg": 0.9, "td3_caher": 0.5})
    assert flipped[gail_ddpg] == NO and flipped[ours_fd] == NO

    drop = "Pick-and-place: DDPGfD's best performance drops from high- to low-quality demos"
    assert _claims("table2")[drop] == YES
    assert _claims("table2", top={"ddpgfd/pick_and_place/high/n2000/r1:1/l1": 0.5,
                                  "ddpgfd/pick_and_place/low/n2000/r1:1/l1": 1.0})[drop] == NO

    same = "Push (high): no real difference between ratios 3:1 … 1:7"
    quiet = {"half": {"td3_caher": 2.0}, "eval_episodes": 1000}
    assert _claims("ratio", **quiet)[same] == YES
    assert _claims("ratio", **quiet, top={"td3_caher/push/high/n2000/r1:7/l1": 0.3})[same] == NO


def test_one_seed_cannot_tell():
    df = synthetic.frame(synthetic.records(seeds=(0,), epochs=15, only={"table1"}))
    _, g1 = tables.method_table(df, "table1", CFG)
    assert {c.answer for c in tables.table1_claims(g1, CFG)} == {UNSURE}


def test_every_figure_and_table_is_written(built, store):
    for fig in FIGURES:
        names = [fig.name] + ([f"{fig.name}_steps"] if fig.kind in ("methods", "count", "ratio") else [])
        for name in names:
            for ext in ("png", "pdf"):
                p = built / f"{name}.{ext}"
                assert p.exists() and p.stat().st_size > 1000, p
    for t in ("table1", "table2", "demos", "ratio", "jitter"):
        assert (built / f"{t}.md").read_text().count("\n|") >= 3
        assert len(pd.read_csv(built / f"{t}.csv")) >= 4
    index = (built / "index.html").read_text()
    assert all(f"{f.name}.png" in index for f in FIGURES) and "table1.csv" in index
    md = (built / "index.md").read_text()
    assert "1 FAILED, 1 RUNNING" in md and f"finished runs: {store[1]}" in md
    t1 = pd.read_csv(built / "table1.csv").set_index("method")
    assert list(t1.index) == ["gail", "ddpg", "ddpg_her", "ddpgfd", "td3_caher"]
    assert (t1["push.seeds"] == 2).all()


def test_report_run_is_logged_and_left_out(built, store, tmp_path):
    from mlflow.tracking import MlflowClient

    uri, n = store
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(f"caher-{PROFILE}")
    reports = client.search_runs([exp.experiment_id], "tags.`caher.report` = 'true'")
    assert len(reports) >= 1 and reports[0].info.run_name == "report"
    assert "table1.md" in [a.path for a in client.list_artifacts(reports[0].info.run_id)]
    csv = tmp_path / "runs.csv"
    assert main(["export", "--profile", PROFILE, "--tracking-uri", uri, "-o", str(csv)]) == 0
    assert pd.read_csv(csv)["run_id"].nunique() == n  # the report run is not read back as a run


def test_from_csv_gives_the_same_tables(built, store, tmp_path, capsys):
    uri, _ = store
    csv = tmp_path / "runs.csv"
    assert main(["export", "--profile", PROFILE, "--tracking-uri", uri, "-o", str(csv)]) == 0
    out = tmp_path / "csv"
    assert main(["build", "--from", str(csv), "--out", str(out), "--reps", "300"]) == 0
    for t in ("table1", "table2", "demos", "ratio", "jitter"):
        assert (out / f"{t}.csv").read_text() == (built / f"{t}.csv").read_text(), t
        assert (out / f"{t}.md").read_text() == (built / f"{t}.md").read_text(), t
    assert (out / "fig02_push_high.png").exists() and (out / "fig13_pick_and_place_low_ratio.pdf").exists()
    assert not (out / "fig14_pick_and_place_trajectory.png").exists()
    assert "skipped when building from a CSV" in (out / "index.md").read_text()


def _one_line_error(capsys, argv):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


def test_empty_store_or_profile_is_one_line_error(tmp_path, capsys, store):
    uri = f"sqlite:///{tmp_path / 'nothing.db'}"
    err = _one_line_error(capsys, ["build", "--profile", "quick", "--tracking-uri", uri, "--no-log"])
    assert "caher-quick" in err and "make reproduce-table1 PROFILE=quick" in err
    assert not (tmp_path / "nothing.db").exists()  # reading does not create a store
    err = _one_line_error(capsys, ["export", "--profile", "paper", "--tracking-uri", store[0], "-o", str(tmp_path / "x.csv")])
    assert "caher-paper" in err and "make reproduce-table1 PROFILE=paper" in err

    # a profile whose only run is still running
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{tmp_path / 'running.db'}"
    client = MlflowClient(tracking_uri=uri)
    run = client.create_run(client.create_experiment("caher-smoke"), tags=synthetic.records(seeds=(0,), epochs=1)[0]["tags"])
    assert run.info.status == "RUNNING"
    err = _one_line_error(capsys, ["build", "--profile", "smoke", "--tracking-uri", uri])
    assert err.startswith("caher-report: error: no finished runs in experiment caher-smoke") and "1 RUNNING skipped" in err
    assert "make reproduce-table1 PROFILE=smoke" in err


def test_smoke_sized_store_builds(tmp_path):
    # the smoke profile: one seed, one epoch; no bands, no intervals, and still every figure of its grids
    uri = f"sqlite:///{tmp_path / 'mlruns.db'}"
    synthetic.fill_store(uri, "smoke", seeds=(0,), epochs=1, eval_episodes=2, only={"table1", "lambda"}, extra_statuses=())
    out = tmp_path / "out"
    assert main(["build", "--profile", "smoke", "--tracking-uri", uri, "--out", str(out), "--no-log"]) == 0
    for name in ("fig02_push_high", "fig03_pick_and_place_high", "fig14_pick_and_place_trajectory",
                 "fig15_pick_and_place_speed", "table1", "jitter"):
        assert any(out.glob(f"{name}.*")), name
    assert "not enough seeds to tell" in (out / "table1.md").read_text()
    md = (out / "index.md").read_text()
    assert "make reproduce-table2 PROFILE=smoke" in md and "make sweep-ratio PROFILE=smoke" in md  # what is missing


def test_readme_section_is_the_reports_table_between_its_markers(built, tmp_path):
    import shutil

    results = tmp_path / PROFILE
    shutil.copytree(built, results)
    readme = tmp_path / "README.md"
    readme.write_text(f"# t\nbefore\n<!-- results:{PROFILE}:start -->\nstale\n<!-- results:{PROFILE}:end -->\nafter\n")
    assert main(["readme", "--results", str(results), "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert "stale" not in text and text.startswith("# t\nbefore\n") and text.endswith("after\n")
    t1 = pd.read_csv(results / "table1.csv").set_index("method")
    ours = t1.loc["td3_caher"]
    row = next(line for line in text.splitlines() if line.startswith("| Ours"))
    assert f"{ours['push.best_ema']:.2f} / {ours['push.best_raw']:.2f} ({ours['push.paper_best']:.2f})" in row
    assert "Do the paper's claims hold" in text and "fig02_" in text


def test_readme_without_markers_is_one_line_error(built, tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text("# no markers\n")
    assert main(["readme", "--results", str(built), "--readme", str(readme)]) == 2
    assert "markers" in capsys.readouterr().err and readme.read_text() == "# no markers\n"


def test_seed_curves_table_lists_each_seed_its_mean_sd_and_first_epoch_over_the_threshold():
    import pandas as pd

    from reports.tables import seed_curves_md

    rows = [{"cell": "td3_caher/push/high/n2000/r1:1/l1", "seed": s, "epoch": e, "success": v}
            for s, curve in ((0, (0.2, 0.9, 1.0)), (1, (0.4, 0.5, 0.6))) for e, v in enumerate(curve, 1)]
    md = seed_curves_md(pd.DataFrame(rows), threshold=0.9).splitlines()
    assert "| 0 | 0.20 0.90 1.00 | epoch 2 |" in md
    assert "| 1 | 0.40 0.50 0.60 | not reached |" in md
    assert "| mean | 0.30 0.70 0.80 | |" in md
    assert "| sd | 0.14 0.28 0.28 | |" in md  # sample sd of (0.2, 0.4), (0.9, 0.5), (1.0, 0.6)
