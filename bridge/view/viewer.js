// survnet viewer: draws window.SURVNET_PAYLOAD (bridge/view/payload.py) on two canvases.
// Replay: frames are decoded once from base64. Live: frames arrive over EventSource("events")
// (bridge/view/live.py) and are appended to the same store, so both modes share every drawing path.
"use strict";
(function () {
  const P = window.SURVNET_PAYLOAD;
  const UAV_COLOUR = "#d6006f";   // used by nothing else, so tests can find UAVs by pixel colour
  const CURSOR_COLOUR = "#ff2000";
  const PALETTE = ["#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#17becf", "#bcbd22",
                   "#e377c2", "#7f7f7f", "#393b79"];
  const OTHER = "#b0b0b0";        // components beyond the palette
  const MARGIN = 24;
  // an operation (issue 22): the base, UAVs going home, on the ground, lost; colours used by nothing else
  const BASE_COLOUR = "#00806a", HOME_COLOUR = "#ffa000", LOST_COLOUR = "#505050";
  // relief phases (bridge/models/relief.py Phase; -1 lost), as trajectories.npz uav_phase has them
  const PH = { LOST: -1, ON_STATION: 0, HANDING_OVER: 1, TRANSIT_HOME: 2, TURNAROUND: 3, READY: 4, TRANSIT_OUT: 5 };
  const PHASE_TEXT = { [PH.LOST]: "lost", [PH.ON_STATION]: "on station",
                       [PH.HANDING_OVER]: "handing over: going home once relieved", [PH.TRANSIT_HOME]: "going home",
                       [PH.TURNAROUND]: "on the ground at the base (turnaround)",
                       [PH.READY]: "on the ground at the base (ready)", [PH.TRANSIT_OUT]: "flying out to a station" };
  const BATTERY_UNKNOWN = 255;    // bridge/view/payload.py battery_u8

  // ---- data store (same shape in both modes) -------------------------------------------------
  const D = { n: P.n_ground, u: P.n_uavs, steps: [], ground: [], uav: [], rank: [],
              comp: [], largest: [], coverage: [], genes: P.metrics ? P.metrics.speed_gene || [] : [],
              mstep0: 1, phase: [], battery: [] };  // phase, battery: per frame, an operation's run only
  function b64(s, Type) {
    const bin = atob(s), buf = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) buf[i] = bin.charCodeAt(i);
    return new Type(buf.buffer);
  }
  if (P.mode === "replay") {
    const g = b64(P.ground, Float32Array), u = b64(P.uav, Float32Array), r = b64(P.rank, Uint8Array);
    for (let k = 0; k < P.n_frames; k++) {
      D.steps.push(P.steps[k]);
      D.ground.push(g.subarray(k * D.n * 2, (k + 1) * D.n * 2));
      D.uav.push(u.subarray(k * D.u * 2, (k + 1) * D.u * 2));
      D.rank.push(r.subarray(k * D.n, (k + 1) * D.n));
    }
    if (P.phase) {  // an operation's run; older folders and runs without one have none
      const ph = b64(P.phase, Int8Array), bat = b64(P.battery, Uint8Array);
      for (let k = 0; k < P.n_frames; k++) {
        D.phase.push(ph.subarray(k * D.u, (k + 1) * D.u)); D.battery.push(bat.subarray(k * D.u, (k + 1) * D.u));
      }
    }
    D.comp = P.metrics.components; D.largest = P.metrics.largest; D.coverage = P.metrics.coverage || [];
    D.mstep0 = P.metrics.step.length ? P.metrics.step[0] : 1;
  }
  // without an operation every UAV is on station and relays, as before
  const phaseOf = (f, a) => (D.phase[f] ? D.phase[f][a] : PH.ON_STATION);
  const relays = (f, a) => { const p = phaseOf(f, a); return p === PH.ON_STATION || p === PH.HANDING_OVER; };
  const goingHome = (p) => p === PH.HANDING_OVER || p === PH.TRANSIT_HOME;
  const onGround = (p) => p === PH.TURNAROUND || p === PH.READY;
  function batteryPct(f, a) {  // whole percent, or null (no operation, lost, unlimited pack)
    const b = D.battery[f] ? D.battery[f][a] : BATTERY_UNKNOWN;
    return b === BATTERY_UNKNOWN ? null : b;
  }
  const totalSteps = () => Math.max(P.total_steps || 0, D.mstep0 + D.comp.length - 1, 1);

  // ---- DOM -----------------------------------------------------------------------------------
  const $ = (id) => document.getElementById(id);
  const field = $("field"), chart = $("chart"), slider = $("slider"), tip = $("tip");
  const fctx = field.getContext("2d"), cctx = chart.getContext("2d");
  $("title").textContent = P.title || "survnet";
  const S = { frame: 0, step: 0, playing: false, last: 0, dirty: true, chartDirty: true, hover: null,
              speed: 500, trail: 1000, fps: 0, drawMs: 0, frames: 0, drawn: [] };
  let view = { size: 600, scale: 1, dpr: 1, cw: 600, ch: 170 };
  const chartLayer = document.createElement("canvas");

  function layout() {
    const dpr = window.devicePixelRatio || 1;
    const ch = 170;
    const size = Math.max(300, Math.min(window.innerWidth - 24, window.innerHeight - ch - 110, 1000));
    view = { size, scale: (size - 2 * MARGIN) / P.field_size_m, dpr, cw: size, ch };
    for (const [c, w, h] of [[field, size, size], [chart, size, ch], [chartLayer, size, ch]]) {
      c.width = Math.round(w * dpr); c.height = Math.round(h * dpr);
      c.style.width = w + "px"; c.style.height = h + "px";
    }
    // The page-to-field transform, for tests and tools: px = ox + east * scale, py = oy - north * scale
    Object.assign(field.dataset, { ox: MARGIN, oy: size - MARGIN, scale: view.scale, dpr });
    S.dirty = S.chartDirty = true;
  }
  const px = (east) => MARGIN + east * view.scale;
  const py = (north) => view.size - MARGIN - north * view.scale;

  // ---- field -----------------------------------------------------------------------------------
  function frameAtStep(step) {  // last frame whose step <= step (binary search)
    let lo = 0, hi = D.steps.length - 1;
    if (hi < 0) return 0;
    while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (D.steps[mid] <= step) lo = mid; else hi = mid - 1; }
    return lo;
  }
  function drawField() {
    const c = fctx, f = S.frame, R = P.radio_range_m * view.scale;
    c.setTransform(view.dpr, 0, 0, view.dpr, 0, 0);
    c.fillStyle = "#fff"; c.fillRect(0, 0, view.size, view.size);  // opaque: read-back pixels = what is seen
    c.strokeStyle = "#999"; c.lineWidth = 1;
    c.strokeRect(px(0), py(P.field_size_m), P.field_size_m * view.scale, P.field_size_m * view.scale);
    c.fillStyle = "#666"; c.font = "11px sans-serif";
    c.fillText("N \u2191  (x north, y east; " + P.field_size_m + " m field)", MARGIN, 15);
    if (!D.steps.length) return;
    const g = D.ground[f], u = D.uav[f], r = D.rank[f];
    c.globalAlpha = 1;
    for (let a = 0; a < D.u; a++) {  // radio circles of the relays
      if (!relays(f, a)) continue;
      c.beginPath(); c.arc(px(u[2 * a + 1]), py(u[2 * a]), R, 0, 2 * Math.PI);
      c.fillStyle = "rgba(214,0,111,0.05)"; c.fill();
      c.strokeStyle = "rgba(214,0,111,0.45)"; c.lineWidth = 1; c.stroke();
    }
    if (S.trail > 0) {  // trails: each UAV's path over the last S.trail steps
      const f0 = frameAtStep(D.steps[f] - S.trail), every = Math.max(1, Math.floor((f - f0) / 1500));
      c.strokeStyle = "rgba(214,0,111,0.35)"; c.lineWidth = 1.2;
      for (let a = 0; a < D.u; a++) {
        c.beginPath();
        for (let k = f0; k <= f; k += every) {
          const w = D.uav[k];
          if (k === f0) c.moveTo(px(w[2 * a + 1]), py(w[2 * a])); else c.lineTo(px(w[2 * a + 1]), py(w[2 * a]));
        }
        c.lineTo(px(u[2 * a + 1]), py(u[2 * a])); c.stroke();
      }
    }
    c.strokeStyle = "rgba(214,0,111,0.8)"; c.lineWidth = 2;  // UAV-UAV links (within R)
    for (let a = 0; a < D.u; a++) for (let b = a + 1; b < D.u; b++) {
      if (relays(f, a) && relays(f, b) && Math.hypot(u[2 * a] - u[2 * b], u[2 * a + 1] - u[2 * b + 1]) <= P.radio_range_m) {
        c.beginPath(); c.moveTo(px(u[2 * a + 1]), py(u[2 * a])); c.lineTo(px(u[2 * b + 1]), py(u[2 * b])); c.stroke();
      }
    }
    for (let i = 0; i < D.n; i++) {  // ground agents, coloured by component rank
      c.fillStyle = r[i] < PALETTE.length ? PALETTE[r[i]] : OTHER;
      c.beginPath(); c.arc(px(g[2 * i + 1]), py(g[2 * i]), 3, 0, 2 * Math.PI); c.fill();
    }
    if (P.base_m) drawBase(c, f);
    S.drawn = [];
    for (let a = 0; a < D.u; a++) {  // UAVs on top
      const x = px(u[2 * a + 1]), y = py(u[2 * a]);
      drawUav(c, x, y, phaseOf(f, a));
      if (!onGround(phaseOf(f, a))) {  // the ones at the base are named in its label
        // a relief meets the UAV it relieves on its station: labels of UAVs drawn on top of each
        // other go one under the other
        let dy = 0;
        for (const [x2, y2] of S.drawn) if (Math.hypot(x2 - x, y2 - y) < 16) dy += 24;
        const b = batteryPct(f, a);
        c.fillStyle = "#000"; c.font = "bold 11px sans-serif"; c.fillText(String(a), x + 9, y - 8 + dy);
        if (b !== null) { c.font = "10px sans-serif"; c.fillText(b + "%", x + 9, y + 4 + dy); }
      }
      S.drawn.push([x, y]);
    }
  }
  function drawUav(c, x, y, p) {
    if (p === PH.LOST) {  // a grey cross where it came down
      c.strokeStyle = LOST_COLOUR; c.lineWidth = 2.5; c.beginPath();
      c.moveTo(x - 6, y - 6); c.lineTo(x + 6, y + 6); c.moveTo(x + 6, y - 6); c.lineTo(x - 6, y + 6); c.stroke();
      return;
    }
    if (onGround(p)) {  // landed and disarmed: a small hollow disc
      c.beginPath(); c.arc(x, y, 5, 0, 2 * Math.PI);
      c.fillStyle = "#fff"; c.fill(); c.strokeStyle = UAV_COLOUR; c.lineWidth = 2; c.stroke();
      return;
    }
    if (goingHome(p) || p === PH.TRANSIT_OUT) {  // going home: an amber ring; flying out: a dashed one
      c.beginPath(); c.arc(x, y, 11, 0, 2 * Math.PI);
      c.strokeStyle = goingHome(p) ? HOME_COLOUR : UAV_COLOUR; c.lineWidth = goingHome(p) ? 3 : 1.5;
      c.setLineDash(goingHome(p) ? [] : [3, 3]); c.stroke(); c.setLineDash([]);
    }
    c.beginPath(); c.arc(x, y, 7, 0, 2 * Math.PI);
    c.fillStyle = UAV_COLOUR; c.fill(); c.strokeStyle = "#fff"; c.lineWidth = 1.5; c.stroke();
  }
  function drawBase(c, f) {  // a square at uav.base_m, labelled with the UAVs on the ground there
    const x = px(P.base_m[1]), y = py(P.base_m[0]), there = [];
    for (let a = 0; a < D.u; a++) if (onGround(phaseOf(f, a))) there.push(a);
    c.fillStyle = BASE_COLOUR; c.fillRect(x - 9, y - 9, 18, 18);
    c.strokeStyle = "#fff"; c.lineWidth = 1.5; c.strokeRect(x - 9, y - 9, 18, 18);
    const named = there.slice(0, 6).map((a) => "UAV " + a + (batteryPct(f, a) !== null ? " " + batteryPct(f, a) + "%" : ""));
    const lines = ["base"].concat(there.length ? ["on the ground: " + named.join(", ") +
                                                  (there.length > 6 ? " +" + (there.length - 6) : "")] : []);
    c.font = "bold 11px sans-serif"; c.lineWidth = 3; c.strokeStyle = "#fff"; c.fillStyle = BASE_COLOUR;
    c.textAlign = "center";  // under the square, haloed in white so trails and agents do not hide it
    lines.forEach((t, k) => { c.strokeText(t, x, y + 22 + 13 * k); c.fillText(t, x, y + 22 + 13 * k); });
    c.textAlign = "start";
  }

  // ---- chart: components (left axis) and largest component (right axis) over time ----------
  function chartX(step) { return 36 + (view.cw - 72) * (step - 1) / Math.max(1, totalSteps() - 1); }
  function drawChartLayer() {
    const c = chartLayer.getContext("2d"), w = view.cw, h = view.ch, top = 10, bot = h - 22;
    c.setTransform(view.dpr, 0, 0, view.dpr, 0, 0);
    c.fillStyle = "#fff"; c.fillRect(0, 0, w, h);
    c.strokeStyle = "#ccc"; c.lineWidth = 1; c.strokeRect(36, top, w - 72, bot - top);
    const n = D.comp.length;
    let cmax = 1;
    for (const v of D.comp) if (v > cmax) cmax = v;
    const y1 = (v) => bot - (bot - top) * v / cmax, y2 = (v) => bot - (bot - top) * v / Math.max(1, D.n);
    // one min/max pair per pixel column, so 22000 steps cost ~1000 segments
    for (const [arr, yf, col] of [[D.largest, y2, "#1f77b4"], [D.comp, y1, "#333"]]) {
      c.strokeStyle = col; c.lineWidth = 1; c.beginPath();
      let col0 = -1, lo = 0, hi = 0;
      for (let k = 0; k <= n; k++) {
        const x = k < n ? Math.floor(chartX(D.mstep0 + k)) : -2;
        if (x !== col0) {
          // a continuous path through each column's min and max: flat stretches stay visible
          if (col0 >= 0) { c.lineTo(col0 + 0.5, yf(lo)); c.lineTo(col0 + 0.5, yf(hi)); }
          if (k < n) { col0 = x; lo = hi = arr[k]; }
        } else { lo = Math.min(lo, arr[k]); hi = Math.max(hi, arr[k]); }
      }
      c.stroke();
    }
    c.fillStyle = "#333"; c.font = "11px sans-serif";
    c.fillText(String(cmax), 4, top + 9); c.fillText("0", 4, bot);
    c.fillStyle = "#1f77b4"; c.fillText(String(D.n), w - 32, top + 9); c.fillText("0", w - 32, bot);
    c.fillStyle = "#555";
    c.fillText("components (black, left)  \u00b7  largest component (blue, right)  \u00b7  step", 40, h - 6);
    c.fillText(String(totalSteps()), w - 72, h - 6);
  }
  function drawChart() {
    if (S.chartDirty) { drawChartLayer(); S.chartDirty = false; }
    const c = cctx;
    c.setTransform(1, 0, 0, 1, 0, 0); c.clearRect(0, 0, chart.width, chart.height);
    c.drawImage(chartLayer, 0, 0);
    c.setTransform(view.dpr, 0, 0, view.dpr, 0, 0);
    const x = Math.round(chartX(S.step));
    c.fillStyle = CURSOR_COLOUR; c.fillRect(x - 1, 6, 2, view.ch - 24);
    chart.dataset.cursorX = x;
  }

  // ---- readouts, hover -----------------------------------------------------------------------
  function metricAt(arr, step) { const k = step - D.mstep0; return k >= 0 && k < arr.length ? arr[k] : undefined; }
  function readouts() {
    const f = S.frame, step = D.steps.length ? D.steps[f] : 0;
    $("step").textContent = "step " + step + " / " + totalSteps() + "  \u00b7  " +
      (metricAt(D.comp, step) ?? "?") + " comp., largest " + (metricAt(D.largest, step) ?? "?") + fleetCounts(f);
    slider.max = Math.max(0, D.steps.length - 1); slider.value = f;
    document.body.dataset.frame = f; document.body.dataset.step = step;
  }
  function fleetCounts(f) {  // an operation's fleet at frame f, counted as metrics.csv counts it
    if (!D.phase[f]) return "";
    const n = { on: 0, transit: 0, ground: 0, lost: 0 };
    for (let a = 0; a < D.u; a++) {
      const p = phaseOf(f, a);
      if (p === PH.LOST) n.lost++; else if (relays(f, a)) n.on++; else if (onGround(p)) n.ground++; else n.transit++;
    }
    return "  \u00b7  on station " + n.on + ", in transit " + n.transit + ", on the ground " + n.ground +
      (n.lost ? ", lost " + n.lost : "");
  }
  function describeFleet(f, a) {  // the hover's battery and phase lines of UAV a (an operation's run)
    if (!D.phase[f]) return "";
    const p = phaseOf(f, a), b = batteryPct(f, a);
    return "\n" + (b !== null ? "battery " + b + "%" : p === PH.LOST ? "battery unknown" : "battery unlimited") +
      " \u00b7 " + PHASE_TEXT[p];
  }
  function describe(hit) {
    const f = S.frame, step = D.steps[f], u = D.uav[f], g = D.ground[f], r = D.rank[f];
    const fmt = (v) => v.toFixed(1);
    if (hit.kind === "uav") {
      const a = hit.id, prev = D.uav[Math.max(0, f - 1)], dt = Math.max(1, step - D.steps[Math.max(0, f - 1)]);
      const speed = f > 0 ? Math.hypot(u[2 * a] - prev[2 * a], u[2 * a + 1] - prev[2 * a + 1]) / dt : 0;
      const links = [], covered = [];
      for (let b = 0; b < D.u; b++) if (b !== a && relays(f, b) && Math.hypot(u[2 * a] - u[2 * b], u[2 * a + 1] - u[2 * b + 1]) <= P.radio_range_m) links.push(b);
      for (let i = 0; i < D.n; i++) if (Math.hypot(u[2 * a] - g[2 * i], u[2 * a + 1] - g[2 * i + 1]) <= P.radio_range_m) covered.push(i);
      const gene = D.genes[a] ? metricAt(D.genes[a], step) : undefined;
      const relay = relays(f, a) ? "\nlinks: " + (links.length ? links.map((b) => "UAV " + b).join(", ") : "none") +
        "\ncovers " + covered.length + " ground agents" : "\nnot relaying (not on station)";
      return "UAV " + a + describeFleet(f, a) + "\nx " + fmt(u[2 * a]) + " m N, y " + fmt(u[2 * a + 1]) + " m E\nspeed " +
        speed.toFixed(2) + " m/s (mean over " + dt + " steps)" + relay +
        (gene !== undefined ? "\nspeed gene " + gene.toFixed(2) + " m/s" : "");
    }
    const i = hit.id, size = r.reduce((s, v) => s + (v === r[i] ? 1 : 0), 0);
    const heard = [];
    for (let a = 0; a < D.u; a++) if (relays(f, a) && Math.hypot(u[2 * a] - g[2 * i], u[2 * a + 1] - g[2 * i + 1]) <= P.radio_range_m) heard.push(a);
    return "ground agent " + i + "\nx " + fmt(g[2 * i]) + " m N, y " + fmt(g[2 * i + 1]) + " m E\ncomponent #" + (r[i] + 1) +
      " by size (" + size + " agents)\nin range of: " + (heard.length ? heard.map((a) => "UAV " + a).join(", ") : "no UAV");
  }
  function hitTest(mx, my) {
    if (!D.steps.length) return null;
    const u = D.uav[S.frame], g = D.ground[S.frame];
    let best = null, bd = 10;
    for (let a = 0; a < D.u; a++) { const d = Math.hypot(px(u[2 * a + 1]) - mx, py(u[2 * a]) - my); if (d < bd) { bd = d; best = { kind: "uav", id: a }; } }
    if (best) return best;
    bd = 6;
    for (let i = 0; i < D.n; i++) { const d = Math.hypot(px(g[2 * i + 1]) - mx, py(g[2 * i]) - my); if (d < bd) { bd = d; best = { kind: "ground", id: i }; } }
    return best;
  }
  field.addEventListener("mousemove", (e) => {
    const b = field.getBoundingClientRect();
    S.hover = hitTest(e.clientX - b.left, e.clientY - b.top);
    S.hoverAt = [e.clientX, e.clientY]; S.dirty = true;
  });
  field.addEventListener("mouseleave", () => { S.hover = null; S.dirty = true; });
  function drawTip() {
    if (!S.hover || !D.steps.length) { tip.style.display = "none"; return; }
    tip.textContent = describe(S.hover); tip.style.display = "block";
    tip.style.left = (S.hoverAt[0] + 14) + "px"; tip.style.top = (S.hoverAt[1] + 10) + "px";
  }

  // ---- controls and the animation loop -------------------------------------------------------
  function setFrame(f) { S.frame = Math.max(0, Math.min(D.steps.length - 1, f)); S.step = D.steps[S.frame] || 0; S.dirty = true; }
  slider.addEventListener("input", () => { setFrame(Number(slider.value)); if (P.mode === "live") $("follow").checked = false; });
  $("play").addEventListener("click", () => {
    S.playing = !S.playing;
    if (S.playing && S.frame >= D.steps.length - 1 && P.mode === "replay") setFrame(0);
    $("play").textContent = S.playing ? "Pause" : "Play";
    S.fpsT0 = performance.now(); S.fpsN = 0;
  });
  $("speed").addEventListener("change", (e) => { S.speed = Number(e.target.value); });
  $("trail").addEventListener("change", (e) => { S.trail = Number(e.target.value); S.dirty = true; });
  document.addEventListener("keydown", (e) => { if (e.key === " " && e.target === document.body) { e.preventDefault(); $("play").click(); } });
  window.addEventListener("resize", layout);

  function loop(now) {
    const dt = S.last ? Math.min(0.25, (now - S.last) / 1000) : 0;
    S.last = now;
    if (S.playing && D.steps.length) {
      // advance in steps at the chosen speed; frames are only a sampling of the steps
      S.playStep = (S.playStep ?? S.step) + S.speed * dt;
      const last = D.steps[D.steps.length - 1];
      if (S.playStep >= last) { S.playStep = last; if (P.mode === "replay") { S.playing = false; $("play").textContent = "Play"; } }
      const f = frameAtStep(S.playStep);
      S.frame = f; S.step = D.steps[f]; S.dirty = true;
      S.fpsN = (S.fpsN || 0) + 1;
      const span = now - (S.fpsT0 || now);
      if (span >= 1000) { S.fps = 1000 * S.fpsN / span; S.fpsT0 = now; S.fpsN = 0; }
    } else { S.playStep = undefined; }
    if (S.dirty) {
      const t0 = performance.now();
      drawField(); drawChart(); readouts(); drawTip();
      const ms = performance.now() - t0;
      S.drawMs = S.frames ? 0.9 * S.drawMs + 0.1 * ms : ms; S.frames++;
      S.dirty = false;
      $("fps").textContent = (S.playing ? S.fps.toFixed(0) + " fps \u00b7 " : "") + "draw " + S.drawMs.toFixed(1) + " ms";
    }
    requestAnimationFrame(loop);
  }

  // ---- legend, live feed ---------------------------------------------------------------------
  $("legend").innerHTML = PALETTE.map((c, k) => '<span style="background:' + c + '"></span>' + (k === 0 ? "largest component" : "#" + (k + 1))).join("") +
    '<span style="background:' + OTHER + '"></span>smaller  <span style="background:' + UAV_COLOUR + '"></span>UAV (R = ' + P.radio_range_m + " m)" +
    (P.base_m ? '<span style="background:' + BASE_COLOUR + ';border-radius:0"></span>base' +
      '<span style="border:3px solid ' + HOME_COLOUR + ';box-sizing:border-box"></span>going home' +
      '<span style="border:1px dashed ' + UAV_COLOUR + ';box-sizing:border-box"></span>flying out' +
      '<span style="border:2px solid ' + UAV_COLOUR + ';box-sizing:border-box"></span>on the ground' +
      '<b style="color:' + LOST_COLOUR + ';margin:0 3px 0 10px">\u00d7</b>lost  \u00b7  next to each UAV: its battery' : "");
  if (P.mode === "live") {
    $("followbox").hidden = false;
    const es = new EventSource("events");
    $("status").textContent = "live: connecting";
    es.onmessage = (e) => {
      const m = JSON.parse(e.data);
      if (m.frame) {
        D.steps.push(m.frame.step); D.ground.push(new Float32Array(m.frame.ground));
        D.uav.push(new Float32Array(m.frame.uav)); D.rank.push(new Uint8Array(m.frame.rank));
        if (m.frame.phase) { D.phase.push(new Int8Array(m.frame.phase)); D.battery.push(new Uint8Array(m.frame.battery)); }
        if ($("follow").checked) setFrame(D.steps.length - 1);
      }
      if (m.metrics) {
        D.mstep0 = m.metrics.step0;
        const k = m.metrics.from;
        for (const [dst, src] of [[D.comp, m.metrics.components], [D.largest, m.metrics.largest], [D.coverage, m.metrics.coverage]]) {
          dst.length = k; for (const v of src) dst.push(v);
        }
        S.chartDirty = true;
      }
      $("status").textContent = "live: step " + (D.steps.length ? D.steps[D.steps.length - 1] : 0) + " of " + totalSteps();
      S.dirty = true;
    };
    es.addEventListener("end", () => { es.close(); $("status").textContent = "run finished (" + D.steps.length + " frames received)"; });
    es.onerror = () => { if (es.readyState === EventSource.CLOSED) $("status").textContent = "live: disconnected"; };
  } else {
    $("status").textContent = P.n_frames + " frames" + (P.frame_stride > 1 ? " (1 in " + P.frame_stride + " of " + P.recorded_frames + " recorded)" : "");
  }
  // drawNow: one full redraw, synchronously (the benchmark times it with a pixel read-back)
  const drawNow = () => { drawField(); drawChart(); readouts(); return fctx.getImageData(0, 0, 1, 1).data[0]; };
  window.survnet = { state: S, data: D, setFrame, px, py, chartX, drawNow };
  layout(); setFrame(D.steps.length ? 0 : 0); requestAnimationFrame(loop);
})();
