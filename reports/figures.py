"""Stage two, figures: learning curves as the paper draws them (Figures 2-13: epochs against success smoothed
by eq. 20, one line per method or grid value, the demo set's success rate as a green dashed line, the chance
floor as a grey dotted line), the same against env steps, and per action-loss weight λ the object's motion
and speed over every evaluation episode (Figures 14-15) and its smoothness (beyond the paper)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no screen
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from . import paper  # noqa: E402
from .paper import DEMO_COLOR, TASK_LABEL, Figure  # noqa: E402
from .stats import Curves, StatsConfig, aggregate_name, interval, seed_band  # noqa: E402

plt.rcParams.update({"figure.dpi": 110, "savefig.dpi": 150, "axes.grid": True, "grid.alpha": 0.3, "font.size": 10})


def save(fig, path: Path, formats=("png", "pdf")) -> list[Path]:
    """One figure in each of ``formats``."""
    out = [path.with_suffix(f".{ext}") for ext in formats]
    for p in out:
        fig.savefig(p, bbox_inches="tight")
    plt.close(fig)
    return out


FLOOR_COLOR = "0.45"


def seeds(n: int) -> str:
    return f"{n} seed{'s' if n != 1 else ''}"


def ema_label(cfg: StatsConfig) -> str:
    """The y label of a curve smoothed by eq. 20."""
    return f"success rate (EMA, β = {cfg.beta}, {'anchored' if cfg.ema == 'anchored' else 'bias-corrected'})"


def learning_curves(fig: Figure, lines: list[tuple[str, str, Curves]], demo_rate: float | None, cfg: StatsConfig,
                    out: Path, x: str = "epoch", floor: float | None = None, formats=("png", "pdf")) -> list[Path]:
    """One learning-curve figure: ``lines`` are (label, colour, Curves); the mean over seeds of the smoothed
    curves with the range over seeds as a band (none with one seed); ``floor``: the chance floor's success."""
    f, ax = plt.subplots(figsize=(6.4, 4.0))
    n_epochs = max((len(c.epochs) for *_, c in lines), default=1)
    marker = "o" if n_epochs <= 12 else None  # a short run's points (one epoch is no line)
    for label, color, c in lines:
        xs = c.epochs if x == "epoch" else np.nanmean(c.env_steps, axis=0)
        band(ax, xs, c.smooth, color, f"{label} ({seeds(c.n)})", lw=1.8, marker=marker, ms=3.5)
    if demo_rate is not None and np.isfinite(demo_rate):
        ax.axhline(demo_rate, color=DEMO_COLOR, ls="--", lw=1.5, label=f"demonstrations ({demo_rate:.3f})")
    if floor is not None and np.isfinite(floor):
        ax.axhline(floor, color=FLOOR_COLOR, ls=":", lw=1.5, label=f"chance floor, zero action ({floor:.2f})")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("epoch" if x == "epoch" else "environment steps")
    if x != "epoch":
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
        if n_epochs == 1:
            s = max((float(np.nanmean(c.env_steps)) for *_, c in lines), default=1.0)
            ax.set_xlim(0.5 * s, 1.5 * s)
    else:
        if n_epochs <= 12:
            ax.set_xticks(range(1, n_epochs + 1))
            ax.set_xlim(0.5, n_epochs + 0.5)
        else:
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            ax.set_xlim(1, n_epochs)
    ax.set_ylabel(ema_label(cfg))
    ax.set_title(f"Fig. {fig.num}: {TASK_LABEL[fig.task]}, {fig.quality}-quality demos" +
                 {"methods": "", "count": ", number of demos", "ratio": ", demo:agent ratio"}[fig.kind], fontsize=10)
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8.5, frameon=False,
              title={"ratio": "demo:agent ratio\n"}.get(fig.kind, "") + "seed mean, band: range over seeds",
              title_fontsize=8.5)
    name = fig.name if x == "epoch" else f"{fig.name}_steps"
    return save(f, out / name, formats)


def _lam_color(lam: str) -> str:
    return paper.LAMBDA_COLOR.get(lam, "gray")


def band(ax, xs, m: np.ndarray, color: str, label: str, **line):
    """Seed mean of (seeds x steps) ``m`` with the range over seeds (``line``: the mean's style, default lw 1.6)."""
    ax.plot(xs, m.mean(axis=0), color=color, label=label, **{"lw": 1.6, **line})
    lo, hi = seed_band(m)
    if np.isfinite(lo).any():
        ax.fill_between(xs, lo, hi, color=color, alpha=0.18, lw=0)


FETCH_ACTION_DIMS = 4  # the Fetch tasks' action: dx, dy, dz, gripper


def lam_units(lam: str, sep: str = " ") -> str:
    """λ in both units: as it ran (``actor.action_l2``, the HER code's λ · mean(π(s)²) over the batch and the 4
    action dimensions; reports.paper.ACTION_LOSS_FORM) and as eq. 17's λ · ‖π(s)‖² per sample reads it, λ/4."""
    return f"λ = {lam}{sep}(λ‖π‖² per sample: {float(lam) / FETCH_ACTION_DIMS:g})"


def _lam_label(lam: str, runs) -> str:
    r = runs[runs["action_l2"] == lam]
    return f"{lam_units(lam)}, {seeds(len(r))}, {int(r['episodes'].min())} episodes each"


def trajectories(fig: Figure, steps: dict, runs, out: Path, formats=("png", "pdf")) -> list[Path]:
    """Figure 14 over every evaluation episode used (reports.trajectories.per_step): the object's distance to its
    target and its height above its start, per step, seed mean with the range over seeds, one line per λ."""
    f, (a1, a2) = plt.subplots(1, 2, figsize=(11.0, 3.9))
    lams = sorted(steps, key=float)
    for lam in lams:
        d = steps[lam]
        xs = np.arange(d["distance"].shape[1])
        band(a1, xs, d["distance"], _lam_color(lam), _lam_label(lam, runs))
        band(a2, xs, d["height"], _lam_color(lam), _lam_label(lam, runs))
    a1.axhline(0.05, color="red", ls="--", lw=1, label="success: within 5 cm")
    a1.set_ylabel("object to target (m)")
    a2.set_ylabel("object height above its start (m)")
    for a in (a1, a2):
        a.set_xlabel("step")
        a.set_ylim(bottom=min(0.0, a.get_ylim()[0]))
    a2.legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=8.5, frameon=False,
              title="seed mean, band: range over seeds", title_fontsize=8.5)
    used = sorted(set(runs["used"]))
    f.suptitle(f"Fig. {fig.num}: the object's motion per λ, {TASK_LABEL[fig.task]}, every evaluation episode "
               f"({', '.join(used)}) of each run's last epoch", fontsize=10)
    f.tight_layout()
    return save(f, out / fig.name, formats)


def speeds(fig: Figure, steps: dict, runs, out: Path, formats=("png", "pdf")) -> list[Path]:
    """Figure 15 over every evaluation episode used: the object's speed |v| per step, seed mean with the range
    over seeds, one panel per λ (the paper's layout) on one y scale."""
    lams = sorted(steps, key=float)
    f, axes = plt.subplots(1, len(lams), figsize=(3.0 * len(lams) + 0.6, 3.2), sharey=True, squeeze=False)
    for ax, lam, tag in zip(axes[0], lams, "abcdefgh"):
        v = steps[lam]["speed"]
        band(ax, np.arange(v.shape[1]), v, _lam_color(lam), _lam_label(lam, runs))
        ax.set_title(f"({tag}) {lam_units(lam, chr(10))}", fontsize=10)
        ax.set_xlabel("step")
    axes[0][0].set_ylabel("object speed (m/s)")
    top = max(float(steps[lam]["speed"].max()) for lam in lams)
    axes[0][0].set_ylim(0, max(0.05, 1.05 * top))  # at least 5 cm/s: a resting object reads as resting
    f.suptitle(f"Fig. {fig.num}: the object's linear speed per λ, {TASK_LABEL[fig.task]}, seed mean of every "
               f"evaluation episode used, band: range over seeds", fontsize=10)
    f.tight_layout()
    return save(f, out / fig.name, formats)


def smoothness(fig: Figure, runs, jitter: dict, cfg: StatsConfig, out: Path, formats=("png", "pdf")) -> list[Path]:
    """Per λ with 95 % intervals over seeds (reports.stats.interval): the object's mean |jerk|, its path length
    over the straight line, and the action jitter. ``runs``: trajectories.per_run; ``jitter``: {λ: per-seed}."""
    lams = sorted(set(runs["action_l2"]) | set(jitter), key=float)
    panels = [("jerk", "object mean |jerk| (m/s³)"), ("path_ratio", "object path / straight line"),
              ("jitter", "action jitter (mean squared Δa)")]
    f, axes = plt.subplots(1, 3, figsize=(11.5, 3.4))
    for ax, (k, title) in zip(axes, panels):
        for i, lam in enumerate(lams):
            x = jitter.get(lam) if k == "jitter" else runs.loc[runs["action_l2"] == lam, k].to_numpy(float)
            x = np.asarray([] if x is None else x, float)
            x = x[np.isfinite(x)]
            if not len(x):
                continue
            p, lo, hi = interval(x, cfg)
            err = None if not np.isfinite(lo) else [[p - lo], [hi - p]]
            ax.errorbar([i], [p], yerr=err, fmt="o", color=_lam_color(lam), capsize=4, ms=6)
            ax.scatter(np.full(len(x), i + 0.18), x, color=_lam_color(lam), s=10, alpha=0.5)
        ax.set_xticks(range(len(lams)))
        ax.set_xticklabels([lam_units(lam, "\n") for lam in lams], fontsize=8)
        ax.set_title(title, fontsize=10)
        ax.set_ylim(bottom=0)
    n = runs.groupby("action_l2").size()
    agg = aggregate_name(int(n.min()) if len(n) else 1, cfg)
    f.suptitle(f"Smoothness per λ, {TASK_LABEL[fig.task]}: {agg} over seeds with its 95 % "
               f"{'trimmed ' if agg == 'IQM' else ''}t interval, seeds as dots", fontsize=10)
    f.tight_layout()
    return save(f, out / fig.name, formats)
