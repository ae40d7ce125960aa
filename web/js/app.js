// The spikefly dashboard: wires the API module, the run-state reducer and
// the views. It keeps the one piece of mutable page state (what is open)
// in `page`; everything a view draws comes from there.
import * as api from './api.js';
import { $ } from './dom.js';
import { initialRun, reduceRun, parseRoute, landingRun, unitName, compareHash } from './state.js';
import { RunsList, RunForm, RunView, CompareView, showConnection } from './views.js';
import { SweepForm, SweepView, SweepList, ReplayView } from './views_sweep.js';

const page = {
  runs: [],
  runsLoaded: false,
  scenarios: [],
  route: { view: 'home' },
  run: null,          // reducer state of the open run
  stream: null,       // its stream
  serverUp: null,
};

const runsList = new RunsList({ onSelectionChange: () => {} });
const runView = new RunView();
const compareView = new CompareView();
const sweepView = new SweepView({
  onDelete: async id => { await api.deleteSweep(id); location.hash = '#/'; refreshSweeps(); },
});
const sweepList = new SweepList();
const replayView = new ReplayView();

function serverUp(up) {
  if (up === page.serverUp) return;
  page.serverUp = up;
  showConnection(up);
}

const unitOf = scenario => unitName((page.scenarios.find(s => s.name === scenario) || {}).default_budget);

// ------------------------------------------------------------------ runs

async function refreshRuns() {
  try {
    const runs = await api.listRuns();
    serverUp(true);
    page.runs = runs;
    page.runsLoaded = true;
    runsList.render(runs, page.run && page.run.id);
    runForm.setInitOptions(runs);
    // The open run's progress, ETA and rate also come from the list.
    const mine = page.run && runs.find(r => r.id === page.run.id);
    if (mine) dispatch({ type: 'rest_run', run: mine, seq: page.run.statusSeq });
    if (page.route.view === 'home') land();
  } catch (e) {
    if (!(e instanceof api.ApiError)) serverUp(false);
  }
}

function land() {
  const id = landingRun(page.runs);
  if (id) location.replace(`#/runs/${encodeURIComponent(id)}`);
}

// ------------------------------------------------------------------ run view

let frame = 0;
function dispatch(message) {
  if (!page.run) return;
  const before = page.run;
  page.run = reduceRun(page.run, message);
  if (page.run.deleted && !before.deleted) { page.stream && page.stream.close(); refreshRuns(); }
  if (message.type === 'status') refreshRuns();
  maybeEvaluate();
  if (!frame) frame = requestAnimationFrame(() => { frame = 0; if (page.run) runView.render(page.run, unitOf(page.run.run && page.run.run.scenario)); });
}

// The final value map: the stream's last one may have been rate-limited away.
let evaluating = null;
function maybeEvaluate() {
  const s = page.run;
  const run = s.run;
  if (!run || ['queued', 'running', 'stopping'].includes(run.status) || !(run.progress && run.progress.units_done > 0)) return;
  if (!(s.valueMap || run.scenario === 'gridworld')) return;
  const key = `${s.id}@${run.progress.units_done}`;
  if (evaluating === key) return;
  evaluating = key;
  const id = s.id;
  api.evaluateRun(id).then(e => {
    if (page.run && page.run.id === id && e.result && e.result.value_map)
      dispatch({ type: 'evaluated', value_map: e.result.value_map, units_done: e.units_done });
  }).catch(() => {});
}

function openRun(id) {
  page.run = initialRun(id);
  runView.open(id, api.urls);
  page.stream = api.openRunStream(id, {
    onRun: run => dispatch({ type: 'rest_run', run }),
    onMessage: m => dispatch(m),
    onState: st => dispatch({ type: 'stream_state', state: st }),
    onMissing: () => dispatch({ type: 'missing' }),
    onServer: serverUp,
  });
  runView.redraw(page.run, unitOf(null));
}

async function runAction(action) {
  const s = page.run;
  if (!s) return;
  $('#run-error').textContent = '';
  try {
    if (action === 'delete') {
      await api.deleteRun(s.id);
      // Landing must not pick the deleted run from a list fetched before.
      page.runs = page.runs.filter(r => r.id !== s.id);
      location.hash = '#/';
    } else {
      const seq = s.statusSeq;
      const run = await api.runAction(s.id, action);
      if (page.run && page.run.id === s.id) dispatch({ type: 'rest_run', run, seq });
    }
  } catch (e) {
    $('#run-error').textContent = api.describeError(e);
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

// ------------------------------------------------------------------ compare

let compareToken = 0;
async function openCompare(ids) {
  const token = ++compareToken;
  $('#compare-title').textContent = `Compare ${ids.length} runs (loading…)`;
  const loaded = await Promise.all(ids.map(async id => {
    try {
      const snap = await api.fetchSnapshot(id);
      let s = reduceRun(initialRun(id), snap);
      return { ...s, unit: unitOf(snap.run && snap.run.scenario) };
    } catch { return null; }
  }));
  if (token !== compareToken) return;
  const runs = loaded.filter(Boolean);
  const missing = ids.filter((id, i) => !loaded[i]);
  compareView.render(runs.map(r => ({ ...r, latest: r.rows[r.rows.length - 1] || null })), missing);
}

// ------------------------------------------------------------------ routes

function show(view) {
  for (const v of ['welcome', 'run-view', 'compare-view', 'sweep-view', 'replay-view']) $(`#${v}`).hidden = v !== view;
}

function route() {
  const r = parseRoute(location.hash);
  const prev = page.route;
  page.route = r;
  if (!(r.view === 'run' && prev.view === 'run' && prev.id === r.id)) {
    if (page.stream) page.stream.close();
    page.stream = null;
    if (r.view !== 'run') page.run = null;
    resetDelete();
  }
  replayView.close();
  if (r.view === 'run') {
    show('run-view');
    if (!page.run || page.run.id !== r.id) {
      openRun(r.id);
      // Keyboard users land on the run's heading: Stop is the next Tab stop.
      if (prev.view !== 'home' || document.activeElement !== document.body) $('#run-title').focus({ preventScroll: true });
    }
  } else if (r.view === 'compare') {
    show('compare-view');
    openCompare(r.ids);
  } else if (r.view === 'sweep') {
    show('sweep-view');
    sweepView.open(r.id);
  } else if (r.view === 'replay') {
    show('replay-view');
    replayView.open(r.id, r.n);
  } else {
    show('welcome');
    if (page.runsLoaded) land();
  }
  runsList.render(page.runs, page.run && page.run.id);
}

// ------------------------------------------------------------------ forms

const runForm = new RunForm({
  onSubmit: async body => {
    try {
      const run = await api.startRun(body);
      await refreshRuns();
      location.hash = `#/runs/${encodeURIComponent(run.id)}`;
    } catch (e) {
      const err = new Error(api.describeError(e));
      err.text = err.message;
      err.field = e instanceof api.ApiError ? e.problem.field : null;
      throw err;
    }
  },
});
const sweepForm = new SweepForm({
  runForm,
  onSubmit: async body => {
    const sw = await api.startSweep(body);
    await refreshRuns();
    refreshSweeps();
    location.hash = `#/sweeps/${encodeURIComponent(sw.id)}`;
  },
});
runForm.onScenario = s => sweepForm.setScenario(s);

async function refreshSweeps() {
  try { sweepList.render(await api.listSweeps()); } catch { sweepList.render(null); }
  if (page.route.view === 'sweep') sweepView.refresh();
}

async function loadScenarios() {
  for (let delay = 500; ; delay = Math.min(delay * 2, 5000)) {
    try {
      page.scenarios = await api.listScenarios();
      serverUp(true);
      break;
    } catch {
      serverUp(false);
      await new Promise(r => setTimeout(r, delay));
    }
  }
  runForm.setScenarios(page.scenarios);
  if (page.run) runView.redraw(page.run, unitOf(page.run.run && page.run.run.scenario));
}

function init() {
  $('#token').value = api.token();
  $('#token').addEventListener('change', () => api.setToken($('#token').value));
  $('#btn-stop').addEventListener('click', () => runAction('stop'));
  $('#btn-resume').addEventListener('click', () => runAction('resume'));
  $('#btn-delete').addEventListener('click', onDelete);
  $('#compare-selected').addEventListener('click', () => { location.hash = compareHash($('#compare-selected').dataset.ids.split(',')); });
  window.addEventListener('hashchange', route);
  let resizeTimer = 0;
  new ResizeObserver(() => {
    clearTimeout(resizeTimer);
    resizeTimer = setTimeout(() => {
      if (page.run) runView.redraw(page.run, unitOf(page.run.run && page.run.run.scenario));
      compareView.redraw();
      sweepView.redraw();
      replayView.redraw();
    }, 50);
  }).observe($('#main'));
  route();
  loadScenarios();
  refreshRuns();
  refreshSweeps();
  setInterval(refreshRuns, 2000);
  setInterval(refreshSweeps, 3000);
}

init();

