"""Training curves of the strong models: validation PE against episodes, one line per model.

Run: ``.venv/bin/python benchmarks/strong_curves.py --out docs/strong/curves.png NAME=CSV ...``
where each CSV is a ``python -m deeppack.training.afterstate`` log (``--log``) or the ``eval.csv``
of a ``deeppack train`` run; a dashed line marks each run's round-0 value (the warm start or the
max-contact prior).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from deeppack.fileio import check_out_file, fresh_dir


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", help="NAME=PATH.csv")
    p.add_argument(
        "--out", type=Path, default=None, help="PNG (default: a fresh runs/ folder's curves.png)"
    )
    p.add_argument("--force", action="store_true", help="replace an existing --out")
    a = p.parse_args()
    if a.out is None:
        a.out = fresh_dir("strong_curves") / "curves.png"
    else:
        check_out_file(a.out, a.force)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for spec in a.runs:
        name, _, path = spec.partition("=")
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
        eps = [int(r["episodes"]) for r in rows]
        val = [100 * float(r["val_pe"]) for r in rows]
        (line,) = ax.plot(eps, val, marker=".", label=name)
        ax.axhline(val[0], color=line.get_color(), ls=":", lw=0.8)
    ax.set_xlabel("training episodes")
    ax.set_ylabel("validation mean PE (%)")
    ax.set_title("strong agent: held-out validation during training")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
