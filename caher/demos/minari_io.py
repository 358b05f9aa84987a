"""Demo sets as Minari datasets: export a caher demo file, and load a Minari dataset as demos.

``minari`` (0.5.x, with ``h5py`` for its default hdf5 storage) is imported only inside these
functions, so the rest of caher works without it.

### What an exported dataset holds

One Minari episode per demo episode, written with ``minari.create_dataset_from_buffers`` (hdf5):

| Minari field                   | from the demo file                                                   |
|--------------------------------|----------------------------------------------------------------------|
| `observations` (dict, T+1)     | `observation`, `achieved_goal`, `desired_goal` at t = 0..T           |
| `actions` (T)                  | `action`                                                             |
| `rewards` (T)                  | the env's own `compute_reward(achieved_goal[t+1], desired_goal[t])`  |
| `terminations` / `truncations` | all False / True at the last step (Fetch only ends at its time limit)|
| episode `seed`                 | `seed` (the `env.reset` seed: replaying `action` reproduces it)      |
| episode metadata               | `success` (final `info['is_success']`) and `flaw`                    |
| dataset `env_spec`             | the gymnasium spec of `metadata.env_id` (e.g. FetchPush-v4)          |
| dataset `caher_metadata`       | the demo file's metadata (JSON), plus its file name and sha256       |

### Naming a Minari dataset in ``demos.path``

A ``demos.path`` that is an existing file or ends in ``.npz`` is a caher demo file. Anything else
names a Minari dataset: an existing folder is the dataset's folder (``<root>/<dataset id>``, or
its ``data`` subfolder); otherwise it is a dataset id (``namespace/name-vN``) looked up in
Minari's local root, ``$MINARI_DATASETS_PATH`` or else ``~/.minari/datasets`` (Minari's own rule,
``minari/storage/datasets_root_dir.py``). Nothing is ever downloaded.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import warnings
from pathlib import Path

import numpy as np

from caher.demos.dataset import DemoDataError

META_KEY = "caher_metadata"
_INSTALL = "pip install 'minari[hdf5]>=0.5,<0.6'"


def _minari():
    try:
        import minari
    except ImportError:
        raise DemoDataError(f"Minari datasets need the minari package: {_INSTALL}") from None
    return minari


def minari_root() -> Path:
    """Minari's local dataset root: ``$MINARI_DATASETS_PATH``, else ``~/.minari/datasets``."""
    env = os.environ.get("MINARI_DATASETS_PATH")
    return Path(env) if env else Path.home() / ".minari" / "datasets"


def names_minari(path: str | os.PathLike) -> bool:
    """Whether ``demos.path`` names a Minari dataset rather than a caher ``.npz`` demo file."""
    p = Path(path)
    return not (p.is_file() or p.suffix == ".npz")


def default_id(meta: dict) -> str:
    """``caher/fetch-push-high-2000-v0``: task, quality and count, plus ``-seed<s>`` when the
    generation seed is not the standard set's (seed 1 for 20000 episodes, else 0)."""
    from caher.demos.dataset import standard_seed

    task = str(meta.get("task", "demos")).replace("_", "-")
    if str(meta.get("env_id", "")).startswith("Fetch"):
        task = f"fetch-{task}"
    name = f"{task}-{meta.get('quality', 'custom')}-{int(meta['count'])}"
    if "seed" in meta and int(meta["seed"]) != standard_seed(int(meta["count"])):
        name += f"-seed{int(meta['seed'])}"
    return f"caher/{name}-v0"


@contextlib.contextmanager
def _root(root: str | os.PathLike | None):
    """Minari reads its root from ``MINARI_DATASETS_PATH`` only: set it for the block."""
    if root is None:
        yield minari_root()
        return
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(root).resolve())
    try:
        yield Path(os.environ["MINARI_DATASETS_PATH"])
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def export(
    episodes: dict[str, np.ndarray],
    meta: dict,
    dataset_id: str | None = None,
    root: str | os.PathLike | None = None,
    source: str | os.PathLike | None = None,
):
    """Write a demo set (``load``'s episodes + metadata) as the Minari dataset ``dataset_id``.

    ``root``: the Minari dataset root (default: :func:`minari_root`). ``source``: the demo file it
    came from (its name and sha256 go into the metadata). Returns ``(dataset_id, folder)``.
    """
    minari = _minari()
    from minari.data_collector import EpisodeBuffer
    from minari.dataset.minari_dataset import parse_dataset_id

    from caher.demos.dataset import dataset_hash
    from caher.envs import make_env, reward_fn

    dataset_id = dataset_id or default_id(meta)
    try:
        parse_dataset_id(dataset_id)
    except ValueError:
        raise DemoDataError(f"malformed Minari dataset id {dataset_id!r}: use namespace/name-vN, "
                            f"e.g. id=caher/fetch-push-high-2000-v0") from None
    env = make_env(meta["env_id"])
    try:
        reward = reward_fn(env)
        N, T = episodes["action"].shape[:2]
        buffers = []
        for i in range(N):
            ag, dg = episodes["achieved_goal"][i], episodes["desired_goal"][i]
            buffers.append(EpisodeBuffer(
                id=i,
                seed=int(episodes["seed"][i]),
                observations={k: np.ascontiguousarray(episodes[k][i])
                              for k in ("observation", "achieved_goal", "desired_goal")},
                actions=np.ascontiguousarray(episodes["action"][i]),
                rewards=reward(ag[1:], dg[:-1]) + np.float32(0),  # r_t = compute_reward(ag_{t+1}, g); +0: no -0.0
                terminations=np.zeros(T, dtype=bool),
                truncations=np.arange(T) == T - 1,  # the time limit ends every Fetch episode
                infos={},  # per-step infos are not in the demo file; success is episode metadata
            ))
        versions = meta.get("versions") or {}
        requirements = [f"{pkg.replace('_', '-')}=={versions[pkg]}" for pkg in ("gymnasium_robotics", "mujoco")
                        if versions.get(pkg)]
        caher_meta = dict(meta)
        if source is not None:
            caher_meta.update(source_file=Path(source).name, source_sha256=dataset_hash(source))
        with _root(root) as base:
            folder = base / dataset_id
            if folder.exists():
                raise DemoDataError(f"Minari dataset {dataset_id} already exists at {folder}: delete that folder "
                                    f"or pass another id=... (e.g. a higher -vN)")
            try:
                with warnings.catch_warnings():  # unset optional fields (author, code_permalink, ...)
                    warnings.simplefilter("ignore", UserWarning)
                    ds = minari.create_dataset_from_buffers(
                        dataset_id, buffers, env=env, eval_env=env.spec,
                        algorithm_name=f"caher scripted expert {meta.get('controller', '')} "
                                       f"({meta.get('quality', 'custom')} quality)".replace("  ", " "),
                        description=(f"{N} scripted-expert demonstrations on {meta['env_id']} from caher "
                                     f"(quality {meta.get('quality')}, generation seed {meta.get('seed')}, "
                                     f"success rate {float(np.mean(episodes['success'])):.4f})"),
                        requirements=requirements or None,
                    )
                    ds.storage.update_metadata({META_KEY: json.dumps(caher_meta, sort_keys=True)})
                    ds.storage.update_episode_metadata(
                        [{"success": float(episodes["success"][i]),
                          "flaw": str(episodes["flaw"][i]) if "flaw" in episodes else ""} for i in range(N)])
            except BaseException:
                shutil.rmtree(folder, ignore_errors=True)  # no half-written dataset left behind
                raise
    finally:
        env.close()
    return dataset_id, folder


def resolve(ref: str | os.PathLike) -> Path:
    """The ``data`` folder (holding ``metadata.json``) of the Minari dataset ``ref`` names."""
    p = Path(ref)
    for cand in (p, p / "data"):
        if (cand / "metadata.json").is_file():
            return cand
    if p.is_dir():
        raise DemoDataError(f"{p} is a folder but not a Minari dataset (no data/metadata.json): pass a Minari "
                            f"dataset folder or id, or a .npz demo file")
    _minari()
    from minari.dataset.minari_dataset import DATASET_ID_RE

    if not (DATASET_ID_RE.fullmatch(str(ref)) and re.search(r"-v\d+$", str(ref))):
        raise DemoDataError(f"demos.path={ref} is not an existing file or folder, nor a Minari dataset id "
                            f"(namespace/name-vN): pass a .npz demo file, a Minari dataset folder or id")
    data = minari_root() / str(ref) / "data"
    if not (data / "metadata.json").is_file():
        raise DemoDataError(f"Minari dataset {ref} is not in {minari_root()}: create it with `caher-demos "
                            f"export-minari ...`, or set MINARI_DATASETS_PATH to the root that holds it")
    return data


def load(ref: str | os.PathLike, env_spec=None) -> tuple[dict[str, np.ndarray], dict]:
    """A Minari dataset as the episodes + metadata :func:`caher.demos.dataset.load` gives.

    With ``env_spec`` the dataset's env id and layout must match it. Datasets not made by caher
    work too when their episodes are goal-env dicts of one fixed length; their ``success`` is the
    final ``info['is_success']`` if recorded, else a final reward of 0 (the sparse Fetch reward).
    """
    _minari()
    from minari import MinariDataset

    from caher.demos.dataset import _check_arrays
    from caher.demos.experts import task_of

    data = resolve(ref)
    try:
        ds = MinariDataset(data)
        eps = list(ds.iterate_episodes())
        ep_meta = list(ds.storage.get_episode_metadata(range(ds.storage.total_episodes)))
        raw = ds.storage.metadata
    except (OSError, ValueError, KeyError, AssertionError) as e:
        raise DemoDataError(f"Minari dataset {data.parent} cannot be read ({type(e).__name__}: "
                            f"{' '.join(str(e).split())[:200]}): delete it and export it again") from None
    where = f"Minari dataset {raw.get('dataset_id', data.parent)}"
    if not eps:
        raise DemoDataError(f"{where} has no episodes: export a demo set into it again")
    env_id = ds.env_spec.id if ds.env_spec is not None else None
    meta = json.loads(raw[META_KEY]) if META_KEY in raw else {}
    if env_id is None or (meta.get("env_id") not in (None, env_id)):
        raise DemoDataError(f"{where} records env {env_id!r} (caher metadata: {meta.get('env_id')!r}): "
                            f"pass a dataset made on a gymnasium-robotics goal env")
    obs0 = eps[0].observations
    if not isinstance(obs0, dict) or not {"observation", "achieved_goal", "desired_goal"} <= set(obs0):
        raise DemoDataError(f"{where} does not hold goal-env dict observations (observation, achieved_goal, "
                            f"desired_goal): pass a dataset made on a goal env")
    lengths = sorted({len(e) for e in eps})
    if len(lengths) > 1:
        raise DemoDataError(f"{where} has episodes of lengths {lengths}; caher demos need one fixed horizon: "
                            f"pass a dataset of whole time-limit episodes")
    episodes = {k: np.stack([np.asarray(e.observations[k], np.float32) for e in eps])
                for k in ("observation", "achieved_goal", "desired_goal")}
    episodes["action"] = np.stack([np.asarray(e.actions, np.float32) for e in eps])

    def success(e, m) -> float:
        if "success" in m:
            return float(m["success"])
        if e.infos and "is_success" in e.infos:
            return float(np.asarray(e.infos["is_success"])[-1])
        return float(np.asarray(e.rewards)[-1] == 0.0)

    episodes["success"] = np.array([success(e, m) for e, m in zip(eps, ep_meta)], np.float32)
    episodes["seed"] = np.array([int(m["seed"]) if m.get("seed") is not None else -1 for m in ep_meta], np.int64)
    if all("flaw" in m for m in ep_meta):
        flaws = [str(m["flaw"]) for m in ep_meta]
        episodes["flaw"] = np.array(flaws, dtype=f"<U{max(8, *map(len, flaws))}")
    if not meta:
        try:
            task = task_of(env_id)
        except ValueError:
            task = None
        meta = {"task": task, "controller": raw.get("algorithm_name"), "quality": None}
    N, T = episodes["action"].shape[:2]
    meta.update(
        env_id=env_id, count=N, horizon=T, obs_dim=episodes["observation"].shape[2],
        goal_dim=episodes["desired_goal"].shape[2], act_dim=episodes["action"].shape[2],
        success_rate=float(np.mean(episodes["success"])),
        minari_dataset_id=raw.get("dataset_id"), minari_path=str(data.parent),
    )
    _check_arrays(episodes, where, fix="export the demo set again")
    if env_spec is not None:
        diffs = [f"{k} {meta[k]} != {getattr(env_spec, k)}" for k in ("env_id", "obs_dim", "goal_dim", "act_dim", "horizon")
                 if meta[k] != getattr(env_spec, k)]
        if diffs:
            raise DemoDataError(f"{where} does not match this run's {env_spec.env_id} ({', '.join(diffs)}): pass "
                                f"demos.path naming a dataset made on {env_spec.env_id}")
    return episodes, meta


def dataset_hash(ref: str | os.PathLike) -> str:
    """sha256 (hex) over the dataset's files (relative name and bytes, in sorted order)."""
    data = resolve(ref)
    h = hashlib.sha256()
    for f in sorted(p for p in data.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(data)).encode() + b"\0")
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


__all__ = ["dataset_hash", "default_id", "export", "load", "minari_root", "names_minari", "resolve"]
