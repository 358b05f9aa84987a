"""caher.identity.Cell with one more axis: a record that extends it carries the axis to the key, the MLflow tags,
the tidy table's columns and a one-cell grid, keeps the names of the runs keyed before it, and check_axes refuses a
grid that varies a setting the record does not hold."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import pytest
import yaml

from caher import identity, tracking
from caher.config import TrainConfig
from caher.identity import Cell, CellError, axis, check_axes
from experiments import decide
from experiments.train import compose
from reports import gather

ROOT = Path(__file__).parents[1]
pytestmark = pytest.mark.fast
BEFORE = TrainConfig().updates_per_cycle  # what every run had before the axis: its part is left out of the key there


@dataclass(frozen=True)
class UpdatesCell(Cell):
    """A cell whose grids also vary the updates per cycle (a test-local record, as a field added to Cell would be)."""

    updates: int = axis("train.updates_per_cycle", "updates_per_cycle", "u", unkeyed_at=BEFORE)


def test_a_new_axis_reaches_the_key_and_its_tags_and_a_run_keyed_before_it_keeps_its_name():
    old = compose(["algo=td3_caher", "task=push"])
    new = compose(["algo=td3_caher", "task=push", "train.updates_per_cycle=20"])
    assert str(UpdatesCell.of(old)) == str(Cell.of(old)) == "td3_caher/push/high/n2000/r1:1/l1"
    c = UpdatesCell.of(new)
    assert c.key == "td3_caher/push/high/n2000/r1:1/l1/u20" and UpdatesCell.parse(c.key) == c
    assert UpdatesCell.parse(str(Cell.of(old))).updates == BEFORE  # a committed name reads as the value it had
    tags = c.tags()
    assert tags["caher.cell"] == c.key and tags["caher.updates_per_cycle"] == "20"
    assert {k: v for k, v in tags.items() if k != "caher.updates_per_cycle"} == {**Cell.of(new).tags(), "caher.cell": c.key}
    assert UpdatesCell.column_types()["updates_per_cycle"] == "int64"
    assert UpdatesCell.tag_columns()["caher.updates_per_cycle"] == "updates_per_cycle"
    with pytest.raises(CellError, match="not as caher writes it"):  # at its old value the part is left out
        UpdatesCell.parse(f"td3_caher/push/high/n2000/r1:1/l1/u{BEFORE}")


def test_the_run_tags_and_name_are_the_records(monkeypatch):
    cfg = compose(["algo=td3_caher", "task=push", "train.updates_per_cycle=20"])
    tags = tracking.run_tags(cfg)
    assert {k: tags[k] for k in Cell.of(cfg).tags()} == Cell.of(cfg).tags()
    monkeypatch.setattr(tracking, "Cell", UpdatesCell)  # as if the field were Cell's own
    tags = tracking.run_tags(cfg)
    assert tags["caher.updates_per_cycle"] == "20" and tags["caher.cell"].endswith("/l1/u20")
    assert tracking.run_name(cfg) == "td3_caher/push/high/n2000/r1:1/l1/u20/s0"


def test_the_tidy_table_takes_the_records_columns_and_fills_a_new_one_for_runs_before_it(monkeypatch):
    assert {t: gather.TAGS[t] for t in Cell.tag_columns()} == Cell.tag_columns()
    assert {c: gather.RUN_COLUMNS[c] for c in Cell.column_types()} == Cell.column_types()
    monkeypatch.setattr(gather, "Cell", UpdatesCell)
    monkeypatch.setattr(gather, "COLUMNS", {**gather.RUN_COLUMNS, **UpdatesCell.column_types(), **gather.EPOCH_COLUMNS})
    row = {"run_id": "a", "cell": "td3_caher/push/high/n2000/r1:1/l1", "seed": 0, "epoch": 1, "success": 0.5}
    df = gather.normalize(pd.DataFrame([row]))  # a CSV written before the axis: no such column
    assert df["updates_per_cycle"].tolist() == [BEFORE]


def test_a_cells_overrides_and_one_cell_grid_make_the_same_cell():
    for record, ov in ((Cell, ["algo=td3_caher", "task=pick_and_place", "demos.ratio='1:3'", "actor.action_l2=0.5"]),
                       (Cell, ["algo=ddpg", "task=push"]),
                       (UpdatesCell, ["algo=td3_caher", "task=push", "demos.count=200", "train.updates_per_cycle=20"])):
        cell = record.of(compose(ov))
        assert record.of(compose(cell.overrides())) == cell, cell
        exp = decide.experiment_of(cell)
        assert exp["methods"] == [cell.algo] and exp["tasks"] == [cell.task]
        assert yaml.safe_load(yaml.safe_dump(exp)) == exp  # as decide writes it for caher-sweep
    assert decide.experiment_of(UpdatesCell.of(compose(["algo=td3_caher", "task=push", "train.updates_per_cycle=20"])))[
        "axes"]["train.updates_per_cycle"] == [20]
    assert "demos.count" not in decide.experiment_of(Cell.of(compose(["algo=ddpg", "task=push"])))["axes"]


def test_check_axes_refuses_a_grid_axis_the_cell_does_not_hold():
    grid = ["algo", "task", "demos.quality", "demos.count", "demos.ratio", "actor.action_l2", "seed"]
    check_axes(grid)
    check_axes(["hydra.searchpath=[file:///x]", "algo=ddpg", "demos.count=200", "+seed=3"])  # overrides too
    for bad in ("train.updates_per_cycle", "train.updates_per_cycle=20", "demos.path", "train.epochs"):
        with pytest.raises(CellError, match=r"grid axis 'train\.\w+'|grid axis 'demos\.path'") as e:
            check_axes([*grid, bad], grid="screen5")
        msg = str(e.value)
        assert "\n" not in msg and msg.startswith("screen5: ") and "caher.identity.Cell" in msg
    check_axes([*grid, "train.updates_per_cycle"], record=UpdatesCell)  # the record that holds it


def test_every_grid_varies_only_the_cells_axes():
    """What the sweep planner's check_axes would say of the committed grids: nothing."""
    for f in [*sorted((ROOT / "experiments" / "sweeps").glob("*.yaml")),
              *sorted((ROOT / "experiments" / "presets_screen").glob("*.yaml"))]:
        exp = yaml.safe_load(f.read_text())
        if isinstance(exp, dict) and "methods" in exp:
            check_axes(["algo", "task", *(exp.get("axes") or {})], grid=f.stem)


def test_a_record_whose_later_axes_cannot_be_parsed_is_refused():
    @dataclass(frozen=True)
    class NoPrefix(Cell):
        extra: int = axis("train.batch_size", "batch_size", unkeyed_at=256)

    with pytest.raises(TypeError, match="prefixes"):
        identity._axes(NoPrefix)
