"""A bare TD3 + HER + demo-mixing sketch, written apart from the core, to cross-check its learning.

    python benchmarks/bare_sketch.py epochs=3 demo=data/demos/push-low-2000-seed0.npz ndemo=1000

Nothing from ``caher`` but the env factory and the lock-step episode batch: its own buffers, HER,
normalisers, networks and update, one torch thread, one fresh batch per update. Options are
``key=value``: epochs, seed, env, demo (an .npz demo file), ndemo, nd (demo rows of the 256-row
batch), upc (updates per 2-episode cycle), tau, delay, l2 (action loss), bc (BC weight with
Q-filter), smooth (target noise), noise, re (random-action probability), neval.
"""

from __future__ import annotations

import copy
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from caher.envs import EpisodeBatch, make_env  # noqa: E402

DEFAULTS = dict(epochs=3, seed=0, env="FetchPush-v4", demo="data/demos/push-low-2000-seed0.npz", ndemo=1000, nd=128,
                upc=40, tau=0.05, delay=2, l2=1.0, bc=0.0, smooth=0.2, noise=0.2, re=0.3, neval=50)
T, GAMMA, BATCH = 50, 0.98, 256


def parse(argv):
    opts = dict(DEFAULTS)
    for a in argv:
        k, v = a.split("=", 1)
        if k not in opts:
            raise SystemExit(f"unknown option {k}; options: {', '.join(opts)}")
        opts[k] = type(DEFAULTS[k])(v)
    return opts


class Episodes:
    """Whole episodes; ``sample`` draws (episode, step), relabels 80 % with a future achieved goal."""

    def __init__(self, cap, od, gd, ad, rng, reward):
        self.o, self.ag = np.zeros((cap, T + 1, od), np.float32), np.zeros((cap, T + 1, gd), np.float32)
        self.g, self.a = np.zeros((cap, T, gd), np.float32), np.zeros((cap, T, ad), np.float32)
        self.n, self.cap, self.rng, self.reward = 0, cap, rng, reward

    def add(self, o, ag, g, a):
        i = np.arange(self.n, self.n + len(a)) % self.cap
        self.o[i], self.ag[i], self.g[i], self.a[i] = o, ag, g[:, :T], a
        self.n += len(a)

    def sample(self, m):
        e = self.rng.integers(0, min(self.n, self.cap), m)
        t = self.rng.integers(0, T, m)
        g = self.g[e, t].copy()
        her = self.rng.random(m) < 0.8
        future = np.minimum(t + 1 + (self.rng.random(m) * (T - t)).astype(int), T)
        g[her] = self.ag[e[her], future[her]]
        r = self.reward(self.ag[e, t + 1], g, None).astype(np.float32)
        return self.o[e, t], g, self.a[e, t], r, self.o[e, t + 1]


class RunningNorm:
    def __init__(self, d):
        self.s, self.ss, self.c = np.zeros(d), np.zeros(d), 0

    def update(self, x):
        x = x.reshape(-1, x.shape[-1])
        self.s, self.ss, self.c = self.s + x.sum(0), self.ss + (x ** 2).sum(0), self.c + len(x)
        self.mean = self.s / self.c
        self.std = np.sqrt(np.maximum(1e-4, self.ss / self.c - self.mean ** 2))

    def __call__(self, x):
        return np.clip((x - self.mean) / self.std, -5, 5).astype(np.float32)


def mlp(i, o):
    return nn.Sequential(nn.Linear(i, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(),
                         nn.Linear(256, o))


def main() -> None:
    c = parse(sys.argv[1:])
    torch.set_num_threads(1)
    rng = np.random.default_rng(c["seed"])
    torch.manual_seed(c["seed"])
    reward = make_env(c["env"], T).unwrapped.compute_reward
    z = np.load(c["demo"])
    demo_eps = {k: z[k][: c["ndemo"]] for k in ("observation", "achieved_goal", "desired_goal", "action")}
    od, gd, ad = demo_eps["observation"].shape[-1], demo_eps["desired_goal"].shape[-1], demo_eps["action"].shape[-1]
    demo = Episodes(len(demo_eps["action"]), od, gd, ad, rng, reward)
    demo.add(*demo_eps.values())
    agent = Episodes(2000, od, gd, ad, rng, reward)
    on, gn = RunningNorm(od), RunningNorm(gd)

    def update_norms(o, ag, g):
        on.update(o)
        gn.update(np.concatenate([g.reshape(-1, gd), ag.reshape(-1, gd)]))

    update_norms(demo_eps["observation"], demo_eps["achieved_goal"], demo_eps["desired_goal"])
    pi, q1, q2 = mlp(od + gd, ad), mlp(od + gd + ad, 1), mlp(od + gd + ad, 1)
    pi_t, q1_t, q2_t = (copy.deepcopy(m) for m in (pi, q1, q2))
    opt_pi = torch.optim.Adam(pi.parameters(), 1e-3)
    opt_q = torch.optim.Adam([*q1.parameters(), *q2.parameters()], 1e-3)

    def inp(o, g):
        return torch.as_tensor(np.concatenate([on(o), gn(g)], -1))

    def act(o, g, explore):
        with torch.no_grad():
            a = torch.tanh(pi(inp(o, g))).numpy()
        if explore:
            a = np.clip(a + c["noise"] * rng.standard_normal(a.shape), -1, 1)
            a = np.where(rng.random((len(a), 1)) < c["re"], rng.uniform(-1, 1, a.shape), a)
        return a

    nd, n_updates = c["nd"], 0

    def update():
        nonlocal n_updates
        d, g = demo.sample(nd), agent.sample(BATCH - nd)
        o, goal, a, r, o2 = (np.concatenate([x, y]) for x, y in zip(d, g))
        x, x2, a, r = inp(o, goal), inp(o2, goal), torch.as_tensor(a), torch.as_tensor(r)
        with torch.no_grad():
            a2 = torch.tanh(pi_t(x2))
            a2 = (a2 + (c["smooth"] * torch.randn_like(a2)).clamp(-0.5, 0.5)).clamp(-1, 1)
            xa2 = torch.cat([x2, a2], -1)
            y = (r + GAMMA * torch.min(q1_t(xa2), q2_t(xa2)).squeeze(-1)).clamp(-1 / (1 - GAMMA), 0)
        xa = torch.cat([x, a], -1)
        loss_q = ((q1(xa).squeeze(-1) - y) ** 2).mean() + ((q2(xa).squeeze(-1) - y) ** 2).mean()
        opt_q.zero_grad()
        loss_q.backward()
        opt_q.step()
        n_updates += 1
        if n_updates % c["delay"]:
            return
        p = torch.tanh(pi(x))
        loss_pi = -q1(torch.cat([x, p], -1)).mean() + c["l2"] * (p ** 2).mean()
        if c["bc"]:
            with torch.no_grad():
                keep = (q1(torch.cat([x[:nd], a[:nd]], -1)) > q1(torch.cat([x[:nd], p[:nd]], -1))).squeeze(-1).float()
            loss_pi = loss_pi + c["bc"] * (((p[:nd] - a[:nd]) ** 2).sum(-1) * keep).mean()
        opt_pi.zero_grad()
        loss_pi.backward()
        opt_pi.step()
        with torch.no_grad():
            for m, mt in ((pi, pi_t), (q1, q1_t), (q2, q2_t)):
                for w, wt in zip(m.parameters(), mt.parameters()):
                    wt.lerp_(w, c["tau"])

    train, evals = EpisodeBatch(c["env"], 2, T), EpisodeBatch(c["env"], 10, T)
    t0, episode = time.time(), 0
    for epoch in range(1, c["epochs"] + 1):
        for _ in range(50):
            b = train.rollout(lambda o, ag, g: act(o, g, True), [c["seed"] * 10 ** 6 + episode + i for i in range(2)])
            episode += 2
            agent.add(b["observation"], b["achieved_goal"], b["desired_goal"], b["action"])
            update_norms(b["observation"], b["achieved_goal"], b["desired_goal"])
            for _ in range(c["upc"]):
                update()
        succ = [evals.rollout(lambda o, ag, g: act(o, g, False), [10 ** 9 + epoch * 1000 + k * 10 + i for i in range(10)])["success"]
                for k in range(c["neval"] // 10)]
        print(f"epoch {epoch} eval {np.mean(np.concatenate(succ)):.2f} wall {time.time() - t0:.0f}s", flush=True)


if __name__ == "__main__":
    main()
