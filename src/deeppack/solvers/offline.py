"""The clairvoyant offline optimum: the best any packer could do knowing the whole sequence.

For a sequence of items and a ``W x H`` bin, the offline optimum is the largest area that a
subset of the items covers when placed without overlap and without rotation, anywhere in the bin,
in any order. It is the "limit" an online policy's packing efficiency is measured against. For
the cut benchmarks it is 1.0 by construction; for ``random-5x5`` and Table I it is computed here
with OR-Tools CP-SAT: one optional fixed-size interval per item and axis, the presence literal
shared by both axes, a 2-D no-overlap constraint over them, and the objective "maximize the summed
area of the present items". The order of the items plays no part, so a sequence's optimum
depends only on the multiset of its items (the cache key).

OR-Tools is an optional dependency (the ``[eval]`` extra); it is imported only when a solve is
needed, so reading cached optima works without it.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .. import grid as G
from ..generators import Item, Position

CACHE_VERSION = 1


@dataclass(frozen=True)
class Optimum:
    """The best packing CP-SAT found for one sequence."""

    area: int
    """Area covered by the best packing found (cells)."""
    bound: int
    """Proven upper bound on the coverable area (``== area`` when ``proven``)."""
    bin_area: int
    proven: bool
    """Whether the solver proved ``area`` optimal within the time limit."""
    positions: tuple[Position | None, ...] = ()
    """Top-left ``(row, col)`` per item, in the given order; ``None`` for an item left out
    (empty when read from a cache)."""
    seconds: float = 0.0

    @property
    def pe(self) -> float:
        """Packing efficiency of the best packing found: ``area / bin_area``."""
        return self.area / self.bin_area

    @property
    def pe_bound(self) -> float:
        """Upper bound on the optimal packing efficiency."""
        return self.bound / self.bin_area


def _cp_model():
    try:
        from ortools.sat.python import cp_model
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ModuleNotFoundError(
            "the offline optimum needs OR-Tools; install it with: pip install 'deeppack[eval]'",
            name="ortools",
        ) from exc
    return cp_model


def key(items: Sequence[Item], width: int, height: int) -> str:
    """Cache key of a sequence: the bin and the sorted multiset of items, e.g. ``5x5:1x2,3x3``;
    an irregular item is its box and its mask's rows, ``2x2=10/11``."""
    if all(getattr(it, "rectangular", True) for it in items):
        sorted_items = sorted((int(w), int(h)) for w, h in items)
        return f"{width}x{height}:" + ",".join(f"{w}x{h}" for w, h in sorted_items)
    names = sorted(
        f"{it[0]}x{it[1]}"
        if getattr(it, "rectangular", True)
        else f"{it[0]}x{it[1]}=" + "/".join("".join(map(str, r)) for r in it.rows)  # type: ignore[attr-defined]
        for it in items
    )
    return f"{width}x{height}:" + ",".join(names)


def solve(
    items: Sequence[Item],
    width: int,
    height: int,
    time_limit: float = 10.0,
    workers: int = 1,
) -> Optimum:
    """The offline optimum of ``items`` in a ``width x height`` bin, by CP-SAT.

    Args:
        items: ``(w, h)`` pairs; each must fit the bin (else ``ValueError`` naming it).
        width, height: the bin.
        time_limit: seconds for the solver; past it the best packing found is returned with
            ``proven=False`` and the solver's bound.
        workers: CP-SAT search workers (1 keeps it deterministic and light).

    Returns:
        :class:`Optimum`; its packing is checked cell by cell before it is returned.
    """
    t0 = time.perf_counter()
    from ..types import Item as _Item
    from ..types import _is_mask

    if any(_is_mask(it) or not getattr(it, "rectangular", True) for it in items):
        parsed = [_Item.parse(it, width, height, f"item {k}") for k, it in enumerate(items)]
        return solve_masks(parsed, width, height, time_limit, workers, t0)
    items = [G.validate_item(it, width, height) for it in items]
    bin_area = width * height
    total = sum(w * h for w, h in items)
    if not items:
        return Optimum(0, 0, bin_area, True, (), time.perf_counter() - t0)
    cp_model = _cp_model()
    model = cp_model.CpModel()
    present, xs, ys, x_iv, y_iv = [], [], [], [], []
    for i, (w, h) in enumerate(items):
        p = model.new_bool_var(f"p{i}")
        x = model.new_int_var(0, width - w, f"x{i}")
        y = model.new_int_var(0, height - h, f"y{i}")
        x_iv.append(model.new_optional_fixed_size_interval_var(x, w, p, f"xi{i}"))
        y_iv.append(model.new_optional_fixed_size_interval_var(y, h, p, f"yi{i}"))
        present.append(p)
        xs.append(x)
        ys.append(y)
    model.add_no_overlap_2d(x_iv, y_iv)
    areas = [w * h for w, h in items]
    covered = sum(a * p for a, p in zip(areas, present, strict=True))
    model.add(covered <= bin_area)
    # Identical items are interchangeable: take them in order, and fix absent ones at 0.
    for i in range(len(items)):
        model.add(xs[i] == 0).only_enforce_if(present[i].Not())
        model.add(ys[i] == 0).only_enforce_if(present[i].Not())
        for j in range(i + 1, len(items)):
            if items[j] == items[i]:
                model.add_implication(present[j], present[i])
                break
    model.maximize(covered)
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = float(time_limit)
    solver.parameters.num_workers = int(workers)
    status = solver.solve(model)
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        raise RuntimeError(f"CP-SAT found no packing ({solver.status_name(status)})")
    positions: list[Position | None] = []
    free = np.ones((height, width), dtype=np.uint8)
    for (w, h), p, x, y in zip(items, present, xs, ys, strict=True):
        if solver.boolean_value(p):
            r, c = int(solver.value(y)), int(solver.value(x))
            G.place_(free, w, h, r, c)  # raises if the solver's packing overlaps
            positions.append((r, c))
        else:
            positions.append(None)
    area = bin_area - int(free.sum())
    proven = status == cp_model.OPTIMAL
    bound = area if proven else min(int(solver.best_objective_bound), total, bin_area)
    return Optimum(area, bound, bin_area, proven, tuple(positions), time.perf_counter() - t0)


def solve_masks(
    items: Sequence,
    width: int,
    height: int,
    time_limit: float = 10.0,
    workers: int = 1,
    t0: float | None = None,
) -> Optimum:
    """The offline optimum of items that may be irregular (:class:`~deeppack.types.MaskItem`),
    without rotation, by CP-SAT: every placement of every item inside the bin is a Boolean
    choice, each item takes at most one, each cell is covered by at most one chosen placement
    (the per-cell no-overlap), and the objective is the summed area of the chosen placements.
    Identical items are taken in order. :func:`solve` calls it when any item is a mask.

    The model has ``sum_i (W - w_i + 1) (H - h_i + 1)`` Booleans: 6 x 6 cuts are proven in about
    a second; on 10 x 10 the limit usually runs out (``benchmarks/poly_optimum.py``), and the
    best packing found (at worst the first-fit packing the solver is hinted with) comes back
    with ``proven=False`` and the solver's bound (at worst ``min(total area, bin area)``).
    """
    t0 = time.perf_counter() if t0 is None else t0
    bin_area = width * height
    if not items:
        return Optimum(0, 0, bin_area, True, (), time.perf_counter() - t0)
    cp_model = _cp_model()
    model = cp_model.CpModel()
    cover: list[list] = [[] for _ in range(bin_area)]
    choices: list[list[tuple[object, int, int]]] = []
    areas = []
    total_terms = []
    for i, it in enumerate(items):
        mask = it.mask.astype(bool)
        h, w = mask.shape
        dr, dc = np.nonzero(mask)
        area = int(mask.sum())
        areas.append(area)
        mine = []
        for r in range(height - h + 1):
            for c in range(width - w + 1):
                x = model.new_bool_var(f"x{i}_{r}_{c}")
                mine.append((x, r, c))
                for cell in (r + dr) * width + (c + dc):
                    cover[int(cell)].append(x)
        model.add_at_most_one(x for x, _, _ in mine)
        choices.append(mine)
        total_terms += [area * x for x, _, _ in mine]
    for lits in cover:
        if len(lits) > 1:
            model.add_at_most_one(lits)
    for i in range(len(items)):  # identical items are interchangeable: take them in order
        for j in range(i + 1, len(items)):
            if items[j] == items[i]:
                model.add(sum(x for x, _, _ in choices[j]) <= sum(x for x, _, _ in choices[i]))
                break
    covered = sum(total_terms)
    model.maximize(covered)
    # A first-fit packing, in the given order, is the hint and the fallback: when the solver
    # stops before it finds a packing (large models spend the limit in presolve) that is the
    # best packing found.
    greedy: list[Position | None] = []
    gfree = np.ones((height, width), dtype=np.uint8)
    for it, mine in zip(items, choices, strict=True):
        feas = G.item_feasible_map(gfree, it)
        pos = divmod(int(np.argmax(feas)), width) if feas.any() else None
        greedy.append(pos)
        if pos is not None:
            m = it.mask.astype(bool)
            gfree[pos[0] : pos[0] + m.shape[0], pos[1] : pos[1] + m.shape[1]][m] = 0
        for x, r, c in mine:
            model.add_hint(x, pos == (r, c))
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = float(time_limit)
    solver.parameters.num_workers = int(workers)
    status = solver.solve(model)
    found = status in (cp_model.OPTIMAL, cp_model.FEASIBLE)
    positions: list[Position | None] = []
    free = np.ones((height, width), dtype=np.uint8)
    for it, mine, fallback in zip(items, choices, greedy, strict=True):
        if found:
            chosen = [(r, c) for x, r, c in mine if solver.boolean_value(x)]
        else:
            chosen = [] if fallback is None else [fallback]
        if not chosen:
            positions.append(None)
            continue
        r, c = chosen[0]
        if not G.item_fits(free, it, r, c):  # the solver's packing is checked cell by cell
            raise RuntimeError(f"CP-SAT packing overlaps at item {it!r}, row {r}, col {c}")
        m = it.mask.astype(bool)
        free[r : r + m.shape[0], c : c + m.shape[1]][m] = 0
        positions.append((r, c))
    area = bin_area - int(free.sum())
    proven = status == cp_model.OPTIMAL
    total = sum(areas)
    if proven:
        bound = area
    elif found:
        bound = min(int(solver.best_objective_bound), total, bin_area)
    else:
        bound = min(total, bin_area)
    return Optimum(area, bound, bin_area, proven, tuple(positions), time.perf_counter() - t0)


class OptimumCache:
    """Optima by :func:`key`, stored as JSON: ``{"version": 1, "optima": {key: {...}}}``.

    Each entry holds ``area``, ``bound``, ``bin_area`` and ``proven``. The file is written only by
    :meth:`save`; a missing file is an empty cache.
    """

    def __init__(self, path: str | Path | None = None) -> None:
        self.path = None if path is None else Path(path)
        self.entries: dict[str, dict] = {}
        if self.path is not None and self.path.exists():
            try:
                data = json.loads(self.path.read_text())
            except json.JSONDecodeError as exc:
                raise ValueError(f"{self.path}: not a JSON optimum cache ({exc})") from None
            if not isinstance(data, dict) or data.get("version") != CACHE_VERSION:
                raise ValueError(f"{self.path}: not a version-{CACHE_VERSION} optimum cache")
            self.entries = dict(data.get("optima", {}))
        self.dirty = False

    def get(self, items: Sequence[Item], width: int, height: int) -> Optimum | None:
        """The cached optimum of a sequence, or ``None``."""
        entry = self.entries.get(key(items, width, height))
        if entry is None:
            return None
        return Optimum(entry["area"], entry["bound"], entry["bin_area"], entry["proven"])

    def put(self, items: Sequence[Item], width: int, height: int, opt: Optimum) -> None:
        """Remember ``opt`` for the sequence."""
        entry = {k: v for k, v in asdict(opt).items() if k in ("area", "bound", "bin_area")}
        entry["proven"] = opt.proven
        self.entries[key(items, width, height)] = entry
        self.dirty = True

    def save(self) -> None:
        """Write the cache (sorted keys, so diffs stay small)."""
        if self.path is None or not self.dirty:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        data = {"version": CACHE_VERSION, "optima": dict(sorted(self.entries.items()))}
        self.path.write_text(json.dumps(data, indent=0, sort_keys=False) + "\n")
        self.dirty = False


def optima(
    sequences: Sequence[Sequence[Item]],
    width: int,
    height: int,
    cache: OptimumCache | str | Path | None = None,
    time_limit: float = 10.0,
    progress: bool = False,
) -> list[Optimum]:
    """The offline optimum of every sequence, solving each distinct multiset once.

    Cached entries are reused and new ones added (and saved, when the cache has a path).
    """
    store = cache if isinstance(cache, OptimumCache) else OptimumCache(cache)
    out: list[Optimum] = []
    from tqdm.auto import tqdm

    try:
        for items in tqdm(sequences, desc="optimum", disable=not progress, leave=False):
            opt = store.get(items, width, height)
            if opt is None:
                opt = solve(items, width, height, time_limit=time_limit)
                store.put(items, width, height, opt)
            out.append(opt)
    finally:
        store.save()
    return out


def benchmark_optima(
    kind: str,
    sequences: Sequence[Sequence[Item]],
    width: int,
    height: int,
    cache: OptimumCache | str | Path | None = None,
    time_limit: float = 10.0,
    progress: bool = False,
) -> tuple[list[float] | None, bool | None]:
    """Per-episode optimum PE for a benchmark, by its ``optimum`` kind.

    Args:
        kind: a :class:`~deeppack.benchmarks.Benchmark`'s ``optimum``: ``"1.0"`` (perfectly
            packable by construction), ``"compute"`` (solved here, cached) or anything else
            (unknown).

    Returns:
        ``(optimum PE per sequence, all proven)``, or ``(None, None)`` when unknown.
    """
    if kind == "1.0":
        return [1.0] * len(sequences), True
    if kind != "compute":
        return None, None
    found = optima(sequences, width, height, cache=cache, time_limit=time_limit, progress=progress)
    return [o.pe for o in found], all(o.proven for o in found)
