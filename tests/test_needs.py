"""What would decide an undecided claim (reports.needs): the seeds a side from reports.power at the part's own
observed effect and spread, the readings an epoch a speed needs, and why none decides it at a resolution."""

import math

import numpy as np
import pytest

from reports import needs, power
from reports.claims import Part, Verdict
from reports.stats import Answer

pytestmark = pytest.mark.fast


def level_part(effect=0.1, sd=0.066, answer=Answer.UNSURE, n=5, minutes=(10.0, 12.0)):
    return Part("a above b", answer, quantity="final", kind="greater", threshold=0.0, estimate=effect,
                lo=effect - 0.12, hi=effect + 0.12, n_a=n, n_b=n, sd=sd, seed_minutes=minutes, labels=("a", "b"),
                epoch_steps=5000.0)


def speed_part(effect=0.0, sd=0.17, spans=(0.223, 0.223), steps_to=22.5e3):
    return Part("a ≈ b", Answer.UNSURE, quantity="speed", kind="within", threshold=math.log(1.25), estimate=effect,
                lo=-0.5, hi=0.5, n_a=5, n_b=5, sd=sd, spans=spans, seed_minutes=(10.0, 10.0), labels=("a", "b"),
                epoch_steps=5000.0, steps_to=steps_to)


def test_a_level_part_needs_the_seeds_power_gives_and_costs_the_seeds_it_adds():
    need = needs.part_need(level_part())
    want = power.seeds_needed(power.Design("greater", 0.0, 0.1, 0.066), 0.8, needs.MAX_SEEDS, min_n=5)
    assert need.seeds == want and need.readings == 1
    assert need.add == (want - 5, want - 5) and need.minutes == pytest.approx((want - 5) * 22.0)
    # the figure holds against a simulation of the real interval and rule
    assert power.simulate_power(power.Design("greater", 0.0, 0.1, 0.066), want, reps=2000) >= 0.75
    assert "seeds a side at 1 reading an epoch" in needs.line(need)


def test_an_alike_speed_read_once_an_epoch_is_undecidable_and_five_readings_decide_it():
    need = needs.part_need(speed_part())
    assert need.seeds is not None and need.readings == 5 and need.add == (need.seeds, need.seeds)
    once = needs.part_need(speed_part(spans=(0.25, 0.25)))  # spans wider than the band at one reading
    assert once.readings == 5  # the once-an-epoch design cannot decide it
    d = needs._design(speed_part(spans=(0.25, 0.25)), 1)
    assert power.seeds_needed(d, 0.8, 400) is None and "resolution" in power.undecidable_reason(d)


def test_decided_parts_need_nothing_and_a_claim_needs_its_worst_open_part():
    assert needs.part_need(level_part(answer=Answer.YES)) is None
    v = Verdict("w", "s", "st", "rule", [level_part(effect=0.1), level_part(effect=0.2, answer=Answer.YES),
                                         level_part(effect=0.06)])
    need = needs.claim_need(v)
    assert need.seeds == max(needs.part_need(p).seeds for p in (v.parts[0], v.parts[2]))
    # a part pointing to "no" decides the claim alone, the cheaper way
    v = Verdict("w", "s", "st", "rule", [level_part(effect=0.1), level_part(effect=-0.3, sd=0.2)])
    assert needs.claim_need(v).seeds == needs.part_need(v.parts[1]).seeds
    # not reached in the budget: no seed count decides it, and the line says what budget would
    p = level_part(answer=Answer.NOT_REACHED)
    p.short_budget = ("a: about 200 k env steps to 0.5",)
    assert needs.part_need(p).seeds is None and "not decidable in this budget" in needs.line(needs.part_need(p))
    assert "about 200 k env steps" in needs.line(needs.part_need(p))


def test_a_budget_is_extrapolated_from_a_rising_rate_and_not_from_a_flat_one():
    from reports.claims import budget_needed
    from reports.stats import Curves, StatsConfig

    epochs = np.arange(1, 11)

    def group(rise):
        raw = np.stack([0.05 + rise * epochs + 0.002 * s for s in range(5)])
        return Curves(np.arange(5), epochs, raw, raw, np.tile(epochs * 5000.0, (5, 1)), np.tile(epochs * 60.0, (5, 1)),
                      np.ones(5))

    # about 0.254 at epoch 10 (50 k env steps), +0.02 an epoch: 12.3 epochs more, 0.5 at about 112 k
    rising = budget_needed("x", group(0.02), StatsConfig())
    assert "about 112 k env steps to 0.5" in rising, rising
    assert "no rate to extrapolate" in budget_needed("x", group(0.0), StatsConfig())


def test_the_spread_a_plan_reads_pools_a_group_of_one_seed_as_no_spread_of_its_own():
    """One seed of a side crossing (the others short of the threshold) leaves the other side's spread to plan from."""
    from reports.claims import _pooled_sd

    assert _pooled_sd(np.array([1.0]), np.array([1.0, 2.0, 3.0])) == pytest.approx(1.0)  # sqrt(2 / 2)
    assert _pooled_sd(np.array([1.0, np.nan]), np.array([2.0, 4.0])) == pytest.approx(math.sqrt(2.0))
    assert math.isnan(_pooled_sd(np.array([1.0]), np.array([2.0])))  # no degree of freedom


def test_a_pair_whose_seeds_tie_is_planned_at_the_spread_of_the_claims_other_pairs_and_says_so():
    tied = level_part(effect=0.05, sd=0.0)
    assert needs.part_need(tied).seeds is None and "no spread" in needs.line(needs.part_need(tied))
    v = Verdict("w", "s", "st", "rule", [tied, level_part(effect=0.1, sd=0.066)])
    need = needs.claim_need(v)
    lent = needs.part_need(level_part(effect=0.05, sd=0.066))
    assert need.seeds == lent.seeds and need.borrowed and "a pair's seeds showed none" in needs.line(need)
    needs.fill([v])
    assert "a pair's seeds showed none" in v.parts[0].needs and "showed none" not in v.parts[1].needs
    assert v.parts[0].sd == 0.0  # the part itself keeps what its seeds showed
