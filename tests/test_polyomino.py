"""Irregular items (issue 14): the mask noun, its encoding, the rule, generators and policies."""

import json
import pickle

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

from deeppack import benchmarks, policies, transition
from deeppack import grid as G
from deeppack.env import DeepPackEnv
from deeppack.evaluate import evaluate
from deeppack.generators import (
    PolyominoCut,
    Polyominoes,
    _free_polyominoes,
    _grow,
    make_generator,
    read_jsonl,
)
from deeppack.rewards import DeepPackReward
from deeppack.types import ActionCodec, Item, MaskItem, PackState

L = [[1, 0], [1, 1]]
T = [[1, 1, 1], [0, 1, 0]]


# ---------------------------------------------------------------------------- the noun
def test_item__rectangle_stays_the_plain_pair_and_all_ones_mask_is_a_rectangle():
    r = Item(2, 3)
    assert r == (2, 3) and r.rectangular and r.area == 6
    assert r.mask.shape == (3, 2) and r.mask.all()
    assert Item.from_mask(np.ones((3, 2))) == (2, 3)
    assert type(Item.from_mask([[1, 1]])) is Item
    assert Item.parse(((1, 0), (1, 1)), 3, 3) == Item.from_mask([[1, 0], [1, 1]])
    assert Item.parse((2, 1), 3, 3) == (2, 1) and Item.parse([2, 1], 3, 3) == (2, 1)


def test_mask_item__bounding_box_area_equality_and_pickle():
    m = Item.from_mask(L)
    assert isinstance(m, MaskItem) and not m.rectangular
    assert (m.width, m.height, m.area) == (2, 2, 3)
    w, h = m  # unpacks the bounding box as a rectangle does
    assert (w, h) == (2, 2)
    assert m != (2, 2) and (2, 2) != m and Item(2, 2) != m  # noqa: SIM300 (both sides)
    assert m == Item.from_mask([[1, 0], [1, 1]]) and hash(m) == hash(Item.from_mask(L))
    assert pickle.loads(pickle.dumps(m)) == m
    assert not m.mask.flags.writeable


def test_mask_item__quarter_turns_are_counter_clockwise_rot90():
    t = Item.from_mask(T)
    assert t.quarter(1).rows == [[1, 0], [1, 1], [1, 0]]  # np.rot90: counter-clockwise
    assert t.quarter(2).rows == [[0, 1, 0], [1, 1, 1]]
    assert t.quarter(4) == t and t.turned() == t.quarter(1)
    assert Item(2, 3).quarter(3) == (3, 2) and Item(2, 3).quarter(2) == (2, 3)


@pytest.mark.parametrize(
    "mask, message",
    [
        ([[]], "empty"),
        ([[0, 0]], "empty"),
        ([[1, 2]], "0 or 1"),
        ([[1, True]], "0 or 1"),
        ([[1, 0], [0, 1]], "not 4-connected"),
        ([[1, 1], [1]], "different lengths"),
        ([[0, 1], [0, 1]], "empty border"),
        ([[1, 1, 1, 1, 1]], "larger than the 4 x 4 bin"),
        ([[1]] * 5, "larger than the 4 x 4 bin"),
    ],
)
def test_parse__bad_masks_are_one_line_errors_naming_the_item(mask, message):
    with pytest.raises(ValueError, match=message) as exc:
        Item.parse(mask, 4, 4, "item 3")
    assert "item 3" in str(exc.value) and "\n" not in str(exc.value)


def test_jsonl__items_may_be_pairs_or_masks_and_bad_masks_name_the_line(tmp_path):
    good = tmp_path / "good.jsonl"
    good.write_text('{"bin": [3, 3], "items": [[2, 1], [[1, 0], [1, 1]], [[1, 1, 1]]]}\n')
    (ep,) = read_jsonl(good)
    assert ep.items[0] == (2, 1) and ep.items[1] == Item.from_mask(L) and ep.items[2] == (3, 1)
    assert make_generator(f"file:{good}").shapes == "polyomino"
    bad = tmp_path / "bad.jsonl"
    bad.write_text(good.read_text() + '{"bin": [3, 3], "items": [[1, 1], [[1, 0], [0, 1]]]}\n')
    with pytest.raises(ValueError, match=r"line 2: .*item 1 .*not 4-connected"):
        read_jsonl(bad)


# ---------------------------------------------------------------------------- the encoding
def test_codec__polyomino_rotation_has_four_blocks_and_skip_last():
    c = ActionCodec(5, 4, rotation=True, polyomino=True)
    assert (c.orientations, c.n, c.skip) == (4, 81, 80)
    assert c.decode(c.encode(2, 3, 3)) == (2, 3) and c.orientation(c.encode(2, 3, 3)) == 3
    assert ActionCodec(5, 4, rotation=False, polyomino=True).n == 21
    assert ActionCodec(5, 4, rotation=True).n == 41  # rectangles keep two orientations
    with pytest.raises(ValueError, match="orientation 2"):
        ActionCodec(5, 4, rotation=True).encode(0, 0, 2)


@pytest.mark.parametrize(
    "items, rotation, n",
    [("rect", False, 26), ("rect", True, 51), ("polyomino", False, 26), ("polyomino", True, 101)],
)
def test_env__action_space_of_each_switch(items, rotation, n):
    env = DeepPackEnv(5, 5, items=items, rotation=rotation)
    assert env.action_space.n == n
    _, info = env.reset(seed=0)
    assert info["action_mask"].shape == (n,)


def test_env__rectangles_play_the_same_bytes_with_items_polyomino():
    seqs = benchmarks.get("paper-5x5").sequences(5)
    for items in seqs:
        a, b = DeepPackEnv(5, 5), DeepPackEnv(5, 5, items="polyomino")
        oa, ia = a.reset(seed=1, options={"items": items})
        ob, ib = b.reset(seed=1, options={"items": items})
        done = False
        while not done:
            assert oa.tobytes() == ob.tobytes()
            assert ia["action_mask"].tobytes() == ib["action_mask"].tobytes()
            assert {k: v for k, v in ia.items() if k != "action_mask"} == {
                k: v for k, v in ib.items() if k != "action_mask"
            }
            act = int(np.flatnonzero(ia["action_mask"])[0])
            oa, ra, done, _, ia = a.step(act)
            ob, rb, _, _, ib = b.step(act)
            assert ra == rb


def test_env__item_channel_shows_the_mask_top_left_and_rect_env_refuses_masks():
    env = DeepPackEnv(4, 3, items="polyomino")
    obs, info = env.reset(options={"items": [T]})
    assert obs[1].tolist() == [[0, 0, 0, 1], [1, 0, 1, 1], [1, 1, 1, 1]]
    assert info["item"] == (3, 2)
    side = DeepPackEnv(4, 3, items="polyomino", layout="side_by_side")
    assert side.reset(options={"items": [T]})[0][0, :, 4:].tolist() == obs[1].tolist()
    with pytest.raises(ValueError, match="item 0 .*items='polyomino'"):
        DeepPackEnv(4, 3).reset(options={"items": [T]})
    with pytest.raises(ValueError, match="items='polyomino'"):
        DeepPackEnv(4, 4, generator="poly-cut")


def test_transition__orientation_o_places_the_mask_turned_o_quarter_turns():
    codec = ActionCodec(4, 4, rotation=True, polyomino=True)
    item = Item.from_mask(T)
    for o in range(4):
        s, p, invalid = transition.step(PackState.empty(4, 4), item, codec.encode(1, 1, o), codec)
        turned = np.rot90(np.array(T), o)
        expect = np.ones((4, 4), np.uint8)
        expect[1 : 1 + turned.shape[0], 1 : 1 + turned.shape[1]] -= turned.astype(np.uint8)
        assert not invalid and np.array_equal(s.free, expect)
        assert p.orientation == o and p.rotated == (o != 0) and p.area == 4
        assert s.ids[1:, 1:].max() == 1 and (s.ids > 0).sum() == 4


def test_transition__infeasible_mask_keeps_grid_and_discards_its_area():
    s = PackState.empty(3, 3)
    s, _, _ = transition.step(s, (1, 1), 4)  # centre occupied
    s2, p, invalid = transition.step(s, Item.from_mask(T), 0)  # the T's stem hits it
    assert invalid and p is None and np.array_equal(s2.free, s.free) and s2.discarded == 4
    s3, p, invalid = transition.step(s, Item.from_mask([[1, 1, 1], [1, 0, 1]]), 0)  # around it
    assert not invalid and p.area == 5 and s3.pe == pytest.approx(6 / 9)


def test_reward__cluster_of_a_mask_read_from_a_covered_cell():
    # An L whose bounding-box corner (0, 1) stays free: the reward reads the cluster anyway.
    s, p, _ = transition.step(PackState.empty(3, 3), Item.from_mask([[0, 1], [1, 1]]), 0)
    assert s.free[0, 0] == 1 and p.anchor == (0, 1)
    r = DeepPackReward().step(s.free, p, False)
    assert r == pytest.approx(0.1 * 3 * 3 / 4)


# ---------------------------------------------------------------------------- replay
@pytest.mark.parametrize("side, seed", [(6, 0), (10, 1), (7, 2)])
def test_poly_cut__solution_replays_to_pe_1_in_the_env(side, seed):
    gen = PolyominoCut((3, 6))
    seq = gen(np.random.default_rng(seed), side, side)
    assert any(not it.rectangular for it in seq.items)
    assert gen.solution() == seq.solution
    env = DeepPackEnv(side, side, items="polyomino")
    _, info = env.reset(options={"items": seq.items})
    for pos in seq.solution:
        assert info["action_mask"][env.codec.encode(*pos)]
        _, _, done, _, info = env.step(env.codec.encode(*pos))
    assert done and info["pe"] == 1.0 and info["invalid"] == 0


def test_poly_cut__turned_pieces_replay_to_pe_1_with_the_inverse_turn():
    gen = PolyominoCut((3, 6))
    seq = gen(np.random.default_rng(5), 8, 8)
    rng = np.random.default_rng(6)
    codec = ActionCodec(8, 8, rotation=True, polyomino=True)
    state = PackState.empty(8, 8)
    for item, pos in zip(seq.items, seq.solution, strict=True):
        k = int(rng.integers(4))
        arrived = item.quarter(k)
        state, _, invalid = transition.step(state, arrived, codec.encode(*pos, (4 - k) % 4), codec)
        assert not invalid
    assert state.pe == 1.0


def test_poly_cut__piece_sizes_in_range_but_rarely_a_trapped_small_one():
    gen = PolyominoCut((3, 6))
    rng = np.random.default_rng(0)
    sizes = [it.area for _ in range(50) for it in gen(rng, 10, 10).items]
    assert max(sizes) <= 6
    assert sum(s < 3 for s in sizes) / len(sizes) < 0.06
    assert sum(sizes) == 50 * 100


def test_free_polyominoes__five_tetrominoes_twelve_pentominoes():
    assert len(_free_polyominoes(4)) == 5 and len(_free_polyominoes(5)) == 12
    items = make_generator("pentominoes")(np.random.default_rng(0), 10, 10).items
    assert len(items) == 40 and all(it.area == 5 for it in items)
    shapes = Polyominoes("random", (3, 7))(np.random.default_rng(0), 10, 10).items
    assert all(3 <= it.area <= 7 for it in shapes)
    assert all(G.validate_mask(it.mask, 10, 10) is not None for it in shapes)


# ---------------------------------------------------------------------------- properties
masks = st.integers(0, 2**32 - 1).map(lambda seed: G.validate_mask(_mask_from_seed(seed), 8, 8))


def _mask_from_seed(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    size = int(rng.integers(1, 9))
    cells = _grow(rng, (0, 0), size, lambda c: abs(c[0]) < 4 and abs(c[1]) < 4)
    r0 = min(r for r, _ in cells)
    c0 = min(c for _, c in cells)
    h = max(r for r, _ in cells) - r0 + 1
    w = max(c for _, c in cells) - c0 + 1
    m = np.zeros((h, w), np.uint8)
    for r, c in cells:
        m[r - r0, c - c0] = 1
    return m


@settings(max_examples=60, deadline=None)
@given(masks, st.integers(0, 2**32 - 1), st.integers(0, 3))
def test_property__feasible_map_matches_what_the_rule_accepts(mask, seed, o):
    rng = np.random.default_rng(seed)
    free = (rng.random((6, 7)) < 0.75).astype(np.uint8)
    state = PackState(free, np.where(free, 0, 99).astype(np.int32))
    item = Item.from_mask(mask) if not mask.all() else Item(mask.shape[1], mask.shape[0])
    codec = ActionCodec(7, 6, rotation=True, polyomino=True)
    placed = item.quarter(o)
    feasible = G.item_feasible_map(free, placed)
    contact = G.item_contact_map(free, placed)
    for r in range(6):
        for c in range(7):
            nxt, p, invalid = transition.step(state, item, codec.encode(r, c, o), codec)
            assert invalid == (not feasible[r, c])
            if invalid:
                assert np.array_equal(nxt.free, free)
                continue
            newly = (free == 1) & (nxt.free == 0)
            assert newly.sum() == item.area == p.area  # the mask's cells, none covered twice
            assert (nxt.ids[newly] == 1).all() and (nxt.ids[~newly] == state.ids[~newly]).all()
            rr, cc = p.cells()
            assert newly[rr, cc].all()
            # contact: the mask's boundary edges touching walls or occupied cells, brute force
            blocked = np.pad(1 - free, 1, constant_values=1)
            touch = sum(
                blocked[i + 1 + dr, j + 1 + dc]
                for i, j in zip(rr, cc, strict=True)
                for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))
                if 0 <= i + dr < 6 and 0 <= j + dc < 7
                if not newly[i + dr, j + dc]
            ) + sum(
                1
                for i, j in zip(rr, cc, strict=True)
                for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))
                if not (0 <= i + dr < 6 and 0 <= j + dc < 7)
            )
            assert contact[r, c] == touch


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 6), st.integers(1, 6))
def test_property__all_ones_mask_functions_equal_the_rectangle_ones(w, h):
    rng = np.random.default_rng(w * 7 + h)
    free = (rng.random((6, 6)) < 0.8).astype(np.uint8)
    ones = np.ones((h, w), np.uint8)
    assert np.array_equal(G.mask_feasible_map(free, ones), G.feasible_map(free, w, h))
    assert np.array_equal(
        np.where(G.feasible_map(free, w, h), G.mask_contact_map(free, ones), 0),
        np.where(G.feasible_map(free, w, h), G.contact_map(free, w, h), 0),
    )
    assert len(G.mask_edges(ones)) == 2 * (w + h)


# ---------------------------------------------------------------------------- env and policies
@pytest.mark.parametrize("rotation", [False, True])
def test_check_env__polyomino_items(rotation):
    env = DeepPackEnv(6, 6, generator="poly-cut", items="polyomino", rotation=rotation)
    check_env(env, skip_render_check=True)
    env = DeepPackEnv(6, 6, generator="tetrominoes", items="polyomino", render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().ndim == 3


@pytest.mark.parametrize("name", ["first-fit", "max-contact", "bottom-left-fill", "random"])
@pytest.mark.parametrize("bench", ["poly-cut-6x6", "rot:poly-cut-10x10", "tetromino-10x10"])
def test_grid_policies__pack_masks_without_an_infeasible_action(name, bench):
    b = benchmarks.get(bench)
    recs = evaluate(name, b.width, b.height, b.sequences(4), rotation=b.rotation)
    assert all(r.invalid == 0 and r.pe > 0.5 for r in recs)


@pytest.mark.parametrize(
    "name", ["maxrects-bssf", "skyline", "shelf", "guillotine-bssf-sas", "maxrects-cp"]
)
def test_rectangle_heuristics__refuse_a_mask_with_a_clear_error(name):
    env = DeepPackEnv(4, 4, items="polyomino")
    obs, info = env.reset(options={"items": [L]})
    with pytest.raises(ValueError, match="rectangles only"):
        policies.get(name).act(obs, info["action_mask"])


def test_max_contact__picks_the_most_contact_over_all_four_orientations():
    env = DeepPackEnv(5, 4, items="polyomino", rotation=True)
    env.reset(options={"items": [(1, 3), (2, 1), T, L]})
    env.step(env.codec.encode(1, 0))
    obs, _, _, _, info = env.step(env.codec.encode(3, 3))
    policy = policies.get("max-contact")
    for _ in range(2):
        item = env.current_item
        a = policy.act(obs, info["action_mask"])
        best = max(
            int(G.item_contact_map(env.free, item.quarter(o))[r, c])
            for o in range(4)
            for r, c in zip(*np.nonzero(env.codec.feasible(info["action_mask"], o)), strict=True)
        )
        o, (r, c) = env.codec.orientation(a), env.codec.decode(a)
        assert G.item_contact_map(env.free, item.quarter(o))[r, c] == best
        obs, _, _, _, info = env.step(a)
        assert info["invalid"] == 0


def test_bottom_left_fill__compares_orientations_by_where_the_cells_sit():
    env = DeepPackEnv(3, 3, items="polyomino", rotation=True)
    obs, info = env.reset(options={"items": [[[0, 1], [1, 1]]]})
    a = policies.get("bottom-left-fill").act(obs, info["action_mask"])
    # first fit takes o = 0 at (0, 0) (cells summed row 3); o = 2 at (0, 0) is [[1, 1], [1, 0]]
    # (summed row 1): bottom-left fill prefers it.
    assert policies.get("first-fit").act(obs, info["action_mask"]) == 0
    assert a == env.codec.encode(0, 0, 2)


def test_vector_env__refuses_irregular_items():
    from deeppack.vector import DeepPackVectorEnv

    with pytest.raises(ValueError, match="rectangles only"):
        DeepPackVectorEnv(2, 4, 4, generator="poly-cut")
    env = DeepPackVectorEnv(1, 4, 4, generator="unit")
    with pytest.raises(ValueError, match="rectangles only"):
        env.reset(seed=0, options={"items": [[L]]})


def test_vecenv__masks_observed_and_stepped_as_the_env_does():
    from deeppack.vecenv import VecPackEnv

    seq = PolyominoCut()(np.random.default_rng(3), 5, 5)
    vec = VecPackEnv(5, 5, 1, items="polyomino")
    vec.reset(0, seq.items)
    env = DeepPackEnv(5, 5, items="polyomino")
    obs, info = env.reset(options={"items": seq.items})
    for pos in seq.solution:
        assert np.array_equal(vec.obs[0], obs) and np.array_equal(vec.masks[0], info["action_mask"])
        a = env.codec.encode(*pos)
        rv, _ = vec.step(np.array([a]))
        obs, re, _, _, info = env.step(a)
        assert rv[0] == pytest.approx(re)
    assert vec.pe(0) == 1.0


# ---------------------------------------------------------------------------- offline optimum
def test_offline_optimum__masks_as_placements_with_per_cell_no_overlap():
    pytest.importorskip("ortools")
    from deeppack.solvers.offline import key, solve

    seq = PolyominoCut((3, 6))(np.random.default_rng(4), 5, 5)
    opt = solve(seq.items, 5, 5, time_limit=20)
    assert opt.proven and opt.pe == 1.0
    free = np.ones((5, 5), np.uint8)
    for it, pos in zip(seq.items, opt.positions, strict=True):
        assert pos is not None and G.item_fits(free, it, *pos)
        free[pos[0] : pos[0] + it.height, pos[1] : pos[1] + it.width][it.mask.astype(bool)] = 0
    # Copies of one L-tromino, never turned, cover at most 6 of a 3 x 3 bin's cells.
    ell = Item.from_mask(L)
    opt = solve([ell, ell, ell, ell], 3, 3, time_limit=20)
    assert opt.proven and opt.area == 6
    assert key([ell, (2, 2)], 3, 3) != key([(2, 2), (2, 2)], 3, 3)


# ---------------------------------------------------------------------------- vision
def _shape_scene(cells, cell_mm=100.0, off_mm=0.0, height_mm=90.0):
    from deeppack.vision import Box, Scene

    x0 = y0 = 150.0 + off_mm
    return Scene(
        boxes=[
            Box(x0 + (c + 0.5) * cell_mm, y0 + (r + 0.5) * cell_mm, cell_mm, cell_mm, height_mm)
            for r, c in cells
        ]
    )


SHAPES = {
    "L": ([(0, 0), (1, 0), (1, 1)], [[1, 0], [1, 1]]),
    "T": ([(0, 0), (0, 1), (0, 2), (1, 1)], [[1, 1, 1], [0, 1, 0]]),
    "long-L": ([(0, 0), (1, 0), (2, 0), (2, 1)], [[1, 0], [1, 0], [1, 1]]),
}


@pytest.mark.parametrize("name", sorted(SHAPES))
@pytest.mark.parametrize("off_mm", [0.0, 23.0])
def test_vision__l_and_t_shaped_boxes_come_out_as_their_masks(name, off_mm):
    from deeppack.vision import Calibration, DepthCamera, Scene, item_shape_from_depth

    cam = DepthCamera(resolution=(320, 240))
    rng = np.random.default_rng(7)
    cal = Calibration(cam.render(Scene(), rng), "6x6")
    cells, rows = SHAPES[name]
    item = item_shape_from_depth(cam.render(_shape_scene(cells, off_mm=off_mm), rng), cal)
    assert item == Item.from_mask(rows)
    box = item_shape_from_depth(cam.render(_shape_scene([(0, 0), (0, 1)], off_mm=off_mm), rng), cal)
    assert box == (2, 1) and type(box) is Item  # a plain box stays the rectangle


def test_cli_pack__packs_an_l_shaped_item_as_its_mask(tmp_path, capsys):
    from deeppack.cli import main
    from deeppack.vision import DepthCamera, Scene

    cam = DepthCamera(resolution=(320, 240))
    rng = np.random.default_rng(3)
    # The bin: one box at cell (0, 1). The L's mask fits at (0, 0) around it; its box does not.
    bin_scene = _shape_scene([(0, 1)], off_mm=-150.0)
    np.save(tmp_path / "ref.npy", cam.render(Scene(), rng))
    np.save(tmp_path / "bin.npy", cam.render(bin_scene, rng))
    np.save(tmp_path / "item.npy", cam.render(_shape_scene(SHAPES["L"][0]), rng))
    args = ["pack", "--depth", str(tmp_path / "bin.npy"), "--reference", str(tmp_path / "ref.npy")]
    args += ["--item", str(tmp_path / "item.npy"), "--no-image", "--json"]
    assert main([*args, "--policy", "first-fit"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["item_mask"] == [[1, 0], [1, 1]] and res["item_cells"] == [2, 2]
    assert res["cell"] == {"row": 0, "col": 0}
    free = np.array(res["grid"], np.uint8)
    assert free.sum() == 35 and G.mask_fits(free, np.array(L, np.uint8), 0, 0)
    assert main([*args, "--policy", "first-fit", "--item-box"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["item_mask"] is None and res["cell"] == {"row": 0, "col": 2}  # rounded up: 2 x 2
    assert main([*args, "--policy", "maxrects-bssf"]) == 2
    assert "rectangles only" in capsys.readouterr().err


def test_generators__rectangle_turners_refuse_polyominoes_and_mixtures_flag_them():
    with pytest.raises(ValueError, match="rectangles only"):
        make_generator("rot:poly-cut")
    with pytest.raises(ValueError, match="rectangles only"):
        make_generator("turned:tetrominoes")
    assert make_generator("mix:poly-cut,cut").shapes == "polyomino"
    with pytest.raises(ValueError, match="irregular items"):
        make_generator("poly-cut").item_array(np.random.default_rng(0), 5, 5)


# ---------------------------------------------------------------------------- the strong agent
def _random_net(side: int, seed: int = 0, **cfg):
    from deeppack.agents.afterstate import StrongNetConfig, ValueNet

    config = StrongNetConfig(side, side, (16, 8), True, 0, **cfg)
    rng = np.random.default_rng(seed)
    sizes = [config.n_features, 16, 8, 1]
    layers = [
        (rng.normal(size=(a, b)).astype(np.float32) * 0.3, rng.normal(size=b).astype(np.float32))
        for a, b in zip(sizes[:-1], sizes[1:], strict=True)
    ]
    return ValueNet(config, layers)


@pytest.mark.parametrize("symmetry", ["none", "d4"])
def test_strong_scoring__mask_scores_equal_the_net_on_the_true_afterstate(symmetry):
    from deeppack.agents.afterstate import afterstate_features, score_symmetric

    net = _random_net(6, perimeter=True, prior=0.25)
    rng = np.random.default_rng(1)
    free = (rng.random((6, 6)) < 0.7).astype(np.uint8)
    state = PackState(free, np.zeros((6, 6), np.int32), t=3, discarded=2)
    item = Item.from_mask([[1, 0], [1, 1], [0, 1]])
    dec = score_symmetric(net, free, item.width, item.height, 3, 2, None, symmetry, item.mask)
    assert dec.rows.size == int(G.mask_feasible_map(free, item.mask).sum()) > 0
    codec = ActionCodec(6, 6)
    frames = {"none": [lambda f: f], "d4": None}[symmetry]
    for k in range(dec.rows.size):
        after, _, invalid = transition.step(
            state, item, codec.encode(dec.rows[k], dec.cols[k]), codec
        )
        assert not invalid
        if frames is None:  # d4: the mean over the 8 frames of the bin
            views = [
                np.ascontiguousarray(v)
                for t in (after.free, after.free.T)
                for v in (t, t[::-1], t[:, ::-1], t[::-1, ::-1])
            ]
        else:
            views = [after.free]
        want = np.mean(
            [net.values(afterstate_features(v, 4, 2, True, True)[None])[0] for v in views]
        )
        assert dec.scores[k] == pytest.approx(want + item.area / 36, abs=1e-4)


def test_strong_agent__packs_polyominoes_with_four_orientations_never_infeasible():
    from deeppack.agents.afterstate.policy import StrongPolicy

    policy = StrongPolicy(_random_net(6, perimeter=True, prior=0.25))
    b = benchmarks.get("poly-cut-6x6")
    recs = evaluate(policy, 6, 6, b.sequences(5), rotation=True)
    assert all(r.invalid == 0 and r.placed > 0 for r in recs)


def test_offline_optimum__out_of_time_returns_a_checked_packing_not_an_error():
    pytest.importorskip("ortools")
    from deeppack.solvers.offline import solve

    items = make_generator("tetrominoes")(np.random.default_rng(0), 10, 10).items
    opt = solve(items, 10, 10, time_limit=0.01)
    assert not opt.proven and 0 < opt.area <= opt.bound <= 100
    free = np.ones((10, 10), np.uint8)
    for it, pos in zip(items, opt.positions, strict=True):
        if pos is not None:
            assert G.item_fits(free, it, *pos)
            free[pos[0] : pos[0] + it.height, pos[1] : pos[1] + it.width][it.mask.astype(bool)] = 0
    assert 100 - free.sum() == opt.area


def test_stream_env__refuses_masks_with_a_clear_error():
    with pytest.raises(ValueError, match="stream options .* rectangles only"):
        DeepPackEnv(5, 5, lookahead=1).reset(options={"items": [L]})
