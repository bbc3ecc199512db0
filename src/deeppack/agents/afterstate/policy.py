"""The strong agent as a policy: :class:`StrongPolicy`, afterstate-value lookahead.

For the current item the agent enumerates every feasible placement (and skip), builds the bin
each would leave (the *afterstate*), and picks

    argmax_a  placed_area(a) / (W*H)  +  V(afterstate(a))

(:func:`~deeppack.agents.afterstate.scoring.score_placements`). Placements are masked by
construction: only cells the env's action mask allows are ever scored, so the agent never takes
an infeasible action.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np

from ...policies.base import Policy
from ...solvers import endgame
from .config import StrongNetConfig
from .net import Ensemble, ValueNet, check_members
from .scoring import SYMMETRIES, Decision, score_symmetric

ORIENTS = ("none", "stream")
"""The values of :attr:`AfterstatePolicy.orient`."""


def check_orient(value: object, width: int, height: int, symmetry: str) -> str:
    """``value`` as an :attr:`AfterstatePolicy.orient` for a ``width x height`` bin scored in
    the frames ``symmetry``, or a one-line ``ValueError``: ``"stream"`` needs a square bin and
    ``symmetry="none"``."""
    if value not in ORIENTS:
        raise ValueError(f"orient must be one of {', '.join(ORIENTS)}, got {value!r:.30}")
    if value == "stream" and (width != height or symmetry != "none"):
        raise ValueError(
            f"orient='stream' needs a square bin and symmetry 'none' ({width}x{height}, "
            f"symmetry {symmetry!r})"
        )
    return str(value)


class AfterstatePolicy(Policy):
    """The afterstate lookahead's acting rule, whatever computes ``V``: the episode counters,
    the orientations to try, the choice among the scored placements and skip.

    A subclass gives :meth:`score`; :class:`StrongPolicy` scores with the numpy net, and
    :class:`deeppack.agents.onnx_policy.OnnxStrongPolicy` with an exported ONNX graph, so both
    decide by this one rule.

    Args:
        config: the value net's shape (bin, inputs, pruning, biases).
        name: the policy's name in tables.
        meta: metadata kept for inspection.
        symmetry: average ``V`` over these frames of the bin (:data:`~.scoring.SYMMETRIES`).
    """

    description = "learned afterstate value + one-step lookahead over all feasible placements"

    def __init__(
        self,
        config: StrongNetConfig,
        name: str = "strong",
        meta: dict | None = None,
        symmetry: str = "none",
    ) -> None:
        self.config = config
        self.name = name
        self.meta = meta or {}
        self._orient = "none"
        self.symmetry = symmetry
        self._t = 0
        self._discarded = 0
        self._area = 0
        self._shapes: tuple[frozenset, frozenset, int, int] = (frozenset(), frozenset(), 0, 0)
        self.fallback = None
        """The stream gate's policy (see :attr:`oversubscribed`), ``None`` for no gate."""
        self.largest_item: tuple[int, int] | None = None
        """The widest and tallest piece of a guillotine cut of the bin (``largest_item`` of
        ``meta["oversized"]`` or ``meta["cut_like"]``), ``None`` for neither gate (see
        :attr:`oversized` and :attr:`looks_cut`)."""
        self.oversized_fallback = None
        """The policy that plays an episode once :attr:`oversized`, ``None`` for no gate."""
        self.cut_fallback = None
        """The policy that decides while the episode :attr:`looks_cut`, ``None`` for no gate."""
        self.cut_after = 0
        """Items the model decides itself before :attr:`looks_cut` can hold."""
        self.strip_fallback = None
        """The policy that decides while the episode :attr:`looks_strip`, ``None`` for no gate
        (``deeppack.load`` sets ``columns``)."""
        self.square_fallback = None
        """The policy that decides while the episode :attr:`looks_square`, ``None`` for no gate
        (``deeppack.load`` sets ``max-contact``)."""
        self.strip_min_side = self.square_min_side = 0
        """The shortest bin side for which the strip and squares gates are asked (``deeppack.load``
        sets :data:`SHAPES_MIN_SIDE` for a gate it turns on by default)."""
        self._side = 0  # the shorter side of the bin of the current episode
        self._strips = _StripBook()
        self._oversized = False
        self._irregular = False  # an irregular item has come this episode
        self._deciding = None  # the fallback deciding the current item, if any
        self._endgame_seen: tuple | None = ()  # the episode's item counts (): none yet
        self.tiling_fallback = None
        """The policy that decides while the endgame's posterior puts more than
        :attr:`tiling_share` on a square tiling or the unit items (``meta["tiling"]`` of a
        shipped model, see :attr:`looks_tiled`), ``None`` for no gate."""
        self.tiling_share = 1.0

    @property
    def oversubscribed(self) -> bool:
        """Whether this episode has shown more item area than the bin holds. A stream that has
        cannot be a cut of the bin (it is not perfectly packable), and a model trained on cuts
        has never seen one; with a :attr:`fallback` (``meta["oversubscribed"]`` of a shipped
        model, see :func:`deeppack.agents.load`) that policy then plays the rest of the episode.
        On a perfectly packable stream the gate never opens."""
        return self._area > self.config.width * self.config.height

    @property
    def oversized(self) -> bool:
        """Whether this episode has shown an item wider or taller than any item of the family
        the model was trained on (:attr:`largest_item`; with turns allowed, in both
        orientations). A guillotine cut of a ``W x H`` bin has no piece wider than
        ``ceil(W / 2)`` or taller than ``ceil(H / 2)``, so a model trained on cuts has never
        seen such an item; with an :attr:`oversized_fallback` (``meta["oversized"]`` of a
        shipped model) that policy then plays the rest of the episode, unless the
        :attr:`oversubscribed` gate has opened, which comes first. On a stream of the training
        family the gate never opens."""
        return self._oversized

    @property
    def looks_cut(self) -> bool:
        """Whether the episode looks like a guillotine cut of the bin: more than
        :attr:`cut_after` items have arrived, this one included, and none was larger than
        :attr:`largest_item` (the largest piece a cut has). With a :attr:`cut_fallback`
        (``meta["cut_like"]`` of a shipped model: the strip models name the generalist, which
        packs cuts better) that policy decides while it holds; the first larger item ends it
        for the rest of the episode (strips have such pieces, cuts never), and the model
        decides again. The area gate (:attr:`oversubscribed`) comes first; an irregular item
        ends it too, and in a bin with turns it is never asked (the generalist was trained on
        rectangles without turns)."""
        return (
            self.largest_item is not None
            and not (self._oversized or self._irregular)
            and self._t >= self.cut_after
        )

    @property
    def looks_strip(self) -> bool:
        """Whether every item of the episode so far, this one included, could come from a strip
        cut of the bin, either way round: the strip gate (on by default, ``deeppack.load(NAME,
        strips=False)`` turns it off) then has its :attr:`strip_fallback` (``columns``) decide.
        The first item that makes it false ends it for the rest of the episode. Vertical strips
        hold the items of each width ``w`` in ``ceil(total height / H)`` columns at least, so
        their widths must add up to at most ``W``; horizontal strips the same turned. Two kinds
        of stream pass that test for long and are packed worse by ``columns`` than by the model,
        so they end it too (:class:`_StripBook`): square tilings (every item a square, from the
        :data:`SQUARES_AFTER`-th on) and small items (from the :data:`SMALL_AFTER`-th item at
        10 x 10, while the items still fit strips both ways round and no side has exceeded a
        third of the bin's longer side). The area and oversized gates come first; an irregular item
        ends it, and in a bin with turns, or with a side shorter than :attr:`strip_min_side`,
        it is never asked."""
        return (
            self.strip_fallback is not None
            and self._side >= self.strip_min_side
            and self._strips.open
            and not self._irregular
        )

    @property
    def looks_square(self) -> bool:
        """Whether every item of the episode so far, this one included, has been a square, and
        at least :data:`SQUARES_AFTER` have come: the squares gate (on by default,
        ``deeppack.load(NAME, squares=False)`` turns it off) then has its
        :attr:`square_fallback` (``max-contact``) decide; the first item that is not a square
        ends it for the rest of the episode. It is asked before the strip gate, after the area
        and oversized gates, never in a bin with turns or with a side shorter than
        :attr:`square_min_side`."""
        book = self._strips
        return (
            self.square_fallback is not None
            and self._side >= self.square_min_side
            and book.n >= SQUARES_AFTER
            and book.squares == book.n
            and not self._irregular
        )

    def set_shape_gate(self, gate: str, fallback: str, option: bool | None) -> None:
        """Turn on the strip (``gate="strip"``) or squares (``"square"``) gate with the policy
        named ``fallback`` deciding: in every bin for ``option=True``, in bins whose sides are
        at least :data:`SHAPES_MIN_SIDE` for ``None`` (a load option left out); ``False``
        leaves it off."""
        if option is False:
            return
        from ...policies import get as get_policy

        side = 0 if option else SHAPES_MIN_SIDE
        if gate == "strip":
            self.strip_fallback, self.strip_min_side = get_policy(fallback), side
        else:
            self.square_fallback, self.square_min_side = get_policy(fallback), side

    def set_endgame(self, depth: int | None) -> None:
        """Turn on the exact endgame (:mod:`deeppack.solvers.endgame`) deciding once at most
        ``depth`` items can be left, in bins of at most
        :data:`~deeppack.solvers.endgame.MAX_CELLS` cells: ``None`` (a load option left out)
        means :data:`~deeppack.solvers.endgame.DEFAULT_DEPTH`, 0 leaves it off. A depth for a
        model of a larger bin is a one-line error (a size-generic model asks it only in small
        bins)."""
        cfg = self.config
        if depth is None:
            depth = endgame.DEFAULT_DEPTH
        elif depth and cfg.width * cfg.height > endgame.MAX_CELLS:
            raise ValueError(
                f"endgame: the exact endgame is built for bins of at most {endgame.MAX_CELLS} "
                f"cells, this model's is {cfg.width} x {cfg.height} (use endgame=0)"
            )
        self.endgame_depth = depth

    endgame_depth = 0
    """Items left (at most) from which the exact endgame decides; 0: off (see
    :meth:`set_endgame`)."""

    _endgame: endgame.Endgame | None = None  # the endgame of the current item's bin, if asked

    def _endgame_act(self, free: np.ndarray, item, plain: bool, action_mask) -> int | None:
        """Count ``item`` for the endgame and its decision, ``None`` when it leaves the item to
        the gates and the model (no endgame, a bin over its size, turns allowed, a stream none
        of its prior's, more items left than its depth, or an action the caller's
        ``action_mask`` forbids)."""
        self._endgame = None
        if not self.endgame_depth or free.size > endgame.MAX_CELLS:
            return None
        eg = self._endgame = endgame.shared(free.shape[1], free.shape[0], self.endgame_depth)
        seen = self._endgame_seen
        if seen == ():
            seen = eg.start()
        if not plain or not item.rectangular:
            seen = None
        seen = self._endgame_seen = eg.see(seen, item)
        action = None if seen is None else eg.act(free, item, seen)
        if action is not None and action_mask is not None and not action_mask[action]:
            return None
        return action

    @property
    def looks_tiled(self) -> bool:
        """Whether the exact endgame's posterior (:meth:`~deeppack.solvers.endgame.Endgame.
        tiling_share`) puts more than :attr:`tiling_share` on the episode being a square tiling
        or the unit items rather than a cut: the tiling gate (``meta["tiling"]``, the 5x5
        model's) then has its :attr:`tiling_fallback` decide, until the endgame takes the last
        items. Never asked without the endgame, in a bin with turns, or once the stream can be
        none of the endgame's families."""
        seen, eg = self._endgame_seen, self._endgame
        if self.tiling_fallback is None or eg is None or not seen:
            return False
        return eg.tiling_share(seen) > self.tiling_share

    def _see_size(self, w: int, h: int, turns: bool) -> None:
        """Open the :attr:`oversized` gate for the episode when the item ``w x h`` exceeds
        :attr:`largest_item` (both ways when ``turns``)."""
        if self.largest_item is None or self._oversized:
            return
        mw, mh = self.largest_item
        fits = (w <= mw and h <= mh) or (turns and h <= mw and w <= mh)
        self._oversized = not fits

    _GATES = (
        "fallback",
        "oversized_fallback",
        "tiling_fallback",
        "square_fallback",
        "strip_fallback",
        "cut_fallback",
    )
    """The attributes that hold a gate's policy, in the order the gates are asked (each is
    copied with the model and reset with it)."""

    def _gate_for(self, plain: bool):
        """The policy of the first gate open for this item (area, oversized, squares, strip,
        cut; the last three only when ``plain``: a bin without turns), ``None`` when none is."""
        if self.fallback is not None and self.oversubscribed:
            return self.fallback
        if self.oversized_fallback is not None and self._oversized:
            return self.oversized_fallback
        if plain and self.looks_square:
            return self.square_fallback
        if plain and self.looks_strip:
            return self.strip_fallback
        if self.cut_fallback is not None and plain and self.looks_cut:
            return self.cut_fallback
        return None

    def __copy__(self) -> AfterstatePolicy:
        """A copy with its own episode state (the networks shared) and its own copy of the
        fallback."""
        from ...policies.base import episode_copy

        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new._strips = copy.deepcopy(self._strips)
        for name in self._GATES:
            fb = getattr(self, name)
            if fb is not None:
                setattr(new, name, episode_copy(fb))
        return new

    @property
    def symmetry(self) -> str:
        """Frames ``V`` is averaged over (:data:`~.scoring.SYMMETRIES`): ``"none"`` (the default),
        ``"transpose"``, ``"flips"`` or ``"d4"``."""
        return self._symmetry

    @symmetry.setter
    def symmetry(self, value: str) -> None:
        if value not in SYMMETRIES:
            raise ValueError(f"unknown symmetry {value!r}; known: {', '.join(SYMMETRIES)}")
        if value != "none" and self._orient == "stream":
            raise ValueError(f"symmetry {value!r} with orient='stream': set orient='none' first")
        cfg = self.config
        if cfg.width != cfg.height and any(f[0] for f in SYMMETRIES[value]):
            raise ValueError(
                f"symmetry {value!r} turns the bin: {cfg.width}x{cfg.height} is not square"
            )
        self._symmetry = value

    def reset(self, seed: int | None = None) -> None:
        """Clear the episode counters."""
        self._new_episode()
        from ...policies import reset_policy

        for name in self._GATES:
            fb = getattr(self, name)
            if fb is not None:
                reset_policy(fb, seed)

    def score(self, free: np.ndarray, items: list[tuple[int, int, np.ndarray]]) -> list[Decision]:
        """Score each orientation's placements and skip with the current counters.

        Args:
            free: ``(H, W)`` uint8, 1 = free.
            items: ``[(w, h, feasible), ...]``: the item as turned, and the ``(H, W)`` bool cells
                where its top-left may go (at least one).

        Returns:
            One :class:`~.scoring.Decision` per entry of ``items``, as
            :func:`~.scoring.score_symmetric` gives.
        """
        raise NotImplementedError

    masks = False
    """Whether :meth:`score` takes irregular items (a fourth entry, the mask, in ``items``)."""

    ORIENTS = ORIENTS
    """The values of :attr:`orient`."""

    @property
    def orient(self) -> str:
        """``"none"`` (the default): ``V`` in the frames of :attr:`symmetry`. ``"stream"``
        (square bins, ``symmetry="none"`` only): each decision is scored in the bin's own frame
        or, when the items seen so far in the episode (this one included) look like a turned
        stream, in the transposed frame alone (``"transposed"``): when they have fewer distinct
        heights than distinct widths, or more items as wide as the bin than as tall as it. A
        model trained on vertical strips then plays horizontal strips as the vertical strips
        they are turned, at the cost of one frame, not two. ``deeppack.load(NAME,
        orient=...)``, else the model file's ``meta["orient"]``."""
        return self._orient

    @orient.setter
    def orient(self, value: str) -> None:
        cfg = self.config
        self._orient = check_orient(value, cfg.width, cfg.height, self._symmetry)

    def _frames(self) -> str:
        """The frames this decision is scored in: :attr:`symmetry`, or ``"transposed"`` when
        :attr:`orient` is ``"stream"`` and the items seen so far look turned."""
        if self._orient == "stream":
            widths, heights, full_w, full_h = self._shapes
            if len(heights) < len(widths) or full_w > full_h:
                return "transposed"
        return self._symmetry

    def _see_shape(self, w: int, h: int) -> None:
        """Count an arriving item's sides for :attr:`orient`."""
        if self._orient != "stream":
            return
        widths, heights, full_w, full_h = self._shapes
        widths, heights = widths | {w}, heights | {h}  # new sets: a copy keeps its own
        full_w += w == self.config.width
        full_h += h == self.config.height
        self._shapes = (widths, heights, full_w, full_h)

    skip_margin = 0.0
    """How much (a share of the bin) skip must score above the best placement to be chosen;
    ``deeppack.load(NAME, skip_margin=m)``, else the model file's ``meta["skip_margin"]``, else
    0: skip whenever skip scores best."""

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        """The best-scoring feasible action; skip only when skip scores best or nothing fits."""
        free, item = self.decode_item(observation)
        return self.act_item(free, item, action_mask, observation)

    def act_item(
        self, free: np.ndarray, item, action_mask: np.ndarray | None, observation: np.ndarray
    ) -> int:
        """:meth:`act` on ``observation`` already decoded (:meth:`decode_item`): what a gate of
        another strong model calls, so the observation is read once; a fallback of this one
        that reads observations itself is handed ``observation``."""
        w, h = item or (0, 0)
        H, W = free.shape
        cfg = self.config
        if (cfg.width, cfg.height) != (W, H):
            raise ValueError(
                f"this strong model is for a {cfg.width} x {cfg.height} bin, "
                f"the observation is {W} x {H}"
            )
        codec = self.codec(free, action_mask)  # with rotation when the env's mask says so
        skip = codec.skip
        if w == 0:
            return skip
        if not item.rectangular and not self.masks:
            raise ValueError(
                f"{type(self).__name__} packs rectangles only; the item is irregular (a mask): "
                "use the numpy strong agent (deeppack.load) or max-contact"
            )
        if int(free.sum()) == free.size:  # an empty bin starts a new episode
            self._new_episode()
        self._area += item.area
        self._see_shape(w, h)
        self._see_size(w, h, codec.orientations > 1)
        self._side = min(W, H)
        if self.strip_fallback is not None or self.square_fallback is not None:
            self._strips.see(w, h, W, H)
        self._irregular = self._irregular or not item.rectangular
        plain = codec.orientations == 1  # a bin without turns
        action = self._endgame_act(free, item, plain, action_mask)
        if action is not None:
            self._count(item, action == skip)
            return action
        if plain and self.looks_tiled:
            return self._fallback_act(
                self.tiling_fallback, observation, action_mask, item, skip, free
            )
        fb = self._gate_for(plain=plain)
        if fb is not None:
            return self._fallback_act(fb, observation, action_mask, item, skip, free)
        mask = self.mask_for_item(free, item, action_mask)
        turns = []
        seen: list = []
        for o in range(codec.orientations):
            placed = item.quarter(o)
            if placed in seen:  # a square, or a mask that turns to itself: scored already
                continue
            seen.append(placed)
            feasible = codec.feasible(mask, o)
            if feasible.any():
                entry = (placed.width, placed.height, feasible)
                if not placed.rectangular:
                    entry += (placed.mask,)
                turns.append((o, entry))
        decisions = self.score(free, [entry for _, entry in turns]) if turns else []
        best, action = -np.inf, skip
        skip_score = -np.inf
        for (o, _), dec in zip(turns, decisions, strict=True):
            k = int(np.argmax(dec.scores[:-1]))
            skip_score = float(dec.scores[-1])  # the same afterstate whichever way it is turned
            if dec.scores[k] > best:
                best, action = float(dec.scores[k]), codec.encode(dec.rows[k], dec.cols[k], o)
        if skip_score - self.skip_margin > best:  # skip only when it scores best (ties: place)
            action = skip
        self._count(item, action == skip)
        return action

    def _new_episode(self) -> None:
        """Clear the episode's counters (an empty bin starts a new episode)."""
        self._t, self._discarded, self._area = 0, 0, 0
        self._shapes = (frozenset(), frozenset(), 0, 0)
        self._oversized = self._irregular = False
        self._strips = _StripBook()
        self._endgame_seen = ()
        if self.cut_fallback is not None and hasattr(self.cut_fallback, "_new_episode"):
            self.cut_fallback._new_episode()  # its stream statistics start with the episode

    def _count(self, item, skipped: bool) -> None:
        """Count a decided item: one more seen, its area discarded when ``skipped``. A strong
        :attr:`cut_fallback` that did not decide it counts it too, so its own stream statistics
        (the generalist's) hold every item of the episode when it is asked; once the episode
        can no longer look like a cut, it will not be asked again, and stops counting."""
        if skipped:
            self._discarded += item.area
        self._t += 1
        fb = self.cut_fallback
        if fb is None or fb is self._deciding or self._oversized or self._irregular:
            return
        if hasattr(fb, "_count"):
            fb._count(item, skipped)

    def _fallback_act(self, fb, observation, action_mask, item, skip: int, free) -> int:
        """The decision of a gate's fallback ``fb``; a strong fallback is handed this episode's
        counters, and one with ``act_item`` (max contact) the observation as decoded here
        (``free``)."""
        if hasattr(fb, "_t") and hasattr(fb, "_discarded"):
            fb._t, fb._discarded, fb._area = self._t, self._discarded, 0
        if isinstance(fb, AfterstatePolicy):
            action = fb.act_item(free, item, action_mask, observation)
        elif hasattr(fb, "act_item"):
            action = fb.act_item(free, item, action_mask)
        else:
            action = fb.act(observation, action_mask)
        self._deciding = fb
        try:
            self._count(item, action == skip)
        finally:
            self._deciding = None
        return action


SHAPES_MIN_SIDE = 10
"""The shortest bin side for which ``deeppack.load`` turns the strip and squares gates on by
default: in smaller bins most guillotine cuts also pass for strip cuts, and ``columns`` packs
them worse than the models (on 500 held-out guillotine cuts of 5 x 5 by 3.1 pp, of 8 x 5 by
5.7 pp; ``docs/strong/shape-gates-2026-12-22.md``)."""


def pop_shape_option(kwargs: dict, name: str) -> bool | None:
    """Pop the load option ``name`` (``"strips"`` or ``"squares"``) from ``kwargs``: ``True``,
    ``False`` or ``None`` when left out (see :meth:`AfterstatePolicy.set_shape_gate`); any
    other value is a one-line error."""
    value = kwargs.pop(name, None)
    if value not in (None, True, False):
        raise ValueError(f"{name} must be True or False, got {value!r:.30}")
    return value


def pop_endgame_option(kwargs: dict) -> int | None:
    """Pop the load option ``endgame`` (items left from which the exact endgame decides; 0:
    off; ``None`` when left out, see :meth:`AfterstatePolicy.set_endgame`); anything but an
    integer in 0 .. :data:`~deeppack.solvers.endgame.MAX_DEPTH` is a one-line error (a deeper
    search would grow without bound in time)."""
    value = kwargs.pop("endgame", None)
    if value is None:
        return None
    top = endgame.MAX_DEPTH
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= top:
        raise ValueError(
            f"endgame must be an integer in 0 .. {top} (0: off; items left from which the "
            f"exact search decides), got {value!r:.30}"
        )
    return value


SQUARES_AFTER = 3
"""The item from which a stream of squares only counts as a square tiling (the squares gate
opens, the strip gate closes): strip cuts often begin with a square or two, square tilings
always do."""

SMALL_AFTER = 8
"""The item from which small items that still fit strips both ways round close the strip gate
(:attr:`AfterstatePolicy.looks_strip`) in a bin whose longer side is 10; in proportion to the
longer side in other bins (32 items at 40 x 40, more than most of its strip cuts have)."""


class _StripBook:
    """What the squares and strip gates (:attr:`AfterstatePolicy.looks_square`,
    :attr:`AfterstatePolicy.looks_strip`) keep of an episode: how many items, how many squares
    and the longest side; while ``open``, the total height of the items of each width and the
    total width of the items of each height. ``open`` until the items could not come from a
    strip cut, or look like a square tiling or small items instead."""

    def __init__(self) -> None:
        self.by_width: dict[int, int] = {}
        self.by_height: dict[int, int] = {}
        self.n = self.squares = self.side = 0
        self.open = True

    def see(self, w: int, h: int, W: int, H: int) -> None:
        self.n += 1
        self.squares += w == h
        self.side = max(self.side, w, h)
        if not self.open:
            return
        self.by_width[w] = self.by_width.get(w, 0) + h
        self.by_height[h] = self.by_height.get(h, 0) + w
        vertical = sum(x * -(-s // H) for x, s in self.by_width.items()) <= W
        horizontal = sum(y * -(-s // W) for y, s in self.by_height.items()) <= H
        squares = self.n >= SQUARES_AFTER and self.squares == self.n
        longer = max(W, H)
        small = (
            10 * self.n >= SMALL_AFTER * longer
            and vertical
            and horizontal
            and self.side <= longer // 3
        )
        self.open = (vertical or horizontal) and not (squares or small)


class StrongPolicy(AfterstatePolicy):
    """The strong agent as a policy: afterstate-value lookahead over every feasible placement,
    ``V`` from the numpy net (:class:`~.net.ValueNet`, or an :class:`~.net.Ensemble`).

    Keeps two counters across the episode (items seen, area discarded); :meth:`reset` clears them,
    and so does an empty bin, so an item skipped on an empty bin is not counted. The trainer's
    simulator (:func:`deeppack.training.afterstate.play`) clears them only at the episode start;
    the two rules differ only after such a skip (``tests/test_simulators.py`` pins both), and the
    shipped figures were measured with this one
    (dropping the empty-bin reset changes 42 of 1000 random-5x5 episodes for ``agent:random-5x5``,
    18 of 1000 strip-20x20 and 78 of 1000 strip-40x40 episodes).

    Args:
        net: one value net, or several with one config (an ensemble: ``V`` is their mean).
        name: the policy's name in tables.
        meta: the model file's metadata (figures, how it was made), kept for inspection.
        symmetry: average ``V`` over these frames of the bin (:data:`~.scoring.SYMMETRIES`).
    """

    def __init__(
        self,
        net: ValueNet | Sequence[ValueNet],
        name: str = "strong",
        meta: dict | None = None,
        symmetry: str = "none",
    ) -> None:
        self.nets = check_members(list(net) if isinstance(net, (list, tuple)) else [net])
        self.net = self.nets[0]
        self._scorer = Ensemble(self.nets) if len(self.nets) > 1 else self.net
        super().__init__(self.net.config, name=name, meta=meta, symmetry=symmetry)

    masks = True

    def score(self, free: np.ndarray, items: list[tuple]) -> list[Decision]:
        """:func:`~.scoring.score_symmetric` with the numpy net, one orientation at a time (an
        irregular item's entry carries its mask fourth)."""
        return [
            score_symmetric(
                self._scorer,
                free,
                entry[0],
                entry[1],
                self._t,
                self._discarded,
                entry[2],
                self._frames(),
                entry[3] if len(entry) > 3 else None,
                reuse=len(items) > 1,  # the item turned scores the same bin's frames again
            )
            for entry in items
        ]
