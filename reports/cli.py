"""caher-report: the paper's tables and figures from an MLflow store (or from exported tidy CSVs).

    caher-report build --profile quick [--tracking-uri URI] [--out reports/out/quick]
    caher-report build --from runs.csv [more.csv | a folder ...] [--profile quick]
    caher-report export --profile quick -o runs.csv
    caher-report trajectories --profile quick -o trajectories.csv.gz  # Figures 14-15's table, beside runs.csv
    caher-report floor --from runs.csv                                 # the chance floor (needs the envs)
    caher-report curves --from runs.csv --algo td3_caher               # per-seed success per epoch, markdown
    caher-report render runs/quick/.../s0 -o episode.gif               # one eval episode of a run's policy
    caher-report clips --profile quick                                 # one clip per λ of Figures 14-15's grid
    caher-report compare mine.csv --with reports/results/verdicts      # your runs beside the committed ones
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from pathlib import Path

import pandas as pd

from .gather import (DEFAULT_URI, REPORT_TAG, ReportError, csv_files, experiment_name, export, gather, merge_export,
                     read_csv, read_union, write_csv)
from .stats import EMA_FORMS, StatsConfig


def _uri(args) -> str:
    return args.tracking_uri or os.environ.get("MLFLOW_TRACKING_URI") or DEFAULT_URI


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="caher-report", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    store = argparse.ArgumentParser(add_help=False)
    store.add_argument("--profile", help="a profile (smoke, quick, curves, long, paper or your own): reads MLflow experiment caher-<profile>")
    store.add_argument("--tracking-uri", help=f"MLflow store (default: $MLFLOW_TRACKING_URI or {DEFAULT_URI})")
    b = sub.add_parser("build", parents=[store], help="write tables, claims, figures and index.html under --out")
    b.add_argument("--from", dest="from_csv", metavar="CSV", nargs="+",
                   help="build from tidy CSVs (caher-report export) or folders holding runs.csv, their runs' union, "
                        "instead of a store")
    b.add_argument("--out", help="output folder (default reports/out/<profile>)")
    b.add_argument("--no-log", action="store_true", help="do not log the report as an MLflow run")
    b.add_argument("--ema", choices=EMA_FORMS, default=StatsConfig.ema,
                   help="eq. 20's start: bias-corrected (default) or anchored at the first value")
    b.add_argument("--beta", type=float, default=StatsConfig.beta, help="EMA weight of eq. 20 (default %(default)s)")
    b.add_argument("--threshold", type=float, default=StatsConfig.threshold,
                   help="success level of 'env steps to threshold' (default %(default)s)")
    b.add_argument("--final-window", type=int, default=StatsConfig.final_window,
                   help="final success: mean of the last N epochs (default %(default)s)")
    b.add_argument("--floor", help="chance-floor table (default reports/results/chance_floor.csv)")
    b.add_argument("--trajectories", help="trajectory table for Figures 14-15 (default: trajectories.csv.gz beside "
                                          "each --from CSV; from a store: extracted from its artifacts)")
    b.add_argument("--formats", default="png,pdf", help="figure file formats (default %(default)s)")
    b.add_argument("--plateau", metavar="CSV", nargs="+",
                   help="tidy CSVs or folders of Tables 1-2's methods run to their plateau (caher-sweep table1,table2 "
                        "profile=plateau): a column of their best EMA beside the budgeted runs' in Tables 1-2")
    e = sub.add_parser("export", parents=[store], help="write the tidy per-(run, epoch) table as CSV")
    e.add_argument("-o", "--output", required=True, help="CSV path")
    e.add_argument("--from", dest="from_csv", metavar="CSV", nargs="+",
                   help="tidy CSVs or folders holding runs.csv instead of a store: their runs replace -o's runs of the "
                        "same cells and seeds (runs trained again, e.g. under a changed preset) and the rest stay")
    e.add_argument("--unfinished", action="store_true",
                   help="also the runs not finished (RUNNING, KILLED, FAILED) with the epochs they logged, their "
                        "status column saying so: build and committed= still take FINISHED runs only")
    e.add_argument("--experiment", metavar="GRID",
                   help="only the runs of this grid's cells (table1, table2, demos, ratio, lambda): one CSV a grid, "
                        "as reports/results/<profile>/<grid>/runs.csv")
    e.add_argument("--replace", action="store_true",
                   help="write this store's runs only; by default the runs an existing CSV at -o holds and this store "
                        "lacks (an earlier machine's part of the grid) are kept")
    t = sub.add_parser("trajectories", parents=[store], help="write the λ grid's trajectory table (Figures 14-15)")
    t.add_argument("-o", "--output", required=True, help="path, e.g. reports/results/quick/trajectories.csv.gz")
    f = sub.add_parser("floor", help="compute the chance floor (zero action on the runs' eval episodes)")
    f.add_argument("--from", dest="from_csv", metavar="CSV", nargs="*", default=[],
                   help="tidy CSVs or folders: the (task, eval episodes, seed, epoch) sets their runs evaluated on")
    f.add_argument("--eval-episodes", type=int, help="a grid instead: eval episodes per epoch")
    f.add_argument("--seeds", default="0-4", help="the grid's seeds, e.g. 0-4 or 0,1,2 (default %(default)s)")
    f.add_argument("--epochs", default="1-10", help="the grid's epochs (default %(default)s)")
    f.add_argument("--tasks", default="push,pick_and_place", help="the grid's tasks (default %(default)s)")
    f.add_argument("-o", "--output", help="the table to add to (default reports/results/chance_floor.csv)")
    c = sub.add_parser("curves", parents=[store], help="every run's success per epoch, a markdown row per seed")
    c.add_argument("--from", dest="from_csv", metavar="CSV", nargs="+", help="tidy CSVs instead of a store")
    c.add_argument("--algo", help="only this algo")
    c.add_argument("--threshold", type=float, default=0.9, help="first epoch at or above it (default %(default)s)")
    c.add_argument("--at", help="instead: one row per cell, its success at these epochs with an interval, e.g. 5,10,15,20")
    c.add_argument("--window", type=int, default=1, help="with --at: each seed's mean over this many epochs ending "
                                                         "there (default %(default)s)")
    c.add_argument("--against", metavar="CELL", help="with --at: also every cell minus this one at the last epoch "
                                                     "given, with its interval and what it decides")
    size = argparse.ArgumentParser(add_help=False)
    size.add_argument("--eval-seed", type=int, help="the episode's reset seed (default: the trainer's seed of eval "
                                                    "episode 0 of the run's last epoch, caher.schedule.eval_seed)")
    size.add_argument("--frames", type=int, help="at most this many frames (default: the whole episode, T + 1)")
    size.add_argument("--width", type=int, default=320, help="pixels (default %(default)s)")
    size.add_argument("--height", type=int, default=240, help="pixels (default %(default)s)")
    v = sub.add_parser("render", parents=[size], help="render one deterministic eval episode of a run's policy to a "
                                                      "GIF or MP4 (needs OpenGL: libosmesa6, EGL or a display)")
    v.add_argument("run_dir", help="a trained run's folder (holding policy.pt, config.yaml, status.json)")
    v.add_argument("-o", "--output", required=True, help="clip path; .gif or .mp4 picks the format")
    k = sub.add_parser("clips", parents=[store, size], help="render one clip per λ of the action-loss grid (seed "
                                                             "--seed's runs, one eval seed) into <out>/clips/")
    k.add_argument("--runs", help="find the run dirs under this folder (their config.yaml) instead of the store's "
                                  "caher.run_dir tags")
    k.add_argument("--seed", type=int, default=0, help="the runs' training seed (default %(default)s)")
    k.add_argument("--out", help="the report folder (default reports/out/<profile>)")
    k.add_argument("--format", choices=("gif", "mp4"), default="gif", help="clip format (default %(default)s)")
    r = sub.add_parser("readme", help="regenerate the README's results section from a committed results folder")
    r.add_argument("--results", required=True, help="a results folder, e.g. reports/results/quick")
    r.add_argument("--readme", default="README.md", help="the file to update (default %(default)s)")
    m = sub.add_parser("compare", help="your runs beside the committed ones: every cell both hold, side by side, "
                                       "with the claims' rules read between them")
    m.add_argument("mine", metavar="MINE.csv", nargs="+", help="your tidy CSVs (caher-report export) or folders")
    m.add_argument("--with", dest="committed", metavar="CSV", nargs="+",
                   help="the committed runs: CSVs or folders holding runs.csv (default reports/results/verdicts)")
    m.add_argument("--out", default="reports/out/compare", help="output folder (default %(default)s)")
    m.add_argument("--floor", help="chance-floor table (default reports/results/chance_floor.csv)")
    return p


def log_report(uri: str, profile: str, out: Path) -> str:
    """Log the report's files as artifacts of one run (tag caher.report=true, which reading leaves out) named
    ``report-<UTC time>``, in an experiment of its own, ``caher-<profile>-reports``, so that the profile's
    runs list holds only training runs. Returns the run's id."""
    import time

    from mlflow.tracking import MlflowClient

    from caher.tracking import git_state, open_experiment

    client = MlflowClient(tracking_uri=uri)
    exp = open_experiment(client, f"{experiment_name(profile)}-reports", uri, view=False)
    commit, dirty = git_state()
    name = time.strftime("report-%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    run = client.create_run(exp.experiment_id, run_name=name, tags={
        REPORT_TAG: "true", "caher.profile": profile, "caher.git_commit": commit, "caher.git_dirty": str(dirty).lower()})
    client.log_artifacts(run.info.run_id, str(out))
    client.set_terminated(run.info.run_id, "FINISHED")
    return run.info.run_id


# ---- reading several CSVs ------------------------------------------------------------------------------------

def _build(args) -> None:
    from . import trajectories as traj_lib
    from .build import build, lies_in, shown_path, shown_uri
    from .index import write
    from .tables import grid_rows

    cfg = StatsConfig(beta=args.beta, ema=args.ema, threshold=args.threshold, final_window=args.final_window)
    formats = tuple(x.strip() for x in args.formats.split(",") if x.strip())
    traj, traj_source = None, ""
    if args.from_csv:
        paths = csv_files(args.from_csv)
        df, skipped = read_union(paths, finished=True)
        profiles = sorted(set(df["profile"]) - {""})
        profile = args.profile or (profiles[0] if len(profiles) == 1 else "csv")
        if args.profile:
            df = df[df["profile"].isin([args.profile, ""])]
        if df.empty:
            from caher.options import did_you_mean

            raise ReportError(f"no runs of profile {profile} in {', '.join(map(str, paths))}"
                              f"{did_you_mean(profile, profiles)}" + (f"; they hold {', '.join(profiles)}" if profiles else ""))
        out = Path(args.out or f"reports/out/{profile}")
        same = [p for p in paths if p.resolve() == (out / "runs.csv").resolve()]
        if same and len(paths) > 1:
            raise ReportError(f"--out {out} would overwrite {same[0]}, one of the inputs: build the union into another folder")
        info = {"profile": profile, "source": "CSV " + ", ".join(shown_path(p) for p in paths), "skipped": skipped}
        if args.trajectories:
            found = [Path(args.trajectories)]  # read() names the fix where it does not exist
        else:
            found = list(dict.fromkeys(p.parent / traj_lib.FILE for p in paths if (p.parent / traj_lib.FILE).is_file()))
        if found:
            traj = pd.concat([traj_lib.read(p) for p in found], ignore_index=True)
            traj_source = str(found[0]) if len(found) == 1 else ""
        profile_arg = profile if profile != "csv" else "PROFILE"
        # a results folder built in place (--out an ancestor of its grids' CSVs) keeps those CSVs as its source
        inside = [p for p in paths if lies_in(p, out)]
        # the trajectory table goes beside the λ grid's CSV (<out>/lambda/ in a results folder built in place)
        home = next((p.parent for p in paths if p.parent.name == "lambda"), out / "lambda" if inside else paths[0].parent)
        info["traj_missing"] = (f"caher-report trajectories --profile {profile_arg} -o "
                                f"{shown_path(home)}/{traj_lib.FILE}")
        uri, write_runs = None, not (same and len(paths) == 1) and not inside
    else:
        if not args.profile:
            raise ReportError("build needs --profile (or --from CSV)")
        profile, uri = args.profile, _uri(args)
        df, info = gather(profile, uri)
        info.update(profile=profile, source=f"MLflow {shown_uri(uri)}, experiment {experiment_name(profile)}",
                    from_store=True)
        out = Path(args.out or f"reports/out/{profile}")
        traj = traj_lib.extract(uri, grid_rows(df, "lambda", "pick_and_place", "high"))
        if traj.empty:
            traj = None
            info["traj_missing"] = f"make sweep-lambda PROFILE={profile}"  # the trainer logs eval/epoch_NNNN.npz
        write_runs = True
    info["traj_source"] = traj_source
    plateau = None
    if args.plateau:
        found = csv_files(args.plateau)
        plateau = read_union(found, finished=True)[0]
        info["plateau"] = f"{plateau['run_id'].nunique()} finished runs, CSV " + ", ".join(shown_path(p) for p in found)
    report = build(df, info, out, cfg, trajectories=traj, floor_path=args.floor, formats=formats, write_runs=write_runs,
                   sources=paths if args.from_csv else None, plateau=plateau)
    html, _ = write(report)
    built = [e for e in report.entries if not e.missing]
    print(f"{len(built)} of {len(report.entries)} figures and tables built from {report.provenance['finished runs']} "
          f"finished runs (skipped: {report.provenance['skipped runs']}): {html}")
    for e in report.entries:
        if e.missing:
            print(f"  not built: {e.title}: {e.missing}")
    if uri is not None and not args.no_log:
        print(f"logged as MLflow run {log_report(uri, profile, out)} in experiment {experiment_name(profile)}-reports")


def _export(args) -> None:
    if not args.profile and not args.from_csv:
        raise ReportError("export needs --profile (a store's runs) or --from CSV... (tidy CSVs' runs)")
    print(export(args.profile, _uri(args), args.output, args.experiment, args.unfinished, args.replace, args.from_csv))


def _trajectories(args) -> None:
    from . import trajectories as traj_lib
    from .tables import grid_rows

    if not args.profile:
        raise ReportError("trajectories needs --profile")
    df, _ = gather(args.profile, _uri(args))
    rows = grid_rows(df, "lambda", "pick_and_place", "high")
    if rows.empty:
        raise ReportError(f"no finished runs of the lambda grid in {experiment_name(args.profile)}: run "
                          f"`make sweep-lambda PROFILE={args.profile}` first")
    traj = traj_lib.extract(_uri(args), rows)
    if traj.empty:
        raise ReportError(f"the lambda grid's {rows['run_id'].nunique()} runs have no eval/epoch_NNNN.npz artifacts: "
                          f"rerun `make sweep-lambda PROFILE={args.profile}`")
    traj_lib.write(traj, args.output)
    print(f"{traj['run_id'].nunique()} runs, {len(traj)} (run, episode, step) rows -> {args.output}")


def _span(s: str) -> list[int]:
    """'0-4' -> [0, 1, 2, 3, 4]; '0,2' -> [0, 2]."""
    try:
        out = []
        for part in s.split(","):
            a, _, b = part.partition("-")
            out += list(range(int(a), int(b) + 1)) if b else [int(a)]
        return out
    except ValueError:
        raise ReportError(f"{s!r} is not a list of numbers: write e.g. 0-4 or 0,1,2") from None


def _floor(args) -> None:
    from . import floor

    keys = []
    if args.from_csv:
        keys.append(floor.wanted(read_union(csv_files(args.from_csv), finished=True)[0]))
    if args.eval_episodes:
        tasks = [t.strip() for t in args.tasks.split(",")]
        bad = sorted(set(tasks) - set(floor.ENV_IDS))
        if bad:
            raise ReportError(f"--tasks {','.join(bad)}: use {','.join(floor.ENV_IDS)}")
        keys.append(floor.grid(tasks, args.eval_episodes, _span(args.seeds), _span(args.epochs)))
    if not keys:
        raise ReportError("floor needs --from CSV or --eval-episodes N (with --seeds, --epochs)")
    path = Path(args.output) if args.output else floor.DEFAULT_PATH
    old = floor.read(path)
    todo = floor.missing_keys(pd.concat(keys).drop_duplicates(), old)
    if todo.empty:
        print(f"{path}: already holds every (task, eval episodes, seed, epoch) asked for")
        return
    new = floor.compute(todo)
    path.parent.mkdir(parents=True, exist_ok=True)
    floor.merge(old, new).to_csv(path, index=False)
    print(f"{len(new)} (task, eval episodes, seed, epoch) keys, {int(new['episodes'].sum())} zero-action episodes "
          f"-> {path}")


def _curves(args) -> None:
    from .tables import against_md, epochs_table_md, seed_curves_md

    if args.from_csv:
        df, _ = read_union(csv_files(args.from_csv))
    elif args.profile:
        df, _ = gather(args.profile, _uri(args))
    else:
        raise ReportError("curves needs --profile or --from CSV")
    if args.algo:
        df = df[df["algo"] == args.algo]
    if df.empty:
        raise ReportError(f"no finished runs{' of ' + args.algo if args.algo else ''} there")
    if args.at:
        at = [int(e) for e in _span(args.at)]
        print(epochs_table_md(df, at, StatsConfig(), args.window))
        if args.against:
            try:
                print("\n" + against_md(df, args.against, at[-1], StatsConfig(), args.window))
            except ValueError as e:
                raise ReportError(str(e)) from None
        return
    if args.against:
        raise ReportError("--against needs --at (the epochs to compare at), e.g. --at 30 --window 3")
    print(seed_curves_md(df, args.threshold))


def _readme(args) -> None:
    from .readme import splice

    results = Path(args.results)
    if not (results / "table1.csv").is_file():
        raise ReportError(f"{results} has no table1.csv: build the report into it first (caher-report build ... --out {results})")
    splice(Path(args.readme), results)
    print(f"{args.readme}: results section rebuilt from {results}")


def _compare(args) -> None:
    from . import compare

    out = Path(args.out)
    cmp = compare.run(args.mine, args.committed or [str(compare.DEFAULT_WITH)], out, floor_path=args.floor)
    print("\n".join(compare.summary(cmp, out)))


def _render(args) -> None:
    from . import render

    render.check_output(Path(args.output))
    why = render.unavailable()
    if why:
        raise ReportError(why)
    print(render.describe(render.render(args.run_dir, args.output, args.eval_seed, args.frames, args.width,
                                        args.height)))


def _clips(args) -> None:
    from . import render

    if not (args.profile or args.runs):
        raise ReportError("clips needs --profile (the store's λ grid) or --runs DIR (a sweep's runs folder)")
    if args.profile is None and args.out is None:
        raise ReportError("clips --runs without --profile needs --out (the report folder)")
    out = Path(args.out or f"reports/out/{args.profile}")
    ext = f".{args.format}"
    render.check_output(Path(f"clip{ext}"))
    if args.runs:
        if not Path(args.runs).is_dir():
            raise ReportError(f"--runs {args.runs} is not a folder: name a sweep's runs folder (e.g. runs)")
        dirs, lines = render.run_dirs_from_folder(Path(args.runs), args.seed, args.profile), []
    else:
        dirs, lines = render.run_dirs_from_store(args.profile, _uri(args), args.seed)
    for line in lines:
        print(line)
    if not dirs:
        where = f"under {args.runs}" if args.runs else "named by the store"
        raise ReportError(f"no run dir of the lambda grid at seed {args.seed} {where}: run `make sweep-lambda "
                          f"PROFILE={args.profile or 'quick'}`, or pass --runs DIR")
    why = render.unavailable()
    if why:
        raise ReportError(why)
    clips = render.render_lambda_clips(dirs, out, args.eval_seed, args.frames, args.width, args.height, ext)
    if not clips:
        raise ReportError(f"no clip rendered: none of the {len(dirs)} run dirs holds a policy.pt")
    print(f"{len(clips)} clips -> {out / render.CLIPS}; rebuild the report (caher-report build ... --out {out}) to "
          f"show them")


def known_profiles() -> list[str]:
    """The profiles of the checkout's sweeps (experiments/sweeps/profiles, experiments/presets_screen/profiles):
    their YAML files are read as data, found beside the package without importing it (reports sit below it)."""
    from importlib.util import find_spec

    spec = find_spec("experiments")
    if spec is None or not spec.origin:
        return []
    base = Path(spec.origin).parent
    return sorted({f.stem for d in ("sweeps/profiles", "presets_screen/profiles") for f in (base / d).glob("*.yaml")})


def check_profile(args) -> None:
    """A ``--profile`` that is no known profile and has no experiment in the store is refused with the closest
    known one, before any hint repeats it (``make ... PROFILE=<typo>``); a profile of one's own (a defs_dir's)
    passes where its runs are in the store. With ``--from``, the CSVs' own profiles are checked in ``_build``."""
    from caher.options import did_you_mean

    from .gather import _client

    profile = getattr(args, "profile", None)
    if not profile or getattr(args, "from_csv", None) or args.cmd not in ("build", "export", "trajectories", "clips"):
        return
    known = known_profiles()
    if profile in known:
        return
    uri = _uri(args)
    try:
        client = _client(uri)
        if client is not None and client.get_experiment_by_name(experiment_name(profile)) is not None:
            return
    except Exception:  # an unreachable store: left to the command, which says so
        return
    raise ReportError(f"--profile {profile}: no such profile{did_you_mean(profile, known)} and no experiment "
                      f"{experiment_name(profile)} in {uri}; use one of {', '.join(known)}")


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    warnings.filterwarnings("ignore", category=FutureWarning)
    if args.cmd in ("render", "clips"):
        from .render import configure_gl

        configure_gl()  # MUJOCO_GL / PYOPENGL_PLATFORM are read when mujoco and PyOpenGL are imported
    try:
        check_profile(args)
        {"build": _build, "export": _export, "trajectories": _trajectories, "floor": _floor, "curves": _curves,
         "readme": _readme, "render": _render, "clips": _clips, "compare": _compare}[args.cmd](args)
    except ReportError as e:
        print(f"caher-report: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
