// granmix explore: the page's controls, URL state, plot and DSMC check.
// All physics is on the server (/api/curve, /api/dsmc); this file only reads the
// controls into the URL query of the command line's names and draws the answer.
"use strict";

const $ = (id) => document.getElementById(id);
const page = Array.from(crypto.getRandomValues(new Uint8Array(8)),
                        (b) => b.toString(16).padStart(2, "0")).join("");
const FIELDS = ["dim", "species", "mass", "diameter", "number_density", "alpha", "chi", "packing",
                "heating", "noise", "temperature", "bath", "tracer", "power", "closure", "x", "xmin",
                "xmax", "y", "ratio", "particles", "collisions", "seed", "dsmc"];
let options = null;
let requestNumber = 0;
let lastCurve = null;
let dsmc = null;        // {query, result} of the last finished DSMC check
let job = null;         // the running job's id
let pendingTimer = null;
let changeStart = null;
window.granmix = {redraws: 0, lastRedrawMs: null, lastQuery: null};

// ------------------------------------------------------------ species rows
function speciesCount() { return $("species-rows").children.length; }

function addSpecies(mass = "1", diameter = "1", density = "1") {
  const row = document.createElement("tr");
  const n = speciesCount() + 1;
  row.innerHTML = `<td>${n}</td>` +
    `<td><input type="text" class="mass" aria-label="mass ${n}"></td>` +
    `<td><input type="text" class="diameter" aria-label="diameter ${n}"></td>` +
    `<td><input type="text" class="number_density" aria-label="number density ${n}"></td>` +
    `<td><button type="button" class="remove" title="remove species ${n}">&minus;</button></td>`;
  row.querySelector(".mass").value = mass;
  row.querySelector(".diameter").value = diameter;
  row.querySelector(".number_density").value = density;
  row.querySelector(".remove").addEventListener("click", () => {
    if (speciesCount() > 1) { row.remove(); renumber(); changed(); }
  });
  $("species-rows").appendChild(row);
}

function renumber() {
  Array.from($("species-rows").children).forEach((row, k) => {
    row.firstElementChild.textContent = String(k + 1);
  });
  speciesDependent();
}

function column(cls) {
  return Array.from($("species-rows").querySelectorAll("." + cls), (el) => el.value.trim());
}

function fillSelect(select, values, labels) {
  const keep = select.value;
  select.innerHTML = "";
  values.forEach((v, k) => {
    const opt = document.createElement("option");
    opt.value = v;
    opt.textContent = labels ? labels[k] : v;
    select.appendChild(opt);
  });
  if (values.includes(keep)) select.value = keep;
}

// The controls whose choices depend on the number of species.
function speciesDependent() {
  const n = speciesCount();
  const numbers = Array.from({length: n}, (_, k) => String(k + 1));
  fillSelect($("bath"), numbers);
  fillSelect($("tracer"), numbers);
  const pairs = [];
  for (let i = 1; i <= n; i++) for (let j = i; j <= n; j++) pairs.push(`${i}${j}`);
  const box = $("alpha-pairs");
  const old = {};
  box.querySelectorAll("input").forEach((el) => { old[el.dataset.pair] = el.value; });
  box.innerHTML = "";
  for (const p of pairs) {
    const label = document.createElement("label");
    label.innerHTML = `&alpha;<sub>${p}</sub> `;
    const input = document.createElement("input");
    input.type = "text"; input.size = 6; input.id = `alpha${p}`; input.dataset.pair = p;
    input.value = old[p] !== undefined ? old[p] : ($("alpha").value || "1");
    label.appendChild(input);
    box.appendChild(label);
  }
  const axes = Object.keys(options.axes);
  fillSelect($("x"), axes.concat(pairs.map((p) => "alpha" + p)),
             axes.map((a) => options.axes[a]).concat(pairs.map((p) => "alpha_" + p)));
  const ratios = [];
  for (let i = 1; i <= n; i++) for (let j = 1; j <= n; j++) if (i !== j) ratios.push(`${i}${j}`);
  fillSelect($("ratio"), ratios, ratios.map((r) => `T${r[0]}/T${r[1]}`));
}

function showHeatingFields() {
  const h = $("heating").value;
  document.querySelectorAll("[class*='for-']").forEach((el) => {
    el.classList.toggle("hidden", !el.classList.contains("for-" + h));
  });
  const pairs = $("alpha-mode").value === "pairs";
  $("alpha-one").classList.toggle("hidden", pairs);
  $("alpha-pairs").classList.toggle("hidden", !pairs);
  $("ratio").classList.toggle("hidden", $("y").value !== "ratio");
}

// ------------------------------------------------------------ URL state
function queryFromControls() {
  const q = new URLSearchParams();
  q.set("dim", $("dim").value.trim());
  q.set("mass", column("mass").join(","));
  const diam = column("diameter"), dens = column("number_density");
  if (diam.some((v) => v !== "1")) q.set("diameter", diam.join(","));
  if (dens.some((v) => v !== "1")) q.set("number_density", dens.join(","));
  if ($("alpha-mode").value === "pairs") {
    $("alpha-pairs").querySelectorAll("input").forEach((el) => {
      q.set("alpha" + el.dataset.pair, el.value.trim());
    });
  } else {
    q.set("alpha", $("alpha").value.trim());
  }
  const h = $("heating").value;
  q.set("heating", h);
  if (h === "white-noise" && $("noise").value.trim() !== "1") q.set("noise", $("noise").value.trim());
  if (h !== "white-noise" && $("temperature").value.trim() !== "1") {
    q.set("temperature", $("temperature").value.trim());
  }
  if (h === "elastic-bath") q.set("bath", $("bath").value);
  if (h === "tracer") q.set("tracer", $("tracer").value);
  if (h === "energy-input") q.set("power", $("power").value.trim());
  if ($("chi").value !== "boltzmann") q.set("chi", $("chi").value);
  if ($("packing").value.trim()) q.set("packing", $("packing").value.trim());
  if ($("closure").value && $("closure").value !== "gaussian") q.set("closure", $("closure").value);
  q.set("x", $("x").value);
  if ($("xmin").value.trim()) q.set("xmin", $("xmin").value.trim());
  if ($("xmax").value.trim()) q.set("xmax", $("xmax").value.trim());
  if ($("y").value !== "ratio") q.set("y", $("y").value);
  else if ($("ratio").value && $("ratio").value !== "12") q.set("ratio", $("ratio").value);
  return q;
}

function controlsFromQuery(q) {
  const split = (name) => (q.get(name) || "").split(",").map((s) => s.trim());
  const masses = q.has("mass") ? split("mass") : ["1", "1"];
  const diam = q.has("diameter") ? split("diameter") : [];
  const dens = q.has("number_density") ? split("number_density") : [];
  $("species-rows").innerHTML = "";
  masses.forEach((m, k) => addSpecies(m, diam[k] !== undefined ? diam[k] : "1",
                                      dens[k] !== undefined ? dens[k] : "1"));
  if (q.has("dim")) $("dim").value = q.get("dim");
  const pairKeys = Array.from(q.keys()).filter((k) => /^alpha\d\d$/.test(k));
  $("alpha-mode").value = pairKeys.length ? "pairs" : "one";
  if (q.has("alpha")) $("alpha").value = q.get("alpha");
  for (const name of ["heating", "chi", "closure"]) if (q.has(name)) $(name).value = q.get(name);
  for (const name of ["noise", "temperature", "power", "packing", "xmin", "xmax"]) {
    if (q.has(name)) $(name).value = q.get(name);
  }
  speciesDependent();
  for (const k of pairKeys) { const el = $(k); if (el) el.value = q.get(k); }
  for (const name of ["bath", "tracer", "x", "y", "ratio"]) if (q.has(name)) setChoice(name, q.get(name));
  if (!q.has("x") && pairKeys.length) $("x").value = speciesCount() > 1 ? "alpha12" : "alpha11";
  showHeatingFields();
}

// A select takes a value it does not offer (from a URL) as an extra option, so that
// the server names the problem next to it instead of the page dropping it.
function setChoice(id, value) {
  const select = $(id);
  if (!Array.from(select.options).some((o) => o.value === value)) {
    const opt = document.createElement("option");
    opt.value = value; opt.textContent = value;
    select.appendChild(opt);
  }
  select.value = value;
}

// The query as text, commas left as they are (mass=1,3.6 as on the command line).
function queryText(q) { return q.toString().replace(/%2C/gi, ","); }

// ------------------------------------------------------------ errors
function clearErrors() {
  for (const f of FIELDS) { const el = $("error-" + f); if (el) el.textContent = ""; }
  document.querySelectorAll(".invalid").forEach((el) => el.classList.remove("invalid"));
}

function controlsOf(field) {
  if (["mass", "diameter", "number_density"].includes(field)) {
    return Array.from($("species-rows").querySelectorAll("." + field));
  }
  if (field === "alpha") {
    return $("alpha-mode").value === "pairs" ? Array.from($("alpha-pairs").querySelectorAll("input"))
                                             : [$("alpha")];
  }
  const el = $(field);
  return el ? [el] : [];
}

function showErrors(errors) {
  for (const [field, message] of Object.entries(errors)) {
    const el = $("error-" + field) || $("error-species");
    el.textContent = message;
    controlsOf(field).forEach((c) => c.classList.add("invalid"));
  }
}

// ------------------------------------------------------------ the curve
function changed() {
  changeStart = performance.now();
  clearTimeout(pendingTimer);
  pendingTimer = setTimeout(update, 10);
}

async function update() {
  const text = queryText(queryFromControls());
  history.replaceState(null, "", "?" + text);
  $("share-url").value = location.href;
  $("export-csv").href = "/api/curve.csv?" + text;
  const mine = ++requestNumber;
  let reply, body;
  try {
    reply = await fetch("/api/curve?" + text);
    body = await reply.json();
  } catch (err) {
    if (mine !== requestNumber) return;
    clearErrors();
    showErrors({species: "the server did not answer: " + err});
    return;
  }
  if (mine !== requestNumber) return;  // a newer change is on its way
  clearErrors();
  if (!body.ok) {
    showErrors(body.errors);
    $("temperature-ratio").textContent = "\u2014";
    $("point-message").textContent = Object.keys(body.errors).length > 1
      ? "fix the marked values" : "fix the marked value";
    $("plot").classList.add("stale");
    return;
  }
  lastCurve = body.curve;
  lastCurve.query = text;
  await draw();
  window.granmix.lastQuery = text;
}

function seriesColor(k) {
  return ["#1f4e9c", "#c0392b", "#2e8b57", "#8e44ad", "#d35400", "#555"][k % 6];
}

async function draw() {
  const c = lastCurve;
  const traces = c.series.map((name, k) => ({
    x: c.x, y: c.y[k], name, mode: "lines", line: {color: seriesColor(k), width: 2},
    connectgaps: false, hovertemplate: `%{x:.4g}, ${name} = %{y:.6g}<extra></extra>`,
  }));
  traces.push({
    x: c.point_y.map(() => c.point_x), y: c.point_y, name: "current point", mode: "markers",
    marker: {size: 11, color: c.point_y.map((_, k) => seriesColor(k)), symbol: "circle",
             line: {color: "#000", width: 1}},
    hovertemplate: "%{x:.6g}, %{y:.6g}<extra>current point</extra>",
  });
  const shown = dsmc && dsmc.query === c.query && c.series[0] === "T1/T2";
  if (shown) {
    traces.push({
      x: [c.point_x], y: [dsmc.result.temperature_ratio], name: "DSMC", mode: "markers",
      marker: {size: 9, color: "#000", symbol: "square-open"},
      error_y: {type: "data", array: [dsmc.result.temperature_ratio_err], visible: true,
                color: "#000", thickness: 1.5, width: 6},
    });
  }
  const layout = {
    margin: {l: 60, r: 20, t: 20, b: 50},
    xaxis: {title: {text: c.xlabel}, type: c.log_x ? "log" : "linear"},
    yaxis: {title: {text: c.ylabel}},
    legend: {orientation: "h", y: -0.2},
    showlegend: true,
  };
  // a flat curve (gamma independent of the axis) would show its rounding noise: widen it
  const finite = c.y.flat().concat(c.point_y).filter((v) => v !== null && Number.isFinite(v));
  if (finite.length) {
    const lo = Math.min(...finite), hi = Math.max(...finite);
    const mid = 0.5 * (lo + hi);
    if (hi - lo <= 1e-9 * Math.max(Math.abs(mid), 1e-300)) {
      const half = 0.05 * Math.abs(mid) || 1;
      layout.yaxis.range = [mid - half, mid + half];
    }
  }
  await Plotly.react("plot", traces, layout, {displaylogo: false, responsive: true});
  $("plot").classList.remove("stale");
  $("plot").dataset.revision = String(++window.granmix.redraws);
  $("plot").dataset.points = String(c.x.length);
  if (changeStart !== null) {
    window.granmix.lastRedrawMs = performance.now() - changeStart;
    changeStart = null;
  }
  $("temperature-ratio").textContent = c.success ? Number(c.temperature_ratio).toPrecision(6)
                                                 : "no steady state";
  $("point-message").textContent = c.success ? "" : c.message;
  const bad = c.curve_failures;
  $("curve-note").textContent = `${c.x.length} points` +
    (bad ? `; ${bad} without a steady state (left out)` : "");
}

// ------------------------------------------------------------ export and link
async function copyLink() {
  $("share-url").value = location.href;
  try {
    await navigator.clipboard.writeText(location.href);
    $("copy-status").textContent = "link copied";
  } catch (err) {
    $("share-url").select();
    $("copy-status").textContent = "link selected: press Ctrl+C";
  }
}

function exportImage(format) {
  Plotly.downloadImage("plot", {format, filename: "granmix-explore", width: 900, height: 500});
}

// ------------------------------------------------------------ DSMC
async function runDsmc() {
  clearDsmcErrors();
  const q = queryFromControls();
  const point = queryText(q);
  q.set("page", page);
  q.set("particles", $("particles").value.trim());
  q.set("collisions", $("collisions").value.trim());
  q.set("seed", $("seed").value.trim());
  const reply = await fetch("/api/dsmc?" + q.toString(), {method: "POST"});
  const body = await reply.json();
  if (!reply.ok) {
    showErrors(body.errors);
    // a problem of the point itself (a heating DSMC cannot run): said by the button too
    const elsewhere = Object.keys(body.errors).filter(
      (f) => !["particles", "collisions", "seed", "dsmc"].includes(f));
    if (elsewhere.length) $("error-dsmc").textContent = elsewhere.map((f) => body.errors[f]).join("; ");
    return;
  }
  job = body.id;
  $("dsmc-run").disabled = true;
  $("dsmc-cancel").disabled = false;
  $("dsmc-result").textContent = "running\u2026";
  follow(body, point);
}

function clearDsmcErrors() {
  for (const f of ["particles", "collisions", "seed", "dsmc"]) $("error-" + f).textContent = "";
}

async function follow(state, point) {
  while (state.state === "queued" || state.state === "running") {
    $("dsmc-progress").value = state.progress;
    $("dsmc-result").textContent = state.state === "queued" ? "waiting for the server's DSMC slot\u2026"
      : state.progress > 0 ? `running: ${(100 * state.progress).toFixed(0)} %`
      : "starting (a first run after installing compiles the DSMC kernels: a minute or two)\u2026";
    await new Promise((r) => setTimeout(r, 250));
    state = await (await fetch("/api/dsmc/" + state.id)).json();
  }
  job = null;
  $("dsmc-run").disabled = false;
  $("dsmc-cancel").disabled = true;
  $("dsmc-progress").value = state.state === "done" ? 1 : 0;
  if (state.state !== "done") {
    $("dsmc-result").textContent = `DSMC ${state.state}: ${state.message}`;
    return;
  }
  dsmc = {query: point, result: state};
  const z = state.z === null ? "n/a" : state.z.toFixed(2);
  $("dsmc-result").textContent =
    `DSMC T1/T2 = ${state.temperature_ratio.toPrecision(6)} \u00b1 ` +
    `${state.temperature_ratio_err.toPrecision(2)}, theory ` +
    `${state.theory === null ? "none" : state.theory.toPrecision(6)}, z = ${z}` +
    ` (${state.particles} particles, ${state.collisions} collisions per particle, ` +
    `seed ${state.seed}${state.cached ? ", from the cache" : ""})`;
  $("dsmc-result").dataset.z = z;
  if (lastCurve && lastCurve.query === point) await draw();
}

async function cancelDsmc() {
  if (job) await fetch("/api/dsmc/" + job, {method: "DELETE"});
}

// ------------------------------------------------------------ start
async function start() {
  options = await (await fetch("/api/options")).json();
  fillSelect($("heating"), options.heatings);
  fillSelect($("chi"), options.chi);
  fillSelect($("closure"), options.closures);
  const q = new URLSearchParams(location.search);
  controlsFromQuery(q);
  $("controls").addEventListener("input", (ev) => {
    if (ev.target.tagName !== "SELECT") changed();
  });
  $("controls").addEventListener("change", (ev) => {
    if (ev.target.tagName === "SELECT") { showHeatingFields(); changed(); }
  });
  $("add-species").addEventListener("click", () => { addSpecies(); renumber(); changed(); });
  $("alpha-mode").addEventListener("change", () => {
    // the alpha axis sets every pair: with alpha per pair, plot against one pair's
    if ($("alpha-mode").value === "pairs" && $("x").value === "alpha") $("x").value = "alpha12";
    showHeatingFields();
  });
  $("copy-link").addEventListener("click", copyLink);
  $("export-png").addEventListener("click", () => exportImage("png"));
  $("export-svg").addEventListener("click", () => exportImage("svg"));
  $("dsmc-run").addEventListener("click", runDsmc);
  $("dsmc-cancel").addEventListener("click", cancelDsmc);
  window.addEventListener("pagehide", () => {
    if (job) fetch("/api/dsmc/" + job, {method: "DELETE", keepalive: true});
  });
  await update();
}

start();
