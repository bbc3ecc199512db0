"""The one evaluator: run policies on the same sequences, through the env, and summarize.

Every placement counted here was made and validated by :class:`~deeppack.env.DeepPackEnv` (no
overlap, inside the bin); a policy's own bookkeeping is never trusted.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass

import numpy as np

from .env import DeepPackEnv
from .generators import Item
from .policies import PolicyProtocol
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

    def as_dict(self) -> dict:
        return asdict(self)


def run_episode(
    env: DeepPackEnv, policy: PolicyProtocol, items: Sequence[Item], seed: int | None = None
) -> tuple[EpisodeRecord, DeepPackEnv]:
    """Play one episode of ``items`` with ``policy``; returns its record and the finished env."""
    obs, info = env.reset(seed=seed, options={"items": list(items)})
    policy.reset(seed)
    decisions, spent = 0, 0.0
    done = False
    while not done:
        t0 = time.perf_counter()
        action = policy.act(obs, info["action_mask"])
        spent += time.perf_counter() - t0
        decisions += 1
        obs, _, done, _, info = env.step(action)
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
    return rec, env


def _policy(spec: str | PolicyProtocol) -> PolicyProtocol:
    return get_policy(spec) if isinstance(spec, str) else spec


def _run_chunk(
    spec: str | PolicyProtocol,
    width: int,
    height: int,
    chunk: list[tuple[int, list[Item]]],
    name: str | None = None,
) -> list[EpisodeRecord]:
    policy = _policy(spec)
    env = DeepPackEnv(width, height)
    if name is None:
        name = spec if isinstance(spec, str) else getattr(policy, "name", type(policy).__name__)
    out = []
    for i, items in chunk:
        rec, _ = run_episode(env, policy, items, seed=i)
        rec.policy, rec.episode = name, i
        out.append(rec)
    return out


def evaluate(
    policy: str | PolicyProtocol,
    width: int,
    height: int,
    sequences: Sequence[Sequence[Item]],
    workers: int = 1,
    progress: bool = False,
    desc: str | None = None,
) -> list[EpisodeRecord]:
    """Run ``policy`` on every sequence; episode ``i`` is reset with ``seed=i``.

    Args:
        policy: a policy object, or a name for :func:`deeppack.policies.get` (needed for
            ``workers > 1``, since each worker process builds its own).
        width, height: the bin.
        sequences: item sequences, e.g. ``benchmark.sequences()``.
        workers: processes to spread episodes over.
        progress: show a progress bar (tqdm) on stderr.
    """
    indexed = [(i, list(s)) for i, s in enumerate(sequences)]
    label = desc or (policy if isinstance(policy, str) else getattr(policy, "name", "policy"))
    chunk_size = max(1, min(250, math.ceil(len(indexed) / max(1, workers) / 4)))
    chunks = [indexed[i : i + chunk_size] for i in range(0, len(indexed), chunk_size)]
    from tqdm.auto import tqdm

    bar = tqdm(total=len(indexed), desc=str(label), disable=not progress, leave=False)
    records: list[EpisodeRecord] = []
    if workers <= 1:
        pol = _policy(policy)
        for chunk in chunks:
            records += _run_chunk(pol, width, height, chunk, name=str(label))
            bar.update(len(chunk))
    else:
        if not isinstance(policy, str):
            raise ValueError("workers > 1 needs the policy by name, so each process can build it")
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(_run_chunk, policy, width, height, c) for c in chunks]
            for fut in futures:
                recs = fut.result()
                records += recs
                bar.update(len(recs))
    bar.close()
    records.sort(key=lambda r: r.episode)
    return records


@dataclass
class Summary:
    """Summary statistics of one policy's records."""

    policy: str
    episodes: int
    mean_pe: float
    ci95: float
    """Half-width of the 95 % confidence interval of the mean (normal approximation)."""
    perfect: float
    """Share of episodes with PE = 1."""
    us_per_decision: float
    mean_invalid: float

    def as_dict(self) -> dict:
        return asdict(self)


def summarize(records: Sequence[EpisodeRecord]) -> Summary:
    """Mean PE with a 95 % confidence interval, share of perfect packings, time per decision."""
    if not records:
        raise ValueError("no records to summarize")
    pe = np.array([r.pe for r in records])
    n = len(pe)
    ci = 1.96 * pe.std(ddof=1) / math.sqrt(n) if n > 1 else float("nan")
    decisions = sum(r.decisions for r in records)
    return Summary(
        records[0].policy,
        n,
        float(pe.mean()),
        float(ci),
        float(np.mean(pe >= 1.0 - 1e-9)),
        1e6 * sum(r.seconds for r in records) / max(decisions, 1),
        float(np.mean([r.invalid for r in records])),
    )


def markdown_table(summaries: Sequence[Summary], title: str | None = None) -> str:
    """A Markdown table of summaries, best mean PE first."""
    lines = [f"### {title}", ""] if title else []
    lines += [
        "| policy | episodes | mean PE | 95 % CI | perfect | µs / decision |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for s in sorted(summaries, key=lambda s: -s.mean_pe):
        lines.append(
            f"| {s.policy} | {s.episodes} | {100 * s.mean_pe:.2f} % | ± {100 * s.ci95:.2f} "
            f"| {100 * s.perfect:.1f} % | {s.us_per_decision:.1f} |"
        )
    return "\n".join(lines)
