"""The default agent for each bin against the best heuristic, family by family, paired.

Usage: python benchmarks/generalist_table.py [--episodes 300] [--workers 2] [--benchmark NAME ...]
       [--agent agent:{bin} ...] [--json OUT]

For every benchmark (default: the paper's cuts, random items, unit items and squares at 5x5,
the strip cuts in both orientations, the larger and upright cut bins, random and small items on
10 x 10) it plays ``deeppack.load("WxH")`` (``agent:WxH``, where a model for the bin loads) and
every registered heuristic but ``random`` on the same first ``--episodes`` sequences, and prints
the agent's mean PE, the best heuristic's, and the paired per-episode difference with its 95 %
confidence interval (normal approximation). A row is a win when the whole interval is above zero.
This is the table issue 12's goal is judged on.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from deeppack import policies
from deeppack.benchmarks import BENCHMARKS
from deeppack.evaluate import Job, evaluate_many, paired
from deeppack.fileio import check_out_file
from deeppack.limits import check_workers
from deeppack.policies import reset_policy

DEFAULT = (
    "paper-5x5",
    "random-5x5",
    "paper-unit-5x5",
    "paper-squares-5x5",
    "strip-10x10",
    "hstrip-10x10",
    "cut-10x10",
    "random-10x10",
    "small-10x10",
    "strip-20x20",
    "hstrip-20x20",
    "cut-20x20",
    "strip-40x40",
    "hstrip-40x40",
    "cut-8x5",
    "cut-5x8",
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--benchmark", action="append", default=None)
    parser.add_argument(
        "--symmetry",
        default=None,
        help="load the agents with this symmetry (none, transpose, flips, d4; default: each "
        "model's own); runs in this process",
    )
    parser.add_argument(
        "--agent",
        action="append",
        default=None,
        help="an agent's policy name (repeatable); {bin} becomes WxH (default agent:{bin}, the "
        "bin's default model); e.g. agent:generalist or agent:PATH; NAME@SYMMETRY loads it "
        "with that symmetry (in this process). With two or more, the last table pairs each "
        "agent against the first on the same sequences",
    )
    parser.add_argument("--json", default=None, help="also write every figure to this file")
    parser.add_argument(
        "--force", action="store_true", help="replace an existing --json file; --workers > cores"
    )
    args = parser.parse_args()
    names = args.benchmark or list(DEFAULT)
    # every option checked before any work, so a refusal loses nothing
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        parser.error(
            f"unknown benchmark {unknown[0]!r} (named benchmarks only: deeppack benchmarks)"
        )
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")
    try:
        check_workers(args.workers, args.force)
        if args.json:
            check_out_file(args.json, args.force, "--json")
            if not Path(args.json).resolve().parent.is_dir():
                raise ValueError(f"--json {args.json}: no such folder")
    except ValueError as exc:
        parser.error(str(exc))
    specs = args.agent or ["agent:{bin}"]
    # the plain rules first: a tie (lookahead-columns and buffer-columns play columns in the
    # plain env) names the plain rule
    heuristics = sorted(
        (n for n in policies.available() if n != "random"),
        key=lambda n: n.startswith(("lookahead-", "buffer-", "bins-")),
    )
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, python "
        f"{platform.python_version()}; {args.episodes} episodes per benchmark, "
        f"{args.workers} workers, agents' symmetry: {args.symmetry or 'their own'}"
    )
    jobs, agents = [], {}
    kwargs = {} if args.symmetry is None else {"symmetry": args.symmetry}
    for name in names:
        b = BENCHMARKS[name]
        seqs = b.sequences(args.episodes)
        for p in heuristics:
            jobs.append(Job((name, p), p, b.width, b.height, seqs, dedupe=True))
        for template in specs:
            spec = template.replace("{bin}", f"{b.width}x{b.height}")
            base, _, sym = spec.partition("@")
            own = {"symmetry": sym} if sym else kwargs
            try:
                agent = policies.get(base, **own)
                agent.act(np.ones((2, b.height, b.width), np.uint8))  # a model of another bin
                reset_policy(agent, 0)  # refuses here (no item: nothing decided)
            except Exception as exc:  # no model for this bin: the row says so
                agents[(name, template)] = f"none ({type(exc).__name__})"
                continue
            agents[(name, template)] = spec
            policy = agent if own else spec
            jobs.append(Job((name, spec), policy, b.width, b.height, seqs, dedupe=True, name=spec))
    t0 = time.perf_counter()
    workers = args.workers if all(isinstance(j.policy, str) for j in jobs) else 1
    results = evaluate_many(jobs, workers=workers)
    seconds = time.perf_counter() - t0
    print()
    print(
        "| benchmark | bin | agent | agent PE | best heuristic | its PE | "
        "paired diff (pp) | 95 % CI | win |"
    )
    print("| --- | --- | --- | ---: | --- | ---: | ---: | ---: | --- |")
    rows = []
    for name in names:
        b = BENCHMARKS[name]
        pe = {p: np.array([r.pe for r in results[(name, p)]]) for (n, p) in results if n == name}
        best = max(heuristics, key=lambda p: pe[p].mean())
        for template in specs:
            spec = agents[(name, template)]
            row = {"benchmark": name, "agent": spec, "best": best, "best_pe": pe[best].mean()}
            rows.append(row)
            if spec not in pe:
                print(
                    f"| {name} | {b.width}x{b.height} | {spec} | — | {best} | "
                    f"{100 * pe[best].mean():.2f} | — | — | — |"
                )
                continue
            d, half = paired(pe[spec], pe[best])
            if len(pe[spec]) == 1:  # one sequence (unit items): the difference is exact
                win = "yes" if d > 0 else ("tie" if d == 0 else "no")
            else:
                win = "yes" if d - half > 0 else ("tie" if d + half >= 0 else "no")
            row.update(pe=pe[spec].mean(), diff=d, half=half, win=win)
            print(
                f"| {name} | {b.width}x{b.height} | {spec} | {100 * pe[spec].mean():.2f} | "
                f"{best} | {100 * pe[best].mean():.2f} | {100 * d:+.2f} | "
                f"{'—' if math.isnan(half) else f'± {100 * half:.2f}'} | {win} |"
            )
    if len(specs) > 1:
        print(f"\nEach agent against {specs[0]} on the same sequences (pp, 95 % CI):\n")
        print("| benchmark | " + " | ".join(specs[1:]) + " |")
        print("| --- |" + " ---: |" * (len(specs) - 1))
        for name in names:
            first = agents[(name, specs[0])]
            cells = []
            for template in specs[1:]:
                spec = agents[(name, template)]
                if (name, spec) not in results or (name, first) not in results:
                    cells.append("—")
                    continue
                a = np.array([r.pe for r in results[(name, spec)]])
                d, half = paired(a, np.array([r.pe for r in results[(name, first)]]))
                cells.append(f"{100 * d:+.2f} ± {100 * half:.2f}")
            print(f"| {name} | " + " | ".join(cells) + " |")
    print(f"\n{len(jobs)} policy x benchmark runs in {seconds:.0f} s")
    if args.json:
        import json

        clean = [{k: (None if v != v else v) for k, v in r.items()} for r in rows]  # NaN -> null
        with open(args.json, "w") as fh:
            json.dump({"episodes": args.episodes, "rows": clean}, fh, indent=1, default=float)


if __name__ == "__main__":
    main()
