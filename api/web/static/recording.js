// The recording viewer and labeller: one uPlot per channel (x = sample index), samples
// from GET /v1/recordings/{id}/data (min/max per pixel bucket; full resolution once zoomed
// in), events drawn as markers of their label's colour, suggestions as ghost markers, a
// model version's firing overlaid. Edits go to PATCH /v1/recordings/{id} (the API's own
// validation). Everything works with the keyboard too (see the help text on the page).
"use strict";

(function () {
  // label colours: none of them the overlay's green, red or orange
  const PALETTE = ["#1f77b4", "#8c564b", "#17becf", "#e377c2", "#393b79", "#bcbd22", "#7f7f7f", "#637939"];
  const COLOURS = {ghost: "#7b5ea7", hit: "#1a8a3a", fa: "#c62828", miss: "#e08a00", cursor: "#000"};
  const GRAB_PX = 6;

  const root = document.getElementById("viewer");
  if (!root) return;
  const {api, say} = window.transient;
  const id = root.dataset.recording;
  const n = Number(root.dataset.samples);
  const rate = Number(root.dataset.rate);
  const channels = JSON.parse(root.dataset.channels);
  const labelInput = root.querySelector("[data-label-input]");
  const knownLabels = Array.from(document.querySelectorAll("#labels option")).map((o) => o.value);
  const buttons = Object.fromEntries(Array.from(root.querySelectorAll("[data-action]")).map((b) => [b.dataset.action, b]));

  const state = {
    events: JSON.parse(root.dataset.events), saved: root.dataset.events, undo: [],
    suggestions: [], firing: null, cursor: Math.floor(n / 2), selected: -1, plots: [],
    range: [0, n - 1], loaded: null, syncing: false, ready: false, fetchTimer: null,
  };
  state.saved = JSON.stringify(state.events);

  const colourOf = (label) => {
    if (!knownLabels.includes(label)) knownLabels.push(label);
    return PALETTE[knownLabels.indexOf(label) % PALETTE.length];
  };
  const status = (text, isError) => say(root, text, isError);
  const seconds = (index) => (index / rate).toFixed(3);
  const sortEvents = (events) => events.slice().sort((a, b) => a.index - b.index || a.label.localeCompare(b.label));
  const dirty = () => JSON.stringify(sortEvents(state.events)) !== JSON.stringify(sortEvents(JSON.parse(state.saved)));

  // ---- edits (each one undoable) ----------------------------------------------------
  function edit(change, message) {
    state.undo.push(JSON.stringify(state.events));
    change();
    state.events = sortEvents(state.events);
    refresh();
    if (message) status(message);
  }
  function clampIndex(i) { return Math.max(0, Math.min(n - 1, Math.round(i))); }
  function addEvent(index, label) {
    label = (label || labelInput.value || "").trim();
    if (!label) { status("Choose a label first.", true); return; }
    index = clampIndex(index);
    if (state.events.some((e) => e.index === index && e.label === label)) { status(`${label} @${index} is there already.`); return; }
    edit(() => state.events.push({label, index}), `Added ${label} at sample ${index} (${seconds(index)} s).`);
    state.selected = state.events.findIndex((e) => e.index === index && e.label === label);
    refresh();
  }
  function removeEvent(k) {
    if (k < 0 || k >= state.events.length) return;
    const e = state.events[k];
    edit(() => state.events.splice(k, 1), `Removed ${e.label} at sample ${e.index}.`);
    state.selected = -1;
    refresh();
  }
  function moveEvent(k, index, record) {
    const target = clampIndex(index);
    if (record) edit(() => { state.events[k].index = target; }, `Moved ${state.events[k].label} to sample ${target}.`);
    else { state.events[k].index = target; redraw(); }
  }
  function undo() {
    if (!state.undo.length) return;
    state.events = JSON.parse(state.undo.pop());
    state.selected = -1;
    refresh();
    status("Undone.");
  }
  async function save() {
    try {
      const saved = await api("PATCH", `/v1/recordings/${id}`, JSON.stringify({events: state.events}),
                              {"Content-Type": "application/json"});
      state.events = saved.events;
      state.saved = JSON.stringify(saved.events);
      refresh();
      status(`Saved ${saved.events.length} event(s).`);
    } catch (err) { status(`Not saved: ${err.message}`, true); }
  }

  // ---- suggestions and firing ---------------------------------------------------------
  async function suggest() {
    const label = (labelInput.value || "").trim();
    if (!label) { status("Choose a label first.", true); return; }
    try {
      const got = await api("GET", `/v1/recordings/${id}/suggestions?label=${encodeURIComponent(label)}&limit=10`);
      state.suggestions = got.suggestions.map((s) => ({...s, label}));
      refresh();
      status(`${state.suggestions.length} suggestion(s) for ${label}; the strongest at sample ${state.suggestions.length ? state.suggestions[0].index : "—"}.`);
    } catch (err) { status(`No suggestions: ${err.message}`, true); }
  }
  function accept(k) {
    const s = state.suggestions[k];
    if (!s) return;
    state.suggestions.splice(k, 1);
    addEvent(s.index, s.label);
  }
  function acceptAll() {
    const taken = state.suggestions.splice(0);
    edit(() => taken.forEach((s) => state.events.push({label: s.label, index: s.index})),
         `Accepted ${taken.length} suggestion(s).`);
  }
  async function overlay() {
    const choice = root.querySelector("[data-version]").value;
    if (!choice) return;
    const [model, version] = choice.split("@");
    status(`Running ${model} v${version} over the recording…`);
    try {
      state.firing = await api("GET", `/recordings/${id}/firing?model=${encodeURIComponent(model)}&version=${encodeURIComponent(version)}`);
      refresh();
      const f = state.firing, s = f.stream;
      status(s ? `${model} v${version}: ${s.hits} hit(s), ${s.false_alarms} false alarm(s), ${s.misses} miss(es).`
               : `${model} v${version}: ${f.detections.length} detection(s); no event of its label to score them against.`);
    } catch (err) { status(`No firing: ${err.message}`, true); }
  }

  // ---- drawing --------------------------------------------------------------------------
  function vline(u, ctx, index, colour, width, dash) {
    const x = Math.round(u.valToPos(index, "x", true));
    if (x < u.bbox.left || x > u.bbox.left + u.bbox.width) return;
    ctx.save();
    ctx.strokeStyle = colour; ctx.lineWidth = width * uPlot.pxRatio; ctx.setLineDash(dash || []);
    ctx.beginPath(); ctx.moveTo(x, u.bbox.top); ctx.lineTo(x, u.bbox.top + u.bbox.height); ctx.stroke();
    ctx.restore();
  }
  function triangle(u, ctx, index, colour, atTop) {
    const x = u.valToPos(index, "x", true), r = 6 * uPlot.pxRatio;
    if (x < u.bbox.left || x > u.bbox.left + u.bbox.width) return;
    const y = atTop ? u.bbox.top + r : u.bbox.top + u.bbox.height - r;
    ctx.save(); ctx.fillStyle = colour; ctx.beginPath();
    ctx.moveTo(x - r, atTop ? y - r : y + r); ctx.lineTo(x + r, atTop ? y - r : y + r); ctx.lineTo(x, y); ctx.closePath();
    ctx.fill(); ctx.restore();
  }
  function drawMarkers(u) {
    const ctx = u.ctx;
    state.suggestions.forEach((s) => vline(u, ctx, s.index, COLOURS.ghost, 1.5, [5, 4]));
    state.events.forEach((e, k) => vline(u, ctx, e.index, colourOf(e.label), k === state.selected ? 4 : 2));
    if (state.firing) {
      // without events of the model's label every detection is a false alarm (SPEC §3)
      const alarms = new Set(state.firing.false_alarms || state.firing.detections.map((d) => d.index));
      state.firing.detections.forEach((d) => triangle(u, ctx, d.index, alarms.has(d.index) ? COLOURS.fa : COLOURS.hit, true));
      (state.firing.missed || []).forEach((m) => triangle(u, ctx, m, COLOURS.miss, false));
    }
    vline(u, ctx, state.cursor, COLOURS.cursor, 1, [2, 3]);
  }
  function redraw() { state.plots.forEach((u) => u.redraw(false)); }

  // ---- lists ------------------------------------------------------------------------------
  function button(text, label, onClick) {
    const b = document.createElement("button");
    b.type = "button"; b.textContent = text; b.setAttribute("aria-label", label);
    b.addEventListener("click", onClick);
    return b;
  }
  function row(cells, actions, selected) {
    const tr = document.createElement("tr");
    if (selected) tr.className = "selected";
    cells.forEach((c) => { const td = document.createElement("td"); td.textContent = c; tr.appendChild(td); });
    const td = document.createElement("td"); td.className = "actions";
    actions.forEach((a) => td.appendChild(a));
    tr.appendChild(td);
    return tr;
  }
  function refresh() {
    const events = root.querySelector("[data-events-table]");
    events.replaceChildren(...state.events.map((e, k) => row([e.label, e.index, seconds(e.index) + " s"], [
      button("Select", `Select ${e.label} at sample ${e.index}`, () => { select(k); focusPlot(); }),
      button("Remove", `Remove ${e.label} at sample ${e.index}`, () => removeEvent(k)),
    ], k === state.selected)));
    if (!state.events.length) events.innerHTML = '<tr><td colspan="4" class="muted">No event yet.</td></tr>';
    const sugg = root.querySelector("[data-suggestions-table]");
    sugg.replaceChildren(...state.suggestions.map((s, k) => row([s.rank, s.index, s.strength.toFixed(1)], [
      button("Accept", `Accept suggestion ${s.rank} at sample ${s.index}`, () => accept(k)),
      button("Show", `Show suggestion ${s.rank} at sample ${s.index}`, () => { state.cursor = s.index; centre(s.index); focusPlot(); }),
    ])));
    const firing = root.querySelector("[data-firing]");
    if (state.firing) {
      const f = state.firing, s = f.stream;
      firing.textContent = `${f.model} v${f.version}: ` + (s ? `${s.hits} hit(s), ${s.false_alarms} false alarm(s), ${s.misses} miss(es)` +
        (s.delay_ms_median !== null ? `, delay ${s.delay_ms_median.toFixed(1)} ms` : "") : `${f.detections.length} detection(s)`) +
        (f.detections.length ? ` at samples ${f.detections.map((d) => d.index).join(", ")}` : "");
    }
    buttons.undo.disabled = !state.undo.length;
    buttons.save.disabled = !dirty();
    buttons["accept-all"].disabled = !state.suggestions.length;
    buttons["clear-overlay"].disabled = !state.firing;
    redraw();
  }

  // ---- zoom and data --------------------------------------------------------------------
  function setRange(lo, hi, fromPlot) {
    lo = Math.max(0, lo); hi = Math.min(n - 1, hi);
    if (hi - lo < 4) { const mid = (lo + hi) / 2; lo = Math.max(0, mid - 2); hi = Math.min(n - 1, mid + 2); }
    state.range = [lo, hi];
    state.syncing = true;
    state.plots.forEach((u) => { if (u !== fromPlot) u.setScale("x", {min: lo, max: hi}); });
    state.syncing = false;
    clearTimeout(state.fetchTimer);
    state.fetchTimer = setTimeout(load, 120);
  }
  function centre(index) {
    const [lo, hi] = state.range, half = (hi - lo) / 2;
    if (index < lo || index > hi) setRange(index - half, index + half);
    else redraw();
  }
  function zoom(factor) {
    const [lo, hi] = state.range, c = state.cursor;
    setRange(c - (c - lo) * factor, c + (hi - c) * factor);
  }
  async function load() {
    const start = Math.max(0, Math.floor(state.range[0])), stop = Math.min(n, Math.ceil(state.range[1]) + 1);
    const width = Math.max(200, root.querySelector("[data-plots]").clientWidth);
    const points = Math.min(20000, 2 * width);
    const key = `${start}:${stop}:${points}`;
    if (state.loaded === key) return;
    const got = await api("GET", `/v1/recordings/${id}/data?start=${start}&stop=${stop}&max_points=${points}`);
    state.loaded = key;
    root.dataset.loaded = `${got.mode} ${got.start} ${got.stop}`;  // what the plots show
    got.channels.forEach((name, c) => {
      const u = state.plots[c];
      if (u) u.setData([got.x, got.values[c]], false);
    });
    state.syncing = true;
    state.plots.forEach((u) => u.setScale("x", {min: state.range[0], max: state.range[1]}));
    state.syncing = false;
    return got;
  }

  // ---- pointer --------------------------------------------------------------------------
  function nearestEvent(u, px) {
    let best = -1, bestDist = GRAB_PX + 1;
    state.events.forEach((e, k) => {
      const d = Math.abs(u.valToPos(e.index, "x") - px);
      if (d < bestDist) { best = k; bestDist = d; }
    });
    return best;
  }
  function attachPointer(u) {
    let down = null, dragging = -1;
    u.root.addEventListener("mousedown", (e) => {
      if (!u.over.contains(e.target)) return;
      const px = e.clientX - u.over.getBoundingClientRect().left;
      down = {x: e.clientX};
      const k = nearestEvent(u, px);
      if (k >= 0) {
        // grab a marker: stop uPlot from starting a zoom selection
        e.stopPropagation(); e.preventDefault();
        dragging = k; select(k);
        state.undo.push(JSON.stringify(state.events));
      }
    }, true);
    window.addEventListener("mousemove", (e) => {
      if (dragging < 0) return;
      const px = e.clientX - u.over.getBoundingClientRect().left;
      moveEvent(dragging, u.posToVal(px, "x"), false);
    });
    window.addEventListener("mouseup", () => {
      if (dragging < 0) return;
      const e = state.events[dragging];
      dragging = -1;
      if (state.undo.length && state.undo[state.undo.length - 1] === JSON.stringify(state.events)) state.undo.pop();
      state.events = sortEvents(state.events);
      state.selected = state.events.indexOf(e);
      refresh();
      status(`Moved ${e.label} to sample ${e.index}.`);
      down = null;
    });
    u.over.addEventListener("click", (e) => {
      if (!down || Math.abs(e.clientX - down.x) > 3) { down = null; return; }
      down = null;
      const px = e.clientX - u.over.getBoundingClientRect().left;
      if (nearestEvent(u, px) >= 0) return;
      state.cursor = clampIndex(u.posToVal(px, "x"));
      addEvent(state.cursor);
    });
    u.over.addEventListener("dblclick", () => setRange(0, n - 1));
  }

  // ---- keyboard -------------------------------------------------------------------------
  function select(k) {
    state.selected = k;
    if (k >= 0) { state.cursor = state.events[k].index; centre(state.cursor); status(`Selected ${state.events[k].label} at sample ${state.events[k].index}.`); }
    refresh();
  }
  function focusPlot() { const p = root.querySelector(".plot"); if (p) p.focus(); }
  function onKey(e) {
    const [lo, hi] = state.range, big = Math.max(1, Math.round((hi - lo) / 10));
    const step = e.shiftKey ? big : 1;
    if ((e.ctrlKey || e.metaKey) && e.key.toLowerCase() === "z") { undo(); }
    else if (e.key === "ArrowLeft" || e.key === "ArrowRight") {
      const d = e.key === "ArrowLeft" ? -step : step;
      if (e.altKey && state.selected >= 0) {
        const ev = state.events[state.selected];
        moveEvent(state.selected, ev.index + d, true);
        state.selected = state.events.indexOf(ev); state.cursor = ev.index; centre(ev.index); refresh();
      } else {
        state.cursor = clampIndex(state.cursor + d); centre(state.cursor);
        status(`Cursor at sample ${state.cursor} (${seconds(state.cursor)} s).`);
      }
    } else if (e.key === "Enter" || e.key === "a") { addEvent(state.cursor); }
    else if (e.key === "n" || e.key === "p") {
      if (!state.events.length) return;
      const forward = e.key === "n";
      const order = state.events.map((ev, k) => k);
      let k = forward ? order.find((j) => state.events[j].index > state.cursor) : order.reverse().find((j) => state.events[j].index < state.cursor);
      if (k === undefined) k = forward ? 0 : state.events.length - 1;
      select(k);
    } else if (e.key === "Delete" || e.key === "Backspace") { removeEvent(state.selected); }
    else if (e.key === "+" || e.key === "=") { zoom(0.5); }
    else if (e.key === "-") { zoom(2); }
    else if (e.key === "0") { setRange(0, n - 1); }
    else return;
    e.preventDefault();
  }

  // ---- plots ----------------------------------------------------------------------------
  function makePlots(first) {
    const box = root.querySelector("[data-plots]");
    const width = Math.max(300, box.clientWidth - 16);
    const height = channels.length > 8 ? 110 : 150;
    channels.forEach((name, c) => {
      const holder = document.createElement("div");
      holder.className = "plot"; holder.tabIndex = 0;
      holder.setAttribute("role", "application");
      holder.setAttribute("aria-label", `Channel ${name}: plot of ${n} samples with the events; arrows move the cursor, Enter adds an event`);
      holder.setAttribute("aria-describedby", "plot-help");
      holder.addEventListener("keydown", onKey);
      box.appendChild(holder);
      const u = new uPlot({
        width, height, legend: {show: c === 0, live: true}, padding: [6, 8, 0, 0],
        scales: {x: {time: false}},
        series: [{label: "sample"}, {label: name, stroke: "#34495e", width: 1, points: {show: false}}],
        axes: [{show: c === channels.length - 1, label: c === channels.length - 1 ? "sample" : undefined},
               {label: name, size: 64}],
        cursor: {sync: {key: `rec-${id}`}, drag: {x: true, y: false, setScale: true}, bind: {dblclick: () => null}},
        hooks: {
          draw: [drawMarkers],
          setScale: [(u, key) => {
            if (key !== "x" || state.syncing || !state.ready) return;  // not uPlot's own init
            setRange(u.scales.x.min, u.scales.x.max, u);
          }],
        },
      }, [first.x, first.values[c]], holder);
      attachPointer(u);
      state.plots.push(u);
    });
  }

  async function start() {
    const width = Math.max(200, root.querySelector("[data-plots]").clientWidth);
    const points = Math.min(20000, 2 * width);
    try {
      const first = await api("GET", `/v1/recordings/${id}/data?max_points=${points}`);
      state.loaded = `0:${n}:${points}`;
      root.dataset.loaded = `${first.mode} ${first.start} ${first.stop}`;
      makePlots(first);
      state.syncing = true;
      state.plots.forEach((u) => u.setScale("x", {min: 0, max: n - 1}));
      state.syncing = false;
      state.ready = true;
      refresh();
      document.body.dataset.plotReady = String(performance.now());
    } catch (err) { status(`Could not load the samples: ${err.message}`, true); }
  }

  buttons.undo.addEventListener("click", undo);
  buttons.save.addEventListener("click", save);
  buttons.suggest.addEventListener("click", suggest);
  buttons["accept-all"].addEventListener("click", acceptAll);
  buttons["reset-zoom"].addEventListener("click", () => setRange(0, n - 1));
  buttons.overlay.addEventListener("click", overlay);
  buttons["clear-overlay"].addEventListener("click", () => { state.firing = null; root.querySelector("[data-firing]").textContent = "Hidden."; refresh(); });
  window.addEventListener("beforeunload", (e) => { if (dirty()) { e.preventDefault(); e.returnValue = ""; } });
  start();
})();
