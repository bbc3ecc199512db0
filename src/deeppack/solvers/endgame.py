"""The exact Bayes endgame of a small bin: the last few decisions of a perfectly packable stream.

The guillotine-cut generator (:class:`~deeppack.generators.GuillotineCut`, the paper's test
protocol), the square tiling (:class:`~deeppack.generators.Squares`) and the unit items each
draw a *multiset* of items and then shuffle it. On a small bin these multisets are few (123
cuts, 9 tilings and 1 unit stream on 5 x 5) and their probabilities are exact sums over the
generators' random choices (:func:`cut_multisets`, :func:`tiling_multisets`). Given the items
seen so far this episode, Bayes' rule weighs each multiset that holds them (its prior times the
chance of seeing those items first in a uniform shuffle), and so gives the exact distribution
of the next item, and of the episode ending.

:class:`Endgame` decides an item when every multiset still possible has at most ``depth``
items left: by expectimax over the rest of the episode (each next item drawn from the
posterior, each placement chosen to maximise the expected area placed), so the decision is the
optimal online one for streams from that mixture of generators. Placements are searched in the
positions where the item touches a wall or an occupied cell both across and along (any
placement can slide into one, so no item that fits is lost). Values are memoised over the bin's
turns and mirrors, in one table shared by every copy of a policy (cleared past
``memo_limit`` entries, 4 M by default, about 400 MB: values are exact, so clearing costs
time, never a different decision).
A stream that is none of these (an item no multiset holds) leaves every decision of its episode
to the caller.
"""

from __future__ import annotations

import math
from collections import Counter
from functools import cache

import numpy as np

FAMILIES = ("cut", "squares", "unit")
"""The generators the prior mixes, each with weight one third."""

MAX_CELLS = 25
"""The largest bin (in cells) an endgame is built for (5 x 5: 123 cut multisets; 6 x 6 has
2,546 and a slower search)."""

DEFAULT_DEPTH = 4
"""Items left (at most, over the multisets still possible) from which the endgame decides.
Chosen for its cost on held-out 5 x 5 cuts (``docs/strong/endgame-2026-12-25.md``): depth 4
built 0.32 M values in 300 episodes with a slowest first decision of about 0.2 s; depth 5
built 2.2 M (2.7 s), depth 6 9.8 M (26 s, 2.6 GB)."""

MAX_DEPTH = 5
"""The deepest search ``deeppack.load`` accepts: depth 5 built 2.2 M values in 300 held-out 5 x 5
episodes (275 MB) with a slowest first decision of 2.7 s; depth 6 needed 9.8 M (2.6 GB) and
26 s, and each further item multiplies that again."""

Multiset = tuple[tuple[int, int], ...]


def cut_multisets(
    width: int, height: int, max_width: int | None = None, max_height: int | None = None
) -> dict[Multiset, float]:
    """The exact distribution of :class:`~deeppack.generators.GuillotineCut`'s item multisets
    (sorted tuples of ``(w, h)``) on a ``width x height`` bin, with its default stop rule when
    ``max_width`` / ``max_height`` are ``None``."""
    mw = max_width or math.ceil(width / 2)
    mh = max_height or math.ceil(height / 2)

    @cache
    def dist(w: int, h: int) -> dict[Multiset, float]:
        axes = [ax for ax, too_long in (("v", w > mw), ("h", h > mh)) if too_long]
        if not axes:
            return {((w, h),): 1.0}
        out: Counter = Counter()
        for ax in axes:  # the generator: an axis uniform among the too-long ones, a cut uniform
            side = w if ax == "v" else h
            for k in range(1, side):
                a, b = ((k, h), (w - k, h)) if ax == "v" else ((w, k), (w, h - k))
                p = 1.0 / len(axes) / (side - 1)
                for ma, pa in dist(*a).items():
                    for mb, pb in dist(*b).items():
                        out[tuple(sorted(ma + mb))] += p * pa * pb
        return dict(out)

    return dist(width, height)


def tiling_multisets(width: int, height: int, max_side: int | None = None) -> dict[Multiset, float]:
    """The exact distribution of :class:`~deeppack.generators.Squares` (``tiling=True``) item
    multisets: the first free cell in row-major order takes a square whose side is uniform among
    those that fit (at most ``max_side``, default ``ceil(min(W, H) / 2)``)."""
    cap = max_side or math.ceil(min(width, height) / 2)
    full = (1 << (width * height)) - 1

    def square(r: int, c: int, s: int) -> int:
        return sum(1 << (rr * width + cc) for rr in range(r, r + s) for cc in range(c, c + s))

    @cache
    def go(occ: int) -> dict[Multiset, float]:
        if occ == full:
            return {(): 1.0}
        i = (~occ & (occ + 1)).bit_length() - 1  # the first free cell
        r, c = divmod(i, width)
        largest = 1
        while (
            largest < cap
            and r + largest < height
            and c + largest < width
            and not occ & square(r, c, largest + 1)
        ):
            largest += 1
        out: Counter = Counter()
        for s in range(1, largest + 1):
            for m, p in go(occ | square(r, c, s)).items():
                out[tuple(sorted(m + ((s, s),)))] += p / largest
        return dict(out)

    return go(0)


def prior(width: int, height: int, families: tuple[str, ...] = FAMILIES) -> dict[Multiset, float]:
    """The mixture of ``families`` (equal weights) as one distribution over multisets."""
    unknown = sorted(set(families) - set(FAMILIES))
    if unknown or not families:
        raise ValueError(f"endgame families are some of {', '.join(FAMILIES)}, got {families}")
    out: Counter = Counter()
    for fam in families:
        if fam == "cut":
            dist = cut_multisets(width, height)
        elif fam == "squares":
            dist = tiling_multisets(width, height)
        else:
            dist = {((1, 1),) * (width * height): 1.0}
        for m, p in dist.items():
            out[m] += p / len(families)
    return dict(out)


class Endgame:
    """The exact Bayes endgame for a ``width x height`` bin (module docstring).

    Args:
        width, height: the bin (at most :data:`MAX_CELLS` cells).
        depth: decide once every possible multiset has at most this many items left (>= 1).
        families: the prior's generators (:data:`FAMILIES`).
        memo_limit: values kept before the table is cleared.

    Use :meth:`see` on every arriving item (it returns the episode's counts, ``None`` once the
    stream can be none of the prior's), then :meth:`act`.
    """

    def __init__(
        self,
        width: int,
        height: int,
        depth: int = DEFAULT_DEPTH,
        families: tuple[str, ...] = FAMILIES,
        memo_limit: int = 4_000_000,
    ) -> None:
        if width * height > MAX_CELLS:
            raise ValueError(
                f"the endgame is built for bins of at most {MAX_CELLS} cells, "
                f"got {width} x {height}"
            )
        if isinstance(depth, bool) or not isinstance(depth, int) or depth < 1:
            raise ValueError(f"endgame depth must be a positive integer, got {depth!r:.30}")
        self.width, self.height, self.depth = width, height, depth
        self.memo_limit = memo_limit
        dist = prior(width, height, families)
        self.types: list[tuple[int, int]] = sorted({t for m in dist for t in m})
        self._index = {t: i for i, t in enumerate(self.types)}
        nt = len(self.types)
        self._area = [w * h for w, h in self.types]
        self._swap = [self._index.get((h, w), -1) for w, h in self.types]
        others = tuple(f for f in families if f != "cut")  # the tilings and unit items
        tiled = prior(width, height, others) if others and "cut" in families else {}
        self._multisets = []  # (counts per type, probability, size)
        self._tiled: dict[tuple, float] = {}  # each multiset's share of its prior from tilings
        for m, p in dist.items():
            counts = [0] * nt
            for t in m:
                counts[self._index[t]] += 1
            self._multisets.append((tuple(counts), p, len(m)))
            if tiled:
                share = tiled.get(m, 0.0) * len(others) / len(families) / p
                self._tiled[tuple(counts)] = min(1.0, share)
        self._placements = [self._placements_of(w, h) for w, h in self.types]
        n = width * height
        self._weights = np.array([1 << i for i in range(n)], dtype=np.int64)
        self._cells = n
        self._low, self._low_mask = n // 2, (1 << (n // 2)) - 1
        self._frames = self._frame_tables()
        self._post: dict[tuple, tuple] = {}  # counts -> (most items left, next items, tiled)
        self._branch: dict[tuple, list] = {}
        self._ids: dict[tuple, int] = {}  # the counts seen, numbered for the memo's keys
        self._codes: dict[tuple, tuple[int, int]] = {}
        self._memo: dict[int, float] = {}

    # ------------------------------------------------------------------ the episode's counts
    def start(self) -> tuple:
        """The counts of an episode that has seen nothing."""
        return (0,) * len(self.types)

    def see(self, seen: tuple | None, item) -> tuple | None:
        """``seen`` with ``item`` counted; ``None`` once no multiset of the prior can hold the
        items (or ``seen`` is already ``None``)."""
        if seen is None:
            return None
        i = self._index.get((item[0], item[1]))
        if i is None or not getattr(item, "rectangular", True):
            return None
        seen = seen[:i] + (seen[i] + 1,) + seen[i + 1 :]
        return seen if self._most_left(seen) is not None else None

    # ------------------------------------------------------------------ deciding
    def act(self, free: np.ndarray, item, seen: tuple) -> int | None:
        """The optimal action (``r * W + c``, or ``W * H`` to skip) for ``item`` on the grid
        ``free`` (1 = free), ``seen`` including it; ``None`` while more than ``depth`` items
        may be left (the caller decides)."""
        left = self._most_left(seen)
        if left is None or left > self.depth:
            return None
        occ = int(self._weights[np.asarray(free).ravel() == 0].sum())
        i = self._index[(item[0], item[1])]
        best, action = -1.0, None
        for pm, a, wall_x, beside_x, wall_y, beside_y in self._placements[i]:
            if not occ & pm and (wall_x or occ & beside_x) and (wall_y or occ & beside_y):
                v = self._area[i] + self._value(occ | pm, seen)
                if v > best + 1e-9:
                    best, action = v, a
        if action is None or self._value(occ, seen) > best + 1e-9:  # skip only when it is better
            return self._cells
        return action

    def _value(self, occ: int, seen: tuple) -> float:
        """The expected area still to be placed from ``occ`` with ``seen`` counted."""
        memo = self._memo
        if len(memo) > self.memo_limit:
            memo.clear()
        key = self._canonical(occ, *self._code(seen))
        v = memo.get(key)
        if v is not None:
            return v
        total = 0.0
        value = self._value
        for q, nxt, area, spots in self._branches(seen):
            best = value(occ, nxt)  # skip it
            for pm, _, wall_x, beside_x, wall_y, beside_y in spots:  # corner placements only
                if not occ & pm and (wall_x or occ & beside_x) and (wall_y or occ & beside_y):
                    v = area + value(occ | pm, nxt)
                    if v > best:
                        best = v
            total += q * best
        memo[key] = total
        return total

    def _branches(self, seen: tuple) -> list:
        """``[(probability, seen with it, area, placements)]`` per possible next item type."""
        got = self._branch.get(seen)
        if got is None:
            got = self._branch[seen] = [
                (
                    q,
                    seen[:i] + (seen[i] + 1,) + seen[i + 1 :],
                    self._area[i],
                    self._placements[i],
                )
                for i, q in self._next(seen)
            ]
        return got

    # ------------------------------------------------------------------ the posterior
    def _weights_of(self, seen: tuple):
        k = sum(seen)
        for counts, p, n in self._multisets:
            if all(c >= s for c, s in zip(counts, seen, strict=True)):
                w = p
                for c, s in zip(counts, seen, strict=True):
                    if s:
                        w *= math.perm(c, s)
                yield counts, w / math.perm(n, k), n - k

    def tiling_share(self, seen: tuple) -> float:
        """The posterior probability that the stream is one of the prior's families other than
        the cut (the square tiling, the unit items), given ``seen``; 0 for a prior of one
        kind."""
        return self._posterior(seen)[2]

    def _most_left(self, seen: tuple) -> int | None:
        """The most items any multiset still possible has left, ``None`` for none possible."""
        return self._posterior(seen)[0]

    def _next(self, seen: tuple) -> list:
        """``[(type index, probability)]`` of the next item given ``seen`` (the rest of the
        probability: the episode ends)."""
        return self._posterior(seen)[1]

    def _posterior(self, seen: tuple) -> tuple:
        """``(most items left, next items, tiling share)`` given ``seen``, from one pass over
        the multisets that hold it (kept per counts)."""
        got = self._post.get(seen)
        if got is None:
            nxt = [0.0] * len(self.types)
            total = tiled = 0.0
            most = None
            for counts, w, left in self._weights_of(seen):
                total += w
                tiled += w * self._tiled.get(counts, 0.0)
                most = left if most is None else max(most, left)
                for i, (c, s) in enumerate(zip(counts, seen, strict=True)):
                    if c > s:
                        nxt[i] += w * (c - s) / left
            if total > 0:
                share = tiled / total
                probs = [(i, q / total) for i, q in enumerate(nxt) if q > 0]
            else:
                share, probs = 0.0, []
            got = self._post[seen] = (most, probs, share)
        return got

    # ------------------------------------------------------------------ geometry
    def _placements_of(self, w: int, h: int) -> list:
        """``[(cells, action, wall_x, beside_x, wall_y, beside_y)]`` for every top-left of a
        ``w x h`` item: whether it touches the bin's left or right wall and the cells beside it
        there, the same above and below (a corner placement touches something both ways)."""
        W, H = self.width, self.height

        def cells(rows, cols) -> int:
            return sum(1 << (r * W + c) for r in rows for c in cols if 0 <= r < H and 0 <= c < W)

        out = []
        for r in range(H - h + 1):
            for c in range(W - w + 1):
                rows, cols = range(r, r + h), range(c, c + w)
                out.append(
                    (
                        cells(rows, cols),
                        r * W + c,
                        c == 0 or c + w == W,
                        cells(rows, (c - 1, c + w)),
                        r == 0 or r + h == H,
                        cells((r - 1, r + h), cols),
                    )
                )
        return out

    def _frame_tables(self) -> list:
        """Per symmetry of the bin (mirrors; turns too when square): two tables that map the
        low and the high half of a grid's bits to the transformed grid's, and whether it
        transposes."""
        W, H = self.width, self.height
        n, low = W * H, self._low

        def moved(k: int, i: int) -> int:
            r, c = divmod(i, W)
            if k & 1:
                c = W - 1 - c
            if k & 2:
                r = H - 1 - r
            if k & 4:
                r, c = c, r
            return 1 << (r * W + c)

        frames = []
        for k in range(8 if W == H else 4):
            halves = []
            for first, size in ((0, low), (low, n - low)):
                table = [0] * (1 << size)
                for bits in range(1, 1 << size):  # the lowest bit moved, the rest looked up
                    lowest = bits & -bits
                    table[bits] = table[bits ^ lowest] | moved(k, first + lowest.bit_length() - 1)
                halves.append(table)
            frames.append((halves[0], halves[1], bool(k & 4)))
        return frames

    def _code(self, seen: tuple) -> tuple[int, int]:
        """Small integers naming ``seen`` and ``seen`` transposed (the types' sides swapped)."""
        got = self._codes.get(seen)
        if got is None:
            swapped = tuple(seen[j] for j in self._swap) if self._frames[-1][2] else seen
            a = self._ids.setdefault(seen, len(self._ids))
            b = self._ids.setdefault(swapped, len(self._ids))
            got = self._codes[seen] = (a << self._cells, b << self._cells)
        return got

    def _canonical(self, occ: int, plain: int, swapped: int) -> int:
        """One integer for a grid ``occ`` and the counts coded ``plain`` (``swapped`` when
        transposed, :meth:`_code`) and all their turns and mirrors: the smallest."""
        lo_bits, hi_bits = occ & self._low_mask, occ >> self._low
        best = -1
        for lo, hi, transposes in self._frames:
            key = (lo[lo_bits] | hi[hi_bits]) | (swapped if transposes else plain)
            if best < 0 or key < best:
                best = key
        return best


_SHARED: dict[tuple, Endgame] = {}


def shared(width: int, height: int, depth: int = DEFAULT_DEPTH) -> Endgame:
    """One :class:`Endgame` per bin and depth in this process (its memo shared by every policy
    that uses it)."""
    key = (width, height, depth)
    if key not in _SHARED:
        _SHARED[key] = Endgame(width, height, depth)
    return _SHARED[key]
