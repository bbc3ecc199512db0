"""One module per CLI verb: ``HELP``, ``add_arguments(parser)``, ``run(args) -> int``; and the
few argument types and error wrappers the verbs share."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any, TypeVar

from ..types import parse_size

T = TypeVar("T")


def size_arg(name: str, number: type = int) -> Callable[[str], tuple]:
    """An argparse ``type=`` for a ``WxH`` flag, via :func:`deeppack.types.parse_size`."""

    def parse(text: str) -> tuple:
        try:
            return parse_size(text, name, number)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = name.lstrip("-").replace("-", "_")  # argparse names the type in errors
    return parse


def with_extra_hint(fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """Call ``fn``; a missing OR-Tools or matplotlib becomes a one-line error naming ``[eval]``."""
    from ..cli import CLIError

    try:
        return fn(*args, **kwargs)
    except ModuleNotFoundError as exc:
        root = (exc.name or "").split(".")[0]
        if root in ("ortools", "matplotlib"):
            raise CLIError(
                f"missing optional dependency {root!r}; "
                "install it with: pip install 'deeppack[eval]'"
            ) from None
        raise
