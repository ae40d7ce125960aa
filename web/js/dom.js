// Small DOM helpers shared by the views.

export const $ = sel => document.querySelector(sel);

export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null) continue;
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else if (k.startsWith('data-') || k.startsWith('aria-') || k === 'role' || k === 'for' || k === 'scope') e.setAttribute(k, v);
    else e[k] = v;
  }
  e.append(...children.filter(c => c !== null && c !== undefined && c !== false));
  return e;
}

// Sets text only when it changed (no needless layout, focus untouched).
export function setText(node, text) {
  if (node.textContent !== text) node.textContent = text;
}

// Definition list of [key, value] entries.
export function kv(container, entries, format) {
  container.replaceChildren(...entries.flatMap(([k, v]) => [el('dt', { text: k }), el('dd', { text: format(v) })]));
}
