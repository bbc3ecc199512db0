"""The stream options of the Deep-Pack env: a lookahead, a buffer to choose from, several bins.

``gymnasium.make("deeppack/DeepPack-v0", lookahead=k)`` (or ``buffer=k``, ``bins=m``, and
``rotation=True`` with any of them) builds :class:`StreamPackEnv`; with the defaults
(``lookahead=0, buffer=1, bins=None``) the env is :class:`~deeppack.env.DeepPackEnv` exactly.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import grid as G
from . import transition
from .env import NO_PLACEMENT, DeepPackEnv, stream_options
from .generators import Generator
from .render import ids_to_rgb, ids_to_text, item_to_rgb, side_by_side
from .rewards import Reward
from .types import ActionCodec, BinsCodec, BufferCodec, Item, PackState, Placement


class StreamPackEnv(DeepPackEnv):
    """Deep-Pack with a lookahead of ``k`` items, a buffer of ``k`` items or ``m`` open bins.

    ## Description
    As :class:`~deeppack.env.DeepPackEnv` (same bins, items, rewards, refusals), with one of
    three ways to see or use more of the stream. ``lookahead`` combines with ``buffer`` or with
    ``bins``; ``buffer`` and ``bins`` together are refused; ``rotation=True`` combines with all.
    Only the stacked layout is offered.

    ## lookahead=k (k >= 0)
    The observation gains ``k`` item channels after the current item's, showing the next ``k``
    items of the stream in order (an all-ones channel where the stream has ended). The action is
    unchanged (:class:`~deeppack.types.ActionCodec`: place or skip the current item).
    ``info["upcoming"]`` is a tuple of ``k`` ``(w, h)`` pairs, ``(0, 0)`` past the end.
    With a buffer, the lookahead shows the ``k`` stream items after those in the buffer; with
    several bins, the ``k`` items after the current one.

    ## buffer=k (k >= 1)
    ``k`` items are visible at once: observation ``(1 + k + lookahead, H, W)``, channel 0 the bin,
    channels ``1 .. k`` the buffer's items (all ones for an empty slot). The agent picks which to
    place (:class:`~deeppack.types.BufferCodec`): ``a = i*W*H + r*W + c`` places buffer item
    ``i`` at ``(r, c)``, ``a = k*W*H + i`` discards item ``i``; ``Discrete(k*W*H + k)``. With
    ``rotation=True`` each slot has the rotation codec's ``2*W*H`` placements:
    ``a = i*2*W*H + o*W*H + r*W + c``, discard ``a = 2*k*W*H + i``. An empty slot's actions (its
    discard too) are masked. The next stream item refills the slot just used. An infeasible
    placement discards the item (as without a buffer); an action on an empty slot is counted
    ``invalid`` and changes nothing else. ``info["buffer"]`` is a tuple of ``k`` ``(w, h)``,
    ``(0, 0)`` for an empty slot; ``info["item"]`` is slot 0's. The episode ends when the buffer
    is empty (the stream has run out) or the bin is full. ``buffer=1`` plays the plain env's
    episodes (same actions, masks, rewards).

    ## bins=m (m >= 1)
    ``m`` open bins of the same size and no skip: every item is packed. Observation
    ``(m + 1 + lookahead, H, W)``: channels ``0 .. m-1`` the open bins (1 = free), channel ``m``
    the item. Actions (:class:`~deeppack.types.BinsCodec`): ``a = b*W*H + r*W + c`` places the
    item into open bin ``b`` at ``(r, c)``; ``a = m*W*H + b`` closes bin ``b`` and opens a fresh
    empty one in its slot (the item stays pending); ``Discrete(m*W*H + m)``, and with rotation
    ``a = b*2*W*H + o*W*H + r*W + c``, close ``2*m*W*H + b``. The mask allows the feasible
    placements and closing any bin that holds an item, so an item that fits no open bin leaves
    only the close actions (an item always fits an empty bin). An infeasible placement (or
    closing an empty bin) is counted ``invalid`` and changes nothing; the item stays pending.
    Reward: -1 when a bin receives its first item (so the return is minus the bins used); 0
    otherwise. The episode ends when every item of the stream is packed.
    After the end (of a buffer or a bins episode) the mask allows one action only, as the plain
    env's allows only skip: discard slot 0, or close bin 0.
    ``info`` adds ``bins_used`` (bins that hold or held an item: closed ones and non-empty open
    ones), ``bins_closed``, ``closed_pe`` (mean PE of the closed bins, 0.0 before any),
    ``bin_pe`` (tuple of the open bins' PE) and ``area`` (cells packed); ``pe`` is ``area /
    (bins_used * W*H)`` and ``placement`` gains ``bin`` (-1 when nothing was placed).

    ## Arguments
    Those of :class:`~deeppack.env.DeepPackEnv`, and ``lookahead`` (int >= 0), ``buffer``
    (int >= 1), ``bins`` (int >= 1 or ``None``), each at most 64; anything else raises a
    one-line ``ValueError`` naming the option.
    """

    def __init__(
        self,
        width: int = 5,
        height: int = 5,
        generator: str | Generator = "paper-random",
        reward: str | Reward | None = None,
        layout: str = "stacked",
        render_mode: str | None = None,
        rotation: bool = False,
        lookahead: int = 0,
        buffer: int = 1,
        bins: int | None = None,
    ) -> None:
        L, K, M = stream_options(lookahead, buffer, bins)
        if layout != "stacked":
            raise ValueError("lookahead, buffer and bins give the stacked layout only")
        super().__init__(width, height, generator, reward, layout, render_mode, rotation)
        self.lookahead, self.buffer, self.bins = L, K, M
        H, W = self.height, self.width
        if M is not None:
            self.mode = "bins"
            self.codec = BinsCodec(W, H, M, self.rotation)  # type: ignore[assignment]
            channels = M + 1 + L
        elif K > 1:
            self.mode = "buffer"
            self.codec = BufferCodec(W, H, K, self.rotation)  # type: ignore[assignment]
            channels = 1 + K + L
        else:
            self.mode = "lookahead"
            channels = 2 + L
        self.skip_action = self.codec.skip if self.mode == "lookahead" else None
        self.action_space = spaces.Discrete(self.codec.n)
        self.observation_space = spaces.Box(0, 1, (channels, H, W), dtype=np.uint8)
        self._next = 0  # the next stream item not yet shown as current or buffered
        self._buf: tuple[Item | None, ...] = (None,) * K
        self._bins: tuple[PackState, ...] = ()
        self._sats: list[np.ndarray] = []
        self._closed: list[PackState] = []
        self._invalid = 0
        self._last_bin = -1
        self._last_slot = -1
        self._mask = np.zeros(self.codec.n, np.int8)

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options={"items": [(w, h), ...]}`` fixes the stream."""
        gym.Env.reset(self, seed=seed)
        self._items = self._episode_items(options)
        self._state = PackState.empty(self.width, self.height)
        self._last_placement = None
        self._last_bin = self._last_slot = -1
        self._invalid = 0
        self._closed = []
        self._sat = G.occupied_sat(self._state.free)
        if self.mode == "bins":
            self._bins = tuple(PackState.empty(self.width, self.height) for _ in range(self.bins))
            self._sats = [self._sat] * self.bins
            self._next = 0
            self._done = not self._items
        elif self.mode == "buffer":
            self._next = 0
            self._buf = (None,) * self.buffer
            self._refill()
            self._done = all(it is None for it in self._buf)
        else:
            self._done = transition.done(self._state, len(self._items))
        self._update_mask()
        return self._obs(), self._info(after_step=False)

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One decision; see the class docstring for each option's rules."""
        if self.mode == "lookahead":
            return super().step(action)
        if self._done:
            raise RuntimeError(
                "step() called after the episode ended (or on an episode with no items); "
                "call reset()"
            )
        reward = self._step_buffer(action) if self.mode == "buffer" else self._step_bins(action)
        self._update_mask()
        return self._obs(), float(reward), self._done, False, self._info(after_step=True)

    def _step_buffer(self, action: int) -> float:
        codec = self.codec
        assert isinstance(codec, BufferCodec)
        self._state, self._buf, placement, invalid = transition.step_buffer(
            self._state, self._buf, action, codec
        )
        self._last_slot = codec.decode(action)[0] if placement is not None else -1
        self._last_placement = placement
        self._refill()
        reward = self.reward_fn.step(self._state.free, placement, invalid)
        if placement is not None:
            self._sat = G.occupied_sat(self._state.free)
        self._done = self._state.full or all(it is None for it in self._buf)
        if self._done:
            reward += self.reward_fn.terminal(self._state.free)
        return reward

    def _step_bins(self, action: int) -> float:
        codec = self.codec
        assert isinstance(codec, BinsCodec)
        b, cell = codec.decode(action)
        item = self._items[self._next]
        if cell is None and self._bins[b].placed == 0:  # closing an empty bin: refused
            self._invalid += 1
            self._last_placement, self._last_bin = None, -1
            return 0.0
        before = self._bins[b].placed
        self._bins, placement, invalid, closed = transition.step_bins(
            self._bins, item, action, codec
        )
        self._last_placement, self._last_bin = placement, (b if placement is not None else -1)
        reward = 0.0
        if closed is not None:
            self._closed.append(closed)
            self._sats[b] = G.occupied_sat(self._bins[b].free)
        elif invalid:
            self._invalid += 1
        else:
            self._next += 1
            self._sats[b] = G.occupied_sat(self._bins[b].free)
            if before == 0:
                reward = -1.0  # a bin opened
        self._done = self._next >= len(self._items)
        return reward

    def render(self) -> np.ndarray | str | None:
        """``rgb_array``: the bins side by side and the item; ``ansi``: text of each bin."""
        if self.mode != "bins":
            return super().render()
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode")
            return None
        item = self.current_item or (0, 0)
        if self.render_mode == "ansi":
            head = f"bins used {self.bins_used}  PE {self.pe:.3f}  next item {item[0]} x {item[1]}"
            return head + "\n" + "\n".join(ids_to_text(s.ids) for s in self._bins) + "\n"
        pics = [ids_to_rgb(s.ids) for s in self._bins]
        out = pics[0]
        for p in pics[1:]:
            out = side_by_side(out, p)
        return side_by_side(out, item_to_rgb(*item, self.width, self.height))

    # ------------------------------------------------------------------ state views
    @property
    def state(self) -> PackState | tuple[PackState, ...]:  # type: ignore[override]
        """The bin's :class:`~deeppack.types.PackState`; with ``bins``, the open bins' tuple."""
        return self._bins if self.mode == "bins" else self._state

    @property
    def closed_bins(self) -> list[PackState]:
        """The bins closed so far (``bins`` mode), in the order they were closed."""
        return list(self._closed)

    @property
    def free(self) -> np.ndarray:
        """The bin ``(H, W)`` (a copy); with ``bins``, the open bins ``(m, H, W)``."""
        if self.mode == "bins":
            return np.stack([s.free for s in self._bins])
        return self._state.free.copy()

    @property
    def placement_ids(self) -> np.ndarray:
        """Item ids ``(H, W)`` int32 (with ``bins``, ``(m, H, W)``: ids count per bin)."""
        if self.mode == "bins":
            return np.stack([s.ids for s in self._bins])
        return self._state.ids.copy()

    @property
    def current_item(self) -> Item | None:
        """The item to decide on (slot 0's with a buffer), or ``None`` after the end."""
        if self._done:
            return None
        if self.mode == "buffer":
            return self._buf[0]
        if self.mode == "bins":
            return self._items[self._next]
        return self._items[self._state.t]

    @property
    def buffer_items(self) -> tuple[Item | None, ...]:
        """The buffer's items, ``None`` for an empty slot (``buffer`` mode)."""
        return self._buf

    @property
    def upcoming(self) -> list[Item]:
        """The next ``lookahead`` stream items the agent sees (fewer near the end)."""
        if self._done:
            return []
        if self.mode == "lookahead":
            start = self._state.t + 1
        elif self.mode == "bins":
            start = self._next + 1
        else:
            start = self._next
        return self._items[start : start + self.lookahead]

    @property
    def items_left(self) -> int:
        """Items not yet placed or discarded (buffered and current included)."""
        if self._done:
            return 0
        if self.mode == "bins":
            return len(self._items) - self._next
        if self.mode == "buffer":
            return len(self._items) - self._next + sum(it is not None for it in self._buf)
        return len(self._items) - self._state.t

    @property
    def bins_used(self) -> int:
        """Bins that hold or held an item (``bins`` mode): closed ones and non-empty open ones."""
        return len(self._closed) + sum(s.placed > 0 for s in self._bins)

    @property
    def area(self) -> int:
        """Cells packed so far (all bins, closed ones included)."""
        states = [*self._closed, *self._bins] if self.mode == "bins" else [self._state]
        return int(sum(s.free.size - int(s.free.sum()) for s in states))

    @property
    def pe(self) -> float:
        """PE of the bin; with ``bins``, packed area over ``bins_used`` bins' area (0 if none)."""
        if self.mode != "bins":
            return self._state.pe
        used = self.bins_used
        return self.area / (used * self.width * self.height) if used else 0.0

    # ------------------------------------------------------------------ helpers
    def _refill(self) -> None:
        buf = list(self._buf)
        for i, it in enumerate(buf):
            if it is None and self._next < len(self._items):
                buf[i] = self._items[self._next]
                self._next += 1
        self._buf = tuple(buf)

    def _cell_mask(self, free: np.ndarray, sat: np.ndarray, item: Item) -> np.ndarray:
        """One item's :class:`ActionCodec` mask on one bin."""
        codec = ActionCodec(self.width, self.height, self.rotation)
        w, h = item
        feasible = G.feasible_map(free, w, h, sat)
        if not self.rotation:
            return codec.mask(feasible)
        turned = feasible if w == h else G.feasible_map(free, h, w, sat)
        return codec.mask(feasible, turned)

    def _update_mask(self) -> None:
        if self.mode == "lookahead":
            super()._update_mask()
            return
        if self._done:  # as the plain env allows only skip: only the first slot's last action
            self._mask = np.zeros(self.codec.n, np.int8)
            last = self.codec.discard(0) if self.mode == "buffer" else self.codec.close(0)
            self._mask[last] = 1
            return
        if self.mode == "buffer":
            assert isinstance(self.codec, BufferCodec)
            blocks = [
                None if it is None else self._cell_mask(self._state.free, self._sat, it)
                for it in self._buf
            ]
            self._mask = self.codec.mask(blocks)
            return
        assert isinstance(self.codec, BinsCodec)
        item = self._items[self._next]
        blocks = [
            self._cell_mask(s.free, sat, item)
            for s, sat in zip(self._bins, self._sats, strict=True)
        ]
        self._mask = self.codec.mask(blocks, [s.placed > 0 for s in self._bins])

    def _obs(self) -> np.ndarray:
        H, W = self.height, self.width
        obs = np.ones(self.observation_space.shape, dtype=np.uint8)
        if self.mode == "bins":
            shown: list[Item | None] = [self.current_item]
            for b, s in enumerate(self._bins):
                obs[b] = s.free
            first = self.bins
        else:
            obs[0] = self._state.free
            first = 1
            shown = (
                [None if self._done else it for it in self._buf]
                if self.mode == "buffer"
                else [self.current_item]
            )
        up: list[Item | None] = list(self.upcoming)
        shown = shown + up + [None] * (self.lookahead - len(up))
        for k, it in enumerate(shown):
            if it is not None:
                obs[first + k, : it[1], : it[0]] = 0
        assert obs.shape == (first + len(shown), H, W)
        return obs

    def _info(self, after_step: bool) -> dict[str, Any]:
        if self.mode == "lookahead":
            info = super()._info(after_step)
        else:
            item = self.current_item
            last = self._last_placement if after_step else None
            counts = (
                self._state.counts()
                if self.mode == "buffer"
                else {"placed": self._next, "skipped": 0, "invalid": self._invalid}
            )
            info = {
                "pe": self.pe,
                **counts,
                "action_mask": self._mask.copy(),
                "item": (0, 0) if item is None else (int(item[0]), int(item[1])),
                "items_left": self.items_left,
                "episode_over": self._done,
                "placement": self._placement_info(last),
            }
        if self.lookahead:
            up = [(int(w), int(h)) for w, h in self.upcoming]
            info["upcoming"] = tuple(up + [(0, 0)] * (self.lookahead - len(up)))
        if self.mode == "buffer":
            info["buffer"] = tuple(
                (0, 0) if it is None or self._done else (int(it[0]), int(it[1])) for it in self._buf
            )
            info["placement"]["slot"] = self._last_slot if after_step else -1
        if self.mode == "bins":
            closed = [s.pe for s in self._closed]
            info["bins_used"] = self.bins_used
            info["bins_closed"] = len(closed)
            info["closed_pe"] = float(np.mean(closed)) if closed else 0.0
            info["bin_pe"] = tuple(float(s.pe) for s in self._bins)
            info["area"] = self.area
            info["placement"]["bin"] = self._last_bin if after_step else -1
        return info

    def _placement_info(self, last: Placement | None) -> dict[str, Any]:
        if last is None:
            out = dict(NO_PLACEMENT)
            if self.rotation:
                out["rotated"] = False
            return out
        return {"placed": True, **last.as_dict(rotated=self.rotation)}
