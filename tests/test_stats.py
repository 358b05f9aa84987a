"""reports.stats: the per-seed quantities, the aggregates across seeds, and the coverage of the intervals the
verdicts are read from, simulated at the seed counts the profiles use (quick and curves: 3, paper: 5)."""

import numpy as np
import pytest
from scipy import stats as sps

from reports import stats
from reports.stats import StatsConfig

CFG = StatsConfig()
pytestmark = pytest.mark.fast

# Per-seed spreads as the committed runs have them (reports/results/*/runs.csv): a seed's final success is the
# mean of `episodes` evaluation episodes (20 per epoch x 3 epochs, or 100 x 3) around the seed's own level, and
# seeds' levels spread by `sd` around the method's: methods near chance (0.03-0.07), learning (0.7-0.8),
# and near the top (0.95).
SPREADS = {
    "ours vs DDPGfD, quick": ((0.82, 0.06, 60), (0.77, 0.08, 60)),
    "near chance": ((0.07, 0.03, 60), (0.03, 0.03, 60)),
    "learned vs chance": ((0.80, 0.07, 60), (0.03, 0.03, 60)),
    "near the top, curves": ((0.95, 0.02, 300), (0.90, 0.03, 300)),
    "mid-curve, unequal spreads": ((0.50, 0.15, 60), (0.40, 0.05, 60)),
}


def draw(rng, mean, sd, episodes, size):
    p = np.clip(mean + sd * rng.standard_normal(size), 0, 1)
    return rng.binomial(episodes, p) / episodes


def population(rng, spread, n):
    """What the aggregate of ``n`` seeds estimates: the mean, or the 25 %-trimmed mean (IQM) from 5 seeds."""
    x = draw(rng, *spread, 400_000)
    return stats.aggregate(x, CFG) if n >= CFG.iqm_from else float(x.mean())


@pytest.mark.parametrize("n", [3, 5])
@pytest.mark.parametrize("case", list(SPREADS))
def test_difference_interval_covers_at_least_93_percent(n, case):
    rng = np.random.default_rng(20200101 + n)
    a, b = SPREADS[case]
    truth = population(rng, a, n) - population(rng, b, n)
    reps = 4000
    xs, ys = draw(rng, *a, (reps, n)), draw(rng, *b, (reps, n))
    _, lo, hi = stats.difference(xs, ys, CFG)  # one comparison per row
    coverage = np.mean((lo - 1e-12 <= truth) & (truth <= hi + 1e-12))
    assert coverage >= 0.93, f"{case}, {n} seeds a side: {coverage:.3f} for a nominal 95 %"


def test_difference_is_welch_below_five_seeds_and_yuen_from_five():
    x, y = np.array([0.8, 0.85, 0.9]), np.array([0.6, 0.7, 0.65])
    ci = sps.ttest_ind(x, y, equal_var=False).confidence_interval(0.95)
    assert stats.difference(x, y, CFG) == pytest.approx((x.mean() - y.mean(), ci.low, ci.high))
    x5, y5 = np.array([0.8, 0.85, 0.9, 0.2, 0.88]), np.array([0.6, 0.7, 0.65, 0.66, 0.1])
    ci = sps.ttest_ind(x5, y5, equal_var=False, trim=0.25).confidence_interval(0.95)
    d = sps.trim_mean(x5, 0.25) - sps.trim_mean(y5, 0.25)
    assert stats.difference(x5, y5, CFG) == pytest.approx((d, ci.low, ci.high))
    assert stats.difference_method(3, 3, CFG) == "Welch's t" and stats.difference_method(5, 5, CFG) == "Yuen's trimmed t"
    # two bit-identical groups that never vary (two policies that never move the object): the point itself
    same = np.array([0.05, 0.05, 0.05])
    assert stats.difference(same, same, CFG) == (0.0, 0.0, 0.0)
    # one seed a side: no interval
    assert np.isnan(stats.difference([0.5], [0.4], CFG)[1])


def test_aggregate_is_the_mean_below_five_seeds_and_the_iqm_from_five():
    three = [0.0, 0.1, 0.9]
    assert stats.aggregate(three, CFG) == pytest.approx(np.mean(three)) and stats.aggregate_name(3, CFG) == "mean"
    five = [0.0, 0.1, 0.2, 0.3, 1.0]  # the IQM drops one seed from each end
    assert stats.aggregate(five, CFG) == pytest.approx(0.2) and stats.aggregate_name(5, CFG) == "IQM"


def test_per_seed_quantities_of_a_known_curve():
    import pandas as pd

    raw = {0: [0.0, 0.2, 0.6, 0.8], 1: [0.1, 0.5, 0.4, 1.0], 2: [0.0, 0.1, 0.2, 0.3]}
    rows = [{"seed": s, "epoch": e, "success": v, "env_steps": 5000.0 * e, "wall_time_s": 60.0 * e,
             "seeds_per_process": 1.0, "eval_episodes": 20.0} for s, r in raw.items() for e, v in enumerate(r, 1)]
    c = stats.curves(pd.DataFrame(rows), StatsConfig(final_window=2))
    q = stats.per_seed(c, StatsConfig(final_window=2)).set_index("seed")
    assert list(q["best_raw"]) == [0.8, 1.0, 0.3]
    assert q["final"].tolist() == pytest.approx([0.7, 0.7, 0.25])
    assert q["auc"].tolist() == pytest.approx([0.4, 0.5, 0.15])
    assert q.loc[0, "steps_to"] == 15000 and q.loc[1, "steps_to"] == 10000 and np.isnan(q.loc[2, "steps_to"])
    assert q.loc[0, "epochs_to"] == 3 and q.loc[1, "minutes_to"] == 2.0
    assert q.loc[0, "steps_before"] == 10000 and q.loc[1, "steps_before"] == 5000 and q.loc[2, "steps_before"] == 20000  # seed 2 never reaches it: after its last reading, if ever
    raw[1][0] = 0.9  # seed 1 now reaches it at the first evaluation: anywhere in (0, 5 k]
    rows = [{**r, "success": raw[r["seed"]][r["epoch"] - 1]} for r in rows]
    q = stats.per_seed(stats.curves(pd.DataFrame(rows), CFG), CFG).set_index("seed")
    assert q.loc[1, "steps_to"] == 5000 and q.loc[1, "steps_before"] == 0


def test_readings_between_cycles_place_a_seeds_crossing_within_its_epoch():
    """train.evals_per_epoch = 5 reads success every 1 k env steps: a seed that reads 0.5 first at 12 k (epoch 3's
    second reading) crossed in (11 k, 12 k], not somewhere in (10 k, 15 k]; its epoch and minutes stay epoch 3's.
    A seed without the readings (a run read once an epoch) is read as before; a reading it lacks is skipped."""
    import pandas as pd

    rows = []
    for seed in (0, 1):
        for e in (1, 2, 3):
            row = {"seed": seed, "epoch": e, "success": [0.0, 0.2, 0.9][e - 1], "env_steps": 5000.0 * e,
                   "wall_time_s": 60.0 * e, "seeds_per_process": 1.0, "eval_episodes": 20.0}
            for i in range(1, 5) if seed == 0 else ():
                row[f"success_mid{i}"] = 0.6 if e == 3 and i in (2, 3) else 0.1
                row[f"env_steps_mid{i}"] = 5000.0 * (e - 1) + 1000.0 * i
            rows.append(row)
    df = pd.DataFrame(rows)
    c = stats.curves(df, CFG)
    r, rs = c.all_readings()
    assert r.shape == (2, 3, 5) and rs[0, 2].tolist() == [11e3, 12e3, 13e3, 14e3, 15e3] and np.isnan(r[1, :, :4]).all()
    q = stats.per_seed(c, CFG).set_index("seed")
    assert (q.loc[0, "steps_before"], q.loc[0, "steps_to"], q.loc[0, "epochs_to"], q.loc[0, "minutes_to"]) == (11e3, 12e3, 3, 3.0)
    assert (q.loc[1, "steps_before"], q.loc[1, "steps_to"], q.loc[1, "epochs_to"]) == (10e3, 15e3, 3)
    df.loc[(df.seed == 0) & (df.epoch == 3), "success_mid1"] = np.nan  # a reading it lacks: the one before counts
    df.loc[(df.seed == 0) & (df.epoch == 3), "success_mid2"] = np.nan
    q = stats.per_seed(stats.curves(df, CFG), CFG).set_index("seed")
    assert (q.loc[0, "steps_before"], q.loc[0, "steps_to"]) == (10e3, 13e3)
    # five seeds a side read at 1 k: the interval of the ratio is far narrower than at 5 k
    fine = stats.read_log_ratio([12e3] * 5, [11e3] * 5, [7e3] * 5, [6e3] * 5, CFG)
    coarse = stats.read_log_ratio([15e3] * 5, [10e3] * 5, [10e3] * 5, [5e3] * 5, CFG)
    assert fine[2] - fine[1] < (coarse[2] - coarse[1]) / 3 and stats.read_interval(fine[1], fine[2], 0.0, "greater") == stats.YES


def test_a_speed_read_once_an_evaluation_is_as_uncertain_as_its_readings():
    """Seeds that all read 20 k against seeds that all read 15 k crossed somewhere in (15 k, 20 k] and (10 k, 15 k]:
    their ratio lies anywhere from 1.0 to 2.0, not at 1.33 exactly, and it is not read as a difference."""
    a_to, a_before, b_to, b_before = [20e3] * 5, [15e3] * 5, [15e3] * 5, [10e3] * 5
    d, lo, hi = stats.read_log_ratio(a_to, a_before, b_to, b_before, CFG)
    assert np.exp([d, lo, hi]) == pytest.approx([4 / 3, 1.0, 2.0])
    assert stats.read_interval(lo, hi, np.log(1.25), "within") == stats.UNSURE
    assert stats.read_interval(lo, hi, 0.0, "greater") == stats.UNSURE
    same = stats.read_log_ratio(a_to, a_before, a_to, a_before, CFG)  # both read 20 k: 0.75 to 1.33
    assert np.exp(same) == pytest.approx([1.0, 0.75, 4 / 3])
    # a ratio larger than the readings' resolution is still read: 40 k against 10 k is at least 35 / 10
    far = stats.read_log_ratio([40e3] * 5, [35e3] * 5, [10e3] * 5, [5e3] * 5, CFG)
    assert np.exp(far[1]) == pytest.approx(3.5) and stats.read_interval(far[1], far[2], 0.0, "greater") == stats.YES
    # spread seeds: the interval holds the plain one of the readings, widened on both sides
    rng = np.random.default_rng(0)
    xa, xb = rng.integers(3, 9, 5) * 5e3, rng.integers(2, 6, 5) * 5e3
    plain = stats.difference(np.log(xa), np.log(xb), CFG)
    d, lo, hi = stats.read_log_ratio(xa, xa - 5e3, xb, xb - 5e3, CFG)
    assert d == pytest.approx(plain[0]) and lo < plain[1] and hi > plain[2]
    # two seeds short of the threshold in 60 k (to NaN, before their last reading), three at 45-55 k, against
    # seeds that read 15 k: a lower end well above 1, no upper end, no point; the other way round, no lower end
    short = stats.read_log_ratio([np.nan, np.nan, 45e3, 50e3, 55e3], [60e3, 60e3, 40e3, 45e3, 50e3], b_to, b_before, CFG)
    assert np.isnan(short[0]) and short[2] == np.inf and np.isfinite(short[1]) and np.exp(short[1]) > 1.5
    assert stats.judge(short[1], short[2], 0.0, "greater", 5, 5, CFG) == stats.YES
    back = stats.read_log_ratio(b_to, b_before, [np.nan, np.nan, 45e3, 50e3, 55e3], [60e3, 60e3, 40e3, 45e3, 50e3], CFG)
    assert back[1] == -np.inf and np.exp(back[2]) < 1 / 1.5 and stats.judge(back[1], back[2], 0.0, "greater", 5, 5, CFG) == stats.NO
    # a seed that may have crossed before the first evaluation (before 0, log -inf): from 5 seeds the trimmed
    # test trims it, so the end stays finite and is what any crossing below the others' would give; with more
    # such seeds than the trimming removes that end is open
    spread_to, spread_before = [10e3, 20e3, 25e3, 25e3, 30e3], [0.0, 15e3, 20e3, 20e3, 25e3]
    d, lo, hi = stats.read_log_ratio(spread_to, spread_before, b_to, b_before, CFG)
    tiny = stats.read_log_ratio(spread_to, [1.0, *spread_before[1:]], b_to, b_before, CFG)
    assert np.isfinite(lo) and lo == pytest.approx(tiny[1]) and hi == pytest.approx(tiny[2])
    d, lo, hi = stats.read_log_ratio([5e3, 5e3, 20e3, 25e3, 25e3], [0.0, 0.0, 15e3, 20e3, 20e3], b_to, b_before, CFG)
    assert lo == -np.inf and np.isfinite(hi) and stats.judge(lo, hi, 0.0, "greater", 5, 5, CFG) == stats.UNSURE
    # below 5 seeds (Welch's t, no trimming) such a seed leaves the end open
    assert stats.read_log_ratio(spread_to[1:4], [0.0, *spread_before[2:4]], b_to[:3], b_before[:3], CFG)[1] == -np.inf


def test_ema_forms():
    # anchored, eq. 20 from S'_1 = S_1: S'_t = 0.9 S'_{t-1} + 0.1 S_t
    np.testing.assert_allclose(stats.ema([0.0, 1.0, 1.0, 0.5], 0.9), [0.0, 0.1, 0.19, 0.221])
    # bias-corrected: s_t = 0.9 s_{t-1} + 0.1 x_t from s_0 = 0, divided by 1 - 0.9^t
    np.testing.assert_allclose(stats.ema_bias_corrected([1.0, 0.0], 0.9), [1.0, 0.09 / 0.19])
    # no epoch is anchored: a first epoch at 1 then zeros loses its weight as fast as the recursion says
    bc = stats.ema_bias_corrected([1.0] + [0.0] * 5, 0.9)
    anchored = stats.ema([1.0] + [0.0] * 5, 0.9)
    assert anchored[-1] == pytest.approx(0.9 ** 5)  # 59 % of the weight still on epoch 1
    assert bc[-1] == pytest.approx(0.1 * 0.9 ** 5 / (1 - 0.9 ** 6))  # 11 %
    with pytest.raises(ValueError, match="bias-corrected"):
        StatsConfig(ema="zero")


@pytest.mark.fast
def test_the_statistics_load_without_torch_or_mlflow(run_python):
    """The reports' statistics and eq. 20 (caher.smoothing, which the trainer logs with) import numpy,
    pandas and SciPy only."""
    p = run_python("-c", "import sys, reports.stats, caher.smoothing; "
                         "print(sorted(m for m in ('torch', 'mlflow') if m in sys.modules))", check=True)
    assert p.stdout.strip() == "[]", p.stdout


def test_verdicts_need_five_seeds_a_side_and_say_so():
    assert stats.judge(0.1, 0.3, 0.0, "greater", 3, 3, CFG) is stats.Answer.TOO_FEW
    assert stats.judge(0.1, 0.3, 0.0, "greater", 5, 4, CFG) is stats.Answer.TOO_FEW
    assert stats.judge(0.1, 0.3, 0.0, "greater", 5, 5, CFG) == stats.YES
    assert stats.judge(-0.3, -0.1, 0.0, "greater", 5, 5, CFG) == stats.NO
    assert stats.judge(-0.1, 0.1, 0.0, "greater", 5, 5, CFG) == stats.UNSURE
    assert stats.judge(-0.1, 0.1, 0.2, "within", 5, 5, CFG) == stats.YES
    assert stats.judge(0.25, 0.4, 0.2, "within", 5, 5, CFG) == stats.NO
    # the answers are values; the report renders them (reports.claims.render_answer)
    from reports.claims import render_answer
    assert render_answer(stats.Answer.TOO_FEW, 3) == "too few seeds (n = 3)"
    assert render_answer(stats.Answer.NO_RUNS, command="make x") == "no runs: `make x`"


# ---- the rules that broke on ties, the ceiling, first-reading crossings and paired floors ---------------------

@pytest.mark.fast
def test_an_interval_never_collapses_to_a_point_while_the_values_vary():
    """Both sides' trimmed values tie (1, 1, 1 against 0.95, 0.95, 0.95) though the groups span the same range:
    a trimmed test would read +0.05 [+0.05, +0.05]; Welch's on the raw values does not decide."""
    d, lo, hi = stats.difference([1, 1, 1, 1, .95], [.95, .95, .95, .95, 1], CFG)
    assert lo < 0 < hi and hi - lo > 0.05
    assert stats.judge(lo, hi, 0.0, "greater", 5, 5, CFG) is stats.UNSURE
    # one side tied, the other not: still no narrower than Welch's raw interval
    x, y = np.array([1, 1, 1, 1, .9]), np.array([.8, .85, .9, .95, 1])
    ci = sps.ttest_ind(x, y, equal_var=False).confidence_interval(0.95)
    assert stats.difference(x, y, CFG)[1:] == pytest.approx((ci.low, ci.high))
    # only groups that do not vary at all keep the point
    assert stats.difference([1.0] * 5, [0.95] * 5, CFG)[1:] == pytest.approx((0.05, 0.05))


@pytest.mark.fast
def test_one_sided_p_values_agree_with_the_interval():
    """p_beyond < 0.025 exactly where the 95 % interval's end lies beyond the shift (Holm corrects on it)."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        x, y = rng.normal(0.1, 0.1, 5), rng.normal(0.0, 0.1, 5)
        _, lo, hi = stats.difference(x, y, CFG)
        for shift in (-0.1, 0.0, 0.05, 0.2):
            assert (stats.p_beyond(x, y, shift, "above", CFG) < 0.025) == (lo > shift)
            assert (stats.p_beyond(x, y, shift, "below", CFG) < 0.025) == (hi < shift)
    assert stats.holm([0.001, 0.03, 0.04], 0.05) == [True, False, False]  # 0.001 < .05/3; 0.03 ≥ .05/2 stops
    assert stats.holm([0.02, 0.02], 0.025) == [False, False]  # each alone would pass; corrected, neither


@pytest.mark.fast
def test_paired_floor_interval_is_exact_where_every_seed_sits_on_the_floor():
    assert stats.interval([0.0] * 5, CFG) == (0.0, 0.0, 0.0)
    p, lo, hi = stats.interval([0, 0, 0, 0, 0.05], CFG)  # trimmed values tie: the raw t interval
    assert lo < 0 < hi


def best_raw_draws(rng, ceiling, reps, n, epochs=12, episodes=20):
    """Best raw success of seeds whose true success rises to ``ceiling`` (seed to seed ±0.03) over ``epochs``
    epochs of ``episodes`` eval episodes: at a ceiling near 1 most seeds read 1.0, so ties and zero spread."""
    top = np.clip(ceiling + rng.normal(0, 0.03, (reps, n)), 0, 1)
    rise = np.minimum(1, 2 * np.arange(1, epochs + 1) / epochs)
    return (rng.binomial(episodes, top[..., None] * rise) / episodes).max(axis=-1)


@pytest.mark.parametrize("ceilings", [(0.97, 0.97), (0.95, 0.90), (0.9, 0.9)])
def test_best_raw_at_the_ceiling_covers_and_says_no_false_yes(ceilings):
    rng = np.random.default_rng(7)
    a, b = ceilings
    big = best_raw_draws(rng, a, 1, 200_000)[0], best_raw_draws(rng, b, 1, 200_000)[0]
    truth = stats.aggregate(big[0], CFG) - stats.aggregate(big[1], CFG)
    xs, ys = best_raw_draws(rng, a, 4000, 5), best_raw_draws(rng, b, 4000, 5)
    _, lo, hi = stats.difference(xs, ys, CFG)
    assert np.mean((lo - 1e-12 <= truth) & (truth <= hi + 1e-12)) >= 0.93
    if a == b:  # a true difference of zero: a false "greater" at most 5 %
        assert np.mean(lo > 0) <= 0.05


def censored_speeds(rng, log_mean, reps, n, span, budget, sd=0.3):
    """Env steps to the threshold of seeds read every ``span`` env steps: (to, before), to NaN past the budget
    (the seed's before then its last reading), before 0 for a crossing at the first reading."""
    true = np.exp(log_mean + sd * rng.standard_normal((reps, n)))
    to = np.ceil(true / span) * span
    before = to - span
    short = to > budget
    return np.where(short, np.nan, to), np.where(short, budget, before)


@pytest.mark.parametrize("span", [5e3, 1e3])
@pytest.mark.parametrize("ratio", [1.0, 1.25])
def test_censored_speeds_cover_and_alike_says_no_false_yes_at_the_bands_edge(span, ratio):
    """Speeds read at 5 k and 1 k spans, some seeds crossing at the first reading and some past the budget:
    the interval of the log ratio covers the true one ≥ 93 %, and at a true ratio on the band's edge (1.25) an
    "alike" claim says yes at most 5 % of the time."""
    rng = np.random.default_rng(11 + int(span))
    reps, log_b, budget = 2000, np.log(span * 1.4), span * 3  # some seeds at the first reading, some past the budget
    a_to, a_b = censored_speeds(rng, log_b + np.log(ratio), reps, 5, span, budget)
    b_to, b_b = censored_speeds(rng, log_b, reps, 5, span, budget)
    lo, hi = np.empty(reps), np.empty(reps)
    for i in range(reps):
        _, lo[i], hi[i] = stats.read_log_ratio(a_to[i], a_b[i], b_to[i], b_b[i], CFG)
    assert np.mean((lo <= np.log(ratio)) & (np.log(ratio) <= hi)) >= 0.93
    if ratio == 1.25:
        assert np.mean((lo > -np.log(1.25)) & (hi < np.log(1.25))) <= 0.05
    assert np.mean(b_b == 0) > 0.05 and np.isnan(a_to).any()  # both censorings happen


def test_the_statistics_import_neither_torch_nor_mlflow(run_python):
    code = ("import sys, reports.stats, reports.tables, reports.claims, reports.floor, reports.trajectories; "
            "print(sorted(m for m in ('torch', 'mlflow') if m in sys.modules))")
    out = run_python("-c", code, check=True, timeout=300).stdout.strip()
    assert out == "[]"
