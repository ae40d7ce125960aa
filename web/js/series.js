// Pure numeric helpers for the charts (no DOM): smoothing, best-so-far,
// decimation for drawing, ticks and the colour palette with its checks.

// Exponential moving average with weight `alpha` on the past (0 = raw),
// debiased at the start (as TensorBoard's smoothing); NaN gaps are skipped.
export function ema(ys, alpha) {
  if (!(alpha > 0)) return ys;
  const out = new Array(ys.length);
  let acc = 0, weight = 0;
  for (let i = 0; i < ys.length; ++i) {
    const y = ys[i];
    if (!Number.isFinite(y)) { out[i] = NaN; continue; }
    acc = acc * alpha + (1 - alpha) * y;
    weight = weight * alpha + (1 - alpha);
    out[i] = acc / weight;
  }
  return out;
}

// Index of the best value so far at the end ('max' or 'min'), or -1;
// only indices i with ok(i) count (a log axis leaves some values out).
export function bestIndex(ys, mode = 'max', ok = null) {
  let best = -1;
  for (let i = 0; i < ys.length; ++i) {
    if (!Number.isFinite(ys[i]) || (ok && !ok(i))) continue;
    if (best < 0 || (mode === 'min' ? ys[i] < ys[best] : ys[i] > ys[best])) best = i;
  }
  return best;
}

// Whether a metric is better large or small.
export function betterIs(column) {
  return /latency|loss|error|decision_ms|sigma|_ms$|steps|collisions/.test(column) ? 'min' : 'max';
}

// Indices to draw for points with pixel x positions `px` (non-decreasing):
// in each pixel column keep the first, the lowest, the highest and the last
// point, so the drawn polyline covers every point's value (no spike lost).
// Returns all indices when there are fewer points than about 4 per pixel.
export function decimate(px, ys, pixels) {
  const n = px.length;
  if (n <= 4 * pixels) return null;
  const keep = [];
  let i = 0;
  while (i < n) {
    const col = Math.floor(px[i]);
    let first = -1, lo = -1, hi = -1, last = -1, gap = -1;
    for (; i < n && Math.floor(px[i]) === col; ++i) {
      if (!Number.isFinite(ys[i])) { if (gap < 0) gap = i; continue; }
      if (first < 0) first = lo = hi = i;
      if (ys[i] < ys[lo]) lo = i;
      if (ys[i] > ys[hi]) hi = i;
      last = i;
    }
    if (first < 0) { keep.push(gap); continue; }
    const four = [first, lo, hi, last].sort((a, b) => a - b);
    for (let k = 0; k < 4; ++k) if (k === 0 || four[k] !== four[k - 1]) keep.push(four[k]);
  }
  return keep;
}

// The polyline through the points (xs[i], ys[i]), mapped to pixels by
// `map` (x = ax * X + bx with X = log10(x) when logX, else x; y alike; NaN,
// non-numbers and, on a log axis, values <= 0 break the line), as what it
// covers in each pixel column c = floor(x) of [0, cols): the lowest and
// highest pixel y it passes through there (lo[c] > hi[c] where it does not
// pass). A segment crossing columns adds its y at each column boundary, so
// consecutive columns join as the stroked line would, and every point's y
// lies inside its column's span: no spike is lost however many points share
// a column. `map.smooth` > 0 spans ema(ys, map.smooth) instead of ys,
// computed on the way. One pass over the points plus the columns, no
// allocation per point.
export const IDENTITY = { ax: 1, bx: 0, ay: 1, by: 0, logX: false, logY: false, smooth: 0 };
export function columnSpans(xs, ys, cols, map = IDENTITY, n = xs.length) {
  const { ax, bx, ay, by, logX, logY } = map;
  const alpha = map.smooth > 0 ? map.smooth : 0;
  let acc = 0, weight = 0;
  const lo = new Float64Array(cols).fill(Infinity);
  const hi = new Float64Array(cols).fill(-Infinity);
  let x0 = NaN, y0 = NaN;
  for (let i = 0; i < n; ++i) {
    let x = xs[i], y = ys[i];
    if (typeof x !== 'number' || typeof y !== 'number') { x0 = NaN; continue; }
    if (alpha > 0 && Number.isFinite(y)) {  // as ema(): debiased, gaps skipped
      acc = acc * alpha + (1 - alpha) * y;
      weight = weight * alpha + (1 - alpha);
      y = acc / weight;
    }
    if (logX) x = x > 0 ? Math.log10(x) : NaN;
    if (logY) y = y > 0 ? Math.log10(y) : NaN;
    x = ax * x + bx;
    y = ay * y + by;
    if (!Number.isFinite(x) || !Number.isFinite(y)) { x0 = NaN; continue; }
    const c1 = Math.floor(x);
    if (x0 === x0) {  // not NaN: a segment from the previous point
      const c0 = Math.floor(x0);
      if (c0 !== c1) {
        const slope = (y - y0) / (x - x0);
        const a = c0 < c1 ? c0 : c1, b = c0 < c1 ? c1 : c0;
        for (let c = a + 1; c <= b; ++c) {
          const yb = y0 + slope * (c - x0);
          if (c - 1 >= 0 && c - 1 < cols) { if (yb < lo[c - 1]) lo[c - 1] = yb; if (yb > hi[c - 1]) hi[c - 1] = yb; }
          if (c < cols) { if (yb < lo[c]) lo[c] = yb; if (yb > hi[c]) hi[c] = yb; }
        }
      }
    }
    if (c1 >= 0 && c1 < cols) { if (y < lo[c1]) lo[c1] = y; if (y > hi[c1]) hi[c1] = y; }
    x0 = x; y0 = y;
  }
  return { lo, hi };
}

// "Nice" tick values covering [lo, hi].
export function ticks(lo, hi, count) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / Math.max(1, count);
  const mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 5, 10].map(m => m * mag).find(s => s >= raw) || 10 * mag;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return out;
}

// Ticks of a log axis over [lo, hi] (both > 0): the powers of ten, with 2 and
// 5 between them when there are few decades.
export function logTicks(lo, hi) {
  const out = [];
  const a = Math.floor(Math.log10(lo)), b = Math.ceil(Math.log10(hi));
  const mult = b - a <= 2 ? [1, 2, 5] : [1];
  for (let e = a; e <= b; ++e) for (const m of mult) {
    const v = m * Math.pow(10, e);
    if (v >= lo * (1 - 1e-9) && v <= hi * (1 + 1e-9)) out.push(v);
  }
  return out.length ? out : [lo, hi];
}

// Run colours: Paul Tol's "bright" and "muted" schemes, picked for
// colour-vision deficiencies, each at least 3:1 against white (the dashed
// repeats start after these run out).
export const PALETTE = ['#0072b2', '#d55e00', '#117733', '#aa3377', '#332288', '#996600', '#008080', '#882255', '#555555', '#4b6a00'];
// Raster layers and output neurons.
export const LAYER_COLORS = { input: '#4d4d4d', hidden: '#aa3377', critic: '#0072b2', actor: '#d55e00' };

function channel(c) {
  const v = c / 255;
  return v <= 0.03928 ? v / 12.92 : Math.pow((v + 0.055) / 1.055, 2.4);
}
export function hexRgb(hex) {
  const h = hex.replace('#', '');
  return [0, 2, 4].map(i => parseInt(h.slice(i, i + 2), 16));
}
export function luminance(hex) {
  const [r, g, b] = hexRgb(hex).map(channel);
  return 0.2126 * r + 0.7152 * g + 0.0722 * b;
}
// WCAG contrast ratio of two colours.
export function contrast(a, b) {
  const la = luminance(a), lb = luminance(b);
  return (Math.max(la, lb) + 0.05) / (Math.min(la, lb) + 0.05);
}
// The colour as seen with deuteranopia (Machado et al. 2009, severity 1), sRGB 0-255.
export function deuteranopia(hex) {
  const lin = hexRgb(hex).map(channel);
  const M = [[0.367322, 0.860646, -0.227968], [0.280085, 0.672501, 0.047413], [-0.01182, 0.04294, 0.968881]];
  return M.map(row => {
    const v = Math.min(1, Math.max(0, row[0] * lin[0] + row[1] * lin[1] + row[2] * lin[2]));
    return Math.round(255 * (v <= 0.0031308 ? 12.92 * v : 1.055 * Math.pow(v, 1 / 2.4) - 0.055));
  });
}
// Euclidean distance of two colours' deuteranope views (0-441).
export function deuteranopeDistance(a, b) {
  const x = deuteranopia(a), y = deuteranopia(b);
  return Math.hypot(x[0] - y[0], x[1] - y[1], x[2] - y[2]);
}
