"""Frame-fed bins: uploaded depth frames read exactly as ``deeppack pack`` reads its files.

The uploads are read in memory by :func:`deeppack.vision.io.read_depth_bytes`, the reader of
``deeppack pack``'s files, so the formats, units and limits are those of the CLI;
calibration is :class:`deeppack.vision.Calibration` with the CLI's flags as form fields.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from .bins import BinError

_PNG = b"\x89PNG\r\n\x1a\n"
_NPY = b"\x93NUMPY"

CALIBRATION_FIELDS = ("region", "bin_mm", "focal_px")
"""Form fields that calibrate (taken with a ``reference`` frame), as ``deeppack pack`` flags."""
READ_FIELDS = ("threshold_mm", "occupied_fraction", "min_valid", "flying_mm")
"""Form fields of each reading, as ``deeppack pack`` flags (their defaults too)."""


def read_upload(data: bytes, name: str, units: str = "auto") -> np.ndarray:
    """An uploaded depth frame (16-bit PNG in mm, or ``.npy``) as float32 mm, read in memory
    by :func:`deeppack.vision.io.read_depth_bytes` (the CLI's formats, units and limits)."""
    from ..vision import VisionError
    from ..vision.io import read_depth_bytes

    if not data:
        raise BinError(f"{name}: empty upload")
    if data[:8] != _PNG and data[:6] != _NPY:
        raise BinError(f"{name}: neither a PNG nor a .npy depth image")
    try:
        return read_depth_bytes(data, "the upload", units=units)
    except VisionError as exc:
        raise BinError(f"{name}: {exc}") from None


def parse_numbers(text: str, name: str, counts: tuple[int, ...]) -> list[float]:
    try:
        vals = [float(v) for v in text.replace(";", ",").replace("x", ",").split(",")]
    except ValueError:
        raise BinError(f"{name} must be comma-separated numbers, got {text!r:.60}") from None
    if len(vals) not in counts or not all(np.isfinite(vals)):
        raise BinError(f"{name} must be {' or '.join(map(str, counts))} finite numbers")
    return vals


def calibrate(reference: np.ndarray, width: int, height: int, fields: dict[str, Any]) -> Any:
    """The bin's :class:`~deeppack.vision.Calibration` from the empty-bin frame."""
    from ..vision import Calibration, VisionError

    region = fields.get("region")
    if region is not None:
        vals = parse_numbers(region, "region", (4, 8))
        region = vals if len(vals) == 4 else np.reshape(vals, (4, 2))
    bin_mm = fields.get("bin_mm")
    if bin_mm is not None:
        bin_mm = parse_numbers(bin_mm, "bin_mm", (2,))
    try:
        return Calibration(
            reference,
            grid=(width, height),
            region=region,
            bin_mm=bin_mm,
            focal_px=fields.get("focal_px"),
        )
    except VisionError as exc:
        raise BinError(f"reference: {exc}") from None


def read_grid(cal: Any, depth: np.ndarray, fields: dict[str, Any]) -> Any:
    from ..vision import VisionError
    from ..vision.depth import DEFAULT_MIN_VALID, DEFAULT_OCCUPIED_FRACTION, DEFAULT_THRESHOLD_MM

    kw = {
        "threshold_mm": DEFAULT_THRESHOLD_MM,
        "occupied_fraction": DEFAULT_OCCUPIED_FRACTION,
        "min_valid": DEFAULT_MIN_VALID,
    }
    kw.update({k: v for k, v in fields.items() if k in READ_FIELDS and v is not None})
    try:
        return cal.read(depth, **kw)
    except VisionError as exc:
        raise BinError(f"depth: {exc}") from None


def item_cells(
    cal: Any, fields: dict[str, Any], item_depth: np.ndarray | None, shape: bool = False
) -> tuple:
    """``((w, h), source)``: the item from its frame, its size in mm or in cells (exactly one).

    With ``shape`` (a polyomino bin) and no ``item_box`` field, an item frame is read as
    ``deeppack pack`` reads ``--item``: by :func:`~deeppack.vision.item_shape_from_depth`, so an
    L- or T-shaped item comes back as its :class:`~deeppack.types.MaskItem` (a box as its
    ``(w, h)``); otherwise (a rectangle bin, or ``item_box`` like ``--item-box``) it is rounded
    up to its bounding box by :func:`~deeppack.vision.item_from_depth`."""
    from ..vision import VisionError, item_from_depth, item_from_mm, item_shape_from_depth

    given = [k for k in ("item", "item_mm", "item_cells") if fields.get(k) is not None]
    if item_depth is not None:
        given.insert(0, "item")
    given = list(dict.fromkeys(given))
    if len(given) != 1:
        raise BinError("give the item once: an 'item' frame, 'item_mm' WxH or 'item_cells' WxH")
    grid = (cal.width, cal.height)
    try:
        if item_depth is not None:
            thr = fields.get("threshold_mm")
            kw = {} if thr is None else {"threshold_mm": thr}
            measure = (
                item_shape_from_depth if shape and not fields.get("item_box") else item_from_depth
            )
            return measure(item_depth, cal, name="item frame", **kw), "item frame"
        if fields.get("item_mm") is not None:
            if cal.cell_mm is None:
                raise BinError("item_mm needs the bin's size: give bin_mm with the reference")
            mm = parse_numbers(fields["item_mm"], "item_mm", (2,))
            return item_from_mm(mm, cal.cell_mm, grid), f"{mm[0]:g} x {mm[1]:g} mm"
    except VisionError as exc:
        raise BinError(f"item: {exc}") from None
    w, h = parse_numbers(fields["item_cells"], "item_cells", (2,))
    if w != int(w) or h != int(h) or w < 1 or h < 1:
        raise BinError("item_cells takes whole positive cells, like 2x2")
    return (int(w), int(h)), "given in cells"


VIEW_SIDE = 320
"""The web view's picture of a frame is at most this many pixels a side."""


def view_depth(depth: np.ndarray) -> np.ndarray:
    """The frame subsampled to at most :data:`VIEW_SIDE` pixels a side, float32 mm: what the web
    view draws (by :func:`frame_png`, when asked for)."""
    d = np.asarray(depth)
    step = max(1, -(-max(d.shape) // VIEW_SIDE))
    return d[::step, ::step].astype(np.float32)


def frame_view(cal: Any, depth: np.ndarray, unknown: np.ndarray) -> dict:
    """What the web view needs of a frame: its :func:`view_depth` ``depth``, where the grid's
    cell corners fall in the full frame, and the cells read as unknown."""
    rows, cols = cal.image_shape
    meta = {
        "image": [int(cols), int(rows)],
        "corners": cal.cell_corners(),
        "unknown_cells": np.argwhere(unknown).tolist(),
    }
    return {"depth": depth, "png": None, "meta": meta}


def frame_png(view: dict) -> bytes:
    """The frame as an 8-bit greyscale PNG (near = bright, missing = black), made once."""
    from PIL import Image

    if view["png"] is None:
        d = view["depth"]
        finite = np.isfinite(d)
        img = np.zeros(d.shape, np.uint8)
        if finite.any():
            lo, hi = np.percentile(d[finite], [1, 99])
            span = max(float(hi - lo), 1e-6)
            img[finite] = np.clip(255 * (hi - d[finite]) / span, 0, 255).astype(np.uint8)
        buf = io.BytesIO()
        Image.fromarray(img).save(buf, format="PNG", compress_level=1)
        view["png"] = buf.getvalue()
    return view["png"]


def decision_position(cal: Any, cell: tuple[int, int] | None) -> dict:
    if cell is None:
        return {"pixel": None, "mm": None}
    x, y = cal.cell_to_pixel(*cell)
    mm = cal.cell_to_mm(*cell)
    return {
        "pixel": [round(x, 1), round(y, 1)],
        "mm": None if mm is None else [round(mm[0], 1), round(mm[1], 1)],
    }
