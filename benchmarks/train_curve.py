"""Train one config and print its eval-success curve, throughput and time to thresholds.

    python benchmarks/train_curve.py algo=td3_her task=push train.epochs=20
    python benchmarks/train_curve.py algo=td3_caher task=push train.epochs=10 train.eval_episodes=100 --stop-at 0.98

Arguments are caher-train overrides; MLflow is off unless ``mlflow.enabled=true`` is passed.
Prints one line per epoch and a summary: env steps/s, updates/s, first epoch and wall seconds
at which eval success reached 0.5/0.8/0.9/0.95.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from experiments.train import compose  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("overrides", nargs="*")
    ap.add_argument("--stop-at", type=float, default=None, help="stop once eval success >= this")
    ap.add_argument("--run-dir", default=None)
    a = ap.parse_args()
    ov = list(a.overrides)
    if not any(o.startswith("mlflow.enabled") for o in ov):
        ov.append("mlflow.enabled=false")
    if not any(o.startswith("train.progress") for o in ov):
        ov.append("train.progress=false")
    cfg = compose(ov)
    run_dir = Path(a.run_dir or tempfile.mkdtemp(prefix="caher-bench-"))
    cfg.run_dir = str(run_dir)
    from caher.trainer import Trainer

    t0 = time.perf_counter()
    tr = Trainer(cfg, run_dir)
    t_setup = time.perf_counter() - t0
    if a.stop_at is not None:
        orig = tr.tracker.log_metrics

        def stop_when_solved(m, step):
            orig(m, step)
            if m["eval/success_rate"] >= a.stop_at:
                tr.cfg.train.epochs = step  # ends the loop after this epoch
        tr.tracker.log_metrics = stop_when_solved
    tr.run()
    wall = time.perf_counter() - t0
    h = tr.history
    print(f"\n{cfg.algo} on {cfg.task.env_id}, seed {cfg.seed}, {cfg.train.episodes_per_epoch} episodes/epoch, "
          f"{cfg.train.eval_episodes} eval episodes, device {tr.device}")
    print("epoch  eval   ema    train  env_steps  wall_s")
    for i, m in enumerate(h, 1):
        print(f"{i:5d}  {m['eval/success_rate']:.2f}  {m['eval/success_rate_ema']:.2f}  {m['train/success_rate']:.2f}"
              f"  {int(m['env_steps']):9d}  {m['wall_time_s']:6.1f}")
    coll = sum(m["time/collect_s"] for m in h)
    upd = sum(m["time/update_s"] for m in h)
    n_upd = h[-1]["updates"]
    steps = h[-1]["env_steps"]
    print(f"setup {t_setup:.1f}s (env, demos, nets); total wall {wall:.1f}s")
    print(f"collection {steps / coll:.0f} env steps/s ({coll:.1f}s); updates {n_upd / upd:.1f} updates/s ({upd:.1f}s); "
          f"eval {sum(m['time/eval_s'] for m in h):.1f}s; density refit {sum(m['time/refit_s'] for m in h):.1f}s")
    for thr in (0.5, 0.8, 0.9, 0.95, 0.98):
        hit = next((i for i, m in enumerate(h, 1) if m["eval/success_rate"] >= thr), None)
        if hit:
            print(f"eval success >= {thr}: epoch {hit}, {h[hit - 1]['env_steps']:.0f} env steps, "
                  f"{h[hit - 1]['wall_time_s'] + t_setup:.0f}s wall incl. setup")
        else:
            print(f"eval success >= {thr}: not reached")


if __name__ == "__main__":
    main()
