"""Q-networks: a ``(B, 2, H, W)`` uint8 observation batch in, ``(B, W*H + 1)`` Q-values out.

A network is an input encoder (which channels, in which layout, at which scale) followed by a
body. Both are chosen by :class:`~deeppack.agents.dqn.config.NetworkConfig`:

- :data:`CHANNELS`: name -> function of the uint8 observation batch returning one float
  ``(B, H, W)`` channel. Add a key to give the network an extra input (a feasibility map, contact
  counts) and name it in ``NetworkConfig.channels``.
- :data:`NETWORKS`: name -> builder ``f(cfg, width, height) -> nn.Module``. Add a key for another
  body and name it in ``NetworkConfig.arch``.

Every network takes the raw observation and does its own encoding, so a loaded model needs
nothing but the env's observation.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from ...types import ActionCodec
from .config import NetworkConfig

ChannelFn = Callable[[torch.Tensor], torch.Tensor]

CHANNELS: dict[str, ChannelFn] = {
    "bin": lambda obs: obs[:, 0].float(),  # (B, H, W), 1 = free
    "item": lambda obs: obs[:, 1].float(),  # (B, H, W), 0 on the item's cells
}
"""Input channels: name -> ``f(obs (B, 2, H, W) uint8) -> (B, H, W) float32``."""


class ObservationEncoder(nn.Module):
    """The observation batch as the float image the network body sees.

    Output shape: ``(B, C, H*s, W*s)`` for ``layout="stacked"``, ``(B, 1, H*s, C*W*s)`` for
    ``layout="side_by_side"`` (channels left to right, the bin first as in the paper's Fig. 1),
    with ``s = upscale`` (nearest neighbour) and ``C = len(channels)``.
    """

    def __init__(self, channels: tuple[str, ...], layout: str, upscale: int) -> None:
        super().__init__()
        unknown = [c for c in channels if c not in CHANNELS]
        if unknown:
            raise ValueError(f"unknown input channels {unknown}; known: {sorted(CHANNELS)}")
        if layout not in ("stacked", "side_by_side"):
            raise ValueError(f"network layout must be 'stacked' or 'side_by_side', got {layout!r}")
        if upscale < 1:
            raise ValueError(f"upscale must be at least 1, got {upscale}")
        self.channels = tuple(channels)
        self.layout = layout
        self.upscale = int(upscale)

    def out_channels(self) -> int:
        return 1 if self.layout == "side_by_side" else len(self.channels)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        planes = [CHANNELS[c](obs) for c in self.channels]  # C x (B, H, W)
        if self.layout == "side_by_side":
            x = torch.cat(planes, dim=2).unsqueeze(1)  # (B, 1, H, C*W)
        else:
            x = torch.stack(planes, dim=1)  # (B, C, H, W)
        s = self.upscale
        if s > 1:
            x = x.repeat_interleave(s, dim=2).repeat_interleave(s, dim=3)
        return x


class PaperQNetwork(nn.Module):
    """The paper's Fig. 4: conv1 16@5x5, conv2 32@5x5, pool, conv3 16@3x3, pool, conv4 16@3x3,
    pool, conv5 1@3x3, fc1 64, fc2 ``W*H + 1`` (conv5's filters: ``cfg.conv5_channels``, the
    paper's 1 by default).

    Our choices where the paper is silent: 'same' zero padding on every convolution, 2x2 / stride
    2 max-pooling with ``ceil_mode=True`` (an odd side rounds up, so no cell is dropped), ReLU after
    every layer except conv5 (a single-channel map: a ReLU there can zero the whole
    representation) and fc2. The flatten size is found by a dummy forward pass.
    """

    def __init__(self, cfg: NetworkConfig, width: int, height: int, rotation: bool = False) -> None:
        super().__init__()
        self.encoder = ObservationEncoder(cfg.channels, cfg.layout, cfg.upscale)
        c_in = self.encoder.out_channels()
        self.features = nn.Sequential(
            nn.Conv2d(c_in, 16, 5, padding=2),
            nn.ReLU(),
            nn.Conv2d(16, 32, 5, padding=2),
            nn.ReLU(),
            nn.MaxPool2d(2, 2, ceil_mode=True),
            nn.Conv2d(32, 16, 3, padding=1),
            nn.ReLU(),
            nn.MaxPool2d(2, 2, ceil_mode=True),
            nn.Conv2d(16, 16, 3, padding=1),
            nn.ReLU(),
            nn.MaxPool2d(2, 2, ceil_mode=True),
            nn.Conv2d(16, cfg.conv5_channels, 3, padding=1),
            nn.Flatten(),
        )
        with torch.no_grad():
            dummy = torch.ones(1, 2, height, width, dtype=torch.uint8)
            n_flat = self.features(self.encoder(dummy)).shape[1]
        n_actions = ActionCodec(width, height, rotation).n  # W*H (x2 turned) placements + skip
        self.head = nn.Sequential(
            nn.Linear(n_flat, cfg.hidden), nn.ReLU(), nn.Linear(cfg.hidden, n_actions)
        )

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """``obs``: ``(B, 2, H, W)`` uint8 -> Q-values ``(B, W*H + 1)`` float32."""
        return self.head(self.features(self.encoder(obs)))


NetworkBuilder = Callable[..., nn.Module]

NETWORKS: dict[str, NetworkBuilder] = {"paper": PaperQNetwork}
"""Network families: name -> ``f(cfg, width, height, rotation=False) -> nn.Module`` with
``ActionCodec(width, height, rotation).n`` outputs."""


def build_network(cfg: NetworkConfig, width: int, height: int, rotation: bool = False) -> nn.Module:
    """The network named by ``cfg.arch`` for a ``width x height`` bin (``2*W*H + 1`` outputs
    with ``rotation``)."""
    if cfg.arch not in NETWORKS:
        raise ValueError(f"unknown network {cfg.arch!r}; known: {', '.join(sorted(NETWORKS))}")
    if rotation:
        return NETWORKS[cfg.arch](cfg, width, height, rotation=True)
    return NETWORKS[cfg.arch](cfg, width, height)
