"""The Double-DQN trainer, read top to bottom: :func:`train`.

One run: ``num_envs`` Deep-Pack environments on the training generator, an online and a target
Q-network, Adam, a replay buffer, epsilon-greedy acting; every ``train_frequency`` environment
steps one gradient step on a Huber loss against the Double-DQN target; the target network synced
every ``target_update_interval`` steps; validation on a held-out benchmark; metrics CSV, plots and
atomic checkpoints in the run directory. Everything is chosen by a
:class:`~deeppack.agents.dqn.config.TrainConfig`.

Exact resumption: every random draw (item sequences, exploration, replay sampling) comes from
one numpy ``Generator`` whose state is checkpointed, network initialisation is seeded, and the
episodes in flight are saved as their item sequence and the actions taken so far, then replayed
through a fresh env on resume. With ``torch.set_num_threads(1)`` on the CPU a resumed run takes
the same actions as one that never stopped.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .. import benchmarks
from ..agents.dqn import checkpoint as ckpt
from ..agents.dqn.config import TrainConfig
from ..agents.dqn.network import build_network
from ..agents.dqn.policy import AgentPolicy
from ..agents.dqn.replay import NStepAccumulator, ReplayBuffer
from ..agents.dqn.update import LinearSchedule, epsilon_greedy, gradient_steps, update_target
from ..env import DeepPackEnv
from ..evaluate import evaluate, summarize
from ..generators import make_generator
from ..types import ActionCodec
from .common import RunLog, SigintFlag, crossed, progress_bar

METRIC_FIELDS = (
    "step",
    "updates",
    "episodes",
    "seconds",
    "steps_per_s",
    "epsilon",
    "lr",
    "loss",
    "recent_pe",
    "recent_invalid",
    "eval_pe",
)
"""The columns of ``metrics.csv``."""
EVAL_FIELDS = ("step", "seconds", "pe", "ci95", "invalid", "perfect", "skipped")
"""The columns of ``eval.csv``."""


@dataclass
class TrainResult:
    """What :func:`train` returns."""

    run_dir: Path
    step: int
    interrupted: bool
    metrics: list[dict[str, Any]]
    evals: list[dict[str, Any]]
    seconds: float
    """Wall-clock seconds of training, summed over resumed segments."""
    policy: AgentPolicy = field(repr=False)


@dataclass
class _Episode:
    """One env's episode in flight: what it needs to be replayed on resume."""

    items: list[tuple[int, int]]
    actions: list[int]
    obs: np.ndarray
    mask: np.ndarray


def train(
    cfg: TrainConfig,
    run_dir: str | Path,
    resume: bool = False,
    device: str = "cpu",
    progress: bool = True,
    stop_at: int | None = None,
) -> TrainResult:
    """Train a Q-network with ``cfg``, writing checkpoints and metrics to ``run_dir``.

    Args:
        cfg: the run's configuration.
        run_dir: output directory (created); holds ``checkpoint.json``, ``metrics.csv``,
            ``eval.csv``, ``curves.png``, ``model.json`` / ``model.safetensors``.
        resume: continue from ``run_dir/checkpoint.json``; its config must match ``cfg`` in
            everything but ``schedule`` (a longer ``total_steps`` is how a run is extended).
        device: ``"cpu"`` or ``"cuda"``.
        progress: show a tqdm progress bar.
        stop_at: stop once this many steps are done, as Ctrl-C would (a checkpoint, then
            ``interrupted=True``); the run can be resumed. For tests and budgeted sessions.

    Ctrl-C (SIGINT) stops at the end of the current step, writes a checkpoint and returns with
    ``interrupted=True``.
    """
    run_dir = Path(run_dir)
    env_cfg, net_cfg, dqn_cfg, sched = cfg.env, cfg.network, cfg.dqn, cfg.schedule
    W, H, rot = env_cfg.width, env_cfg.height, env_cfg.rotation
    A = ActionCodec(W, H, rot).n
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError("--device cuda asked for, but torch sees no CUDA device")
    dev = torch.device(device)
    if env_cfg.num_envs < 1 or sched.total_steps < 1:
        raise ValueError("num_envs and total_steps must be at least 1")
    if resume:  # a vectorised run's checkpoint is resumed by its own trainer
        saved_meta = ckpt.read_json(run_dir / "checkpoint.json", ckpt.CHECKPOINT_FORMAT)
        if saved_meta.get("trainer", "deeppack.training.dqn") != "deeppack.training.dqn":
            raise ValueError(
                f"checkpoint in {run_dir} was written by {saved_meta['trainer']}, not the "
                "per-env trainer; resume it with --preset deeppack"
            )
    if cfg.exploration.skip_only_when_stuck:
        raise ValueError(
            "exploration.skip_only_when_stuck is read by the vectorised trainer only "
            "(deeppack.training.dqn_vec, --preset deeppack)"
        )
    if resume:  # refuse another bin or network before building anything
        saved_meta = ckpt.read_json(run_dir / "checkpoint.json", ckpt.CHECKPOINT_FORMAT)
        saved_meta["source"] = f"checkpoint in {run_dir}"
        ckpt.check_compatible(saved_meta, W, H, cfg.to_dict()["network"])

    # ---------------------------------------------------------------- the pieces
    torch.manual_seed(sched.seed)
    rng = np.random.default_rng(sched.seed)
    online = build_network(net_cfg, W, H, rot).to(dev)
    target = build_network(net_cfg, W, H, rot).to(dev)
    target.load_state_dict(online.state_dict())
    optimizer = torch.optim.Adam(online.parameters(), lr=cfg.optim.lr, eps=cfg.optim.adam_eps)
    replay = ReplayBuffer(cfg.replay.capacity, (2, H, W), A)
    generator = make_generator(env_cfg.generator)
    envs = [
        DeepPackEnv(W, H, generator=generator, reward=env_cfg.reward, rotation=rot)
        for _ in range(env_cfg.num_envs)
    ]
    accumulators = [NStepAccumulator(dqn_cfg.n_step, dqn_cfg.gamma) for _ in envs]
    epsilon = LinearSchedule(
        cfg.exploration.eps_start,
        cfg.exploration.eps_end,
        round(cfg.exploration.fraction * sched.total_steps),
    )
    lr = LinearSchedule(cfg.optim.lr, cfg.optim.lr_end, sched.total_steps)
    val_sequences = validation_sequences(cfg)
    policy = AgentPolicy(
        online, W, H, masked=cfg.exploration.mask_actions, name="validation", rotation=rot
    )

    step = updates = episodes_done = 0
    seconds_before = 0.0
    metrics: list[dict[str, Any]] = []
    evals: list[dict[str, Any]] = []
    recent_pe: list[float] = []
    recent_invalid: list[int] = []
    losses: list[float] = []

    def new_episode(i: int) -> _Episode:
        items = generator(rng, W, H).items
        obs, info = envs[i].reset(options={"items": items})
        accumulators[i].reset()
        return _Episode(list(items), [], obs, info["action_mask"])

    # ---------------------------------------------------------------- start or resume
    if resume:
        meta, weights, state = ckpt.load_checkpoint(run_dir)
        meta["source"] = f"checkpoint in {run_dir}"
        ckpt.check_compatible(meta, W, H, cfg.to_dict()["network"])
        saved = TrainConfig.from_dict(meta["config"]).replace(schedule=vars(sched).copy())
        if saved.to_dict() != cfg.to_dict():
            raise ValueError(
                f"checkpoint in {run_dir} was made with another config (only schedule values "
                "may change on --resume); start a new run with another --out"
            )
        _restore_learner(meta, weights, state, online, target, optimizer, replay, rng)
        step, updates, episodes_done = meta["step"], meta["updates"], meta["episodes"]
        seconds_before = meta["seconds"]
        metrics, evals = meta["metrics"], meta["evals"]
        recent_pe, recent_invalid = meta["recent_pe"], meta["recent_invalid"]
        losses = list(meta.get("losses_since_log", []))  # absent in checkpoints before this
        in_flight = [
            _replay_episode(envs[i], accumulators[i], e)
            for i, e in enumerate(meta["episodes_in_flight"])
        ]
    else:
        run_dir.mkdir(parents=True, exist_ok=True)
        in_flight = [new_episode(i) for i in range(len(envs))]

    def save(final: bool = False) -> None:
        state = {f"target.{k}": v for k, v in target.state_dict().items()}
        opt_tensors, opt_meta = _optimizer_state(optimizer)
        state.update(opt_tensors)
        state.update({f"replay.{k}": torch.from_numpy(v) for k, v in replay.state_arrays().items()})
        meta = {
            "config": cfg.to_dict(),
            "bin": [W, H],
            "updates": updates,
            "episodes": episodes_done,
            "seconds": seconds_before + (time.perf_counter() - t_start),
            "schedule_state": {"epsilon": epsilon(step), "lr": lr(step), "repr": repr(epsilon)},
            "optimizer": opt_meta,
            "rng": rng.bit_generator.state,
            "episodes_in_flight": [{"items": e.items, "actions": e.actions} for e in in_flight],
            "recent_pe": recent_pe,
            "recent_invalid": recent_invalid,
            "losses_since_log": losses,  # the next metrics row's loss is their mean
            "metrics": metrics,
            "evals": evals,
        }
        ckpt.save_checkpoint(run_dir, step, online.state_dict(), state, meta)
        if final:
            ckpt.save_model(run_dir / "model", online.state_dict(), _model_meta(cfg, step, evals))
        log.write()

    def validate() -> None:
        summary = summarize(evaluate(policy, W, H, val_sequences, rotation=rot))
        log.evaluation(
            {
                "step": step,
                "seconds": round(seconds_before + time.perf_counter() - t_start, 3),
                "pe": summary.mean_pe,
                "ci95": summary.ci95,
                "invalid": summary.mean_invalid,
                "perfect": summary.perfect,
                "skipped": summary.mean_skipped,
            }
        )

    # ---------------------------------------------------------------- the loop
    log = RunLog(run_dir, METRIC_FIELDS, EVAL_FIELDS, f"{cfg.preset} {W}x{H}", "pe", metrics, evals)
    metrics, evals = log.metrics, log.evals  # the same lists, saved in every checkpoint
    stop = SigintFlag()
    bar = progress_bar(progress, sched.total_steps, step)
    t_start = time.perf_counter()
    t_log, step_log = t_start, step
    n = len(envs)
    with stop:
        while step < sched.total_steps and not stop.raised:
            if stop_at is not None and step >= stop_at:
                stop.raised = True
                break
            # act: one batched forward pass for all envs
            eps = epsilon(step)
            obs_batch = np.stack([e.obs for e in in_flight])  # (N, 2, H, W) uint8
            mask_batch = np.stack([e.mask for e in in_flight]).astype(bool)  # (N, A)
            with torch.inference_mode():
                q = online(torch.from_numpy(obs_batch).to(dev)).cpu().numpy()  # (N, A)
            masks = mask_batch if cfg.exploration.mask_actions else None
            actions = epsilon_greedy(q, masks, eps, rng)  # (N,)

            # step every env, store transitions, start new episodes
            for i, (env, ep) in enumerate(zip(envs, in_flight, strict=True)):
                a = int(actions[i])
                next_obs, reward, terminated, truncated, info = env.step(a)
                done = terminated  # the env never truncates; a truncation would bootstrap
                ep.actions.append(a)
                for tr in accumulators[i].push(
                    ep.obs, a, reward, next_obs, done, info["action_mask"].astype(bool)
                ):
                    replay.add(*tr)
                ep.obs, ep.mask = next_obs, info["action_mask"]
                if terminated or truncated:
                    episodes_done += 1
                    recent_pe = [*recent_pe, info["pe"]][-sched.recent_episodes :]
                    recent_invalid = [*recent_invalid, info["invalid"]][-sched.recent_episodes :]
                    in_flight[i] = new_episode(i)
            prev, step = step, step + n

            # learn: one gradient step every train_frequency env steps after learning_starts
            due = max(0, (step - dqn_cfg.learning_starts) // dqn_cfg.train_frequency)
            updates = gradient_steps(
                online, target, optimizer, replay, dqn_cfg, lr(step), updates, due, rng, dev, losses
            )
            if crossed(prev, step, dqn_cfg.target_update_interval):
                update_target(online, target, dqn_cfg.tau)

            # validate, log, checkpoint
            if crossed(prev, step, sched.eval_interval) or step >= sched.total_steps:
                validate()
            if crossed(prev, step, sched.log_interval) or step >= sched.total_steps:
                now = time.perf_counter()
                row = metric_row(
                    step, updates, episodes_done, seconds_before + now - t_start,
                    (step - step_log) / max(now - t_log, 1e-9), eps, lr(step), losses,
                    recent_pe, recent_invalid, evals,
                )  # fmt: skip
                log.metric(row, ("epsilon", "lr", "loss", "recent_pe", "recent_invalid"))
                losses = []
                t_log, step_log = now, step
                bar.set_postfix(
                    eps=f"{eps:.2f}",
                    loss=f"{row['loss']:.3f}",
                    pe=f"{row['recent_pe']:.3f}",
                    val=f"{row['eval_pe']:.3f}",
                    refresh=False,
                )
            if crossed(prev, step, sched.checkpoint_interval) and step < sched.total_steps:
                save()
            bar.update(step - prev)

    bar.close()
    save(final=step >= sched.total_steps)
    log.close()
    return TrainResult(
        run_dir,
        step,
        stop.raised,
        metrics,
        evals,
        seconds_before + time.perf_counter() - t_start,
        AgentPolicy(
            online,
            W,
            H,
            masked=cfg.exploration.mask_actions,
            name=f"{cfg.preset}-{W}x{H}",
            rotation=rot,
        ),
    )


# -------------------------------------------------------------------------------- helpers


def validation_sequences(cfg: TrainConfig) -> list[list[tuple[int, int]]]:
    """The held-out validation sequences: a benchmark's first episodes, or the training
    generator's with a seed of their own."""
    W, H, sched = cfg.env.width, cfg.env.height, cfg.schedule
    if not sched.eval_benchmark:
        gen = make_generator(sched.eval_generator or cfg.env.generator)
        rng = np.random.default_rng(10**6 + sched.seed)
        return [gen(rng, W, H).items for _ in range(sched.eval_episodes)]
    bench = benchmarks.get(sched.eval_benchmark)
    if (bench.width, bench.height) != (W, H):
        raise ValueError(
            f"validation benchmark {bench.name} is {bench.width} x {bench.height}, "
            f"the run trains {W} x {H}"
        )
    return bench.sequences(sched.eval_episodes)


def _prefixed(tensors: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    return {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}


def _replay_episode(env: DeepPackEnv, acc: NStepAccumulator, saved: dict[str, Any]) -> _Episode:
    """Rebuild an episode in flight by replaying its actions (transitions already stored)."""
    items = [tuple(it) for it in saved["items"]]
    obs, info = env.reset(options={"items": items})
    acc.reset()
    for a in saved["actions"]:
        next_obs, reward, terminated, _, info = env.step(a)
        acc.push(obs, a, reward, next_obs, terminated, info["action_mask"].astype(bool))
        obs = next_obs
    return _Episode(items, list(saved["actions"]), obs, info["action_mask"])


def metric_row(
    step: int,
    updates: int,
    episodes: int,
    seconds: float,
    steps_per_s: float,
    eps: float,
    lr: float,
    losses: list[float],
    recent_pe: list[float],
    recent_invalid: list[float],
    evals: list[dict[str, Any]],
) -> dict[str, Any]:
    """One ``metrics.csv`` row of a Double-DQN run (both trainers): the means of the losses
    since the last row and of the recent episodes, the latest validation PE."""
    return {
        "step": step,
        "updates": updates,
        "episodes": episodes,
        "seconds": round(seconds, 3),
        "steps_per_s": round(steps_per_s, 1),
        "epsilon": round(eps, 5),
        "lr": lr,
        "loss": float(np.mean(losses)) if losses else math.nan,
        "recent_pe": float(np.mean(recent_pe)) if recent_pe else math.nan,
        "recent_invalid": float(np.mean(recent_invalid)) if recent_invalid else math.nan,
        "eval_pe": evals[-1]["pe"] if evals else math.nan,
    }


def _restore_learner(
    meta: dict[str, Any],
    weights: dict[str, torch.Tensor],
    state: dict[str, torch.Tensor],
    online: torch.nn.Module,
    target: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    replay: Any,
    rng: np.random.Generator,
) -> None:
    """Put a checkpoint's networks, Adam state, replay buffer and random stream back (both
    trainers' ``--resume``)."""
    online.load_state_dict(weights)
    target.load_state_dict(_prefixed(state, "target."))
    _load_optimizer(optimizer, state, meta["optimizer"])
    replay.load_state_arrays({k: v.numpy() for k, v in _prefixed(state, "replay.").items()})
    rng.bit_generator.state = meta["rng"]


def _optimizer_state(
    optimizer: torch.optim.Optimizer,
) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Adam's state split into tensors (``optim.I.KEY``) and JSON (hyper-parameters)."""
    sd = optimizer.state_dict()
    tensors = {
        f"optim.{i}.{k}": v if v.ndim else v.reshape(1)
        for i, st in sd["state"].items()
        for k, v in st.items()
        if torch.is_tensor(v)
    }
    meta = {"param_groups": sd["param_groups"], "params_with_state": sorted(sd["state"])}
    return tensors, meta


def _load_optimizer(
    optimizer: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], meta: dict[str, Any]
) -> None:
    state: dict[int, dict[str, torch.Tensor]] = {}
    for i in meta["params_with_state"]:
        st = _prefixed(tensors, f"optim.{i}.")
        if "step" in st:
            st["step"] = st["step"].reshape(())
        state[int(i)] = st
    optimizer.load_state_dict({"state": state, "param_groups": meta["param_groups"]})


def _model_meta(cfg: TrainConfig, step: int, evals: list[dict[str, Any]]) -> dict[str, Any]:
    W, H = cfg.env.width, cfg.env.height
    return {
        "name": f"{cfg.preset}-{W}x{H}",
        "config": cfg.to_dict(),
        "bin": [W, H],
        "step": step,
        "validation": evals[-1] if evals else None,
    }
