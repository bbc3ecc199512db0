"""Item-sequence generators: items fit, cut areas sum to the bin, seeding, FromFile errors."""

import json

import numpy as np
import pytest

from deeppack.benchmarks import PAT_DIR
from deeppack.generators import (
    FromFile,
    GuillotineCut,
    PaperRandom,
    PaperTable1,
    Squares,
    StripCut,
    Unit,
    make_generator,
    read_jsonl,
)
from deeppack.paper import TABLE1

SIZES = [(3, 3), (4, 4), (5, 5), (8, 5), (10, 10), (20, 20), (40, 40)]
ALL = [
    PaperRandom,
    Unit,
    lambda: Squares(tiling=True),
    lambda: Squares(tiling=False),
    GuillotineCut,
    StripCut,
]


@pytest.mark.parametrize("make", ALL, ids=["random", "unit", "tiling", "squares", "cut", "strip"])
@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_generator__items_fit_the_bin(make, size):
    W, H = size
    gen = make()
    rng = np.random.default_rng(0)
    for _ in range(20):
        for w, h in gen(rng, W, H).items:
            assert 1 <= w <= W and 1 <= h <= H


@pytest.mark.parametrize(
    "make",
    [GuillotineCut, StripCut, Unit, lambda: Squares(tiling=True)],
    ids=["cut", "strip", "unit", "tiling"],
)
@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_generator__perfect_packing_tiles_the_bin_exactly(make, size):
    W, H = size
    gen = make()
    rng = np.random.default_rng(1)
    for _ in range(20):
        seq = gen(rng, W, H)
        assert sum(w * h for w, h in seq.items) == W * H
        cover = np.zeros((H, W), dtype=int)
        for (w, h), (r, c) in zip(seq.items, seq.solution, strict=True):
            cover[r : r + h, c : c + w] += 1
        assert (cover == 1).all()
        assert gen.solution() == seq.solution


def test_guillotine__default_stop_rule_is_half_the_bin_rounded_up():
    rng = np.random.default_rng(2)
    for _ in range(200):
        for w, h in GuillotineCut()(rng, 5, 5).items:
            assert w <= 3 and h <= 3
    for w, h in GuillotineCut(max_width=1, max_height=1)(rng, 4, 4).items:
        assert (w, h) == (1, 1)


@pytest.mark.parametrize("side,lo,hi", [(10, 10, 20), (20, 15, 25), (40, 20, 30)])
def test_strip__item_count_in_published_range(side, lo, hi):
    rng = np.random.default_rng(3)
    counts = {len(StripCut()(rng, side, side).items) for _ in range(300)}
    assert min(counts) >= lo and max(counts) <= hi and len(counts) > 3


def _strip_counts(episodes, side):
    """Strips per episode: per item width, the summed heights over the bin height."""
    out = []
    for items in episodes:
        heights: dict[int, int] = {}
        for w, h in items:
            heights[w] = heights.get(w, 0) + h
        assert all(v % side == 0 for v in heights.values())
        out.append(sum(v // side for v in heights.values()))
    return np.array(out)


def test_strip__strip_count_and_length_match_the_published_10x10_file():
    published = [ep.items for ep in read_jsonl(PAT_DIR / "strip-10x10.jsonl")]
    rng = np.random.default_rng(5)
    ours = [StripCut()(rng, 10, 10).items for _ in range(3000)]
    k_pub, k_ours = _strip_counts(published, 10), _strip_counts(ours, 10)
    # one strip is rare (only 10-item episodes can be one strip), 2..10 strips near-uniform
    assert (k_pub == 1).mean() < 0.02 and (k_ours == 1).mean() < 0.02
    assert abs(k_pub.mean() - k_ours.mean()) < 0.3
    assert abs(np.mean([len(e) for e in published]) - np.mean([len(e) for e in ours])) < 0.3
    full_width = np.mean([w == 10 for e in ours for w, _ in e])
    assert full_width < 0.02  # the published files: 0.5 % of items span the bin


def test_paper_random__w_times_h_items_uniform_sides():
    rng = np.random.default_rng(4)
    items = PaperRandom()(rng, 5, 4).items
    assert len(items) == 20
    many = np.array([it for _ in range(200) for it in PaperRandom()(rng, 5, 4).items])
    assert set(many[:, 0]) == {1, 2, 3, 4, 5} and set(many[:, 1]) == {1, 2, 3, 4}


@pytest.mark.parametrize("key", sorted(TABLE1))
def test_table1__each_set_sums_to_bin_area_and_is_reshuffled(key):
    side = TABLE1[key][0]
    gen = PaperTable1(key)
    rng = np.random.default_rng(5)
    seqs = [gen(rng, side, side).items for _ in range(30)]
    assert all(sum(w * h for w, h in s) == side * side for s in seqs)
    assert all(sorted(s) == sorted(gen.items()) for s in seqs)
    if len(set(gen.items())) > 1:
        assert len({tuple(s) for s in seqs}) > 1


def test_table1__wrong_bin_is_an_error():
    with pytest.raises(ValueError, match="5 x 5"):
        PaperTable1("5x5-r2")(np.random.default_rng(0), 4, 4)


def test_generators__same_rng_seed_same_sequence():
    for name in ["paper-random", "cut", "strip", "squares"]:
        a = make_generator(name)(np.random.default_rng(9), 10, 10).items
        b = make_generator(name)(np.random.default_rng(9), 10, 10).items
        assert a == b


def test_from_file__reads_episodes_in_order_and_checks_bin(tmp_path):
    p = tmp_path / "seq.jsonl"
    lines = [{"bin": [3, 2], "items": [[1, 1], [3, 2]]}, {"bin": [3, 2], "items": [[2, 1]]}]
    p.write_text("\n".join(json.dumps(x) for x in lines) + "\n\n")
    gen = FromFile(p)
    rng = np.random.default_rng(0)
    assert gen(rng, 3, 2).items == [(1, 1), (3, 2)]
    assert gen(rng, 3, 2).items == [(2, 1)]
    assert gen(rng, 3, 2).items == [(1, 1), (3, 2)]  # wraps around
    with pytest.raises(ValueError, match="3 x 2 bin"):
        gen(rng, 4, 4)


@pytest.mark.parametrize(
    "bad_line,message",
    [
        ("{not json", "line 2"),
        ('{"bin": [3, 2]}', "line 2"),
        ('{"bin": [3], "items": []}', "bin"),
        ('{"bin": [3, 2], "items": [[4, 1]]}', "item"),
        ('{"bin": [3, 2], "items": [[1]]}', "item"),
        ("[1, 2]", "line 2"),
    ],
)
def test_from_file__malformed_line_error_names_the_line(tmp_path, bad_line, message):
    p = tmp_path / "bad.jsonl"
    p.write_text('{"bin": [3, 2], "items": [[1, 1]]}\n' + bad_line + "\n")
    with pytest.raises(ValueError, match=message) as exc:
        read_jsonl(p)
    assert "line 2" in str(exc.value)


def test_from_file__published_benchmark_files_load():
    eps = read_jsonl(PAT_DIR / "strip-10x10.jsonl")
    assert len(eps) == 1000 and all(ep.bin == (10, 10) for ep in eps)
    assert all(sum(w * h for w, h in ep.items) == 100 for ep in eps)


def test_make_generator__names_and_errors():
    assert isinstance(make_generator("cut"), GuillotineCut)
    with pytest.raises(ValueError, match="unknown generator"):
        make_generator("nope")
    with pytest.raises(FileNotFoundError):
        make_generator("file:/no/such/file.jsonl")


def test_mixture__draws_each_part_by_weight_and_is_seeded():
    gen = make_generator("mix:unit=3,cut=1")
    rng = np.random.default_rng(0)
    seqs = [gen(rng, 4, 4).items for _ in range(400)]
    unit_share = np.mean([s == [(1, 1)] * 16 for s in seqs])
    assert 0.68 < unit_share < 0.82
    again = make_generator("mix:unit=3,cut=1")
    rng2 = np.random.default_rng(0)
    assert [again(rng2, 4, 4).items for _ in range(400)] == seqs


@pytest.mark.parametrize("spec", ["mix:", "mix:cut=x", "mix:cut=-1", "mix:nope"])
def test_mixture__bad_spec_is_a_clear_error(spec):
    with pytest.raises(ValueError):
        make_generator(spec)


def test_turned__swaps_every_item_and_keeps_a_perfect_packing():
    from deeppack import grid as G
    from deeppack.generators import Turned

    rng = np.random.default_rng(3)
    for _ in range(50):
        seq = Turned(StripCut())(rng, 10, 6)
        free = np.ones((6, 10), np.uint8)
        for (w, h), (r, c) in zip(seq.items, seq.solution, strict=True):
            free = G.place(free, w, h, r, c)
        assert not free.any()
    assert isinstance(make_generator("turned:strip").base, StripCut)


def test_paper_random__max_side_caps_both_sides_and_the_distribution():
    gen = PaperRandom(40, max_side=3)
    items = gen(np.random.default_rng(0), 10, 10).items
    assert len(items) == 40 and max(max(it) for it in items) <= 3
    types, probs, n = gen.item_distribution(10, 10)
    assert len(types) == 9 and n == 40 and abs(sum(probs) - 1) < 1e-12
