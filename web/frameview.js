// The frame view every page uses to show and annotate frames: frame n of a
// video (asset or output) on a canvas with a scrubber, zoom and pan (wheel,
// pinch, the +/−/fit buttons, keyboard + − 0 and arrows), and an overlay drawn
// in image coordinates whose markers and lines keep their screen size at any
// zoom (`view.scale` is image pixels per CSS pixel).

import * as api from './api.js';
import { el, errorSlot, showError, nextId, fitWidth } from './ui.js';

/** A small LRU of decoded frames keyed by URL. */
class FrameCache {
  constructor(n = 48) {
    this.n = n;
    this.map = new Map();
  }
  async get(url) {
    if (this.map.has(url)) {
      const v = this.map.get(url);
      this.map.delete(url);
      this.map.set(url, v);
      return v;
    }
    const p = api.fetchImage(url);
    this.map.set(url, p);
    p.catch(() => this.map.delete(url));
    while (this.map.size > this.n) {
      const [k, v] = this.map.entries().next().value;
      this.map.delete(k);
      v.then((b) => b.close && b.close()).catch(() => {});
    }
    return p;
  }
}

const MAX_ZOOM = 16;
const STEP = 1.5;

/**
 * A canvas showing frame n of a video with a scrubber and zoom/pan.
 * `overlay(ctx, n, view)` draws in image coordinates (the zoom is already
 * applied; size markers with `view.scale`); pointer handlers
 * {down, move, up, dbl, key} get image coordinates.
 *
 * Mouse: wheel zooms at the cursor, middle- or right-drag (or Space+drag)
 * pans; touch: two fingers pinch and pan. Keys on the frame: + − zoom, 0 fits,
 * arrows pan when zoomed in (step frames when not), , and . step frames.
 */
export class FrameView {
  constructor({ label = 'Frame', overlay, onFrame, pointer } = {}) {
    this.overlay = overlay;
    this.onFrame = onFrame;
    this.pointer = pointer || {};
    this.cache = new FrameCache();
    this.n = 0;
    this.count = 0;
    this.zoom = 1;
    this.ox = 0; // image x at the canvas's left edge
    this.oy = 0;
    this.canvas = el('canvas', { class: 'frame-canvas', width: 320, height: 240, tabindex: 0, role: 'img', 'aria-label': `${label}: no video` });
    this.canvas.dataset.zoom = '1';
    this.slider = el('input', { type: 'range', min: 0, max: 0, value: 0, step: 1, disabled: true });
    this.num = el('input', { type: 'number', min: 0, value: 0, step: 1, class: 'frame-num', disabled: true });
    this.prev = el('button', { type: 'button', title: 'Previous frame (← or ,)', disabled: true, onclick: () => this.seek(this.n - 1) }, '◀');
    this.next = el('button', { type: 'button', title: 'Next frame (→ or .)', disabled: true, onclick: () => this.seek(this.n + 1) }, '▶');
    this.prev.setAttribute('aria-label', 'previous frame');
    this.next.setAttribute('aria-label', 'next frame');
    const zoomBtn = (text, aria, f) => el('button', { type: 'button', class: 'small zoom', 'aria-label': aria, title: aria, onclick: f }, text);
    this.zoomOut = zoomBtn('−', 'Zoom out (−)', () => this.zoomBy(1 / STEP));
    this.zoomIn = zoomBtn('+', 'Zoom in (+)', () => this.zoomBy(STEP));
    this.zoomFit = zoomBtn('Fit', 'Fit the whole frame (0)', () => this.setZoom(1));
    this.zoomText = el('span', { class: 'zoom-text', 'aria-live': 'polite' }, '100%');
    this.error = errorSlot();
    const sid = nextId('s');
    this.slider.id = sid;
    this.num.setAttribute('aria-label', `${label} number`);
    this.slider.addEventListener('input', () => this.seek(+this.slider.value));
    this.num.addEventListener('change', () => this.seek(+this.num.value));
    this.canvas.addEventListener('keydown', (e) => this.onKey(e));
    this.canvas.addEventListener('keyup', (e) => {
      if (e.key === ' ') this.space = false;
    });
    this.canvas.addEventListener('wheel', (e) => {
      if (!this.img) return;
      e.preventDefault();
      const [cx, cy] = this.toCanvas(e);
      this.zoomBy(Math.exp(-e.deltaY * (e.deltaMode === 1 ? 0.05 : 0.0015)), cx, cy);
    }, { passive: false });
    this.canvas.addEventListener('contextmenu', (e) => e.preventDefault());
    this.touches = new Map();
    for (const t of ['pointerdown', 'pointermove', 'pointerup', 'pointercancel', 'dblclick']) {
      this.canvas.addEventListener(t, (e) => this.onPointer(t, e));
    }
    this.controls = el('div', { class: 'scrub' }, this.prev,
      el('label', { for: sid, class: 'sr-only' }, `${label} slider`), this.slider, this.next, this.num);
    this.zoomBar = el('div', { class: 'zoom-bar' }, this.zoomOut, this.zoomText, this.zoomIn, this.zoomFit,
      el('small', { class: 'hint' }, 'wheel or + − to zoom · middle/right-drag or arrows to pan'));
    this.root = el('div', { class: 'frame-view' }, this.canvas, this.zoomBar, this.controls, this.error);
    this.label = label;
  }

  onKey(e) {
    // Alt+key belongs to the page's editor (e.g. nudging a joint).
    if (e.altKey && this.pointer.key) return this.pointer.key(e);
    const pan = 40 / this.zoom;
    const panBy = { ArrowLeft: [-pan, 0], ArrowRight: [pan, 0], ArrowUp: [0, -pan], ArrowDown: [0, pan] }[e.key];
    if (e.key === '+' || e.key === '=') this.zoomBy(STEP);
    else if (e.key === '-' || e.key === '_') this.zoomBy(1 / STEP);
    else if (e.key === '0') this.setZoom(1);
    else if (e.key === ' ') this.space = true;
    else if (e.key === ',' || e.key === 'PageUp') this.seek(this.n - 1);
    else if (e.key === '.' || e.key === 'PageDown') this.seek(this.n + 1);
    else if (panBy && this.zoom > 1) this.panBy(panBy[0], panBy[1]);
    else if (e.key === 'ArrowLeft') this.seek(this.n - 1);
    else if (e.key === 'ArrowRight') this.seek(this.n + 1);
    else {
      if (this.pointer.key) this.pointer.key(e);
      return undefined;
    }
    e.preventDefault();
    return undefined;
  }

  onPointer(t, e) {
    if (!this.img) return;
    // Touch: two fingers pinch-zoom and pan; one finger annotates.
    if (e.pointerType === 'touch' && t !== 'dblclick') {
      if (t === 'pointerdown') this.touches.set(e.pointerId, this.toCanvas(e));
      if (this.touches.size >= 2 || this.pinch) {
        if (t === 'pointermove' && this.touches.has(e.pointerId)) {
          const before = [...this.touches.values()];
          this.touches.set(e.pointerId, this.toCanvas(e));
          const after = [...this.touches.values()];
          const mid = (ps) => [(ps[0][0] + ps[1][0]) / 2, (ps[0][1] + ps[1][1]) / 2];
          const dist = (ps) => Math.hypot(ps[0][0] - ps[1][0], ps[0][1] - ps[1][1]) || 1;
          const [m0, m1] = [mid(before), mid(after)];
          this.panBy((m0[0] - m1[0]) / this.zoom, (m0[1] - m1[1]) / this.zoom);
          this.zoomBy(dist(after) / dist(before), m1[0], m1[1]);
        }
        this.pinch = true;
        if (t === 'pointerup' || t === 'pointercancel') {
          this.touches.delete(e.pointerId);
          if (!this.touches.size) this.pinch = false;
        }
        e.preventDefault();
        return;
      }
      if (t === 'pointerup' || t === 'pointercancel') this.touches.delete(e.pointerId);
    }
    // Pan: middle or right button, or Space held.
    if (t === 'pointerdown' && (e.button === 1 || e.button === 2 || this.space)) {
      this.canvas.setPointerCapture(e.pointerId);
      this.panning = { id: e.pointerId, at: this.toCanvas(e) };
      e.preventDefault();
      return;
    }
    if (this.panning && this.panning.id === e.pointerId) {
      if (t === 'pointermove') {
        const q = this.toCanvas(e);
        this.panBy((this.panning.at[0] - q[0]) / this.zoom, (this.panning.at[1] - q[1]) / this.zoom);
        this.panning.at = q;
      } else if (t === 'pointerup' || t === 'pointercancel') {
        this.panning = null;
      }
      return;
    }
    if (t === 'pointercancel') return;
    const h = this.pointer[t === 'pointerdown' ? 'down' : t === 'pointermove' ? 'move' : t === 'pointerup' ? 'up' : 'dbl'];
    if (!h) return;
    if (t === 'pointerdown') this.canvas.setPointerCapture(e.pointerId);
    if (h(this.toImage(e), e) !== false) this.draw();
  }

  /** source: {frameURL(n), count, width, height, fps} */
  async setSource(src) {
    this.src = src;
    this.cache = new FrameCache();
    this.count = src ? src.count : 0;
    const on = !!src && this.count > 0;
    for (const c of [this.slider, this.num, this.prev, this.next]) c.disabled = !on || this.count < 2;
    this.controls.hidden = on && this.count < 2;
    this.slider.max = String(Math.max(0, this.count - 1));
    this.num.max = String(Math.max(0, this.count - 1));
    this.img = null;
    this.zoom = 1;
    this.ox = 0;
    this.oy = 0;
    if (src) {
      this.canvas.width = src.width;
      this.canvas.height = src.height;
      fitWidth(this.canvas, src.width, src.height);
      await this.seek(0, true);
    } else {
      this.canvas.getContext('2d').clearRect(0, 0, this.canvas.width, this.canvas.height);
    }
    this.syncZoom();
  }

  async seek(n, force = false) {
    if (!this.src) return;
    n = Math.max(0, Math.min(this.count - 1, Math.round(n)));
    if (n === this.n && this.img && !force) return;
    this.n = n;
    this.slider.value = String(n);
    this.num.value = String(n);
    const want = n;
    showError(this.error, null);
    try {
      const img = await this.cache.get(this.src.frameURL(n));
      if (this.n !== want) return;
      this.img = img;
      this.canvas.setAttribute('aria-label', `${this.label} ${n} of ${this.count}`);
      this.canvas.dataset.frame = String(n);
      this.draw();
      if (this.onFrame) this.onFrame(n);
    } catch (e) {
      showError(this.error, e);
    }
  }

  // ------------------------------------------------------------ zoom and pan

  /** Zoom to z (1 = the whole frame), keeping canvas point (cx, cy) fixed (default: the centre). */
  setZoom(z, cx = this.canvas.width / 2, cy = this.canvas.height / 2) {
    const nz = Math.min(MAX_ZOOM, Math.max(1, z));
    const px = this.ox + cx / this.zoom;
    const py = this.oy + cy / this.zoom;
    this.zoom = nz;
    this.ox = px - cx / nz;
    this.oy = py - cy / nz;
    this.clampPan();
    this.syncZoom();
    this.draw();
  }

  zoomBy(f, cx, cy) {
    this.setZoom(this.zoom * f, cx, cy);
  }

  /** Pan by (dx, dy) image pixels. */
  panBy(dx, dy) {
    this.ox += dx;
    this.oy += dy;
    this.clampPan();
    this.syncZoom();
    this.draw();
  }

  /** Show image point (x, y) at the centre at zoom z. */
  centreOn(x, y, z = this.zoom) {
    this.zoom = Math.min(MAX_ZOOM, Math.max(1, z));
    this.ox = x - this.canvas.width / (2 * this.zoom);
    this.oy = y - this.canvas.height / (2 * this.zoom);
    this.clampPan();
    this.syncZoom();
    this.draw();
  }

  clampPan() {
    const w = this.canvas.width;
    const h = this.canvas.height;
    this.ox = Math.min(w - w / this.zoom, Math.max(0, this.ox));
    this.oy = Math.min(h - h / this.zoom, Math.max(0, this.oy));
  }

  syncZoom() {
    const d = this.canvas.dataset;
    d.zoom = String(Math.round(this.zoom * 1000) / 1000);
    d.ox = String(Math.round(this.ox * 100) / 100);
    d.oy = String(Math.round(this.oy * 100) / 100);
    this.zoomText.textContent = `${Math.round(this.zoom * 100)}%`;
    this.zoomOut.disabled = this.zoom <= 1;
    this.zoomFit.disabled = this.zoom <= 1;
    this.zoomIn.disabled = this.zoom >= MAX_ZOOM;
    this.canvas.classList.toggle('zoomed', this.zoom > 1);
  }

  draw() {
    const ctx = this.canvas.getContext('2d');
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, this.canvas.width, this.canvas.height);
    const z = this.zoom;
    ctx.setTransform(z, 0, 0, z, -this.ox * z, -this.oy * z);
    // Zoomed in, show the real pixels (no blur) so joints land on them.
    ctx.imageSmoothingEnabled = z < 2;
    if (this.img) ctx.drawImage(this.img, 0, 0, this.canvas.width, this.canvas.height);
    if (this.overlay) this.overlay(ctx, this.n, this);
    ctx.setTransform(1, 0, 0, 1, 0, 0);
  }

  /** Image pixels per CSS pixel at the current zoom (size markers and hit radii with it). */
  get scale() {
    const r = this.canvas.getBoundingClientRect();
    return (r.width ? this.canvas.width / r.width : 1) / this.zoom;
  }

  /** Canvas (backing store) coordinates of a pointer event. */
  toCanvas(e) {
    const r = this.canvas.getBoundingClientRect();
    return [((e.clientX - r.left) / r.width) * this.canvas.width, ((e.clientY - r.top) / r.height) * this.canvas.height];
  }

  /** Image coordinates (pixel centres at integers) of a pointer event. */
  toImage(e) {
    const [cx, cy] = this.toCanvas(e);
    return [this.ox + cx / this.zoom - 0.5, this.oy + cy / this.zoom - 0.5];
  }
}
