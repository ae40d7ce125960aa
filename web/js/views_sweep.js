// Views of sweeps (the form, the list, a sweep's table and parallel
// coordinates) and the episode replay. They draw and report; the sweep view
// and the replay fetch their own records through the API module.
import * as api from './api.js';
import { $, el, setText } from './dom.js';
import { drawParallel, drawProjection, drawEventFrame, drawRaster, formatNumber } from './charts.js';
import { PALETTE } from './series.js';
import { leaves, getPath, parseField, sweepTable, sortRows, compareHash, formatValue } from './state.js';

// ------------------------------------------------------------------ sweep form

// The grid: one comma-separated list of values per numeric key parameter
// (its default pre-filled); fields left at one value are not varied.
export class SweepForm {
  constructor({ runForm, onSubmit }) {
    this.runForm = runForm;
    this.onSubmit = onSubmit;
    this.busy = false;
    $('#new-sweep').addEventListener('submit', ev => { ev.preventDefault(); this.submit(); });
  }

  setScenario(s) {
    this.scenario = s;
    const fields = [...document.querySelectorAll('#key-params [data-path]')].map(i => i.dataset.path)
      .filter(p => typeof getPath(s.default_config, p) === 'number');
    $('#sweep-grid').replaceChildren(...fields.map(path => {
      const id = `sweep-${path.replace(/\./g, '-')}`;
      return el('div', { class: 'field' }, el('label', { for: id }, el('code', { text: path })),
        el('input', { id, type: 'text', value: String(getPath(s.default_config, path)), 'data-grid': path, 'data-field': `grid.${path}` }));
    }));
  }

  body() {
    const base = this.runForm.body();
    if (base.error) return base;
    const parseList = (text, def, field, opts) => {
      const parts = text.split(',').map(x => x.trim()).filter(Boolean);
      if (!parts.length) return { error: `${field}: give at least one value`, field };
      const out = [];
      for (const p of parts) {
        const r = parseField(p, def, opts);
        if (r.error) return { error: `${field} ${r.error}`, field };
        out.push(r.value);
      }
      return { value: out };
    };
    const seeds = parseList($('#sweep-seeds').value, 1, 'seeds', { min: 0, integer: true });
    if (seeds.error) return seeds;
    const grid = {};
    for (const input of document.querySelectorAll('#sweep-grid [data-grid]')) {
      const path = input.dataset.grid;
      const r = parseList(input.value, getPath(this.scenario.default_config, path), `grid.${path}`, { integer: Number.isInteger(getPath(this.scenario.default_config, path)) ? true : false });
      if (r.error) return r;
      if (r.value.length > 1 || r.value[0] !== getPath(this.scenario.default_config, path)) grid[path] = r.value;
    }
    const body = { scenario: base.body.scenario, seeds: seeds.value, grid, budget: base.body.budget };
    if (base.body.config) body.config = base.body.config;
    return { body };
  }

  async submit() {
    if (this.busy) return;
    for (const e of document.querySelectorAll('#new-sweep [aria-invalid=true]')) e.removeAttribute('aria-invalid');
    setText($('#sweep-form-error'), '');
    const b = this.body();
    const mark = field => {
      const input = [...document.querySelectorAll('#new-sweep [data-field], #new-run [data-field]')]
        .find(e => field === e.dataset.field || (field || '').startsWith(`${e.dataset.field}.`));
      if (input) { input.setAttribute('aria-invalid', 'true'); input.focus(); }
    };
    if (b.error) { setText($('#sweep-form-error'), b.error); mark(b.field); return; }
    this.busy = true;
    const button = $('#sweep-start');
    button.disabled = true;
    try {
      await this.onSubmit(b.body);
    } catch (e) {
      setText($('#sweep-form-error'), api.describeError(e));
      if (e instanceof api.ApiError) mark(e.problem.field);
    } finally {
      this.busy = false;
      button.disabled = false;
    }
  }
}

export class SweepList {
  render(list) {
    const ul = $('#sweeps');
    if (!list) { ul.replaceChildren(el('li', { class: 'muted', text: 'sweeps unavailable' })); return; }
    const key = JSON.stringify(list.map(s => [s.id, s.status, (s.runs || []).length]));
    if (ul.dataset.key === key) return;
    ul.dataset.key = key;
    ul.replaceChildren(...(list.length ? list.map(s => el('li', { 'data-sweep': s.id },
      el('a', { href: `#/sweeps/${encodeURIComponent(s.id)}`, text: s.id }), ` ${s.scenario}, ${(s.runs || []).length} runs, ${s.status || ''}`))
      : [el('li', { class: 'muted', text: 'none yet' })]));
  }
}

// ------------------------------------------------------------------ sweep view

export class SweepView {
  constructor({ onDelete }) {
    this.sort = { column: null, desc: true };
    $('#sweep-metric').addEventListener('change', () => this.draw());
    $('#sweep-delete').addEventListener('click', async () => {
      try { await onDelete(this.id); } catch (e) { setText($('#sweep-error'), api.describeError(e)); }
    });
  }

  async open(id) {
    this.id = id;
    this.sweep = null;
    this.sort = { column: null, desc: true };
    setText($('#sweep-title'), `Sweep ${id}`);
    setText($('#sweep-error'), '');
    await this.refresh();
  }

  async refresh() {
    const id = this.id;
    try {
      const sw = await api.getSweep(id);
      if (id !== this.id) return;
      this.sweep = sw;
      this.draw();
    } catch (e) {
      setText($('#sweep-error'), api.describeError(e));
    }
  }

  draw() {
    const sw = this.sweep;
    if (!sw) return;
    const t = sweepTable(sw);
    const counts = {};
    for (const r of t.rows) counts[r.status] = (counts[r.status] || 0) + 1;
    setText($('#sweep-status'), `${sw.scenario}, ${t.rows.length} runs (${Object.entries(counts).map(([k, v]) => `${v} ${k}`).join(', ')}); status ${sw.status}`);
    const runs = (sw.runs || []).filter(Boolean);
    $('#sweep-compare').href = compareHash(runs);
    $('#sweep-csv').href = api.urls.bulkMetrics(runs, 'csv');
    $('#sweep-csv').download = `${sw.id}.metrics.csv`;
    const sel = $('#sweep-metric');
    const want = sel.value || t.metrics.find(m => /validation_score|success_rate|return|latency/.test(m)) || t.metrics[0] || '';
    if (sel.dataset.metrics !== t.metrics.join(',')) {
      sel.dataset.metrics = t.metrics.join(',');
      sel.replaceChildren(...t.metrics.map(m => el('option', { value: m, text: m })));
    }
    sel.value = want;
    const columns = ['run', 'status', ...t.fields, ...t.metrics];
    const sortCol = this.sort.column || want || t.fields[0];
    const rows = sortRows(t.rows, sortCol, this.sort.desc);
    $('#sweep-table thead').replaceChildren(el('tr', {}, ...columns.map(c => {
      const b = el('button', { type: 'button', text: c });
      b.addEventListener('click', () => {
        this.sort = { column: c, desc: this.sort.column === c ? !this.sort.desc : true };
        this.draw();
      });
      return el('th', { scope: 'col', 'data-col': c, 'aria-sort': c === sortCol ? (this.sort.desc ? 'descending' : 'ascending') : 'none' }, b);
    })));
    $('#sweep-table tbody').replaceChildren(...rows.map(r => el('tr', { 'data-run': r.run }, ...columns.map(c => {
      if (c === 'run') return el('td', {}, el('a', { href: `#/runs/${encodeURIComponent(r.run)}`, text: r.run }));
      if (c === 'status') return el('td', {}, el('span', { class: `badge ${r.status}`, text: r.status }));
      const v = r.values[c];
      return el('td', { text: typeof v === 'number' ? formatNumber(v) : formatValue(v) });
    }))));
    drawParallel($('#sweep-parallel'), t.rows.filter(r => r.values[want] !== undefined), t.fields, want);
  }

  redraw() { if (!$('#sweep-view').hidden) this.draw(); }
}

// ------------------------------------------------------------------ replay

// Plays a recorded episode: top and side views of UAV and ball, the event
// frame and the raster of the decision at the current time, a scrubber,
// play/pause and speed.
export class ReplayView {
  constructor() {
    this.timer = 0;
    this.playing = false;
    $('#replay-play').addEventListener('click', () => (this.playing ? this.pause() : this.play()));
    $('#replay-scrub').addEventListener('input', () => { this.pause(); this.seek(Number($('#replay-scrub').value)); });
    $('#replay-episode').addEventListener('change', () => this.load(Number($('#replay-episode').value)));
  }

  async open(id, n) {
    this.id = id;
    this.ep = null;
    $('#replay-back').href = `#/runs/${encodeURIComponent(id)}`;
    setText($('#replay-title'), `Episode replay · ${id}`);
    setText($('#replay-note'), 'loading…');
    try {
      const list = await api.listEpisodes(id);
      if (this.id !== id) return;
      if (!list.length) { setText($('#replay-note'), 'this run has recorded no episode yet (one is kept per validation)'); return; }
      $('#replay-episode').replaceChildren(...list.map(e => el('option', { value: e.n, text: `#${e.n}: after ${e.unit} episodes, ${e.success ? 'dodged' : 'hit'} (${formatNumber(e.bytes / 1024)} KiB)` })));
      const pick = n !== null && list.some(e => e.n === n) ? n : list[list.length - 1].n;
      $('#replay-episode').value = String(pick);
      await this.load(pick);
    } catch (e) {
      setText($('#replay-note'), api.describeError(e));
    }
  }

  async load(n) {
    const id = this.id;
    this.pause();
    const ep = await api.getEpisode(id, n);
    if (this.id !== id) return;
    this.ep = ep;
    const scrub = $('#replay-scrub');
    scrub.max = String(ep.t_ms.length - 1);
    scrub.value = '0';
    setText($('#replay-note'), `greedy validation episode (seed ${ep.seed}) after ${ep.unit} training episodes: ${ep.success ? 'dodged' : 'hit'}, return ${formatNumber(ep.return)}, ` +
      `${ep.decisions.length} decisions, ${ep.t_ms.length} samples every ${formatNumber(ep.sample_ms)} ms`);
    this.seek(0);
  }

  // The decision in force at sample i: the last one made at or before it.
  decisionAt(t) {
    const d = this.ep.decisions;
    let k = -1;
    for (let i = 0; i < d.length && d[i].t_ms <= t; ++i) k = i;
    return k;
  }

  seek(i) {
    const ep = this.ep;
    if (!ep) return;
    this.i = Math.max(0, Math.min(ep.t_ms.length - 1, i));
    $('#replay-scrub').value = String(this.i);
    const t = ep.t_ms[this.i];
    const uav = ep.uav.slice(0, this.i + 1), ball = ep.ball.slice(0, this.i + 1);
    const paths = [{ label: 'UAV', color: PALETTE[0], points: ep.uav, dash: [2, 3] }, { label: 'ball', color: PALETTE[1], points: ep.ball, dash: [2, 3] },
      { label: 'UAV', color: PALETTE[0], points: uav }, { label: 'ball', color: PALETTE[1], points: ball }];
    const marks = [{ color: PALETTE[0], p: ep.uav[this.i] }, { color: PALETTE[1], p: ep.ball[this.i] }];
    drawProjection($('#replay-top'), paths, { axes: [0, 1], names: ['x', 'y'], marks });
    drawProjection($('#replay-side'), paths, { axes: [0, 2], names: ['x', 'z'], marks });
    const k = this.decisionAt(t);
    const d = k >= 0 ? ep.decisions[k] : null;
    drawEventFrame($('#replay-frame'), d ? { frame: ep.frame, events: d.events } : null);
    // The raster of the latest decision that kept one (a bounded number do).
    let kr = k;
    while (kr >= 0 && !ep.decisions[kr].raster) --kr;
    const dr = kr >= 0 ? ep.decisions[kr] : null;
    drawRaster($('#replay-raster'), dr ? dr.raster : null);
    const name = a => (ep.actions ? ep.actions[a] : a);
    setText($('#replay-frame-info'), d ? `(the events that opened decision ${k + 1}'s window, ${d.events.length} events)` : '(before the first decision)');
    setText($('#replay-decision'), d ? `(decision ${k + 1} at ${formatNumber(d.t_ms)} ms: ${name(d.action)}, after ${formatNumber(d.decision_ms)} ms` +
      `${dr ? `; raster of decision ${kr + 1}${kr === k ? '' : ' (the latest kept)'}: ${name(dr.action)}` : ''})` : '');
    setText($('#replay-time'), `t = ${formatNumber(t)} ms of ${formatNumber(ep.t_ms[ep.t_ms.length - 1])} ms`);
    $('#replay-view').dataset.index = String(this.i);
    $('#replay-view').dataset.decision = String(k);
  }

  play() {
    if (!this.ep) return;
    this.playing = true;
    setText($('#replay-play'), 'Pause');
    if (this.i >= this.ep.t_ms.length - 1) this.seek(0);
    const tick = () => {
      if (!this.playing) return;
      if (this.i >= this.ep.t_ms.length - 1) { this.pause(); return; }
      this.seek(this.i + 1);
      const speed = Number($('#replay-speed').value) || 1;
      this.timer = setTimeout(tick, Math.max(10, this.ep.sample_ms / speed));
    };
    tick();
  }

  pause() {
    this.playing = false;
    clearTimeout(this.timer);
    setText($('#replay-play'), 'Play');
  }

  close() { this.pause(); }
  redraw() { if (this.ep && !$('#replay-view').hidden) this.seek(this.i); }
}
