"""Adding seeds in batches and reading a claim after each batch, with the error rate of reading it once at the
end: a group-sequential design with an alpha-spending function (Lan & DeMets 1983).

The report's rule reads a two-sided 95 % interval (reports.stats.difference, read_log_ratio) against a
threshold: each of its two answers is a one-sided test at α/2 = 2.5 % ("yes, greater" when the lower end
clears θ, "no" when the upper end stays below it). Reading the same rule after every batch of seeds would
spend 2.5 % at every look (four looks: about 6 % a direction, Armitage, McPherson & Rowe 1969). A spending
function α*(t) fixes how much of each direction's α/2 may have been spent by information fraction t, here
t_k = n_k / n_max with n_k the seeds a side at look k and n_max the most the claim will get:

- O'Brien–Fleming type (Lan & DeMets 1983): α*(t) = 2 − 2Φ(z_{1−α/4} / √t), which at t = 1 is α/2;
  it spends almost nothing early (a look at a quarter of the seeds reads at a nominal one-sided 7e-6);
- Pocock type (Lan & DeMets 1983; Jennison & Turnbull 2000, ch. 7): α*(t) = (α/2) log(1 + (e − 1) t).

The boundary c_k of look k is what makes the error spent up to look k exactly α*(t_k) under the canonical joint
distribution of the z statistics (Jennison & Turnbull 2000, ch. 3: independent increments, corr(Z_i, Z_j) =
√(t_i / t_j) for i <= j): P(Z_1 < c_1, …, Z_{k−1} < c_{k−1}, Z_k >= c_k) = α*(t_k) − α*(t_{k−1}). It is found
by the recursive numerical integration of Armitage, McPherson & Rowe (1969) in the form of Jennison & Turnbull
(2000, ch. 19): the sub-density of the score S_k = Z_k √t_k on the continuation region, carried from look to
look by the normal increment S_k − S_{k−1} ~ N(0, t_k − t_{k−1}), on a Simpson grid. Only the looks taken so
far enter, so looks may be irregular and their number open (what spending functions allow, Lan & DeMets 1983).
Each direction is bounded alone (the boundary ignores stops for the other answer, which only end paths early:
conservative by a negligible amount at α/2 = 2.5 %).

The boundary is a nominal level: look k reads its interval at the two-sided confidence level 2Φ(c_k) − 1 (a
nominal one-sided α of 1 − Φ(c_k)). The z boundary is derived for normal statistics with known variance; the
report's intervals are Welch's or Yuen's t at a handful of seeds, so the nominal level is passed as the
interval's own level (``cfg.ci``): the t quantile at that look's degrees of freedom. tests/test_sequential.py
simulates the whole procedure with reports.stats.difference to show that this keeps the error rate: at
looks of 5, 10, 15, 20 seeds a side the false-yes rate is 2.6–2.9 % a direction against 2.7–2.8 % for Yuen's
interval read once at 20 seeds (its own small excess over 2.5 %, largest with unequal spreads), where reading
every look at 95 % gives 6.4–7.2 %. Yuen's statistics at nested seed sets only approximate the canonical
correlation, so a direction's rate may exceed the single look's by a few tenths of a percentage point.

State is a small JSON-able record (:class:`LookState`) to commit beside a claim's CSVs and resume from."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from scipy import optimize, stats

from .stats import StatsConfig

SPENDINGS = ("obf", "pocock")
_GRID = 801  # Simpson points per look (odd) in the recursive integration
_TAIL = 9.0  # the grid's lower end, in SDs of the score below 0


def spend(t: float, alpha: float = 0.05, spending: str = "obf") -> float:
    """α*(t): the one-sided error (each direction's share of a two-sided ``alpha``) that may have been spent by
    information fraction t (capped at 1), Lan & DeMets (1983)."""
    if spending not in SPENDINGS:
        raise ValueError(f"spending={spending!r}: use one of {', '.join(SPENDINGS)}")
    t = min(max(float(t), 0.0), 1.0)
    if t == 0:
        return 0.0
    if spending == "obf":
        return float(2 - 2 * stats.norm.cdf(stats.norm.ppf(1 - alpha / 4) / math.sqrt(t)))
    return float(alpha / 2 * math.log(1 + (math.e - 1) * t))


def _simpson(m: int) -> np.ndarray:
    w = np.ones(m)
    w[1:-1:2], w[2:-1:2] = 4, 2
    return w / 3


def critical_values(fractions, alpha: float = 0.05, spending: str = "obf") -> list[float]:
    """The z boundary c_k of each look at information fractions t_1 < t_2 < … (n_k / n_max; a fraction above 1
    counts as 1): one direction's error spent up to look k is α*(t_k). ``inf`` at a look that may spend
    nothing (a look after t = 1 has been reached)."""
    ts = [min(float(t), 1.0) for t in fractions]
    if any(t <= 0 for t in ts) or any(b <= a for a, b in zip(ts, ts[1:]) if a < 1):
        raise ValueError(f"fractions {list(fractions)}: increasing, in (0, 1] (beyond 1 counts as 1)")
    out: list[float] = []
    grid = dens = None  # the score's sub-density on the continuation region of the previous look
    spent_before = 0.0
    for k, t in enumerate(ts):
        total = spend(t, alpha, spending)
        inc = total - spent_before
        if k > 0:
            sd = math.sqrt(t - ts[k - 1])
            wd = dens * _simpson(len(grid)) * (grid[1] - grid[0])  # quadrature weights times the sub-density
        if k == 0:
            c = float(stats.norm.isf(inc)) if inc > 0 else math.inf
        elif inc <= 1e-15:
            c = math.inf
        else:
            cross = lambda cc: float(wd @ stats.norm.sf((cc * math.sqrt(t) - grid) / sd)) - inc
            c = float(optimize.brentq(cross, -10.0, 40.0, xtol=1e-10))
        out.append(c)
        spent_before = total if math.isfinite(c) else spent_before
        # the sub-density of S_k = Z_k √t_k on S_k < c √t_k
        top = c * math.sqrt(t) if math.isfinite(c) else _TAIL * math.sqrt(t)
        new = np.linspace(-_TAIL * math.sqrt(t), top, _GRID)
        if k == 0:
            dens = stats.norm.pdf(new / math.sqrt(t)) / math.sqrt(t)
        elif t > ts[k - 1]:
            dens = stats.norm.pdf((new[:, None] - grid[None, :]) / sd) / sd @ wd
        else:  # t did not grow (both at 1): the same density, nothing spent
            new = grid
        grid = new
    return out


def boundaries(fractions, alpha: float = 0.05, spending: str = "obf") -> list[float]:
    """The nominal two-sided confidence level, 2Φ(c_k) − 1, to read each look's interval at (the look's
    ``cfg.ci``), given the information fractions t_k = n_k / n_max of the looks taken so far, the one about
    to be taken last. 1.0 at a look that may spend nothing."""
    return [float(2 * stats.norm.cdf(c) - 1) if math.isfinite(c) else 1.0
            for c in critical_values(fractions, alpha, spending)]


# ---- a claim's looks, committed beside its CSVs --------------------------------------------------------------

@dataclass
class LookState:
    """A claim's sequential reading: the seeds a side at each look taken, each direction's error spent by the
    last one (α*(n_last / max_n)), the most seeds a side it will get, the spending function and overall
    ``alpha``, and each look's answer ("" where none was recorded)."""

    claim: str
    max_n: int
    looks: list[int] = field(default_factory=list)
    spent: float = 0.0
    alpha: float = 0.05
    spending: str = "obf"
    answers: list[str] = field(default_factory=list)

    def __post_init__(self):
        if self.max_n < 2 or self.spending not in SPENDINGS:
            raise ValueError(f"max_n={self.max_n} (>= 2), spending={self.spending!r} ({', '.join(SPENDINGS)})")

    def fractions(self, n_now: int | None = None) -> list[float]:
        return [n / self.max_n for n in [*self.looks, *([] if n_now is None else [n_now])]]

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "LookState":
        return cls(claim=str(d["claim"]), max_n=int(d["max_n"]), looks=[int(n) for n in d.get("looks", [])],
                   spent=float(d.get("spent", 0.0)), alpha=float(d.get("alpha", 0.05)),
                   spending=str(d.get("spending", "obf")), answers=[str(a) for a in d.get("answers", [])])


def _check_next(state: LookState, n_now: int):
    if state.looks and n_now <= state.looks[-1]:
        raise ValueError(f"{state.claim}: a look at {n_now} seeds a side after one at {state.looks[-1]}: "
                         "looks add seeds")
    if n_now < 2:
        raise ValueError("a look needs 2 seeds a side")


def next_level(state: LookState, n_now: int) -> float:
    """The nominal two-sided confidence level of the look about to be taken at ``n_now`` seeds a side."""
    _check_next(state, n_now)
    return boundaries(state.fractions(n_now), state.alpha, state.spending)[-1]


def look_config(state: LookState, n_now: int, cfg: StatsConfig | None = None) -> StatsConfig:
    """``cfg`` with the look's nominal level as its ``ci``: pass it to reports.stats.difference or
    read_log_ratio for this look's interval."""
    return replace(cfg or StatsConfig(), ci=next_level(state, n_now))


def record_look(state: LookState, n_now: int, answer: str = "") -> LookState:
    """A new state with the look at ``n_now`` seeds a side taken (and its answer); ``state`` is unchanged."""
    _check_next(state, n_now)
    return replace(state, looks=[*state.looks, int(n_now)], answers=[*state.answers, str(answer)],
                   spent=spend(n_now / state.max_n, state.alpha, state.spending))
