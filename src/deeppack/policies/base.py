"""The one policy protocol every policy, heuristic or learned, satisfies."""

from __future__ import annotations

import inspect
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .. import grid as G
from ..types import ActionCodec, Item


@runtime_checkable
class PolicyProtocol(Protocol):
    """The policy protocol, exactly:

    - ``act(observation, action_mask) -> int``: ``observation`` is the env's ``(2, H, W)`` uint8
      array (channel 0 the bin, 1 = free; channel 1 the item image, 0 on the item's cells),
      ``action_mask`` the ``(W*H + 1,)`` int8 mask (1 = feasible, skip last) or ``None``; the
      answer is an int in ``0 .. W*H`` (``W*H`` = skip).
    - ``reset(seed=None) -> None``: called before every episode with the episode's seed (an int)
      so a randomized policy can be reproducible. A ``reset()`` that takes no argument is also
      accepted by the evaluator (see :func:`reset_policy`), and so is a policy with no ``reset``.
    - ``name`` (optional): the label in tables (default: the class name).

    A policy sees nothing but what the env shows, so the same policy runs on a grid that came
    from a camera.
    """

    name: str

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int: ...

    def reset(self, seed: int | None = None) -> None: ...


def episode_copy(policy: Any) -> Any:
    """A copy of ``policy`` that keeps its own episode state. A learned agent
    (``deeppack.agents``) is copied shallowly: its networks are shared, and its per-episode
    counters are plain attributes that ``reset`` rebinds. Anything else (a heuristic's free
    lists, a random policy's generator) is copied whole."""
    import copy

    if type(policy).__module__.startswith("deeppack.agents"):
        return copy.copy(policy)
    return copy.deepcopy(policy)


def reset_policy(policy: Any, seed: int | None) -> None:
    """Call ``policy.reset(seed)``, or ``policy.reset()`` when its ``reset`` takes no argument,
    or nothing when it has no ``reset``: the evaluator's one way to start a policy's episode."""
    reset = getattr(policy, "reset", None)
    if reset is None:
        return
    try:
        params = inspect.signature(reset).parameters.values()
    except (TypeError, ValueError):  # builtins without a signature: try the documented call
        reset(seed)
        return
    takes_arg = any(
        p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL) for p in params
    )
    if takes_arg:
        reset(seed)
    elif any(p.name == "seed" or p.kind == p.VAR_KEYWORD for p in params):
        reset(seed=seed)
    else:
        reset()


class Policy:
    """Convenience base class: decodes the observation for grid-native heuristics."""

    name = "policy"
    description = ""

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (heuristics with internal state clear it here)."""

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        raise NotImplementedError

    @staticmethod
    def decode(observation: np.ndarray) -> tuple[np.ndarray, int, int]:
        """``(free, item_width, item_height)`` from a ``(2, H, W)`` observation.

        Raises:
            ValueError: the observation is not a ``(2, H, W)`` array of 0 / 1 (NaN, 2, -1 and
                text are refused), the bin exceeds :mod:`deeppack.limits`, or the item channel
                is not a top-left rectangle of zeros.
        """
        from ..limits import MAX_BIN_CELLS, MAX_BIN_SIDE, check_bin

        obs = np.asarray(observation)
        if obs.ndim != 3 or obs.shape[0] != 2:
            raise ValueError(
                f"observation must be the env's (2, H, W) array, got shape {obs.shape}"
            )
        _, H, W = obs.shape
        if not (0 < W <= MAX_BIN_SIDE and 0 < H <= MAX_BIN_SIDE and W * H <= MAX_BIN_CELLS):
            check_bin(W, H, "observation's bin")  # raises, with the limits named
        kind = obs.dtype.kind
        if kind not in "biuf":
            raise ValueError(f"observation must be numeric 0 / 1, got dtype {obs.dtype}")
        # One reduction for the env's own uint8 (a 0 / 1 check that cannot be fooled: unsigned).
        if kind == "u" and obs.max() > 1 or kind in "if" and not ((obs == 0) | (obs == 1)).all():
            bad = obs[(obs != 0) & (obs != 1)].ravel()[0].item()
            raise ValueError(f"observation cells must be 0 or 1, got {bad!r}")
        free = obs[0].astype(np.uint8, copy=False)
        img = obs[1]
        zeros = img.size - int(np.count_nonzero(img))
        if zeros == 0:
            return free, 0, 0
        # A top-left rectangle of zeros is as wide as row 0's zeros and as tall as column 0's,
        # and holds every zero; anything else takes the general reading (and its error) below.
        w = W - int(np.count_nonzero(img[0]))
        h = H - int(np.count_nonzero(img[:, 0]))
        if w * h == zeros and not img[:h, :w].any():
            return free, w, h
        w, h = G.item_from_image(img)
        if w and not (obs[1][:h, :w] == 0).all():
            raise ValueError(
                "observation's item channel is not a top-left rectangle of zeros: an irregular "
                "item (a mask)? this policy packs rectangles only; use first-fit, max-contact, "
                "bottom-left-fill, random or a strong agent"
            )
        return free, w, h

    @classmethod
    def decode_item(cls, observation: np.ndarray) -> tuple[np.ndarray, Item | None]:
        """``(free, item)`` from a ``(2, H, W)`` observation, for policies that accept irregular
        items: ``item`` is an :class:`~deeppack.types.Item` (a :class:`~deeppack.types.MaskItem`
        when the item channel is not a rectangle), ``None`` when there is no item.

        Raises:
            ValueError: as :meth:`decode`, or an item channel whose zeros are not a 4-connected
                shape whose bounding box starts at the top-left corner.
        """
        obs = np.asarray(observation)
        try:
            free, w, h = cls.decode(obs)
        except ValueError as exc:
            if "irregular" not in str(exc):
                raise
            return obs[0].astype(np.uint8, copy=False), Item.from_mask(G.mask_from_image(obs[1]))
        return free, (Item(w, h) if w else None)

    @staticmethod
    def codec(free: np.ndarray, action_mask: np.ndarray | None = None) -> ActionCodec:
        """The action encoding of the ``(H, W)`` bin ``free``: with rotation when the env's
        mask has the rotation layout (``2*W*H + 1`` entries)."""
        H, W = free.shape
        shape = None if action_mask is None else np.asarray(action_mask).shape
        if shape == (4 * W * H + 1,):  # a polyomino env with rotation
            return ActionCodec(W, H, True, True)
        return ActionCodec(W, H, shape == (2 * W * H + 1,))

    @staticmethod
    def mask_for(free: np.ndarray, w: int, h: int, action_mask: np.ndarray | None) -> np.ndarray:
        """The action mask, computed from the grid when not given (without rotation).

        Raises:
            ValueError: a given mask that is not ``(W*H + 1,)`` (or ``(2*W*H + 1,)``, an env with
                rotation) of 0 / 1 for the bin ``free``.
        """
        n = free.shape[0] * free.shape[1] + 1
        if action_mask is not None:
            mask = np.asarray(action_mask)
            if mask.shape not in ((n,), (2 * n - 1,), (4 * n - 3,)):
                raise ValueError(
                    f"action mask must have shape ({n},) (or ({2 * n - 1},) with rotation, "
                    f"({4 * n - 3},) for polyominoes with rotation) for a "
                    f"{free.shape[1]} x {free.shape[0]} bin, got {mask.shape}"
                )
            kind = mask.dtype.kind
            if kind == "b":
                return mask
            if kind in "iu" and mask.dtype.itemsize == 1:  # the env's int8: 0 / 1 as unsigned
                ok = mask.view(np.uint8).max() <= 1
            else:
                ok = kind in "iuf" and ((mask == 0) | (mask == 1)).all()
            if not ok:
                raise ValueError("action mask values must be 0 or 1")
            return mask
        codec = ActionCodec(free.shape[1], free.shape[0])
        return codec.mask(None if w == 0 else G.feasible_map(free, w, h))

    @classmethod
    def mask_for_item(
        cls, free: np.ndarray, item: Item | None, action_mask: np.ndarray | None
    ) -> np.ndarray:
        """:meth:`mask_for` for any item (rectangle or mask): the given mask checked, or the
        mask computed from the grid (without rotation) when none is given."""
        if action_mask is not None or item is None or item.rectangular:
            w, h = item or (0, 0)
            return cls.mask_for(free, w, h, action_mask)
        codec = ActionCodec(free.shape[1], free.shape[0])
        return codec.mask(G.mask_feasible_map(free, item.mask))

    def __repr__(self) -> str:
        return f"<policy {self.name}>"
