// deeppack serve: the live view. Polls /v1/bins and each bin's new history (since=N);
// draws every bin with its items in colour, a step scrubber, the PE, and for frame-fed bins
// the latest depth frame with the grid read from it. No library, no CDN.
"use strict";

const POLL_MS = 400;
const bins = new Map(); // id -> {summary, history: [], frame, frameStep, frameImg}
let selected = null;
let token = null;

function readToken() {
  const m = location.hash.match(/token=([^&]+)/);
  if (m) {
    sessionStorage.setItem("deeppack-token", decodeURIComponent(m[1]));
    history.replaceState(null, "", location.pathname);
  }
  return sessionStorage.getItem("deeppack-token");
}

async function api(path, asBlob) {
  const headers = token ? { Authorization: "Bearer " + token } : {};
  const r = await fetch(path, { headers, cache: "no-store" });
  if (r.status === 401) throw Object.assign(new Error("unauthorized"), { status: 401 });
  if (!r.ok) throw new Error(path + ": " + r.status);
  return asBlob ? r.blob() : r.json();
}

function colour(k) { // the k-th placed item (1-based)
  return `hsl(${(k * 137.508) % 360}, 65%, 58%)`;
}

// The cells [row, col] an answer covered: a mask's cells as placed (`shape`, polyomino bins),
// else its whole rectangle.
function cellsOf(a) {
  const out = [];
  for (let r = 0; r < a.height; r++)
    for (let c = 0; c < a.width; c++)
      if (!a.shape || a.shape[r][c]) out.push([a.row + r, a.col + c]);
  return out;
}

// The bin after `step` answers: placements in colour, cells a camera saw occupied in grey.
function drawBin(canvas, b, step) {
  const ctx = canvas.getContext("2d");
  const W = b.summary.width, H = b.summary.height;
  const cell = Math.max(2, Math.floor(Math.min(canvas.width / W, canvas.height / H)));
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  ctx.fillStyle = "#fff";
  ctx.fillRect(0, 0, W * cell, H * cell);
  const covered = new Uint8Array(W * H);
  let placed = 0, coloured = 0, last = null;
  for (let i = 0; i < step; i++) {
    const a = b.history[i];
    if (a.row === null) continue;
    placed += 1;
    ctx.fillStyle = colour(placed);
    for (const [r, c] of cellsOf(a)) {
      ctx.fillRect(c * cell, r * cell, cell, cell);
      covered[r * W + c] = 1;
    }
    last = a;
  }
  const grid = step > 0 ? b.history[step - 1].grid : null;
  for (let r = 0; r < H; r++) {
    for (let c = 0; c < W; c++) {
      const occupied = grid && grid[r][c] === 0;
      if (occupied && !covered[r * W + c]) {
        ctx.fillStyle = "#9aa0aa";
        ctx.fillRect(c * cell, r * cell, cell, cell);
      }
      if (occupied && covered[r * W + c]) coloured += 1;
    }
  }
  ctx.strokeStyle = "rgba(0,0,0,.18)";
  ctx.lineWidth = 1;
  for (let c = 0; c <= W && cell >= 6; c++) {
    ctx.beginPath(); ctx.moveTo(c * cell + .5, 0); ctx.lineTo(c * cell + .5, H * cell); ctx.stroke();
  }
  for (let r = 0; r <= H && cell >= 6; r++) {
    ctx.beginPath(); ctx.moveTo(0, r * cell + .5); ctx.lineTo(W * cell, r * cell + .5); ctx.stroke();
  }
  if (last) { // outline the last item's cells: every edge not shared with another of them
    ctx.strokeStyle = "#111";
    ctx.lineWidth = 2;
    const mine = new Set(cellsOf(last).map(([r, c]) => r * W + c));
    ctx.beginPath();
    for (const k of mine) {
      const r = Math.floor(k / W), c = k % W, x = c * cell, y = r * cell;
      if (r === 0 || !mine.has(k - W)) { ctx.moveTo(x, y + 1); ctx.lineTo(x + cell, y + 1); }
      if (r === H - 1 || !mine.has(k + W)) { ctx.moveTo(x, y + cell - 1); ctx.lineTo(x + cell, y + cell - 1); }
      if (c === 0 || !mine.has(k - 1)) { ctx.moveTo(x + 1, y); ctx.lineTo(x + 1, y + cell); }
      if (c === W - 1 || !mine.has(k + 1)) { ctx.moveTo(x + cell - 1, y); ctx.lineTo(x + cell - 1, y + cell); }
    }
    ctx.stroke();
  }
  ctx.strokeStyle = "#1d2330";
  ctx.lineWidth = 2;
  ctx.strokeRect(1, 1, W * cell - 2, H * cell - 2);
  return coloured;
}

function drawFrame(b) {
  const canvas = document.getElementById("d-frame");
  const ctx = canvas.getContext("2d");
  const f = b.frame, img = b.frameImg;
  if (!f || !img) return;
  const s = Math.min(canvas.width / f.image[0], canvas.height / f.image[1]);
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  ctx.drawImage(img, 0, 0, f.image[0] * s, f.image[1] * s);
  const ans = b.history[f.step - 1];
  const P = (r, c) => [f.corners[r][c][0] * s, f.corners[r][c][1] * s];
  const H = f.corners.length - 1, W = f.corners[0].length - 1;
  const seen = ans && ans.frame ? ans.frame.grid : null;
  const unknown = new Set(((ans && ans.frame && ans.frame.unknown_cells) || []).map(([r, c]) => r * W + c));
  for (let r = 0; r < H; r++) {
    for (let c = 0; c < W; c++) {
      const quad = [P(r, c), P(r, c + 1), P(r + 1, c + 1), P(r + 1, c)];
      ctx.beginPath();
      ctx.moveTo(...quad[0]);
      for (const p of quad.slice(1)) ctx.lineTo(...p);
      ctx.closePath();
      if (unknown.has(r * W + c)) { ctx.fillStyle = "rgba(240,200,0,.45)"; ctx.fill(); }
      else if (seen && seen[r][c] === 0) { ctx.fillStyle = "rgba(220,40,40,.35)"; ctx.fill(); }
      ctx.strokeStyle = "rgba(0,255,255,.8)";
      ctx.lineWidth = 1;
      ctx.stroke();
    }
  }
  if (ans && ans.frame && ans.frame.pixel) {
    ctx.fillStyle = "#0f0";
    ctx.beginPath();
    ctx.arc(ans.frame.pixel[0] * s, ans.frame.pixel[1] * s, 5, 0, 2 * Math.PI);
    ctx.fill();
  }
  document.getElementById("d-frame-step").textContent = `(step ${f.step})`;
}

function describe(a) {
  if (!a) return "empty bin";
  const what = a.row === null
    ? (a.invalid ? "infeasible: discarded" : "skip")
    : `row ${a.row}, col ${a.col}${a.orientation ? `, ${a.orientation * 90}° turned` : a.rotated ? ", turned" : ""}`;
  const kind = a.mask ? " mask" : "";
  return `step ${a.step}: item ${a.item[0]} x ${a.item[1]}${kind} -> ${what}   PE ${(100 * a.pe).toFixed(1)} %`;
}

function renderCards() {
  const box = document.getElementById("bins");
  for (const [id, b] of bins) {
    let card = box.querySelector(`.card[data-id="${id}"]`);
    if (!card) {
      card = document.createElement("div");
      card.className = "card";
      card.dataset.id = id;
      card.innerHTML = `<canvas width="150" height="150"></canvas><div class="meta"></div>`;
      card.onclick = () => select(id);
      box.appendChild(card);
    }
    const n = b.history.length;
    const coloured = drawBin(card.querySelector("canvas"), b, n);
    const pe = n ? b.history[n - 1].pe : 0;
    card.dataset.steps = String(n);
    card.dataset.coloured = String(coloured);
    card.dataset.pe = pe.toFixed(4);
    card.querySelector(".meta").textContent =
      `${id.slice(0, 8)} · ${b.summary.width}x${b.summary.height} · ${b.summary.policy}\n` +
      `${n} steps · PE ${(100 * pe).toFixed(1)} %`;
    card.classList.toggle("selected", id === selected);
  }
  for (const card of [...box.querySelectorAll(".card")]) {
    if (!bins.has(card.dataset.id)) card.remove();
  }
}

function renderDetail() {
  const detail = document.getElementById("detail");
  const b = selected && bins.get(selected);
  detail.hidden = !b;
  if (!b) return;
  const slider = document.getElementById("d-step");
  const n = b.history.length;
  const follow = document.getElementById("d-follow").checked;
  slider.max = String(n);
  if (follow) slider.value = String(n);
  const step = Number(slider.value);
  document.getElementById("d-title").textContent =
    `bin ${selected} · ${b.summary.width} x ${b.summary.height} · ${b.summary.policy}`;
  drawBin(document.getElementById("d-bin"), b, step);
  document.getElementById("d-info").textContent = describe(b.history[step - 1]);
  const body = document.querySelector("#d-history tbody");
  if (body.dataset.bin !== selected || body.rows.length !== n) {
    body.dataset.bin = selected;
    body.innerHTML = "";
    for (const a of b.history) {
      const tr = body.insertRow();
      const what = a.row === null ? (a.invalid ? "discarded" : "skip") : `(${a.row}, ${a.col})${a.rotated ? " turned" : ""}`;
      for (const v of [a.step, `${a.item[0]} x ${a.item[1]}`, what, (100 * a.pe).toFixed(1) + " %"]) {
        tr.insertCell().textContent = v;
      }
    }
  }
  [...body.rows].forEach((tr, i) => tr.classList.toggle("current", i === step - 1));
  document.getElementById("d-frame-box").hidden = !b.frame;
  drawFrame(b);
}

function select(id) {
  selected = id;
  document.getElementById("d-follow").checked = true;
  renderCards();
  renderDetail();
}

async function poll() {
  try {
    const list = (await api("/v1/bins")).bins;
    const ids = new Set(list.map((s) => s.id));
    for (const id of [...bins.keys()]) if (!ids.has(id)) bins.delete(id);
    for (const s of list) {
      let b = bins.get(s.id);
      if (!b) { b = { summary: s, history: [], frame: null, frameStep: 0, frameImg: null }; bins.set(s.id, b); }
      b.summary = s;
      if (s.steps !== b.history.length) {
        const doc = await api(`/v1/bins/${s.id}?since=${b.history.length}`);
        if (doc.since === b.history.length) b.history.push(...doc.history);
        b.frame = doc.frame;
      }
      if (b.frame && b.frame.step !== b.frameStep && (s.id === selected)) {
        const blob = await api(`/v1/bins/${s.id}/frame.png`, true);
        b.frameImg = await createImageBitmap(blob);
        b.frameStep = b.frame.step;
      }
    }
    if (!selected && bins.size) selected = list[list.length - 1].id;
    if (selected && !bins.has(selected)) selected = null;
    renderCards();
    renderDetail();
    document.getElementById("status").textContent =
      `${bins.size} bins · updated ${new Date().toLocaleTimeString()}`;
    document.body.dataset.polls = String(Number(document.body.dataset.polls || 0) + 1);
  } catch (e) {
    if (e.status === 401) {
      document.getElementById("status").textContent = "this server needs its token";
      document.getElementById("login").hidden = false;
      return; // wait for the token
    }
    document.getElementById("status").textContent = "error: " + e.message;
  }
  setTimeout(poll, POLL_MS);
}

document.getElementById("login").addEventListener("submit", (ev) => {
  ev.preventDefault();
  token = document.getElementById("token").value.trim();
  sessionStorage.setItem("deeppack-token", token);
  document.getElementById("login").hidden = true;
  poll();
});
document.getElementById("d-step").addEventListener("input", () => {
  const b = bins.get(selected);
  document.getElementById("d-follow").checked = b && Number(document.getElementById("d-step").value) === b.history.length;
  renderDetail();
});

token = readToken();
poll();
