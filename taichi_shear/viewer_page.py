"""The page of ``taichi-shear view``: one HTML file, plain JavaScript and canvases, no framework.

It polls the server's JSON every :data:`POLL_MS` milliseconds and redraws.  ``#status`` carries
what a headless browser test reads back: ``data-drawn`` (canvases with something drawn),
``data-frame`` (1 once the frame image has loaded), ``data-errors`` (JavaScript errors caught).
"""

POLL_MS = 2000

PAGE = r"""<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<title>taichi-shear view</title>
<style>
 body { font: 14px system-ui, sans-serif; margin: 16px; color: #222; background: #fafafa; }
 h1 { font-size: 18px; margin: 0 0 6px 0; }
 #bar { height: 8px; background: #ddd; border-radius: 4px; width: 480px; margin: 6px 0; }
 #bar div { height: 8px; background: #3a7bd5; border-radius: 4px; width: 0; }
 .grid { display: grid; grid-template-columns: repeat(auto-fill, 440px); gap: 10px; }
 .card { background: white; border: 1px solid #ddd; border-radius: 6px; padding: 6px; }
 .card h2 { font-size: 13px; margin: 2px 4px 4px 4px; font-weight: 600; }
 canvas { display: block; }
 #frame { max-width: 890px; border: 1px solid #ddd; background: white; }
 table { border-collapse: collapse; background: white; }
 td, th { border: 1px solid #ddd; padding: 3px 8px; text-align: right; }
 th { background: #eee; } td:first-child { text-align: left; }
 .muted { color: #777; }
</style></head>
<body>
<h1 id="title">taichi-shear</h1>
<div id="summary" class="muted">loading...</div>
<div id="bar"><div></div></div>
<div id="status" data-drawn="0" data-frame="0" data-errors="0"></div>
<div id="sweep"></div>
<div id="run" style="display:none">
 <p><img id="frame" alt="the latest frame of the run"></p>
 <div class="grid">
  <div class="card"><h2>mean granular temperature T (V&sup2;), log-log</h2><canvas id="c_T" width="420" height="260"></canvas></div>
  <div class="card"><h2>wall pressure p and shear stress s (&rho;<sub>p</sub>V&sup2;)</h2><canvas id="c_ps" width="420" height="260"></canvas></div>
  <div class="card"><h2>stress ratio s/p at each wall</h2><canvas id="c_ratio" width="420" height="260"></canvas></div>
  <div class="card"><h2 id="h_trap">trapped spheres at each wall</h2><canvas id="c_trap" width="420" height="260"></canvas></div>
  <div class="card"><h2>volume fraction &nu;(y); EKT dashed</h2><canvas id="c_nu" width="420" height="260"></canvas></div>
  <div class="card"><h2>velocity u(y) (V); EKT dashed</h2><canvas id="c_u" width="420" height="260"></canvas></div>
  <div class="card"><h2>temperature T(y) (V&sup2;); EKT dashed</h2><canvas id="c_Ty" width="420" height="260"></canvas></div>
  <div class="card"><h2>shear rate u'(y) (V/d); EKT dashed</h2><canvas id="c_du" width="420" height="260"></canvas></div>
 </div>
</div>
<script>
"use strict";
const POLL_MS = __POLL_MS__;
const status = document.getElementById("status");
let errors = 0;
window.addEventListener("error", () => { errors += 1; status.dataset.errors = errors; });
const COLORS = ["#3a7bd5", "#d5573a", "#2e9e5b", "#9b59b6"];
const qs = new URLSearchParams(location.search);
const caseName = qs.get("case") || "";

function fmt(v, d) { return (v === null || v === undefined) ? "-" : Number(v).toPrecision(d || 4); }

function plot(id, series, opt) {
  // series: [{x: [...], y: [...], xerr: [...] (optional), label, dash}]; opt: {xlog, ylog, xlabel, ylabel}
  const c = document.getElementById(id), g = c.getContext("2d");
  const W = c.width, H = c.height, L = 56, R = 10, T = 10, B = 34;
  g.clearRect(0, 0, W, H); g.fillStyle = "white"; g.fillRect(0, 0, W, H);
  const tx = v => opt.xlog ? Math.log10(v) : v, ty = v => opt.ylog ? Math.log10(v) : v;
  const ok = (x, y) => x !== null && y !== null && isFinite(tx(x)) && isFinite(ty(y));
  let xs = [], ys = [];
  for (const s of series) for (let i = 0; i < s.x.length; i++) if (ok(s.x[i], s.y[i])) {
    const e = s.xerr ? (s.xerr[i] || 0) : 0;
    xs.push(tx(s.x[i] - e), tx(s.x[i] + e)); ys.push(ty(s.y[i]));
  }
  xs = xs.filter(isFinite);
  g.strokeStyle = "#999"; g.strokeRect(L, T, W - L - R, H - T - B);
  g.fillStyle = "#444"; g.font = "11px sans-serif";
  g.fillText(opt.xlabel || "", W / 2 - 20, H - 4);
  g.save(); g.translate(12, H / 2 + 20); g.rotate(-Math.PI / 2); g.fillText(opt.ylabel || "", 0, 0); g.restore();
  if (!xs.length) { g.fillText("no data yet", W / 2 - 30, H / 2); return false; }
  let x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
  if (x1 === x0) { x0 -= 0.5; x1 += 0.5; } if (y1 === y0) { y0 -= 0.5; y1 += 0.5; }
  const px = v => L + (tx(v) - x0) / (x1 - x0) * (W - L - R);
  const py = v => H - B - (ty(v) - y0) / (y1 - y0) * (H - T - B);
  for (const [v0, v1, horiz] of [[x0, x1, true], [y0, y1, false]]) {
    for (let k = 0; k <= 4; k++) {
      const v = v0 + k * (v1 - v0) / 4, shown = (horiz ? opt.xlog : opt.ylog) ? Math.pow(10, v) : v;
      const label = Number(shown).toPrecision(3);
      if (horiz) g.fillText(label, L + k * (W - L - R) / 4 - 12, H - B + 13);
      else g.fillText(label, 2, H - B - k * (H - T - B) / 4 + 4);
    }
  }
  series.forEach((s, j) => {
    g.strokeStyle = g.fillStyle = s.color || COLORS[j % COLORS.length];
    g.setLineDash(s.dash ? [5, 4] : []); g.lineWidth = 1.5; g.beginPath();
    let first = true;
    for (let i = 0; i < s.x.length; i++) {
      if (!ok(s.x[i], s.y[i])) { first = true; continue; }
      const X = px(s.x[i]), Y = py(s.y[i]);
      if (first) g.moveTo(X, Y); else g.lineTo(X, Y); first = false;
    }
    g.stroke(); g.setLineDash([]);
    if (s.xerr) for (let i = 0; i < s.x.length; i++) if (ok(s.x[i], s.y[i])) {
      const e = s.xerr[i] || 0, Y = py(s.y[i]);
      g.beginPath(); g.moveTo(px(s.x[i] - e), Y); g.lineTo(px(s.x[i] + e), Y); g.stroke();
      g.fillRect(px(s.x[i]) - 2, Y - 2, 4, 4);
    }
    if (s.label) g.fillText(s.label, W - R - 90, T + 14 + 13 * j);
  });
  return true;
}

function drawn(id) {
  const c = document.getElementById(id), d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
  let n = 0; for (let i = 0; i < d.length; i += 4) if (d[i] < 200 || d[i + 1] < 200 || d[i + 2] < 200) n++;
  return n > 500;
}

function ratio(s, p) { return s.map((v, i) => (v === null || !p[i]) ? null : v / p[i]); }

function showRun(r) {
  document.getElementById("run").style.display = "";
  const p = r.params || {};
  document.getElementById("title").textContent =
    `taichi-shear: ${caseName || "run"} (${p.kind || "?"}, e = ${fmt(p.e, 3)}, psi = ${fmt(p.psi, 4)} rad, H = ${fmt(p.H, 3)}, N = ${p.n || "?"})`;
  const frac = r.target ? Math.min(1, r.step / r.target) : 0;
  document.querySelector("#bar div").style.width = (100 * frac).toFixed(1) + "%";
  document.getElementById("summary").textContent =
    `${r.state}: step ${r.step ?? "-"} / ${r.target ?? "-"} (${(100 * frac).toFixed(0)} %), ` +
    `t = ${fmt(r.time)} d/V, ${fmt(r.steps_per_s, 3)} steps/s, ETA ${r.eta_s === null || r.eta_s === undefined ? "-" : Math.round(r.eta_s) + " s"}, ` +
    `T = ${fmt(r.T)} V^2` + (r.ekt && r.ekt.s_over_p ? `, EKT s/p = ${fmt(r.ekt.s_over_p, 3)}` : "");
  if (r.frame) {
    const img = document.getElementById("frame");
    img.onload = () => { status.dataset.frame = img.naturalWidth > 0 ? 1 : 0; };
    const src = `/files/${caseName ? encodeURIComponent(caseName) + "/" : ""}${r.frame}?t=${r.frame_mtime}`;
    if (img.dataset.src !== src) { img.dataset.src = src; img.src = src; }
  }
  let n = 0;
  const s = r.series;
  if (s && s.time) {
    plot("c_T", [{x: s.time, y: s.T, label: "T"}], {xlog: true, ylog: true, xlabel: "t (d/V)", ylabel: "T"});
    if (s.p_bottom) {  // the shear cell: the walls' stresses and trapped spheres
      plot("c_ps", [{x: s.time, y: s.p_bottom, label: "p bottom"}, {x: s.time, y: s.p_top, label: "p top"},
                    {x: s.time, y: s.s_bottom, label: "s bottom"}, {x: s.time, y: s.s_top, label: "s top"}],
           {xlabel: "t (d/V)", ylabel: "stress"});
      plot("c_ratio", [{x: s.time, y: ratio(s.s_bottom, s.p_bottom), label: "bottom"},
                       {x: s.time, y: ratio(s.s_top, s.p_top), label: "top"}], {xlabel: "t (d/V)", ylabel: "s/p"});
      plot("c_trap", [{x: s.time, y: s.trapped_bottom, label: "bottom"}, {x: s.time, y: s.trapped_top, label: "top"}],
           {xlabel: "t (d/V)", ylabel: "spheres"});
    } else if (s.p) {  // simple shear: the whole box's stress tensor and its contacts
      plot("c_ps", [{x: s.time, y: s.p, label: "p"}, {x: s.time, y: s.s, label: "s"}],
           {xlabel: "t (d/V)", ylabel: "stress"});
      plot("c_ratio", [{x: s.time, y: ratio(s.s, s.p), label: "box"}], {xlabel: "t (d/V)", ylabel: "s/p"});
      document.getElementById("h_trap").textContent = "contacts in the box";
      plot("c_trap", [{x: s.time, y: s.contacts, label: "contacts"}], {xlabel: "t (d/V)", ylabel: "contacts"});
    }
  }
  const pr = r.profile, e = r.ekt && r.ekt.y ? r.ekt : null;
  for (const [id, k, lab] of [["c_nu", "nu", "nu"], ["c_u", "u", "u"], ["c_Ty", "T", "T"], ["c_du", "du", "u'"]]) {
    const ser = [];
    if (pr && pr[k]) ser.push({x: pr[k], y: pr.y, xerr: pr[k + "_err"], label: "DEM"});
    if (e && e[k]) ser.push({x: e[k], y: e.y, dash: true, label: "EKT", color: "#333"});
    plot(id, ser, {xlabel: lab, ylabel: "y (d)"});
  }
  for (const id of ["c_T", "c_ps", "c_ratio", "c_trap", "c_nu", "c_u", "c_Ty", "c_du"]) if (drawn(id)) n++;
  status.dataset.drawn = n;
}

function showSweep(d) {
  const rows = d.cases.map(c => `<tr><td><a href="?case=${encodeURIComponent(c.name)}">${c.name}</a></td>` +
    `<td>${c.state}</td><td>${c.step ?? "-"}${c.target ? " / " + c.target : ""}</td><td>${fmt(c.T)}</td>` +
    `<td>${fmt(c.p_bottom)}</td><td>${fmt(c.wall_s, 3)}</td><td>${fmt(c.slip_bottom, 3)}</td>` +
    `<td>${c.eta_s ? Math.round(c.eta_s) + " s" : "-"}</td><td class="muted">${c.reason || ""}</td></tr>`).join("");
  document.getElementById("sweep").innerHTML = `<table><tr><th>case</th><th>state</th><th>step</th><th>T</th>` +
    `<th>p bottom</th><th>s/p</th><th>slip</th><th>ETA</th><th>reason</th></tr>${rows}</table>`;
  const done = d.cases.filter(c => c.state === "done").length;
  document.getElementById("summary").textContent = `sweep: ${done} / ${d.cases.length} cases done`;
  document.querySelector("#bar div").style.width = (100 * done / Math.max(1, d.cases.length)).toFixed(1) + "%";
  status.dataset.drawn = d.cases.length;
}

async function tick() {
  try {
    const info = await (await fetch("/api/info")).json();
    if (info.kind === "sweep" && !caseName) {
      document.getElementById("title").textContent = `taichi-shear sweep: ${info.name}`;
      showSweep(await (await fetch("/api/sweep")).json());
    } else {
      const r = await (await fetch("/api/run?case=" + encodeURIComponent(caseName))).json();
      if (r.error) document.getElementById("summary").textContent = r.error; else showRun(r);
    }
  } catch (err) {
    errors += 1; status.dataset.errors = errors;
    document.getElementById("summary").textContent = "lost the server: " + err;
  }
  setTimeout(tick, POLL_MS);
}
tick();
</script>
</body></html>
""".replace("__POLL_MS__", str(POLL_MS))
