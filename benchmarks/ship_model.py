"""Measure a trained run's model on the paper's benchmarks and ship it in ``deeppack/models/``.

    .venv/bin/python benchmarks/ship_model.py --run RUN_DIR --name paper-5x5 [--episodes N]

Evaluates the run's final model (``RUN_DIR/model.json``) and the max-contact baseline on the
same sequences of ``paper-WxH`` (guillotine cuts, Table II), ``paper-unit-WxH`` and
``paper-squares-WxH``, prints a Markdown table, and writes ``src/deeppack/models/NAME.json`` /
``NAME.safetensors`` with the config, the training figures (steps, seconds, validation curve)
and the measured benchmark figures.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
from pathlib import Path

import torch

from deeppack import benchmarks
from deeppack.agents import load
from deeppack.agents.dqn import checkpoint as ckpt
from deeppack.evaluate import evaluate, markdown_table, summarize

MODELS = Path(__file__).resolve().parents[1] / "src" / "deeppack" / "models"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, required=True)
    parser.add_argument("--name", required=True)
    parser.add_argument("--episodes", type=int, default=None, help="first N of each benchmark")
    args = parser.parse_args()
    torch.set_num_threads(1)
    meta = json.loads((args.run / "model.json").read_text())
    run_meta = json.loads((args.run / "checkpoint.json").read_text())
    W, H = meta["bin"]
    policy = load(args.run / "model.json")
    figures: dict[str, dict] = {}
    tables = []
    for bench_name in (f"paper-{W}x{H}", f"paper-unit-{W}x{H}", f"paper-squares-{W}x{H}"):
        if bench_name not in benchmarks.BENCHMARKS:
            continue
        bench = benchmarks.get(bench_name)
        seqs = bench.sequences(args.episodes)
        agent = summarize(evaluate(policy, W, H, seqs, desc=f"agent:{args.name}"))
        base = summarize(evaluate("max-contact", W, H, seqs))
        figures[bench_name] = {
            "episodes": len(seqs),
            "mean_pe": agent.mean_pe,
            "ci95": agent.ci95,
            "perfect": agent.perfect,
            "mean_invalid": agent.mean_invalid,
            "us_per_decision": agent.us_per_decision,
            "paper_pe": bench.paper_pe,
            "max_contact_pe": base.mean_pe,
        }
        tables.append(markdown_table([agent, base], f"{bench_name}, {len(seqs)} episodes"))
    out = {k: v for k, v in meta.items() if k not in ("format", "version", "weights")}
    out["name"] = args.name
    out["training"] = {
        "steps": run_meta["step"],
        "updates": run_meta["updates"],
        "episodes": run_meta["episodes"],
        "seconds": round(run_meta["seconds"], 1),
        "validation": run_meta["evals"],
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        "command": (
            f"deeppack train --bin {W}x{H} --generator {meta['config']['env']['generator']} "
            f"--preset {meta['config']['preset']} --seed {meta['config']['schedule']['seed']}"
        ),
    }
    out["figures"] = figures
    weights = ckpt.read_tensors(args.run / meta["weights"])
    ckpt.save_model(MODELS / args.name, weights, out)
    print("\n\n".join(tables))
    print(f"\nwrote {MODELS / args.name}.json and .safetensors")


if __name__ == "__main__":
    main()
