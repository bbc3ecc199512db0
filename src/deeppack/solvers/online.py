"""The exact online optimum for independent items, by dynamic programming over every bin.

When items are drawn independently from a known distribution and the policy sees only the
current item (the paper's setting on its random items), the best any online policy can do in
expectation is given by backward induction over the item count ``s`` and the free cells ``g``:

    V_N(g) = 0,
    V_s(g) = sum_i p_i * max( V_{s+1}(g),  max_p a_i / (W*H) + V_{s+1}(g - p) ),

over item types ``i`` (area ``a_i``, probability ``p_i``) and their feasible placements ``p``.
``V_0(full bin)`` is the online optimum's expected PE; acting greedily on ``V_{s+1}`` is an optimal
online policy (:class:`deeppack.policies.online_optimum.OnlineOptimalPolicy`). Unlike the offline
optimum (:mod:`deeppack.solvers.offline`, which knows the whole sequence), this is the ceiling for
the agents and the heuristics alike.

Every one of the ``2^(W*H)`` bins is a table entry, so this is for small bins: a 4 x 4 bin takes
about a second with numpy, a 5 x 5 bin (33.5 M bins, 134 MB a table) about 6 minutes on one core
with the optional numba kernel (``pip install numba``), far longer without it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

MAX_CELLS = 25


def placement_masks(
    width: int, height: int, types: list[tuple[int, int]]
) -> tuple[np.ndarray, np.ndarray]:
    """Every placement of every item type on an empty bin as a cell bitmask (bit ``r * W + c``):
    ``(flat, starts)``, type ``k``'s masks being ``flat[starts[k]:starts[k + 1]]`` in row-major
    order of their top-left cells."""
    flat, starts = [], [0]
    for w, h in types:
        block = sum(1 << (r * width + c) for r in range(h) for c in range(w))
        for r in range(height - h + 1):
            for c in range(width - w + 1):
                flat.append(block << (r * width + c))
        starts.append(len(flat))
    return np.array(flat, np.int64), np.array(starts, np.int64)


def _stage_numpy(V, flat, starts, area, probs, out) -> None:
    g = np.arange(V.shape[0], dtype=np.int64)
    out[:] = 0.0
    for k in range(starts.shape[0] - 1):
        best = V.copy()
        for m in flat[starts[k] : starts[k + 1]]:
            fits = (g & m) == m
            np.maximum(best, np.where(fits, area[k] + V[g & ~m], -1.0), out=best)
        out += probs[k] * best


def _numba_stage():
    try:
        import numba
    except ImportError:
        return None

    @numba.njit(parallel=True, cache=False)
    def stage(V, flat, starts, area, probs, out):  # pragma: no cover (compiled)
        for g in numba.prange(V.shape[0]):
            vg = V[g]
            tot = 0.0
            for k in range(starts.shape[0] - 1):
                best = vg
                for j in range(starts[k], starts[k + 1]):
                    m = flat[j]
                    if (g & m) == m:
                        c = area[k] + V[g & ~m]
                        if c > best:
                            best = c
                tot += probs[k] * best
            out[g] = tot

    return stage


def online_values(
    width: int,
    height: int,
    types: list[tuple[int, int]],
    probs: list[float],
    n_items: int,
    kernel: str = "auto",
    progress=None,
) -> list[np.ndarray]:
    """The tables ``[V_0, ..., V_N]`` (``V_N`` all zero), each ``(2^(W*H),)`` float32 indexed by
    the free-cell bitmask (bit ``r * W + c`` set = free), values as a share of the bin.

    Args:
        width, height: the bin (at most 25 cells).
        types, probs, n_items: the item distribution, e.g. ``PaperRandom().item_distribution``.
        kernel: ``"numba"``, ``"numpy"`` or ``"auto"`` (numba when it is installed).
        progress: optional callable ``progress(s)`` after each stage.
    """
    cells = width * height
    if cells > MAX_CELLS:
        raise ValueError(
            f"the exact online optimum tabulates all 2^(W*H) bins: {width} x {height} has "
            f"{cells} cells, at most {MAX_CELLS} are supported"
        )
    if len(types) != len(probs) or abs(sum(probs) - 1.0) > 1e-6:
        raise ValueError("types and probs must have the same length and probs must sum to 1")
    stage = _numba_stage() if kernel in ("auto", "numba") else None
    if stage is None:
        if kernel == "numba":
            raise ImportError("kernel='numba' needs numba: pip install numba")
        stage = _stage_numpy
    flat, starts = placement_masks(width, height, types)
    area = np.array([w * h / cells for w, h in types], np.float32)
    p = np.asarray(probs, np.float32)
    tables = [np.zeros(1 << cells, np.float32)]
    for s in range(n_items - 1, -1, -1):
        out = np.empty_like(tables[0])
        stage(tables[0], flat, starts, area, p, out)
        tables.insert(0, out)
        if progress is not None:
            progress(s)
    return tables


def cached_online_values(
    width: int,
    height: int,
    types: list[tuple[int, int]],
    probs: list[float],
    n_items: int,
    cache: str | Path | None = None,
    progress=None,
) -> list[np.ndarray]:
    """:func:`online_values`, kept in ``cache`` as ``V_s{s}.npy`` (loaded memory-mapped when all
    ``n_items`` files are there, written when they are not); ``V_N`` is not stored."""
    cache = Path(cache) if cache else None
    files = [cache / f"V_s{s}.npy" for s in range(n_items)] if cache else []
    if files and all(f.is_file() for f in files):
        tables = [np.load(f, mmap_mode="r") for f in files]
        if any(t.shape != (1 << (width * height),) for t in tables):
            raise ValueError(f"{cache} holds tables for another bin size than {width} x {height}")
        return [*tables, np.zeros(1 << (width * height), np.float32)]
    tables = online_values(width, height, types, probs, n_items, progress=progress)
    if cache:
        cache.mkdir(parents=True, exist_ok=True)
        for f, t in zip(files, tables, strict=False):
            np.save(f, t)
    return tables
