"""Goal-env factory, a lock-step batch of episodes, and the same on Gymnasium's vector envs.

Only the env's own vectorised ``compute_reward`` is used as reward (sparse 0/-1 at 5 cm).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import partial

import gymnasium as gym
import numpy as np

TASKS = {
    "push": "FetchPush-v4",
    "pick_and_place": "FetchPickAndPlace-v4",
    "reach": "FetchReach-v4",
    "slide": "FetchSlide-v4",
}


def _register() -> None:
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)


def make_env(env_id: str, max_episode_steps: int | None = None) -> gym.Env:
    """Build a gymnasium-robotics goal env by id (e.g. ``FetchPush-v4``)."""
    _register()
    try:
        spec = gym.spec(env_id)
    except gym.error.Error as e:
        raise ValueError(
            f"unknown env id {env_id!r}: use task=push|pick_and_place|reach or a gymnasium-robotics "
            f"goal env id such as task.env_id=FetchPush-v4 ({e})"
        ) from None
    kwargs = {}
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = max_episode_steps
    env = gym.make(spec, **kwargs)
    if not isinstance(env.observation_space, gym.spaces.Dict) or "desired_goal" not in env.observation_space.spaces:
        raise ValueError(f"{env_id} is not a goal env (needs observation/achieved_goal/desired_goal)")
    return env


@dataclass(frozen=True)
class EnvSpec:
    """Shapes and the reward function of a goal env, enough to build buffers and networks."""

    env_id: str
    obs_dim: int
    goal_dim: int
    act_dim: int
    horizon: int

    @staticmethod
    def of(env: gym.Env) -> "EnvSpec":
        sp = env.observation_space.spaces
        return EnvSpec(
            env_id=env.spec.id,
            obs_dim=sp["observation"].shape[0],
            goal_dim=sp["desired_goal"].shape[0],
            act_dim=env.action_space.shape[0],
            horizon=env.spec.max_episode_steps,
        )


def reward_fn(env: gym.Env):
    """The env's vectorised ``compute_reward(achieved, desired, info)`` as ``f(ag, g) -> r``."""
    compute = env.unwrapped.compute_reward

    def f(achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        return np.asarray(compute(achieved, desired, None), dtype=np.float32)

    return f


def success_fn(env: gym.Env):
    """1.0 where the goal is reached, from the same reward (0 means success in Fetch)."""
    r = reward_fn(env)
    return lambda ag, g: (r(ag, g) == 0.0).astype(np.float32)


def episode_arrays(spec: EnvSpec, seeds, record: bool = False) -> dict[str, np.ndarray]:
    """Zeroed arrays for one episode per seed, in the layout ``EpisodeBatch.rollout`` returns."""
    k, T = len(seeds), spec.horizon
    out = {
        "observation": np.zeros((k, T + 1, spec.obs_dim), np.float32),
        "achieved_goal": np.zeros((k, T + 1, spec.goal_dim), np.float32),
        "desired_goal": np.zeros((k, T + 1, spec.goal_dim), np.float32),
        "action": np.zeros((k, T, spec.act_dim), np.float32),
        "success": np.zeros(k, np.float32),
        "seed": np.asarray(seeds, np.int64),
    }
    if record:
        out["object_pos"] = np.zeros((k, T + 1, 3), np.float32)
        out["object_velp"] = np.zeros((k, T + 1, 3), np.float32)
    return out


class EpisodeBatch:
    """``n`` envs stepped in lock step for whole fixed-length episodes.

    Fetch envs only truncate at the time limit, so every episode has exactly ``horizon`` steps; one
    batched policy call serves all ``n`` envs per step.
    """

    def __init__(self, env_id: str, n: int, max_episode_steps: int | None = None):
        self.envs = [make_env(env_id, max_episode_steps) for _ in range(n)]
        self.spec = EnvSpec.of(self.envs[0])
        self.n = n

    def rollout(self, act, seeds: list[int], record: bool = False) -> dict[str, np.ndarray]:
        """Run one episode per env. ``act(obs, ag, g) -> actions`` takes (k, dim) arrays.

        ``seeds`` (length <= n) seeds each env's reset. Returns arrays shaped (k, T+1, .) for
        ``observation``, ``achieved_goal``, ``desired_goal`` and (k, T, act_dim) for ``action``,
        plus ``success`` (k,) from the final step's ``info['is_success']`` and ``seed`` (k,).
        With ``record``, ``object_pos``/``object_velp`` (k, T+1, 3) from the simulator are added.
        """
        k = len(seeds)
        envs = self.envs[:k]
        T = self.spec.horizon
        out = episode_arrays(self.spec, seeds, record)
        for i, (env, seed) in enumerate(zip(envs, seeds)):
            o, _ = env.reset(seed=int(seed))
            self._store(out, i, 0, o, env, record)
        for t in range(T):
            a = np.asarray(act(out["observation"][:, t], out["achieved_goal"][:, t], out["desired_goal"][:, t]))
            out["action"][:, t] = a
            for i, env in enumerate(envs):
                o, _, _, _, info = env.step(a[i])
                self._store(out, i, t + 1, o, env, record)
                if t == T - 1:
                    out["success"][i] = float(info.get("is_success", 0.0))
        return out

    @staticmethod
    def _store(out, i, t, o, env, record):
        out["observation"][i, t] = o["observation"]
        out["achieved_goal"][i, t] = o["achieved_goal"]
        out["desired_goal"][i, t] = o["desired_goal"]
        if record:
            pos, velp = object_state(env)
            out["object_pos"][i, t] = pos
            out["object_velp"][i, t] = velp

    def close(self) -> None:
        for e in self.envs:
            e.close()


class ObjectStateInfo(gym.Wrapper):
    """Adds ``object_pos``/``object_velp`` (see :func:`object_state`) to every info dict, so that
    they cross a vector env's process boundary."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return obs, self._add(info)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        return obs, r, term, trunc, self._add(info)

    def _add(self, info):
        info = dict(info)
        info["object_pos"], info["object_velp"] = object_state(self.env)
        return info


def _make_recording_env(env_id: str, max_episode_steps: int | None) -> gym.Env:
    return ObjectStateInfo(make_env(env_id, max_episode_steps))


VECTOR_MODES = ("auto", "inline", "process", "sync", "async")


class VectorEpisodeBatch:
    """:class:`EpisodeBatch` on the Gymnasium vector API: ``async`` steps each env in its own
    process (``AsyncVectorEnv``, shared memory), ``sync`` in this one (``SyncVectorEnv``).

    Same ``rollout`` contract and, for the same seeds and actions, the same arrays as
    ``EpisodeBatch`` (MuJoCo is deterministic); autoreset is off because every rollout resets.
    """

    def __init__(self, env_id: str, n: int, max_episode_steps: int | None = None, mode: str = "async"):
        fns = [partial(_make_recording_env, env_id, max_episode_steps) for _ in range(n)]
        from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv

        if mode == "async":
            self.venv = AsyncVectorEnv(fns, autoreset_mode=AutoresetMode.DISABLED, context="fork")
        elif mode == "sync":
            self.venv = SyncVectorEnv(fns, autoreset_mode=AutoresetMode.DISABLED)
        else:
            raise ValueError(f"vector mode {mode!r} is unknown: use async or sync")
        probe = make_env(env_id, max_episode_steps)
        self.spec = EnvSpec.of(probe)
        probe.close()
        self.n, self.mode = n, mode

    def rollout(self, act, seeds: list[int], record: bool = False) -> dict[str, np.ndarray]:
        """As :meth:`EpisodeBatch.rollout`. With fewer seeds than envs, the spare envs run an
        episode too (seeded after the last seed) and their results are dropped."""
        k = len(seeds)
        if not 0 < k <= self.n:
            raise ValueError(f"{k} seeds for a batch of {self.n} envs")
        all_seeds = [int(x) for x in seeds] + [int(seeds[-1]) + 1 + j for j in range(self.n - k)]
        T = self.spec.horizon
        out = episode_arrays(self.spec, all_seeds, record)
        o, info = self.venv.reset(seed=all_seeds)
        self._store(out, 0, o, info, record)
        for t in range(T):
            a = np.asarray(act(out["observation"][:, t], out["achieved_goal"][:, t], out["desired_goal"][:, t]), np.float32)
            out["action"][:, t] = a
            o, _, _, _, info = self.venv.step(a)
            self._store(out, t + 1, o, info, record)
        out["success"][:] = np.asarray(info["is_success"], np.float32)
        return {key: v[:k] for key, v in out.items()}

    @staticmethod
    def _store(out, t, o, info, record):
        out["observation"][:, t] = o["observation"]
        out["achieved_goal"][:, t] = o["achieved_goal"]
        out["desired_goal"][:, t] = o["desired_goal"]
        if record:
            out["object_pos"][:, t] = info["object_pos"]
            out["object_velp"][:, t] = info["object_velp"]

    def close(self) -> None:
        self.venv.close()


def resolve_vector_mode(mode: str, n: int, episode_policy: bool = True) -> str:
    """``auto`` -> ``process`` (whole episodes in worker processes, see :mod:`caher.collect`) when
    the algorithm can hand over its policy and there are several envs and cores, else ``inline``."""
    if mode not in VECTOR_MODES:
        raise ValueError(f"train.vector_env={mode!r} is unknown: use one of {', '.join(VECTOR_MODES)}")
    if mode == "process" and not episode_policy:
        raise ValueError("train.vector_env=process needs an algorithm with a deterministic actor (not gail): "
                         "use train.vector_env=inline, sync or async")
    if mode == "auto":
        return "process" if episode_policy and n > 1 and (os.cpu_count() or 1) > 1 else "inline"
    return mode


def episode_batch(env_id: str, n: int, max_episode_steps: int | None = None, mode: str = "inline"):
    """``n`` envs stepped by a per-step policy: in-process lock step (``inline``) or a Gymnasium
    vector env (``sync``/``async``). Whole-episode workers are :class:`caher.collect.ProcessEpisodeBatch`."""
    mode = resolve_vector_mode(mode, n, episode_policy=False)
    if mode == "inline":
        return EpisodeBatch(env_id, n, max_episode_steps)
    return VectorEpisodeBatch(env_id, n, max_episode_steps, mode)


def object_state(env: gym.Env) -> tuple[np.ndarray, np.ndarray]:
    """The object's world position and linear velocity (m/s) from the MuJoCo state."""
    u = env.unwrapped
    try:
        pos = u._utils.get_site_xpos(u.model, u.data, "object0")
        velp = u._utils.get_site_xvelp(u.model, u.data, "object0")
    except Exception:  # tasks without an object (Reach): use the gripper
        pos = u._utils.get_site_xpos(u.model, u.data, "robot0:grip")
        velp = u._utils.get_site_xvelp(u.model, u.data, "robot0:grip")
    return np.asarray(pos, np.float32), np.asarray(velp, np.float32)
