"""The pure schedule of a run: which env seed each training and evaluation episode gets, how an epoch splits
into collection cycles (Algorithm 1, lines 10-23) and where its readings fall, and the two per-episode statistics
logged from flags and actions. numpy only, so that reports and input checks use them without torch."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .config import TrainConfig


def rate(flags: np.ndarray) -> float:
    """Mean of 0/1 flags in float64: the float32 mean of nine 1s and one 0 is below 0.9."""
    return float(np.mean(flags, dtype=np.float64))


def action_jitter(actions: np.ndarray) -> float:
    """Mean squared difference of consecutive actions, over episodes, steps and action dims."""
    return float(np.mean(np.square(np.diff(actions, axis=1)))) if actions.shape[1] > 1 else 0.0


def train_seed(seed: int, episode: int) -> int:
    return seed * 1_000_003 + episode


def eval_seed(seed: int, epoch: int, i: int, n: int, part: int = 0) -> int:
    """The env seed of evaluation episode ``i`` of ``n``: at the epoch's end (``part`` 0), or of its reading
    ``part`` 1 .. E-1 between cycles (``train.evals_per_epoch`` E > 1), whose episodes are others."""
    if part:
        return 3_000_000_000 + seed * 100_003 + (epoch * 101 + part) * n + i
    return 2_000_000_000 + seed * 100_003 + epoch * n + i


def cycle_sizes(t: TrainConfig) -> list[int]:
    """The epoch's cycles (Algorithm 1, lines 10-23): the episodes each collects side by side, ``n_envs`` (at
    most ``episodes_per_epoch``) and the rest in the last; each cycle is followed by ``updates_per_cycle`` updates."""
    n = max(1, min(t.n_envs, t.episodes_per_epoch))
    return [min(n, t.episodes_per_epoch - done) for done in range(0, t.episodes_per_epoch, n)]


def mid_cycles(t: TrainConfig) -> dict[int, int]:
    """{cycles done: reading} for the epoch's readings between cycles (``train.evals_per_epoch`` E): reading
    i = 1 .. E-1 after the first i/E of its C cycles (rounded down); the epoch's end is the last reading."""
    c, e = len(cycle_sizes(t)), t.evals_per_epoch
    return {i * c // e: i for i in range(1, e)}
