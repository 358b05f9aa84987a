"""How fast this machine is, measured in a few seconds, so that a sweep's plan is not another CPU's.

A profile's ``epoch_s`` (seconds per epoch of one run) was measured on the CPU that its ``probe_ref`` names, beside
that machine's :func:`probe`: milliseconds per update of caher's own TD3 step (caher.agent.Agent.update of td3_caher:
3x256 actor and twin critics, batch 256, Adam, at the profile's precision, one torch thread) and per FetchPush-v4
env step. :func:`scale` turns the reference epoch time into this machine's, weighting the update and env-step ratios
by the share of an epoch each method spends in updates (``update_share``, from the runs' ``time/update_s`` over
``wall_time_s``).
"""

from __future__ import annotations

import time


def _update_ms(n: int, precision: str) -> float:
    """Median ms of one of caher's own TD3 updates (caher.agent.Agent.update) of the paper's method, td3_caher on
    FetchPush-v4 (3x256 actor and twin critics, batch 256, Adam): the agent built from its Config as
    caher.algos.OffPolicy builds it, fed a batch prepared once as OffPolicy.batches feeds it. Timed a
    ``policy_delay`` of updates at a time (the actor and targets step once among them): each time is the mean
    update of an epoch's cycles."""
    import torch

    from caher.algos import OffPolicy
    from caher.envs import EnvSpec, make_env
    from experiments.train import compose

    cfg = compose(["algo=td3_caher", "task=push", f"agent.precision={precision}"])
    env = make_env(cfg.task.env_id)
    spec = EnvSpec.of(env)
    env.close()
    agent = OffPolicy.make_agent(cfg, spec, torch.device("cpu"))
    g, bs = torch.Generator().manual_seed(0), cfg.agent.batch_size
    batch = agent.prepare({"obs": torch.randn(bs, spec.obs_dim, generator=g),
                           "goal": torch.randn(bs, spec.goal_dim, generator=g),
                           "next_obs": torch.randn(bs, spec.obs_dim, generator=g),
                           "action": torch.rand(bs, spec.act_dim, generator=g) * 2 - 1,
                           "reward": -torch.randint(0, 2, (bs,), generator=g).float()})
    k = cfg.agent.policy_delay if agent.td3 else 1
    times = []
    for i in range(max(1, n // k) + 2):  # 2 warm-up rounds
        t = time.perf_counter()
        for _ in range(k):
            agent.update(batch)
        if i >= 2:
            times.append((time.perf_counter() - t) / k)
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
        return {"update_ms": round(_update_ms(updates, precision), 3), "step_ms": round(step_ms(steps), 4),
                "cpu": describe()}
    finally:
        torch.set_num_threads(threads)


def scale(epoch_s: float, share: float, here: dict, ref: dict) -> float:
    """``epoch_s`` measured beside probe ``ref``, as this machine (probe ``here``) would take it."""
    return epoch_s * (share * here["update_ms"] / ref["update_ms"] + (1 - share) * here["step_ms"] / ref["step_ms"])


if __name__ == "__main__":
    import json

    print(json.dumps(probe()))
