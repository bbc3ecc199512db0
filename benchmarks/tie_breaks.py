"""How much tie-breaking moves the classic baselines: rectpack's rules against Jylanki's.

Usage: python benchmarks/tie_breaks.py [--pat DIR]

The shipped ``guillotine-bssf-sas`` and ``maxrects-bssf`` follow ``rectpack`` 0.2.2 exactly (the
tests pin it); ``maxrects-cp`` follows Jylanki's C++ (``rectpack`` has none). Issue 3's
calibration figures and the published MaxRects-BSSF figures of the PaT strip-cut data were
measured with other implementations, so this script measures the variants that differ only in
tie-breaking, on the same sequences, beside the shipped rules:

- Guillotine BSSF-SAS cutting a *square* section horizontally, as Jylanki's ``sw <= sh`` does
  (``rectpack``: ``sw < sh``, vertical);
- MaxRects-CP with ``rectpack``'s free-list order instead of Jylanki's;
- MaxRects-BSSF with Jylanki's ties: the long leftover side, then his free-list order;
- MaxRects-BSSF on the PaT files with every item transposed (``(w, h) -> (h, w)``), in case
  that project reads the first dimension as the other axis.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from deeppack import benchmarks
from deeppack.evaluate import evaluate, summarize
from deeppack.policies import get
from deeppack.policies.guillotine import GuillotineBssfSas
from deeppack.policies.maxrects import MaxRectsBSSF, MaxRectsCP, Rect


class GuillotineSquareHorizontal(GuillotineBssfSas):
    """``guillotine-bssf-sas`` but a square section is cut horizontally (Jylanki's SAS)."""

    name = "guillotine-bssf-sas, square cut horizontal"

    def _commit(self, row: int, col: int, w: int, h: int) -> None:
        x, y, sw, sh = self._sections[self._chosen]
        if sw == sh:  # horizontal cut: the far-row section keeps the full width
            self._sections.pop(self._chosen)
            if h < sh:
                self._add([x, y + h, sw, sh - h])
            if w < sw:
                self._add([x + w, y, sw - w, h])
        else:
            super()._commit(row, col, w, h)


class MaxRectsCPRectpackOrder(MaxRectsCP):
    """``maxrects-cp`` with ``rectpack``'s free-list order."""

    name = "maxrects-cp, rectpack order"
    order = "rectpack"


class MaxRectsBSSFJylanki(MaxRectsBSSF):
    """``maxrects-bssf`` with Jylanki's ties: long leftover side, then his list order."""

    name = "maxrects-bssf, Jylanki ties"
    order = "jylanki"

    def _pick(self, fits: list[Rect], free, w: int, h: int) -> int:
        keys = [(min(rw - w, rh - h), max(rw - w, rh - h)) for _, _, rw, rh in fits]
        return keys.index(min(keys))


def mean_pe(policy, bench: benchmarks.Benchmark, seqs) -> float:
    return 100 * summarize(evaluate(policy, bench.width, bench.height, seqs)).mean_pe


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    default_pat = Path(__file__).resolve().parents[1] / ".." / "shared" / "benchmarks" / "pat"
    parser.add_argument("--pat", type=Path, default=default_pat, help="PaT strip-cut files")
    args = parser.parse_args()

    print("| benchmark | rule | mean PE |")
    print("| --- | --- | ---: |")
    for name in ("paper-3x3", "paper-4x4", "paper-5x5"):
        b = benchmarks.get(name)
        seqs = b.sequences()
        for policy in (
            get("guillotine-bssf-sas"),
            GuillotineSquareHorizontal(),
            get("maxrects-cp"),
            MaxRectsCPRectpackOrder(),
            get("maxrects-bssf"),
            MaxRectsBSSFJylanki(),
        ):
            print(f"| {name} | {policy.name} | {mean_pe(policy, b, seqs):.2f} % |", flush=True)
    published = {10: 89.3, 20: 88.6, 40: 89.1}
    for side, fig in published.items():
        path = args.pat / f"strip-{side}x{side}.jsonl"
        if not path.exists():
            print(f"| pat {side}x{side} | (no file at {path}) | |")
            continue
        b = benchmarks.get(f"file:{path}")
        seqs = b.sequences()
        transposed = [[(h, w) for w, h in s] for s in seqs]
        label = f"pat {side}x{side} (published MaxRects-BSSF {fig} %)"
        for policy, s, note in (
            (get("maxrects-bssf"), seqs, ""),
            (MaxRectsBSSFJylanki(), seqs, ""),
            (get("maxrects-bssf"), transposed, ", items transposed"),
            (MaxRectsBSSFJylanki(), transposed, ", items transposed"),
        ):
            print(f"| {label} | {policy.name}{note} | {mean_pe(policy, b, s):.2f} % |", flush=True)


if __name__ == "__main__":
    main()
