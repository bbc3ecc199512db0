"""Named benchmarks: deterministic, perfectly packable where promised, groups and files."""

from __future__ import annotations

import json

import pytest

from deeppack import benchmarks
from deeppack.paper import TABLE1


@pytest.mark.parametrize("name", list(benchmarks.BENCHMARKS))
def test_benchmark__same_sequences_on_every_call(name):
    b = benchmarks.get(name)
    first = b.sequences(4)
    assert first == b.sequences(4) == b.sequences(8)[:4]
    assert all(1 <= w <= b.width and 1 <= h <= b.height for s in first for w, h in s)


@pytest.mark.parametrize(
    "name", [n for n, b in benchmarks.BENCHMARKS.items() if b.optimum == "1.0"]
)
def test_benchmark__optimum_one_means_items_fill_the_bin(name):
    b = benchmarks.get(name)
    for s in b.sequences(20):
        area = sum(it.area if hasattr(it, "mask") else it[0] * it[1] for it in s)  # masks too
        assert area == b.width * b.height


@pytest.mark.parametrize("key", list(TABLE1))
def test_table1__every_episode_is_an_order_of_the_same_items(key):
    b = benchmarks.get(f"table1-{key}")
    seqs = b.sequences(10)
    assert len({tuple(sorted(s)) for s in seqs}) == 1
    side, spec = TABLE1[key]
    assert (b.width, b.height) == (side, side)
    assert sorted(seqs[0]) == sorted((w, h) for n, w, h in spec for _ in range(n))


def test_groups__expand_to_their_members_and_get_refuses_them():
    for group, members in benchmarks.GROUPS.items():
        assert [b.name for b in benchmarks.expand(group)] == list(members)
        with pytest.raises(ValueError, match="is a group"):
            benchmarks.get(group)
    assert [b.name for b in benchmarks.expand("paper-5x5")] == ["paper-5x5"]


def test_get__unknown_name_lists_the_known_ones():
    with pytest.raises(ValueError, match="unknown benchmark 'nope'.*paper-5x5"):
        benchmarks.get("nope")


def test_file_benchmark__reads_every_episode(tmp_path):
    path = tmp_path / "eps.jsonl"
    eps = [{"bin": [4, 3], "items": [[1, 1], [4, 3]]}, {"bin": [4, 3], "items": [[2, 3]]}]
    path.write_text("\n".join(json.dumps(e) for e in eps) + "\n")
    b = benchmarks.get(f"file:{path}")
    assert (b.width, b.height, b.episodes) == (4, 3, 2)
    assert b.sequences() == [[(1, 1), (4, 3)], [(2, 3)]]


def test_file_benchmark__mixed_bins_is_an_error(tmp_path):
    path = tmp_path / "eps.jsonl"
    path.write_text('{"bin": [4, 3], "items": [[1, 1]]}\n{"bin": [3, 3], "items": [[1, 1]]}\n')
    with pytest.raises(ValueError, match="different bin sizes"):
        benchmarks.get(f"file:{path}")


def test_benchmarks__each_generated_one_has_its_own_seed():
    """Two named benchmarks never draw from the same seed, so no sequence is shared by accident
    (a family added later takes a fresh one)."""
    seeds = [b.seed for b in benchmarks.BENCHMARKS.values() if b.make_generator is not None]
    assert len(seeds) == len(set(seeds))


def test_mix_benchmark__draws_each_family_of_the_mixture():
    """mix-10x10: one family per sequence, so both perfectly packable cuts (area = the bin) and
    the paper's random items (W * H items) occur among its first 60 sequences."""
    seqs = benchmarks.get("mix-10x10").sequences(60)
    areas = [sum(w * h for w, h in s) for s in seqs]
    assert any(a == 100 for a in areas) and any(len(s) == 100 for s in seqs)
    assert any(len(s) == 40 and max(max(it) for it in s) <= 3 for s in seqs)  # small items
