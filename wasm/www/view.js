// An orbit view on a 2D canvas: perspective projection of points, boxes and trails.
// Drag rotates about the tracked box, the wheel zooms, a double click resets the view.

const UP = [0, 0, 1];
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const norm = (a) => { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; };

/** The 8 corners of a box [x, y, z, yaw, l, w, h]. */
function corners(b) {
  const [x, y, z, yaw, l, w, h] = b;
  const c = Math.cos(yaw), s = Math.sin(yaw);
  const out = [];
  for (const dz of [-h / 2, h / 2]) {
    for (const [dx, dy] of [[l / 2, w / 2], [-l / 2, w / 2], [-l / 2, -w / 2], [l / 2, -w / 2]]) {
      out.push([x + c * dx - s * dy, y + s * dx + c * dy, z + dz]);
    }
  }
  return out;
}
const EDGES = [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4], [0, 4], [1, 5], [2, 6], [3, 7]];

export class OrbitView {
  constructor(canvas) {
    this.canvas = canvas;
    this.g = canvas.getContext('2d');
    this.scene = null;
    this.target = [0, 0, 0];
    this.home = { yaw: -2.4, pitch: 0.45, dist: 15 };
    Object.assign(this, this.home);
    let drag = null;
    canvas.addEventListener('pointerdown', (e) => {
      drag = { x: e.clientX, y: e.clientY, yaw: this.yaw, pitch: this.pitch };
      canvas.setPointerCapture(e.pointerId);
      canvas.classList.add('dragging');
    });
    canvas.addEventListener('pointermove', (e) => {
      if (!drag) return;
      this.yaw = drag.yaw - (e.clientX - drag.x) * 0.008;
      this.pitch = Math.max(0.05, Math.min(1.5, drag.pitch + (e.clientY - drag.y) * 0.006));
      this.draw();
    });
    const end = () => { drag = null; canvas.classList.remove('dragging'); };
    canvas.addEventListener('pointerup', end);
    canvas.addEventListener('pointercancel', end);
    canvas.addEventListener('wheel', (e) => {
      e.preventDefault();
      this.dist = Math.max(3, Math.min(120, this.dist * Math.exp(e.deltaY * 0.0012)));
      this.draw();
    }, { passive: false });
    canvas.addEventListener('dblclick', () => { Object.assign(this, this.home); this.draw(); });
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  /** Looks at the scene from the sensor's side (the sensor is at the origin). */
  frameScene(scan) {
    let cx = 0, cy = 0;
    const n = scan.length / 3;
    for (let i = 0; i < scan.length; i += 3) { cx += scan[i]; cy += scan[i + 1]; }
    if (n) { cx /= n; cy /= n; }
    this.home = { yaw: Math.atan2(-cy, -cx) - 0.5, pitch: 0.45, dist: 15 };
    Object.assign(this, this.home);
  }

  setScene(scene) {
    this.scene = scene;
    const t = scene.tracked;
    this.target = [t[0], t[1], t[2]];
    this.draw();
  }

  #camera(w, h) {
    const cp = Math.cos(this.pitch);
    const eye = [
      this.target[0] + this.dist * cp * Math.cos(this.yaw),
      this.target[1] + this.dist * cp * Math.sin(this.yaw),
      this.target[2] + this.dist * Math.sin(this.pitch),
    ];
    this.eye = eye;
    const f = norm(sub(this.target, eye));
    const r = norm(cross(f, UP));
    const u = cross(r, f);
    const focal = 0.9 * Math.max(w, h);
    return (p) => {
      const d = sub(p, eye);
      const z = dot(d, f);
      if (z < 0.2) return null;
      return [w / 2 + (focal * dot(d, r)) / z, h / 2 - (focal * dot(d, u)) / z, z];
    };
  }

  draw() {
    const c = this.canvas, g = this.g;
    const dpr = window.devicePixelRatio || 1;
    const w = c.clientWidth || c.width, h = c.clientHeight || c.height;
    if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
      c.width = Math.round(w * dpr);
      c.height = Math.round(h * dpr);
    }
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    const s = this.scene;
    if (!s) return;
    const P = this.#camera(w, h);
    // The ground: the bottom of the first (given) box.
    const groundZ = s.groundZ;

    // Ground grid, 1 m, around the target.
    g.lineWidth = 1;
    const R = 16, gx = Math.round(this.target[0]), gy = Math.round(this.target[1]);
    for (let k = -R; k <= R; k++) {
      g.strokeStyle = k % 5 === 0 ? 'rgba(120,140,180,.22)' : 'rgba(120,140,180,.09)';
      this.#line(P, [gx + k, gy - R, groundZ], [gx + k, gy + R, groundZ]);
      this.#line(P, [gx - R, gy + k, groundZ], [gx + R, gy + k, groundZ]);
    }

    // Scan points, coloured by height above the ground.
    const scan = s.scan;
    for (let i = 0; i < scan.length; i += 3) {
      const q = P([scan[i], scan[i + 1], scan[i + 2]]);
      if (!q) continue;
      const hgt = Math.max(0, Math.min(1, (scan[i + 2] - groundZ) / 2));
      g.fillStyle = `rgba(${90 + 60 * hgt | 0},${120 + 40 * hgt | 0},${170 + 40 * hgt | 0},${0.45 + 0.4 * hgt})`;
      const r = Math.max(1, Math.min(2.2, 26 / q[2]));
      g.fillRect(q[0] - r / 2, q[1] - r / 2, r, r);
    }

    // Trails of the centres.
    this.#polyline(P, s.truthTrail, 'rgba(91,227,125,.55)', 1.5);
    this.#polyline(P, s.trail, 'rgba(255,93,115,.8)', 1.5);

    // Shape: surface points, far ones first, lit by a head light and a sky light through
    // their normals (Lambert), so the zero set reads as a surface.
    if (s.shape) {
      const { points: sp, normals: sn } = s.shape;
      const eye = this.eye;
      const pts = [];
      for (let i = 0; i < sp.length; i += 3) {
        const p = [sp[i], sp[i + 1], sp[i + 2]];
        const q = P(p);
        if (!q) continue;
        const n = [sn[i], sn[i + 1], sn[i + 2]];
        const v = norm(sub(eye, p));
        const facing = dot(n, v);
        const light = 0.25 + 0.55 * Math.abs(facing) + 0.2 * Math.max(0, n[2]);
        pts.push([q[0], q[1], q[2], light, facing < 0]);
      }
      pts.sort((a, b) => b[2] - a[2]);
      for (const [x, y, z, light, back] of pts) {
        const k = Math.min(1, light);
        g.fillStyle = back
          ? `rgba(${30 * k | 0},${110 * k | 0},${105 * k | 0},0.35)`
          : `rgba(${70 * k + 20 | 0},${215 * k + 20 | 0},${200 * k + 20 | 0},0.9)`;
        const r = Math.max(1.6, Math.min(4.5, 46 / z));
        g.beginPath();
        g.arc(x, y, r / 2, 0, 2 * Math.PI);
        g.fill();
      }
    }

    // Points the tracker used.
    g.fillStyle = '#ffb347';
    const used = s.used;
    for (let i = 0; i < used.length; i += 3) {
      const q = P([used[i], used[i + 1], used[i + 2]]);
      if (!q) continue;
      const r = Math.max(1.5, Math.min(3.2, 36 / q[2]));
      g.fillRect(q[0] - r / 2, q[1] - r / 2, r, r);
    }

    // Boxes: the ground truth, then the tracked box with its heading.
    if (s.truth) this.#box(P, s.truth, '#5be37d', 1.6, [5, 4]);
    this.#box(P, s.tracked, '#ff5d73', 2.2, []);
    const t = s.tracked;
    const front = [t[0] + Math.cos(t[3]) * t[4] * 0.5, t[1] + Math.sin(t[3]) * t[4] * 0.5, t[2]];
    const tip = [t[0] + Math.cos(t[3]) * (t[4] * 0.5 + 1.2), t[1] + Math.sin(t[3]) * (t[4] * 0.5 + 1.2), t[2]];
    g.strokeStyle = '#ff5d73';
    g.lineWidth = 2;
    this.#line(P, front, tip);
  }

  #line(P, a, b) {
    const p = P(a), q = P(b);
    if (!p || !q) return;
    this.g.beginPath();
    this.g.moveTo(p[0], p[1]);
    this.g.lineTo(q[0], q[1]);
    this.g.stroke();
  }

  #polyline(P, pts, color, width) {
    if (!pts || pts.length < 2) return;
    const g = this.g;
    g.strokeStyle = color;
    g.lineWidth = width;
    g.beginPath();
    let started = false;
    for (const p of pts) {
      const q = P(p);
      if (!q) { started = false; continue; }
      started ? g.lineTo(q[0], q[1]) : g.moveTo(q[0], q[1]);
      started = true;
    }
    g.stroke();
  }

  #box(P, b, color, width, dash) {
    const c = corners(b);
    const g = this.g;
    g.strokeStyle = color;
    g.lineWidth = width;
    g.setLineDash(dash);
    for (const [i, j] of EDGES) this.#line(P, c[i], c[j]);
    g.setLineDash([]);
  }
}
