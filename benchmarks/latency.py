"""Decision latency of the paper agent's Q-network on this CPU.

For each bin size: the time of one ``policy.act(observation, mask)`` call (median, p90, p99
over real observations from env rollouts), with the traced network (what ``deeppack.load``
returns) and the plain eager one, and the batched throughput of ``policy.act_batch`` in
decisions per second. A shipped model is used when one exists for the size, else a freshly
initialised paper-preset network (latency does not depend on the weights).

    .venv/bin/python benchmarks/latency.py [--sizes 5 10] [--decisions 2000] [--threads 1]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import torch

from deeppack.agents import load, shipped_models
from deeppack.agents.dqn.config import make_config
from deeppack.agents.dqn.network import build_network
from deeppack.agents.dqn.policy import AgentPolicy
from deeppack.env import DeepPackEnv


def observations(side: int, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` observations and masks from random feasible rollouts on the paper's items."""
    env = DeepPackEnv(side, side)
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    out, masks = [], []
    while len(out) < n:
        out.append(obs)
        masks.append(info["action_mask"])
        obs, _, done, _, info = env.step(int(rng.choice(np.flatnonzero(info["action_mask"]))))
        if done:
            obs, info = env.reset()
    return np.stack(out), np.stack(masks)


def policy_for(side: int, compiled: bool) -> tuple[AgentPolicy, str]:
    name = f"paper-{side}x{side}"
    if name in shipped_models():
        return load(name, compiled=compiled), f"shipped {name}"
    cfg = make_config("paper", side, side)
    torch.manual_seed(0)
    net = build_network(cfg.network, side, side)
    return AgentPolicy(net, side, side, compiled=compiled), "untrained paper-preset network"


def single(policy: AgentPolicy, obs: np.ndarray, masks: np.ndarray) -> np.ndarray:
    for i in range(min(100, len(obs))):  # warm-up
        policy.act(obs[i], masks[i])
    times = np.empty(len(obs))
    for i in range(len(obs)):
        t0 = time.perf_counter()
        policy.act(obs[i], masks[i])
        times[i] = time.perf_counter() - t0
    return times


def batched(policy: AgentPolicy, obs: np.ndarray, masks: np.ndarray, batch: int) -> float:
    reps = max(1, 4096 // batch)
    idx = np.arange(batch) % len(obs)
    policy.act_batch(obs[idx], masks[idx])
    t0 = time.perf_counter()
    for _ in range(reps):
        policy.act_batch(obs[idx], masks[idx])
    return reps * batch / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[5, 10])
    parser.add_argument("--decisions", type=int, default=2000)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"torch {torch.__version__}, {args.threads} thread(s), load average "
        f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )
    print(
        "| bin | network | mode | median ms | p90 ms | p99 ms | batch 64 dec/s | batch 256 dec/s |"
    )
    print("| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |")
    for side in args.sizes:
        obs, masks = observations(side, args.decisions)
        for compiled in (True, False):
            policy, what = policy_for(side, compiled)
            t = 1e3 * single(policy, obs, masks)
            b64, b256 = batched(policy, obs, masks, 64), batched(policy, obs, masks, 256)
            mode = "act, traced" if compiled else "act, eager"
            print(
                f"| {side}x{side} | {what} | {mode} | {np.median(t):.3f} | "
                f"{np.percentile(t, 90):.3f} | {np.percentile(t, 99):.3f} | "
                f"{b64:,.0f} | {b256:,.0f} |"
            )


if __name__ == "__main__":
    main()
