"""The paper's claims, written out: each with the paper's own sentence, the quantity it is about (speed as env
steps to a success threshold, level as final success, smoothness as the object's jerk, stability as the
epoch-to-epoch spread of success), a rule with a threshold the paper's own numbers pass, and a verdict read
from the interval of a difference over seeds (reports.stats.difference).

A verdict is a value (:class:`Part`, :class:`Verdict`: the answer, the interval, the seeds, the quantity, the
resolution the speed was read at), rendered to text only at the end (:meth:`Part.text`, :meth:`Verdict.line`):

- "no runs: `make ...`" when a side has none;
- "success θ not reached in this budget" for a speed whose seeds did not all reach the threshold, unless the
  readings settle it anyway (a seed short of θ crosses, if ever, after its last reading, so a side short of θ
  can still read as slower than one that reached it early: reports.stats.read_log_ratio). A side that never
  left the chance floor is no exception: its line says so, and the same rule reads it;
- "too few seeds (n = 3)" below 5 seeds a side (the interval is still printed);
- else yes, no, or cannot tell. A claim of several parts says yes when every part says yes (each at 5 %: an
  intersection-union test needs no correction) and no when any part says no after Holm's correction over its
  parts (their one-sided p-values, reports.stats.p_beyond)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations

import numpy as np
import pandas as pd

from .paper import LABEL, OURS, PAPER_DEMO_SUCCESS, TASK_LABEL
from .stats import (NO, UNSURE, YES, Answer, Curves, common, difference, difference_method, final, holm, judge,
                    log_ratio_p, p_beyond, per_seed, read_log_ratio)
from .tables import AT_CHANCE_MARGIN, Context, _signed, _steps

# "Alike" in speed: the ratio of env steps to the threshold within 1/1.25 .. 1.25. Table 1's "almost the same
# learning speed" (ours against DDPGfD) is 241 / 240 min = 1.00 on Push and 272 / 268 = 1.01 on pick-and-place.
SPEED_BAND = 1.25
LEVEL_BAND = 0.05  # "alike" in final success: within ±0.05 (a 20-episode success rate moves in steps of 0.05)
DDPG_GAP = 0.3  # "very poor": ours' final - DDPG's final > 0.3 (Table 1: 1.00 - 0.39 = 0.61, 1.00 - 0.10 = 0.90)
STABILITY_EPOCHS = 5  # "poor stability": each seed's excess variance of raw success over its last this many epochs


@dataclass
class Side:
    """One group of a comparison: its success curves (runs, chance, budget) and, for quantities not read from
    them (the action jitter, the object's jerk and speed, a demo set's success rate), its per-seed values."""

    label: str
    task: str
    curves: Curves | None
    values: np.ndarray | None = None
    policy: bool = True  # a trained policy, read against the chance floor (not a demo set's fixed rate)


@dataclass
class Part:
    """One comparison of side a with side b: its answer and the evidence behind it, as data."""

    statement: str
    answer: Answer
    quantity: str = ""  # speed | final | values | floor
    kind: str = "greater"  # greater | within
    threshold: float = 0.0  # on the difference's scale (speed: log of the ratio)
    estimate: float = float("nan")
    lo: float = float("nan")
    hi: float = float("nan")
    n_a: int = 0
    n_b: int = 0
    method: str = ""
    span: float = float("nan")  # speed: median env steps between a crossing's reading and the one before it
    budget: str = ""
    notes: tuple[str, ...] = ()
    p_no: float = 1.0  # one-sided p-value of the "no" direction (Holm's input over a claim's parts)
    command: str = ""  # what makes the missing runs or table
    missing: tuple = ()  # the groups without runs
    cfg_threshold: float = 0.5  # the success threshold of a speed
    # what the seeds-needed estimate reads (reports.power): the per-seed SD on the quantity's scale, each side's
    # log span of a crossing (speed), each side's per-seed process minutes and the env steps of an epoch
    sd: float = float("nan")
    borrowed_sd: bool = False  # sd is another part's (reports.needs.with_spread): this one's seeds showed none
    spans: tuple[float, float] = (0.0, 0.0)
    seed_minutes: tuple[float, float] = (float("nan"), float("nan"))
    epoch_steps: float = float("nan")
    steps_to: float = float("nan")  # speed: the typical crossing, env steps
    labels: tuple[str, str] = ("", "")
    cells: tuple[str, str] = ("", "")  # the sides' grid cells (the seeds a decision would add go there)
    # speed: for each side with seeds short of the threshold, what budget it would take (budget_needed)
    short_budget: tuple[str, ...] = ()
    needs: str = ""  # reports.power: the seeds that would decide it (filled by decide_lines)

    def answer_text(self) -> str:
        return render_answer(self.answer, self.n, self.cfg_threshold, self.command)

    @property
    def n(self) -> int:
        return min(self.n_a, self.n_b)

    def text(self) -> str:
        """The evidence line: the interval and how it was read, the notes, the budget."""
        if self.answer in (Answer.NO_RUNS, Answer.NO_TABLE):
            return "; ".join(self.notes)
        if self.answer is Answer.NOT_REACHED:
            return "; ".join([*self.notes, self.budget])
        if self.quantity == "speed":
            point = "" if np.isnan(self.estimate) else f"{math.exp(self.estimate):.2f} "
            est = f"env-steps ratio {point}" + (f"[{math.exp(self.lo):.2f}, {math.exp(self.hi):.2f}]"
                                                 if not (np.isnan(self.lo) or np.isnan(self.hi)) else "(no interval)")
            how = (f"{self.method} on log env steps, each seed's crossing anywhere in the {_steps(self.span)} env "
                   "steps before the reading that found it")
        else:
            d = self.estimate
            digits = 4 if self.quantity in ("values", "stability") and np.isfinite(d) and 0 < abs(d) < 0.05 else 2
            f = f"{{:+.{digits}f}}"
            est = ("final − floor " if self.quantity == "floor" else "difference ") + f.format(d) + (f" [{f.format(self.lo)}, {f.format(self.hi)}]"
                                                 if np.isfinite(self.lo) and np.isfinite(self.hi) else " (no interval)")
            how = self.method
        return "; ".join([f"{est}, {how}", *self.notes, self.budget])


@dataclass
class Verdict:
    where: str  # "Table 1 (Figures 2-3)"
    sentence: str  # the paper's own words
    statement: str  # what is tested here
    rule: str  # quantity, rule and threshold, and the paper's numbers against it
    parts: list[Part]
    answer: Answer = Answer.UNSURE
    no_parts: tuple[int, ...] = ()  # the parts whose "no" survives Holm's correction
    needs: str = ""  # reports.power: what would decide it (filled by decide_lines)

    def __post_init__(self):
        self.answer, self.no_parts = all_of(self.parts)

    @property
    def n(self) -> int:
        return min((p.n for p in self.parts if p.answer is not Answer.NO_RUNS), default=0)

    def answer_text(self) -> str:
        if len(self.parts) == 1:
            return self.parts[0].answer_text()
        p0 = self.parts[0]
        if self.answer in (Answer.NO_RUNS, Answer.NO_TABLE):
            return next(p.answer_text() for p in self.parts if p.answer is self.answer)
        n = min(p.n for p in self.parts if p.answer is Answer.TOO_FEW) if self.answer is Answer.TOO_FEW else 0
        return render_answer(self.answer, n, p0.cfg_threshold, p0.command)

    @property
    def detail(self) -> str:
        if len(self.parts) == 1:
            return self.parts[0].text()
        if self.answer is Answer.NO_RUNS:
            labels = list(dict.fromkeys(m for p in self.parts for m in p.missing))
            return f"no runs of {', '.join(labels)}"
        held = f"Holm-corrected over {len(self.parts)} parts: " if self.answer is NO else ""
        return held + "; ".join(f"{p.statement}: {p.answer_text()} ({p.text()})" for p in self.parts)

    def line(self) -> str:
        needs = f" — {self.needs}" if self.needs else ""
        return f"- {self.statement} — {self.rule}: **{self.answer_text()}** ({self.detail}){needs}"


def render_answer(answer: Answer, n: int = 0, threshold: float = 0.5, command: str = "") -> str:
    """An answer as the report prints it."""
    if answer is Answer.TOO_FEW:
        return f"too few seeds (n = {n})"
    if answer is Answer.NO_RUNS:
        return f"no runs: `{command}`"
    if answer is Answer.NO_TABLE:
        return f"no trajectory table: `{command}`"
    if answer is Answer.NOT_REACHED:
        return f"success {threshold:g} not reached in this budget"
    return answer.value


def all_of(parts: list[Part]) -> tuple[Answer, tuple[int, ...]]:
    """The answer of comparisons that must all hold: no runs (or no table) where a part lacks them; too few
    seeds where a part has too few; no where a part's "no" survives Holm's correction over the parts; yes where
    every part says yes; else not reached where a speed's seeds fell short, and cannot tell."""
    answers = [p.answer for p in parts]
    for first in (Answer.NO_RUNS, Answer.NO_TABLE, Answer.TOO_FEW):
        if first in answers:
            return first, ()
    rejected = holm([p.p_no if p.answer is not Answer.TOO_FEW else 1.0 for p in parts], 0.05 / 2)
    nos = tuple(i for i, (r, p) in enumerate(zip(rejected, parts)) if r and p.answer is NO)
    if nos:
        return NO, nos
    if all(a is YES for a in answers):
        return YES, ()
    if Answer.NOT_REACHED in answers:
        return Answer.NOT_REACHED, ()
    return UNSURE, ()


# ---- comparisons -------------------------------------------------------------------------------------------

def _budget(*cs: Curves) -> str:
    """The seeds, epochs and env steps a comparison was judged on (a side's env steps: its seeds' mean)."""
    steps = np.nanmean([_end_steps(c) for c in cs])
    return f"{' vs '.join(str(c.n) for c in cs)} seeds × {len(cs[0].epochs)} epochs, {_steps(steps)} env steps per seed"


def _end_steps(c: Curves) -> float:
    return float(np.nanmean(c.env_steps[:, -1]))


def _seed_minutes(c: Curves) -> float:
    """Minutes of process time per seed over the whole run (a K-seed process's time / K, one core each)."""
    return float(np.nanmean(c.wall_time_s[:, -1])) / 60.0


def stability(c: Curves, epochs: int = STABILITY_EPOCHS) -> np.ndarray:
    """(seeds,) each seed's excess variance of raw success over its last ``epochs`` epochs: their variance minus
    the binomial variance p(1 - p) / E that E eval episodes give a rate p (its mean there), so that a method
    is not called unstable for succeeding less often (reports.claims, Table 2)."""
    last = c.raw[:, -min(epochs, c.raw.shape[1]):]
    p = last.mean(axis=1)
    e = c.eval_episodes if np.isfinite(c.eval_episodes) and c.eval_episodes > 0 else np.inf
    return last.var(axis=1, ddof=1) - p * (1 - p) / e


def budget_needed(label: str, c: Curves, cfg) -> str:
    """What a side whose seeds fall short of the threshold would need: env steps to it extrapolated from its
    seeds' slope of success over their last 5 epochs (reports.stats.plateau_slope), or why no rate extrapolates."""
    from .stats import aggregate, plateau_slope

    steps = _end_steps(c)
    per_epoch = steps / len(c.epochs)
    level = aggregate(final(c.raw, cfg.final_window), cfg)
    slope, lo, _ = plateau_slope(c, cfg)
    minutes = _seed_minutes(c)
    if not (np.isfinite(lo) and lo > 0):
        return (f"{label}: success {level:.2f} after {_steps(steps)} env steps and not shown rising over its last 5 "
                f"epochs (slope {slope:+.3f} [{lo:+.3f}, …] an epoch): no rate to extrapolate a budget from")
    at_end = level + slope * (min(cfg.final_window, len(c.epochs)) - 1) / 2  # the final window's mean sits mid-window
    more = max(0.0, (cfg.threshold - at_end) / slope) * per_epoch
    total = steps + more
    return (f"{label}: success {level:.2f} after {_steps(steps)} env steps, rising {slope:+.3f} an epoch: about "
            f"{_steps(total)} env steps to {cfg.threshold:g} at that rate (about {minutes * total / steps / 60:.1f} "
            f"process hours a seed here; an extrapolation)")


def _nanmedian(x) -> float:
    """The median of the finite values; nan (and no warning) where none is: no seed crossed."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if len(x) else float("nan")


def _pooled_sd(xa: np.ndarray, xb: np.ndarray) -> float:
    xa, xb = xa[np.isfinite(xa)], xb[np.isfinite(xb)]
    dof = len(xa) + len(xb) - 2
    if dof < 1:
        return float("nan")
    # each group's squares about its own mean (none for a group of one, whose ddof=1 variance is nan)
    return float(math.sqrt(sum(float(np.sum((x - x.mean()) ** 2)) for x in (xa, xb) if len(x)) / dof))


def _p_no(kind: str, threshold: float, one_sided) -> float:
    """The one-sided p-value of a part's "no": below ``threshold`` (greater), or outside the band (within: the
    smaller of its two sides, which exclude each other)."""
    if kind == "greater":
        return one_sided(threshold, "below")
    return min(one_sided(threshold, "above"), one_sided(-threshold, "below"))


def compare(ctx: Context, a: Side, b: Side, q: str, kind: str, threshold: float, make: str, statement: str,
            values_make: str = "") -> Part:
    """One comparison of ``a`` with ``b`` on quantity ``q``: "speed" (log env steps to ``cfg.threshold``, read
    as the ratio a / b), "final" (success), "stability" (the SD of success over the last epochs) or "values"
    (the sides' own per-seed values). ``kind`` "greater": a - b > threshold (speed: a / b > exp(threshold));
    "within": |a - b| < threshold. ``values_make``: the command that makes the values where runs have none (the
    trajectory table). A side not above the chance floor is compared like any other; the line says so."""
    cfg = ctx.cfg
    base = dict(statement=statement, kind=kind, threshold=threshold, cfg_threshold=cfg.threshold,
                labels=(a.label, b.label))
    missing = [s.label for s in (a, b) if s.curves is None]
    if missing:
        return Part(answer=Answer.NO_RUNS, notes=(f"no runs of {' or '.join(missing)}",), command=make,
                    missing=tuple(missing), quantity=q, **base)
    if q == "values" and (a.values is None or b.values is None):
        lacking = " or ".join(s.label for s in (a, b) if s.values is None)
        return Part(answer=Answer.NO_TABLE, notes=(f"no trajectories of {lacking}",), command=values_make,
                    quantity=q, **base)
    ca, cb = common(a.curves, b.curves)
    notes = []
    for s, c in ((a, ca), (b, cb)):
        if not s.policy:
            continue
        ch = ctx.chance(c, s.task)
        if ch.known and not ch.above:
            notes.append(f"{s.label} {'at' if ch.at else 'not shown above'} chance in {_steps(_end_steps(c))} "
                         f"env steps (final − floor {_signed(ch.diff)} [{_signed(ch.lo)}, {_signed(ch.hi)}], paired)")
    qa, qb = per_seed(ca, cfg), per_seed(cb, cfg)
    if q == "values":
        xa, xb = np.asarray(a.values, float), np.asarray(b.values, float)
    elif q == "stability":
        xa, xb = stability(ca), stability(cb)
    else:
        col = "steps_to" if q == "speed" else q
        xa, xb = qa[col].to_numpy(float), qb[col].to_numpy(float)
    base.update(quantity=q, n_a=len(xa), n_b=len(xb), budget=_budget(ca, cb), cells=(ca.cell, cb.cell),
                seed_minutes=(_seed_minutes(ca), _seed_minutes(cb)), epoch_steps=float(np.nanmean(np.diff(
                    ca.env_steps[0], prepend=0))), method=difference_method(len(xa), len(xb), cfg))
    if q == "speed":  # seeds short of the threshold cross, if ever, after their last reading (reports.stats)
        ba, bb = qa["steps_before"].to_numpy(float), qb["steps_before"].to_numpy(float)
        short = [f"{s.label}: {int(np.isnan(x).sum())} of {len(x)} seeds short of success {cfg.threshold:g}, "
                 "read as crossing after their last reading" for s, x in ((a, xa), (b, xb)) if np.isnan(x).any()]
        base["short_budget"] = tuple(budget_needed(s.label, c, cfg) for s, c, x in ((a, ca, xa), (b, cb, xb))
                                     if np.isnan(x).any())
        d, lo, hi = read_log_ratio(xa, ba, xb, bb, cfg)
        p_no = _p_no(kind, threshold, lambda t, side: log_ratio_p(xa, ba, xb, bb, t, side, cfg))
        with np.errstate(divide="ignore", invalid="ignore"):
            spans = tuple(_nanmedian(np.where(b_ > 0, np.log(x / b_), np.nan)) for x, b_ in ((xa, ba), (xb, bb)))
            la, lb = np.log(xa), np.log(xb)
        span = _nanmedian(np.concatenate([qa["steps_to"] - qa["steps_before"], qb["steps_to"] - qb["steps_before"]]))
        base.update(span=span, spans=spans, sd=_pooled_sd(la, lb), steps_to=_nanmedian(np.concatenate([xa, xb])))
        notes = short + notes
    else:
        d, lo, hi = difference(xa, xb, cfg)
        p_no = _p_no(kind, threshold, lambda t, side: p_beyond(xa, xb, t, side, cfg))
        base.update(sd=_pooled_sd(xa, xb))
        short = []
    answer = judge(lo, hi, threshold, kind, len(xa), len(xb), cfg)
    if short and answer not in (YES, NO) and answer is not Answer.TOO_FEW:
        answer = Answer.NOT_REACHED  # the seeds that reached it do not settle the claim
    return Part(answer=answer, estimate=d, lo=lo, hi=hi, p_no=p_no, notes=tuple(notes), **base)


def at_floor(ctx: Context, s: Side, make: str, statement: str) -> Part:
    """``s`` at the chance floor: each seed's final success minus the floor's on its own eval episodes (paired),
    yes when the interval lies inside ±AT_CHANCE_MARGIN, no when it lies wholly above it."""
    base = dict(statement=statement, quantity="floor", kind="within", threshold=AT_CHANCE_MARGIN,
                cfg_threshold=ctx.cfg.threshold, labels=(s.label, "the chance floor"))
    if s.curves is None:
        return Part(answer=Answer.NO_RUNS, notes=(f"no runs of {s.label}",), command=make, missing=(s.label,), **base)
    ch = ctx.chance(s.curves, s.task)
    budget = _budget(s.curves)
    if not ch.known:
        return Part(answer=Answer.UNSURE, notes=(f"chance floor: {ch.state}",), budget=budget, **base)
    answer = judge(ch.lo, ch.hi, AT_CHANCE_MARGIN, "within", s.curves.n, s.curves.n, ctx.cfg)
    return Part(answer=answer, estimate=ch.diff, lo=ch.lo, hi=ch.hi, n_a=s.curves.n, n_b=s.curves.n,
                method="paired t (trimmed from 5 seeds) on final − floor", budget=budget,
                notes=(f"{s.label} final − floor on its own eval episodes",), **base)


# ---- the paper's sentences ---------------------------------------------------------------------------------

T1_SAME = "In fact, we have achieved almost the same learning speed as DDPGfD."
T1_GAIL = ("Furthermore, because our method does not need to learn a reward function like GAIL, it has a faster "
           "learning speed than GAIL.")
T1_GAIL_DEMOS = ("GAIL can only learn a strategy similar to the demonstrations, and cannot outperform the "
                 "demonstrations.")
T1_DDPG = ("Due to lack of clear reward signals guiding the learning of the agent, it is evident that the learning "
           "effect of DDPG with random sampling is very poor.")
T1_HER = ("The learning speed of DDPG with HER mechanism slows down markedly in the pick-and-place task, which is "
          "more difficult than the push task.")
T2_FD = ("The DDPGfD method, which has similar performance with our method in the above experiment, has a poor "
         "stability and even has a performance degradation in the pick-and-place task due to the lack of "
         "high-quality demonstrations.")
T2_BEST = "In contrast, our method still achieves the best performance with low-quality demonstrations."
T2_LOW = ("Our method reduces the requirement for high-quality demonstrations: with low-quality demonstrations it "
          "learns as it does with high-quality ones.")
COUNT_HIGH = ("When the number of demonstrations is 200, 2000, 20000, three learning curves rise rapidly with almost "
              "identical shapes. In contrast, the rising speed of the learning curve slows down obviously when the "
              "number is 20.")
COUNT_LOW = ("When the number of demonstrations is 2000, 20000, these two learning curves are almost identical and "
             "rise rapidly. In contrast, the rising speed of learning curve slows down obviously when the number is "
             "20. And when the number of demonstrations is 200, the rising speed lies between the 20 and 2000 groups.")
RATIO_HIGH = ("The curves show that when the sampling ratio between demonstrations and experiences is between 3:1 and "
              "1:7, there is almost no difference in the learning curves. Only when the ratio is 7:1, the rising "
              "speed of the learning curve decreases slightly, but this difference can be negligible.")
RATIO_LOW = ("The results show that for the push task, changing the sampling ratio between demonstrations and "
             "experiences does not affect the learning process of the agent. For the more difficult task, "
             "pick-and-place, when the ratio is 7:1, the learning curve rises at the slowest speed, and there is "
             "still a certain gap of success rate compared with the others.")
LAM_ACTION = "... and larger the action loss parameter λ is, the smoother the action is."
LAM_OBJECT = ("It is evident that the method without action loss has obvious vibrations during the operation "
              "process, especially in the target area.")
LAM_SPEED = "We can see that as the parameter λ increases, the moving speed of the object gradually slows down."
LAM_FAIL = ("When λ is too big, the end of the manipulator moves too slowly to complete the task within the expected "
            "number of steps.")

FIGS = "the paper gives curves, no numbers"


def _speed_rule(cfg, what: str, paper: str) -> str:
    return f"speed: env steps to success {cfg.threshold:g}, {what} (paper: {paper})"


def _alike(cfg) -> str:
    return f"ratio within {1 / SPEED_BAND:.2f}–{SPEED_BAND:.2f}"


def _final_rule(cfg, what: str, paper: str) -> str:
    return f"level: final success (mean of the last {cfg.final_window} epochs), {what} (paper: {paper})"


# ---- Tables 1-2 --------------------------------------------------------------------------------------------

def table_claims(ctx: Context, g1: dict, g2: dict, demo_rates: dict | None = None) -> list[Verdict]:
    """``demo_rates``: {(task, quality): the demo set's success rate} of the runs (the tidy table's
    ``demo_success_rate``); the paper's where a set has none."""
    cfg, out = ctx.cfg, []
    w1, w2 = "Table 1 (Figures 2-3)", "Table 2 (Figures 4-5)"
    make1, make2 = ctx.make("table1"), ctx.make("table2")
    rates = {**PAPER_DEMO_SUCCESS, **(demo_rates or {})}

    def side(g, task, algo, label=None):
        return Side(label or LABEL[algo], task, g[task].get(algo))

    def one(w, sentence, st, rule, a, b, q, kind="greater", threshold=0.0, make=make1):
        """A claim of one comparison, ``st`` its statement and its part's."""
        return Verdict(w, sentence, st, rule, [compare(ctx, a, b, q, kind, threshold, make, st)])

    for task, T in TASK_LABEL.items():
        paper = {"push": "ours / DDPGfD 241 / 240 min = 1.00", "pick_and_place": "272 / 268 min = 1.01"}[task]
        out.append(one(w1, T1_SAME, f"{T}: ours ≈ DDPGfD in speed", _speed_rule(cfg, _alike(cfg), paper),
                       side(g1, task, OURS), side(g1, task, "ddpgfd"), "speed", "within", math.log(SPEED_BAND)))
    for task, T in TASK_LABEL.items():
        paper = {"push": "600 / 241 min = 2.5", "pick_and_place": "630 / 272 min = 2.3"}[task]
        out.append(one(w1, T1_GAIL, f"{T}: ours faster than GAIL", _speed_rule(cfg, "ratio GAIL / ours > 1", paper),
                       side(g1, task, "gail"), side(g1, task, OURS), "speed"))
    for task, T in TASK_LABEL.items():
        gail = g1[task].get("gail")
        rate = rates.get((task, "high"), float("nan"))
        demo = Side(f"the demos ({rate:.3f})", task, gail, None if gail is None else np.full(gail.n, rate), policy=False)
        mine = Side("GAIL", task, gail, None if gail is None else final(gail.raw, cfg.final_window))
        paper = {"push": "0.996 − 0.86 = 0.14", "pick_and_place": "0.985 − 0.89 = 0.10"}[task]
        out.append(one(w1, T1_GAIL_DEMOS, f"{T}: GAIL below the demonstrations",
                       _final_rule(cfg, "the demo set's success rate − GAIL's > 0", paper), demo, mine, "values"))
    for task, T in TASK_LABEL.items():
        st = f"{T}: DDPG very poor"
        gap = {"push": "1.00 − 0.39 = 0.61", "pick_and_place": "1.00 − 0.10 = 0.90"}[task]
        floor = at_floor(ctx, side(g1, task, "ddpg"), make1, "DDPG at the chance floor")
        parts = [floor] if floor.answer is YES else [compare(ctx, side(g1, task, OURS), side(g1, task, "ddpg"), "final",
                                                            "greater", DDPG_GAP, make1, st)]
        out.append(Verdict(w1, T1_DDPG, st, f"level: DDPG at the chance floor (paired final − floor inside "
                                            f"±{AT_CHANCE_MARGIN:g}), else final success, ours − DDPG > {DDPG_GAP} "
                                            f"(paper: {gap})", parts))
    out.append(one(w1, T1_HER, "DDPG+HER slower on pick-and-place than on push",
                   _speed_rule(cfg, "ratio pick-and-place / push > 1", "482 / 285 min = 1.7"),
                   side(g1, "pick_and_place", "ddpg_her", "DDPG+HER pick-and-place"),
                   side(g1, "push", "ddpg_her", "DDPG+HER push"), "speed"))
    ours2, fd2 = side(g2, "pick_and_place", OURS), side(g2, "pick_and_place", "ddpgfd")
    out.append(one(w2, T2_FD, "Pick-and-place, low-quality demos: DDPGfD below ours",
                   _final_rule(cfg, "ours − DDPGfD > 0", "best 1.00 − 0.87 = 0.13"), ours2, fd2, "final", make=make2))
    out.append(one(w2, T2_FD, "Pick-and-place, low-quality demos: DDPGfD less stable than ours",
                   f"stability: each seed's variance of success over its last {STABILITY_EPOCHS} epochs beyond its "
                   f"eval episodes' binomial variance, DDPGfD − ours > 0 ({FIGS})", fd2, ours2, "stability",
                   make=make2))
    for task, T in TASK_LABEL.items():
        st = f"{T}, low-quality demos: ours best of all methods"
        others = ("gail", "ddpg", "ddpg_her", "ddpgfd")
        out.append(Verdict(w2, T2_BEST, st, _final_rule(cfg, "ours − each other method > 0",
                                                        {"push": "1.00 against at most 1.00",
                                                         "pick_and_place": "1.00 against at most 0.99"}[task]),
                           [compare(ctx, side(g2, task, OURS), side(g2, task, a), "final", "greater", 0.0, make2,
                                    f"ours above {LABEL[a]}") for a in others]))
    for task, T in TASK_LABEL.items():
        st = f"{T}: ours with low-quality demos ≈ with high-quality demos"
        hi_, lo_ = side(g1, task, OURS, "ours, high-quality demos"), side(g2, task, OURS, "ours, low-quality demos")
        out.append(Verdict(w2, T2_LOW, st, f"final success within ±{LEVEL_BAND:g} and speed {_alike(cfg)} "
                                           f"(paper: best 1.00 and 1.00, {'245 / 241' if task == 'push' else '277 / 272'} min)",
                           [compare(ctx, lo_, hi_, "final", "within", LEVEL_BAND, f"{make1} and {make2}", "final alike"),
                            compare(ctx, lo_, hi_, "speed", "within", math.log(SPEED_BAND), f"{make1} and {make2}",
                                    "speed alike")]))
    return out


# ---- Figures 6-13 ------------------------------------------------------------------------------------------

def _alike_parts(ctx, task, g, names, label, make) -> list[Part]:
    return [compare(ctx, Side(label(a), task, g.get(a)), Side(label(b), task, g.get(b)), "speed", "within",
                    math.log(SPEED_BAND), make, f"{label(a)} ≈ {label(b)}") for a, b in combinations(names, 2)]


def _slower(ctx, task, g, a, b, label, make) -> Part:
    return compare(ctx, Side(label(a), task, g.get(a)), Side(label(b), task, g.get(b)), "speed", "greater", 0.0, make,
                   f"{label(a)} slower than {label(b)}")


def count_claims(ctx: Context, groups: dict) -> list[Verdict]:
    cfg, out, make = ctx.cfg, [], ctx.make("demos")
    label = lambda n: f"{n} demos"  # noqa: E731
    slower = _speed_rule(cfg, "ratio 20 / 2000 > 1", FIGS)
    for task, fig in (("push", 6), ("pick_and_place", 7)):
        g, T, w = groups.get((task, "high"), {}), TASK_LABEL[task], "Figures 6-7 (number of demos, high quality)"
        out.append(Verdict(w, COUNT_HIGH, f"{T} (Figure {fig}): 200, 2000 and 20000 demos alike in speed",
                           _speed_rule(cfg, f"every pair's {_alike(cfg)}", FIGS),
                           _alike_parts(ctx, task, g, (200, 2000, 20000), label, make)))
        out.append(Verdict(w, COUNT_HIGH, f"{T} (Figure {fig}): 20 demos slower than 2000", slower,
                           [_slower(ctx, task, g, 20, 2000, label, make)]))
    for task, fig in (("push", 8), ("pick_and_place", 9)):
        g, T, w = groups.get((task, "low"), {}), TASK_LABEL[task], "Figures 8-9 (number of demos, low quality)"
        out.append(Verdict(w, COUNT_LOW, f"{T} (Figure {fig}): 2000 and 20000 demos alike in speed",
                           _speed_rule(cfg, _alike(cfg), FIGS), _alike_parts(ctx, task, g, (2000, 20000), label, make)))
        out.append(Verdict(w, COUNT_LOW, f"{T} (Figure {fig}): 20 demos slower than 2000", slower,
                           [_slower(ctx, task, g, 20, 2000, label, make)]))
        out.append(Verdict(w, COUNT_LOW, f"{T} (Figure {fig}): 200 demos between 20 and 2000 in speed",
                           _speed_rule(cfg, "ratios 200 / 2000 > 1 and 20 / 200 > 1", FIGS),
                           [_slower(ctx, task, g, 200, 2000, label, make), _slower(ctx, task, g, 20, 200, label, make)]))
    return out


def ratio_claims(ctx: Context, groups: dict) -> list[Verdict]:
    cfg, out, make = ctx.cfg, [], ctx.make("ratio")
    label = lambda r: f"{r}"  # noqa: E731
    middle = ("3:1", "1:1", "1:3", "1:7")
    pairs = _speed_rule(cfg, f"every pair's {_alike(cfg)}", FIGS)
    for task, fig in (("push", 10), ("pick_and_place", 11)):
        g, T, w = groups.get((task, "high"), {}), TASK_LABEL[task], "Figures 10-11 (demo:agent ratio, high quality)"
        out.append(Verdict(w, RATIO_HIGH, f"{T} (Figure {fig}): ratios 3:1 … 1:7 alike in speed", pairs,
                           _alike_parts(ctx, task, g, middle, label, make)))
        out.append(Verdict(w, RATIO_HIGH, f"{T} (Figure {fig}): 7:1 slower than 1:1",
                           _speed_rule(cfg, "ratio 7:1 / 1:1 > 1", FIGS), [_slower(ctx, task, g, "7:1", "1:1", label, make)]))
    w = "Figures 12-13 (demo:agent ratio, low quality)"
    g = groups.get(("push", "low"), {})
    out.append(Verdict(w, RATIO_LOW, "Push (Figure 12): every ratio alike in speed, 7:1 … 1:7", pairs,
                       _alike_parts(ctx, "push", g, ("7:1",) + middle, label, make)))
    g = groups.get(("pick_and_place", "low"), {})
    out.append(Verdict(w, RATIO_LOW, "Pick-and-place (Figure 13): ratios 3:1 … 1:7 alike in speed", pairs,
                       _alike_parts(ctx, "pick_and_place", g, middle, label, make)))
    out.append(Verdict(w, RATIO_LOW, "Pick-and-place (Figure 13): 7:1 the slowest",
                       _speed_rule(cfg, "ratio 7:1 / r > 1 for every other r", FIGS),
                       [_slower(ctx, "pick_and_place", g, "7:1", r, label, make) for r in middle]))
    out.append(Verdict(w, RATIO_LOW, "Pick-and-place (Figure 13): 7:1's final success below every other ratio's",
                       _final_rule(cfg, "r − 7:1 > 0 for every other r", FIGS),
                       [compare(ctx, Side(r, "pick_and_place", g.get(r)), Side("7:1", "pick_and_place", g.get("7:1")),
                                "final", "greater", 0.0, make, f"7:1 below {r}") for r in middle]))
    return out


# ---- Figures 14-15 -----------------------------------------------------------------------------------------

def lambda_claims(ctx: Context, lam: dict, traj: pd.DataFrame | None, traj_missing: str) -> list[Verdict]:
    """``lam``: grid_table's λ groups ({"success": ..., "jitter": ...}); ``traj``: trajectories.per_run's table or
    None, then ``traj_missing`` says how to make it."""
    cfg, make, task = ctx.cfg, ctx.make("lambda"), "pick_and_place"
    succ, jit = lam["success"].get((task, "high"), {}), lam["jitter"].get((task, "high"), {})
    lams = sorted(set(succ) | {"0", "1", "5", "10"}, key=float)
    w = "Figures 14-15 (action loss λ, pick-and-place)"

    def values(lamv, what):
        if what == "jitter":
            j = jit.get(lamv)
            return final(j.raw, cfg.final_window) if j is not None else None
        if traj is None:
            return None
        r = traj[traj["action_l2"] == lamv]
        return r[what].to_numpy(float) if len(r) else None

    def pair(a, b, what, label):
        return compare(ctx, Side(f"λ = {a}", task, succ.get(a), values(a, what)),
                       Side(f"λ = {b}", task, succ.get(b), values(b, what)), "values", "greater", 0.0, make,
                       f"{label} at λ = {a} > at λ = {b}", traj_missing)

    def falls(what, label):
        return [pair(a, b, what, label) for a, b in zip(lams, lams[1:])]

    order = " > ".join(f"λ = {x}" for x in lams)
    out = [
        Verdict(w, LAM_ACTION, "Action jitter falls as λ grows",
                f"smoothness of the action: final action jitter, {order} for each consecutive pair ({FIGS})",
                falls("jitter", "action jitter")),
        Verdict(w, LAM_OBJECT, "The object moves less smoothly without the action loss (λ = 0) than with it",
                f"smoothness of the object: mean |jerk| over the last epoch's eval episodes with the goal in the air, "
                f"λ = 0 above every λ > 0 ({FIGS})", [pair(lams[0], b, "jerk", "object |jerk|") for b in lams[1:]]),
        Verdict(w, LAM_SPEED, "The object moves more slowly as λ grows (Figure 15)",
                f"speed: the object's mean speed while moving, {order} for each consecutive pair ({FIGS})",
                falls("speed", "object speed")),
    ]
    big = lams[-1]
    st = f"λ = {big} finishes less often than λ = 1"
    out.append(Verdict(w, LAM_FAIL, st, _final_rule(cfg, f"λ = 1 − λ = {big} > 0", FIGS),
                       [compare(ctx, Side("λ = 1", task, succ.get("1")), Side(f"λ = {big}", task, succ.get(big)), "final",
                                "greater", 0.0, make, st)]))
    return out


# ---- every claim ----------------------------------------------------------------------------------------------

def all_claims(df: pd.DataFrame, ctx: Context, per_run: pd.DataFrame | None = None, traj_missing: str = "",
               demo_rates: dict | None = None) -> list[Verdict]:
    """Every claim of the paper from a tidy table (reports.gather), as the report judges them."""
    from . import tables

    _, g1 = tables.method_table(df, "table1", ctx)
    _, g2 = tables.method_table(df, "table2", ctx)
    gd = tables.grid_table(df, "demos", ctx)[1]
    gr = tables.grid_table(df, "ratio", ctx)[1]
    gj = tables.grid_table(df, "lambda", ctx, per_run)[1]
    return (table_claims(ctx, g1, g2, demo_rates) + count_claims(ctx, gd) + ratio_claims(ctx, gr)
            + lambda_claims(ctx, gj, per_run, traj_missing))


# ---- output ------------------------------------------------------------------------------------------------

def intro(cfg) -> str:
    return (f"Each claim: the paper's sentence, what is tested here (the quantity, the rule and its threshold, and the "
            f"paper's own numbers against it), and the verdict, read from the {cfg.ci:.0%} interval of a difference "
            f"over seeds (Welch's t below {cfg.iqm_from} seeds a side, Yuen's trimmed t from {cfg.iqm_from}, Welch's on "
            f"the raw values where ties leave a side's trimmed values without spread; their coverage is simulated in "
            f"tests/test_stats.py). A yes or no needs {cfg.verdict_seeds} seeds a side; below that the verdict is "
            f"\"too few seeds (n = …)\" and the interval is still shown. A claim of several parts says yes when every "
            f"part does, and no when a part's no survives Holm's correction over the parts. A side that did not leave "
            f"the chance floor is compared like any other, and its line says so; a speed whose seeds fell short of "
            f"success {cfg.threshold:g} reads them as crossing after their last reading. The budget each verdict was "
            f"judged on follows its interval; an undecided claim says what would decide it.")


def markdown(verdicts: list[Verdict], cfg) -> str:
    lines = ["## The paper's claims", "", "Reproduces: the paper's qualitative claims about Tables 1-2 and Figures 6-15",
             "", intro(cfg)]
    where = sentence = None
    for v in verdicts:
        if v.where != where:
            where, sentence = v.where, None
            lines += ["", f"### {v.where}"]
        if v.sentence != sentence:
            sentence = v.sentence
            lines += ["", f"> {v.sentence}", ""]
        lines.append(v.line())
    return "\n".join(lines) + "\n"


def frame(verdicts: list[Verdict]) -> pd.DataFrame:
    """One row per claim: ``verdict`` the answer's value (yes, no, cannot tell, too few seeds, not reached, no
    runs, no trajectory table), ``answer`` as printed; ``short`` is the detail of a one-comparison claim, else how
    many comparisons it has; ``needs`` what would decide an undecided claim."""
    return pd.DataFrame([{"where": v.where, "statement": v.statement, "rule": v.rule, "verdict": v.answer.value,
                          "answer": v.answer_text(), "seeds": v.n,
                          "short": v.detail if len(v.parts) == 1 or v.answer is Answer.NO_RUNS else
                          f"{len(v.parts)} comparisons: see the report",
                          "detail": v.detail, "needs": v.needs, "sentence": v.sentence} for v in verdicts])


def html(verdicts: list[Verdict], cfg, esc) -> str:
    out = [f"<p class='note'>{esc(intro(cfg))}</p>"]
    where = sentence = None
    for v in verdicts:
        if v.where != where:
            if where is not None:
                out.append("</ul>")
            where, sentence = v.where, None
            out.append(f"<h3>{esc(v.where)}</h3>")
        if v.sentence != sentence:
            if sentence is not None:
                out.append("</ul>")
            sentence = v.sentence
            out.append(f"<blockquote>{esc(v.sentence)}</blockquote><ul>")
        css = v.answer.value if v.answer in (YES, NO) else "other"
        needs = f" <small><i>{esc(v.needs)}</i></small>" if v.needs else ""
        out.append(f"<li>{esc(v.statement)} — <small>{esc(v.rule)}</small>: <b class='{css}'>{esc(v.answer_text())}</b> "
                   f"<small>({esc(v.detail)})</small>{needs}</li>")
    if verdicts:
        out.append("</ul>")
    return "".join(out)
