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
    return FileEpisode((W, H), [validate_item(it, W, H) for it in items])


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
        self.items = [tuple(it) for it in items]

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        from .grid import validate_item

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
        self.base = make_generator(base)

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
        self.base = make_generator(base)
        self.p = float(p)

    def generate(self, rng: np.random.Generator, width: int, height: int) -> ItemSequence:
        seq = self.base(rng, width, height)
        turn = rng.random(len(seq.items)) < self.p
        items = [((h, w) if t else (w, h)) for (w, h), t in zip(seq.items, turn, strict=True)]
        items = [(w, h) if w <= width and h <= height else (h, w) for w, h in items]
        return ItemSequence(items)  # the perfect packing needs the turns back: not replayable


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
    "squares": Squares,
    "table1": PaperTable1,
    "cut": GuillotineCut,
    "guillotine": GuillotineCut,
    "strip": StripCut,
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
