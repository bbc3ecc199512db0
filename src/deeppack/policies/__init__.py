"""Policies by name: ``deeppack.policies.get("max-contact")``, ``get("agent:paper-5x5")``.

Every policy follows :class:`~deeppack.policies.base.PolicyProtocol`:
``act(observation, action_mask) -> int`` and ``reset(seed=None)`` (the evaluator also accepts a
``reset()`` without the seed, see :func:`reset_policy`).
"""

from __future__ import annotations

import importlib
from typing import Any

from .base import Policy, PolicyProtocol, reset_policy

__all__ = ["Policy", "PolicyProtocol", "get", "available", "register", "reset_policy"]

# name -> "module:Class"; modules are imported only when a policy is asked for.
_REGISTRY: dict[str, str] = {
    "first-fit": "deeppack.policies.simple:FirstFit",
    "max-contact": "deeppack.policies.simple:MaxContact",
    "random": "deeppack.policies.simple:RandomPolicy",
    "shelf": "deeppack.policies.shelf:ShelfFirstFit",
    "shelf-next-fit": "deeppack.policies.shelf:ShelfNextFit",
    "skyline": "deeppack.policies.skyline:SkylineBL",
    "maxrects-bssf": "deeppack.policies.maxrects:MaxRectsBSSF",
    "maxrects-bl": "deeppack.policies.maxrects:MaxRectsBL",
    "maxrects-cp": "deeppack.policies.maxrects:MaxRectsCP",
    "guillotine-bssf-sas": "deeppack.policies.guillotine:GuillotineBssfSas",
}


def register(name: str, target: str) -> None:
    """Register a policy class under ``name``; ``target`` is ``"module:Class"``."""
    _REGISTRY[name] = target


def _resolve(target: str) -> type:
    module, cls = target.split(":")
    return getattr(importlib.import_module(module), cls)


def get(name: str, **kwargs: Any) -> PolicyProtocol:
    """A fresh policy by name. ``agent:NAME`` loads a trained model (``deeppack.load(NAME)``)."""
    if name.startswith("agent:"):
        from .. import load

        return load(name[len("agent:") :], **kwargs)
    if name not in _REGISTRY:
        raise ValueError(
            f"unknown policy {name!r}; known: {', '.join(sorted(_REGISTRY))}, or agent:MODEL"
        )
    return _resolve(_REGISTRY[name])(**kwargs)


def available() -> dict[str, str]:
    """``{name: one-line description}`` of every registered policy, sorted by name."""
    return {name: _resolve(t).description for name, t in sorted(_REGISTRY.items())}
