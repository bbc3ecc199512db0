"""The numpy-batched vector env plays exactly what N separate envs play, step by step."""

import gymnasium as gym
import numpy as np
import pytest

import deeppack  # noqa: F401  (registers the id)
from deeppack.env import DeepPackEnv
from deeppack.vector import DeepPackVectorEnv

CASES = [
    pytest.param("paper-random", 5, 5, "deeppack", {}, id="paper-random-5x5"),
    pytest.param("unit", 3, 3, "deeppack", {}, id="unit-3x3"),
    pytest.param("squares", 4, 4, "deeppack", {}, id="squares-4x4"),
    pytest.param("cut", 6, 4, "deeppack", {}, id="cut-6x4"),
    pytest.param("strip", 10, 10, "deeppack", {}, id="strip-10x10"),
    pytest.param("table1", 5, 5, "area", {"generator": "table1"}, id="table1-5x5-area"),
    pytest.param("paper-random", 8, 5, "area", {}, id="paper-random-8x5-area"),
    pytest.param("cut", 70, 3, "deeppack", {}, id="cut-70x3-wider-than-64"),
]


def _actions(rng, masks):
    """Per bin: mostly a feasible placement, sometimes skip, sometimes any action at all."""
    out = []
    for m in masks:
        u = rng.random()
        if u < 0.15:
            out.append(m.size - 1)
        elif u < 0.3:
            out.append(int(rng.integers(m.size)))
        else:
            out.append(int(rng.choice(np.flatnonzero(m))))
    return np.array(out)


@pytest.mark.parametrize(("generator", "W", "H", "reward", "_"), CASES)
def test_vector_env__matches_separate_envs_step_by_step(generator, W, H, reward, _):
    N, seed = 12, 7
    vec = DeepPackVectorEnv(N, W, H, generator=generator, reward=reward)
    envs = [DeepPackEnv(W, H, generator=generator, reward=reward) for _ in range(N)]
    obs, info = vec.reset(seed=seed)
    singles = [e.reset(seed=seed + i) for i, e in enumerate(envs)]
    auto = np.zeros(N, bool)
    rng = np.random.default_rng(0)
    ended = invalid = 0
    for _step in range(250):
        for i, (o, inf) in enumerate(singles):
            np.testing.assert_array_equal(obs[i], o)
            np.testing.assert_array_equal(info["action_mask"][i], inf["action_mask"])
            assert info["pe"][i] == inf["pe"] and info["items_left"][i] == inf["items_left"]
            assert tuple(info["item"][i]) == inf["item"]
            for k in ("placed", "skipped", "invalid"):
                assert info[k][i] == inf[k]
        actions = _actions(rng, info["action_mask"])
        obs, rew, term, trunc, info = vec.step(actions)
        singles = []
        for i, e in enumerate(envs):
            if auto[i]:
                o, inf = e.reset()
                r, t = 0.0, False
            else:
                o, r, t, _tr, inf = e.step(int(actions[i]))
                invalid += not inf["placement"]["placed"] and actions[i] != W * H
            singles.append((o, inf))
            assert rew[i] == r and term[i] == t and not trunc[i]
            got = {k: int(info["placement"][k][i]) for k in ("row", "col", "width", "height")}
            got["placed"] = bool(info["placement"]["placed"][i])
            assert got == inf["placement"] and info["episode_over"][i] == inf["episode_over"]
            auto[i] = t
            ended += t
    assert ended > 0 and invalid > 0  # autoreset and the infeasible-action rule were exercised


def test_make_vec__vector_entry_point_gives_the_batched_env():
    vec = gym.make_vec(
        "deeppack/DeepPack-v0", num_envs=3, vectorization_mode="vector_entry_point", width=4
    )
    obs, info = vec.reset(seed=0)
    assert isinstance(vec, DeepPackVectorEnv) and obs.shape == (3, 2, 5, 4)
    assert info["action_mask"].shape == (3, 21) and info["action_mask"].dtype == np.int8
    assert vec.action_space.shape == (3,) and obs in vec.observation_space


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": 2, "width": 0}, "width"),
        ({"num_envs": 2, "layout": "side_by_side"}, "stacked"),
        ({"num_envs": 2, "render_mode": "ansi"}, "render"),
    ],
    ids=["no-envs", "zero-width", "layout", "render"],
)
def test_vector_env__bad_arguments_are_one_line_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DeepPackVectorEnv(**kwargs)


@pytest.mark.parametrize(
    "actions", [[0, 26], [0.5, 1.0], [0], [-1, 0]], ids=["too-big", "float", "short", "negative"]
)
def test_vector_env__bad_actions_are_one_line_errors(actions):
    vec = DeepPackVectorEnv(2, 5, 5)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        vec.step(np.array(actions))


def test_env__action_masks_is_the_info_mask_as_bool():
    env = DeepPackEnv(3, 3, generator="cut")
    _, info = env.reset(seed=0)
    m = env.action_masks()
    assert m.dtype == bool and (m == info["action_mask"].astype(bool)).all()
    vec = DeepPackVectorEnv(2, 3, 3, generator="cut")
    _, vinfo = vec.reset(seed=0)
    assert (vec.action_masks() == vinfo["action_mask"]).all()


@pytest.mark.parametrize("W, H", [(1, 1), (1, 7), (7, 1), (5, 5), (10, 10), (13, 6), (64, 3)])
def test_vector_masks__bit_rows_equal_the_summed_area_tables(W, H):
    """The bit-row fast path (bins up to 64 wide) gives the summed-area tables' masks, on random
    grids and items, including no item (0, 0) and items that reach past the edge."""
    rng = np.random.default_rng(W * 100 + H)
    env = DeepPackVectorEnv(64, W, H)
    for _ in range(5):
        env._free[:] = rng.random((64, H, W)) < rng.uniform(0.3, 1.0)
        w = rng.integers(0, W + 1, 64)
        h = np.where(w == 0, 0, rng.integers(1, H + 1, 64))
        np.testing.assert_array_equal(env._masks_bits(w, h), env._masks_table(w, h))


@pytest.mark.parametrize("W, H", [(1, 1), (1, 7), (5, 5), (8, 8), (10, 10), (13, 6), (12, 13)])
def test_vector_masks__footprint_words_equal_the_summed_area_tables(W, H):
    """The footprint-table fast path (bins up to 160 cells, the grid in a few uint64 words) gives
    the summed-area tables' masks, including an 8x8 bin whose grid fills a word exactly, and
    its cover table marks exactly the cells the rule covers."""
    rng = np.random.default_rng(W * 100 + H)
    env = DeepPackVectorEnv(64, W, H)
    assert env._footprints is not None
    for _ in range(5):
        env._free[:] = rng.random((64, H, W)) < rng.uniform(0.0, 1.0)
        env._free[0] = 1  # an empty bin: only the bin's edge can refuse a placement
        w = rng.integers(0, W + 1, 64)
        h = np.where(w == 0, 0, rng.integers(1, H + 1, 64))
        np.testing.assert_array_equal(env._masks_footprints(w, h), env._masks_table(w, h))
    rr, cc = np.mgrid[0:H, 0:W]
    for w, h, r, c in [(1, 1, 0, 0), (W, H, 0, 0), (1, H, 0, W - 1), (max(1, W // 2), 1, H - 1, 0)]:
        want = (rr >= r) & (rr < r + h) & (cc >= c) & (cc < c + w)
        np.testing.assert_array_equal(env._cover[w, h, r * W + c].reshape(H, W), want)
