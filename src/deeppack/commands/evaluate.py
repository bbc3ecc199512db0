"""``deeppack evaluate``: run policies on the same benchmark sequences and tabulate."""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

HELP = "run policies on a benchmark's sequences and print mean PE with a 95 % CI"

DEFAULT_POLICY = "max-contact"
DEFAULT_BENCHMARK = "paper-5x5"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--policy",
        action="append",
        help=f"policy name (repeatable; `deeppack policies` lists them); default {DEFAULT_POLICY}",
    )
    parser.add_argument(
        "--benchmark",
        default=DEFAULT_BENCHMARK,
        help=f"benchmark name or file:PATH (`deeppack benchmarks`); default {DEFAULT_BENCHMARK}",
    )
    parser.add_argument("--episodes", type=int, default=None, help="first N episodes only")
    parser.add_argument("--out", type=Path, default=None, help="write episodes.csv, summary.*")
    parser.add_argument("--workers", type=int, default=1, help="processes to spread episodes over")
    parser.add_argument(
        "--show", action="store_true", help="draw each policy's final bin of episode 0"
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    from .. import benchmarks
    from ..env import DeepPackEnv
    from ..evaluate import evaluate, markdown_table, run_episode, summarize
    from ..policies import get as get_policy
    from ..render import ids_to_text

    if args.episodes is not None and args.episodes < 1:
        raise ValueError("--episodes must be at least 1")
    bench = benchmarks.get(args.benchmark)
    seqs = bench.sequences(args.episodes)
    specs = args.policy or [DEFAULT_POLICY]
    for spec in specs:
        get_policy(spec)  # fail fast on an unknown name, before any work
    all_records, summaries = [], []
    for spec in specs:
        recs = evaluate(
            spec,
            bench.width,
            bench.height,
            seqs,
            workers=args.workers,
            progress=not args.no_progress and sys.stderr.isatty(),
        )
        all_records += recs
        summaries.append(summarize(recs))
    title = f"{bench.name}: {bench.width} x {bench.height}, {len(seqs)} episodes"
    table = markdown_table(summaries, title)
    print(table)
    if args.show:
        for spec in specs:
            _, env = run_episode(
                DeepPackEnv(bench.width, bench.height), get_policy(spec), seqs[0], 0
            )
            items = " ".join(f"{w}x{h}" for w, h in seqs[0])
            print(f"\n{spec}, episode 0 (items {items}): PE {env.pe:.3f}")
            print(ids_to_text(env.placement_ids, color=sys.stdout.isatty()))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        with (args.out / "episodes.csv").open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(all_records[0].as_dict()))
            writer.writeheader()
            for r in all_records:
                writer.writerow(r.as_dict())
        summary = {
            "benchmark": bench.name,
            "bin": [bench.width, bench.height],
            "episodes": len(seqs),
            "seed": bench.seed,
            "policies": [s.as_dict() for s in summaries],
        }
        (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        (args.out / "summary.md").write_text(table + "\n")
    return 0
