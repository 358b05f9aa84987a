"""reports.sequential: the boundaries spend exactly the spending function's error (against the published
O'Brien–Fleming-type values and scipy's multivariate normal), the state record round-trips through JSON, and the
whole procedure, run with reports.stats.difference on normal data at 5, 10, 15, 20 seeds a side, keeps the
false-yes rate where reading once at the end keeps it, while reading every look at 95 % does not."""

import dataclasses
import json

import numpy as np
import pytest
from scipy import stats as sps

from reports import sequential as sq
from reports.stats import StatsConfig, difference

CFG = StatsConfig()
QUARTERS = [0.25, 0.5, 0.75, 1.0]


@pytest.mark.fast
def test_obrien_fleming_type_boundaries_match_the_published_ones():
    """Lan–DeMets O'Brien–Fleming type, 4 equally spaced looks, one-sided 0.025 (Jennison & Turnbull 2000, ch. 7;
    R gsDesign's sfLDOF): 4.333, 2.963, 2.359, 2.014."""
    assert sq.critical_values(QUARTERS) == pytest.approx([4.3326, 2.9631, 2.3590, 2.0141], abs=2e-4)
    levels = sq.boundaries(QUARTERS)
    assert levels[-1] == pytest.approx(2 * sps.norm.cdf(2.0141) - 1, abs=1e-4) and levels[0] > 0.99998
    # Pocock type: nearly flat, below the one-sided 2.5 % quantile's 1.96 neither
    pocock = sq.critical_values(QUARTERS, spending="pocock")
    assert np.ptp(pocock) < 0.03 and 2.3 < min(pocock)
    assert sq.spend(1.0) == pytest.approx(0.025) and sq.spend(1.0, spending="pocock") == pytest.approx(0.025)
    assert sq.spend(0.5) == pytest.approx(2 - 2 * sps.norm.cdf(sps.norm.ppf(1 - 0.0125) / np.sqrt(0.5)))


@pytest.mark.fast
@pytest.mark.parametrize("fractions, spending", [
    (QUARTERS, "obf"),
    ([0.1, 0.33, 0.4, 0.9, 1.0], "obf"),  # irregular looks
    ([0.3, 0.45, 0.8], "pocock"),  # stopped short of n_max
])
def test_the_error_spent_by_each_look_is_the_spending_function(fractions, spending):
    """P(Z_1 < c_1, ..., Z_k < c_k) = 1 − α*(t_k) with corr(Z_i, Z_j) = √(t_i / t_j) (Jennison & Turnbull 2000,
    ch. 3), the probability from scipy's multivariate normal CDF."""
    c = sq.critical_values(fractions, spending=spending)
    for k in range(1, len(fractions) + 1):
        t = np.asarray(fractions[:k])
        corr = np.sqrt(np.minimum.outer(t, t) / np.maximum.outer(t, t))
        spent = 1 - sps.multivariate_normal.cdf(np.asarray(c[:k]), mean=np.zeros(k), cov=corr, maxpts=2_000_000,
                                                abseps=1e-9, releps=1e-7)
        assert spent == pytest.approx(sq.spend(t[-1], spending=spending), abs=3e-6, rel=2e-3), k


@pytest.mark.fast
def test_looks_are_open_ended_and_past_n_max_spend_nothing():
    c = sq.critical_values([0.2, 0.6])
    assert c == pytest.approx(sq.critical_values([0.2, 0.6, 0.9])[:2])  # a later look does not move earlier ones
    assert sq.critical_values([0.5, 1.0, 1.4])[-1] == np.inf and sq.boundaries([0.5, 1.0, 1.4])[-1] == 1.0
    with pytest.raises(ValueError):
        sq.critical_values([0.5, 0.4])


@pytest.mark.fast
def test_the_state_round_trips_and_gives_each_looks_level():
    state = sq.LookState(claim="table1-push-speed", max_n=20)
    level = sq.next_level(state, 5)
    assert level == pytest.approx(sq.boundaries([0.25])[0])
    state = sq.record_look(state, 5, "cannot tell")
    state = sq.record_look(state, 10, "cannot tell")
    assert state.looks == [5, 10] and state.spent == pytest.approx(sq.spend(0.5))
    back = sq.LookState.from_dict(json.loads(json.dumps(state.to_dict())))
    assert back == state
    assert sq.next_level(back, 15) == pytest.approx(sq.boundaries(QUARTERS[:3])[-1])
    assert sq.look_config(back, 15, CFG).ci == sq.next_level(back, 15)
    with pytest.raises(ValueError, match="looks add seeds"):
        sq.next_level(back, 10)


def _read(x, y, threshold, kind, levels, looks):
    """Each repetition read at each look (its first ``n`` seeds a side) at the look's level, stopping at the
    first that decides: (P(first decision yes), P(first decision no))."""
    reps = len(x)
    done, yes, no = np.zeros(reps, bool), np.zeros(reps, bool), np.zeros(reps, bool)
    for n, level in zip(looks, levels):
        _, lo, hi = difference(x[:, :n], y[:, :n], dataclasses.replace(CFG, ci=level))
        if kind == "greater":
            y_now, n_now = lo > threshold, hi < threshold
        else:
            y_now, n_now = (lo > -threshold) & (hi < threshold), (lo > threshold) | (hi < -threshold)
        yes |= ~done & y_now
        no |= ~done & n_now
        done |= y_now | n_now
    return float(yes.mean()), float(no.mean())


@pytest.mark.parametrize("case, delta, threshold, kind, sd_a, sd_b", [
    ("greater 0.1, true difference 0.1", 0.1, 0.1, "greater", 0.066, 0.066),
    ("greater 0, no difference, unequal spreads", 0.0, 0.0, "greater", 0.10, 0.05),
    ("alike within 0.05, true difference 0.05", 0.05, 0.05, "within", 0.03, 0.03),
])
def test_reading_after_every_batch_keeps_the_false_yes_rate(case, delta, threshold, kind, sd_a, sd_b):
    """Looks at 5, 10, 15, 20 seeds a side (Yuen's trimmed t from 5 seeds), each at its nominal level from
    ``boundaries``, the claim decided at the first look that decides. The true difference sits on the
    threshold (or the band's edge), so every "yes" is false. The rule's one-sided 2.5 % holds within what
    Yuen's interval itself gives read once at 20 seeds (its own small excess with unequal spreads), and far
    inside the 5 %; reading every look at 95 % gives over 5 %, so the check can fail."""
    reps, looks = 40_000, (5, 10, 15, 20)
    rng = np.random.default_rng(19830101)
    x = delta + sd_a * rng.standard_normal((reps, looks[-1]))
    y = sd_b * rng.standard_normal((reps, looks[-1]))
    seq_yes, _ = _read(x, y, threshold, kind, sq.boundaries([n / looks[-1] for n in looks]), looks)
    once_yes, _ = _read(x, y, threshold, kind, [0.95], looks[-1:])
    naive_yes, _ = _read(x, y, threshold, kind, [0.95] * len(looks), looks)
    se = np.sqrt(0.025 * 0.975 / reps)
    assert seq_yes <= 0.05 and seq_yes <= max(once_yes, 0.025) + 0.005 + 2 * se, (case, seq_yes, once_yes)
    assert naive_yes > 0.05 and naive_yes > once_yes + 0.02, (case, naive_yes, once_yes)


@pytest.mark.fast
def test_the_modules_load_without_torch_or_mlflow(run_python):
    p = run_python("-c", "import sys, reports.power, reports.sequential; "
                         "print(sorted(m for m in ('torch', 'mlflow') if m in sys.modules))", check=True)
    assert p.stdout.strip() == "[]", p.stdout
