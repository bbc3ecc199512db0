"""Policies by name: ``deeppack.policies.get("max-contact")``, ``get("agent:paper-5x5")``.

Every policy follows :class:`~deeppack.policies.base.PolicyProtocol`:
``act(observation, action_mask) -> int`` and ``reset(seed=None)`` (the evaluator also accepts a
``reset()`` without the seed, see :func:`reset_policy`).
"""

from __future__ import annotations

import contextlib
import importlib
from typing import Any

from .base import Policy, PolicyProtocol, reset_policy

__all__ = [
    "Policy",
    "PolicyProtocol",
    "ROTATING",
    "get",
    "available",
    "register",
    "reset_policy",
    "turning",
]

# name -> "module:Class"; modules are imported only when a policy is asked for.
_REGISTRY: dict[str, str] = {
    "first-fit": "deeppack.policies.simple:FirstFit",
    "max-contact": "deeppack.policies.simple:MaxContact",
    "bottom-left-fill": "deeppack.policies.simple:BottomLeftFill",
    "random": "deeppack.policies.simple:RandomPolicy",
    "shelf": "deeppack.policies.shelf:ShelfFirstFit",
    "shelf-next-fit": "deeppack.policies.shelf:ShelfNextFit",
    "skyline": "deeppack.policies.skyline:SkylineBL",
    "maxrects-bssf": "deeppack.policies.maxrects:MaxRectsBSSF",
    "maxrects-bl": "deeppack.policies.maxrects:MaxRectsBL",
    "maxrects-cp": "deeppack.policies.maxrects:MaxRectsCP",
    "guillotine-bssf-sas": "deeppack.policies.guillotine:GuillotineBssfSas",
    # the env's stream options (lookahead=k, buffer=k, bins=m): deeppack.policies.stream
    "lookahead-max-contact": "deeppack.policies.stream:LookaheadMaxContact",
    "lookahead-maxrects-bssf": "deeppack.policies.stream:LookaheadBSSF",
    "lookahead-columns": "deeppack.policies.stream:LookaheadColumns",
    "buffer-largest-area": "deeppack.policies.stream:BufferLargestArea",
    "buffer-bssf": "deeppack.policies.stream:BufferBSSF",
    "buffer-max-contact": "deeppack.policies.stream:BufferMaxContact",
    "buffer-columns": "deeppack.policies.stream:BufferColumns",
    "bins-next-fit": "deeppack.policies.stream:BinsNextFit",
    "bins-first-fit": "deeppack.policies.stream:BinsFirstFit",
    "bins-best-fit": "deeppack.policies.stream:BinsBestFit",
    "bins-max-contact": "deeppack.policies.stream:BinsMaxContact",
    "columns": "deeppack.policies.columns:Columns",
}


ROTATING = (
    "maxrects-bssf",
    "maxrects-bl",
    "maxrects-cp",
    "skyline",
    "guillotine-bssf-sas",
    "shelf",
    "shelf-next-fit",
)
"""Heuristics that turn items when asked: ``get(NAME, rotation=True)`` or the name ``NAME-rot``
(the same policy). They then need an env with ``rotation=True``. First fit, max contact, random
and the agents need neither: they turn items whenever the env allows it."""


def register(name: str, target: str) -> None:
    """Register a policy class under ``name``; ``target`` is ``"module:Class"``."""
    _REGISTRY[name] = target


def _resolve(target: str) -> type:
    module, cls = target.split(":")
    return getattr(importlib.import_module(module), cls)


def get(name: str, **kwargs: Any) -> PolicyProtocol:
    """A fresh policy by name.

    - a registered name (``available()`` lists them), e.g. ``"max-contact"``;
    - ``agent:NAME`` loads a trained model (``deeppack.load(NAME)``); ``lookahead-agent:NAME``,
      ``buffer-agent:NAME`` and ``bins-agent:NAME`` the strong model ``NAME`` for the env's
      stream options (:mod:`deeppack.agents.afterstate.stream`); each may end in load options,
      ``#KEY=VALUE`` each (``agent:rot-10x10#symmetry=transpose``, ``agent:10x10#skip_margin=0``;
      values are read by :func:`option_value`), which is how the command line passes them;
    - ``onnx:PATH`` runs a model exported by ``deeppack export MODEL --onnx PATH`` with
      onnxruntime (:func:`deeppack.agents.onnx_policy.load_onnx`);
    - ``module:Class`` or ``path/to/file.py:Class`` builds a user's policy class (any class with
      ``act(observation, action_mask)`` and ``reset(seed=None)``), with ``kwargs``.
    """
    if "#" in name and "agent:" in name.partition("#")[0] and not _a_path(name):
        return _with_options(name, kwargs)
    if name.startswith("agent:"):
        from .. import load

        return load(name[len("agent:") :], **kwargs)
    if name.startswith("onnx:"):
        from ..agents.onnx_policy import load_onnx

        if kwargs:
            raise ValueError(f"{name}: an exported model takes no options, got {sorted(kwargs)}")
        return load_onnx(name[len("onnx:") :], name=name)
    kind, _, model = name.partition("-agent:")
    if model and kind in ("lookahead", "buffer", "bins"):  # the strong agent on a stream option
        from ..agents.afterstate.stream import stream_agent

        return stream_agent(kind, model, **kwargs)
    if ":" in name and name not in _REGISTRY:
        return _outside(name, **kwargs)
    if name.endswith("-rot") and name[: -len("-rot")] in ROTATING and name not in _REGISTRY:
        if kwargs.pop("rotation", True) is not True:
            raise ValueError(f"policy {name!r} turns items; rotation=False contradicts the name")
        return _resolve(_REGISTRY[name[: -len("-rot")]])(rotation=True, **kwargs)
    if name not in _REGISTRY:
        raise ValueError(
            f"unknown policy {name!r}; known: {', '.join(sorted(_REGISTRY))}, NAME-rot for "
            f"{', '.join(ROTATING)}, agent:MODEL (lookahead-agent:, buffer-agent:, "
            "bins-agent:MODEL) or onnx:PATH"
        )
    return _resolve(_REGISTRY[name])(**kwargs)


def option_value(text: str) -> bool | int | float | str:
    """A load option's value from its text: ``true`` / ``false``, an int (``top_k=5``), a float
    (``skip_margin=0.01``), else the text itself (``symmetry=d4``)."""
    if text in ("true", "false"):
        return text == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _a_path(spec: str) -> bool:
    """Whether the model named after ``agent:`` is a file as it is (a path may hold a ``#``)."""
    from pathlib import Path

    target = Path(spec.partition("agent:")[2])
    return target.exists() or target.with_suffix(".json").exists()


def _with_options(spec: str, kwargs: dict) -> PolicyProtocol:
    """``agent:NAME#KEY=VALUE...`` (or a stream agent's): the agent loaded with those options,
    named by the whole spec; one-line errors for a malformed or repeated option."""
    head, _, _ = spec.partition("#")
    options: dict[str, Any] = {}
    for opt in spec.split("#")[1:]:
        key, eq, text = opt.partition("=")
        if not eq or not key.isidentifier() or not text:
            raise ValueError(f"policy {spec!r:.80}: a load option is #KEY=VALUE, got {opt!r:.40}")
        if key in options or key in kwargs:
            raise ValueError(f"policy {spec!r:.80}: option {key!r} given twice")
        options[key] = option_value(text)
    policy = get(head, **kwargs, **options)
    with contextlib.suppress(AttributeError):
        policy.name = spec
    return policy


def _outside(spec: str, **kwargs: Any) -> PolicyProtocol:
    """A user's policy from ``module:Class`` or ``file.py:Class``; one-line errors."""
    import importlib.util
    import sys
    from pathlib import Path

    where, _, cls_name = spec.rpartition(":")
    if not where or not cls_name.isidentifier():
        raise ValueError(f"policy {spec!r}: expected module:Class or path/to/file.py:Class")
    try:
        if where.endswith(".py"):
            path = Path(where).resolve()
            if not path.is_file():
                raise ValueError(f"policy {spec!r}: no file {where}")
            mod_name = f"deeppack_user_policy_{abs(hash(str(path)))}"
            module = sys.modules.get(mod_name)
            if module is None:
                loader = importlib.util.spec_from_file_location(mod_name, path)
                assert loader is not None and loader.loader is not None
                module = importlib.util.module_from_spec(loader)
                sys.modules[mod_name] = module
                loader.loader.exec_module(module)
        else:
            module = importlib.import_module(where)
    except ValueError:
        raise
    except Exception as exc:  # the user's module failed to import: say so in one line
        why = f"{type(exc).__name__}: {exc}".splitlines()[0]
        raise ValueError(f"policy {spec!r}: cannot import {where}: {why}") from None
    cls = getattr(module, cls_name, None)
    if cls is None:
        raise ValueError(f"policy {spec!r}: {where} has no {cls_name}")
    try:
        policy = cls(**kwargs)
    except Exception as exc:
        why = f"{type(exc).__name__}: {exc}".splitlines()[0]
        raise ValueError(f"policy {spec!r}: {cls_name}() failed: {why}") from None
    if not callable(getattr(policy, "act", None)):
        raise ValueError(f"policy {spec!r}: {cls_name} has no act(observation, action_mask)")
    if not isinstance(getattr(policy, "name", None), str):
        with contextlib.suppress(AttributeError):  # a read-only name: the tables use the spec
            policy.name = spec
    return policy


def available() -> dict[str, str]:
    """``{name: one-line description}`` of every registered policy, sorted by name (the
    ``-rot`` names are :func:`turning`'s)."""
    return {name: _resolve(t).description for name, t in sorted(_REGISTRY.items())}


def turning() -> dict[str, str]:
    """``{NAME-rot: one-line description}`` for the heuristics of :data:`ROTATING`: the names
    that turn items and need an env with ``rotation=True``."""
    return {
        f"{name}-rot": _resolve(_REGISTRY[name]).description + "; turns items (rotation=True)"
        for name in ROTATING
    }
