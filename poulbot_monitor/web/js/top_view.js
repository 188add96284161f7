// The arena from above on a 2D canvas: walls, grid, the group's centre and dispersion circle, each chick with
// its id and trail, each robot with its heading and its LED ring. Arena frame: origin at corner A, x right,
// y up (the canvas's y is flipped).
import { ROBOT_RADIUS_M } from "./robot_body.js";  // served by the monitor from poulbot.robot.body
const CHICK_RADIUS_M = 0.03;
const STATUS_COLOURS = { confirmed: "#c98a12", tentative: "#e0c060", coasting: "#9aa3a8", lost: "#cccccc" };

export class TopView {
  constructor(canvas) {
    this.canvas = canvas;
    this.context = canvas.getContext("2d");
    this.margin = 24;
    this.drawnChickIds = [];  // the ids written in the last drawing (read by the tests)
    this.drawnRobotIds = [];
  }

  draw(frame) {
    const { context: g, canvas } = this;
    const size = frame.arena.size_m;
    const scale = (Math.min(canvas.width, canvas.height) - 2 * this.margin) / size;
    const px = (x) => this.margin + x * scale;
    const py = (y) => canvas.height - this.margin - y * scale;
    g.clearRect(0, 0, canvas.width, canvas.height);
    g.fillStyle = "#f1ede2";
    g.fillRect(px(0), py(size), size * scale, size * scale);

    g.strokeStyle = "#e0dacb";
    g.lineWidth = 1;
    for (let v = 0.5; v < size; v += 0.5) {
      g.beginPath(); g.moveTo(px(v), py(0)); g.lineTo(px(v), py(size)); g.stroke();
      g.beginPath(); g.moveTo(px(0), py(v)); g.lineTo(px(size), py(v)); g.stroke();
    }
    g.strokeStyle = "#3d3d3d";
    g.lineWidth = 4;
    for (const [[x0, y0], [x1, y1]] of frame.arena.walls) {
      g.beginPath(); g.moveTo(px(x0), py(y0)); g.lineTo(px(x1), py(y1)); g.stroke();
    }
    g.fillStyle = "#555";
    g.font = "12px sans-serif";
    g.fillText("A", px(0) - 14, py(0) + 14);
    g.fillText("B", px(size) + 4, py(size) - 4);

    g.save();  // everything inside the walls stays inside the drawing of the arena
    g.beginPath(); g.rect(px(0), py(size), size * scale, size * scale); g.clip();
    const group = frame.group;
    if (group.centre_m && group.centre_m[0] !== null) {
      const [cx, cy] = group.centre_m;
      if (group.dispersion_m !== null) {
        g.strokeStyle = "rgba(40, 110, 200, 0.8)";
        g.fillStyle = "rgba(40, 110, 200, 0.08)";
        g.lineWidth = 2;
        g.beginPath(); g.arc(px(cx), py(cy), group.dispersion_m * scale, 0, 2 * Math.PI); g.fill(); g.stroke();
      }
      g.strokeStyle = "rgb(40, 110, 200)";
      g.lineWidth = 2;
      g.beginPath();
      g.moveTo(px(cx) - 8, py(cy)); g.lineTo(px(cx) + 8, py(cy));
      g.moveTo(px(cx), py(cy) - 8); g.lineTo(px(cx), py(cy) + 8);
      g.stroke();
    }

    g.restore();

    this.drawnChickIds = [];
    g.lineWidth = 1.5;
    for (const chick of frame.chicks) {
      if (chick.trail.length > 1) {
        g.strokeStyle = "rgba(201, 138, 18, 0.45)";
        g.beginPath();
        chick.trail.forEach(([x, y], i) => (i ? g.lineTo(px(x), py(y)) : g.moveTo(px(x), py(y))));
        g.stroke();
      }
    }
    g.font = "11px sans-serif";
    for (const chick of frame.chicks) {
      g.fillStyle = STATUS_COLOURS[chick.status] ?? STATUS_COLOURS.confirmed;
      g.beginPath(); g.arc(px(chick.x_m), py(chick.y_m), Math.max(CHICK_RADIUS_M * scale, 3), 0, 2 * Math.PI);
      g.fill();
      g.fillStyle = "#222";
      g.fillText(String(chick.id), px(chick.x_m) + 5, py(chick.y_m) - 5);
      this.drawnChickIds.push(chick.id);
    }

    this.drawnRobotIds = [];
    for (const robot of frame.robots) {
      if (robot.x_m === null || robot.y_m === null) continue;
      const x = px(robot.x_m), y = py(robot.y_m), r = ROBOT_RADIUS_M * scale;
      const heading = robot.heading_rad ?? 0;
      g.globalAlpha = robot.pose_ok ? 1 : 0.45;  // a pose from an earlier frame
      g.fillStyle = "#4a4f57";
      g.beginPath(); g.arc(x, y, r, 0, 2 * Math.PI); g.fill();
      // The first ring's 24 LEDs, LED 0 forward, counter-clockwise seen from above.
      const leds = robot.led_colors.slice(0, 24);
      leds.forEach((colour, i) => {
        const a = heading + (2 * Math.PI * i) / leds.length;
        g.fillStyle = colour;
        g.beginPath();
        g.arc(x + 0.8 * r * Math.cos(a), y - 0.8 * r * Math.sin(a), Math.max(r * 0.12, 1.5), 0, 2 * Math.PI);
        g.fill();
      });
      g.strokeStyle = "#fff";
      g.lineWidth = 3;
      g.beginPath();
      g.moveTo(x, y);
      g.lineTo(x + 1.6 * r * Math.cos(heading), y - 1.6 * r * Math.sin(heading));
      g.stroke();
      g.globalAlpha = 1;
      g.fillStyle = "#111";
      g.font = "bold 12px sans-serif";
      g.fillText(robot.robot_id, x + r + 4, y + r + 10);
      this.drawnRobotIds.push(robot.robot_id);
    }
  }
}
