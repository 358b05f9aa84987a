"""Your runs beside the committed ones: every grid cell that both hold, side by side (seeds × epochs, final
success, best EMA, env steps to the success threshold), with the claims' rules read between them (final success
alike within ±LEVEL_BAND, speed alike within the SPEED_BAND ratio, else higher / lower, faster / slower, or
cannot tell), one overlay figure per shared cell, Markdown and CSV under the output folder.

The two sides are read apart, so that a cell and seed present in both is labelled by its side ("mine",
"committed") rather than refused as two runs of one cell. Runs trained on different budgets are not compared
silently: where only the planned epochs differ (train.epochs does not change the run, caher.identity) the
verdicts are read on the epochs both have, and say so; where the eval episodes, episodes per epoch or updates
per epoch differ they are skipped."""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import floor as floor_lib
from .claims import LEVEL_BAND, SPEED_BAND, Part, Side, compare
from .gather import ReportError, read_csv
from .stats import Answer, Curves, StatsConfig, aggregate, best_smoothed, common, curves, per_seed
from .tables import Context, _steps, agg_cell

MINE, COMMITTED = "mine", "committed"
DEFAULT_WITH = Path(__file__).resolve().parent / "results" / "verdicts"
DEFAULT_OUT = Path("reports/out/compare")
# a run's budget: tidy column (or derived quantity) -> how it is named; epochs_planned first (the one the
# verdicts can be read around, on the common epochs)
BUDGET = {"epochs_planned": "epochs planned", "eval_episodes": "eval episodes",
          "episodes_per_epoch": "episodes per epoch", "updates_per_cycle": "updates per cycle",
          "updates_per_epoch": "updates per epoch"}
# outcomes of a reading besides the answers (reports.stats.Answer) it may have
ALIKE, HIGHER, LOWER, FASTER, SLOWER = "alike", "higher", "lower", "faster", "slower"
SKIPPED = "skipped"


# ---- reading the two sides ---------------------------------------------------------------------------------

def read_side(args: list[str], label: str) -> tuple[pd.DataFrame, list[Path]]:
    """The finished runs of the CSVs (a folder: every runs.csv under it, as ``build --from`` reads them), and
    the files read. A file that is no table is named in one line."""
    from .gather import csv_files, read_union

    paths = csv_files(args)
    try:
        df, _ = read_union(paths, finished=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, IsADirectoryError) as e:
        bad = next((p for p in paths if not _parses(p)), paths[0])
        raise ReportError(f"{bad} is not a tidy CSV ({type(e).__name__}): name a caher-report export "
                          f"(`caher-report export --profile PROFILE -o runs.csv`)") from None
    if df.empty:
        raise ReportError(f"no finished runs in {', '.join(map(str, paths))} ({label}): export them with "
                          f"`caher-report export --profile PROFILE -o runs.csv`")
    return df, paths


def _parses(path: Path) -> bool:
    try:
        read_csv(path)
    except ReportError:
        return True
    except Exception:
        return False
    return True


def budgets(rows: pd.DataFrame) -> dict[str, tuple[float, ...]]:
    """A cell's runs' budget: per BUDGET key the distinct values its runs have (empty where none records it).
    Updates per epoch: each run's median step of the ``updates`` column over its epochs."""
    runs = rows.groupby("run_id")
    out = {}
    for col in BUDGET:
        if col == "updates_per_epoch" and "updates" in rows:
            vals = [float(np.nanmedian(np.diff(g.sort_values("epoch")["updates"].to_numpy(float), prepend=0.0)))
                    for _, g in runs if np.isfinite(g["updates"]).any()]
        elif col in rows:
            vals = runs[col].first().to_numpy(float)
        else:
            vals = []
        out[col] = tuple(sorted({round(float(v), 6) for v in vals if np.isfinite(v)}))
    return out


def budget_diff(a: dict, b: dict) -> list[str]:
    """The budget keys whose values differ, as 'eval episodes 20 vs 50' (keys a side does not record are left out)."""
    return [f"{name} {_vals(a[col])} vs {_vals(b[col])}" for col, name in BUDGET.items()
            if a.get(col) and b.get(col) and a[col] != b[col]]


def _vals(v: tuple) -> str:
    return ", ".join(f"{x:g}" for x in v)


# ---- one cell ------------------------------------------------------------------------------------------------

@dataclass
class Reading:
    """One quantity read between the sides: the parts (each a reports.claims.Part: ``alike`` and the two
    directions) and the outcome, a direction name (alike, higher, lower, faster, slower) where a part says yes,
    else the parts' answer (too few seeds, cannot tell, not reached), or ``skipped`` (different budgets)."""

    quantity: str  # final | speed
    parts: dict[str, Part] = field(default_factory=dict)
    outcome: str = SKIPPED
    answer: Answer | None = None  # YES where a part decided it, else the parts' common answer; None: skipped

    @property
    def evidence(self) -> Part | None:
        return self.parts.get(ALIKE)

    @property
    def word(self) -> str:
        """The outcome as printed: a direction, or the answer ("too few seeds (n = 3)", "cannot tell", ...)."""
        if self.answer is None:
            return "skipped (different budgets)"
        return self.outcome if self.answer is Answer.YES else self.evidence.answer_text()

    def text(self) -> str:
        return self.word if self.answer is None else f"{self.word} ({self.evidence.text()})"


def read(ctx: Context, task: str, mine: Curves, committed: Curves, quantity: str, make: str) -> Reading:
    """Final success (``final``) or speed (``speed``, env steps to ``cfg.threshold``) of mine against committed,
    by reports.claims.compare: alike inside the band, else a direction where its interval lies wholly beyond
    the band's edge (higher: mine − committed > LEVEL_BAND; faster: committed / mine > SPEED_BAND)."""
    a, b = Side(MINE, task, mine), Side(COMMITTED, task, committed)
    if quantity == "final":
        band, names, what = LEVEL_BAND, (ALIKE, HIGHER, LOWER), "final success"
    else:
        band, names, what = math.log(SPEED_BAND), (ALIKE, FASTER, SLOWER), "speed"
    up, down = (a, b) if quantity == "final" else (b, a)  # speed: more env steps is slower
    parts = {
        names[0]: compare(ctx, a, b, quantity, "within", band, make, f"{what} of mine alike the committed"),
        names[1]: compare(ctx, up, down, quantity, "greater", band, make, f"{what} of mine {names[1]} than the committed"),
        names[2]: compare(ctx, down, up, quantity, "greater", band, make, f"{what} of mine {names[2]} than the committed"),
    }
    for name in names:
        if parts[name].answer is Answer.YES:
            return Reading(quantity, parts, name, Answer.YES)
    answer = parts[ALIKE].answer
    if answer is Answer.NO:  # outside the band, direction not settled beyond it
        answer = Answer.UNSURE
    return Reading(quantity, parts, answer.value, answer)


@dataclass
class Cell:
    """A cell both sides hold, compared."""

    cell: str
    task: str
    mine: Curves
    committed: Curves
    budget: dict[str, dict]  # side -> budgets()
    different: list[str]  # budget_diff(); empty when alike
    epochs_only: bool  # the budgets differ in the planned epochs alone: verdicts on the common epochs
    level: Reading
    speed: Reading
    same_runs: int = 0  # runs of mine that are committed runs (same run id)
    same_curves: int = 0  # seeds of mine whose success equals the committed seed's, epoch for epoch

    @property
    def budget_line(self) -> str:
        if not self.different:
            return ""
        how = (f"verdicts on the common {len(self.mine.epochs)} epochs" if self.epochs_only else "verdicts skipped")
        return f"different budgets: {'; '.join(self.different)}: {how}"


def compare_cell(ctx: Context, cell: str, mine_rows: pd.DataFrame, committed_rows: pd.DataFrame) -> Cell | None:
    cm, cc = curves(mine_rows, ctx.cfg), curves(committed_rows, ctx.cfg)
    if cm is None or cc is None:
        return None
    task = str(mine_rows["task"].iloc[0])
    bud = {MINE: budgets(mine_rows), COMMITTED: budgets(committed_rows)}
    diff = budget_diff(bud[MINE], bud[COMMITTED])
    epochs_only = bool(diff) and all(d.startswith(BUDGET["epochs_planned"] + " ") for d in diff)
    make = "caher-sweep (train more seeds of this cell)"
    if diff and not epochs_only:
        level, speed = Reading("final"), Reading("speed")
    else:
        if diff:
            cm, cc = common(cm, cc)
        with warnings.catch_warnings():  # a side none of whose seeds reach the threshold has no spans to average
            warnings.simplefilter("ignore", RuntimeWarning)
            level = read(ctx, task, cm, cc, "final", make)
            speed = read(ctx, task, cm, cc, "speed", make)
    same = len(set(mine_rows["run_id"]) & set(committed_rows["run_id"]))
    return Cell(cell, task, cm, cc, bud, diff, epochs_only, level, speed, same, same_curves(cm, cc))


def same_curves(a: Curves, b: Curves) -> int:
    """How many seeds of ``a`` read the same success as ``b``'s seed of that number, on their common epochs."""
    e = min(len(a.epochs), len(b.epochs))
    rows = {s: i for i, s in enumerate(b.seeds)}
    return sum(1 for i, s in enumerate(a.seeds) if s in rows and np.array_equal(a.raw[i, :e], b.raw[rows[s], :e]))


# ---- all cells -----------------------------------------------------------------------------------------------

@dataclass
class Comparison:
    cells: list[Cell]
    only_mine: list[str]  # cells of mine the committed runs lack
    only_committed: int  # how many committed cells mine lacks
    mine_sources: list[str]
    committed_sources: list[str]
    cfg: StatsConfig

    def cell(self, key: str) -> Cell:
        return next(c for c in self.cells if c.cell == key)


def compare_frames(mine: pd.DataFrame, committed: pd.DataFrame, cfg: StatsConfig | None = None,
                   floor: pd.DataFrame | None = None, mine_sources=(), committed_sources=()) -> Comparison:
    cfg = cfg or StatsConfig()
    ctx = Context(cfg, "PROFILE", floor)
    mine_cells, comm_cells = set(mine["cell"]), set(committed["cell"])
    cells = [compare_cell(ctx, key, mine[mine["cell"] == key], committed[committed["cell"] == key])
             for key in sorted(mine_cells & comm_cells)]
    cells = [c for c in cells if c is not None]
    return Comparison(cells, sorted(mine_cells - comm_cells), len(comm_cells - mine_cells),
                      [str(s) for s in mine_sources], [str(s) for s in committed_sources], cfg)


# ---- output --------------------------------------------------------------------------------------------------

def slug(cell: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", cell.replace(":", "-")).strip("_")


def _side_numbers(c: Curves, cfg: StatsConfig) -> dict:
    q = per_seed(c, cfg)
    fin, steps = q["final"].to_numpy(float), q["steps_to"].to_numpy(float)
    short = int((~np.isfinite(steps)).sum())
    return {"seeds": c.n, "epochs": len(c.epochs), "final": agg_cell(fin, cfg), "best_ema": f"{best_smoothed(c):.2f}",
            "steps_to": agg_cell(steps, cfg, _steps) if not short else f"not reached by {short} of {len(steps)}",
            "final_value": aggregate(fin, cfg), "best_ema_value": best_smoothed(c),
            "steps_to_value": aggregate(steps, cfg) if not short else float("nan"), "reached": len(steps) - short}


def _recorded(c: "Cell") -> list[str]:
    """The budget keys either side records."""
    return [k for k in BUDGET if c.budget[MINE].get(k) or c.budget[COMMITTED].get(k)]


def _budget_cell(b: dict, keys: list[str]) -> str:
    return " / ".join(_vals(b[k]) if b.get(k) else "–" for k in keys)


def cell_markdown(c: Cell, cfg: StatsConfig) -> str:
    m, k, keys = _side_numbers(c.mine, cfg), _side_numbers(c.committed, cfg), _recorded(c)
    rows = [("seeds × epochs", f"{m['seeds']} × {m['epochs']}", f"{k['seeds']} × {k['epochs']}"),
            (f"final success (mean of the last {cfg.final_window} epochs; range over seeds)", m["final"], k["final"]),
            ("best EMA (eq. 20)", m["best_ema"], k["best_ema"]),
            (f"env steps to success {cfg.threshold:g}", m["steps_to"], k["steps_to"]),
            ("budget: " + " / ".join(BUDGET[k] for k in keys), _budget_cell(c.budget[MINE], keys),
             _budget_cell(c.budget[COMMITTED], keys))]
    lines = [f"### {c.cell}", "", f"| | {MINE} | {COMMITTED} |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {d} |" for a, b, d in rows]
    lines.append("")
    if c.budget_line:
        lines.append(f"- **{c.budget_line}**")
    if c.same_runs:
        lines.append(f"- {c.same_runs} of mine's runs are committed runs (the same run id)")
    if c.same_curves:
        lines.append(f"- {c.same_curves} of mine's {c.mine.n} seeds read the same success as the committed seed of "
                     f"that number, epoch for epoch")
    lines.append(f"- final success (mine − committed, alike within ±{LEVEL_BAND:g}): **{c.level.text()}**")
    lines.append(f"- speed (env steps mine / committed, alike within {1 / SPEED_BAND:.2f}–{SPEED_BAND:.2f}): "
                 f"**{c.speed.text()}**")
    lines.append(f"- figure: [{slug(c.cell)}.png]({slug(c.cell)}.png)")
    return "\n".join(lines) + "\n"


def markdown(cmp: Comparison) -> str:
    cfg = cmp.cfg
    lines = ["# Your runs beside the committed ones", "",
             f"- mine: {', '.join(cmp.mine_sources) or '–'}",
             f"- committed: {', '.join(cmp.committed_sources) or '–'}",
             f"- cells in both: {len(cmp.cells)}; only in mine: {len(cmp.only_mine)}; committed cells not in mine: "
             f"{cmp.only_committed}", "",
             f"Each shared cell: its two sides' numbers (aggregate over seeds: the mean below {cfg.iqm_from} seeds, the "
             f"IQM from {cfg.iqm_from}), and the claims' rules read between them from the {cfg.ci:.0%} interval of "
             f"the difference over seeds (reports.claims.compare): final success alike when the interval lies inside "
             f"±{LEVEL_BAND:g}, higher or lower when it lies wholly beyond +{LEVEL_BAND:g} or −{LEVEL_BAND:g}; speed "
             f"alike when the env-steps ratio's interval lies inside {1 / SPEED_BAND:.2f}–{SPEED_BAND:.2f}, faster or "
             f"slower when it lies wholly beyond; else cannot tell. A verdict needs {cfg.verdict_seeds} seeds a side "
             f"(below: \"too few seeds (n = …)\", the interval still shown). Runs of different budgets are labelled: "
             f"where only the planned epochs differ the verdicts are read on the common epochs, else skipped.", ""]
    lines += [cell_markdown(c, cfg) for c in cmp.cells]
    if cmp.only_mine:
        lines += ["## Only in mine", ""] + [f"- {c}: only in mine: no committed runs to compare" for c in cmp.only_mine]
        lines.append("")
    return "\n".join(lines)


def frame(cmp: Comparison) -> pd.DataFrame:
    """One row per cell of mine: each side's numbers and the two readings' outcomes and intervals."""
    rows = []
    for c in cmp.cells:
        row = {"cell": c.cell, "status": "compared" if not c.different else
               ("different budgets, common epochs" if c.epochs_only else "different budgets, skipped"),
               "budget_difference": "; ".join(c.different)}
        for side, cur in ((MINE, c.mine), (COMMITTED, c.committed)):
            n = _side_numbers(cur, cmp.cfg)
            row.update({f"{side}_seeds": n["seeds"], f"{side}_epochs": n["epochs"], f"{side}_final": n["final_value"],
                        f"{side}_best_ema": n["best_ema_value"], f"{side}_steps_to": n["steps_to_value"],
                        f"{side}_reached": n["reached"]})
        for r, name, scale in ((c.level, "final_difference", float), (c.speed, "speed_ratio", math.exp)):
            p = r.evidence
            row.update({f"{r.quantity}_verdict": r.outcome,
                        **{f"{name}{end}": scale(getattr(p, attr)) if p else np.nan
                           for end, attr in (("", "estimate"), ("_lo", "lo"), ("_hi", "hi"))}})
        rows.append(row)
    for key in cmp.only_mine:
        rows.append({"cell": key, "status": "only in mine"})
    return pd.DataFrame(rows)


def figure(c: Cell, cfg: StatsConfig, out: Path) -> Path:
    """The two sides' success curves (eq. 20, seed mean, band: range over seeds, as reports.figures draws them),
    mine dashed."""
    from .figures import band, ema_label, plt, save, seeds

    f, ax = plt.subplots(figsize=(6.4, 4.0))
    for label, color, ls, cur in ((COMMITTED, "tab:blue", "-", c.committed), (MINE, "tab:orange", "--", c.mine)):
        band(ax, cur.epochs, cur.smooth, color, f"{label} ({seeds(cur.n)})", ls=ls, lw=1.8,
             marker="o" if len(cur.epochs) <= 12 else None, ms=3.5)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("epoch")
    ax.set_ylabel(ema_label(cfg))
    ax.set_title(c.cell + (f"\n{c.budget_line}" if c.budget_line else ""), fontsize=9)
    ax.legend(loc="lower right", fontsize=8.5, title="seed mean, band: range over seeds", title_fontsize=8.5)
    return save(f, out / slug(c.cell), ("png",))[0]


def write(cmp: Comparison, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    md, csv = out / "compare.md", out / "compare.csv"
    md.write_text(markdown(cmp))
    frame(cmp).to_csv(csv, index=False, float_format="%.6g")
    return [md, csv] + [figure(c, cmp.cfg, out) for c in cmp.cells]


def summary(cmp: Comparison, out: Path) -> list[str]:
    lines = [f"{c.cell}: final success {c.level.word}, speed {c.speed.word}"
             + (f" [{c.budget_line}]" if c.budget_line else "") for c in cmp.cells]
    lines += [f"{key}: only in mine: no committed runs to compare" for key in cmp.only_mine]
    lines.append(f"{len(cmp.cells)} cells compared, {len(cmp.only_mine)} only in mine, {cmp.only_committed} committed "
                 f"cells not in mine -> {out / 'compare.md'}")
    return lines


def run(mine_args: list[str], with_args: list[str], out: Path, cfg: StatsConfig | None = None,
        floor_path: Path | None = None) -> Comparison:
    """Read both sides, compare, write; returns the comparison (the CLI prints its summary)."""
    mine, mine_paths = read_side(mine_args, MINE)
    committed, comm_paths = read_side(with_args, COMMITTED)
    cmp = compare_frames(mine, committed, cfg, floor_lib.read(floor_path), mine_paths, comm_paths)
    write(cmp, out)
    return cmp
