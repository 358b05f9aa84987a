"""``caher-sweep``: the paper's experiments as resumable grids of ``caher-train`` runs.

Usage (``key=value`` options after the experiment)::

    caher-sweep table1 profile=quick jobs=2             # Table 1, 3 seeds, two runs at a time
    caher-sweep all profile=smoke                         # every experiment, CI-sized
    caher-sweep ratio profile=paper launcher=slurm        # on a SLURM cluster through submitit
    caher-sweep table1 profile=quick dry_run=true         # print the plan only
    caher-sweep table1 profile=paper device=cuda          # on a GPU: each cell's seeds in one process
    caher-sweep --help                                    # every experiment, profile and option

An experiment (``experiments/sweeps/<name>.yaml``) is data: the methods, the tasks and the grid axes
(override keys and their values). A profile (``experiments/sweeps/profiles/<name>.yaml``) holds the
seeds, epochs and eval episodes. Each run is keyed by its cell (``caher.identity.cell_key`` of its
composed config) and seed; its run dir follows from the key (``<runs_dir>/<profile>/<cell>/s<seed>``),
so a rerun finds it and skips it (finished), resumes it from its checkpoint into the same MLflow
run (cut off), restarts it (failed), or reports it (finished with a config the grid no longer
asks for; ``rerun_changed=true`` reruns it). Cells shared by several experiments are one set of runs.

This module is the command line (its options, help and checks); the plan is experiments/plan.py, its printed
form and estimate experiments/estimate.py, and running it experiments/launch.py.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

from caher import options
from caher.identity import DEFAULT_TRACKING_URI
from experiments import estimate, launch, plan
from experiments.launch import SweepStopped
from experiments.plan import BUILTIN, Run, SweepError

LAUNCHERS = ("local", "slurm", "submitit_local")
OPTIONS = {"profile": "quick", "defs_dir": None, "jobs": "0", "launcher": "local", "runs_dir": "runs", "data_dir": None,
           "tracking_uri": DEFAULT_TRACKING_URI, "rerun_changed": "false", "dry_run": "false",
           "slurm_partition": None, "slurm_time_min": "720", "slurm_signal_delay_s": "300",
           "only": None, "seeds_per_job": None, "device": None, "precision": None,
           "probe": "true", "committed": None, "extend_from": None, "export_to": None}
DEVICES = ("cpu", "cuda", "auto")
PRECISIONS = ("fp32", "bf16")
# What `caher-sweep --help` says of each option: (the value shown, what it does). Relative paths are made
# absolute against the folder caher-sweep is run from, once, before anything else reads them.
HELP = {
    "profile": ("quick", "seeds, epochs and eval episodes: one of the profiles above"),
    "jobs": ("0", "processes at a time; 0 = one per core"),
    "launcher": ("local", "local (processes on this machine), slurm (a SLURM cluster, through submitit), "
                          "submitit_local (submitit's local executor, to try the cluster path here)"),
    "runs_dir": ("runs", "run dirs: <runs_dir>/<profile>/<cell>/s<seed>, the sweep's logs in "
                         "<runs_dir>/<profile>/_logs"),
    "data_dir": ("data", "demonstration sets, built here first if missing (default: $CAHER_DATA, else data)"),
    "tracking_uri": (DEFAULT_TRACKING_URI, "the MLflow store; runs go to its experiment caher-<profile>"),
    "defs_dir": ("DIR", "experiments (<name>.yaml), profiles (profiles/<name>.yaml), algo presets (algo/<name>.yaml) "
                        "and Python modules of your own, beside the built-in ones (a file of DIR replaces the built-in "
                        "one of its name; docs/usage.md, \"Your own method\")"),
    "only": ("ALGO,...", "only these methods of the experiment, e.g. only=td3_caher,ddpgfd"),
    "seeds_per_job": ("K", "a cell's seeds K at a time in one process (impl=core methods; docs/stacked.md); "
                           "default: the profile's, or every seed with device=cuda"),
    "device": ("cpu|cuda|auto", "where the runs train (default: each preset's, cpu)"),
    "precision": ("fp32|bf16", "every run's arithmetic (agent.precision); bf16 only where the CPU or GPU "
                               "has bf16 units (default: the profile's)"),
    "rerun_changed": ("false", "true reruns finished runs whose config the grid no longer asks for"),
    "dry_run": ("false", "true prints the plan and starts nothing"),
    "probe": ("true", "false skips the few-second speed probe of this machine that scales the plan's estimate"),
    "committed": ("CSV,...", "tidy CSVs (caher-report export; a folder stands for every runs.csv under it) whose "
                             "finished runs count as done: a grid split over machines trains only what they lack"),
    "extend_from": ("PROFILE", "runs that this machine finished under PROFILE with fewer epochs and the same config "
                               "(<runs_dir>/PROFILE/<cell>/s<seed>) go on from their last checkpoint into this profile's "
                               "experiment, their epochs copied, instead of starting at epoch 0"),
    "export_to": ("FOLDER", "after each job that ends well, this store's finished runs of each grid of the sweep written "
                            "to FOLDER/<grid>/runs.csv (caher-report export --experiment GRID, over what that CSV holds): "
                            "a machine lost mid-sweep loses only the jobs still running"),
    "slurm_partition": ("NAME", "launcher=slurm: the partition (default: the cluster's)"),
    "slurm_time_min": ("720", "launcher=slurm: minutes a job may run before it is requeued from its checkpoint"),
    "slurm_signal_delay_s": ("300", "launcher=slurm: seconds before the time limit that SLURM signals the job to stop "
                                    "at a safe point and requeue itself (SLURM may send it up to 60 s earlier); with "
                                    "slurm_time_min <= 10 submitit counts every such signal, preemptions too, as a "
                                    "timeout, and requeues a job at most 3 times"),
}



# -- the command line ------------------------------------------------------------------------
def _first_comment(path: Path) -> str:
    """An experiment's one-line description: its YAML's first comment line, up to its last full stop."""
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            text = line.lstrip("# ").strip()
            return text if text.endswith(".") or ". " not in text else text[:text.rindex(". ") + 1]
    return ""


def usage() -> str:
    """``caher-sweep --help``: the command line, every experiment and profile with what it is, every option."""
    exps = [(e, _first_comment(plan.yaml_path("experiment", e))) for e in plan.names("experiment")]
    exps.append(("all", "every experiment above; the cells they share run once"))
    exps.append(("decide", "add seeds where they decide the paper's claims: caher-sweep decide committed=FOLDER "
                           "max_seeds=20 budget_h=12 [dry_run=true] (docs/reports.md)"))
    profs = []
    for name in plan.names("profile"):
        p = plan.load_yaml("profile", name)
        epochs = p.get("epochs") or {}
        ep = (estimate.plural(next(iter(epochs.values())), "epoch") if len(set(epochs.values())) == 1
              else " / ".join(f"{v} {k}" for k, v in epochs.items()) + " epochs")
        profs.append((name, f"{p.get('description', '')} ({estimate.plural(len(p['seeds']), 'seed')}, {ep})"))
    opts = [(f"{k}={HELP[k][0]}", HELP[k][1]) for k in OPTIONS]
    width = 24

    def rows(items):  # argparse's layout: a name too long for its column puts the text on the next line
        import textwrap

        out = []
        for a, b in items:
            text = textwrap.wrap(b, 100 - width - 2)
            first = f"  {a:<{width}}" if len(a) < width else f"  {a}\n{' ' * (width + 2)}"
            out.append(first + f"\n{' ' * (width + 2)}".join(text))
        return "\n".join(out)

    where = "" if plan.HERE == BUILTIN else f" (built-in and {plan.HERE})"
    return f"""usage: caher-sweep EXPERIMENT[,EXPERIMENT...]|all [key=value ...]

The paper's experiments as resumable grids of caher-train runs. It prints its plan (runs, what is finished,
the demo sets it builds first, an estimate), builds the demo sets, then trains the runs; a rerun of the same
command skips finished runs, resumes cut-off ones from their checkpoint and restarts failed ones.

experiments{where}:
{rows(exps)}

profiles (profile=NAME):
{rows(profs)}

options (key=value; relative paths are read from the folder you run caher-sweep in):
{rows(opts)}

examples:
  caher-sweep table1 profile=smoke                # every method once, in seconds per run: the plumbing works
  caher-sweep table1 profile=quick dry_run=true   # the plan of the quick Table 1, nothing started
  caher-sweep table1 profile=quick jobs=2         # the quick Table 1, two processes at a time
  caher-sweep all profile=paper launcher=slurm    # the paper's scale on a SLURM cluster

Then caher-report build --profile PROFILE (make report PROFILE=... in the checkout) writes the tables and
figures to reports/out/PROFILE/index.html; the runs are in MLflow (make mlflow-ui)."""


def parse(argv: list[str]) -> tuple[list[str], dict[str, str]]:
    if not argv or "=" in argv[0] or argv[0].startswith("-"):
        raise SweepError(f"name an experiment first: caher-sweep <{'|'.join(plan.names('experiment'))}|all> profile=... "
                         "(caher-sweep --help says what each experiment, profile and option is)")
    _, opts, _ = options.parse(argv[1:], OPTIONS, more="caher-sweep --help says what each does")
    here = plan.HERE = Path(os.path.abspath(Path(opts["defs_dir"]).expanduser())) if opts["defs_dir"] else BUILTIN
    if not here.is_dir():
        raise SweepError(f"defs_dir={here} is not a directory: point it to a folder of your experiment, profile "
                         "(profiles/) and algo preset (algo/) YAMLs")
    if opts["defs_dir"]:  # its Python modules (a class of your own, named in plugins=[...]) import here and in every run
        sys.path.insert(0, str(here))
        os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(here), os.environ.get("PYTHONPATH", "")) if p)
    exp = argv[0]
    experiments = plan.names("experiment") if exp == "all" else exp.split(",")
    for e in experiments:
        plan.load_yaml("experiment", e)
    return experiments, opts


def precision_of(r: Run) -> str:
    """The run's ``agent.precision`` (the last override that sets it; the schema's fp32 otherwise)."""
    return next((o.split("=", 1)[1] for o in reversed(r.overrides) if o.startswith("agent.precision=")), "fp32")


def check_precision(runs: list[Run], device: str | None) -> None:
    """bf16 on a CPU without bf16 matrix units is refused before anything starts (caher.hardware)."""
    from caher.hardware import check_precision as check

    bf16 = [r for r in runs if precision_of(r) == "bf16"]
    if not bf16:
        return
    try:
        check("bf16", device or "cpu")
    except ValueError as e:
        raise SweepError(f"{len(bf16)} runs ask for bf16: {e}; in a sweep, precision=fp32") from None


def absolute_paths(o: dict[str, str | None], cwd: Path | None = None) -> None:
    """``data_dir`` (default ``$CAHER_DATA``, else ``data``), ``runs_dir`` and an ``sqlite:///`` or file store in
    ``tracking_uri`` made absolute against ``cwd`` (the folder caher-sweep runs in), once, before anything reads
    them: the runs train with the checkout as their working directory (``execute``), where a relative path
    would name another folder. ``defs_dir`` is made absolute where it is read (``parse``)."""
    from caher.tracking import absolute_uri

    base = Path(cwd) if cwd is not None else Path.cwd()

    def absolute(p: str) -> str:
        return os.path.abspath(base / Path(p).expanduser())

    o["data_dir"] = absolute(o["data_dir"] or os.environ.get("CAHER_DATA") or "data")
    o["runs_dir"] = absolute(o["runs_dir"])
    if o.get("export_to"):
        o["export_to"] = absolute(o["export_to"])
    o["tracking_uri"] = absolute_uri(o["tracking_uri"], base)


def rerun_command(argv: list[str], o: dict[str, str | None]) -> str:
    """The user's own command as the hints print it (a stop's, a failure's), to copy into a shell in any folder:
    the experiment and every option given (``dry_run=`` left out), each path as the sweep read it, absolute
    (``defs_dir``, ``data_dir``, ``runs_dir``, ``export_to``, a file store in ``tracking_uri``, ``committed``), and the
    ``data_dir`` that ``$CAHER_DATA`` chose. Call it after :func:`absolute_paths`."""
    import shlex

    from caher.tracking import redact

    given = [a.partition("=")[0] for a in argv[1:]] + (["data_dir"] if os.environ.get("CAHER_DATA") else [])
    words = ["caher-sweep", argv[0]]
    for k in dict.fromkeys(given):
        v = o[k]
        if k == "dry_run":
            continue
        if k == "defs_dir":
            v = str(plan.HERE)
        elif k == "committed":
            v = ",".join(os.path.abspath(Path(p.strip()).expanduser()) for p in v.split(",") if p.strip())
        elif k == "tracking_uri":
            v = redact(v)
        words.append(f"{k}={v}")
    return shlex.join(words)


def exporter(o: dict, experiments: list[str]):
    """``export_to``: what runs after each job that ended well, the grids of the sweep that hold its cell
    exported to ``<export_to>/<grid>/runs.csv`` (reports.gather.export, merged over the CSV there); a line to
    print. An export that fails says so and how to write it by hand; the sweep goes on."""
    def after(job) -> str:
        from reports.gather import export

        lines = []
        for grid in sorted({g for r in job.runs for g in r.experiments} & set(experiments)):
            out = Path(o["export_to"]) / grid / "runs.csv"
            try:
                lines.append(f"caher-sweep: {export(o['profile'], o['tracking_uri'], out, grid)}")
            except Exception as e:  # the sweep's runs matter more than their export
                lines.append(f"caher-sweep: export_to: {out} not written ({str(e).splitlines()[0] if str(e) else type(e).__name__}); "
                             f"caher-report export --profile {o['profile']} --experiment {grid} -o {out} writes it")
        return "\n".join(lines)
    return after


def run_sweep(argv: list[str], rerun: str | None = None) -> list[dict]:
    """The sweep of ``argv``: plan, demo sets, runs; a result row per run. ``rerun``: the command its hints name
    to resume or restart them (default: this one, :func:`rerun_command`; caher-sweep decide names its own)."""
    experiments, o = parse(argv)
    profile = plan.load_yaml("profile", o["profile"])
    options.choice("launcher", o["launcher"], LAUNCHERS)
    jobs = options.whole("jobs", o["jobs"], 0, "jobs=2 (0 = one per core)") or (os.cpu_count() or 1)
    absolute_paths(o)
    rerun = rerun or rerun_command(argv, o)
    slurm = launch.slurm_settings(o)
    data_dir = o["data_dir"]
    rerun_changed, dry_run, probe_on = (options.boolean(k, o[k]) for k in ("rerun_changed", "dry_run", "probe"))
    # Every value checked before the plan is composed, and the plan before anything is built or started.
    device = options.choice("device", o["device"], DEVICES)
    options.choice("precision", o["precision"], PRECISIONS)
    # A GPU runs a cell's seeds best stacked (one small network leaves most of it idle, docs/stacked.md):
    # with device=cuda a cell's seeds are one process unless seeds_per_job says otherwise.
    spj = (o["seeds_per_job"] if o["seeds_per_job"] is not None
           else len(profile["seeds"]) if device == "cuda" else profile.get("seeds_per_job", 1))
    seeds_per_job = options.whole("seeds_per_job", spj, 1, "seeds_per_job=3 trains a cell's 3 seeds in one process "
                                                           "(1 = one seed per process)")
    try:
        runs = plan.plan_runs(experiments, o["profile"], o["runs_dir"], data_dir)
    except Exception as e:  # a preset (of a defs_dir) or a profile's override that Hydra refuses: one line
        from hydra.errors import HydraException
        from omegaconf.errors import OmegaConfBaseException

        if not isinstance(e, (HydraException, OmegaConfBaseException)):
            raise
        from caher.validate import compose_error

        raise SweepError(f"composing the grid's runs: {compose_error(e)}") from None
    if o["only"]:  # a subset of the methods, e.g. only=ddpgfd,gail to rerun two of them
        keep = set(options.some_of("only", o["only"], sorted({r.algo for r in runs})))
        runs = [r for r in runs if r.algo in keep]
    if device is not None:
        if device == "cuda" and o["launcher"] == "local" and not dry_run:
            import torch

            if not torch.cuda.is_available():
                raise SweepError("device=cuda but torch sees no CUDA device here: use device=cpu, or run on a GPU "
                                 "machine (launcher=slurm sends the runs to the cluster's)")
        for r in runs:
            r.device = device
    if o["precision"] is not None:  # every run's arithmetic (agent.precision), after the profile's overrides
        for r in runs:
            r.overrides.append(f"agent.precision={o['precision']}")
    check_precision(runs, device)
    if o["committed"]:  # after every override of the runs' configs, which the digest covers
        plan.mark_committed(runs, o["committed"], o["profile"])
    if o["extend_from"]:  # what is still to start, from another profile's shorter runs
        src = Path(o["runs_dir"]) / o["extend_from"]
        if o["extend_from"] == o["profile"] or not src.is_dir():
            raise SweepError(f"extend_from={o['extend_from']}: " + ("this profile's own runs resume without it"
                             if o["extend_from"] == o["profile"] else f"no run dirs in {src}") +
                             "; name another profile whose runs this machine holds under runs_dir")
        plan.mark_extensions(runs, o["runs_dir"], o["extend_from"])
    here = None
    if probe_on and "update_ms" in (profile.get("probe_ref") or {}) and o["launcher"] == "local":
        from experiments.probe import probe

        here = probe(precision_of(runs[0]) if runs else "fp32")  # a few seconds: this machine's speed, for the estimate
    todo = estimate.print_plan(runs, experiments, o["profile"], profile, jobs, o["launcher"], rerun_changed, seeds_per_job,
                               here)
    sets, demo_paths = launch.demo_sets([r for job in todo for r in job.runs], profile, data_dir)
    estimate.print_where(sets, o)
    if dry_run or not todo:
        return []
    try:
        launch.init_store(o["tracking_uri"], f"caher-{o['profile']}")
        launch.build_demo_sets(sets, workers=os.cpu_count() or 1)  # each set written whole or not at all
    except KeyboardInterrupt:
        raise SweepStopped(launch.stop_summary([], signal.SIGINT, sum(len(j.runs) for j in todo), rerun),
                           signal.SIGINT) from None
    t0 = time.time()
    results = launch.launch(todo, o["profile"], jobs, o["launcher"], o["tracking_uri"], o["data_dir"], demo_paths,
                            o["runs_dir"], slurm, rerun, after=exporter(o, experiments) if o["export_to"] else None)
    failed = [r for r in results if r["rc"] != 0]
    took = estimate.duration(time.time() - t0, about=False)
    print(f"caher-sweep: {len(results) - len(failed)} of {len(results)} runs ended well in {took}"
          + (f"; {len(failed)} failed (rerun the same command to restart them: {rerun})" if failed else ""))
    return results


def main() -> None:
    argv = sys.argv[1:]
    if not argv or options.wants_help(argv):
        defs = next((a.partition("=")[2] for a in argv if a.startswith("defs_dir=")), "")
        plan.HERE = Path(defs).expanduser().absolute() if defs and Path(defs).is_dir() else BUILTIN
        # with no arguments the same text, as an error (exit 2): nothing was asked for
        print(usage(), file=sys.stdout if argv else sys.stderr)
        sys.exit(0 if argv else 2)
    try:
        results = run_sweep(argv)
    except SweepStopped as e:
        print(f"caher-sweep: {e}", file=sys.stderr)
        sys.exit(128 + e.signum)
    except KeyboardInterrupt:  # Ctrl-C before the plan was printed: nothing was built or started
        print("caher-sweep: stopped by SIGINT before any run started: 0 finished, 0 cut off, nothing built",
              file=sys.stderr)
        sys.exit(128 + signal.SIGINT)
    except SweepError as e:
        print(f"caher-sweep: error: {e}", file=sys.stderr)
        sys.exit(2)
    if any(r["rc"] != 0 for r in results):
        sys.exit(1)


if __name__ == "__main__":
    main()
