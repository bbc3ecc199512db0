"""Grid-scan policies: first fit, max contact, bottom-left fill and uniform random over feasible
placements. All four accept irregular items (masks, an env with ``items="polyomino"``)."""

from __future__ import annotations

import numpy as np

from .. import grid as G
from ..types import Item
from .base import Policy


class FirstFit(Policy):
    """The first feasible action in the env's action order (row-major, top-left first)."""

    name = "first-fit"
    description = "first feasible cell in action order (row-major from the top-left)"

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        free, item = self.decode_item(observation)
        mask = self.mask_for_item(free, item, action_mask)
        feasible = np.flatnonzero(mask[:-1])  # every orientation's block, as the env orders them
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
        free, item = self.decode_item(observation)
        return self.act_item(free, item, action_mask)

    def act_item(self, free: np.ndarray, item: Item | None, action_mask: np.ndarray | None) -> int:
        """:meth:`act` on an observation already decoded (:meth:`decode_item`): what a strong
        agent's stream gate calls, so the observation is read once."""
        mask = self.mask_for_item(free, item, action_mask)
        codec = self.codec(free, mask)
        H, W = free.shape
        if item is None:
            return codec.skip
        best, action = -1, codec.skip
        for o in range(codec.orientations):  # with rotation, the turned item too
            placed = item.quarter(o)
            iw, ih = placed.width, placed.height
            nr, nc = H - ih + 1, W - iw + 1
            if nr <= 0 or nc <= 0:
                continue
            feasible = codec.feasible(mask, o)[:nr, :nc]
            if not feasible.any():
                continue
            if placed.rectangular:
                contact = contact_scores(free, iw, ih)
            else:  # boundary unit edges of the mask touching occupied cells or walls
                contact = G.mask_contact_map(free, placed.mask)[:nr, :nc]
            # Row-major argmax over (nr, nc) = lowest action index among the best.
            scores = np.where(feasible, contact, -1)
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
        free, item = self.decode_item(observation)
        mask = self.mask_for_item(free, item, action_mask)
        feasible = np.flatnonzero(mask[:-1])
        return int(self._rng.choice(feasible)) if feasible.size else self.codec(free, mask).skip


class BottomLeftFill(Policy):
    """Bottom-left fill on the grid: the feasible placement (any orientation, holes included)
    whose cells lie lowest, then leftmost.

    "Lowest" is the item's cells' summed row, smallest first: as in the MaxRects module, the
    reference's bottom is row 0 here (the frame mirrored top to bottom), so items sink towards
    row 0 by their cells, not their bounding box (an L-shape sits on its foot); ties go to the
    smallest summed column, then to the first in action order. For a rectangle without rotation
    this is first fit; with irregular items and rotation it is not.
    """

    name = "bottom-left-fill"
    description = "feasible placement whose cells sit lowest (towards row 0), then leftmost"

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        free, item = self.decode_item(observation)
        mask = self.mask_for_item(free, item, action_mask)
        codec = self.codec(free, mask)
        if item is None:
            return codec.skip
        best: tuple[int, int, int] | None = None
        for o in range(codec.orientations):
            placed = item.quarter(o)
            rows, cols = np.nonzero(codec.feasible(mask, o))
            if rows.size == 0:
                continue
            dr, dc = np.nonzero(placed.mask)
            n = dr.size
            row_sum = n * rows + int(dr.sum())
            col_sum = n * cols + int(dc.sum())
            k = int(np.lexsort((col_sum, row_sum))[0])  # rows are row-major: ties keep order
            cand = (int(row_sum[k]), int(col_sum[k]), codec.encode(rows[k], cols[k], o))
            if best is None or cand < best:
                best = cand
        return codec.skip if best is None else best[2]
