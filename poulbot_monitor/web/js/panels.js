// The page's panels: robots' and experiment's status, the control buttons, the behaviour node's parameters,
// the latest events and the chicks' ids. Everything is written with textContent (the data is not markup).

function cell(row, text, className) {
  const td = row.insertCell();
  td.textContent = text;
  if (className) td.className = className;
  return td;
}

function fixed(value, digits, unit = "") {
  return value === null || value === undefined ? "–" : `${value.toFixed(digits)}${unit}`;
}

export class StatusPanel {
  constructor() {
    this.robotBody = document.querySelector("#robot-status tbody");
    this.fields = Object.fromEntries([...document.querySelectorAll("#experiment-status [data-field]")]
      .map((dd) => [dd.dataset.field, dd]));
    this.chickCount = document.getElementById("chick-count");
    this.chickList = document.getElementById("chick-list");
  }

  update(frame, robot = "") {
    this.robotBody.replaceChildren();
    // Each robot's own behaviour node (one per robot, in its namespace): its phase and trial in its row.
    const behaviours = Object.fromEntries((frame.behaviors || []).map((b) => [b.robot_id, b]));
    for (const r of frame.robots) {
      const row = this.robotBody.insertRow();
      row.dataset.robot = r.robot_id;
      cell(row, r.robot_id);
      cell(row, r.link, `link-${r.link}`);
      const battery = r.battery_fraction !== null ? `${Math.round(r.battery_fraction * 100)} %` : "";
      cell(row, [fixed(r.battery_voltage_v, 2, " V"), battery].filter(Boolean).join(" · "));
      cell(row, r.behavior || "–");
      const own = behaviours[r.robot_id];
      cell(row, own ? (own.safety_stop ? `safety stop: ${own.safety_reason}` :
        `${own.phase || "idle"}${own.trial ? ` · trial ${own.trial} of ${own.trials_total || "∞"}` : ""}`) : "–");
      cell(row, r.motors_enabled ? "on" : "held");
      cell(row, r.x_m === null ? "unknown" :
        `${fixed(r.x_m, 2)}, ${fixed(r.y_m, 2)} m · ${fixed((r.heading_rad * 180) / Math.PI, 0, "°")}` +
        (r.pose_ok ? "" : " (not seen)"));
    }
    // Several robots: the experiment of the robot chosen for the panels (else the latest status).
    const b = (robot && behaviours[robot]) || frame.behavior;
    this.fields.experiment.textContent = b.experiment || "idle";
    this.fields.phase.textContent = b.phase ? `${b.phase} (${b.active_primitive})` : "–";
    this.fields.trial.textContent = b.trial ? `${b.trial} of ${b.trials_total || "∞"}` : "–";
    this.fields.state.textContent = b.safety_stop ? `safety stop: ${b.safety_reason}` :
      b.running ? "running" : (b.experiment ? "paused or ended" : "idle");
    const g = frame.group;
    this.fields.group.textContent = g.centre_m ?
      `${g.count} chicks · centre ${fixed(g.centre_m[0], 2)}, ${fixed(g.centre_m[1], 2)} m · dispersion ` +
      `${fixed(g.dispersion_m, 2, " m")} · robot–group ${fixed(b.robot_group_distance_m, 2, " m")}` :
      `${g.count} chicks`;
    this.chickCount.textContent = `(${frame.chicks.length})`;
    this.chickList.replaceChildren(...frame.chicks.map((c) => {
      const span = document.createElement("span");
      span.textContent = String(c.id);
      span.dataset.chick = String(c.id);
      span.title = c.status;
      return span;
    }));
  }
}

// Wall-clock stamps as a time of day; simulated time (use_sim_time) in seconds.
function eventTime(seconds) {
  if (seconds === null) return "–";
  return seconds > 1e9 ? new Date(seconds * 1000).toLocaleTimeString() : `${seconds.toFixed(1)} s`;
}

export class EventList {
  constructor(list) {
    this.list = list;
    this.shown = "";
  }

  update(events) {
    const key = events.map((e) => `${e.time_s}${e.kind}`).join();
    if (key === this.shown) return;
    this.shown = key;
    this.list.replaceChildren(...events.map((e) => {
      const item = document.createElement("li");
      const kind = document.createElement("span");
      kind.className = "kind";
      kind.textContent = e.kind.replaceAll("_", " ");
      item.append(`${eventTime(e.time_s)} `, kind, e.description);
      return item;
    }));
  }
}

export class ControlPanel {
  constructor(section, send) {
    this.reply = section.querySelector("#control-reply");
    this.mode = section.querySelector("#control-mode");
    for (const button of section.querySelectorAll("button[data-op]")) {
      button.addEventListener("click", () => {
        this.show(`${button.dataset.op}…`, "");
        send(button.dataset.op, (reply) => this.show(reply.message, reply.ok ? "ok" : "refused"));
      });
    }
  }

  showMode(enabled) {
    this.mode.textContent = enabled ?
      "Every change needs the control token (the emergency stop does not; releasing it does)." :
      "View only: this monitor was started without a token file, so it refuses every change (the emergency " +
      "stop still works).";
  }

  show(text, state) {
    this.reply.textContent = text;
    this.reply.className = `reply ${state}`;
  }
}

export class ParameterPanel {
  constructor(table, send) {
    this.body = table.querySelector("tbody");
    this.send = send;
    this.rows = new Map();  // name -> {current, input, answer}
    this.names = "";
  }

  clear() {
    this.names = null;  // the next update builds the table afresh
  }

  update(parameters) {
    const names = parameters.map((p) => p.name).join();
    if (names !== this.names) this._build(parameters);
    for (const p of parameters) {
      const row = this.rows.get(p.name);
      row.current.textContent = this._text(p.value);
    }
  }

  _text(value) {
    return value === null ? "–" : Array.isArray(value) ? value.join(", ") : String(value);
  }

  _build(parameters) {
    this.names = parameters.map((p) => p.name).join();
    this.rows.clear();
    this.body.replaceChildren();
    for (const p of parameters) {
      const row = this.body.insertRow();
      row.dataset.parameter = p.name;
      const name = cell(row, p.name);
      name.title = p.description + (p.constraints ? ` (${p.constraints})` : "");
      const current = cell(row, "");
      const edit = row.insertCell();
      const editable = !p.read_only && ["bool", "integer", "double", "string"].includes(p.type);
      let input = null;
      if (editable) {
        input = document.createElement("input");
        if (p.type === "bool") {
          input.type = "checkbox";
          input.checked = Boolean(p.value);
        } else if (p.type === "string") {
          input.type = "text";
          input.value = p.value ?? "";
        } else {
          input.type = "number";
          input.step = p.step || (p.type === "integer" ? 1 : "any");
          if (p.range) { input.min = p.range[0]; input.max = p.range[1]; }
          input.value = p.value ?? "";
        }
        input.name = p.name;
        const button = document.createElement("button");
        button.type = "button";
        button.textContent = "Set";
        button.addEventListener("click", () => this._set(p, input, answer));
        input.addEventListener("keydown", (event) => { if (event.key === "Enter") this._set(p, input, answer); });
        edit.append(input, " ", button);
      } else {
        edit.textContent = p.read_only ? "read-only" : p.type;
        edit.className = "muted";
      }
      cell(row, p.range ? `${p.range[0]} … ${p.range[1]}` : (p.constraints || ""));
      const answer = cell(row, "", "answer");
      this.rows.set(p.name, { current, input, answer });
    }
  }

  _set(p, input, answer) {
    let value;
    if (p.type === "bool") value = input.checked;
    else if (p.type === "string") value = input.value;
    else value = input.value.trim() === "" ? input.value : Number(input.value);
    answer.textContent = "…";
    answer.className = "answer";
    this.send(p.name, value, (reply) => {
      answer.textContent = reply.message;
      answer.className = `answer ${reply.ok ? "ok" : "refused"}`;
    });
  }
}
