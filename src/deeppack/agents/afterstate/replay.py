"""The afterstate trainer's replay: ``(features, target)`` samples in preallocated arrays."""

from __future__ import annotations

import numpy as np


class SampleReplay:
    """A ring buffer of regression samples ``(x, y)`` with uniform sampling.

    Args:
        cap: samples kept; the oldest are overwritten first.
        n_features: ``F``, the length of one feature vector.

    Attributes:
        x: ``(cap, F)`` float32 afterstate features (rows ``0 .. n - 1`` are filled).
        y: ``(cap,)`` float32 regression targets.
        n: samples stored (at most ``cap``).
        i: the next row to write.
    """

    def __init__(self, cap: int, n_features: int) -> None:
        self.x = np.zeros((cap, n_features), np.float32)
        self.y = np.zeros(cap, np.float32)
        self.cap, self.n, self.i = cap, 0, 0

    def add(self, x: np.ndarray, y: np.ndarray) -> None:
        """Store ``K`` samples: ``x`` ``(K, F)``, ``y`` ``(K,)`` (cast to float32)."""
        for k in range(len(y)):
            self.x[self.i], self.y[self.i] = x[k], y[k]
            self.i = (self.i + 1) % self.cap
            self.n = min(self.n + 1, self.cap)

    def sample(self, rng: np.random.Generator, b: int) -> tuple[np.ndarray, np.ndarray]:
        """``b`` samples drawn uniformly with replacement: ``(b, F)`` and ``(b,)`` float32."""
        idx = rng.integers(self.n, size=b)
        return self.x[idx], self.y[idx]
