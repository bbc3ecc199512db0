"""Training the strong agent on independent item streams by staged fitted dynamic programming.

When every item is drawn independently from a known finite distribution (the paper's random
items: ``W*H`` items, each side uniform in ``1..W`` and ``1..H``), the value of an afterstate has
an exact one-step backup. With ``g`` the free cells, ``s`` the items seen and ``d`` the area
discarded so far, item type ``i`` of area ``a_i`` drawn with probability ``p_i``:

    V(g, s, d) = sum_i p_i * max( V(g, s+1, d + a_i),                  # skip
                                  max_p a_i / (W*H) + V(g - p, s+1, d) )  # each placement p

and ``V(., N, .) = 0`` after the last of the ``N`` items. The sampled lambda-returns of
:mod:`deeppack.training.afterstate` estimate the same quantity from one drawn item per step;
here the expectation over all item types is computed exactly, so the regression targets carry no
sampling noise. One round, top to bottom:

1. **Roll out** ``episodes`` episodes with the current ``V`` (epsilon-greedy) and keep, for each
   item count ``s``, the distinct afterstates they reached.
2. **Back up, stage by stage**, from ``s = N`` (target 0) down to ``s = 1``: compute the exact
   targets of the stage-``s`` afterstates with the current ``V`` (already fitted on the later
   stages), add them to the round's data, and take ``steps_per_stage`` Adam steps on batches
   drawn half from this stage and half from all stages so far.
3. **Validate** the greedy policy on held-out sequences (seeds disjoint from the training seeds
   and from the shipped benchmarks); the best weights are written atomically with the config.

The model is the same afterstate-value MLP as :mod:`deeppack.agents.afterstate` (with the history
counters, which carry ``s``), so it loads with :func:`deeppack.load` and acts with the same
one-step lookahead. Bins are encoded as bitmasks (bit ``r * W + c`` set = free), which limits this
trainer to bins of at most 62 cells.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..agents.afterstate import (
    StrongNetConfig,
    export_net,
    import_net,
    load_model,
    save_model,
    torch_mlp,
)
from ..generators import make_generator
from ..solvers.online import cached_online_values, placement_masks
from ..types import ActionCodec, parse_size
from .afterstate import validate
from .common import RunLog, SigintFlag, progress_bar

METRIC_FIELDS = (
    "step",
    "round",
    "episodes",
    "seconds",
    "steps_per_s",
    "states",
    "loss",
    "recent_pe",
    "eval_pe",
)
"""The columns of ``metrics.csv``: one row per round (round 0: the initial weights)."""
EVAL_FIELDS = ("step", "round", "seconds", "episodes", "rollout_pe", "states", "loss", "val_pe")
"""The columns of ``eval.csv``: one row per validation (the ``log`` CSV's, with ``step``)."""


@dataclass
class ExpectedTrainConfig:
    """Everything the staged-DP trainer reads."""

    net: StrongNetConfig = field(default_factory=StrongNetConfig)
    """Network shape and bin size (``history`` must be on, ``perimeter`` and ``prior`` off)."""
    generator: str = "paper-random"
    """An independent item generator (its ``item_distribution`` is not ``None``)."""
    rounds: int = 6
    """Rollout + backward-pass rounds (without a ``max_steps`` budget)."""
    episodes: int = 50_000
    """Episodes rolled out per round to collect afterstates."""
    steps_per_stage: int = 800
    """Adam steps after adding each stage's targets."""
    batch_size: int = 256
    """Samples per Adam step from this stage, and as many again from all stages so far."""
    lr: float = 3e-4
    """Adam learning rate."""
    eps: float = 0.05
    """Chance of a uniformly random action (placement or skip) in the rollouts."""
    val_episodes: int = 2000
    """Held-out validation sequences."""
    seed: int = 2024
    """Training seed (the shipped benchmarks use seeds < 1000)."""
    val_seed: int = 99002
    """Validation seed."""
    init: str = ""
    """Start from this strong model's weights (path or shipped name); empty = random init."""
    time_budget_s: float = 0.0
    """Stop after the round that passes this many seconds (0 = no limit)."""
    teacher: str = ""
    """Where the targets come from: ``""``, the staged expected backups above; ``"exact"``, the
    exact online-optimal values of :func:`deeppack.solvers.online.online_values` (every bin
    tabulated; at most 25 cells), so ``V`` is regressed on the optimum itself."""
    teacher_cache: str = ""
    """Directory for the exact tables (``V_s{s}.npy``): loaded when present, written when not."""
    max_steps: int = 0
    """Decision budget (``deeppack train --steps``), one decision per item of every rolled-out
    episode: rounds of ``episodes`` episodes until it is spent, the last round cut to the
    episodes that reach it (0 = no budget: ``rounds`` rounds)."""

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        d = asdict(self)
        d["net"]["hidden"] = list(d["net"]["hidden"])
        return d


# ---------------------------------------------------------------------- bitmask bins
class Placements:
    """Every placement of every item type on an empty ``W x H`` bin, as cell bitmasks.

    Args:
        width, height: the bin.
        types: the item types ``[(w, h), ...]``.
    """

    def __init__(self, width: int, height: int, types: list[tuple[int, int]]) -> None:
        if width * height > 62:
            raise ValueError(
                f"the staged-DP trainer encodes bins as 64-bit masks: {width} x {height} has "
                f"{width * height} cells, at most 62 are supported"
            )
        self.width, self.height, self.cells = width, height, width * height
        self.types = types
        self.area = np.array([w * h for w, h in types], np.float32)
        flat, starts = placement_masks(width, height, types)
        counts = np.diff(starts)
        self.mask = np.zeros((len(types), int(counts.max())), np.int64)  # padded per type
        self.valid = np.arange(self.mask.shape[1])[None, :] < counts[:, None]
        self.mask[self.valid] = flat
        codec = ActionCodec(width, height)
        self.skip = codec.skip
        # (types, candidates) the flat env action of each placement, padded with skip; the
        # candidates are in placement_masks' order: row-major top-left cells
        self.actions = np.full(self.mask.shape, codec.skip, np.int64)
        for k, (w, _) in enumerate(types):
            rows, cols = np.divmod(np.arange(counts[k]), width - w + 1)
            self.actions[k, : counts[k]] = codec.encode_many(rows, cols)
        self.full = (1 << self.cells) - 1
        self._bits = np.arange(self.cells, dtype=np.int64)

    def features(self, free: np.ndarray, seen: np.ndarray, discarded: np.ndarray) -> np.ndarray:
        """``(B, W*H + 2)`` float32 inputs of ``V``: the cells (1 = free), ``s/(W*H)``,
        ``d/(W*H)``, as :func:`deeppack.agents.afterstate.afterstate_features` lays them out."""
        x = np.empty((free.shape[0], self.cells + 2), np.float32)
        x[:, : self.cells] = (free[:, None] >> self._bits) & 1
        x[:, self.cells] = seen / self.cells
        x[:, self.cells + 1] = discarded / self.cells
        return x


def _values(model, pl: Placements, free, seen, discarded, chunk: int = 1 << 16) -> np.ndarray:
    """``V`` of a batch of afterstates (numpy in, numpy out, no grad)."""
    import torch

    seen = np.broadcast_to(np.asarray(seen, np.float32), free.shape)
    out = np.empty(free.shape[0], np.float32)
    with torch.no_grad():
        for i in range(0, free.shape[0], chunk):
            x = pl.features(free[i : i + chunk], seen[i : i + chunk], discarded[i : i + chunk])
            out[i : i + chunk] = model(torch.from_numpy(x))[:, 0].numpy()
    return out


def expected_backup(model, pl: Placements, probs, free, seen: int, discarded) -> np.ndarray:
    """Exact ``E_item[max(skip, best placement)]`` for afterstates with ``seen`` items seen."""
    B, T = free.shape[0], len(pl.types)
    fits = ((free[:, None, None] & pl.mask[None]) == pl.mask[None]) & pl.valid[None]
    b, k, j = np.nonzero(fits)
    v_place = _values(model, pl, free[b] & ~pl.mask[k, j], seen + 1, discarded[b])
    v_place += pl.area[k] / pl.cells
    sb, sk = np.repeat(np.arange(B), T), np.tile(np.arange(T), B)
    best = _values(model, pl, free[sb], seen + 1, discarded[sb] + pl.area[sk]).reshape(B, T)
    np.maximum.at(best, (b, k), v_place)
    return best @ probs


class Rollout(NamedTuple):
    """What :func:`rollout` did, episode by episode (``E`` episodes of ``N`` items)."""

    states: list[tuple[np.ndarray, np.ndarray]]
    """Per item count ``s = 1 .. N``, the afterstates after the ``s``-th item: ``(free,
    discarded)``, ``(E,)`` int64 bitmasks (bit ``r * W + c`` set = free) and ``(E,)`` float32
    areas."""
    pe: np.ndarray
    """``(E,)`` float32 packing efficiency at the end."""
    items: np.ndarray
    """``(E, N)`` int64 the items drawn, as indices into the item types."""
    actions: np.ndarray
    """``(E, N)`` int64 the flat env actions taken (:class:`~deeppack.types.ActionCodec`; after
    a full bin every action is skip, where the env would have ended the episode)."""


def rollout(model, pl: Placements, probs, n_items: int, episodes: int, eps: float, rng) -> Rollout:
    """Greedy (epsilon) episodes, all in step, on bitmask bins (the fast path that
    ``tests/test_simulators.py`` replays through :func:`deeppack.transition.step`): per item
    count the afterstates, the episodes' PE, and the items and actions of each episode."""
    free = np.full(episodes, pl.full, np.int64)
    disc = np.zeros(episodes, np.float32)
    placed = np.zeros(episodes, np.float32)
    n_cand = pl.mask.shape[1]
    states = []
    items = np.zeros((episodes, n_items), np.int64)
    actions = np.zeros((episodes, n_items), np.int64)
    for s in range(n_items):
        k = rng.choice(len(pl.types), size=episodes, p=probs)
        m = pl.mask[k]
        fits = ((free[:, None] & m) == m) & pl.valid[k]
        score = np.full((episodes, n_cand + 1), -np.inf, np.float32)
        b, j = np.nonzero(fits)
        score[b, j] = (
            _values(model, pl, free[b] & ~m[b, j], s + 1, disc[b]) + pl.area[k[b]] / pl.cells
        )
        score[:, -1] = _values(model, pl, free, s + 1, disc + pl.area[k])
        action = score.argmax(1)
        for i in np.nonzero(rng.random(episodes) < eps)[0]:
            action[i] = rng.choice(np.nonzero(np.isfinite(score[i]))[0])
        put = action < n_cand
        idx = np.nonzero(put)[0]
        free[idx] &= ~m[idx, action[idx]]
        placed[idx] += pl.area[k[idx]]
        disc[~put] += pl.area[k[~put]]
        states.append((free.copy(), disc.copy()))
        items[:, s] = k
        actions[:, s] = np.where(put, pl.actions[k, np.minimum(action, n_cand - 1)], pl.skip)
    return Rollout(states, placed / pl.cells, items, actions)


def _distinct(free: np.ndarray, disc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    key = np.unique(np.stack([free, disc.astype(np.int64)], 1), axis=0)
    return key[:, 0], key[:, 1].astype(np.float32)


def _teacher_tables(cfg: ExpectedTrainConfig, types, probs, n_items: int, verbose: bool):
    """The exact tables ``[V_0 .. V_N]``, from ``teacher_cache`` when it holds them."""
    if cfg.teacher != "exact":
        raise ValueError(f"teacher must be '' or 'exact', got {cfg.teacher!r}")
    t0 = time.time()

    def progress(s: int) -> None:
        if verbose:
            print(f"exact tables: stage {s} ({time.time() - t0:.0f} s)", flush=True)

    W, H = cfg.net.width, cfg.net.height
    return cached_online_values(
        W, H, types, list(probs), n_items, cfg.teacher_cache or None, progress
    )


# ---------------------------------------------------------------------- the loop
def train(
    cfg: ExpectedTrainConfig,
    out: str | Path,
    log: str | Path | None = None,
    verbose: bool = True,
    run_dir: str | Path | None = None,
    progress: bool = False,
) -> dict:
    """Fit ``V`` by staged expected backups; write the best validated model to ``out``.

    Args:
        cfg: the run's configuration.
        out: the model's path stem.
        log: also write the validation rows to this CSV (``round, seconds, episodes, ...``).
        verbose: print each validation row as JSON (and the exact tables' progress).
        run_dir: write ``metrics.csv``, ``eval.csv``, ``curves.png`` and TensorBoard scalars
            (``tb/``) here, as the DQN trainer does.
        progress: show a progress bar with ETA (decisions against ``max_steps``, else rounds).

    Ctrl-C (SIGINT) ends the run after the current round (``interrupted=True``).

    Returns the best validation PE and round, the seconds taken, the curve (the validation
    rows), ``steps`` (decisions), ``episodes`` and ``interrupted``.
    """
    import torch

    net_cfg = cfg.net
    if not net_cfg.history or net_cfg.perimeter or net_cfg.prior:
        raise ValueError(
            "the staged-DP trainer needs the history counters (they carry the item count) and "
            "supports neither the perimeter input nor a prior"
        )
    W, H = net_cfg.width, net_cfg.height
    gen = make_generator(cfg.generator)
    dist = gen.item_distribution(W, H)
    if dist is None:
        raise ValueError(
            f"generator {cfg.generator!r} does not draw items independently from a known "
            "distribution; train it with deeppack.training.afterstate instead"
        )
    types, probs, n_items = dist
    probs = np.asarray(probs, np.float64)
    pl = Placements(W, H, types)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    val_rng = np.random.default_rng(cfg.val_seed)
    val_seqs = [gen(val_rng, W, H).items for _ in range(cfg.val_episodes)]

    model = torch_mlp(net_cfg)
    if cfg.init:
        from ..agents.afterstate import shipped

        import_net(model, load_model(shipped(cfg.init) or cfg.init).net, net_cfg)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    t0 = time.time()
    curve: list[dict] = []
    best = {"val_pe": -1.0, "round": -1}
    fields = EVAL_FIELDS[1:]
    title = f"staged DP {W}x{H} {cfg.generator}"
    run_log = (  # first: it locks run_dir before anything is written
        None if run_dir is None else RunLog(run_dir, METRIC_FIELDS, EVAL_FIELDS, title, "val_pe")
    )
    log_fh = open(log, "w", newline="") if log else None  # noqa: SIM115 (closed below)
    writer = csv.DictWriter(log_fh, fields) if log_fh else None
    if writer:
        writer.writeheader()
    stop = SigintFlag()
    bar = progress_bar(
        progress, cfg.max_steps or cfg.rounds, unit="step" if cfg.max_steps else "round"
    )
    episodes, steps = 0, 0
    t_log, steps_log = t0, 0

    def record(rnd: int, rollout_pe: float, states: int, loss: float) -> None:
        """Validate the current weights, log the round; keep the weights if the best so far."""
        nonlocal best, t_log, steps_log
        net = export_net(model, net_cfg)
        val = validate(net, val_seqs)
        row = dict(
            zip(
                fields,
                [
                    rnd,
                    round(time.time() - t0, 1),
                    episodes,
                    round(rollout_pe, 5),
                    states,
                    round(loss, 8),
                    round(val, 5),
                ],
                strict=True,
            )
        )
        curve.append(row)
        if writer:
            writer.writerow(row)
            log_fh.flush()
        if verbose:
            (bar.write if progress else print)(json.dumps(row))
        if val >= best["val_pe"]:
            best = {"val_pe": val, "round": rnd}
            meta = {"train": cfg.to_dict(), "trainer": "deeppack.training.expected", "round": rnd,
                    "episodes": episodes, "val_pe": val, "val_episodes": cfg.val_episodes,
                    "seconds": row["seconds"]}  # fmt: skip
            save_model(net, out, meta)
        now = time.time()
        if run_log is not None:
            run_log.evaluation({"step": steps, **row})
            run_log.metric(
                {
                    "step": steps,
                    "round": rnd,
                    "episodes": episodes,
                    "seconds": round(now - t0, 3),
                    "steps_per_s": round((steps - steps_log) / max(now - t_log, 1e-9), 1),
                    "states": states,
                    "loss": loss,
                    "recent_pe": rollout_pe,
                    "eval_pe": val,
                },
                ("loss", "recent_pe"),
            )
        t_log, steps_log = now, steps
        bar.set_postfix(loss=f"{loss:.2e}", pe=f"{rollout_pe:.3f}", val=f"{val:.3f}")

    tables = _teacher_tables(cfg, types, probs, n_items, verbose) if cfg.teacher else None

    def fit(x_all, y_all, x_new, y_new, n_updates: int) -> float:
        loss = torch.zeros(())
        for _ in range(n_updates):
            i = torch.randint(0, x_all.shape[0], (cfg.batch_size,))
            j = torch.randint(0, x_new.shape[0], (cfg.batch_size,))
            pred = model(torch.cat([x_all[i], x_new[j]]))[:, 0]
            loss = torch.nn.functional.mse_loss(pred, torch.cat([y_all[i], y_new[j]]))
            opt.zero_grad()
            loss.backward()
            opt.step()
        return float(loss.item())

    def round_episodes() -> int:
        """Episodes of the next round: ``episodes``, or what is left of the budget."""
        if not cfg.max_steps:
            return cfg.episodes
        return min(cfg.episodes, math.ceil((cfg.max_steps - steps) / n_items))

    record(0, float("nan"), 0, float("nan"))
    rnd = 0
    with stop:
        while not stop.raised and (steps < cfg.max_steps if cfg.max_steps else rnd < cfg.rounds):
            rnd += 1
            # 1. roll out
            n_episodes = round_episodes()
            ro = rollout(model, pl, probs, n_items, n_episodes, cfg.eps, rng)
            states, pe = ro.states, ro.pe
            episodes += n_episodes
            steps += n_episodes * n_items
            if cfg.max_steps:
                bar.total = max(bar.total, steps)  # the last round may end past the budget
            bar.update(n_episodes * n_items if cfg.max_steps else 1)
            if tables is not None:  # 2'. regress on the exact values, all stages at once
                xs, ys = [], []
                for s in range(1, n_items + 1):
                    free, disc = _distinct(*states[s - 1])
                    xs.append(pl.features(free, np.full(free.shape, s), disc))
                    ys.append(np.asarray(tables[s][free], np.float32))
                x_all = torch.from_numpy(np.concatenate(xs))
                y_all = torch.from_numpy(np.concatenate(ys))
                loss = fit(x_all, y_all, x_all, y_all, cfg.steps_per_stage * n_items)
                record(rnd, float(pe.mean()), x_all.shape[0], loss)
                if cfg.time_budget_s and time.time() - t0 > cfg.time_budget_s:
                    break
                continue
            # 2. back up from the last item to the first
            free, disc = _distinct(*states[n_items - 1])
            xs = [pl.features(free, np.full(free.shape, n_items), disc)]
            ys = [np.zeros(free.shape[0], np.float32)]
            n_states, loss = free.shape[0], float("nan")
            for s in range(n_items, 0, -1):
                if s < n_items:
                    free, disc = _distinct(*states[s - 1])
                    xs.append(pl.features(free, np.full(free.shape, s), disc))
                    ys.append(expected_backup(model, pl, probs, free, s, disc).astype(np.float32))
                    n_states += free.shape[0]
                x_all = torch.from_numpy(np.concatenate(xs))
                y_all = torch.from_numpy(np.concatenate(ys))
                x_new, y_new = torch.from_numpy(xs[-1]), torch.from_numpy(ys[-1])
                loss = fit(x_all, y_all, x_new, y_new, cfg.steps_per_stage)
            # 3. validate
            record(rnd, float(pe.mean()), n_states, loss)
            if cfg.time_budget_s and time.time() - t0 > cfg.time_budget_s:
                break
    bar.close()
    if log_fh:
        log_fh.close()
    if run_log is not None:
        run_log.close()
    return {
        "best": best,
        "seconds": time.time() - t0,
        "curve": curve,
        "steps": steps,
        "episodes": episodes,
        "interrupted": stop.raised,
    }


def preset(width: int, height: int, generator: str | None = None) -> ExpectedTrainConfig:
    """The ``expected`` preset (and ``strong`` on independent items): the shipped
    ``random-5x5`` recipe's shape, regressing on the exact online optimum when its tables are
    quick to build (numba installed, or at most 16 cells), else on the staged expected
    backups."""
    import importlib.util

    exact = importlib.util.find_spec("numba") is not None or width * height <= 16
    return ExpectedTrainConfig(
        net=StrongNetConfig(
            width=width, height=height, hidden=(128, 64) if width * height <= 9 else (256, 64)
        ),
        generator=generator or "paper-random",
        teacher="exact" if exact else "",
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m deeppack.training.expected --bin 5x5 --out PATH [...]``."""
    import argparse

    import torch

    torch.set_num_threads(1)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bin", default="5x5", help="WxH")
    p.add_argument("--generator", default="paper-random")
    p.add_argument("--out", required=True, help="model path stem (.json + .safetensors)")
    p.add_argument("--log", default=None, help="CSV curve")
    p.add_argument("--hidden", default="256,64")
    for f in ("rounds", "episodes", "steps_per_stage", "batch_size", "val_episodes", "seed"):
        p.add_argument("--" + f.replace("_", "-"), type=int, default=None)
    p.add_argument("--val-seed", type=int, default=None)
    for f in ("lr", "eps", "time_budget_s"):
        p.add_argument("--" + f.replace("_", "-"), type=float, default=None)
    p.add_argument("--init", default=None, help="start from this strong model's weights")
    p.add_argument("--teacher", default=None, help="'exact': regress on the exact online optimum")
    p.add_argument("--teacher-cache", default=None, help="directory for the exact tables")
    a = p.parse_args(argv)
    try:
        W, H = parse_size(a.bin, "--bin")
    except ValueError as exc:
        p.error(str(exc))
    net = StrongNetConfig(width=W, height=H, hidden=tuple(int(v) for v in a.hidden.split(",")))
    cfg = ExpectedTrainConfig(net=net, generator=a.generator)
    for k, v in vars(a).items():
        if v is not None and hasattr(cfg, k) and k not in ("net", "generator"):
            setattr(cfg, k, v)
    res = train(cfg, a.out, a.log)
    print(json.dumps({"best": res["best"], "seconds": round(res["seconds"], 1)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
