// erpo dashboard: the page's behaviour. Plain JavaScript, no build step, nothing from elsewhere.
// Views are chosen by the URL's hash (#/jobs, #/job/ID, #/submit, #/cluster); data comes from the
// dashboard's JSON API and two server-sent-event streams (docs/DASHBOARD.md).
"use strict";

const PAGE_SIZE = 50;
const SVG_NS = "http://www.w3.org/2000/svg";

const $ = (id) => document.getElementById(id);

// --- Formatting -------------------------------------------------------------------------------

function fmtInt(n) { return n === null || n === undefined ? "–" : Number(n).toLocaleString("en-US"); }
function fmtRatio(x) { return x === null || x === undefined ? "–" : x.toFixed(4); }
function fmtRate(x) {
  if (x === null || x === undefined) return "–";
  if (x >= 1e6) return (x / 1e6).toFixed(2) + " M";
  if (x >= 1e3) return (x / 1e3).toFixed(1) + " k";
  return x.toFixed(0);
}
function fmtSeconds(s) {
  if (s === null || s === undefined) return "–";
  if (s < 60) return "≤ " + Math.ceil(s) + " s";
  if (s < 3600) return "≤ " + Math.ceil(s / 60) + " min";
  return "≤ " + (s / 3600).toFixed(1) + " h";
}
function fmtSteps(x) {
  if (x >= 1e9) return (x / 1e9) + "G";
  if (x >= 1e6) return (x / 1e6) + "M";
  if (x >= 1e3) return (x / 1e3) + "k";
  return String(x);
}

// --- The API ----------------------------------------------------------------------------------

async function getJson(url) {
  const response = await fetch(url, { headers: { Accept: "application/json" } });
  const body = await response.json().catch(() => ({ error: response.statusText }));
  if (!response.ok) throw new Error(body.error || response.statusText);
  return body;
}

// State changes are POSTs with a JSON body; the browser adds Origin and Sec-Fetch-Site, which
// the dashboard checks.
async function postJson(url, body) {
  const response = await fetch(url, {
    method: "POST",
    headers: { "Content-Type": "application/json", Accept: "application/json" },
    body: JSON.stringify(body),
  });
  const answer = await response.json().catch(() => ({ error: response.statusText }));
  if (!response.ok) throw new Error(answer.error || response.statusText);
  return answer;
}

// --- Views ------------------------------------------------------------------------------------

const views = ["jobs", "job", "submit", "cluster"];
let currentJob = null;  // the job view's state while it is shown

function route() {
  const hash = location.hash || "#/jobs";
  const [, view, id] = hash.match(/^#\/([a-z]+)(?:\/(.+))?$/) || [null, "jobs", null];
  const shown = views.includes(view) ? view : "jobs";
  for (const v of views) $("view-" + v).hidden = v !== shown;
  for (const v of ["jobs", "submit", "cluster"]) {
    $("nav-" + v).classList.toggle("active", v === shown || (v === "jobs" && shown === "job"));
  }
  if (shown !== "job" && currentJob) closeJob();
  if (shown === "jobs") loadJobsPage();
  if (shown === "job" && id) openJob(decodeURIComponent(id));
  if (shown === "submit") loadCatalogue();
  if (shown === "cluster") loadCluster();
}

// --- Jobs table -------------------------------------------------------------------------------

const jobsView = { offset: 0, state: "all", matching: 0, refetchTimer: null };
const rowCells = ["job_id", "env", "base", "state", "iteration", "env_steps", "optimality", "steps_per_second",
                  "eta_seconds"];

function cellText(key, job) {
  switch (key) {
    case "iteration": return fmtInt(job.iteration) + (job.max_iterations ? " / " + fmtInt(job.max_iterations) : "");
    case "env_steps": return fmtInt(job.env_steps);
    case "optimality": return fmtRatio(job.optimality);
    case "steps_per_second": return fmtRate(job.steps_per_second);
    case "eta_seconds": return fmtSeconds(job.eta_seconds);
    default: return job[key] || "";
  }
}

function fillRow(tr, job) {
  tr.dataset.jobId = job.job_id;
  tr.dataset.state = job.state;
  rowCells.forEach((key, i) => {
    const td = tr.children[i];
    td.textContent = cellText(key, job);
    if (key === "state") {
      td.className = "state state-" + job.state;
      td.title = job.message || "";
    }
  });
}

function newRow(job) {
  const tr = document.createElement("tr");
  rowCells.forEach((key) => {
    const td = document.createElement("td");
    if (key === "job_id") td.className = "mono";
    if (["iteration", "env_steps", "optimality", "steps_per_second", "eta_seconds"].includes(key)) td.className = "num";
    tr.appendChild(td);
  });
  fillRow(tr, job);
  tr.addEventListener("click", () => { location.hash = "#/job/" + encodeURIComponent(job.job_id); });
  return tr;
}

function showStateCounts(states) {
  const parts = Object.entries(states || {}).map(([state, n]) => n + " " + state);
  $("state-counts").textContent = parts.join(" · ");
}

async function loadJobsPage() {
  const query = new URLSearchParams({ state: jobsView.state, offset: jobsView.offset, limit: PAGE_SIZE });
  let page;
  try {
    page = await getJson("/api/jobs?" + query);
  } catch (error) {
    setStatus(error.message, false);
    return;
  }
  jobsView.matching = page.matching;
  const body = $("jobs-body");
  body.replaceChildren(...page.jobs.map(newRow));
  $("jobs-empty").hidden = page.jobs.length > 0;
  const last = Math.min(jobsView.offset + page.jobs.length, page.matching);
  $("page-info").textContent = page.matching === 0 ? "" :
    (jobsView.offset + 1) + "–" + last + " of " + fmtInt(page.matching);
  $("page-prev").disabled = jobsView.offset === 0;
  $("page-next").disabled = last >= page.matching;
  showStateCounts(page.states);
}

// Rows that changed: redrawn in place; a job the page does not show that now belongs on it
// (a new job, a state that enters or leaves the filter) makes the page load again, soon.
function onJobsChanged(rows, states) {
  showStateCounts(states);
  if ($("view-jobs").hidden) return;
  let reload = false;
  for (const job of rows) {
    const tr = document.querySelector('#jobs-body tr[data-job-id="' + CSS.escape(job.job_id) + '"]');
    const belongs = jobsView.state === "all" || job.state === jobsView.state;
    if (tr && belongs) fillRow(tr, job);
    else if (tr || belongs) reload = true;
  }
  if (reload && !jobsView.refetchTimer) {
    jobsView.refetchTimer = setTimeout(() => { jobsView.refetchTimer = null; loadJobsPage(); }, 300);
  }
}

// --- Coordinator status and cluster -----------------------------------------------------------

function setStatus(text, up) {
  const status = $("coordinator-status");
  status.textContent = text;
  status.classList.toggle("down", !up);
}

function onCluster(cluster) {
  if (cluster.reachable) {
    setStatus("coordinator " + cluster.coordinator + " · " + cluster.counters.workers + " worker" +
              (cluster.counters.workers === 1 ? "" : "s"), true);
  } else {
    setStatus(cluster.error || "coordinator not reached yet", false);
  }
  if (!$("view-cluster").hidden) showCluster(cluster);
}

function kvRows(table, pairs) {
  table.replaceChildren(...pairs.map(([key, value]) => {
    const tr = document.createElement("tr");
    const th = document.createElement("th");
    th.textContent = key;
    const td = document.createElement("td");
    td.textContent = value === null || value === undefined ? "–" : String(value);
    tr.append(th, td);
    return tr;
  }));
}

function showCluster(cluster) {
  const c = cluster.counters || {};
  const jobs = Object.entries(cluster.jobs || {}).map(([s, n]) => n + " " + s).join(", ") || "none";
  kvRows($("cluster-table"), [
    ["coordinator", cluster.coordinator],
    ["reachable", cluster.reachable ? "yes" : "no: " + (cluster.error || "not polled yet")],
    ["workers connected", c.workers],
    ["slots (leases sampled at once)", c.slots],
    ["jobs", jobs],
    ["jobs followed live", cluster.watched_jobs],
    ["leases offered", fmtInt(c.leases_offered)],
    ["leases offered again", fmtInt(c.leases_reoffered)],
    ["second copies of slow shards", fmtInt(c.leases_duplicated)],
    ["results accepted", fmtInt(c.results_accepted)],
    ["results stale (dropped)", fmtInt(c.results_stale)],
    ["results rejected", fmtInt(c.results_rejected)],
    ["iterations sampled by the coordinator", fmtInt(c.iterations_sampled_here)],
    ["ended jobs evicted from memory", fmtInt(c.jobs_evicted)],
    ["last listing", cluster.polled_unix_ms ? new Date(cluster.polled_unix_ms).toLocaleTimeString() : "–"],
  ]);
}

async function loadCluster() {
  try {
    const cluster = await getJson("/api/cluster");
    onCluster(cluster);
    showCluster(cluster);
  } catch (error) {
    setStatus(error.message, false);
  }
}

// The board's stream: row changes and the cluster after each listing, from the board's
// version before the page loads any rows, so no change falls between the two. EventSource
// reconnects by itself (with the last id seen), so a restarted dashboard is picked up again.
async function startBoardEvents() {
  let since = 0;
  try {
    since = (await getJson("/api/jobs?limit=1")).version;
  } catch (error) {
    setStatus(error.message, false);
  }
  const events = new EventSource("/api/events?since=" + since);
  events.addEventListener("jobs", (e) => { const d = JSON.parse(e.data); onJobsChanged(d.rows, d.states); });
  events.addEventListener("cluster", (e) => onCluster(JSON.parse(e.data)));
  events.onerror = () => setStatus("lost the dashboard; reconnecting…", false);
}

// --- One job ----------------------------------------------------------------------------------

function closeJob() {
  if (currentJob.events) currentJob.events.close();
  clearTimeout(currentJob.mapTimer);
  clearTimeout(currentJob.curveTimer);
  currentJob = null;
}

function showJobError(message) {
  $("job-error").textContent = message;
  $("job-error").hidden = !message;
}

const isFinal = (state) => state === "done" || state === "failed" || state === "cancelled";

function showJob(job) {
  // CancelJob answers before the job has stopped: its "running" must not undo the final event.
  if (currentJob.detail && isFinal(currentJob.detail.state) && !isFinal(job.state)) return;
  currentJob.detail = job;
  $("job-title").textContent = job.job_id;
  const badge = $("job-state");
  badge.textContent = job.state;
  badge.className = "badge state state-" + job.state;
  $("job-cancel").hidden = isFinal(job.state);
  showProgress(job);
  $("job-warning").textContent = job.warning || "";
  $("job-warning").hidden = !job.warning;
  const spec = job.spec;
  kvRows($("job-spec"), [
    ["environment", spec.env + (spec.env_is_spec_text ? " (spec text)" : "")],
    ["base", spec.base],
    ["preset", spec.preset],
    ["seed", spec.seed],
    ["exact evaluation", spec.evaluate ? "on" : "off"],
    ["overrides", Object.entries(spec.params).map(([k, v]) => k + "=" + v).join(" ") || "none"],
    ["optimal return", job.optimal_return],
    ["created", new Date(job.created_unix_ms).toLocaleString()],
  ]);
  kvRows($("job-params"), Object.entries(job.params));
  setDownloads();
}

function showProgress(job) {
  $("job-message").textContent = [
    job.message ? "stop: " + job.message : "",
    "iteration " + fmtInt(job.iteration) + " of at most " + fmtInt(job.max_iterations),
    fmtInt(job.env_steps) + " env steps",
    "optimality " + fmtRatio(job.optimality),
    job.result ? "result: " + job.result : "",
  ].filter(Boolean).join(" · ");
}

// Between the job's own answers, its newest iteration moves the progress line on.
function showIteration(point) {
  const job = currentJob.detail;
  if (!job || isFinal(job.state)) return;
  job.iteration = point.iteration + 1;
  job.env_steps = point.env_steps;
  if (point.optimality !== null) job.optimality = point.optimality;
  if (job.state === "queued") job.state = "running";
  $("job-state").textContent = job.state;
  $("job-state").className = "badge state state-" + job.state;
  showProgress(job);
}

function setDownloads() {
  const which = $("policy-which").value;
  for (const format of ["npy", "json", "csv"]) {
    const link = $("download-" + format);
    link.href = "/api/jobs/" + encodeURIComponent(currentJob.id) + "/policy." + format + "?which=" + which;
    link.download = currentJob.id + "-" + which + "." + format;
  }
}

async function openJob(id) {
  if (currentJob && currentJob.id === id) return;
  if (currentJob) closeJob();
  currentJob = { id, points: [], stepsAt: new Map(), detail: null, events: null, mapTimer: null, curveTimer: null };
  showJobError("");
  $("job-title").textContent = id;
  $("curve").replaceChildren();
  $("map").replaceChildren();
  $("map-note").textContent = "";
  try {
    showJob(await getJson("/api/jobs/" + encodeURIComponent(id)));
  } catch (error) {
    showJobError(error.message);
    return;
  }
  followJob(id);
  loadMap(id);
}

// The curve's stream: every committed iteration, then each new one, then the final job.
function followJob(id) {
  const events = new EventSource("/api/jobs/" + encodeURIComponent(id) + "/events");
  currentJob.events = events;
  events.addEventListener("iterations", (e) => {
    if (!currentJob || currentJob.id !== id) return;
    for (const point of JSON.parse(e.data)) {
      currentJob.points.push(point);
      currentJob.stepsAt.set(point.iteration, point.env_steps);
    }
    showIteration(currentJob.points[currentJob.points.length - 1]);
    scheduleCurve();
    scheduleMap(id, 3000);
  });
  events.addEventListener("job", (e) => {
    events.close();
    if (!currentJob || currentJob.id !== id) return;
    showJob(JSON.parse(e.data));
    drawCurve();
    scheduleMap(id, 0);
  });
  events.addEventListener("failure", (e) => {
    events.close();
    showJobError(JSON.parse(e.data).error);
  });
}

// The curve is redrawn at most five times a second, however fast iterations come.
function scheduleCurve() {
  if (currentJob.curveTimer) return;
  currentJob.curveTimer = setTimeout(() => {
    if (!currentJob) return;
    currentJob.curveTimer = null;
    drawCurve();
  }, 200);
}

// The map follows the policy while the job runs, at most every few seconds.
function scheduleMap(id, delay) {
  if (currentJob.mapTimer && delay > 0) return;
  clearTimeout(currentJob.mapTimer);
  currentJob.mapTimer = setTimeout(() => { if (currentJob) currentJob.mapTimer = null; loadMap(id); }, delay);
}

async function loadMap(id) {
  const response = await fetch("/api/jobs/" + encodeURIComponent(id) + "/map.svg");
  if (!currentJob || currentJob.id !== id) return;
  if (!response.ok) {
    const body = await response.json().catch(() => ({ error: response.statusText }));
    $("map").replaceChildren();
    $("map-note").textContent = body.error;
    return;
  }
  // The server draws it (erpo render --format svg's code); parsed as XML, never run.
  const doc = new DOMParser().parseFromString(await response.text(), "image/svg+xml");
  const svg = document.importNode(doc.documentElement, true);
  $("map").replaceChildren(svg);
  $("map-note").textContent = "Arrows: the most probable action of pi_train in each cell.";
}

// --- The learning curve: exact optimality and batch return against env steps (log x) ---------

function drawCurve() {
  const job = currentJob.detail;
  const points = currentJob.points.filter((p) => p.env_steps > 0);
  const width = 640, height = 360, left = 52, right = 16, top = 14, bottom = 40;
  const svg = document.createElementNS(SVG_NS, "svg");
  svg.setAttribute("viewBox", "0 0 " + width + " " + height);
  svg.setAttribute("id", "curve-svg");
  svg.dataset.points = String(currentJob.points.length);
  const add = (parent, name, attrs, text) => {
    const el = document.createElementNS(SVG_NS, name);
    for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, v);
    if (text !== undefined) el.textContent = text;
    parent.appendChild(el);
    return el;
  };
  const haveOptimum = points.some((p) => p.batch_optimality !== null);
  // y: the fraction of the optimum where there is one, else the batch return itself.
  const batchY = (p) => haveOptimum ? p.batch_optimality : p.batch_return;
  let yMin = 0, yMax = 1.02;
  // Reductions, not Math.min(...array): a long job has more points than a call takes arguments.
  const lowest = (f, start) => points.reduce((m, p) => Math.min(m, f(p)), start);
  const highest = (f, start) => points.reduce((m, p) => Math.max(m, f(p)), start);
  if (!haveOptimum) {
    yMin = lowest((p) => p.batch_return, 0);
    yMax = highest((p) => p.batch_return, 1);
  }
  const xMinRaw = points.length ? lowest((p) => p.env_steps, Infinity) : 1;
  const xMaxRaw = points.length ? highest((p) => p.env_steps, 0) : 10;
  const lx0 = Math.floor(Math.log10(xMinRaw)), lx1 = Math.max(Math.ceil(Math.log10(xMaxRaw)), lx0 + 1);
  const sx = (x) => left + (Math.log10(x) - lx0) / (lx1 - lx0) * (width - left - right);
  const sy = (y) => top + (yMax - Math.min(Math.max(y, yMin), yMax)) / (yMax - yMin) * (height - top - bottom);

  const axis = add(svg, "g", { class: "axis" });
  for (let e = lx0; e <= lx1; ++e) {
    add(svg, "line", { class: "gridline", x1: sx(10 ** e), x2: sx(10 ** e), y1: top, y2: height - bottom });
    add(axis, "text", { x: sx(10 ** e), y: height - bottom + 14, "text-anchor": "middle" }, fmtSteps(10 ** e));
  }
  const yTicks = haveOptimum ? [0, 0.25, 0.5, 0.75, 1] : [yMin, (yMin + yMax) / 2, yMax];
  for (const t of yTicks) {
    add(svg, "line", { class: "gridline", x1: left, x2: width - right, y1: sy(t), y2: sy(t) });
    add(axis, "text", { x: left - 6, y: sy(t) + 4, "text-anchor": "end" }, haveOptimum ? t.toFixed(2) : t.toPrecision(3));
  }
  add(axis, "line", { x1: left, x2: left, y1: top, y2: height - bottom });
  add(axis, "line", { x1: left, x2: width - right, y1: height - bottom, y2: height - bottom });
  add(svg, "text", { class: "curve-label", x: (left + width - right) / 2, y: height - 6, "text-anchor": "middle" },
      "env steps (log scale)");
  add(svg, "text", { class: "curve-label", x: 12, y: (top + height - bottom) / 2, "text-anchor": "middle",
                     transform: "rotate(-90 12 " + (top + height - bottom) / 2 + ")" },
      haveOptimum ? "fraction of the optimum" : "batch return");
  if (haveOptimum) {
    for (const target of [0.95, 0.99]) {
      add(svg, "line", { class: "target", x1: left, x2: width - right, y1: sy(target), y2: sy(target) });
      add(svg, "text", { class: "curve-label", x: width - right - 2, y: sy(target) - 3, "text-anchor": "end" },
          String(target));
    }
  }
  // A path of at most ~2000 vertices (every k-th point and the last): a long job's curve stays
  // quick to draw and looks the same at this size.
  const thin = (pairs) => {
    const step = Math.ceil(pairs.length / 2000);
    return step <= 1 ? pairs : pairs.filter((_, i) => i % step === 0 || i === pairs.length - 1);
  };
  const path = (pairs) => thin(pairs).map(([x, y], i) => (i ? "L" : "M") + sx(x).toFixed(1) + "," + sy(y).toFixed(1)).join("");
  const batch = points.map((p) => [p.env_steps, batchY(p)]).filter(([, y]) => y !== null);
  if (batch.length) add(svg, "path", { class: "series-batch", d: path(batch) });
  // An exact figure is of pi_train after iteration evaluated_iteration: drawn at that
  // iteration's env steps.
  const exact = [], greedy = [];
  for (const p of points) {
    const at = currentJob.stepsAt.get(p.evaluated_iteration ?? p.iteration) || p.env_steps;
    if (p.optimality !== null) exact.push([at, p.optimality]);
    if (p.greedy_optimality !== null) greedy.push([at, p.greedy_optimality]);
  }
  exact.sort((a, b) => a[0] - b[0]);
  greedy.sort((a, b) => a[0] - b[0]);
  if (greedy.length) add(svg, "path", { class: "series-greedy", d: path(greedy) });
  if (exact.length) {
    add(svg, "path", { class: "series-exact", d: path(exact), "data-points": String(exact.length) });
  }
  const legend = add(svg, "g", { class: "legend" });
  const entries = [["series-exact", "exact optimality of pi_train"],
                   ["series-batch", haveOptimum ? "batch return / optimum" : "batch return"],
                   ["series-greedy", "greedy policy's optimality"]];
  // Bottom right: a curve rises from the bottom left to the top right, so that corner is free.
  const legendLeft = width - right - 190, legendTop = height - bottom - 12 - 15 * entries.length;
  add(legend, "rect", { x: legendLeft - 6, y: legendTop, width: 190, height: 15 * entries.length + 8, fill: "#fff",
                        opacity: 0.85 });
  entries.forEach(([cls, label], i) => {
    const y = legendTop + 14 + i * 15;
    add(legend, "line", { class: cls, x1: legendLeft, x2: legendLeft + 22, y1: y - 4, y2: y - 4 });
    add(legend, "text", { x: legendLeft + 28, y }, label);
  });
  $("curve").replaceChildren(svg);
  const last = currentJob.points[currentJob.points.length - 1];
  $("curve-caption").textContent = last
    ? currentJob.points.length + " iterations; last batch return " + last.batch_return.toFixed(3) +
      " ± " + last.batch_return_ci95.toFixed(3) + " (95%)" + (job && job.optimal_return !== null
        ? "; optimum " + job.optimal_return.toFixed(3) : "")
    : "no iteration committed yet";
}

// --- Submission -------------------------------------------------------------------------------

let catalogueLoaded = false;

async function loadCatalogue() {
  if (catalogueLoaded) return;
  let list;
  try {
    list = (await getJson("/api/environments")).environments;
  } catch (error) {
    showSubmitError(error.message);
    return;
  }
  catalogueLoaded = true;
  const option = (env) => {
    const o = document.createElement("option");
    o.value = env.name;
    o.textContent = env.name + " (" + env.states + " states)";
    o.dataset.base = env.base;
    return o;
  };
  $("env-catalogue").replaceChildren(...list.filter((e) => e.base).map(option));
  $("base-catalogue").replaceChildren(...list.map(option));
  matchBase();
}

// A catalogue level's own base is the natural pi_old.
function matchBase() {
  const chosen = $("env-catalogue").selectedOptions[0];
  if (chosen && chosen.dataset.base) $("base-catalogue").value = chosen.dataset.base;
}

function showSubmitError(message) {
  $("submit-error").textContent = message;
  $("submit-error").hidden = !message;
}

function readFileBase64(input) {
  return new Promise((resolve, reject) => {
    const file = input.files[0];
    if (!file) { reject(new Error("choose a file first")); return; }
    const reader = new FileReader();
    reader.onload = () => resolve({ name: file.name, base64: reader.result.split(",", 2)[1] || "" });
    reader.onerror = () => reject(new Error("cannot read " + file.name));
    reader.readAsDataURL(file);
  });
}

function requestId() {
  const bytes = new Uint8Array(16);
  crypto.getRandomValues(bytes);
  return "dashboard-" + Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
}

async function submitForm(event) {
  event.preventDefault();
  showSubmitError("");
  $("submit-result").hidden = true;
  const button = $("submit-button");
  button.disabled = true;
  try {
    const envKind = document.querySelector('input[name="env-kind"]:checked').value;
    const baseKind = document.querySelector('input[name="base-kind"]:checked').value;
    const body = {
      env: envKind === "file" ? { file: await readFileBase64($("env-file")) } : { catalogue: $("env-catalogue").value },
      base: baseKind === "file" ? { file: await readFileBase64($("base-file")) }
          : baseKind === "policy_file" ? { policy_file: await readFileBase64($("base-policy-file")) }
          : { catalogue: $("base-catalogue").value },
      preset: $("preset").value.trim() || "default",
      set: $("overrides").value.split(/\n/).map((s) => s.trim()).filter(Boolean),
      evaluate: $("evaluate").checked,
      request_id: requestId(),
    };
    const seed = $("seed").value.trim();
    if (seed) body.seed = Number(seed);
    const answer = await postJson("/api/jobs", body);
    $("submit-result").textContent = "submitted " + answer.job_id;
    $("submit-result").hidden = false;
    location.hash = "#/job/" + encodeURIComponent(answer.job_id);
  } catch (error) {
    showSubmitError(error.message);
  } finally {
    button.disabled = false;
  }
}

async function cancelJob() {
  const button = $("job-cancel");
  button.disabled = true;
  try {
    showJob(await postJson("/api/jobs/" + encodeURIComponent(currentJob.id) + "/cancel", {}));
  } catch (error) {
    showJobError("cancel refused: " + error.message);
  } finally {
    button.disabled = false;
  }
}

// --- Start ------------------------------------------------------------------------------------

document.addEventListener("DOMContentLoaded", () => {
  $("state-filter").addEventListener("change", () => {
    jobsView.state = $("state-filter").value;
    jobsView.offset = 0;
    loadJobsPage();
  });
  $("page-prev").addEventListener("click", () => { jobsView.offset = Math.max(0, jobsView.offset - PAGE_SIZE); loadJobsPage(); });
  $("page-next").addEventListener("click", () => { jobsView.offset += PAGE_SIZE; loadJobsPage(); });
  $("env-catalogue").addEventListener("change", matchBase);
  $("submit-form").addEventListener("submit", submitForm);
  $("job-cancel").addEventListener("click", cancelJob);
  $("policy-which").addEventListener("change", setDownloads);
  window.addEventListener("hashchange", route);
  loadCluster();
  startBoardEvents().then(route);
});
