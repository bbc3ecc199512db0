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


def read_model_json(path: str | Path) -> dict[str, Any]:
    """A model's JSON file as a dict, bounded: at most :data:`~deeppack.limits.MAX_JSON_BYTES`,
    UTF-8, not nested too deep, a JSON object.

    Raises:
        ValueError: naming the file and what is wrong with it.
    """
    from ...limits import MAX_JSON_BYTES

    path = Path(path)
    size = path.stat().st_size
    if size > MAX_JSON_BYTES:
        raise ValueError(f"{path}: {size} bytes, more than a model file's {MAX_JSON_BYTES}")
    try:
        doc = json.loads(path.read_bytes().decode("utf-8"))
    except RecursionError:
        raise ValueError(f"{path}: not a model file (JSON nested too deep)") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path} is not a valid deeppack JSON file (corrupt?): {exc}") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: a model file is a JSON object, got a {type(doc).__name__}")
    return doc


def is_strong_checkpoint(path: str | Path) -> bool:
    """Whether ``path`` (``.json``, ``.safetensors`` or the stem) is a strong-agent model."""
    js = _stem(path).with_suffix(".json")
    if not js.is_file():
        return False
    try:
        return read_model_json(js).get("format") == FORMAT
    except (OSError, ValueError):
        return False


def check_net_config(d: object, where: str) -> StrongNetConfig:
    """A :class:`StrongNetConfig` from a model file's ``net`` dict, every field checked (type,
    range, finite) against :mod:`deeppack.limits` before anything is built.

    Raises:
        ValueError: naming ``where`` and the field.
    """
    from ...limits import MAX_HIDDEN, MAX_LAYERS, MAX_MODEL_SCALE, check_bin, check_finite

    if not isinstance(d, dict):
        raise ValueError(f"{where}: 'net' must be an object, got {d!r:.60}")
    known = set(StrongNetConfig.__dataclass_fields__)
    if set(d) - known:
        raise ValueError(f"{where}: unknown net fields {sorted(set(d) - known)}")
    cfg = StrongNetConfig()
    out: dict[str, Any] = {}
    try:
        out["width"], out["height"] = check_bin(
            d.get("width", cfg.width), d.get("height", cfg.height), "net bin"
        )
        hidden = d.get("hidden", list(cfg.hidden))
        if not isinstance(hidden, (list, tuple)) or len(hidden) > MAX_LAYERS:
            raise ValueError(f"net hidden must be a list of at most {MAX_LAYERS} widths")
        for h in hidden:
            if isinstance(h, bool) or not isinstance(h, int) or not 1 <= h <= MAX_HIDDEN:
                raise ValueError(
                    f"net hidden widths must be integers in 1 .. {MAX_HIDDEN}, got {hidden!r}"
                )
        out["hidden"] = tuple(hidden)
        for name in ("history", "perimeter"):
            v = d.get(name, getattr(cfg, name))
            if not isinstance(v, bool):
                raise ValueError(f"net {name} must be true or false, got {v!r}")
            out[name] = v
        top_k = d.get("top_k", cfg.top_k)
        if isinstance(top_k, bool) or not isinstance(top_k, int) or top_k < 0:
            raise ValueError(f"net top_k must be an integer >= 0 (0 = all), got {top_k!r}")
        out["top_k"] = top_k
        top = MAX_MODEL_SCALE  # larger ones overflow the float32 lookahead
        out["prior"] = check_finite("net prior", d.get("prior", cfg.prior), 0.0, top)
        out["residual_scale"] = check_finite(
            "net residual_scale", d.get("residual_scale", cfg.residual_scale), 0.0, top
        )
        out["column_bias"] = check_finite(
            "net column_bias", d.get("column_bias", cfg.column_bias), -top, top
        )
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    if out["prior"] and not out["perimeter"]:
        raise ValueError(f"{where}: a perimeter prior needs the perimeter input (perimeter=true)")
    return StrongNetConfig(**out)


def _expected_shapes(cfg: StrongNetConfig, prefix: str) -> dict[str, tuple[int, ...]]:
    sizes = [cfg.n_features, *cfg.hidden, 1]
    out = {}
    for i in range(len(sizes) - 1):
        out[f"{prefix}layers.{i}.weight"] = (sizes[i], sizes[i + 1])
        out[f"{prefix}layers.{i}.bias"] = (sizes[i + 1],)
    return out


def model_files(path: str | Path, kind: str) -> tuple[Path, Path]:
    """``(JSON, safetensors)`` paths of a model (``.json``, ``.safetensors`` or the stem).

    Raises:
        FileNotFoundError: one of the pair is missing (``kind`` names the model kind).
    """
    stem = _stem(path)
    js, st = stem.with_suffix(".json"), stem.with_suffix(".safetensors")
    for p in (js, st):
        if not p.is_file():
            raise FileNotFoundError(f"{kind} model file {p} not found")
    return js, st


def read_tensors(
    st: Path,
    js: Path,
    expected: dict[str, tuple[int, ...]],
    missing_hint: str = "",
    shape_hint: str = "",
    extra_hint: str = "",
) -> dict[str, np.ndarray]:
    """The tensors of a safetensors file, checked against ``expected`` names and shapes from
    the header before any tensor is read, then each for a float dtype and finite values.

    Raises:
        ValueError: naming the file and the tensor (the hints say what the config implies).
    """
    from safetensors import safe_open
    from safetensors.numpy import load_file

    try:  # the header only: names and shapes, checked before any tensor is read
        with safe_open(str(st), framework="np") as fh:
            names = list(fh.keys())  # noqa: SIM118 (a safe_open handle is not a dict)
            shapes = {k: tuple(fh.get_slice(k).get_shape()) for k in names}
    except Exception as e:  # safetensors raises its own error types for corrupt files
        raise ValueError(f"{st}: not a readable safetensors file ({e})") from None
    missing = [k for k in expected if k not in shapes]
    if missing:
        raise ValueError(
            f"{st}: missing tensors {missing[:3]} for the config in {js}{missing_hint}"
        )
    extra = sorted(set(shapes) - set(expected))
    if extra:
        raise ValueError(f"{st}: tensors {extra[:3]} not in the config of {js}{extra_hint}")
    for k, shape in expected.items():
        if shapes[k] != shape:
            raise ValueError(
                f"{st}: {k} has shape {shapes[k]}, the config in {js} needs {shape}{shape_hint}"
            )
    try:
        tensors = load_file(str(st))
    except Exception as e:
        raise ValueError(f"{st}: not a readable safetensors file ({e})") from None
    for k, t in tensors.items():
        if t.dtype.kind != "f":
            raise ValueError(f"{st}: {k} is {t.dtype}, not a float tensor")
        if not np.isfinite(t).all():
            raise ValueError(f"{st}: {k} holds NaN or infinite values")
    return tensors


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
    from ...limits import MAX_MEMBERS, MAX_PARAMETERS

    js, st = model_files(path, "strong")
    doc = read_model_json(js)
    if doc.get("format") != FORMAT:
        raise ValueError(f"{js} is not a strong-agent model (format {doc.get('format')!r})")
    if "net" not in doc:
        raise ValueError(f"{js}: no 'net' (the network's config) in the model file")
    cfg_d = dict(doc["net"]) if isinstance(doc["net"], dict) else doc["net"]
    for k, v in overrides.items():
        if k not in ("top_k",):
            raise ValueError(f"cannot override {k!r} at load time")
        if isinstance(cfg_d, dict):
            cfg_d[k] = v
    cfg = check_net_config(cfg_d, str(js))
    n_members = doc.get("members", 1)
    if (
        not isinstance(n_members, int)
        or isinstance(n_members, bool)
        or not 1 <= n_members <= MAX_MEMBERS
    ):
        raise ValueError(
            f"{js}: 'members' must be an integer in 1 .. {MAX_MEMBERS}, got {n_members!r}"
        )
    meta = doc.get("meta", {})
    if not isinstance(meta, dict):
        raise ValueError(f"{js}: 'meta' must be an object")
    prefixes = [f"members.{j}." for j in range(n_members)] if n_members > 1 else [""]
    expected: dict[str, tuple[int, ...]] = {}
    for prefix in prefixes:
        expected.update(_expected_shapes(cfg, prefix))
    n_params = sum(int(np.prod(s)) for s in expected.values())
    if n_params > MAX_PARAMETERS:
        raise ValueError(
            f"{js}: the config claims {n_params} parameters, more than {MAX_PARAMETERS}"
        )
    tensors = read_tensors(
        st,
        js,
        expected,
        f" ({n_members} member{'s' if n_members > 1 else ''})",
        f" (a {cfg.width} x {cfg.height} bin, hidden {list(cfg.hidden)})",
        " (members?)",
    )
    n = len(cfg.hidden) + 1
    nets = []
    for prefix in prefixes:
        keys = [(f"{prefix}layers.{i}.weight", f"{prefix}layers.{i}.bias") for i in range(n)]
        nets.append(ValueNet(cfg, [(tensors[a], tensors[b]) for a, b in keys]))
    return StrongPolicy(nets, name=name or js.stem, meta=meta)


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
