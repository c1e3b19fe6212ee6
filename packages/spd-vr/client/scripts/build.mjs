// Builds the client into ../src/spd_vr/static/app.js (committed: the page needs no npm or CDN at run time).
// The banner records a hash of src/ so a test can tell when the committed bundle is stale.
import { build } from 'esbuild';
import { createHash } from 'node:crypto';
import { readdirSync, readFileSync } from 'node:fs';
import { join } from 'node:path';

const srcDir = new URL('../src/', import.meta.url).pathname;
const hash = createHash('sha256');
for (const name of readdirSync(srcDir).sort()) {
  hash.update(name);
  hash.update(readFileSync(join(srcDir, name)));
}
const digest = hash.digest('hex');
await build({
  entryPoints: [join(srcDir, 'main.js')],
  bundle: true,
  format: 'esm',
  target: 'es2020',
  minify: true,
  legalComments: 'none',
  banner: { js: `// spd-vr client, built from client/src sha256 ${digest} (three.js is MIT licensed)` },
  outfile: new URL('../../src/spd_vr/static/app.js', import.meta.url).pathname,
});
console.log(`built app.js from src sha256 ${digest}`);
