"""Many bins stepped at once: :class:`VecPackEnv`, the vectorised trainer's simulator.

It holds ``N`` :class:`~deeppack.types.PackState` s and their item sequences, and moves every
bin with the one rule, :func:`deeppack.transition.step`, scoring each step with the same
:class:`~deeppack.rewards.Reward` object and ending an episode with the same
:func:`deeppack.transition.done` as :class:`~deeppack.env.DeepPackEnv`. What it adds is batching:
the observations ``(N, 2, H, W)`` uint8 and action masks ``(N, A)`` bool (``A = W*H + 1``, or
``2*W*H + 1`` with ``rotation=True``) of all bins live in
two preallocated arrays, so one forward pass of a Q-network chooses every bin's action.
``tests/test_vecenv.py`` replays it against the env step by step.

Observation: channel 0 the bin (1 = free), channel 1 the item image (0 on the item's
``height x width`` top-left cells, 1 elsewhere; all ones once the episode is over), the env's
``layout="stacked"`` observation. Mask: ``True`` where a placement is feasible; skip (last)
always ``True``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import grid as G
from . import transition
from .rewards import Reward, make_reward
from .types import ActionCodec, Item, PackState


class VecPackEnv:
    """``num_envs`` Deep-Pack bins of ``width x height``, stepped together.

    Episodes are started one bin at a time with :meth:`reset` (the caller draws the items, so all
    randomness stays with the caller); :meth:`step` moves every bin whose episode is still running
    by one action and leaves the ended ones as they are (a trainer resets them at once; an
    evaluator lets them wait for the rest).

    Args:
        width, height: the bin.
        num_envs: bins stepped side by side.
        reward: a reward name or object for :func:`deeppack.rewards.make_reward`.
        rotation: allow 90° turns, as ``DeepPackEnv(rotation=True)``: actions and masks of
            ``ActionCodec(width, height, rotation=True)`` (``2*W*H + 1``).
        items: ``"rect"`` (default) or ``"polyomino"`` (irregular items, as the env's option;
            with ``rotation`` four orientations, ``4*W*H + 1``).
    """

    def __init__(
        self,
        width: int,
        height: int,
        num_envs: int,
        reward: str | Reward = "deeppack",
        rotation: bool = False,
        items: str = "rect",
    ):
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        self.width, self.height, self.num_envs = int(width), int(height), int(num_envs)
        if items not in ("rect", "polyomino"):
            raise ValueError(f"items must be 'rect' or 'polyomino', got {items!r}")
        self.items_kind = items
        self.codec = ActionCodec(self.width, self.height, rotation, items == "polyomino")
        self.reward_fn = make_reward(reward)
        H, W, N = self.height, self.width, self.num_envs
        self.obs = np.ones((N, 2, H, W), dtype=np.uint8)  # the current observations
        self.masks = np.zeros((N, self.codec.n), dtype=bool)  # the current action masks
        self.states = [PackState.empty(W, H) for _ in range(N)]
        self.items: list[list[Item]] = [[] for _ in range(N)]
        self.done = np.ones(N, dtype=bool)  # True until a bin is reset

    def reset(self, i: int, items: Sequence[tuple[int, int]]) -> None:
        """Start bin ``i``'s episode on ``items`` (each checked to fit the bin)."""
        self.items[i] = [Item.parse(it, self.width, self.height) for it in items]
        if self.items_kind == "rect" and not all(it.rectangular for it in self.items[i]):
            raise ValueError("an irregular item (a mask) needs VecPackEnv(..., items='polyomino')")
        self.states[i] = PackState.empty(self.width, self.height)
        self.done[i] = transition.done(self.states[i], len(self.items[i]))
        self._observe(i)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Apply ``actions`` ``(N,)`` (one per bin) with :func:`deeppack.transition.step`.

        Bins whose episode had already ended are not moved (their action is ignored, their
        reward is 0).

        Returns:
            ``(rewards, dones)``: ``(N,)`` float32 (the terminal ``K x PE`` bonus included, as
            the env adds it) and ``(N,)`` bool. :attr:`obs` and :attr:`masks` then hold the next
            observations (an ended bin's item channel is all ones, its mask skip only).
        """
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        for i, a in enumerate(actions):
            rewards[i] = self.step_bin(i, int(a))
        return rewards, self.done.copy()

    def step_bin(self, i: int, action: int) -> float:
        """Move bin ``i`` alone by ``action`` (as :meth:`step` moves it); returns its reward
        (0 if its episode had already ended). The trainer replays a resumed episode with it."""
        if self.done[i]:
            return 0.0
        state = self.states[i]
        state, placement, invalid = transition.step(
            state, self.items[i][state.t], int(action), self.codec
        )
        reward = self.reward_fn.step(state.free, placement, invalid)
        self.done[i] = transition.done(state, len(self.items[i]))
        if self.done[i]:
            reward += self.reward_fn.terminal(state.free)
        self.states[i] = state
        self._observe(i)
        return reward

    def pe(self, i: int) -> float:
        """Packing efficiency of bin ``i`` so far."""
        return self.states[i].pe

    def _observe(self, i: int) -> None:
        """Write bin ``i``'s observation and action mask into :attr:`obs` and :attr:`masks`."""
        state = self.states[i]
        self.obs[i, 0] = state.free
        self.obs[i, 1] = 1
        self.masks[i] = False
        self.masks[i, -1] = True
        if self.done[i]:
            return
        item = self.items[i][state.t]
        w, h = item
        if item.rectangular:
            self.obs[i, 1, :h, :w] = 0
        else:  # an irregular item: 0 on its mask's cells
            self.obs[i, 1, :h, :w] -= item.mask
        cells = self.codec.cells
        for o in range(self.codec.orientations):  # a rectangle: o and o + 2 alike
            placed = item.quarter(o)
            block = self.masks[i, o * cells : (o + 1) * cells]
            block[:] = G.item_feasible_map(state.free, placed).ravel()
