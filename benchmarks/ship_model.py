"""Measure a trained run's model on the paper's benchmarks and ship it in ``deeppack/models/``.

    .venv/bin/python benchmarks/ship_model.py --run RUN_DIR --name paper-5x5 [--episodes N]
        [--measure-only]

Evaluates the run's final model (``RUN_DIR/model.json``) and the max-contact baseline on the
same sequences of ``paper-WxH`` (guillotine cuts, Table II), ``paper-unit-WxH`` and
``paper-squares-WxH``, prints a Markdown table with the paired per-episode difference to
max-contact (mean and 95 % CI), and (unless ``--measure-only``) writes
``src/deeppack/models/NAME.json`` / ``NAME.safetensors`` with the config, the training figures
(steps, seconds, validation curve) and the measured benchmark figures.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
from pathlib import Path

import numpy as np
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
    parser.add_argument(
        "--measure-only", action="store_true", help="print the tables, write nothing"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    meta = json.loads((args.run / "model.json").read_text())
    # dqn_vec (--preset deeppack) keeps its training figures in model.json, the per-env trainer
    # (--preset paper) in checkpoint.json; both write a checkpoint.json
    vectorised = meta.get("training", {}).get("trainer") == "deeppack.training.dqn_vec"
    run_meta = meta if vectorised else json.loads((args.run / "checkpoint.json").read_text())
    W, H = meta["bin"]
    policy = load(args.run / "model.json")
    figures: dict[str, dict] = {}
    tables = []
    for bench_name in (f"paper-{W}x{H}", f"paper-unit-{W}x{H}", f"paper-squares-{W}x{H}"):
        if bench_name not in benchmarks.BENCHMARKS:
            continue
        bench = benchmarks.get(bench_name)
        seqs = bench.sequences(args.episodes)
        agent_recs = evaluate(policy, W, H, seqs, desc=f"agent:{args.name}")
        base_recs = evaluate("max-contact", W, H, seqs)
        agent, base = summarize(agent_recs), summarize(base_recs)
        diff = np.array([a.pe - b.pe for a, b in zip(agent_recs, base_recs, strict=True)])
        paired = {
            "mean": float(diff.mean()),
            "ci95": float(1.96 * diff.std(ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else 0.0,
            "agent_better": int((diff > 1e-9).sum()),
            "agent_worse": int((diff < -1e-9).sum()),
        }
        figures[bench_name] = {
            "episodes": len(seqs),
            "mean_pe": agent.mean_pe,
            "ci95": agent.ci95,
            "perfect": agent.perfect,
            "mean_invalid": agent.mean_invalid,
            "us_per_decision": agent.us_per_decision,
            "paper_pe": bench.paper_pe,
            "max_contact_pe": base.mean_pe,
            "max_contact_ci95": base.ci95,
            "paired_minus_max_contact": paired,
        }
        tables.append(markdown_table([agent, base], f"{bench_name}, {len(seqs)} episodes"))
        tables[-1] += (
            f"\npaired agent - max-contact: {100 * paired['mean']:+.2f} points "
            f"± {100 * paired['ci95']:.2f} (95 % CI; agent better on {paired['agent_better']}, "
            f"worse on {paired['agent_worse']} of {len(seqs)})"
        )
    out = {k: v for k, v in meta.items() if k not in ("format", "version", "weights")}
    out["name"] = args.name
    if vectorised:
        out["training"] = {
            **meta["training"],
            "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        }
    else:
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
    print("\n\n".join(tables))
    if args.measure_only:
        return
    weights = ckpt.read_tensors(args.run / meta["weights"])  # dqn_vec: the best validated
    ckpt.save_model(MODELS / args.name, weights, out)
    print(f"\nwrote {MODELS / args.name}.json and .safetensors")


if __name__ == "__main__":
    main()
