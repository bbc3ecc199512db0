"""Checkpoint and model files: safetensors for tensors, JSON for everything else, no pickle.

Two kinds of files:

- A **model**: ``NAME.safetensors`` (the Q-network's weights) beside ``NAME.json``
  (``format: "deeppack-model"``, the full config, the bin size, the step, measured figures).
  This is what ships in ``deeppack/models/`` and what :func:`deeppack.load` reads.
- A **training checkpoint**, in a run directory: ``checkpoint.json`` (``format:
  "deeppack-checkpoint"``: config, bin, step, schedule state, metrics, optimizer hyper-state, RNG
  states, the episodes in flight) naming ``weights-STEP.safetensors`` (online network) and
  ``state-STEP.safetensors`` (target network, Adam moments, replay arrays).

Every file is written atomically (a temporary file in the same directory, then ``os.replace``),
and ``checkpoint.json`` is written last, so a run killed at any moment leaves the previous
checkpoint intact and consistent; older step files are deleted only after the new
``checkpoint.json`` is in place.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from ...fileio import atomic_write_bytes
from .config import NetworkConfig

MODEL_FORMAT = "deeppack-model"
CHECKPOINT_FORMAT = "deeppack-checkpoint"
FORMAT_VERSION = 1


def write_json(path: Path, obj: Any) -> None:
    """Atomically write ``obj`` as indented JSON."""
    atomic_write_bytes(path, (json.dumps(obj, indent=2) + "\n").encode())


def write_tensors(path: Path, tensors: dict[str, torch.Tensor]) -> None:
    """Atomically write tensors as safetensors (made contiguous, moved to the CPU)."""
    flat = {k: v.detach().to("cpu").contiguous() for k, v in tensors.items()}
    atomic_write_bytes(path, st_save(flat))


def read_json(path: Path, expected_format: str) -> dict[str, Any]:
    """Read a deeppack JSON file, or raise ``ValueError`` saying what is wrong with it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such file: {path}")
    try:
        meta = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path} is not a valid deeppack JSON file (corrupt?): {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != expected_format:
        raise ValueError(f"{path} is not a {expected_format!r} file")
    return meta


def read_tensors(path: Path) -> dict[str, torch.Tensor]:
    """Read a safetensors file, or raise ``ValueError`` if it is corrupt or not safetensors."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such file: {path}")
    try:
        return st_load(path.read_bytes())
    except (SafetensorError, ValueError, RuntimeError) as exc:
        raise ValueError(f"{path} is not a readable safetensors file (corrupt?): {exc}") from None


# -------------------------------------------------------------------------------------- models


def save_model(stem: Path, weights: dict[str, torch.Tensor], meta: dict[str, Any]) -> Path:
    """Write ``STEM.safetensors`` and ``STEM.json``; returns the JSON path.

    ``meta`` must hold ``config`` (a :meth:`TrainConfig.to_dict`) and ``bin`` (``[W, H]``).
    """
    stem = Path(stem)
    write_tensors(stem.with_suffix(".safetensors"), weights)
    meta = {"format": MODEL_FORMAT, "version": FORMAT_VERSION, **meta}
    meta["weights"] = stem.with_suffix(".safetensors").name
    write_json(stem.with_suffix(".json"), meta)
    return stem.with_suffix(".json")


def model_files(path: Path) -> tuple[dict[str, Any], Path]:
    """``(meta, weights_path)`` for a model path (``.json``, ``.safetensors`` or the stem) or a
    run directory (its latest checkpoint's weights; a vectorised run's best validated model,
    ``model.json``, once written)."""
    path = Path(path)
    if path.is_dir():
        meta = read_json(path / "checkpoint.json", CHECKPOINT_FORMAT)
        if (
            meta.get("trainer") != "deeppack.training.dqn_vec"
            or not (path / "model.json").is_file()
        ):
            return meta, path / meta["weights"]
        path = path / "model.json"
    stem = path.with_suffix("") if path.suffix in (".json", ".safetensors") else path
    json_path = stem.with_suffix(".json")
    if not json_path.is_file():
        raise FileNotFoundError(f"no model at {path} (looked for {json_path})")
    meta = read_json(json_path, MODEL_FORMAT)
    return meta, json_path.parent / meta.get("weights", stem.with_suffix(".safetensors").name)


# --------------------------------------------------------------------------------- checkpoints


def save_checkpoint(
    run_dir: Path,
    step: int,
    weights: dict[str, torch.Tensor],
    state: dict[str, torch.Tensor],
    meta: dict[str, Any],
) -> None:
    """Write one training checkpoint atomically (see the module docstring)."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    weights_name, state_name = f"weights-{step}.safetensors", f"state-{step}.safetensors"
    write_tensors(run_dir / weights_name, weights)
    write_tensors(run_dir / state_name, state)
    meta = {"format": CHECKPOINT_FORMAT, "version": FORMAT_VERSION, **meta}
    meta.update(step=step, weights=weights_name, state=state_name)
    write_json(run_dir / "checkpoint.json", meta)
    for old in (*run_dir.glob("weights-*.safetensors"), *run_dir.glob("state-*.safetensors")):
        if old.name not in (weights_name, state_name):
            old.unlink(missing_ok=True)


def load_checkpoint(
    run_dir: Path,
) -> tuple[dict[str, Any], dict[str, torch.Tensor], dict[str, torch.Tensor]]:
    """``(meta, weights, state)`` of the latest checkpoint in ``run_dir``."""
    run_dir = Path(run_dir)
    meta = read_json(run_dir / "checkpoint.json", CHECKPOINT_FORMAT)
    return meta, read_tensors(run_dir / meta["weights"]), read_tensors(run_dir / meta["state"])


def check_compatible(meta: dict[str, Any], width: int, height: int, network: dict) -> None:
    """Refuse a checkpoint or model made for another bin size or another network.

    Raises:
        ValueError: naming what differs.
    """
    src = meta.get("source", "checkpoint")
    W, H = meta["bin"]
    if (width, height) != (W, H):
        raise ValueError(
            f"{src} is for a {W} x {H} bin, not {width} x {height}; "
            f"train or load a {width} x {height} model"
        )
    # a field added to NetworkConfig after the file was written takes its default
    saved = {**json.loads(json.dumps(asdict(NetworkConfig()))), **meta["config"]["network"]}
    network = json.loads(json.dumps(network))  # tuples as lists, as in the saved JSON
    diff = sorted(k for k in set(saved) | set(network) if saved.get(k) != network.get(k))
    if diff:
        detail = ", ".join(f"{k}: {saved.get(k)!r} vs {network.get(k)!r}" for k in diff)
        raise ValueError(f"{src} was made for another network ({detail})")
