"""Pictures of bins, without a display: RGB arrays and terminal text.

``ids`` below is an ``(H, W)`` int array: 0 on free cells and ``k`` on the cells of the k-th
placed item, so each item gets its own colour.
"""

from __future__ import annotations

import numpy as np

_PALETTE = np.array(
    [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
    ],
    dtype=np.uint8,
)
_FREE = np.array([250, 250, 250], dtype=np.uint8)
_GRIDLINE = np.array([200, 200, 200], dtype=np.uint8)
_ITEM = np.array([60, 60, 60], dtype=np.uint8)
_MARK = np.array([230, 20, 20], dtype=np.uint8)

_LETTERS = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789"


def ids_to_rgb(
    ids: np.ndarray, cell_px: int = 16, mark: tuple[int, int] | None = None
) -> np.ndarray:
    """Draw a bin: ``(H*cell_px, W*cell_px, 3)`` uint8, one colour per item, grid lines.

    ``mark``: optional ``(row, col)`` cell to mark with a red dot (a placement's top-left cell).
    """
    ids = np.asarray(ids)
    colours = np.empty(ids.shape + (3,), dtype=np.uint8)
    colours[:] = _FREE
    occ = ids > 0
    colours[occ] = _PALETTE[(ids[occ] - 1) % len(_PALETTE)]
    img = np.repeat(np.repeat(colours, cell_px, axis=0), cell_px, axis=1)
    if cell_px >= 4:
        img[::cell_px, :] = _GRIDLINE
        img[:, ::cell_px] = _GRIDLINE
        # Darker lines between different items so their outlines show.
        for r in range(ids.shape[0]):
            for c in range(ids.shape[1]):
                if c > 0 and ids[r, c] != ids[r, c - 1] and (ids[r, c] or ids[r, c - 1]):
                    img[r * cell_px : (r + 1) * cell_px, c * cell_px] = 40
                if r > 0 and ids[r, c] != ids[r - 1, c] and (ids[r, c] or ids[r - 1, c]):
                    img[r * cell_px, c * cell_px : (c + 1) * cell_px] = 40
    if mark is not None:
        r, c = mark
        q = max(cell_px // 4, 1)
        img[r * cell_px + q : r * cell_px + 3 * q, c * cell_px + q : c * cell_px + 3 * q] = _MARK
    return img


def item_to_rgb(
    width: int,
    height: int,
    bin_width: int,
    bin_height: int,
    cell_px: int = 16,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """Draw the item channel: the item's cells dark in the top-left corner of a bin-sized panel
    (only the cells of ``mask``, ``(height, width)`` 0/1, for an irregular item)."""
    ids = np.zeros((bin_height, bin_width), dtype=np.int32)
    img = ids_to_rgb(ids, cell_px)
    if mask is None:
        img[: height * cell_px, : width * cell_px] = _ITEM
        return img
    for r, c in zip(*np.nonzero(mask), strict=True):
        img[r * cell_px : (r + 1) * cell_px, c * cell_px : (c + 1) * cell_px] = _ITEM
    return img


def side_by_side(*images: np.ndarray, gap_px: int = 8) -> np.ndarray:
    """Concatenate RGB images horizontally with a white gap, top-aligned."""
    h = max(im.shape[0] for im in images)
    parts = []
    for i, im in enumerate(images):
        pad = np.full((h, im.shape[1], 3), 255, dtype=np.uint8)
        pad[: im.shape[0]] = im
        parts.append(pad)
        if i < len(images) - 1:
            parts.append(np.full((h, gap_px, 3), 255, dtype=np.uint8))
    return np.concatenate(parts, axis=1)


def ids_to_text(ids: np.ndarray, color: bool = False) -> str:
    """The bin as text: ``.`` for free cells and a letter per placed item.

    With ``color=True`` each item is drawn as two coloured blocks (ANSI 256-colour escapes).
    """
    ids = np.asarray(ids)
    lines = []
    for row in ids:
        if color:
            cells = [
                "\x1b[2m· \x1b[0m" if v == 0 else f"\x1b[48;5;{_ansi_colour(int(v))}m  \x1b[0m"
                for v in row
            ]
            lines.append("".join(cells))
        else:
            lines.append(
                " ".join("." if v == 0 else _LETTERS[(int(v) - 1) % len(_LETTERS)] for v in row)
            )
    return "\n".join(lines)


def _ansi_colour(v: int) -> int:
    return [33, 208, 34, 160, 97, 130, 205, 244, 142, 44][(v - 1) % 10]
