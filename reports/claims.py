"""The paper's claims, written out: each with the paper's own sentence, the quantity it is about (speed as env
steps to a success threshold, level as best or final success, smoothness as the object's jerk), a rule with a
threshold the paper's own numbers pass, and a verdict read from the interval of a difference over seeds
(reports.stats.difference).

A verdict is, in this order: "no runs: `make ...`" when a side has none; "at chance in this budget" when a side
is at the chance floor (reports.tables.Context.chance), since a comparison with a method that has not left
chance says nothing about the method; "success θ not reached in this budget" for a speed whose seeds did not
all reach the threshold, unless the readings settle it anyway (a seed short of θ crosses, if ever, after its
last reading, so a side short of θ can still read as slower than one that reached it early:
reports.stats.read_log_ratio); "too few seeds (n = 3)" below 5 seeds a side (the interval is still printed);
else yes, no, or cannot tell."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import combinations

import numpy as np
import pandas as pd

from .paper import LABEL, OURS, TASK_LABEL, TASKS
from .stats import (AT_CHANCE, NO, UNSURE, YES, Curves, common, difference, difference_method, final, judge,
                    no_runs, not_reached, per_seed, read_log_ratio)
from .tables import Context, _signed, _steps

# "Alike" in speed: the ratio of env steps to the threshold within 1/1.25 .. 1.25. Table 1's "almost the same
# learning speed" (ours against DDPGfD) is 241 / 240 min = 1.00 on Push and 272 / 268 = 1.01 on pick-and-place.
SPEED_BAND = 1.25
DDPG_GAP = 0.3  # "very poor": ours' best - DDPG's best > 0.3 (Table 1: 1.00 - 0.39 = 0.61, 1.00 - 0.10 = 0.90)


@dataclass
class Side:
    """One group of a comparison: its success curves (runs, chance, budget) and, for quantities not read from
    them (the action jitter, the object's jerk and speed), its per-seed values."""

    label: str
    task: str
    curves: Curves | None
    values: np.ndarray | None = None


@dataclass
class Part:
    statement: str
    answer: str
    detail: str
    estimate: float = float("nan")
    lo: float = float("nan")
    hi: float = float("nan")
    missing: tuple = ()  # the groups without runs


@dataclass
class Verdict:
    where: str  # "Table 1 (Figures 2-3)"
    sentence: str  # the paper's own words
    statement: str  # what is tested here
    rule: str  # quantity, rule and threshold, and the paper's numbers against it
    answer: str
    detail: str
    parts: list[Part] = field(default_factory=list)

    def line(self) -> str:
        return f"- {self.statement} — {self.rule}: **{self.answer}** ({self.detail})"


# ---- comparisons -------------------------------------------------------------------------------------------

def _budget(a: Curves, b: Curves) -> str:
    steps = np.nanmean([np.nanmean(a.env_steps[:, -1]), np.nanmean(b.env_steps[:, -1])])
    return f"{a.n} vs {b.n} seeds × {len(a.epochs)} epochs, {_steps(steps)} env steps per seed"


def compare(ctx: Context, a: Side, b: Side, q: str, kind: str, threshold: float, make: str, statement: str,
            values_make: str = "") -> Part:
    """One comparison of ``a`` with ``b`` on quantity ``q``: "speed" (log env steps to ``cfg.threshold``, read
    as the ratio a / b), "best_raw" or "final" (success), or "values" (the sides' own per-seed values).
    ``kind`` "greater": a - b > threshold (speed: a / b > exp(threshold)); "within": |a - b| < threshold.
    ``values_make``: the command that makes the values where runs have none (the trajectory table)."""
    cfg = ctx.cfg
    missing = [s.label for s in (a, b) if s.curves is None]
    if missing:
        return Part(statement, no_runs(make), f"no runs of {' or '.join(missing)}", missing=tuple(missing))
    if q == "values" and (a.values is None or b.values is None):
        lacking = " or ".join(s.label for s in (a, b) if s.values is None)
        return Part(statement, f"no trajectory table: `{values_make}`", f"no trajectories of {lacking}")
    ca, cb = common(a.curves, b.curves)
    budget = _budget(ca, cb)
    at = [(s.label, ctx.chance(c, s.task)) for s, c in ((a, ca), (b, cb))]
    at = [f"{lab} at chance (final − floor {_signed(ch.diff)} [{_signed(ch.lo)}, {_signed(ch.hi)}])"
          for lab, ch in at if ch.at]
    if at:
        return Part(statement, AT_CHANCE, "; ".join(at) + f"; {budget}")
    if q == "values":
        xa, xb = np.asarray(a.values, float), np.asarray(b.values, float)
    else:
        qa, qb = per_seed(ca, cfg), per_seed(cb, cfg)
        col = "steps_to" if q == "speed" else q
        xa, xb = qa[col].to_numpy(float), qb[col].to_numpy(float)
    short = []
    if q == "speed":  # seeds short of the threshold cross, if ever, after their last reading (reports.stats)
        short = [f"{s.label}: {int(np.isnan(x).sum())} of {len(x)} seeds short" for s, x in ((a, xa), (b, xb))
                 if np.isnan(x).any()]
        d, lo, hi = read_log_ratio(xa, qa["steps_before"], xb, qb["steps_before"], cfg)
    else:
        d, lo, hi = difference(xa, xb, cfg)
    answer = judge(lo, hi, threshold, kind, len(xa), len(xb), cfg)
    if short and answer not in (YES, NO):  # the seeds that reached it do not settle the claim
        return Part(statement, not_reached(cfg.threshold), "; ".join(short) + f"; {budget}")
    method = difference_method(len(xa), len(xb), cfg)
    if q == "speed":
        point = "" if np.isnan(d) else f"{math.exp(d):.2f} "  # NaN: a side has seeds short of the threshold
        est = f"env-steps ratio {point}" + (f"[{math.exp(lo):.2f}, {math.exp(hi):.2f}]" if not np.isnan(lo)
                                             else "(no interval)")
        # a seed crossed somewhere after the reading before the one that found it (reports.stats.crossing)
        span = np.nanmedian(np.concatenate([t["steps_to"] - t["steps_before"] for t in (qa, qb)]))
        how = f"{method} on log env steps, each seed's crossing anywhere in the {_steps(span)} env steps before " \
              "the reading that found it"
        if short:
            how += f" ({', '.join(short)} of success {cfg.threshold:g}, read as crossing after their last reading)"
    else:
        digits = 4 if q == "values" and np.isfinite(d) and 0 < abs(d) < 0.05 else 2
        f = f"{{:+.{digits}f}}"
        est = f"difference {f.format(d)}" + (f" [{f.format(lo)}, {f.format(hi)}]" if np.isfinite(lo) else " (no interval)")
        how = method
    return Part(statement, answer, f"{est}, {how}; {budget}", d, lo, hi)


ORDER = ("no runs", "no trajectory table", AT_CHANCE, "success", "too few", NO, UNSURE, YES)


def all_of(parts: list[Part]) -> tuple[str, str]:
    """The answer of several comparisons that must all hold: the first of no runs, at chance, not reached, too
    few seeds, no, cannot tell that any part has; yes when every part is yes."""
    def rank(p: Part) -> int:
        return next(i for i, o in enumerate(ORDER) if p.answer.startswith(o))

    worst = min(parts, key=rank)
    if len(parts) == 1:
        return worst.answer, worst.detail
    answer = worst.answer
    if answer.startswith("no runs"):
        labels = list(dict.fromkeys(m for p in parts for m in p.missing))
        return answer, f"no runs of {', '.join(labels)}"
    if answer.startswith("too few"):
        answer = f"too few seeds (n = {min(int(p.answer.split('= ')[1].rstrip(')')) for p in parts if p.answer.startswith('too few'))})"
    return answer, "; ".join(f"{p.statement}: {p.answer} ({p.detail})" for p in parts)


def verdict(where: str, sentence: str, statement: str, rule: str, parts: list[Part]) -> Verdict:
    answer, detail = all_of(parts)
    return Verdict(where, sentence, statement, rule, answer, detail, parts)


# ---- the paper's sentences ---------------------------------------------------------------------------------

T1_SAME = "In fact, we have achieved almost the same learning speed as DDPGfD."
T1_GAIL = ("Furthermore, because our method does not need to learn a reward function like GAIL, it has a faster "
           "learning speed than GAIL.")
T1_DDPG = ("Due to lack of clear reward signals guiding the learning of the agent, it is evident that the learning "
           "effect of DDPG with random sampling is very poor.")
T2_FD = ("The DDPGfD method, which has similar performance with our method in the above experiment, has a poor "
         "stability and even has a performance degradation in the pick-and-place task due to the lack of "
         "high-quality demonstrations.")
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


# ---- Tables 1-2 --------------------------------------------------------------------------------------------

def table_claims(ctx: Context, g1: dict, g2: dict) -> list[Verdict]:
    cfg, out = ctx.cfg, []
    w1, w2 = "Table 1 (Figures 2-3)", "Table 2 (Figures 4-5)"
    make1, make2 = ctx.make("table1"), ctx.make("table2")

    def side(g, task, algo, label=None):
        return Side(label or LABEL[algo], task, g[task].get(algo))

    for task in TASKS:
        T = TASK_LABEL[task]
        st = f"{T}: ours ≈ DDPGfD in speed"
        out.append(verdict(w1, T1_SAME, st, _speed_rule(cfg, _alike(cfg), {"push": "ours / DDPGfD 241 / 240 min = 1.00",
                                                                          "pick_and_place": "272 / 268 min = 1.01"}[task]),
                           [compare(ctx, side(g1, task, OURS), side(g1, task, "ddpgfd"), "speed", "within",
                                    math.log(SPEED_BAND), make1, st)]))
    for task in TASKS:
        T = TASK_LABEL[task]
        st = f"{T}: ours faster than GAIL"
        out.append(verdict(w1, T1_GAIL, st, _speed_rule(cfg, "ratio GAIL / ours > 1", {"push": "600 / 241 min = 2.5",
                                                                                       "pick_and_place": "630 / 272 min = 2.3"}[task]),
                           [compare(ctx, side(g1, task, "gail"), side(g1, task, OURS), "speed", "greater", 0.0, make1, st)]))
    for task in TASKS:
        T = TASK_LABEL[task]
        st = f"{T}: DDPG very poor"
        gap = {"push": "1.00 − 0.39 = 0.61", "pick_and_place": "1.00 − 0.10 = 0.90"}[task]
        out.append(verdict(w1, T1_DDPG, st, f"level: best raw success, ours − DDPG > {DDPG_GAP} (paper: {gap})",
                           [compare(ctx, side(g1, task, OURS), side(g1, task, "ddpg"), "best_raw", "greater", DDPG_GAP,
                                    make1, st)]))
    st = "Pick-and-place, low-quality demos: DDPGfD below ours"
    out.append(verdict(w2, T2_FD, st, "level: best raw success, ours − DDPGfD > 0 (paper: 1.00 − 0.87 = 0.13)",
                       [compare(ctx, side(g2, "pick_and_place", OURS), side(g2, "pick_and_place", "ddpgfd"), "best_raw",
                                "greater", 0.0, make2, st)]))
    return out


# ---- Figures 6-13 ------------------------------------------------------------------------------------------

def _g(groups: dict, task: str, quality: str) -> dict:
    return groups.get((task, quality), {})


def _alike_parts(ctx, task, g, names, label, make) -> list[Part]:
    return [compare(ctx, Side(label(a), task, g.get(a)), Side(label(b), task, g.get(b)), "speed", "within",
                    math.log(SPEED_BAND), make, f"{label(a)} ≈ {label(b)}") for a, b in combinations(names, 2)]


def _slower(ctx, task, g, a, b, label, make) -> Part:
    return compare(ctx, Side(label(a), task, g.get(a)), Side(label(b), task, g.get(b)), "speed", "greater", 0.0, make,
                   f"{label(a)} slower than {label(b)}")


def count_claims(ctx: Context, groups: dict) -> list[Verdict]:
    cfg, out, make = ctx.cfg, [], ctx.make("demos")
    label = lambda n: f"{n} demos"  # noqa: E731
    for task, fig in (("push", 6), ("pick_and_place", 7)):
        g, T, w = _g(groups, task, "high"), TASK_LABEL[task], f"Figures 6-7 (number of demos, high quality)"
        out.append(verdict(w, COUNT_HIGH, f"{T} (Figure {fig}): 200, 2000 and 20000 demos alike in speed",
                           _speed_rule(cfg, f"every pair's {_alike(cfg)}", FIGS),
                           _alike_parts(ctx, task, g, (200, 2000, 20000), label, make)))
        out.append(verdict(w, COUNT_HIGH, f"{T} (Figure {fig}): 20 demos slower than 2000",
                           _speed_rule(cfg, "ratio 20 / 2000 > 1", FIGS), [_slower(ctx, task, g, 20, 2000, label, make)]))
    for task, fig in (("push", 8), ("pick_and_place", 9)):
        g, T, w = _g(groups, task, "low"), TASK_LABEL[task], f"Figures 8-9 (number of demos, low quality)"
        out.append(verdict(w, COUNT_LOW, f"{T} (Figure {fig}): 2000 and 20000 demos alike in speed",
                           _speed_rule(cfg, _alike(cfg), FIGS), _alike_parts(ctx, task, g, (2000, 20000), label, make)))
        out.append(verdict(w, COUNT_LOW, f"{T} (Figure {fig}): 20 demos slower than 2000",
                           _speed_rule(cfg, "ratio 20 / 2000 > 1", FIGS), [_slower(ctx, task, g, 20, 2000, label, make)]))
        out.append(verdict(w, COUNT_LOW, f"{T} (Figure {fig}): 200 demos between 20 and 2000 in speed",
                           _speed_rule(cfg, "ratios 200 / 2000 > 1 and 20 / 200 > 1", FIGS),
                           [_slower(ctx, task, g, 200, 2000, label, make), _slower(ctx, task, g, 20, 200, label, make)]))
    return out


def ratio_claims(ctx: Context, groups: dict) -> list[Verdict]:
    cfg, out, make = ctx.cfg, [], ctx.make("ratio")
    label = lambda r: f"{r}"  # noqa: E731
    middle = ("3:1", "1:1", "1:3", "1:7")
    for task, fig in (("push", 10), ("pick_and_place", 11)):
        g, T, w = _g(groups, task, "high"), TASK_LABEL[task], "Figures 10-11 (demo:agent ratio, high quality)"
        out.append(verdict(w, RATIO_HIGH, f"{T} (Figure {fig}): ratios 3:1 … 1:7 alike in speed",
                           _speed_rule(cfg, f"every pair's {_alike(cfg)}", FIGS),
                           _alike_parts(ctx, task, g, middle, label, make)))
        out.append(verdict(w, RATIO_HIGH, f"{T} (Figure {fig}): 7:1 slower than 1:1",
                           _speed_rule(cfg, "ratio 7:1 / 1:1 > 1", FIGS), [_slower(ctx, task, g, "7:1", "1:1", label, make)]))
    w = "Figures 12-13 (demo:agent ratio, low quality)"
    g = _g(groups, "push", "low")
    out.append(verdict(w, RATIO_LOW, "Push (Figure 12): every ratio alike in speed, 7:1 … 1:7",
                       _speed_rule(cfg, f"every pair's {_alike(cfg)}", FIGS),
                       _alike_parts(ctx, "push", g, ("7:1",) + middle, label, make)))
    g = _g(groups, "pick_and_place", "low")
    out.append(verdict(w, RATIO_LOW, "Pick-and-place (Figure 13): ratios 3:1 … 1:7 alike in speed",
                       _speed_rule(cfg, f"every pair's {_alike(cfg)}", FIGS),
                       _alike_parts(ctx, "pick_and_place", g, middle, label, make)))
    out.append(verdict(w, RATIO_LOW, "Pick-and-place (Figure 13): 7:1 the slowest",
                       _speed_rule(cfg, "ratio 7:1 / r > 1 for every other r", FIGS),
                       [_slower(ctx, "pick_and_place", g, "7:1", r, label, make) for r in middle]))
    st = "Pick-and-place (Figure 13): 7:1's final success below 1:1's"
    out.append(verdict(w, RATIO_LOW, st, f"level: final success, 1:1 − 7:1 > 0 ({FIGS})",
                       [compare(ctx, Side("1:1", "pick_and_place", g.get("1:1")), Side("7:1", "pick_and_place", g.get("7:1")),
                                "final", "greater", 0.0, make, st)]))
    return out


# ---- Figures 14-15 -----------------------------------------------------------------------------------------

def lambda_claims(ctx: Context, lam: dict, traj: pd.DataFrame | None, traj_missing: str) -> list[Verdict]:
    """``lam``: grid_table's λ groups ({"success": ..., "jitter": ...}); ``traj``: trajectories.per_run's table or
    None, then ``traj_missing`` says how to make it."""
    cfg, make, task = ctx.cfg, ctx.make("lambda"), "pick_and_place"
    succ, jit = _g(lam["success"], task, "high"), _g(lam["jitter"], task, "high")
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

    def falls(what, label):
        parts = []
        for a, b in zip(lams, lams[1:]):
            st = f"{label} at λ = {a} > at λ = {b}"
            parts.append(compare(ctx, Side(f"λ = {a}", task, succ.get(a), values(a, what)),
                                 Side(f"λ = {b}", task, succ.get(b), values(b, what)), "values", "greater", 0.0, make, st,
                                 traj_missing))
        return parts

    order = " > ".join(f"λ = {x}" for x in lams)
    out = [
        verdict(w, LAM_ACTION, "Action jitter falls as λ grows",
                f"smoothness of the action: final action jitter, {order} for each consecutive pair ({FIGS})",
                falls("jitter", "action jitter")),
        verdict(w, LAM_OBJECT, "The object moves more smoothly as λ grows",
                f"smoothness of the object: mean |jerk| over the last epoch's eval episodes with the goal in the air, "
                f"{order} for each consecutive pair ({FIGS})", falls("jerk", "object |jerk|")),
        verdict(w, LAM_SPEED, "The object moves more slowly as λ grows (Figure 15)",
                f"speed: the object's mean speed while moving, {order} for each consecutive pair ({FIGS})",
                falls("speed", "object speed")),
    ]
    big = lams[-1]
    st = f"λ = {big} finishes less often than λ = 1"
    out.append(verdict(w, LAM_FAIL, st, f"level: final success, λ = 1 − λ = {big} > 0 ({FIGS})",
                       [compare(ctx, Side("λ = 1", task, succ.get("1")), Side(f"λ = {big}", task, succ.get(big)), "final",
                                "greater", 0.0, make, st)]))
    return out


# ---- output ------------------------------------------------------------------------------------------------

def intro(cfg) -> str:
    return (f"Each claim: the paper's sentence, what is tested here (the quantity, the rule and its threshold, and the "
            f"paper's own numbers against it), and the verdict, read from the {cfg.ci:.0%} interval of a difference "
            f"over seeds (Welch's t below {cfg.iqm_from} seeds a side, Yuen's trimmed t from {cfg.iqm_from}; their "
            f"coverage is simulated in tests/test_stats.py). A yes or no needs {cfg.verdict_seeds} seeds a side; below "
            f"that the verdict is \"too few seeds (n = …)\" and the interval is still shown. A comparison with a side at "
            f"the chance floor says \"at chance in this budget\"; a speed needs every seed to reach success "
            f"{cfg.threshold:g}. The budget each verdict was judged on follows its interval.")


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
    """One row per claim; ``short`` is the detail of a one-comparison claim, else how many comparisons it has."""
    return pd.DataFrame([{"where": v.where, "statement": v.statement, "rule": v.rule, "answer": v.answer,
                          "short": v.detail if len(v.parts) == 1 or v.answer.startswith("no runs") else
                          f"{len(v.parts)} comparisons: see the report",
                          "detail": v.detail, "sentence": v.sentence} for v in verdicts])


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
        css = v.answer if v.answer in (YES, NO) else "other"
        out.append(f"<li>{esc(v.statement)} — <small>{esc(v.rule)}</small>: <b class='{css}'>{esc(v.answer)}</b> "
                   f"<small>({esc(v.detail)})</small></li>")
    if verdicts:
        out.append("</ul>")
    return "".join(out)
