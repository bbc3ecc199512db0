"""Base class for heuristics that keep per-episode state from their own past decisions.

MaxRects, Guillotine and Shelf packers remember a free list (or shelves) built from the items
they placed. Such a policy still sees only the observation: it keeps the grid its own decisions
predict and, when the observed grid differs (a new episode without :meth:`reset`, an item the env
rejected, a grid that came from a camera), rebuilds its state from the observed grid. Every
placement it proposes is checked against the action mask; it never returns an infeasible action.
"""

from __future__ import annotations

import numpy as np

from ..types import ActionCodec
from .base import Policy

Position = tuple[int, int] | tuple[int, int, int]
"""``(row, col)`` of an item's top-left cell, or ``(row, col, orientation)`` from a rule that
turns items (orientation 1: turned 90°)."""


class StatefulHeuristic(Policy):
    """A grid-native heuristic with a state that follows its own placements.

    Subclasses implement:

    - ``_resync(free)``: build the state from a grid (the empty grid gives the initial state);
    - ``_choose(free, w, h) -> (row, col) | None``: where the rule puts a ``w x h`` item, or
      ``None`` to skip; it may remember what it chose for ``_commit`` but must not change the
      state. A rule that turns items (``self.rotation``) returns ``(row, col, orientation)``,
      orientation 1 for the item turned (placed ``h x w``);
    - ``_commit(row, col, w, h)``: update the state for the placement ``_choose`` returned
      (``w x h`` as placed: turned when ``_choose`` turned it).

    ``rotation=True`` makes the rule turn items as its reference does; it then needs an env
    that allows turns (an action mask of ``2*W*H + 1`` entries) and refuses any other.
    """

    rotation = False
    """Whether this rule may turn items (set by ``rotation=True`` or a ``-rot`` name)."""

    def __init__(self, rotation: bool = False) -> None:
        if rotation:
            self.rotation = True
            self.name = self.name + "-rot"
            self.description = self.description + "; turns items (rotation=True)"
        self._expected: np.ndarray | None = None
        self.resyncs = 0
        """How often the state was rebuilt from a non-empty grid that differed from the
        prediction (0 in normal play through the env; a diagnostic for tests)."""

    def reset(self, seed: int | None = None) -> None:
        """Forget the episode; the next observation's grid rebuilds the state."""
        self._expected = None

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        free, w, h = self.decode(observation)
        codec = self.codec(free, action_mask)
        if self.rotation:
            check_rotation_mask(self.name, codec)
        skip = codec.skip
        if w == 0:
            return skip
        expected = self._expected
        if expected is None or expected.shape != free.shape or not np.array_equal(expected, free):
            if not free.all():
                self.resyncs += 1
            self._resync(free)
        mask = self.mask_for(free, w, h, action_mask)
        pos = self._choose(free, w, h)
        if pos is not None and not mask[codec.encode(*pos)]:
            # The state disagrees with the grid or the mask: rebuild it from the grid, ask again.
            self.resyncs += 1
            self._resync(free)
            pos = self._choose(free, w, h)
            if pos is not None and not mask[codec.encode(*pos)]:
                pos = None
        self._expected = free.copy()
        if pos is None:
            return skip
        r, c = pos[:2]
        o = pos[2] if len(pos) > 2 else 0
        pw, ph = (h, w) if o else (w, h)
        self._commit(r, c, pw, ph)
        self._expected[r : r + ph, c : c + pw] = 0
        return codec.encode(r, c, o)

    # ------------------------------------------------------------------ for subclasses
    def _resync(self, free: np.ndarray) -> None:
        raise NotImplementedError

    def _choose(self, free: np.ndarray, w: int, h: int) -> Position | None:
        raise NotImplementedError

    def _commit(self, row: int, col: int, w: int, h: int) -> None:
        raise NotImplementedError


def check_rotation_mask(name: str, codec: ActionCodec) -> None:
    """A turning rule's guard: ``ValueError`` unless the env allows turns (``codec.rotation``,
    read from the action mask's length)."""
    if not codec.rotation:
        raise ValueError(
            f"{name} turns items: it needs an env with rotation=True (an action mask of "
            f"2*W*H + 1 = {2 * codec.cells + 1} entries, deeppack evaluate --rotation); without "
            "turns use the name without -rot"
        )


def occupied_runs(free: np.ndarray) -> list[tuple[int, int, int]]:
    """Maximal horizontal runs of occupied cells, row by row: ``(row, col, length)``."""
    out = []
    occ = np.zeros((free.shape[0], free.shape[1] + 2), dtype=np.int8)
    occ[:, 1:-1] = free == 0
    d = np.diff(occ, axis=1)  # +1 where a run starts, -1 one past its end
    for r in np.flatnonzero(d.any(axis=1)):
        starts = np.flatnonzero(d[r] == 1)
        ends = np.flatnonzero(d[r] == -1)
        out += [(int(r), int(s), int(e - s)) for s, e in zip(starts, ends, strict=True)]
    return out
