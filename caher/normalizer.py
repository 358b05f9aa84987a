"""Running mean/std normaliser for observations and goals, as in the original HER code."""

from __future__ import annotations

import numpy as np
import torch


class Normalizer:
    """``(x - mean) / max(std, eps)``, clipped to ``[-clip, clip]``; statistics in float64."""

    def __init__(self, size: int, eps: float = 0.01, clip: float = 5.0):
        self.size, self.eps, self.clip = size, eps, clip
        self.sum = np.zeros(size, np.float64)
        self.sumsq = np.zeros(size, np.float64)
        self.count = 0
        self.mean = np.zeros(size, np.float32)
        self.std = np.ones(size, np.float32)
        self._torch: dict[torch.device, tuple[torch.Tensor, torch.Tensor]] = {}

    def update(self, x: np.ndarray) -> None:
        x = np.asarray(x, np.float64).reshape(-1, self.size)
        self.sum += x.sum(0)
        self.sumsq += np.square(x).sum(0)
        self.count += x.shape[0]
        self._recompute()

    def _recompute(self) -> None:
        mean = self.sum / max(self.count, 1)
        var = np.maximum(self.eps**2, self.sumsq / max(self.count, 1) - np.square(mean))
        self.mean = mean.astype(np.float32)
        self.std = np.sqrt(var).astype(np.float32)
        self._torch.clear()

    def normalize(self, x: np.ndarray) -> np.ndarray:
        return np.clip((x - self.mean) / self.std, -self.clip, self.clip)

    def normalize_t(self, x: torch.Tensor) -> torch.Tensor:
        dev = x.device
        if dev not in self._torch:
            self._torch[dev] = (torch.as_tensor(self.mean, device=dev), torch.as_tensor(self.std, device=dev))
        mean, std = self._torch[dev]
        return ((x - mean) / std).clamp_(-self.clip, self.clip)

    def state_dict(self) -> dict:
        return {
            "sum": torch.from_numpy(self.sum.copy()),
            "sumsq": torch.from_numpy(self.sumsq.copy()),
            "count": int(self.count),
            "eps": float(self.eps),
            "clip": float(self.clip),
        }

    def load_state_dict(self, d: dict) -> None:
        self.sum = d["sum"].numpy().astype(np.float64).copy()
        self.sumsq = d["sumsq"].numpy().astype(np.float64).copy()
        self.count = int(d["count"])
        self.eps, self.clip = float(d["eps"]), float(d["clip"])
        self._recompute()
