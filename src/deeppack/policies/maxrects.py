"""MaxRects packers (Jylanki, "A Thousand Ways to Pack the Bin", 2010): BSSF, BL and CP.

The free space is kept as the list of all *maximal* free rectangles (free rectangles not inside
another free rectangle). An item goes to the corner of the free rectangle its rule scores best;
every free rectangle the item overlaps is then split into up to four maximal pieces (left,
right, below, above) and rectangles contained in another are pruned. The list is exactly the set
of maximal free rectangles of the grid, so a MaxRects packer always places an item when it fits
anywhere; it skips only when nothing fits.

Orientation. ``rectpack`` and Jylanki use a y-up frame with the origin at the bottom-left and put
an item at a free rectangle's bottom-left corner. Here row 0 is the top: a rectangle is
``(x, y, w, h)`` with ``x`` its first column and ``y`` its first **row**, i.e. the y-up frame
mirrored top to bottom. Their "bottom-left" is our top-left, their "bottom-most" our top-most;
the mirror maps every packing to a packing with the same PE, and the placements here are the
mirror images of ``rectpack``'s, position by position.

Tie-breaking. ``rectpack`` 0.2.2 (``newPacker(mode=PackingMode.Online, bin_algo=PackingBin.BFF,
pack_algo=MaxRectsBssf / MaxRectsBl, rotation=False)``) takes ``min`` over its free list, so a
tie goes to the first free rectangle **in list order**, and that order depends on the history:
a split replaces a rectangle in place by its pieces in the order left, right, top, bottom
(y-up), pruning keeps the survivors' order. This module keeps the same ordered list (built from
its own placements; rebuilt from the grid when the grid is not the one it predicted), so the
placements of BSSF and BL are ``rectpack``'s exactly (``tests/test_baselines.py`` pins it).
Jylanki's C++ ``MaxRectsBinPack`` differs: he breaks BSSF ties by the long-side leftover and BL
ties by the smaller x, and orders his list otherwise (swap-removes, pieces appended);
``rectpack`` does none of this, and neither do BSSF and BL here. ``rectpack`` has no Contact
Point rule, so :class:`MaxRectsCP` follows Jylanki, list order included.

Rotation (``rotation=True``, or the names ``maxrects-bssf-rot``, ``maxrects-bl-rot``,
``maxrects-cp-rot``; an env with ``rotation=True``). ``rectpack`` 0.2.2 with ``rotation=True``
chains the candidates orientation first: every free rectangle the item fits as it arrives, in
list order, then every one it fits turned, and takes ``min`` of the score, so a tie goes to the
item as it arrives. Its BL score is ``y + h`` with the orientation's own height (the far edge,
which the turn changes), its BSSF score the shorter leftover side of the turned size. BSSF and
BL here do exactly that (``tests/test_rotation_heuristics.py`` pins equal placements and
orientations episode by episode). Jylanki's C++ interleaves instead (per free rectangle: upright,
then flipped), which breaks ties otherwise; :class:`MaxRectsCP`, his rule, keeps his order, and
his contact score, which counts a wall once when the item spans the bin from wall to wall
(:func:`jylanki_contact`): with a fixed size that shifts every candidate alike, but the two
orientations of one item can differ by it.
"""

from __future__ import annotations

import numpy as np

from .simple import contact_scores
from .stateful import Position, StatefulHeuristic, occupied_runs

Rect = tuple[int, int, int, int]
"""``(x, y, w, h)``: first column, first row, width, height."""


def _inside(a: Rect, b: Rect) -> bool:
    """Whether rectangle ``a`` lies inside rectangle ``b``."""
    return (
        a[0] >= b[0] and a[1] >= b[1] and a[0] + a[2] <= b[0] + b[2] and a[1] + a[3] <= b[1] + b[3]
    )


def _pieces(r: Rect, x: int, y: int, x2: int, y2: int) -> tuple[Rect | None, ...]:
    """The parts of free rectangle ``r`` left of, right of, past the far row of and before the
    near row of the item spanning columns ``x .. x2 - 1`` and rows ``y .. y2 - 1`` (``None``
    where empty); ``r`` must overlap the item."""
    rx, ry, rw, rh = r
    rr, rb = rx + rw, ry + rh
    return (
        (rx, ry, x - rx, rh) if x > rx else None,
        (x2, ry, rr - x2, rh) if x2 < rr else None,
        (rx, y2, rw, rb - y2) if y2 < rb else None,
        (rx, ry, rw, y - ry) if y > ry else None,
    )


def _overlaps(r: Rect, x: int, y: int, x2: int, y2: int) -> bool:
    return r[0] < x2 and r[0] + r[2] > x and r[1] < y2 and r[1] + r[3] > y


def split_free_rects(
    rects: list[Rect], x: int, y: int, w: int, h: int, order: str = "rectpack"
) -> list[Rect]:
    """The maximal free rectangles after placing the item ``(x, y, w, h)``, in list order.

    Args:
        rects: the current maximal free rectangles, in list order (no one inside another).
        x, y, w, h: the placed item (first column, first row, width, height).
        order: whose list order to keep, ``"rectpack"`` (0.2.2) or ``"jylanki"`` (his C++
            ``MaxRectsBinPack::PlaceRect``, current upstream). Both give the same set.

    ``"rectpack"``: a rectangle the item overlaps is replaced, in place, by its pieces left of,
    right of, past the far row of and before the near row of the item (``rectpack``'s left,
    right, top, bottom); then every piece inside another rectangle of the list is dropped. (As
    in ``rectpack``, two equal pieces would both go; splitting maximal rectangles never makes
    any. Only pieces need the test: a rectangle the item does not overlap stays maximal.)

    ``"jylanki"``: scanning the list, an overlapped rectangle is removed by moving the last one
    into its slot (and that one is scanned next); its pieces, in the order before the near row,
    past the far row, left, right, join a list of new pieces unless inside a piece of an
    earlier rectangle, and evict such pieces they contain (the evicted slot takes the last of
    the earlier pieces, whose slot takes the last piece). Then each surviving old rectangle, in
    order, drops the new pieces inside it (a dropped slot takes the last new piece), and the
    new pieces are appended.
    """
    x2, y2 = x + w, y + h
    if order == "rectpack":
        out: list[Rect] = []
        pieces: list[int] = []  # indices into out
        for r in rects:
            if not _overlaps(r, x, y, x2, y2):
                out.append(r)
                continue
            for p in _pieces(r, x, y, x2, y2):
                if p is not None:
                    pieces.append(len(out))
                    out.append(p)
        drop = {j for j in pieces if any(i != j and _inside(out[j], o) for i, o in enumerate(out))}
        return [r for j, r in enumerate(out) if j not in drop]
    if order != "jylanki":
        raise ValueError(f"order must be 'rectpack' or 'jylanki', got {order!r}")
    old = list(rects)
    new: list[Rect] = []
    i = 0
    while i < len(old):
        r = old[i]
        if not _overlaps(r, x, y, x2, y2):
            i += 1
            continue
        last = len(new)  # pieces of earlier rectangles: new[:last]
        left, right, far, near = _pieces(r, x, y, x2, y2)
        for p in (near, far, left, right):
            if p is None:
                continue
            k, kept = 0, True
            while k < last:
                if _inside(p, new[k]):
                    kept = False
                    break
                if _inside(new[k], p):
                    last -= 1
                    new[k] = new[last]
                    new[last] = new[-1]
                    new.pop()
                else:
                    k += 1
            if kept:
                new.append(p)
        old[i] = old[-1]
        old.pop()
    for o in old:
        j = 0
        while j < len(new):
            if _inside(new[j], o):
                new[j] = new[-1]
                new.pop()
            else:
                j += 1
    return old + new


def maximal_free_rects(free: np.ndarray, order: str = "rectpack") -> list[Rect]:
    """All maximal free rectangles of a ``(H, W)`` grid (1 = free).

    Built by splitting the whole bin by the grid's occupied runs, row by row (the list order is
    this construction's, not any packing history's).
    """
    H, W = free.shape
    rects: list[Rect] = [(0, 0, W, H)]
    if free.all():
        return rects
    for r, c, length in occupied_runs(free):
        rects = split_free_rects(rects, c, r, length, 1, order)
    return rects


class MaxRects(StatefulHeuristic):
    """Base class: the ordered list of maximal free rectangles; subclasses score them."""

    name = "maxrects"
    description = ""
    order = "rectpack"
    """Free-list order, which decides ties: see :func:`split_free_rects`."""

    def __init__(self, rotation: bool = False) -> None:
        super().__init__(rotation)
        self._rects: list[Rect] = []

    def _resync(self, free: np.ndarray) -> None:
        self._rects = maximal_free_rects(free, self.order)

    def _choose(self, free: np.ndarray, w: int, h: int) -> Position | None:
        if not self.rotation or w == h:
            fits = [r for r in self._rects if r[2] >= w and r[3] >= h]
            if not fits:
                return None
            x, y, _, _ = fits[self._pick(fits, free, w, h)]
            return (y, x, 0) if self.rotation else (y, x)
        return self._choose_turning(free, w, h)

    def _choose_turning(self, free: np.ndarray, w: int, h: int) -> Position | None:
        """``rectpack``'s order with rotation: every free rectangle the item fits as it arrives,
        in list order, then every one it fits turned; the best score wins, ties to the first."""
        best: tuple[float, int, int, int] | None = None  # (score, row, col, orientation)
        for o, (iw, ih) in enumerate(((w, h), (h, w))):
            fits = [r for r in self._rects if r[2] >= iw and r[3] >= ih]
            if not fits:
                continue
            k = self._pick(fits, free, iw, ih)
            score = self._score(fits[k], free, iw, ih)
            if best is None or score < best[0]:
                best = (score, fits[k][1], fits[k][0], o)
        return None if best is None else best[1:]

    def _score(self, rect: Rect, free: np.ndarray, w: int, h: int) -> float:
        """The rule's score of a ``w x h`` item at ``rect``'s corner (lower is better): what
        compares the two orientations."""
        raise NotImplementedError

    def _commit(self, row: int, col: int, w: int, h: int) -> None:
        self._rects = split_free_rects(self._rects, col, row, w, h, self.order)

    def _pick(self, fits: list[Rect], free: np.ndarray, w: int, h: int) -> int:
        """Index into ``fits`` (the rectangles the item fits, in list order, at least one)."""
        raise NotImplementedError


def jylanki_contact(free: np.ndarray, w: int, h: int) -> np.ndarray:
    """Jylanki's ``ContactPointScoreNode`` of a ``w x h`` item at every top-left cell,
    ``(H-h+1, W-w+1)`` int (empty when the item does not fit the bin): unit edges against
    occupied cells, plus ``h`` when it touches a side wall and ``w`` when it touches the top or
    bottom wall, once each even when it spans the bin wall to wall (where
    :func:`~deeppack.policies.simple.contact_scores` counts both walls)."""
    H, W = free.shape
    if w > W or h > H:
        return np.zeros((0, 0), np.int64)
    scores = np.asarray(contact_scores(free, w, h), np.int64)
    return scores - (h if w == W else 0) - (w if h == H else 0)


class MaxRectsBSSF(MaxRects):
    """MaxRects, Best Short Side Fit: the free rectangle whose shorter leftover side is smallest.

    Score ``min(rect_w - w, rect_h - h)``; ties go to the first rectangle in list order
    (``rectpack``'s ``MaxRectsBssf``; Jylanki breaks ties by the longer leftover side first).
    The item goes to the rectangle's top-left cell (``rectpack``'s bottom-left, mirrored).
    """

    name = "maxrects-bssf"
    description = "MaxRects, best short side fit (rectpack MaxRectsBssf)"

    def _pick(self, fits: list[Rect], free: np.ndarray, w: int, h: int) -> int:
        scores = [min(rw - w, rh - h) for _, _, rw, rh in fits]
        return scores.index(min(scores))

    def _score(self, rect: Rect, free: np.ndarray, w: int, h: int) -> float:
        return min(rect[2] - w, rect[3] - h)


class MaxRectsBL(MaxRects):
    """MaxRects, Bottom-Left (mirrored: top-left): the placement whose far edge is nearest row 0.

    ``rectpack``'s ``MaxRectsBl`` minimises ``y + h`` (y-up: the top side lowest); with the item's
    ``h`` fixed that is the smallest first row ``y``. Ties go to the first rectangle in list
    order: ``rectpack`` keys its ``min`` on ``y + h`` alone, although its docstring says "smallest
    x" (Jylanki's C++ does break ties by the smaller x). We follow ``rectpack``'s code.
    """

    name = "maxrects-bl"
    description = "MaxRects, bottom-left (mirrored to top-left; rectpack MaxRectsBl)"

    def _pick(self, fits: list[Rect], free: np.ndarray, w: int, h: int) -> int:
        rows = [ry for _, ry, _, _ in fits]
        return rows.index(min(rows))

    def _score(self, rect: Rect, free: np.ndarray, w: int, h: int) -> float:
        return rect[1] + h  # rectpack's y + h: the far edge, which the turn changes


class MaxRectsCP(MaxRects):
    """MaxRects, Contact Point: the placement touching the most occupied cells and bin walls.

    Candidates are the corners of the maximal free rectangles the item fits (Jylanki's
    ``RectContactPointRule``); the score is the number of unit edges of the item's boundary
    against an occupied cell or a wall (:func:`~deeppack.policies.simple.contact_scores`, i.e.
    :func:`deeppack.grid.contact_map`). Jylanki counts a wall once when the item spans the bin
    from wall to wall; with the item's size fixed that shifts every candidate's score alike.

    ``rectpack`` has no contact point rule; Jylanki's C++ ``MaxRectsBinPack`` is the reference,
    so this class keeps *his* free-list order (``order = "jylanki"``, see
    :func:`split_free_rects`) and breaks ties, as he does, to the first rectangle in that list.
    The order matters: with ``rectpack``'s order the same rule scores 93.0 % instead of 93.7 %
    on ``paper-5x5`` (ties are frequent on small grids).
    """

    name = "maxrects-cp"
    description = "MaxRects, contact point: corner touching the most items and walls (Jylanki)"
    order = "jylanki"

    def _pick(self, fits: list[Rect], free: np.ndarray, w: int, h: int) -> int:
        if len(fits) == 1:
            return 0
        scores = contact_scores(free, w, h)  # (H-h+1, W-w+1); every fitting corner is inside
        s = [int(scores[ry, rx]) for rx, ry, _, _ in fits]
        return s.index(max(s))

    def _choose_turning(self, free: np.ndarray, w: int, h: int) -> Position | None:
        """Jylanki's ``FindPositionForNewNodeContactPoint`` with rotation: per free rectangle in
        list order, the item as it arrives, then turned; the first strictly higher score wins.
        His score counts a wall once when the item spans the bin from wall to wall
        (:func:`jylanki_contact`), which differs between the two orientations."""
        sizes = ((w, h), (h, w))
        maps = [jylanki_contact(free, iw, ih) for iw, ih in sizes]
        best, pos = -1, None
        for rx, ry, rw, rh in self._rects:
            for o, (iw, ih) in enumerate(sizes):
                if rw >= iw and rh >= ih and maps[o][ry, rx] > best:
                    best, pos = int(maps[o][ry, rx]), (ry, rx, o)
        return pos
