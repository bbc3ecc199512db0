"""``deeppack serve`` end to end: the real server as a subprocess on a free loopback port.

Pins: every endpoint of API v1; 401 without (or with a wrong) token on every /v1 path but
health; an Idempotency-Key retry returns the first answer and places nothing; bad input is a 4xx
``{"error": ...}`` naming the problem (never a 500); the answers are those of the env fed the
same items (decisions of a fresh policy, grids of ``transition.step``); frames are read as
``deeppack pack`` reads them; concurrent requests for one bin apply in order; after ``kill -9``
and a restart on the same database every answered placement is there and the next decisions
are the ones an uninterrupted server makes.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

httpx = pytest.importorskip("httpx")
pytest.importorskip("fastapi")
pytest.importorskip("multipart")

from deeppack import transition  # noqa: E402
from deeppack.env import DeepPackEnv  # noqa: E402
from deeppack.policies import get as get_policy  # noqa: E402
from deeppack.serve.bins import Bin, PolicyCache, check_item, observe  # noqa: E402
from deeppack.serve.process import ServerProcess  # noqa: E402
from deeppack.types import ActionCodec, Item, PackState  # noqa: E402
from deeppack.vision import examples as ex  # noqa: E402

DATA = ex.data_dir()
ITEMS = [(3, 2), (2, 2), (1, 4), (5, 1), (2, 3), (4, 4), (1, 1), (3, 3), (2, 5), (6, 2)] * 2


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    srv = ServerProcess(tmp_path_factory.mktemp("serve") / "bins.db").start()
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def client(server):
    with httpx.Client(base_url=server.url, headers=server.headers, timeout=30) as c:
        yield c


def new_bin(client, **body) -> str:
    r = client.post("/v1/bins", json={"width": 10, "height": 10, **body})
    assert r.status_code == 201, r.text
    return r.json()["id"]


def place(client, bin_id: str, w: int, h: int, **headers) -> dict:
    r = client.post(f"/v1/bins/{bin_id}/items", json={"width": w, "height": h}, headers=headers)
    assert r.status_code == 200, r.text
    return r.json()


# ---------------------------------------------------------------------- auth
def test_health__answers_without_a_token(server):
    r = httpx.get(server.url + "/v1/health")
    assert r.status_code == 200 and r.json()["status"] == "ok"


@pytest.mark.parametrize(
    "method, path",
    [
        ("GET", "/v1/bins"),
        ("POST", "/v1/bins"),
        ("GET", "/v1/bins/x"),
        ("DELETE", "/v1/bins/x"),
        ("POST", "/v1/bins/x/items"),
        ("POST", "/v1/bins/x/frames"),
        ("GET", "/v1/bins/x/frame.png"),
        ("GET", "/v1/policies"),
    ],
)
@pytest.mark.parametrize("auth", [None, "Bearer wrong-token", "Basic dGVzdA==", "Bearer"])
def test_every_v1_path_but_health__401_without_the_token(server, method, path, auth):
    headers = {} if auth is None else {"Authorization": auth}
    r = httpx.request(method, server.url + path, headers=headers, json={"width": 1, "height": 1})
    assert r.status_code == 401
    assert "token" in r.json()["error"]
    assert r.headers["www-authenticate"] == "Bearer"


# ---------------------------------------------------------------------- every endpoint
def test_bins__create_place_get_list_delete(client):
    r = client.post("/v1/bins", json={"width": 10, "height": 10})
    assert r.status_code == 201
    made = r.json()
    assert made == {
        "id": made["id"],
        "width": 10,
        "height": 10,
        "policy": "agent:10x10",
        "rotation": False,
    }
    bin_id = made["id"]
    answers = [place(client, bin_id, w, h) for w, h in ITEMS[:5]]
    assert [a["step"] for a in answers] == [1, 2, 3, 4, 5]
    assert set(answers[0]) >= {"step", "skip", "row", "col", "rotated", "action", "pe", "grid"}
    doc = client.get(f"/v1/bins/{bin_id}").json()
    assert doc["history"] == answers
    assert doc["grid"] == answers[-1]["grid"] and doc["pe"] == answers[-1]["pe"]
    assert {k: doc[k] for k in ("id", "width", "height", "policy")} == {
        "id": bin_id,
        "width": 10,
        "height": 10,
        "policy": "agent:10x10",
    }
    assert client.get(f"/v1/bins/{bin_id}", params={"since": 3}).json()["history"] == answers[3:]
    listed = {b["id"]: b for b in client.get("/v1/bins").json()["bins"]}
    assert listed[bin_id]["steps"] == 5
    r = client.delete(f"/v1/bins/{bin_id}")
    assert r.status_code == 200 and r.json() == {"id": bin_id, "deleted": True}
    assert client.get(f"/v1/bins/{bin_id}").status_code == 404
    assert bin_id not in {b["id"] for b in client.get("/v1/bins").json()["bins"]}


def test_policies__lists_heuristics_and_shipped_agents(client):
    new_bin(client)  # a 10x10 bin loads the default 10x10 agent (whatever ran before)
    doc = client.get("/v1/policies").json()
    names = {p["name"] for p in doc["policies"]}
    assert {"max-contact", "first-fit", "agent:10x10", "agent:6x6"} <= names
    assert "agent:10x10" in doc["loaded"]


def test_json_endpoints__read_the_body_as_json_whatever_its_declared_type(client):
    """``curl -d`` declares application/x-www-form-urlencoded; the body is still JSON."""
    form = "application/x-www-form-urlencoded"
    r = _post(client, "/v1/bins", b'{"width": 4, "height": 4}', form)
    assert r.status_code == 201, r.text
    bin_id = r.json()["id"]
    assert (
        _post(client, f"/v1/bins/{bin_id}/items", b'{"width": 1, "height": 1}', form).json()["step"]
        == 1
    )
    r = _post(client, f"/v1/bins/{bin_id}/items", b'{"width": 1, "height": true}', form)
    assert r.status_code == 422 and "height" in r.json()["error"]


def test_bins__default_policy_without_a_model_of_its_own_is_the_generalist(client):
    r = client.post("/v1/bins", json={"width": 7, "height": 3})
    assert r.status_code == 201 and r.json()["policy"] == "agent:7x3"
    placed = client.post(f"/v1/bins/{r.json()['id']}/items", json={"width": 2, "height": 3})
    assert placed.status_code == 200 and not placed.json()["skip"]
    named = client.post("/v1/bins", json={"width": 9, "height": 4, "policy": "agent:9x4"})
    assert named.status_code == 201
    other = client.post("/v1/bins", json={"width": 9, "height": 4, "policy": "agent:9x5"})
    assert other.status_code == 422 and "unknown policy" in other.json()["error"]


def test_docs__openapi_lists_the_v1_paths(server):
    assert httpx.get(server.url + "/docs").status_code == 200
    paths = httpx.get(server.url + "/openapi.json").json()["paths"]
    assert {"/v1/bins", "/v1/bins/{bin_id}", "/v1/bins/{bin_id}/items"} <= set(paths)
    assert {"/v1/bins/{bin_id}/frames", "/v1/policies", "/v1/health"} <= set(paths)


@pytest.mark.parametrize("policy", ["agent:10x10", "max-contact", "maxrects-bssf", "random"])
def test_items__answers_are_the_env_episode_of_the_same_items(client, policy):
    """Decisions of a fresh policy playing the env on the same items; grids of the rule."""
    bin_id = new_bin(client, policy=policy)
    answers = [place(client, bin_id, w, h) for w, h in ITEMS]
    env = DeepPackEnv(10, 10)
    obs, info = env.reset(options={"items": ITEMS})
    ref = get_policy(policy)
    ref.reset(Bin(bin_id, 10, 10, policy).seed)
    for ans, item in zip(answers, ITEMS, strict=True):
        if env.current_item is None:  # the env ends once the bin is full; the bin skips on
            assert ans["skip"] or ans["invalid"]
            continue
        a = int(ref.act(obs, info["action_mask"]))
        obs, _, _, _, info = env.step(a)
        assert ans["action"] == a, (policy, ans["step"])
        assert ans["grid"] == env.free.tolist()
        assert ans["item"] == list(item) and ans["pe"] == pytest.approx(env.pe)


def test_items__rotation_bin_may_turn_items(client):
    bin_id = new_bin(client, width=4, height=2, policy="first-fit", rotation=True)
    first = place(client, bin_id, 2, 2)
    turned = place(client, bin_id, 1, 2)  # first-fit places it as it arrives
    assert first["rotated"] is False and turned["col"] == 2
    doc = client.get(f"/v1/bins/{bin_id}").json()
    assert doc["rotation"] is True and len(doc["history"]) == 2


# ---------------------------------------------------------------------- idempotency
def test_idempotency_key__retry_returns_the_first_answer_and_places_nothing(client):
    bin_id = new_bin(client)
    first = place(client, bin_id, 3, 2, **{"Idempotency-Key": "robot-1-item-1"})
    r = client.post(
        f"/v1/bins/{bin_id}/items",
        json={"width": 3, "height": 2},
        headers={"Idempotency-Key": "robot-1-item-1"},
    )
    assert r.status_code == 200 and r.json() == first
    assert r.headers["idempotent-replayed"] == "true"
    second = place(client, bin_id, 3, 2, **{"Idempotency-Key": "robot-1-item-2"})
    assert second["step"] == 2
    assert len(client.get(f"/v1/bins/{bin_id}").json()["history"]) == 2
    r = client.post(
        f"/v1/bins/{bin_id}/items",
        json={"width": 1, "height": 1},
        headers={"Idempotency-Key": "robot-1-item-1"},
    )
    assert r.status_code == 409 and "different request" in r.json()["error"]


def test_idempotency_key__frames_retry_returns_the_first_answer(client):
    bin_id = new_bin(client, width=6, height=6)
    files = {
        "depth": (DATA / "bin.png").read_bytes(),
        "reference": (DATA / "empty.png").read_bytes(),
    }
    data = {"item_cells": "1x1"}
    hdr = {"Idempotency-Key": "frame-1"}
    a = client.post(f"/v1/bins/{bin_id}/frames", files=files, data=data, headers=hdr)
    b = client.post(f"/v1/bins/{bin_id}/frames", files=files, data=data, headers=hdr)
    assert a.status_code == b.status_code == 200 and a.json() == b.json()
    assert len(client.get(f"/v1/bins/{bin_id}").json()["history"]) == 1


# ---------------------------------------------------------------------- frames
def test_frames__decision_and_grid_are_those_of_deeppack_pack(client, capsys):
    from deeppack.cli import main

    assert main(["pack", "--example", "--json", "--no-image"]) == 0
    cli = json.loads(capsys.readouterr().out)
    bin_id = new_bin(client, width=6, height=6)
    files = {
        "depth": (DATA / "bin.png").read_bytes(),
        "reference": (DATA / "empty.png").read_bytes(),
        "item": (DATA / "item.png").read_bytes(),
    }
    r = client.post(f"/v1/bins/{bin_id}/frames", files=files, data={"bin_mm": "600x600"})
    assert r.status_code == 200, r.text
    ans = r.json()
    assert ans["action"] == cli["action"] and ans["frame"]["grid"] == cli["grid"]
    assert [ans["row"], ans["col"]] == [cli["cell"]["row"], cli["cell"]["col"]]
    assert ans["frame"]["pixel"] == cli["pixel"] and ans["frame"]["mm"] == cli["mm"]
    # The next frame reuses the calibration; the item may be given in cells.
    r = client.post(
        f"/v1/bins/{bin_id}/frames", files={"depth": files["depth"]}, data={"item_cells": "1x2"}
    )
    assert r.status_code == 200 and r.json()["item"] == [1, 2] and r.json()["step"] == 2
    png = client.get(f"/v1/bins/{bin_id}/frame.png")
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    doc = client.get(f"/v1/bins/{bin_id}").json()
    assert doc["frame"]["image"] == [320, 240] and len(doc["frame"]["corners"]) == 7


# ---------------------------------------------------------------------- bad input
def _post(client, path, content, ctype="application/json"):
    return client.post(path, content=content, headers={"Content-Type": ctype})


@pytest.mark.parametrize(
    "body, words",
    [
        (b'{"width": 3,', "malformed JSON"),
        (b"[3, 2]", "JSON object"),
        (b'{"width": -3, "height": 2}', "positive"),
        (b'{"width": 0, "height": 2}', "positive"),
        (b'{"width": 10000000000000000000000, "height": 2}', "larger than the 10 x 10 bin"),
        (b'{"width": 11, "height": 2}', "larger than the 10 x 10 bin"),
        (b'{"width": 2.5, "height": 2}', "width"),
        (b'{"width": "3", "height": 2}', "width"),
        (b'{"width": true, "height": 2}', "width"),
        (b'{"width": 3}', "height: required"),
        (b'{"width": 3, "height": 2, "depth": 1}', "depth: unknown field"),
        (b"\xff\xfe", "malformed JSON"),
    ],
)
def test_items__bad_body_is_422_naming_the_problem(client, body, words):
    bin_id = new_bin(client)
    r = _post(client, f"/v1/bins/{bin_id}/items", body)
    assert r.status_code == 422, r.text
    assert words in r.json()["error"]
    assert client.get(f"/v1/bins/{bin_id}").json()["history"] == []


@pytest.mark.parametrize(
    "body, words",
    [
        ({"width": -1, "height": 5}, "positive integer"),
        ({"width": 100000, "height": 5}, "too large"),
        ({"width": 300, "height": 300}, "too large"),
        ({"width": 5, "height": 5, "policy": "os:system"}, "unknown policy"),
        ({"width": 5, "height": 5, "policy": "agent:/etc/passwd"}, "unknown policy"),
        ({"width": 5, "height": 5, "policy": "agent:10x10"}, "strong model is for a 10 x 10 bin"),
        ({"width": 5, "height": 5, "rotation": "yes"}, "rotation"),
        ({"height": 5}, "width: required"),
    ],
)
def test_bins__bad_body_is_422_naming_the_problem(client, body, words):
    r = client.post("/v1/bins", json=body)
    assert r.status_code == 422, r.text
    assert words in r.json()["error"]


def test_unknown_bin__404_on_every_bin_path(client):
    for method, path in [
        ("GET", "/v1/bins/nope"),
        ("DELETE", "/v1/bins/nope"),
        ("POST", "/v1/bins/nope/items"),
        ("GET", "/v1/bins/nope/frame.png"),
    ]:
        r = client.request(method, path, json={"width": 1, "height": 1})
        assert r.status_code == 404 and "no bin 'nope'" in r.json()["error"], (method, path)
    r = client.post("/v1/bins/nope/frames", files={"depth": b"x"}, data={"item_cells": "1x1"})
    assert r.status_code == 404


@pytest.mark.parametrize(
    "depth, data, words",
    [
        (b"\x89PNG\r\n\x1a\n" + b"\0" * 50, {"item_cells": "1x1"}, "cannot read the upload"),
        ("truncated", {"item_cells": "1x1"}, "cannot read the upload"),
        (b"hello", {"item_cells": "1x1"}, "neither a PNG nor a .npy"),
        (b"", {"item_cells": "1x1"}, "empty upload"),
        ("ok", {"item_cells": "9x1"}, "larger than the 6 x 6 bin"),
        ("ok", {"item_cells": "1.5x1"}, "whole positive cells"),
        ("ok", {}, "give the item once"),
        ("ok", {"item_cells": "1x1", "threshold_mm": "abc"}, "threshold_mm"),
        ("ok", {"item_cells": "1x1", "region": "1,2,3"}, "region"),
        ("ok", {"item_cells": "1x1", "units": "feet"}, "units"),
    ],
)
def test_frames__bad_upload_is_422_naming_the_problem(client, depth, data, words):
    bin_id = new_bin(client, width=6, height=6)
    good = (DATA / "bin.png").read_bytes()
    if depth == "ok":
        depth = good
    elif depth == "truncated":
        depth = good[:300]
    files = {"depth": depth, "reference": (DATA / "empty.png").read_bytes()}
    r = client.post(f"/v1/bins/{bin_id}/frames", files=files, data=data)
    assert r.status_code == 422, r.text
    assert words in r.json()["error"]
    assert client.get(f"/v1/bins/{bin_id}").json()["history"] == []


def test_frames__first_frame_without_reference_is_422(client):
    bin_id = new_bin(client, width=6, height=6)
    files = {"depth": (DATA / "bin.png").read_bytes()}
    r = client.post(f"/v1/bins/{bin_id}/frames", files=files, data={"item_cells": "1x1"})
    assert r.status_code == 422 and "needs a 'reference'" in r.json()["error"]


def test_body_limit__413_beyond_it(client):
    bin_id = new_bin(client)
    r = _post(client, f"/v1/bins/{bin_id}/items", b" " * (65 * 1024))
    assert r.status_code == 413 and "over the limit" in r.json()["error"]
    chunks = iter([b"{" + b" " * 40000] * 3)
    r = client.post(
        f"/v1/bins/{bin_id}/items", content=chunks, headers={"Content-Type": "application/json"}
    )
    assert r.status_code == 413
    big = b"\x89PNG\r\n\x1a\n" + b"\0" * (17 * 1024 * 1024)
    r = client.post(f"/v1/bins/{bin_id}/frames", files={"depth": big})
    assert r.status_code == 413


def test_bad_idempotency_key__422(client):
    bin_id = new_bin(client)
    r = client.post(
        f"/v1/bins/{bin_id}/items",
        json={"width": 1, "height": 1},
        headers={"Idempotency-Key": "k" * 201},
    )
    assert r.status_code == 422 and "Idempotency-Key" in r.json()["error"]


def test_items__a_bin_answers_at_most_max_steps_then_409(client):
    from deeppack.serve.bins import max_steps

    bin_id = new_bin(client, width=1, height=1)
    n = max_steps(1, 1)
    answers = [place(client, bin_id, 1, 1) for _ in range(n)]
    assert answers[0]["skip"] is False and answers[-1]["skip"] is True
    r = client.post(f"/v1/bins/{bin_id}/items", json={"width": 1, "height": 1})
    assert r.status_code == 409 and "open a new bin" in r.json()["error"]


# ---------------------------------------------------------------------- ordering
def test_concurrent_requests_for_one_bin__applied_one_at_a_time_in_order(server):
    with httpx.Client(base_url=server.url, headers=server.headers, timeout=60) as c:
        bin_id = new_bin(c, policy="first-fit")
    results: list[dict] = []

    def worker(k: int) -> None:
        with httpx.Client(base_url=server.url, headers=server.headers, timeout=60) as c:
            for _ in range(4):
                results.append(place(c, bin_id, 1, 1))

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    steps = sorted(a["step"] for a in results)
    assert steps == list(range(1, 25))
    with httpx.Client(base_url=server.url, headers=server.headers) as c:
        hist = c.get(f"/v1/bins/{bin_id}").json()["history"]
    state = PackState.empty(10, 10)
    for a in hist:  # each answer is the rule applied to the one before
        state, _, _ = transition.step(state, tuple(a["item"]), a["action"], ActionCodec(10, 10))
        assert a["grid"] == state.free.tolist()
    assert [a["action"] for a in hist] == list(range(24))  # first-fit: row-major cells


# ---------------------------------------------------------------------- durability
def _reference_answers(bin_id: str, policy: str, items: list, w: int = 10, h: int = 10) -> list:
    """What an uninterrupted server answers: the same Bin code in this process."""
    b = Bin(bin_id, w, h, policy)
    out = []
    for it in items:
        ans, nxt = b.decide(PolicyCache(), check_item(*it, w, h))
        b.commit(ans, nxt, None, None)
        out.append(ans)
    return out


def test_kill9_and_restart__every_answer_kept_and_the_bins_continue(tmp_path):
    policies = ["agent:10x10", "maxrects-bssf", "random", "skyline"]
    srv = ServerProcess(tmp_path / "bins.db").start()
    try:
        with httpx.Client(base_url=srv.url, headers=srv.headers, timeout=30) as c:
            bins = {p: new_bin(c, policy=p) for p in policies}
            frame_bin = new_bin(c, width=6, height=6)
            files = {
                "depth": (DATA / "bin.png").read_bytes(),
                "reference": (DATA / "empty.png").read_bytes(),
            }
            r = c.post(f"/v1/bins/{frame_bin}/frames", files=files, data={"item_cells": "2x1"})
            frame_first = r.json()
            answered = {p: [place(c, b, *it) for it in ITEMS[:7]] for p, b in bins.items()}
            keyed = place(c, bins["random"], 2, 2, **{"Idempotency-Key": "last"})
        srv.kill()
        srv.start()
        with httpx.Client(base_url=srv.url, headers=srv.headers, timeout=30) as c:
            for p, b in bins.items():
                hist = c.get(f"/v1/bins/{b}").json()["history"]
                expect = answered[p] + ([keyed] if p == "random" else [])
                assert hist == expect, p
            again = c.post(
                f"/v1/bins/{bins['random']}/items",
                json={"width": 2, "height": 2},
                headers={"Idempotency-Key": "last"},
            )
            assert again.json() == keyed
            later = {p: [place(c, b, *it) for it in ITEMS[7:14]] for p, b in bins.items()}
            r = c.post(
                f"/v1/bins/{frame_bin}/frames",
                files={"depth": files["depth"]},
                data={"item_cells": "1x1"},
            )
            assert r.status_code == 200, r.text
            assert r.json()["step"] == 2
            assert c.get(f"/v1/bins/{frame_bin}").json()["history"][0] == frame_first
        for p, b in bins.items():
            items = ITEMS[:7] + ([(2, 2)] if p == "random" else []) + ITEMS[7:14]
            ref = _reference_answers(b, p, items)
            got = answered[p] + ([keyed] if p == "random" else []) + later[p]
            assert [a["action"] for a in got] == [a["action"] for a in ref], p
    finally:
        srv.stop()


# ---------------------------------------------------------------------- the CLI
def _serve(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    import os

    e = {k: v for k, v in os.environ.items() if k != "DEEPPACK_TOKEN"}
    e.update(env or {})
    e["PYTHONPATH"] = str(Path(__file__).parents[1] / "src")
    return subprocess.run(
        [sys.executable, "-m", "deeppack", "serve", *args],
        capture_output=True,
        text=True,
        env=e,
        timeout=60,
    )


@pytest.mark.parametrize(
    "args, words",
    [
        ([], "no token"),
        (["--no-auth", "--host", "0.0.0.0"], "only allowed on a loopback"),
        (["--token-file", "/nonexistent/token"], "cannot read --token-file"),
        (["--port", "70000", "--no-auth"], "--port must be in"),
    ],
)
def test_cli__refuses_without_a_token_or_off_loopback_no_auth(args, words):
    r = _serve(*args)
    assert r.returncode == 2, r.stderr
    assert words in r.stderr and "Traceback" not in r.stderr


def test_cli__corrupt_database_is_one_line(tmp_path):
    db = tmp_path / "x.db"
    db.write_bytes(b"not a database" * 100)
    r = _serve("--db", str(db), env={"DEEPPACK_TOKEN": "abc"})
    assert r.returncode == 2 and "not a deeppack serve database" in r.stderr


def test_cli__another_sqlite_database_is_refused_and_left_alone(tmp_path):
    import sqlite3

    db = tmp_path / "theirs.db"
    conn = sqlite3.connect(db)
    conn.execute("CREATE TABLE orders (id INTEGER)")
    conn.commit()
    conn.close()
    before = db.read_bytes()
    r = _serve("--db", str(db), env={"DEEPPACK_TOKEN": "abc"})
    assert r.returncode == 2 and "not one of deeppack serve's" in r.stderr
    assert db.read_bytes() == before
    r = _serve("--db", str(tmp_path / "nope" / "x.db"), env={"DEEPPACK_TOKEN": "abc"})
    assert r.returncode == 2 and "does not exist" in r.stderr


def test_the_rest_of_deeppack_never_imports_fastapi():
    code = (
        "import sys, deeppack, deeppack.cli, deeppack.serve.bins, deeppack.serve.store;"
        "deeppack.cli.build_parser();"
        "bad = [m for m in ('fastapi', 'starlette', 'uvicorn', 'pydantic') if m in sys.modules];"
        "assert not bad, bad"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("size", [(10, 10), (5, 5), (8, 5), (7, 9)])
def test_decide__hands_strong_agents_the_item_and_decides_as_act_does(size):
    """The server hands a strong agent its item without reading it back from the observation
    (``bins.act``): over random streams (cut-like, then oversized, so every gate opens) each
    answer's action is the one ``policy.act(observation, mask)`` of an independent copy gives."""
    from deeppack.serve.bins import fork

    W, H = size
    rng = np.random.default_rng(W * 100 + H)
    cache = PolicyCache()
    name = f"agent:{W}x{H}"
    for episode in range(6):
        b = Bin(f"b{episode}", W, H, name)
        twin = fork(cache.get(name), b.seed)
        for t in range(3 * W * H):
            big = t >= 6 and episode % 2  # from the 7th item on, items up to the bin's size
            w = int(rng.integers(1, (W if big else max(1, W // 2)) + 1))
            h = int(rng.integers(1, (H if big else max(1, H // 2)) + 1))
            item = check_item(w, h, W, H)
            obs, mask = observe(b.state, item, b.codec)
            want = int(twin.act(obs, mask))
            ans, nxt = b.decide(cache, item)
            assert ans["action"] == want, (size, episode, t)
            b.commit(json.dumps(ans), nxt, None, None)
            if nxt.full or b.state.pe >= 1.0:
                break


def test_answer_text__is_json_dumps_of_the_answer_exactly():
    """The server's answer text, its grid rows kept from earlier answers, is byte for byte
    ``json.dumps`` of the answer, for rectangle and polyomino bins of many sizes (rows seen
    before and new ones), and parses back to the answer."""
    from deeppack.serve.bins import answer_text

    rng = np.random.default_rng(12)
    cache = PolicyCache()
    for W, H, policy, items in (
        (10, 10, "agent:10x10", "rect"),
        (3, 7, "max-contact", "rect"),
        (12, 5, "first-fit", "polyomino"),
    ):
        b = Bin(f"t{W}x{H}", W, H, policy, items=items)
        for _ in range(3 * W):
            w, h = int(rng.integers(1, W // 2 + 1)), int(rng.integers(1, H // 2 + 1))
            ans, nxt = b.decide(cache, check_item(w, h, W, H))
            text = answer_text(ans, nxt.free)
            assert text == json.dumps(ans) and json.loads(text) == ans
            b.commit(text, nxt, None, None)


def test_replayed_policy__matches_an_uninterrupted_one():
    """After a restart a bin's policy is rebuilt by replaying its history: same next action."""
    items = ITEMS[:12]
    for policy in ("maxrects-bssf", "random", "agent:10x10", "guillotine-bssf-sas"):
        full = _reference_answers("abcd", policy, items)
        b = Bin("abcd", 10, 10, policy)
        for ans in full[:6]:
            b.replay(json.dumps(ans))
        cache = PolicyCache()
        for ans, it in zip(full[6:], items[6:], strict=True):
            got, nxt = b.decide(cache, check_item(*it, 10, 10))
            b.commit(json.dumps(got), nxt, None, None)
            assert got == ans, policy
        assert b.mismatches == 0
        assert np.array_equal(np.array(b.state.free), np.array(full[-1]["grid"]))


# ---------------------------------------------------------------------- polyomino bins
def _poly_items(seed: int, side: int = 10) -> list:
    """A perfectly packable stream of turned polyominoes with two rectangles mixed in."""
    from deeppack.generators import PolyominoCut

    rng = np.random.default_rng(seed)
    items = list(PolyominoCut(turn=True)(rng, side, side).items)[:12]
    return items[:3] + [Item(2, 1)] + items[3:] + [Item(1, 3)]


def _body(item) -> dict:
    if item.rectangular:
        return {"width": item.width, "height": item.height}
    return {"mask": item.mask.tolist()}


def place_poly(client, bin_id: str, item, **headers) -> dict:
    r = client.post(f"/v1/bins/{bin_id}/items", json=_body(item), headers=headers)
    assert r.status_code == 200, r.text
    return r.json()


@pytest.mark.parametrize("rotation", [False, True], ids=["as-arrived", "four-turns"])
def test_observe__is_the_polyomino_envs_observation_and_mask(rotation):
    env = DeepPackEnv(6, 6, items="polyomino", rotation=rotation)
    items = _poly_items(1, 6)
    obs, info = env.reset(options={"items": items})
    rng = np.random.default_rng(0)
    while env.current_item is not None:
        o, m = observe(env.state, env.current_item, env.codec)
        assert np.array_equal(o, obs) and np.array_equal(m, info["action_mask"])
        obs, _, _, _, info = env.step(int(rng.choice(np.flatnonzero(m))))


@pytest.mark.parametrize(
    "policy, rotation",
    [
        ("max-contact", False),
        ("bottom-left-fill", True),
        ("random", True),
        ("agent:10x10", True),
    ],
)
def test_polyomino_bin__answers_are_the_polyomino_env_episode(client, policy, rotation):
    """Masks posted to a polyomino bin: the decisions of a fresh policy playing
    ``DeepPackEnv(items="polyomino", rotation=...)`` on the same items, the rule's grids, the
    placed cells and orientation, and the mask kept in the history."""
    items = _poly_items(7)
    r = client.post(
        "/v1/bins",
        json={
            "width": 10,
            "height": 10,
            "policy": policy,
            "rotation": rotation,
            "items": "polyomino",
        },
    )
    assert r.status_code == 201, r.text
    made = r.json()
    assert made["items"] == "polyomino" and made["policy"] == policy
    bin_id = made["id"]
    answers = [place_poly(client, bin_id, it) for it in items]
    env = DeepPackEnv(10, 10, items="polyomino", rotation=rotation)
    obs, info = env.reset(options={"items": items})
    ref = get_policy(policy)
    ref.reset(Bin(bin_id, 10, 10, policy).seed)
    turned = 0
    for ans, item in zip(answers, items, strict=True):
        assert ans["item"] == [item.width, item.height]
        assert ans.get("mask") == (None if item.rectangular else item.mask.tolist())
        if env.current_item is None:
            assert ans["skip"] or ans["invalid"]
            continue
        before = env.free
        a = int(ref.act(obs, info["action_mask"]))
        obs, _, _, _, info = env.step(a)
        assert ans["action"] == a, (policy, ans["step"])
        assert ans["grid"] == env.free.tolist() and ans["pe"] == pytest.approx(env.pe)
        if ans["row"] is None:
            assert ans["orientation"] is None and ans["shape"] is None
            continue
        o = info["placement"]["orientation"] if rotation else 0
        assert ans["orientation"] == o and ans["rotated"] == (o != 0)
        turned += o != 0
        cells = np.zeros((10, 10), dtype=np.uint8)
        placed = item.quarter(o).mask
        cells[ans["row"] : ans["row"] + ans["height"], ans["col"] : ans["col"] + ans["width"]] = (
            placed
        )
        assert np.array_equal(before - env.free, cells)  # exactly the mask's cells
        assert ans["shape"] == (None if item.rectangular else placed.tolist())
    if policy == "bottom-left-fill":
        assert turned > 0  # the stream needs turns; the four orientations were used
    doc = client.get(f"/v1/bins/{bin_id}").json()
    assert doc["items"] == "polyomino" and doc["history"] == answers


def test_polyomino_bin__default_policy_is_max_contact_saying_why(client):
    r = client.post("/v1/bins", json={"width": 10, "height": 10, "items": "polyomino"})
    assert r.status_code == 201
    assert r.json()["policy"] == "max-contact" and "polyomino" in r.json()["policy_note"]


def test_rect_bin__answers_and_documents_unchanged(client):
    bin_id = new_bin(client, policy="first-fit")
    ans = place(client, bin_id, 2, 1)
    assert list(ans) == [
        "step", "item", "skip", "invalid", "row", "col", "width", "height", "rotated",
        "action", "pe", "grid",
    ]  # fmt: skip
    doc = client.get(f"/v1/bins/{bin_id}").json()
    assert "items" not in doc
    assert "items" not in next(
        b for b in client.get("/v1/bins").json()["bins"] if b["id"] == bin_id
    )


@pytest.mark.parametrize("policy", ["shelf", "skyline", "maxrects-bssf", "guillotine-bssf-sas"])
def test_polyomino_bin__rectangle_policies_refused_at_creation(client, policy):
    r = client.post(
        "/v1/bins", json={"width": 6, "height": 6, "policy": policy, "items": "polyomino"}
    )
    assert r.status_code == 422, r.text
    err = r.json()["error"]
    assert f"policy {policy} packs rectangles only" in err and "\n" not in err


def test_bins__unknown_items_kind_is_422(client):
    r = client.post("/v1/bins", json={"width": 6, "height": 6, "items": "hexagons"})
    assert r.status_code == 422 and "items" in r.json()["error"]


@pytest.mark.parametrize(
    "body, words",
    [
        ({"mask": []}, "the mask is empty"),
        ({"mask": [[0, 0], [0, 0]]}, "the mask is empty"),
        ({"mask": [[1, 2]]}, "mask cells must be 0 or 1, got 2"),
        ({"mask": [[1, True]]}, "mask cells must be 0 or 1, got True"),
        ({"mask": [[1, 0.5]]}, "mask cells must be 0 or 1"),
        ({"mask": [[1, 0], [0, 1]]}, "not 4-connected (2 separate parts)"),
        ({"mask": [[1]] * 7}, "larger than the 6 x 6 bin"),
        ({"mask": [[1] * 7]}, "larger than the 6 x 6 bin"),
        ({"mask": [[1, 1], [1]]}, "different lengths"),
        ({"mask": [[0, 1], [0, 1]]}, "empty border"),
        ({"mask": [1, 1]}, "mask row 0 is not a list"),
        ({"mask": "L"}, "mask"),
        ({"mask": [[1, 1]], "width": 2}, "not both"),
        ({"mask": [[1, 1]], "width": 2, "height": 1}, "not both"),
        ({}, "width: required"),
    ],
)
def test_polyomino_bin__bad_mask_is_422_naming_the_problem(client, body, words):
    r = client.post("/v1/bins", json={"width": 6, "height": 6, "items": "polyomino"})
    bin_id = r.json()["id"]
    r = client.post(f"/v1/bins/{bin_id}/items", json=body)
    assert r.status_code == 422, r.text
    err = r.json()["error"]
    assert words in err and "\n" not in err and len(err) < 300
    assert client.get(f"/v1/bins/{bin_id}").json()["history"] == []


def test_rect_bin__a_mask_is_422_saying_to_open_a_polyomino_bin(client):
    bin_id = new_bin(client)
    r = client.post(f"/v1/bins/{bin_id}/items", json={"mask": [[1, 0], [1, 1]]})
    assert r.status_code == 422 and '"items": "polyomino"' in r.json()["error"]
    assert client.get(f"/v1/bins/{bin_id}").json()["history"] == []


def test_polyomino_bin__idempotency_key_retry_returns_the_first_answer(client):
    r = client.post("/v1/bins", json={"width": 6, "height": 6, "items": "polyomino"})
    bin_id = r.json()["id"]
    el = {"mask": [[1, 0], [1, 1]]}
    a = client.post(f"/v1/bins/{bin_id}/items", json=el, headers={"Idempotency-Key": "m1"})
    b = client.post(f"/v1/bins/{bin_id}/items", json=el, headers={"Idempotency-Key": "m1"})
    assert a.json() == b.json() and b.headers["idempotent-replayed"] == "true"
    c = client.post(
        f"/v1/bins/{bin_id}/items", json={"mask": [[1, 1]]}, headers={"Idempotency-Key": "m1"}
    )
    assert c.status_code == 409
    assert len(client.get(f"/v1/bins/{bin_id}").json()["history"]) == 1


def _reference_poly(bin_id: str, policy: str, items: list, rotation: bool) -> list:
    b = Bin(bin_id, 10, 10, policy, rotation, items="polyomino")
    out = []
    for it in items:
        ans, nxt = b.decide(PolicyCache(), it)
        b.commit(ans, nxt, None, None)
        out.append(ans)
    return out


def test_polyomino_bin__kill9_and_restart_replays_and_continues(tmp_path):
    items = _poly_items(11)
    cases = {"random": True, "max-contact": True, "agent:10x10": False}
    srv = ServerProcess(tmp_path / "bins.db").start()
    try:
        with httpx.Client(base_url=srv.url, headers=srv.headers, timeout=30) as c:
            bins = {
                p: new_bin(c, policy=p, rotation=rot, items="polyomino") for p, rot in cases.items()
            }
            first = {p: [place_poly(c, b, it) for it in items[:7]] for p, b in bins.items()}
        srv.kill()
        srv.start()
        with httpx.Client(base_url=srv.url, headers=srv.headers, timeout=30) as c:
            for p, b in bins.items():
                doc = c.get(f"/v1/bins/{b}").json()
                assert doc["items"] == "polyomino" and doc["history"] == first[p], p
            later = {p: [place_poly(c, b, it) for it in items[7:]] for p, b in bins.items()}
        for p, b in bins.items():
            assert first[p] + later[p] == _reference_poly(b, p, items, cases[p]), p
    finally:
        srv.stop()


V1_SCHEMA = """
CREATE TABLE bins (id TEXT PRIMARY KEY, width INTEGER NOT NULL, height INTEGER NOT NULL,
    policy TEXT NOT NULL, rotation INTEGER NOT NULL, created REAL NOT NULL, calibration TEXT,
    reference BLOB);
CREATE TABLE steps (bin_id TEXT NOT NULL, step INTEGER NOT NULL, answer TEXT NOT NULL,
    idem_key TEXT, req_hash TEXT, PRIMARY KEY (bin_id, step));
CREATE UNIQUE INDEX steps_key ON steps (bin_id, idem_key) WHERE idem_key IS NOT NULL;
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
INSERT INTO meta VALUES ('version', '1');
"""


def test_store__a_version_1_database_is_migrated_and_its_bins_continue(tmp_path):
    """A database written before polyomino bins (no ``bins.items``) opens, its bins are
    rectangle bins, and they continue as an uninterrupted server would."""
    import sqlite3

    db = tmp_path / "v1.db"
    conn = sqlite3.connect(db)
    conn.executescript(V1_SCHEMA)
    old = _reference_answers("oldbin", "max-contact", ITEMS[:4])
    conn.execute("INSERT INTO bins VALUES ('oldbin', 10, 10, 'max-contact', 0, 1.0, NULL, NULL)")
    for k, ans in enumerate(old):
        conn.execute(
            "INSERT INTO steps VALUES ('oldbin', ?, ?, NULL, NULL)", (k + 1, json.dumps(ans))
        )
    conn.commit()
    conn.close()
    with ServerProcess(db) as srv, httpx.Client(base_url=srv.url, headers=srv.headers) as c:
        doc = c.get("/v1/bins/oldbin").json()
        assert doc["history"] == old and "items" not in doc
        more = [place(c, "oldbin", *it) for it in ITEMS[4:8]]
        assert old + more == _reference_answers("oldbin", "max-contact", ITEMS[:8])
        r = c.post("/v1/bins/oldbin/items", json={"mask": [[1, 0], [1, 1]]})
        assert r.status_code == 422
    conn = sqlite3.connect(db)
    assert conn.execute("SELECT value FROM meta WHERE key = 'version'").fetchone() == ("2",)
    assert conn.execute("SELECT items FROM bins").fetchall() == [("rect",)]


# ---------------------------------------------------------------------- frames on polyomino bins
L_CELLS = [(0, 0), (1, 0), (1, 1)]
"""An L of three 100 mm cubes: cells (row, col) of a 6 x 6 bin."""


def _cells_scene(cells, off_mm: float = 0.0):
    from deeppack.vision import Box, Scene

    x0 = y0 = 150.0 + off_mm
    return Scene(
        boxes=[Box(x0 + (c + 0.5) * 100, y0 + (r + 0.5) * 100, 100, 100, 90) for r, c in cells]
    )


@pytest.fixture(scope="module")
def l_frames(tmp_path_factory) -> dict:
    """Synthetic ``.npy`` frames: the empty bin, the bin with one box at cell (0, 1) (an L fits
    at (0, 0) around it, its 2 x 2 box does not), and the L alone (its mask is
    ``[[1, 0], [1, 1]]``); ``paths`` holds them as files for ``deeppack pack``."""
    import io

    from deeppack.vision import DepthCamera, Scene

    cam = DepthCamera(resolution=(320, 240))
    rng = np.random.default_rng(3)
    folder = tmp_path_factory.mktemp("l-frames")
    out: dict = {"paths": {}}
    scenes = [
        ("reference", Scene()),
        ("depth", _cells_scene([(0, 1)], -150.0)),
        ("item", _cells_scene(L_CELLS)),
    ]
    for name, scene in scenes:
        frame = cam.render(scene, rng)
        np.save(folder / f"{name}.npy", frame)
        buf = io.BytesIO()
        np.save(buf, frame)
        out[name] = buf.getvalue()
        out["paths"][name] = str(folder / f"{name}.npy")
    return out


def _pack_json(capsys, frames: dict, *flags: str) -> dict:
    from deeppack.cli import main

    p = frames["paths"]
    args = ["pack", "--depth", p["depth"], "--reference", p["reference"], "--item", p["item"]]
    assert main([*args, "--no-image", "--json", *flags]) == 0
    return json.loads(capsys.readouterr().out)


def _post_frame(client, bin_id: str, frames: dict, **data) -> dict:
    files = {k: frames[k] for k in ("depth", "reference", "item")}
    r = client.post(f"/v1/bins/{bin_id}/frames", files=files, data=data)
    assert r.status_code == 200, r.text
    return r.json()


@pytest.mark.parametrize("policy", ["first-fit", "max-contact"])
def test_frames__polyomino_bin_reads_an_l_shaped_item_as_deeppack_pack_does(
    client, capsys, l_frames, policy
):
    cli = _pack_json(capsys, l_frames, "--policy", policy)
    assert cli["item_mask"] == [[1, 0], [1, 1]]
    r = client.post(
        "/v1/bins", json={"width": 6, "height": 6, "policy": policy, "items": "polyomino"}
    )
    bin_id = r.json()["id"]
    ans = _post_frame(client, bin_id, l_frames)
    assert ans["mask"] == cli["item_mask"] and ans["item"] == cli["item_cells"] == [2, 2]
    assert ans["action"] == cli["action"] and ans["frame"]["grid"] == cli["grid"]
    assert [ans["row"], ans["col"]] == [cli["cell"]["row"], cli["cell"]["col"]]
    assert ans["frame"]["pixel"] == cli["pixel"] and ans["frame"]["region"] == cli["region"]
    assert ans["orientation"] == 0 and ans["shape"] == [[1, 0], [1, 1]]
    seen = np.array(cli["grid"], np.uint8)  # the bin after it: the L's three cells taken
    r0, c0 = ans["row"], ans["col"]
    seen[r0 : r0 + 2, c0 : c0 + 2] -= np.array([[1, 0], [1, 1]], np.uint8)
    assert ans["grid"] == seen.tolist() and ans["pe"] == pytest.approx(4 / 36)
    assert client.get(f"/v1/bins/{bin_id}").json()["history"] == [ans]
    if policy == "first-fit":
        assert [r0, c0] == [0, 0]  # the mask fits beside the box; its bounding box does not


def test_frames__item_box_rounds_the_l_up_to_its_box_on_a_polyomino_bin(client, capsys, l_frames):
    cli = _pack_json(capsys, l_frames, "--policy", "first-fit", "--item-box")
    assert cli["item_mask"] is None and cli["cell"] == {"row": 0, "col": 2}
    r = client.post(
        "/v1/bins", json={"width": 6, "height": 6, "policy": "first-fit", "items": "polyomino"}
    )
    bin_id = r.json()["id"]
    files = {k: l_frames[k] for k in ("depth", "reference", "item")}
    hdr = {"Idempotency-Key": "boxed"}
    r = client.post(
        f"/v1/bins/{bin_id}/frames", files=files, data={"item_box": "true"}, headers=hdr
    )
    assert r.status_code == 200, r.text
    ans = r.json()
    assert "mask" not in ans and ans["item"] == [2, 2] and ans["shape"] is None
    assert ans["action"] == cli["action"] and [ans["row"], ans["col"]] == [0, 2]
    # The same key without item_box is another request.
    r = client.post(f"/v1/bins/{bin_id}/frames", files=files, headers=hdr)
    assert r.status_code == 409 and "different request" in r.json()["error"]
    r = client.post(f"/v1/bins/{bin_id}/frames", files=files, data={"item_box": "maybe"})
    assert r.status_code == 422 and "item_box" in r.json()["error"]
    assert len(client.get(f"/v1/bins/{bin_id}").json()["history"]) == 1


def test_frames__rect_bin_still_rounds_an_l_up_to_its_box(client, capsys, l_frames):
    cli = _pack_json(capsys, l_frames, "--policy", "first-fit", "--item-box")
    bin_id = new_bin(client, width=6, height=6, policy="first-fit")
    ans = _post_frame(client, bin_id, l_frames)
    assert list(ans) == [
        "step", "item", "skip", "invalid", "row", "col", "width", "height", "rotated",
        "action", "pe", "grid", "frame",
    ]  # fmt: skip
    assert ans["item"] == [2, 2] and ans["action"] == cli["action"]
    assert [ans["row"], ans["col"]] == [0, 2] and ans["frame"]["grid"] == cli["grid"]
    other = new_bin(client, width=6, height=6, policy="first-fit")
    assert _post_frame(client, other, l_frames, item_box="true") == ans  # a no-op here


def test_frames__polyomino_bin_kill9_and_restart_replays_the_frame_masks(tmp_path, l_frames):
    """A randomized policy fed L frames and masks, killed and restarted: the history is kept
    and the next decisions are an uninterrupted bin's (the frame's mask replayed as posted)."""
    from deeppack.types import MaskItem

    srv = ServerProcess(tmp_path / "bins.db").start()
    ell = MaskItem(np.array([[1, 0], [1, 1]], np.uint8))
    posts = [("frame", None), ("item", Item(1, 2)), ("item", ell)]
    try:
        with httpx.Client(base_url=srv.url, headers=srv.headers, timeout=30) as c:
            r = c.post(
                "/v1/bins",
                json={"width": 6, "height": 6, "policy": "random", "items": "polyomino"},
            )
            bin_id = r.json()["id"]
            first = [_post_frame(c, bin_id, l_frames)]
            first += [place_poly(c, bin_id, it) for _, it in posts[1:]]
        srv.kill()
        srv.start()
        with httpx.Client(base_url=srv.url, headers=srv.headers, timeout=30) as c:
            assert c.get(f"/v1/bins/{bin_id}").json()["history"] == first
            files = {"depth": l_frames["depth"], "item": l_frames["item"]}
            r = c.post(f"/v1/bins/{bin_id}/frames", files=files)
            assert r.status_code == 200, r.text
            later = [r.json(), place_poly(c, bin_id, ell)]
        assert first[0]["mask"] == later[0]["mask"] == [[1, 0], [1, 1]]
        ref = Bin(bin_id, 6, 6, "random", items="polyomino")
        for got in first + later:
            seen = np.array(got["frame"]["grid"], np.uint8) if "frame" in got else None
            item = ell if "mask" in got else Item(*got["item"])
            ans, nxt = ref.decide(PolicyCache(), item, seen)
            ref.commit(ans, nxt, None, None)
            assert {k: v for k, v in got.items() if k != "frame"} == ans
    finally:
        srv.stop()
