// The review page: frames with tracks, a timeline, the moments to check and the corrections (poulbot review).
"use strict";

const token = new URLSearchParams(location.search).get("token") || "";
const TRAIL_S = 1.0;  // trail length, seconds
const IMAGE_CACHE = 120;

const state = {
  info: null, tracks: { frames: {}, ids: [] }, moments: [], corrections: [], frame: 0, shownFrame: -1,
  playing: false, selected: [], moving: false, momentIndex: -1, images: new Map(), busy: false, lastResult: null,
};
window.review = state;  // for the browser test and the curious

const $ = (id) => document.getElementById(id);
const canvas = $("frame");
const context = canvas.getContext("2d");

function status(text, error = false) {
  const element = $("status");
  element.textContent = text;
  element.classList.toggle("error", error);
}

async function api(path, body) {
  const options = { headers: { "X-Review-Token": token } };
  if (body !== undefined) {
    options.method = "POST";
    options.headers["Content-Type"] = "application/json";
    options.body = JSON.stringify(body);
  }
  const response = await fetch(path, options);
  const value = await response.json();
  if (!response.ok) throw new Error(value.error || `${path}: HTTP ${response.status}`);
  return value;
}

function colour(id, light = 60) {
  return `hsl(${(id * 137.508) % 360}, 90%, ${light}%)`;
}

// -- frames --------------------------------------------------------------------------------------------------
function image(frame) {
  let entry = state.images.get(frame);
  if (!entry) {
    entry = new Image();
    entry.onload = () => { if (frame === state.frame) draw(); };
    entry.onerror = () => status(`frame ${frame} could not be loaded`, true);
    entry.src = `/api/frame/${frame}.jpg?token=${encodeURIComponent(token)}`;
    state.images.set(frame, entry);
    if (state.images.size > IMAGE_CACHE) state.images.delete(state.images.keys().next().value);
  }
  return entry;
}

function tracksAt(frame) {
  return state.tracks.frames[String(frame)] || [];
}

function trail(id, frame) {
  const points = [];
  const length = Math.max(2, Math.round(TRAIL_S * state.info.fps));
  for (let f = Math.max(0, frame - length); f <= frame; f++) {
    const found = tracksAt(f).find((t) => t[0] === id && t[3] !== "lost");
    if (found) points.push(found); else points.length = 0;  // a gap breaks the trail
  }
  return points;
}

function draw() {
  const frame = state.frame;
  const picture = image(frame);
  if (!picture.complete || picture.naturalWidth === 0) return;  // drawn on load
  context.drawImage(picture, 0, 0, canvas.width, canvas.height);
  const scale = canvas.width / Math.max(1, canvas.clientWidth);  // canvas pixels per screen pixel: marks keep their size
  for (const [id, x, y, trackStatus] of tracksAt(frame)) {
    if (trackStatus === "lost") continue;
    const selected = state.selected.includes(id);
    const points = trail(id, frame);
    context.strokeStyle = colour(id);
    context.lineWidth = scale;
    context.beginPath();
    points.forEach((p, k) => (k ? context.lineTo(p[1], p[2]) : context.moveTo(p[1], p[2])));
    context.stroke();
    context.beginPath();
    context.arc(x, y, (selected ? 7 : 4) * scale, 0, 2 * Math.PI);
    if (trackStatus === "confirmed") { context.fillStyle = colour(id); context.fill(); }
    context.lineWidth = (selected ? 2.5 : 1) * scale;
    context.strokeStyle = selected ? "#fff" : colour(id);
    context.stroke();
    context.font = `${Math.round(12 * scale)}px sans-serif`;
    context.fillStyle = selected ? "#fff" : colour(id);
    context.fillText(String(id), x + 6 * scale, y - 6 * scale);
  }
  state.shownFrame = frame;
  $("position").textContent = `frame ${frame} · ${frameTime(frame).toFixed(2)} s`;
  $("timeline").value = String(frame);
  const names = state.selected.map((id) => `track ${id}`).join(" and ");
  $("selection").textContent = state.moving ? `click where track ${state.selected[0]} is` :
    (names ? `selected: ${names}` : "no track selected");
  for (let f = frame + 1; f <= Math.min(frame + 3, state.info.frames - 1); f++) image(f);  // read ahead
}

function frameTime(frame) {  // seconds from the recording's start
  const stamp = state.tracks.times ? state.tracks.times[String(frame)] : undefined;
  return stamp === undefined ? frame / state.info.fps : stamp - state.info.start_s;
}

function goTo(frame) {
  state.frame = Math.max(0, Math.min(state.info.frames - 1, Math.round(frame)));
  draw();
}

// -- playing -------------------------------------------------------------------------------------------------
let playTimer = null;
function setPlaying(playing) {
  state.playing = playing;
  $("play").textContent = playing ? "⏸" : "▶";
  clearInterval(playTimer);
  if (!playing) return;
  playTimer = setInterval(() => {
    if (state.shownFrame !== state.frame) return;  // the frame before is not drawn yet: wait for it
    if (state.frame >= state.info.frames - 1) { setPlaying(false); return; }
    goTo(state.frame + 1);
  }, 1000 / state.info.fps);
}

// -- moments and corrections ---------------------------------------------------------------------------------
function showMoments() {
  const list = $("moments");
  list.replaceChildren();
  state.moments.forEach((m, k) => {
    const item = document.createElement("li");
    item.textContent = `${(m.time_s - state.info.start_s).toFixed(2)} s (frame ${m.frame}) · ${m.reason} · ids ${m.ids.join(", ")} · ` +
      `score ${m.score.toFixed(2)} — ${m.detail}`;
    item.dataset.frame = m.frame;
    item.dataset.index = k;
    item.addEventListener("click", () => jumpToMoment(k));
    list.appendChild(item);
  });
  const ticks = $("ticks");
  const tickContext = ticks.getContext("2d");
  tickContext.clearRect(0, 0, ticks.width, ticks.height);
  for (const m of state.moments) {
    tickContext.fillStyle = m.reason === "close" ? "#f80" : "#8cf";
    tickContext.fillRect(Math.round((m.frame / Math.max(1, state.info.frames - 1)) * (ticks.width - 2)), 0, 2, ticks.height);
  }
}

function jumpToMoment(index) {
  if (!state.moments.length) return;
  state.momentIndex = (index + state.moments.length) % state.moments.length;
  const moment = state.moments[state.momentIndex];
  document.querySelectorAll("#moments li").forEach((li, k) => li.classList.toggle("current", k === state.momentIndex));
  setPlaying(false);
  state.selected = moment.ids.filter((id) => id >= 0).slice(0, 2);
  goTo(moment.frame);
  status(`moment ${state.momentIndex + 1} of ${state.moments.length}: ${moment.detail}`);
}

function showCorrections() {
  const list = $("corrections");
  list.replaceChildren();
  for (const c of state.corrections) {
    const item = document.createElement("li");
    item.textContent = `${c.description}${c.why ? " — " + c.why : ""} (${c.who || "?"}, ${c.when})`;
    item.addEventListener("click", () => goTo(c.frame));
    list.appendChild(item);
  }
}

async function refresh() {
  const [tracks, moments, corrections] = await Promise.all([api("/api/tracks"), api("/api/moments"),
    api("/api/corrections")]);
  state.tracks = tracks;
  state.moments = moments;
  state.corrections = corrections;
  showMoments();
  showCorrections();
  draw();
}

async function submit(path, body, done) {
  if (state.busy) return;
  state.busy = true;
  try {
    const result = await api(path, body);
    state.lastResult = result;
    if (!["/api/apply", "/api/report", "/api/retrack"].includes(path)) await refresh();
    status(done(result));
  } catch (error) {
    status(error.message, true);
  } finally {
    state.busy = false;
  }
}

function correction(action, extra = {}) {
  const needs = action === "swap" || action === "join" ? 2 : 1;
  if (state.selected.length < needs) {
    status(`${action}: select ${needs === 2 ? "two tracks (click, then shift-click)" : "a track (click it)"} first`, true);
    return;
  }
  localStorage.setItem("review.who", $("who").value);
  const body = { action, frame: state.frame, track_id: state.selected[0], who: $("who").value, why: $("why").value,
    ...extra };
  if (needs === 2) body.other_track_id = state.selected[1];
  submit("/api/corrections", body, (r) => { $("why").value = ""; return `saved: ${r.added}`; });  // a reason per correction
  state.selected = action === "delete" ? [] : state.selected;
}

function startMove() {
  if (state.selected.length < 1) { status("move: select a track (click it) first", true); return; }
  state.selected = state.selected.slice(0, 1);
  state.moving = true;
  canvas.classList.add("moving");
  draw();
}

function undo(again = false) {
  submit(again ? "/api/redo" : "/api/undo", {}, (r) => `${again ? "redone" : "undone"}: ${r.changed}`);
}

function apply() {
  submit("/api/apply", {}, (r) => {
    $("applied").textContent = `wrote ${r.tracks_csv} (${r.rows} rows, ${r.corrections} corrections)`;
    return `applied ${r.corrections} corrections: ${r.tracks_csv}`;
  });
}

function retrack() {
  if (!state.info.bag) return;
  status("re-tracking the bag with the corrections…");
  submit("/api/retrack", {}, (r) => {
    $("applied").textContent = `re-tracked ${r.frames} frames: ${r.tracks_csv}`;
    const agreement = r.live_id_agreement === null ? "" : `, ${(100 * r.live_id_agreement).toFixed(2)} % on the live ids`;
    const refused = r.refused.length ? `; not applied: ${r.refused.join("; ")}` : "";
    return `re-tracked with ${r.corrections} corrections${agreement}: ${r.tracks_csv}${refused}`;
  });
}

function report() {
  status("running poulbot analyze on the corrected tracks…");
  submit("/api/report", {}, (r) => {
    const link = $("report-link");
    link.href = r.url;
    link.hidden = false;
    link.textContent = `open the report (${r.index})`;
    const skipped = r.skipped.length ? `; skipped: ${r.skipped.join("; ")}` : "";
    return `analysed ${r.recordings} recording with ${r.corrections} corrections: ${r.index}${skipped}`;
  });
}

// -- the frame's clicks --------------------------------------------------------------------------------------
function canvasPoint(event) {
  const box = canvas.getBoundingClientRect();
  return [(event.clientX - box.left) * canvas.width / box.width, (event.clientY - box.top) * canvas.height / box.height];
}

canvas.addEventListener("click", (event) => {
  const [x, y] = canvasPoint(event);
  if (state.moving) {
    state.moving = false;
    canvas.classList.remove("moving");
    correction("move", { x_px: x, y_px: y });
    return;
  }
  const reach = Math.max(12 * canvas.width / Math.max(1, canvas.clientWidth),  // 12 screen pixels, or a body length
    state.info.unit === "px" ? state.info.body_length : 0);
  let nearest = null, best = reach;
  for (const [id, tx, ty, trackStatus] of tracksAt(state.frame)) {
    const distance = Math.hypot(tx - x, ty - y);
    if (trackStatus !== "lost" && distance < best) { best = distance; nearest = id; }
  }
  if (nearest === null) state.selected = [];
  else if (event.shiftKey && !state.selected.includes(nearest)) state.selected = [state.selected[0], nearest].filter((v) => v !== undefined);
  else state.selected = [nearest];
  canvas.focus();
  draw();
});

// -- keys ----------------------------------------------------------------------------------------------------
const KEYS = {
  " ": () => setPlaying(!state.playing),
  ArrowLeft: (e) => { setPlaying(false); goTo(state.frame - (e.shiftKey ? 10 : 1)); },
  ArrowRight: (e) => { setPlaying(false); goTo(state.frame + (e.shiftKey ? 10 : 1)); },
  "[": () => jumpToMoment(state.momentIndex - 1),
  "]": () => jumpToMoment(state.momentIndex + 1),
  s: () => correction("swap"), d: () => correction("delete"), m: startMove, x: () => correction("split"),
  j: () => correction("join"), z: () => undo(false), y: () => undo(true), a: apply, r: report, t: retrack,
  Escape: () => { state.selected = []; state.moving = false; canvas.classList.remove("moving"); draw(); },
};

document.addEventListener("keydown", (event) => {
  if (event.target instanceof HTMLInputElement && event.target.type !== "range") return;  // typing a reason
  const handler = KEYS[event.key] || KEYS[event.key.toLowerCase?.()];
  if (!handler || event.ctrlKey || event.altKey || event.metaKey) return;
  event.preventDefault();
  handler(event);
});

// -- start ---------------------------------------------------------------------------------------------------
async function start() {
  try {
    state.info = await api("/api/info");
  } catch (error) {
    status(error.message, true);
    return;
  }
  const info = state.info;
  canvas.width = info.width_px;
  canvas.height = info.height_px;
  $("source").textContent = `${info.source} — ${info.frames} frames at ${info.fps} frames/s`;
  $("timeline").max = String(info.frames - 1);
  $("who").value = localStorage.getItem("review.who") || "";
  $("export").href = `/api/export.csv?token=${encodeURIComponent(token)}`;
  $("export-parquet").href = `/api/export.parquet?token=${encodeURIComponent(token)}`;
  $("timeline").addEventListener("input", (e) => { setPlaying(false); goTo(Number(e.target.value)); });
  $("play").addEventListener("click", () => setPlaying(!state.playing));
  $("prev").addEventListener("click", () => { setPlaying(false); goTo(state.frame - 1); });
  $("next").addEventListener("click", () => { setPlaying(false); goTo(state.frame + 1); });
  $("swap").addEventListener("click", () => correction("swap"));
  $("delete").addEventListener("click", () => correction("delete"));
  $("move").addEventListener("click", startMove);
  $("split").addEventListener("click", () => correction("split"));
  $("join").addEventListener("click", () => correction("join"));
  $("undo").addEventListener("click", () => undo(false));
  $("redo").addEventListener("click", () => undo(true));
  $("apply").addEventListener("click", apply);
  $("report").addEventListener("click", report);
  $("retrack").addEventListener("click", retrack);
  $("retrack").hidden = !state.info.bag;
  try {
    await refresh();
  } catch (error) {
    status(error.message, true);
    return;
  }
  status(`${state.tracks.ids.length} tracks, ${state.moments.length} moments to check, ` +
    `${state.corrections.length} corrections (saved to ${info.corrections_file})`);
  state.ready = true;
  canvas.focus();
}

start();
