// Shared studio widgets: DOM helpers, error display, the asset and job
// stores, asset pickers with upload progress, drafts, and a video player with
// an overlay canvas. The frame view is in frameview.js.

import * as api from './api.js';
import { FrameView } from './frameview.js';

export const $ = (sel, root = document) => root.querySelector(sel);
export const $$ = (sel, root = document) => [...root.querySelectorAll(sel)];

let uid = 0;
export const nextId = (p = 'id') => `${p}-${++uid}`;

/** el('button', {class: 'x', onclick: f}, 'text', child...) */
export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k.startsWith('on') && typeof v === 'function') e.addEventListener(k.slice(2), v);
    else if (k === 'class') e.className = v;
    else if (k === 'dataset') Object.assign(e.dataset, v);
    else if (k in e && typeof v !== 'string') e[k] = v;
    else e.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined || c === false) continue;
    e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return e;
}

/** A labelled control: returns {wrap, input}. */
export function field(label, input, hint) {
  const id = input.id || nextId('f');
  input.id = id;
  const wrap = el('div', { class: 'field' }, el('label', { for: id }, label), input);
  if (hint) {
    const hid = nextId('h');
    input.setAttribute('aria-describedby', hid);
    wrap.append(el('small', { id: hid, class: 'hint' }, hint));
  }
  return { wrap, input };
}

export function numberInput(value, { min, max, step = 'any', name } = {}) {
  return el('input', { type: 'number', value: String(value), min, max, step, name, inputmode: 'decimal' });
}

/** An error slot next to a control: role=alert, empty when fine. */
export function errorSlot() {
  return el('p', { class: 'error', role: 'alert', 'aria-live': 'assertive' });
}

export function showError(slot, err) {
  if (!slot) return;
  if (!err) {
    slot.textContent = '';
    slot.hidden = true;
    return;
  }
  slot.hidden = false;
  slot.textContent = err instanceof api.ApiError ? err.text : (err && err.message) || String(err);
}

/**
 * Clear the messages of an earlier step: the status line and the error slots
 * of the page `node` is on (a new step starts from a clean page).
 */
export function clearStale(node) {
  status('');
  const page = node && node.closest ? node.closest('.page') : null;
  if (page) for (const e of page.querySelectorAll('.error')) showError(e, null);
}

/** Run an async action from a button: clears stale messages, disables it, shows errors in `slot`. */
export async function action(button, slot, fn) {
  clearStale(button);
  showError(slot, null);
  if (button) button.disabled = true;
  try {
    return await fn();
  } catch (e) {
    if (e && e.name === 'AbortError') return undefined;
    showError(slot, e);
    console.warn(e);
    return undefined;
  } finally {
    if (button) button.disabled = false;
  }
}

export function status(text) {
  const s = $('#status');
  if (s) s.textContent = text;
}

// ---------------------------------------------------------------- stores

class Emitter {
  constructor() {
    this.listeners = new Set();
  }
  on(f) {
    this.listeners.add(f);
    return () => this.listeners.delete(f);
  }
  emit(...a) {
    for (const f of this.listeners) f(...a);
  }
}

/** The tenant's assets, newest first. */
export const assets = new (class extends Emitter {
  constructor() {
    super();
    this.list = [];
  }
  async refresh() {
    const out = [];
    let cursor = null;
    for (let page = 0; page < 5; page++) {
      const q = cursor ? `?limit=200&cursor=${encodeURIComponent(cursor)}` : '?limit=200';
      const p = await api.getJSON(`/v1/assets${q}`);
      out.push(...p.assets);
      cursor = p.next_cursor;
      if (!cursor) break;
    }
    this.list = out;
    this.emit(this.list);
    return out;
  }
  add(a) {
    this.list = [a, ...this.list.filter((x) => x.id !== a.id)];
    this.emit(this.list);
  }
  get(id) {
    return this.list.find((a) => a.id === id);
  }
})();

/**
 * Jobs seen in this session (listed, submitted), kept live over one
 * tenant-wide SSE stream (`/v1/events`) instead of one connection per job.
 */
export const jobs = new (class extends Emitter {
  constructor() {
    super();
    this.map = new Map();
    this.waiters = new Map(); // id → [resolve]
    this.stop = null;
  }
  get list() {
    return [...this.map.values()].sort((a, b) => (a.created_at < b.created_at ? 1 : -1));
  }
  update(job) {
    const old = this.map.get(job.id);
    // Events and responses may cross: never go back to an older version.
    if (old && old.version > job.version) return;
    this.map.set(job.id, job);
    this.emit(job);
    if (api.isTerminal(job) && this.waiters.has(job.id)) {
      for (const r of this.waiters.get(job.id)) r(job);
      this.waiters.delete(job.id);
    }
  }
  /** Open the tenant's event stream (once per sign-in). */
  start() {
    if (this.stop) return;
    this.stop = api.watchTenant((j) => this.update(j), {
      // After a (re)connect, events may have been missed: re-read what we wait for.
      onOpen: () => this.recheck(),
    });
    document.body.dataset.events = 'open';
  }
  recheck() {
    for (const id of this.waiters.keys()) api.getJSON(`/v1/jobs/${id}`).then((j) => this.update(j)).catch(() => {});
  }
  async refresh() {
    const p = await api.getJSON('/v1/jobs?limit=50');
    for (const j of p.jobs) this.update(j);
  }
  /** Resolves to the job once it is terminal. */
  follow(id) {
    const known = this.map.get(id);
    if (known && api.isTerminal(known)) return Promise.resolve(known);
    this.start();
    return new Promise((resolve) => {
      if (!this.waiters.has(id)) this.waiters.set(id, []);
      this.waiters.get(id).push(resolve);
      // A slow safety net (the stream is the fast path): one short GET now and then.
      const poll = setInterval(() => {
        if (!this.waiters.has(id)) return clearInterval(poll);
        api.getJSON(`/v1/jobs/${id}`).then((j) => this.update(j)).catch(() => {});
      }, 15000);
    });
  }
  /** Submit a job, follow it, resolve to the final job; onUpdate(job) on each change. */
  async run(body, onUpdate) {
    this.start();
    const job = await api.submitJob(body);
    this.update(job);
    const off = onUpdate ? this.on((j) => j && j.id === job.id && onUpdate(j)) : null;
    if (onUpdate) onUpdate(this.map.get(job.id) || job);
    try {
      return await this.follow(job.id);
    } finally {
      if (off) off();
    }
  }
  clear() {
    if (this.stop) this.stop();
    this.stop = null;
    this.map.clear();
    this.waiters.clear();
    this.emit(null);
  }
})();

/** Run a job with a progress line; throws the job's problem when it did not succeed. */
export async function runJob(body, progress) {
  const job = await jobs.run(body, (j) => progress && progress.show(j));
  if (job.status !== 'succeeded') throw api.jobError(job);
  return job;
}

/** A <progress> + text showing a job's stage. */
export class JobProgress {
  constructor() {
    const id = nextId('p');
    this.bar = el('progress', { max: 1, value: 0, id, 'aria-label': 'job progress' });
    this.text = el('span', { class: 'progress-text', 'aria-live': 'polite' });
    this.root = el('div', { class: 'job-progress', hidden: true }, this.bar, this.text);
  }
  show(job) {
    this.root.hidden = false;
    const p = job.progress || {};
    this.bar.value = job.status === 'succeeded' ? 1 : p.fraction || 0;
    const pct = Math.round((job.status === 'succeeded' ? 1 : p.fraction || 0) * 100);
    this.text.textContent = `${job.kind}: ${job.status}${p.stage && p.stage !== job.status ? ` · ${p.stage}` : ''} ${pct}%${p.message ? ` · ${p.message}` : ''}`;
    this.root.dataset.status = job.status;
  }
  hide() {
    this.root.hidden = true;
  }
}

// ---------------------------------------------------------------- asset picker

const KIND_FILTER = {
  video: (a) => a.kind === 'video' && a.video && a.video.frame_count > 1,
  image: (a) => a.kind === 'video',
  document: (a) => a.kind === 'document',
  any: () => true,
};

export function assetLabel(a) {
  const name = a.filename || a.id.slice(0, 13);
  if (a.video) return `${name} (${a.video.width}×${a.video.height}, ${a.video.frame_count} fr)`;
  return `${name} (${a.media_type})`;
}

/**
 * A select of the tenant's assets of one kind plus a file input that uploads
 * with progress. onChange(asset|null).
 */
export class AssetPicker {
  constructor({ label, kind = 'video', accept = '', onChange, optional = false }) {
    this.kind = kind;
    this.optional = optional;
    this.onChange = onChange;
    this.select = el('select', { onchange: () => this.changed() });
    this.file = el('input', { type: 'file', accept });
    this.bar = el('progress', { max: 1, value: 0, hidden: true, 'aria-label': `${label} upload progress` });
    this.error = errorSlot();
    const s = field(label, this.select);
    const f = field(`Upload ${label.toLowerCase()}`, this.file);
    this.file.addEventListener('change', () => this.upload());
    this.root = el('div', { class: 'picker' }, s.wrap, f.wrap, this.bar, this.error);
    this.off = assets.on(() => this.fill());
    this.fill();
  }
  fill() {
    const cur = this.select.value;
    const list = assets.list.filter(KIND_FILTER[this.kind] || KIND_FILTER.any);
    this.select.replaceChildren(
      el('option', { value: '' }, this.optional ? '— none —' : '— choose —'),
      ...list.map((a) => el('option', { value: a.id }, assetLabel(a))),
    );
    if (list.some((a) => a.id === cur)) this.select.value = cur;
  }
  get asset() {
    return this.select.value ? assets.get(this.select.value) : null;
  }
  set(id) {
    this.fill();
    this.select.value = id || '';
    this.changed();
  }
  changed() {
    if (this.onChange) this.onChange(this.asset);
  }
  async upload() {
    const f = this.file.files && this.file.files[0];
    if (!f) return;
    showError(this.error, null);
    this.bar.hidden = false;
    this.bar.value = 0;
    try {
      // Resumable (tus): a dropped connection resumes from the server's offset.
      const { reused, ...a } = await api.tusUpload(f, {
        onProgress: (x, { resumedFrom }) => {
          this.bar.value = x;
          this.root.dataset.resumedFrom = String(resumedFrom);
        },
      });
      assets.add(a);
      this.bar.hidden = true;
      this.set(a.id);
      this.root.dataset.reused = reused ? a.id : '';
      status(reused ? `${f.name} is already in the library as ${assetLabel(a)}; using that asset` : `Uploaded ${a.filename || a.id}`);
    } catch (e) {
      showError(this.error, e);
    } finally {
      this.file.value = '';
    }
  }
}

// ---------------------------------------------------------------- frames

// The frame view (scrubber, zoom and pan, pointer in image coordinates) is
// its own module; every page uses that one widget.
export { FrameView } from './frameview.js';

/** Display an element of intrinsic size w×h as wide as its column allows, at most MAX_H tall. */
const MAX_H = 380;
export function fitWidth(elem, w, h) {
  elem.style.width = `min(100%, ${Math.round((MAX_H * w) / Math.max(1, h))}px)`;
}

/** FrameView source for a video asset. */
export function assetSource(a) {
  if (!a || !a.video) return null;
  return { frameURL: (n) => `/v1/assets/${a.id}/frames/${n}`, count: a.video.frame_count, width: a.video.width, height: a.video.height, fps: a.video.fps };
}

/** FrameView source for a video output of a job. */
export function outputSource(job, name) {
  const o = api.outputOf(job, name);
  if (!o || !o.video) return null;
  return { frameURL: (n) => `${o.url}/frames/${n}`, count: o.video.frame_count, width: o.video.width, height: o.video.height, fps: o.video.fps };
}

/** Whether this browser can play the H.264 MP4s the API produces. */
export function canPlayH264() {
  const v = document.createElement('video');
  return !!v.canPlayType && v.canPlayType('video/mp4; codecs="avc1.640028"') !== '';
}

/**
 * A <video> of a job's video output, streamed by signed URL (the stored MP4
 * with ranges, or the server's `?format=mp4` conversion; never a blob: URL)
 * with an overlay canvas; overlay(ctx, frameIndex) draws on it. Falls back to
 * frame-by-frame PNG playback when the browser cannot decode H.264.
 */
export class Player {
  constructor({ label = 'Result video', overlay } = {}) {
    this.overlay = overlay;
    this.video = el('video', { controls: true, loop: true, muted: true, playsinline: true, preload: 'auto' });
    this.video.muted = true;
    this.video.setAttribute('aria-label', label);
    this.canvas = el('canvas', { class: 'overlay', 'aria-hidden': 'true' });
    this.stage = el('div', { class: 'player-stage' }, this.video, this.canvas);
    this.frames = new FrameView({ label, overlay: (ctx, n) => this.overlay && this.overlay(ctx, n) });
    this.frames.root.hidden = true;
    this.error = errorSlot();
    this.links = el('p', { class: 'links' });
    this.root = el('div', { class: 'player' }, this.stage, this.frames.root, this.links, this.error);
    this.root.hidden = true;
    this.video.addEventListener('error', () => {
      if (this.src) this.fallback(`the browser could not play the MP4 (${this.video.error && this.video.error.message}); showing frames`);
    });
    const tick = () => {
      this.drawOverlay();
      if (!this.video.paused && this.video.requestVideoFrameCallback) this.video.requestVideoFrameCallback(tick);
    };
    this.video.addEventListener('play', () => {
      if (this.video.requestVideoFrameCallback) this.video.requestVideoFrameCallback(tick);
      else this.raf();
    });
    for (const t of ['seeked', 'loadeddata', 'timeupdate', 'pause']) this.video.addEventListener(t, () => this.drawOverlay());
  }
  raf() {
    this.drawOverlay();
    if (!this.video.paused) requestAnimationFrame(() => this.raf());
  }
  get frameIndex() {
    const fps = (this.src && this.src.fps) || 25;
    return Math.min(Math.max(0, (this.src ? this.src.count : 1) - 1), Math.floor(this.video.currentTime * fps + 1e-3));
  }
  drawOverlay() {
    if (!this.src) return;
    const c = this.canvas;
    if (c.width !== this.src.width) c.width = this.src.width;
    if (c.height !== this.src.height) c.height = this.src.height;
    const ctx = c.getContext('2d');
    ctx.clearRect(0, 0, c.width, c.height);
    const n = this.frameIndex;
    c.dataset.frame = String(n);
    if (this.overlay) this.overlay(ctx, n);
  }
  async load(job, name = 'video') {
    showError(this.error, null);
    this.root.hidden = false;
    this.src = outputSource(job, name);
    const o = api.outputOf(job, name);
    this.links.replaceChildren();
    if (!this.src || !o) {
      showError(this.error, new Error(`the job has no video output ${name}`));
      return;
    }
    // Outputs are stored encoded (H.264 MP4 by default): the stored file plays
    // as it is; other formats are transcoded by the server per download.
    const stored = o.media_type === 'video/mp4' ? 'mp4' : o.media_type === 'video/x-matroska' ? 'mkv' : 'y4m';
    const asMp4 = stored === 'mp4' ? o.url : `${o.url}?format=mp4`;
    this.links.append(downloadButton('Download MP4', asMp4, `${name}.mp4`), ' ',
      downloadButton(stored === 'mkv' ? 'Download lossless MKV' : 'Download Y4M',
        stored === 'mkv' ? o.url : `${o.url}?format=y4m`, `${name}.${stored === 'mkv' ? 'mkv' : 'y4m'}`));
    if (!canPlayH264()) {
      this.fallback('this browser cannot play H.264; showing frames');
      return;
    }
    this.stage.hidden = false;
    this.frames.root.hidden = true;
    fitWidth(this.stage, this.src.width, this.src.height);
    try {
      this.url = await api.signedURL(asMp4);
      this.video.src = this.url;
      this.video.load();
      await this.video.play().catch(() => {});
    } catch (e) {
      showError(this.error, e);
      this.fallback('the MP4 could not be fetched; showing frames');
    }
  }
  fallback(why) {
    this.stage.hidden = true;
    this.frames.root.hidden = false;
    this.root.dataset.fallback = why;
    this.frames.setSource(this.src);
  }
}

/** A button that downloads an authenticated URL (by signed URL). */
export function downloadButton(text, url, filename) {
  const slot = errorSlot();
  const b = el('button', { type: 'button', class: 'link' }, text);
  b.addEventListener('click', () => action(b, slot, async () => {
    // The browser downloads the signed URL itself (to disk, not into the tab).
    const a = el('a', { href: await api.signedURL(url), download: filename });
    document.body.append(a);
    a.click();
    a.remove();
  }));
  return el('span', { class: 'dl' }, b, slot);
}

/** An <img> of an authenticated URL. */
export async function authImage(url, alt) {
  const img = el('img', { alt, class: 'result-img' });
  img.src = await api.signedURL(url);
  return img;
}

/** A titled figure of an authenticated image, filled asynchronously. */
export function figure(title, url) {
  const cap = el('figcaption', {}, title);
  const slot = errorSlot();
  const f = el('figure', { class: 'result' }, cap, slot);
  authImage(url, title).then((img) => f.insertBefore(img, slot)).catch((e) => showError(slot, e));
  return f;
}

export function section(title, ...children) {
  const id = nextId('sec');
  return el('section', { class: 'card', 'aria-labelledby': id }, el('h3', { id }, title), ...children);
}

// ---------------------------------------------------------------- drafts

/**
 * Unfinished work of a page saved on the server (`PUT /v1/drafts/{key}`),
 * debounced, so a reload or another machine finds it. `info` shows when it
 * was last saved or restored; `root.dataset.draft` is `saved`, `restored` or
 * `error` (for tests and screen readers).
 */
export class Draft {
  constructor(root, { delay = 800 } = {}) {
    this.root = root;
    this.delay = delay;
    this.key = null;
    this.timer = null;
    this.info = el('p', { class: 'hint draft-info', 'aria-live': 'polite' });
    this.pending = null;
    // Leaving the page saves what is pending (keepalive outlives the page).
    window.addEventListener('pagehide', () => this.flush({ keepalive: true }));
  }
  /** Switch to `key` (e.g. `traffic.<asset id>`); saves anything pending first. Resolves to the saved document or null. */
  async open(key) {
    await this.flush();
    this.key = key;
    if (!key) return null;
    try {
      const doc = await api.getDraft(key);
      if (doc && this.key === key) {
        this.info.textContent = `Draft restored (${key})`;
        this.root.dataset.draft = 'restored';
      }
      return doc;
    } catch (e) {
      this.info.textContent = `Could not load the draft: ${e.text || e.message}`;
      this.root.dataset.draft = 'error';
      return null;
    }
  }
  /** Save `doc` (or a function returning it) soon. */
  save(doc) {
    if (!this.key) return;
    this.pending = { key: this.key, doc };
    this.root.dataset.draft = 'pending';
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this.flush(), this.delay);
  }
  async flush({ keepalive = false } = {}) {
    clearTimeout(this.timer);
    const p = this.pending;
    this.pending = null;
    if (!p) return;
    try {
      await api.putDraft(p.key, typeof p.doc === 'function' ? p.doc() : p.doc, { keepalive });
      if (this.pending) return; // a newer change is on its way
      this.info.textContent = `Draft saved on the server at ${new Date().toLocaleTimeString()}`;
      this.root.dataset.draft = 'saved';
    } catch (e) {
      this.info.textContent = `Could not save the draft: ${e.text || e.message}`;
      this.root.dataset.draft = 'error';
    }
  }
  async discard() {
    clearTimeout(this.timer);
    this.pending = null;
    if (this.key) await api.deleteDraft(this.key);
    this.info.textContent = 'Draft discarded';
  }
}

/** The last value a page saved under `name` (e.g. its chosen asset), kept as a draft. */
export async function lastChoice(name) {
  try {
    const d = await api.getDraft(`studio.${name}`);
    return d && d.value !== undefined ? d.value : null;
  } catch {
    return null;
  }
}

export function rememberChoice(name, value) {
  api.putDraft(`studio.${name}`, { value }).catch(() => {});
}

/** Job warnings as a list next to the control (nothing when there are none). */
export function warningList(job) {
  const w = (job && job.warnings) || [];
  return w.length ? el('ul', { class: 'warnings', 'aria-label': 'Job warnings' }, ...w.map((t) => el('li', {}, `⚠ ${t}`))) : '';
}

/** An object (a job summary) as a two-column table; nested values as compact JSON. */
export function summaryTable(obj, caption) {
  const rows = Object.entries(obj || {}).map(([k, v]) => el('tr', {}, el('th', { scope: 'row' }, k),
    el('td', {}, v !== null && typeof v === 'object' ? JSON.stringify(v) : typeof v === 'number' ? String(Math.round(v * 1000) / 1000) : String(v))));
  return el('table', { class: 'summary' }, caption ? el('caption', {}, caption) : '', el('tbody', {}, ...rows));
}

/** What a page needs as input, with the example `vsynth demo` writes (a <p class="needs">). */
export function needs(what, example) {
  return el('p', { class: 'needs' }, el('strong', {}, 'Input: '), what, ' ',
    el('span', { class: 'hint' }, 'Example: run ', el('code', {}, 'vsynth demo'), ' and upload ', el('code', {}, example), '.'));
}
