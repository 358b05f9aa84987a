"""Every profile fits the typed schema and uses td3_caher's update rate, or says why not (experiments.profiles)."""

from pathlib import Path

import pytest

from experiments import profiles

pytestmark = pytest.mark.fast
ROOT = Path(__file__).resolve().parents[1]
FOLDERS = (ROOT / "experiments" / "sweeps" / "profiles", ROOT / "experiments" / "presets_screen" / "profiles")
ALL = sorted(p for f in FOLDERS for p in f.glob("*.yaml"))


@pytest.mark.parametrize("path", ALL, ids=[p.stem for p in ALL])
def test_every_profile_uses_the_presets_update_rate_or_says_why(path):
    p = profiles.load(path)
    assert p.rate_problem() is None, f"{path.name}: {p.rate_problem()}"
    if profiles.RATE_KEY in p.departs:
        assert p.updates_per_cycle() != profiles.UPDATES_PER_CYCLE, f"{path.name} departs but uses the preset's rate"


def test_the_paper_profile_uses_the_chosen_rate():
    assert profiles.load(FOLDERS[0] / "paper.yaml").updates_per_cycle() == profiles.UPDATES_PER_CYCLE


def test_a_typo_or_an_undeclared_rate_is_refused():
    with pytest.raises(profiles.ProfileError, match="did you mean 'epochs'"):
        profiles.from_dict({"seeds": [0], "epoch": {"push": 1}, "eval_episodes": 2})
    p = profiles.from_dict({"seeds": [0], "epochs": {"push": 1}, "eval_episodes": 2, "overrides": ["train.updates_per_cycle=100"]})
    assert "departs" in p.rate_problem()
