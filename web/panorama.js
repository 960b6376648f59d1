// Augmented panoramic video (thesis ch. 4): upload a pan/tilt/zoom clip, run
// panorama.register / background / segment / augment, view the topology
// drawing and the panorama, set virtual-camera keyframes on a timeline,
// render and play. Each step's params form is rendered from the kind's JSON
// Schema (GET /v1/kinds, kindform.js); only the keyframe timeline is the page's.
// The chosen video, the camera keyframes, every form's params and the
// registration are a draft on the server (per video), restored after a reload.

import * as api from './api.js';
import {
  el, numberInput, errorSlot, showError, action, section, figure,
  AssetPicker, FrameView, assetSource, Player, JobProgress, runJob,
  summaryTable, warningList, Draft, lastChoice, rememberChoice, assets, status, needs,
} from './ui.js';
import { linePlot, topologyPlot } from './plots.js';
import { kindForm } from './kindform.js';

export function mount(root) {
  const s = { asset: null, reg: null };
  const view = new FrameView({ label: 'Panorama source frame' });
  const picker = new AssetPicker({
    label: 'Panning video', kind: 'video', accept: 'video/*,.y4m,.zip,.tar',
    onChange: async (a) => {
      s.asset = a;
      s.reg = null;
      regState.textContent = 'Not registered yet.';
      regOut.replaceChildren();
      if (a) rememberChoice('panorama.video', a.id);
      view.setSource(assetSource(a));
      drawCamera();
      const doc = await draft.open(a ? `panorama.${a.id}` : null);
      if (doc && s.asset === a) await restore(a, doc);
    },
  });
  lastChoice('panorama.video').then((id) => {
    if (id && !s.asset && assets.get(id)) picker.set(id);
  });

  // Work that survives a reload: keyframes, params and the registration, per video.
  const draft = new Draft(root);
  function saveDraft() {
    if (!s.asset || s.restoring || draft.key !== `panorama.${s.asset.id}`) return;
    draft.save(() => ({
      keyframes: keyframes(),
      registration: s.reg ? s.reg.id : null,
      params: { register: regForm.draft(), background: bgForm.draft(), segment: segForm.draft(), augment: augForm.draft() },
    }));
  }
  async function restore(a, doc) {
    s.restoring = true;
    try {
      const ps = doc.params || {};
      regForm.set(ps.register);
      bgForm.set(ps.background);
      segForm.set(ps.segment);
      augForm.set(ps.augment);
      kfBody.replaceChildren();
      for (const k of Array.isArray(doc.keyframes) ? doc.keyframes : []) addKf(k);
      if (doc.registration) {
        const job = await api.getJSON(`/v1/jobs/${doc.registration}`).catch(() => null);
        if (job && job.status === 'succeeded' && s.asset === a) await showRegistration(job);
      }
      drawCamera();
    } finally {
      s.restoring = false;
    }
    root.dataset.draftKeyframes = String(keyframes().length);
    status(`Restored the saved draft of ${a.filename || a.id}: ${keyframes().length} camera keyframe(s)${s.reg ? ', its registration' : ''}`);
  }
  const needReg = () => {
    if (!s.asset) throw new Error('choose a video first');
    if (!s.reg) throw new Error('run the registration first');
    return { video: s.asset.id, registration: s.reg.id };
  };

  // register
  const regForm = kindForm('panorama.register', { onChange: () => saveDraft() });
  const regBtn = el('button', { type: 'button', class: 'primary' }, 'Register (panorama.register)');
  const regProg = new JobProgress();
  const regErr = errorSlot();
  const regState = el('div', { class: 'hint', 'aria-live': 'polite' }, 'Not registered yet.');
  const regOut = el('div', { class: 'figs' });
  regBtn.addEventListener('click', () => action(regBtn, regErr, async () => {
    if (!s.asset) throw new Error('choose a video first');
    const job = await runJob({ kind: 'panorama.register', inputs: { video: s.asset.id }, params: regForm.value() }, regProg);
    await showRegistration(job);
    saveDraft();
  }));
  async function showRegistration(job) {
    s.reg = job;
    const doc = await api.getJSON(api.outputOf(job, 'registration').url);
    regState.replaceChildren(`Registered to frame ${doc.reference}; ${doc.unlinked.length} unlinked frame(s).`,
      warningList({ warnings: [...new Set([...(doc.warnings || []), ...(job.warnings || [])])] }));
    regOut.replaceChildren(topologyPlot(doc), figure('Topology (frame outlines and links)', api.outputOf(job, 'topology').url), figure('Mosaic', api.outputOf(job, 'mosaic').url));
    root.dataset.registered = job.id;
  }

  // background
  const bgForm = kindForm('panorama.background', { onChange: () => saveDraft() });
  const bgBtn = el('button', { type: 'button' }, 'Static background (panorama.background)');
  const bgProg = new JobProgress();
  const bgErr = errorSlot();
  const bgOut = el('div', { class: 'figs' });
  bgBtn.addEventListener('click', () => action(bgBtn, bgErr, async () => {
    const job = await runJob({ kind: 'panorama.background', inputs: needReg(), params: bgForm.value() }, bgProg);
    bgOut.replaceChildren(...['background', 'projected', 'coverage'].filter((n) => api.outputOf(job, n)).map((n) => figure(n === 'background' ? 'Panorama (static background)' : n, api.outputOf(job, n).url)), warningList(job));
  }));

  // segment
  const segForm = kindForm('panorama.segment', { onChange: () => saveDraft() });
  const segBtn = el('button', { type: 'button' }, 'Segment actors (panorama.segment)');
  const segProg = new JobProgress();
  const segErr = errorSlot();
  const segOut = el('div', { class: 'figs' });
  const masks = new Player({ label: 'Foreground masks video' });
  segBtn.addEventListener('click', () => action(segBtn, segErr, async () => {
    const job = await runJob({ kind: 'panorama.segment', inputs: needReg(), params: segForm.value() }, segProg);
    segOut.replaceChildren(figure('Dynamic background (orange)', api.outputOf(job, 'labels').url), warningList(job));
    await masks.load(job, 'masks');
  }));

  // augment: camera keyframes
  const kfBody = el('tbody');
  const addKf = (k = { frame: 0, pan_deg: 0, tilt_deg: 0, roll_deg: 0 }) => {
    const ins = ['frame', 'pan_deg', 'tilt_deg', 'roll_deg'].map((n) => {
      const i = numberInput(k[n], { step: n === 'frame' ? 1 : 0.5, min: n === 'frame' ? 0 : undefined });
      i.dataset.name = n;
      i.setAttribute('aria-label', n.replace('_deg', ' (°)'));
      i.addEventListener('input', () => {
        drawCamera();
        saveDraft();
      });
      return i;
    });
    const tr = el('tr', {}, ...ins.map((i) => el('td', {}, i)),
      el('td', {}, el('button', { type: 'button', class: 'small', onclick: () => {
        tr.remove();
        drawCamera();
        saveDraft();
      } }, 'Remove')));
    kfBody.append(tr);
    drawCamera();
    saveDraft();
  };
  const keyframes = () => [...kfBody.children].map((tr) => Object.fromEntries([...tr.querySelectorAll('input')].map((i) => [i.dataset.name, +i.value || 0])))
    .sort((a, b) => a.frame - b.frame);
  const kfTable = el('table', { class: 'vehicles keyframes-table' }, el('caption', {}, 'Camera keyframes (empty = the stabilised original path)'),
    el('thead', {}, el('tr', {}, ...['Frame', 'Pan °', 'Tilt °', 'Roll °', ''].map((h) => el('th', { scope: 'col' }, h)))), kfBody);
  const addKfBtn = el('button', { type: 'button' }, 'Add keyframe at the current frame');
  addKfBtn.addEventListener('click', () => addKf({ frame: view.n, pan_deg: 0, tilt_deg: 0, roll_deg: 0 }));
  const camCanvas = el('canvas', { class: 'timeline', width: 800, height: 90, role: 'img', 'aria-label': 'Camera path: pan (yellow) and tilt (blue) over frames' });
  function drawCamera() {
    const c = camCanvas;
    const ctx = c.getContext('2d');
    ctx.clearRect(0, 0, c.width, c.height);
    const n = s.asset && s.asset.video ? s.asset.video.frame_count : 100;
    const ks = keyframes();
    const m = Math.max(10, ...ks.map((k) => Math.max(Math.abs(k.pan_deg), Math.abs(k.tilt_deg))));
    const X = (f) => 10 + (f / Math.max(1, n - 1)) * (c.width - 20);
    const Y = (d) => c.height / 2 - (d / m) * (c.height / 2 - 8);
    ctx.fillStyle = '#2d3a57';
    ctx.fillRect(10, c.height / 2, c.width - 20, 1);
    for (const [key, col] of [['pan_deg', '#f2d13a'], ['tilt_deg', '#4aa8ff']]) {
      ctx.strokeStyle = col;
      ctx.fillStyle = col;
      ctx.beginPath();
      ks.forEach((k, i) => (i ? ctx.lineTo(X(k.frame), Y(k[key])) : ctx.moveTo(X(k.frame), Y(k[key]))));
      ctx.stroke();
      for (const k of ks) ctx.fillRect(X(k.frame) - 2, Y(k[key]) - 2, 4, 4);
    }
    ctx.fillStyle = '#9aa4b8';
    ctx.font = '10px sans-serif';
    ctx.fillText(`±${m}°`, 12, 10);
    ctx.fillText(`frame ${n - 1}`, c.width - 60, c.height - 4);
  }
  const augForm = kindForm('panorama.augment', { omit: ['keyframes'], onChange: () => saveDraft() });
  const augBtn = el('button', { type: 'button', class: 'primary' }, 'Render (panorama.augment)');
  const augProg = new JobProgress();
  const augErr = errorSlot();
  const augOut = el('div', { class: 'figs' });
  const player = new Player({ label: 'Augmented wide-angle video' });
  augBtn.addEventListener('click', () => action(augBtn, augErr, async () => {
    const params = { ...augForm.value(), keyframes: keyframes() };
    const job = await runJob({ kind: 'panorama.augment', inputs: needReg(), params }, augProg);
    augOut.replaceChildren(figure('Panorama used for filling', api.outputOf(job, 'panorama').url));
    const sum = api.outputOf(job, 'summary');
    if (sum) {
      const d = await api.getJSON(sum.url);
      augOut.append(focalPlot(d));
      const { calibration, ...rest } = d;
      const cal = calibration ? { ...calibration } : null;
      if (cal) delete cal.frames;
      augOut.append(summaryTable(cal ? { ...rest, calibration: cal } : rest, 'Summary'));
    }
    augOut.append(warningList(job));
    // Not awaited: the button is free once the job is done; the player shows its own loading and errors.
    player.load(job, 'video');
  }));

  root.append(el('h2', {}, 'Augmented panoramic video'),
    needs('a video from a camera that pans, tilts or zooms about a fixed point (a static camera cannot be registered: the page warns), with some frames overlapping one another.', 'demo-out/pan.y4m'),
    el('div', { class: 'cols' },
      section('1 · Video', picker.root, view.root, draft.info),
      section('2 · Registration',
        regForm.root, el('div', { class: 'row' }, regBtn), regProg.root, regErr, regState)),
    section('Registration results', regOut),
    el('div', { class: 'cols' },
      section('3 · Background', bgForm.root, el('div', { class: 'row' }, bgBtn), bgProg.root, bgErr, bgOut),
      section('4 · Segmentation', segForm.root, el('div', { class: 'row' }, segBtn), segProg.root, segErr, segOut, masks.root)),
    section('5 · Virtual camera and rendering',
      kfTable, el('div', { class: 'row' }, addKfBtn), camCanvas,
      augForm.root, el('div', { class: 'row' }, augBtn),
      augProg.root, augErr, augOut, player.root));
  showError(regErr, null);
  drawCamera();
}

/** The focal length per frame of a panorama.augment summary (calibration), and the virtual camera's. */
function focalPlot(d) {
  const frames = (d.calibration && d.calibration.frames) || [];
  const xs = frames.map((_, i) => i);
  const series = [{ name: 'estimated (original camera)', ys: frames.map((f) => (f && f.k ? f.k[0][0] : null)), colour: '#4aa8ff' }];
  if (Array.isArray(d.focal)) series.push({ name: 'virtual camera', ys: d.focal.map(Number), colour: '#f2d13a' });
  else if (Number.isFinite(d.focal)) series.push({ name: 'virtual camera', ys: xs.map(() => d.focal), colour: '#f2d13a' });
  return linePlot({ title: 'Focal length per frame (pixels)', xs, series, xlabel: 'frame', ylabel: 'focal px' });
}
