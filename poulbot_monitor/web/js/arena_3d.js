// The arena in 3D with three.js (served from the build's npm install): floor, walls, each robot with its
// heading and its three LED rings, every chick with its id and trail, the group's centre and dispersion.
// Arena frame as is: x, y on the floor from corner A, z up. Drawn only when a frame arrives or the view moves.
import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

import { ROBOT_BODY_HEIGHT_M as ROBOT_HEIGHT_M, ROBOT_RADIUS_M } from "./robot_body.js";
const CHICK_RADIUS_M = 0.03;
const LEDS_PER_RING = 24, RING_COUNT = 3;
const STATUS_COLOURS = { confirmed: 0xc98a12, tentative: 0xe0c060, coasting: 0x9aa3a8, lost: 0xcccccc };

function label(text, colour = "#111") {
  const canvas = document.createElement("canvas");
  canvas.width = 64; canvas.height = 32;
  const g = canvas.getContext("2d");
  g.font = "bold 22px sans-serif";
  g.fillStyle = colour;
  g.textAlign = "center";
  g.fillText(text, 32, 24);
  const sprite = new THREE.Sprite(new THREE.SpriteMaterial({ map: new THREE.CanvasTexture(canvas), depthTest: false }));
  sprite.scale.set(0.16, 0.08, 1);
  return sprite;
}

export class ArenaView3D {
  constructor(container) {
    const width = container.clientWidth || 560, height = container.clientHeight || 560;
    // Throws without WebGL: the page then says the 3D view is unavailable and goes on.
    // No antialiasing: without a GPU (software WebGL) it costs more than the rest of the page.
    this.renderer = new THREE.WebGLRenderer({ antialias: false });
    this.renderer.setSize(width, height);
    this.renderer.setPixelRatio(1);
    container.replaceChildren(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xdde3e0);
    this.camera = new THREE.PerspectiveCamera(45, width / height, 0.05, 50);
    this.camera.up.set(0, 0, 1);
    this.camera.position.set(1.5, -2.6, 3.4);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.target.set(1.5, 1.5, 0);
    this.controls.update();
    this.controls.addEventListener("change", () => this.render());
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x667766, 2.2));
    const sun = new THREE.DirectionalLight(0xffffff, 1.2);
    sun.position.set(2, -1, 5);
    this.scene.add(sun);
    this.arenaSize = null;
    this.robots = new Map();
    this.chicks = new Map();
    this.chickGeometry = new THREE.SphereGeometry(CHICK_RADIUS_M, 12, 8);
    this.group = this._groupMarkers();
    this.drawnChickIds = [];
  }

  _buildArena(arena) {
    this.arenaSize = arena.size_m;
    const s = arena.size_m, h = arena.wall_height_m, t = 0.03;
    const floor = new THREE.Mesh(new THREE.PlaneGeometry(s, s), new THREE.MeshLambertMaterial({ color: 0xf1ede2 }));
    floor.position.set(s / 2, s / 2, 0);
    this.scene.add(floor);
    const grid = new THREE.GridHelper(s, Math.round(s / 0.5), 0xd0c8b6, 0xd0c8b6);
    grid.rotation.x = Math.PI / 2;
    grid.position.set(s / 2, s / 2, 0.001);
    this.scene.add(grid);
    const wallMaterial = new THREE.MeshLambertMaterial({ color: 0x8a8f96, transparent: true, opacity: 0.55 });
    for (const [[x0, y0], [x1, y1]] of arena.walls) {
      const length = Math.hypot(x1 - x0, y1 - y0);
      const wall = new THREE.Mesh(new THREE.BoxGeometry(length + t, t, h), wallMaterial);
      wall.position.set((x0 + x1) / 2, (y0 + y1) / 2, h / 2);
      wall.rotation.z = Math.atan2(y1 - y0, x1 - x0);
      this.scene.add(wall);
    }
  }

  _groupMarkers() {
    const circle = new THREE.Mesh(new THREE.RingGeometry(0.97, 1.0, 64),
      new THREE.MeshBasicMaterial({ color: 0x286ec8, transparent: true, opacity: 0.8, side: THREE.DoubleSide }));
    const disc = new THREE.Mesh(new THREE.CircleGeometry(1.0, 64),
      new THREE.MeshBasicMaterial({ color: 0x286ec8, transparent: true, opacity: 0.08, depthWrite: false }));
    const centre = new THREE.Mesh(new THREE.ConeGeometry(0.03, 0.12, 12),
      new THREE.MeshLambertMaterial({ color: 0x286ec8 }));
    centre.rotation.x = -Math.PI / 2;  // pointing down at the centre
    [circle, disc, centre].forEach((m) => { m.visible = false; this.scene.add(m); });
    return { circle, disc, centre };
  }

  _robot(id) {
    let robot = this.robots.get(id);
    if (robot) return robot;
    const body = new THREE.Group();
    const base = new THREE.Mesh(new THREE.CylinderGeometry(ROBOT_RADIUS_M, ROBOT_RADIUS_M, ROBOT_HEIGHT_M, 32),
      new THREE.MeshLambertMaterial({ color: 0x4a4f57 }));
    base.rotation.x = Math.PI / 2;  // the cylinder's axis along z
    base.position.z = ROBOT_HEIGHT_M / 2;
    body.add(base);
    const arrow = new THREE.Mesh(new THREE.ConeGeometry(0.03, 0.08, 12),
      new THREE.MeshLambertMaterial({ color: 0xffffff }));
    arrow.rotation.z = -Math.PI / 2;  // the cone's tip along +x: the robot's forward
    arrow.position.set(ROBOT_RADIUS_M + 0.04, 0, ROBOT_HEIGHT_M);
    body.add(arrow);
    const leds = [];
    const ledGeometry = new THREE.SphereGeometry(0.008, 6, 4);
    for (let ring = 0; ring < RING_COUNT; ring++) {
      for (let i = 0; i < LEDS_PER_RING; i++) {
        const a = (2 * Math.PI * i) / LEDS_PER_RING;
        const led = new THREE.Mesh(ledGeometry, new THREE.MeshBasicMaterial({ color: 0x222222 }));
        led.position.set(ROBOT_RADIUS_M * Math.cos(a), ROBOT_RADIUS_M * Math.sin(a), 0.03 + ring * 0.03);
        body.add(led);
        leds.push(led);
      }
    }
    const name = label(id, "#111");
    name.position.set(0, 0, ROBOT_HEIGHT_M + 0.1);
    body.add(name);
    this.scene.add(body);
    robot = { body, leds };
    this.robots.set(id, robot);
    return robot;
  }

  _chick(id) {
    let chick = this.chicks.get(id);
    if (chick) return chick;
    const body = new THREE.Mesh(this.chickGeometry, new THREE.MeshLambertMaterial({ color: STATUS_COLOURS.confirmed }));
    const name = label(String(id), "#222");
    const trail = new THREE.Line(new THREE.BufferGeometry(),
      new THREE.LineBasicMaterial({ color: 0xc98a12, transparent: true, opacity: 0.6 }));
    this.scene.add(body, name, trail);
    chick = { body, name, trail };
    this.chicks.set(id, chick);
    return chick;
  }

  // One buffer per chick, grown when a longer trail comes, refilled in place at every frame.
  _setTrail(line, trail) {
    let position = line.geometry.getAttribute("position");
    if (!position || position.count < trail.length) {
      line.geometry.dispose();
      line.geometry = new THREE.BufferGeometry();
      position = new THREE.BufferAttribute(new Float32Array(3 * Math.max(trail.length, 32)), 3);
      position.setUsage(THREE.DynamicDrawUsage);
      line.geometry.setAttribute("position", position);
    }
    trail.forEach(([x, y], i) => position.setXYZ(i, x, y, 0.005));
    position.needsUpdate = true;
    line.geometry.setDrawRange(0, trail.length);
    line.geometry.computeBoundingSphere();
  }

  update(frame) {
    if (this.arenaSize !== frame.arena.size_m) this._buildArena(frame.arena);
    const seen = new Set();
    this.drawnChickIds = [];
    for (const c of frame.chicks) {
      const chick = this._chick(c.id);
      seen.add(c.id);
      chick.body.position.set(c.x_m, c.y_m, CHICK_RADIUS_M);
      chick.body.material.color.setHex(STATUS_COLOURS[c.status] ?? STATUS_COLOURS.confirmed);
      chick.name.position.set(c.x_m, c.y_m, CHICK_RADIUS_M + 0.09);
      this._setTrail(chick.trail, c.trail);
      [chick.body, chick.name, chick.trail].forEach((o) => { o.visible = true; });
      this.drawnChickIds.push(c.id);
    }
    for (const [id, chick] of this.chicks) {
      if (!seen.has(id)) [chick.body, chick.name, chick.trail].forEach((o) => { o.visible = false; });
    }
    for (const r of frame.robots) {
      if (r.x_m === null || r.y_m === null) continue;
      const robot = this._robot(r.robot_id);
      robot.body.position.set(r.x_m, r.y_m, 0);
      robot.body.rotation.z = r.heading_rad ?? 0;
      const intensity = r.led_intensity ?? 1;
      robot.leds.forEach((led, i) => {
        const colour = r.led_colors[i];
        led.material.color.set(colour ?? "#222222");
        if (colour) led.material.color.multiplyScalar(Math.max(intensity, 0.15));
      });
    }
    const g = frame.group;
    const known = g.centre_m && g.centre_m[0] !== null;
    const radius = known && g.dispersion_m ? Math.max(g.dispersion_m, 0.01) : 0;
    this.group.centre.visible = known;
    this.group.circle.visible = this.group.disc.visible = known && radius > 0;
    if (known) {
      const [x, y] = g.centre_m;
      this.group.centre.position.set(x, y, 0.08);
      for (const m of [this.group.circle, this.group.disc]) {
        m.position.set(x, y, 0.004);
        m.scale.set(radius, radius, 1);
      }
    }
    this.render();
  }

  render() {
    this.renderer.render(this.scene, this.camera);
  }
}
