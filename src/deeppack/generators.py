"""Item-sequence generators.

A generator is an object; :meth:`Generator.generate` draws one episode's items for a
``width x height`` bin from the numpy ``Generator`` it is handed (the env passes its
``np_random``), never from global random state. Items are ``(width, height)`` pairs, see
:mod:`deeppack.grid` for the conventions.

Generators that build a sequence by cutting the bin (``GuillotineCut``, ``StripCut``,
``Squares(tiling=True)``) know a perfect packing; it comes with the sequence as
``ItemSequence.solution`` (top-left ``(row, col)`` per item, in sequence order) and from
:meth:`Generator.solution` for the last sequence drawn.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .paper import TABLE1

Item = tuple[int, int]
Position = tuple[int, int]


@dataclass(frozen=True)
class ItemSequence:
    """One episode's items, in arrival order, and a perfect packing when one is known."""

    items: list[Item]
    solution: list[Position] | None = None


class Generator:
    """Base class: subclasses implement :meth:`generate`."""

    name: str = "generator"
    shapes: str = "rect"
    """``"rect"``: every item is a ``(w, h)`` rectangle; ``"polyomino"``: items may be masks
    (:class:`~deeppack.types.MaskItem`), so the env needs ``items="polyomino"``."""

    def __init__(self) -> None:
        self._last: ItemSequence | None = None

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        """Draw one episode's sequence for a ``width x height`` bin."""
        raise NotImplementedError

    def __call__(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        self._last = self.generate(rng, width, height)
        return self._last

    def item_array(self, rng: np.random.Generator, width: int, height: int) -> np.ndarray:
        """The next sequence as an ``(n, 2)`` int64 array of ``(w, h)``, drawing from ``rng``
        exactly as :meth:`generate` does (the vector env's fast path; subclasses may skip the
        Python lists)."""
        if self.shapes != "rect":
            raise ValueError(f"generator {self.name!r} makes irregular items, not (w, h) pairs")
        return np.array(self(rng, width, height).items, np.int64).reshape(-1, 2)

    def item_distribution(
        self, width: int, height: int
    ) -> tuple[list[Item], list[float], int] | None:
        """For generators whose items are drawn independently from a fixed distribution:
        ``(item types, their probabilities, number of items)``, which the exact online optimum
        and the staged-DP trainer need; ``None`` (the default) for every other generator."""
        return None

    def independent(self, width: int, height: int) -> bool:
        """Whether items are independent draws (:meth:`item_distribution` is not ``None``)."""
        return self.item_distribution(width, height) is not None

    def solution(self) -> list[Position] | None:
        """The perfect packing of the last sequence drawn, when the generator knows one."""
        return None if self._last is None else self._last.solution

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_"))
        return f"{type(self).__name__}({params})"


class PaperRandom(Generator):
    """The paper's training distribution: ``W*H`` items, width uniform in 1..W, height in 1..H.

    Args:
        n_items: number of items; ``None`` means ``W * H`` as in the paper.
        max_side: cap on both sides (``None``: the bin's); ``PaperRandom(40, max_side=3)`` gives
            many small items.
    """

    name = "paper-random"

    def __init__(self, n_items: int | None = None, max_side: int | None = None) -> None:
        super().__init__()
        if max_side is not None and (isinstance(max_side, bool) or int(max_side) < 1):
            raise ValueError(f"max_side must be a positive integer, got {max_side!r}")
        self.n_items = n_items
        self.max_side = max_side

    def _sides(self, width: int, height: int) -> tuple[int, int]:
        cap = self.max_side or max(width, height)
        return min(width, cap), min(height, cap)

    def item_distribution(
        self, width: int, height: int
    ) -> tuple[list[Item], list[float], int] | None:
        """Items are independent: every ``(w, h)`` with probability ``1 / (W*H)``; returns the
        types, their probabilities and the number of items (for exact expected backups)."""
        mw, mh = self._sides(width, height)
        types = [(w, h) for w in range(1, mw + 1) for h in range(1, mh + 1)]
        return types, [1.0 / len(types)] * len(types), self.n_items or width * height

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        arr = self.item_array(rng, width, height)
        return ItemSequence([(int(w), int(h)) for w, h in arr])

    def item_array(self, rng: np.random.Generator, width: int, height: int) -> np.ndarray:
        n = self.n_items or width * height
        mw, mh = self._sides(width, height)
        ws = rng.integers(1, mw + 1, size=n)
        hs = rng.integers(1, mh + 1, size=n)
        return np.stack([ws, hs], axis=1).astype(np.int64, copy=False)


class SmallItems(PaperRandom):
    """Many small items: sides uniform in ``1..max_side`` (default 3), ``round(0.4 * W * H)``
    of them (about 1.6 bins' area at the default). ``small-10x10`` is this stream on 10 x 10
    (40 items); ``make_generator("small")`` names it, so a mixture can include it.

    Args:
        n_items: number of items (``None``: ``round(0.4 * W * H)``).
        max_side: cap on both sides.
    """

    name = "small"

    def __init__(self, n_items: int | None = None, max_side: int = 3) -> None:
        super().__init__(n_items, max_side)

    def item_array(self, rng: np.random.Generator, width: int, height: int) -> np.ndarray:
        n = self.n_items or max(1, round(0.4 * width * height))
        mw, mh = self._sides(width, height)
        ws = rng.integers(1, mw + 1, size=n)
        hs = rng.integers(1, mh + 1, size=n)
        return np.stack([ws, hs], axis=1).astype(np.int64, copy=False)

    def item_distribution(
        self, width: int, height: int
    ) -> tuple[list[Item], list[float], int] | None:
        types, probs, _ = super().item_distribution(width, height)
        return types, probs, self.n_items or max(1, round(0.4 * width * height))


class Unit(Generator):
    """``W*H`` unit (1 x 1) items; a perfect packing is row-major order."""

    name = "unit"

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        n = width * height
        return ItemSequence([(1, 1)] * n, [divmod(i, width) for i in range(n)])


class Squares(Generator):
    """Square items.

    Args:
        tiling: ``False``: ``W*H`` squares with side uniform in ``1..min(W, H)`` (no perfect packing
            in general). ``True``: a random tiling of the bin by squares, shuffled, so a perfect
            packing exists (the paper's Fig. 6 square-only test). The tiling fills the first free
            cell in row-major order with a square whose side is uniform among those that fit,
            capped at ``max_side``.
        max_side: largest side for the tiling; ``None`` means ``ceil(min(W, H) / 2)``.
    """

    name = "squares"

    def __init__(self, tiling: bool = True, max_side: int | None = None) -> None:
        super().__init__()
        self.tiling = tiling
        self.max_side = max_side

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        side_cap = min(width, height)
        if not self.tiling:
            sides = rng.integers(1, side_cap + 1, size=width * height)
            return ItemSequence([(int(s), int(s)) for s in sides])
        cap = self.max_side or math.ceil(side_cap / 2)
        free = np.ones((height, width), dtype=bool)
        pieces: list[tuple[Item, Position]] = []
        while free.any():
            r, c = divmod(int(np.flatnonzero(free.ravel())[0]), width)
            largest = 1
            while (
                largest < cap
                and r + largest < height
                and c + largest < width
                and free[r : r + largest + 1, c : c + largest + 1].all()
            ):
                largest += 1
            s = int(rng.integers(1, largest + 1))
            free[r : r + s, c : c + s] = False
            pieces.append(((s, s), (r, c)))
        return _shuffled(rng, pieces)


def _shuffled(rng: np.random.Generator, pieces: list[tuple[Item, Position]]) -> ItemSequence:
    order = rng.permutation(len(pieces))
    return ItemSequence([pieces[i][0] for i in order], [pieces[i][1] for i in order])


class GuillotineCut(Generator):
    """Perfectly packable items from random straight cuts of the bin, shuffled.

    Repeatedly picks a piece with a side longer than its limit and cuts it across that side at a
    uniform position, until every piece has width ``<= max_width`` and height ``<= max_height``.
    This is the paper's test protocol (every sequence packs the bin exactly).

    Args:
        max_width, max_height: stop rule; ``None`` means ``ceil(W / 2)`` and ``ceil(H / 2)``.
    """

    name = "cut"

    def __init__(self, max_width: int | None = None, max_height: int | None = None) -> None:
        super().__init__()
        self.max_width = max_width
        self.max_height = max_height

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        mw = self.max_width or math.ceil(width / 2)
        mh = self.max_height or math.ceil(height / 2)
        todo = [(0, 0, width, height)]  # (row, col, w, h)
        done: list[tuple[Item, Position]] = []
        while todo:
            r, c, w, h = todo.pop()
            axes = [ax for ax, too_long in (("v", w > mw), ("h", h > mh)) if too_long]
            if not axes:
                done.append(((w, h), (r, c)))
                continue
            axis = axes[int(rng.integers(len(axes)))]
            if axis == "v":  # vertical cut: split the width
                k = int(rng.integers(1, w))
                todo += [(r, c, k, h), (r, c + k, w - k, h)]
            else:
                k = int(rng.integers(1, h))
                todo += [(r, c, w, k), (r + k, c, w, h - k)]
        return _shuffled(rng, done)


# Item-count ranges of the published strip-cut benchmark (see deeppack/data/pat/SOURCE.md).
STRIP_COUNTS: dict[tuple[int, int], tuple[int, int]] = {
    (10, 10): (10, 20),
    (20, 20): (15, 25),
    (40, 40): (20, 30),
}


class StripCut(Generator):
    """Cut the bin into vertical strips, then each strip into pieces; shuffle.

    The number of items is uniform in ``n_items`` (inclusive); the default follows the published
    strip-cut benchmark's protocol (10-20 items on 10 x 10, 15-25 on 20 x 20, 20-30 on 40 x 40) and
    is ``(W, 2W)`` for other sizes, capped at ``W * H``. The number of strips ``k`` is uniform in
    ``ceil(n / H)..min(W, n)``, the fewest strips that can hold ``n`` pieces up to one strip per
    column, so every episode has exactly ``n`` items; the remaining ``n - k`` cuts go to strips
    at random, never more pieces than a strip has cells. This matches the published files'
    statistics: on 10 x 10 one strip in 0.8 % of their episodes (we draw 0.9 %), 2..10 strips
    about 11 % each, 14.97 items on average (we draw 14.94).

    Args:
        n_items: ``(lo, hi)`` item-count range, inclusive; ``None`` for the default above.
    """

    name = "strip"

    def __init__(self, n_items: tuple[int, int] | None = None) -> None:
        super().__init__()
        self.n_items = n_items

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        lo, hi = self.n_items or STRIP_COUNTS.get((width, height), (width, 2 * width))
        lo, hi = min(lo, width * height), min(hi, width * height)
        n = int(rng.integers(lo, hi + 1))
        k = int(rng.integers(-(-n // height), min(width, n) + 1))
        widths = _composition(rng, width, k)
        counts = [1] * k
        for _ in range(n - k):  # hand out the remaining cuts to strips that can still be cut
            open_ = [i for i in range(k) if counts[i] < height]
            if not open_:
                break
            counts[open_[int(rng.integers(len(open_)))]] += 1
        pieces: list[tuple[Item, Position]] = []
        col = 0
        for w, m in zip(widths, counts, strict=False):
            row = 0
            for h in _composition(rng, height, m):
                pieces.append(((w, h), (row, col)))
                row += h
            col += w
        return _shuffled(rng, pieces)


def _composition(rng: np.random.Generator, total: int, parts: int) -> list[int]:
    """``total`` split into ``parts`` positive integers at uniformly chosen cut points."""
    cuts = np.sort(rng.choice(np.arange(1, total), size=parts - 1, replace=False))
    edges = np.concatenate(([0], cuts, [total]))
    return np.diff(edges).astype(int).tolist()


class PaperTable1(Generator):
    """One of the paper's Table I sequences, in a fresh random order each episode.

    Args:
        sequence: a key of :data:`TABLE1`, e.g. ``"5x5-r2"``.
    """

    name = "table1"

    def __init__(self, sequence: str = "5x5-r2") -> None:
        super().__init__()
        if sequence not in TABLE1:
            raise ValueError(f"unknown Table I sequence {sequence!r}; known: {sorted(TABLE1)}")
        self.sequence = sequence

    def items(self) -> list[Item]:
        """The sequence's items in table order."""
        return [(w, h) for count, w, h in TABLE1[self.sequence][1] for _ in range(count)]

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        side = TABLE1[self.sequence][0]
        if (width, height) != (side, side):
            raise ValueError(
                f"Table I sequence {self.sequence!r} is for a {side} x {side} bin, "
                f"not {width} x {height}"
            )
        items = self.items()
        return ItemSequence([items[i] for i in rng.permutation(len(items))])


@dataclass
class FileEpisode:
    """One line of a JSON Lines sequence file."""

    bin: tuple[int, int]
    items: list[Item] = field(default_factory=list)


def read_jsonl(path: str | Path, limit: int | None = None) -> list[FileEpisode]:
    """Read a JSON Lines file of episodes ``{"bin": [W, H], "items": [[w, h], ...]}``.

    UTF-8; blank lines are ignored; ``limit``: stop after that many episodes (the rest of the
    file is not read). Each line is bounded (:data:`deeppack.limits.MAX_LINE_BYTES`, at least one
    and at most :data:`~deeppack.limits.MAX_ITEMS` items, a bin within
    :func:`~deeppack.limits.check_bin`), and only the keys ``bin`` and ``items`` are allowed.

    Raises:
        ValueError: naming the file and line of the first malformed line (bad JSON, bad UTF-8,
            too long, nested too deep, unknown keys, no items, an item that does not fit), or
            when the path is not a regular file (a FIFO or a device is never opened) or holds
            no episode.
        FileNotFoundError: when the file does not exist.
    """
    from .limits import MAX_LINE_BYTES

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"sequence file {path} not found")
    if not path.is_file():
        raise ValueError(f"{path} is not a regular file (a folder, FIFO or device is not read)")
    episodes: list[FileEpisode] = []
    with path.open("rb") as fh:
        lineno = 0
        while limit is None or len(episodes) < limit:
            raw = fh.readline(MAX_LINE_BYTES + 1)
            if not raw:
                break
            lineno += 1
            where = f"{path}, line {lineno}"
            if len(raw) > MAX_LINE_BYTES and not raw.endswith(b"\n"):
                raise ValueError(
                    f"{where}: line longer than {MAX_LINE_BYTES} bytes (deeppack.limits)"
                )
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise ValueError(
                    f"{where}: not UTF-8 text ({exc.reason} at byte {exc.start})"
                ) from None
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except RecursionError:
                raise ValueError(f"{where}: malformed episode: JSON nested too deep") from None
            except json.JSONDecodeError as exc:
                raise ValueError(f"{where}: malformed episode: {exc}") from None
            try:
                episodes.append(_parse_episode(obj))
            except (ValueError, TypeError, KeyError) as exc:
                raise ValueError(f"{where}: malformed episode: {exc}") from None
    if not episodes:
        raise ValueError(f"{path}: no episodes")
    return episodes


def _parse_episode(obj: object) -> FileEpisode:
    from .grid import validate_item
    from .limits import MAX_ITEMS, check_bin

    if not isinstance(obj, dict) or "bin" not in obj or "items" not in obj:
        raise ValueError('expected an object with keys "bin" and "items"')
    unknown = sorted(set(obj) - {"bin", "items"})
    if unknown:
        raise ValueError(f'unknown keys {unknown}; an episode has only "bin" and "items"')
    b = obj["bin"]
    if (
        not isinstance(b, list)
        or len(b) != 2
        or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in b)
    ):
        raise ValueError(f'"bin" must be [W, H] with positive integers, got {b!r}')
    W, H = check_bin(*b)
    items = obj["items"]
    if not isinstance(items, list):
        raise ValueError('"items" must be a list of [w, h]')
    if not items:
        raise ValueError('"items" is empty: an episode needs at least one item')
    if len(items) > MAX_ITEMS:
        raise ValueError(f'"items" has {len(items)} items; at most {MAX_ITEMS} (deeppack.limits)')
    from .types import Item as _Item
    from .types import _is_mask

    parsed = []
    for k, it in enumerate(items):
        if _is_mask(it):
            parsed.append(_Item.parse(it, W, H, f"item {k}"))
        else:
            try:
                parsed.append(validate_item(it, W, H))
            except ValueError as exc:
                raise ValueError(f"item {k}: {exc}") from None
    return FileEpisode((W, H), parsed)


class FromFile(Generator):
    """Sequences from a JSON Lines file, one episode a line: ``{"bin": [W, H], "items": [...]}``.

    Episodes are served in file order, wrapping around; with ``shuffle=True`` each episode is
    drawn uniformly with the env's ``np_random`` instead. Every line's bin must match the env's.
    """

    name = "file"

    def __init__(self, path: str | Path, shuffle: bool = False) -> None:
        super().__init__()
        self.path = str(path)
        self.shuffle = shuffle
        self.episodes = read_jsonl(path)
        self._next = 0
        if any(not getattr(it, "rectangular", True) for ep in self.episodes for it in ep.items):
            self.shapes = "polyomino"

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        if self.shuffle:
            i = int(rng.integers(len(self.episodes)))
        else:
            i, self._next = self._next, (self._next + 1) % len(self.episodes)
        ep = self.episodes[i]
        if ep.bin != (width, height):
            raise ValueError(
                f"{self.path}: episode {i + 1} is for a {ep.bin[0]} x {ep.bin[1]} bin, "
                f"but the env's bin is {width} x {height}"
            )
        return ItemSequence(list(ep.items))


class Fixed(Generator):
    """The same given sequence every episode (useful for tests and ``reset(options=...)``)."""

    name = "fixed"

    def __init__(self, items: list[Item]) -> None:
        super().__init__()
        from .types import _is_mask

        self.items = [it if _is_mask(it) or hasattr(it, "mask") else tuple(it) for it in items]
        if any(_is_mask(it) or not getattr(it, "rectangular", True) for it in self.items):
            self.shapes = "polyomino"

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        from .grid import validate_item
        from .types import Item as _Item

        if self.shapes == "polyomino":
            return ItemSequence([_Item.parse(it, width, height) for it in self.items])
        return ItemSequence([validate_item(it, width, height) for it in self.items])


class Mixture(Generator):
    """Each episode from one of several generators, drawn with the given weights.

    ``make_generator("mix:cut=0.7,unit=0.1,squares=0.1,paper-random=0.1")`` builds one by name
    (weights default to equal and are normalised). Useful for training one model that must handle
    several item distributions.
    """

    name = "mix"

    def __init__(self, parts: list[tuple[Generator, float]]) -> None:
        super().__init__()
        if not parts:
            raise ValueError("a mixture needs at least one generator")
        weights = np.array([w for _, w in parts], dtype=float)
        if not np.isfinite(weights).all() or (weights < 0).any() or weights.sum() <= 0:
            raise ValueError(
                f"mixture weights must be finite and non-negative, not all 0: {weights.tolist()}"
            )
        self.parts = [g for g, _ in parts]
        self.weights = (weights / weights.sum()).tolist()
        if any(getattr(g, "shapes", "rect") != "rect" for g in self.parts):
            self.shapes = "polyomino"

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        i = int(rng.choice(len(self.parts), p=self.weights))
        return self.parts[i](rng, width, height)

    @classmethod
    def from_spec(cls, spec: str) -> Mixture:
        """``"cut=0.7,unit=0.3"`` or ``"cut,unit"`` (equal weights)."""
        parts = []
        for token in filter(None, (t.strip() for t in spec.split(","))):
            name, _, weight = token.partition("=")
            try:
                w = float(weight) if weight else 1.0
            except ValueError:
                raise ValueError(f"bad mixture weight in {token!r}") from None
            parts.append((make_generator(name), w))
        return cls(parts)


def _rect_base(gen: Generator, prefix: str) -> Generator:
    """``gen``, or a ``ValueError`` when it makes irregular items (``prefix:NAME`` swaps
    ``(w, h)``; a polyomino is turned by ``PolyominoCut(turn=True)``)."""
    if getattr(gen, "shapes", "rect") != "rect":
        raise ValueError(
            f"{prefix}:{gen.name} turns rectangles only; for turned polyominoes use "
            "PolyominoCut(turn=True) (benchmark rot:poly-cut-10x10)"
        )
    return gen


class Turned(Generator):
    """Another generator's sequences turned 90°: it draws for the ``H x W`` bin and every item
    ``(w, h)`` becomes ``(h, w)`` (a perfect packing turns with it). ``Turned(StripCut())`` gives
    horizontal strips; ``make_generator("turned:strip")`` builds it by name.

    Args:
        base: the generator to turn (an object or a name).
    """

    name = "turned"

    def __init__(self, base: Generator | str = "strip") -> None:
        super().__init__()
        self.base = _rect_base(make_generator(base), "turned")

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        seq = self.base(rng, height, width)
        items = [(h, w) for w, h in seq.items]
        solution = None if seq.solution is None else [(c, r) for r, c in seq.solution]
        return ItemSequence(items, solution)

    def item_distribution(
        self, width: int, height: int
    ) -> tuple[list[Item], list[float], int] | None:
        dist = self.base.item_distribution(height, width)
        if dist is None:
            return None
        types, probs, n = dist
        return [(h, w) for w, h in types], probs, n


class RandomlyTurned(Generator):
    """Another generator's items, each turned 90° with probability ``p`` (so a perfectly
    packable stream needs rotation to pack perfectly). ``make_generator("rot:strip")``.

    Args:
        base: the generator (an object or a name).
        p: the chance each item is turned.
    """

    name = "rot"

    def __init__(self, base: Generator | str = "strip", p: float = 0.5) -> None:
        super().__init__()
        if not 0.0 <= float(p) <= 1.0:
            raise ValueError(f"p must be in [0, 1], got {p!r}")
        self.base = _rect_base(make_generator(base), "rot")
        self.p = float(p)

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        seq = self.base(rng, width, height)
        turn = rng.random(len(seq.items)) < self.p
        items = [((h, w) if t else (w, h)) for (w, h), t in zip(seq.items, turn, strict=True)]
        items = [(w, h) if w <= width and h <= height else (h, w) for w, h in items]
        return ItemSequence(items)  # the perfect packing needs the turns back: not replayable


# ---------------------------------------------------------------------------- irregular items
def _crop(cells: list[Position]) -> tuple[np.ndarray, Position]:
    """The mask of a set of cells cropped to its bounding box, and the box's top-left."""
    rows = [r for r, _ in cells]
    cols = [c for _, c in cells]
    r0, c0 = min(rows), min(cols)
    mask = np.zeros((max(rows) - r0 + 1, max(cols) - c0 + 1), np.uint8)
    for r, c in cells:
        mask[r - r0, c - c0] = 1
    return mask, (r0, c0)


def _grow(rng: np.random.Generator, start: Position, size: int, ok) -> list[Position]:
    """A random 4-connected set of up to ``size`` cells grown from ``start``: each new cell is
    drawn uniformly from the cells beside the set for which ``ok(cell)`` holds."""
    cells = [start]
    taken = {start}
    frontier: list[Position] = []
    while len(cells) < size:
        r, c = cells[-1]
        for nb in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if nb not in taken and nb not in frontier and ok(nb):
                frontier.append(nb)
        frontier = [f for f in frontier if f not in taken and ok(f)]
        if not frontier:
            break
        nxt = frontier.pop(int(rng.integers(len(frontier))))
        cells.append(nxt)
        taken.add(nxt)
    return cells


def _check_sizes(sizes: object) -> tuple[int, int]:
    try:
        lo, hi = (int(v) for v in sizes)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ValueError(f"sizes must be (min, max) cell counts, got {sizes!r}") from None
    if not 1 <= lo <= hi:
        raise ValueError(f"sizes must be (min, max) with 1 <= min <= max, got {sizes!r}")
    return lo, hi


class PolyominoCut(Generator):
    """Perfectly packable irregular items: the bin cut into random polyominoes, shuffled.

    From the first uncut cell in row-major order, a polyomino of a size drawn uniformly in
    ``sizes`` is grown by adding uncut cells beside it at random (fewer when it is walled in);
    then each piece smaller than ``sizes[0]`` is merged into a neighbouring piece when the merged
    size stays within ``sizes[1]`` (else it stays small). Every piece is an item (its mask
    cropped to its bounding box; an all-ones piece is a plain rectangle) and
    :meth:`~Generator.solution` gives each one's bounding-box top-left: replayed without turns it
    packs the bin to PE = 1.

    Args:
        sizes: ``(min, max)`` cells per piece (default ``(3, 6)``).
        turn: turn each piece a uniform number of quarter turns (0..3) before it arrives (when
            the turned piece fits the bin), so a perfect packing needs rotation; the solution is
            then ``None``.
    """

    name = "poly-cut"
    shapes = "polyomino"

    def __init__(self, sizes: tuple[int, int] = (3, 6), turn: bool = False) -> None:
        super().__init__()
        self.sizes = _check_sizes(sizes)
        self.turn = bool(turn)

    def pieces(self, rng: np.random.Generator, width: int, height: int) -> list[list[Position]]:
        """The cut: a list of pieces, each a list of ``(row, col)`` cells, covering the bin."""
        lo, hi = self.sizes
        owner = -np.ones((height, width), np.int64)
        pieces: list[list[Position]] = []

        def uncut(cell: Position) -> bool:
            r, c = cell
            return 0 <= r < height and 0 <= c < width and owner[r, c] < 0

        while (owner < 0).any():
            start = divmod(int(np.flatnonzero(owner.ravel() < 0)[0]), width)
            cells = _grow(rng, start, int(rng.integers(lo, hi + 1)), uncut)
            for r, c in cells:
                owner[r, c] = len(pieces)
            pieces.append(cells)
        merged = True
        while merged:  # fold pieces below the minimum into a neighbour when it stays <= hi
            merged = False
            for k, cells in enumerate(pieces):
                if not cells or len(cells) >= lo:
                    continue
                nbrs = sorted(
                    {
                        int(owner[r2, c2])
                        for r, c in cells
                        for r2, c2 in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1))
                        if 0 <= r2 < height and 0 <= c2 < width and owner[r2, c2] != k
                    }
                )
                fit = [j for j in nbrs if len(pieces[j]) + len(cells) <= hi]
                if not fit:
                    continue
                j = fit[int(rng.integers(len(fit)))]
                for r, c in cells:
                    owner[r, c] = j
                pieces[j] = pieces[j] + cells
                pieces[k] = []
                merged = True
        return [p for p in pieces if p]

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        from .types import Item as _Item

        out: list[tuple[object, Position]] = []
        for cells in self.pieces(rng, width, height):
            mask, pos = _crop(cells)
            out.append((_Item.from_mask(mask), pos))
        seq = _shuffled(rng, out)  # type: ignore[arg-type]
        if not self.turn:
            return seq
        items = []
        for it in seq.items:
            k = int(rng.integers(4))
            turned = it.quarter(k)  # type: ignore[attr-defined]
            items.append(turned if turned.width <= width and turned.height <= height else it)
        return ItemSequence(items)


def _free_polyominoes(n: int) -> list[np.ndarray]:
    """Every free polyomino of ``n`` cells (one per class under turns and mirror images), as
    masks in a fixed order: 5 tetrominoes, 12 pentominoes."""
    shapes = {frozenset({(0, 0)})}
    for _ in range(n - 1):
        grown = set()
        for s in shapes:
            for r, c in s:
                for nb in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
                    if nb not in s:
                        t = s | {nb}
                        r0 = min(a for a, _ in t)
                        c0 = min(b for _, b in t)
                        grown.add(frozenset((a - r0, b - c0) for a, b in t))
        shapes = grown
    out: dict[bytes, np.ndarray] = {}
    for s in sorted(shapes, key=sorted):
        mask, _ = _crop(list(s))
        variants = [np.rot90(m, k) for m in (mask, mask[:, ::-1]) for k in range(4)]
        canon = min(v.tobytes() + bytes(v.shape) for v in variants)
        out.setdefault(canon, mask)
    return list(out.values())


class Polyominoes(Generator):
    """Free random irregular items, independent draws (not packable perfectly in general).

    Args:
        kind: ``"random"`` (a random 4-connected shape of a size uniform in ``sizes``, grown as
            :class:`PolyominoCut` grows a piece), ``"tetromino"`` or ``"pentomino"`` (one of the
            5 / 12 free shapes uniformly, then one of its 8 turns and mirror images uniformly).
        sizes: ``(min, max)`` cells for ``"random"`` (default ``(3, 6)``).
        n_items: items per episode; ``None``: ``ceil(2 * W*H / mean size)`` (twice the bin).

    Shapes whose bounding box does not fit the bin are drawn again.
    """

    name = "polyominoes"
    shapes = "polyomino"

    def __init__(
        self, kind: str = "random", sizes: tuple[int, int] = (3, 6), n_items: int | None = None
    ) -> None:
        super().__init__()
        if kind not in ("random", "tetromino", "pentomino"):
            raise ValueError(f"kind must be 'random', 'tetromino' or 'pentomino', got {kind!r}")
        if n_items is not None and (isinstance(n_items, bool) or int(n_items) < 1):
            raise ValueError(f"n_items must be a positive integer, got {n_items!r}")
        self.kind = kind
        self.sizes = _check_sizes(sizes)
        self.n_items = n_items
        self._library = {"tetromino": 4, "pentomino": 5}.get(kind)
        self._shapes = _free_polyominoes(self._library) if self._library else []

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        from .types import Item as _Item

        lo, hi = self.sizes
        if self._library:
            lo = hi = self._library
        if lo > width * height or not any(
            min(m.shape) <= min(width, height) and max(m.shape) <= max(width, height)
            for m in (self._shapes or [np.ones((1, 1))])
        ):
            raise ValueError(f"no {self.kind} polyomino fits a {width} x {height} bin")
        n = self.n_items or math.ceil(2 * width * height / ((lo + hi) / 2))
        items = []
        while len(items) < n:
            if self._shapes:
                mask = self._shapes[int(rng.integers(len(self._shapes)))]
                if rng.integers(2):
                    mask = mask[:, ::-1]
                mask = np.rot90(mask, int(rng.integers(4)))
            else:
                size = int(rng.integers(lo, hi + 1))
                mask, _ = _crop(_grow(rng, (0, 0), size, lambda cell: True))
            if mask.shape[0] <= height and mask.shape[1] <= width:
                items.append(_Item.from_mask(np.ascontiguousarray(mask)))
        return ItemSequence(items)  # type: ignore[arg-type]


class Tetrominoes(Polyominoes):
    """:class:`Polyominoes` of ``kind="tetromino"``."""

    name = "tetrominoes"

    def __init__(self, n_items: int | None = None) -> None:
        super().__init__("tetromino", n_items=n_items)


class Pentominoes(Polyominoes):
    """:class:`Polyominoes` of ``kind="pentomino"``."""

    name = "pentominoes"

    def __init__(self, n_items: int | None = None) -> None:
        super().__init__("pentomino", n_items=n_items)


class SeveralBins(Generator):
    """Long streams cut from several bins at once: ``bins`` sequences of ``base`` (a cutting
    generator, ``StripCut`` by default), shuffled together. Their total area is exactly
    ``bins`` bins, so ``ceil(total area / bin area) = bins`` is reached by a perfect packer.

    Args:
        base: the generator cutting each bin (a name or an object).
        bins: bins cut per stream.
    """

    name = "several"

    def __init__(self, base: Generator | str = "strip", bins: int = 20) -> None:
        super().__init__()
        if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or bins < 1:
            raise ValueError(f"bins must be a positive integer, got {bins!r}")
        self.base = make_generator(base)
        self.bins = int(bins)

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        items = [it for _ in range(self.bins) for it in self.base(rng, width, height).items]
        order = rng.permutation(len(items))
        return ItemSequence([items[i] for i in order])


GENERATORS: dict[str, type[Generator]] = {
    "paper-random": PaperRandom,
    "random": PaperRandom,
    "unit": Unit,
    "small": SmallItems,
    "squares": Squares,
    "table1": PaperTable1,
    "cut": GuillotineCut,
    "guillotine": GuillotineCut,
    "strip": StripCut,
    "poly-cut": PolyominoCut,
    "polyominoes": Polyominoes,
    "tetrominoes": Tetrominoes,
    "pentominoes": Pentominoes,
}


def make_generator(spec: str | Generator, **kwargs: object) -> Generator:
    """A generator from a name (``"cut"``, ``"paper-random"``, ...), ``"file:PATH"`` or object."""
    if isinstance(spec, Generator):
        return spec
    if not isinstance(spec, str):
        raise TypeError(f"generator must be a name or a Generator, got {type(spec).__name__}")
    if spec.startswith("file:"):
        return FromFile(spec[len("file:") :], **kwargs)  # type: ignore[arg-type]
    if spec.startswith("mix:"):
        return Mixture.from_spec(spec[len("mix:") :])
    if spec.startswith("rot:"):
        return RandomlyTurned(make_generator(spec[len("rot:") :], **kwargs))
    if spec.startswith("turned:"):
        return Turned(make_generator(spec[len("turned:") :], **kwargs))
    if spec not in GENERATORS:
        raise ValueError(
            f"unknown generator {spec!r}; known: {sorted(GENERATORS)}, file:PATH, mix:A=w,B=w, "
            "turned:NAME or rot:NAME"
        )
    return GENERATORS[spec](**kwargs)  # type: ignore[arg-type]
