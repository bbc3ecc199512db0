"""The one policy protocol every policy, heuristic or learned, satisfies."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from .. import grid as G
from ..types import ActionCodec


@runtime_checkable
class PolicyProtocol(Protocol):
    """``act(observation, action_mask) -> action`` in the env's actions; ``reset()`` per episode.

    A policy sees nothing but what the env shows: the ``(2, H, W)`` uint8 observation (channel 0
    the bin, 1 = free; channel 1 the item image, 0 on the item's cells) and the ``(W*H + 1,)``
    int8 action mask. So the same policy runs on a grid that came from a camera.
    """

    name: str

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int: ...

    def reset(self, seed: int | None = None) -> None: ...


class Policy:
    """Convenience base class: decodes the observation for grid-native heuristics."""

    name = "policy"
    description = ""

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (heuristics with internal state clear it here)."""

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        raise NotImplementedError

    @staticmethod
    def decode(observation: np.ndarray) -> tuple[np.ndarray, int, int]:
        """``(free, item_width, item_height)`` from a ``(2, H, W)`` observation."""
        obs = np.asarray(observation)
        if obs.ndim != 3 or obs.shape[0] != 2:
            raise ValueError(
                f"observation must be the env's (2, H, W) array, got shape {obs.shape}"
            )
        free = obs[0]
        w, h = G.item_from_image(obs[1])
        return free, w, h

    @staticmethod
    def codec(free: np.ndarray) -> ActionCodec:
        """The action encoding of the ``(H, W)`` bin ``free``."""
        return ActionCodec(free.shape[1], free.shape[0])

    @staticmethod
    def mask_for(free: np.ndarray, w: int, h: int, action_mask: np.ndarray | None) -> np.ndarray:
        """The action mask, computed from the grid when not given."""
        if action_mask is not None:
            return np.asarray(action_mask)
        codec = ActionCodec(free.shape[1], free.shape[0])
        return codec.mask(None if w == 0 else G.feasible_map(free, w, h))

    def __repr__(self) -> str:
        return f"<policy {self.name}>"
