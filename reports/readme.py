"""The README's results section, generated from a committed results folder (``reports/results/<profile>``),
so that the front page shows what the report computed and nothing typed by hand.

    caher-report readme --results reports/results/quick [--readme README.md]

It replaces what stands between ``<!-- results:<profile>:start -->`` and ``<!-- results:<profile>:end -->``.
"""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd

from .gather import ReportError, is_finished

TASKS = (("push", "Push"), ("pick_and_place", "PickAndPlace"))


def _num(x, fmt="{:.2f}") -> str:
    return "–" if x is None or (isinstance(x, float) and pd.isna(x)) else fmt.format(x)


def _steps(x) -> str:
    if x is None or pd.isna(x):
        return "–"
    return f"{x / 1e3:.0f} k" if x >= 1e3 else f"{x:.0f}"


def _time(r, t) -> str:
    if r.get(f"{t}.chance") == "at chance":
        return "— (at chance)"
    if pd.isna(r.get(f"{t}.steps_to")):
        reached, n = r.get(f"{t}.reached"), r.get(f"{t}.seeds")
        return "–" if pd.isna(n) else f"not reached by {int(n - reached)} of {int(n)}"
    return f"{_steps(r[f'{t}.steps_to'])} ({_num(r[f'{t}.minutes_to'], '{:.1f}')} min, {r[f'{t}.run_setup']})"


def plateau_cell(r, t) -> str:
    """A method's best EMA at its plateau and how far it lies under the paper's 1.00."""
    x = r.get(f"{t}.plateau_best_ema")
    if x is None or pd.isna(x):
        return "–"
    rising = ", still rising" if str(r.get(f"{t}.plateau_still_rising")) == "True" else ""
    return f"{_num(x)} ({_num(1 - x)} under 1.00, {int(r[f'{t}.plateau_seeds'])} × {int(r[f'{t}.plateau_epochs'])}{rising})"


def has_plateau(table: pd.DataFrame) -> bool:
    """Whether a Table 1-2 CSV holds runs to the plateau (caher-report build --plateau)."""
    return table.filter(like="plateau_best_ema").notna().any().any()


def compact_table(table_csv: Path) -> str:
    """Table 1 (or 2) in a width the front page can hold: per task, best EMA (paper), best raw and final success
    (aggregate over seeds, range), env steps to the threshold (minutes per seed and how the runs ran), and, where
    the table has runs to the plateau, their best EMA and its distance to the paper's 1.00."""
    df = pd.read_csv(table_csv)
    at = has_plateau(df)
    cols = ["best EMA (paper)", "best raw", "final", "env steps to threshold"] + (["best EMA at plateau"] if at else [])
    head = "| method | " + " | ".join(f"{n}: {c}" for _, n in TASKS for c in cols) + " |"
    lines = [head, "|---" * (1 + len(cols) * len(TASKS)) + "|"]
    for _, r in df.iterrows():
        cells = [r["label"]]
        for t, _ in TASKS:
            rng = lambda k: (f"{_num(r.get(f'{t}.{k}'))} ({_num(r.get(f'{t}.{k}_min'))}–{_num(r.get(f'{t}.{k}_max'))})"  # noqa: E731
                             if not pd.isna(r.get(f"{t}.{k}_min", float("nan"))) else _num(r.get(f"{t}.{k}")))
            floor = r["method"] == "floor"
            cells += ["–" if floor else f"{_num(r.get(f'{t}.best_ema'))} ({_num(r.get(f'{t}.paper_best'))})",
                      rng("best_raw"), rng("final"), "–" if floor else _time(r, t)]
            if at:
                cells.append("–" if floor else plateau_cell(r, t))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def claims(claims_csv: Path) -> str:
    """The report's claims, one line each: where, what is tested, the verdict and, for a one-comparison claim,
    its interval and budget."""
    df = pd.read_csv(claims_csv, keep_default_na=False)
    needs = df["needs"] if "needs" in df else pd.Series("", index=df.index)
    return "\n".join(f"- {r['where']}: {r['statement']}: **{r['answer']}** ({r['short']})" + (f" — {n}" if n else "")
                     for (_, r), n in zip(df.iterrows(), needs))


GRID_ORDER = ("table1", "table2", "demos", "ratio", "lambda")  # the paper's order: Tables 1-2, Figures 6-15


def grid_csvs(results: Path) -> list[Path]:
    """The grids' tidy CSVs of a results folder built in place (``<results>/<grid>/runs.csv``), in the paper's order."""
    rank = {g: i for i, g in enumerate(GRID_ORDER)}
    return sorted(results.glob("*/runs.csv"), key=lambda f: (rank.get(f.parent.name, len(rank)), f.parent.name))


def training_time(results: Path) -> str | None:
    """Per grid and in all, the training time of the runs in the folder's grid CSVs: the sum of each training
    process's wall time (a process that trains K seeds together counts once: its K seeds' share is its time / K),
    and what that is on two cores with two processes side by side, as the sweeps ran."""
    from .gather import read_csv
    from .stats import seed_wall_time_s

    rows, seen = [], set()
    for f in grid_csvs(results):
        df = read_csv(f)
        if "status" in df:
            df = df[is_finished(df["status"])]
        df = df[~df["run_id"].isin(seen)]  # a run of two grids' cells counts in the first that holds it
        seen |= set(df["run_id"])
        per_run = df.assign(w=seed_wall_time_s(df)).groupby("run_id")["w"].max()
        rows.append((f.parent.name, len(per_run), float(per_run.sum()) / 3600))
    if not rows:
        return None
    total = sum(h for *_, h in rows)
    grids = ", ".join(f"{g} {h:.1f} h ({n} runs)" for g, n, h in rows)
    return (f"- training time: {total:.1f} h in all, {total / 2:.1f} h of wall time with two processes side by side on "
            f"2 cores (sum of each training process's wall time; a process that trains K seeds together counts once); "
            f"per grid: {grids}")


def section(results: Path) -> str:
    profile = results.name
    grids = grid_csvs(results)
    source = (f"the tidy per-epoch CSV `{results}/runs.csv` rebuilds" if (results / "runs.csv").is_file() or not grids
              else f"the tidy per-epoch CSVs of its grids, {', '.join(f'`{g}`' for g in grids)}, rebuild")
    parts = [f"Generated by `caher-report readme` from `{results}/` (profile `{profile}`; {source} every table and "
             f"figure with `caher-report build --from {results}`)."]
    prov = results / "index.md"
    if prov.is_file():
        keep = ("- seeds", "- epochs", "- finished runs", "- runs' git commits", "- runs' CPU", "- runs at plateau",
                "- chance floor", "- total compute", "- date")
        lines = [line for line in prov.read_text().splitlines() if line.startswith(keep)]
        spent = training_time(results)  # per grid, so it stands for the index's one total
        lines = [x for x in lines if not (spent and x.startswith("- total compute"))]
        parts.append("\n".join(lines + ([spent] if spent else [])))
    for name, title in (("table1", "Table 1 (high-quality demos)"), ("table2", "Table 2 (low-quality demos)")):
        table = results / f"{name}.csv"
        if not table.is_file():
            continue
        t = pd.read_csv(table).set_index("method")
        if "td3_caher" not in t.index or not t.filter(like="best_raw").loc["td3_caher"].notna().any():
            continue
        parts.append(f"**{title}**: per seed its best and final (last epochs) raw success, aggregated over seeds (mean "
                     f"below 5 seeds, IQM from 5; range over seeds in parentheses); best EMA: the paper's \"best "
                     f"performance\" (bias-corrected eq. 20), the paper's value in parentheses; env steps to the success "
                     f"threshold, with minutes per seed and how the runs ran (alone, or one of K stacked). The last row "
                     f"is the chance floor: a policy that does nothing, on the same evaluation episodes."
                     + (" Best EMA at plateau: the same over the plateau profile's runs of the method, how far it "
                        "lies under the paper's 1.00, and the runs' seeds × epochs." if has_plateau(t) else "") + "\n\n"
                     + compact_table(table))
    if (results / "claims.csv").is_file():
        parts.append("The paper's claims (the report's section \"The paper's claims\" has each with the paper's sentence "
                     "and its rule; a yes or no needs 5 seeds a side):\n\n" + claims(results / "claims.csv"))
    # the key figures: Table 1's two (Figures 2-3) and the one that Table 2's claim is read from (Figure 5)
    figs = [f for n in ("fig02", "fig03", "fig05") for f in sorted(results.glob(f"{n}_*.png"))
            if not f.stem.endswith("_steps")]
    if figs:
        parts.append(" ".join(f"![{f.stem}]({f.as_posix()})" for f in figs))
    return "\n\n".join(parts)


def splice(readme: Path, results: Path) -> None:
    profile = results.name
    start, end = f"<!-- results:{profile}:start -->", f"<!-- results:{profile}:end -->"
    text = readme.read_text()
    if start not in text or end not in text:
        raise ReportError(f"{readme} has no {start} ... {end} markers: add them where the results should go")
    new = re.sub(re.escape(start) + ".*?" + re.escape(end), lambda _: f"{start}\n{section(results)}\n{end}", text, flags=re.S)
    readme.write_text(new)
