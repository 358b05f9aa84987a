"""Hand-made runs with known curves, written to an MLflow store as the trainer would (tags of
caher.tracking.run_tags, metrics at step=epoch, eval/epoch_NNNN.npz artifacts): for the tests and for trying
the report without training. Nothing here trains."""

from __future__ import annotations

import tempfile
import time
import zlib
from pathlib import Path

import numpy as np
import pandas as pd

from caher.identity import Cell

from . import paper
from .gather import normalize
from .stats import ema  # eq. 20 as the trainer logs it

# Final success level and speed (epochs to half of it) per (algo, task, quality): the paper's ordering.
LEVEL = {"gail": 0.86, "ddpg": 0.3, "ddpg_her": 0.99, "ddpgfd": 1.0, "td3_caher": 1.0}
HALF = {"gail": 10.0, "ddpg": 8.0, "ddpg_her": 7.0, "ddpgfd": 3.0, "td3_caher": 3.0}
DEMO_RATE = paper.PAPER_DEMO_SUCCESS


def cells() -> list[dict]:
    """Every cell of the five grids, each once, with the comma-separated experiments that hold it."""
    out: dict[str, dict] = {}

    def add(exp, algo, task, quality, count=2000, ratio="1:1", l2="1"):
        if algo in paper.NO_DEMO:
            quality, count, ratio = "none", 0, "-"
        key = str(Cell(algo, task, quality, count, ratio, l2))
        c = out.setdefault(key, {"cell": key, "algo": algo, "task": task, "quality": quality, "count": count,
                                 "ratio": ratio, "l2": l2, "experiments": []})
        if exp not in c["experiments"]:
            c["experiments"].append(exp)

    for task in paper.TASKS:
        for table, quality in paper.TABLE_QUALITY.items():
            for algo in paper.METHODS:
                add(table, algo, task, quality)
        for quality in ("high", "low"):
            for n in paper.COUNTS:
                add("demos", "td3_caher", task, quality, count=n)
            for r in paper.RATIOS:
                add("ratio", "td3_caher", task, quality, ratio=r)
    for lam in paper.LAMBDAS:
        add("lambda", "td3_caher", "pick_and_place", "high", l2=lam)
    return list(out.values())


def curve(c: dict, seed: int, epochs: int, eval_episodes: int, level: dict | None = None, half: dict | None = None,
          top: dict | None = None) -> np.ndarray:
    """Raw eval success per epoch: a logistic rise to the cell's level, binomial over ``eval_episodes``.
    ``level`` / ``half`` override an algo's level and half-rise epoch, ``top`` one cell's level (by cell key)."""
    level, half = {**LEVEL, **(level or {})}, {**HALF, **(half or {})}
    peak, mid = level[c["algo"]], half[c["algo"]]
    if c["quality"] == "low" and c["algo"] in ("gail", "ddpgfd"):
        peak *= 0.55 if c["algo"] == "gail" else (0.87 if c["task"] == "pick_and_place" else 0.99)
    peak = (top or {}).get(c["cell"], peak)
    if c["count"] == 20:
        mid *= 2.5
    if c["ratio"] == "7:1":
        mid *= 1.5
    t = np.arange(1, epochs + 1)
    p = peak / (1 + np.exp(-(t - mid) / 1.2))
    rng = np.random.default_rng(zlib.crc32(f"{c['cell']}/{seed}".encode()))
    return rng.binomial(eval_episodes, np.clip(p, 0, 1)) / eval_episodes


def eval_npz(c: dict, seed: int, epoch: int, episodes: int = 3, T: int = 50) -> dict[str, np.ndarray]:
    """Evaluation states in the trainer's layout: object_pos / object_velp (episodes, T+1, 3), action (episodes,
    T, 4), goals (episodes, T+1, 3), success (episodes,). Jitter shrinks as λ grows, as in Figure 14."""
    rng = np.random.default_rng(seed * 1000 + epoch)  # same episodes for every λ: same start and goal
    lam = float(c["l2"])
    jr = np.random.default_rng(int(lam * 7) + 1)
    s = np.linspace(0, 1, T + 1)
    start = np.array([1.3, 0.75, 0.425]) + rng.uniform(-0.1, 0.1, (episodes, 1, 3)) * [1, 1, 0]
    goal = np.array([1.3, 0.75, 0.5]) + rng.uniform(-0.1, 0.1, (episodes, 1, 3)) * [1, 1, 1]
    ramp = np.clip((s - 0.2) / (0.5 + 0.05 * lam), 0, 1)[None, :, None]
    smooth = 3 * ramp ** 2 - 2 * ramp ** 3
    pos = start + (goal - start) * smooth + jr.normal(0, 0.004 / (1 + lam), (episodes, T + 1, 3)) * (s[None, :, None] > 0.2)
    velp = np.gradient(pos, 0.04, axis=1)
    action = np.clip(np.diff(pos, axis=1) * 20 + jr.normal(0, 0.3 / (1 + lam), (episodes, T, 3)), -1, 1)
    action = np.concatenate([action, np.zeros((episodes, T, 1))], axis=-1)
    success = (np.linalg.norm(pos[:, -1] - goal[:, 0], axis=-1) < 0.05).astype(np.float32)
    return {"object_pos": pos.astype(np.float32), "object_velp": velp.astype(np.float32), "action": action.astype(np.float32),
            "achieved_goal": pos.astype(np.float32), "desired_goal": np.repeat(goal, T + 1, axis=1).astype(np.float32),
            "success": success}


def records(seeds=(0, 1, 2), epochs: int = 20, eval_episodes: int = 20, level: dict | None = None, half: dict | None = None,
            top: dict | None = None, only: set[str] | None = None, profile: str = "synthetic") -> list[dict]:
    """One dict per synthetic run: tags, params and per-epoch metrics."""
    out = []
    for c in cells():
        if only and not (set(c["experiments"]) & only):
            continue
        for seed in seeds:
            raw = curve(c, seed, epochs, eval_episodes, level, half, top)
            steps = np.arange(1, epochs + 1) * 100 * 50
            wall = np.cumsum(np.full(epochs, 60.0 + 5 * seed + (30.0 if c["algo"] == "gail" else 0.0)))
            lam = float(c["l2"])
            metrics = {"eval/success_rate": raw, "eval/success_rate_ema": np.asarray(ema(raw)),
                       "eval/final_distance": 0.2 * (1 - raw),
                       "eval/action_jitter": np.full(epochs, 0.04 / (1 + lam)) * (1 + 0.05 * seed),
                       "train/success_rate": raw * 0.9, "env_steps": steps, "episodes": steps / 50, "updates": steps,
                       "wall_time_s": wall}
            tags = {"caher.cell": c["cell"], "caher.seed": str(seed), "caher.algo": c["algo"], "caher.task": c["task"],
                    "caher.demo_quality": c["quality"], "caher.demo_count": str(c["count"]), "caher.ratio": c["ratio"],
                    "caher.action_l2": c["l2"], "caher.experiment": ",".join(c["experiments"]), "caher.profile": profile,
                    "caher.git_commit": "0123456789abcdef", "caher.git_dirty": "false"}
            params = {"seed": str(seed), "train.epochs": str(epochs), "train.episodes_per_epoch": "100",
                      "train.eval_episodes": str(eval_episodes)}
            if c["quality"] != "none":
                params["demos.success_rate"] = str(DEMO_RATE[(c["task"], c["quality"])])
            out.append({"cell": c, "seed": seed, "tags": tags, "params": params, "metrics": metrics})
    return out


def frame(recs: list[dict]) -> pd.DataFrame:
    """The tidy table these runs give, without a store (the same columns ``gather`` returns)."""
    from .gather import METRICS, PARAMS, TAGS

    rows = []
    for i, r in enumerate(recs):
        base = {"run_id": f"synthetic{i:04d}", "run_name": "", "mlflow_experiment": "", "status": "FINISHED"}
        base.update({col: r["tags"].get(t, "") for t, col in TAGS.items()})
        base.update({col: r["params"].get(p) for p, col in PARAMS.items()})
        n = len(r["metrics"]["eval/success_rate"])
        for e in range(n):
            rows.append({**base, "epoch": e + 1, **{col: float(r["metrics"][k][e]) for k, col in METRICS.items()}})
    return normalize(pd.DataFrame(rows))


def trajectory_frame(recs: list[dict], run_ids: list[str] | None = None) -> pd.DataFrame:
    """The trajectory table (reports.trajectories) of the λ-grid runs among ``recs``, at their last epoch, as
    ``frame`` names their runs (``synthetic0000``, ...), without a store."""
    from .trajectories import from_states

    parts = []
    for i, r in enumerate(recs):
        if "lambda" not in r["cell"]["experiments"]:
            continue
        n = len(r["metrics"]["eval/success_rate"])
        run = {"run_id": (run_ids or [f"synthetic{j:04d}" for j in range(len(recs))])[i], "cell": r["cell"]["cell"],
               "action_l2": r["cell"]["l2"], "seed": r["seed"], "epoch": n}
        parts.append(from_states(eval_npz(r["cell"], r["seed"], n), run))
    return pd.concat(parts, ignore_index=True)


def floor_frame(recs: list[dict], rate: float = 0.1) -> pd.DataFrame:
    """A chance-floor table (reports.floor) covering ``recs``' eval episodes, ``rate`` of them solved (to within
    one episode per epoch)."""
    rows = {}
    for r in recs:
        n = int(r["params"]["train.eval_episodes"])
        for e in range(1, len(r["metrics"]["eval/success_rate"]) + 1):
            rows[(r["cell"]["task"], n, r["seed"], e)] = round(rate * n)
    return pd.DataFrame([(t, n, s, e, n, k) for (t, n, s, e), k in sorted(rows.items())],
                        columns=["task", "eval_episodes", "seed", "epoch", "episodes", "solved"])


def fill_store(uri: str, profile: str = "synthetic", artifacts: bool = True, extra_statuses=("RUNNING", "FAILED"),
               **kw) -> int:
    """Write ``records(**kw)`` as FINISHED runs of experiment caher-<profile>, plus one run of each of
    ``extra_statuses`` (which a report must skip). λ-grid runs get eval/epoch_0001.npz and their last epoch's.
    Returns the number of finished runs."""
    from mlflow.entities import Metric, Param
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    name = f"caher-{profile}"
    exp = client.get_experiment_by_name(name)
    exp_id = exp.experiment_id if exp else client.create_experiment(name)
    recs = records(profile=profile, **kw)
    now = int(time.time() * 1000)
    with tempfile.TemporaryDirectory() as d:
        for r in recs:
            run = client.create_run(exp_id, run_name=r["cell"]["cell"].replace("/", "-") + f"-s{r['seed']}", tags=r["tags"])
            rid = run.info.run_id
            ms = [Metric(k, float(v), now, e + 1) for k, vals in r["metrics"].items() for e, v in enumerate(vals)]
            for i in range(0, len(ms), 900):
                params = [Param(k, v) for k, v in r["params"].items()] if i == 0 else []
                client.log_batch(rid, metrics=ms[i:i + 900], params=params)
            if artifacts and "lambda" in r["cell"]["experiments"]:
                n = len(r["metrics"]["eval/success_rate"])
                for epoch in sorted({1, n}):
                    p = Path(d) / f"epoch_{epoch:04d}.npz"
                    np.savez_compressed(p, **eval_npz(r["cell"], r["seed"], epoch))
                    client.log_artifact(rid, str(p), "eval")
            client.set_terminated(rid, "FINISHED")
        for status in extra_statuses:
            r = recs[0]
            run = client.create_run(exp_id, run_name=f"unfinished-{status.lower()}", tags=r["tags"])
            client.log_batch(run.info.run_id, metrics=[Metric("eval/success_rate", 0.0, now, 1)])
            if status != "RUNNING":
                client.set_terminated(run.info.run_id, status)
    return len(recs)
