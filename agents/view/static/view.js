// The live view of a swarm run: reads /events (server-sent events) and draws SVG.
// Events: meta (the scenario, once), points (new steps: positions and errors), status
// (the latest state of every agent), end (the server is closing). Everything is kept in
// window.swarmView, so a script (or a test) can read what the page shows.
"use strict";

const NS = "http://www.w3.org/2000/svg";
const COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
                "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
let FLOOR = 1e-16;  // the round-off level of the optimality error (meta.floor)
const S = window.swarmView = {meta: null, steps: [], paths: [], errs: [], cons: [], est: [],
                              status: null, ended: false, lo: null, hi: null, draws: 0};

function el(tag, attrs, parent) {
  const node = document.createElementNS(NS, tag);
  for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
  if (parent) parent.appendChild(node);
  return node;
}
function color(i) { return COLORS[i % COLORS.length]; }
function fmt(x) { return x === null || x === undefined ? "n/a" : Number(x).toPrecision(3); }

// ---- data -------------------------------------------------------------------------
function grow(p) {
  if (!p || p.some(v => v === null)) return;
  if (!S.lo) { S.lo = p.slice(); S.hi = p.slice(); return; }
  for (let a = 0; a < p.length; a++) { S.lo[a] = Math.min(S.lo[a], p[a]); S.hi[a] = Math.max(S.hi[a], p[a]); }
}
function onMeta(m) {
  Object.assign(S, {meta: m, steps: [], errs: [], cons: [], est: [], lo: null, hi: null});
  S.paths = Array.from({length: m.n}, () => []);
  m.start.forEach(grow); grow(m.target);
  (m.truth || []).forEach(grow);
  if (m.constraint.kind === "ellipse") {
    const [cx, cy] = m.constraint.center, [a, b] = m.constraint.semi_axes;
    grow([cx - a, cy - b]); grow([cx + a, cy + b]);
  }
  FLOOR = m.floor || 1e-16;
  document.getElementById("title").textContent = m.scenario;
  const net = m.graph === "all-to-all" ? "all-to-all" :
    `${m.graph} graph, ${m.rounds_per_step} round(s)/step, estimator ${m.estimator}`;
  document.getElementById("subtitle").textContent = `${m.n} sensors in ${m.dim}D · ${net} · ${m.description}`;
  buildField(m);
}
function onPoints(p) {
  for (const [k, err, cons, pos] of p.steps) {
    S.steps.push(k);
    if (err !== null) S.errs.push([k, err]);
    if (cons !== null) S.cons.push([k, cons]);
    pos.forEach((x, i) => { if (x && x[0] !== null) { S.paths[i].push(x); grow(x); } });
  }
  for (const e of p.estimates) { S.est.push(e); grow(e.slice(1)); }
}

// ---- the field: one SVG per projection --------------------------------------------
function projections(dim) {
  return dim === 3 ? [["xy", 0, 1, "top view (x, y) m"], ["xz", 0, 2, "side view (x, z) m"]]
                   : [["xy", 0, 1, "(x, y) m"]];
}
function buildField(m) {
  const field = document.getElementById("field");
  field.textContent = "";
  S.views = projections(m.dim).map(([name, a, b, caption]) => {
    const fig = document.createElement("figure");
    const svg = el("svg", {id: `view-${name}`, preserveAspectRatio: "xMidYMid meet"}, fig);
    const cap = document.createElement("figcaption"); cap.textContent = caption; fig.appendChild(cap);
    field.appendChild(fig);
    const layer = n => el("g", {class: n}, svg);
    const v = {name, a, b, svg, fixed: layer("fixed"), edges: layer("edges"), trails: layer("trails"),
               bearings: layer("bearings"), marks: layer("marks")};
    v.starts = m.start.map((s, i) => el("circle", {class: "start", stroke: color(i)}, v.marks));
    v.sensors = m.start.map((s, i) => el("circle", {class: "sensor", "data-id": i, fill: color(i), stroke: color(i)}, v.marks));
    v.trailLines = m.start.map((s, i) => el("polyline", {class: "trail", stroke: color(i)}, v.trails));
    v.bearingLines = m.start.map((s, i) => el("line", {class: "bearing", stroke: color(i)}, v.bearings));
    v.target = el("path", {class: "target"}, v.marks);
    if (m.truth) v.truth = el("polyline", {class: "truth"}, v.fixed);
    if (m.truth) v.estimate = el("rect", {class: "estimate"}, v.marks);
    return v;
  });
}
function star(x, y, r) {
  let d = "";
  for (let k = 0; k < 10; k++) {
    const rr = k % 2 ? r * 0.45 : r, t = Math.PI / 2 + k * Math.PI / 5;
    d += `${k ? "L" : "M"}${(x + rr * Math.cos(t)).toFixed(4)},${(y - rr * Math.sin(t)).toFixed(4)}`;
  }
  return d + "Z";
}
function drawView(v, m, st) {
  const {a, b} = v, P = p => [p[a], -p[b]];
  const lo = [S.lo[a], -S.hi[b]], span = [S.hi[a] - S.lo[a], S.hi[b] - S.lo[b]];
  const size = Math.max(span[0], span[1], 1e-6), pad = 0.08 * size;
  v.svg.setAttribute("viewBox", `${lo[0] - pad} ${lo[1] - pad} ${span[0] + 2 * pad} ${span[1] + 2 * pad}`);
  const r = 0.018 * size;
  drawFixed(v, m, P, size);
  const pos = st ? st.agents.map(ag => ag.position) : m.start;
  const target = currentTarget(m);
  v.edges.textContent = "";
  for (const [i, j] of (st ? st.edges : m.edges)) {
    const [x1, y1] = P(pos[i]), [x2, y2] = P(pos[j]);
    el("line", {class: "edge", x1, y1, x2, y2}, v.edges);
  }
  const [tx, ty] = P(target);
  v.target.setAttribute("d", star(tx, ty, 1.6 * r));
  pos.forEach((p, i) => {
    const [x, y] = P(p), state = st ? st.agents[i].state : "waiting";
    const c = v.sensors[i];
    c.setAttribute("cx", x); c.setAttribute("cy", y); c.setAttribute("r", r);
    c.setAttribute("class", `sensor ${state}`); c.setAttribute("data-state", state);
    const [sx, sy] = P(m.start[i]);
    v.starts[i].setAttribute("cx", sx); v.starts[i].setAttribute("cy", sy); v.starts[i].setAttribute("r", 0.6 * r);
    v.trailLines[i].setAttribute("points", S.paths[i].map(q => P(q).join(",")).join(" "));
    const line = v.bearingLines[i], show = state !== "departed";
    line.setAttribute("x1", tx); line.setAttribute("y1", ty);
    line.setAttribute("x2", show ? x : tx); line.setAttribute("y2", show ? y : ty);
  });
  if (v.estimate && S.est.length) {
    const [ex, ey] = P(S.est[S.est.length - 1].slice(1));
    Object.entries({x: ex - r, y: ey - r, width: 2 * r, height: 2 * r,
                    transform: `rotate(45 ${ex} ${ey})`}).forEach(([k, val]) => v.estimate.setAttribute(k, val));
  }
}
function drawFixed(v, m, P, size) {
  v.fixed.querySelectorAll(".constraint, .altitude").forEach(n => n.remove());
  const c = m.constraint;
  if (c.kind === "ellipse") {
    const [x, y] = P(c.center);
    el("ellipse", {class: "constraint", cx: x, cy: y, rx: c.semi_axes[0], ry: c.semi_axes[1]}, v.fixed);
  } else if (c.kind === "altitude" && v.b === 2) {
    for (const z of new Set(c.altitudes)) {
      el("line", {class: "altitude", x1: S.lo[0] - size, x2: S.hi[0] + size, y1: -z, y2: -z}, v.fixed);
    }
  }
  if (v.truth) v.truth.setAttribute("points", m.truth.map(q => P(q).join(",")).join(" "));
}
function currentTarget(m) {
  if (!m.truth) return m.target;
  const k = S.steps.length ? S.steps[S.steps.length - 1] : 0;
  return m.truth[Math.min(Math.floor(k / m.gradient_steps), m.truth.length - 1)];
}

// ---- the error chart --------------------------------------------------------------
const CHART = {x0: 62, x1: 490, y0: 12, y1: 245};
function curves(m) {
  const out = [];
  if (m.baseline) out.push(["baseline", "baseline (all-to-all)", "#000", "5 4", m.baseline]);
  out.push(["swarm", m.truth ? "optimality error (about the true target)" : "optimality error (swarm)",
            COLORS[0], "", S.errs]);
  if (m.graph !== "all-to-all") out.push(["consensus", "consensus error max‖Ĝᵢ − G‖/‖G‖", COLORS[3], "", S.cons]);
  if (m.truth) {
    const err = S.est.map(([j, ...p]) => [j * m.gradient_steps, Math.hypot(...p.map((x, a) => x - m.truth[Math.min(j, m.truth.length - 1)][a]))]);
    out.push(["estimate", "estimate error ‖p̂ − p‖ (m)", COLORS[2], "", err]);
  }
  return out;
}
function drawErrors(m) {
  const svg = document.getElementById("errors");
  svg.textContent = "";
  const list = curves(m);
  let lo = Infinity, hi = -Infinity;
  for (const c of list) for (const [, y] of c[4]) if (y !== null) {
    const ly = Math.log10(Math.max(y, FLOOR)); lo = Math.min(lo, ly); hi = Math.max(hi, ly);
  }
  if (!isFinite(lo)) { lo = -6; hi = 0; }
  lo = Math.floor(lo); hi = Math.max(Math.ceil(hi), lo + 1);
  const {x0, x1, y0, y1} = CHART, K = Math.max(m.steps, 1);
  const X = k => x0 + (x1 - x0) * k / K, Y = y => y1 - (y1 - y0) * (Math.log10(Math.max(y, FLOOR)) - lo) / (hi - lo);
  const every = Math.max(1, Math.ceil((hi - lo) / 8));
  for (let e = lo; e <= hi; e += every) {
    const y = y1 - (y1 - y0) * (e - lo) / (hi - lo);
    el("line", {class: "grid", x1: x0, x2: x1, y1: y, y2: y}, svg);
    el("text", {class: "tick", x: x0 - 6, y: y + 4, "text-anchor": "end"}, svg).textContent = `1e${e}`;
  }
  for (let t = 0; t <= 5; t++) {
    const k = Math.round(K * t / 5), x = X(k);
    el("line", {class: "grid", x1: x, x2: x, y1: y0, y2: y1}, svg);
    el("text", {class: "tick", x, y: y1 + 16, "text-anchor": "middle"}, svg).textContent = k;
  }
  el("path", {class: "axis", d: `M${x0},${y0}V${y1}H${x1}`, fill: "none"}, svg);
  el("text", {class: "tick", x: (x0 + x1) / 2, y: y1 + 34, "text-anchor": "middle"}, svg).textContent = "gradient step k";
  el("text", {class: "tick", x: 14, y: (y0 + y1) / 2, "text-anchor": "middle",
              transform: `rotate(-90 14 ${(y0 + y1) / 2})`}, svg).textContent = "error (log scale)";
  const legend = document.getElementById("errors-legend");
  legend.textContent = "";
  for (const [id, label, stroke, dash, pts] of list) {
    const ok = pts.filter(([, y]) => y !== null);
    el("polyline", {id: `err-${id}`, class: "curve", stroke, "stroke-dasharray": dash, "data-points": ok.length,
                    points: ok.map(([k, y]) => `${X(k).toFixed(2)},${Y(y).toFixed(2)}`).join(" ")}, svg);
    const span = document.createElement("span");
    span.innerHTML = `<i style="border-color:${stroke};border-top-style:${dash ? "dashed" : "solid"}"></i>`;
    span.appendChild(document.createTextNode(label));
    legend.appendChild(span);
  }
}

// ---- agents and drops ---------------------------------------------------------------
function drawAgents(m, st) {
  const body = document.querySelector("#agents tbody");
  if (body.children.length !== m.n) {
    body.textContent = "";
    for (let i = 0; i < m.n; i++) {
      const tr = document.createElement("tr");
      tr.className = "agent"; tr.dataset.id = i;
      tr.innerHTML = `<td><span class="swatch" style="background:${color(i)}"></span>${i}</td>` +
                     `<td class="state"></td><td class="num step"></td><td class="num dropped"></td>`;
      body.appendChild(tr);
    }
  }
  if (!st) return;
  st.agents.forEach((ag, i) => {
    const tr = body.children[i];
    tr.dataset.state = ag.state;
    tr.querySelector(".state").textContent = ag.state;
    tr.querySelector(".step").textContent = ag.step < 0 ? "–" : ag.step;
    tr.querySelector(".dropped").textContent = ag.drops.reduce((s, x) => s + x, 0);
  });
  const drops = document.querySelector("#drops tbody");
  drops.textContent = "";
  m.reasons.forEach((reason, r) => {
    const tr = document.createElement("tr");
    tr.innerHTML = `<td>${reason}</td><td class="num">${st.drops[r]}</td>`;
    tr.dataset.reason = reason;
    drops.appendChild(tr);
  });
}
function drawHeader(m, st) {
  const phase = S.ended && (!st || ["running", "waiting", "stopping"].includes(st.phase)) ? "ended" : (st ? st.phase : "waiting");
  document.body.dataset.phase = phase;
  document.getElementById("phase").textContent = phase + (st && st.reason ? `: ${st.reason}` : "");
  const last = S.errs.length ? S.errs[S.errs.length - 1][1] : null;
  const lastC = S.cons.length ? S.cons[S.cons.length - 1][1] : null;
  const k = st ? Math.max(st.complete, 0) : 0;
  const gone = st ? st.agents.filter(a => a.state === "departed").length : 0;
  document.getElementById("clock").textContent =
    `step ${k} / ${m.steps} · optimality error ${fmt(last)}` + (lastC !== null ? ` · consensus error ${fmt(lastC)}` : "") +
    (gone ? ` · ${gone} departed` : "") + (S.ended ? " · the view has closed" : "");
  const foreign = st ? st.view_drops[m.reasons.indexOf("wrong_shape")] + st.view_drops[m.reasons.indexOf("unknown_sender")] : 0;
  const warn = document.getElementById("warning");
  warn.hidden = !foreign;
  warn.textContent = foreign ? `${foreign} telemetry message(s) do not fit this scenario: is it the run's scenario?` : "";
}

// ---- redraw, throttled ----------------------------------------------------------------
let pending = null;
function schedule() {
  if (pending === null) pending = setTimeout(redraw, 60);
}
function redraw() {
  pending = null;
  const m = S.meta;
  if (!m) return;
  for (const v of S.views) drawView(v, m, S.status);
  drawErrors(m);
  drawAgents(m, S.status);
  drawHeader(m, S.status);
  S.draws += 1;
}

const source = new EventSource("/events");
source.addEventListener("meta", e => { onMeta(JSON.parse(e.data)); schedule(); });
source.addEventListener("points", e => { onPoints(JSON.parse(e.data)); schedule(); });
source.addEventListener("status", e => { S.status = JSON.parse(e.data); schedule(); });
source.addEventListener("end", () => { S.ended = true; source.close(); schedule(); });
source.onerror = () => {
  if (S.ended) return;
  document.getElementById("clock").textContent += " · connection lost, retrying…";
};
