// aicd web: the page. One websocket (/api/stream) brings everything; control is POST /api/*.
// The scope (its ring of bins, its frames and counters) is static/scope.js, loaded first.
"use strict";

const TRAIL = 5;                   // earlier maps drawn faded
const TABLE_ROWS = 200;

const S = { mode: null, token: null, status: null, map: null, maps: [], dones: [] };

const logNumbers = (u, vals) => vals.map((v) => (v === null ? "" : v >= 1e-2 && v < 1e6 ? String(+v.toPrecision(3)) : v.toExponential(0)));

// --- map plots ------------------------------------------------------------------------------
function mapSides(m) {   // [[p>0 side], [|d|, |p| of d<0]] as sorted [xs, ys] for both plots
  const out = { dp: [], dp2: [] };
  if (!m || !Array.isArray(m.d_counts)) return out;
  for (const sign of [1, -1]) {
    const pts = [];
    m.d_counts.forEach((d, i) => {
      const p = m.p_us[i];
      if (sign * d > 0 && sign * p > 0) pts.push([Math.abs(d), Math.abs(p)]);
    });
    const byP = [...pts].sort((u, v) => u[1] - v[1]);
    out.dp.push([byP.map((q) => q[1]), byP.map((q) => q[0])]);
    const byD = [...pts].sort((u, v) => u[0] - v[0]);
    out.dp2.push([byD.map((q) => q[0]), byD.map((q) => q[0] / (q[1] * q[1]))]);
  }
  return out;
}
function mapSeries(n) {
  const s = [{ label: "x" }];
  for (let k = 0; k < n; k++) {
    const age = Math.floor(k / 2), now = age === n / 2 - 1;
    const color = k % 2 === 0 ? "31,95,191" : "192,57,43";
    const alpha = now ? 1 : 0.15 + (0.5 * (age + 1)) / (n / 2);
    s.push({ label: (now ? "now " : `−${n / 2 - 1 - age} `) + (k % 2 === 0 ? "d>0" : "d<0"),
      stroke: `rgba(${color},${alpha})`, width: now ? 2 : 1, spanGaps: true,
      points: { show: true, size: now ? 6 : 3 } });
  }
  return s;
}
function drawMaps(box) {
  const maps = S.maps.slice(-(TRAIL + 1));
  if (!maps.length) return;
  const sides = maps.map(mapSides);
  for (const [key, el, title, xl, yl] of [
    ["dp", "map-dp", "d vs p (log-log)", "|p| [µs]", "|d| [counts]"],
    ["dp2", "map-dp2", "d/p² vs d (log-log)", "|d| [counts]", "d/p² [counts/µs²]"]]) {
    const tables = [];
    for (const s of sides) for (const side of s[key]) tables.push(side[0].length ? side : [[1], [null]]);
    const data = uPlot.join(tables);
    if (!box[key] || box[key].series.length !== tables.length + 1) {
      if (box[key]) box[key].destroy();
      box[key] = new uPlot({
        title, width: plotWidth(document.getElementById(el)), height: 220,
        scales: { x: { time: false, distr: 3 }, y: { distr: 3 } },
        series: mapSeries(tables.length), legend: { show: false },
        axes: [{ label: xl, values: logNumbers }, { label: yl, size: 70, values: logNumbers }],
      }, data, document.getElementById(el));
    } else box[key].setData(data);
  }
}

// --- status, pulses, progress ---------------------------------------------------------------
function fmt(v, d = 1) { return v === null || v === undefined ? "–" : typeof v === "number" ? (Number.isInteger(v) ? String(v) : v.toFixed(d)) : String(v); }
function statusRows(st) {
  const e = st.engine || {}, rec = st.recording || {}, wd = st.watchdog || {};
  return [
    ["state", `${st.state} / engine ${st.engine_state}`], ["method", st.method],
    ["position", `${fmt(st.position_counts)} counts`],
    ["sched", `${fmt(e.sched)}${e.rt_degraded ? " (degraded)" : ""}`],
    ["late fraction", e.late_fraction === undefined ? "–" : `${(100 * e.late_fraction).toFixed(3)} %`],
    ["lateness p99/max", e.lateness_us ? `${fmt(e.lateness_us.p99)} / ${fmt(e.lateness_us.max)} µs` : "–"],
    ["overruns", `${fmt(e.overruns)} (missed ${fmt(e.missed)}, sample drops ${fmt(e.sample_drops)})`],
    ["watchdog", wd.interval_s ? `every ${wd.interval_s} s, ${wd.pings} pings, ${wd.withheld} withheld` : "off (not under systemd)"],
    ["fault", st.fault ? `${st.fault.reason}: ${st.fault.detail || ""}` : "none"],
    ["recording", rec.active ? `on: ${rec.name || ""} ${fmt(rec.samples_written)} samples` : "off"],
    ["map", st.map ? `${st.map.source}${st.map.dirty ? " (unsaved)" : ""}` : "–"],
    ["pulses", fmt(st.pulses)],
  ];
}
function showStatus() {
  const st = S.status; if (!st) return;
  const tb = document.querySelector("#status tbody");
  tb.replaceChildren(...statusRows(st).map(([k, v]) => {
    const tr = document.createElement("tr");
    for (const x of [k, v]) { const td = document.createElement("td"); td.textContent = x; tr.append(td); }
    return tr;
  }));
  const badge = document.getElementById("state");
  badge.textContent = st.fault ? `FAULT ${st.fault.reason}` : `${st.state} · ${st.engine_state}`;
  badge.className = "badge " + (st.fault ? "bad" : st.state === "ready" ? "ok" : "warn");
  const eng = st.engine || {};
  if (eng.kernel && eng.kernel.settle_n && eng.kernel.period) V.settleS = ((eng.kernel.settle_n - 1) * eng.kernel.period) / 1e9;
  if (eng.reference_counts !== null && eng.reference_counts !== undefined && st.motion && isFinite(eng.t_s))
    addRef(eng.t_s, eng.reference_counts, (eng.kernel_f && eng.kernel_f.tolerance) || 0);
  showProgress();
}
function showProgress() {
  const st = S.status, el = document.getElementById("progress");
  const m = st && st.motion;
  if (!m) { el.textContent = ""; return; }
  const mine = V.pulses.filter((p) => p.cmd_id === m.cmd_id);
  const last = mine[mine.length - 1];
  const what = m.kind === "run" ? `trajectory #${m.cmd_id}: ${m.done}/${m.count} references` : `${m.kind} #${m.cmd_id}`;
  el.textContent = `${what}, ${mine.length} pulses` + (last && last.e_f !== null ? `, e_f ${fmt(last.e_f, 0)} (r ${last.r})` : "");
}
function pulseRow(p) {
  const tr = document.createElement("tr");
  if (p.late) tr.className = "late";
  const cells = [p.cmd_id, p.r, fmt(p.e_i, 0), fmt(p.p_us, 1), fmt(p.e_f, 0), p.late ? "LATE" : "", fmt(p.t_f_s, 4), ""];
  for (const c of cells) { const td = document.createElement("td"); td.textContent = c; tr.append(td); }
  return tr;
}
function doneRow(d) {
  const tr = document.createElement("tr"); tr.className = "done";
  const cells = [d.cmd_id, d.reference, "", `${d.pulses} pulses`, fmt(d.reference - d.y, 0), d.met ? "met" : d.reason, "", fmt(d.settling_s, 3)];
  for (const c of cells) { const td = document.createElement("td"); td.textContent = c; tr.append(td); }
  return tr;
}
function addTableRow(tr) {
  const tb = document.querySelector("#pulses tbody");
  tb.prepend(tr);
  while (tb.children.length > TABLE_ROWS) tb.lastChild.remove();
}

function onPulse(p, live) {
  V.pulses.push(p); if (V.pulses.length > 2000) V.pulses.splice(0, 500);
  if (!p.open_loop && isFinite(p.t_s)) addRef(pulseStart(p), p.r, S.lastTol !== undefined ? S.lastTol : 0);
  addTableRow(pulseRow(p)); stats.pulsesShown++; stats.lastPulseCmd = p.cmd_id;
  if (live) showProgress();
}
function onDone(d) {
  S.dones.push(d); S.lastTol = d.tolerance;
  addTableRow(doneRow(d)); showProgress();
}

// --- the stream -----------------------------------------------------------------------------
function setConn(ok, text) {
  const el = document.getElementById("conn");
  el.textContent = text; el.className = "badge " + (ok ? "ok" : "bad");
  const banner = document.getElementById("banner");
  banner.hidden = ok; if (!ok) banner.textContent = text + " — reconnecting by itself";
}
function onDaemon(d) {
  stats.daemonConnected = d.connected;
  setConn(d.connected, d.connected ? "daemon connected" : `daemon not connected: ${d.reason || "?"}`);
}
function onMap(m) {
  if (!m || !m.map) return;
  S.map = m; S.maps.push(m.map); if (S.maps.length > 50) S.maps.splice(0, 25);
  drawMaps(plots.maps);
}
function onHello(h) {
  stats.hellos++;
  S.mode = h.mode;
  const mode = document.getElementById("mode");
  mode.textContent = h.mode === "control" ? "control" : "read-only";
  mode.className = "badge " + (h.mode === "control" ? "warn" : "");
  document.getElementById("controls").hidden = h.mode !== "control";
  document.getElementById("readonly-note").hidden = h.mode === "control";
  document.getElementById("stop").hidden = h.mode !== "control";
  document.getElementById("token-row").hidden = !(h.mode === "control" && !S.token);
  onDaemon(h.daemon);
  document.querySelector("#pulses tbody").replaceChildren();
  V.pulses = []; S.dones = [];
  const rows = [...h.pulses.map((p) => ["p", p]), ...h.dones.map((d) => ["d", d])].sort((u, v) => u[1].t - v[1].t);
  for (const [k, x] of rows) (k === "p" ? onPulse(x, false) : onDone(x));
  if (h.status) { S.status = h.status; showStatus(); }
  if (h.map) onMap(h.map);
}
function onMessage(m) {
  stats.messages++; stats.framesSinceMessage = 0;
  switch (m.type) {
    case "samples": onSamples(m); break;
    case "hello": onHello(m); break;
    case "daemon": onDaemon(m); break;
    case "status": S.status = m.status; showStatus(); break;
    case "map": onMap(m.map); break;
    case "event": {
      const ev = m.event;
      if (ev.kind === "pulse") onPulse(ev, true);
      else if (ev.kind === "done") onDone(ev);
      else if (ev.kind === "status" && S.status) { S.status = { ...S.status, ...ev }; showStatus(); }
      else if (ev.kind === "fault" && S.status) { S.status.fault = ev; showStatus(); }
      break;
    }
  }
}
function connect() {
  const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/api/stream`);
  ws.onopen = () => { stats.wsOpen = true; };
  ws.onmessage = (e) => { try { onMessage(JSON.parse(e.data)); } catch (err) { stats.errors.push(String(err)); throw err; } };
  ws.onclose = () => {
    stats.wsOpen = false; stats.daemonConnected = false;
    setConn(false, "web view not reachable");
    setTimeout(connect, 1000);
  };
}

// --- control --------------------------------------------------------------------------------
function say(text, err) { const el = document.getElementById("control-msg"); el.textContent = text; el.className = "msg" + (err ? " err" : ""); }
async function control(name, params) {
  if (!S.token) { say("enter the token first", true); return null; }
  try {
    const r = await fetch(`/api/${name}`, { method: "POST", body: JSON.stringify(params || {}),
      headers: { "Content-Type": "application/json", Authorization: `Bearer ${S.token}` } });
    const body = await r.json();
    if (!r.ok) { say(`${name}: ${r.status} ${body.error ? body.error.message : ""}`, true); return null; }
    say(`${name}: ${JSON.stringify(body).slice(0, 160)}`, false);
    return body;
  } catch (err) { say(`${name}: ${err}`, true); return null; }
}
function parseReferences(text) {
  const refs = [];
  for (const [n, line] of text.split("\n").entries()) {
    for (const tok of line.replace(/#.*/, "").split(/[\s,;]+/).filter(Boolean)) {
      if (!/^[+-]?\d+$/.test(tok)) throw new Error(`line ${n + 1}: '${tok}' is not an integer count`);
      refs.push(parseInt(tok, 10));
    }
  }
  if (!refs.length) throw new Error("no references");
  return refs;
}
function intField(id) { const v = document.getElementById(id).value.trim(); return /^[+-]?\d+$/.test(v) ? parseInt(v, 10) : null; }
function setupControls() {
  const h = location.hash.match(/token=([^&]+)/);
  if (h) { S.token = decodeURIComponent(h[1]); sessionStorage.setItem("aicd-token", S.token); history.replaceState(null, "", location.pathname); }
  else S.token = sessionStorage.getItem("aicd-token");
  document.getElementById("token-save").onclick = () => {
    S.token = document.getElementById("token").value.trim() || null;
    if (S.token) sessionStorage.setItem("aicd-token", S.token);
    document.getElementById("token-row").hidden = !!S.token;
  };
  document.getElementById("stop").onclick = () => control("stop");
  document.getElementById("move-form").onsubmit = (e) => {
    e.preventDefault();
    const ref = intField("move-ref"), tol = intField("move-tol");
    if (ref === null || tol === null) { say("move: reference and tol must be integers (counts)", true); return; }
    S.lastTol = tol;
    control("move", { reference: ref, tolerance: tol, wait: false });
  };
  document.getElementById("run-file").onchange = async (e) => {
    const f = e.target.files[0]; if (f) document.getElementById("run-refs").value = await f.text();
  };
  document.getElementById("run-form").onsubmit = (e) => {
    e.preventDefault();
    let refs;
    try { refs = parseReferences(document.getElementById("run-refs").value); } catch (err) { say(`run: ${err.message}`, true); return; }
    const tol = intField("run-tol");
    if (tol === null) { say("run: tol must be an integer (counts)", true); return; }
    S.lastTol = tol;
    control("run", { references: refs, tolerance: tol, wait: false });
  };
  document.getElementById("method-form").onsubmit = (e) => { e.preventDefault(); control("method", { method: document.getElementById("method").value }); };
  document.getElementById("reset").onclick = () => control("reset");
  document.getElementById("record-form").onsubmit = (e) => {
    e.preventDefault();
    const name = document.getElementById("record-name").value.trim();
    control("record/start", name ? { name } : {});
  };
  document.getElementById("record-stop").onclick = () => control("record/stop");
}

// --- main -----------------------------------------------------------------------------------
const plots = { scope: null, maps: {} };
function main() {
  setupControls();
  plots.scope = makeScope();
  document.getElementById("window").onchange = (e) => { V.windowS = Number(e.target.value); setPaused(false); V.dirty = true; };
  document.getElementById("pause").onclick = () => setPaused(!V.paused);
  document.getElementById("live").onclick = () => setPaused(false);
  for (const id of ["scope-pos", "scope-eff"]) document.getElementById(id).ondblclick = () => setPaused(false);
  window.addEventListener("resize", () => {
    for (const p of [plots.scope.pos, plots.scope.eff]) p.setSize({ width: plotWidth(document.getElementById("scope-pos")), height: p.height });
    V.dirty = true;
  });
  startScope(plots.scope);
  connect();
}
main();
