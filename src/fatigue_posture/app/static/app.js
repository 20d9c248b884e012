/* fatigue-posture what-if app: the page (plain JavaScript, no build step, nothing fetched from the internet).
 *
 * Talks to the Starlette server of src/fatigue_posture/app/ (contract: POST /app/run, /app/scene,
 * /api/max-load, /api/reach-map, GET/DELETE /api/jobs/<id>). Every request carries
 * X-Channel: page-<random id>-<lane>; a newer request on a lane aborts the older one here too.
 *
 * Instrumentation for the browser tests and the latency benchmark:
 *   window.fp = {seq, shown, latencies, state, lastResponse, reach: {state, done, total}}
 *   document.body.dataset.state = fp.state ("idle" | "solving" | "error")
 *   window.fpSetWrist(z, y), window.fpBoxCenterPx(), window.fpWorldToPx(z, y)
 */
(function () {
  "use strict";

  // ------------------------------------------------------------------ constants
  var VIEW = { z0: -0.6, z1: 1.2, y0: -0.05, y1: 1.95 }; // world window of the side view, m
  var SCALE = 210; // CSS px per m (equal aspect): 1.8 m x 2.0 m -> 378 x 420 px
  var SIDE_W = Math.round((VIEW.z1 - VIEW.z0) * SCALE);
  var SIDE_H = Math.round((VIEW.y1 - VIEW.y0) * SCALE);
  var PLOT_W = 326, PLOT_H = 200;
  var DEBOUNCE_MS = 120; // number fields
  var TEXT_DEBOUNCE_MS = 350; // the preset name
  var MAXLOAD_DEBOUNCE_MS = 300;
  var REACH_POLL_MS = 250;
  var DEFAULT_BOX = [0.30, 0.25]; // depth, height (m) of the box drawn when there is no scene
  var HIT_SLOP_PX = 8; // "near the box"
  var JOINT_COLORS = {
    elbow: "#1f77b4", shoulder: "#ff7f0e", spine: "#2ca02c", hip: "#8c564b",
    knee: "#d62728", ankle: "#9467bd", mtp: "#7f7f7f"
  };
  var EXTRA_COLORS = ["#17becf", "#bcbd22", "#e377c2", "#393b79"];
  var TASK_LABEL = { hold: "continuous hold", workrest: "work–rest timeline", switching: "switching postures", lift: "repetitive lift" };

  function randomId() {
    var a = new Uint8Array(6);
    (window.crypto || window.msCrypto).getRandomValues(a);
    return Array.prototype.map.call(a, function (b) { return ("0" + b.toString(16)).slice(-2); }).join("");
  }
  var CHANNEL = "page-" + randomId();

  function $(id) { return document.getElementById(id); }
  function now() { return performance.now(); }

  // ------------------------------------------------------------------ instrumentation
  var fp = window.fp = {
    seq: 0, // sequence number of the latest /app/run request sent
    shown: 0, // sequence number of the answer shown
    latencies: [], // ms from the input event to the end of the redraw, one per shown answer
    shownSeqs: [], // the request number of every answer shown, in order (never decreasing)
    state: "idle",
    lastResponse: null, // the last shown /app/run JSON
    reach: { state: "off", done: 0, total: 0 },
    channel: CHANNEL
  };
  function setState(s) {
    fp.state = s;
    document.body.dataset.state = s;
  }

  // ------------------------------------------------------------------ page state
  var current = null; // the shown /app/run response
  var stale = false;
  var runCtl = null; // AbortController of the in-flight run
  var runTask = null; // task of the in-flight run
  var gen = 0; // bumped when the form becomes invalid: in-flight answers are then not for the form
  var lastSentJSON = null;
  var retried = {}; // seq -> true once a superseded latest request was re-sent
  var pendingInputT = null; // time of the latest input event not yet answered
  var debounceTimer = null;
  var rafPending = false;
  var drag = null; // {offZ, offY, pointerId}
  var solveTimer = null, solveStart = 0;
  var drawReady = false; // the side view may be drawn (after init)

  // errors: slot key -> message, per lane; general messages per lane
  var errs = { client: {}, run: {}, maxload: {} };
  var general = { run: "", result: "" };
  var invalidInputs = {};

  // ------------------------------------------------------------------ the form
  var NUMERIC = ["box_mass_kg", "wrist_z_m", "wrist_y_m", "stature_m", "body_mass_kg", "r", "phases", "transition_s",
    "work_s", "rest_s", "cycles", "pick_z", "pick_y", "place_z", "place_y", "cycle_s", "lift_rest_s", "max_load_T"];
  var SLOT_OF_INPUT = {
    wrist_z_m: "wrist", wrist_y_m: "wrist", pick_z: "pick", pick_y: "pick", place_z: "place", place_y: "place",
    stature_m: "subject.stature_m", body_mass_kg: "subject.body_mass_kg", strength_scaling: "subject.strength_scaling"
  };
  var INPUTS_OF_SLOT = {};
  Object.keys(SLOT_OF_INPUT).forEach(function (id) {
    var s = SLOT_OF_INPUT[id];
    (INPUTS_OF_SLOT[s] = INPUTS_OF_SLOT[s] || []).push(id);
  });
  function slotOf(id) { return SLOT_OF_INPUT[id] || id; }

  /** Reads a number field: undefined when empty, NaN-safe; records "must be a number" in e. */
  function readNum(id, e, required) {
    var el = $(id);
    var raw = (el.value || "").trim();
    if (raw === "") {
      if (required) { e.errs[slotOf(id)] = "required (a number)"; e.bad[id] = true; }
      return undefined;
    }
    var v = Number(raw);
    if (!isFinite(v)) {
      e.errs[slotOf(id)] = "must be a number";
      e.bad[id] = true;
      return undefined;
    }
    return v;
  }
  function newCollector() { return { errs: {}, bad: {} }; }

  /** subject and fatigue keys (shared by every request). */
  function fatigueAndSubject(e, out) {
    var subj = {};
    var st = readNum("stature_m", e), bm = readNum("body_mass_kg", e), ss = $("strength_scaling").value;
    if (st !== undefined) subj.stature_m = st;
    if (bm !== undefined) subj.body_mass_kg = bm;
    if (ss) subj.strength_scaling = ss;
    if (Object.keys(subj).length) out.subject = subj;
    var model = $("fatigue_model").value;
    out.fatigue_model = model;
    if (model === "3cc-r") {
      var r = readNum("r", e);
      if (r !== undefined) out.r = r;
      var rule = $("r_rule").value;
      if (rule) out.r_rule = rule;
    }
    var preset = ($("preset").value || "").trim();
    if (preset) out.preset = preset;
    return out;
  }

  function readWrist(e) {
    var z = readNum("wrist_z_m", e, true), y = readNum("wrist_y_m", e, true);
    return z === undefined || y === undefined ? undefined : [z, y];
  }

  /** The /app/run body of the form: {task, request, errs, bad}. */
  function buildRun() {
    var e = newCollector();
    var task = $("task").value;
    var q = {};
    var m = readNum("box_mass_kg", e, true);
    if (m !== undefined) q.box_mass_kg = m;
    if (task !== "lift") {
      var w = readWrist(e);
      if (w) q.wrist = w;
    }
    fatigueAndSubject(e, q);
    var v;
    if (task === "switching") {
      if ((v = readNum("phases", e)) !== undefined) q.phases = v;
      if ((v = readNum("transition_s", e)) !== undefined) q.transition_s = v;
    } else if (task === "workrest") {
      if ((v = readNum("work_s", e)) !== undefined) q.work_s = v;
      if ((v = readNum("rest_s", e)) !== undefined) q.rest_s = v;
      v = readNum("cycles", e);
      q.cycles = v === undefined ? null : v; // empty: until failure
      q.posture = $("posture").value;
    } else if (task === "lift") {
      var pz = readNum("pick_z", e, true), py = readNum("pick_y", e, true);
      if (pz !== undefined && py !== undefined) q.pick = [pz, py];
      var lz = readNum("place_z", e, true), ly = readNum("place_y", e, true);
      if (lz !== undefined && ly !== undefined) q.place = [lz, ly];
      if ((v = readNum("cycle_s", e)) !== undefined) q.cycle_s = v;
      if ((v = readNum("lift_rest_s", e)) !== undefined) q.rest_s = v;
      q.replan = !!$("replan").checked;
    }
    return { task: task, request: q, errs: e.errs, bad: e.bad };
  }

  /** The hold request of the form (reach map; wrist included but ignored by the server). */
  function buildHold() {
    var e = newCollector();
    var q = {};
    var m = readNum("box_mass_kg", e, true);
    if (m !== undefined) q.box_mass_kg = m;
    var w = readWrist(e);
    if (w) q.wrist = w;
    fatigueAndSubject(e, q);
    return { request: q, errs: e.errs };
  }

  function formWrist() {
    var z = Number(($("wrist_z_m").value || "").trim()), y = Number(($("wrist_y_m").value || "").trim());
    if ($("wrist_z_m").value.trim() === "" || $("wrist_y_m").value.trim() === "" || !isFinite(z) || !isFinite(y)) return null;
    return [z, y];
  }

  function updateVisibility() {
    var task = $("task").value, model = $("fatigue_model").value;
    document.querySelectorAll("[data-task]").forEach(function (el) { el.hidden = el.dataset.task !== task; });
    document.querySelectorAll("[data-not-task]").forEach(function (el) { el.hidden = el.dataset.notTask === task; });
    document.querySelectorAll("[data-model]").forEach(function (el) { el.hidden = el.dataset.model !== model; });
  }

  // ------------------------------------------------------------------ error slots
  var ALL_SLOTS = null;
  function slotFor(field, task) {
    if (field === null || field === undefined || field === "") return null;
    if (!ALL_SLOTS) {
      ALL_SLOTS = {};
      document.querySelectorAll(".fp-error[data-for]").forEach(function (el) { ALL_SLOTS[el.dataset.for] = el; });
    }
    var f = String(field);
    if (task === "lift" && f === "rest_s") f = "lift_rest_s";
    if (task === "lift" && f === "wrist") return null; // no wrist field for a lift
    if (ALL_SLOTS[f]) return f;
    // "wrist[1]", "subject.stature_m.x", "pick.z"...: the longest known prefix
    var parts = f.split(/[\[\].]/).filter(function (p) { return p !== ""; });
    for (var n = parts.length - 1; n >= 1; n--) {
      var k = parts.slice(0, n).join(".");
      if (ALL_SLOTS[k]) return k;
    }
    return null;
  }
  function renderErrors() {
    slotFor("x"); // fills ALL_SLOTS
    Object.keys(ALL_SLOTS).forEach(function (k) {
      var msgs = [];
      ["client", "run", "maxload"].forEach(function (lane) { if (errs[lane][k]) msgs.push(errs[lane][k]); });
      var text = msgs.filter(function (m, i) { return msgs.indexOf(m) === i; }).join("; ");
      if (ALL_SLOTS[k].textContent !== text) ALL_SLOTS[k].textContent = text;
    });
    var g = [general.run, general.result].filter(Boolean).join(" — ");
    if ($("form-error").textContent !== g) $("form-error").textContent = g;
    // mark the inputs of slots with an error
    var bad = {};
    Object.keys(invalidInputs).forEach(function (id) { bad[id] = true; });
    ["run", "maxload"].forEach(function (lane) {
      Object.keys(errs[lane]).forEach(function (k) {
        (INPUTS_OF_SLOT[k] || [k]).forEach(function (id) { if ($(id)) bad[id] = true; });
      });
    });
    NUMERIC.concat(["strength_scaling", "fatigue_model", "r_rule", "preset", "posture", "task"]).forEach(function (id) {
      var el = $(id);
      if (el) el.classList.toggle("fp-invalid", !!bad[id]);
    });
  }

  // ------------------------------------------------------------------ formatting
  function isInf(x) { return x === "inf" || x === Infinity || x === "Infinity"; }
  function fmtSeconds(x) {
    if (isInf(x)) return "∞";
    if (typeof x !== "number" || !isFinite(x)) return "–";
    return x.toFixed(2) + " s";
  }
  function fmtShortSeconds(x) {
    if (isInf(x)) return "∞";
    if (x >= 1000) return (x / 1000).toFixed(x >= 10000 ? 0 : 1) + "k s";
    if (x >= 10) return x.toFixed(0) + " s";
    return x.toPrecision(2) + " s";
  }
  function fmtJoints(list) { return list && list.length ? list.join(", ") : "none"; }
  function esc(s) {
    return String(s).replace(/[&<>"']/g, function (c) { return { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c]; });
  }
  function jointColor(name, i) { return JOINT_COLORS[name] || EXTRA_COLORS[i % EXTRA_COLORS.length]; }
  function tlColor(tl, alpha) {
    var t = Math.max(0, Math.min(1, Number(tl) || 0));
    var hue = 120 * (1 - t);
    return "hsla(" + hue.toFixed(0) + ",75%," + (45 - 3 * Math.sin(Math.PI * t)).toFixed(0) + "%," + (alpha === undefined ? 1 : alpha) + ")";
  }

  // ------------------------------------------------------------------ canvas helpers
  function setupCanvas(c, w, h) {
    var dpr = window.devicePixelRatio || 1;
    var W = Math.round(w * dpr), H = Math.round(h * dpr);
    if (c.width !== W || c.height !== H) { c.width = W; c.height = H; }
    c.style.width = w + "px";
    c.style.height = h + "px";
    var ctx = c.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    return ctx;
  }
  function worldToPx(z, y) { return [(z - VIEW.z0) * SCALE, (VIEW.y1 - y) * SCALE]; }
  function pxToWorld(x, y) { return [VIEW.z0 + x / SCALE, VIEW.y1 - y / SCALE]; }

  // ------------------------------------------------------------------ the box (drawn and dragged)
  function sceneOf(res) {
    return res && res.success && res.view && res.view.scene ? res.view.scene : null;
  }
  function polyCenter(poly) {
    var z = 0, y = 0;
    poly.forEach(function (p) { z += p[0]; y += p[1]; });
    return [z / poly.length, y / poly.length];
  }
  /** The draggable box: the last scene's box shape (else the default) centred at the form's wrist. */
  function dragBox() {
    var sc = sceneOf(current);
    var w = formWrist();
    if ($("task").value === "lift") return sc && sc.box ? sc.box : null; // the lift has no wrist to drag
    if (!w) return sc && sc.box ? sc.box : null;
    var shape;
    if (sc && sc.box && sc.box.length >= 3) {
      var c = polyCenter(sc.box);
      shape = sc.box.map(function (p) { return [p[0] - c[0], p[1] - c[1]]; });
    } else {
      var hz = DEFAULT_BOX[0] / 2, hy = DEFAULT_BOX[1] / 2;
      shape = [[-hz, -hy], [hz, -hy], [hz, hy], [-hz, hy]];
    }
    return shape.map(function (p) { return [w[0] + p[0], w[1] + p[1]]; });
  }
  function pointInPoly(px, poly) {
    var inside = false;
    for (var i = 0, j = poly.length - 1; i < poly.length; j = i++) {
      var xi = poly[i][0], yi = poly[i][1], xj = poly[j][0], yj = poly[j][1];
      if ((yi > px[1]) !== (yj > px[1]) && px[0] < (xj - xi) * (px[1] - yi) / (yj - yi) + xi) inside = !inside;
    }
    return inside;
  }
  function distToSegment(p, a, b) {
    var dx = b[0] - a[0], dy = b[1] - a[1];
    var l2 = dx * dx + dy * dy;
    var t = l2 ? Math.max(0, Math.min(1, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2)) : 0;
    return Math.hypot(p[0] - a[0] - t * dx, p[1] - a[1] - t * dy);
  }
  function hitBox(px) {
    if ($("task").value === "lift") return false;
    var box = dragBox();
    if (!box) return false;
    var poly = box.map(function (p) { return worldToPx(p[0], p[1]); });
    if (pointInPoly(px, poly)) return true;
    for (var i = 0; i < poly.length; i++) {
      if (distToSegment(px, poly[i], poly[(i + 1) % poly.length]) <= HIT_SLOP_PX) return true;
    }
    return false;
  }

  // ------------------------------------------------------------------ reach map state
  var reach = { token: 0, job: null, key: null, cells: [], grid: null, timer: null, ctl: null, state: "off", done: 0, total: 0, error: null };
  var hatch = null;
  function hatchPattern(ctx) {
    if (!hatch) {
      var c = document.createElement("canvas");
      c.width = 8; c.height = 8;
      var g = c.getContext("2d");
      g.fillStyle = "#e4e4e4"; g.fillRect(0, 0, 8, 8);
      g.strokeStyle = "#9a9a9a"; g.lineWidth = 1.2;
      g.beginPath(); g.moveTo(0, 8); g.lineTo(8, 0); g.moveTo(-2, 2); g.lineTo(2, -2); g.moveTo(6, 10); g.lineTo(10, 6); g.stroke();
      hatch = c;
    }
    return ctx.createPattern(hatch, "repeat");
  }
  var VIRIDIS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
  function viridis(t) {
    t = Math.max(0, Math.min(1, t));
    var x = t * (VIRIDIS.length - 1), i = Math.min(VIRIDIS.length - 2, Math.floor(x)), f = x - i;
    var a = VIRIDIS[i], b = VIRIDIS[i + 1];
    return "rgb(" + [0, 1, 2].map(function (k) { return Math.round(a[k] + f * (b[k] - a[k])); }).join(",") + ")";
  }
  var INF_COLOR = "#7fd8ff";
  function reachRange() {
    var lo = Infinity, hi = -Infinity;
    reach.cells.forEach(function (c) {
      if (c.success && typeof c.endurance_s === "number" && isFinite(c.endurance_s) && c.endurance_s > 0) {
        lo = Math.min(lo, c.endurance_s); hi = Math.max(hi, c.endurance_s);
      }
    });
    if (!isFinite(lo)) return null;
    if (hi <= lo * 1.5) { lo /= 1.5; hi *= 1.5; }
    return [lo, hi];
  }
  function stepOf(values) {
    var u = values.slice().sort(function (a, b) { return a - b; });
    var best = Infinity;
    for (var i = 1; i < u.length; i++) {
      var d = u[i] - u[i - 1];
      if (d > 1e-6 && d < best) best = d;
    }
    return isFinite(best) ? best : null;
  }
  function reachSteps() {
    var g = reach.grid;
    if (g && g.z && g.y && g.z.length === 3 && g.y.length === 3) {
      var sz = g.z[2] > 1 ? (g.z[1] - g.z[0]) / (g.z[2] - 1) : null, sy = g.y[2] > 1 ? (g.y[1] - g.y[0]) / (g.y[2] - 1) : null;
      if (sz || sy) return [Math.abs(sz || sy), Math.abs(sy || sz)];
    }
    var zs = reach.cells.map(function (c) { return c.z; }), ys = reach.cells.map(function (c) { return c.y; });
    var a = stepOf(zs), b = stepOf(ys);
    return [a || b || 0.05, b || a || 0.05];
  }
  function drawReach(ctx) {
    if (!reach.cells.length) return;
    var range = reachRange();
    var st = reachSteps();
    var wpx = st[0] * SCALE, hpx = st[1] * SCALE;
    var pat = hatchPattern(ctx);
    ctx.save();
    ctx.globalAlpha = 0.85;
    reach.cells.forEach(function (c) {
      if (typeof c.z !== "number" || typeof c.y !== "number") return;
      var p = worldToPx(c.z, c.y);
      var x = p[0] - wpx / 2, y = p[1] - hpx / 2;
      if (!c.success || c.endurance_s === null || c.endurance_s === undefined) {
        ctx.fillStyle = pat;
      } else if (isInf(c.endurance_s)) {
        ctx.fillStyle = INF_COLOR;
      } else if (range) {
        var t = (Math.log(c.endurance_s) - Math.log(range[0])) / (Math.log(range[1]) - Math.log(range[0]));
        ctx.fillStyle = viridis(t);
      } else {
        ctx.fillStyle = viridis(0.5);
      }
      ctx.fillRect(x, y, wpx + 0.5, hpx + 0.5); // +0.5: no seams
    });
    ctx.restore();
  }
  function renderReachLegend() {
    var show = reach.state !== "off" && reach.cells.length > 0;
    $("reach-legend").hidden = !show;
    if (!show) return;
    var stops = [];
    for (var i = 0; i <= 10; i++) stops.push(viridis(i / 10) + " " + (i * 10) + "%");
    var g = "linear-gradient(90deg," + stops.join(",") + ")";
    if ($("reach-gradient").style.background !== g) $("reach-gradient").style.background = g;
    var range = reachRange();
    var html = "";
    if (range) {
      var lo = range[0], hi = range[1], mid = Math.sqrt(lo * hi);
      html = [lo, mid, hi].map(function (v, k) {
        return '<span style="left:' + (k * 50) + '%">' + esc(fmtShortSeconds(v)) + "</span>";
      }).join("");
    } else {
      html = '<span style="left:0">no finite endurance yet</span>';
    }
    if ($("reach-ticks").innerHTML !== html) $("reach-ticks").innerHTML = html;
  }

  // ------------------------------------------------------------------ side view
  function drawSide() {
    var c = $("side-view");
    var ctx = setupCanvas(c, SIDE_W, SIDE_H);
    ctx.clearRect(0, 0, SIDE_W, SIDE_H);
    ctx.fillStyle = "#fbfcfd";
    ctx.fillRect(0, 0, SIDE_W, SIDE_H);

    // grid every 0.2 m, labelled
    ctx.save();
    ctx.strokeStyle = "#eceff3"; ctx.lineWidth = 1;
    ctx.font = "10px sans-serif"; ctx.fillStyle = "#8a93a3";
    var v, p;
    for (v = -0.6; v <= 1.2001; v += 0.2) {
      p = worldToPx(v, 0);
      ctx.beginPath(); ctx.moveTo(Math.round(p[0]) + 0.5, 0); ctx.lineTo(Math.round(p[0]) + 0.5, SIDE_H); ctx.stroke();
    }
    for (v = 0; v <= 1.9001; v += 0.2) {
      p = worldToPx(0, v);
      ctx.beginPath(); ctx.moveTo(0, Math.round(p[1]) + 0.5); ctx.lineTo(SIDE_W, Math.round(p[1]) + 0.5); ctx.stroke();
    }
    ctx.restore();

    drawReach(ctx);

    // labels of the grid (over the heat map)
    ctx.save();
    ctx.font = "10px sans-serif"; ctx.fillStyle = "#5d6678";
    ctx.textAlign = "center"; ctx.textBaseline = "top";
    for (v = -0.4; v <= 1.0001; v += 0.2) {
      p = worldToPx(v, 0);
      ctx.fillText(v.toFixed(1).replace("-0.0", "0.0"), p[0], 3);
    }
    ctx.textAlign = "left"; ctx.textBaseline = "middle";
    for (v = 0.2; v <= 1.8001; v += 0.2) {
      p = worldToPx(0, v);
      ctx.fillText(v.toFixed(1), 3, p[1]);
    }
    ctx.textAlign = "right"; ctx.textBaseline = "top";
    ctx.fillText("z (m) →", SIDE_W - 4, 16);
    ctx.textAlign = "left"; ctx.textBaseline = "top";
    ctx.fillText("y (m) ↑", 3, 16);
    ctx.restore();

    // ground
    var g = worldToPx(0, 0);
    ctx.save();
    ctx.fillStyle = "rgba(120,110,95,0.10)";
    ctx.fillRect(0, g[1], SIDE_W, SIDE_H - g[1]);
    ctx.strokeStyle = "#5b5346"; ctx.lineWidth = 1.5;
    ctx.beginPath(); ctx.moveTo(0, g[1]); ctx.lineTo(SIDE_W, g[1]); ctx.stroke();
    ctx.restore();

    var sc = sceneOf(current);
    var alpha = stale ? 0.4 : 1;
    if (sc) drawScene(ctx, sc, alpha);

    // the box at the form's wrist when it is not (yet) where the scene's box is
    var box = dragBox();
    var w = formWrist();
    var scBoxC = sc && sc.box ? polyCenter(sc.box) : null;
    if (box && $("task").value !== "lift" && (!scBoxC || !w || Math.hypot(scBoxC[0] - w[0], scBoxC[1] - w[1]) > 5e-4)) {
      ctx.save();
      ctx.setLineDash([5, 4]);
      ctx.strokeStyle = "#7a5a2a"; ctx.lineWidth = 1.5;
      ctx.fillStyle = "rgba(214,170,102,0.25)";
      polyPath(ctx, box); ctx.fill(); ctx.stroke();
      ctx.restore();
    }
    // wrist target (the form's)
    if (w && $("task").value !== "lift") drawCross(ctx, w, "#7a2bb8");

    if (current && !current.success) {
      ctx.save();
      ctx.font = "bold 13px sans-serif"; ctx.fillStyle = "#c62828"; ctx.textAlign = "center";
      ctx.fillText("no answer", SIDE_W / 2, 40);
      ctx.restore();
    }
  }
  function polyPath(ctx, poly) {
    ctx.beginPath();
    poly.forEach(function (q, i) {
      var p = worldToPx(q[0], q[1]);
      if (i === 0) ctx.moveTo(p[0], p[1]); else ctx.lineTo(p[0], p[1]);
    });
    ctx.closePath();
  }
  function drawCross(ctx, w, color) {
    var p = worldToPx(w[0], w[1]);
    ctx.save();
    ctx.strokeStyle = color; ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(p[0] - 6, p[1] - 6); ctx.lineTo(p[0] + 6, p[1] + 6);
    ctx.moveTo(p[0] + 6, p[1] - 6); ctx.lineTo(p[0] - 6, p[1] + 6);
    ctx.stroke();
    ctx.restore();
  }
  function drawScene(ctx, sc, alpha) {
    var pts = sc.points || {};
    ctx.save();
    ctx.globalAlpha = alpha;
    ctx.lineCap = "round"; ctx.lineJoin = "round";
    // foot support, just under the ground line
    if (sc.support && sc.support.length === 2) {
      var a = worldToPx(sc.support[0], 0), b = worldToPx(sc.support[1], 0);
      ctx.strokeStyle = "#1f6fd6"; ctx.lineWidth = 4;
      ctx.beginPath(); ctx.moveTo(a[0], a[1] + 3); ctx.lineTo(b[0], b[1] + 3); ctx.stroke();
    }
    // box (behind the arm)
    if (sc.box && sc.box.length >= 3) {
      ctx.fillStyle = "rgba(214,170,102,0.85)"; ctx.strokeStyle = "#7a5a2a"; ctx.lineWidth = 1.5;
      polyPath(ctx, sc.box); ctx.fill(); ctx.stroke();
    }
    // segments
    ctx.strokeStyle = "#3b4252"; ctx.lineWidth = 5;
    (sc.segments || []).forEach(function (s) {
      var p = pts[s[0]], q = pts[s[1]];
      if (!p || !q) return;
      var A = worldToPx(p[0], p[1]), B = worldToPx(q[0], q[1]);
      ctx.beginPath(); ctx.moveTo(A[0], A[1]); ctx.lineTo(B[0], B[1]); ctx.stroke();
    });
    // head
    if (sc.head && sc.head.center) {
      var h = worldToPx(sc.head.center[0], sc.head.center[1]);
      ctx.fillStyle = "#e9ecf2"; ctx.strokeStyle = "#3b4252"; ctx.lineWidth = 2.5;
      ctx.beginPath(); ctx.arc(h[0], h[1], (sc.head.radius || 0.11) * SCALE, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    }
    // fatigue joints
    ctx.font = "10px sans-serif"; ctx.textBaseline = "middle";
    (sc.joints || []).forEach(function (j) {
      if (!j.point) return;
      var p = worldToPx(j.point[0], j.point[1]);
      ctx.fillStyle = tlColor(j.target_load);
      ctx.strokeStyle = j.fails ? "#d00000" : "#ffffff";
      ctx.lineWidth = j.fails ? 3 : 1.5;
      ctx.beginPath(); ctx.arc(p[0], p[1], 7, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
      if (j.fails) {
        ctx.strokeStyle = "rgba(208,0,0,0.6)"; ctx.lineWidth = 1.2;
        ctx.beginPath(); ctx.arc(p[0], p[1], 11, 0, 2 * Math.PI); ctx.stroke();
      }
      ctx.fillStyle = j.fails ? "#b00000" : "#2c3342";
      ctx.textAlign = "right";
      var label = j.name + (typeof j.target_load === "number" ? " " + j.target_load.toFixed(2) : "");
      ctx.fillText(label, p[0] - 13, p[1] + (j.name === "hip" ? 10 : 0));
    });
    // ZMP
    if (typeof sc.zmp_z === "number") {
      var zp = worldToPx(sc.zmp_z, 0);
      ctx.fillStyle = "#d62d20";
      ctx.beginPath(); ctx.moveTo(zp[0], zp[1] + 1); ctx.lineTo(zp[0] - 6, zp[1] + 11); ctx.lineTo(zp[0] + 6, zp[1] + 11); ctx.closePath(); ctx.fill();
    }
    // COM (quartered circle)
    if (sc.com) {
      var cp = worldToPx(sc.com[0], sc.com[1]);
      ctx.fillStyle = "#fff"; ctx.strokeStyle = "#000"; ctx.lineWidth = 1.2;
      ctx.beginPath(); ctx.arc(cp[0], cp[1], 6, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
      ctx.fillStyle = "#000";
      ctx.beginPath(); ctx.moveTo(cp[0], cp[1]); ctx.arc(cp[0], cp[1], 6, -Math.PI / 2, 0); ctx.closePath(); ctx.fill();
      ctx.beginPath(); ctx.moveTo(cp[0], cp[1]); ctx.arc(cp[0], cp[1], 6, Math.PI / 2, Math.PI); ctx.closePath(); ctx.fill();
    }
    if (sc.wrist_target) drawCross(ctx, sc.wrist_target, "rgba(122,43,184,0.6)");
    ctx.restore();
  }

  // ------------------------------------------------------------------ fatigue plot
  function niceTicks(lo, hi, n) {
    var span = hi - lo;
    if (!(span > 0)) return [lo];
    var step = Math.pow(10, Math.floor(Math.log10(span / n)));
    var err = span / n / step;
    if (err >= 7.5) step *= 10; else if (err >= 3.5) step *= 5; else if (err >= 1.5) step *= 2;
    var out = [];
    for (var v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Math.round(v / step) * step);
    return out;
  }
  function drawFatigue(res) {
    var c = $("fatigue-plot");
    var ctx = setupCanvas(c, PLOT_W, PLOT_H);
    ctx.clearRect(0, 0, PLOT_W, PLOT_H);
    var legend = $("fatigue-legend");
    var curves = res && res.success && res.view ? res.view.curves : null;
    var joints = curves && curves.joints ? curves.joints : null;
    var names = joints ? Object.keys(joints) : [];
    if (!names.length) {
      legend.innerHTML = "";
      $("fatigue-plot-title").textContent = "fatigue";
      ctx.fillStyle = "#8a93a3"; ctx.font = "12px sans-serif"; ctx.textAlign = "center";
      ctx.fillText(res && !res.success ? "no answer" : "no curves", PLOT_W / 2, PLOT_H / 2);
      return;
    }
    var byCycle = names.some(function (n) { return Array.isArray(joints[n].cycle); });
    var xKey = byCycle ? "cycle" : "t";
    var xmin = Infinity, xmax = -Infinity;
    names.forEach(function (n) {
      (joints[n][xKey] || []).forEach(function (x) { if (typeof x === "number" && isFinite(x)) { xmin = Math.min(xmin, x); xmax = Math.max(xmax, x); } });
    });
    if (!byCycle) {
      xmin = 0;
      if (typeof curves.t_end_s === "number" && isFinite(curves.t_end_s) && curves.t_end_s > 0) xmax = Math.max(curves.t_end_s, isFinite(xmax) ? xmax : 0);
    }
    if (!isFinite(xmin) || !isFinite(xmax)) { xmin = 0; xmax = 1; }
    if (xmax <= xmin) xmax = xmin + 1;
    var L = 36, R = 8, T = 8, B = 28;
    var pw = PLOT_W - L - R, ph = PLOT_H - T - B;
    function X(x) { return L + (x - xmin) / (xmax - xmin) * pw; }
    function Y(y) { return T + (1 - y) * ph; }
    // axes and ticks
    ctx.strokeStyle = "#cfd4dc"; ctx.lineWidth = 1; ctx.font = "10px sans-serif"; ctx.fillStyle = "#5d6678";
    ctx.textAlign = "right"; ctx.textBaseline = "middle";
    [0, 0.25, 0.5, 0.75, 1].forEach(function (y) {
      ctx.beginPath(); ctx.moveTo(L, Math.round(Y(y)) + 0.5); ctx.lineTo(L + pw, Math.round(Y(y)) + 0.5); ctx.stroke();
      ctx.fillText(y.toFixed(2), L - 3, Y(y));
    });
    ctx.textAlign = "center"; ctx.textBaseline = "top";
    var xt = niceTicks(xmin, xmax, 5);
    if (byCycle) xt = xt.filter(function (x) { return Math.abs(x - Math.round(x)) < 1e-9; });
    xt.forEach(function (x) {
      ctx.beginPath(); ctx.moveTo(Math.round(X(x)) + 0.5, T + ph); ctx.lineTo(Math.round(X(x)) + 0.5, T + ph + 3); ctx.stroke();
      ctx.fillText(String(+x.toPrecision(6)), X(x), T + ph + 4);
    });
    ctx.strokeStyle = "#8a93a3";
    ctx.beginPath(); ctx.moveTo(L, T); ctx.lineTo(L, T + ph); ctx.lineTo(L + pw, T + ph); ctx.stroke();
    ctx.fillStyle = "#3a4661";
    ctx.textAlign = "right"; ctx.textBaseline = "bottom";
    ctx.fillText(byCycle ? "cycle (–)" : "t (s)", L + pw, PLOT_H - 1);
    ctx.save();
    ctx.translate(10, T + ph / 2); ctx.rotate(-Math.PI / 2);
    ctx.textAlign = "center"; ctx.textBaseline = "middle";
    ctx.fillText(byCycle ? "RC at cycle end (–)" : "RC, TL (–)", 0, 0);
    ctx.restore();
    // curves
    ctx.save();
    ctx.beginPath(); ctx.rect(L, T - 2, pw, ph + 4); ctx.clip();
    var failing = (res.view.failing_joints || []);
    names.forEach(function (n, i) {
      var d = joints[n], xs = d[xKey] || [], rc = d.RC || [];
      var col = jointColor(n, i);
      if (typeof d.TL === "number") {
        ctx.strokeStyle = col; ctx.lineWidth = 1.2; ctx.setLineDash([5, 4]);
        ctx.beginPath(); ctx.moveTo(L, Y(d.TL)); ctx.lineTo(L + pw, Y(d.TL)); ctx.stroke();
        ctx.setLineDash([]);
      }
      ctx.strokeStyle = col; ctx.lineWidth = failing.indexOf(n) >= 0 ? 2.4 : 1.6;
      ctx.beginPath();
      var started = false;
      for (var k = 0; k < Math.min(xs.length, rc.length); k++) {
        if (typeof xs[k] !== "number" || typeof rc[k] !== "number") continue;
        if (!started) { ctx.moveTo(X(xs[k]), Y(rc[k])); started = true; } else ctx.lineTo(X(xs[k]), Y(rc[k]));
      }
      ctx.stroke();
      if (byCycle && xs.length <= 60) {
        ctx.fillStyle = col;
        for (k = 0; k < Math.min(xs.length, rc.length); k++) {
          ctx.beginPath(); ctx.arc(X(xs[k]), Y(rc[k]), 2, 0, 2 * Math.PI); ctx.fill();
        }
      }
    });
    // the endurance time
    var Tend = res.view.endurance_s;
    if (!byCycle && typeof Tend === "number" && isFinite(Tend) && Tend > xmin && Tend <= xmax) {
      ctx.strokeStyle = "#555"; ctx.lineWidth = 1; ctx.setLineDash([2, 3]);
      ctx.beginPath(); ctx.moveTo(X(Tend), T); ctx.lineTo(X(Tend), T + ph); ctx.stroke();
      ctx.setLineDash([]);
      ctx.fillStyle = "#555"; ctx.textAlign = "right"; ctx.textBaseline = "top"; ctx.font = "10px sans-serif";
      ctx.fillText("T", X(Tend) - 3, T + 2);
    }
    ctx.restore();
    $("fatigue-plot-title").textContent = byCycle
      ? "fatigue over cycles: residual capacity RC at the end of each cycle"
      : "fatigue over the hold: residual capacity RC = M_R + M_A (dashed: target load TL)";
    legend.innerHTML = names.map(function (n, i) {
      return '<span class="fp-key"><i style="background:' + jointColor(n, i) + '"></i>' + esc(n) +
        (failing.indexOf(n) >= 0 ? " (fails)" : "") + "</span>";
    }).join("");
  }

  // ------------------------------------------------------------------ the answer panel
  function setText(id, text) { var el = $(id); if (el.textContent !== text) el.textContent = text; }
  function setStatus(text) { setText("status", text); }
  function markStale(on) {
    var changed = stale !== on;
    stale = on;
    $("answer").classList.toggle("stale", on);
    if (on) $("meshcat-wrap").classList.add("stale");
    if (on) setExports(null);
    if (changed && drawReady) drawSide();
  }
  function setExports(res) {
    var ok = res && res.success && res.exports;
    [["json", "result.json"], ["png", "figure.png"], ["svg", "figure.svg"], ["report", null]].forEach(function (e) {
      var a = $("export-" + e[0]);
      var href = ok ? res.exports[e[0]] : null;
      if (href) {
        a.setAttribute("href", href);
        a.classList.remove("disabled");
        a.removeAttribute("aria-disabled");
        if (e[1]) a.setAttribute("download", (res.key ? "fatigue-posture-" + res.key.slice(0, 8) + "-" : "") + e[1]);
        else { a.setAttribute("target", "_blank"); a.setAttribute("rel", "noopener"); }
      } else {
        a.removeAttribute("href");
        a.classList.add("disabled");
        a.setAttribute("aria-disabled", "true");
        a.removeAttribute("download");
      }
    });
  }
  function fmtCycles(c, would, held) {
    if (isInf(c)) return "∞ (never fails)";
    if ((c === null || c === undefined) && typeof would === "number")
      return "none: all " + held + " cycles held (repeated, it would fail in cycle " + would + ")";
    if (c === null || c === undefined) return "no failure in the cycles simulated";
    return String(c);
  }
  function renderAnswer(res) {
    var v = res.view || {};
    var kind = res.kind || (current && current.kind);
    var cyclesRow = document.querySelector('[data-row="cycles"]'), nioshRow = document.querySelector('[data-row="niosh"]');
    cyclesRow.hidden = !(kind === "workrest" || kind === "lift");
    nioshRow.hidden = kind !== "lift";
    var end = $("endurance");
    if (!res.success) {
      setText("endurance", "no answer");
      end.classList.add("fp-noanswer");
      setText("failing-joints", "–");
      setText("cycles-to-failure", "–");
      setText("niosh", "–");
      setText("headline", "no answer: " + (res.message || "the solver found no answer"));
      $("alternatives").innerHTML = "–";
      return;
    }
    end.classList.remove("fp-noanswer");
    setText("endurance", fmtSeconds(v.endurance_s));
    var fj = v.failing_joints || [];
    setText("failing-joints", fj.length ? fj.join(", ") : (isInf(v.endurance_s) ? "none (held forever)" : "none"));
    setText("cycles-to-failure", kind === "workrest" || kind === "lift" ? fmtCycles(v.cycles_to_failure, v.would_fail_in_cycle, v.cycles_completed) : "–");
    if (v.niosh && typeof v.niosh === "object") {
      var rwl = v.niosh.rwl_kg, li = v.niosh.lifting_index;
      setText("niosh", "RWL " + (typeof rwl === "number" ? rwl.toFixed(1) + " kg" : "–") +
        ", lifting index " + (typeof li === "number" ? li.toFixed(2) : "–"));
    } else setText("niosh", "–");
    setText("headline", res.headline || res.message || "");
    var alts = v.alternatives || [];
    if (!alts.length) {
      $("alternatives").innerHTML = '<span class="fp-muted">none found</span>';
    } else {
      $("alternatives").innerHTML = "<table><thead><tr><th>#</th><th>posture</th><th class=\"fp-numcell\">endurance</th><th>failing joints</th></tr></thead><tbody>" +
        alts.map(function (a, i) {
          return "<tr><td>" + (i + 1) + "</td><td>" + esc(a.label || "") + '</td><td class="fp-numcell">' + esc(fmtSeconds(a.endurance_s)) +
            "</td><td>" + esc(fmtJoints(a.failing_joints)) + "</td></tr>";
        }).join("") + "</tbody></table>";
    }
  }

  // ------------------------------------------------------------------ the run lane
  function header(lane) { return { "Content-Type": "application/json", "X-Channel": CHANNEL + "-" + lane }; }
  function abortRun() {
    if (runCtl) { runCtl.abort(); runCtl = null; }
  }
  function startSolveTimer(task) {
    clearInterval(solveTimer);
    solveStart = now();
    var base = task === "lift" ? "solving the lift (can take a minute)…" : "solving…";
    setStatus(base);
    if (task === "lift") {
      solveTimer = setInterval(function () {
        if (fp.state !== "solving") { clearInterval(solveTimer); return; }
        var s = Math.round((now() - solveStart) / 1000);
        setText("status", base + (s >= 2 ? " " + s + " s" : ""));
      }, 1000);
    }
  }
  /** The form changed (or is about to be sent): mark the answer stale right away. */
  function inputHappened() {
    pendingInputT = now();
    if (fp.state !== "solving") setState("solving");
    markStale(true);
    // the max load shown is for the inputs before this change: grey it until it is asked again
    if ($("max-load-answer").className === "fp-answer") $("max-load-answer").className = "fp-answer stale";
    startSolveTimer($("task").value);
  }

  /** Build the request from the form and send it (unless it equals the one in flight or shown). Returns the seq or null. */
  function flushRun() {
    clearTimeout(debounceTimer);
    debounceTimer = null;
    rafPending = false;
    var b = buildRun();
    errs.client = b.errs;
    invalidInputs = b.bad;
    // a client-side error of the max-load field is the max-load lane's, not the run's
    if (Object.keys(b.errs).length) {
      errs.run = {};
      general.run = "";
      renderErrors();
      abortRun();
      gen++;
      lastSentJSON = null;
      clearInterval(solveTimer);
      setState("error");
      markStale(true);
      setStatus("not solved: fix the form");
      return null;
    }
    renderErrors();
    var body = { task: b.task, request: b.request };
    var json = JSON.stringify(body);
    maybeRestartReach();
    if (json === lastSentJSON) {
      // the same inputs as the last request: its answer (in flight, shown, or its error) stands
      if (!runCtl && fp.state === "solving") {
        clearInterval(solveTimer);
        if (lastOutcome === "shown" && fp.shown === fp.seq && current) {
          setState("idle");
          markStale(false);
          setExports(current);
        } else {
          setState("error");
        }
        setStatus(lastStatusText || "ready");
        pendingInputT = null;
      }
      return null;
    }
    lastSentJSON = json;
    return sendRun(body, json, pendingInputT === null ? now() : pendingInputT);
  }
  var lastStatusText = ""; // status line of the last request's outcome
  var lastOutcome = null; // "shown" | "error"
  function failRun(text) {
    clearInterval(solveTimer);
    setState("error");
    markStale(true);
    lastOutcome = "error";
    lastStatusText = "not solved: " + text;
    setStatus(lastStatusText);
  }

  function sendRun(body, json, inputT) {
    abortRun();
    var mySeq = ++fp.seq, myGen = gen;
    var ctl = new AbortController();
    runCtl = ctl;
    runTask = body.task;
    setState("solving");
    markStale(true);
    startSolveTimer(body.task);
    var isCurrent = function () { return mySeq === fp.seq && myGen === gen; };
    var hdr = header("run");
    hdr["X-Seq"] = String(mySeq); // the server orders this channel by it, not by arrival
    fetch("/app/run", { method: "POST", headers: hdr, body: json, signal: ctl.signal })
      .then(function (resp) {
        return resp.text().then(function (text) {
          var data = null;
          try { data = text ? JSON.parse(text) : null; } catch (e) { data = null; }
          return { resp: resp, data: data, text: text };
        });
      })
      .then(function (r) {
        if (!isCurrent()) return;
        if (runCtl === ctl) runCtl = null;
        var st = r.resp.status, data = r.data;
        if (st === 409 || (data && data.superseded)) {
          // superseded by a newer request on the channel: ignored; re-sent once if it is (still) ours
          if (!retried[mySeq]) { retried[mySeq] = true; lastSentJSON = null; var s = sendRun(body, json, inputT); retried[s] = true; lastSentJSON = json; }
          return;
        }
        if (st === 422 && data) {
          var slot = slotFor(data.field, body.task);
          errs.run = {};
          general.run = "";
          if (slot) errs.run[slot] = data.error; else general.run = data.error;
          general.result = "";
          renderErrors();
          failRun(data.error || "invalid input");
          return;
        }
        if (!r.resp.ok || !data) {
          errs.run = {};
          general.run = (data && data.error) ? "server error: " + data.error : "server error (HTTP " + st + ")";
          renderErrors();
          lastSentJSON = null; // the same inputs may be tried again
          failRun(general.run);
          return;
        }
        showResult(data, mySeq, inputT);
      })
      .catch(function (err) {
        if (err && err.name === "AbortError") return;
        if (!isCurrent()) return;
        if (runCtl === ctl) runCtl = null;
        errs.run = {};
        general.run = "cannot reach the server (" + (err && err.message ? err.message : err) + ")";
        renderErrors();
        lastSentJSON = null;
        failRun(general.run);
      });
    return mySeq;
  }

  function showResult(data, seq, inputT) {
    errs.run = {};
    general.run = "";
    general.result = data.success ? "" : (data.message || "no answer");
    renderErrors();
    current = data;
    fp.lastResponse = data;
    fp.shown = seq;
    fp.shownSeqs.push(seq);
    stale = false;
    $("answer").classList.remove("stale");
    // the 3D view stays greyed until this answer's scene is drawn (requestScene)
    renderAnswer(data);
    drawSide();
    drawFatigue(data);
    var lat = now() - inputT;
    fp.latencies.push(lat);
    clearInterval(solveTimer);
    setState("idle");
    pendingInputT = null;
    var server = typeof data.elapsed_ms === "number" ? " (server " + data.elapsed_ms.toFixed(0) + " ms)" : "";
    lastOutcome = "shown";
    lastStatusText = (data.success ? "solved in " : "no answer, in ") + lat.toFixed(0) + " ms" + server;
    setStatus(lastStatusText);
    setExports(data);
    if (debounceTimer !== null || rafPending) {
      // the form changed again while this answer was on its way: shown, but not as current
      markStale(true);
      setState("solving");
      startSolveTimer($("task").value);
      pendingInputT = now();
    }
    requestScene(data, seq);
  }

  // ------------------------------------------------------------------ the 3D view
  var viewer = null, sceneCtl = null;
  function initMeshcat() {
    var note = $("meshcat-note");
    try {
      if (window.MeshCat && window.MeshCat.Viewer) {
        var pane = $("meshcat-pane");
        viewer = new window.MeshCat.Viewer(pane);
        // meshcat sizes its canvas to the window's height by default: size it to the pane instead
        if (typeof viewer.set_3d_pane_size === "function") {
          var own = viewer.set_3d_pane_size;
          viewer.set_3d_pane_size = function (w, h) {
            return own.call(viewer, w === undefined ? pane.offsetWidth : w, h === undefined ? pane.offsetHeight : h);
          };
          viewer.set_3d_pane_size();
          if (window.ResizeObserver) new ResizeObserver(function () { viewer.set_3d_pane_size(); }).observe(pane);
        }
        note.textContent = "3D view (drag to orbit)";
      } else {
        note.textContent = "3D view unavailable: the meshcat viewer script did not load";
      }
    } catch (e) {
      viewer = null;
      note.textContent = "3D view unavailable: " + (e && e.message ? e.message : e);
    }
  }
  function b64ToBytes(b64) {
    var s = atob(b64), a = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
    return a;
  }
  function clear3d() {
    if (!viewer) return;
    try { viewer.handle_command({ type: "delete", path: "/meshcat/fatigue_posture" }); } catch (e) { /* nothing drawn yet */ }
  }
  var sceneTimer = null;
  var scriptedDrag = false; // fpSetWrist(z, y, true): a drag step sent by a script (tests, the latency benchmark)
  function requestScene(res, seq) {
    if (!viewer) return;
    clearTimeout(sceneTimer);
    if (sceneCtl) { sceneCtl.abort(); sceneCtl = null; }
    if ((drag || scriptedDrag) && res.success) {
      // while the box is dragged, results come fast: build the 3D scene of the one that stays
      sceneTimer = setTimeout(function () { if (fp.shown === seq) requestScene(res, seq); }, 200);
      return;
    }
    if (!res.success || !res.key) {
      clear3d();
      $("meshcat-note").textContent = "3D view: no answer";
      return;
    }
    var ctl = new AbortController();
    sceneCtl = ctl;
    var t3 = now();
    fetch("/app/scene", { method: "POST", headers: header("scene"), body: JSON.stringify({ key: res.key }), signal: ctl.signal })
      .then(function (resp) { return resp.json().then(function (d) { return { ok: resp.ok, d: d }; }); })
      .then(function (r) {
        if (sceneCtl === ctl) sceneCtl = null;
        if (fp.shown !== seq || !current || current.key !== res.key) return; // a newer result arrived meanwhile
        if (!r.ok || !r.d || !Array.isArray(r.d.commands)) {
          $("meshcat-note").textContent = "3D view: " + (r.d && r.d.error ? r.d.error : "no scene");
          return;
        }
        clear3d();
        r.d.commands.forEach(function (c) {
          try { viewer.handle_command_bytearray(b64ToBytes(c)); } catch (e) { /* one bad command: keep the rest */ }
        });
        if (!stale) $("meshcat-wrap").classList.remove("stale");
        $("meshcat-note").textContent = "3D view (drag to orbit)";
        // the scene is drawn on the next animation frame: time it after the one following
        requestAnimationFrame(function () {
          requestAnimationFrame(function () { fp.scene3d = { shown: seq, ms: now() - t3 }; });
        });
      })
      .catch(function (err) {
        if (err && err.name === "AbortError") return;
        $("meshcat-note").textContent = "3D view: cannot load the scene";
      });
  }

  // ------------------------------------------------------------------ max load
  var mlTimer = null, mlCtl = null, mlLastJSON = null, mlGen = 0;
  function scheduleMaxLoad(delay) {
    clearTimeout(mlTimer);
    mlTimer = setTimeout(runMaxLoad, delay === undefined ? MAXLOAD_DEBOUNCE_MS : delay);
  }
  function setMaxLoadAnswer(text, cls) {
    var el = $("max-load-answer");
    el.textContent = text;
    el.className = cls || "fp-muted";
  }
  function runMaxLoad() {
    clearTimeout(mlTimer);
    var raw = ($("max_load_T").value || "").trim();
    errs.maxload = {};
    var myGen = ++mlGen;
    if (raw === "") {
      if (mlCtl) { mlCtl.abort(); mlCtl = null; }
      mlLastJSON = null;
      renderErrors();
      setMaxLoadAnswer("enter T for the heaviest box held T seconds at the wrist");
      return;
    }
    var T = Number(raw);
    if (!isFinite(T)) {
      if (mlCtl) { mlCtl.abort(); mlCtl = null; }
      mlLastJSON = null;
      errs.maxload.max_load_T = "must be a number";
      renderErrors();
      setMaxLoadAnswer("–");
      return;
    }
    var e = newCollector();
    var body = { required_endurance_s: T };
    var w = readWrist(e);
    if (w) body.wrist = w;
    fatigueAndSubject(e, body);
    renderErrors();
    if (Object.keys(e.errs).length) {
      if (mlCtl) { mlCtl.abort(); mlCtl = null; }
      mlLastJSON = null;
      setMaxLoadAnswer("fix the form first", "fp-bad");
      return;
    }
    var json = JSON.stringify(body);
    if (json === mlLastJSON) return;
    mlLastJSON = json;
    if (mlCtl) mlCtl.abort();
    var ctl = new AbortController();
    mlCtl = ctl;
    setMaxLoadAnswer("computing the max load for " + T + " s…");
    fetch("/api/max-load", { method: "POST", headers: header("maxload"), body: json, signal: ctl.signal })
      .then(function (resp) { return resp.text().then(function (t) { var d = null; try { d = JSON.parse(t); } catch (x) { d = null; } return { resp: resp, d: d }; }); })
      .then(function (r) {
        if (myGen !== mlGen) return;
        if (mlCtl === ctl) mlCtl = null;
        var st = r.resp.status, d = r.d;
        if (st === 409) return;
        if (st === 422 && d) {
          if (d.field === "required_endurance_s" || d.field === "max_load_T") {
            errs.maxload.max_load_T = d.error;
            renderErrors();
            setMaxLoadAnswer("–");
          } else setMaxLoadAnswer(d.error, "fp-bad");
          return;
        }
        if (!r.resp.ok || !d) { mlLastJSON = null; setMaxLoadAnswer("server error: " + (d && d.error ? d.error : "HTTP " + st), "fp-bad"); return; }
        var o = Array.isArray(d) ? d[0] : d;
        if (!o) { setMaxLoadAnswer("no answer", "fp-bad"); return; }
        var mass = typeof o.max_mass_kg === "number" ? o.max_mass_kg : o.box_mass_kg;
        var Treq = typeof o.required_endurance_s === "number" ? o.required_endurance_s : T;
        if (o.success && typeof mass === "number") {
          var lim = o.limiting_joints && o.limiting_joints.length ? "; limited by " + o.limiting_joints.join(", ") : "";
          setMaxLoadAnswer("max load " + mass.toFixed(2) + " kg for " + Treq + " s" + lim, "fp-answer");
        } else {
          setMaxLoadAnswer("no answer: " + (o.message || "no feasible load"), "fp-bad");
        }
      })
      .catch(function (err) {
        if (err && err.name === "AbortError") return;
        if (myGen !== mlGen) return;
        mlLastJSON = null;
        setMaxLoadAnswer("cannot reach the server", "fp-bad");
      });
  }

  // ------------------------------------------------------------------ reach map (background job)
  function reachKeyOf(hold) {
    var q = {};
    Object.keys(hold.request).forEach(function (k) { if (k !== "wrist") q[k] = hold.request[k]; });
    return JSON.stringify(q);
  }
  function setReach(state, text) {
    reach.state = state;
    fp.reach = { state: state, done: reach.done, total: reach.total, job: reach.job };
    if (text !== undefined) setText("reach-status", text);
    var prog = $("reach-progress");
    prog.hidden = state === "off";
    prog.max = Math.max(1, reach.total || 1);
    prog.value = Math.min(reach.done || 0, prog.max);
    renderReachLegend();
  }
  function cancelJob(job) {
    if (!job) return;
    fetch("/api/jobs/" + encodeURIComponent(job), { method: "DELETE", headers: header("reach") }).catch(function () { /* gone */ });
  }
  function stopReach(off) {
    reach.token++;
    clearTimeout(reach.timer);
    if (reach.ctl) { reach.ctl.abort(); reach.ctl = null; }
    if (reach.job) cancelJob(reach.job); // a finished job too: harmless, and frees the server's copy
    reach.job = null;
    reach.cells = [];
    reach.grid = null;
    reach.done = 0;
    reach.total = 0;
    if (off) {
      reach.key = null;
      setReach("off", "reach map: off");
      drawSide();
    }
  }
  function maybeRestartReach() {
    if (!$("reach-toggle").checked) return;
    var hold = buildHold();
    if (Object.keys(hold.errs).length) return;
    if (reachKeyOf(hold) !== reach.key) startReach();
  }
  function startReach() {
    var hold = buildHold();
    if (Object.keys(hold.errs).length) {
      stopReach(false);
      reach.key = null;
      setReach("error", "reach map: fix the form first");
      drawSide();
      return;
    }
    stopReach(false);
    var token = reach.token;
    reach.key = reachKeyOf(hold);
    setReach("starting", "reach map: starting…");
    drawSide();
    var ctl = new AbortController();
    reach.ctl = ctl;
    fetch("/api/reach-map", { method: "POST", headers: header("reach"), body: JSON.stringify(hold.request), signal: ctl.signal })
      .then(function (resp) { return resp.text().then(function (t) { var d = null; try { d = JSON.parse(t); } catch (x) { d = null; } return { resp: resp, d: d }; }); })
      .then(function (r) {
        if (token !== reach.token) { if (r.d && r.d.job) cancelJob(r.d.job); return; }
        reach.ctl = null;
        if (r.resp.status === 409) return;
        if (!r.resp.ok || !r.d || !r.d.job) {
          reach.key = null;
          setReach("error", "reach map: " + (r.d && r.d.error ? r.d.error : "HTTP " + r.resp.status));
          return;
        }
        reach.job = r.d.job;
        reach.total = r.d.total || 0;
        if (r.d.grid) reach.grid = r.d.grid;
        setReach("running", "reach map: 0/" + reach.total + " wrist positions");
        pollReach(token);
      })
      .catch(function (err) {
        if (err && err.name === "AbortError") return;
        if (token !== reach.token) return;
        reach.key = null;
        setReach("error", "reach map: cannot reach the server");
      });
  }
  function pollReach(token) {
    if (token !== reach.token || !reach.job) return;
    var ctl = new AbortController();
    reach.ctl = ctl;
    // polls use their own lane: a poll must never supersede the job's request
    fetch("/api/jobs/" + encodeURIComponent(reach.job) + "?since=" + reach.cells.length, { headers: { "X-Channel": CHANNEL + "-reach-poll" }, signal: ctl.signal })
      .then(function (resp) { return resp.json().then(function (d) { return { resp: resp, d: d }; }); })
      .then(function (r) {
        if (token !== reach.token) return;
        reach.ctl = null;
        var d = r.d || {};
        if (!r.resp.ok) {
          setReach("failed", "reach map: " + (d.error || "HTTP " + r.resp.status));
          return;
        }
        if (Array.isArray(d.cells)) reach.cells = reach.cells.concat(d.cells);
        if (d.grid) reach.grid = d.grid;
        reach.done = typeof d.done === "number" ? d.done : reach.cells.length;
        reach.total = typeof d.total === "number" ? d.total : reach.total;
        var counts = "reach map: " + reach.done + "/" + reach.total + " wrist positions";
        if (d.state === "running" || d.state === undefined) {
          setReach("running", counts);
          reach.timer = setTimeout(function () { pollReach(token); }, REACH_POLL_MS);
        } else if (d.state === "done") {
          setReach("done", counts + " (done)");
        } else if (d.state === "cancelled") {
          setReach("cancelled", counts + " (cancelled)");
        } else {
          setReach("failed", "reach map failed: " + (d.error || d.state));
        }
        drawSide();
      })
      .catch(function (err) {
        if (err && err.name === "AbortError") return;
        if (token !== reach.token) return;
        // a lost poll: try again a little later
        reach.timer = setTimeout(function () { pollReach(token); }, 4 * REACH_POLL_MS);
      });
  }

  // ------------------------------------------------------------------ events
  function scheduleDragSolve() {
    if (rafPending) return;
    rafPending = true;
    var flush = function () { if (rafPending) flushRun(); };
    requestAnimationFrame(flush);
    setTimeout(flush, 50); // rAF does not run in a hidden tab
  }
  function fmtCoord(v) { return String(Math.round(v * 1000) / 1000); }
  function setWristFields(z, y) {
    $("wrist_z_m").value = fmtCoord(z);
    $("wrist_y_m").value = fmtCoord(y);
  }
  function eventPx(e) {
    var r = $("side-view").getBoundingClientRect();
    return [(e.clientX - r.left) * SIDE_W / r.width, (e.clientY - r.top) * SIDE_H / r.height];
  }
  function clampWorld(z, y) {
    return [Math.max(VIEW.z0, Math.min(VIEW.z1, z)), Math.max(0, Math.min(VIEW.y1, y))];
  }

  function onPointerDown(e) {
    if (e.button !== undefined && e.button !== 0) return;
    var p = eventPx(e);
    if (!hitBox(p)) return; // empty canvas: nothing happens
    e.preventDefault();
    var w = formWrist() || polyCenter(dragBox());
    var pw = pxToWorld(p[0], p[1]);
    drag = { offZ: pw[0] - w[0], offY: pw[1] - w[1], pointerId: e.pointerId };
    try { $("side-view").setPointerCapture(e.pointerId); } catch (x) { /* synthetic events */ }
    $("side-view").classList.add("fp-dragging");
  }
  function onPointerMove(e) {
    var c = $("side-view");
    var p = eventPx(e);
    if (!drag) {
      c.classList.toggle("fp-over-box", hitBox(p));
      return;
    }
    e.preventDefault();
    var pw = pxToWorld(p[0], p[1]);
    var w = clampWorld(pw[0] - drag.offZ, pw[1] - drag.offY);
    var before = $("wrist_z_m").value + "," + $("wrist_y_m").value;
    setWristFields(w[0], w[1]);
    if ($("wrist_z_m").value + "," + $("wrist_y_m").value === before) return;
    inputHappened();
    drawSide();
    scheduleDragSolve();
  }
  function onPointerUp(e) {
    if (!drag) return;
    var c = $("side-view");
    try { c.releasePointerCapture(drag.pointerId); } catch (x) { /* already released */ }
    drag = null;
    c.classList.remove("fp-dragging");
    if (rafPending) flushRun();
    if (($("max_load_T").value || "").trim()) scheduleMaxLoad();
  }

  function onFieldEvent(e) {
    var el = e.target;
    if (!el || !el.id) return;
    var id = el.id;
    if (id === "reach-toggle") return;
    if (id === "max_load_T") {
      if (e.type === "change") runMaxLoad(); else scheduleMaxLoad();
      return;
    }
    if (id === "task" || id === "fatigue_model") updateVisibility();
    var isText = el.tagName === "INPUT" && el.type === "text";
    if (!isText && e.type === "input") return; // selects and checkboxes: their change event
    if (isText && e.type === "input") {
      inputHappened();
      clearTimeout(debounceTimer);
      debounceTimer = setTimeout(flushRun, id === "preset" ? TEXT_DEBOUNCE_MS : DEBOUNCE_MS);
    } else {
      if (!isText) inputHappened();
      if (isText && pendingInputT === null) pendingInputT = now();
      flushRun();
    }
    if (($("max_load_T").value || "").trim()) scheduleMaxLoad();
  }

  // ------------------------------------------------------------------ public test hooks
  window.fpWorldToPx = function (z, y) { return worldToPx(Number(z), Number(y)); };
  window.fpBoxCenterPx = function () {
    var box = dragBox();
    if (!box) return null;
    var c = $("task").value === "lift" ? polyCenter(box) : (formWrist() || polyCenter(box));
    return worldToPx(c[0], c[1]);
  };
  /** The box centre in viewport (client) coordinates, for pointer events from a test. */
  window.fpBoxCenterClient = function () {
    var p = window.fpBoxCenterPx();
    if (!p) return null;
    var r = $("side-view").getBoundingClientRect();
    return [r.left + p[0] * r.width / SIDE_W, r.top + p[1] * r.height / SIDE_H];
  };
  /** Sets the wrist fields and sends the solve at once, as a drag step does; returns the seq sent (null: nothing new to send).
   *  dragging = true: as a step of a pointer drag (the 3D scene waits until the drag pauses; fpEndDrag() ends it). */
  window.fpSetWrist = function (z, y, dragging) {
    scriptedDrag = !!dragging;
    $("wrist_z_m").value = String(z);
    $("wrist_y_m").value = String(y);
    inputHappened();
    drawSide();
    return flushRun();
  };

  window.fpEndDrag = function () { scriptedDrag = false; };

  // ------------------------------------------------------------------ start
  function init() {
    setState("idle");
    var form = $("fp-form");
    form.addEventListener("input", onFieldEvent);
    form.addEventListener("change", onFieldEvent);
    $("reach-toggle").addEventListener("change", function () {
      if ($("reach-toggle").checked) startReach(); else stopReach(true);
    });
    var c = $("side-view");
    c.addEventListener("pointerdown", onPointerDown);
    c.addEventListener("pointermove", onPointerMove);
    c.addEventListener("pointerup", onPointerUp);
    c.addEventListener("pointercancel", onPointerUp);
    c.addEventListener("lostpointercapture", onPointerUp);
    window.addEventListener("beforeunload", function () { if (reach.job && reach.state === "running") cancelJob(reach.job); });
    $("fp-connection").textContent = "channel " + CHANNEL;
    updateVisibility();
    setExports(null);
    setReach("off", "reach map: off");
    drawReady = true;
    drawSide();
    drawFatigue(null);
    initMeshcat();
    if ($("reach-toggle").checked) startReach(); // a reload may keep the box ticked
    inputHappened();
    flushRun();
  }
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", init);
  else init();
})();
