"""The dull parts every trainer shares, in one place.

- :func:`run_name` / :func:`new_run_dir`: run directories named ``{env}__{exp}__{seed}__{time}``
  as CleanRL names them (``env`` is the generator and bin, ``exp`` the preset);
- :class:`RunLog`: ``metrics.csv`` (one row per log point), ``eval.csv`` (one per validation),
  TensorBoard scalars under ``tb/`` (when tensorboard is installed) and ``curves.png`` (loss and
  packing efficiency against decisions, drawn by :func:`deeppack.plots.training_curves`);
- :class:`SigintFlag`: Ctrl-C sets a flag the loop reads, so a run ends cleanly;
- :func:`progress_bar`: the tqdm progress bar (rate and ETA);
- :func:`apply_overrides`: the one ``--set KEY=VALUE`` parser, over nested dataclasses, for every
  trainer's config.

Nothing here imports torch or a trainer.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json
import math
import os
import re
import signal
import threading
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from ..fileio import atomic_write_bytes

C = TypeVar("C")


# ---------------------------------------------------------------------- run directories
def run_name(env: str, exp: str, seed: int, stamp: str | None = None) -> str:
    """``{env}__{exp}__{seed}__{time}`` (CleanRL's run name), with characters that do not belong
    in a file name (``/``, ``:``, ``,``, ...) replaced by ``_``."""
    stamp = stamp or time.strftime("%Y%m%d-%H%M%S")
    return "__".join(re.sub(r"[^A-Za-z0-9._=+-]", "_", str(p)) for p in (env, exp, seed, stamp))


def new_run_dir(
    out: str | Path | None,
    env: str,
    exp: str,
    seed: int,
    holds: Sequence[str],
    hint: str = "pass another --out",
) -> Path:
    """``out``, or ``runs/`` + :func:`run_name`; a directory that already holds one of the files
    ``holds`` (a finished or resumable run) is refused with a ``ValueError`` ending in
    ``hint``."""
    path = Path(out) if out is not None else Path("runs") / run_name(env, exp, seed)
    for name in holds:
        if (path / name).is_file():
            raise ValueError(f"{path} already holds a run ({name}); {hint}")
    return path


LOCK_NAME = ".deeppack.lock"
"""The lock file a run holds in its directory while it writes there."""


_HELD: dict[str, list[int]] = {}  # resolved run dir -> [lock fd, depth], this process's locks


@contextlib.contextmanager
def run_lock(run_dir: str | Path) -> Any:
    """Hold ``run_dir``'s lock (``.deeppack.lock``, an exclusive ``flock``) for the block: a run
    in another process on the same directory is refused at once with a ``ValueError``, never
    queued. Re-entrant within a process (the CLI holds it around a trainer whose
    :class:`RunLog` takes it too). The lock goes with the process, so a killed run leaves no
    stale lock."""
    path = Path(run_dir)
    path.mkdir(parents=True, exist_ok=True)
    key = str(path.resolve())
    if key in _HELD:
        _HELD[key][1] += 1
        try:
            yield path
        finally:
            _HELD[key][1] -= 1
        return
    fd = os.open(path / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            import fcntl

            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except ImportError:  # not POSIX: no lock, as before
            pass
        except OSError:
            other = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            raise ValueError(
                f"{path} is in use by another run (pid {other}); wait for it or pass another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        _HELD[key] = [fd, 1]
        try:
            yield path
        finally:
            _HELD.pop(key, None)
    finally:
        os.close(fd)


# ---------------------------------------------------------------------- logs
def write_csv(path: Path, rows: Sequence[dict[str, Any]], fields: Sequence[str]) -> None:
    """Write ``rows`` as CSV atomically (a temporary file unique to this writer, then a rename);
    extra keys dropped."""
    buf = io.StringIO(newline="")
    writer = csv.DictWriter(buf, fieldnames=list(fields), extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_bytes(path, buf.getvalue().encode())


def tensorboard(run_dir: Path) -> Any:
    """A TensorBoard ``SummaryWriter`` on ``run_dir/tb`` when tensorboard is installed, else
    ``None``."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except (ImportError, ModuleNotFoundError):
        return None
    return SummaryWriter(str(run_dir / "tb"))


class RunLog:
    """The logs of one run directory: ``metrics.csv``, ``eval.csv``, ``tb/`` and ``curves.png``.

    Args:
        run_dir: the directory (created); locked (:func:`run_lock`) until :meth:`close`.
        metric_fields: the columns of ``metrics.csv``; rows need ``step``, ``loss`` and
            ``recent_pe`` for the curves.
        eval_fields: the columns of ``eval.csv``; rows need ``step`` and ``eval_key``.
        title: the title of ``curves.png``.
        eval_key: the validation figure's key (logged to TensorBoard as ``eval/pe``).
        metrics, evals: rows already logged (a resumed run's).
    """

    def __init__(
        self,
        run_dir: str | Path,
        metric_fields: Sequence[str],
        eval_fields: Sequence[str],
        title: str,
        eval_key: str = "pe",
        metrics: Iterable[dict[str, Any]] = (),
        evals: Iterable[dict[str, Any]] = (),
    ) -> None:
        self.run_dir = Path(run_dir)
        self._lock = run_lock(self.run_dir)  # refuses a directory another run writes, at once
        self._lock.__enter__()
        self.metric_fields, self.eval_fields = tuple(metric_fields), tuple(eval_fields)
        self.title, self.eval_key = title, eval_key
        self.metrics: list[dict[str, Any]] = list(metrics)
        self.evals: list[dict[str, Any]] = list(evals)
        self.tb = tensorboard(self.run_dir)

    def metric(self, row: dict[str, Any], scalars: Iterable[str] = ()) -> None:
        """Append a row to ``metrics.csv``; the keys in ``scalars`` go to TensorBoard as
        ``train/KEY`` at ``row["step"]``."""
        self.metrics.append(row)
        write_csv(self.run_dir / "metrics.csv", self.metrics, self.metric_fields)
        if self.tb is not None:
            for key in scalars:
                self.tb.add_scalar(f"train/{key}", row[key], row["step"])

    def evaluation(self, row: dict[str, Any]) -> None:
        """Append a validation row to ``eval.csv`` (and ``eval/pe`` to TensorBoard)."""
        self.evals.append(row)
        write_csv(self.run_dir / "eval.csv", self.evals, self.eval_fields)
        if self.tb is not None:
            self.tb.add_scalar("eval/pe", row[self.eval_key], row["step"])

    def write(self) -> None:
        """Rewrite both CSV files and ``curves.png`` (:func:`deeppack.plots.training_curves`;
        skipped without matplotlib or before the first row)."""
        write_csv(self.run_dir / "metrics.csv", self.metrics, self.metric_fields)
        write_csv(self.run_dir / "eval.csv", self.evals, self.eval_fields)
        if not self.metrics:
            return
        try:
            from ..plots import training_curves

            training_curves(
                self.run_dir / "curves.png", self.metrics, self.evals, self.title, self.eval_key
            )
        except ModuleNotFoundError as exc:
            if exc.name != "matplotlib":
                raise

    def close(self) -> None:
        """:meth:`write`, then close TensorBoard and release the directory's lock."""
        try:
            self.write()
            if self.tb is not None:
                self.tb.close()
        finally:
            if self._lock is not None:
                self._lock.__exit__(None, None, None)
                self._lock = None


# ---------------------------------------------------------------------- Ctrl-C, progress
class SigintFlag:
    """While active (``with``), Ctrl-C sets :attr:`raised` instead of raising, so the loop ends
    at a point of its choosing. Only the main thread can install the handler; elsewhere the flag
    is inert."""

    def __init__(self) -> None:
        self.raised = False
        self._previous: Any = None

    def __enter__(self) -> SigintFlag:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        self.raised = True

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def progress_bar(enabled: bool, total: int | None, initial: int = 0, unit: str = "step") -> Any:
    """A tqdm bar (counts, rate and ETA once ``total`` is known); disabled when not
    ``enabled``. A postfix value not measured yet (``nan``: no loss before the first update, no
    validation before the first one) shows as ``-``."""
    from tqdm.auto import tqdm

    class Bar(tqdm):  # type: ignore[misc, valid-type]
        def set_postfix(
            self, ordered_dict: Any = None, refresh: bool = True, **kwargs: Any
        ) -> None:
            kwargs = {k: _unmeasured(v) for k, v in kwargs.items()}
            super().set_postfix(ordered_dict, refresh=refresh, **kwargs)

    return Bar(total=total, initial=initial, disable=not enabled, unit=unit, dynamic_ncols=True)


def _unmeasured(value: Any) -> Any:
    """``"-"`` for a NaN (a float or its formatted text), else ``value``."""
    if isinstance(value, float) and math.isnan(value):
        return "-"
    if isinstance(value, str) and value.strip().lower() == "nan":
        return "-"
    return value


# ---------------------------------------------------------------------- --set KEY=VALUE
def apply_overrides(cfg: C, pairs: Iterable[str]) -> C:
    """A copy of the dataclass ``cfg`` with ``--set KEY=VALUE`` overrides applied.

    ``KEY`` is a dotted path through nested dataclasses (``dqn.batch_size``, ``net.hidden``,
    ``warm_episodes``); ``VALUE`` is JSON (``3``, ``1e-4``, ``true``, ``[64, 32]``) or a bare
    string. A value is checked against the field's current type: ints stay ints, a float field
    takes an int, a tuple field takes a JSON list.

    Raises:
        ValueError: one line naming the pair, for a missing ``=``, an unknown key (with the known
            keys) or a value of the wrong type.
    """
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"--set expects KEY=VALUE, got {pair!r}")
        try:
            value: Any = json.loads(text)
        except json.JSONDecodeError:
            value = text  # a bare string
        cfg = _set_path(cfg, key.split("."), value, key)
    return cfg


def override_keys(cfg: Any, prefix: str = "") -> list[str]:
    """Every key :func:`apply_overrides` accepts for ``cfg`` (nested fields dotted)."""
    keys = []
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value):
            keys += override_keys(value, f"{prefix}{f.name}.")
        else:
            keys.append(prefix + f.name)
    return keys


def _set_path(obj: Any, path: list[str], value: Any, key: str) -> Any:
    names = {f.name for f in dataclasses.fields(obj)}
    head = path[0]
    if head not in names:
        known = ", ".join(override_keys(obj))
        raise ValueError(f"--set: unknown key {key!r} for {type(obj).__name__} (known: {known})")
    current = getattr(obj, head)
    if dataclasses.is_dataclass(current):
        if len(path) == 1:
            known = ", ".join(override_keys(current, f"{head}."))
            raise ValueError(f"--set: {key!r} is a section; set one of its fields ({known})")
        return dataclasses.replace(obj, **{head: _set_path(current, path[1:], value, key)})
    if len(path) > 1:
        raise ValueError(f"--set: unknown key {key!r} ({head!r} has no fields)")
    return dataclasses.replace(obj, **{head: _coerce(current, value, key)})


def _coerce(current: Any, value: Any, key: str) -> Any:
    def bad() -> ValueError:
        kind = type(current).__name__
        return ValueError(f"--set: {key} takes {kind} values (now {current!r}), got {value!r}")

    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise bad()
        return value
    if isinstance(current, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad()
        return value
    if isinstance(current, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad()
        if not math.isfinite(value):
            raise ValueError(f"--set: {key} must be a finite number, got {value!r}")
        return float(value)
    if isinstance(current, str):
        return value if isinstance(value, str) else json.dumps(value)
    if isinstance(current, tuple):
        if not isinstance(value, list):
            raise bad()
        return tuple(value)
    return value


def crossed(prev: int, now: int, interval: int) -> bool:
    """Whether a multiple of ``interval`` lies in ``(prev, now]`` (never for ``interval <= 0``):
    when a step counter that moved from ``prev`` to ``now`` is due to log, validate or save."""
    return interval > 0 and now // interval > prev // interval
