"""The documented size limits, checked before anything is allocated, in one place.

Every input that sizes an allocation (a bin, a file line, an image, a model's layers, a pool of
worker processes) is checked against these before any array is built, so a bad or hostile input
is a one-line ``ValueError`` naming the problem instead of an out-of-memory kill or a hang.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable

import numpy as np

MAX_BIN_SIDE = 1024
"""Largest bin side (width or height) in cells."""
MAX_BIN_CELLS = 65_536
"""Largest bin area ``W * H`` in cells (256 x 256): the env's mask, the SATs and a network's
input all scale with it."""
MAX_TRAIN_CELLS = 4096
"""Largest bin area for ``deeppack train`` (64 x 64): replay buffers hold many observations of
``2 * W * H`` bytes each."""
MAX_ITEMS = 200_000
"""Most items in one episode (a file line, ``reset(options={"items": ...})``)."""
MAX_LINE_BYTES = 4 * 1024 * 1024
"""Longest line of a JSON Lines sequence file, in bytes."""
MAX_JSON_BYTES = 16 * 1024 * 1024
"""Largest model / checkpoint JSON file, in bytes."""
MAX_IMAGE_PIXELS = 16_777_216
"""Largest depth image (``.png`` / ``.npy``), in pixels (4096 x 4096)."""
MAX_HIDDEN = 65_536
"""Widest hidden layer of a model."""
MAX_LAYERS = 64
"""Most hidden layers of a model."""
MAX_MEMBERS = 1024
"""Most members of an ensemble model."""
MAX_PARAMETERS = 200_000_000
"""Most parameters a model file may claim (about 800 MB of float32)."""
MAX_MODEL_SCALE = 1e6
"""The largest magnitude of a value model's scalar fields (``prior``, ``residual_scale``,
``column_bias``, ``skip_margin``): the lookahead computes in float32, where larger ones overflow
to infinity and every score ties."""
MAX_DECISION_BYTES = 1024 * 1024 * 1024
"""Most working memory one decision of the generalist may take (its convolutions over the bin
and around each scored placement), checked before any of it is allocated."""
MAX_ONNX_BYTES = 1024 * 1024 * 1024
"""Largest exported ONNX model file (``onnx:PATH``), in bytes: read whole before it is parsed."""


def kept(memo: dict, key: object, limit: int, compute: Callable[[], np.ndarray]) -> np.ndarray:
    """``memo[key]``, else ``compute()`` stored there read-only; the memo is emptied when it
    holds ``limit`` entries, so a cache of bins or bin sizes never grows without bound."""
    out = memo.get(key)
    if out is None:
        out = compute()
        out.flags.writeable = False
        if len(memo) >= limit:
            memo.clear()
        memo[key] = out
    return out


def _positive_int(name: str, value: object) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    if value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def check_bin(width: object, height: object, what: str = "bin") -> tuple[int, int]:
    """``(width, height)`` as ints, or a ``ValueError`` when they are not positive integers or
    exceed :data:`MAX_BIN_SIDE` / :data:`MAX_BIN_CELLS`."""
    w = _positive_int(f"{what} width", width)
    h = _positive_int(f"{what} height", height)
    if max(w, h) > MAX_BIN_SIDE or w * h > MAX_BIN_CELLS:
        raise ValueError(
            f"{what} {w} x {h} is too large: at most {MAX_BIN_SIDE} cells a side and "
            f"{MAX_BIN_CELLS} cells in all (deeppack.limits)"
        )
    return w, h


def check_items(n: int, what: str = "episode") -> None:
    """A ``ValueError`` when an episode has more than :data:`MAX_ITEMS` items."""
    if n > MAX_ITEMS:
        raise ValueError(f"{what} has {n} items; at most {MAX_ITEMS} (deeppack.limits)")


def check_pixels(shape: tuple[int, ...], what: str = "image") -> None:
    """A ``ValueError`` when an image of ``shape`` has more than :data:`MAX_IMAGE_PIXELS`."""
    n = math.prod(int(s) for s in shape[:2]) if len(shape) >= 2 else math.prod(shape)
    if n > MAX_IMAGE_PIXELS:
        dims = " x ".join(str(s) for s in shape)
        raise ValueError(
            f"{what} of {dims} pixels is too large: at most {MAX_IMAGE_PIXELS} pixels "
            "(deeppack.limits)"
        )


def check_workers(workers: object, force: bool = False) -> int:
    """``workers`` as an int in ``1 .. os.cpu_count()`` (any positive count with ``force``)."""
    n = _positive_int("--workers", workers)
    cores = os.cpu_count() or 1
    if n > cores and not force:
        raise ValueError(
            f"--workers {n} is more than this machine's {cores} cores; "
            "pass --force to start that many processes anyway"
        )
    return n


def check_finite(
    name: str, value: object, lo: float | None = None, hi: float | None = None
) -> float:
    """``value`` as a float that is finite and within ``[lo, hi]``, or a ``ValueError``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
        if lo is not None and hi is not None:
            rng = f" in [{lo:g}, {hi:g}]"
        elif lo is not None:
            rng = f" >= {lo:g}"
        elif hi is not None:
            rng = f" <= {hi:g}"
        else:
            rng = ""
        raise ValueError(f"{name} must be a finite number{rng}, got {value!r}")
    return v
