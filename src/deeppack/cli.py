"""The ``deeppack`` command line: a thin layer over the library.

Each verb lives in :mod:`deeppack.commands` as a module with ``HELP``, ``add_arguments(parser)``
and ``run(args) -> int``; heavy imports happen inside ``run``. Errors a user can fix (bad input,
missing files, a missing optional extra) print one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# verb -> module under deeppack.commands
COMMANDS: dict[str, str] = {
    "evaluate": "evaluate",
    "reproduce": "reproduce",
    "policies": "policies",
    "benchmarks": "benchmarks",
    "train": "train",
    "pack": "pack",
    "demo": "demo",
    "sweep": "sweep",
    "export": "export",
    "serve": "serve",
}


class CLIError(Exception):
    """An error reported to the user as one line, exit status 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="deeppack", description="Online 2D bin packing with deep reinforcement learning."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for verb, module in COMMANDS.items():
        try:
            mod = importlib.import_module(f"deeppack.commands.{module}")
        except ModuleNotFoundError as exc:
            if exc.name == f"deeppack.commands.{module}":
                continue  # verb not built yet
            raise
        # argparse %-formats help strings, so a literal "%" must be doubled there.
        p = sub.add_parser(verb, help=mod.HELP.replace("%", "%%"), description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print("deeppack: interrupted", file=sys.stderr)
        return 130
    except (CLIError, ValueError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        print(f"deeppack {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        extra = {
            "torch": "train",
            "safetensors": "train",
            "PIL": "vision",
            "matplotlib": "vision",
            "ray": "ray",
            "onnx": "onnx",
            "onnxruntime": "onnx",
            "fastapi": "serve",
            "uvicorn": "serve",
        }
        hint = extra.get((exc.name or "").split(".")[0])
        msg = f"missing optional dependency {exc.name!r}"
        if hint:
            msg += f"; install it with: pip install 'deeppack[{hint}]'"
        print(f"deeppack {args.command}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
