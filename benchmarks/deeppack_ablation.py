"""Ablation of ``--preset deeppack``: one training run per deviation removed, each measured on the
same test sequences against max contact.

    .venv/bin/python benchmarks/deeppack_ablation.py [--bin 5x5] [--steps N] [--seed 0]
        [--episodes 1000] [--jobs 2] [--out runs/ablation-deeppack-5x5] [--only NAME ...]

Each variant is ``deeppack train --preset deeppack`` with the ``--set`` / ``--generator`` values
in :data:`VARIANTS` (one deviation put back to the paper's reading, everything else the preset's,
``--steps`` the preset's budget for the bin unless given), run as its own process (``--jobs``
at a time, one torch thread each). Every run keeps its best network on its own held-out
validation sequences; the table gives that best validation PE, the last validation PE (what
keeping the last network instead would give), and the best network's PE on the first
``--episodes`` sequences of ``paper-WxH`` (the Table II test protocol, disjoint from the
validation seeds) with the paired per-episode difference to max contact (mean and 95 % CI), the
skips / infeasible moves per episode there, and the same two figures on ``paper-squares-WxH``
(Fig. 6's square tilings). Runs already finished in ``--out`` are measured again without
retraining. Prints the Markdown table and the machine it ran on.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

VARIANTS: dict[str, tuple[str, list[str]]] = {
    "preset": ("", []),
    "paper-reward": (
        "the paper's reward (cluster size x compactness, K x PE)",
        ["--set", "env.reward=deeppack"],
    ),
    "cuts-only": (
        "guillotine cuts only (no square tilings) in training and validation",
        ["--generator", "cut", "--set", "schedule.eval_generator=cut"],
    ),
    "unmasked-target": ("unmasked Double-DQN target", ["--set", "dqn.mask_target=false"]),
    "paper-random": (
        "paper-random training items (validation on the preset's mixture)",
        ["--generator", "paper-random", "--set", "schedule.eval_generator=mix:cut=3,squares=1"],
    ),
    "skip-allowed": ("skip always allowed", ["--set", "exploration.skip_only_when_stuck=false"]),
    "no-mask": (
        "no mask at all (the paper's acting)",
        [
            "--set", "exploration.mask_actions=false", "--set", "dqn.mask_target=false",
            "--set", "exploration.skip_only_when_stuck=false",
        ],
    ),
}  # fmt: skip
"""Variant name -> (what it puts back, the ``deeppack train`` options that do it)."""


def _command(name: str, args: argparse.Namespace) -> list[str]:
    return [
        sys.executable, "-m", "deeppack", "train", "--preset", "deeppack", "--bin", args.bin,
        "--steps", str(args.steps), "--seed", str(args.seed), "--out", str(args.out / name),
        "--no-progress", "--threads", "1", *VARIANTS[name][1],
    ]  # fmt: skip


def _train(names: list[str], args: argparse.Namespace) -> None:
    """Train every variant not yet finished in ``args.out``, ``args.jobs`` at a time."""
    todo = [n for n in names if not (args.out / n / "model.json").is_file()]
    running: list[tuple[str, subprocess.Popen, float, object]] = []
    while todo or running:
        while todo and len(running) < args.jobs:
            name = todo.pop(0)
            (args.out / name).parent.mkdir(parents=True, exist_ok=True)
            log = open(args.out / f"{name}.log", "w")  # noqa: SIM115 (closed when it exits)
            proc = subprocess.Popen(_command(name, args), stdout=log, stderr=subprocess.STDOUT)
            running.append((name, proc, time.perf_counter(), log))
        time.sleep(2)
        for item in list(running):
            name, proc, t0, log = item
            if proc.poll() is not None:
                running.remove(item)
                log.close()
                status = "done" if proc.returncode == 0 else f"failed (rc {proc.returncode})"
                print(f"{name}: {status} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
                if proc.returncode != 0:
                    raise SystemExit(f"training {name} failed; see {args.out / name}.log")


def _validation(run: Path) -> tuple[float, int, float]:
    """(best validation PE, its step, last validation PE) from ``run/eval.csv``."""
    with open(run / "eval.csv") as f:
        rows = list(csv.DictReader(f))
    best = max(rows, key=lambda r: float(r["pe"]))
    return float(best["pe"]), int(best["step"]), float(rows[-1]["pe"])


def _paired(records, base: np.ndarray) -> str:
    """The paired difference ``records - base`` in points: mean ± its 95 % CI."""
    from deeppack.evaluate import paired

    mean, ci = paired([r.pe for r in records], base)
    return f"{100 * mean:+.2f} ± {100 * ci:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bin", default="5x5")
    parser.add_argument("--steps", type=int, default=None, help="default: the preset's budget")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--only", nargs="*", choices=sorted(VARIANTS), default=None)
    args = parser.parse_args()
    args.out = args.out or Path("runs") / f"ablation-deeppack-{args.bin}"
    W, H = (int(v) for v in args.bin.lower().split("x"))
    if args.steps is None:
        from deeppack.agents.dqn.config import deeppack

        args.steps = deeppack(W, H).schedule.total_steps
    names = args.only or list(VARIANTS)

    t0 = time.perf_counter()
    _train(names, args)
    train_s = time.perf_counter() - t0

    import torch

    from deeppack import benchmarks
    from deeppack.agents import load
    from deeppack.evaluate import evaluate, summarize

    torch.set_num_threads(1)
    bench = benchmarks.get(f"paper-{W}x{H}")
    seqs = bench.sequences(args.episodes)
    squares = benchmarks.get(f"paper-squares-{W}x{H}").sequences(args.episodes)
    base_pe = np.array([r.pe for r in evaluate("max-contact", W, H, seqs)])
    base_sq = np.array([r.pe for r in evaluate("max-contact", W, H, squares)])
    print(f"# `--preset deeppack` ablation, {args.bin}, seed {args.seed}, {args.steps} steps\n")
    print(
        f"Test: the first {len(seqs)} `paper-{W}x{H}` sequences; max contact "
        f"{100 * base_pe.mean():.2f} % on them; the first {len(squares)} `paper-squares-{W}x{H}` "
        f"sequences, max contact {100 * base_sq.mean():.2f} %.\n"
    )
    print(
        "| variant | puts back | best validation | last validation | "
        f"`paper-{W}x{H}` ({len(seqs)} eps) | paired Δ vs max contact | skips / invalid per "
        f"episode | `paper-squares-{W}x{H}` | paired Δ vs max contact |"
    )
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for name in names:
        run = args.out / name
        best, best_step, last = _validation(run)
        policy = load(run / "model.json")
        recs = evaluate(policy, W, H, seqs)
        s = summarize(recs)
        sq_recs = evaluate(policy, W, H, squares)
        sq = summarize(sq_recs)
        skips = np.mean([r.skipped for r in recs])
        print(
            f"| {name} | {VARIANTS[name][0]} | {100 * best:.2f} % (step {best_step // 1000}k) | "
            f"{100 * last:.2f} % | {100 * s.mean_pe:.2f} % ± {100 * s.ci95:.2f} | "
            f"{_paired(recs, base_pe)} | {skips:.2f} / {s.mean_invalid:.2f} | "
            f"{100 * sq.mean_pe:.2f} % ± {100 * sq.ci95:.2f} | {_paired(sq_recs, base_sq)} |"
        )
    load_avg = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(
        f"\nmachine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"{platform.python_implementation()} {platform.python_version()}, torch "
        f"{torch.__version__}; load average {load_avg}; training {train_s:.0f} s wall "
        f"({args.jobs} at a time)"
    )


if __name__ == "__main__":
    main()
