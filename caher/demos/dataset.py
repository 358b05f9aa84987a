"""Demonstration datasets: generation with the scripted experts, and a reproducible on-disk format.

### Demo file format (`format_version` 1)

One `.npz` file (a zip of `.npy` arrays, no pickled objects: it loads with
`np.load(path, allow_pickle=False)`). `N` episodes of `T` steps (`T = 50` for Fetch):

| array           | shape              | dtype   | meaning                                             |
|-----------------|--------------------|---------|-----------------------------------------------------|
| `observation`   | (N, T+1, obs_dim)  | float32 | `obs['observation']` at t = 0..T                    |
| `achieved_goal` | (N, T+1, goal_dim) | float32 | `obs['achieved_goal']` at t = 0..T                  |
| `desired_goal`  | (N, T+1, goal_dim) | float32 | `obs['desired_goal']` at t = 0..T                   |
| `action`        | (N, T, act_dim)    | float32 | action taken at t = 0..T-1, in [-1, 1]              |
| `success`       | (N,)               | float32 | final step's `info['is_success']` (0 or 1)          |
| `seed`          | (N,)               | int64   | `env.reset(seed=...)` of the episode                |
| `flaw`          | (N,)               | unicode | the expert's flaw in the episode, '' = none (optional on read) |
| `metadata`      | ()                 | unicode | JSON object, see below                              |

Replaying: `env.reset(seed=int(seed[i]))` then stepping `action[i]` reproduces the stored
observations (same mujoco/gymnasium-robotics versions). `metadata` holds `format_version`,
`task`, `env_id`, `env_version`, `obs_dim`, `goal_dim`, `act_dim`, `horizon`,
`versions` (python, numpy, gymnasium, gymnasium_robotics, mujoco), `controller` (expert name),
`quality` (preset name or `custom`), `expert_params`, `count`, `seed`, `success_rate`
(measured over the file's episodes), `seed_rule` and, for a subset, `subset_of`.

Seeds: with generation seed `s`, episode `i` resets with seed `1_000_000_000 + s * 1_000_003
+ i` (a range well away from small training/evaluation seeds) and its expert draws its noise and
flaws from `np.random.default_rng([s, i])`. An episode therefore depends only on `(s, i)`: the
file is the same for any `n_envs`/`workers`, and the same seed gives a byte-identical file
(arrays are written with fixed zip timestamps and no compression-time metadata).

### Standard sets

In `<data_dir>/demos/` (`data_dir` defaults to `$CAHER_DATA` or `data`), built on demand by
`ensure_standard` (so a run with `demos.count=N` builds its set once), or all at once by
`caher-demos standard data_dir=data` (`make demos`): `{task}-{quality}-2000-seed0.npz` (generation seed 0),
`{task}-{quality}-20000-seed1.npz` (its own generation, seed 1), and
`{task}-{quality}-{20,200}-seed0.npz`, seeded subsets of the 2000 set (the first `n` of a
permutation drawn with `default_rng(SUBSET_SEED)`, kept in episode order, so 20 is inside 200). Built with a different
expert or env version, a set would differ: `metadata.versions` records what made it.

### Why `.npz` and not Minari

Minari needs its own dataset root and dataset ids plus h5py; an `.npz` is a single file that
loads with numpy alone and can be checked byte for byte. `caher-demos export-minari` writes a set
as a Minari dataset, and `demos.path` can name one (`caher.demos.minari_io`).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import re
import tempfile
import time
import zipfile
import zlib
from collections.abc import Callable
from importlib import metadata as importlib_metadata
from pathlib import Path

import numpy as np

from caher.demos.experts import Expert, ExpertParams, make_expert, preset, task_of

FORMAT_VERSION = 1
SEED_BASE = 1_000_000_000
SEED_STRIDE = 1_000_003
SUBSET_SEED = 20240601
STANDARD_COUNTS = (20, 200, 2000, 20000)
STANDARD_TASKS = ("push", "pick_and_place")
STANDARD_QUALITIES = ("high", "low")
ARRAYS = ("observation", "achieved_goal", "desired_goal", "action", "success", "seed", "flaw")
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
# What reading a damaged or foreign file can raise (numpy, zipfile, zlib).
_READ_ERRORS = (OSError, ValueError, EOFError, KeyError, TypeError, zipfile.BadZipFile, zlib.error)


class DemoDataError(ValueError):
    """A demo file is missing, corrupt or does not match the run; the message says how to fix it."""


def reset_seed(seed: int, i: int) -> int:
    """The ``env.reset`` seed of episode ``i`` of a set generated with ``seed``."""
    return SEED_BASE + int(seed) * SEED_STRIDE + int(i)


def expert_rng(seed: int, i: int) -> np.random.Generator:
    """The expert's generator for episode ``i`` of a set generated with ``seed``."""
    return np.random.default_rng([int(seed), int(i)])


def _env_id(env_id_or_task: str) -> tuple[str, str]:
    from caher.envs import TASKS

    if env_id_or_task in TASKS:
        return env_id_or_task, TASKS[env_id_or_task]
    return task_of(env_id_or_task), env_id_or_task


def _versions() -> dict:
    out = {"python": platform.python_version()}
    for pkg in ("numpy", "gymnasium", "gymnasium_robotics", "mujoco"):
        try:
            out[pkg] = importlib_metadata.version(pkg.replace("_", "-"))
        except importlib_metadata.PackageNotFoundError:
            out[pkg] = None
    return out


# --------------------------------------------------------------------------------------------
# Generation


_WORKER: dict = {}


def _rollout_chunk(env_id: str, params: ExpertParams, seed: int, start: int, stop: int, n_envs: int):
    """Episodes ``start..stop-1``; envs are built once per process and reused."""
    from caher.envs import EpisodeBatch

    key = (env_id, n_envs)
    if _WORKER.get("key") != key:
        if "batch" in _WORKER:
            _WORKER["batch"].close()
        _WORKER.clear()
        _WORKER.update(key=key, batch=EpisodeBatch(env_id, n_envs))
    batch = _WORKER["batch"]
    expert: Expert = make_expert(env_id, params)
    parts = []
    for s in range(start, stop, n_envs):
        idx = range(s, min(stop, s + n_envs))
        expert.reset([expert_rng(seed, i) for i in idx])
        out = batch.rollout(expert, [reset_seed(seed, i) for i in idx])
        out["flaw"] = np.array(list(expert.flaw), dtype="<U8")
        parts.append(out)
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def generate(
    env_id_or_task: str,
    quality: str | ExpertParams,
    count: int,
    seed: int,
    n_envs: int = 10,
    progress: bool = False,
    workers: int = 1,
) -> tuple[dict[str, np.ndarray], dict]:
    """Roll out ``count`` expert episodes. ``quality``: ``high``/``low`` or explicit params.

    Deterministic in ``(env, quality, count, seed)``; ``n_envs`` (envs stepped in lock step per
    process) and ``workers`` (processes) only change the speed.
    """
    task, env_id = _env_id(env_id_or_task)
    if isinstance(quality, ExpertParams):
        params, qname = quality, "custom"
    else:
        qname = getattr(quality, "value", quality)
        params = preset(task, qname)
    count, seed, n_envs = int(count), int(seed), max(1, int(n_envs))
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    expert = make_expert(task, params)
    # Chunks of whole lock-step batches: the unit of progress and of work per process.
    per_worker = -(-count // max(1, workers))
    chunk = n_envs * max(1, min(200, per_worker) // n_envs)
    bounds = [(s, min(count, s + chunk)) for s in range(0, count, chunk)]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=count, desc=f"{task}-{qname}-{count}", unit="ep", dynamic_ncols=True)
    parts = []
    if workers > 1 and len(bounds) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        ctx = mp.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            futs = [pool.submit(_rollout_chunk, env_id, params, seed, a, b, n_envs) for a, b in bounds]
            for f, (a, b) in zip(futs, bounds):
                parts.append(f.result())
                if bar is not None:
                    bar.update(b - a)
    else:
        for a, b in bounds:
            parts.append(_rollout_chunk(env_id, params, seed, a, b, n_envs))
            if bar is not None:
                bar.update(b - a)
    if bar is not None:
        bar.close()
    episodes = {k: np.concatenate([p[k] for p in parts]) for k in ARRAYS}
    episodes["success"] = episodes["success"].astype(np.float32)
    T = episodes["action"].shape[1]
    meta = {
        "format_version": FORMAT_VERSION,
        "task": task,
        "env_id": env_id,
        "env_version": env_id.rsplit("-", 1)[-1] if "-v" in env_id else None,
        "obs_dim": int(episodes["observation"].shape[2]),
        "goal_dim": int(episodes["desired_goal"].shape[2]),
        "act_dim": int(episodes["action"].shape[2]),
        "horizon": int(T),
        "versions": _versions(),
        "controller": expert.name,
        "quality": qname,
        "expert_params": params.to_dict(),
        "count": count,
        "seed": seed,
        "success_rate": float(np.mean(episodes["success"])),
        "seed_rule": f"reset seed = {SEED_BASE} + seed*{SEED_STRIDE} + i; expert rng = default_rng([seed, i])",
    }
    return episodes, json.loads(json.dumps(meta))


def subset(episodes: dict[str, np.ndarray], n: int, seed: int = SUBSET_SEED) -> dict[str, np.ndarray]:
    """``n`` episodes picked with ``default_rng(seed)`` (first ``n`` of a permutation), in order.

    Nested: for the same ``seed``, a smaller subset is contained in a larger one.
    """
    N = len(episodes["seed"])
    if not 1 <= n <= N:
        raise ValueError(f"subset size {n} not in 1..{N}")
    idx = np.sort(np.random.default_rng(seed).permutation(N)[:n])
    return {k: v[idx] for k, v in episodes.items()}


# --------------------------------------------------------------------------------------------
# Save / load


def save(path: str | os.PathLike, episodes: dict[str, np.ndarray], metadata: dict) -> Path:
    """Write ``episodes`` + ``metadata`` to ``path`` atomically, byte-reproducibly."""
    path = Path(path)
    _check_arrays(episodes, str(path), fix="fix the arrays before saving")
    path.parent.mkdir(parents=True, exist_ok=True)
    meta_json = json.dumps(metadata, sort_keys=True, separators=(",", ":"))
    arrays = {k: np.ascontiguousarray(episodes[k]) for k in ARRAYS if k in episodes}
    extra = sorted(set(episodes) - set(ARRAYS))
    for k in extra:
        arrays[k] = np.ascontiguousarray(episodes[k])
    arrays["metadata"] = np.array(meta_json)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh, zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
            for name, arr in arrays.items():
                info = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                with zf.open(info, "w", force_zip64=True) as f:
                    np.lib.format.write_array(f, arr, allow_pickle=False)
        os.chmod(tmp, 0o644)  # mkstemp makes it 0600
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


_STD_NAME = re.compile(r"^(?P<task>[a-z_]+)-(?P<quality>high|low)-(?P<count>\d+)-seed(?P<seed>\d+)\.npz$")


def _rebuild_hint(path: Path, meta: dict | None = None) -> str:
    m = _STD_NAME.match(path.name)
    if meta and all(k in meta for k in ("task", "quality", "count", "seed")):
        t, q, c, s = meta["task"], meta["quality"], meta["count"], meta["seed"]
    elif m:
        t, q, c, s = m["task"], m["quality"], m["count"], m["seed"]
    else:
        return f"`caher-demos task=<task> quality=<high|low> count=<n> out={path}`"
    if m and path.parent.name == "demos" and int(c) in STANDARD_COUNTS:
        return f"`caher-demos standard data_dir={path.parent.parent}` (or let the run rebuild it)"
    return f"`caher-demos task={t} quality={q} count={c} seed={s} out={path}`"


def _corrupt(path: Path, why: str, meta: dict | None = None) -> DemoDataError:
    why = " ".join(why.split())[:200]
    return DemoDataError(
        f"{path} is corrupt or not a caher demo file ({why}): delete it and rerun {_rebuild_hint(path, meta)}"
    )


def _open(path: str | os.PathLike):
    path = Path(path)
    if not path.is_file():
        return path, None, DemoDataError(
            f"demos file {path} does not exist: pass an existing demos.path, or create it with "
            f"{_rebuild_hint(path)}"
        )
    try:
        return path, np.load(path, allow_pickle=False), None
    except _READ_ERRORS as e:
        return path, None, _corrupt(path, f"{type(e).__name__}: {e}")


def _parse_meta(path: Path, z) -> dict:
    if "metadata" not in z.files:
        raise _corrupt(path, "no metadata array")
    try:
        raw = z["metadata"]
        meta = json.loads(str(raw[()]))
    except (*_READ_ERRORS, json.JSONDecodeError) as e:
        raise _corrupt(path, f"unreadable metadata: {type(e).__name__}: {e}") from None
    if not isinstance(meta, dict):
        raise _corrupt(path, "metadata is not a JSON object")
    fv = meta.get("format_version")
    if fv != FORMAT_VERSION:
        raise DemoDataError(
            f"{path} has demo format version {fv}, this caher reads version {FORMAT_VERSION}: delete it and "
            f"rerun {_rebuild_hint(path, meta)}"
        )
    return meta


def read_metadata(path: str | os.PathLike) -> dict:
    """Only the metadata of a demo file (cheap: the arrays are not read)."""
    path, z, err = _open(path)
    if err:
        raise err
    with z:
        return _parse_meta(path, z)


def _check_arrays(ep: dict, where: str, fix: str, meta: dict | None = None) -> None:
    missing = [k for k in ARRAYS if k not in ep and k != "flaw"]
    if missing:
        raise DemoDataError(f"{where} lacks arrays {missing}: {fix}")
    N = len(ep["seed"])
    o, ag, dg, a = ep["observation"], ep["achieved_goal"], ep["desired_goal"], ep["action"]
    bad = []
    for k, arr, nd in (("observation", o, 3), ("achieved_goal", ag, 3), ("desired_goal", dg, 3), ("action", a, 3)):
        if arr.ndim != nd or arr.shape[0] != N:
            bad.append(f"{k} {arr.shape}")
    if not bad:
        T = a.shape[1]
        for k, arr in (("observation", o), ("achieved_goal", ag), ("desired_goal", dg)):
            if arr.shape[1] != T + 1:
                bad.append(f"{k} has {arr.shape[1]} steps, expected T+1={T + 1}")
        if ag.shape[2] != dg.shape[2]:
            bad.append(f"goal dims {ag.shape[2]} vs {dg.shape[2]}")
    for k in ("success", "seed", "flaw"):
        if k in ep and ep[k].shape != (N,):
            bad.append(f"{k} {ep[k].shape}, expected ({N},)")
    if ep["seed"].dtype.kind not in "iu":
        bad.append(f"seed dtype {ep['seed'].dtype}")
    if meta is not None and not bad:
        for key, val in (("count", N), ("obs_dim", o.shape[2]), ("goal_dim", dg.shape[2]),
                         ("act_dim", a.shape[2]), ("horizon", a.shape[1])):
            if key in meta and meta[key] != val:
                bad.append(f"metadata {key}={meta[key]} but arrays say {val}")
    if bad:
        raise DemoDataError(f"{where} has inconsistent arrays ({'; '.join(bad)}): {fix}")


def check_spec(path: str | os.PathLike, meta: dict, env_spec) -> None:
    """Raise :class:`DemoDataError` unless ``meta`` was made for ``env_spec``'s env and layout."""
    path = Path(path)
    if meta.get("env_id") != env_spec.env_id:
        raise DemoDataError(
            f"demos file {path} was made for {meta.get('env_id')} but this run uses {env_spec.env_id}: "
            f"pass a matching demos.path or delete it to rebuild"
        )
    diffs = [
        f"{k} {meta.get(k)} != {getattr(env_spec, k)}"
        for k in ("obs_dim", "goal_dim", "act_dim", "horizon")
        if meta.get(k) != getattr(env_spec, k)
    ]
    if diffs:
        raise DemoDataError(
            f"demos file {path} does not match this run's {env_spec.env_id} layout ({', '.join(diffs)}): "
            f"pass a matching demos.path or delete it to rebuild"
        )


def load(path: str | os.PathLike, env_spec=None) -> tuple[dict[str, np.ndarray], dict]:
    """Read and validate a demo file; with ``env_spec`` also check env id and layout."""
    path, z, err = _open(path)
    if err:
        raise err
    with z:
        meta = _parse_meta(path, z)
        if env_spec is not None:
            check_spec(path, meta, env_spec)
        episodes = {}
        try:
            for k in z.files:
                if k != "metadata":
                    episodes[k] = z[k]
        except _READ_ERRORS as e:
            raise _corrupt(path, f"{type(e).__name__}: {e}", meta) from None
    _check_arrays(episodes, str(path), fix=f"delete it and rerun {_rebuild_hint(path, meta)}", meta=meta)
    return episodes, meta


def dataset_hash(path: str | os.PathLike) -> str:
    """sha256 (hex) of the file's bytes, for logging which demos a run used."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# --------------------------------------------------------------------------------------------
# Standard sets


def standard_seed(count: int) -> int:
    """Generation seed of a standard set: 1 for the 20000 set, else 0 (subsets of the 2000 set)."""
    return 1 if int(count) == 20000 else 0


def standard_path(data_dir: str | os.PathLike, task: str, quality: str, count: int) -> Path:
    """``<data_dir>/demos/{task}-{quality}-{count}-seed{s}.npz`` (task as alias, e.g. ``push``)."""
    task = task_of(task)
    quality = getattr(quality, "value", quality)
    return Path(data_dir) / "demos" / f"{task}-{quality}-{int(count)}-seed{standard_seed(count)}.npz"


def _standard_meta_ok(path: Path, meta: dict, task: str, quality: str, count: int) -> None:
    want = {"task": task, "quality": quality, "count": int(count), "seed": standard_seed(count)}
    diff = {k: meta.get(k) for k, v in want.items() if meta.get(k) != v}
    if not diff and (int(count) in (20, 200)) != ("subset_of" in meta):
        diff = {"subset_of": meta.get("subset_of")}
    if diff:
        raise DemoDataError(
            f"cached demos file {path} holds {diff}, not the standard set {want}: delete it to rebuild"
        )
    if meta.get("expert_params") != preset(task, quality).to_dict():
        raise DemoDataError(
            f"cached demos file {path} was made with other expert settings than this version's {quality!r} "
            f"preset (an older caher?): delete it to rebuild"
        )


def ensure_standard(
    data_dir: str | os.PathLike,
    task: str,
    quality: str,
    count: int,
    env_spec=None,
    log: Callable[[str], None] | None = print,
    workers: int = 1,
    progress: bool = False,
) -> Path:
    """The path of a standard demo set, building (and caching) it first if it is missing.

    20 and 200 are seeded subsets of the 2000 set (built first if needed); 2000 and 20000 are
    generations of their own (seeds 0 and 1). An existing file is checked by its metadata only.
    """
    log = log or (lambda s: None)
    try:
        task = task_of(task)
    except ValueError as e:
        raise DemoDataError(f"{e}; or pass demos.path to a demo file made for this env") from None
    quality = getattr(quality, "value", quality)
    count = int(count)
    if count not in STANDARD_COUNTS:
        raise DemoDataError(
            f"there is no standard demo set of {count} episodes: use demos.count="
            f"{'|'.join(map(str, STANDARD_COUNTS))} or pass demos.path to your own file"
        )
    if quality not in STANDARD_QUALITIES:
        raise DemoDataError(f"unknown demo quality {quality!r}: use demos.quality=high|low")
    path = standard_path(data_dir, task, quality, count)
    if path.exists():
        meta = read_metadata(path)
        _standard_meta_ok(path, meta, task, quality, count)
        if env_spec is not None:
            check_spec(path, meta, env_spec)
        return path
    if env_spec is not None:
        from caher.envs import TASKS

        if TASKS.get(task) != env_spec.env_id:
            raise DemoDataError(
                f"standard {task} demos are made on {TASKS.get(task)} but this run uses {env_spec.env_id}: "
                f"pass demos.path to a file made for {env_spec.env_id}"
            )
    if count in (20, 200):
        parent = ensure_standard(data_dir, task, quality, 2000, env_spec, log, workers, progress)
        eps, pmeta = load(parent, env_spec)
        sub = subset(eps, count, SUBSET_SEED)
        meta = dict(pmeta)
        meta.update(
            count=count,
            success_rate=float(np.mean(sub["success"])),
            subset_of={"file": parent.name, "sha256": dataset_hash(parent), "count": pmeta["count"],
                       "subset_seed": SUBSET_SEED},
        )
        save(path, sub, meta)
        log(f"built demo set {path} ({count}-episode subset of {parent.name}, success {meta['success_rate']:.4f})")
        return path
    log(f"building demo set {path} ({count} {quality}-quality {task} episodes, seed {standard_seed(count)}; "
        f"once, then cached) ...")
    t0 = time.perf_counter()
    eps, meta = generate(task, quality, count, standard_seed(count), progress=progress, workers=workers)
    save(path, eps, meta)
    log(f"built demo set {path}: success {meta['success_rate']:.4f} in {time.perf_counter() - t0:.0f} s")
    return path


__all__ = [
    "FORMAT_VERSION",
    "STANDARD_COUNTS",
    "DemoDataError",
    "dataset_hash",
    "ensure_standard",
    "expert_rng",
    "generate",
    "load",
    "read_metadata",
    "reset_seed",
    "save",
    "standard_path",
    "subset",
]
