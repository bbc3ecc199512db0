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
from .config import StrongNetConfig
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
    rows, cols, contact = select_candidates(free, w, h, feasible, cfg.top_k, cfg.perimeter, mask)
    area = w * h if mask is None else int(mask.sum())
    ex_place = np.array([(t + 1) / HW, discarded / HW], np.float32)
    ex_skip = np.array([(t + 1) / HW, (discarded + area) / HW], np.float32)
    if cfg.perimeter:
        per = candidate_perimeters(free, w, h, contact, mask)  # (K+1,)
    if cfg.residual_scale == 0.0:  # the prior alone: the net's output would be multiplied by 0
        v = np.zeros(rows.size + 1, np.float32)
    else:
        grid_part = net.layer1_grid(free)  # one matrix-vector product for place and skip
        base = net.with_counters(grid_part, ex_place)
        z = base[None, :] - _covered_sums(net, rows, cols, w, h, mask)  # (K, h1)
        z_skip = net.with_counters(grid_part, ex_skip) if cfg.history else base
        z = np.concatenate([z, z_skip[None]], axis=0)  # (K+1, h1)
        if cfg.perimeter:
            z += net.perimeter_term(per)
        v = net.head(z)  # (K+1,)
    if cfg.prior:
        v -= cfg.prior * per
    finish_scores(cfg, v, rows, cols, area)
    return Decision(rows, cols, v)


Frame = tuple[bool, bool, bool]
"""A symmetry of the bin: ``(transpose, flip rows, flip columns)``, applied in that order."""

SYMMETRIES: dict[str, tuple[Frame, ...]] = {
    "none": ((False, False, False),),
    "transpose": ((False, False, False), (True, False, False)),
    "transposed": ((True, False, False),),
    "flips": tuple((False, r, c) for r in (False, True) for c in (False, True)),
    "d4": tuple((t, r, c) for t in (False, True) for r in (False, True) for c in (False, True)),
}
"""Sets of frames :func:`score_symmetric` averages ``V`` over. A bin turned or mirrored (with its
item) is the same packing problem, so the value of a placement should not depend on the frame;
averaging over frames makes the agent equivariant and lets a model trained on one orientation
of a stream (vertical strips) judge the other (horizontal strips). ``transposed`` is the one
frame of the bin turned (what :attr:`~.policy.AfterstatePolicy.orient` plays when the stream looks
turned). ``transpose``, ``transposed`` and ``d4`` need a square bin."""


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
    reuse: bool = False,
) -> Decision:
    """:func:`score_placements` averaged over the frames of :data:`SYMMETRIES` ``[symmetry]``.

    The candidates are chosen once, in the bin's own frame (all feasible placements, or the
    ``top_k`` with the most contact, which is the same in every frame); each frame scores exactly
    those, turned and mirrored with the bin, and the scores (and skip's) are averaged. With
    ``"none"`` this is :func:`score_placements`. ``reuse``: the same bin is scored again next
    (another orientation of the item), so its frames' first-layer products are kept for it.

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
    if feasible is None:
        feasible = G.feasible_map(free, w, h) if mask is None else G.mask_feasible_map(free, mask)
    rows, cols, _ = select_candidates(free, w, h, feasible, net.config.top_k, False, mask)
    views = frame_views(free, w, h, rows, cols, symmetry)
    masks = frame_masks(mask, symmetry) if mask is not None else None
    scores = _frames_at_once(net, w, h, t, discarded, views, masks, reuse)
    return Decision(rows, cols, scores)


def _frames_at_once(
    net: ValueNet | Ensemble,
    w: int,
    h: int,
    t: int,
    discarded: int,
    views: list[tuple[np.ndarray, int, int, np.ndarray, np.ndarray]],
    masks: list[np.ndarray] | None = None,
    reuse: bool = False,
) -> np.ndarray:
    """:func:`score_symmetric`'s averaged scores ``(K+1,)``: each frame's scores as
    :func:`score_placements` gives them, with what no frame changes computed once.

    A placement's contact and its afterstate's free perimeter are the same in every frame (so
    are the prior and the area term); the bin's first-layer product, the covered cells' sums, the
    later layers and the column tie-break are each frame's own. ``masks``: an irregular item in
    each frame (:func:`frame_masks`), else ``None``. ``reuse``: keep the frames' first-layer
    products for the next call on the same bin.
    """
    cfg = net.config
    HW = cfg.width * cfg.height
    n, K = len(views), views[0][3].size
    ms = masks if masks is not None else [None] * n
    area = w * h if masks is None else int(masks[0].sum())
    if cfg.perimeter:
        f0, w0, h0, r0, c0 = views[0]
        cmap = G.contact_map(f0, w0, h0) if ms[0] is None else G.mask_contact_map(f0, ms[0])
        per = candidate_perimeters(f0, w0, h0, cmap[r0, c0], ms[0])  # the same in every frame
    if cfg.residual_scale == 0.0:
        v = np.zeros((n, K + 1), np.float32)
    else:
        ex_place = np.array([(t + 1) / HW, discarded / HW], np.float32)
        ex_skip = np.array([(t + 1) / HW, (discarded + area) / HW], np.float32)
        # each frame's rows in its own row-major order, as score_placements would have them:
        # the later layers then see the same batches, and the averaged scores (whose ties
        # between mirror-image placements decide) are the same to the last bit
        orders = [np.lexsort((c, r)) for _, _, _, r, c in views]
        z = None
        for i, (f, wf, hf, r, c) in enumerate(views):
            grid_part = net.layer1_grid_kept(f) if reuse else net.layer1_grid(f)
            base = net.with_counters(grid_part, ex_place)
            if z is None:
                z = np.empty((n, K + 1, base.shape[0]), np.float32)
            o = orders[i]
            z[i, :K] = base[None, :] - _covered_sums(net, r[o], c[o], wf, hf, ms[i])
            z[i, K] = net.with_counters(grid_part, ex_skip) if cfg.history else base
        assert z is not None
        if cfg.perimeter:
            for i, o in enumerate(orders):
                z[i] += net.perimeter_term(np.append(per[:-1][o], per[-1]))
        v = np.empty((n, K + 1), np.float32)
        for i, o in enumerate(orders):
            out = net.head(z[i])
            v[i, o] = out[:-1]
            v[i, K] = out[-1]
    if cfg.prior:
        v -= cfg.prior * per[None, :]
    for i, (_, _, _, r, c) in enumerate(views):
        finish_scores(cfg, v[i], r, c, area)
    total = np.zeros(K + 1, np.float32)
    for i in range(n):
        total += v[i]
    return total / n


def select_candidates(
    free: np.ndarray,
    w: int,
    h: int,
    feasible: np.ndarray,
    top_k: int,
    need_contact: bool,
    mask: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The placements the agent scores: every ``True`` cell of ``feasible`` in row-major order,
    or (``top_k > 0`` and more of them) the ``top_k`` with the most contact, kept in row-major
    order (ties to the earlier cell).

    Args:
        free: ``(H, W)`` uint8, 1 = free.
        w, h: the item.
        feasible: ``(H, W)`` bool where the top-left may go.
        top_k: how many to keep (0 = all).
        need_contact: return the contact of the kept placements even when nothing is pruned.
        mask: an irregular item's ``(h, w)`` mask (its contact is the mask's boundary's).

    Returns:
        ``(rows, cols, contact)``: ``(K,)`` ints, and ``(K,)`` contact or ``None`` when it was
        neither needed nor computed.
    """
    rows, cols = np.nonzero(feasible)
    contact = None
    if need_contact or (top_k and rows.size > top_k):
        cmap = G.contact_map(free, w, h) if mask is None else G.mask_contact_map(free, mask)
        contact = cmap[rows, cols]
    if top_k and rows.size > top_k:
        keep = np.argsort(-contact, kind="stable")[:top_k]
        keep.sort()
        rows, cols, contact = rows[keep], cols[keep], contact[keep]
    return rows, cols, contact


def candidate_perimeters(
    free: np.ndarray, w: int, h: int, contact: np.ndarray, mask: np.ndarray | None = None
) -> np.ndarray:
    """``(K+1,)`` float64 normalized free perimeters (over ``W*H``) of the afterstates of
    placements with ``contact`` ``(K,)``, then of skip (the bin as it is); an irregular item's
    own perimeter is its ``mask``'s boundary edges."""
    p0 = free_perimeter(free)
    edges = 2 * (w + h) if mask is None else len(G.mask_edges(mask))
    return np.append(p0 + edges - 2 * contact, p0) / free.size


def frame_masks(mask: np.ndarray, symmetry: str) -> list[np.ndarray]:
    """An irregular item's mask in each frame of :data:`SYMMETRIES` ``[symmetry]``, in the
    order of :func:`frame_views` (transposed, then rows and columns flipped, as the bin)."""
    out = []
    for turn, flip_rows, flip_cols in SYMMETRIES[symmetry]:
        m = mask.T if turn else mask
        if flip_rows:
            m = m[::-1]
        if flip_cols:
            m = m[:, ::-1]
        out.append(np.ascontiguousarray(m))
    return out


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


def candidate_features(
    free: np.ndarray,
    w: int,
    h: int,
    rows: np.ndarray,
    cols: np.ndarray,
    contact: np.ndarray | None,
    t: int,
    discarded: int,
    history: bool,
    perimeter: bool,
) -> np.ndarray:
    """The inputs of ``V`` for each placement's afterstate, then skip's: what
    :func:`score_placements` scores with the prefix-sum trick, written out
    (:func:`afterstate_features` per row, without rebuilding each bin's perimeter).

    Args:
        free: ``(H, W)`` uint8 bin before the item, 1 = free.
        w, h: the item.
        rows, cols: ``(K,)`` top-left cells (from :func:`select_candidates`).
        contact: ``(K,)`` their contact (needed with ``perimeter``).
        t: items seen before this one; discarded: area discarded before it.
        history, perimeter: the extras of the net's input (:class:`StrongNetConfig`).

    Returns:
        ``(K+1, F)`` float32.
    """
    H, W = free.shape
    HW = H * W
    K = rows.size
    r = np.arange(H)[None, :, None]
    c = np.arange(W)[None, None, :]
    covered = (
        (r >= rows[:, None, None])
        & (r < rows[:, None, None] + h)
        & (c >= cols[:, None, None])
        & (c < cols[:, None, None] + w)
    )  # (K, H, W)
    cells = np.empty((K + 1, HW), np.float32)
    cells[:K] = (free[None] & ~covered).reshape(K, HW)
    cells[K] = free.ravel()
    parts = [cells]
    if history:
        extra = np.empty((K + 1, 2), np.float32)
        extra[:, 0] = (t + 1) / HW
        extra[:K, 1] = discarded / HW
        extra[K, 1] = (discarded + w * h) / HW
        parts.append(extra)
    if perimeter:
        parts.append(candidate_perimeters(free, w, h, contact)[:, None].astype(np.float32))
    return np.concatenate(parts, axis=1) if len(parts) > 1 else cells


def finish_scores(
    cfg: StrongNetConfig, v: np.ndarray, rows: np.ndarray, cols: np.ndarray, area: int
) -> np.ndarray:
    """Turn values ``V`` ``(K+1,)`` (placements, then skip) into the agent's scores, in place:
    the column bias, then ``area / (W*H)`` added to each placement. Returns ``v``."""
    if cfg.column_bias:
        v[:-1] -= cfg.column_bias * (cols + rows / cfg.height) / cfg.width
    v[:-1] += area / (cfg.width * cfg.height)
    return v


def frame_views(
    free: np.ndarray, w: int, h: int, rows: np.ndarray, cols: np.ndarray, symmetry: str
) -> list[tuple[np.ndarray, int, int, np.ndarray, np.ndarray]]:
    """The bin, the item and the candidates in each frame of :data:`SYMMETRIES` ``[symmetry]``.

    Returns:
        ``[(free_f, w_f, h_f, rows_f, cols_f), ...]``: the ``(H_f, W_f)`` contiguous bin, the
        item and the ``(K,)`` candidates (in the order given) as that frame sees them.

    Raises:
        ValueError: an unknown symmetry, or one that turns a bin that is not square.
    """
    if symmetry not in SYMMETRIES:
        raise ValueError(f"unknown symmetry {symmetry!r}; known: {', '.join(SYMMETRIES)}")
    H, W = free.shape
    frames = SYMMETRIES[symmetry]
    if H != W and any(f[0] for f in frames):
        raise ValueError(f"symmetry {symmetry!r} turns the bin: it needs a square bin, not {W}x{H}")
    out = []
    for turn, flip_rows, flip_cols in frames:
        f, (wf, hf), (r, c) = (
            (free.T, (h, w), (cols, rows)) if turn else (free, (w, h), (rows, cols))
        )
        if flip_rows:
            f, r = f[::-1], f.shape[0] - r - hf
        if flip_cols:
            f, c = f[:, ::-1], f.shape[1] - c - wf
        out.append((np.ascontiguousarray(f), wf, hf, r, c))
    return out


def free_perimeter(free: np.ndarray) -> int:
    """Unit edges between a free cell and an occupied cell or a wall, in an ``(H, W)`` free map."""
    f = free.astype(bool, copy=False)
    # each free cell has 4 edges; an edge between two free cells is counted by neither
    pairs = np.count_nonzero(f[:, 1:] & f[:, :-1]) + np.count_nonzero(f[1:] & f[:-1])
    return int(4 * np.count_nonzero(f) - 2 * pairs)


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
