"""Clips of a trained policy: one evaluation episode of a run dir's ``policy.pt``, rendered offscreen by MuJoCo
to a GIF (or an MP4), and one such clip per λ of the action-loss grid (Figures 14-15) for the report's index.

MuJoCo renders without a display through OSMesa (the system package ``libosmesa6``) or EGL. The backend is
chosen by ``MUJOCO_GL`` / ``PYOPENGL_PLATFORM``, read when mujoco and PyOpenGL are imported, so
:func:`configure_gl` sets them first; :func:`unavailable` opens a context in a child process (a failed OpenGL
start leaves this process's mujoco as it was) and says in one line what is missing.

Nothing here imports mujoco, gymnasium or torch at module level: the index reads the clip folder alone."""

from __future__ import annotations

import contextlib
import functools
import gc
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from caher.identity import CONFIG_FILE, POLICY_FILE, STATUS_FILE

from .gather import ReportError

PACKAGE = "libosmesa6"  # Debian/Ubuntu's OSMesa: offscreen OpenGL in software
CLIPS = "clips"  # the report's clip folder, beside index.html
INFO = "clips.json"  # per clip: λ, seed, eval seed, success, frames, run dir (as shown_path)
FORMATS = (".gif", ".mp4")
DT = 0.04  # s between two observations of a Fetch env (reports.trajectories.DT): clips play in real time
# Closer than gymnasium-robotics' Fetch default (distance 2.5, azimuth 132, elevation -14, lookat (1.3, 0.75,
# 0.55)): the table, the object and the air above it, where pick-and-place draws half its targets, fill the frame.
CAMERA = {"distance": 1.4, "azimuth": 150.0, "elevation": -22.0, "lookat": (1.3, 0.75, 0.55)}


# ---- the OpenGL backend ------------------------------------------------------------------------------------

def gl_env(environ=None) -> dict[str, str]:
    """``MUJOCO_GL`` and ``PYOPENGL_PLATFORM`` to render with: those set; with a display (``DISPLAY`` or
    ``WAYLAND_DISPLAY``) none (MuJoCo's GLFW); else ``osmesa`` where libOSMesa is installed, ``egl`` where only
    libEGL is, else ``osmesa`` (whose failure names the package)."""
    import ctypes.util

    environ = os.environ if environ is None else environ
    gl = environ.get("MUJOCO_GL", "")
    if not gl:
        if environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"):
            return {}
        gl = "osmesa" if ctypes.util.find_library("OSMesa") or not ctypes.util.find_library("EGL") else "egl"
    out = {"MUJOCO_GL": gl}
    platform = environ.get("PYOPENGL_PLATFORM") or (gl if gl in ("osmesa", "egl") else "")
    if platform:
        out["PYOPENGL_PLATFORM"] = platform
    return out


def configure_gl() -> None:
    """Set the backend of :func:`gl_env` in this process; call before mujoco is imported."""
    os.environ.update(gl_env())


_PROBE = "import mujoco\nc = mujoco.GLContext(16, 16)\nc.make_current()\nc.free()\n"


@functools.lru_cache(maxsize=8)
def _probe(gl: tuple) -> str | None:
    env = {**os.environ, **dict(gl)}
    try:
        r = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.SubprocessError) as e:
        return f"{type(e).__name__}: {e}"
    if r.returncode == 0:
        return None
    lines = [x.strip() for x in (r.stderr or r.stdout).splitlines() if x.strip()]
    return lines[-1] if lines else f"exit status {r.returncode}"


def unavailable() -> str | None:
    """None where MuJoCo can open an offscreen OpenGL context here, else one line saying why and naming the
    system package (the check runs once per backend and process, in a child process: a few seconds)."""
    gl = gl_env()
    why = _probe(tuple(sorted(gl.items())))
    if why is None:
        return None
    backend = f"MUJOCO_GL={gl['MUJOCO_GL']}" if gl else "GLFW on the display"
    return (f"rendering is not available here: MuJoCo could not open an OpenGL context ({backend}: {why[:160]}); "
            f"install the system package {PACKAGE} (`apt-get install {PACKAGE}`) or set MUJOCO_GL=egl where EGL works")


# ---- one episode -------------------------------------------------------------------------------------------

def run_info(run_dir: Path) -> dict:
    """What a run dir says about its evaluation: ``seed``, ``epoch`` (the last finished, ``status.json``; else
    ``train.epochs``), ``eval_episodes``, ``max_episode_steps``, ``action_l2`` (None where unknown)."""
    import yaml

    out = {"seed": None, "epoch": None, "eval_episodes": None, "max_episode_steps": None, "action_l2": None,
           "experiments": "", "task": None, "quality": None, "profile": ""}
    cfg_file = run_dir / CONFIG_FILE
    if cfg_file.is_file():
        cfg = yaml.safe_load(cfg_file.read_text()) or {}
        train, task = cfg.get("train") or {}, cfg.get("task") or {}
        out.update(seed=cfg.get("seed"), epoch=train.get("epochs"), eval_episodes=train.get("eval_episodes"),
                   max_episode_steps=task.get("max_episode_steps"), task=task.get("name"),
                   action_l2=(cfg.get("actor") or {}).get("action_l2"), quality=(cfg.get("demos") or {}).get("quality"),
                   experiments=str((cfg.get("sweep") or {}).get("experiments") or ""),
                   profile=str((cfg.get("sweep") or {}).get("profile") or ""))
    status = run_dir / STATUS_FILE
    if status.is_file():
        with contextlib.suppress(ValueError, KeyError, TypeError):
            out["epoch"] = int(json.loads(status.read_text())["epoch"]) or out["epoch"]
    return out


def default_eval_seed(run_dir: Path) -> int:
    """The seed the trainer gave evaluation episode 0 of the run's last epoch (caher.schedule.eval_seed)."""
    from caher.schedule import eval_seed

    info = run_info(run_dir)
    if None in (info["seed"], info["epoch"], info["eval_episodes"]):
        raise ReportError(f"{run_dir} has no config.yaml and status.json to take the eval seed from: pass --eval-seed N")
    return eval_seed(int(info["seed"]), int(info["epoch"]), 0, int(info["eval_episodes"]))


def numpy_policy(pol):
    """The trainer's evaluation policy (caher.collect.NumpyPolicy, float64 rounded to float32) from a loaded
    ``policy.pt``, so that the clip is the episode the trainer evaluated, action for action."""
    from caher.collect import NumpyPolicy

    lin = [m for m in pol.actor.net if hasattr(m, "weight")]
    w = [(m.weight.detach().cpu().double().numpy().T.copy(), m.bias.detach().cpu().double().numpy().copy()) for m in lin]
    o, g = pol.o_norm, pol.g_norm
    return NumpyPolicy(w, o.mean.astype(np.float64), o.std.astype(np.float64), g.mean.astype(np.float64),
                       g.std.astype(np.float64), float(o.clip), float(pol.obs_clip))


@dataclass
class Clip:
    path: Path
    env_id: str
    eval_seed: int
    frames: int
    width: int
    height: int
    success: float | None  # at the episode's last step; None when the clip stops before it


def check_output(path: Path) -> None:
    if path.suffix.lower() not in FORMATS:
        raise ReportError(f"{path}: write a .gif or an .mp4 (the file's extension picks the format)")
    if path.suffix.lower() == ".mp4":
        import importlib.util

        if not (importlib.util.find_spec("imageio_ffmpeg") or importlib.util.find_spec("av")):
            raise ReportError(f"{path}: MP4 needs imageio's FFMPEG plugin (`pip install imageio[ffmpeg]`); or write a .gif")


def render(run_dir: str | Path, output: str | Path, eval_seed: int | None = None, frames: int | None = None,
           width: int = 320, height: int = 240) -> Clip:
    """Render one deterministic evaluation episode of ``run_dir``'s policy (``eval_seed``: default
    :func:`default_eval_seed`) to ``output`` (.gif or .mp4), at most ``frames`` frames (the first is the reset
    state; default the whole episode, T + 1 frames). Call :func:`configure_gl` (or ``caher-report render``,
    which does) before mujoco is first imported."""
    run_dir, output = Path(run_dir), Path(output)
    check_output(output)
    if not (run_dir / POLICY_FILE).is_file():
        raise ReportError(f"{run_dir} holds no policy.pt: pass a run dir of a trained run (its checkpoint writes one)")
    if width < 16 or height < 16 or (frames is not None and frames < 1):
        raise ReportError("--width and --height must be at least 16 and --frames at least 1")
    seed = default_eval_seed(run_dir) if eval_seed is None else int(eval_seed)

    from caher import policy as policy_lib

    pol = policy_lib.load(run_dir)
    steps = run_info(run_dir)["max_episode_steps"]
    _import_env(pol.env_id)
    images, success = _episode(pol.env_id, numpy_policy(pol), seed, frames, width, height, steps)
    gc.collect()  # the closed env's OpenGL context now (see _import_env)
    write_frames(images, output)
    return Clip(output, pol.env_id, seed, len(images), width, height, success)


def _import_env(env_id: str) -> None:
    """Import the env's module before any env exists. gymnasium-robotics keeps the ImportError of its optional
    mujoco_py (envs/robot_env.py); its traceback's frames, and their callers, live until exit, so an env made
    inside that first import's call chain would keep its OpenGL context until the interpreter goes down, where
    OSMesa's destructor fails with a traceback."""
    import gymnasium as gym
    import gymnasium_robotics
    from gymnasium.envs.registration import load_env_creator

    gym.register_envs(gymnasium_robotics)
    load_env_creator(gym.spec(env_id).entry_point)


def _episode(env_id: str, act, seed: int, frames: int | None, width: int, height: int,
             max_episode_steps: int | None) -> tuple[np.ndarray, float | None]:
    """(frames, success at the last step or None) of one deterministic episode reset with ``seed``."""
    import gymnasium as gym

    kwargs = {"max_episode_steps": int(max_episode_steps)} if max_episode_steps else {}
    camera = {k: np.array(v) if isinstance(v, tuple) else v for k, v in CAMERA.items()}
    env = gym.make(env_id, render_mode="rgb_array", width=width, height=height, default_camera_config=camera, **kwargs)
    try:
        horizon = env.spec.max_episode_steps
        n = horizon + 1 if frames is None else min(frames, horizon + 1)
        obs, _ = env.reset(seed=seed)
        images, success = [env.render()], None
        for t in range(n - 1):
            o, g = (obs[k][None].astype(np.float32) for k in ("observation", "desired_goal"))
            obs, _, _, _, info = env.step(act.deterministic(o, g)[0])
            images.append(env.render())
            if t == horizon - 1:
                success = float(info.get("is_success", 0.0))
    finally:
        env.close()
    return np.stack(images), success


def write_frames(images: np.ndarray, path: Path, fps: float = 1 / DT) -> None:
    import imageio.v3 as iio

    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        iio.imwrite(path, images, duration=1000 / fps, loop=0)  # pillow: ms per frame, loop forever
    else:
        iio.imwrite(path, images, fps=fps)


def describe(c: Clip) -> str:
    ok = "" if c.success is None else f", success {c.success:g}"
    return f"{c.path}: {c.env_id}, eval seed {c.eval_seed}, {c.frames} frames {c.width}x{c.height}{ok}"


# ---- one clip per λ ----------------------------------------------------------------------------------------

def lambda_label(v) -> str:
    """λ as the grid's tags write it (caher.tracking._fmt): 1.0 -> '1', 0.5 -> '0.5'."""
    return f"{float(v):g}"


def run_dirs_from_folder(runs: Path, seed: int, profile: str | None = None) -> dict[str, Path]:
    """{λ: run dir} of the action-loss grid (sweep.experiments names lambda; pick-and-place, high-quality
    demos) at ``seed`` under ``runs``, read from each run dir's config.yaml (of ``profile`` where given)."""
    out: dict[str, Path] = {}
    for cfg in sorted(runs.rglob(CONFIG_FILE)):
        d = cfg.parent
        i = run_info(d)
        if ("lambda" not in [x.strip() for x in i["experiments"].split(",")] or i["task"] != "pick_and_place"
                or i["quality"] != "high" or i["seed"] != seed or i["action_l2"] is None):
            continue
        if profile and i["profile"] and i["profile"] != profile:
            continue
        out.setdefault(lambda_label(i["action_l2"]), d)
    return out


def run_dirs_from_store(profile: str, uri: str, seed: int) -> tuple[dict[str, Path], list[str]]:
    """{λ: run dir} from the store: the λ grid's finished runs at ``seed`` and their tag ``caher.run_dir``;
    and one line per λ whose run names no run dir."""
    from mlflow.tracking import MlflowClient

    from .gather import gather
    from .tables import grid_rows

    df, _ = gather(profile, uri)
    rows = grid_rows(df, "lambda", "pick_and_place", "high")
    if rows.empty:
        raise ReportError(f"no finished runs of the lambda grid in profile {profile}: run "
                          f"`make sweep-lambda PROFILE={profile}` first")
    rows = rows[rows["seed"] == seed].drop_duplicates("run_id")
    if rows.empty:
        raise ReportError(f"the lambda grid of profile {profile} has no finished run of seed {seed}: pass --seed")
    client = MlflowClient(tracking_uri=uri)
    out, lines = {}, []
    for lam, run_id in sorted(zip(rows["action_l2"], rows["run_id"]), key=lambda x: float(x[0])):
        d = client.get_run(run_id).data.tags.get("caher.run_dir")
        if d:
            out[lambda_label(lam)] = Path(d)
        else:
            lines.append(f"λ = {lam}: run {run_id} has no caher.run_dir tag: pass --runs DIR (the sweep's runs folder)")
    return out, lines


def clip_path(out: Path, lam: str, ext: str = ".gif") -> Path:
    return out / CLIPS / f"lambda-{lam}{ext}"


def render_lambda_clips(dirs: dict[str, Path], out: Path, eval_seed: int | None = None, frames: int | None = None,
                        width: int = 320, height: int = 240, ext: str = ".gif", say=print) -> list[Clip]:
    """One clip per λ into ``<out>/clips/lambda-<λ><ext>``, all from the same eval seed (``eval_seed``, else
    :func:`default_eval_seed` of the smallest λ's run); a λ whose run dir is gone is one line and the rest go
    on. Writes ``clips.json`` (what the index's captions say) beside them."""
    from .build import shown_path

    order = sorted(dirs, key=float)
    present = [lam for lam in order if (dirs[lam] / POLICY_FILE).is_file()]
    for lam in order:
        if lam not in present:
            say(f"λ = {lam}: no policy.pt in {dirs[lam]}: skipped (pass --runs DIR where the runs moved)")
    if not present:
        return []
    if eval_seed is None:
        eval_seed = default_eval_seed(dirs[present[0]])
    info_file = out / CLIPS / INFO
    info = _read_info(info_file)
    clips = []
    for lam in present:
        c = render(dirs[lam], clip_path(out, lam, ext), eval_seed, frames, width, height)
        for other in FORMATS:  # one clip per λ: an older clip in the other format would be shown too
            stale = clip_path(out, lam, other)
            if other != ext and stale.is_file():
                stale.unlink()
        info[c.path.name] = {"lambda": lam, "seed": run_info(dirs[lam])["seed"], "eval_seed": c.eval_seed,
                             "success": c.success, "frames": c.frames, "run_dir": shown_path(dirs[lam])}
        say(f"λ = {lam}: {describe(c)}")
        clips.append(c)
    info_file.write_text(json.dumps(info, indent=1, sort_keys=True) + "\n")
    return clips


def _read_info(path: Path):
    """What clips.json says (empty where it is missing or no JSON)."""
    try:
        return json.loads(path.read_text()) if path.is_file() else {}
    except ValueError:
        return {}


def clips_in(out: Path) -> list[tuple[str, Path, dict]]:
    """The clips a report folder holds, ``(λ, file, what clips.json says of it)``, by λ."""
    folder = out / CLIPS
    if not folder.is_dir():
        return []
    info = _read_info(folder / INFO)
    found = []
    for p in folder.iterdir():
        if p.suffix.lower() in FORMATS and p.name.startswith("lambda-") and p.is_file():
            lam = p.stem[len("lambda-"):]
            try:
                key = float(lam)
            except ValueError:
                continue
            found.append((key, lam, p, info.get(p.name, {}) if isinstance(info, dict) else {}))
    return [(lam, p, i) for _, lam, p, i in sorted(found, key=lambda x: (x[0], x[2].suffix))]
