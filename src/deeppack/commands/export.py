"""``deeppack export``: a trained agent as a file another runtime reads (ONNX)."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "export a trained agent (a shipped model or a model path) to ONNX, for onnx:PATH"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "model", metavar="MODEL", help="a shipped model's name (10x10, paper-5x5) or a model path"
    )
    parser.add_argument(
        "--onnx",
        type=Path,
        required=True,
        metavar="OUT.onnx",
        help="the ONNX file to write; run it with --policy onnx:OUT.onnx",
    )
    parser.add_argument(
        "--symmetry",
        choices=("none", "transpose", "flips", "d4"),
        help="a strong model's frames V is averaged over (default: the model's own)",
    )
    parser.add_argument("--force", action="store_true", help="replace OUT.onnx if it exists")


def run(args: argparse.Namespace) -> int:
    from ..agents.onnx_export import export_onnx
    from ..cli import CLIError

    try:
        out = export_onnx(args.model, args.onnx, force=args.force, symmetry=args.symmetry)
    except ImportError as exc:  # a DQN model without torch, or no onnx / onnxruntime
        raise CLIError(str(exc).splitlines()[0]) from None
    from ..agents.onnx_policy import load_onnx

    policy = load_onnx(out)
    print(
        f"wrote {out} ({out.stat().st_size} bytes): {policy.spec.kind} {args.model}, "
        f"{policy.spec.width} x {policy.spec.height}; run it with --policy onnx:{out}"
    )
    return 0
