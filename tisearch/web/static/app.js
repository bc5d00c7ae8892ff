// tisearch serve: the coordinator's page. Talks to the JSON API of tisearch/web/app.py only.
"use strict";

const TOKEN = new URLSearchParams(location.search).get("token") || "";
const COLOURS = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"];
const $ = (id) => document.getElementById(id);
const state = { caseId: null, case: null, frames: null, frameJob: null, overlay: null, contours: null,
                planLayer: null, tracksLayer: null, playing: null, polls: {} };

async function api(path, opts = {}) {
  opts.headers = Object.assign({}, opts.headers || {}, TOKEN ? { "X-Tisearch-Token": TOKEN } : {});
  const r = await fetch(path, opts);
  const body = await r.json().catch(() => ({ error: `${r.status}: not JSON` }));
  if (!r.ok) throw new Error(body.error || `${r.status}`);
  return body;
}
function post(path, body) {
  return api(path, { method: "POST", headers: { "Content-Type": "application/json" },
                     body: JSON.stringify(body || {}) });
}
function fileUrl(rel, download) {
  const q = new URLSearchParams();
  if (download) q.set("download", "1");
  if (TOKEN) q.set("token", TOKEN);
  const qs = q.toString();
  return `/api/cases/${state.caseId}/files/${rel}` + (qs ? "?" + qs : "");
}
function say(text, ok) { const m = $("msg"); m.textContent = text; m.className = ok ? "ok" : ""; }

// ---- the map ----------------------------------------------------------------------------------
const map = L.map("map", { worldCopyJump: true }).setView([-31, 100], 5);
const tiles = L.tileLayer("https://tile.openstreetmap.org/{z}/{x}/{y}.png",
  { maxZoom: 12, attribution: "&copy; OpenStreetMap contributors" });
// The coastline: simplified for the opening view (a few hundred kB less to load and draw), the full
// 1:50m polygons once the map is zoomed in to LAND_FULL_ZOOM, after what the zoom came with has loaded.
const LAND_FULL_ZOOM = 7, LAND_FULL_DELAY_MS = 500;
const land = { layer: null, full: false, fullShown: false };
function showLand(path, full) {
  return api(path).then((g) => {
    if (!full && land.fullShown) return;
    const layer = L.geoJSON(g, { style: { color: "#6b6b55", weight: 1, fillColor: "#e8e4d0", fillOpacity: 1 },
                                 interactive: false }).addTo(map).bringToBack();
    if (land.layer) map.removeLayer(land.layer);
    land.layer = layer;
    land.fullShown = land.fullShown || full;
  }).catch((e) => say("basemap: " + e.message));
}
showLand("/api/basemap/land-low.geojson", false);
map.on("zoomend", () => {
  if (land.full || map.getZoom() < LAND_FULL_ZOOM) return;
  land.full = true;
  setTimeout(() => showLand("/api/basemap/land.geojson", true), LAND_FULL_DELAY_MS);
});
$("online-tiles").addEventListener("change", (e) => {
  if (e.target.checked) tiles.addTo(map).bringToBack(); else map.removeLayer(tiles);
});
// A new case's incident drawn on the map: the point of a datum or a bearing, the waypoints of a line,
// the vertices of an area or of a sightings prior, and the finds.
const clicks = { point: null, vertices: [], finds: [], layer: L.layerGroup().addTo(map) };
const KIND_HINTS = { datum: "Click the map to set the datum point.",
  line: "Click the map to add the route's waypoints, in order.",
  bearing: "Click the map to set the bearing's origin (the direction finder).",
  area: "Click the map to add the area's vertices.",
  sightings: "Click the map to add the prior's vertices, then choose 'a find' and click each find." };
const kindOf = () => ($("case-source").value.startsWith("kind:") ? $("case-source").value.slice(5) : null);
function drawClicks() {
  clicks.layer.clearLayers();
  const kind = kindOf();
  if (clicks.point && (kind === "datum" || kind === "bearing")) L.circleMarker(clicks.point, { radius: 6, color: "#000" }).addTo(clicks.layer);
  const ll = clicks.vertices.map(([lo, la]) => [la, lo]);
  if (kind === "line" && ll.length) L.polyline(ll, { color: "#000", weight: 2 }).addTo(clicks.layer);
  if ((kind === "area" || kind === "sightings") && ll.length) L.polygon(ll, { color: "#000", weight: 2, fillOpacity: 0.1 }).addTo(clicks.layer);
  for (const f of kind === "sightings" ? clicks.finds : []) L.circleMarker([f.lat, f.lon], { radius: 5, color: "#c00" }).addTo(clicks.layer);
  $("hyp-clicks").textContent = `${clicks.vertices.length} point(s)` + (kind === "sightings" ? `, ${clicks.finds.length} find(s)` : "");
}
map.on("click", (e) => {
  const kind = kindOf();
  if (!kind) return;
  const ll = e.latlng.wrap(), lon = +ll.lng.toFixed(4), lat = +ll.lat.toFixed(4);
  if (kind === "datum" || kind === "bearing") {
    clicks.point = ll;
    $("hyp-lon").value = lon; $("hyp-lat").value = lat;
  } else if (kind === "sightings" && $("hyp-click").value === "find") {
    clicks.finds.push({ lon, lat, time: $("hyp-find-time").value, error_km: parseFloat($("hyp-find-error").value) });
  } else clicks.vertices.push([lon, lat]);
  drawClicks();
});
$("clear-clicks").addEventListener("click", () => { clicks.vertices = []; clicks.finds = []; drawClicks(); });
function showKindFields() {
  const kind = kindOf();
  $("kind-fields").hidden = !kind;
  if (!kind) { clicks.layer.clearLayers(); return; }
  $("kind-hint").textContent = KIND_HINTS[kind];
  for (const el of document.querySelectorAll("#kind-fields [data-kinds]")) el.hidden = !el.dataset.kinds.split(" ").includes(kind);
  drawClicks();
}
function hypothesisBody(kind) {
  const num = (id) => ($(id).value === "" ? undefined : parseFloat($(id).value));
  const txt = (id) => $(id).value.trim() || undefined;
  const h = { kind, time_start: txt("hyp-time-start"), time_end: txt("hyp-time-end"), object: txt("hyp-object") };
  if (kind === "datum") Object.assign(h, { lon: num("hyp-lon"), lat: num("hyp-lat"), error_nm: num("hyp-error-nm") });
  if (kind === "line") Object.assign(h, { points: clicks.vertices, cross_track_nm: num("hyp-cross-nm"), speed_kn: num("hyp-speed-kn") });
  if (kind === "bearing") Object.assign(h, { lon: num("hyp-lon"), lat: num("hyp-lat"), bearing_deg: num("hyp-bearing"),
    bearing_error_deg: num("hyp-bearing-error"), range_min_nm: num("hyp-range-min"), range_max_nm: num("hyp-range-max") });
  if (kind === "area") h.polygon = clicks.vertices;
  if (kind === "sightings") Object.assign(h, { polygon: clicks.vertices, finds: clicks.finds, candidates: num("hyp-candidates") });
  return h;
}

// ---- cases ------------------------------------------------------------------------------------
async function loadScenarios() {
  const s = await api("/api/scenarios");
  const sel = $("case-source");
  for (const sc of s.scenarios) {
    const o = document.createElement("option");
    o.value = "scenario:" + sc.name; o.textContent = sc.name; o.title = sc.description;
    sel.appendChild(o);
  }
  for (const [k, label] of [["datum", "a datum point"], ["line", "a line or voyage"], ["bearing", "a bearing"],
                            ["area", "an area"], ["sightings", "sightings and finds"]]) {
    const o = document.createElement("option");
    o.value = "kind:" + k; o.textContent = `${label} (click the map), on ${s.datum_base}`;
    sel.appendChild(o);
  }
  sel.value = "scenario:demo";
  sel.addEventListener("change", showKindFields);
}
async function loadCases(select) {
  const { cases } = await api("/api/cases");
  const sel = $("case-select");
  sel.querySelectorAll("option:not([value=''])").forEach((o) => o.remove());
  for (const c of cases) {
    const o = document.createElement("option");
    o.value = c.id; o.textContent = `${c.name} (${c.source})`;
    sel.appendChild(o);
  }
  if (select) { sel.value = select; await openCase(select); }
}
$("case-select").addEventListener("change", (e) => e.target.value && openCase(e.target.value));
$("create-case").addEventListener("click", async () => {
  const src = $("case-source").value;
  const body = { name: $("case-name").value };
  if (kindOf()) { body.source = "hypothesis"; body.hypothesis = hypothesisBody(kindOf()); }
  else { body.source = "scenario"; body.scenario = src.slice(9); }
  try {
    const c = await post("/api/cases", body);
    say(`case ${c.name} created`, true);
    clicks.point = null; clicks.vertices = []; clicks.finds = []; clicks.layer.clearLayers();
    await loadCases(c.id);
    document.body.dataset.created = c.id;
  } catch (e) { say(e.message); }
});

function clearLayers() {
  for (const k of ["overlay", "contours", "planLayer", "tracksLayer"]) {
    if (state[k]) { map.removeLayer(state[k]); state[k] = null; }
  }
  state.frames = null;
  $("time-controls").hidden = true;
}

async function openCase(id) {
  clearLayers();
  state.caseId = id;
  const c = state.case = await api(`/api/cases/${id}`);
  $("case-info").textContent = `${c.scenario}: ${c.description}`;
  for (const b of ["run-drift", "run-plan", "run-compare", "upload-track", "add-group", "set-fleet", "upload-forcing",
                   "synthetic-forcing", "default-forcing", "run-fetch"]) $(b).disabled = false;
  renderFleet(c.fleet);
  renderForcing(c.forcing);
  const day = $("plan-day");
  day.innerHTML = "";
  for (const d of c.days) { const o = document.createElement("option"); o.value = o.textContent = d; day.appendChild(o); }
  renderTracks(c.tracks);
  const done = (k) => c.jobs.filter((j) => j.kind === k && j.state === "done").pop();
  if (c.splash.length) map.fitBounds(L.latLngBounds(c.splash.map(([lo, la]) => [la, lo])).pad(1.5));
  else if (c.hypotheses.length && c.hypotheses[0].lat !== null) map.setView([c.hypotheses[0].lat, c.hypotheses[0].lon], 8);
  const d = done("drift"), p = done("plan"), cmp = done("compare");
  renderStrategies();
  $("success-table").querySelector("tbody").innerHTML = "";
  $("success-curves").innerHTML = "";
  $("run-video").disabled = !cmp;
  // the drift's, the plan's and the comparison's files asked for at once: one round trip, not three
  await Promise.all([d && showDrift(d), p && showPlan(p), cmp && showCompare(cmp)]);
  renderDownloads();
  for (const j of c.jobs) if (j.state === "queued" || j.state === "running") watch(j);
}

// ---- jobs -------------------------------------------------------------------------------------
function watch(job) {
  const k = job.kind;
  $(`cancel-${k}`).disabled = false;
  $(`run-${k}`).disabled = true;
  clearInterval(state.polls[k]);
  const tick = async () => {
    let j;
    try { j = await api(`/api/cases/${job.case_id}/jobs/${job.id}`); } catch (e) { say(e.message); return; }
    $(`${k}-progress`).value = j.progress.fraction || 0;
    $(`${k}-status`).textContent = `${j.state}: ${j.progress.message || ""}` + (j.error && j.state !== "done" ? ` (${j.error})` : "");
    if (["done", "failed", "cancelled", "interrupted"].includes(j.state)) {
      clearInterval(state.polls[k]);
      $(`cancel-${k}`).disabled = true;
      $(`run-${k}`).disabled = false;
      if (j.state === "done" && j.case_id === state.caseId) {
        state.case = await api(`/api/cases/${state.caseId}`);
        if (k === "drift") await showDrift(j);
        else if (k === "plan") { await showPlan(j); renderStrategies(); }
        else if (k === "compare") await showCompare(j);
        else if (k === "fetch") await setForcing(j.params.which, jsonOpts({ job: j.id }));
        renderDownloads();
      }
      document.body.dataset[k] = j.state;
    }
  };
  state.polls[k] = setInterval(tick, 500);
  tick();
}
$("run-drift").addEventListener("click", async () => {
  try { document.body.dataset.drift = "running"; watch(await post(`/api/cases/${state.caseId}/drift`)); }
  catch (e) { say(e.message); }
});
$("run-plan").addEventListener("click", async () => {
  const searched = [...document.querySelectorAll("#track-list input:checked")].map((i) => i.value);
  try {
    document.body.dataset.plan = "running";
    watch(await post(`/api/cases/${state.caseId}/plan`, { day: $("plan-day").value, searched }));
  } catch (e) { say(e.message); document.body.dataset.plan = "failed"; }
});
for (const k of ["drift", "plan", "compare", "video", "fetch"]) {
  $(`cancel-${k}`).addEventListener("click", async () => {
    const j = state.case.jobs.filter((x) => x.kind === k).pop();
    const running = (await api(`/api/cases/${state.caseId}`)).jobs.filter((x) => x.kind === k &&
      (x.state === "running" || x.state === "queued")).pop() || j;
    try { await post(`/api/cases/${state.caseId}/jobs/${running.id}/cancel`); } catch (e) { say(e.message); }
  });
}

$("run-compare").addEventListener("click", async () => {
  const strategies = [...document.querySelectorAll("#strategy-list input:checked")].map((i) => i.value);
  try {
    document.body.dataset.compare = "running";
    watch(await post(`/api/cases/${state.caseId}/compare`,
                     { strategies, realizations: parseInt($("compare-realizations").value, 10) }));
  } catch (e) { say(e.message); document.body.dataset.compare = "failed"; }
});
$("run-video").addEventListener("click", async () => {
  const cmp = state.case.jobs.filter((j) => j.kind === "compare" && j.state === "done").pop();
  try { document.body.dataset.video = "running"; watch(await post(`/api/cases/${state.caseId}/video`, { run: cmp.id })); }
  catch (e) { say(e.message); document.body.dataset.video = "failed"; }
});

// ---- currents and wind: a file, the embedded ocean, the scenario's own or a fetch ------------
function renderForcing(f) {
  for (const w of ["currents", "wind"]) $(`forcing-${w}`).textContent = `${w}: ${f[w].source ?? "none"}`;
  const sel = $("fetch-service"), was = sel.value;
  sel.innerHTML = "";
  for (const w of ["currents", "wind"]) for (const sv of Object.keys(f[w].fetch)) {
    const o = document.createElement("option"); o.value = `${w}:${sv}`; o.textContent = `${w} from ${sv}`;
    o.dataset.command = f[w].fetch[sv]; sel.appendChild(o);
  }
  if (was) sel.value = was;
  $("fetch-command").textContent = sel.selectedOptions[0]?.dataset.command || "";
}
$("fetch-service").addEventListener("change", (e) => { $("fetch-command").textContent = e.target.selectedOptions[0].dataset.command; });
async function setForcing(which, opts) {
  try {
    const f = await api(`/api/cases/${state.caseId}/forcing/${which}`, opts);
    state.case.forcing = f; renderForcing(f);
    say(`${which}: ${f[which].source}`, true);
    document.body.dataset.forcing = "set";
  } catch (e) { say(e.message); document.body.dataset.forcing = "refused"; }
}
const jsonOpts = (body) => ({ method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
$("upload-forcing").addEventListener("click", () => {
  const f = $("forcing-file").files[0];
  if (!f) { say("choose a NetCDF file first"); return; }
  const fd = new FormData(); fd.append("file", f);
  setForcing($("forcing-which").value, { method: "POST", body: fd });
});
$("synthetic-forcing").addEventListener("click", () => setForcing($("forcing-which").value, jsonOpts({ source: "synthetic" })));
$("default-forcing").addEventListener("click", () => setForcing($("forcing-which").value, jsonOpts({ source: "default" })));
$("run-fetch").addEventListener("click", async () => {
  const [which, service] = $("fetch-service").value.split(":");
  try { document.body.dataset.fetch = "running"; watch(await post(`/api/cases/${state.caseId}/fetch`, { which, service })); }
  catch (e) { say(e.message); document.body.dataset.fetch = "failed"; }
});

// ---- the fleet: [[aircraft]] groups ----------------------------------------------------------
const GROUP_FIELDS = [["name", "text", "group"], ["base_lon_deg", "number", "base lon (°E)"],
  ["base_lat_deg", "number", "base lat (°N)"], ["cruise_speed_kmh", "number", "cruise (km/h)"],
  ["search_speed_kmh", "number", "search (km/h)"], ["endurance_h", "number", "endurance (h)"],
  ["reserve_h", "number", "reserve (h)"], ["count", "number", "aircraft"],
  ["window_start_utc", "text", "on station from (HH:MM)"], ["window_end_utc", "text", "until (HH:MM)"],
  ["sensor", ["paper-exposure", "definite-range", "inverse-cube", "visual-table"], "sensor"],
  ["sweep_width_m", "number", "sweep width (m)"], ["object_class", "text", "object (tables)"],
  ["altitude_ft", "number", "altitude (ft)"], ["visibility_nm", "number", "visibility (NM)"],
  ["weather", ["light", "moderate", "heavy"], "weather"], ["fatigue", "checkbox", "fatigue"]];
const NEW_GROUP = { name: "P-8A", base_lon_deg: 116.015, base_lat_deg: -31.66778, cruise_speed_kmh: 815,
                    search_speed_kmh: 380, endurance_h: 10, reserve_h: 0, count: 3, sensor: "paper-exposure",
                    weather: "light", fatigue: false };
function addGroup(g) {
  const fs = document.createElement("fieldset");
  fs.className = "group";
  const lg = document.createElement("legend"); lg.textContent = "[[aircraft]]"; fs.appendChild(lg);
  for (const [k, type, label] of GROUP_FIELDS) {
    const l = document.createElement("label");
    l.textContent = label + " ";
    let inp;
    if (Array.isArray(type)) {
      inp = document.createElement("select");
      for (const v of type) { const o = document.createElement("option"); o.value = o.textContent = v; inp.appendChild(o); }
      inp.value = g[k] ?? type[0];
    } else {
      inp = document.createElement("input"); inp.type = type;
      if (type === "checkbox") inp.checked = !!g[k]; else inp.value = g[k] ?? "";
      if (type === "number") inp.step = "any";
    }
    inp.dataset.key = k;
    l.appendChild(inp); fs.appendChild(l);
  }
  const rm = document.createElement("button"); rm.textContent = "Remove"; rm.type = "button";
  rm.addEventListener("click", () => fs.remove());
  fs.appendChild(rm);
  $("fleet-groups").appendChild(fs);
}
function renderFleet(f) {
  $("fleet-groups").innerHTML = "";
  for (const g of f.groups) addGroup(g);
  $("fleet-per-day").value = f.per_day.join(", ");
  const tb = $("sortie-table").querySelector("tbody");
  tb.innerHTML = "";
  for (const s of f.sorties) {
    const tr = document.createElement("tr");
    for (const v of [s.aircraft, s.group, s.transit_h, s.on_station_h, s.endurance_left_h]) {
      const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
    }
    tb.appendChild(tr);
  }
  $("fleet-status").textContent = f.groups.length ? `${f.sorties.length} aircraft at ${f.groups.length} base group(s)`
    : "the scenario's fleet (no bases): add a group to fly from bases";
}
$("add-group").addEventListener("click", () => addGroup(NEW_GROUP));
$("set-fleet").addEventListener("click", async () => {
  const aircraft = [...document.querySelectorAll("#fleet-groups fieldset")].map((fs) => {
    const g = {};
    for (const inp of fs.querySelectorAll("[data-key]")) {
      const k = inp.dataset.key;
      if (inp.type === "checkbox") g[k] = inp.checked;
      else if (inp.value === "") continue;
      else if (inp.type === "number") g[k] = k === "count" ? parseInt(inp.value, 10) : parseFloat(inp.value);
      else g[k] = inp.value;
    }
    return g;
  });
  const per_day = $("fleet-per-day").value.split(",").map((x) => parseInt(x, 10)).filter((n) => !isNaN(n));
  try {
    const c = await api(`/api/cases/${state.caseId}/fleet`, { method: "PUT", headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ aircraft, per_day: per_day.length ? per_day : undefined }) });
    state.case = c;
    renderFleet(c.fleet);
    say("fleet set", true);
    document.body.dataset.fleet = "set";
  } catch (e) { say(e.message); document.body.dataset.fleet = "refused"; }
});

// ---- compare strategies -----------------------------------------------------------------------
const DEFAULT_COMPARE = ["mdsmc", "pattern-ps"];
async function renderStrategies() {
  if (!state.strategies) state.strategies = (await api("/api/strategies")).strategies;
  const fs = $("strategy-list");
  fs.querySelectorAll("label").forEach((l) => l.remove());
  const plans = state.case.jobs.filter((j) => j.kind === "plan" && j.state === "done");
  const items = state.strategies.map((s) => [s.name, s.label, DEFAULT_COMPARE.includes(s.name)])
    .concat(plans.map((j) => [`plan:${j.id}`, `plan ${j.params.day || ""} (${j.id})`, true]));
  for (const [v, label, on] of items) {
    const l = document.createElement("label");
    l.innerHTML = `<input type="checkbox"> `;
    l.firstChild.value = v; l.firstChild.checked = on;
    l.appendChild(document.createTextNode(label));
    fs.appendChild(l);
  }
}
async function showCompare(job) {
  const c = await (await fetch(fileUrl(`jobs/${job.id}/comparison.json`))).json();
  const tb = $("success-table").querySelector("tbody");
  tb.innerHTML = "";
  const pct = (v) => (v === null || v === undefined ? "" : (100 * v).toFixed(1) + " %");
  c.strategies.forEach((s, i) => {
    const tr = document.createElement("tr");
    tr.style.color = COLOURS[i % COLOURS.length];
    for (const v of [s.label, pct(s.mean), pct(s.sem), pct(s.first_day_mean)]) {
      const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
    }
    tb.appendChild(tr);
  });
  // success over time: one polyline per strategy, 0..1 up, the run's hours across
  const svg = $("success-curves"), W = 300, H = 160, P = 20, NS = "http://www.w3.org/2000/svg";
  svg.innerHTML = "";
  const tMax = c.time_h[c.time_h.length - 1] || 1;
  const el = (name, attrs, text) => {
    const e = document.createElementNS(NS, name);
    for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
    if (text) e.textContent = text;
    svg.appendChild(e); return e;
  };
  el("rect", { x: P, y: 4, width: W - P - 4, height: H - P - 4, fill: "none", stroke: "#999" });
  el("text", { x: 2, y: 12, "font-size": 9 }, "1");
  el("text", { x: 2, y: H - P, "font-size": 9 }, "0");
  el("text", { x: W - 60, y: H - 6, "font-size": 9 }, `${tMax.toFixed(0)} h`);
  c.strategies.forEach((s, i) => {
    const pts = s.curve.map((v, k) => `${(P + (W - P - 4) * c.time_h[k] / tMax).toFixed(1)},` +
                                       `${(H - P - (H - P - 4) * v).toFixed(1)}`).join(" ");
    el("polyline", { points: pts, fill: "none", stroke: COLOURS[i % COLOURS.length], "stroke-width": 1.5,
                     "data-strategy": s.label });
  });
  $("compare-status").textContent = `${c.strategies[0].realizations} realizations: success at the end of the search`;
  $("run-video").disabled = false;
}

// ---- the drift over time ----------------------------------------------------------------------
async function showDrift(job) {
  const r = await fetch(fileUrl(`jobs/${job.id}/frames.json`));
  state.frames = await r.json();
  state.frameJob = job.id;
  const f = state.frames;
  if (state.overlay) map.removeLayer(state.overlay);
  state.overlay = L.imageOverlay(fileUrl(`jobs/${job.id}/${f.frames[0].image}`), f.bounds,
                                 { opacity: 0.85, interactive: false }).addTo(map);
  map.fitBounds(f.bounds);
  const s = $("time-slider");
  s.max = f.frames.length - 1;
  s.value = 0;
  $("time-controls").hidden = false;
  showFrame(0);
}
function showFrame(k) {
  const f = state.frames, fr = f.frames[k];
  state.overlay.setUrl(fileUrl(`jobs/${state.frameJob}/${fr.image}`));
  if (state.contours) map.removeLayer(state.contours);
  const feats = Object.entries(fr.containment).map(([q, c]) => ({ type: "Feature", properties: { q },
    geometry: { type: "MultiLineString", coordinates: c.lines } }));
  state.contours = L.geoJSON({ type: "FeatureCollection", features: feats }, {
    style: (ft) => ({ color: ft.properties.q === "0.5" ? "#ffffff" : "#00bcd4", weight: 2 }) }).addTo(map);
  const win = f.windows.find((w) => w.start <= fr.time && fr.time <= w.end);
  $("time-label").textContent = `${fr.time}` + (win ? " (search window)" : "") + ": 50% in " +
    `${fr.containment["0.5"].area_km2} km², 90% in ${fr.containment["0.9"].area_km2} km²`;
}
$("time-slider").addEventListener("input", (e) => showFrame(+e.target.value));
$("play").addEventListener("click", () => {
  if (state.playing) { clearInterval(state.playing); state.playing = null; $("play").textContent = "Play"; return; }
  $("play").textContent = "Pause";
  state.playing = setInterval(() => {
    const s = $("time-slider");
    s.value = (+s.value + 1) % (+s.max + 1);
    showFrame(+s.value);
  }, 400);
});

// ---- the plan ---------------------------------------------------------------------------------
async function showPlan(job) {
  const [geo, sum] = await Promise.all([`jobs/${job.id}/plan/plan.geojson`, `jobs/${job.id}/summary.json`].map(
    async (rel) => (await fetch(fileUrl(rel))).json()));
  if (state.planLayer) map.removeLayer(state.planLayer);
  const names = [...new Set(geo.features.map((f) => f.properties.aircraft))];
  state.planLayer = L.geoJSON(geo, {
    style: (f) => ({ color: COLOURS[names.indexOf(f.properties.aircraft) % COLOURS.length],
                     weight: f.properties.transit ? 1.5 : 2.5, dashArray: f.properties.transit ? "6 6" : null }),
    onEachFeature: (f, l) => l.bindTooltip(`${f.properties.aircraft}` + (f.properties.transit ? ` transit ${f.properties.leg}`
      : `: POS ${f.properties.expected_pos}`)),
  }).addTo(map);
  const tb = $("aircraft-table").querySelector("tbody");
  tb.innerHTML = "";
  for (const a of sum.aircraft) {
    const tr = document.createElement("tr");
    const on = a.start ? `${a.start.slice(11, 16)}..${a.end.slice(11, 16)}` : a.status;
    for (const v of [a.aircraft, on, a.length_km ?? "", a.expected_pos ?? 0,
                     a.endurance_left_h ?? "n/a"]) {
      const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
    }
    tb.appendChild(tr);
  }
  const searched = job.params.searched_names || [];
  $("plan-status").textContent = `plan for ${sum.window_start}: expected POS ${sum.expected_pos}` +
    (searched.length ? ` (after ${searched.join(", ")})` : "");
}

// ---- tracks -----------------------------------------------------------------------------------
function renderTracks(names) {
  const fs = $("track-list");
  fs.querySelectorAll("label").forEach((l) => l.remove());
  for (const n of names) {
    const l = document.createElement("label");
    l.innerHTML = `<input type="checkbox" checked> `;
    l.firstChild.value = n;
    l.appendChild(document.createTextNode(n));
    fs.appendChild(l);
  }
}
$("upload-track").addEventListener("click", async () => {
  const f = $("track-file").files[0];
  if (!f) { say("choose a GPX, GeoJSON or CSV file first"); return; }
  const fd = new FormData();
  fd.append("file", f);
  try {
    const r = await api(`/api/cases/${state.caseId}/tracks`, { method: "POST", body: fd });
    say(`uploaded ${r.name}: ${r.tracks.length} track(s)`, true);
    if (state.tracksLayer) map.removeLayer(state.tracksLayer);
    state.tracksLayer = L.geoJSON({ type: "FeatureCollection", features: r.tracks.map((t) => ({ type: "Feature",
      properties: { name: t.name }, geometry: { type: "LineString", coordinates: t.coordinates } })) },
      { style: { color: "#000", weight: 1, dashArray: "2 4" } }).addTo(map);
    state.case = await api(`/api/cases/${state.caseId}`);
    renderTracks(state.case.tracks);
    renderDownloads();
  } catch (e) { say(e.message); }
});

// ---- downloads --------------------------------------------------------------------------------
function renderDownloads() {
  const ul = $("downloads");
  ul.innerHTML = "";
  const add = (rel, label) => {
    const li = document.createElement("li"), a = document.createElement("a");
    a.href = fileUrl(rel, true); a.textContent = label; a.dataset.rel = rel;
    li.appendChild(a); ul.appendChild(li);
  };
  add("scenario.toml", "scenario.toml");
  for (const j of state.case.jobs.filter((x) => x.state === "done")) {
    for (const rel of j.files.filter((r) => !r.includes("/frames/"))) add(rel, `${j.kind} ${j.params.day || ""} ${rel.split("/").slice(2).join("/")}`);
  }
  for (const t of state.case.tracks) add(`tracks/${t}`, `track ${t}`);
}

Promise.all([loadScenarios(), loadCases()]).catch((e) => say(e.message));
