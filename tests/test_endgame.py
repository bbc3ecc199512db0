"""The exact Bayes endgame of small bins (deeppack.solvers.endgame): the generators' multiset
distributions, the posterior, the expectimax value against a plain recursion, and the agent that
uses it (deeppack.load's endgame option)."""

import copy
import itertools
import math
from collections import Counter

import numpy as np
import pytest

import deeppack
from deeppack import generators as Gn
from deeppack import grid as G
from deeppack.env import DeepPackEnv
from deeppack.evaluate import run_episode
from deeppack.solvers import endgame as E


def _drawn(gen, W, H, n, seed):
    return Counter(
        tuple(
            sorted(
                tuple(map(int, it))
                for it in gen.generate(np.random.default_rng(seed + i), W, H).items
            )
        )
        for i in range(n)
    )


@pytest.mark.parametrize(
    ("dist", "gen", "size"),
    [
        (lambda: E.cut_multisets(5, 5), Gn.GuillotineCut(), (5, 5)),
        (lambda: E.cut_multisets(5, 4), Gn.GuillotineCut(), (5, 4)),
        (lambda: E.tiling_multisets(5, 5), Gn.Squares(), (5, 5)),
    ],
)
def test_multisets__are_the_generators_own_distribution(dist, gen, size):
    d, n = dist(), 4000
    assert math.isclose(sum(d.values()), 1.0)
    drawn = _drawn(gen, *size, n, 424_000)
    assert set(drawn) <= set(d), "the generator drew a multiset the distribution lacks"
    for m, p in sorted(d.items(), key=lambda kv: -kv[1])[:5]:  # within 4 standard errors
        assert abs(drawn[m] / n - p) < 4 * math.sqrt(p * (1 - p) / n) + 1e-9, m


def test_cut_multisets__count_on_5x5():
    assert len(E.cut_multisets(5, 5)) == 123
    assert len(E.tiling_multisets(5, 5)) == 9


def test_posterior__the_first_items_as_the_generator_draws_them():
    eg = E.Endgame(4, 4, families=("cut",))
    first = dict(eg._next(eg.start()))
    n = 6000
    got = Counter()
    for i in range(n):
        got[
            tuple(
                map(
                    int,
                    Gn.GuillotineCut().generate(np.random.default_rng(5_000 + i), 4, 4).items[0],
                )
            )
        ] += 1
    assert math.isclose(sum(first.values()), 1.0)
    for i, p in first.items():
        assert abs(got[eg.types[i]] / n - p) < 4 * math.sqrt(p * (1 - p) / n) + 1e-9


def test_posterior__an_item_no_multiset_holds_ends_the_endgame():
    eg = E.Endgame(5, 5)
    seen = eg.see(eg.start(), (3, 3))
    assert seen is not None
    assert eg.see(seen, (4, 1)) is None  # no cut piece of 5x5 is 4 long
    assert eg.see(eg.see(seen, (3, 3)), (3, 3)) is None  # 27 cells: more than the bin
    assert eg.see(None, (1, 1)) is None


def _plain_value(eg, occ, seen):
    """The endgame's value by plain recursion: no memo, no symmetry, the same posterior and
    the same placements."""
    total = 0.0
    for i, q in eg._next(seen):
        nxt = seen[:i] + (seen[i] + 1,) + seen[i + 1 :]
        best = _plain_value(eg, occ, nxt)
        for pm, _, wall_x, beside_x, wall_y, beside_y in eg._placements[i]:
            if not occ & pm and (wall_x or occ & beside_x) and (wall_y or occ & beside_y):
                best = max(best, eg._area[i] + _plain_value(eg, occ | pm, nxt))
        total += q * best
    return total


def test_value__equals_a_plain_recursion_on_every_turned_and_mirrored_grid():
    eg = E.Endgame(4, 4)
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(200):
        items = Gn.GuillotineCut().generate(rng, 4, 4).items
        seen = eg.start()
        for it in items[: max(1, len(items) - 3)]:
            seen = eg.see(seen, it)
        if seen is None or eg._most_left(seen) > 3:
            continue
        occ = int(rng.integers(0, 1 << 16)) & int(rng.integers(0, 1 << 16))  # sparse grids
        assert math.isclose(eg._value(occ, seen), _plain_value(eg, occ, seen), abs_tol=1e-9)
        checked += 1
        if checked >= 25:
            break
    assert checked >= 10


def test_value__a_perfectly_tiled_bin_has_nothing_left_and_the_last_piece_is_placed():
    eg = E.Endgame(3, 3)  # a 3x3 cut (pieces at most 2x2) is one multiset
    (m,) = E.cut_multisets(3, 3)
    seen = eg.start()
    for it in m:
        seen = eg.see(seen, it)
    assert eg._value((1 << 9) - 1, seen) == 0.0
    # every order of the 3x3 cut, played by the endgame alone from the first item, packs it
    for order in set(itertools.permutations(m)):
        actions, free = _play(eg, order)
        assert 9 not in actions and not free.any()


def _first_fit(free, w, h):
    """The first top-left (row-major) where the item fits, else skip."""
    spots = np.flatnonzero(G.feasible_map(free, w, h))
    return int(spots[0]) if spots.size else free.size


def _play(eg, items):
    """The endgame's actions over ``items``, first fit where it leaves the decision."""
    W, H = eg.width, eg.height
    free = np.ones((H, W), dtype=np.uint8)
    seen, actions = eg.start(), []
    for w, h in items:
        seen = eg.see(seen, (w, h))
        a = None if seen is None else eg.act(free, (w, h), seen)
        a = _first_fit(free, w, h) if a is None else a
        actions.append(a)
        if a != W * H:
            r, c = divmod(a, W)
            free[r : r + h, c : c + w] = 0
    return actions, free


def test_decisions__do_not_depend_on_the_memo():
    for seed in range(3):
        items = Gn.GuillotineCut().generate(np.random.default_rng(11 + seed), 5, 5).items
        full, _ = _play(E.Endgame(5, 5), items)
        tiny, _ = _play(E.Endgame(5, 5, memo_limit=50), items)  # cleared again and again
        assert full == tiny


def test_agent__endgame_on_by_default_in_small_bins_and_off_when_asked():
    assert deeppack.load("5x5").endgame_depth == E.DEFAULT_DEPTH
    assert deeppack.load("4x4").endgame_depth == E.DEFAULT_DEPTH
    assert deeppack.load("5x5", endgame=0).endgame_depth == 0
    assert deeppack.load("5x5", endgame=5).endgame_depth == 5
    assert deeppack.policies.get("agent:5x5#endgame=0").endgame_depth == 0
    ten = deeppack.load("10x10")
    assert ten.endgame_depth == E.DEFAULT_DEPTH  # asked only in bins of at most 25 cells
    assert (
        ten._endgame_act(np.ones((10, 10), np.uint8), deeppack.types.Item(1, 1), True, None) is None
    )


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"endgame": -1}, "endgame must be an integer in 0 .. 5"),
        ({"endgame": True}, "endgame must be an integer in 0 .. 5"),
        ({"endgame": "deep"}, "endgame must be an integer in 0 .. 5"),
        ({"endgame": 6}, "endgame must be an integer in 0 .. 5"),
        ({"endgame": 10**9}, "endgame must be an integer in 0 .. 5"),
    ],
)
def test_agent__bad_endgame_option_is_one_line(kwargs, message):
    with pytest.raises(ValueError, match=message):
        deeppack.load("5x5", **kwargs)


def test_agent__endgame_in_a_large_bin_or_a_dqn_is_refused():
    with pytest.raises(ValueError, match="at most 25 cells"):
        deeppack.load("10x10", endgame=3)
    pytest.importorskip("torch")
    with pytest.raises(ValueError, match="endgame are a strong agent's options"):
        deeppack.load("paper-5x5", endgame=3)


def _cuts(n, seed):
    return [
        Gn.GuillotineCut().generate(np.random.default_rng(seed + i), 5, 5).items for i in range(n)
    ]


def test_agent__endgame_packs_cuts_the_model_leaves_holes_in():
    """On 40 held-out 5x5 cuts the endgame never does worse than the model alone at the end of
    an episode it decides, and it mends at least one (seeds chosen before looking)."""
    on, off = deeppack.load("5x5"), deeppack.load("5x5", endgame=0)
    env = DeepPackEnv(5, 5)
    better = worse = 0
    for items in _cuts(40, 8_400_000):
        a, _ = run_episode(env, on, items)
        b, _ = run_episode(env, off, items)
        assert a.invalid == 0
        better += a.pe > b.pe + 1e-9
        worse += a.pe < b.pe - 1e-9
    assert better >= 1
    assert better > worse


def test_agent__a_copy_keeps_its_own_episode_counts():
    from deeppack.policies.base import episode_copy

    p = deeppack.load("5x5")
    env = DeepPackEnv(5, 5)
    items = _cuts(1, 8_400_100)[0]
    first, _ = run_episode(env, p, items)
    q = episode_copy(p)
    obs, info = env.reset(options={"items": list(items)})
    q.reset()
    q.act(obs, info["action_mask"])
    assert q._endgame_seen != p._endgame_seen
    again, _ = run_episode(env, p, items)
    assert again.pe == first.pe


def test_agent__never_takes_an_action_the_callers_mask_forbids():
    """Where the endgame would decide, a mask that forbids its action hands the item to the
    model, which keeps to the mask."""
    from deeppack.types import Item

    items = _cuts(1, 8_400_200)[0]
    p = deeppack.load("5x5")
    env = DeepPackEnv(5, 5)
    obs, info = env.reset(options={"items": list(items)})
    p.reset()
    for it in items:
        mask = info["action_mask"]
        probe = copy.copy(p)  # what the endgame alone says, from the same counts
        free = obs[0].astype(np.uint8)
        chosen = probe._endgame_act(free, Item(*it), True, None)
        if chosen is not None and chosen != 25:
            forbid = mask.copy()
            forbid[chosen] = False
            q = copy.copy(p)
            assert q._endgame_act(free, Item(*it), True, forbid) is None
            assert forbid[q.act(obs, forbid)]
            return
        obs, _, done, _, info = env.step(p.act(obs, mask))
        if done:
            break
    pytest.fail("the endgame decided no item of this cut")


def test_tiling_gate__max_contact_decides_square_tilings_until_the_endgame():
    """The 5x5 model's meta.tiling: while the posterior puts more than 0.8 on a tiling (and
    the endgame is not deciding), every decision is max contact's."""
    p = deeppack.load("5x5")
    assert p.tiling_share == 0.8 and p.tiling_fallback.name == "max-contact"
    mc = deeppack.policies.get("max-contact")
    env = DeepPackEnv(5, 5)
    gated = 0
    for seed in range(5):
        items = Gn.Squares().generate(np.random.default_rng(9_300_000 + seed), 5, 5).items
        obs, info = env.reset(options={"items": list(items)})
        p.reset()
        done = False
        while not done:
            want = int(mc.act(obs, info["action_mask"]))
            a = int(p.act(obs, info["action_mask"]))
            if p.looks_tiled and p._endgame_seen is not None:
                eg = E.shared(5, 5, p.endgame_depth)
                if eg._most_left(p._endgame_seen) > p.endgame_depth:
                    assert a == want
                    gated += 1
            obs, _, done, _, info = env.step(a)
    assert gated >= 10


def test_tiling_gate__stays_shut_on_a_cut_and_without_the_endgame():
    p = deeppack.load("5x5")
    env = DeepPackEnv(5, 5)
    items = [(2, 3), (3, 2)] + [(1, 1)] * 3  # a 2x3 first: no tiling has one
    obs, info = env.reset(options={"items": items})
    p.reset()
    p.act(obs, info["action_mask"])
    assert not p.looks_tiled
    off = deeppack.load("5x5", endgame=0)
    obs, info = env.reset(options={"items": [(1, 1)] * 25})
    off.reset()
    off.act(obs, info["action_mask"])
    assert not off.looks_tiled
    assert deeppack.load("4x4").tiling_fallback is None  # the 4x4 model packs tilings itself


@pytest.mark.parametrize("share", [0, 1, 1.5, True, "0.8", None])
def test_tiling_gate__a_bad_share_in_the_model_file_is_one_line(tmp_path, share):
    import json
    import shutil

    import deeppack.agents as agents

    for suffix in (".json", ".safetensors"):
        shutil.copy(agents.MODELS_DIR / f"5x5{suffix}", tmp_path / f"m{suffix}")
    doc = json.loads((tmp_path / "m.json").read_text())
    doc["meta"]["tiling"]["share"] = share
    (tmp_path / "m.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="meta.tiling.share must be a number between 0 and 1"):
        deeppack.load(str(tmp_path / "m.json"))
