// Canvas drawing for the dashboard: line charts, the spike raster, the
// gridworld value map with probability arrows, histograms, event frames and
// episode paths. Every function takes a canvas and plain data and redraws it
// completely at the canvas' CSS size times the device pixel ratio.

const FONT = '11px system-ui, sans-serif';
const INK = '#222';
const GRID = '#e4e4e4';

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
  return { ctx, w, h };
}

// "Nice" tick values covering [lo, hi].
function ticks(lo, hi, count) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / Math.max(1, count);
  const mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 5, 10].map(m => m * mag).find(s => s >= raw) || 10 * mag;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return out;
}

export function formatNumber(v) {
  if (v === null || v === undefined || Number.isNaN(v)) return '–';
  if (typeof v !== 'number') return String(v);
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(2);
  if (Number.isInteger(v)) return String(v);
  return v.toPrecision(a >= 100 ? 5 : 3).replace(/\.?0+$/, '');
}

// An x-axis label centred on x, kept inside the canvas at the right edge.
function xLabel(ctx, text, x, y, right) {
  const half = ctx.measureText(text).width / 2;
  ctx.textAlign = 'center';
  ctx.fillText(text, Math.min(x, right - half), y);
}

function message(ctx, w, h, text) {
  ctx.fillStyle = '#888';
  ctx.textAlign = 'center';
  ctx.textBaseline = 'middle';
  ctx.fillText(text, w / 2, h / 2);
}

// A line chart of ys against xs (equal lengths; null/NaN ys are gaps).
export function drawLine(canvas, xs, ys, { color = '#1f6fb2' } = {}) {
  const { ctx, w, h } = prepare(canvas);
  const pts = [];
  for (let i = 0; i < xs.length; ++i) if (Number.isFinite(ys[i]) && Number.isFinite(xs[i])) pts.push([xs[i], ys[i]]);
  canvas.dataset.points = String(pts.length);
  if (!pts.length) return message(ctx, w, h, 'no data yet');
  let [x0, x1] = [pts[0][0], pts[pts.length - 1][0]];
  let y0 = Infinity, y1 = -Infinity;
  for (const [, y] of pts) { y0 = Math.min(y0, y); y1 = Math.max(y1, y); }
  if (x1 <= x0) x1 = x0 + 1;
  if (y1 <= y0) { const d = Math.abs(y0) * 0.1 || 1; y0 -= d; y1 += d; }
  const pad = (y1 - y0) * 0.05; y0 -= pad; y1 += pad;
  const L = 44, R = 8, T = 6, B = 18;
  const X = x => L + (x - x0) / (x1 - x0) * (w - L - R);
  const Y = y => T + (1 - (y - y0) / (y1 - y0)) * (h - T - B);
  ctx.strokeStyle = GRID; ctx.fillStyle = '#555'; ctx.lineWidth = 1;
  ctx.textAlign = 'right'; ctx.textBaseline = 'middle';
  for (const t of ticks(y0, y1, Math.max(2, Math.floor((h - T - B) / 28)))) {
    ctx.beginPath(); ctx.moveTo(L, Y(t)); ctx.lineTo(w - R, Y(t)); ctx.stroke();
    ctx.fillText(formatNumber(t), L - 4, Y(t));
  }
  ctx.textBaseline = 'top';
  for (const t of ticks(x0, x1, Math.max(2, Math.floor((w - L - R) / 70)))) xLabel(ctx, formatNumber(t), X(t), h - B + 4, w - R);
  ctx.strokeStyle = color; ctx.lineWidth = 1.5; ctx.beginPath();
  let gap = true;
  for (let i = 0; i < xs.length; ++i) {
    if (!Number.isFinite(ys[i])) { gap = true; continue; }
    if (gap) ctx.moveTo(X(xs[i]), Y(ys[i])); else ctx.lineTo(X(xs[i]), Y(ys[i]));
    gap = false;
  }
  ctx.stroke();
  if (pts.length === 1) { ctx.fillStyle = color; ctx.fillRect(X(pts[0][0]) - 2, Y(pts[0][1]) - 2, 4, 4); }
}

const LAYER_COLORS = { input: '#4a6fa5', hidden: '#8e5ab5', output: '#2e8b57', critic: '#d2691e' };

// Spike raster: one band per layer (first layer at the bottom), neurons on y,
// time in ms on x. In the output layer the first critic_neurons rows are the
// critic (orange), the rest the actor (green).
export function drawRaster(canvas, r) {
  const { ctx, w, h } = prepare(canvas);
  if (!r || !Array.isArray(r.spikes)) { canvas.dataset.spikes = '0'; return message(ctx, w, h, 'no raster yet'); }
  const layers = r.layers || [];
  const sizes = r.layer_sizes || layers.map(() => 1);
  const n = sizes.length;
  const L = 58, R = 8, T = 6, B = 18, gapPx = 6;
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
  const X = t => L + t / tMax * (w - L - R);
  ctx.textBaseline = 'middle'; ctx.textAlign = 'right';
  for (let i = 0; i < n; ++i) {
    ctx.fillStyle = '#f6f6f6';
    ctx.fillRect(L, bands[i].top, w - L - R, bands[i].height);
    ctx.fillStyle = '#444';
    ctx.fillText(`${layers[i] || 'layer ' + i}`, L - 4, bands[i].top + bands[i].height / 2 - 6);
    ctx.fillStyle = '#888';
    ctx.fillText(`${sizes[i]}`, L - 4, bands[i].top + bands[i].height / 2 + 7);
  }
  ctx.strokeStyle = GRID; ctx.fillStyle = '#555'; ctx.textAlign = 'center'; ctx.textBaseline = 'top';
  for (const t of ticks(0, tMax, Math.max(2, Math.floor((w - L - R) / 70)))) {
    ctx.beginPath(); ctx.moveTo(X(t), T); ctx.lineTo(X(t), h - B); ctx.stroke();
    ctx.fillText(`${formatNumber(t)}`, X(t), h - B + 4);
  }
  ctx.textAlign = 'right';
  ctx.fillText('ms', w - R, h - B + 4);
  const critic = r.critic_neurons || 0;
  let count = 0;
  for (const [layer, neuron, t] of r.spikes) {
    const band = bands[layer];
    if (!band) continue;
    const rowH = band.height / Math.max(1, sizes[layer]);
    const yy = band.top + band.height - (neuron + 1) * rowH;
    const name = layers[layer] || '';
    const last = layer === n - 1 && n > 1;
    ctx.fillStyle = last ? (neuron < critic ? LAYER_COLORS.critic : LAYER_COLORS.output)
                         : (LAYER_COLORS[name] || LAYER_COLORS.hidden);
    ctx.fillRect(X(t) - 1, yy, 2, Math.max(1.5, rowH - (rowH > 4 ? 1 : 0)));
    ++count;
  }
  canvas.dataset.spikes = String(count);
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

// Histogram of values, bins over [min, max].
export function drawHistogram(canvas, values, { bins = 30, color = '#6a5acd', unit = '' } = {}) {
  const { ctx, w, h } = prepare(canvas);
  const v = values.filter(Number.isFinite);
  canvas.dataset.count = String(v.length);
  if (!v.length) return message(ctx, w, h, 'no decisions yet');
  let lo = Math.min(...v), hi = Math.max(...v);
  if (hi <= lo) { lo -= 1; hi += 1; }
  const counts = new Array(bins).fill(0);
  for (const x of v) counts[Math.min(bins - 1, Math.floor((x - lo) / (hi - lo) * bins))]++;
  const top = Math.max(...counts);
  const L = 36, R = 8, T = 6, B = 18;
  const bw = (w - L - R) / bins;
  ctx.fillStyle = color;
  counts.forEach((c, i) => {
    const bh = c / top * (h - T - B);
    ctx.fillRect(L + i * bw + 0.5, h - B - bh, Math.max(1, bw - 1), bh);
  });
  ctx.fillStyle = '#555'; ctx.textAlign = 'center'; ctx.textBaseline = 'top';
  for (const t of ticks(lo, hi, Math.max(2, Math.floor((w - L - R) / 70))))
    xLabel(ctx, formatNumber(t) + unit, L + (t - lo) / (hi - lo) * (w - L - R), h - B + 4, w - R);
  ctx.textAlign = 'right'; ctx.textBaseline = 'middle';
  ctx.fillText(String(top), L - 4, T + 4);
  ctx.fillText('0', L - 4, h - B);
}

// The input layer's spikes of a sampled decision as an event frame: neuron i
// is pixel (i mod width, i div width) of channel i div (width*height)
// (ON green, OFF magenta when there are two channels).
export function drawEventFrame(canvas, r) {
  const { ctx, w, h } = prepare(canvas);
  const fw = r && r.frame && r.frame.width, fh = r && r.frame && r.frame.height;
  if (!fw || !fh) return message(ctx, w, h, 'no event frame');
  const scale = Math.max(1, Math.floor(Math.min(w / fw, h / fh)));
  const ox = Math.floor((w - fw * scale) / 2), oy = Math.floor((h - fh * scale) / 2);
  ctx.fillStyle = '#111'; ctx.fillRect(ox, oy, fw * scale, fh * scale);
  for (const [layer, neuron] of r.spikes) {
    if (layer !== 0) continue;
    const ch = Math.floor(neuron / (fw * fh)), px = neuron % (fw * fh);
    ctx.fillStyle = ch === 0 ? '#5f5' : '#f5f';
    ctx.fillRect(ox + (px % fw) * scale, oy + Math.floor(px / fw) * scale, scale, scale);
  }
}

// Top view (x, y) of the paths in an episode: every key of `paths` holds a
// list of points [x, y, ...].
export function drawPaths(canvas, paths) {
  const { ctx, w, h } = prepare(canvas);
  const names = Object.keys(paths);
  if (!names.length) return message(ctx, w, h, 'no paths');
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const n of names) for (const p of paths[n]) {
    x0 = Math.min(x0, p[0]); x1 = Math.max(x1, p[0]); y0 = Math.min(y0, p[1]); y1 = Math.max(y1, p[1]);
  }
  const span = Math.max(x1 - x0, y1 - y0, 1e-6) * 1.1;
  const s = Math.min(w, h - 14) / span;
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  const colors = ['#1f6fb2', '#d2691e', '#2e8b57', '#8e5ab5'];
  names.forEach((n, k) => {
    ctx.strokeStyle = colors[k % colors.length]; ctx.fillStyle = ctx.strokeStyle; ctx.lineWidth = 2;
    ctx.beginPath();
    paths[n].forEach((p, i) => {
      const X = w / 2 + (p[0] - cx) * s, Y = (h - 14) / 2 - (p[1] - cy) * s;
      if (i) ctx.lineTo(X, Y); else ctx.moveTo(X, Y);
    });
    ctx.stroke();
    ctx.textAlign = 'left'; ctx.textBaseline = 'bottom';
    ctx.fillText(n, 4 + k * 60, h);
  });
}
