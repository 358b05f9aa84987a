"""Collection backends: the Gymnasium vector envs give exactly the in-process lock-step arrays."""

import numpy as np
import pytest

from caher.envs import EpisodeBatch, VectorEpisodeBatch, episode_batch, resolve_vector_mode


def scripted(actions):
    """A policy that replays ``actions[t, :k]`` and so ignores its inputs."""
    step = [0]

    def act(o, ag, g):
        a = actions[step[0], : len(o)]
        step[0] += 1
        return a

    return act


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_rollout_equals_inline_rollout(mode):
    acts = np.random.default_rng(0).uniform(-1, 1, (50, 3, 4)).astype(np.float32)
    ref = EpisodeBatch("FetchPush-v4", 2).rollout(scripted(acts), [11, 12], record=True)
    venv = VectorEpisodeBatch("FetchPush-v4", 3, mode=mode)
    try:
        got = venv.rollout(scripted(acts), [11, 12], record=True)  # one spare env, dropped
        assert set(got) == set(ref)
        for k in ref:
            assert got[k].shape == ref[k].shape, k
            np.testing.assert_array_equal(got[k], ref[k], err_msg=k)
        assert np.abs(got["object_velp"]).max() > 0  # the random arm does move the block
        again = venv.rollout(scripted(acts), [11, 12])  # a second rollout resets cleanly
        np.testing.assert_array_equal(again["observation"], ref["observation"])
    finally:
        venv.close()


def test_vector_mode_resolution_and_bad_mode():
    assert resolve_vector_mode("auto", 1) == "inline"
    assert resolve_vector_mode("sync", 4) == "sync"
    with pytest.raises(ValueError, match="train.vector_env"):
        episode_batch("FetchPush-v4", 2, mode="threads")


def test_collection_backend_does_not_change_a_run(tmp_path):
    """inline lock step and the async vector env (train + eval) give the same run."""
    from omegaconf import OmegaConf

    from caher.config import Config
    from caher.trainer import Trainer

    curves = []
    for mode in ("inline", "async"):
        cfg = OmegaConf.structured(Config(algo="td3_her"))
        cfg.train.epochs, cfg.train.episodes_per_epoch, cfg.train.eval_episodes = 2, 4, 3
        cfg.train.updates_per_cycle, cfg.train.torch_threads, cfg.train.vector_env = 5, 1, mode
        cfg.train.progress, cfg.mlflow.enabled = False, False
        tr = Trainer(OmegaConf.to_object(cfg), tmp_path / mode)
        assert tr.vector_mode == mode
        tr.run()
        curves.append([(m["train/critic_loss"], m["eval/final_distance"], m["eval/action_jitter"]) for m in tr.history])
    assert curves[0] == curves[1]
