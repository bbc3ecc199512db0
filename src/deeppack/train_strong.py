"""Training the strong agent's afterstate value ``V`` (see :mod:`deeppack.agents.afterstate`).

The loop, top to bottom:

1. **Warm start.** Play ``warm_episodes`` episodes with max contact; regress ``V`` on the
   returns that followed each afterstate (the area the rest of the episode placed).
2. **Fitted value iteration.** Repeat: play ``episodes_per_iter`` episodes greedily with the
   current ``V`` (epsilon-greedy over feasible placements), compute for every chosen afterstate
   the Watkins lambda-return ``y_t = (1 - lam) q_{t+1} + lam (r_{t+1} + y_{t+1})``, cut to
   ``q_{t+1}`` after an exploratory action, where ``q_{t+1}`` is the best lookahead score at the
   next item under the weights that acted; add them to a replay of recent samples; take
   ``updates_per_iter`` Adam steps on the squared error.
3. **Validation** every ``val_every`` iterations on ``val_episodes`` held-out sequences (seeds
   disjoint from the training seeds and from the shipped benchmarks); the best weights so far
   are written atomically to ``out`` with the config, step and figures.

Rewards are ``placed area / (W*H)`` per step, gamma = 1, so episode return = final PE.
Simulation uses the grid functions directly (the same rules as :class:`~deeppack.env.DeepPackEnv`);
the shipped figures are measured through the env by :func:`deeppack.evaluate.evaluate`.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from . import grid as G
from .agents.afterstate import (
    SampleReplay,
    StrongNetConfig,
    ValueNet,
    afterstate_features,
    combine_models,
    export_net,
    import_net,
    load_model,
    save_model,
    score_placements,
    torch_mlp,
)
from .generators import make_generator


@dataclass
class StrongTrainConfig:
    """Everything the strong trainer reads."""

    net: StrongNetConfig = field(default_factory=StrongNetConfig)
    """Network shape and bin size."""
    generator: str = "cut"
    """Training item distribution (a :func:`deeppack.generators.make_generator` name)."""
    warm_episodes: int = 3000
    """Max-contact episodes for the warm start (0 = none: start from V = 0)."""
    warm_updates: int = 3000
    """Adam steps on the warm-start returns."""
    iterations: int = 60
    """Rounds of play + fit."""
    episodes_per_iter: int = 500
    """Episodes played per round."""
    updates_per_iter: int = 400
    """Adam steps per round."""
    batch_size: int = 256
    """Samples per Adam step."""
    replay: int = 100_000
    """Most recent afterstate samples kept."""
    lam: float = 0.7
    """Lambda of the lambda-return (1 = Monte Carlo, 0 = one-step TD)."""
    eps_start: float = 0.1
    """Exploration: chance of a uniformly random feasible placement, at the first round."""
    eps_end: float = 0.01
    """... decayed linearly to this at the last round."""
    lr: float = 1e-3
    """Adam learning rate (decayed by cosine to 10 % over the rounds)."""
    val_every: int = 5
    """Rounds between validations."""
    val_episodes: int = 500
    """Held-out validation sequences."""
    seed: int = 12345
    """Training seed (the shipped benchmarks use seeds < 1000)."""
    val_seed: int = 99_000
    """Seed of the validation sequences."""
    time_budget_s: float = 0.0
    """Stop after this many seconds of training (0 = no limit)."""
    init: str = ""
    """Start from this strong model's weights (same net config) instead of a warm start."""
    kappa_start: float = 1.0
    """Residual scale of the acting policy at the first round (see
    :attr:`StrongNetConfig.residual_scale`); below 1 the policy starts near the prior."""
    kappa_end: float = 1.0
    """... moved linearly to this at the last round; saved models carry the scale they acted
    with."""
    crn_pairs: int = 0
    """Common-random-number pairs per round (:func:`crn_pair`): two placements of one item played
    out on the same future; their return difference trains ``V(x_A) - V(x_B)`` (0 = off)."""
    crn_weight: float = 1.0
    """Weight of the pairwise loss."""
    max_steps: int = 0
    """Stop once this many decisions were simulated, warm start included (0 = no limit)."""
    snapshot_dir: str = ""
    """Also write every validated model to ``DIR/round{N}`` (for snapshot ensembles)."""

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        d = asdict(self)
        d["net"]["hidden"] = list(d["net"]["hidden"])
        return d


# ---------------------------------------------------------------------- simulation
@dataclass
class Episode:
    """One simulated episode: per decision, the chosen afterstate and the lookahead scores."""

    x: np.ndarray
    """``(T, F)`` float32 afterstate features."""
    r: np.ndarray
    """``(T,)`` reward of the chosen action (placed area / bin area)."""
    q: np.ndarray
    """``(T,)`` best lookahead score at each decision (nan under the prior policy)."""
    explored: np.ndarray
    """``(T,)`` bool, whether the action was exploratory."""
    pe: float


def play(
    net: ValueNet | None,
    items: list[tuple[int, int]],
    width: int,
    height: int,
    history: bool,
    eps: float = 0.0,
    rng: np.random.Generator | None = None,
    perimeter: bool = False,
    start: tuple[np.ndarray, int, int] | None = None,
) -> Episode:
    """Play one episode; ``net=None`` plays max contact (the warm-start prior).

    ``start = (free, t, discarded)`` continues from a mid-episode state instead of an empty bin
    (``items`` are then the items still to come).
    """
    free = np.ones((height, width), np.uint8) if start is None else start[0].copy()
    t_start, discarded = (0, 0) if start is None else (start[1], start[2])
    HW = width * height
    xs, rs, qs, ex = [], [], [], []
    for t, (w, h) in enumerate(items, start=t_start):
        feas = G.feasible_map(free, w, h)
        explored = False
        q = np.nan
        if not feas.any():
            pos = None
        elif net is None:
            score = np.where(feas, G.contact_map(free, w, h), -1)
            pos = divmod(int(np.argmax(score)), width)
        else:
            dec = score_placements(net, free, w, h, t, discarded, feas)
            best = int(np.argmax(dec.scores))
            q = float(dec.scores[best])
            if rng is not None and eps > 0 and rng.random() < eps:
                best = int(rng.integers(dec.rows.size))  # random placement (not skip)
                explored = True
            pos = None if best == dec.rows.size else (int(dec.rows[best]), int(dec.cols[best]))
        if pos is None:
            discarded += w * h
            rs.append(0.0)
        else:
            free[pos[0] : pos[0] + h, pos[1] : pos[1] + w] = 0
            rs.append(w * h / HW)
        xs.append(afterstate_features(free, t + 1, discarded, history, perimeter))
        qs.append(q)
        ex.append(explored)
        if not free.any():
            break
    if not xs:  # nothing left to play
        xs.append(afterstate_features(free, t_start, discarded, history, perimeter))
        rs.append(0.0)
        qs.append(np.nan)
        ex.append(False)
    return Episode(
        np.stack(xs),
        np.array(rs, np.float32),
        np.array(qs, np.float32),
        np.array(ex, bool),
        G.packing_efficiency(free),
    )


def crn_pair(
    net: ValueNet, items: list[tuple[int, int]], rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, float, float] | None:
    """Two placements of one item compared on the same future (common random numbers).

    Plays greedily up to a random decision with at least two scored placements, then places the
    item at the greedy placement A and at another scored placement B, and plays the rest of the
    *same* sequence greedily from each. Returns ``(x_A, x_B, G_A, G_B)``: the two afterstates'
    features and the area (over ``W*H``) placed after them; ``None`` if no such decision came.
    """
    cfg = net.config
    W, H = cfg.width, cfg.height
    free = np.ones((H, W), np.uint8)
    discarded = 0
    branch = int(rng.integers(len(items)))
    for t, (w, h) in enumerate(items):
        feas = G.feasible_map(free, w, h)
        if not feas.any():
            discarded += w * h
            continue
        dec = score_placements(net, free, w, h, t, discarded, feas)
        if t >= branch and dec.rows.size >= 2:
            a = int(np.argmax(dec.scores[:-1]))
            b = int(rng.integers(dec.rows.size - 1))
            b += b >= a
            out = []
            for k in (a, b):
                f = G.place(free, w, h, int(dec.rows[k]), int(dec.cols[k]))
                x = afterstate_features(f, t + 1, discarded, cfg.history, cfg.perimeter)
                rest = play(
                    net,
                    items[t + 1 :],
                    W,
                    H,
                    cfg.history,
                    perimeter=cfg.perimeter,
                    start=(f, t + 1, discarded),
                )
                out.append((x, float(rest.r.sum()) if t + 1 < len(items) else 0.0))
            return out[0][0], out[1][0], out[0][1], out[1][1]
        best = int(np.argmax(dec.scores))
        if best == dec.rows.size:
            discarded += w * h
        else:
            free[dec.rows[best] : dec.rows[best] + h, dec.cols[best] : dec.cols[best] + w] = 0
        if not free.any():
            return None
    return None


def lambda_targets(ep: Episode, lam: float) -> np.ndarray:
    """Targets for ``V(x_t)``: Watkins lambda-returns (Monte Carlo returns when ``q`` is nan).

    ``y_{T-1} = 0``; ``y_t = (1 - lam) q_{t+1} + lam (r_{t+1} + y_{t+1})``, or ``q_{t+1}`` when
    the action at ``t+1`` was exploratory.
    """
    T = len(ep.r)
    y = np.zeros(T, np.float32)
    for t in range(T - 2, -1, -1):
        mc = ep.r[t + 1] + y[t + 1]
        q = ep.q[t + 1]
        if np.isnan(q):
            y[t] = mc
        elif ep.explored[t + 1]:
            y[t] = q
        else:
            y[t] = (1 - lam) * q + lam * mc
    return y


def validate(net: ValueNet, sequences: list[list[tuple[int, int]]]) -> float:
    """Mean PE of the greedy policy on ``sequences``."""
    cfg = net.config
    return float(np.mean([play(net, s, cfg.width, cfg.height, cfg.history).pe for s in sequences]))


def train(
    cfg: StrongTrainConfig,
    out: str | Path,
    log: str | Path | None = None,
    verbose: bool = True,
) -> dict:
    """Train ``V`` and write the best validated model to ``out`` (``.json`` + ``.safetensors``).

    Returns a summary: best validation PE, iterations, seconds, and the curve.
    """
    import torch

    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    W, H, hist, per = cfg.net.width, cfg.net.height, cfg.net.history, cfg.net.perimeter
    gen = make_generator(cfg.generator)
    val_gen = make_generator(cfg.generator)
    val_rng = np.random.default_rng(cfg.val_seed)
    val_seqs = [val_gen(val_rng, W, H).items for _ in range(cfg.val_episodes)]

    def draw() -> list[tuple[int, int]]:
        return gen(rng, W, H).items

    model = torch_mlp(cfg.net)
    if cfg.init:
        import_net(model, load_model(cfg.init).net, cfg.net)
    elif cfg.net.prior:  # start exactly at the prior (max contact's choices)
        with torch.no_grad():
            model[-1].weight.zero_()
            model[-1].bias.zero_()
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    replay = SampleReplay(cfg.replay, cfg.net.n_features)
    t0 = time.time()
    curve: list[dict] = []
    best = {"val_pe": -1.0, "iteration": -1}
    prior_val = {"val_pe": float("nan")}
    log_fh = None
    writer = None
    if log is not None:
        Path(log).parent.mkdir(parents=True, exist_ok=True)
        log_fh = open(log, "w", newline="")  # noqa: SIM115 (closed at the end of train)
        writer = csv.DictWriter(
            log_fh, ["iteration", "seconds", "episodes", "train_pe", "loss", "val_pe", "kappa"]
        )
        writer.writeheader()

    pairs_a = SampleReplay(cfg.replay // 4, cfg.net.n_features)
    pairs_b = SampleReplay(cfg.replay // 4, cfg.net.n_features)

    def value(xt):
        pred = model(xt)[:, 0]
        if cfg.net.prior:
            pred = pred - cfg.net.prior * xt[:, -1]
        return pred

    def fit(steps: int, lr: float) -> float:
        for g in opt.param_groups:
            g["lr"] = lr
        losses = []
        for _ in range(steps):
            xb, yb = replay.sample(rng, cfg.batch_size)
            loss = torch.nn.functional.mse_loss(value(torch.from_numpy(xb)), torch.from_numpy(yb))
            if pairs_a.n:
                idx = rng.integers(pairs_a.n, size=cfg.batch_size)
                va = value(torch.from_numpy(pairs_a.x[idx]))
                vb = value(torch.from_numpy(pairs_b.x[idx]))
                d = torch.from_numpy(pairs_a.y[idx] - pairs_b.y[idx])
                loss = loss + cfg.crn_weight * torch.nn.functional.mse_loss(va - vb, d)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.item())
        return float(np.mean(losses)) if losses else float("nan")

    def record(it: int, episodes: int, train_pe: float, loss: float, kappa: float = 1.0) -> None:
        nonlocal best
        net = export_net(model, cfg.net, kappa)
        val = validate(net, val_seqs)
        row = {
            "iteration": it,
            "seconds": round(time.time() - t0, 1),
            "episodes": episodes,
            "train_pe": round(train_pe, 5),
            "loss": round(loss, 6),
            "val_pe": round(val, 5),
            "kappa": round(kappa, 4),
        }
        curve.append(row)
        if writer is not None:
            writer.writerow(row)
            log_fh.flush()
        if verbose:
            print(json.dumps(row), flush=True)
        meta = {
            "train": cfg.to_dict(),
            "iteration": it,
            "episodes": episodes,
            "val_pe": val,
            "val_episodes": cfg.val_episodes,
            "seconds": row["seconds"],
        }
        if cfg.snapshot_dir and it > 0:
            save_model(net, Path(cfg.snapshot_dir) / f"round{it}", meta)
        untrained = it == 0 and (cfg.net.prior > 0 and not cfg.init)
        if untrained:  # the bare prior is a heuristic, not a learned model: measured, not kept
            prior_val["val_pe"] = val
        elif val >= best["val_pe"]:
            best = {"val_pe": val, "iteration": it}
            save_model(net, out, meta)

    episodes, steps = 0, 0
    # 1. warm start on max-contact returns
    if cfg.warm_episodes and not cfg.init and not cfg.net.prior:
        pes = []
        for _ in range(cfg.warm_episodes):
            ep = play(None, draw(), W, H, hist, perimeter=per)
            replay.add(ep.x, lambda_targets(ep, 1.0))
            pes.append(ep.pe)
            steps += len(ep.r)
        episodes += cfg.warm_episodes
        loss = fit(cfg.warm_updates, cfg.lr)
        record(0, episodes, float(np.mean(pes)), loss)
    else:
        record(0, 0, float("nan"), float("nan"), cfg.kappa_start)
    # 2. fitted value iteration
    for it in range(1, cfg.iterations + 1):
        frac = (it - 1) / max(1, cfg.iterations - 1)
        eps = cfg.eps_start + frac * (cfg.eps_end - cfg.eps_start)
        lr = cfg.lr * (0.1 + 0.9 * 0.5 * (1 + np.cos(np.pi * frac)))
        kappa = cfg.kappa_start + frac * (cfg.kappa_end - cfg.kappa_start)
        net = export_net(model, cfg.net, kappa)
        pes = []
        for _ in range(cfg.episodes_per_iter):
            ep = play(net, draw(), W, H, hist, eps=eps, rng=rng, perimeter=per)
            replay.add(ep.x, lambda_targets(ep, cfg.lam))
            pes.append(ep.pe)
            steps += len(ep.r)
        for _ in range(cfg.crn_pairs):
            pair = crn_pair(net, draw(), rng)
            if pair is not None:
                xa, xb, ga, gb = pair
                pairs_a.add(xa[None], np.array([ga], np.float32))
                pairs_b.add(xb[None], np.array([gb], np.float32))
                replay.add(np.stack([xa, xb]), np.array([ga, gb], np.float32))
        episodes += cfg.episodes_per_iter
        loss = fit(cfg.updates_per_iter, lr)
        if it % cfg.val_every == 0 or it == cfg.iterations:
            record(it, episodes, float(np.mean(pes)), loss, kappa)
        over_time = cfg.time_budget_s and time.time() - t0 > cfg.time_budget_s
        if over_time or (cfg.max_steps and steps >= cfg.max_steps):
            if it % cfg.val_every:
                record(it, episodes, float(np.mean(pes)), loss, kappa)
            break
    if log_fh is not None:
        log_fh.close()
    return {
        "best": best,
        "prior_val_pe": prior_val["val_pe"],
        "seconds": time.time() - t0,
        "curve": curve,
        "steps": steps,
    }


def preset(width: int, height: int, generator: str | None = None) -> StrongTrainConfig:
    """The ``strong`` preset: the settings the shipped models were trained with.

    The default generator is ``"strip"`` for bins of 10 x 10 and larger (the strip-cut
    benchmarks) and ``"cut"`` (guillotine cuts, the paper's test protocol) below. Strip cuts get
    the shipped 10x10 recipe: a max-contact prior in ``V``, leftmost-column ties, the 3
    placements with the most contact, 300 episodes a round.
    """
    big = width * height >= 100
    gen = generator or ("strip" if big else "cut")
    strip = gen == "strip"
    net = StrongNetConfig(
        width=width,
        height=height,
        hidden=(128, 64) if width * height <= 9 else (256, 64),
        perimeter=strip,
        prior=0.25 if strip else 0.0,
        column_bias=0.003 if strip else 0.0,
        top_k=3 if strip else (64 if big else 0),
    )
    return StrongTrainConfig(
        net=net,
        generator=gen,
        warm_episodes=0 if strip else 3000,
        iterations=200 if strip else 150,
        episodes_per_iter=300 if strip else (500 if gen in ("paper-random", "random") else 1000),
        updates_per_iter=300 if strip else 400,
        eps_start=0.03 if strip else 0.1,
        val_every=5 if strip else 10,
        val_episodes=500 if big else 1000,
    )


def _independent(generator: str, width: int, height: int) -> bool:
    """Whether the generator draws items independently from a known distribution."""
    return make_generator(generator).independent(width, height)


def _parse_sets(pairs, cfg) -> None:
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        section, _, name = key.partition(".")
        if not sep or section != "strong" or not hasattr(cfg, name) or name == "net":
            raise ValueError(f"--preset strong takes --set strong.FIELD=VALUE, got {pair!r}")
        try:
            parsed = json.loads(value)
        except json.JSONDecodeError:
            parsed = value
        setattr(cfg, name, type(getattr(cfg, name))(parsed))


def _run_dir(out: str | None, W: int, H: int, generator: str, seed: int) -> Path:
    """``--out``, or ``runs/strong-WxH__GEN__SEED__STAMP``; refuses one that holds a model."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = Path(out or Path("runs") / f"strong-{W}x{H}__{generator}__{seed}__{stamp}")
    if (path / "model.json").is_file():
        raise ValueError(f"{path} already holds a strong model")
    return path


def _run_expected_from_cli(args, W: int, H: int) -> int:
    """Independent items (``paper-random``) on at most 25 cells: the staged-DP trainer of
    :mod:`deeppack.train_expected`, regressing on the exact online optimum when its tables are
    quick to build (numba installed, or at most 16 cells), else on exact expected backups."""
    import importlib.util

    from .train_expected import ExpectedTrainConfig
    from .train_expected import train as train_dp

    exact = importlib.util.find_spec("numba") is not None or W * H <= 16
    cfg = ExpectedTrainConfig(
        net=StrongNetConfig(width=W, height=H, hidden=(128, 64) if W * H <= 9 else (256, 64)),
        generator=args.generator,
        teacher="exact" if exact else "",
    )
    if args.seed is not None:
        cfg.seed = args.seed
    _parse_sets(getattr(args, "set", []), cfg)
    n_items = make_generator(cfg.generator).item_distribution(W, H)[2]
    if args.steps is not None:  # decisions budget -> rounds of `episodes` episodes
        cfg.rounds = max(1, args.steps // (cfg.episodes * n_items))
    how = "the exact online optimum" if cfg.teacher else "exact expected backups"
    print(f"independent items: staged DP (deeppack.train_expected), targets from {how}")
    out = _run_dir(args.out, W, H, cfg.generator, cfg.seed)
    out.mkdir(parents=True, exist_ok=True)
    res = train_dp(cfg, out / "model", log=out / "curve.csv", verbose=not args.no_progress)
    print(
        f"done: {len(res['curve']) - 1} rounds in {res['seconds']:.0f} s; best validation PE "
        f"{res['best']['val_pe']:.4f} at round {res['best']['round']}"
    )
    print(f"run directory: {out}")
    return 0


def run_from_cli(args) -> int:
    """``deeppack train --preset strong``: the bin, generator, seed, ``--steps`` (decisions
    budget) and ``--out`` (a directory: ``model.json``, ``model.safetensors``, ``curve.csv``)
    from the train command; ``--set strong.FIELD=VALUE`` overrides any field here."""
    import torch

    torch.set_num_threads(max(1, getattr(args, "threads", 1)))
    if getattr(args, "resume", False):
        raise ValueError("--preset strong does not resume; start a new run with --init via --set")
    W, H = args.bin
    if args.generator and _independent(args.generator, W, H) and W * H <= 25:
        return _run_expected_from_cli(args, W, H)
    cfg = preset(W, H, args.generator)
    if args.seed is not None:
        cfg.seed = args.seed
    if args.steps is not None:
        cfg.max_steps = args.steps
    _parse_sets(getattr(args, "set", []), cfg)
    out = _run_dir(args.out, W, H, cfg.generator, cfg.seed)
    res = train(cfg, out / "model", log=out / "curve.csv", verbose=not args.no_progress)
    print(
        f"done: {res['steps']} decisions in {res['seconds']:.0f} s; best validation PE "
        f"{res['best']['val_pe']:.4f} at round {res['best']['iteration']}"
    )
    print(f"run directory: {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m deeppack.train_strong --bin 5x5 --generator cut --out PATH [...]``."""
    import argparse

    import torch

    torch.set_num_threads(1)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bin", default="5x5", help="WxH")
    p.add_argument("--generator", default="cut")
    p.add_argument("--out", required=True)
    p.add_argument("--log", default=None)
    p.add_argument("--hidden", default="256,64")
    p.add_argument("--no-history", action="store_true")
    p.add_argument("--perimeter", action="store_true", help="add the free-perimeter input")
    p.add_argument("--prior", type=float, default=0.0, help="max-contact prior weight in V")
    p.add_argument("--column-bias", type=float, default=0.0, help="leftmost-column tie-break")
    p.add_argument("--top-k", type=int, default=0)
    p.add_argument("--init", default=None, help="start from this strong model's weights")
    p.add_argument(
        "--combine",
        default=None,
        metavar="A.json,B.json,...",
        help="no training: write the ensemble of these models (one config) to --out",
    )
    p.add_argument("--half", action="store_true", help="with --combine: store float16 weights")
    for f in (
        "warm_episodes",
        "warm_updates",
        "iterations",
        "episodes_per_iter",
        "updates_per_iter",
        "batch_size",
        "replay",
        "val_every",
        "val_episodes",
        "seed",
        "val_seed",
        "max_steps",
        "crn_pairs",
    ):
        p.add_argument("--" + f.replace("_", "-"), type=int, default=None)
    p.add_argument("--snapshot-dir", default=None, help="also keep every validated model here")
    for f in (
        "lam",
        "eps_start",
        "eps_end",
        "lr",
        "time_budget_s",
        "kappa_start",
        "kappa_end",
        "crn_weight",
    ):
        p.add_argument("--" + f.replace("_", "-"), type=float, default=None)
    a = p.parse_args(argv)
    if a.combine:
        members = [m for m in a.combine.split(",") if m]
        meta = {"ensemble_of": [str(Path(m).name) for m in members]}
        print(combine_models(members, a.out, meta, np.float16 if a.half else np.float32))
        return 0
    W, H = (int(v) for v in a.bin.lower().split("x"))
    net = StrongNetConfig(
        width=W,
        height=H,
        hidden=tuple(int(v) for v in a.hidden.split(",")),
        history=not a.no_history,
        perimeter=a.perimeter or a.prior > 0,
        prior=a.prior,
        column_bias=a.column_bias,
        top_k=a.top_k,
    )
    cfg = StrongTrainConfig(net=net, generator=a.generator)
    for k, v in vars(a).items():
        if v is not None and hasattr(cfg, k) and k not in ("net", "generator"):
            setattr(cfg, k, v)
    res = train(cfg, a.out, a.log)
    print(json.dumps({"best": res["best"], "seconds": round(res["seconds"], 1)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
