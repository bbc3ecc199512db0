"""``deeppack benchmarks``: list the named benchmarks and groups."""

from __future__ import annotations

import argparse

HELP = "list the named benchmarks (bin, episodes, seed, optimum, description) and groups"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    pass


def run(args: argparse.Namespace) -> int:
    from ..benchmarks import BENCHMARKS, GROUPS

    width = max(len(n) for n in [*BENCHMARKS, *GROUPS])
    for name, b in BENCHMARKS.items():
        size = f"{b.width}x{b.height}"
        opt = {"1.0": "opt 1.0", "compute": "opt CP-SAT"}.get(b.optimum, "opt ?")
        print(
            f"{name:<{width}}  {size:>5}  {b.episodes:>5} ep  seed {b.seed:<4} {opt:<10}  "
            f"{b.description}"
        )
    print(f"{'file:PATH':<{width}}  episodes from a JSON Lines file")
    print()
    for name, members in GROUPS.items():
        print(f"{name:<{width}}  group: {', '.join(members)}")
    return 0
