// Commissioning page of the thermal gateway: live view, reset, teach-in, zone editor, event log,
// integrator view, ISO 13855. Plain JavaScript, no libraries, no network beyond the gateway that served it.
"use strict";

const $ = (id) => document.getElementById(id);
const STATE_COLOURS = { RUN: "#1e8e3e", SLOW: "#e8a200", STOP: "#c62828" };
const ROLE_COLOURS = { protective: "#ff5252", warning: "#ffc107", monitor: "#40c4ff" };
const FENCE_COLOUR = "#e040fb";
const EVENTS_PAGE = 50;

const page = {
  config: null,
  live: null,        // last live header
  samples: null,     // Uint16Array of the last frame
  token: sessionStorage.getItem("gateway_token") || new URLSearchParams(location.search).get("token") || "",
  frames: 0,         // live messages drawn (tests read this)
  editing: null,     // zones being edited: [{name, role, points: [[x,y],...]}], null = not editing
  fences: null,      // fences being edited: [{name, line: [[x,y],[x,y]]}]
  editSet: 0,        // the zone set being edited
  selected: -1,      // selected zone index (or fence index when selKind === "fence")
  selKind: "zone",
  drawingNew: false, // "zone" | "fence" | false
  mode: null,        // null | "add" | "remove": point tools that work with touch as with a mouse
  drag: null,        // {kind, item, point}
  undo: [], redo: [],
  dirty: false,
  proposal: null,
  picking: false,    // the ISO tab waits for a click on the hazard
  hazard: null,      // [x_m, y_m]
  hm: null, hmInv: null,  // pixel <-> floor homography from the server (gateway.geometry), null = no mounting
  evOffset: 0,
  camera: null,      // the camera shown large and edited (null = the first one); several cameras: one each
  streams: {},       // camera name -> {live, samples, frames, ws}: the live view of every camera
};
window.gatewayPage = page;

// --- colour map: "ironbow"-like, 256 entries, computed here -------------------------------------------
const LUT = (() => {
  const stops = [[0, 0, 0, 10], [0.15, 40, 0, 110], [0.35, 150, 0, 150], [0.55, 220, 60, 40],
                 [0.75, 250, 150, 0], [0.9, 255, 220, 60], [1, 255, 255, 240]];
  const lut = new Uint8ClampedArray(256 * 3);
  for (let i = 0; i < 256; i++) {
    const v = i / 255;
    let k = 0;
    while (k < stops.length - 2 && v > stops[k + 1][0]) k++;
    const [a, b] = [stops[k], stops[k + 1]];
    const f = (v - a[0]) / (b[0] - a[0]);
    for (let c = 0; c < 3; c++) lut[i * 3 + c] = a[c + 1] + f * (b[c + 1] - a[c + 1]);
  }
  return lut;
})();

function drawColorbar() {
  const cb = $("colorbar"), ctx = cb.getContext("2d");
  const img = ctx.createImageData(256, 1);
  for (let i = 0; i < 256; i++) img.data.set([LUT[i * 3], LUT[i * 3 + 1], LUT[i * 3 + 2], 255], i * 4);
  const tmp = document.createElement("canvas");
  tmp.width = 256; tmp.height = 1;
  tmp.getContext("2d").putImageData(img, 0, 0);
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(tmp, 0, 0, cb.width, cb.height);
}

// --- floor geometry: the server's homography (fitted to gateway.geometry), applied here ------------------
function applyH(m, x, y) {
  const u = m[0][0] * x + m[0][1] * y + m[0][2], v = m[1][0] * x + m[1][1] * y + m[1][2];
  const w = m[2][0] * x + m[2][1] * y + m[2][2];
  return [u / w, v / w];
}

function invert3(m) {
  const [[a, b, c], [d, e, f], [g, h, i]] = m;
  const A = e * i - f * h, B = -(d * i - f * g), C = d * h - e * g;
  const det = a * A + b * B + c * C;
  if (!det) return null;
  return [[A / det, -(b * i - c * h) / det, (b * f - c * e) / det],
          [B / det, (a * i - c * g) / det, -(a * f - c * d) / det],
          [C / det, -(a * h - b * g) / det, (a * e - b * d) / det]];
}
const toFloor = (x, y) => applyH(page.hm, x, y);
const toPixel = (xm, ym) => applyH(page.hmInv, xm, ym);
const r1 = (v) => Math.round(v * 10) / 10;
const r2 = (v) => Math.round(v * 100) / 100;

// --- requests -----------------------------------------------------------------------------------------
function authHeaders(extra = {}) {
  return page.token ? { ...extra, "X-Gateway-Token": page.token } : extra;
}

async function getJSON(url) {
  const r = await fetch(url, { headers: authHeaders(), cache: "no-store" });
  if (!r.ok) {
    let msg = `HTTP ${r.status}`;
    try { msg += ": " + (await r.json()).error; } catch (e) { /* not JSON */ }
    throw new Error(`${url.split("?")[0]}: ${msg}`);
  }
  return r.json();
}

async function postJSON(url, body) {
  // JSON + a custom header: a non-simple request, which no other site's page can send to the gateway
  const r = await fetch(url, { method: "POST",
                               headers: authHeaders({ "Content-Type": "application/json", "X-Gateway-Client": "page" }),
                               body: JSON.stringify(body) });
  let data;
  try { data = await r.json(); } catch (e) { data = { ok: false, error: await r.text() }; }
  data.httpStatus = r.status;
  return data;
}

async function loadConfig() {
  page.config = await getJSON("/api/config" + (page.camera ? `?camera=${encodeURIComponent(page.camera)}` : ""));
  const c = page.config;
  if (!page.camera) page.camera = c.camera;
  renderCameras();
  renderCells(c.cells, false);
  const acc = $("access");
  acc.textContent = c.can_write ? "editing allowed" : "read-only";
  acc.className = "pill" + (c.can_write ? " write" : "");
  $("edit-start").disabled = !c.can_write;
  page.hm = c.floor_homography;
  page.hmInv = page.hm ? invert3(page.hm) : null;
  $("vx-head").textContent = page.hm ? "x (m)" : "x (px)";
  $("vy-head").textContent = page.hm ? "y (m)" : "y (px)";
  $("iso-hazard-row").querySelectorAll("input, #iso-pick").forEach((el) => { el.disabled = !page.hm; });
  $("teach-confirm-text").textContent = c.teach_confirmation;
  const role = $("zone-role");
  role.innerHTML = "";
  for (const r of c.roles) role.append(new Option(r, r));
  const sets = $("set-select");
  sets.innerHTML = "";
  for (const s of c.zone_sets) {
    sets.append(new Option(`${s.index}: ${s.name}${s.index === c.zone_set ? " (active)" : ""}${s.editable ? "" : " (preset)"}`,
                           String(s.index)));
  }
  sets.value = String(page.editing ? page.editSet : c.zone_set);
  renderIntegrator();
  showTeach();
}

// --- live view: one WebSocket per camera (one camera: /ws as ever) ------------------------------------
const several = (list) => Array.isArray(list) && list.length > 1;

function connect(camera) {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const q = new URLSearchParams();
  if (camera !== null) q.set("camera", camera);
  if (page.token) q.set("token", page.token);
  const qs = q.toString();
  const ws = new WebSocket(`${proto}//${location.host}/ws${qs ? `?${qs}` : ""}`);
  const key = camera === null ? "" : camera;
  page.streams[key] = page.streams[key] || { live: null, samples: null, frames: 0 };
  ws.binaryType = "arraybuffer";
  ws.onopen = () => { $("conn").textContent = "live"; $("conn").className = "pill ok"; };
  ws.onclose = () => {
    $("conn").textContent = "disconnected"; $("conn").className = "pill bad";
    showState({ state: "STOP", reason: "no connection to the gateway", flags: [] });
    if (page.config && several(page.config.cells)) {
      renderCells(page.config.cells.map((c) => ({ ...c, state: "STOP", reason: "no connection to the gateway", flags: [] })), true);
    }
    setTimeout(() => connect(camera), 1000);
  };
  ws.onmessage = (ev) => onLive(key, ev.data);
}

function connectAll() {
  const c = page.config;
  if (c && several(c.cameras)) for (const cam of c.cameras) connect(cam.name);
  else connect(null);
}

function onLive(key, buf) {
  const n = new DataView(buf).getUint32(0, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, n)));
  const count = header.w * header.h;
  const stream = page.streams[key];
  stream.samples = count ? new Uint16Array(buf, 4 + n, count) : null;
  stream.live = header;
  stream.frames++;
  if (several(header.cells)) renderCells(header.cells, true);
  if (page.config && several(page.config.cameras)) drawThumb(key);
  if (key !== "" && key !== page.camera) return;
  page.samples = stream.samples;
  page.live = header;
  page.frames++;
  showState(header);
  showFigures(header);
  showTeach();
  draw();
}

// --- several cameras: a live image of each, one chosen for the large view and the editor ----------------
function renderCameras() {
  const c = page.config, box = $("cameras");
  const multi = several(c.cameras);
  box.hidden = !multi;
  $("camera-title").hidden = !multi;
  $("camera-title").textContent = multi ? `camera ${c.camera} (cells ${(c.cameras.find((k) => k.name === c.camera) || { cells: [] }).cells.join(", ")})` : "";
  $("teach-title").textContent = multi ? `Teach-in (camera ${c.camera})` : "Teach-in";
  if (!multi) { box.innerHTML = ""; return; }
  if (box.children.length !== c.cameras.length) {
    box.innerHTML = "";
    for (const cam of c.cameras) {
      const fig = document.createElement("figure");
      fig.dataset.camera = cam.name;
      const cv = document.createElement("canvas");
      cv.width = 160; cv.height = 120;
      const cap = document.createElement("figcaption");
      fig.append(cv, cap);
      fig.onclick = () => chooseCamera(cam.name);
      box.append(fig);
    }
  }
  for (const fig of box.children) {
    fig.classList.toggle("selected", fig.dataset.camera === c.camera);
    drawThumb(fig.dataset.camera);
  }
}

async function chooseCamera(name) {
  if (name === page.camera) return;
  if (page.editing !== null && page.dirty && !confirm("Discard the edits of this camera's zones?")) return;
  if (page.editing !== null) stopEditing();
  page.camera = name;
  const stream = page.streams[name];
  page.live = stream ? stream.live : null;
  page.samples = stream ? stream.samples : null;
  page.hazard = null;
  await loadConfig();
  if (page.live) { showState(page.live); showFigures(page.live); }
  showTeach();
  draw();
}

function drawThumb(name) {
  const fig = document.querySelector(`#cameras figure[data-camera="${CSS.escape(name)}"]`);
  const stream = page.streams[name];
  if (!fig) return;
  const cv = fig.querySelector("canvas"), ctx = cv.getContext("2d");
  const h = stream && stream.live;
  ctx.fillStyle = "#000"; ctx.fillRect(0, 0, cv.width, cv.height);
  const cap = fig.querySelector("figcaption");
  if (!h) { cap.textContent = `${name}: waiting`; return; }
  const w = h.w || 160, hh = h.h || 120;
  if (cv.width !== w || cv.height !== hh) { cv.width = w; cv.height = hh; }
  if (stream.samples) paintSamples(ctx, stream.samples, w, hh, 1, 1);
  for (const z of h.zones) {
    if (!z.points.length) continue;
    ctx.strokeStyle = z.clear === null ? "#9aa0a6" : z.clear ? "#69f0ae" : (ROLE_COLOURS[z.role] || "#fff");
    ctx.lineWidth = 1;
    ctx.beginPath();
    z.points.forEach(([x, y], k) => (k ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
    ctx.closePath(); ctx.stroke();
  }
  for (const b of h.blobs) {
    const [x0, y0, x1, y1] = b.bbox;
    ctx.strokeStyle = "#fff"; ctx.strokeRect(x0, y0, x1 - x0, y1 - y0);
  }
  const cam = h.camera || {};
  cap.textContent = `${name} · ${(cam.fps || 0).toFixed(1)} fps · ${cam.faults && cam.faults.length ? cam.faults.join(", ") : "no fault"}` +
    ` · cells ${(cam.cells || []).join(", ")}`;
}

// --- several cells: a state banner each, with its reset ---------------------------------------------------
function renderCells(cells, live) {
  const box = $("cells");
  const multi = several(cells);
  box.hidden = !multi;
  $("banner").hidden = multi;
  if (!multi) { box.innerHTML = ""; return; }
  if (box.children.length !== cells.length) {
    box.innerHTML = "";
    for (const cell of cells) {
      const b = document.createElement("div");
      b.className = "banner STOP";
      b.dataset.cell = cell.name;
      for (const cls of ["cell-name", "cell-state", "cell-reason"]) {
        const span = document.createElement("span"); span.className = cls; b.append(span);
      }
      const reset = document.createElement("button");
      reset.type = "button"; reset.className = "cell-reset"; reset.textContent = "Reset"; reset.hidden = true;
      reset.onclick = () => resetCell(cell.name, b);
      const result = document.createElement("span"); result.className = "result cell-result";
      const details = document.createElement("span"); details.className = "cell-details";
      b.append(reset, result, details);
      box.append(b);
    }
  }
  cells.forEach((cell, i) => {
    const b = box.children[i];
    if (!live && b.dataset.shown) return;  // the configuration's copy is older than the live one
    if (live) b.dataset.shown = "1";
    const state = STATE_COLOURS[cell.state] ? cell.state : "STOP";
    b.className = "banner " + state;
    b.querySelector(".cell-name").textContent = cell.name;
    b.querySelector(".cell-state").textContent = state;
    b.querySelector(".cell-reason").textContent = cell.reason || "";
    const faults = cell.faults && cell.faults.length ? cell.faults.join(", ") : "none";
    b.querySelector(".cell-details").textContent = `people ${cell.people || 0} · faults ${faults} · cameras ` +
      `${(cell.cameras || []).join(", ")} · Modbus unit ${cell.modbus_unit_id} · CANopen node ${cell.canopen_node_id}`;
    const waiting = (cell.flags || []).includes("waiting_for_reset");
    const reset = b.querySelector(".cell-reset");
    reset.hidden = !waiting;
    reset.disabled = !(page.config && page.config.can_write);
    reset.title = reset.disabled ? "the reset needs the token" : `Reset the restart interlock of ${cell.name} (like Modbus coil 0 of unit ${cell.modbus_unit_id})`;
    const res = b.querySelector(".cell-result");
    if (!waiting && res.className.includes("ok")) res.textContent = "";
  });
}

async function resetCell(name, banner) {
  const res = await postJSON("/api/reset", { cell: name });
  const el = banner.querySelector(".cell-result");
  el.textContent = res.ok ? "reset requested" : `reset refused: ${res.error}`;
  el.className = "result cell-result " + (res.ok ? "ok" : "error");
}

function showState(h) {
  const b = $("banner");
  const state = STATE_COLOURS[h.state] ? h.state : "STOP";
  b.className = "banner " + state;
  $("state").textContent = state;
  $("reason").textContent = h.reason || "";
  const waiting = (h.flags || []).includes("waiting_for_reset");
  const reset = $("reset");
  reset.hidden = !waiting;
  reset.disabled = !(page.config && page.config.can_write);
  reset.title = reset.disabled ? "the reset needs the token" : "Reset the restart interlock (like Modbus coil 0)";
  if (!waiting && $("reset-result").className.includes("ok")) $("reset-result").textContent = "";
}

function showFigures(h) {
  $("people").textContent = h.people;
  $("faults").textContent = h.faults.length ? h.faults.join(", ") : "none";
  $("flags").textContent = h.flags.length ? h.flags.join(", ") : "–";
  $("fps").textContent = h.fps.toFixed(1);
  $("latency").textContent = `${h.latency_ms} ms (age ${h.frame_age_ms} ms + ${h.processing_us} µs)`;
  $("dropped").textContent = h.dropped;
  $("seq").textContent = h.seq === null ? "–" : h.seq;
  $("counter").textContent = h.counter;
  $("crc").textContent = h.profile_crc || "–";
  $("active-set").textContent = h.zone_set;
  $("tmin").textContent = h.w ? `${h.tmin.toFixed(1)} °C` : "–";
  $("tmax").textContent = h.w ? `${h.tmax.toFixed(1)} °C` : "–";
  const body = $("zone-table").tBodies[0];
  body.innerHTML = "";
  for (const z of h.zones) {
    const tr = body.insertRow();
    tr.dataset.zone = z.name;
    tr.insertCell().textContent = z.name;
    tr.insertCell().textContent = z.role;
    const st = tr.insertCell();
    st.textContent = z.clear === null ? "not in a cell" : z.clear ? "clear" : "occupied";
    st.className = z.clear === null ? "zone-unused" : z.clear ? "zone-clear" : "zone-occupied";
    tr.insertCell().textContent = z.people;
  }
  const fb = $("fence-table").tBodies[0];
  fb.innerHTML = "";
  for (const f of h.fences || []) {
    const tr = fb.insertRow();
    tr.dataset.fence = f.name;
    for (const v of [f.name, f.counts ? f.counts[0] : "–", f.counts ? f.counts[1] : "–"]) tr.insertCell().textContent = v;
  }
  $("fence-table").hidden = !(h.fences || []).length;
  if (h.registers.length) updateRegisterValues(h.registers);
}

// --- reset and teach-in ---------------------------------------------------------------------------------
async function reset() {
  const res = await postJSON("/api/reset", {});
  const el = $("reset-result");
  el.textContent = res.ok ? "reset requested" : `reset refused: ${res.error}`;
  el.className = "result " + (res.ok ? "ok" : "error");
}

function showTeach() {
  const t = (page.live && page.live.teach) || (page.config && page.config.teach);
  $("teach").hidden = !t;
  if (!t) return;
  const can = page.config && page.config.can_write;
  const bar = $("teach-progress");
  let text;
  if (t.teaching) {
    const pct = t.progress === null || t.progress === undefined ? null : Math.round(t.progress * 100);
    text = `teaching… the state is STOP${pct === null ? "" : `, ${pct} % (${t.elapsed_s} of ${t.total_s} s)`}`;
    bar.hidden = false; bar.value = t.progress || 0;
  } else {
    bar.hidden = true;
    text = t.sha256 ? `taught cell model sha256 ${t.sha256.slice(0, 16)}… (${t.frames} frames, ${r1(t.duration_s)} s` +
      `${t.taught_at ? `, ${t.taught_at}` : ""})` : `no taught cell model (teach-in ${t.mode})`;
  }
  if (t.problem) text += `\n${t.problem}`;
  $("teach-state").textContent = text;
  $("teach-start").disabled = !can || t.teaching || !$("teach-confirm").checked;
  $("teach-cancel").disabled = !can || !t.teaching;
  $("teach-confirm").disabled = !can || t.teaching;
}

async function teach(action) {
  const body = { action };
  if (page.config && several(page.config.cameras)) body.camera = page.camera;
  if (action === "start") body.confirm_empty = $("teach-confirm").checked;
  const res = await postJSON("/api/teach", body);
  const el = $("teach-result");
  el.textContent = res.ok ? res.message : `refused: ${res.error}`;
  el.className = "result " + (res.ok ? "ok" : "error");
  if (res.ok) $("teach-confirm").checked = false;
  showTeach();
}

// --- drawing ------------------------------------------------------------------------------------------
const frameCanvas = document.createElement("canvas");

function frameSize() {
  const w = (page.live && page.live.w) || (page.config && page.config.width) || 160;
  const h = (page.live && page.live.h) || (page.config && page.config.height) || 120;
  return [w, h];
}

// the samples through the colour map onto ctx, scaled to cw x ch (1, 1: the frame's own size)
function paintSamples(ctx, s, w, hh, cw, ch) {
  if (frameCanvas.width !== w || frameCanvas.height !== hh) { frameCanvas.width = w; frameCanvas.height = hh; }
  const fctx = frameCanvas.getContext("2d");
  const img = fctx.createImageData(w, hh);
  const d = img.data;
  for (let i = 0, j = 0; i < s.length; i++, j += 4) {
    const k = (s[i] >> 8) * 3;
    d[j] = LUT[k]; d[j + 1] = LUT[k + 1]; d[j + 2] = LUT[k + 2]; d[j + 3] = 255;
  }
  fctx.putImageData(img, 0, 0);
  ctx.imageSmoothingEnabled = false;
  if (cw === 1 && ch === 1) ctx.drawImage(frameCanvas, 0, 0);
  else ctx.drawImage(frameCanvas, 0, 0, cw, ch);
}

function draw() {
  const cv = $("thermal"), ctx = cv.getContext("2d");
  const h = page.live;
  ctx.fillStyle = "#000";
  ctx.fillRect(0, 0, cv.width, cv.height);
  const [w, hh] = frameSize();
  const sx = cv.width / w, sy = cv.height / hh;
  if (h && page.samples) paintSamples(ctx, page.samples, w, hh, cv.width, cv.height);
  const zones = page.editing || (h ? h.zones : []);
  zones.forEach((z, i) => drawZone(ctx, z, sx, sy, i));
  const fences = page.fences || (h ? h.fences || [] : (page.config ? page.config.fences : []));
  fences.forEach((f, i) => drawFence(ctx, f, sx, sy, i));
  for (const b of h ? h.blobs : []) {
    const [x0, y0, x1, y1] = b.bbox;
    ctx.strokeStyle = "#ffffff"; ctx.lineWidth = 1.5; ctx.setLineDash([4, 3]);
    ctx.strokeRect(x0 * sx, y0 * sy, (x1 - x0) * sx, (y1 - y0) * sy);
    ctx.setLineDash([]);
    ctx.fillStyle = "#ffffff"; ctx.font = "bold 13px system-ui, sans-serif";
    ctx.fillText(`#${b.id} ${b.peak_c.toFixed(1)} °C${b.people > 1 ? ` ×${b.people}` : ""}`, x0 * sx, y0 * sy - 4);
  }
  if (page.hazard && page.hmInv) {
    const [px, py] = toPixel(page.hazard[0], page.hazard[1]);
    ctx.strokeStyle = "#ffffff"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(px * sx, py * sy, 7, 0, 2 * Math.PI); ctx.moveTo(px * sx - 10, py * sy);
    ctx.lineTo(px * sx + 10, py * sy); ctx.moveTo(px * sx, py * sy - 10); ctx.lineTo(px * sx, py * sy + 10); ctx.stroke();
    ctx.fillStyle = "#fff"; ctx.fillText("hazard", px * sx + 9, py * sy - 9);
  }
  drawScaleBar(ctx, w, hh, sx, sy);
}

function drawScaleBar(ctx, w, hh, sx, sy) {
  if (!page.hm || !page.hmInv) return;
  const x0 = w * 0.06, y0 = hh * 0.94;
  const [fx, fy] = toFloor(x0, y0);
  let metres = 1, len = 0;
  for (const m of [0.25, 0.5, 1, 2, 5, 10]) {
    const [x1, y1] = toPixel(fx + m, fy);
    len = Math.hypot((x1 - x0) * sx, (y1 - y0) * sy);
    metres = m;
    if (len >= 50) break;
  }
  page.scaleBar = null;
  if (!isFinite(len) || len <= 0 || len > 400) return;
  page.scaleBar = { metres, px: len };  // canvas pixels for `metres` on the floor (tests read it)
  ctx.fillStyle = "#000000aa"; ctx.fillRect(x0 * sx - 6, y0 * sy - 20, len + 12, 28);
  ctx.strokeStyle = "#fff"; ctx.lineWidth = 3;
  ctx.beginPath(); ctx.moveTo(x0 * sx, y0 * sy); ctx.lineTo(x0 * sx + len, y0 * sy); ctx.stroke();
  ctx.fillStyle = "#fff"; ctx.font = "12px system-ui, sans-serif";
  ctx.fillText(`${metres} m (on the floor here)`, x0 * sx, y0 * sy - 6);
}

function drawZone(ctx, z, sx, sy, i) {
  if (!z.points.length) return;
  const editing = page.editing !== null;
  const selected = editing && page.selKind === "zone" && i === page.selected;
  let colour = ROLE_COLOURS[z.role] || "#ffffff";
  if (!editing) colour = z.clear === null ? "#9aa0a6" : z.clear ? "#69f0ae" : (z.role === "protective" ? "#ff1744" : z.role === "warning" ? "#ffc400" : "#40c4ff");
  ctx.strokeStyle = colour;
  ctx.lineWidth = selected ? 3 : 2;
  ctx.beginPath();
  z.points.forEach(([x, y], k) => (k ? ctx.lineTo(x * sx, y * sy) : ctx.moveTo(x * sx, y * sy)));
  if (!(editing && page.drawingNew === "zone" && selected)) ctx.closePath();
  ctx.stroke();
  if (!editing && z.clear === false) { ctx.fillStyle = colour + "33"; ctx.fill(); }
  ctx.fillStyle = colour; ctx.font = "12px system-ui, sans-serif";
  const [lx, ly] = z.points[0];
  ctx.fillText(`${z.name} (${z.role})${editing ? "" : z.clear === null ? " not in a cell" : z.clear ? " clear" : ` occupied ${z.people}`}`, lx * sx + 3, ly * sy + 13);
  if (editing) {
    for (const [x, y] of z.points) {
      ctx.fillStyle = selected ? "#ffffff" : colour;
      ctx.fillRect(x * sx - 4, y * sy - 4, 8, 8);
    }
  }
}

function drawFence(ctx, f, sx, sy, i) {
  if (!f.line || !f.line.length) return;
  const editing = page.fences !== null;
  const selected = editing && page.selKind === "fence" && i === page.selected;
  ctx.strokeStyle = FENCE_COLOUR; ctx.lineWidth = selected ? 3 : 2; ctx.setLineDash([8, 4]);
  ctx.beginPath();
  f.line.forEach(([x, y], k) => (k ? ctx.lineTo(x * sx, y * sy) : ctx.moveTo(x * sx, y * sy)));
  ctx.stroke(); ctx.setLineDash([]);
  ctx.fillStyle = FENCE_COLOUR; ctx.font = "12px system-ui, sans-serif";
  const [lx, ly] = f.line[0];
  ctx.fillText(`${f.name}${f.counts ? ` in ${f.counts[0]} out ${f.counts[1]}` : ""}`, lx * sx + 3, ly * sy - 5);
  if (editing) for (const [x, y] of f.line) { ctx.fillStyle = selected ? "#fff" : FENCE_COLOUR; ctx.fillRect(x * sx - 4, y * sy - 4, 8, 8); }
}

// --- pointer: mouse, pen and touch alike (pointer events) --------------------------------------------------
function imagePoint(ev) {
  const cv = $("thermal"), r = cv.getBoundingClientRect();
  const [w, h] = frameSize();
  const x = Math.max(0, Math.min(w, ((ev.clientX - r.left) / r.width) * w));
  const y = Math.max(0, Math.min(h, ((ev.clientY - r.top) / r.height) * h));
  return [Math.round(x * 10) / 10, Math.round(y * 10) / 10, w, h];
}

function snapped(x, y) {
  if (!$("snap").checked) return [x, y];
  const [w] = frameSize(), scale = $("thermal").getBoundingClientRect().width / w;
  for (const z of page.editing || []) {  // to a corner of another zone first (shared edges line up)
    for (const p of z.points) if (Math.hypot(p[0] - x, p[1] - y) * scale < 8 && !(page.drag && p === dragged())) return [p[0], p[1]];
  }
  if (page.hm && page.hmInv) {  // to a 0.1 m grid on the floor
    const [xm, ym] = toFloor(x, y);
    const [px, py] = toPixel(Math.round(xm * 10) / 10, Math.round(ym * 10) / 10);
    return [r1(px), r1(py)];
  }
  return [Math.round(x), Math.round(y)];
}

function dragged() {
  const d = page.drag;
  if (!d) return null;
  return d.kind === "zone" ? page.editing[d.item].points[d.point] : page.fences[d.item].line[d.point];
}

function onPointerMove(ev) {
  const [x, y, w, h] = imagePoint(ev);
  const lv = page.live;
  let text = "";
  if (lv && page.samples) {
    const ix = Math.min(w - 1, Math.floor(x)), iy = Math.min(h - 1, Math.floor(y));
    const v = page.samples[iy * w + ix];
    const t = lv.tmin + (v / 65535) * (lv.tmax - lv.tmin);
    text = `${t.toFixed(1)} °C at (${ix}, ${iy})`;
  }
  if (page.hm) {
    const [xm, ym] = toFloor(x, y);
    if (isFinite(xm) && isFinite(ym)) text += ` · floor x ${xm.toFixed(2)} m, y ${ym.toFixed(2)} m`;
  }
  if (text) $("pointer").textContent = text;
  if (page.drag) {
    if (page.longPress && Math.hypot(ev.clientX - page.longPress.x, ev.clientY - page.longPress.y) > 6) cancelLongPress();
    const [px, py] = snapped(x, y);
    const d = page.drag;
    if (d.kind === "zone") page.editing[d.item].points[d.point] = [px, py];
    else page.fences[d.item].line[d.point] = [px, py];
    changed(false);
    draw();
  }
}

function nearestPoint(x, y, onlyKind = null, onlyItem = -1) {
  let best = null, bestD = Infinity;
  const [w] = frameSize();
  const scale = $("thermal").getBoundingClientRect().width / w;
  const visit = (kind, list, key) => list.forEach((it, i) => {
    if ((onlyKind && kind !== onlyKind) || (onlyItem >= 0 && i !== onlyItem)) return;
    it[key].forEach(([px, py], pi) => {
      const d = Math.hypot(px - x, py - y) * scale;
      if (d < bestD) { bestD = d; best = { kind, item: i, point: pi }; }
    });
  });
  visit("zone", page.editing || [], "points");
  visit("fence", page.fences || [], "line");
  return bestD <= 14 ? best : (onlyItem >= 0 ? best : null);
}

function cancelLongPress() { if (page.longPress) clearTimeout(page.longPress.timer); page.longPress = null; }

function onPointerDown(ev) {
  const [x0, y0] = imagePoint(ev);
  if (page.picking) { pickHazard(x0, y0); return; }
  if (page.editing === null) return;
  const [x, y] = snapped(x0, y0);
  if (page.drawingNew === "zone") {
    pushUndo();
    page.editing[page.selected].points.push([x, y]);
    changed(); draw(); renderVertices();
    return;
  }
  if (page.drawingNew === "fence") {
    pushUndo();
    const f = page.fences[page.selected];
    f.line.push([x, y]);
    if (f.line.length === 2) finishZone();
    changed(); draw(); renderVertices();
    return;
  }
  const remove = page.mode === "remove" || ev.altKey;
  const add = page.mode === "add" || ev.shiftKey;
  if (remove && page.selKind === "zone" && page.selected >= 0) {
    const hit = nearestPoint(x, y, "zone", page.selected);
    removePoint(hit);
    return;
  }
  if (add && page.selKind === "zone" && page.selected >= 0) {
    pushUndo();
    insertPoint(page.editing[page.selected], [x, y]);
    changed(); draw(); renderVertices();
    return;
  }
  const hit = nearestPoint(x0, y0);
  if (hit) {
    pushUndo();
    page.drag = hit;
    select(hit.kind, hit.item);
    try { $("thermal").setPointerCapture(ev.pointerId); } catch (e) { /* a pointer that is already gone */ }
    if (ev.pointerType === "touch" && hit.kind === "zone") {  // long-press on a point removes it
      page.longPress = { x: ev.clientX, y: ev.clientY, timer: setTimeout(() => {
        page.drag = null; page.longPress = null; page.undo.pop(); removePoint(hit);
      }, 650) };
    }
  }
}

function removePoint(hit) {
  const z = hit && page.editing[hit.item];
  if (!z || z.points.length <= 3) { editorMessage("A zone keeps at least 3 points.", ""); return; }
  pushUndo();
  z.points.splice(hit.point, 1);
  changed(); draw(); renderVertices();
}

// insert a point into the polygon edge it is closest to
function insertPoint(z, p) {
  let best = 0, bestD = Infinity;
  for (let i = 0; i < z.points.length; i++) {
    const a = z.points[i], b = z.points[(i + 1) % z.points.length];
    const d = Math.hypot(a[0] - p[0], a[1] - p[1]) + Math.hypot(b[0] - p[0], b[1] - p[1]) - Math.hypot(a[0] - b[0], a[1] - b[1]);
    if (d < bestD) { bestD = d; best = i + 1; }
  }
  z.points.splice(best, 0, p);
}

// --- zone editor --------------------------------------------------------------------------------------
const HINTS = {
  view: "Live view. \"Edit zones\" copies a zone set into the editor; nothing changes in the gateway until you validate and confirm.",
  editing: "Drag a point to move it. \"+ point\" then tap an edge adds a point, \"− point\" then tap a point removes it " +
    "(with a mouse: shift-click / alt-click; on a touch screen a long press on a point removes it). " +
    "\"New zone\" / \"New fence\" to draw. Undo and redo: the buttons or Ctrl+Z / Ctrl+Y.",
  zone: "Click (tap) the corners of the new zone on the image, then \"Finish\".",
  fence: "Click (tap) the two ends of the new fence on the image.",
  validated: "Valid. Check the new CRC (and any protection lost below), then \"Confirm and apply\".",
  lost: "This edit removes protection: tick the confirmation of exactly the listed losses, then \"Confirm and apply\".",
  pick: "Click (tap) the hazard (the robot's reach) on the image.",
};

function setHint(step) { page.step = step; $("hint").textContent = HINTS[step] || ""; }

function snapshot() { return JSON.stringify({ zones: page.editing, fences: page.fences }); }

function pushUndo() { page.undo.push(snapshot()); if (page.undo.length > 100) page.undo.shift(); page.redo = []; updateUndo(); }

function restore(s) {
  const d = JSON.parse(s);
  page.editing = d.zones; page.fences = d.fences;
  const list = page.selKind === "zone" ? page.editing : page.fences;
  page.selected = Math.min(page.selected, list.length - 1);
  page.drawingNew = false; $("zone-finish").disabled = true;
  changed(); refreshZoneSelect(); draw();
}

function undo() { if (!page.undo.length) return; page.redo.push(snapshot()); restore(page.undo.pop()); updateUndo(); }
function redo() { if (!page.redo.length) return; page.undo.push(snapshot()); restore(page.redo.pop()); updateUndo(); }
function updateUndo() {
  $("undo").disabled = page.editing === null || !page.undo.length;
  $("redo").disabled = page.editing === null || !page.redo.length;
}

function changed(render = true) {
  page.dirty = true;
  invalidateProposal();
  if (render) renderVertices();
}

function setTools(editing) {
  for (const id of ["zone-new", "fence-new", "edit-cancel", "validate", "zone-delete", "mode-add", "mode-remove"]) $(id).disabled = !editing;
  if (!editing) for (const id of ["zone-finish", "apply"]) $(id).disabled = true;
  setMode(null);
  updateUndo();
}

function startEditing() {
  if (page.editing !== null && page.dirty && !confirm("Discard the edits in progress and start again?")) return;
  const c = page.config;
  const index = Number($("set-select").value || c.zone_set);
  const set = c.zone_sets.find((s) => s.index === index);
  if (!set || !set.editable) {
    editorMessage(`Zone set ${index} uses a preset: edit it in the profile file.`, "error");
    return;
  }
  page.editSet = index;
  page.editing = set.zones.map((z) => ({ name: z.name, role: z.role, points: z.points.map((p) => [p[0], p[1]]) }));
  page.fences = c.fences.map((f) => ({ name: f.name, line: f.line.map((p) => [p[0], p[1]]) }));
  page.selKind = "zone";
  page.selected = page.editing.length ? 0 : -1;
  page.undo = []; page.redo = []; page.dirty = false; page.proposal = null;
  setTools(true);
  refreshZoneSelect();
  showLost(null);
  editorMessage(`Editing zone set ${index} (${set.name})${index === c.zone_set ? ", the active one" : ""}` +
    `${several(c.cameras) ? ` of camera ${c.camera}` : ""}. ` +
    "Nothing changes in the gateway until you validate and confirm.", "");
  setHint("editing");
  draw();
}

function stopEditing() {
  page.editing = null; page.fences = null; page.selected = -1; page.drawingNew = false; page.proposal = null;
  page.dirty = false; page.undo = []; page.redo = [];
  $("apply").textContent = "Confirm and apply";
  setTools(false);
  refreshZoneSelect();
  showLost(null);
  setHint("view");
  draw();
}

function refreshZoneSelect() {
  const sel = $("zone-select");
  sel.innerHTML = "";
  (page.editing || []).forEach((z, i) => sel.append(new Option(z.name || `(zone ${i})`, `zone:${i}`)));
  (page.fences || []).forEach((f, i) => sel.append(new Option(`fence ${f.name}`, `fence:${i}`)));
  sel.value = `${page.selKind}:${page.selected}`;
  const item = selectedItem();
  $("zone-name").value = item ? item.name : "";
  $("zone-role").value = item && page.selKind === "zone" ? item.role : "protective";
  $("zone-role").disabled = page.selKind !== "zone";
  renderVertices();
}

function selectedItem() {
  const list = page.selKind === "zone" ? page.editing : page.fences;
  return list && page.selected >= 0 ? list[page.selected] : null;
}

function select(kind, i) { page.selKind = kind; page.selected = i; refreshZoneSelect(); draw(); }

function renderVertices() {
  const body = $("vertex-table").tBodies[0];
  body.innerHTML = "";
  const item = selectedItem();
  $("vertex-table").hidden = !item;
  if (!item) return;
  const pts = page.selKind === "zone" ? item.points : item.line;
  pts.forEach((p, k) => {
    const tr = body.insertRow();
    tr.insertCell().textContent = k;
    const [vx, vy] = page.hm ? toFloor(p[0], p[1]).map(r2) : p;
    for (const [axis, value] of [[0, vx], [1, vy]]) {
      const input = document.createElement("input");
      input.type = "number"; input.step = page.hm ? "0.05" : "1"; input.value = value;
      input.dataset.vertex = k; input.dataset.axis = axis;
      input.onchange = () => setVertex(k, axis, Number(input.value));
      tr.insertCell().append(input);
    }
    const del = document.createElement("button");
    del.type = "button"; del.textContent = "×"; del.title = "remove this point";
    del.disabled = page.selKind !== "zone" || pts.length <= 3;
    del.onclick = () => removePoint({ kind: "zone", item: page.selected, point: k });
    tr.insertCell().append(del);
  });
}

function setVertex(k, axis, value) {
  const item = selectedItem();
  if (!item || !isFinite(value)) return;
  pushUndo();
  const pts = page.selKind === "zone" ? item.points : item.line;
  if (page.hm) {
    const f = toFloor(pts[k][0], pts[k][1]);
    f[axis] = value;
    pts[k] = toPixel(f[0], f[1]).map(r1);
  } else {
    pts[k][axis] = value;
  }
  changed(); draw();
}

function newZone() {
  let n = 1;
  const names = new Set(page.editing.map((z) => z.name));
  while (names.has(`zone${n}`)) n++;
  pushUndo();
  page.editing.push({ name: `zone${n}`, role: "protective", points: [] });
  page.selKind = "zone"; page.selected = page.editing.length - 1;
  page.drawingNew = "zone";
  $("zone-finish").disabled = false; $("zone-new").disabled = true; $("fence-new").disabled = true;
  refreshZoneSelect(); changed();
  setHint("zone");
  editorMessage("Click the corners of the new zone on the image, then Finish.", "");
}

function newFence() {
  let n = 1;
  const names = new Set(page.fences.map((f) => f.name));
  while (names.has(`fence${n}`)) n++;
  pushUndo();
  page.fences.push({ name: `fence${n}`, line: [] });
  page.selKind = "fence"; page.selected = page.fences.length - 1;
  page.drawingNew = "fence";
  $("zone-finish").disabled = false; $("zone-new").disabled = true; $("fence-new").disabled = true;
  refreshZoneSelect(); changed();
  setHint("fence");
}

function finishZone() {
  page.drawingNew = false;
  $("zone-finish").disabled = true; $("zone-new").disabled = false; $("fence-new").disabled = false;
  setHint("editing");
  draw();
}

function deleteSelected() {
  if (page.selected < 0) return;
  pushUndo();
  const list = page.selKind === "zone" ? page.editing : page.fences;
  list.splice(page.selected, 1);
  if (!list.length && page.selKind === "fence") page.selKind = "zone";
  const now = page.selKind === "zone" ? page.editing : page.fences;
  page.selected = Math.min(page.selected, now.length - 1);
  finishZone();
  refreshZoneSelect(); changed(); draw();
}

function setMode(mode) {
  page.mode = page.mode === mode ? null : mode;
  $("mode-add").setAttribute("aria-pressed", String(page.mode === "add"));
  $("mode-remove").setAttribute("aria-pressed", String(page.mode === "remove"));
}

function invalidateProposal() {
  if (page.proposal) editorMessage("Changed since validation: validate again.", "");
  page.proposal = null;
  $("apply").disabled = true;
  $("apply").textContent = "Confirm and apply";
  showLost(null);
  if (page.step === "validated" || page.step === "lost") setHint("editing");
}

function editorMessage(text, kind) {
  const el = $("editor-result");
  el.textContent = text;
  el.className = "result " + kind;
}

function showLost(lost) {
  $("lost").hidden = !lost || !lost.length;
  $("lost-confirm").checked = false;
  const ul = $("lost-list");
  ul.innerHTML = "";
  for (const line of lost || []) { const li = document.createElement("li"); li.textContent = line; ul.append(li); }
}

function updateApply() {
  const p = page.proposal;
  $("apply").disabled = !p || (p.lost && p.lost.length > 0 && !$("lost-confirm").checked);
}

async function validate() {
  if (page.drawingNew) finishZone();
  const zones = page.editing.map((z) => ({ name: z.name, role: z.role, polygon: z.points }));
  const fences = page.fences.map((f) => ({ name: f.name, line: f.line }));
  const res = await postJSON("/api/zones/validate", { camera: page.config.camera, zone_set: page.editSet, zones, fences });
  if (res.ok) {
    page.proposal = res;
    $("apply").textContent = `Confirm and apply (CRC ${res.crc32})`;
    showLost(res.lost);
    setHint(res.lost && res.lost.length ? "lost" : "validated");
    editorMessage(`Valid. New profile CRC-32 ${res.crc32} (now ${res.current_crc32}).\n` +
      (res.saves_to ? `Applying saves the zones to ${res.saves_to}.` :
        "The gateway has no profile file: applying changes it in memory only.") +
      (res.protective_changed ? "\nA protective zone changes: the cell goes through STOP (and needs a reset in manual restart)." : "") +
      "\nConfirm to apply: the safety logic uses the new zones from the next frame.", "ok");
  } else if (res.errors) {
    editorMessage("Not valid:\n" + res.errors.map((e) => `${e.path || "profile"}: ${e.message}`).join("\n"), "error");
  } else {
    editorMessage(`Refused (HTTP ${res.httpStatus}): ${res.error}`, "error");
  }
  updateApply();
}

async function apply() {
  const p = page.proposal;
  if (!p) return;
  const body = { proposal: p.proposal, crc32: p.crc32 };
  if (p.lost && p.lost.length) body.confirm_lost = p.lost;
  const res = await postJSON("/api/zones/apply", body);
  if (res.ok) {
    stopEditing();
    editorMessage(`Applied: profile CRC-32 ${res.crc32}. ${res.message}`, "ok");
    await loadConfig();
  } else {
    page.proposal = null; $("apply").disabled = true; showLost(null);
    editorMessage(`Not applied (HTTP ${res.httpStatus}): ${res.error}`, "error");
  }
}

// --- event log ----------------------------------------------------------------------------------------
function eventQuery(extra = {}) {
  const p = new URLSearchParams();
  if ($("ev-kind").value) p.set("kind", $("ev-kind").value);
  if ($("ev-text").value) p.set("q", $("ev-text").value);
  for (const [k, v] of Object.entries(extra)) p.set(k, v);
  if (page.token) p.set("token", page.token);
  return p.toString();
}

function localTime(ts) {
  const d = new Date(ts * 1000);
  const pad = (n, k = 2) => String(n).padStart(k, "0");
  return `${d.getFullYear()}-${pad(d.getMonth() + 1)}-${pad(d.getDate())} ${pad(d.getHours())}:${pad(d.getMinutes())}:` +
    `${pad(d.getSeconds())}.${pad(d.getMilliseconds(), 3)}`;
}

function eventZone(e) {
  if (e.zone) return String(e.zone);
  if (e.fence) return `fence ${e.fence}`;
  if (Array.isArray(e.zones)) return e.zones.join(", ");
  return "";
}

function geometryText(changes) {
  return (changes || []).map((c) => {
    const name = c.zone || c.name || (c.zone_set !== undefined ? `zone set ${c.zone_set}` : "zone");
    const fmt = (g) => (g === null || g === undefined ? "none" : JSON.stringify(g));
    return `${name}: before ${fmt(c.before)}\n  after ${fmt(c.after)}`;
  }).join("\n");
}

function eventDetails(cell, e) {
  const skip = new Set(["ts", "kind", "zone", "changes", "t"]);
  const parts = [];
  for (const [k, v] of Object.entries(e)) {
    if (skip.has(k) || v === null || v === "" || (Array.isArray(v) && !v.length)) continue;
    parts.push(`${k.replace(/_/g, " ")}: ${typeof v === "object" ? JSON.stringify(v) : v}`);
  }
  const p = document.createElement("span");
  p.textContent = parts.join(" · ");
  cell.append(p);
  if (e.changes && e.changes.length) {
    const d = document.createElement("details");
    const s = document.createElement("summary");
    s.textContent = "geometry before / after";
    const pre = document.createElement("pre");
    pre.textContent = geometryText(e.changes);
    d.append(s, pre);
    cell.append(d);
  }
}

async function loadEvents() {
  const q = eventQuery();
  $("ev-csv").href = "/events.csv" + (q ? `?${q}` : "");
  const data = await getJSON("/api/events?" + eventQuery({ page_size: EVENTS_PAGE, offset: page.evOffset }));
  const sel = $("ev-kind"), current = sel.value;
  sel.innerHTML = "";
  sel.append(new Option("all", ""));
  for (const k of data.kinds) sel.append(new Option(k, k));
  sel.value = current;
  const body = $("ev-table").tBodies[0];
  body.innerHTML = "";
  for (const e of data.events.slice().reverse()) {
    const tr = body.insertRow();
    tr.dataset.kind = e.kind;
    tr.insertCell().textContent = localTime(e.ts);
    tr.insertCell().textContent = e.kind;
    tr.insertCell().textContent = eventZone(e);
    eventDetails(tr.insertCell(), e);
  }
  const first = data.total ? page.evOffset + 1 : 0, last = Math.min(data.total, page.evOffset + EVENTS_PAGE);
  $("ev-page").textContent = `${first}–${last} of ${data.total} (newest first)`;
  $("ev-newer").disabled = page.evOffset === 0;
  $("ev-older").disabled = last >= data.total;
}

// --- integrator view ----------------------------------------------------------------------------------
function renderIntegrator() {
  const c = page.config;
  const body = $("mb-table").tBodies[0];
  body.innerHTML = "";
  for (const f of c.status_block) {
    const tr = body.insertRow();
    tr.dataset.address = f.address;
    tr.dataset.words = f.words;
    tr.insertCell().textContent = f.words > 1 ? `${f.address}–${f.address + f.words - 1}` : f.address;
    tr.insertCell().textContent = f.name;
    tr.insertCell().textContent = f.words;
    const v = tr.insertCell(); v.className = "num value";
    v.textContent = f.value.join(" ");
    tr.insertCell().textContent = f.meaning;
  }
  const more = $("mb-more");
  more.innerHTML = "";
  for (const [kind, defs] of Object.entries(c.modbus)) {
    if (kind === "input_registers" || !Array.isArray(defs)) continue;
    const h = document.createElement("h2"); h.textContent = kind.replace(/_/g, " ");
    more.append(h, tableOf(defs.map(({ table, ...rest }) => rest)));  // the heading names the table
  }
  renderCanopen(c.canopen);
  const fb = $("fault-table").tBodies[0];
  fb.innerHTML = "";
  for (const f of c.faults) {
    const tr = fb.insertRow();
    for (const v of [f.bit, f.name, f.emcy, f.meaning]) tr.insertCell().textContent = v;
  }
}

function renderCanopen(co) {
  const el = $("co-table");
  el.innerHTML = "";
  if (!co.available) { el.textContent = "The CANopen mapping is not available in this build."; return; }
  const note = document.createElement("p");
  const of = page.config && several(page.config.cells) ? `cell ${co.cell}, ` : "";
  note.textContent = co.live ? `${of}node ${co.node_id}, NMT ${co.state}: live values` :
    `${of}node ${co.node_id}: CANopen is disabled in this profile (canopen.enabled), mapping only`;
  el.append(note);
  for (const t of co.tpdos) {
    const h = document.createElement("h2");
    h.textContent = `${t.name}, COB-ID ${t.cob_id}, ${t.length} bytes` + (t.payload ? `: ${t.payload}` : "");
    el.append(h, tableOf(t.entries));
  }
}

async function pollCanopen() {
  if (!$("tab-integrator").classList.contains("active") || !page.config || !page.config.canopen.live) return;
  const cell = page.config.canopen.cell;
  renderCanopen(await getJSON("/api/canopen" + (cell ? `?cell=${encodeURIComponent(cell)}` : "")));
}

function tableOf(rows) {
  const t = document.createElement("table");
  if (!rows.length) return t;
  const cols = Object.keys(rows[0]);
  const hr = t.createTHead().insertRow();
  for (const k of cols) { const th = document.createElement("th"); th.textContent = k; hr.append(th); }
  const b = t.createTBody();
  for (const r of rows) {
    const tr = b.insertRow();
    for (const k of cols) tr.insertCell().textContent = typeof r[k] === "object" ? JSON.stringify(r[k]) : r[k];
  }
  return t;
}

function updateRegisterValues(regs) {
  for (const tr of $("mb-table").tBodies[0].rows) {
    const a = Number(tr.dataset.address), n = Number(tr.dataset.words);
    tr.querySelector(".value").textContent = regs.slice(a, a + n).join(" ");
  }
}

// --- ISO 13855 ----------------------------------------------------------------------------------------
function pickHazard(x, y) {
  page.picking = false;
  const [xm, ym] = toFloor(x, y);
  page.hazard = [r2(xm), r2(ym)];
  $("iso-hx").value = page.hazard[0]; $("iso-hy").value = page.hazard[1];
  setHint(page.editing ? "editing" : "view");
  draw();
  isoCalc();
}

async function isoCalc() {
  const p = new URLSearchParams({ stopping_time_ms: $("iso-stop").value, plc_poll_ms: $("iso-poll").value || "0",
                                  plc_cycle_ms: $("iso-cycle").value || "0", height_mm: $("iso-h").value || "0" });
  if (page.config && several(page.config.cameras)) p.set("camera", page.camera);
  if (page.hm && $("iso-hx").value !== "" && $("iso-hy").value !== "") {
    p.set("hazard_x_m", $("iso-hx").value); p.set("hazard_y_m", $("iso-hy").value);
    page.hazard = [Number($("iso-hx").value), Number($("iso-hy").value)];
  }
  const el = $("iso-result");
  const body = $("iso-zones").tBodies[0];
  body.innerHTML = "";
  try {
    const r = await getJSON(`/api/min_distance?${p}`);
    el.className = "result ok";
    el.textContent = `${r.formula}\nS ≈ ${Math.round(r.s_mm)} mm (t1 ${(r.t1_s * 1000).toFixed(1)} ms from the measured frame period ` +
      `${(r.frame_period_s * 1000).toFixed(1)} ms and processing p99 ${(r.processing_p99_s * 1000).toFixed(2)} ms).\n${r.note}` +
      (page.hm ? "" : "\nSet `mounting` in the profile to check the zones' distances to the hazard in metres.");
    for (const z of r.zones || []) {
      const tr = body.insertRow();
      tr.className = z.ok ? "zone-clear" : "zone-occupied";
      for (const v of [z.zone, `${Math.round(z.distance_mm)} mm`, `${Math.round(z.s_mm)} mm`, z.message]) tr.insertCell().textContent = v;
    }
  } catch (e) {
    el.className = "result error"; el.textContent = String(e.message || e);
  }
  draw();
}

// --- wiring -------------------------------------------------------------------------------------------
function wire() {
  const cv = $("thermal");
  cv.addEventListener("pointermove", onPointerMove);
  cv.addEventListener("pointerdown", onPointerDown);
  window.addEventListener("pointerup", () => { page.drag = null; cancelLongPress(); renderVertices(); });
  window.addEventListener("pointercancel", () => { page.drag = null; cancelLongPress(); });
  window.addEventListener("keydown", (e) => {
    if (page.editing === null || !(e.ctrlKey || e.metaKey) || e.target.tagName === "INPUT") return;
    if (e.key === "z" && !e.shiftKey) { e.preventDefault(); undo(); }
    if (e.key === "y" || (e.key === "z" && e.shiftKey)) { e.preventDefault(); redo(); }
  });
  $("edit-start").onclick = startEditing;
  $("edit-cancel").onclick = () => { stopEditing(); editorMessage("Edits discarded.", ""); };
  $("zone-new").onclick = newZone;
  $("fence-new").onclick = newFence;
  $("zone-finish").onclick = finishZone;
  $("zone-delete").onclick = deleteSelected;
  $("mode-add").onclick = () => setMode("add");
  $("mode-remove").onclick = () => setMode("remove");
  $("undo").onclick = undo;
  $("redo").onclick = redo;
  $("set-select").onchange = () => {
    if (page.editing === null) return;
    if (Number($("set-select").value) === page.editSet) return;
    if (page.dirty && !confirm("Discard the edits of this zone set?")) { $("set-select").value = String(page.editSet); return; }
    page.dirty = false;
    startEditing();
  };
  $("zone-select").onchange = (e) => { const [k, i] = e.target.value.split(":"); select(k, Number(i)); };
  $("zone-name").onfocus = () => pushUndo();
  $("zone-name").oninput = (e) => {
    const item = selectedItem();
    if (!item) return;
    item.name = e.target.value;
    const opt = $("zone-select").selectedOptions[0];
    if (opt) opt.text = page.selKind === "zone" ? e.target.value : `fence ${e.target.value}`;
    changed(false); draw();
  };
  $("zone-role").onchange = (e) => {
    const item = selectedItem();
    if (!item || page.selKind !== "zone") return;
    pushUndo(); item.role = e.target.value; changed(); draw();
  };
  $("lost-confirm").onchange = updateApply;
  $("validate").onclick = validate;
  $("apply").onclick = apply;
  $("reset").onclick = reset;
  $("teach-confirm").onchange = showTeach;
  $("teach-start").onclick = () => teach("start");
  $("teach-cancel").onclick = () => teach("cancel");
  $("ev-refresh").onclick = () => { page.evOffset = 0; loadEvents(); };
  $("ev-kind").onchange = () => { page.evOffset = 0; loadEvents(); };
  $("ev-text").oninput = () => { page.evOffset = 0; loadEvents(); };
  $("ev-newer").onclick = () => { page.evOffset = Math.max(0, page.evOffset - EVENTS_PAGE); loadEvents(); };
  $("ev-older").onclick = () => { page.evOffset += EVENTS_PAGE; loadEvents(); };
  $("iso-calc").onclick = isoCalc;
  $("iso-pick").onclick = () => { page.picking = true; setHint("pick"); };
  $("token").value = page.token;
  $("token-apply").onclick = async () => {
    page.token = $("token").value;
    sessionStorage.setItem("gateway_token", page.token);
    await loadConfig();
  };
  for (const b of document.querySelectorAll(".tabs button")) {
    b.onclick = () => {
      for (const o of document.querySelectorAll(".tabs button")) o.classList.toggle("active", o === b);
      for (const t of document.querySelectorAll(".tab")) t.classList.toggle("active", t.id === `tab-${b.dataset.tab}`);
      if (b.dataset.tab === "events") loadEvents();
      if (b.dataset.tab === "iso") isoCalc();
    };
  }
}

async function main() {
  drawColorbar();
  wire();
  setTools(false);
  setHint("view");
  try { await loadConfig(); } catch (e) { $("reason").textContent = String(e); }
  connectAll();
  setInterval(() => {
    if ($("tab-events").classList.contains("active") && page.evOffset === 0) loadEvents().catch(() => {});
  }, 3000);
  setInterval(() => { pollCanopen().catch(() => {}); }, 1000);
}

main();
