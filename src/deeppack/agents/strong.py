"""The strong agent: a learned afterstate value with one-step lookahead over every placement.

For the current item the agent enumerates every feasible placement (and skip), builds the bin
each would leave (the *afterstate*), and picks

    argmax_a  placed_area(a) / (W*H)  +  V(afterstate(a))

where ``V`` is a small MLP that predicts the area, as a share of the bin, that the rest of the
episode will still place. ``V`` is trained by fitted value iteration with Watkins-style
lambda-returns on episodes simulated from the training generator (see
:mod:`deeppack.train_strong`), warm-started from max-contact rollouts. Placements are masked by
construction: only cells the env's action mask allows are ever scored, so the agent never takes
an infeasible action.

Input features of ``V`` (``F = W*H + 2`` floats):

- the afterstate bin, ``(H, W)`` flattened row-major, 1 = free, 0 = occupied;
- ``t / (W*H)``, the number of items seen so far in the episode, and
- ``d / (W*H)``, the area of items discarded so far (skipped or not fitting),

both counted by the policy itself from what the env showed (reset on :meth:`reset` and whenever
the bin is empty again). ``history=False`` drops the two counters (then ``F = W*H``).

Fast inference (numpy, no torch): the first layer of ``V`` is linear in the bin, so for a
placement at ``(r, c)`` its pre-activation is the current bin's minus the sum of the weight rows
of the covered cells, a rectangle sum read from a 2-D prefix-sum table of the weights. Scoring
every candidate costs ``O(K * hidden)`` for layer 1 instead of ``O(K * W*H * hidden)``.

Weights are a safetensors file beside a JSON file with the config, bin size and figures.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import grid as G
from ..fileio import atomic_write_bytes
from ..policies.base import Policy

FORMAT = "deeppack-strong-v1"


@dataclass
class StrongNetConfig:
    """Shape of the afterstate value MLP."""

    width: int = 5
    """Bin width W in cells."""
    height: int = 5
    """Bin height H in cells."""
    hidden: tuple[int, ...] = (256, 64)
    """Hidden layer widths (ReLU); the first is computed with the prefix-sum trick."""
    history: bool = True
    """Add the two history counters (items seen, area discarded) to the input."""
    top_k: int = 0
    """Score only the ``top_k`` placements with the most contact (0 = all of them)."""
    perimeter: bool = False
    """Add the free region's perimeter (unit edges between a free cell and an occupied cell or a
    wall, over ``W*H``) to the input: the quantity max contact greedily keeps small."""
    prior: float = 0.0
    """Heuristic prior built into ``V``: ``V = MLP(x) - prior * perimeter / (W*H)``. With the MLP's
    output at zero (how training starts) the lookahead then picks exactly max contact's
    placement, and the MLP learns the correction. Needs ``perimeter``."""
    residual_scale: float = 1.0
    """Weight of the MLP in ``V`` (``V = residual_scale * MLP(x) - prior * perimeter / (W*H)``):
    below 1 the policy blends the prior with the learned correction; 1 without a prior."""
    column_bias: float = 0.0
    """Subtract ``column_bias * (col + row / H) / W`` from each placement's score: ties (and
    near-ties) go to the leftmost column, then the top row, instead of row-major order. On
    strip cuts this alone lifts max contact from 88.5 % to 91.2 % (300 strip-10x10 episodes)."""

    @property
    def n_extras(self) -> int:
        """Scalar inputs after the bin cells."""
        return (2 if self.history else 0) + (1 if self.perimeter else 0)

    @property
    def n_features(self) -> int:
        """Input size F."""
        return self.width * self.height + self.n_extras


def _rect_sums(P: np.ndarray, rows: np.ndarray, cols: np.ndarray, w: int, h: int) -> np.ndarray:
    """Rectangle sums ``(K, units)`` of a 2-D prefix table ``P`` ``(H+1, W+1, units)``."""
    return P[rows + h, cols + w] - P[rows, cols + w] - P[rows + h, cols] + P[rows, cols]


class ValueNet:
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
        self._prefix = prefix  # (H+1, W+1, h1)
        self._cells = w1[: H * W]  # (HW, h1)
        n_hist = 2 if config.history else 0
        self._history = w1[H * W : H * W + n_hist]  # (0 or 2, h1)
        self._perimeter = w1[H * W + n_hist :]  # (0 or 1, h1)

    def layer1_base(self, free: np.ndarray, counters: np.ndarray | None) -> np.ndarray:
        """Layer-1 pre-activation of the bin ``free`` with the history ``counters``, without the
        perimeter term: ``(h1,)``."""
        z = free.ravel().astype(np.float32) @ self._cells + self.weights[0][1]
        if counters is not None and self.config.history:
            z = z + counters.astype(np.float32) @ self._history
        return z

    def perimeter_term(self, perimeter: np.ndarray) -> np.ndarray:
        """Layer-1 contribution ``(K, h1)`` of normalized perimeters ``(K,)`` (zeros if unused)."""
        if not self.config.perimeter:
            return np.zeros((perimeter.shape[0], self._prefix.shape[2]), np.float32)
        return perimeter[:, None].astype(np.float32) * self._perimeter[0][None, :]

    def rect_sums(self, rows: np.ndarray, cols: np.ndarray, w: int, h: int) -> np.ndarray:
        """Sum of layer-1 weight rows over the item's cells at each ``(row, col)``: ``(K, h1)``."""
        return _rect_sums(self._prefix, rows, cols, w, h)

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


class Ensemble:
    """Members with one config evaluated together; ``V`` is the mean of the members' values.

    It has :class:`ValueNet`'s scoring interface (``layer1_base``, ``rect_sums``,
    ``perimeter_term``, ``head``) over the members' first-layer units side by side, and runs the
    later layers as one stacked matmul per layer (about half the time of one pass per member).
    The first-layer matrix-vector products stay per member: one wide product would make BLAS
    start threads, which cost milliseconds on a busy machine.
    """

    def __init__(self, nets: list[ValueNet]) -> None:
        self.members = check_members(nets)
        self.config = nets[0].config
        self.n = len(nets)
        self._prefix = np.concatenate([m._prefix for m in nets], axis=2)
        self._later = [
            (np.stack([m.weights[i][0] for m in nets]), np.stack([m.weights[i][1] for m in nets]))
            for i in range(1, len(nets[0].weights))
        ]

    def layer1_base(self, free: np.ndarray, counters: np.ndarray | None) -> np.ndarray:
        """The members' layer-1 pre-activations side by side: ``(M * h1,)``."""
        return np.concatenate([m.layer1_base(free, counters) for m in self.members])

    def perimeter_term(self, perimeter: np.ndarray) -> np.ndarray:
        """``(K, M * h1)``."""
        return np.concatenate([m.perimeter_term(perimeter) for m in self.members], axis=1)

    def rect_sums(self, rows: np.ndarray, cols: np.ndarray, w: int, h: int) -> np.ndarray:
        """``(K, M * h1)``, one gather for all members."""
        return _rect_sums(self._prefix, rows, cols, w, h)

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
    """
    if isinstance(net, (list, tuple)):
        net = Ensemble(list(net)) if len(net) > 1 else net[0]
    cfg = net.config
    HW = cfg.width * cfg.height
    if feasible is None:
        feasible = G.feasible_map(free, w, h)
    rows, cols = np.nonzero(feasible)
    contact = None
    if cfg.perimeter or (cfg.top_k and rows.size > cfg.top_k):
        contact = G.contact_map(free, w, h)[rows, cols]
    if cfg.top_k and rows.size > cfg.top_k:
        keep = np.argsort(-contact, kind="stable")[: cfg.top_k]
        keep.sort()
        rows, cols, contact = rows[keep], cols[keep], contact[keep]
    area = w * h
    ex_place = np.array([(t + 1) / HW, discarded / HW], np.float32)
    ex_skip = np.array([(t + 1) / HW, (discarded + area) / HW], np.float32)
    if cfg.perimeter:
        p0 = free_perimeter(free)
        per = np.append(p0 + 2 * (w + h) - 2 * contact, p0) / HW  # (K+1,)
    base = net.layer1_base(free, ex_place)
    z = base[None, :] - net.rect_sums(rows, cols, w, h)  # (K, h1)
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


def free_perimeter(free: np.ndarray) -> int:
    """Unit edges between a free cell and an occupied cell or a wall."""
    f = np.pad(free.astype(np.int32), 1)  # walls = 0
    inner = f[1:-1, 1:-1]
    nbrs = f[:-2, 1:-1] + f[2:, 1:-1] + f[1:-1, :-2] + f[1:-1, 2:]
    return int((inner * (4 - nbrs)).sum())


def afterstate_features(
    free: np.ndarray, t: int, discarded: int, history: bool = True, perimeter: bool = False
) -> np.ndarray:
    """The ``(F,)`` float32 input of ``V`` for an afterstate (counters already updated)."""
    HW = free.size
    parts = [free.ravel().astype(np.float32)]
    if history:
        parts.append(np.array([t / HW, discarded / HW], np.float32))
    if perimeter:
        parts.append(np.array([free_perimeter(free) / HW], np.float32))
    return np.concatenate(parts)


class StrongPolicy(Policy):
    """The strong agent as a policy: afterstate-value lookahead over every feasible placement.

    Keeps two counters across the episode (items seen, area discarded); :meth:`reset` clears them,
    and so does an empty bin.
    """

    description = "learned afterstate value + one-step lookahead over all feasible placements"

    def __init__(
        self,
        net: ValueNet | Sequence[ValueNet],
        name: str = "strong",
        meta: dict | None = None,
    ) -> None:
        self.nets = check_members(list(net) if isinstance(net, (list, tuple)) else [net])
        self.net = self.nets[0]
        self._scorer = Ensemble(self.nets) if len(self.nets) > 1 else self.net
        self.name = name
        self.meta = meta or {}
        self.config = self.net.config
        self._t = 0
        self._discarded = 0

    def reset(self, seed: int | None = None) -> None:
        """Clear the episode counters."""
        self._t = 0
        self._discarded = 0

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        """The best-scoring feasible action; skip only when skip scores best or nothing fits."""
        free, w, h = self.decode(observation)
        H, W = free.shape
        cfg = self.config
        if (cfg.width, cfg.height) != (W, H):
            raise ValueError(
                f"this strong model is for a {cfg.width} x {cfg.height} bin, "
                f"the observation is {W} x {H}"
            )
        skip = W * H
        if w == 0:
            return skip
        free_sum = int(free.sum())
        if free_sum == free.size:  # an empty bin starts a new episode
            self._t, self._discarded = 0, 0
        mask = self.mask_for(free, w, h, action_mask)
        feasible = np.asarray(mask[:-1], bool).reshape(H, W)
        if not feasible.any():
            action = skip
        else:
            dec = score_placements(self._scorer, free, w, h, self._t, self._discarded, feasible)
            best = int(np.argmax(dec.scores))
            action = skip if best == dec.rows.size else int(dec.rows[best] * W + dec.cols[best])
        if action == skip:
            self._discarded += w * h
        self._t += 1
        return action

    # ------------------------------------------------------------------ I/O
    def save(self, path: str | Path, extra_meta: dict | None = None) -> Path:
        """Write ``PATH.safetensors`` and ``PATH.json`` atomically; returns the JSON path."""
        nets = self.nets if len(self.nets) > 1 else self.net
        return save_model(nets, path, {**self.meta, **(extra_meta or {})})


def check_members(nets: list[ValueNet]) -> list[ValueNet]:
    """An ensemble's members must share one config (bin, inputs, prior, pruning)."""
    if not nets:
        raise ValueError("an ensemble needs at least one value net")
    first = nets[0].config
    for i, m in enumerate(nets[1:], 1):
        if m.config != first:
            raise ValueError(f"ensemble member {i} has config {m.config}, member 0 has {first}")
    return nets


def save_model(
    net: ValueNet | Sequence[ValueNet],
    path: str | Path,
    meta: dict | None = None,
    dtype: type = np.float32,
) -> Path:
    """Write the weights (safetensors) and config + metadata (JSON) atomically.

    An ensemble (a list of nets with one config) is stored as ``members.J.layers.I.*`` tensors
    and ``"members": n`` in the JSON; a single net as ``layers.I.*``. ``dtype=np.float16`` halves
    the file; :class:`ValueNet` computes in float32 whatever the file holds."""
    from safetensors.numpy import save

    nets = check_members(list(net) if isinstance(net, (list, tuple)) else [net])
    path = Path(path)
    stem = path.with_suffix("") if path.suffix in (".json", ".safetensors") else path
    tensors = {}
    for j, member in enumerate(nets):
        prefix = f"members.{j}." if len(nets) > 1 else ""
        for i, (w, b) in enumerate(member.weights):
            tensors[f"{prefix}layers.{i}.weight"] = np.ascontiguousarray(w, dtype)
            tensors[f"{prefix}layers.{i}.bias"] = np.ascontiguousarray(b, dtype)
    atomic_write_bytes(stem.with_suffix(".safetensors"), save(tensors))
    cfg = asdict(nets[0].config)
    cfg["hidden"] = list(cfg["hidden"])
    doc = {"format": FORMAT, "net": cfg, "meta": meta or {}}
    if len(nets) > 1:
        doc["members"] = len(nets)
    atomic_write_bytes(stem.with_suffix(".json"), (json.dumps(doc, indent=2) + "\n").encode())
    return stem.with_suffix(".json")


def is_strong_checkpoint(path: str | Path) -> bool:
    """Whether ``path`` (``.json``, ``.safetensors`` or the stem) is a strong-agent model."""
    stem = Path(path)
    stem = stem.with_suffix("") if stem.suffix in (".json", ".safetensors") else stem
    js = stem.with_suffix(".json")
    if not js.is_file():
        return False
    try:
        return json.loads(js.read_text()).get("format") == FORMAT
    except (OSError, json.JSONDecodeError):
        return False


def load_model(path: str | Path, name: str | None = None, **overrides: Any) -> StrongPolicy:
    """Load a strong model written by :func:`save_model` as a :class:`StrongPolicy`.

    Args:
        path: ``.json``, ``.safetensors`` or the common stem.
        name: the policy's name (default: the file stem).
        overrides: net-config fields to change at load time (only ``top_k`` is safe).
    """
    from safetensors.numpy import load_file

    stem = Path(path)
    stem = stem.with_suffix("") if stem.suffix in (".json", ".safetensors") else stem
    js, st = stem.with_suffix(".json"), stem.with_suffix(".safetensors")
    for p in (js, st):
        if not p.is_file():
            raise FileNotFoundError(f"strong model file {p} not found")
    doc = json.loads(js.read_text())
    if doc.get("format") != FORMAT:
        raise ValueError(f"{js} is not a strong-agent model (format {doc.get('format')!r})")
    cfg_d = dict(doc["net"])
    cfg_d["hidden"] = tuple(cfg_d["hidden"])
    known = set(StrongNetConfig.__dataclass_fields__)
    if set(cfg_d) - known:
        raise ValueError(f"{js}: unknown net fields {sorted(set(cfg_d) - known)}")
    for k, v in overrides.items():
        if k not in ("top_k",):
            raise ValueError(f"cannot override {k!r} at load time")
        cfg_d[k] = v
    cfg = StrongNetConfig(**cfg_d)
    try:
        tensors = load_file(str(st))
    except Exception as e:  # safetensors raises its own error types for corrupt files
        raise ValueError(f"{st}: not a readable safetensors file ({e})") from None
    n = len(cfg.hidden) + 1
    n_members = doc.get("members", 1)
    if not isinstance(n_members, int) or isinstance(n_members, bool) or n_members < 1:
        raise ValueError(f"{js}: 'members' must be a positive integer, got {n_members!r}")
    prefixes = [f"members.{j}." for j in range(n_members)] if n_members > 1 else [""]
    nets = []
    for prefix in prefixes:
        keys = [(f"{prefix}layers.{i}.weight", f"{prefix}layers.{i}.bias") for i in range(n)]
        missing = [k for pair in keys for k in pair if k not in tensors]
        if missing:
            raise ValueError(f"{st}: missing tensors {missing[:3]} for the config in {js}")
        nets.append(ValueNet(cfg, [(tensors[a], tensors[b]) for a, b in keys]))
    return StrongPolicy(nets, name=name or stem.name, meta=doc.get("meta", {}))


def combine_models(
    paths: Sequence[str | Path], out: str | Path, meta: dict | None = None, dtype: type = np.float32
) -> Path:
    """Write one ensemble model from several strong models of one config (their members in
    order); ``V`` of the ensemble is the mean of theirs. Returns the JSON path."""
    if len(paths) < 2:
        raise ValueError("combining needs at least two models")
    nets = [m for p in paths for m in load_model(p).nets]
    return save_model(nets, out, meta, dtype)


MODELS_DIR = Path(__file__).resolve().parent.parent / "models"


def shipped(name: str) -> Path | None:
    """The JSON path of a shipped strong model (``"5x5"``), or ``None``."""
    p = MODELS_DIR / f"{name}.json"
    return p if p.is_file() and is_strong_checkpoint(p) else None
