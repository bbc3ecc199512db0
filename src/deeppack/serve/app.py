"""The HTTP API v1 of ``deeppack serve`` (FastAPI), its middleware and the web view.

Every answer is JSON; every refusal is ``{"error": "..."}`` with a 4xx status (422 for a body
or form that does not validate, 404 for an unknown bin, 401 without the token, 409 for a reused
Idempotency-Key, 413 for a body over the limit). A placement is committed to the database before
its answer is sent (:mod:`deeppack.serve.store`); requests for one bin are applied one at a time,
in the order they arrive (a FIFO lock per bin).
"""

from __future__ import annotations

import asyncio
import hmac
import json
import logging
import os
import secrets
import threading
import time
from collections import OrderedDict
from pathlib import Path
from typing import Annotated, Any, Literal

import anyio
import anyio.to_thread
import numpy as np
from fastapi import FastAPI, File, Form, Header, Request, UploadFile
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, StrictBool, StrictInt
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from .. import __version__
from ..limits import check_bin
from . import frames as F
from .bins import (
    MAX_BINS,
    MAX_FRAMES_BODY,
    MAX_JSON_BODY,
    MAX_KEY_CHARS,
    Bin,
    BinError,
    PolicyCache,
    answer_text,
    check_item,
    check_mask,
    check_policy_name,
    default_policy,
    item_hash,
    known_policies,
    probe,
    request_hash,
)
from .store import Store

log = logging.getLogger("deeppack.serve")
STATIC = Path(__file__).parent / "static"
JSON = "application/json"
CALIBRATIONS = 16
"""Calibrations kept (one per camera, reference frame and fields)."""
FRAME_THREADS = max(1, os.cpu_count() or 1)
"""Frames read at once (one per core): more threads than cores only fight over the GIL."""


def _error(status: int, message: str, headers: dict | None = None) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status, headers=headers)


def _raw(body: str | bytes, status: int = 200, headers: dict | None = None) -> Response:
    return Response(body, status_code=status, media_type=JSON, headers=headers)


# ---------------------------------------------------------------------- request bodies
class BinIn(BaseModel):
    """A new bin: ``width x height`` cells, the policy (default: the shipped agent for the size,
    else max-contact; max-contact for a polyomino bin), whether items may be turned (90°; with
    ``items="polyomino"`` any quarter turn) and whether items may be 0/1 masks."""

    model_config = ConfigDict(extra="forbid")
    width: StrictInt
    height: StrictInt
    policy: str | None = None
    rotation: StrictBool = False
    items: Literal["rect", "polyomino"] = "rect"


class ItemIn(BaseModel):
    """An item arriving at the bin: ``width x height`` cells, or (a polyomino bin) a ``mask``,
    rows of 0/1 with 1 on the item's cells (4-connected, no empty border row or column)."""

    model_config = ConfigDict(extra="forbid")
    width: StrictInt | None = None
    height: StrictInt | None = None
    mask: list[Any] | None = None


class BinOut(BaseModel):
    id: str
    width: int
    height: int
    policy: str
    rotation: bool
    items: Literal["rect", "polyomino"] | None = None
    policy_note: str | None = None


class AnswerOut(BaseModel):
    """One decision: where the item went (``row``, ``col``: its top-left cell; ``width``,
    ``height``: as placed), or ``skip``; the bin after it (``grid``, 1 = free) and its PE."""

    step: int
    item: list[int]
    skip: bool
    invalid: bool
    row: int | None
    col: int | None
    width: int | None
    height: int | None
    rotated: bool
    action: int
    pe: float
    grid: list[list[int]]
    orientation: int | None = None
    """A polyomino bin only: counter-clockwise quarter turns from how the item arrived."""
    shape: list[list[int]] | None = None
    """A polyomino bin only: a placed mask's cells as placed (turned), rows of 0/1."""
    mask: list[list[int]] | None = None
    """A polyomino bin only: the mask as it was posted."""
    frame: dict | None = None


# ---------------------------------------------------------------------- middleware
class Guard:
    """Pure ASGI middleware in front of FastAPI.

    - the bearer token on ``/v1/*`` (all but ``/v1/health``): 401 without it;
    - the request body limits (:data:`~.bins.MAX_JSON_BODY`, :data:`~.bins.MAX_FRAMES_BODY`
      for ``/frames``): 413, checked before the body is read (a chunked body is read here up
      to the limit);
    - the hot path: a well-formed ``POST /v1/bins/{id}/items`` (a JSON object of exactly two
      integers ``width`` and ``height``) goes straight to :meth:`Service.place`, the same code
      the FastAPI route calls, without FastAPI's per-request parsing; anything else (malformed,
      unusual, an error to word) takes the FastAPI route, so every answer and refusal is the
      same either way.
    """

    def __init__(self, app: Any, token: str | None, service: Service | None = None) -> None:
        self.app = app
        self.token = None if token is None else token.encode()
        self.service = service

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path: str = scope["path"]
        headers = dict(scope["headers"])  # the last of repeated names; these are single-valued
        if self.token is not None and path.startswith("/v1/") and path != "/v1/health":
            got = headers.get(b"authorization", b"")
            scheme, _, value = got.partition(b" ")
            if scheme.lower() != b"bearer" or not hmac.compare_digest(value.strip(), self.token):
                why = "missing" if not got else "wrong"
                resp = _error(
                    401,
                    f"{why} token: send 'Authorization: Bearer <token>'",
                    {"WWW-Authenticate": "Bearer"},
                )
                await resp(scope, receive, send)
                return
        limit = MAX_FRAMES_BODY if path.endswith("/frames") else MAX_JSON_BODY
        length = None
        if b"content-length" in headers:
            try:
                length = int(headers[b"content-length"])
            except ValueError:
                length = -1
        if length is not None and (length < 0 or length > limit):
            msg = (
                "bad Content-Length"
                if length < 0
                else f"request body of {length} bytes is over the limit of {limit} bytes"
            )
            await _error(400 if length < 0 else 413, msg)(scope, receive, send)
            return
        if scope["method"] == "POST" and not path.endswith("/frames"):
            # The JSON endpoints read the body as JSON whatever the declared type (curl -d
            # sends application/x-www-form-urlencoded).
            ctype = headers.get(b"content-type", b"")
            if not ctype.startswith(b"application/json"):
                scope = dict(scope)
                scope["headers"] = [(k, v) for k, v in scope["headers"] if k != b"content-type"]
                scope["headers"].append((b"content-type", b"application/json"))
        hot = (
            self.service is not None
            and scope["method"] == "POST"
            and path.startswith("/v1/bins/")
            and path.endswith("/items")
            and path.count("/") == 4
        )
        if not hot and (length is not None or scope["method"] not in ("POST", "PUT", "PATCH")):
            await self.app(scope, receive, send)
            return
        body = await _read_body(receive, limit)
        if body is None:
            await _error(413, f"request body is over the limit of {limit} bytes")(
                scope, receive, send
            )
            return
        if hot and (item := _plain_item(body)) is not None:
            key = headers.get(b"idempotency-key")
            await self._place(send, path[len("/v1/bins/") : -len("/items")], item, key)
            return
        sent = False

        async def replay() -> dict:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    async def _place(self, send: Any, bin_id: str, item: tuple, key: bytes | None) -> None:
        assert self.service is not None
        extra: list = []
        try:
            text, replayed = await self.service.place(
                bin_id, item[0], item[1], None if key is None else key.decode("latin-1")
            )
            status, payload = 200, text.encode()
            if replayed:
                extra = [(b"idempotent-replayed", b"true")]
        except BinError as exc:
            status, payload = exc.status, json.dumps({"error": str(exc)}).encode()
        except Exception as exc:
            log.exception("internal error on POST /v1/bins/%s/items", bin_id)
            status = 500
            payload = json.dumps({"error": f"internal error ({type(exc).__name__})"}).encode()
        head = [(b"content-type", b"application/json"), (b"content-length", b"%d" % len(payload))]
        await send({"type": "http.response.start", "status": status, "headers": head + extra})
        await send({"type": "http.response.body", "body": payload})


async def _read_body(receive: Any, limit: int) -> bytes | None:
    """The whole request body, or ``None`` past ``limit`` bytes."""
    chunks, size = [], 0
    while True:
        msg = await receive()
        if msg["type"] != "http.request":
            break
        chunk = msg.get("body", b"")
        size += len(chunk)
        if size > limit:
            return None
        chunks.append(chunk)
        if not msg.get("more_body"):
            break
    return b"".join(chunks)


def _plain_item(body: bytes) -> tuple[int, int] | None:
    """``(width, height)`` when ``body`` is exactly ``{"width": int, "height": int}``."""
    try:
        obj = json.loads(body)
    except (ValueError, UnicodeDecodeError):
        return None
    if type(obj) is not dict or len(obj) != 2:
        return None
    w, h = obj.get("width"), obj.get("height")
    if type(w) is not int or type(h) is not int:
        return None
    return w, h


# ---------------------------------------------------------------------- the service
class Service:
    """The open bins (in memory, rebuilt from the database at start-up) and the policies."""

    def __init__(self, db: str | Path) -> None:
        self.store = Store(db)
        self.cache = PolicyCache()
        self._cals: OrderedDict = OrderedDict()
        self._cal_lock = threading.Lock()
        self.bins: dict[str, Bin] = {}
        self.started = time.time()
        for row, steps in self.store.load():
            b = Bin(
                row["id"],
                row["width"],
                row["height"],
                row["policy"],
                bool(row["rotation"]),
                row["created"],
                row["items"],
            )
            if row["calibration"] is not None:
                b.calibration_doc = {
                    "fields": json.loads(row["calibration"]),
                    "reference": row["reference"],
                }
            for text, key, digest in steps:
                b.replay(text)
                if key is not None:
                    b.keys[key] = (digest or "", len(b.history) - 1)
            b.lock = asyncio.Lock()
            self.bins[b.id] = b

    def get(self, bin_id: str) -> Bin:
        b = self.bins.get(bin_id)
        if b is None or b.deleted:
            raise BinError(f"no bin {bin_id!r:.80}", 404)
        return b

    def calibration(self, reference: bytes, fields: dict, width: int, height: int) -> Any:
        """The calibration for an empty-bin frame (upload bytes) and fields, built once and
        shared by every bin of the same camera (the last :data:`CALIBRATIONS` kept)."""
        key = (request_hash(reference), json.dumps(fields, sort_keys=True), width, height)
        with self._cal_lock:
            cal = self._cals.get(key)
            if cal is not None:
                self._cals.move_to_end(key)
                return cal
        ref = F.read_upload(reference, "reference", fields.get("units", "auto"))
        cal = F.calibrate(ref, width, height, fields)
        with self._cal_lock:
            self._cals[key] = cal
            while len(self._cals) > CALIBRATIONS:
                self._cals.popitem(last=False)
        return cal

    async def write(self, statements: list, then: Any = None) -> None:
        """Commit ``statements``, then call ``then()`` (the in-memory change they record).

        A request cancelled while it waits (its client went away) still waits for the commit,
        holding its bin's lock, and applies ``then`` when the commit succeeded: memory and
        database never disagree, and the next request for the bin sees the committed state."""
        fut = self.store.submit_async(statements)
        cancelled = False
        while True:
            try:
                await asyncio.shield(fut)
                break
            except asyncio.CancelledError:
                cancelled = True
                if fut.done():
                    break
            except Exception:
                break
        exc = fut.exception()
        if exc is not None:  # the disk, not the request: say so, place nothing
            log.error("database write failed: %s", exc)
            raise BinError(
                f"database write failed ({type(exc).__name__}); nothing placed", 503
            ) from None
        if then is not None:
            then()
        if cancelled:
            raise asyncio.CancelledError

    async def place(
        self, bin_id: str, width: object, height: object, key: str | None, mask: object = None
    ) -> tuple:
        """``(answer JSON, replayed)`` for an item posted to a bin (``width x height``, or a
        polyomino bin's 0/1 ``mask`` with ``width = height = None``): decided, committed, then
        answered (or the first answer of a retried Idempotency-Key)."""
        key = _check_key(key)
        b = self.get(bin_id)
        if mask is None:
            item = check_item(width, height, b.width, b.height)
            digest = item_hash(item.width, item.height)
        else:
            if not b.polyomino:
                raise BinError(
                    f"bin {b.id} packs rectangles: send width and height (a mask needs a bin "
                    'created with "items": "polyomino")'
                )
            item = check_mask(mask, b.width, b.height)
            digest = request_hash({"mask": item.mask.tolist()})
        async with b.lock:
            b = self.get(bin_id)
            if key is not None and key in b.keys:
                return _first_answer(b, key, digest), True
            ans, nxt = b.decide(self.cache, item, grid=False)
            text = answer_text(ans, nxt.free)
            b.check_room()
            await self.write(
                [self.step_row(b, ans, text, key, digest)],
                lambda: b.commit(text, nxt, key, digest),
            )
        return text, False

    @staticmethod
    def step_row(b: Bin, ans: dict, body: str, key: str | None, digest: str | None) -> tuple:
        return (
            "INSERT INTO steps (bin_id, step, answer, idem_key, req_hash) VALUES (?, ?, ?, ?, ?)",
            (b.id, len(b.history) + 1, body, key, digest),
        )


def _check_key(key: str | None) -> str | None:
    if key is None:
        return None
    if not 1 <= len(key) <= MAX_KEY_CHARS or not key.isprintable():
        raise BinError(f"Idempotency-Key must be 1 to {MAX_KEY_CHARS} printable characters")
    return key


def _first_answer(b: Bin, key: str, digest: str) -> str:
    """The first answer (JSON) for a retried Idempotency-Key; 409 when the key came with
    another request."""
    first, index = b.keys[key]
    if first != digest:
        raise BinError(f"Idempotency-Key {key!r:.60} was used for a different request", 409)
    return b.history[index]


REPLAYED = {"Idempotent-Replayed": "true"}


def _retry(b: Bin, key: str | None, digest: str) -> Response | None:
    if key is None or key not in b.keys:
        return None
    return _raw(_first_answer(b, key, digest), headers=REPLAYED)


def _validation_message(exc: RequestValidationError) -> str:
    errs = exc.errors()
    if not errs:
        return "invalid request"
    e = errs[0]
    if e.get("type") == "json_invalid":
        ctx = e.get("ctx", {}).get("error", "")
        return f"malformed JSON body{': ' + str(ctx) if ctx else ''}"
    loc = [str(x) for x in e.get("loc", ()) if x not in ("body",)]
    where = ".".join(loc) or "body"
    msg = str(e.get("msg", "invalid"))
    if e.get("type") == "extra_forbidden":
        msg = "unknown field"
    if e.get("type") == "missing":
        msg = "required"
    if e.get("type") in ("model_attributes_type", "dict_type"):
        msg = "the body must be a JSON object"
    return f"{where}: {msg}"


def create_app(db: str | Path, token: str | None) -> Guard:
    """The ASGI app over the database ``db``; ``token=None`` serves without auth. It is the
    :class:`Guard` around the FastAPI app (``.app``); ``.service`` holds the bins."""
    service = Service(db)
    frame_limiter: list[anyio.CapacityLimiter] = []
    try:  # the frames path's modules, imported now rather than on the first frame
        import PIL.Image  # noqa: F401

        from .. import vision  # noqa: F401
    except ModuleNotFoundError:  # no Pillow: /frames says so when asked
        pass
    app = FastAPI(
        title="deeppack serve",
        version=__version__,
        description=(
            "Online 2D bin packing as a service: one bin per robot cell, one decision per "
            "item. Every /v1 path but /v1/health needs `Authorization: Bearer <token>`."
        ),
    )
    app.state.service = service

    @app.exception_handler(BinError)
    async def _bin_error(request: Request, exc: BinError) -> JSONResponse:
        return _error(exc.status, str(exc))

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        return _error(422, _validation_message(exc))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        return _error(exc.status_code, str(exc.detail), getattr(exc, "headers", None))

    @app.exception_handler(Exception)
    async def _crash(request: Request, exc: Exception) -> JSONResponse:
        log.exception("internal error on %s %s", request.method, request.url.path)
        return _error(500, f"internal error ({type(exc).__name__}); see the server log")

    # ------------------------------------------------------------------ API v1
    @app.get("/v1/health", tags=["service"])
    async def health() -> dict:
        """Liveness (no token needed)."""
        return {
            "status": "ok",
            "version": __version__,
            "bins": sum(not b.deleted for b in service.bins.values()),
            "uptime_s": round(time.time() - service.started, 3),
        }

    @app.get("/v1/policies", tags=["service"])
    async def list_policies() -> dict:
        """The policies a bin may use, the default rule, and those loaded so far."""
        return {
            "policies": [{"name": k, "description": v} for k, v in known_policies().items()],
            "default": "agent:WxH (the bin's own model, a shipped model of the bin turned, or "
            "the generalist), else max-contact",
            "loaded": service.cache.loaded(),
        }

    @app.post("/v1/bins", status_code=201, response_model=BinOut, tags=["bins"])
    async def create_bin(body: BinIn) -> Response:
        """Open a bin."""
        try:
            W, H = check_bin(body.width, body.height)
        except ValueError as exc:
            raise BinError(str(exc)) from None
        note = ""
        if body.policy is None:
            name, note = default_policy(W, H, body.items)
        else:
            name = check_policy_name(body.policy, W, H)
        if sum(not b.deleted for b in service.bins.values()) >= MAX_BINS:
            raise BinError(f"too many open bins (at most {MAX_BINS}); DELETE some", 409)
        try:
            policy = await run_in_threadpool(service.cache.get, name)
        except (ValueError, FileNotFoundError) as exc:
            raise BinError(f"policy {name}: {exc}") from None
        await run_in_threadpool(probe, policy, W, H, bool(body.rotation), body.items)
        b = Bin(secrets.token_hex(8), W, H, name, bool(body.rotation), time.time(), body.items)
        b.lock = asyncio.Lock()
        await service.write(
            [
                (
                    "INSERT INTO bins (id, width, height, policy, rotation, created, items) "
                    "VALUES (?, ?, ?, ?, ?, ?, ?)",
                    (b.id, W, H, name, int(b.rotation), b.created, b.items),
                )
            ]
        )
        service.bins[b.id] = b
        out = b.head()
        if note:
            out["policy_note"] = note
        return _raw(json.dumps(out), 201, {"Location": f"/v1/bins/{b.id}"})

    @app.get("/v1/bins", tags=["bins"])
    async def list_bins() -> dict:
        """Every open bin, oldest first (no history: GET the bin for it)."""
        return {"bins": [b.summary() for b in service.bins.values() if not b.deleted]}

    @app.get("/v1/bins/{bin_id}", tags=["bins"])
    async def get_bin(bin_id: str, since: int = 0) -> Response:
        """The bin: its grid, PE and every answer so far in order (``since=N``: from the N-th
        on, for polling)."""
        b = service.get(bin_id)
        if since < 0:
            raise BinError("since must be >= 0")
        return _raw(json.dumps(b.document(since)))

    @app.get("/v1/bins/{bin_id}/frame.png", tags=["bins"])
    async def frame_png(bin_id: str) -> Response:
        """The latest depth frame of a frame-fed bin as an 8-bit picture (for the web view)."""
        b = service.get(bin_id)
        if b.frame is None:
            raise BinError(f"bin {bin_id} has no frame yet", 404)
        return Response(await run_in_threadpool(F.frame_png, b.frame), media_type="image/png")

    @app.delete("/v1/bins/{bin_id}", tags=["bins"])
    async def delete_bin(bin_id: str) -> dict:
        """Close a bin and forget it (its steps are deleted from the database)."""
        b = service.get(bin_id)
        async with b.lock:
            service.get(bin_id)
            await service.write(
                [
                    ("DELETE FROM steps WHERE bin_id = ?", (b.id,)),
                    ("DELETE FROM bins WHERE id = ?", (b.id,)),
                ]
            )
            b.deleted = True
            service.bins.pop(b.id, None)
        return {"id": b.id, "deleted": True}

    @app.post("/v1/bins/{bin_id}/items", response_model=AnswerOut, tags=["bins"])
    async def place_item(
        bin_id: str,
        body: ItemIn,
        idempotency_key: Annotated[str | None, Header()] = None,
    ) -> Response:
        """Decide where the next item goes, commit it, answer. A retry with the same
        ``Idempotency-Key`` returns the first answer and places nothing. A polyomino bin also
        takes ``{"mask": [[1, 0], [1, 1]]}`` and answers ``orientation``, ``shape``, ``mask``."""
        if body.mask is not None:
            if body.width is not None or body.height is not None:
                raise BinError("give the item as width and height or as a mask, not both")
            text, replayed = await service.place(bin_id, None, None, idempotency_key, body.mask)
            return _raw(text, headers=REPLAYED if replayed else None)
        for name in ("width", "height"):
            if getattr(body, name) is None:
                raise BinError(f"{name}: required (or give the item as a mask)")
        text, replayed = await service.place(bin_id, body.width, body.height, idempotency_key)
        return _raw(text, headers=REPLAYED if replayed else None)

    @app.post("/v1/bins/{bin_id}/frames", response_model=AnswerOut, tags=["bins"])
    async def place_frame(
        bin_id: str,
        depth: Annotated[UploadFile, File(description="depth frame of the bin (PNG mm / .npy)")],
        item: Annotated[UploadFile | None, File(description="depth frame of the item")] = None,
        reference: Annotated[
            UploadFile | None, File(description="the empty bin's frame (the first time)")
        ] = None,
        item_cells: Annotated[str | None, Form(description="the item in cells, WxH")] = None,
        item_mm: Annotated[str | None, Form(description="the item in mm, WxH")] = None,
        item_box: Annotated[
            bool,
            Form(
                description="a polyomino bin: round the item frame's item up to its bounding "
                "box (like deeppack pack --item-box; default: an L- or T-shaped item is its mask)"
            ),
        ] = False,
        region: Annotated[str | None, Form(description="x0,y0,x1,y1 or 8 corners")] = None,
        bin_mm: Annotated[str | None, Form(description="the floor in mm, WxH")] = None,
        focal_px: Annotated[float | None, Form()] = None,
        threshold_mm: Annotated[float | None, Form()] = None,
        occupied_fraction: Annotated[float | None, Form()] = None,
        min_valid: Annotated[float | None, Form()] = None,
        flying_mm: Annotated[float | None, Form()] = None,
        units: Annotated[str, Form(description="auto, mm or m")] = "auto",
        idempotency_key: Annotated[str | None, Header()] = None,
    ) -> Response:
        """Read the bin's grid from a depth frame (as ``deeppack pack`` does), decide where the
        item goes, commit, answer with the grid read from the frame. On a polyomino bin an
        ``item`` frame's L- or T-shaped item is read as its mask (answered under ``mask``, as a
        posted mask is), unless ``item_box`` rounds it up to its bounding box."""
        key = _check_key(idempotency_key)
        b = service.get(bin_id)
        if units not in ("auto", "mm", "m"):
            raise BinError(f"units must be auto, mm or m, got {units!r:.20}")
        cal_fields = {"region": region, "bin_mm": bin_mm, "focal_px": focal_px}
        fields = {
            "item_cells": item_cells,
            "item_mm": item_mm,
            "threshold_mm": threshold_mm,
            "occupied_fraction": occupied_fraction,
            "min_valid": min_valid,
            "flying_mm": flying_mm,
        }
        if item_box:  # only when set, so a request without it hashes as it always did
            fields["item_box"] = True
        uploads = {"depth": await depth.read()}
        for name, up in (("item", item), ("reference", reference)):
            if up is not None:
                uploads[name] = await up.read()
        digest = request_hash(
            json.dumps([cal_fields, fields, units]).encode()
            + b"".join(request_hash(uploads[k]).encode() for k in sorted(uploads))
        )
        async with b.lock:
            b = service.get(bin_id)
            if (again := _retry(b, key, digest)) is not None:
                return again
            if reference is None and any(v is not None for v in cal_fields.values()):
                raise BinError("calibration fields (region, bin_mm, focal_px) need a reference")

            def perceive() -> tuple:
                arrays = {
                    k: F.read_upload(v, k, units) for k, v in uploads.items() if k != "reference"
                }
                cal = b.calibration
                if "reference" in uploads:
                    cal = service.calibration(
                        uploads["reference"], {**cal_fields, "units": units}, b.width, b.height
                    )
                elif cal is None and b.calibration_doc is not None:
                    doc = b.calibration_doc
                    cal = service.calibration(doc["reference"], doc["fields"], b.width, b.height)
                if cal is None:
                    raise BinError("the bin's first frame needs a 'reference' (the empty bin)")
                reading = F.read_grid(cal, arrays["depth"], fields)
                it, src = F.item_cells(cal, fields, arrays.get("item"), b.polyomino)
                if getattr(it, "rectangular", True):  # a mask was checked against the bin
                    it = check_item(*it, b.width, b.height)
                return F.view_depth(arrays["depth"]), cal, reading, it, src

            b.check_room()
            try:
                if not frame_limiter:  # made in the server's event loop, on the first frame
                    frame_limiter.append(anyio.CapacityLimiter(FRAME_THREADS))
                shown, cal, reading, it, src = await anyio.to_thread.run_sync(
                    perceive, limiter=frame_limiter[0]
                )
            except ModuleNotFoundError as exc:
                raise BinError(
                    f"frames need {exc.name!r}: pip install 'deeppack[serve]'", 501
                ) from None
            ans, nxt = b.decide(service.cache, it, reading.free)
            cell = None if ans["row"] is None else (ans["row"], ans["col"])
            view = F.frame_view(cal, shown, reading.unknown)
            ans["frame"] = {
                "grid": reading.free.tolist(),
                "unknown_cells": view["meta"]["unknown_cells"],
                "item_source": src,
                "region": np.asarray(cal.corners).round(2).tolist(),
                **F.decision_position(cal, cell),
            }
            text = json.dumps(ans)
            statements = [service.step_row(b, ans, text, key, digest)]
            doc = None
            if "reference" in uploads:
                doc = {"fields": {**cal_fields, "units": units}, "reference": uploads["reference"]}
                statements.append(
                    (
                        "UPDATE bins SET calibration = ?, reference = ? WHERE id = ?",
                        (json.dumps(doc["fields"]), doc["reference"], b.id),
                    )
                )
            view["meta"]["step"] = ans["step"]

            def then() -> None:
                b.commit(text, nxt, key, digest)
                b.calibration = cal
                if doc is not None:
                    b.calibration_doc = doc
                b.frame = view

            await service.write(statements, then)
        return _raw(text)

    # ------------------------------------------------------------------ the web view
    @app.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(STATIC / "index.html")

    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    # Outside FastAPI's own middleware, so the hot path skips all of it.
    return Guard(app, token=token, service=service)
