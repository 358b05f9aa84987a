"""Scripted experts, the demo dataset format and the ``caher-demos`` CLI."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from caher.demos import dataset as ds
from caher.demos.cli import main as cli_main
from caher.demos.cli import parse
from caher.demos.dataset import (
    DemoDataError,
    ensure_standard,
    generate,
    load,
    save,
    standard_path,
    subset,
)
from caher.demos.experts import TARGET_SUCCESS, make_expert
from caher.envs import EnvSpec, make_env

N_PRESET = 200  # episodes per preset check (the first 200 of the standard 2000-episode set)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A few low-quality PickAndPlace episodes (some flawed), saved to disk."""
    eps, meta = generate("pick_and_place", "low", 8, seed=3, n_envs=4)
    path = tmp_path_factory.mktemp("demos") / "pnp-low.npz"
    save(path, eps, meta)
    return path, eps, meta


@pytest.mark.parametrize("task,quality", sorted(TARGET_SUCCESS))
def test_preset_success_rate(task, quality):
    eps, meta = generate(task, quality, N_PRESET, seed=0, n_envs=10)
    rate = float(eps["success"].mean())
    assert meta["success_rate"] == pytest.approx(rate)
    assert abs(rate - TARGET_SUCCESS[(task, quality)]) <= 0.05, (task, quality, rate)
    if quality == "low":  # imperfect in the ways described, not by truncation
        assert (eps["flaw"] != "").mean() > 0.2
        assert eps["action"].shape[1] == 50


@pytest.mark.fast
def test_reach_expert():
    hi, _ = generate("reach", "high", 20, seed=0)
    lo, _ = generate("reach", "low", 20, seed=0)
    assert hi["success"].mean() >= 0.95
    assert lo["success"].mean() < hi["success"].mean()


@pytest.mark.fast
def test_expert_is_batched_and_clipped():
    ex = make_expert("FetchPush-v4", "low")
    ex.reset(np.random.default_rng(0), k=3)
    obs = np.zeros((3, 25))
    obs[:, 3:6] = [1.3, 0.7, 0.425]
    a = ex(obs, obs[:, 3:6], np.tile([1.4, 0.8, 0.425], (3, 1)))
    assert a.shape == (3, 4) and a.dtype == np.float32
    assert np.all(np.abs(a) <= 1.0)
    with pytest.raises(ValueError):
        ex(obs[:2], obs[:2, 3:6], obs[:2, 3:6])


@pytest.mark.fast
def test_round_trip_exact(small):
    path, eps, meta = small
    eps2, meta2 = load(path)
    assert set(eps2) == set(eps)
    for k in eps:
        assert eps2[k].dtype == eps[k].dtype, k
        np.testing.assert_array_equal(eps2[k], eps[k])
    assert meta2 == meta
    # Plain numpy can read it without pickles.
    with np.load(path, allow_pickle=False) as z:
        m = json.loads(str(z["metadata"][()]))
        assert m["env_id"] == "FetchPickAndPlace-v4" and m["count"] == 8
        assert z["observation"].shape == (8, 51, 25) and z["observation"].dtype == np.float32
        assert z["action"].shape == (8, 50, 4) and z["seed"].dtype == np.int64
    for key in ("task", "env_version", "obs_dim", "goal_dim", "act_dim", "horizon", "versions", "controller",
                "quality", "expert_params", "seed", "success_rate", "format_version"):
        assert key in meta, key
    assert set(meta["versions"]) >= {"gymnasium", "gymnasium_robotics", "mujoco", "numpy"}


@pytest.mark.fast
def test_same_seed_same_bytes(tmp_path, small):
    path, _, _ = small
    # Same seed, a different batching: byte-identical file.
    eps, meta = generate("pick_and_place", "low", 8, seed=3, n_envs=3)
    save(tmp_path / "again.npz", eps, meta)
    assert (tmp_path / "again.npz").read_bytes() == path.read_bytes()
    assert ds.dataset_hash(tmp_path / "again.npz") == ds.dataset_hash(path)
    eps, meta = generate("pick_and_place", "low", 8, seed=4, n_envs=4)
    save(tmp_path / "other.npz", eps, meta)
    assert ds.dataset_hash(tmp_path / "other.npz") != ds.dataset_hash(path)
    assert not list(tmp_path.glob("*.tmp"))  # atomic write leaves nothing behind


@pytest.mark.fast
def test_replay_reproduces_achieved_goals(small):
    _, eps, _ = small
    env = make_env("FetchPickAndPlace-v4")
    for i in range(3):
        o, _ = env.reset(seed=int(eps["seed"][i]))
        ags, obs = [o["achieved_goal"]], [o["observation"]]
        for a in eps["action"][i]:
            o, *_ = env.step(a)
            ags.append(o["achieved_goal"])
            obs.append(o["observation"])
        np.testing.assert_allclose(np.array(ags), eps["achieved_goal"][i], atol=1e-5)
        np.testing.assert_allclose(np.array(obs), eps["observation"][i], atol=1e-5)
    env.close()


@pytest.mark.fast
def test_env_spec_mismatch(small):
    path, _, _ = small
    load(path, EnvSpec("FetchPickAndPlace-v4", 25, 3, 4, 50))  # matching: fine
    with pytest.raises(DemoDataError) as e:
        load(path, EnvSpec("FetchPush-v4", 25, 3, 4, 50))
    msg = str(e.value)
    assert "made for FetchPickAndPlace-v4 but this run uses FetchPush-v4" in msg and "demos.path" in msg
    assert "\n" not in msg
    with pytest.raises(DemoDataError, match="obs_dim 25 != 10"):
        load(path, EnvSpec("FetchPickAndPlace-v4", 10, 3, 4, 50))
    with pytest.raises(DemoDataError, match="horizon 50 != 100"):
        load(path, EnvSpec("FetchPickAndPlace-v4", 25, 3, 4, 100))


@pytest.mark.fast
def test_corrupt_truncated_and_missing(tmp_path, small):
    path, eps, meta = small
    data = path.read_bytes()
    bad = tmp_path / "push-high-2000-seed0.npz"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(DemoDataError) as e:
        load(bad)
    msg = str(e.value)
    assert "corrupt or not a caher demo file" in msg and "delete it and rerun `caher-demos" in msg
    assert "\n" not in msg
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip at all")
    with pytest.raises(DemoDataError, match="corrupt or not a caher demo file"):
        load(junk)
    plain = tmp_path / "plain.npz"
    np.savez(plain, observation=np.zeros((2, 51, 25), np.float32))
    with pytest.raises(DemoDataError, match="no metadata"):
        load(plain)
    # Arrays inconsistent with each other.
    short = dict(eps, action=eps["action"][:, :10])
    with pytest.raises(DemoDataError, match="inconsistent"):
        save(tmp_path / "short.npz", short, meta)
    # A damaged array member (valid zip directory, broken data).
    broken = tmp_path / "broken.npz"
    with zipfile.ZipFile(path) as zin, zipfile.ZipFile(broken, "w") as zout:
        for item in zin.infolist():
            payload = zin.read(item.filename)
            zout.writestr(item.filename, payload[:40] if item.filename == "action.npy" else payload)
    with pytest.raises(DemoDataError, match="corrupt"):
        load(broken)
    missing = tmp_path / "nope.npz"
    with pytest.raises(DemoDataError) as e:
        load(missing)
    assert "does not exist" in str(e.value) and "caher-demos" in str(e.value)
    assert isinstance(e.value, ValueError)


@pytest.mark.fast
def test_subset_deterministic_and_nested(small):
    _, eps, _ = small
    a, b = subset(eps, 5, seed=1), subset(eps, 5, seed=1)
    for k in eps:
        np.testing.assert_array_equal(a[k], b[k])
    assert np.all(np.diff(a["seed"]) > 0)  # kept in episode order
    assert set(subset(eps, 2, seed=1)["seed"]) <= set(a["seed"])
    assert not np.array_equal(subset(eps, 5, seed=2)["seed"], a["seed"])
    with pytest.raises(ValueError):
        subset(eps, 9, seed=1)


@pytest.mark.fast
def test_ensure_standard_builds_once(tmp_path, monkeypatch, small):
    _, eps, meta = small
    calls = []

    def fake_generate(task, quality, count, seed, **kw):  # a cheap stand-in for 2000 rollouts
        calls.append((task, quality, count, seed))
        reps = -(-count // len(eps["seed"]))
        big = {k: np.concatenate([v] * reps)[:count] for k, v in eps.items()}
        big["seed"] = np.array([ds.reset_seed(seed, i) for i in range(count)], np.int64)
        return big, dict(meta, task=task, env_id="FetchPickAndPlace-v4", quality=quality, count=count, seed=seed,
                         success_rate=float(big["success"].mean()))

    monkeypatch.setattr(ds, "generate", fake_generate)
    logs = []
    spec = EnvSpec("FetchPickAndPlace-v4", 25, 3, 4, 50)
    p200 = ensure_standard(tmp_path, "pick_and_place", "low", 200, env_spec=spec, log=logs.append)
    assert p200 == standard_path(tmp_path, "pick_and_place", "low", 200)
    assert p200.name == "pick_and_place-low-200-seed0.npz"
    assert calls == [("pick_and_place", "low", 2000, 0)]
    assert standard_path(tmp_path, "pick_and_place", "low", 2000).exists()
    assert any("building" in line for line in logs)
    p20 = ensure_standard(tmp_path, "pick_and_place", "low", 20, log=logs.append)
    assert len(calls) == 1  # the 2000 set is reused
    n_logs = len(logs)
    assert ensure_standard(tmp_path, "pick_and_place", "low", 200, log=logs.append) == p200
    assert len(logs) == n_logs  # cached: nothing built, nothing said
    e200, m200 = load(p200)
    e20, _ = load(p20)
    assert len(e200["seed"]) == 200 and m200["subset_of"]["count"] == 2000
    assert set(e20["seed"]) <= set(e200["seed"])
    with pytest.raises(DemoDataError, match="made for FetchPickAndPlace-v4 but this run uses FetchPush-v4"):
        ensure_standard(tmp_path, "pick_and_place", "low", 200, env_spec=EnvSpec("FetchPush-v4", 25, 3, 4, 50))
    with pytest.raises(DemoDataError, match="no standard demo set of 300"):
        ensure_standard(tmp_path, "push", "high", 300)
    assert standard_path(tmp_path, "FetchPush-v4", "high", 20000).name == "push-high-20000-seed1.npz"
    # A cache made by another version's preset (here: less action noise) is refused, not reused.
    p2000 = standard_path(tmp_path, "pick_and_place", "low", 2000)
    e2000, m2000 = load(p2000)
    save(p2000, e2000, dict(m2000, expert_params=dict(m2000["expert_params"], noise=0.02)))
    with pytest.raises(DemoDataError, match="other expert settings.*delete it to rebuild"):
        ensure_standard(tmp_path, "pick_and_place", "low", 2000)


@pytest.mark.fast
def test_cli(tmp_path, capsys):
    out = tmp_path / "cli.npz"
    assert cli_main(["task=push", "quality=high", "count=4", "seed=0", f"out={out}", "progress=false"]) == 0
    printed = capsys.readouterr().out
    assert "success rate" in printed and str(out) in printed
    eps, meta = load(out)
    assert meta["count"] == 4 and meta["quality"] == "high"
    # The CLI output equals generate() with the same seed (first 4 episodes of the standard set).
    ref, _ = generate("push", "high", 4, seed=0)
    np.testing.assert_array_equal(eps["action"], ref["action"])
    assert cli_main(["task=push", "colour=red"]) == 2
    err = capsys.readouterr().err
    assert "unknown option 'colour'" in err and "valid keys are task, quality, count" in err
    assert cli_main(["standard", "counts=300"]) == 2
    assert cli_main(["info", f"path={out}"]) == 0
    assert json.loads(capsys.readouterr().out)["sha256"] == ds.dataset_hash(out)
    assert parse(["standard", "data_dir=d"])[1]["data_dir"] == "d"
