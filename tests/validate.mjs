// Runs the Khronos glTF validator on each file named on the command line and prints one JSON
// line per file: {"file", "errors", "warnings", "messages": [first errors]}. Used by tests/validator.rs.
import fs from 'node:fs';
import path from 'node:path';
import validator from 'gltf-validator';

for (const file of process.argv.slice(2)) {
  const bytes = new Uint8Array(fs.readFileSync(file));
  const report = await validator.validateBytes(bytes, {
    uri: file,
    maxIssues: 0,
    externalResourceFunction: (uri) =>
      new Promise((resolve, reject) => {
        fs.readFile(path.join(path.dirname(file), decodeURIComponent(uri)), (err, data) =>
          err ? reject(err) : resolve(new Uint8Array(data)));
      }),
  });
  const messages = report.issues.messages
    .filter((m) => m.severity === 0)
    .slice(0, 5)
    .map((m) => `${m.code} ${m.pointer ?? ''} ${m.message}`);
  console.log(JSON.stringify({
    file,
    errors: report.issues.numErrors,
    warnings: report.issues.numWarnings,
    messages,
  }));
}
