"""The afterstate value MLP in torch, for training: build it, and copy weights to and from the
numpy :class:`~deeppack.agents.afterstate.net.ValueNet` that acts.

torch is imported inside the functions, so importing this module does not need it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from .config import StrongNetConfig
from .net import ValueNet


def torch_mlp(cfg: StrongNetConfig) -> Any:
    """A ``torch.nn.Sequential`` ``F -> hidden[0] -> ... -> 1`` with ReLU between the layers
    (``F = cfg.n_features``): the trainable twin of :class:`ValueNet` (without its prior)."""
    import torch
    from torch import nn

    sizes = [cfg.n_features, *cfg.hidden, 1]
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return torch.nn.Sequential(*layers)


def export_net(model: Any, cfg: StrongNetConfig, kappa: float = 1.0) -> ValueNet:
    """The numpy :class:`ValueNet` with ``model``'s weights (copied, transposed to
    ``(in, out)``); ``kappa != 1`` sets the config's ``residual_scale`` to it."""
    if kappa != 1.0:
        cfg = dataclasses.replace(cfg, residual_scale=kappa)
    lin = [m for m in model if hasattr(m, "weight")]
    return ValueNet(
        cfg,
        [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()) for m in lin],
    )


def import_net(model: Any, net: ValueNet, cfg: StrongNetConfig) -> None:
    """Copy ``net``'s weights into the torch ``model`` built by :func:`torch_mlp` for ``cfg``.

    Raises:
        ValueError: ``net``'s config (``residual_scale`` aside) differs from ``cfg``.
    """
    import torch

    if dataclasses.replace(net.config, residual_scale=1.0) != cfg:
        raise ValueError(f"init model's net {net.config} differs from the run's {cfg}")
    lin = [m for m in model if hasattr(m, "weight")]
    with torch.no_grad():
        for m, (w, b) in zip(lin, net.weights, strict=True):
            m.weight.copy_(torch.from_numpy(w.T.copy()))
            m.bias.copy_(torch.from_numpy(b))
