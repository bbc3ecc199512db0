"""The live web view in a real browser: headless Chromium (Debian's ``chromium``) driven by
Playwright with ``executable_path`` (no browser is downloaded).

Pins: the page at ``/`` (token from the URL fragment, never sent to the server in a URL) shows a
bin filling while a client places items: the step count it draws grows through several values
to the last answer, its coloured cells are the bin's occupied cells, the scrubber goes back in
history; a frame-fed bin shows its depth frame. Saves a screenshot (to ``docs/img/serve.png``
when ``DEEPPACK_UPDATE_SCREENSHOT=1``, so a test run leaves the tree clean).
"""

from __future__ import annotations

import os
import shutil
import threading
import time
from pathlib import Path

import pytest

httpx = pytest.importorskip("httpx")
pytest.importorskip("fastapi")
sync_api = pytest.importorskip("playwright.sync_api")

from deeppack.serve.process import ServerProcess  # noqa: E402
from deeppack.vision import examples as ex  # noqa: E402

CANDIDATES = ("/usr/lib/chromium/chromium", "/usr/bin/chromium", "/usr/bin/chromium-browser")
ROOT = Path(__file__).resolve().parents[1]


def chromium() -> str | None:
    env = os.environ.get("DEEPPACK_CHROMIUM")
    if env:
        return env
    for c in CANDIDATES:
        if Path(c).is_file() and os.access(c, os.X_OK):
            return c
    return shutil.which("chromium")


CHROMIUM = chromium()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="no Chromium: install Debian's chromium (apt-get install chromium; `make test` does "
    "it as root) or set DEEPPACK_CHROMIUM",
)

ITEMS = [(3, 2), (2, 2), (4, 1), (2, 3), (1, 1), (3, 3), (2, 1), (1, 2), (4, 2), (2, 2), (1, 3)]


def test_web_view__shows_a_bin_fill_as_a_client_places_items(tmp_path):
    srv = ServerProcess(tmp_path / "bins.db").start()
    try:
        c = httpx.Client(base_url=srv.url, headers=srv.headers, timeout=30)
        frame_bin = c.post("/v1/bins", json={"width": 6, "height": 6}).json()["id"]
        d = ex.data_dir()
        r = c.post(
            f"/v1/bins/{frame_bin}/frames",
            files={
                "depth": (d / "bin.png").read_bytes(),
                "reference": (d / "empty.png").read_bytes(),
                "item": (d / "item.png").read_bytes(),
            },
            data={"bin_mm": "600x600"},
        )
        assert r.status_code == 200, r.text
        bin_id = c.post("/v1/bins", json={"width": 10, "height": 10}).json()["id"]
        answers: list[dict] = []

        def fill() -> None:
            with httpx.Client(base_url=srv.url, headers=srv.headers, timeout=30) as cc:
                for w, h in ITEMS:
                    time.sleep(0.35)
                    rr = cc.post(f"/v1/bins/{bin_id}/items", json={"width": w, "height": h})
                    answers.append(rr.json())

        with sync_api.sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"]
            )
            page = browser.new_page(viewport={"width": 1280, "height": 860})
            page.goto(f"{srv.url}/#token={srv.token}")
            card = page.locator(f'.card[data-id="{bin_id}"]')
            card.wait_for(timeout=15000)
            filler = threading.Thread(target=fill)
            filler.start()
            seen = set()
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                seen.add(int(card.get_attribute("data-steps") or 0))
                if len(answers) == len(ITEMS) and max(seen) == len(ITEMS):
                    break
                time.sleep(0.1)
            filler.join()
            assert max(seen) == len(ITEMS), seen
            assert len(seen) >= 3, f"the page did not update while the bin filled: {seen}"
            last = answers[-1]
            occupied = sum(row.count(0) for row in last["grid"])
            assert int(card.get_attribute("data-coloured")) == occupied > 0
            assert card.get_attribute("data-pe") == f"{last['pe']:.4f}"
            # The canvas really holds colour: sample the cell of the first placement.
            first = answers[0]
            rgb = page.evaluate(
                """([id, r, c]) => {
                    const cv = document.querySelector(`.card[data-id="${id}"] canvas`);
                    const cell = Math.floor(Math.min(cv.width / 10, cv.height / 10));
                    const px = cv.getContext('2d').getImageData(c * cell + cell / 2,
                                                                r * cell + cell / 2, 1, 1).data;
                    return [px[0], px[1], px[2]];
                }""",
                [bin_id, first["row"], first["col"]],
            )
            assert max(rgb) - min(rgb) > 40, f"no colour drawn at the first item: {rgb}"
            # The scrubber: back to step 3 of the selected (the newest) bin.
            card.click()
            page.locator("#d-step").fill("3")
            assert page.locator("#d-info").inner_text().startswith("step 3:")
            assert page.locator("#d-history tbody tr").count() == len(ITEMS)
            # The frame-fed bin: its depth frame with the grid.
            page.locator(f'.card[data-id="{frame_bin}"]').click()
            page.locator("#d-frame-box").wait_for(state="visible", timeout=5000)
            page.wait_for_function(
                "() => document.getElementById('d-frame-step').textContent.includes('step 1')",
                timeout=5000,
            )
            page.wait_for_timeout(300)
            shot = tmp_path / "serve.png"  # both bins' cards, the frame-fed one opened
            page.screenshot(path=str(shot), full_page=True)
            browser.close()
        assert shot.stat().st_size > 10_000
        if os.environ.get("DEEPPACK_UPDATE_SCREENSHOT") == "1":
            out = ROOT / "docs" / "img" / "serve.png"
            out.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(shot, out)
    finally:
        srv.stop()


def test_web_view__asks_for_the_token_and_shows_nothing_without_it(tmp_path):
    srv = ServerProcess(tmp_path / "bins.db").start()
    try:
        with sync_api.sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
            page = browser.new_page()
            page.goto(srv.url + "/")
            page.locator("#login").wait_for(state="visible", timeout=10000)
            assert "needs its token" in page.locator("#status").inner_text()
            page.fill("#token", srv.token)
            page.click("#login button")
            page.wait_for_function("() => Number(document.body.dataset.polls || 0) > 0")
            assert "0 bins" in page.locator("#status").inner_text()
            browser.close()
    finally:
        srv.stop()


def test_web_view__draws_a_mask_items_cells_not_its_bounding_box(tmp_path):
    srv = ServerProcess(tmp_path / "bins.db").start()
    try:
        with httpx.Client(base_url=srv.url, headers=srv.headers, timeout=30) as c:
            body = {"width": 4, "height": 4, "policy": "first-fit", "items": "polyomino"}
            bin_id = c.post("/v1/bins", json=body).json()["id"]
            r = c.post(f"/v1/bins/{bin_id}/items", json={"mask": [[1, 0], [1, 1]]})
            assert r.status_code == 200 and (r.json()["row"], r.json()["col"]) == (0, 0)
        with sync_api.sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"]
            )
            page = browser.new_page()
            page.goto(f"{srv.url}/#token={srv.token}")
            card = page.locator(f'.card[data-id="{bin_id}"][data-steps="1"]')
            card.wait_for(timeout=15000)
            assert card.get_attribute("data-coloured") == "3"
            rgb = page.evaluate(
                """([id]) => {
                    const cv = document.querySelector(`.card[data-id="${id}"] canvas`);
                    const cell = Math.floor(Math.min(cv.width / 4, cv.height / 4));
                    const at = (r, c) => Array.from(cv.getContext('2d').getImageData(
                        c * cell + cell / 2, r * cell + cell / 2, 1, 1).data.slice(0, 3));
                    return [at(0, 0), at(1, 0), at(1, 1), at(0, 1)];
                }""",
                [bin_id],
            )
            browser.close()
        *item_cells, gap = rgb
        assert all(max(px) - min(px) > 40 for px in item_cells), rgb  # coloured
        assert gap == [255, 255, 255], rgb  # the mask's empty corner stays white
    finally:
        srv.stop()
