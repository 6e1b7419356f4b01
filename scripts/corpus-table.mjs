// Runs tbn on every glTF file named on the command line and prints a Markdown table: the file,
// its triangles, tbn's exit code (and first error line), the Khronos validator's errors in the
// input and in the output, and the sizes. A file named NAME-VARIANT.glb (a quantized or
// compressed copy, say) whose NAME.glb is also listed gets a last column: tbn compare of the two
// outputs (largest angle between their tangents, and w agreement), when they have the same
// triangles.
//
//   cargo build --release && node scripts/corpus-table.mjs corpus/*.glb
//
// Needs `npm ci` (the validator). Outputs go to a temporary folder that is removed at the end.
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

const root = path.resolve(path.dirname(new URL(import.meta.url).pathname), '..');
const tbn = path.join(root, 'target/release/tbn');
const scratch = fs.mkdtempSync(path.join(os.tmpdir(), 'tbn-corpus-'));

/** The validator's error count for `file`, from tests/validate.mjs (the tests' own runner). */
function validatorErrors(file) {
  const run = spawnSync('node', [path.join(root, 'tests/validate.mjs'), file], { encoding: 'utf8' });
  return JSON.parse(run.stdout.trim().split('\n')[0]).errors;
}

const files = process.argv.slice(2);
const outputs = new Map();
const rows = [];
for (const file of files) {
  const name = path.basename(file).replace(/\.(glb|gltf)$/, '');
  const output = path.join(scratch, `${name}.glb`);
  const run = spawnSync(tbn, [file, output, '--backend', 'cpu', '--json', '-q'], { encoding: 'utf8' });
  let triangles = '';
  if (run.status === 0) {
    triangles = JSON.parse(run.stdout).triangles;
    outputs.set(name, output);
  }
  const firstError = run.status === 0 ? '' : ` (${run.stderr.trim().split('\n')[0].replace(/^.*?: /, '').slice(0, 70)})`;
  rows.push({
    name,
    triangles,
    exit: `${run.status}${firstError}`,
    errorsIn: validatorErrors(file),
    errorsOut: run.status === 0 ? validatorErrors(output) : '',
    sizeIn: fs.statSync(file).size,
    sizeOut: run.status === 0 ? fs.statSync(output).size : '',
  });
}
console.log('| file | triangles | exit | validator errors in | out | bytes in | out | vs. the original |');
console.log('|---|---|---|---|---|---|---|---|');
for (const row of rows) {
  let against = '';
  const original = row.name.replace(/-[^-]+$/, '');
  if (original !== row.name && outputs.has(original) && outputs.has(row.name)) {
    const compare = spawnSync(tbn, ['compare', outputs.get(original), outputs.get(row.name), '--any-positions', '--json'], { encoding: 'utf8' });
    try {
      const report = JSON.parse(compare.stdout);
      against = `largest ${report.largest_angle_degrees.toFixed(4)} deg, ${report.within_0_1_degrees_percent.toFixed(2)} % within 0.1 deg, w ${report.w_agreement_percent.toFixed(2)} %`;
    } catch {
      against = compare.stderr.trim().split('\n')[0].replace(/^.*?: /, '').slice(0, 60);
    }
  }
  console.log(`| ${row.name} | ${row.triangles} | ${row.exit} | ${row.errorsIn} | ${row.errorsOut} | ${row.sizeIn} | ${row.sizeOut} | ${against} |`);
}
fs.rmSync(scratch, { recursive: true, force: true });
