"""Why the literal paper preset fails: validation PE and skips against training steps, and
Q(skip) against the best Q(place) on an empty bin, for every item size.

Usage: python benchmarks/paper_skip.py [--bin 5x5] [--steps 150000] [--out DIR] [--force]

Trains ``deeppack train --preset paper`` (the paper as it reads: unmasked, skip worth 0, an
infeasible move worth -5, trained on the paper's random items) into ``DIR/run``, then writes
``DIR/skip.png`` (PE and the fraction of validation items skipped, against steps; the empty-bin
Q gap by item size) and ``DIR/skip.json`` (the same figures). Validation is the trainer's own:
the first 200 sequences of ``paper-WxH`` (guillotine cuts that fill the bin exactly, so
skipping is never right there). Default ``DIR``: ``runs/paper-skip-WxH``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

import deeppack
from deeppack.benchmarks import BENCHMARKS
from deeppack.cli import main as cli
from deeppack.fileio import check_out_dir
from deeppack.types import ActionCodec, parse_size


def empty_bin_gaps(policy, W: int, H: int) -> np.ndarray:
    """``(H, W)``: for item ``(w, h)`` at ``[h-1, w-1]``, Q(skip) - max Q(feasible placement)."""
    codec = ActionCodec(W, H)
    obs, feasible = [], []
    for h in range(1, H + 1):
        for w in range(1, W + 1):
            o = np.ones((2, H, W), np.uint8)
            o[1, :h, :w] = 0
            obs.append(o)
            m = np.zeros((H, W), bool)
            m[: H - h + 1, : W - w + 1] = True
            feasible.append(m.reshape(-1))
    q = policy.q_values(np.stack(obs))  # (W*H items, W*H + 1)
    place = np.where(np.stack(feasible), q[:, : codec.skip], -np.inf).max(axis=1)
    return (q[:, codec.skip] - place).reshape(H, W)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bin", default="5x5")
    p.add_argument("--steps", type=int, default=150_000)
    p.add_argument("--eval-interval", type=int, default=10_000)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--force", action="store_true")
    a = p.parse_args()
    W, H = parse_size(a.bin, "--bin")
    out = a.out or Path("runs") / f"paper-skip-{W}x{H}"
    check_out_dir(out, a.force)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    t0 = time.perf_counter()
    rc = cli(
        [
            "train",
            "--preset",
            "paper",
            "--bin",
            f"{W}x{H}",
            "--steps",
            str(a.steps),
            "--eval-interval",
            str(a.eval_interval),
            "--out",
            str(out / "run"),
            "--force",
            "--no-progress",
        ]
    )
    if rc:
        raise SystemExit(rc)
    print(f"trained {a.steps} steps in {time.perf_counter() - t0:.0f} s")
    rows = list(csv.DictReader((out / "run" / "eval.csv").open()))
    items = np.mean([len(s) for s in BENCHMARKS[f"paper-{W}x{H}"].sequences(200)])
    steps = [int(r["step"]) for r in rows]
    pe = [float(r["pe"]) for r in rows]
    skip = [float(r["skipped"]) / items for r in rows]
    policy = deeppack.load(str(out / "run" / "model.json"))
    gaps = empty_bin_gaps(policy, W, H)
    result = {
        "bin": [W, H],
        "steps": steps,
        "val_pe": pe,
        "val_skip_fraction": skip,
        "val_items_per_episode": float(items),
        "empty_bin_q_skip_minus_best_place": gaps.round(4).tolist(),
        "items_skip_preferred_on_empty_bin": [
            [w, h] for h in range(1, H + 1) for w in range(1, W + 1) if gaps[h - 1, w - 1] > 0
        ],
    }
    (out / "skip.json").write_text(json.dumps(result, indent=1) + "\n")
    print("| step | validation PE | items skipped |")
    print("| ---: | ---: | ---: |")
    for s, v, k in zip(steps, pe, skip, strict=True):
        print(f"| {s} | {100 * v:.1f} % | {100 * k:.1f} % |")
    print(f"empty bin, Q(skip) - max Q(place) by item (rows h = 1..{H}, columns w = 1..{W}):")
    for h in range(H):
        print("  " + " ".join(f"{g:+.2f}" for g in gaps[h]))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ax1.plot(steps, pe, "o-", label="validation PE")
    ax1.plot(steps, skip, "s--", label="items skipped (fraction)")
    ax1.set_xlabel("training steps (environment steps)")
    ax1.set_ylim(0, 1)
    ax1.legend()
    ax1.set_title(f"--preset paper, {W}x{H}: validation on paper-{W}x{H}")
    lim = float(np.abs(gaps).max()) or 1.0
    im = ax2.imshow(gaps, cmap="coolwarm", vmin=-lim, vmax=lim, origin="upper")
    ax2.set_xticks(range(W), [str(w) for w in range(1, W + 1)])
    ax2.set_yticks(range(H), [str(h) for h in range(1, H + 1)])
    ax2.set_xlabel("item width w")
    ax2.set_ylabel("item height h")
    ax2.set_title("empty bin: Q(skip) - max Q(place)\n(> 0: the agent skips the item)")
    for h in range(H):
        for w in range(W):
            ax2.text(w, h, f"{gaps[h, w]:+.2f}", ha="center", va="center", fontsize=7)
    fig.colorbar(im, ax=ax2)
    fig.tight_layout()
    fig.savefig(out / "skip.png", dpi=110)
    print(f"wrote {out / 'skip.png'} and {out / 'skip.json'}")


if __name__ == "__main__":
    main()
