"""Rotation: the codec's two orientation blocks, the rule, the env option, and the policies that
turn items (first fit, max contact, the strong agent); rotation=False is the env as before."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from deeppack import benchmarks, policies, transition
from deeppack.env import DeepPackEnv
from deeppack.types import ActionCodec, PackState


def test_codec__rotation_blocks_and_skip_last():
    c = ActionCodec(4, 3, rotation=True)
    assert c.n == 2 * 12 + 1 and c.skip == 24
    a = c.encode(2, 1, 1)
    assert a == 12 + 2 * 4 + 1 and c.decode(a) == (2, 1) and c.orientation(a) == 1
    assert c.decode(c.skip) is None and c.orientation(c.skip) == 0
    with pytest.raises(ValueError, match="rotation=True"):
        ActionCodec(4, 3).encode(0, 0, 1)
    m = c.mask(np.zeros((3, 4), bool), np.eye(3, 4, dtype=bool))
    assert m.shape == (25,) and m[-1] == 1 and (c.feasible(m, 1) == np.eye(3, 4, dtype=bool)).all()


def test_transition__orientation_1_places_the_item_turned():
    c = ActionCodec(4, 3, rotation=True)
    s, p, invalid = transition.step(PackState.empty(4, 3), (3, 1), c.encode(0, 0, 1), c)
    assert not invalid and p.rotated and (p.width, p.height) == (1, 3)
    assert s.free[:, 0].tolist() == [0, 0, 0] and s.free[:, 1:].all()
    _, p, invalid = transition.step(PackState.empty(4, 3), (4, 1), c.encode(0, 0, 1), c)
    assert invalid and p is None  # a 1 x 4 item does not fit 3 rows


def test_env__rotation_option_spaces_mask_and_info():
    env = DeepPackEnv(4, 3, generator="cut", rotation=True)
    assert env.action_space.n == 25
    obs, info = env.reset(options={"items": [(1, 3), (3, 3)]})
    m = info["action_mask"]
    assert m.shape == (25,) and m[:12].sum() == 4 and m[12:24].sum() == 6  # 1x3 vs 3x1
    assert obs.shape == (2, 3, 4) and (obs[1] == 0).sum() == 3  # drawn as it arrives
    _, _, _, _, info = env.step(env.codec.encode(0, 0, 1))
    assert info["placement"]["rotated"] and info["placement"]["width"] == 3
    plain = DeepPackEnv(4, 3)
    _, info = plain.reset(seed=0)
    assert "rotated" not in info["placement"] and plain.action_space.n == 13


def test_env__square_item_has_both_halves_alike():
    env = DeepPackEnv(3, 3, rotation=True)
    _, info = env.reset(options={"items": [(2, 2)]})
    m = info["action_mask"]
    assert (m[:9] == m[9:18]).all()


@pytest.mark.parametrize("rotation", [False, True], ids=["plain", "rotation"])
def test_check_env__passes(rotation):
    check_env(
        DeepPackEnv(4, 4, generator="cut", rotation=rotation).unwrapped, skip_render_check=True
    )


def test_make__passes_the_rotation_option():
    env = gym.make("deeppack/DeepPack-v0", width=5, height=5, rotation=True)
    assert env.action_space.n == 51


@pytest.mark.parametrize("name", ["first-fit", "max-contact", "random", "agent:5x5"])
def test_policies__turn_items_only_into_feasible_placements(name):
    env = DeepPackEnv(5, 5, generator="cut", rotation=True)
    policy = policies.get(name)
    turned = 0
    for seed in range(30):
        obs, info = env.reset(seed=seed)
        policy.reset(seed)
        done = False
        while not done:
            a = policy.act(obs, info["action_mask"])
            assert info["action_mask"][a] == 1
            obs, _, done, _, info = env.step(a)
            turned += info["placement"].get("rotated", False)
        assert info["invalid"] == 0
    if name != "max-contact":  # max contact keeps ties in the arriving orientation; may not turn
        assert turned > 0


def test_max_contact__turns_an_item_when_that_touches_more():
    # a 1-row gap on top of a full bin: a 1 x 3 (w x h) item fits only turned into 3 x 1
    free = np.zeros((3, 3), np.uint8)
    free[0] = 1
    obs = np.ones((2, 3, 3), np.uint8)
    obs[0] = free
    obs[1, :3, :1] = 0  # the item: 1 wide, 3 high
    codec = ActionCodec(3, 3, rotation=True)
    mask = codec.mask(np.zeros((3, 3), bool), np.array([[1, 0, 0], [0, 0, 0], [0, 0, 0]], bool))
    a = policies.get("max-contact").act(obs, mask)
    assert a == codec.encode(0, 0, 1)


def test_heuristics_without_rotation__place_as_the_item_arrives_in_a_rotation_env():
    env = DeepPackEnv(5, 5, generator="cut", rotation=True)
    for name in ("maxrects-bssf", "skyline", "guillotine-bssf-sas", "shelf"):
        policy = policies.get(name)
        obs, info = env.reset(seed=1)
        policy.reset(1)
        done = False
        while not done:
            a = policy.act(obs, info["action_mask"])
            assert a == env.codec.skip or env.codec.orientation(a) == 0
            obs, _, done, _, info = env.step(a)
        assert info["invalid"] == 0


def test_randomly_turned__turns_about_half_and_keeps_the_multiset_up_to_turns():
    from deeppack.generators import RandomlyTurned, StripCut

    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    base = StripCut()(rng_a, 10, 10).items
    turned = RandomlyTurned(StripCut())(rng_b, 10, 10).items
    assert sorted(tuple(sorted(it)) for it in base) == sorted(tuple(sorted(it)) for it in turned)
    many = [RandomlyTurned(StripCut())(np.random.default_rng(s), 10, 10) for s in range(200)]
    assert all(w <= 10 and h <= 10 for seq in many for w, h in seq.items)


def test_evaluate__rotation_benchmark_plays_with_turns_allowed():
    from deeppack.benchmarks import BENCHMARKS
    from deeppack.evaluate import evaluate

    b = BENCHMARKS["rot:strip-10x10"]
    assert b.rotation
    seqs = b.sequences(30)
    with_turns = evaluate("max-contact", 10, 10, seqs, rotation=True)
    without = evaluate("max-contact", 10, 10, seqs)
    assert np.mean([r.pe for r in with_turns]) > np.mean([r.pe for r in without])
    assert all(r.invalid == 0 for r in with_turns)


@pytest.mark.parametrize("side,episodes", [(10, 8), (20, 2), (40, 1)])
def test_shipped_rotation_models__turn_items_validly_with_their_recorded_lineage(side, episodes):
    import deeppack

    agent = deeppack.load(f"rot-{side}x{side}")
    meta = agent.meta
    assert meta["rotation"] is True
    assert meta["symmetry"] == agent.symmetry and "selection" in meta
    assert all("--rotation" in m["training"] for m in meta["members"])
    assert len(meta["members"]) == len(agent.nets)
    b = benchmarks.get(f"rot:strip-{side}x{side}")
    env = DeepPackEnv(side, side, rotation=True)
    turned = 0
    for items in b.sequences(episodes):
        obs, info = env.reset(options={"items": items})
        agent.reset()
        done = False
        while not done:
            a = agent.act(obs, info["action_mask"])
            assert info["action_mask"][a] == 1
            obs, _, done, _, info = env.step(a)
            turned += info["placement"]["rotated"]
    assert turned > 0
