"""The strong agent on the env's stream options, built on the shipped value nets (no training):

- :class:`StrongLookahead` (``lookahead-agent:NAME``): the agent's one-step score
  ``area / (W*H) + V(afterstate)`` has ``V`` stand for the expected rest of the episode over a
  guess of the items to come; with a lookahead the next items are seen, so the best of each
  placement's continuation with the items actually shown replaces ``V`` for as many of them as
  the search depth allows (a beam of the best ``beam`` placements per level, skip included),
  and ``V`` scores only the leaves.
- :class:`StrongBuffer` (``buffer-agent:NAME``): scores every buffer item's afterstates (and
  every discard) and takes the best; an item that fits nowhere is discarded first (the bin only
  fills, so it never will fit). With ``depth=2`` every option is valued over two moves: each of
  the ``beam`` best placements and each discard is followed by the best placement or discard of
  another buffer item. The default, ``depth=None``, searches two moves with a buffer of 3 or
  more and one with a buffer of 2, with ``beam=3`` (on 500 held-out strip-10x10 sequences, seed
  12345, two moves with a beam of 3 against one move: -0.53 ± 0.56 pp at k = 2, +1.03 ± 0.55 at
  3, +1.21 ± 0.50 at 4, +1.32 ± 0.48 at 5; a beam of 6 against 3 at k = 3: -0.43 ± 0.38, of 12
  lower still: the more first moves the max ranges over, the more it picks V's errors).
- Seen items that will never fit (``dead=True``, the default of both): the bin only fills, so
  an item the agent has seen (held in the buffer, or shown by the lookahead past the searched
  depth) that fits nowhere on a leaf's bin will be discarded, and ``V``, which does not know
  the item is coming, cannot count that. The last move's options are each scored less that
  item's share of the bin (:func:`lost_share`; nothing on a bin the move fills).
  ``dead=False`` gives the agents as they were. Chosen on held-out sequences (seed 12345;
  ``python benchmarks/buffer_select.py``, README "Lookahead, a buffer, several open bins").
- The lookahead and buffer agents keep the model's skip margin (``skip_margin``, see
  :class:`~deeppack.agents.afterstate.policy.AfterstatePolicy`): a skip, or a discard at any
  move of the search, must beat the placements by it. The multi-bin agent never skips.
- :class:`StrongBins` (``bins-agent:NAME``): the item goes, at its best-scoring placement, to
  the fullest open bin in use it fits (``select="fullest"``; ``"gain"``: where placing it loses
  the least value, ``area / (W*H) + V(after) - V(before)``; ``"value"``: the best score); a
  fresh bin only when it fits no bin in use; when every bin is in use and none fits, the fullest
  bin is closed (``close="fullest"``; ``"value"``: the bin with the lowest ``V``). Its
  placements are scored by the model's prior alone (``residual=None``, for a model with a
  prior): the learned part of ``V`` was trained on one bin whose episode goes on after a misfit,
  and on held-out streams it cost bins (README "Lookahead, a buffer, several open bins").
"""

from __future__ import annotations

import numpy as np

from ... import grid as G
from ...policies.stream import read_view
from ...types import ActionCodec, BinsCodec, BufferCodec
from .net import Ensemble
from .policy import StrongPolicy, _StripBook, pop_shape_option
from .scoring import score_symmetric


def lost_share(free: np.ndarray, items: list[tuple[int, int]], rotation: bool) -> float:
    """The share of the bin of the seen ``items`` that fit nowhere on ``free`` (turned too, with
    ``rotation``): the bin only fills, so each will be discarded. ``0`` on a full bin, whose
    episode is over at PE 1."""
    if not items or not free.any():
        return 0.0
    sat, lost = G.occupied_sat(free), 0
    for w, h in items:
        if not G.feasible_map(free, w, h, sat).any() and not (
            rotation and w != h and G.feasible_map(free, h, w, sat).any()
        ):
            lost += w * h
    return lost / free.size


class _StreamStrong(StrongPolicy):
    """The shared scoring of one item on one bin."""

    def _strip_gate(self, view, W: int, H: int) -> bool:
        """Whether the strip gate (:attr:`strip_fallback`: ``lookahead-columns`` or
        ``buffer-columns``, ``columns`` over what the agent sees) is asked in this bin: not
        with turns, nor with a side under :attr:`strip_min_side`."""
        return (
            self.strip_fallback is not None
            and not view.rotation
            and min(W, H) >= self.strip_min_side
        )

    def _check(self, free: np.ndarray) -> None:
        cfg = self.config
        if (cfg.width, cfg.height) != (free.shape[1], free.shape[0]):
            raise ValueError(
                f"this strong model is for a {cfg.width} x {cfg.height} bin, "
                f"the observation is {free.shape[1]} x {free.shape[0]}"
            )

    def _scores(
        self,
        free: np.ndarray,
        item: tuple[int, int],
        t: int,
        d: int,
        cell: ActionCodec,
        block: np.ndarray | None = None,
    ) -> tuple[list[tuple[float, int, int, int]], float]:
        """``([(score, row, col, orientation), ...], skip score)`` of one item on ``free``
        (feasible cells from the mask ``block`` when given, else from the grid)."""
        w, h = item
        out: list[tuple[float, int, int, int]] = []
        skip = None
        for o in range(cell.orientations if w != h else 1):
            iw, ih = (h, w) if o else (w, h)
            if block is not None:
                feasible = cell.feasible(block, o)
            elif iw <= free.shape[1] and ih <= free.shape[0]:
                feasible = G.feasible_map(free, iw, ih)
            else:
                feasible = np.zeros(free.shape, bool)
            dec = score_symmetric(self._scorer, free, iw, ih, t, d, feasible, self._symmetry)
            skip = float(dec.scores[-1])
            out += [
                (float(s), int(r), int(c), o)
                for s, r, c in zip(dec.scores[:-1], dec.rows, dec.cols, strict=True)
            ]
        assert skip is not None
        return out, skip


class StrongLookahead(_StreamStrong):
    """The strong agent with a lookahead (see the module docstring).

    Args (besides :class:`StrongPolicy`'s): ``depth``, the most seen items searched (the
    current one included: ``depth=1`` is the plain agent); ``beam``, placements kept per level;
    ``dead``, score the leaves less the seen items past the search that no longer fit (module
    docstring).
    """

    description = "strong agent searching over the items the lookahead shows"

    def __init__(self, *args, depth: int = 3, beam: int = 4, dead: bool = True, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if depth < 1 or beam < 1:
            raise ValueError(f"depth and beam must be >= 1, got {depth}, {beam}")
        if not isinstance(dead, bool):
            raise ValueError(f"dead must be True or False, got {dead!r}")
        self.depth, self.beam, self.dead = int(depth), int(beam), dead
        self._rest: list[tuple[int, int]] = []

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        view = read_view(observation, action_mask, "lookahead")
        free, item = view.bins[0], view.items[0]
        self._check(free)
        cell = view.cell
        if item is None:
            return cell.skip
        if free.all():
            self._t, self._discarded, self._strips = 0, 0, _StripBook()
        w, h = item
        H, W = free.shape
        if self._strip_gate(view, W, H):
            self._strips.see(w, h, W, H)
            if self._strips.open:  # the strip gate: lookahead-columns decides
                action = int(self.strip_fallback.act(observation, action_mask))
                self._discarded += w * h if action == cell.skip else 0
                self._t += 1
                return action
        items = [item, *view.upcoming][: self.depth]
        self._rest = view.upcoming[self.depth - 1 :] if self.dead else []
        _, choice = self._search(free, self._t, self._discarded, items, cell, view.mask)
        if choice is None:
            self._discarded += w * h
            action = cell.skip
        else:
            action = cell.encode(*choice)
        self._t += 1
        return action

    def _search(self, free, t, d, items, cell, mask=None):
        """``(value, (row, col, orientation) or None for skip)`` of the first of ``items``."""
        item = items[0]
        w, h = item
        placements, skip = self._scores(free, item, t, d, cell, mask)
        if len(items) == 1:
            if self._rest:  # the seen items past the search that would no longer fit
                skip -= lost_share(free, self._rest, cell.rotation)
                placements = self._less_dead(free, item, cell, placements, skip - self.skip_margin)
            if placements:
                s, r, c, o = max(placements, key=lambda p: p[0])
                if s >= skip - self.skip_margin:
                    return s, (r, c, o)
            return skip, None
        ranked = sorted(placements, key=lambda p: -p[0])[: self.beam]
        best, choice = -np.inf, None
        for _, r, c, o in ranked:
            iw, ih = (h, w) if o else (w, h)
            after = G.place(free, iw, ih, r, c)
            value = iw * ih / free.size
            if after.any():
                value += self._search(after, t + 1, d, items[1:], cell)[0]
            if value > best:
                best, choice = value, (r, c, o)
        value = self._search(free, t + 1, d + w * h, items[1:], cell)[0]
        if value - self.skip_margin > best:  # skip only when its continuation is better by more
            best, choice = value, None  # than the model's skip margin
        return best, choice

    def _less_dead(self, free, item, cell, placements, floor):
        """The last item's placements, best first, each less :func:`lost_share` of the seen
        items past the search on the bin it leaves (``dead=True``), until no uncorrected one
        can beat the best corrected one (or ``floor``, skip's corrected score)."""
        out, top = [], floor
        for s, r, c, o in sorted(placements, reverse=True):
            if s < top:
                break
            w, h = item
            iw, ih = (h, w) if o else (w, h)
            v = s - lost_share(G.place(free, iw, ih, r, c), self._rest, cell.rotation)
            out.append((v, r, c, o))
            top = max(top, v)
        return out


class StrongBuffer(_StreamStrong):
    """The strong agent with a buffer: every buffer item's afterstates and discards scored.

    Args (besides :class:`StrongPolicy`'s): ``depth``, moves searched (1 to 4, or ``None``: 2
    with a buffer of 3 or more, else 1); ``beam``, the placements searched a move deeper at each
    move but the last (:meth:`_options`); ``dead``, score the last move's options less the other
    held items that no longer fit (module docstring).
    """

    description = "strong agent scoring every buffer item's afterstates"

    def __init__(
        self, *args, depth: int | None = None, beam: int = 3, dead: bool = True, **kwargs
    ) -> None:
        super().__init__(*args, **kwargs)

        def whole(v: object) -> bool:
            return isinstance(v, int) and not isinstance(v, bool)

        if not (depth is None or (whole(depth) and 1 <= depth <= 4)) or not (
            whole(beam) and beam >= 1
        ):
            raise ValueError(f"depth must be 1..4 or None and beam >= 1, got {depth}, {beam}")
        if not isinstance(dead, bool):
            raise ValueError(f"dead must be True or False, got {dead!r}")
        self.depth, self.beam, self.dead = depth, int(beam), dead
        self._consumed: list[tuple[int, int, bool]] = []  # (w, h, placed) this episode

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        view = read_view(observation, action_mask, "buffer")
        free = view.bins[0]
        self._check(free)
        H, W = free.shape
        codec = BufferCodec(W, H, len(view.items), view.rotation)
        if free.all():
            self._t, self._discarded = 0, 0
            if any(placed for *_, placed in self._consumed):  # an empty bin again: a new episode
                self._consumed, self._strips = [], _StripBook()
        held = [i for i, it in enumerate(view.items) if it is not None]
        if not held:
            return codec.discard(0)
        if self._looks_strip(view, W, H):
            return self._consume(
                view, codec, int(self.strip_fallback.act(observation, action_mask))
            )
        depth = self.depth or (2 if len(view.items) >= 3 else 1)
        blocks = {}
        for i in held:
            blocks[i] = view.mask[i * codec.block : (i + 1) * codec.block]
            it = view.items[i]
            assert it is not None
            if not blocks[i].any():  # fits nowhere, and never will: discard it first
                return self._consume(view, codec, codec.discard(i))
        discards, moves = self._options(free, view, held, self._t, self._discarded, depth, blocks)
        best, action = -np.inf, None
        for value, i, _ in discards:
            if value > best:
                best, action = value, codec.discard(i)
        for s, i, r, c, o in moves:
            if s >= best:
                best, action = s, codec.encode(i, r, c, o)
        assert action is not None
        return self._consume(view, codec, action)

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)  # the episode counters, the strip book and the gate's policy
        self._consumed = []

    def __copy__(self) -> StrongBuffer:
        new = super().__copy__()
        new._consumed = list(self._consumed)  # its own record of this episode's items
        return new

    def _looks_strip(self, view, W: int, H: int) -> bool:
        """The strip gate with a buffer (:attr:`strip_fallback`, ``buffer-columns``): open
        while every item that has entered the buffer this episode (placed, discarded or held)
        could come from a strip cut, as
        :attr:`~deeppack.agents.afterstate.policy.AfterstatePolicy.looks_strip` judges one
        item at a time; never with turns or in a bin with a side under
        :attr:`strip_min_side`."""
        if not self._strip_gate(view, W, H):
            return False
        if self._strips.open:  # the same items in the order they left, then those held
            book = _StripBook()
            for w, h, *_ in self._consumed + [it for it in view.items if it is not None]:
                book.see(w, h, W, H)
            self._strips = book
        return self._strips.open

    def _consume(self, view, codec: BufferCodec, action: int) -> int:
        """Count the item ``action`` places or discards (one more seen; its area discarded, or
        not), whoever decided it, and return it."""
        discard = action >= codec.discard(0)
        slot = action - codec.discard(0) if discard else action // codec.block
        item = view.items[slot]
        if item is not None:
            self._t += 1
            self._discarded += item[0] * item[1] if discard else 0
            self._consumed.append((*item, not discard))
        return action

    def _options(
        self,
        free: np.ndarray,
        view,
        held: list[int],
        t: int,
        d: int,
        depth: int,
        blocks: dict[int, np.ndarray] | None = None,
    ) -> tuple[list[tuple[float, int, int]], list[tuple[float, int, int, int, int]]]:
        """Every option on the bin ``free`` with the buffer items ``held`` (``t`` items seen,
        ``d`` cells discarded), valued over ``depth`` moves: ``([(value, slot, area) per
        discard], [(value, slot, row, col, orientation) per placement])``. At the last move an
        option's value is its one-step score. Before it, each discard and each of the ``beam``
        best placements (by one-step score) is followed by the best option of the other items
        on the bin it leaves (a placement that fills the bin keeps its one-step score), and the
        other placements are dropped."""
        discards, moves = [], []
        for j in held:
            it = view.items[j]
            block = None if blocks is None else blocks[j]
            placements, skip = self._scores(free, it, t, d, view.cell, block)
            moves += [(s, j, r, c, o) for s, r, c, o in placements]
            # a discard must beat the placements by the model's skip margin, at every move
            discards.append((skip - self.skip_margin, j, it[0] * it[1]))
        if depth == 1 or len(held) == 1:
            if self.dead and len(held) > 1:
                return self._less_dead(free, view, held, discards, moves)
            return discards, moves
        searched = []
        for m in sorted(moves)[::-1][: self.beam]:
            after, gained = self._placed(free, view, m)
            if not after.any():
                searched.append(m)
                continue
            rest = [x for x in held if x != m[1]]
            searched.append((gained + self._best(after, view, rest, t + 1, d, depth - 1), *m[1:]))
        discards = [
            (
                self._best(free, view, [x for x in held if x != j], t + 1, d + a, depth - 1)
                - self.skip_margin,
                j,
                a,
            )
            for _, j, a in discards
        ]
        return discards, searched

    def _less_dead(self, free, view, held, discards, moves):
        """The last move's options, each less the share of the bin of the other buffer items
        that no longer fit anywhere on the bin it leaves (``dead=True``): the bin only fills,
        so such an item will be discarded. Placements are taken best first and stop being
        corrected once no uncorrected one can beat the best corrected one."""
        others = {j: [x for x in held if x != j] for j in held}
        discards = [(v - self._lost(free, view, others[j]), j, a) for v, j, a in discards]
        out, top = [], max(v for v, *_ in discards)
        for m in sorted(moves, reverse=True):
            if m[0] < top:
                break
            after, _ = self._placed(free, view, m)
            v = m[0] - self._lost(after, view, others[m[1]])
            out.append((v, *m[1:]))
            top = max(top, v)
        return discards, out

    @staticmethod
    def _lost(free: np.ndarray, view, items: list[int]) -> float:
        """The share of the bin of ``items`` that fit nowhere on ``free`` (none on a full bin:
        the episode is over, at PE 1)."""
        return lost_share(free, [view.items[x] for x in items], view.rotation)

    def _best(self, free: np.ndarray, view, held: list[int], t: int, d: int, depth: int) -> float:
        """The value of the best option over ``depth`` moves (see :meth:`_options`)."""
        discards, moves = self._options(free, view, held, t, d, depth)
        return max(v for v, *_ in discards + moves)

    @staticmethod
    def _placed(free: np.ndarray, view, move: tuple) -> tuple[np.ndarray, float]:
        """``move``'s bin and the share of the bin it fills."""
        _, i, r, c, o = move
        it = view.items[i]
        w, h = (it[1], it[0]) if o else it
        return G.place(free, w, h, r, c), w * h / free.size


class StrongBins(_StreamStrong):
    """The strong agent choosing the bin, the place and when to close (module docstring)."""

    description = "strong model choosing bin, place and when to close (by its prior by default)"

    def __init__(
        self,
        *args,
        select: str = "fullest",
        close: str = "fullest",
        residual: float | None = None,
        **kwargs,
    ) -> None:
        super().__init__(*args, **kwargs)
        if select not in ("gain", "value", "fullest") or close not in ("value", "fullest"):
            raise ValueError(f"unknown select {select!r} or close {close!r}")
        self.select, self.close_rule = select, close
        if residual is None:  # the prior alone where the model has one
            residual = 0.0 if self.config.prior else 1.0
        if (
            isinstance(residual, bool)
            or not isinstance(residual, (int, float))
            or not 0.0 <= residual <= 1.0
        ):
            raise ValueError(f"residual must be a number in [0, 1] or None, got {residual!r:.30}")
        if residual == 0.0 and not self.config.prior:
            raise ValueError(
                "residual=0 scores by the model's prior alone, and this model has none "
                "(prior 0): every placement would tie"
            )
        self.residual = float(residual)
        """The weight of the value net's learned part in the placement scores, relative to the
        model's own (``1``: the model as trained; ``0``: its prior alone, ``-prior *
        perimeter / (W*H)``, max contact with a leftmost tie-break over its ``top_k``)."""
        if self.residual != 1.0:
            nets = [
                n.reconfigured(residual_scale=n.config.residual_scale * self.residual)
                for n in self.nets
            ]
            self._scorer = Ensemble(nets) if len(nets) > 1 else nets[0]

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._placed: list[int] = []

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        view = read_view(observation, action_mask, "bins")
        m = len(view.bins)
        self._check(view.bins[0])
        H, W = view.bins[0].shape
        codec = BinsCodec(W, H, m, view.rotation)
        item = view.items[0]
        if item is None:
            return codec.close(0)
        placed = getattr(self, "_placed", [])
        if len(placed) != m:
            placed = [0] * m
        for b, free in enumerate(view.bins):  # items in each bin (a fresh bin starts at 0)
            if free.all():
                placed[b] = 0
        self._placed = placed
        used = [b for b in range(m) if not view.bins[b].all()]
        best, choice, worth = -np.inf, None, {}
        for b in used:
            block = view.mask[b * codec.block : (b + 1) * codec.block]
            placements, skip = self._scores(view.bins[b], item, placed[b], 0, view.cell, block)
            worth[b] = skip  # V of the bin as it is, one more item seen
            fill = 1.0 - float(view.bins[b].mean())
            for s, r, c, o in placements:
                key = {"gain": s - skip, "value": s, "fullest": fill + 1e-3 * s}[self.select]
                if key > best:
                    best, choice = key, (b, r, c, o)
        if choice is None:
            empty = [b for b in range(m) if b not in used]
            if not empty:  # close the bin expected to gain least (or the fullest)
                if self.close_rule == "fullest":
                    return codec.close(max(used, key=lambda b: (1 - view.bins[b].mean(), -b)))
                return codec.close(min(used, key=lambda b: (worth[b], b)))
            b = empty[0]
            block = view.mask[b * codec.block : (b + 1) * codec.block]
            placements, _ = self._scores(view.bins[b], item, 0, 0, view.cell, block)
            s, r, c, o = max(placements, key=lambda p: p[0])
            choice = (b, r, c, o)
        self._placed[choice[0]] += 1
        return codec.encode(*choice)


def stream_agent(kind: str, name: str, **kwargs) -> _StreamStrong:
    """``lookahead`` / ``buffer`` / ``bins`` agent from a shipped strong model or a file."""
    from .. import load

    classes = {"lookahead": StrongLookahead, "buffer": StrongBuffer, "bins": StrongBins}
    if kind not in classes:
        raise ValueError(f"unknown stream agent {kind!r}; known: {', '.join(classes)}")
    own = {
        "lookahead": ("depth", "beam", "dead"),
        "bins": ("select", "close", "residual"),
        "buffer": ("depth", "beam", "dead"),
    }[kind]
    keys = ("depth", "beam", "select", "close", "dead", "residual")
    extra = {k: kwargs.pop(k) for k in keys if k in kwargs}
    if any(k not in own for k in extra):
        raise ValueError(f"{kind}-agent takes {', '.join(own) or 'no options'}, not {extra}")
    strips = pop_shape_option(kwargs, "strips")
    if "squares" in kwargs or (kind == "bins" and strips is not None):
        raise ValueError(
            f"{kind}-agent has no {'squares' if 'squares' in kwargs else 'strip'} gate"
        )
    base = load(name, gate=False, strips=False, squares=False, endgame=0, **kwargs)
    if not isinstance(base, StrongPolicy):
        raise ValueError(f"{name} is not a strong (afterstate) model: {kind}-agent needs one")
    policy = classes[kind](
        base.nets, name=f"{kind}-agent:{name}", meta=base.meta, symmetry=base.symmetry, **extra
    )
    policy.skip_margin = base.skip_margin  # the model's (or the caller's), as load gives it
    if kind != "bins":  # the strip gate: columns over what is seen
        policy.set_shape_gate("strip", f"{kind}-columns", strips)
    policy.reset()
    return policy
