"""caher-report compare: your runs beside the committed ones (reports.compare), on hand-made tidy tables
(reports.synthetic, no store) and, end to end, against the committed reports/results/verdicts."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from reports import compare, synthetic
from reports.cli import csv_files, main, read_union
from reports.gather import ReportError, write_csv
from reports.stats import Answer

ROOT = Path(__file__).resolve().parents[1]
VERDICTS = ROOT / "reports" / "results" / "verdicts"
OURS_PUSH = "td3_caher/push/high/n2000/r1:1/l1"
DDPG_PUSH = "ddpg/push/none/n0/r-/l1"
FD_PNP = "ddpgfd/pick_and_place/high/n2000/r1:1/l0"
RATIO_PUSH = "td3_caher/push/high/n2000/r3:1/l1"


@pytest.fixture(scope="module")
def committed(tmp_path_factory) -> Path:
    """A fabricated committed folder: Table 1 at 5 seeds, 10 epochs, one runs.csv as the results folders hold."""
    d = tmp_path_factory.mktemp("committed")
    df = synthetic.frame(synthetic.records(seeds=range(5), epochs=10, eval_episodes=20, only={"table1"},
                                           profile="verdicts"))
    write_csv(df, d / "table1" / "runs.csv")
    return d


def committed_frame(folder: Path) -> pd.DataFrame:
    return read_union(csv_files([str(folder)]), finished=True)[0]


def mine_of(df: pd.DataFrame, cell: str, seeds=range(5)) -> pd.DataFrame:
    """A cell's runs as if trained again: the same rows under run ids of their own."""
    out = df[(df["cell"] == cell) & df["seed"].isin(list(seeds))].copy()
    out["run_id"] = "mine-" + out["run_id"]
    out["profile"] = "quick"
    return out


def one(mine: pd.DataFrame, committed: pd.DataFrame, cell: str) -> compare.Cell:
    return compare.compare_frames(mine, committed).cell(cell)


@pytest.mark.fast
def test_a_cell_in_both_is_labelled_by_side_not_refused(committed, tmp_path):
    """build --from refuses the union (two runs of one cell and seed); compare reads the sides apart, and an
    identical copy reads alike in final success."""
    mine_csv = tmp_path / "mine.csv"
    write_csv(mine_of(committed_frame(committed), OURS_PUSH), mine_csv)
    with pytest.raises(ReportError, match="has two runs"):
        read_union(csv_files([str(mine_csv), str(committed)]), finished=True)
    out = tmp_path / "out"
    cmp = compare.run([str(mine_csv)], [str(committed)], out)
    c = cmp.cell(OURS_PUSH)
    assert (c.mine.n, c.committed.n) == (5, 5)
    assert c.level.parts[compare.ALIKE].answer is Answer.YES
    assert c.level.outcome == compare.ALIKE and c.level.answer is Answer.YES
    assert c.level.parts[compare.HIGHER].answer is Answer.NO and c.level.parts[compare.LOWER].answer is Answer.NO
    assert c.same_curves == 5
    md = (out / "compare.md").read_text()
    assert f"### {OURS_PUSH}" in md and "| | mine | committed |" in md
    rows = pd.read_csv(out / "compare.csv")
    assert rows.set_index("cell").loc[OURS_PUSH, "final_verdict"] == "alike"
    assert (out / f"{compare.slug(OURS_PUSH)}.png").stat().st_size > 0
    assert cmp.only_committed == committed_frame(committed)["cell"].nunique() - 1


@pytest.mark.fast
def test_a_shifted_copy_reads_higher_or_lower(committed):
    base = committed_frame(committed)
    up = mine_of(base, DDPG_PUSH)
    up["success"] = up["success"] + 0.3
    c = one(up, base, DDPG_PUSH)
    assert c.level.parts[compare.HIGHER].answer is Answer.YES and c.level.outcome == compare.HIGHER
    assert c.level.parts[compare.ALIKE].answer is Answer.NO
    down = mine_of(base, OURS_PUSH)
    down["success"] = (down["success"] - 0.3).clip(lower=0)
    c = one(down, base, OURS_PUSH)
    assert c.level.parts[compare.LOWER].answer is Answer.YES and c.level.outcome == compare.LOWER
    assert c.level.parts[compare.HIGHER].answer is Answer.NO


@pytest.mark.fast
def test_fewer_env_steps_reads_faster(committed):
    """Speed: the same success curves at a quarter of the env steps are faster (env-steps ratio beyond 1/1.25,
    read as compare's 'greater' in the committed / mine direction)."""
    base = committed_frame(committed)
    quick = mine_of(base, OURS_PUSH)
    quick["env_steps"] = quick["env_steps"] / 4
    c = one(quick, base, OURS_PUSH)
    assert c.speed.parts[compare.FASTER].answer is Answer.YES and c.speed.outcome == compare.FASTER
    assert c.speed.parts[compare.SLOWER].answer is Answer.NO
    assert c.speed.evidence.estimate == pytest.approx(np.log(0.25))


@pytest.mark.fast
def test_different_budgets_are_labelled_and_not_judged(committed):
    base = committed_frame(committed)
    mine = mine_of(base, OURS_PUSH)
    mine["eval_episodes"] = 50.0
    c = one(mine, base, OURS_PUSH)
    assert c.different == ["eval episodes 50 vs 20"]
    assert c.budget_line.startswith("different budgets: eval episodes 50 vs 20") and "skipped" in c.budget_line
    assert c.level.answer is None and c.speed.answer is None and not c.level.parts
    frame = compare.frame(compare.compare_frames(mine, base)).set_index("cell")
    assert frame.loc[OURS_PUSH, "status"] == "different budgets, skipped"
    assert frame.loc[OURS_PUSH, "final_verdict"] == compare.SKIPPED


@pytest.mark.fast
def test_fewer_planned_epochs_are_judged_on_the_common_epochs(committed):
    """train.epochs does not change a run: a 6-epoch run of mine is read against the committed runs' first 6."""
    base = committed_frame(committed)
    mine = mine_of(base, OURS_PUSH)
    mine = mine[mine["epoch"] <= 6].assign(epochs_planned=6.0)
    c = one(mine, base, OURS_PUSH)
    assert c.different == ["epochs planned 6 vs 10"] and c.epochs_only
    assert "verdicts on the common 6 epochs" in c.budget_line
    assert len(c.mine.epochs) == len(c.committed.epochs) == 6
    assert c.level.answer is not None and c.level.parts[compare.ALIKE].answer is not Answer.TOO_FEW
    assert c.level.parts[compare.ALIKE].estimate == pytest.approx(0.0)


@pytest.mark.fast
def test_three_seeds_are_too_few_the_interval_still_shown(committed):
    base = committed_frame(committed)
    c = one(mine_of(base, OURS_PUSH, seeds=range(3)), base, OURS_PUSH)
    p = c.level.parts[compare.ALIKE]
    assert c.level.answer is Answer.TOO_FEW and p.answer is Answer.TOO_FEW
    assert all(q.answer is Answer.TOO_FEW for q in c.level.parts.values())
    assert np.isfinite(p.lo) and np.isfinite(p.hi)
    assert c.level.word == "too few seeds (n = 3)"
    assert "too few seeds (n = 3)" in compare.cell_markdown(c, compare.StatsConfig())


@pytest.mark.fast
def test_a_cell_only_in_mine_is_listed(committed, tmp_path):
    base = committed_frame(committed)
    ratio = synthetic.frame(synthetic.records(seeds=range(2), epochs=10, eval_episodes=20, only={"ratio"}))
    ratio = ratio[ratio["cell"] == RATIO_PUSH]
    mine = pd.concat([mine_of(base, OURS_PUSH), ratio], ignore_index=True)
    cmp = compare.compare_frames(mine, base)
    assert cmp.only_mine == [RATIO_PUSH] and [c.cell for c in cmp.cells] == [OURS_PUSH]
    assert f"- {RATIO_PUSH}: only in mine: no committed runs to compare" in compare.markdown(cmp)
    assert cmp.only_committed == base["cell"].nunique() - 1
    assert f"{cmp.only_committed} committed cells not in mine" in compare.summary(cmp, tmp_path)[-1]


@pytest.mark.fast
def test_bad_input_is_one_line(committed, tmp_path, capsys):
    garbage = tmp_path / "garbage.csv"
    garbage.write_bytes(bytes(range(256)) * 4)
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    w, o = ["--with", str(committed)], ["--out", str(tmp_path / "o")]
    cases = ((["compare", str(tmp_path / "missing.csv"), *w, *o], "no such CSV"),
             (["compare", str(garbage), *w, *o], "is not a tidy CSV"),
             (["compare", str(other), *w, *o], "is not a caher-report export"),
             (["compare", str(committed / "table1" / "runs.csv"), "--with", str(tmp_path / "nowhere.csv"), *o],
              "no such CSV"))
    for argv, says in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.startswith("caher-report: error:") and says in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.fast
def test_cli_against_the_committed_verdicts(tmp_path, capsys):
    """A td3_caher Push cell and a DDPGfD PickAndPlace cell of mine: 5 seeds of the committed runs, relabelled. DDPGfD's
    copy reads alike; td3_caher's copy, whose seeds spread more, has an interval of ±0.08 at 5 seeds a side,
    wider than the ±0.05 band, so it reads 'cannot tell' (neither higher nor lower), which is what 5 seeds show."""
    committed = read_union(csv_files([str(VERDICTS / "table1" / "runs.csv")]), finished=True)[0]
    mine = pd.concat([mine_of(committed, OURS_PUSH), mine_of(committed, FD_PNP)], ignore_index=True)
    mine_csv, out = tmp_path / "mine.csv", tmp_path / "out"
    write_csv(mine, mine_csv)
    assert main(["compare", str(mine_csv), "--with", str(VERDICTS), "--out", str(out)]) == 0
    said = capsys.readouterr().out
    for name in ("compare.md", "compare.csv", f"{compare.slug(OURS_PUSH)}.png", f"{compare.slug(FD_PNP)}.png"):
        assert (out / name).stat().st_size > 0, name
    rows = pd.read_csv(out / "compare.csv").set_index("cell")
    assert rows.loc[FD_PNP, "final_verdict"] == "alike"
    assert rows.loc[OURS_PUSH, "final_verdict"] == Answer.UNSURE.value
    assert rows.loc[OURS_PUSH, "final_difference"] == pytest.approx(0.0)
    assert (rows["mine_seeds"] == 5).all() and (rows["committed_seeds"] == 5).all()
    assert f"{FD_PNP}: final success alike" in said and "45 committed cells not in mine" in said
