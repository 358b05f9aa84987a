"""A peer for ``algo=ddpg_her``: Stable-Baselines3's DDPG + ``HerReplayBuffer`` on the same budget and evaluation.

    python benchmarks/bench_sb3_her.py --epochs 20 --seeds 0 1 2 --out sb3_her.csv
    python benchmarks/bench_sb3_her.py --epochs 20 --updates-per-cycle 100 --out sb3_her_100.csv

Needs the ``bench`` extra (``pip install -e .[bench]``: stable-baselines3). Where caher's ``ddpg_her`` stays at chance on a task and
this peer learns it on the same budget, the defect is ours; where both stay at chance, it is DDPG+HER with one
worker (the HER code's Push results, Plappert et al. 2018, used 19 MPI workers).

What it runs, as the HER code (openai/baselines ``her/experiment/config.py`` DEFAULT_PARAMS) sets it where SB3
allows: actor and critic 3 x 256 ReLU (tanh actor output), Adam lr 1e-3 for both, batch 256, gamma 0.98,
polyak 0.95 (SB3 ``tau`` 0.05), buffer 1e6 (``--buffer-size``; caher's presets use 1e5), HER ``future`` with
k = 4 (80 % relabelled), Gaussian action noise sigma 0.2 (``NormalActionNoise``; the HER code's noise_eps),
2 episodes per cycle (``train_freq=(2, "episode")``) followed by ``--updates-per-cycle`` gradient steps (40,
the HER code's n_batches; 100 is caher's default budget), observations and goals normalised by running mean
and std, clipped to +-5 (SB3 ``VecNormalize``; ``epsilon`` 1e-4 so the std is at least 0.01, as the HER
code's normaliser eps), time-limit ends bootstrapped (SB3 handles the truncation; the HER code has no
terminal either).

Where SB3 differs from the HER code, and so this peer does too (part of what it shows):
  target nets      SB3 moves them (polyak) after EVERY gradient step; the HER code once per cycle, after
                   its n_batches updates (caher's ``agent.target_update: cycle``)
  exploration      no random_eps (the HER code's 30 % uniform random actions); instead the first
                   ``--learning-starts`` steps (1000) are uniform random and no update runs before them
  action_l2        no penalty on the actor's mean(pi^2) (HER code 1.0)
  clip_return      TD targets not clipped to [-1/(1-gamma), 0]
  normaliser       stats from every collected observation, goals included, as they are stepped; the HER
                   code feeds them from HER-relabelled samples of each new episode
  HER sampling     a fixed 80 % of each batch relabelled, future goals from t (inclusive) on; the HER code
                   relabels each sample with probability 0.8 and draws future goals after t
  workers          one process, one env (the HER code's published curves: 19 MPI workers x 2 envs)

Evaluation and accounting follow caher's trainer: an epoch is ``--episodes-per-epoch`` (100) training episodes
of 50 steps, then ``--eval-episodes`` (20) deterministic episodes (no noise), each reset with caher's
``eval_seed(seed, epoch, i, n)``; success is ``info['is_success']`` at the last step. Each epoch appends one
row to ``--out`` in caher's tidy-CSV columns where they overlap (``caher-report``'s ``read_csv`` loads it):
run_id, algo (``sb3_ddpg_her``), task (``push``), seed, epoch (from 1), success, train_success, env_steps,
episodes, updates, wall_time_s (training + eval, cumulative), cpu (as caher records it), episodes_per_epoch,
eval_episodes, epochs_planned, seeds_per_process, and ``hparams`` (the settings above as JSON).

Restarts: a seed whose ``--epochs`` rows are all in ``--out`` with the same settings is skipped. A seed cut
off part way is run again from epoch 1 and its earlier rows are dropped: saving the model and a 1e6-step
HER buffer every epoch would cost more than it saves, and SB3 without its buffer would not resume the
same run.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from caher.envs import TASKS, make_env  # noqa: E402
from caher.hardware import describe  # noqa: E402  (the caher.cpu tag's text: the tidy CSV's cpu column)
from caher.schedule import eval_seed  # noqa: E402  (the trainer's eval episodes: the same goals)

ALGO = "sb3_ddpg_her"
EPISODES_PER_CYCLE = 2  # HER code rollout_batch_size
COLUMNS = ["run_id", "algo", "task", "seed", "epoch", "success", "train_success", "env_steps", "episodes",
           "updates", "wall_time_s", "cpu", "episodes_per_epoch", "eval_episodes", "epochs_planned",
           "seeds_per_process", "hparams"]


def hparams(a: argparse.Namespace) -> dict:
    import stable_baselines3

    return {"sb3": stable_baselines3.__version__, "env_id": TASKS[a.task], "net_arch": [256, 256, 256],
            "activation": "relu", "learning_rate": 1e-3, "batch_size": 256, "gamma": 0.98, "tau": 0.05,
            "buffer_size": a.buffer_size, "her": "future", "n_sampled_goal": 4, "action_noise_sigma": 0.2,
            "train_freq_episodes": EPISODES_PER_CYCLE, "gradient_steps": a.updates_per_cycle,
            "target_update": "every gradient step", "learning_starts": a.learning_starts,
            "normalize": "VecNormalize obs clip 5 eps 1e-4" if a.normalize else "none",
            "episodes_per_epoch": a.episodes_per_epoch, "eval_episodes": a.eval_episodes}


def run_id(seed: int, hp: dict) -> str:
    h = hashlib.sha1(json.dumps(hp, sort_keys=True).encode()).hexdigest()[:8]
    return f"{ALGO}-{h}-s{seed}"


def read_rows(path: Path) -> list[dict]:
    if not path.is_file() or path.stat().st_size == 0:
        return []
    with path.open(newline="") as f:
        r = csv.DictReader(f)
        if r.fieldnames != COLUMNS:
            raise SystemExit(f"error: {path} has other columns than this script writes: pass a new --out")
        return list(r)


def write_rows(path: Path, rows: list[dict], append: bool) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    new = not append or not path.is_file() or path.stat().st_size == 0
    with path.open("a" if append else "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        if new:
            w.writeheader()
        w.writerows(rows)


def evaluate(model, vecnorm, env, seed: int, epoch: int, n: int) -> float:
    """Mean final-step ``is_success`` over ``n`` deterministic episodes (caher.trainer.Trainer.evaluate)."""
    wins = []
    for i in range(n):
        obs, info = env.reset(seed=eval_seed(seed, epoch, i, n))
        done = False
        while not done:
            o = vecnorm.normalize_obs(obs) if vecnorm is not None else obs
            action, _ = model.predict(o, deterministic=True)
            obs, _, term, trunc, info = env.step(action)
            done = term or trunc
        wins.append(float(info["is_success"]))
    return float(np.mean(wins))


def run_seed(a: argparse.Namespace, seed: int, hp: dict, cpu: str) -> None:
    import torch
    from stable_baselines3 import DDPG, HerReplayBuffer
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    env_id = TASKS[a.task]
    venv = DummyVecEnv([lambda: make_env(env_id)])
    vecnorm = None
    if a.normalize:
        venv = vecnorm = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=5.0, epsilon=1e-4, gamma=0.98)
    eval_env = make_env(env_id)
    act_dim = venv.action_space.shape[0]
    model = DDPG(
        "MultiInputPolicy", venv, learning_rate=1e-3, buffer_size=a.buffer_size, learning_starts=a.learning_starts,
        batch_size=256, tau=0.05, gamma=0.98, train_freq=(EPISODES_PER_CYCLE, "episode"),
        gradient_steps=a.updates_per_cycle,
        action_noise=NormalActionNoise(np.zeros(act_dim), 0.2 * np.ones(act_dim)),
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        policy_kwargs={"net_arch": {"pi": [256, 256, 256], "qf": [256, 256, 256]}, "activation_fn": torch.nn.ReLU},
        seed=seed, device="cpu", verbose=0)
    rid, horizon = run_id(seed, hp), eval_env.spec.max_episode_steps
    steps_per_epoch, wall = a.episodes_per_epoch * horizon, 0.0
    for epoch in range(1, a.epochs + 1):
        t = time.perf_counter()
        model.learn(total_timesteps=steps_per_epoch, reset_num_timesteps=False, log_interval=None)
        # SB3 keeps the final is_success of the last 100 episodes: this epoch's, when it has <= 100
        recent = list(model.ep_success_buffer)[-a.episodes_per_epoch:]
        success = evaluate(model, vecnorm, eval_env, seed, epoch, a.eval_episodes)
        wall += time.perf_counter() - t
        row = {"run_id": rid, "algo": ALGO, "task": a.task, "seed": seed, "epoch": epoch, "success": success,
               "train_success": float(np.mean(recent)) if recent else "", "env_steps": model.num_timesteps,
               "episodes": model._episode_num, "updates": model._n_updates, "wall_time_s": round(wall, 3),
               "cpu": cpu, "episodes_per_epoch": a.episodes_per_epoch, "eval_episodes": a.eval_episodes,
               "epochs_planned": a.epochs, "seeds_per_process": 1, "hparams": json.dumps(hp, sort_keys=True)}
        write_rows(a.out, [row], append=True)
        print(f"seed {seed} epoch {epoch}/{a.epochs}  eval {success:.2f}  train {row['train_success']}  "
              f"steps {row['env_steps']}  updates {row['updates']}  {wall:.0f}s", flush=True)
    venv.close()
    eval_env.close()


def parse(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="push", choices=sorted(TASKS))
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--out", type=Path, default=Path("sb3_ddpg_her.csv"))
    ap.add_argument("--updates-per-cycle", type=int, default=40, help="gradient steps per 2-episode cycle "
                    "(40: HER code n_batches; 100: caher's default)")
    ap.add_argument("--eval-episodes", type=int, default=20)
    ap.add_argument("--episodes-per-epoch", type=int, default=100, help="training episodes per epoch (a multiple "
                    "of 2; fewer only for a smoke run)")
    ap.add_argument("--buffer-size", type=int, default=1_000_000, help="HER code 1e6; caher's presets 1e5")
    ap.add_argument("--learning-starts", type=int, default=1000, help="uniform random steps before the first update")
    ap.add_argument("--no-normalize", dest="normalize", action="store_false", help="skip VecNormalize")
    ap.add_argument("--threads", type=int, default=1, help="torch.set_num_threads")
    a = ap.parse_args(argv)
    for name in ("epochs", "updates_per_cycle", "eval_episodes", "episodes_per_epoch", "buffer_size", "threads"):
        if getattr(a, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be at least 1")
    if a.episodes_per_epoch % EPISODES_PER_CYCLE:
        ap.error(f"--episodes-per-epoch must be a multiple of {EPISODES_PER_CYCLE} (episodes per cycle)")
    if a.learning_starts < 0:
        ap.error("--learning-starts must be 0 or more")
    return a


def main(argv=None) -> None:
    a = parse(argv)
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        raise SystemExit("error: stable-baselines3 is not installed: pip install -e .[peer]") from None
    import torch

    torch.set_num_threads(a.threads)
    hp, cpu = hparams(a), describe()
    rows = read_rows(a.out)
    for seed in a.seeds:
        rid = run_id(seed, hp)
        done = {int(r["epoch"]) for r in rows if r["run_id"] == rid}
        if done >= set(range(1, a.epochs + 1)):
            print(f"seed {seed}: {a.epochs} epochs already in {a.out}, skipped")
            continue
        if done:
            print(f"seed {seed}: {len(done)} epochs in {a.out} without the rest; run again from epoch 1")
            rows = [r for r in rows if r["run_id"] != rid]
            write_rows(a.out, rows, append=False)
        run_seed(a, seed, hp, cpu)


if __name__ == "__main__":
    main()
