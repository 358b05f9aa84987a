"""Bad input caught before any training starts, each as one line that names the fix (``ValueError``).

* :func:`validate` — a pure check of one :class:`caher.config.Config` (values the schema's types let
  through but the method cannot run: a ratio of ``0:0``, ``policy_delay=0``, ``lambda_h=2``, an impl that does
  not run the learner, ``seeds_per_process`` it cannot stack...);
* :func:`check_tracking` — an ``http(s)://`` tracking URI that refuses connections or stays silent for
  15 s (MLflow's own client would retry for minutes), or an ``sqlite:///`` file in a folder that does not exist;
* :func:`check_hardware` — ``agent.precision=bf16`` on a CPU without bf16 matrix units (emulated there,
  about 20x slower: :mod:`caher.hardware`);
* :func:`check_resume` — a resumed run's override of a key that resume does not change (outside
  :data:`caher.identity.RESUMABLE`), whose value differs from the run's saved one (it would be silently ignored).
"""

from __future__ import annotations

import json
import math
import socket
import urllib.error
import urllib.request
from pathlib import Path
from urllib.parse import urlsplit

from .config import Config
from .identity import RESUMABLE
from .options import did_you_mean
from .tracking import redact


def _num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def validate(cfg: Config) -> None:
    """Raise ``ValueError`` (one line naming the fix) for the first value the method cannot run with."""
    from .buffers import parse_ratio  # torch loads here: a command line that does not compose is refused without it

    parse_ratio(cfg.demos.ratio)  # its own one-line message: "demos.ratio='a:b' is not of the form ..."
    if cfg.seed < 0:  # numpy's seeding would refuse it only after the demo sets are built
        raise ValueError(f"seed={cfg.seed} is negative: use a whole number >= 0, e.g. seed=0")
    for key, v, low, eg in (("train.n_envs", cfg.train.n_envs, 1, 2), ("agent.batch_size", cfg.agent.batch_size, 1, 256),
                            ("replay.capacity", cfg.replay.capacity, 1, 100000),
                            ("train.updates_per_cycle", cfg.train.updates_per_cycle, 0, 40)):
        if v < low:
            raise ValueError(f"{key}={v} must be at least {low}: e.g. {key}={eg}")
    if cfg.demos.count < 0:
        raise ValueError(f"demos.count={cfg.demos.count} is negative: use demos.count=0 for no demos "
                         "or a positive number of demonstrations (e.g. demos.count=2000)")
    t = cfg.train
    for key, v, eg in (("train.epochs", t.epochs, 20), ("train.episodes_per_epoch", t.episodes_per_epoch, 100),
                       ("train.checkpoint_every", t.checkpoint_every, 1)):
        if v < 1:
            raise ValueError(f"{key}={v} must be at least 1: e.g. {key}={eg}")
    if t.eval_episodes < 1:
        # 0 too: evaluation gives each epoch's success rate, the number every report is built on
        raise ValueError(f"train.eval_episodes={t.eval_episodes} must be at least 1 (each epoch's success rate "
                         "comes from them): e.g. train.eval_episodes=10")
    from .schedule import cycle_sizes

    n_cycles = len(cycle_sizes(t))
    if not 1 <= t.evals_per_epoch <= n_cycles:  # the readings fall between cycles (caher.schedule.mid_cycles)
        raise ValueError(f"train.evals_per_epoch={t.evals_per_epoch} must be between 1 and the epoch's {n_cycles} "
                         f"collection cycles (episodes_per_epoch / n_envs): e.g. train.evals_per_epoch=5")
    lam = cfg.caher.lambda_h
    if not (_num(lam) and 0 < lam <= 1):
        raise ValueError(f"caher.lambda_h={lam} is outside (0, 1]: use caher.lambda_h=1.0 for plain HER rewards "
                         "or the paper's 0.5")
    p = cfg.replay.relabel_prob
    if not (_num(p) and 0 <= p <= 1):
        raise ValueError(f"replay.relabel_prob={p} is outside [0, 1]: e.g. the HER code's 0.8 (k = 4 future goals), "
                         "or replay.her=false for no relabelling")
    a = cfg.agent
    if a.policy_delay < 1:
        raise ValueError(f"agent.policy_delay={a.policy_delay} must be at least 1: use 1 (actor updated with every "
                         "critic update) or TD3's 2")
    from .algos import check_learner

    check_learner(cfg)  # impl and agent.learner: the rule is the registry's
    check_seeds_per_process(cfg)


def check_seeds_per_process(cfg: Config) -> None:
    """``ValueError`` in one line naming the fix for a ``train.seeds_per_process`` that cannot run: K < 1, or
    K > 1 with an impl whose update is not stacked (``caher.stacked`` stacks the core's, impl=core)."""
    k = cfg.train.seeds_per_process
    if k < 1:
        raise ValueError(f"train.seeds_per_process={k} must be at least 1: use 1 (one seed per process) or the "
                         "number of seeds to train together, e.g. train.seeds_per_process=3")
    if k > 1 and cfg.impl != "core":
        raise ValueError(f"train.seeds_per_process={k} is not supported by impl={cfg.impl} (algo={cfg.algo}): "
                         "use train.seeds_per_process=1 (only impl=core algos stack seeds)")


def check_hardware(cfg: Config) -> None:
    """Refuse what this machine would run far slower than asked: bf16 on a CPU that emulates it."""
    from .hardware import check_precision

    check_precision(cfg.agent.precision, cfg.device)


def check_tracking(uri: str, timeout: float = 5.0, tries: int = 3) -> None:
    """Fail fast when the MLflow store cannot be reached: an ``http(s)://`` server must answer ``GET /health``
    (MLflow's tracking server serves it, also behind ``--app-name basic-auth``); a refused connection fails at
    once, a silent one after ``tries`` waits of ``timeout`` seconds (a busy server on a loaded machine may be
    slow to answer, without being away). An ``sqlite:///`` file must be in an existing folder. Other stores
    are left to MLflow."""
    u = urlsplit(uri)
    fix = "start the server (make mlflow-server) or fix mlflow.tracking_uri, or use mlflow.enabled=false"
    if u.scheme in ("http", "https"):
        for attempt in range(1, tries + 1):
            try:
                with urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=timeout):
                    return
            except urllib.error.HTTPError:  # it answered (a proxy's 404, an auth wall...): reachable
                return
            except (urllib.error.URLError, OSError, ValueError) as e:
                why = getattr(e, "reason", None) or e
                silent = isinstance(why, (TimeoutError, socket.timeout))
                if silent and attempt < tries:
                    continue
                within = f" within {tries} x {timeout:g} s" if silent else ""
                raise ValueError(f"mlflow.tracking_uri={redact(uri)} does not answer{within} ({why}): {fix}") from None
    elif u.scheme == "sqlite" and uri.startswith("sqlite:///") and ":memory:" not in uri:
        parent = Path(uri[len("sqlite:///"):]).parent
        if not parent.is_dir():
            raise ValueError(f"mlflow.tracking_uri={uri}: folder {parent} does not exist: "
                             "create it or fix mlflow.tracking_uri")


def _plain(v):
    from omegaconf import DictConfig, ListConfig, OmegaConf

    if isinstance(v, (DictConfig, ListConfig)):
        return OmegaConf.to_container(v, resolve=True, enum_to_str=True)
    return getattr(v, "value", v)  # enums by value


def _show(v) -> str:
    if isinstance(v, dict):
        return str(v["name"]) if "name" in v else json.dumps(v, default=str)[:80]
    return str(v)


def check_resume(saved, cfg, overrides: list[str], run_dir: str | Path, resumable: tuple[str, ...] = RESUMABLE) -> None:
    """Refuse (``ValueError``) a command-line override of a key outside ``resumable`` whose value
    differs from the run's ``saved`` config: resume continues the saved run, it would not apply it."""
    from omegaconf import OmegaConf

    for o in overrides:
        key = o.split("=", 1)[0].lstrip("+~")
        if key in resumable or key == "resume" or key.startswith("hydra."):
            continue
        new = _plain(OmegaConf.select(cfg, key, default=None))
        old = _plain(OmegaConf.select(saved, key, default=None))
        if key == "run_dir" and new is not None and old is not None:
            same = Path(str(new)).resolve() == Path(str(old)).resolve()
        else:
            same = new == old
        if not same:
            raise ValueError(f"resume={run_dir}: {key}={_show(new)} conflicts with the run's saved {key}={_show(old)}: "
                             f"drop the override or start a new run (resume may change only {', '.join(resumable)})")


# -- one line for bad command-line input ------------------------------------------------------------------
def schema_keys() -> list[str]:
    """Every dotted key of the config schema (``train.epochs``, ``seed``...), for a mistyped key's suggestion."""
    import dataclasses

    out: list[str] = []

    def walk(cls, prefix: str) -> None:
        for f in dataclasses.fields(cls):
            key = f"{prefix}{f.name}"
            sub = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
            if dataclasses.is_dataclass(sub):
                walk(type(sub), key + ".")
            else:
                out.append(key)

    walk(Config, "")
    return out


def one_line(text: str) -> str:
    """A multi-line message (Hydra's, OmegaConf's) as one line: its lines joined by ``; ``, blank ones dropped."""
    return "; ".join(line.strip() for line in str(text).splitlines() if line.strip())


def compose_error(e: BaseException) -> str:
    """Hydra's refusal of a command line (an unknown preset, key or value) as one line that names the override,
    what is wrong and the fix, with "did you mean" where a close name exists."""
    import re

    msg, cause = str(e), e.__cause__
    missing = re.search(r"Could not find '([^'/]+)/([^']+)'", msg)
    if missing:  # an unknown preset of a group (algo=, task=): the options Hydra lists
        group, name = missing.groups()
        block = msg.split(f"Available options in '{group}':", 1)
        options = re.findall(r"^\t(\S+)$", block[1].split("Config search path", 1)[0], re.M) if len(block) == 2 else []
        return (f"{group}={name}: no such {group}{did_you_mean(name, options)}"
                + (f"; use one of {', '.join(options)}" if options else ""))
    key = re.search(r"Could not override '([^']+)'", msg)
    if key:  # a key the schema does not have
        k = key.group(1)
        given = re.search(r"use \+(\S+)", msg)
        return (f"{given.group(1) if given else k}: no such config key{did_you_mean(k, schema_keys())}; "
                f"caher-train --help lists the groups, caher-train --cfg job every key")
    merging = re.search(r"Error merging override (\S+)", msg)
    if merging and cause is not None:  # a value of the wrong type, or outside an enum
        first = str(cause).splitlines()[0].strip()
        allowed = re.search(r"expected one of \[([^\]]*)\]", first)
        value = merging.group(1).partition("=")[2]
        hint = did_you_mean(value, [a.strip() for a in allowed.group(1).split(",")]) if allowed else ""
        return f"{merging.group(1)}: {first[:1].lower()}{first[1:]}{hint}"
    return one_line(msg if cause is None else f"{msg}: {cause}")
