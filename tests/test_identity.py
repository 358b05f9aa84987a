"""caher.identity: what identifies a run and what its run dir holds, in one place that every command reads."""

import ast
import re
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from caher import identity
from caher.config import Config

ROOT = Path(__file__).parents[1]
pytestmark = pytest.mark.fast
_UNSET = object()


def test_every_command_defaults_to_the_one_tracking_uri():
    from caher.config import MlflowConfig
    from experiments import sweep, tune
    from reports import gather

    uri = identity.DEFAULT_TRACKING_URI
    assert MlflowConfig().tracking_uri == uri
    assert sweep.OPTIONS["tracking_uri"] == uri and sweep.HELP["tracking_uri"][0] == uri
    assert tune.OPTIONS["tracking_uri"] == uri
    assert gather.DEFAULT_URI == uri
    # make cannot import it: the Makefile writes it out once, and make mlflow-ui uses that
    (store,) = re.findall(r"^MLFLOW_STORE := (\S+)$", (ROOT / "Makefile").read_text(), re.M)
    assert store == uri


def test_the_key_lists_name_real_config_keys_and_a_resume_never_makes_another_run():
    cfg = OmegaConf.structured(Config(algo="td3_caher"))
    for key in (*identity.VOLATILE, *identity.RESUMABLE, *identity.LEGACY_DEFAULTS, *identity.UNDIGESTED_AT):
        assert OmegaConf.select(cfg, key, default=_UNSET, throw_on_missing=False) is not _UNSET, key
    # a key a resume may change must not identify the run, else the resumed run would be "changed" for a sweep
    assert set(identity.RESUMABLE) <= set(identity.VOLATILE)
    for key, old in identity.LEGACY_DEFAULTS.items():
        assert OmegaConf.select(cfg, key) != old  # else it would need no legacy default
    for key, before in identity.UNDIGESTED_AT.items():
        assert OmegaConf.select(cfg, key) == before  # the default: runs that do not set it keep their digest


def test_comparable_drops_the_volatile_keys_only():
    from experiments.train import compose

    base = OmegaConf.structured(compose(["algo=td3_her", "task=reach"]))

    def with_(key, value):
        cfg = base.copy()
        OmegaConf.update(cfg, key, value, merge=False)
        return identity.comparable(OmegaConf.to_object(cfg))

    a = identity.comparable(OmegaConf.to_object(base))
    for key, value in (("device", "cpu"), ("train.epochs", 7), ("train.torch_threads", 2), ("mlflow.experiment", "x"),
                       ("run_dir", "/tmp/r"), ("demos.data_dir", "/elsewhere"), ("train.seeds_per_process", 3)):
        assert with_(key, value) == a, key
    for key, value in (("agent.tau", 0.1), ("seed", 1), ("train.eval_episodes", 3), ("demos.count", 20)):
        assert with_(key, value) != a, key


def test_the_config_digest_fingerprints_what_comparable_keeps():
    from experiments.train import compose

    base = OmegaConf.structured(compose(["algo=td3_caher", "task=push"]))

    def digest(key=None, value=None):
        cfg = base.copy()
        if key:
            OmegaConf.update(cfg, key, value, merge=False)
        return identity.config_digest(OmegaConf.to_object(cfg))

    a = digest()
    assert re.fullmatch(r"[0-9a-f]{16}", a) and digest() == a
    for key, value in (("device", "cuda"), ("train.epochs", 99), ("demos.path", "/x.npz"), ("mlflow.tracking_uri", "y")):
        assert digest(key, value) == a, key
    for key, value in (("agent.tau", 0.05), ("seed", 3), ("caher.ranking", "per_part"), ("agent.precision", "bf16"),
                       ("train.evals_per_epoch", 5)):
        assert digest(key, value) != a, key
    # a key added later, at the value every run had before it: the digest a committed CSV holds for such a run
    assert "evals_per_epoch" not in identity.comparable(OmegaConf.to_object(base))["train"]
    assert identity.comparable(OmegaConf.to_object(base))["train"]["eval_episodes"] == base.train.eval_episodes


def test_cell_key_names_the_grid_cell_and_runs_without_demos_share_one():
    from experiments.train import compose

    assert identity.cell_key(compose(["algo=td3_caher", "task=push"])) == "td3_caher/push/high/n2000/r1:1/l1"
    plain = {identity.cell_key(compose(["algo=ddpg_her", "task=push", f"demos.ratio={r}", f"demos.quality={q}"]))
             for r, q in (("'1:1'", "high"), ("'1:3'", "low"))}
    assert plain == {"ddpg_her/push/none/n0/r-/l1"}


def test_every_committed_cell_name_parses_to_its_columns_and_back_byte_for_byte():
    """The committed tidy CSVs name every cell the project has run: each reads back as the record whose key is the
    same string (their run dirs, MLflow names and tables stay theirs) and whose columns are the CSV's own."""
    import pandas as pd

    files = sorted((ROOT / "reports" / "results").rglob("runs.csv"))
    cols = ["cell", *identity.Cell.column_types()]
    seen = set()
    for f in files:
        df = pd.read_csv(f, dtype=str, keep_default_na=False)
        if "cell" not in df:  # a peer's CSV (benchmarks/bench_sb3_her.py): no caher cell
            continue
        for row in df[cols].drop_duplicates().itertuples(index=False):
            cell = identity.Cell.parse(row.cell)
            assert str(cell) == cell.key == row.cell, f
            assert cell.columns() == dict(zip(cols[1:], row[1:])), (f, row)
            seen.add(cell)
    assert len(seen) > 40 and {c.algo for c in seen} >= {"ddpg", "ddpg_her", "ddpgfd", "gail", "td3_caher"}
    assert {c.quality for c in seen} == {"high", "low", "none"} and len({c.lam for c in seen}) > 2


def test_a_cell_of_a_config_is_its_settings_and_a_malformed_key_is_one_line():
    from experiments.train import compose

    cell = identity.Cell.of(compose(["algo=td3_caher", "task=pick_and_place", "demos.quality=low", "demos.count=200",
                                     "demos.ratio='1:3'", "actor.action_l2=0.5"]))
    assert cell == identity.Cell("td3_caher", "pick_and_place", "low", 200, "1:3", 0.5)
    assert str(cell) == "td3_caher/pick_and_place/low/n200/r1:3/l0.5" and hash(cell) == hash(identity.Cell.parse(str(cell)))
    assert identity.Cell.of(compose(["algo=ddpg", "task=push"])) == identity.Cell("ddpg", "push", "none", 0, "-", 1.0)
    assert identity.Cell("a", "b", "high", 1, "1:1", 0.1 + 0.2).lam == 0.3  # λ as the key writes it: l0.3
    for key, word in (("td3_caher/push/high/n2000/r1:1", "5 parts, a cell key has 6"),
                      ("td3_caher/push/high/n2000/r1:1/l1/s0", "7 parts"),
                      ("td3_caher/push/high/2000/r1:1/l1", "should begin with 'n'"),
                      ("td3_caher/push/high/n2k/r1:1/l1", "n '2k' is not a whole number"),
                      ("td3_caher/push/high/n2000/r1:1/lbig", "lam 'big' is not a number"),
                      ("td3_caher/push/high/n2000/r1:1/l1.0", "not as caher writes it: 'td3_caher/push/high/n2000/r1:1/l1'"),
                      ("td3_caher/push/high/n02000/r1:1/l1", "not as caher writes it"),
                      ("ddpg/push/none/n2000/r-/l1", "without demos .* has n=0, ratio='-', not n=2000"),
                      ("td3_caher//high/n2000/r1:1/l1", "task=''")):
        with pytest.raises(identity.CellError) as e:
            identity.Cell.parse(key)
        msg = str(e.value)
        assert "\n" not in msg and msg.startswith(f"cell key {key!r}") and re.search(word, msg), msg
    assert issubclass(identity.CellError, ValueError)

def test_a_run_is_resumable_from_its_checkpoint_or_the_one_kept_before_it(tmp_path):
    assert not identity.resumable(tmp_path)
    prev = tmp_path / (identity.CHECKPOINT_FILE + identity.PREV_SUFFIX)
    prev.write_bytes(b"x")
    assert identity.resumable(tmp_path)  # the latest cut off: caher.checkpoint.load falls back to it
    from caher import checkpoint

    assert checkpoint.prev_path(tmp_path / identity.CHECKPOINT_FILE) == prev
    assert checkpoint.sidecar(prev).name == identity.CHECKPOINT_FILE + identity.PREV_SUFFIX + identity.CHECKSUM_SUFFIX


def test_the_core_imports_nothing_of_the_commands_or_the_reports():
    """caher/ is the library; experiments/ (the commands) and reports/ are built on it, never the other way."""
    bad = []
    for f in sorted((ROOT / "caher").rglob("*.py")):
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0 else [])
            bad += [f"{f.relative_to(ROOT)}:{node.lineno} {n}" for n in names
                    if n.split(".")[0] in ("experiments", "reports")]
    assert bad == []
