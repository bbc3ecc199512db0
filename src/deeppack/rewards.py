"""Reward objects.

A reward answers two questions with one signature each: :meth:`Reward.step` for the outcome of
one action, and :meth:`Reward.terminal` for the bonus added to the last step's reward when the
episode ends. The env never computes a reward itself.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np

from . import grid as G
from .types import Placement

__all__ = ["Reward", "DeepPackReward", "AreaReward", "Placement", "make_reward"]


class Reward:
    """Base class for rewards."""

    def step(self, free: np.ndarray, placement: Placement | None, invalid: bool) -> float:
        """Reward of one action.

        Args:
            free: ``(H, W)`` uint8 bin after the action (1 = free).
            placement: what was placed, or ``None`` for skip and infeasible actions.
            invalid: ``True`` when the action was infeasible (outside the bin or overlapping).
        """
        raise NotImplementedError

    def terminal(self, free: np.ndarray) -> float:
        """Bonus added to the last step's reward when the episode ends."""
        return 0.0


@dataclass
class DeepPackReward(Reward):
    """The paper's reward (section III.B).

    - infeasible action: ``invalid_penalty`` (-5);
    - feasible placement: ``cluster_scale * cluster size * compactness`` of the 4-connected cluster
      of occupied cells containing the placed item (compactness = size / bounding-rectangle area);
    - skip: 0;
    - end of episode: ``k * PE`` (K = 2) added to the last step's reward.

    ``cluster_scale`` defaults to **0.1**. The paper's text defines the reward as cluster size x
    compactness but prints Fig. 3's rewards as 0.6125 and 0.25, exactly a tenth of 7 x 0.875 and
    5 x 0.5. Those printed numbers are the only figures we have of what the authors ran, and the
    tenth keeps a placement's reward (at most 2.5 on 5 x 5) on the scale of the unscaled -5 penalty
    and the K x PE = 2 bonus; with a scale of 1 the cluster term (up to 25 on 5 x 5, 1600 on
    40 x 40) would swamp both. The penalty and the terminal bonus are never scaled.
    """

    invalid_penalty: float = -5.0
    cluster_scale: float = 0.1
    k: float = 2.0

    def step(self, free: np.ndarray, placement: Placement | None, invalid: bool) -> float:
        if invalid:
            return self.invalid_penalty
        if placement is None:
            return 0.0
        cluster = G.cluster_at(free, *placement.anchor)  # a cell the item covers
        return self.cluster_scale * cluster.size * cluster.compactness

    def terminal(self, free: np.ndarray) -> float:
        return self.k * G.packing_efficiency(free)


@dataclass
class AreaReward(Reward):
    """Placed area over bin area for a placement (an episode's rewards sum to its PE).

    Infeasible actions give ``invalid_penalty`` (0 by default), skips 0, no terminal bonus.
    """

    invalid_penalty: float = 0.0

    def step(self, free: np.ndarray, placement: Placement | None, invalid: bool) -> float:
        if invalid:
            return self.invalid_penalty
        if placement is None:
            return 0.0
        return placement.area / free.size  # an irregular item's mask cells


REWARDS: dict[str, Callable[[], Reward]] = {
    "deeppack": DeepPackReward,
    "deeppack-unscaled": partial(DeepPackReward, cluster_scale=1.0),
    "area": AreaReward,
}
"""Reward names: ``"deeppack"`` (Fig. 3's printed scale, a tenth), ``"deeppack-unscaled"`` (the
text's cluster size x compactness, scale 1), ``"area"``."""


def make_reward(spec: str | Reward | None) -> Reward:
    """A reward from a name (``"deeppack"``, ``"area"``), an object, or ``None`` (Deep-Pack)."""
    if spec is None:
        return DeepPackReward()
    if isinstance(spec, Reward):
        return spec
    if spec not in REWARDS:
        raise ValueError(f"unknown reward {spec!r}; known: {sorted(REWARDS)}")
    return REWARDS[spec]()
