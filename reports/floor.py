"""The chance floor: the success of a policy that does nothing (the zero action) on the evaluation episodes the
trainer draws, i.e. the share of goals that start solved. It is computed once, by ``caher-report floor``,
into a small committed CSV (one row per task, eval-episode count, seed and epoch), so that reports build
with no runs and no env.

The trainer seeds evaluation episode ``i`` of epoch ``epoch`` of a run with seed ``seed`` and ``n`` eval
episodes as ``caher.schedule.eval_seed(seed, epoch, i, n)``: every method of a table sees the same starts,
so the floor over the same (seed, epoch) set is exactly what a policy that never moves the object scores.

Reading the CSV (``read``, ``per_epoch``) needs pandas only; computing it (``compute``) needs the envs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from .gather import ReportError

# Committed beside the results folders; every build reads it.
DEFAULT_PATH = Path(__file__).resolve().parent / "results" / "chance_floor.csv"
KEY = ["task", "eval_episodes", "seed", "epoch"]  # a row's key: one epoch's eval episodes of one seed
COLUMNS = [*KEY, "episodes", "solved"]
ENV_IDS = {"push": "FetchPush-v4", "pick_and_place": "FetchPickAndPlace-v4"}  # caher.envs.TASKS


def read(path: str | Path | None = None) -> pd.DataFrame | None:
    """The floor table, or None where there is none."""
    path = Path(path) if path is not None else DEFAULT_PATH
    if not path.is_file():
        return None
    df = pd.read_csv(path)
    missing = [c for c in COLUMNS if c not in df]
    if missing:
        raise ReportError(f"{path} is not a chance-floor table (missing {', '.join(missing)}): "
                          f"rebuild it with `caher-report floor -o {path}`")
    return df


def wanted(runs: pd.DataFrame) -> pd.DataFrame:
    """The (task, eval_episodes, seed, epoch) keys a tidy table's runs evaluated on."""
    keys = runs[runs["eval_episodes"].notna() & runs["task"].isin(list(ENV_IDS))]
    keys = keys.assign(eval_episodes=keys["eval_episodes"].astype(int))[KEY]
    return keys.drop_duplicates().sort_values(list(keys.columns)).reset_index(drop=True)


def grid(tasks, eval_episodes: int, seeds, epochs) -> pd.DataFrame:
    return pd.DataFrame([(t, int(eval_episodes), int(s), int(e)) for t in tasks for s in seeds for e in epochs],
                        columns=KEY)


def compute(keys: pd.DataFrame, batch: int = 10, log=print) -> pd.DataFrame:
    """Zero-action episodes on the eval seeds of every key: (task, eval_episodes, seed, epoch, episodes,
    solved), ``solved`` the episodes whose final step reports ``is_success`` (as the trainer's eval)."""
    from caher.envs import EpisodeBatch
    from caher.schedule import eval_seed  # the trainer's seeding of evaluation episodes

    rows = []
    for task, g in keys.groupby("task", sort=True):
        envs = EpisodeBatch(ENV_IDS[task], batch)
        zero = np.zeros(envs.spec.act_dim, np.float32)
        try:
            for k in g.itertuples(index=False):
                n, solved = int(k.eval_episodes), 0
                for start in range(0, n, batch):
                    seeds = [eval_seed(int(k.seed), int(k.epoch), i, n) for i in range(start, min(n, start + batch))]
                    out = envs.rollout(lambda o, ag, gl: np.broadcast_to(zero, (len(o), zero.size)), seeds)
                    solved += int(out["success"].sum())
                rows.append((task, n, int(k.seed), int(k.epoch), n, solved))
        finally:
            envs.close()
        log(f"{task}: {len(g)} (seed, epoch) keys done")
    return pd.DataFrame(rows, columns=COLUMNS)


def merge(old: pd.DataFrame | None, new: pd.DataFrame) -> pd.DataFrame:
    """``new`` rows replace ``old`` rows of the same key."""
    both = new if old is None else pd.concat([old[COLUMNS], new[COLUMNS]]).drop_duplicates(KEY, keep="last")
    return both.sort_values(KEY).reset_index(drop=True)


def missing_keys(keys: pd.DataFrame, table: pd.DataFrame | None) -> pd.DataFrame:
    if table is None or table.empty:
        return keys
    m = keys.merge(table[KEY], on=KEY, how="left", indicator=True)
    return m[m["_merge"] == "left_only"][KEY].reset_index(drop=True)


def per_epoch(table: pd.DataFrame | None, task: str, eval_episodes: float, seeds, epochs) -> tuple[np.ndarray | None, str]:
    """(seeds x epochs) zero-action success on exactly these runs' eval episodes, and how it was got: "same"
    when the table holds every (seed, epoch), "pooled" (the task's rate over every episode the table holds
    at that eval-episode count, the same in every cell) when it holds some others, None when it holds none."""
    if table is None or not np.isfinite(eval_episodes):
        return None, "none"
    t = table[(table["task"] == task) & (table["eval_episodes"] == int(eval_episodes))]
    if not t.empty:
        piv = t.pivot_table(index="seed", columns="epoch", values="solved", aggfunc="sum") / int(eval_episodes)
        have = piv.reindex(index=list(seeds), columns=list(epochs))
        if have.notna().all().all():
            return have.to_numpy(float), "same"
    else:
        t = table[table["task"] == task]  # another eval-episode count: still the same start distribution
        if t.empty:
            return None, "none"
    rate = t["solved"].sum() / t["episodes"].sum()
    return np.full((len(seeds), len(epochs)), rate), "pooled"


def describe(table: pd.DataFrame | None, task: str) -> str:
    """How many episodes the table holds for a task, for the tables' notes."""
    if table is None:
        return "none"
    t = table[table["task"] == task]
    return f"{int(t['episodes'].sum())} episodes" if len(t) else "none"
