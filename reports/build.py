"""Everything a report holds, built from the tidy table (and, for Figures 14-15, the store's artifacts)."""

from __future__ import annotations

import datetime as _dt
import os
import platform
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import figures, paper, tables
from .gather import eval_states, write_csv
from .paper import COLOR, EXTRA_COLORS, FIGURES, LABEL, MAKE_TARGET
from .stats import StatsConfig, seed_wall_time_s


@dataclass
class Entry:
    """One item of the index: a figure or a table, or why it is missing."""

    kind: str  # figure | table
    title: str
    reproduces: str
    files: list[Path] = field(default_factory=list)
    missing: str = ""  # why it was not built
    note: str = ""  # what a built item lacks
    markdown: str = ""  # a table's Markdown
    html: str = ""  # a table's HTML


@dataclass
class Report:
    out: Path
    entries: list[Entry]
    provenance: dict
    notes: list[str]


def _color(algo: str, extras: list[str]) -> str:
    if algo in COLOR:
        return COLOR[algo]
    if algo not in extras:
        extras.append(algo)
    return EXTRA_COLORS[extras.index(algo) % len(EXTRA_COLORS)]


def demo_rate(rows: pd.DataFrame) -> float | None:
    """The success rate of the figure's demo set: the 2000-demo set where the figure has one (the paper's
    default), else the mean over the figure's demo sets; None without demos (params ``demos.success_rate``)."""
    rows = rows[np.isfinite(rows["demo_success_rate"])]
    if rows.empty:
        return None
    if (rows["demo_count"] == 2000).any():
        rows = rows[rows["demo_count"] == 2000]
    return float(rows.groupby("run_id")["demo_success_rate"].first().mean())


def missing(experiment: str, profile: str, what: str) -> str:
    return f"no finished runs of the {experiment} grid for {what}: run `make {MAKE_TARGET[experiment]} PROFILE={profile}`"


def provenance(df: pd.DataFrame, info: dict) -> dict:
    runs = df.assign(wall_seed=seed_wall_time_s(df)).groupby("run_id").agg(
        wall=("wall_seed", "max"), commit=("git_commit", "first"), dirty=("git_dirty", "first"), seed=("seed", "first"),
        epochs=("epoch", "max"))
    commits = runs.groupby("commit").size().sort_values(ascending=False)
    from caher.tracking import git_state

    commit, dirty = git_state()
    return {
        "profile": info.get("profile", ""),
        "source": info.get("source", ""),
        "finished runs": len(runs),
        "skipped runs": ", ".join(f"{n} {s}" for s, n in sorted(info.get("skipped", {}).items())) or "none",
        "seeds": ", ".join(str(s) for s in sorted(runs["seed"].unique())),
        "epochs per run": ", ".join(str(e) for e in sorted(runs["epochs"].unique())),
        "runs' git commits": ", ".join(f"{c[:10] or 'unknown'} ({n} runs)" for c, n in commits.items()),
        "runs with a dirty tree": int((runs["dirty"] == "true").sum()),
        "report's git commit": f"{commit[:10]}{' (dirty)' if dirty else ''}",
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.node()} ({platform.platform()}, {os.cpu_count()} CPUs, Python {platform.python_version()})",
        "total compute time": f"{np.nansum(runs['wall']) / 3600:.2f} h (sum of the runs' final wall time per seed)",
    }


def build(df: pd.DataFrame, info: dict, out: Path, cfg: StatsConfig, uri: str | None = None, episode: int = 0) -> Report:
    """Write the tidy CSV, the tables (.md, .csv) and Figures 2-15 (.png, .pdf) under ``out``. ``uri`` is the
    store to read Figures 14-15's artifacts from; without one (a build from CSV) they are skipped."""
    out.mkdir(parents=True, exist_ok=True)
    profile = info.get("profile", "PROFILE")
    entries, notes = [], []
    write_csv(df, out / "runs.csv")
    entries.append(Entry("table", "Tidy table: one row per (run, epoch)", "the input of every table and of Figures 2-13",
                         [out / "runs.csv"]))
    extras: list[str] = []

    # ---- Tables 1-2 and Figures 2-5
    t1, g1 = tables.method_table(df, "table1", cfg)
    t1.claims = tables.table1_claims(g1, cfg)
    t2, g2 = tables.method_table(df, "table2", cfg)
    t2.claims = tables.table2_claims(g1, g2, cfg)
    lacking = {}
    for t, g, exp in ((t1, g1, "table1"), (t2, g2, "table2")):
        for task in paper.TASKS:
            absent = [LABEL[a] for a in paper.METHODS if a not in g[task]]
            if absent and g[task]:
                lacking[(exp, task)] = (f"no runs of {', '.join(absent)} on {task}: "
                                        f"run `make {MAKE_TARGET[exp]} PROFILE={profile}`")
                t.notes.append(lacking[(exp, task)])
        if any(g.values()):
            entries.append(_table_entry(t, out))
        else:
            entries.append(Entry("table", t.title, t.reproduces, missing=missing(exp, profile, t.title.split(":")[0])))
    for fig in FIGURES:
        if fig.kind != "methods":
            continue
        g = (g1 if fig.experiment == "table1" else g2)[fig.task]
        what = f"Figure {fig.num} ({fig.task}, {fig.quality})"
        if not g:
            entries.append(Entry("figure", _fig_title(fig), fig.caption, missing=missing(fig.experiment, profile, what)))
            continue
        lines = [(LABEL.get(a, a), _color(a, extras), c) for a, c in g.items()]
        rate = demo_rate(tables.method_rows(df, fig.experiment, fig.task))
        files = figures.learning_curves(fig, lines, rate, cfg, out)
        files += figures.learning_curves(fig, lines, rate, cfg, out, x="env_steps")
        entries.append(Entry("figure", _fig_title(fig), fig.caption, files, note=lacking.get((fig.experiment, fig.task), "")))

    # ---- grids: demo count (Figures 6-9), ratio (10-13), action loss (table; Figures 14-15)
    for exp, kind, claims in (("demos", "count", tables.count_claims), ("ratio", "ratio", tables.ratio_claims)):
        t, groups = tables.grid_table(df, exp, cfg)
        if len(t.numbers):
            t.claims = claims(groups, cfg)
            entries.append(_table_entry(t, out))
        else:
            entries.append(Entry("table", t.title, t.reproduces, missing=missing(exp, profile, t.title)))
        by, key, label, _ = tables.GRID[exp]
        order = sorted({v for g in groups.values() for v in g}, key=key)
        for fig in (f for f in FIGURES if f.kind == kind):
            g = groups.get((fig.task, fig.quality), {})
            what = f"Figure {fig.num} ({fig.task}, {fig.quality})"
            if not g:
                entries.append(Entry("figure", _fig_title(fig), fig.caption, missing=missing(exp, profile, what)))
                continue
            colors = paper.GRID_COLORS
            lines = [(v if exp == "ratio" else label(v), colors[order.index(v) % len(colors)], c) for v, c in g.items()]
            rate = demo_rate(tables.grid_rows(df, exp, fig.task, fig.quality))
            files = figures.learning_curves(fig, lines, rate, cfg, out)
            files += figures.learning_curves(fig, lines, rate, cfg, out, x="env_steps")
            entries.append(Entry("figure", _fig_title(fig), fig.caption, files))

    tj, gj = tables.grid_table(df, "lambda", cfg)
    if len(tj.numbers):
        tj.claims = tables.lambda_claims(gj["jitter"], cfg)
        entries.append(_table_entry(tj, out))
    else:
        entries.append(Entry("table", tj.title, tj.reproduces, missing=missing("lambda", profile, "the action-jitter table")))
    entries += _lambda_figures(df, out, uri, profile, episode, notes)
    return Report(out, entries, provenance(df, info), notes)


def _fig_title(f) -> str:
    what = {"methods": "the methods", "count": "number of demos", "ratio": "demo:agent ratio",
            "trajectory": "object trajectories per λ", "speed": "object speed per λ"}[f.kind]
    q = f", {f.quality}-quality demos" if f.kind not in ("trajectory", "speed") else ""
    return f"Figure {f.num}: {paper.TASK_LABEL[f.task]}{q}, {what}"


def _table_entry(t: tables.Table, out: Path) -> Entry:
    files = t.write(out)
    html = t.html()
    claims = "".join(f"<li>{_html(c.text)}: <b class='{c.answer.split()[0]}'>{c.answer}</b> "
                     f"<small>({_html(c.detail)})</small></li>" for c in t.claims)
    if claims:
        html += f"<p>Does the paper's claim hold (from the 95 % intervals over seeds)?</p><ul>{claims}</ul>"
    html += "".join(f"<p class='note'>{_html(n)}</p>" for n in t.notes)
    return Entry("table", t.title, t.reproduces, files, markdown=t.markdown(), html=html)


def _html(s: str) -> str:
    import html

    return html.escape(s)


def _lambda_figures(df: pd.DataFrame, out: Path, uri: str | None, profile: str, episode: int,
                    notes: list[str]) -> list[Entry]:
    figs = [f for f in FIGURES if f.kind in ("trajectory", "speed")]
    if uri is None:
        note = "Figures 14-15 need the runs' eval/epoch_NNNN.npz artifacts: skipped when building from a CSV."
        notes.append(note)
        return [Entry("figure", _fig_title(f), f.caption, missing=note) for f in figs]
    task = figs[0].task
    rows = tables.grid_rows(df, "lambda", task, figs[0].quality)
    if rows.empty:
        return [Entry("figure", _fig_title(f), f.caption, missing=missing("lambda", profile, f"Figure {f.num} ({task})"))
                for f in figs]
    # One run per λ: the lowest seed, at its last epoch (seed and epoch fix the evaluation episodes' starts).
    pick = {}
    for lam, g in rows.groupby("action_l2"):
        seed = g["seed"].min()
        r = g[g["seed"] == seed]
        pick[lam] = (r["run_id"].iloc[0], int(r["epoch"].max()))
    states = eval_states(uri, {run: ep for run, ep in pick.values()})
    by_lam = {lam: states[run] for lam, (run, _) in pick.items() if run in states}
    if not by_lam:
        note = "no eval/epoch_NNNN.npz artifacts in the λ grid's runs"
        return [Entry("figure", _fig_title(f), f.caption, missing=note) for f in figs]
    lost = sorted(set(pick) - set(by_lam), key=float)
    if lost:
        notes.append(f"Figures 14-15: no eval artifact for λ = {', '.join(lost)}")
    out_entries = []
    for f in figs:
        draw = figures.trajectories if f.kind == "trajectory" else figures.speeds
        files = draw(f, by_lam, out, episode)
        seeds = sorted({int(rows.loc[rows['run_id'] == run, 'seed'].iloc[0]) for run, _ in pick.values()})
        out_entries.append(Entry("figure", _fig_title(f), f"{f.caption} (seed {', '.join(map(str, seeds))}, "
                                                               f"last epoch, evaluation episode {episode})", files))
    return out_entries
