"""Compare two ``reproduce.json`` files figure by figure (a refactor must change none).

Usage: python benchmarks/compare_reproduce.py BEFORE.json AFTER.json

Prints how many (benchmark, policy) summaries each holds and every one whose statistics differ
(mean PE, CI, share perfect, placed / skipped / invalid per episode, gap to the optimum; the
time per decision is left out, it is a measurement of the machine). Benchmarks read from a file
are matched by file name, so runs with the files in different folders compare; the published
strip-cut files read with ``--pat DIR`` (``strip-10x10.jsonl``, ...) match the shipped benchmarks
``pat-10x10``, ... (whose optimum is 1.0 by construction, so their ``gap`` is now filled in).
"""

from __future__ import annotations

import argparse
import json
import os
import re
from pathlib import Path

STATS = ("mean_pe", "ci95", "perfect", "mean_invalid", "mean_placed", "mean_skipped", "gap")


def figures(path: str) -> dict[tuple[str, str], tuple]:
    """``{(benchmark, policy): statistics}`` of one report."""
    data = json.loads(Path(path).read_text())
    out = {}
    for bench, entry in data["benchmarks"].items():
        for policy, s in entry["summaries"].items():
            out[(_name(bench), policy)] = tuple(s.get(k) for k in STATS)
    return out


def _name(bench: str) -> str:
    """A benchmark's name for matching: a file's base name, a published file as ``pat-WxH``."""
    base = os.path.basename(bench)
    m = re.fullmatch(r"strip-(\d+x\d+)\.jsonl", base)
    return f"pat-{m[1]}" if m and bench.startswith("file:") else base


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before")
    parser.add_argument("after")
    args = parser.parse_args()
    a, b = figures(args.before), figures(args.after)
    keys = sorted(set(a) | set(b))
    diff = [k for k in keys if a.get(k) != b.get(k)]
    print(f"{len(a)} summaries before, {len(b)} after; {len(diff)} differ ({', '.join(STATS)})")
    for k in diff:
        print(f"  {k[0]} / {k[1]}: {a.get(k)} -> {b.get(k)}")


if __name__ == "__main__":
    main()
