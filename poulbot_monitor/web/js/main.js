// The monitor page: one WebSocket to the web_monitor node; every frame replaces the last one (the page draws
// the newest state, at most once per animation frame), parameters and replies update the panels.
import { TopView } from "./top_view.js";
import { ControlPanel, EventList, ParameterPanel, StatusPanel } from "./panels.js";

// Figures a person (or a test) can read from the console: what arrived and what was drawn.
const monitor = window.poulbotMonitor = {
  connected: false, framesReceived: 0, framesDrawn: 0, firstFrameMs: null, lastFrameMs: null, lastFrame: null,
  parameters: null, replies: [], view3d: "loading",
  drawn: null,  // {frame_number, top: chick ids, view3d: chick ids, robots} of the last drawing
  // The last emergency stop pressed: wall-clock ms (epoch) of the click and of the answer shown, and the answer.
  estop: null, monitorStatus: null,
  // Several robots: every behaviour node's panel by robot id ("" = the single node), and the robot chosen.
  panels: {}, behaviorNodes: {}, selectedRobot: "",
};

let socket = null;
let framesBeforeConnect = 0;
let nextRequestId = 1;
const waiting = new Map();  // request_id -> callback(reply)

function send(op, fields, onReply) {
  if (!socket || socket.readyState !== WebSocket.OPEN) {
    onReply({ ok: false, message: "not connected to the monitor" });
    return;
  }
  const requestId = nextRequestId++;
  waiting.set(requestId, onReply);
  socket.send(JSON.stringify({ op, request_id: requestId, ...fields }));
}

const topView = new TopView(document.getElementById("top-view"));
const status = new StatusPanel();
const events = new EventList(document.getElementById("event-list"));
const tokenInput = document.getElementById("token");
// Requests go to the chosen robot's behaviour node (no robot field with a single node).
function robotField() {
  return monitor.selectedRobot ? { robot: monitor.selectedRobot } : {};
}
const control = new ControlPanel(document.getElementById("control"), (op, onReply) =>
  send(op, { token: tokenInput.value, ...robotField() }, onReply));
const parameters = new ParameterPanel(document.getElementById("parameter-table"), (name, value, onReply) =>
  send("set_parameter", { name, value, token: tokenInput.value, ...robotField() }, onReply));
const robotSelect = document.getElementById("robot-select");

function showPanel() {
  const message = monitor.panels[monitor.selectedRobot];
  document.getElementById("parameter-node").textContent =
    message ? message.node : (monitor.behaviorNodes[monitor.selectedRobot] ?? "the behaviour node");
  monitor.parameters = message ?? null;
  parameters.update(message ? message.parameters : []);
}

function showRobots(behaviorNodes) {
  monitor.behaviorNodes = behaviorNodes;
  const robots = Object.keys(behaviorNodes).filter(Boolean);
  document.getElementById("robot-select-box").hidden = robots.length === 0;
  if (!robots.length) return;
  if (!robots.includes(monitor.selectedRobot)) monitor.selectedRobot = robots[0];
  robotSelect.replaceChildren(...robots.map((robot) => new Option(`${robot} (${behaviorNodes[robot]})`, robot)));
  robotSelect.value = monitor.selectedRobot;
  showPanel();
}

robotSelect.addEventListener("change", () => {
  monitor.selectedRobot = robotSelect.value;
  parameters.clear();  // the other robot's table: its own rows and answers
  control.show("", "");
  showPanel();
});
let view3d = null;

// The emergency stop: one click, no token, the behaviour node's answer shown beside the button.
const estopButton = document.getElementById("emergency-stop");
const estopReply = document.getElementById("estop-reply");
estopButton.addEventListener("click", () => {
  const pressed = { clickedMs: performance.timeOrigin + performance.now(), answeredMs: null, ok: null, message: "" };
  monitor.estop = pressed;
  estopReply.textContent = "stopping…";
  estopReply.className = "reply";
  send("emergency_stop", {}, (reply) => {
    pressed.answeredMs = performance.timeOrigin + performance.now();
    pressed.messageMs = monitor.lastMessageMs;  // when the page's thread took the reply
    pressed.monitorAnsweredMs = reply.answered_at_s ? reply.answered_at_s * 1000 : null;
    pressed.ok = reply.ok;
    pressed.message = reply.message;
    estopReply.textContent = reply.message;
    estopReply.className = `reply ${reply.ok ? "ok" : "refused"}`;
    requestDraw();
  });
});

function showRefusals(status) {
  monitor.monitorStatus = status;
  const kinds = { ...status.requests, ...status.connections };
  document.getElementById("refusals").textContent = status.refused_total ?
    `${status.refused_total} refused (${Object.entries(kinds).map(([k, n]) => `${k} ${n}`).join(", ")})` : "";
}

// The 3D view is optional: without WebGL (or without three.js installed) the rest of the page still works.
import("./arena_3d.js").then(({ ArenaView3D }) => {
  try {
    view3d = new ArenaView3D(document.getElementById("view-3d"));
    monitor.view3d = "ready";
    if (monitor.lastFrame) view3d.update(monitor.lastFrame);
  } catch (error) {
    monitor.view3d = `unavailable: ${error.message}`;
    document.getElementById("view-3d-message").textContent = `3D view unavailable: ${error.message}`;
    console.warn("3D view unavailable:", error);
  }
}).catch((error) => {
  monitor.view3d = `unavailable: ${error.message}`;
  document.getElementById("view-3d-message").textContent =
    "3D view unavailable: three.js did not load (run make build, which installs it with npm ci)";
  console.warn("three.js did not load:", error);
});

let drawPending = false;
// While an emergency stop waits for its answer the page does not draw: on a slow machine one drawing of the 3D
// view takes hundreds of ms, and the answer must not queue behind them (at most 2 s, then drawing resumes).
const ESTOP_DRAW_PAUSE_MS = 2000;
function estopWaiting() {
  const e = monitor.estop;
  return e !== null && e.answeredMs === null && performance.timeOrigin + performance.now() - e.clickedMs <
    ESTOP_DRAW_PAUSE_MS;
}

// Drawing takes at most half of the page's thread: after a drawing of D ms the next one waits D ms, so that
// frames and replies are taken (and acknowledged) between drawings even when the 3D view draws slowly.
let drawEndedMs = 0;
let lastDrawMs = 0;
function requestDraw() {
  if (drawPending) return;
  drawPending = true;
  const wait = drawEndedMs + lastDrawMs - performance.now();
  if (wait > 0) setTimeout(() => requestAnimationFrame(draw), wait);
  else requestAnimationFrame(draw);
}

function draw() {
  drawPending = false;
  const frame = monitor.lastFrame;
  if (!frame) return;
  if (estopWaiting()) {
    setTimeout(requestDraw, 50);
    return;
  }
  const started = performance.now();
  topView.draw(frame);
  if (view3d) view3d.update(frame);
  status.update(frame, monitor.selectedRobot);
  events.update(frame.events);
  monitor.framesDrawn++;
  monitor.drawMs = performance.now() - started;
  drawEndedMs = performance.now();
  lastDrawMs = monitor.drawMs;
  monitor.drawMsMax = Math.max(monitor.drawMsMax ?? 0, monitor.drawMs);
  monitor.drawn = { frame_number: frame.frame_number, top: topView.drawnChickIds,
                    view3d: view3d ? view3d.drawnChickIds : null, robots: topView.drawnRobotIds };
}

function onFrame(frame) {
  const now = performance.now();
  monitor.framesReceived++;
  monitor.firstFrameMs ??= now;
  monitor.lastFrameMs = now;
  monitor.lastFrame = frame;
  document.getElementById("frame-info").textContent =
    `frame ${frame.frame_number} · ${frame.chicks.length} chicks · t = ${frame.stamp_s ?? "–"} s`;
  requestDraw();
}

function setConnected(connected, text) {
  monitor.connected = connected;
  const badge = document.getElementById("connection");
  badge.textContent = text;
  badge.className = `state ${connected ? "ok" : "bad"}`;
}

function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  socket = new WebSocket(`${scheme}://${location.host}/ws`);
  framesBeforeConnect = monitor.framesReceived;  // acknowledgements count this connection's frames
  socket.onopen = () => setConnected(true, "live");
  socket.onclose = () => {
    setConnected(false, "disconnected: retrying…");
    for (const onReply of waiting.values()) onReply({ ok: false, message: "connection lost" });
    waiting.clear();
    setTimeout(connect, 1000);
  };
  socket.onmessage = (event) => {
    monitor.lastMessageMs = performance.timeOrigin + performance.now();
    const message = JSON.parse(event.data);
    if (message.type === "frame") {
      onFrame(message);
      // Taken: the monitor keeps at most a few frames ahead of what the page took.
      socket.send(JSON.stringify({ op: "ack", frames: monitor.framesReceived - framesBeforeConnect }));
    } else if (message.type === "parameters") {
      monitor.panels[message.robot ?? ""] = message;
      if ((message.robot ?? "") === monitor.selectedRobot) showPanel();
    } else if (message.type === "hello") {
      monitor.controlEnabled = message.control_enabled;
      control.showMode(message.control_enabled);
      showRobots(message.behavior_nodes ?? { "": message.behavior_node });
    } else if (message.type === "monitor_status") {
      showRefusals(message);
    } else if (message.type === "reply") {
      monitor.replies.push(message);
      const onReply = waiting.get(message.request_id);
      waiting.delete(message.request_id);
      if (onReply) onReply(message);
    }
  };
}

connect();
