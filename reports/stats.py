"""Statistics over seeds, as pure functions of numpy arrays (numpy, pandas and SciPy only: no torch, no MLflow).

Per-seed quantities first, then aggregates across seeds:

- per seed (one run): best raw success, final success (mean of the last ``final_window`` epochs), area under
  the raw curve (mean success over the epochs), env steps and epochs to a success threshold;
- across seeds: the mean below ``iqm_from`` seeds, the interquartile mean (rliable's IQM, 25 % trimmed) from
  that many up; tables show it with the range over seeds;
- a difference of two groups: Welch's t interval of the difference of means (``scipy.stats.ttest_ind`` with
  ``equal_var=False``), Yuen's trimmed t (the same with ``trim=0.25``) for the difference of IQMs. Their
  coverage at 3 and 5 seeds a side is simulated in tests/test_stats.py; a percentile bootstrap over 3 seeds
  covers about 81 % for a nominal 95 %, which is why it is not used.

The paper's smoothed curve (eq. 20) is kept for the paper-comparable "best performance" column: eq. 20
gives no start value, so the default is the bias-corrected form, ``s_t = beta s_{t-1} + (1 - beta) x_t``
from ``s_0 = 0`` divided by ``1 - beta^t`` (as Adam's moments), in which no epoch carries more weight than
the data give it; the form anchored at the first value (``S'_1 = S_1``, what the trainer logs as
``eval/success_rate_ema``) is an option."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from enum import Enum

import numpy as np
import pandas as pd
from scipy import stats

from caher.identity import reading_column, reading_parts  # plain data
from caher.smoothing import ema, ema_bias_corrected  # eq. 20, numpy only

EMA_FORMS = ("bias-corrected", "anchored")


@dataclass(frozen=True)
class StatsConfig:
    """What every statistic in the report uses; the CLI exposes the fields."""

    beta: float = 0.9  # EMA weight of eq. 20 (the paper's value)
    ema: str = "bias-corrected"  # or "anchored" (started at the first value, as the trainer logs it)
    threshold: float = 0.5  # success level of "env steps to threshold" (speed)
    final_window: int = 3  # final success: mean raw success over the last this many common epochs
    ci: float = 0.95  # confidence level of every interval
    iqm_from: int = 5  # aggregate across seeds: the mean below this many seeds, the IQM from it up
    verdict_seeds: int = 5  # a yes / no verdict needs at least this many seeds a side

    def __post_init__(self):
        if self.ema not in EMA_FORMS:
            raise ValueError(f"ema={self.ema!r}: use one of {', '.join(EMA_FORMS)}")


# ---- eq. 20 (caher.smoothing: ema started at the first value, as the trainer logs it; ema_bias_corrected) ----

def smooth(values, cfg: StatsConfig) -> np.ndarray:
    return (ema_bias_corrected if cfg.ema == "bias-corrected" else ema)(values, cfg.beta)


# ---- one group's curves ------------------------------------------------------------------------------------

@dataclass
class Curves:
    """One group's seeds on their common epochs: every matrix is (seeds x epochs)."""

    seeds: np.ndarray  # (seeds,)
    epochs: np.ndarray  # (epochs,) 1-based
    raw: np.ndarray  # the value per epoch (eval/success_rate, or another metric)
    smooth: np.ndarray  # eq. 20 per seed, in the configured form
    env_steps: np.ndarray
    wall_time_s: np.ndarray  # per seed (a K-seed process's wall time / K)
    per_process: np.ndarray  # (seeds,) seeds that shared the run's process (1 = alone)
    eval_episodes: float = float("nan")  # evaluation episodes per epoch (the runs' param)
    dropped: int = 0  # epochs of longer seeds cut to the common length
    # (seeds x epochs x E) every reading of the value in each epoch, in order, the epoch's end (``raw``) last,
    # and its env steps: E = 1 where the runs read once an epoch, else train.evals_per_epoch (NaN where a
    # seed has fewer); None: ``raw`` and ``env_steps`` are the readings
    readings: np.ndarray | None = None
    reading_steps: np.ndarray | None = None
    cell: str = ""  # the runs' grid cell (caher.identity.cell_key), where they share one

    @property
    def n(self) -> int:
        return len(self.seeds)

    def cut(self, e: int) -> "Curves":
        """The first ``e`` epochs."""
        r, rs = (None, None) if self.readings is None else (self.readings[:, :e], self.reading_steps[:, :e])
        return Curves(self.seeds, self.epochs[:e], self.raw[:, :e], self.smooth[:, :e], self.env_steps[:, :e],
                      self.wall_time_s[:, :e], self.per_process, self.eval_episodes, self.dropped, r, rs, self.cell)

    def all_readings(self) -> tuple[np.ndarray, np.ndarray]:
        """(seeds x epochs x E) the readings and their env steps (E = 1: the epochs' own)."""
        if self.readings is None:
            return self.raw[..., None], self.env_steps[..., None]
        return self.readings, self.reading_steps


def seeds_per_process(df: pd.DataFrame) -> pd.Series:
    """How many seeds each row's process trained (runs logged before the column existed: one)."""
    k = df["seeds_per_process"] if "seeds_per_process" in df else pd.Series(1.0, index=df.index)
    return k.where(k >= 1, 1.0).fillna(1.0)


def seed_wall_time_s(df: pd.DataFrame) -> pd.Series:
    """Each row's wall time per seed: ``wall_time_s`` over the run's ``seeds_per_process``. A seed of a K-seed
    job (caher.stacked) logs the job's clock, the time of K seeds' work on the job's cores; its share is the
    job's time / K. That share is not the time of a run alone (docs/stacked.md), so every minute the report
    shows says how its run ran."""
    return df["wall_time_s"] / seeds_per_process(df)


def curves(df: pd.DataFrame, cfg: StatsConfig, value: str = "success") -> Curves | None:
    """Seeds of one group (rows of the tidy table) on a common epoch grid: 1..E with E the shortest seed's
    length, so that every statistic averages the same epochs (as openrlbenchmark's rlops trims)."""
    df = df[np.isfinite(df[value])]
    if df.empty:
        return None
    df = df.assign(wall_time_s=seed_wall_time_s(df), seeds_per_process=seeds_per_process(df))
    # train.evals_per_epoch > 1: the readings between an epoch's cycles (the tidy table's success_mid<i>, env_steps_mid<i>)
    parts = [i for i in reading_parts(df.columns) if df[reading_column(i, "success")].notna().any()] \
        if value == "success" else []
    mids = [c for i in parts for c in (reading_column(i, "success"), reading_column(i, "env_steps")) if c in df]
    piv = {c: df.pivot_table(index="seed", columns="epoch", values=c, aggfunc="mean")
           for c in (value, "env_steps", "wall_time_s", *mids)}
    length = piv[value].notna().cumprod(axis=1).sum(axis=1)  # contiguous epochs 1..k per seed
    e = int(length.min()) if len(length) else 0
    if e == 0:
        return None
    epochs = np.arange(1, e + 1)
    seeds = piv[value].index.to_numpy()
    m = {c: p.reindex(index=seeds, columns=epochs).to_numpy(float) for c, p in piv.items()}
    k = df.groupby("seed")["seeds_per_process"].max().reindex(seeds).to_numpy(float)
    n_eval = df["eval_episodes"].dropna() if "eval_episodes" in df else pd.Series(dtype=float)
    readings = reading_steps = None
    if parts:  # each epoch's readings in order, its end last
        lacking = np.full((len(seeds), e), np.nan)
        readings = np.stack([m[reading_column(i, "success")] for i in parts] + [m[value]], axis=-1)
        reading_steps = np.stack([m.get(reading_column(i, "env_steps"), lacking) for i in parts] + [m["env_steps"]],
                                 axis=-1)
    return Curves(seeds=seeds, epochs=epochs, raw=m[value], smooth=np.stack([smooth(r, cfg) for r in m[value]]),
                  env_steps=m["env_steps"], wall_time_s=m["wall_time_s"], per_process=k,
                  eval_episodes=float(n_eval.mode().iloc[0]) if len(n_eval) else float("nan"),
                  dropped=int((length - e).sum()), readings=readings, reading_steps=reading_steps,
                  cell=str(df["cell"].iloc[0]) if "cell" in df and df["cell"].nunique() == 1 else "")


def common(*cs: Curves) -> list[Curves]:
    """The groups cut to their shortest common epoch range, so that they compare like with like."""
    e = min(len(c.epochs) for c in cs)
    return [c.cut(e) for c in cs]


# ---- per-seed quantities -----------------------------------------------------------------------------------

def best_raw(raw: np.ndarray) -> np.ndarray:
    """(seeds,) each seed's best raw value over its epochs."""
    return raw.max(axis=-1)


def final(raw: np.ndarray, window: int) -> np.ndarray:
    """(seeds,) each seed's mean over its last ``window`` epochs."""
    return raw[..., -min(window, raw.shape[-1]):].mean(axis=-1)


def auc(raw: np.ndarray) -> np.ndarray:
    """(seeds,) area under each seed's raw curve per epoch (its mean over the epochs): level and speed at once."""
    return raw.mean(axis=-1)


def first_reach(raw: np.ndarray, threshold: float) -> np.ndarray:
    """(seeds,) index of each seed's first epoch at or above ``threshold``; -1 where it never gets there."""
    hit = raw >= threshold
    return np.where(hit.any(axis=-1), hit.argmax(axis=-1), -1)


def at_index(x: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """(seeds,) ``x[s, idx[s]]``, NaN where ``idx`` is -1."""
    rows = np.arange(len(idx))
    return np.where(idx >= 0, x[rows, np.maximum(idx, 0)], np.nan)


def crossing(values: np.ndarray, steps: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(seeds x readings) in time order -> (steps_to, steps_before, index): the env steps of each seed's first
    reading at or above ``threshold`` (NaN where none is), those of the finite reading before it (0 where it is
    the first), and its index (-1 where none). Success is only read at readings, so the seed crossed somewhere
    after ``steps_before`` and by ``steps_to``. A seed that never reads ``threshold`` crosses, if ever, after its
    last reading: its ``steps_before`` is that reading's env steps. NaN readings (a reading a seed lacks) are
    skipped."""
    hit = first_reach(values, threshold)
    before = np.zeros(len(hit))
    for s, h in enumerate(hit):
        earlier = np.flatnonzero(np.isfinite(values[s, :h if h >= 0 else values.shape[1]]))
        before[s] = steps[s, earlier[-1]] if h != 0 and len(earlier) else 0.0
    return at_index(steps, hit), before, hit


def per_seed(c: Curves, cfg: StatsConfig) -> pd.DataFrame:
    """One row per seed: best raw, final, AUC (of the epochs' readings), and env steps, epochs and minutes (per
    seed) to ``threshold`` from every reading (``crossing``; NaN where the seed never reaches it), the epoch and
    minutes those of the epoch that holds the reading. Read once an epoch, a seed crossed ``threshold`` somewhere
    in the epoch's env steps; ``train.evals_per_epoch`` E reads it E times as finely."""
    r, rs = c.all_readings()
    e = r.shape[-1]
    steps_to, steps_before, hit = crossing(r.reshape(len(r), -1), rs.reshape(len(r), -1), cfg.threshold)
    epoch = np.where(hit >= 0, hit // e, -1)
    return pd.DataFrame({
        "seed": c.seeds,
        "best_raw": best_raw(c.raw),
        "final": final(c.raw, cfg.final_window),
        "auc": auc(c.raw),
        "steps_to": steps_to,
        "steps_before": steps_before,
        "epochs_to": np.where(epoch >= 0, epoch + 1, np.nan),
        "minutes_to": at_index(c.wall_time_s, epoch) / 60.0,
        "per_process": c.per_process,
    })


def best_smoothed(c: Curves) -> float:
    """The paper's best performance: the maximum over epochs of the seed-mean smoothed curve."""
    return float(c.smooth.mean(axis=0).max())


def plateau_slope(c: Curves, cfg: StatsConfig, last: int = 5) -> tuple[float, float, float]:
    """(aggregate, lo, hi) over seeds of each seed's least-squares slope of raw success per epoch over its last
    ``last`` epochs (:func:`interval`): "at plateau" as a measured statement, an interval
    around 0 rather than a curve that looks flat."""
    e = min(last, c.raw.shape[1])
    if e < 2:
        nan = float("nan")
        return nan, nan, nan
    x = np.arange(e, dtype=float) - (e - 1) / 2
    slopes = (c.raw[:, -e:] * x).sum(axis=1) / (x * x).sum()
    return interval(slopes, cfg)


def still_rising(c: Curves) -> bool:
    """The seed-mean smoothed curve peaks at its last epoch: its best is a lower bound of the level the runs
    would reach, not a plateau."""
    m = c.smooth.mean(axis=0)
    return len(m) > 1 and bool(m[-1] >= m.max())


# ---- across seeds ------------------------------------------------------------------------------------------

def aggregate_name(n: int, cfg: StatsConfig) -> str:
    return "IQM" if n >= cfg.iqm_from else "mean"


def _trim(n: int, cfg: StatsConfig) -> float:
    return 0.25 if n >= cfg.iqm_from else 0.0


def aggregate(x, cfg: StatsConfig) -> float:
    """The mean over seeds below ``iqm_from`` seeds (a 25 % trimmed mean cuts nothing from 3 values), the
    interquartile mean (25 % trimmed, rliable's IQM) from ``iqm_from`` up."""
    x = np.asarray(x, float)
    if len(x) == 0:
        return float("nan")
    return float(stats.trim_mean(x, _trim(len(x), cfg)))


def seed_range(x) -> tuple[float, float]:
    x = np.asarray(x, float)
    return (float(np.min(x)), float(np.max(x))) if len(x) else (float("nan"), float("nan"))


def interval(x, cfg: StatsConfig) -> tuple[float, float, float]:
    """(aggregate, lo, hi) for one group of per-seed values (a continuous quantity such as the object's jerk, or
    paired differences such as final − floor): Student's t interval of the mean below ``iqm_from`` seeds, the
    Tukey-McLaughlin trimmed t interval of the IQM (``scipy.stats.mstats.trimmed_mean_ci``) from it up, Student's
    on the raw values where the trimmed values tie but the raw ones do not. NaN interval with one seed; a point
    only where every value is the same."""
    x = np.asarray(x, float)
    p = aggregate(x, cfg)
    if len(x) < 2:
        return p, float("nan"), float("nan")
    if np.ptp(x) == 0:
        return p, p, p
    trim = _trim(len(x), cfg)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if trim > 0 and _spread(x, trim):
            lo, hi = stats.mstats.trimmed_mean_ci(x, limits=(trim, trim), alpha=1 - cfg.ci)
        else:
            ci = stats.ttest_1samp(x, 0.0).confidence_interval(cfg.ci)
            lo, hi = ci.low, ci.high
    return p, float(lo), float(hi)


def _spread(a: np.ndarray, trim: float) -> np.ndarray:
    """(leading axes) True where the trimmed test has a spread to divide by: the winsorized values (the order
    statistics g+1 .. n-g, each end replaced by its neighbour, Yuen 1974) are not all equal."""
    n = a.shape[-1]
    g = int(np.floor(trim * n))
    s = np.sort(a, axis=-1)
    return s[..., n - g - 1] > s[..., g]


def _tests(x: np.ndarray, y: np.ndarray, trim: float, alternative: str = "two-sided"):
    """The two-sample test behind every interval and p-value, per comparison (the last axis the seeds):
    Yuen's trimmed t (``trim`` > 0, Welch's t at 0); Welch's t on the raw values where a side's winsorized values
    are all equal but some raw value differs (ties at the ceiling: a trimmed test would count that side's spread
    as none, and with both sides so collapse its interval to a point, though the groups overlap); 'none' where
    neither side's values vary at all. Returns (result or None per comparison as arrays, method used: 'yuen' | 'welch' |
    'none')."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yuen = stats.ttest_ind(x, y, axis=-1, equal_var=False, trim=trim, alternative=alternative)
        raw = stats.ttest_ind(x, y, axis=-1, equal_var=False, alternative=alternative)
    with np.errstate(invalid="ignore"):
        sx, sy = _spread(x, trim), _spread(y, trim)
        vx, vy = np.ptp(x, axis=-1) > 0, np.ptp(y, axis=-1) > 0
    finite = np.isfinite(x).all(axis=-1) & np.isfinite(y).all(axis=-1)
    # a side whose trimmed values tie while its raw values differ would have its spread counted as none: Welch
    # on the raw values there, where they are finite (an infinite value, a censored crossing, has no mean)
    tied = (~sx & vx) | (~sy & vy)
    method = np.where(tied & finite, "welch", np.where(sx | sy, "yuen", "none"))
    return yuen, raw, method


def difference(x, y, cfg: StatsConfig):
    """(point, lo, hi) of aggregate(x) - aggregate(y), the two groups' seeds independent (the last axis; leading
    axes are separate comparisons): Welch's t interval of the difference of means below ``iqm_from`` seeds a
    side, Yuen's (Welch's on 25 %-trimmed means, scipy's ``trim=0.25``) from it up. Where a side's winsorized
    values are all equal (ties, e.g. best success at the ceiling) but its raw values are not, Welch's interval on
    the raw values; only where neither side varies at all is the interval the point. Infinite values (a
    crossing before the first reading at -inf, one after the last at +inf) are allowed where the trimming
    removes them: Yuen's statistic depends on the order statistics g+1 .. n-g only, so up to g = ⌊n/4⌋ such
    seeds a side give the same interval as their true values would; more give an infinite end. NaN interval
    when a side has one seed."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    both = min(x.shape[-1], y.shape[-1])
    trim = _trim(both, cfg)
    if both == 0:
        nan = float("nan")
        return nan, nan, nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        point = stats.trim_mean(x, trim, axis=-1) - stats.trim_mean(y, trim, axis=-1)
    if both < 2:
        nan = np.full(np.shape(point), np.nan)
        return _out(point), _out(nan), _out(nan)
    yuen, raw, method = _tests(x, y, trim)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ci_y, ci_r = yuen.confidence_interval(cfg.ci), raw.confidence_interval(cfg.ci)
    lo = np.where(method == "yuen", ci_y.low, np.where(method == "welch", ci_r.low, point))
    hi = np.where(method == "yuen", ci_y.high, np.where(method == "welch", ci_r.high, point))
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    # an infinite value the trimming leaves: the end it pushes is open, the other one unknown (NaN)
    x_neg, x_pos = np.isneginf(x).any(axis=-1), np.isposinf(x).any(axis=-1)
    y_neg, y_pos = np.isneginf(y).any(axis=-1), np.isposinf(y).any(axis=-1)
    lo = np.where(np.isfinite(lo), lo, np.where(x_neg | y_pos, -np.inf, np.where(x_pos | y_neg, np.nan, lo)))
    hi = np.where(np.isfinite(hi), hi, np.where(x_pos | y_neg, np.inf, np.where(x_neg | y_pos, np.nan, hi)))
    return _out(point), _out(lo), _out(hi)


def p_beyond(x, y, shift: float, side: str, cfg: StatsConfig) -> float:
    """One-sided p-value, by the same test as :func:`difference`, that aggregate(x) - aggregate(y) lies beyond
    ``shift``: ``side`` "below" (H0: d ≥ shift) or "above" (H0: d ≤ shift). A 95 % interval's end lies beyond
    ``shift`` exactly when this is below 0.025, so multiple parts can be corrected (Holm) on it. 1 where it cannot
    be computed (one seed a side, an infinite value the trimming leaves)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = min(x.shape[-1], y.shape[-1])
    if n < 2:
        return 1.0
    alt = "less" if side == "below" else "greater"
    trim = _trim(n, cfg)
    yuen, raw, method = _tests(x - shift, y, trim, alt)
    if method == "none":  # neither side varies: the difference is known exactly
        d = float(np.mean(x) - shift - np.mean(y))
        return 0.0 if (d < 0 if side == "below" else d > 0) else 1.0
    p = float((yuen if method == "yuen" else raw).pvalue)
    return p if np.isfinite(p) else 1.0


def read_log_ratio(a_to, a_before, b_to, b_before, cfg: StatsConfig) -> tuple[float, float, float]:
    """(point, lo, hi) of log(a) − log(b) for env steps to a threshold that each seed crossed somewhere in
    (before, to], as an evaluation every so many steps reads it: the point from the readings (``to``), the
    interval widened by that resolution, from the lower bound of :func:`difference` with a's seeds at the
    start of their spans and b's at the end to its upper bound with a's at the end and b's at the start. So
    two groups whose seeds all read the same two values, 15 k against 20 k, get an interval as wide as the
    readings allow, not a point. A seed that may have crossed before the first reading (``before`` 0) sits at
    log 0 = -inf, one that never reached the threshold (``to`` NaN) crossed, if ever, after ``before`` (its last
    reading, :func:`crossing`) and sits at +inf: from 5 seeds a side the trimmed test removes up to ⌊n/4⌋ of them
    a side exactly (their order is known), so more seeds never leave a bound less reachable; where they are not
    trimmed away the end they reach is unbounded (and the point NaN)."""
    la_to, la_b, lb_to, lb_b = _log_steps(a_to, a_before, b_to, b_before)
    point = difference(la_to, lb_to, cfg)[0]
    lo = difference(la_b, lb_to, cfg)[1]
    hi = difference(la_to, lb_b, cfg)[2]
    point = point if np.isfinite(point) else np.nan
    return float(point), float(lo), float(hi)


def log_ratio_p(a_to, a_before, b_to, b_before, shift: float, side: str, cfg: StatsConfig) -> float:
    """:func:`p_beyond` for :func:`read_log_ratio`'s ends: "below" from (a to, b before), the pairing of its
    upper end; "above" from (a before, b to), that of its lower end."""
    la_to, la_b, lb_to, lb_b = _log_steps(a_to, a_before, b_to, b_before)
    return p_beyond(la_to, lb_b, shift, side, cfg) if side == "below" else p_beyond(la_b, lb_to, shift, side, cfg)


def _log_steps(*steps) -> list[np.ndarray]:
    """Log env steps as :func:`read_log_ratio` reads them: NaN (never reached) as +inf, 0 as -inf."""
    arrays = [np.asarray(v, float) for v in steps]
    with np.errstate(divide="ignore"):
        return [np.log(np.where(np.isnan(v), np.inf, v)) for v in arrays]


def _out(a):
    return float(a) if np.ndim(a) == 0 else a


def difference_method(n_a: int, n_b: int, cfg: StatsConfig) -> str:
    return "Yuen's trimmed t" if min(n_a, n_b) >= cfg.iqm_from else "Welch's t"


def seed_band(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-epoch range (min, max) over the seeds of a (seeds x epochs) matrix: the figures' bands. NaN with one
    seed. A range, not an interval: with 3 seeds no per-epoch interval of a success rate keeps its coverage."""
    if len(x) < 2:
        nan = np.full(x.shape[1], np.nan)
        return nan, nan
    return np.nanmin(x, axis=0), np.nanmax(x, axis=0)


# ---- verdicts ----------------------------------------------------------------------------------------------

class Answer(str, Enum):
    """What a comparison or a claim says: a value, rendered to text only at the end (reports.claims)."""

    YES = "yes"
    NO = "no"
    UNSURE = "cannot tell"
    TOO_FEW = "too few seeds"  # below StatsConfig.verdict_seeds a side
    NOT_REACHED = "not reached"  # a speed whose seeds fell short of the threshold, and the readings settle nothing
    NO_RUNS = "no runs"
    NO_TABLE = "no trajectory table"


YES, NO, UNSURE = Answer.YES, Answer.NO, Answer.UNSURE


def read_interval(lo: float, hi: float, threshold: float, kind: str) -> Answer:
    """A difference's interval against a threshold. ``greater``: yes when all of it lies above ``threshold``,
    no when all of it lies below. ``within``: yes when all of it lies inside (-threshold, threshold), no when
    all of it lies outside on one side. Otherwise it cannot tell."""
    if kind == "greater":
        return YES if lo > threshold else NO if hi < threshold else UNSURE
    if kind == "within":
        return YES if -threshold < lo and hi < threshold else NO if lo > threshold or hi < -threshold else UNSURE
    raise ValueError(f"kind={kind!r}: greater or within")


def judge(lo: float, hi: float, threshold: float, kind: str, n_a: int, n_b: int, cfg: StatsConfig) -> Answer:
    """yes / no / cannot tell from the interval, once both sides have ``verdict_seeds`` seeds; else too few."""
    n = min(n_a, n_b)
    if n < cfg.verdict_seeds or np.isnan(lo) or np.isnan(hi):  # an infinite end is an open interval, still read
        return Answer.TOO_FEW
    return read_interval(lo, hi, threshold, kind)


def holm(p: list[float], alpha: float) -> list[bool]:
    """Holm's step-down rejections of ``p`` at family-wise level ``alpha`` (Holm 1979): the k-th smallest p is
    compared with alpha / (m - k + 1), stopping at the first that fails."""
    order = sorted(range(len(p)), key=lambda i: p[i])
    out = [False] * len(p)
    for k, i in enumerate(order):
        if not p[i] < alpha / (len(p) - k):
            break
        out[i] = True
    return out
