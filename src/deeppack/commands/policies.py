"""``deeppack policies``: list the policies by name."""

from __future__ import annotations

import argparse

HELP = "list the available policies with a one-line description each"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    pass


def run(args: argparse.Namespace) -> int:
    from .. import policies

    entries = {**policies.available(), **policies.turning()}
    width = max(len(n) for n in entries)
    for name, desc in entries.items():
        print(f"{name:<{width}}  {desc}")
    print(f"{'agent:MODEL':<{width}}  a trained agent, e.g. agent:paper-5x5 or agent:PATH")
    print(f"{'onnx:PATH':<{width}}  an agent exported by deeppack export MODEL --onnx PATH")
    return 0
