// Canvas drawing for the dashboard: line charts (several runs, smoothing,
// log axes, best-so-far, hover), the spike raster, the gridworld value map
// with probability arrows, histograms, event frames, flight paths and the
// parallel-coordinates plot. Every function takes a canvas and plain data
// and redraws it completely at the canvas' CSS size times the device pixel
// ratio; none keeps state between calls.
import { ema, bestIndex, decimate, columnSpans, ticks, logTicks, hexRgb, LAYER_COLORS } from './series.js';

const FONT = '11px system-ui, sans-serif';
const GRID = '#e4e4e4';
const AXIS_INK = '#444';

// Sizes the backing store to the element's CSS box; returns a context whose
// units are CSS pixels, plus the width and height.
function prepare(canvas) {
  const dpr = window.devicePixelRatio || 1;
  const w = Math.max(1, canvas.clientWidth);
  const h = Math.max(1, canvas.clientHeight);
  if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
    canvas.width = Math.round(w * dpr);
    canvas.height = Math.round(h * dpr);
  }
  const ctx = canvas.getContext('2d');
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, w, h);
  ctx.font = FONT;
  ctx.setLineDash([]);
  return { ctx, w, h };
}

export function formatNumber(v) {
  if (v === null || v === undefined || Number.isNaN(v)) return '–';
  if (typeof v !== 'number') return String(v);
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(2);
  if (Number.isInteger(v)) return String(v);
  return v.toPrecision(a >= 100 ? 5 : 3).replace(/\.?0+$/, '');
}

// A label centred on x, kept inside [left, right].
function xLabel(ctx, text, x, y, right, left = 0) {
  const half = ctx.measureText(text).width / 2;
  ctx.textAlign = 'center';
  ctx.fillText(text, Math.max(left + half, Math.min(x, right - half)), y);
}

function message(ctx, w, h, text) {
  ctx.fillStyle = '#595959';
  ctx.textAlign = 'center';
  ctx.textBaseline = 'middle';
  ctx.fillText(text, w / 2, h / 2);
}

// Lines of several runs on one chart.
//   series: [{label, color, dash, xs, ys}] (xs ascending; NaN ys are gaps)
//   opts: {smooth (EMA weight 0..0.99), logX, logY, best ('max'|'min'|null),
//          refs: [{label, y, color}], xTitle, hoverX (data x or null), empty,
//          mode: 'auto' | 'lines' | 'columns' (forces one way; for measuring),
//          cache: false redraws everything even for the same series}
// Returns {hover: [{label, color, x, y, smoothed}]} and leaves on the canvas
// the figures a test reads: data-points, data-drawn (vertices stroked or
// column spans filled), data-decimated, data-mode ('lines' or 'columns'),
// data-best, data-refs (the reference levels drawn), data-cached, data-ms.
//
// Drawing is bounded by the canvas, not the data: a series with more than
// about 4 points per pixel column is stroked through each column's first,
// lowest, highest and last point, and a chart that would still stroke more
// than STROKE_BUDGET vertices (many runs) is painted per pixel column
// instead: each run fills, in every column, the y range its line passes
// through there (columnSpans), written straight into the pixels. The drawing
// without the hover overlay is kept per canvas, so moving the mouse over a
// chart redraws only the overlay while `series` (the same array) and the
// options stay the same; pass a new array for new data.
export const STROKE_BUDGET = 20000;
const snapshots = new WeakMap();  // canvas -> {series, key, image, geometry, smoothed}

export function drawChart(canvas, series, opts = {}) {
  const t0 = performance.now();
  const { ctx, w, h } = prepare(canvas);
  const { smooth = 0, logX = false, logY = false, best = null, refs = [], xTitle = '', hoverX = null } = opts;
  const key = JSON.stringify([smooth, logX, logY, best, refs, xTitle, opts.empty || '', opts.mode || 'auto', canvas.width, canvas.height, w, h]);
  let snap = snapshots.get(canvas);
  if (opts.cache !== false && snap && snap.series === series && snap.key === key) {
    ctx.save(); ctx.setTransform(1, 0, 0, 1, 0, 0); ctx.drawImage(snap.image, 0, 0); ctx.restore();
    canvas.dataset.cached = 'true';
  } else {
    const geometry = paintChart(canvas, ctx, w, h, series, { smooth, logX, logY, best, refs, xTitle, empty: opts.empty, mode: opts.mode || 'auto' });
    let image = snap && snap.image;
    if (!image || image.width !== canvas.width || image.height !== canvas.height) image = newLayer(canvas.width, canvas.height);
    const ictx = image.getContext('2d');
    ictx.clearRect(0, 0, image.width, image.height);
    ictx.drawImage(canvas, 0, 0);
    snap = { series, key, image, geometry, smoothed: null };  // smoothed values: made on the first hover
    snapshots.set(canvas, snap);
    canvas.dataset.cached = 'false';
  }
  const hover = snap.geometry ? drawHover(ctx, snap, series, hoverX) : [];
  // The inverse map for the view's mouse handler.
  canvas.chartGeometry = snap.geometry && snap.geometry.inverse;
  canvas.dataset.ms = (performance.now() - t0).toFixed(2);
  return { hover };
}

function newLayer(width, height) {
  if (typeof OffscreenCanvas !== 'undefined') return new OffscreenCanvas(width, height);
  const c = document.createElement('canvas');
  c.width = width; c.height = height;
  return c;
}

// Everything but the hover overlay; returns the geometry (null when empty).
function paintChart(canvas, ctx, w, h, series, { smooth, logX, logY, best, refs, xTitle, empty, mode }) {
  const fx = logX ? Math.log10 : x => x;
  const fy = logY ? Math.log10 : y => y;
  const okX = x => Number.isFinite(x) && (!logX || x > 0);
  const okY = y => Number.isFinite(y) && (!logY || y > 0);
  // The extents of what is plotted (on transformed values), one plain loop.
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity, points = 0;
  for (const s of series) {
    const xs = s.xs, ys = s.ys;
    for (let i = 0; i < xs.length; ++i) {
      let X = xs[i], Y = ys[i];
      if (!Number.isFinite(X) || !Number.isFinite(Y)) continue;
      if (logX) { if (!(X > 0)) continue; X = Math.log10(X); }
      if (logY) { if (!(Y > 0)) continue; Y = Math.log10(Y); }
      ++points;
      if (X < x0) x0 = X; if (X > x1) x1 = X;
      if (Y < y0) y0 = Y; if (Y > y1) y1 = Y;
    }
  }
  canvas.dataset.points = String(points);
  if (!points) {
    canvas.dataset.drawn = '0';
    canvas.dataset.decimated = 'false';
    canvas.dataset.mode = 'lines';
    canvas.dataset.best = '[]';
    canvas.dataset.refs = '[]';
    message(ctx, w, h, empty || 'no data yet');
    return null;
  }
  for (const r of refs) if (okY(r.y)) { y0 = Math.min(y0, fy(r.y)); y1 = Math.max(y1, fy(r.y)); }
  if (x1 <= x0) x1 = x0 + 1;
  if (y1 <= y0) { const d = Math.abs(y0) * 0.1 || 1; y0 -= d; y1 += d; }
  const pad = (y1 - y0) * 0.05; y0 -= pad; y1 += pad;
  const L = 46, R = 10, T = 8, B = xTitle ? 30 : 18;
  const pw = w - L - R, ph = h - T - B;
  const PX = X => L + (X - x0) / (x1 - x0) * pw;  // on transformed values
  const PY = Y => T + (1 - (Y - y0) / (y1 - y0)) * ph;

  // Axes: grid, ticks (powers of ten on a log axis), the x title.
  ctx.strokeStyle = GRID; ctx.fillStyle = AXIS_INK; ctx.lineWidth = 1;
  ctx.textAlign = 'right'; ctx.textBaseline = 'middle';
  const yt = logY ? logTicks(10 ** y0, 10 ** y1).map(Math.log10) : ticks(y0, y1, Math.max(2, Math.floor(ph / 28)));
  for (const t of yt) {
    ctx.beginPath(); ctx.moveTo(L, PY(t)); ctx.lineTo(w - R, PY(t)); ctx.stroke();
    ctx.fillText(formatNumber(logY ? 10 ** t : t), L - 4, PY(t));
  }
  ctx.textBaseline = 'top';
  const xt = logX ? logTicks(10 ** x0, 10 ** x1).map(Math.log10) : ticks(x0, x1, Math.max(2, Math.floor(pw / 70)));
  for (const t of xt) {
    ctx.beginPath(); ctx.moveTo(PX(t), T); ctx.lineTo(PX(t), T + ph); ctx.stroke();
    xLabel(ctx, formatNumber(logX ? 10 ** t : t), PX(t), T + ph + 3, w - R, L);
  }
  if (xTitle) { ctx.fillStyle = '#595959'; xLabel(ctx, xTitle, L + pw / 2, h - 13, w, 0); }

  canvas.dataset.refs = JSON.stringify(refs.filter(r => okY(r.y)).map(r => ({ label: r.label, y: r.y })));
  for (const r of refs) {
    if (!okY(r.y)) continue;
    ctx.strokeStyle = r.color || '#555'; ctx.setLineDash([5, 4]); ctx.lineWidth = 1.2;
    ctx.beginPath(); ctx.moveTo(L, PY(fy(r.y))); ctx.lineTo(w - R, PY(fy(r.y))); ctx.stroke();
    ctx.setLineDash([]);
    ctx.fillStyle = r.color || '#555'; ctx.textAlign = 'left'; ctx.textBaseline = 'bottom';
    ctx.fillText(r.label, L + 3, PY(fy(r.y)) - 1);
  }

  const strokes = series.reduce((a, s) => a + Math.min(s.xs.length, 4 * pw) * (smooth > 0 ? 2 : 1), 0);
  const columns = mode === 'columns' || (mode !== 'lines' && strokes > STROKE_BUDGET);
  let drawn = 0, decimated = columns;

  if (columns) {
    // Per pixel column, straight into the pixels (device pixels).
    const W = canvas.width, H = canvas.height, dpr = W / w;
    const img = ctx.getImageData(0, 0, W, H);
    const area = { W, c0: Math.max(0, Math.floor(L * dpr)), c1: Math.min(W - 1, Math.ceil((L + pw) * dpr)),
      r0: Math.max(0, Math.floor(T * dpr)), r1: Math.min(H, Math.ceil((T + ph) * dpr)), dpr };
    // PX, PY as one affine map per axis, in device pixels.
    const map = { ax: pw / (x1 - x0) * dpr, bx: (L - x0 * pw / (x1 - x0)) * dpr,
      ay: -ph / (y1 - y0) * dpr, by: (T + ph + y0 * ph / (y1 - y0)) * dpr, logX, logY };
    series.forEach(s => {
      const rgb = hexRgb(s.color);
      const dashed = Boolean(s.dash && s.dash.length);
      if (smooth > 0) {
        drawn += fillSpans(img.data, area, columnSpans(s.xs, s.ys, W, map), rgb, 0.22, 0.5 * dpr, dashed);
        drawn += fillSpans(img.data, area, columnSpans(s.xs, s.ys, W, { ...map, smooth }), rgb, 1, 0.9 * dpr, dashed);
      } else {
        drawn += fillSpans(img.data, area, columnSpans(s.xs, s.ys, W, map), rgb, 1, 0.75 * dpr, dashed);
      }
    });
    ctx.putImageData(img, 0, 0);
  } else {
    // Projection into reused buffers (CSS pixels; NaN where not plotted).
    const maxN = Math.max(...series.map(s => s.xs.length));
    const px = new Float64Array(maxN), py = new Float64Array(maxN);
    const project = (xs, ys) => {
      for (let i = 0; i < xs.length; ++i) {
        px[i] = okX(xs[i]) ? PX(fx(xs[i])) : NaN;
        py[i] = okY(ys[i]) ? PY(fy(ys[i])) : NaN;
      }
      return xs.length;
    };
    // One polyline through the kept indices; NaN or off-axis values break it.
    const line = (n, idx) => {
      ctx.beginPath();
      let gap = true;
      const m = idx ? idx.length : n;
      for (let k = 0; k < m; ++k) {
        const i = idx ? idx[k] : k;
        if (!Number.isFinite(py[i]) || !Number.isFinite(px[i])) { gap = true; continue; }
        if (gap) ctx.moveTo(px[i], py[i]); else ctx.lineTo(px[i], py[i]);
        gap = false;
        ++drawn;
      }
      ctx.stroke();
    };
    const thin = n => decimate(px.subarray(0, n), py.subarray(0, n), pw);
    series.forEach((s, k) => {
      ctx.setLineDash(s.dash || []);
      ctx.strokeStyle = s.color;
      let n = project(s.xs, s.ys);
      let idx = thin(n);
      decimated ||= idx !== null;
      if (smooth > 0) {
        // The raw curve stays as a faint envelope under the smoothed one.
        ctx.globalAlpha = 0.22; ctx.lineWidth = 1;
        line(n, idx);
        ctx.globalAlpha = 1;
        n = project(s.xs, ema(s.ys, smooth));
        idx = thin(n);
        ctx.lineWidth = 1.8;
        line(n, idx);
      } else {
        ctx.lineWidth = 1.5;
        line(n, idx);
      }
      ctx.setLineDash([]);
    });
  }

  // A lone point, the best-so-far marker (on the raw values).
  const bests = [];
  for (const s of series) {
    const plotted = i => okX(s.xs[i]) && okY(s.ys[i]);
    let finite = 0, only = -1;
    for (let i = 0; i < s.xs.length && finite < 2; ++i) if (plotted(i)) { ++finite; only = i; }
    const b = best ? bestIndex(s.ys, best, logX || logY ? plotted : null) : -1;
    if (finite === 1) { ctx.fillStyle = s.color; ctx.fillRect(PX(fx(s.xs[only])) - 2, PY(fy(s.ys[only])) - 2, 4, 4); }
    if (b >= 0) {
      ctx.strokeStyle = s.color; ctx.fillStyle = '#fff'; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.arc(PX(fx(s.xs[b])), PY(fy(s.ys[b])), 4, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
      bests.push({ label: s.label, x: s.xs[b], y: s.ys[b] });
    }
  }
  canvas.dataset.drawn = String(drawn);
  canvas.dataset.decimated = String(decimated);
  canvas.dataset.mode = columns ? 'columns' : 'lines';
  canvas.dataset.best = JSON.stringify(bests);
  return { PX, PY, fx, fy, okX, okY, T, ph, smooth, inverse: { L, pw, x0, x1, logX } };
}

// Fills each column's span [lo - hw, hi + hw] of `area` with the colour at
// `alpha` over what is there (non-premultiplied RGBA); a dashed series
// skips 3 of every 9 CSS pixel columns. Returns the columns filled.
function fillSpans(data, { W, c0, c1, r0, r1, dpr }, { lo, hi }, [r, g, b], alpha, hw, dashed) {
  const px32 = new Uint32Array(data.buffer, data.byteOffset, data.length >> 2);
  const opaque = (0xff << 24 | b << 16 | g << 8 | r) >>> 0;  // little-endian RGBA
  let filled = 0;
  for (let c = c0; c <= c1; ++c) {
    if (!(lo[c] <= hi[c])) continue;
    if (dashed && Math.floor(c / dpr) % 9 >= 6) continue;
    const top = Math.max(r0, Math.floor(lo[c] - hw)), bottom = Math.min(r1, Math.ceil(hi[c] + hw));
    if (alpha >= 1) {
      for (let y = top; y < bottom; ++y) px32[y * W + c] = opaque;
    } else {
      for (let y = top; y < bottom; ++y) {
        const k = (y * W + c) * 4, a8 = data[k + 3];
        if (a8 === 255) {  // over an opaque pixel (the usual case: a line or the grid)
          data[k] += (r - data[k]) * alpha; data[k + 1] += (g - data[k + 1]) * alpha; data[k + 2] += (b - data[k + 2]) * alpha;
        } else if (a8 === 0) {
          data[k] = r; data[k + 1] = g; data[k + 2] = b; data[k + 3] = alpha * 255;
        } else {
          const da = a8 / 255, oa = alpha + da * (1 - alpha), wd = da * (1 - alpha) / oa, ws = alpha / oa;
          data[k] = r * ws + data[k] * wd; data[k + 1] = g * ws + data[k + 1] * wd; data[k + 2] = b * ws + data[k + 2] * wd;
          data[k + 3] = oa * 255;
        }
      }
    }
    ++filled;
  }
  return filled;
}

// Hover: a vertical rule and, per run, the value at the nearest x.
function drawHover(ctx, snap, series, hoverX) {
  const { PX, PY, fx, fy, okX, okY, T, ph } = snap.geometry;
  const hover = [];
  if (hoverX === null || !okX(hoverX)) return hover;
  const hx = PX(fx(hoverX));
  if (snap.geometry.smooth > 0 && !snap.smoothed) snap.smoothed = series.map(s => ema(s.ys, snap.geometry.smooth));
  ctx.strokeStyle = '#333'; ctx.lineWidth = 1; ctx.setLineDash([3, 3]);
  ctx.beginPath(); ctx.moveTo(hx, T); ctx.lineTo(hx, T + ph); ctx.stroke(); ctx.setLineDash([]);
  series.forEach((s, k) => {
    const i = nearest(s.xs, hoverX);
    if (i < 0) return;
    const ys = snap.smoothed ? snap.smoothed[k] : s.ys;
    hover.push({ label: s.label, color: s.color, x: s.xs[i], y: s.ys[i], smoothed: snap.smoothed ? ys[i] : undefined });
    if (okY(ys[i])) { ctx.fillStyle = s.color; ctx.beginPath(); ctx.arc(PX(fx(s.xs[i])), PY(fy(ys[i])), 3, 0, 2 * Math.PI); ctx.fill(); }
  });
  return hover;
}

// The data x under a mouse x (CSS pixels from the canvas' left), or null.
export function chartXAt(canvas, mx) {
  const g = canvas.chartGeometry;
  if (!g || mx < g.L || mx > g.L + g.pw) return null;
  const X = g.x0 + (mx - g.L) / g.pw * (g.x1 - g.x0);
  return g.logX ? 10 ** X : X;
}

// Index of the x closest to v in ascending xs, or -1.
function nearest(xs, v) {
  let lo = 0, hi = xs.length - 1;
  if (hi < 0) return -1;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (xs[mid] < v) lo = mid + 1; else hi = mid;
  }
  return lo > 0 && Math.abs(xs[lo - 1] - v) <= Math.abs(xs[lo] - v) ? lo - 1 : lo;
}

// Spike raster: one band per layer (first layer at the bottom), neurons on y
// (0 at the bottom of each band), time in ms on x. In the output layer the
// first critic_neurons rows are the critic, the rest the actor. Large layers
// (an event camera's thousands of inputs) get marks at least 2 px tall, so a
// sparse band still shows where it spiked. `actions` names the actor's
// neurons when known; the first actor spike is the decision.
export function drawRaster(canvas, r, { actions = null } = {}) {
  const { ctx, w, h } = prepare(canvas);
  if (!r || !Array.isArray(r.spikes)) { canvas.dataset.spikes = '0'; return message(ctx, w, h, 'no raster yet'); }
  const layers = r.layers || [];
  const sizes = r.layer_sizes || layers.map(() => 1);
  const n = sizes.length;
  const L = 78, R = 12, T = 8, B = 32, gapPx = 8;
  const plotH = h - T - B - gapPx * (n - 1);
  const weights = sizes.map(s => 1 + Math.log2(1 + s));
  const total = weights.reduce((a, b) => a + b, 0);
  const bands = [];
  let y = h - B;
  for (let i = 0; i < n; ++i) {
    const bh = plotH * weights[i] / total;
    bands.push({ top: y - bh, height: bh });
    y -= bh + gapPx;
  }
  let tMax = r.window_ms || 0;
  for (const s of r.spikes) tMax = Math.max(tMax, s[2]);
  if (!(tMax > 0)) tMax = 1;
  const pw = w - L - R;
  const X = t => L + t / tMax * pw;
  for (let i = 0; i < n; ++i) {
    const b = bands[i];
    ctx.fillStyle = '#fff';
    ctx.fillRect(L, b.top, pw, b.height);
    ctx.strokeStyle = '#ccc'; ctx.strokeRect(L + 0.5, b.top + 0.5, pw - 1, b.height - 1);
    ctx.fillStyle = '#222'; ctx.textAlign = 'right'; ctx.textBaseline = 'middle';
    ctx.fillText(`${layers[i] || 'layer ' + i}`, L - 22, b.top + b.height / 2);
    // Neuron axis: 0 at the bottom, the last index at the top.
    ctx.fillStyle = '#595959'; ctx.textAlign = 'right';
    ctx.textBaseline = 'bottom'; ctx.fillText('0', L - 3, b.top + b.height);
    ctx.textBaseline = 'top'; ctx.fillText(String(sizes[i] - 1), L - 3, b.top);
  }
  ctx.save();
  ctx.translate(10, T + (h - T - B) / 2); ctx.rotate(-Math.PI / 2);
  ctx.fillStyle = '#595959'; ctx.textAlign = 'center'; ctx.textBaseline = 'middle';
  ctx.fillText('neuron (per layer)', 0, 0);
  ctx.restore();
  ctx.strokeStyle = GRID; ctx.fillStyle = AXIS_INK; ctx.textBaseline = 'top';
  for (const t of ticks(0, tMax, Math.max(2, Math.floor(pw / 70)))) {
    ctx.beginPath(); ctx.moveTo(X(t), T); ctx.lineTo(X(t), h - B); ctx.stroke();
    xLabel(ctx, formatNumber(t), X(t), h - B + 3, w - 2, L);
  }
  ctx.fillStyle = '#595959';
  xLabel(ctx, 'time in the decision window (ms)', L + pw / 2, h - 14, w, 0);
  // The critic's output neurons: the first critic_neurons (gridworld), or
  // the one named "critic" in `outputs` (ball); the rest are the actor.
  const critic = r.critic_neurons || 0;
  const outNames = Array.isArray(r.outputs) ? r.outputs : null;
  const isCritic = neuron => (outNames ? outNames[neuron] === 'critic' : neuron < critic);
  const actorIndex = neuron => (outNames ? neuron : neuron - critic);
  if (outNames && !actions) actions = outNames;
  let count = 0, first = null;
  for (const [layer, neuron, t] of r.spikes) {
    const band = bands[layer];
    if (!band) continue;
    const rowH = band.height / Math.max(1, sizes[layer]);
    const mark = Math.max(2, rowH - (rowH > 4 ? 1 : 0));
    const yy = Math.min(band.top + band.height - mark, band.top + band.height - (neuron + 1) * rowH);
    const name = layers[layer] || '';
    const out = layer === n - 1 && n > 1;
    const isActor = out && !isCritic(neuron);
    ctx.fillStyle = out ? (isActor ? LAYER_COLORS.actor : LAYER_COLORS.critic) : (LAYER_COLORS[name] || LAYER_COLORS.hidden);
    ctx.fillRect(X(t) - 1, yy, 2.5, mark);
    if (isActor && (!first || t < first.t)) first = { t, neuron: actorIndex(neuron), y: yy + mark / 2 };
    ++count;
  }
  canvas.dataset.spikes = String(count);
  if (first) {
    const name = actions && actions[first.neuron] !== undefined ? actions[first.neuron] : `actor neuron ${first.neuron}`;
    ctx.strokeStyle = LAYER_COLORS.actor; ctx.lineWidth = 1.5;
    ctx.beginPath(); ctx.arc(X(first.t), first.y, 5, 0, 2 * Math.PI); ctx.stroke();
    ctx.fillStyle = '#222'; ctx.textBaseline = 'middle';
    const label = `action: ${name} at ${formatNumber(first.t)} ms`;
    const tw = ctx.measureText(label).width;
    ctx.textAlign = X(first.t) + 10 + tw > w - R ? 'right' : 'left';
    ctx.fillText(label, ctx.textAlign === 'right' ? X(first.t) - 9 : X(first.t) + 9, first.y);
    canvas.dataset.action = name;
  } else {
    canvas.dataset.action = '';
  }
}

// Viridis-like colour for v in [0, 1].
const STOPS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
function colormap(v) {
  const x = Math.min(1, Math.max(0, Number.isFinite(v) ? v : 0)) * (STOPS.length - 1);
  const i = Math.min(STOPS.length - 2, Math.floor(x));
  const f = x - i;
  const c = STOPS[i].map((a, k) => Math.round(a + (STOPS[i + 1][k] - a) * f));
  return { css: `rgb(${c[0]},${c[1]},${c[2]})`, light: 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2] > 150 };
}

// Direction on screen (x right, y down) of each named action.
const ACTION_DIR = { up: [0, -1], down: [0, 1], left: [-1, 0], right: [1, 0] };

function arrow(ctx, x, y, dx, dy, head) {
  const len = Math.hypot(dx, dy);
  if (len < 1) return;
  ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(x + dx, y + dy); ctx.stroke();
  const ux = dx / len, uy = dy / len, hh = Math.min(head, len * 0.6);
  ctx.beginPath();
  ctx.moveTo(x + dx, y + dy);
  ctx.lineTo(x + dx - ux * hh - uy * hh * 0.6, y + dy - uy * hh + ux * hh * 0.6);
  ctx.lineTo(x + dx - ux * hh + uy * hh * 0.6, y + dy - uy * hh - ux * hh * 0.6);
  ctx.closePath(); ctx.fill();
}

// Gridworld value map (paper Fig. 7): V(s) as colour and number, and from each
// cell's centre one arrow per action, its length proportional to pi(a|s).
export function drawValueMap(canvas, m, start) {
  const { ctx, w, h } = prepare(canvas);
  if (!m || !m.values) { canvas.dataset.cells = '0'; return message(ctx, w, h, 'no value map yet'); }
  const rows = m.rows, cols = m.cols;
  const cell = Math.floor(Math.min((w - 4) / cols, (h - 4) / rows));
  const ox = Math.floor((w - cell * cols) / 2), oy = Math.floor((h - cell * rows) / 2);
  const actions = m.actions || ['up', 'down', 'left', 'right'];
  const [dr, dc] = m.destination || [-1, -1];
  ctx.textAlign = 'center'; ctx.textBaseline = 'middle';
  for (let r = 0; r < rows; ++r) {
    for (let c = 0; c < cols; ++c) {
      const x = ox + c * cell, y = oy + r * cell, cx = x + cell / 2, cy = y + cell / 2;
      const v = m.values[r][c];
      const col = colormap(v);
      ctx.fillStyle = col.css; ctx.fillRect(x, y, cell, cell);
      ctx.strokeStyle = '#fff'; ctx.lineWidth = 1; ctx.strokeRect(x + 0.5, y + 0.5, cell - 1, cell - 1);
      const ink = col.light ? '#111' : '#fff';
      ctx.fillStyle = ink; ctx.strokeStyle = ink;
      if (r === dr && c === dc) {
        ctx.font = `bold ${Math.round(cell * 0.3)}px system-ui, sans-serif`;
        ctx.fillText('D', cx, cy);
        ctx.font = FONT;
        continue;
      }
      ctx.font = `${Math.max(9, Math.round(cell * 0.16))}px system-ui, sans-serif`;
      ctx.fillText(formatNumber(Math.round(v * 100) / 100), cx, y + cell * 0.14);
      ctx.font = FONT;
      if (start && r === start[0] && c === start[1]) ctx.fillText('S', x + cell * 0.12, y + cell * 0.86);
      const p = (m.policy && m.policy[r] && m.policy[r][c]) || [];
      ctx.lineWidth = 2;
      actions.forEach((a, k) => {
        const d = ACTION_DIR[a];
        if (!d || !(p[k] > 0.01)) return;
        const len = p[k] * cell * 0.42;
        arrow(ctx, cx, cy + cell * 0.06, d[0] * len, d[1] * len, cell * 0.12);
      });
    }
  }
  canvas.dataset.cells = String(rows * cols);
}

// Histogram of values, bins over [min, max], with count ticks on y.
export function drawHistogram(canvas, values, { bins = 30, color = '#332288', xTitle = '', empty = 'no decisions yet' } = {}) {
  const { ctx, w, h } = prepare(canvas);
  const v = values.filter(Number.isFinite);
  canvas.dataset.count = String(v.length);
  if (!v.length) return message(ctx, w, h, empty);
  let lo = Infinity, hi = -Infinity;
  for (const x of v) { if (x < lo) lo = x; if (x > hi) hi = x; }
  if (hi <= lo) { lo -= 1; hi += 1; }
  const counts = new Array(bins).fill(0);
  for (const x of v) counts[Math.min(bins - 1, Math.floor((x - lo) / (hi - lo) * bins))]++;
  const top = Math.max(...counts);
  const L = 46, R = 10, T = 8, B = 30;
  const pw = w - L - R, ph = h - T - B;
  const bw = pw / bins;
  const yt = ticks(0, top, Math.max(2, Math.floor(ph / 26))).filter(t => Number.isInteger(t));
  ctx.strokeStyle = GRID; ctx.fillStyle = AXIS_INK; ctx.textAlign = 'right'; ctx.textBaseline = 'middle';
  for (const t of yt) {
    const yy = T + ph - t / top * ph;
    ctx.beginPath(); ctx.moveTo(L, yy); ctx.lineTo(w - R, yy); ctx.stroke();
    ctx.fillText(String(t), L - 4, yy);
  }
  ctx.save();
  ctx.translate(9, T + ph / 2); ctx.rotate(-Math.PI / 2);
  ctx.fillStyle = '#595959'; ctx.textAlign = 'center'; ctx.fillText('count', 0, 0);
  ctx.restore();
  ctx.fillStyle = color;
  counts.forEach((c, i) => {
    const bh = c / top * ph;
    ctx.fillRect(L + i * bw + 0.5, T + ph - bh, Math.max(1, bw - 1), bh);
  });
  ctx.fillStyle = AXIS_INK; ctx.textBaseline = 'top';
  for (const t of ticks(lo, hi, Math.max(2, Math.floor(pw / 70))))
    xLabel(ctx, formatNumber(t), L + (t - lo) / (hi - lo) * pw, T + ph + 3, w - R, L);
  if (xTitle) { ctx.fillStyle = '#595959'; xLabel(ctx, xTitle, L + pw / 2, h - 13, w, 0); }
  canvas.dataset.yticks = String(yt.length);
}

// Event-camera polarity colours (ON, OFF) on the dark frame.
export const POLARITY = { on: '#ffffff', off: '#ff8c1a' };

// The input layer's spikes of a sampled decision as an event frame: neuron i
// is pixel (i mod width, i div width) of channel i div (width*height)
// (channel 0 ON, channel 1 OFF); other inputs (a bias) are not pixels.
export function drawEventFrame(canvas, r) {
  const { ctx, w, h } = prepare(canvas);
  const fw = r && r.frame && r.frame.width, fh = r && r.frame && r.frame.height;
  if (!fw || !fh) { canvas.dataset.events = '0'; return message(ctx, w, h, 'no event frame'); }
  const scale = Math.min(w / fw, h / fh);
  const ox = (w - fw * scale) / 2, oy = (h - fh * scale) / 2;
  ctx.fillStyle = '#111'; ctx.fillRect(ox, oy, fw * scale, fh * scale);
  let n = 0;
  const dot = (px, on) => {
    ctx.fillStyle = on ? POLARITY.on : POLARITY.off;
    ctx.fillRect(ox + (px % fw) * scale, oy + Math.floor(px / fw) * scale, Math.ceil(scale), Math.ceil(scale));
    ++n;
  };
  if (Array.isArray(r.events)) {
    // Recorded events: pixel + 1 for ON, -(pixel + 1) for OFF.
    for (const e of r.events) dot(Math.abs(e) - 1, e > 0);
  } else {
    for (const [layer, neuron] of r.spikes || []) {
      if (layer !== 0 || neuron >= 2 * fw * fh) continue;
      dot(neuron % (fw * fh), Math.floor(neuron / (fw * fh)) === 0);
    }
  }
  canvas.dataset.events = String(n);
}

// Two orthogonal projections of 3D paths: `axes` [a, b] picks the coordinates
// (0 x, 1 y, 2 z) drawn right and up. paths: [{label, color, points: [[x,y,z],...]}];
// marks: [{label, color, p: [x,y,z]}] (current positions); rects: [{color,
// a: [lo, hi], b: [lo, hi]}] (a window in this projection).
export function drawProjection(canvas, paths, { axes = [0, 1], names = ['x', 'y'], marks = [], rects = [] } = {}) {
  const { ctx, w, h } = prepare(canvas);
  const [ia, ib] = axes;
  let a0 = Infinity, a1 = -Infinity, b0 = Infinity, b1 = -Infinity;
  const grow = (a, b) => { a0 = Math.min(a0, a); a1 = Math.max(a1, a); b0 = Math.min(b0, b); b1 = Math.max(b1, b); };
  for (const p of paths) for (const q of p.points) grow(q[ia], q[ib]);
  for (const r of rects) { grow(r.a[0], r.b[0]); grow(r.a[1], r.b[1]); }
  if (!Number.isFinite(a0)) { canvas.dataset.paths = '0'; return message(ctx, w, h, 'no path'); }
  const L = 34, R = 8, T = 8, B = 26;
  const span = Math.max(a1 - a0, b1 - b0, 0.5) * 1.1;
  const s = Math.min((w - L - R) / span, (h - T - B) / span);
  const ca = (a0 + a1) / 2, cb = (b0 + b1) / 2;
  const PX = a => L + (w - L - R) / 2 + (a - ca) * s;
  const PY = b => T + (h - T - B) / 2 - (b - cb) * s;
  ctx.strokeStyle = GRID; ctx.fillStyle = AXIS_INK; ctx.lineWidth = 1;
  const lo = ca - (w - L - R) / 2 / s, hi = ca + (w - L - R) / 2 / s;
  ctx.textBaseline = 'top';
  for (const t of ticks(lo, hi, Math.max(2, Math.floor((w - L - R) / 60)))) {
    ctx.beginPath(); ctx.moveTo(PX(t), T); ctx.lineTo(PX(t), h - B); ctx.stroke();
    xLabel(ctx, formatNumber(t), PX(t), h - B + 2, w - R, L);
  }
  const blo = cb - (h - T - B) / 2 / s, bhi = cb + (h - T - B) / 2 / s;
  ctx.textAlign = 'right'; ctx.textBaseline = 'middle';
  for (const t of ticks(blo, bhi, Math.max(2, Math.floor((h - T - B) / 30)))) {
    ctx.beginPath(); ctx.moveTo(L, PY(t)); ctx.lineTo(w - R, PY(t)); ctx.stroke();
    ctx.fillText(formatNumber(t), L - 3, PY(t));
  }
  ctx.fillStyle = '#595959';
  xLabel(ctx, `${names[0]} (m) →   ↑ ${names[1]} (m)`, L + (w - L - R) / 2, h - 12, w, 0);
  for (const r of rects) {
    ctx.strokeStyle = r.color; ctx.lineWidth = 2;
    ctx.strokeRect(PX(r.a[0]), PY(r.b[1]), (r.a[1] - r.a[0]) * s, (r.b[1] - r.b[0]) * s);
  }
  for (const p of paths) {
    ctx.strokeStyle = p.color; ctx.lineWidth = 2; ctx.setLineDash(p.dash || []);
    ctx.beginPath();
    p.points.forEach((q, i) => (i ? ctx.lineTo(PX(q[ia]), PY(q[ib])) : ctx.moveTo(PX(q[ia]), PY(q[ib]))));
    ctx.stroke();
    ctx.setLineDash([]);
  }
  for (const m of marks) {
    ctx.fillStyle = m.color; ctx.beginPath(); ctx.arc(PX(m.p[ia]), PY(m.p[ib]), 5, 0, 2 * Math.PI); ctx.fill();
  }
  canvas.dataset.paths = String(paths.length);
  canvas.dataset.marks = JSON.stringify(marks.map(m => [Math.round(PX(m.p[ia])), Math.round(PY(m.p[ib]))]));
}

// A camera image (PNG, base64) with the detected window's corners [[u,v]x4]
// outlined; draws asynchronously once the image decodes.
export function drawCamera(canvas, camera, detected) {
  const { ctx, w, h } = prepare(canvas);
  if (!camera || !camera.png_base64) { canvas.dataset.image = '0'; return message(ctx, w, h, 'no camera image yet'); }
  const img = new Image();
  img.onload = () => {
    const p = prepare(canvas);
    const scale = Math.min(p.w / camera.width, p.h / camera.height);
    const ox = (p.w - camera.width * scale) / 2, oy = (p.h - camera.height * scale) / 2;
    p.ctx.imageSmoothingEnabled = false;
    p.ctx.drawImage(img, ox, oy, camera.width * scale, camera.height * scale);
    if (Array.isArray(detected) && detected.length >= 3) {
      p.ctx.strokeStyle = '#d55e00'; p.ctx.lineWidth = 2.5;
      p.ctx.beginPath();
      detected.forEach(([u, v], i) => (i ? p.ctx.lineTo(ox + u * scale, oy + v * scale) : p.ctx.moveTo(ox + u * scale, oy + v * scale)));
      p.ctx.closePath(); p.ctx.stroke();
    }
    canvas.dataset.image = '1';
  };
  img.src = `data:image/png;base64,${camera.png_base64}`;
}

// Parallel coordinates: one vertical axis per field (numbers scaled to their
// range, strings spread evenly), one line per row, coloured by `metric`
// (dark = low, orange = high). rows: [{values: {field: v}}].
export function drawParallel(canvas, rows, fields, metric) {
  const { ctx, w, h } = prepare(canvas);
  const axes = [...fields, metric].filter(Boolean);
  if (!rows.length || axes.length < 2) { canvas.dataset.lines = '0'; return message(ctx, w, h, 'no finished runs yet'); }
  const L = 30, R = 30, T = 22, B = 26;
  const scales = axes.map(f => {
    const vs = rows.map(r => r.values[f]).filter(v => v !== undefined && v !== null);
    if (vs.every(v => typeof v === 'number')) {
      let lo = Math.min(...vs), hi = Math.max(...vs);
      if (!(hi > lo)) { lo -= 1; hi += 1; }
      return { f, map: v => (v - lo) / (hi - lo), lo, hi };
    }
    const cats = [...new Set(vs.map(String))].sort();
    return { f, map: v => (cats.length > 1 ? cats.indexOf(String(v)) / (cats.length - 1) : 0.5), cats };
  });
  const AX = i => L + i * (w - L - R) / (axes.length - 1);
  const AY = u => T + (1 - u) * (h - T - B);
  const m = scales[scales.length - 1];
  let lines = 0;
  for (const r of rows) {
    const mv = r.values[metric];
    const u = typeof mv === 'number' && m.lo !== undefined ? m.map(mv) : 0.5;
    ctx.strokeStyle = `rgb(${Math.round(51 + u * (213 - 51))},${Math.round(34 + u * (94 - 34))},${Math.round(136 - u * 136)})`;
    ctx.lineWidth = 2; ctx.beginPath();
    let started = false;
    scales.forEach((s, i) => {
      const v = r.values[s.f];
      if (v === undefined || v === null) { started = false; return; }
      const x = AX(i), y = AY(s.map(v));
      if (started) ctx.lineTo(x, y); else ctx.moveTo(x, y);
      started = true;
    });
    ctx.stroke();
    ++lines;
  }
  ctx.strokeStyle = '#333'; ctx.lineWidth = 1; ctx.fillStyle = '#222';
  scales.forEach((s, i) => {
    const x = AX(i);
    ctx.beginPath(); ctx.moveTo(x, T); ctx.lineTo(x, h - B); ctx.stroke();
    ctx.textBaseline = 'bottom'; xLabel(ctx, s.f, x, T - 4, w, 0);
    ctx.textBaseline = 'top';
    const hiTxt = s.cats ? s.cats[s.cats.length - 1] : formatNumber(s.hi);
    const loTxt = s.cats ? s.cats[0] : formatNumber(s.lo);
    xLabel(ctx, loTxt, x, h - B + 3, w, 0);
    ctx.textBaseline = 'top'; ctx.fillStyle = '#595959';
    ctx.fillText(hiTxt, Math.min(x + 3, w - ctx.measureText(hiTxt).width), T);
    ctx.fillStyle = '#222';
  });
  canvas.dataset.lines = String(lines);
}
