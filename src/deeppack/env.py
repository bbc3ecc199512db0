"""The Deep-Pack environment: online 2D bin packing on a ``W x H`` occupancy grid."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import grid as G
from . import transition
from .generators import Generator, make_generator
from .limits import check_bin, check_items
from .render import ids_to_rgb, ids_to_text, item_to_rgb, side_by_side
from .rewards import Reward, make_reward
from .types import ActionCodec, Item, PackState, Placement

NO_PLACEMENT: dict[str, Any] = {"placed": False, "row": -1, "col": -1, "width": -1, "height": -1}
"""``info["placement"]`` when the last step placed nothing (and after a reset)."""

ENV_ID = "deeppack/DeepPack-v0"


class DeepPackEnv(gym.Env):
    """Online 2D bin packing as in Deep-Pack (Kundu, Dutta, Kumar, 2019).

    ## Description
    Rectangular items arrive one at a time and must be placed, without rotation, in a single
    ``W x H`` bin, or skipped (an item that is not placed is discarded and never comes back). The
    goal is the highest packing efficiency PE = occupied area / bin area at the end.

    The bin is an ``(H, W)`` grid, rows first: cell ``(r, c)`` is row ``r`` from the top, column
    ``c`` from the left. Items are ``(width, height)`` = (columns, rows), with
    ``1 <= width <= W`` and ``1 <= height <= H``; anything else raises ``ValueError`` naming the
    item. See :mod:`deeppack.grid`.

    ## Action Space
    ``Discrete(W*H + 1)``. Action ``a = r*W + c`` (``a < W*H``) places the current item's top-left
    cell at ``(r, c)``; ``a = W*H`` is "no placement" (skip).

    With ``rotation=True``: ``Discrete(2*W*H + 1)``, ``a = o*W*H + r*W + c`` where ``o = 0``
    places the item as it arrives and ``o = 1`` turned 90° (width and height swapped), top-left
    at ``(r, c)``; ``a = 2*W*H`` skips. ``info["action_mask"]`` has the same layout (both halves
    feasible alike for a square item); the observation shows the item as it arrives, and
    ``info["placement"]`` gains ``rotated`` (bool). See :class:`~deeppack.types.ActionCodec`.

    With ``items="polyomino"`` items may also be irregular: 0/1 masks
    (:class:`~deeppack.types.MaskItem`, 4-connected, no empty border row or column), placed with
    the top-left of the mask's bounding box at ``(r, c)``, covering only the mask's cells. This is
    the exact switch: ``items="polyomino", rotation=True`` gives ``Discrete(4*W*H + 1)``,
    ``a = o*W*H + r*W + c`` with ``o`` in 0..3 counter-clockwise quarter turns
    (``np.rot90(mask, o)``; a rectangle's ``o = 2, 3`` equal its ``o = 0, 1``), skip ``4*W*H``,
    and ``info["placement"]`` gains ``orientation`` (-1 when nothing was placed);
    ``items="polyomino", rotation=False`` gives ``Discrete(W*H + 1)`` as today. With the default
    ``items="rect"`` a mask item is refused (``ValueError`` naming it), and so is a generator that
    makes masks; rectangles play exactly as before whatever ``items`` is, except for the larger
    rotation codec.

    ## Observation Space
    ``Box(0, 1, (2, H, W), uint8)`` following the paper's Fig. 1: channel 0 is the bin
    (1 = free, 0 = occupied), channel 1 is the item image (0 on the item's cells in the top-left
    corner, 1 elsewhere). After the episode ends the item channel is all ones (no item).

    The paper instead concatenates the two images side by side into one ``H x 2W`` image, the bin
    on the left: ``side = np.concatenate([obs[0], obs[1]], axis=1)``, i.e. ``side[:, :W] = obs[0]``
    and ``side[:, W:] = obs[1]``. ``layout="side_by_side"`` gives that layout directly, as a
    ``(1, H, 2W)`` array (a one-channel image); :class:`SideBySide` is the same as a wrapper.

    ## Rewards
    Computed by a reward object (default :class:`~deeppack.rewards.DeepPackReward`):
    an infeasible placement (outside the bin or overlapping an occupied cell) gives -5, leaves the
    grid unchanged and **discards the item** (the episode goes on with the next item); a feasible
    placement gives ``0.1 x cluster size x compactness``; skip gives 0; when the episode ends,
    ``K x PE`` (K = 2) is added to the last step's reward.

    ## Starting State
    An empty bin and the first item of a sequence drawn from the generator with ``np_random``
    (or the sequence given as ``reset(options={"items": [...]})``).

    ## Episode End
    Terminated when every item of the sequence has been considered or the bin is full (no free
    cell). Never truncated by the env itself (wrap it in ``TimeLimit`` if you need that).

    ## Information
    On every reset and step, ``info`` holds the same keys with the same types and shapes (so
    ``gymnasium.make_vec`` can stack them): ``pe`` (float), ``placed``, ``skipped``, ``invalid``
    (int counts), ``action_mask`` (``(W*H + 1,)`` int8, 1 where the current item fits; skip
    always 1; only skip after the end), ``item`` (the current item as a ``(w, h)`` tuple of ints,
    ``(0, 0)`` when there is none: after the end), ``items_left`` (int, items not yet considered,
    current included) and ``placement``: a dict with the fixed keys ``placed`` (bool) and
    ``row``, ``col``, ``width``, ``height`` (ints) of what the last step placed; after a reset, a
    skip or an infeasible action ``placed`` is ``False`` and the four ints are ``-1``.

    ## Actions the env refuses
    ``step`` takes an integer (a Python ``int`` or a numpy integer, also a 0-d integer array) in
    ``0 .. W*H``. Anything else, including ``bool``, floats such as ``2.7`` or ``-0.5`` and
    strings such as ``"3"``, raises ``ValueError`` naming the action; the state is unchanged.
    ``step`` after the episode ended raises ``RuntimeError``.

    ## Empty sequences
    ``reset(options={"items": []})`` (or a file line with no items) gives an episode that is
    over at once, as if its last step had been taken: ``info["episode_over"]`` is ``True``,
    ``items_left`` is 0, ``item`` is ``(0, 0)``, the mask allows only skip, PE is 0, and ``step``
    raises ``RuntimeError`` as after any episode's end. (``info["episode_over"]`` is ``False``
    while an item waits and ``True`` on the step that ends an episode.)

    ## Arguments
    - ``width``, ``height``: bin size in cells (default 5 x 5); at most
      :data:`~deeppack.limits.MAX_BIN_SIDE` a side and :data:`~deeppack.limits.MAX_BIN_CELLS`
      cells, checked before anything is allocated.
    - ``generator``: a :class:`~deeppack.generators.Generator` or its name (``"paper-random"``,
      ``"unit"``, ``"squares"``, ``"table1"``, ``"cut"``, ``"strip"``, ``"file:PATH"``);
      default ``"paper-random"``.
    - ``reward``: a :class:`~deeppack.rewards.Reward` or ``"deeppack"`` / ``"area"``.
    - ``layout``: ``"stacked"`` (default, ``(2, H, W)``) or ``"side_by_side"`` (``(1, H, 2W)``).
    - ``render_mode``: ``None``, ``"rgb_array"`` (bin and item as an image) or ``"ansi"`` (text).
    - ``rotation``: allow 90° turns (default ``False``: exactly the env without the option).
    - ``items``: ``"rect"`` (default) or ``"polyomino"`` (irregular items allowed; the item
      channel then shows the mask, 0 on the item's cells, bounding box top-left; ``info["item"]``
      is the bounding box ``(w, h)``).
    - ``lookahead``, ``buffer``, ``bins``: the stream options (defaults 0, 1, ``None``: this
      env exactly). Any other value builds :class:`deeppack.stream.StreamPackEnv` (a subclass;
      its docstring has the observations, actions, masks and ``info`` of each option).

    ## Version History
    - v0: initial version. Later within v0 (no change to spaces, rewards or dynamics): ``info``
      keeps one type and shape on every reset and step (``placement`` always a dict with a
      ``placed`` flag and ``-1`` for nothing placed, instead of ``None``; ``item`` ``(0, 0)``
      instead of ``None`` after the end; ``episode_over`` added), so ``gymnasium.make_vec``
      works; ``bool``, float and string actions are refused; an empty sequence is over at once;
      bin sizes are bounded (:mod:`deeppack.limits`).
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 2}

    def __new__(cls, *args: Any, **kwargs: Any) -> DeepPackEnv:
        """``DeepPackEnv(lookahead=k, buffer=k, bins=m)`` builds the stream env
        (:class:`deeppack.stream.StreamPackEnv`, a subclass); the defaults build this one."""
        options = {k: kwargs[k] for k in ("lookahead", "buffer", "bins") if k in kwargs}
        if cls is DeepPackEnv and stream_options(**options) != (0, 1, None):
            from .stream import StreamPackEnv

            return super().__new__(StreamPackEnv)
        return super().__new__(cls)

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
        items: str = "rect",
    ) -> None:
        if stream_options(lookahead, buffer, bins) != (0, 1, None) and type(self) is DeepPackEnv:
            raise ValueError("lookahead, buffer and bins need deeppack.stream.StreamPackEnv")
        check_bin(width, height)
        if not isinstance(rotation, (bool, np.bool_)):
            raise ValueError(f"rotation must be True or False, got {rotation!r}")
        if items not in ("rect", "polyomino"):
            raise ValueError(f"items must be 'rect' or 'polyomino', got {items!r}")
        if layout not in ("stacked", "side_by_side"):
            raise ValueError(f"layout must be 'stacked' or 'side_by_side', got {layout!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        self.width, self.height = int(width), int(height)
        self.generator = make_generator(generator)
        self.items_kind = items
        if items == "rect" and getattr(self.generator, "shapes", "rect") == "polyomino":
            raise ValueError(
                f"generator {self.generator.name!r} makes irregular items (masks): create the env "
                "with items='polyomino'"
            )
        self.reward_fn = make_reward(reward)
        self.layout = layout
        self.render_mode = render_mode
        self.rotation = bool(rotation)
        self.codec = ActionCodec(self.width, self.height, self.rotation, items == "polyomino")
        self.skip_action = self.codec.skip
        self.action_space = spaces.Discrete(self.codec.n)
        shape = (
            (2, self.height, self.width)
            if layout == "stacked"
            else (1, self.height, 2 * self.width)
        )
        self.observation_space = spaces.Box(0, 1, shape, dtype=np.uint8)
        self._state = PackState.empty(self.width, self.height)
        self._items: list[Item] = []
        self._mask = self.codec.mask(np.ones((self.height, self.width), bool))
        self._last_placement: Placement | None = None
        self._done = True  # transition.done(state, len(items)), kept once per step
        self._sat = G.occupied_sat(self._state.free)  # redone only when the grid changes

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options={"items": [(w, h), ...]}`` fixes the sequence."""
        super().reset(seed=seed)
        self._items = self._episode_items(options)
        self._state = PackState.empty(self.width, self.height)
        self._last_placement = None
        self._done = transition.done(self._state, len(self._items))
        self._sat = G.occupied_sat(self._state.free)
        self._update_mask()
        return self._obs(), self._info(after_step=False)

    def _episode_items(self, options: dict[str, Any] | None) -> list[Item]:
        """The episode's items: ``options["items"]`` checked, or a draw from the generator."""
        if options and options.get("items") is not None:
            items = options["items"]
            if isinstance(items, (str, bytes)) or not hasattr(items, "__iter__"):
                raise ValueError(f'options["items"] must be a list of (w, h), got {items!r}')
            items = list(items)
            check_items(len(items), 'options["items"]')
        else:
            items = self.generator(self.np_random, self.width, self.height).items
        parsed = [
            Item.parse(it, self.width, self.height, f"item {k}") for k, it in enumerate(items)
        ]
        if self.items_kind == "rect":
            bad = next((k for k, it in enumerate(parsed) if not it.rectangular), None)
            if bad is not None:
                fix = (
                    "create the env with items='polyomino'"
                    if type(self) is DeepPackEnv
                    else "the stream options (lookahead, buffer, bins) pack rectangles only"
                )
                raise ValueError(f"item {bad} {parsed[bad]!r} is irregular (a mask): {fix}")
        return parsed

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Place (or skip) the current item; see the class docstring for the rules."""
        if self._done:
            raise RuntimeError(
                "step() called after the episode ended (or on an episode with no items); "
                "call reset()"
            )
        self._state, placement, invalid = transition.step(
            self._state, self._items[self._state.t], action, self.codec
        )
        reward = self.reward_fn.step(self._state.free, placement, invalid)
        terminated = self._done = transition.done(self._state, len(self._items))
        if terminated:
            reward += self.reward_fn.terminal(self._state.free)
        self._last_placement = placement
        if placement is not None:
            self._sat = G.occupied_sat(self._state.free)
        self._update_mask()
        return self._obs(), float(reward), terminated, False, self._info(after_step=True)

    def render(self) -> np.ndarray | str | None:
        """``rgb_array``: bin (one colour per item) beside the incoming item; ``ansi``: text."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode")
            return None
        item = self.current_item or (0, 0)
        last = self._last_placement
        if self.render_mode == "ansi":
            head = (
                f"PE {self.pe:.3f}  next item: {item[0]} x {item[1]}"
                if self.current_item
                else f"PE {self.pe:.3f}"
            )
            return head + "\n" + ids_to_text(self._state.ids) + "\n"
        mark = None if last is None else last.anchor
        shape = None if getattr(item, "rectangular", True) else item.mask
        return side_by_side(
            ids_to_rgb(self._state.ids, mark=mark),
            item_to_rgb(item[0], item[1], self.width, self.height, mask=shape),
        )

    def action_masks(self) -> np.ndarray:
        """The current action mask as ``(W*H + 1,)`` bool (the method maskable algorithms such
        as sb3-contrib's ``MaskablePPO`` call); the same as ``info["action_mask"]``."""
        return self._mask.astype(bool)

    # ------------------------------------------------------------------ state views
    @property
    def state(self) -> PackState:
        """The current :class:`~deeppack.types.PackState` (immutable by convention)."""
        return self._state

    @property
    def free(self) -> np.ndarray:
        """The bin, ``(H, W)`` uint8, 1 = free (a copy)."""
        return self._state.free.copy()

    @property
    def placement_ids(self) -> np.ndarray:
        """``(H, W)`` int32: 0 on free cells, ``k`` on the cells of the k-th placed item."""
        return self._state.ids.copy()

    @property
    def current_item(self) -> Item | None:
        """The item waiting to be placed, or ``None`` after the end (or once the bin is full)."""
        if self._done:
            return None
        return self._items[self._state.t]

    @property
    def items(self) -> list[Item]:
        """This episode's whole sequence (the agent must not look ahead; evaluators may)."""
        return list(self._items)

    @property
    def items_left(self) -> int:
        """Items not yet considered, current included (0 once the bin is full)."""
        if self._done:
            return 0
        return len(self._items) - self._state.t

    @property
    def pe(self) -> float:
        """Packing efficiency so far."""
        return self._state.pe

    # ------------------------------------------------------------------ helpers
    def _update_mask(self) -> None:
        item = self.current_item
        if item is None:
            self._mask = self.codec.mask(None)
            return
        free, (w, h) = self._state.free, item
        if not item.rectangular:  # a polyomino: each orientation's mask
            maps = [
                G.mask_feasible_map(free, item.quarter(o).mask)
                for o in range(self.codec.orientations)
            ]
            self._mask = self.codec.mask(*maps)
            return
        feasible = G.feasible_map(free, w, h, self._sat)
        if not self.rotation:
            self._mask = self.codec.mask(feasible)
        else:
            turned = feasible if w == h else G.feasible_map(free, h, w, self._sat)
            if self.codec.orientations == 4:  # a rectangle turned twice is itself
                self._mask = self.codec.mask(feasible, turned, feasible, turned)
            else:
                self._mask = self.codec.mask(feasible, turned)

    def _obs(self) -> np.ndarray:
        item = self.current_item
        w, h = item or (0, 0)
        H, W = self.height, self.width
        shape = None if item is None or item.rectangular else item.mask.astype(bool)
        if self.layout == "stacked":
            obs = np.empty((2, H, W), dtype=np.uint8)
            obs[0] = self._state.free
            obs[1] = 1
            if shape is None:
                obs[1, :h, :w] = 0
            else:
                obs[1, :h, :w][shape] = 0
            return obs
        obs = np.ones((1, H, 2 * W), dtype=np.uint8)
        obs[0, :, :W] = self._state.free
        if shape is None:
            obs[0, :h, W : W + w] = 0
        else:
            obs[0, :h, W : W + w][shape] = 0
        return obs

    def _info(self, after_step: bool) -> dict[str, Any]:
        item = self.current_item
        last = self._last_placement if after_step else None
        return {
            "pe": self.pe,
            **self._state.counts(),
            "action_mask": self._mask.copy(),
            "item": (0, 0) if item is None else (int(item[0]), int(item[1])),
            "items_left": self.items_left,
            "episode_over": self._done,
            "placement": self._placement_info(last),
        }

    def _placement_info(self, last: Placement | None) -> dict[str, Any]:
        four = self.codec.orientations == 4
        if last is None:
            out = dict(NO_PLACEMENT)
            if self.rotation:
                out["rotated"] = False
            if four:
                out["orientation"] = -1
            return out
        return {"placed": True, **last.as_dict(rotated=self.rotation, orientation=four)}


def _whole(value: object, name: str, lo: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")
    if value < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")
    if value > 64:
        raise ValueError(f"{name} must be at most 64, got {value!r}")
    return int(value)


def stream_options(
    lookahead: object = 0, buffer: object = 1, bins: object = None
) -> tuple[int, int, int | None]:
    """The env's stream options checked: ``(lookahead >= 0, buffer >= 1, bins >= 1 or None)``,
    each at most 64; a one-line ``ValueError`` naming the bad one. ``buffer`` and ``bins``
    together are refused (one choice per action: which item, or which bin, not both)."""
    out = (
        _whole(lookahead, "lookahead", 0),
        _whole(buffer, "buffer", 1),
        None if bins is None else _whole(bins, "bins", 1),
    )
    if out[1] > 1 and out[2] is not None:
        raise ValueError("buffer and bins cannot be combined (use one of them, with lookahead)")
    return out


class SideBySide(gym.ObservationWrapper):
    """The paper's layout: the stacked ``(2, H, W)`` observation as one ``(1, H, 2W)`` image,
    bin on the left (``[:, :, :W]``) and item on the right (``[:, :, W:]``)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        _, H, W = env.observation_space.shape
        self.observation_space = spaces.Box(0, 1, (1, H, 2 * W), dtype=np.uint8)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.concatenate([observation[0], observation[1]], axis=1)[None]


class ImageObservation(gym.ObservationWrapper):
    """The stacked observation as an image for CNN policies that expect pixels, such as
    Stable-Baselines3's ``CnnPolicy``: values 0/255 instead of 0/1, and each cell drawn as a
    ``cell_px x cell_px`` block, so the image is ``(2, H * cell_px, W * cell_px)`` uint8.

    The default ``cell_px`` is the smallest that makes both sides at least ``min_side`` pixels
    (36, the smallest input SB3's NatureCNN accepts). Channel 0 is the bin (255 = free), channel 1
    the item (0 on the item's cells), as in the env's own observation.
    """

    def __init__(self, env: gym.Env, cell_px: int | None = None, min_side: int = 36) -> None:
        super().__init__(env)
        channels, H, W = env.observation_space.shape
        if cell_px is None:
            cell_px = max(1, -(-int(min_side) // min(H, W)))
        if isinstance(cell_px, bool) or not isinstance(cell_px, (int, np.integer)) or cell_px < 1:
            raise ValueError(f"cell_px must be a positive integer, got {cell_px!r}")
        self.cell_px = int(cell_px)
        shape = (channels, H * self.cell_px, W * self.cell_px)
        self.observation_space = spaces.Box(0, 255, shape, dtype=np.uint8)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        k = self.cell_px
        return np.repeat(np.repeat(observation, k, axis=1), k, axis=2) * np.uint8(255)

    def action_masks(self) -> np.ndarray:
        """The wrapped env's mask (wrappers do not forward methods to MaskablePPO)."""
        return self.env.unwrapped.action_masks()
