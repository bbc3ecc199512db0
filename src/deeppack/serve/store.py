"""The service's durable log: SQLite in WAL mode, ``synchronous=FULL``.

One writer thread owns the writing connection. Requests hand it their statements
(:meth:`Store.submit`) and wait for the returned future; the thread takes every request waiting
at that moment, runs them in one transaction and commits it (an fsync of the WAL) before it
resolves any of their futures. So an answer is sent only after its placement is on disk, and
concurrent requests share one fsync (group commit). A statement that fails rolls the group back
and the group is retried one request at a time, so one bad request fails alone.
"""

from __future__ import annotations

import asyncio
import concurrent.futures as cf
import contextlib
import queue
import sqlite3
import threading
from pathlib import Path

SCHEMA = """
CREATE TABLE IF NOT EXISTS bins (
    id TEXT PRIMARY KEY,
    width INTEGER NOT NULL,
    height INTEGER NOT NULL,
    policy TEXT NOT NULL,
    rotation INTEGER NOT NULL,
    created REAL NOT NULL,
    calibration TEXT,
    reference BLOB,
    items TEXT NOT NULL DEFAULT 'rect'
);
CREATE TABLE IF NOT EXISTS steps (
    bin_id TEXT NOT NULL,
    step INTEGER NOT NULL,
    answer TEXT NOT NULL,
    idem_key TEXT,
    req_hash TEXT,
    PRIMARY KEY (bin_id, step)
);
CREATE UNIQUE INDEX IF NOT EXISTS steps_key ON steps (bin_id, idem_key)
    WHERE idem_key IS NOT NULL;
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""
VERSION = "2"
"""Version 2 added ``bins.items`` (``'rect'`` or ``'polyomino'``); a version-1 database is
migrated in place when opened (its bins are rectangle bins). A step's answer (``steps.answer``,
JSON) holds a posted mask under ``"mask"``, so the steps table did not change."""

Statement = tuple[str, tuple]


def _check_ours(path: Path) -> None:
    """A ``ValueError`` unless ``path`` is a database this server wrote (read-only check)."""
    try:
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            names = {r[0] for r in conn.execute("SELECT name FROM sqlite_master")}
        finally:
            conn.close()
    except sqlite3.DatabaseError as exc:
        raise ValueError(f"--db {path}: not a deeppack serve database ({exc})") from None
    if not {"bins", "steps", "meta"} <= names:
        raise ValueError(
            f"--db {path}: a SQLite database, but not one of deeppack serve's; "
            "give a new file name (it is created)"
        )


def connect(path: str | Path) -> sqlite3.Connection:
    """A connection in WAL mode with synchronous commits (autocommit; transactions explicit)."""
    conn = sqlite3.connect(str(path), isolation_level=None, check_same_thread=False, timeout=30)
    conn.execute("PRAGMA journal_mode=WAL")
    conn.execute("PRAGMA synchronous=FULL")
    return conn


class Store:
    """The log of one ``--db``: bins, their steps (every answer) and idempotency keys."""

    def __init__(self, path: str | Path, max_group: int = 256) -> None:
        self.path = Path(path)
        if self.path.exists() and self.path.stat().st_size > 0:
            _check_ours(self.path)  # never add tables to (or change the mode of) another file
        try:
            self.conn = connect(self.path)
            self.conn.executescript(SCHEMA)
            row = self.conn.execute("SELECT value FROM meta WHERE key='version'").fetchone()
        except sqlite3.DatabaseError as exc:
            raise ValueError(f"--db {path}: not a deeppack serve database ({exc})") from None
        if row is None:
            self.conn.execute("INSERT INTO meta VALUES ('version', ?)", (VERSION,))
        elif row[0] == "1":
            try:
                self._migrate_1_to_2()
            except sqlite3.Error as exc:
                raise ValueError(f"--db {path}: cannot migrate it to version 2 ({exc})") from None
        elif row[0] != VERSION:
            raise ValueError(f"--db {path}: database version {row[0]}, this server reads {VERSION}")
        self.max_group = max_group
        self.commits = 0
        """Transactions committed (fewer than requests when they were grouped)."""
        self._q: queue.Queue = queue.Queue()
        self._thread = threading.Thread(target=self._writer, name="deeppack-db", daemon=True)
        self._thread.start()

    def _migrate_1_to_2(self) -> None:
        """Add ``bins.items`` (every existing bin a rectangle bin), in one transaction."""
        c = self.conn
        c.execute("BEGIN IMMEDIATE")
        try:
            cols = {r[1] for r in c.execute("PRAGMA table_info(bins)")}
            if "items" not in cols:
                c.execute("ALTER TABLE bins ADD COLUMN items TEXT NOT NULL DEFAULT 'rect'")
            c.execute("UPDATE meta SET value = '2' WHERE key = 'version'")
            c.execute("COMMIT")
        except sqlite3.Error:
            c.execute("ROLLBACK")
            raise

    # -------------------------------------------------------------- reading (at start-up)
    def load(self) -> list[tuple[dict, list[tuple[str, str | None, str | None]]]]:
        """Every bin as ``(row, [(answer JSON, key, hash), ...])`` in creation and step order."""
        bins = []
        cur = self.conn.execute(
            "SELECT id, width, height, policy, rotation, created, calibration, reference, items "
            "FROM bins ORDER BY created, id"
        )
        cols = [d[0] for d in cur.description]
        rows = [dict(zip(cols, r, strict=True)) for r in cur.fetchall()]
        steps: dict[str, list] = {r["id"]: [] for r in rows}
        for bin_id, answer, key, digest in self.conn.execute(
            "SELECT bin_id, answer, idem_key, req_hash FROM steps ORDER BY bin_id, step"
        ):
            if bin_id in steps:
                steps[bin_id].append((answer, key, digest))
        for r in rows:
            bins.append((r, steps[r["id"]]))
        return bins

    # -------------------------------------------------------------- writing
    def submit(self, statements: list[Statement]) -> cf.Future:
        """Queue ``statements`` as one unit; the future resolves once they are committed."""
        fut: cf.Future = cf.Future()
        self._q.put((statements, fut))
        return fut

    def submit_async(self, statements: list[Statement]) -> asyncio.Future:
        """:meth:`submit` for a coroutine: an asyncio future of the running loop, settled with
        the rest of its group by one call into the loop (not one wake-up per request)."""
        fut = asyncio.get_running_loop().create_future()
        self._q.put((statements, fut))
        return fut

    def close(self) -> None:
        self._q.put(None)
        self._thread.join(timeout=10)
        self.conn.close()

    def _writer(self) -> None:
        while True:
            first = self._q.get()
            if first is None:
                return
            group = [first]
            while len(group) < self.max_group:
                try:
                    nxt = self._q.get_nowait()
                except queue.Empty:
                    break
                if nxt is None:
                    self._q.put(None)
                    break
                group.append(nxt)
            try:
                self._run(group)
                _settle(group, None)
            except sqlite3.Error:
                for one in group:  # find the one that failed; the others still commit
                    try:
                        self._run([one])
                        _settle([one], None)
                    except sqlite3.Error as exc:
                        _settle([one], exc)

    def _run(self, group: list) -> None:
        c = self.conn
        c.execute("BEGIN IMMEDIATE")
        try:
            for statements, _ in group:
                for sql, params in statements:
                    c.execute(sql, params)
            c.execute("COMMIT")
        except sqlite3.Error:
            c.execute("ROLLBACK")
            raise
        self.commits += 1


def _settle(group: list, exc: BaseException | None) -> None:
    """Resolve the futures of a committed (or failed) group: thread futures at once, asyncio
    ones by one callback per event loop."""
    loops: dict = {}
    for _, fut in group:
        if isinstance(fut, asyncio.Future):
            loops.setdefault(fut.get_loop(), []).append(fut)
        elif exc is None:
            fut.set_result(None)
        else:
            fut.set_exception(exc)
    for loop, futs in loops.items():
        with contextlib.suppress(RuntimeError):  # a closed loop (shutting down): nobody waits
            loop.call_soon_threadsafe(_resolve, futs, exc)


def _resolve(futs: list, exc: BaseException | None) -> None:
    for f in futs:
        if not f.done():
            if exc is None:
                f.set_result(None)
            else:
                f.set_exception(exc)
