"""The paper's Fig. 5 redrawn with ``--preset deeppack``: loss (top) and training PE (bottom)
against iterations, for unit items (4x4, 5x5) and rectangular items (3x3, 4x4, 5x5).

Usage: python benchmarks/fig5.py [--steps 40000] [--out docs/training/fig5.png] [--force]

The paper's Fig. 5 plots loss and efficiency against training "iterations", one unit of x
being 20000 iterations; its text calls one iteration the packing of one item sequence (an
episode: "an iteration will stop when each item in the sequence is considered"), so x here is
training episodes / 20000. Unit-item panels: fresh runs of ``deeppack train --preset deeppack
--generator unit`` (``--steps`` decisions each, seed 1). Rectangular panels: the logs of the
shipped ``agent:paper-WxH`` runs in ``docs/training/deeppack-WxH`` (trained on cuts and square
tilings, one of the preset's deviations; the paper trains on random items). Training PE is the
mean of the last 100 training episodes, with exploration on.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import tempfile
import time
from pathlib import Path

from deeppack.cli import main as cli
from deeppack.fileio import check_out_file

ROOT = Path(__file__).resolve().parent.parent


def read(path: Path) -> list[dict]:
    rows = list(csv.DictReader(path.open()))
    return [
        {"episodes": int(r["episodes"]), "loss": float(r["loss"]), "pe": float(r["recent_pe"])}
        for r in rows
        if r["loss"] not in ("", "nan")
    ]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=40_000)
    p.add_argument("--out", type=Path, default=Path("runs/fig5.png"))
    p.add_argument("--force", action="store_true")
    a = p.parse_args()
    check_out_file(a.out, a.force)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    panels: list[tuple[str, list[dict]]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for side in (4, 5):
            run = Path(tmp) / f"unit-{side}"
            t0 = time.perf_counter()
            argv = ["train", "--preset", "deeppack", "--bin", f"{side}x{side}"]
            argv += ["--generator", "unit", "--steps", str(a.steps), "--seed", "1"]
            rc = cli([*argv, "--out", str(run), "--no-progress"])
            if rc:
                raise SystemExit(rc)
            rows = read(run / "metrics.csv")
            print(
                f"unit {side}x{side}: {a.steps} steps in {time.perf_counter() - t0:.0f} s, "
                f"{rows[-1]['episodes']} episodes, last training PE {rows[-1]['pe']:.3f}"
            )
            panels.append((f"(a{side - 3}) unit items, {side}x{side}", rows))
    for side in (3, 4, 5):
        rows = read(ROOT / "docs" / "training" / f"deeppack-{side}x{side}" / "metrics.csv")
        panels.append((f"(c{side - 2}) rectangular items, {side}x{side}", rows))
        print(
            f"rectangular {side}x{side} (shipped run): {rows[-1]['episodes']} episodes, last "
            f"training PE {rows[-1]['pe']:.3f}"
        )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(panels), figsize=(3.2 * len(panels), 5), squeeze=False)
    for k, (title, rows) in enumerate(panels):
        x = [r["episodes"] / 20000 for r in rows]
        axes[0, k].plot(x, [r["loss"] for r in rows], lw=1)
        axes[0, k].set_title(title, fontsize=9)
        axes[1, k].plot(x, [r["pe"] for r in rows], lw=1, color="tab:green")
        axes[1, k].set_ylim(0, 1.02)
        axes[1, k].set_xlabel("iterations (episodes) / 20000")
    axes[0, 0].set_ylabel("loss")
    axes[1, 0].set_ylabel("efficiency (training)")
    fig.suptitle("Fig. 5 redrawn: --preset deeppack", fontsize=10)
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=100)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
