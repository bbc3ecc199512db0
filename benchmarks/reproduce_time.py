"""Wall time of the full ``deeppack reproduce`` with the heuristics (no agent, no random).

Usage: python benchmarks/reproduce_time.py [--workers N] [--episodes N] [--out DIR]

Goal (issue 3): under 10 minutes on the project's 2-core machine. Prints the machine, the
policies, and the seconds spent running episodes, solving optima and in total.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

from deeppack.reproduce import ReproduceConfig, reproduce


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=None)
    parser.add_argument("--out", type=Path, default=None, help="default: a temporary folder")
    args = parser.parse_args()
    print(f"machine: {platform.platform()}, {platform.processor() or '?'}, {os.cpu_count()} CPUs")
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        t0 = time.perf_counter()
        report = reproduce(
            ReproduceConfig(out=out, episodes=args.episodes, workers=args.workers, agent=False)
        )
        total = time.perf_counter() - t0
    sec = report.data["seconds"]
    print(f"policies ({len(report.data['policies'])}): {', '.join(report.data['policies'])}")
    print(f"workers {args.workers}, episodes cap {args.episodes or 'none (full protocol)'}")
    print(
        f"episodes {sec['episodes']:.1f} s, optimum {sec['optimum']:.1f} s, total {total:.1f} s "
        f"(goal: < 600 s)"
    )


if __name__ == "__main__":
    main()
