"""The shape of the afterstate value MLP: :class:`StrongNetConfig`."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class StrongNetConfig:
    """Shape of the afterstate value MLP."""

    width: int = 5
    """Bin width W in cells."""
    height: int = 5
    """Bin height H in cells."""
    hidden: tuple[int, ...] = (256, 64)
    """Hidden layer widths (ReLU); the first is computed with the prefix-sum trick."""
    history: bool = True
    """Add the two history counters (items seen, area discarded) to the input."""
    top_k: int = 0
    """Score only the ``top_k`` placements with the most contact (0 = all of them)."""
    perimeter: bool = False
    """Add the free region's perimeter (unit edges between a free cell and an occupied cell or a
    wall, over ``W*H``) to the input: the quantity max contact greedily keeps small."""
    prior: float = 0.0
    """Heuristic prior built into ``V``: ``V = MLP(x) - prior * perimeter / (W*H)``. With the MLP's
    output at zero (how training starts) the lookahead then picks exactly max contact's
    placement, and the MLP learns the correction. Needs ``perimeter``."""
    residual_scale: float = 1.0
    """Weight of the MLP in ``V`` (``V = residual_scale * MLP(x) - prior * perimeter / (W*H)``):
    below 1 the policy blends the prior with the learned correction; 1 without a prior."""
    column_bias: float = 0.0
    """Subtract ``column_bias * (col + row / H) / W`` from each placement's score: ties (and
    near-ties) go to the leftmost column, then the top row, instead of row-major order. On
    strip cuts this alone lifts max contact from 88.5 % to 91.2 % (300 strip-10x10 episodes)."""

    @property
    def n_extras(self) -> int:
        """Scalar inputs after the bin cells."""
        return (2 if self.history else 0) + (1 if self.perimeter else 0)

    @property
    def n_features(self) -> int:
        """Input size F."""
        return self.width * self.height + self.n_extras
