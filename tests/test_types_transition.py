"""The nouns (types.py) and the one transition rule (transition.py), on hand-drawn bins."""

import numpy as np
import pytest

from deeppack import transition
from deeppack.types import ActionCodec, Item, PackState, Placement, parse_size


def test_item__equals_and_unpacks_like_a_pair():
    item = Item(2, 3)
    w, h = item
    assert (w, h) == (2, 3) and item == (2, 3) and item.area == 6


def test_item__parse_names_a_bad_item():
    assert Item.parse([1, 2], 3, 3) == Item(1, 2)
    with pytest.raises(ValueError, match=r"\(4, 1\)"):
        Item.parse((4, 1), 3, 3)


@pytest.mark.parametrize(("w", "h"), [(1, 1), (3, 2), (2, 5), (40, 40)], ids=str)
def test_codec__encode_decode_round_trip(w, h):
    codec = ActionCodec(w, h)
    assert codec.n == w * h + 1 and codec.skip == w * h
    for a in range(codec.n):
        pos = codec.decode(a)
        assert (pos is None) == (a == codec.skip)
        if pos is not None:
            assert codec.encode(*pos) == a and 0 <= pos[0] < h and 0 <= pos[1] < w


def test_codec__row_major_top_left_first():
    codec = ActionCodec(4, 3)  # 4 columns, 3 rows
    assert codec.encode(1, 2) == 6 and codec.decode(6) == (1, 2)
    assert codec.encode_many(np.array([0, 2]), np.array([3, 0])).tolist() == [3, 8]


@pytest.mark.parametrize("bad", [-1, 10, 2.5, "3", None], ids=repr)
def test_codec__out_of_range_action_is_a_clear_error(bad):
    with pytest.raises(ValueError, match="action"):
        ActionCodec(3, 3).decode(bad)


def test_codec__mask_has_skip_last_and_feasible_round_trips():
    codec = ActionCodec(3, 2)
    feas = np.array([[1, 0, 0], [0, 1, 0]], bool)
    m = codec.mask(feas)
    assert m.dtype == np.int8 and m.tolist() == [1, 0, 0, 0, 1, 0, 1]
    assert (codec.feasible(m) == feas).all()
    assert codec.mask(None).tolist() == [0] * 6 + [1]


def test_transition__placement_marks_cells_and_ids_and_is_pure():
    s0 = PackState.empty(3, 3)
    s1, p, invalid = transition.step(s0, (2, 1), ActionCodec(3, 3).encode(1, 1))
    assert p == Placement(1, 1, 2, 1) and not invalid
    assert s0.free.all() and not s0.ids.any()  # the given state is untouched
    assert s1.free.tolist() == [[1, 1, 1], [1, 0, 0], [1, 1, 1]]
    assert s1.ids.tolist() == [[0, 0, 0], [0, 1, 1], [0, 0, 0]]
    assert (s1.t, s1.placed, s1.skipped, s1.invalid, s1.discarded) == (1, 1, 0, 0, 0)


def test_transition__infeasible_action_keeps_grid_and_discards_item():
    s1, _, _ = transition.step(PackState.empty(3, 3), (2, 2), 0)
    s2, p, invalid = transition.step(s1, (2, 1), ActionCodec(3, 3).encode(1, 0))  # overlaps
    assert p is None and invalid
    assert (s2.free == s1.free).all() and (s2.ids == s1.ids).all()
    assert (s2.t, s2.placed, s2.invalid, s2.discarded) == (2, 1, 1, 2)
    s3, p, invalid = transition.step(s2, (2, 1), ActionCodec(3, 3).encode(0, 2))  # sticks out
    assert p is None and invalid and s3.invalid == 2


def test_transition__skip_counts_and_discards_area():
    s1, p, invalid = transition.step(PackState.empty(2, 2), (1, 2), 4)
    assert p is None and not invalid and s1.free.all()
    assert (s1.t, s1.skipped, s1.discarded) == (1, 1, 2)


def test_transition__done_when_items_used_or_bin_full():
    s = PackState.empty(2, 2)
    assert not transition.done(s, 2) and transition.done(s, 0)
    full, _, _ = transition.step(s, (2, 2), 0)
    assert transition.done(full, 5)


def test_transition__rollout_stops_when_bin_full():
    states = transition.rollout([(2, 2), (1, 1), (1, 1)], [0, 0, 0], 2, 2)
    assert len(states) == 1 and states[0].pe == 1.0


def test_pack_state__copy_is_deep_and_key_hashable():
    s, _, _ = transition.step(PackState.empty(3, 2), (1, 1), 0)
    c = s.copy()
    c.free[1, 1] = 0
    assert s.free[1, 1] == 1
    assert hash(s.key()) == hash(s.copy().key()) and s.key() != c.key()
    assert (s.width, s.height) == (3, 2)


@pytest.mark.parametrize(
    ("text", "want"), [("5x5", (5, 5)), ("8X5", (8, 5)), (" 3×4 ", (3, 4))], ids=str
)
def test_parse_size__accepts_wxh(text, want):
    assert parse_size(text) == want


@pytest.mark.parametrize("text", ["5", "0x3", "axb", "1.5x2", "3x4x5", "-2x2"], ids=str)
def test_parse_size__names_the_flag(text):
    with pytest.raises(ValueError, match="--bin"):
        parse_size(text, "--bin")
