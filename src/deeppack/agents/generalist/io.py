"""Generalist model files: safetensors weights beside a JSON file (format
``deeppack-generalist-v1``) with the config and metadata; every field and tensor shape is checked
before any weight is read."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from ...fileio import atomic_write_bytes
from ...limits import MAX_MODEL_SCALE
from ..afterstate.io import model_files, read_model_json, read_tensors
from .net import ConvValueNet, GeneralistConfig
from .policy import GeneralistPolicy

FORMAT = "deeppack-generalist-v1"
"""The ``format`` field of a generalist model's JSON file."""

MAX_CHANNELS = 1024
"""The widest convolution a model file may ask for."""

FIELDS = ("format", "net", "meta")
"""The top-level fields of a generalist model's JSON file (no other is read, so none other is
accepted: a ``weights`` path, for one, would be ignored silently)."""


def _stem(path: str | Path) -> Path:
    path = Path(path)
    return path.with_suffix("") if path.suffix in (".json", ".safetensors") else path


def is_generalist(path: str | Path) -> bool:
    """Whether ``path`` (``.json``, ``.safetensors`` or the stem) is a generalist model."""
    js = _stem(path).with_suffix(".json")
    try:
        return js.is_file() and read_model_json(js).get("format") == FORMAT
    except (OSError, ValueError):
        return False


def save_generalist(net: ConvValueNet, path: str | Path, meta: dict | None = None) -> Path:
    """Write the weights and the config + ``meta`` atomically; returns the JSON path."""
    from safetensors.numpy import save

    stem = _stem(path)
    atomic_write_bytes(stem.with_suffix(".safetensors"), save(net.tensors()))
    cfg = asdict(net.config)
    doc = {"format": FORMAT, "net": cfg, "meta": meta or {}}
    atomic_write_bytes(stem.with_suffix(".json"), (json.dumps(doc, indent=2) + "\n").encode())
    return stem.with_suffix(".json")


def check_config(d: object, where: str) -> GeneralistConfig:
    """A :class:`GeneralistConfig` from a model file's ``net`` object, every field checked.

    Raises:
        ValueError: naming ``where`` and the field.
    """
    from ...limits import MAX_HIDDEN, MAX_LAYERS, check_finite

    if not isinstance(d, dict):
        raise ValueError(f"{where}: 'net' must be an object, got {d!r:.60}")
    unknown = set(d) - set(GeneralistConfig.__dataclass_fields__)
    if unknown:
        raise ValueError(f"{where}: unknown net fields {sorted(unknown)}")
    base = GeneralistConfig()
    out: dict[str, Any] = {}
    for name, hi in (("channels", MAX_CHANNELS), ("hidden", MAX_HIDDEN)):
        v = d.get(name, list(getattr(base, name)))
        if (
            not isinstance(v, (list, tuple))
            or not 1 <= len(v) <= MAX_LAYERS
            or any(isinstance(x, bool) or not isinstance(x, int) or not 1 <= x <= hi for x in v)
        ):
            raise ValueError(
                f"{where}: net {name} must be a list of 1 .. {MAX_LAYERS} integers in 1 .. {hi}, "
                f"got {v!r:.60}"
            )
        out[name] = tuple(v)
    coords = d.get("coords", base.coords)
    if not isinstance(coords, bool):
        raise ValueError(f"{where}: net coords must be true or false, got {coords!r:.20}")
    out["coords"] = coords
    top_k = d.get("top_k", base.top_k)
    if isinstance(top_k, bool) or not isinstance(top_k, int) or not 0 <= top_k <= 4096:
        raise ValueError(f"{where}: net top_k must be an integer in 0 .. 4096, got {top_k!r}")
    out["top_k"] = top_k
    try:
        for name, lo in (
            ("prior", 0.0),
            ("residual_scale", 0.0),
            ("column_bias", -MAX_MODEL_SCALE),
            ("skip_margin", 0.0),
        ):
            value = d.get(name, getattr(base, name))
            out[name] = check_finite(f"net {name}", value, lo, MAX_MODEL_SCALE)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    return GeneralistConfig(**out)


def check_parameters(cfg: GeneralistConfig, where: str) -> None:
    """Refuse a config whose tensors would hold more than ``MAX_PARAMETERS`` numbers, before
    any of them is read or built."""
    from ...limits import MAX_PARAMETERS

    n_params = sum(int(np.prod(s)) for s in cfg.shapes().values())
    if n_params > MAX_PARAMETERS:
        raise ValueError(f"{where}: the config claims {n_params} parameters, over {MAX_PARAMETERS}")


def load_generalist(
    path: str | Path, name: str | None = None, symmetry: str | None = None
) -> GeneralistPolicy:
    """Load a generalist model as a :class:`GeneralistPolicy` (any bin), averaging over the
    frames ``symmetry`` names (``"none"`` or ``"transpose"``; default: the file's
    ``meta["symmetry"]``, else ``"none"``).

    Raises:
        FileNotFoundError: a file of the pair is missing.
        ValueError: not a generalist model, a bad config field, missing, extra, misshapen or
            non-finite tensors.
    """
    js, st = model_files(path, "generalist")
    doc = read_model_json(js)
    if doc.get("format") != FORMAT:
        raise ValueError(f"{js} is not a generalist model (format {doc.get('format')!r})")
    unknown = sorted(set(doc) - set(FIELDS))
    if unknown:
        raise ValueError(
            f"{js}: unknown fields {unknown[:3]}; a generalist model has {', '.join(FIELDS)}"
        )
    cfg = check_config(doc.get("net"), str(js))
    meta = doc.get("meta", {})
    if not isinstance(meta, dict):
        raise ValueError(f"{js}: 'meta' must be an object")
    check_parameters(cfg, str(js))
    tensors = read_tensors(st, js, cfg.shapes())
    if symmetry is None:
        symmetry = meta.get("symmetry", "none")
    return GeneralistPolicy(
        ConvValueNet(cfg, tensors), name=name or js.stem, meta=meta, symmetry=symmetry
    )
