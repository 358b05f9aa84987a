"""caher-report render / clips (reports.render) and the index's clips of the policy: frames of a freshly
initialised policy rendered offscreen by MuJoCo (skipped, with the reason, where no OpenGL backend works), the
one line where none does, the λ grid's run dirs, and the clips in the index."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from reports import render

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "FetchPickAndPlace-v4"  # obs 25, goal 3, action 4


def fresh_run(d: Path, seed: int = 3, epoch: int = 2, eval_episodes: int = 5, action_l2: float = 1.0,
              policy: bool = True) -> Path:
    """A run dir as the trainer leaves it (config.yaml, status.json, policy.pt), with an untrained small actor."""
    d.mkdir(parents=True)
    cfg = {"seed": seed, "task": {"name": "pick_and_place", "env_id": ENV_ID, "max_episode_steps": 50},
           "actor": {"action_l2": action_l2}, "demos": {"quality": "high"},
           "train": {"epochs": 9, "eval_episodes": eval_episodes}, "sweep": {"experiments": "lambda", "profile": "t"}}
    (d / "config.yaml").write_text(yaml.safe_dump(cfg))
    (d / "status.json").write_text(json.dumps({"status": "FINISHED", "epoch": epoch, "epochs": 9}))
    if policy:
        import torch

        from caher import checkpoint
        from caher.config import AgentConfig
        from caher.envs import EnvSpec
        from caher.networks import Actor
        from caher.normalizer import Normalizer
        from caher.policy import policy_state

        torch.manual_seed(seed)
        cfg = AgentConfig(hidden=16, layers=1)
        state = policy_state(Actor(28, 4, 16, 1), Normalizer(25), Normalizer(3), cfg, EnvSpec(ENV_ID, 25, 3, 4, 50))
        checkpoint.save(d / "policy.pt", state, what="policy")
    return d


# caher-report, then how many offscreen viewers are still alive (each holds an OpenGL context; one alive at exit
# is freed while the interpreter goes down, where OSMesa's destructor prints a traceback)
CLI = """import gc, sys
from reports.cli import main
rc = main(sys.argv[1:])
if rc == 0:
    gc.collect()
    from gymnasium.envs.mujoco.mujoco_rendering import OffScreenViewer
    print("viewers alive:", sum(isinstance(o, OffScreenViewer) for o in gc.get_objects()))
sys.exit(rc)
"""


def cli(*args, env=None, timeout=600):
    return subprocess.run([sys.executable, "-c", CLI, *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env={**os.environ, **(env or {})})


def gif_frames(path: Path) -> list[np.ndarray]:
    from PIL import Image, ImageSequence

    with Image.open(path) as im:
        return [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)]


@pytest.fixture(scope="module")
def renderer():
    why = render.unavailable()
    if why:
        pytest.skip(why)


def test_render_writes_a_gif_of_the_eval_episode(tmp_path, renderer):
    from caher.schedule import eval_seed

    run = fresh_run(tmp_path / "s3")
    r = cli("render", run, "-o", tmp_path / "ep.gif", "--frames", 4, "--width", 64, "--height", 48)
    assert r.returncode == 0, r.stderr
    assert "viewers alive: 0" in r.stdout  # its OpenGL context is freed before exit (reports.render._import_env)
    frames = gif_frames(tmp_path / "ep.gif")
    assert len(frames) == 4
    assert all(f.shape == (48, 64, 3) for f in frames)
    assert frames[0].std() > 10  # a scene, not a blank buffer
    assert f"eval seed {eval_seed(3, 2, 0, 5)}" in r.stdout  # episode 0 of the last epoch (status.json)


def test_without_a_renderer_render_says_so_in_one_line(tmp_path):
    run = fresh_run(tmp_path / "s3", policy=False)
    r = cli("render", run, "-o", tmp_path / "ep.gif", env={"MUJOCO_GL": "invalid", "PYOPENGL_PLATFORM": ""})
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("caher-report: error: rendering is not available here")
    assert "apt-get install libosmesa6" in lines[0]
    assert not (tmp_path / "ep.gif").exists()


def test_clips_one_per_lambda_a_missing_run_is_one_line(tmp_path, renderer):
    runs = tmp_path / "runs"
    fresh_run(runs / "l1" / "s0", seed=0, action_l2=1.0)
    fresh_run(runs / "l10" / "s0", seed=0, action_l2=10.0, policy=False)  # its policy.pt is gone
    fresh_run(runs / "l5" / "s1", seed=1, action_l2=5.0)  # another seed: not this clip set's
    out = tmp_path / "report"
    r = cli("clips", "--runs", runs, "--out", out, "--frames", 3, "--width", 64, "--height", 48)
    assert r.returncode == 0, r.stderr
    assert [p.name for p in sorted((out / "clips").glob("*.gif"))] == ["lambda-1.gif"]
    assert len(gif_frames(out / "clips" / "lambda-1.gif")) == 3
    missing = [x for x in r.stdout.splitlines() if x.startswith("λ = 10")]
    assert len(missing) == 1 and "no policy.pt" in missing[0]
    info = json.loads((out / "clips" / "clips.json").read_text())
    assert info["lambda-1.gif"]["lambda"] == "1" and info["lambda-1.gif"]["frames"] == 3


def test_the_lambda_grid_run_dirs_of_one_seed(tmp_path):
    runs = tmp_path / "runs"
    a = fresh_run(runs / "a" / "s0", seed=0, action_l2=0.0, policy=False)
    b = fresh_run(runs / "b" / "s0", seed=0, action_l2=5.0, policy=False)
    fresh_run(runs / "c" / "s1", seed=1, action_l2=1.0, policy=False)
    other = fresh_run(runs / "d" / "s0", seed=0, action_l2=1.0, policy=False)
    cfg = yaml.safe_load((other / "config.yaml").read_text())
    cfg["sweep"]["experiments"] = "table1"
    (other / "config.yaml").write_text(yaml.safe_dump(cfg))
    assert render.run_dirs_from_folder(runs, 0) == {"0": a, "5": b}
    assert render.run_dirs_from_folder(runs, 0, profile="another") == {}
    said = []
    assert render.render_lambda_clips({"0": a}, tmp_path / "out", say=said.append) == []
    assert len(said) == 1 and said[0].startswith("λ = 0: no policy.pt")


def _report(out: Path):
    from reports.build import Entry, Report

    entries = [Entry("figure", "Figure 14: Pick-and-place, the object's motion per λ", "x"),
               Entry("figure", "Figure 15: Pick-and-place, object speed per λ", "y"),
               Entry("table", "Something after", "z")]
    out.mkdir(parents=True, exist_ok=True)
    return Report(out, entries, {"profile": "t"}, [])


def test_the_index_shows_the_clips_after_figures_14_15(tmp_path):
    from reports.index import write
    from test_report_links import broken

    out = tmp_path / "rep"
    report = _report(out)
    for lam in ("10", "1"):
        render.write_frames(np.full((2, 16, 16, 3), 200, np.uint8), out / "clips" / f"lambda-{lam}.gif")
    (out / "clips" / "clips.json").write_text(json.dumps({"lambda-1.gif": {"lambda": "1", "seed": 0, "eval_seed": 2000000010,
                                                                           "success": 1.0}}))
    html_path, md_path = write(report)
    md = md_path.read_text()
    assert md.index("## Figure 15") < md.index("### Clips of the policy per λ") < md.index("## Something after")
    assert "![λ = 1, seed 0, eval seed 2000000010, success 1](clips/lambda-1.gif)" in md
    assert md.index("clips/lambda-1.gif") < md.index("clips/lambda-10.gif")
    assert "src='clips/lambda-10.gif'" in html_path.read_text()
    assert broken(md_path) == [] and broken(html_path) == []


def test_the_index_without_clips_names_the_command_or_the_package(tmp_path, monkeypatch):
    from reports.index import write

    out = tmp_path / "rep"
    line = "rendering is not available here: MuJoCo could not open an OpenGL context (x); install the system package " \
           "libosmesa6 (`apt-get install libosmesa6`) or set MUJOCO_GL=egl where EGL works"
    monkeypatch.setattr(render, "unavailable", lambda: line)
    md = write(_report(out))[1].read_text()
    said = [x for x in md.splitlines() if x.startswith("No clips")]
    assert len(said) == 1 and "`apt-get install libosmesa6`" in said[0] and "caher-report clips --profile t" in said[0]
    monkeypatch.setattr(render, "unavailable", lambda: None)
    md = write(_report(out))[1].read_text()
    said = [x for x in md.splitlines() if x.startswith("No clips")]
    assert len(said) == 1 and "libosmesa6" not in said[0] and "caher-report clips --profile t" in said[0]
