"""caher-report on hand-made tables and synthetic MLflow stores (reports.synthetic: hand-made runs, no training).
Everything is written under tmp_path."""

import gzip
import re

import numpy as np
import pandas as pd
import pytest

from reports import claims, synthetic, tables, trajectories
from reports.cli import main
from reports.gather import normalize
from reports.paper import FIGURES
from reports.stats import NO, UNSURE, YES, Answer, StatsConfig, curves, ema_bias_corrected

CFG = StatsConfig()
PROFILE = "synthetic"


def hand_frame(raws: dict[int, list[float]], wall_per_epoch: float = 60.0, algo="td3_caher", task="push",
               per_process: float = 1.0, quality="high") -> pd.DataFrame:
    """A tidy table of one Table 1 cell with the given raw success per seed, 20 eval episodes per epoch."""
    rows = []
    for seed, raw in raws.items():
        for e, v in enumerate(raw, start=1):
            rows.append({"run_id": f"{algo}-{task}-{seed}", "algo": algo, "task": task,
                         "demo_quality": "none" if algo in ("ddpg", "ddpg_her") else quality, "demo_count": 2000,
                         "ratio": "1:1", "action_l2": "1", "experiments": "table1", "seed": seed, "cell": f"{algo}/{task}",
                         "epoch": e, "success": v, "env_steps": 5000.0 * e, "wall_time_s": wall_per_epoch * e,
                         "eval_episodes": 20.0, "seeds_per_process": per_process})
    return normalize(pd.DataFrame(rows))


def floor_table(rate: float = 0.1, seeds=range(5), epochs=range(1, 7), tasks=("push", "pick_and_place")) -> pd.DataFrame:
    """A chance-floor table: ``rate`` of 20 eval episodes solved in every (seed, epoch)."""
    return pd.DataFrame([(t, 20, s, e, 20, round(20 * rate)) for t in tasks for s in seeds for e in epochs],
                        columns=["task", "eval_episodes", "seed", "epoch", "episodes", "solved"])


def ctx(floor=None, profile="quick") -> tables.Context:
    return tables.Context(CFG, profile, floor_table() if floor is None else floor)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    d = tmp_path_factory.mktemp("store")
    uri = f"sqlite:///{d / 'mlruns.db'}"
    n = synthetic.fill_store(uri, PROFILE, seeds=(0, 1), epochs=12, eval_episodes=20)
    floor = d / "floor.csv"
    synthetic.floor_frame(synthetic.records(seeds=(0, 1), epochs=12, eval_episodes=20), 0.1).to_csv(floor, index=False)
    return uri, n, floor


@pytest.fixture(scope="module")
def built(store, tmp_path_factory):
    uri, _, floor = store
    out = tmp_path_factory.mktemp("out")
    assert main(["build", "--profile", PROFILE, "--tracking-uri", uri, "--out", str(out / "store"), "--floor", str(floor)]) == 0
    return out / "store"


# ---- numbers of known curves ---------------------------------------------------------------------------------

@pytest.mark.fast
def test_tables_aggregate_per_seed_quantities_of_known_curves():
    # seeds 0 and 2 reach 0.5 at epoch 2, seed 1 at epoch 4; finals over the last 3 epochs 0.9, 0.6, 0.8
    raws = {0: [0.0, 0.6, 0.9, 0.9, 0.9], 1: [0.1, 0.2, 0.4, 0.6, 0.8], 2: [0.0, 0.5, 0.7, 0.8, 0.9]}
    t, groups = tables.method_table(hand_frame(raws), "table1", ctx())
    row = t.numbers.set_index("method").loc["td3_caher"]
    assert row["push.best_raw"] == pytest.approx(0.9 * 2 / 3 + 0.8 / 3) and row["push.best_raw_min"] == 0.8
    assert row["push.final"] == pytest.approx((0.9 + 0.6 + 0.8) / 3)
    assert row["push.steps_to"] == pytest.approx((10000 + 20000 + 10000) / 3)
    assert row["push.minutes_to"] == pytest.approx((2 + 4 + 2) / 3)  # 60 s per epoch, alone
    assert row["push.run_setup"] == "alone" and row["push.aggregate"] == "mean"
    smoothed = np.mean([ema_bias_corrected(r) for r in raws.values()], axis=0)
    assert row["push.best_ema"] == pytest.approx(smoothed.max())
    assert row["push.paper_best"] == 1.00 and row["push.paper_time_min"] == 241
    # the same seeds as one 2-seed process (caher.stacked) log the process's clock, 120 s per epoch; a seed's
    # share is 60 s per epoch, and the table says how the runs ran
    stacked = hand_frame(raws, wall_per_epoch=120.0, per_process=2.0)
    t, _ = tables.method_table(stacked, "table1", ctx())
    row = t.numbers.set_index("method").loc["td3_caher"]
    assert row["push.minutes_to"] == pytest.approx(8 / 3) and row["push.run_setup"] == "1 of 2 stacked"
    assert "2.7 (1 of 2 stacked)" in t.markdown()
    # the floor row: the zero action's success on the same eval episodes
    floor = t.numbers.set_index("method").loc["floor"]
    assert floor["push.final"] == pytest.approx(0.1) and floor["push.best_raw"] == pytest.approx(0.1)


@pytest.mark.fast
def test_a_method_at_the_floor_is_at_chance_and_has_no_learning_time():
    at_floor = {s: [0.1, 0.1, 0.6, 0.1, 0.1, 0.1] for s in range(3)}  # one lucky epoch reaches 0.5
    learned = {s: [0.2, 0.6, 0.8, 0.9, 0.9, 0.9 - 0.05 * s] for s in range(3)}
    df = pd.concat([hand_frame(at_floor, algo="gail"), hand_frame(learned)])
    t, groups = tables.method_table(df, "table1", ctx())
    c = ctx()
    assert c.chance(groups["push"]["gail"], "push").at
    assert c.chance(groups["push"]["td3_caher"], "push").state == "above chance"
    row = t.shown.set_index("Method").loc["GAIL"]
    assert row["Push: env steps to 0.5"] == "—" and row["Push: minutes to 0.5"] == "—"
    assert row["Push: vs chance floor"].startswith("at chance")
    # no floor table: the standing is unknown, and the table says how to make the floor
    t, _ = tables.method_table(df, "table1", tables.Context(CFG, "quick", None))
    assert "no floor" in t.markdown() and "caher-report floor" in t.markdown()


@pytest.mark.fast
def test_tables_show_the_runs_at_plateau_beside_the_budgeted_ones_and_the_readme_their_distance_to_1(tmp_path):
    from reports.readme import compact_table

    budget = {s: [0.2, 0.5, 0.7, 0.8] for s in range(5)}  # still rising at its last epoch
    long = {s: [0.2, 0.5, 0.7, 0.8, 0.9, 0.95, 0.96, 0.95, 0.96, 0.96 - 0.01 * (s % 2)] for s in range(5)}
    plateau = hand_frame(long).assign(profile="plateau")
    t, _ = tables.method_table(hand_frame(budget), "table1", tables.Context(CFG, "verdicts", floor_table(), plateau))
    row = t.numbers.set_index("method").loc["td3_caher"]
    want = np.mean([ema_bias_corrected(r) for r in long.values()], axis=0).max()
    assert row["push.plateau_best_ema"] == pytest.approx(want) and row["push.plateau_best_ema"] > row["push.best_ema"]
    assert row["push.plateau_epochs"] == 10 and row["push.plateau_seeds"] == 5
    assert row["push.plateau_slope_last5_lo"] <= 0 <= row["push.plateau_slope_last5_hi"]  # flat over epochs 6-10
    shown = t.shown.set_index("Method")
    head = f"Push: {tables.PLATEAU_HEADER}"
    assert shown.loc["Ours (TD3+CAHER)", head].startswith(f"{want:.2f} (5 × 10, still rising; slope ")  # the EMA lags
    assert shown.loc["DDPGfD", head] == "–"  # no runs of it to the plateau
    assert list(shown.columns).index(head) == list(shown.columns).index("Push: paper: best, minutes") - 1
    assert any("at plateau" in n and "verdicts profile's budgeted runs" in n for n in t.notes)
    t.numbers.to_csv(tmp_path / "table1.csv", index=False)
    ours = next(line for line in compact_table(tmp_path / "table1.csv").splitlines() if line.startswith("| Ours"))
    assert f"| {want:.2f} ({1 - want:.2f} under 1.00, 5 × 10, still rising) |" in ours
    # without runs to the plateau the table keeps its columns
    t, _ = tables.method_table(hand_frame(budget), "table1", ctx())
    assert head not in t.shown.columns and not t.numbers.filter(like="plateau").shape[1]
    t.numbers.to_csv(tmp_path / "table1.csv", index=False)
    assert "plateau" not in compact_table(tmp_path / "table1.csv")


@pytest.mark.fast
def test_floor_uses_the_runs_own_eval_episodes_or_says_it_pooled():
    from reports import floor

    table = floor_table(0.1, seeds=range(3), epochs=range(1, 4))
    table.loc[(table["seed"] == 1) & (table["epoch"] == 2), "solved"] = 6
    raw, src = floor.per_epoch(table, "push", 20, [0, 1], [1, 2])
    assert src == "same" and raw.tolist() == [[0.1, 0.1], [0.1, 0.3]]
    raw, src = floor.per_epoch(table, "push", 20, [0, 7], [1, 2])  # seed 7 is not in the table
    assert src == "pooled" and raw[0, 0] == pytest.approx((2 * 8 + 6) / (20 * 9))
    assert floor.per_epoch(table, "slide", 20, [0], [1])[1] == "none"


# ---- claims --------------------------------------------------------------------------------------------------

def _t1(reach: dict[str, int], seeds=range(5), at_floor=("gail", "ddpg", "ddpg_her"), profile="quick", detail=False):
    """Table 1 on push: each learning algo's seeds jump from 0.2 to 0.9 at epoch ``reach[algo]``; the others sit
    on the floor (0.1). ``detail``: each claim's evidence line instead of its answer."""
    parts = []
    for algo in ("gail", "ddpg", "ddpg_her", "ddpgfd", "td3_caher"):
        if algo in at_floor:
            raws = {s: [0.1] * 6 for s in seeds}
        else:
            raws = {s: [0.2] * (reach[algo] - 1) + [0.9 - 0.01 * s] * (7 - reach[algo]) for s in seeds}
        parts.append(hand_frame(raws, algo=algo))
    c = ctx(profile=profile)
    _, g1 = tables.method_table(pd.concat(parts), "table1", c)
    _, g2 = tables.method_table(pd.concat(parts), "table2", c)
    vs = claims.table_claims(c, g1, g2)
    return {v.statement: v for v in vs} if detail == "verdict" else {v.statement: v.detail if detail else v.answer for v in vs}


@pytest.mark.fast
def test_table1_claims_flip_with_the_runs_and_say_why_they_cannot_tell():
    same = "Push: ours ≈ DDPGfD in speed"
    assert _t1({"ddpgfd": 6, "td3_caher": 6})[same] == YES  # both cross in (25 k, 30 k]: a ratio in [0.83, 1.2]
    # both read 15 k, so each crossed somewhere in (10 k, 15 k]: a ratio anywhere in [0.67, 1.5], not "alike"
    assert _t1({"ddpgfd": 3, "td3_caher": 3})[same] == UNSURE
    # and the evidence says how finely the crossings were read: once an epoch of 5 k env steps
    assert "crossing anywhere in the 5 k env steps before the reading that found it" in \
        _t1({"ddpgfd": 3, "td3_caher": 3}, detail=True)[same]
    assert _t1({"ddpgfd": 6, "td3_caher": 3})[same] == NO
    # ours short of 0.5 in all 30 k env steps, DDPGfD at 15 k: at least twice the env steps, so not alike; with
    # both short, or DDPGfD as late as 30 k, the readings settle nothing
    assert _t1({"ddpgfd": 3, "td3_caher": 7})[same] == NO
    assert "env-steps ratio [2.00, inf]" in _t1({"ddpgfd": 3, "td3_caher": 7}, detail=True)[same]
    assert _t1({"ddpgfd": 7, "td3_caher": 7})[same] == _t1({"ddpgfd": 6, "td3_caher": 7})[same] == Answer.NOT_REACHED
    # GAIL and DDPG at the floor: the floor answers "DDPG very poor" (paired, exactly at it), and GAIL's seeds,
    # short of 0.5 in all 30 k env steps, are read as crossing after their last reading like any other speed
    out = _t1({"ddpgfd": 3, "td3_caher": 3}, detail="verdict")
    poor, gail = out["Push: DDPG very poor"], out["Push: ours faster than GAIL"]
    assert poor.answer is YES and poor.parts[0].quantity == "floor" and poor.parts[0].lo == poor.parts[0].hi == 0.0
    assert gail.answer is YES and np.exp(gail.parts[0].lo) == pytest.approx(2.0)  # at least 30 k against 15 k
    assert any("GAIL at chance in 30 k env steps" in n for n in gail.parts[0].notes)
    out = _t1({"ddpgfd": 3, "td3_caher": 3, "gail": 5}, at_floor=("ddpg", "ddpg_her"))
    assert out["Push: ours faster than GAIL"] == YES
    # three seeds a side: too few for a yes or no, and that is not "no runs"
    few = _t1({"ddpgfd": 3, "td3_caher": 3}, seeds=range(3), detail="verdict")[same]
    assert few.answer is Answer.TOO_FEW and few.n == 3 and few.answer_text() == "too few seeds (n = 3)"
    # no pick-and-place or Table 2 runs at all
    out = _t1({"ddpgfd": 3, "td3_caher": 3}, detail="verdict")
    for st, make in (("Pick-and-place: ours ≈ DDPGfD in speed", "reproduce-table1"),
                     ("Pick-and-place, low-quality demos: DDPGfD below ours", "reproduce-table2")):
        assert out[st].answer is Answer.NO_RUNS and out[st].parts[0].command == f"make {make} PROFILE=quick"


@pytest.mark.fast
def test_a_grid_tables_column_groups_keep_one_order_when_its_first_row_has_no_runs_in_a_group():
    """Pick-and-place (low) has runs of 2000 demos only, Push (high) of 20 and 2000: the 20-demo row, first,
    fills two of Pick-and-place's columns, and its columns still come in the order of every other group."""
    up = [0.2, 0.6, 0.9, 0.9, 0.9, 0.9]
    parts = []
    for task, quality, count in (("push", "high", 20), ("push", "high", 2000), ("pick_and_place", "low", 2000)):
        f = hand_frame({s: up for s in range(5)}, task=task, quality=quality)
        parts.append(f.assign(demo_count=count, experiments="demos", run_id=f["run_id"] + f"-{quality}-{count}"))
    t, _ = tables.grid_table(pd.concat(parts), "demos", ctx())
    groups = {}
    for col in t.shown.columns[1:]:
        group, name = col.split(": ", 1)
        groups.setdefault(group, []).append(name)
    assert list(groups) == ["Push (high)", "Pick-and-place (low)"]
    assert groups["Pick-and-place (low)"] == groups["Push (high)"], groups
    assert groups["Push (high)"][-1] == "seeds × epochs" and groups["Push (high)"][0].startswith("best EMA")
    assert list(t.shown["Pick-and-place (low): seeds × epochs"]) == ["no runs", "5 × 6"]


def _synthetic_claims(kind, epochs=8, **kw):
    kw = {"eval_episodes": 1000, **kw}  # little binomial noise
    recs = synthetic.records(seeds=(0, 1, 2, 3, 4), epochs=epochs, only={"table1", "table2", "ratio"}, **kw)
    c = tables.Context(CFG, PROFILE, synthetic.floor_frame(recs, 0.02))
    df = synthetic.frame(recs)
    if kind == "ratio":
        return {v.statement: v.answer for v in claims.ratio_claims(c, tables.grid_table(df, "ratio", c)[1])}
    _, g1 = tables.method_table(df, "table1", c)
    _, g2 = tables.method_table(df, "table2", c)
    return {v.statement: v.answer for v in claims.table_claims(c, g1, g2)}


def test_synthetic_claims_flip_with_the_ordering():
    poor = "Push: DDPG very poor"
    assert _synthetic_claims("t")[poor] == YES
    assert _synthetic_claims("t", level={"ddpg": 0.95}, half={"ddpg": 2.5})[poor] == NO
    below = "Pick-and-place, low-quality demos: DDPGfD below ours"
    assert _synthetic_claims("t")[below] == YES
    assert _synthetic_claims("t", top={"ddpgfd/pick_and_place/low/n2000/r1:1/l1": 1.0,
                                       "td3_caher/pick_and_place/low/n2000/r1:1/l1": 0.6})[below] == NO
    alike, slower = "Push (Figure 10): ratios 3:1 … 1:7 alike in speed", "Push (Figure 10): 7:1 slower than 1:1"
    # 7:1 rises 1.5x slower (reports.synthetic). Read once an epoch, "alike" needs a late rise (half-way at epoch
    # 20 of 36: the seeds' readings 5 k apart are within 0.80-1.25 of each other whatever their crossings)
    quiet = _synthetic_claims("ratio", epochs=36, half={"td3_caher": 20})
    assert quiet[alike] == YES and quiet[slower] == YES
    early = _synthetic_claims("ratio", half={"td3_caher": 2.5})  # the same rise by epoch 3: readings too coarse
    assert early[alike] == UNSURE and early[slower] == UNSURE
    assert _synthetic_claims("ratio", half={"td3_caher": 2.5}, top={"td3_caher/push/high/n2000/r1:7/l1": 0.55})[alike] == NO


# ---- trajectories ----------------------------------------------------------------------------------------------

@pytest.mark.fast
def test_smoothness_of_known_paths():
    t = np.linspace(0, 1, 51)[:, None]
    straight = (np.array([0.0, 0.0, 0.4]) + t * [0.1, 0.0, 0.1])[None]  # constant velocity
    zigzag = straight + np.where(np.arange(51) % 2, 0.01, 0.0)[None, :, None] * [0, 1, 0]
    assert trajectories.mean_jerk(straight)[0] == pytest.approx(0.0, abs=1e-6)
    assert trajectories.mean_jerk(zigzag)[0] > 100
    assert trajectories.path_ratio(straight)[0] == pytest.approx(1.0)
    assert trajectories.path_ratio(zigzag)[0] > 1.5
    assert np.isnan(trajectories.path_ratio(np.zeros((1, 51, 3)))[0])  # an object that never moved
    goal = np.array([[0.1, 0.0, 0.6], [0.1, 0.0, 0.4]])
    assert trajectories.goal_in_air(np.concatenate([straight, straight]), goal).tolist() == [True, False]


@pytest.mark.fast
def test_figure_15_names_lambda_in_both_units(tmp_path, monkeypatch):
    """The λ grid ran the HER code's λ · mean(π²) over 4 action dims; each panel also gives eq. 17's per-sample
    weight λ/4, so a reader of λ‖π(s)‖² finds the setting."""
    import matplotlib

    matplotlib.use("Agg")
    from reports import figures

    fig = next(f for f in FIGURES if f.kind == "speed")
    rng = np.random.default_rng(0)
    steps = {lam: {"speed": rng.random((2, 50))} for lam in ("0", "1", "5", "10")}
    runs = pd.DataFrame({"action_l2": ["0", "0", "1", "1", "5", "5", "10", "10"], "episodes": [20] * 8})
    titles = []
    monkeypatch.setattr(figures, "save", lambda f, path, formats: titles.extend(a.get_title() for a in f.axes))
    figures.speeds(fig, steps, runs, tmp_path)
    assert titles == ["(a) λ = 0\n(λ‖π‖² per sample: 0)", "(b) λ = 1\n(λ‖π‖² per sample: 0.25)",
                      "(c) λ = 5\n(λ‖π‖² per sample: 1.25)", "(d) λ = 10\n(λ‖π‖² per sample: 2.5)"]


@pytest.mark.fast
def test_trajectory_table_round_trip_and_per_run_smoothness(tmp_path):
    recs = synthetic.records(seeds=(0, 1, 2), epochs=4, only={"lambda"})
    table = synthetic.trajectory_frame(recs)
    path = tmp_path / "trajectories.csv.gz"
    trajectories.write(table, path)
    assert gzip.open(path).read(40)  # compressed
    back = trajectories.read(path)
    runs = trajectories.per_run(back)
    assert len(runs) == 12 and set(runs["used"]) == {"goal in the air"}
    jerk = runs.groupby("action_l2")["jerk"].mean()
    assert jerk["0"] > jerk["1"] > jerk["5"] > jerk["10"]  # the synthetic jitter shrinks as λ grows


# ---- the built report ------------------------------------------------------------------------------------------

def test_every_figure_table_and_claim_is_written(built, store):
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
    assert list(t1.index) == ["gail", "ddpg", "ddpg_her", "ddpgfd", "td3_caher", "floor"]
    assert (t1.loc["td3_caher":"td3_caher", "push.seeds"] == 2).all()
    # every claim of the paper, each with a verdict (two seeds: too few) or the runs it lacks
    cl = pd.read_csv(built / "claims.csv")
    assert len(cl) >= 25 and cl["answer"].str.len().gt(0).all()
    assert set(cl["where"]) >= {"Table 1 (Figures 2-3)", "Table 2 (Figures 4-5)", "Figures 14-15 (action loss λ, pick-and-place)"}
    assert set(cl["verdict"]) <= {"too few seeds", "not reached"}, set(cl["verdict"])
    assert cl.loc[cl["verdict"] == "too few seeds", "answer"].eq("too few seeds (n = 2)").all()
    assert "The paper's claims" in md and "> In fact, we have achieved almost the same learning speed" in md
    assert (built / "trajectories.csv.gz").exists()


def test_provenance_names_the_cpu_and_no_machine_path(built, store, tmp_path):
    md = (built / "index.md").read_text()
    assert "- runs' CPU: " in md and "(this machine's; the runs do not record theirs)" in md
    assert "- report built on: " in md
    for text in (md, (built / "index.html").read_text()):
        assert str(tmp_path.parent.parent) not in text  # no pytest tmp path, no store path
    assert "sqlite:///<outside the project>/mlruns.db" in md


def test_index_anchors_are_githubs_and_backticks_are_code_in_html(built):
    from reports.index import anchor

    assert anchor("Demo-count grid (td3_caher, ratio 1:1, λ = 1)") == "demo-count-grid-td3_caher-ratio-11-λ--1"
    md = (built / "index.md").read_text()
    assert "](#demo-count-grid-td3_caher-ratio-11-λ--1)" in md
    html = (built / "index.html").read_text()
    assert "<code>" in html and "`" not in html.split("</style>", 1)[1]


def test_report_run_is_logged_and_left_out(built, store, tmp_path):
    from mlflow.tracking import MlflowClient

    uri, n, _ = store
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(f"caher-{PROFILE}-reports")  # reports have an experiment of their own
    reports = client.search_runs([exp.experiment_id], "tags.`caher.report` = 'true'")
    assert len(reports) >= 1 and reports[0].info.run_name.startswith("report-")
    assert "table1.md" in [a.path for a in client.list_artifacts(reports[0].info.run_id)]
    csv = tmp_path / "runs.csv"
    assert main(["export", "--profile", PROFILE, "--tracking-uri", uri, "-o", str(csv)]) == 0
    assert pd.read_csv(csv)["run_id"].nunique() == n  # the report run is not read back as a run


def test_export_over_a_csv_keeps_the_runs_of_an_earlier_machine_that_the_store_lacks(store, tmp_path, capsys):
    # a grid split over machines: the CSV committed from the first one, then this store's export written over it
    uri, n, _ = store
    csv = tmp_path / "ratio" / "runs.csv"
    assert main(["export", "--profile", PROFILE, "--tracking-uri", uri, "--experiment", "ratio", "-o", str(csv)]) == 0
    ours = pd.read_csv(csv)
    run = ours["run_id"].iloc[0]
    stale = ours[ours["run_id"] == run].assign(success=0.0)  # the same run, exported earlier with other numbers
    again = ours[ours["run_id"] == run].assign(run_id="earlier-try", success=0.0)  # its cell and seed, trained before
    gone = hand_frame({7: [0.2, 0.4]}).assign(profile=PROFILE, status="FINISHED", cell="td3_caher/push/high/n2000/r7:1/l1",
                                             run_id="earlier-machine")
    pd.concat([stale, again, gone]).to_csv(csv, index=False)
    capsys.readouterr()
    assert main(["export", "--profile", PROFILE, "--tracking-uri", uri, "--experiment", "ratio", "-o", str(csv)]) == 0
    assert "of them 1 kept from the CSV already there" in capsys.readouterr().out
    merged = pd.read_csv(csv)
    assert set(merged["run_id"]) == set(ours["run_id"]) | {"earlier-machine"}
    assert (merged[merged["run_id"] == run]["success"].values == ours[ours["run_id"] == run]["success"].values).all()
    assert list(merged[merged["run_id"] == "earlier-machine"]["success"]) == [0.2, 0.4]
    # --replace: this store's runs only
    assert main(["export", "--profile", PROFILE, "--tracking-uri", uri, "--experiment", "ratio", "-o", str(csv),
                 "--replace"]) == 0
    assert set(pd.read_csv(csv)["run_id"]) == set(ours["run_id"])


def test_export_from_csvs_swaps_in_the_runs_trained_again_and_keeps_the_rest(store, tmp_path, capsys):
    # a cell's seeds trained again (a changed preset) into a staging folder, then swapped into the committed CSV
    uri, _, _ = store
    committed = tmp_path / "verdicts" / "ratio" / "runs.csv"
    assert main(["export", "--profile", PROFILE, "--tracking-uri", uri, "--experiment", "ratio", "-o", str(committed)]) == 0
    ours = pd.read_csv(committed)
    first = ours.groupby("run_id").first().iloc[0]
    again = ours[(ours["cell"] == first["cell"]) & (ours["seed"] == first["seed"])].assign(run_id="trained-again",
                                                                                           success=0.5)
    other = again.assign(run_id="other-grid", experiments="lambda", cell="td3_caher/pick_and_place/high/n2000/r1:1/l5")
    staging = tmp_path / "staging" / "ratio" / "runs.csv"
    staging.parent.mkdir(parents=True)
    pd.concat([again, other]).to_csv(staging, index=False)
    capsys.readouterr()
    assert main(["export", "--from", str(tmp_path / "staging"), "--experiment", "ratio", "-o", str(committed)]) == 0
    merged = pd.read_csv(committed)
    assert set(merged["run_id"]) == set(ours["run_id"]) - {first.name} | {"trained-again"}
    assert (merged[merged["run_id"] == "trained-again"]["success"] == 0.5).all()
    kept = merged[merged["run_id"] != "trained-again"].reset_index(drop=True)
    assert kept.equals(ours[ours["run_id"] != first.name].reset_index(drop=True)[kept.columns])
    err = _one_line_error(capsys, ["export", "-o", str(tmp_path / "x.csv")])
    assert "--profile" in err and "--from" in err and not (tmp_path / "x.csv").exists()


def test_from_csv_and_trajectories_gives_the_same_report(built, store, tmp_path):
    uri, _, floor = store
    d = tmp_path / "csv"
    assert main(["export", "--profile", PROFILE, "--tracking-uri", uri, "-o", str(d / "runs.csv")]) == 0
    assert main(["trajectories", "--profile", PROFILE, "--tracking-uri", uri, "-o", str(d / "trajectories.csv.gz")]) == 0
    out = tmp_path / "out"
    assert main(["build", "--from", str(d / "runs.csv"), "--out", str(out), "--floor", str(floor)]) == 0
    for t in ("table1", "table2", "demos", "ratio", "jitter", "claims"):
        assert (out / f"{t}.csv").read_text() == (built / f"{t}.csv").read_text(), t
    for t in ("table1", "table2", "demos", "ratio", "jitter", "claims"):
        assert (out / f"{t}.md").read_text() == (built / f"{t}.md").read_text(), t
    assert (out / "fig14_pick_and_place_trajectory.png").exists() and (out / "fig14_pick_and_place_smoothness.pdf").exists()
    assert "- runs' CPU: unknown" in (out / "index.md").read_text()
    # the same CSV without its trajectory table: Figures 14-15 are listed with the command that makes them
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "runs.csv").write_text((d / "runs.csv").read_text())
    out2 = tmp_path / "out2"
    assert main(["build", "--from", str(bare), "--out", str(out2), "--floor", str(floor), "--formats", "png"]) == 0
    assert not (out2 / "fig14_pick_and_place_trajectory.png").exists() and not list(out2.glob("*.pdf"))
    md = (out2 / "index.md").read_text()
    assert "## Not built" in md and f"caher-report trajectories --profile {PROFILE} -o " in md
    assert "no trajectory table" in (out2 / "claims.md").read_text()


def test_one_csv_a_grid_builds_its_results_folder_in_place_and_the_readme_counts_each_grids_time(
        built, store, tmp_path, capsys):
    uri, _, floor = store
    results = tmp_path / PROFILE
    grids = ("table1", "table2", "demos", "ratio", "lambda")
    for g in grids:
        assert main(["export", "--profile", PROFILE, "--tracking-uri", uri, "--experiment", g,
                     "-o", str(results / g / "runs.csv")]) == 0
    assert main(["trajectories", "--profile", PROFILE, "--tracking-uri", uri,
                 "-o", str(results / "lambda" / "trajectories.csv.gz")]) == 0
    capsys.readouterr()
    csvs = {g: pd.read_csv(results / g / "runs.csv") for g in grids}
    for g, df in csvs.items():
        assert len(df) and df["experiments"].map(lambda v: g in str(v).split(",")).all(), g
    everything = pd.read_csv(built / "runs.csv")
    assert set().union(*(set(df["run_id"]) for df in csvs.values())) == set(everything["run_id"])
    err = _one_line_error(capsys, ["export", "--profile", PROFILE, "--tracking-uri", uri, "--experiment", "tabel1",
                                   "-o", str(tmp_path / "x.csv")])
    assert "tabel1" in err and "table1" in err and not (tmp_path / "x.csv").exists()

    # built in place twice: no union written beside the grids' CSVs, the same tables as from the store
    for _ in range(2):
        assert main(["build", "--from", str(results), "--out", str(results), "--floor", str(floor), "--formats", "png"]) == 0
        assert not (results / "runs.csv").exists()
        assert not (results / "trajectories.csv.gz").exists()  # the trajectory table stays in lambda/, once
    for t in ("table1", "table2", "demos", "ratio", "jitter", "claims"):  # Figures 14-15 from lambda/'s trajectories
        assert (results / f"{t}.csv").read_text() == (built / f"{t}.csv").read_text(), t
    assert "[table2/runs.csv](table2/runs.csv)" in (results / "index.md").read_text()
    assert "(lambda/trajectories.csv.gz)" in (results / "index.md").read_text()

    readme = tmp_path / "README.md"
    readme.write_text(f"<!-- results:{PROFILE}:start -->\n<!-- results:{PROFILE}:end -->\n")
    assert main(["readme", "--results", str(results), "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert f"`{results / 'lambda' / 'runs.csv'}`" in text and f"`caher-report build --from {results}`" in text
    # each run's time counts once, in the first grid (paper's order) that holds it; a stacked seed's share is 1/K
    seen, hours = set(), {}
    for g in grids:
        df = csvs[g][~csvs[g]["run_id"].isin(seen)]
        seen |= set(df["run_id"])
        last = df.sort_values("epoch").groupby("run_id").tail(1)
        hours[g] = (last["wall_time_s"] / last["seeds_per_process"].fillna(1).clip(lower=1)).sum() / 3600
    line = next(x for x in text.splitlines() if x.startswith("- training time:"))
    total = sum(hours.values())
    assert line.startswith(f"- training time: {total:.1f} h in all, {total / 2:.1f} h of wall time")
    assert all(f"{g} {h:.1f} h ({n} runs)" in line for (g, h), n in
               zip(hours.items(), (len(set(csvs[g]["run_id"])) for g in grids)) if g == "table1"), line
    assert line.index("table1") < line.index("table2") < line.index("demos") < line.index("ratio") < line.index("lambda")


def test_an_export_with_unfinished_runs_keeps_their_epochs_and_the_report_still_takes_finished_runs_only(
        built, store, tmp_path, capsys):
    uri, n, floor = store
    csv = tmp_path / "all" / "runs.csv"
    assert main(["export", "--profile", PROFILE, "--tracking-uri", uri, "-o", str(csv), "--unfinished"]) == 0
    assert f"{n} finished, 1 running" in capsys.readouterr().out
    df = pd.read_csv(csv)
    by_status = df.groupby("status")["run_id"].nunique().to_dict()
    assert by_status == {"FINISHED": n, "RUNNING": 1, "FAILED": 1}
    assert df[df["status"] == "RUNNING"]["epoch"].tolist() == [1]  # the epoch it logged
    out = tmp_path / "out"
    assert main(["build", "--from", str(csv), "--out", str(out), "--floor", str(floor), "--no-log"]) == 0
    for t in ("table1", "table2", "demos", "ratio"):  # the same as the store's report (claims: no trajectories here)
        assert (out / f"{t}.csv").read_text() == (built / f"{t}.csv").read_text(), t
    assert "1 FAILED, 1 RUNNING" in (out / "index.md").read_text()
    # a running run whose cell and seed has no finished run shows in the per-seed curves
    running = df[df["status"] == "RUNNING"].iloc[0]
    alone = df[~((df["cell"] == running["cell"]) & (df["seed"] == running["seed"]) & (df["status"] == "FINISHED"))
               & df["status"].isin(["FINISHED", "RUNNING"])]
    alone.to_csv(tmp_path / "alone.csv", index=False)
    capsys.readouterr()
    assert main(["curves", "--from", str(tmp_path / "alone.csv"), "--algo", running["algo"]]) == 0
    md = capsys.readouterr().out
    block = md.split(f"`{running['cell']}`")[1].split("\n\n")[1]
    assert f"| {running['seed']} | 0.00 - - " in block  # its one epoch, then nothing


@pytest.mark.fast
def test_build_from_several_csvs_is_their_union_and_refuses_two_runs_of_one_seed(tmp_path, capsys):
    a = hand_frame({0: [0.2, 0.6], 1: [0.3, 0.7]})
    b = hand_frame({0: [0.1, 0.1]}, algo="ddpg")
    for name, df in (("a", a), ("b", b)):
        (tmp_path / name).mkdir()
        df.to_csv(tmp_path / name / "runs.csv", index=False)
    out = tmp_path / "out"
    assert main(["build", "--from", str(tmp_path / "a" / "runs.csv"), str(tmp_path / "b"), "--out", str(out),
                 "--formats", "png"]) == 0
    assert pd.read_csv(out / "runs.csv")["run_id"].nunique() == 3
    # the folder built in place: its CSVs stay the source, no union is written beside them
    assert main(["build", "--from", str(tmp_path), "--out", str(tmp_path), "--formats", "png"]) == 0
    assert not (tmp_path / "runs.csv").exists() and "3 finished runs" in capsys.readouterr().out
    a2 = a.assign(run_id="another-run")
    (tmp_path / "c").mkdir()
    a2.to_csv(tmp_path / "c" / "runs.csv", index=False)
    err = _one_line_error(capsys, ["build", "--from", str(tmp_path / "a"), str(tmp_path / "c"), "--out", str(out)])
    assert "has two runs" in err and "seed 0" in err


def _one_line_error(capsys, argv):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


@pytest.mark.fast
def test_empty_store_or_profile_is_one_line_error(tmp_path, capsys, store):
    uri = f"sqlite:///{tmp_path / 'nothing.db'}"
    err = _one_line_error(capsys, ["build", "--profile", "quick", "--tracking-uri", uri, "--no-log"])
    assert "caher-quick" in err and "make reproduce-table1 PROFILE=quick" in err
    assert not (tmp_path / "nothing.db").exists()  # reading does not create a store
    err = _one_line_error(capsys, ["export", "--profile", "paper", "--tracking-uri", store[0], "-o", str(tmp_path / "x.csv")])
    assert "caher-paper" in err and "make reproduce-table1 PROFILE=paper" in err
    err = _one_line_error(capsys, ["floor"])
    assert "--from CSV or --eval-episodes" in err

    # a profile whose only run is still running
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{tmp_path / 'running.db'}"
    client = MlflowClient(tracking_uri=uri)
    run = client.create_run(client.create_experiment("caher-smoke"), tags=synthetic.records(seeds=(0,), epochs=1)[0]["tags"])
    assert run.info.status == "RUNNING"
    err = _one_line_error(capsys, ["build", "--profile", "smoke", "--tracking-uri", uri])
    assert err.startswith("caher-report: error: no finished runs in experiment caher-smoke") and "1 RUNNING skipped" in err
    assert "make reproduce-table1 PROFILE=smoke" in err


@pytest.mark.fast
def test_smoke_sized_store_builds_and_says_it_learns_nothing(tmp_path):
    # the smoke profile: one seed, one epoch; no bands, no intervals, and still every figure of its grids
    uri = f"sqlite:///{tmp_path / 'mlruns.db'}"
    synthetic.fill_store(uri, "smoke", seeds=(0,), epochs=1, eval_episodes=2, only={"table1", "lambda"}, extra_statuses=())
    out = tmp_path / "out"
    assert main(["build", "--profile", "smoke", "--tracking-uri", uri, "--out", str(out), "--no-log", "--formats", "png"]) == 0
    for name in ("fig02_push_high", "fig03_pick_and_place_high", "fig14_pick_and_place_trajectory",
                 "fig15_pick_and_place_speed", "fig14_pick_and_place_smoothness", "table1", "jitter"):
        assert any(out.glob(f"{name}.*")), name
    assert "too few seeds (n = 1)" in (out / "claims.md").read_text()
    md = (out / "index.md").read_text()
    assert md.split("\n")[2].startswith("**These runs learn nothing")
    assert "make reproduce-table2 PROFILE=smoke" in md and "make sweep-ratio PROFILE=smoke" in md  # what is missing


@pytest.mark.fast
def test_floor_command_reproduces_the_committed_floor(tmp_path):
    from reports import floor

    committed = floor.read()
    assert committed is not None, "reports/results/chance_floor.csv is missing: `caher-report floor`"
    out = tmp_path / "floor.csv"
    assert main(["floor", "--eval-episodes", "20", "--seeds", "1", "--epochs", "2", "--tasks", "push", "-o", str(out)]) == 0
    row = pd.read_csv(out).iloc[0]
    want = committed[(committed["task"] == "push") & (committed["eval_episodes"] == 20) & (committed["seed"] == 1)
                     & (committed["epoch"] == 2)].iloc[0]
    assert (row["episodes"], row["solved"]) == (want["episodes"], want["solved"])
    assert main(["floor", "--eval-episodes", "20", "--seeds", "1", "--epochs", "2", "--tasks", "push", "-o", str(out)]) == 0
    assert len(pd.read_csv(out)) == 1  # nothing computed twice


def test_readme_section_is_the_reports_table_and_claims_between_its_markers(built, tmp_path):
    import shutil

    results = tmp_path / PROFILE
    shutil.copytree(built, results)
    readme = tmp_path / "README.md"
    readme.write_text(f"# t\nbefore\n<!-- results:{PROFILE}:start -->\nstale\n<!-- results:{PROFILE}:end -->\nafter\n")
    assert main(["readme", "--results", str(results), "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert "stale" not in text and text.startswith("# t\nbefore\n") and text.endswith("after\n")
    ours = pd.read_csv(results / "table1.csv").set_index("method").loc["td3_caher"]
    row = next(line for line in text.splitlines() if line.startswith("| Ours"))
    assert f"{ours['push.best_ema']:.2f} ({ours['push.paper_best']:.2f})" in row
    assert "| Do nothing (chance floor) |" in text
    figs = re.findall(r"!\[(\w+)\]", text)  # Figures 2-3 (Table 1) and 5 (Table 2's claim), not their _steps forms
    assert figs == ["fig02_push_high", "fig03_pick_and_place_high", "fig05_pick_and_place_low"], figs
    cl = pd.read_csv(results / "claims.csv")
    assert all(f"{s}: **{a}**" in text for s, a in zip(cl["statement"], cl["answer"]))


def test_readme_without_markers_is_one_line_error(built, tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text("# no markers\n")
    assert main(["readme", "--results", str(built), "--readme", str(readme)]) == 2
    assert "markers" in capsys.readouterr().err and readme.read_text() == "# no markers\n"


@pytest.mark.fast
def test_seed_curves_table_lists_each_seed_its_mean_sd_and_first_epoch_over_the_threshold():
    from reports.tables import seed_curves_md

    rows = [{"cell": "td3_caher/push/high/n2000/r1:1/l1", "seed": s, "epoch": e, "success": v}
            for s, curve in ((0, (0.2, 0.9, 1.0)), (1, (0.4, 0.5, 0.6))) for e, v in enumerate(curve, 1)]
    md = seed_curves_md(pd.DataFrame(rows), threshold=0.9).splitlines()
    assert "| 0 | 0.20 0.90 1.00 | epoch 2 |" in md
    assert "| 1 | 0.40 0.50 0.60 | not reached |" in md
    assert "| mean | 0.30 0.70 0.80 | |" in md
    assert "| sd | 0.14 0.28 0.28 | |" in md  # sample sd of (0.2, 0.4), (0.9, 0.5), (1.0, 0.6)


@pytest.mark.fast
def test_curves_are_bias_corrected_by_default():
    c = curves(hand_frame({0: [0.0, 1.0, 1.0, 0.5]}), CFG)
    np.testing.assert_allclose(c.smooth[0], ema_bias_corrected([0.0, 1.0, 1.0, 0.5]))
    c = curves(hand_frame({0: [0.0, 1.0, 1.0, 0.5]}), StatsConfig(ema="anchored"))
    np.testing.assert_allclose(c.smooth[0], [0.0, 0.1, 0.19, 0.221])


@pytest.mark.fast
def test_epochs_table_gives_each_cells_success_at_the_epochs_with_a_t_interval_over_seeds():
    from scipy import stats as st

    from reports.stats import StatsConfig
    from reports.tables import epochs_table_md

    rows = [{"cell": "a/push", "seed": s, "epoch": e, "success": v}
            for s, curve in enumerate(([0.2, 0.4, 0.6], [0.3, 0.5, 0.9], [0.1, 0.6, 0.6])) for e, v in enumerate(curve, 1)]
    rows += [{"cell": "b/push", "seed": 0, "epoch": 1, "success": 0.5}]
    md = epochs_table_md(pd.DataFrame(rows), [1, 3], StatsConfig()).splitlines()
    assert md[0] == "| cell | epoch 1 | epoch 3 |"
    lo1, hi1 = st.ttest_1samp([0.2, 0.3, 0.1], 0).confidence_interval(0.95)
    lo3, hi3 = st.ttest_1samp([0.6, 0.9, 0.6], 0).confidence_interval(0.95)
    assert md[2] == f"| `a/push` | 0.20 [{lo1:.2f}, {hi1:.2f}] (n=3) | 0.70 [{lo3:.2f}, {hi3:.2f}] (n=3) |"
    assert md[3] == "| `b/push` | 0.50 (n=1) | - |"  # one seed: no interval; epoch 3 not reached
    windowed = epochs_table_md(pd.DataFrame(rows), [3], StatsConfig(), window=2).splitlines()
    assert windowed[0] == "| cell | epochs 2-3 |" and windowed[2].startswith("| `a/push` | 0.60 [")  # (0.5+0.7+0.6)/3
    peer = pd.DataFrame([{"cell": "", "algo": "sb3_ddpg_her", "task": "push", "seed": 0, "epoch": 1, "success": 0.1}])
    assert epochs_table_md(peer, [1], StatsConfig()).splitlines()[2] == "| `sb3_ddpg_her/push` | 0.10 (n=1) |"


@pytest.mark.fast
def test_curves_against_a_cell_reads_env_steps_to_the_threshold_as_the_speed_claims_do():
    """With env steps in the rows, --against also gives each cell's env steps to 0.5 over ref's, by
    reports.stats.read_log_ratio: slower only where the interval, widened by the reading span, excludes 1."""
    from reports.stats import StatsConfig, read_log_ratio

    first = {"ref": [2, 2, 3, 2, 3], "late": [6, 7, 6, 7, 6], "alike": [2, 3, 2, 3, 2], "never": [99] * 5}
    rows = pd.DataFrame([{"cell": c, "algo": c, "task": "push", "seed": s, "epoch": e, "env_steps": 5000 * e,
                          "wall_time_s": 60.0 * e, "eval_episodes": 20, "success": 0.8 if e >= k else 0.1}
                         for c, ks in first.items() for s, k in enumerate(ks) for e in range(1, 9)])
    md = tables.against_md(rows, "ref", 8, StatsConfig(), window=3).splitlines()
    at = md.index(next(x for x in md if x.startswith("env steps to success 0.5 over epochs 1-8")))
    speed = {x.split("`")[1]: x for x in md[at + 4:]}
    steps = {c: np.array(k, float) * 5000 for c, k in first.items()}
    p, lo, hi = read_log_ratio(steps["late"], steps["late"] - 5000, steps["ref"], steps["ref"] - 5000, StatsConfig())
    assert speed["late"] == f"| `late` | {np.exp(p):.2f} [{np.exp(lo):.2f}, {np.exp(hi):.2f}] | 0 of 5 vs 0 of 5 | slower |"
    assert speed["alike"].endswith("| no decided ratio |")  # one epoch apart at most: the span keeps 1 inside
    assert speed["never"].startswith("| `never` | - [") and speed["never"].endswith("| 5 of 5 vs 0 of 5 | slower |")


@pytest.mark.fast
def test_curves_against_a_cell_gives_each_difference_its_interval_and_what_it_decides(tmp_path, capsys):
    """caher-report curves --at E --window W --against CELL: each seed's mean over the window, every other cell
    minus CELL by reports.stats.difference, and higher / lower only where the interval excludes 0."""
    from reports.stats import StatsConfig, difference

    finals = {"ref": [0.60, 0.62, 0.58, 0.61, 0.59], "up": [0.90, 0.92, 0.88, 0.91, 0.89],
              "same": [0.55, 0.66, 0.60, 0.57, 0.63]}
    rows = pd.DataFrame([{"cell": c, "algo": c, "task": "push", "seed": s, "epoch": e, "success": v + (e - 2) * 0.01}
                         for c, vs in finals.items() for s, v in enumerate(vs) for e in (1, 2, 3)])
    md = tables.against_md(rows, "ref", 3, StatsConfig(), window=3).splitlines()
    assert md[0] == "against `ref`, epochs 1-3:"
    for line, cell, says in ((md[4], "same", "no decided difference"), (md[5], "up", "higher")):
        p, lo, hi = difference(np.array(finals[cell]), np.array(finals["ref"]), StatsConfig())
        assert line == f"| `{cell}` | {p:+.3f} [{lo:+.3f}, {hi:+.3f}] | 5 vs 5 | Yuen's trimmed t | {says} |"
    assert difference(np.array(finals["up"]), np.array(finals["ref"]), StatsConfig())[1] > 0.25
    other_task = rows[rows["cell"] == "up"].assign(cell="elsewhere", task="pick_and_place")
    assert "`elsewhere`" not in tables.against_md(pd.concat([rows, other_task]), "ref", 3, StatsConfig(), window=3)
    csv = tmp_path / "runs.csv"
    rows.assign(status="FINISHED", run_id=rows["cell"] + "-" + rows["seed"].astype(str)).to_csv(csv, index=False)
    assert main(["curves", "--from", str(csv), "--at", "3", "--against", "nope"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--against nope: no such cell among 3" in err[0], err
