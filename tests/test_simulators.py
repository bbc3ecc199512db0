"""Every simulator steps as :func:`deeppack.transition.step` does, state by state.

The env (:class:`~deeppack.env.DeepPackEnv`), the afterstate trainer's :func:`play`, the staged-DP
trainer's bitmask :func:`rollout` and the vision simulator's :func:`run_episode` are stepped side by
side with the one rule on the same sequences and actions: 1000 episodes of every generator
(the vision simulator renders depth frames, so a few), on small bins. Also: the trainer's
:func:`play` and :class:`~deeppack.agents.afterstate.StrongPolicy` choose the same actions from the
same weights.
"""

from __future__ import annotations

import numpy as np
import pytest

from deeppack import transition
from deeppack.agents.afterstate import (
    StrongNetConfig,
    StrongPolicy,
    ValueNet,
    afterstate_features,
)
from deeppack.env import NO_PLACEMENT, DeepPackEnv
from deeppack.generators import make_generator
from deeppack.types import ActionCodec, PackState

EPISODES = 1000

GENERATORS = [
    pytest.param("paper-random", 3, {}, id="paper-random-3x3"),
    pytest.param("unit", 3, {}, id="unit-3x3"),
    pytest.param("squares", 3, {}, id="squares-3x3"),
    pytest.param("table1", 4, {"sequence": "4x4-r1"}, id="table1-4x4-r1"),
    pytest.param("cut", 3, {}, id="cut-3x3"),
    pytest.param("strip", 3, {}, id="strip-3x3"),
]


def _sequences(name: str, side: int, kwargs: dict, n: int = EPISODES, seed: int = 0) -> list:
    gen = make_generator(name, **kwargs)
    rng = np.random.default_rng(seed)
    return [gen(rng, side, side).items for _ in range(n)]


def _random_net(side: int, seed: int = 0, history: bool = True) -> ValueNet:
    cfg = StrongNetConfig(width=side, height=side, hidden=(8, 4), history=history)
    rng = np.random.default_rng(seed)
    sizes = [cfg.n_features, *cfg.hidden, 1]
    weights = [
        (
            rng.normal(size=(sizes[i], sizes[i + 1])).astype(np.float32),
            rng.normal(size=sizes[i + 1]).astype(np.float32),
        )
        for i in range(len(sizes) - 1)
    ]
    return ValueNet(cfg, weights)


def _scripted(rng: np.random.Generator, state: PackState, item, codec: ActionCodec) -> int:
    """A feasible placement (mostly), skip, or any action at all (often infeasible)."""
    u = rng.random()
    if u < 0.15:
        return codec.skip
    if u < 0.35:
        return int(rng.integers(codec.n))
    rows, cols = np.nonzero(_feasible(state.free, *item))
    if rows.size == 0:
        return codec.skip
    k = int(rng.integers(rows.size))
    return codec.encode(rows[k], cols[k])


def _feasible(free: np.ndarray, w: int, h: int) -> np.ndarray:
    from deeppack import grid as G

    return G.feasible_map(free, w, h)


def _assert_same_state(a: PackState, b: PackState) -> None:
    np.testing.assert_array_equal(a.free, b.free)
    np.testing.assert_array_equal(a.ids, b.ids)
    assert (a.t, a.placed, a.skipped, a.invalid, a.discarded) == (
        b.t,
        b.placed,
        b.skipped,
        b.invalid,
        b.discarded,
    )


@pytest.mark.parametrize(("name", "side", "kwargs"), GENERATORS)
def test_simulators__env_steps_as_transition_step(name: str, side: int, kwargs: dict) -> None:
    rng = np.random.default_rng(1)
    codec = ActionCodec(side, side)
    env = DeepPackEnv(side, side)
    n_invalid = 0
    for items in _sequences(name, side, kwargs):
        env.reset(options={"items": items})
        ref = PackState.empty(side, side)
        actions = []
        while not transition.done(ref, len(items)):
            a = _scripted(rng, ref, items[ref.t], codec)
            ref, placement, invalid = transition.step(ref, items[ref.t], a, codec)
            _, _, terminated, truncated, info = env.step(a)
            actions.append(a)
            n_invalid += invalid
            _assert_same_state(env.state, ref)
            assert info["placement"] == (
                NO_PLACEMENT if placement is None else {"placed": True, **placement.as_dict()}
            )
            assert terminated == transition.done(ref, len(items)) and not truncated
        replayed = transition.rollout(items, actions, side, side)
        assert len(replayed) == len(actions)
        _assert_same_state(replayed[-1], ref)
    assert n_invalid > 0  # the infeasible-action rule was exercised too


@pytest.mark.parametrize(("name", "side", "kwargs"), GENERATORS)
def test_simulators__afterstate_play_steps_as_the_env(name: str, side: int, kwargs: dict) -> None:
    from deeppack.training.afterstate import play

    net = _random_net(side, seed=2)
    rng = np.random.default_rng(3)
    env = DeepPackEnv(side, side)
    for i, items in enumerate(_sequences(name, side, kwargs, seed=4)):
        policy_net = None if i % 4 == 0 else net  # a quarter with max contact, the prior
        ep = play(policy_net, items, side, side, True, eps=0.2, rng=rng)
        env.reset(options={"items": items})
        for t, a in enumerate(ep.actions):
            _, _, terminated, _, info = env.step(int(a))
            s = env.state
            np.testing.assert_array_equal(
                ep.x[t], afterstate_features(s.free, s.t, s.discarded, True, False)
            )
            placed = info["placement"]
            area = 0 if not placed["placed"] else placed["width"] * placed["height"]
            assert ep.r[t] == np.float32(area / (side * side))
            assert terminated == (t == len(ep.actions) - 1)
        assert ep.pe == env.pe and env.state.invalid == 0


def _independent_generators() -> list:
    return [p for p in GENERATORS if make_generator(p.values[0], **p.values[2]).independent(3, 3)]


@pytest.mark.parametrize(("name", "side", "kwargs"), _independent_generators())
def test_simulators__staged_dp_rollout_replays_through_transition_step(
    name: str, side: int, kwargs: dict
) -> None:
    torch = pytest.importorskip("torch")
    from deeppack.agents.afterstate import torch_mlp
    from deeppack.training.expected import Placements, rollout

    torch.manual_seed(5)
    types, probs, n_items = make_generator(name, **kwargs).item_distribution(side, side)
    pl = Placements(side, side, types)
    model = torch_mlp(StrongNetConfig(width=side, height=side, hidden=(8, 4)))
    ro = rollout(model, pl, np.asarray(probs), n_items, EPISODES, 0.3, np.random.default_rng(6))
    codec = ActionCodec(side, side)
    bits = np.arange(side * side, dtype=np.int64)
    env = DeepPackEnv(side, side)
    ended_full = 0
    for e in range(EPISODES):
        items = [types[k] for k in ro.items[e]]
        env.reset(options={"items": items})
        ref = PackState.empty(side, side)
        for s in range(n_items):
            a = int(ro.actions[e, s])
            free_bits, disc = ro.states[s][0][e], ro.states[s][1][e]
            grid = ((free_bits >> bits) & 1).astype(np.uint8).reshape(side, side)
            if transition.done(ref, n_items):  # the env has ended: a full bin, skips only
                assert a == codec.skip and not grid.any()
                continue
            ref, _, invalid = transition.step(ref, items[s], a, codec)
            env.step(a)
            assert not invalid
            np.testing.assert_array_equal(grid, ref.free)
            assert disc == ref.discarded
            _assert_same_state(env.state, ref)
        ended_full += ref.full and ref.t < n_items
        assert ro.pe[e] == np.float32(ref.pe)
    assert ended_full > 0  # some episodes ended on a full bin before their last item


def test_simulators__vision_sim_steps_as_transition_step() -> None:
    from deeppack.policies import get
    from deeppack.vision.camera import DepthCamera
    from deeppack.vision.sim import run_episode

    camera = DepthCamera(resolution=(160, 120))
    for generator, seed in (("cut", 0), ("paper-random", 1), ("strip", 2)):
        ep = run_episode(
            get("max-contact"), camera=camera, grid=(4, 4), generator=generator, seed=seed
        )
        codec = ActionCodec(4, 4)
        ref = PackState.empty(4, 4)
        for st in ep.steps:
            np.testing.assert_array_equal(st.free_true, ref.free)
            ref, placement, invalid = transition.step(ref, st.item, st.action, codec)
            assert st.placement == (None if placement is None else placement.as_dict())
            assert st.invalid == invalid
        np.testing.assert_array_equal(ep.final_free, ref.free)
        assert ep.pe == ref.pe


@pytest.mark.parametrize("name", ["cut", "paper-random", "strip"])
def test_strong_policy__chooses_plays_actions_from_the_same_weights(name: str) -> None:
    from deeppack.training.afterstate import play

    side = 4
    net = _random_net(side, seed=7)
    policy = StrongPolicy(net)
    env = DeepPackEnv(side, side)
    for items in _sequences(name, side, {}, n=300, seed=8):
        ep = play(net, items, side, side, True)
        obs, info = env.reset(options={"items": items})
        policy.reset()
        chosen = []
        terminated = False
        while not terminated:
            a = policy.act(obs, info["action_mask"])
            chosen.append(a)
            obs, _, terminated, _, info = env.step(a)
        assert chosen == ep.actions.tolist()
        assert env.pe == ep.pe


def test_strong_policy__skip_on_an_empty_bin_restarts_its_counters_where_play_keeps_counting():
    """The one documented difference (:class:`StrongPolicy`'s docstring): the policy clears its
    counters on every empty bin, so after a skip on an empty bin it counts ``t = 0`` where
    :func:`play` counts ``t = 1``; the shipped figures were measured with the policy's rule."""
    from deeppack.training.afterstate import play

    side = 4
    net = _random_net(side, seed=8)  # this net skips the first item of some cut sequences
    policy = StrongPolicy(net)
    env = DeepPackEnv(side, side)
    skipped_first = diverged = 0
    for items in _sequences("cut", side, {}, n=20, seed=8):
        ep = play(net, items, side, side, True)
        obs, info = env.reset(options={"items": items})
        policy.reset()
        chosen, terminated = [], False
        while not terminated:
            chosen.append(policy.act(obs, info["action_mask"]))
            obs, _, terminated, _, info = env.step(chosen[-1])
        if ep.actions[0] != ActionCodec(side, side).skip:
            assert chosen == ep.actions.tolist()
            continue
        skipped_first += 1
        assert chosen[0] == ep.actions[0]  # the same first decision, then the counters differ
        diverged += chosen != ep.actions.tolist()
    assert skipped_first > 0 and diverged > 0
