// The 21-joint human topology of the API, skeleton drawing, and a joint
// editor that places joints by click and moves them by drag or keyboard.

import { el, field, nextId } from './ui.js';

export const NAMES = [
  'pelvis', 'spine', 'neck', 'head', 'head_top',
  'left_shoulder', 'left_elbow', 'left_wrist', 'left_hand',
  'right_shoulder', 'right_elbow', 'right_wrist', 'right_hand',
  'left_hip', 'left_knee', 'left_ankle', 'left_foot',
  'right_hip', 'right_knee', 'right_ankle', 'right_foot',
];
export const PARENTS = [null, 0, 1, 2, 3, 2, 5, 6, 7, 2, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19];
export const J = NAMES.length;

const side = (j) => (NAMES[j].startsWith('left') ? 'l' : NAMES[j].startsWith('right') ? 'r' : 'c');
const COLORS = { l: '#35c46a', r: '#e0663a', c: '#f2d13a' };

/**
 * Draw `joints` ([[x, y] | null] × 21) on ctx (image coordinates).
 * opts: {scale, selected, confidence, color, alpha}
 */
export function drawSkeleton(ctx, joints, opts = {}) {
  if (!joints) return;
  const s = opts.scale || 1;
  ctx.save();
  ctx.globalAlpha = opts.alpha ?? 1;
  ctx.lineWidth = 2.5 * s;
  ctx.lineCap = 'round';
  for (let j = 0; j < joints.length; j++) {
    const p = joints[j];
    const q = PARENTS[j] === null ? null : joints[PARENTS[j]];
    if (!p || !q) continue;
    ctx.strokeStyle = opts.color || COLORS[side(j)];
    ctx.beginPath();
    ctx.moveTo(p[0] + 0.5, p[1] + 0.5);
    ctx.lineTo(q[0] + 0.5, q[1] + 0.5);
    ctx.stroke();
  }
  for (let j = 0; j < joints.length; j++) {
    const p = joints[j];
    if (!p) continue;
    const c = opts.confidence ? opts.confidence[j] : 1;
    ctx.fillStyle = c < 0.5 ? '#ff2d55' : (opts.color || COLORS[side(j)]);
    ctx.strokeStyle = '#000';
    ctx.lineWidth = 1 * s;
    ctx.beginPath();
    ctx.arc(p[0] + 0.5, p[1] + 0.5, (j === opts.selected ? 5 : 3.2) * s, 0, Math.PI * 2);
    ctx.fill();
    ctx.stroke();
    if (j === opts.selected) {
      ctx.strokeStyle = '#fff';
      ctx.lineWidth = 1.5 * s;
      ctx.beginPath();
      ctx.arc(p[0] + 0.5, p[1] + 0.5, 8 * s, 0, Math.PI * 2);
      ctx.stroke();
    }
  }
  ctx.restore();
}

export function nearestJoint(joints, p, radius) {
  let best = -1;
  let bd = radius * radius;
  (joints || []).forEach((q, j) => {
    if (!q) return;
    const d = (q[0] - p[0]) ** 2 + (q[1] - p[1]) ** 2;
    if (d <= bd) {
      bd = d;
      best = j;
    }
  });
  return best;
}

/**
 * Joint editing on a FrameView-like canvas: click places the selected joint
 * (then selects the next unplaced one), drag moves the nearest joint, arrow
 * keys with Alt move the selected joint by one pixel. A joint list (buttons)
 * selects which joint is placed next.
 *
 * getJoints() / setJoint(j, [x, y]) let the owner decide where joints live
 * (e.g. a tracked frame, where a drag becomes a correction).
 */
export class JointEditor {
  constructor({ getJoints, setJoint, onChange, label = 'Joints' }) {
    this.getJoints = getJoints;
    this.setJoint = setJoint;
    this.onChange = onChange;
    this.selected = 0;
    this.drag = -1;
    this.enabled = true;
    const lid = nextId('jl');
    this.list = el('ol', { class: 'joint-list', id: lid, 'aria-label': label });
    this.buttons = NAMES.map((n, j) => {
      const b = el('button', { type: 'button', class: 'joint', dataset: { joint: String(j) }, onclick: () => this.select(j) }, `${j} ${n}`);
      this.list.append(el('li', {}, b));
      return b;
    });
    this.current = el('p', { class: 'current-joint', 'aria-live': 'polite' });
    this.root = el('div', { class: 'joint-editor' }, this.current, this.list);
    this.refresh();
  }
  select(j) {
    this.selected = j;
    this.refresh();
    if (this.onChange) this.onChange('select');
  }
  refresh() {
    const js = this.getJoints() || [];
    this.buttons.forEach((b, j) => {
      b.classList.toggle('placed', !!js[j]);
      b.classList.toggle('selected', j === this.selected);
      b.setAttribute('aria-pressed', j === this.selected ? 'true' : 'false');
    });
    const placed = js.filter(Boolean).length;
    const j = this.selected;
    this.current.textContent = j < 0
      ? `${placed}/21 placed · drag a joint to move it`
      : js[j]
        ? `Selected ${j} ${NAMES[j]} · ${placed}/21 placed · drag a joint to move it; Alt+arrows on the frame nudge the selected one`
        : `Click to place ${j} ${NAMES[j]} · ${placed}/21 placed · drag a joint to move it`;
  }
  /** Pointer handlers for FrameView({pointer}). */
  pointer(view) {
    return {
      down: (p) => {
        if (!this.enabled) return false;
        const js = this.getJoints() || [];
        // Placing the selected (unplaced) joint wins over dragging a neighbour:
        // hands and wrists, feet and ankles are only a few pixels apart.
        const placing = this.selected >= 0 && !js[this.selected];
        const j = placing ? -1 : nearestJoint(js, p, 8 * view.scale);
        if (j >= 0) {
          this.drag = j;
          this.selected = j;
          this.moved = false;
        } else if (this.selected >= 0) {
          this.setJoint(this.selected, p);
          const next = NAMES.findIndex((_, k) => k > this.selected && !(this.getJoints() || [])[k]);
          const any = NAMES.findIndex((_, k) => !(this.getJoints() || [])[k]);
          this.selected = next >= 0 ? next : any;
        }
        this.refresh();
        if (this.onChange) this.onChange('place');
        return true;
      },
      move: (p) => {
        if (this.drag < 0) return false;
        this.moved = true;
        this.setJoint(this.drag, p, { dragging: true });
        return true;
      },
      up: (p) => {
        if (this.drag < 0) return false;
        const j = this.drag;
        this.drag = -1;
        if (this.moved) this.setJoint(j, p);
        this.refresh();
        if (this.onChange) this.onChange('move');
        return true;
      },
      key: (e) => {
        if (!e.altKey || this.selected < 0) return;
        const d = { ArrowLeft: [-1, 0], ArrowRight: [1, 0], ArrowUp: [0, -1], ArrowDown: [0, 1] }[e.key];
        const q = (this.getJoints() || [])[this.selected];
        if (!d || !q) return;
        e.preventDefault();
        this.setJoint(this.selected, [q[0] + d[0], q[1] + d[1]]);
        view.draw();
        if (this.onChange) this.onChange('move');
      },
    };
  }
}

/** Round joint coordinates for display/JSON. */
export const roundJoints = (js) => js.map((p) => (p ? [Math.round(p[0] * 10) / 10, Math.round(p[1] * 10) / 10] : null));

/** A labelled JSON textarea: returns {wrap, input}. */
export function jsonArea(label, rows = 5) {
  return field(label, el('textarea', { rows, spellcheck: 'false', class: 'json' }));
}

/** Linear interpolation of two poses. */
export function lerpPose(a, b, t) {
  return a.map((p, j) => (p && b[j] ? [p[0] + (b[j][0] - p[0]) * t, p[1] + (b[j][1] - p[1]) * t] : p || b[j]));
}

/** A sequence of `total` frames through keyposes spaced evenly. */
export function interpolatePoses(keys, total) {
  if (keys.length === 0) return [];
  if (keys.length === 1) return Array.from({ length: total }, () => keys[0].map((p) => p && [...p]));
  const out = [];
  for (let i = 0; i < total; i++) {
    const u = (i / Math.max(1, total - 1)) * (keys.length - 1);
    const k = Math.min(keys.length - 2, Math.floor(u));
    out.push(lerpPose(keys[k], keys[k + 1], u - k));
  }
  return out;
}
