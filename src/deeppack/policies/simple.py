"""Grid-scan policies: first fit, max contact and uniform random over feasible placements."""

from __future__ import annotations

import numpy as np

from .base import Policy


class FirstFit(Policy):
    """The first feasible action in the env's action order (row-major, top-left first)."""

    name = "first-fit"
    description = "first feasible cell in action order (row-major from the top-left)"

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        free, w, h = self.decode(observation)
        mask = self.mask_for(free, w, h, action_mask)
        feasible = np.flatnonzero(mask[:-1])  # both orientations' blocks, as the env orders them
        return int(feasible[0]) if feasible.size else self.codec(free, mask).skip


def contact_scores(free: np.ndarray, item_width: int, item_height: int) -> np.ndarray:
    """:func:`deeppack.grid.contact_map` at the feasible positions, faster.

    Args:
        free: ``(H, W)`` uint8, 1 = free.
        item_width, item_height: the item's size, at most the bin's.

    Returns:
        ``(H - h + 1, W - w + 1)`` int32: at top-left ``(r, c)``, the occupied or wall cells in the
        ring around the item (its ``(h + 2) x (w + 2)`` box minus the four corners and the item).
        Equal to ``contact_map`` wherever the item fits (the item's own cells are then free);
        meaningless elsewhere.
    """
    H, W = free.shape
    w, h = item_width, item_height
    blocked = np.ones((H + 2, W + 2), dtype=np.int32)  # walls count as blocked
    np.subtract(1, free, out=blocked[1:-1, 1:-1], casting="unsafe")
    sat = np.zeros((H + 3, W + 3), dtype=np.int32)
    np.cumsum(blocked, axis=0, out=sat[1:, 1:])
    np.cumsum(sat[1:, 1:], axis=1, out=sat[1:, 1:])
    nr, nc = H - h + 1, W - w + 1
    box = (
        sat[h + 2 : h + 2 + nr, w + 2 : w + 2 + nc]
        - sat[:nr, w + 2 : w + 2 + nc]
        - sat[h + 2 : h + 2 + nr, :nc]
        + sat[:nr, :nc]
    )
    corners = (
        blocked[:nr, :nc]
        + blocked[:nr, w + 1 : w + 1 + nc]
        + blocked[h + 1 : h + 1 + nr, :nc]
        + blocked[h + 1 : h + 1 + nr, w + 1 : w + 1 + nc]
    )
    return box - corners


class MaxContact(Policy):
    """The feasible placement whose item edges touch the most occupied cells or bin walls.

    Ties go to the first in action order (lowest row, then lowest column).
    """

    name = "max-contact"
    description = "feasible placement touching the most occupied cells or walls"

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        free, w, h = self.decode(observation)
        mask = self.mask_for(free, w, h, action_mask)
        codec = self.codec(free, mask)
        H, W = free.shape
        if w == 0:
            return codec.skip
        best, action = -1, codec.skip
        for o in range(codec.orientations):  # with rotation, the turned item too
            iw, ih = (h, w) if o else (w, h)
            nr, nc = H - ih + 1, W - iw + 1
            if nr <= 0 or nc <= 0:
                continue
            feasible = codec.feasible(mask, o)[:nr, :nc]
            if not feasible.any():
                continue
            # Row-major argmax over (nr, nc) = lowest action index among the best.
            scores = np.where(feasible, contact_scores(free, iw, ih), -1)
            k = int(np.argmax(scores))
            if scores.flat[k] > best:  # ties keep the item as it arrives
                best, action = int(scores.flat[k]), codec.encode(*divmod(k, nc), o)
        return action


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
        return int(self._rng.choice(feasible)) if feasible.size else self.codec(free, mask).skip
