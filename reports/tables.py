"""Stage two, tables: Tables 1-2 as the paper defines them (best performance, learning time) with the
paper's numbers beside ours, the demo-count, ratio and action-loss grids, and under each table whether the
paper's qualitative claims hold, read from bootstrap intervals over seeds."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial
from itertools import combinations

import numpy as np
import pandas as pd

from . import paper
from .paper import LABEL, OURS, TASK_LABEL, TASKS
from .stats import (NO, UNSURE, YES, Curves, StatsConfig, auc_of, best_of, common, curves, difference_ci, improvement,
                    summary, verdict)


# ---- selecting a grid's runs from the tidy table ---------------------------------------------------------

def in_experiment(df: pd.DataFrame, name: str) -> pd.Series:
    """Rows whose ``caher.experiment`` list names ``name`` (a cell shared by two grids is one run in both)."""
    return df["experiments"].str.split(",").apply(lambda xs: name in [x.strip() for x in xs])


def method_rows(df: pd.DataFrame, table: str, task: str) -> pd.DataFrame:
    """Table 1 / 2 (Figures 2-5): the grid's runs on ``task``. Table 2's no-demo rows (DDPG, DDPG+HER) are
    Table 1's runs, as in the paper, where their numbers are the same in both tables."""
    quality = paper.TABLE_QUALITY[table]
    grid = in_experiment(df, table) | (in_experiment(df, "table1") & df["demo_quality"].eq("none"))
    return df[grid & df["task"].eq(task) & df["demo_quality"].isin([quality, "none"])]


def grid_rows(df: pd.DataFrame, experiment: str, task: str, quality: str) -> pd.DataFrame:
    return df[in_experiment(df, experiment) & df["task"].eq(task) & df["demo_quality"].eq(quality)]


def algo_order(algos) -> list[str]:
    algos = set(algos)
    return [a for a in paper.METHODS if a in algos] + sorted(algos - set(paper.METHODS))


def ratio_key(r: str) -> float:
    """7:1 first, 1:7 last (demo share of a batch, descending)."""
    try:
        d, a = (float(x) for x in r.split(":"))
        return -d / (d + a)
    except ValueError:
        return math.inf


GRID = {  # experiment -> (tidy column grouped by, sort key, legend label, table header)
    "demos": ("demo_count", int, lambda v: f"{int(v)} demos", "Demos"),
    "ratio": ("ratio", ratio_key, lambda v: f"{v} (demo:agent)", "Ratio"),
    "lambda": ("action_l2", float, lambda v: f"λ = {v}", "Action loss"),
}


def grouped(rows: pd.DataFrame, by: str, cfg: StatsConfig, key=None, value: str = "success") -> dict:
    """{group value: Curves} for the rows' groups, in ``key`` order (algos in the paper's order)."""
    vals = algo_order(rows[by].unique()) if by == "algo" else sorted(rows[by].unique(), key=key)
    out = {}
    for v in vals:
        c = curves(rows[rows[by] == v], cfg, value)
        if c is not None:
            out[v] = c
    return out


# ---- claims ------------------------------------------------------------------------------------------------

@dataclass
class Claim:
    text: str
    answer: str
    detail: str

    def line(self) -> str:
        return f"- {self.text}: **{self.answer}** ({self.detail})"


def _fmt_ci(p: float, lo: float, hi: float, signed: bool = False) -> str:
    digits = 3 if np.isfinite(p) and 0 < abs(p) < 0.05 else 2  # small differences (action jitter) need a third digit
    f = f"{{:{'+' if signed else ''}.{digits}f}}"
    if not np.isfinite(p):
        return "–"
    ci = f" [{f.format(lo)}, {f.format(hi)}]" if np.isfinite(lo) else ""  # one seed: no interval
    return f.format(p) + ci


def compare(text: str, a: Curves | None, b: Curves | None, names: tuple[str, str], threshold: float, cfg: StatsConfig,
            of=best_of, what: str = "best", use: str = "smooth") -> Claim:
    """Claim ``of(a) - of(b) > threshold`` answered from the difference's interval."""
    missing = [n for n, c in zip(names, (a, b)) if c is None]
    if missing:
        return Claim(text, UNSURE, f"no runs of {' or '.join(missing)}")
    a, b = common(a, b)
    d, lo, hi = difference_ci(a, b, cfg, of, use)
    return Claim(text, verdict(lo, hi, threshold),
                 f"{what} difference {_fmt_ci(d, lo, hi, True)}, threshold {threshold:+.2f}, {a.n} vs {b.n} seeds, "
                 f"{len(a.epochs)} epochs")


def all_of(text: str, parts: list[Claim]) -> Claim:
    """Yes when every part is yes, no when any is no, else cannot be told."""
    if not parts:
        return Claim(text, UNSURE, "fewer than two groups")
    answers = {p.answer for p in parts}
    answer = NO if NO in answers else YES if answers == {YES} else UNSURE
    return Claim(text, answer, "; ".join(f"{p.text}: {p.answer} ({p.detail})" for p in parts))


def no_difference(text: str, groups: dict, cfg: StatsConfig, of=auc_of, what: str = "mean smoothed success") -> Claim:
    """"No real difference": every pair's difference lies within +-cfg.same (yes), some pair's lies wholly
    outside it (no), or the intervals cannot tell."""
    pairs = list(combinations(groups, 2))
    if len(pairs) == 0:
        return Claim(text, UNSURE, "fewer than two groups with runs")
    answers, worst = [], (0.0, 0.0, 0.0, "")
    for u, v in pairs:
        a, b = common(groups[u], groups[v])
        d, lo, hi = difference_ci(a, b, cfg, of)
        if not np.isfinite(lo):
            answers.append(UNSURE)
        elif -cfg.same < lo and hi < cfg.same:
            answers.append(YES)
        elif lo > cfg.same or hi < -cfg.same:
            answers.append(NO)
        else:
            answers.append(UNSURE)
        if abs(d) >= abs(worst[0]):
            worst = (d, lo, hi, f"{u} vs {v}")
    answer = NO if NO in answers else YES if set(answers) == {YES} else UNSURE
    return Claim(text, answer, f"largest {what} difference {worst[3]}: {_fmt_ci(*worst[:3], signed=True)}, "
                               f"band ±{cfg.same:.2f}, {len(pairs)} pairs")


# ---- tables ------------------------------------------------------------------------------------------------

@dataclass
class Table:
    name: str  # file stem
    title: str
    reproduces: str
    numbers: pd.DataFrame  # the CSV: numeric, one row per method / grid value, task-prefixed columns
    shown: pd.DataFrame  # the Markdown/HTML view, formatted strings
    claims: list[Claim] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def markdown(self) -> str:
        parts = [f"## {self.title}", "", f"Reproduces: {self.reproduces}", "", _markdown(self.shown)]
        if self.claims:
            parts += ["", "Does the paper's claim hold (from the 95 % intervals over seeds)?", ""]
            parts += [c.line() for c in self.claims]
        if self.notes:
            parts += [""] + [f"*{n}*" for n in self.notes]
        return "\n".join(parts) + "\n"

    def html(self) -> str:
        """The shown table with one header group per task ("Push: best raw" -> group "Push", column "best raw")
        and each interval on a second line, so that both tasks fit a page's width."""
        cols = [str(c) for c in self.shown.columns]
        split = [c.split(": ", 1) if ": " in c else ["", c] for c in cols]
        top, i = [], 0
        while i < len(split):
            j = i
            while j < len(split) and split[j][0] == split[i][0]:
                j += 1
            g = split[i][0]
            top.append(f"<th rowspan='2'>{_esc(split[i][1])}</th>" if not g else f"<th colspan='{j - i}'>{_esc(g)}</th>")
            if not g and j - i > 1:  # several ungrouped columns: one header cell each
                top[-1:] = [f"<th rowspan='2'>{_esc(s[1])}</th>" for s in split[i:j]]
            i = j
        sub = "".join(f"<th>{_esc(s[1])}</th>" for s in split if s[0])
        body = "".join("<tr>" + "".join(f"<td>{_cell(v)}</td>" for v in row) + "</tr>"
                       for row in self.shown.itertuples(index=False))
        return f"<table class='tbl'><thead><tr>{''.join(top)}</tr><tr>{sub}</tr></thead><tbody>{body}</tbody></table>"

    def write(self, out) -> list:
        csv, md = out / f"{self.name}.csv", out / f"{self.name}.md"
        self.numbers.to_csv(csv, index=False, float_format="%.6g")
        md.write_text(self.markdown())
        return [csv, md]


def _esc(s) -> str:
    import html

    return html.escape(str(s))


def _cell(v) -> str:
    """'0.83 [0.82, 0.84]' -> value, interval below in small type; '0.57 (0.86)' -> paper value greyed."""
    v = str(v)
    if " [" in v:
        a, b = v.split(" [", 1)
        return f"{_esc(a)}<br><small>[{_esc(b)}</small>"
    if v.endswith(")") and " (" in v and (v[0].isdigit() or v[0] == "–"):
        a, b = v.split(" (", 1)
        return f"{_esc(a)} <span class='paper'>({_esc(b)}</span>"
    return _esc(v)


def _markdown(df: pd.DataFrame) -> str:
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    lines += ["| " + " | ".join(str(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def _num(x: float, f: str = "{:.2f}") -> str:
    return f.format(x) if x is not None and np.isfinite(x) else "–"


def _minutes(x: float) -> str:
    return _num(x, "{:.2f}" if np.isfinite(x) and x < 1 else "{:.1f}")  # a smoke run's seconds still show


def _steps(x: float) -> str:
    if not np.isfinite(x):
        return "–"
    return f"{x / 1e6:.2f} M" if x >= 1e6 else f"{x / 1e3:.0f} k" if x >= 1e3 else f"{x:.0f}"


def method_table(df: pd.DataFrame, table: str, cfg: StatsConfig) -> tuple[Table, dict]:
    """Table 1 or 2: one row per method, one column group per task. Returns the table and its Curves
    ({task: {algo: Curves}}) for the claims and figures."""
    quality = paper.TABLE_QUALITY[table]
    groups = {t: grouped(method_rows(df, table, t), "algo", cfg) for t in TASKS}
    algos = algo_order({a for g in groups.values() for a in g} | set(paper.METHODS))
    num_rows, shown_rows = [], []
    for algo in algos:
        num = {"method": algo, "label": LABEL.get(algo, algo)}
        shown = {"Method": LABEL.get(algo, algo)}
        for task in TASKS:
            p = paper.PAPER_TABLE[table].get(algo, {}).get(task, (np.nan, np.nan))
            c = groups[task].get(algo)
            s = summary(c, cfg) if c is not None else {}
            pi = improvement(groups[task][OURS], c, cfg) if c is not None and OURS in groups[task] and algo != OURS \
                else (np.nan, np.nan, np.nan)
            vals = {**s, "p_improve": pi[0], "p_improve_lo": pi[1], "p_improve_hi": pi[2],
                    "paper_best": p[0], "paper_time_min": p[1]}
            keys = ["seeds", "epochs", "best_ema", "best_ema_lo", "best_ema_hi", "best_raw"] + \
                   (["best_ema_bc"] if cfg.bias_corrected else []) + \
                   ["best_epoch", "time_min", "time_steps", "final_iqm", "final_iqm_lo", "final_iqm_hi",
                    "p_improve", "p_improve_lo", "p_improve_hi", "paper_best", "paper_time_min"]
            num.update({f"{task}.{k}": vals.get(k, np.nan) for k in keys})
            T = TASK_LABEL[task]
            shown[f"{T}: best EMA (paper)"] = f"{_num(s.get('best_ema', np.nan))} ({_num(p[0])})"
            shown[f"{T}: best raw"] = _num(s.get("best_raw", np.nan))
            if cfg.bias_corrected:
                shown[f"{T}: best bias-corr. EMA"] = _num(s.get("best_ema_bc", np.nan))
            shown[f"{T}: minutes (paper)"] = f"{_minutes(s.get('time_min', np.nan))} ({_num(p[1], '{:.0f}')})"
            shown[f"{T}: env steps"] = _steps(s.get("time_steps", np.nan))
            shown[f"{T}: final IQM [95% CI]"] = _fmt_ci(s.get("final_iqm", np.nan), s.get("final_iqm_lo", np.nan),
                                                         s.get("final_iqm_hi", np.nan))
            shown[f"{T}: P(ours > it) [95% CI]"] = "–" if algo == OURS else _fmt_ci(*pi)
            shown[f"{T}: seeds × epochs"] = f"{s['seeds']} × {s['epochs']}" if s else "no runs"
        num_rows.append(num)
        shown_rows.append(shown)
    what = {"table1": "Table 1 (best performance and learning time, high-quality demos; Figures 2-3)",
            "table2": "Table 2 (best performance and learning time, low-quality demos; Figures 4-5)"}[table]
    t = Table(table, f"{'Table 1' if table == 'table1' else 'Table 2'}: best performance and learning time, "
                     f"{quality}-quality demos", what, pd.DataFrame(num_rows), pd.DataFrame(shown_rows))
    t.notes = [
        f"best EMA = max over epochs of the seed-mean curve smoothed by eq. 20 (β = {cfg.beta}); best raw = max of the "
        f"unsmoothed seed-mean curve (the EMA lags ~{round(1 / (1 - cfg.beta))} epochs, so short runs understate it). "
        f"Minutes / env steps: first epoch within {cfg.tol} of the best EMA, mean over seeds of wall time per seed "
        f"(a seed of a K-seed process: the process's wall time / K). "
        f"Final = mean raw success over the last {cfg.final_window} epochs per seed; IQM and P(ours > it) with "
        f"{cfg.reps}-resample stratified percentile bootstraps over seeds (none with one seed). Paper values in parentheses.",
    ]
    if table == "table2":
        t.notes.append("DDPG and DDPG+HER use no demos: their rows are Table 1's runs, as in the paper.")
    return t, groups


def table1_claims(groups: dict, cfg: StatsConfig) -> list[Claim]:
    """Table 1: ours ≥ DDPGfD ≥ DDPG+HER ≫ GAIL > DDPG in best performance, per task."""
    steps = [("td3_caher", "ddpgfd", "≥", -cfg.margin), ("ddpgfd", "ddpg_her", "≥", -cfg.margin),
             ("ddpg_her", "gail", "≫", cfg.gap), ("gail", "ddpg", ">", 0.0)]
    out = []
    for task in TASKS:
        g = groups[task]
        for a, b, rel, thr in steps:
            text = f"{TASK_LABEL[task]}: {LABEL[a]} {rel} {LABEL[b]} in best performance"
            out.append(compare(text, g.get(a), g.get(b), (LABEL[a], LABEL[b]), thr, cfg))
    return out


def table2_claims(high: dict, low: dict, cfg: StatsConfig) -> list[Claim]:
    """Table 2: DDPGfD drops on low-quality pick-and-place ("even has a performance degradation in the
    pick-and-place task due to the lack of high-quality demonstrations"); ours does not, and stays best."""
    t = "pick_and_place"
    f, o = "ddpgfd", OURS
    return [
        compare("Pick-and-place: DDPGfD's best performance drops from high- to low-quality demos",
                high[t].get(f), low[t].get(f), ("DDPGfD (high)", "DDPGfD (low)"), 0.0, cfg),
        compare("Pick-and-place, low quality: ours > DDPGfD in best performance",
                low[t].get(o), low[t].get(f), (LABEL[o], "DDPGfD"), 0.0, cfg),
        compare("Pick-and-place: ours does not drop with low-quality demos (low ≥ high)",
                low[t].get(o), high[t].get(o), ("ours (low)", "ours (high)"), -cfg.margin, cfg),
    ]


def grid_table(df: pd.DataFrame, experiment: str, cfg: StatsConfig, value: str = "success") -> tuple[Table, dict]:
    """The demo-count, ratio or action-loss grid of ``td3_caher``: one row per grid value, one column group per
    (task, quality). Returns the table and {(task, quality): {value: Curves}}."""
    by, key, label, header = GRID[experiment]
    cols = [(t, q) for q in ("high", "low") for t in TASKS]
    groups = {(t, q): grouped(grid_rows(df, experiment, t, q), by, cfg, key) for t, q in cols}
    jitter = {(t, q): grouped(grid_rows(df, experiment, t, q), by, cfg, key, "action_jitter") for t, q in cols} \
        if experiment == "lambda" else {}
    cols = [tq for tq in cols if groups[tq]]
    values = sorted({v for tq in cols for v in groups[tq]}, key=key)
    num_rows, shown_rows = [], []
    for v in values:
        num, shown = {by: v}, {header: label(v)}
        for t, q in cols:
            c = groups[(t, q)].get(v)
            s = summary(c, cfg) if c is not None else {}
            pre, T = f"{t}.{q}", f"{TASK_LABEL[t]} ({q})"
            for k in ("seeds", "epochs", "best_ema", "best_raw", "time_min", "time_steps", "auc", "final_iqm",
                      "final_iqm_lo", "final_iqm_hi"):
                num[f"{pre}.{k}"] = s.get(k, np.nan)
            shown[f"{T}: best EMA"] = _num(s.get("best_ema", np.nan))
            shown[f"{T}: minutes"] = _minutes(s.get("time_min", np.nan))
            shown[f"{T}: mean EMA"] = _num(s.get("auc", np.nan))
            if jitter:
                j = jitter[(t, q)].get(v)
                js = summary(j, cfg) if j is not None else {}
                for k in ("final_iqm", "final_iqm_lo", "final_iqm_hi"):
                    num[f"{pre}.jitter_{k}"] = js.get(k, np.nan)
                shown[f"{T}: action jitter IQM [95% CI]"] = _fmt3(js)
                shown[f"{T}: final success IQM"] = _num(s.get("final_iqm", np.nan))
            shown[f"{T}: seeds × epochs"] = f"{s['seeds']} × {s['epochs']}" if s else "no runs"
        num_rows.append(num)
        shown_rows.append(shown)
    meta = {
        "demos": ("demos", "Demo-count grid (td3_caher, ratio 1:1, λ = 1)", "Figures 6-9 (number of demonstrations)"),
        "ratio": ("ratio", "Demo:agent sampling-ratio grid (td3_caher, 2000 demos, λ = 1)",
                  "Figures 10-13 (sampling ratio)"),
        "lambda": ("jitter", "Action-loss grid: action jitter per λ (td3_caher, 2000 demos, ratio 1:1)",
                   "Figures 14-15 (effect of the action loss λ), as numbers"),
    }[experiment]
    t = Table(meta[0], meta[1], meta[2], pd.DataFrame(num_rows), pd.DataFrame(shown_rows))
    t.notes = ["mean EMA = mean over epochs of the seed-mean smoothed curve (speed and level together). "
               "Best EMA and minutes as in Table 1."]
    if experiment == "lambda":
        t.notes.append(f"action jitter = mean squared difference of consecutive actions in the evaluation episodes "
                       f"(caher.trainer.action_jitter), mean of the last {cfg.final_window} epochs per seed.")
    return t, (groups if experiment != "lambda" else {"success": groups, "jitter": jitter})


def _fmt3(s: dict) -> str:
    p, lo, hi = s.get("final_iqm", np.nan), s.get("final_iqm_lo", np.nan), s.get("final_iqm_hi", np.nan)
    if not np.isfinite(p):
        return "–"
    return f"{p:.3f}" + (f" [{lo:.3f}, {hi:.3f}]" if np.isfinite(lo) else "")


def ratio_claims(groups: dict, cfg: StatsConfig) -> list[Claim]:
    """"when the sampling ratio between demonstrations and experiences is between 3:1 and 1:7, there is
    almost no difference in the learning curves" (Figures 10-11; for low quality, Figures 12-13, too)."""
    out = []
    for (t, q), g in groups.items():
        sub = {r: c for r, c in g.items() if r in ("3:1", "1:1", "1:3", "1:7")}
        out.append(no_difference(f"{TASK_LABEL[t]} ({q}): no real difference between ratios 3:1 … 1:7", sub, cfg))
    return out


def count_claims(groups: dict, cfg: StatsConfig) -> list[Claim]:
    """Figures 6-9: 2000 and 20000 demos give "almost identical" curves; 20 demos learn "obviously" slower."""
    out = []
    for (t, q), g in groups.items():
        T = f"{TASK_LABEL[t]} ({q})"
        out.append(no_difference(f"{T}: no real difference between 2000 and 20000 demos",
                                 {n: g[n] for n in (2000, 20000) if n in g}, cfg))
        out.append(compare(f"{T}: 2000 demos learn faster than 20 (mean smoothed success)", g.get(2000), g.get(20),
                           ("2000 demos", "20 demos"), 0.0, cfg, auc_of, "mean EMA"))
    return out


def lambda_claims(jitter: dict, cfg: StatsConfig) -> list[Claim]:
    """Figures 14-15: "larger the action loss parameter λ is, the smoother the action is"."""
    out = []
    for (t, q), g in jitter.items():
        if not g:
            continue
        lams = sorted(g, key=float)
        final = partial(_final_mean, window=cfg.final_window)
        parts = [compare(f"jitter λ={a} > λ={b}", g[a], g[b], (f"λ={a}", f"λ={b}"), 0.0, cfg, final, "final jitter",
                         "raw") for a, b in zip(lams, lams[1:])]
        out.append(all_of(f"{TASK_LABEL[t]} ({q}): action jitter falls as λ grows", parts))
    return out


def _final_mean(x: np.ndarray, window: int) -> np.ndarray:
    """Seed mean of the last ``window`` epochs' mean of (B, seeds, epochs) raw curves."""
    return x[..., -window:].mean(axis=(-2, -1))


def seed_curves_md(df: pd.DataFrame, threshold: float = 0.9) -> str:
    """Every run's raw eval success per epoch, a row per (cell, seed), then the mean and the sample standard
    deviation over the cell's seeds per epoch, and the first epoch at or above ``threshold``: the long form of
    a learning curve, for notes that compare two sets of runs seed by seed."""
    out = []
    for cell, rows in df.sort_values(["cell", "seed", "epoch"]).groupby("cell", sort=True):
        wide = rows.pivot_table(index="seed", columns="epoch", values="success", aggfunc="first")
        epochs = list(wide.columns)
        out += [f"`{cell}`", "", "| seed | " + " ".join(f"e{e}" for e in epochs) + f" | first ≥ {threshold} |",
                "|---|---|---|"]
        for seed, r in wide.iterrows():
            hit = next((e for e in epochs if r[e] >= threshold), None)
            out.append(f"| {seed} | " + " ".join("-" if pd.isna(r[e]) else f"{r[e]:.2f}" for e in epochs)
                       + f" | {'epoch ' + str(hit) if hit else 'not reached'} |")
        mean, sd = wide.mean(), wide.std(ddof=1)
        out.append("| mean | " + " ".join(f"{mean[e]:.2f}" for e in epochs) + " | |")
        if len(wide) > 1:
            out.append("| sd | " + " ".join(f"{sd[e]:.2f}" for e in epochs) + " | |")
        out.append("")
    return "\n".join(out)
