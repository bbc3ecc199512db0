"""The (Double-)DQN pieces as small pure functions: masked argmax, the target, one update,
epsilon-greedy acting and linear schedules.

Shapes: ``B`` the batch, ``A = W*H + 1`` the actions (the last one is skip). Masks are bool,
``True`` where an action is feasible; skip is always feasible, so a masked argmax is always
defined.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from .config import DQNConfig
from .replay import Batch


def masked_argmax(q: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Index of the largest Q-value per row, among ``mask`` (all actions when ``None``).

    Args:
        q: ``(B, A)`` float.
        mask: ``(B, A)`` bool or ``None``; every row needs at least one ``True``.

    Returns:
        ``(B,)`` int64. Ties go to the lowest index.
    """
    if mask is None:
        return q.argmax(dim=1)
    return q.masked_fill(~mask, float("-inf")).argmax(dim=1)


def double_dqn_target(
    rewards: torch.Tensor,
    dones: torch.Tensor,
    discounts: torch.Tensor,
    next_q_online: torch.Tensor,
    next_q_target: torch.Tensor,
    next_mask: torch.Tensor | None = None,
    double: bool = True,
) -> torch.Tensor:
    """The bootstrapped target ``y = r + discount * (1 - done) * Q_target(s', a*)``.

    With ``double=True``, ``a* = argmax_a Q_online(s', a)`` (the online net picks, the target net
    values it; van Hasselt et al. 2016); with ``double=False``, ``a* = argmax_a Q_target(s', a)``
    (plain DQN). The argmax runs over ``next_mask`` when one is given.

    Args:
        rewards, dones, discounts: ``(B,)`` float (``discounts`` is ``gamma ** n``).
        next_q_online, next_q_target: ``(B, A)`` Q-values of the next states.
        next_mask: ``(B, A)`` bool feasible actions of the next states, or ``None``.
        double: Double-DQN (``True``) or DQN (``False``) action selection.

    Returns:
        ``(B,)`` float targets (no gradient flows through them).
    """
    with torch.no_grad():
        chooser = next_q_online if double else next_q_target
        a_star = masked_argmax(chooser, next_mask)  # (B,)
        next_v = next_q_target.gather(1, a_star[:, None]).squeeze(1)  # (B,)
        return rewards + discounts * (1.0 - dones) * next_v


def dqn_loss(
    online: nn.Module, target: nn.Module, batch: Batch, cfg: DQNConfig, device: torch.device
) -> torch.Tensor:
    """Huber loss between ``Q_online(s, a)`` and the (Double-)DQN target, for one batch."""
    obs = torch.as_tensor(batch.obs, device=device)
    next_obs = torch.as_tensor(batch.next_obs, device=device)
    actions = torch.as_tensor(batch.actions, device=device)
    rewards = torch.as_tensor(batch.rewards, device=device)
    dones = torch.as_tensor(batch.dones, device=device)
    discounts = torch.as_tensor(batch.discounts, device=device)
    mask = torch.as_tensor(batch.next_masks, device=device) if cfg.mask_target else None
    with torch.no_grad():
        next_q_target = target(next_obs)  # (B, A)
        next_q_online = online(next_obs) if cfg.double else next_q_target
    y = double_dqn_target(
        rewards, dones, discounts, next_q_online, next_q_target, mask, cfg.double
    )  # (B,)
    q = online(obs).gather(1, actions[:, None]).squeeze(1)  # (B,)
    return nn.functional.huber_loss(q, y, delta=cfg.huber_delta)


def update_target(online: nn.Module, target: nn.Module, tau: float) -> None:
    """``target <- tau * online + (1 - tau) * target`` (``tau = 1``: a copy)."""
    with torch.no_grad():
        for p_t, p_o in zip(target.parameters(), online.parameters(), strict=True):
            if tau >= 1.0:
                p_t.copy_(p_o)
            else:
                p_t.lerp_(p_o, tau)


def epsilon_greedy(
    q: np.ndarray, masks: np.ndarray | None, epsilon: float, rng: np.random.Generator
) -> np.ndarray:
    """Actions for a batch: uniform random with probability ``epsilon``, else the argmax.

    Args:
        q: ``(B, A)`` Q-values.
        masks: ``(B, A)`` bool feasible actions (random draws and argmax among them), or
            ``None`` for unmasked acting over all ``A`` actions.
        epsilon: exploration probability.
        rng: the only source of randomness (one uniform and one action draw per row, always,
            so the random stream does not depend on the Q-values).

    Returns:
        ``(B,)`` int64 actions.
    """
    B, A = q.shape
    explore = rng.random(B) < epsilon  # (B,)
    u = rng.random(B)  # (B,) picks the random action
    if masks is None:
        random_actions = np.minimum((u * A).astype(np.int64), A - 1)
        greedy = q.argmax(axis=1)
    else:
        counts = masks.sum(axis=1)  # (B,) >= 1 (skip)
        k = np.minimum((u * counts).astype(np.int64), counts - 1)  # k-th feasible action
        random_actions = (np.cumsum(masks, axis=1) > k[:, None]).argmax(axis=1)
        greedy = np.where(masks, q, -np.inf).argmax(axis=1)
    return np.where(explore, random_actions, greedy).astype(np.int64)


class LinearSchedule:
    """A value going linearly from ``start`` to ``end`` over ``duration`` steps, then ``end``."""

    def __init__(self, start: float, end: float, duration: int) -> None:
        self.start, self.end, self.duration = float(start), float(end), max(int(duration), 1)

    def __call__(self, step: int) -> float:
        frac = min(max(step, 0) / self.duration, 1.0)
        return self.start + frac * (self.end - self.start)

    def __repr__(self) -> str:
        return f"LinearSchedule({self.start:g} -> {self.end:g} over {self.duration} steps)"


def gradient_steps(
    online: nn.Module,
    target: nn.Module,
    optimizer: torch.optim.Optimizer,
    replay,
    cfg: DQNConfig,
    lr: float,
    updates: int,
    due: int,
    rng: np.random.Generator,
    device: torch.device | str,
    losses: list[float],
) -> int:
    """Adam steps on replayed batches until ``updates`` reaches ``due``, at learning rate ``lr``,
    with gradient-norm clipping; each loss is appended to ``losses``. Returns the new count."""
    while updates < due:
        for group in optimizer.param_groups:
            group["lr"] = lr
        batch = replay.sample(cfg.batch_size, rng)
        loss = dqn_loss(online, target, batch, cfg, device)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(online.parameters(), cfg.max_grad_norm)
        optimizer.step()
        updates += 1
        losses.append(float(loss.detach()))
    return updates
