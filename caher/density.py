"""Curiosity: replay trajectories by the rank of their complementary density (CAHER, after
Zhao & Tresp's curiosity-driven prioritisation).

A trajectory's feature is its achieved-goal sequence, (T+1) x goal_dim flattened. A Gaussian
mixture scores it; densities are normalised over the buffer (eq. 9), the complement 1 - rho
(eq. 10) is ranked, and a trajectory is drawn with probability proportional to its rank: the
rarest most likely, the most common still > 0.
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


def normalised_density(log_density: np.ndarray) -> np.ndarray:
    """Eq. 9, ``rho_i = p_i / sum_n p_n``, computed from log densities without overflow."""
    z = np.exp(log_density - np.max(log_density))
    return z / z.sum()


def rank_probabilities(log_density: np.ndarray) -> np.ndarray:
    """Sampling probabilities ∝ dense rank of the complementary density ``1 - rho`` (eq. 10).

    Ranks run from 1 (most common) to K (rarest), so every trajectory keeps p > 0. The ranking is
    taken on ``-log p``, which orders trajectories exactly as ``1 - rho`` does but without the
    ties that rounding ``rho`` to 0 would create in float arithmetic.
    """
    ranks = rankdata(-np.asarray(log_density, np.float64), method="dense")
    return ranks / ranks.sum()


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
    """Per-store log densities of stored trajectories and the probabilities derived from them."""

    def __init__(self, kind: str = "bayesian", n_components: int = 3, max_fit: int = 2000, seed: int = 0,
                 covariance: str = "diag", fit_on: tuple[str, ...] | None = None):
        make_model(kind, n_components, seed, covariance)  # validate early
        self.kind, self.n_components, self.max_fit, self.seed = kind, n_components, max_fit, seed
        self.covariance = covariance
        self.fit_on = fit_on  # store names the model is fitted on (None: all); all are scored
        self.model = None
        self.rng = np.random.default_rng(seed)
        self.logp: dict[str, np.ndarray] = {}
        self.size: dict[str, int] = {}  # trajectories stored per store
        self._probs: dict[str, np.ndarray] = {}
        self.fits = 0

    def _score(self, feats: np.ndarray) -> np.ndarray:
        if self.model is None:
            return np.zeros(len(feats))
        return self.model.score_samples(feats)

    def insert(self, which: str, slots: np.ndarray, store) -> None:
        """Score newly stored trajectories with the current model (Algorithm 1, line 13)."""
        arr = self.logp.setdefault(which, np.zeros(store.max_episodes))
        arr[slots] = self._score(trajectory_features(store.ag[slots]))
        self.size[which] = store.size
        self._probs.pop(which, None)

    def probs(self, which: str) -> np.ndarray | None:
        if which not in self.logp:
            return None
        if which not in self._probs:
            self._probs[which] = rank_probabilities(self.logp[which][: self.size[which]])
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
        return {"logp": {k: torch.from_numpy(v.copy()) for k, v in self.logp.items()}, "fits": self.fits,
                "rng": self.rng.bit_generator.state}

    def load_state_dict(self, d: dict, stores: dict) -> None:
        self.fits = int(d["fits"]) - 1 if d["fits"] else 0
        if d["fits"]:
            self.refit(stores)  # sklearn models are not stored (no pickles): rebuild from the data
        self.logp = {k: v.numpy().copy() for k, v in d["logp"].items()}
        self.rng.bit_generator.state = d["rng"]
        self._probs.clear()
