"""caher-sweep decide: the committed runs as the first look of every claim, the plan of seeds that would decide
the open ones within the caps, and a look counted only when a claim's seeds grew (experiments/decide.py)."""

import json

import pytest

from caher.identity import Cell
from experiments import decide
from reports import gather, synthetic

pytestmark = pytest.mark.fast


@pytest.fixture(scope="module")
def committed(tmp_path_factory):
    """A results folder of synthetic runs (5 seeds, Tables 1-2 and the ratio grid)."""
    d = tmp_path_factory.mktemp("committed")
    recs = synthetic.records(seeds=(0, 1, 2, 3, 4), epochs=8, eval_episodes=20, only={"table1", "table2", "ratio"},
                             profile="verdicts")
    (d / "table1").mkdir()
    gather.write_csv(synthetic.frame(recs), d / "table1" / "runs.csv")
    return d


@pytest.fixture(scope="module")
def first_look(committed):
    """(tidy table, per-run table, the first look of every claim) of the committed folder: decide.look is pure."""
    df, per_run = decide.load(committed)
    return df, per_run, decide.look(df, per_run, {}, max_n=20, alpha=0.05)


def test_a_cell_key_and_its_one_cell_experiment_agree():
    from caher.identity import cell_key
    from experiments.train import compose
    from experiments.plan import cell_overrides

    for key in ("td3_caher/push/high/n2000/r1:1/l1", "ddpg/pick_and_place/none/n0/r-/l1",
                "td3_caher/pick_and_place/low/n200/r1:3/l0.5"):
        cell = Cell.parse(key)
        exp = decide.experiment_of(cell)
        (ov,) = cell_overrides(exp)
        assert sorted(ov) == sorted(decide.overrides_of(cell)), (ov, decide.overrides_of(cell))
        assert cell_key(compose(ov)) == key  # the grid it writes trains the cell it was given


def test_the_first_look_is_the_committed_runs_and_a_rerun_takes_no_new_look(first_look):
    df, per_run, read = first_look
    looked = {k: s for k, (_, s) in read.items() if s.looks}
    assert looked and all(s.looks == [5] and 0 < s.spent < 0.025 for s in looked.values())
    again = decide.look(df, per_run, {k: s for k, (_, s) in read.items()}, max_n=20, alpha=0.05)
    assert all(again[k][1].looks == s.looks and again[k][1].spent == s.spent for k, s in looked.items())


def test_the_plan_stays_in_the_caps_and_says_why_a_claim_is_left(first_look, capsys):
    read = first_look[2]
    cells, lines = decide.plan(read, max_n=20, budget_min=600.0, batch=5)
    assert all(c.want <= 20 and c.want - c.have <= 5 for c in cells.values())
    assert cells and all(type(k) is Cell and c.cell == k and c.key == str(k) for k, c in cells.items())
    assert sum(c.minutes for c in cells.values()) <= 600.0
    assert len(lines) == len(read)  # one line per claim: planned, decided, or why not
    assert not decide.plan(read, max_n=20, budget_min=0.0, batch=5)[0]  # no budget, no cells
    decide.print_plan(cells, lines, 600.0, 2)
    assert "core-hours" in capsys.readouterr().out


def test_algos_holds_back_every_claim_that_reads_another_method(first_look):
    read = first_look[2]
    everything, _ = decide.plan(read, max_n=20, budget_min=1e9, batch=5)
    assert {c.algo for c in everything} - {"td3_caher"}  # unrestricted, some batch grows another method's cells
    cells, lines = decide.plan(read, max_n=20, budget_min=1e9, batch=5, algos=frozenset({"td3_caher"}))
    assert cells and {c.algo for c in cells} == {"td3_caher"}
    held = [ln for ln in lines if ln.startswith("  held back (algos=td3_caher)")]
    assert held and len(lines) == len(read)


def test_a_dry_run_writes_no_state_and_bad_input_is_one_line(committed, capsys):
    decide.run([f"committed={committed}", "max_seeds=20", "budget_h=1", "dry_run=true", "jobs=1"])
    assert not (committed / decide.STATE_FILE).exists()
    for argv, word in ((["max_seeds=20"], "committed="), ([f"committed={committed}", "max_seed=3"], "did you mean max_seeds"),
                       ([f"committed={committed}", "budget_h=lots"], "budget_h"),
                       ([f"committed={committed}", "algos=td3_cahr", "dry_run=true"], "did you mean td3_caher")):
        with pytest.raises(decide.DecideError, match=word):
            decide.run(argv)
    state = committed / "s.json"
    state.write_text(json.dumps({"claims": {"x": {"claim": "x", "max_n": 10, "looks": [5], "spent": 0.001}}}))
    with pytest.raises(decide.DecideError, match="max_seeds=10"):
        decide.run([f"committed={committed}", f"state={state}", "max_seeds=20", "dry_run=true"])


def test_its_sweeps_hints_name_this_command_with_its_folders_absolute(committed, tmp_path, monkeypatch):
    """A stop or a failure in one of decide's sweeps names the decide command to rerun (its sweeps' own defs_dir is
    a folder that is gone by then), with committed=, runs_dir= and data_dir= absolute and the defaults left out."""
    from experiments import sweep

    monkeypatch.chdir(tmp_path)
    o = decide.parse([f"committed={committed}", "runs_dir=myruns", "data_dir=mydata", "max_seeds=20", "budget_h=2",
                      "dry_run=true"])
    hint = decide.rerun_command(o, committed)
    assert hint == (f"caher-sweep decide committed={committed} budget_h=2 runs_dir={tmp_path / 'myruns'} "
                    f"data_dir={tmp_path / 'mydata'}")
    seen = {}
    monkeypatch.setattr(sweep, "run_sweep", lambda args, rerun=None: seen.update(args=args, rerun=rerun) or [])
    monkeypatch.setattr(decide, "export", lambda *a: None)
    cell = Cell.parse("td3_caher/push/high/n2000/r1:1/l1")
    decide.train({cell: decide.Growth(cell, 5, 6)}, o, tmp_path / "results")
    assert seen["rerun"] == decide.rerun_command(o, tmp_path / "results") and seen["args"][0] == "decide_cell"


def test_a_cell_whose_committed_runs_ran_another_config_is_refused_before_seeds_are_added():
    """Seeds of today's preset beside committed seeds of an older one would be one cell of two runs: the cells a
    batch grows are checked by config digest, composed as caher-sweep composes their runs."""
    import pandas as pd

    committed = gather.read_csv(gather.csv_files(["reports/results/verdicts/table1"])[0])
    cell = Cell.parse("ddpgfd/push/high/n2000/r1:1/l0")
    rows = committed[committed["cell"] == str(cell)][["cell", "seed", "config_digest"]].drop_duplicates()
    assert len(rows) == 5
    grow = {cell: decide.Growth(cell, have=5, want=10)}
    o = {"profile": "verdicts"}
    assert decide.stale(grow, o, rows) == []  # the committed DDPGfD runs are today's preset's
    other = rows.assign(config_digest=rows["config_digest"].where(rows["seed"] != 3, "0" * 16))
    assert decide.stale(grow, o, pd.DataFrame(other)) == [str(cell)]
