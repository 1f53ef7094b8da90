// node --test tests/web/node_track.test.mjs
//
// The wasm tracker (wasm/www/sdftrack.wasm through wasm/www/sdftrack.js, as the page uses it)
// must give the native tracker's poses bit for bit: the reference is
// `cargo xtask track-json` (sdftrack::pipeline::track), compared as f32 bit patterns.
// Needs `cargo xtask web` first (tests/web/run.sh does it).

import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync, existsSync, mkdtempSync, rmSync } from 'node:fs';
import { spawnSync } from 'node:child_process';
import { tmpdir } from 'node:os';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';
import { Sdftrack, SdftrackError, FIELD } from '../../wasm/www/sdftrack.js';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const wasmPath = join(root, 'wasm/www/sdftrack.wasm');
const demoPath = join(root, 'wasm/www/demo.mcap');

for (const p of [wasmPath, demoPath]) {
  if (!existsSync(p)) throw new Error(`${p} is missing: run \`cargo xtask web\` first`);
}
const wasmModule = new WebAssembly.Module(readFileSync(wasmPath));
const demo = readFileSync(demoPath);

/** The native poses: [{ frame, bits: [x, y, z, yaw] as u32 }]. */
function nativePoses(preset, model, frames) {
  const dir = mkdtempSync(join(tmpdir(), 'sdftrack-web-'));
  try {
    const out = join(dir, 'native.jsonl');
    const args = ['xtask', 'track-json', demoPath, out, '--preset', preset, '--model', model];
    if (frames) args.push('--frames', String(frames));
    const r = spawnSync('cargo', args, {
      cwd: root,
      encoding: 'utf8',
    });
    assert.equal(r.status, 0, `cargo xtask track-json failed:\n${r.stderr}`);
    return readFileSync(out, 'utf8')
      .trim()
      .split('\n')
      .map((l) => JSON.parse(l))
      .map((j) => ({ frame: j.frame, bits: j.pose_bits.map((h) => parseInt(h, 16) >>> 0) }));
  } finally {
    rmSync(dir, { recursive: true, force: true });
  }
}

async function wasmRun(preset, model, limit = Infinity) {
  const t = await Sdftrack.load(wasmModule);
  t.configure(preset, model);
  const n = Math.min(limit, t.open(demo));
  const frames = [];
  for (let i = 0; i < n; i++) frames.push(t.step());
  return { t, n, frames };
}

const hex = (b) => Array.from(b, (v) => v.toString(16).padStart(8, '0')).join(' ');

// The paper preset (300 SGD iterations a frame) is compared on the first 8 frames only, to
// keep the test short; the others on the whole demo.
for (const [preset, model, limit] of [
  ['fast', 'f32', undefined],
  ['fast', 'int8', undefined],
  ['paper', 'f32', 8],
  ['embedded', 'int8', undefined],
]) {
  test(`poses are the native ones bit for bit (${preset}, ${model}${limit ? `, ${limit} frames` : ''})`, async () => {
    const native = nativePoses(preset, model, limit);
    const { n, frames } = await wasmRun(preset, model, limit);
    assert.equal(n, native.length, 'frame count');
    assert.ok(n >= (limit ?? 10), `the demo has ${n} frames`);
    for (let i = 0; i < n; i++) {
      assert.equal(frames[i].index, i);
      assert.equal(native[i].frame, i);
      assert.equal(hex(frames[i].poseBits), hex(native[i].bits), `frame ${i} pose bits (wasm vs native)`);
    }
    // The tracker moved: the last pose is not the first (a frozen tracker would also "match").
    assert.notEqual(hex(frames[n - 1].poseBits), hex(frames[0].poseBits));
  });
}

test('frame records carry the ground truth and running metrics', async () => {
  const { n, frames, t } = await wasmRun('fast', 'f32');
  const last = frames[n - 1].record;
  assert.equal(last[FIELD.EVALUATED], n - 1, 'frame 0 is given, not evaluated');
  for (const { record } of frames) {
    assert.equal(record[FIELD.HAS_GT], 1);
    assert.ok(record[FIELD.IOU] >= 0 && record[FIELD.IOU] <= 1, `IoU ${record[FIELD.IOU]}`);
    assert.ok(record[FIELD.SCAN_POINTS] > 0);
  }
  // Frame 0 starts from the ground-truth box itself.
  assert.ok(Math.abs(frames[0].record[FIELD.IOU] - 1) < 1e-5, `${frames[0].record[FIELD.IOU]}`);
  // Mean IoU is the mean of the evaluated frames' IoUs (f64 in the core, f32 here).
  const ious = frames.slice(1).map((f) => f.record[FIELD.IOU]);
  const mean = ious.reduce((a, b) => a + b, 0) / ious.length;
  assert.ok(Math.abs(last[FIELD.MEAN_IOU] - mean) < 1e-4, `${last[FIELD.MEAN_IOU]} vs ${mean}`);
  assert.ok(last[FIELD.SUCCESS] >= 0 && last[FIELD.SUCCESS] <= 100);
  assert.ok(last[FIELD.PRECISION] >= 0 && last[FIELD.PRECISION] <= 100);
  // Points used lie in the scan; the shape is a set of points near the tracked box.
  assert.ok(frames[n - 1].objectPoints.length / 3 === last[FIELD.POINTS_USED]);
  const info = t.info();
  assert.equal(info.track_id, 'target');
  assert.equal(info.frames, n);
  assert.equal(info.preset, 'fast');
  // Past the end: an error, not a trap.
  assert.throws(() => t.step(), /all \d+ frames are tracked/);
  // Restart gives the same first frames again.
  t.restart();
  assert.equal(hex(t.step().poseBits), hex(frames[0].poseBits));
  assert.equal(hex(t.step().poseBits), hex(frames[1].poseBits));
});

test('the shape is surface points around the tracked box', async () => {
  const { t, frames, n } = await wasmRun('fast', 'f32');
  const { points: s, normals } = t.shape(24);
  assert.ok(s.length >= 3 * 100, `${s.length / 3} shape points`);
  assert.equal(normals.length, s.length);
  for (let i = 0; i < normals.length; i += 3) {
    assert.ok(Math.abs(Math.hypot(normals[i], normals[i + 1], normals[i + 2]) - 1) < 1e-4, 'unit normal');
  }
  const rec = frames[n - 1].record;
  const [x, y, z, yaw] = rec.slice(FIELD.POSE, FIELD.POSE + 4);
  const [l, w, h] = rec.slice(FIELD.SIZE, FIELD.SIZE + 3);
  for (let i = 0; i < s.length; i += 3) {
    const dx = s[i] - x, dy = s[i + 1] - y, dz = s[i + 2] - z;
    const ox = Math.cos(yaw) * dx + Math.sin(yaw) * dy;
    const oy = -Math.sin(yaw) * dx + Math.cos(yaw) * dy;
    assert.ok(Math.abs(ox) <= 0.56 * l && Math.abs(oy) <= 0.56 * w && Math.abs(dz) <= 0.56 * h, `point ${i / 3} outside the box`);
  }
});

test('bad input comes back as a message', async () => {
  const t = await Sdftrack.load(wasmModule);
  assert.throws(() => t.step(), (e) => e instanceof SdftrackError && /no tracklet open/.test(e.message));
  assert.throws(() => t.open(new TextEncoder().encode('hello, not a log')), /not an MCAP file/);
  assert.throws(() => t.open(demo.subarray(0, demo.length - 100)), /truncated|MCAP|CRC/i);
  const bad = Uint8Array.from(demo);
  bad[Math.floor(bad.length / 2)] ^= 0xff;
  assert.throws(() => t.open(bad), SdftrackError);
  assert.throws(() => t.loadModel(new Uint8Array([1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17])), /model/);
  assert.throws(() => t.configure('slow', 'f32'), /unknown preset/);
  // After the errors the module still works.
  assert.equal(t.open(demo), 40);
  assert.equal(t.step().index, 0);
  assert.equal(t.ex.sdftrack_free(12345), -1);
});

// Logs compressed by another writer: the demo rewritten by the Python `mcap` writer with lz4
// (linked blocks) and zstd chunks must read, and track, exactly as the original does.
test('lz4 and zstd logs from the Python mcap writer track like the original', async () => {
  const original = await wasmRun('fast', 'f32', 12);
  const dir = mkdtempSync(join(tmpdir(), 'sdftrack-py-'));
  try {
    for (const compression of ['lz4', 'zstd']) {
      const out = join(dir, `demo-${compression}.mcap`);
      const r = spawnSync(
        'python3',
        [join(root, 'tests/py/rewrite_mcap.py'), demoPath, out, '--compression', compression],
        { encoding: 'utf8' },
      );
      assert.equal(r.status, 0, `rewrite_mcap.py failed (pip install mcap lz4 zstandard):\n${r.stderr}`);
      const bytes = readFileSync(out);
      assert.ok(bytes.includes(Buffer.from(compression)), `${compression} chunks`);
      const t = await Sdftrack.load(wasmModule);
      t.configure('fast', 'f32');
      assert.equal(t.open(bytes), original.t.info().frames);
      for (let i = 0; i < 12; i++) {
        assert.equal(hex(t.step().poseBits), hex(original.frames[i].poseBits), `${compression}: frame ${i}`);
      }
    }
  } finally {
    rmSync(dir, { recursive: true, force: true });
  }
});

// The page's int8 kernels (wasm simd128) against the portable ones, on operands the tracker
// never produces: extreme weights and activations, the saturating requantisation, every shift.
// The check is not in the page's module: this builds one with it, with the page's flags.
test('the simd128 integer kernels give the portable kernels\' bits', () => {
  // As `cargo xtask web` builds: only the wasm target's flags (RUSTFLAGS would override them).
  const env = { ...process.env, CARGO_PROFILE_RELEASE_DEBUG: '0' };
  delete env.RUSTFLAGS;
  delete env.CARGO_ENCODED_RUSTFLAGS;
  env.CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUSTFLAGS = '-Ctarget-feature=+simd128';
  const r = spawnSync(
    'cargo',
    ['build', '--release', '-p', 'sdftrack-wasm', '--features', 'kernel-check',
      '--target', 'wasm32-unknown-unknown', '--target-dir', 'target/web-check'],
    { cwd: root, encoding: 'utf8', env },
  );
  assert.equal(r.status, 0, `building the kernel-check module failed:\n${r.stderr}`);
  const path = join(root, 'target/web-check/wasm32-unknown-unknown/release/sdftrack_wasm.wasm');
  const { exports } = new WebAssembly.Instance(new WebAssembly.Module(readFileSync(path)), {});
  assert.equal(exports.sdftrack_check_int_kernels(), 0);
});
