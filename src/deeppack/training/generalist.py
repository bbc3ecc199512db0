"""Training the generalist's size-generic value (:mod:`deeppack.agents.generalist`).

The loop (:func:`train`), fitted value iteration on afterstates, as the strong trainer's
(:mod:`deeppack.training.afterstate`) but over many bins and streams at once:

1. **Start at the prior.** The MLP's last layer starts at zero, so ``V`` is the max-contact prior
   and the first policy is max contact on its top placements, leftmost ties.
2. **Each round** plays ``episodes_per_round`` episodes, each on its own bin (sides drawn in
   ``sides``, a share ``big_share`` of them in ``big_sides``) and its own stream family (drawn
   from ``families``). Each episode is a *branch sample* (:func:`branch_sample`): play
   epsilon-greedily to a random decision, then take every option the lookahead scores there
   (its ``top_k`` placements and skip) and play the rest of the *same* sequence greedily from
   each. The options share their future, so the differences of their returns are what the
   lookahead needs to rank them, measured without the noise of the stream. The samples go to
   the replay of their bin size; then ``updates_per_round`` Adam steps (:func:`fit_step`),
   each on a batch of one size, on the error of the within-sample differences plus a little
   of the absolute error.
3. **Validation** every ``val_every`` rounds on a fixed set of held-out sequences (seed
   ``val_seed``, disjoint from the training seeds and from every named benchmark's), over the
   bins :data:`VAL_BINS` and every training family. The best weights so far are written to
   ``out`` (atomically) with the figures.

Episodes step a :class:`~deeppack.types.PackState` with :func:`deeppack.transition.step`, the
env's rule, and decide with :func:`deeppack.agents.generalist.score_item`, the policy's scorer.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .. import grid as G
from .. import transition
from ..agents.afterstate.scoring import free_perimeter
from ..agents.generalist import (
    ConvValueNet,
    GeneralistConfig,
    StreamStats,
    load_generalist,
    save_generalist,
    score_item,
    torch_value,
)
from ..agents.generalist.net import N_GLOBALS, from_torch, global_features, planes, to_torch
from ..generators import make_generator
from ..types import ActionCodec, PackState
from .common import SigintFlag

FAMILIES = ("cut", "strip", "turned:strip", "paper-random", "small", "unit", "squares")
"""The stream families trained on by default (generator names)."""

VAL_BINS = ((5, 5), (7, 7), (10, 10), (12, 8), (8, 12), (15, 15), (20, 20))
"""The bins of the validation set (each with every family)."""


@dataclass
class GeneralistTrainConfig:
    """Everything the generalist trainer reads."""

    net: GeneralistConfig = field(default_factory=GeneralistConfig)
    families: tuple[str, ...] = FAMILIES
    """Stream families (generator names), drawn uniformly per episode."""
    sides: tuple[int, int] = (3, 20)
    """Each side of a training bin is drawn uniformly in this range ..."""
    big_share: float = 0.1
    """... except for this share of episodes, whose sides are drawn in ``big_sides``."""
    big_sides: tuple[int, int] = (16, 40)
    rounds: int = 100
    episodes_per_round: int = 200
    updates_per_round: int = 200
    batch_size: int = 128
    replay_per_size: int = 4000
    """Most recent branch samples kept for each bin size."""
    abs_weight: float = 0.1
    """Weight of the absolute error in the loss (the within-sample differences weigh 1)."""
    branch_points: int = 1
    """Decisions branched per episode."""
    prior_rollouts: bool = False
    """Play the branches out with the prior policy (fast, and a fixed target: ``V`` learns the
    prior's action values) instead of the current greedy one."""
    rollout_model: str = ""
    """Play the branches out greedily with this frozen generalist model instead (``V`` learns
    its action values: with ``init`` the same model, a second step of policy iteration)."""
    eps_start: float = 0.05
    """Chance of a random placement among the scored ones, at the first round ..."""
    eps_end: float = 0.01
    """... decayed linearly to this at the last round."""
    lr: float = 1e-3
    """Adam learning rate, cosine-decayed to 10 % over the rounds."""
    val_every: int = 5
    val_per_cell: int = 6
    """Validation episodes per (bin, family) cell."""
    seed: int = 12345
    val_seed: int = 99_500
    time_budget_s: float = 0.0
    """Stop after this many seconds (0 = no limit)."""
    init: str = ""
    """Start from this generalist model's weights (same config)."""


def play(
    net: ConvValueNet,
    items: list,
    width: int,
    height: int,
    eps: float = 0.0,
    rng: np.random.Generator | None = None,
    start: tuple[PackState, StreamStats] | None = None,
    stop_at: int | None = None,
    prior_only: bool = False,
) -> tuple[PackState, StreamStats]:
    """Play ``items`` greedily (epsilon-greedy with ``rng``) from ``start`` (default: an empty
    bin), up to the decision ``stop_at`` (default: the end, or a full bin); returns the state
    and the stream statistics there. ``prior_only`` plays the prior policy (max contact on the
    top placements, leftmost ties) without the net."""
    codec = ActionCodec(width, height)
    state, stats = start or (PackState.empty(width, height), StreamStats())
    cache: dict = {}  # the bins' feature maps, as the policy keeps them
    for i, item in enumerate(items):
        if state.full or (stop_at is not None and i >= stop_at):
            break
        w, h = (int(v) for v in item)
        feas = G.feasible_map(state.free, w, h)
        action = codec.skip
        if feas.any():
            dec = score_item(net, state.free, w, h, feas, stats, prior_only, cache)
            best = int(np.argmax(dec.scores))
            if rng is not None and eps > 0 and rng.random() < eps:
                best = int(rng.integers(dec.rows.size))
            if best < dec.rows.size:
                action = codec.encode(dec.rows[best], dec.cols[best])
        state, stats = _step(state, stats, (w, h), action, codec)
    return state, stats


def _step(state: PackState, stats: StreamStats, item, action: int, codec: ActionCodec):
    """One decision: the env's transition and the stream statistics after it."""
    w, h = item
    state, placement, _ = transition.step(state, item, action, codec)
    stats = stats.see(w, h, w * h, codec.width, codec.height)
    return state, (stats.discard(w * h) if placement is None else stats)


def branch_sample(
    net: ConvValueNet,
    items: list,
    width: int,
    height: int,
    eps: float,
    rng: np.random.Generator,
    points: int = 1,
    prior_rollouts: bool = False,
    rollout_net: ConvValueNet | None = None,
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Every option of a decision played out on the same future (common random numbers), at
    ``points`` random decisions of one episode.

    Plays epsilon-greedily; at each chosen decision takes every scored placement and skip, and
    plays the rest of the *same* sequence greedily from each afterstate: with the net itself, or
    with the prior policy when ``prior_rollouts`` (then ``V`` learns the prior's action values,
    and acting on them is a step of policy improvement over it), or with ``rollout_net``.
    Returns one ``(bins (n, H, W), g (n, N_GLOBALS), area placed after each over W*H (n,))``
    per decision that had something to place.
    """
    codec = ActionCodec(width, height)
    HW = width * height
    n = len(items)
    at = sorted(set(int(t) for t in rng.integers(n, size=points))) if n else []
    state, stats = PackState.empty(width, height), StreamStats()
    done = 0
    out = []
    for t in at:
        state, stats = play(net, items[done:t], width, height, eps, rng, start=(state, stats))
        done = t
        if state.full:
            break
        w, h = (int(v) for v in items[t])
        feas = G.feasible_map(state.free, w, h)
        if not feas.any():
            continue
        dec = score_item(net, state.free, w, h, feas, stats)
        actions = [codec.encode(r, c) for r, c in zip(dec.rows, dec.cols, strict=True)]
        grids, gs, future = [], [], []
        player = net if rollout_net is None else rollout_net
        for action in [*actions, codec.skip]:
            after, seen = _step(state, stats, (w, h), action, codec)
            end, _ = play(
                player,
                items[t + 1 :],
                width,
                height,
                start=(after, seen),
                prior_only=prior_rollouts,
            )
            free = after.free
            per = np.array([free_perimeter(free) / HW], np.float32)
            share = np.array([free.mean()], np.float32)
            grids.append(free.copy())
            gs.append(global_features(share, per, width, height, seen))
            future.append((int(free.sum()) - int(end.free.sum())) / HW)
        out.append(
            (np.stack(grids).astype(np.uint8), np.concatenate(gs), np.array(future, np.float32))
        )
    return out


class GroupReplay:
    """A ring buffer per bin size of branch samples (up to ``group`` afterstates each, with
    their ``g``, returns and a validity mask)."""

    def __init__(self, capacity: int, group: int) -> None:
        self.capacity = capacity
        self.group = group
        self.buckets: dict[tuple[int, int], list] = {}

    def add(self, grids: np.ndarray, g: np.ndarray, y: np.ndarray) -> None:
        key = grids.shape[1:]
        if key not in self.buckets:
            c = self.capacity
            self.buckets[key] = [
                np.zeros((c, self.group, *key), np.uint8),
                np.zeros((c, self.group, N_GLOBALS), np.float32),
                np.zeros((c, self.group), np.float32),
                np.zeros((c, self.group), bool),
                0,  # samples held
                0,  # next slot
            ]
        b = self.buckets[key]
        n = min(len(y), self.group)
        i = b[5]
        b[0][i, :n], b[1][i, :n], b[2][i, :n] = grids[:n], g[:n], y[:n]
        b[3][i] = False
        b[3][i, :n] = True
        b[5] = (i + 1) % self.capacity
        b[4] = min(b[4] + 1, self.capacity)

    def __len__(self) -> int:
        return sum(b[4] for b in self.buckets.values())

    def sample(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
        """``n`` samples of one bin size (drawn in proportion to what each size holds)."""
        keys = list(self.buckets)
        counts = np.array([self.buckets[k][4] for k in keys], float)
        b = self.buckets[keys[int(rng.choice(len(keys), p=counts / counts.sum()))]]
        idx = rng.integers(b[4], size=n)
        return b[0][idx], b[1][idx], b[2][idx], b[3][idx]


def draw_bin(cfg: GeneralistTrainConfig, rng: np.random.Generator) -> tuple[int, int]:
    """A training bin's ``(width, height)``."""
    lo, hi = cfg.big_sides if rng.random() < cfg.big_share else cfg.sides
    return int(rng.integers(lo, hi + 1)), int(rng.integers(lo, hi + 1))


def validation_set(cfg: GeneralistTrainConfig) -> list[tuple[int, int, str, list]]:
    """``[(W, H, family, items), ...]``: the fixed held-out sequences."""
    rng = np.random.default_rng(cfg.val_seed)
    out = []
    for W, H in VAL_BINS:
        for fam in cfg.families:
            gen = make_generator(fam)
            for _ in range(cfg.val_per_cell):
                out.append((W, H, fam, [tuple(it) for it in gen(rng, W, H).items]))
    return out


def validate(net: ConvValueNet, val: list) -> dict[str, float]:
    """Mean PE over the validation set, and per family."""
    pes: dict[str, list[float]] = {}
    for W, H, fam, items in val:
        pes.setdefault(fam, []).append(G.packing_efficiency(play(net, items, W, H)[0].free))
    out = {f"val_{fam}": float(np.mean(v)) for fam, v in pes.items()}
    out["val_pe"] = float(np.mean([p for v in pes.values() for p in v]))
    return out


def fit_step(module, opt, batch: tuple[np.ndarray, ...], cfg: GeneralistTrainConfig) -> float:
    """One Adam step on a batch of branch samples: the squared error of every within-sample
    difference ``V(x_a) - V(x_b)`` against ``G_a - G_b`` (what the lookahead ranks by), plus
    ``abs_weight`` times the squared error of ``V(x_a)`` against ``G_a``."""
    import torch

    grids, g, y, valid = batch
    B, K = y.shape
    flat = grids.reshape(B * K, *grids.shape[2:])
    x = torch.from_numpy(np.ascontiguousarray(planes(flat, cfg.net.coords).transpose(0, 3, 1, 2)))
    gt = torch.from_numpy(g.reshape(B * K, -1))
    v = (module(x, gt) - cfg.net.prior * gt[:, 1]).view(B, K)
    yt, m = torch.from_numpy(y), torch.from_numpy(valid.astype(np.float32))
    err = (v - yt) * m
    pair_m = m[:, :, None] * m[:, None, :]
    diff = (err[:, :, None] - err[:, None, :]) * pair_m
    pair = (diff * diff).sum() / pair_m.sum().clamp(min=1.0)
    absolute = (err * err).sum() / m.sum()
    loss = pair + cfg.abs_weight * absolute
    opt.zero_grad()
    loss.backward()
    opt.step()
    return float(loss.detach())


def train(cfg: GeneralistTrainConfig, out: str | Path, log: str | Path | None = None) -> dict:
    """Run the loop; the best validated model is at ``out``. Returns the best figures."""
    import torch

    rng = np.random.default_rng(cfg.seed)
    torch.manual_seed(cfg.seed)
    module = torch_value(cfg.net)
    if cfg.init:
        to_torch(load_generalist(cfg.init).net, module)
    else:
        with torch.no_grad():  # V starts at the prior
            module.mlp[-1].weight.zero_()
            module.mlp[-1].bias.zero_()
    opt = torch.optim.Adam(module.parameters(), lr=cfg.lr)
    replay = GroupReplay(cfg.replay_per_size, cfg.net.top_k + 1 if cfg.net.top_k else 16)
    gens = {f: make_generator(f) for f in cfg.families}
    rollout_net = load_generalist(cfg.rollout_model).net if cfg.rollout_model else None
    val = validation_set(cfg)
    t0 = time.time()
    best: dict = {"val_pe": -1.0}
    rows: list[dict] = []
    Path(out).parent.mkdir(parents=True, exist_ok=True)  # folders as the CLI's --out makes them
    if log:
        Path(log).parent.mkdir(parents=True, exist_ok=True)
    log_fh = open(log, "w") if log else None  # noqa: SIM115 (closed below)

    def checkpoint(rnd: int, loss: float) -> None:
        nonlocal best
        net = from_torch(module, cfg.net)
        figs = validate(net, val)
        row = {"round": rnd, "seconds": round(time.time() - t0, 1), "loss": loss}
        row.update({k: round(v, 5) for k, v in figs.items()})
        rows.append(row)
        if log_fh is not None:
            log_fh.write(json.dumps(row) + "\n")
            log_fh.flush()
        print(json.dumps(row), flush=True)
        if figs["val_pe"] > best["val_pe"]:
            best = row
            meta = {"training": asdict(cfg), "best": row, "curve": rows}
            save_generalist(net, out, meta)

    loss = float("nan")
    checkpoint(0, loss)
    with SigintFlag() as stop:
        for rnd in range(1, cfg.rounds + 1):
            frac = (rnd - 1) / max(cfg.rounds - 1, 1)
            eps = cfg.eps_start + (cfg.eps_end - cfg.eps_start) * frac
            for group in opt.param_groups:
                group["lr"] = cfg.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * frac)))
            net = from_torch(module, cfg.net)
            for _ in range(cfg.episodes_per_round):
                W, H = draw_bin(cfg, rng)
                fam = cfg.families[int(rng.integers(len(cfg.families)))]
                items = [tuple(it) for it in gens[fam](rng, W, H).items]
                for sample in branch_sample(
                    net, items, W, H, eps, rng, cfg.branch_points, cfg.prior_rollouts, rollout_net
                ):
                    replay.add(*sample)
            losses = []
            for _ in range(cfg.updates_per_round if len(replay) else 0):
                losses.append(fit_step(module, opt, replay.sample(rng, cfg.batch_size), cfg))
            loss = float(np.mean(losses))
            over = cfg.time_budget_s and time.time() - t0 > cfg.time_budget_s
            if rnd % cfg.val_every == 0 or rnd == cfg.rounds or over or stop.raised:
                checkpoint(rnd, loss)
            if over or stop.raised:
                break
    if log_fh is not None:
        log_fh.close()
    return best


ARG_RANGES = {
    "rounds": (0, 100_000),
    "episodes_per_round": (1, 100_000),
    "updates_per_round": (0, 1_000_000),
    "batch_size": (1, 4096),
    "val_every": (1, 100_000),
    "branch_points": (1, 1000),
    "replay_per_size": (1, 100_000),
    "val_per_cell": (1, 1000),
    "seed": (0, 2**63 - 1),
    "val_seed": (0, 2**63 - 1),
    "abs_weight": (0.0, 1e6),
    "eps_start": (0.0, 1.0),
    "eps_end": (0.0, 1.0),
    "lr": (0.0, 10.0),
    "time_budget_s": (0.0, 1e9),
    "big_share": (0.0, 1.0),
}
"""The command line's numeric options and their ranges, checked before anything is built."""


def check_args(a) -> GeneralistTrainConfig:
    """The run's config from parsed command-line options, every value checked before any work
    (the net's fields as a model file's, :func:`~deeppack.agents.generalist.io.check_config`).
    ``--out`` (both files of the pair) and ``--log`` never replace a file without ``--force``.

    Raises:
        ValueError: naming the option.
    """
    from ..agents.generalist.io import _stem, check_config, check_parameters
    from ..fileio import check_out_file
    from ..limits import check_finite

    def ints(flag: str, text: str) -> list:
        try:
            return [int(v) for v in text.split(",")]
        except ValueError:
            raise ValueError(f"{flag} must be integers separated by commas, got {text!r}") from None

    net_d = {
        "channels": ints("--channels", a.channels),
        "hidden": ints("--hidden", a.hidden),
        "coords": a.coords,
        "skip_margin": a.skip_margin,
    }
    net = check_config(net_d, "--channels / --hidden / --skip-margin")
    check_parameters(net, "--channels / --hidden")
    families = tuple(a.families.split(","))
    for fam in families:
        make_generator(fam)  # a one-line error naming an unknown family
    for k, (lo, hi) in ARG_RANGES.items():
        v = getattr(a, k)
        if v is None:
            continue
        flag = "--" + k.replace("_", "-")
        if isinstance(lo, int) and not lo <= v <= hi:
            raise ValueError(f"{flag} must be an integer in {lo} .. {hi}, got {v}")
        check_finite(flag, v, lo, hi)
    if Path(a.out).is_dir():
        raise ValueError(f"--out {a.out} is a folder; give the model's path (PATH.json)")
    stem = _stem(a.out)
    for path in (stem.with_suffix(".json"), stem.with_suffix(".safetensors")):
        check_out_file(path, a.force)
    if a.log:
        check_out_file(a.log, a.force, "--log")
    if a.init:
        init = load_generalist(a.init).net.config
        if init.shapes() != net.shapes():
            raise ValueError(
                f"--init {a.init} has channels {list(init.channels)}, hidden "
                f"{list(init.hidden)}, coords {init.coords}; this run asks for channels "
                f"{list(net.channels)}, hidden {list(net.hidden)}, coords {net.coords}"
            )
    if a.rollout_model:
        if a.prior_rollouts:
            raise ValueError("--rollout-model and --prior-rollouts name two rollout policies")
        load_generalist(a.rollout_model)  # a one-line error for a bad model file
    cfg = GeneralistTrainConfig(
        net=net,
        families=families,
        init=a.init,
        prior_rollouts=a.prior_rollouts,
        rollout_model=a.rollout_model,
    )
    for k in ARG_RANGES:
        if getattr(a, k) is not None:
            setattr(cfg, k, getattr(a, k))
    return cfg


def main(argv: list[str] | None = None) -> int:
    """``python -m deeppack.training.generalist --out PATH [--rounds N] [...]``; a bad option
    is one line and exit status 2."""
    import argparse
    import sys

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="the model (PATH.json + PATH.safetensors)")
    p.add_argument("--log", default=None, help="JSON Lines of the validation rounds")
    p.add_argument("--force", action="store_true", help="replace an existing --out / --log")
    p.add_argument("--families", default=",".join(FAMILIES))
    p.add_argument("--channels", default="8,16")
    p.add_argument("--hidden", default="64")
    p.add_argument("--init", default="")
    ints = ("rounds", "episodes_per_round", "updates_per_round", "batch_size", "val_every")
    ints += ("branch_points",)
    for f in (*ints, "replay_per_size", "val_per_cell", "seed", "val_seed"):
        p.add_argument("--" + f.replace("_", "-"), type=int, default=None)
    for f in ("abs_weight", "eps_start", "eps_end", "lr", "time_budget_s", "big_share"):
        p.add_argument("--" + f.replace("_", "-"), type=float, default=None)
    p.add_argument("--coords", action="store_true", help="add the coordinate input planes")
    p.add_argument("--prior-rollouts", action="store_true", help="play branches out with the prior")
    p.add_argument(
        "--rollout-model", default="", help="play branches out with this frozen generalist model"
    )
    p.add_argument("--skip-margin", type=float, default=GeneralistConfig.skip_margin)
    a = p.parse_args(argv)
    try:
        cfg = check_args(a)
    except (ValueError, FileNotFoundError) as exc:
        print(f"{p.prog}: error: {exc}", file=sys.stderr)
        return 2
    import torch

    torch.set_num_threads(1)
    best = train(cfg, a.out, a.log)
    print(json.dumps({"best": best}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
