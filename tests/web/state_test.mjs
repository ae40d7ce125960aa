// Unit tests of the dashboard's pure modules (web/js/state.js, series.js) in
// node, without a browser: the run-state reducer over stream messages, the
// one curve decimation, form input, routes, config diffs, the runs list,
// sweeps, and the chart helpers and palette checks.
//   node --test tests/web/state_test.mjs
import test from 'node:test';
import assert from 'node:assert/strict';
import {
  initialRun, reduceRun, addCurveRows, CURVE_POINTS, plotValue, parseField, parseRoute, compareHash, landingRun,
  configDiff, overrides, setPath, filterSortRuns, runResult, runParams, sweepTable, sortRows, summaryOf, unitName, legendLabel, referenceLevels,
} from '../../web/js/state.js';
import { ema, decimate, columnSpans, bestIndex, contrast, deuteranopeDistance, PALETTE, LAYER_COLORS, logTicks } from '../../web/js/series.js';

const run = (status, done, total = 100, extra = {}) => ({ id: 'r1', scenario: 'gridworld', seed: 1, status,
  updated_at: '2026-01-01T00:00:00Z', progress: { units_done: done, units_total: total, fraction: done / total }, ...extra });
const rows = (from, to, f = u => ({ unit: u, return: u / 10 })) => Array.from({ length: to - from }, (_, i) => f(from + i));

// The server's snapshot curve (server/http run manager, AddCurveRow): every
// stride-th unit, halving the resolution when full.
function serverCurve(all) {
  let stride = 1, curve = [];
  for (const r of all) {
    if (r.unit % stride !== 0) continue;
    curve.push(r);
    if (curve.length >= CURVE_POINTS) { stride *= 2; curve = curve.filter(x => x.unit % stride === 0); }
  }
  return { curve, stride };
}

test('the header follows the stream while a run trains, not only status changes', () => {
  let s = reduceRun(initialRun('r1'), { type: 'snapshot', run: run('running', 10), config: {}, curve: rows(0, 10) });
  assert.equal(s.run.progress.units_done, 10);
  s = reduceRun(s, { type: 'metrics', rows: rows(10, 60) });
  assert.equal(s.run.progress.units_done, 60);
  assert.equal(s.run.progress.fraction, 0.6);
  assert.equal(s.latest.unit, 59);
  assert.deepEqual(summaryOf(s).find(([k]) => k === 'return'), ['return', 5.9]);
  // The runs list (REST) brings ETA and rate; an older count never moves progress back.
  s = reduceRun(s, { type: 'rest_run', run: run('running', 40, 100, { eta_s: 12 }), seq: s.statusSeq });
  assert.equal(s.run.progress.units_done, 60);
  assert.equal(s.run.eta_s, 12);
});

test('after Resume the header moves on (a new snapshot, then rows)', () => {
  let s = reduceRun(initialRun('r1'), { type: 'snapshot', run: run('stopped', 30), config: {}, curve: rows(0, 30) });
  s = reduceRun(s, { type: 'status', run: run('running', 30) });
  s = reduceRun(s, { type: 'metrics', rows: rows(30, 45) });
  assert.equal(s.run.status, 'running');
  assert.equal(s.run.progress.units_done, 45);
});

test('a REST answer older than the stream does not undo the stream\'s status', () => {
  let s = reduceRun(initialRun('r1'), { type: 'snapshot', run: run('stopped', 30), config: {}, curve: [] });
  const seq = s.statusSeq;  // resume requested here
  s = reduceRun(s, { type: 'status', run: run('running', 30) });
  s = reduceRun(s, { type: 'status', run: run('succeeded', 100) });
  s = reduceRun(s, { type: 'rest_run', run: run('running', 31), seq });  // the 202, late
  assert.equal(s.run.status, 'succeeded');
});

test('one decimation: live rows give the same curve as a reloaded snapshot', () => {
  const all = rows(0, 5000, u => ({ unit: u, return: Math.sin(u) }));
  const server = serverCurve(all);
  // Live: batches of rows (all those on the curve, as the stream sends them) from the start.
  let live = reduceRun(initialRun('r1'), { type: 'snapshot', run: run('running', 0, 5000), config: {}, curve: [], curve_stride: 1 });
  for (let i = 0; i < all.length; i += 37) live = reduceRun(live, { type: 'metrics', rows: all.slice(i, i + 37) });
  // Reloaded: the server's snapshot.
  const reloaded = reduceRun(initialRun('r1'), { type: 'snapshot', run: run('running', 5000, 5000), config: {}, curve: server.curve, curve_stride: server.stride });
  assert.equal(live.stride, server.stride);
  assert.deepEqual(live.rows.map(r => r.unit), reloaded.rows.map(r => r.unit));
  assert.ok(live.rows.length < CURVE_POINTS && live.rows.length > CURVE_POINTS / 2);
  // A reload mid-run, then live rows: still the same curve at the end.
  const mid = serverCurve(all.slice(0, 2345));
  let resumed = reduceRun(initialRun('r1'), { type: 'snapshot', run: run('running', 2345, 5000), config: {}, curve: mid.curve, curve_stride: mid.stride });
  for (let i = 2345; i < all.length; i += 20) resumed = reduceRun(resumed, { type: 'metrics', rows: all.slice(i, i + 20), curve_stride: resumed.stride });
  assert.deepEqual(resumed.rows.map(r => r.unit), reloaded.rows.map(r => r.unit));
});

test('addCurveRows keeps units increasing and skips repeats', () => {
  const a = addCurveRows([], 1, [{ unit: 0 }, { unit: 1 }, { unit: 1 }, { unit: 0 }, { unit: 2 }]);
  assert.deepEqual(a.rows.map(r => r.unit), [0, 1, 2]);
  assert.equal(addCurveRows([], 4, rows(0, 10)).rows.length, 3);
});

test('-1 placeholders are not data; a real -1 return is', () => {
  for (const c of ['validation_success_rate', 'validation_score', 'validation_return', 'eval_success_rate', 'oracle_return', 'blind_best_return'])
    assert.ok(Number.isNaN(plotValue(c, -1)), c);
  assert.equal(plotValue('return', -1), -1);
  assert.equal(plotValue('validation_score', 0.5), 0.5);
  assert.ok(Number.isNaN(plotValue('return', 'x')));
  const s = reduceRun(initialRun('r1'), { type: 'snapshot', run: run('running', 1), config: {}, curve: [{ unit: 0, validation_success_rate: -1, return: 2 }] });
  assert.equal(summaryOf(s).find(([k]) => k === 'validation_success_rate'), undefined);
});

test('reference levels are not curves', () => {
  const s = reduceRun(initialRun('r1'), { type: 'snapshot', run: run('running', 1), config: {}, curve: [{ unit: 0, return: 1, oracle_return: 3, blind_best_return: 2 }] });
  assert.deepEqual(s.columns, ['return']);
});

test('a new snapshot keeps the raster, histogram and episode; a snapshot may bring them', () => {
  const raster = { layers: ['input', 'output'], layer_sizes: [3, 6], critic_neurons: 2, spikes: [[0, 1, 2], [1, 3, 17], [1, 0, 5]] };
  let s = reduceRun(initialRun('r1'), { type: 'snapshot', run: run('running', 1), config: {}, curve: [] });
  s = reduceRun(s, { type: 'raster', data: raster });
  s = reduceRun(s, { type: 'episode', data: { episode: 3, mean_decision_ms: 21 } });
  assert.deepEqual(s.rasterDecisionsMs, [17]);
  s = reduceRun(s, { type: 'snapshot', run: run('running', 2), config: {}, curve: [] });  // Resume / reconnect
  assert.equal(s.raster, raster);
  assert.deepEqual(s.episodeDecisionsMs, [21]);
  assert.equal(s.episode.episode, 3);
  const fresh = reduceRun(initialRun('r2'), { type: 'snapshot', run: run('succeeded', 100), config: {}, curve: [], raster,
    episode: { episode: 9, trajectory: [[0, 0, 0, 1]] }, decision: { t_ms: 5, camera: { width: 2, height: 2, png_base64: 'x' } }, decision_ms: [20, 22] });
  assert.equal(fresh.raster, raster);
  assert.equal(fresh.flight.episode, 9);
  assert.equal(fresh.camera.t_ms, 5);
  assert.deepEqual(fresh.episodeDecisionsMs, [20, 22]);
});

test('window events: the sampled flight and the camera decision are kept', () => {
  let s = initialRun('w');
  s = reduceRun(s, { type: 'episode', data: { episode: 1, trajectory: [[0, 0, 0, 1], [10, 1, 0, 1]], window: { center: [4, 0, 2], side_m: 1, wall_x_m: 4 } } });
  s = reduceRun(s, { type: 'episode', data: { episode: 2 } });  // not sampled: no trajectory
  assert.equal(s.flight.episode, 1);
  s = reduceRun(s, { type: 'decision', data: { t_ms: 1, state: [1, 1], true_state: [1, 2], action: 'up', confidence: 0.8, camera: { width: 4, height: 3, png_base64: 'AA' }, detected: null } });
  s = reduceRun(s, { type: 'decision', data: { t_ms: 2, state: [1, 1], true_state: [1, 1], action: 'left', confidence: 0.9 } });
  assert.equal(s.camera.t_ms, 1);
  assert.equal(s.decisions.length, 2);
});

test('form input: numbers are checked, not coerced', () => {
  assert.match(parseField('abc', 0.05).error, /must be a number/);
  assert.match(parseField('', 0.05).error, /required/);
  assert.match(parseField('0', 1, { min: 1, integer: true }).error, /at least 1/);
  assert.match(parseField('2.5', 4000, { min: 1 }).error, /whole number/);
  assert.deepEqual(parseField('1e3', 4000, { min: 1 }), { value: 1000 });
  assert.deepEqual(parseField(' -5 ', 150), { value: -5 });
  assert.deepEqual(parseField('ann', 'snn'), { value: 'ann' });
});

test('routes and compare links', () => {
  assert.deepEqual(parseRoute('#/runs/a%2Fb'), { view: 'run', id: 'a/b' });
  assert.deepEqual(parseRoute('#/compare?runs=a,b,c'), { view: 'compare', ids: ['a', 'b', 'c'] });
  assert.deepEqual(parseRoute(compareHash(['x', 'y', 'x'])), { view: 'compare', ids: ['x', 'y'] });
  assert.deepEqual(parseRoute('#/sweeps/s1'), { view: 'sweep', id: 's1' });
  assert.deepEqual(parseRoute('#/runs/r/replay?n=3'), { view: 'replay', id: 'r', n: 3 });
  assert.deepEqual(parseRoute(''), { view: 'home' });
});

test('landing: the newest running run, else the newest', () => {
  const rs = [{ id: 'a', status: 'succeeded', created_at: '3' }, { id: 'b', status: 'running', created_at: '2' }, { id: 'c', status: 'running', created_at: '1' }];
  assert.equal(landingRun(rs), 'b');
  assert.equal(landingRun(rs.map(r => ({ ...r, status: 'stopped' }))), 'a');
  assert.equal(landingRun([]), null);
});

test('config diff shows only the fields that differ', () => {
  const a = { agent: { gamma: 0.9, alpha: 0.05 }, method: 'spikefly' };
  const b = { agent: { gamma: 0.8, alpha: 0.05 }, method: 'spikefly' };
  const c = { agent: { gamma: 0.9, alpha: 0.05 }, method: 'reference', extra: 1 };
  assert.deepEqual(configDiff([a, b, c]), [
    { path: 'agent.gamma', values: [0.9, 0.8, 0.9] }, { path: 'extra', values: [undefined, undefined, 1] },
    { path: 'method', values: ['spikefly', 'spikefly', 'reference'] }]);
  assert.equal(legendLabel('r2', 4, configDiff([a, b]), 1), 'r2 seed 4 · gamma=0.8');
  assert.deepEqual(overrides(setPath(a, 'agent.gamma', 0.7), a), { agent: { gamma: 0.7 } });
  assert.deepEqual(a.agent.gamma, 0.9);  // setPath copies
});

test('runs list: filter by scenario and status, sort by seed and result', () => {
  const rs = [
    { id: 'a', scenario: 'ball', status: 'running', seed: 3, created_at: '1', request: { config: { snn: { alpha: 0.1 } } }, summary: { success_rate: 0.5 } },
    { id: 'b', scenario: 'ball', status: 'succeeded', seed: 1, created_at: '2', summary: { success_rate: 0.9 } },
    { id: 'c', scenario: 'gridworld', status: 'succeeded', seed: 2, created_at: '3', latest_metrics: { latency: 0 } },
  ];
  assert.deepEqual(filterSortRuns(rs, { scenario: 'ball' }).map(r => r.id), ['b', 'a']);
  assert.deepEqual(filterSortRuns(rs, { status: 'succeeded', sort: 'seed', desc: false }).map(r => r.id), ['b', 'c']);
  assert.deepEqual(filterSortRuns(rs, { scenario: 'ball', sort: 'result' }).map(r => r.id), ['b', 'a']);
  assert.deepEqual(filterSortRuns(rs, { text: 'alpha=0.1' }).map(r => r.id), ['a']);
  assert.equal(runParams(rs[0]), 'alpha=0.1');
  assert.deepEqual(runResult(rs[2]), { key: 'latency', value: 0 });
  assert.equal(unitName({ episodes: 4000 }), 'episode');
});

test('sweep table: varied fields and summary metrics, sortable', () => {
  const sw = { grid: { 'snn.alpha': [0.1, 0.2] }, seeds: [1, 2], table: [
    { run: 'a', seed: 1, point: { 'snn.alpha': 0.1 }, status: 'succeeded', summary: { success_rate: 0.4, validation_score: -1 } },
    { run: 'b', seed: 2, point: { 'snn.alpha': 0.2 }, status: 'succeeded', summary: { success_rate: 0.7 } },
    { run: 'c', seed: 1, point: { 'snn.alpha': 0.2 }, status: 'running', summary: null }] };
  const t = sweepTable(sw);
  assert.deepEqual(t.fields, ['snn.alpha', 'seed']);
  assert.deepEqual(t.metrics, ['success_rate']);
  assert.deepEqual(sortRows(t.rows, 'success_rate', true).map(r => r.run), ['b', 'a', 'c']);
  assert.deepEqual(sortRows(t.rows, 'success_rate', false).map(r => r.run), ['a', 'b', 'c']);
  assert.deepEqual(sweepTable({ ...sw, grid: [{ field: 'snn.alpha', values: [0.1, 0.2] }] }).fields, ['snn.alpha', 'seed']);
});

test('smoothing: EMA is debiased and skips gaps; best-so-far', () => {
  assert.deepEqual(ema([2, 2, 2], 0.9), [2, 2, 2]);
  const e = ema([0, NaN, 10], 0.5);
  assert.ok(Number.isNaN(e[1]) && e[2] > 0 && e[2] < 10);
  assert.equal(bestIndex([1, 5, NaN, 3], 'max'), 1);
  assert.equal(bestIndex([1, 5, NaN, 0.5], 'min'), 3);
});

test('decimation keeps every pixel column\'s extremes', () => {
  const n = 10000, pixels = 200;
  const px = Float64Array.from({ length: n }, (_, i) => i / n * pixels);
  const ys = Float64Array.from({ length: n }, (_, i) => Math.sin(i * 0.37) + (i === 5003 ? 9 : 0));
  const keep = decimate(px, ys, pixels);
  assert.ok(keep.length <= 4 * pixels && keep.length >= pixels);
  assert.ok(keep.includes(5003), 'the single spike is kept');
  for (let k = 1; k < keep.length; ++k) assert.ok(keep[k] > keep[k - 1]);
  for (let c = 0; c < pixels; ++c) {
    let lo = Infinity, hi = -Infinity, klo = Infinity, khi = -Infinity;
    for (let i = 0; i < n; ++i) if (Math.floor(px[i]) === c) { lo = Math.min(lo, ys[i]); hi = Math.max(hi, ys[i]); }
    for (const i of keep) if (Math.floor(px[i]) === c) { klo = Math.min(klo, ys[i]); khi = Math.max(khi, ys[i]); }
    assert.equal(klo, lo); assert.equal(khi, hi);
  }
  assert.equal(decimate(px.slice(0, 100), ys.slice(0, 100), pixels), null);
});

test('column spans cover every point and join neighbouring columns', () => {
  const n = 10000, cols = 200;
  const px = Float64Array.from({ length: n }, (_, i) => i / n * cols);
  const py = Float64Array.from({ length: n }, (_, i) => 50 + 40 * Math.sin(i * 0.37) + (i === 5003 ? -45 : 0));
  const { lo, hi } = columnSpans(px, py, cols);
  const mapped = columnSpans(Array.from(px, x => x / 2), Array.from(py, y => (y - 1) / 3), cols, { ax: 2, bx: 0, ay: 3, by: 1 });
  for (let c = 0; c < cols; ++c) assert.ok(Math.abs(mapped.lo[c] - lo[c]) < 1e-9 && Math.abs(mapped.hi[c] - hi[c]) < 1e-9, 'an affine map gives the same spans');
  for (let i = 0; i < n; ++i) {
    const c = Math.floor(px[i]);
    assert.ok(lo[c] <= py[i] && py[i] <= hi[c], `point ${i} inside column ${c}`);
  }
  assert.ok(lo[Math.floor(px[5003])] <= 5.01, 'the single spike is kept');
  // Sparse points (a log x axis' left end): the columns between two points are
  // filled along the segment, so the drawn line has no holes.
  const s = columnSpans([0.5, 10.5, NaN, 20.5, 30.5], [0, 100, 7, 50, 50], 40);
  for (let c = 0; c <= 10; ++c) assert.ok(s.hi[c] >= s.lo[c] && s.lo[c] <= c * 10 + 5 && s.hi[c] >= c * 10 - 5, `column ${c} on the ramp`);
  for (let c = 11; c < 20; ++c) assert.ok(s.lo[c] > s.hi[c], `column ${c} is in the gap`);
  for (let c = 20; c <= 30; ++c) assert.ok(s.lo[c] === 50 && s.hi[c] === 50);
  assert.ok(s.lo[35] > s.hi[35], 'no line after the last point');
  const lg = columnSpans([1, 10, 100, 0], [1, 1, 1, 5], 4, { ax: 1, bx: 0.5, ay: 1, by: 0, logX: true });
  const walk = Array.from({ length: 3000 }, (_, i) => Math.sin(i / 40) * 30 + (i % 7) * 3 + (i === 1500 ? NaN : 0));
  const xs = walk.map((_, i) => i / 15), m = { ax: 1, bx: 0, ay: 1, by: 0 };
  const inline = columnSpans(xs, walk, cols, { ...m, smooth: 0.9 }), apart = columnSpans(xs, ema(walk, 0.9), cols, m);
  for (let c = 0; c < cols; ++c) assert.ok((inline.lo[c] > inline.hi[c] && apart.lo[c] > apart.hi[c]) ||
    (Math.abs(inline.lo[c] - apart.lo[c]) < 1e-9 && Math.abs(inline.hi[c] - apart.hi[c]) < 1e-9), `smoothed on the way = spans of ema(), column ${c}`);
  assert.ok(lg.lo[0] === 1 && lg.hi[2] === 1 && lg.lo[3] > lg.hi[3], 'log x: decades one column apart; x <= 0 is left out');
});

test('reference levels: oracle and blind best on the return, score and success charts of a ball run', () => {
  const ball = [{ unit: 8, return: 0.1, validation_return: -1, oracle_return: -1, blind_best_return: -1 },
    { unit: 16, return: 0.4, validation_return: 0.39, oracle_return: 2.97, blind_best_return: 2.66, validation_score: -7.2 }];
  assert.deepEqual(referenceLevels('validation_return', ball).map(r => [r.key, r.y]), [['oracle', 2.97], ['blind_best', 2.66]]);
  assert.deepEqual(referenceLevels('return', ball).map(r => r.y), [2.97, 2.66]);
  assert.deepEqual(referenceLevels('validation_score', ball).map(r => r.y), [1, 0]);
  assert.deepEqual(referenceLevels('validation_success_rate', ball, null, { oracle_success_rate: 0.98 }).map(r => r.y), [0.98]);
  assert.deepEqual(referenceLevels('validation_success_rate', ball), [], 'no summary yet: no success level');
  assert.deepEqual(referenceLevels('oracle_return', ball), [], 'the level itself is not a chart');
  // Not measured yet (-1 everywhere) or another scenario: no lines.
  assert.deepEqual(referenceLevels('validation_return', ball.slice(0, 1)), []);
  assert.deepEqual(referenceLevels('validation_score', ball.slice(0, 1)), []);
  assert.deepEqual(referenceLevels('return', [{ unit: 4, return: 0.9 }]), []);
});

test('log ticks are powers of ten (with 2 and 5 over few decades)', () => {
  assert.deepEqual(logTicks(1, 10000), [1, 10, 100, 1000, 10000]);
  assert.deepEqual(logTicks(1, 20), [1, 2, 5, 10, 20]);
});

test('palette: 3:1 against white, critic and actor apart under deuteranopia, helper text 4.5:1', () => {
  for (const c of PALETTE) assert.ok(contrast(c, '#ffffff') >= 3, `${c}: ${contrast(c, '#ffffff').toFixed(2)}`);
  for (const c of Object.values(LAYER_COLORS)) assert.ok(contrast(c, '#ffffff') >= 3, c);
  assert.ok(deuteranopeDistance(LAYER_COLORS.critic, LAYER_COLORS.actor) > 100);
  for (let i = 0; i < 4; ++i) for (let j = i + 1; j < 4; ++j)
    assert.ok(deuteranopeDistance(PALETTE[i], PALETTE[j]) > 40, `${PALETTE[i]} vs ${PALETTE[j]}`);
  assert.ok(contrast('#4f4f4f', '#ffffff') >= 4.5);
});
