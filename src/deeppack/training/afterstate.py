"""Training the strong agent's afterstate value ``V`` (see :mod:`deeppack.agents.afterstate`).

The loop, top to bottom (:func:`train`):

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

Rewards are ``placed area / (W*H)`` per step, gamma = 1, so episode return = final PE. The
episodes step a :class:`~deeppack.types.PackState` with :func:`deeppack.transition.step`, the
rule the env uses (``tests/test_simulators.py`` steps both side by side); the history counters
of ``V`` are the state's ``t`` and ``discarded``. The shipped figures are measured through the
env by :func:`deeppack.evaluate.evaluate`.

Budget: ``max_steps`` (``deeppack train --steps``) counts decisions, one per item decided (an
env step), warm start included; a round is cut short at the episode that reaches it, fitted and
validated, and the run ends there. ``iterations`` sets the schedule's length (exploration,
learning rate and ``kappa`` reach their end values at round ``iterations``); with a budget the
rounds go on at the end values until it is spent.

Workers: with ``seeded_rollouts`` the episodes of a round, the CRN pairs and the validation
episodes are played on a :class:`deeppack.tasks.TaskPool` (this process, local processes or Ray
tasks, ``train(workers=, backend=, address=)``) and come back in order; the fit stays here.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .. import grid as G
from .. import transition
from ..agents.afterstate import (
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
from ..generators import make_generator
from ..tasks import TaskPool
from ..types import ActionCodec, PackState, parse_size
from .common import RunLog, SigintFlag, progress_bar

METRIC_FIELDS = (
    "step",
    "round",
    "episodes",
    "seconds",
    "steps_per_s",
    "epsilon",
    "lr",
    "kappa",
    "loss",
    "recent_pe",
    "eval_pe",
)
"""The columns of ``metrics.csv``: one row per round (round 0: the warm start or the prior)."""
EVAL_FIELDS = ("step", "iteration", "seconds", "episodes", "train_pe", "loss", "val_pe", "kappa")
"""The columns of ``eval.csv``: one row per validation (the ``log`` CSV's, with ``step``)."""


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
    """Rounds of play + fit, and the length of the exploration / learning-rate / ``kappa``
    schedules."""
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
    """Decision budget (``deeppack train --steps``): stop at the episode that reaches this many
    decisions, warm start included, after fitting and validating that round; the rounds go on
    past ``iterations`` until it is spent (0 = no budget: ``iterations`` rounds)."""
    snapshot_dir: str = ""
    """Also write every validated model to ``DIR/round{N}`` (for snapshot ensembles)."""
    seeded_rollouts: bool = False
    """Draw every episode (and CRN pair) from its own seed ``(seed, round, index)`` instead of
    the run's one random stream, so the episodes of a round can be played on several workers
    (``train(workers=...)``, ``deeppack train --workers N [--backend ray]``) with the same result
    for any number of workers and either backend. ``False`` is the one-process stream."""
    rotation: bool = False
    """Play with 90° turns allowed (``ActionCodec(W, H, rotation=True)``): every decision scores
    the afterstates of both orientations, as :class:`~deeppack.agents.afterstate.StrongPolicy`
    does in an env with ``rotation=True``; exploration draws among the placements of both. Not
    with ``crn_pairs`` (their branches are drawn without turns)."""

    def __post_init__(self) -> None:
        if self.rotation and self.crn_pairs:
            raise ValueError("rotation=True does not combine with crn_pairs > 0 (set one of them)")

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        d = asdict(self)
        d["net"]["hidden"] = list(d["net"]["hidden"])
        return d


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
    """Packing efficiency at the end."""
    actions: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """``(T,)`` int64 the flat actions taken (:class:`~deeppack.types.ActionCodec` of the bin)."""


def play(
    net: ValueNet | None,
    items: list[tuple[int, int]],
    width: int,
    height: int,
    history: bool,
    eps: float = 0.0,
    rng: np.random.Generator | None = None,
    perimeter: bool = False,
    start: PackState | None = None,
    rotation: bool = False,
) -> Episode:
    """Play one episode; ``net=None`` plays max contact (the warm-start prior).

    ``start`` continues from a mid-episode state instead of an empty bin (``items`` are then the
    items still to come). The episode ends after the last item or once the bin is full. With
    ``rotation`` the actions are those of ``ActionCodec(width, height, rotation=True)`` and each
    decision considers the item as it arrives and turned (a square item only as it arrives).
    """
    codec = ActionCodec(width, height, rotation)
    state = PackState.empty(width, height) if start is None else start
    xs, rs, qs, ex, acts = [], [], [], [], []
    for w, h in items:
        explored = False
        q = np.nan
        action = codec.skip
        turns = codec.orientations if w != h else 1
        feas = [G.feasible_map(state.free, *((h, w) if o else (w, h))) for o in range(turns)]
        if not any(f.any() for f in feas):
            pass
        elif net is None:
            best_c = -1
            for o in range(turns):
                iw, ih = (h, w) if o else (w, h)
                score = np.where(feas[o], G.contact_map(state.free, iw, ih), -1)
                k = int(np.argmax(score))
                if score.flat[k] > best_c:  # ties keep the item as it arrives
                    best_c, action = int(score.flat[k]), codec.encode(*divmod(k, width), o)
        else:
            rows, cols, orient, scores = [], [], [], []
            skip_score = -np.inf
            for o in range(turns):
                if not feas[o].any():
                    continue
                iw, ih = (h, w) if o else (w, h)
                dec = score_placements(net, state.free, iw, ih, state.t, state.discarded, feas[o])
                rows.append(dec.rows)
                cols.append(dec.cols)
                orient.append(np.full(dec.rows.size, o))
                scores.append(dec.scores[:-1])
                skip_score = float(dec.scores[-1])  # one afterstate whichever way it is turned
            rows_, cols_ = np.concatenate(rows), np.concatenate(cols)
            orient_ = np.concatenate(orient)
            all_scores = np.append(np.concatenate(scores), skip_score)
            best = int(np.argmax(all_scores))
            q = float(all_scores[best])
            if rng is not None and eps > 0 and rng.random() < eps:
                best = int(rng.integers(rows_.size))  # random placement (not skip)
                explored = True
            if best < rows_.size:
                action = codec.encode(rows_[best], cols_[best], orient_[best])
        state, placement, _ = transition.step(state, (w, h), action, codec)
        rs.append(0.0 if placement is None else placement.area / codec.cells)
        xs.append(afterstate_features(state.free, state.t, state.discarded, history, perimeter))
        qs.append(q)
        ex.append(explored)
        acts.append(action)
        if state.full:
            break
    if not xs:  # nothing left to play
        xs.append(afterstate_features(state.free, state.t, state.discarded, history, perimeter))
        rs.append(0.0)
        qs.append(np.nan)
        ex.append(False)
    return Episode(
        np.stack(xs),
        np.array(rs, np.float32),
        np.array(qs, np.float32),
        np.array(ex, bool),
        G.packing_efficiency(state.free),
        np.array(acts, np.int64),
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
    codec = ActionCodec(W, H)
    state = PackState.empty(W, H)
    branch = int(rng.integers(len(items)))
    for w, h in items:
        feas = G.feasible_map(state.free, w, h)
        if not feas.any():
            state, _, _ = transition.step(state, (w, h), codec.skip, codec)
            continue
        dec = score_placements(net, state.free, w, h, state.t, state.discarded, feas)
        if state.t >= branch and dec.rows.size >= 2:
            a = int(np.argmax(dec.scores[:-1]))
            b = int(rng.integers(dec.rows.size - 1))
            b += b >= a
            out = []
            for k in (a, b):
                action = codec.encode(dec.rows[k], dec.cols[k])
                after, _, _ = transition.step(state, (w, h), action, codec)
                x = afterstate_features(
                    after.free, after.t, after.discarded, cfg.history, cfg.perimeter
                )
                rest = play(
                    net,
                    items[after.t :],
                    W,
                    H,
                    cfg.history,
                    perimeter=cfg.perimeter,
                    start=after,
                )
                out.append((x, float(rest.r.sum()) if after.t < len(items) else 0.0))
            return out[0][0], out[1][0], out[0][1], out[1][1]
        best = int(np.argmax(dec.scores))
        action = (
            codec.skip if best == dec.rows.size else codec.encode(dec.rows[best], dec.cols[best])
        )
        state, _, _ = transition.step(state, (w, h), action, codec)
        if state.full:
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


def validate(
    net: ValueNet,
    sequences: list[list[tuple[int, int]]],
    pool: TaskPool | None = None,
    rotation: bool = False,
) -> float:
    """Mean PE of the greedy policy on ``sequences`` (played on ``pool``'s workers if given;
    turns allowed with ``rotation``)."""
    if pool is None or pool.workers == 1:
        return float(np.mean(_greedy_pes(net, sequences, rotation)))
    size = max(1, math.ceil(len(sequences) / (4 * pool.workers)))
    chunks = [(net, sequences[k : k + size], rotation) for k in range(0, len(sequences), size)]
    return float(np.mean([pe for pes in pool.map(_greedy_pes, chunks) for pe in pes]))


def _greedy_pes(
    net: ValueNet, sequences: list[list[tuple[int, int]]], rotation: bool = False
) -> list[float]:
    cfg = net.config
    return [
        play(net, s, cfg.width, cfg.height, cfg.history, rotation=rotation).pe for s in sequences
    ]


def episode_rng(seed: int, round_: int, index: int, kind: int = 0) -> np.random.Generator:
    """The random stream of episode ``index`` of round ``round_`` in a seeded-rollout run
    (``kind`` 0: an episode, 1: a CRN pair)."""
    return np.random.default_rng([seed, round_, kind, index])


def _seeded_episode(
    net: ValueNet | None,
    generator: str,
    seed: int,
    round_: int,
    index: int,
    eps: float,
    history: bool,
    perimeter: bool,
    width: int,
    height: int,
    rotation: bool = False,
) -> Episode:
    """One episode of a seeded-rollout run: items and exploration from its own stream."""
    rng = episode_rng(seed, round_, index)
    items = make_generator(generator)(rng, width, height).items
    return play(
        net, items, width, height, history, eps=eps, rng=rng, perimeter=perimeter, rotation=rotation
    )


def _seeded_crn_pair(net: ValueNet, generator: str, seed: int, round_: int, index: int):
    rng = episode_rng(seed, round_, index, kind=1)
    items = make_generator(generator)(rng, net.config.width, net.config.height).items
    return crn_pair(net, items, rng)


# ---------------------------------------------------------------------- the loop
def train(
    cfg: StrongTrainConfig,
    out: str | Path,
    log: str | Path | None = None,
    verbose: bool = True,
    run_dir: str | Path | None = None,
    progress: bool = False,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
) -> dict:
    """Train ``V`` and write the best validated model to ``out`` (``.json`` + ``.safetensors``).

    Args:
        cfg: the run's configuration.
        out: the model's path stem.
        log: also write the validation rows to this CSV (``iteration, seconds, episodes, ...``).
        verbose: print each validation row as JSON.
        run_dir: write ``metrics.csv``, ``eval.csv``, ``curves.png`` and TensorBoard scalars
            (``tb/``) here, as the DQN trainer does.
        progress: show a progress bar with ETA (decisions against ``max_steps``, else rounds).
        workers, backend, address: where the episodes are played (a
            :class:`~deeppack.tasks.TaskPool`); more than one worker or Ray needs
            ``cfg.seeded_rollouts``, and then the run is the same on any of them.

    Ctrl-C (SIGINT) ends the round at the current episode; it is fitted and validated and the
    run returns with ``interrupted=True``.

    Returns a summary: ``best`` validation PE and its round, ``prior_val_pe``, ``seconds``,
    ``curve`` (the validation rows), ``steps`` (decisions), ``episodes``, ``interrupted``.
    """
    import torch

    if (workers > 1 or backend != "local") and not cfg.seeded_rollouts:
        raise ValueError(
            "several workers or Ray need seeded_rollouts=True (--set seeded_rollouts=true), so "
            "that every episode has its own seed"
        )
    pool = TaskPool(workers, backend, address)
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
    pairs_a = SampleReplay(cfg.replay // 4, cfg.net.n_features)
    pairs_b = SampleReplay(cfg.replay // 4, cfg.net.n_features)
    t0 = time.time()
    curve: list[dict] = []
    best = {"val_pe": -1.0, "iteration": -1}
    prior_val = {"val_pe": float("nan")}
    title = f"afterstate {W}x{H} {cfg.generator}"
    run_log = (  # first: it locks run_dir before anything is written
        None if run_dir is None else RunLog(run_dir, METRIC_FIELDS, EVAL_FIELDS, title, "val_pe")
    )
    log_fh = None
    writer = None
    if log is not None:
        Path(log).parent.mkdir(parents=True, exist_ok=True)
        log_fh = open(log, "w", newline="")  # noqa: SIM115 (closed at the end of train)
        writer = csv.DictWriter(log_fh, EVAL_FIELDS[1:])
        writer.writeheader()
    stop = SigintFlag()
    bar = progress_bar(
        progress, cfg.max_steps or cfg.iterations, unit="step" if cfg.max_steps else "round"
    )
    episodes, steps = 0, 0

    def spent() -> bool:
        """The decision budget is used up, or Ctrl-C was pressed."""
        return stop.raised or bool(cfg.max_steps and steps >= cfg.max_steps)

    def played(ep: Episode, pes: list[float]) -> None:
        nonlocal episodes, steps
        pes.append(ep.pe)
        episodes += 1
        steps += len(ep.r)
        if cfg.max_steps:
            bar.total = max(bar.total, steps)  # the last episode may end past the budget
            bar.update(len(ep.r))

    def rollouts(net: ValueNet | None, round_: int, n: int, eps: float, pes: list[float]):
        """Play up to ``n`` episodes of a round; each one's afterstates and targets go in the
        replay (warm start: Monte Carlo returns). Seeded: in batches on the pool, in order, up
        to the episode that spends the budget, so the batch size never changes the run."""
        lam = 1.0 if net is None else cfg.lam
        if not cfg.seeded_rollouts:
            for _ in range(n):
                if spent():
                    return
                ep = play(net, draw(), W, H, hist, eps, rng, perimeter=per, rotation=cfg.rotation)
                replay.add(ep.x, lambda_targets(ep, lam))
                played(ep, pes)
            return
        batch = max(1, 4 * pool.workers)
        for start in range(0, n, batch):
            args = [
                (net, cfg.generator, cfg.seed, round_, i, eps, hist, per, W, H, cfg.rotation)
                for i in range(start, min(n, start + batch))
            ]
            for ep in pool.imap(_seeded_episode, args):
                if spent():
                    return
                replay.add(ep.x, lambda_targets(ep, lam))
                played(ep, pes)

    def crn_round(net: ValueNet, round_: int) -> None:
        if spent():
            return
        if cfg.seeded_rollouts:
            args = [(net, cfg.generator, cfg.seed, round_, i) for i in range(cfg.crn_pairs)]
            pairs = pool.map(_seeded_crn_pair, args)
        else:
            pairs = [crn_pair(net, draw(), rng) for _ in range(cfg.crn_pairs)]
        for pair in pairs:
            if pair is not None:
                xa, xb, ga, gb = pair
                pairs_a.add(xa[None], np.array([ga], np.float32))
                pairs_b.add(xb[None], np.array([gb], np.float32))
                replay.add(np.stack([xa, xb]), np.array([ga, gb], np.float32))

    def value(xt):
        pred = model(xt)[:, 0]
        if cfg.net.prior:
            pred = pred - cfg.net.prior * xt[:, -1]
        return pred

    def fit(n_updates: int, lr: float) -> float:
        for g in opt.param_groups:
            g["lr"] = lr
        losses = []
        for _ in range(n_updates):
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

    def record(it: int, train_pe: float, loss: float, kappa: float = 1.0) -> None:
        """Validate the current weights; keep them when they are the best so far."""
        nonlocal best
        net = export_net(model, cfg.net, kappa)
        val = validate(net, val_seqs, pool, cfg.rotation)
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
        if run_log is not None:
            run_log.evaluation({"step": steps, **row})
        if verbose:
            (bar.write if progress else print)(json.dumps(row))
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

    t_log, steps_log = time.time(), 0

    def log_round(it: int, eps: float, lr: float, kappa: float, loss: float, train_pe: float):
        nonlocal t_log, steps_log
        now = time.time()
        row = {
            "step": steps,
            "round": it,
            "episodes": episodes,
            "seconds": round(now - t0, 3),
            "steps_per_s": round((steps - steps_log) / max(now - t_log, 1e-9), 1),
            "epsilon": eps,
            "lr": lr,
            "kappa": kappa,
            "loss": loss,
            "recent_pe": train_pe,
            "eval_pe": curve[-1]["val_pe"] if curve else math.nan,
        }
        t_log, steps_log = now, steps
        if run_log is not None:
            run_log.metric(row, ("epsilon", "lr", "kappa", "loss", "recent_pe"))
        bar.set_postfix(loss=f"{loss:.4f}", pe=f"{train_pe:.3f}", val=f"{row['eval_pe']:.3f}")
        if not cfg.max_steps:
            bar.update(1)

    with stop, pool:
        # 1. warm start on max-contact returns
        if cfg.warm_episodes and not cfg.init and not cfg.net.prior:
            pes: list[float] = []
            rollouts(None, 0, cfg.warm_episodes, 0.0, pes)
            loss = fit(cfg.warm_updates, cfg.lr) if replay.n else math.nan
            train_pe = float(np.mean(pes)) if pes else math.nan
            record(0, train_pe, loss)
            log_round(0, math.nan, cfg.lr, 1.0, loss, train_pe)
        else:
            record(0, float("nan"), float("nan"), cfg.kappa_start)
            log_round(0, math.nan, math.nan, cfg.kappa_start, math.nan, math.nan)
        # 2. fitted value iteration
        it = 0
        while not spent() and (cfg.max_steps or it < cfg.iterations):
            it += 1
            frac = min(1.0, (it - 1) / max(1, cfg.iterations - 1))
            eps = cfg.eps_start + frac * (cfg.eps_end - cfg.eps_start)
            lr = cfg.lr * (0.1 + 0.9 * 0.5 * (1 + np.cos(np.pi * frac)))
            kappa = cfg.kappa_start + frac * (cfg.kappa_end - cfg.kappa_start)
            net = export_net(model, cfg.net, kappa)
            pes = []
            rollouts(net, it, cfg.episodes_per_iter, eps, pes)
            crn_round(net, it)
            loss = fit(cfg.updates_per_iter, lr)
            validated = it % cfg.val_every == 0 or it == cfg.iterations
            if validated:
                record(it, float(np.mean(pes)), loss, kappa)
            over_time = bool(cfg.time_budget_s and time.time() - t0 > cfg.time_budget_s)
            if (over_time or spent()) and not validated:  # the last round is always validated
                record(it, float(np.mean(pes)), loss, kappa)
            log_round(it, eps, lr, kappa, loss, float(np.mean(pes)))
            if over_time:
                break
    bar.close()
    if log_fh is not None:
        log_fh.close()
    if run_log is not None:
        run_log.close()
    return {
        "best": best,
        "prior_val_pe": prior_val["val_pe"],
        "seconds": time.time() - t0,
        "curve": curve,
        "steps": steps,
        "episodes": episodes,
        "interrupted": stop.raised,
    }


def main(argv: list[str] | None = None) -> int:
    """``python -m deeppack.training.afterstate --bin 5x5 --generator cut --out PATH [...]``."""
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
    p.add_argument("--rotation", action="store_true", help="play with 90° turns allowed")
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
    try:
        W, H = parse_size(a.bin, "--bin")
    except ValueError as exc:
        p.error(str(exc))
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
    cfg = StrongTrainConfig(net=net, generator=a.generator, rotation=a.rotation)
    for k, v in vars(a).items():
        if v is not None and hasattr(cfg, k) and k not in ("net", "generator"):
            setattr(cfg, k, v)
    res = train(cfg, a.out, a.log)
    print(json.dumps({"best": res["best"], "seconds": round(res["seconds"], 1)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
