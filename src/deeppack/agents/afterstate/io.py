"""Strong-model files: weights in safetensors (read with ``safetensors.numpy``, no torch) beside
a JSON file with the config, bin size and figures; and the models shipped with the package.

A single net is stored as ``layers.I.weight`` / ``layers.I.bias`` tensors (``weight`` of shape
``(in, out)``); an ensemble as ``members.J.layers.I.*`` with ``"members": n`` in the JSON.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from ...fileio import atomic_write_bytes
from .config import StrongNetConfig
from .net import ValueNet, check_members
from .policy import StrongPolicy

FORMAT = "deeppack-strong-v1"
"""The ``format`` field of a strong model's JSON file."""

MODELS_DIR = Path(__file__).resolve().parent.parent.parent / "models"
"""Where the shipped models live (``deeppack/models/``)."""


def _stem(path: str | Path) -> Path:
    """``path`` without a ``.json`` / ``.safetensors`` suffix."""
    path = Path(path)
    return path.with_suffix("") if path.suffix in (".json", ".safetensors") else path


def save_model(
    net: ValueNet | Sequence[ValueNet] | StrongPolicy,
    path: str | Path,
    meta: dict | None = None,
    dtype: type = np.float32,
) -> Path:
    """Write the weights (safetensors) and config + metadata (JSON) atomically.

    Args:
        net: one net, an ensemble (a list of nets with one config), or a :class:`StrongPolicy`
            (its nets, and its metadata updated with ``meta``).
        path: ``.json``, ``.safetensors`` or the common stem.
        meta: metadata for the JSON file.
        dtype: the stored float type; ``np.float16`` halves the file (:class:`ValueNet` computes
            in float32 whatever the file holds).

    Returns:
        The JSON path.
    """
    from safetensors.numpy import save

    if isinstance(net, StrongPolicy):
        net, meta = net.nets, {**net.meta, **(meta or {})}
    nets = check_members(list(net) if isinstance(net, (list, tuple)) else [net])
    stem = _stem(path)
    tensors = {}
    for j, member in enumerate(nets):
        prefix = f"members.{j}." if len(nets) > 1 else ""
        for i, (w, b) in enumerate(member.weights):
            tensors[f"{prefix}layers.{i}.weight"] = np.ascontiguousarray(w, dtype)
            tensors[f"{prefix}layers.{i}.bias"] = np.ascontiguousarray(b, dtype)
    atomic_write_bytes(stem.with_suffix(".safetensors"), save(tensors))
    cfg = asdict(nets[0].config)
    cfg["hidden"] = list(cfg["hidden"])
    doc = {"format": FORMAT, "net": cfg, "meta": meta or {}}
    if len(nets) > 1:
        doc["members"] = len(nets)
    atomic_write_bytes(stem.with_suffix(".json"), (json.dumps(doc, indent=2) + "\n").encode())
    return stem.with_suffix(".json")


def is_strong_checkpoint(path: str | Path) -> bool:
    """Whether ``path`` (``.json``, ``.safetensors`` or the stem) is a strong-agent model."""
    js = _stem(path).with_suffix(".json")
    if not js.is_file():
        return False
    try:
        return json.loads(js.read_text()).get("format") == FORMAT
    except (OSError, json.JSONDecodeError):
        return False


def load_model(path: str | Path, name: str | None = None, **overrides: Any) -> StrongPolicy:
    """Load a strong model written by :func:`save_model` as a :class:`StrongPolicy`.

    Args:
        path: ``.json``, ``.safetensors`` or the common stem.
        name: the policy's name (default: the file stem).
        overrides: net-config fields to change at load time (only ``top_k`` is safe).

    Raises:
        FileNotFoundError: a file of the pair is missing.
        ValueError: not a strong model, unknown config fields, corrupt or mismatched weights.
    """
    from safetensors.numpy import load_file

    stem = _stem(path)
    js, st = stem.with_suffix(".json"), stem.with_suffix(".safetensors")
    for p in (js, st):
        if not p.is_file():
            raise FileNotFoundError(f"strong model file {p} not found")
    doc = json.loads(js.read_text())
    if doc.get("format") != FORMAT:
        raise ValueError(f"{js} is not a strong-agent model (format {doc.get('format')!r})")
    cfg_d = dict(doc["net"])
    cfg_d["hidden"] = tuple(cfg_d["hidden"])
    known = set(StrongNetConfig.__dataclass_fields__)
    if set(cfg_d) - known:
        raise ValueError(f"{js}: unknown net fields {sorted(set(cfg_d) - known)}")
    for k, v in overrides.items():
        if k not in ("top_k",):
            raise ValueError(f"cannot override {k!r} at load time")
        cfg_d[k] = v
    cfg = StrongNetConfig(**cfg_d)
    try:
        tensors = load_file(str(st))
    except Exception as e:  # safetensors raises its own error types for corrupt files
        raise ValueError(f"{st}: not a readable safetensors file ({e})") from None
    n = len(cfg.hidden) + 1
    n_members = doc.get("members", 1)
    if not isinstance(n_members, int) or isinstance(n_members, bool) or n_members < 1:
        raise ValueError(f"{js}: 'members' must be a positive integer, got {n_members!r}")
    prefixes = [f"members.{j}." for j in range(n_members)] if n_members > 1 else [""]
    nets = []
    for prefix in prefixes:
        keys = [(f"{prefix}layers.{i}.weight", f"{prefix}layers.{i}.bias") for i in range(n)]
        missing = [k for pair in keys for k in pair if k not in tensors]
        if missing:
            raise ValueError(f"{st}: missing tensors {missing[:3]} for the config in {js}")
        nets.append(ValueNet(cfg, [(tensors[a], tensors[b]) for a, b in keys]))
    return StrongPolicy(nets, name=name or stem.name, meta=doc.get("meta", {}))


def combine_models(
    paths: Sequence[str | Path], out: str | Path, meta: dict | None = None, dtype: type = np.float32
) -> Path:
    """Write one ensemble model from several strong models of one config (their members in
    order); ``V`` of the ensemble is the mean of theirs. Returns the JSON path."""
    if len(paths) < 2:
        raise ValueError("combining needs at least two models")
    nets = [m for p in paths for m in load_model(p).nets]
    return save_model(nets, out, meta, dtype)


def shipped(name: str) -> Path | None:
    """The JSON path of a shipped strong model (``"5x5"``), or ``None``."""
    p = MODELS_DIR / f"{name}.json"
    return p if p.is_file() and is_strong_checkpoint(p) else None
