"""Which actions a greedy Q-policy may take, in numpy (no torch): shared by the torch policy,
the trainers and the ONNX policy (:mod:`deeppack.agents.onnx_policy`).

Shapes: ``B`` the batch, ``A`` the actions (skip last).
"""

from __future__ import annotations

import numpy as np


def skip_only_when_stuck(masks: np.ndarray) -> np.ndarray:
    """Action masks with skip allowed only where no placement is feasible.

    Args:
        masks: ``(B, A)`` bool (or 0/1) feasible actions, skip last.

    Returns:
        ``(B, A)`` bool, a new array: each row's skip set to ``not any(row[:-1])``.
    """
    out = np.asarray(masks).astype(bool)  # a copy
    out[:, -1] = ~out[:, :-1].any(axis=1)
    return out


def allowed_actions(masks: np.ndarray, only_when_stuck: bool) -> np.ndarray:
    """``(B, A)`` bool: the actions a masked greedy argmax may take, given the env's ``(B, A)``
    masks (with ``only_when_stuck``, skip only where nothing fits)."""
    if only_when_stuck:
        return skip_only_when_stuck(masks)
    return np.asarray(masks) != 0
