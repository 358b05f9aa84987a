"""Ablations over several seeds: each variant's eval success per epoch, mean ± sd over seeds.

    python benchmarks/ablation.py --seeds 0 1 2 --epochs 3 -- task=push train.eval_episodes=100

Variants are named override sets (``VARIANTS`` below, or ``--variant name:k=v,k=v``); arguments
after ``--`` apply to every run. One run at a time; MLflow is off unless ``mlflow.enabled=true``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from experiments.train import compose  # noqa: E402

VARIANTS = {
    "td3_caher": ["algo=td3_caher"],
    "no curiosity": ["algo=td3_caher", "caher.curiosity=false"],
    "lambda_h=1": ["algo=td3_caher", "caher.lambda_h=1.0"],
    "no action loss": ["algo=td3_caher", "actor.action_l2=0"],
    "td3_her_demos": ["algo=td3_her_demos"],
    "td3_her_demos + action loss": ["algo=td3_her_demos", "actor.action_l2=1"],
    "density fit on demos too": ["algo=td3_caher", "caher.fit_demos=true"],
}


def run(overrides: list[str]) -> list[float]:
    from caher.trainer import Trainer

    cfg = compose(overrides)
    cfg.run_dir = tempfile.mkdtemp(prefix="caher-ablation-")
    tr = Trainer(cfg, cfg.run_dir)
    tr.run()
    return [m["eval/success_rate"] for m in tr.history]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS), help="names from VARIANTS (none: only --variant ones)")
    ap.add_argument("--variant", action="append", default=[], help="extra variant 'name:key=value,key=value'")
    ap.add_argument("common", nargs="*", help="overrides for every run (after --)")
    a = ap.parse_args()
    variants = {k: VARIANTS[k] for k in a.variants}
    for v in a.variant:
        name, _, ov = v.partition(":")
        variants[name] = [o for o in ov.split(",") if o]
    common = [f"train.epochs={a.epochs}", "train.progress=false", *a.common]
    if not any(o.startswith("mlflow.enabled") for o in common):
        common.append("mlflow.enabled=false")
    results: dict[str, np.ndarray] = {}
    t0 = time.perf_counter()
    for name, ov in variants.items():
        curves = []
        for seed in a.seeds:
            c = run([*ov, *common, f"seed={seed}"])
            curves.append(c)
            print(f"{name:>28} seed {seed}: " + " ".join(f"{x:.2f}" for x in c), flush=True)
        results[name] = np.asarray(curves)
    print(f"\nmean ± sd of eval success over seeds {a.seeds}; {time.perf_counter() - t0:.0f}s in all")
    print(f"{'variant':>28} | " + " | ".join(f"epoch {i + 1}" for i in range(a.epochs)))
    for name, r in results.items():
        print(f"{name:>28} | " + " | ".join(f"{m:.2f} ± {s:.2f}" for m, s in zip(r.mean(0), r.std(0))))


if __name__ == "__main__":
    main()
