"""A strong model for any bin up to its own: :class:`EmbeddedPolicy` and :func:`host_for`.

A ``W x H`` bin with no model of its own is played by the smallest shipped default model
(``"AxB"``) whose bin holds it, as it stands or turned 90° (a bin turned with its item is the same
packing problem). The bin is drawn into the model's frame at the top-left corner, and the frame's
cells outside it are occupied. To the model they look like walls: contact with them is contact
with the bin's walls, and no placement can cover them. The model scores the real bin's feasible
placements in its own frame; the decision is mapped back.

``deeppack.load("7x7")`` gives the 10x10 model in this way, and ``deeppack.load("5x8")`` gives
the 8x5 model turned (an exact fit, nothing padded). ``benchmarks/embedded_table.py`` measures
how such agents compare with the heuristics on bins no model was trained for.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np

from .policy import AfterstatePolicy, StrongPolicy
from .scoring import Decision

DEFAULT_NAME = re.compile(r"^([1-9][0-9]*)x([1-9][0-9]*)$")
"""The shipped default models are named ``"WxH"``."""


def host_for(width: int, height: int, available: list[str]) -> tuple[str, bool] | None:
    """The default model that plays a ``width x height`` bin: ``(name, turned)``.

    Among ``available`` names of the form ``"AxB"``, the one of least area whose bin holds the
    bin as it stands (``A >= width``, ``B >= height``) or turned (``A >= height``,
    ``B >= width``); a tie goes to the one that needs no turn, then to the squarer model. ``None``
    when no model's bin holds it.
    """
    best: tuple | None = None
    for name in available:
        m = DEFAULT_NAME.match(name)
        if not m:
            continue
        a, b = int(m.group(1)), int(m.group(2))
        for turned, (w, h) in ((False, (width, height)), (True, (height, width))):
            if a >= w and b >= h:
                key = (a * b, turned, abs(a - b), name)
                if best is None or key < best[0]:
                    best = (key, name, turned)
    return None if best is None else (best[1], best[2])


class EmbeddedPolicy(AfterstatePolicy):
    """A strong model playing a smaller (or turned) bin inside its own frame.

    Args:
        inner: the model's policy (its bin must hold this one, turned if ``turned``).
        width, height: the bin played.
        turned: play the bin turned 90° (transposed) in the model's frame.
        name: the policy's name in tables.

    The frames of :data:`~.scoring.SYMMETRIES` are not offered (``symmetry`` is ``"none"``): the
    padded frame is not symmetric.
    """

    masks = True

    def __init__(
        self,
        inner: StrongPolicy,
        width: int,
        height: int,
        turned: bool = False,
        name: str | None = None,
    ) -> None:
        mw, mh = inner.config.width, inner.config.height
        w, h = (height, width) if turned else (width, height)
        if w > mw or h > mh:
            raise ValueError(
                f"a {width} x {height} bin{' turned' if turned else ''} does not fit the "
                f"model's {mw} x {mh} bin"
            )
        if inner.symmetry != "none":
            raise ValueError("an embedded model averages over no frames (symmetry 'none')")
        self.inner = inner
        self.turned = turned
        meta = dict(inner.meta)
        meta["embedded"] = {"model": inner.name, "bin": [width, height], "turned": turned}
        super().__init__(
            dataclasses.replace(inner.config, width=width, height=height),
            name=name or f"agent:{width}x{height}",
            meta=meta,
        )

    def __copy__(self) -> EmbeddedPolicy:
        """A copy with its own episode counters and its own (shallow) copy of the model."""
        import copy

        new = super().__copy__()  # its own counters and gate fallbacks
        new.inner = copy.copy(self.inner)
        return new

    def _frame(self, grid: np.ndarray, fill: int | bool) -> np.ndarray:
        """``grid`` (this bin's ``(H, W)``) drawn at the top-left of the model's frame."""
        g = grid.T if self.turned else grid
        out = np.full((self.inner.config.height, self.inner.config.width), fill, grid.dtype)
        out[: g.shape[0], : g.shape[1]] = g
        return out

    def score(self, free: np.ndarray, items: list[tuple]) -> list[Decision]:
        """Score in the model's frame, with this policy's counters; rows and columns come back in
        this bin's coordinates."""
        frame_items = []
        for entry in items:
            w, h, feasible = entry[:3]
            if self.turned:
                w, h = h, w
            e: tuple = (w, h, self._frame(np.asarray(feasible, bool), False))
            if len(entry) > 3:
                e += (entry[3].T if self.turned else entry[3],)
            frame_items.append(e)
        self.inner._t, self.inner._discarded = self._t, self._discarded
        decisions = self.inner.score(self._frame(free.astype(np.uint8), 0), frame_items)
        if self.turned:
            return [Decision(d.cols, d.rows, d.scores) for d in decisions]
        return decisions
