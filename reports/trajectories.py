"""Figures 14-15's data: the object's path in every evaluation episode of the action-loss (λ) grid's runs, as a
small tidy table (one row per run, episode and step) committed beside runs.csv, so that ``caher-report build
--from`` rebuilds the figures; and, per episode, the object's smoothness: mean |jerk| and path length over
straight-line distance.

The table is extracted from the runs' ``eval/epoch_NNNN.npz`` artifacts (logged by caher.trainer: arrays
``object_pos``, ``object_velp`` of episodes x (T+1) x 3, ``desired_goal``, ``success``) at each run's last
epoch. Positions and velocities are the simulator's, in m and m/s."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from .gather import ReportError

FILE = "trajectories.csv.gz"
# Time between two observations of a Fetch env: 20 MuJoCo substeps of 2 ms (gymnasium-robotics'
# MujocoFetchEnv n_substeps=20, timestep 0.002; env.unwrapped.dt).
DT = 0.04
COLUMNS = ["run_id", "cell", "action_l2", "seed", "epoch", "episode", "step", "success",
           "x", "y", "z", "vx", "vy", "vz", "goal_x", "goal_y", "goal_z"]
MOVED = 0.02  # m: path ratios only for episodes whose object ends at least this far from its start
MOVING = 0.01  # m/s: "while moving" speeds only over steps at least this fast


def from_states(states: dict[str, np.ndarray], run: dict) -> pd.DataFrame:
    """The tidy rows of one run's evaluation states; ``run`` gives run_id, cell, action_l2, seed, epoch."""
    pos, vel = np.asarray(states["object_pos"], float), np.asarray(states["object_velp"], float)
    goal = np.asarray(states["desired_goal"], float)[:, 0]
    e, t = pos.shape[:2]
    ep, st = np.repeat(np.arange(e), t), np.tile(np.arange(t), e)
    df = pd.DataFrame({"episode": ep, "step": st, "success": np.asarray(states["success"], float)[ep],
                       "x": pos[..., 0].ravel(), "y": pos[..., 1].ravel(), "z": pos[..., 2].ravel(),
                       "vx": vel[..., 0].ravel(), "vy": vel[..., 1].ravel(), "vz": vel[..., 2].ravel(),
                       "goal_x": goal[ep, 0], "goal_y": goal[ep, 1], "goal_z": goal[ep, 2]})
    for k in ("run_id", "cell", "action_l2", "seed", "epoch"):
        df[k] = run[k]
    return df[COLUMNS]


def extract(uri: str, runs: pd.DataFrame) -> pd.DataFrame:
    """The table for the λ grid's runs in ``runs`` (tidy rows), each at its last epoch (or its last logged
    eval artifact). Empty when no run has an artifact."""
    from .gather import eval_states

    last = runs.groupby("run_id").agg(cell=("cell", "first"), action_l2=("action_l2", "first"),
                                      seed=("seed", "first"), epoch=("epoch", "max"))
    states = eval_states(uri, {r: int(e) for r, e in last["epoch"].items()})
    parts = [from_states(s, {"run_id": r, **last.loc[r].to_dict(), "epoch": s["epoch"]}) for r, s in states.items()]
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=COLUMNS)


def write(df: pd.DataFrame, path: str | Path) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    df[COLUMNS].to_csv(path, index=False, float_format="%.6g", compression={"method": "gzip", "mtime": 0})


def read(path: str | Path) -> pd.DataFrame:
    path = Path(path)
    if not path.is_file():
        raise ReportError(f"no trajectory table {path} (extract one with `caher-report trajectories --profile PROFILE "
                          f"-o {path}`)")
    df = pd.read_csv(path, dtype={"run_id": str, "cell": str, "action_l2": str})
    missing = [c for c in COLUMNS if c not in df]
    if missing:
        raise ReportError(f"{path} is not a trajectory table (missing {', '.join(missing)}): rebuild it with "
                          f"`caher-report trajectories --profile PROFILE -o {path}`")
    return df


# ---- per episode -------------------------------------------------------------------------------------------

def episode_arrays(df: pd.DataFrame) -> dict[str, np.ndarray]:
    """One run's rows as (episodes, T+1, 3) positions and velocities, (episodes, 3) goals, (episodes,) success."""
    df = df.sort_values(["episode", "step"])
    e, t = df["episode"].nunique(), df["step"].nunique()
    pos = df[["x", "y", "z"]].to_numpy(float).reshape(e, t, 3)
    vel = df[["vx", "vy", "vz"]].to_numpy(float).reshape(e, t, 3)
    first = df[df["step"] == df["step"].min()]
    return {"pos": pos, "vel": vel, "goal": first[["goal_x", "goal_y", "goal_z"]].to_numpy(float),
            "success": first["success"].to_numpy(float)}


def goal_in_air(pos: np.ndarray, goal: np.ndarray, above: float = 0.01) -> np.ndarray:
    """(episodes,) whether the target is above the object's resting height (PickAndPlace draws half its goals
    in the air; the others lie on the table, where an object that is never lifted may already be near them)."""
    return goal[:, 2] > pos[:, 0, 2] + above


def mean_jerk(pos: np.ndarray, dt: float = DT) -> np.ndarray:
    """(episodes,) mean over steps of |d³p/dt³|, the third finite difference of the object's position (m/s³)."""
    return np.linalg.norm(np.diff(pos, n=3, axis=1), axis=-1).mean(axis=1) / dt ** 3


def path_ratio(pos: np.ndarray, moved: float = MOVED) -> np.ndarray:
    """(episodes,) the object's path length over the straight line from its start to its end (1 = straight);
    NaN where it ends less than ``moved`` from its start (the ratio of a resting object is noise)."""
    length = np.linalg.norm(np.diff(pos, axis=1), axis=-1).sum(axis=1)
    straight = np.linalg.norm(pos[:, -1] - pos[:, 0], axis=-1)
    return np.where(straight >= moved, length / np.maximum(straight, 1e-12), np.nan)


def moving_speed(vel: np.ndarray, moving: float = MOVING) -> np.ndarray:
    """(episodes,) mean |v| over the steps at which the object moves (faster than ``moving``); NaN if never."""
    v = np.linalg.norm(vel, axis=-1)
    m = v > moving
    with np.errstate(invalid="ignore"):
        return np.where(m.any(axis=1), (v * m).sum(axis=1) / np.maximum(m.sum(axis=1), 1), np.nan)


def per_run(df: pd.DataFrame) -> pd.DataFrame:
    """One row per run: λ, seed, how many episodes it holds and how many have the goal in the air, and over the
    episodes used (those with the goal in the air where the run has any, else all) the mean |jerk|, path
    ratio, speed while moving and success."""
    rows = []
    for run, g in df.groupby("run_id", sort=True):
        a = episode_arrays(g)
        air = goal_in_air(a["pos"], a["goal"])
        use = air if air.any() else np.ones_like(air)
        rows.append({"run_id": run, "action_l2": g["action_l2"].iloc[0], "seed": int(g["seed"].iloc[0]),
                     "epoch": int(g["epoch"].iloc[0]), "episodes": len(air), "in_air": int(air.sum()),
                     "used": "goal in the air" if air.any() else "all",
                     "jerk": _nanmean(mean_jerk(a["pos"])[use]), "path_ratio": _nanmean(path_ratio(a["pos"])[use]),
                     "speed": _nanmean(moving_speed(a["vel"])[use]), "success": float(a["success"][use].mean())})
    return pd.DataFrame(rows)


def _nanmean(x: np.ndarray) -> float:
    return float(np.nanmean(x)) if np.isfinite(x).any() else float("nan")


def per_step(df: pd.DataFrame) -> dict[str, dict[str, np.ndarray]]:
    """{λ: {"distance", "height", "speed": (seeds, T+1)}}: per seed, the mean over the used episodes (as
    ``per_run``) of the object's distance to the goal, its height above its start, and its speed, per step."""
    out: dict[str, dict[str, list]] = {}
    for (lam, run), g in df.groupby(["action_l2", "run_id"], sort=True):
        a = episode_arrays(g)
        air = goal_in_air(a["pos"], a["goal"])
        use = air if air.any() else np.ones_like(air)
        d = out.setdefault(lam, {"distance": [], "height": [], "speed": []})
        d["distance"].append(np.linalg.norm(a["pos"][use] - a["goal"][use, None], axis=-1).mean(axis=0))
        d["height"].append((a["pos"][use, :, 2] - a["pos"][use, :1, 2]).mean(axis=0))
        d["speed"].append(np.linalg.norm(a["vel"][use], axis=-1).mean(axis=0))
    return {lam: {k: np.stack(v) for k, v in d.items()} for lam, d in out.items()}
