"""The Gymnasium environment: API, conventions, invalid-action rule, determinism, properties."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

import deeppack
from deeppack import grid as G
from deeppack.env import NO_PLACEMENT, DeepPackEnv, SideBySide
from deeppack.generators import GuillotineCut
from deeppack.types import ActionCodec

SHIPPED_CONFIGS = [
    dict(width=3, height=3, generator="paper-random"),
    dict(width=4, height=4, generator="cut"),
    dict(width=5, height=5, generator="cut"),
    dict(width=5, height=5, generator="unit"),
    dict(width=5, height=5, generator="squares"),
    dict(width=5, height=5, generator="table1"),
    dict(width=10, height=10, generator="strip"),
    dict(width=8, height=5, generator="cut"),
    dict(width=5, height=5, generator="cut", reward="area"),
    dict(width=5, height=5, generator="cut", layout="side_by_side"),
]


@pytest.mark.parametrize("kwargs", SHIPPED_CONFIGS, ids=lambda k: "-".join(map(str, k.values())))
def test_env__passes_gymnasium_check_env(kwargs):
    env = gym.make(deeppack.ENV_ID, **kwargs).unwrapped
    check_env(env, skip_render_check=True)


def test_env__registered_id_and_spaces():
    env = gym.make("deeppack/DeepPack-v0", width=6, height=4)
    assert env.action_space.n == 6 * 4 + 1
    obs, info = env.reset(seed=0)
    assert obs.shape == (2, 4, 6) and obs.dtype == np.uint8
    assert info["action_mask"].dtype == np.int8 and info["action_mask"].shape == (25,)
    assert set(info) >= {"pe", "placed", "skipped", "invalid", "action_mask", "item"}


def test_env__observation_follows_fig1_and_action_is_row_major():
    env = DeepPackEnv(width=4, height=3)
    obs, _ = env.reset(seed=0, options={"items": [(2, 1), (1, 1)]})
    assert obs[0].all()  # empty bin: all free (1)
    assert obs[1].tolist() == [[0, 0, 1, 1], [1, 1, 1, 1], [1, 1, 1, 1]]
    obs, _, _, _, info = env.step(1 * 4 + 2)  # top-left at row 1, column 2
    assert obs[0].tolist() == [[1, 1, 1, 1], [1, 1, 0, 0], [1, 1, 1, 1]]
    assert info["placement"] == {"placed": True, "row": 1, "col": 2, "width": 2, "height": 1}


def test_env__infeasible_action_keeps_grid_discards_item_and_continues():
    env = DeepPackEnv(width=3, height=3)
    env.reset(seed=0, options={"items": [(3, 1), (1, 1), (1, 1)]})
    _, r, terminated, truncated, info = env.step(2)  # 3-wide item at column 2: outside
    assert (r, terminated, truncated) == (-5.0, False, False)
    assert env.free.all() and info["invalid"] == 1 and info["placed"] == 0
    assert info["item"] == (1, 1) and info["items_left"] == 2


def test_env__terminates_when_bin_full_even_with_items_left():
    env = DeepPackEnv(width=2, height=2)
    env.reset(seed=0, options={"items": [(2, 2), (1, 1), (1, 1)]})
    _, _, terminated, truncated, info = env.step(0)
    assert terminated and not truncated
    assert info["pe"] == 1.0 and info["items_left"] == 0
    assert info["action_mask"].tolist() == [0, 0, 0, 0, 1]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(4)


def test_env__skip_counts_and_terminates_after_last_item():
    env = DeepPackEnv(width=2, height=2)
    env.reset(seed=0, options={"items": [(1, 1)]})
    _, r, terminated, _, info = env.step(4)
    assert terminated and info["skipped"] == 1 and r == 0.0


@pytest.mark.parametrize("bad", [(0, 1), (3, 1), (1, 5), (1.0, 1)], ids=str)
def test_env__bad_item_raises_value_error_naming_it(bad):
    env = DeepPackEnv(width=2, height=4)
    with pytest.raises(ValueError, match=r"item"):
        env.reset(options={"items": [(1, 1), bad]})


def test_env__bad_action_and_bad_size_raise_clear_errors():
    env = DeepPackEnv(width=2, height=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="outside Discrete"):
        env.step(5)
    with pytest.raises(ValueError, match="width"):
        DeepPackEnv(width=0, height=2)
    with pytest.raises(ValueError, match="unknown generator"):
        DeepPackEnv(generator="nope")


def rollout(env, seed, steps=200):
    rng = np.random.default_rng(123)
    obs, info = env.reset(seed=seed)
    trace = [obs.copy()]
    for _ in range(steps):
        a = int(rng.choice(np.flatnonzero(info["action_mask"])))
        obs, r, term, trunc, info = env.step(a)
        trace.append((obs.copy(), r, term, info["pe"]))
        if term:
            obs, info = env.reset()
            trace.append(obs.copy())
    return trace


@pytest.mark.parametrize("gen", ["paper-random", "cut", "strip", "squares"])
def test_env__same_seed_gives_identical_rollouts(gen):
    a = rollout(gym.make(deeppack.ENV_ID, width=10, height=10, generator=gen), seed=7)
    b = rollout(gym.make(deeppack.ENV_ID, width=10, height=10, generator=gen), seed=7)
    for x, y in zip(a, b, strict=True):
        if isinstance(x, tuple):
            assert (x[0] == y[0]).all() and x[1:] == y[1:]
        else:
            assert (x == y).all()


def test_env__guillotine_solution_replays_to_full_bin():
    gen = GuillotineCut()
    env = DeepPackEnv(width=7, height=5, generator=gen)
    for seed in range(20):
        env.reset(seed=seed)
        solution = gen.solution()
        assert solution is not None
        for r, c in solution:
            _, _, terminated, _, info = env.step(r * 7 + c)
        assert terminated and info["pe"] == 1.0 and info["invalid"] == 0


def test_env__side_by_side_layout_matches_wrapper_and_paper_concat():
    stacked = DeepPackEnv(width=4, height=3)
    side = DeepPackEnv(width=4, height=3, layout="side_by_side")
    wrapped = SideBySide(DeepPackEnv(width=4, height=3))
    o1, _ = stacked.reset(seed=1)
    o2, _ = side.reset(seed=1)
    o3, _ = wrapped.reset(seed=1)
    assert o2.shape == (1, 3, 8)
    assert (o2[0] == np.concatenate([o1[0], o1[1]], axis=1)).all()
    assert (o2 == o3).all()


def test_env__render_modes_need_no_display():
    env = DeepPackEnv(width=5, height=4, generator="cut", render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    txt = DeepPackEnv(width=5, height=4, render_mode="ansi")
    txt.reset(seed=0, options={"items": [(2, 1)]})
    txt.step(0)
    out = txt.render()
    assert out.splitlines()[1] == "A A . . ."


@settings(max_examples=60, deadline=None)
@given(
    W=st.integers(1, 6),
    H=st.integers(1, 6),
    seed=st.integers(0, 10_000),
    actions=st.lists(st.integers(0, 10_000), min_size=1, max_size=40),
)
def test_env__properties_under_random_actions(W, H, seed, actions):
    """The mask allows exactly the placements that succeed; area bookkeeping is exact."""
    env = DeepPackEnv(width=W, height=H, generator="paper-random")
    _, info = env.reset(seed=seed)
    placed_area = 0
    ids_seen = np.zeros((H, W), dtype=int)
    for raw in actions:
        a = raw % (W * H + 1)
        mask = info["action_mask"]
        before = env.free
        _, _, term, trunc, info = env.step(a)
        assert not trunc
        if a == W * H:
            assert info["placement"] == NO_PLACEMENT
        elif mask[a]:
            p = info["placement"]
            assert p["placed"] and (p["row"], p["col"]) == divmod(a, W)
            placed_area += p["width"] * p["height"]
            assert before[p["row"] : p["row"] + p["height"], p["col"] : p["col"] + p["width"]].all()
            ids_seen[p["row"] : p["row"] + p["height"], p["col"] : p["col"] + p["width"]] += 1
        else:
            assert info["placement"] == NO_PLACEMENT and (env.free == before).all()
        assert ids_seen.max() <= 1  # no cell covered twice
        assert (ids_seen == 1).sum() == W * H - env.free.sum() == placed_area
        assert 0.0 <= info["pe"] <= 1.0
        assert info["pe"] == pytest.approx(placed_area / (W * H))
        if term:
            break
        item = info["item"]
        expected = ActionCodec(env.width, env.height).mask(G.feasible_map(env.free, *item))
        assert (info["action_mask"] == expected).all()


# ---------------------------------------------------------------- vector envs and bad input
def _first_fit(info: dict, i: int) -> int:
    """The first feasible placement of env ``i`` (skip when none)."""
    return int(np.flatnonzero(info["action_mask"][i])[0])


@pytest.mark.parametrize("mode", ["sync", "async"])
@pytest.mark.parametrize("order", ["skip-then-place", "place-then-skip"])
def test_env__make_vec_stacks_info_with_mixed_skip_and_place(mode, order):
    W = H = 5
    envs = gym.make_vec(
        "deeppack/DeepPack-v0", num_envs=2, vectorization_mode=mode, generator="cut"
    )
    try:
        obs, info = envs.reset(seed=0)
        assert info["placement"]["placed"].dtype == bool
        assert not info["placement"]["placed"].any()
        resetting = np.zeros(2, bool)  # next-step autoreset: this step only resets
        for t in range(12):
            place = [_first_fit(info, 0), _first_fit(info, 1)]
            skip_first = (order == "skip-then-place") == (t % 2 == 0)
            actions = np.array([W * H, place[1]] if skip_first else [place[0], W * H])
            obs, _, term, _, info = envs.step(actions)
            p = info["placement"]
            for key in ("row", "col", "width", "height"):
                assert p[key].shape == (2,) and p[key].dtype.kind == "i", key
            assert p["placed"].shape == (2,) and p["placed"].dtype == bool
            assert info["action_mask"].shape == (2, W * H + 1)
            assert info["action_mask"].dtype == np.int8
            assert info["item"].shape == (2,)
            for i in range(2):
                if actions[i] == W * H or resetting[i]:
                    assert not p["placed"][i] and p["row"][i] == -1
                else:
                    assert p["placed"][i] and p["row"][i] * W + p["col"][i] == actions[i]
            resetting = term.copy()
    finally:
        envs.close()


def test_env__info_keys_and_types_same_on_reset_and_step():
    env = DeepPackEnv(3, 3, generator="cut")
    _, info0 = env.reset(seed=1)
    _, _, _, _, info1 = env.step(env.skip_action)
    assert info0.keys() == info1.keys()
    for key in info0:
        assert type(info0[key]) is type(info1[key]), key
    assert info0["placement"] == NO_PLACEMENT and info1["placement"] == NO_PLACEMENT
    while not info1["episode_over"]:
        _, _, _, _, info1 = env.step(env.skip_action)
    assert info1["item"] == (0, 0) and type(info1["item"]) is tuple


@pytest.mark.parametrize(
    "action",
    [2.7, -0.5, 2.0, "3", True, False, np.bool_(True), None, [1], np.float64(1.0)],
    ids=["2.7", "-0.5", "2.0", "str-3", "True", "False", "np-bool", "None", "list", "np-float"],
)
def test_env__non_integer_action_refused_state_unchanged(action):
    env = DeepPackEnv(3, 3, generator="unit")
    env.reset(seed=0)
    before = env.state
    with pytest.raises(ValueError, match="not an integer"):
        env.step(action)
    assert env.state is before


@pytest.mark.parametrize(
    "action", [np.int64(2), np.int8(2), np.array(2), 2], ids=["int64", "int8", "0d-array", "int"]
)
def test_env__integer_actions_accepted(action):
    env = DeepPackEnv(3, 3, generator="unit")
    env.reset(seed=0)
    _, _, _, _, info = env.step(action)
    assert info["placement"]["placed"] and info["placement"]["col"] == 2


def test_env__empty_items_episode_is_over_at_once():
    env = DeepPackEnv(3, 3)
    obs, info = env.reset(options={"items": []})
    assert info["episode_over"] and info["items_left"] == 0 and info["item"] == (0, 0)
    assert info["action_mask"].tolist() == [0] * 9 + [1]
    assert (obs[1] == 1).all() and env.current_item is None
    with pytest.raises(RuntimeError, match="episode ended"):
        env.step(9)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"width": 10_000, "height": 10_000},
        {"width": 2000, "height": 1},
        {"width": 300, "height": 300},
        {"width": 0, "height": 5},
        {"width": 5.0, "height": 5},
        {"width": True, "height": 5},
    ],
    ids=["10000x10000", "side-2000", "cells-90000", "zero", "float", "bool"],
)
def test_env__bad_bin_size_refused_before_allocating(kwargs):
    with pytest.raises(ValueError, match="bin"):
        gym.make("deeppack/DeepPack-v0", **kwargs)


@pytest.mark.parametrize("items", ["22", 5, [(1, 1)] * 200_001], ids=["string", "int", "too-many"])
def test_env__bad_items_option_refused(items):
    env = DeepPackEnv(3, 3)
    with pytest.raises(ValueError, match="items"):
        env.reset(options={"items": items})
