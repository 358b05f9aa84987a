"""Does a variant's learning curve stay within a reference's seed spread? Two tidy per-epoch CSVs
(``caher-report export``, e.g. a committed ``reports/results/<profile>/runs.csv``), one algo.

    python benchmarks/seed_spread.py reports/results/quick_fp32/runs.csv reports/results/quick/runs.csv \
        --algo td3_caher --ref-label "fp32, one seed per process" --new-label "bf16, 3 seeds in one process" \
        --png docs/img/stacked_quick_td3_caher.png

For each cell of ``--algo`` in both files, prints a Markdown table: per epoch the reference seeds' range
and mean, the variant's seeds and mean, and whether the variant's seed-mean lies inside the reference's
range; then the mean over epochs of each seed's success (one number per seed) for both, and Welch's
t-test on those. With ``--png``, one panel per cell: the reference's range as a band, both seed-means.
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd
from scipy import stats


def curves(df: pd.DataFrame, algo: str) -> dict[str, pd.DataFrame]:
    """cell -> (epoch x seed) eval success of one algo's finished runs."""
    d = df[(df["algo"] == algo) & (df["status"] == "FINISHED")]
    return {cell: g.pivot_table(index="epoch", columns="seed", values="success") for cell, g in d.groupby("cell")}


def spread_rows(ref: pd.DataFrame, new: pd.DataFrame) -> list[dict]:
    """Per epoch: the reference's min/max/mean over seeds, the variant's seeds and mean, and whether that mean
    is inside [min, max] of the reference."""
    rows = []
    for e in ref.index.intersection(new.index):
        r, n = ref.loc[e].dropna(), new.loc[e].dropna()
        rows.append({"epoch": int(e), "ref_min": r.min(), "ref_max": r.max(), "ref_mean": r.mean(),
                     "new": list(n), "new_mean": n.mean(), "inside": bool(r.min() <= n.mean() <= r.max())})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("reference")
    ap.add_argument("variant")
    ap.add_argument("--algo", default="td3_caher")
    ap.add_argument("--ref-label", default="reference")
    ap.add_argument("--new-label", default="variant")
    ap.add_argument("--png", default=None)
    a = ap.parse_args()
    ref, new = curves(pd.read_csv(a.reference), a.algo), curves(pd.read_csv(a.variant), a.algo)
    cells = sorted(set(ref) & set(new))
    if not cells:
        raise SystemExit(f"seed_spread: no finished {a.algo} cell in both files: check --algo and the CSVs")
    panels = []
    for cell in cells:
        rows = spread_rows(ref[cell], new[cell])
        print(f"\n`{cell}`: {a.ref_label} (seeds {', '.join(map(str, ref[cell].columns))}) against {a.new_label} "
              f"(seeds {', '.join(map(str, new[cell].columns))})\n")
        print(f"| epoch | {a.ref_label}: min-max (mean) | {a.new_label}: seeds (mean) | mean inside the range |")
        print("|---|---|---|---|")
        for r in rows:
            print(f"| {r['epoch']} | {r['ref_min']:.2f}-{r['ref_max']:.2f} ({r['ref_mean']:.2f}) | "
                  f"{' '.join(f'{x:.2f}' for x in r['new'])} ({r['new_mean']:.2f}) | {'yes' if r['inside'] else '**no**'} |")
        auc_r, auc_n = ref[cell].mean(axis=0), new[cell].mean(axis=0)  # each seed's mean success over epochs
        t = stats.ttest_ind(auc_n, auc_r, equal_var=False)
        print(f"\ninside at {sum(r['inside'] for r in rows)} of {len(rows)} epochs; mean success over the epochs, per seed: "
              f"{a.ref_label} {' '.join(f'{x:.3f}' for x in auc_r)} (mean {auc_r.mean():.3f}), {a.new_label} "
              f"{' '.join(f'{x:.3f}' for x in auc_n)} (mean {auc_n.mean():.3f}); Welch t = {t.statistic:.2f}, p = {t.pvalue:.2f}")
        panels.append((cell, rows))
    if a.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.6), squeeze=False)
        for ax, (cell, rows) in zip(axes[0], panels):
            ep = [r["epoch"] for r in rows]
            ax.fill_between(ep, [r["ref_min"] for r in rows], [r["ref_max"] for r in rows], alpha=0.25,
                            label=f"{a.ref_label}: seed range")
            ax.plot(ep, [r["ref_mean"] for r in rows], label=f"{a.ref_label}: mean")
            ax.plot(ep, [r["new_mean"] for r in rows], "o-", label=f"{a.new_label}: mean")
            for j in range(len(rows[0]["new"])):
                ax.plot(ep, [r["new"][j] for r in rows], ":", color="C1", alpha=0.6, lw=1)
            ax.set(title=cell.split("/")[1], xlabel="epoch", ylabel="eval success", ylim=(0, 1.02))
            ax.grid(alpha=0.3)
        axes[0][0].legend(fontsize=7, loc="lower right")
        fig.tight_layout()
        fig.savefig(a.png, dpi=110)
        print(f"\nwrote {a.png}")


if __name__ == "__main__":
    main()
