"""The columns rule (``deeppack.policies.columns``): strips rebuilt, either way round."""

from __future__ import annotations

import numpy as np
import pytest

from deeppack import benchmarks, policies
from deeppack import grid as G
from deeppack.env import DeepPackEnv
from deeppack.evaluate import run_episode


def _strips(rng, W: int, H: int) -> list[tuple[int, int]]:
    """A strip cut of a ``W x H`` bin whose strips all have different widths, shuffled."""
    while True:
        cuts = np.sort(rng.choice(np.arange(1, W), size=int(rng.integers(0, W)), replace=False))
        widths = np.diff([0, *cuts, W])
        if len(set(widths.tolist())) == len(widths):
            break
    items = []
    for w in widths:
        parts = int(rng.integers(1, H + 1))
        rows = np.sort(rng.choice(np.arange(1, H), size=parts - 1, replace=False))
        items += [(int(w), int(h)) for h in np.diff([0, *rows, H])]
    rng.shuffle(items)
    return items


@pytest.mark.parametrize("W, H", [(10, 10), (7, 4), (1, 6), (20, 20), (12, 30)])
def test_strips_of_distinct_widths__packed_whole_either_way_round(W, H):
    """Each width's pieces stack into one column exactly as tall as the bin, and the columns
    side by side fill it: PE 1 on every such strip cut; the same stream turned, with rows."""
    rng = np.random.default_rng(W * 31 + H)
    for _ in range(20):
        items = _strips(rng, W, H)
        rec, _ = run_episode(DeepPackEnv(W, H), policies.get("columns", orient="columns"), items)
        assert rec.pe == 1.0 and rec.invalid == 0
        turned = [(h, w) for w, h in items]
        rec, _ = run_episode(DeepPackEnv(H, W), policies.get("columns", orient="rows"), turned)
        assert rec.pe == 1.0 and rec.invalid == 0


def test_strip_benchmark__stacks_far_denser_than_max_contact():
    """On the first 200 strip-10x10 sequences the rule (orientation from the stream) packs
    about 96 % (96.5 when this test was written), max contact about 87 %."""
    b = benchmarks.get("strip-10x10")
    seqs = b.sequences(200)
    pe = {}
    for name in ("columns", "max-contact"):
        env = DeepPackEnv(10, 10)
        pe[name] = np.mean([run_episode(env, policies.get(name), s)[0].pe for s in seqs])
    assert pe["columns"] > 0.95 > 0.90 > pe["max-contact"]


def test_orient_stream__turns_when_heights_repeat_more_than_widths():
    """Two items of one height and two widths: rows, so the second goes beside the first; two
    of one width: columns, so it goes under."""
    env = DeepPackEnv(6, 6)
    for items, second in (([(2, 3), (4, 3)], (0, 2)), ([(2, 3), (2, 1)], (3, 0))):
        policy = policies.get("columns")
        obs, info = env.reset(options={"items": items})
        obs, *_, info = env.step(policy.act(obs, info["action_mask"]))
        obs, *_, info = env.step(policy.act(obs, info["action_mask"]))
        p = info["placement"]
        assert (p["row"], p["col"]) == second


def test_bad_orient_and_irregular_items_are_one_line_errors():
    with pytest.raises(ValueError, match="orient must be one of stream, columns, rows"):
        policies.get("columns", orient="sideways")
    obs = np.stack([np.ones((4, 4), np.uint8), G.mask_image(np.array([[1, 0], [1, 1]]), 4, 4)])
    with pytest.raises(ValueError, match="rectangles only"):
        policies.get("columns").act(obs)


# ------------------------------------------------------------------ the strip gate (opt-in)
def _acts(policy, items, W=10, H=10):
    env = DeepPackEnv(W, H)
    acts = []
    run_episode(env, policy, items, on_step=lambda a, info: acts.append(int(a)))
    return acts


def _flags(policy, items, W: int = 10, H: int = 10) -> list[tuple[bool, bool]]:
    """``(looks_strip, looks_square)`` of ``policy`` after each item of an episode."""
    env = DeepPackEnv(W, H)
    obs, info = env.reset(options={"items": items})
    out = []
    for _ in items:
        obs, *_, info = env.step(policy.act(obs, info["action_mask"]))
        out.append((policy.looks_strip, policy.looks_square))
    return out


def test_strip_gate__on_by_default_columns_decides_every_item_of_a_strip_stream():
    """``load("10x10")``: on strip cuts whose episode never stops looking like one (no three
    squares first, not eight small items that fit strips both ways round), every action is
    ``columns``'."""
    from deeppack.agents import load

    seqs = benchmarks.get("strip-10x10").sequences(60)
    same = 0
    for items in seqs:
        if not all(strip for strip, _ in _flags(load("10x10"), items)):
            continue
        assert _acts(load("10x10"), items) == _acts(policies.get("columns"), items)
        same += 1
    assert same >= 50


def test_shape_gates__strips_close_at_the_first_item_no_strip_cut_has_squares_from_the_third():
    from deeppack.agents import load

    def flags(items):
        return _flags(load("10x10"), items)

    # width 3: 15 cells tall, two columns (6 of 10 wide); then width 4, 20 tall: two more
    # columns, 14 wide: no vertical strip cut; the heights 4, 6, 5, 10 add to 25 > 10 turned
    strip = [s for s, _ in flags([(3, 4), (3, 6), (3, 5), (4, 10), (4, 10)])]
    assert strip == [True] * 4 + [False]
    # squares: the third one opens the squares gate (and closes the strip gate); a
    # rectangle closes the squares gate for the rest of the episode
    got = flags([(2, 2), (3, 3), (1, 1), (1, 4), (2, 2)])
    assert got == [(True, False), (True, False), (False, True), (False, False), (False, False)]
    # small items that fit strips either way round: the eighth closes the strip gate
    small = [(1, 1), (2, 1), (1, 2), (3, 1), (1, 3), (2, 3), (3, 2), (2, 1)]
    assert [s for s, _ in flags(small)] == [True] * 7 + [False]
    # one side longer than a third of the bin: still open at the eighth
    assert [s for s, _ in flags([*small[:7], (4, 1)])] == [True] * 8
    off = load("10x10", strips=False, squares=False)
    assert _flags(off, [(2, 2), (3, 3), (1, 1)]) == [(False, False)] * 3


def test_shape_gates__off_by_default_in_bins_with_a_side_under_ten_on_when_asked():
    """In small bins most guillotine cuts pass for strips, and the models pack them better
    than ``columns``: the default leaves both gates out there; ``strips=True`` and
    ``squares=True`` ask for them in any bin."""
    from deeppack.agents import load

    items = [(2, 2), (1, 1), (2, 2), (1, 3)]
    assert _flags(load("5x5"), items, 5, 5) == [(False, False)] * 4
    asked = _flags(load("5x5", strips=True, squares=True), items, 5, 5)
    assert asked == [(True, False), (True, False), (False, True), (False, False)]
    assert _flags(load("generalist"), items, 8, 12) == [(False, False)] * 4
    assert _flags(load("generalist"), items, 12, 12)[2] == (False, True)


def test_strip_gate__a_copy_keeps_its_own_book():
    import copy

    from deeppack.agents import load

    policy = load("10x10")
    env = DeepPackEnv(10, 10)
    obs, info = env.reset(options={"items": [(3, 4), (3, 6), (4, 10), (4, 10)]})
    obs, *_, info = env.step(policy.act(obs, info["action_mask"]))
    twin = copy.copy(policy)
    for _ in range(3):
        obs, *_, info = env.step(twin.act(obs, info["action_mask"]))
    assert policy.looks_strip and not twin.looks_strip


@pytest.mark.parametrize("option", ["strips", "squares"])
def test_shape_options__a_bad_value_is_one_line_error(option):
    from deeppack.agents import load

    with pytest.raises(ValueError, match=f"{option} must be True or False"):
        load("10x10", **{option: "yes"})
    with pytest.raises(ValueError, match="strong agent's options"):
        load("paper-5x5", **{option: True})


def test_squares_gate__max_contact_decides_a_square_tiling_from_the_third_item():
    """``load("10x10")`` on square tilings: from the third item on every decision is max
    contact's on the same observation."""
    from deeppack.agents import load

    mc = policies.get("max-contact")
    decided = 0
    for items in benchmarks.get("squares-10x10").sequences(10):
        policy, env = load("10x10"), DeepPackEnv(10, 10)
        obs, info = env.reset(options={"items": items})
        for t in range(len(items)):
            action = policy.act(obs, info["action_mask"])
            assert policy.looks_square == (t >= 2)
            if t >= 2:
                assert action == mc.act(obs, info["action_mask"])
                decided += 1
            obs, *_, info = env.step(action)
    assert decided >= 100


@pytest.mark.parametrize("k", [2, 3])
@pytest.mark.parametrize("W, H", [(10, 10), (7, 4), (20, 20)])
def test_buffer_columns__strips_of_distinct_widths_packed_whole_from_a_buffer(W, H, k):
    """``buffer-columns`` places the held item that stacks deepest: every strip cut whose strips
    differ in width still packs to PE 1, the same stream turned with rows."""
    rng = np.random.default_rng(W * 37 + H + k)
    for _ in range(10):
        items = _strips(rng, W, H)
        policy = policies.get("buffer-columns", orient="columns")
        rec, _ = run_episode(DeepPackEnv(W, H, buffer=k), policy, items)
        assert rec.pe == 1.0 and rec.invalid == 0
        turned = [(h, w) for w, h in items]
        policy = policies.get("buffer-columns", orient="rows")
        rec, _ = run_episode(DeepPackEnv(H, W, buffer=k), policy, turned)
        assert rec.pe == 1.0 and rec.invalid == 0


def test_buffer_columns__a_larger_buffer_packs_strips_denser():
    """On the first 60 strip-10x10 sequences (orientation from the stream) a buffer of 3 packs
    denser than a buffer of 1, and both far denser than best short side fit over the buffer."""
    seqs = benchmarks.get("strip-10x10").sequences(60)

    def pe(name, k):
        env = DeepPackEnv(10, 10, buffer=k)
        return np.mean([run_episode(env, policies.get(name), s)[0].pe for s in seqs])

    assert pe("buffer-columns", 3) > pe("buffer-columns", 1) > pe("buffer-bssf", 3) + 0.02
