// The spikefly dashboard. Talks only to the public REST API (/api/v1) and a
// run's WebSocket stream; no build step, no external code.
import { drawLine, drawRaster, drawValueMap, drawHistogram, drawEventFrame, drawPaths, formatNumber } from './charts.js';

const API = 'api/v1';
const ACTIVE = new Set(['queued', 'running', 'stopping']);
const RESUMABLE = new Set(['stopped', 'interrupted', 'failed']);
// Counters and clocks, not curves.
const NOT_CURVES = new Set(['unit', 'iteration', 'batch', 'episodes', 'episode', 'wall_s']);
// Curves shown first, in this order, when a scenario's rows carry them.
const PREFERRED = ['return', 'mean_return', 'success_rate', 'eval_success_rate', 'latency', 'sigma_v',
  'mean_decision_ms', 'eval_mean_decision_ms', 'optimal_mass', 'optimal_states'];
// Parameters offered in the form when the scenario's default config has them.
const KEY_PARAMS = ['method', 'gamma', 'alpha', 'beta', 'tau0_ms', 'window_ms', 'tau_v_ms', 'sweep', 'raster_every',
  'episodes_per_batch', 'batch_episodes', 'n_hidden', 'hidden', 'learning_rate', 'actor_rate', 'critic_rate'];
const MAX_KEY_PARAMS = 10;
const MAX_DECISIONS = 5000;

const $ = sel => document.querySelector(sel);
const el = (tag, attrs = {}, ...children) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else if (k.startsWith('data-')) e.setAttribute(k, v);
    else e[k] = v;
  }
  e.append(...children);
  return e;
};

// ---------------------------------------------------------------- REST

class ApiError extends Error {
  constructor(status, problem) {
    super(problem && problem.detail ? problem.detail : `HTTP ${status}`);
    this.status = status;
    this.problem = problem || {};
  }
}

function token() { return localStorage.getItem('spikefly.token') || ''; }

async function api(method, path, body) {
  const headers = {};
  if (body !== undefined) headers['Content-Type'] = 'application/json';
  if (method !== 'GET' && token()) headers.Authorization = `Bearer ${token()}`;
  const res = await fetch(`${API}/${path}`, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  if (res.status === 204) return null;
  const text = await res.text();
  let json = null;
  try { json = text ? JSON.parse(text) : null; } catch { json = null; }
  if (!res.ok) throw new ApiError(res.status, json);
  return json;
}

function describeError(e) {
  if (e instanceof ApiError) {
    const p = e.problem;
    return `${e.status} ${p.code || ''}${p.field ? ` (${p.field})` : ''}: ${p.detail || e.message}`;
  }
  return `server unreachable (${e.message})`;
}

// ---------------------------------------------------------------- connection state

let serverUp = null;
function setServerUp(up) {
  if (up === serverUp) return;
  serverUp = up;
  const c = $('#connection');
  c.textContent = up ? 'server connected' : 'server unreachable — retrying';
  c.className = `conn ${up ? 'ok' : 'bad'}`;
}

// ---------------------------------------------------------------- runs list

let runs = [];
let scenarios = [];

function progressText(r) {
  const p = r.progress || {};
  return `${p.units_done ?? 0}/${p.units_total ?? 0}`;
}

function renderRuns() {
  const body = $('#runs tbody');
  const current = view && view.id;
  body.replaceChildren(...runs.map(r => {
    const frac = (r.progress && r.progress.fraction) || 0;
    const tr = el('tr', { class: r.id === current ? 'current' : '', 'data-run': r.id },
      el('td', {}, el('a', { href: `#/runs/${encodeURIComponent(r.id)}`, text: r.id, title: `open run ${r.id}` })),
      el('td', { text: r.scenario }),
      el('td', {}, el('span', { class: `badge ${r.status}`, text: r.status })),
      el('td', {}, el('progress', { max: 1, value: frac, ariaLabel: `progress of ${r.id}` }), ' ',
        el('span', { class: 'muted small', text: progressText(r) })));
    return tr;
  }));
  $('#runs-empty').hidden = runs.length > 0;
  renderInitWeights();
}

async function refreshRuns() {
  try {
    runs = await api('GET', 'runs');
    runs.sort((a, b) => (a.created_at < b.created_at ? 1 : -1));
    setServerUp(true);
    renderRuns();
  } catch (e) {
    if (!(e instanceof ApiError)) setServerUp(false);
  }
}

// ---------------------------------------------------------------- new-run form

let formDefaults = null;  // default_config of the selected scenario
let formConfig = null;    // the edited copy

function leaves(obj, prefix = '') {
  const out = [];
  for (const [k, v] of Object.entries(obj || {})) {
    const path = prefix ? `${prefix}.${k}` : k;
    if (v && typeof v === 'object' && !Array.isArray(v)) out.push(...leaves(v, path));
    else out.push([path, k, v]);
  }
  return out;
}

function getPath(obj, path) { return path.split('.').reduce((o, k) => (o == null ? undefined : o[k]), obj); }
function setPath(obj, path, value) {
  const keys = path.split('.');
  let o = obj;
  for (const k of keys.slice(0, -1)) o = o[k] ??= {};
  o[keys[keys.length - 1]] = value;
}

// The parts of `edited` that differ from `defaults` (the request carries overrides only).
function diff(edited, defaults) {
  const out = {};
  for (const [k, v] of Object.entries(edited || {})) {
    const d = defaults ? defaults[k] : undefined;
    if (v && typeof v === 'object' && !Array.isArray(v) && d && typeof d === 'object' && !Array.isArray(d)) {
      const sub = diff(v, d);
      if (Object.keys(sub).length) out[k] = sub;
    } else if (JSON.stringify(v) !== JSON.stringify(d)) {
      out[k] = v;
    }
  }
  return out;
}

function renderScenarioForm() {
  const s = scenarios.find(x => x.name === $('#scenario').value) || scenarios[0];
  if (!s) return;
  $('#scenario-desc').textContent = s.description || '';
  formDefaults = s.default_config || {};
  formConfig = structuredClone(formDefaults);
  $('#config-json').value = JSON.stringify(formConfig, null, 2);

  const budget = $('#budget-fields');
  budget.replaceChildren(...Object.entries(s.default_budget || {}).map(([k, v]) => {
    const id = `budget-${k}`;
    return el('div', { class: 'field' }, el('label', { htmlFor: id, text: `Budget: ${k}` }),
      el('input', { id, type: 'number', min: 0, step: 1, value: v, 'data-field': `budget.${k}`, 'data-budget': k }));
  }));

  const fs = $('#key-params');
  const legend = fs.querySelector('legend');
  const picked = [];
  for (const name of KEY_PARAMS) {
    for (const [path, key, v] of leaves(formDefaults))
      if (key === name && ['number', 'string', 'boolean'].includes(typeof v) && !picked.some(p => p[0] === path)) picked.push([path, v]);
  }
  fs.replaceChildren(legend, ...picked.slice(0, MAX_KEY_PARAMS).map(([path, v]) => {
    const id = `param-${path.replace(/\./g, '-')}`;
    const input = typeof v === 'boolean' ? el('input', { id, type: 'checkbox', checked: v })
      : typeof v === 'number' ? el('input', { id, type: 'number', step: 'any', value: v })
      : el('input', { id, type: 'text', value: v });
    input.dataset.field = `config.${path}`;
    input.dataset.path = path;
    input.addEventListener('change', () => {
      let value = input.type === 'checkbox' ? input.checked : input.type === 'number' ? Number(input.value) : input.value;
      try { formConfig = JSON.parse($('#config-json').value); } catch { /* keep the last valid copy */ }
      setPath(formConfig, path, value);
      $('#config-json').value = JSON.stringify(formConfig, null, 2);
    });
    return el('div', { class: 'field' }, el('label', { htmlFor: id, text: path }), input);
  }));
  renderInitWeights();
}

function renderInitWeights() {
  const sel = $('#init-weights');
  const scenario = $('#scenario').value;
  const keep = sel.value;
  const options = runs.filter(r => r.scenario === scenario && r.progress && r.progress.units_done > 0);
  sel.replaceChildren(el('option', { value: '', text: '(fresh weights)' }),
    ...options.map(r => el('option', { value: r.id, text: `${r.id} (${r.status}, ${progressText(r)})` })));
  if (options.some(r => r.id === keep)) sel.value = keep;
}

function clearInvalid() {
  for (const e of document.querySelectorAll('[aria-invalid=true]')) e.removeAttribute('aria-invalid');
}

function markInvalid(field) {
  if (!field) return;
  let best = null;
  for (const e of document.querySelectorAll('#new-run [data-field]')) {
    const f = e.dataset.field;
    if ((field === f || field.startsWith(`${f}.`)) && (!best || f.length > best.dataset.field.length)) best = e;
  }
  if (!best) return;
  best.setAttribute('aria-invalid', 'true');
  if (best.id === 'config-json') best.closest('details').open = true;
  best.focus();
}

async function submitRun(ev) {
  ev.preventDefault();
  clearInvalid();
  const err = $('#form-error');
  err.textContent = '';
  let edited;
  try {
    edited = JSON.parse($('#config-json').value);
  } catch (e) {
    err.textContent = `The configuration is not valid JSON: ${e.message}`;
    markInvalid('config');
    return;
  }
  const body = { scenario: $('#scenario').value };
  const seed = $('#seed').value.trim();
  if (seed !== '') body.seed = Number(seed);
  const budget = {};
  for (const input of document.querySelectorAll('[data-budget]')) if (input.value !== '') budget[input.dataset.budget] = Number(input.value);
  if (Object.keys(budget).length) body.budget = budget;
  const overrides = diff(edited, formDefaults);
  if (Object.keys(overrides).length) body.config = overrides;
  if ($('#init-weights').value) body.init_weights = $('#init-weights').value;
  const button = $('#start');
  button.disabled = true;
  try {
    const run = await api('POST', 'runs', body);
    await refreshRuns();
    location.hash = `#/runs/${encodeURIComponent(run.id)}`;
  } catch (e) {
    err.textContent = describeError(e);
    if (e instanceof ApiError) markInvalid(e.problem.field);
  } finally {
    button.disabled = false;
  }
}

async function loadScenarios() {
  for (let delay = 500; ; delay = Math.min(delay * 2, 5000)) {
    try {
      scenarios = await api('GET', 'scenarios');
      setServerUp(true);
      break;
    } catch (e) {
      setServerUp(false);
      await new Promise(r => setTimeout(r, delay));
    }
  }
  $('#scenario').replaceChildren(...scenarios.map(s => el('option', { value: s.name, text: s.name })));
  renderScenarioForm();
}

// ---------------------------------------------------------------- run view

let view = null;  // state of the open run

class RunView {
  constructor(id) {
    this.id = id;
    this.run = null;
    this.config = null;
    this.rows = [];
    this.columns = [];
    this.charts = new Map();  // column -> {fig, canvas, value}
    this.raster = null;
    this.valueMap = null;
    this.valueMapNote = '';
    this.rasterDecisions = [];
    this.episodeDecisions = [];
    this.episode = null;
    this.ws = null;
    this.closed = false;
    this.retry = 500;
    this.dirty = new Set();
    this.evaluating = false;
    this.evaluatedAt = -1;
    this.statusSeq = 0;  // counts run states received on the stream
    $('#curves').replaceChildren();
    // Look the run up first: a missing run's stream upgrade fails without saying why.
    this.reconnect();
  }

  close() {
    this.closed = true;
    clearTimeout(this.timer);
    if (this.ws) this.ws.close();
  }

  connect() {
    if (this.closed) return;
    const proto = location.protocol === 'https:' ? 'wss' : 'ws';
    const base = location.pathname.replace(/[^/]*$/, '');
    const ws = new WebSocket(`${proto}://${location.host}${base}${API}/runs/${encodeURIComponent(this.id)}/stream`);
    this.ws = ws;
    $('#stream-state').textContent = 'connecting to the stream…';
    ws.onopen = () => { this.retry = 500; $('#stream-state').textContent = 'live'; };
    ws.onmessage = ev => { try { this.onMessage(JSON.parse(ev.data)); } catch (e) { $('#run-error').textContent = `bad stream message: ${e.message}`; } };
    ws.onclose = () => {
      if (this.closed || this.ws !== ws) return;
      $('#stream-state').textContent = 'stream closed — reconnecting…';
      this.timer = setTimeout(() => this.reconnect(), this.retry);
      this.retry = Math.min(this.retry * 2, 4000);
    };
  }

  // Opens the stream once the run is known to exist.
  async reconnect() {
    if (this.closed) return;
    try {
      const run = await api('GET', `runs/${encodeURIComponent(this.id)}`);
      setServerUp(true);
      this.setRun(run);
      this.connect();
    } catch (e) {
      if (e instanceof ApiError && e.status === 404) {
        $('#stream-state').textContent = '';
        $('#run-error').textContent = `run ${this.id} does not exist (any more)`;
        return;
      }
      setServerUp(false);
      this.timer = setTimeout(() => this.reconnect(), this.retry);
      this.retry = Math.min(this.retry * 2, 4000);
    }
  }

  onMessage(m) {
    switch (m.type) {
      case 'snapshot':
        ++this.statusSeq;
        this.config = m.config;
        this.rows = [];
        this.addRows(m.curve || []);
        this.setRun(m.run);
        $('#run-config').textContent = JSON.stringify(m.config, null, 2);
        break;
      case 'metrics': this.addRows(m.rows || []); break;
      case 'status': ++this.statusSeq; this.setRun(m.run); refreshRuns(); break;
      case 'value_map': this.valueMap = m.data; this.valueMapNote = `after unit ${this.lastUnit()}`; this.dirty.add('value'); break;
      case 'raster': this.onRaster(m.data); break;
      case 'episode': this.onEpisode(m.data); break;
      case 'deleted':
        this.close();
        $('#run-error').textContent = `run ${this.id} was deleted`;
        refreshRuns();
        break;
      default: break;  // iteration rows arrive as metrics too; other types are for other clients
    }
    schedule();
  }

  lastUnit() { return this.rows.length ? this.rows[this.rows.length - 1].unit : 0; }

  addRows(rows) {
    let last = this.rows.length ? this.rows[this.rows.length - 1].unit : -Infinity;
    for (const r of rows) {
      if (!(r.unit > last)) continue;
      last = r.unit;
      this.rows.push(r);
      for (const [k, v] of Object.entries(r))
        if (typeof v === 'number' && !NOT_CURVES.has(k) && !this.columns.includes(k)) this.columns.push(k);
    }
    this.columns.sort((a, b) => {
      const ia = PREFERRED.indexOf(a), ib = PREFERRED.indexOf(b);
      return (ia < 0 ? 1e3 : ia) - (ib < 0 ? 1e3 : ib);
    });
    this.dirty.add('curves');
  }

  onRaster(r) {
    this.raster = r;
    // Decision time: the first actor spike (output layer, after the critic rows).
    const out = (r.layer_sizes || []).length - 1;
    let first = Infinity;
    for (const [layer, neuron, t] of r.spikes || []) if (layer === out && neuron >= (r.critic_neurons || 0)) first = Math.min(first, t);
    if (Number.isFinite(first)) this.rasterDecisions.push(first);
    if (this.rasterDecisions.length > MAX_DECISIONS) this.rasterDecisions.splice(0, this.rasterDecisions.length - MAX_DECISIONS);
    this.dirty.add('raster');
    this.dirty.add('hist');
  }

  onEpisode(d) {
    this.episode = d;
    for (const [k, v] of Object.entries(d || {})) {
      if (!/decision.*ms/.test(k)) continue;
      for (const x of Array.isArray(v) ? v : [v]) if (Number.isFinite(x) && x > 0) this.episodeDecisions.push(x);
    }
    if (this.episodeDecisions.length > MAX_DECISIONS) this.episodeDecisions.splice(0, this.episodeDecisions.length - MAX_DECISIONS);
    this.dirty.add('episode');
    this.dirty.add('hist');
  }

  setRun(run) {
    if (!run) return;
    this.run = run;
    const p = run.progress || {};
    $('#run-title').textContent = `${run.scenario} · ${run.id}`;
    const badge = $('#run-status');
    badge.textContent = run.status;
    badge.className = `badge ${run.status}`;
    $('#run-progress').value = p.fraction || 0;
    const eta = Number.isFinite(run.eta_s) ? `, about ${Math.ceil(run.eta_s)} s left` : '';
    const rate = run.units_per_s > 0 && run.status === 'running' ? `, ${formatNumber(run.units_per_s)} units/s` : '';
    $('#run-progress-text').textContent = `${p.units_done ?? 0} / ${p.units_total ?? 0} units, seed ${run.seed}${rate}${eta}`;
    $('#btn-stop').disabled = !['queued', 'running'].includes(run.status);
    $('#btn-resume').disabled = !RESUMABLE.has(run.status);
    $('#run-error').textContent = run.error ? `error: ${run.error}` : '';
    const summary = run.summary && typeof run.summary === 'object' ? run.summary : run.latest_metrics || {};
    $('#summary').replaceChildren(...Object.entries(summary).filter(([, v]) => typeof v !== 'object' || v === null)
      .flatMap(([k, v]) => [el('dt', { text: k }), el('dd', { text: typeof v === 'number' ? formatNumber(v) : String(v) })]));
    // The final value map: the stream's last one may have been rate-limited away.
    if (!ACTIVE.has(run.status) && (p.units_done || 0) > 0 && this.hasValueMap() && this.evaluatedAt !== p.units_done) this.evaluate();
  }

  hasValueMap() {
    return this.valueMap !== null || this.run.scenario === 'gridworld' || (this.config && 'gridworld' in this.config);
  }

  async evaluate() {
    if (this.evaluating) return;
    this.evaluating = true;
    const units = this.run.progress.units_done;
    try {
      const e = await api('POST', `runs/${encodeURIComponent(this.id)}/evaluate`, {});
      if (e.result && e.result.value_map) {
        this.valueMap = e.result.value_map;
        this.valueMapNote = `final, after unit ${e.units_done}`;
        this.dirty.add('value');
        schedule();
      }
      this.evaluatedAt = units;
    } catch (err) {
      if (err instanceof ApiError && err.status !== 401) this.evaluatedAt = units;
    } finally {
      this.evaluating = false;
    }
  }

  chart(col) {
    let c = this.charts.get(col);
    if (c) return c;
    const value = el('span', { class: 'val' });
    const canvas = el('canvas', { class: 'chart' });
    canvas.setAttribute('role', 'img');
    canvas.dataset.column = col;
    const fig = el('figure', {}, el('figcaption', {}, col, value), canvas);
    $('#curves').append(fig);
    c = { fig, canvas, value };
    this.charts.set(col, c);
    return c;
  }

  draw() {
    if (this.dirty.has('curves')) {
      const xs = this.rows.map(r => r.unit);
      // Keep the figures in the preferred order.
      for (const col of this.columns) $('#curves').append(this.chart(col).fig);
      for (const col of this.columns) {
        const c = this.chart(col);
        // eval_* columns use -1 for "not evaluated in this unit".
        const ys = this.rows.map(r => (typeof r[col] === 'number' && !(col.startsWith('eval_') && r[col] < 0) ? r[col] : NaN));
        drawLine(c.canvas, xs, ys);
        let latest = NaN;
        for (let i = ys.length - 1; i >= 0 && !Number.isFinite(latest); --i) latest = ys[i];
        c.value.textContent = formatNumber(latest);
        c.canvas.setAttribute('aria-label', `${col} against training unit; latest ${formatNumber(latest)}`);
      }
    }
    if (this.dirty.has('raster')) {
      drawRaster($('#raster'), this.raster);
      const r = this.raster || {};
      const at = r.iteration ?? r.batch;
      $('#raster-info').textContent = at !== undefined ? `(unit ${at}${r.state !== undefined ? `, state ${r.state}` : ''}, ${(r.spikes || []).length} spikes)` : '';
      if (r.frame) {
        $('#episode-panel').hidden = false;
        this.dirty.add('episode');
      }
    }
    if (this.dirty.has('value')) {
      $('#value-panel').hidden = !this.valueMap;
      if (this.valueMap) {
        const g = this.config && this.config.gridworld;
        const start = g && Number.isInteger(g.start_row) ? [g.start_row, g.start_col] : null;
        drawValueMap($('#value-map'), this.valueMap, start);
        $('#value-info').textContent = `(${this.valueMapNote})`;
      }
    }
    if (this.dirty.has('hist')) {
      const fromEpisodes = this.episodeDecisions.length > 0;
      const values = fromEpisodes ? this.episodeDecisions : this.rasterDecisions;
      drawHistogram($('#hist'), values, { unit: '' });
      $('#hist-info').textContent = values.length
        ? `(ms; ${values.length} ${fromEpisodes ? 'episodes, mean per episode' : 'sampled decisions, first actor spike'})` : '';
    }
    if (this.dirty.has('episode')) this.drawEpisode();
    this.dirty.clear();
  }

  drawEpisode() {
    const d = this.episode;
    const panel = $('#episode-panel');
    const paths = {};
    if (d && Array.isArray(d.trajectory)) {
      for (const p of d.trajectory) for (const [k, v] of Object.entries(p))
        if (Array.isArray(v) && v.length >= 2 && v.every(Number.isFinite)) (paths[k] ??= []).push([v[0], v[1]]);
    }
    const hasFrame = this.raster && this.raster.frame;
    if (!d && !hasFrame) return;
    panel.hidden = false;
    if (Object.keys(paths).length) {
      drawPaths($('#episode-view'), paths);
      $('#episode-info').textContent = '(top view)';
    } else if (hasFrame) {
      drawEventFrame($('#episode-view'), this.raster);
      $('#episode-info').textContent = '(input events of the sampled decision)';
    }
    $('#episode-fields').replaceChildren(...Object.entries(d || {}).filter(([, v]) => typeof v !== 'object')
      .flatMap(([k, v]) => [el('dt', { text: k }), el('dd', { text: typeof v === 'number' ? formatNumber(v) : String(v) })]));
  }

  redrawAll() {
    for (const k of ['curves', 'raster', 'value', 'hist', 'episode']) this.dirty.add(k);
    schedule();
  }
}

let frame = 0;
function schedule() {
  if (frame) return;
  frame = requestAnimationFrame(() => { frame = 0; if (view) view.draw(); });
}

async function runAction(action) {
  if (!view) return;
  const err = $('#run-error');
  err.textContent = '';
  try {
    if (action === 'delete') {
      await api('DELETE', `runs/${encodeURIComponent(view.id)}`);
      view.close();
      location.hash = '#/';
    } else {
      // The stream may have told of a newer state before this answer came
      // (a resumed run is running before the 202 is written): keep the newer.
      const v = view;
      const seq = v.statusSeq;
      const run = await api('POST', `runs/${encodeURIComponent(v.id)}/${action}`);
      if (v.statusSeq === seq && !v.closed) v.setRun(run);
    }
  } catch (e) {
    err.textContent = describeError(e);
  }
  refreshRuns();
}

// The delete button asks once more before it deletes.
let disarm = 0;
function onDelete() {
  const b = $('#btn-delete');
  if (!b.classList.contains('armed')) {
    b.classList.add('armed');
    b.textContent = 'Really delete?';
    clearTimeout(disarm);
    disarm = setTimeout(resetDelete, 4000);
    return;
  }
  resetDelete();
  runAction('delete');
}
function resetDelete() {
  const b = $('#btn-delete');
  b.classList.remove('armed');
  b.textContent = 'Delete';
}

function route() {
  const m = location.hash.match(/^#\/runs\/([^/]+)$/);
  const id = m ? decodeURIComponent(m[1]) : null;
  if (view && view.id === id) return;
  if (view) view.close();
  view = null;
  resetDelete();
  $('#welcome').hidden = !!id;
  $('#run-view').hidden = !id;
  if (id) {
    const q = encodeURIComponent(id);
    $('#exp-st').href = `${API}/runs/${q}/weights?format=safetensors`;
    $('#exp-st').download = `${id}.safetensors`;
    $('#exp-json').href = `${API}/runs/${q}/weights?format=json`;
    $('#exp-json').download = `${id}.weights.json`;
    $('#exp-csv').href = `${API}/runs/${q}/metrics?format=csv`;
    $('#exp-csv').download = `${id}.metrics.csv`;
    for (const s of ['#run-title', '#run-progress-text', '#run-error', '#raster-info', '#value-info', '#hist-info']) $(s).textContent = '';
    $('#value-panel').hidden = true;
    $('#episode-panel').hidden = true;
    $('#summary').replaceChildren();
    $('#run-config').textContent = '';
    view = new RunView(id);
    view.redrawAll();
  }
  renderRuns();
}

// ---------------------------------------------------------------- start

function init() {
  $('#token').value = token();
  $('#token').addEventListener('change', () => localStorage.setItem('spikefly.token', $('#token').value.trim()));
  $('#scenario').addEventListener('change', renderScenarioForm);
  $('#config-json').addEventListener('input', () => $('#config-json').removeAttribute('aria-invalid'));
  $('#new-run').addEventListener('submit', submitRun);
  $('#btn-stop').addEventListener('click', () => runAction('stop'));
  $('#btn-resume').addEventListener('click', () => runAction('resume'));
  $('#btn-delete').addEventListener('click', onDelete);
  window.addEventListener('hashchange', route);
  new ResizeObserver(() => { if (view) view.redrawAll(); }).observe($('#main'));
  route();
  loadScenarios();
  refreshRuns();
  setInterval(refreshRuns, 2000);
}

init();
