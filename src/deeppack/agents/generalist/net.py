"""The size-generic afterstate value: a small convolutional net, mean-pooled, with stream features.

``V(afterstate) = residual_scale * MLP([mean over cells of CNN(bin), g]) - prior * perimeter``

- The bin enters as two ``(H, W)`` planes, *free* and *inside* (all ones), zero-padded: to the
  convolutions a wall looks like an occupied cell, and the *inside* plane tells them where the
  walls are (with ``coords``, two more: each cell's column and row over the bin's sides).
  ``3 x 3`` convolutions with ReLU, then the mean over the bin's cells: the same weights read
  a bin of any size, and the mean keeps the value in units of the bin's area.
- ``g`` (:data:`GLOBALS`) holds the afterstate's free share and free perimeter, the bin's sides,
  and what the stream has shown so far (:class:`StreamStats`): how many items, their mean sides
  and area relative to the bin, the share of full-width and full-height items, and the share of
  the area seen that was discarded. These let one value tell strips from random items without
  being told the family.
- The prior is the strong agent's (:class:`~deeppack.agents.afterstate.StrongNetConfig`): with
  the MLP at zero, the lookahead picks max contact's placement, and training learns the
  correction.

numpy only (:class:`ConvValueNet`); :func:`torch_value` builds the trainable twin.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ... import limits
from ...limits import kept

GLOBALS = (
    "free_share",
    "perimeter",
    "width",
    "height",
    "items_seen",
    "mean_width",
    "mean_height",
    "mean_area",
    "full_width",
    "full_height",
    "area_seen",
    "discarded_share",
)
"""The names of ``g``, in order (see :func:`global_features`)."""

N_GLOBALS = len(GLOBALS)
SIDE_SCALE = 40.0
"""Sides enter ``g`` over this (the largest shipped bin's side)."""
IM2COL_BYTES = 128 * 1024
"""Largest window copy (bytes) a convolution makes to compute as one product
(:meth:`ConvValueNet._conv`); larger inputs take nine products instead."""


def window_copy_bytes(cells: int, channels: int) -> int | None:
    """Bytes of the window copy a convolution makes over ``cells`` output cells of a
    ``channels``-plane input (nine float32 taps per cell), ``None`` when that exceeds
    :data:`IM2COL_BYTES` and it takes nine products instead."""
    size = 36 * cells * channels
    return size if size <= IM2COL_BYTES else None


@dataclass(frozen=True)
class GeneralistConfig:
    """The shape of the size-generic value and the lookahead's settings."""

    channels: tuple[int, ...] = (8, 16)
    """Output channels of the ``3 x 3`` convolutions, in order (input: :func:`planes`)."""
    coords: bool = False
    """Add two input planes, each cell's column over ``W`` and row over ``H``, so that the
    value can prefer where the free space is (the column tie-break's preference, learned)."""
    hidden: tuple[int, ...] = (64,)
    """Hidden widths of the MLP on the pooled features and ``g``."""
    top_k: int = 3
    """Score only the ``top_k`` placements with the most contact (0 = all of them)."""
    prior: float = 0.25
    """``V = MLP - prior * perimeter / (W*H)`` (the max-contact prior)."""
    residual_scale: float = 1.0
    """Weight of the MLP in ``V``."""
    column_bias: float = 0.003
    """Subtract ``column_bias * (col + row / H) / W`` from each placement's score: ties and
    near-ties go to the leftmost column, then the top row (as the strong agent's). Skip is
    judged against the chosen placement's score without it, so the tie-break never turns a
    placement into a skip (on a large bin it outweighs a small item's reward)."""

    skip_margin: float = 0.02
    """Skip only when its value beats the chosen placement's score by more than this (a share
    of the bin's area). A unit item on a 40 x 40 bin is worth 1/1600 of it, far below the
    value's error, so a plain comparison skips small items it should place."""

    def shapes(self) -> dict[str, tuple[int, ...]]:
        """Every weight tensor's name and shape, in the model file's layout."""
        out: dict[str, tuple[int, ...]] = {}
        cin = n_planes(self)
        for i, c in enumerate(self.channels):
            out[f"conv.{i}.weight"] = (c, cin, 3, 3)
            out[f"conv.{i}.bias"] = (c,)
            cin = c
        sizes = [cin + N_GLOBALS, *self.hidden, 1]
        for i in range(len(sizes) - 1):
            out[f"mlp.{i}.weight"] = (sizes[i], sizes[i + 1])
            out[f"mlp.{i}.bias"] = (sizes[i + 1],)
        return out


@dataclass
class StreamStats:
    """What an episode's stream has shown so far (the items seen, this one included once
    :meth:`see` has been called), for :func:`global_features`."""

    n: int = 0
    sum_w: float = 0.0
    sum_h: float = 0.0
    sum_area: float = 0.0
    full_w: int = 0
    full_h: int = 0
    seen_area: int = 0
    discarded: int = 0
    sides: tuple[int, int] = field(default=(0, 0))

    def see(self, w: int, h: int, area: int, width: int, height: int) -> StreamStats:
        """These stats with one more item (``w x h`` bounding box, ``area`` cells)."""
        return StreamStats(
            self.n + 1,
            self.sum_w + w / width,
            self.sum_h + h / height,
            self.sum_area + area / (width * height),
            self.full_w + (w == width),
            self.full_h + (h == height),
            self.seen_area + area,
            self.discarded,
            (width, height),
        )

    def discard(self, area: int) -> StreamStats:
        """These stats with ``area`` more cells discarded."""
        out = StreamStats(**self.__dict__)
        out.discarded += area
        return out

    def transposed(self) -> StreamStats:
        """The same stream seen in the transposed bin (every item turned with it): widths and
        heights trade places."""
        return StreamStats(
            self.n,
            self.sum_h,
            self.sum_w,
            self.sum_area,
            self.full_h,
            self.full_w,
            self.seen_area,
            self.discarded,
            (self.sides[1], self.sides[0]),
        )


def global_features(
    free_share: np.ndarray, perimeter: np.ndarray, width: int, height: int, stats: StreamStats
) -> np.ndarray:
    """``g`` for afterstates: ``(K, N_GLOBALS)`` float32.

    Args:
        free_share: ``(K,)`` free cells over ``W*H`` of each afterstate.
        perimeter: ``(K,)`` free perimeter over ``W*H`` (the prior's quantity).
        width, height: the bin.
        stats: the stream so far (this item seen; discarded area included for a skip).
    """
    n = max(stats.n, 1)
    HW = width * height
    row = np.array(
        [
            width / SIDE_SCALE,
            height / SIDE_SCALE,
            math.log1p(stats.n) / math.log1p(HW),
            stats.sum_w / n,
            stats.sum_h / n,
            stats.sum_area / n,
            stats.full_w / n,
            stats.full_h / n,
            math.log1p(stats.seen_area / HW),
            stats.discarded / max(stats.seen_area, 1),
        ],
        np.float32,
    )
    K = len(free_share)
    out = np.empty((K, N_GLOBALS), np.float32)
    out[:, 0] = free_share
    out[:, 1] = perimeter
    out[:, 2:] = row
    return out


def n_planes(config: GeneralistConfig) -> int:
    """Input planes per cell: free, inside, and the two coordinates with ``coords``."""
    return 4 if config.coords else 2


def planes(grids: np.ndarray, coords: bool = False) -> np.ndarray:
    """The convolutions' input, channels last: ``(..., H, W, n_planes)`` float32 for ``(..., H,
    W)`` free maps: free, inside (ones), and with ``coords`` the column over ``W`` and the row
    over ``H`` (cell centres)."""
    H, W = grids.shape[-2:]
    x = np.empty((*grids.shape, 4 if coords else 2), np.float32)
    x[..., 0] = grids
    x[..., 1] = 1.0
    if coords:
        x[..., 2] = (np.arange(W, dtype=np.float32) + 0.5) / W
        x[..., 3] = ((np.arange(H, dtype=np.float32) + 0.5) / H)[:, None]
    return x


class ConvValueNet:
    """The numpy value: :meth:`values` of a batch of afterstates of one bin.

    Args:
        config: the shape.
        tensors: name -> float array, as :meth:`GeneralistConfig.shapes` lists them (conv
            weights ``(out, in, 3, 3)`` as torch stores them; MLP weights ``(in, out)``).
    """

    def __init__(self, config: GeneralistConfig, tensors: dict[str, np.ndarray]) -> None:
        shapes = config.shapes()
        for name, shape in shapes.items():
            if name not in tensors or tuple(tensors[name].shape) != shape:
                got = None if name not in tensors else tuple(tensors[name].shape)
                raise ValueError(f"tensor {name}: expected shape {shape}, got {got}")
        self.config = config
        # each convolution as one (in, out) matrix per tap of its 3 x 3 kernel, (3, 3, in, out)
        # (torch's (out, in, 3, 3) turned), and its bias
        self.convs = [
            (
                np.ascontiguousarray(
                    np.asarray(tensors[f"conv.{i}.weight"], np.float32).transpose(2, 3, 1, 0)
                ),
                np.asarray(tensors[f"conv.{i}.bias"], np.float32),
            )
            for i in range(len(config.channels))
        ]
        self._planes: dict[tuple[int, int, int], np.ndarray] = {}  # see _padded_planes
        n_mlp = len(config.hidden) + 1
        self.mlp = [
            (
                np.ascontiguousarray(tensors[f"mlp.{i}.weight"], np.float32),
                np.asarray(tensors[f"mlp.{i}.bias"], np.float32),
            )
            for i in range(n_mlp)
        ]

    def tensors(self) -> dict[str, np.ndarray]:
        """The weights by name, in the model file's layout."""
        out = {}
        for i, (taps, b) in enumerate(self.convs):
            out[f"conv.{i}.weight"] = taps.transpose(3, 2, 0, 1).copy()
            out[f"conv.{i}.bias"] = b.copy()
        for i, (w, b) in enumerate(self.mlp):
            out[f"mlp.{i}.weight"] = w.copy()
            out[f"mlp.{i}.bias"] = b.copy()
        return out

    def reconfigured(self, **changes) -> ConvValueNet:
        """The same weights under the config with ``changes`` (e.g. ``residual_scale``)."""
        return ConvValueNet(dataclasses.replace(self.config, **changes), self.tensors())

    def _conv(self, i: int, x: np.ndarray, pad: bool) -> np.ndarray:
        """Convolution ``i`` (ReLU after) of ``(B, h, w, C)`` planes: the same size with
        ``pad`` (zeros around), else the ``(B, h-2, w-2, C')`` valid part.

        Up to :data:`IM2COL_BYTES` of input windows, one product of the ``(B*h*w, 9*C)``
        windows with the kernel (2-3 times faster than nine on a bin up to 20 x 20, where each
        of numpy's stacked products is a loop over rows); beyond, nine shifted products, one per
        tap, summed (no 9-fold copy of a large input). The two differ in the last bits only."""
        taps, b = self.convs[i]
        if pad:
            B, h0, w0, C = x.shape
            xp = np.zeros((B, h0 + 2, w0 + 2, C), np.float32)
            xp[:, 1:-1, 1:-1] = x
            x = xp
        B, hp, wp, C = x.shape
        h, wd = hp - 2, wp - 2
        if window_copy_bytes(B * h * wd, C) is not None:
            cols = np.empty((B, h, wd, 3, 3, C), np.float32)
            for dy in range(3):
                for dx in range(3):
                    cols[:, :, :, dy, dx] = x[:, dy : dy + h, dx : dx + wd]
            y = (cols.reshape(-1, 9 * C) @ taps.reshape(9 * C, -1)).reshape(B, h, wd, -1)
        else:
            y = x[:, :h, :wd] @ taps[0, 0]
            for dy in range(3):
                for dx in range(3):
                    if dy or dx:
                        y += x[:, dy : dy + h, dx : dx + wd] @ taps[dy, dx]
        y += b
        np.maximum(y, 0, out=y)
        return y

    def decision_bytes(self, H: int, W: int, K: int, w: int, h: int) -> int:
        """Bytes of the largest arrays :meth:`pooled_placements` builds for ``K`` placements of a
        ``w x h`` item on an ``H x W`` bin: the stacked windows around the item, and each
        convolution's padded input, output and one tap's product, over the whole bin and over
        the ``K`` windows, plus its window copy (at most :data:`IM2COL_BYTES`)."""
        M = 2 * len(self.convs)
        cin, hh, ww = n_planes(self.config), h + 2 * M, w + 2 * M
        most = K * hh * ww * cin  # the stacked windows
        copy = 0  # the largest window copy a convolution makes (bytes)
        for c in self.config.channels:
            full = (H + 2) * (W + 2) * cin + 2 * H * W * c
            hh, ww = hh - 2, ww - 2
            most = max(most, full, K * ((hh + 2) * (ww + 2) * cin + 2 * hh * ww * c))
            for cells in (H * W, K * hh * ww):
                copy = max(copy, window_copy_bytes(cells, cin) or 0)
            cin = c
        return 4 * most + copy

    def feature_maps(self, grids: np.ndarray) -> np.ndarray:
        """The last convolution's output: ``(B, H, W, C)`` for ``(B, H, W)`` 0/1 free maps."""
        x = planes(grids, self.config.coords)
        for i in range(len(self.convs)):
            x = self._conv(i, x, True)
        return x

    def pooled(self, grids: np.ndarray) -> np.ndarray:
        """Mean over the cells of the last convolution's output: ``(B, C)``."""
        return self.feature_maps(grids).mean(axis=(1, 2))

    def pooled_placements(
        self,
        free: np.ndarray,
        rows: np.ndarray,
        cols: np.ndarray,
        w: int,
        h: int,
        cache: dict | None = None,
    ) -> np.ndarray:
        """:meth:`pooled` of the bin after each placement of a ``w x h`` item at ``(rows[k],
        cols[k])``, then of the bin itself: ``(K+1, C)``, computed locally.

        A placement changes the last of ``L`` convolutions' outputs only within ``L`` cells of
        the item, so each afterstate's sum is the bin's, less the old outputs there, plus the
        new ones, computed on a window ``2L`` cells around the item. Outside the bin every
        layer's input is zero, as in :meth:`feature_maps`.

        ``cache`` (a dict the caller keeps across the decisions of an episode) saves the bin's
        full pass: it maps the bins this call may lead to (each placement's afterstate, and the
        bin itself for skip) to their feature maps, patched from the windows, so the next
        decision finds its bin there.
        """
        H, W = free.shape
        L = len(self.convs)
        M = 2 * L
        need = self.decision_bytes(H, W, rows.size, w, h)
        if need > limits.MAX_DECISION_BYTES:
            raise ValueError(
                f"this generalist (channels {list(self.config.channels)}, top_k "
                f"{self.config.top_k}) needs {need / 2**30:.1f} GiB to score {rows.size} "
                f"placements of a {w} x {h} item on a {W} x {H} bin; at most "
                f"{limits.MAX_DECISION_BYTES / 2**30:.0f} GiB (deeppack.limits.MAX_DECISION_BYTES)"
            )
        key = (free.shape, free.tobytes())
        based = None if cache is None else cache.get(key)
        if based is None:
            base = self.feature_maps(free[None])[0]  # (H, W, C)
            based = np.zeros((H + 2 * L, W + 2 * L, base.shape[2]), np.float32)
            based[L : L + H, L : L + W] = base
        total = based.sum(axis=(0, 1))
        K = rows.size
        if K == 0:
            return (total / (H * W))[None]
        x_pad = self._padded_planes(H, W, M).copy()  # the bin's constant planes, made once
        x_pad[M : M + H, M : M + W, 0] = free
        inside = x_pad[..., 1:2]
        hh, ww = h + 2 * M, w + 2 * M
        # the K windows in one gather each: rows r..r+hh and columns c..c+ww of the padded bin
        rr = (rows[:, None] + np.arange(hh))[:, :, None]
        cc = (cols[:, None] + np.arange(ww))[:, None, :]
        x = x_pad[rr, cc]  # (K, hh, ww, planes)
        ins = inside[rr, cc]  # (K, hh, ww, 1), 1 inside the bin
        x[:, M : M + h, M : M + w, 0] = 0.0  # the item placed
        for i in range(L):
            x = self._conv(i, x, False)
            o = i + 1
            x *= ins[:, o : hh - o, o : ww - o]
        old = based[rr[:, : h + 2 * L], cc[:, :, : w + 2 * L]].sum(axis=(1, 2))
        sums = total[None] - old + x.sum(axis=(1, 2))
        if cache is not None:
            cache.clear()
            cache[key] = based
            # one patched map per placement; beyond the budget the next decision recomputes
            for k, (r, c) in enumerate(zip(rows, cols, strict=True)):
                if (k + 2) * based.nbytes > limits.MAX_DECISION_BYTES:
                    break
                patched = based.copy()
                patched[r : r + h + 2 * L, c : c + w + 2 * L] = x[k]
                after = free.copy()
                after[r : r + h, c : c + w] = 0
                cache[(after.shape, after.tobytes())] = patched
        return np.concatenate([sums, total[None]]) / (H * W)

    def _padded_planes(self, H: int, W: int, M: int) -> np.ndarray:
        """:func:`planes` of an ``H x W`` bin (its free plane zero) inside ``M`` cells of zeros
        on every side: ``(H + 2M, W + 2M, n_planes)``, kept per bin size (read-only)."""

        def build() -> np.ndarray:
            x = np.zeros((H + 2 * M, W + 2 * M, n_planes(self.config)), np.float32)
            x[M : M + H, M : M + W] = planes(np.zeros((H, W), np.uint8), self.config.coords)
            return x

        return kept(self._planes, (H, W, M), 64, build)  # a few bin sizes in use

    def head(self, pooled: np.ndarray, g: np.ndarray) -> np.ndarray:
        """``V`` from pooled features ``(B, C)`` and ``g`` ``(B, N_GLOBALS)``: ``(B,)``."""
        z = np.concatenate([pooled, g], axis=1)
        for i, (w, b) in enumerate(self.mlp):
            z = z @ w + b
            if i < len(self.mlp) - 1:
                np.maximum(z, 0, out=z)
        v = z[:, 0] * np.float32(self.config.residual_scale)
        if self.config.prior:
            v = v - np.float32(self.config.prior) * g[:, 1]
        return v.astype(np.float32, copy=False)

    def values(self, grids: np.ndarray, g: np.ndarray) -> np.ndarray:
        """``V`` of each afterstate: ``(B,)`` float32 for ``(B, H, W)`` free maps and their
        ``(B, N_GLOBALS)`` ``g``."""
        return self.head(self.pooled(grids), g)


def torch_value(config: GeneralistConfig):
    """The trainable torch twin of :class:`ConvValueNet` (without the prior and the residual
    scale): ``module(planes (B, n_planes, H, W), g (B, N_GLOBALS)) -> (B,)``, the planes
    of :func:`planes` channels first."""
    import torch
    from torch import nn

    class _Value(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            cin, convs = n_planes(config), []
            for c in config.channels:
                convs.append(nn.Conv2d(cin, c, 3, padding=1))
                cin = c
            self.conv = nn.ModuleList(convs)
            sizes = [cin + N_GLOBALS, *config.hidden, 1]
            self.mlp = nn.ModuleList(
                nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:], strict=True)
            )

        def forward(self, planes: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
            x = planes
            for conv in self.conv:
                x = torch.relu(conv(x))
            z = torch.cat([x.mean(dim=(2, 3)), g], dim=1)
            for i, lin in enumerate(self.mlp):
                z = lin(z)
                if i < len(self.mlp) - 1:
                    z = torch.relu(z)
            return z[:, 0]

    return _Value()


def from_torch(module, config: GeneralistConfig) -> ConvValueNet:
    """The numpy net with the torch twin's weights (copied)."""
    t = {}
    for i, conv in enumerate(module.conv):
        t[f"conv.{i}.weight"] = conv.weight.detach().numpy().copy()
        t[f"conv.{i}.bias"] = conv.bias.detach().numpy().copy()
    for i, lin in enumerate(module.mlp):
        t[f"mlp.{i}.weight"] = lin.weight.detach().numpy().T.copy()
        t[f"mlp.{i}.bias"] = lin.bias.detach().numpy().copy()
    return ConvValueNet(config, t)


def to_torch(net: ConvValueNet, module) -> None:
    """Copy the numpy net's weights into the torch twin."""
    import torch

    t = net.tensors()
    with torch.no_grad():
        for i, conv in enumerate(module.conv):
            conv.weight.copy_(torch.from_numpy(t[f"conv.{i}.weight"]))
            conv.bias.copy_(torch.from_numpy(t[f"conv.{i}.bias"]))
        for i, lin in enumerate(module.mlp):
            lin.weight.copy_(torch.from_numpy(t[f"mlp.{i}.weight"].T.copy()))
            lin.bias.copy_(torch.from_numpy(t[f"mlp.{i}.bias"]))
