"""The service's log and its in-memory bins, in process (no HTTP).

Pins: concurrent writes share commits (fewer transactions than requests) and each resolves only
once committed; a failing statement fails alone; a request cancelled while it waits for its
commit still applies it, so memory and database agree and the next item continues the bin.
"""

from __future__ import annotations

import asyncio
import json
import sqlite3
import threading

import pytest

pytest.importorskip("fastapi")

from deeppack.serve.app import Service  # noqa: E402
from deeppack.serve.bins import Bin  # noqa: E402
from deeppack.serve.store import Store  # noqa: E402


def test_store__concurrent_writes_share_commits_and_resolve_after_them(tmp_path):
    store = Store(tmp_path / "s.db")

    async def main() -> list:
        futs = [
            store.submit_async([("INSERT INTO meta VALUES (?, ?)", (f"k{i}", "v"))])
            for i in range(200)
        ]
        await asyncio.gather(*futs)
        return futs

    futs = asyncio.run(main())
    assert all(f.done() and f.exception() is None for f in futs)
    assert store.commits < 200
    store.close()
    conn = sqlite3.connect(tmp_path / "s.db")
    assert conn.execute("SELECT count(*) FROM meta WHERE key LIKE 'k%'").fetchone()[0] == 200
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_store__a_failing_statement_fails_alone(tmp_path):
    store = Store(tmp_path / "s.db")

    async def main() -> list:
        good = [
            store.submit_async([("INSERT INTO meta VALUES (?, 'v')", (f"g{i}",))]) for i in range(5)
        ]
        bad = store.submit_async([("INSERT INTO no_such_table VALUES (1)", ())])
        return await asyncio.gather(*good, bad, return_exceptions=True)

    out = asyncio.run(main())
    assert out[:5] == [None] * 5 and isinstance(out[5], sqlite3.Error)
    store.close()
    conn = sqlite3.connect(tmp_path / "s.db")
    assert conn.execute("SELECT count(*) FROM meta WHERE key LIKE 'g%'").fetchone()[0] == 5


def test_service__a_cancelled_request_still_applies_its_commit(tmp_path):
    db = tmp_path / "s.db"

    async def main() -> tuple:
        svc = Service(db)
        b = Bin("b1", 10, 10, "first-fit", created=1.0)
        b.lock = asyncio.Lock()
        await svc.write(
            [
                (
                    "INSERT INTO bins (id, width, height, policy, rotation, created) "
                    "VALUES (?, ?, ?, ?, ?, ?)",
                    (b.id, 10, 10, "first-fit", 0, 1.0),
                )
            ]
        )
        svc.bins[b.id] = b
        gate = threading.Event()
        run = svc.store._run

        def held(group: list) -> None:  # the commit waits until the request is cancelled
            gate.wait(10)
            run(group)

        svc.store._run = held
        task = asyncio.create_task(svc.place(b.id, 3, 2, None))
        for _ in range(5):  # into the wait for the commit, then cancel it there
            await asyncio.sleep(0)
        assert task.cancel()
        gate.set()
        with pytest.raises(asyncio.CancelledError):
            await task
        text, _ = await svc.place(b.id, 1, 1, None)
        svc.store.close()
        return b, json.loads(text)

    b, second = asyncio.run(main())
    assert [json.loads(a)["step"] for a in b.history] == [1, 2] and second["step"] == 2
    rows = sqlite3.connect(db).execute("SELECT step, answer FROM steps ORDER BY step").fetchall()
    assert [a for _, a in rows] == b.history
