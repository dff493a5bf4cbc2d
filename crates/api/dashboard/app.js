// The overtop dashboard: the queue, sweeps, jobs and their plots, and a form to submit a sweep.
// It reads the JSON API (`/api/v1/…`) like any client, with the token typed in above (kept in
// this tab's sessionStorage only), so the server's role rules decide what it may do.
"use strict";

const TOKEN_KEY = "overtop-token";
const POLL_MS = 2000;
const main = document.getElementById("main");
// Bumped on every navigation: a page's pending refresh stops when it is no longer shown.
let generation = 0;
// Sort column and direction of each table, kept across refreshes.
const sortState = {};
// The plot's choices per sweep, kept across refreshes.
const plotChoice = {};

// ---- The API -----------------------------------------------------------------------------

function token() {
  return sessionStorage.getItem(TOKEN_KEY) || "";
}

class ApiError extends Error {
  constructor(status, body) {
    const e = (body && body.error) || {};
    super(e.message || `HTTP ${status}`);
    this.status = status;
    this.code = e.code || "http";
    this.field = e.field || null;
  }
}

async function api(path, options = {}) {
  const headers = {};
  if (token()) headers.Authorization = "Bearer " + token();
  let body;
  if (options.json !== undefined) {
    headers["Content-Type"] = "application/json";
    body = JSON.stringify(options.json);
  }
  const r = await fetch(path, { method: options.method || "GET", headers, body, cache: "no-store" });
  if (!r.ok) {
    let parsed = null;
    try { parsed = await r.json(); } catch (_) { /* not JSON */ }
    throw new ApiError(r.status, parsed);
  }
  if (options.blob) return r.blob();
  if (r.status === 204) return null;
  return (r.headers.get("content-type") || "").includes("json") ? r.json() : r.text();
}

// Saves what `path` answers as the file `name` (fetched with the token, so it works with auth on).
async function download(path, name) {
  const blob = await api(path, { blob: true });
  const a = h("a", { href: URL.createObjectURL(blob), download: name });
  document.body.appendChild(a);
  a.click();
  setTimeout(() => { URL.revokeObjectURL(a.href); a.remove(); }, 1000);
}

// ---- DOM helpers -------------------------------------------------------------------------

function h(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat(Infinity)) {
    if (c === undefined || c === null || c === false) continue;
    e.appendChild(typeof c === "string" || typeof c === "number" ? document.createTextNode(String(c)) : c);
  }
  return e;
}

function replace(node, ...children) {
  node.replaceChildren(...children.flat(Infinity).filter((c) => c !== undefined && c !== null && c !== false));
}

function showError(e) {
  const box = document.getElementById("error");
  let text = e.message || String(e);
  if (e.status === 401) text += " — enter a token above to read this server.";
  if (e.status === 403) text += " — this token may not do that.";
  box.textContent = text;
  box.hidden = false;
}

function clearError() {
  document.getElementById("error").hidden = true;
}

function num(v, digits = 4) {
  if (v === undefined || v === null || v === "") return "";
  if (typeof v !== "number") return String(v);
  if (Number.isInteger(v)) return String(v);
  const a = Math.abs(v);
  if (a >= 1e5 || a < 1e-3) return v.toExponential(digits - 1);
  return String(Number(v.toPrecision(digits)));
}

function ago(ms, now) {
  const s = Math.max(0, ((now || Date.now()) - ms) / 1000);
  if (s < 90) return `${s.toFixed(0)} s ago`;
  if (s < 5400) return `${(s / 60).toFixed(0)} min ago`;
  return `${(s / 3600).toFixed(1)} h ago`;
}

function when(ms) {
  return ms ? new Date(ms).toLocaleString() : "";
}

function duration(s) {
  if (s === undefined || s === null) return "";
  if (s < 90) return `${s.toFixed(0)} s`;
  if (s < 5400) return `${(s / 60).toFixed(1)} min`;
  return `${(s / 3600).toFixed(1)} h`;
}

function bar(fraction, label) {
  const f = Math.max(0, Math.min(1, fraction || 0));
  // Set through the CSSOM: the page's Content-Security-Policy refuses style attributes.
  const fill = h("span", { class: "fill" });
  fill.style.width = `${(f * 100).toFixed(1)}%`;
  return h("span", { class: "progress" },
    h("span", { class: "bar", role: "progressbar", "aria-valuenow": (f * 100).toFixed(0), "aria-valuemin": 0, "aria-valuemax": 100 }, fill),
    " ", label !== undefined ? label : `${(f * 100).toFixed(0)} %`);
}

function stateBadge(state) {
  return h("span", { class: `state state-${state}` }, state);
}

// A table sorted by the column clicked last. columns: [{key, label, value(row), cell(row)?, num}]
function sortedTable(id, columns, rows, rowAttrs) {
  const s = sortState[id] || { key: null, dir: 1 };
  const col = columns.find((c) => c.key === s.key);
  const sorted = rows.slice();
  if (col) {
    sorted.sort((a, b) => {
      const x = col.value(a), y = col.value(b);
      if (x === y) return 0;
      if (x === undefined || x === null || x === "") return 1;
      if (y === undefined || y === null || y === "") return -1;
      const c = typeof x === "number" && typeof y === "number" ? x - y : String(x).localeCompare(String(y), undefined, { numeric: true });
      return c * s.dir;
    });
  }
  const table = h("table", { id },
    h("thead", {}, h("tr", {}, columns.map((c) => h("th", {
      class: "sortable", "data-key": c.key, scope: "col",
      "aria-sort": col === c ? (s.dir > 0 ? "ascending" : "descending") : false,
      onclick: () => {
        sortState[id] = { key: c.key, dir: s.key === c.key ? -s.dir : 1 };
        table.replaceWith(sortedTable(id, columns, rows, rowAttrs));
      },
    }, c.label)))),
    h("tbody", {}, sorted.map((r) => h("tr", rowAttrs ? rowAttrs(r) : {}, columns.map((c) => {
      const v = c.cell ? c.cell(r) : num(c.value(r));
      return h("td", { class: c.num ? "num" : false }, v);
    })))));
  return table;
}

// Runs `refresh` now and every POLL_MS while the page is shown and it returns true.
function poll(g, refresh) {
  const tick = async () => {
    if (g !== generation) return;
    let again = true;
    try {
      again = await refresh();
      clearError();
    } catch (e) {
      if (g === generation) showError(e);
    }
    if (again && g === generation) setTimeout(tick, POLL_MS);
  };
  return tick();
}

// ---- The queue ---------------------------------------------------------------------------

async function queuePage(g) {
  const counts = h("div", { class: "counts", id: "counts" });
  const running = h("div", { id: "running" });
  const workers = h("div", { id: "workers" });
  replace(main, h("h1", {}, "Queue"), counts, h("h2", {}, "Running jobs"), running, h("h2", {}, "Workers"), workers);
  await poll(g, async () => {
    const [q, jobs] = await Promise.all([api("/api/v1/queue"), api("/api/v1/jobs?state=running&limit=1000")]);
    replace(counts,
      h("div", { class: "count", "data-state": "total" }, h("b", {}, q.total), "jobs in all"),
      Object.entries(q.counts).map(([state, n]) =>
        h("div", { class: "count", "data-state": state }, h("b", {}, n), stateBadge(state))));
    replace(running, jobs.jobs.length === 0 ? h("p", { class: "notice" }, "No job is running.") :
      sortedTable("running-jobs", [
        { key: "id", label: "Job", value: (j) => j.id, cell: (j) => h("a", { href: `#/jobs/${j.id}` }, `#${j.id}`) },
        { key: "sweep", label: "Sweep", value: (j) => j.sweep_id, cell: (j) => j.sweep_id ? h("a", { href: `#/sweeps/${j.sweep_id}` }, `#${j.sweep_id}`) : "" },
        { key: "worker", label: "Worker", value: (j) => j.lease_owner },
        { key: "progress", label: "Progress", value: (j) => (j.progress || {}).fraction, cell: (j) => bar((j.progress || {}).fraction) },
        { key: "time", label: "Simulated", value: (j) => (j.progress || {}).time, cell: (j) => j.progress ? `${num(j.progress.time, 3)} of ${num(j.progress.end_time, 3)} s` : "" },
        { key: "eta", label: "ETA", value: (j) => (j.progress || {}).eta_seconds, cell: (j) => duration((j.progress || {}).eta_seconds) },
        { key: "started", label: "Started", value: (j) => j.started_at, cell: (j) => ago(j.started_at, q.now) },
      ], jobs.jobs, (j) => ({ "data-job": j.id })));
    replace(workers, q.workers.length === 0 ? h("p", { class: "notice" }, "No worker has registered yet.") :
      sortedTable("workers-table", [
        { key: "id", label: "Worker", value: (w) => w.id },
        { key: "host", label: "Host", value: (w) => w.host },
        { key: "pid", label: "PID", value: (w) => w.pid, num: true },
        { key: "slots", label: "Slots", value: (w) => w.slots, num: true },
        { key: "running", label: "Running", value: (w) => w.running, num: true },
        { key: "seen", label: "Last heartbeat", value: (w) => -w.last_seen, cell: (w) => {
          const silent = q.now - w.last_seen > q.lease_seconds * 1000;
          return h("span", { class: silent ? "stale" : false, title: when(w.last_seen) }, ago(w.last_seen, q.now), silent ? " (silent)" : "");
        } },
      ], q.workers));
    return true;
  });
}

// ---- Sweeps ------------------------------------------------------------------------------

async function sweepsPage(g) {
  const list = h("div", { id: "sweeps" });
  replace(main, h("h1", {}, "Sweeps"), h("p", {}, h("a", { href: "#/submit" }, "Submit a sweep")), list);
  await poll(g, async () => {
    const v = await api("/api/v1/sweeps");
    replace(list, v.sweeps.length === 0 ? h("p", { class: "notice" }, "No sweep yet.") :
      sortedTable("sweeps-table", [
        { key: "id", label: "Sweep", value: (s) => s.id, cell: (s) => h("a", { href: `#/sweeps/${s.id}` }, `#${s.id}`) },
        { key: "name", label: "Name", value: (s) => s.name },
        { key: "created", label: "Created", value: (s) => s.created_at, cell: (s) => when(s.created_at) },
        { key: "total", label: "Jobs", value: (s) => s.total, num: true },
        { key: "done", label: "Done", value: (s) => s.fraction_done, cell: (s) => bar(s.fraction_done) },
        ...["succeeded", "failed", "running", "queued", "cancelled"].map((st) => (
          { key: st, label: st, value: (s) => s.counts[st] || 0, num: true })),
      ], v.sweeps, (s) => ({ "data-sweep": s.id })));
    return true;
  });
}

// Result values shown per job: [key, label, value(result), note(result)?] (the note says where
// a value is theory's because the run could not measure it).
const RESULT_COLUMNS = [
  ["B", "B", (r) => r.overtopping.B],
  ["d", "d", (r) => r.overtopping.d],
  ["Q", "Q (m²)", (r) => r.overtopping.Q],
  ["Q_over_HL", "Q/HL", (r) => r.overtopping.Q_over_HL],
  ["Q_over_HL_ci", "Q/HL 95 %", (r) => ci(r, "Q_over_HL")],
  ["H", "H (m)", (r) => r.waves.H, (r) => (r.waves.h_measured ? "" : " (theory)")],
  ["L", "L (m)", (r) => r.waves.L, (r) => (r.waves.c_measured ? "" : " (theory)")],
  ["steepness", "H/L", (r) => r.waves.steepness],
  ["tan_theta", "tanθ", (r) => r.structure.tan_theta],
  ["max_courant", "max Courant", (r) => r.run.max_courant],
  ["left_domain", "lost", (r) => r.particles.left_domain],
  ["wall", "wall (s)", (r) => r.run.wall_seconds],
];

// The 95 % interval over a run's measured waves, as text.
function ci(r, name) {
  const s = r.overtopping.per_wave && r.overtopping.per_wave[name];
  return s && s.ci95 ? `${num(s.ci95[0], 3)} … ${num(s.ci95[1], 3)}` : "";
}

// What the plot can put on its axes: [key, label, value(row)] (row: a results row).
function plotAxes(gridKeys, rows) {
  const numeric = gridKeys.filter((k) => rows.every((r) => typeof r.parameters[k] === "number"));
  return {
    x: [
      ["steepness", "H/L", (r) => r.result && r.result.waves.steepness],
      ["tan_theta", "tanθ", (r) => r.result && r.result.structure.tan_theta],
      ["H", "H (m)", (r) => r.result && r.result.waves.H],
      ...numeric.map((k) => [`grid:${k}`, k, (r) => r.parameters[k]]),
    ],
    y: [
      // [key, label, value(row), its spread over a run's waves, its summary over replicates]
      ["Q_over_HL", "Q/HL", (r) => r.result.overtopping.Q_over_HL, "Q_over_HL", "Q_over_HL"],
      ["Q", "Q (m²)", (r) => r.result.overtopping.Q, "Q", "Q"],
      ["B", "B (particles)", (r) => r.result.overtopping.B, null, "B"],
    ],
  };
}

async function sweepPage(g, id) {
  const head = h("div", { id: "sweep-head" });
  const actions = h("div", { class: "actions" });
  const plotBox = h("div", { id: "sweep-plot" });
  const controls = h("div", { class: "controls" });
  const points = h("div", { id: "sweep-points" });
  const table = h("div", { id: "sweep-results" });
  replace(main, head, actions, h("h2", {}, "Plot"), controls, plotBox, points, h("h2", {}, "Jobs"), table);
  let built = false;
  // The plot's choices come from the address (`#/sweeps/7?x=steepness&colour=…`, a link to
  // share), else from the last visit; every change is written back to the address.
  const query = new URLSearchParams(location.hash.split("?")[1] || "");
  const choice = plotChoice[id] || (plotChoice[id] = { x: null, y: "Q_over_HL", colour: "", means: false });
  for (const k of ["x", "y", "colour"]) if (query.has(k)) choice[k] = query.get(k);
  if (query.has("means")) choice.means = query.get("means") === "1";
  const remember = () => {
    const q = new URLSearchParams({ x: choice.x, y: choice.y, colour: choice.colour, means: choice.means ? "1" : "0" });
    history.replaceState(null, "", `#/sweeps/${id}?${q}`);
  };
  let latest = null;

  const act = async (what) => {
    try {
      const v = await api(`/api/v1/sweeps/${id}/${what}`, { method: "POST", json: {} });
      actions.querySelector(".outcome").textContent = what === "retry" ? `${v.requeued} job(s) queued again` : `${v.cancelled} job(s) cancelled`;
      clearError();
      watch();
    } catch (e) {
      showError(e);
    }
  };
  replace(actions,
    h("button", { id: "csv", onclick: () => download(`/api/v1/sweeps/${id}/results.csv`, `sweep-${id}.csv`).catch(showError) }, "Download CSV"),
    may("submit") ? [
      h("button", { id: "retry", onclick: () => act("retry") }, "Retry failed and cancelled"),
      h("button", { id: "cancel", onclick: () => act("cancel") }, "Cancel the rest"),
    ] : h("span", { class: "notice" }, "A token with the submit role can retry or cancel."),
    h("span", { class: "outcome notice" }));

  const drawPlot = () => {
    if (!latest) return;
    const { rows, axes, points } = latest;
    const xAxis = axes.x.find((a) => a[0] === choice.x) || axes.x[0];
    const yAxis = axes.y.find((a) => a[0] === choice.y) || axes.y[0];
    const done = rows.filter((r) => r.result);
    // One mark per run, or with `means` one per grid point: its replicates' mean and 95 %
    // interval, at the mean x of its runs. Each item: [colour key, mark].
    let items;
    if (choice.means) {
      const byJob = new Map(done.map((r) => [r.job_id, r]));
      items = points.map((p, k) => {
        const runs = p.jobs.map((j) => byJob.get(j)).filter(Boolean);
        const xs = runs.map(xAxis[2]).filter((v) => typeof v === "number");
        const v = p.values[yAxis[4]];
        if (!v || !xs.length) return null;
        const x = xs.reduce((a, b) => a + b, 0) / xs.length;
        const [lo, hi] = v.ci95 || [null, null];
        return [choice.colour ? JSON.stringify(p.parameters[choice.colour]) : "", { x, y: v.mean, lo, hi, point: k,
          title: `${v.n} runs of ${JSON.stringify(p.parameters)}: ${yAxis[1]} ${num(v.mean)}` + (v.ci95 ? ` (${num(lo)} … ${num(hi)})` : "") }];
      }).filter(Boolean);
    } else {
      items = done.map((r) => {
        const spread = yAxis[3] && r.result.overtopping.per_wave && r.result.overtopping.per_wave[yAxis[3]];
        const [lo, hi] = spread && spread.ci95 ? spread.ci95 : [null, null];
        return [choice.colour ? JSON.stringify(r.parameters[choice.colour]) : "", { x: xAxis[2](r), y: yAxis[2](r), lo, hi, id: r.job_id,
          title: `job ${r.job_id}: ${xAxis[1]} ${num(xAxis[2](r))}, ${yAxis[1]} ${num(yAxis[2](r))}` }];
      });
    }
    items = items.filter(([, p]) => typeof p.x === "number" && typeof p.y === "number");
    const groups = new Map();
    for (const [key, mark] of items) {
      if (!groups.has(key)) groups.set(key, []);
      groups.get(key).push(mark);
    }
    const keys = [...groups.keys()].sort((a, b) => a.localeCompare(b, undefined, { numeric: true }));
    const what = choice.means ? "grid points" : "runs";
    const series = keys.map((key, k) => ({
      label: choice.colour ? `${choice.colour} = ${key}` : (items.length ? `${items.length} ${what}` : ""),
      colour: Plot.PALETTE[k % Plot.PALETTE.length],
      points: groups.get(key),
    }));
    const quantum = yAxis[0] === "Q_over_HL" && done.length ? Math.max(...done.map((r) => r.result.overtopping.quantum_Q_over_HL || 0)) : 0;
    replace(plotBox, done.length === 0 ? h("p", { class: "notice" }, "No result yet.") :
      Plot.chart({
        title: `${yAxis[1]} against ${xAxis[1]}`, xLabel: xAxis[1], yLabel: yAxis[1], yFromZero: true, series,
        band: quantum > 0 ? { y: quantum, label: "one particle per wave" } : null, width: 720, height: 420,
      }));
  };

  const select = (id, options, value, set) => h("select", { id, onchange: (e) => { set(e.target.value); remember(); drawPlot(); } },
    options.map(([k, label]) => h("option", { value: k, selected: k === value }, label)));

  const refresh = async () => {
    const [sv, res] = await Promise.all([api(`/api/v1/sweeps/${id}`), api(`/api/v1/sweeps/${id}/results`)]);
    const s = sv.sweep;
    const gridKeys = Object.keys(s.grid);
    const rows = res.results;
    replace(head,
      h("h1", {}, `Sweep #${s.id}: ${s.name}`),
      h("p", {}, bar(s.fraction_done, `${Math.round(s.fraction_done * s.total)} of ${s.total} finished`), " ",
        Object.entries(s.counts).filter(([, n]) => n > 0).map(([st, n]) => [stateBadge(st), ` ${n} `])),
      h("details", {}, h("summary", {}, "Base spec and grid"), h("pre", {}, JSON.stringify({ base: s.base_spec, grid: s.grid }, null, 2))));
    const axes = plotAxes(gridKeys, rows);
    latest = { rows, axes, points: res.points };
    const replicated = res.points.some((p) => p.jobs.length > 1);
    if (!built) {
      if (choice.x === null) choice.x = axes.x.find((a) => a[0].startsWith("grid:")) ? axes.x.find((a) => a[0].startsWith("grid:"))[0] : axes.x[0][0];
      replace(controls,
        h("label", {}, "x ", select("plot-x", axes.x, choice.x, (v) => { choice.x = v; })),
        h("label", {}, "y ", select("plot-y", axes.y, choice.y, (v) => { choice.y = v; })),
        h("label", {}, "colour by ", select("plot-colour", [["", "(nothing)"], ...gridKeys.map((k) => [k, k])], choice.colour, (v) => { choice.colour = v; })),
        replicated ? h("label", {}, h("input", { type: "checkbox", id: "plot-means", checked: choice.means,
          onchange: (e) => { choice.means = e.target.checked; remember(); drawPlot(); } }), " replicate means") : null,
        h("span", { class: "notice" }, "Error bars: the 95 % interval over a run's measured waves (runs) or over the replicates (means), where there is one."));
      built = true;
    }
    if (!replicated) choice.means = false;
    drawPlot();
    replace(points, !replicated ? null : [
      h("h2", {}, "Grid points over their replicates"),
      sortedTable("sweep-points-table", [
        ...gridKeys.filter((k) => k !== "solver.replicate").map((k) => ({ key: `p:${k}`, label: k, value: (p) => p.parameters[k] })),
        { key: "finished", label: "runs", value: (p) => p.finished, cell: (p) => `${p.finished} of ${p.jobs.length}` },
        ...["Q_over_HL", "B", "H"].flatMap((name) => [
          { key: `${name}:mean`, label: `${name} mean`, value: (p) => p.values[name] && p.values[name].mean, num: true },
          { key: `${name}:std`, label: `${name} sd`, value: (p) => p.values[name] && p.values[name].std, num: true },
        ]),
        { key: "ci", label: "Q/HL 95 %", value: (p) => p.values.Q_over_HL && p.values.Q_over_HL.ci95 && p.values.Q_over_HL.ci95[0],
          cell: (p) => p.values.Q_over_HL && p.values.Q_over_HL.ci95 ? `${num(p.values.Q_over_HL.ci95[0], 3)} … ${num(p.values.Q_over_HL.ci95[1], 3)}` : "" },
      ], res.points)]);
    replace(table, sortedTable("sweep-results-table", [
      { key: "job", label: "Job", value: (r) => r.job_id, cell: (r) => h("a", { href: `#/jobs/${r.job_id}` }, `#${r.job_id}`) },
      { key: "state", label: "State", value: (r) => r.state, cell: (r) => stateBadge(r.state) },
      ...gridKeys.map((k) => ({ key: `p:${k}`, label: k, value: (r) => r.parameters[k], num: typeof (rows[0] || { parameters: {} }).parameters[k] === "number" })),
      ...RESULT_COLUMNS.map(([key, label, f, note]) => ({ key, label, value: (r) => (r.result ? f(r.result) : undefined), num: key !== "Q_over_HL_ci",
        cell: (r) => (r.result ? num(f(r.result)) + (note ? note(r.result) : "") : "") })),
    ], rows, (r) => ({ "data-job": r.job_id })));
    return rows.some((r) => r.state === "queued" || r.state === "running");
  };
  // One refresh loop at a time: it stops once nothing is queued or running, and an action
  // starts it again.
  let looping = false;
  const watch = () => {
    if (looping) return Promise.resolve();
    looping = true;
    return poll(g, async () => {
      const again = await refresh();
      looping = again;
      return again;
    });
  };
  await watch();
}

// ---- One job -----------------------------------------------------------------------------

function parseCsv(text) {
  const lines = text.trim().split("\n");
  const header = lines[0].split(",");
  const rows = lines.slice(1).map((l) => l.split(",").map(Number));
  return { header, column: (name) => { const k = header.indexOf(name); return k < 0 ? null : rows.map((r) => r[k]); } };
}

async function seriesPlots(id) {
  const csv = parseCsv(await api(`/api/v1/jobs/${id}/artifacts/series.csv`));
  const t = csv.column("time_s");
  const line = (name, label) => {
    const v = csv.column(name);
    return v ? { label, line: true, points: t.map((x, k) => ({ x, y: v[k] })) } : null;
  };
  const gauges = [line("paddle_m", "paddle (m)"), line("eta_g1_strip_m", "η g1"), line("eta_g2_strip_m", "η g2"), line("eta_toe_strip_m", "η toe")].filter(Boolean);
  const b = line("B", "B");
  return h("div", { class: "two" },
    Plot.chart({ title: "Surface at the gauges and the paddle", xLabel: "t (s)", yLabel: "η, paddle (m)", series: gauges, width: 640, height: 340 }),
    b ? Plot.chart({ title: "Particles overtopped, B(t)", xLabel: "t (s)", yLabel: "B (particles)", series: [b], yFromZero: true, width: 480, height: 340 }) : null);
}

async function jobPage(g, id) {
  const head = h("div", { id: "job-head" });
  const body = h("div", { id: "job-body" });
  replace(main, head, body);
  let shown = null;
  await poll(g, async () => {
    const [v, ev] = await Promise.all([api(`/api/v1/jobs/${id}`), api(`/api/v1/jobs/${id}/events`)]);
    const j = v.job;
    const live = j.state === "queued" || j.state === "running";
    const p = j.progress || {};
    replace(head,
      h("h1", {}, `Job #${j.id} `, stateBadge(j.state)),
      h("p", {}, j.sweep_id ? ["Sweep ", h("a", { href: `#/sweeps/${j.sweep_id}` }, `#${j.sweep_id}`), " · "] : "",
        `attempt ${j.attempts} of ${j.max_attempts}`, j.lease_owner ? ` · worker ${j.lease_owner}` : "",
        ` · created ${when(j.created_at)}`, j.finished_at ? ` · finished ${when(j.finished_at)}` : ""),
      j.state === "running" ? h("p", {}, bar(p.fraction), ` ${num(p.time, 3)} of ${num(p.end_time, 3)} s simulated, ${p.steps || 0} steps, ETA ${duration(p.eta_seconds)}`) : null,
      j.error ? h("p", { class: "field-error" }, `${j.error_kind || "error"}: ${j.error}`) : null,
      live && may("submit") ? h("div", { class: "actions" }, h("button", { id: "job-cancel", onclick: async () => {
        try { await api(`/api/v1/jobs/${id}/cancel`, { method: "POST", json: {} }); clearError(); } catch (e) { showError(e); }
      } }, "Cancel")) : null);
    if (shown !== j.state) {
      shown = j.state;
      const parts = [];
      if (v.result) {
        const r = v.result;
        parts.push(h("h2", {}, "Result"), h("table", { id: "job-result" }, h("tbody", {},
          RESULT_COLUMNS.map(([key, label, f, note]) => h("tr", { "data-key": key }, h("th", {}, label), h("td", { class: "num" }, num(f(r)) + (note ? note(r) : "")))),
          h("tr", {}, h("th", {}, "solver"), h("td", {}, r.run.solver_version)))));
        if (r.overtopping.per_wave) {
          const w = r.overtopping.per_wave;
          parts.push(h("p", {}, `${w.waves} waves measured after ${w.skip_waves} skipped; B per wave: ${w.B.join(", ")}`));
        }
      }
      const names = (await api(`/api/v1/jobs/${id}/artifacts`)).artifacts;
      if (names.includes("series.csv")) {
        parts.push(h("h2", {}, "Series"));
        try { parts.push(await seriesPlots(id)); } catch (e) { parts.push(h("p", { class: "field-error" }, `series.csv: ${e.message}`)); }
      }
      const snaps = names.filter((n) => n.startsWith("snapshots/") && n.endsWith(".png"));
      if (snaps.length) {
        const box = h("div", { class: "snapshots" });
        parts.push(h("h2", {}, "Snapshots"), box);
        for (const n of snaps) {
          api(`/api/v1/jobs/${id}/artifacts/${n}`, { blob: true })
            .then((blob) => box.appendChild(h("figure", {}, h("img", { src: URL.createObjectURL(blob), alt: n }), h("figcaption", {}, n))))
            .catch(showError);
        }
      }
      parts.push(h("h2", {}, "Events"), h("table", { id: "job-events" },
        h("thead", {}, h("tr", {}, ["At", "From", "To", "Why", "Worker"].map((c) => h("th", {}, c)))),
        h("tbody", {}, ev.events.map((e) => h("tr", {}, h("td", {}, when(e.at)), h("td", {}, e.from_state || ""), h("td", {}, e.to_state), h("td", {}, e.reason), h("td", {}, e.worker_id || ""))))));
      if (names.length) {
        parts.push(h("h2", {}, "Artifacts"), h("ul", { id: "job-artifacts" }, names.map((n) =>
          h("li", {}, h("a", { href: "#", onclick: (e) => { e.preventDefault(); download(`/api/v1/jobs/${id}/artifacts/${n}`, n.split("/").pop()).catch(showError); } }, n)))));
      }
      parts.push(h("h2", {}, "Spec"), h("pre", { id: "job-spec" }, JSON.stringify(j.spec, null, 2)));
      if (v.result) parts.push(h("details", {}, h("summary", {}, "The whole result (JSON)"), h("pre", {}, JSON.stringify(v.result, null, 2))));
      replace(body, parts);
    }
    return live;
  });
}

// ---- Submit a sweep ----------------------------------------------------------------------

const EXAMPLE_BASE = { wave: { case: 8 }, breakwater: { kind: "reflective" }, measurement: { waves: 3 } };
const EXAMPLE_GRID = { "breakwater.toe_depth": [0.0, 0.05, 0.1] };

async function submitPage() {
  const field = (id, label, input, help) => h("div", { class: "field", "data-field": id },
    h("label", { for: `sweep-${id}` }, label), input, help ? h("div", { class: "notice" }, help) : null,
    h("div", { class: "field-error", id: `sweep-${id}-error`, hidden: true }));
  const form = h("form", { class: "submit", id: "sweep-form", novalidate: true },
    field("name", "Name", h("input", { id: "sweep-name", value: "", size: 40, placeholder: "toe depths, case 8" })),
    field("base", "Base RunSpec (JSON)", h("textarea", { id: "sweep-base", rows: 10 }, JSON.stringify(EXAMPLE_BASE, null, 2)),
      "Every job starts from this spec; see the RunSpec in the API document."),
    field("grid", "Grid (JSON: dotted field → values)", h("textarea", { id: "sweep-grid", rows: 5 }, JSON.stringify(EXAMPLE_GRID, null, 2)),
      "The jobs are the product of the lists."),
    field("replicates", "Replicates per grid point", h("input", { id: "sweep-replicates", type: "number", value: 1, min: 1, max: 100 })),
    field("priority", "Priority", h("input", { id: "sweep-priority", type: "number", value: 0, min: -1000, max: 1000 })),
    h("label", {}, h("input", { id: "sweep-cache", type: "checkbox", checked: true }), " answer grid points from the cache"),
    h("p", {}, h("button", { type: "submit", id: "sweep-submit", disabled: !may("submit") }, "Submit"),
      may("submit") ? null : h("span", { class: "notice", id: "sweep-needs-token" }, " Submitting needs a token with the submit role (above).")),
    h("div", { class: "field-error", id: "sweep-error", hidden: true }));
  const fail = (name, message) => {
    const box = document.getElementById(`sweep-${name}-error`) || document.getElementById("sweep-error");
    box.textContent = message;
    box.hidden = false;
    const input = document.getElementById(`sweep-${name}`);
    if (input) { input.classList.add("invalid"); input.setAttribute("aria-invalid", "true"); }
  };
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    form.querySelectorAll(".field-error").forEach((b) => { b.hidden = true; b.textContent = ""; });
    form.querySelectorAll(".invalid").forEach((b) => { b.classList.remove("invalid"); b.removeAttribute("aria-invalid"); });
    const parse = (name) => {
      try { return JSON.parse(document.getElementById(`sweep-${name}`).value); } catch (err) { fail(name, `not JSON: ${err.message}`); return undefined; }
    };
    const base = parse("base"), grid = parse("grid");
    if (base === undefined || grid === undefined) return;
    const body = {
      name: document.getElementById("sweep-name").value,
      base, grid,
      replicates: Number(document.getElementById("sweep-replicates").value),
      priority: Number(document.getElementById("sweep-priority").value),
      cache: document.getElementById("sweep-cache").checked,
    };
    try {
      const v = await api("/api/v1/sweeps", { method: "POST", json: body });
      location.hash = `#/sweeps/${v.sweep.id}`;
    } catch (err) {
      // The API names the field at fault: a grid key or `grid…`, a form field, else the base spec.
      const f = err.field || "";
      const name = ["name", "replicates", "priority"].includes(f) ? f
        : f.startsWith("grid") || (grid && typeof grid === "object" && f in grid) ? "grid"
          : f ? "base" : "error";
      fail(name, f ? `${f}: ${err.message}` : err.message);
    }
  });
  replace(main, h("h1", {}, "Submit a sweep"), form);
}

// ---- Navigation and the token ------------------------------------------------------------

const ROUTES = [
  [/^#?\/?$/, "queue", queuePage],
  [/^#\/sweeps\/?$/, "sweeps", sweepsPage],
  [/^#\/sweeps\/(\d+)(?:\?.*)?$/, "sweeps", sweepPage],
  [/^#\/jobs\/(\d+)$/, "queue", jobPage],
  [/^#\/submit$/, "submit", submitPage],
];

// Who the server says the caller is (`GET /api/v1/whoami`), read at every navigation: the
// pages show only the buttons the caller's roles allow (the API refuses the rest anyway).
let identity = null;

function may(role) {
  return !!identity && identity.may.includes(role);
}

async function navigate() {
  const g = ++generation;
  clearError();
  try {
    identity = await api("/api/v1/whoami");
  } catch (_) {
    identity = null; // the page's own reads say why
  }
  if (g !== generation) return;
  showTokenState();
  const hash = location.hash || "#/";
  const found = ROUTES.map(([re, nav, page]) => [hash.match(re), nav, page]).find(([m]) => m);
  document.querySelectorAll("nav a").forEach((a) => a.classList.toggle("current", found && a.dataset.page === found[1]));
  if (!found) {
    replace(main, h("h1", {}, "Not found"), h("p", {}, "No such page: ", h("a", { href: "#/" }, "the queue")));
    return;
  }
  const [m, , page] = found;
  page(g, ...m.slice(1)).catch(showError);
}

function showTokenState() {
  let text = token() ? "token in use" : "no token";
  if (identity && !identity.auth) text = "auth off: open to all on loopback";
  else if (identity && identity.token) text = `token “${identity.token}”: ${identity.may.join(", ") || "read"}`;
  document.getElementById("token-state").textContent = text;
}

document.getElementById("token-form").addEventListener("submit", (e) => {
  e.preventDefault();
  const input = document.getElementById("token");
  sessionStorage.setItem(TOKEN_KEY, input.value.trim());
  input.value = "";
  showTokenState();
  navigate();
});
document.getElementById("token-clear").addEventListener("click", () => {
  sessionStorage.removeItem(TOKEN_KEY);
  showTokenState();
  navigate();
});
window.addEventListener("hashchange", navigate);
showTokenState();
navigate();
