"""Heuristics for the env's stream options, seeing what the agent sees: a lookahead of the next
items, a buffer to choose from, several open bins (:class:`deeppack.stream.StreamPackEnv`).

Each policy reads its option's observation with :func:`read_view` (how many items or bins it
shows follows from the observation's channels and the mask's length) and answers with the
option's action (:class:`~deeppack.types.ActionCodec`, :class:`~deeppack.types.BufferCodec`,
:class:`~deeppack.types.BinsCodec`).

- lookahead: ``lookahead-max-contact`` and ``lookahead-maxrects-bssf``, max contact and MaxRects
  best short side fit with a one-item lookahead rule: among the current item's placements (and
  skip) take the one that leaves the most area placeable for the current and the next item
  together (the next item fits the afterstate or not), ties broken by the rule's score of the
  two placements; with nothing ahead, the plain rule.
- buffer: "place the buffer item with the best score": ``buffer-largest-area`` (the largest
  buffer item that fits, by max contact), ``buffer-bssf`` (best short side fit over every buffer
  item and free rectangle), ``buffer-max-contact`` (most contact over every buffer item and
  cell). When nothing fits, the largest buffer item is discarded.
- bins: ``bins-next-fit``, ``bins-first-fit``, ``bins-best-fit``, the online bin-selection
  classics with MaxRects BSSF inside each bin (``rectpack``'s ``PackingMode.Online`` with
  ``PackingBin.BNF / BFF / BBF`` and ``MaxRectsBssf``, no rotation: the same bins used, pinned in
  ``tests/test_stream.py``). A fresh bin is used only when the item fits no bin in use; when
  every open bin is in use and none fits, the fullest is closed (next fit: its one bin).
  ``bins-max-contact``: the fullest open bin the item fits, at its max-contact placement (the
  bin rule of ``bins-agent`` with max contact inside; no reference implementation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import grid as G
from ..types import ActionCodec, BinsCodec, BufferCodec
from .base import Policy
from .maxrects import Rect, maximal_free_rects, split_free_rects
from .simple import contact_scores

Size = tuple[int, int]


@dataclass
class StreamView:
    """An option's observation taken apart."""

    bins: list[np.ndarray]
    """The bins shown, ``(H, W)`` uint8 each (1 = free): one, or the open bins."""
    items: list[Size | None]
    """The items to choose from: the current item, or the buffer's (``None``: empty slot)."""
    upcoming: list[Size]
    """The lookahead's items, in stream order (the stream's end cuts it short)."""
    mask: np.ndarray
    """The action mask."""
    rotation: bool

    @property
    def cell(self) -> ActionCodec:
        H, W = self.bins[0].shape
        return ActionCodec(W, H, self.rotation)


def read_view(observation: np.ndarray, action_mask: np.ndarray | None, mode: str) -> StreamView:
    """Take an observation of ``mode`` (``"lookahead"``, ``"buffer"`` or ``"bins"``) apart.

    Raises:
        ValueError: no mask, or an observation and mask that are not of the mode's layout.
    """
    from ..limits import check_bin

    obs = np.asarray(observation)
    if obs.ndim != 3 or obs.shape[0] < 2:
        raise ValueError(f"observation must be a (C, H, W) array with C >= 2, got {obs.shape}")
    check_bin(obs.shape[2], obs.shape[1], "observation's bin")
    if obs.dtype.kind not in "biuf":
        raise ValueError(f"observation must be numeric 0 / 1, got dtype {obs.dtype}")
    if obs.dtype.kind != "b" and not ((obs == 0) | (obs == 1)).all():
        bad = obs[(obs != 0) & (obs != 1)].ravel()[0]
        raise ValueError(f"observation cells must be 0 or 1, got {bad!r}")
    if action_mask is None:
        raise ValueError(f"a {mode} policy needs the env's action mask")
    mask = np.asarray(action_mask)
    if mask.dtype.kind not in "biuf" or not ((mask == 0) | (mask == 1)).all():
        raise ValueError("action mask values must be 0 or 1")
    C, H, W = obs.shape
    n, WH = mask.shape[0] if mask.ndim == 1 else -1, W * H
    if mode == "lookahead":
        if n not in (WH + 1, 2 * WH + 1):
            raise ValueError(f"mask of length {n} is not a lookahead mask for a {W} x {H} bin")
        k, rotation = 1, n == 2 * WH + 1
    elif mode in ("buffer", "bins"):
        if n > 0 and n % (WH + 1) == 0:
            k, rotation = n // (WH + 1), False
        elif n > 0 and n % (2 * WH + 1) == 0:
            k, rotation = n // (2 * WH + 1), True
        else:
            raise ValueError(f"mask of length {n} is not a {mode} mask for a {W} x {H} bin")
    else:
        raise ValueError(f"unknown stream mode {mode!r}")
    if mode == "bins":
        bins_, first, shown = [obs[b] for b in range(k)], k, 1
    else:
        bins_, first, shown = [obs[0]], 1, k
    if first + shown > C:
        raise ValueError(f"observation has {C} channels, a {mode} of {k} needs {first + shown}")
    images = [G.item_from_image(obs[c]) for c in range(first, C)]
    for c, (w, h) in zip(range(first, C), images, strict=True):
        if int((obs[c] == 0).sum()) != w * h or not (obs[c][:h, :w] == 0).all():
            raise ValueError(f"observation's item channel {c} is not a top-left rectangle of zeros")
    items = [None if s == (0, 0) else s for s in images[:shown]]
    upcoming = [s for s in images[shown:] if s != (0, 0)]
    bins_ = [np.asarray(b, np.uint8) for b in bins_]
    return StreamView(bins_, items, upcoming, mask.astype(np.int8), rotation)


def _bssf(rects: list[Rect], w: int, h: int) -> tuple[int, int] | None:
    """``(score, index)`` of the best short side fit of a ``w x h`` item (first on ties)."""
    best = None
    for i, (_, _, rw, rh) in enumerate(rects):
        if rw >= w and rh >= h:
            s = min(rw - w, rh - h)
            if best is None or s < best[0]:
                best = (s, i)
    return best


def _contact_best(free: np.ndarray, w: int, h: int) -> tuple[int, int, int] | None:
    """``(contact, row, col)`` of the max-contact placement (first in row-major order)."""
    H, W = free.shape
    if w > W or h > H:
        return None
    return _contact_argmax(free, w, h, G.feasible_map(free, w, h))


def _contact_argmax(
    free: np.ndarray, w: int, h: int, feasible: np.ndarray
) -> tuple[int, int, int] | None:
    """``(contact, row, col)`` of the most contact among the ``feasible`` top-left cells (a
    map of the bin's shape; first in row-major order), or ``None`` when none is."""
    H, W = free.shape
    feasible = feasible[: H - h + 1, : W - w + 1]
    if not feasible.any():
        return None
    scores = np.where(feasible, contact_scores(free, w, h), -1)
    k = int(np.argmax(scores))
    r, c = divmod(k, W - w + 1)
    return int(scores.flat[k]), r, c


# ---------------------------------------------------------------------------- lookahead
class LookaheadPolicy(Policy):
    """Base of the lookahead heuristics; ``rule`` scores a placement (higher is better)."""

    rule = "max-contact"

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        view = read_view(observation, action_mask, "lookahead")
        free, item = view.bins[0], view.items[0]
        codec = view.cell
        if item is None:
            return codec.skip
        nxt = view.upcoming[0] if view.upcoming else None
        w, h = item
        best_key, best_action = None, codec.skip
        if nxt is not None and self._best(free, *nxt) is not None:  # skip keeps the next's room
            best_key = (nxt[0] * nxt[1], -np.inf)
        for o in range(codec.orientations if w != h else 1):
            iw, ih = (h, w) if o else (w, h)
            rows, cols = np.nonzero(codec.feasible(view.mask, o))
            for r, c, score in self._candidates(free, iw, ih, rows, cols):
                value, total = iw * ih, score
                if nxt is not None:
                    after = G.place(free, iw, ih, r, c)
                    follow = self._best(after, *nxt)
                    if follow is not None:
                        value += nxt[0] * nxt[1]
                        total += follow
                key = (value, total)
                if best_key is None or key > best_key:
                    best_key, best_action = key, codec.encode(r, c, o)
        return best_action

    def _candidates(self, free, w, h, rows, cols):
        raise NotImplementedError

    def _best(self, free: np.ndarray, w: int, h: int) -> float | None:
        raise NotImplementedError


class LookaheadMaxContact(LookaheadPolicy):
    """Max contact with a one-item lookahead (see the module docstring)."""

    name = "lookahead-max-contact"
    description = "max contact, choosing so the next item still fits (lookahead env option)"

    def _candidates(self, free, w, h, rows, cols):
        if rows.size == 0:
            return []
        scores = contact_scores(free, w, h)[rows, cols]
        return [(int(r), int(c), float(s)) for r, c, s in zip(rows, cols, scores, strict=True)]

    def _best(self, free, w, h):
        found = _contact_best(free, w, h)
        return None if found is None else float(found[0])


class LookaheadBSSF(LookaheadPolicy):
    """MaxRects best short side fit with a one-item lookahead: candidates are the top-left
    corners of the maximal free rectangles the item fits, scored ``-min leftover side``."""

    name = "lookahead-maxrects-bssf"
    description = "MaxRects BSSF, choosing so the next item still fits (lookahead env option)"

    def _candidates(self, free, w, h, rows, cols):
        ok = np.zeros(free.shape, bool)
        ok[rows, cols] = True
        out, seen = [], set()
        for x, y, rw, rh in maximal_free_rects(free):
            if rw >= w and rh >= h and ok[y, x] and (y, x) not in seen:
                seen.add((y, x))
                out.append((y, x, -float(min(rw - w, rh - h))))
        return out

    def _best(self, free, w, h):
        found = _bssf(maximal_free_rects(free), w, h)
        return None if found is None else -float(found[0])


# ---------------------------------------------------------------------------- buffer
class LookaheadColumns(Policy):
    """``columns`` on the current item, the strips' orientation read from the items seen this
    episode and those the lookahead shows (``orient`` as ``columns``')."""

    name = "lookahead-columns"
    description = "columns, orientation from the items seen and shown (lookahead env option)"

    def __init__(self, orient: str = "stream") -> None:
        from .columns import Columns

        self._columns = Columns(orient)

    def reset(self, seed: int | None = None) -> None:
        self._columns.reset()

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        view = read_view(observation, action_mask, "lookahead")
        self._columns.sync(view.bins[0])
        for w, h in view.upcoming:
            self._columns.see(w, h)
        return self._columns.act(np.asarray(observation)[:2], action_mask)


class BufferPolicy(Policy):
    """Base of the buffer heuristics: ``_pick`` returns ``(slot, row, col, orientation)``."""

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        view = read_view(observation, action_mask, "buffer")
        H, W = view.bins[0].shape
        codec = BufferCodec(W, H, len(view.items), view.rotation)
        choice = self._pick(view, codec)
        if choice is not None:
            a = codec.encode(*choice)
            if view.mask[a]:
                return a
        held = [(it[0] * it[1], -i) for i, it in enumerate(view.items) if it is not None]
        if not held:
            return codec.discard(0)
        return codec.discard(-max(held)[1])  # nothing fits: discard the largest item

    def _options(self, view: StreamView, codec: BufferCodec):
        """``(slot, orientation, w, h, feasible map)`` of every buffer item that fits."""
        cell = view.cell
        for i, it in enumerate(view.items):
            if it is None:
                continue
            block = view.mask[i * codec.block : (i + 1) * codec.block]
            for o in range(cell.orientations if it[0] != it[1] else 1):
                feasible = cell.feasible(block, o)
                if feasible.any():
                    w, h = (it[1], it[0]) if o else it
                    yield i, o, w, h, feasible

    def _pick(self, view: StreamView, codec: BufferCodec):
        raise NotImplementedError

    def _best_contact(self, view: StreamView, codec: BufferCodec, key) -> tuple | None:
        """``(slot, row, col, orientation)`` of the best buffer item by ``key(area, contact)``,
        each item at its max-contact cell (ties: the lowest slot, then row-major)."""
        best = None
        for i, o, w, h, feasible in self._options(view, codec):
            contact, r, c = _contact_argmax(view.bins[0], w, h, feasible)
            rank = key(w * h, contact)
            if best is None or rank > best[0]:
                best = (rank, (i, r, c, o))
        return None if best is None else best[1]


class BufferLargestArea(BufferPolicy):
    """Largest area first: the largest buffer item that fits (ties: the lowest slot), placed by
    max contact."""

    name = "buffer-largest-area"
    description = "largest buffer item that fits, placed by max contact (buffer env option)"

    def _pick(self, view, codec):
        return self._best_contact(view, codec, lambda area, contact: (area, contact))


class BufferMaxContact(BufferPolicy):
    """Max contact over every buffer item and cell (ties: the larger item, then the lowest
    slot, then row-major)."""

    name = "buffer-max-contact"
    description = "placement touching the most, over all buffer items (buffer env option)"

    def _pick(self, view, codec):
        return self._best_contact(view, codec, lambda area, contact: (contact, area))


class BufferBSSF(BufferPolicy):
    """MaxRects best short side fit over every buffer item and maximal free rectangle (ties:
    the larger item, then the lowest slot, then the rectangle list order)."""

    name = "buffer-bssf"
    description = "best short side fit over all buffer items (buffer env option)"

    def _pick(self, view, codec):
        rects = maximal_free_rects(view.bins[0])
        best = None
        for i, o, w, h, feasible in self._options(view, codec):
            for x, y, rw, rh in rects:
                if rw >= w and rh >= h and feasible[y, x]:
                    key = (-min(rw - w, rh - h), w * h)
                    if best is None or key > best[0]:
                        best = (key, (i, y, x, o))
        return None if best is None else best[1]


class BufferColumns(BufferPolicy):
    """``columns`` over the buffer: of the held items, the one that stacks deepest under an
    item of its own width (:class:`~deeppack.policies.columns.Columns`; ties: the larger item,
    then the lowest slot), else one that starts a column (the largest), else the best max
    contact placement over every held item (most contact, then the larger item). ``orient`` as
    ``columns``' (``"stream"``, the default, reads it from every item held this episode)."""

    name = "buffer-columns"
    description = "columns over all buffer items: the deepest stack first (buffer env option)"

    def __init__(self, orient: str = "stream") -> None:
        from .columns import Columns

        self._columns = Columns(orient)

    def reset(self, seed: int | None = None) -> None:
        self._columns.reset()

    def _pick(self, view, codec):
        free, rule = view.bins[0], self._columns
        rule.sync(free)
        held = [(i, it) for i, it in enumerate(view.items) if it is not None]
        for _, (w, h) in held:
            rule.see(w, h)
        best = None
        for i, (w, h) in held:
            spot = rule.spot(free, w, h)
            if spot is not None:
                depth = rule.depth(spot)
                key = (depth > 0, depth, w * h, -i)
                if best is None or key > best[0]:
                    best = (key, (i, *spot, 0), (*spot, w, h))
        if best is None:
            choice = self._best_contact(view, codec, lambda area, contact: (contact, area))
            if choice is not None:
                i, r, c, o = choice
                w, h = view.items[i][::-1] if o else view.items[i]
                rule.record(r, c, w, h)
            return choice
        rule.record(*best[2])
        return best[1]


# ---------------------------------------------------------------------------- bins
class BinsPolicy(Policy):
    """Base of the bin-selection classics: one MaxRects BSSF free list per open bin (the list
    order ``rectpack`` keeps), rebuilt from the observed bin whenever it differs from the one
    predicted (a fresh bin after a close starts as the whole bin, as ``rectpack``'s does)."""

    selection = "first"

    def __init__(self) -> None:
        self._rects: list[list[Rect]] = []
        self._expected: list[np.ndarray | None] = []

    def reset(self, seed: int | None = None) -> None:
        self._rects, self._expected = [], []

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        view = read_view(observation, action_mask, "bins")
        m = len(view.bins)
        H, W = view.bins[0].shape
        codec = BinsCodec(W, H, m, view.rotation)
        if len(self._rects) != m:
            self._rects, self._expected = [[] for _ in range(m)], [None] * m
        for b, free in enumerate(view.bins):
            e = self._expected[b]
            if e is None or not np.array_equal(e, free):
                self._rects[b] = maximal_free_rects(free)
                self._expected[b] = free.copy()
        item = view.items[0]
        if item is None:
            return codec.close(0)
        w, h = item
        used = [b for b in range(m) if not view.bins[b].all()]
        fits = {b: f for b in range(m) if (f := _bssf(self._rects[b], w, h)) is not None}
        b = self._select(fits, used, m)
        if b is None:  # nothing fits a bin in use: a fresh one, else close the fullest
            empty = [b for b in range(m) if b not in used]
            if empty and self.selection != "next":
                b = empty[0]
            elif self.selection == "next":
                if 0 not in used:
                    b = 0
                else:
                    return codec.close(0)
            else:
                fullest = max(used, key=lambda b: (int((view.bins[b] == 0).sum()), -b))
                return codec.close(fullest)
        x, y, _, _ = self._rects[b][fits[b][1]]
        a = codec.encode(b, y, x)
        if not view.mask[a]:  # cannot happen with a true free list; stay safe
            raise RuntimeError(f"{self.name}: free list disagrees with the mask")
        self._rects[b] = split_free_rects(self._rects[b], x, y, w, h)
        e = self._expected[b]
        assert e is not None
        e[y : y + h, x : x + w] = 0
        return a

    def _select(self, fits: dict, used: list[int], m: int) -> int | None:
        raise NotImplementedError


class BinsNextFit(BinsPolicy):
    """Next fit: bin 0 only; when the item does not fit, close it (``rectpack``'s BNF)."""

    name = "bins-next-fit"
    description = "next fit: one bin, closed when the item does not fit (bins env option)"
    selection = "next"

    def _select(self, fits, used, m):
        return 0 if 0 in fits and 0 in used else None


class BinsFirstFit(BinsPolicy):
    """First fit: the first bin in use the item fits, by slot (``rectpack``'s BFF)."""

    name = "bins-first-fit"
    description = "first open bin the item fits, MaxRects BSSF inside (bins env option)"

    def _select(self, fits, used, m):
        return next((b for b in used if b in fits), None)


class BinsBestFit(BinsPolicy):
    """Best fit: the bin in use whose best short side fit is smallest (ties: the lowest slot;
    ``rectpack``'s BBF)."""

    name = "bins-best-fit"
    description = "open bin with the best short side fit, MaxRects BSSF inside (bins env option)"

    def _select(self, fits, used, m):
        cand = [(fits[b][0], b) for b in used if b in fits]
        return min(cand)[1] if cand else None


class BinsMaxContact(Policy):
    """The fullest open bin in use the item fits (ties: the lowest slot), at the placement
    touching the most occupied cells or walls (ties: no turn, then row-major); a fresh bin when
    it fits no bin in use; when every bin is in use and none fits, the fullest is closed. The
    bin rule of ``bins-agent`` with max contact inside, the heuristic to measure it against."""

    name = "bins-max-contact"
    description = "fullest open bin the item fits, max contact inside (bins env option)"

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        view = read_view(observation, action_mask, "bins")
        m = len(view.bins)
        H, W = view.bins[0].shape
        codec = BinsCodec(W, H, m, view.rotation)
        item = view.items[0]
        if item is None:
            return codec.close(0)
        fill = [int(H * W - view.bins[b].sum()) for b in range(m)]
        used = sorted((b for b in range(m) if fill[b]), key=lambda b: (-fill[b], b))
        empty = [b for b in range(m) if not fill[b]]
        for b in used + empty[:1]:
            best = self._contact(view, b, item)
            if best is not None:
                return codec.encode(b, *best)
        return codec.close(used[0] if used else 0)  # every bin in use and none fits

    @staticmethod
    def _contact(view: StreamView, b: int, item: tuple[int, int]) -> tuple[int, int, int] | None:
        """``(row, col, orientation)`` of the item's max-contact placement in bin ``b``
        (:func:`_contact_best` in each orientation; ties: no turn)."""
        best = None
        for o in range(view.cell.orientations if item[0] != item[1] else 1):
            w, h = (item[1], item[0]) if o else item
            found = _contact_best(view.bins[b], w, h)
            if found is not None and (best is None or found[0] > best[0]):
                best = (found[0], (found[1], found[2], o))
        return None if best is None else best[1]
