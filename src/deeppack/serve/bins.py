"""One bin of the service: its :class:`~deeppack.types.PackState`, history and policy.

The state moves only by :func:`deeppack.transition.step` on the env's observation and mask, so a
bin behaves exactly like one :class:`~deeppack.env.DeepPackEnv` episode fed the same items.

Policies are loaded once per name (:class:`PolicyCache`) and each bin gets its own light copy
(:func:`fork`: an agent's networks are shared, its per-episode counters are not; a heuristic's
free lists are copied whole). A bin's policy is a function of the observations it was shown, so
after a restart the bin replays its history through a fresh copy (:meth:`Bin.policy_for`) and the
next decision is the one the server would have made had it never stopped.

No web framework here: :mod:`deeppack.serve.app` wraps these in HTTP.
"""

from __future__ import annotations

import functools
import hashlib
import json
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import grid as G
from .. import transition
from ..limits import MAX_ITEMS
from ..types import ActionCodec, Item, MaskItem, PackState

ITEM_KINDS = ("rect", "polyomino")
"""A bin's ``items``: ``"rect"`` (rectangles, the default) or ``"polyomino"`` (0/1 masks too,
as ``DeepPackEnv(items="polyomino")``: with rotation, four orientations)."""
PROBE_MASK = ((1, 0), (1, 1))
"""The L-tromino a polyomino bin's policy is asked to place once at creation."""

MAX_JSON_BODY = 64 * 1024
"""Largest JSON request body, in bytes (413 beyond)."""
MAX_FRAMES_BODY = 16 * 1024 * 1024
"""Largest ``/frames`` request (multipart, all frames together), in bytes (413 beyond)."""
MAX_KEY_CHARS = 200
"""Longest ``Idempotency-Key``."""
MAX_BINS = 10_000
"""Most open bins one server keeps."""
MAX_HISTORY_CELLS = 10_000_000
"""A bin's history holds every answer with its grid: at most this many grid cells in all."""
FALLBACK_POLICY = "max-contact"


def max_steps(width: int, height: int) -> int:
    """Most items one ``width x height`` bin answers: enough to place every cell and skip three
    times as many, within :data:`MAX_HISTORY_CELLS` (at least 64) and
    :data:`deeppack.limits.MAX_ITEMS`."""
    cells = width * height
    return max(64, min(4 * cells + 64, MAX_HISTORY_CELLS // cells, MAX_ITEMS))


class BinError(ValueError):
    """A request the bin refuses; ``status`` is the HTTP status (4xx)."""

    def __init__(self, message: str, status: int = 422) -> None:
        super().__init__(message)
        self.status = status


# ---------------------------------------------------------------------- policies
def shipped_agents() -> list[str]:
    """``agent:NAME`` of every shipped model."""
    from ..agents import shipped_models

    return [f"agent:{m}" for m in shipped_models()]


def known_policies() -> dict[str, str]:
    """``{name: description}`` of every policy a client may name: the registered heuristics and
    the shipped agents (never a path or ``module:Class``: a client must not make the server
    import code or read files of its choosing)."""
    from .. import policies

    out = dict(policies.available())
    for a in shipped_agents():
        out[a] = "shipped trained model " + a[len("agent:") :]
    return out


def default_policy(width: int, height: int, items: str = "rect") -> tuple[str, str]:
    """``(name, note)``: ``agent:WxH`` when ``deeppack.load("WxH")`` gives an agent for the bin
    (its own model, a shipped model of the bin turned, or the generalist), else max-contact,
    saying why (the rule of ``deeppack pack``). A polyomino bin gets max-contact, the best
    policy on every polyomino benchmark of the README (the rectangle agents lose 2-5 pp to it
    there)."""
    if items == "polyomino":
        return FALLBACK_POLICY, (
            f"polyomino bin: using {FALLBACK_POLICY}, the best measured policy on polyominoes"
        )
    from ..agents import has_default

    name = f"agent:{width}x{height}"
    if name in shipped_agents() or has_default(width, height):
        return name, ""  # the bin's own model, a turned one, or the generalist
    return (
        FALLBACK_POLICY,
        f"no trained model for a {width} x {height} bin; using {FALLBACK_POLICY}",
    )


def check_policy_name(name: object, width: int, height: int) -> str:
    """``name`` when a client may use it for a ``width x height`` bin, else a :class:`BinError`."""
    if not isinstance(name, str):
        raise BinError(f"policy must be a string, got {name!r:.60}")
    known = known_policies()
    if name == f"agent:{width}x{height}" and default_policy(width, height)[0] == name:
        return name  # the bin's default agent (a size, never a path)
    if name not in known:
        raise BinError(
            f"unknown policy {name!r:.80}; GET /v1/policies lists them ({', '.join(sorted(known))})"
        )
    return name


def probe(policy: Any, width: int, height: int, rotation: bool, items: str = "rect") -> None:
    """A :class:`BinError` when ``policy`` cannot decide for a ``width x height`` bin (a model
    trained for another size): one decision on a copy, for a 1 x 1 item in the empty bin. For a
    polyomino bin (at least 2 x 2) also one for an L-tromino: a policy that packs rectangles
    only is refused here, not at its first mask."""
    codec = ActionCodec(width, height, rotation, items == "polyomino")
    name = getattr(policy, "name", "?")
    probes = [Item(1, 1)]
    if items == "polyomino" and width >= 2 and height >= 2:
        probes.append(MaskItem(PROBE_MASK))
    for item in probes:
        obs, mask = observe(PackState.empty(width, height), item, codec)
        try:
            action = fork(policy, 0).act(obs, mask)
            codec.check(int(action))
        except Exception as exc:
            why = " ".join(str(exc).split())[:200] or type(exc).__name__
            if not item.rectangular:
                raise BinError(
                    f"policy {name} packs rectangles only, not a polyomino bin's masks; use "
                    "first-fit, max-contact, bottom-left-fill, random or an agent"
                    if "rectangles only" in why
                    else f"policy {name} cannot decide irregular items (masks): {why}"
                ) from None
            raise BinError(
                f"policy {name} cannot decide for a {width} x {height} bin: {why}"
            ) from None


class PolicyCache:
    """Policies by name, each loaded once and shared (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._cache: dict[str, Any] = {}

    def get(self, name: str) -> Any:
        with self._lock:
            p = self._cache.get(name)
            if p is None:
                from .. import policies

                p = self._cache[name] = policies.get(name)
            return p

    def loaded(self) -> list[str]:
        with self._lock:
            return sorted(self._cache)


def fork(prototype: Any, seed: int) -> Any:
    """A bin's own copy of a loaded policy (:func:`deeppack.policies.base.episode_copy`: an
    agent's networks shared, its counters its own), reset for a new episode with ``seed``."""
    from ..policies.base import episode_copy, reset_policy

    p = episode_copy(prototype)
    reset_policy(p, seed)
    return p


# ---------------------------------------------------------------------- observation
def observe(state: PackState, item: Item, codec: ActionCodec) -> tuple[np.ndarray, np.ndarray]:
    """The env's stacked ``(2, H, W)`` observation and action mask for ``item`` in ``state``
    (as :class:`~deeppack.env.DeepPackEnv` builds them, with ``items="polyomino"`` when
    ``codec.polyomino``): the item channel by ``grid.item_image`` / ``grid.mask_image``, the
    mask from ``grid.feasible_map`` / ``grid.mask_feasible_map`` of every orientation."""
    free = state.free
    H, W = free.shape
    w, h = item
    obs = np.empty((2, H, W), dtype=np.uint8)
    obs[0] = free
    if not getattr(item, "rectangular", True):  # a polyomino: each orientation's mask
        obs[1] = G.mask_image(item.mask, W, H)
        maps = [G.mask_feasible_map(free, item.quarter(o).mask) for o in range(codec.orientations)]
        return obs, codec.mask(*maps)
    obs[1] = G.item_image(w, h, W, H)
    feasible = G.feasible_map(free, w, h)
    if not codec.rotation:
        return obs, codec.mask(feasible)
    turned = feasible if w == h else G.feasible_map(free, h, w)
    if codec.orientations == 4:  # a rectangle turned twice is itself
        return obs, codec.mask(feasible, turned, feasible, turned)
    return obs, codec.mask(feasible, turned)


def act(policy: Any, obs: np.ndarray, mask: np.ndarray, item: Item) -> int:
    """``policy.act(obs, mask)`` for the observation :func:`observe` built from ``item``; a
    strong agent whose ``act`` is the base one is handed the item as it is, without reading it
    back from the observation (the same decision, about 30 µs sooner)."""
    from ..agents.afterstate.policy import AfterstatePolicy

    if (
        item.rectangular
        and isinstance(policy, AfterstatePolicy)
        and type(policy).act is AfterstatePolicy.act
    ):
        return policy.act_item(obs[0], item, mask, obs)
    return policy.act(obs, mask)


_ROWS: dict[bytes, str] = {}
"""JSON text of grid rows by their bytes (a few thousand distinct rows in use; emptied when
full)."""
MAX_ROWS = 65536


def answer_text(ans: dict, free: np.ndarray) -> str:
    """``json.dumps(ans)`` for an answer whose ``"grid"`` is ``free.tolist()``, the same text,
    each row's JSON kept from the last time that row was seen (encoding the grid was about a
    twentieth of the server's time per placement)."""
    rows = []
    for row in free:
        key = row.tobytes()
        text = _ROWS.get(key)
        if text is None:
            if len(_ROWS) >= MAX_ROWS:
                _ROWS.clear()
            text = _ROWS[key] = json.dumps(row.tolist())
        rows.append(text)
    head, found, tail = json.dumps({**ans, "grid": None}).partition('"grid": null')
    assert found, "an answer has a grid"
    return head + '"grid": [' + ", ".join(rows) + "]" + tail


def seen_state(state: PackState, free: np.ndarray) -> PackState:
    """``state`` with its grid replaced by one a camera read: cells seen occupied that no answer
    placed keep id 0 (drawn as "seen"), cells seen free lose their id."""
    free = np.asarray(free, dtype=np.uint8)
    ids = np.where(free == 0, state.ids, 0).astype(np.int32)
    s = state
    return PackState(free.copy(), ids, s.t, s.placed, s.skipped, s.invalid, s.discarded, s.extra)


def check_item(width: object, height: object, bin_w: int, bin_h: int) -> Item:
    """The item as an :class:`~deeppack.types.Item` that fits the bin, or a :class:`BinError`."""
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, int):
            raise BinError(f"item {name} must be an integer, got {v!r:.40}")
        if v < 1:
            raise BinError(f"item {name} must be a positive integer, got {v}")
    if width > bin_w or height > bin_h:
        raise BinError(f"item {width} x {height} is larger than the {bin_w} x {bin_h} bin")
    return Item(int(width), int(height))


def check_mask(mask: object, bin_w: int, bin_h: int) -> Item:
    """The item of a 0/1 ``mask`` (rows of 0/1) that fits the bin, checked by
    :func:`deeppack.grid.validate_mask` (a plain :class:`~deeppack.types.Item` when it is all
    ones), or a :class:`BinError` naming the problem: empty, not 0/1, ragged, an empty border,
    not 4-connected, larger than the bin."""
    try:
        return Item.from_mask(mask, bin_w, bin_h, name="mask")
    except ValueError as exc:
        raise BinError(" ".join(str(exc).split())[:300]) from None


def answer_item(ans: dict) -> Item:
    """The item a stored answer was given: its ``mask`` when it has one, else ``item``'s
    ``(width, height)``."""
    if "mask" in ans:
        return MaskItem(np.asarray(ans["mask"], dtype=np.uint8))
    return Item(*ans["item"])


def request_hash(obj: object) -> str:
    """A stable digest of a request (to tell an idempotent retry from a reused key)."""
    if isinstance(obj, bytes):
        return hashlib.sha256(obj).hexdigest()
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()


@functools.lru_cache(maxsize=4096)
def item_hash(width: int, height: int) -> str:
    """:func:`request_hash` of a ``width x height`` item request, kept (a few thousand sizes
    at most, and hashing was about a twentieth of the server's time per placement)."""
    return request_hash({"width": width, "height": height})


# ---------------------------------------------------------------------- the bin
@dataclass
class Bin:
    """One bin: what the database holds of it, rebuilt in memory."""

    id: str
    width: int
    height: int
    policy_name: str
    rotation: bool = False
    created: float = 0.0
    items: str = "rect"
    """``"rect"`` or ``"polyomino"`` (:data:`ITEM_KINDS`): whether masks may be posted."""
    state: PackState = None  # type: ignore[assignment]
    history: list[str] = field(default_factory=list)
    """Every answer so far, in order, as the JSON text its client got. Text, not dicts:
    Python's cycle collector does not trace strings, so a service holding millions of answers
    pauses no longer for it (the dicts' grids made full collections take 100-190 ms mid-request
    at 40,000 answers)."""
    keys: dict[str, tuple[str, int]] = field(default_factory=dict)
    """Idempotency-Key -> (request hash, index into ``history``)."""
    policy: Any = None
    """This bin's own policy copy; ``None`` until the next decision needs it (then the history
    is replayed through a fresh copy)."""
    calibration: Any = None
    calibration_doc: dict | None = None
    """How to rebuild the calibration after a restart: the reference upload and the fields."""
    frame: dict | None = None
    """The latest frame's picture (PNG bytes) and grid geometry, for the web view."""
    deleted: bool = False
    lock: Any = None  # an asyncio.Lock, made by the app
    mismatches: int = 0
    """Replayed decisions that differed from the recorded ones (0 for a deterministic policy)."""

    def __post_init__(self) -> None:
        if self.state is None:
            self.state = PackState.empty(self.width, self.height)

    @property
    def codec(self) -> ActionCodec:
        return ActionCodec(self.width, self.height, self.rotation, self.items == "polyomino")

    @property
    def polyomino(self) -> bool:
        return self.items == "polyomino"

    @property
    def seed(self) -> int:
        """The seed a randomized policy gets for this bin (from its id)."""
        return int(hashlib.sha256(self.id.encode()).hexdigest()[:8], 16)

    def head(self) -> dict:
        """``{"id", "width", "height", "policy", "rotation"}`` and, for a polyomino bin only,
        ``"items": "polyomino"`` (a rectangle bin's documents are as before)."""
        out = {
            "id": self.id,
            "width": self.width,
            "height": self.height,
            "policy": self.policy_name,
            "rotation": self.rotation,
        }
        if self.polyomino:
            out["items"] = self.items
        return out

    def summary(self) -> dict:
        return {
            **self.head(),
            "steps": len(self.history),
            "pe": self.state.pe,
            "frames": self.calibration_doc is not None,
        }

    def document(self, since: int = 0) -> dict:
        return {
            **self.head(),
            "grid": self.state.free.tolist(),
            "pe": self.state.pe,
            "steps": len(self.history),
            "since": since,
            "history": [json.loads(t) for t in self.history[since:]],
            "frame": None if self.frame is None else self.frame["meta"],
        }

    # -------------------------------------------------------------- deciding
    def check_room(self) -> None:
        """A 409 once the bin has answered :func:`max_steps` items."""
        n = max_steps(self.width, self.height)
        if len(self.history) >= n:
            raise BinError(f"bin {self.id} has answered {n} items, its most; open a new bin", 409)

    def policy_for(self, cache: PolicyCache) -> Any:
        """This bin's policy, replaying the history through a fresh copy when there is none
        (after a restart): the copy is then in the state the uninterrupted one would be."""
        if self.policy is not None:
            return self.policy
        policy = fork(cache.get(self.policy_name), self.seed)
        codec = self.codec
        state = PackState.empty(self.width, self.height)
        for text in self.history:
            ans = json.loads(text)
            state = self._before(state, ans)
            item = answer_item(ans)
            obs, mask = observe(state, item, codec)
            if int(policy.act(obs, mask)) != ans["action"]:
                self.mismatches += 1
            state, _, _ = transition.step(state, item, ans["action"], codec)
        self.policy = policy
        return policy

    @staticmethod
    def _before(state: PackState, ans: dict) -> PackState:
        frame = ans.get("frame")
        return state if frame is None else seen_state(state, np.asarray(frame["grid"]))

    def decide(
        self, cache: PolicyCache, item: Item, seen: np.ndarray | None = None, grid: bool = True
    ) -> tuple:
        """``(answer, next_state)`` for ``item`` (on the camera's grid ``seen`` when given);
        nothing is changed: :meth:`commit` applies it once it is stored. ``grid=False`` leaves
        the answer's ``"grid"`` ``None`` for :func:`answer_text` to write from
        ``next_state.free``."""
        policy = self.policy_for(cache)
        codec = self.codec
        state = self.state if seen is None else seen_state(self.state, seen)
        obs, mask = observe(state, item, codec)
        action = int(act(policy, obs, mask, item))
        nxt, placement, invalid = transition.step(state, item, action, codec)
        ans: dict[str, Any] = {
            "step": nxt.t,
            "item": [item.width, item.height],
            "skip": action == codec.skip,
            "invalid": bool(invalid),
            "row": None if placement is None else placement.row,
            "col": None if placement is None else placement.col,
            "width": None if placement is None else placement.width,
            "height": None if placement is None else placement.height,
            "rotated": bool(placement is not None and placement.rotated),
            "action": action,
            "pe": nxt.pe,
            "grid": nxt.free.tolist() if grid else None,
        }
        if self.polyomino:  # quarter turns from how it arrived, the cells as placed, the mask
            ans["orientation"] = None if placement is None else placement.orientation
            shape = None if placement is None else placement.shape
            ans["shape"] = None if shape is None else [list(r) for r in shape]
            if not item.rectangular:
                ans["mask"] = item.mask.tolist()
        return ans, nxt

    def commit(self, text: str, nxt: PackState, key: str | None, digest: str | None) -> None:
        """Record an answer (its JSON ``text``) and move to its state ``nxt``."""
        self.state = nxt
        self.history.append(text)
        if key is not None:
            self.keys[key] = (digest or "", len(self.history) - 1)

    def replay(self, text: str) -> None:
        """Apply a stored answer (its JSON text, loading the database): the state moves by the
        recorded action; a grid that differs from the stored one is an error."""
        ans = json.loads(text)
        state = self._before(self.state, ans)
        nxt, _, _ = transition.step(state, answer_item(ans), ans["action"], self.codec)
        if nxt.free.tolist() != ans["grid"]:
            raise ValueError(f"bin {self.id} step {ans['step']}: the stored grid does not replay")
        self.state = nxt
        self.history.append(text)
