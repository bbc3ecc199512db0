"""The one evaluator: run policies on the same sequences, through the env, and summarize.

Every placement counted here was made and validated by :class:`~deeppack.env.DeepPackEnv` (no
overlap, inside the bin); a policy's own bookkeeping is never trusted. An action the env finds
infeasible is counted as ``invalid`` (the item is discarded, nothing is placed), never as placed.

The evaluator's env uses the plain area reward: rewards play no part in an evaluation (only the
final grid does), and it spares the Deep-Pack reward's cluster labelling on every step.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Hashable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from . import tasks
from .env import DeepPackEnv
from .generators import Item
from .policies import PolicyProtocol, reset_policy
from .policies import get as get_policy


@dataclass
class EpisodeRecord:
    """One policy on one episode."""

    policy: str
    episode: int
    pe: float
    placed: int
    skipped: int
    invalid: int
    decisions: int
    seconds: float
    """Time spent inside ``policy.act`` (not the env)."""
    bins_used: int | None = None
    """Multi-bin episodes (``bins=m``): bins that held an item (else ``None``, not written)."""
    lower_bound: int | None = None
    """Multi-bin episodes: ``ceil(total item area / bin area)``."""
    closed_pe: float | None = None
    """Multi-bin episodes: mean PE of the bins closed during the episode (0.0 when none)."""

    def as_dict(self) -> dict:
        """The fields, the multi-bin ones only when set (single-bin CSVs keep their columns)."""
        out = asdict(self)
        for k in ("bins_used", "lower_bound", "closed_pe"):
            if out[k] is None:
                del out[k]
        return out


Observer = Callable[[np.ndarray, dict], "tuple[np.ndarray, np.ndarray] | None"]
"""What a policy sees instead of the env's own view: ``(obs, info) -> (obs, mask)``, or
``None`` when nothing can be seen (the item is then skipped)."""


def run_episode(
    env: DeepPackEnv,
    policy: PolicyProtocol,
    items: Sequence[Item],
    seed: int | None = None,
    observe: Observer | None = None,
    on_step: Callable[[int, dict], None] | None = None,
    max_steps: int | None = None,
) -> tuple[EpisodeRecord, DeepPackEnv]:
    """Play one episode of ``items`` with ``policy``: the one episode runner.

    Args:
        env: the env that holds the true bin (it validates every placement).
        policy: the policy; ``reset(seed)`` is called first (``reset()`` when it takes no seed).
        items: the sequence.
        seed: passed to ``env.reset`` and ``policy.reset``.
        observe: what the policy sees (default: the env's observation and action mask); the
            vision simulator renders and perceives depth frames here.
        on_step: called after every step with the action and the env's ``info``.
        max_steps: stop after this many decisions (default: at the episode's end).

    Returns:
        The record (``pe``, ``placed``, ``skipped``, ``invalid`` are the env's own counts) and
        the env, at the end of the episode.
    """
    obs, info = env.reset(seed=seed, options={"items": list(items)})
    reset_policy(policy, seed)
    decisions, spent = 0, 0.0
    done = info["episode_over"]  # an empty sequence is over at once
    while not done and (max_steps is None or decisions < max_steps):
        seen = (obs, info["action_mask"]) if observe is None else observe(obs, info)
        t0 = time.perf_counter()
        action = env.codec.skip if seen is None else policy.act(*seen)
        spent += time.perf_counter() - t0
        decisions += 1
        obs, _, done, _, info = env.step(action)
        if on_step is not None:
            on_step(action, info)
    rec = EpisodeRecord(
        getattr(policy, "name", type(policy).__name__),
        -1,
        info["pe"],
        info["placed"],
        info["skipped"],
        info["invalid"],
        decisions,
        spent,
    )
    if "bins_used" in info:  # several open bins (DeepPackEnv(bins=m))
        rec.bins_used = int(info["bins_used"])
        rec.lower_bound = bins_lower_bound(items, env.width, env.height)
        rec.closed_pe = float(info["closed_pe"])
    return rec, env


def bins_lower_bound(items: Sequence[Item], width: int, height: int) -> int:
    """``ceil(total item area / bin area)``: no packing uses fewer bins."""
    return -(-sum(int(w) * int(h) for w, h in items) // (width * height))


# Policies built in this process, by name: a worker builds each policy (an agent loads its
# weights) once, not once per chunk.
_POLICIES: dict[str, PolicyProtocol] = {}


def cached_policy(spec: str | PolicyProtocol) -> PolicyProtocol:
    """The policy named ``spec``, built once per process (an object is returned as is)."""
    if not isinstance(spec, str):
        return spec
    if spec not in _POLICIES:
        _POLICIES[spec] = get_policy(spec)
    return _POLICIES[spec]


def _label(spec: str | PolicyProtocol) -> str:
    return spec if isinstance(spec, str) else getattr(spec, "name", type(spec).__name__)


def _run_chunk(
    spec: str | PolicyProtocol,
    width: int,
    height: int,
    chunk: list[tuple[int, list[Item]]],
    name: str | None = None,
    rotation: bool = False,
    items: str = "rect",
    options: dict | None = None,
) -> list[EpisodeRecord]:
    """Run episodes ``chunk = [(index, items), ...]``; episode ``index`` is reset with that seed."""
    policy = cached_policy(spec)
    kwargs = dict(options or {})
    if items != "rect":  # the stream env takes rectangles only, and no items option
        kwargs["items"] = items
    env = DeepPackEnv(width, height, reward="area", rotation=rotation, **kwargs)
    name = name or _label(spec)
    out = []
    for i, items in chunk:
        rec, _ = run_episode(env, policy, items, seed=i)
        rec.policy, rec.episode = name, i
        out.append(rec)
    return out


@dataclass
class Job:
    """One policy on one list of sequences, for :func:`evaluate_many`."""

    key: Hashable
    """Where the records go in the result."""
    policy: str | PolicyProtocol
    width: int
    height: int
    sequences: Sequence[Sequence[Item]]
    dedupe: bool = False
    """Run each distinct sequence once and copy its record to the repeats (a deterministic
    policy gives the same episode for the same sequence; never use it for ``random``)."""
    name: str | None = None
    """Policy name in the records (default: the spec)."""
    rotation: bool = False
    """Play in an env that allows 90° turns (``DeepPackEnv(rotation=True)``)."""
    options: dict | None = None
    """The env's stream options (``{"lookahead": k}``, ``{"buffer": k}``, ``{"bins": m}``)."""
    items: str = "auto"
    """The env's ``items``: ``"rect"``, ``"polyomino"``, or ``"auto"`` (``"polyomino"`` when any
    item of the sequences is a mask, else ``"rect"``)."""

    def env_items(self) -> str:
        """The env's ``items`` for this job (``"auto"`` resolved)."""
        if self.items != "auto":
            return self.items
        irregular = any(not getattr(it, "rectangular", True) for s in self.sequences for it in s)
        return "polyomino" if irregular else "rect"


def _key(item: object) -> object:
    """A hashable key of an item (a mask item is its own key; a ``[w, h]`` list a tuple)."""
    return item if hasattr(item, "mask") else tuple(item)  # type: ignore[arg-type]


def _plan(job: Job) -> tuple[list[tuple[int, list[Item]]], list[int]]:
    """``(episodes to play as (index, items), index of the played episode for each episode)``."""
    if not job.dedupe:
        return [(i, list(s)) for i, s in enumerate(job.sequences)], list(range(len(job.sequences)))
    seen: dict[tuple, int] = {}
    unique, first = [], []
    for i, s in enumerate(job.sequences):
        k = tuple(map(_key, s))
        if k not in seen:
            seen[k] = i
            unique.append((i, list(s)))
        first.append(seen[k])
    return unique, first


BACKENDS = tasks.BACKENDS
"""Where :func:`evaluate_many` runs episodes: this machine's processes, or a Ray cluster."""


def evaluate_many(
    jobs: Sequence[Job],
    workers: int = 1,
    progress: bool = False,
    desc: str = "episodes",
    backend: str = "local",
    address: str | None = None,
) -> dict[Hashable, list[EpisodeRecord]]:
    """Run several jobs, all over one pool of ``workers`` processes; ``{job.key: records}``.

    Records come sorted by episode. With ``workers > 1`` or Ray every policy must be given by
    name. ``backend="ray"`` runs the same chunks as Ray tasks (``pip install deeppack[ray]``):
    on the cluster at ``address`` (e.g. ``"ray://head:10001"`` or ``"auto"``), else on a local
    Ray with ``workers`` CPUs started here; the records are the same as the local pool's, since
    episode ``i`` is always reset with seed ``i``.
    """
    tasks.check_backend(backend, address)
    for job in jobs:
        if (workers > 1 or backend == "ray") and not isinstance(job.policy, str):
            raise ValueError(
                "workers > 1 and Ray need each policy by name, so each process can build it"
            )
    plans = [_plan(job) for job in jobs]
    kinds = [job.env_items() for job in jobs]
    chunks: list[tuple[int, list[tuple[int, list[Item]]]]] = []
    for j, (unique, _) in enumerate(plans):
        size = max(1, min(250, math.ceil(len(unique) / max(1, workers) / 4)))
        chunks += [(j, unique[k : k + size]) for k in range(0, len(unique), size)]
    from tqdm.auto import tqdm

    total = sum(len(c) for _, c in chunks)
    bar = tqdm(total=total, desc=desc, disable=not progress, leave=False)
    done: dict[int, list[EpisodeRecord]] = {j: [] for j in range(len(jobs))}

    def args(j: int, chunk: list) -> tuple:
        job = jobs[j]
        return (
            job.policy,
            job.width,
            job.height,
            chunk,
            job.name or _label(job.policy),
            job.rotation,
            kinds[j],
            job.options,
        )

    with tasks.TaskPool(workers, backend, address) as pool:
        results = pool.imap(_run_chunk, [args(j, chunk) for j, chunk in chunks])
        for (j, _), recs in zip(chunks, results, strict=True):
            done[j] += recs
            bar.update(len(recs))
    bar.close()
    out: dict[Hashable, list[EpisodeRecord]] = {}
    for j, job in enumerate(jobs):
        by_episode = {r.episode: r for r in done[j]}
        recs = []
        for i, first in enumerate(plans[j][1]):
            rec = by_episode[first]
            recs.append(rec if i == first else EpisodeRecord(**{**rec.as_dict(), "episode": i}))
        out[job.key] = recs
    return out


def evaluate(
    policy: str | PolicyProtocol,
    width: int,
    height: int,
    sequences: Sequence[Sequence[Item]],
    workers: int = 1,
    progress: bool = False,
    desc: str | None = None,
    dedupe: bool = False,
    rotation: bool = False,
    options: dict | None = None,
) -> list[EpisodeRecord]:
    """Run ``policy`` on every sequence; episode ``i`` is reset with ``seed=i``.

    Args:
        policy: a policy object, or a name for :func:`deeppack.policies.get` (needed for
            ``workers > 1``, since each worker process builds its own).
        width, height: the bin.
        sequences: item sequences, e.g. ``benchmark.sequences()``.
        workers: processes to spread episodes over.
        progress: show a progress bar (tqdm) on stderr.
        desc: the progress bar's label and the records' policy name (default: the policy's).
        dedupe: run each distinct sequence once (deterministic policies only, see :class:`Job`).
        rotation: play in an env that allows 90° turns.
        options: the env's stream options, e.g. ``{"buffer": 3}`` or ``{"bins": 4}``.

    Returns:
        One :class:`EpisodeRecord` per sequence, in sequence order.
    """
    label = desc or _label(policy)
    job = Job(
        "job",
        policy,
        width,
        height,
        sequences,
        dedupe=dedupe,
        name=str(label),
        rotation=rotation,
        options=options,
    )
    return evaluate_many([job], workers=workers, progress=progress, desc=str(label))["job"]


@dataclass
class Summary:
    """Summary statistics of one policy's records."""

    policy: str
    episodes: int
    mean_pe: float
    ci95: float
    """Half-width of the 95 % confidence interval of the mean PE (normal approximation)."""
    perfect: float
    """Share of episodes with PE = 1."""
    us_per_decision: float
    """Microseconds inside ``policy.act`` per decision."""
    mean_invalid: float
    mean_placed: float = float("nan")
    mean_skipped: float = float("nan")
    mean_optimum: float | None = None
    """Mean offline-optimum PE of the same episodes, when known."""
    gap: float | None = None
    """Mean over episodes of ``optimum PE - PE`` (= ``mean_optimum - mean_pe``)."""
    ratio: float | None = None
    """Mean over episodes of ``PE / optimum PE`` (share of the reachable area packed)."""
    optimum_proven: bool | None = None
    """Whether every optimum used was proven optimal by the solver."""

    def as_dict(self) -> dict:
        return asdict(self)


def summarize(
    records: Sequence[EpisodeRecord],
    optimum: Sequence[float] | None = None,
    optimum_proven: bool | None = None,
) -> Summary:
    """Mean PE with a 95 % confidence interval, share of perfect packings, time per decision.

    Args:
        records: one policy's records.
        optimum: the offline-optimum PE of each episode, indexed by ``record.episode``; adds the
            gap to the optimum and the per-episode ratio PE / optimum.
        optimum_proven: recorded as is (whether the optima were proven).
    """
    if not records:
        raise ValueError("no records to summarize")
    pe = np.array([r.pe for r in records])
    n = len(pe)
    ci = 1.96 * pe.std(ddof=1) / math.sqrt(n) if n > 1 else float("nan")
    decisions = sum(r.decisions for r in records)
    s = Summary(
        records[0].policy,
        n,
        float(pe.mean()),
        float(ci),
        float(np.mean(pe >= 1.0 - 1e-9)),
        1e6 * sum(r.seconds for r in records) / max(decisions, 1),
        float(np.mean([r.invalid for r in records])),
        float(np.mean([r.placed for r in records])),
        float(np.mean([r.skipped for r in records])),
    )
    if optimum is not None:
        opt = np.array([optimum[r.episode] for r in records], dtype=float)
        if (pe > opt + 1e-9).any():
            i = int(np.argmax(pe - opt))
            raise ValueError(
                f"{s.policy}: episode {records[i].episode} has PE {pe[i]:.4f} above its "
                f"offline optimum {opt[i]:.4f}; the optimum is wrong for these sequences"
            )
        s.mean_optimum = float(opt.mean())
        s.gap = float((opt - pe).mean())
        s.ratio = float(np.mean(np.divide(pe, opt, out=np.ones_like(pe), where=opt > 0)))
        s.optimum_proven = optimum_proven
    return s


def markdown_table(summaries: Sequence[Summary], title: str | None = None) -> str:
    """A Markdown table of summaries, best mean PE first.

    Adds the offline optimum, the gap to it and the ratio PE / optimum when the summaries have
    them.
    """
    with_opt = any(s.mean_optimum is not None for s in summaries)
    lines = [f"### {title}", ""] if title else []
    head = "| policy | episodes | mean PE | 95 % CI | perfect | µs / decision |"
    rule = "| --- | ---: | ---: | ---: | ---: | ---: |"
    if with_opt:
        head += " optimum | gap | PE / optimum |"
        rule += " ---: | ---: | ---: |"
    lines += [head, rule]
    for s in sorted(summaries, key=lambda s: -s.mean_pe):
        line = (
            f"| {s.policy} | {s.episodes} | {100 * s.mean_pe:.2f} % | ± {100 * s.ci95:.2f} "
            f"| {100 * s.perfect:.1f} % | {s.us_per_decision:.1f} |"
        )
        if with_opt:
            if s.mean_optimum is None:
                line += " — | — | — |"
            else:
                line += (
                    f" {100 * s.mean_optimum:.2f} % | {100 * s.gap:.2f} pp "
                    f"| {100 * s.ratio:.2f} % |"
                )
        lines.append(line)
    return "\n".join(lines)


def paired(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """Mean of the per-episode differences ``a - b`` and the half-width of its 95 % CI
    (normal approximation; ``nan`` for one pair): the paired comparison of two policies on the
    same sequences."""
    d = np.asarray(a, float) - np.asarray(b, float)
    if d.size == 0:
        raise ValueError("no pairs to compare")
    ci = 1.96 * d.std(ddof=1) / math.sqrt(d.size) if d.size > 1 else float("nan")
    return float(d.mean()), float(ci)


@dataclass
class BinsSummary:
    """Summary of one policy's multi-bin records (``DeepPackEnv(bins=m)``)."""

    policy: str
    episodes: int
    mean_bins: float
    """Mean bins used per stream."""
    ci95: float
    """Half-width of the 95 % CI of ``mean_bins``."""
    mean_lower_bound: float
    """Mean of ``ceil(total item area / bin area)``."""
    ratio: float
    """Mean over streams of bins used / lower bound."""
    ratio_ci95: float
    closed_pe: float
    """Mean over streams of the closed bins' mean PE."""
    us_per_decision: float

    def as_dict(self) -> dict:
        return asdict(self)


def summarize_bins(records: Sequence[EpisodeRecord]) -> BinsSummary:
    """Bins used (mean, 95 % CI), the lower bound, their ratio and the closed bins' PE.

    Raises:
        ValueError: no records, or records of a single-bin evaluation.
    """
    if not records:
        raise ValueError("no records to summarize")
    if any(r.bins_used is None or r.lower_bound is None for r in records):
        raise ValueError("summarize_bins needs multi-bin records (evaluate with bins=m)")
    used = np.array([r.bins_used for r in records], float)
    lb = np.array([r.lower_bound for r in records], float)
    ratio = np.divide(used, lb, out=np.ones_like(used), where=lb > 0)
    n = len(used)

    def ci(x: np.ndarray) -> float:
        return float(1.96 * x.std(ddof=1) / math.sqrt(n)) if n > 1 else float("nan")

    decisions = sum(r.decisions for r in records)
    return BinsSummary(
        records[0].policy,
        n,
        float(used.mean()),
        ci(used),
        float(lb.mean()),
        float(ratio.mean()),
        ci(ratio),
        float(np.mean([r.closed_pe or 0.0 for r in records])),
        1e6 * sum(r.seconds for r in records) / max(decisions, 1),
    )


def markdown_bins_table(summaries: Sequence[BinsSummary], title: str | None = None) -> str:
    """A Markdown table of multi-bin summaries, fewest bins first."""
    lines = [f"### {title}", ""] if title else []
    lines += [
        "| policy | streams | bins used | 95 % CI | lower bound | used / bound | closed bins' PE "
        "| µs / decision |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for s in sorted(summaries, key=lambda s: s.mean_bins):
        lines.append(
            f"| {s.policy} | {s.episodes} | {s.mean_bins:.2f} | ± {s.ci95:.2f} "
            f"| {s.mean_lower_bound:.2f} | {s.ratio:.4f} ± {s.ratio_ci95:.4f} "
            f"| {100 * s.closed_pe:.2f} % | {s.us_per_decision:.1f} |"
        )
    return "\n".join(lines)
