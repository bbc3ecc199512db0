"""Decision latency native vs ONNX (``onnx:PATH``, onnxruntime): µs per decision, one thread.

Run: ``PYTHONPATH=src .venv/bin/python benchmarks/onnx_latency.py [--decisions N]``. Each model
is exported to a temporary folder (``deeppack export MODEL --onnx``); the states are recorded
from the native agent's own benchmark episodes, then both policies act on every state, timed
alternately (native first on even states, ONNX first on odd ones) so a busy machine slows both
alike; the ratios compare the two inside this one run. Every decision is checked to be equal.
Timed is ``policy.act(observation, action_mask)`` alone.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from deeppack import benchmarks as B
from deeppack import load
from deeppack.agents.onnx_export import export_onnx
from deeppack.agents.onnx_policy import load_onnx
from deeppack.env import DeepPackEnv

MODELS = {
    "10x10": "strip-10x10",  # the strong 10x10 agent: a 5-member ensemble, top-3 candidates
    "paper-5x5": "paper-5x5",  # the paper's Double DQN
    "5x5": "paper-5x5",  # a single strong net scoring every placement
    "40x40": "strip-40x40",  # the largest strong model
}


def record(policy, bench: str, n: int) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """``(observation, mask, new_episode)`` of ``n`` states played by ``policy`` on ``bench``."""
    b = B.get(bench)
    env = DeepPackEnv(b.width, b.height, rotation=b.rotation)
    out: list[tuple[np.ndarray, np.ndarray, bool]] = []
    for i, items in enumerate(b.sequences()):
        obs, info = env.reset(seed=i, options={"items": items})
        policy.reset(seed=i)
        first, done = True, False
        while not done and len(out) < n:
            out.append((obs, info["action_mask"], first))
            first = False
            obs, _, term, trunc, info = env.step(policy.act(obs, info["action_mask"]))
            done = term or trunc
        if len(out) >= n:
            break
    return out


def time_both(native, other, states) -> tuple[np.ndarray, np.ndarray]:
    """µs per decision ``(native, other)`` on ``states``, timed alternately; asserts every
    decision is equal."""
    t_native, t_other = [], []
    for k, (obs, mask, first) in enumerate(states):
        if first:
            native.reset()
            other.reset()
        order = [(native, t_native), (other, t_other)]
        if k % 2:
            order.reverse()
        acts = {}
        for policy, times in order:
            t0 = time.perf_counter()
            acts[id(policy)] = policy.act(obs, mask)
            times.append((time.perf_counter() - t0) * 1e6)
        if acts[id(native)] != acts[id(other)]:
            raise AssertionError(f"decision {k} differs: {acts[id(native)]} vs {acts[id(other)]}")
    return np.array(t_native), np.array(t_other)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--decisions", type=int, default=2000, help="states per model")
    p.add_argument("--models", nargs="+", default=list(MODELS), choices=list(MODELS))
    a = p.parse_args()
    import onnxruntime

    try:
        import torch

        torch.set_num_threads(1)
        torch_version = torch.__version__
    except ImportError:
        torch_version = "none"
    load1 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"load average {load1:.1f} at start; python {platform.python_version()}, "
        f"numpy {np.__version__}, torch {torch_version}, onnxruntime {onnxruntime.__version__}"
    )
    print(f"{a.decisions} decisions per model, one thread each (torch, onnxruntime)")
    print()
    print("| model | benchmark | native median µs | onnx median µs | onnx / native (median) |"
          " native mean µs | onnx mean µs | onnx / native (mean) |")  # fmt: skip
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    with tempfile.TemporaryDirectory() as tmp:
        for name in a.models:
            bench = MODELS[name]
            native = load(name)
            other = load_onnx(export_onnx(name, Path(tmp) / f"{name}.onnx"))
            states = record(native, bench, a.decisions)
            time_both(native, other, states[:100])  # warm-up
            tn, to = time_both(native, other, states)
            mn, mo = np.median(tn), np.median(to)
            print(
                f"| {name} | {bench} | {mn:.0f} | {mo:.0f} | {mo / mn:.2f} | "
                f"{tn.mean():.0f} | {to.mean():.0f} | {to.mean() / tn.mean():.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
