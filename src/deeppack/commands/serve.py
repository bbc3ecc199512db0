"""``deeppack serve``: the packing service (HTTP API v1 and a live web view, ``[serve]`` extra)."""

from __future__ import annotations

import argparse
import gc
import ipaddress
import os
import socket
from pathlib import Path

HELP = "run the packing service: an HTTP API that keeps each bin's state, and a live web view"

LOOPBACK_NAMES = ("localhost", "localhost.localdomain", "ip6-localhost")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on (127.0.0.1)")
    parser.add_argument("--port", type=int, default=8000, help="TCP port (default 8000)")
    parser.add_argument(
        "--db",
        type=Path,
        default=Path("deeppack-serve.db"),
        help="SQLite database of the bins (default ./deeppack-serve.db; created when missing, "
        "reopened after a restart)",
    )
    parser.add_argument(
        "--token-file",
        type=Path,
        default=None,
        help="file holding the bearer token clients must send (else the DEEPPACK_TOKEN "
        "environment variable)",
    )
    parser.add_argument(
        "--no-auth",
        action="store_true",
        help="serve without a token (only on a loopback --host)",
    )
    parser.add_argument("--access-log", action="store_true", help="log every request")


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an address or name) is a loopback address."""
    if host.lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def read_token(args: argparse.Namespace) -> str | None:
    """The token from ``--token-file`` or ``DEEPPACK_TOKEN``; ``None`` with ``--no-auth``."""
    from ..cli import CLIError

    if args.no_auth:
        if args.token_file is not None:
            raise CLIError("give --token-file or --no-auth, not both")
        if not is_loopback(args.host):
            raise CLIError(
                f"--no-auth is only allowed on a loopback --host (127.0.0.1, ::1), not {args.host}"
            )
        return None
    if args.token_file is not None:
        try:
            text = args.token_file.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise CLIError(f"cannot read --token-file {args.token_file}: {exc}") from None
        where = f"--token-file {args.token_file}"
    else:
        text = os.environ.get("DEEPPACK_TOKEN", "")
        where = "DEEPPACK_TOKEN"
        if not text:
            raise CLIError(
                "no token: give --token-file PATH or set DEEPPACK_TOKEN (or --no-auth on a "
                "loopback --host)"
            )
    token = text.strip()
    if not token or any(c.isspace() for c in token) or not token.isprintable():
        raise CLIError(f"{where}: the token must be one word of printable characters")
    return token


def run(args: argparse.Namespace) -> int:
    from ..cli import CLIError

    if not 1 <= args.port <= 65535:
        raise CLIError(f"--port must be in 1 .. 65535, got {args.port}")
    token = read_token(args)
    if args.db.is_dir():
        raise CLIError(f"--db {args.db} is a directory")
    if not args.db.parent.resolve().is_dir():
        raise CLIError(f"--db {args.db}: the folder {args.db.parent} does not exist")
    try:
        import fastapi  # noqa: F401
        import multipart  # noqa: F401
        import uvicorn
    except ModuleNotFoundError as exc:
        raise CLIError(
            f"missing optional dependency {exc.name!r}; install it with: "
            "pip install 'deeppack[serve]'"
        ) from None
    from ..serve.app import create_app

    app = create_app(args.db, token)
    n = len(app.service.bins)
    # Everything loaded so far (torch, the models, the bins replayed from the database) lives as
    # long as the server: out of the cycle collector's sight, a full collection no longer walks
    # it mid-request (one took 50-190 ms in the load test before).
    gc.collect()
    gc.freeze()
    try:  # refuse a taken port in one line, before uvicorn logs a traceback
        fam = socket.AF_INET6 if ":" in args.host else socket.AF_INET
        with socket.socket(fam, socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((args.host, args.port))
    except OSError as exc:
        raise CLIError(f"cannot listen on {args.host}:{args.port}: {exc.strerror}") from None
    print(
        f"deeppack serve: http://{args.host}:{args.port}/ (API /v1, docs /docs; db {args.db}, "
        f"{n} bins; auth {'off' if token is None else 'bearer token'})",
        flush=True,
    )
    uvicorn.run(
        app,
        host=args.host,
        port=args.port,
        log_level="warning",
        access_log=args.access_log,
        timeout_graceful_shutdown=5,
    )
    return 0
