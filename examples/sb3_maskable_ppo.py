"""Train sb3-contrib's MaskablePPO on the deeppack env, then judge it with deeppack's evaluator.

Usage: python examples/sb3_maskable_ppo.py [--bin 3x3] [--steps 20000] [--cnn] [--episodes 500]

Needs ``pip install stable-baselines3 sb3-contrib`` (the ``deeppack[sb3]`` extra). The env is used
unchanged: MaskablePPO calls ``env.action_masks()``. ``--cnn`` trains ``CnnPolicy`` on
:class:`deeppack.env.ImageObservation` (0/255 pixels, cells drawn large enough for NatureCNN);
the default is ``MlpPolicy`` on the env's own 0/1 observation. The trained model becomes a
deeppack policy (``act(observation, action_mask)``), so ``deeppack.evaluate.evaluate`` plays it
through the env on a named benchmark beside max contact.
"""

from __future__ import annotations

import argparse

import numpy as np

from deeppack.benchmarks import BENCHMARKS
from deeppack.env import DeepPackEnv, ImageObservation
from deeppack.evaluate import evaluate, markdown_table, summarize
from deeppack.types import parse_size


class SB3Policy:
    """A trained MaskablePPO model in deeppack's policy protocol (deterministic actions)."""

    def __init__(self, model, name: str = "maskable-ppo", image: ImageObservation | None = None):
        self.model, self.name, self.image = model, name, image

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: the policy is stateless."""

    def act(self, observation: np.ndarray, action_mask: np.ndarray) -> int:
        obs = observation if self.image is None else self.image.observation(observation)
        action, _ = self.model.predict(
            obs, action_masks=np.asarray(action_mask, bool), deterministic=True
        )
        return int(action)


def train(width: int, height: int, steps: int, cnn: bool = False, seed: int = 0):
    """A MaskablePPO model trained for ``steps`` env steps on guillotine cuts."""
    from sb3_contrib import MaskablePPO

    env = DeepPackEnv(width, height, generator="cut", reward="area")
    if cnn:
        env = ImageObservation(env)
    policy = "CnnPolicy" if cnn else "MlpPolicy"
    model = MaskablePPO(policy, env, n_steps=256, batch_size=64, seed=seed, verbose=0)
    model.learn(total_timesteps=steps)
    return model, env if cnn else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bin", default="3x3")
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--cnn", action="store_true")
    parser.add_argument("--episodes", type=int, default=500)
    args = parser.parse_args()
    W, H = parse_size(args.bin, "--bin")
    model, image = train(W, H, args.steps, args.cnn)
    bench = BENCHMARKS.get(f"paper-{W}x{H}") or BENCHMARKS["paper-3x3"]
    seqs = bench.sequences(args.episodes)
    rows = [summarize(evaluate(SB3Policy(model, image=image), W, H, seqs))]
    rows.append(summarize(evaluate("max-contact", W, H, seqs)))
    print(markdown_table(rows, f"{bench.name}, MaskablePPO after {args.steps} steps"))


if __name__ == "__main__":
    main()
