"""The Deep-Pack reward against the paper's worked examples, and the area reward."""

import gymnasium as gym
import numpy as np
import pytest

import deeppack  # noqa: F401  (registers the env id)
from deeppack import grid as G
from deeppack.grid import Cluster
from deeppack.rewards import AreaReward, DeepPackReward, Placement

# A 6 x 4 bin (W = 6, H = 4) built for the paper's Fig. 3: a 2 x 1 item placed at action 'b'
# (top-left (0, 0)) completes a cluster of 7 cells in a 2 x 4 bounding box (compactness 0.875).
FIG3_ITEMS = [(2, 1), (3, 1), (2, 1), (1, 1)]  # the last (1 x 1) is unused filler
FIG3_SETUP = [(0, 2), (1, 0)]  # top-left of the first two items: cells (0,2),(0,3),(1,0..2)


def fig3_env():
    env = gym.make("deeppack/DeepPack-v0", width=6, height=4, generator="unit")
    env.reset(seed=0, options={"items": FIG3_ITEMS})
    for r, c in FIG3_SETUP:
        env.step(r * 6 + c)
    return env


def test_deeppack_reward__fig3_action_b_cluster_7_compactness_0875():
    env = fig3_env()
    _, reward, terminated, _, info = env.step(0)  # action 'b': top-left (0, 0)
    assert not terminated
    free = env.unwrapped.free
    cluster = G.cluster_at(free, 0, 0)
    assert (cluster.size, cluster.compactness) == (7, 0.875)
    assert reward == pytest.approx(0.6125)  # the paper's printed R(s, b), scale 0.1
    assert info["placement"] == {"placed": True, "row": 0, "col": 0, "width": 2, "height": 1}


def test_deeppack_reward__fig3_action_c_value_for_cluster_5_compactness_05():
    # Fig. 3 prints R(s, c) = 0.25 for a cluster of 5 with compactness 5 / 10. Five 4-connected
    # cells cannot span a 2 x 5 box (that takes at least 6), so no grid reproduces 'c' under the
    # paper's own 4-connectivity; we pin the reward's arithmetic on that cluster instead.
    assert Cluster(size=5, bbox_area=10).compactness == 0.5
    r = DeepPackReward()
    assert r.cluster_scale * 5 * Cluster(5, 10).compactness == pytest.approx(0.25)


def test_deeppack_reward__same_size_zigzag_cluster_scores_below_compact_one():
    env = fig3_env()
    _, r_compact, *_ = env.step(0)
    env2 = fig3_env()
    _, r_zigzag, *_ = env2.step(2 * 6 + 2)  # (2, 2): hangs below the cluster, a zigzag
    cluster = G.cluster_at(env2.unwrapped.free, 2, 2)
    assert (cluster.size, cluster.bbox_area) == (7, 12)
    assert r_zigzag == pytest.approx(0.1 * 7 * 7 / 12)
    assert r_zigzag < r_compact


def test_deeppack_reward__cluster_scale_is_a_parameter():
    free = np.array([[0, 0, 1]], dtype=np.uint8)
    p = Placement(0, 0, 1, 1)
    assert DeepPackReward(cluster_scale=1.0).step(free, p, False) == 2.0
    assert DeepPackReward().step(free, p, False) == pytest.approx(0.2)


def test_deeppack_reward__infeasible_penalty_and_skip():
    env = gym.make("deeppack/DeepPack-v0", width=3, height=3, generator="unit")
    env.reset(seed=0, options={"items": [(2, 2), (2, 2), (1, 1)]})
    env.step(0)
    before = env.unwrapped.free
    _, r, _, _, info = env.step(1)  # overlaps the first item
    assert r == -5.0
    assert (env.unwrapped.free == before).all()
    assert info["invalid"] == 1 and not info["placement"]["placed"]
    _, r, terminated, _, _ = env.step(9)  # skip the 1 x 1, last item: terminal bonus only
    assert terminated
    assert r == pytest.approx(2.0 * 4 / 9)


def test_deeppack_reward__terminal_bonus_added_to_last_step():
    env = gym.make("deeppack/DeepPack-v0", width=2, height=1, generator="unit")
    env.reset(seed=0, options={"items": [(1, 1), (1, 1)]})
    _, r1, t1, _, _ = env.step(0)
    _, r2, t2, _, _ = env.step(1)
    assert not t1 and t2
    assert r1 == pytest.approx(0.1 * 1 * 1.0)
    assert r2 == pytest.approx(0.1 * 2 * 1.0 + 2.0 * 1.0)


def test_area_reward__sums_to_pe_and_is_pluggable():
    env = gym.make("deeppack/DeepPack-v0", width=4, height=4, generator="cut", reward="area")
    obs, info = env.reset(seed=3)
    total, done = 0.0, False
    while not done:
        a = int(np.flatnonzero(info["action_mask"])[0])
        obs, r, done, _, info = env.step(a)
        total += r
    assert total == pytest.approx(info["pe"])
    assert isinstance(env.unwrapped.reward_fn, AreaReward)
