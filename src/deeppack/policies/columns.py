"""Columns: stack each item on an item of its own width, for streams cut into strips.

A strip cut splits the bin into full-height strips and each strip into pieces, so the pieces of
one strip share its width and their heights add up to the bin's. Stacking every item under the
fullest column of its width that holds it rebuilds the strips; an item whose width has no
column with room starts a new column at the top, in the leftmost place it fits. When neither is
possible, max contact places it.

``orient`` says which way the strips run: ``"columns"`` (vertical strips, the ``strip``
generator's), ``"rows"`` (the same rule in the transposed bin: items of one height side by side,
for ``turned:strip``), or ``"stream"`` (the default): rows while the items seen this episode
have had fewer distinct heights than widths (the pieces of a horizontal strip share its
height), else columns. Stacks are found from the placements made this episode that the grid
still shows occupied, so a change of orientation mid-episode keeps what was placed, and an
``act`` without its step (or a grid the rule did not make) misleads nothing.

Rectangles only, placed as they arrive (with rotation allowed it never turns an item).
"""

from __future__ import annotations

import numpy as np

from .. import grid as G
from .base import Policy
from .simple import MaxContact

ORIENTS = ("stream", "columns", "rows")


class Columns(Policy):
    """Stack each item under the fullest column of its own width that holds it; else start a
    column at the top, leftmost; else max contact (module docstring).

    Args:
        orient: ``"stream"`` (default), ``"columns"`` or ``"rows"``.
    """

    name = "columns"
    description = (
        "stack each item under the fullest column of its width (strip cuts), else a new column "
        "at the top, else max contact; orient from the stream"
    )

    def __init__(self, orient: str = "stream") -> None:
        if orient not in ORIENTS:
            raise ValueError(f"orient must be one of {', '.join(ORIENTS)}, got {orient!r:.40}")
        self.orient = orient
        self._fallback = MaxContact()
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self._placed: list[tuple[int, int, int, int]] = []  # (row, col, w, h) this episode
        self._widths: set[int] = set()
        self._heights: set[int] = set()

    def _rows(self) -> bool:
        if self.orient != "stream":
            return self.orient == "rows"
        return len(self._heights) < len(self._widths)

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        free, item = self.decode_item(observation)
        mask = self.mask_for_item(free, item, action_mask)  # a given mask checked
        codec = self.codec(free, mask)
        self.sync(free)
        if item is None:
            return codec.skip
        if not item.rectangular:
            raise ValueError(
                "columns packs rectangles only; the item is irregular (a mask): use "
                "first-fit, max-contact, bottom-left-fill, random or a strong agent"
            )
        w, h = item
        self.see(w, h)
        spot = self.spot(free, w, h)
        if spot is None:
            action = int(self._fallback.act_item(free, item, mask))
            at = codec.decode(action)
            if at is not None:  # max contact may turn it, where the env allows turns
                turned = codec.orientation(action) % 2
                self.record(*at, *((h, w) if turned else (w, h)))
            return action
        self.record(*spot, w, h)
        return codec.encode(*spot)

    def sync(self, free: np.ndarray) -> None:
        """Start a new episode on an empty bin after a placement; forget the placements whose
        cells are free again: such a placement was never made (an act without its step) or is
        not what the grid shows, so stacks are found on the grid's occupied cells only."""
        if free.all() and self._placed:
            self.reset()
        self._placed = [
            p for p in self._placed if not free[p[0] : p[0] + p[3], p[1] : p[1] + p[2]].any()
        ]

    def see(self, w: int, h: int) -> None:
        """Count a ``w x h`` item as seen this episode (for ``orient="stream"``)."""
        self._widths.add(w)
        self._heights.add(h)

    def record(self, row: int, col: int, w: int, h: int) -> None:
        """Note a ``w x h`` placement at ``(row, col)`` made this episode."""
        self._placed.append((row, col, w, h))

    def spot(self, free: np.ndarray, w: int, h: int) -> tuple[int, int] | None:
        """Where the rule puts a ``w x h`` item in the bin ``free``, ``None`` when it neither
        stacks nor starts a column (max contact's turn)."""
        return self._spot(free, w, h, self._rows())

    def depth(self, spot: tuple[int, int]) -> int:
        """How far down its column a :meth:`spot` lies (0: a new column at the top)."""
        return spot[1] if self._rows() else spot[0]

    def _spot(self, free: np.ndarray, w: int, h: int, rows: bool) -> tuple[int, int] | None:
        """Where the rule puts a ``w x h`` item (in the bin), or ``None``."""
        f, iw, ih = (free.T, h, w) if rows else (free, w, h)
        FH, FW = f.shape
        if iw > FW or ih > FH:
            return None
        best = None  # (row, col) in the frame: under the fullest column of this width
        for r, c, pw, ph in self._placed:
            if rows:
                r, c, pw, ph = c, r, ph, pw
            y = r + ph
            fits = pw == iw and y + ih <= FH and (best is None or y > best[0])
            if fits and f[y : y + ih, c : c + iw].all():
                best = (y, c)
        if best is None:
            top = np.flatnonzero(G.feasible_map(f, iw, ih)[0])
            if top.size == 0:
                return None
            best = (0, int(top[0]))
        return (best[1], best[0]) if rows else best
