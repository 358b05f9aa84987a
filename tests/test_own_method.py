"""A method of one's own in the paper's grids (docs/usage.md, "Your own method"): an algo preset and a class
that joins the algorithm registry, in a folder of the user's, run in Table 1's grid with ``defs_dir=`` and
shown in the report beside the built-in methods, with a colour of its own."""

import subprocess
import sys
from pathlib import Path

import mlflow
import pytest
import yaml

ROOT = Path(__file__).parents[1]

PLUGIN = '''
from caher.algos import OffPolicy, register


@register("noisy_core")
class NoisyCore(OffPolicy):
    """The core learner, marking that it ran (metric train/noisy_core)."""

    def train(self, n_updates):
        return {**super().train(n_updates), "noisy_core": 1.0}
'''


def user_folder(tmp_path: Path) -> Path:
    d = tmp_path / "mine"
    (d / "algo").mkdir(parents=True)
    (d / "profiles").mkdir()
    (d / "my_algos.py").write_text(PLUGIN)
    (d / "algo" / "td3_her_noisy.yaml").write_text(
        "# @package _global_\ndefaults:\n  - td3_her\n  - _self_\nalgo: td3_her_noisy\nimpl: noisy_core\n"
        "plugins: [my_algos]\nagent:\n  expl_noise: 0.4\n")
    table1 = yaml.safe_load((ROOT / "experiments" / "sweeps" / "table1.yaml").read_text())
    table1["methods"] = ["td3_her", "td3_her_noisy"]  # the grid of Table 1, two methods of it, on Push
    table1["tasks"] = ["push"]
    (d / "table1.yaml").write_text(yaml.safe_dump(table1))
    (d / "profiles" / "tiny.yaml").write_text(yaml.safe_dump({
        "seeds": [0], "epochs": {"push": 1}, "eval_episodes": 2, "demo_cap": None, "epoch_s": {"default": 2},
        "overrides": ["train.episodes_per_epoch=2", "train.updates_per_cycle=3"]}))
    return d


def test_a_users_preset_and_class_run_in_table1s_grid_and_show_in_the_report_in_a_colour_of_their_own(tmp_path,
                                                                                                    monkeypatch):
    d = user_folder(tmp_path)
    uri = f"sqlite:///{tmp_path}/mlruns.db"
    cmd = [sys.executable, "-m", "experiments.sweep", "table1", f"defs_dir={d}", "profile=tiny", "jobs=1",
           f"runs_dir={tmp_path}/runs", f"tracking_uri={uri}", f"data_dir={tmp_path}/data"]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    mlflow.set_tracking_uri(uri)
    runs = mlflow.search_runs(experiment_names=["caher-tiny"])
    assert sorted(runs["tags.caher.algo"]) == ["td3_her", "td3_her_noisy"]
    mine = runs[runs["tags.caher.algo"] == "td3_her_noisy"].iloc[0]
    assert mine["params.agent.expl_noise"] == "0.4" and mine["params.impl"] == "noisy_core"
    assert mine["metrics.train/noisy_core"] == 1.0  # the user's class trained it
    assert runs[runs["tags.caher.algo"] == "td3_her"]["metrics.train/noisy_core"].isna().all()  # and only it

    from reports import build as build_lib, paper
    from reports.gather import gather
    from reports.stats import StatsConfig

    drawn = []
    real = build_lib._curve_files
    monkeypatch.setattr(build_lib, "_curve_files", lambda fig, lines, *a, **k: drawn.append((fig.num, lines)) or
                        real(fig, lines, *a, **k))
    df, info = gather("tiny", uri)
    report = build_lib.build(df, {**info, "profile": "tiny"}, tmp_path / "report", StatsConfig(), formats=("png",))
    fig2 = dict((label, color) for num, lines in drawn if num == 2 for label, color, _ in lines)
    assert set(fig2) == {"td3_her", "td3_her_noisy"}  # Figure 2 (Push, Table 1's grid): both, each in its colour
    assert fig2["td3_her_noisy"] != fig2["td3_her"] and fig2["td3_her_noisy"] not in paper.COLOR.values()
    table1 = (tmp_path / "report" / "table1.md").read_text()
    assert "td3_her_noisy" in table1
    assert any(e.kind == "figure" and e.files for e in report.entries)


@pytest.mark.fast
def test_an_unknown_impl_names_the_registry_way_in(tmp_path):
    from caher.validate import validate
    from experiments.train import compose

    with pytest.raises(ValueError, match=r"impl='mine' is unknown: use one of core, ddpgfd, gail.*"
                                         r"@caher.algos.register\('mine'\) in plugins"):
        validate(compose(["algo=td3_her", "impl=mine"]))
    with pytest.raises(ValueError, match="plugins: cannot import 'no_such_module_here'"):
        validate(compose(["algo=td3_her", "plugins=[no_such_module_here]"]))
