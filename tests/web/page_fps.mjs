// node tests/web/page_fps.mjs [--root DIR] [--runs N] [--presets fast,embedded,paper]
//
// The page's tracker speed in headless Chromium: plays the demo tracklet to the end with each
// preset and model (`?autoplay&preset=P&model=M`; fast and embedded by default, paper takes
// minutes a load) and prints the frames/s the page shows (the
// mean time of its `step` calls, frame 0 left out), the median of N page loads (3 by
// default). `--root` serves another checkout's page (built there with `cargo xtask web`), to
// compare builds on the same machine. A measurement, not a test: it asserts only that every
// run played to the end without an error.

import { existsSync } from 'node:fs';
import { join, dirname, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { executablePath, serve, launch } from './page.mjs';

const here = dirname(fileURLToPath(import.meta.url));
const PLAY_TIMEOUT_MS = 300_000;
const MODELS = ['f32', 'int8'];

function option(name, fallback) {
  const i = process.argv.indexOf(name);
  return i > 0 && i + 1 < process.argv.length ? process.argv[i + 1] : fallback;
}

const root = resolve(option('--root', join(here, '..', '..')));
const runs = Math.max(1, Number(option('--runs', '3')) || 3);
const PRESETS = option('--presets', 'fast,embedded').split(',').filter(Boolean);
if (!existsSync(executablePath)) throw new Error(`${executablePath} is missing (apt-get install -y chromium)`);
if (!existsSync(join(root, 'wasm/www/sdftrack.wasm'))) throw new Error(`no ${root}/wasm/www/sdftrack.wasm: run \`cargo xtask web\` there first`);

const median = (v) => { const s = [...v].sort((a, b) => a - b); return s[Math.floor(s.length / 2)]; };

const server = await serve(root);
const browser = await launch();
try {
  const page = await browser.context.newPage();
  console.log(`page of ${root}, ${runs} loads each (median)`);
  console.log(`${'preset'.padEnd(10)} ${'model'.padEnd(6)} ${'frames'.padStart(6)} ${'frames/s'.padStart(9)}   all loads`);
  for (const preset of PRESETS) {
    for (const model of MODELS) {
      const fps = [];
      let label = '';
      for (let r = 0; r < runs; r++) {
        await page.goto(`${server.url}?autoplay&preset=${preset}&model=${model}`);
        await page.waitForFunction(() => ['done', 'error'].includes(document.body.dataset.state), null, { timeout: PLAY_TIMEOUT_MS });
        const state = await page.evaluate(() => document.body.dataset.state);
        // An older page may lack a preset: it says so, and the row is skipped.
        if (state !== 'done') { label = (await page.locator('#error').textContent()).trim(); break; }
        label = (await page.locator('#frame-label').textContent()).trim();
        const shown = await page.evaluate(() => [document.getElementById('preset').value, document.getElementById('precision').value]);
        if (shown[0] !== preset || shown[1] !== model) { label = `the page has no ${preset}/${model}`; break; }
        fps.push(parseFloat(await page.evaluate(() => document.body.dataset.fps)));
      }
      if (fps.length < runs) {
        console.log(`${preset.padEnd(10)} ${model.padEnd(6)} skipped: ${label}`);
        continue;
      }
      const frames = label.replace(/^frame \d+ \/ /, '');
      console.log(`${preset.padEnd(10)} ${model.padEnd(6)} ${frames.padStart(6)} ${median(fps).toFixed(1).padStart(9)}   ${fps.map((f) => f.toFixed(1)).join(' ')}`);
    }
  }
} finally {
  await browser.close();
  server.child.kill('SIGTERM');
}
