"""The plan as printed before a sweep starts: what it runs, in how many processes, about how long that takes
(the profile's epoch times, scaled to this machine by its probe, experiments/probe.py), and where the demo sets,
the runs, their MLflow records and the report go."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from caher.identity import DEFAULT_TRACKING_URI
from experiments.plan import ROOT, Job, Run, group_jobs

if TYPE_CHECKING:
    from experiments.launch import DemoSet


def plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def epoch_seconds(profile: dict, here: dict | None) -> dict[str, float]:
    """The profile's seconds per epoch by algo (key ``default`` for the rest), scaled from the CPU they were
    measured on (``probe_ref``) to this machine's probe ``here`` (experiments/probe.py); as written without either."""
    per = {k: float(v) for k, v in profile.get("epoch_s", {}).items()}
    per.setdefault("default", 60.0)
    ref = profile.get("probe_ref") or {}
    if not (here and "update_ms" in ref):
        return per
    from experiments.probe import scale

    shares = profile.get("update_share", {})
    return {a: scale(v, float(shares.get(a, shares.get("default", 0.5))), here, ref) for a, v in per.items()}


def estimate_s(procs: list[Job], profile: dict, jobs: int, here: dict | None = None) -> float:
    """Seconds for these processes, ``jobs`` at a time: seconds per epoch of one run (:func:`epoch_seconds`), times
    K x ``stacked_epoch_cost`` for a K-seed job (seconds per seed-epoch in such a job over one run's; 1 when unmeasured)."""
    per = epoch_seconds(profile, here)
    total = 0.0
    for job in procs:
        r, k = job.first, len(job.runs)
        epoch_s = per.get(r.algo, per["default"]) * (k * float(profile.get("stacked_epoch_cost", 1.0)) if k > 1 else 1)
        total += profile.get("start_s", 0) + (r.epochs - (r.done_epochs if r.state in ("resume", "extend") else 0)) * epoch_s
    return total / max(1, jobs)


def estimate_basis(profile: dict, here: dict | None) -> str:
    """Where the estimate's epoch times come from, in words."""
    ref = profile.get("probe_ref")
    if not ref:
        return "epoch times from the profile; the CPU they were measured on is not recorded"
    if "update_ms" not in ref:
        return f"epoch times measured on {ref.get('cpu', 'an unnamed CPU')}, not scaled to this machine (no probe there)"
    if not here:
        return f"epoch times measured on {ref.get('cpu', 'an unnamed CPU')} (this machine not probed: probe=false)"
    return (f"epoch times measured on {ref.get('cpu', 'an unnamed CPU')}, scaled to this machine ({here['cpu']}): "
            f"updates {ref['update_ms'] / here['update_ms']:.2f}x, env steps {ref['step_ms'] / here['step_ms']:.2f}x as fast")


def duration(seconds: float, about: bool = True) -> str:
    """A time as people say it: ``about 40 s``, ``about 1.5 min``, ``about 40 min``, ``about 7.8 h``, ``about 3.2 days``."""
    s = max(0.0, float(seconds))
    m, h, d = s / 60, s / 3600, s / 86400
    text = (f"{s:.0f} s" if s < 60 else f"{m:.1f} min" if m < 10 else f"{m:.0f} min" if m < 90
            else f"{h:.1f} h" if h < 36 else f"{d:.1f} days")
    return f"about {text}" if about else text


def print_plan(runs: list[Run], experiments: list[str], profile_name: str, profile: dict, jobs: int, launcher: str,
               rerun_changed: bool, seeds_per_job: int = 1, here: dict | None = None) -> list[Job]:
    counts = {s: sum(r.state == s for r in runs)
              for s in ("finished", "committed", "resume", "extend", "start", "restart", "changed")}
    todo = [r for r in runs if r.state in ("resume", "extend", "start", "restart") or (rerun_changed and r.state == "changed")]
    cells = len({r.cell for r in runs})
    committed = f" ({counts['committed']} in committed CSVs)" if counts["committed"] else ""
    print(f"caher-sweep {','.join(experiments)} profile={profile_name} ({profile.get('description', '')})")
    print(f"  {len(runs)} runs = {plural(cells, 'cell')} x {plural(len(profile['seeds']), 'seed')}; "
          f"finished {counts['finished'] + counts['committed']}{committed}, "
          f"to resume {counts['resume']}, "
          + (f"to extend {counts['extend']}, " if counts["extend"] else "")
          + f"to start {counts['start']}, "
          f"failed to restart {counts['restart']}, "
          f"changed {counts['changed']}{' (to rerun)' if rerun_changed else ' (kept; rerun_changed=true reruns them)'}")
    if profile.get("demo_cap"):
        print(f"  demo counts capped at {profile['demo_cap']} episodes in this profile (the grid's count stays in the cell key)")
    for r in runs:
        if r.state == "changed":
            print(f"  changed: {r.key}: {r.why}")
        if r.state == "restart":
            print(f"  failed, restarting: {r.key}: {r.why}")
        if r.state == "start" and r.why:
            print(f"  starts at epoch 0: {r.key}: {r.why}")
    procs = group_jobs(todo, seeds_per_job)
    if not procs:
        print("  nothing to train")
        return procs
    stacks = [j for j in procs if len(j.runs) > 1]
    stacked = sum(len(j.runs) for j in stacks)
    how = (f"{len(stacks)} train{'s' if len(stacks) == 1 else ''} a cell's seeds together ({stacked} runs, up to "
           f"{seeds_per_job} a process), "
           f"{len(procs) - len(stacks)} one run each (seeds_per_job=1: every seed alone)" if stacks
           else f"one run each{' (seeds_per_job stacks only impl=core cells)' if seeds_per_job > 1 else ''}")
    print(f"  {plural(len(todo), 'run')} to train in {len(procs)} process{'' if len(procs) == 1 else 'es'}: {how}")
    est = estimate_s(procs, profile, jobs, here)
    dev = next((r.device for r in runs if r.device), None)
    print(f"  {jobs} at a time, launcher {launcher}{f', device={dev}' if dev else ''}: {duration(est)} for "
          f"{plural(len(todo), 'run')}{' (from CPU epoch times)' if dev == 'cuda' else ''}")
    print(f"  estimate: {estimate_basis(profile, here)}")
    return procs


def print_where(sets: list[DemoSet], o: dict[str, str | None]) -> None:
    """The plan's last lines: the demo sets built before any run starts, and where the runs, their MLflow
    records and the report go. With ``committed=`` CSVs the report is theirs and this store's together: its
    hint exports this store's runs, then builds from both (``make report`` reads the store alone)."""
    import shlex

    from caher.tracking import absolute_uri, redact

    data, profile, uri = Path(o["data_dir"]), o["profile"], o["tracking_uri"]
    build = [f for ds in sets for f in ds.files_to_build()]
    rel = [str(f.relative_to(data)) if f.is_relative_to(data) else str(f) for f in dict.fromkeys(build)]
    if rel:
        import textwrap

        print(textwrap.fill(f"first builds {plural(len(rel), 'demo set')} in {data}: {', '.join(rel)}", 110,
                            initial_indent="  ", subsequent_indent="    ", break_on_hyphens=False))
    elif sets:
        print(f"  demo sets: the {len(sets)} it needs are in {data}")
    print(f"  run dirs: {Path(o['runs_dir']) / profile}/<cell>/s<seed>")
    at_home = Path.cwd().resolve() == ROOT and uri == absolute_uri(DEFAULT_TRACKING_URI, ROOT)
    ui = ("make mlflow-ui shows it" if at_home else f"mlflow ui --backend-store-uri {uri} shows it"
          if uri.startswith(("sqlite:", "file:", "/")) else "")
    print(f"  MLflow: experiment caher-{profile} in {redact(uri)}" + (f" ({ui})" if ui else ""))
    committed = [os.path.abspath(Path(p.strip()).expanduser()) for p in (o.get("committed") or "").split(",") if p.strip()]
    out = Path("reports/out") / profile if at_home and not committed else Path.cwd() / "reports" / "out" / profile
    if committed:  # this store's runs exported beside the sweep's logs, then one report of them and the CSVs
        mine = str(Path(o["runs_dir"]) / profile / "runs.csv")
        report = (shlex.join(["caher-report", "export", "--profile", profile, "--tracking-uri", redact(uri), "-o", mine])
                  + " && " + shlex.join(["caher-report", "build", "--profile", profile, "--from", *committed, mine,
                                         "--out", str(out)]))
    elif at_home:
        report = f"make report PROFILE={profile}"
    else:
        report = f"caher-report build --profile {profile} --tracking-uri {redact(uri)} --out {out}"
    print(f"  report: {report} writes {out / 'index.html'}")
