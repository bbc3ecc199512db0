"""Where independent pieces of work run: in this process, this machine's processes, or Ray.

One small pool for the two users that fan work out: the evaluator (chunks of episodes) and the
strong trainer (the episodes of a round). :class:`TaskPool` keeps its workers alive across calls
of :meth:`TaskPool.map`, so a trainer starts them once per run, not once per round; results come
back in the order the work was given, whatever the backend, so a seeded run gives the same
numbers on one process, a local pool and a Ray cluster.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

BACKENDS = ("local", "ray")
"""``local``: this machine (in-process for one worker, else a process pool); ``ray``: Ray tasks
on the cluster at ``address``, or on a local Ray with ``workers`` CPUs started for the pool."""


def check_backend(backend: str, address: str | None) -> None:
    """One-line errors for an unknown backend, or an address without Ray."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    if address and backend != "ray":
        raise ValueError("an address needs backend='ray'")


def start_ray(workers: int, address: str | None) -> bool:
    """Connect to the Ray cluster at ``address``, or start a local Ray with ``workers`` CPUs,
    unless Ray is already up; ``True`` when this call started it (so the caller shuts it down)."""
    import ray

    if ray.is_initialized():
        return False
    kwargs: dict = {"include_dashboard": False, "log_to_driver": False}
    if address is None:
        kwargs["num_cpus"] = workers
    ray.init(address=address, **kwargs)
    return True


def init_worker() -> None:
    """Workers use one thread each for torch, so that workers do not oversubscribe the cores."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def pool_context() -> Any:
    """The start method of a local pool: the platform's default (fork on Linux, so workers
    see what this process imported), but ``forkserver`` while Ray runs in this process.
    Forking Ray's gRPC threads left a child that crashed with SIGSEGV as it exited (seen in
    ``tests/test_ray_training.py`` on 2026-12-25, a local pool started after ``ray.init``)."""
    ray = sys.modules.get("ray")
    if ray is not None and getattr(ray, "is_initialized", lambda: False)():
        import multiprocessing

        return multiprocessing.get_context("forkserver")
    return None


def _on_worker(fn: Callable, args: tuple) -> Any:
    init_worker()
    return fn(*args)


class TaskPool:
    """``with TaskPool(workers, backend, address) as pool: pool.map(fn, [args, ...])``.

    ``fn`` must be a module-level function and its arguments picklable (they cross processes).
    With ``backend="local"`` and one worker everything runs here, in order.
    """

    def __init__(self, workers: int = 1, backend: str = "local", address: str | None = None):
        check_backend(backend, address)
        if workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self.workers, self.backend, self.address = workers, backend, address or None
        self._executor: ProcessPoolExecutor | None = None
        self._ray_started = False
        self._remote = None

    def __enter__(self) -> TaskPool:
        if self.backend == "ray":
            try:
                import ray
            except ModuleNotFoundError:
                raise ValueError("backend 'ray' needs ray: pip install 'deeppack[ray]'") from None
            self._ray_started = start_ray(self.workers, self.address)
            self._remote = ray.remote(num_cpus=1)(_on_worker)
        elif self.workers > 1:
            self._executor = ProcessPoolExecutor(
                max_workers=self.workers, initializer=init_worker, mp_context=pool_context()
            )
        return self

    def __exit__(self, *exc: object) -> None:
        if self._executor is not None:
            self._executor.shutdown(cancel_futures=True)
            self._executor = None
        if self._ray_started:
            import ray

            ray.shutdown()
            self._ray_started = False

    def imap(self, fn: Callable, arg_list: Sequence[tuple]) -> Iterator[Any]:
        """``fn(*args)`` for each ``args``, yielded in the order given."""
        if self._remote is not None:
            import ray

            refs = [self._remote.remote(fn, args) for args in arg_list]
            for ref in refs:
                yield ray.get(ref)
        elif self._executor is not None:
            futures = [self._executor.submit(fn, *args) for args in arg_list]
            for fut in futures:
                yield fut.result()
        else:
            for args in arg_list:
                yield fn(*args)

    def map(self, fn: Callable, arg_list: Sequence[tuple]) -> list[Any]:
        """``[fn(*args) for args in arg_list]``, run on the pool's workers."""
        return list(self.imap(fn, arg_list))
