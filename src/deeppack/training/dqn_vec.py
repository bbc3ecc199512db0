"""The vectorised Double-DQN trainer, read top to bottom: :func:`train` (``--preset deeppack``).

The same learner as :mod:`deeppack.training.dqn` (the Q-network, replay buffer, Double-DQN loss,
target update, epsilon-greedy and schedules of :mod:`deeppack.agents.dqn`), on a
:class:`~deeppack.vecenv.VecPackEnv`: ``num_envs`` bins stepped with
:func:`deeppack.transition.step`, their observations and masks in two batched arrays, so one
forward pass chooses every bin's action and no Gymnasium env sits in the loop. What differs from
the per-env trainer:

- ``exploration.skip_only_when_stuck`` is read: with it, skip is removed from every mask where a
  placement is feasible, in acting, in the replayed next-state masks (so the masked target's
  argmax uses the same rule) and in validation;
- validation runs every bin of the validation set at once (greedy, the policy's own action rule),
  and the model written at the end is the **best validated** network, not the last;
- every ``checkpoint_interval`` steps (and on Ctrl-C or ``stop_at``) it writes the best model so
  far (``model.json``) and a training checkpoint (``checkpoint.json``, the per-env trainer's
  format, :mod:`deeppack.agents.dqn.checkpoint`, with ``trainer: "deeppack.training.dqn_vec"``):
  online and target networks, Adam, the replay buffer, the RNG state, the best-so-far weights
  (``best.*``) and their validation row, metrics, evals, and every bin's episode in flight as its
  items and actions so far (replayed on resume with :meth:`VecPackEnv.step_bin`).

Randomness and exact resumption: the item sequences, exploration and replay sampling all draw
from one numpy ``Generator`` seeded with ``schedule.seed`` (its state is checkpointed); torch's
initialisation is seeded with it too, so with one torch thread a run is reproducible, and a run
stopped and resumed with ``resume=True`` ends with the same weights, evals and best model as
one that never stopped.
"""

from __future__ import annotations

import copy
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from ..agents.dqn import checkpoint as ckpt
from ..agents.dqn.config import TrainConfig
from ..agents.dqn.masks import skip_only_when_stuck
from ..agents.dqn.network import build_network
from ..agents.dqn.policy import AgentPolicy
from ..agents.dqn.replay import NStepAccumulator, ReplayBuffer
from ..agents.dqn.update import (
    LinearSchedule,
    epsilon_greedy,
    gradient_steps,
    masked_argmax,
    update_target,
)
from ..generators import make_generator
from ..types import ActionCodec
from ..vecenv import VecPackEnv
from .common import RunLog, SigintFlag, crossed, progress_bar
from .dqn import (
    EVAL_FIELDS,
    METRIC_FIELDS,
    TrainResult,
    _optimizer_state,
    _prefixed,
    _restore_learner,
    metric_row,
    validation_sequences,
)

TRAINER = "deeppack.training.dqn_vec"
"""The ``trainer`` field of this trainer's ``checkpoint.json``."""


def train(
    cfg: TrainConfig,
    run_dir: str | Path,
    resume: bool = False,
    device: str = "cpu",
    progress: bool = True,
    stop_at: int | None = None,
    command: str | None = None,
) -> TrainResult:
    """Train a Q-network with ``cfg`` on ``cfg.env.num_envs`` bins at once.

    Args:
        cfg: the run's configuration (``--preset deeppack``'s, or any :class:`TrainConfig`).
        run_dir: output directory (created): ``metrics.csv``, ``eval.csv``, ``curves.png`` and
            ``model.json`` / ``model.safetensors`` (the best validated network) and
            ``checkpoint.json`` with its ``weights-STEP`` / ``state-STEP`` safetensors.
        resume: continue from ``run_dir/checkpoint.json`` (written by this trainer); its config
            must match ``cfg`` in everything but ``schedule``.
        device: ``"cpu"`` or ``"cuda"``.
        progress: show a tqdm progress bar.
        stop_at: stop once this many env steps are done, as Ctrl-C would (a checkpoint and the
            best model so far, then ``interrupted=True``); the run can be resumed.
        command: the command line that started the run, recorded in ``model.json``.
    """
    run_dir = Path(run_dir)
    env_cfg, dqn_cfg, sched, explore = cfg.env, cfg.dqn, cfg.schedule, cfg.exploration
    W, H, N = env_cfg.width, env_cfg.height, env_cfg.num_envs
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError("--device cuda asked for, but torch sees no CUDA device")
    dev = torch.device(device)
    if N < 1 or sched.total_steps < 1:
        raise ValueError("num_envs and total_steps must be at least 1")
    if explore.skip_only_when_stuck and not explore.mask_actions:
        raise ValueError("exploration.skip_only_when_stuck needs exploration.mask_actions")
    if resume:  # refuse another trainer, bin or network before building anything
        saved_meta = ckpt.read_json(run_dir / "checkpoint.json", ckpt.CHECKPOINT_FORMAT)
        _check_resumable(saved_meta, run_dir, cfg)

    def allowed(masks: np.ndarray) -> np.ndarray:  # (N, A) bool: the actions the agent may take
        return skip_only_when_stuck(masks) if explore.skip_only_when_stuck else masks.copy()

    # ---------------------------------------------------------------- the pieces
    torch.manual_seed(sched.seed)
    rng = np.random.default_rng(sched.seed)
    rot = env_cfg.rotation
    online = build_network(cfg.network, W, H, rot).to(dev)
    target = build_network(cfg.network, W, H, rot).to(dev)
    target.load_state_dict(online.state_dict())
    optimizer = torch.optim.Adam(online.parameters(), lr=cfg.optim.lr, eps=cfg.optim.adam_eps)
    replay = ReplayBuffer(cfg.replay.capacity, (2, H, W), ActionCodec(W, H, rot).n)
    generator = make_generator(env_cfg.generator)
    envs = VecPackEnv(W, H, N, reward=env_cfg.reward, rotation=rot)
    accumulators = [NStepAccumulator(dqn_cfg.n_step, dqn_cfg.gamma) for _ in range(N)]
    epsilon = LinearSchedule(
        explore.eps_start, explore.eps_end, round(explore.fraction * sched.total_steps)
    )
    lr = LinearSchedule(cfg.optim.lr, cfg.optim.lr_end, sched.total_steps)
    val_sequences = validation_sequences(cfg)

    step = updates = episodes_done = 0
    seconds_before = 0.0
    metrics: list[dict[str, Any]] = []
    evals: list[dict[str, Any]] = []
    recent_pe: list[float] = []
    recent_invalid: list[int] = []
    losses: list[float] = []
    best: dict[str, Any] = {"pe": -math.inf, "weights": None, "row": None}
    actions_so_far: list[list[int]] = [[] for _ in range(N)]  # each bin's episode in flight

    def new_episode(i: int) -> None:
        envs.reset(i, generator(rng, W, H).items)
        accumulators[i].reset()
        actions_so_far[i] = []

    # ---------------------------------------------------------------- start or resume
    if resume:
        meta, weights, state = ckpt.load_checkpoint(run_dir)
        _check_resumable(meta, run_dir, cfg)
        _restore_learner(meta, weights, state, online, target, optimizer, replay, rng)
        step, updates, episodes_done = meta["step"], meta["updates"], meta["episodes"]
        seconds_before = meta["seconds"]
        metrics, evals = meta["metrics"], meta["evals"]
        recent_pe, recent_invalid = meta["recent_pe"], meta["recent_invalid"]
        losses = list(meta["losses_since_log"])
        if meta["best"]["row"] is not None:
            best.update(
                pe=meta["best"]["pe"], row=meta["best"]["row"], weights=_prefixed(state, "best.")
            )
        in_flight = meta["episodes_in_flight"]
        if len(in_flight) != N:
            raise ValueError(
                f"checkpoint in {run_dir} holds {len(in_flight)} bins in flight, "
                f"the config steps {N}"
            )
        for i, episode in enumerate(in_flight):
            _replay_episode(envs, i, accumulators[i], episode, allowed)
            actions_so_far[i] = list(episode["actions"])
    else:
        run_dir.mkdir(parents=True, exist_ok=True)
        for i in range(N):
            envs.reset(i, generator(rng, W, H).items)

    def validate() -> None:
        pe, invalid, skipped = greedy_pe(
            online, W, H, val_sequences, allowed, explore.mask_actions, rot
        )
        row = {
            "step": step,
            "seconds": round(seconds_before + time.perf_counter() - t_start, 3),
            "pe": float(pe.mean()),
            "ci95": float(1.96 * pe.std(ddof=1) / math.sqrt(len(pe))) if len(pe) > 1 else 0.0,
            "invalid": float(invalid.mean()),
            "perfect": float((pe >= 1.0 - 1e-9).mean()),
            "skipped": float(skipped.mean()),
        }
        log.evaluation(row)
        if row["pe"] > best["pe"]:
            best.update(pe=row["pe"], weights=copy.deepcopy(online.state_dict()), row=row)

    def save_best() -> None:
        weights = best["weights"] if best["weights"] is not None else online.state_dict()
        meta = {
            "name": f"{cfg.preset}-{W}x{H}",
            "config": cfg.to_dict(),
            "bin": [W, H],
            "step": best["row"]["step"] if best["row"] else step,
            "validation": best["row"],
            "training": {
                "trainer": "deeppack.training.dqn_vec",
                "command": command,
                "steps": step,
                "updates": updates,
                "episodes": episodes_done,
                "seconds": round(seconds_before + time.perf_counter() - t_start, 1),
                "torch_threads": torch.get_num_threads(),
                "validation": evals,
            },
        }
        ckpt.save_model(run_dir / "model", weights, meta)
        log.write()

    def save_checkpoint() -> None:
        tensors = {f"target.{k}": v for k, v in target.state_dict().items()}
        opt_tensors, opt_meta = _optimizer_state(optimizer)
        tensors.update(opt_tensors)
        tensors.update(
            {f"replay.{k}": torch.from_numpy(v) for k, v in replay.state_arrays().items()}
        )
        if best["weights"] is not None:
            tensors.update({f"best.{k}": v for k, v in best["weights"].items()})
        meta = {
            "trainer": TRAINER,
            "config": cfg.to_dict(),
            "bin": [W, H],
            "updates": updates,
            "episodes": episodes_done,
            "seconds": seconds_before + (time.perf_counter() - t_start),
            "optimizer": opt_meta,
            "rng": rng.bit_generator.state,
            "episodes_in_flight": [
                {"items": [list(it) for it in envs.items[i]], "actions": actions_so_far[i]}
                for i in range(N)
            ],
            "recent_pe": recent_pe,
            "recent_invalid": recent_invalid,
            "losses_since_log": losses,  # the next metrics row's loss is their mean
            "best": {"pe": best["pe"] if best["row"] else None, "row": best["row"]},
            "metrics": metrics,
            "evals": evals,
        }
        ckpt.save_checkpoint(run_dir, step, online.state_dict(), tensors, meta)

    # ---------------------------------------------------------------- the loop
    log = RunLog(run_dir, METRIC_FIELDS, EVAL_FIELDS, f"{cfg.preset} {W}x{H}", "pe", metrics, evals)
    metrics, evals = log.metrics, log.evals  # the same lists, saved in every checkpoint
    stop = SigintFlag()
    bar = progress_bar(progress, sched.total_steps, step)
    t_start = time.perf_counter()
    t_log, step_log = t_start, step
    with stop:
        while step < sched.total_steps and not stop.raised:
            if stop_at is not None and step >= stop_at:
                stop.raised = True
                break
            # act: one batched forward pass for all bins
            eps = epsilon(step)
            obs = envs.obs.copy()  # (N, 2, H, W) uint8
            masks = allowed(envs.masks) if explore.mask_actions else None  # (N, A) bool
            with torch.inference_mode():
                q = online(torch.from_numpy(obs).to(dev)).cpu().numpy()  # (N, A)
            actions = epsilon_greedy(q, masks, eps, rng)  # (N,)

            # step every bin with transition.step, store transitions, start new episodes
            rewards, dones = envs.step(actions)  # (N,), (N,)
            next_masks = allowed(envs.masks)  # (N, A): the target's argmax uses the same rule
            for i in range(N):
                actions_so_far[i].append(int(actions[i]))
                for tr in accumulators[i].push(
                    obs[i], int(actions[i]), float(rewards[i]), envs.obs[i], bool(dones[i]),
                    next_masks[i],
                ):  # fmt: skip
                    replay.add(*tr)
                if dones[i]:
                    episodes_done += 1
                    recent_pe = [*recent_pe, envs.pe(i)][-sched.recent_episodes :]
                    recent_invalid = [*recent_invalid, envs.states[i].invalid]
                    recent_invalid = recent_invalid[-sched.recent_episodes :]
                    new_episode(i)
            prev, step = step, step + N

            # learn: one gradient step every train_frequency env steps after learning_starts
            due = max(0, (step - dqn_cfg.learning_starts) // dqn_cfg.train_frequency)
            updates = gradient_steps(
                online, target, optimizer, replay, dqn_cfg, lr(step), updates, due, rng, dev, losses
            )
            if crossed(prev, step, dqn_cfg.target_update_interval):
                update_target(online, target, dqn_cfg.tau)

            # validate, log, write the best model so far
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
                    eps=f"{eps:.2f}", pe=f"{row['recent_pe']:.3f}", val=f"{row['eval_pe']:.3f}",
                    refresh=False,
                )  # fmt: skip
            if crossed(prev, step, sched.checkpoint_interval) and step < sched.total_steps:
                save_best()
                save_checkpoint()
            bar.update(step - prev)

    bar.close()
    if not evals and not stop.raised:
        validate()
    save_best()  # stopped before the first validation: the current network, unvalidated
    save_checkpoint()
    log.close()
    if best["weights"] is not None:
        online.load_state_dict(best["weights"])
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
            masked=explore.mask_actions,
            name=f"{cfg.preset}-{W}x{H}",
            skip_only_when_stuck=explore.skip_only_when_stuck,
            rotation=rot,
        ),
    )


def greedy_pe(
    net: nn.Module,
    width: int,
    height: int,
    sequences: list[list[tuple[int, int]]],
    allowed: Any,
    masked: bool = True,
    rotation: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Play every sequence at once, greedily: ``(pe, invalid, skipped)``, each
    ``(len(sequences),)``.

    ``allowed(masks) -> masks`` is the agent's action rule (the env's mask, or it with skip
    removed where a placement fits); ``masked=False`` takes the argmax over all actions;
    ``rotation`` plays with turns allowed (a network with ``2*W*H + 1`` outputs).
    """
    envs = VecPackEnv(width, height, len(sequences), reward="area", rotation=rotation)
    for i, items in enumerate(sequences):
        envs.reset(i, items)
    dev = next(net.parameters()).device
    was_training = net.training
    net.eval()
    with torch.inference_mode():
        while not envs.done.all():
            q = net(torch.from_numpy(envs.obs).to(dev)).cpu()  # (N, A)
            mask = torch.from_numpy(allowed(envs.masks)) if masked else None
            envs.step(masked_argmax(q, mask).numpy())
    net.train(was_training)
    pe = np.array([envs.pe(i) for i in range(envs.num_envs)])
    invalid = np.array([envs.states[i].invalid for i in range(envs.num_envs)], dtype=float)
    skipped = np.array([envs.states[i].skipped for i in range(envs.num_envs)], dtype=float)
    return pe, invalid, skipped


def _check_resumable(meta: dict[str, Any], run_dir: Path, cfg: TrainConfig) -> None:
    """Refuse a checkpoint of another trainer, bin, network or config (schedule aside)."""
    if meta.get("trainer") != TRAINER:
        raise ValueError(
            f"checkpoint in {run_dir} was written by the per-env trainer (--preset paper), "
            "not the vectorised one; resume it with --preset paper"
        )
    meta["source"] = f"checkpoint in {run_dir}"
    ckpt.check_compatible(meta, cfg.env.width, cfg.env.height, cfg.to_dict()["network"])
    saved = TrainConfig.from_dict(meta["config"]).replace(schedule=vars(cfg.schedule).copy())
    if saved.to_dict() != cfg.to_dict():
        raise ValueError(
            f"checkpoint in {run_dir} was made with another config (only schedule values "
            "may change on --resume); start a new run with another --out"
        )


def _replay_episode(
    envs: VecPackEnv, i: int, acc: NStepAccumulator, saved: dict[str, Any], allowed: Any
) -> None:
    """Rebuild bin ``i``'s episode in flight by replaying its actions (their transitions are
    already in the replay buffer; the accumulator gets back the ones still pending)."""
    envs.reset(i, [tuple(it) for it in saved["items"]])
    acc.reset()
    for a in saved["actions"]:
        obs = envs.obs[i].copy()
        reward = float(np.float32(envs.step_bin(i, int(a))))  # as step() stores it
        next_mask = allowed(envs.masks[i : i + 1])[0]
        acc.push(obs, int(a), reward, envs.obs[i].copy(), bool(envs.done[i]), next_mask)
