// Browser test of the dashboard: a real `spikefly serve` on a fresh data
// directory, Debian's chromium driven by playwright-core, everything done
// through the page as a user would (the REST API is only read, to check).
//
//   node dashboard_test.mjs --spikefly build/server/spikefly --web web --out DIR [--chromium /usr/bin/chromium]
//
// Fails on any page error or console error (except the connection errors the
// browser logs while the server is deliberately down for the restart check,
// and the 4xx answers the test provokes). Writes screenshots to DIR.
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
    const timer = setTimeout(() => reject(new Error(`server did not start: ${out}`)), 10000);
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

async function fillRunForm(page, { scenario, budget, seed, params = {}, initFrom }) {
  await page.selectOption('#scenario', scenario);
  await page.fill('#seed', String(seed));
  if (budget !== undefined) await page.fill('[data-budget]', String(budget));
  for (const [path, v] of Object.entries(params)) {
    const sel = `[data-path="${path}"]`;
    if (await page.$eval(sel, e => e.tagName) === 'SELECT') await page.selectOption(sel, String(v));
    else await page.fill(sel, String(v));
  }
  if (initFrom) await page.selectOption('#init-weights', initFrom);
}

async function startRunFromUi(page, opts) {
  await fillRunForm(page, opts);
  const before = page.url();
  await page.click('#start');
  await page.waitForFunction(b => location.href !== b && /#\/runs\//.test(location.hash), before, { timeout: 15000 });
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

const RUN1_SWEEPS = 40000;
const waitStatus = (page, status, what, timeout = 60000) =>
  waitFor(page, s => document.querySelector('#run-status').textContent === s, status, what, timeout);

async function main() {
  server = await startServer(0);
  log(`server at ${server.url}`);
  context = await chromium.launchPersistentContext(join(tmp, 'profile'), {
    executablePath: CHROMIUM,
    headless: true,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
    viewport: { width: 1280, height: 900 },
    acceptDownloads: true,
  });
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
  // Long enough (about 5 s on an idle machine) that the live views are seen while it trains.
  await fillRunForm(page, { scenario: 'gridworld', budget: RUN1_SWEEPS, seed: 3 });
  const before = page.url();
  await page.dblclick('#start');
  await page.waitForFunction(b => location.href !== b && /#\/runs\//.test(location.hash), before, { timeout: 15000 });
  const run1 = runIdOf(page);
  await page.waitForTimeout(300);
  check(runPosts === 1 && (await getJson('runs')).length === 1, `a double click starts one run (${runPosts} POST)`);
  await waitStatus(page, 'running', 'run 1 runs');
  await waitFor(page, () => Number(document.querySelector('canvas[data-column=sigma_v]')?.dataset.points || 0) > 0, null, 'the sigma_v curve has points');
  const head1 = await text(page, '#run-progress-text');
  const sum1 = await text(page, '#summary');
  await waitFor(page, ([h, s]) => document.querySelector('#run-progress-text').textContent !== h && document.querySelector('#summary').textContent !== s &&
    document.querySelector('#run-status').textContent === 'running', [head1, sum1], 'the header and the summary move while the run trains');
  await waitFor(page, () => Number(document.querySelector('#raster').dataset.spikes || 0) > 0, null, 'the raster shows spikes');
  check(/^action: (up|down|left|right) at/.test('action: ' + await page.$eval('#raster', c => c.dataset.action) + ' at'), 'the raster labels the action');
  // Keyboard focus survives the runs list's refresh.
  await page.focus(`a[data-key="open-${run1}"]`);
  await page.waitForTimeout(2300);
  check(await page.evaluate(() => document.activeElement.dataset.key) === `open-${run1}`, 'focus stays on the runs list link across a refresh');
  await page.click(`a[data-key="open-${run1}"]`);
  await page.keyboard.press('Tab');
  check(await page.evaluate(() => document.activeElement === [...document.querySelectorAll('#run-view .toolbar button, #run-view .toolbar a')]
    .find(e => !e.disabled && !e.hidden)), 'after opening a run, the next Tab stop is its first action (Stop while it runs)');

  await waitStatus(page, 'succeeded', 'run 1 succeeds', 240000);
  await waitFor(page, () => !document.querySelector('#value-panel').hidden && /final/.test(document.querySelector('#value-info').textContent),
    null, 'the final value map is shown');
  check(await dataNum(page, '#value-map', 'cells') === 25, 'the value map has 5x5 cells');
  check(await dataNum(page, '#hist', 'count') > 0 && await dataNum(page, '#hist', 'yticks') >= 2, 'the decision-time histogram has counts and y ticks');
  check(/latest 0$/.test(await page.$eval('canvas[data-column=latency]', c => c.getAttribute('aria-label'))), 'the final latency is 0');

  // One decimation: the live curve is the curve a reload gets.
  const curveOf = () => page.$$eval('#curves canvas[data-column]', cs => Object.fromEntries(cs.map(c => [c.dataset.column, Number(c.dataset.points)])));
  await page.waitForTimeout(400);
  const live = await curveOf();
  const note = await text(page, '#curves-note');
  await page.reload();
  await waitFor(page, () => Number(document.querySelector('canvas[data-column=sigma_v]')?.dataset.points || 0) > 0, null, 'the reloaded curve is drawn');
  const reloaded = await curveOf();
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
  await page2.waitForFunction(() => document.querySelectorAll('#compare-legend li').length === 3, null, { timeout: 15000 });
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

  // ---------------------------------------------------------------- a ball run: kept views and replay
  const ball = await startRunFromUi(page, { scenario: 'ball', budget: 16, seed: 2,
    params: { 'training.episodes_per_batch': 8, 'training.validate_every': 1, 'training.validation_episodes': 4 } });
  await waitStatus(page, 'succeeded', 'the ball run succeeds', 120000);
  await page.reload();
  await waitFor(page, () => Number(document.querySelector('#raster').dataset.spikes || 0) > 0 && Number(document.querySelector('#hist').dataset.count || 0) > 0 &&
    !document.querySelector('#episode-panel').hidden && Number(document.querySelector('#episode-view').dataset.events || 0) > 0,
    null, 'reopened, the finished ball run keeps its raster, histogram and event frame');
  // The reopened view fills from the snapshot and then the stream: wait for it rather than read it once.
  await waitFor(page, () => Number(document.querySelector('canvas[data-column=validation_success_rate]')?.dataset.points || 0) === 2,
    null, 'validation success rate: the 2 measured points');
  await page.selectOption('figure[data-column=return] [data-control=x]', 'wall');
  check(await dataNum(page, 'canvas[data-column=return]', 'points') === 2, 'a ball run\'s return plots against wall time');
  check(await page.$eval('figure[data-column=eval_success_rate]', f => f.hidden), 'a never-measured metric (-1 throughout) has no panel');
  await page.click('#replay-link');
  await waitFor(page, () => Number(document.querySelector('#replay-scrub').max) > 5, null, 'the replay loads an episode');
  const i0 = await page.$eval('#replay-view', v => Number(v.dataset.index));
  await page.click('#replay-play');
  await page.waitForTimeout(700);
  await page.click('#replay-play');
  const i1 = await page.$eval('#replay-view', v => Number(v.dataset.index));
  check(i1 > i0, `play advances the frames (${i0} -> ${i1})`);
  const marks = await page.$eval('#replay-top', c => c.dataset.marks);
  const frameInfo = await text(page, '#replay-frame-info');
  const last = await page.$eval('#replay-scrub', s => Number(s.max));
  await page.$eval('#replay-scrub', (s, v) => { s.value = String(v); s.dispatchEvent(new Event('input')); }, last);
  const after = { marks: await page.$eval('#replay-top', c => c.dataset.marks), info: await text(page, '#replay-frame-info'),
    spikes: await dataNum(page, '#replay-raster', 'spikes'), decision: await page.$eval('#replay-view', v => Number(v.dataset.decision)) };
  check(after.marks !== marks && after.info !== frameInfo && after.spikes > 0 && after.decision > 0,
    `the scrubber moves the top view, the event frame and the raster (${JSON.stringify(after)})`);
  await page.screenshot({ path: join(OUT, 'replay.png'), fullPage: false });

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
  const draw = await page.evaluate(async () => {
    const { drawChart } = await import('./js/charts.js');
    const { PALETTE } = await import('./js/series.js');
    const c = document.createElement('canvas');
    c.style.cssText = 'width:640px;height:200px;position:absolute;left:0;top:0';
    document.body.append(c);
    let seed = 1;
    const rnd = () => (seed = (seed * 16807) % 2147483647) / 2147483647;
    const series = Array.from({ length: 50 }, (_, k) => {
      const xs = new Array(10000), ys = new Array(10000);
      let y = 0;
      for (let i = 0; i < 10000; ++i) { xs[i] = i; y += rnd() - 0.5; ys[i] = y; }
      return { label: `r${k}`, color: PALETTE[k % PALETTE.length], xs, ys };
    });
    const times = [];
    for (let t = 0; t < 5; ++t) {
      const t0 = performance.now();
      drawChart(c, series, { smooth: t % 2 ? 0.6 : 0, best: 'max' });
      times.push(performance.now() - t0);
    }
    const drawn = Number(c.dataset.drawn), points = Number(c.dataset.points);
    c.remove();
    times.sort((a, b) => a - b);
    return { median: times[2], min: times[0], max: times[4], drawn, points };
  });
  log(`drawing 50 runs x 10000 points (${draw.points} points, ${draw.drawn} vertices drawn): median ${draw.median.toFixed(1)} ms (min ${draw.min.toFixed(1)}, max ${draw.max.toFixed(1)}) over 5 draws`);
  check(draw.points === 500000 && draw.drawn < 50 * 4 * 640 * 2, 'the 500 000-point chart is drawn decimated');

  // ---------------------------------------------------------------- stop, resume (views kept), delete
  const run4 = await startRunFromUi(page, { scenario: 'gridworld', budget: 2000000, seed: 6, initFrom: run1 });
  await waitStatus(page, 'running', 'run 4 runs');
  await waitFor(page, () => Number(document.querySelector('#hist').dataset.count || 0) > 0, null, 'run 4 has a histogram');
  await page.click('#btn-stop');
  await waitStatus(page, 'stopped', 'Stop stops run 4');
  const histBefore = await dataNum(page, '#hist', 'count');
  await page.click('#btn-resume');
  await waitStatus(page, 'running', 'Resume restarts run 4');
  check(await dataNum(page, '#hist', 'count') >= histBefore, 'Resume keeps the histogram');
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
  await page.waitForTimeout(300);
  serverDown = false;
  check(await dataNum(page, 'canvas[data-column=sigma_v]', 'points') > 0, 'the curve is back after the restart');
  check(await dataNum(page, '#raster', 'spikes') > 0, 'the raster is back after the restart (kept with the run)');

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
