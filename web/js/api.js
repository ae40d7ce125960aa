// Network calls of the dashboard: the public REST API under api/v1 and a
// run's WebSocket stream. Nothing here touches the DOM.

export const API = 'api/v1';

export class ApiError extends Error {
  constructor(status, problem) {
    super(problem && problem.detail ? problem.detail : `HTTP ${status}`);
    this.status = status;
    this.problem = problem || {};
  }
}

const TOKEN_KEY = 'spikefly.token';
export function token() { return localStorage.getItem(TOKEN_KEY) || ''; }
export function setToken(t) { localStorage.setItem(TOKEN_KEY, t.trim()); }

export async function api(method, path, body) {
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

export function describeError(e) {
  if (e instanceof ApiError) {
    const p = e.problem;
    return `${e.status} ${p.code || ''}${p.field ? ` (${p.field})` : ''}: ${p.detail || e.message}`;
  }
  return `server unreachable (${e.message})`;
}

const q = encodeURIComponent;
export const listRuns = () => api('GET', 'runs');
export const getRun = id => api('GET', `runs/${q(id)}`);
export const listScenarios = () => api('GET', 'scenarios');
export const startRun = body => api('POST', 'runs', body);
export const runAction = (id, action) => api('POST', `runs/${q(id)}/${action}`);
export const deleteRun = id => api('DELETE', `runs/${q(id)}`);
export const evaluateRun = id => api('POST', `runs/${q(id)}/evaluate`, {});
export const listSweeps = () => api('GET', 'sweeps');
export const getSweep = id => api('GET', `sweeps/${q(id)}`);
export const startSweep = body => api('POST', 'sweeps', body);
export const deleteSweep = id => api('DELETE', `sweeps/${q(id)}`);
export const listEpisodes = id => api('GET', `runs/${q(id)}/episodes`);
export const getEpisode = (id, n) => api('GET', `runs/${q(id)}/episodes/${n}`);

// Metric rows of a run (all of them: the compare view's curves).
export async function runMetrics(id) {
  const res = await fetch(`${API}/runs/${q(id)}/metrics?format=jsonl`);
  if (!res.ok) throw new ApiError(res.status, null);
  const text = await res.text();
  return text.split('\n').filter(Boolean).map(line => JSON.parse(line));
}

export const urls = {
  weights: (id, format) => `${API}/runs/${q(id)}/weights?format=${format}`,
  metrics: (id, format) => `${API}/runs/${q(id)}/metrics?format=${format}`,
  bulkMetrics: (ids, format) => `${API}/runs/metrics?ids=${ids.map(q).join(',')}&format=${format}`,
};

// A run's stream, reopened after it closes (backing off to 4 s) until
// close(). Looks the run up first: a missing run's upgrade fails without
// saying why. Callbacks: onRun(run) from that look-up, onMessage(m),
// onState('connecting'|'live'|'reconnecting'), onMissing(), onServer(up).
export function openRunStream(id, { onRun, onMessage, onState, onMissing, onServer }) {
  let closed = false, ws = null, timer = 0, retry = 500;
  const again = () => {
    if (closed) return;
    timer = setTimeout(lookup, retry);
    retry = Math.min(retry * 2, 4000);
  };
  const connect = () => {
    if (closed) return;
    const proto = location.protocol === 'https:' ? 'wss' : 'ws';
    const base = location.pathname.replace(/[^/]*$/, '');
    const socket = new WebSocket(`${proto}://${location.host}${base}${API}/runs/${q(id)}/stream`);
    ws = socket;
    onState('connecting');
    socket.onopen = () => { retry = 500; onState('live'); };
    socket.onmessage = ev => {
      let m;
      try { m = JSON.parse(ev.data); } catch (e) { onMessage({ type: 'error', error: `bad stream message: ${e.message}` }); return; }
      onMessage(m);
    };
    socket.onclose = () => {
      if (closed || ws !== socket) return;
      onState('reconnecting');
      again();
    };
  };
  async function lookup() {
    if (closed) return;
    try {
      const run = await getRun(id);
      onServer(true);
      if (closed) return;
      onRun(run);
      connect();
    } catch (e) {
      if (e instanceof ApiError && e.status === 404) { onMissing(); return; }
      onServer(false);
      onState('reconnecting');
      again();
    }
  }
  lookup();
  return {
    close() {
      closed = true;
      clearTimeout(timer);
      if (ws) ws.close();
    },
  };
}

// The first message of a run's stream (the snapshot: run, resolved config,
// the curve), then the stream is closed.
export function fetchSnapshot(id, timeoutMs = 10000) {
  return new Promise((resolve, reject) => {
    const proto = location.protocol === 'https:' ? 'wss' : 'ws';
    const base = location.pathname.replace(/[^/]*$/, '');
    const ws = new WebSocket(`${proto}://${location.host}${base}${API}/runs/${q(id)}/stream`);
    const timer = setTimeout(() => { ws.close(); reject(new Error(`no snapshot of ${id}`)); }, timeoutMs);
    ws.onmessage = ev => {
      clearTimeout(timer);
      ws.close();
      try { resolve(JSON.parse(ev.data)); } catch (e) { reject(e); }
    };
    ws.onerror = () => { clearTimeout(timer); reject(new Error(`stream of ${id} failed`)); };
  });
}
