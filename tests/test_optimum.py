"""The offline optimum: hand-checkable cases, validity of its packings, the cache, and
optimum >= every policy's PE."""

from __future__ import annotations

import numpy as np
import pytest

from deeppack import grid as G
from deeppack import policies
from deeppack.evaluate import evaluate
from deeppack.generators import GuillotineCut, PaperRandom
from deeppack.solvers import offline as O

pytest.importorskip("ortools")


def _check_packing(opt: O.Optimum, items, width, height) -> None:
    free = np.ones((height, width), dtype=np.uint8)
    for (w, h), pos in zip(items, opt.positions, strict=True):
        if pos is not None:
            G.place_(free, w, h, *pos)  # raises on overlap or outside the bin
    assert width * height - int(free.sum()) == opt.area


def test_solve__paper_3x3_example_is_seven_ninths():
    items = [(2, 2), (1, 3), (2, 2)]
    opt = O.solve(items, 3, 3)
    assert opt.proven
    assert opt.area == 7 and opt.pe == pytest.approx(7 / 9)
    assert sum(p is None for p in opt.positions) == 1
    _check_packing(opt, items, 3, 3)


def test_solve__skipping_the_first_item_pays():
    # 2x2 first would block both 3-wide items; the optimum leaves it out: 3 + 6 = 9 cells.
    items = [(2, 2), (3, 1), (3, 2)]
    opt = O.solve(items, 3, 3)
    assert opt.area == 9 and opt.positions[0] is None
    _check_packing(opt, items, 3, 3)


def test_solve__two_large_items_only_one_fits():
    opt = O.solve([(3, 3), (3, 3)], 4, 4)
    assert opt.area == 9 and opt.bound == 9 and opt.proven


@pytest.mark.parametrize("side", [3, 4, 5])
def test_solve__guillotine_cuts_pack_perfectly(side):
    rng = np.random.default_rng(side)
    gen = GuillotineCut()
    for _ in range(3):
        items = gen(rng, side, side).items
        opt = O.solve(items, side, side)
        assert opt.pe == 1.0 and opt.proven
        _check_packing(opt, items, side, side)


def test_solve__item_larger_than_bin_is_a_clear_error():
    with pytest.raises(ValueError, match="does not fit a 3 x 3 bin"):
        O.solve([(4, 1)], 3, 3)


def test_key__ignores_order():
    assert O.key([(1, 2), (3, 1)], 4, 4) == O.key([(3, 1), (1, 2)], 4, 4)
    assert O.key([(1, 2)], 4, 4) != O.key([(1, 2)], 4, 5)


def test_optimum__at_least_every_policys_pe_on_random_sequences():
    rng = np.random.default_rng(7)
    gen = PaperRandom(n_items=6)  # few items, so the optimum is often below 1
    seqs = [gen(rng, 4, 4).items for _ in range(25)]
    opts = O.optima(seqs, 4, 4)
    assert all(o.proven for o in opts)
    assert min(o.pe for o in opts) < 1.0  # the test exercises non-trivial optima
    for name in policies.available():
        for rec in evaluate(name, 4, 4, seqs):
            assert rec.pe <= opts[rec.episode].pe + 1e-9, (name, rec.episode)


def test_cache__entries_are_reused_and_round_trip(tmp_path):
    path = tmp_path / "optima.json"
    items = [(2, 2), (1, 3), (2, 2)]
    first = O.optima([items], 3, 3, cache=path)[0]
    assert path.exists()
    again = O.OptimumCache(path).get(list(reversed(items)), 3, 3)
    assert (again.area, again.bound, again.proven) == (first.area, first.bound, first.proven)
    # A cached entry is used as is, without solving: plant one and read it back.
    cache = O.OptimumCache(path)
    cache.put([(1, 1)], 3, 3, O.Optimum(1, 1, 9, True))
    cache.save()
    assert O.optima([[(1, 1)]], 3, 3, cache=path)[0].area == 1


def test_cache__bad_file_is_a_clear_error(tmp_path):
    path = tmp_path / "optima.json"
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not a JSON optimum cache"):
        O.OptimumCache(path)


def test_benchmark_optima__kinds():
    seqs = [[(1, 1)], [(2, 2), (2, 2)]]
    assert O.benchmark_optima("1.0", seqs, 3, 3) == ([1.0, 1.0], True)
    assert O.benchmark_optima("unknown", seqs, 3, 3) == (None, None)
    pe, proven = O.benchmark_optima("compute", seqs, 3, 3)
    assert pe == [pytest.approx(1 / 9), pytest.approx(4 / 9)] and proven


def test_solve__without_ortools_names_the_eval_extra(monkeypatch):
    _hide_ortools(monkeypatch)
    with pytest.raises(ModuleNotFoundError, match=r"deeppack\[eval\]"):
        O.solve([(1, 1)], 2, 2)


def _hide_ortools(monkeypatch) -> None:
    """Make every import of OR-Tools fail, as on a machine without the [eval] extra."""
    import sys

    for mod in ("ortools", "ortools.sat", "ortools.sat.python", "ortools.sat.python.cp_model"):
        monkeypatch.setitem(sys.modules, mod, None)
