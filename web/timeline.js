// The per-joint confidence timeline of a sprites.track result (thesis
// §3.3.1): one row per joint, one column per frame, coloured by the
// tracker's confidence (green tracked, amber interpolated, red lost/held,
// white corrected), the current frame marked, first failures ticked. Click
// or drag to seek; "next low-confidence frame" jumps to the next frame where
// any joint falls below the threshold.

import { el } from './ui.js';
import { NAMES, J } from './skeleton.js';

/** Frames (ascending) where some joint's confidence is below `below`. */
export function lowFrames(frames, below = 0.5) {
  const out = [];
  frames.forEach((f, n) => {
    if (n > 0 && (f.confidence || []).some((c) => c != null && c < below)) out.push(n);
  });
  return out;
}

/** The first frame after `n` in `low` (ascending), wrapping to the first; null when empty. */
export function nextLow(low, n) {
  if (!low.length) return null;
  return low.find((f) => f > n) ?? low[0];
}

function colour(c) {
  if (c == null) return '#333';
  if (c >= 0.999) return '#e8f4ff';
  if (c >= 0.5) return `rgb(${Math.round(40 + (1 - c) * 200)}, ${Math.round(150 + c * 80)}, 70)`;
  if (c >= 0.25) return '#e0a020';
  return '#d03030';
}

export class ConfidenceTimeline {
  /** onSeek(frame). */
  constructor({ onSeek, threshold = 0.5 } = {}) {
    this.onSeek = onSeek;
    this.threshold = threshold;
    this.frames = [];
    this.firstFailure = [];
    this.corrections = [];
    this.n = 0;
    this.canvas = el('canvas', { class: 'timeline', role: 'img', 'aria-label': 'Per-joint tracking confidence by frame (click to go to a frame)' });
    this.canvas.height = J * 6 + 12;
    this.nextBtn = el('button', { type: 'button' }, 'Next low-confidence frame');
    this.info = el('span', { class: 'hint' });
    this.root = el('div', { class: 'confidence-timeline' }, this.canvas, el('div', { class: 'row' }, this.nextBtn, ' ', this.info));
    this.root.hidden = true;
    this.nextBtn.addEventListener('click', () => {
      const f = nextLow(this.low, this.n);
      if (f != null && this.onSeek) this.onSeek(f);
    });
    let down = false;
    const seekAt = (e) => {
      if (!this.frames.length) return;
      const r = this.canvas.getBoundingClientRect();
      const f = Math.floor(((e.clientX - r.left) / r.width) * this.frames.length);
      const n = Math.max(0, Math.min(this.frames.length - 1, f));
      if (n !== this.n && this.onSeek) this.onSeek(n);
    };
    this.canvas.addEventListener('pointerdown', (e) => {
      down = true;
      this.canvas.setPointerCapture(e.pointerId);
      seekAt(e);
    });
    this.canvas.addEventListener('pointermove', (e) => down && seekAt(e));
    this.canvas.addEventListener('pointerup', () => (down = false));
    this.canvas.addEventListener('mousemove', (e) => {
      if (!this.frames.length) return;
      const r = this.canvas.getBoundingClientRect();
      const f = Math.floor(((e.clientX - r.left) / r.width) * this.frames.length);
      const j = Math.floor(((e.clientY - r.top) / r.height) * this.canvas.height / 6 - 1 / 3);
      const c = this.frames[f] && this.frames[f].confidence ? this.frames[f].confidence[j] : null;
      this.canvas.title = j >= 0 && j < J ? `frame ${f}, joint ${j} ${NAMES[j]}: confidence ${c == null ? '—' : c.toFixed(2)}` : '';
    });
  }

  /** A tracking result: its skeleton frames, the per-joint first failures, the corrections. */
  set({ frames, firstFailure = [], corrections = [] }) {
    this.frames = frames || [];
    this.firstFailure = firstFailure || [];
    this.corrections = corrections;
    this.low = lowFrames(this.frames, this.threshold);
    this.root.hidden = !this.frames.length;
    this.root.dataset.low = String(this.low.length);
    this.info.textContent = this.low.length
      ? `${this.low.length} of ${this.frames.length} frames have a joint below confidence ${this.threshold}`
      : 'every joint is tracked with good confidence';
    this.nextBtn.disabled = !this.low.length;
    this.draw();
  }

  /** The current frame. */
  at(n) {
    this.n = n;
    this.draw();
  }

  draw() {
    const F = this.frames.length;
    if (!F) return;
    const c = this.canvas;
    const w = Math.max(200, Math.min(1600, F));
    if (c.width !== w) c.width = w;
    const ctx = c.getContext('2d');
    ctx.fillStyle = '#222';
    ctx.fillRect(0, 0, c.width, c.height);
    const fw = c.width / F;
    for (let n = 0; n < F; n++) {
      const conf = this.frames[n].confidence || [];
      for (let j = 0; j < J; j++) {
        ctx.fillStyle = n === 0 ? '#e8f4ff' : colour(conf[j]);
        ctx.fillRect(Math.floor(n * fw), 2 + j * 6, Math.ceil(fw), 5);
      }
    }
    // First failures: a red tick above the row; corrections: white ticks below.
    ctx.fillStyle = '#ff4040';
    this.firstFailure.forEach((f, j) => f != null && ctx.fillRect(Math.floor(f * fw), 2 + j * 6, Math.max(2, fw), 1));
    ctx.fillStyle = '#fff';
    for (const k of this.corrections) ctx.fillRect(Math.floor(k.frame * fw), 2 + k.joint * 6 + 4, Math.max(2, fw), 1);
    ctx.fillStyle = '#fff';
    ctx.fillRect(Math.floor(this.n * fw + fw / 2) - 1, 0, 2, c.height);
    c.dataset.frame = String(this.n);
  }
}
