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
    # Pad with occupied cells (0) to count walls as contact.
    blocked = np.pad(1 - free.astype(np.int32), 1, constant_values=1)  # (H+2, W+2)
    w, h = item_width, item_height
    out = np.zeros((H, W), dtype=np.int32)
    nr, nc = H - h + 1, W - w + 1
    if nr <= 0 or nc <= 0:
        return out
    # Row sums over w consecutive columns, column sums over h consecutive rows.
    row_run = np.cumsum(np.pad(blocked, ((0, 0), (1, 0))), axis=1)
    row_run = row_run[:, w:] - row_run[:, :-w]  # (H+2, W+3-w): run starting at padded col j
    col_run = np.cumsum(np.pad(blocked, ((1, 0), (0, 0))), axis=0)
    col_run = col_run[h:, :] - col_run[:-h, :]  # (H+3-h, W+2)
    # In padded coordinates the item spans rows r+1..r+h, columns c+1..c+w.
    top = row_run[0:nr, 1 : nc + 1]
    bottom = row_run[h + 1 : h + 1 + nr, 1 : nc + 1]
    left = col_run[1 : nr + 1, 0:nc]
    right = col_run[1 : nr + 1, w + 1 : w + 1 + nc]
    out[:nr, :nc] = top + bottom + left + right
    return out
