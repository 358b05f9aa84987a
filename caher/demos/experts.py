"""Scripted, batched expert controllers for the Fetch tasks, with a quality knob.

Every expert acts from the observation only (``obs[0:3]`` gripper position, ``obs[3:6]`` object
position, ``obs[6:9]`` object relative to the gripper, ``obs[9:11]`` finger widths; the goal is
``desired_goal``). It is *batched*: ``expert(obs, ag, g)`` takes ``(k, dim)`` arrays and keeps one
phase state per env, so :meth:`caher.envs.EpisodeBatch.rollout` can run many envs in lock step.
Call :meth:`Expert.reset` with one :class:`numpy.random.Generator` per env before each batch of
episodes; an episode's behaviour then depends only on its own generator (and its env), not on which
other episodes share the batch.

Controllers (P-control on position error, gain ``gain``, actions clipped to [-1, 1]):

* **PickAndPlace**: above the object with the gripper open -> descend -> close -> carry the object
  to the goal -> hold. If the object slips out of the hand it re-approaches.
* **Push** (fingers blocked): go (raised) to a point behind the object, opposite the goal direction
  -> descend to table height -> push through towards the goal -> hold. If the gripper drifts off
  the object-goal line it lifts and re-approaches.
* **Reach**: move the gripper to the goal and hold.

Quality (:class:`ExpertParams`). Imperfection looks like an imperfect human/teleoperated demo, never
like truncated data:

* ``noise``: Gaussian noise on the xyz action every step;
* ``pause_prob`` / ``pause_len``: hesitations - the arm stops for a few steps (gripper held);
* ``flaw_prob``: per-episode probability of one *flawed attempt*, its kind drawn uniformly from
  ``flaws``:

  - ``offset`` (Push, Reach): a wrong approach - the push line (or reach target) is offset sideways
    by ``offset`` metres and the operator does not correct it;
  - ``short`` (Push): stops pushing ``short`` metres before the goal;
  - ``miss`` (PickAndPlace): a sloppy grasp, closing ``offset`` metres off the object's centre,
    then carrying on without checking the grasp;
  - ``drop`` (PickAndPlace): early release, opening the hand after a random fraction
    ``drop_frac`` of the way to the goal.

The named presets in :data:`PRESETS` are calibrated: ``flaw_prob`` was tuned so that the success
rate measured over the standard 2000-episode sets (``seed=0``) lands on the target rates of the
paper's demo data (see the table's comments).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

# Indices into the Fetch observation vector.
GRIP, OBJ, REL, FINGERS = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 11)

FLAW_KINDS = {
    "push": ("offset", "short"),
    "pick_and_place": ("miss", "drop"),
    "reach": ("offset",),
}


@dataclass(frozen=True)
class ExpertParams:
    """Quality knob of a scripted expert (see the module docstring)."""

    gain: float = 10.0  # P gain on position error (action units per metre)
    noise: float = 0.0  # std of Gaussian noise added to the xyz action every step
    pause_prob: float = 0.0  # per-step probability of starting a hesitation
    pause_len: tuple[int, int] = (2, 5)  # hesitation length in steps, inclusive range
    flaw_prob: float = 0.0  # per-episode probability of a flawed attempt
    flaws: tuple[str, ...] = ()  # kinds of flaw to draw from (uniformly)
    offset: tuple[float, float] = (0.02, 0.04)  # metres, for 'offset' and 'miss'
    short: tuple[float, float] = (0.06, 0.12)  # metres before the goal, for 'short'
    drop_frac: tuple[float, float] = (0.2, 0.8)  # fraction of the carry, for 'drop'

    def to_dict(self) -> dict:
        """JSON-native form (lists, not tuples) for dataset metadata."""
        d = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


# Named presets, one row per (task, quality). ``flaw_prob`` is the calibrated knob: an episode is
# flawed when its first draw is below it, so raising it only adds flawed episodes and the success
# rate is monotone in it; everything else was fixed first. Both qualities carry the same action
# noise (0.1): the closed-loop experts correct it, and demos that try more actions teach the
# critic more (README, Demonstrations). Rates measured over the standard 2000-episode sets (seed
# 0; mujoco 3.11.0, gymnasium-robotics 1.4.2), target in brackets; "flawed" and "clean" are the
# same 2000 episodes with flaw_prob forced to 1 and 0. One 2000-episode set takes 95-120 s on one
# CPU core.
PRESETS: dict[tuple[str, str], ExpertParams] = {
    # 0.9960 (0.996) with no flawed episodes: the action noise alone fails 0.4 %. Hesitations are
    # left out because with them even clean episodes reach only 0.983.
    ("push", "high"): ExpertParams(noise=0.1, flaw_prob=0.0, flaws=FLAW_KINDS["push"]),
    # 0.5880 (0.587); flawed 0.315, clean 0.983.
    ("push", "low"): ExpertParams(noise=0.1, pause_prob=0.03, flaw_prob=0.58, flaws=FLAW_KINDS["push"]),
    # 0.9850 (0.985); the same noise and hesitations as low, fewer flawed episodes.
    ("pick_and_place", "high"): ExpertParams(
        noise=0.1, pause_prob=0.03, flaw_prob=0.011, flaws=FLAW_KINDS["pick_and_place"],
        offset=(0.03, 0.05), drop_frac=(0.1, 0.7),
    ),
    # 0.5285 (0.529); flawed 0.257, clean 0.997.
    ("pick_and_place", "low"): ExpertParams(
        noise=0.1, pause_prob=0.03, flaw_prob=0.62, flaws=FLAW_KINDS["pick_and_place"],
        offset=(0.03, 0.05), drop_frac=(0.1, 0.7),
    ),
    # Reach is not calibrated strictly: 1.00 and 0.53 over 200 episodes.
    ("reach", "high"): ExpertParams(noise=0.02, flaws=FLAW_KINDS["reach"]),
    ("reach", "low"): ExpertParams(
        noise=0.1, pause_prob=0.03, flaw_prob=0.45, flaws=FLAW_KINDS["reach"], offset=(0.06, 0.1)
    ),
}

# Success rates of the paper's demonstration sets that the presets are calibrated to.
TARGET_SUCCESS: dict[tuple[str, str], float] = {
    ("push", "high"): 0.996,
    ("push", "low"): 0.587,
    ("pick_and_place", "high"): 0.985,
    ("pick_and_place", "low"): 0.529,
}

ENV_TASK = {
    "FetchPush": "push",
    "FetchPickAndPlace": "pick_and_place",
    "FetchReach": "reach",
}


def task_of(env_id_or_task: str) -> str:
    """The task alias (``push``/``pick_and_place``/``reach``) of a task alias or Fetch env id."""
    if env_id_or_task in FLAW_KINDS:
        return env_id_or_task
    base = env_id_or_task.split("-v")[0]
    base = base.removesuffix("Dense")
    if base in ENV_TASK:
        return ENV_TASK[base]
    raise ValueError(
        f"no scripted expert for {env_id_or_task!r}: use task=push|pick_and_place|reach "
        f"(or FetchPush-v4, FetchPickAndPlace-v4, FetchReach-v4)"
    )


def preset(task: str, quality: str) -> ExpertParams:
    """The named preset ``quality`` (``high``/``low``) for ``task`` (alias or env id)."""
    t = task_of(task)
    q = getattr(quality, "value", quality)
    if (t, q) not in PRESETS:
        raise ValueError(f"unknown demo quality {quality!r}: use quality=high|low")
    return PRESETS[(t, q)]


class Expert:
    """Base class: per-env state, noise, hesitations. Subclasses implement :meth:`_act`."""

    name = "expert"
    task = ""  # key of FLAW_KINDS

    def __init__(self, params: ExpertParams | None = None):
        self.p = params or ExpertParams()
        bad = set(self.p.flaws) - set(FLAW_KINDS[self.task])
        if bad:
            raise ValueError(f"{self.name}: unknown flaw kinds {sorted(bad)}; valid: {FLAW_KINDS[self.task]}")
        self.k = 0

    def reset(self, rngs: Sequence[np.random.Generator] | np.random.Generator, k: int | None = None) -> None:
        """Start new episodes: one generator per env (or one generator spawned into ``k``)."""
        if isinstance(rngs, np.random.Generator):
            if k is None:
                raise ValueError("reset(rng, k): give k when passing a single Generator")
            rngs = rngs.spawn(k)
        self.rngs = list(rngs)
        self.k = k = len(self.rngs)
        self.t = 0
        self.phase = np.zeros(k, np.int64)
        self.pause = np.zeros(k, np.int64)
        self.grip_cmd = np.ones(k)  # last gripper command, kept during hesitations
        # Per-episode flaw: '' (none) or a kind, with its magnitude drawn once per episode.
        self.flaw = np.array([""] * k, dtype=object)
        self.mag = np.zeros(k)
        self.dir = np.zeros((k, 2))  # unit vector (random direction / side) for offsets
        for i, r in enumerate(self.rngs):
            u = r.random(4)
            if self.p.flaws and u[0] < self.p.flaw_prob:
                kind = self.p.flaws[min(int(u[1] * len(self.p.flaws)), len(self.p.flaws) - 1)]
                self.flaw[i] = kind
                lo, hi = {"offset": self.p.offset, "miss": self.p.offset, "short": self.p.short,
                          "drop": self.p.drop_frac}[kind]
                self.mag[i] = lo + (hi - lo) * u[2]
            ang = 2 * np.pi * u[3]
            self.dir[i] = np.cos(ang), np.sin(ang)
        self._reset_task()

    def _reset_task(self) -> None:
        pass

    def __call__(self, obs: np.ndarray, ag: np.ndarray, g: np.ndarray) -> np.ndarray:
        obs, g = np.asarray(obs, np.float64), np.asarray(g, np.float64)
        if obs.ndim != 2 or len(obs) != self.k:
            raise ValueError(f"{self.name}: expected ({self.k}, obs_dim) observations after reset(), got {obs.shape}")
        a = self._act(obs, g)
        # Per-env randomness: a fixed number of draws per step from each env's own generator.
        noise = np.stack([r.standard_normal(3) for r in self.rngs])
        unif = np.stack([r.random(2) for r in self.rngs])
        a[:, :3] += self.p.noise * noise
        start = (self.pause == 0) & (unif[:, 0] < self.p.pause_prob)
        lo, hi = self.p.pause_len
        self.pause[start] = lo + np.minimum((unif[start, 1] * (hi - lo + 1)).astype(np.int64), hi - lo)
        paused = self.pause > 0
        a[paused, :3] = 0.0
        a[paused, 3] = self.grip_cmd[paused]
        self.pause[paused] -= 1
        self.grip_cmd = a[:, 3].copy()
        self.t += 1
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def _act(self, obs: np.ndarray, g: np.ndarray) -> np.ndarray:
        raise NotImplementedError


def _unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-6, v / np.maximum(n, 1e-12), fallback)


def _cap(v: np.ndarray, vmax: float) -> np.ndarray:
    """Scale rows of ``v`` down to norm ``vmax`` at most."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v * np.minimum(1.0, vmax / np.maximum(n, 1e-12))


class ReachExpert(Expert):
    name = "fetch_reach_scripted_v1"
    task = "reach"

    def _act(self, obs, g):
        target = g.copy()
        off = self.flaw == "offset"
        target[off, :2] += self.dir[off] * self.mag[off, None]
        a = np.zeros((self.k, 4))
        a[:, :3] = self.p.gain * (target - obs[:, GRIP])
        return a


class PickAndPlaceExpert(Expert):
    """Approach -> descend -> grasp -> carry -> hold; re-approaches if the object slips."""

    name = "fetch_pick_and_place_scripted_v1"
    task = "pick_and_place"
    APPROACH, DESCEND, GRASP, CARRY = 0, 1, 2, 3
    above = 0.04  # approach height above the object centre
    close_steps = 3  # steps with the gripper closing before lifting

    def _reset_task(self):
        self.closing = np.zeros(self.k, np.int64)
        self.start_dist = np.full(self.k, np.nan)
        self.dropped = np.zeros(self.k, bool)
        self.hold_off = np.zeros((self.k, 3))  # hand minus grasp point when the hand closed
        self.release = np.zeros((self.k, 3))  # where an early release retracts to

    def _act(self, obs, g):
        k, p = self.k, self.p
        grip, obj = obs[:, GRIP], obs[:, OBJ]
        a = np.zeros((k, 4))
        # Grasp point: the object centre, or off-centre for a sloppy ('miss') grasp.
        miss = self.flaw == "miss"
        grasp = obj.copy()
        grasp[miss, :2] += self.dir[miss] * self.mag[miss, None]
        ph = self.phase

        # Transitions.
        xy_err = np.linalg.norm(grasp[:, :2] - grip[:, :2], axis=1)
        at = np.linalg.norm(grasp - grip, axis=1)
        go = (ph == self.APPROACH) & (xy_err < 0.01)
        ph[go] = self.DESCEND
        back = (ph == self.DESCEND) & (xy_err > 0.02)  # object moved: approach again
        ph[back] = self.APPROACH
        go = (ph == self.DESCEND) & (at < 0.01)
        ph[go] = self.GRASP
        self.closing[go] = 0
        go = (ph == self.GRASP) & (self.closing >= self.close_steps)
        ph[go] = self.CARRY
        self.start_dist[go] = np.linalg.norm(g[go] - obj[go], axis=1)
        self.hold_off[go] = grip[go] - grasp[go]
        # Slipped out of the hand: a careful expert re-approaches; a sloppy grasp just carries on.
        lost = (ph == self.CARRY) & (np.linalg.norm(obj - grip, axis=1) > 0.03) & ~miss & ~self.dropped
        ph[lost] = self.APPROACH

        m = ph == self.APPROACH
        tgt = grasp + np.array([0.0, 0.0, self.above])
        # Descend straight down only once above the object; otherwise keep the approach height.
        a[m, :3] = p.gain * (tgt[m] - grip[m])
        a[m, 3] = 1.0
        m = ph == self.DESCEND
        a[m, :3] = p.gain * (grasp[m] - grip[m])
        a[m, 3] = 1.0
        m = ph == self.GRASP
        a[m, :3] = p.gain * (grasp[m] - grip[m])
        a[m, 3] = -1.0
        self.closing[m] += 1
        m = ph == self.CARRY
        held = np.linalg.norm(obj - grip, axis=1) < 0.03
        # Move the object to the goal while it is in the hand; a sloppy operator who is not
        # holding it moves the hand to where the object should have been.
        hand_to = np.where(held[:, None], g - (obj - grip), g + self.hold_off)
        a[m, :3] = p.gain * (hand_to[m] - grip[m])
        a[m, 3] = -1.0
        # Early release: open the hand after a fraction of the way to the goal, then retract.
        frac_left = np.linalg.norm(g - obj, axis=1) / np.maximum(self.start_dist, 1e-6)
        new = m & (self.flaw == "drop") & ~self.dropped & (1.0 - frac_left >= self.mag)
        self.dropped |= new
        self.release[new] = grip[new] + np.array([0.0, 0.0, 0.08])
        d = self.dropped
        a[d, :3] = p.gain * (self.release[d] - grip[d])
        a[d, 3] = 1.0
        return a


class PushExpert(Expert):
    """Behind the object (raised) -> down to table height -> push through -> hold."""

    name = "fetch_push_scripted_v1"
    task = "push"
    GO_BEHIND, DESCEND, PUSH = 0, 1, 2
    behind = 0.08  # gripper distance behind the object centre when lining up
    contact = 0.04  # gripper distance behind the object centre while pushing
    raise_h = 0.08  # height above the object centre while moving round it
    done_tol = 0.01  # stop pushing this close to the goal
    push_speed = 0.6  # cap on the xy action while pushing (the object slides if pushed faster)

    def _reset_task(self):
        self.u = np.zeros((self.k, 2))

    def _act(self, obs, g):
        k, p = self.k, self.p
        grip, obj = obs[:, GRIP], obs[:, OBJ]
        a = np.zeros((k, 4))
        d = g[:, :2] - obj[:, :2]
        dist = np.linalg.norm(d, axis=1)
        prev_ok = np.linalg.norm(self.u, axis=1, keepdims=True) > 0
        u = _unit(d, np.where(prev_ok, self.u, np.array([1.0, 0.0])))
        self.u = u
        perp = np.stack([-u[:, 1], u[:, 0]], axis=1)
        side = np.sign(self.dir[:, :1]) + (self.dir[:, :1] == 0)
        lat = np.where(self.flaw == "offset", self.mag, 0.0)[:, None] * side
        line0 = obj[:, :2] + perp * lat  # the (possibly offset) point the pusher lines up on
        rel = grip[:, :2] - line0
        along = np.sum(rel * u, axis=1)  # negative: behind the object
        across = np.sum(rel * perp, axis=1)
        stop = np.where(self.flaw == "short", self.mag, self.done_tol)
        z_push = obj[:, 2] - 0.005
        z_safe = obj[:, 2] + self.raise_h
        ph = self.phase

        behind_xy = line0 - u * self.behind
        err_b = np.linalg.norm(behind_xy - grip[:, :2], axis=1)
        go = (ph == self.GO_BEHIND) & (err_b < 0.015)
        ph[go] = self.DESCEND
        go = (ph == self.DESCEND) & (np.abs(grip[:, 2] - z_push) < 0.01)
        ph[go] = self.PUSH
        back = (ph != self.GO_BEHIND) & ((np.abs(across) > 0.02) | (along > -0.02)) & (dist > stop)
        ph[back] = self.GO_BEHIND

        m = ph == self.GO_BEHIND
        # Raise first if not yet behind the object (don't sweep through it), then move round.
        low_ok = along < -0.03
        z_t = np.where(low_ok & (np.abs(across) < 0.03), z_push, z_safe)
        tgt = np.concatenate([behind_xy, z_t[:, None]], axis=1)
        a[m, :3] = p.gain * (tgt[m] - grip[m])
        high = m & (grip[:, 2] < z_safe - 0.01) & ~low_ok
        a[high, :2] = 0.0  # lift before moving sideways
        m = ph == self.DESCEND
        tgt = np.concatenate([behind_xy, z_push[:, None]], axis=1)
        a[m, :3] = p.gain * (tgt[m] - grip[m])
        m = ph == self.PUSH
        push_to = g[:, :2] + perp * lat - u * self.contact  # hand position when the object is at goal
        a[m, :2] = p.gain * (push_to[m] - grip[m, :2]) - p.gain * across[m, None] * perp[m]
        a[m, :2] = _cap(a[m, :2], self.push_speed)
        a[m, 2] = p.gain * (z_push[m] - grip[m, 2])
        done = m & (dist < stop)
        a[done, :3] = 0.0
        return a


EXPERTS = {"push": PushExpert, "pick_and_place": PickAndPlaceExpert, "reach": ReachExpert}


def make_expert(env_id_or_task: str, quality: str | ExpertParams = "high") -> Expert:
    """A scripted expert for a task alias or Fetch env id, with a named preset or explicit params."""
    t = task_of(env_id_or_task)
    params = quality if isinstance(quality, ExpertParams) else preset(t, quality)
    return EXPERTS[t](params)


__all__ = [
    "PRESETS",
    "TARGET_SUCCESS",
    "Expert",
    "ExpertParams",
    "PickAndPlaceExpert",
    "PushExpert",
    "ReachExpert",
    "make_expert",
    "preset",
    "task_of",
]
