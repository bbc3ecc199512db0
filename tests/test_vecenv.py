"""The vectorised simulator against the env, step by step: :class:`deeppack.vecenv.VecPackEnv`
moves bins with ``transition.step`` and must report what :class:`deeppack.env.DeepPackEnv` does
(observation, action mask, reward, end of episode, PE and counts) on every step."""

from __future__ import annotations

import numpy as np
import pytest

from deeppack.env import DeepPackEnv
from deeppack.generators import make_generator
from deeppack.vecenv import VecPackEnv

CASES = [
    ("cut-5x5", "cut", 5, 5),
    ("paper-random-4x4", "paper-random", 4, 4),
    ("strip-6x6", "strip", 6, 6),
    ("cut-8x5", "cut", 8, 5),
]


@pytest.mark.parametrize(("name", "generator", "W", "H"), CASES, ids=[c[0] for c in CASES])
def test_vecenv__steps_as_the_env_on_1000_episodes(name: str, generator: str, W: int, H: int):
    """1000 episodes over 16 bins, actions drawn among feasible ones, skip and (one in five)
    any action at all, so infeasible moves and their -5 are replayed too."""
    n_bins, n_episodes = 16, 1000
    rng = np.random.default_rng(11)
    gen = make_generator(generator)
    vec = VecPackEnv(W, H, n_bins, reward="deeppack")
    envs = [DeepPackEnv(W, H, reward="deeppack") for _ in range(n_bins)]
    started = 0

    def start(i: int) -> None:
        items = gen(rng, W, H).items
        vec.reset(i, items)
        obs, info = envs[i].reset(options={"items": items})
        np.testing.assert_array_equal(vec.obs[i], obs)
        np.testing.assert_array_equal(vec.masks[i], info["action_mask"].astype(bool))

    for i in range(n_bins):
        start(i)
        started += 1
    finished = steps = 0
    while finished < n_episodes:
        actions = np.empty(n_bins, dtype=np.int64)
        for i in range(n_bins):
            if rng.random() < 0.2:
                actions[i] = rng.integers(vec.codec.n)
            else:
                actions[i] = rng.choice(np.flatnonzero(vec.masks[i]))
        rewards, dones = vec.step(actions)
        for i, env in enumerate(envs):
            obs, reward, terminated, truncated, info = env.step(int(actions[i]))
            assert rewards[i] == pytest.approx(reward, abs=1e-6)
            assert dones[i] == terminated and not truncated
            np.testing.assert_array_equal(vec.obs[i], obs)
            np.testing.assert_array_equal(vec.masks[i], info["action_mask"].astype(bool))
            assert vec.pe(i) == pytest.approx(info["pe"])
            assert vec.states[i].counts() == {k: info[k] for k in ("placed", "skipped", "invalid")}
            if dones[i]:
                finished += 1
                start(i)
                started += 1
        steps += 1
    assert steps * n_bins > 5000  # bin-steps compared


def test_vecenv__ended_bins_wait_unchanged():
    """A bin whose episode ended is not moved by later steps (an evaluator's batch waits)."""
    vec = VecPackEnv(3, 3, 2)
    vec.reset(0, [(3, 3)])
    vec.reset(1, [(1, 1), (1, 1)])
    rewards, dones = vec.step(np.array([0, 0]))
    assert dones.tolist() == [True, False]
    before = vec.obs[0].copy()
    rewards, dones = vec.step(np.array([0, 1]))
    assert rewards[0] == 0.0 and dones.tolist() == [True, True]
    np.testing.assert_array_equal(vec.obs[0], before)
    assert vec.masks[0].tolist() == [False] * 9 + [True]
