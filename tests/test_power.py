"""reports.power: the analytic power of the report's yes / no rule against the same probability simulated with the
real intervals (reports.stats.difference, read_log_ratio's), and the seed counts it gives, at designs as the
claims have them: a level difference, an alike speed claim read five times an epoch, and one read once an epoch
that no seed count decides."""

import math

import numpy as np
import pytest

from reports import power as pw
from reports.power import Design, power, seeds_needed, simulate_power, span_at, undecidable_reason
from reports.stats import StatsConfig, read_log_ratio

pytestmark = pytest.mark.fast

SPEED_BAND = math.log(1.25)  # reports.claims' alike band for speed ratios
FINE = span_at(20e3, 5, 5e3)  # read five times an epoch of 5 k env steps, crossing near 20 k: log(20 / 19)
COARSE = span_at(25e3, 1, 5e3)  # read once an epoch, crossing near 25 k: log(25 / 20) = log 1.25

LEVEL = Design("greater", 0.0, 0.10, 0.066)
LEVEL_SMALL = Design("greater", 0.0, 0.05, 0.066)
ALIKE_SPEED = Design("within", SPEED_BAND, 0.0, 0.17, FINE, FINE)
ALIKE_COARSE = Design("within", SPEED_BAND, 0.0, 0.17, COARSE, COARSE)
FASTER = Design("greater", 0.0, 0.3, 0.17, FINE, span_at(15e3, 5, 5e3))  # a speed "greater" with spans
ALIKE_LEVEL_NO = Design("within", 0.05, 0.12, 0.066)  # levels 0.12 apart: "alike" should read no
ALIKE_LEVEL_YES = Design("within", 0.05, 0.0, 0.066)


def test_span_at():
    assert FINE == pytest.approx(math.log(20 / 19)) and COARSE == pytest.approx(math.log(1.25))
    assert span_at(5e3, 1, 5e3) == math.inf  # may have crossed before the first reading


def test_the_answer_is_the_one_the_effect_should_give_unless_named():
    assert LEVEL.answer == "yes" and Design("greater", 0.2, 0.1, 0.1).answer == "no"
    assert Design("greater", 0.1, 0.1, 0.1).answer == "no"  # on the threshold: not greater
    assert ALIKE_SPEED.answer == "yes" and ALIKE_LEVEL_NO.answer == "no"
    assert Design("within", 0.05, 0.0, 0.066, direction="no").answer == "no"
    with pytest.raises(ValueError):
        Design("less", 0.0, 0.1, 0.1)
    with pytest.raises(ValueError):
        Design("within", 0.0, 0.1, 0.1)


@pytest.mark.parametrize("design, ns", [
    (LEVEL, (3, 5, 7, 8, 10, 11)),
    (LEVEL_SMALL, (5, 20, 35)),
    (ALIKE_SPEED, (5, 10, 27, 40)),
    (FASTER, (4, 6, 10)),
    (ALIKE_LEVEL_NO, (5, 12, 19)),
    (ALIKE_LEVEL_YES, (10, 46)),
], ids=["level 0.10", "level 0.05", "alike speed", "faster speed", "alike level, no", "alike level, yes"])
def test_the_analytic_power_matches_the_simulated_one(design, ns):
    for n in ns:
        a, s = power(design, n), simulate_power(design, n, reps=2000, seed=n)
        assert abs(a - s) <= 0.05, f"n = {n}: analytic {a:.3f}, simulated {s:.3f}"


@pytest.mark.parametrize("design, low, high", [
    (LEVEL, 8, 13),  # 11 seeds a side
    (LEVEL_SMALL, 30, 45),  # 35
    (ALIKE_SPEED, 20, 45),  # 27
], ids=["level 0.10", "level 0.05", "alike speed"])
def test_seeds_needed_reaches_the_target_by_simulation_and_one_fewer_does_less(design, low, high):
    n = seeds_needed(design)
    assert n is not None and low <= n <= high and undecidable_reason(design) is None
    assert power(design, n - 1) < 0.8 <= power(design, n)
    at, fewer = simulate_power(design, n, reps=4000, seed=1), simulate_power(design, n - 1, reps=4000, seed=2)
    assert at >= 0.75 and fewer < at, (n, at, fewer)


def test_an_alike_speed_read_once_an_epoch_is_not_decidable():
    """Read once an epoch near 25 k, each seed's crossing span is log 1.25 wide on each side: the spans alone
    fill the band (-log 1.25, log 1.25), so no seed count can read "alike"."""
    assert seeds_needed(ALIKE_COARSE) is None
    assert "resolution" in undecidable_reason(ALIKE_COARSE)
    assert power(ALIKE_COARSE, 50) == 0.0 and simulate_power(ALIKE_COARSE, 50, reps=200) == 0.0
    # spans narrower than the band but the effect too near its edge for them: still resolution
    near = Design("within", SPEED_BAND, 0.2, 0.17, FINE, FINE)
    assert seeds_needed(near) is None and "resolution" in undecidable_reason(near)


def test_why_none_an_effect_on_the_boundary_or_too_many_seeds():
    on = Design("greater", 0.0, 0.0, 0.066)  # no difference: "no" (hi < 0) is reached with alpha / 2 at most
    assert seeds_needed(on) is None and "not on the side" in undecidable_reason(on)
    assert power(on, 20) <= 0.03
    tiny = Design("greater", 0.0, 0.005, 0.066)
    assert seeds_needed(tiny, max_n=60) is None and "more than 60" in undecidable_reason(tiny, max_n=60)


def test_the_simulation_reads_the_interval_as_read_log_ratio_does():
    """simulate_power vectorizes read_log_ratio's interval over repetitions: the same ends, row by row."""
    cfg = StatsConfig()
    rng = np.random.default_rng(3)
    for n in (3, 5, 8):
        la, lb = np.log(20e3) + 0.17 * rng.standard_normal((4, n)), np.log(15e3) + 0.17 * rng.standard_normal((4, n))
        lo, hi = pw._read_log_ratio_rows(la, la - FINE, lb, lb - COARSE, cfg)
        for r in range(4):
            _, l1, h1 = read_log_ratio(np.exp(la[r]), np.exp(la[r] - FINE), np.exp(lb[r]), np.exp(lb[r] - COARSE), cfg)
            assert (lo[r], hi[r]) == pytest.approx((l1, h1))


def test_yuens_moments_join_their_asymptotic_form():
    """The 25 %-winsorized variance of a normal is 0.299 σ² (Tukey & McLaughlin 1963), so a 25 %-trimmed mean's
    variance is 1.195 σ² / n; the simulated finite-sample moments reach it by 60 seeds."""
    assert pw._winsorized_variance(0.25) == pytest.approx(0.2988, abs=1e-4)
    assert pw._winsorized_variance(0.25) / 0.25 == pytest.approx(1.195, abs=1e-3)
    v, e, _, df = pw.moments(60)
    g = pw._winsorized_variance(0.25) / 0.25 / 60
    assert v == pytest.approx(g, rel=0.03) and e == pytest.approx(g, rel=0.03) and df == 29
    v61, e61, nu61, _ = pw.moments(61)  # asymptotic from here
    assert v61 == pytest.approx(v * 60 / 61, rel=0.05) and nu61 == pytest.approx(pw.moments(60)[2] * 61 / 60)
    assert pw.moments(4) == (0.25, 0.25, 3.0, 3)  # Welch: the mean, s² / n
