// Runs every golden case of the sdftrack wasm module and prints the values, in the format the
// firmware uses: `case NAME`, one 8-hex-digit line per value, `end NAME COUNT`.
//
// usage: node tests/node/golden.mjs path/to/sdftrack_wasm.wasm
import { readFileSync } from 'node:fs';

const path = process.argv[2];
if (!path) {
  console.error('usage: node golden.mjs MODULE.wasm');
  process.exit(2);
}
let bytes;
try {
  bytes = readFileSync(path);
} catch (e) {
  console.error(`cannot read ${path}: ${e.message}`);
  process.exit(1);
}
const { instance } = await WebAssembly.instantiate(bytes, {});
const ex = instance.exports;

const lines = [];
const cases = ex.sdftrack_golden_case_count();
for (let i = 0; i < cases; i++) {
  const name = new TextDecoder().decode(
    new Uint8Array(ex.memory.buffer, ex.sdftrack_golden_case_name_ptr(i), ex.sdftrack_golden_case_name_len(i)),
  );
  const len = ex.sdftrack_golden_run(i);
  if (len < 0) {
    console.error(`case ${i} (${name}) did not run`);
    process.exit(1);
  }
  // Read after the run: the memory may have grown, which detaches older views.
  const values = new Uint32Array(ex.memory.buffer, ex.sdftrack_golden_values_ptr(), len);
  lines.push(`case ${name}`);
  for (const v of values) lines.push(v.toString(16).padStart(8, '0'));
  lines.push(`end ${name} ${len}`);
}
process.stdout.write(lines.join('\n') + '\n');
