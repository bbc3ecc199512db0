"""The numpy afterstate value ``V`` (:class:`ValueNet`) and a mean of several (:class:`Ensemble`).

Fast inference (numpy, no torch): the first layer of ``V`` is linear in the bin, so for a
placement at ``(r, c)`` its pre-activation is the current bin's minus the sum of the weight rows
of the covered cells, a rectangle sum read from a 2-D prefix-sum table of the weights. Scoring
every candidate costs ``O(K * hidden)`` for layer 1 instead of ``O(K * W*H * hidden)``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ...limits import kept
from .config import StrongNetConfig


def rect_sums(P: np.ndarray, rows: np.ndarray, cols: np.ndarray, w: int, h: int) -> np.ndarray:
    """Rectangle sums of a 2-D prefix table.

    Args:
        P: ``(H+1, W+1, units)`` float32 prefix sums (``P[r, c]`` sums cells above-left of
            ``(r, c)``, exclusive).
        rows, cols: ``(K,)`` int top-left cells of ``w x h`` rectangles.
        w, h: the rectangle's width (columns) and height (rows).

    Returns:
        ``(K, units)`` float32: the sum over each rectangle's cells.
    """
    return P[rows + h, cols + w] - P[rows, cols + w] - P[rows + h, cols] + P[rows, cols]


class _Extras:
    """The first layer's terms of the history counters and the perimeter, shared by
    :class:`ValueNet` and :class:`Ensemble` (whose rows are its members' side by side): both
    set ``config``, ``_history`` ``(0 or 2, units)`` and ``_perimeter`` ``(0 or 1, units)``."""

    config: StrongNetConfig
    _history: np.ndarray
    _perimeter: np.ndarray

    def with_counters(self, grid_part: np.ndarray, counters: np.ndarray | None) -> np.ndarray:
        """:meth:`layer1_base` from its :meth:`layer1_grid` part, so two counter settings of one
        bin (place, skip) cost one matrix-vector product."""
        if counters is not None and self.config.history:
            return grid_part + counters.astype(np.float32) @ self._history
        return grid_part

    _GRID_MEMO = 16
    """How many bins' first-layer products ``layer1_grid_kept`` keeps (a symmetric decision
    scores one bin in up to eight frames, once per orientation of the item)."""

    def _memo_grid(self, free: np.ndarray, compute) -> np.ndarray:
        """``compute(free)``, or the same product kept from an earlier call on the same bin
        (read-only; a memo of the last :attr:`_GRID_MEMO` bins, :func:`~deeppack.limits.kept`)."""
        memo = self.__dict__.setdefault("_grid_memo", {})
        key = (free.shape, free.dtype.str, free.tobytes())
        return kept(memo, key, self._GRID_MEMO, lambda: compute(free))

    def perimeter_term(self, perimeter: np.ndarray) -> np.ndarray:
        """Layer-1 contribution ``(K, units)`` of normalized perimeters ``(K,)`` (zeros if
        unused)."""
        if not self.config.perimeter:
            return np.zeros((perimeter.shape[0], self._perimeter.shape[1]), np.float32)
        return perimeter[:, None].astype(np.float32) * self._perimeter[0][None, :]


class ValueNet(_Extras):
    """The numpy afterstate value ``V``: ``F -> hidden[0] -> ... -> 1``, ReLU between.

    Args:
        config: the network shape.
        weights: ``[(W_i, b_i), ...]`` float32, ``W_i`` of shape ``(in, out)``; the last layer has
            ``out = 1``.
    """

    def __init__(self, config: StrongNetConfig, weights: list[tuple[np.ndarray, np.ndarray]]):
        self.config = config
        if config.prior and not config.perimeter:
            raise ValueError("a perimeter prior needs the perimeter input (perimeter=True)")
        sizes = [config.n_features, *config.hidden, 1]
        if len(weights) != len(sizes) - 1:
            raise ValueError(f"expected {len(sizes) - 1} layers, got {len(weights)}")
        for i, (w, b) in enumerate(weights):
            if w.shape != (sizes[i], sizes[i + 1]) or b.shape != (sizes[i + 1],):
                raise ValueError(
                    f"layer {i}: weight {w.shape} / bias {b.shape} do not match the config's "
                    f"{sizes[i]} -> {sizes[i + 1]} for a {config.width} x {config.height} bin"
                )
        self.weights = [
            (np.ascontiguousarray(w, np.float32), np.ascontiguousarray(b, np.float32))
            for w, b in weights
        ]
        H, W = config.height, config.width
        w1 = self.weights[0][0]
        cells = w1[: H * W].reshape(H, W, -1)  # (H, W, h1)
        prefix = np.zeros((H + 1, W + 1, w1.shape[1]), np.float32)
        prefix[1:, 1:] = cells.cumsum(0).cumsum(1)
        self.prefix = prefix
        """``(H+1, W+1, h1)`` float32 prefix sums of the layer-1 weight rows of the cells."""
        self._cells = w1[: H * W]  # (HW, h1)
        n_hist = 2 if config.history else 0
        self._history = w1[H * W : H * W + n_hist]  # (0 or 2, h1)
        self._perimeter = w1[H * W + n_hist :]  # (0 or 1, h1)

    def reconfigured(self, **changes) -> ValueNet:
        """The same weights under the config with ``changes`` (e.g. ``residual_scale``)."""
        return ValueNet(dataclasses.replace(self.config, **changes), self.weights)

    def layer1_base(self, free: np.ndarray, counters: np.ndarray | None) -> np.ndarray:
        """Layer-1 pre-activation of the bin ``free`` with the history ``counters``, without the
        perimeter term: ``(h1,)``."""
        return self.with_counters(self.layer1_grid(free), counters)

    def layer1_grid(self, free: np.ndarray) -> np.ndarray:
        """The bin's part of :meth:`layer1_base` (bias included): ``(h1,)``."""
        return free.ravel().astype(np.float32) @ self._cells + self.weights[0][1]

    def layer1_grid_kept(self, free: np.ndarray) -> np.ndarray:
        """:meth:`layer1_grid`, read-only, kept for the next calls on the same bin."""
        return self._memo_grid(free, self.layer1_grid)

    def rect_sums(self, rows: np.ndarray, cols: np.ndarray, w: int, h: int) -> np.ndarray:
        """Sum of layer-1 weight rows over the item's cells at each ``(row, col)``: ``(K, h1)``."""
        return rect_sums(self.prefix, rows, cols, w, h)

    def head(self, z1: np.ndarray) -> np.ndarray:
        """From layer-1 pre-activations ``(K, h1)`` to values ``(K,)``."""
        x = np.maximum(z1, 0.0)
        for w, b in self.weights[1:-1]:
            x = np.maximum(x @ w + b, 0.0)
        w, b = self.weights[-1]
        out = (x @ w + b)[:, 0]
        if self.config.residual_scale != 1.0:
            out = out * np.float32(self.config.residual_scale)
        return out

    def values(self, features: np.ndarray) -> np.ndarray:
        """Plain forward pass on ``(K, F)`` features: ``(K,)`` values (for tests and training)."""
        w1, b1 = self.weights[0]
        v = self.head(features.astype(np.float32) @ w1 + b1)
        if self.config.prior:
            v = v - self.config.prior * features[:, -1].astype(np.float32)
        return v


def check_members(nets: list[ValueNet]) -> list[ValueNet]:
    """An ensemble's members must share one config (bin, inputs, prior, pruning)."""
    if not nets:
        raise ValueError("an ensemble needs at least one value net")
    first = nets[0].config
    for i, m in enumerate(nets[1:], 1):
        if m.config != first:
            raise ValueError(f"ensemble member {i} has config {m.config}, member 0 has {first}")
    return nets


class Ensemble(_Extras):
    """Members with one config evaluated together; ``V`` is the mean of the members' values.

    It has :class:`ValueNet`'s scoring interface (``layer1_base``, ``rect_sums``,
    ``perimeter_term``, ``head``) over the members' first-layer units side by side, and runs the
    later layers as one stacked matmul per layer (about half the time of one pass per member).
    The bin's first-layer matrix-vector products (:meth:`layer1_grid`) stay per member: one wide
    product would make BLAS start threads, which cost milliseconds on a busy machine; the
    counters' and perimeter's terms are one small product over all members.
    """

    def __init__(self, nets: list[ValueNet]) -> None:
        self.members = check_members(nets)
        self.config = nets[0].config
        self.n = len(nets)
        self._prefix = np.concatenate([m.prefix for m in nets], axis=2)  # (H+1, W+1, M*h1)
        self._history = np.concatenate([m._history for m in nets], axis=1)  # (0 or 2, M*h1)
        self._perimeter = np.concatenate([m._perimeter for m in nets], axis=1)  # (0 or 1, M*h1)
        self._later = [
            (np.stack([m.weights[i][0] for m in nets]), np.stack([m.weights[i][1] for m in nets]))
            for i in range(1, len(nets[0].weights))
        ]

    def layer1_base(self, free: np.ndarray, counters: np.ndarray | None) -> np.ndarray:
        """The members' layer-1 pre-activations side by side: ``(M * h1,)``."""
        return np.concatenate([m.layer1_base(free, counters) for m in self.members])

    def layer1_grid(self, free: np.ndarray) -> np.ndarray:
        """``(M * h1,)``: each member's :meth:`ValueNet.layer1_grid`."""
        return np.concatenate([m.layer1_grid(free) for m in self.members])

    def layer1_grid_kept(self, free: np.ndarray) -> np.ndarray:
        """:meth:`layer1_grid`, read-only, kept for the next calls on the same bin."""
        return self._memo_grid(free, self.layer1_grid)

    def rect_sums(self, rows: np.ndarray, cols: np.ndarray, w: int, h: int) -> np.ndarray:
        """``(K, M * h1)``, one gather for all members."""
        return rect_sums(self._prefix, rows, cols, w, h)

    def head(self, z1: np.ndarray) -> np.ndarray:
        """From ``(K, M * h1)`` to the members' mean value ``(K,)``."""
        K = z1.shape[0]
        x = np.maximum(z1.reshape(K, self.n, -1).transpose(1, 0, 2), 0.0)  # (M, K, h1)
        for w, b in self._later[:-1]:
            x = np.maximum(np.matmul(x, w) + b[:, None, :], 0.0)
        w, b = self._later[-1]
        out = (np.matmul(x, w) + b[:, None, :])[:, :, 0].mean(axis=0)
        if self.config.residual_scale != 1.0:
            out = out * np.float32(self.config.residual_scale)
        return out
