"""``caher-demos``: generate demonstration datasets with the scripted experts.

Usage (``key=value`` arguments)::

    caher-demos task=push quality=high count=2000 seed=0 out=data/demos/my.npz
    caher-demos task=push quality=low count=2000 seed=0   # no out: the standard path in data_dir
    caher-demos standard data_dir=data            # all standard sets (see caher.demos.dataset)
    caher-demos standard data_dir=data counts=2000,200,20 tasks=push
    caher-demos info path=data/demos/push-high-2000-seed0.npz
    caher-demos export-minari task=push quality=high count=2000    # a standard set as a Minari dataset
    caher-demos export-minari path=data/demos/my.npz id=caher/fetch-push-mine-v0 root=data/minari

``export-minari`` writes a demo set (the standard set of ``task``/``quality``/``count``, built first
if missing, or the ``.npz`` file ``path``) as the Minari dataset ``id`` (default
``caher/fetch-{task}-{quality}-{count}-v0``) in Minari's dataset root: ``root``, else
``$MINARI_DATASETS_PATH``, else ``~/.minari/datasets``. Train on it with ``demos.path=<id>`` (or the
dataset's folder). Needs ``minari``.

Common options: ``n_envs`` (envs stepped in lock step, default 10), ``workers`` (processes,
default 1), ``progress`` (true/false, default true).
"""

from __future__ import annotations

import json
import os
import sys
import time

from caher import options
from caher.options import OptionError as UsageError  # bad input: one line, exit code 2

GEN_KEYS = {
    "task": "push",
    "quality": "high",
    "count": "2000",
    "seed": "0",
    "out": None,
    "data_dir": None,
    "n_envs": "10",
    "workers": "1",
    "progress": "true",
}
STD_KEYS = {
    "data_dir": None,
    "tasks": "push,pick_and_place",
    "qualities": "high,low",
    "counts": "2000,200,20,20000",
    "workers": "1",
    "progress": "true",
}
INFO_KEYS = {"path": None}
EXPORT_KEYS = {  # task/quality/count default to push/high/2000 unless path is given
    "task": None,
    "quality": None,
    "count": None,
    "path": None,
    "data_dir": None,
    "id": None,
    "root": None,
    "workers": "1",
    "progress": "true",
}
COMMANDS = {None: GEN_KEYS, "standard": STD_KEYS, "info": INFO_KEYS, "export-minari": EXPORT_KEYS}


# Seconds per episode and worker of the scripted experts, measured on a 2-core AMD EPYC (AVX2 only): 2000
# episodes in 77 s with 2 workers (0.077) to 261 s with 1 worker beside other work (0.13).
EPISODE_S = (0.077, 0.13)


def build_estimate(episodes: int, workers: int) -> str:
    """How long building ``episodes`` scripted episodes takes with ``workers`` processes, as a range."""
    def duration(seconds: float) -> str:
        return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.0f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"

    lo, hi = (episodes * s / max(1, workers) for s in EPISODE_S)
    a, b = duration(lo), duration(hi)
    return f"about {a}" if a == b else f"{a} to {b}"


def check_values(cmd: str | None, opts: dict) -> None:
    """Every value of the command checked before anything is built (``UsageError``, one line with the fix)."""
    from caher.demos.dataset import STANDARD_COUNTS, STANDARD_QUALITIES, STANDARD_TASKS

    tasks, counts = ("push", "pick_and_place", "reach"), tuple(map(str, STANDARD_COUNTS))
    for key, low, eg in (("n_envs", 1, "n_envs=10"), ("workers", 1, "workers=1"), ("seed", 0, "seed=0"),
                         ("count", 1, "count=2000")):
        if key in opts:
            options.whole(key, opts[key], low, eg)
    if "progress" in opts:
        options.boolean("progress", opts["progress"])
    if cmd == "export-minari" and int(opts.get("count", 2000)) not in STANDARD_COUNTS:
        raise UsageError(f"count={opts['count']} is not a standard set: use count={'|'.join(counts)} or "
                         f"path=<file.npz>{options.did_you_mean(opts['count'], counts)}")
    if "task" in opts and opts["task"] not in tasks and not opts["task"].startswith("Fetch"):
        raise UsageError(f"task={opts['task']}: no scripted expert for it{options.did_you_mean(opts['task'], tasks)}; "
                         f"use task={'|'.join(tasks)}")
    if "quality" in opts:
        options.choice("quality", opts["quality"], STANDARD_QUALITIES)
    for key, valid in (("tasks", STANDARD_TASKS), ("qualities", STANDARD_QUALITIES), ("counts", counts)):
        if key in opts:
            options.some_of(key, opts[key], valid)
    if cmd in ("info", "export-minari") and "path" in opts and not os.path.exists(opts["path"]):
        raise UsageError(f"path={opts['path']} does not exist: name a demo file (.npz) that caher-demos wrote")


def _spelled(arg: str) -> str:
    """``--n-envs=3`` as ``n_envs=3``: a key may have leading dashes and dashes for underscores."""
    k, sep, v = arg.partition("=")
    return k.lstrip("-").replace("-", "_") + sep + v if sep else arg


def parse(argv: list[str]) -> tuple[str | None, dict[str, str]]:
    """``[command] key=value ...`` -> (command, the options given or with a default, every value checked)."""
    cmd, given, _ = options.parse([_spelled(a) for a in argv], commands=COMMANDS, name="caher-demos")
    opts = {k: v for k, v in given.items() if v is not None}
    if "data_dir" in given and "data_dir" not in opts:
        opts["data_dir"] = os.environ.get("CAHER_DATA", "data")
    check_values(cmd, opts)
    return cmd, opts


def _generate(opts: dict) -> None:
    from caher.demos.dataset import generate, save, standard_path, standard_seed
    from caher.demos.experts import preset

    task, quality = opts["task"], opts["quality"]
    count, seed = int(opts["count"]), int(opts["seed"])
    try:
        preset(task, quality)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if "out" in opts:
        out = opts["out"]
    elif count in (2000, 20000) and seed == standard_seed(count):
        out = standard_path(opts["data_dir"], task, quality, count)  # the same file `standard` builds
    else:
        raise UsageError("give out=<file.npz> (only the standard sets count=2000 seed=0 and count=20000 seed=1 "
                         "have a default path)")
    t0 = time.perf_counter()
    eps, meta = generate(task, quality, count, seed, n_envs=int(opts["n_envs"]),
                         progress=options.boolean("progress", opts["progress"]), workers=int(opts["workers"]))
    path = save(out, eps, meta)
    dt = time.perf_counter() - t0
    print(f"wrote {path}: {count} {meta['quality']}-quality episodes of {meta['env_id']} (seed {seed}), "
          f"measured success rate {meta['success_rate']:.4f}, {dt:.1f} s")


def _standard(opts: dict) -> None:
    from caher.demos.dataset import ensure_standard, read_metadata

    counts = [int(c) for c in opts["counts"].split(",") if c]  # standard ones (check_values)
    # 2000 before its subsets; order otherwise as given.
    counts = sorted(set(counts), key=lambda c: (c in (20, 200), counts.index(c)))
    t_all = time.perf_counter()
    for task in [t for t in opts["tasks"].split(",") if t]:
        for q in [q for q in opts["qualities"].split(",") if q]:
            for c in counts:
                t0 = time.perf_counter()
                path = ensure_standard(opts["data_dir"], task, q, c, log=print, workers=int(opts["workers"]),
                                       progress=options.boolean("progress", opts["progress"]))
                meta = read_metadata(path)
                print(f"{path}: success rate {meta['success_rate']:.4f} ({time.perf_counter() - t0:.1f} s)")
    print(f"standard demo sets ready in {opts['data_dir']}/demos ({time.perf_counter() - t_all:.0f} s)")


def _info(opts: dict) -> None:
    from caher.demos.dataset import dataset_hash, load

    if "path" not in opts:
        raise UsageError("info needs path=<file.npz>")
    _, meta = load(opts["path"])
    meta = dict(meta, sha256=dataset_hash(opts["path"]))
    print(json.dumps(meta, indent=2, sort_keys=True))


def _export_minari(opts: dict) -> None:
    from caher.demos import minari_io
    from caher.demos.dataset import ensure_standard, load

    given = [k for k in ("task", "quality", "count") if k in opts]
    if "path" in opts and given:
        raise UsageError(f"give either path=<file.npz> or task/quality/count of a standard set, not both "
                         f"(drop {', '.join(given)})")
    if "path" in opts:
        src = opts["path"]
    else:
        opts = {"task": "push", "quality": "high", "count": "2000", **opts}
        count = int(opts["count"])  # a standard one (check_values)
        from caher.demos.dataset import standard_path

        src = standard_path(opts["data_dir"], opts["task"], opts["quality"], count)
        if not src.is_file():  # what it builds first, and for how long, before it starts
            workers = int(opts["workers"])
            base = standard_path(opts["data_dir"], opts["task"], opts["quality"], 2000)
            if count in (20, 200) and not base.is_file():
                print(f"export-minari: the standard {count}-episode set is a fixed subset of the 2000-episode one, "
                      f"which is not in {base.parent}: building those 2000 episodes first "
                      f"({build_estimate(2000, workers)} with workers={workers}); for {count} episodes of your own "
                      f"instead: caher-demos task={opts['task']} quality={opts['quality']} count={count} "
                      f"out=<file.npz>, then export-minari path=<file.npz>", flush=True)
            elif count not in (20, 200):
                print(f"export-minari: building the standard {count}-episode set first "
                      f"({build_estimate(count, workers)} with workers={workers})", flush=True)
        src = ensure_standard(opts["data_dir"], opts["task"], opts["quality"], count, log=print,
                              workers=int(opts["workers"]), progress=options.boolean("progress", opts["progress"]))
    t0 = time.perf_counter()
    eps, meta = load(src)
    dataset_id, folder = minari_io.export(eps, meta, dataset_id=opts.get("id"), root=opts.get("root"), source=src)
    use = dataset_id if "root" not in opts else folder
    print(f"wrote Minari dataset {dataset_id} to {folder}: {len(eps['seed'])} episodes of {meta['env_id']} from "
          f"{src}, success rate {float(eps['success'].mean()):.4f}, {time.perf_counter() - t0:.1f} s; "
          f"train on it with demos.path={use}")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if options.wants_help(argv):
        print(__doc__.strip())
        return 0
    from caher.demos.dataset import DemoDataError

    try:
        cmd, opts = parse(argv)
        {None: _generate, "standard": _standard, "info": _info, "export-minari": _export_minari}[cmd](opts)
    except (UsageError, DemoDataError, ValueError) as e:
        print(f"caher-demos: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
