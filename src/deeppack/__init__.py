"""deeppack: online 2D bin packing with deep reinforcement learning.

Importing the package registers the Gymnasium id ``deeppack/DeepPack-v0``. Conventions (rows
first, 1 = free, ``(width, height)`` items, action ``r*W + c``) are documented in
:mod:`deeppack.types` and :mod:`deeppack.grid`; the one transition rule is
:func:`deeppack.transition.step`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from .env import ENV_ID, DeepPackEnv

__version__ = "0.1.0"
__all__ = ["ENV_ID", "DeepPackEnv", "load", "__version__"]

if ENV_ID not in gym.registry:
    gym.register(
        id=ENV_ID,
        entry_point="deeppack.env:DeepPackEnv",
        vector_entry_point="deeppack.vector:DeepPackVectorEnv",
    )


def load(name_or_path: str, **kwargs: Any) -> Any:
    """A trained agent as a policy: a shipped model's name (``"5x5"``, ``"paper-5x5"``) or a
    model path; see :func:`deeppack.agents.load`.

    A strong (afterstate) model needs numpy only; a DQN model needs the ``[train]`` extra (torch).
    """
    from .agents import load as load_agent

    return load_agent(name_or_path, **kwargs)
