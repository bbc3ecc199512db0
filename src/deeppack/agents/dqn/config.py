"""Training configuration: one typed dataclass per concern, and presets as named sets of values.

Every field has a docstring and every field is read by the trainer
(:mod:`deeppack.training.dqn`), the network builder (:mod:`deeppack.agents.dqn.network`) or the
Double-DQN update (:mod:`deeppack.agents.dqn.update`). The full :class:`TrainConfig` is saved,
as JSON, next to every checkpoint, so a checkpoint says exactly how it was made.

Variants of the learner are values here, never code paths elsewhere: action masking when acting
(:attr:`ExplorationConfig.mask_actions`) and in the target's argmax (:attr:`DQNConfig.mask_target`),
the network (:attr:`NetworkConfig.arch`, a key of :data:`deeppack.agents.dqn.network.NETWORKS`),
its input channels (:attr:`NetworkConfig.channels`, keys of
:data:`deeppack.agents.dqn.network.CHANNELS`), n-step returns (:attr:`DQNConfig.n_step`) and
vectorised acting (:attr:`EnvConfig.num_envs`).

A preset is a function of the bin size returning a :class:`TrainConfig`; :data:`PRESETS` maps
names to them (``deeppack train --preset NAME``; the CLI's own default, ``strong``, is
:data:`deeppack.commands.train.CLI_DEFAULT_PRESET`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from typing import Any

from ...paper import TABLE2_CUT_PE


def _check_ranges(obj: object, **rules: tuple[float, float]) -> None:
    """Raise a one-line ``ValueError`` naming the field when a number is out of its range
    ``[lo, hi]`` (or not finite): a config that nothing could train is refused when it is made."""
    for name, (lo, hi) in rules.items():
        v = getattr(obj, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"{type(obj).__name__}.{name} must be a finite number, got {v!r}")
        if not lo <= v <= hi:
            raise ValueError(f"{type(obj).__name__}.{name} must be in [{lo}, {hi}], got {v!r}")


@dataclass
class EnvConfig:
    """The environment the agent is trained on."""

    width: int = 5
    """Bin width W in cells."""
    height: int = 5
    """Bin height H in cells."""
    generator: str = "paper-random"
    """Training item distribution, a name for :func:`deeppack.generators.make_generator`."""
    reward: str = "deeppack"
    """Reward name for :func:`deeppack.rewards.make_reward` (the paper's: ``"deeppack"``)."""
    num_envs: int = 1
    """Environments stepped side by side; one batched forward pass chooses all their actions."""
    rotation: bool = False
    """Allow 90° turns (``DeepPackEnv(rotation=True)``): the Q-network has ``2*W*H + 1`` outputs,
    ``a = o*W*H + r*W + c`` (:class:`~deeppack.types.ActionCodec` with ``rotation=True``)."""

    def __post_init__(self) -> None:
        _check_ranges(self, width=(1, 1024), height=(1, 1024), num_envs=(1, 4096))
        if not isinstance(self.rotation, bool):
            raise ValueError(f"EnvConfig.rotation must be true or false, got {self.rotation!r}")


@dataclass
class NetworkConfig:
    """The Q-network: a ``(B, 2, H, W)`` uint8 observation batch -> ``(B, W*H + 1)`` Q-values."""

    arch: str = "paper"
    """Network family, a key of :data:`deeppack.agents.dqn.network.NETWORKS`."""
    channels: tuple[str, ...] = ("bin", "item")
    """Input channels computed from the observation, keys of
    :data:`deeppack.agents.dqn.network.CHANNELS` (``"bin"``: 1 = free; ``"item"``: 0 on the
    item)."""
    layout: str = "side_by_side"
    """``"side_by_side"``: the channels concatenated along the width into one ``(H, C*W)`` image,
    as in the paper's Fig. 1; ``"stacked"``: a ``(C, H, W)`` multi-channel image."""
    upscale: int = 4
    """Nearest-neighbour upscaling factor of the input image, each cell becoming an
    ``upscale x upscale`` block (the paper resizes its camera grid; without it, three poolings
    leave a 5 x 5 bin almost nothing). 1 = no resizing."""
    hidden: int = 64
    """Width of the fully connected hidden layer (the paper's fc1: 64)."""
    conv5_channels: int = 1
    """Filters of conv5, the last convolution (the paper's: 1). After three poolings a 3 x 3 or
    4 x 4 bin's map is 1 x 1 and a 5 x 5 bin's 1 x 2, so one filter hands fc1 one or two numbers;
    ``--preset deeppack`` widens this layer alone."""

    def __post_init__(self) -> None:
        _check_ranges(self, upscale=(1, 16), hidden=(1, 65536), conv5_channels=(1, 4096))


@dataclass
class DQNConfig:
    """The Double-DQN update."""

    gamma: float = 0.95
    """Discount factor (paper: 0.95)."""
    n_step: int = 1
    """Steps of reward summed before bootstrapping (1 = the paper's one-step target)."""
    double: bool = True
    """Double DQN: the online net picks the next action, the target net values it. ``False``
    gives the plain DQN target (max of the target net)."""
    mask_target: bool = False
    """Restrict the next-state argmax to feasible actions (the next state's action mask)."""
    batch_size: int = 64
    """Transitions per gradient step."""
    train_frequency: int = 1
    """Environment steps (summed over all envs) between gradient steps."""
    learning_starts: int = 1000
    """Environment steps of pure exploration before the first gradient step."""
    target_update_interval: int = 500
    """Environment steps between target-network updates."""
    tau: float = 1.0
    """Target update rate: 1.0 copies the online net; smaller values are Polyak averaging."""
    huber_delta: float = 1.0
    """Huber (smooth L1) loss threshold."""
    max_grad_norm: float = 10.0
    """Gradient-norm clipping threshold."""

    def __post_init__(self) -> None:
        _check_ranges(
            self,
            gamma=(0.0, 1.0),
            n_step=(1, 1000),
            batch_size=(1, 1 << 20),
            train_frequency=(1, 1 << 30),
            learning_starts=(0, 1 << 40),
            target_update_interval=(1, 1 << 40),
            tau=(1e-9, 1.0),
            huber_delta=(1e-9, 1e9),
            max_grad_norm=(1e-9, 1e9),
        )


@dataclass
class OptimConfig:
    """Adam and its learning-rate schedule (linear decay from ``lr`` to ``lr_end``)."""

    lr: float = 1e-3
    """Initial learning rate."""
    lr_end: float = 1e-4
    """Learning rate at the last training step (linear decay in between)."""
    adam_eps: float = 1e-8
    """Adam's epsilon."""

    def __post_init__(self) -> None:
        _check_ranges(self, lr=(1e-12, 10.0), lr_end=(0.0, 10.0), adam_eps=(1e-20, 1.0))


@dataclass
class ReplayConfig:
    """Experience replay."""

    capacity: int = 20000
    """Transitions kept (paper: 20000); the oldest are overwritten first."""

    def __post_init__(self) -> None:
        _check_ranges(self, capacity=(1, 1 << 26))


@dataclass
class ExplorationConfig:
    """Epsilon-greedy exploration, epsilon decaying linearly."""

    eps_start: float = 1.0
    """Epsilon at step 0."""
    eps_end: float = 0.0
    """Epsilon at the end of the decay and after it (paper: 1 -> 0)."""
    fraction: float = 0.9
    """Share of the total steps over which epsilon decays from ``eps_start`` to ``eps_end``."""
    mask_actions: bool = False
    """Act only on feasible actions (random draws among them, argmax over them); the paper's
    agent is unmasked and learns feasibility from the -5 penalty."""
    skip_only_when_stuck: bool = False
    """With ``mask_actions``: skip is allowed only when no placement is feasible (the problem
    statement's "discarded when it cannot be placed"), in acting, in the masked target's argmax
    and in the greedy policy. Read by the vectorised trainer (:mod:`deeppack.training.dqn_vec`)
    and the policy; the per-env trainer refuses it."""

    def __post_init__(self) -> None:
        _check_ranges(self, eps_start=(0.0, 1.0), eps_end=(0.0, 1.0), fraction=(0.0, 1.0))


@dataclass
class ScheduleConfig:
    """How long to train and when to validate, log and checkpoint."""

    total_steps: int = 100_000
    """Environment steps to train for (summed over all envs)."""
    seed: int = 0
    """Seeds the network initialisation, the item sequences, exploration and replay sampling."""
    eval_interval: int = 5000
    """Environment steps between validations (0 = only at the end)."""
    eval_benchmark: str = ""
    """Validation benchmark name (held out: the training generator draws its own sequences);
    empty: ``eval_episodes`` sequences of the training generator drawn with a fixed seed of
    their own (``10**6 + seed``)."""
    eval_episodes: int = 200
    """Episodes of the validation benchmark used (its first N)."""
    eval_generator: str = ""
    """With no ``eval_benchmark``: the generator the validation sequences are drawn from (seed
    ``10**6 + seed``); empty: the training generator."""
    checkpoint_interval: int = 10000
    """Environment steps between checkpoints (a final one is always written)."""
    log_interval: int = 500
    """Environment steps between rows of the metrics CSV."""
    recent_episodes: int = 100
    """Finished training episodes averaged for the "recent PE" figure."""

    def __post_init__(self) -> None:
        _check_ranges(
            self,
            total_steps=(1, 1 << 40),
            eval_interval=(0, 1 << 40),
            eval_episodes=(1, 1 << 20),
            checkpoint_interval=(0, 1 << 40),
            log_interval=(1, 1 << 40),
            recent_episodes=(1, 1 << 20),
        )


@dataclass
class TrainConfig:
    """Everything that defines a training run."""

    preset: str = "paper"
    """Name of the preset these values came from (informational)."""
    env: EnvConfig = field(default_factory=EnvConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    dqn: DQNConfig = field(default_factory=DQNConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (tuples become lists)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """The inverse of :meth:`to_dict`; unknown keys raise ``ValueError`` naming them."""
        return _from_dict(cls, data)

    def replace(self, **sections: dict[str, Any]) -> TrainConfig:
        """A copy with some fields changed: ``cfg.replace(schedule={"total_steps": 500})``."""
        out = TrainConfig.from_dict(self.to_dict())
        for name, values in sections.items():
            if not hasattr(out, name) or name == "preset":
                raise ValueError(f"unknown config section {name!r}")
            setattr(out, name, dataclasses.replace(getattr(out, name), **values))
        return out


def _from_dict(cls: type, data: dict[str, Any]) -> Any:
    known = {f.name: f for f in fields(cls)}
    unknown = set(data) - set(known)
    if unknown:
        raise ValueError(f"unknown {cls.__name__} fields: {', '.join(sorted(unknown))}")
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        default = getattr(cls(), name)
        if dataclasses.is_dataclass(default):
            kwargs[name] = _from_dict(type(default), value)
        elif isinstance(default, tuple):
            kwargs[name] = tuple(value)
        else:
            kwargs[name] = value
    return cls(**kwargs)


# ---------------------------------------------------------------------------------------- presets


def paper(width: int, height: int) -> TrainConfig:
    """The paper's agent (section III.B and IV): Fig. 4 network on the side-by-side image,
    Double DQN, replay 20000, gamma 0.95, Adam with a learning rate decaying from 10e-4 (= 1e-3),
    epsilon linear 1 -> 0, K = 2 (the env's reward), no action mask.

    Values the paper does not give are ours: the input resized (nearest neighbour) to at least
    15 rows, ``upscale = ceil(15 / H)`` (a 5 x 5 bin's 5 x 10 image becomes 15 x 30), so three
    poolings leave a 2 x 4 map (8 features into fc1) on 3 x 3, 4 x 4 and 5 x 5 bins; batch 32,
    one gradient step per 2 env steps, 8 envs acting in one batch, target copied every 2000 env
    steps. ``total_steps`` is sized so one run takes about 15 minutes on one
    shared CPU core of the development machine, far below the paper's 300k-350k iterations.
    """
    bench = f"paper-{width}x{height}"  # the Table II protocol, where the paper has one
    steps = {3: 20_000, 4: 25_000, 5: 30_000}.get(max(width, height), 30_000)
    return TrainConfig(
        preset="paper",
        env=EnvConfig(width=width, height=height, num_envs=8),
        network=NetworkConfig(upscale=max(1, math.ceil(15 / height))),
        dqn=DQNConfig(
            batch_size=32, train_frequency=2, learning_starts=2000, target_update_interval=2000
        ),
        optim=OptimConfig(lr=1e-3, lr_end=1e-4),
        schedule=ScheduleConfig(
            total_steps=steps,
            eval_interval=2500,
            eval_benchmark=bench if width == height and width in TABLE2_CUT_PE else "",
            checkpoint_interval=5000,
        ),
    )


DEEPPACK_STREAM = "mix:cut=3,squares=1"
"""``--preset deeppack``'s training and validation items: guillotine cuts in 3 episodes of 4,
square tilings in the fourth (:class:`deeppack.generators.Mixture`), every sequence perfectly
packable."""


def deeppack(width: int, height: int) -> TrainConfig:
    """Deep-Pack that works: the paper's agent with the deviations the evidence forces, for the
    vectorised trainer (:mod:`deeppack.training.dqn_vec`).

    Kept from the paper: the ``(2, H, W)`` state (bin, item) drawn side by side as in Fig. 1, the
    Fig. 4 network (5 conv + 3 pool + 2 FC, fc1 64), Double DQN with a target network and a
    20000-transition replay, gamma 0.95, Adam with a learning rate decaying linearly from 1e-3 to
    1e-4, epsilon linear from 1 to 0.

    Deviations (each one an ablation row in the README):

    - the reward: each placement is worth its area over the bin's (``env.reward="area"``, so an
      episode's rewards sum to its PE), not cluster size x compactness plus K x PE. The paper's
      shaping rewards keeping the occupied cells compact now over keeping room for the items to
      come: trained on it, the same learner levels off at 85-87 % on 5 x 5 cuts (gamma 0.95 or
      1), on this reward it passes max contact;
    - masked acting and a masked Double-DQN target argmax (``mask_actions``, ``mask_target``);
    - skip only when nothing fits (``skip_only_when_stuck``), in acting, target and policy;
    - training on perfectly packable sequences, not W^2 uniform items: a mixture of guillotine
      cuts (3 in 4 episodes) and square tilings (1 in 4), :data:`DEEPPACK_STREAM`;
    - the best network on a held-out validation set (1000 sequences of the same mixture drawn
      with seed ``10**6 + seed``, disjoint from every named benchmark) is the one kept;
    - conv5 widened from 1 to 16 filters, the one layer where the paper's leaves fc1 one number
      (3 x 3, 4 x 4) or two (5 x 5); no resizing of the input (``upscale=1``).

    Ours where the paper is silent: 64 bins stepped together, batch 128 every 32 env steps
    (4 replayed samples per transition), the target copied every 1000 env steps, epsilon reaching
    0 at half the budget.
    """
    steps = {3: 150_000, 4: 300_000, 5: 400_000}.get(max(width, height), 400_000)
    return TrainConfig(
        preset="deeppack",
        env=EnvConfig(
            width=width, height=height, generator=DEEPPACK_STREAM, reward="area", num_envs=64
        ),
        network=NetworkConfig(upscale=1, conv5_channels=16),
        dqn=DQNConfig(
            mask_target=True,
            batch_size=128,
            train_frequency=32,
            learning_starts=2000,
            target_update_interval=1000,
        ),
        optim=OptimConfig(lr=1e-3, lr_end=1e-4),
        exploration=ExplorationConfig(fraction=0.5, mask_actions=True, skip_only_when_stuck=True),
        schedule=ScheduleConfig(
            total_steps=steps,
            eval_interval=5000,
            eval_generator=DEEPPACK_STREAM,
            eval_episodes=1000,
            checkpoint_interval=20000,
        ),
    )


PRESETS: dict[str, Callable[[int, int], TrainConfig]] = {"paper": paper, "deeppack": deeppack}
"""Preset name -> ``f(width, height) -> TrainConfig`` (the Double-DQN presets; the strong
agent's are :func:`deeppack.training.afterstate.preset` and
:func:`deeppack.training.expected.preset`)."""


def make_config(preset: str, width: int, height: int) -> TrainConfig:
    """The named preset's config for a ``width x height`` bin."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; known: {', '.join(sorted(PRESETS))}")
    return PRESETS[preset](width, height)
