"""`make bench`: where the time goes, side by side on this machine.

(a) raw FetchPush-v4 env steps/s under random actions;
(b) the compute ceiling of one TD3 update of this size (bare PyTorch: plain nn.Linear nets, Adam,
    pre-made tensors, no sampling or normalisation) against ours (the full ``OffPolicy.train``:
    sampling with HER, normalisation, twin-critic update) per update;
(c) Stable-Baselines3 TD3 + HerReplayBuffer on the same env, nets, batch and update-to-data ratio
    (needs ``pip install -e .[bench]``; skipped otherwise);
(d) our end-to-end epoch (100 episodes, the default updates per cycle) wall time and its split,
    per collection mode and precision;
(e) seeds stacked in one process (``train.seeds_per_process=K``, benchmarks/bench_seeds.py): seed-updates/s
    for K = 1, 2, 4, 8 at fp32 and bf16 (cast once per step; and bf16 under autocast), against one seed per
    process, and one standard epoch of a ``SWEEP_K``-seed ``SWEEP_PRECISION`` job (the sweeps' default).
Each fast path of (b) is also switched off alone. Ends with one line of ratios per precision and one for
stacked seeds. Options: ``--quick`` for a short smoke run, ``--threads N``, ``--ks``, ``--no-seeds``.
"""

from __future__ import annotations

import argparse
import contextlib
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_common import CHUNK, UTD, default_precisions, env_steps_per_s, ours_epoch  # noqa: E402
from caher.envs import make_env  # noqa: E402

B, H, OBS, G, A = 256, 256, 25, 3, 4
# The sweeps' default way to run a cell's seeds (docs/stacked.md): all seeds of a quick-profile cell (3) in
# one process at the schema's precision; (e) times a standard epoch of such a job.
SWEEP_K, SWEEP_PRECISION = 3, "fp32"


def bare_update_ms(n: int, bf16: bool = False) -> float:
    """Plain PyTorch TD3 update: the same matmuls (3x256 actor, two 3x256 critics), nothing else;
    with ``bf16`` the whole step runs under bfloat16 autocast."""
    def net(i, o):
        return torch.nn.Sequential(torch.nn.Linear(i, H), torch.nn.ReLU(), torch.nn.Linear(H, H), torch.nn.ReLU(),
                                   torch.nn.Linear(H, H), torch.nn.ReLU(), torch.nn.Linear(H, o))
    actor, q1, q2 = net(OBS + G, A), net(OBS + G + A, 1), net(OBS + G + A, 1)
    at, q1t, q2t = net(OBS + G, A), net(OBS + G + A, 1), net(OBS + G + A, 1)
    oa = torch.optim.Adam(actor.parameters(), 1e-3)
    oc = torch.optim.Adam(list(q1.parameters()) + list(q2.parameters()), 1e-3)
    x, x2, a, r = torch.randn(B, OBS + G), torch.randn(B, OBS + G), torch.rand(B, A) * 2 - 1, -torch.ones(B, 1)

    def step(i):
        with torch.no_grad():
            a2 = (torch.tanh(at(x2)) + (0.2 * torch.randn(B, A)).clamp(-0.5, 0.5)).clamp(-1, 1)
            xa2 = torch.cat([x2, a2], 1)
            y = (r + 0.98 * torch.min(q1t(xa2), q2t(xa2))).clamp(-50, 0)
        xa = torch.cat([x, a], 1)
        loss = (q1(xa) - y).pow(2).mean() + (q2(xa) - y).pow(2).mean()
        oc.zero_grad()
        loss.backward()
        oc.step()
        if i % 2 == 0:
            pi = torch.tanh(actor(x))
            la = -q1(torch.cat([x, pi], 1)).mean() + (pi ** 2).mean()
            oa.zero_grad()
            la.backward()
            oa.step()
            with torch.no_grad():
                for m, t in ((actor, at), (q1, q1t), (q2, q2t)):
                    for p, pt in zip(m.parameters(), t.parameters()):
                        pt.mul_(0.95).add_(p, alpha=0.05)
    ctx = (lambda: torch.autocast("cpu", dtype=torch.bfloat16)) if bf16 else contextlib.nullcontext
    for i in range(20):
        with ctx():
            step(i)
    t = time.perf_counter()
    for i in range(n):
        with ctx():
            step(i)
    return (time.perf_counter() - t) / n * 1e3


class _SeparateCritics(torch.nn.Module):
    """Twin critics as two plain MLPs called one after the other (what batching replaces)."""

    def __init__(self, inp: int, n: int = 2):
        super().__init__()
        self.n = n
        self.nets = torch.nn.ModuleList(torch.nn.Sequential(
            torch.nn.Linear(inp, H), torch.nn.ReLU(), torch.nn.Linear(H, H), torch.nn.ReLU(),
            torch.nn.Linear(H, H), torch.nn.ReLU(), torch.nn.Linear(H, 1)) for _ in range(n))

    def forward(self, x, a):
        xa = torch.cat([x, a], -1)
        return torch.stack([net(xa).squeeze(-1) for net in self.nets])

    def q1(self, x, a):
        return self.nets[0](torch.cat([x, a], -1)).squeeze(-1)


FAST_PATHS = {
    "batched_critics": "both critics in one baddbmm module (off: two MLPs called in turn)",
    "chunked": "a cycle's batches drawn, moved and normalised in one call (off: one draw per update)",
    "fused_adam": "fused Adam (off: the plain per-tensor loop)",
    "foreach_polyak": "polyak as one foreach lerp (off: a Python loop over tensors)",
    "frozen_critic": "actor step skips critic weight gradients (off: computes them)",
}


def _disable(algo, what: str) -> None:
    """Switch one fast path of a built ``OffPolicy`` off (benchmark only)."""
    ag = algo.agent
    if what == "batched_critics":
        import copy

        ag.critic = _SeparateCritics(OBS + G + A)
        ag.critic_target = copy.deepcopy(ag.critic).requires_grad_(False)
        ag.critic_opt = torch.optim.Adam(ag.critic.parameters(), lr=ag.cfg.lr_critic, fused=True)
    elif what == "chunked":
        algo.chunked = False
    elif what == "fused_adam":
        ag.actor_opt = torch.optim.Adam(ag.actor.parameters(), lr=ag.cfg.lr_actor, foreach=False)
        ag.critic_opt = torch.optim.Adam(ag.critic.parameters(), lr=ag.cfg.lr_critic, foreach=False)
    elif what == "foreach_polyak":
        def soft_update():
            with torch.no_grad():
                for online, target in ((ag.actor, ag.actor_target), (ag.critic, ag.critic_target)):
                    for p, pt in zip(online.parameters(), target.parameters()):
                        pt.mul_(1 - ag.cfg.tau).add_(p, alpha=ag.cfg.tau)
        ag.soft_update = soft_update
    elif what == "frozen_critic":
        ag.critic.requires_grad_ = lambda flag=True: ag.critic
    else:
        raise ValueError(what)


_EPISODES: list = []


def _build_ours(precision: str = "fp32", disable: str | None = None):
    """An ``OffPolicy`` (td3_her) filled with the same 40 random-action FetchPush episodes."""
    from caher.algos import OffPolicy
    from caher.config import Config
    from caher.envs import EnvSpec, EpisodeBatch, reward_fn

    env_batch = EpisodeBatch("FetchPush-v4", 10)
    if not _EPISODES:
        rng = np.random.default_rng(0)
        for k in range(4):
            _EPISODES.append(env_batch.rollout(lambda o, ag, g: rng.uniform(-1, 1, (len(o), 4)), list(range(k * 10, k * 10 + 10))))
    cfg = Config(algo="td3_her")
    cfg.agent.precision = precision
    algo = OffPolicy(cfg, EnvSpec.of(env_batch.envs[0]), reward_fn(env_batch.envs[0]), torch.device("cpu"))
    env_batch.close()
    if disable:
        _disable(algo, disable)
    for ep in _EPISODES:
        algo.observe(ep)
    algo.train(CHUNK)  # warm-up
    return algo


def interleaved_ms(algos: dict, n: int, rounds: int = 5) -> dict:
    """Median ms per update of each algo's ``train``, measured in ``rounds`` interleaved slices so
    that the machine's drift (a noisy VM here) hits every variant alike."""
    per = max(1, n // rounds // CHUNK)
    times: dict = {k: [] for k in algos}
    for _ in range(rounds):
        for k, algo in algos.items():
            t = time.perf_counter()
            for _ in range(per):
                algo.train(CHUNK)
            times[k].append((time.perf_counter() - t) / (per * CHUNK) * 1e3)
    return {k: float(np.median(v)) for k, v in times.items()}


def sb3(steps: int, updates: int):
    """SB3 TD3 + HER: (updates/s of model.train, timesteps/s of learn at our update-to-data ratio)."""
    try:
        from stable_baselines3 import TD3, HerReplayBuffer
        from stable_baselines3.common.noise import NormalActionNoise
    except ImportError:
        return None
    env = make_env("FetchPush-v4")
    model = TD3("MultiInputPolicy", env, learning_rate=1e-3, buffer_size=100_000, batch_size=B, gamma=0.98, tau=0.05,
                policy_kwargs=dict(net_arch=[H, H, H]), replay_buffer_class=HerReplayBuffer,
                replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
                action_noise=NormalActionNoise(np.zeros(4), 0.2 * np.ones(4)),
                # gradient_steps per train_freq steps = our updates per env step
                learning_starts=1000, train_freq=(UTD.denominator, "step"), gradient_steps=UTD.numerator,
                device="cpu", verbose=0, seed=0)
    model.learn(total_timesteps=1000)  # fill the buffer
    t = time.perf_counter()
    model.train(gradient_steps=updates, batch_size=B)
    ups = updates / (time.perf_counter() - t)
    t = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    tps = steps / (time.perf_counter() - t)
    return ups, tps


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="short run")
    ap.add_argument("--smoke", action="store_true", help="seconds: every section once at toy sizes, SB3 skipped (tests)")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch thread counts to compare")
    ap.add_argument("--precision", nargs="+", default=default_precisions(),
                    help="agent.precision values to compare (default: fp32, and bf16 where this CPU has bf16 units)")
    ap.add_argument("--epochs-only", action="store_true", help="only (d), the end-to-end epochs")
    ap.add_argument("--ks", type=int, nargs="+", default=[1, 2, 4, 8], help="(e): seeds per process to time")
    ap.add_argument("--no-seeds", action="store_true", help="skip (e), stacked seeds")
    a = ap.parse_args()
    q = a.quick or a.smoke
    if a.smoke:
        a.threads, a.ks = a.threads[:1], [1, 2]
    import mujoco

    print(f"# caher bench {time.strftime('%Y-%m-%d')}  {platform.machine()}, {__import__('os').cpu_count()} cores  "
          f"torch {torch.__version__}  mujoco {mujoco.__version__}  python {platform.python_version()}")
    sps = env_steps_per_s(50 if a.smoke else 500 if q else 5000)
    print(f"(a) env      FetchPush-v4 random actions: {sps:8.0f} steps/s")
    n = 10 if a.smoke else 100 if q else 1000
    bare: dict = {}
    ours: dict = {}
    sb3_res = {}
    for th in [] if a.epochs_only else a.threads:
        torch.set_num_threads(th)
        print(f"--- {th} torch thread(s)")
        for prec in a.precision:
            bare[th, prec] = bare_update_ms(n, bf16=prec == "bf16")
            print(f"(b) ceiling  bare PyTorch TD3 update, {prec}: {1e3 / bare[th, prec]:8.1f} updates/s ({bare[th, prec]:.2f} ms)")
        # ours in every precision and with each fast path off, interleaved (median of 5 slices)
        variants = {("ours", p): _build_ours(p) for p in dict.fromkeys(["fp32", *a.precision])}
        variants.update({("without", fp): _build_ours("fp32", fp) for fp in FAST_PATHS})
        ms = interleaved_ms(variants, 2 * n)
        for prec in dict.fromkeys(["fp32", *a.precision]):
            ours[th, prec] = ms["ours", prec]
            print(f"    ours     OffPolicy.train per update, {prec}: {1e3 / ours[th, prec]:8.1f} updates/s "
                  f"({ours[th, prec]:.2f} ms, incl. sampling+HER)")
        for fp in FAST_PATHS:
            m = ms["without", fp]
            print(f"    fp32 without {fp:<15} {1e3 / m:8.1f} updates/s ({m:.2f} ms, {m / ours[th, 'fp32']:.2f}x; {FAST_PATHS[fp]})")
        s = None if a.smoke else sb3(1000 if q else 5000, 100 if q else 1000)
        sb3_res[th] = s
        if s:
            print(f"(c) SB3      TD3+HerReplayBuffer train, fp32: {s[0]:8.1f} updates/s;  learn at {float(UTD):.2g} update(s) per env step: {s[1]:.0f} timesteps/s")
        else:
            print("(c) SB3      not installed (pip install -e .[bench])")
    torch.set_num_threads(1)
    eps = 2 if a.smoke else 10 if q else 100
    epochs = {}
    modes = [("inline", "fp32")] if a.smoke else [("inline", "fp32"), ("async", "fp32"), ("process", "fp32")]
    for vec, prec in modes + [("process", p) for p in a.precision if p != "fp32"]:
        m = ours_epoch(eps, vec, prec)
        epochs[vec, prec] = m["epoch_wall_s"]
        split = {k.split("/")[1]: m[k] for k in m if k.startswith("time/")}
        print(f"(d) epoch    {eps} episodes, {int(m['updates'])} updates, {vec} envs, {prec}, auto threads: {m['epoch_wall_s']:.1f}s  "
              + "  ".join(f"{k} {v:.1f}s" for k, v in split.items()))
    have_sb3 = bool(sb3_res) and all(sb3_res.values())
    if a.epochs_only:
        return
    for prec in a.precision:
        ours_ms = min(v for (th, p), v in ours.items() if p == prec)
        bare_ms = min(v for (th, p), v in bare.items() if p == prec)
        ratios = [f"ours/ceiling {bare_ms / ours_ms:.2f}"]
        if have_sb3:
            sb3_ups = max(r[0] for r in sb3_res.values())
            sb3_epoch = eps * 50 / max(r[1] for r in sb3_res.values())
            ep = epochs.get(("process", prec))
            ratios = [f"ours/SB3 updates/s {(1e3 / ours_ms) / sb3_ups:.2f}"] + (
                [f"ours/SB3 epoch time {ep / sb3_epoch:.2f}"] if ep else []) + ratios
        print(f"ratios, ours {prec} vs SB3 fp32 (best thread count for each side): " + ", ".join(ratios))
    if not a.no_seeds:
        seeds_section(a, q, sb3_res if have_sb3 else None, eps, smoke=a.smoke)


def seeds_section(a, q: bool, sb3_res: dict | None, eps: int, smoke: bool = False) -> None:
    """(e): the seeds column (seed-updates/s per K and precision, per thread count), a standard epoch of the
    sweeps' default K-seed job, and the ratio line against one seed per process and SB3."""
    from bench_seeds import seed_update_ms, table

    variants = [v for v in ("fp32", "bf16", "bf16 autocast") if v.split()[0] in a.precision]
    ms: dict = {}
    for th in a.threads:
        got = seed_update_ms(a.ks, variants, th, 20 if smoke else 200 if q else 1000, rounds=1 if smoke else 5)
        print(f"(e) seeds    {th} torch thread(s), seed-updates/s (ms per seed-update) by seeds per process K:")
        print("\n".join("             " + row for row in table(got, a.ks, variants)), flush=True)
        ms.update({(v, k, th): x for (v, k), x in got.items()})
    m = ours_epoch(eps, "process", SWEEP_PRECISION, seeds=SWEEP_K)
    split = {k.split("/")[1]: m[k] for k in m if k.startswith("time/")}
    per_seed = m["epoch_wall_s"] / SWEEP_K
    print(f"(e) epoch    {eps} episodes per seed, K={SWEEP_K} {SWEEP_PRECISION} job, process envs, auto threads: "
          f"{m['epoch_wall_s']:.1f}s = {per_seed:.1f}s per seed  " + "  ".join(f"{k} {v:.1f}s" for k, v in split.items()))
    parts = []
    for prec in variants[:2]:
        best = min(((v, k, th) for (v, k, th) in ms if v == prec), key=ms.__getitem__)
        one = min(x for (v, k, th), x in ms.items() if v == f"one seed {prec}")
        ups = 1e3 / ms[best]
        part = f"{prec} best K={best[1]} ({best[2]} thr) {ups:.1f} seed-updates/s = {one / ms[best]:.2f}x one seed per " \
               "process"
        if prec != "fp32":
            fp32_one = min(x for (v, k, th), x in ms.items() if v == "one seed fp32")
            part += f" at {prec} ({fp32_one / ms[best]:.2f}x at fp32)"
        if sb3_res:
            part += f", {ups / max(r[0] for r in sb3_res.values()):.2f}x SB3"
        parts.append(part)
    if sb3_res:
        sb3_epoch = eps * 50 / max(r[1] for r in sb3_res.values())
        parts.append(f"epoch per seed (K={SWEEP_K} {SWEEP_PRECISION}) {per_seed:.1f}s = {per_seed / sb3_epoch:.2f}x SB3's "
                     f"{sb3_epoch:.1f}s")
    print("ratios, stacked seeds: " + "; ".join(parts))


if __name__ == "__main__":
    main()
