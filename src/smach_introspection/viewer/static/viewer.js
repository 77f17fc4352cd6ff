/* smach_introspection live viewer: polls /state, keeps the task graph, the anomaly
   table and the log-likelihood plot up to date. Plain JS, no dependencies. */
"use strict";

(function () {
  const POLL_MS = 250;
  const COLORS = { loglik: "#1f6fb5", threshold: "#c0392b", axis: "#888", text: "#444" };
  const $ = (id) => document.getElementById(id);

  const view = {
    graphVersion: 0,      // structure version of the SVG shown
    graphLoading: false,
    nodes: [],            // [{el, keys}] of the SVG's nodes and clusters
    state: null,          // last snapshot
    eventsKey: "",
    plotKey: "",
  };

  // -- polling ---------------------------------------------------------------------
  async function fetchState() {
    const response = await fetch("state", { cache: "no-store" });
    if (!response.ok) throw new Error("HTTP " + response.status);
    return response.json();
  }

  async function poll() {
    let state = null;
    try {
      state = await fetchState();
      setConnection(true, "");
    } catch (err) {
      setConnection(false, err && err.message ? err.message : String(err));
    }
    if (state) {
      try {
        update(state);
      } catch (err) {
        console.error("viewer: cannot show the state", err);
      }
    }
    window.setTimeout(poll, POLL_MS);
  }

  function setConnection(ok, detail) {
    const el = $("connection");
    el.className = ok ? "ok" : "error";
    el.textContent = ok
      ? "connected \u00b7 updated " + clock(new Date())
      : "no connection to the viewer node (" + detail + ")" +
        (view.state ? " \u00b7 showing the last state received" : "");
  }

  function update(state) {
    view.state = state;
    if (state.structure_version > 0 && state.structure_version !== view.graphVersion) {
      loadGraph(state.structure_version);
    }
    showActive(state);
    highlight(state);
    showEvents(state);
    drawPlot(state);
  }

  // -- task graph ------------------------------------------------------------------
  async function loadGraph(wanted) {
    if (view.graphLoading) return;
    view.graphLoading = true;
    try {
      const response = await fetch("graph.svg", { cache: "no-store" });
      const text = await response.text();
      const version = Number(response.headers.get("X-Structure-Version")) || wanted;
      if (response.ok) {
        showGraph(text);
      } else {
        showGraphMessage("cannot draw the task graph: " + text);
      }
      if (response.ok || response.status === 503) view.graphVersion = version;
    } catch (err) {
      // the next poll retries
    } finally {
      view.graphLoading = false;
    }
    if (view.state) highlight(view.state);
  }

  function showGraph(svgText) {
    const box = $("graph");
    box.innerHTML = svgText; // Graphviz output: every name in it is XML-escaped
    view.nodes = Array.from(box.querySelectorAll("g.node, g.cluster"), (el) => ({ el, keys: nodeKeys(el) }));
  }

  function showGraphMessage(message) {
    const p = document.createElement("p");
    p.className = "placeholder error";
    p.textContent = message;
    $("graph").replaceChildren(p);
    view.nodes = [];
  }

  /* The full paths a node stands for: its <title> (the DOT node name) and its id
     (exact even where Graphviz keeps a path's backslashes doubled in the title).
     Clusters are "cluster_<container path>". */
  function nodeKeys(el) {
    const title = el.querySelector("title");
    const keys = [title ? title.textContent : "", el.id];
    return keys.filter(Boolean).map((k) => (el.classList.contains("cluster") ? k.replace(/^cluster_/, "") : k));
  }

  /* A node stands for its path and, when it is a collapsed container, for every state
     under it; a cluster only for its own path (not for the whole task inside it). */
  function covers(el, keys, paths) {
    const node = el.classList.contains("node");
    return keys.some((k) => paths.some((p) => p === k || (node && p.startsWith(k + "/"))));
  }

  function highlight(state) {
    for (const { el, keys } of view.nodes) {
      el.classList.toggle("active", covers(el, keys, state.active));
      el.classList.toggle("learned", covers(el, keys, state.learned));
    }
  }

  function showActive(state) {
    const el = $("active");
    const text = state.active.length ? state.active.join(", ") : "none";
    if (el.textContent !== text) el.textContent = text;
    el.dataset.count = String(state.status_count);
    const since = state.active_since == null ? "" : "since " + stampText(state.active_since);
    $("active-since").textContent = [since, state.event].filter(Boolean).join(" \u00b7 ");
  }

  // -- anomaly events --------------------------------------------------------------
  function showEvents(state) {
    $("anomaly-count").textContent = state.anomaly_count ? "(" + state.anomaly_count + " in total)" : "";
    const key = JSON.stringify(state.events);
    if (key === view.eventsKey) return;
    view.eventsKey = key;
    $("events").tBodies[0].replaceChildren(...state.events.map(eventRow));
    $("no-events").hidden = state.events.length > 0;
  }

  function eventRow(ev) {
    const row = document.createElement("tr");
    const diagnosed = Boolean(ev.label);
    const cells = [
      [stampText(ev.stamp), ""],
      [ev.skill, ""],
      [ev.task_path, "path"],
      [ev.detector, ""],
      [numberText(ev.score), "num"],
      [numberText(ev.threshold), "num"],
      [diagnosed ? ev.label : "undiagnosed", diagnosed ? "label" : "undiagnosed"],
      [diagnosed ? numberText(ev.probability) : "\u2013", "num"],
    ];
    for (const [text, cls] of cells) {
      const td = document.createElement("td");
      td.textContent = text;
      if (cls) td.className = cls;
      row.appendChild(td);
    }
    return row;
  }

  // -- log-likelihood plot ---------------------------------------------------------
  function drawPlot(state) {
    const canvas = $("loglik");
    const ll = state.loglik, th = state.threshold;
    const size = fitCanvas(canvas);
    const key = [size.w, size.h, seriesKey(ll), seriesKey(th)].join("|");
    $("loglik-last").textContent = ll.value.length ? numberText(ll.value[ll.value.length - 1]) : "";
    $("threshold-last").textContent = th.value.length ? numberText(th.value[th.value.length - 1]) : "";
    $("skipped").textContent = state.skipped ? "\u00b7 " + state.skipped + " non-finite values skipped" : "";
    if (key === view.plotKey) return;
    view.plotKey = key;

    const ctx = canvas.getContext("2d");
    ctx.clearRect(0, 0, size.w, size.h);
    if (!ll.t.length && !th.t.length) {
      ctx.fillStyle = COLORS.text;
      ctx.font = "14px sans-serif";
      ctx.textAlign = "center";
      ctx.fillText("no samples yet", size.w / 2, size.h / 2);
      return;
    }
    const frame = { left: 64, right: size.w - 10, top: 10, bottom: size.h - 24 };
    const xs = extent(ll.t.concat(th.t), 0);
    const ys = extent(ll.value.concat(th.value), 0.05);
    const sx = (t) => frame.left + ((t - xs.min) / (xs.max - xs.min)) * (frame.right - frame.left);
    const sy = (v) => frame.bottom - ((v - ys.min) / (ys.max - ys.min)) * (frame.bottom - frame.top);
    drawAxes(ctx, frame, xs, ys);
    drawLine(ctx, ll, sx, sy, COLORS.loglik, []);
    drawSteps(ctx, th, sx, sy, xs.max, COLORS.threshold, [6, 4]);
  }

  /* Sizes the bitmap to the displayed size (sharp on high-DPI screens); returns CSS px. */
  function fitCanvas(canvas) {
    const ratio = window.devicePixelRatio || 1;
    const w = canvas.clientWidth || canvas.width, h = canvas.clientHeight || canvas.height;
    if (canvas.width !== Math.round(w * ratio) || canvas.height !== Math.round(h * ratio)) {
      canvas.width = Math.round(w * ratio);
      canvas.height = Math.round(h * ratio);
      view.plotKey = "";
    }
    canvas.getContext("2d").setTransform(ratio, 0, 0, ratio, 0, 0);
    return { w, h };
  }

  function seriesKey(s) {
    return s.t.length + ":" + (s.t.length ? s.t[s.t.length - 1] + "," + s.value[s.value.length - 1] : "");
  }

  /* min..max of the values, widened by `pad` of the span (or by 1 if they are all equal). */
  function extent(values, pad) {
    let min = Infinity, max = -Infinity;
    for (const v of values) {
      if (v < min) min = v;
      if (v > max) max = v;
    }
    if (max - min <= 0) return { min: min - 1, max: max + 1 };
    const margin = (max - min) * pad;
    return { min: min - margin, max: max + margin };
  }

  function drawAxes(ctx, frame, xs, ys) {
    ctx.strokeStyle = COLORS.axis;
    ctx.lineWidth = 1;
    ctx.setLineDash([]);
    ctx.strokeRect(frame.left, frame.top, frame.right - frame.left, frame.bottom - frame.top);
    ctx.fillStyle = COLORS.text;
    ctx.font = "11px sans-serif";
    ctx.textAlign = "right";
    ctx.textBaseline = "middle";
    for (const v of [ys.max, (ys.min + ys.max) / 2, ys.min]) {
      const y = frame.bottom - ((v - ys.min) / (ys.max - ys.min)) * (frame.bottom - frame.top);
      ctx.fillText(numberText(v), frame.left - 6, y);
    }
    ctx.textBaseline = "top";
    ctx.textAlign = "left";
    ctx.fillText("\u2212" + (xs.max - xs.min).toFixed(1) + " s", frame.left, frame.bottom + 6);
    ctx.textAlign = "right";
    ctx.fillText("latest", frame.right, frame.bottom + 6);
  }

  /* A polyline, broken where samples are much further apart than usual (between skills). */
  function drawLine(ctx, s, sx, sy, color, dash) {
    if (!s.t.length) return;
    const gap = 10 * medianStep(s.t);
    ctx.strokeStyle = color;
    ctx.lineWidth = 1.5;
    ctx.setLineDash(dash);
    ctx.beginPath();
    for (let i = 0; i < s.t.length; i++) {
      const x = sx(s.t[i]), y = sy(s.value[i]);
      if (i === 0 || (gap > 0 && s.t[i] - s.t[i - 1] > gap)) ctx.moveTo(x, y);
      else ctx.lineTo(x, y);
    }
    if (s.t.length === 1) ctx.arc(sx(s.t[0]), sy(s.value[0]), 1.5, 0, 2 * Math.PI);
    ctx.stroke();
  }

  /* The threshold holds its value until the next one, up to the right edge. */
  function drawSteps(ctx, s, sx, sy, tEnd, color, dash) {
    if (!s.t.length) return;
    ctx.strokeStyle = color;
    ctx.lineWidth = 1.5;
    ctx.setLineDash(dash);
    ctx.beginPath();
    ctx.moveTo(sx(s.t[0]), sy(s.value[0]));
    for (let i = 1; i < s.t.length; i++) {
      ctx.lineTo(sx(s.t[i]), sy(s.value[i - 1]));
      ctx.lineTo(sx(s.t[i]), sy(s.value[i]));
    }
    ctx.lineTo(sx(Math.max(tEnd, s.t[s.t.length - 1])), sy(s.value[s.value.length - 1]));
    ctx.stroke();
    ctx.setLineDash([]);
  }

  function medianStep(t) {
    const steps = [];
    for (let i = 1; i < t.length; i++) steps.push(t[i] - t[i - 1]);
    if (!steps.length) return 0;
    steps.sort((a, b) => a - b);
    return steps[Math.floor(steps.length / 2)];
  }

  // -- formatting ------------------------------------------------------------------
  function numberText(x) {
    if (x == null || !Number.isFinite(x)) return "\u2013";
    const a = Math.abs(x);
    if (a !== 0 && (a >= 1e5 || a < 1e-3)) return x.toExponential(2);
    return String(Number(x.toPrecision(4)));
  }

  function clock(date) {
    const pad = (n, w) => String(n).padStart(w, "0");
    return pad(date.getHours(), 2) + ":" + pad(date.getMinutes(), 2) + ":" + pad(date.getSeconds(), 2) +
      "." + String(Math.floor(date.getMilliseconds() / 100));
  }

  /* ROS stamps: wall-clock seconds, or seconds of simulated time (small numbers). */
  function stampText(t) {
    if (t == null) return "\u2013";
    return t > 1e8 ? clock(new Date(t * 1000)) : t.toFixed(2) + " s";
  }

  document.addEventListener("DOMContentLoaded", poll);
})();
