"""Choose the generalist to ship on held-out sequences: candidate models x residual scales.

Usage: python benchmarks/generalist_select.py MODEL.json [MODEL.json ...] [--kappa 0,0.5,1]
       [--per-cell 20] [--seed 77000]
       python benchmarks/generalist_select.py --symmetry none,transpose,stream [--per-cell 20]

The selection set is the trainer's validation layout (every training family on each of
``deeppack.training.generalist.VAL_BINS``) drawn from ``--seed``, disjoint from the trainer's
validation seed, its training seeds and every named benchmark's. Each candidate is played on the
same sequences; ``kappa`` scales the learned part of ``V`` (0 = the max-contact prior alone).
Printed: mean PE per family and overall, and the paired difference to the prior with its 95 %
CI. ``--symmetry`` instead plays the shipped policy (``deeppack.load("generalist",
symmetry=S, orient="none")``, stream gate included) for each ``S`` listed, paired against the
first; ``S = stream`` is ``orient="stream"`` (symmetry ``"none"``).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np

from deeppack import grid as G
from deeppack.agents.generalist import ConvValueNet, load_generalist
from deeppack.training.generalist import GeneralistTrainConfig, play, validation_set


def pes(net: ConvValueNet, seqs: list) -> np.ndarray:
    return np.array([G.packing_efficiency(play(net, it, W, H)[0].free) for W, H, _, it in seqs])


def policy_pes(policy, seqs: list) -> np.ndarray:
    """PE of ``policy`` on each ``(W, H, family, items)`` through the env and the evaluator."""
    from deeppack.env import DeepPackEnv
    from deeppack.evaluate import run_episode

    envs: dict = {}
    out = []
    for W, H, _, items in seqs:
        env = envs.setdefault((W, H), DeepPackEnv(width=W, height=H))
        out.append(run_episode(env, policy, items, seed=0)[0].pe)
    return np.array(out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("models", nargs="*")
    p.add_argument("--symmetry", default=None, help="compare these symmetries of the shipped one")
    p.add_argument("--kappa", default="0,0.5,1")
    p.add_argument("--per-cell", type=int, default=20)
    p.add_argument("--seed", type=int, default=77_000)
    a = p.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, python "
        f"{platform.python_version()}; selection seed {a.seed}, {a.per_cell} per cell"
    )
    seqs = validation_set(GeneralistTrainConfig(val_per_cell=a.per_cell, val_seed=a.seed))
    fams = sorted({f for _, _, f, _ in seqs})
    fam_of = np.array([f for _, _, f, _ in seqs])
    rows = []
    base = None
    if a.symmetry:
        import deeppack

        for sym in a.symmetry.split(","):
            t0 = time.perf_counter()
            kw = {"orient": "stream"} if sym == "stream" else {"symmetry": sym, "orient": "none"}
            v = policy_pes(deeppack.load("generalist", **kw), seqs)
            base = v if base is None else base
            label = "orient=stream" if sym == "stream" else f"symmetry={sym}"
            rows.append((f"agent:generalist {label}", v, time.perf_counter() - t0))
    for path in a.models:
        net = load_generalist(path).net
        for kappa in (float(k) for k in a.kappa.split(",")):
            t0 = time.perf_counter()
            v = pes(net.reconfigured(residual_scale=kappa), seqs)
            if kappa == 0 and base is None:
                base = v
            rows.append((f"{path} kappa={kappa:g}", v, time.perf_counter() - t0))
    assert base is not None, "include kappa 0 (the prior) as the paired baseline"
    first = "the first" if a.symmetry else "prior"
    print("| candidate | " + " | ".join(fams) + f" | mean | vs {first} (pp) | s |")
    print("| --- |" + " ---: |" * (len(fams) + 3))
    for name, v, sec in rows:
        d = v - base
        half = 1.96 * d.std(ddof=1) / math.sqrt(len(d))
        per = " | ".join(f"{100 * v[fam_of == f].mean():.2f}" for f in fams)
        print(
            f"| {name} | {per} | {100 * v.mean():.2f} | {100 * d.mean():+.2f} ± {100 * half:.2f}"
            f" | {sec:.0f} |"
        )


if __name__ == "__main__":
    main()
