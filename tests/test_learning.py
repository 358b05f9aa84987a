"""A short learning check: TD3+HER solves FetchReach in a few reduced epochs."""

import time

from omegaconf import OmegaConf

from caher.config import Config
from caher.trainer import Trainer


def test_td3_her_learns_reach(tmp_path):
    cfg = OmegaConf.structured(Config(algo="td3_her"))
    cfg.task.name, cfg.task.env_id = "reach", "FetchReach-v4"
    cfg.train.epochs, cfg.train.episodes_per_epoch, cfg.train.eval_episodes = 5, 20, 10
    cfg.train.progress, cfg.mlflow.enabled = False, False
    t0 = time.perf_counter()
    tr = Trainer(OmegaConf.to_object(cfg), tmp_path)
    tr.run()
    curve = [m["eval/success_rate"] for m in tr.history]
    assert len(curve) == 5
    assert max(curve) >= 0.9, curve
    assert time.perf_counter() - t0 < 120
