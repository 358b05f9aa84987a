"""How fast this machine is, measured in a few seconds, so that a sweep's plan is not another CPU's.

A profile's ``epoch_s`` (seconds per epoch of one run) was measured on the CPU that its ``probe_ref`` names, beside
that machine's :func:`probe`: milliseconds per TD3 update (3x256 actor and twin critics, batch 256, Adam, at the
profile's precision, one torch thread) and per FetchPush-v4 env step. :func:`scale` turns the reference epoch time
into this machine's, weighting the update and env-step ratios by the share of an epoch each method spends in
updates (``update_share``, from the runs' ``time/update_s`` over ``wall_time_s``).
"""

from __future__ import annotations

import time


def _update_ms(n: int, bf16: bool) -> float:
    """Median ms of a bare TD3 step (critic and actor losses, Adam on both) at the paper's sizes."""
    import torch
    from torch import nn

    def net(i, o):
        return nn.Sequential(nn.Linear(i, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(),
                             nn.Linear(256, o))

    g = torch.Generator().manual_seed(0)
    obs, act = 28, 4  # FetchPush-v4: 25 observation + 3 goal dims, 4 action dims
    actor, q1, q2 = net(obs, act), net(obs + act, 1), net(obs + act, 1)
    opt_a, opt_c = torch.optim.Adam(actor.parameters(), 1e-3), torch.optim.Adam([*q1.parameters(), *q2.parameters()], 1e-3)
    s, a, y = torch.randn(256, obs, generator=g), torch.rand(256, act, generator=g) * 2 - 1, -torch.rand(256, 1, generator=g)
    cast = torch.autocast("cpu", dtype=torch.bfloat16) if bf16 else torch.autocast("cpu", enabled=False)
    times = []
    for i in range(n + 3):  # 3 warm-up steps
        t = time.perf_counter()
        with cast:
            sa = torch.cat([s, a], 1)
            lc = ((q1(sa).float() - y) ** 2).mean() + ((q2(sa).float() - y) ** 2).mean()
        opt_c.zero_grad()
        lc.backward()
        opt_c.step()
        with cast:
            la = -q1(torch.cat([s, torch.tanh(actor(s))], 1)).float().mean()
        opt_a.zero_grad()
        la.backward()
        opt_a.step()
        if i >= 3:
            times.append(time.perf_counter() - t)
    times.sort()
    return 1e3 * times[len(times) // 2]


def step_ms(n: int) -> float:
    """Mean ms of a FetchPush-v4 env step under random actions (resets included)."""
    import numpy as np

    from caher.envs import make_env

    env = make_env("FetchPush-v4")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    t = time.perf_counter()
    for _ in range(n):
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 4))
        if term or trunc:
            env.reset()
    ms = 1e3 * (time.perf_counter() - t) / n
    env.close()
    return ms


def probe(precision: str = "fp32", updates: int = 30, steps: int = 300) -> dict:
    """This machine's ms per TD3 update (one torch thread, ``precision``) and per env step, and its CPU."""
    import torch

    from caher.hardware import describe

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return {"update_ms": round(_update_ms(updates, precision == "bf16"), 3), "step_ms": round(step_ms(steps), 4),
                "cpu": describe()}
    finally:
        torch.set_num_threads(threads)


def scale(epoch_s: float, share: float, here: dict, ref: dict) -> float:
    """``epoch_s`` measured beside probe ``ref``, as this machine (probe ``here``) would take it."""
    return epoch_s * (share * here["update_ms"] / ref["update_ms"] + (1 - share) * here["step_ms"] / ref["step_ms"])


if __name__ == "__main__":
    import json

    print(json.dumps(probe()))
