"""The generalist as a policy: one object for every bin, which it reads from the observation.

For the current item it takes the ``top_k`` feasible placements with the most contact (as the
strong agent does for 10 x 10 and larger), builds each afterstate and skip's, and picks

    argmax_a  placed_area(a) / (W*H)  +  V(afterstate(a))  -  column bias

with ``V`` the size-generic :class:`~.net.ConvValueNet` (:func:`score_item`, which the trainer
plays with too), its convolutions recomputed only around each placement
(:meth:`~.net.ConvValueNet.pooled_placements`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..afterstate.policy import AfterstatePolicy
from ..afterstate.scoring import Decision, candidate_perimeters, select_candidates
from .net import ConvValueNet, StreamStats, global_features


def afterstates(free: np.ndarray, w: int, h: int, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """``(K+1, H, W)`` uint8: the bin after each placement ``(rows[k], cols[k])`` of a ``w x h``
    item, then the bin as it is (skip)."""
    K = rows.size
    out = np.repeat(free[None], K + 1, axis=0)
    for k in range(K):
        out[k, rows[k] : rows[k] + h, cols[k] : cols[k] + w] = 0
    return out


def score_item(
    net: ConvValueNet,
    free: np.ndarray,
    w: int,
    h: int,
    feasible: np.ndarray,
    stats: StreamStats,
    prior_only: bool = False,
    cache: dict | None = None,
    symmetry: str = "none",
    cache_t: dict | None = None,
) -> Decision:
    """Score the ``top_k`` placements of a ``w x h`` item and skip (the item not yet in
    ``stats``; at least one feasible placement). ``prior_only`` scores with the prior alone
    (the learned part at zero, as training starts), without computing the net. ``cache``: see
    :meth:`~.net.ConvValueNet.pooled_placements`. ``symmetry="transpose"`` averages ``V`` with
    its value on the transposed bin (an ``H x W`` bin, the item and the stream turned with it;
    ``cache_t`` is that frame's cache): the candidates are chosen once; ``"transposed"`` scores
    in that frame alone (``orient="stream"``'s turned decisions).

    Returns:
        The :class:`~deeppack.agents.afterstate.scoring.Decision` (scores: placements, then
        skip).
    """
    cfg = net.config
    H, W = free.shape
    rows, cols, contact = select_candidates(free, w, h, feasible, cfg.top_k, True)
    per = candidate_perimeters(free, w, h, contact).astype(np.float32)
    n_free = int(free.sum())
    share = np.full(rows.size + 1, (n_free - w * h) / (W * H), np.float32)
    share[-1] = n_free / (W * H)
    seen = stats.see(w, h, w * h, W, H)
    g = global_features(share, per, W, H, seen)
    g[-1] = global_features(share[-1:], per[-1:], W, H, seen.discard(w * h))[0]
    if prior_only:
        v = -np.float32(cfg.prior) * per
    else:
        if symmetry not in ("none", "transpose", "transposed"):
            raise ValueError(f"the generalist averages over 'none' or 'transpose', not {symmetry}")
        if symmetry != "transposed":
            v = net.head(net.pooled_placements(free, rows, cols, w, h, cache), g)
        if symmetry != "none":
            seen_t = seen.transposed()
            g_t = global_features(share, per, H, W, seen_t)
            g_t[-1] = global_features(share[-1:], per[-1:], H, W, seen_t.discard(w * h))[0]
            free_t = np.ascontiguousarray(free.T)
            v_t = net.head(net.pooled_placements(free_t, cols, rows, h, w, cache_t), g_t)
            v = v_t if symmetry == "transposed" else (v + v_t) / 2
    v[:-1] += w * h / (W * H)
    if cfg.column_bias and rows.size:
        # leftmost-column ties among the placements; skip is judged against the chosen
        # placement's score without the tie-break (which on a large bin outweighs a small
        # item's reward): shift skip by the chosen one's bias
        bias = cfg.column_bias * (cols + rows / H) / W
        v[:-1] -= bias
        v[-1] -= bias[int(np.argmax(v[:-1]))]
    v[-1] -= cfg.skip_margin
    if not np.isfinite(v).all():
        raise ValueError(
            f"the generalist's scores on a {W} x {H} bin are not finite (its weights or scales "
            "overflow float32)"
        )
    if n_free == w * h:  # the item fills the bin: PE 1, the best any play can reach
        v[-1] = -np.inf
    return Decision(rows, cols, v)


GENERALIST_SYMMETRIES = ("none", "transpose")
"""The frames the generalist can average ``V`` over (it plays any bin, so ``"transpose"``
works on rectangular bins too: the transposed frame is an ``H x W`` bin)."""


@dataclass
class _Bin:
    """The bin the policy is acting in (read from each observation)."""

    width: int
    height: int


class GeneralistPolicy(AfterstatePolicy):
    """The size-generic strong agent: any bin, read from the observation (rectangular items,
    without rotation).

    Args:
        net: the value.
        name: the policy's name in tables.
        meta: the model file's metadata.
        bin_size: the one ``(width, height)`` it plays (``deeppack.load("WxH")``, named for a
            bin); ``None``: any bin.
    """

    description = "size-generic convolutional afterstate value + lookahead over top placements"

    def __init__(
        self,
        net: ConvValueNet,
        name: str = "generalist",
        meta: dict | None = None,
        symmetry: str = "none",
        bin_size: tuple[int, int] | None = None,
    ):
        self.net = net
        self.stats = StreamStats()
        self._cache: dict = {}
        self._cache_t: dict = {}
        self.bin_size = bin_size
        super().__init__(_Bin(*(bin_size or (0, 0))), name=name, meta=meta, symmetry=symmetry)

    def play_bin(self, width: int, height: int) -> None:
        """Play only the ``width x height`` bin from now on (as ``deeppack.load("WxH")`` names
        it), so its stream statistics can count items before its first decision (a gate's
        fallback, kept in step by the model it stands in for)."""
        self.bin_size = (width, height)
        self.config = _Bin(width, height)

    @property
    def symmetry(self) -> str:
        """Frames ``V`` is averaged over: :data:`GENERALIST_SYMMETRIES`."""
        return self._symmetry

    @symmetry.setter
    def symmetry(self, value: str) -> None:
        if value not in GENERALIST_SYMMETRIES:
            raise ValueError(
                f"the generalist's symmetry is one of {GENERALIST_SYMMETRIES}, got {value!r}"
            )
        if value != "none" and self._orient != "none":
            raise ValueError(f"symmetry {value!r} with orient={self._orient!r}: set orient first")
        self._symmetry = value

    @property
    def orient(self) -> str:
        """``"none"`` (the default) or ``"stream"``: as the strong agent's
        (:attr:`~deeppack.agents.afterstate.policy.AfterstatePolicy.orient`), each decision
        scored in the bin's own frame or, when the items seen so far look like a turned stream,
        in the transposed frame alone; with ``symmetry="none"`` only. A rectangular bin's
        transposed frame is the ``H x W`` bin, which the generalist plays as well."""
        return self._orient

    @orient.setter
    def orient(self, value: str) -> None:
        if value not in self.ORIENTS:
            raise ValueError(f"orient must be one of {self.ORIENTS}, got {value!r:.30}")
        if value != "none" and self._symmetry != "none":
            raise ValueError(f"orient={value!r} needs symmetry 'none', not {self._symmetry!r}")
        self._orient = value

    def reset(self, seed: int | None = None) -> None:
        """Clear the episode's counters and stream statistics (:meth:`_new_episode`) and the
        feature cache."""
        super().reset(seed)
        self._cache, self._cache_t = {}, {}

    def act_item(self, free, item, action_mask, observation) -> int:
        """The best-scoring feasible action (skip when skip scores best or nothing fits), in the
        bin the observation shows (decoded, as :meth:`act` and the gates of other models hand
        it)."""
        H, W = free.shape
        if self.bin_size is not None and self.bin_size != (W, H):
            bw, bh = self.bin_size
            raise ValueError(
                f"{self.name} is for a {bw} x {bh} bin, the observation is "
                f"{W} x {H} (agent:generalist plays any bin)"
            )
        self.config = _Bin(W, H)
        return super().act_item(free, item, action_mask, observation)

    def _new_episode(self) -> None:
        """Clear the counters and the stream statistics."""
        super()._new_episode()
        self.stats = StreamStats()

    def _count(self, item, skipped: bool) -> None:
        """The counters, and the stream statistics with the item (discarded when skipped)."""
        super()._count(item, skipped)
        w, h = item.width, item.height
        self.stats = self.stats.see(w, h, w * h, self.config.width, self.config.height)
        if skipped:
            self.stats = self.stats.discard(w * h)

    def score(self, free: np.ndarray, items: list[tuple]) -> list[Decision]:
        """:func:`score_item` for each orientation offered."""
        one = len(items) == 1  # one orientation: one set of bins to cache
        cache, cache_t = (self._cache, self._cache_t) if one else (None, None)
        return [
            score_item(
                self.net,
                free,
                e[0],
                e[1],
                e[2],
                self.stats,
                cache=cache,
                symmetry=self._frames(),
                cache_t=cache_t,
            )
            for e in items
        ]
