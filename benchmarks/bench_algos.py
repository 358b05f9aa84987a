"""Every algorithm of Tables 1-2 for a few epochs on one task, through the shared trainer.

    python benchmarks/bench_algos.py --epochs 3 --episodes 100 --task push
    python benchmarks/bench_algos.py --algos ddpgfd gail --epochs 1 --episodes 4 --demos-path my.npz
    python benchmarks/bench_algos.py --mlflow --tracking-uri sqlite:///mlruns.db   # curves in MLflow

Runs, one after the other, ``ddpg ddpg_her ddpgfd gail td3_her td3_her_demos td3_caher
td3_caher_bc`` (or ``--algos``) with the same seed, epoch accounting (``--episodes`` x 50 steps per epoch),
evaluation and metrics as ``caher-train``, and prints one summary line per algorithm: best and
last eval success, wall seconds per epoch (with its collection / update split) and gradient
updates. Presets with demos use the standard 2000-episode set of the task (built and cached in
``demos.data_dir`` on first use, a few minutes) unless ``--demos-path`` names a file.
``--set key=value`` passes further overrides to every run (e.g. ``--set train.updates_per_cycle=10``).
MLflow is off unless ``--mlflow``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from experiments.train import compose  # noqa: E402

ALGOS = ("ddpg", "ddpg_her", "ddpgfd", "gail", "td3_her", "td3_her_demos", "td3_caher", "td3_caher_bc")


def run_one(algo: str, a: argparse.Namespace, out: Path) -> dict:
    ov = [f"algo={algo}", f"task={a.task}", f"seed={a.seed}", f"train.epochs={a.epochs}",
          f"train.episodes_per_epoch={a.episodes}", f"train.eval_episodes={a.eval_episodes}", "train.progress=false",
          f"mlflow.enabled={'true' if a.mlflow else 'false'}", *(["mlflow.tracking_uri=" + a.tracking_uri] if a.tracking_uri else []),
          *a.set]
    if a.demos_path and compose(ov).demos.count > 0:
        ov.append(f"demos.path={a.demos_path}")
    cfg = compose(ov)
    run_dir = out / f"{algo}-{a.task}-s{a.seed}"
    cfg.run_dir = str(run_dir)
    from caher.trainer import Trainer

    t0 = time.perf_counter()
    tr = Trainer(cfg, run_dir)
    setup = time.perf_counter() - t0
    tr.run()
    h = tr.history
    n = len(h)
    ev = [m["eval/success_rate"] for m in h]
    return {
        "algo": algo, "impl": cfg.impl, "best": max(ev), "last": ev[-1], "epochs": n,
        "s_per_epoch": h[-1]["wall_time_s"] / n,
        "collect": sum(m["time/collect_s"] for m in h) / n, "update": sum(m["time/update_s"] for m in h) / n,
        "updates": int(h[-1]["updates"]), "setup": setup, "curve": ev,
        "demos": tr.demo_ident.get("demos.n_episodes", 0),
    }


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=100, help="episodes per epoch")
    ap.add_argument("--task", default="push", help="push | pick_and_place | reach")
    ap.add_argument("--algos", nargs="+", default=list(ALGOS), metavar="ALGO")
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--demos-path", default=None, help="demo file for the presets with demos (default: standard set)")
    ap.add_argument("--mlflow", action="store_true", help="log every run to MLflow")
    ap.add_argument("--tracking-uri", default=None)
    ap.add_argument("--out", default=None, help="parent of the run dirs (default: a temp dir)")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="extra overrides for every run")
    a = ap.parse_args(argv)
    out = Path(a.out or tempfile.mkdtemp(prefix="caher-bench-algos-"))
    print(f"{len(a.algos)} algorithms on {a.task}: {a.epochs} epochs x {a.episodes} episodes, "
          f"{a.eval_episodes} eval episodes, seed {a.seed}; run dirs under {out}", flush=True)
    rows = []
    for algo in a.algos:
        try:
            r = run_one(algo, a, out)
        except Exception as e:  # one broken algorithm should not hide the others' numbers
            print(f"{algo:14s} FAILED: {type(e).__name__}: {e}", flush=True)
            traceback.print_exc(limit=3)
            continue
        rows.append(r)
        print(f"{r['algo']:14s} best {r['best']:.2f}  last {r['last']:.2f}  {r['s_per_epoch']:6.1f} s/epoch "
              f"(collect {r['collect']:.1f}, update {r['update']:.1f})  updates {r['updates']}  "
              f"demos {r['demos']}  curve {' '.join(f'{v:.2f}' for v in r['curve'])}", flush=True)
    return rows


if __name__ == "__main__":
    main()
