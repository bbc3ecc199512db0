"""The exact online-optimal policy for independent items, acting on the tables of
:func:`deeppack.solvers.online.online_values` (a reference, not a shipped agent)."""

from __future__ import annotations

import numpy as np

from ..solvers.online import placement_masks
from .base import Policy


class OnlineOptimalPolicy(Policy):
    """Acts greedily on exact tables from :func:`online_values`: an optimal online policy for
    the distribution they were computed for (a reference, not a shipped agent: 5 x 5 tables take
    3.4 GB)."""

    name = "online-optimum"
    description = "exact online-optimal policy for independent items (DP tables)"

    def __init__(self, width: int, height: int, tables: list[np.ndarray]) -> None:
        self.width, self.height, self.tables = width, height, tables
        self._masks: dict[tuple[int, int], np.ndarray] = {}
        self._t = 0

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (the item count is kept from reset to reset, not from the bin)."""
        self._t = 0

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        free, w, h = self.decode(observation)
        H, W = free.shape
        codec = self.codec(free, action_mask)
        skip = codec.skip
        t = min(self._t + 1, len(self.tables) - 1)  # the afterstate has t items seen
        self._t += 1
        if w == 0:
            return skip
        bits = 1 << np.arange(W * H, dtype=np.int64)
        g = int((free.ravel().astype(np.int64) * bits).sum())
        V = self.tables[t]
        if (w, h) not in self._masks:
            self._masks[(w, h)] = placement_masks(W, H, [(w, h)])[0]
        best, action = float(V[g]), skip
        for m in self._masks[(w, h)].tolist():
            if g & m == m:
                v = w * h / (W * H) + float(V[g & ~m])
                if v > best + 1e-7:  # the lowest set bit of m is its top-left cell
                    best, action = v, (m & -m).bit_length() - 1
        return action
