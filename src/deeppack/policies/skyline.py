"""Skyline Bottom-Left (Jylanki, "A Thousand Ways to Pack the Bin", 2010).

A skyline packer stacks items from one side of the bin and remembers only the skyline: for each
column, how deep the deepest placed item reaches. An item rests on the skyline (as low as the
highest skyline cell under it allows) and the cells it bridges over are wasted. Candidate
positions are those whose left edge is at the left end of a skyline segment, or whose right edge
is at the right end of one (a segment is a maximal run of columns of equal skyline height); the
chosen one puts the item's far edge the least deep, ties to the smallest column. When no
candidate fits, the item is skipped, even if it would fit in a wasted pocket.

Orientation. ``rectpack`` and Jylanki stack upwards from the bottom of a y-up frame; here row 0
is the top, and the skyline grows downwards from row 0 (the y-up frame mirrored top to bottom:
their bottom-left is our top-left, their "lowest top side" our "shallowest bottom row"; PE is
invariant under the mirror).

State. None: the skyline is read off the observed grid (column ``c``'s height is one past its
deepest occupied cell). Under skyline play the two agree, and on any other grid the placement
is still feasible: every cell deeper than the skyline is free.

Cross-check. This is ``rectpack`` 0.2.2's ``SkylineBl`` (``rotation=False``, no waste
management): candidates at segment left ends and right-aligned to segment right ends, fitness
``y + h``, ``min`` over candidates in increasing x, so ties go to the smallest x;
``tests/test_baselines.py`` pins equal placements. Jylanki's C++ ``SkylineBinPack`` tries only
left-aligned positions and breaks ties by the narrowest segment, so it can differ.

Rotation (``skyline-rot`` = ``SkylineBL(rotation=True)``). ``rectpack``'s ``SkylineBl`` with
``rot=True`` appends the turned item's candidates (only when ``w != h``) after the item's own and
takes the smallest far edge ``y + h`` over all, ties to the first: the item as it arrives, then the
smallest column (:func:`skyline_position_turning`; equal placements pinned in
``tests/test_rotation_heuristics.py``).
"""

from __future__ import annotations

import numpy as np

from .base import Policy
from .stateful import check_rotation_mask


def skyline_heights(free: np.ndarray) -> np.ndarray:
    """``(W,)`` int64: for each column, one past its deepest occupied row (0 when empty)."""
    H = free.shape[0]
    occ = free[::-1] == 0  # rows from the bottom
    return np.where(occ.any(axis=0), H - occ.argmax(axis=0), 0).astype(np.int64)


def skyline_position(free: np.ndarray, w: int, h: int) -> tuple[int, int] | None:
    """Where Skyline-BL puts a ``w x h`` item: ``(row, col)``, or ``None`` when it does not fit.

    Args:
        free: ``(H, W)`` uint8, 1 = free.
        w, h: the item's width (columns) and height (rows).
    """
    H, W = free.shape
    if w > W or h > H:
        return None
    sky = skyline_heights(free).tolist()
    starts = [0] + [c for c in range(1, W) if sky[c] != sky[c - 1]]  # segment left ends
    ends = starts[1:] + [W]  # one past segment right ends
    cands = {s for s in starts if s + w <= W} | {e - w for e in ends if e >= w}
    best, best_rest = -1, H
    for c in sorted(cands):  # increasing column: strict < keeps the smallest on ties
        rest = max(sky[c : c + w])  # the row the item rests on
        if rest + h <= H and (best < 0 or rest < best_rest):
            best, best_rest = c, rest
    return None if best < 0 else (best_rest, best)


def skyline_position_turning(free: np.ndarray, w: int, h: int) -> tuple[int, int, int] | None:
    """Where Skyline-BL with rotation puts a ``w x h`` item: ``(row, col, orientation)``, or
    ``None`` when it fits in neither orientation.

    ``rectpack``'s ``SkylineBl`` with ``rot=True``: the candidates of the item as it arrives, then
    (unless square) those of the turned item, all scored by the far edge ``row + height`` as
    placed; the smallest wins, ties to the item as it arrives, then the smallest column.
    """
    best = None
    for o, (iw, ih) in enumerate(((w, h), (h, w)) if w != h else ((w, h),)):
        pos = skyline_position(free, iw, ih)
        if pos is not None and (best is None or pos[0] + ih < best[0]):
            best = (pos[0] + ih, pos[0], pos[1], o)
    return None if best is None else best[1:]


class SkylineBL(Policy):
    """Skyline Bottom-Left, mirrored to top-left (``rectpack`` ``SkylineBl``).

    Args:
        rotation: turn items as ``rectpack``'s ``SkylineBl`` with ``rot=True`` does
            (:func:`skyline_position_turning`); then it needs an env with ``rotation=True``.
    """

    name = "skyline"
    description = "Skyline bottom-left (mirrored to top-left; rectpack SkylineBl)"

    def __init__(self, rotation: bool = False) -> None:
        self.rotation = bool(rotation)
        if rotation:
            self.name = self.name + "-rot"
            self.description = self.description + "; turns items (rotation=True)"

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        free, w, h = self.decode(observation)
        codec = self.codec(free, action_mask)
        if self.rotation:
            check_rotation_mask(self.name, codec)
        if action_mask is not None:
            action_mask = self.mask_for(free, w, h, action_mask)  # checks its shape and values
        if w == 0:
            return codec.skip
        turning = skyline_position_turning if self.rotation else skyline_position
        pos = turning(free, w, h)
        if pos is None:
            return codec.skip
        a = codec.encode(*pos)
        if action_mask is not None and not action_mask[a]:
            return codec.skip  # cannot happen on a grid the env made; never act infeasibly
        return a
