"""The stream gate of the shipped models: a stream that has shown more area than the bin is not a
cut of it, and the model hands the rest of the episode to its fallback. On perfectly packable
streams it never opens; a model file names its fallback, never a path."""

import copy
import json
import shutil

import numpy as np
import pytest

import deeppack
from deeppack.benchmarks import BENCHMARKS
from deeppack.env import DeepPackEnv
from deeppack.evaluate import run_episode

NO_SHAPES = {"strips": False, "squares": False}
"""``deeppack.load`` options that leave out the shape gates, for tests of the models' own rules."""


def _edited(tmp_path, name: str, edit) -> str:
    """The path of a copy of the shipped model ``name`` whose JSON meta ``edit(meta)`` changed."""
    import deeppack.agents as agents

    for suffix in (".json", ".safetensors"):
        shutil.copy(agents.MODELS_DIR / f"{name}{suffix}", tmp_path / f"{name}{suffix}")
    doc = json.loads((tmp_path / f"{name}.json").read_text())
    edit(doc["meta"])
    (tmp_path / f"{name}.json").write_text(json.dumps(doc))
    return str(tmp_path / f"{name}.json")


def test_gate__never_opens_on_perfectly_packable_streams():
    gated, plain = deeppack.load("5x5"), deeppack.load("5x5", gate=False)
    assert gated.fallback is not None and plain.fallback is None
    gated.tiling_fallback = None  # the area gate only: the tiling gate is test_endgame.py's
    for bench in ("paper-5x5", "paper-squares-5x5", "table1-5x5-r2"):
        for items in BENCHMARKS[bench].sequences(40):
            a, env_a = run_episode(DeepPackEnv(5, 5), gated, items)
            b, env_b = run_episode(DeepPackEnv(5, 5), plain, items)
            assert not gated.oversubscribed
            np.testing.assert_array_equal(env_a.state.free, env_b.state.free)


def test_gate__past_the_bins_area_the_fallback_decides():
    """On random items the 5x5 model plays until the area seen exceeds 25 cells; from then on
    each action is agent:random-5x5's, with the episode's counters handed to it. Before that,
    once an item wider or taller than 3 (a 5x5 cut's largest piece) has come, max contact
    decides (the oversized gate)."""
    from deeppack import policies

    gated = deeppack.load("5x5")
    model = deeppack.load("5x5", gate=False)
    fallback = deeppack.load("random-5x5", gate=False)
    mc = policies.get("max-contact")
    env = DeepPackEnv(5, 5, generator="paper-random")
    opened, oversized = 0, 0
    for seed in range(8):
        obs, info = env.reset(seed=seed)
        gated.reset()
        model.reset()
        area, big, done = 0, False, False
        while not done:
            cols, rows = (obs[1] == 0).any(axis=0).sum(), (obs[1] == 0).any(axis=1).sum()
            area += int((obs[1] == 0).sum())
            big = big or max(cols, rows) > 3
            mask = info["action_mask"]
            if area > 25:
                fallback._t, fallback._discarded = gated._t, gated._discarded
                want = fallback.act(obs, mask)
            elif big:
                want = mc.act(obs, mask)
            else:
                want = model.act(obs, mask)
            got = gated.act(obs, mask)
            assert got == want and gated.oversubscribed == (area > 25)
            assert gated.oversized == big
            # keep the plain model's counters in step with the gated one's
            model._t, model._discarded = gated._t, gated._discarded
            opened += area > 25
            oversized += big and area <= 25
            obs, _, done, _, info = env.step(got)
    assert opened > 20 and oversized > 5


def test_oversized_gate__never_opens_on_the_family_the_model_was_trained_on():
    """Guillotine cuts of a W x H bin have no piece wider than ceil(W/2) or taller than
    ceil(H/2), nor have the unit items and square tilings the small models were also trained on:
    on them each default model decides exactly as with the gate off."""
    for name, benches in (
        ("4x4", ("paper-4x4", "paper-squares-4x4", "paper-unit-4x4")),
        ("5x5", ("paper-5x5", "paper-squares-5x5")),
        ("8x5", ("cut-8x5",)),
        ("5x8", ("cut-5x8",)),
    ):
        gated, plain = deeppack.load(name), deeppack.load(name)
        plain.oversized_fallback = None
        assert gated.oversized_fallback.name == "max-contact"
        W, H = (int(v) for v in name.split("x"))
        for bench in benches:
            for items in BENCHMARKS[bench].sequences(30):
                _, env_a = run_episode(DeepPackEnv(W, H), gated, items)
                _, env_b = run_episode(DeepPackEnv(W, H), plain, items)
                assert not gated.oversized
                np.testing.assert_array_equal(env_a.state.free, env_b.state.free)


def test_oversized_gate__an_item_larger_than_any_cut_piece_hands_the_episode_to_max_contact():
    """Table I's 4x4 r3 (one 4 x 2, two 2 x 2) holds an item wider than a 4x4 cut's pieces
    (at most 2 x 2): from the item on, every decision is max contact's, and the items before
    it are the model's. With the 4 x 2 first, max contact plays the episode and packs it."""
    from deeppack import policies
    from deeppack.types import Item

    gated = deeppack.load("4x4")
    assert gated.largest_item == (2, 2)
    plain = deeppack.load("4x4")
    plain.oversized_fallback = None
    mc = policies.get("max-contact")
    orders = [
        [Item(4, 2), Item(2, 2), Item(2, 2)],
        [Item(2, 2), Item(4, 2), Item(2, 2)],
        [Item(2, 2), Item(2, 2), Item(4, 2)],
    ]
    for items in orders:
        env = DeepPackEnv(4, 4)
        obs, info = env.reset(options={"items": items})
        gated.reset(), plain.reset()
        seen_big, done = False, False
        while not done:
            seen_big = seen_big or int((obs[1] == 0).any(axis=0).sum()) == 4
            mask = info["action_mask"]
            want = mc.act(obs, mask) if seen_big else plain.act(obs, mask)
            got = gated.act(obs, mask)
            assert got == want and gated.oversized == seen_big
            plain._t, plain._discarded = gated._t, gated._discarded
            obs, _, done, _, info = env.step(got)
        if items[0] == (4, 2):
            assert info["pe"] == 1.0


def test_oversized_gate__turned_bins_and_turns():
    """agent:5x8 plays the 8x5 model turned, so its largest item is turned too (3 x 4); with
    turns allowed an item that fits turned does not open the gate."""
    turned, model = deeppack.load("5x8"), deeppack.load("8x5")
    assert model.largest_item == (4, 3) and turned.largest_item == (3, 4)
    assert copy.copy(turned).oversized_fallback is not turned.oversized_fallback
    for (w, h, turns), want in (
        ((4, 3, False), False),
        ((3, 4, False), True),
        ((3, 4, True), False),
        ((5, 1, True), True),
    ):
        model._new_episode()
        model._see_size(w, h, turns)
        assert model.oversized == want, (w, h, turns)


@pytest.mark.parametrize(
    "spec, message",
    [
        ({"fallback": "max-contact"}, "must be an object with 'fallback', 'largest_item'"),
        ({"fallback": "max-contact", "largest_item": [3]}, r"largest_item must be \[width"),
        ({"fallback": "max-contact", "largest_item": [3, 0]}, "two positive integers"),
        ({"fallback": "max-contact", "largest_item": [3, True]}, "two positive integers"),
        ({"fallback": "max-contact", "largest_item": "3x3"}, "two positive integers"),
        ({"fallback": "/tmp/x.json", "largest_item": [3, 3]}, "must be a heuristic or agent:NAME"),
    ],
)
def test_oversized_gate__a_malformed_entry_is_a_one_line_error(tmp_path, spec, message):
    path = _edited(tmp_path, "5x5", lambda meta: meta.update(oversized=spec))
    with pytest.raises(ValueError, match=message):
        deeppack.load(path)


def test_gate__copies_keep_their_own_fallback():
    gated = deeppack.load("5x5")
    twin = copy.copy(gated)
    assert twin.fallback is not gated.fallback and twin.nets is gated.nets
    assert twin.oversized_fallback is not gated.oversized_fallback


@pytest.mark.parametrize(
    "spec, message",
    [
        ({"fallback": "/tmp/other.json"}, "must be a heuristic or agent:NAME"),
        ({"fallback": "agent:5x5"}, "must be a heuristic or agent:NAME"),  # itself
        ({"fallback": "max-contact", "extra": 1}, "must be an object with 'fallback'"),
        ("max-contact", "must be an object with 'fallback'"),
    ],
)
def test_gate__a_model_file_names_a_heuristic_or_another_shipped_model(tmp_path, spec, message):
    path = _edited(tmp_path, "5x5", lambda meta: meta.update(oversubscribed=spec))
    with pytest.raises(ValueError, match=message):
        deeppack.load(path)


def test_generalist_gate__max_contact_once_the_items_outweigh_the_bin():
    """The shipped generalist names max contact as its fallback: on cuts it decides as without
    the gate; on random items, past the bin's area, each action is max contact's."""
    from deeppack import policies

    gated, plain = deeppack.load("7x7"), deeppack.load("7x7", gate=False)
    assert gated.fallback.name == "max-contact" and plain.fallback is None
    for items in BENCHMARKS["cut-7x7"].sequences(10):
        a, env_a = run_episode(DeepPackEnv(7, 7), gated, items)
        b, env_b = run_episode(DeepPackEnv(7, 7), plain, items)
        np.testing.assert_array_equal(env_a.state.free, env_b.state.free)
    mc = policies.get("max-contact")
    env = DeepPackEnv(7, 7, generator="paper-random")
    obs, info = env.reset(seed=3)
    gated.reset()
    area, done, checked = 0, False, 0
    while not done:
        area += int((obs[1] == 0).sum())
        got = gated.act(obs, info["action_mask"])
        if area > 49:
            assert got == mc.act(obs, info["action_mask"])
            checked += 1
        obs, _, done, _, info = env.step(got)
    assert checked > 10


def test_skip_margin__the_20x20_model_places_unit_items_it_would_skip():
    """Without a margin the 20x20 strip model skips most unit items on an empty-ish bin (its
    value's error outweighs a 1/400 reward); the shipped default, the model file's margin of
    0.01, makes it place every one, as does the option skip_margin=0.02; the option is a
    one-line error when it is not a number in [0, 1]."""
    (items,) = BENCHMARKS["unit-20x20"].sequences(1)
    assert deeppack.load("20x20").skip_margin == 0.01

    # the model itself: unit items look like a cut to its cut gate
    plain = run_episode(DeepPackEnv(20, 20), _no_cut_gate("20x20", skip_margin=0), items)[0]
    shipped = run_episode(DeepPackEnv(20, 20), _no_cut_gate("20x20"), items)[0]
    placed = run_episode(DeepPackEnv(20, 20), _no_cut_gate("20x20", skip_margin=0.02), items)[0]
    assert plain.pe < 0.5 and shipped.pe == 1.0 and placed.pe == 1.0
    for bad in ("x", -0.1, 2.0, float("nan"), True):
        with pytest.raises(ValueError, match="skip_margin"):
            deeppack.load("20x20", skip_margin=bad)


def _turned_by_rule(items, side: int) -> bool:
    """Whether orient='stream' turns any decision of this sequence (its rule, restated)."""
    ws, hs, fw, fh = set(), set(), 0, 0
    for w, h in items:
        ws.add(w), hs.add(h)
        fw, fh = fw + (w == side), fh + (h == side)
        if len(hs) < len(ws) or fw > fh:
            return True
    return False


def test_orient_stream__turns_only_streams_that_look_turned_and_gains_on_horizontal_strips():
    """The shipped 10x10 model plays orient='stream': on the vertical-strip sequences whose items
    never look turned it decides exactly as with orient='none'; on horizontal strips it packs
    more than without it (the first 60 hstrip-10x10 sequences)."""
    from deeppack.evaluate import evaluate

    shipped = deeppack.load("10x10", **NO_SHAPES)
    plain = deeppack.load("10x10", orient="none", **NO_SHAPES)
    assert shipped.orient == "stream" and plain.orient == "none"
    strips = [s for s in BENCHMARKS["strip-10x10"].sequences(40) if not _turned_by_rule(s, 10)]
    assert len(strips) >= 10
    a = [r.pe for r in evaluate(shipped, 10, 10, strips)]
    assert a == [r.pe for r in evaluate(plain, 10, 10, strips)]
    turned = BENCHMARKS["hstrip-10x10"].sequences(60)
    assert sum(_turned_by_rule(s, 10) for s in turned) > 40
    with_rule = np.mean([r.pe for r in evaluate(shipped, 10, 10, turned)])
    assert with_rule > np.mean([r.pe for r in evaluate(plain, 10, 10, turned)])


def test_orient__one_line_errors_for_what_does_not_combine(tmp_path):
    with pytest.raises(ValueError, match="orient must be one of"):
        deeppack.load("10x10", orient="sideways")
    with pytest.raises(ValueError, match="needs a square bin and symmetry 'none'"):
        deeppack.load("10x10", orient="stream", symmetry="transpose")
    with pytest.raises(ValueError, match="needs a square bin"):
        deeppack.load("8x5", orient="stream", gate=False)
    assert deeppack.load("10x10", symmetry="transpose").orient == "none"  # the caller's frames
    policy = deeppack.load("10x10")
    with pytest.raises(ValueError, match="set orient='none' first"):
        policy.symmetry = "d4"
    import deeppack.agents as agents

    for suffix in (".json", ".safetensors"):
        shutil.copy(agents.MODELS_DIR / f"10x10{suffix}", tmp_path / f"m{suffix}")
    doc = json.loads((tmp_path / "m.json").read_text())
    doc["meta"]["orient"] = 3
    (tmp_path / "m.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"m\.json: meta\.orient must be one of"):
        deeppack.load(str(tmp_path / "m.json"))


def _actions(policy, seqs, side: int) -> list[list[int]]:
    """Every action ``policy`` takes on each sequence."""
    from deeppack.env import DeepPackEnv
    from deeppack.evaluate import run_episode

    taken: list[int] = []

    class Recording:
        name = policy.name

        def reset(self, seed=None):
            policy.reset(seed)

        def act(self, observation, action_mask=None):
            taken.append(int(policy.act(observation, action_mask)))
            return taken[-1]

    out, env = [], DeepPackEnv(width=side, height=side)
    for items in seqs:
        taken.clear()
        run_episode(env, Recording(), items, seed=0)
        out.append(list(taken))
    return out


def test_generalist_orient_stream__decides_as_none_unless_the_stream_looks_turned():
    """The generalist takes orient='stream' as the strong models do: on the strip sequences whose
    items never look turned it decides exactly as with orient='none'; on horizontal strips the
    rule turns decisions, and the play changes."""
    plain = deeppack.load("generalist", orient="none", **NO_SHAPES)
    stream = deeppack.load("generalist", orient="stream", **NO_SHAPES)
    assert plain.orient == "none" and stream.orient == "stream"
    strips = [s for s in BENCHMARKS["strip-10x10"].sequences(30) if not _turned_by_rule(s, 10)]
    assert len(strips) >= 8
    assert _actions(stream, strips, 10) == _actions(plain, strips, 10)
    turned = BENCHMARKS["hstrip-10x10"].sequences(20)
    assert _actions(stream, turned, 10) != _actions(plain, turned, 10)


def test_generalist_orient__one_line_errors_for_what_does_not_combine():
    with pytest.raises(ValueError, match="orient must be one of"):
        deeppack.load("generalist", orient="sideways")
    with pytest.raises(ValueError, match="needs symmetry 'none'"):
        deeppack.load("7x7", orient="stream", symmetry="transpose")
    policy = deeppack.load("generalist", orient="stream")
    with pytest.raises(ValueError, match="set orient first"):
        policy.symmetry = "transpose"
    with pytest.raises(ValueError, match="takes only symmetry and orient"):
        deeppack.load("generalist", skip_margin=0.1)


def _no_cut_gate(name: str, **kwargs):
    """The shipped model ``name`` (loaded with ``kwargs``) without its cut gate and the shape
    gates: the model's own decisions."""
    policy = deeppack.load(name, **NO_SHAPES, **kwargs)
    policy.cut_fallback = None
    return policy


def test_cut_like_gate__on_a_cut_the_generalist_decides_from_the_fourth_item():
    """The 10x10 strip model names the generalist for streams that look like a guillotine cut
    (no piece larger than 5 x 5): the first three items are the model's own decisions, every
    later one is the generalist's, handed the episode's counters, and the generalist's stream
    statistics have counted every item of the episode, the three it did not decide included."""
    from deeppack.agents.generalist.net import StreamStats

    shipped, own = deeppack.load("10x10", **NO_SHAPES), _no_cut_gate("10x10")
    assert shipped.cut_after == 3 and shipped.largest_item == (5, 5)
    seqs = [s for s in BENCHMARKS["cut-10x10"].sequences(12) if len(s) > 4]
    assert len(seqs) >= 8
    only_generalist = deeppack.load("10x10", **NO_SHAPES)
    only_generalist.cut_after = 0  # the generalist from the first item
    reference = deeppack.load("generalist", **NO_SHAPES)
    for items in seqs:
        a = _actions(shipped, [items], 10)[0]
        b = _actions(own, [items], 10)[0]
        assert a[:3] == b[:3]
        stats = StreamStats()
        for (w, h), action in zip(items, a, strict=False):
            stats = stats.see(w, h, w * h, 10, 10)
            if action == 100:  # skipped
                stats = stats.discard(w * h)
        assert shipped.cut_fallback.stats == stats
        assert _actions(only_generalist, [items], 10) == _actions(reference, [items], 10)
    assert any(
        _actions(shipped, [s], 10) != _actions(own, [s], 10) for s in seqs
    )  # the gate changes play


def test_cut_like_gate__a_larger_item_hands_the_episode_back_to_the_model():
    """On strips a piece larger than 5 x 5 soon comes: from it on the model decides alone, so an
    episode whose first item is larger is the model's alone; polyominoes and a bin with turns
    are never handed to the generalist (it packs rectangles without turns)."""
    shipped, own = deeppack.load("10x10", **NO_SHAPES), _no_cut_gate("10x10")
    strips = [s for s in BENCHMARKS["strip-10x10"].sequences(40) if max(s[0]) > 5]
    assert len(strips) >= 10
    assert _actions(shipped, strips, 10) == _actions(own, strips, 10)
    assert shipped.oversized and not shipped.looks_cut
    from deeppack.evaluate import evaluate

    for bench in ("poly-cut-10x10", "rot:strip-10x10"):
        b = BENCHMARKS[bench]
        seqs = b.sequences(6)
        pa = [r.pe for r in evaluate(shipped, 10, 10, seqs, rotation=b.rotation)]
        pb = [r.pe for r in evaluate(own, 10, 10, seqs, rotation=b.rotation)]
        assert pa == pb, bench


@pytest.mark.parametrize(
    "change, message",
    [
        ({"after": -1}, "after must be an integer"),
        ({"after": True}, "after must be an integer"),
        ({"after": None}, "after must be an integer"),
        ({"largest_item": [5]}, "largest_item must be"),
        ({"fallback": "agent:10x10"}, "must be a heuristic or agent:NAME"),
        ({"extra": 1}, "must be an object with 'fallback', 'largest_item', 'after'"),
    ],
)
def test_cut_like_gate__a_malformed_entry_is_a_one_line_error(tmp_path, change, message):
    path = _edited(tmp_path, "10x10", lambda meta: meta["cut_like"].update(change))
    with pytest.raises(ValueError, match=message):
        deeppack.load(path)


def test_cut_like_gate__both_gates_must_name_one_largest_item(tmp_path):
    oversized = {"fallback": "max-contact", "largest_item": [4, 4]}
    path = _edited(tmp_path, "10x10", lambda meta: meta.update(oversized=oversized))
    with pytest.raises(ValueError, match="name different items"):
        deeppack.load(path)
    twin = copy.copy(deeppack.load("10x10"))
    assert twin.cut_fallback is not deeppack.load("10x10").cut_fallback
