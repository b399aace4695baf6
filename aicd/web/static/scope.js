// aicd web: the scope. Loaded before app.js (which feeds it samples, pulses and references).
//
// Data: the daemon's min/max bins (aicd.daemon.samplestream, ~1000 bins/s in one message per
// 50 ms) go into a ring of CAPACITY bins as they arrive; nothing is drawn on arrival.
//
// Frames: one requestAnimationFrame loop, decoupled from the stream, draws at most MAX_FPS
// frames/s (every rAF tick whose time is >= 1000 / MAX_FPS - 2 ms after the last frame).
// A frame, for a window [a, b] of engine time (s):
//     live:   b = min(t of the last bin, performance.now() / 1000 + offset - LAG_S)
//             offset = engine time - page time, the largest seen in the last 2 s (the
//             least delayed message), so the window scrolls between messages
//             a = b - window_s
//     zoom / pause: [a, b] fixed
//     nb     = min(plot width in px, number of bins in [a, b])   columns
//     column k in 0..nb-1 covers [a + k*w, a + (k+1)*w), w = (b - a) / nb
//     lo[c][k] = min of the bins' min in column k, hi[c][k] = max of their max, for
//             c in load (counts), effort (-1..1), current (A); a column without bins is a gap
// Drawing (canvas px, one path per signal, so that the cost per frame is set by the number
// of columns, not by the number of bins): each envelope is one polyline through
//     (x_k, lo_k) -> (x_k, hi_k) for even k, (x_k, hi_k) -> (x_k, lo_k) for odd k,
// so a column's extremes (a 2 ms pulse at any window) always show as its vertical stroke.
// The reference and its band (reference ± tolerance) are step lines through the reference
// changes in [a, b] (a few vertices each), under the load; a dotted marker at each pulse's
// start. uPlot draws the axes and handles zoom (drag) and the shared cursor.
//
// Counters (window.aicdWeb.stats): frames = frames drawn (both plots, counted when the
// second has drawn), framesSinceMessage = frames drawn since the last websocket message,
// rafs = animation frames the browser gave (fps and rafFps: the same per second), frameMs =
// script time of a frame, from the fold to the end of both plots' drawing (moving average
// over ~10 frames; the browser's own raster and compositing come on top).
"use strict";

const CAPACITY = 1 << 17;          // bins kept (30 s at up to ~4000 bins/s)
const MAX_FPS = 30;
const MAX_COLUMNS = 8192;          // wider than any screen in px
const LAG_S = 0.06;                // the live edge trails the estimated engine time by a flush

const stats = { messages: 0, chunks: 0, bins: 0, frames: 0, framesSinceMessage: 0, rafs: 0,
  fps: 0, rafFps: 0, frameMs: 0, hellos: 0, wsOpen: false, daemonConnected: false, lastPulseCmd: null,
  pulsesShown: 0, errors: [] };
window.aicdWeb = { stats };

// the view: window, pause and zoom, the engine-time estimate and the reference steps
const V = { windowS: 5, paused: false, zoom: null, frozen: null, dirty: false,
  lastT: null, offset: null, offsetAt: 0, refSteps: [], settleS: 0.02, pulses: [],
  a: 0, b: 1, posRange: [0, 1], currentRange: [-0.1, 0.1], frameT0: 0 };

// --- the bin ring -------------------------------------------------------------------------
const RING_COLS = ["t", "lmin", "lmax", "emin", "emax", "cmin", "cmax"];
const ring = { n: 0, start: 0 };
for (const c of RING_COLS) ring[c] = new Float64Array(CAPACITY);

function ringAt(c, i) { return ring[c][(ring.start + i) % CAPACITY]; }
function ringPush(t, lmin, lmax, emin, emax, cmin, cmax) {
  let idx;
  if (ring.n < CAPACITY) { idx = (ring.start + ring.n) % CAPACITY; ring.n++; }
  else { idx = ring.start; ring.start = (ring.start + 1) % CAPACITY; }
  ring.t[idx] = t; ring.lmin[idx] = lmin; ring.lmax[idx] = lmax; ring.emin[idx] = emin;
  ring.emax[idx] = emax; ring.cmin[idx] = cmin; ring.cmax[idx] = cmax;
}
function firstAtOrAfter(t) {   // binary search over the ring's times
  let lo = 0, hi = ring.n;
  while (lo < hi) { const mid = (lo + hi) >> 1; if (ringAt("t", mid) < t) lo = mid + 1; else hi = mid; }
  return lo;
}

function onSamples(m) {
  const n = m.t_s.length;
  const nz = (v) => (v === null ? NaN : v);
  for (let i = 0; i < n; i++) {
    const t = m.t_s[i];
    if (V.lastT !== null && t < V.lastT - 1.0) { ring.n = 0; ring.start = 0; V.refSteps = []; V.offset = null; } // a new engine
    ringPush(t, m.min.load_counts[i], m.max.load_counts[i], m.min.effort[i], m.max.effort[i],
      nz(m.min.current_a[i]), nz(m.max.current_a[i]));
    V.lastT = t;
  }
  const now = performance.now() / 1000, off = V.lastT - now;
  if (V.offset === null || off > V.offset || now - V.offsetAt > 2) { V.offset = off; V.offsetAt = now; }
  stats.chunks++; stats.bins += n;
}

// --- reference steps (from pulses and the engine's status) --------------------------------
function addRef(t, r, tol) {
  if (r === null || r === undefined || !isFinite(t)) return;
  const last = V.refSteps[V.refSteps.length - 1];
  if (last && last.r === r && last.tol === tol) return;
  if (last && t < last.t) return;
  V.refSteps.push({ t, r, tol });
  if (V.refSteps.length > 5000) V.refSteps.splice(0, 1000);
}
function refIndexAt(t) {   // index of the last step at or before t (-1: none)
  let lo = 0, hi = V.refSteps.length;
  while (lo < hi) { const mid = (lo + hi) >> 1; if (V.refSteps[mid].t <= t) lo = mid + 1; else hi = mid; }
  return lo - 1;
}
function pulseStart(p) { return p.t_s - p.t_f_s - V.settleS; }

// --- the fold: bins in [a, b] -> nb min/max columns -----------------------------------------
const cols = {};
for (const c of ["x", "lmin", "lmax", "emin", "emax", "cmin", "cmax"]) cols[c] = new Float64Array(MAX_COLUMNS);

function fold(a, b, nb) {
  const span = b - a;
  for (let k = 0; k < nb; k++) {
    cols.x[k] = a + ((k + 0.5) * span) / nb;
    cols.lmin[k] = cols.emin[k] = cols.cmin[k] = Infinity;
    cols.lmax[k] = cols.emax[k] = cols.cmax[k] = -Infinity;
  }
  let lo = Infinity, hi = -Infinity, amp = 0.1;
  for (let i = firstAtOrAfter(a); i < ring.n; i++) {
    const j = (ring.start + i) % CAPACITY, t = ring.t[j];
    if (t > b) break;
    const k = Math.min(nb - 1, Math.floor(((t - a) / span) * nb));
    const lmin = ring.lmin[j], lmax = ring.lmax[j];
    if (lmin < cols.lmin[k]) cols.lmin[k] = lmin;
    if (lmax > cols.lmax[k]) cols.lmax[k] = lmax;
    if (lmin < lo) lo = lmin;
    if (lmax > hi) hi = lmax;
    if (ring.emin[j] < cols.emin[k]) cols.emin[k] = ring.emin[j];
    if (ring.emax[j] > cols.emax[k]) cols.emax[k] = ring.emax[j];
    const cmin = ring.cmin[j], cmax = ring.cmax[j];
    if (cmin === cmin) {   // NaN: no current in this bin (a driver without one)
      if (cmin < cols.cmin[k]) cols.cmin[k] = cmin;
      if (cmax > cols.cmax[k]) cols.cmax[k] = cmax;
      amp = Math.max(amp, Math.abs(cmin), Math.abs(cmax));
    }
  }
  for (let s = Math.max(0, refIndexAt(a)); s < V.refSteps.length && V.refSteps[s].t <= b; s++) {
    const st = V.refSteps[s];
    lo = Math.min(lo, st.r - st.tol); hi = Math.max(hi, st.r + st.tol);
  }
  if (!(lo <= hi)) { lo = 0; hi = 1; }
  const pad = Math.max(1, 0.05 * (hi - lo));
  V.posRange = [lo - pad, hi + pad];
  V.currentRange = [-1.05 * amp, 1.05 * amp];
}

// --- path builders (uPlot series.paths) -----------------------------------------------------
function envelopePaths(loKey, hiKey) {
  return (u, sidx, i0, i1) => {
    const lo = cols[loKey], hi = cols[hiKey], xs = cols.x;
    const sx = u.scales.x, sy = u.scales[u.series[sidx].scale];
    const { left, top, width, height } = u.bbox;
    const kx = width / (sx.max - sx.min), ky = height / (sy.max - sy.min);
    const path = new Path2D();
    let pen = false;
    for (let k = i0; k <= i1; k++) {
      const vlo = lo[k], vhi = hi[k];
      if (!(vlo <= vhi)) { pen = false; continue; }   // a column without bins: a gap
      const x = left + (xs[k] - sx.min) * kx;
      const ylo = top + (sy.max - vlo) * ky, yhi = top + (sy.max - vhi) * ky;
      const y0 = k & 1 ? yhi : ylo, y1 = k & 1 ? ylo : yhi;
      if (pen) path.lineTo(x, y0); else path.moveTo(x, y0);
      path.lineTo(x, y1 === y0 ? y0 + 1 : y1);   // a flat column still marks its pixel
      pen = true;
    }
    return { stroke: path, fill: null, clip: null, flags: 0 };
  };
}
function stepPaths(side) {   // side: 0 the reference, -1 / +1 its band
  return (u) => {
    const path = new Path2D(), steps = V.refSteps;
    const sx = u.scales.x, sy = u.scales.y;
    const { left, top, width, height } = u.bbox;
    const X = (t) => left + ((t - sx.min) * width) / (sx.max - sx.min);
    const Y = (v) => top + ((sy.max - v) * height) / (sy.max - sy.min);
    let s = refIndexAt(sx.min);
    if (s < 0) s = 0;
    for (let pen = false; s < steps.length && steps[s].t <= sx.max; s++) {
      const st = steps[s], next = steps[s + 1];
      const y = Y(st.r + side * st.tol);
      const x0 = X(Math.max(st.t, sx.min)), x1 = X(next && next.t < sx.max ? next.t : sx.max);
      if (pen) path.lineTo(x0, y); else path.moveTo(x0, y);
      path.lineTo(x1, y);
      pen = true;
    }
    return { stroke: path, fill: null, clip: null, flags: 0 };
  };
}

// --- the plots ------------------------------------------------------------------------------
const plainNumbers = (u, vals) => vals.map((v) => (v === null ? "" : String(+v.toPrecision(6))));
function plotWidth(el) { return Math.max(300, el.clientWidth - 4); }
function makeScope() {
  const common = (title, height) => ({
    title, width: plotWidth(document.getElementById("scope-pos")), height,
    legend: { live: false },
    cursor: { drag: { x: true, y: false, setScale: false }, sync: { key: "scope" } },
    hooks: { setSelect: [onSelect] },
  });
  const xScale = { time: false, range: () => [V.a, V.b] };
  const pos = new uPlot({
    ...common("position [counts]", 240),
    scales: { x: xScale, y: { range: () => V.posRange } },
    series: [{ label: "t [s]" },   // the reference under the load, so that both show at rest
      { label: "reference", stroke: "#e0a030", width: 3, paths: stepPaths(0) },
      { label: "band −", stroke: "#d08000a0", dash: [4, 4], width: 1, paths: stepPaths(-1) },
      { label: "band +", stroke: "#d08000a0", dash: [4, 4], width: 1, paths: stepPaths(1) },
      { label: "load (min/max)", stroke: "#1f5fbf", width: 1, paths: envelopePaths("lmin", "lmax") }],
    axes: [{ values: plainNumbers, space: 80 }, { values: plainNumbers, size: 60 }],
    hooks: { setSelect: [onSelect], draw: [drawMarkers] },
  }, [[], [], [], [], []], document.getElementById("scope-pos"));
  const eff = new uPlot({
    ...common("effort [-1..1] and motor current [A]", 200),
    scales: { x: xScale, e: { range: [-1.05, 1.05] }, a: { range: () => V.currentRange } },
    series: [{ label: "t [s]" },
      { label: "effort (min/max)", stroke: "#c0392b", width: 1, scale: "e", paths: envelopePaths("emin", "emax") },
      { label: "current (min/max)", stroke: "#27ae60", width: 1, scale: "a", paths: envelopePaths("cmin", "cmax") }],
    axes: [{ values: plainNumbers, space: 80 }, { scale: "e", values: plainNumbers, size: 60 },
      { scale: "a", side: 1, grid: { show: false }, values: plainNumbers }],
    hooks: { setSelect: [onSelect], draw: [drawMarkers, frameDrawn] },
  }, [[], [], []], document.getElementById("scope-eff"));
  return { pos, eff };
}

function onSelect(u) {
  if (u.select.width < 3) return;
  const a = u.posToVal(u.select.left, "x"), b = u.posToVal(u.select.left + u.select.width, "x");
  u.setSelect({ left: 0, top: 0, width: 0, height: 0 }, false);
  V.zoom = [a, b]; setPaused(true); V.dirty = true;
}

function drawMarkers(u) {
  const a = u.scales.x.min, b = u.scales.x.max;
  if (a === null || b === null || a === undefined) return;
  const ctx = u.ctx; ctx.save();
  ctx.strokeStyle = "#8e44ad"; ctx.lineWidth = 1; ctx.setLineDash([2, 3]);
  const top = u.bbox.top, h = u.bbox.height;
  ctx.beginPath();
  for (const p of V.pulses) {
    const t = pulseStart(p);
    if (t < a || t > b) continue;
    const x = Math.round(u.valToPos(t, "x", true)) + 0.5;
    ctx.moveTo(x, top); ctx.lineTo(x, top + h);
  }
  ctx.stroke(); ctx.restore();
}

function frameDrawn() {   // the eff plot draws after the pos plot: the frame is complete
  stats.frames++; stats.framesSinceMessage++;
  stats.frameMs = 0.9 * stats.frameMs + 0.1 * (performance.now() - V.frameT0);
}

// one frame: fold the window's bins into columns and hand them to both plots (uPlot draws
// them in a microtask right after this rAF callback, counted by frameDrawn)
function render(scope) {
  if (ring.n === 0) return;
  V.frameT0 = performance.now();
  let a, b;
  if (V.zoom) [a, b] = V.zoom;
  else if (V.paused && V.frozen) [a, b] = V.frozen;
  else {
    b = ringAt("t", ring.n - 1);
    if (V.offset !== null) b = Math.min(b, performance.now() / 1000 + V.offset - LAG_S);
    a = b - V.windowS; V.frozen = [a, b];
  }
  const px = Math.floor(scope.pos.bbox.width / (window.devicePixelRatio || 1));
  const nb = Math.max(2, Math.min(px, MAX_COLUMNS, firstAtOrAfter(b) - firstAtOrAfter(a)));
  V.a = a; V.b = b;
  fold(a, b, nb);
  const x = cols.x.subarray(0, nb);
  scope.pos.setData([x, x, x, x, cols.lmin.subarray(0, nb)]);
  scope.eff.setData([x, cols.emin.subarray(0, nb), cols.cmin.subarray(0, nb)]);
}

function zoomToMove(cmdId) {   // the scope onto one motion's pulses (paused)
  const mine = V.pulses.filter((p) => p.cmd_id === cmdId);
  if (!mine.length) return false;
  V.zoom = [pulseStart(mine[0]) - 0.3, mine[mine.length - 1].t_s + 0.3];
  setPaused(true); V.dirty = true;
  return true;
}
function setPaused(p) {
  V.paused = p;
  document.getElementById("pause").textContent = p ? "Resume" : "Pause";
  showScopeInfo();
  if (!p) V.zoom = null;
}
function showScopeInfo() {
  document.getElementById("scope-info").textContent =
    `${stats.fps} fps · ${stats.frameMs.toFixed(1)} ms/frame · ${ring.n} bins · ${V.paused ? "paused" : "live"}`;
}

// the animation loop: the next tick is asked for first, so that a failing frame (logged,
// kept in stats.errors) never stops the scope
function startScope(scope) {
  let last = 0, second = performance.now(), framesAt = 0, rafsAt = 0;
  const tick = (now) => {
    requestAnimationFrame(tick);
    stats.rafs++;
    if (now - last >= 1000 / MAX_FPS - 2) {
      last = now;
      if (!V.paused || V.dirty) {
        V.dirty = false;
        try { render(scope); } catch (err) { stats.errors.push(String(err)); console.error(err); }
      }
    }
    if (now - second >= 1000) {
      stats.fps = Math.round(((stats.frames - framesAt) * 1000) / (now - second));
      stats.rafFps = Math.round(((stats.rafs - rafsAt) * 1000) / (now - second));
      framesAt = stats.frames; rafsAt = stats.rafs; second = now;
      showScopeInfo();
    }
  };
  requestAnimationFrame(tick);
}
