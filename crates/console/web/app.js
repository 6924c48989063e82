// The shaketable operator console page (plain ES module, no build step).
//
// Data: GET api/info and api/snapshot once, then the Server-Sent Events of api/stream
// (`info`, `frame` >= 20/s, `vib`, `log`), as crates/console/SCHEMA.md defines them. Every plot
// is a uPlot (vendor/uPlot.iife.min.js, the global `uPlot`); no chart is drawn by hand.
// Commands: POST api/command/<name> with header X-Shaketable-Token; the token lives in this
// tab's memory and sessionStorage only (never a cookie, never a URL).
//
// For tests, `window.console_state` carries the latest info/frame/vib, the frames received,
// the update rate, the states visited, each chart's point count (`points`, now shown) and
// points appended since load (`appended`), the event log and every command's answer.

const DOF = ["x", "y", "z", "roll", "pitch", "yaw"];
const ACT = ["S1", "S2", "S3", "T1", "T2", "T3"];
const STATES = ["unconfigured", "commissioning", "inactive", "pressurising", "homing",
  "running", "stopping", "depressurised", "finalized", "fault"];
const COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf"];
const HISTORY = 600;          // frames kept per time chart (12 to 18 s at 50/s)
const LOG_LINES = 500;        // event log lines kept
const TOKEN_KEY = "shaketable-operator-token";

const st = {
  info: null, frame: null, vib: null, frames: 0, rate: 0, conn: "connecting",
  states_visited: [], points: {}, appended: {}, log: [], commands: [], errors: [],
  emcy: {},
};
window.console_state = st;

const $ = (id) => document.getElementById(id);
const hex = (c) => (num(c) ? "0x" + c.toString(16).padStart(4, "0") : String(c));
const num = (v) => typeof v === "number" && Number.isFinite(v);

function setText(id, text, value) {
  const el = $(id);
  if (!el) return;
  if (el.textContent !== text) el.textContent = text;
  if (value !== undefined && el.dataset.value !== String(value)) el.dataset.value = String(value);
}

function fmt(v, scale, digits) {
  return num(v) ? (v * scale).toFixed(digits) : "–";
}

// ---------------------------------------------------------------------------------------------
// charts

const charts = {};   // id -> {u, data, log}

function chartWidth(parent) {
  const w = parent.clientWidth || 1200;
  const cols = w > 1300 ? 3 : w > 860 ? 2 : 1;
  return Math.max(320, Math.floor(w / cols) - 16);
}

// A uPlot in `parent` with x and one column per series; `logx`/`logy` select log scales
// (spectra). Values that a log scale cannot show become gaps.
function makeChart(id, parent, title, series, { logx = false, logy = false, xlabel = "t, s",
  ylabel = "", height = 190, range = null } = {}) {
  const el = document.createElement("div");
  el.className = "chart";
  el.id = "chart-" + id;
  parent.appendChild(el);
  const y = { distr: logy ? 3 : 1 };
  if (range) y.range = range;
  const opts = {
    title, width: chartWidth(parent), height,
    scales: { x: { time: false, distr: logx ? 3 : 1 }, y },
    legend: { live: false },
    cursor: { drag: { x: true, y: false } },
    series: [{ label: xlabel }, ...series.map((s, i) => ({
      label: s.label, stroke: s.stroke || COLORS[i % COLORS.length], width: s.width || 1.25,
      dash: s.dash, spanGaps: false, points: { show: false },
    }))],
    axes: [{ label: xlabel, size: 34 }, { label: ylabel, size: 56 }],
  };
  const data = [[], ...series.map(() => [])];
  const u = new uPlot(opts, data, el);
  charts[id] = { u, data, logy, logx, dirty: false, nseries: series.length };
  st.points[id] = 0;
  st.appended[id] = 0;
  return charts[id];
}

// Appends one x with its values to a time chart, keeping the last HISTORY points.
function push(id, x, values) {
  const c = charts[id];
  if (!c) return;
  c.data[0].push(x);
  for (let i = 0; i < c.nseries; i++) {
    const v = values[i];
    c.data[i + 1].push(num(v) ? v : null);
  }
  // Trimmed in batches (between HISTORY and 1.5 × HISTORY points kept), not one shift per push.
  if (c.data[0].length > HISTORY * 1.5) for (const col of c.data) col.splice(0, col.length - HISTORY);
  st.appended[id] += 1;
  c.dirty = true;
}

// Replaces a spectrum chart's data (x and columns), log-safe.
function replace(id, x, columns) {
  const c = charts[id];
  if (!c) return;
  const clean = (v) => (num(v) && (!c.logy || v > 0) ? v : null);
  const xs = x.map((v) => (num(v) && (!c.logx || v > 0) ? v : null));
  const keep = xs.map((v) => v !== null);
  c.data = [xs.filter((_, k) => keep[k]),
    ...columns.map((col) => (col || []).map(clean).filter((_, k) => keep[k]))];
  st.appended[id] += c.data[0].length;
  c.dirty = true;
}

function render() {
  if (frameDirty && st.frame) {
    frameDirty = false;
    showFrame(st.frame);
  }
  for (const [id, c] of Object.entries(charts)) {
    if (!c.dirty) continue;
    c.dirty = false;
    c.u.setData(c.data);
    st.points[id] = c.data[0].length;
  }
}

function resize() {
  for (const c of Object.values(charts)) {
    const parent = c.u.root.parentElement && c.u.root.parentElement.parentElement;
    if (parent) c.u.setSize({ width: chartWidth(parent), height: c.u.height });
  }
}

function buildLiveCharts() {
  const pose = $("charts-pose");
  DOF.forEach((d, i) => {
    const u = i < 3 ? "mm" : "mrad";
    makeChart("pose-" + d, pose, `${d}: reference, measured (about the first reference), error ×10 (${u})`, [
      { label: "reference", stroke: "#888", dash: [5, 3] },
      { label: "measured", stroke: COLORS[0] },
      { label: "error ×10", stroke: COLORS[1] },
    ], { ylabel: u });
  });
  const act = $("charts-act");
  const per = (name) => ACT.map((a, i) => ({ label: a, stroke: COLORS[i] }));
  makeChart("act-len", act, "length (mm)", per(), { ylabel: "mm" });
  makeChart("act-force", act, "force (kN)", per(), { ylabel: "kN" });
  makeChart("act-pa", act, "pressure A (bar)", per(), { ylabel: "bar" });
  makeChart("act-pb", act, "pressure B (bar)", per(), { ylabel: "bar" });
  makeChart("act-spool", act, "spool (command, −1…1)", per(), { ylabel: "" });
  makeChart("clips", act, "limiter clips (count)", [{ label: "clips", stroke: COLORS[1] }]);
  const loop = $("charts-loop");
  makeChart("loop-period", loop, "loop period (µs)", [{ label: "period", stroke: COLORS[0] }], { ylabel: "µs" });
  makeChart("loop-jitter", loop, "wake-up jitter (µs)", [{ label: "jitter", stroke: COLORS[1] }], { ylabel: "µs" });
  makeChart("overruns", loop, "overruns (count)", [{ label: "overruns", stroke: COLORS[1] }]);
}

// ---------------------------------------------------------------------------------------------
// live frame

function buildTables() {
  const tb = $("tracking-dof").tBodies[0];
  DOF.forEach((d, i) => {
    const tr = document.createElement("tr");
    tr.innerHTML = `<th>${d}</th><td id="ref-${d}"></td><td id="meas-${d}"></td>` +
      `<td id="err-${d}"></td><td id="err-${d}-rms"></td><td id="err-${d}-peak"></td>` +
      `<td id="ref-${d}-rms"></td><td>${i < 3 ? "mm" : "mrad"}</td>`;
    tb.appendChild(tr);
  });
  const ta = $("tracking-act").tBodies[0];
  ACT.forEach((a) => {
    const tr = document.createElement("tr");
    tr.innerHTML = `<th>${a}</th><td id="len-${a}"></td><td id="force-${a}"></td>` +
      `<td id="pa-${a}"></td><td id="pb-${a}"></td><td id="spool-${a}"></td>` +
      `<td id="len-${a}-rms"></td><td id="len-${a}-peak"></td>`;
    ta.appendChild(tr);
  });
  const ol = $("states");
  for (const s of STATES) {
    const li = document.createElement("li");
    li.textContent = s;
    li.dataset.state = s;
    ol.appendChild(li);
  }
}

function onState(state) {
  if (typeof state !== "string") return;
  if (!st.states_visited.includes(state)) {
    st.states_visited.push(state);
    setText("states-visited", st.states_visited.join(" → "));
  }
  for (const li of $("states").children) {
    li.classList.toggle("visited", st.states_visited.includes(li.dataset.state));
    li.classList.toggle("current", li.dataset.state === state);
  }
  const el = $("state");
  el.dataset.state = state;
}

const emcyCodes = (n) => (Array.isArray(n.emcy) ? n.emcy : (n.emcy ? [n.emcy] : []));

// Every frame: each node's EMCY history (a new code, with the loop time it was first seen).
function trackEmcy(nodes, t) {
  if (!Array.isArray(nodes)) return;
  nodes.forEach((n, i) => {
    const hist = (st.emcy[n.name ?? String(i)] ||= []);
    for (const code of emcyCodes(n)) {
      const last = hist[hist.length - 1];
      if (!last || last.code !== code) hist.push({ code, t });
    }
    if (hist.length > 20) hist.splice(0, hist.length - 20);
  });
}

function onNodes(nodes) {
  const tb = $("nodes").tBodies[0];
  if (!Array.isArray(nodes)) return;
  while (tb.rows.length < nodes.length) {
    const tr = tb.insertRow();
    for (let k = 0; k < 9; k++) tr.insertCell();
  }
  nodes.forEach((n, i) => {
    const name = n.name ?? String(i);
    const bus = n.bus ?? (st.info && st.info.nodes && st.info.nodes[i] && st.info.nodes[i].bus) ?? "–";
    const hist = st.emcy[name] || [];
    const codes = emcyCodes(n);
    // Heartbeat age: since the node's last heartbeat frame (null: none heard yet). Feedback
    // age: since its last fresh feedback, with the stale cycles.
    const hb = num(n.heartbeat_age) ? `${(n.heartbeat_age * 1e3).toFixed(0)} ms` : "none";
    const fb = num(n.feedback_age) ? `${(n.feedback_age * 1e3).toFixed(0)} ms` +
      (num(n.stale_cycles) ? ` (${n.stale_cycles} cycles)` : "") : "–";
    const cells = [name, bus, n.nmt ?? "–", hb, fb, n.drive ?? "–", n.fresh === undefined ? "–" : String(n.fresh),
      codes.length ? codes.map(hex).join(", ") : "none",
      hist.map((h) => `${hex(h.code)}@${num(h.t) ? h.t.toFixed(2) : "?"}s`).join(" ")];
    const tr = tb.rows[i];
    tr.dataset.node = name;
    tr.dataset.nmt = n.nmt ?? "";
    tr.classList.toggle("stale", n.fresh === false);
    tr.classList.toggle("nmt-off", typeof n.nmt === "string" && n.nmt !== "operational");
    cells.forEach((c, k) => { if (tr.cells[k].textContent !== String(c)) tr.cells[k].textContent = String(c); });
  });
}

function onTrack(tr) {
  if (!tr || typeof tr !== "object") {
    setText("track-note", "the server sends no running-state accumulators (frame.track): RMS/peak not shown");
    return;
  }
  DOF.forEach((d, i) => {
    setText(`err-${d}-rms`, fmt(tr.rms && tr.rms[i], 1e3, 3), tr.rms && tr.rms[i]);
    setText(`err-${d}-peak`, fmt(tr.peak && tr.peak[i], 1e3, 3), tr.peak && tr.peak[i]);
    setText(`ref-${d}-rms`, fmt(tr.ref_rms && tr.ref_rms[i], 1e3, 3), tr.ref_rms && tr.ref_rms[i]);
  });
  ACT.forEach((a, i) => {
    setText(`len-${a}-rms`, fmt(tr.len_rms && tr.len_rms[i], 1e3, 3), tr.len_rms && tr.len_rms[i]);
    setText(`len-${a}-peak`, fmt(tr.len_peak && tr.len_peak[i], 1e3, 3), tr.len_peak && tr.len_peak[i]);
  });
  setText("track-note", `over ${tr.n ?? "?"} cycles in the running state (RMS and peak since the first running cycle)`);
}

let arrivals = [];
let lastState = null;
const poseOrigin = [null, null, null, null, null, null];
let frameDirty = false;

function onFrame(f) {
  if (!f || typeof f !== "object") return;
  st.frame = f;
  st.frames += 1;
  const now = performance.now();
  arrivals.push(now);
  while (arrivals.length && now - arrivals[0] > 2000) arrivals.shift();
  if (arrivals.length > 1) st.rate = (arrivals.length - 1) / ((now - arrivals[0]) / 1e3);
  if (f.state !== lastState) { lastState = f.state; onState(f.state); }
  trackEmcy(f.nodes, f.t);
  frameDirty = true;
  const t = f.t;
  DOF.forEach((d, i) => {
    const k = 1e3;
    const r = f.ref && f.ref[i], m = f.meas && f.meas[i], e = f.err && f.err[i];
    // About the first reference the page saw (z sits at the home height, metres up).
    if (poseOrigin[i] === null && num(r)) poseOrigin[i] = r;
    const o = poseOrigin[i] ?? 0;
    push("pose-" + d, t, [num(r) ? (r - o) * k : null, num(m) ? (m - o) * k : null, num(e) ? e * k * 10 : null]);
  });
  const col = (a, k) => (Array.isArray(a) ? a.map((v) => (num(v) ? v * k : null)) : []);
  push("act-len", t, col(f.len, 1e3));
  push("act-force", t, col(f.force, 1e-3));
  push("act-pa", t, col(f.pa, 1e-5));
  push("act-pb", t, col(f.pb, 1e-5));
  push("act-spool", t, col(f.spool, 1));
  push("clips", t, [f.clips]);
  push("loop-period", t, [num(f.period) ? f.period * 1e6 : null]);
  push("loop-jitter", t, [num(f.jitter) ? f.jitter * 1e6 : null]);
  push("overruns", t, [f.overruns]);
}

// The numbers of the latest frame into the DOM: once per render tick, not per frame (at
// 50 frames/s the DOM writes, not the data, are what a busy host cannot keep up with).
function showFrame(f) {
  setText("frames", String(st.frames), st.frames);
  setText("update-rate", st.rate.toFixed(1), st.rate);

  setText("state", f.state ?? "–");
  setText("cause", f.cause || "none");
  setText("paused", f.paused ? "yes" : "no", f.paused ? 1 : 0);
  $("paused-box").classList.toggle("on", !!f.paused);
  setText("profile-t", fmt(f.profile_t, 1, 2), f.profile_t);
  setText("duration", fmt(f.duration, 1, 1), f.duration);
  setText("run-t", fmt(f.t, 1, 2), f.t);
  setText("loop-period", num(f.period) ? `${(f.period * 1e6).toFixed(1)} µs` : "–", f.period);
  setText("loop-jitter", num(f.jitter) ? `${(f.jitter * 1e6).toFixed(1)} µs` : "–", f.jitter);
  setText("loop-jitter-max", num(f.jitter_max) ? `${(f.jitter_max * 1e6).toFixed(1)} µs` : "–", f.jitter_max);
  setText("tap-dropped", String(f.tap_dropped ?? "–"), f.tap_dropped);
  setText("events-dropped", String(f.events_dropped ?? "–"), f.events_dropped);
  setText("loop-overruns", String(f.overruns ?? "–"), f.overruns);
  setText("loop-cycles", String(f.cycles ?? "–"), f.cycles);
  setText("clips", String(f.clips ?? "–"), f.clips);
  if (f.hpu && typeof f.hpu === "object") {
    setText("hpu-stage", String(f.hpu.stage ?? "–"), f.hpu.stage);
    const extra = Object.entries(f.hpu).filter(([k]) => k !== "stage").map(([k, v]) => `${k} ${v}`);
    setText("hpu-extra", extra.join(" · "));
  }
  onNodes(f.nodes);

  DOF.forEach((d, i) => {
    const r = f.ref && f.ref[i], m = f.meas && f.meas[i], e = f.err && f.err[i];
    setText(`ref-${d}`, fmt(r, 1e3, 3), r);
    setText(`meas-${d}`, fmt(m, 1e3, 3), m);
    setText(`err-${d}`, fmt(e, 1e3, 3), e);
  });
  ACT.forEach((a, i) => {
    setText(`len-${a}`, fmt(f.len && f.len[i], 1e3, 2), f.len && f.len[i]);
    setText(`force-${a}`, fmt(f.force && f.force[i], 1e-3, 2), f.force && f.force[i]);
    setText(`pa-${a}`, fmt(f.pa && f.pa[i], 1e-5, 1), f.pa && f.pa[i]);
    setText(`pb-${a}`, fmt(f.pb && f.pb[i], 1e-5, 1), f.pb && f.pb[i]);
    setText(`spool-${a}`, fmt(f.spool && f.spool[i], 1, 3), f.spool && f.spool[i]);
  });
  onTrack(f.track);
}

// ---------------------------------------------------------------------------------------------
// vibration snapshot

function vibChart(id, title, series, opts) {
  const c = charts[id];
  if (c && c.nseries === series.length) return c;
  if (c) { c.u.destroy(); delete charts[id]; }
  return makeChart(id, $("charts-vib"), title, series, opts);
}

const dofSeries = () => DOF.map((d, i) => ({ label: d, stroke: COLORS[i] }));
const rows = (a) => (Array.isArray(a) && Array.isArray(a[0]) ? a : Array.isArray(a) ? [a] : []);
const transpose = (m) => (m.length ? m[0].map((_, j) => m.map((r) => r[j])) : []);

function onVib(v) {
  if (!v || typeof v !== "object") return;
  st.vib = v;
  $("vibration").hidden = false;
  setText("vib-kind", v.kind ? `(${v.kind})` : "");
  if (v.frf && Array.isArray(v.frf.f)) {
    const mag = rows(v.frf.mag), coh = rows(v.frf.coh);
    vibChart("frf-mag", "identified FRF |H| (diagonal, per DOF)", mag.map((_, i) => dofSeries()[i]),
      { logx: true, logy: true, xlabel: "f, Hz" });
    replace("frf-mag", v.frf.f, mag);
    vibChart("frf-coh", "identification coherence", coh.map((_, i) => dofSeries()[i]),
      { logx: true, xlabel: "f, Hz", range: [0, 1] });
    replace("frf-coh", v.frf.f, coh);
  }
  if (v.psd && Array.isArray(v.psd.f)) {
    const p = v.psd, ctl = rows(p.control), ref = rows(p.reference);
    const [tlo, thi] = Array.isArray(p.tol_db) ? p.tol_db : [null, null];
    const [alo, ahi] = Array.isArray(p.abort_db) ? p.abort_db : [null, null];
    const band = (r, db) => (num(db) ? r.map((x) => (num(x) ? x * 10 ** (db / 10) : null)) : r.map(() => null));
    const unit = (i) => (Array.isArray(p.units) && p.units[i] ? `, ${p.units[i]}` : "");
    ctl.forEach((c, i) => {
      if (!Array.isArray(c)) return;                 // a DOF without reference: null
      const d = DOF[i] ?? String(i);
      const r = Array.isArray(ref[i]) ? ref[i] : [];
      vibChart("psd-" + d, `${d}: control PSD, reference, tolerance, abort${unit(i)}`, [
        { label: "control", stroke: COLORS[0], width: 1.5 },
        { label: "reference", stroke: "#222" },
        { label: `tol ${tlo} dB`, stroke: "#e6a700", dash: [4, 3] },
        { label: `tol +${thi} dB`, stroke: "#e6a700", dash: [4, 3] },
        { label: `abort ${alo} dB`, stroke: "#d62728", dash: [2, 2] },
        { label: `abort +${ahi} dB`, stroke: "#d62728", dash: [2, 2] },
      ], { logx: true, logy: true, xlabel: "f, Hz" });
      replace("psd-" + d, p.f, [c, r, band(r, tlo), band(r, thi), band(r, alo), band(r, ahi)]);
    });
    // The test's [[random.pair]]s: running coherence and phase against the specified.
    const pairs = Array.isArray(p.pairs) ? p.pairs : [];
    const pname = (q) => `${DOF[q.a] ?? q.a}–${DOF[q.b] ?? q.b}`;
    if (pairs.length) {
      const ser = (what) => pairs.flatMap((q, i) => [
        { label: `${pname(q)} ${what}`, stroke: COLORS[i % 6], width: 1.5 },
        { label: `${pname(q)} specified`, stroke: COLORS[i % 6], dash: [5, 3] }]);
      vibChart("psd-coh", "pair coherence γ² against the specification", ser("γ²"),
        { logx: true, xlabel: "f, Hz", range: [0, 1] });
      replace("psd-coh", p.f, pairs.flatMap((q) => [q.coherence, q.reference_coherence]));
      vibChart("psd-phase", "pair phase against the specification, deg", ser("phase"),
        { logx: true, xlabel: "f, Hz" });
      replace("psd-phase", p.f, pairs.flatMap((q) => [q.phase_deg, q.reference_phase_deg]));
    }
  }
  if (v.levels && typeof v.levels === "object") {
    const L = v.levels;
    setText("vib-levels", `step ${num(L.current) ? L.current + 1 : "–"} of ${Array.isArray(L.steps) ? L.steps.length : "–"}` +
      ` (${L.state ?? "–"}), ${fmt(L.time_in_step, 1, 1)} s on the step, time at level ` +
      `${fmt(L.time_at_level, 1, 1)} s, gain ${fmt(L.gain_db, 1, 1)} dB`, L.time_at_level);
    const tb = $("levels").tBodies[0];
    const steps = Array.isArray(L.steps) ? L.steps : [];
    while (tb.rows.length > steps.length) tb.deleteRow(-1);
    steps.forEach((s, i) => {
      const tr = tb.rows[i] || tb.insertRow();
      if (tr.cells.length < 2) { tr.insertCell(); tr.insertCell(); }
      tr.cells[0].textContent = String(i + 1);
      // [dB, s]: the step's level about the reference and its duration.
      tr.cells[1].textContent = Array.isArray(s) ? `${fmt(s[0], 1, 1)} dB for ${fmt(s[1], 1, 1)} s`
        : `${s} dB`;
      tr.classList.toggle("current", i === L.current);
    });
  }
  if (v.sine && Array.isArray(v.sine.f)) {
    // Per DOF with a reference: the control amplitude (solid) and its reference (dashed).
    const amp = rows(v.sine.amp), sref = rows(v.sine.reference);
    const idx = DOF.map((_, i) => i).filter((i) => Array.isArray(amp[i]) && Array.isArray(sref[i]));
    vibChart("sine", "sine: control amplitude vs frequency per DOF (dashed: reference)",
      idx.flatMap((i) => [{ label: DOF[i], stroke: COLORS[i] },
        { label: `${DOF[i]} reference`, stroke: COLORS[i], dash: [5, 3] }]),
      { logx: true, logy: true, xlabel: "f, Hz" });
    replace("sine", v.sine.f, idx.flatMap((i) => [amp[i], sref[i]]));
  }
  if (v.replication && Array.isArray(v.replication.iteration)) {
    const err = transpose(rows(v.replication.error));
    vibChart("replication", "replication: error per iteration and DOF", err.map((_, i) => dofSeries()[i]),
      { xlabel: "iteration" });
    replace("replication", v.replication.iteration, err);
  }
}

// ---------------------------------------------------------------------------------------------
// event log, info, stream

function onLog(l) {
  if (!l || typeof l !== "object") return;
  st.log.push(l);
  if (st.log.length > LOG_LINES) st.log.shift();
  const ol = $("log");
  const li = document.createElement("li");
  li.className = "lvl-" + (l.level || "info");
  li.textContent = `${num(l.t) ? l.t.toFixed(3) : "–"} s  ${l.level || ""}  ${l.source || ""}  ${l.text || ""}`;
  ol.prepend(li);
  while (ol.children.length > LOG_LINES) ol.lastChild.remove();
}

function onInfo(info) {
  if (!info || typeof info !== "object") return;
  st.info = info;
  const test = info.test ? ` · test ${info.test.kind} ${info.test.file || ""}` : "";
  setText("run-info", `${info.table || ""} · ${info.deployment || ""} · ${info.rate_hz ?? "?"} Hz loop, ` +
    `${info.update_hz ?? "?"} updates/s · v${info.version || "?"}${test}`);
  if (info.test) $("vibration").hidden = false;
}

function setConn(c) {
  st.conn = c;
  const el = $("conn");
  el.textContent = c;
  el.dataset.conn = c;
}

function safe(fn) {
  return (ev) => {
    try { fn(JSON.parse(ev.data)); } catch (e) { st.errors.push(String(e)); }
  };
}

let es = null;
let failures = 0;      // stream errors since the last open

function connect() {
  es = new EventSource("api/stream");
  es.addEventListener("open", () => { failures = 0; setConn("live"); });
  es.addEventListener("info", safe(onInfo));
  es.addEventListener("frame", safe(onFrame));
  es.addEventListener("vib", safe(onVib));
  es.addEventListener("log", safe(onLog));
  es.addEventListener("error", () => {
    failures += 1;
    const ended = st.frame && ["depressurised", "finalized"].includes(st.frame.state);
    if (ended || failures > 20) {
      // The run ended (its server goes with it) or the server stayed away: keep the last picture.
      es.close();
      setConn("closed (run ended or server gone)");
    } else if (es.readyState === EventSource.CLOSED) {
      // Refused (e.g. 503: the console is at its viewer or connection limit): EventSource
      // gives up on an HTTP error, so try again in a second.
      es.close();
      setConn("retrying");
      setTimeout(connect, 1000);
    } else {
      setConn("reconnecting");   // a dropped connection: EventSource retries by itself
    }
  });
}

async function getJson(path) {
  const r = await fetch(path, { cache: "no-store", credentials: "omit" });
  if (!r.ok) throw new Error(`${path}: HTTP ${r.status}`);
  return r.json();
}

// ---------------------------------------------------------------------------------------------
// commands

function token() {
  return $("token").value.trim();
}

async function command(name) {
  const headers = {};
  const tok = token();
  if (tok) headers["X-Shaketable-Token"] = tok;
  const out = $("cmd-result");
  out.textContent = `${name}: sending…`;
  let status = 0, body = "", ok = false;
  try {
    const r = await fetch("api/command/" + name, { method: "POST", headers, cache: "no-store", credentials: "omit" });
    status = r.status;
    body = await r.text();
    ok = r.ok;
  } catch (e) {
    body = String(e);
  }
  let reason = body;
  try {
    const j = JSON.parse(body);
    reason = j.error || j.reason || j.message || (j.ok ? "accepted" : body);
    ok = ok && j.ok !== false;
  } catch (_) { /* plain text */ }
  st.commands.push({ name, status, ok, body });
  out.dataset.status = String(status);
  out.dataset.command = name;
  out.dataset.ok = ok ? "1" : "0";
  out.className = ok ? "ok" : "refused";
  out.textContent = ok ? `${name}: accepted (HTTP ${status})` : `${name}: refused (HTTP ${status}): ${reason}`;
}

function setupControls() {
  const input = $("token");
  try { input.value = sessionStorage.getItem(TOKEN_KEY) || ""; } catch (_) { /* storage off */ }
  input.addEventListener("input", () => {
    try { sessionStorage.setItem(TOKEN_KEY, token()); } catch (_) { /* storage off */ }
  });
  $("token-clear").addEventListener("click", () => {
    input.value = "";
    try { sessionStorage.removeItem(TOKEN_KEY); } catch (_) { /* storage off */ }
  });
  for (const b of document.querySelectorAll("button[data-cmd]")) {
    b.addEventListener("click", () => command(b.dataset.cmd));
  }
}

// ---------------------------------------------------------------------------------------------

async function main() {
  buildTables();
  buildLiveCharts();
  setupControls();
  try { onInfo(await getJson("api/info")); } catch (e) { st.errors.push(String(e)); }
  try {
    const s = await getJson("api/snapshot");
    if (s.frame) onFrame(s.frame);
    if (s.vib) onVib(s.vib);
    for (const l of s.log || []) onLog(l);
  } catch (e) { st.errors.push(String(e)); }
  render();
  connect();
  setInterval(render, 200);
  window.addEventListener("resize", resize);
  st.ready = true;
}

main();
