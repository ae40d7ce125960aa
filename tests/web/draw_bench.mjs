// Drawing time of the dashboard's line chart in a real Chromium: 50 runs x
// 10 000 points (issue 17's size) and smaller cases, through web/js/charts.js
// exactly as the page uses it. Serves web/ from a small local HTTP server
// (ES modules do not load from file://) and measures in the page.
//
//   tests/web/run_draw_bench.sh            # from the repository root
//   node draw_bench.mjs --web web [--chromium /usr/bin/chromium] [--repeats 15]
//
// Every figure is the median of `repeats` draws, each ending with a one-pixel
// getImageData, which makes Chromium rasterize what was recorded (canvas 2D
// defers the drawing; timing only the calls would miss it). Columns:
//   full     a chart drawn from new data (nothing cached)
//   smooth   the same with EMA 0.6 (faint raw envelope + smoothed line)
//   hover    the mouse moving over a drawn chart (the rule and the dots on
//            the kept drawing)
//   log y    log y toggled on and off on a drawn chart (a full redraw)
// Each case is drawn the dashboard's way (auto: 'columns' past 20 000
// vertices to stroke, else 'lines') and, as the baseline in the same run,
// forced to 'lines': stroked through every pixel column's first, lowest,
// highest and last point, as the dashboard drew before.
import { createServer } from 'node:http';
import { readFile } from 'node:fs/promises';
import { join, extname, resolve } from 'node:path';
import { chromium } from 'playwright-core';

const args = Object.fromEntries(process.argv.slice(2).reduce((acc, a, i, all) => {
  if (a.startsWith('--')) acc.push([a.slice(2), all[i + 1]]);
  return acc;
}, []));
const WEB = resolve(args.web || 'web');
const CHROMIUM = args.chromium || '/usr/bin/chromium';
const REPEATS = Number(args.repeats || 15);

const TYPES = { '.js': 'text/javascript', '.html': 'text/html', '.css': 'text/css', '.json': 'application/json' };
const http = createServer(async (req, res) => {
  const path = new URL(req.url, 'http://x').pathname;
  if (path === '/bench.html') {
    res.writeHead(200, { 'content-type': 'text/html' });
    return res.end('<!doctype html><meta charset="utf-8"><title>draw bench</title><body style="margin:0"></body>');
  }
  const file = join(WEB, path);
  if (!file.startsWith(WEB)) { res.writeHead(403); return res.end(); }
  try {
    const body = await readFile(file);
    res.writeHead(200, { 'content-type': TYPES[extname(file)] || 'application/octet-stream' });
    res.end(body);
  } catch { res.writeHead(404); res.end(); }
});
await new Promise(r => http.listen(0, '127.0.0.1', r));
const url = `http://127.0.0.1:${http.address().port}/bench.html`;

const browser = await chromium.launch({
  executablePath: CHROMIUM, headless: true,
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--no-first-run', '--disable-background-networking'],
});
let failed = false;
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
  await page.goto(url);
  const cases = [
    { runs: 50, points: 10000, width: 640, height: 200 },
    { runs: 50, points: 10000, width: 1200, height: 300 },
    { runs: 50, points: 1000, width: 640, height: 200 },
    { runs: 1, points: 1000, width: 640, height: 200 },
  ];
  // Each case in the dashboard's way ('auto') and, as the baseline in the
  // same run, stroked as lines through the per-column first/min/max/last
  // points (the drawing before issue 17's work; mode 'lines').
  const results = await page.evaluate(async ({ cases, repeats }) => {
    const { drawChart } = await import('./js/charts.js');
    const { PALETTE } = await import('./js/series.js');
    const median = a => { const b = a.slice().sort((x, y) => x - y); return b[Math.floor(b.length / 2)]; };
    const out = [];
    for (const { runs, points, width, height } of cases) for (const mode of ['auto', 'lines']) {
      const c = document.createElement('canvas');
      c.style.cssText = `width:${width}px;height:${height}px;position:absolute;left:0;top:0`;
      document.body.append(c);
      const flush = () => c.getContext('2d').getImageData(0, 0, 1, 1);
      let seed = 1;
      const rnd = () => (seed = (seed * 16807) % 2147483647) / 2147483647;
      const make = () => Array.from({ length: runs }, (_, k) => {
        const xs = new Array(points), ys = new Array(points);
        let y = 0;
        for (let i = 0; i < points; ++i) { xs[i] = i; y += rnd() - 0.5; ys[i] = y; }
        return { label: `r${k}`, color: PALETTE[k % PALETTE.length], dash: k < PALETTE.length ? [] : [6, 3], xs, ys };
      });
      // The data is made once, before the clock starts; a new series array
      // each time is new data to drawChart (nothing of its drawing is reused).
      // The baseline reuses nothing on hover either, as before.
      const data = make();
      const fresh = () => data.map(x => ({ ...x }));
      const time = (s, opts) => { const t0 = performance.now(); drawChart(c, s, { best: 'max', mode, cache: mode !== 'lines', ...opts }); flush(); return performance.now() - t0; };
      const full = [], smooth = [], hover = [], options = [];
      for (let k = 0; k < 2; ++k) time(fresh(), {});  // warm-up (JIT)
      for (let k = 0; k < repeats; ++k) full.push(time(fresh(), {}));
      for (let k = 0; k < repeats; ++k) smooth.push(time(fresh(), { smooth: 0.6 }));
      const s = fresh();
      time(s, {});
      for (let k = 0; k < repeats; ++k) hover.push(time(s, { hoverX: (points * (k + 1)) / (repeats + 1) }));
      for (let k = 0; k < repeats; ++k) options.push(time(s, { logY: k % 2 === 0 }));
      out.push({ runs, points, width, height, mode: mode === 'lines' ? 'baseline: lines' : `dashboard: ${c.dataset.mode}`, drawn: Number(c.dataset.drawn), cached: c.dataset.cached,
        full: median(full), smooth: median(smooth), hover: median(hover), options: median(options),
        fullMax: Math.max(...full), hoverMax: Math.max(...hover) });
      c.remove();
    }
    return out;
  }, { cases, repeats: REPEATS });
  const f = v => v.toFixed(1).padStart(7);
  console.log(`chromium ${browser.version()}, headless, software canvas; medians of ${REPEATS} draws (ms), each flushed with getImageData`);
  console.log('runs x points   canvas    drawn as              full   smooth    hover  log y on/off   (full max, hover max)');
  for (const r of results)
    console.log(`${String(r.runs).padStart(4)} x ${String(r.points).padEnd(6)} ${`${r.width}x${r.height}`.padEnd(9)} ${r.mode.padEnd(18)} ${f(r.full)}  ${f(r.smooth)}  ${f(r.hover)}  ${f(r.options)}       (${r.fullMax.toFixed(1)}, ${r.hoverMax.toFixed(1)})`);
} catch (e) {
  failed = true;
  console.error(e.stack || e.message);
} finally {
  await browser.close();
  http.close();
}
process.exit(failed ? 1 : 0);
