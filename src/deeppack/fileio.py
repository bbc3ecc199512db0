"""Atomic file writes (no torch needed): a temporary file in the same folder, then os.replace;
and the checks that keep an output path from replacing a user's files."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file and ``os.replace`` (fsync'd, mode 0644).

    A reader never sees a half-written file; on any error the temporary file is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def fresh_dir(prefix: str, root: str | Path = "runs") -> Path:
    """A folder name that does not exist yet: ``root/PREFIX-YYYYmmdd-HHMMSS`` (``-2``, ``-3``
    ... appended when taken). Not created here. The default output of quick runs, so they never
    write over a user's (or the project's shipped) files."""
    base = Path(root) / f"{prefix}-{time.strftime('%Y%m%d-%H%M%S')}"
    path, k = base, 1
    while path.exists():
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    return path


def check_out_dir(path: str | Path, force: bool = False, flag: str = "--out") -> Path:
    """``path`` as an output folder that may be written: missing or empty, or any folder with
    ``force``. Checked before the work starts, so a refusal loses nothing.

    Raises:
        ValueError: ``path`` is a file, or a non-empty folder and ``force`` is false.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{flag} {path} is a file, not a folder")
    if path.is_dir() and not force and any(path.iterdir()):
        raise ValueError(
            f"{flag} {path} is not empty; pass --force to write into it "
            "(files of the same names are replaced)"
        )
    return path


def check_out_file(path: str | Path, force: bool = False, flag: str = "--out") -> Path:
    """``path`` as an output file that may be written: missing, or existing with ``force``.

    Raises:
        ValueError: ``path`` is a folder, or exists and ``force`` is false.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{flag} {path} is a folder, not a file")
    if path.exists() and not force:
        raise ValueError(f"{flag} {path} already exists; pass --force to replace it")
    return path


def free_name(path: str | Path) -> Path:
    """``path`` when nothing is there, else the first free ``STEM-2.SUFFIX``, ``STEM-3...``: a
    default output name that never replaces a file from an earlier run."""
    path = Path(path)
    k = 1
    candidate = path
    while candidate.exists():
        k += 1
        candidate = path.with_name(f"{path.stem}-{k}{path.suffix}")
    return candidate
