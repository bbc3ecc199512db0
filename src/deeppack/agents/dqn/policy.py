"""A trained Q-network as a policy: :class:`AgentPolicy`, and :func:`load_dqn` to read one from
a model file pair (``.json`` / ``.safetensors`` / their common stem) or a training run directory
(its latest checkpoint). Weights are read with safetensors only.

Names and shipped models are resolved by :func:`deeppack.agents.load`, which calls
:func:`load_dqn` for a DQN file; this module needs torch.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from ...types import ActionCodec
from .checkpoint import check_compatible, model_files, read_tensors
from .config import TrainConfig
from .masks import allowed_actions
from .network import build_network
from .update import masked_argmax


class AgentPolicy:
    """A Q-network acting greedily, in the policy protocol.

    Args:
        net: maps ``(B, 2, H, W)`` uint8 to ``(B, W*H + 1)`` Q-values.
        width, height: the bin it was trained for.
        masked: argmax over feasible actions only (the action mask) instead of all actions.
        skip_only_when_stuck: with ``masked``, skip only when no placement is feasible.
        name: the policy's name in tables.
        meta: the model's JSON metadata (config, figures), kept for inspection.
        compiled: for single decisions, use a traced and frozen TorchScript copy of ``net``
            (about half the per-call overhead on a CPU). It snapshots the weights, so leave it
            off for a network that is still training.
        rotation: the network has ``2*W*H + 1`` outputs (trained with turns allowed); it then
            needs an env with ``rotation=True``. A network without turns acts in such an env
            too, placing items as they arrive (its skip mapped to the env's).
    """

    description = "trained Q-network, greedy"

    def __init__(
        self,
        net: nn.Module,
        width: int,
        height: int,
        masked: bool = False,
        name: str = "agent",
        skip_only_when_stuck: bool = False,
        meta: dict[str, Any] | None = None,
        compiled: bool = False,
        rotation: bool = False,
    ) -> None:
        self.net = net.eval()
        self._device = next(net.parameters()).device
        self.compiled = bool(compiled)
        self._fast: Any = None
        self.width, self.height = int(width), int(height)
        self.rotation = bool(rotation)
        self.codec = ActionCodec(self.width, self.height, self.rotation)
        self.n_actions = self.codec.n
        self.masked = bool(masked)
        self.skip_only_when_stuck = bool(skip_only_when_stuck)
        self.name = name
        self.meta = meta or {}

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: the policy is stateless and deterministic."""

    def _check(self, obs: np.ndarray, batched: bool) -> np.ndarray:
        obs = np.asarray(obs)
        want = (2, self.height, self.width)
        got = obs.shape[1:] if batched else obs.shape
        if obs.ndim != (4 if batched else 3) or tuple(got) != want:
            lead = "(B, " if batched else "("
            raise ValueError(
                f"{self.name} takes observations of shape {lead}2, {self.height}, {self.width}) "
                f"(a {self.width} x {self.height} bin), got {obs.shape}"
            )
        return np.ascontiguousarray(obs, dtype=np.uint8)

    def q_values(self, observations: np.ndarray) -> np.ndarray:
        """Q-values ``(B, W*H + 1)`` float32 for a ``(B, 2, H, W)`` batch."""
        obs = self._check(observations, batched=True)
        with torch.inference_mode():
            x = torch.from_numpy(obs).to(self._device)
            return self.net(x).cpu().numpy()

    def _single(self) -> Any:
        """The module used for one decision: the frozen TorchScript copy when ``compiled``."""
        if not self.compiled:
            return self.net
        if self._fast is None:
            example = torch.ones(1, 2, self.height, self.width, dtype=torch.uint8)
            example = example.to(self._device)
            try:  # torch.jit is deprecated in torch 2.x but still the cheapest per call
                with torch.inference_mode(), warnings.catch_warnings():
                    warnings.simplefilter("ignore", DeprecationWarning)
                    self._fast = torch.jit.freeze(torch.jit.trace(self.net, example))
            except Exception:  # tracing is an optimisation only; fall back to eager
                self._fast = self.net
        return self._fast

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        """The greedy action for one ``(2, H, W)`` observation."""
        obs = self._check(observation, batched=False)
        mask, env_skip = self._env_mask(action_mask)
        net = self._single()
        with torch.inference_mode():
            x = torch.from_numpy(obs)[None].to(self._device)
            q = net(x)[0].cpu()  # (A,)
            if self.masked and mask is not None:
                allowed = self._allowed(mask[None])[0]
                q = q.masked_fill(torch.from_numpy(~allowed), float("-inf"))
            a = int(q.argmax())
        return env_skip if env_skip is not None and a == self.codec.skip else a

    def _env_mask(self, action_mask: np.ndarray | None) -> tuple[np.ndarray | None, int | None]:
        """The env's mask in this network's layout, and the env's skip action when it differs
        from the network's (a network without turns in an env with turns: the first
        orientation block and skip).

        Raises:
            ValueError: a mask of another length, e.g. a network with turns in an env without.
        """
        if action_mask is None:
            return None, None
        mask = np.asarray(action_mask)
        cells = self.codec.cells
        if mask.shape == (self.n_actions,):
            return mask, None
        if not self.rotation and mask.shape == (2 * cells + 1,):
            return np.concatenate([mask[:cells], mask[-1:]]), 2 * cells
        turns = "an env with rotation=True" if self.rotation else "an env without rotation"
        raise ValueError(
            f"{self.name} has {self.n_actions} actions ({turns}); the action mask has "
            f"{mask.shape} entries"
        )

    def _allowed(self, masks: np.ndarray) -> np.ndarray:
        """``(B, A)`` bool: the actions the greedy argmax may take, given the env's masks."""
        return allowed_actions(masks, self.skip_only_when_stuck)

    def act_batch(
        self, observations: np.ndarray, action_masks: np.ndarray | None = None
    ) -> np.ndarray:
        """Greedy actions ``(B,)`` int64 for ``(B, 2, H, W)`` observations and ``(B, A)`` masks
        (``A`` the network's actions, :attr:`n_actions`)."""
        obs = self._check(observations, batched=True)
        if action_masks is not None and np.shape(action_masks) != (len(obs), self.n_actions):
            raise ValueError(
                f"{self.name}: action masks must have shape ({len(obs)}, {self.n_actions}), got "
                f"{np.shape(action_masks)}"
            )
        with torch.inference_mode():
            x = torch.from_numpy(obs).to(self._device)
            q = self.net(x).cpu()  # (B, A)
            mask = None
            if self.masked and action_masks is not None:
                mask = torch.from_numpy(self._allowed(np.asarray(action_masks)))
            return masked_argmax(q, mask).numpy()

    def __repr__(self) -> str:
        return f"<agent {self.name}: {self.width} x {self.height}>"


def _check_load_options(masked: object, device: object, compiled: object, threads: object) -> None:
    """One-line errors for :func:`load_dqn`'s options, before any file is read: a device torch
    does not know or this machine does not have, threads that are not a count."""
    if masked is not None and not isinstance(masked, bool):
        raise ValueError(f"masked must be True, False or None, got {masked!r:.30}")
    if not isinstance(compiled, bool):
        raise ValueError(f"compiled must be True or False, got {compiled!r:.30}")
    if threads is not None and (
        isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= 1024
    ):
        raise ValueError(f"threads must be a whole number in 1..1024 or None, got {threads!r:.30}")
    if not isinstance(device, str):
        raise ValueError(f"device must be a torch device name such as 'cpu', got {device!r:.30}")
    try:
        dev = torch.device(device)
    except (RuntimeError, ValueError):
        raise ValueError(
            f"device {device!r:.40} is not a torch device (e.g. 'cpu', 'cuda')"
        ) from None
    if dev.type == "cuda":
        n = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if n == 0 or (dev.index or 0) >= n:
            raise ValueError(
                f"device {device!r:.40}: this machine has {n} CUDA device(s) torch can use"
            )
    elif dev.type != "cpu":
        raise ValueError(f"device {device!r:.40}: only 'cpu' and 'cuda[:N]' are supported")


def load_dqn(
    path: str | Path,
    name: str | None = None,
    masked: bool | None = None,
    device: str = "cpu",
    compiled: bool = True,
    threads: int | None = 1,
) -> AgentPolicy:
    """A trained Q-network as a policy.

    Args:
        path: a model file (``.json``, ``.safetensors`` or their stem) or a training run
            directory.
        name: the policy's name (default: ``agent:`` and the model's own name or file stem).
        masked: override the model's own acting rule (its config's
            ``exploration.mask_actions``): ``True`` takes the argmax over feasible actions only.
        device: torch device for inference.
        compiled: trace and freeze the network for fast single decisions (see
            :class:`AgentPolicy`); the tracing happens here, not in the first ``act``.
        threads: torch's intra-op CPU threads (a process-wide torch setting): one decision of a
            small network is fastest on one thread, and more threads on a busy machine can be
            ten times slower. ``None`` leaves torch's setting alone.

    Raises:
        ValueError: corrupt files, weights that do not fit the saved config, or an option that
            is not one (checked before anything is read).
    """
    _check_load_options(masked, device, compiled, threads)
    meta, weights_path = model_files(path)
    cfg = TrainConfig.from_dict(meta["config"])
    W, H = meta["bin"]
    meta = {**meta, "source": str(path)}
    check_compatible(meta, cfg.env.width, cfg.env.height, cfg.to_dict()["network"])
    net = build_network(cfg.network, W, H, cfg.env.rotation)
    weights = read_tensors(weights_path)
    try:
        net.load_state_dict(weights)
    except RuntimeError as exc:
        first = str(exc).splitlines()[0]
        raise ValueError(f"{weights_path} does not fit the network in its JSON: {first}") from None
    net.to(device)
    name = name or f"agent:{meta.get('name') or Path(path).with_suffix('').name}"
    use_mask = cfg.exploration.mask_actions if masked is None else masked
    if threads is not None and device == "cpu":
        torch.set_num_threads(threads)
    policy = AgentPolicy(
        net,
        W,
        H,
        masked=use_mask,
        name=name,
        meta=meta,
        compiled=compiled,
        skip_only_when_stuck=use_mask and cfg.exploration.skip_only_when_stuck,
        rotation=cfg.env.rotation,
    )
    policy._single()  # trace now, so the first decision is as fast as the others
    return policy
