"""Training the strong agent on independent item streams by staged fitted dynamic programming.

When every item is drawn independently from a known finite distribution (the paper's random
items: ``W*H`` items, each side uniform in ``1..W`` and ``1..H``), the value of an afterstate has
an exact one-step backup. With ``g`` the free cells, ``s`` the items seen and ``d`` the area
discarded so far, item type ``i`` of area ``a_i`` drawn with probability ``p_i``:

    V(g, s, d) = sum_i p_i * max( V(g, s+1, d + a_i),                  # skip
                                  max_p a_i / (W*H) + V(g - p, s+1, d) )  # each placement p

and ``V(., N, .) = 0`` after the last of the ``N`` items. The sampled lambda-returns of
:mod:`deeppack.train_strong` estimate the same quantity from one drawn item per step; here the
expectation over all item types is computed exactly, so the regression targets carry no sampling
noise. One round, top to bottom:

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
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .agents.afterstate import (
    StrongNetConfig,
    export_net,
    import_net,
    load_model,
    save_model,
    torch_mlp,
)
from .generators import make_generator
from .solvers.online import cached_online_values, placement_masks
from .train_strong import validate


@dataclass
class ExpectedTrainConfig:
    """Everything the staged-DP trainer reads."""

    net: StrongNetConfig = field(default_factory=StrongNetConfig)
    """Network shape and bin size (``history`` must be on, ``perimeter`` and ``prior`` off)."""
    generator: str = "paper-random"
    """An independent item generator (its ``item_distribution`` is not ``None``)."""
    rounds: int = 6
    """Rollout + backward-pass rounds."""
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


def rollout(model, pl: Placements, probs, n_items: int, episodes: int, eps: float, rng):
    """Greedy (epsilon) episodes, all in step; returns per item count the afterstates
    ``(free, discarded)`` and the episodes' PE."""
    free = np.full(episodes, pl.full, np.int64)
    disc = np.zeros(episodes, np.float32)
    placed = np.zeros(episodes, np.float32)
    n_cand = pl.mask.shape[1]
    states = []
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
    return states, placed / pl.cells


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
) -> dict:
    """Fit ``V`` by staged expected backups; write the best validated model to ``out``.

    Returns the best validation PE and round, the seconds taken and the curve.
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
            "distribution; train it with deeppack.train_strong instead"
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
        from .agents.afterstate import shipped

        import_net(model, load_model(shipped(cfg.init) or cfg.init).net, net_cfg)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    t0 = time.time()
    curve: list[dict] = []
    best = {"val_pe": -1.0, "round": -1}
    fields = ["round", "seconds", "episodes", "rollout_pe", "states", "loss", "val_pe"]
    log_fh = open(log, "w", newline="") if log else None  # noqa: SIM115 (closed below)
    writer = csv.DictWriter(log_fh, fields) if log_fh else None
    if writer:
        writer.writeheader()

    def record(rnd: int, episodes: int, rollout_pe: float, states: int, loss: float) -> None:
        nonlocal best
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
            print(json.dumps(row), flush=True)
        if val >= best["val_pe"]:
            best = {"val_pe": val, "round": rnd}
            meta = {"train": cfg.to_dict(), "trainer": "deeppack.train_expected", "round": rnd,
                    "episodes": episodes, "val_pe": val, "val_episodes": cfg.val_episodes,
                    "seconds": row["seconds"]}  # fmt: skip
            save_model(net, out, meta)

    tables = _teacher_tables(cfg, types, probs, n_items, verbose) if cfg.teacher else None

    def fit(x_all, y_all, x_new, y_new, steps: int) -> float:
        loss = torch.zeros(())
        for _ in range(steps):
            i = torch.randint(0, x_all.shape[0], (cfg.batch_size,))
            j = torch.randint(0, x_new.shape[0], (cfg.batch_size,))
            pred = model(torch.cat([x_all[i], x_new[j]]))[:, 0]
            loss = torch.nn.functional.mse_loss(pred, torch.cat([y_all[i], y_new[j]]))
            opt.zero_grad()
            loss.backward()
            opt.step()
        return float(loss.item())

    record(0, 0, float("nan"), 0, float("nan"))
    for rnd in range(1, cfg.rounds + 1):
        # 1. roll out
        states, pe = rollout(model, pl, probs, n_items, cfg.episodes, cfg.eps, rng)
        if tables is not None:  # 2'. regress on the exact values, all stages at once
            xs, ys = [], []
            for s in range(1, n_items + 1):
                free, disc = _distinct(*states[s - 1])
                xs.append(pl.features(free, np.full(free.shape, s), disc))
                ys.append(np.asarray(tables[s][free], np.float32))
            x_all = torch.from_numpy(np.concatenate(xs))
            y_all = torch.from_numpy(np.concatenate(ys))
            loss = fit(x_all, y_all, x_all, y_all, cfg.steps_per_stage * n_items)
            record(rnd, rnd * cfg.episodes, float(pe.mean()), x_all.shape[0], loss)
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
        record(rnd, rnd * cfg.episodes, float(pe.mean()), n_states, loss)
        if cfg.time_budget_s and time.time() - t0 > cfg.time_budget_s:
            break
    if log_fh:
        log_fh.close()
    return {"best": best, "seconds": time.time() - t0, "curve": curve}


def main(argv: list[str] | None = None) -> int:
    """``python -m deeppack.train_expected --bin 5x5 --out PATH [...]``."""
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
    W, H = (int(v) for v in a.bin.lower().split("x"))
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
