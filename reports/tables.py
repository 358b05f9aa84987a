"""Stage two, tables: Tables 1-2 and the demo-count, ratio and action-loss grids, built from per-seed quantities
(reports.stats) aggregated across seeds, with the paper's numbers beside ours, each method's standing against
the chance floor (reports.floor) and learning time as env steps to a success threshold."""

from __future__ import annotations

import html as _html
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import floor as floor_lib
from . import paper
from .gather import in_experiment
from .paper import LABEL, MAKE_TARGET, TASK_LABEL, TASKS
from .stats import (Curves, StatsConfig, aggregate, aggregate_name, best_smoothed, curves, difference,
                    difference_method, final, interval, per_seed, plateau_slope, read_log_ratio, seed_range,
                    still_rising)

def in_checkout() -> bool:
    """The folder the command runs in is a caher checkout (its Makefile has the reproduce targets)."""
    mk = Path.cwd() / "Makefile"
    try:
        return mk.is_file() and "reproduce-table1:" in mk.read_text()
    except OSError:
        return False


# ---- selecting a grid's runs from the tidy table ---------------------------------------------------------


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
    cs = {v: curves(rows[rows[by] == v], cfg, value) for v in vals}
    return {v: c for v, c in cs.items() if c is not None}


# ---- the chance floor ----------------------------------------------------------------------------------------

# "At chance": the paired interval of final success minus the floor's inside ±AT_CHANCE_MARGIN (a success rate
# of 20 eval episodes moves in steps of 0.05)
AT_CHANCE_MARGIN = 0.05


@dataclass
class Chance:
    """A group against the chance floor: each seed's final success minus the floor's on that seed's own eval
    episodes (paired: the floor is played on the trainer's eval seeds, reports.floor)."""

    state: str  # "above chance" | "at chance" | "not shown above chance" | "unknown" (one seed) | "no floor"
    diff: float = float("nan")
    lo: float = float("nan")
    hi: float = float("nan")
    floor_final: float = float("nan")
    source: str = "none"  # same | pooled | none (floor.per_epoch)

    @property
    def at(self) -> bool:
        return self.state == "at chance"

    @property
    def above(self) -> bool:
        return self.state == "above chance"

    @property
    def known(self) -> bool:
        return self.state in ("above chance", "at chance", "not shown above chance")


@dataclass
class Context:
    """What every table and claim reads beside the runs: the statistics' settings, the profile (for the make
    commands of missing runs) and the chance-floor table."""

    cfg: StatsConfig
    profile: str = "PROFILE"
    floor: pd.DataFrame | None = None
    plateau: pd.DataFrame | None = None  # tidy rows of Tables 1-2's methods run to their plateau (profile plateau)
    _floors: dict = field(default_factory=dict, init=False, repr=False, compare=False)  # floor_raw's lookups

    def make(self, experiment: str) -> str:
        """The command that makes an experiment's runs: the make target in a checkout (a Makefile that has it in
        the folder the report is built from), else caher-sweep itself."""
        if in_checkout():
            return f"make {MAKE_TARGET[experiment]} PROFILE={self.profile}"
        return f"caher-sweep {experiment} profile={self.profile}"

    def floor_raw(self, c: Curves, task: str) -> tuple[np.ndarray | None, str]:
        """(seeds x epochs) success of the zero action on ``c``'s eval episodes, and its source (looked up once
        per task, eval-episode count, seeds and epochs: every claim reads it, and the floor table is fixed)."""
        key = (task, c.eval_episodes, tuple(c.seeds), tuple(c.epochs))
        if key not in self._floors:
            self._floors[key] = floor_lib.per_epoch(self.floor, task, c.eval_episodes, c.seeds, c.epochs)
        raw, source = self._floors[key]
        return (None if raw is None else raw.copy()), source

    def chance(self, c: Curves, task: str) -> Chance:
        """Each seed's final success minus the floor's final success on the same seed's eval episodes, paired
        (reports.stats.interval): above chance when the interval lies wholly above 0, at chance when it lies
        inside ±AT_CHANCE_MARGIN, else not shown above chance (one seed: unknown)."""
        raw, source = self.floor_raw(c, task)
        if raw is None:
            return Chance("no floor")
        f = final(raw, self.cfg.final_window)
        d, lo, hi = interval(final(c.raw, self.cfg.final_window) - f, self.cfg)
        state = ("unknown" if not np.isfinite(lo) else "above chance" if lo > 0 else
                 "at chance" if -AT_CHANCE_MARGIN < lo and hi < AT_CHANCE_MARGIN else "not shown above chance")
        return Chance(state, d, lo, hi, aggregate(f, self.cfg), source)


def floor_note(ctx: Context, groups: dict[str, dict], what: str) -> str:
    """One line saying where a table's floor comes from."""
    if ctx.floor is None:
        return ("Chance floor: none (no reports/results/chance_floor.csv): compute it with "
                "`caher-report floor --from runs.csv`.")
    parts = []
    srcs = {task: {ctx.chance(c, task).source for c in g.values()} for task, g in groups.items() if g}
    for task, s in srcs.items():
        how = ("the same eval episodes as the runs (same seeds and epochs)" if s == {"same"} else
               f"pooled over the floor table's {floor_lib.describe(ctx.floor, task)} (the runs' own episodes are not "
               f"all in it)" if "pooled" in s else "none")
        parts.append(f"{TASK_LABEL[task]}: {how}")
    return (f"Chance floor ({what}): the success of the zero action (a policy that does nothing: the goals that "
            f"start solved), on {'; '.join(parts)}. Each seed's final success minus the floor's on its own eval episodes "
            f"(paired): above chance when the {ctx.cfg.ci:.0%} interval lies wholly above 0, at chance when it lies "
            f"inside ±{AT_CHANCE_MARGIN:g}, else not shown above chance; the learning time of a method not above "
            f"chance is —.")


# ---- cells ---------------------------------------------------------------------------------------------------

def _num(x: float, f: str = "{:.2f}") -> str:
    return f.format(x) if x is not None and np.isfinite(x) else "–"


def _signed(x: float) -> str:
    return _num(x, "{:+.2f}")


def _steps(x: float) -> str:
    if not np.isfinite(x):
        return "–"
    return f"{x / 1e6:.2f} M" if x >= 1e6 else f"{x / 1e3:.0f} k" if x >= 1e3 else f"{x:.0f}"


def agg_cell(x, cfg: StatsConfig, fmt=_num) -> str:
    """'0.82 (0.75–0.87)': the aggregate across seeds and the range over seeds."""
    x = np.asarray(x, float)
    if len(x) == 0 or not np.isfinite(x).all():
        return "–"
    lo, hi = seed_range(x)
    return fmt(aggregate(x, cfg)) + (f" ({fmt(lo)}–{fmt(hi)})" if len(x) > 1 else "")


def setup(c: Curves) -> str:
    """How the group's runs ran: alone, or as one of K seeds stacked in one process (caher.stacked)."""
    k = sorted({int(v) for v in c.per_process})
    if k == [1]:
        return "alone"
    return f"1 of {k[0]} stacked" if len(k) == 1 else "mixed"


def chance_cell(ch: Chance) -> str:
    if ch.state in ("no floor", "unknown"):
        return {"no floor": "no floor", "unknown": "n/a (1 seed)"}[ch.state]
    word = {"above chance": "above", "at chance": "at chance"}.get(ch.state, "not shown above")
    return f"{word}: {_signed(ch.diff)} [{_signed(ch.lo)}, {_signed(ch.hi)}]"


def time_cells(q: pd.DataFrame, c: Curves, ch: Chance, cfg: StatsConfig) -> tuple[str, str]:
    """(env steps to threshold, minutes per seed to it and how the runs ran)."""
    if not ch.above and ch.known:
        return "—", "—"
    steps = q["steps_to"].to_numpy(float)
    if not np.isfinite(steps).all():
        return f"not reached by {int((~np.isfinite(steps)).sum())} of {len(steps)}", "—"
    minutes = q["minutes_to"].to_numpy(float)
    m = aggregate(minutes, cfg)
    return agg_cell(steps, cfg, _steps), f"{_num(m, '{:.2f}' if m < 1 else '{:.1f}')} ({setup(c)})"


def summary(c: Curves, task: str, ctx: Context) -> dict:
    """A group's numbers for the tables' CSVs: the per-seed quantities' aggregates and ranges, the paper-
    comparable best of the smoothed curve, learning time and the chance standing."""
    cfg = ctx.cfg
    q = per_seed(c, cfg)
    ch = ctx.chance(c, task)
    out = {"seeds": c.n, "epochs": int(c.epochs[-1]), "eval_episodes": c.eval_episodes,
           "aggregate": aggregate_name(c.n, cfg), "best_ema": best_smoothed(c),
           "best_ema_still_rising": still_rising(c)}
    out["slope_last5"], out["slope_last5_lo"], out["slope_last5_hi"] = plateau_slope(c, cfg)
    for k in ("best_raw", "final", "auc"):
        x = q[k].to_numpy(float)
        out[k], (out[f"{k}_min"], out[f"{k}_max"]) = aggregate(x, cfg), seed_range(x)
    reached = np.isfinite(q["steps_to"].to_numpy(float))
    timed = reached.all() and not (ch.known and not ch.above)  # every seed crossed; above chance, or unknown
    out["reached"] = int(reached.sum())
    out.update({k: aggregate(q[k], cfg) if timed else np.nan for k in ("steps_to", "epochs_to", "minutes_to")})
    out.update({"run_setup": setup(c), "chance": ch.state, "chance_diff": ch.diff, "chance_lo": ch.lo,
                "chance_hi": ch.hi, "floor_final": ch.floor_final, "floor_source": ch.source})
    return out


# ---- tables ------------------------------------------------------------------------------------------------

@dataclass
class Table:
    name: str  # file stem
    title: str
    reproduces: str
    numbers: pd.DataFrame  # the CSV: numeric, one row per method / grid value, task-prefixed columns
    shown: pd.DataFrame  # the Markdown/HTML view, formatted strings
    notes: list[str] = field(default_factory=list)

    def markdown(self) -> str:
        parts = [f"## {self.title}", "", f"Reproduces: {self.reproduces}", "", _markdown(self.shown)]
        if self.notes:
            parts += [""] + [f"*{n}*" for n in self.notes]
        return "\n".join(parts) + "\n"

    def html(self) -> str:
        """The shown table as one HTML table per column group ("Push: best raw" -> group "Push", column "best
        raw"), each with the ungrouped columns first and each range on a second line, so that every table fits a
        page's width (a table of both tasks side by side did not at 1280 px)."""
        cols = [str(c) for c in self.shown.columns]
        split = [c.split(": ", 1) if ": " in c else ["", c] for c in cols]
        lead = [i for i, s in enumerate(split) if not s[0]]
        groups = list(dict.fromkeys(s[0] for s in split if s[0]))
        rows = list(self.shown.itertuples(index=False))

        def one(idx: list[int], caption: str) -> str:
            head = "".join(f"<th>{_esc(split[i][1])}</th>" for i in idx)
            body = "".join("<tr>" + "".join(f"<td>{_cell(row[i])}</td>" for i in idx) + "</tr>" for row in rows)
            cap = f"<caption>{_esc(caption)}</caption>" if caption else ""
            return f"<table class='tbl'>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"

        if not groups:
            return one(lead, "")
        return "".join(one(lead + [i for i, s in enumerate(split) if s[0] == g], g) for g in groups)

    def write(self, out) -> list:
        csv, md = out / f"{self.name}.csv", out / f"{self.name}.md"
        self.numbers.to_csv(csv, index=False, float_format="%.6g")
        md.write_text(self.markdown())
        return [csv, md]


def _esc(s) -> str:
    return _html.escape(str(s))


def _cell(v) -> str:
    """'0.83 (0.82–0.84)' -> value, range below in small type ('(5 × 30; slope ..)' a line each part); 'above: +0.7
    [..]' -> interval below."""
    v = str(v)
    for sep in (" (", " ["):
        if sep in v and v.endswith(")" if sep == " (" else "]") and (v[0].isdigit() or v[0] in "–+-"):
            a, b = v.split(sep, 1)
            return f"{_esc(a)}<br><small>{_esc(sep.strip() + b).replace('; ', ';<br>')}</small>"  # a line a part
    if v.startswith(("above: ", "at chance: ", "not shown above: ")):
        a, b = v.split(": ", 1)
        return f"{_esc(a)}<br><small>{_esc(b)}</small>"
    return _esc(v)


def _markdown(df: pd.DataFrame) -> str:
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    lines += ["| " + " | ".join(str(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def _agg_header(ns, cfg: StatsConfig) -> str:
    names = {aggregate_name(n, cfg) for n in ns} or {"mean"}
    return "mean" if names == {"mean"} else "IQM" if names == {"IQM"} else "mean / IQM"


SLOPE_HEADER = "slope of success per epoch, last 5 epochs [95 % interval]"
PLATEAU_HEADER = "best EMA at plateau (seeds × epochs; slope, last 5 epochs)"


def slope_cell(s: dict) -> str:
    """The seeds' slope of success over the last 5 epochs with its interval: at plateau where it holds 0."""
    d, lo, hi = s.get("slope_last5"), s.get("slope_last5_lo"), s.get("slope_last5_hi")
    if d is None or not np.isfinite(d):
        return "–"
    f = "{:+.3f}"
    return f"{_num(d, f)} [{_num(lo, f)}, {_num(hi, f)}]"


def ema_cell(s: dict) -> str:
    """The best of the seed-mean smoothed curve, marked where that curve peaks at its last epoch."""
    return _num(s["best_ema"]) + (" (still rising)" if s.get("best_ema_still_rising") else "")


def plateau_cells(c: Curves | None, cfg: StatsConfig) -> tuple[dict, str]:
    """The numbers and the cell of one method's runs to its plateau: best EMA, seeds × epochs and the slope over
    the last 5 epochs (at plateau where its interval holds 0)."""
    if c is None:
        return {}, "–"
    num = {"plateau_best_ema": best_smoothed(c), "plateau_still_rising": still_rising(c), "plateau_seeds": c.n,
           "plateau_epochs": int(c.epochs[-1])}
    num["plateau_slope_last5"], num["plateau_slope_last5_lo"], num["plateau_slope_last5_hi"] = plateau_slope(c, cfg)
    slope = slope_cell({k[len("plateau_"):]: v for k, v in num.items()})
    rising = ", still rising" if num["plateau_still_rising"] else ""
    return num, f"{_num(num['plateau_best_ema'])} ({c.n} × {num['plateau_epochs']}{rising}; slope {slope})"


def plateau_note(ctx: "Context") -> str:
    p = ctx.plateau
    epochs = p.groupby("task")["epoch"].max()
    runs = ", ".join(f"{int(epochs[t])} epochs on {TASK_LABEL[t]}" for t in TASKS if t in epochs)
    return (f"best EMA at plateau: the same best EMA over the method's runs of the plateau profile "
            f"({p['run_id'].nunique()} runs, {runs}), with their slope of success over the last 5 epochs: at plateau "
            f"where its interval holds 0. The other columns are the {ctx.profile} profile's budgeted runs.")


def ema_header(cfg: StatsConfig) -> str:
    return "best EMA" + (" (anchored)" if cfg.ema == "anchored" else "")


def ema_note(cfg: StatsConfig) -> str:
    form = ("bias-corrected: started at 0 and divided by 1 − β^t, since eq. 20 gives no start value; "
            "`--ema anchored` starts it at the first epoch's value instead" if cfg.ema == "bias-corrected" else
            "anchored at the first epoch's value (S'_1 = S_1; eq. 20 gives no start value, and in this form the first "
            "epoch keeps β^(t−1) of the weight)")
    return (f"best EMA (paper-comparable, the paper's \"best performance\"): the maximum over epochs of the seed-mean "
            f"curve smoothed by eq. 20 with β = {cfg.beta}, {form}; \"still rising\" where that curve peaks at its "
            f"last epoch, so the level the seeds would reach lies above it.")


def quantities_note(cfg: StatsConfig, ns) -> str:
    agg = _agg_header(ns, cfg)
    return (f"Per seed: best raw = its best epoch's success; final = its mean success over the last {cfg.final_window} "
            f"epochs; env steps to {cfg.threshold:g} = env steps at its first epoch with success ≥ {cfg.threshold:g}. "
            f"Across seeds: {agg} (the mean below {cfg.iqm_from} seeds, where a 25 % trimmed mean cuts nothing; the "
            f"IQM from {cfg.iqm_from} up), the range over seeds in parentheses. Minutes are per seed and say how the "
            f"runs ran: alone, or one of K seeds stacked in one process (the process's wall time / K, which is not the "
            f"time of a run alone), so minutes compare only within one setup; env steps compare across setups.")


def floor_row(groups: dict, ctx: Context, tasks) -> tuple[dict, dict]:
    """The zero action's row, on the eval episodes of the group with the most seeds and epochs per task."""
    num, shown = {"method": "floor", "label": "Do nothing (chance floor)"}, {}
    for task in tasks:
        g = groups.get(task, {})
        c = max(g.values(), key=lambda c: (c.n, len(c.epochs)), default=None)
        raw = ctx.floor_raw(c, task)[0] if c is not None else None
        vals = {}
        if raw is not None:
            vals = {"best_raw": raw.max(axis=1), "final": final(raw, ctx.cfg.final_window), "auc": raw.mean(axis=1)}
        for k in ("best_raw", "final", "auc"):
            num[f"{task}.{k}"] = aggregate(vals[k], ctx.cfg) if vals else np.nan
            num[f"{task}.{k}_min"], num[f"{task}.{k}_max"] = seed_range(vals[k]) if vals else (np.nan, np.nan)
        shown[task] = {k: agg_cell(v, ctx.cfg) for k, v in vals.items()}
    return num, shown


def method_table(df: pd.DataFrame, table: str, ctx: Context) -> tuple[Table, dict]:
    """Table 1 or 2: one row per method and a floor row, one column group per task. Returns the table and its
    Curves ({task: {algo: Curves}}) for the claims and figures."""
    cfg = ctx.cfg
    quality = paper.TABLE_QUALITY[table]
    groups = {t: grouped(method_rows(df, table, t), "algo", cfg) for t in TASKS}
    algos = algo_order({a for g in groups.values() for a in g} | set(paper.METHODS))
    ns = [c.n for g in groups.values() for c in g.values()]
    agg = _agg_header(ns, cfg)
    th = f"{cfg.threshold:g}"
    heads = [ema_header(cfg), f"best raw, {agg} (range)", f"final, {agg} (range)", SLOPE_HEADER, "vs chance floor",
             f"env steps to {th}", f"minutes to {th}", "seeds × epochs", "paper: best, minutes"]
    plateau = None
    if ctx.plateau is not None:
        plateau = {t: grouped(method_rows(ctx.plateau, table, t), "algo", cfg) for t in TASKS}
        heads.insert(-1, PLATEAU_HEADER)
    num_rows, shown_rows = [], []
    for algo in algos:
        num = {"method": algo, "label": LABEL.get(algo, algo)}
        shown = {"Method": LABEL.get(algo, algo)}
        for task in TASKS:
            p = paper.PAPER_TABLE[table].get(algo, {}).get(task, (np.nan, np.nan))
            c = groups[task].get(algo)
            s = summary(c, task, ctx) if c is not None else {}
            num.update({f"{task}.{k}": v for k, v in s.items()})
            num.update({f"{task}.paper_best": p[0], f"{task}.paper_time_min": p[1]})
            T = TASK_LABEL[task]
            if c is not None:
                q = per_seed(c, cfg)
                ch = ctx.chance(c, task)
                steps, minutes = time_cells(q, c, ch, cfg)
                cells = [ema_cell(s), agg_cell(q["best_raw"], cfg), agg_cell(q["final"], cfg), slope_cell(s),
                         chance_cell(ch), steps, minutes, f"{s['seeds']} × {s['epochs']}"]
            else:
                cells = ["–"] * 7 + ["no runs"]
            if plateau is not None:
                pnum, pcell = plateau_cells(plateau[task].get(algo), cfg)
                num.update({f"{task}.{k}": v for k, v in pnum.items()})
                cells.append(pcell)
            cells.append(f"{_num(p[0])}, {_num(p[1], '{:.0f}')}")
            shown.update({f"{T}: {h}": v for h, v in zip(heads, cells)})
        num_rows.append(num)
        shown_rows.append(shown)
    fnum, fshown = floor_row(groups, ctx, TASKS)
    num_rows.append(fnum)
    row = {"Method": fnum["label"]}
    for task in TASKS:
        cells = ["–", fshown[task].get("best_raw", "–"), fshown[task].get("final", "–")] + ["–"] * (len(heads) - 3)
        row.update({f"{TASK_LABEL[task]}: {h}": v for h, v in zip(heads, cells)})
    shown_rows.append(row)
    what = {"table1": "Table 1 (best performance and learning time, high-quality demos; Figures 2-3)",
            "table2": "Table 2 (best performance and learning time, low-quality demos; Figures 4-5)"}[table]
    t = Table(table, f"{'Table 1' if table == 'table1' else 'Table 2'}: best performance and learning time, "
                     f"{quality}-quality demos", what, pd.DataFrame(num_rows), pd.DataFrame(shown_rows)[list(shown_rows[0])])
    t.notes = [ema_note(cfg), quantities_note(cfg, ns), floor_note(ctx, groups, "last row"),
               "The paper's best performance and learning time (minutes to its best on its own machine) are in the "
               "last column of each task; its minutes and ours measure different things. The paper's claims are "
               "judged in the section \"The paper's claims\"."]
    if plateau is not None:
        t.notes.insert(1, plateau_note(ctx))
    if table == "table2":
        t.notes.append("DDPG and DDPG+HER use no demos: their rows are Table 1's runs, as in the paper.")
    return t, groups


def grid_table(df: pd.DataFrame, experiment: str, ctx: Context, traj: pd.DataFrame | None = None) -> tuple[Table, dict]:
    """The demo-count, ratio or action-loss grid of ``td3_caher``: one row per grid value, one column group per
    (task, quality). Returns the table and {(task, quality): {value: Curves}} (the λ grid: {"success": ...,
    "jitter": ...}). ``traj``: reports.trajectories.per_run's table, for the λ grid's object smoothness."""
    cfg = ctx.cfg
    by, key, label, header = GRID[experiment]
    cols = [(t, q) for q in ("high", "low") for t in TASKS]
    groups = {(t, q): grouped(grid_rows(df, experiment, t, q), by, cfg, key) for t, q in cols}
    jitter = {(t, q): grouped(grid_rows(df, experiment, t, q), by, cfg, key, "action_jitter") for t, q in cols} \
        if experiment == "lambda" else {}
    cols = [tq for tq in cols if groups[tq]]
    values = sorted({v for tq in cols for v in groups[tq]}, key=key)
    ns = [c.n for tq in cols for c in groups[tq].values()]
    agg = _agg_header(ns, cfg)
    th = f"{cfg.threshold:g}"
    num_rows, shown_rows = [], []
    # Each column group's columns in the order of a row that has runs, whichever row comes first: a grid
    # value without runs in a group fills only two of its columns.
    order: dict[tuple, list[str]] = {tq: [] for tq in cols}
    for v in values:
        num, shown = {by: v}, {header: label(v)}
        for t, q in cols:
            c = groups[(t, q)].get(v)
            pre, T = f"{t}.{q}", f"{TASK_LABEL[t]} ({q})"
            s = summary(c, t, ctx) if c is not None else {}
            num.update({f"{pre}.{k}": x for k, x in s.items()})
            if c is None:
                shown.update({f"{T}: final, {agg} (range)": "–", f"{T}: seeds × epochs": "no runs"})
                continue
            before = set(shown)
            qs = per_seed(c, cfg)
            ch = ctx.chance(c, t)
            steps, _ = time_cells(qs, c, ch, cfg)
            if experiment != "lambda":
                shown[f"{T}: {ema_header(cfg)}"] = ema_cell(s)
                shown[f"{T}: best raw, {agg} (range)"] = agg_cell(qs["best_raw"], cfg)
            shown[f"{T}: final, {agg} (range)"] = agg_cell(qs["final"], cfg)
            shown[f"{T}: vs chance floor"] = chance_cell(ch)
            shown[f"{T}: env steps to {th}"] = steps
            if experiment == "lambda":
                j = jitter[(t, q)].get(v)
                jf = final(j.raw, cfg.final_window) if j is not None else np.array([])
                num[f"{pre}.jitter"] = aggregate(jf, cfg) if len(jf) else np.nan
                shown[f"{T}: action jitter, {agg} (range)"] = agg_cell(jf, cfg, lambda x: _num(x, "{:.4f}"))
                r = traj[traj["action_l2"] == v] if traj is not None and len(traj) else None
                for k, h, f in (("jerk", "object mean ‖jerk‖ (m/s³)", "{:.1f}"), ("path_ratio", "path / straight line", "{:.2f}"),
                                ("speed", "object speed moving (m/s)", "{:.3f}")):
                    x = r[k].to_numpy(float) if r is not None and len(r) else np.array([])
                    num[f"{pre}.{k}"] = aggregate(x, cfg) if len(x) else np.nan
                    shown[f"{T}: {h}"] = agg_cell(x, cfg, lambda y, f=f: _num(y, f))
            shown[f"{T}: seeds × epochs"] = f"{s['seeds']} × {s['epochs']}"
            order[(t, q)] = order[(t, q)] or [k for k in shown if k not in before]
        num_rows.append(num)
        shown_rows.append(shown)
    meta = {
        "demos": ("demos", "Demo-count grid (td3_caher, ratio 1:1, λ = 1)", "Figures 6-9 (number of demonstrations)"),
        "ratio": ("ratio", "Demo:agent sampling-ratio grid (td3_caher, 2000 demos, λ = 1)",
                  "Figures 10-13 (sampling ratio)"),
        "lambda": ("jitter", "Action-loss grid: success, action jitter and the object's smoothness per λ (td3_caher, "
                             "2000 demos, ratio 1:1)", "Figures 14-15 (effect of the action loss λ), as numbers"),
    }[experiment]
    shown_df = pd.DataFrame(shown_rows, columns=[header, *(k for tq in cols for k in order[tq])])
    t = Table(meta[0], meta[1], meta[2], pd.DataFrame(num_rows), shown_df.fillna("–"))
    t.notes = [quantities_note(cfg, ns), floor_note(ctx, {tq[0]: groups[tq] for tq in cols}, "per row")]
    if experiment != "lambda":
        t.notes.insert(0, ema_note(cfg))
    else:
        t.notes.append(f"action jitter = mean squared difference of consecutive actions in the evaluation episodes "
                       f"(caher.schedule.action_jitter), per seed its mean over the last {cfg.final_window} epochs. "
                       f"Object |jerk|, path / straight line and speed while moving (> 0.01 m/s): per seed, the mean over "
                       f"its last epoch's evaluation episodes with the goal in the air (all where none is), from the "
                       f"trajectory table ({'–' if traj is None else 'present'}; `caher-report trajectories`). "
                       f"{paper.ACTION_LOSS_FORM}")
    return t, (groups if experiment != "lambda" else {"success": groups, "jitter": jitter})


# ---- per-seed curves as text (caher-report curves) -----------------------------------------------------------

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


def _epochs(e: int, window: int) -> str:
    return f"epoch {e}" if window == 1 else f"epochs {e - window + 1}-{e}"


def window_means(rows: pd.DataFrame, e: int, window: int) -> pd.Series:
    """Each seed's raw eval success averaged over the ``window`` epochs ending at epoch ``e``; seeds that have
    not logged all of them are left out."""
    wide = rows.pivot_table(index="seed", columns="epoch", values="success", aggfunc="first")
    span = [c for c in wide.columns if e - window < c <= e]
    if len(span) != window:
        return pd.Series([], dtype=float)
    return wide[span].mean(axis=1)[wide[span].notna().all(axis=1)]


def against_md(df: pd.DataFrame, ref: str, e: int, cfg, window: int = 1) -> str:
    """Every cell of ``ref``'s task against the cell ``ref`` at epoch ``e`` (each seed's mean over the ``window``
    epochs ending there): the difference of the aggregates with its ``cfg.ci`` interval (reports.stats.difference,
    the seeds independent) and what it decides: higher or lower where the interval excludes 0, else no decided
    difference; with env steps in the rows, also :func:`speed_against_md`."""
    cells = dict(tuple(df.sort_values(["cell", "seed", "epoch"]).groupby("cell", sort=True)))
    if ref not in cells:
        raise ValueError(f"--against {ref}: no such cell among {len(cells)} ({', '.join(sorted(cells)[:4])}"
                         f"{' ...' if len(cells) > 4 else ''})")
    y = window_means(cells[ref], e, window).to_numpy(float)
    out = [f"against `{ref}`, {_epochs(e, window)}:", "",
           "| cell | difference [95 % interval] | seeds | method | decides |", "|---|---|---|---|---|"]
    task = cells[ref]["task"].iloc[0] if "task" in df else None
    for cell, rows in cells.items():
        if cell == ref or (task is not None and rows["task"].iloc[0] != task):  # a setting is screened on one task
            continue
        x = window_means(rows, e, window).to_numpy(float)
        if len(x) < 2 or len(y) < 2:
            out.append(f"| `{cell}` | - | {len(x)} vs {len(y)} | - | too few seeds |")
            continue
        p, lo, hi = difference(x, y, cfg)
        says = "higher" if lo > 0 else "lower" if hi < 0 else "no decided difference"
        out.append(f"| `{cell}` | {p:+.3f} [{lo:+.3f}, {hi:+.3f}] | {len(x)} vs {len(y)} | "
                   f"{difference_method(len(x), len(y), cfg)} | {says} |")
    if "env_steps" in df.columns:  # a store's or a tidy CSV's rows: the speed rule too
        out += ["", *speed_against_md(cells, ref, e, cfg)]
    return "\n".join(out)


def speed_against_md(cells: dict[str, pd.DataFrame], ref: str, e: int, cfg) -> list[str]:
    """Every cell of ``ref``'s task against ``ref`` in env steps to ``cfg.threshold`` over epochs 1..``e``, as the
    speed claims read it: the ratio of the aggregates with its interval widened by the reading span
    (reports.stats.read_log_ratio; a seed short of the threshold crosses, if ever, after its last reading), slower
    or faster where the interval excludes 1."""
    def seeds(rows):
        c = curves(rows[rows["epoch"] <= e], cfg)
        return per_seed(c, cfg) if c is not None else None

    task = cells[ref]["task"].iloc[0]
    b = seeds(cells[ref])
    out = [f"env steps to success {cfg.threshold:g} over epochs 1-{e}, each {task} cell against `{ref}`:", "",
           "| cell | ratio [95 % interval] | seeds short of it | decides |", "|---|---|---|---|"]
    for cell, rows in cells.items():
        a = seeds(rows) if cell != ref and rows["task"].iloc[0] == task else None
        if a is None or b is None:
            continue
        p, lo, hi = read_log_ratio(a["steps_to"], a["steps_before"], b["steps_to"], b["steps_before"], cfg)
        says = "slower" if lo > 0 else "faster" if hi < 0 else "no decided ratio"
        short = f"{int(a['steps_to'].isna().sum())} of {len(a)} vs {int(b['steps_to'].isna().sum())} of {len(b)}"
        point = f"{np.exp(p):.2f}" if np.isfinite(p) else "-"  # no point where seeds never crossed (untrimmed)
        out.append(f"| `{cell}` | {point} [{np.exp(lo):.2f}, {np.exp(hi):.2f}] | {short} | {says} |")
    return out


def epochs_table_md(df: pd.DataFrame, at: list[int], cfg, window: int = 1) -> str:
    """Success at the given epochs, one row per cell: the aggregate over the cell's seeds (the mean below
    ``cfg.iqm_from`` seeds, the IQM from it up) and its ``cfg.ci`` interval (reports.stats.interval), of each
    seed's raw eval success averaged over the ``window`` epochs ending at the epoch; n = seeds that reached it."""
    head = "| cell | " + " | ".join(_epochs(e, window) for e in at) + " |"
    out = [head, "|---|" + "---|" * len(at)]
    for cell, rows in df.sort_values(["cell", "seed", "epoch"]).groupby("cell", sort=True):
        cols = []
        for e in at:
            x = window_means(rows, e, window)
            if x.empty:
                cols.append("-")
                continue
            p, lo, hi = interval(x.to_numpy(), cfg)
            cols.append(f"{p:.2f} [{lo:.2f}, {hi:.2f}] (n={len(x)})" if np.isfinite(lo) else f"{p:.2f} (n={len(x)})")
        label = cell or f"{rows['algo'].iloc[0]}/{rows['task'].iloc[0]}"  # no cell: a peer's CSV (bench_sb3_her.py)
        out.append(f"| `{label}` | " + " | ".join(cols) + " |")
    return "\n".join(out)
