"""The stream options measured: PE against k for a lookahead (k = 0..5) and a buffer (k = 1..5)
on strip-10x10, strip-20x20 and random-5x5, the strong agent against the best heuristic at each
k (paired over the same sequences, 95 % CI); and the multi-bin tables (bins used against the
lower bound ceil(total area / bin area)) at m = 1, 2, 4 open bins.

Usage: python benchmarks/stream_curves.py [--out docs/stream] [--workers 2] [--scale 1.0]
[--family NAME ...] [--episodes N] [--no-bins | --no-curves]
(``--scale`` multiplies every episode count; the defaults finish in about 15 minutes on two
shared cores; ``--family`` keeps only the named families of the curves, ``--episodes`` plays N
sequences of each instead of its default, ``--no-bins`` leaves out the multi-bin tables and
``--no-curves`` everything else).
Writes ``OUT/lookahead.png``, ``OUT/buffer.png``, ``OUT/results.md`` (the tables the README
quotes) and ``OUT/records.csv``; refuses a non-empty OUT without ``--force``.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import sys
import time
from pathlib import Path

from deeppack import benchmarks
from deeppack.evaluate import Job, evaluate_many, paired, summarize, summarize_bins
from deeppack.fileio import check_out_dir
from deeppack.plots import pe_vs_k

FAMILIES = {
    "strip-10x10": ("10x10", 150),
    "strip-20x20": ("20x20", 60),
    "random-5x5": ("random-5x5", 300),
}
"""benchmark -> (shipped strong model, episodes)."""
LOOKAHEAD = {
    "ks": range(0, 6),
    "heuristics": ["lookahead-max-contact", "lookahead-maxrects-bssf", "lookahead-columns"],
}
BUFFER = {
    "ks": range(1, 6),
    "heuristics": ["buffer-largest-area", "buffer-bssf", "buffer-max-contact", "buffer-columns"],
}
MULTIBIN = {
    "bins-strip-10x10": "10x10",
    "bins-strip-20x20": "20x20",
    "bins-cut-10x10": "10x10",
    "bins-random-5x5": "random-5x5",
    "bins-random-10x10": "10x10",
}
BIN_HEURISTICS = ["bins-next-fit", "bins-first-fit", "bins-best-fit", "bins-max-contact"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("docs/stream"))
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--scale", type=float, default=1.0)
    p.add_argument("--bins-streams", type=int, default=12)
    p.add_argument("--family", action="append", choices=sorted(FAMILIES), default=None)
    p.add_argument("--episodes", type=int, default=None)
    p.add_argument("--no-bins", action="store_true")
    p.add_argument("--no-curves", action="store_true", help="only the multi-bin tables")
    p.add_argument("--force", action="store_true")
    a = p.parse_args()
    if a.episodes is not None and a.episodes < 2:
        p.error(f"--episodes must be at least 2, got {a.episodes}")
    if a.no_bins and a.no_curves:
        p.error("--no-bins with --no-curves leaves nothing to measure")
    families = {} if a.no_curves else {f: FAMILIES[f] for f in a.family or FAMILIES}
    multibin = {} if a.no_bins else MULTIBIN
    check_out_dir(a.out, a.force)
    t0 = time.time()
    jobs, seqs = [], {}
    for bench, (model, n) in families.items():
        b = benchmarks.get(bench)
        seqs[bench] = b.sequences(a.episodes or max(2, int(n * a.scale)))
        for opt, spec in (("lookahead", LOOKAHEAD), ("buffer", BUFFER)):
            for k in spec["ks"]:
                options = (
                    {opt: k} if (opt == "lookahead" and k) or (opt == "buffer" and k > 1) else None
                )
                for pol in [f"{opt}-agent:{model}", *spec["heuristics"]]:
                    jobs.append(
                        Job(
                            (bench, opt, k, pol),
                            pol,
                            b.width,
                            b.height,
                            seqs[bench],
                            options=options,
                        )
                    )
    for bench, model in multibin.items():
        b = benchmarks.get(bench)
        seqs[bench] = b.sequences(max(2, int(a.bins_streams * a.scale)))
        for m in (1, 2, 4):
            for pol in [f"bins-agent:{model}", *BIN_HEURISTICS]:
                jobs.append(
                    Job(
                        (bench, "bins", m, pol),
                        pol,
                        b.width,
                        b.height,
                        seqs[bench],
                        options={"bins": m},
                    )
                )
    res = evaluate_many(jobs, workers=a.workers, progress=sys.stderr.isatty())
    a.out.mkdir(parents=True, exist_ok=True)
    lines = [
        f"Measured by `python {' '.join(sys.argv)}` on {platform.machine()}, "
        f"{os.cpu_count()} cores, "
        f"{a.workers} workers, {time.time() - t0:.0f} s.",
        "",
    ]
    for opt, spec in (("lookahead", LOOKAHEAD), ("buffer", BUFFER)) if families else ():
        curves: dict = {}
        lines += [
            f"### {opt}: PE against k",
            "",
            "| family | k | agent PE | best heuristic | its PE "
            "| agent - heuristic (pp, 95 % CI) | met |",
            "| --- | ---: | ---: | --- | ---: | ---: | --- |",
        ]
        for bench, (model, _) in families.items():
            agent = f"{opt}-agent:{model}"
            lines_for = {"agent": [], "best heuristic": []}
            for k in spec["ks"]:
                sums = {
                    pol: summarize(res[(bench, opt, k, pol)])
                    for pol in [agent, *spec["heuristics"]]
                }
                best = max(spec["heuristics"], key=lambda h: sums[h].mean_pe)
                d, ci = paired(
                    [r.pe for r in res[(bench, opt, k, agent)]],
                    [r.pe for r in res[(bench, opt, k, best)]],
                )
                met = "yes" if d - ci > 0 else "no"
                lines.append(
                    f"| {bench} | {k} | {100 * sums[agent].mean_pe:.2f} % | {best} "
                    f"| {100 * sums[best].mean_pe:.2f} % "
                    f"| {100 * d:+.2f} ± {100 * ci:.2f} | {met} |"
                )
                lines_for["agent"].append((k, sums[agent].mean_pe, sums[agent].ci95))
                lines_for["best heuristic"].append((k, sums[best].mean_pe, sums[best].ci95))
            curves[f"{bench} ({len(seqs[bench])} episodes)"] = lines_for
        pe_vs_k(a.out / f"{opt}.png", curves, f"PE against {opt} k: strong agent vs best heuristic")
        lines.append("")
    if multibin:
        lines += [
            "### several open bins: bins used",
            "",
            "| benchmark | m | agent bins | agent / bound | best heuristic | its bins "
            "| its / bound | agent - heuristic (bins, 95 % CI) | agent fewer |",
            "| --- | ---: | ---: | ---: | --- | ---: | ---: | ---: | --- |",
        ]
    for bench, model in multibin.items():
        agent = f"bins-agent:{model}"
        for m in (1, 2, 4):
            sums = {
                pol: summarize_bins(res[(bench, "bins", m, pol)])
                for pol in [agent, *BIN_HEURISTICS]
            }
            best = min(BIN_HEURISTICS, key=lambda h: sums[h].mean_bins)
            d, ci = paired(
                [r.bins_used for r in res[(bench, "bins", m, agent)]],
                [r.bins_used for r in res[(bench, "bins", m, best)]],
            )
            s, h = sums[agent], sums[best]
            lines.append(
                f"| {bench} | {m} | {s.mean_bins:.2f} | {s.ratio:.4f} | {best} | {h.mean_bins:.2f} "
                f"| {h.ratio:.4f} | {d:+.2f} ± {ci:.2f} | {'yes' if d + ci < 0 else 'no'} |"
            )
    lines.append("")
    text = "\n".join(lines)
    (a.out / "results.md").write_text(text + "\n")
    with (a.out / "records.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            ["benchmark", "option", "k", "policy", "episode", "pe", "bins_used", "lower_bound"]
        )
        for (bench, opt, k, pol), recs in res.items():
            for r in recs:
                w.writerow([bench, opt, k, pol, r.episode, r.pe, r.bins_used, r.lower_bound])
    print(text)


if __name__ == "__main__":
    main()
