// The operator's seat (docs/ui.md): a Leaflet map of the mission frame, the fleet live from
// /api/stream (or a recorded run from /api/recording), and the controls of /api/command.
// info.kind "fleet" (status --ui) is the page with no mission: no mission layers, no pause,
// resume, abort or objectives; the origin comes with the frames, the map frames the vehicles.
"use strict";

const PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2",
  "#17becf", "#bcbd22", "#7f7f7f"];
const R_EARTH = 6371008.8;
const TRAIL_POINTS = 600;
const $ = (id) => document.getElementById(id);

const token = (() => {
  const m = location.hash.match(/token=([^&]+)/);
  if (m) { sessionStorage.setItem("gcs-token", m[1]); history.replaceState(null, "", location.pathname); }
  return sessionStorage.getItem("gcs-token");
})();
const headers = (extra) => Object.assign(token ? { "X-GCS-Token": token } : {}, extra || {});

let info, map, origin, fleet = false, framed = false;
const vehicles = new Map(); // sysid -> {marker, trail, slot, row}
const objectives = new Map(); // name -> {zone, label}
window.gcs = { frames: 0, state: null, events: [] };

function ll(n, e) {
  const lat0 = origin.lat_deg * Math.PI / 180;
  return [origin.lat_deg + (n / R_EARTH) * 180 / Math.PI,
    origin.lon_deg + (e / (R_EARTH * Math.cos(lat0))) * 180 / Math.PI];
}
function ne(latlng) {
  const lat0 = origin.lat_deg * Math.PI / 180;
  return [(latlng.lat - origin.lat_deg) * Math.PI / 180 * R_EARTH,
    (latlng.lng - origin.lon_deg) * Math.PI / 180 * R_EARTH * Math.cos(lat0)];
}
const colour = (a) => (a === null || a < 0 ? "#999" : PALETTE[a % PALETTE.length]);

async function main() {
  const r = await fetch("/api/info", { headers: headers() });
  if (!r.ok) { $("conn").textContent = `refused (${r.status}): open the URL with its #token`; return; }
  info = await r.json();
  origin = info.meta.origin || { lat_deg: 0, lon_deg: 0, alt_m: 0 };
  fleet = info.kind === "fleet";
  $("title").textContent = `${info.meta.mission} (${info.mode})`;
  if (fleet) {
    $("status").innerHTML = '<b id="count">0</b> vehicle(s) · t = <b id="time">-</b> s';
    $("vehicles").tHead.rows[0].cells[1].textContent = "life";
    setupMap(); map.setView([0, 0], 2);
  } else drawMission();
  if (info.mode === "live") {
    if (info.mission_controls !== false) $("controls").hidden = false;
    bindControls(); stream();
  }
  else { document.querySelectorAll(".live-only").forEach((e) => e.remove()); replay(); }
}

// --- the mission frame -------------------------------------------------------------------

function setupMap() {
  map = L.map("map", { zoomSnap: 0.25, attributionControl: !!info.tile_url });
  if (info.tile_url) L.tileLayer(info.tile_url, { maxZoom: 19 }).addTo(map);
  L.control.scale({ imperial: false }).addTo(map);
  const coords = L.control({ position: "bottomleft" });
  coords.onAdd = () => { const d = L.DomUtil.create("div", "coords"); d.id = "coords"; return d; };
  coords.addTo(map);
  map.on("mousemove", (ev) => {
    const [n, e] = ne(ev.latlng);
    $("coords").textContent = `N ${n.toFixed(0)} m  E ${e.toFixed(0)} m  ·  ${ev.latlng.lat.toFixed(6)}°, ${ev.latlng.lng.toFixed(6)}°`;
  });
}

function drawMission() {
  setupMap();
  const m = info.meta;
  const pts = [[0, 0], m.regroup.position_m, ...m.objectives.map((o) => o.position_m)];
  if (m.fence_m) pts.push(...m.fence_m);
  const ns = pts.map((p) => p[0]), es = pts.map((p) => p[1]);
  const pad = 800;
  const box = [Math.min(...ns) - pad, Math.min(...es) - pad, Math.max(...ns) + pad, Math.max(...es) + pad];
  map.fitBounds([ll(box[0], box[1]), ll(box[2], box[3])]);
  drawGrid(box);
  if (m.fence_m) L.polygon(m.fence_m.map((p) => ll(p[0], p[1])), { color: "#c62828", dashArray: "6 4", fill: false, weight: 2 }).addTo(map).bindTooltip("fence");
  const g = m.regroup;
  L.circle(ll(...g.position_m), { radius: g.radius_m, color: "#2e7d32", dashArray: "3 5", fill: false }).addTo(map);
  label(ll(g.position_m[0] - g.radius_m, g.position_m[1]), "regroup", "#2e7d32");
  m.objectives.forEach((o) => objective(o));
}

// no mission (status --ui): once the frames bring an origin and a position, the map frames the
// vehicles (a margin of a quarter of their spread around them, at least FLEET_PAD_M) and draws
// its grid there
const FLEET_PAD_M = 100;
function frameFleet(st) {
  const f = st.vehicles;
  const ix = f.north.map((n, i) => i).filter((i) => f.north[i] !== null && f.east[i] !== null);
  if (framed || !st.origin || !ix.length) return;
  framed = true; origin = st.origin;
  const ns = ix.map((i) => f.north[i]), es = ix.map((i) => f.east[i]);
  const spread = Math.max(Math.max(...ns) - Math.min(...ns), Math.max(...es) - Math.min(...es));
  const pad = Math.max(FLEET_PAD_M, spread / 4);
  const box = [Math.min(...ns) - pad, Math.min(...es) - pad, Math.max(...ns) + pad, Math.max(...es) + pad];
  map.fitBounds([ll(box[0], box[1]), ll(box[2], box[3])]);
  drawGrid(box);
}

function drawGrid(box) {
  const span = Math.max(box[2] - box[0], box[3] - box[1]);
  const step = [100, 200, 500, 1000, 2000, 5000, 10000].find((s) => span / s <= 14) || 20000;
  const style = { color: "#bbb", weight: 1, interactive: false };
  for (let n = Math.ceil(box[0] / step) * step; n <= box[2]; n += step) {
    L.polyline([ll(n, box[1]), ll(n, box[3])], style).addTo(map);
    const p = ll(n, box[1]);
    label(p, `N ${n} m · ${p[0].toFixed(5)}°`, null, "grid-label");
  }
  for (let e = Math.ceil(box[1] / step) * step; e <= box[3]; e += step) {
    L.polyline([ll(box[0], e), ll(box[2], e)], style).addTo(map);
    const p = ll(box[0], e);
    label(p, `E ${e} m<br>${p[1].toFixed(5)}°`, null, "grid-label");
  }
}

function label(latlng, text, col, cls) {
  const html = `<span style="color:${col || "#666"}">${text}</span>`;
  return L.marker(latlng, { interactive: false, icon: L.divIcon({ className: cls || "map-label", html, iconSize: null }) }).addTo(map);
}

function objective(o) {
  if (objectives.has(o.name)) return;
  const zone = L.circle(ll(...o.position_m), { radius: o.zone_radius_m, color: "#ef6c00", weight: 1.5, fillOpacity: 0.06 }).addTo(map);
  const mark = label(ll(...o.position_m), `◆ ${o.name} (${o.required_uavs || o.required})`, "#ef6c00");
  objectives.set(o.name, { zone, mark });
}

// --- vehicles ----------------------------------------------------------------------------

// a vehicle's name for people: its sysid, or "network/sysid" when the mission spans several
// networks (meta.labels, by the vehicle's id in meta.sysids); without a mission, the label of
// the latest frame ("link:sysid" or "network/sysid", as status's table)
const labels = new Map();
function vehicleName(id) {
  if (labels.has(id)) return labels.get(id);
  const m = info.meta, i = (m.sysids || []).indexOf(id);
  return m.labels && i >= 0 ? m.labels[i] : `${id}`;
}

function vehicle(sysid) {
  let v = vehicles.get(sysid);
  if (v) return v;
  const html = `<div class="veh" data-sysid="${sysid}"><svg viewBox="-14 -14 28 28"><circle r="12" fill="none" stroke="#000" stroke-width="2"/><path d="M0,-10 L6,8 L0,4 L-6,8 Z" stroke="#000" stroke-width="1"/></svg><span class="id">${vehicleName(sysid)}</span></div>`;
  const marker = L.marker(ll(0, 0), { icon: L.divIcon({ className: "", html, iconSize: [28, 28], iconAnchor: [14, 14] }) }).addTo(map);
  const trail = L.polyline([], { weight: 1.5, opacity: 0.8 }).addTo(map);
  const slot = L.circleMarker(ll(0, 0), { radius: 4, weight: 1, fill: false, opacity: 0.7 }).addTo(map);
  const row = document.createElement("tr");
  row.dataset.sysid = sysid;
  $("vehicles").tBodies[0].appendChild(row);
  v = { marker, trail, slot, row, el: null };
  vehicles.set(sysid, v);
  return v;
}

function showVehicle(s, i, f) {
  const v = vehicle(s);
  const n = f.north[i], e = f.east[i];
  if (n === null || e === null) return;
  const a = f.alliance[i], lead = !!f.leader[i], alive = !!f.alive[i];
  const c = colour(a);
  v.marker.setLatLng(ll(n, e));
  const el = v.marker.getElement().querySelector(".veh");
  el.dataset.alliance = a; el.classList.toggle("leader", lead && alive); el.classList.toggle("lost", !alive);
  el.querySelector("path").setAttribute("fill", c);
  el.querySelector("svg").style.transform = `rotate(${f.heading[i] || 0}deg)`;
  el.querySelector(".id").textContent = lead && alive ? `${vehicleName(s)} ★` : vehicleName(s);
  v.trail.setStyle({ color: c });
  if (f.slot_north && f.slot_north[i] !== null) {
    v.slot.setLatLng(ll(f.slot_north[i], f.slot_east[i])); v.slot.setStyle({ color: c, opacity: 0.7 });
  } else if (v.slot) v.slot.setStyle({ opacity: 0 });
}

function row(s, i, f) {
  const v = vehicle(s);
  const cells = [
    `${vehicleName(s)}${f.leader[i] ? " ★" : ""}`,
    fleet ? (f.life ? f.life[i] : "") // no alliances: the vehicle's life-cycle state
      : `<span class="swatch" style="background:${colour(f.alliance[i])}"></span> ${f.alliance[i] >= 0 ? f.alliance[i] : "–"}`,
    f.mode ? f.mode[i] : "", f.armed ? (f.armed[i] ? "yes" : "no") : "",
    f.battery_pct && f.battery_pct[i] !== null ? `${f.battery_pct[i]}%` : (f.battery_v && f.battery_v[i] ? `${f.battery_v[i]} V` : ""),
    f.link ? f.link[i] : (f.alive[i] ? "" : "lost"),
    f.alt && f.alt[i] !== null ? f.alt[i].toFixed(0) : "",
  ];
  const html = cells.map((c) => `<td>${c}</td>`).join("");
  if (v.cells !== html) {
    v.cells = html;
    const acts = info.vehicle_actions || ["release", "hold", "land", "rtl"];
    v.row.innerHTML = html + (info.mode === "live" ? `<td>${acts.map((a) => `<button data-act="${a}" data-sysid="${s}">${a}</button>`).join("")}</td>` : "");
  }
  v.row.className = f.alive[i] ? "" : "lost";
}

function showFrame(st) {
  const f = st.vehicles;
  if (fleet) {
    (f.label || []).forEach((l, i) => labels.set(f.sysid[i], l));
    frameFleet(st);
    $("count").textContent = f.sysid.length; $("time").textContent = st.time_s.toFixed(1);
  } else {
    $("phase").textContent = st.phase; $("time").textContent = st.time_s.toFixed(1);
    $("alliances").textContent = st.alliance_count; $("paused").hidden = !st.paused;
  }
  (st.objectives || []).forEach((o) => objective(o));
  f.sysid.forEach((s, i) => {
    showVehicle(s, i, f); row(s, i, f);
    const v = vehicles.get(s);
    if (f.north[i] !== null && (framed || !fleet)) {
      const pts = v.trail.getLatLngs(); pts.push(ll(f.north[i], f.east[i]));
      if (pts.length > TRAIL_POINTS) pts.splice(0, pts.length - TRAIL_POINTS);
      v.trail.setLatLngs(pts);
    }
  });
}

function addEvents(events) {
  const ol = $("events");
  for (const e of events) {
    window.gcs.events.push(e);
    const li = document.createElement("li");
    li.className = e.kind;
    li.innerHTML = `<span class="t">${Number(e.time_s).toFixed(1)} s</span> `;
    li.appendChild(document.createTextNode(e.message));
    ol.appendChild(li);
  }
  if (events.length) ol.scrollTop = ol.scrollHeight;
}

// --- live --------------------------------------------------------------------------------

async function stream() {
  for (;;) {
    try {
      const r = await fetch("/api/stream", { headers: headers() });
      if (!r.ok) { $("conn").textContent = `stream refused (${r.status})`; return; }
      $("conn").textContent = `live, ${info.rate_hz} updates/s`;
      const reader = r.body.getReader(), dec = new TextDecoder();
      let buf = "";
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        buf += dec.decode(value, { stream: true });
        let k;
        while ((k = buf.indexOf("\n\n")) >= 0) {
          const msg = buf.slice(0, k); buf = buf.slice(k + 2);
          if (!msg.startsWith("data: ")) continue;
          const d = JSON.parse(msg.slice(6));
          window.gcs.frames += 1; window.gcs.state = d.state;
          addEvents(d.events);
          if (d.state.running) showFrame(d.state);
          else if (d.state.finished) $("conn").textContent = "the mission is over";
        }
      }
    } catch (err) { /* the ground station went away: try again */ }
    $("conn").textContent = "disconnected; retrying…";
    await new Promise((ok) => setTimeout(ok, 1000));
  }
}

function ask(text, command, withForm) {
  $("confirm-text").textContent = text;
  $("objective-form").hidden = !withForm;
  $("confirm").hidden = false;
  $("confirm-yes").onclick = async () => {
    $("confirm").hidden = true;
    const body = withForm ? command() : command;
    const r = await fetch("/api/command", { method: "POST", headers: headers({ "Content-Type": "application/json" }), body: JSON.stringify(body) });
    const out = await r.json();
    toast(out.message, out.ok);
  };
  $("confirm-no").onclick = () => { $("confirm").hidden = true; };
}

function toast(text, ok) {
  const t = $("toast"); t.hidden = false; t.textContent = text; t.className = ok ? "" : "bad";
}

function bindControls() {
  $("btn-pause").onclick = () => ask("Pause: every vehicle holds, the mission clock stops.", { kind: "pause" });
  $("btn-resume").onclick = () => ask("Resume the mission.", { kind: "resume" });
  $("btn-abort-rtl").onclick = () => ask("ABORT the mission: every vehicle returns to launch.", { kind: "abort", action: "rtl" });
  $("btn-abort-land").onclick = () => ask("ABORT the mission: every vehicle lands where it is.", { kind: "abort", action: "land" });
  $("btn-objective").onclick = () => { document.body.classList.add("picking"); toast("click the map where the objective is", true); };
  map.on("click", (ev) => {
    if (!document.body.classList.contains("picking")) return;
    document.body.classList.remove("picking");
    const [n, e] = ne(ev.latlng);
    ask(`Add an objective at N ${n.toFixed(0)} m, E ${e.toFixed(0)} m (active at once).`, () => ({
      kind: "add_objective", position_m: [n, e], required_uavs: Number($("obj-required").value),
      zone_radius_m: Number($("obj-zone").value),
      task: { kind: "orbit", orbit_radius_m: Number($("obj-orbit").value), duration_s: Number($("obj-duration").value) },
    }), true);
  });
  $("vehicles").addEventListener("click", (ev) => {
    const b = ev.target.closest("button[data-act]");
    if (!b) return;
    const s = Number(b.dataset.sysid), a = b.dataset.act;
    const why = fleet ? "" : " (it leaves the formation)";
    ask(`Vehicle ${vehicleName(s)}: ${a}${why}.`, { kind: "vehicle", sysid: s, action: a });
  });
}

// --- replay ------------------------------------------------------------------------------

async function replay() {
  $("player").hidden = false;
  const rec = await (await fetch("/api/recording", { headers: headers() })).json();
  window.gcs.recording = rec;
  const steps = rec.time_s.length;
  $("conn").textContent = `replay: ${steps} steps, ${rec.time_s[steps - 1].toFixed(0)} s`;
  const slider = $("slider"); slider.max = Math.max(0, steps - 1);
  let playing = false, last = null, t = 0;
  const frameAt = (k) => {
    const f = { sysid: rec.sysids, north: [], east: [], alt: [], heading: [], alliance: [], leader: [], alive: [] };
    rec.sysids.forEach((s, i) => {
      f.north.push(rec.north[i][k]); f.east.push(rec.east[i][k]); f.alt.push(rec.alt[i][k]);
      f.heading.push((Math.atan2(rec.ve[i][k], rec.vn[i][k]) * 180) / Math.PI);
      f.alliance.push(rec.alliance[i][k]); f.leader.push(rec.leader[i][k] > 0); f.alive.push(rec.alive[i][k] > 0);
    });
    return f;
  };
  const show = (k) => {
    const f = frameAt(k);
    $("phase").textContent = rec.phase[k]; $("time").textContent = rec.time_s[k].toFixed(1);
    $("alliances").textContent = rec.alliance_count[k];
    rec.sysids.forEach((s, i) => {
      showVehicle(s, i, f); row(s, i, f);
      const pts = [];
      for (let j = 0; j <= k; j++) if (rec.north[i][j] !== null) pts.push(ll(rec.north[i][j], rec.east[i][j]));
      vehicles.get(s).trail.setLatLngs(pts);
    });
    $("events").innerHTML = ""; window.gcs.events = [];
    addEvents(rec.events.filter((e) => e.time_s <= rec.time_s[k]));
    window.gcs.step = k;
  };
  slider.oninput = () => { t = rec.time_s[Number(slider.value)]; show(Number(slider.value)); };
  $("btn-play").onclick = () => { playing = !playing; $("btn-play").textContent = playing ? "Pause" : "Play"; last = null; };
  const tick = (now) => {
    if (playing && last !== null) {
      t += ((now - last) / 1000) * Number($("speed").value);
      let k = Number(slider.value);
      while (k < steps - 1 && rec.time_s[k + 1] <= t) k++;
      if (k !== Number(slider.value)) { slider.value = k; show(k); }
      if (k >= steps - 1) { playing = false; $("btn-play").textContent = "Play"; }
    }
    last = now;
    requestAnimationFrame(tick);
  };
  show(0);
  requestAnimationFrame(tick);
}

main();
