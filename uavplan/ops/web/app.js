// uavplan's operator map (uavplan/ops/webmap.py serves it). Read-only: it draws /state.json and the /events stream.
"use strict";

(function () {
  const params = new URLSearchParams(location.search);
  const token = params.get("token");
  const q = token ? "?token=" + encodeURIComponent(token) : "";
  const COLOURS = { ok: "#43a047", due: "#fb8c00", overdue: "#e53935", unserved: "#9e9e9e" };

  const map = L.map("map", { zoomControl: true, attributionControl: false, preferCanvas: false, zoomSnap: 0.25 });
  L.control.scale({ imperial: false, position: "bottomleft" }).addTo(map);
  const North = L.Control.extend({
    options: { position: "topright" },
    onAdd: function () {
      const d = L.DomUtil.create("div", "north");
      d.innerHTML = "&#9650;<br>N";
      d.title = "north is up";
      return d;
    },
  });
  new North().addTo(map);
  const Coords = L.Control.extend({
    options: { position: "bottomright" },
    onAdd: function () {
      this._div = L.DomUtil.create("div", "coords");
      this._div.textContent = "";
      return this._div;
    },
  });
  const coords = new Coords().addTo(map);
  map.on("mousemove", (e) => {
    coords._div.textContent = e.latlng.lat.toFixed(6) + ", " + e.latlng.lng.toFixed(6);
  });

  const layers = { plan: L.layerGroup().addTo(map), vehicles: L.layerGroup().addTo(map) };
  let tileLayer = null;
  let drawnMap = null;
  let siteMarkers = {};
  let vehicleMarkers = {};
  let lastState = null;
  let sortKey = "site";
  let sortDir = 1;

  function fmt(v, digits) {
    if (v === null || v === undefined || Number.isNaN(v)) return "–";
    return typeof v === "number" ? v.toFixed(digits === undefined ? 0 : digits) : String(v);
  }

  function mark(layer, attrs) {
    const el = layer.getElement ? layer.getElement() : null;
    if (el) for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, v);
  }

  function drawMap(m, tiles) {
    layers.plan.clearLayers();
    siteMarkers = {};
    if (tiles && !tileLayer) tileLayer = L.tileLayer(tiles, { maxZoom: 22 }).addTo(map);
    // The view first: Leaflet creates a layer's element only once the map has one.
    const bounds = L.latLngBounds([[m.base.lat, m.base.lon]]);
    for (const b of m.bases || []) bounds.extend([b.lat, b.lon]);
    for (const s of m.sites) bounds.extend([s.lat, s.lon]);
    for (const r of m.routes) for (const p of r.points) bounds.extend(p);
    for (const z of m.zones) if (z.kind === "keep-in" && z.polygon) for (const p of z.polygon) bounds.extend(p);
    if (!map._loaded) map.fitBounds(bounds.pad(0.08));
    for (const z of m.zones) {
      const keepOut = z.kind === "keep-out";
      const style = keepOut
        ? { color: "#c62828", weight: 2, fillColor: "#e53935", fillOpacity: 0.25, className: "zone" }
        : { color: "#2e7d32", weight: 2, dashArray: "6 4", fill: false, className: "zone" };
      const shape = z.circle
        ? L.circle([z.circle.lat, z.circle.lon], Object.assign({ radius: z.circle.radius_m }, style))
        : L.polygon(z.polygon, style);
      shape.bindTooltip(z.kind + " zone " + z.name + " (margin " + z.margin_m + " m)");
      shape.addTo(layers.plan);
      mark(shape, { "data-zone": z.name, "data-kind": z.kind });
    }
    for (const r of m.routes) {
      const line = L.polyline(r.points, { color: r.colour, weight: 3, opacity: 0.85, className: "route" });
      line.bindTooltip("UAV " + r.uav + ": " + r.route.join(" → "));
      line.addTo(layers.plan);
      mark(line, { "data-uav": String(r.uav), "data-feasible": String(r.feasible) });
    }
    for (const r of m.rally) {
      const icon = L.divIcon({ className: "rally", html: "&#9651;", iconSize: [16, 16] });
      const mk = L.marker([r.lat, r.lon], { icon: icon, keyboard: false }).bindTooltip("rally point " + (r.name || "") + " " + r.alt_m + " m");
      mk.addTo(layers.plan);
      mark(mk, { "data-rally": r.name || "" });
    }
    if (m.bases) {
      drawBases(m);
    } else {
      const base = L.marker([m.base.lat, m.base.lon], {
        icon: L.divIcon({ className: "base", html: "&#8962;", iconSize: [18, 18] }),
        keyboard: false,
      }).bindTooltip("base");
      base.addTo(layers.plan);
      mark(base, { "data-base": "1" });
    }
    for (const s of m.sites) {
      const mk = L.circleMarker([s.lat, s.lon], { radius: 7, weight: 2, color: "#263238", fillOpacity: 0.95, className: "site" });
      mk.addTo(layers.plan);
      mark(mk, { "data-site": String(s.site), "data-status": "due" });
      siteMarkers[s.site] = { marker: mk, info: s };
    }
  }

  // Several bases (issue 27): each base named by its id and ringed in its UAVs' colours (innermost the first),
  // each UAV's pad a small dot in its colour.
  function drawBases(m) {
    for (const p of m.pads) {
      const r = m.routes.find((x) => x.uav === p.uav);
      const dot = L.circleMarker([p.lat, p.lon], { radius: 4, weight: 1, color: "#263238", fillColor: r ? r.colour : "#fff", fillOpacity: 1, className: "pad" });
      dot.bindTooltip("UAV " + p.uav + "'s pad at base " + p.base);
      dot.addTo(layers.plan);
      mark(dot, { "data-pad": String(p.uav), "data-pad-base": p.base });
    }
    for (const b of m.bases) {
      const rings = b.colours.map((c, k) => "0 0 0 " + 3 * (k + 1) + "px " + c).join(", ");
      const html =
        '<span class="base-mark" style="box-shadow:' + (rings || "none") + '">&#8962;</span>' +
        '<span class="base-id"></span>';
      const mk = L.marker([b.lat, b.lon], {
        icon: L.divIcon({ className: "base multi", html: html, iconSize: [20, 20] }),
        keyboard: false,
      });
      const uavs = b.uavs.length ? "UAV" + (b.uavs.length > 1 ? "s " : " ") + b.uavs.join(", ") : "no UAV";
      const places = b.max_uavs === null ? "" : ", " + b.max_uavs + " places";
      mk.bindTooltip("base " + b.id + ": " + uavs + ", swap " + b.swap_s + " s" + places);
      mk.addTo(layers.plan);
      const el = mk.getElement();
      if (el) el.querySelector(".base-id").textContent = b.id;
      mark(mk, { "data-base": b.id, "data-uavs": b.uavs.join(",") });
    }
  }

  function tooltip(info, s) {
    const name = info.name ? info.site + " " + info.name : "site " + info.site;
    let t = "<b>" + name + "</b><br>period " + fmt(info.period_s) + " s";
    if (s.last_visit_t !== undefined) {
      t += "<br>last visit " + (s.since_s === null || s.since_s === undefined ? "none yet" : fmt(s.since_s) + " s ago");
      t += "<br>next visit " + (s.next_in_s === null || s.next_in_s === undefined ? "none planned" : "in " + fmt(s.next_in_s) + " s by UAV " + fmt(s.next_uav));
    } else if (info.planned_revisit_s !== null) {
      t += "<br>planned longest revisit " + fmt(info.planned_revisit_s) + " s (UAV " + fmt(info.uav) + ")";
    }
    return t + "<br>status " + s.status;
  }

  function drawSites(st) {
    const byId = {};
    for (const s of st.sites) byId[s.site] = s;
    for (const [id, sm] of Object.entries(siteMarkers)) {
      const s = byId[id] || { status: "unserved" };
      sm.marker.setStyle({ fillColor: COLOURS[s.status] || "#9e9e9e" });
      mark(sm.marker, { "data-status": s.status });
      sm.marker.bindTooltip(tooltip(sm.info, s));
    }
    const rows = st.sites.map((s) => Object.assign({}, siteMarkers[s.site] ? siteMarkers[s.site].info : {}, s));
    rows.sort((a, b) => {
      const x = a[sortKey], y = b[sortKey];
      if (x === y) return a.site - b.site;
      if (x === null || x === undefined) return 1;
      if (y === null || y === undefined) return -1;
      return (x < y ? -1 : 1) * sortDir;
    });
    const body = document.querySelector("#sites tbody");
    body.replaceChildren(
      ...rows.map((s) => {
        const tr = document.createElement("tr");
        tr.dataset.siteRow = String(s.site);
        tr.dataset.status = s.status;
        for (const v of [s.site, s.name || "", s.status, fmt(s.since_s), fmt(s.period_s), fmt(s.next_in_s), fmt(s.next_uav)]) {
          const td = document.createElement("td");
          td.textContent = v;
          tr.appendChild(td);
        }
        return tr;
      })
    );
  }

  function drawVehicles(st) {
    const seen = new Set();
    const body = document.querySelector("#vehicles tbody");
    body.replaceChildren();
    for (const v of st.vehicles) {
      seen.add(v.uav);
      const tr = document.createElement("tr");
      tr.dataset.uav = String(v.uav);
      tr.dataset.state = v.state;
      for (const x of [v.uav, v.state, v.battery_pct === null ? "–" : v.battery_pct + " %", v.mode || "–", fmt(v.next_site)]) {
        const td = document.createElement("td");
        td.textContent = x;
        tr.appendChild(td);
      }
      body.appendChild(tr);
      if (v.lat === null || v.lat === undefined) continue;
      const colour = (drawnMap && (drawnMap.routes.find((r) => r.uav === v.uav) || {}).colour) || "#000";
      const rot = (v.heading_deg === null || v.heading_deg === undefined ? 0 : v.heading_deg) - 90;
      const html = '<span style="color:' + colour + ";transform:rotate(" + rot + 'deg)">&#10148;</span>';
      let mk = vehicleMarkers[v.uav];
      const icon = L.divIcon({ className: "uav-icon", html: html, iconSize: [22, 22] });
      if (!mk) {
        mk = L.marker([v.lat, v.lon], { icon: icon, keyboard: false, zIndexOffset: 1000 }).addTo(layers.vehicles);
        vehicleMarkers[v.uav] = mk;
      } else {
        mk.setLatLng([v.lat, v.lon]);
        mk.setIcon(icon);
      }
      mk.bindTooltip("UAV " + v.uav + ": " + v.state + ", battery " + (v.battery_pct === null ? "–" : v.battery_pct + " %") + ", alt " + fmt(v.alt_m) + " m, " + (v.mode || ""));
      mark(mk, { "data-vehicle": String(v.uav), "data-state": v.state });
    }
    for (const [uav, mk] of Object.entries(vehicleMarkers)) {
      if (!seen.has(Number(uav))) {
        layers.vehicles.removeLayer(mk);
        delete vehicleMarkers[uav];
      }
    }
  }

  function drawAlarms(st) {
    const ul = document.getElementById("alarms");
    if (!st.alarms.length) {
      ul.innerHTML = '<li class="none">none</li>';
    } else {
      ul.replaceChildren(
        ...st.alarms.map((a) => {
          const li = document.createElement("li");
          li.dataset.alarm = a.kind || "";
          li.textContent = a.message;
          return li;
        })
      );
    }
    const ol = document.getElementById("events");
    ol.replaceChildren(
      ...st.events
        .slice()
        .reverse()
        .slice(0, 20)
        .map((e) => {
          const li = document.createElement("li");
          li.textContent = (e.t === undefined ? "" : fmt(e.t) + " s ") + e.event + (e.site !== undefined ? " site " + e.site : "") + (e.uav !== undefined ? " UAV " + e.uav : "") + (e.message ? ": " + e.message : "");
          return li;
        })
    );
  }

  function apply(st) {
    lastState = st;
    const mapJson = JSON.stringify(st.map);
    if (drawnMap === null || JSON.stringify(drawnMap) !== mapJson) {
      drawnMap = st.map;
      drawMap(st.map, st.tiles);
    }
    document.getElementById("title").textContent = "uavplan: " + st.map.name;
    document.getElementById("kind").textContent = st.kind === "live" ? "live patrol" : "plan" + (st.map.feasible ? "" : " (infeasible)");
    document.getElementById("clock").textContent = st.t === null ? "" : "t = " + fmt(st.t) + " s";
    drawSites(st);
    drawVehicles(st);
    drawAlarms(st);
    document.body.dataset.version = String(st.version);
    document.body.dataset.ready = "1";
  }

  for (const th of document.querySelectorAll("#sites th[data-sort]")) {
    th.addEventListener("click", () => {
      const key = th.dataset.sort;
      sortDir = key === sortKey ? -sortDir : 1;
      sortKey = key;
      for (const o of document.querySelectorAll("#sites th")) o.classList.remove("sorted-asc", "sorted-desc");
      th.classList.add(sortDir > 0 ? "sorted-asc" : "sorted-desc");
      if (lastState) drawSites(lastState);
    });
  }

  function poll() {
    fetch("state.json" + q)
      .then((r) => r.json())
      .then(apply)
      .catch(() => {});
  }

  const link = document.getElementById("link");
  function st_kind_label() {
    return lastState && lastState.kind === "live" ? "live" : "connected";
  }
  poll();
  if (window.EventSource) {
    const es = new EventSource("events" + q);
    es.addEventListener("state", (ev) => {
      apply(JSON.parse(ev.data));
      link.dataset.link = "live";
      link.textContent = st_kind_label();
    });
    es.onerror = () => {
      link.dataset.link = "lost";
      link.textContent = "reconnecting…";
    };
  } else {
    setInterval(poll, 1000);
  }
})();
