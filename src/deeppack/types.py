"""The nouns of deeppack, typed in one place: :class:`Item`, :class:`Placement`,
:class:`PackState` and :class:`ActionCodec`.

Also the one parser of ``"WxH"`` size strings, :func:`parse_size`.

Conventions (fixed here and in :mod:`deeppack.grid`, never flipped elsewhere):

- A bin of width ``W`` and height ``H`` is an ``(H, W)`` grid, **rows first**; cell ``(r, c)`` is
  row ``r`` from the top and column ``c`` from the left. In the free map **1 = free, 0 =
  occupied**.
- An item is ``(width, height)`` = (columns, rows). Placed with its top-left cell at
  ``(r, c)`` it covers rows ``r .. r + height - 1`` and columns ``c .. c + width - 1``.
- An action is one integer in ``Discrete(ActionCodec.n)``: ``a = r * W + c`` places the item's
  top-left cell at ``(r, c)``; ``a = W * H`` (``ActionCodec.skip``) discards the item.

An irregular item is a :class:`MaskItem` (an :class:`Item` with a 0/1 ``mask``; placed with its
bounding box's top-left at ``(r, c)`` it covers ``(r + i, c + j)`` where ``mask[i, j] == 1``), so
callers that unpack ``w, h = item`` keep reading its bounding box. Where a new variant goes: a
rotated placement is a new field of :class:`Placement` and a new block of actions in
:class:`ActionCodec`; a lookahead or a buffer is a new field of :class:`PackState`. The one rule
that moves a state is :func:`deeppack.transition.step`.

The stream options of the env (``lookahead``, ``buffer``, ``bins``) keep :class:`PackState` as
the state of one bin: a buffer is a tuple of items and several open bins a tuple of states,
moved by :func:`deeppack.transition.step_buffer` and :func:`~deeppack.transition.step_bins`
(both call :func:`~deeppack.transition.step`); their actions are :class:`BufferCodec` and
:class:`BinsCodec`, one :class:`ActionCodec` block per slot or bin.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from .grid import validate_item, validate_mask


class Item(NamedTuple):
    """A rectangular item: ``width`` columns by ``height`` rows.

    A ``NamedTuple``, so it equals and unpacks like the plain ``(w, h)`` pair that generators,
    files and user code pass around (``Item(2, 3) == (2, 3)``).

    An irregular item (a polyomino) is a :class:`MaskItem`, made by :meth:`from_mask` (which
    gives a plain ``Item`` for an all-ones mask: a rectangle is the all-ones mask). Every item
    has :attr:`mask` and :attr:`rectangular`; ``w, h = item`` unpacks a mask's bounding box.
    """

    width: int
    height: int

    @property
    def area(self) -> int:
        """Cells covered: ``width * height``."""
        return self.width * self.height

    @property
    def rectangular(self) -> bool:
        """``True``: a plain item is a rectangle (``False`` for a :class:`MaskItem`)."""
        return True

    @property
    def mask(self) -> np.ndarray:
        """``(height, width)`` uint8 0/1 mask of the cells covered: all ones for a rectangle."""
        return np.ones((self.height, self.width), dtype=np.uint8)

    def turned(self) -> Item:
        """The item turned 90°: ``(height, width)``."""
        return Item(self.height, self.width)

    def quarter(self, turns: int) -> Item:
        """The item turned ``turns`` counter-clockwise quarter turns (``np.rot90``); a
        rectangle turned an odd number of times is :meth:`turned`."""
        return self.turned() if int(turns) % 2 else self

    def oriented(self, orientation: int) -> Item:
        """The item as placed in ``orientation``: ``orientation`` counter-clockwise quarter
        turns (0: as it arrives, 1: turned 90°; 2 and 3 for polyominoes)."""
        return self.quarter(orientation)

    @classmethod
    def from_mask(
        cls,
        mask: object,
        bin_width: int | None = None,
        bin_height: int | None = None,
        name: str = "item",
    ) -> Item:
        """An item from a 0/1 mask (rows of 0/1 or a 2-D array): a plain ``Item`` when the mask
        is all ones, else a :class:`MaskItem`. ``ValueError`` naming ``name`` when the mask is
        empty, not 0/1, not 4-connected, has an empty border, or is larger than the bin
        (unbounded when no bin is given)."""
        from .limits import MAX_BIN_SIDE

        W = MAX_BIN_SIDE if bin_width is None else int(bin_width)
        H = MAX_BIN_SIDE if bin_height is None else int(bin_height)
        arr = validate_mask(mask, W, H, name)
        if arr.all():
            return Item(int(arr.shape[1]), int(arr.shape[0]))
        return MaskItem(arr)

    @classmethod
    def parse(cls, obj: object, bin_width: int, bin_height: int, name: str | None = None) -> Item:
        """``obj`` as an :class:`Item` that fits a ``bin_width x bin_height`` bin, or a
        ``ValueError`` naming the item (see :func:`deeppack.grid.validate_item`). ``obj`` is a
        ``(w, h)`` pair, an :class:`Item`, or a mask: a list of rows of 0/1 (or a 2-D array)."""
        if isinstance(obj, MaskItem):
            if obj.width > bin_width or obj.height > bin_height:
                raise ValueError(
                    f"{name or 'item'} {obj!r} ({obj.width} x {obj.height}) is larger than the "
                    f"{bin_width} x {bin_height} bin"
                )
            return obj
        if _is_mask(obj):
            label = name or "item"
            return cls.from_mask(obj, bin_width, bin_height, f"{label} {_short(obj)}")
        return cls(*validate_item(obj, bin_width, bin_height))


def _is_mask(obj: object) -> bool:
    """Whether ``obj`` looks like a mask (a 2-D array, or a list whose first entry is a list)
    rather than a ``(w, h)`` pair."""
    if isinstance(obj, np.ndarray):
        return obj.ndim == 2
    return isinstance(obj, (list, tuple)) and len(obj) > 0 and isinstance(obj[0], (list, tuple))


def _short(obj: object, limit: int = 60) -> str:
    text = repr(obj.tolist() if isinstance(obj, np.ndarray) else obj)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class MaskItem(Item):
    """An irregular item: a 0/1 mask that is not all ones (a polyomino), 4-connected with no
    empty border row or column. ``width`` / ``height`` are its bounding box (so ``w, h = item``
    and ``item[0]`` still read the box, as a rectangle's); :attr:`mask` is the shape.

    It equals another :class:`MaskItem` of the same mask and never a ``(w, h)`` pair. Build one
    with :meth:`Item.from_mask` (validated) or ``MaskItem(mask)`` from a validated mask.
    """

    def __new__(cls, mask: object) -> MaskItem:
        arr = np.array(mask, dtype=np.uint8)
        self = super().__new__(cls, int(arr.shape[1]), int(arr.shape[0]))
        arr.setflags(write=False)
        self.__dict__["_mask"] = arr
        return self

    @property
    def mask(self) -> np.ndarray:
        """``(height, width)`` uint8 0/1 mask, read-only."""
        return self.__dict__["_mask"]

    @property
    def rectangular(self) -> bool:
        return False

    @property
    def area(self) -> int:
        """Cells covered (the mask's ones)."""
        return int(self.mask.sum())

    @property
    def rows(self) -> list[list[int]]:
        """The mask as a list of rows of 0/1 (the JSON Lines form)."""
        return self.mask.tolist()

    def turned(self) -> Item:
        return self.quarter(1)

    def quarter(self, turns: int) -> Item:
        k = int(turns) % 4
        return self if k == 0 else MaskItem(np.rot90(self.mask, k))

    def __eq__(self, other: object) -> bool:
        if isinstance(other, MaskItem):
            return self.mask.shape == other.mask.shape and bool((self.mask == other.mask).all())
        return False

    def __ne__(self, other: object) -> bool:
        return not self.__eq__(other)

    def __hash__(self) -> int:
        return hash((self.width, self.height, self.mask.tobytes()))

    def __reduce__(self):
        return (MaskItem, (self.rows,))

    def __repr__(self) -> str:
        return f"MaskItem({self.rows})"


@dataclass(frozen=True)
class Placement:
    """An item placed with its top-left cell at ``(row, col)``, covering ``width x height``
    (the size as placed); ``rotated`` when it was turned 90° from how it arrived."""

    row: int
    col: int
    width: int
    height: int
    rotated: bool = False
    orientation: int = 0
    """Counter-clockwise quarter turns from how the item arrived (0 .. 3; 1 when ``rotated``
    with a rectangle codec)."""
    shape: tuple[tuple[int, ...], ...] | None = None
    """An irregular item's mask as placed (rows of 0/1, ``height x width``, its bounding box's
    top-left at ``(row, col)``); ``None`` for a rectangle."""

    @property
    def area(self) -> int:
        """Cells covered."""
        if self.shape is not None:
            return sum(map(sum, self.shape))
        return self.width * self.height

    @property
    def anchor(self) -> tuple[int, int]:
        """A cell the item covers: ``(row, col)`` for a rectangle, the first cell of the mask's
        top row for an irregular item (the reward reads the cluster there)."""
        if self.shape is None:
            return self.row, self.col
        return self.row, self.col + self.shape[0].index(1)

    def cells(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, cols)`` of every bin cell the item covers."""
        if self.shape is None:
            rr, cc = np.mgrid[0 : self.height, 0 : self.width]
            return rr.ravel() + self.row, cc.ravel() + self.col
        rr, cc = np.nonzero(np.array(self.shape, np.uint8))
        return rr + self.row, cc + self.col

    def as_dict(self, rotated: bool = False, orientation: bool = False) -> dict[str, int]:
        """``{"row", "col", "width", "height"}`` (the env's ``info["placement"]`` adds
        ``"placed": True``), and ``"rotated"`` when asked (an env with rotation), and
        ``"orientation"`` when asked (a polyomino env with rotation)."""
        out = {"row": self.row, "col": self.col, "width": self.width, "height": self.height}
        if rotated:
            out["rotated"] = self.rotated
        if orientation:
            out["orientation"] = self.orientation
        return out


@dataclass(frozen=True)
class ActionCodec:
    """The flat action encoding of a ``width x height`` bin, in one place.

    ``Discrete(n)`` with ``n = W*H + 1``: ``a = r*W + c`` places the top-left cell at ``(r, c)``,
    ``a = skip = W*H`` discards the item. With ``rotation=True``, ``n = 2*W*H + 1`` and
    ``a = o*W*H + r*W + c``: orientation ``o = 0`` places the item as it arrives, ``o = 1`` turned
    90° (width and height swapped), top-left at ``(r, c)``; ``a = skip = 2*W*H``. With
    ``rotation=True, polyomino=True`` (an env created with ``items="polyomino"``) there are four
    orientations, ``o`` counter-clockwise quarter turns (``np.rot90(mask, o)``), ``n = 4*W*H + 1``,
    skip ``4*W*H``; ``(r, c)`` is then the top-left of the turned mask's bounding box (a
    rectangle's ``o = 2, 3`` equal its ``o = 0, 1``). The mask has the same layout. Every module
    that turns a cell into an action (the env, the heuristics, the agents, the trainers, the
    vision path) uses this class.
    """

    width: int
    height: int
    rotation: bool = False
    polyomino: bool = False
    """The codec of an env created with ``items="polyomino"``: with ``rotation`` it has four
    orientation blocks (``o`` in 0..3, counter-clockwise quarter turns, ``n = 4*W*H + 1``);
    without rotation it is the plain ``W*H + 1`` codec."""

    @property
    def orientations(self) -> int:
        """Orientation blocks of actions: 4 with rotation for polyominoes, 2 with rotation, else
        1."""
        if not self.rotation:
            return 1
        return 4 if self.polyomino else 2

    @property
    def cells(self) -> int:
        """``W * H``: the number of placement actions."""
        return self.width * self.height

    @property
    def skip(self) -> int:
        """The skip (discard) action: ``W * H``, or ``2 * W * H`` with rotation."""
        return self.orientations * self.width * self.height

    @property
    def n(self) -> int:
        """Number of actions, ``skip + 1`` (also the action mask's length)."""
        return self.skip + 1

    def encode(self, row: int, col: int, orientation: int = 0) -> int:
        """``(row, col)`` (and orientation) to the action ``o * W*H + row * W + col``."""
        if orientation and not self.rotation:
            raise ValueError("orientation 1 (turned) needs a codec with rotation=True")
        if not 0 <= int(orientation) < self.orientations:
            raise ValueError(
                f"orientation {orientation} outside 0 .. {self.orientations - 1} for this codec"
            )
        return int(orientation) * self.cells + int(row) * self.width + int(col)

    def encode_many(
        self, rows: np.ndarray, cols: np.ndarray, orientation: int | np.ndarray = 0
    ) -> np.ndarray:
        """Vectorized :meth:`encode`: ``(K,)`` rows and columns to ``(K,)`` int64 actions."""
        o = np.asarray(orientation, np.int64)
        return o * self.cells + np.asarray(rows, np.int64) * self.width + np.asarray(cols, np.int64)

    def decode(self, action: int) -> tuple[int, int] | None:
        """Action to ``(row, col)`` of the item's top-left cell, or ``None`` for skip (the
        orientation is :meth:`orientation`).

        Raises:
            ValueError: when ``action`` is not in ``0 .. n - 1``.
        """
        a = self.check(action)
        if a == self.skip:
            return None
        return divmod(a % self.cells, self.width)

    def orientation(self, action: int) -> int:
        """0 for a placement as the item arrives (and for skip), else its orientation block
        (1 for a turned one; up to 3 quarter turns for polyominoes)."""
        a = self.check(action)
        return 0 if a == self.skip else a // self.cells

    def check(self, action: object) -> int:
        """``action`` as an int in ``0 .. n - 1``, or a ``ValueError`` naming it.

        Integers only (Python ``int``, numpy integers, 0-d integer arrays); ``bool``, floats and
        strings are refused even when they would convert (``True``, ``2.0``, ``"3"``)."""
        if isinstance(action, np.ndarray) and action.ndim == 0:
            action = action[()]
        if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
            raise ValueError(
                f"action {action!r} is not an integer (got {type(action).__name__}); "
                f"actions are ints in 0 .. {self.n - 1}"
            )
        try:
            a = int(action)  # type: ignore[call-overload]
        except (TypeError, ValueError):
            raise ValueError(f"action {action!r} is not an integer") from None
        if a != action or not 0 <= a < self.n:
            raise ValueError(f"action {action!r} outside Discrete({self.n})")
        return a

    def mask(
        self, feasible: np.ndarray | None, turned: np.ndarray | None = None, *more: np.ndarray
    ) -> np.ndarray:
        """The action mask ``(n,)`` int8 from an ``(H, W)`` bool map of feasible top-left cells
        (and, with rotation, the map for the turned item; for polyominoes also the maps for two
        and three quarter turns, ``more``); skip (last) is always 1. ``None`` (no item) gives a
        mask where only skip is allowed."""
        out = np.zeros(self.n, dtype=np.int8)
        out[-1] = 1
        if feasible is not None:
            out[: self.cells] = np.asarray(feasible).ravel()
        if turned is not None:
            if not self.rotation:
                raise ValueError("a turned item's map needs a codec with rotation=True")
            out[self.cells : 2 * self.cells] = np.asarray(turned).ravel()
        if more:
            if len(more) > self.orientations - 2:
                raise ValueError(f"{2 + len(more)} maps for a codec of {self.orientations}")
            for k, m in enumerate(more, start=2):
                out[k * self.cells : (k + 1) * self.cells] = np.asarray(m).ravel()
        return out

    def feasible(self, mask: np.ndarray, orientation: int = 0) -> np.ndarray:
        """The ``(H, W)`` bool map of feasible top-left cells in an action mask (of the item as
        it arrives, or turned with ``orientation=1``, or 2 / 3 quarter turns)."""
        lo = orientation * self.cells
        return np.asarray(mask[lo : lo + self.cells], bool).reshape(self.height, self.width)


class _Blocks:
    """``k`` blocks of :class:`ActionCodec` placement actions, then one extra action per block:
    the layout :class:`BufferCodec` (a block per buffer slot, the extra a discard) and
    :class:`BinsCodec` (a block per open bin, the extra a close) share."""

    width: int
    height: int
    rotation: bool

    @property
    def _k(self) -> int:
        raise NotImplementedError

    @property
    def cell(self) -> ActionCodec:
        """The codec of one block (its placement actions only; skip is unused)."""
        return ActionCodec(self.width, self.height, self.rotation)

    @property
    def block(self) -> int:
        """Placement actions per block: ``orientations * W*H``."""
        return self.cell.skip

    @property
    def n(self) -> int:
        """Number of actions, ``k * (block + 1)``."""
        return self._k * (self.block + 1)

    def _extra(self, i: int) -> int:
        return self._k * self.block + int(i)

    def encode(self, i: int, row: int, col: int, orientation: int = 0) -> int:
        """Place into block ``i`` (a buffer slot, an open bin), top-left at ``(row, col)``."""
        return int(i) * self.block + self.cell.encode(row, col, orientation)

    def decode(self, action: object) -> tuple[int, int | None]:
        """``(block, cell action)``: the block and its :class:`ActionCodec` action (``None`` for
        the block's extra action); ``ValueError`` outside ``Discrete(n)``."""
        a = _check(action, self.n)
        if a >= self._k * self.block:
            return a - self._k * self.block, None
        return divmod(a, self.block)

    def _mask(self, blocks: list[np.ndarray | None], extra: list[bool]) -> np.ndarray:
        out = np.zeros(self.n, np.int8)
        for i, m in enumerate(blocks):
            if m is not None:
                out[i * self.block : (i + 1) * self.block] = m[: self.block]
            out[self._k * self.block + i] = bool(extra[i])
        return out


@dataclass(frozen=True)
class BufferCodec(_Blocks):
    """The flat action encoding of a buffer of ``slots`` items (``DeepPackEnv(buffer=k)``).

    Each slot ``i`` has one block of :class:`ActionCodec`'s placement actions
    (``B = orientations * W*H`` actions), then one discard action per slot::

        a = i*B + o*W*H + r*W + c     place buffer item i (orientation o) top-left at (r, c)
        a = k*B + i                   discard buffer item i

    Without rotation (``B = W*H``) that is ``a = i*W*H + r*W + c`` and ``a = k*W*H + i``;
    ``n = k*B + k``. ``buffer=1`` is exactly :class:`ActionCodec` (discard = skip).
    """

    width: int
    height: int
    slots: int
    rotation: bool = False

    @property
    def _k(self) -> int:
        return self.slots

    def discard(self, slot: int) -> int:
        """The action that discards buffer item ``slot``."""
        return self._extra(slot)

    def mask(self, blocks: list[np.ndarray | None]) -> np.ndarray:
        """The ``(n,)`` int8 mask from each slot's :class:`ActionCodec` mask (``None``: an
        empty slot, all its actions masked, discard included)."""
        return self._mask(blocks, [m is not None for m in blocks])


@dataclass(frozen=True)
class BinsCodec(_Blocks):
    """The flat action encoding of ``bins`` open bins (``DeepPackEnv(bins=m)``).

    Each open bin ``b`` has one block of :class:`ActionCodec`'s placement actions
    (``B = orientations * W*H``), then one close action per bin::

        a = b*B + o*W*H + r*W + c     place the item into open bin b, top-left at (r, c)
        a = m*B + b                   close bin b and open a fresh empty one in its slot

    Without rotation that is ``a = b*W*H + r*W + c`` and ``a = m*W*H + b``; ``n = m*B + m``.
    There is no skip: every item is packed.
    """

    width: int
    height: int
    bins: int
    rotation: bool = False

    @property
    def _k(self) -> int:
        return self.bins

    def close(self, b: int) -> int:
        """The action that closes open bin ``b``."""
        return self._extra(b)

    def mask(self, blocks: list[np.ndarray], closable: list[bool]) -> np.ndarray:
        """The ``(n,)`` int8 mask from each bin's :class:`ActionCodec` mask and whether each
        bin may be closed (it holds an item)."""
        return self._mask(list(blocks), list(closable))


def _check(action: object, n: int) -> int:
    """``action`` as an int in ``0 .. n - 1`` (the rules of :meth:`ActionCodec.check`)."""
    return ActionCodec(n - 1, 1).check(action)


@dataclass(frozen=True, eq=False)
class PackState:
    """Everything a policy or a trainer needs to know about one bin mid-episode.

    Immutable by convention: :func:`deeppack.transition.step` returns a new state and never
    writes into the arrays of the one it was given. :meth:`key` is a hashable summary for
    tables and caches.
    """

    free: np.ndarray
    """``(H, W)`` uint8, 1 = free, 0 = occupied."""
    ids: np.ndarray
    """``(H, W)`` int32: 0 on free cells, ``k`` on the cells of the k-th placed item."""
    t: int = 0
    """Items considered so far (placed, skipped or invalid)."""
    placed: int = 0
    """Items placed."""
    skipped: int = 0
    """Items skipped (the skip action)."""
    invalid: int = 0
    """Infeasible actions (their items are discarded)."""
    discarded: int = 0
    """Area (cells) of the items not placed: skipped or discarded by an infeasible action."""
    extra: dict = field(default_factory=dict, compare=False)
    """Room for a variant's fields (a lookahead, a buffer) until they are typed here."""

    @classmethod
    def empty(cls, width: int, height: int) -> PackState:
        """An empty ``width x height`` bin at step 0."""
        return cls(
            np.ones((height, width), dtype=np.uint8), np.zeros((height, width), dtype=np.int32)
        )

    @property
    def width(self) -> int:
        """Bin width W (columns)."""
        return int(self.free.shape[1])

    @property
    def height(self) -> int:
        """Bin height H (rows)."""
        return int(self.free.shape[0])

    @property
    def full(self) -> bool:
        """No free cell left."""
        return not self.free.any()

    @property
    def pe(self) -> float:
        """Packing efficiency: occupied area over bin area."""
        return float(self.free.size - int(self.free.sum())) / self.free.size

    def copy(self) -> PackState:
        """A deep copy (new arrays)."""
        return replace(self, free=self.free.copy(), ids=self.ids.copy(), extra=dict(self.extra))

    def key(self) -> tuple:
        """Hashable ``(free bytes, shape, t, discarded)``: what the agents' values depend on."""
        return (self.free.tobytes(), self.free.shape, self.t, self.discarded)

    def counts(self) -> dict[str, int]:
        """``{"placed", "skipped", "invalid"}``."""
        return {"placed": self.placed, "skipped": self.skipped, "invalid": self.invalid}


def parse_size(text: str, name: str = "size", number: type = int) -> tuple:
    """``"WxH"`` (``×`` also accepted) as ``(W, H)``: the one parser of size strings.

    ``number=int`` (bins, grids, images) requires positive whole numbers; ``number=float``
    (millimetres) positive reals.

    Raises:
        ValueError: naming ``name`` and the text, when it is not two positive numbers.
    """
    unit = "whole numbers" if number is int else "numbers"
    try:
        a, b = str(text).strip().lower().replace("×", "x").split("x")
        vals = (number(a), number(b))
    except ValueError:
        raise ValueError(f"{name} must look like WxH with positive {unit}, got {text!r}") from None
    if not all(v > 0 and np.isfinite(v) for v in vals):
        raise ValueError(f"{name} must look like WxH with positive {unit}, got {text!r}")
    return vals
