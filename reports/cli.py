"""caher-report: the paper's tables and figures from an MLflow store (or from an exported tidy CSV).

    caher-report build --profile quick [--tracking-uri URI] [--out reports/out/quick]
    caher-report build --from runs.csv [--profile quick]      # Figures 14-15 need the store: skipped
    caher-report export --profile quick -o runs.csv
    caher-report curves --from runs.csv --algo td3_caher        # per-seed success per epoch, markdown
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from pathlib import Path

from .gather import DEFAULT_URI, REPORT_TAG, ReportError, experiment_name, gather, read_csv, write_csv
from .stats import StatsConfig


def _uri(args) -> str:
    return args.tracking_uri or os.environ.get("MLFLOW_TRACKING_URI") or DEFAULT_URI


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="caher-report", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    store = argparse.ArgumentParser(add_help=False)
    store.add_argument("--profile", help="smoke | quick | paper: reads MLflow experiment caher-<profile>")
    store.add_argument("--tracking-uri", help=f"MLflow store (default: $MLFLOW_TRACKING_URI or {DEFAULT_URI})")
    b = sub.add_parser("build", parents=[store], help="write tables, figures and index.html under --out")
    b.add_argument("--from", dest="from_csv", metavar="CSV",
                   help="build from a tidy CSV (caher-report export) instead of a store")
    b.add_argument("--out", help="output folder (default reports/out/<profile>)")
    b.add_argument("--no-log", action="store_true", help="do not log the report as an MLflow run")
    b.add_argument("--bias-corrected", action="store_true", help="also show best performance by the bias-corrected EMA")
    b.add_argument("--beta", type=float, default=StatsConfig.beta, help="EMA weight of eq. 20 (default %(default)s)")
    b.add_argument("--reps", type=int, default=StatsConfig.reps, help="bootstrap resamples (default %(default)s)")
    b.add_argument("--final-window", type=int, default=StatsConfig.final_window,
                   help="final success: mean of the last N epochs (default %(default)s)")
    b.add_argument("--episode", type=int, default=0, help="evaluation episode drawn in Figures 14-15 (default 0)")
    e = sub.add_parser("export", parents=[store], help="write the tidy per-(run, epoch) table as CSV")
    e.add_argument("-o", "--output", required=True, help="CSV path")
    c = sub.add_parser("curves", parents=[store], help="every run's success per epoch, a markdown row per seed")
    c.add_argument("--from", dest="from_csv", metavar="CSV", help="a tidy CSV (caher-report export) instead of a store")
    c.add_argument("--algo", help="only this algo")
    c.add_argument("--threshold", type=float, default=0.9, help="first epoch at or above it (default %(default)s)")
    r = sub.add_parser("readme", help="regenerate the README's results section from a committed results folder")
    r.add_argument("--results", required=True, help="a results folder, e.g. reports/results/quick")
    r.add_argument("--readme", default="README.md", help="the file to update (default %(default)s)")
    return p


def log_report(uri: str, profile: str, out: Path) -> str:
    """Log the report's files as artifacts of one run named ``report`` (tag caher.report=true, which
    reading leaves out) in the profile's experiment."""
    from mlflow.tracking import MlflowClient

    from caher.tracking import git_state

    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(experiment_name(profile))
    commit, dirty = git_state()
    run = client.create_run(exp.experiment_id, run_name="report", tags={
        REPORT_TAG: "true", "caher.profile": profile, "caher.git_commit": commit, "caher.git_dirty": str(dirty).lower()})
    client.log_artifacts(run.info.run_id, str(out))
    client.set_terminated(run.info.run_id, "FINISHED")
    return run.info.run_id


def _build(args) -> None:
    from .build import build
    from .index import write

    cfg = StatsConfig(beta=args.beta, reps=args.reps, bias_corrected=args.bias_corrected, final_window=args.final_window)
    if args.from_csv:
        df = read_csv(args.from_csv)
        profiles = sorted(set(df["profile"]) - {""})
        profile = args.profile or (profiles[0] if len(profiles) == 1 else "csv")
        if args.profile:
            df = df[df["profile"].isin([args.profile, ""])]
        if df.empty:
            raise ReportError(f"no runs of profile {profile} in {args.from_csv}")
        info, uri = {"profile": profile, "source": f"CSV {args.from_csv}", "skipped": {}}, None
    else:
        if not args.profile:
            raise ReportError("build needs --profile (or --from CSV)")
        profile, uri = args.profile, _uri(args)
        df, info = gather(profile, uri)
        info.update(profile=profile, source=f"MLflow {uri}, experiment {experiment_name(profile)}")
    out = Path(args.out or f"reports/out/{profile}")
    report = build(df, info, out, cfg, uri=uri, episode=args.episode)
    html, _ = write(report)
    built = [e for e in report.entries if not e.missing]
    print(f"{len(built)} of {len(report.entries)} figures and tables built from {report.provenance['finished runs']} "
          f"finished runs (skipped: {report.provenance['skipped runs']}): {html}")
    for e in report.entries:
        if e.missing:
            print(f"  not built: {e.title}: {e.missing}")
    if uri is not None and not args.no_log:
        print(f"logged as MLflow run {log_report(uri, profile, out)} (run name 'report') in {experiment_name(profile)}")


def _export(args) -> None:
    if not args.profile:
        raise ReportError("export needs --profile")
    df, info = gather(args.profile, _uri(args))
    write_csv(df, args.output)
    skipped = ", ".join(f"{n} {s}" for s, n in sorted(info["skipped"].items())) or "none"
    print(f"{df['run_id'].nunique()} finished runs, {len(df)} (run, epoch) rows -> {args.output} (skipped: {skipped})")


def _curves(args) -> None:
    from .tables import seed_curves_md

    if args.from_csv:
        df = read_csv(args.from_csv)
    elif args.profile:
        df, _ = gather(args.profile, _uri(args))
    else:
        raise ReportError("curves needs --profile or --from CSV")
    if args.algo:
        df = df[df["algo"] == args.algo]
    if df.empty:
        raise ReportError(f"no finished runs{' of ' + args.algo if args.algo else ''} there")
    print(seed_curves_md(df, args.threshold))


def _readme(args) -> None:
    from .readme import splice

    results = Path(args.results)
    if not (results / "table1.csv").is_file():
        raise ReportError(f"{results} has no table1.csv: build the report into it first (caher-report build ... --out {results})")
    splice(Path(args.readme), results)
    print(f"{args.readme}: results section rebuilt from {results}")


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    warnings.filterwarnings("ignore", category=FutureWarning)
    try:
        {"build": _build, "export": _export, "curves": _curves, "readme": _readme}[args.cmd](args)
    except ReportError as e:
        print(f"caher-report: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
