"""``deeppack evaluate``: run policies on the same benchmark sequences and tabulate."""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

HELP = "run policies on a benchmark's sequences and print mean PE with a 95 % CI"

DEFAULT_BASELINE = "max-contact"
DEFAULT_BENCHMARK = "paper-5x5"


STREAM_BASELINES = {
    "lookahead": ["lookahead-max-contact", "lookahead-maxrects-bssf", "lookahead-columns"],
    "buffer": ["buffer-largest-area", "buffer-bssf", "buffer-max-contact", "buffer-columns"],
    "bins": ["bins-next-fit", "bins-first-fit", "bins-best-fit", "bins-max-contact"],
}
"""Without ``--policy``, the heuristics of each stream option (``--lookahead``, ``--buffer``,
``--bins``)."""


def default_policies(width: int, height: int, mode: str | None = None) -> list[str]:
    """Without ``--policy``: the bin's default agent (``agent:WxH``, when one loads: see
    :func:`deeppack.agents.has_default`) and max contact;
    with a stream option (``mode``), that option's agent and heuristics."""
    from ..agents import has_default
    from ..agents.afterstate import shipped

    name = f"{width}x{height}"
    if mode is not None:
        return ([f"{mode}-agent:{name}"] if shipped(name) else []) + STREAM_BASELINES[mode]
    return ([f"agent:{name}"] if has_default(width, height) else []) + [DEFAULT_BASELINE]


def stream_mode(options: dict) -> str | None:
    """Which stream option leads the policies: ``bins``, else ``buffer``, else ``lookahead``."""
    if options.get("bins") is not None:
        return "bins"
    if options.get("buffer", 1) > 1:
        return "buffer"
    return "lookahead" if options.get("lookahead", 0) else None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--policy",
        action="append",
        help="policy name (repeatable; `deeppack policies` lists them); default: the shipped "
        f"strong model for the bin (agent:WxH) and {DEFAULT_BASELINE}",
    )
    parser.add_argument(
        "--benchmark",
        default=DEFAULT_BENCHMARK,
        help="benchmark or group name, or file:PATH (`deeppack benchmarks`); "
        f"default {DEFAULT_BENCHMARK}",
    )
    parser.add_argument("--episodes", type=int, default=None, help="first N episodes only")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="folder to write episodes.csv, summary.json, summary.md (default: none, print "
        "only); refused when it is a file or a non-empty folder, unless --force",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="write into a non-empty --out folder; allow --workers above the core count",
    )
    parser.add_argument(
        "--workers", type=int, default=1, help="processes to spread episodes over (<= cores)"
    )
    parser.add_argument(
        "--rotation",
        action="store_true",
        help="allow 90° turns (rot:* benchmarks always do); first-fit, max-contact, random and "
        "the strong agent use them",
    )
    parser.add_argument(
        "--lookahead", type=int, default=0, help="env option: show the next K items (K >= 0)"
    )
    parser.add_argument(
        "--buffer", type=int, default=1, help="env option: choose among K items (K >= 1)"
    )
    parser.add_argument(
        "--bins",
        type=int,
        default=None,
        help="env option: M open bins, report bins used (multi-bin benchmarks default to their "
        "own M)",
    )
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local processes (default) or Ray tasks (deeppack[ray]; a local Ray with --workers "
        "CPUs unless --address names a cluster)",
    )
    parser.add_argument(
        "--address", default=None, help="Ray cluster address (ray://HOST:10001 or auto)"
    )
    parser.add_argument(
        "--no-optimum",
        action="store_true",
        help="skip the offline optimum (solved with OR-Tools where not 1.0 by construction)",
    )
    parser.add_argument(
        "--optimum-cache",
        type=Path,
        default=None,
        help="JSON cache of offline optima (default: OUT/optima.json with --out, else none)",
    )
    parser.add_argument(
        "--optimum-time-limit", type=float, default=10.0, help="CP-SAT seconds per sequence"
    )
    parser.add_argument(
        "--show", action="store_true", help="draw each policy's final bin of episode 0"
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    from .. import benchmarks
    from ..env import DeepPackEnv
    from ..evaluate import (
        Job,
        evaluate_many,
        markdown_bins_table,
        markdown_table,
        run_episode,
        summarize,
        summarize_bins,
    )
    from ..fileio import check_out_dir
    from ..limits import check_workers
    from ..policies import get as get_policy
    from ..render import ids_to_text
    from ..solvers.offline import benchmark_optima
    from . import with_extra_hint

    if args.episodes is not None and args.episodes < 1:
        raise ValueError("--episodes must be at least 1")
    check_workers(args.workers, args.force)
    from ..env import stream_options

    stream_options(args.lookahead, args.buffer, args.bins)  # one-line errors before any work
    if args.out is not None:
        check_out_dir(args.out, args.force)  # before any work, so a refusal loses nothing
    # a file benchmark reads one line more than asked, to know whether it holds fewer
    limit = None if args.episodes is None else args.episodes + 1
    benches = benchmarks.expand(args.benchmark, limit=limit)
    if args.episodes is not None:
        for b in benches:
            if b.episodes < args.episodes:
                print(
                    f"deeppack evaluate: note: {b.name} has {b.episodes} episodes; "
                    f"running all {b.episodes}, not {args.episodes}",
                    file=sys.stderr,
                )
    options_for: dict[str, dict] = {}  # each benchmark's env options (multi-bin ones: bins=M)
    for b in benches:
        opts = {"lookahead": args.lookahead} if args.lookahead else {}
        if args.buffer > 1:
            opts["buffer"] = args.buffer
        if (args.bins or b.bins) is not None:
            opts["bins"] = args.bins or b.bins
        stream_options(**opts)
        options_for[b.name] = opts
    mode_for = {b.name: stream_mode(options_for[b.name]) for b in benches}
    # without --policy each benchmark gets the strong model of its own bin (groups mix sizes)
    specs_for = {
        b.name: args.policy or default_policies(b.width, b.height, mode_for[b.name])
        for b in benches
    }
    for spec in dict.fromkeys(s for specs in specs_for.values() for s in specs):
        get_policy(spec)  # fail fast on an unknown name, before any work
    progress = not args.no_progress and sys.stderr.isatty()
    seqs = {b.name: b.sequences(args.episodes) for b in benches}
    jobs = [
        Job(
            (b.name, spec),
            spec,
            b.width,
            b.height,
            seqs[b.name],
            rotation=args.rotation or b.rotation,
            options=options_for[b.name] or None,
        )
        for b in benches
        for spec in specs_for[b.name]
    ]
    if args.address is not None and args.backend != "ray":
        raise ValueError("--address needs --backend ray")
    results = evaluate_many(
        jobs, workers=args.workers, progress=progress, backend=args.backend, address=args.address
    )
    cache = args.optimum_cache
    if cache is None and args.out is not None:
        cache = args.out / "optima.json"
    all_records, tables, report = [], [], []
    for b in benches:
        if mode_for[b.name] == "bins":
            bsums = []
            for spec in specs_for[b.name]:
                recs = results[(b.name, spec)]
                all_records += [{"benchmark": b.name, **r.as_dict()} for r in recs]
                bsums.append(summarize_bins(recs))
            m = options_for[b.name]["bins"]
            bins_text = f"{m} open bin{'s' if m > 1 else ''}"
            title = f"{b.name}: {b.width} x {b.height}, {bins_text}, {len(seqs[b.name])} streams"
            tables.append(markdown_bins_table(bsums, title))
            report.append(
                {
                    "benchmark": b.name,
                    "bin": [b.width, b.height],
                    "episodes": len(seqs[b.name]),
                    "seed": b.seed,
                    "options": options_for[b.name],
                    "policies": [s.as_dict() for s in bsums],
                }
            )
            continue
        optimum, proven = (None, None)
        if not args.no_optimum and not options_for[b.name]:
            optimum, proven = with_extra_hint(
                benchmark_optima,
                b.optimum,
                seqs[b.name],
                b.width,
                b.height,
                cache=cache,
                time_limit=args.optimum_time_limit,
                progress=progress,
            )
        summaries = []
        for spec in specs_for[b.name]:
            recs = results[(b.name, spec)]
            all_records += [{"benchmark": b.name, **r.as_dict()} for r in recs]
            summaries.append(summarize(recs, optimum, proven))
        title = f"{b.name}: {b.width} x {b.height}, {len(seqs[b.name])} episodes"
        tables.append(markdown_table(summaries, title))
        report.append(
            {
                "benchmark": b.name,
                "bin": [b.width, b.height],
                "episodes": len(seqs[b.name]),
                "seed": b.seed,
                "paper_pe": b.paper_pe,
                "optimum": b.optimum if optimum is not None else None,
                **({"options": options_for[b.name]} if options_for[b.name] else {}),
                "policies": [s.as_dict() for s in summaries],
            }
        )
    text = "\n\n".join(tables)
    notes = (
        "Mean PE over episodes with the half-width of its 95 % confidence interval; perfect: "
        "share of episodes with PE = 1; µs / decision: time inside the policy. Where shown, "
        "gap = mean of (optimum PE - PE) per episode and PE / optimum = mean of per-episode "
        "ratios, against the offline optimum (1.0 by construction for cut benchmarks)."
    )
    print(text)
    if args.show:
        for b in benches:
            if options_for[b.name]:
                continue  # the pictures are of the single-bin env
            for spec in specs_for[b.name]:
                first = seqs[b.name][0]
                _, env = run_episode(DeepPackEnv(b.width, b.height), get_policy(spec), first, 0)
                items = " ".join(f"{w}x{h}" for w, h in first)
                print(f"\n{b.name}, {spec}, episode 0 (items {items}): PE {env.pe:.3f}")
                print(ids_to_text(env.placement_ids, color=sys.stdout.isatty()))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        with (args.out / "episodes.csv").open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(all_records[0]))
            writer.writeheader()
            writer.writerows(all_records)
        summary = report[0] if len(report) == 1 else {"benchmarks": report}
        summary = {"command": "deeppack " + " ".join(sys.argv[1:]), **summary}
        (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        (args.out / "summary.md").write_text(text + "\n\n" + notes + "\n")
    return 0
