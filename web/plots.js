// Job results as pictures: small SVG charts built from the JSON outputs
// (reconstruction PSNR per vehicle, the frame order of an animation, the
// focal length per frame, the registration topology). Each chart is a
// <figure class="plot"> with a caption, an SVG drawing (role=img with a
// text summary) and the numbers in a collapsed table, so the values stay
// readable by a screen reader and copyable. `data-points` holds the count.

import { el } from './ui.js';

const NS = 'http://www.w3.org/2000/svg';
const W = 560;
const H = 200;
const PAD = { l: 46, r: 12, t: 12, b: 30 };

function svg(tag, attrs = {}, ...children) {
  const e = document.createElementNS(NS, tag);
  for (const [k, v] of Object.entries(attrs)) if (v !== undefined && v !== null) e.setAttribute(k, String(v));
  for (const c of children) if (c) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

const fmt = (v) => (Number.isInteger(v) ? String(v) : Math.abs(v) >= 100 ? v.toFixed(0) : Math.abs(v) >= 10 ? v.toFixed(1) : v.toFixed(2));

/** `n` round tick values covering [lo, hi]. */
function ticks(lo, hi, n = 4) {
  if (!(hi > lo)) return [lo];
  const step = 10 ** Math.floor(Math.log10((hi - lo) / n));
  const k = [1, 2, 5, 10].find((m) => (hi - lo) / (m * step) <= n) * step;
  const out = [];
  for (let v = Math.ceil(lo / k) * k; v <= hi + 1e-9; v += k) out.push(Math.round(v / k) * k);
  return out;
}

function frame(title, summary, drawing, rows, header, points) {
  const table = el('table', { class: 'summary plot-data' },
    el('thead', {}, el('tr', {}, ...header.map((h) => el('th', { scope: 'col' }, h)))),
    el('tbody', {}, ...rows.map((r) => el('tr', {}, ...r.map((c) => el('td', {}, typeof c === 'number' ? fmt(c) : String(c)))))));
  drawing.setAttribute('role', 'img');
  drawing.setAttribute('aria-label', summary);
  return el('figure', { class: 'plot', dataset: { points: String(points) } },
    el('figcaption', {}, title), drawing, el('p', { class: 'hint' }, summary),
    el('details', {}, el('summary', {}, 'Numbers'), table));
}

/** Axes for x in [x0, x1], y in [y0, y1]: returns {g, X, Y}. */
function axes(x0, x1, y0, y1, xlabel, ylabel, { xticks = true } = {}) {
  const X = (x) => PAD.l + ((x - x0) / Math.max(1e-9, x1 - x0)) * (W - PAD.l - PAD.r);
  const Y = (y) => H - PAD.b - ((y - y0) / Math.max(1e-9, y1 - y0)) * (H - PAD.t - PAD.b);
  const g = svg('g', { class: 'axes', 'font-size': 10, fill: '#9aa4b8' });
  g.append(svg('line', { x1: PAD.l, y1: H - PAD.b, x2: W - PAD.r, y2: H - PAD.b, stroke: '#56617a' }));
  g.append(svg('line', { x1: PAD.l, y1: PAD.t, x2: PAD.l, y2: H - PAD.b, stroke: '#56617a' }));
  for (const v of ticks(y0, y1)) {
    g.append(svg('line', { x1: PAD.l - 3, y1: Y(v), x2: W - PAD.r, y2: Y(v), stroke: '#2d3a57' }));
    g.append(svg('text', { x: PAD.l - 5, y: Y(v) + 3, 'text-anchor': 'end' }, fmt(v)));
  }
  if (xticks) for (const v of ticks(x0, x1, 6)) g.append(svg('text', { x: X(v), y: H - PAD.b + 12, 'text-anchor': 'middle' }, fmt(v)));
  g.append(svg('text', { x: (PAD.l + W - PAD.r) / 2, y: H - 4, 'text-anchor': 'middle' }, xlabel));
  g.append(svg('text', { x: 10, y: PAD.t + (H - PAD.t - PAD.b) / 2, transform: `rotate(-90 10 ${PAD.t + (H - PAD.t - PAD.b) / 2})`, 'text-anchor': 'middle' }, ylabel));
  return { g, X, Y };
}

/** Bars: one per label (e.g. reconstruction PSNR per vehicle). */
export function barChart({ title, labels, values, unit = '', colour = '#4aa8ff' }) {
  const finite = values.filter(Number.isFinite);
  const hi = Math.max(1, ...finite) * 1.1;
  const root = svg('svg', { viewBox: `0 0 ${W} ${H}`, class: 'chart' });
  const { g, Y } = axes(0, 1, 0, hi, '', unit, { xticks: false });
  root.append(g);
  const bw = (W - PAD.l - PAD.r) / Math.max(1, values.length);
  values.forEach((v, i) => {
    const x = PAD.l + i * bw + bw * 0.15;
    const y = Number.isFinite(v) ? Y(v) : H - PAD.b;
    root.append(svg('rect', { x, y, width: bw * 0.7, height: H - PAD.b - y, fill: colour }, svg('title', {}, `${labels[i]}: ${Number.isFinite(v) ? fmt(v) : '—'} ${unit}`)));
    root.append(svg('text', { x: x + bw * 0.35, y: H - PAD.b + 12, 'text-anchor': 'middle', 'font-size': 10, fill: '#9aa4b8' }, labels[i]));
    if (Number.isFinite(v)) root.append(svg('text', { x: x + bw * 0.35, y: y - 3, 'text-anchor': 'middle', 'font-size': 10, fill: '#dfe6f3' }, fmt(v)));
  });
  const lo = finite.length ? Math.min(...finite) : NaN;
  const summary = finite.length ? `${values.length} bars, from ${fmt(lo)} to ${fmt(Math.max(...finite))} ${unit}` : 'no values';
  return frame(title, summary, root, labels.map((l, i) => [l, Number.isFinite(values[i]) ? values[i] : '—']), ['', unit || 'value'], values.length);
}

/**
 * Lines over x (e.g. chosen source frame per target frame, focal length per
 * frame): series [{name, ys (null = gap), colour}], optional markers.
 */
export function linePlot({ title, xs, series, xlabel, ylabel, markers = false }) {
  const all = series.flatMap((s) => s.ys.filter(Number.isFinite));
  let lo = all.length ? Math.min(...all) : 0;
  let hi = all.length ? Math.max(...all) : 1;
  if (hi - lo < 1e-9) {
    lo -= 1;
    hi += 1;
  }
  const m = (hi - lo) * 0.06;
  const root = svg('svg', { viewBox: `0 0 ${W} ${H}`, class: 'chart' });
  const { g, X, Y } = axes(xs[0] ?? 0, xs[xs.length - 1] ?? 1, lo - m, hi + m, xlabel, ylabel);
  root.append(g);
  for (const s of series) {
    let d = '';
    let pen = false;
    s.ys.forEach((y, i) => {
      if (!Number.isFinite(y)) {
        pen = false;
        return;
      }
      d += `${pen ? 'L' : 'M'}${X(xs[i]).toFixed(1)},${Y(y).toFixed(1)}`;
      pen = true;
      if (markers) root.append(svg('circle', { cx: X(xs[i]), cy: Y(y), r: 2, fill: s.colour }));
    });
    root.append(svg('path', { d, fill: 'none', stroke: s.colour, 'stroke-width': 1.5 }));
  }
  if (series.length > 1) {
    series.forEach((s, i) => root.append(svg('text', { x: W - PAD.r - 4, y: PAD.t + 10 + i * 12, 'text-anchor': 'end', 'font-size': 10, fill: s.colour }, s.name)));
  }
  const n = Math.max(0, ...series.map((s) => s.ys.filter(Number.isFinite).length));
  const summary = all.length ? `${series.map((s) => s.name).join(', ')}: ${n} points over ${xlabel} ${xs[0]}–${xs[xs.length - 1]}, ${ylabel} from ${fmt(Math.min(...all))} to ${fmt(Math.max(...all))}` : 'no values';
  return frame(title, summary, root, xs.map((x, i) => [x, ...series.map((s) => (Number.isFinite(s.ys[i]) ? s.ys[i] : '—'))]), [xlabel, ...series.map((s) => s.name)], n);
}

/** Apply the row-major homography h to point p. */
function apply(h, p) {
  const w = h[2][0] * p[0] + h[2][1] * p[1] + h[2][2];
  return [(h[0][0] * p[0] + h[0][1] * p[1] + h[0][2]) / w, (h[1][0] * p[0] + h[1][1] * p[1] + h[1][2]) / w];
}

const EDGE_COLOURS = { sequential: '#4aa8ff', relinked: '#f2d13a' };

/**
 * The registration topology of a panorama.register `registration` document:
 * each registered frame's centre in the mosaic (its homography applied),
 * the links between frames (colour by kind), the reference frame ringed, the
 * unlinked frames listed.
 */
export function topologyPlot(doc) {
  const [fw, fh] = doc.frame_size || [1, 1];
  const centres = (doc.homographies || []).map((h) => (h ? apply(h, [fw / 2, fh / 2]) : null));
  const pts = centres.filter(Boolean);
  const xs = pts.map((p) => p[0]);
  const ys = pts.map((p) => p[1]);
  const [x0, x1, y0, y1] = pts.length ? [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)] : [0, 1, 0, 1];
  const span = Math.max(x1 - x0, y1 - y0, 1);
  const k = Math.min((W - 40) / span, (H - 40) / span) * 0.95;
  const X = (x) => W / 2 + (x - (x0 + x1) / 2) * k;
  const Y = (y) => H / 2 + (y - (y0 + y1) / 2) * k;
  const root = svg('svg', { viewBox: `0 0 ${W} ${H}`, class: 'chart topology' });
  const edges = doc.edges || [];
  const kinds = {};
  for (const e of edges) {
    const a = centres[e.from];
    const b = centres[e.to];
    kinds[e.kind] = (kinds[e.kind] || 0) + 1;
    if (!a || !b) continue;
    root.append(svg('line', { x1: X(a[0]), y1: Y(a[1]), x2: X(b[0]), y2: Y(b[1]), stroke: EDGE_COLOURS[e.kind] || '#b48cff', 'stroke-width': 1, opacity: 0.8 },
      svg('title', {}, `${e.from} → ${e.to} (${e.kind}): ${e.inliers} inliers, ${Number(e.rms_px).toFixed(2)} px`)));
  }
  centres.forEach((c, i) => {
    if (!c) return;
    const ref = i === doc.reference;
    root.append(svg('circle', { cx: X(c[0]), cy: Y(c[1]), r: ref ? 5 : 2.5, fill: ref ? 'none' : '#dfe6f3', stroke: ref ? '#ff8a3d' : 'none', 'stroke-width': 2 },
      svg('title', {}, `frame ${i}${ref ? ' (reference)' : ''}`)));
  });
  const unlinked = doc.unlinked || [];
  const summary = `${pts.length} registered frame(s) of ${centres.length}, ${edges.length} link(s) (${Object.entries(kinds).map(([kd, n]) => `${n} ${kd}`).join(', ') || 'none'}), reference frame ${doc.reference}` +
    (unlinked.length ? `; unlinked: ${unlinked.join(', ')}` : '');
  const rows = edges.map((e) => [`${e.from} → ${e.to}`, e.kind, e.inliers, Number(e.rms_px)]);
  return frame('Registration topology (frame centres in the mosaic, links between frames)', summary, root, rows, ['link', 'kind', 'inliers', 'RMS px'], pts.length);
}
