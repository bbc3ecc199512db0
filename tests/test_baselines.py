"""The classic heuristic baselines: cross-checked against rectpack, hand-drawn Shelf cases,
calibration against the issue's figures, and properties on random sequences and grids.

rectpack's frame is y-up with the origin at the bottom-left; ours has row 0 at the top. The
mirror maps rectpack's placement ``(x, y)`` to our ``(row=y, col=x)``, so placements are compared
position by position, which is stronger than comparing PE.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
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
from deeppack import grid as G
from deeppack.env import DeepPackEnv
from deeppack.generators import GuillotineCut, PaperRandom, StripCut
from deeppack.policies.base import Policy
from deeppack.policies.guillotine import free_cover
from deeppack.policies.maxrects import maximal_free_rects
from deeppack.policies.simple import contact_scores
from deeppack.policies.stateful import StatefulHeuristic
from deeppack.types import ActionCodec

HEURISTICS = [
    "shelf",
    "shelf-next-fit",
    "skyline",
    "maxrects-bssf",
    "maxrects-bl",
    "maxrects-cp",
    "guillotine-bssf-sas",
    "first-fit",
    "max-contact",
    "random",
    "columns",
]
# Rules that consider every feasible position, so they skip only when nothing fits.
ALWAYS_PLACE = [
    "maxrects-bssf",
    "maxrects-bl",
    "maxrects-cp",
    "first-fit",
    "max-contact",
    "random",
    "columns",
]

RECTPACK = {
    "maxrects-bssf": MaxRectsBssf,
    "maxrects-bl": MaxRectsBl,
    "skyline": SkylineBl,
    "guillotine-bssf-sas": GuillotineBssfSas,
}


# ---------------------------------------------------------------------------------- helpers
def play(policy, width, height, items):
    """Run one episode through the env: per item ``(row, col)`` or ``None``; and the env."""
    env = DeepPackEnv(width, height)
    obs, info = env.reset(options={"items": items})
    policy.reset()
    out = [None] * len(items)
    t, done = 0, False
    while not done:
        mask = info["action_mask"]
        a = policy.act(obs, mask)
        assert a == width * height or mask[a] == 1, f"infeasible action {a} for item {t}"
        obs, _, done, _, info = env.step(a)
        if info["placement"]["placed"]:
            out[t] = (info["placement"]["row"], info["placement"]["col"])
        t += 1
    assert info["invalid"] == 0
    return out, env


def rectpack_online(algo, width, height, items):
    """rectpack 0.2.2 in true online mode, one bin; per item ``(row, col)`` = ``(y, x)`` or None.

    Placements are validated here (inside the bin, no overlap): rectpack's own
    ``validate_packing`` skips the last rectangle.
    """
    packer = newPacker(
        mode=PackingMode.Online, bin_algo=PackingBin.BFF, pack_algo=algo, rotation=False
    )
    packer.add_bin(width, height, 1)
    used = np.zeros((height, width), dtype=bool)
    out = []
    for w, h in items:
        r = packer.add_rect(w, h)
        if r is None:
            out.append(None)
            continue
        assert (r.width, r.height) == (w, h), "rectpack rotated an item"
        assert r.x >= 0 and r.x + w <= width and r.y >= 0 and r.y + h <= height
        assert not used[r.y : r.y + h, r.x : r.x + w].any(), "rectpack overlapped items"
        used[r.y : r.y + h, r.x : r.x + w] = True
        out.append((r.y, r.x))
    return out, used.sum() / used.size


def drawing(env):
    """The final bin as text: the k-th placed item as digit k (mod 10), free cells as '.'."""
    ids = env.placement_ids
    return ["".join("." if v == 0 else str(v % 10) for v in row) for row in ids]


# ---------------------------------------------------------------------------------- registry
@pytest.mark.parametrize("name", HEURISTICS)
def test_registry__every_baseline_by_name_with_description(name):
    policy = policies.get(name)
    assert policy.name == name
    assert policies.available()[name].strip()


# ---------------------------------------------------------------------------------- rectpack
CROSS_BENCHMARKS = [("paper-5x5", 300), ("random-5x5", 300), ("strip-10x10", 300), ("cut-8x5", 200)]


@pytest.mark.parametrize("bench,n", CROSS_BENCHMARKS, ids=[b for b, _ in CROSS_BENCHMARKS])
@pytest.mark.parametrize("name", list(RECTPACK))
def test_rectpack__same_placements_and_pe_episode_by_episode(name, bench, n):
    b = benchmarks.get(bench)
    policy = policies.get(name)
    differ = []
    for i, items in enumerate(b.sequences(n)):
        ours, env = play(policy, b.width, b.height, items)
        theirs, their_pe = rectpack_online(RECTPACK[name], b.width, b.height, items)
        if ours != theirs or abs(env.pe - their_pe) > 1e-12:
            differ.append((i, items, ours, theirs))
    assert not differ, f"{len(differ)}/{n} episodes differ; first: {differ[0]}"
    if isinstance(policy, StatefulHeuristic):
        assert policy.resyncs == 0  # the state followed the env's grid throughout


@pytest.mark.parametrize("name", list(RECTPACK))
def test_rectpack__same_placements_on_random_bin_shapes(name):
    rng = np.random.default_rng(7)
    gens = [PaperRandom(), GuillotineCut(), StripCut()]
    for t in range(150):
        W, H = (int(v) for v in rng.integers(1, 13, size=2))
        items = gens[t % 3](rng, W, H).items
        ours, _ = play(policies.get(name), W, H, items)
        theirs, _ = rectpack_online(RECTPACK[name], W, H, items)
        assert ours == theirs, (W, H, items)


@pytest.mark.parametrize("name", ["maxrects-bssf", "skyline", "guillotine-bssf-sas"])
def test_rectpack__same_placements_on_40x40_strips(name):
    b = benchmarks.get("strip-40x40")
    for items in b.sequences(40):
        ours, _ = play(policies.get(name), 40, 40, items)
        theirs, _ = rectpack_online(RECTPACK[name], 40, 40, items)
        assert ours == theirs, items


# ---------------------------------------------------------------------------------- shelf
@pytest.mark.parametrize(
    "name,expected",
    [
        ("shelf", ["11224", "11...", "33...", "33...", "33..."]),
        ("shelf-next-fit", ["1122.", "11...", "334..", "33...", "33..."]),
    ],
)
def test_shelf__opens_new_shelf_when_item_too_wide_and_first_fit_goes_back(name, expected):
    # (2,3) does not fit beside 1 and 2: a new shelf opens past the tallest item (row 2).
    # The 1x1 then fits the first shelf: First Fit goes back there, Next Fit stays on shelf 2.
    _, env = play(policies.get(name), 5, 5, [(2, 2), (2, 1), (2, 3), (1, 1)])
    assert drawing(env) == expected


@pytest.mark.parametrize("name", ["shelf", "shelf-next-fit"])
def test_shelf__last_shelf_grows_to_its_tallest_item(name):
    # Shelf 1 starts 1 row tall and grows to 3 with item 2; item 4 opens shelf 2 at row 3.
    _, env = play(policies.get(name), 5, 5, [(2, 1), (2, 3), (1, 2), (5, 2)])
    assert drawing(env) == ["11223", "..223", "..22.", "44444", "44444"]


def test_shelf__closed_shelf_does_not_grow():
    # Item 3 (2 tall) would fit beside item 1 by width, but shelf 1 is 1 tall and not the last.
    _, env = play(policies.get("shelf"), 5, 3, [(3, 1), (3, 2), (2, 2)])
    assert drawing(env) == ["111..", "22233", "22233"]


@pytest.mark.parametrize("name", ["shelf", "shelf-next-fit"])
def test_shelf__skips_when_no_new_shelf_fits_although_the_item_fits_the_grid(name):
    items = [(1, 3), (3, 1), (4, 2), (4, 1), (2, 2)]
    placed, env = play(policies.get(name), 4, 4, items)
    assert placed[2] is None and placed[4] is None  # no rows left for a new shelf
    assert drawing(env) == ["1222", "1...", "1...", "3333"]
    assert G.feasible_map(env.free, 2, 2).any()  # the skipped 2x2 would have fit


@pytest.mark.slow
def test_shelf__calibration_against_the_issue_figures():
    b = benchmarks.get("paper-5x5")
    seqs = b.sequences(1000)
    pe = {}
    for name in ["shelf", "shelf-next-fit", "skyline", "guillotine-bssf-sas", "maxrects-cp"]:
        pe[name] = np.array([play(policies.get(name), 5, 5, s)[1].pe for s in seqs])
    # Issue 3 (Jylanki's C++ and rectpack, rotation off, 5000 sequences): Shelf ~75 %,
    # Shelf Next Fit ~71 %, Skyline ~85 %, best rule ~94 %. 1000 episodes: SE ~0.5 pp.
    assert abs(pe["shelf"].mean() - 0.75) < 0.02
    assert abs(pe["shelf-next-fit"].mean() - 0.71) < 0.02
    assert abs(pe["skyline"].mean() - 0.85) < 0.02
    assert abs(max(pe["guillotine-bssf-sas"].mean(), pe["maxrects-cp"].mean()) - 0.94) < 0.015
    assert pe["shelf-next-fit"].mean() < pe["shelf"].mean()


# ---------------------------------------------------------------------------------- properties
items_strategy = st.integers(1, 7).flatmap(
    lambda W: st.integers(1, 7).flatmap(
        lambda H: st.tuples(
            st.just(W),
            st.just(H),
            st.lists(st.tuples(st.integers(1, W), st.integers(1, H)), min_size=1, max_size=30),
        )
    )
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=items_strategy)
def test_properties__feasible_or_skip_and_skip_only_when_nothing_fits(case):
    W, H, items = case
    for name in HEURISTICS:
        policy = policies.get(name)
        env = DeepPackEnv(W, H)
        obs, info = env.reset(options={"items": items})
        policy.reset()
        done = False
        while not done:
            mask = info["action_mask"]
            a = policy.act(obs, mask)
            assert 0 <= a <= W * H
            if a < W * H:
                assert mask[a] == 1, (name, a)
            elif name in ALWAYS_PLACE:
                assert not mask[:-1].any(), f"{name} skipped an item that fits"
            obs, _, done, _, info = env.step(a)
        assert info["invalid"] == 0
        if isinstance(policy, StatefulHeuristic):
            assert policy.resyncs == 0


def random_grid(rng, W, H):
    """A random grid of a few placed rectangles (what a camera might show)."""
    free = np.ones((H, W), dtype=np.uint8)
    for _ in range(int(rng.integers(0, 6))):
        w, h = int(rng.integers(1, W + 1)), int(rng.integers(1, H + 1))
        r, c = int(rng.integers(0, H - h + 1)), int(rng.integers(0, W - w + 1))
        free[r : r + h, c : c + w] = 0
    return free


@pytest.mark.parametrize("name", HEURISTICS)
def test_properties__feasible_on_grids_the_policy_did_not_make(name):
    rng = np.random.default_rng(3)
    for _ in range(150):
        W, H = (int(v) for v in rng.integers(1, 9, size=2))
        free = random_grid(rng, W, H)
        w, h = int(rng.integers(1, W + 1)), int(rng.integers(1, H + 1))
        obs = np.stack([free, G.item_image(w, h, W, H)])
        mask = ActionCodec(free.shape[1], free.shape[0]).mask(G.feasible_map(free, w, h))
        policy = policies.get(name)
        policy.reset()
        a = policy.act(obs, mask)
        assert a == W * H or mask[a] == 1
        if name in ALWAYS_PLACE:
            assert (a < W * H) == bool(mask[:-1].any())
        assert policy.act(obs, None) == a or name == "random"  # the mask is not needed


@pytest.mark.parametrize(
    "name", ["shelf", "shelf-next-fit", "maxrects-bssf", "maxrects-cp", "guillotine-bssf-sas"]
)
def test_stateful__new_episode_without_reset_plays_as_after_reset(name):
    b = benchmarks.get("paper-5x5")
    first, second = b.sequences(2)
    fresh, _ = play(policies.get(name), 5, 5, second)
    policy = policies.get(name)
    play(policy, 5, 5, first)
    env = DeepPackEnv(5, 5)  # play the second episode without calling policy.reset()
    obs, info = env.reset(options={"items": second})
    out, done, t = [None] * len(second), False, 0
    while not done:
        obs, _, done, _, info = env.step(policy.act(obs, info["action_mask"]))
        if info["placement"]["placed"]:
            out[t] = (info["placement"]["row"], info["placement"]["col"])
        t += 1
    assert out == fresh


def brute_force_maximal_rects(free):
    H, W = free.shape
    rects = [
        (x, y, w, h)
        for y, x in itertools.product(range(H), range(W))
        for h, w in itertools.product(range(1, H - y + 1), range(1, W - x + 1))
        if free[y : y + h, x : x + w].all()
    ]
    s = set(rects)

    def grows(x, y, w, h):
        return any(
            r in s
            for r in [
                (x - 1, y, w + 1, h),
                (x, y - 1, w, h + 1),
                (x, y, w + 1, h),
                (x, y, w, h + 1),
            ]
        )

    return {r for r in rects if not grows(*r)}


def test_maxrects__free_list_from_a_grid_is_every_maximal_free_rectangle():
    rng = np.random.default_rng(5)
    for _ in range(200):
        W, H = (int(v) for v in rng.integers(1, 7, size=2))
        free = (rng.random((H, W)) < rng.uniform(0.3, 1.0)).astype(np.uint8)
        for order in ("rectpack", "jylanki"):
            rects = maximal_free_rects(free, order)
            assert len(rects) == len(set(rects))
            assert set(rects) == brute_force_maximal_rects(free)


def test_guillotine__free_cover_is_disjoint_and_covers_exactly_the_free_cells():
    rng = np.random.default_rng(6)
    for _ in range(200):
        W, H = (int(v) for v in rng.integers(1, 9, size=2))
        free = (rng.random((H, W)) < rng.uniform(0.3, 1.0)).astype(np.uint8)
        count = np.zeros((H, W), dtype=int)
        for x, y, w, h in free_cover(free):
            count[y : y + h, x : x + w] += 1
        assert (count == free).all()


def test_max_contact__fast_scores_equal_contact_map_where_the_item_fits():
    rng = np.random.default_rng(8)
    for _ in range(300):
        W, H = (int(v) for v in rng.integers(1, 9, size=2))
        free = (rng.random((H, W)) < rng.uniform(0.3, 1.0)).astype(np.uint8)
        w, h = int(rng.integers(1, W + 1)), int(rng.integers(1, H + 1))
        fits = G.feasible_map(free, w, h)[: H - h + 1, : W - w + 1]
        ref = G.contact_map(free, w, h)[: H - h + 1, : W - w + 1]
        assert (contact_scores(free, w, h)[fits] == ref[fits]).all()
        # MaxContact's choice: most contact, ties to the lowest action index.
        obs = np.stack([free, G.item_image(w, h, W, H)])
        mask = ActionCodec(free.shape[1], free.shape[0]).mask(G.feasible_map(free, w, h))
        full = np.where(mask[:-1].astype(bool), G.contact_map(free, w, h).ravel(), -1)
        want = int(np.argmax(full)) if mask[:-1].any() else W * H
        assert policies.get("max-contact").act(obs, mask) == want


def _general_read(obs: np.ndarray) -> tuple[int, int] | str:
    """The item as the general rule reads it (rows and columns holding a zero), or "irregular"
    when those do not make a top-left rectangle of zeros."""
    w, h = G.item_from_image(obs[1])
    if w and not (obs[1][:h, :w] == 0).all():
        return "irregular"
    return w, h


@settings(max_examples=300, deadline=None)
@given(
    st.integers(1, 6),
    st.integers(1, 6),
    st.data(),
    st.sampled_from([np.uint8, np.int8, np.float32, bool]),
)
def test_decode__the_fast_reading_of_an_item_equals_the_general_one(W, H, data, dtype):
    # Mostly top-left rectangles, sometimes one cell flipped or a free image: every image the
    # fast path accepts must read as the general rule reads it, and every other must still be
    # refused as irregular.
    w, h = data.draw(st.integers(0, W)), data.draw(st.integers(0, H))
    img = np.ones((H, W), np.uint8)
    img[:h, :w] = 0
    if data.draw(st.booleans()):
        r, c = data.draw(st.integers(0, H - 1)), data.draw(st.integers(0, W - 1))
        img[r, c] ^= 1
    free = np.asarray(data.draw(st.lists(st.integers(0, 1), min_size=W * H, max_size=W * H)))
    obs = np.stack([free.reshape(H, W), img]).astype(dtype)
    expected = _general_read(obs)
    if expected == "irregular":
        with pytest.raises(ValueError, match="not a top-left rectangle"):
            Policy.decode(obs)
    else:
        got_free, gw, gh = Policy.decode(obs)
        assert (gw, gh) == expected
        assert got_free.dtype == np.uint8 and (got_free == obs[0]).all()


@pytest.mark.parametrize(
    ("obs", "message"),
    [
        (np.full((2, 3, 3), 2, np.uint8), "must be 0 or 1, got 2"),
        (np.full((2, 3, 3), -1, np.int8), "must be 0 or 1, got -1"),
        (np.full((2, 3, 3), 0.5, np.float32), "must be 0 or 1, got 0.5"),
    ],
)
def test_decode__a_cell_other_than_0_or_1_is_named_whatever_the_dtype(obs, message):
    with pytest.raises(ValueError, match=message):
        Policy.decode(obs)


@pytest.mark.parametrize(
    "mask",
    [np.array([0, 2] + [1] * 8, np.uint8), np.array([-1] + [1] * 9, np.int8), np.full(10, 0.5)],
)
def test_mask_for__a_mask_value_other_than_0_or_1_is_refused(mask):
    with pytest.raises(ValueError, match="action mask values must be 0 or 1"):
        Policy.mask_for(np.ones((3, 3), np.uint8), 1, 1, mask)
