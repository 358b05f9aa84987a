"""The plan as printed before a sweep starts: what it runs, in how many processes, and about how long that
takes (the profile's epoch times, scaled to this machine by its probe, experiments/probe.py)."""

from __future__ import annotations

from experiments.plan import Job, Run, group_jobs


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
        total += profile.get("start_s", 0) + (r.epochs - (r.done_epochs if r.state == "resume" else 0)) * epoch_s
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
    counts = {s: sum(r.state == s for r in runs) for s in ("finished", "committed", "resume", "start", "restart", "changed")}
    todo = [r for r in runs if r.state in ("resume", "start", "restart") or (rerun_changed and r.state == "changed")]
    cells = len({r.cell for r in runs})
    committed = f" ({counts['committed']} in committed CSVs)" if counts["committed"] else ""
    print(f"caher-sweep {','.join(experiments)} profile={profile_name} ({profile.get('description', '')})")
    print(f"  {len(runs)} runs = {plural(cells, 'cell')} x {plural(len(profile['seeds']), 'seed')}; "
          f"finished {counts['finished'] + counts['committed']}{committed}, "
          f"to resume {counts['resume']}, to start {counts['start']}, "
          f"failed to restart {counts['restart']}, "
          f"changed {counts['changed']}{' (to rerun)' if rerun_changed else ' (kept; rerun_changed=true reruns them)'}")
    if profile.get("demo_cap"):
        print(f"  demo counts capped at {profile['demo_cap']} episodes in this profile (the grid's count stays in the cell key)")
    for r in runs:
        if r.state == "changed":
            print(f"  changed: {r.key}: {r.why}")
        if r.state == "restart":
            print(f"  failed, restarting: {r.key}: {r.why}")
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


