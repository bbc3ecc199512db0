"""The incoming item's footprint in grid cells: from a depth frame, a binary mask, or mm.

Rounding is up, so the item never overflows the cells it is given, with a small
``tolerance`` (in cells) for measurement error: a side measured at ``k + tolerance`` cells or
less counts as ``k`` cells. The footprint is the item's axis-aligned bounding box in the bin's
axes, so a turned item gets the cells that hold it turned.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .depth import DEFAULT_THRESHOLD_MM, Calibration
from .errors import VisionError, real, show

DEFAULT_TOLERANCE = 0.05
"""Sides up to this many cells over a whole number of cells round down to it."""
DEFAULT_TOLERANCE_PX = 1.5
"""From a depth frame, the tolerance is at least this many pixels (the measurement's grain)."""


def cells_for(length_cells: float, tolerance: float = DEFAULT_TOLERANCE) -> int:
    """Cells needed for a side ``length_cells`` long (in cells): ``ceil(length - tolerance)``."""
    if not (math.isfinite(length_cells) and length_cells > 0):
        raise VisionError(f"item side must be a positive length, got {show(length_cells)}")
    if not 0 <= tolerance < 1:
        raise VisionError(f"tolerance must be in [0, 1), got {show(tolerance)}")
    return max(1, math.ceil(length_cells - tolerance))


def _check_fits(w: int, h: int, bin_cells: tuple[int, int], what: str) -> tuple[int, int]:
    bw, bh = bin_cells
    if w > bw or h > bh:
        raise VisionError(
            f"item larger than the bin: {what} needs {w} x {h} cells, the bin is {bw} x {bh}"
        )
    return w, h


def item_from_mm(
    size_mm: Sequence[float],
    cell_mm: Sequence[float],
    bin_cells: tuple[int, int],
    tolerance: float = DEFAULT_TOLERANCE,
) -> tuple[int, int]:
    """``(width, height)`` in cells of an item ``size_mm = (width, length)`` mm.

    Args:
        cell_mm: a cell's ``(width, height)`` in mm.
        bin_cells: the bin's ``(width, height)`` in cells.
    """
    try:
        wmm, hmm = (real(v) for v in size_mm)
        cw, ch = (real(v) for v in cell_mm)
    except (TypeError, ValueError, OverflowError):
        raise VisionError(
            "item size and cell size must be (width, height) in mm, "
            f"got {show(size_mm)}, {show(cell_mm)}"
        ) from None
    if not (math.isfinite(cw) and math.isfinite(ch) and cw > 0 and ch > 0):
        raise VisionError(f"cell size must be positive mm, got {show(cell_mm)}")
    w, h = cells_for(wmm / cw, tolerance), cells_for(hmm / ch, tolerance)
    return _check_fits(w, h, bin_cells, f"a {wmm:g} x {hmm:g} mm item")


def item_from_mask(
    mask: object,
    mm_per_px: float | Sequence[float],
    cell_mm: Sequence[float],
    bin_cells: tuple[int, int],
    tolerance: float = DEFAULT_TOLERANCE,
) -> tuple[int, int]:
    """``(width, height)`` in cells of a top-view binary mask (non-zero = item).

    Args:
        mask: ``(rows, cols)`` array, bool or numbers; the item is its non-zero pixels.
        mm_per_px: the mask's scale at the item's top, one value or ``(x, y)``.
    """
    try:
        arr = np.asarray(mask)
    except (TypeError, ValueError, OverflowError):
        raise VisionError("item mask is not an array") from None
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise VisionError(f"item mask must be a 2-D (rows, cols) image, got shape {arr.shape}")
    if not (arr.dtype == bool or arr.dtype.kind in "iuf"):
        raise VisionError(f"item mask must be bool or numeric, got dtype {arr.dtype}")
    on = np.asarray(arr != 0) & ~np.isnan(arr) if arr.dtype.kind == "f" else np.asarray(arr != 0)
    if not on.any():
        raise VisionError("item mask is empty: no item pixel")
    try:
        if np.ndim(mm_per_px) == 0:
            sx = sy = real(mm_per_px)  # type: ignore[arg-type]
        else:
            sx, sy = (real(v) for v in mm_per_px)  # type: ignore[union-attr]
    except (TypeError, ValueError, OverflowError):
        raise VisionError(f"mm_per_px must be a number or (x, y), got {show(mm_per_px)}") from None
    if not (math.isfinite(sx) and math.isfinite(sy) and sx > 0 and sy > 0):
        raise VisionError(f"mm_per_px must be positive, got {show(mm_per_px)}")
    cols = np.flatnonzero(on.any(axis=0))
    rows = np.flatnonzero(on.any(axis=1))
    size = ((cols[-1] - cols[0] + 1) * sx, (rows[-1] - rows[0] + 1) * sy)
    return item_from_mm(size, cell_mm, bin_cells, tolerance)


def item_from_depth(
    depth: object,
    calibration: Calibration,
    threshold_mm: float = DEFAULT_THRESHOLD_MM,
    tolerance: float = DEFAULT_TOLERANCE,
    units: str = "mm",
    name: str = "item frame",
    tolerance_px: float = DEFAULT_TOLERANCE_PX,
) -> tuple[int, int]:
    """``(width, height)`` in cells of the item in a depth frame of the otherwise empty bin.

    The frame comes from the calibrated camera. The item's pixels (above ``threshold_mm``; only
    the largest blob of them after a 3 x 3 opening, so specks of noise are not the item) are
    parallax-corrected to where they stand on the floor. Their extent along the bin's axes (the
    top face's plus one pixel's pitch, or the whole item's if larger) is the item's size,
    rounded up by :func:`cells_for` with a tolerance of ``tolerance`` cells or ``tolerance_px``
    pixels, whichever is larger (the measurement is good to about a pixel: an item up to that
    much over a whole number of cells gets that number).
    """
    w, h, _u, _v, _ext = _footprint(
        depth, calibration, threshold_mm, tolerance, units, tolerance_px, name
    )
    return w, h


DEFAULT_FILL = 0.2
"""A cell of an irregular item's box is the item's when it holds at least this fraction of a
full cell's floor points (see :func:`item_shape_from_depth`)."""


def item_shape_from_depth(
    depth: object,
    calibration: Calibration,
    threshold_mm: float = DEFAULT_THRESHOLD_MM,
    tolerance: float = DEFAULT_TOLERANCE,
    units: str = "mm",
    name: str = "item frame",
    tolerance_px: float = DEFAULT_TOLERANCE_PX,
    fill: float = DEFAULT_FILL,
):
    """The item in a depth frame of the otherwise empty bin as a grid item: its cells, not only
    its box. An L- or T-shaped item comes back as a :class:`~deeppack.types.MaskItem`; a box as
    the plain ``(width, height)`` :class:`~deeppack.types.Item` that :func:`item_from_depth`
    measures.

    The box is :func:`item_from_depth`'s ``w x h`` cells; the item's floor points (the same
    parallax-corrected pixels) are binned into those ``w x h`` cells over the measured extent,
    and a cell is the item's when it holds at least ``fill`` of a full cell's points (the 90th
    percentile of the non-empty cells' counts). The low default keeps every cell the item
    reaches into by more than a sliver, so the mask never under-covers the item; the largest
    4-connected part is kept.
    """
    from ..types import Item

    if not 0 < fill < 1:
        raise VisionError(f"fill must be in (0, 1), got {show(fill)}")
    w, h, u, v, (ext_u, ext_v) = _footprint(
        depth, calibration, threshold_mm, tolerance, units, tolerance_px, name
    )
    if w * h == 1:
        return Item(1, 1)
    col = np.clip(((u - u.min()) / max(ext_u, 1e-9) * w).astype(np.int64), 0, w - 1)
    row = np.clip(((v - v.min()) / max(ext_v, 1e-9) * h).astype(np.int64), 0, h - 1)
    counts = np.bincount(row * w + col, minlength=w * h).reshape(h, w)
    full = float(np.percentile(counts[counts > 0], 90))
    on = counts >= fill * full
    from scipy import ndimage

    labels, n = ndimage.label(on, structure=np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], bool))
    if n > 1:
        on = labels == np.bincount(labels[labels > 0]).argmax()
    rows = np.flatnonzero(on.any(axis=1))
    cols = np.flatnonzero(on.any(axis=0))
    mask = on[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    return Item.from_mask(mask, calibration.width, calibration.height, "the item")


def _footprint(
    depth: object,
    calibration: Calibration,
    threshold_mm: float,
    tolerance: float,
    units: str,
    tolerance_px: float,
    name: str = "item frame",
) -> tuple[int, int, np.ndarray, np.ndarray, tuple[float, float]]:
    """``(w, h, u, v, (ext_u, ext_v))``: the item's box in cells, its floor points and their
    extent in cells (see :func:`item_from_depth`)."""
    occ, u, v, t, _valid = calibration.feet_with_mask(depth, threshold_mm, units, name, None)
    if u.size == 0:
        raise VisionError(
            f"no item in the item frame (nothing stands {threshold_mm:g} mm above the floor)"
        )
    keep = _largest_blob(calibration, occ)
    u, v, t = u[keep], v[keep], t[keep]
    pw, ph = calibration.px_per_cell
    # The top face's pixel centres lie up to half a pixel inside its edges; the walls' feet lie
    # on the edges: take whichever reaches further.
    top = t <= float(t.min()) * 1.01  # within 1 % of the depth of the highest pixel
    tm = float(t[top].mean())
    ext_u = max(float(u.max() - u.min()), float(np.ptp(u[top])) + tm / pw)
    ext_v = max(float(v.max() - v.min()), float(np.ptp(v[top])) + tm / ph)
    try:
        tolerance_px = real(tolerance_px)
    except (TypeError, ValueError, OverflowError):
        raise VisionError(f"tolerance_px must be a number, got {show(tolerance_px)}") from None
    if not (math.isfinite(tolerance_px) and tolerance_px >= 0):
        raise VisionError(f"tolerance_px must be >= 0, got {show(tolerance_px)}")
    tol_u = min(max(tolerance, tolerance_px / pw), 0.5)
    tol_v = min(max(tolerance, tolerance_px / ph), 0.5)
    w, h = cells_for(ext_u, tol_u), cells_for(ext_v, tol_v)
    _check_fits(
        w, h, (calibration.width, calibration.height), f"the item ({ext_u:.2f} x {ext_v:.2f} cells)"
    )
    return w, h, u, v, (ext_u, ext_v)


def _largest_blob(calibration: Calibration, occ: np.ndarray) -> np.ndarray:
    """Of the occupied region pixels (``occ``, ``(N,)`` bool), which belong to the largest
    8-connected blob in the image after a 3 x 3 opening (which keeps a rectangle whole and
    drops specks): a bool mask over ``occ``'s true entries."""
    from scipy import ndimage

    cols = calibration.image_shape[1]
    idx = calibration.region_pixels[occ]
    y, x = np.divmod(idx, cols)
    y0, x0 = int(y.min()), int(x.min())
    img = np.zeros((int(y.max()) - y0 + 1, int(x.max()) - x0 + 1), dtype=bool)
    img[y - y0, x - x0] = True
    square = np.ones((3, 3), dtype=bool)
    opened = ndimage.binary_opening(img, structure=square)  # specks stuck to the edge go
    if opened.any():
        img = opened
    labels, n = ndimage.label(img, structure=square)
    lab = labels[y - y0, x - x0]
    if n <= 1:
        return lab > 0
    return lab == np.bincount(lab[lab > 0]).argmax()
