// Views of the dashboard: they draw what they are given and report what the
// user did through callbacks; they hold no run state of their own (apart
// from per-chart display options) and make no network calls.
import { $, el, setText, kv } from './dom.js';
import { drawRaster, drawValueMap, drawHistogram, drawEventFrame, drawProjection, drawCamera, formatNumber } from './charts.js';
import { ChartPanel } from './chart_panel.js';
import { PALETTE } from './series.js';
import {
  ACTIVE, RESUMABLE, plotValue, summaryOf, filterSortRuns, runResult, runParams, leaves, getPath, setPath,
  overrides, parseField, fieldUnit, unitName, configDiff, legendLabel, formatValue, compareHash, referenceLevels,
} from './state.js';

export const colorOf = i => PALETTE[i % PALETTE.length];
export const dashOf = i => (i < PALETTE.length ? [] : [6, 3]);

export function showConnection(up) {
  const c = $('#connection');
  setText(c, up ? 'server connected' : 'server unreachable — retrying');
  c.className = `conn ${up ? 'ok' : 'bad'}`;
}

// ------------------------------------------------------------------ runs list

export class RunsList {
  // onSelect(ids): the checked runs changed.
  constructor({ onSelectionChange }) {
    this.selected = new Set();
    this.rows = new Map();  // id -> {tr, cells}
    this.onSelectionChange = onSelectionChange;
    this.filter = { scenario: '', status: '', text: '', sort: 'created_at', desc: true };
    for (const [sel, key] of [['#runs-filter-scenario', 'scenario'], ['#runs-filter-status', 'status'], ['#runs-filter-text', 'text']])
      $(sel).addEventListener('input', () => { this.filter[key] = $(sel).value; this.render(this.runs, this.current); });
    for (const th of document.querySelectorAll('#runs th[data-sort]')) {
      const b = th.querySelector('button');
      b.addEventListener('click', () => {
        const k = th.dataset.sort;
        this.filter.desc = this.filter.sort === k ? !this.filter.desc : k !== 'id';
        this.filter.sort = k;
        this.render(this.runs, this.current);
      });
    }
    this.runs = [];
    this.renders = 0;
  }

  // Updates rows in place (the focused link or checkbox keeps the focus).
  render(runs, current) {
    this.runs = runs;
    this.current = current;
    const scen = $('#runs-filter-scenario');
    const names = [...new Set(runs.map(r => r.scenario))].sort();
    if (scen.options.length !== names.length + 1 || names.some((n, i) => scen.options[i + 1].value !== n)) {
      const keep = scen.value;
      scen.replaceChildren(el('option', { value: '', text: 'all scenarios' }), ...names.map(n => el('option', { value: n, text: n })));
      scen.value = names.includes(keep) ? keep : '';
    }
    for (const th of document.querySelectorAll('#runs th[data-sort]'))
      th.setAttribute('aria-sort', th.dataset.sort === this.filter.sort ? (this.filter.desc ? 'descending' : 'ascending') : 'none');
    const shown = filterSortRuns(runs, this.filter);
    const body = $('#runs tbody');
    const seen = new Set();
    shown.forEach((r, i) => {
      seen.add(r.id);
      let row = this.rows.get(r.id);
      if (!row) row = this.makeRow(r.id);
      this.fill(row, r, current);
      if (body.children[i] !== row.tr) {
        const active = document.activeElement;
        body.insertBefore(row.tr, body.children[i] || null);
        if (active && row.tr.contains(active) && document.activeElement !== active) active.focus();
      }
    });
    for (const [id, row] of this.rows) if (!seen.has(id)) { row.tr.remove(); if (!runs.some(r => r.id === id)) { this.rows.delete(id); this.selected.delete(id); } }
    $('#runs-empty').hidden = runs.length > 0;
    // Counts the refreshes (the browser test waits for one instead of a duration).
    $('#runs').dataset.renders = String(++this.renders);
    setText($('#runs-count'), runs.length ? `${shown.length} of ${runs.length}` : '');
    this.updateCompare();
  }

  makeRow(id) {
    const box = el('input', { type: 'checkbox', 'data-key': `sel-${id}`, 'aria-label': `select ${id} for comparison` });
    box.addEventListener('change', () => {
      if (box.checked) this.selected.add(id); else this.selected.delete(id);
      this.updateCompare();
    });
    const link = el('a', { href: `#/runs/${encodeURIComponent(id)}`, text: id, 'data-key': `open-${id}` });
    // Opening the run already shown: keyboard users still land on its heading.
    link.addEventListener('click', () => { if (this.current === id) $('#run-title').focus({ preventScroll: true }); });
    const cells = { box, link, scenario: el('td'), seed: el('td', { class: 'num' }), params: el('div', { class: 'params' }),
      status: el('span', { class: 'badge' }), progress: el('progress', { max: 1 }), progressText: el('span', { class: 'muted small' }),
      result: el('td', { class: 'num' }) };
    const tr = el('tr', { 'data-run': id },
      el('td', {}, box), el('td', {}, link, cells.params), cells.scenario, cells.seed,
      el('td', {}, cells.status), el('td', { class: 'prog' }, cells.progress, el('br'), cells.progressText), cells.result);
    const row = { tr, cells };
    this.rows.set(id, row);
    return row;
  }

  fill(row, r, current) {
    const c = row.cells;
    row.tr.className = r.id === current ? 'current' : '';
    if (r.id === current) row.tr.setAttribute('aria-current', 'true'); else row.tr.removeAttribute('aria-current');
    c.box.checked = this.selected.has(r.id);
    setText(c.scenario, r.scenario);
    setText(c.seed, String(r.seed ?? ''));
    const params = runParams(r);
    setText(c.params, params || 'defaults');
    c.params.title = params;
    setText(c.status, r.status);
    c.status.className = `badge ${r.status}`;
    const p = r.progress || {};
    if (c.progress.value !== (p.fraction || 0)) c.progress.value = p.fraction || 0;
    c.progress.setAttribute('aria-label', `progress of ${r.id}`);
    setText(c.progressText, `${p.units_done ?? 0}/${p.units_total ?? 0}`);
    const res = runResult(r);
    setText(c.result, res ? formatNumber(res.value) : '–');
    c.result.title = res ? res.key : 'no result yet';
  }

  updateCompare() {
    const ids = [...this.selected].filter(id => this.rows.has(id));
    const b = $('#compare-selected');
    b.disabled = ids.length < 2;
    b.dataset.ids = ids.join(',');
    setText(b, ids.length >= 2 ? `Compare ${ids.length} runs` : 'Compare (select 2+)');
    this.onSelectionChange(ids);
  }
}

// ------------------------------------------------------------------ new-run form

// Key parameters of a scenario: those the server names, else the top-level
// scalar fields of its config.
function keyFields(s) {
  if (Array.isArray(s.key_fields) && s.key_fields.length) return s.key_fields.filter(p => getPath(s.default_config, p) !== undefined);
  return leaves(s.default_config).filter(([p, v]) => !p.includes('.') && typeof v !== 'object').map(([p]) => p);
}

export function choicesOf(s, path) {
  return (s.choices && s.choices[path]) || null;
}

// The form that starts a run. The JSON editor is the one source of truth:
// key-parameter inputs write into it and are refreshed from it.
export class RunForm {
  constructor({ onSubmit }) {
    this.onSubmit = onSubmit;
    this.scenarios = [];
    this.busy = false;
    $('#scenario').addEventListener('change', () => this.renderScenario());
    $('#config-json').addEventListener('input', () => this.syncFromJson());
    $('#new-run').addEventListener('submit', ev => { ev.preventDefault(); this.submit(); });
  }

  setScenarios(list) {
    this.scenarios = list;
    $('#scenario').replaceChildren(...list.map(s => el('option', { value: s.name, text: s.name })));
    this.renderScenario();
  }

  scenario() { return this.scenarios.find(x => x.name === $('#scenario').value) || this.scenarios[0]; }

  renderScenario() {
    const s = this.scenario();
    if (!s) return;
    setText($('#scenario-desc'), s.description || '');
    this.defaults = s.default_config || {};
    $('#config-json').value = JSON.stringify(this.defaults, null, 2);
    const unit = unitName(s.default_budget);
    $('#budget-fields').replaceChildren(...Object.entries(s.default_budget || {}).map(([k, v]) => {
      const id = `budget-${k}`;
      return el('div', { class: 'field' }, el('label', { for: id, text: `Budget (${k})` }),
        el('input', { id, type: 'text', inputMode: 'numeric', value: String(v), 'data-field': `budget.${k}`, 'data-budget': k,
          'aria-describedby': `${id}-help` }),
        el('span', { id: `${id}-help`, class: 'help', text: `${unit}s to train, at least 1` }));
    }));
    const fs = $('#key-params');
    const legend = fs.querySelector('legend');
    fs.replaceChildren(legend, ...keyFields(s).map(path => this.paramInput(s, path)));
    this.clearInvalid();
    this.onScenario && this.onScenario(s);
  }

  paramInput(s, path) {
    const v = getPath(this.defaults, path);
    const id = `param-${path.replace(/\./g, '-')}`;
    const choices = choicesOf(s, path);
    let input;
    if (choices) input = el('select', { id }, ...choices.map(c => el('option', { value: c, text: c })));
    else if (typeof v === 'boolean') input = el('input', { id, type: 'checkbox' });
    else input = el('input', { id, type: 'text', inputMode: typeof v === 'number' ? 'decimal' : 'text' });
    input.dataset.field = `config.${path}`;
    input.dataset.path = path;
    input.setAttribute('aria-describedby', `${id}-help`);
    this.show(input, v);
    input.addEventListener(input.tagName === 'SELECT' || input.type === 'checkbox' ? 'change' : 'input', () => this.fromInput(input));
    const unit = fieldUnit(path);
    const help = (s.field_help && s.field_help[path]) || '';
    return el('div', { class: 'field' },
      el('label', { for: id }, el('code', { text: path }), unit ? el('span', { class: 'unit', text: ` (${unit})` }) : null),
      input, el('span', { id: `${id}-help`, class: 'help', text: `${help}${help ? ' ' : ''}default ${formatValue(v)}` }));
  }

  show(input, v) {
    if (input.type === 'checkbox') input.checked = Boolean(v);
    else input.value = v === undefined ? '' : String(v);
  }

  // A key parameter edited: checked, then written into the JSON.
  fromInput(input) {
    const path = input.dataset.path;
    const d = getPath(this.defaults, path);
    const raw = input.type === 'checkbox' ? input.checked : input.value;
    const r = parseField(raw, d);
    const err = $(`#${input.id}-help`);
    if (r.error) {
      input.setAttribute('aria-invalid', 'true');
      err.classList.add('error-text');
      err.textContent = `${path} ${r.error}`;
      return;
    }
    input.removeAttribute('aria-invalid');
    err.classList.remove('error-text');
    err.textContent = `${(this.scenario().field_help || {})[path] || ''} default ${formatValue(d)}`.trim();
    let cfg;
    try { cfg = JSON.parse($('#config-json').value); } catch { return this.markJsonInvalid(); }
    $('#config-json').value = JSON.stringify(setPath(cfg, path, r.value), null, 2);
    $('#config-json').removeAttribute('aria-invalid');
  }

  // The JSON edited: the key-parameter inputs show what it says.
  syncFromJson() {
    const t = $('#config-json');
    let cfg;
    try { cfg = JSON.parse(t.value); } catch { return this.markJsonInvalid(); }
    t.removeAttribute('aria-invalid');
    setText($('#json-error'), '');
    for (const input of document.querySelectorAll('#key-params [data-path]')) {
      if (document.activeElement === input) continue;
      this.show(input, getPath(cfg, input.dataset.path));
      input.removeAttribute('aria-invalid');
    }
  }

  markJsonInvalid() {
    $('#config-json').setAttribute('aria-invalid', 'true');
    setText($('#json-error'), 'not valid JSON yet');
  }

  clearInvalid() {
    for (const e of document.querySelectorAll('#new-run [aria-invalid=true]')) e.removeAttribute('aria-invalid');
    setText($('#form-error'), '');
  }

  // Marks the input for a server error's field path (the longest match).
  markInvalid(field) {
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

  // The request body, or an error naming the field (nothing is sent then).
  body() {
    let edited;
    try { edited = JSON.parse($('#config-json').value); } catch (e) {
      return { error: `config: not valid JSON (${e.message})`, field: 'config' };
    }
    // Every key field is checked again here (not only when it was edited).
    for (const input of document.querySelectorAll('#key-params [data-path]')) {
      if (input.type === 'checkbox' || input.tagName === 'SELECT') continue;
      const r = parseField(input.value, getPath(this.defaults, input.dataset.path));
      if (r.error) return { error: `${input.dataset.field} ${r.error}`, field: input.dataset.field };
    }
    const body = { scenario: $('#scenario').value };
    const seed = parseField($('#seed').value, 1, { min: 0, integer: true });
    if (seed.error) return { error: `seed ${seed.error}`, field: 'seed' };
    body.seed = seed.value;
    const budget = {};
    for (const input of document.querySelectorAll('[data-budget]')) {
      const b = parseField(input.value, 1, { min: 1, integer: true });
      if (b.error) return { error: `budget.${input.dataset.budget} ${b.error}`, field: `budget.${input.dataset.budget}` };
      budget[input.dataset.budget] = b.value;
    }
    body.budget = budget;
    const o = overrides(edited, this.defaults);
    if (Object.keys(o).length) body.config = o;
    if ($('#init-weights').value) body.init_weights = $('#init-weights').value;
    return { body };
  }

  async submit() {
    if (this.busy) return;  // a second click while the first request is out
    this.clearInvalid();
    const b = this.body();
    if (b.error) {
      setText($('#form-error'), b.error);
      this.markInvalid(b.field);
      return;
    }
    this.busy = true;
    const button = $('#start');
    button.disabled = true;
    setText(button, 'Starting…');
    try {
      await this.onSubmit(b.body);
    } catch (e) {
      setText($('#form-error'), e.text || String(e.message));
      this.markInvalid(e.field);
    } finally {
      this.busy = false;
      button.disabled = false;
      setText(button, 'Start run');
    }
  }

  setInitOptions(runs) {
    const sel = $('#init-weights');
    const scenario = $('#scenario').value;
    const keep = sel.value;
    const options = runs.filter(r => r.scenario === scenario && r.progress && r.progress.units_done > 0);
    const ids = options.map(r => r.id).join(',');
    if (sel.dataset.ids === ids) return;
    sel.dataset.ids = ids;
    sel.replaceChildren(el('option', { value: '', text: '(fresh weights)' }),
      ...options.map(r => el('option', { value: r.id, text: `${r.id} (${r.status})` })));
    if (options.some(r => r.id === keep)) sel.value = keep;
  }
}

// ------------------------------------------------------------------ run view

// Actor neurons' actions, in order, where the raster does not name them
// (a window run's raster names its own: the grid moves, the diagonals, look
// again; "forward" is decided by perception, not by a neuron).
const GRID_ACTIONS = { gridworld: ['up', 'down', 'left', 'right'], window: ['up', 'down', 'left', 'right'] };


export class RunView {
  constructor() {
    this.charts = new Map();
    this.id = null;
  }

  // A new run opens: clear what the last one drew.
  open(id, urls) {
    this.id = id;
    this.charts.clear();
    $('#curves').replaceChildren();
    for (const s of ['#run-title', '#run-progress-text', '#run-error', '#raster-info', '#value-info', '#hist-info', '#stream-state', '#curves-note'])
      setText($(s), '');
    // Nothing of the last run's header stays (its status would read as this run's).
    const badge = $('#run-status');
    setText(badge, '');
    badge.className = 'badge';
    $('#run-progress').value = 0;
    $('#value-panel').hidden = true;
    $('#episode-panel').hidden = true;
    $('#flight-panel').hidden = true;
    $('#camera-panel').hidden = true;
    $('#summary').replaceChildren();
    setText($('#run-config'), '');
    $('#exp-st').href = urls.weights(id, 'safetensors'); $('#exp-st').download = `${id}.safetensors`;
    $('#exp-json').href = urls.weights(id, 'json'); $('#exp-json').download = `${id}.weights.json`;
    $('#exp-csv').href = urls.metrics(id, 'csv'); $('#exp-csv').download = `${id}.metrics.csv`;
    $('#replay-link').href = `#/runs/${encodeURIComponent(id)}/replay`;
    this.last = {};
  }

  // Draws the parts of `s` that changed since the last call.
  render(s, unit) {
    const last = this.last;
    const run = s.run;
    if (run && run !== last.run) this.header(s, unit);
    if (s.config !== last.config) setText($('#run-config'), s.config ? JSON.stringify(s.config, null, 2) : '');
    // The final summary's oracle success rate is a reference level of the success charts.
    const oracleSuccess = run && run.summary ? run.summary.oracle_success_rate : undefined;
    if (s.rows !== last.rows || s.latest !== last.latest || s.columns !== last.columns || unit !== last.unit ||
        oracleSuccess !== last.oracleSuccess) this.curves(s, unit);
    if (s.raster !== last.raster || s.config !== last.config || (s.valueMap && !last.valueMap)) this.raster(s);
    if (s.valueMap !== last.valueMap) this.valueMap(s);
    if (s.episodeDecisionsMs !== last.ed || s.rasterDecisionsMs !== last.rd) this.histogram(s);
    if (s.episode !== last.episode || s.raster !== last.raster) this.episode(s);
    if (s.flight !== last.flight) this.flight(s);
    if (s.camera !== last.camera || s.decisions !== last.decisions) this.camera(s);
    setText($('#stream-state'), { live: 'live', connecting: 'connecting to the stream…', reconnecting: 'stream closed — reconnecting…', closed: '' }[s.stream] || '');
    setText($('#run-error'), s.error || (run && run.error ? `error: ${run.error}` : ''));
    this.last = { run, config: s.config, rows: s.rows, latest: s.latest, columns: s.columns, unit, raster: s.raster, valueMap: s.valueMap,
      ed: s.episodeDecisionsMs, rd: s.rasterDecisionsMs, episode: s.episode, flight: s.flight, camera: s.camera, decisions: s.decisions,
      oracleSuccess };
  }

  redraw(s, unit) { this.last = {}; this.render(s, unit); }

  header(s, unit) {
    const run = s.run;
    const p = run.progress || {};
    setText($('#run-title'), `${run.scenario} · ${run.id}`);
    const badge = $('#run-status');
    setText(badge, run.status);
    badge.className = `badge ${run.status}`;
    $('#run-progress').value = p.fraction || 0;
    const eta = Number.isFinite(run.eta_s) && run.status === 'running' ? `, about ${Math.ceil(run.eta_s)} s left` : '';
    const rate = run.units_per_s > 0 && run.status === 'running' ? `, ${formatNumber(run.units_per_s)} ${unit}s/s` : '';
    setText($('#run-progress-text'), `${p.units_done ?? 0} / ${p.units_total ?? 0} ${unit}s, seed ${run.seed}${rate}${eta}`);
    $('#btn-stop').disabled = !['queued', 'running'].includes(run.status);
    $('#btn-resume').disabled = !RESUMABLE.has(run.status);
    kv($('#summary'), summaryOf(s), v => (typeof v === 'number' ? formatNumber(v) : String(v)));
    $('#replay-link').hidden = run.scenario !== 'ball';
  }

  curves(s, unit) {
    const box = $('#curves');
    const latestRow = s.latest || {};
    // Reference levels (oracle, blind best) on the return, score and success charts.
    const refColors = { oracle: '#117733', blind_best: '#aa3377' };
    const summary = s.run && s.run.summary;
    for (const col of s.columns) {
      let c = this.charts.get(col);
      if (!c) { c = new ChartPanel(col, unit); this.charts.set(col, c); }
      if (box.lastElementChild !== c.fig && !c.fig.isConnected) box.append(c.fig);
      let latest = plotValue(col, latestRow[col]);
      if (!Number.isFinite(latest)) for (let i = s.rows.length - 1; i >= 0 && !Number.isFinite(latest); --i) latest = plotValue(col, s.rows[i][col]);
      const measured = s.rows.some(r => Number.isFinite(plotValue(col, r[col])));
      c.fig.hidden = !measured && s.rows.length > 0 && s.run && !ACTIVE.has(s.run.status);
      c.set([{ label: s.id, color: PALETTE[0], rows: s.rows, value: r => plotValue(col, r[col]) }],
        { refs: referenceLevels(col, s.rows, latestRow, summary).map(r => ({ ...r, color: refColors[r.key] })),
          latest: Number.isFinite(latest) ? latest : undefined });
    }
    // Keep the figures in the preferred order.
    s.columns.forEach((col, i) => { const f = this.charts.get(col).fig; if (box.children[i] !== f) box.insertBefore(f, box.children[i] || null); });
    setText($('#curves-note'), `x: ${unit}; ${s.stride > 1 ? `every ${s.stride}th ${unit} kept (at most 1000 points, live and reloaded alike)` : `every ${unit}`}`);
  }

  raster(s) {
    // The gridworld names its actions in the value map, a ball raster its
    // outputs; the window flies the gridworld's actor (its moves in the plane).
    const scenario = s.run && s.run.scenario;
    drawRaster($('#raster'), s.raster, { actions: (s.raster && s.raster.actions) || (s.valueMap && s.valueMap.actions) || GRID_ACTIONS[scenario] || null });
    const r = s.raster || {};
    // Said in the curves' unit (episodes for the ball and the window), the batch after it.
    const epb = s.config && s.config.training && s.config.training.episodes_per_batch;
    const at = r.iteration !== undefined ? `iteration ${r.iteration}`
      : r.episode !== undefined ? `episode ${r.episode}${r.batch !== undefined ? ` of batch ${r.batch}` : ''}`
      : r.batch !== undefined && epb > 0 ? `episodes ${(r.batch - 1) * epb + 1}–${r.batch * epb}, batch ${r.batch}`
      : r.batch !== undefined ? `batch ${r.batch}` : '';
    setText($('#raster-info'), at ? `(${at}${r.state !== undefined ? `, state ${r.state}` : ''}, ${(r.spikes || []).length} spikes)` : '');
  }

  valueMap(s) {
    $('#value-panel').hidden = !s.valueMap;
    if (!s.valueMap) return;
    const g = s.config && s.config.gridworld;
    const start = g && Number.isInteger(g.start_row) && g.start_row >= 0 ? [g.start_row, g.start_col] : null;
    drawValueMap($('#value-map'), s.valueMap, start);
    setText($('#value-info'), `(${s.valueMapNote})`);
  }

  histogram(s) {
    const fromEpisodes = s.episodeDecisionsMs.length > 0;
    const values = fromEpisodes ? s.episodeDecisionsMs : s.rasterDecisionsMs;
    drawHistogram($('#hist'), values, { xTitle: fromEpisodes ? 'mean decision time per episode (ms)' : 'first actor spike (ms)' });
    setText($('#hist-info'), values.length ? `(${values.length} ${fromEpisodes ? 'episodes' : 'sampled decisions'})` : '');
  }

  episode(s) {
    const d = s.episode;
    const hasFrame = s.raster && s.raster.frame;
    if (!d && !hasFrame) return;
    $('#episode-panel').hidden = false;
    // The ball's frame is its input events; the window's is the camera image
    // the sampled decision was taken on.
    const image = hasFrame && Boolean(s.raster.frame.png_base64);
    const view = $('#episode-view');
    if (hasFrame) {
      if (image) {
        view.dataset.events = '0';
        drawCamera(view, s.raster.frame, null);
        view.setAttribute('aria-label', 'camera image of the sampled decision');
      } else {
        delete view.dataset.image;
        drawEventFrame(view, s.raster);
        view.setAttribute('aria-label', 'input events of the sampled decision');
      }
      const size = `${s.raster.frame.width}×${s.raster.frame.height}`;
      setText($('#episode-info'), image ? `(camera image of the sampled decision, ${size})`
        : `(the ${view.dataset.events} input events of the sampled decision, ${size})`);
    }
    view.hidden = !hasFrame;
    $('#polarity').hidden = !hasFrame || image;
    kv($('#episode-fields'), Object.entries(d || {}).filter(([, v]) => typeof v !== 'object'),
      v => (typeof v === 'number' ? formatNumber(v) : String(v)));
  }

  flight(s) {
    const f = s.flight;
    $('#flight-panel').hidden = !f;
    if (!f) return;
    const pts = f.trajectory.map(p => [p[1], p[2], p[3]]);
    const rects = [];
    const win = f.window;
    if (win && Array.isArray(win.center)) {
      const [cx, cy, cz] = win.center, half = (win.side_m || 1) / 2;
      const wx = win.wall_x_m ?? cx;
      rects.push({ color: '#d55e00', a: [cy - half, cy + half], b: [cz - half, cz + half], view: 'front' });
      rects.push({ color: '#d55e00', a: [wx - 0.02, wx + 0.02], b: [cz - half, cz + half], view: 'side' });
      rects.push({ color: '#d55e00', a: [wx - 0.02, wx + 0.02], b: [cy - half, cy + half], view: 'top' });
    }
    const paths = [{ label: 'UAV', color: PALETTE[0], points: pts }];
    const end = pts[pts.length - 1];
    drawProjection($('#flight-side'), paths, { axes: [0, 2], names: ['x', 'z'], rects: rects.filter(r => r.view === 'side'), marks: [{ color: PALETTE[0], p: end }] });
    drawProjection($('#flight-top'), paths, { axes: [0, 1], names: ['x', 'y'], rects: rects.filter(r => r.view === 'top'), marks: [{ color: PALETTE[0], p: end }] });
    const fields = Object.entries(f).filter(([, v]) => typeof v !== 'object');
    setText($('#flight-info'), `(${fields.map(([k, v]) => `${k} ${typeof v === 'number' ? formatNumber(v) : v}`).join(', ')})`);
  }

  camera(s) {
    const c = s.camera;
    const last = s.decisions.length ? s.decisions[s.decisions.length - 1] : null;
    $('#camera-panel').hidden = !c && !last;
    if (c) drawCamera($('#camera'), c.camera, c.detected);
    const rows = s.decisions.slice(-8).reverse().map(d => el('tr', {},
      el('td', { text: formatNumber(d.t_ms) }), el('td', { text: JSON.stringify(d.state) }), el('td', { text: JSON.stringify(d.true_state) }),
      el('td', { text: String(d.action) }), el('td', { text: formatNumber(d.confidence) })));
    $('#decisions tbody').replaceChildren(...rows);
    setText($('#camera-info'), c ? (c.detected ? '(window detected, outlined)' : '(no window detected)') : '');
  }
}

// ------------------------------------------------------------------ compare view

export class CompareView {
  constructor() { this.charts = new Map(); }

  // runs: [{id, run, config, rows, unit}] (in the URL's order); missing: ids not found.
  render(runs, missing) {
    this.charts.clear();
    const diff = configDiff(runs.map(r => r.config || {}));
    const labels = runs.map((r, i) => legendLabel(r.id, r.run && r.run.seed, diff.filter(d => d.path !== 'seed'), i));
    setText($('#compare-title'), `Compare ${runs.length} runs`);
    setText($('#compare-missing'), missing.length ? `not found: ${missing.join(', ')}` : '');
    $('#compare-legend').replaceChildren(...runs.map((r, i) => el('li', { 'data-run': r.id },
      el('span', { class: `sw${dashOf(i).length ? ' dashed' : ''}`, style: `background:${colorOf(i)}` }),
      el('a', { href: `#/runs/${encodeURIComponent(r.id)}`, text: r.id }), ` ${labels[i].slice(r.id.length)}`)));
    // Config diff: only the fields that differ (seed included).
    const seeds = runs.map(r => r.run && r.run.seed);
    const rows = diff.slice();
    if (new Set(seeds).size > 1 && !rows.some(d => d.path === 'seed')) rows.unshift({ path: 'seed', values: seeds });
    const head = el('tr', {}, el('th', { scope: 'col', text: 'field' }), ...runs.map((r, i) => el('th', { scope: 'col' },
      el('span', { class: 'sw', style: `background:${colorOf(i)}` }), r.id)));
    $('#compare-diff thead').replaceChildren(head);
    $('#compare-diff tbody').replaceChildren(...(rows.length ? rows : [{ path: '(no field differs)', values: [] }]).map(d => el('tr', { 'data-path': d.path },
      el('th', { scope: 'row' }, el('code', { text: d.path })), ...d.values.map(v => el('td', { text: formatValue(v) })))));
    // Summaries side by side.
    const keys = [...new Set(runs.flatMap(r => summaryOf(r).map(([k]) => k)))];
    $('#compare-summary thead').replaceChildren(head.cloneNode(true));
    $('#compare-summary tbody').replaceChildren(...keys.map(k => el('tr', {}, el('th', { scope: 'row' }, el('code', { text: k })),
      ...runs.map(r => { const e = summaryOf(r).find(([kk]) => kk === k); return el('td', { text: e ? (typeof e[1] === 'number' ? formatNumber(e[1]) : String(e[1])) : '–' }); }))));
    // Every metric's curves overlaid.
    const columns = [];
    for (const r of runs) for (const c of r.columns) if (!columns.includes(c)) columns.push(c);
    const box = $('#compare-curves');
    box.replaceChildren();
    const unit = runs[0] ? runs[0].unit : 'unit';
    for (const col of columns) {
      const c = new ChartPanel(col, runs.every(r => r.unit === unit) ? unit : 'unit');
      this.charts.set(col, c);
      box.append(c.fig);
      c.set(runs.map((r, i) => ({ label: r.id, color: colorOf(i), dash: dashOf(i), rows: r.rows, value: row => plotValue(col, row[col]) })));
    }
    $('#compare-csv').href = `api/v1/runs/metrics?ids=${runs.map(r => encodeURIComponent(r.id)).join(',')}&format=csv`;
    $('#compare-csv').download = 'runs.metrics.csv';
    $('#compare-link').href = compareHash(runs.map(r => r.id));
  }

  redraw() { for (const c of this.charts.values()) c.draw(); }
}
