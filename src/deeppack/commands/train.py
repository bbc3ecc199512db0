"""``deeppack train``: train a Double-DQN agent from a preset, with checkpoints and curves."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

HELP = "train an agent: the strong afterstate-value agent (default) or the paper's Double DQN"


def _bin(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--bin must look like 5x5, got {text!r}") from None
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError(f"--bin sides must be positive, got {text!r}")
    return w, h


# The CLI's default preset: the strong agent (issue 6). ``--resume`` without ``--preset`` continues
# a Double-DQN run with its own saved config.
CLI_DEFAULT_PRESET = "strong"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--bin", type=_bin, default=None, help="bin size WxH (default 5x5, or the resumed run's)"
    )
    parser.add_argument(
        "--generator", default=None, help="training item generator (default: the preset's)"
    )
    parser.add_argument(
        "--preset",
        default=None,
        help=f"named config: {CLI_DEFAULT_PRESET} (default) or paper; with --resume, the run's own",
    )
    parser.add_argument("--steps", type=int, default=None, help="environment steps to train")
    parser.add_argument("--seed", type=int, default=None, help="run seed (default: the preset's)")
    parser.add_argument(
        "--out", type=Path, default=None, help="run directory (default runs/NAME__SEED__TIME)"
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its checkpoint, with its saved config (options "
        "given here override it; only schedule values may change)",
    )
    parser.add_argument("--device", default="cpu", help="cpu (default) or cuda")
    parser.add_argument("--eval-interval", type=int, default=None, help="steps between validations")
    parser.add_argument(
        "--checkpoint-interval", type=int, default=None, help="steps between checkpoints"
    )
    parser.add_argument(
        "--threads", type=int, default=1, help="torch CPU threads (default 1, deterministic)"
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.FIELD=JSON",
        help="override any config value, e.g. --set dqn.batch_size=32 --set optim.lr=1e-4",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def _overrides(pairs: list[str]) -> dict[str, dict]:
    out: dict[str, dict] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        section, dot, name = key.partition(".")
        if not sep or not dot:
            raise ValueError(f"--set expects SECTION.FIELD=VALUE, got {pair!r}")
        try:
            parsed = json.loads(value)
        except json.JSONDecodeError:
            parsed = value  # a bare string
        out.setdefault(section, {})[name] = parsed
    return out


def run(args: argparse.Namespace) -> int:
    bin_given = args.bin is not None
    if not bin_given:
        args.bin = (5, 5)
    if args.preset is None:
        args.preset = "paper" if args.resume else CLI_DEFAULT_PRESET
    if args.preset == "strong":  # the strong agent (issue 6) has its own trainer
        from ..train_strong import run_from_cli

        return run_from_cli(args)
    import torch

    from ..agents.dqn.checkpoint import CHECKPOINT_FORMAT, read_json
    from ..agents.dqn.config import TrainConfig, make_config
    from ..train import train

    torch.set_num_threads(max(1, args.threads))
    W, H = args.bin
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
    sched = {}
    for key, value in (
        ("total_steps", args.steps),
        ("seed", args.seed),
        ("eval_interval", args.eval_interval),
        ("checkpoint_interval", args.checkpoint_interval),
    ):
        if value is not None:
            sched[key] = value
    if sched:
        sections["schedule"] = sched
    for section, values in _overrides(args.set).items():
        sections.setdefault(section, {}).update(values)
    try:
        cfg = cfg.replace(**sections)
    except TypeError as exc:
        raise ValueError(f"bad config override: {exc}") from None
    out = args.out
    if out is None:
        if args.resume:
            raise ValueError("--resume needs --out DIR, the run to continue")
        stamp = time.strftime("%Y%m%d-%H%M%S")
        out = (
            Path("runs")
            / f"{cfg.preset}-{W}x{H}__{cfg.env.generator}__{cfg.schedule.seed}__{stamp}"
        )
    if args.resume and not (out / "checkpoint.json").is_file():
        raise FileNotFoundError(f"--resume: no checkpoint.json in {out}")
    if not args.resume and (out / "checkpoint.json").is_file():
        raise ValueError(f"{out} already holds a run; pass --resume to continue it")
    result = train(cfg, out, resume=args.resume, device=args.device, progress=not args.no_progress)
    last = result.evals[-1] if result.evals else None
    status = "interrupted, checkpoint written" if result.interrupted else "done"
    line = f"{status}: {result.step} steps in {result.seconds:.0f} s"
    if last:
        where = cfg.schedule.eval_benchmark or "held-out training sequences"
        line += f"; validation PE {last['pe']:.4f} on {where}"
    print(line)
    print(f"run directory: {out}")
    return 130 if result.interrupted else 0
