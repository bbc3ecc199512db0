"""Experience replay: preallocated arrays, uint8 observations stay uint8.

A transition is ``(obs, action, reward, next_obs, done, discount, next_mask)``. ``reward`` is the
(possibly n-step) discounted return and ``discount`` the factor that multiplies the bootstrapped
value (``gamma ** k`` for a k-step transition), so one buffer serves 1-step and n-step targets.
``next_mask`` is the env's action mask in ``next_obs``, for a masked target.

The whole state (arrays, write position, fill level) round-trips through :meth:`state_arrays` /
:meth:`load_state_arrays` as plain numpy arrays, saved with safetensors (no pickle).
"""

from __future__ import annotations

from collections import deque
from typing import NamedTuple

import numpy as np


class Batch(NamedTuple):
    """A sampled batch, numpy arrays with the batch dimension first."""

    obs: np.ndarray  # (B, 2, H, W) uint8
    actions: np.ndarray  # (B,) int64
    rewards: np.ndarray  # (B,) float32
    next_obs: np.ndarray  # (B, 2, H, W) uint8
    dones: np.ndarray  # (B,) float32, 1 = terminal (no bootstrap)
    discounts: np.ndarray  # (B,) float32
    next_masks: np.ndarray  # (B, A) bool


class ReplayBuffer:
    """A ring buffer of transitions with uniform sampling.

    Args:
        capacity: transitions kept; the oldest are overwritten first.
        obs_shape: one observation's shape, ``(2, H, W)``.
        n_actions: ``W*H + 1``.
    """

    def __init__(self, capacity: int, obs_shape: tuple[int, ...], n_actions: int) -> None:
        if capacity < 1:
            raise ValueError(f"replay capacity must be at least 1, got {capacity}")
        self.capacity = int(capacity)
        self.obs = np.zeros((capacity, *obs_shape), dtype=np.uint8)
        self.next_obs = np.zeros((capacity, *obs_shape), dtype=np.uint8)
        self.actions = np.zeros(capacity, dtype=np.int64)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.dones = np.zeros(capacity, dtype=np.float32)
        self.discounts = np.zeros(capacity, dtype=np.float32)
        self.next_masks = np.zeros((capacity, n_actions), dtype=bool)
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: np.ndarray,
        action: int,
        reward: float,
        next_obs: np.ndarray,
        done: bool,
        discount: float,
        next_mask: np.ndarray,
    ) -> None:
        """Store one transition (overwriting the oldest when full)."""
        i = self.pos
        self.obs[i] = obs
        self.actions[i] = action
        self.rewards[i] = reward
        self.next_obs[i] = next_obs
        self.dones[i] = float(done)
        self.discounts[i] = discount
        self.next_masks[i] = next_mask
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement using ``rng``."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = rng.integers(0, self.size, size=batch_size)
        return Batch(
            self.obs[idx],
            self.actions[idx],
            self.rewards[idx],
            self.next_obs[idx],
            self.dones[idx],
            self.discounts[idx],
            self.next_masks[idx],
        )

    # ---------------------------------------------------------------- state for checkpoints
    _ARRAYS = ("obs", "next_obs", "actions", "rewards", "dones", "discounts", "next_masks")

    def state_arrays(self) -> dict[str, np.ndarray]:
        """The filled part of the buffer plus ``pos`` and ``size``, as numpy arrays."""
        out = {
            name: np.ascontiguousarray(getattr(self, name)[: self.size]) for name in self._ARRAYS
        }
        out["next_masks"] = out["next_masks"].astype(np.uint8)
        out["pos_size"] = np.array([self.pos, self.size], dtype=np.int64)
        return out

    def load_state_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Restore what :meth:`state_arrays` returned; shapes must match this buffer."""
        pos, size = (int(v) for v in arrays["pos_size"])
        if size > self.capacity:
            raise ValueError(f"replay state holds {size} transitions, capacity is {self.capacity}")
        for name in self._ARRAYS:
            src = arrays[name]
            dst = getattr(self, name)
            if src.shape[1:] != dst.shape[1:] or src.shape[0] != size:
                raise ValueError(
                    f"replay state {name!r} has shape {src.shape}, expected "
                    f"({size}, {', '.join(map(str, dst.shape[1:]))})"
                )
            dst[:size] = src.astype(dst.dtype)
        self.pos, self.size = pos, size


class NStepAccumulator:
    """Turns one env's stream of 1-step transitions into n-step transitions.

    :meth:`push` takes ``(obs, action, reward, next_obs, done, next_mask)`` and returns the
    transitions that are complete: ``(obs_t, a_t, sum_k gamma^k r_{t+k}, next_obs, done,
    gamma^n, next_mask)`` with ``n`` the steps summed (fewer at the end of an episode). With
    ``n = 1`` every push returns exactly its own transition with discount ``gamma``.
    """

    def __init__(self, n: int, gamma: float) -> None:
        if n < 1:
            raise ValueError(f"n_step must be at least 1, got {n}")
        self.n, self.gamma = int(n), float(gamma)
        self._pending: deque[tuple[np.ndarray, int, float]] = deque()

    def reset(self) -> None:
        """Forget pending steps (a new episode)."""
        self._pending.clear()

    def push(
        self,
        obs: np.ndarray,
        action: int,
        reward: float,
        next_obs: np.ndarray,
        done: bool,
        next_mask: np.ndarray,
    ) -> list[tuple]:
        self._pending.append((obs, action, reward))
        out = []
        while self._pending and (done or len(self._pending) >= self.n):
            ret, disc = 0.0, 1.0
            for _, _, r in self._pending:
                ret += disc * r
                disc *= self.gamma
            o, a, _ = self._pending.popleft()
            out.append((o, a, ret, next_obs, done, disc, next_mask))
        if done:
            self._pending.clear()
        return out
