// Browser test of the dashboard: a real `spikefly serve` on a fresh data
// directory, Debian's chromium driven by playwright-core, everything done
// through the page as a user would.
//
//   node dashboard_test.mjs --spikefly build/server/spikefly --web web --out DIR [--chromium /usr/bin/chromium]
//
// Fails on any page error or console error (except the connection errors the
// browser logs while the server is deliberately down for the restart check).
import { spawn } from 'node:child_process';
import { mkdtempSync, readFileSync, rmSync, mkdirSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromium } from 'playwright-core';

const args = Object.fromEntries(process.argv.slice(2).reduce((acc, a, i, all) => {
  if (a.startsWith('--')) acc.push([a.slice(2), all[i + 1]]);
  return acc;
}, []));
const SPIKEFLY = args.spikefly;
const WEB = args.web;
const OUT = args.out || '.';
const CHROMIUM = args.chromium || '/usr/bin/chromium';
if (!SPIKEFLY || !WEB) { console.error('usage: --spikefly BIN --web DIR [--out DIR]'); process.exit(2); }
mkdirSync(OUT, { recursive: true });

const t0 = Date.now();
const log = msg => console.log(`[${((Date.now() - t0) / 1000).toFixed(1)}s] ${msg}`);
const tmp = mkdtempSync(join(tmpdir(), 'spikefly-web-'));
const dataDir = join(tmp, 'data');
let server = null;
let context = null;

function startServer(port) {
  return new Promise((resolve, reject) => {
    const p = spawn(SPIKEFLY, ['serve', '--port', String(port), '--data', dataDir, '--web', WEB, '--workers', '1'],
      { stdio: ['ignore', 'pipe', 'pipe'] });
    let out = '';
    const timer = setTimeout(() => reject(new Error(`server did not start: ${out}`)), 10000);
    p.stdout.on('data', d => {
      out += d;
      const m = out.match(/listening on (http:\/\/[0-9.]+:(\d+))/);
      if (m) { clearTimeout(timer); resolve({ proc: p, url: m[1], port: Number(m[2]) }); }
    });
    p.stderr.on('data', d => { out += d; });
    p.on('exit', code => { clearTimeout(timer); reject(new Error(`server exited with ${code}: ${out}`)); });
  });
}

function stopServer(s) {
  return new Promise(resolve => {
    if (!s || s.proc.exitCode !== null) return resolve();
    s.proc.removeAllListeners('exit');
    s.proc.on('exit', () => resolve());
    s.proc.kill('SIGTERM');
  });
}

function check(cond, what) {
  if (!cond) throw new Error(`check failed: ${what}`);
  log(`ok: ${what}`);
}

// Number of pixels that are not fully transparent: "the canvas is not blank".
const inkedPixels = (page, sel) => page.$eval(sel, c => {
  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  let n = 0;
  for (let i = 3; i < d.length; i += 4) if (d[i] > 0) ++n;
  return n;
});
const dataNum = (page, sel, key) => page.$eval(sel, (c, k) => Number(c.dataset[k] || 0), key);

async function waitFor(page, fn, arg, what, timeout = 20000) {
  await page.waitForFunction(fn, arg, { timeout, polling: 100 }).catch(e => { throw new Error(`timed out waiting for ${what}: ${e.message}`); });
  log(`ok: ${what}`);
}

async function startRunFromUi(page, { iterations, seed, initFrom }) {
  await page.selectOption('#scenario', 'gridworld');
  await page.fill('#seed', String(seed));
  await page.fill('[data-budget=iterations]', String(iterations));
  if (initFrom) await page.selectOption('#init-weights', initFrom);
  const before = page.url();
  await page.click('#start');
  await page.waitForFunction(b => location.href !== b && /#\/runs\//.test(location.hash), before, { timeout: 10000 });
  const id = decodeURIComponent(new URL(page.url()).hash.replace('#/runs/', ''));
  log(`started run ${id} (${iterations} iterations, seed ${seed}${initFrom ? `, weights of ${initFrom}` : ''})`);
  return id;
}

async function download(page, selector) {
  const [dl] = await Promise.all([page.waitForEvent('download', { timeout: 10000 }), page.click(selector)]);
  const path = join(tmp, dl.suggestedFilename());
  await dl.saveAs(path);
  return { name: dl.suggestedFilename(), bytes: readFileSync(path) };
}

async function main() {
  server = await startServer(0);
  log(`server at ${server.url}`);
  context = await chromium.launchPersistentContext(join(tmp, 'profile'), {
    executablePath: CHROMIUM,
    headless: true,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
    viewport: { width: 1360, height: 900 },
    acceptDownloads: true,
  });
  const page = context.pages()[0] || await context.newPage();
  const errors = [];
  let serverDown = false;
  let expectedHttpErrors = 0;  // responses the test provokes on purpose
  diagnostics = async () => `page: status ${await page.textContent('#run-status')}, stream ${await page.textContent('#stream-state')}, ` +
    `run error '${await page.textContent('#run-error')}', form error '${await page.textContent('#form-error')}'\n` +
    `errors so far:\n  ${errors.join('\n  ')}`;
  page.on('pageerror', e => errors.push(`page error: ${e.message}`));
  page.on('console', m => {
    if (m.type() !== 'error') return;
    // While the server is down on purpose the browser reports refused connections.
    if (serverDown && /ERR_CONNECTION_REFUSED|WebSocket connection|Failed to load resource/.test(m.text())) return;
    if (expectedHttpErrors > 0 && /Failed to load resource: the server responded with a status of 4\d\d/.test(m.text())) {
      --expectedHttpErrors;
      return;
    }
    errors.push(`console error: ${m.text()}`);
  });

  await page.goto(server.url + '/');
  await waitFor(page, () => [...document.querySelectorAll('#scenario option')].some(o => o.value === 'gridworld'),
    null, 'the scenario picker lists gridworld');
  check(await page.$eval('#config-json', t => JSON.parse(t.value).agent.gamma === 0.9), 'the default config is shown (agent.gamma 0.9)');
  check(await page.$('[data-path="agent.gamma"]') !== null, 'agent.gamma is offered as a key parameter');

  // A bad parameter: the server's problem+json is shown and the field marked.
  await page.fill('[data-path="lif.tau0_ms"]', '1');
  await page.dispatchEvent('[data-path="lif.tau0_ms"]', 'change');
  expectedHttpErrors = 1;
  await page.click('#start');
  await waitFor(page, () => /invalid_config/.test(document.querySelector('#form-error').textContent), null,
    'a rejected config shows the server error');
  await page.selectOption('#scenario', 'gridworld');  // back to the defaults
  await page.dispatchEvent('#scenario', 'change');

  // Run 1: train from the UI and watch it.
  const run1 = await startRunFromUi(page, { iterations: 12000, seed: 3 });
  await waitFor(page, () => Number(document.querySelector('canvas[data-column=sigma_v]')?.dataset.points || 0) > 0,
    null, 'the sigma_v curve has points');
  const p1 = await dataNum(page, 'canvas[data-column=sigma_v]', 'points');
  await waitFor(page, p => Number(document.querySelector('canvas[data-column=sigma_v]').dataset.points) > p, p1,
    `the sigma_v curve grows past ${p1} points`);
  check(await page.$('canvas[data-column=latency]') !== null && await page.$('canvas[data-column=mean_decision_ms]') !== null,
    'latency and decision-time curves exist');
  await waitFor(page, () => Number(document.querySelector('#raster').dataset.spikes || 0) > 0, null, 'the raster shows spikes');
  check(await inkedPixels(page, '#raster') > 500, 'the raster canvas is not blank');
  check(await inkedPixels(page, 'canvas[data-column=sigma_v]') > 500, 'the curve canvas is not blank');
  const rasterAt = await page.textContent('#raster-info');
  await waitFor(page, a => document.querySelector('#raster-info').textContent !== a, rasterAt, 'the raster updates');

  await waitFor(page, () => document.querySelector('#run-status').textContent === 'succeeded', null, 'run 1 succeeds', 60000);
  await waitFor(page, () => !document.querySelector('#value-panel').hidden && /final/.test(document.querySelector('#value-info').textContent),
    null, 'the final value map is shown');
  check(await dataNum(page, '#value-map', 'cells') === 25, 'the value map has 5x5 cells');
  check(await inkedPixels(page, '#value-map') > 5000, 'the value map canvas is not blank');
  check(await dataNum(page, '#hist', 'count') > 0, 'the decision-time histogram has decisions');
  const latency = await page.$eval('canvas[data-column=latency]', c => c.getAttribute('aria-label'));
  check(/latest 0$/.test(latency), `the final latency is 0 (${latency})`);
  await page.locator('#run-view').screenshot({ path: join(OUT, 'dashboard.png') });
  log(`screenshot ${join(OUT, 'dashboard.png')}`);

  // Exports.
  const wj = await download(page, '#exp-json');
  const weights = JSON.parse(wj.bytes.toString('utf8'));
  check(weights.tensors && Object.keys(weights.tensors).length > 0 && weights.metadata.lif.tau0_ms === 150,
    `weights JSON parses (${wj.name}, tensors ${Object.keys(weights.tensors)})`);
  const ws = await download(page, '#exp-st');
  const headerLen = Number(ws.bytes.readBigUInt64LE(0));
  const header = JSON.parse(ws.bytes.subarray(8, 8 + headerLen).toString('utf8'));
  const tensors = Object.entries(header).filter(([k]) => k !== '__metadata__');
  const dataLen = ws.bytes.length - 8 - headerLen;
  check(tensors.length > 0 && tensors.every(([, t]) => t.dtype === 'F32' && t.data_offsets[1] <= dataLen),
    `safetensors parses (${ws.name}, ${tensors.length} tensor(s), ${dataLen} data bytes)`);
  const csv = await download(page, '#exp-csv');
  const lines = csv.bytes.toString('utf8').trim().split('\n');
  check(lines[0].startsWith('unit,') && lines[0].includes('sigma_v') && lines.length === 12001,
    `metrics CSV has a header and 12000 rows (${lines.length - 1})`);

  // Run 2 from run 1's weights: stop it, resume it, stop it, delete it.
  const run2 = await startRunFromUi(page, { iterations: 2000000, seed: 4, initFrom: run1 });
  await waitFor(page, () => document.querySelector('#run-status').textContent === 'running', null, 'run 2 runs');
  await waitFor(page, () => Number(document.querySelector('canvas[data-column=sigma_v]')?.dataset.points || 0) > 0,
    null, 'run 2 plots');

  // Reload mid-run: the snapshot brings the curve back and the stream goes on.
  await page.reload();
  await waitFor(page, () => Number(document.querySelector('canvas[data-column=sigma_v]')?.dataset.points || 0) > 0,
    null, 'after the reload the curve is back from the snapshot');
  check(await page.textContent('#run-status') === 'running', 'run 2 is still running after the reload');
  const p2 = await dataNum(page, 'canvas[data-column=sigma_v]', 'points');
  const r2 = await page.textContent('#raster-info');
  await waitFor(page, ([p, r]) => Number(document.querySelector('canvas[data-column=sigma_v]').dataset.points) > p &&
    document.querySelector('#raster-info').textContent !== r, [p2, r2], 'after the reload the curve and the raster go on updating');
  await page.click('#btn-stop');
  await waitFor(page, () => document.querySelector('#run-status').textContent === 'stopped', null, 'Stop stops run 2');
  await waitFor(page, id => document.querySelector(`tr[data-run="${id}"] .badge`)?.textContent === 'stopped', run2,
    'the runs list shows run 2 stopped');
  await page.click('#btn-resume');
  await waitFor(page, () => document.querySelector('#run-status').textContent === 'running', null, 'Resume restarts run 2');
  await page.focus('#btn-stop');
  await page.keyboard.press('Enter');
  await waitFor(page, () => document.querySelector('#run-status').textContent === 'stopped', null, 'Stop by keyboard');
  await page.click('#btn-delete');
  await page.click('#btn-delete');
  await waitFor(page, id => location.hash === '#/' && !document.querySelector(`tr[data-run="${id}"]`), run2,
    'Delete (confirmed) removes run 2');

  // Server restart: the page notices, and reconnects to the run's stream by itself.
  await page.click(`tr[data-run="${run1}"] a`);
  await waitFor(page, () => document.querySelector('#stream-state').textContent === 'live', null, 'run 1 view is live');
  serverDown = true;
  const port = server.port;
  await stopServer(server);
  await waitFor(page, () => /reconnecting/.test(document.querySelector('#stream-state').textContent), null,
    'the page sees the server go away');
  server = await startServer(port);
  log(`server restarted on port ${port}`);
  await waitFor(page, () => document.querySelector('#stream-state').textContent === 'live' &&
    /connected/.test(document.querySelector('#connection').textContent), null, 'the page reconnects by itself', 20000);
  await page.waitForTimeout(300);
  serverDown = false;
  check(await dataNum(page, 'canvas[data-column=sigma_v]', 'points') > 0, 'the curve is back after the restart');

  check(errors.length === 0, `no page or console errors${errors.length ? `:\n  ${errors.join('\n  ')}` : ''}`);
}

let failed = false;
let diagnostics = () => '';
try {
  await main();
  log('PASS');
} catch (e) {
  failed = true;
  console.error(`FAIL: ${e.stack || e.message}`);
  console.error(await diagnostics().catch(() => ''));
} finally {
  if (context) await context.close().catch(() => {});
  await stopServer(server);
  rmSync(tmp, { recursive: true, force: true });
}
process.exit(failed ? 1 : 0);
