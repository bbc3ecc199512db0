"""Learned agents, and :func:`load` to get a trained one as a policy.

- :mod:`.afterstate`: the strong agent (afterstate value + one-step lookahead); numpy only.
- :mod:`.dqn`: the paper's Double-DQN agent; needs torch (the ``[train]`` extra).

:func:`load` reads a shipped model by name (``"5x5"``, ``"paper-5x5"``; they live in
``deeppack/models/``) or a model by path. A strong model loads with numpy alone; only a DQN model
imports torch.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .afterstate.io import MODELS_DIR, is_strong_checkpoint, load_model

__all__ = ["load", "shipped_models"]


def shipped_models() -> list[str]:
    """Names of the models shipped in ``deeppack/models/``, sorted."""
    if not MODELS_DIR.is_dir():
        return []
    return sorted(p.name[: -len(".json")] for p in MODELS_DIR.iterdir() if p.name.endswith(".json"))


def _resolve(name_or_path: str | Path) -> tuple[Path, str]:
    """``(model path, policy name)`` for a path or a shipped model's name.

    A path (tried first) names its policy ``agent:PATH`` as given, so a user's model never takes
    a shipped model's name; a shipped model is ``agent:NAME``.
    """
    path = Path(name_or_path)
    if path.exists() or path.with_suffix(".json").exists():
        return path, f"agent:{name_or_path}"
    if isinstance(name_or_path, str) and "/" not in name_or_path:
        candidate = MODELS_DIR / f"{name_or_path}.json"
        if candidate.is_file():
            return candidate, f"agent:{name_or_path}"
        known = ", ".join(shipped_models()) or "none"
        raise ValueError(
            f"no model named {name_or_path!r} and no such path; shipped models: {known}"
        )
    raise FileNotFoundError(f"no model or checkpoint at {name_or_path}")


def load(name_or_path: str | Path, **kwargs: Any) -> Any:
    """A trained agent as a policy, named ``agent:NAME`` (shipped) or ``agent:PATH``.

    Args:
        name_or_path: a shipped model's name (``"5x5"``, ``"paper-5x5"``; see
            :func:`shipped_models`), a model file (``.json``, ``.safetensors`` or their stem) or
            a Double-DQN training run directory.
        kwargs: for a strong model, ``symmetry`` (the frames ``V`` is averaged over, see
            :data:`~deeppack.agents.afterstate.scoring.SYMMETRIES`; default: the model's
            ``meta["symmetry"]``, else ``"none"``) and
            :func:`~deeppack.agents.afterstate.io.load_model`'s overrides (``top_k``); for a
            Double-DQN model,
            :func:`~deeppack.agents.dqn.policy.load_dqn`'s options (``masked``, ``device``,
            ``compiled``, ``threads``).

    Returns:
        A :class:`~deeppack.agents.afterstate.policy.StrongPolicy` (numpy only, never imports
        torch) or a :class:`~deeppack.agents.dqn.policy.AgentPolicy` (needs torch).

    Raises:
        ValueError: unknown name, corrupt files, or weights that do not fit the saved config.
        ImportError: a Double-DQN model and no torch (``pip install deeppack[train]``).
    """
    path, name = _resolve(name_or_path)
    if is_strong_checkpoint(path):
        symmetry = kwargs.pop("symmetry", None)
        policy = load_model(path, name=name, **kwargs)
        # the model's own default (its JSON's meta), unless the caller names one
        policy.symmetry = symmetry or policy.meta.get("symmetry", "none")
        return policy
    try:
        from .dqn.policy import load_dqn
    except ImportError as exc:
        if (exc.name or "").partition(".")[0] != "torch":
            raise
        raise ImportError(
            f"{name_or_path} is a Double-DQN model and needs torch: pip install deeppack[train]"
        ) from None
    return load_dqn(path, name=name, **kwargs)
