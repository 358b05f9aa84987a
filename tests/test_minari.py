"""Demo sets as Minari datasets: ``caher-demos export-minari`` and ``demos.path`` naming a Minari dataset."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("minari")
pytest.importorskip("h5py")

from caher.config import Config  # noqa: E402
from caher.demos.cli import main as cli_main  # noqa: E402
from caher.demos.dataset import DemoDataError, save  # noqa: E402
from caher.envs import EnvSpec  # noqa: E402
from caher.trainer import load_demos  # noqa: E402

PUSH = EnvSpec("FetchPush-v4", 25, 3, 4, 50)
N, T = 3, 50
DATASET_ID = "caher/fetch-push-high-3-seed7-v0"


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory):
    """A tiny synthetic Push demo file: 3 episodes, episodes 0 and 2 end on their goal (success)."""
    rng = np.random.default_rng(0)
    eps = {
        "observation": rng.normal(size=(N, T + 1, 25)).astype(np.float32),
        "achieved_goal": rng.uniform(1.0, 1.5, size=(N, T + 1, 3)).astype(np.float32),
        "desired_goal": np.repeat(rng.uniform(1.0, 1.5, size=(N, 1, 3)), T + 1, axis=1).astype(np.float32),
        "action": rng.uniform(-1, 1, size=(N, T, 4)).astype(np.float32),
        "success": np.array([1, 0, 1], np.float32),
        "seed": np.array([1_007_000_021, 1_007_000_022, 1_007_000_023], np.int64),
        "flaw": np.array(["", "offset", ""], dtype="<U8"),
    }
    for i in (0, 2):  # the last 5 achieved goals on the goal: reward 0 at the last 4 steps
        eps["achieved_goal"][i, -5:] = eps["desired_goal"][i, -5:]
    meta = {"format_version": 1, "task": "push", "env_id": "FetchPush-v4", "env_version": "v4", "obs_dim": 25,
            "goal_dim": 3, "act_dim": 4, "horizon": T, "controller": "fetch_push_scripted_v1", "quality": "high",
            "count": N, "seed": 7, "success_rate": 2 / 3,
            "versions": {"gymnasium_robotics": "1.4.2", "mujoco": "3.11.0"}}
    path = tmp_path_factory.mktemp("npz") / "push-3.npz"
    save(path, eps, meta)
    return path, eps, meta


@pytest.fixture(scope="module")
def exported(demo_file, tmp_path_factory):
    """``caher-demos export-minari path=...`` into a fresh Minari root."""
    path, _, _ = demo_file
    root = tmp_path_factory.mktemp("minari")
    assert cli_main(["export-minari", f"path={path}", f"root={root}"]) == 0
    return root


def _cfg(path: str, count: int = 0) -> Config:
    cfg = Config()
    cfg.demos.path = path
    cfg.demos.count = count
    return cfg


def test_round_trip_through_demos_path(demo_file, exported, monkeypatch):
    _, eps, _ = demo_file
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(exported))
    got, ident = load_demos(_cfg(DATASET_ID), PUSH)
    assert got["action"].shape[0] == N and ident["demos.n_episodes"] == N
    assert ident["demos.success_rate"] == pytest.approx(2 / 3)
    assert ident["demos.file"] == str(exported / DATASET_ID) and len(ident["demos.sha256"]) == 64
    assert set(got) == set(eps)
    for k in eps:  # one episode's arrays, exactly
        assert got[k].dtype == eps[k].dtype, k
        np.testing.assert_array_equal(got[k][1], eps[k][1], err_msg=k)
    np.testing.assert_array_equal(got["success"], eps["success"])
    # The dataset's folder names it too (no MINARI_DATASETS_PATH needed); demos.count takes a subset.
    monkeypatch.delenv("MINARI_DATASETS_PATH")
    sub, ident = load_demos(_cfg(str(exported / DATASET_ID), count=2), PUSH)
    assert ident["demos.n_episodes"] == 2 and sub["action"].shape == (2, T, 4)


def test_standard_minari_fields(demo_file, exported, monkeypatch):
    """What any Minari user reads: the goal dict, rewards from the env, time-limit truncation, seeds, env spec."""
    import minari

    from caher.envs import make_env, reward_fn

    _, eps, meta = demo_file
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(exported))
    ds = minari.load_dataset(DATASET_ID)
    assert ds.env_spec.id == "FetchPush-v4" and ds.total_episodes == N and ds.total_steps == N * T
    env = make_env("FetchPush-v4")
    r = reward_fn(env)
    env.close()
    for i, ep in enumerate(ds.iterate_episodes()):
        assert set(ep.observations) == {"observation", "achieved_goal", "desired_goal"}
        np.testing.assert_array_equal(ep.observations["desired_goal"], eps["desired_goal"][i])
        np.testing.assert_array_equal(ep.actions, eps["action"][i])
        np.testing.assert_array_equal(ep.rewards, r(eps["achieved_goal"][i, 1:], eps["desired_goal"][i, :-1]))
        assert not ep.terminations.any() and ep.truncations.tolist() == [False] * (T - 1) + [True]
    assert ds.episode_indices.tolist() == list(range(N))
    ep0 = next(ds.iterate_episodes([0]))
    assert ep0.rewards[-4:].tolist() == [0.0] * 4 and ep0.rewards[0] == -1.0
    seeds = [m["seed"] for m in ds.storage.get_episode_metadata(range(N))]
    assert seeds == eps["seed"].tolist()
    stored = json.loads(ds.storage.metadata["caher_metadata"])
    assert stored["source_file"] == "push-3.npz" and stored["quality"] == meta["quality"]


def test_mismatch_and_bad_names(exported, monkeypatch, capsys, demo_file):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(exported))
    with pytest.raises(DemoDataError) as e:
        load_demos(_cfg(DATASET_ID), EnvSpec("FetchPickAndPlace-v4", 25, 3, 4, 50))
    msg = str(e.value)
    assert "env_id FetchPush-v4 != FetchPickAndPlace-v4" in msg and "demos.path" in msg and "\n" not in msg
    with pytest.raises(DemoDataError, match="obs_dim 25 != 10"):
        load_demos(_cfg(DATASET_ID), EnvSpec("FetchPush-v4", 10, 3, 4, 50))
    with pytest.raises(DemoDataError, match="horizon 50 != 100"):
        load_demos(_cfg(DATASET_ID), EnvSpec("FetchPush-v4", 25, 3, 4, 100))
    with pytest.raises(DemoDataError, match=r"caher/nothing-v0 is not in .*MINARI_DATASETS_PATH"):
        load_demos(_cfg("caher/nothing-v0"), PUSH)
    with pytest.raises(DemoDataError, match="nor a Minari dataset id"):
        load_demos(_cfg("no such thing"), PUSH)
    with pytest.raises(DemoDataError, match="folder but not a Minari dataset"):
        load_demos(_cfg(str(exported)), PUSH)
    # Exporting onto an existing dataset, or with both path and count: one error line, exit 2.
    path, _, _ = demo_file
    for args, want in (([f"path={path}", f"root={exported}"], "already exists"),
                       ([f"path={path}", "count=20"], "not both"),
                       ([f"path={path}", "id=no version"], "malformed Minari dataset id")):
        assert cli_main(["export-minari", *args]) == 2
        err = capsys.readouterr().err.strip()
        assert want in err and "\n" not in err, err


def test_run_config_keeps_a_dataset_id(tmp_path, monkeypatch):
    """caher-train anchors relative demo paths, but a Minari id is not a path."""
    from omegaconf import OmegaConf

    from experiments.train import anchor_paths

    monkeypatch.chdir(tmp_path)
    (tmp_path / "ds").mkdir()
    for value, want in ((DATASET_ID, DATASET_ID), ("ds", str(tmp_path / "ds")),
                        ("d.npz", str(tmp_path / "d.npz"))):
        cfg = OmegaConf.structured(Config)
        cfg.demos.path = value
        cfg.mlflow.tracking_uri = "file:///tmp/x"
        anchor_paths(cfg)
        assert cfg.demos.path == want


def test_core_imports_without_minari():
    code = ("import sys; sys.modules['minari'] = None\n"
            "import caher.demos, caher.demos.cli, caher.demos.minari_io as m\n"
            "assert m.names_minari('caher/x-v0') and not m.names_minari('x.npz')\n"
            "try:\n    m.load('caher/x-v0')\nexcept m.DemoDataError as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "pip install 'minari[hdf5]" in out.stdout
