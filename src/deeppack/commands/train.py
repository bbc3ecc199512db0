"""``deeppack train``: train an agent from a preset, one command for every trainer.

Presets (:data:`PRESETS`): ``paper``, the paper's Double DQN as the paper reads
(:mod:`deeppack.training.dqn`); ``deeppack``, the same learner with the deviations that make it
work, on the vectorised trainer (:mod:`deeppack.training.dqn_vec`; it keeps the best validated
model and resumes exactly, as the paper trainer does); ``strong`` (the default), the strong
afterstate agent: fitted value iteration (:mod:`deeppack.training.afterstate`), or on independent
items (``paper-random``) in bins of at most 25 cells the staged-DP trainer
(:mod:`deeppack.training.expected`); ``afterstate`` and
``expected`` name those two trainers directly.

What the flags mean is the same for every preset: ``--steps N`` is a budget of N decisions
(environment steps: one per item decided), honoured to within one round of the trainer (a
vector step of the DQN's envs, one episode of the afterstate trainer, one episode of N items of
the staged-DP trainer); ``--set KEY=VALUE`` sets any field of the preset's config by its dotted
path (:func:`deeppack.training.common.apply_overrides`). A flag that does not apply to the preset
is an error naming it. This module only parses and dispatches; the loops are in
:mod:`deeppack.training`.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from . import size_arg

HELP = "train an agent: the strong afterstate-value agent (default) or the paper's Double DQN"

CLI_DEFAULT_PRESET = "strong"
"""The preset without ``--preset`` (``--resume`` without ``--preset`` continues a Double-DQN
run, paper or deeppack, with its own saved config)."""

PRESETS: dict[str, str] = {
    "paper": "the paper's Double DQN, as the paper reads (deeppack.training.dqn)",
    "deeppack": "Deep-Pack that works: the paper's Double DQN with masking, cut training, skip "
    "only when nothing fits and best-on-validation, vectorised (deeppack.training.dqn_vec)",
    "strong": "the strong afterstate agent: fitted value iteration, or on independent items "
    "(paper-random) in bins of at most 25 cells the staged-DP trainer",
    "afterstate": "the strong agent by fitted value iteration on afterstates, any generator "
    "(deeppack.training.afterstate)",
    "expected": "the strong agent on independent items by staged DP or regression on the exact "
    "online optimum (deeppack.training.expected)",
}
"""Every preset ``deeppack train --preset`` takes, with what it trains."""

DQN_ONLY = {
    "resume": "--resume",
    "device": "--device",
    "eval_interval": "--eval-interval",
    "checkpoint_interval": "--checkpoint-interval",
}
"""Flags (argparse dest -> flag) of the Double-DQN trainers (``--preset paper`` and
``deeppack``) alone: the afterstate and staged-DP trainers run on the CPU, validate every round
(or every ``val_every`` rounds), keep the best validated model instead of checkpoints, and do
not resume."""

ROLLOUT_ONLY = {"workers": "--workers", "backend": "--backend", "address": "--address"}
"""Flags (argparse dest -> flag) of the afterstate trainer alone: where its episodes are played
(:class:`deeppack.tasks.TaskPool`)."""

STRONG_DP_CELLS = 25
"""``--preset strong`` on independent items uses the staged-DP trainer up to this many cells."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--bin",
        type=size_arg("--bin"),
        default=None,
        help="bin size WxH (default 5x5, or the resumed run's)",
    )
    parser.add_argument(
        "--generator", default=None, help="training item generator (default: the preset's)"
    )
    parser.add_argument(
        "--preset",
        default=None,
        help=f"named config: {', '.join(PRESETS)} (default {CLI_DEFAULT_PRESET}; with --resume, "
        "the run's own)",
    )
    parser.add_argument(
        "--steps",
        type=int,
        default=None,
        help="decisions (environment steps) to train for, every preset",
    )
    parser.add_argument("--seed", type=int, default=None, help="run seed (default: the preset's)")
    parser.add_argument(
        "--rotation",
        action="store_true",
        help="train with 90° turns allowed (actions 2*W*H + 1): paper and deeppack set "
        "env.rotation, strong and afterstate set rotation",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="run directory (default runs/GENERATOR-WxH__PRESET__SEED__TIME, always inside "
        "runs/); a non-empty folder needs --force (or --resume); locked while the run writes it",
    )
    parser.add_argument(
        "--force", action="store_true", help="start a new run in a non-empty --out folder"
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="paper, deeppack: continue the run in --out from its checkpoint, with its saved "
        "config (options given here override it; only schedule values may change)",
    )
    parser.add_argument("--device", default=None, help="paper, deeppack: cpu (default) or cuda")
    parser.add_argument(
        "--eval-interval", type=int, default=None, help="paper, deeppack: steps between validations"
    )
    parser.add_argument(
        "--checkpoint-interval",
        type=int,
        default=None,
        help="paper, deeppack: steps between checkpoints",
    )
    parser.add_argument(
        "--threads", type=int, default=None, help="torch CPU threads (default 1, deterministic)"
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override any field of the preset's config by its dotted path, e.g. paper: --set "
        "dqn.batch_size=32; strong: --set warm_episodes=100 --set net.hidden=[128,64]",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="afterstate: play each round's episodes on N processes (<= cores unless --force); "
        "every episode then has its own seed, so the run is the same for any N and backend",
    )
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default=None,
        help="afterstate: local processes (default) or Ray tasks (deeppack[ray]; a local Ray "
        "with --workers CPUs unless --address names a cluster)",
    )
    parser.add_argument(
        "--address", default=None, help="afterstate: Ray cluster address (ray://HOST:10001, auto)"
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    bin_given = args.bin is not None
    if not bin_given:
        args.bin = (5, 5)
    if args.preset is None:
        args.preset = _resumed_preset(args.out) if args.resume else CLI_DEFAULT_PRESET
    if args.preset not in PRESETS:
        listing = "; ".join(f"{name}: {what}" for name, what in PRESETS.items())
        raise ValueError(f"unknown preset {args.preset!r}; the presets are {listing}")
    if args.steps is not None and args.steps < 1:
        raise ValueError(f"--steps must be at least 1, got {args.steps}")
    from ..fileio import check_out_dir
    from ..limits import MAX_TRAIN_CELLS, check_bin

    W, H = check_bin(*args.bin, what="--bin")
    if W * H > MAX_TRAIN_CELLS:
        raise ValueError(
            f"--bin {W}x{H} is too large to train: at most {MAX_TRAIN_CELLS} cells "
            "(deeppack.limits.MAX_TRAIN_CELLS)"
        )
    if args.out is not None and not args.resume:  # before any work, so a refusal loses nothing
        for name in ("model.json", "checkpoint.json"):
            if (args.out / name).is_file():
                raise ValueError(
                    f"{args.out} already holds a run ({name}); pass another --out "
                    "(or --resume to continue a paper or deeppack run)"
                )
        check_out_dir(args.out, args.force)
    try:
        import torch
    except ModuleNotFoundError:
        raise ValueError("training needs torch: pip install 'deeppack[train]'") from None

    torch.set_num_threads(max(1, args.threads or 1))
    if args.address is not None and args.backend != "ray":
        raise ValueError("--address needs --backend ray")
    if args.workers is not None:
        from ..limits import check_workers

        check_workers(args.workers, args.force)
    if args.preset in ("paper", "deeppack"):
        _refuse(args, ROLLOUT_ONLY, "the afterstate trainer's flag (--preset strong/afterstate)")
        return _run_dqn(args, bin_given)
    for dest, flag in DQN_ONLY.items():
        if args.resume if dest == "resume" else getattr(args, dest) is not None:
            raise ValueError(
                f"{flag} does not apply to --preset {args.preset} (a Double-DQN flag, --preset "
                "paper or deeppack: the afterstate and staged-DP trainers run on the CPU, "
                "validate every round or every val_every rounds, keep the best validated model "
                "and do not resume)"
            )
    W, H = args.bin
    trainer = args.preset
    if trainer == "strong":
        trainer = "afterstate"
        if args.generator and W * H <= STRONG_DP_CELLS:
            from ..generators import make_generator

            if make_generator(args.generator).independent(W, H):
                trainer = "expected"
    if trainer == "expected":
        if args.rotation:
            raise ValueError(
                "--rotation does not apply to the staged-DP trainer (independent items); "
                "use --preset afterstate"
            )
        _refuse(args, ROLLOUT_ONLY, "the afterstate trainer's flag, not the staged-DP trainer's")
        return _run_expected(args, W, H)
    return _run_afterstate(args, W, H)


def _resumed_preset(out: Path | None) -> str:
    """The Double-DQN preset whose trainer wrote ``out/checkpoint.json`` (``paper`` when there
    is none: the paper trainer then says what is missing)."""
    from ..agents.dqn.checkpoint import CHECKPOINT_FORMAT, read_json
    from ..training.dqn_vec import TRAINER

    if out is None or not (out / "checkpoint.json").is_file():
        return "paper"
    saved = read_json(out / "checkpoint.json", CHECKPOINT_FORMAT)
    return "deeppack" if saved.get("trainer") == TRAINER else "paper"


def _refuse(args: argparse.Namespace, flags: dict[str, str], why: str) -> None:
    for dest, flag in flags.items():
        if getattr(args, dest) is not None:
            raise ValueError(f"{flag} does not apply to --preset {args.preset}: {why}")


def _budget_and_seed(cfg, args: argparse.Namespace):
    """``--seed`` and ``--steps`` (as ``max_steps``), then the ``--set`` overrides."""
    from ..training.common import apply_overrides

    if args.seed is not None:
        cfg = dataclasses.replace(cfg, seed=args.seed)
    if args.steps is not None:
        cfg = dataclasses.replace(cfg, max_steps=args.steps)
    return apply_overrides(cfg, args.set)


def _report(res: dict, out: Path, round_key: str) -> int:
    status = "interrupted" if res["interrupted"] else "done"
    print(
        f"{status}: {res['steps']} decisions ({res['episodes']} episodes) in "
        f"{res['seconds']:.0f} s; best validation PE {res['best']['val_pe']:.4f} at round "
        f"{res['best'][round_key]}"
    )
    print(f"run directory: {out}")
    return 130 if res["interrupted"] else 0


def _run_afterstate(args: argparse.Namespace, W: int, H: int) -> int:
    from ..training import afterstate
    from ..training.common import new_run_dir, run_lock

    cfg = afterstate.preset(W, H, args.generator)
    if args.rotation:
        cfg = dataclasses.replace(cfg, rotation=True)
    if args.workers is not None or args.backend is not None:
        cfg = dataclasses.replace(cfg, seeded_rollouts=True)
    cfg = _budget_and_seed(cfg, args)
    env = f"{cfg.generator}-{W}x{H}"
    out = new_run_dir(args.out, env, args.preset, cfg.seed, ("model.json",))
    with run_lock(out):
        res = afterstate.train(
            cfg,
            out / "model",
            verbose=not args.no_progress,
            run_dir=out,
            progress=not args.no_progress,
            workers=args.workers or 1,
            backend=args.backend or "local",
            address=args.address,
        )
    return _report(res, out, "iteration")


def _run_expected(args: argparse.Namespace, W: int, H: int) -> int:
    from ..training import expected
    from ..training.common import new_run_dir, run_lock

    cfg = _budget_and_seed(expected.preset(W, H, args.generator), args)
    how = "the exact online optimum" if cfg.teacher else "exact expected backups"
    print(f"independent items: staged DP (deeppack.training.expected), targets from {how}")
    env = f"{cfg.generator}-{W}x{H}"
    out = new_run_dir(args.out, env, args.preset, cfg.seed, ("model.json",))
    with run_lock(out):
        res = expected.train(
            cfg,
            out / "model",
            verbose=not args.no_progress,
            run_dir=out,
            progress=not args.no_progress,
        )
    return _report(res, out, "round")


def _run_dqn(args: argparse.Namespace, bin_given: bool) -> int:
    from ..agents.dqn.checkpoint import CHECKPOINT_FORMAT, read_json
    from ..agents.dqn.config import TrainConfig, make_config
    from ..training.common import apply_overrides, new_run_dir, run_lock
    from ..training.dqn import train

    W, H = args.bin
    vectorised = args.preset == "deeppack"
    sections: dict[str, dict] = {}
    if args.resume:  # the run's own config; what is given here is checked against it by train()
        if args.out is None:
            raise ValueError("--resume needs --out DIR, the run to continue")
        saved = read_json(args.out / "checkpoint.json", CHECKPOINT_FORMAT)
        cfg = TrainConfig.from_dict(saved["config"])
        if bin_given:
            sections["env"] = {"width": W, "height": H}
    else:
        cfg = make_config(args.preset, W, H)
    if args.generator:
        sections.setdefault("env", {})["generator"] = args.generator
    if args.rotation:
        sections.setdefault("env", {})["rotation"] = True
    sched = {
        key: value
        for key, value in (
            ("total_steps", args.steps),
            ("seed", args.seed),
            ("eval_interval", args.eval_interval),
            ("checkpoint_interval", args.checkpoint_interval),
        )
        if value is not None
    }
    # a preset that validates on its own training stream validates on the one given instead
    # (--set schedule.eval_generator=... still decides)
    if args.generator and not args.resume and cfg.schedule.eval_generator == cfg.env.generator:
        sched["eval_generator"] = args.generator
    if sched:
        sections["schedule"] = sched
    cfg = apply_overrides(cfg.replace(**sections), args.set)
    if args.resume:
        out = args.out
        if not (out / "checkpoint.json").is_file():
            raise FileNotFoundError(f"--resume: no checkpoint.json in {out}")
    else:
        env = f"{cfg.env.generator}-{cfg.env.width}x{cfg.env.height}"
        out = new_run_dir(
            args.out,
            env,
            cfg.preset,
            cfg.schedule.seed,
            ("model.json", "checkpoint.json") if vectorised else ("checkpoint.json",),
            "pass --resume to continue it",
        )
    with run_lock(out):  # a second run on this directory is refused at once
        if vectorised:
            from ..training.dqn_vec import train as train_vec

            result = train_vec(
                cfg,
                out,
                resume=args.resume,
                device=args.device or "cpu",
                progress=not args.no_progress,
                command=_command_line(args, cfg),
            )
        else:
            result = train(
                cfg,
                out,
                resume=args.resume,
                device=args.device or "cpu",
                progress=not args.no_progress,
            )
    last = result.evals[-1] if result.evals else None
    if vectorised and result.evals:
        last = max(result.evals, key=lambda row: row["pe"])
    written = "checkpoint and best model written" if vectorised else "checkpoint written"
    status = f"interrupted, {written}" if result.interrupted else "done"
    line = f"{status}: {result.step} steps in {result.seconds:.0f} s"
    if last:
        where = cfg.schedule.eval_benchmark or (
            f"held-out {cfg.schedule.eval_generator or cfg.env.generator} sequences"
        )
        best = "best " if vectorised else ""
        line += f"; {best}validation PE {last['pe']:.4f} on {where}"
        if vectorised:
            line += f" at step {last['step']}"
    print(line)
    print(f"run directory: {out}")
    return 130 if result.interrupted else 0


def _command_line(args: argparse.Namespace, cfg) -> str:
    """The ``deeppack train`` command that makes this run again (recorded in ``model.json``)."""
    parts = ["deeppack train --preset", args.preset, f"--bin {cfg.env.width}x{cfg.env.height}"]
    parts += [f"--steps {cfg.schedule.total_steps}", f"--seed {cfg.schedule.seed}"]
    if args.generator:
        parts.append(f"--generator {args.generator}")
    if args.rotation:
        parts.append("--rotation")
    parts += [f"--set {pair}" for pair in args.set]
    if args.threads:
        parts.append(f"--threads {args.threads}")
    return " ".join(parts)
