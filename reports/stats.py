"""Statistics over seeds: smoothed curves (eq. 20), best performance and learning time as the paper defines
them, and, beyond the paper, interquartile means, probability of improvement and percentile-bootstrap
intervals (resampling seeds; each method's seeds separately, i.e. stratified) in the manner of rliable
(Agarwal et al. 2021), computed with scipy.stats.bootstrap."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

from caher.trainer import ema  # eq. 20, the one implementation the trainer logs with


@dataclass(frozen=True)
class StatsConfig:
    """What every statistic in the report uses; the CLI exposes the fields."""

    beta: float = 0.9  # EMA weight of eq. 20 (the paper's value)
    bias_corrected: bool = False  # also show the bias-corrected EMA (Adam-style; an option beyond the paper)
    tol: float = 0.01  # learning time: first epoch whose smoothed curve is within tol of the best
    final_window: int = 3  # final success: mean raw success over the last this many common epochs
    ci: float = 0.95  # confidence level of every interval
    reps: int = 2000  # bootstrap resamples
    seed: int = 0  # bootstrap generator seed (the same numbers from the store and from a CSV)
    margin: float = 0.02  # "A >= B" holds when A - B > -margin
    gap: float = 0.2  # "A >> B" holds when A - B > gap
    same: float = 0.05  # "no real difference": every pairwise difference within +-same


def ema_bias_corrected(values, beta: float = 0.9) -> np.ndarray:
    """Eq. 20 started at 0 and divided by ``1 - beta**t`` (as Adam's moments): an option beside
    caher.trainer.ema, which starts at the first value."""
    s, out = 0.0, []
    for t, v in enumerate(values, start=1):
        s = beta * s + (1 - beta) * float(v)
        out.append(s / (1 - beta ** t))
    return np.asarray(out)


@dataclass
class Curves:
    """One group's curves on their common epochs: every matrix is (seeds x epochs)."""

    seeds: np.ndarray  # (seeds,)
    epochs: np.ndarray  # (epochs,) 1-based
    raw: np.ndarray  # eval/success_rate
    smooth: np.ndarray  # eq. 20 per seed
    smooth_bc: np.ndarray  # bias-corrected variant
    env_steps: np.ndarray
    wall_time_s: np.ndarray
    dropped: int = 0  # epochs of longer seeds cut to the common length

    @property
    def n(self) -> int:
        return len(self.seeds)


def seed_wall_time_s(df: pd.DataFrame) -> pd.Series:
    """Each row's wall time per seed: ``wall_time_s`` over the run's ``seeds_per_process``. A seed of a K-seed
    job (caher.stacked) logs the job's clock, the time of K seeds' work on the job's cores; its share, the
    job's time / K, is what a run alone on those cores would compare with. Runs logged before the column
    existed count as one seed per process."""
    k = df["seeds_per_process"] if "seeds_per_process" in df else pd.Series(1.0, index=df.index)
    return df["wall_time_s"] / k.where(k >= 1, 1.0).fillna(1.0)


def curves(df: pd.DataFrame, cfg: StatsConfig, value: str = "success") -> Curves | None:
    """Seeds of one group (rows of the tidy table) on a common epoch grid: 1..E with E the shortest seed's
    length, so that every statistic averages the same epochs (as openrlbenchmark's rlops trims)."""
    df = df[np.isfinite(df[value])]
    if df.empty:
        return None
    df = df.assign(wall_time_s=seed_wall_time_s(df))
    piv = {c: df.pivot_table(index="seed", columns="epoch", values=c, aggfunc="mean")
           for c in (value, "env_steps", "wall_time_s")}
    length = piv[value].notna().cumprod(axis=1).sum(axis=1)  # contiguous epochs 1..k per seed
    e = int(length.min())
    if e == 0:
        return None
    epochs = np.arange(1, e + 1)
    m = {c: p.reindex(columns=epochs).to_numpy(float) for c, p in piv.items()}
    raw = m[value]
    return Curves(seeds=piv[value].index.to_numpy(), epochs=epochs, raw=raw,
                  smooth=np.stack([ema(r, cfg.beta) for r in raw]),
                  smooth_bc=np.stack([ema_bias_corrected(r, cfg.beta) for r in raw]),
                  env_steps=m["env_steps"], wall_time_s=m["wall_time_s"], dropped=int((length - e).sum()))


# ---- bootstrap over seeds -------------------------------------------------------------------------------

def bootstrap_ci(statistic, samples: list[np.ndarray], cfg: StatsConfig) -> tuple[float, float]:
    """Percentile interval of ``statistic(*samples)`` resampling the rows (seeds) of each sample on its own
    (stratified). ``statistic`` takes arrays with a leading resample axis, (B, seeds, ...). NaN when a
    sample has fewer than two seeds."""
    if any(len(s) < 2 for s in samples):
        return float("nan"), float("nan")

    def stat(*idx, axis=-1):
        batched = [np.atleast_2d(i).astype(int) for i in idx]
        out = statistic(*[s[i] for s, i in zip(samples, batched)])
        return out if np.ndim(idx[0]) > 1 else out[0]

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = stats.bootstrap(tuple(np.arange(len(s), dtype=float) for s in samples), stat, vectorized=True, paired=False,
                              method="percentile", confidence_level=cfg.ci, n_resamples=cfg.reps,
                              rng=np.random.default_rng(cfg.seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def mean_band(x: np.ndarray, cfg: StatsConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per-epoch 95 % bootstrap interval of the seed mean of ``x`` (seeds x epochs); NaN with one seed."""
    if len(x) < 2:
        nan = np.full(x.shape[1], np.nan)
        return nan, nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = stats.bootstrap((x,), np.mean, axis=0, vectorized=True, method="percentile", confidence_level=cfg.ci,
                              n_resamples=cfg.reps, rng=np.random.default_rng(cfg.seed))
    lo, hi = np.asarray(res.confidence_interval.low), np.asarray(res.confidence_interval.high)
    flat = np.ptp(x, axis=0) == 0  # all seeds equal: the interval is the point
    return np.where(flat, x[0], lo), np.where(flat, x[0], hi)


def best_of(smooth: np.ndarray) -> np.ndarray:
    """Best performance of (B, seeds, epochs) smoothed curves: max over epochs of the seed mean."""
    return smooth.mean(axis=-2).max(axis=-1)


def auc_of(smooth: np.ndarray) -> np.ndarray:
    """Mean over epochs of the seed-mean smoothed curve (area under it, per epoch): speed and level."""
    return smooth.mean(axis=(-2, -1))


def iqm(x: np.ndarray) -> np.ndarray:
    """Interquartile mean over the last axis (rliable's IQM: 25 % trimmed mean)."""
    return stats.trim_mean(x, 0.25, axis=-1)


def prob_improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) + P(X = Y) / 2 over all seed pairs (rliable's probability of improvement, one task)."""
    gt = (x[..., :, None] > y[..., None, :]).mean(axis=(-2, -1))
    eq = (x[..., :, None] == y[..., None, :]).mean(axis=(-2, -1))
    return gt + 0.5 * eq


def final_scores(c: Curves, cfg: StatsConfig) -> np.ndarray:
    """(seeds,) mean raw success over the last ``final_window`` common epochs."""
    return c.raw[:, -min(cfg.final_window, c.raw.shape[1]):].mean(axis=1)


def summary(c: Curves, cfg: StatsConfig) -> dict:
    """The paper's two numbers and ours for one group of seeds."""
    mean = c.smooth.mean(axis=0)
    best = float(mean.max())
    at = int(np.argmax(mean >= best - cfg.tol))  # first epoch within tol of the best
    fin = final_scores(c, cfg)
    lo, hi = bootstrap_ci(lambda s: best_of(s), [c.smooth], cfg)
    flo, fhi = bootstrap_ci(lambda f: iqm(f), [fin], cfg)
    out = {
        "seeds": c.n, "epochs": int(c.epochs[-1]),
        "best_ema": best, "best_ema_lo": lo, "best_ema_hi": hi,
        "best_raw": float(c.raw.mean(axis=0).max()),
        "best_epoch": int(c.epochs[at]),
        "time_min": float(np.nanmean(c.wall_time_s[:, at]) / 60.0),
        "time_steps": float(np.nanmean(c.env_steps[:, at])),
        "final_iqm": float(iqm(fin)), "final_iqm_lo": flo, "final_iqm_hi": fhi,
        "auc": float(auc_of(c.smooth)),
    }
    if cfg.bias_corrected:
        out["best_ema_bc"] = float(c.smooth_bc.mean(axis=0).max())
    return out


def improvement(ours: Curves, other: Curves, cfg: StatsConfig) -> tuple[float, float, float]:
    """P(ours > other) on final success, with its stratified-bootstrap interval."""
    a, b = final_scores(ours, cfg), final_scores(other, cfg)
    lo, hi = bootstrap_ci(prob_improvement, [a, b], cfg)
    return float(prob_improvement(a, b)), lo, hi


# ---- the paper's qualitative claims ---------------------------------------------------------------------

YES, NO, UNSURE = "yes", "no", "not enough seeds to tell"


def verdict(lo: float, hi: float, threshold: float) -> str:
    """Whether a difference exceeds ``threshold``, read from its interval: yes when all of it lies above,
    no when all of it lies below, else (or with no interval) it cannot be told."""
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return UNSURE
    if lo > threshold:
        return YES
    if hi < threshold:
        return NO
    return UNSURE


def difference_ci(a: Curves, b: Curves, cfg: StatsConfig, of=best_of, use: str = "smooth") -> tuple[float, float, float]:
    """(point, lo, hi) of ``of(a) - of(b)`` on the groups' ``use`` curves (smooth or raw), with the two
    groups' seeds resampled separately."""
    x, y = getattr(a, use), getattr(b, use)
    point = float(of(x[None])[0] - of(y[None])[0])
    lo, hi = bootstrap_ci(lambda u, v: of(u) - of(v), [x, y], cfg)
    return point, lo, hi


def common(*cs: Curves) -> list[Curves]:
    """The groups cut to their shortest common epoch range, so that their maxima compare like with like."""
    e = min(len(c.epochs) for c in cs)
    return [Curves(c.seeds, c.epochs[:e], c.raw[:, :e], c.smooth[:, :e], c.smooth_bc[:, :e], c.env_steps[:, :e],
                   c.wall_time_s[:, :e], c.dropped) for c in cs]
