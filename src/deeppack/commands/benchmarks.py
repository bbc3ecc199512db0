"""``deeppack benchmarks``: list the named benchmarks."""

from __future__ import annotations

import argparse

HELP = "list the named benchmarks (bin, episodes, seed, description)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    pass


def run(args: argparse.Namespace) -> int:
    from ..benchmarks import BENCHMARKS

    width = max(len(n) for n in BENCHMARKS)
    for name, b in BENCHMARKS.items():
        size = f"{b.width}x{b.height}"
        print(f"{name:<{width}}  {size:>5}  {b.episodes:>5} ep  seed {b.seed:<4} {b.description}")
    print(f"{'file:PATH':<{width}}  episodes from a JSON Lines file")
    return 0
