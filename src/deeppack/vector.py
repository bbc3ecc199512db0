"""A numpy-batched vector env: ``N`` bins stepped at once by array operations.

``gymnasium.make_vec("deeppack/DeepPack-v0", num_envs=N, vectorization_mode="vector_entry_point",
width=W, height=H, ...)`` returns a :class:`DeepPackVectorEnv`. It plays exactly the episodes a
``SyncVectorEnv`` of :class:`~deeppack.env.DeepPackEnv` plays for the same seed (sub-env ``i``
is seeded with ``seed + i`` and draws its sequences from its own generator), with the same
observations, rewards, terminations and masks; ``tests/test_vector.py`` steps both side by side.

The rule is :func:`deeppack.transition.step`, written here for a batch: a skip discards the
item; a feasible placement (inside the bin, on free cells) occupies its cells; an infeasible one
leaves the grid unchanged and discards the item. The Deep-Pack reward labels the 4-connected
clusters of every placing bin in one ``scipy.ndimage.label`` call over the stack (no connection
across bins) and takes the placed item's (the cluster :func:`deeppack.grid.cluster_at` finds).

Autoreset is Gymnasium's default, ``NEXT_STEP``: the step after an episode ends resets that bin
(reward 0, the action ignored) and returns the new episode's first observation.

``info`` holds arrays with one row per bin: ``pe`` (float64), ``placed``, ``skipped``,
``invalid``, ``items_left`` (int64), ``action_mask`` (``(N, W*H + 1)`` int8), ``item``
(``(N, 2)`` int64, ``(0, 0)`` when there is none), ``episode_over`` (bool) and ``placement``: a
dict of a ``placed`` bool array and ``row``, ``col``, ``width``, ``height`` int arrays, -1 where
nothing was placed (the single env's keys, batched).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from scipy import ndimage

from .env import stream_options
from .generators import Generator, make_generator
from .rewards import AreaReward, DeepPackReward, Reward, make_reward
from .types import ActionCodec, Item

# 4-connectivity inside each (H, W) plane of a (K, H, W) stack, none across planes.
_IN_PLANE = np.zeros((3, 3, 3), bool)
_IN_PLANE[1] = [[0, 1, 0], [1, 1, 1], [0, 1, 0]]


class DeepPackVectorEnv(VectorEnv):
    """``num_envs`` Deep-Pack bins in numpy arrays; see the module docstring.

    Args:
        num_envs: number of bins ``N``.
        width, height: bin size (as :class:`~deeppack.env.DeepPackEnv`).
        generator: a generator object or name (as the env).
        reward: ``"deeppack"`` (default), ``"area"`` or a :class:`~deeppack.rewards.DeepPackReward`
            / :class:`~deeppack.rewards.AreaReward` object (their parameters are honoured);
            other reward objects are not supported here (use ``vectorization_mode="sync"``).
        layout: only ``"stacked"`` (``(N, 2, H, W)`` observations).
        render_mode: only ``None``.
        lookahead, buffer, bins: only the defaults (0, 1, ``None``); the stream options are
            refused with a ``ValueError`` (``vectorization_mode="sync"`` steps them).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        width: int = 5,
        height: int = 5,
        generator: str | Generator = "paper-random",
        reward: str | Reward | None = None,
        layout: str = "stacked",
        render_mode: str | None = None,
        lookahead: int = 0,
        buffer: int = 1,
        bins: int | None = None,
    ) -> None:
        if stream_options(lookahead, buffer, bins) != (0, 1, None):
            raise ValueError(
                "the vector env has no lookahead, buffer or bins; use "
                "gymnasium.make_vec(..., vectorization_mode='sync') for them"
            )
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if not 1 <= num_envs <= 1 << 20:
            raise ValueError(f"num_envs must be in 1..{1 << 20}, got {num_envs}")
        for name, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"bin {name} must be a positive integer, got {v!r}")
        if layout != "stacked":
            raise ValueError("the vector env gives the stacked (N, 2, H, W) layout only")
        if render_mode is not None:
            raise ValueError("the vector env does not render; use vectorization_mode='sync'")
        self.reward_fn = make_reward(reward)
        if type(self.reward_fn) not in (DeepPackReward, AreaReward):
            raise ValueError(
                f"the vector env computes DeepPackReward and AreaReward only, not "
                f"{type(self.reward_fn).__name__}; use vectorization_mode='sync'"
            )
        self.num_envs = int(num_envs)
        self.width, self.height = int(width), int(height)
        self.codec = ActionCodec(self.width, self.height)
        self.generator = make_generator(generator)
        if getattr(self.generator, "shapes", "rect") != "rect":
            raise ValueError(
                f"the vector env packs rectangles only; generator {self.generator.name!r} makes "
                "irregular items: use DeepPackEnv(items='polyomino') or vectorization_mode='sync'"
            )
        self.render_mode = None
        self.single_observation_space = spaces.Box(
            0, 1, (2, self.height, self.width), dtype=np.uint8
        )
        self.single_action_space = spaces.Discrete(self.codec.n)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        N, H, W = self.num_envs, self.height, self.width
        self._rngs: list[np.random.Generator] = [seeding.np_random(None)[0] for _ in range(N)]
        self._seq = np.zeros((N, 1, 2), np.int64)  # (N, L, 2): each bin's items, w and h
        self._n = np.zeros(N, np.int64)
        self._free = np.ones((N, H, W), np.uint8)
        self._nfree = np.full(N, H * W, np.int64)  # free cells per bin
        self._mask_now = np.ones((N, W * H + 1), np.int8)  # the masks last handed out
        self._t = np.zeros(N, np.int64)
        self._counts = np.zeros((N, 3), np.int64)  # placed, skipped, invalid
        self._done = np.ones(N, bool)
        self._autoreset = np.zeros(N, bool)
        self._rr = np.arange(H)[None, :, None]  # (1, H, 1)
        self._footprints = self._cover = None
        if W * H <= _FOOTPRINT_CELLS:
            self._footprints, self._cover = _footprint_tables(W, H)
        self._cc = np.arange(W)[None, None, :]  # (1, 1, W)

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start every bin; ``seed`` an int (bin ``i`` gets ``seed + i``) or one per bin.

        ``options={"items": [[(w, h), ...], ...]}`` fixes each bin's first sequence.
        """
        N = self.num_envs
        if seed is None or isinstance(seed, (int, np.integer)):
            seeds = [None if seed is None else int(seed) + i for i in range(N)]
        else:
            seeds = list(seed)
            if len(seeds) != N:
                raise ValueError(f"{len(seeds)} seeds for {N} envs")
        given = (options or {}).get("items")
        if given is not None and len(given) != N:
            raise ValueError(f"options['items'] has {len(given)} sequences for {N} envs")
        for i in range(N):
            self._rngs[i] = seeding.np_random(seeds[i])[0]
            self._start(i, None if given is None else given[i])
        self._autoreset[:] = self._done  # an episode over at once (no items) restarts next step
        w, h = self._current()
        return self._obs(w, h), self._info(self._no_placement(), w, h)

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One action per bin; bins whose episode ended last step are reset instead."""
        a = np.asarray(actions)
        if a.shape != (self.num_envs,) or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(
                f"actions must be {self.num_envs} integers in 0..{self.codec.n - 1}, "
                f"got shape {a.shape} dtype {a.dtype}"
            )
        if ((a < 0) | (a >= self.codec.n)).any():
            bad = a[(a < 0) | (a >= self.codec.n)][0]
            raise ValueError(f"action {bad} outside Discrete({self.codec.n})")
        a = a.astype(np.int64)
        rewards = np.zeros(self.num_envs, np.float64)
        reset_now = np.flatnonzero(self._autoreset)
        if reset_now.size:
            self._restart(reset_now)
        live = np.flatnonzero(~self._autoreset)
        placement = self._no_placement()
        if live.size:
            rewards[live] = self._apply(live, a[live], placement)
        terminated = np.zeros(self.num_envs, bool)
        terminated[live] = self._done[live]
        if self.reward_fn.__class__ is DeepPackReward:
            ended = live[self._done[live]]
            rewards[ended] += self.reward_fn.k * self._pe()[ended]
        self._autoreset = terminated.copy()
        truncated = np.zeros(self.num_envs, bool)
        w, h = self._current()
        return self._obs(w, h), rewards, terminated, truncated, self._info(placement, w, h)

    # ------------------------------------------------------------------ the rule, batched
    def _start(self, i: int, items: list | None) -> None:
        if items is None:  # a generator's items: checked in bulk
            arr = self._parse(self.generator.item_array(self._rngs[i], self.width, self.height))
        else:  # a user's: every item checked as the env checks it
            parsed = [Item.parse(it, self.width, self.height) for it in items]
            if not all(it.rectangular for it in parsed):
                raise ValueError(
                    "the vector env packs rectangles only, got an irregular item (a mask): use "
                    "DeepPackEnv(items='polyomino') or vectorization_mode='sync'"
                )
            arr = np.array(parsed, np.int64).reshape(-1, 2)
        self._load(np.array([i]), [arr])

    def _restart(self, idx: np.ndarray) -> None:
        """:meth:`_start` bins ``idx`` on their generators' next sequences, in bulk."""
        W, H = self.width, self.height
        drawn = [self.generator.item_array(self._rngs[i], W, H) for i in idx]
        arrs = [np.asarray(a) for a in drawn]
        if all(a.ndim == 2 and a.shape[1] == 2 and len(a) for a in arrs):
            cat = np.concatenate(arrs)
            ok = np.issubdtype(cat.dtype, np.integer) and bool(
                ((cat[:, 0] >= 1) & (cat[:, 0] <= W) & (cat[:, 1] >= 1) & (cat[:, 1] <= H)).all()
            )
        else:
            ok = False
        if not ok:  # something unexpected: bin by bin, through the env's own item check
            arrs = [self._parse(a) for a in drawn]
        self._load(idx, arrs)

    def _load(self, idx: np.ndarray, arrs: list[np.ndarray]) -> None:
        """Empty bins ``idx`` and give bin ``idx[j]`` the checked items ``arrs[j]``."""
        lens = np.array([len(a) for a in arrs], np.int64)
        if lens.max(initial=0) > self._seq.shape[1]:  # grow the padded sequence table
            grown = np.zeros((self.num_envs, int(lens.max()), 2), np.int64)
            grown[:, : self._seq.shape[1]] = self._seq
            self._seq = grown
        for i, arr in zip(idx, arrs, strict=True):
            self._seq[i, : len(arr)] = arr
        self._n[idx] = lens
        self._free[idx] = 1
        self._nfree[idx] = self.width * self.height
        self._t[idx] = 0
        self._counts[idx] = 0
        self._done[idx] = lens == 0

    def _parse(self, items: np.ndarray) -> np.ndarray:
        """``(n, 2)`` int64 items from a generator; anything unexpected goes through the env's
        own item check, which names the bad item."""
        arr = np.asarray(items)
        if arr.size == 0 and len(items) == 0:
            return np.zeros((0, 2), np.int64)
        if arr.ndim == 2 and arr.shape[1] == 2 and np.issubdtype(arr.dtype, np.integer):
            w, h = arr[:, 0], arr[:, 1]
            if ((w >= 1) & (w <= self.width) & (h >= 1) & (h <= self.height)).all():
                return arr.astype(np.int64)
        return np.array([Item.parse(it, self.width, self.height) for it in items], np.int64)

    def _current(self) -> tuple[np.ndarray, np.ndarray]:
        """``(w, h)`` ``(N,)`` of each bin's current item, 0 where there is none."""
        t = np.minimum(self._t, self._seq.shape[1] - 1)
        cur = self._seq[np.arange(self.num_envs), t]  # (N, 2)
        live = ~self._done
        return cur[:, 0] * live, cur[:, 1] * live

    def _apply(self, idx: np.ndarray, a: np.ndarray, placement: dict) -> np.ndarray:
        """Step bins ``idx`` with actions ``a``; returns their step rewards."""
        H, W = self.height, self.width
        w, h = self._current()
        w, h = w[idx], h[idx]
        skip = a == self.codec.skip
        r, c = np.divmod(np.where(skip, 0, a), W)
        # feasible = the mask handed out with this item (inside the bin, on free cells)
        put = ~skip & (self._mask_now[idx, a] == 1)
        bad = ~skip & ~put
        k = idx[put]
        rp, cp, wp, hp = r[put], c[put], w[put], h[put]
        if self._cover is not None:  # (K placing, H, W): the placed items' cells
            cov = self._cover[wp, hp, rp * W + cp].reshape(-1, H, W)
        else:
            cov = (
                (self._rr >= rp[:, None, None])
                & (self._rr < (rp + hp)[:, None, None])
                & (self._cc >= cp[:, None, None])
                & (self._cc < (cp + wp)[:, None, None])
            )
        self._free[k] &= ~cov
        self._nfree[k] -= wp * hp
        self._counts[idx, 0] += put
        self._counts[idx, 1] += skip
        self._counts[idx, 2] += bad
        self._t[idx] += 1
        self._done[idx] = (self._t[idx] >= self._n[idx]) | (self._nfree[idx] == 0)
        placement["placed"][k] = True
        for key, v in (("row", r), ("col", c), ("width", w), ("height", h)):
            placement[key][k] = v[put]
        out = np.zeros(idx.size, np.float64)
        rf = self.reward_fn
        out[bad] = rf.invalid_penalty
        if isinstance(rf, AreaReward):
            out[put] = (w * h)[put] / (W * H)
        elif put.any():
            size, bbox = _clusters(self._free[k] == 0, cov)
            out[put] = rf.cluster_scale * size * (size / bbox)
        return out

    # ------------------------------------------------------------------ views
    def _pe(self) -> np.ndarray:
        cells = self.width * self.height
        return (cells - self._nfree) / cells

    def _masks(self, w: np.ndarray, h: np.ndarray) -> np.ndarray:
        """``(N, W*H + 1)`` int8 action masks for items ``(w, h)`` (skip always 1)."""
        if self._footprints is not None:
            return self._masks_footprints(w, h)
        return self._masks_bits(w, h) if self.width <= 64 else self._masks_table(w, h)

    def _masks_footprints(self, w: np.ndarray, h: np.ndarray) -> np.ndarray:
        """:meth:`_masks` for bins of at most :data:`_FOOTPRINT_CELLS` cells: the whole grid is
        a few ``uint64`` words (bit ``r*W + c`` is cell ``(r, c)`` free), and a placement is
        feasible when its footprint's bits (a table built once per bin size) are all free."""
        N, cells = self.num_envs, self.width * self.height
        nbytes = self._footprints.shape[2] * 8
        packed = np.zeros((N, nbytes), np.uint8)
        packed[:, : (cells + 7) // 8] = np.packbits(
            self._free.reshape(N, cells), axis=1, bitorder="little"
        )
        occupied = ~packed.view(np.uint64)  # (N, words); bits past the grid count as occupied
        foot = self._footprints[w, h]  # (N, words, cells); all ones where it leaves the bin
        clash = foot[:, 0] & occupied[:, :1]
        for k in range(1, foot.shape[1]):
            clash |= foot[:, k] & occupied[:, k : k + 1]
        ok = clash == 0
        mask = np.ones((N, self.codec.n), np.int8)
        mask[:, :-1] = ok
        return mask

    def _masks_table(self, w: np.ndarray, h: np.ndarray) -> np.ndarray:
        """:meth:`_masks` for any width, from each bin's summed-area table."""
        N, H, W = self.num_envs, self.height, self.width
        occ = 1 - self._free.astype(np.int32)
        sat = np.zeros((N, H + 1, W + 1), np.int32)
        np.cumsum(np.cumsum(occ, axis=1), axis=2, out=sat[:, 1:, 1:])
        r, c = self._rr, self._cc  # (1, H, 1), (1, 1, W)
        hh, ww = h[:, None, None], w[:, None, None]
        r2, c2 = np.minimum(r + hh, H), np.minimum(c + ww, W)  # (N, H, W) clipped corners
        flat = sat.ravel()
        base = (np.arange(N) * ((H + 1) * (W + 1)))[:, None, None]
        top, bottom = base + r * (W + 1), base + r2 * (W + 1)  # row offsets into the tables
        window = flat[bottom + c2] - flat[top + c2] - flat[bottom + c] + flat[top + c]
        ok = (window == 0) & (r + hh <= H) & (c + ww <= W) & (ww > 0)
        mask = np.ones((N, self.codec.n), np.int8)
        mask[:, :-1] = ok.reshape(N, -1)
        return mask

    def _masks_bits(self, w: np.ndarray, h: np.ndarray) -> np.ndarray:
        """:meth:`_masks` for bins at most 64 wide, on one ``uint64`` bit row per grid row.

        Bit ``c`` of row ``i`` is cell ``(i, c)`` free. ``w`` cells free from ``c`` on is the AND
        of the row shifted by ``0 .. w-1``, built from ANDs of doubling spans (``w`` in binary,
        its own per bin); ``h`` such rows from ``r`` on is the same over rows. Bits past the
        bin's edge are 0, so a window that leaves the bin is never feasible."""
        N, H, W = self.num_envs, self.height, self.width
        packed = np.zeros((N, H, 8), np.uint8)
        packed[:, :, : (W + 7) // 8] = np.packbits(self._free, axis=2, bitorder="little")
        rows = packed.view(np.uint64)[:, :, 0]  # (N, H)
        wu, hu = w.astype(np.uint64)[:, None], h.astype(np.int64)
        fit = np.full((N, H), np.uint64(0xFFFFFFFFFFFFFFFF))
        span, shift = rows, np.zeros((N, 1), np.uint64)
        for j in range(W.bit_length()):
            if j:  # span: 2**j free cells from each bit on
                span = span & (span >> np.uint64(1 << (j - 1)))
            take = ((wu >> np.uint64(j)) & np.uint64(1)).astype(bool)
            fit = np.where(take, fit & (span >> shift), fit)
            shift = shift + take.astype(np.uint64) * np.uint64(1 << j)
        # the same over rows: rows past the bin are 0 (nothing fits there)
        stack = np.zeros((N, 2 * H + 1), np.uint64)
        stack[:, :H] = fit
        out = np.full((N, H), np.uint64(0xFFFFFFFFFFFFFFFF))
        offset = np.zeros(N, np.int64)
        idx = np.arange(H)[None, :]
        span = stack
        for j in range(H.bit_length()):
            if j:
                k = 1 << (j - 1)
                span = span & np.concatenate([span[:, k:], np.zeros((N, k), np.uint64)], axis=1)
            take = ((hu >> j) & 1).astype(bool)
            got = np.take_along_axis(span, np.minimum(idx + offset[:, None], 2 * H), axis=1)
            out = np.where(take[:, None], out & got, out)
            offset = offset + take * (1 << j)
        out &= np.where(w > 0, np.uint64(0xFFFFFFFFFFFFFFFF), np.uint64(0))[:, None]
        bits = (out[:, :, None] >> np.arange(W, dtype=np.uint64)) & np.uint64(1)
        mask = np.ones((N, self.codec.n), np.int8)
        mask[:, :-1] = bits.reshape(N, -1)
        return mask

    def _obs(self, w: np.ndarray, h: np.ndarray) -> np.ndarray:
        obs = np.empty((self.num_envs, 2, self.height, self.width), np.uint8)
        obs[:, 0] = self._free
        item = (self._rr < h[:, None, None]) & (self._cc < w[:, None, None])
        obs[:, 1] = ~item
        return obs

    def _no_placement(self) -> dict[str, np.ndarray]:
        N = self.num_envs
        out: dict[str, np.ndarray] = {"placed": np.zeros(N, bool)}
        out.update({k: np.full(N, -1, np.int64) for k in ("row", "col", "width", "height")})
        return out

    def _info(self, placement: dict[str, np.ndarray], w: np.ndarray, h: np.ndarray) -> dict:
        left = np.where(self._done, 0, self._n - self._t)
        self._mask_now = self._masks(w, h)  # the next step checks its actions against these
        info: dict[str, Any] = {
            "pe": self._pe(),
            "placed": self._counts[:, 0].copy(),
            "skipped": self._counts[:, 1].copy(),
            "invalid": self._counts[:, 2].copy(),
            "action_mask": self._mask_now.copy(),
            "item": np.stack([w, h], axis=1),
            "items_left": left,
            "episode_over": self._done.copy(),
            "placement": placement,
        }
        return info

    def action_masks(self) -> np.ndarray:
        """The current ``(N, W*H + 1)`` action masks (for maskable algorithms)."""
        return self._masks(*self._current())


# Up to here the footprint tables beat the bit rows (benchmarks/vector_step.py); both tables
# together are under 6 MB at 160 cells.
_FOOTPRINT_CELLS = 160


def _footprint_tables(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """``(footprints, cover)`` of every ``w x h`` item at every top-left cell ``r*W + c``.

    ``cover``, ``(W+1, H+1, W*H, W*H)`` bool: the cells the item covers there (bit
    ``r'*W + c'`` is cell ``(r', c')``). ``footprints``, ``(W+1, H+1, words, W*H)`` uint64:
    the same cells as bits, all ones (the bits past the grid too, which are never free) for an
    item that leaves the bin there and for ``w == 0`` or ``h == 0`` (no item), which no bin can
    take."""
    W, H, cells = width, height, width * height
    words = cells // 64 + 1  # at least one bit past the grid, which is never free
    table = np.zeros((W + 1, H + 1, cells, words * 64), bool)
    r = np.arange(H)[:, None]
    c = np.arange(W)[None, :]
    for w in range(W + 1):
        for h in range(H + 1):
            # cells[k] of the footprint at top-left (R, C): R <= r < R+h and C <= c < C+w
            rows = (r[None, None] >= np.arange(H)[:, None, None, None]) & (
                r[None, None] < np.arange(H)[:, None, None, None] + h
            )  # (H_top, 1, H, 1)
            cols = (c[None, None] >= np.arange(W)[None, :, None, None]) & (
                c[None, None] < np.arange(W)[None, :, None, None] + w
            )  # (1, W_left, 1, W)
            table[w, h, :, :cells] = (rows & cols).reshape(cells, cells)
            inside = (np.arange(H)[:, None] + h <= H) & (np.arange(W)[None, :] + w <= W)
            table[w, h, ~inside.ravel() | (w == 0) | (h == 0)] = True  # nothing takes these
    packed = np.packbits(table, axis=3, bitorder="little")  # (W+1, H+1, cells, words*8)
    words_last = np.ascontiguousarray(packed).view(np.uint64)  # (W+1, H+1, cells, words)
    footprints = np.ascontiguousarray(words_last.transpose(0, 1, 3, 2))  # one word's bits together
    return footprints, np.ascontiguousarray(table[..., :cells])


def _clusters(occupied: np.ndarray, seed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Size and bounding-box area of the 4-connected occupied cluster containing ``seed``.

    Args:
        occupied: ``(K, H, W)`` bool, occupied cells of each bin.
        seed: ``(K, H, W)`` bool, cells known to be in the cluster (the placed item's).

    Returns:
        ``(size, bbox_area)``, each ``(K,)`` int64.
    """
    labels, _ = ndimage.label(occupied, structure=_IN_PLANE)  # bins never connect to each other
    K = occupied.shape[0]
    first = seed.reshape(K, -1).argmax(axis=1)  # a cell of each placed item
    mine = labels.reshape(K, -1)[np.arange(K), first]
    grown = labels == mine[:, None, None]
    size = grown.sum(axis=(1, 2))
    rows, cols = grown.any(axis=2), grown.any(axis=1)  # (K, H), (K, W)
    H, W = rows.shape[1], cols.shape[1]
    r0, r1 = rows.argmax(1), H - 1 - rows[:, ::-1].argmax(1)
    c0, c1 = cols.argmax(1), W - 1 - cols[:, ::-1].argmax(1)
    return size, (r1 - r0 + 1) * (c1 - c0 + 1)
