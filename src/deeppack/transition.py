"""The one transition rule every simulator in deeppack goes through.

:func:`step` moves a :class:`~deeppack.types.PackState` by one action on one item:

- **skip** (``codec.skip``): nothing is placed; ``skipped += 1``, ``discarded += item area``;
- **a feasible placement** (inside the bin, on free cells only): the item's cells become
  occupied (``free = 0``) and carry the item's id (``placed`` after the step); ``placed += 1``;
  with a rotation codec, an action of orientation 1 places the item turned 90° (``(h, w)``);
  an irregular item (:class:`~deeppack.types.MaskItem`) covers its mask's cells, the mask's
  bounding box top-left at the action's cell, turned ``o`` counter-clockwise quarter turns by an
  action of orientation ``o`` (a polyomino codec has four);
- **an infeasible placement** (outside the bin or overlapping): the grid is unchanged and the
  item is discarded; ``invalid += 1``, ``discarded += item area``.

In every case ``t += 1``. The rule is pure: the given state's arrays are never written. The
env (:class:`~deeppack.env.DeepPackEnv`), the afterstate trainer, the staged-DP trainer (whose
bitmask fast path is replayed against this function in the tests), the vision simulator and the
evaluator all use it. Whether the episode is over is :func:`done`.

Two more moves, for the env's stream options, each a thin layer over :func:`step`:

- :func:`step_buffer`: a buffer is a tuple of items (``None`` for an empty slot); the action
  (:class:`~deeppack.types.BufferCodec`) picks a slot and places or discards its item with
  :func:`step`; the slot is left empty (the env refills it from the stream);
- :func:`step_bins`: several open bins are a tuple of states; the action
  (:class:`~deeppack.types.BinsCodec`) places the item into one of them with :func:`step`, or
  closes one (a fresh empty state takes its slot). In this mode an item is never discarded: an
  infeasible placement leaves every bin as it was and the item pending.
"""

from __future__ import annotations

from . import grid as G
from .types import ActionCodec, BinsCodec, BufferCodec, Item, PackState, Placement


def step(
    state: PackState, item: Item | tuple[int, int], action: int, codec: ActionCodec | None = None
) -> tuple[PackState, Placement | None, bool]:
    """Apply ``action`` to ``item`` in ``state``.

    Args:
        state: the bin before the action.
        item: ``(width, height)`` of the item being decided on, or a
            :class:`~deeppack.types.MaskItem`.
        action: a flat action of ``codec`` (default: the codec of the state's bin).
        codec: the action encoding.

    Returns:
        ``(next_state, placement, invalid)``: the new state; what was placed, or ``None`` for a
        skip or an infeasible action; whether the action was infeasible.

    Raises:
        ValueError: when ``action`` is outside the codec's ``Discrete(n)``.
    """
    codec = codec or ActionCodec(state.width, state.height)
    pos = codec.decode(action)
    o = codec.orientation(action) if codec.rotation else 0
    s = state
    if getattr(item, "rectangular", True):
        w, h = (item[1], item[0]) if o % 2 else (item[0], item[1])
        shape = None
        area = w * h
    else:  # an irregular item (deeppack.types.MaskItem): its mask turned o quarter turns
        placed = item.quarter(o)
        w, h = placed.width, placed.height
        shape = placed.mask
        area = placed.area
    if pos is None:
        nxt = PackState(
            s.free, s.ids, s.t + 1, s.placed, s.skipped + 1, s.invalid, s.discarded + area, s.extra
        )
        return nxt, None, False
    r, c = pos
    fits = G.fits(s.free, w, h, r, c) if shape is None else G.mask_fits(s.free, shape, r, c)
    if not fits:
        nxt = PackState(
            s.free, s.ids, s.t + 1, s.placed, s.skipped, s.invalid + 1, s.discarded + area, s.extra
        )
        return nxt, None, True
    free = s.free.copy()
    ids = s.ids.copy()
    if shape is None:
        free[r : r + h, c : c + w] = 0
        ids[r : r + h, c : c + w] = s.placed + 1
        rows = None
    else:
        cover = shape.astype(bool)
        free[r : r + h, c : c + w][cover] = 0
        ids[r : r + h, c : c + w][cover] = s.placed + 1
        rows = tuple(tuple(int(v) for v in row) for row in shape)
    nxt = PackState(free, ids, s.t + 1, s.placed + 1, s.skipped, s.invalid, s.discarded, s.extra)
    return nxt, Placement(r, c, w, h, o != 0, o, rows), False


def done(state: PackState, n_items: int) -> bool:
    """Whether the episode is over: every one of ``n_items`` considered, or the bin full."""
    return state.t >= n_items or state.full


def rollout(
    items: list[Item] | list[tuple[int, int]],
    actions: list[int],
    width: int,
    height: int,
) -> list[PackState]:
    """Replay ``actions`` on ``items`` from an empty bin: the states after each action (stops
    early when the bin is full, as the env does)."""
    codec = ActionCodec(width, height)
    state = PackState.empty(width, height)
    out = []
    for item, a in zip(items, actions, strict=False):
        state, _, _ = step(state, item, a, codec)
        out.append(state)
        if done(state, len(items)):
            break
    return out


Buffer = tuple[Item | None, ...]
"""The items a buffer holds, one per slot; ``None`` for an empty slot."""


def step_buffer(
    state: PackState, buffer: Buffer, action: int, codec: BufferCodec
) -> tuple[PackState, Buffer, Placement | None, bool]:
    """Place or discard one buffer item (``action`` of ``codec``) with :func:`step`.

    Returns:
        ``(next_state, next_buffer, placement, invalid)``: the chosen slot is empty in
        ``next_buffer`` (also after an infeasible placement, whose item is discarded as in
        :func:`step`). An action on an empty slot is infeasible and changes nothing but the
        ``invalid`` count (``t`` does not move: no item was considered).

    Raises:
        ValueError: when ``action`` is outside ``codec``'s ``Discrete(n)`` or the buffer does
            not have ``codec.slots`` slots.
    """
    if len(buffer) != codec.slots:
        raise ValueError(f"buffer has {len(buffer)} slots, the codec {codec.slots}")
    slot, cell = codec.decode(action)
    item = buffer[slot]
    if item is None:
        s = state
        nxt = PackState(
            s.free, s.ids, s.t, s.placed, s.skipped, s.invalid + 1, s.discarded, s.extra
        )
        return nxt, buffer, None, True
    inner = codec.cell
    nxt, placement, invalid = step(state, item, inner.skip if cell is None else cell, inner)
    rest = buffer[:slot] + (None,) + buffer[slot + 1 :]
    return nxt, rest, placement, invalid


def step_bins(
    states: tuple[PackState, ...], item: Item | tuple[int, int], action: int, codec: BinsCodec
) -> tuple[tuple[PackState, ...], Placement | None, bool, PackState | None]:
    """Place ``item`` into one open bin, or close one (``action`` of ``codec``).

    Returns:
        ``(next_states, placement, invalid, closed)``: ``closed`` is the state of the bin a
        close action took away (an empty state takes its slot), else ``None``. After a close or
        an infeasible placement the item is still to be packed (``placement`` is ``None``).

    Raises:
        ValueError: when ``action`` is outside ``codec``'s ``Discrete(n)`` or there are not
            ``codec.bins`` states.
    """
    if len(states) != codec.bins:
        raise ValueError(f"{len(states)} open bins, the codec has {codec.bins}")
    b, cell = codec.decode(action)
    if cell is None:
        fresh = PackState.empty(codec.width, codec.height)
        return states[:b] + (fresh,) + states[b + 1 :], None, False, states[b]
    nxt, placement, invalid = step(states[b], item, cell, codec.cell)
    if invalid:
        return states, None, True, None
    return states[:b] + (nxt,) + states[b + 1 :], placement, False, None
