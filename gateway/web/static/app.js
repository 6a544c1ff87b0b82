// Commissioning page of the thermal gateway: live view, zone editor, event log, integrator view, ISO 13855.
// Plain JavaScript, no libraries, no network beyond the gateway that served this page.
"use strict";

const $ = (id) => document.getElementById(id);
const STATE_COLOURS = { RUN: "#1e8e3e", SLOW: "#e8a200", STOP: "#c62828" };
const ROLE_COLOURS = { protective: "#ff5252", warning: "#ffc107", monitor: "#40c4ff" };

const page = {
  config: null,
  live: null,        // last live header
  samples: null,     // Uint16Array of the last frame
  token: sessionStorage.getItem("gateway_token") || new URLSearchParams(location.search).get("token") || "",
  frames: 0,         // live messages drawn (tests read this)
  editing: null,     // list of zones being edited: {name, role, points: [[x,y],...]}
  selected: -1,
  drawingNew: false,
  drag: null,        // {zone, point}
  proposal: null,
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
  for (let i = 0; i < 256; i++) {
    img.data.set([LUT[i * 3], LUT[i * 3 + 1], LUT[i * 3 + 2], 255], i * 4);
  }
  const tmp = document.createElement("canvas");
  tmp.width = 256; tmp.height = 1;
  tmp.getContext("2d").putImageData(img, 0, 0);
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(tmp, 0, 0, cb.width, cb.height);
}

// --- requests -----------------------------------------------------------------------------------------
function authHeaders(extra = {}) {
  return page.token ? { ...extra, "X-Gateway-Token": page.token } : extra;
}

async function getJSON(url) {
  const r = await fetch(url, { headers: authHeaders(), cache: "no-store" });
  if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
  return r.json();
}

async function postJSON(url, body) {
  const r = await fetch(url, { method: "POST",
                               headers: authHeaders({ "Content-Type": "application/json", "X-Gateway-Client": "page" }),
                               body: JSON.stringify(body) });
  let data;
  try { data = await r.json(); } catch (e) { data = { ok: false, error: await r.text() }; }
  data.httpStatus = r.status;
  return data;
}

async function loadConfig() {
  page.config = await getJSON("/api/config");
  const acc = $("access");
  acc.textContent = page.config.can_write ? "editing allowed" : "read-only";
  acc.className = "pill" + (page.config.can_write ? " write" : "");
  $("edit-start").disabled = !page.config.can_write;
  const role = $("zone-role");
  role.innerHTML = "";
  for (const r of page.config.roles) role.append(new Option(r, r));
  $("iso-k").value ||= page.config.iso13855.k_mm_s;
  $("iso-c").value ||= page.config.iso13855.c_mm;
  renderIntegrator();
}

// --- live view ----------------------------------------------------------------------------------------
function connect() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const q = page.token ? `?token=${encodeURIComponent(page.token)}` : "";
  const ws = new WebSocket(`${proto}//${location.host}/ws${q}`);
  ws.binaryType = "arraybuffer";
  ws.onopen = () => { $("conn").textContent = "live"; $("conn").className = "pill ok"; };
  ws.onclose = () => {
    $("conn").textContent = "disconnected"; $("conn").className = "pill bad";
    showState({ state: "STOP", reason: "no connection to the gateway" });
    setTimeout(connect, 1000);
  };
  ws.onmessage = (ev) => onLive(ev.data);
}

function onLive(buf) {
  const n = new DataView(buf).getUint32(0, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, n)));
  const count = header.w * header.h;
  page.samples = count ? new Uint16Array(buf, 4 + n, count) : null;
  page.live = header;
  page.frames++;
  showState(header);
  showFigures(header);
  draw();
}

function showState(h) {
  const b = $("banner");
  b.className = "banner " + (STATE_COLOURS[h.state] ? h.state : "STOP");
  $("state").textContent = STATE_COLOURS[h.state] ? h.state : "STOP";
  $("reason").textContent = h.reason || "";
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
    st.textContent = z.clear ? "clear" : "occupied";
    st.className = z.clear ? "zone-clear" : "zone-occupied";
    tr.insertCell().textContent = z.people;
  }
  if (h.registers.length) updateRegisterValues(h.registers);
}

const frameCanvas = document.createElement("canvas");

function draw() {
  const cv = $("thermal"), ctx = cv.getContext("2d");
  const h = page.live;
  ctx.fillStyle = "#000";
  ctx.fillRect(0, 0, cv.width, cv.height);
  if (!h) return;
  const w = h.w || (page.config && page.config.width) || 160;
  const hh = h.h || (page.config && page.config.height) || 120;
  const sx = cv.width / w, sy = cv.height / hh;
  if (page.samples) {
    if (frameCanvas.width !== w || frameCanvas.height !== hh) { frameCanvas.width = w; frameCanvas.height = hh; }
    const fctx = frameCanvas.getContext("2d");
    const img = fctx.createImageData(w, hh);
    const d = img.data, s = page.samples;
    for (let i = 0, j = 0; i < s.length; i++, j += 4) {
      const k = (s[i] >> 8) * 3;
      d[j] = LUT[k]; d[j + 1] = LUT[k + 1]; d[j + 2] = LUT[k + 2]; d[j + 3] = 255;
    }
    fctx.putImageData(img, 0, 0);
    ctx.imageSmoothingEnabled = false;
    ctx.drawImage(frameCanvas, 0, 0, cv.width, cv.height);
  }
  const zones = page.editing || h.zones;
  zones.forEach((z, i) => drawZone(ctx, z, sx, sy, i));
  for (const b of h.blobs) {
    const [x0, y0, x1, y1] = b.bbox;
    ctx.strokeStyle = "#ffffff"; ctx.lineWidth = 1.5; ctx.setLineDash([4, 3]);
    ctx.strokeRect(x0 * sx, y0 * sy, (x1 - x0) * sx, (y1 - y0) * sy);
    ctx.setLineDash([]);
    ctx.fillStyle = "#ffffff"; ctx.font = "bold 13px system-ui, sans-serif";
    ctx.fillText(`#${b.id} ${b.peak_c.toFixed(1)} °C${b.people > 1 ? ` ×${b.people}` : ""}`, x0 * sx, y0 * sy - 4);
  }
}

function drawZone(ctx, z, sx, sy, i) {
  if (!z.points.length) return;
  const editing = page.editing !== null;
  let colour = ROLE_COLOURS[z.role] || "#ffffff";
  if (!editing) colour = z.clear ? "#69f0ae" : (z.role === "protective" ? "#ff1744" : z.role === "warning" ? "#ffc400" : "#40c4ff");
  ctx.strokeStyle = colour;
  ctx.lineWidth = editing && i === page.selected ? 3 : 2;
  ctx.beginPath();
  z.points.forEach(([x, y], k) => (k ? ctx.lineTo(x * sx, y * sy) : ctx.moveTo(x * sx, y * sy)));
  if (!(editing && page.drawingNew && i === page.selected)) ctx.closePath();
  ctx.stroke();
  if (!editing && !z.clear) {
    ctx.fillStyle = colour + "33";
    ctx.fill();
  }
  ctx.fillStyle = colour; ctx.font = "12px system-ui, sans-serif";
  const [lx, ly] = z.points[0];
  ctx.fillText(`${z.name} (${z.role})${editing ? "" : z.clear ? " clear" : ` occupied ${z.people}`}`, lx * sx + 3, ly * sy + 13);
  if (editing) {
    for (const [x, y] of z.points) {
      ctx.fillStyle = i === page.selected ? "#ffffff" : colour;
      ctx.fillRect(x * sx - 4, y * sy - 4, 8, 8);
    }
  }
}

// image coordinates of a pointer event on the canvas
function imagePoint(ev) {
  const cv = $("thermal"), r = cv.getBoundingClientRect();
  const w = (page.live && page.live.w) || (page.config && page.config.width) || 160;
  const h = (page.live && page.live.h) || (page.config && page.config.height) || 120;
  const x = Math.max(0, Math.min(w, ((ev.clientX - r.left) / r.width) * w));
  const y = Math.max(0, Math.min(h, ((ev.clientY - r.top) / r.height) * h));
  return [Math.round(x * 10) / 10, Math.round(y * 10) / 10, w, h];
}

function onPointerMove(ev) {
  const [x, y, w, h] = imagePoint(ev);
  const lv = page.live;
  if (lv && page.samples) {
    const ix = Math.min(w - 1, Math.floor(x)), iy = Math.min(h - 1, Math.floor(y));
    const v = page.samples[iy * w + ix];
    const t = lv.tmin + (v / 65535) * (lv.tmax - lv.tmin);
    $("pointer").textContent = `${t.toFixed(1)} °C at (${ix}, ${iy})`;
  }
  if (page.drag) {
    page.editing[page.drag.zone].points[page.drag.point] = [x, y];
    invalidateProposal();
    draw();
  }
}

function nearestPoint(x, y, onlyZone = -1) {
  let best = null, bestD = Infinity;
  const cv = $("thermal");
  const w = (page.live && page.live.w) || 160;
  const scale = cv.width / w;
  page.editing.forEach((z, zi) => {
    if (onlyZone >= 0 && zi !== onlyZone) return;
    z.points.forEach(([px, py], pi) => {
      const d = Math.hypot(px - x, py - y) * scale;
      if (d < bestD) { bestD = d; best = { zone: zi, point: pi }; }
    });
  });
  return bestD <= 10 ? best : (onlyZone >= 0 ? best : null);
}

function onPointerDown(ev) {
  if (page.editing === null) return;
  const [x, y] = imagePoint(ev);
  if (page.drawingNew) {
    page.editing[page.selected].points.push([x, y]);
    invalidateProposal();
    draw();
    return;
  }
  if (ev.altKey && page.selected >= 0) {
    const hit = nearestPoint(x, y, page.selected);
    const z = page.editing[page.selected];
    if (hit && z.points.length > 3) z.points.splice(hit.point, 1);
    invalidateProposal(); draw();
    return;
  }
  if (ev.shiftKey && page.selected >= 0) {
    insertPoint(page.editing[page.selected], [x, y]);
    invalidateProposal(); draw();
    return;
  }
  const hit = nearestPoint(x, y);
  if (hit) {
    page.drag = hit;
    selectZone(hit.zone);
  }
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
function startEditing() {
  const zones = (page.live && page.live.zones) || page.config.zones;
  page.editing = zones.map((z) => ({ name: z.name, role: z.role, points: z.points.map((p) => [p[0], p[1]]) }));
  page.selected = page.editing.length ? 0 : -1;
  for (const id of ["zone-new", "edit-cancel", "validate", "zone-delete"]) $(id).disabled = false;
  refreshZoneSelect();
  editorMessage("Editing. Nothing changes in the gateway until you validate and confirm.", "");
  draw();
}

function stopEditing() {
  page.editing = null; page.selected = -1; page.drawingNew = false; page.proposal = null;
  $("apply").textContent = "Confirm and apply";
  for (const id of ["zone-new", "zone-finish", "edit-cancel", "validate", "apply", "zone-delete"]) $(id).disabled = true;
  refreshZoneSelect();
  draw();
}

function refreshZoneSelect() {
  const sel = $("zone-select");
  sel.innerHTML = "";
  (page.editing || []).forEach((z, i) => sel.append(new Option(z.name || `(zone ${i})`, String(i))));
  sel.value = String(page.selected);
  const z = page.editing && page.editing[page.selected];
  $("zone-name").value = z ? z.name : "";
  $("zone-role").value = z ? z.role : "protective";
}

function selectZone(i) { page.selected = i; refreshZoneSelect(); draw(); }

function newZone() {
  let n = 1;
  const names = new Set(page.editing.map((z) => z.name));
  while (names.has(`zone${n}`)) n++;
  page.editing.push({ name: `zone${n}`, role: "protective", points: [] });
  page.selected = page.editing.length - 1;
  page.drawingNew = true;
  $("zone-finish").disabled = false;
  $("zone-new").disabled = true;
  refreshZoneSelect();
  invalidateProposal();
  editorMessage("Click the corners of the new zone on the image, then Finish.", "");
}

function finishZone() {
  page.drawingNew = false;
  $("zone-finish").disabled = true;
  $("zone-new").disabled = false;
  draw();
}

function invalidateProposal() {
  if (page.proposal) editorMessage("Changed since validation: validate again.", "");
  page.proposal = null;
  $("apply").disabled = true;
}

function editorMessage(text, kind) {
  const el = $("editor-result");
  el.textContent = text;
  el.className = "result " + kind;
}

async function validate() {
  if (page.drawingNew) finishZone();
  const zones = page.editing.map((z) => ({ name: z.name, role: z.role, polygon: z.points }));
  const res = await postJSON("/api/zones/validate", { zones });
  if (res.ok) {
    page.proposal = res;
    $("apply").disabled = false;
    $("apply").textContent = `Confirm and apply (CRC ${res.crc32})`;
    editorMessage(`Valid. New profile CRC-32 ${res.crc32} (now ${res.current_crc32}).\n` +
      (res.saves_to ? `Applying saves the zones to ${res.saves_to}.` :
        "The gateway has no profile file: applying changes it in memory only.") +
      "\nConfirm to apply: the safety logic uses the new zones from the next frame.", "ok");
  } else if (res.errors) {
    editorMessage("Not valid:\n" + res.errors.map((e) => `${e.path || "profile"}: ${e.message}`).join("\n"), "error");
  } else {
    editorMessage(`Refused (HTTP ${res.httpStatus}): ${res.error}`, "error");
  }
}

async function apply() {
  if (!page.proposal) return;
  const res = await postJSON("/api/zones/apply", { proposal: page.proposal.proposal, crc32: page.proposal.crc32 });
  if (res.ok) {
    stopEditing();
    editorMessage(`Applied: profile CRC-32 ${res.crc32}. ${res.message}`, "ok");
    await loadConfig();
  } else {
    page.proposal = null; $("apply").disabled = true;
    editorMessage(`Not applied (HTTP ${res.httpStatus}): ${res.error}`, "error");
  }
}

// --- event log ----------------------------------------------------------------------------------------
function eventQuery() {
  const p = new URLSearchParams();
  if ($("ev-kind").value) p.set("kind", $("ev-kind").value);
  if ($("ev-text").value) p.set("q", $("ev-text").value);
  if (page.token) p.set("token", page.token);
  return p.toString();
}

async function loadEvents() {
  const q = eventQuery();
  $("ev-csv").href = "/events.csv" + (q ? `?${q}` : "");
  const data = await getJSON("/api/events" + (q ? `?${q}` : ""));
  const sel = $("ev-kind"), current = sel.value;
  sel.innerHTML = "";
  sel.append(new Option("all", ""));
  for (const k of data.kinds) sel.append(new Option(k, k));
  sel.value = current;
  const body = $("ev-table").tBodies[0];
  body.innerHTML = "";
  for (const e of data.events.slice().reverse()) {
    const tr = body.insertRow();
    tr.insertCell().textContent = new Date(e.ts * 1000).toISOString().replace("T", " ").slice(0, 23);
    tr.insertCell().textContent = e.kind;
    const rest = Object.assign({}, e); delete rest.ts; delete rest.kind;
    tr.insertCell().textContent = JSON.stringify(rest);
  }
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
  note.textContent = co.live ? `node ${co.node_id}, NMT ${co.state}: live values` :
    `node ${co.node_id}: CANopen is disabled in this profile (canopen.enabled), mapping only`;
  el.append(note);
  for (const t of co.tpdos) {
    const h = document.createElement("h2");
    h.textContent = `${t.name}, COB-ID ${t.cob_id}, ${t.length} bytes` + (t.payload ? `: ${t.payload}` : "");
    el.append(h, tableOf(t.entries));
  }
}

async function pollCanopen() {
  if (!$("tab-integrator").classList.contains("active") || !page.config || !page.config.canopen.live) return;
  renderCanopen(await getJSON("/api/canopen"));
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
async function isoCalc() {
  const p = new URLSearchParams({ stopping_time_ms: $("iso-stop").value || "0", k_mm_s: $("iso-k").value,
                                  c_mm: $("iso-c").value });
  const el = $("iso-result");
  try {
    const r = await getJSON(`/api/min_distance?${p}`);
    el.className = "result ok";
    el.textContent = `${r.formula}\nS ≈ ${Math.round(r.s_mm)} mm (sensor response ${(r.sensor_response_s * 1000).toFixed(1)} ms, ` +
      `measured: frame period ${(r.frame_period_s * 1000).toFixed(1)} ms, processing p99 ${(r.processing_p99_s * 1000).toFixed(2)} ms).\n${r.note}`;
  } catch (e) {
    el.className = "result error"; el.textContent = String(e);
  }
}

// --- wiring -------------------------------------------------------------------------------------------
function wire() {
  const cv = $("thermal");
  cv.addEventListener("pointermove", onPointerMove);
  cv.addEventListener("pointerdown", onPointerDown);
  window.addEventListener("pointerup", () => { page.drag = null; });
  $("edit-start").onclick = startEditing;
  $("edit-cancel").onclick = () => { stopEditing(); editorMessage("Edits discarded.", ""); };
  $("zone-new").onclick = newZone;
  $("zone-finish").onclick = finishZone;
  $("zone-delete").onclick = () => {
    if (page.selected < 0) return;
    page.editing.splice(page.selected, 1);
    page.selected = Math.min(page.selected, page.editing.length - 1);
    page.drawingNew = false; $("zone-finish").disabled = true; $("zone-new").disabled = false;
    refreshZoneSelect(); invalidateProposal(); draw();
  };
  $("zone-select").onchange = (e) => selectZone(Number(e.target.value));
  $("zone-name").oninput = (e) => {
    if (page.selected < 0) return;
    page.editing[page.selected].name = e.target.value;
    const opt = $("zone-select").options[page.selected];
    if (opt) opt.text = e.target.value;
    invalidateProposal(); draw();
  };
  $("zone-role").onchange = (e) => {
    if (page.selected < 0) return;
    page.editing[page.selected].role = e.target.value; invalidateProposal(); draw();
  };
  $("validate").onclick = validate;
  $("apply").onclick = apply;
  $("ev-refresh").onclick = loadEvents;
  $("ev-kind").onchange = loadEvents;
  $("ev-text").oninput = loadEvents;
  $("iso-calc").onclick = isoCalc;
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
  try { await loadConfig(); } catch (e) { $("reason").textContent = String(e); }
  connect();
  setInterval(() => { if ($("tab-events").classList.contains("active")) loadEvents().catch(() => {}); }, 3000);
  setInterval(() => { pollCanopen().catch(() => {}); }, 1000);
}

main();
