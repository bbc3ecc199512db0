"""Ablation of the strong agent's ingredients at 5 x 5 (guillotine cuts), equal training budget.

Run: ``.venv/bin/python benchmarks/strong_ablation.py [--iterations 60] [--out DIR [--force]]``
(without ``--out`` it writes to a fresh ``runs/strong_ablation-STAMP`` folder; the figures in
``docs/strong`` came from ``--out docs/strong``).
Each variant is trained from scratch with the same seed and budget, then measured through the env
on the ``paper-5x5`` sequences (the same for every row), beside max contact.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time
from pathlib import Path

from deeppack import benchmarks as B
from deeppack.agents.afterstate import StrongNetConfig, load_model
from deeppack.evaluate import evaluate, summarize
from deeppack.fileio import check_out_dir, fresh_dir
from deeppack.training.afterstate import StrongTrainConfig, train

VARIANTS = {
    "full (warm start, lambda 0.7, history, 256-64)": {},
    "no warm start (V = 0 at first)": {"warm_episodes": 0},
    "one-step TD (lambda 0)": {"lam": 0.0},
    "Monte Carlo (lambda 1)": {"lam": 1.0},
    "no history counters": {"net.history": False},
    "smaller net (64-32)": {"net.hidden": (64, 32)},
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--iterations", type=int, default=60)
    p.add_argument("--episodes", type=int, default=5000, help="paper-5x5 episodes measured")
    p.add_argument(
        "--out", type=Path, default=None, help="output folder (default: a fresh runs/ folder)"
    )
    p.add_argument("--force", action="store_true", help="write into a non-empty --out")
    p.add_argument("--only", nargs="*", default=None, help="variant names to run")
    a = p.parse_args()
    a.out = fresh_dir("strong_ablation") if a.out is None else check_out_dir(a.out, a.force)
    import torch

    torch.set_num_threads(1)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs")
    bench = B.get("paper-5x5")
    seqs = bench.sequences(a.episodes)
    base = summarize(evaluate("max-contact", 5, 5, seqs))
    rows = [("max-contact (baseline, no learning)", base, 0.0)]
    a.out.mkdir(parents=True, exist_ok=True)
    for name, changes in VARIANTS.items():
        if a.only and name not in a.only:
            continue
        cfg = StrongTrainConfig(net=StrongNetConfig(5, 5), generator="cut")
        cfg.iterations = a.iterations
        cfg.episodes_per_iter, cfg.updates_per_iter = 1000, 500
        cfg.val_every, cfg.val_episodes = 10, 1000
        for k, v in changes.items():
            if k.startswith("net."):
                cfg.net = dataclasses.replace(cfg.net, **{k[4:]: v})
            else:
                setattr(cfg, k, v)
        stem = a.out / "ablation" / name.split(" (")[0].replace(" ", "-")
        t0 = time.time()
        train(cfg, stem, log=stem.with_suffix(".csv"), verbose=False)
        secs = time.time() - t0
        s = summarize(evaluate(load_model(stem.with_suffix(".json")), 5, 5, seqs))
        rows.append((name, s, secs))
        print(f"{name}: {100 * s.mean_pe:.2f} ± {100 * s.ci95:.2f} ({secs:.0f} s)", flush=True)
    lines = [
        f"Ablation at 5 x 5, {a.iterations} rounds x 1000 episodes each, seed 12345; measured on "
        f"the first {len(seqs)} `paper-5x5` sequences.",
        "",
        "| variant | mean PE | 95 % CI | perfect | train s |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for name, s, secs in rows:
        lines.append(
            f"| {name} | {100 * s.mean_pe:.2f} % | ± {100 * s.ci95:.2f} | "
            f"{100 * s.perfect:.1f} % | {secs:.0f} |"
        )
    text = "\n".join(lines) + "\n"
    (a.out / "ablation.md").write_text(text)
    (a.out / "ablation.json").write_text(
        json.dumps([{"variant": n, **s.as_dict(), "train_s": t} for n, s, t in rows], indent=2)
    )
    print(text)


if __name__ == "__main__":
    main()
