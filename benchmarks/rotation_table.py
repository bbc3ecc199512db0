"""Rotation on and off, policy by policy, at 10x10, 20x20 and 40x40: strip cuts with every item
turned with probability 1/2 (``rot:strip-SxS``) and as cut (``strip-SxS``), each played with turns
allowed and with turns off; the gain of allowing turns per policy (paired, on the same
sequences), and each policy against the best turning heuristic on turned items with turns on.

A heuristic of :data:`deeppack.policies.ROTATING` is played as ``NAME-rot`` with turns on and as
``NAME`` with turns off; first fit, max contact and the agents turn items whenever the env allows.
Every figure is a mean PE in % over the benchmark's first episodes (its own seeds, 910 / 920 / 940
and 610 / 620 / 640); a ``±`` is the half-width of the paired difference's 95 % confidence
interval.

Usage: python benchmarks/rotation_table.py [--episodes 300,200,100] [--sizes 10,20,40]
(one process; about 15 minutes on the project's 2-core machine)
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable

import numpy as np

import deeppack
from deeppack import policies
from deeppack.agents import shipped_models
from deeppack.benchmarks import BENCHMARKS
from deeppack.evaluate import evaluate
from deeppack.evaluate import paired as paired_ci

HEURISTICS = (
    "maxrects-bl",
    "maxrects-cp",
    "maxrects-bssf",
    "skyline",
    "guillotine-bssf-sas",
    "shelf",
    "max-contact",
    "first-fit",
)
"""Heuristics in the table (the turning ones as ``NAME-rot`` with turns on)."""


def agents(side: int) -> dict[str, Callable[[], object]]:
    """The agents of a ``side x side`` row block: the rotation model ``rot-SxS`` where one ships,
    and the shipped strip model (never trained with turns) with the transposition average."""
    out: dict[str, Callable[[], object]] = {}
    rot = f"rot-{side}x{side}"
    if rot in shipped_models():
        out[f"agent:{rot}"] = lambda: deeppack.load(rot)
    out[f"agent:{side}x{side} transpose"] = lambda: deeppack.load(
        f"{side}x{side}", symmetry="transpose"
    )
    return out


def heuristic(name: str, turns: bool) -> object:
    """``name`` as played with turns on (``NAME-rot`` when it has one) or off."""
    return (
        policies.get(name, rotation=True)
        if turns and name in policies.ROTATING
        else (policies.get(name))
    )


def paired(a: np.ndarray, b: np.ndarray) -> str:
    """``a - b`` in pp with the half-width of its 95 % confidence interval."""
    d, half = paired_ci(a, b)
    return f"{100 * d:+.2f} ± {100 * half:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", default="300,200,100", help="per size, comma separated")
    parser.add_argument("--sizes", default="10,20,40")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    episodes = [int(n) for n in args.episodes.split(",")]
    if len(episodes) == 1:
        episodes *= len(sizes)
    t0 = time.time()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; deeppack {deeppack.__version__}")
    for side, n in zip(sizes, episodes, strict=True):
        turned = BENCHMARKS[f"rot:strip-{side}x{side}"].sequences(n)
        plain = BENCHMARKS[f"strip-{side}x{side}"].sequences(n)
        makers: dict[str, Callable[[bool], object]] = {
            name: (lambda turns, make=make: make()) for name, make in agents(side).items()
        }
        makers.update(
            {name: (lambda turns, name=name: heuristic(name, turns)) for name in HEURISTICS}
        )
        pe: dict[tuple[str, str, bool], np.ndarray] = {}
        for name, make in makers.items():
            for family, seqs in (("turned", turned), ("plain", plain)):
                for turns in (True, False):
                    recs = evaluate(make(turns), side, side, seqs, rotation=turns)
                    assert all(r.invalid == 0 for r in recs)
                    pe[(name, family, turns)] = np.array([r.pe for r in recs])
        best = max(HEURISTICS, key=lambda h: pe[(h, "turned", True)].mean())
        print()
        print(f"{side}x{side}, {n} episodes per cell; best turning heuristic on turned items: "
              f"{best}{'-rot' if best in policies.ROTATING else ''}")  # fmt: skip
        print()
        print(
            "| policy | turned, turns on | turned, off | gain | as cut, turns on | as cut, off "
            "| gain | turned, on: vs best heuristic |"
        )
        print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
        for name in makers:
            a, b = pe[(name, "turned", True)], pe[(name, "turned", False)]
            c, d = pe[(name, "plain", True)], pe[(name, "plain", False)]
            vs = "0" if name == best else paired(a, pe[(best, "turned", True)])
            label = f"`{name}-rot` / `{name}`" if name in policies.ROTATING else f"`{name}`"
            print(
                f"| {label} | {100 * a.mean():.2f} | {100 * b.mean():.2f} | {paired(a, b)} "
                f"| {100 * c.mean():.2f} | {100 * d.mean():.2f} | {paired(c, d)} | {vs} |",
                flush=True,
            )
    print(f"\n{time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
