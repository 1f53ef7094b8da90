// The page: loads sdftrack.wasm, opens a tracklet (demo, file picker, drag and drop), tracks it
// frame by frame in the module and draws scan, points used, shape and boxes in an orbit view.
import { Sdftrack, FIELD, HEALTH } from './sdftrack.js';
import { OrbitView } from './view.js';

const $ = (id) => document.getElementById(id);
const ui = {
  file: $('file'), demo: $('demo'), preset: $('preset'), precision: $('precision'),
  play: $('play'), step: $('step'), restart: $('restart'), scrub: $('scrub'), label: $('frame-label'),
  error: $('error'), viewport: $('viewport'), chart: $('chart'),
};

/** Shape surface points are recomputed at most every this many frames while playing. */
const SHAPE_EVERY = 4;
const SHAPE_RESOLUTION = 22;

let sdf = null;          // the module wrapper
let frames = [];         // per tracked frame: { record, objectPoints, shape, ms }
let total = 0;           // scans in the tracklet
let shown = -1;          // frame on screen
let playing = false;
let busy = false;        // a tracking slice is running
let sourceName = '–';
let lastBytes = null;    // the open tracklet, to reopen on errors
const view = new OrbitView($('view'));

function showError(msg) {
  ui.error.textContent = msg;
  ui.error.hidden = false;
  document.body.dataset.state = 'error';
}
function clearError() {
  ui.error.hidden = true;
  ui.error.textContent = '';
}
window.addEventListener('error', (e) => showError(`Error: ${e.message}`));
window.addEventListener('unhandledrejection', (e) => showError(`Error: ${e.reason && e.reason.message || e.reason}`));

const fmt = (v, digits = 3, unit = '') => (Number.isFinite(v) ? v.toFixed(digits) + unit : '–');

function updatePanel(i) {
  const f = frames[i];
  const r = f.record;
  $('iou').textContent = fmt(r[FIELD.IOU]);
  $('dist').textContent = fmt(r[FIELD.DIST], 2, ' m');
  $('ms').textContent = fmt(f.ms, 1, ' ms');
  $('points').textContent = `${r[FIELD.POINTS_USED]} / ${r[FIELD.SCAN_POINTS]}`;
  $('health').textContent = HEALTH[r[FIELD.HEALTH]] || '?';
  $('success').textContent = fmt(r[FIELD.SUCCESS], 1);
  $('precision-metric').textContent = fmt(r[FIELD.PRECISION], 1);
  $('mean-iou').textContent = fmt(r[FIELD.MEAN_IOU]);
  const tracked = frames.slice(1);
  if (tracked.length) {
    const mean = tracked.reduce((a, g) => a + g.ms, 0) / tracked.length;
    $('fps').textContent = `${(1000 / mean).toFixed(1)} frames/s`;
    document.body.dataset.fps = (1000 / mean).toFixed(2);
  }
  ui.label.textContent = `frame ${i + 1} / ${total}`;
  ui.scrub.value = String(i);
  drawChart(i);
}

function drawChart(i) {
  const c = ui.chart, g = c.getContext('2d');
  const dpr = window.devicePixelRatio || 1;
  const w = c.clientWidth, h = c.clientHeight;
  if (c.width !== w * dpr) { c.width = w * dpr; c.height = h * dpr; }
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  g.strokeStyle = '#263149';
  g.lineWidth = 1;
  for (const v of [0.25, 0.5, 0.75]) {
    g.beginPath(); g.moveTo(0, h - v * (h - 8) - 4); g.lineTo(w, h - v * (h - 8) - 4); g.stroke();
  }
  g.fillStyle = '#8692ad';
  g.font = '10px system-ui';
  g.textAlign = 'right';
  g.fillText('IoU per frame', w - 6, 12);
  g.textAlign = 'left';
  const n = Math.max(total, 2);
  const x = (k) => 4 + (k / (n - 1)) * (w - 8);
  const y = (v) => h - 4 - v * (h - 8);
  g.strokeStyle = '#4fd1c5';
  g.lineWidth = 1.5;
  g.beginPath();
  frames.forEach((f, k) => {
    const v = f.record[FIELD.IOU];
    if (!Number.isFinite(v)) return;
    k === 0 ? g.moveTo(x(k), y(v)) : g.lineTo(x(k), y(v));
  });
  g.stroke();
  g.strokeStyle = 'rgba(255,255,255,.35)';
  g.beginPath(); g.moveTo(x(i), 0); g.lineTo(x(i), h); g.stroke();
}

function show(i) {
  shown = i;
  const f = frames[i];
  // The most recent shape at or before frame i, moved from that frame's pose to this one's.
  let shape = null;
  for (let k = i; k >= 0 && !shape; k--) if (frames[k].shape) shape = repose(frames[k].shape, frames[k].record, f.record);
  const r = f.record;
  view.setScene({
    scan: sdf.scanPoints(i),
    used: f.objectPoints,
    shape,
    groundZ: frames[0].record[FIELD.POSE + 2] - frames[0].record[FIELD.SIZE + 2] / 2,
    tracked: Array.from(r.slice(FIELD.POSE, FIELD.POSE + 4)).concat(Array.from(r.slice(FIELD.SIZE, FIELD.SIZE + 3))),
    truth: r[FIELD.HAS_GT] ? Array.from(r.slice(FIELD.GT, FIELD.GT + 7)) : null,
    trail: frames.slice(0, i + 1).map((g) => [g.record[FIELD.POSE], g.record[FIELD.POSE + 1], g.record[FIELD.POSE + 2]]),
    truthTrail: frames.slice(0, i + 1).filter((g) => g.record[FIELD.HAS_GT]).map((g) => [g.record[FIELD.GT], g.record[FIELD.GT + 1], g.record[FIELD.GT + 2]]),
  });
  updatePanel(i);
}

/** A shape drawn at the pose of record `from`, moved to the pose of record `to`. */
function repose(shape, from, to) {
  if (from === to) return shape;
  const [x0, y0, z0, a0] = from.slice(FIELD.POSE, FIELD.POSE + 4);
  const [x1, y1, z1, a1] = to.slice(FIELD.POSE, FIELD.POSE + 4);
  const d = a1 - a0, c = Math.cos(d), s = Math.sin(d);
  const points = new Float32Array(shape.points.length), normals = new Float32Array(shape.normals.length);
  for (let i = 0; i < points.length; i += 3) {
    const dx = shape.points[i] - x0, dy = shape.points[i + 1] - y0;
    points[i] = x1 + c * dx - s * dy;
    points[i + 1] = y1 + s * dx + c * dy;
    points[i + 2] = shape.points[i + 2] - z0 + z1;
    const nx = shape.normals[i], ny = shape.normals[i + 1];
    normals[i] = c * nx - s * ny;
    normals[i + 1] = s * nx + c * ny;
    normals[i + 2] = shape.normals[i + 2];
  }
  return { points, normals };
}

/** Tracks one more frame in the module; returns its index. */
function trackNext() {
  const t0 = performance.now();
  const s = sdf.step();
  const ms = performance.now() - t0;
  const k = s.index;
  const needShape = k === 0 || k === total - 1 || (s.record[FIELD.SHAPE_UPDATED] && k % SHAPE_EVERY === 0) || !playing;
  frames.push({ record: s.record, objectPoints: s.objectPoints, ms, shape: needShape ? sdf.shape(SHAPE_RESOLUTION) : null });
  return k;
}

/** Shows frame `target`, tracking up to it first (in slices, so the page stays responsive). */
async function goTo(target) {
  if (!sdf || !total) return;
  target = Math.max(0, Math.min(total - 1, target));
  busy = true;
  try {
    while (frames.length <= target) {
      trackNext();
      if (frames.length <= target) {
        ui.label.textContent = `tracking ${frames.length} / ${target + 1}…`;
        await new Promise((r) => setTimeout(r, 0));
      }
    }
    // A paused frame deserves its own shape.
    if (!playing && !frames[target].shape) frames[target].shape = shapeAt(target);
    show(target);
  } catch (e) {
    playing = false;
    showError(e.message);
  } finally {
    busy = false;
    syncButtons();
  }
}

function shapeAt(target) {
  // Only the newest frame's code is in the module; older frames show the shape drawn then.
  return target === frames.length - 1 ? sdf.shape(SHAPE_RESOLUTION) : null;
}

const ICON_PLAY = '<svg viewBox="0 0 16 16" width="14" height="14" aria-hidden="true"><path d="M4 2v12l10-6z" fill="currentColor"/></svg>';
const ICON_PAUSE = '<svg viewBox="0 0 16 16" width="14" height="14" aria-hidden="true"><path d="M3 2h4v12H3zM9 2h4v12H9z" fill="currentColor"/></svg>';

function syncButtons() {
  ui.play.innerHTML = playing ? ICON_PAUSE : ICON_PLAY;
  ui.play.setAttribute('aria-label', playing ? 'pause' : 'play');
  const done = total > 0 && frames.length === total && shown === total - 1;
  if (done && !playing) document.body.dataset.state = ui.error.hidden ? 'done' : 'error';
  else if (total) document.body.dataset.state = playing ? 'playing' : 'paused';
}

async function playLoop() {
  while (playing) {
    if (shown >= total - 1) { playing = false; break; }
    await goTo(shown + 1);
    await new Promise((r) => requestAnimationFrame(() => r()));
  }
  syncButtons();
}

function setPlaying(p) {
  if (!total) return;
  if (p && shown >= total - 1) { frames = []; sdf.restart(); shown = -1; view.resetTrail?.(); }
  playing = p;
  syncButtons();
  if (p) playLoop();
}

/** Starts over at frame 0 with the current tracklet (after a settings change). */
async function reset() {
  frames = [];
  shown = -1;
  await goTo(0);
}

async function openBytes(bytes, name) {
  clearError();
  playing = false;
  try {
    total = sdf.open(bytes);
  } catch (e) {
    showError(`${name}: ${e.message}`);
    return false;
  }
  lastBytes = bytes;
  sourceName = name;
  const info = sdf.info();
  $('source').textContent = name;
  $('source').title = name;
  $('track').textContent = info.track_id;
  $('frames').textContent = String(info.frames);
  $('model').textContent = `${info.model.source} ${info.precision} · crc ${info.model.crc}`;
  ui.scrub.max = String(Math.max(0, total - 1));
  view.frameScene(sdf.scanPoints(0));
  await reset();
  return true;
}

async function openFile(file) {
  const bytes = new Uint8Array(await file.arrayBuffer());
  await openBytes(bytes, file.name);
}

async function loadDemo() {
  const r = await fetch('demo.mcap');
  if (!r.ok) { showError(`demo.mcap: HTTP ${r.status} (run \`cargo xtask web\`)`); return false; }
  return openBytes(new Uint8Array(await r.arrayBuffer()), 'demo.mcap');
}

async function applySettings() {
  clearError();
  try {
    sdf.configure(ui.preset.value, ui.precision.value);
  } catch (e) {
    showError(e.message);
    return;
  }
  const info = sdf.info();
  $('model').textContent = `${info.model.source} ${info.precision} · crc ${info.model.crc}`;
  if (total) {
    const wasPlaying = playing;
    playing = false;
    while (busy) await new Promise((r) => setTimeout(r, 10));
    await reset();
    if (wasPlaying) setPlaying(true);
  }
}

syncButtons();

// Wiring.
ui.file.addEventListener('change', () => ui.file.files[0] && openFile(ui.file.files[0]));
ui.demo.addEventListener('click', loadDemo);
ui.preset.addEventListener('change', applySettings);
$('model-file').addEventListener('change', async () => {
  const f = $('model-file').files[0];
  if (!f) return;
  clearError();
  try {
    sdf.loadModel(new Uint8Array(await f.arrayBuffer()));
  } catch (e) {
    showError(`${f.name}: ${e.message}`);
    return;
  }
  // An int8 blob has no f32 form: the module switched to int8.
  ui.precision.value = sdf.info().precision;
  await applySettings();
});
ui.precision.addEventListener('change', applySettings);
ui.play.addEventListener('click', () => setPlaying(!playing));
ui.step.addEventListener('click', () => { playing = false; if (!busy && shown < total - 1) goTo(shown + 1); });
ui.restart.addEventListener('click', () => { playing = false; if (!busy) goTo(0); });
ui.scrub.addEventListener('input', () => { playing = false; if (!busy) goTo(Number(ui.scrub.value)); });
window.addEventListener('keydown', (e) => {
  if (e.target instanceof HTMLInputElement && e.target.type !== 'range') return;
  if (e.code === 'Space') { e.preventDefault(); setPlaying(!playing); }
  if (e.code === 'ArrowRight' && !busy) { playing = false; goTo(shown + 1); }
  if (e.code === 'ArrowLeft' && !busy) { playing = false; goTo(shown - 1); }
});
for (const ev of ['dragenter', 'dragover']) {
  ui.viewport.addEventListener(ev, (e) => { e.preventDefault(); ui.viewport.classList.add('over'); });
}
for (const ev of ['dragleave', 'drop']) {
  ui.viewport.addEventListener(ev, (e) => { e.preventDefault(); ui.viewport.classList.remove('over'); });
}
ui.viewport.addEventListener('drop', (e) => {
  const f = e.dataTransfer && e.dataTransfer.files[0];
  if (f) openFile(f);
});

// Start: the module, then the demo. `?autoplay` plays it at once (the Chromium test uses it).
(async () => {
  try {
    sdf = await Sdftrack.load(await fetch('sdftrack.wasm'));
  } catch (e) {
    showError(`cannot load sdftrack.wasm: ${e.message} (run \`cargo xtask web\`)`);
    return;
  }
  window.sdftrack = sdf;
  const params = new URLSearchParams(location.search);
  if (params.get('preset')) ui.preset.value = params.get('preset');
  if (params.get('model')) ui.precision.value = params.get('model');
  try {
    sdf.configure(ui.preset.value, ui.precision.value);
  } catch (e) {
    showError(e.message);
  }
  document.body.dataset.state = 'ready';
  if (await loadDemo() && params.has('autoplay')) setPlaying(true);
})();
