// The per-joint confidence timeline of a sprites.track result (thesis
// §3.3.1): one row per joint, one column per frame, coloured by the
// tracker's confidence (green tracked, amber interpolated, red lost/held,
// white corrected), the current frame marked, first failures ticked. Click
// or drag to seek; "next low-confidence frame" jumps to the next frame where
// any joint falls below the threshold. The corrections the tracker accepts
// are edited here too: drag over a joint's row (or every row) to mark it
// occluded in those frames (`options.occlusions`, interpolated by the
// tracker); locks (corrections at a joint's current position) are ticked
// like corrections. Occlusion marks are blue bands; the frame the last
// re-track started from is a dashed line.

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

/** Row (joint) of a pointer event on the timeline canvas, or -1. */
function rowAt(canvas, e) {
  const r = canvas.getBoundingClientRect();
  const y = ((e.clientY - r.top) / r.height) * canvas.height;
  const j = Math.floor((y - 2) / 6);
  return j >= 0 && j < J ? j : -1;
}

export class ConfidenceTimeline {
  /**
   * onSeek(frame); onMark({start, end, joints}) when the user marks an
   * occlusion by dragging (joints: [j], or [] for every joint).
   */
  constructor({ onSeek, onMark, threshold = 0.5 } = {}) {
    this.onSeek = onSeek;
    this.onMark = onMark;
    this.threshold = threshold;
    this.frames = [];
    this.firstFailure = [];
    this.corrections = [];
    this.occlusions = [];
    this.from = null;
    this.marking = null; // {start, end, joints} while dragging a mark
    this.n = 0;
    this.canvas = el('canvas', { class: 'timeline', role: 'img', 'aria-label': 'Per-joint tracking confidence by frame (click to go to a frame)' });
    this.canvas.height = J * 6 + 12;
    this.nextBtn = el('button', { type: 'button' }, 'Next low-confidence frame');
    this.info = el('span', { class: 'hint' });
    this.mode = el('select', { 'aria-label': 'Dragging on the timeline' },
      el('option', { value: 'seek' }, 'drag on the timeline: go to a frame'),
      el('option', { value: 'joint' }, 'drag on a joint’s row: mark it occluded'),
      el('option', { value: 'all' }, 'drag: mark every joint occluded'));
    this.root = el('div', { class: 'confidence-timeline' }, this.canvas, el('div', { class: 'row' }, this.nextBtn, this.mode, ' ', this.info));
    this.root.hidden = true;
    this.nextBtn.addEventListener('click', () => {
      const f = nextLow(this.low, this.n);
      if (f != null && this.onSeek) this.onSeek(f);
    });
    let down = false;
    const frameAt = (e) => {
      const r = this.canvas.getBoundingClientRect();
      const f = Math.floor(((e.clientX - r.left) / r.width) * this.frames.length);
      return Math.max(0, Math.min(this.frames.length - 1, f));
    };
    const seekAt = (e) => {
      if (!this.frames.length) return;
      const n = frameAt(e);
      if (n !== this.n && this.onSeek) this.onSeek(n);
    };
    this.canvas.addEventListener('pointerdown', (e) => {
      if (!this.frames.length) return;
      down = true;
      this.canvas.setPointerCapture(e.pointerId);
      // Shift+drag marks the joint under the pointer whatever the mode.
      const mode = e.shiftKey && this.mode.value === 'seek' ? 'joint' : this.mode.value;
      if (mode === 'seek') return seekAt(e);
      const j = rowAt(this.canvas, e);
      if (mode === 'joint' && j < 0) return;
      const f = frameAt(e);
      this.marking = { anchor: f, start: f, end: f, joints: mode === 'all' ? [] : [j] };
      this.draw();
    });
    this.canvas.addEventListener('pointermove', (e) => {
      if (!down) return;
      if (!this.marking) return seekAt(e);
      const f = frameAt(e);
      this.marking.start = Math.min(this.marking.anchor, f);
      this.marking.end = Math.max(this.marking.anchor, f);
      this.draw();
    });
    this.canvas.addEventListener('pointerup', () => {
      down = false;
      const m = this.marking;
      this.marking = null;
      if (m) {
        // Frame 0 holds the user's own joints: it cannot be occluded.
        const start = Math.max(1, m.start);
        if (m.end >= start && this.onMark) this.onMark({ start, end: m.end, joints: m.joints });
        this.draw();
      }
    });
    this.canvas.addEventListener('mousemove', (e) => {
      if (!this.frames.length) return;
      const r = this.canvas.getBoundingClientRect();
      const f = Math.floor(((e.clientX - r.left) / r.width) * this.frames.length);
      const j = Math.floor(((e.clientY - r.top) / r.height) * this.canvas.height / 6 - 1 / 3);
      const c = this.frames[f] && this.frames[f].confidence ? this.frames[f].confidence[j] : null;
      this.canvas.title = j >= 0 && j < J ? `frame ${f}, joint ${j} ${NAMES[j]}: confidence ${c == null ? '—' : c.toFixed(2)}` : '';
    });
  }

  /** A tracking result: its skeleton frames, the per-joint first failures, the corrections and occlusion marks. */
  set({ frames, firstFailure = [], corrections = [], occlusions = this.occlusions, from = null }) {
    this.frames = frames || [];
    this.firstFailure = firstFailure || [];
    this.corrections = corrections;
    this.occlusions = occlusions;
    this.from = from;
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
    // Occlusion marks (and the one being dragged): blue bands over their rows.
    const band = (o, colour) => {
      ctx.fillStyle = colour;
      const rows = o.joints && o.joints.length ? o.joints : [...Array(J).keys()];
      const x = Math.floor(o.start * fw);
      const w = Math.max(2, Math.ceil((o.end - o.start + 1) * fw));
      for (const j of rows) ctx.fillRect(x, 2 + j * 6, w, 5);
    };
    for (const o of this.occlusions) band(o, 'rgba(70, 120, 255, 0.75)');
    if (this.marking) band(this.marking, 'rgba(140, 180, 255, 0.6)');
    if (this.from) {
      ctx.fillStyle = '#c9d4ff';
      for (let y = 0; y < c.height; y += 6) ctx.fillRect(Math.floor(this.from * fw), y, 1, 3);
    }
    ctx.fillStyle = '#fff';
    ctx.fillRect(Math.floor(this.n * fw + fw / 2) - 1, 0, 2, c.height);
    c.dataset.frame = String(this.n);
    c.dataset.occlusions = String(this.occlusions.length);
  }
}
