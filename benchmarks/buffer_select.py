"""The buffer (or lookahead) agent's search on held-out sequences: mean PE of each depth / beam /
symmetry, paired against the first one named.

Usage: python benchmarks/buffer_select.py [--benchmark strip-10x10] [--seed 12345]
       [--episodes 500] [--buffer 3 | --lookahead K] [--model 10x10] [--json OUT] SPEC ...

A SPEC is ``DEPTH:BEAM``, ``DEPTH:BEAM:SYMMETRY`` or ``DEPTH:BEAM:SYMMETRY:MARGIN``
(``buffer-agent:MODEL``, or with ``--lookahead`` ``lookahead-agent:MODEL``, with those options;
MARGIN is its ``skip_margin``, default the model's),
each optionally followed by ``#KEY=VALUE`` agent options (``2:3#dead=true``), or a heuristic's
name. The sequences are the benchmark's generator drawn with ``--seed`` instead
of its own (12345 is disjoint from every named benchmark), so a choice made here is not made on
a benchmark. Runs in one process (each SPEC after the other).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
from _options import option_value  # benchmarks/, beside this script

from deeppack import benchmarks as B
from deeppack.agents.afterstate.stream import stream_agent
from deeppack.evaluate import evaluate, paired
from deeppack.fileio import check_out_file
from deeppack.policies import get


def policy(spec: str, model: str, kind: str = "buffer"):
    if ":" not in spec:
        return get(spec)
    spec, *opts = spec.split("#")
    extra = {}
    for opt in opts:
        key, eq, text = opt.partition("=")
        if not eq:
            raise ValueError(f"SPEC option {opt!r}: expected KEY=VALUE")
        extra[key] = {"true": True, "false": False}.get(text, option_value(text))
    depth, beam, *rest = spec.split(":")
    try:
        depth_beam = int(depth), int(beam)
        margin = float(rest[1]) if len(rest) > 1 else None
    except ValueError:
        raise ValueError(
            f"SPEC {spec!r}: expected DEPTH:BEAM[:SYMMETRY[:MARGIN]] or a heuristic's name"
        ) from None
    if len(rest) > 2:
        raise ValueError(f"SPEC {spec!r}: at most four fields, DEPTH:BEAM:SYMMETRY:MARGIN")
    kw = {"symmetry": rest[0]} if rest else {}
    if margin is not None:
        kw["skip_margin"] = margin
    return stream_agent(kind, model, depth=depth_beam[0], beam=depth_beam[1], **kw, **extra)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("specs", nargs="+", metavar="SPEC")
    p.add_argument("--benchmark", default="strip-10x10")
    p.add_argument("--seed", type=int, default=12345)
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--buffer", type=int, default=3)
    p.add_argument("--lookahead", type=int, default=None, help="a lookahead instead of a buffer")
    p.add_argument("--model", default="10x10")
    p.add_argument("--json", default=None, help="also write every episode's PE to this file")
    p.add_argument("--force", action="store_true", help="replace an existing --json file")
    a = p.parse_args()
    if a.benchmark not in B.BENCHMARKS or B.get(a.benchmark).make_generator is None:
        p.error(f"--benchmark must be a generated named benchmark, got {a.benchmark!r}")
    if a.episodes < 2 or not 2 <= a.buffer <= 8 or a.seed < 0:
        p.error("--episodes must be >= 2, --buffer in 2 .. 8 and --seed >= 0")
    if a.lookahead is not None and not 1 <= a.lookahead <= 8:
        p.error("--lookahead must be in 1 .. 8")
    kind, options = (
        ("buffer", {"buffer": a.buffer})
        if a.lookahead is None
        else ("lookahead", {"lookahead": a.lookahead})
    )
    try:
        if a.json:
            check_out_file(a.json, a.force, "--json")
            if not Path(a.json).resolve().parent.is_dir():
                raise ValueError(f"--json {a.json}: no such folder")
        pols = [(spec, policy(spec, a.model, kind)) for spec in a.specs]
    except ValueError as exc:
        p.error(str(exc))
    b = dataclasses.replace(B.get(a.benchmark), seed=a.seed, episodes=a.episodes)
    seqs = b.sequences()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, python "
        f"{platform.python_version()}; {a.benchmark}'s generator, seed {a.seed}, "
        f"{a.episodes} sequences, {kind} {options[kind]}, model {a.model}"
    )
    pes = {}
    for spec, pol in pols:
        t0 = time.perf_counter()
        recs = evaluate(pol, b.width, b.height, seqs, options=options)
        pes[spec] = np.array([r.pe for r in recs])
        print(f"{spec}: {100 * pes[spec].mean():.2f} % ({time.perf_counter() - t0:.0f} s)")
    first = a.specs[0]
    for spec in a.specs[1:]:
        d, ci = paired(pes[spec], pes[first])
        print(f"{spec} - {first}: {100 * d:+.2f} ± {100 * ci:.2f} pp")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({k: v.tolist() for k, v in pes.items()}, fh)


if __name__ == "__main__":
    main()
