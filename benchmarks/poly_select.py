"""Choose how much of a trained polyomino value net to blend with the max-contact prior, on
held-out polyomino cuts (never the benchmarks), and optionally write the chosen model.

A strong model with the perimeter input scores ``area + V``; with ``prior = p`` and
``residual_scale = s`` its value is ``V = s * MLP(x) - p * perimeter / (W*H)`` (the fields the
shipped 10x10 model uses). ``s = 0`` is max contact (the prior alone, with the column tie-break);
``s = 1, p = 0`` is the trained net alone. Each ``(p, s)`` of the grid is played on ``--episodes``
fresh ``poly-cut`` sequences drawn with seed ``77000 + side`` (disjoint from the benchmarks'
seeds 1006 / 1010 and from the trainer's 12345 / 99000), paired against max contact.

Usage: python benchmarks/poly_select.py MODEL.json --side 6 [--episodes 500]
       [--write src/deeppack/models/poly-cut-6x6]   (one process)
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from deeppack import policies
from deeppack.agents.afterstate import load_model, save_model
from deeppack.agents.afterstate.policy import StrongPolicy
from deeppack.evaluate import evaluate
from deeppack.generators import PolyominoCut

GRID = ((0.0, 1.0), (0.25, 1.0), (0.25, 0.5), (0.25, 0.25), (0.25, 0.1), (0.25, 0.05))
"""``(prior, residual_scale)`` pairs tried."""


def blend(policy: StrongPolicy, prior: float, scale: float, column_bias: float) -> StrongPolicy:
    """The policy's nets with another prior, residual scale and column bias."""
    nets = [
        n.reconfigured(prior=prior, residual_scale=scale, column_bias=column_bias)
        for n in policy.nets
    ]
    return StrongPolicy(nets, name=f"p={prior:g} s={scale:g}", meta=dict(policy.meta))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("model")
    p.add_argument("--side", type=int, default=6)
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--column-bias", type=float, default=0.003)
    p.add_argument("--write", default=None, help="save the best blend (by mean PE) here")
    a = p.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs")
    rng = np.random.default_rng(77000 + a.side)
    gen = PolyominoCut((3, 6))
    seqs = [gen(rng, a.side, a.side).items for _ in range(a.episodes)]
    base = np.array([r.pe for r in evaluate(policies.get("max-contact"), a.side, a.side, seqs)])
    print(
        f"\n{a.episodes} held-out poly-cut sequences, {a.side} x {a.side}; max contact "
        f"{100 * base.mean():.2f} %\n"
    )
    print("| prior | residual scale | mean PE | paired vs max contact (pp) | s |")
    print("| ---: | ---: | ---: | ---: | ---: |")
    trained = load_model(a.model)
    best = None
    for prior, scale in GRID:
        pol = blend(trained, prior, scale, a.column_bias if prior else 0.0)
        t0 = time.perf_counter()
        pe = np.array([r.pe for r in evaluate(pol, a.side, a.side, seqs)])
        d = (pe - base) * 100
        half = 1.96 * d.std(ddof=1) / np.sqrt(len(d))
        print(
            f"| {prior:g} | {scale:g} | {100 * pe.mean():.2f} % | {d.mean():+.2f} ± {half:.2f} | "
            f"{time.perf_counter() - t0:.0f} |",
            flush=True,
        )
        if best is None or pe.mean() > best[0]:
            best = (pe.mean(), prior, scale, pol, d.mean(), half)
    assert best is not None
    print(f"\nbest: prior {best[1]:g}, residual scale {best[2]:g}")
    if a.write:
        meta = {
            "selection": f"python benchmarks/poly_select.py MODEL --side {a.side} "
            f"--episodes {a.episodes}: prior {best[1]:g}, residual scale {best[2]:g}, "
            f"{100 * best[0]:.2f} % on held-out seeds, {best[4]:+.2f} ± {best[5]:.2f} pp vs "
            "max contact",
        }
        print(save_model(best[3], a.write, meta))


if __name__ == "__main__":
    main()
