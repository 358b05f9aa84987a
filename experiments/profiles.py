"""A sweep profile as typed data: the seeds, epochs, eval episodes and overrides of every run of a grid, and the
plan's timing constants. ``load`` refuses a key the schema does not have (with the closest one), so a typo in a
profile fails when it is read, not after hours of runs with a setting silently missing.

The update rate every profile uses is td3_caher's preset, :data:`UPDATES_PER_CYCLE`; a profile that departs from
it on purpose says so in ``departs`` ({key: why}), which tests/test_profiles.py reads."""

from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass, field
from pathlib import Path

import yaml

# Updates per cycle (L of Algorithm 1, line 15; the paper gives no value): the HER code's n_batches = 40
# (openai/baselines her/experiment/config.py). At 100 td3_caher stalled on PickAndPlace (3 seeds), at 40 it did
# not (docs/presets.md); the 5-seed screen of 20 against 40 (experiments/presets_screen/screen5.yaml) decides
# between them, and until it does the faithful choice stands.
UPDATES_PER_CYCLE = 40
RATE_KEY = "train.updates_per_cycle"


class ProfileError(ValueError):
    """A profile that does not fit the schema: one line naming the key and the fix."""


@dataclass
class Profile:
    seeds: list[int]
    epochs: dict[str, int]
    eval_episodes: int
    description: str = ""
    demo_cap: int | None = None
    seeds_per_job: int = 1
    overrides: list[str] = field(default_factory=list)
    tasks: list[str] | None = None  # only these tasks (e.g. long: Push)
    departs: dict[str, str] = field(default_factory=dict)  # {override key: why this profile departs from the preset}
    # the plan's estimate (experiments/estimate.py): seconds per epoch per algo, measured on probe_ref's CPU
    epoch_s: dict[str, float] = field(default_factory=dict)
    stacked_epoch_cost: float = 1.0
    probe_ref: dict = field(default_factory=dict)
    update_share: dict[str, float] = field(default_factory=dict)
    start_s: float = 10.0

    def override(self, key: str) -> str | None:
        """The value this profile's overrides give ``key`` (the last one wins), or None."""
        found = [o.split("=", 1)[1] for o in self.overrides if o.lstrip("+").split("=", 1)[0] == key]
        return found[-1] if found else None

    def updates_per_cycle(self) -> int | None:
        v = self.override(RATE_KEY)
        return None if v is None else int(v)

    def rate_problem(self) -> str | None:
        """Why this profile's update rate is neither the preset's nor declared a departure, or None."""
        u = self.updates_per_cycle()
        if u == UPDATES_PER_CYCLE or RATE_KEY in self.departs:
            return None
        return (f"{RATE_KEY}={u if u is not None else 'the preset default (unset)'}: use {RATE_KEY}="
                f"{UPDATES_PER_CYCLE} (experiments.profiles.UPDATES_PER_CYCLE) or say why in departs: "
                f"{{{RATE_KEY}: ...}}")


FIELDS = {f.name for f in dataclasses.fields(Profile)}


def from_dict(d: dict, where: str = "profile") -> Profile:
    unknown = [k for k in d if k not in FIELDS]
    if unknown:
        k = unknown[0]
        close = difflib.get_close_matches(k, FIELDS, 1)
        raise ProfileError(f"{where}: unknown key {k!r}" + (f": did you mean {close[0]!r}?" if close else
                                                             f"; the keys are {', '.join(sorted(FIELDS))}"))
    missing = [f for f in ("seeds", "epochs", "eval_episodes") if f not in d]
    if missing:
        raise ProfileError(f"{where}: missing {', '.join(missing)} (every profile gives seeds, epochs and eval_episodes)")
    if not isinstance(d.get("departs", {}), dict):
        raise ProfileError(f"{where}: departs must map a key to why, e.g. departs: {{{RATE_KEY}: why}}")
    return Profile(**d)


def load(path: str | Path) -> Profile:
    path = Path(path)
    return from_dict(yaml.safe_load(path.read_text()) or {}, str(path))
