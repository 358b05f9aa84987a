"""The screen presets of experiments/presets_screen (td3_caher's follow-ups, DDPGfD's screen, gail_fair,
ddpg_her_workers19): each differs from its base preset in the keys it names and nothing else, each screen plans
under its profile, and the committed verdicts runs of every baseline keep their config digests (the new GAIL
settings live in ``extra`` at defaults that leave a run's config as it was)."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import pytest

from caher.identity import comparable, config_digest
from experiments import plan
from experiments.train import compose

ROOT = Path(__file__).resolve().parents[1]
SCREEN = ROOT / "experiments" / "presets_screen"
SEARCH = f"hydra.searchpath=[file://{SCREEN}]"
COMMITTED = ROOT / "reports" / "results" / "verdicts"
BASELINES = ("ddpg", "ddpg_her", "ddpgfd", "gail")


def changed(algo: str, base: str) -> dict[str, object]:
    """``{section.key: value}`` where preset ``algo`` differs from preset ``base`` (``algo`` itself left out)."""
    a, b = (comparable(compose([SEARCH, f"algo={x}"])) for x in (algo, base))
    out = {}
    for sec in a:
        if isinstance(a[sec], dict):
            keys = set(a[sec]) | set(b[sec])
            out.update({f"{sec}.{k}": a[sec].get(k) for k in keys if a[sec].get(k) != b[sec].get(k)})
        elif sec != "algo" and a[sec] != b[sec]:
            out[sec] = a[sec]
    return out


@pytest.mark.parametrize("algo, want", [
    ("ddpgfd_tau005", {"agent.tau": 0.005, "agent.random_eps": 0.3}),
    ("ddpgfd_cycle", {"agent.target_update": "cycle", "agent.random_eps": 0.3}),  # tau 0.05 is the preset's
    ("ddpgfd_eps0", {}),
])
def test_each_ddpgfd_screen_preset_changes_its_one_setting_of_the_preset_as_screened(algo, want):
    """The screen ran on ddpgfd with the HER code's random_eps 0.3, which the two losers pin; its winner, random_eps
    0, is the preset now, so ddpgfd_eps0 differs from ddpgfd in its name only."""
    assert changed(algo, "ddpgfd") == want


@pytest.mark.parametrize("algo, want", [
    ("td3_caher_u40", {"train.updates_per_cycle": 40, "agent.random_eps": 0.0}),
    ("td3_caher_u40_per_part", {"train.updates_per_cycle": 40, "caher.ranking": "per_part", "agent.random_eps": 0.0}),
    ("td3_caher_u40_eps03", {"train.updates_per_cycle": 40}),
])
def test_each_td3_caher_screen_preset_on_the_kept_base_changes_its_one_setting(algo, want):
    """The 5-seed screen's follow-ups change one setting of the base it kept (td3_caher at 40 updates a cycle with
    random_eps 0, which they pin); its winner, random_eps 0.3, is the preset now, so td3_caher_u40_eps03 differs
    from td3_caher only in the update rate, 40, which every profile runs td3_caher at."""
    assert changed(algo, "td3_caher") == want


def test_ddpg_her_workers19_is_ddpg_her_with_19_workers_episodes_batch_and_buffer():
    """The HER code's DEFAULT_PARAMS per worker (rollout_batch_size 2, batch_size 256, buffer_size 1e6) times 19,
    n_batches 40 steps a cycle, and its epoch of 50 cycles."""
    n = 19
    assert changed("ddpg_her_workers19", "ddpg_her") == {
        "agent.batch_size": n * 256, "replay.capacity": n * 1_000_000, "train.n_envs": n * 2,
        "train.episodes_per_epoch": 50 * n * 2, "train.updates_per_cycle": 40}
    from caher.schedule import cycle_sizes

    cfg = compose([SEARCH, "algo=ddpg_her_workers19"])
    assert cycle_sizes(cfg.train) == [n * 2] * 50


def test_gail_fair_changes_only_gail_settings():
    assert changed("gail_fair", "gail") == {"extra.disc_steps": 2, "extra.value_after_kl_stop": True,
                                            "extra.bc_steps": 10000, "extra.bc_coef": 1.0}


def committed_digests(folder: Path = COMMITTED) -> dict[tuple[str, int], str]:
    out = {}
    for f in sorted(folder.glob("*/runs.csv")) + sorted(folder.glob("runs.csv")):
        with f.open() as fh:
            for row in csv.DictReader(fh):
                out[(row["cell"], int(row["seed"]))] = row["config_digest"]
    return out


def test_the_committed_baseline_runs_keep_their_config_digests(tmp_path):
    """Every committed verdicts run of ddpg, ddpg_her, DDPGfD and GAIL is, composed today, the run it was."""
    want = committed_digests()
    runs = [r for r in plan.plan_runs(["table1", "table2"], "verdicts", tmp_path) if r.algo in BASELINES]
    checked = 0
    for r in runs:
        if (r.cell, r.seed) in want:
            assert config_digest(r.config()) == want[(r.cell, r.seed)], r.key
            checked += 1
    assert checked >= 5 * 10, checked  # both tables' baseline cells, 5 seeds each


def test_the_td3_caher_runs_trained_again_are_todays_preset_and_the_committed_ones_are_not(tmp_path):
    """reports/results/verdicts-td3_caher holds Tables 1-2's td3_caher cells trained under today's preset: each
    composes, today, to the run it was; the same cells' runs in reports/results/verdicts (random_eps 0) do not."""
    again = committed_digests(ROOT / "reports" / "results" / "verdicts-td3_caher")
    old = committed_digests()
    runs = [r for r in plan.plan_runs(["table1", "table2"], "verdicts", tmp_path) if r.algo == "td3_caher"]
    assert len(runs) == 4 * 5
    for r in runs:
        digest = config_digest(r.config())
        assert again[(r.cell, r.seed)] == digest, r.key
        assert old[(r.cell, r.seed)] != digest, r.key


@pytest.fixture
def screen_dir(monkeypatch):
    monkeypatch.setattr(plan, "HERE", SCREEN)


def test_the_ddpgfd_screen_plans_its_four_cells_and_counts_its_committed_runs(screen_dir, tmp_path):
    """The three screened cells are, composed today, the runs committed in reports/results/ddpgfd_screen; its ddpgfd
    cell is today's preset (the committed Table 2 cell), no longer the one screened beside them."""
    runs = plan.plan_runs(["ddpgfd_screen"], "verdicts", tmp_path)
    cells = sorted({r.cell for r in runs})
    assert cells == sorted(f"{a}/pick_and_place/low/n2000/r1:1/l0"
                           for a in ("ddpgfd", "ddpgfd_tau005", "ddpgfd_cycle", "ddpgfd_eps0"))
    assert len(runs) == 20 and {r.epochs for r in runs} == {15}
    screened, table2 = committed_digests(ROOT / "reports" / "results" / "ddpgfd_screen"), committed_digests()
    assert len(screened) == 20
    for r in runs:
        digest = config_digest(r.config())
        if r.algo == "ddpgfd":
            assert digest == table2[(r.cell, r.seed)] != screened[(r.cell, r.seed)], r.key
        else:
            assert digest == screened[(r.cell, r.seed)], r.key


def test_the_td3_caher_screen_counts_its_committed_runs_and_its_random_eps_cell_is_the_preset(screen_dir, tmp_path):
    """Every committed run of the 5-seed screen is, composed today, the run it was (its presets pin the random_eps 0
    base they were screened on); its random_eps 0.3 cell, the winner, composes as td3_caher does today."""
    runs = plan.plan_runs(["screen5"], "screen5", tmp_path)
    screened = committed_digests(ROOT / "reports" / "results" / "screen5")
    assert len(screened) == 30
    ran = [r for r in runs if (r.cell, r.seed) in screened]
    assert len(ran) == 30
    for r in ran:
        assert config_digest(r.config()) == screened[(r.cell, r.seed)], r.key
    winner = next(r for r in ran if r.algo == "td3_caher_u40_eps03")
    today = compose([SEARCH, "algo=td3_caher", *winner.overrides[2:], "train.updates_per_cycle=40"])  # every profile's
    today = dataclasses.replace(today, seed=winner.seed)
    assert config_digest(dataclasses.replace(today, algo=winner.algo)) == config_digest(winner.config())


def test_gail_fair_runs_to_2m_env_steps_on_push_with_3_seeds(screen_dir, tmp_path):
    runs = plan.plan_runs(["gail_fair"], "gail_fair", tmp_path)
    assert sorted(r.seed for r in runs) == [0, 1, 2] and {r.cell for r in runs} == {"gail_fair/push/high/n2000/r1:1/l0"}
    cfg = runs[0].config()
    assert cfg.train.epochs * cfg.train.episodes_per_epoch * cfg.task.max_episode_steps == 2_000_000


def test_her_workers_plans_ddpg_her_workers19_on_push(screen_dir, tmp_path):
    runs = plan.plan_runs(["her_workers"], "her_workers", tmp_path)
    assert {r.cell for r in runs} == {"ddpg_her_workers19/push/none/n0/r-/l1"} and len(runs) == 3
    cfg = runs[0].config()
    assert (cfg.train.n_envs, cfg.agent.batch_size, cfg.train.updates_per_cycle) == (38, 4864, 40)
