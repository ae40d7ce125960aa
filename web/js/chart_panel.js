// One learning-curve figure with its own controls: EMA smoothing (the raw
// curve stays as a faint envelope), log x / log y, x by unit or wall time,
// the best-so-far marker and a hover read-out of every run at that x.
// Used by the run view (one run) and the compare view (several).
import { el } from './dom.js';
import { drawChart, chartXAt, formatNumber } from './charts.js';
import { betterIs } from './series.js';

let nextId = 0;

export class ChartPanel {
  // column: the metric; unit: what x counts ("iteration", "episode").
  constructor(column, unit) {
    this.column = column;
    this.unit = unit;
    this.opts = { smooth: 0, logX: false, logY: false, xBy: 'unit' };
    this.hoverX = null;
    this.series = null;  // what drawChart is given, built from `input`
    this.refs = [];
    const id = `chart-${++nextId}`;
    this.value = el('span', { class: 'val' });
    this.canvas = el('canvas', { class: 'chart', role: 'img', 'data-column': column });
    this.readout = el('div', { class: 'readout', 'aria-live': 'off' });
    this.note = el('span', { class: 'muted small note' });
    const smooth = el('input', { type: 'range', min: 0, max: 0.99, step: 0.01, value: 0, id: `${id}-smooth`, 'data-control': 'smooth' });
    const smoothOut = el('output', { for: `${id}-smooth`, text: '0' });
    smooth.addEventListener('input', () => { this.opts.smooth = Number(smooth.value); smoothOut.textContent = smooth.value; this.draw(); });
    const box = (name, label) => {
      const input = el('input', { type: 'checkbox', id: `${id}-${name}`, 'data-control': name });
      input.addEventListener('change', () => { this.opts[name] = input.checked; this.draw(); });
      return el('label', { for: `${id}-${name}`, class: 'ctl' }, input, ` ${label}`);
    };
    const xBy = el('select', { id: `${id}-x`, 'data-control': 'x' },
      el('option', { value: 'unit', text: unit }), el('option', { value: 'wall', text: 'wall time (s)' }));
    xBy.addEventListener('change', () => { this.opts.xBy = xBy.value; this.draw(); });
    this.xBy = xBy;
    this.controls = el('div', { class: 'chart-controls' },
      el('label', { for: `${id}-smooth`, class: 'ctl' }, 'smooth ', smooth, ' ', smoothOut),
      box('logX', 'log x'), box('logY', 'log y'),
      el('label', { for: `${id}-x`, class: 'ctl' }, 'x ', xBy));
    this.fig = el('figure', { class: 'curve', 'data-column': column },
      el('figcaption', {}, el('span', { text: column }), this.value), this.canvas, this.controls, this.note, this.readout);
    this.canvas.addEventListener('mousemove', ev => {
      const r = this.canvas.getBoundingClientRect();
      this.hoverX = chartXAt(this.canvas, ev.clientX - r.left);
      this.draw();
    });
    this.canvas.addEventListener('mouseleave', () => { this.hoverX = null; this.draw(); });
  }

  // series: [{label, color, dash, rows}] with rows of the metric table.
  // `decimatedNote`: text saying how the stored curve was thinned.
  set(series, { refs = [], latest, note = '' } = {}) {
    this.input = series;
    // Wall time is offered when the rows carry it (wall_s: ball rows do, gridworld rows do not).
    const hasWall = series.some(s => s.rows.some(r => Number.isFinite(r.wall_s)));
    const wallOption = this.xBy.querySelector('option[value=wall]');
    wallOption.disabled = !hasWall;
    wallOption.textContent = hasWall ? 'wall time (s)' : 'wall time (not in these rows)';
    if (!hasWall && this.opts.xBy === 'wall') { this.opts.xBy = 'unit'; this.xBy.value = 'unit'; }
    this.refs = refs;
    this.latest = latest;
    this.noteText = note;
    this.draw();
  }

  draw() {
    const col = this.column;
    const wall = this.opts.xBy === 'wall';
    // The plotted arrays are rebuilt only when the data or the x axis
    // change: the same array lets drawChart reuse its drawing on hover.
    if (!this.series || this.seriesOf !== this.input || this.seriesX !== this.opts.xBy) {
      this.series = (this.input || []).map(s => ({
        label: s.label, color: s.color, dash: s.dash,
        xs: s.rows.map(r => (wall ? r.wall_s : r.unit)),
        ys: s.rows.map(r => s.value(r)),
      }));
      this.seriesOf = this.input;
      this.seriesX = this.opts.xBy;
    }
    const series = this.series;
    const t0 = performance.now();
    const out = drawChart(this.canvas, series, {
      smooth: this.opts.smooth, logX: this.opts.logX, logY: this.opts.logY, best: betterIs(col), refs: this.refs,
      xTitle: wall ? 'wall time (s)' : this.unit, hoverX: this.hoverX, empty: this.input && this.input.some(s => s.rows.length) ? 'not measured yet' : 'no data yet',
    });
    this.lastDrawMs = performance.now() - t0;
    const latest = this.latest;
    this.value.textContent = latest === undefined ? '' : formatNumber(latest);
    this.canvas.setAttribute('aria-label', `${col} against ${wall ? 'wall time' : this.unit}${latest !== undefined ? `; latest ${formatNumber(latest)}` : ''}`);
    const decimated = this.canvas.dataset.decimated === 'true';
    this.note.textContent = [this.noteText, decimated ? (this.canvas.dataset.mode === 'columns' ? 'drawn decimated (min–max of every run per pixel column)' : 'drawn decimated (min/max per pixel)') : ''].filter(Boolean).join('; ');
    this.readout.replaceChildren(...out.hover.map(h => el('div', {},
      el('span', { class: 'sw', style: `background:${h.color}` }),
      `${h.label}: ${formatNumber(h.y)}${h.smoothed !== undefined ? ` (smoothed ${formatNumber(h.smoothed)})` : ''} at ${formatNumber(h.x)}`)));
    this.canvas.dataset.hover = String(out.hover.length);
  }
}
