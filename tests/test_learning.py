"""A short learning check: TD3+HER solves FetchReach in a few reduced epochs."""

import pytest
from omegaconf import OmegaConf

from caher.config import Config
from caher.trainer import Trainer


def test_td3_her_learns_reach(tmp_path):
    cfg = OmegaConf.structured(Config(algo="td3_her"))
    cfg.task.name, cfg.task.env_id = "reach", "FetchReach-v4"
    cfg.train.epochs, cfg.train.episodes_per_epoch, cfg.train.eval_episodes = 5, 20, 10
    cfg.train.updates_per_cycle = 40  # 0.4 updates per env step: enough for Reach, and quick
    cfg.train.progress, cfg.mlflow.enabled = False, False
    tr = Trainer(OmegaConf.to_object(cfg), tmp_path)
    tr.run()
    curve = [m["eval/success_rate"] for m in tr.history]
    assert len(curve) == 5
    assert max(curve) >= 0.9, curve


@pytest.mark.fast
def test_thread_tuner_tries_each_option_then_uses_fastest_and_reprobes():
    from caher.trainer import ThreadTuner

    tu = ThreadTuner(2, probe_every=5)
    seen = []
    for _ in range(12):
        n = tu.choose()
        seen.append(n)
        tu.record(n, {1: 0.010, 2: 0.006}[n])
    assert seen[:2] == [1, 2]
    assert seen[2:] == [2, 2, 1, 2, 2, 2, 2, 1, 2, 2]  # probes the slower option every 5th cycle
    tu.record(2, 0.5)  # the other core got busy: 2 threads became slow
    tu.record(2, 0.5)
    assert tu.choose() == 1


def test_thread_count_does_not_change_results(tmp_path):
    """Auto thread tuning only changes speed: a run is identical with 1 fixed thread."""
    curves = []
    for threads in (1, 0):
        cfg = OmegaConf.structured(Config(algo="td3_her"))
        cfg.task.name, cfg.task.env_id = "reach", "FetchReach-v4"
        cfg.train.epochs, cfg.train.episodes_per_epoch, cfg.train.eval_episodes = 2, 6, 2
        cfg.train.updates_per_cycle, cfg.train.torch_threads = 10, threads
        cfg.train.progress, cfg.mlflow.enabled = False, False
        tr = Trainer(OmegaConf.to_object(cfg), tmp_path / str(threads))
        if threads == 0:
            tr.tuner.probe_every = 2  # switch often within this short run
        tr.run()
        curves.append([(m["train/critic_loss"], m["train/actor_loss"], m["eval/final_distance"]) for m in tr.history])
    assert curves[0] == curves[1]


@pytest.mark.fast
def test_success_rate_is_exact_for_thresholds():
    import numpy as np

    from caher.smoothing import ema
    from caher.schedule import action_jitter, rate

    flags = np.array([1] * 9 + [0], np.float32)
    assert float(np.mean(flags)) < 0.9 <= rate(flags) == 0.9
    np.testing.assert_allclose(ema([0.0, 1.0, 1.0], 0.9), [0.0, 0.1, 0.19])
    a = np.array([[[0.0], [1.0], [1.0]]])
    assert action_jitter(a) == 0.5
