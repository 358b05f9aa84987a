"""Seeds stacked in one process (``train.seeds_per_process=K``, caher/stacked.py): cost per seed-update and
per seed-epoch against one seed per process.

    python benchmarks/bench_seeds.py                        # K = 1 2 4 8, fp32 / bf16 / bf16 autocast, 1 and 2 threads
    python benchmarks/bench_seeds.py --quick --ks 1 2       # a smoke run
    python benchmarks/bench_seeds.py --epoch 4 bf16         # also one standard epoch of a K=4 bf16 job

(a) ms per seed-update: ``SeedStack.train`` of K seeds (td3_her, each seed's replay filled with the same 40
    random-action FetchPush-v4 episodes, as bench_core's "ours"), a cycle of ``train.updates_per_cycle``
    updates timed as the trainer calls it, divided by K; "one seed" is ``OffPolicy.train`` of one seed in
    its own process (today's path, K = 1 unstacked). bf16 = the stacked default (hidden weights cast to
    bfloat16 once per step, target copies refreshed after each polyak step); "bf16 autocast" = the hidden
    layers under autocast as the single-seed networks (each weight cast at each use). All variants are
    timed round-robin in slices (median), so that the machine's drift hits them alike.
(b) one standard epoch (100 episodes, the default updates per cycle, 10 eval episodes) of a K-seed job
    with worker-process collection and automatic threads: wall time, and that divided by K.
``--sb3`` adds Stable-Baselines3's TD3 + HerReplayBuffer ``train()`` (same nets, batch, lr) to (a)'s round-robin,
so that it meets the same load, and (with ``--epoch``) times its ``learn()`` of one epoch's 5000 steps at our
update-to-data ratio right after ours.
bench_core.py (``make bench``) prints both as its seeds column and ratio line.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_common import CHUNK, UTD, default_precisions, ours_epoch  # noqa: E402  (ours_epoch: one seed or a K-seed job)
VARIANTS = {"fp32": ("fp32", "cast"), "bf16": ("bf16", "cast"), "bf16 autocast": ("bf16", "autocast")}
_EPISODES: list = []


def _episodes():
    from caher.envs import EpisodeBatch

    b = EpisodeBatch("FetchPush-v4", 10)
    if not _EPISODES:
        rng = np.random.default_rng(0)
        for k in range(4):
            _EPISODES.append(b.rollout(lambda o, ag, g: rng.uniform(-1, 1, (len(o), 4)), list(range(k * 10, k * 10 + 10))))
    return b


def _algos(k: int, precision: str):
    from caher.algos import OffPolicy
    from caher.config import Config
    from caher.envs import EnvSpec, reward_fn

    b = _episodes()
    spec, rf = EnvSpec.of(b.envs[0]), reward_fn(b.envs[0])
    b.close()
    out = []
    for s in range(k):
        cfg = Config(algo="td3_her", seed=s)
        cfg.agent.precision = precision
        a = OffPolicy(cfg, spec, rf, torch.device("cpu"))
        for ep in _EPISODES:
            a.observe(ep)
        out.append(a)
    return out


def build(k: int, variant: str):
    """A warmed-up ``SeedStack`` of ``k`` seeds (``variant`` a key of VARIANTS), or ``OffPolicy`` for "one seed"."""
    from caher.stacked import SeedStack, StackedAgent

    if variant.startswith("one seed"):
        algo = _algos(1, "bf16" if "bf16" in variant else "fp32")[0]
    else:
        precision, mode = VARIANTS[variant]
        algo = SeedStack(_algos(k, precision), bf16_mode=mode)
        if k == 1:  # a stack of one trains its algorithm alone ("one seed"); its stacked networks, measured
            algo.agent = StackedAgent([a.agent for a in algo.algos], mode)
    algo.train(CHUNK)
    return algo


class SB3Train:
    """Stable-Baselines3 TD3 + HerReplayBuffer on FetchPush-v4 (bench_core.py's settings), its buffer filled by
    1000 steps; ``train(n)`` = ``model.train(gradient_steps=n)``, the part comparable to an update."""

    def __init__(self):
        from stable_baselines3 import TD3, HerReplayBuffer
        from stable_baselines3.common.noise import NormalActionNoise

        from caher.envs import make_env

        self.steps_per_train = UTD
        self.model = TD3("MultiInputPolicy", make_env("FetchPush-v4"), learning_rate=1e-3, buffer_size=100_000, batch_size=256,
                         gamma=0.98, tau=0.05, policy_kwargs=dict(net_arch=[256, 256, 256]), replay_buffer_class=HerReplayBuffer,
                         replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
                         action_noise=NormalActionNoise(np.zeros(4), 0.2 * np.ones(4)), learning_starts=1000,
                         train_freq=(UTD.denominator, "step"), gradient_steps=UTD.numerator, device="cpu", verbose=0, seed=0)
        self.model.learn(total_timesteps=1000)

    def train(self, n: int) -> None:
        self.model.train(gradient_steps=n, batch_size=256)

    def epoch_s(self, steps: int) -> float:
        t = time.perf_counter()
        self.model.learn(total_timesteps=steps, reset_num_timesteps=False)
        return time.perf_counter() - t


def seed_update_ms(ks, variants, threads: int, n: int, rounds: int = 5, sb3: bool = False) -> dict:
    """{(variant, K): median ms per seed-update} at ``threads`` torch threads; "one seed fp32"/"one seed bf16"
    are the unstacked single-seed update (K = 1), ("SB3", 1) SB3's ``train()`` per update."""
    torch.set_num_threads(threads)
    algos = {("one seed " + p, 1): build(1, "one seed " + p) for p in dict.fromkeys(VARIANTS[v][0] for v in variants)}
    if sb3:
        algos["SB3", 1] = SB3Train()
    algos.update({(v, k): build(k, v) for v in variants for k in ks})
    times: dict = {key: [] for key in algos}
    for _ in range(rounds):
        for (v, k), algo in algos.items():
            per = max(1, n // rounds // CHUNK // k)  # about n seed-updates per variant
            t = time.perf_counter()
            for _ in range(per):
                algo.train(CHUNK)
            times[v, k].append((time.perf_counter() - t) / (per * CHUNK * k) * 1e3)
    return {key: float(np.median(v)) for key, v in times.items()}


def table(ms: dict, ks, variants) -> list[str]:
    rows = [f"{'K':>3}  " + "  ".join(f"{v:>22}" for v in variants)]
    for k in ks:
        rows.append(f"{k:>3}  " + "  ".join(f"{1e3 / ms[v, k]:8.1f}/s ({ms[v, k]:5.2f} ms)" for v in variants))
    one = [key for key in ms if key[0].startswith("one seed")]
    rows.append("one seed per process (unstacked, today's path): " + ", ".join(
        f"{v[len('one seed '):]} {1e3 / ms[v, 1]:.1f}/s ({ms[v, 1]:.2f} ms)" for v, _ in one))
    if ("SB3", 1) in ms:
        rows.append(f"SB3 TD3 + HerReplayBuffer train(), fp32, same round-robin: {1e3 / ms['SB3', 1]:.1f}/s "
                    f"({ms['SB3', 1]:.2f} ms)")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--ks", type=int, nargs="+", default=[1, 2, 4, 8])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--variants", nargs="+", choices=list(VARIANTS),
                    default=[v for v in VARIANTS if VARIANTS[v][0] in default_precisions()],
                    help="default: fp32, and the bf16 variants where this CPU has bf16 units")
    ap.add_argument("--epoch", nargs=2, metavar=("K", "PRECISION"), help="also one standard epoch of a K-seed job")
    ap.add_argument("--sb3", action="store_true", help="SB3's train() in the round-robin (and its epoch with --epoch)")
    ap.add_argument("--rounds", type=int, default=5, help="round-robin slices (each at least one cycle per variant)")
    a = ap.parse_args()
    n = 200 if a.quick else 2000
    for th in a.threads:
        ms = seed_update_ms(a.ks, a.variants, th, n, a.rounds, sb3=a.sb3)
        print(f"--- {th} torch thread(s): seed-updates/s (ms per seed-update)")
        print("\n".join(table(ms, a.ks, a.variants)), flush=True)
        for prec in [v for v in ("fp32", "bf16") if v in a.variants]:
            best = min((key for key in ms if key[0] == prec), key=ms.__getitem__)
            line = (f"ratios {prec}, {th} thread(s): best K={best[1]} {1e3 / ms[best]:.1f} seed-updates/s = "
                    f"{ms['one seed ' + prec, 1] / ms[best]:.2f}x one seed per process at {prec}, "
                    f"{ms['one seed fp32', 1] / ms[best]:.2f}x at fp32")
            if a.sb3:
                line += f", {ms['SB3', 1] / ms[best]:.2f}x SB3"
            print(line)
    if a.epoch:
        k, prec = int(a.epoch[0]), a.epoch[1]
        m = ours_epoch(10 if a.quick else 100, precision=prec, seeds=k)
        split = {key.split("/")[1]: m[key] for key in m if key.startswith("time/")}
        print(f"epoch of a K={k} {prec} job: {m['epoch_wall_s']:.1f}s, {m['epoch_wall_s'] / k:.1f}s per seed  "
              + "  ".join(f"{key} {v:.1f}s" for key, v in split.items()), flush=True)
        if a.sb3:
            eps = 10 if a.quick else 100
            s = SB3Train().epoch_s(eps * 50)
            print(f"SB3 learn() of one epoch ({eps * 50} steps at our update-to-data ratio): {s:.1f}s; "
                  f"ours per seed / SB3 = {m['epoch_wall_s'] / k / s:.2f}")


if __name__ == "__main__":
    main()
