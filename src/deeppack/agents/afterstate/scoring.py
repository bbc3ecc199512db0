"""Scoring every placement of one item by ``area / (W*H) + V(afterstate)``, and ``V``'s input.

Input features of ``V`` (``F = W*H + 2`` floats, :func:`afterstate_features`):

- the afterstate bin, ``(H, W)`` flattened row-major, 1 = free, 0 = occupied;
- ``t / (W*H)``, the number of items seen so far in the episode, and
- ``d / (W*H)``, the area of items discarded so far (skipped or not fitting);

``history=False`` drops the two counters (then ``F = W*H``); ``perimeter=True`` appends the free
region's perimeter over ``W*H`` (:func:`free_perimeter`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ... import grid as G
from .net import Ensemble, ValueNet


@dataclass
class Decision:
    """What :func:`score_placements` found for one item."""

    rows: np.ndarray
    """``(K,)`` int rows of the scored placements."""
    cols: np.ndarray
    """``(K,)`` int columns."""
    scores: np.ndarray
    """``(K + 1,)`` float32: ``area / (W*H) + V(afterstate)`` per placement, then skip last."""


def score_placements(
    net: ValueNet | Ensemble | Sequence[ValueNet],
    free: np.ndarray,
    w: int,
    h: int,
    t: int,
    discarded: int,
    feasible: np.ndarray | None = None,
    mask: np.ndarray | None = None,
) -> Decision:
    """Score every feasible placement of a ``w x h`` item, and skip.

    Args:
        net: the value net, an :class:`Ensemble`, or a list of nets with one config (``V`` is
            their mean).
        free: ``(H, W)`` uint8, 1 = free.
        w, h: the item.
        t: items seen before this one in the episode.
        discarded: area discarded before this item.
        feasible: ``(H, W)`` bool where the top-left may go (default: :func:`grid.feasible_map`).
        mask: an irregular item's ``(h, w)`` 0/1 mask (``None``: the ``w x h`` rectangle); the
            rows and columns are then its bounding box's top-left, and its area, afterstate,
            contact and perimeter are the mask's.
    """
    if isinstance(net, (list, tuple)):
        net = Ensemble(list(net)) if len(net) > 1 else net[0]
    cfg = net.config
    HW = cfg.width * cfg.height
    if mask is not None and mask.all():
        mask = None
    if feasible is None:
        feasible = G.feasible_map(free, w, h) if mask is None else G.mask_feasible_map(free, mask)
    rows, cols = np.nonzero(feasible)
    contact = None
    if cfg.perimeter or (cfg.top_k and rows.size > cfg.top_k):
        cmap = G.contact_map(free, w, h) if mask is None else G.mask_contact_map(free, mask)
        contact = cmap[rows, cols]
    if cfg.top_k and rows.size > cfg.top_k:
        keep = np.argsort(-contact, kind="stable")[: cfg.top_k]
        keep.sort()
        rows, cols, contact = rows[keep], cols[keep], contact[keep]
    area = w * h if mask is None else int(mask.sum())
    ex_place = np.array([(t + 1) / HW, discarded / HW], np.float32)
    ex_skip = np.array([(t + 1) / HW, (discarded + area) / HW], np.float32)
    if cfg.perimeter:
        p0 = free_perimeter(free)
        edges = 2 * (w + h) if mask is None else len(G.mask_edges(mask))
        per = np.append(p0 + edges - 2 * contact, p0) / HW  # (K+1,)
    base = net.layer1_base(free, ex_place)
    z = base[None, :] - _covered_sums(net, rows, cols, w, h, mask)  # (K, h1)
    z_skip = net.layer1_base(free, ex_skip) if cfg.history else base
    z = np.concatenate([z, z_skip[None]], axis=0)  # (K+1, h1)
    if cfg.perimeter:
        z += net.perimeter_term(per)
    v = net.head(z)  # (K+1,)
    if cfg.prior:
        v -= cfg.prior * per
    if cfg.column_bias:
        v[:-1] -= cfg.column_bias * (cols + rows / cfg.height) / cfg.width
    v[:-1] += area / HW
    return Decision(rows, cols, v)


def _covered_sums(
    net: ValueNet | Ensemble,
    rows: np.ndarray,
    cols: np.ndarray,
    w: int,
    h: int,
    mask: np.ndarray | None,
) -> np.ndarray:
    """Sum of layer-1 weight rows over the cells an item covers at each ``(row, col)``:
    ``(K, h1)``; a mask is summed as its horizontal runs of ones, one rectangle sum each."""
    if mask is None:
        return net.rect_sums(rows, cols, w, h)
    total = None
    for i in range(mask.shape[0]):
        line = np.concatenate(([0], mask[i].astype(np.int8), [0]))
        d = np.diff(line)
        for j0, j1 in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True):
            part = net.rect_sums(rows + i, cols + int(j0), int(j1 - j0), 1)
            total = part if total is None else total + part
    assert total is not None
    return total


Frame = tuple[bool, bool, bool]
"""A symmetry of the bin: ``(transpose, flip rows, flip columns)``, applied in that order."""

SYMMETRIES: dict[str, tuple[Frame, ...]] = {
    "none": ((False, False, False),),
    "transpose": ((False, False, False), (True, False, False)),
    "flips": tuple((False, r, c) for r in (False, True) for c in (False, True)),
    "d4": tuple((t, r, c) for t in (False, True) for r in (False, True) for c in (False, True)),
}
"""Sets of frames :func:`score_symmetric` averages ``V`` over. A bin turned or mirrored (with its
item) is the same packing problem, so the value of a placement should not depend on the frame;
averaging over frames makes the agent equivariant and lets a model trained on one orientation
of a stream (vertical strips) judge the other (horizontal strips). ``transpose`` and ``d4`` need a
square bin."""


def score_symmetric(
    net: ValueNet | Ensemble | Sequence[ValueNet],
    free: np.ndarray,
    w: int,
    h: int,
    t: int,
    discarded: int,
    feasible: np.ndarray | None = None,
    symmetry: str = "none",
    mask: np.ndarray | None = None,
) -> Decision:
    """:func:`score_placements` averaged over the frames of :data:`SYMMETRIES` ``[symmetry]``.

    The candidates are chosen once, in the bin's own frame (all feasible placements, or the
    ``top_k`` with the most contact, which is the same in every frame); each frame scores exactly
    those, turned and mirrored with the bin, and the scores (and skip's) are averaged. With
    ``"none"`` this is :func:`score_placements`.

    Returns:
        The :class:`Decision` in the bin's own coordinates.
    """
    if symmetry not in SYMMETRIES:
        raise ValueError(f"unknown symmetry {symmetry!r}; known: {', '.join(SYMMETRIES)}")
    if isinstance(net, (list, tuple)):
        net = Ensemble(list(net)) if len(net) > 1 else net[0]
    if mask is not None and mask.all():
        mask = None
    if symmetry == "none":
        return score_placements(net, free, w, h, t, discarded, feasible, mask)
    H, W = free.shape
    frames = SYMMETRIES[symmetry]
    if H != W and any(f[0] for f in frames):
        raise ValueError(f"symmetry {symmetry!r} turns the bin: it needs a square bin, not {W}x{H}")
    if feasible is None:
        feasible = G.feasible_map(free, w, h) if mask is None else G.mask_feasible_map(free, mask)
    rows, cols = np.nonzero(feasible)
    k = net.config.top_k
    if k and rows.size > k:
        cmap = G.contact_map(free, w, h) if mask is None else G.mask_contact_map(free, mask)
        contact = cmap[rows, cols]
        keep = np.sort(np.argsort(-contact, kind="stable")[:k])
        rows, cols = rows[keep], cols[keep]
    total = np.zeros(rows.size + 1, np.float32)
    for turn, flip_rows, flip_cols in frames:
        f, (wf, hf), (r, c) = (
            (free.T, (h, w), (cols, rows)) if turn else (free, (w, h), (rows, cols))
        )
        m = None if mask is None else (mask.T if turn else mask)
        if flip_rows:
            f, r = f[::-1], f.shape[0] - r - hf
            m = None if m is None else m[::-1]
        if flip_cols:
            f, c = f[:, ::-1], f.shape[1] - c - wf
            m = None if m is None else m[:, ::-1]
        f = np.ascontiguousarray(f)
        only = np.zeros(f.shape, bool)
        only[r, c] = True
        m = None if m is None else np.ascontiguousarray(m)
        dec = score_placements(net, f, wf, hf, t, discarded, only, m)
        grid = np.zeros(f.shape, np.float32)
        grid[dec.rows, dec.cols] = dec.scores[:-1]
        total[:-1] += grid[r, c]
        total[-1] += dec.scores[-1]
    return Decision(rows, cols, total / len(frames))


def free_perimeter(free: np.ndarray) -> int:
    """Unit edges between a free cell and an occupied cell or a wall, in an ``(H, W)`` free map."""
    f = np.pad(free.astype(np.int32), 1)  # walls = 0
    inner = f[1:-1, 1:-1]
    nbrs = f[:-2, 1:-1] + f[2:, 1:-1] + f[1:-1, :-2] + f[1:-1, 2:]
    return int((inner * (4 - nbrs)).sum())


def afterstate_features(
    free: np.ndarray, t: int, discarded: int, history: bool = True, perimeter: bool = False
) -> np.ndarray:
    """The ``(F,)`` float32 input of ``V`` for an afterstate (counters already updated).

    Args:
        free: ``(H, W)`` uint8 afterstate bin, 1 = free.
        t: items seen, this one included.
        discarded: area discarded, this item included if it was skipped.
        history, perimeter: which extras to append (as in :class:`StrongNetConfig`).
    """
    HW = free.size
    parts = [free.ravel().astype(np.float32)]
    if history:
        parts.append(np.array([t / HW, discarded / HW], np.float32))
    if perimeter:
        parts.append(np.array([free_perimeter(free) / HW], np.float32))
    return np.concatenate(parts)
