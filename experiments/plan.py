"""What a sweep trains: its experiments' grids composed into runs, each keyed by its cell
(``caher.identity.cell_key`` of its composed config) and seed, with its state from its run dir.

The run dir follows from the key (``<runs_dir>/<profile>/<cell>/s<seed>``), so a rerun finds it and skips it
(finished), resumes it from its checkpoint into the same MLflow run (cut off), restarts it (failed), or reports
it (finished with a config the grid no longer asks for). Cells shared by several experiments are one set of
runs. The runs to train are grouped into processes (``group_jobs``: one run, or K seeds of one cell)."""

from __future__ import annotations

import dataclasses
import functools
import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from omegaconf import OmegaConf

# What makes two configs the same run (comparable: all keys but caher.identity.VOLATILE) and a run dir's files
from caher.identity import CONFIG_FILE, JOB_FILE, SPOOL_DIR, STATUS_FILE, comparable, resumable
from caher.options import OptionError as SweepError  # bad input: one line, exit code 2

ROOT = Path(__file__).resolve().parents[1]  # the checkout: the runs train with it as their working directory
BUILTIN = Path(__file__).parent / "sweeps"
HERE = BUILTIN  # option defs_dir: read before the built-in experiments and profiles/ (see _folders)


def _folders(kind: str) -> list[Path]:
    """Where experiments (or profiles) are read from: a ``defs_dir`` first, then the built-in ones, so that a
    file of the defs_dir replaces the built-in one of its name and adds to the rest."""
    return [d / "profiles" if kind == "profile" else d for d in dict.fromkeys((HERE, BUILTIN))]


def names(kind: str) -> list[str]:
    return sorted({p.stem for folder in _folders(kind) for p in folder.glob("*.yaml")})


def yaml_path(kind: str, name: str) -> Path:
    valid = names(kind)
    if name not in valid:
        from caher.options import did_you_mean

        extra = ["all"] if kind == "experiment" else []
        raise SweepError(f"unknown {kind} {name!r}: use one of {', '.join(valid + extra)}"
                         f"{did_you_mean(name, valid + extra)}")
    return next(f / f"{name}.yaml" for f in _folders(kind) if (f / f"{name}.yaml").is_file())


def load_yaml(kind: str, name: str) -> dict:
    """An experiment's or a profile's YAML; a profile is checked against its typed schema (experiments.profiles),
    so that a typo in one fails here, in one line."""
    path = yaml_path(kind, name)
    d = yaml.safe_load(path.read_text())
    if kind == "profile":
        from experiments.profiles import ProfileError, from_dict

        try:
            from_dict(d or {}, str(path))
        except ProfileError as e:
            raise SweepError(str(e)) from None
    return d


# -- the grid ----------------------------------------------------------------------------------
def search_path() -> list[str]:
    """A ``defs_dir`` with an ``algo/`` folder adds its presets to the built-in ones (a user's own method,
    docs/usage.md): Hydra's search path, passed to every compose and every ``caher-train`` of the sweep."""
    return [f"hydra.searchpath=[file://{HERE}]"] if (HERE / "algo").is_dir() else []


@functools.lru_cache(maxsize=None)
def composed(overrides: tuple[str, ...]):
    """The typed config of these overrides, composed once a plan (plan_runs clears it: presets and profiles are
    read anew by each plan)."""
    from experiments.train import compose

    return compose(list(overrides))


def preset_uses_demos(algo: str) -> bool:
    d = composed((*search_path(), f"algo={algo}")).demos
    return bool(d.path) or d.count > 0


def algo_task(overrides: list[str]) -> tuple[str, str]:
    """The algo and task that a cell's key begins with (caher.identity.cell_key), from its overrides' group
    choices alone: the algo a preset names and the task a task file names, each composed once."""
    search = tuple(search_path())
    choice = dict(o.split("=", 1) for o in overrides if o.startswith(("algo=", "task=")))
    return composed((*search, f"algo={choice['algo']}")).algo, composed((*search, f"task={choice['task']}")).task.name


def cell_overrides(exp: dict) -> list[list[str]]:
    """Every grid point of an experiment as a list of Hydra overrides. Demo axes apply only to the
    methods whose preset uses demos, so ``ddpg`` and ``ddpg_her`` get one cell per task."""
    out, seen = [], set()
    axes = exp.get("axes") or {}
    for algo in exp["methods"]:
        keys = [k for k in axes if not (k.startswith("demos.") and not preset_uses_demos(algo))]
        for task in exp["tasks"]:
            for values in itertools.product(*(axes[k] for k in keys)):
                ov = [*search_path(), f"algo={algo}", f"task={task}",
                      *(f"{k}={override_value(v)}" for k, v in zip(keys, values))]
                if tuple(ov) not in seen:
                    seen.add(tuple(ov))
                    out.append(ov)
    return out


def override_value(v) -> str:
    """A value as a Hydra override writes it: quoted where a ``:`` or ``,`` would split it."""
    s = str(v)
    return f"'{s}'" if any(c in s for c in ":,") else s


@dataclass
class Run:
    cell: str
    seed: int
    overrides: list[str]  # the cell's overrides + the profile's (no seed, no run dir)
    epochs: int
    algo: str
    impl: str = "core"  # the class that runs it (caher.algos): only impl=core stacks seeds in one process
    experiments: list[str] = field(default_factory=list)
    run_dir: Path = Path()
    state: str = "start"  # finished | committed | resume | extend | start | restart | changed
    done_epochs: int = 0
    source: Path | None = None  # state extend: the run dir of another profile that it goes on from
    why: str = ""
    device: str | None = None  # the sweep's device= option (where it runs: not part of the cell)

    @property
    def key(self) -> str:
        return f"{self.cell}#s{self.seed}"

    def config(self):
        """The config caher-train composes for this run: its cell's under the profile, composed once a plan, with
        its seed (no preset interpolates the seed: tests/test_sweep.py checks that the two agree)."""
        return dataclasses.replace(composed(tuple(self.overrides)), seed=self.seed)


@dataclass
class Job:
    """One process: one run, or K consecutive seeds of one cell trained together (``train.seeds_per_process``,
    caher/stacked.py), whose seed dirs are the runs' own dirs (``<cell dir>/s<seed>``)."""
    runs: list[Run]

    @property
    def first(self) -> Run:
        return self.runs[0]

    @property
    def resume(self) -> bool:
        return self.first.state == "resume"

    @property
    def name(self) -> str:
        r = self.first
        return r.key if len(self.runs) == 1 else f"{r.cell}#s{r.seed}-{self.runs[-1].seed}"


def _job_seeds(run_dir: Path) -> tuple[int, ...] | None:
    """The seeds of the K-seed job that made this run dir (its ``job.json``), or None for a single-seed run."""
    f = run_dir / JOB_FILE
    if not f.is_file():
        return None
    return tuple(int(x) for x in json.loads(f.read_text())["seeds"])


def group_jobs(todo: list[Run], seeds_per_job: int) -> list[Job]:
    """The processes that run ``todo``: runs to resume as the jobs that made them (one process per K-seed job),
    runs to start (or to extend from one epoch) in chunks of up to ``seeds_per_job`` consecutive seeds of one cell (impl=core cells only;
    the others one run per process). Order: the first run's place in ``todo`` (seed-major)."""
    jobs: list[Job] = []
    by_job: dict[tuple, Job] = {}
    fresh: dict[str, list[Run]] = {}
    for r in todo:
        if r.state == "resume":
            seeds = _job_seeds(r.run_dir)
            if seeds and len(seeds) > 1:
                key = (r.cell, seeds)
                if key not in by_job:
                    by_job[key] = Job([])
                    jobs.append(by_job[key])
                by_job[key].runs.append(r)
                continue
            jobs.append(Job([r]))
        elif seeds_per_job > 1 and r.impl == "core":  # a job starts all its seeds at one epoch
            fresh.setdefault((r.cell, r.state, r.done_epochs), []).append(r)
        else:
            jobs.append(Job([r]))
    for runs in fresh.values():
        runs.sort(key=lambda r: r.seed)
        chunk: list[Run] = []
        for r in runs:
            if chunk and (len(chunk) == seeds_per_job or r.seed != chunk[-1].seed + 1):
                jobs.append(Job(chunk))
                chunk = []
            chunk.append(r)
        if chunk:
            jobs.append(Job(chunk))
    order = {id(r): i for i, r in enumerate(todo)}
    return sorted(jobs, key=lambda j: order[id(j.first)])


def plan_runs(experiments: list[str], profile_name: str, runs_dir: str | Path, data_dir: str | None = None) -> list[Run]:
    """The runs of these experiments under a profile, shared cells once, each with its state."""
    from caher.identity import Cell, CellError, check_axes

    composed.cache_clear()  # presets and profiles are read anew by each plan
    profile = load_yaml("profile", profile_name)
    exps = {name: load_yaml("experiment", name) for name in experiments}
    for name, exp in exps.items():  # an axis the cell record lacks would merge two settings into one cell
        try:
            check_axes(["algo", "task", *(exp.get("axes") or {})], grid=name)
        except CellError as e:
            raise SweepError(str(e)) from None
    every = {name: load_yaml("experiment", name) for name in names("experiment")}
    member: dict[str, set[str]] = {}  # cell -> every experiment (of all, not just these) holding it
    cells: dict[str, tuple[list[str], str, str, str]] = {}
    # Another grid's cell can be one of these only with the same algo and task (the key's first two parts):
    # the others are not composed, which is most of a plan's time for a grid of its own.
    wanted = {algo_task(ov) for name in exps for ov in cell_overrides(exps[name])}
    for name, exp in every.items():
        for ov in cell_overrides(exp):
            if name not in exps and algo_task(ov) not in wanted:
                continue
            cfg = composed(tuple(ov))  # the same overrides in two grids (their shared cells): once
            cell = Cell.of(cfg)
            key = str(cell)
            member.setdefault(key, set()).add(name)
            if name in exps and key not in cells:
                cells[key] = (ov, cfg.algo, cfg.impl, cell.task)
    runs = []
    # Seed-major, so that every cell has a run early in a sweep that is cut off.
    tasks = profile.get("tasks")  # a profile may train some tasks only (e.g. long: Push)
    for seed, (key, (ov, algo, impl, task)) in itertools.product(profile["seeds"], cells.items()):
        if tasks is not None and task not in tasks:
            continue
        epochs = int(profile["epochs"][task])
        prof = profile_overrides(profile, task)
        r = Run(cell=key, seed=int(seed), overrides=[*ov, *prof], epochs=epochs, algo=algo, impl=str(impl),
                experiments=sorted(member[key]))
        r.run_dir = run_dir_of(runs_dir, profile_name, key, int(seed))
        runs.append(r)
    for r in runs:
        classify(r, data_dir)
    return runs


def profile_overrides(profile: dict, task: str) -> list[str]:
    """What a profile adds to a cell's overrides on ``task``: its epochs there, its eval episodes, its overrides."""
    return [f"train.epochs={int(profile['epochs'][task])}", f"train.eval_episodes={profile['eval_episodes']}",
            *profile.get("overrides", [])]


def run_dir_of(runs_dir: str | Path, profile_name: str, cell: str, seed: int) -> Path:
    """A sweep's run dir of a cell's seed: ``<runs_dir>/<profile>/<cell>/s<seed>`` (``:`` written as ``-``)."""
    return Path(runs_dir) / profile_name / cell.replace(":", "-") / f"s{seed}"


def classify(r: Run, data_dir: str | None = None) -> None:
    """Set ``r.state`` from its run dir: the trainer's ``status.json`` and saved ``config.yaml``."""
    from caher.algos import length_bound
    from caher.tracking import flatten
    from experiments.train import load_saved

    status_file, saved = r.run_dir / STATUS_FILE, r.run_dir / CONFIG_FILE
    if not status_file.is_file() or not saved.is_file():
        r.state = "start"
        return
    st = json.loads(status_file.read_text())
    r.done_epochs = int(st.get("epoch", 0))
    want = comparable(r.config())
    saved_cfg = OmegaConf.to_object(load_saved(saved))
    have, started_for = comparable(saved_cfg), saved_cfg.train.epochs
    if want != have:
        w, h = flatten(want), flatten(have)
        diff = sorted(k for k in w.keys() | h.keys() if w.get(k) != h.get(k))
        r.state, r.why = "changed", ", ".join(diff[:4]) + (" ..." if len(diff) > 4 else "")
    elif started_for != r.epochs and (bound := length_bound(r.config())):  # its epochs differ from a run of r.epochs
        r.state, r.why = "changed", f"train.epochs {started_for} -> {r.epochs}: {bound}"
    elif st.get("status") == "FAILED":
        r.state, r.why = "restart", st.get("reason", "failed")
    elif st.get("status") == "FINISHED" and r.done_epochs >= r.epochs:
        # A run that ended while its store was away keeps what the store did not take in its spool, and stays
        # RUNNING there: resuming it (nothing left to train) sends the rest and ends its MLflow run.
        from caher.tracking import Spool

        waiting = Spool(r.run_dir / SPOOL_DIR).pending()
        r.state = "resume" if waiting and resumable(r.run_dir) else "finished"
        if r.state == "resume":
            r.why = f"{len(waiting)} MLflow records wait in its {SPOOL_DIR}"
    elif resumable(r.run_dir):
        r.state = "resume"
    else:
        r.state = "start"


def mark_committed(runs: list[Run], paths: str, profile_name: str) -> None:
    """Runs with nothing in their run dir (state ``start``) that the tidy CSVs ``paths`` (comma-separated files,
    or folders standing for every runs.csv under them) hold as FINISHED, in this profile, with the same
    :func:`caher.identity.config_digest` and at least the epochs asked for: state ``committed``, not trained
    again. So a grid whose parts ran on machines that are gone, each part's CSV committed, finishes on this
    one; ``caher-report build --from`` those CSVs and this store's export gives the whole report."""
    import pandas as pd

    from caher.algos import length_bound
    from caher.identity import config_digest

    files: list[Path] = []
    for part in filter(None, (x.strip() for x in paths.split(","))):
        p = Path(part).expanduser()
        found = sorted(p.rglob("runs.csv")) if p.is_dir() else [p] if p.is_file() else []
        if not found:
            raise SweepError(f"committed={part}: no such CSV{' under it' if p.is_dir() else ''}; name tidy CSVs "
                             "(caher-report export) or a folder holding runs.csv files")
        files += found
    done: dict[tuple[str, str], int] = {}  # (run name, config digest) -> epochs reached
    for f in files:
        df = pd.read_csv(f, dtype=str)
        need = {"run_name", "profile", "status", "epoch"}
        if not need <= set(df.columns):
            raise SweepError(f"committed={f}: not a tidy CSV (it lacks {', '.join(sorted(need - set(df.columns)))}); "
                             "name the runs.csv that caher-report export writes")
        if "config_digest" not in df.columns:
            continue  # an export from before runs carried their digest: nothing in it can be matched
        df = df[(df["profile"] == profile_name) & (df["status"] == "FINISHED")].dropna(subset=["config_digest"])
        for (name, digest), g in df.groupby(["run_name", "config_digest"]):
            done[name, digest] = max(done.get((name, digest), 0), int(pd.to_numeric(g["epoch"]).max()))
    names = {n for n, _ in done}
    for r in runs:
        name = f"{r.cell}/s{r.seed}"
        if r.state != "start" or name not in names:
            continue  # what this machine's run dir holds comes first
        digest = config_digest(r.config())
        reached = done.get((name, digest), 0)
        # a longer run holds a run of these epochs as its first ones, unless its length shaped them
        if reached == r.epochs or (reached > r.epochs and not length_bound(r.config())):
            r.state = "committed"


def mark_extensions(runs: list[Run], runs_dir: str | Path, source_profile: str) -> None:
    """Runs with nothing in their run dir (state ``start``) whose run under the profile ``source_profile``
    (``<runs_dir>/<source_profile>/<cell>/s<seed>``) is the same run (config and seed; caher.identity.VOLATILE
    aside) and finished with fewer epochs: state ``extend``, trained from that run's last checkpoint on into this
    profile's experiment, its epochs copied (``caher-train extend_from=``); that run is left as it is."""
    from caher.algos import length_bound

    for r in runs:
        if r.state != "start":
            continue
        if bound := length_bound(r.config()):
            r.why = f"not extended: {bound}"
            continue
        src = run_dir_of(runs_dir, source_profile, r.cell, r.seed)
        other = dataclasses.replace(r, run_dir=src)
        classify(other)
        finished = (src / STATUS_FILE).is_file() and json.loads((src / STATUS_FILE).read_text()).get("status") == "FINISHED"
        if finished and other.state == "resume" and 0 < other.done_epochs < r.epochs:
            r.state, r.source, r.done_epochs = "extend", src, other.done_epochs
