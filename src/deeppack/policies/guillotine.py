"""Guillotine packer, Best Short Side Fit with Shorter-Axis Split (Jylanki 2010).

The free space is a list of disjoint free rectangles ("sections"). An item goes to the corner of
the section whose shorter leftover side is smallest (BSSF); the section is then cut in two by a
straight cut through the item's edge: along the section's shorter axis (SAS), and each new
section is merged with any section it forms a rectangle with. A guillotine packer can skip an
item that fits in the grid but in no single section.

Orientation. ``rectpack`` and Jylanki use a y-up frame with the origin at the bottom-left and put
the item at a section's bottom-left corner. Here a section is ``[x, y, w, h]`` with ``x`` its
first column and ``y`` its first **row** (row 0 = top): the y-up frame mirrored top to bottom, so
their bottom-left is our top-left, "above the item" is our "below the item", and PE is
invariant under the mirror.

Cross-check and tie-breaking. This is ``rectpack`` 0.2.2's ``GuillotineBssfSas`` with its default
section merging (``rotation=False``), step by step:

- selection: ``min`` over the section list of ``min(sw - w, sh - h)``; ties go to the first
  section in list order;
- the chosen section is removed; SAS: if ``sw < sh`` the cut is horizontal (the section past
  the item's far row keeps the full width, the one beside the item has the item's height),
  otherwise vertical (the one past the far row has the item's width, the one beside keeps the
  full height); the far-row section is added before the side one;
- adding a section first joins it with every section it forms a rectangle with (same columns and
  touching rows, or same rows and touching columns), repeatedly until nothing joins, removing
  those; then it is appended at the end of the list.

``tests/test_baselines.py`` pins equal placements. Jylanki's C++ ``GuillotineBinPack`` differs:
his SAS cuts horizontally when ``sw <= sh`` (``rectpack``, and we, cut a square section
vertically), he takes a perfect fit at once, and his optional merge runs one pass over pairs
after each insert. The square-section rule alone matters: with ``sw <= sh`` the same packer
scores 93.7 % instead of 92.9 % on ``paper-5x5`` (5000 episodes), the likely reason an earlier
independent measurement's "~94 %" for this rule (his code and ``rectpack``) sits above ours.

Rotation (``guillotine-bssf-sas-rot``). ``rectpack`` with ``rot=True`` scores every section for
the item as it arrives, then every section for it turned, and takes the smallest fit, ties to the
first (so to the item as it arrives); the chosen section is split for the size as placed. Equal
placements and orientations are pinned in ``tests/test_rotation_heuristics.py``.

State. The section list follows the policy's own placements (it cannot be read off the grid);
when the observed grid is not the one predicted, the list is rebuilt as a disjoint cover of the
free cells (row runs stacked into rectangles), see
:class:`~deeppack.policies.stateful.StatefulHeuristic`.
"""

from __future__ import annotations

import numpy as np

from .stateful import Position, StatefulHeuristic

Section = list[int]
"""``[x, y, w, h]``: first column, first row, width, height."""


def _join(a: Section, b: Section) -> bool:
    """``rectpack``'s ``Rectangle.join``: grow ``a`` in place to ``a | b`` when that is a
    rectangle; return whether it was."""
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    if bx >= ax and by >= ay and bx + bw <= ax + aw and by + bh <= ay + ah:  # a contains b
        return True
    if ax >= bx and ay >= by and ax + aw <= bx + bw and ay + ah <= by + bh:  # b contains a
        a[:] = b
        return True
    if ay > by + bh or ay + ah < by or ax > bx + bw or ax + aw < bx:  # apart (touching counts)
        return False
    if ax == bx and aw == bw:
        y0, y1 = min(ay, by), max(ay + ah, by + bh)
        a[1], a[3] = y0, y1 - y0
        return True
    if ay == by and ah == bh:
        x0, x1 = min(ax, bx), max(ax + aw, bx + bw)
        a[0], a[2] = x0, x1 - x0
        return True
    return False


def free_cover(free: np.ndarray) -> list[Section]:
    """Disjoint rectangles covering the free cells: each row's free runs, stacked downwards while
    the run below spans the same columns; ordered by first row, then first column."""
    H, W = free.shape
    if free.all():
        return [[0, 0, W, H]]
    pad = np.zeros((H, W + 2), dtype=np.int8)
    pad[:, 1:-1] = free != 0
    d = np.diff(pad, axis=1)
    done: list[Section] = []
    open_: dict[tuple[int, int], Section] = {}
    for r in range(H):
        starts = np.flatnonzero(d[r] == 1).tolist()
        ends = np.flatnonzero(d[r] == -1).tolist()
        runs = set(zip(starts, ends, strict=True))
        for key in list(open_):
            if key not in runs:
                done.append(open_.pop(key))
        for s, e in zip(starts, ends, strict=True):
            if (s, e) in open_:
                open_[(s, e)][3] += 1
            else:
                open_[(s, e)] = [s, r, e - s, 1]
    done += open_.values()
    return sorted(done, key=lambda s: (s[1], s[0]))


class GuillotineBssfSas(StatefulHeuristic):
    """Guillotine, best short side fit, shorter-axis split, merging (``rectpack``
    ``GuillotineBssfSas``); see the module docstring. ``rotation=True`` turns items as
    ``rectpack`` with ``rot=True`` does (both orientations scored; ties to the item as it
    arrives), in an env with ``rotation=True``."""

    name = "guillotine-bssf-sas"
    description = "Guillotine, best short side fit, shorter-axis split (rectpack GuillotineBssfSas)"

    def __init__(self, rotation: bool = False) -> None:
        super().__init__(rotation)
        self._sections: list[Section] = []
        self._chosen = -1

    def _resync(self, free: np.ndarray) -> None:
        self._sections = free_cover(free)

    def _choose(self, free: np.ndarray, w: int, h: int) -> Position | None:
        # rectpack with rot=True: every section for the item as it arrives, then every section
        # for it turned; the smallest fit wins, ties to the first (so to the item as it arrives).
        sizes = ((w, h), (h, w)) if self.rotation else ((w, h),)
        best, best_fit, best_o = -1, 0, 0
        for o, (iw, ih) in enumerate(sizes):
            for i, (_, _, sw, sh) in enumerate(self._sections):
                if iw <= sw and ih <= sh:
                    fit = min(sw - iw, sh - ih)
                    if best < 0 or fit < best_fit:
                        best, best_fit, best_o = i, fit, o
        self._chosen = best
        if best < 0:
            return None
        x, y, _, _ = self._sections[best]
        return (y, x, best_o) if self.rotation else (y, x)

    def _commit(self, row: int, col: int, w: int, h: int) -> None:
        x, y, sw, sh = self._sections.pop(self._chosen)
        if sw < sh:  # horizontal cut: the far-row section keeps the full width
            if h < sh:
                self._add([x, y + h, sw, sh - h])
            if w < sw:
                self._add([x + w, y, sw - w, h])
        else:  # vertical cut: the side section keeps the full height
            if h < sh:
                self._add([x, y + h, w, sh - h])
            if w < sw:
                self._add([x + w, y, sw - w, sh])

    def _add(self, section: Section) -> None:
        """``rectpack``'s ``_add_section`` with merging."""
        plen = 0
        while self._sections and plen != len(self._sections):
            plen = len(self._sections)
            self._sections = [s for s in self._sections if not _join(section, s)]
        self._sections.append(section)
