"""Grid-scan policies: first fit, max contact and uniform random over feasible placements."""

from __future__ import annotations

import numpy as np

from .. import grid as G
from .base import Policy


class FirstFit(Policy):
    """The first feasible action in the env's action order (row-major, top-left first)."""

    name = "first-fit"
    description = "first feasible cell in action order (row-major from the top-left)"

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        free, w, h = self.decode(observation)
        mask = self.mask_for(free, w, h, action_mask)
        feasible = np.flatnonzero(mask[:-1])
        return int(feasible[0]) if feasible.size else free.size


class MaxContact(Policy):
    """The feasible placement whose item edges touch the most occupied cells or bin walls.

    Ties go to the first in action order (lowest row, then lowest column).
    """

    name = "max-contact"
    description = "feasible placement touching the most occupied cells or walls"

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        free, w, h = self.decode(observation)
        mask = self.mask_for(free, w, h, action_mask)
        feasible = mask[:-1].astype(bool)
        if not feasible.any():
            return free.size
        score = np.where(feasible, G.contact_map(free, w, h).ravel(), -1)
        return int(np.argmax(score))


class RandomPolicy(Policy):
    """Uniform over feasible placements; skips only when nothing fits."""

    name = "random"
    description = "uniform random feasible placement"

    def __init__(self, seed: int | None = 0) -> None:
        self._seed = seed
        self._rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self._rng = np.random.default_rng(seed)

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        free, w, h = self.decode(observation)
        mask = self.mask_for(free, w, h, action_mask)
        feasible = np.flatnonzero(mask[:-1])
        return int(self._rng.choice(feasible)) if feasible.size else free.size
