"""The heuristics that turn items (``policies.get(NAME, rotation=True)`` = ``NAME-rot``):
placements equal to rectpack 0.2.2's with ``rotation=True`` in online mode (MaxRects BSSF / BL,
Skyline BL, Guillotine BSSF-SAS), Jylanki's contact-point and shelf rules on hand-drawn cases,
and the refusal of an env that does not allow turns.

rectpack's frame is y-up with the origin at the bottom-left; ours has row 0 at the top, so its
``(x, y, width, height)`` is our ``(row=y, col=x)`` with the same size as placed (see
``tests/test_baselines.py``).
"""

from __future__ import annotations

import numpy as np
import pytest
from rectpack import (
    GuillotineBssfSas,
    MaxRectsBl,
    MaxRectsBssf,
    PackingBin,
    PackingMode,
    SkylineBl,
    newPacker,
)

from deeppack import benchmarks, policies
from deeppack.env import DeepPackEnv
from deeppack.generators import GuillotineCut, PaperRandom, StripCut, make_generator
from deeppack.policies.stateful import StatefulHeuristic
from deeppack.types import ActionCodec

RECTPACK = {
    "maxrects-bssf": MaxRectsBssf,
    "maxrects-bl": MaxRectsBl,
    "skyline": SkylineBl,
    "guillotine-bssf-sas": GuillotineBssfSas,
}


def play(policy, width, height, items):
    """One episode in an env with turns: per item ``(row, col, width, height)`` as placed, or
    ``None``; and the env."""
    env = DeepPackEnv(width, height, rotation=True)
    obs, info = env.reset(options={"items": items})
    policy.reset()
    out = [None] * len(items)
    t, done = 0, False
    while not done:
        mask = info["action_mask"]
        a = policy.act(obs, mask)
        assert mask[a] == 1, f"infeasible action {a} for item {t}"
        obs, _, done, _, info = env.step(a)
        p = info["placement"]
        if p["placed"]:
            out[t] = (p["row"], p["col"], p["width"], p["height"])
        t += 1
    assert info["invalid"] == 0
    return out, env


def rectpack_online(algo, width, height, items):
    """rectpack 0.2.2 online, one bin, ``rotation=True``: per item ``(y, x, width, height)`` as
    it placed it, or ``None``; placements checked inside the bin and disjoint here."""
    packer = newPacker(
        mode=PackingMode.Online, bin_algo=PackingBin.BFF, pack_algo=algo, rotation=True
    )
    packer.add_bin(width, height, 1)
    used = np.zeros((height, width), dtype=bool)
    out = []
    for w, h in items:
        r = packer.add_rect(w, h)
        if r is None:
            out.append(None)
            continue
        assert (r.width, r.height) in ((w, h), (h, w))
        assert r.x >= 0 and r.x + r.width <= width and r.y >= 0 and r.y + r.height <= height
        assert not used[r.y : r.y + r.height, r.x : r.x + r.width].any()
        used[r.y : r.y + r.height, r.x : r.x + r.width] = True
        out.append((r.y, r.x, r.width, r.height))
    return out


def drawing(env):
    """The final bin as text: the k-th placed item as digit k (mod 10), free cells as '.'."""
    return ["".join("." if v == 0 else str(v % 10) for v in row) for row in env.placement_ids]


# ----------------------------------------------------------------------------- names
@pytest.mark.parametrize("name", policies.ROTATING)
def test_names__rot_suffix_is_rotation_true(name):
    a, b = policies.get(name + "-rot"), policies.get(name, rotation=True)
    assert type(a) is type(b) and a.rotation and b.rotation
    assert a.name == b.name == name + "-rot"
    assert not policies.get(name).rotation
    assert name + "-rot" in policies.turning()
    with pytest.raises(ValueError, match="contradicts"):
        policies.get(name + "-rot", rotation=False)


@pytest.mark.parametrize("name", policies.ROTATING)
def test_turning_heuristic__refuses_an_env_without_turns(name):
    env = DeepPackEnv(5, 5, generator="cut")
    obs, info = env.reset(seed=0)
    with pytest.raises(ValueError, match="rotation=True"):
        policies.get(name + "-rot").act(obs, info["action_mask"])


# ----------------------------------------------------------------------------- rectpack
CROSS = [("rot:strip-10x10", 120), ("paper-5x5", 120), ("random-5x5", 120), ("strip-10x10", 80)]


@pytest.mark.parametrize("bench,n", CROSS, ids=[b for b, _ in CROSS])
@pytest.mark.parametrize("name", list(RECTPACK))
def test_rectpack_rotation__same_placements_and_orientations(name, bench, n):
    b = benchmarks.get(bench)
    policy = policies.get(name, rotation=True)
    differ, turned = [], 0
    for i, items in enumerate(b.sequences(n)):
        ours, _ = play(policy, b.width, b.height, items)
        theirs = rectpack_online(RECTPACK[name], b.width, b.height, items)
        pairs = zip(ours, items, strict=True)
        turned += sum(p is not None and (p[2], p[3]) != it for p, it in pairs)
        if ours != theirs:
            differ.append((i, items, ours, theirs))
    assert not differ, f"{len(differ)}/{n} episodes differ; first: {differ[0]}"
    assert turned > 0  # the comparison covers turned placements
    if isinstance(policy, StatefulHeuristic):
        assert policy.resyncs == 0


@pytest.mark.parametrize("name", list(RECTPACK))
def test_rectpack_rotation__same_placements_on_random_bin_shapes(name):
    # non-square bins: a turned item may not fit, and some items fit only turned
    rng = np.random.default_rng(11)
    gens = [PaperRandom(), GuillotineCut(), StripCut(), make_generator("rot:strip")]
    for t in range(120):
        W, H = (int(v) for v in rng.integers(1, 13, size=2))
        items = gens[t % 4](rng, W, H).items
        ours, _ = play(policies.get(name + "-rot"), W, H, items)
        assert ours == rectpack_online(RECTPACK[name], W, H, items), (W, H, items)


@pytest.mark.parametrize("name", ["maxrects-bssf", "skyline", "guillotine-bssf-sas"])
def test_rectpack_rotation__same_placements_on_40x40_turned_strips(name):
    b = benchmarks.get("rot:strip-40x40")
    for items in b.sequences(15):
        ours, _ = play(policies.get(name + "-rot"), 40, 40, items)
        assert ours == rectpack_online(RECTPACK[name], 40, 40, items), items


# ----------------------------------------------------------------------------- Jylanki's rules
def test_maxrects_cp_rot__counts_a_spanned_wall_once_as_jylanki():
    # 4 x 3 empty bin, a 3 x 1 item. Jylanki: as it arrives 1 (a side wall) + 3 (top) = 4;
    # turned 1 x 3: 3 (left wall) + 1 (top and bottom, spanned: once) = 4; the tie keeps the
    # item as it arrives. Counting both spanned walls would give the turned item 5 and turn it.
    placed, _ = play(policies.get("maxrects-cp-rot"), 4, 3, [(3, 1)])
    assert placed == [(0, 0, 3, 1)]


def test_maxrects_cp_rot__turns_when_that_touches_more():
    # a 1-column gap down the right of a 3 x 3 bin: a 3 x 1 item goes in only turned
    placed, env = play(policies.get("maxrects-cp-rot"), 3, 3, [(2, 3), (3, 1)])
    assert placed == [(0, 0, 2, 3), (0, 2, 1, 3)]
    assert env.pe == 1.0


@pytest.mark.parametrize("name", ["shelf-rot", "shelf-next-fit-rot"])
def test_shelf_rot__rotate_to_shelf_and_a_new_shelf_lies_down(name):
    # 1x3 on the empty first shelf: tall and taller than the shelf, fits lying down -> 3x1.
    # 1x2: taller than the 1-row shelf, fits lying down beside -> 2x1.
    # 2x1 fits neither way on shelf 1: a new shelf (row 1), already lying down.
    # 4x2: too wide for the 3 columns left of shelf 2, fits standing -> 2x4, the shelf grows.
    _, env = play(policies.get(name), 5, 5, [(1, 3), (1, 2), (2, 1), (4, 2)])
    assert drawing(env) == ["11122", "3344.", "..44.", "..44.", "..44."]


def test_shelf_rot__first_fit_goes_back_to_an_earlier_shelf_turned():
    # shelf 1 (rows 0-1) keeps 1 column free; a 2x1 item then fits it standing (1x2) there.
    items = [(2, 2), (2, 2), (5, 2), (2, 1)]
    _, env = play(policies.get("shelf-rot"), 5, 5, items)
    assert drawing(env) == ["11224", "11224", "33333", "33333", "....."]
    _, env = play(policies.get("shelf-next-fit-rot"), 5, 5, items)
    assert drawing(env) == ["1122.", "1122.", "33333", "33333", "44..."]


@pytest.mark.parametrize("name", [n + "-rot" for n in policies.ROTATING])
def test_turning_heuristics__feasible_actions_and_turns_on_turned_strips(name):
    b = benchmarks.get("rot:strip-10x10")
    policy = policies.get(name)
    codec = ActionCodec(10, 10, rotation=True)
    turned = 0
    for items in b.sequences(20):
        env = DeepPackEnv(10, 10, rotation=True)
        obs, info = env.reset(options={"items": items})
        policy.reset()
        done = False
        while not done:
            a = policy.act(obs, info["action_mask"])
            assert info["action_mask"][a] == 1
            turned += a != codec.skip and codec.orientation(a) == 1
            obs, _, done, _, info = env.step(a)
        assert info["invalid"] == 0
    assert turned > 0
    if isinstance(policy, StatefulHeuristic):
        assert policy.resyncs == 0
