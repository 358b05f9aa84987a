"""Everything a report holds, built from the tidy table, the chance-floor table (reports.floor) and, for Figures
14-15, the trajectory table (reports.trajectories; extracted from the store's artifacts, or read beside a CSV)."""

from __future__ import annotations

import datetime as _dt
import os
import platform
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import claims as claims_lib
from . import needs as needs_lib
from . import figures, paper, tables
from . import floor as floor_lib
from . import trajectories as traj_lib
from .gather import write_csv
from .paper import COLOR, EXTRA_COLORS, FIGURES, LABEL, MAKE_TARGET
from .stats import StatsConfig, final, seed_wall_time_s

ROOT = Path(__file__).resolve().parents[1]  # the project


@dataclass
class Entry:
    """One item of the index: a figure or a table, or why it is missing."""

    kind: str  # figure | table | claims
    title: str
    reproduces: str
    files: list[Path] = field(default_factory=list)
    missing: str = ""  # why it was not built, naming the command that builds it
    note: str = ""  # what a built item lacks
    markdown: str = ""  # a table's Markdown
    html: str = ""  # a table's HTML


@dataclass
class Report:
    out: Path
    entries: list[Entry]
    provenance: dict
    notes: list[str]
    bottom: list[str] = field(default_factory=list)  # the report's first lines: claims, levels, budget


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


# ---- provenance --------------------------------------------------------------------------------------------

def shown_path(p: str | Path) -> str:
    """A path as the project sees it: relative to the project where it lies inside, else its name only."""
    p = Path(p)
    try:
        return p.resolve().relative_to(ROOT).as_posix()
    except ValueError:
        return f"<outside the project>/{p.name}"


def shown_uri(uri: str) -> str:
    """A store URI without machine paths (a SQLite file as ``shown_path``) or credentials."""
    m = re.match(r"^(sqlite:///)(.*)$", uri)
    if m:
        return m.group(1) + shown_path(m.group(2))
    return re.sub(r"//[^/@]*@", "//<redacted>@", uri)


def this_cpu() -> str:
    from caher.hardware import cpu_model  # /proc/cpuinfo's "model name", or platform's

    return f"{cpu_model()}, {os.cpu_count()} CPUs"


def runs_cpu(df: pd.DataFrame, from_store: bool) -> str:
    """The CPU the runs trained on: the runs' own record (tag ``caher.cpu``) where they carry one; for a store
    read here, this machine's; for a CSV without the record, unknown."""
    cpus = sorted(set(df["cpu"]) - {""}) if "cpu" in df else []
    if cpus:
        return "; ".join(cpus)
    if from_store:
        return f"{this_cpu()} (this machine's; the runs do not record theirs)"
    return "unknown (the CSV does not record the machine that made the runs)"


# What "dirty" means for a report: the code that computes it differs from its commit (results, docs and the README
# the report itself rewrites do not count).
CODE_PATHS = ("caher", "reports", "experiments", "baselines", ":(exclude)reports/results", "pyproject.toml")


def provenance(df: pd.DataFrame, info: dict, ctx: tables.Context, floor_path: Path) -> dict:
    runs = df.assign(wall_seed=seed_wall_time_s(df)).groupby("run_id").agg(
        wall=("wall_seed", "max"), commit=("git_commit", "first"), dirty=("git_dirty", "first"), seed=("seed", "first"),
        epochs=("epoch", "max"))
    commits = runs.groupby("commit").size().sort_values(ascending=False)
    from caher.tracking import git_state

    commit, dirty = git_state(CODE_PATHS)
    floor_line = (f"{shown_path(floor_path)} ({', '.join(f'{t}: {floor_lib.describe(ctx.floor, t)}' for t in paper.TASKS)})"
                  if ctx.floor is not None else f"none ({shown_path(floor_path)} missing: `caher-report floor`)")
    return {
        "profile": info.get("profile", ""),
        "source": info.get("source", ""),
        "finished runs": len(runs),
        "skipped runs": ", ".join(f"{n} {s}" for s, n in sorted(info.get("skipped", {}).items())) or "none",
        "seeds": ", ".join(str(s) for s in sorted(runs["seed"].unique())),
        "epochs per run": ", ".join(str(e) for e in sorted(runs["epochs"].unique())),
        "runs' git commits": ", ".join(f"{c[:10] or 'unknown'} ({n} runs)" for c, n in commits.items()),
        "runs with a dirty tree": int((runs["dirty"] == "true").sum()),
        "runs' CPU": runs_cpu(df, info.get("from_store", False)),
        **({"runs at plateau": info["plateau"]} if info.get("plateau") else {}),
        "chance floor": floor_line,
        "report's git commit": f"{commit[:10]}{' (dirty)' if dirty else ''}",
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "report built on": f"{this_cpu()}, {platform.system()} {platform.machine()}, Python {platform.python_version()}",
        "total compute time": f"{np.nansum(runs['wall']) / 3600:.2f} h (sum of the runs' final wall time per seed)",
    }


def smoke_note(df: pd.DataFrame, profile: str) -> str | None:
    """A line at the top of a report whose runs cannot learn (the smoke profile, or one epoch per run)."""
    if profile == "smoke" or int(df.groupby("run_id")["epoch"].max().max()) <= 1:
        return ("These runs learn nothing: the smoke profile (or one epoch per run) checks that training, logging and "
                "this report work, and no number below says anything about the methods. Run `make reproduce-table1 "
                "PROFILE=quick` for the methods' ordering.")
    return None


# ---- the report --------------------------------------------------------------------------------------------

def lies_in(path: Path, out: Path) -> bool:
    """Whether ``path`` lies inside the report folder ``out``. Such an input (a results folder built in place keeps
    its grids' CSVs and the λ grid's trajectory table in their grid folders) is listed where it is, never copied
    or rewritten beside the report: a copy would hold its rows twice."""
    return Path(out).resolve() in Path(path).resolve().parents


def build(df: pd.DataFrame, info: dict, out: Path, cfg: StatsConfig, trajectories: pd.DataFrame | None = None,
          floor_path: Path | None = None, formats=("png", "pdf"), write_runs: bool = True,
          sources: list[Path] | None = None, plateau: pd.DataFrame | None = None) -> Report:
    """Write the tidy CSV, the tables (.md, .csv), the claims and Figures 2-15 under ``out``. ``trajectories``:
    the λ grid's trajectory table (reports.trajectories), or None where there is none; ``info["traj_missing"]``
    then says how to make it. ``write_runs`` false: the tidy CSV is not written; ``sources``, the CSVs it was read
    from, stand for it in the index. ``plateau``: the tidy rows of Tables 1-2's methods run to their plateau (the
    plateau profile), shown as a column of their own beside the budgeted runs', or None."""
    out.mkdir(parents=True, exist_ok=True)
    profile = info.get("profile", "PROFILE")
    floor_path = Path(floor_path) if floor_path is not None else floor_lib.DEFAULT_PATH
    ctx = tables.Context(cfg, profile, floor_lib.read(floor_path), plateau)
    entries, notes = [], []
    top = smoke_note(df, profile)
    if top:
        notes.append(top)
    if write_runs:
        write_csv(df, out / "runs.csv")
    entries.append(Entry("table", "Tidy table: one row per (run, epoch)", "the input of every table and of Figures 2-13",
                         [out / "runs.csv"] if write_runs or not sources else list(sources)))
    extras: list[str] = []

    # ---- Tables 1-2 and Figures 2-5
    t1, g1 = tables.method_table(df, "table1", ctx)
    t2, g2 = tables.method_table(df, "table2", ctx)
    lacking = {}
    for t, g, exp in ((t1, g1, "table1"), (t2, g2, "table2")):
        for task in paper.TASKS:
            absent = [LABEL[a] for a in paper.METHODS if a not in g[task]]
            if absent and g[task]:
                lacking[(exp, task)] = (f"no runs of {', '.join(absent)} on {task}: "
                                        f"run `make {MAKE_TARGET[exp]} PROFILE={profile}`")
                t.notes.append(lacking[(exp, task)])
        entries.append(_table_entry(t, out, any(g.values()), missing(exp, profile, t.title.split(":")[0])))
    for fig in (f for f in FIGURES if f.kind == "methods"):
        g = (g1 if fig.experiment == "table1" else g2)[fig.task]
        what = f"Figure {fig.num} ({fig.task}, {fig.quality})"
        if not g:
            entries.append(Entry("figure", _fig_title(fig), fig.caption, missing=missing(fig.experiment, profile, what)))
            continue
        lines = [(LABEL.get(a, a), _color(a, extras), c) for a, c in g.items()]
        rate = demo_rate(tables.method_rows(df, fig.experiment, fig.task))
        files = _curve_files(fig, lines, rate, ctx, out, formats)
        entries.append(Entry("figure", _fig_title(fig), fig.caption, files, note=lacking.get((fig.experiment, fig.task), "")))

    # ---- grids: demo count (Figures 6-9), ratio (10-13)
    grid_groups = {}
    for exp, kind in (("demos", "count"), ("ratio", "ratio")):
        t, groups = tables.grid_table(df, exp, ctx)
        grid_groups[exp] = groups
        entries.append(_table_entry(t, out, len(t.numbers) > 0, missing(exp, profile, t.title)))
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
            entries.append(Entry("figure", _fig_title(fig), fig.caption, _curve_files(fig, lines, rate, ctx, out, formats)))

    # ---- the action-loss grid: table, Figures 14-15 and the smoothness figure
    lam_rows = tables.grid_rows(df, "lambda", "pick_and_place", "high")
    traj = trajectories
    if traj is not None and len(traj):
        traj = traj[traj["run_id"].isin(set(lam_rows["run_id"]))]
    src = Path(info["traj_source"]) if info.get("traj_source") else None
    home = src if src is not None and lies_in(src, out) else out / traj_lib.FILE  # else copied beside the report
    if traj is not None and len(traj) and home != src:
        traj_lib.write(traj, home)
        traj = traj_lib.read(home)  # the numbers a rebuild from the written table gives
    per_run = traj_lib.per_run(traj) if traj is not None and len(traj) else None
    if per_run is not None:
        entries.append(Entry("table", "Trajectory table: one row per (run, evaluation episode, step)",
                             "the input of Figures 14-15 and of the object's smoothness", [home]))
    tj, gj = tables.grid_table(df, "lambda", ctx, per_run)
    entries.append(_table_entry(tj, out, len(tj.numbers) > 0, missing("lambda", profile, "the action-loss table")))
    traj_missing = info.get("traj_missing", f"caher-report trajectories --profile {profile} -o {shown_path(out)}/{traj_lib.FILE}")
    entries += _lambda_figures(lam_rows, per_run, traj, gj["jitter"], ctx, out, profile, traj_missing, formats)

    # ---- the paper's claims
    verdicts = (claims_lib.table_claims(ctx, g1, g2, demo_rates(df)) + claims_lib.count_claims(ctx, grid_groups["demos"])
                + claims_lib.ratio_claims(ctx, grid_groups["ratio"]) + claims_lib.lambda_claims(ctx, gj, per_run, traj_missing))
    needs_lib.fill(verdicts)
    md = claims_lib.markdown(verdicts, cfg)
    (out / "claims.md").write_text(md)
    claims_lib.frame(verdicts).to_csv(out / "claims.csv", index=False)
    entries.insert(1, Entry("claims", "The paper's claims", "the paper's qualitative claims about Tables 1-2 and "
                                                              "Figures 6-15", [out / "claims.md", out / "claims.csv"],
                            markdown=md, html=claims_lib.html(verdicts, cfg, code_html)))
    prov = provenance(df, info, ctx, floor_path)
    return Report(out, entries, prov, notes, bottom_line(verdicts, {"table1": t1, "table2": t2}, df, prov))


def bottom_line(verdicts, tables_: dict, df: pd.DataFrame, prov: dict) -> list[str]:
    """The report's first lines: how many claims are decided and which way, ours' and DDPGfD's levels in Tables
    1-2 against the paper's, and the budget they were judged on."""
    from .stats import Answer

    out = []
    if verdicts:
        order = (Answer.YES, Answer.NO, Answer.UNSURE, Answer.NOT_REACHED, Answer.TOO_FEW, Answer.NO_RUNS,
                 Answer.NO_TABLE)
        counts = {a: sum(v.answer is a for v in verdicts) for a in order}
        shown = ", ".join(f"{n} {'not reached in this budget' if a is Answer.NOT_REACHED else a.value}"
                          for a, n in counts.items() if n or a in (Answer.YES, Answer.NO, Answer.UNSURE))
        out.append(f"The paper's claims: {len(verdicts)} judged, {shown} (a yes or no needs 5 seeds a side; every "
                   f"undecided claim says what would decide it).")
    for name, t in tables_.items():
        num = t.numbers.set_index("method") if len(t.numbers) else None
        if num is None:
            continue
        parts = []
        for algo in (paper.OURS, "ddpgfd"):
            if algo not in num.index:
                continue
            r = num.loc[algo]
            cells = []
            for task in paper.TASKS:
                ema = r.get(f"{task}.best_ema", np.nan)
                if not np.isfinite(ema):
                    continue
                rising = " still rising" if bool(r.get(f"{task}.best_ema_still_rising", False)) else ""
                cells.append(f"{paper.TASK_LABEL[task]} {ema:.2f}{rising} (paper {r[f'{task}.paper_best']:.2f}), "
                             f"final {r[f'{task}.final']:.2f}")
            if cells:
                parts.append(f"{LABEL[algo]}: " + "; ".join(cells))
        if parts:
            q = paper.TABLE_QUALITY[name]
            out.append(f"{'Table 1' if name == 'table1' else 'Table 2'} ({q}-quality demos), best EMA against the "
                       f"paper's best performance: " + " — ".join(parts) + ".")
    runs = df.groupby("run_id").agg(epochs=("epoch", "max"), steps=("env_steps", "max"))
    if len(runs):
        out.append(f"Budget: {len(runs)} finished runs, seeds {prov.get('seeds', '')}, "
                   f"{int(runs['epochs'].min())}–{int(runs['epochs'].max())} epochs "
                   f"({_steps_k(runs['steps'].min())}–{_steps_k(runs['steps'].max())} env steps per seed), "
                   f"{prov.get('total compute time', '').split(' (')[0]} of process time.")
    return out


def _steps_k(x: float) -> str:
    return f"{x / 1000:.0f} k" if x >= 1000 else f"{x:.0f}"


def demo_rates(df: pd.DataFrame) -> dict:
    """{(task, quality): success rate of the runs' demo set} from the tidy table's ``demo_success_rate``."""
    if "demo_success_rate" not in df:
        return {}
    d = df[df["demo_success_rate"].notna() & (df["demo_count"] == 2000)]
    return {(t, q): float(g.median()) for (t, q), g in d.groupby(["task", "demo_quality"])["demo_success_rate"]}


def _curve_files(fig, lines, rate, ctx: tables.Context, out: Path, formats) -> list[Path]:
    floor = _figure_floor(fig.task, [c for *_, c in lines], ctx)
    files = figures.learning_curves(fig, lines, rate, ctx.cfg, out, floor=floor, formats=formats)
    return files + figures.learning_curves(fig, lines, rate, ctx.cfg, out, x="env_steps", floor=floor, formats=formats)


def _figure_floor(task: str, cs: list, ctx: tables.Context) -> float | None:
    """The zero action's mean success over the eval episodes of the figure's largest group."""
    if not cs:
        return None
    c = max(cs, key=lambda c: (c.n, len(c.epochs)))
    raw, _ = ctx.floor_raw(c, task)
    return None if raw is None else float(raw.mean())


def _fig_title(f) -> str:
    what = {"methods": "the methods", "count": "number of demos", "ratio": "demo:agent ratio",
            "trajectory": "the object's motion per λ", "speed": "object speed per λ",
            "smoothness": "the object's smoothness per λ (beyond the paper)"}[f.kind]
    q = f", {f.quality}-quality demos" if f.kind in ("methods", "count", "ratio") else ""
    return f"Figure {f.num}: {paper.TASK_LABEL[f.task]}{q}, {what}"


def _table_entry(t: tables.Table, out: Path, built: bool = True, why: str = "") -> Entry:
    """A table's entry, its files written; not ``built``: the entry says ``why``."""
    if not built:
        return Entry("table", t.title, t.reproduces, missing=why)
    files = t.write(out)
    html = t.html() + "".join(f"<p class='note'>{code_html(n)}</p>" for n in t.notes)
    return Entry("table", t.title, t.reproduces, files, markdown=t.markdown(), html=html)


def code_html(s) -> str:
    """Escaped text with Markdown `code` spans as <code>."""
    import html

    return re.sub(r"`([^`]+)`", r"<code>\1</code>", html.escape(str(s)))


def _lambda_figures(rows: pd.DataFrame, per_run, traj, jitter: dict, ctx: tables.Context, out: Path, profile: str,
                    traj_missing: str, formats) -> list[Entry]:
    figs = [f for f in FIGURES if f.kind in ("trajectory", "speed", "smoothness")]
    if rows.empty:
        return [Entry("figure", _fig_title(f), f.caption, missing=missing("lambda", profile, f"Figure {f.num} ({f.task})"))
                for f in figs]
    if per_run is None:
        why = f"no trajectory table for the λ grid's runs: `{traj_missing}`"
        return [Entry("figure", _fig_title(f), f.caption, missing=why) for f in figs]
    steps = traj_lib.per_step(traj)
    lost = sorted(set(rows["action_l2"]) - set(per_run["action_l2"]), key=float)
    note = f"no trajectories of λ = {', '.join(lost)}" if lost else ""
    jit = {lam: final(c.raw, ctx.cfg.final_window) for lam, c in jitter.get(("pick_and_place", "high"), {}).items()}
    used = ", ".join(sorted(set(per_run["used"])))
    out_entries = []
    for f in figs:
        if f.kind == "smoothness":
            files = figures.smoothness(f, per_run, jit, ctx.cfg, out, formats)
        else:
            files = (figures.trajectories if f.kind == "trajectory" else figures.speeds)(f, steps, per_run, out, formats)
        caption = (f"{f.caption} Every evaluation episode of each run's last epoch ({used}); seeds "
                   f"{', '.join(map(str, sorted(per_run['seed'].unique())))}. {paper.ACTION_LOSS_FORM}")
        out_entries.append(Entry("figure", _fig_title(f), caption, files, note=note))
    return out_entries
