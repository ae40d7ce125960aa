// The dashboard's state, as pure functions: no DOM, no network, no clock.
// `reduceRun(state, message)` folds a run's stream messages (and the REST
// answers about it) into a new state object; the rest are the small pure
// helpers the views share (routes, config diffs, form input, runs list).
// tests/web/state_test.mjs drives all of it in node.

export const ACTIVE = new Set(['queued', 'running', 'stopping']);
export const RESUMABLE = new Set(['stopped', 'interrupted', 'failed']);
// Counters and clocks, not curves.
export const NOT_CURVES = new Set(['unit', 'iteration', 'batch', 'episodes', 'episode', 'wall_s', 'units_done']);
// Curves shown first, in this order, when a scenario's rows carry them.
const PREFERRED = ['return', 'mean_return', 'validation_score', 'validation_return', 'validation_success_rate',
  'success_rate', 'eval_success_rate', 'latency', 'sigma_v', 'mean_decision_ms', 'eval_mean_decision_ms'];
// Columns that say "not measured in this unit" with -1 (never plotted as data).
const SPARSE = /^(eval_|validation_)|^(oracle_return|blind_best_return)$/;
// Reference levels drawn as horizontal lines on the return curves, not as curves.
export const REFERENCE_COLUMNS = ['oracle_return', 'blind_best_return'];
// Reference levels drawn as dashed lines on a ball run's charts: on the
// return charts the oracle's and the best blind plan's mean return on the
// validation throws (the rows' oracle_return, blind_best_return); on the
// score chart what the score means (score = (R - blind best) / (oracle -
// blind best): the oracle is 1, the best blind plan 0); on the success charts
// the oracle's success rate of the final evaluation (the summary's; the blind
// plans' success rate is not reported). [] for every other chart and scenario.
export function referenceLevels(column, rows, latest = null, summary = null) {
  const lastOf = k => {
    for (let i = rows.length - 1; i >= 0; --i) { const v = plotValue(k, rows[i][k]); if (Number.isFinite(v)) return v; }
    return plotValue(k, latest ? latest[k] : undefined);
  };
  const oracle = lastOf('oracle_return'), blind = lastOf('blind_best_return');
  if (/return/.test(column) && !REFERENCE_COLUMNS.includes(column)) {
    return [Number.isFinite(oracle) ? { key: 'oracle', label: 'oracle', y: oracle } : null,
      Number.isFinite(blind) ? { key: 'blind_best', label: 'blind best', y: blind } : null].filter(Boolean);
  }
  if (/score/.test(column) && Number.isFinite(oracle) && Number.isFinite(blind))
    return [{ key: 'oracle', label: 'oracle = 1', y: 1 }, { key: 'blind_best', label: 'blind best = 0', y: 0 }];
  const os = summary && typeof summary === 'object' ? summary.oracle_success_rate : undefined;
  if (/success_rate/.test(column) && typeof os === 'number' && Number.isFinite(os))
    return [{ key: 'oracle', label: 'oracle (final evaluation)', y: os }];
  return [];
}
// The most points a curve keeps (the server's snapshot keeps the same number).
export const CURVE_POINTS = 1000;
export const MAX_DECISIONS = 5000;
const MAX_DECISION_EVENTS = 200;

// A metric value as plotted: NaN for "not measured" and for non-numbers.
export function plotValue(column, v) {
  if (typeof v !== 'number' || !Number.isFinite(v)) return NaN;
  if (v === -1 && SPARSE.test(column)) return NaN;
  return v;
}

// The unit the scenario's budget counts ("iteration", "episode").
export function unitName(budget) {
  const key = Object.keys(budget || {})[0] || 'units';
  return key.replace(/s$/, '');
}

export function initialRun(id) {
  return {
    id,
    run: null,          // as GET /runs/{id}
    config: null,       // resolved config
    rows: [],           // curve rows, every `stride`-th unit
    stride: 1,
    columns: [],
    latest: null,       // newest metric row, whether or not on the curve
    raster: null,
    episode: null,      // latest `episode` event
    flight: null,       // latest episode with a trajectory (window)
    camera: null,       // latest decision with a camera image (window)
    decisions: [],      // latest `decision` events
    valueMap: null,
    valueMapNote: '',
    episodeDecisionsMs: [],  // decision times from episode events
    rasterDecisionsMs: [],   // first actor spike of each sampled raster
    stream: 'connecting',
    statusSeq: 0,       // counts run states taken from the stream
    deleted: false,
    missing: false,
    error: '',
  };
}

// Keeps the rows whose unit is a multiple of stride, newest last, at most
// CURVE_POINTS of them, halving the resolution when full: the same rule as
// the server's snapshot curve, so a live curve and a reloaded one match.
export function addCurveRows(rows, stride, incoming) {
  let out = rows;
  let last = out.length ? out[out.length - 1].unit : -Infinity;
  let copied = false;
  for (const r of incoming || []) {
    if (!r || typeof r.unit !== 'number' || !(r.unit > last)) continue;
    if (r.unit % stride !== 0) continue;
    if (!copied) { out = out.slice(); copied = true; }
    out.push(r);
    last = r.unit;
    if (out.length >= CURVE_POINTS) {
      stride *= 2;
      out = out.filter(x => x.unit % stride === 0);
    }
  }
  return { rows: out, stride };
}

function columnsOf(columns, rows) {
  const set = new Set(columns);
  for (const r of rows) for (const [k, v] of Object.entries(r))
    if (typeof v === 'number' && !NOT_CURVES.has(k) && !REFERENCE_COLUMNS.includes(k)) set.add(k);
  if (set.size === columns.length) return columns;
  const rank = c => { const i = PREFERRED.indexOf(c); return i < 0 ? 1e3 : i; };
  return [...set].sort((a, b) => rank(a) - rank(b));
}

function firstActorSpikeMs(r) {
  const out = (r.layer_sizes || []).length - 1;
  let first = Infinity;
  for (const [layer, neuron, t] of r.spikes || []) if (layer === out && neuron >= (r.critic_neurons || 0)) first = Math.min(first, t);
  return first;
}

const bounded = (list, more, max) => {
  const out = list.concat(more);
  return out.length > max ? out.slice(out.length - max) : out;
};

function withRaster(s, r) {
  if (!r) return s;
  const first = firstActorSpikeMs(r);
  return { ...s, raster: r, rasterDecisionsMs: Number.isFinite(first) ? bounded(s.rasterDecisionsMs, [first], MAX_DECISIONS) : s.rasterDecisionsMs };
}

function withEpisode(s, d) {
  if (!d) return s;
  const times = [];
  for (const [k, v] of Object.entries(d))
    if (/decision.*ms/.test(k)) for (const x of Array.isArray(v) ? v : [v]) if (Number.isFinite(x) && x > 0) times.push(x);
  const next = { ...s, episode: d, episodeDecisionsMs: times.length ? bounded(s.episodeDecisionsMs, times, MAX_DECISIONS) : s.episodeDecisionsMs };
  if (Array.isArray(d.trajectory) && d.trajectory.length) next.flight = d;
  return next;
}

function withDecision(s, d) {
  if (!d) return s;
  const next = { ...s, decisions: bounded(s.decisions, [d], MAX_DECISION_EVENTS) };
  if (d.camera && d.camera.png_base64) next.camera = d;
  return next;
}

// The newest metric row also moves the run's progress (the header and the
// summary follow the stream, not only status changes).
function withLatest(s, rows) {
  const last = rows && rows.length ? rows[rows.length - 1] : null;
  if (!last || (s.latest && !(last.unit > s.latest.unit))) return s;
  const next = { ...s, latest: last };
  if (s.run && s.run.progress) {
    const done = Math.max(s.run.progress.units_done || 0, (last.unit || 0) + 1);
    const total = s.run.progress.units_total || 0;
    const capped = total > 0 ? Math.min(done, total) : done;
    next.run = { ...s.run, latest_metrics: last,
      progress: { ...s.run.progress, units_done: capped, fraction: total > 0 ? capped / total : 0 } };
  }
  return next;
}

// A run as told by REST (GET /runs/{id}, the runs list, an action's answer).
// `seq` is the state's statusSeq when the request was sent: a status the
// stream has since replaced is older than the stream's and is not taken.
function withRestRun(s, run, seq) {
  if (!run) return s;
  if (s.run && run.status !== s.run.status && seq !== undefined && seq !== s.statusSeq) return s;
  if (s.run && run.status === s.run.status) {
    const done = Math.max(run.progress?.units_done || 0, s.run.progress?.units_done || 0);
    const total = run.progress?.units_total || 0;
    return { ...s, run: { ...run, progress: { ...run.progress, units_done: done, fraction: total > 0 ? done / total : 0 } } };
  }
  return { ...s, run };
}

export function reduceRun(s, m) {
  switch (m.type) {
    case 'snapshot': {
      // A reconnect (or a Resume) sends a new snapshot: keep what the views
      // already show that the snapshot does not carry.
      const stride = Math.max(1, m.curve_stride || 1);
      const curve = addCurveRows([], stride, m.curve || []);
      let next = { ...s, config: m.config ?? s.config, run: m.run ?? s.run, rows: curve.rows, stride: curve.stride,
        columns: columnsOf(s.columns, curve.rows), latest: null, statusSeq: s.statusSeq + 1, stream: 'live', missing: false };
      next = withLatest(next, m.run && m.run.latest_metrics ? [m.run.latest_metrics] : curve.rows);
      if (m.run) next.run = m.run;
      if (m.raster) next = withRaster(next, m.raster);
      if (m.episode) next = withEpisode(next, m.episode);
      if (m.decision) next = withDecision(next, m.decision);
      if (m.value_map) next = { ...next, valueMap: m.value_map, valueMapNote: 'last streamed' };
      if (Array.isArray(m.decision_ms) && m.decision_ms.length && !next.episodeDecisionsMs.length)
        next = { ...next, episodeDecisionsMs: m.decision_ms.slice(-MAX_DECISIONS) };
      return next;
    }
    case 'metrics': {
      const stride = Math.max(s.stride, m.curve_stride || 1);
      const rows = stride > s.stride ? s.rows.filter(r => r.unit % stride === 0) : s.rows;
      const curve = addCurveRows(rows, stride, m.rows);
      return withLatest({ ...s, rows: curve.rows, stride: curve.stride, columns: columnsOf(s.columns, curve.rows) }, m.rows);
    }
    case 'status': return { ...s, run: m.run || s.run, statusSeq: s.statusSeq + 1 };
    case 'value_map': return { ...s, valueMap: m.data, valueMapNote: `after ${s.latest ? `unit ${s.latest.unit}` : 'the start'}` };
    case 'raster': return withRaster(s, m.data);
    case 'episode': return withEpisode(s, m.data);
    case 'decision': return withDecision(s, m.data);
    case 'deleted': return { ...s, deleted: true, stream: 'closed', error: `run ${s.id} was deleted` };
    // Local messages (not from the stream).
    case 'rest_run': return withRestRun(s, m.run, m.seq);
    case 'evaluated': return { ...s, valueMap: m.value_map, valueMapNote: `final, after unit ${m.units_done}` };
    case 'stream_state': return { ...s, stream: m.state };
    case 'missing': return { ...s, missing: true, stream: 'closed', error: `run ${s.id} does not exist (any more)` };
    case 'error': return { ...s, error: m.error };
    default: return s;  // iteration rows arrive as metrics too; other types are for other clients
  }
}

// Summary shown under the run: the final summary when there is one, else
// the newest metric row (minus -1 placeholders).
export function summaryOf(s) {
  const run = s.run || {};
  const src = run.summary && typeof run.summary === 'object' ? run.summary : (s.latest || run.latest_metrics || {});
  return Object.entries(src).filter(([k, v]) => (typeof v !== 'object' || v === null) && !(typeof v === 'number' && Number.isNaN(plotValue(k, v))));
}

// ------------------------------------------------------------------ routes

// '#/runs/ID' | '#/compare?runs=a,b' | '#/sweeps/ID' | anything else (home).
export function parseRoute(hash) {
  const h = (hash || '').replace(/^#/, '');
  let m = h.match(/^\/runs\/([^/?]+)$/);
  if (m) return { view: 'run', id: decodeURIComponent(m[1]) };
  m = h.match(/^\/runs\/([^/?]+)\/replay(?:\?n=(\d+))?$/);
  if (m) return { view: 'replay', id: decodeURIComponent(m[1]), n: m[2] === undefined ? null : Number(m[2]) };
  m = h.match(/^\/compare(?:\?(.*))?$/);
  if (m) {
    const params = new URLSearchParams(m[1] || '');
    const ids = (params.get('runs') || '').split(',').map(x => x.trim()).filter(Boolean);
    return { view: 'compare', ids: [...new Set(ids)] };
  }
  m = h.match(/^\/sweeps\/([^/?]+)$/);
  if (m) return { view: 'sweep', id: decodeURIComponent(m[1]) };
  return { view: 'home' };
}

export function compareHash(ids) {
  return `#/compare?runs=${ids.map(encodeURIComponent).join(',')}`;
}

// With runs present and none selected: the newest running run, else the newest.
export function landingRun(runs) {
  const byNewest = [...(runs || [])].sort((a, b) => (a.created_at < b.created_at ? 1 : a.created_at > b.created_at ? -1 : (a.id < b.id ? 1 : -1)));
  return (byNewest.find(r => r.status === 'running') || byNewest[0] || null)?.id ?? null;
}

// ------------------------------------------------------------------ configs

// Every leaf of a nested object as [path, value].
export function leaves(obj, prefix = '') {
  const out = [];
  for (const [k, v] of Object.entries(obj || {})) {
    const path = prefix ? `${prefix}.${k}` : k;
    if (v && typeof v === 'object' && !Array.isArray(v)) out.push(...leaves(v, path));
    else out.push([path, v]);
  }
  return out;
}

export function getPath(obj, path) { return path.split('.').reduce((o, k) => (o == null ? undefined : o[k]), obj); }

// A copy of obj with path set to value.
export function setPath(obj, path, value) {
  const [k, ...rest] = path.split('.');
  const o = obj && typeof obj === 'object' ? obj : {};
  return { ...o, [k]: rest.length ? setPath(o[k], rest.join('.'), value) : value };
}

// The parts of `edited` that differ from `defaults` (a request carries overrides only).
export function overrides(edited, defaults) {
  const out = {};
  for (const [k, v] of Object.entries(edited || {})) {
    const d = defaults ? defaults[k] : undefined;
    if (v && typeof v === 'object' && !Array.isArray(v) && d && typeof d === 'object' && !Array.isArray(d)) {
      const sub = overrides(v, d);
      if (Object.keys(sub).length) out[k] = sub;
    } else if (JSON.stringify(v) !== JSON.stringify(d)) {
      out[k] = v;
    }
  }
  return out;
}

// The fields whose values differ between configs: [{path, values: [per config]}],
// in path order. Missing fields are undefined.
export function configDiff(configs) {
  const paths = new Set();
  const flat = configs.map(c => new Map(leaves(c)));
  for (const f of flat) for (const p of f.keys()) paths.add(p);
  const out = [];
  for (const p of [...paths].sort()) {
    const values = flat.map(f => f.get(p));
    if (new Set(values.map(v => JSON.stringify(v))).size > 1) out.push({ path: p, values });
  }
  return out;
}

// A run's label in a legend: its id, its seed and the fields that set it apart.
export function legendLabel(id, seed, diff, index) {
  const parts = diff.map(d => `${d.path.split('.').pop()}=${formatValue(d.values[index])}`);
  return `${id}${seed !== undefined ? ` seed ${seed}` : ''}${parts.length ? ` · ${parts.join(', ')}` : ''}`;
}

export function formatValue(v) {
  if (v === undefined) return '–';
  if (typeof v === 'number') return Number.isInteger(v) ? String(v) : String(Number(v.toPrecision(4)));
  return typeof v === 'string' ? v : JSON.stringify(v);
}

// ------------------------------------------------------------------ form

// Parses a form field against its default's type. Returns {value} or {error}.
export function parseField(text, defaultValue, { min, integer } = {}) {
  if (typeof defaultValue === 'boolean') return { value: Boolean(text) };
  if (typeof defaultValue === 'string') return { value: String(text) };
  const t = String(text).trim();
  if (t === '') return { error: 'is required (a number)' };
  if (!/^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$/.test(t)) return { error: `must be a number (got "${t}")` };
  const v = Number(t);
  const isInt = integer ?? Number.isInteger(defaultValue);
  if (isInt && !Number.isInteger(v)) return { error: `must be a whole number (got ${t})` };
  if (min !== undefined && v < min) return { error: `must be at least ${min} (got ${t})` };
  return { value: v };
}

// The unit of a field from its name's suffix (`tau0_ms` -> "ms").
export function fieldUnit(path) {
  const m = path.match(/_(ms|s|m|kg|deg|hz|px|mps|m_s|rad)$/i);
  return m ? m[1] : '';
}

// ------------------------------------------------------------------ runs list

// The main result of a run: its summary's (or latest row's) first known metric.
const RESULT_KEYS = ['validation_score', 'validation_success_rate', 'success_rate', 'eval_success_rate', 'latency_final', 'mean_return', 'return', 'latency'];
export function runResult(run) {
  const src = (run.summary && typeof run.summary === 'object' ? run.summary : null) || run.latest_metrics || {};
  for (const k of RESULT_KEYS) {
    const v = plotValue(k, src[k]);
    if (Number.isFinite(v)) return { key: k, value: v };
  }
  return null;
}

// The request's config overrides of a run as "name=value" (leaf names).
export function runParams(run) {
  const cfg = run.request && run.request.config ? run.request.config : run.config_overrides || {};
  return leaves(cfg).map(([p, v]) => `${p.split('.').pop()}=${formatValue(v)}`).join(', ');
}

export function filterSortRuns(runs, { scenario = '', status = '', text = '', sort = 'created_at', desc = true } = {}) {
  const needle = text.trim().toLowerCase();
  const key = r => {
    if (sort === 'result') { const x = runResult(r); return x ? x.value : -Infinity; }
    if (sort === 'progress') return r.progress?.fraction ?? 0;
    if (sort === 'seed') return r.seed ?? 0;
    return r[sort] ?? '';
  };
  const out = (runs || []).filter(r => (!scenario || r.scenario === scenario) && (!status || r.status === status) &&
    (!needle || `${r.id} ${r.scenario} ${runParams(r)} seed ${r.seed}`.toLowerCase().includes(needle)));
  out.sort((a, b) => {
    const ka = key(a), kb = key(b);
    const c = ka < kb ? -1 : ka > kb ? 1 : (a.id < b.id ? -1 : a.id > b.id ? 1 : 0);
    return desc ? -c : c;
  });
  return out;
}

// ------------------------------------------------------------------ sweeps

// A sweep's results table: one row per run, the varied fields and the
// summary metrics as columns. `sweep` as GET /sweeps/{id}.
export function sweepTable(sweep) {
  // The grid as the record keeps it ([{field, values}]) or as a request ({field: values}).
  const fields = Array.isArray(sweep.grid) ? sweep.grid.map(a => a.field) : Object.keys(sweep.grid || {});
  if ((sweep.seeds || []).length > 1) fields.push('seed');
  const metrics = new Set();
  for (const r of sweep.table || []) for (const [k, v] of Object.entries(r.summary || {})) if (typeof v === 'number' && !Number.isNaN(plotValue(k, v))) metrics.add(k);
  const rows = (sweep.table || []).map(r => ({ run: r.run, status: r.status, values: { ...(r.point || {}), seed: r.seed, ...(r.summary || {}) } }));
  return { fields, metrics: [...metrics], rows };
}

export function sortRows(rows, column, desc) {
  const out = rows.slice();
  out.sort((a, b) => {
    const x = a.values[column], y = b.values[column];
    const ux = x === undefined || x === null, uy = y === undefined || y === null;
    if (ux !== uy) return ux ? 1 : -1;
    const c = x < y ? -1 : x > y ? 1 : (a.run < b.run ? -1 : 1);
    return desc ? -c : c;
  });
  return out;
}
