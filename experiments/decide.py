"""``caher-sweep decide``: add seeds where they decide the paper's claims, and read each claim again after every
batch without losing its error rate.

    caher-sweep decide profile=verdicts committed=reports/results/verdicts max_seeds=20 budget_h=12 dry_run=true

1. The committed runs (``committed=``, a results folder: every ``runs.csv`` under it, the λ grid's trajectory
   table beside its CSV) give every claim as the report judges it (reports.claims.all_claims).
2. Each claim has a look state (reports.sequential.LookState: the looks taken, the error spent), committed in
   ``<committed>/decide.json``; the committed 5-seed runs are its first look. A claim is read at each look at the
   nominal level the O'Brien-Fleming-type spending function allows there (reports.sequential.look_config), so
   that all its looks together keep a false yes at 5 %; a claim decided at a look is stopped.
3. For every claim still open, reports.needs gives the seeds a side that would decide it with 80 % power at its
   observed effect, and the readings of success an epoch it needs. The claims that fit ``max_seeds`` and whose
   cells' cost fits ``budget_h`` (cheapest first) get ``batch`` more seeds in each cell they read.
4. The plan and its cost are printed; without ``dry_run=true`` the batch is trained (one caher-sweep per cell:
   the profile's settings, the new seeds, ``train.evals_per_epoch`` where a speed needs it), exported to
   ``<committed>/decide/<cell>/runs.csv``, and a look is counted for every claim that reads a cell the batch
   grew, not only for those it was planned for (one cell serves several claims). Then the next batch, until the
   budget is spent or nothing more can be decided. ``algos=td3_caher`` grows only the claims whose every cell runs
   one of the methods named (the others are held back while their method's preset is still being screened).

Plain data, reports' pure functions and caher-sweep itself: nothing here trains but through caher-sweep."""

from __future__ import annotations

import dataclasses
import json
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from caher import identity, options
from caher.options import OptionError as DecideError  # bad input: one line, exit code 2

OPTIONS = {"profile": "verdicts", "committed": None, "max_seeds": "20", "budget_h": "12", "batch": "5",
           "jobs": "0", "dry_run": "false", "runs_dir": "runs", "data_dir": None, "tracking_uri": None,
           "state": None, "alpha": "0.05", "algos": ""}
STATE_FILE = "decide.json"
DECIDED = ("yes", "no")


@dataclass
class Growth:
    """A grid cell that a batch grows: the cell, the seeds it has and will have, the readings an epoch the new
    seeds take, the process minutes per seed, and the claims it is grown for."""

    cell: identity.Cell
    have: int
    want: int
    readings: int = 1
    seed_minutes: float = float("nan")
    claims: list[str] = field(default_factory=list)

    @property
    def key(self) -> str:
        return str(self.cell)

    @property
    def minutes(self) -> float:
        from reports.needs import reading_cost

        return (self.want - self.have) * self.seed_minutes * reading_cost(self.readings)


def overrides_of(cell: identity.Cell) -> list[str]:
    """The Hydra overrides of a cell (its record's, caher.identity.Cell.overrides)."""
    return cell.overrides()


def experiment_of(cell: identity.Cell) -> dict:
    """A one-cell experiment (experiments/sweeps/<name>.yaml's form) for ``cell``: its record's settings as the
    grid's methods, tasks and axes."""
    axes = {k: [v] for k, v in cell.settings().items()}
    methods, tasks = axes.pop("algo"), axes.pop("task")
    return {"reproduces": f"seeds added to {cell} (caher-sweep decide)", "methods": methods, "tasks": tasks,
            "axes": axes}


# ---- the evidence and the state ---------------------------------------------------------------------------

def load(committed: Path):
    """(tidy table, trajectories per run or None) of a results folder."""
    import pandas as pd

    from reports import gather, trajectories

    if not any(committed.rglob("runs.csv")):
        raise DecideError(f"committed={committed}: no runs.csv under it; give a results folder, e.g. "
                          "committed=reports/results/verdicts")
    df, _ = gather.read_union(gather.csv_files([str(committed)]), finished=True)
    per_run = None
    traj = sorted(committed.rglob(trajectories.FILE))
    if traj:
        t = pd.concat([trajectories.read(p) for p in traj], ignore_index=True)
        per_run = trajectories.per_run(t[t["run_id"].isin(set(df["run_id"]))])
    return df, per_run


def read_state(path: Path, max_n: int, alpha: float) -> dict:
    """{claim: LookState}; a claim not in the file starts with no look."""
    from reports.sequential import LookState

    if not path.is_file():
        return {}
    raw = json.loads(path.read_text())
    states = {k: LookState.from_dict(v) for k, v in raw.get("claims", {}).items()}
    for k, s in states.items():
        if s.max_n != max_n:
            raise DecideError(f"{path}: claim {k!r} was planned with max_seeds={s.max_n}; keep max_seeds={s.max_n} "
                              "(a changed maximum invalidates its earlier looks)")
    return states


def write_state(path: Path, states: dict) -> None:
    path.write_text(json.dumps({"claims": {k: s.to_dict() for k, s in sorted(states.items())}}, indent=1) + "\n")


def verdicts_at(df, per_run, cfg, floor, level: float):
    from reports import claims, tables
    from reports.build import demo_rates

    ctx = tables.Context(dataclasses.replace(cfg, ci=level), "verdicts", floor)
    return {v.statement: v for v in claims.all_claims(df, ctx, per_run, demo_rates=demo_rates(df))}


def look(df, per_run, states: dict, max_n: int, alpha: float) -> dict:
    """Read every claim at its own look: {claim: (Verdict at the look's level, LookState after it)}. A claim's
    look is counted when its seeds grew since its last one (the committed runs are the first)."""
    from reports import floor as floor_lib
    from reports.sequential import LookState, next_level, record_look
    from reports.stats import StatsConfig

    cfg, floor = StatsConfig(), floor_lib.read()
    base = verdicts_at(df, per_run, cfg, floor, cfg.ci)
    out, levels = {}, {}
    for name, v in base.items():
        s = states.get(name) or LookState(claim=name, max_n=max_n, alpha=alpha)
        n = v.n
        if s.answers and s.answers[-1] in DECIDED or n < cfg.verdict_seeds:
            out[name] = (v, s)
            continue
        if s.looks and n <= s.looks[-1]:  # no new seeds: the last look stands
            out[name] = (v, s)
            continue
        level = round(next_level(s, n), 6)
        levels.setdefault(level, []).append((name, s, n))
    for level, items in levels.items():
        at = verdicts_at(df, per_run, cfg, floor, level)
        for name, s, n in items:
            v = at[name]
            out[name] = (v, record_look(s, n, v.answer.value))
    return out


# ---- the plan -----------------------------------------------------------------------------------------------

def plan(read: dict, max_n: int, budget_min: float, batch: int, algos: frozenset[str] = frozenset()
         ) -> tuple[dict[identity.Cell, Growth], list[str]]:
    """The cells of the next batch and a line per claim saying why it is or is not in it. With ``algos``, only
    the claims whose every cell runs one of those methods grow (the others are held back: their method's preset
    may still change, and seeds added before it does would be stale)."""
    from reports.needs import claim_need, part_need

    cells: dict[identity.Cell, Growth] = {}
    lines, spent = [], 0.0
    todo = []
    for name, (v, s) in read.items():
        if s.answers and s.answers[-1] in DECIDED:
            lines.append(f"  decided: {name}: {s.answers[-1]} at look {len(s.looks)} ({s.looks[-1]} seeds a side)")
            continue
        need = claim_need(v)
        if need is None:
            lines.append(f"  nothing to add: {name}: {v.answer_text()}")
            continue
        if need.seeds is None:
            lines.append(f"  not decidable within the caps: {name}: {need.why}")
            continue
        if need.seeds > max_n:
            lines.append(f"  not decidable within the caps: {name}: needs about {need.seeds} seeds a side, "
                         f"max_seeds={max_n}")
            continue
        open_parts = [p for i, p in enumerate(v.parts) if part_need(p, held=i in v.no_parts) is not None]
        other = sorted({identity.Cell.parse(k).algo for p in open_parts for k in p.cells if k} - algos) if algos else []
        if other:
            lines.append(f"  held back (algos={','.join(sorted(algos))}): {name}: reads {', '.join(other)}")
            continue
        todo.append((need.minutes if math.isfinite(need.minutes) else math.inf, name, need, open_parts))
    for _, name, need, parts in sorted(todo, key=lambda t: t[0]):
        grow = {}
        for p in parts:
            for key, have, m in zip(p.cells, (p.n_a, p.n_b), p.seed_minutes):
                if not key:
                    continue
                cell = identity.Cell.parse(key)  # the tidy table's cell column, read once here
                c = cells.get(cell) or grow.get(cell) or Growth(cell, have, have, 1, m)
                want = min(max_n, max(c.want, have + batch))
                grow[cell] = Growth(cell, c.have, want, max(c.readings, need.readings), m, c.claims)
        cost = sum(c.minutes for c in grow.values()) - sum(cells[k].minutes for k in grow if k in cells)
        if spent + cost > budget_min:
            lines.append(f"  over the budget: {name}: this batch would cost {cost / 60:.1f} core-hours more")
            continue
        spent += cost
        for k, c in grow.items():
            c.claims.append(name)
            cells[k] = c
        lines.append(f"  planned: {name}: about {need.seeds} seeds a side at {need.readings} reading"
                     f"{'s' if need.readings > 1 else ''} an epoch in the end; this batch grows "
                     f"{', '.join(sorted(map(str, grow)))}")
    return cells, lines


def print_plan(cells: dict[identity.Cell, Growth], lines: list[str], budget_min: float, jobs: int) -> None:
    total = sum(c.minutes for c in cells.values())
    print(f"caher-sweep decide: {len(cells)} cell{'s' if len(cells) != 1 else ''} to grow, "
          f"{sum(c.want - c.have for c in cells.values())} runs, about {total / 60:.1f} core-hours "
          f"(about {total / 60 / max(1, jobs):.1f} h on {jobs} core{'s' if jobs != 1 else ''}; budget "
          f"{budget_min / 60 / max(1, jobs):.1f} h on {jobs} core{'s' if jobs != 1 else ''})")
    for c in sorted(cells.values(), key=lambda c: c.key):
        print(f"  {c.key}: seeds {c.have}..{c.want - 1} at {c.readings} reading{'s' if c.readings > 1 else ''} an "
              f"epoch, about {c.minutes / 60:.1f} core-hours, "
              f"for {len(c.claims)} claim{'s' if len(c.claims) != 1 else ''}")
    print("claims:")
    for line in lines:
        print(line)


# ---- one batch ----------------------------------------------------------------------------------------------

def train(cells: dict[identity.Cell, Growth], o: dict, committed: Path) -> None:
    """Train each cell's new seeds through caher-sweep (the profile's settings, those seeds, the readings), and
    export them to ``<committed>/decide/<cell>/runs.csv``."""
    from experiments.plan import load_yaml
    from experiments.sweep import run_sweep

    base = load_yaml("profile", o["profile"])
    for c in cells.values():
        with tempfile.TemporaryDirectory(prefix="caher-decide-") as tmp:
            d = Path(tmp)
            (d / "profiles").mkdir()
            prof = dict(base, seeds=list(range(c.have, c.want)), seeds_per_job=min(5, c.want - c.have))
            extra = [f"train.evals_per_epoch={c.readings}"] if c.readings > 1 else []
            prof["overrides"] = [*base.get("overrides", []), *extra]
            (d / "profiles" / f"{o['profile']}.yaml").write_text(yaml.safe_dump(prof))
            (d / "decide_cell.yaml").write_text(yaml.safe_dump(experiment_of(c.cell)))
            args = ["decide_cell", f"defs_dir={d}", f"profile={o['profile']}", f"jobs={o['jobs']}",
                    f"runs_dir={o['runs_dir']}"]
            args += [f"{k}={o[k]}" for k in ("data_dir", "tracking_uri") if o[k]]
            run_sweep(args, rerun=rerun_command(o, committed))
        out = committed / "decide" / c.key.replace("/", "+").replace(":", "-") / "runs.csv"
        out.parent.mkdir(parents=True, exist_ok=True)
        export(o, c.cell, out)


def stale(cells: dict[identity.Cell, Growth], o: dict, df) -> list[str]:
    """The cells to grow whose committed runs carry another config digest (caher.identity.config_digest) than
    their seed's run composed today under the profile, as caher-sweep composes it: a preset changed since."""
    from experiments import plan as sweep_plan

    prof = sweep_plan.load_yaml("profile", o["profile"])
    out = []
    for c in cells.values():
        ov = (*sweep_plan.search_path(), *overrides_of(c.cell), *sweep_plan.profile_overrides(prof, c.cell.task))
        cfg = sweep_plan.composed(ov)
        runs = df[df["cell"] == c.key][["seed", "config_digest"]].dropna().drop_duplicates()
        if any(identity.config_digest(dataclasses.replace(cfg, seed=int(seed))) != digest
               for seed, digest in runs.itertuples(index=False)):
            out.append(c.key)
    return out


def rerun_command(o: dict, committed: Path) -> str:
    """This command as its sweeps' hints print it (a stop's, a failure's: rerunning it resumes the batch), to copy
    into a shell in any folder: ``committed=`` and every option not at its default, each path absolute."""
    import os
    import shlex

    from caher.tracking import absolute_uri, redact

    words = ["caher-sweep", "decide"]
    for k, v in o.items():
        if k == "dry_run" or v is None or v == OPTIONS[k]:
            continue
        if k == "committed":
            v = str(committed)
        elif k in ("runs_dir", "data_dir", "state"):
            v = os.path.abspath(Path(v).expanduser())
        elif k == "tracking_uri":
            v = redact(absolute_uri(v))
        words.append(f"{k}={v}")
    return shlex.join(words)


def export(o: dict, cell: identity.Cell, out: Path) -> None:
    from reports import gather
    from caher.identity import DEFAULT_TRACKING_URI

    df, _ = gather.gather(o["profile"], o["tracking_uri"] or DEFAULT_TRACKING_URI)
    df = df[(df["cell"] == str(cell)) & gather.is_finished(df["status"])]
    gather.write_csv(df, out)
    print(f"{out}: {df['run_id'].nunique()} runs of {cell}")


# ---- the command --------------------------------------------------------------------------------------------

def parse(argv: list[str]) -> dict:
    """The options, every value checked (as given: rerun_command prints them back)."""
    _, o, _ = options.parse(argv, OPTIONS)
    if not o["committed"]:
        raise DecideError("decide needs committed=FOLDER, the results folder it adds to (e.g. "
                          "committed=reports/results/verdicts)")
    for k, low in (("max_seeds", 1), ("batch", 1), ("jobs", 0)):
        options.whole(k, o[k], low, f"{k}={OPTIONS[k]}")
    options.number("budget_h", o["budget_h"], "budget_h=12 (hours)")
    options.number("alpha", o["alpha"], "alpha=0.05")
    options.boolean("dry_run", o["dry_run"])
    return o


def run(argv: list[str]) -> dict:
    """The decide loop; returns the claims' states."""
    import os

    o = parse(argv)
    committed = Path(o["committed"]).resolve()
    if not committed.is_dir():
        raise DecideError(f"committed={o['committed']}: no such folder")
    max_n, batch, alpha = int(o["max_seeds"]), int(o["batch"]), float(o["alpha"])
    algos = frozenset(a for a in o["algos"].split(",") if a)
    dry_run = options.boolean("dry_run", o["dry_run"])
    jobs = int(o["jobs"]) or (os.cpu_count() or 1)
    budget = float(o["budget_h"]) * 60 * jobs  # process minutes: budget_h of wall time on `jobs` cores
    state_path = Path(o["state"]) if o["state"] else committed / STATE_FILE
    states = read_state(state_path, max_n, alpha)
    while True:
        df, per_run = load(committed)
        if algos - set(df["algo"]):  # a misspelt method would hold back every claim in silence
            bad = sorted(algos - set(df["algo"]))[0]
            raise DecideError(f"algos={o['algos']}: {bad} runs in no cell of {committed}"
                              f"{options.did_you_mean(bad, sorted(set(df['algo'])))}")
        read = look(df, per_run, states, max_n, alpha)
        states = {k: s for k, (_, s) in read.items()}
        if not dry_run:
            write_state(state_path, states)  # every look taken is committed before anything else runs
        cells, lines = plan(read, max_n, budget, batch, algos)
        old = stale(cells, o, df)
        if old:  # seeds of today's preset beside seeds of another config would be one cell of two runs
            raise DecideError(f"{len(old)} of the cells to grow hold committed runs of another config than their "
                              f"preset and profile give today ({', '.join(old[:3])}{' ...' if len(old) > 3 else ''}): "
                              f"train them again first (caher-sweep <grid> profile={o['profile']} committed="
                              f"{o['committed']} trains what no longer matches), then decide")
        print_plan(cells, lines, budget, jobs)
        if not cells or dry_run:
            return states
        train(cells, o, committed)
        budget -= sum(c.minutes for c in cells.values())


def main(argv: list[str]) -> None:
    import sys

    from experiments.launch import SweepStopped

    if options.wants_help(argv):
        print(__doc__.strip())
        print("\noptions (key=value): " + ", ".join(f"{k}={v if v is not None else ''}" for k, v in OPTIONS.items()))
        return
    try:
        run(argv)
    except SweepStopped as e:  # a stop in one of its sweeps: the runs resumable, the hint names this command
        print(f"caher-sweep decide: {e}", file=sys.stderr)
        raise SystemExit(128 + e.signum) from None
    except DecideError as e:  # caher.options.OptionError: its own bad input and its sweeps' (SweepError)
        print(f"caher-sweep decide: {e}", file=sys.stderr)
        raise SystemExit(2) from None
