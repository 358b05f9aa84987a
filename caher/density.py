"""Curiosity: replay trajectories by the rank of their complementary density (CAHER, after
Zhao & Tresp's curiosity-driven prioritisation).

A trajectory's feature is its achieved-goal sequence, (T+1) x goal_dim flattened. A Gaussian
mixture scores it; densities are normalised over the buffer (eq. 9), the complement 1 - rho
(eq. 10) is ranked, and a trajectory is drawn with probability proportional to its rank: the
rarest most likely, the most common still > 0.

One ranking over the whole buffer R u D (eq. 9 normalises over all N stored trajectories, and
"all the trajectories are ranked"): the dense ranks are computed jointly over the agent and the
demo trajectories, so a demo and an agent trajectory of equal density get the same rank. The
batch still takes its demo:agent split from ``demos.ratio`` (the paper's 1:1), so each part's
sampling probabilities are its own trajectories' joint ranks renormalised within the part:
``P(i | part) = rank_i / sum_{j in part} rank_j``. The ranks of the other part change only the
spread within a part (e.g. demos all rarer than every agent trajectory get ranks K_a+1..K and so
are drawn nearly uniformly among themselves), never the share of the part. ``caher.ranking=per_part``
ranks each part on its own instead (:func:`per_part_rank_probabilities`), so the rarest demo and the
rarest agent trajectory each get their part's top rank whatever the other part holds.
"""

from __future__ import annotations

import logging
import time
import warnings

import numpy as np
import torch
from scipy.stats import rankdata

log = logging.getLogger("caher")


def trajectory_features(ag: np.ndarray) -> np.ndarray:
    """(E, T+1, d) achieved goals -> (E, (T+1)*d) float64 features (float32 fits can fail on the
    near-constant coordinates of an object resting on the table)."""
    return ag.reshape(ag.shape[0], -1).astype(np.float64)


def complementary_ranks(log_density: np.ndarray) -> np.ndarray:
    """Dense ranks of the complementary density ``1 - rho`` (eq. 10), from 1 (most common) to K
    (rarest), so every trajectory keeps p > 0 (Zhao & Tresp's code ranks from 0 and so never
    replays the most common one). The ranking is taken on ``-log p``, which orders trajectories
    exactly as ``1 - rho`` does but without the ties that rounding ``rho`` to 0 would create in
    float arithmetic."""
    return rankdata(-np.asarray(log_density, np.float64), method="dense")


def rank_probabilities(log_density: np.ndarray) -> np.ndarray:
    """Sampling probabilities ∝ dense rank of the complementary density (one ranking, one part)."""
    ranks = complementary_ranks(log_density)
    return ranks / ranks.sum()


def joint_rank_probabilities(log_density: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per-part probabilities from ONE ranking over all parts' trajectories (see the module doc):
    ranks computed jointly on the concatenation, then renormalised within each part."""
    names = [k for k in log_density if len(log_density[k])]
    if not names:
        return {k: np.zeros(0) for k in log_density}
    ranks = complementary_ranks(np.concatenate([log_density[k] for k in names]))
    out, start = {k: np.zeros(0) for k in log_density}, 0
    for k in names:
        r = ranks[start:start + len(log_density[k])]
        out[k], start = r / r.sum(), start + len(r)
    return out


def per_part_rank_probabilities(log_density: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per-part probabilities from one ranking per part (:func:`rank_probabilities` on each part alone)."""
    return {k: rank_probabilities(v) if len(v) else np.zeros(0) for k, v in log_density.items()}


RANKINGS = {"joint": joint_rank_probabilities, "per_part": per_part_rank_probabilities}


# Variance floor (m^2) added to every component: (3 mm)^2, far below the spread of trajectories
# but enough to keep components of coordinates that barely move (an untouched object) well-posed.
REG_COVAR = 1e-5


def make_model(kind: str, n_components: int, seed: int, covariance: str = "diag"):
    from sklearn.mixture import BayesianGaussianMixture, GaussianMixture

    if kind == "bayesian":
        return BayesianGaussianMixture(n_components=n_components, weight_concentration_prior_type="dirichlet_distribution",
                                       covariance_type=covariance, max_iter=100, reg_covar=REG_COVAR, random_state=seed)
    if kind == "gmm":
        return GaussianMixture(n_components=n_components, covariance_type=covariance, max_iter=100, reg_covar=REG_COVAR,
                               random_state=seed)
    raise ValueError(f"caher.density_model={kind!r} is unknown: use bayesian or gmm")


class CuriosityPrioritiser:
    """Per-store log densities of stored trajectories and the probabilities derived from them
    (one joint ranking over every store, renormalised per store: :func:`joint_rank_probabilities`; or one
    ranking per store with ``ranking="per_part"``)."""

    def __init__(self, kind: str = "bayesian", n_components: int = 3, max_fit: int = 2000, seed: int = 0,
                 covariance: str = "diag", fit_on: tuple[str, ...] | None = None, ranking: str = "joint"):
        make_model(kind, n_components, seed, covariance)  # validate early
        ranking = getattr(ranking, "value", ranking)
        if ranking not in RANKINGS:
            raise ValueError(f"caher.ranking={ranking!r} is unknown: use {' or '.join(RANKINGS)}")
        self.rank_fn = RANKINGS[ranking]
        self.kind, self.n_components, self.max_fit, self.seed = kind, n_components, max_fit, seed
        self.covariance = covariance
        self.fit_on = fit_on  # store names the model is fitted on (None: all); all are scored
        self.model = None
        self.rng = np.random.default_rng(seed)
        self.logp: dict[str, np.ndarray] = {}
        self.size: dict[str, int] = {}  # trajectories stored per store
        self._probs: dict[str, np.ndarray] = {}
        self.fits = 0
        self._fit_rng: dict | None = None  # generator state before the last fit's subsample

    def _score(self, feats: np.ndarray) -> np.ndarray:
        if self.model is None:
            return np.zeros(len(feats))
        return self.model.score_samples(feats)

    def insert(self, which: str, slots: np.ndarray, store) -> None:
        """Score newly stored trajectories with the current model (Algorithm 1, line 13)."""
        arr = self.logp.setdefault(which, np.zeros(store.max_episodes))
        arr[slots] = self._score(trajectory_features(store.ag[slots]))
        self.size[which] = store.size
        self._probs.clear()  # the ranking is joint: a new trajectory can move every store's ranks

    def probs(self, which: str) -> np.ndarray | None:
        if which not in self.logp:
            return None
        if not self._probs:
            self._probs = self.rank_fn({k: v[: self.size[k]] for k, v in self.logp.items()})
        return self._probs[which]

    def refit(self, stores: dict) -> dict[str, float]:
        """Refit on the trajectories of the stores named in ``fit_on`` (all when None; subsampled
        to ``max_fit``), then rescore every store's trajectories with the new model."""
        t0 = time.perf_counter()
        stores = {k: s for k, s in stores.items() if s is not None and s.size > 0}
        self.size.update({k: s.size for k, s in stores.items()})
        fit = [s for k, s in stores.items() if self.fit_on is None or k in self.fit_on]
        if not fit:
            return {}
        feats = np.concatenate([trajectory_features(s.ag[: s.size]) for s in fit])
        if len(feats) < self.n_components:
            return {}
        self._fit_rng = self.rng.bit_generator.state  # what a restore needs to redraw this fit's subsample
        if len(feats) > self.max_fit:
            feats = feats[self.rng.choice(len(feats), self.max_fit, replace=False)]
        model = make_model(self.kind, self.n_components, self.seed + self.fits, self.covariance)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # ConvergenceWarning on tiny or degenerate buffers
            try:
                model.fit(feats)
            except ValueError as e:  # ill-conditioned data: keep the last model rather than stop the run
                log.warning("density refit failed (%s); keeping the previous model", str(e).splitlines()[0][:120])
                return {"time/density_fit_s": time.perf_counter() - t0, "density/refit_failed": 1.0}
        self.model, self.fits = model, self.fits + 1
        t_fit = time.perf_counter() - t0
        for k, s in stores.items():
            arr = self.logp.setdefault(k, np.zeros(s.max_episodes))
            arr[: s.size] = self._score(trajectory_features(s.ag[: s.size]))
        self._probs.clear()
        return {"time/density_fit_s": t_fit, "time/density_total_s": time.perf_counter() - t0}

    def state_dict(self) -> dict:
        d = {"logp": {k: torch.from_numpy(v.copy()) for k, v in self.logp.items()}, "fits": self.fits,
             "rng": self.rng.bit_generator.state}
        if self._fit_rng is not None:
            d["fit_rng"] = self._fit_rng
        return d

    def load_state_dict(self, d: dict, stores: dict) -> None:
        """Rebuild the last model from the stored trajectories (sklearn models are not stored: no pickles).
        The refit redraws the last fit's subsample from the generator state saved before it, so the model
        is the same one, then the generator continues from where it was saved. (The trainer checkpoints at
        the end of an epoch, after the refit, with the stores unchanged since; older checkpoints without
        ``fit_rng`` rebuild with the current generator, which differs once fits are subsampled.)"""
        self.fits = int(d["fits"]) - 1 if d["fits"] else 0
        if d["fits"]:
            if "fit_rng" in d:
                self.rng.bit_generator.state = d["fit_rng"]
            self.refit(stores)
        self.logp = {k: v.numpy().copy() for k, v in d["logp"].items()}
        self.size.update({k: s.size for k, s in stores.items() if s is not None and k in self.logp})
        self.rng.bit_generator.state = d["rng"]
        self._probs.clear()
