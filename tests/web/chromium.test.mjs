// node --test tests/web/chromium.test.mjs
//
// The page in headless Chromium: `cargo xtask serve --port 0` serves wasm/www on 127.0.0.1,
// the page plays the demo tracklet to the end (?autoplay), and the shown mean IoU must be
// above MIN_MEAN_IOU with no console errors; a wrong file must show its error in the page.
// Saves tests/web/out/screenshot.png. Needs `cargo xtask web` first and /usr/bin/chromium
// (tests/web/run.sh installs both).

import { test, after } from 'node:test';
import assert from 'node:assert/strict';
import { mkdirSync, existsSync } from 'node:fs';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';
import { executablePath, serve, launch } from './page.mjs';

/** The demo must be tracked with at least this mean IoU (the running Accuracy shown). */
export const MIN_MEAN_IOU = 0.5;
/** Playing 40 frames takes seconds; a whole page run gets this long. */
const PLAY_TIMEOUT_MS = 240_000;

const here = dirname(fileURLToPath(import.meta.url));
const root = join(here, '..', '..');
const outDir = join(here, 'out');
let server = null, browser = null;
after(async () => {
  if (browser) await browser.close();
  if (server) server.child.kill('SIGTERM');
});

test('the page tracks the demo in Chromium', { timeout: PLAY_TIMEOUT_MS + 180_000 }, async () => {
  assert.ok(existsSync(executablePath), `${executablePath} is missing (apt-get install -y chromium)`);
  assert.ok(existsSync(join(root, 'wasm/www/sdftrack.wasm')), 'run `cargo xtask web` first');
  server = await serve(root);
  browser = await launch();
  const { context } = browser;
  const page = context.pages()[0] || (await context.newPage());
  const problems = [];
  page.on('console', (m) => { if (m.type() === 'error') problems.push(`console: ${m.text()}`); });
  page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
  page.on('requestfailed', (r) => problems.push(`request failed: ${r.url()}`));

  await page.goto(`${server.url}?autoplay`);
  await page.waitForFunction(() => ['done', 'error'].includes(document.body.dataset.state), null, { timeout: PLAY_TIMEOUT_MS });
  const shownError = await page.locator('#error').textContent();
  assert.equal(await page.evaluate(() => document.body.dataset.state), 'done', `page error: ${shownError}`);

  const text = async (id) => (await page.locator(`#${id}`).textContent()).trim();
  const label = await text('frame-label');
  const meanIou = parseFloat(await text('mean-iou'));
  const success = parseFloat(await text('success'));
  const precision = parseFloat(await text('precision-metric'));
  const fps = parseFloat(await page.evaluate(() => document.body.dataset.fps));
  console.log(`chromium: ${label}, mean IoU ${meanIou}, Success ${success}, Precision ${precision}, ${fps} frames/s (fast, f32)`);
  mkdirSync(outDir, { recursive: true });
  await page.screenshot({ path: join(outDir, 'screenshot.png') });

  assert.match(label, /^frame (\d+) \/ \1$/, 'played to the last frame');
  const total = Number(label.match(/\/ (\d+)$/)[1]);
  assert.ok(fps > 0, `frames/s ${fps}`);
  assert.ok(success >= 0 && success <= 100 && precision >= 0 && precision <= 100);
  assert.ok(meanIou > MIN_MEAN_IOU, `mean IoU ${meanIou} <= ${MIN_MEAN_IOU}`);
  assert.deepEqual(problems, [], 'no console errors');

  // Scrubbing back shows a tracked frame again; another decoder starts over at frame 0.
  await page.locator('#scrub').fill('10');
  const labelIs = (want) => page.waitForFunction((w) => document.getElementById('frame-label').textContent.trim() === w, want);
  await labelIs(`frame 11 / ${total}`);
  await page.locator('#precision').selectOption('int8');
  await labelIs(`frame 1 / ${total}`);
  assert.match(await text('model'), /int8/);
  await page.locator('#step').click();
  await labelIs(`frame 2 / ${total}`);
  assert.deepEqual(problems, [], 'no console errors after scrubbing and switching');

  // A model blob that is not one: the message is shown in the page.
  await page.locator('#model-file').setInputFiles({ name: 'bad.sdfm', mimeType: 'application/octet-stream', buffer: Buffer.from('SDFM but not really a model') });
  await page.locator('#error').waitFor({ state: 'visible' });
  assert.match(await page.locator('#error').textContent(), /bad\.sdfm: model: /);

  // A file that is not a log: the message is shown in the page, the demo stays usable.
  await page.locator('#file').setInputFiles({ name: 'notes.mcap', mimeType: 'application/octet-stream', buffer: Buffer.from('not a log at all') });
  await page.locator('#error').waitFor({ state: 'visible' });
  assert.match(await page.locator('#error').textContent(), /notes\.mcap: not an MCAP file/);
  assert.deepEqual(problems, [], 'no console errors after the bad file');
});
