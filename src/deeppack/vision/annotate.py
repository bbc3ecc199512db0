"""Pictures a person can check: the paper's Fig. 8 (item, depth frame, grid, chosen corner),
Fig. 7-like strips of a whole sequence, and animated GIFs. Needs Pillow (``[vision]``).

Images are ``(rows, cols, 3)`` uint8 RGB arrays until saved.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..render import ids_to_rgb
from .depth import Calibration, GridReading

BLUE = (30, 90, 230)
RED = (230, 20, 20)
_MISSING = np.array([120, 0, 60], dtype=np.uint8)


def depth_to_rgb(depth: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """Greyscale picture of a depth frame: near = bright, far = dark, missing = dark purple."""
    d = np.asarray(depth, dtype=np.float32)
    ok = np.isfinite(d)
    if lo is None or hi is None:
        vals = d[ok] if ok.any() else np.array([0.0, 1.0], dtype=np.float32)
        lo = float(np.percentile(vals, 1)) if lo is None else lo
        hi = float(np.percentile(vals, 99.5)) if hi is None else hi
    span = max(hi - lo, 1e-6)
    g = np.clip((hi - np.where(ok, d, hi)) / span, 0, 1)
    img = np.repeat((40 + 215 * g)[..., None], 3, axis=2).astype(np.uint8)
    img[~ok] = _MISSING
    return img


def _font(size: int) -> object:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


def caption(img: np.ndarray, text: str, size: int = 14) -> np.ndarray:
    """``img`` (``(h, w, 3)`` uint8) with a line of ``text`` drawn on a white band above it."""
    from PIL import Image, ImageDraw

    h, w = img.shape[:2]
    canvas = Image.new("RGB", (w, h + size + 8), (255, 255, 255))
    canvas.paste(Image.fromarray(img), (0, 0))
    ImageDraw.Draw(canvas).text((4, h + 3), text, fill=(0, 0, 0), font=_font(size))
    return np.asarray(canvas)


def depth_panel(
    depth: np.ndarray,
    calibration: Calibration,
    corner: tuple[int, int] | None = None,
    colour: tuple[int, int, int] = BLUE,
    size_px: int = 240,
    grid_lines: bool = True,
    item: tuple[int, int] | None = None,
    span_mm: float = 250.0,
) -> np.ndarray:
    """The depth frame cropped to the bin, the grid drawn over it, a dot at cell ``corner``
    (and the ``item``'s cells outlined there, when given). Grey levels run from the floor
    (dark) to ``span_mm`` above it (white), the same in every frame.

    ``corner`` is the chosen ``(row, col)``: the dot sits on that cell's top-left corner, where
    the item's top-left corner goes (the paper's Figs. 7-8).
    """
    from PIL import Image, ImageDraw

    rows, cols = calibration.image_shape
    c = calibration.corners
    pad = 0.08 * float(np.ptp(c, axis=0).max())
    x0, y0 = np.maximum(np.floor(c.min(axis=0) - pad), 0).astype(int)
    x1 = int(min(np.ceil(c[:, 0].max() + pad), cols))
    y1 = int(min(np.ceil(c[:, 1].max() + pad), rows))
    crop = depth[y0:y1, x0:x1]
    hi = float(np.median(calibration.reference)) + 5.0  # the floor, dark; span_mm above it, white
    lo = hi - span_mm
    s = size_px / max(crop.shape)
    im = Image.fromarray(depth_to_rgb(crop, lo, hi)).resize(
        (max(1, round(crop.shape[1] * s)), max(1, round(crop.shape[0] * s))), Image.NEAREST
    )
    draw = ImageDraw.Draw(im)

    def to_px(r: float, col: float) -> tuple[float, float]:
        x, y = calibration.cell_to_pixel(r, col)
        return (x - x0) * s, (y - y0) * s

    if grid_lines:
        W, H = calibration.width, calibration.height
        for k in range(W + 1):
            draw.line([to_px(0, k), to_px(H, k)], fill=(80, 200, 80), width=1)
        for k in range(H + 1):
            draw.line([to_px(k, 0), to_px(k, W)], fill=(80, 200, 80), width=1)
    if corner is not None and item is not None:
        r0, c0 = corner
        w, h = item
        quad = [to_px(r0, c0), to_px(r0, c0 + w), to_px(r0 + h, c0 + w), to_px(r0 + h, c0)]
        draw.polygon(quad, outline=colour, width=2)
    if corner is not None:
        x, y = to_px(*corner)
        r = max(3.0, size_px / 45)
        draw.ellipse([x - r, y - r, x + r, y + r], fill=colour, outline=(255, 255, 255))
    return np.asarray(im)


def grid_panel(
    free: np.ndarray,
    unknown: np.ndarray | None = None,
    corner: tuple[int, int] | None = None,
    item: tuple[int, int] | None = None,
    colour: tuple[int, int, int] = BLUE,
    size_px: int = 240,
) -> np.ndarray:
    """The perceived grid: occupied cells grey, unknown cells hatched, the item's placement
    outlined and a dot at ``corner``."""
    from PIL import Image, ImageDraw

    H, W = free.shape
    cell = max(4, size_px // max(H, W))
    img = ids_to_rgb(np.zeros((H, W), dtype=np.int32), cell_px=cell).copy()
    occ = np.repeat(np.repeat(free == 0, cell, 0), cell, 1)
    img[occ] = (150, 150, 150)
    if unknown is not None and unknown.any():
        unk = np.repeat(np.repeat(unknown, cell, 0), cell, 1)
        yy, xx = np.indices(unk.shape)
        img[unk & (((xx + yy) // 3) % 2 == 0)] = (200, 120, 40)
    im = Image.fromarray(img)
    draw = ImageDraw.Draw(im)
    if corner is not None and item is not None:
        r0, c0 = corner
        w, h = item
        shape = getattr(item, "mask", None)
        if shape is None or getattr(item, "rectangular", True):
            draw.rectangle(
                [c0 * cell, r0 * cell, (c0 + w) * cell - 1, (r0 + h) * cell - 1],
                outline=colour,
                width=2,
            )
        else:  # an irregular item: the edges between its cells and the rest, cell by cell
            cov = np.pad(np.asarray(shape, bool), 1)
            for i, j in zip(*np.nonzero(cov), strict=True):
                y0, x0 = (r0 + i - 1) * cell, (c0 + j - 1) * cell
                y1, x1 = y0 + cell - 1, x0 + cell - 1
                for (di, dj), seg in (
                    ((-1, 0), [x0, y0, x1, y0]),
                    ((1, 0), [x0, y1, x1, y1]),
                    ((0, -1), [x0, y0, x0, y1]),
                    ((0, 1), [x1, y0, x1, y1]),
                ):
                    if not cov[i + di, j + dj]:
                        draw.line(seg, fill=colour, width=2)
    m = max(3, cell // 5) + 2  # a white margin so a dot on the border shows whole
    out = np.full((img.shape[0] + 2 * m, img.shape[1] + 2 * m, 3), 255, dtype=np.uint8)
    out[m:-m, m:-m] = np.asarray(im)
    if corner is not None:
        rad = max(3, cell // 5)
        x, y = corner[1] * cell + m, corner[0] * cell + m
        ImageDraw.Draw(pil := Image.fromarray(out)).ellipse(
            [x - rad, y - rad, x + rad, y + rad], fill=colour, outline=(255, 255, 255)
        )
        out = np.asarray(pil)
    return out


def item_panel(item: tuple[int, int], bin_cells: tuple[int, int], size_px: int = 240) -> np.ndarray:
    """The item channel as the policy sees it: the item's cells dark, top-left."""
    W, H = bin_cells
    cell = max(4, size_px // max(H, W))
    ids = np.zeros((H, W), dtype=np.int32)
    img = ids_to_rgb(ids, cell_px=cell).copy()
    w, h = item
    shape = getattr(item, "mask", None)
    if shape is None or getattr(item, "rectangular", True):
        img[: h * cell, : w * cell] = (60, 60, 60)
        return img
    for r, c in zip(*np.nonzero(shape), strict=True):  # an irregular item: its cells only
        img[r * cell : (r + 1) * cell, c * cell : (c + 1) * cell] = (60, 60, 60)
    return img


def hstack(images: Sequence[np.ndarray], gap: int = 8) -> np.ndarray:
    """Images side by side, top-aligned, on white."""
    h = max(im.shape[0] for im in images)
    w = sum(im.shape[1] for im in images) + gap * (len(images) - 1)
    out = np.full((h, w, 3), 255, dtype=np.uint8)
    x = 0
    for im in images:
        out[: im.shape[0], x : x + im.shape[1]] = im[..., :3]
        x += im.shape[1] + gap
    return out


def vstack(images: Sequence[np.ndarray], gap: int = 8) -> np.ndarray:
    """Images one above the other, left-aligned, on white."""
    w = max(im.shape[1] for im in images)
    h = sum(im.shape[0] for im in images) + gap * (len(images) - 1)
    out = np.full((h, w, 3), 255, dtype=np.uint8)
    y = 0
    for im in images:
        out[y : y + im.shape[0], : im.shape[1]] = im[..., :3]
        y += im.shape[0] + gap
    return out


def fig8(
    bin_depth: np.ndarray,
    calibration: Calibration,
    reading: GridReading,
    item: tuple[int, int],
    corner: tuple[int, int] | None,
    item_depth: np.ndarray | None = None,
    title: str = "",
    size_px: int = 240,
) -> np.ndarray:
    """The paper's Fig. 8 row: (a) the item, (b) the bin's depth frame with the chosen corner,
    (c) the grid the policy saw with the placement. ``corner=None`` means skip (no dot)."""
    bin_cells = (calibration.width, calibration.height)
    if item_depth is not None:
        a = depth_panel(item_depth, calibration, None, grid_lines=True, size_px=size_px)
    else:
        a = item_panel(item, bin_cells, size_px=size_px)
    a = caption(a, f"(a) item {item[0]} x {item[1]} cells")
    b = caption(
        depth_panel(bin_depth, calibration, corner, item=item, size_px=size_px), "(b) depth frame"
    )
    where = "skip" if corner is None else f"row {corner[0]}, col {corner[1]}"
    c = caption(
        grid_panel(reading.free, reading.unknown, corner, item, size_px=size_px),
        f"(c) grid, action: {where}",
    )
    row = hstack([a, b, c], gap=12)
    return caption(row, title, size=15) if title else row


def save_png(image: np.ndarray, path: str | Path, colours: int | None = None) -> Path:
    """Write an RGB array as PNG, as a palette of ``colours`` when given; returns the path."""
    from PIL import Image

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    im = Image.fromarray(np.ascontiguousarray(image[..., :3]))
    if colours:
        im = im.quantize(colours, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    im.save(p, optimize=True)
    return p


def save_gif(
    frames: Sequence[np.ndarray], path: str | Path, fps: float = 1.5, colours: int = 64
) -> Path:
    """Write RGB frames (padded to one size, white) as a looping animated GIF."""
    from PIL import Image

    h = max(f.shape[0] for f in frames)
    w = max(f.shape[1] for f in frames)
    ims = []
    for f in frames:
        pad = np.full((h, w, 3), 255, dtype=np.uint8)
        pad[: f.shape[0], : f.shape[1]] = f[..., :3]
        ims.append(
            Image.fromarray(pad).quantize(
                colours, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
            )
        )
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    ims[0].save(
        p, save_all=True, append_images=ims[1:], duration=int(1000 / fps), loop=0, optimize=True
    )
    return p
