"""What would decide a claim that its runs leave undecided: the seeds a side (reports.power, at the observed
effect and per-seed spread, 80 % power), the readings of success an epoch a speed needs, and what that costs
in process time here and in wall time on a cluster, or why no seed count at the budget's resolution decides it.

Per comparison (:class:`reports.claims.Part`): a level or value claim needs n seeds a side for the design
(the observed difference, the pooled per-seed SD, the rule's threshold); a speed claim is also read at R = 1
and R = 5 readings an epoch (``train.evals_per_epoch``), each seed's crossing span at R being
``power.span_at`` of the typical crossing. A claim of several parts needs every undecided part decided for a
yes (the most seeds any of them needs) and one part for a no (the fewest). A part whose seeds show no spread
(every seed's value the same on both sides: ties at one reading, or at the ceiling) is planned with the
largest spread of its claim's other parts (:func:`with_spread`), and its line says so. The cost is the process minutes per
seed of the runs behind each side (a K-seed process's time / K, one core each), times the seeds to add, an
extra reading of success costing EVAL_SHARE of an epoch (an estimate: 20 eval episodes of 50 steps against 100
training episodes and their updates)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .power import Design, seeds_needed, span_at, undecidable_reason
from .stats import Answer

TARGET = 0.8  # power
MAX_SEEDS = 200  # a seed count past this is reported as out of reach
READINGS = (1, 5)  # readings of success an epoch tried for a speed
EVAL_SHARE = 0.03  # an extra reading's share of an epoch's process time (estimate, see the module text)


def reading_cost(readings: int) -> float:
    """A seed's process time at ``readings`` readings of success an epoch, relative to one reading."""
    return 1 + EVAL_SHARE * (readings - 1)
CLUSTER_CORES = 64  # the cluster the wall-time figure assumes: one seed a core


@dataclass(frozen=True)
class Need:
    """What would decide one comparison: ``seeds`` a side at ``readings`` an epoch (None: not decidable, then
    ``why``), the seeds to add on each side and the process minutes that costs."""

    seeds: int | None
    readings: int = 1
    add: tuple[int, int] = (0, 0)
    minutes: float = float("nan")  # process minutes of the seeds to add, both sides
    seed_minutes: float = float("nan")  # the longest side's minutes per seed (a cluster's wall time per wave)
    why: str = ""
    borrowed: bool = False  # planned with another part's spread (with_spread)


def with_spread(parts) -> list:
    """The claim's parts, each without a spread of its own (SD 0 with a finite estimate) given the largest SD of
    the others, marked ``borrowed_sd``; the rest as they are."""
    sds = [p.sd for p in parts if np.isfinite(p.sd) and p.sd > 0]
    if not sds:
        return list(parts)
    return [dataclasses.replace(p, sd=max(sds), borrowed_sd=True) if p.sd == 0 and np.isfinite(p.estimate) else p
            for p in parts]


def _design(p, readings: int) -> Design | None:
    if not (np.isfinite(p.estimate) and np.isfinite(p.sd) and p.sd > 0):
        return None
    if p.quantity == "speed":
        if readings == 1:
            sa, sb = (s if np.isfinite(s) else 0.0 for s in p.spans)
        else:
            sa = sb = span_at(p.steps_to, readings, p.epoch_steps)
            if not np.isfinite(sa):
                return None
        return Design(p.kind, p.threshold, p.estimate, p.sd, sa, sb)
    return Design(p.kind, p.threshold, p.estimate, p.sd)


def part_need(p, held: bool = True) -> Need | None:
    """None where the part is decided (yes, or a no that ``held``: not lost to the claim's Holm correction) or
    cannot be judged (no runs); else a :class:`Need`. At more readings an epoch than the runs had, the seeds are
    new ones (the committed ones were read less often): all n a side are added."""
    if p.answer in (Answer.YES, Answer.NO_RUNS, Answer.NO_TABLE) or p.answer is Answer.NO and held:
        return None
    if p.answer is Answer.NOT_REACHED:
        what = "; ".join(p.short_budget) or f"{p.labels[0]} or {p.labels[1]} has seeds short of success {p.cfg_threshold:g}"
        return Need(None, why=f"not decidable in this budget ({p.budget}): {what}")
    best, whys = None, []
    for r in READINGS if p.quantity == "speed" else (1,):
        d = _design(p, r)
        if d is None:
            whys.append("no spread to plan from")
            continue
        n = seeds_needed(d, TARGET, MAX_SEEDS, min_n=max(5, p.n))
        if n is None:
            whys.append(f"{r} reading{'s' if r > 1 else ''} an epoch: {undecidable_reason(d, TARGET, MAX_SEEDS)}")
            continue
        extra = reading_cost(r)
        add = (max(0, n - p.n_a), max(0, n - p.n_b)) if r == 1 else (n, n)
        ma, mb = (m * extra if np.isfinite(m) else float("nan") for m in p.seed_minutes)
        need = Need(n, r, add, add[0] * ma + add[1] * mb, max(ma, mb), borrowed=p.borrowed_sd)
        if best is None or need.minutes < best.minutes or not np.isfinite(best.minutes):
            best = need
    return best if best is not None else Need(None, why="; ".join(whys))


def claim_need(v) -> Need | None:
    """What decides the claim ``v`` (reports.claims.Verdict), or None where it is decided or has no runs."""
    if v.answer in (Answer.YES, Answer.NO, Answer.NO_RUNS, Answer.NO_TABLE):
        return None
    needs = [(p, part_need(p, held=i in v.no_parts)) for i, p in enumerate(with_spread(v.parts))]
    open_ = [(p, n) for p, n in needs if n is not None]
    if not open_:
        return None
    # a "no" needs one part: the cheapest part whose observed effect points to no
    nos = [n for p, n in open_ if n.seeds is not None and p.kind == "within" and abs(p.estimate) >= p.threshold
           or n.seeds is not None and p.kind == "greater" and p.estimate <= p.threshold]
    if nos:
        return min(nos, key=lambda n: n.minutes)
    if any(n.seeds is None for _, n in open_):
        return next(n for _, n in open_ if n.seeds is None)
    # a "yes" needs every open part: the most seeds any needs, on every side they read (each cell counted once)
    n, r = max(x.seeds for _, x in open_), max(x.readings for _, x in open_)
    extra = reading_cost(r)
    sides = {}
    for p, _ in open_:
        for label, have, m in zip(p.labels, (p.n_a, p.n_b), p.seed_minutes):
            sides[label] = (have if r == 1 else 0, m)
    add = sum(max(0, n - have) for have, _ in sides.values())
    minutes = sum(max(0, n - have) * m * extra for have, m in sides.values())
    return Need(n, r, (add, 0), float(minutes), max(m * extra for _, m in sides.values()),
                borrowed=any(x.borrowed for _, x in open_))


def line(need: Need | None, cores: int = CLUSTER_CORES) -> str:
    """The report's line for a claim's need."""
    if need is None:
        return ""
    if need.seeds is None:
        return f"undecided: {need.why}"
    added = sum(need.add) if sum(need.add) else None
    wall = ""
    if np.isfinite(need.minutes) and np.isfinite(need.seed_minutes):
        seeds = added if added else max(1, round(need.minutes / need.seed_minutes))
        wall = (f" ({need.minutes / 60:.1f} core-hours here, about {math.ceil(seeds / cores) * need.seed_minutes:.0f} "
                f"minutes on a cluster of {cores} cores)")
    r = f"{need.readings} reading{'s' if need.readings > 1 else ''} an epoch"
    spread = " (at the spread of the claim's other comparisons: a pair's seeds showed none)" if need.borrowed else ""
    return f"undecided: about {need.seeds} seeds a side at {r} decide it with {TARGET:.0%} power{wall}{spread}"


def fill(verdicts) -> None:
    """Set each undecided verdict's ``needs`` line (and each open part's) in place."""
    for v in verdicts:
        for p, q in zip(v.parts, with_spread(v.parts)):
            p.needs = line(part_need(q, held=False))
        v.needs = line(claim_need(v))
