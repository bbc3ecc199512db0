"""Shelf packers: Shelf First Fit and Shelf Next Fit (Jylanki 2010).

The bin is filled with shelves: full-width strips stacked one after the other from row 0. Items
on a shelf stand side by side from column 0, each at the shelf's first row. The last shelf is
open: its height is that of its tallest item and grows when a taller item joins it (as long as
the bin allows). An item that does not fit goes to a new shelf opened right past the last one,
if the item's height fits in the rows left; otherwise it is skipped (even when it would fit in
the unused space of a shelf).

- **Shelf Next Fit** (``shelf-next-fit``) tries only the last shelf before opening a new one; the
  earlier shelves are closed for good.
- **Shelf First Fit** (``shelf``) tries every shelf in order, the first one first, and takes the
  first where the item fits: an earlier shelf if the item is not taller than it and the shelf
  has the width left, the last one up to the rows left in the bin.

This is Jylanki's ``ShelfBinPack`` (``ShelfNextFit`` / ``ShelfFirstFit``, waste map off) with
rotation off: there the first shelf starts empty with height 0 and only the last shelf may
grow. No Python package implements it reliably, so ``tests/test_baselines.py`` pins it with
hand-drawn cases and with the calibration figures measured with his C++ code.

Orientation. Jylanki stacks shelves upwards from the bottom of a y-up frame and puts an item at
``(shelf.currentX, shelf.startY)``; here shelves stack downwards from row 0 (the frame mirrored
top to bottom: his bottom-left is our top-left) and an item goes to row ``startY``, column
``currentX``. PE is invariant under the mirror.

Rotation. ``rotation=True`` (``shelf-rot``, ``shelf-next-fit-rot``) follows his ``ShelfBinPack``
as published, which always considers turns: a shelf accepts the item when it fits in either
orientation, his ``RotateToShelf`` rule picks the orientation, and a new shelf takes the item
long side horizontal (:meth:`ShelfFirstFit._choose_turning`). ``rectpack`` has no shelf packer,
so ``tests/test_rotation_heuristics.py`` pins these with hand-drawn cases.

State. The shelves (first row, height, used width) follow the policy's own placements. When the
observed grid is not the one predicted, the policy starts over with one empty shelf right past
the deepest occupied row (everything past it is free).
"""

from __future__ import annotations

import numpy as np

from .stateful import Position, StatefulHeuristic


class ShelfFirstFit(StatefulHeuristic):
    """Shelf First Fit: the first shelf the item fits, else a new shelf; see the module."""

    name = "shelf"
    description = "Shelf First Fit: first shelf with room, else open a new shelf (Jylanki)"
    next_fit = False
    """Try only the last shelf (Shelf Next Fit)."""

    def __init__(self, rotation: bool = False) -> None:
        super().__init__(rotation)
        self._shelves: list[list[int]] = []  # [first row, height, used width], in stacking order
        self._bin = (0, 0)  # (W, H)
        self._chosen = -1  # index of the shelf chosen; len(shelves) opens a new one
        self._start = 0  # a new shelf's starting height

    def _resync(self, free: np.ndarray) -> None:
        H, W = free.shape
        rows = np.flatnonzero((free == 0).any(axis=1))
        start = int(rows[-1]) + 1 if rows.size else 0
        self._bin = (W, H)
        self._shelves = [[start, 0, 0]]

    def _choose(self, free: np.ndarray, w: int, h: int) -> Position | None:
        if self.rotation:
            return self._choose_turning(w, h)
        W, H = self._bin
        shelves = self._shelves
        last = len(shelves) - 1
        for i in [last] if self.next_fit else range(len(shelves)):
            y, sh, x = shelves[i]
            room = H - y if i == last else sh  # only the last shelf may grow
            if x + w <= W and h <= room:
                self._chosen = i
                return y, x
        y, sh, _ = shelves[last]
        if y + sh + h <= H:
            self._chosen = last + 1
            self._start = h
            return y + sh, 0
        return None

    def _choose_turning(self, w: int, h: int) -> Position | None:
        """Jylanki's ``ShelfBinPack::Insert`` with turns: a shelf takes the item if it fits in
        either orientation (``FitsOnShelf``); it is then turned by his ``RotateToShelf`` rule
        (turn a wide item that does not fit the shelf's width or is shorter than the shelf, turn
        a tall item taller than the shelf when it fits the width lying down). A new shelf takes
        the item with its long side horizontal when that fits the bin's width."""
        W, H = self._bin
        shelves = self._shelves
        last = len(shelves) - 1
        for i in [last] if self.next_fit else range(len(shelves)):
            y, sh, x = shelves[i]
            room = H - y if i == last else sh  # only the last shelf may grow
            if (x + w <= W and h <= room) or (x + h <= W and w <= room):
                turn = (
                    (w > h and w > W - x) or (w > h and w < sh) or (w < h and h > sh and h <= W - x)
                )
                self._chosen = i
                return y, x, int(turn)
        turn = w < h and h <= W  # the long side horizontal
        ph = w if turn else h
        y, sh, _ = shelves[last]
        if y + sh + ph <= H:
            self._chosen = last + 1
            self._start = ph
            return y + sh, 0, int(turn)
        return None

    def _commit(self, row: int, col: int, w: int, h: int) -> None:
        if self._chosen == len(self._shelves):
            self._shelves.append([row, max(self._start, h), w])
        else:
            shelf = self._shelves[self._chosen]
            shelf[1] = max(shelf[1], h)
            shelf[2] += w


class ShelfNextFit(ShelfFirstFit):
    """Shelf Next Fit: the last shelf if the item fits there, else a new shelf; see the module."""

    name = "shelf-next-fit"
    description = "Shelf Next Fit: current shelf if it has room, else open a new one (Jylanki)"
    next_fit = True
