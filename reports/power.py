"""How many seeds a side a claim needs: the power of the report's yes / no rule (reports.stats.read_interval on
the interval of reports.stats.difference or reports.stats.read_log_ratio) as a function of the seed count.

A claim's design is the rule (``greater`` or ``within`` a threshold θ), the true difference assumed (the
observed point), the per-seed SD on the difference's scale (for speed: log env steps to the threshold), and,
for speed, each side's width of a seed's crossing span on the log scale (success is read once every so many
env steps, so a seed's crossing is known only to lie in (before, to]; read_log_ratio widens the interval by
it). ``power`` is analytic, ``simulate_power`` draws normal per-seed values and runs the real interval and rule.

The analytic power. With n seeds a side the interval is Welch's (1947) below ``iqm_from`` seeds and Yuen's
(1974) trimmed t (25 % a side) from it up. Its ends are, with d̂ the estimate, ŝe its standard error and t the
Welch–Satterthwaite quantile (Welch 1947; Satterthwaite 1946) at ŝe's degrees of freedom,

    lo = d̂ − span_a − t·ŝe,    hi = d̂ + span_b + t·ŝe

(read_log_ratio's lower end puts a's seeds at the start of their spans, its upper end b's: on the log scale
with a common span per side that shifts the trimmed mean by the span and leaves ŝe as it is). d̂ is normal
around the effect; each side's ŝe² term is a scaled χ² (exactly so for Welch; for Yuen's winsorized variance
approximately, with the degrees of freedom that match its coefficient of variation); the probability of the
rule's answer is integrated over both sides' variance terms (so over ŝe and the random Welch–Satterthwaite
degrees of freedom) on a grid of equal-probability χ² quantiles.

Yuen's moments at n seeds: g = ⌊0.25 n⌋ trimmed from each end (scipy's ``trim=0.25``), h = n − 2g kept, the
variance term (n − 1) s_w² / (h (h − 1)) with s_w² the g-winsorized sample variance (Yuen 1974).
For a normal the trimmed mean's variance tends to σ_w²(γ) / ((1 − 2γ)² n) with γ = g / n and σ_w²(γ) the
γ-winsorized variance of N(0, σ²), σ² [(2Φ(c) − 1) − 2cφ(c) + 2γc²], c = z_{1−γ} (Tukey & McLaughlin 1963;
Wilcox, Introduction to Robust Estimation, ch. 3): ≈ 0.299 σ² at γ = 0.25, a trimmed mean's variance
≈ 1.195 σ² / n. At the small n that matters here the finite-sample moments (the trimmed mean's variance, the
variance term's mean and its coefficient of variation) are computed numerically, by a fixed-seed simulation of
standard normal samples; from ``_EXACT_UP_TO`` seeds on the asymptotic forms are used, the coefficient of
variation scaled as 1/√n from its value there.

Pure numpy / SciPy (reports.stats for the real interval, in ``simulate_power`` only)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
from scipy import stats

from .stats import StatsConfig, difference, read_interval

KINDS = ("greater", "within")
DIRECTIONS = ("yes", "no")
TRIM = 0.25  # Yuen's trimming a side, as reports.stats (scipy's ttest_ind trim=0.25)
_EXACT_UP_TO = 60  # finite-sample moments of Yuen's terms simulated up to this many seeds, asymptotic beyond
_GRID = 40  # equal-probability χ² quantiles per side in the analytic power's integral


@dataclass(frozen=True)
class Design:
    """A claim's rule and what is assumed about its data. ``threshold`` θ, ``effect`` and ``sd`` on the
    difference's scale (speed: log env steps, so the difference is the log-ratio); ``span_a`` / ``span_b``
    each side's log width of a seed's crossing span, log(to) − log(before) (0 for levels: :func:`span_at`).
    ``direction`` which answer the power is for; None: the one the effect should give (greater: effect > θ
    → yes, else no; within: effect inside (−θ, θ) → yes, else no)."""

    kind: str
    threshold: float
    effect: float
    sd: float
    span_a: float = 0.0
    span_b: float = 0.0
    alpha: float = 0.05
    direction: str | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"kind={self.kind!r}: greater or within")
        if self.direction is not None and self.direction not in DIRECTIONS:
            raise ValueError(f"direction={self.direction!r}: yes, no or None")
        if self.kind == "within" and self.threshold <= 0:
            raise ValueError("a within claim needs a threshold > 0 (the band is (-θ, θ))")
        if self.sd <= 0 or self.span_a < 0 or self.span_b < 0 or not 0 < self.alpha < 1:
            raise ValueError("sd > 0, spans >= 0, 0 < alpha < 1")

    @property
    def answer(self) -> str:
        """The answer the power is for: ``direction``, or the one the effect should give."""
        if self.direction is not None:
            return self.direction
        if self.kind == "greater":
            return "yes" if self.effect > self.threshold else "no"
        return "yes" if abs(self.effect) < self.threshold else "no"


def span_at(steps_to: float, readings_per_epoch: float, epoch_steps: float) -> float:
    """The log width of a crossing read at ``steps_to`` env steps when success is read ``readings_per_epoch``
    times an epoch of ``epoch_steps`` env steps: log(to) − log(to − epoch_steps / readings_per_epoch)."""
    gap = epoch_steps / readings_per_epoch
    if steps_to <= gap:
        return math.inf  # crossed before the first reading: the span reaches 0
    return math.log(steps_to) - math.log(steps_to - gap)


# ---- Yuen's (and Welch's) moments at n seeds ------------------------------------------------------------------

def _winsorized_variance(gamma: float) -> float:
    """σ_w²(γ) / σ² of a normal: the variance of N(0, 1) winsorized at its γ and 1 − γ quantiles
    (Tukey & McLaughlin 1963)."""
    if gamma <= 0:
        return 1.0
    c = stats.norm.ppf(1 - gamma)
    return (2 * stats.norm.cdf(c) - 1) - 2 * c * stats.norm.pdf(c) + 2 * gamma * c * c


def _trimmed(n: int) -> tuple[int, int]:
    g = int(TRIM * n)  # scipy's _ttest_trim_var_mean_len: int(trim * n)
    return g, n - 2 * g


@lru_cache(maxsize=None)
def _simulated_moments(n: int) -> tuple[float, float, float]:
    """(n Var(trimmed mean), n E[variance term], CV² of the variance term) of Yuen's statistics on n standard
    normals, by a fixed-seed simulation (deterministic)."""
    g, h = _trimmed(n)
    reps = max(20_000, 1_000_000 // n)
    x = np.sort(np.random.default_rng(1974 + n).standard_normal((reps, n)), axis=1)
    tm = x[:, g:n - g].mean(axis=1)
    w = np.clip(x, x[:, [g]], x[:, [n - g - 1]])  # g-winsorized
    term = (n - 1) * w.var(axis=1, ddof=1) / (h * (h - 1))
    return float(n * tm.var()), float(n * term.mean()), float(term.var() / term.mean() ** 2)


def moments(n: int, cfg: StatsConfig | None = None) -> tuple[float, float, float, int]:
    """Per side with n seeds of unit SD: (variance of the aggregate, mean of ŝe²'s term, the term's χ² degrees
    of freedom (2 / CV²), and the degrees of freedom the interval's Welch–Satterthwaite formula gives it:
    n − 1 for Welch, h − 1 for Yuen). Multiply the first two by σ²."""
    cfg = cfg or StatsConfig()
    if n < 2:
        raise ValueError("n >= 2 seeds a side")
    if n < cfg.iqm_from:  # Welch: the mean, s²/n, exactly σ² χ²_{n-1} / ((n - 1) n)
        return 1.0 / n, 1.0 / n, float(n - 1), n - 1
    g, h = _trimmed(n)
    if n <= _EXACT_UP_TO:
        v, e, cv2 = _simulated_moments(n)
    else:  # asymptotic (Tukey & McLaughlin 1963), CV² scaled as 1 / n from where it was simulated
        gam = g / n
        v = e = _winsorized_variance(gam) / (1 - 2 * gam) ** 2
        cv2 = _simulated_moments(_EXACT_UP_TO)[2] * _EXACT_UP_TO / n
    return v / n, e / n, 2.0 / cv2, h - 1


# ---- the analytic power ---------------------------------------------------------------------------------------

def _answer_probability(design: Design, mean: float, sd: float, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """P(the rule gives design.answer | ŝe = s, quantile t), d̂ ~ N(mean, sd²)."""
    th, a, b = design.threshold, design.span_a, design.span_b
    up = lambda x: stats.norm.sf((x - mean) / sd)  # P(d̂ > x)
    down = lambda x: stats.norm.cdf((x - mean) / sd)  # P(d̂ < x)
    w = t * s
    if design.kind == "greater":
        return up(th + a + w) if design.answer == "yes" else down(th - b - w)
    if design.answer == "yes":  # −θ < lo and hi < θ: −θ + a + w < d̂ < θ − b − w
        return np.clip(down(th - b - w) - down(-th + a + w), 0.0, 1.0)
    return up(th + a + w) + down(-th - b - w)  # lo > θ or hi < −θ (disjoint when the spans are >= 0)


@lru_cache(maxsize=1 << 16)  # a pure function of frozen values; seeds_needed searches n linearly, claim after claim
def power(design: Design, n: int, cfg: StatsConfig | None = None) -> float:
    """P(the rule, on n seeds a side, gives ``design.answer``), analytic (the module's docstring)."""
    cfg = replace(cfg or StatsConfig(), ci=1 - design.alpha)
    var, term, nu, df_side = moments(n, cfg)
    sd_hat = design.sd * math.sqrt(2 * var)
    # each side's variance term: σ² term χ²_ν / ν, on a grid of equal-probability quantiles
    q = stats.chi2.ppf((np.arange(_GRID) + 0.5) / _GRID, nu) / nu * design.sd ** 2 * term
    da, db = np.meshgrid(q, q, indexing="ij")
    s2 = da + db
    df = s2 ** 2 / (da ** 2 / df_side + db ** 2 / df_side)  # Welch–Satterthwaite (Welch 1947)
    t = stats.t.ppf(1 - design.alpha / 2, df)
    return float(_answer_probability(design, design.effect, sd_hat, np.sqrt(s2), t).mean())


def simulate_power(design: Design, n: int, reps: int = 2000, seed: int = 0,
                   cfg: StatsConfig | None = None) -> float:
    """The same probability by simulation: a's per-seed values N(effect, sd²), b's N(0, sd²) (speed: log env
    steps ``to``, ``before`` = to − span on the log scale), through reports.stats.difference (levels) or the
    interval reports.stats.read_log_ratio reads (speed: the lower end from (a before, b to), the upper from
    (a to, b before), vectorized over the repetitions; tests/test_power.py checks it against read_log_ratio
    itself), and reports.stats.read_interval."""
    cfg = replace(cfg or StatsConfig(), ci=1 - design.alpha)
    rng = np.random.default_rng(seed)
    x = design.effect + design.sd * rng.standard_normal((reps, n))
    y = design.sd * rng.standard_normal((reps, n))
    if design.span_a == 0 and design.span_b == 0:
        _, lo, hi = difference(x, y, cfg)
    else:
        lo, hi = _read_log_ratio_rows(x, x - design.span_a, y, y - design.span_b, cfg)
    lo, hi = np.atleast_1d(lo), np.atleast_1d(hi)
    answers = [read_interval(float(l), float(h), design.threshold, design.kind) for l, h in zip(lo, hi)]
    return float(np.mean([a == design.answer for a in answers]))


def _read_log_ratio_rows(log_a_to, log_a_before, log_b_to, log_b_before, cfg: StatsConfig):
    """(lo, hi) of reports.stats.read_log_ratio for each row (a repetition) of log env steps, all finite."""
    lo = difference(log_a_before, log_b_to, cfg)[1]
    hi = difference(log_a_to, log_b_before, cfg)[2]
    return lo, hi


# ---- seeds needed ---------------------------------------------------------------------------------------------

def undecidable_reason(design: Design, target: float = 0.8, max_n: int = 400,
                       cfg: StatsConfig | None = None) -> str | None:
    """Why no seed count up to ``max_n`` gives the design's answer with probability ``target``, or None when
    one does. With infinitely many seeds the interval shrinks to [effect − span_a, effect + span_b]: the
    answer is reachable at all only when that span lies wholly on the answer's side."""
    th, e, a, b = design.threshold, design.effect, design.span_a, design.span_b
    if design.kind == "within" and design.answer == "yes" and a + b >= 2 * th:
        return (f"not decidable at this resolution: the readings' spans alone (log {a:.3g} + {b:.3g}) are at "
                f"least the band's width 2θ = {2 * th:.3g}, so the interval never fits in it")
    if design.kind == "greater":
        wrong_side = e <= th if design.answer == "yes" else e >= th
    else:
        wrong_side = abs(e) >= th if design.answer == "yes" else abs(e) <= th
    if wrong_side:
        return (f"the assumed effect {e:.3g} is not on the side of {design.answer!r} (threshold {th:.3g}): the "
                f"power of that answer stays at or below alpha / 2")
    if _limit_unreachable(design):
        return (f"not decidable at this resolution: the readings' spans (log {a:.3g} + {b:.3g}) keep the interval "
                f"from the answer's side at any seed count")
    if seeds_needed(design, target, max_n, cfg) is None:
        return f"needs more than {max_n} seeds a side for power {target:g}"
    return None


def seeds_needed(design: Design, target: float = 0.8, max_n: int = 400, cfg: StatsConfig | None = None,
                 min_n: int = 2) -> int | None:
    """The smallest n >= ``min_n`` seeds a side with power(design, n) >= ``target``; None when none up to
    ``max_n`` reaches it (:func:`undecidable_reason` says why). The search is linear: Yuen's power is not
    monotone in n (h = n − 2⌊n/4⌋ is 5 at n = 7 and 4 at n = 8; Welch at 4 seeds beats Yuen at 5).
    Note: the report's verdicts need ``verdict_seeds`` (5) seeds a side: pass min_n=5 for a verdict's count."""
    if _limit_unreachable(design):
        return None
    for n in range(max(2, min_n), max_n + 1):
        if power(design, n, cfg) >= target:
            return n
    return None


def _limit_unreachable(design: Design) -> bool:
    """No seed count reaches the design's answer: the interval's limit [effect − span_a, effect + span_b] does not
    lie wholly on the answer's side."""
    th, e, a, b = design.threshold, design.effect, design.span_a, design.span_b
    if design.kind == "greater":
        return e - a <= th if design.answer == "yes" else e + b >= th
    if design.answer == "yes":
        return not (-th + a < e < th - b)
    return not (e - a > th or e + b < -th)
