// Browser test of the dashboard: a real `spikefly serve` on a fresh data
// directory, Debian's chromium driven by playwright-core, everything done
// through the page as a user would (the REST API is only read, to check).
//
//   node dashboard_test.mjs --spikefly build/server/spikefly --web web --out DIR [--chromium /usr/bin/chromium]
//
// Fails on any page error or console error (except the connection errors the
// browser logs while the server is deliberately down for the restart check,
// and the 4xx answers the test provokes). Writes screenshots to DIR
// (compare, sweep, replay, window, dashboard .png).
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
    const p = spawn(SPIKEFLY, ['serve', '--port', String(port), '--data', dataDir, '--web', WEB, '--workers', '2'],
      { stdio: ['ignore', 'pipe', 'pipe'] });
    let out = '';
    const timer = setTimeout(() => reject(new Error(`server did not start: ${out}`)), 30000);
    p.stdout.on('data', d => {
      out += d;
      const m = out.match(/listening on (http:\/\/[0-9.]+:(\d+))/);
      if (m) { clearTimeout(timer); resolve({ proc: p, url: m[1], port: Number(m[2]) }); }
    });
    p.stderr.on('data', d => { out += d; });
    p.on('exit', (code, signal) => {
      clearTimeout(timer);
      if (!stopping.has(p)) console.error(`server exited (code ${code}, signal ${signal}):\n${out}`);
      reject(new Error(`server exited with ${code}: ${out}`));
    });
  });
}

const stopping = new Set();
function stopServer(s) {
  return new Promise(resolve => {
    if (!s || s.proc.exitCode !== null) return resolve();
    stopping.add(s.proc);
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
const pixelsHash = (page, sel) => page.$eval(sel, c => {
  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  let h = 0;
  for (let i = 0; i < d.length; i += 7) h = (h * 31 + d[i]) >>> 0;
  return h;
});
const dataNum = (page, sel, key) => page.$eval(sel, (c, k) => Number(c.dataset[k] || 0), key);
const text = (page, sel) => page.textContent(sel);
const getJson = async path => (await fetch(`${server.url}/api/v1/${path}`)).json();

async function waitFor(page, fn, arg, what, timeout = 30000) {
  await page.waitForFunction(fn, arg, { timeout, polling: 100 }).catch(e => { throw new Error(`timed out waiting for ${what}: ${e.message}`); });
  log(`ok: ${what}`);
}

const runIdOf = page => decodeURIComponent(new URL(page.url()).hash.replace('#/runs/', ''));

async function fillRunForm(page, { scenario, budget, seed, params = {}, initFrom, json }) {
  await page.selectOption('#scenario', scenario);
  await page.fill('#seed', String(seed));
  if (budget !== undefined) await page.fill('[data-budget]', String(budget));
  for (const [path, v] of Object.entries(params)) {
    const sel = `[data-path="${path}"]`;
    if (await page.$eval(sel, e => e.tagName) === 'SELECT') await page.selectOption(sel, String(v));
    else await page.fill(sel, String(v));
  }
  if (initFrom) await page.selectOption('#init-weights', initFrom);
  if (json) {
    // Fields outside the key parameters: through the JSON editor, as a user would.
    if (!await page.$eval('#new-run details', d => d.open)) await page.click('#new-run details summary');
    const cfg = JSON.parse(await page.inputValue('#config-json'));
    json(cfg);
    await page.fill('#config-json', JSON.stringify(cfg, null, 2));
  }
}

async function startRunFromUi(page, opts) {
  await fillRunForm(page, opts);
  const before = page.url();
  await page.click('#start');
  await page.waitForFunction(b => location.href !== b && /#\/runs\//.test(location.hash), before, { timeout: 30000 });
  const id = runIdOf(page);
  log(`started run ${id} (${opts.scenario}, budget ${opts.budget}, seed ${opts.seed})`);
  return id;
}

async function download(page, selector) {
  const [dl] = await Promise.all([page.waitForEvent('download', { timeout: 15000 }), page.click(selector)]);
  const path = join(tmp, dl.suggestedFilename());
  await dl.saveAs(path);
  return { name: dl.suggestedFilename(), bytes: readFileSync(path) };
}

// Run 1 only has to finish: what is checked while a run trains is checked
// on run 4, whose budget no machine gets through during the test.
const RUN1_SWEEPS = 6000;
const LONG_SWEEPS = 10000000;
// The status of the run the address names (the header's title ends with its id).
const waitStatus = (page, status, what, timeout = 60000) =>
  waitFor(page, s => {
    const id = decodeURIComponent(location.hash.replace(/^#\/runs\//, ''));
    return document.querySelector('#run-title').textContent.endsWith(` · ${id}`) && document.querySelector('#run-status').textContent === s;
  }, status, what, timeout);
// Resolves when fn(arg) (in the page) returns the same JSON for `quiet` ms in a row.
async function waitStable(page, fn, arg, what, quiet = 600, timeout = 30000) {
  const t1 = Date.now() + timeout;
  let last = null, since = Date.now();
  for (;;) {
    const v = JSON.stringify(await page.evaluate(fn, arg));
    if (v !== last) { last = v; since = Date.now(); } else if (Date.now() - since >= quiet) break;
    if (Date.now() > t1) throw new Error(`timed out waiting for ${what} to settle (last ${last})`);
    await page.waitForTimeout(100);
  }
  log(`ok: ${what}`);
  return JSON.parse(last);
}
// Waits for the runs list to refresh `n` more times (it refreshes every 2 s; under load later).
async function waitRefreshes(page, n) {
  const r0 = await page.$eval('#runs', t => Number(t.dataset.renders || 0));
  await page.waitForFunction(([r, k]) => Number(document.querySelector('#runs').dataset.renders || 0) >= r + k, [r0, n], { timeout: 30000, polling: 100 });
}

async function main() {
  // The server and the browser start side by side.
  const starting = startServer(0).then(s => { server = s; log(`server at ${s.url}`); });
  context = await chromium.launchPersistentContext(join(tmp, 'profile'), {
    executablePath: CHROMIUM,
    headless: true,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
    viewport: { width: 1280, height: 900 },
    acceptDownloads: true,
  });
  await starting;
  log('browser up');
  const page = context.pages()[0] || await context.newPage();
  const errors = [];
  let serverDown = false;
  let expectedHttpErrors = 0;  // responses the test provokes on purpose
  let runPosts = 0;
  page.on('request', r => { if (r.method() === 'POST' && /\/api\/v1\/runs$/.test(r.url())) ++runPosts; });
  diagnostics = async () => `page: hash ${await page.evaluate(() => location.hash)}, status ${await text(page, '#run-status')}, ` +
    `stream ${await text(page, '#stream-state')}, run error '${await text(page, '#run-error')}', form error '${await text(page, '#form-error')}'\n` +
    `errors so far:\n  ${errors.join('\n  ')}`;
  const watch = p => {
    p.on('pageerror', e => errors.push(`page error: ${e.message}`));
    p.on('console', m => {
      if (m.type() !== 'error') return;
      if (serverDown && /ERR_CONNECTION_REFUSED|WebSocket connection|Failed to load resource/.test(m.text())) return;
      if (expectedHttpErrors > 0 && /Failed to load resource: the server responded with a status of 4\d\d/.test(m.text())) {
        --expectedHttpErrors;
        return;
      }
      errors.push(`console error: ${m.text()}`);
    });
  };
  watch(page);

  // ---------------------------------------------------------------- first visit, no runs
  await page.goto(server.url + '/');
  await waitFor(page, () => [...document.querySelectorAll('#scenario option')].some(o => o.value === 'gridworld'),
    null, 'the scenario picker lists gridworld');
  check(!await page.$eval('#welcome', e => e.hidden), 'with no runs the welcome is shown');
  await page.keyboard.press('Tab');
  check(await page.evaluate(() => document.activeElement.classList.contains('skip')), 'the first Tab stop is the skip link');

  // Contrast and colour-blind safety, measured on the page's own styles.
  const colours = await page.evaluate(async () => {
    const s = await import('./js/series.js');
    const hex = c => '#' + c.match(/\d+/g).slice(0, 3).map(x => Number(x).toString(16).padStart(2, '0')).join('');
    const swatch = cls => hex(getComputedStyle(document.querySelector(`.sw.${cls}`)).backgroundColor);
    const help = hex(getComputedStyle(document.querySelector('#scenario-desc')).color);
    const bg = hex(getComputedStyle(document.querySelector('#scenario-desc').closest('section')).backgroundColor);
    const critic = swatch('critic'), actor = swatch('actor');
    return { help: s.contrast(help, bg), critic, actor, cvd: s.deuteranopeDistance(critic, actor),
      criticWhite: s.contrast(critic, '#ffffff'), actorWhite: s.contrast(actor, '#ffffff'),
      palette: Math.min(...s.PALETTE.map(c => s.contrast(c, '#ffffff'))) };
  });
  check(colours.help >= 4.5, `helper text contrast ${colours.help.toFixed(2)}:1 >= 4.5:1`);
  check(colours.cvd > 100 && colours.criticWhite >= 3 && colours.actorWhite >= 3,
    `critic ${colours.critic} vs actor ${colours.actor}: ${colours.cvd.toFixed(0)} apart under deuteranopia, ${colours.criticWhite.toFixed(1)}:1 and ${colours.actorWhite.toFixed(1)}:1 on white`);
  check(colours.palette >= 3, `every run colour >= 3:1 on white (lowest ${colours.palette.toFixed(2)}:1)`);

  // ---------------------------------------------------------------- the form
  await page.selectOption('#scenario', 'gridworld');
  check(await page.$eval('select[data-path="method"]', s => [...s.options].map(o => o.value).join()) === 'spikefly,reference', 'method is a choice');
  check(/\(ms\)/.test(await text(page, 'label[for="param-lif-tau0_ms"]')) && (await text(page, '#param-lif-tau0_ms-help')).length > 20,
    'key parameters carry their unit and description');
  await page.selectOption('#scenario', 'ball');
  check(await page.$eval('select[data-path="agent"]', s => [...s.options].map(o => o.value).join()) === 'snn,ann', 'agent (snn/ann) is offered');
  await page.selectOption('#scenario', 'gridworld');
  await page.fill('[data-path="agent.gamma"]', 'abc');
  await page.click('#start');
  check(/config\.agent\.gamma/.test(await text(page, '#form-error')) && await page.$eval('[data-path="agent.gamma"]', e => e.getAttribute('aria-invalid')) === 'true',
    `"abc" is refused naming the field (${await text(page, '#form-error')})`);
  await page.fill('[data-path="agent.gamma"]', '0.9');
  await page.fill('[data-budget]', '0');
  await page.click('#start');
  check(/budget\.iterations/.test(await text(page, '#form-error')), `budget 0 is refused (${await text(page, '#form-error')})`);
  check(runPosts === 0 && (await getJson('runs')).length === 0, 'nothing was sent, no run was created');
  // The JSON editor and the key parameters agree.
  await page.click('#new-run details summary');
  const cfg = JSON.parse(await page.inputValue('#config-json'));
  cfg.lif.tau0_ms = -5;
  await page.fill('#config-json', JSON.stringify(cfg, null, 2));
  check(await page.inputValue('[data-path="lif.tau0_ms"]') === '-5', 'editing the JSON updates the key parameter field');
  await page.fill('[data-budget]', '100');
  expectedHttpErrors = 1;
  await page.click('#start');
  await waitFor(page, () => /invalid_config/.test(document.querySelector('#form-error').textContent), null, 'the server\'s 422 is shown');
  check(await page.$eval('[data-path="lif.tau0_ms"]', e => e.getAttribute('aria-invalid')) === 'true', 'the 422 marks the tau0_ms field itself');
  await page.fill('[data-path="lif.tau0_ms"]', '150');
  check(JSON.parse(await page.inputValue('#config-json')).lif.tau0_ms === 150, 'editing the field updates the JSON');
  await page.selectOption('#scenario', 'ball');
  await page.selectOption('#scenario', 'gridworld');  // back to the defaults

  // ---------------------------------------------------------------- run 1: live views
  runPosts = 0;
  // A double click: the second click lands while the first POST is out. Any
  // second POST would be sent then, before the first answer navigates.
  await fillRunForm(page, { scenario: 'gridworld', budget: RUN1_SWEEPS, seed: 3 });
  const before = page.url();
  await page.dblclick('#start');
  await page.waitForFunction(b => location.href !== b && /#\/runs\//.test(location.hash), before, { timeout: 30000 });
  const run1 = runIdOf(page);
  await page.waitForTimeout(300);
  check(runPosts === 1 && (await getJson('runs')).length === 1, `a double click starts one run (${runPosts} POST)`);
  await waitFor(page, () => Number(document.querySelector('canvas[data-column=sigma_v]')?.dataset.points || 0) > 0, null, 'the sigma_v curve has points');
  await waitFor(page, () => Number(document.querySelector('#raster').dataset.spikes || 0) > 0, null, 'the raster shows spikes');
  check(/^action: (up|down|left|right) at/.test('action: ' + await page.$eval('#raster', c => c.dataset.action) + ' at'), 'the raster labels the action');
  // Keyboard focus survives the runs list's refresh.
  await page.focus(`a[data-key="open-${run1}"]`);
  await waitRefreshes(page, 1);
  check(await page.evaluate(() => document.activeElement.dataset.key) === `open-${run1}`, 'focus stays on the runs list link across a refresh');

  await waitStatus(page, 'succeeded', 'run 1 succeeds', 240000);
  // (Stop, while a run trains, is checked on run 4: here the run cannot end between the Tab and the check.)
  await page.click(`a[data-key="open-${run1}"]`);
  await page.keyboard.press('Tab');
  check(await page.evaluate(() => document.activeElement === [...document.querySelectorAll('#run-view .toolbar button, #run-view .toolbar a')]
    .find(e => !e.disabled && !e.hidden)), `after opening a finished run, the next Tab stop is its first action (${await page.evaluate(() => document.activeElement.textContent)})`);
  await waitFor(page, () => !document.querySelector('#value-panel').hidden && /final/.test(document.querySelector('#value-info').textContent),
    null, 'the final value map is shown');
  check(await dataNum(page, '#value-map', 'cells') === 25, 'the value map has 5x5 cells');
  check(await dataNum(page, '#hist', 'count') > 0 && await dataNum(page, '#hist', 'yticks') >= 2, 'the decision-time histogram has counts and y ticks');
  // The status may come from the runs list before the stream's last rows: wait for them.
  await waitFor(page, () => /latest 0$/.test(document.querySelector('canvas[data-column=latency]')?.getAttribute('aria-label') || ''), null, 'the final latency is 0');

  // One decimation: the live curve is the curve a reload gets.
  // The last rows reach the page after (or before) the status: wait for the
  // header to show every sweep done and the curve to stop changing.
  await waitFor(page, n => document.querySelector('#run-progress-text').textContent.startsWith(`${n} / ${n} `), RUN1_SWEEPS, 'run 1\'s header shows every sweep done');
  const live = await waitStable(page, () => Object.fromEntries([...document.querySelectorAll('#curves canvas[data-column]')].map(c => [c.dataset.column, Number(c.dataset.points)])),
    null, 'run 1\'s live curves');
  const note = await text(page, '#curves-note');
  await page.reload();
  await waitFor(page, () => Number(document.querySelector('canvas[data-column=sigma_v]')?.dataset.points || 0) > 0, null, 'the reloaded curve is drawn');
  const reloaded = await waitStable(page, () => Object.fromEntries([...document.querySelectorAll('#curves canvas[data-column]')].map(c => [c.dataset.column, Number(c.dataset.points)])),
    null, 'run 1\'s reloaded curves');
  check(JSON.stringify(live) === JSON.stringify(reloaded) && /every \d+th iteration kept/.test(note),
    `live and reloaded curves have the same points (sigma_v ${live.sigma_v} / ${reloaded.sigma_v}; "${note}")`);

  // Chart controls: log y, smoothing with the raw envelope, hover read-out.
  const chart = 'canvas[data-column=sigma_v]';
  const fig = 'figure[data-column=sigma_v]';
  const plain = await pixelsHash(page, chart);
  await page.check(`${fig} [data-control=logY]`);
  const logged = await pixelsHash(page, chart);
  check(logged !== plain && await inkedPixels(page, chart) > 500, 'log y redraws the sigma_v chart');
  await page.$eval(`${fig} [data-control=smooth]`, e => { e.value = '0.9'; e.dispatchEvent(new Event('input')); });
  check(await pixelsHash(page, chart) !== logged, 'smoothing 0.9 redraws it (smoothed line over the faint raw curve)');
  await page.check(`${fig} [data-control=logX]`);
  check(await dataNum(page, chart, 'points') > 10, 'log x still plots');
  check(await page.$eval(`${fig} [data-control=x] option[value=wall]`, o => o.disabled), 'wall time is not offered where the rows have none (gridworld)');
  const box = await page.$eval(chart, c => ({ w: c.clientWidth, h: c.clientHeight }));
  await page.hover(chart, { position: { x: box.w * 0.6, y: box.h / 2 } });
  check(/sigma_v|\d/.test(await text(page, `${fig} .readout`)) && await dataNum(page, chart, 'hover') === 1, `hover read-out: ${await text(page, `${fig} .readout`)}`);
  check(JSON.parse(await page.$eval(chart, c => c.dataset.best)).length === 1, 'the best-so-far marker is drawn');

  const csv = await download(page, '#exp-csv');
  const lines = csv.bytes.toString('utf8').trim().split('\n');
  check(lines[0].startsWith('unit,') && lines.length === RUN1_SWEEPS + 1, `metrics CSV has a header and ${RUN1_SWEEPS} rows (${lines.length - 1})`);

  // ---------------------------------------------------------------- compare 3 runs
  const run2 = await startRunFromUi(page, { scenario: 'gridworld', budget: 1500, seed: 4, params: { 'agent.gamma': 0.8 } });
  const run3 = await startRunFromUi(page, { scenario: 'gridworld', budget: 1500, seed: 5, params: { 'agent.gamma': 0.95 } });
  await waitStatus(page, 'succeeded', 'run 3 succeeds');
  await waitFor(page, id => document.querySelector(`tr[data-run="${id}"] .badge`)?.textContent === 'succeeded', run2, 'run 2 succeeds');
  check(/gamma=0\.8/.test(await text(page, `tr[data-run="${run2}"]`)) && /4/.test(await text(page, `tr[data-run="${run2}"] td:nth-child(4)`)),
    'the runs list shows seed and parameters');
  for (const id of [run1, run2, run3]) await page.check(`tr[data-run="${id}"] input[type=checkbox]`);
  await page.click('#compare-selected');
  await waitFor(page, () => document.querySelectorAll('#compare-legend li').length === 3 && document.querySelectorAll('#compare-curves canvas').length > 3,
    null, 'compare shows 3 runs and their curves');
  const diffRows = await page.$$eval('#compare-diff tbody tr', trs => trs.map(t => t.dataset.path));
  check(diffRows.includes('agent.gamma') && diffRows.includes('seed') && !diffRows.includes('agent.alpha') && !diffRows.includes('lif.tau0_ms'),
    `the config diff shows only the differing fields (${diffRows.join(', ')})`);
  check(/gamma=0\.8/.test(await text(page, `#compare-legend li[data-run="${run2}"]`)), 'the legend names the differing fields');
  const cmpChart = '#compare-curves canvas[data-column=sigma_v]';
  check(await dataNum(page, cmpChart, 'points') > 100 && await inkedPixels(page, cmpChart) > 1000, 'the compare chart overlays the runs');
  const cbox = await page.$eval(cmpChart, c => ({ w: c.clientWidth, h: c.clientHeight }));
  await page.hover(cmpChart, { position: { x: cbox.w * 0.3, y: cbox.h / 2 } });
  check(await dataNum(page, cmpChart, 'hover') === 3, 'hover reads out all 3 runs at that x');
  await page.waitForTimeout(300);
  await page.screenshot({ path: join(OUT, 'compare.png'), fullPage: false });
  const link = await page.$eval('#compare-link', a => a.href);
  const page2 = await context.newPage();
  watch(page2);
  await page2.goto(link);
  await page2.waitForFunction(() => document.querySelectorAll('#compare-legend li').length === 3, null, { timeout: 30000 });
  check(JSON.stringify(await page2.$$eval('#compare-diff tbody tr', trs => trs.map(t => t.dataset.path))) === JSON.stringify(diffRows) &&
    JSON.stringify(await page2.$$eval('#compare-legend li', l => l.map(x => x.dataset.run))) === JSON.stringify([run1, run2, run3]),
    'the link reproduces the comparison in a new tab');
  await page2.close();

  // Bulk export of every row of the three runs.
  const bulk = await download(page, '#compare-csv');
  const bl = bulk.bytes.toString('utf8').trim().split('\n');
  const hdr = bl[0].split(',');
  const perRun = {};
  for (const l of bl.slice(1)) { const id = l.split(',')[0]; perRun[id] = (perRun[id] || 0) + 1; }
  check(hdr[0] === 'run' && hdr.includes('unit') && hdr.includes('sigma_v') && perRun[run1] === RUN1_SWEEPS && perRun[run2] === 1500 && perRun[run3] === 1500,
    `the bulk CSV has a run column and every row of every run (${JSON.stringify(perRun)})`);

  // ---------------------------------------------------------------- a 2x2 sweep from the form
  await page.selectOption('#scenario', 'gridworld');
  await page.fill('[data-budget]', '400');
  await page.fill('#sweep-seeds', '1,2');
  await page.fill('[data-grid="agent.gamma"]', '0.8, 0.9');
  await page.click('#sweep-start');
  await waitFor(page, () => /^#\/sweeps\//.test(location.hash), null, 'the sweep view opens');
  await waitFor(page, () => document.querySelectorAll('#sweep-table tbody tr').length === 4 &&
    [...document.querySelectorAll('#sweep-table tbody .badge')].every(b => b.textContent === 'succeeded'), null, 'the sweep\'s 4 runs succeed', 90000);
  await page.selectOption('#sweep-metric', 'optimal_mass');
  await page.click('#sweep-table th[data-col="optimal_mass"] button');
  const colIndex = await page.$$eval('#sweep-table thead th', ths => ths.findIndex(t => t.dataset.col === 'optimal_mass'));
  const sortedVals = async () => page.$$eval(`#sweep-table tbody tr td:nth-child(${colIndex + 1})`, tds => tds.map(t => Number(t.textContent)));
  const desc = await sortedVals();
  await page.click('#sweep-table th[data-col="optimal_mass"] button');
  const asc = await sortedVals();
  check(desc.every((v, i) => i === 0 || v <= desc[i - 1]) && asc.every((v, i) => i === 0 || v >= asc[i - 1]) &&
    await page.$eval('#sweep-table th[data-col="optimal_mass"]', t => t.getAttribute('aria-sort')) === 'ascending',
    `the sweep table sorts by optimal_mass (${desc.join(' ')} / ${asc.join(' ')})`);
  check(await dataNum(page, '#sweep-parallel', 'lines') === 4 && await inkedPixels(page, '#sweep-parallel') > 2000, 'the parallel-coordinates plot is painted (4 lines)');
  const sweepId = decodeURIComponent((await page.evaluate(() => location.hash)).replace('#/sweeps/', ''));
  const sw = await getJson(`sweeps/${encodeURIComponent(sweepId)}`);
  check(sw.runs.length === 4 && JSON.stringify(sw.grid) === JSON.stringify([{ field: 'agent.gamma', values: [0.8, 0.9] }]) && JSON.stringify(sw.seeds) === '[1,2]',
    'the server has the sweep (4 runs, the grid and seeds)');
  await page.screenshot({ path: join(OUT, 'sweep.png'), fullPage: false });

  // ---------------------------------------------------------------- a window run (trains while the ball run does)
  const win = await startRunFromUi(page, { scenario: 'window', budget: 8, seed: 2, params: { placements: 8 },
    json: c => { c.training.episodes_per_batch = 4; c.training.raster_every = 1; } });

  // ---------------------------------------------------------------- a ball run: kept views, reference levels, replay
  const ball = await startRunFromUi(page, { scenario: 'ball', budget: 16, seed: 2,
    params: { 'training.episodes_per_batch': 8, 'training.validate_every': 1, 'training.validation_episodes': 4 },
    // The final evaluation (with the oracle's and the blind plans' levels) on 16 throws, not 200:
    // 200 took about 2 minutes on a loaded 2-core machine.
    json: c => { c.training.eval_episodes = 16; } });
  await waitStatus(page, 'succeeded', 'the ball run succeeds', 120000);
  await page.reload();
  // The sampled decision may come before the release (a ball at rest makes
  // no events), so the event frame is checked drawn, not non-empty.
  await waitFor(page, () => Number(document.querySelector('#raster').dataset.spikes || 0) > 0 && Number(document.querySelector('#hist').dataset.count || 0) > 0 &&
    !document.querySelector('#episode-panel').hidden && !document.querySelector('#episode-view').hidden &&
    document.querySelector('#episode-view').dataset.events !== undefined &&
    /input events of the sampled decision/.test(document.querySelector('#episode-info').textContent),
    null, 'reopened, the finished ball run keeps its raster, histogram and event frame');
  check(/^\(episodes \d+–\d+, batch \d+, \d+ spikes\)$/.test(await text(page, '#raster-info')), `the raster says its episodes, as the curves count (${await text(page, '#raster-info')})`);
  // The reopened view fills from the snapshot and then the stream: wait for it rather than read it once.
  await waitFor(page, () => Number(document.querySelector('canvas[data-column=validation_success_rate]')?.dataset.points || 0) === 2,
    null, 'validation success rate: the 2 measured points');
  // Reference levels: the oracle's and the best blind plan's on the return
  // charts (the rows' levels), 1 and 0 on the score chart, the oracle's
  // success rate (the final summary's) on the success charts.
  const ballRun = await getJson(`runs/${encodeURIComponent(ball)}`);
  const ballRows = (await (await fetch(`${server.url}/api/v1/runs/${encodeURIComponent(ball)}/metrics?format=jsonl`)).text())
    .trim().split('\n').map(l => JSON.parse(l));
  const level = k => ballRows.map(r => r[k]).filter(v => typeof v === 'number' && v !== -1).pop();
  const refsOf = col => page.$eval(`canvas[data-column=${col}]`, c => JSON.parse(c.dataset.refs || '[]'));
  const near = (a, b) => Math.abs(a - b) <= 1e-9 * Math.max(1, Math.abs(b));
  const vr = await refsOf('validation_return'), tr = await refsOf('return');
  const sr = await refsOf('validation_success_rate'), sc = await refsOf('validation_score');
  check(vr.length === 2 && near(vr[0].y, level('oracle_return')) && near(vr[1].y, level('blind_best_return')) &&
    JSON.stringify(tr) === JSON.stringify(vr) && /oracle/.test(vr[0].label) && /blind best/.test(vr[1].label),
    `the return charts draw the oracle and blind-best levels (${JSON.stringify(vr)})`);
  check(JSON.stringify(sc.map(r => r.y)) === '[1,0]', `the score chart draws the oracle at 1 and the best blind plan at 0 (${JSON.stringify(sc)})`);
  check(sr.length === 1 && near(sr[0].y, ballRun.summary.oracle_success_rate) && JSON.stringify(await refsOf('success_rate')) === JSON.stringify(sr),
    `the success charts draw the oracle's success rate of the final evaluation (${JSON.stringify(sr)})`);
  await page.selectOption('figure[data-column=return] [data-control=x]', 'wall');
  check(await dataNum(page, 'canvas[data-column=return]', 'points') === 2, 'a ball run\'s return plots against wall time');
  check(await page.$eval('figure[data-column=eval_success_rate]', f => f.hidden), 'a never-measured metric (-1 throughout) has no panel');
  await page.click('#replay-link');
  await waitFor(page, () => Number(document.querySelector('#replay-scrub').max) > 5, null, 'the replay loads an episode');
  const i0 = await page.$eval('#replay-view', v => Number(v.dataset.index));
  await page.click('#replay-play');
  await waitFor(page, i => Number(document.querySelector('#replay-view').dataset.index) > i, i0, 'play advances the frames');
  await page.click('#replay-play');
  const i1 = await page.$eval('#replay-view', v => Number(v.dataset.index));
  check(i1 > i0, `paused after ${i0} -> ${i1}`);
  const marks = await page.$eval('#replay-top', c => c.dataset.marks);
  const frameInfo = await text(page, '#replay-frame-info');
  const last = await page.$eval('#replay-scrub', s => Number(s.max));
  await page.$eval('#replay-scrub', (s, v) => { s.value = String(v); s.dispatchEvent(new Event('input')); }, last);
  const after = { marks: await page.$eval('#replay-top', c => c.dataset.marks), info: await text(page, '#replay-frame-info'),
    spikes: await dataNum(page, '#replay-raster', 'spikes'), decision: await page.$eval('#replay-view', v => Number(v.dataset.decision)) };
  check(after.marks !== marks && after.info !== frameInfo && after.spikes > 0 && after.decision > 0,
    `the scrubber moves the top view, the event frame and the raster (${JSON.stringify(after)})`);
  await page.screenshot({ path: join(OUT, 'replay.png'), fullPage: false });

  // ---------------------------------------------------------------- the window run's views, kept after it ends
  await page.goto(`${server.url}/#/runs/${encodeURIComponent(win)}`);
  await waitStatus(page, 'succeeded', 'the window run succeeds', 120000);
  await page.reload();
  await waitFor(page, () => Number(document.querySelector('#raster').dataset.spikes || 0) > 0 &&
    !document.querySelector('#flight-panel').hidden && Number(document.querySelector('#flight-side').dataset.paths || 0) === 1 &&
    Number(document.querySelector('#flight-top').dataset.paths || 0) === 1 &&
    document.querySelector('#camera').dataset.image === '1' && document.querySelector('#episode-view').dataset.image === '1' &&
    document.querySelectorAll('#decisions tbody tr').length > 0, null, 'reopened, the finished window run shows its raster, flight, camera image and decisions');
  check(/^\(episode \d+ of batch \d+, \d+ spikes\)$/.test(await text(page, '#raster-info')), `the raster says its episode, as the curves count (${await text(page, '#raster-info')})`);
  check(/^(up|down|left|right|up-left|up-right|down-left|down-right)$/.test(await page.$eval('#raster', c => c.dataset.action)), `the window raster names the actor's move (${await page.$eval('#raster', c => c.dataset.action)})`);
  check(await inkedPixels(page, '#flight-side') > 500 && await inkedPixels(page, '#flight-top') > 500 && await inkedPixels(page, '#camera') > 5000,
    'the side and top views of the flight and the camera image are painted');
  check(await page.$eval('#polarity', p => p.hidden) && /camera image/.test(await text(page, '#episode-info')),
    'the window\'s frame is the camera image (no event polarity legend)');
  const decision = await page.$$eval('#decisions tbody tr:first-child td', tds => tds.map(t => t.textContent));
  check(decision.length === 5 && /^(\[\d,\d\]|null)$/.test(decision[1]) && decision[3].length > 0 && Number.isFinite(Number(decision[4])),
    `the latest decision: state, true state, action, confidence (${decision.join(' | ')})`);
  await waitFor(page, () => Number(document.querySelector('canvas[data-column=success_rate]')?.dataset.points || 0) === 2, null, 'the window run\'s success rate has its 2 batches');
  await page.$eval('#hist-panel', c => c.scrollIntoView());
  await page.screenshot({ path: join(OUT, 'window.png'), fullPage: false });

  // ---------------------------------------------------------------- landing
  await page.goto(server.url + '/');
  const newest = [...await getJson('runs')].sort((a, b) => (a.created_at < b.created_at ? 1 : a.created_at > b.created_at ? -1 : (a.id < b.id ? 1 : -1)));
  const expect = (newest.find(r => r.status === 'running') || newest[0]).id;
  await waitFor(page, id => location.hash === `#/runs/${encodeURIComponent(id)}`, expect, `/ lands on the newest run (${expect})`);

  // ---------------------------------------------------------------- layouts
  await page.setViewportSize({ width: 800, height: 900 });
  await page.goto(`${server.url}/#/runs/${encodeURIComponent(run1)}`);
  await waitStatus(page, 'succeeded', 'run 1 at 800 px');
  const top800 = await page.$eval('#run-view', e => e.getBoundingClientRect().top + window.scrollY);
  check(top800 < 120, `at 800 px the run view starts ${Math.round(top800)} px down`);
  await page.setViewportSize({ width: 390, height: 800 });
  await page.waitForTimeout(300);
  const wide = await page.evaluate(() => ({ page: document.documentElement.scrollWidth,
    budget: (() => { const i = document.querySelector('[data-budget]').getBoundingClientRect(); const c = document.querySelector('#new-run').getBoundingClientRect(); return i.right <= c.right + 0.5; })() }));
  check(wide.page <= 390 && wide.budget, `at 390 px nothing scrolls sideways (${wide.page} px) and the budget input stays in its card`);
  await page.setViewportSize({ width: 1280, height: 900 });

  // ---------------------------------------------------------------- drawing time, 50 runs x 10 000 points
  // (tests/web/draw_bench.mjs measures more cases, against stroked lines.)
  const draw = await page.evaluate(async () => {
    const { drawChart } = await import('./js/charts.js');
    const { PALETTE } = await import('./js/series.js');
    const c = document.createElement('canvas');
    c.style.cssText = 'width:640px;height:200px;position:absolute;left:0;top:0';
    document.body.append(c);
    let seed = 1;
    const rnd = () => (seed = (seed * 16807) % 2147483647) / 2147483647;
    const data = Array.from({ length: 50 }, (_, k) => {
      const xs = new Array(10000), ys = new Array(10000);
      let y = 0;
      for (let i = 0; i < 10000; ++i) { xs[i] = i; y += rnd() - 0.5; ys[i] = y; }
      return { label: `r${k}`, color: PALETTE[k % PALETTE.length], dash: k < PALETTE.length ? [] : [6, 3], xs, ys };
    });
    // Each draw is flushed (getImageData makes Chromium rasterize what was recorded).
    const timed = (series, opts) => { const t0 = performance.now(); drawChart(c, series, { best: 'max', ...opts }); c.getContext('2d').getImageData(0, 0, 1, 1); return performance.now() - t0; };
    const median = a => a.slice().sort((x, y) => x - y)[a.length >> 1];
    const full = [], hover = [];
    for (let t = 0; t < 2; ++t) timed(data.map(x => ({ ...x })), {});  // warm-up (JIT)
    for (let t = 0; t < 7; ++t) full.push(timed(data.map(x => ({ ...x })), { smooth: t % 2 ? 0.6 : 0 }));
    const same = data.map(x => ({ ...x }));
    timed(same, {});
    for (let t = 0; t < 7; ++t) hover.push(timed(same, { hoverX: 1000 + 1000 * t }));
    const out = { full: median(full), hover: median(hover), fullMax: Math.max(...full), mode: c.dataset.mode, cached: c.dataset.cached,
      drawn: Number(c.dataset.drawn), points: Number(c.dataset.points), decimated: c.dataset.decimated };
    c.remove();
    return out;
  });
  log(`drawing 50 runs x 10000 points (${draw.points} points, ${draw.drawn} column spans): median ${draw.full.toFixed(1)} ms a full draw (max ${draw.fullMax.toFixed(1)}), ${draw.hover.toFixed(1)} ms a hover redraw`);
  check(draw.points === 500000 && draw.mode === 'columns' && draw.decimated === 'true' && draw.cached === 'true' && draw.drawn <= 50 * 640,
    'the 500 000-point chart is painted per pixel column, and hover redraws reuse it');

  // ---------------------------------------------------------------- stop, resume (views kept), delete
  // Run 4 trains for longer than the test lasts: what is checked while a run trains is checked here.
  const run4 = await startRunFromUi(page, { scenario: 'gridworld', budget: LONG_SWEEPS, seed: 6, initFrom: run1 });
  await waitStatus(page, 'running', 'run 4 runs');
  await page.keyboard.press('Tab');
  check(await page.evaluate(() => document.activeElement.id) === 'btn-stop', 'after opening a running run, the next Tab stop is Stop');
  const moves = async what => {
    const head = await text(page, '#run-progress-text'), sum = await text(page, '#summary');
    await waitFor(page, ([h, s]) => document.querySelector('#run-progress-text').textContent !== h && document.querySelector('#summary').textContent !== s &&
      document.querySelector('#run-status').textContent === 'running', [head, sum], what);
  };
  await moves('the header and the summary move while run 4 trains');
  await waitFor(page, () => Number(document.querySelector('#hist').dataset.count || 0) > 0, null, 'run 4 has a histogram');
  await page.click('#btn-stop');
  await waitStatus(page, 'stopped', 'Stop stops run 4');
  const histBefore = await dataNum(page, '#hist', 'count');
  await page.click('#btn-resume');
  await waitStatus(page, 'running', 'Resume restarts run 4');
  check(await dataNum(page, '#hist', 'count') >= histBefore, 'Resume keeps the histogram');
  await moves('the header and the summary move after Resume');
  await page.focus('#btn-stop');
  await page.keyboard.press('Enter');
  await waitStatus(page, 'stopped', 'Stop by keyboard');
  await page.click('#btn-delete');
  await page.click('#btn-delete');
  await waitFor(page, id => !location.hash.includes(id) && !document.querySelector(`tr[data-run="${id}"]`), run4, 'Delete (confirmed) removes run 4');

  // ---------------------------------------------------------------- server restart
  await page.goto(`${server.url}/#/runs/${encodeURIComponent(run1)}`);
  await waitFor(page, () => document.querySelector('#stream-state').textContent === 'live', null, 'run 1 view is live');
  await page.screenshot({ path: join(OUT, 'dashboard.png'), fullPage: false });
  serverDown = true;
  const port = server.port;
  await stopServer(server);
  await waitFor(page, () => /reconnecting/.test(document.querySelector('#stream-state').textContent), null, 'the page sees the server go away');
  server = await startServer(port);
  log(`server restarted on port ${port}`);
  await waitFor(page, () => document.querySelector('#stream-state').textContent === 'live' &&
    /connected/.test(document.querySelector('#connection').textContent), null, 'the page reconnects by itself', 20000);
  await waitFor(page, () => Number(document.querySelector('canvas[data-column=sigma_v]')?.dataset.points || 0) > 0, null, 'the curve is back after the restart');
  await waitFor(page, () => Number(document.querySelector('#raster').dataset.spikes || 0) > 0, null, 'the raster is back after the restart (kept with the run)');
  await page.waitForTimeout(300);
  serverDown = false;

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
