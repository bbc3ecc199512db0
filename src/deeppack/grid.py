"""Pure grid functions: feasibility, placement, clusters and compactness.

Conventions, fixed here and used everywhere in deeppack:

- A bin of width ``W`` and height ``H`` is a ``free`` map: ``np.ndarray`` of shape ``(H, W)``,
  rows first, dtype ``uint8``, **1 = free, 0 = occupied** (the paper's Fig. 1 encoding, and
  channel 0 of the environment's observation).
- Cell ``(r, c)`` is row ``r`` from the top and column ``c`` from the left.
- An item is ``(width, height)`` = (columns, rows). Placing it with its top-left cell at
  ``(r, c)`` covers rows ``r .. r + height - 1`` and columns ``c .. c + width - 1``.
- Actions are encoded in one place, :class:`deeppack.types.ActionCodec` (``a = r * W + c``
  places the item's top-left cell at ``(r, c)``; ``a = W * H`` is skip).

Every function here is pure (inputs are never modified) unless its name ends in ``_``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import ndimage

_FOUR_CONNECTED = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)


class Cluster(NamedTuple):
    """A 4-connected component of occupied cells."""

    size: int
    """Number of cells in the cluster."""
    bbox_area: int
    """Area of the smallest axis-aligned rectangle enclosing the cluster."""

    @property
    def compactness(self) -> float:
        """``size / bbox_area``, in (0, 1]."""
        return self.size / self.bbox_area


def validate_item(item: object, width: int, height: int) -> tuple[int, int]:
    """Return ``item`` as ``(w, h)`` ints, or raise ``ValueError`` naming the item.

    An item must be a pair of integers with ``1 <= w <= width`` and ``1 <= h <= height``.
    """
    try:
        w, h = item  # type: ignore[misc]
    except (TypeError, ValueError):
        raise ValueError(f"item {item!r} is not a (width, height) pair") from None
    for v in (w, h):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise ValueError(f"item {item!r} must have integer width and height")
    w, h = int(w), int(h)
    if not (1 <= w <= width and 1 <= h <= height):
        raise ValueError(
            f"item {item!r} (width {w}, height {h}) does not fit a {width} x {height} bin: "
            f"need 1 <= width <= {width} and 1 <= height <= {height}"
        )
    return w, h


def validate_free(free: object) -> np.ndarray:
    """Return ``free`` as a ``(H, W)`` uint8 array of 0/1, or raise ``ValueError``."""
    arr = np.asarray(free)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"bin grid must be a 2-D (H, W) array, got shape {arr.shape}")
    if arr.dtype == bool:
        return arr.astype(np.uint8)
    if not np.issubdtype(arr.dtype, np.number) or not np.isin(arr, (0, 1)).all():
        raise ValueError("bin grid must be binary (1 = free, 0 = occupied)")
    return arr.astype(np.uint8, copy=False)


def occupied_sat(free: np.ndarray) -> np.ndarray:
    """Summed-area table of occupied cells: ``(H + 1, W + 1)`` int32, zero first row and column.

    ``sat[r, c]`` is the number of occupied cells in rows ``< r`` and columns ``< c``.
    """
    H, W = free.shape
    sat = np.zeros((H + 1, W + 1), dtype=np.int32)
    np.cumsum(np.cumsum(1 - free.astype(np.int32), axis=0), axis=1, out=sat[1:, 1:])
    return sat


def feasible_map(
    free: np.ndarray, item_width: int, item_height: int, sat: np.ndarray | None = None
) -> np.ndarray:
    """Where the item's top-left cell may go.

    Args:
        free: ``(H, W)`` uint8, 1 = free.
        item_width, item_height: the item's size in cells.
        sat: optional precomputed :func:`occupied_sat` of ``free`` (saves time when many items
            are tested against one grid).

    Returns:
        ``(H, W)`` bool; ``True`` at ``(r, c)`` when the item placed there lies inside the bin
        and covers only free cells.
    """
    H, W = free.shape
    out = np.zeros((H, W), dtype=bool)
    if item_width > W or item_height > H:
        return out
    if sat is None:
        sat = occupied_sat(free)
    h, w = item_height, item_width
    window = sat[h:, w:] - sat[:-h, w:] - sat[h:, :-w] + sat[:-h, :-w]  # (H-h+1, W-w+1)
    np.equal(window, 0, out=out[: H - h + 1, : W - w + 1])
    return out


def fits(free: np.ndarray, item_width: int, item_height: int, row: int, col: int) -> bool:
    """Whether the item with its top-left cell at ``(row, col)`` is inside and on free cells."""
    H, W = free.shape
    if row < 0 or col < 0 or row + item_height > H or col + item_width > W:
        return False
    return bool(free[row : row + item_height, col : col + item_width].all())


def place(free: np.ndarray, item_width: int, item_height: int, row: int, col: int) -> np.ndarray:
    """Return a copy of ``free`` with the item placed at ``(row, col)``.

    Raises:
        ValueError: when the placement is infeasible (outside the bin or overlapping).
    """
    out = free.copy()
    place_(out, item_width, item_height, row, col)
    return out


def place_(free: np.ndarray, item_width: int, item_height: int, row: int, col: int) -> None:
    """In-place :func:`place`."""
    if not fits(free, item_width, item_height, row, col):
        raise ValueError(
            f"item ({item_width} x {item_height}) does not fit at row {row}, col {col}"
        )
    free[row : row + item_height, col : col + item_width] = 0


def label_clusters(free: np.ndarray) -> tuple[np.ndarray, int]:
    """Connected-component labelling of the occupied cells, 4-connectivity.

    Returns:
        ``labels``: ``(H, W)`` int32, 0 on free cells and ``1..n`` on occupied cells (the paper's
        Fig. 2 draws free cells as -1; subtract 1 from ``labels`` where it is 0 to get that view);
        ``n``: the number of clusters.
    """
    labels, n = ndimage.label(free == 0, structure=_FOUR_CONNECTED)
    return labels.astype(np.int32, copy=False), int(n)


def cluster_sizes(free: np.ndarray) -> list[int]:
    """Sizes of all clusters, in label order."""
    labels, n = label_clusters(free)
    return np.bincount(labels.ravel(), minlength=n + 1)[1:].tolist()


def cluster_at(free: np.ndarray, row: int, col: int) -> Cluster:
    """The cluster containing occupied cell ``(row, col)``.

    Raises:
        ValueError: if the cell is free.
    """
    if free[row, col]:
        raise ValueError(f"cell ({row}, {col}) is free; it belongs to no cluster")
    labels, _ = label_clusters(free)
    member = labels == labels[row, col]
    rows = np.flatnonzero(member.any(axis=1))
    cols = np.flatnonzero(member.any(axis=0))
    bbox = (rows[-1] - rows[0] + 1) * (cols[-1] - cols[0] + 1)
    return Cluster(size=int(member.sum()), bbox_area=int(bbox))


def compactness(free: np.ndarray, row: int, col: int) -> float:
    """Compactness (size over bounding-rectangle area) of the cluster containing ``(row, col)``."""
    return cluster_at(free, row, col).compactness


def packing_efficiency(free: np.ndarray) -> float:
    """PE = occupied area / bin area."""
    return float(free.size - int(free.sum())) / free.size


def item_image(item_width: int, item_height: int, width: int, height: int) -> np.ndarray:
    """The item channel: ``(H, W)`` uint8, 0 on the item's cells (top-left corner), 1 elsewhere.

    ``item_width = item_height = 0`` gives the all-ones image (no item).
    """
    img = np.ones((height, width), dtype=np.uint8)
    img[:item_height, :item_width] = 0
    return img


def item_from_image(image: np.ndarray) -> tuple[int, int]:
    """Read ``(width, height)`` back from an item channel (0 = item cells, top-left aligned).

    Returns ``(0, 0)`` for an all-ones image (no item).
    """
    cells = np.asarray(image) == 0
    if not cells.any():
        return 0, 0
    h = int(cells.any(axis=1).sum())
    w = int(cells.any(axis=0).sum())
    return w, h


def contact_map(free: np.ndarray, item_width: int, item_height: int) -> np.ndarray:
    """For every top-left cell, how many unit edges of the item touch occupied cells or walls.

    Returns ``(H, W)`` int32; meaningful only where :func:`feasible_map` is ``True``.
    """
    H, W = free.shape
    w, h = item_width, item_height
    out = np.zeros((H, W), dtype=np.int32)
    nr, nc = H - h + 1, W - w + 1
    if nr <= 0 or nc <= 0:
        return out
    # Blocked cells (occupied, or the wall ring around the bin) and their running sums along
    # rows (rc, a zero column first) and along columns (cc, a zero row first).
    blocked = np.ones((H + 2, W + 2), np.int32)
    np.subtract(1, free, out=blocked[1:-1, 1:-1], casting="unsafe")
    rc = np.zeros((H + 2, W + 3), np.int32)
    np.cumsum(blocked, axis=1, out=rc[:, 1:])
    cc = np.zeros((H + 3, W + 2), np.int32)
    np.cumsum(blocked, axis=0, out=cc[1:, :])
    # In padded coordinates the item spans rows r+1..r+h and columns c+1..c+w: the blocked
    # cells in the row above and below it (w wide) and the columns left and right (h high).
    o = out[:nr, :nc]
    np.subtract(rc[0:nr, w + 1 : w + 1 + nc], rc[0:nr, 1 : 1 + nc], out=o)  # top
    o += rc[h + 1 : h + 1 + nr, w + 1 : w + 1 + nc]  # bottom
    o -= rc[h + 1 : h + 1 + nr, 1 : 1 + nc]
    o += cc[1 + h : 1 + h + nr, 0:nc]  # left
    o -= cc[1 : 1 + nr, 0:nc]
    o += cc[1 + h : 1 + h + nr, w + 1 : w + 1 + nc]  # right
    o -= cc[1 : 1 + nr, w + 1 : w + 1 + nc]
    return out


# ---------------------------------------------------------------------------- irregular items
# An irregular item is a 0/1 mask, ``(rows, cols)`` uint8, 1 on the item's cells: 4-connected,
# no empty border row or column (so its shape is its bounding box, ``cols`` wide and ``rows``
# high); placed with the bounding box's top-left cell at ``(r, c)`` it covers ``(r + i, c + j)``
# for every ``mask[i, j] == 1``. A rectangle is the all-ones mask. The functions below take an
# item object duck-typed as :class:`deeppack.types.Item` (``width``, ``height``, ``mask``,
# ``rectangular``) and keep the rectangle fast paths above for rectangles.


def validate_mask(obj: object, width: int, height: int, name: str = "item") -> np.ndarray:
    """``obj`` (a list of rows of 0/1, or a 2-D array) as a ``(rows, cols)`` uint8 mask, or a
    one-line ``ValueError`` naming ``name``: empty, not 0/1, ragged, with an empty border row or
    column, not 4-connected, or larger than the ``width x height`` bin. The size is checked
    before anything is copied."""
    if isinstance(obj, np.ndarray):
        if obj.ndim != 2:
            raise ValueError(f"{name}: a mask must be 2-D (rows of 0/1), got shape {obj.shape}")
        rows = obj
    elif isinstance(obj, (list, tuple)):
        rows = obj
    else:
        raise ValueError(f"{name}: a mask must be a list of rows of 0/1, got {type(obj).__name__}")
    if len(rows) == 0:
        raise ValueError(f"{name}: the mask is empty (no rows)")
    if len(rows) > height:
        raise ValueError(
            f"{name}: the mask has {len(rows)} rows, larger than the {width} x {height} bin"
        )
    if not isinstance(rows, np.ndarray):
        for i, row in enumerate(rows):
            if not isinstance(row, (list, tuple)):
                raise ValueError(f"{name}: mask row {i} is not a list of 0/1, got {row!r}")
            if len(row) > width:
                raise ValueError(
                    f"{name}: mask row {i} has {len(row)} columns, larger than the "
                    f"{width} x {height} bin"
                )
            if len(row) != len(rows[0]):
                raise ValueError(
                    f"{name}: mask rows have different lengths ({len(rows[0])}, {len(row)})"
                )
            for v in row:
                if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v not in (0, 1):
                    raise ValueError(f"{name}: mask cells must be 0 or 1, got {v!r}")
        arr = np.array(rows, dtype=np.uint8).reshape(len(rows), len(rows[0]))
    else:
        if rows.shape[1] > width:
            raise ValueError(
                f"{name}: the mask has {rows.shape[1]} columns, larger than the "
                f"{width} x {height} bin"
            )
        if rows.dtype != bool and (rows.dtype.kind not in "iuf" or not np.isin(rows, (0, 1)).all()):
            raise ValueError(f"{name}: mask cells must be 0 or 1")
        arr = rows.astype(np.uint8)
    if arr.size == 0 or not arr.any():
        raise ValueError(f"{name}: the mask is empty (no cell is 1)")
    if not (arr[0].any() and arr[-1].any() and arr[:, 0].any() and arr[:, -1].any()):
        raise ValueError(f"{name}: the mask has an empty border row or column (crop it)")
    _, n = ndimage.label(arr, structure=_FOUR_CONNECTED)
    if n != 1:
        raise ValueError(f"{name}: the mask is not 4-connected ({n} separate parts)")
    return arr


def mask_cells(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(rows, cols)`` int64 offsets of a mask's cells from its bounding box's top-left."""
    r, c = np.nonzero(mask)
    return r.astype(np.int64), c.astype(np.int64)


def mask_edges(mask: np.ndarray) -> list[tuple[int, int]]:
    """The cells just outside the item across each of its boundary unit edges, as offsets from
    the bounding box's top-left (``-1 .. rows`` / ``-1 .. cols``), one entry per edge (a cell
    beside two item cells appears twice). ``len`` is the item's perimeter."""
    m = np.pad(np.asarray(mask, bool), 1)
    out = []
    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        nb = np.roll(np.roll(m, -dr, axis=0), -dc, axis=1)  # nb[i, j] = m[i + dr, j + dc]
        ii, jj = np.nonzero(m & ~nb)
        out += [(int(i) - 1 + dr, int(j) - 1 + dc) for i, j in zip(ii, jj, strict=True)]
    return out


def mask_feasible_map(free: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """:func:`feasible_map` of an irregular item: ``(H, W)`` bool, ``True`` at ``(r, c)`` when
    the mask with its bounding box's top-left there lies inside the bin on free cells only."""
    H, W = free.shape
    h, w = mask.shape
    out = np.zeros((H, W), dtype=bool)
    if w > W or h > H:
        return out
    nr, nc = H - h + 1, W - w + 1
    ok = np.ones((nr, nc), dtype=bool)
    fb = free.astype(bool, copy=False)
    for i, j in zip(*mask_cells(mask), strict=True):
        ok &= fb[i : i + nr, j : j + nc]
    out[:nr, :nc] = ok
    return out


def mask_fits(free: np.ndarray, mask: np.ndarray, row: int, col: int) -> bool:
    """Whether the mask placed with its bounding box's top-left at ``(row, col)`` is inside the
    bin and on free cells only."""
    H, W = free.shape
    h, w = mask.shape
    if row < 0 or col < 0 or row + h > H or col + w > W:
        return False
    return not bool((mask.astype(bool) & (free[row : row + h, col : col + w] == 0)).any())


def mask_contact_map(free: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """:func:`contact_map` of an irregular item: for every top-left cell, how many of the item's
    boundary unit edges touch occupied cells or walls. ``(H, W)`` int32, meaningful only where
    :func:`mask_feasible_map` is ``True``; equal to :func:`contact_map` for the all-ones mask."""
    H, W = free.shape
    h, w = mask.shape
    out = np.zeros((H, W), dtype=np.int32)
    nr, nc = H - h + 1, W - w + 1
    if nr <= 0 or nc <= 0:
        return out
    blocked = np.pad(1 - free.astype(np.int32), 1, constant_values=1)  # (H+2, W+2)
    acc = np.zeros((nr, nc), dtype=np.int32)
    for i, j in mask_edges(mask):
        acc += blocked[i + 1 : i + 1 + nr, j + 1 : j + 1 + nc]
    out[:nr, :nc] = acc
    return out


def mask_image(mask: np.ndarray, width: int, height: int) -> np.ndarray:
    """The item channel of an irregular item: ``(H, W)`` uint8, 0 on the mask's cells with its
    bounding box in the top-left corner, 1 elsewhere."""
    img = np.ones((height, width), dtype=np.uint8)
    h, w = mask.shape
    img[:h, :w] -= np.asarray(mask, np.uint8)
    return img


def mask_from_image(image: np.ndarray) -> np.ndarray | None:
    """Read a mask back from an item channel (0 = item cells, bounding box top-left aligned):
    the ``(rows, cols)`` uint8 mask, or ``None`` for an all-ones image (no item).

    Raises:
        ValueError: the zeros do not start in row 0 and column 0, or are not 4-connected.
    """
    cells = np.asarray(image) == 0
    if not cells.any():
        return None
    rows = np.flatnonzero(cells.any(axis=1))
    cols = np.flatnonzero(cells.any(axis=0))
    if rows[0] != 0 or cols[0] != 0:
        raise ValueError("observation's item channel is not aligned to the top-left corner")
    mask = cells[: rows[-1] + 1, : cols[-1] + 1].astype(np.uint8)
    _, n = ndimage.label(mask, structure=_FOUR_CONNECTED)
    if n != 1:
        raise ValueError(f"observation's item is not 4-connected ({n} separate parts)")
    return mask


def item_feasible_map(free: np.ndarray, item, sat: np.ndarray | None = None) -> np.ndarray:
    """:func:`feasible_map` of any item (a ``(w, h)`` pair or a :class:`~deeppack.types.Item`,
    rectangle or mask): the rectangle fast path for rectangles."""
    if getattr(item, "rectangular", True):
        return feasible_map(free, int(item[0]), int(item[1]), sat)
    return mask_feasible_map(free, item.mask)


def item_contact_map(free: np.ndarray, item) -> np.ndarray:
    """:func:`contact_map` of any item (rectangle or mask)."""
    if getattr(item, "rectangular", True):
        return contact_map(free, int(item[0]), int(item[1]))
    return mask_contact_map(free, item.mask)


def item_fits(free: np.ndarray, item, row: int, col: int) -> bool:
    """:func:`fits` of any item (rectangle or mask)."""
    if getattr(item, "rectangular", True):
        return fits(free, int(item[0]), int(item[1]), row, col)
    return mask_fits(free, item.mask, row, col)
