"""Load test of ``deeppack serve``: N concurrent clients, each packing its own bins.

Starts the server (a child process on a free loopback port, a fresh database), runs ``--clients``
asyncio clients for ``--seconds`` (bounded: at most 256 clients and 300 s), and prints the
throughput (answered placements per second), the latency of each placement (p50 / p99, from
sending the request to reading the whole answer), errors, and placements lost, checked two ways:
every answer a client received must be in the server's history of its bin and in the database
(read with sqlite3 after the server stopped), and each client's log must replay through
``transition.step`` to the grids it was answered. A client whose bin is full (or after 60 items)
opens a new bin. Every item carries an ``Idempotency-Key``.

``--kill`` SIGKILLs the server in the middle of the run and starts it again on the same
database; the clients reconnect and retry their unanswered item with the same key, so nothing is
placed twice; the same checks then show that nothing answered was lost.

The clients speak HTTP/1.1 on raw asyncio streams (keep-alive, one connection each) to leave the
shared CPU to the server. ``--mode frames`` posts 640 x 480 depth frames of random scenes (the
synthetic camera, one calibration per bin, the item in cells), as 16-bit PNGs or, with
``--frame-format npy``, as ``.npy`` arrays of uint16 millimetres (no decoding to speak of).

    .venv/bin/python benchmarks/serve_load.py --clients 64 --seconds 20
    .venv/bin/python benchmarks/serve_load.py --clients 64 --seconds 20 --kill
    .venv/bin/python benchmarks/serve_load.py --mode frames --clients 8 --seconds 20
    .venv/bin/python benchmarks/serve_load.py --mode frames --frame-format npy --clients 8
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import json
import os
import platform
import sqlite3
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np

from deeppack import transition
from deeppack.serve.process import ServerProcess
from deeppack.types import ActionCodec, PackState

MAX_CLIENTS = 256
MAX_SECONDS = 300
STEPS_PER_BIN = 60


class Conn:
    """One keep-alive HTTP/1.1 connection on asyncio streams."""

    def __init__(self, port: int, token: str) -> None:
        self.port = port
        self.auth = f"Authorization: Bearer {token}\r\n".encode()
        self.reader: asyncio.StreamReader | None = None
        self.writer: asyncio.StreamWriter | None = None

    async def open(self) -> None:
        self.reader, self.writer = await asyncio.open_connection("127.0.0.1", self.port)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        self.reader = self.writer = None

    async def request(
        self,
        method: str,
        path: str,
        body: bytes = b"",
        ctype: str = "application/json",
        extra: str = "",
    ) -> tuple[int, bytes]:
        if self.writer is None:
            await self.open()
        assert self.reader is not None and self.writer is not None
        head = (
            f"{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: {ctype}\r\n"
            f"Content-Length: {len(body)}\r\n{extra}"
        ).encode()
        self.writer.write(head + self.auth + b"\r\n" + body)
        await self.writer.drain()
        status_line = await self.reader.readuntil(b"\r\n")
        status = int(status_line.split()[1])
        length = 0
        while True:
            line = await self.reader.readuntil(b"\r\n")
            if line == b"\r\n":
                break
            k, _, v = line.partition(b":")
            if k.strip().lower() == b"content-length":
                length = int(v)
        data = await self.reader.readexactly(length)
        return status, data


def multipart(fields: dict[str, str], files: dict[str, bytes]) -> tuple[bytes, str]:
    boundary = uuid.uuid4().hex
    parts = []
    for k, v in fields.items():
        parts.append(
            f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n'.encode()
        )
    for k, v in files.items():
        parts.append(
            f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"; filename="{k}.png"\r\n'
            "Content-Type: image/png\r\n\r\n".encode()
            + v
            + b"\r\n"
        )
    parts.append(f"--{boundary}--\r\n".encode())
    return b"".join(parts), f"multipart/form-data; boundary={boundary}"


def scene_frames(
    n: int, grid: tuple[int, int], seed: int, fmt: str = "png"
) -> tuple[bytes, list[bytes]]:
    """A 640 x 480 empty-bin frame and ``n`` frames of random scenes, as 16-bit PNG bytes or
    (``fmt="npy"``) ``.npy`` bytes of the same uint16 millimetres."""
    import io

    from deeppack.vision.camera import DepthCamera, Scene
    from deeppack.vision.io import write_depth_png
    from deeppack.vision.sim import random_scene

    cam = DepthCamera()  # 640 x 480
    rng = np.random.default_rng(seed)

    def png(depth: np.ndarray) -> bytes:
        with tempfile.NamedTemporaryFile(suffix=".png") as fh:
            write_depth_png(fh.name, depth)
            data = Path(fh.name).read_bytes()
        if fmt == "png":
            return data
        from deeppack.vision.io import read_depth_bytes

        mm = np.nan_to_num(read_depth_bytes(data), nan=0.0).astype(np.uint16)  # the PNG's pixels
        buf = io.BytesIO()
        np.save(buf, mm, allow_pickle=False)
        return buf.getvalue()

    ref = png(cam.render(Scene((600.0, 600.0), []), rng=0))
    frames = [png(cam.render(random_scene(rng, grid=grid, keep=0.4), rng=i + 1)) for i in range(n)]
    return ref, frames


class Client:
    def __init__(self, k: int, args: argparse.Namespace, srv: ServerProcess, shared: dict):
        self.k = k
        self.args = args
        self.srv = srv
        self.shared = shared
        self.rng = np.random.default_rng(1000 + k)
        self.log: dict[str, list[bytes]] = {}  # bin id -> answers received (JSON), in order
        self.latencies: list[float] = []
        self.errors: list[str] = []
        self.retries = 0
        self.conn = Conn(srv.port, srv.token or "")

    async def call(self, method: str, path: str, body: bytes = b"", **kw) -> tuple[int, bytes]:
        """One request; after a dropped connection (the server was killed) reconnect and retry
        the same request until the server is back."""
        while True:
            try:
                if self.conn.port != self.srv.port:
                    self.conn.close()
                    self.conn.port = self.srv.port
                return await self.conn.request(method, path, body, **kw)
            except (OSError, asyncio.IncompleteReadError, ValueError, IndexError):
                self.conn.close()
                self.retries += 1
                if time.monotonic() > self.shared["hard_deadline"]:
                    raise
                await asyncio.sleep(0.05)

    async def new_bin(self) -> str:
        W, H = self.args.size
        status, data = await self.call(
            "POST", "/v1/bins", json.dumps({"width": W, "height": H}).encode()
        )
        if status != 201:
            raise RuntimeError(f"POST /v1/bins: {status} {data[:200]!r}")
        bin_id = json.loads(data)["id"]
        self.log[bin_id] = []
        return bin_id

    async def run(self) -> None:
        W, H = self.args.size
        bin_id = await self.new_bin()
        n = 0
        first_frame = True
        period = 1.0 / self.args.rate if self.args.rate else 0.0
        next_at = time.monotonic() + period * self.rng.random()  # spread the clients' phases
        while time.monotonic() < self.shared["deadline"]:
            if period:
                next_at += period
                await asyncio.sleep(max(0.0, next_at - time.monotonic()))
            w = int(self.rng.integers(1, max(2, W // 2) + 1))
            h = int(self.rng.integers(1, max(2, H // 2) + 1))
            key = f"c{self.k}-{n}"
            if self.args.mode == "items":
                body = json.dumps({"width": w, "height": h}).encode()
                kw = {"extra": f"Idempotency-Key: {key}\r\n"}
                path = f"/v1/bins/{bin_id}/items"
            else:
                files = {"depth": self.shared["frames"][n % len(self.shared["frames"])]}
                if first_frame:
                    files["reference"] = self.shared["reference"]
                body, ctype = multipart({"item_cells": f"{w}x{h}"}, files)
                kw = {"ctype": ctype, "extra": f"Idempotency-Key: {key}\r\n"}
                path = f"/v1/bins/{bin_id}/frames"
            kills = self.shared["kills"]
            t0 = time.perf_counter()
            status, data = await self.call("POST", path, body, **kw)
            dt = time.perf_counter() - t0
            n += 1
            if status != 200:
                self.errors.append(f"{status} {data[:120]!r}")
                continue
            first_frame = False
            ans = json.loads(data)
            self.log[bin_id].append(data)  # bytes until the check: no load on the collector
            timed = t0 >= self.shared["timed_from"]  # not in the warm-up
            if timed and kills == self.shared["kills"] and not self.shared["killing"]:
                self.latencies.append(dt)  # a request that waited out a restart is not timed
            self.shared["answered"] += 1
            if ans["pe"] >= 1.0 or len(self.log[bin_id]) >= STEPS_PER_BIN:
                bin_id = await self.new_bin()
                first_frame = True
        self.conn.close()


async def killer(srv: ServerProcess, shared: dict, at: float) -> None:
    await asyncio.sleep(at)
    shared["killing"] = True
    answered = shared["answered"]
    srv.kill()
    t0 = time.perf_counter()
    await asyncio.to_thread(srv.start)
    shared["restart_s"] = time.perf_counter() - t0
    shared["answered_at_kill"] = answered
    shared["kills"] += 1
    shared["killing"] = False


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process so far (Linux /proc), NaN elsewhere."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return float("nan")


def check(clients: list[Client], srv: ServerProcess, db: Path, size: tuple[int, int]) -> dict:
    """Answers missing from the server's history or the database, and logs that do not replay."""
    import urllib.request

    lost_api = lost_db = bad_replay = extra = 0
    W, H = size
    codec = ActionCodec(W, H)
    histories = {}
    for c in clients:
        for bin_id in c.log:
            req = urllib.request.Request(f"{srv.url}/v1/bins/{bin_id}", headers=srv.headers)
            with urllib.request.urlopen(req, timeout=60) as r:
                histories[bin_id] = json.loads(r.read())["history"]
    srv.stop()
    conn = sqlite3.connect(db)
    stored: dict[str, list[dict]] = {}
    for bin_id, answer in conn.execute("SELECT bin_id, answer FROM steps ORDER BY bin_id, step"):
        stored.setdefault(bin_id, []).append(json.loads(answer))
    conn.close()
    for c in clients:
        for bin_id, raw in c.log.items():
            answers = [json.loads(a) for a in raw]
            hist, rows = histories.get(bin_id, []), stored.get(bin_id, [])
            lost_api += sum(1 for a in answers if a["step"] > len(hist) or hist[a["step"] - 1] != a)
            lost_db += sum(1 for a in answers if a["step"] > len(rows) or rows[a["step"] - 1] != a)
            extra += max(0, len(rows) - len(answers))  # placed but never answered
            state = PackState.empty(W, H)
            for i, a in enumerate(answers):
                if a["step"] != i + 1:
                    bad_replay += 1
                    break
                if a.get("frame") is not None:
                    from deeppack.serve.bins import seen_state

                    state = seen_state(state, np.asarray(a["frame"]["grid"]))
                state, _, _ = transition.step(state, tuple(a["item"]), a["action"], codec)
                if state.free.tolist() != a["grid"]:
                    bad_replay += 1
                    break
    return {"lost_api": lost_api, "lost_db": lost_db, "bad_replay": bad_replay, "extra": extra}


async def main_async(args: argparse.Namespace) -> int:
    tmp = Path(tempfile.mkdtemp(prefix="deeppack-load-"))
    db = tmp / "load.db"
    shared: dict = {"answered": 0, "kills": 0, "killing": False}
    if args.mode == "frames":
        t0 = time.perf_counter()
        shared["reference"], shared["frames"] = scene_frames(
            4, args.size, seed=7, fmt=args.frame_format
        )
        print(f"frames: 4 random 640x480 scenes rendered in {time.perf_counter() - t0:.1f} s")
    srv = ServerProcess(db, token=uuid.uuid4().hex).start()
    print(f"server: {srv.url} (db {db})")
    clients = [Client(k, args, srv, shared) for k in range(args.clients)]
    gc.collect()
    gc.freeze()  # the client's own start-up is out of its collector's way (not the server's)
    shared["deadline"] = time.monotonic() + args.seconds
    shared["timed_from"] = time.perf_counter() + args.warmup
    shared["hard_deadline"] = shared["deadline"] + 60
    load0 = os.getloadavg()
    pid0, cpu0 = srv.proc.pid, cpu_seconds(srv.proc.pid)
    own0 = time.process_time()
    t0 = time.perf_counter()
    tasks = [asyncio.create_task(c.run()) for c in clients]
    if args.kill:
        tasks.append(asyncio.create_task(killer(srv, shared, args.seconds / 2)))
    await asyncio.gather(*tasks)
    wall = time.perf_counter() - t0
    own = time.process_time() - own0
    load1 = os.getloadavg()
    cpu = cpu_seconds(srv.proc.pid) - (cpu0 if srv.proc.pid == pid0 else 0.0)
    lat = np.array([x for c in clients for x in c.latencies]) * 1e3
    errors = [e for c in clients for e in c.errors]
    answered = sum(len(a) for c in clients for a in c.log.values())
    res = check(clients, srv, db, args.size)
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}"
    )
    print(
        f"load average (1, 5, 15 min) before: {tuple(round(x, 2) for x in load0)}, "
        f"after: {tuple(round(x, 2) for x in load1)}"
    )
    pace = f"{args.rate:g} items/s each" if args.rate else "back to back"
    print(
        f"mode {args.mode}{f' ({args.frame_format})' if args.mode == 'frames' else ''}, "
        f"bin {args.size[0]}x{args.size[1]}, default agent, "
        f"{args.clients} clients ({pace}), {wall:.1f} s"
    )
    print(f"placements answered: {answered} ({answered / wall:.0f} /s)")
    if lat.size:
        print(
            f"latency ms: p50 {np.percentile(lat, 50):.2f}, p90 {np.percentile(lat, 90):.2f}, "
            f"p99 {np.percentile(lat, 99):.2f}, max {lat.max():.2f} (over {lat.size} timed)"
        )
    if not args.kill:
        per = 1e3 * cpu / max(answered, 1)
        print(
            f"server CPU: {cpu:.1f} s = {per:.2f} ms per placement (all its threads), so "
            f"one core of this machine could answer at most {1e3 / per:.0f} /s"
        )
        print(
            f"client CPU (this process, all clients): {own:.1f} s = "
            f"{1e3 * own / max(answered, 1):.2f} ms per placement"
        )
    print(f"errors: {len(errors)}" + (f" (first: {errors[0]})" if errors else ""))
    if args.kill:
        print(
            f"kill -9 after {args.seconds / 2:g} s: {shared.get('answered_at_kill')} answered "
            f"before it, server back in {shared.get('restart_s', float('nan')):.2f} s, "
            f"{sum(c.retries for c in clients)} reconnection attempts"
        )
    print(
        f"lost: {res['lost_api']} (server history), {res['lost_db']} (database); "
        f"logs that do not replay: {res['bad_replay']}; "
        f"placed but never answered: {res['extra']}"
    )
    ok = not errors and res["lost_api"] == res["lost_db"] == res["bad_replay"] == 0
    return 0 if ok else 1


def main() -> int:
    from deeppack.types import parse_size

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clients", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--mode", choices=("items", "frames"), default="items")
    ap.add_argument(
        "--frame-format",
        choices=("png", "npy"),
        default="png",
        help="how --mode frames sends its frames (default 16-bit PNG)",
    )
    ap.add_argument("--size", type=lambda s: parse_size(s, "--size"), default=(10, 10))
    ap.add_argument(
        "--warmup", type=float, default=2.0, help="seconds at the start not timed (default 2)"
    )
    ap.add_argument(
        "--rate",
        type=float,
        default=0.0,
        help="items per second per client (default 0: back to back, each client sending its "
        "next item as soon as it has the answer)",
    )
    ap.add_argument("--kill", action="store_true", help="SIGKILL the server mid-run, restart it")
    args = ap.parse_args()
    if not 1 <= args.clients <= MAX_CLIENTS:
        ap.error(f"--clients must be in 1 .. {MAX_CLIENTS}")
    if not 0 <= args.rate <= 1000:
        ap.error("--rate must be in 0 .. 1000")
    if not 1 <= args.seconds <= MAX_SECONDS:
        ap.error(f"--seconds must be in 1 .. {MAX_SECONDS}")
    return asyncio.run(main_async(args))


if __name__ == "__main__":
    raise SystemExit(main())
