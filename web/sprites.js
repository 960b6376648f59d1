// Articulated video sprites (thesis §3.3): click the 21 joints on the first
// frame, sprites.track, scrub the tracked skeleton, drag joints to correct
// them on any frame and re-track from that frame (the server resumes the
// last tracking job there: `inputs.previous` + `options.resume_from`), import a BVH/AMC target or draw target
// poses, sprites.animate, and view the plot and result next to the targets.
// The params of each step are rendered from the kind's JSON Schema (GET
// /v1/kinds, kindform.js); the page supplies what it draws: the joints, the
// corrections and occlusion marks, the skeleton sequences.

import * as api from './api.js';
import {
  el, field, numberInput, errorSlot, showError, action, status, section, figure,
  AssetPicker, FrameView, assetSource, Player, JobProgress, runJob,
  Draft, lastChoice, rememberChoice, warningList, assets, needs,
} from './ui.js';
import { linePlot } from './plots.js';
import { NAMES, J, drawSkeleton, JointEditor, roundJoints, interpolatePoses } from './skeleton.js';
import { ConfidenceTimeline } from './timeline.js';
import { kindForm, withOwn } from './kindform.js';

export function mount(root) {
  const s = {
    asset: null,
    initial: new Array(J).fill(null),
    track: null, // the latest sprites.track job
    tracked: null, // its skeletons document (a resumed job's holds every frame)
    lastRun: null, // {settings, corrections, occlusions} of the latest run
    corrections: [], // {frame, joint, position, lock?}; a lock pins the tracked position
    occlusions: [], // {start, end, joints} (joints [] = all)
    drag: null, // {frame, joint, position} while dragging
    target: null, // a skeleton sequence document
    keyposes: [],
    editPose: null,
  };

  const jointsAt = (n) => {
    if (!s.tracked || n === 0) return s.initial;
    const f = s.tracked.frames[n];
    const js = f ? f.joints.map((p) => p && [...p]) : new Array(J).fill(null);
    for (const c of s.corrections) if (c.frame === n) js[c.joint] = c.position;
    if (s.drag && s.drag.frame === n) js[s.drag.joint] = s.drag.position;
    return js;
  };
  const confAt = (n) => (s.tracked && n > 0 && s.tracked.frames[n] ? s.tracked.frames[n].confidence : null);

  const view = new FrameView({
    label: 'Sprite frame',
    overlay: (ctx, n, v) => {
      drawSkeleton(ctx, jointsAt(n), { scale: v.scale, selected: editor.selected, confidence: confAt(n) });
      const corr = s.corrections.filter((c) => c.frame === n);
      ctx.save();
      ctx.strokeStyle = '#fff';
      ctx.lineWidth = 1.5 * v.scale;
      for (const c of corr) ctx.strokeRect(c.position[0] - 5 * v.scale, c.position[1] - 5 * v.scale, 10 * v.scale, 10 * v.scale);
      ctx.restore();
      v.canvas.dataset.joints = String(jointsAt(n).filter(Boolean).length);
    },
  });
  const editor = new JointEditor({
    label: 'Joints (click to choose the next joint to place)',
    getJoints: () => jointsAt(view.n),
    setJoint: (j, p, { dragging } = {}) => {
      const q = [Math.round(p[0] * 10) / 10, Math.round(p[1] * 10) / 10];
      if (!s.tracked || view.n === 0) {
        s.initial[j] = q;
        if (!dragging) syncInitial();
        return;
      }
      if (dragging) {
        s.drag = { frame: view.n, joint: j, position: q };
        return;
      }
      s.drag = null;
      s.corrections = s.corrections.filter((c) => !(c.frame === view.n && c.joint === j));
      s.corrections.push({ frame: view.n, joint: j, position: q });
      s.corrections.sort((a, b) => a.frame - b.frame || a.joint - b.joint);
      syncCorrections();
    },
    onChange: () => view.draw(),
  });
  view.pointer = editor.pointer(view);
  // Per-joint confidence under the video; click to go to a frame, drag to mark occlusions.
  const timeline = new ConfidenceTimeline({
    onSeek: (n) => view.seek(n),
    onMark: (m) => {
      s.occlusions.push(m);
      s.occlusions.sort((a, b) => a.start - b.start);
      syncCorrections();
      status(`Marked ${m.joints.length ? `${m.joints[0]} ${NAMES[m.joints[0]]}` : 'every joint'} occluded in frames ${m.start}–${m.end}; re-run the tracking to apply it`);
    },
  });
  /** Show the tracking result in the timeline; `open`: go to its first failure. */
  function showTracking(open) {
    if (!s.tracked) {
      timeline.set({ frames: [] });
      return;
    }
    const first = (s.tracked.tracking && s.tracked.tracking.first_failure) || {};
    const firstFailure = NAMES.map((name) => (first[name] == null ? null : first[name]));
    const from = (s.tracked.tracking && s.tracked.tracking.resumed_from) || 0;
    timeline.set({ frames: s.tracked.frames, firstFailure, corrections: s.corrections, occlusions: s.occlusions, from: from || null });
    const fails = firstFailure.filter((f) => f != null);
    root.dataset.firstFailure = fails.length ? String(Math.min(...fails)) : '';
    // After a re-track, the first failure it can have changed.
    const later = fails.filter((f) => f >= from);
    if (open && later.length) {
      const f = Math.min(...later);
      view.seek(f);
      status(`Tracking lost ${fails.length} joint(s); showing the first failure, frame ${f}: drag the joints back and re-track`);
    }
  }
  view.onFrame = (n) => {
    timeline.at(n);
    editor.refresh();
    frameInfo.textContent = n === 0
      ? 'Frame 0: place or move the initial joints.'
      : s.tracked ? `Frame ${n}: drag a joint to correct it (red = low confidence); corrections restart the tracker there.` : `Frame ${n}: track first; joints are placed on frame 0.`;
  };
  const frameInfo = el('p', { class: 'hint', 'aria-live': 'polite' });

  // Work that survives a reload: joints, corrections and the last tracking job, per video.
  const draft = new Draft(root);
  function saveDraft() {
    // Only into this video's draft (not while switching or restoring).
    if (!s.asset || s.restoring || draft.key !== `sprites.${s.asset.id}`) return;
    draft.save(() => ({
      initial: s.initial,
      corrections: s.corrections,
      occlusions: s.occlusions,
      track_job: s.track && s.track.id,
      last_run: s.lastRun,
      params: { track: trackForm.draft(), animate: animateForm.draft(), import: importForm.draft() },
    }));
  }
  async function restore(a, doc) {
    s.restoring = true;
    try {
      if (Array.isArray(doc.initial) && doc.initial.length === J) s.initial = doc.initial.map((p) => (p ? [+p[0], +p[1]] : null));
      if (Array.isArray(doc.corrections)) s.corrections = doc.corrections;
      if (Array.isArray(doc.occlusions)) s.occlusions = doc.occlusions;
      const ps = doc.params || {};
      trackForm.set(ps.track);
      animateForm.set(ps.animate);
      importForm.set(ps.import);
      // The result is the last tracking job's (older drafts listed segments: the last one's job).
      const segs = Array.isArray(doc.track_segments) ? doc.track_segments : [];
      const id = doc.track_job || (segs.length ? segs[segs.length - 1].job : null);
      const last = id ? await api.getJSON(`/v1/jobs/${id}`).catch(() => null) : null;
      const out = last && last.status === 'succeeded' ? api.outputOf(last, 'skeletons') : null;
      const result = out ? await api.getJSON(out.url).catch(() => null) : null;
      if (result && s.asset === a) {
        s.track = last;
        s.tracked = result;
        s.lastRun = doc.last_run || null;
        root.dataset.tracked = String(s.tracked.frames.length);
        showTracking(false);
      }
      syncInitial();
      syncCorrections();
      editor.select(Math.max(0, s.initial.findIndex((p) => !p)));
    } finally {
      s.restoring = false;
    }
    status(`Restored the saved draft of ${a.filename || a.id}: ${s.initial.filter(Boolean).length} joints, ${s.corrections.length} correction(s)`);
  }
  const picker = new AssetPicker({
    label: 'Sprite video', kind: 'video', accept: 'video/*,.y4m,.zip,.tar,.avi,.mkv,.mp4',
    onChange: async (a) => {
      s.asset = a;
      s.track = null;
      s.tracked = null;
      s.lastRun = null;
      s.corrections = [];
      s.occlusions = [];
      showTracking(false);
      syncCorrections();
      if (a) rememberChoice('sprites.video', a.id);
      await view.setSource(assetSource(a));
      editor.refresh();
      poseView.setSource(assetSource(a));
      const doc = await draft.open(a ? `sprites.${a.id}` : null);
      if (doc && s.asset === a) await restore(a, doc);
    },
  });
  lastChoice('sprites.video').then((id) => {
    if (id && !s.asset && assets.get(id)) picker.set(id);
  });

  const initialJson = field('Initial joints (JSON, 21 [x, y])', el('textarea', { rows: 3, spellcheck: 'false', class: 'json' }));
  const applyInitial = el('button', { type: 'button' }, 'Apply joints JSON');
  const clearInitial = el('button', { type: 'button' }, 'Clear joints');
  const initErr = errorSlot();
  function syncInitial() {
    initialJson.input.value = JSON.stringify(roundJoints(s.initial));
    root.dataset.placed = String(s.initial.filter(Boolean).length);
    saveDraft();
  }
  applyInitial.addEventListener('click', () => {
    showError(initErr, null);
    try {
      const v = JSON.parse(initialJson.input.value);
      if (!Array.isArray(v) || v.length !== J) throw new Error(`expected ${J} [x, y] pairs`);
      s.initial = v.map((p) => (p ? [+p[0], +p[1]] : null));
      syncInitial();
      editor.refresh();
      view.draw();
    } catch (e) {
      showError(initErr, e);
    }
  });
  clearInitial.addEventListener('click', () => {
    s.initial = new Array(J).fill(null);
    editor.select(0);
    syncInitial();
    view.draw();
  });

  // ------------------------------------------------------------ track
  const trackForm = kindForm('sprites.track', {
    omit: ['initial', 'topology', 'options.corrections', 'options.occlusions', 'options.resume_from'],
    open: ['options'],
    labels: { options: 'Tracker settings (sprites.track)', 'options.max_frames': 'Track frames', 'options.lk': 'Lucas–Kanade' },
    onChange: () => saveDraft(),
  });
  const trackBtn = el('button', { type: 'button', class: 'primary' }, 'Track (sprites.track)');
  const trackProg = new JobProgress();
  const trackErr = errorSlot();
  const corrList = el('ul', { class: 'kf-list', 'aria-label': 'Corrections' });
  const occList = el('ul', { class: 'kf-list', 'aria-label': 'Occlusion marks' });
  const lockBtn = el('button', { type: 'button', title: 'Pin the selected joint where it is on this frame: the tracker restarts from there, like a correction' }, 'Lock the selected joint here');
  const lockErr = errorSlot();
  lockBtn.addEventListener('click', () => {
    showError(lockErr, null);
    const j = editor.selected;
    const p = s.tracked && view.n > 0 && j >= 0 ? jointsAt(view.n)[j] : null;
    if (!p) return showError(lockErr, new Error('track first, then choose a frame after 0 and a joint'));
    s.corrections = s.corrections.filter((c) => !(c.frame === view.n && c.joint === j));
    s.corrections.push({ frame: view.n, joint: j, position: [Math.round(p[0] * 10) / 10, Math.round(p[1] * 10) / 10], lock: true });
    s.corrections.sort((a, b) => a.frame - b.frame || a.joint - b.joint);
    syncCorrections();
    status(`Locked ${j} ${NAMES[j]} at frame ${view.n}`);
  });
  const downloadTrack = el('button', { type: 'button', disabled: true }, 'Download the skeletons (JSON)');
  downloadTrack.addEventListener('click', () => {
    if (!s.tracked) return;
    const url = URL.createObjectURL(new Blob([JSON.stringify(s.tracked)], { type: 'application/json' }));
    const a = el('a', { href: url, download: 'skeletons.json' });
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
  });
  const preview = new Player({ label: 'Tracking preview video' });
  const trackInfo = el('div', { class: 'hint', 'aria-live': 'polite' });
  function syncCorrections() {
    corrList.replaceChildren(...s.corrections.map((c, i) => el('li', {}, `frame ${c.frame}: ${c.joint} ${NAMES[c.joint]} ${c.lock ? 'locked at' : '→'} (${c.position[0]}, ${c.position[1]}) `,
      el('button', { type: 'button', class: 'small', onclick: () => view.seek(c.frame) }, 'Go to'),
      el('button', { type: 'button', class: 'small', onclick: () => {
        s.corrections.splice(i, 1);
        syncCorrections();
      } }, 'Delete'))));
    occList.replaceChildren(...s.occlusions.map((o, i) => {
      const start = numberInput(o.start, { min: 1, step: 1 });
      const end = numberInput(o.end, { min: 1, step: 1 });
      start.setAttribute('aria-label', `first occluded frame of mark ${i + 1}`);
      end.setAttribute('aria-label', `last occluded frame of mark ${i + 1}`);
      const edit = () => {
        const a = Math.max(1, Math.round(+start.value || 1));
        const b = Math.max(a, Math.round(+end.value || a));
        Object.assign(o, { start: a, end: b });
        timeline.draw();
        saveDraft();
      };
      start.addEventListener('change', edit);
      end.addEventListener('change', edit);
      return el('li', { class: 'occlusion' }, `${o.joints.length ? o.joints.map((j) => `${j} ${NAMES[j]}`).join(', ') : 'every joint'} occluded in frames `, start, ' – ', end, ' ',
        el('button', { type: 'button', class: 'small', onclick: () => view.seek(o.start) }, 'Go to'),
        el('button', { type: 'button', class: 'small', onclick: () => {
          s.occlusions.splice(i, 1);
          syncCorrections();
        } }, 'Delete'));
    }));
    const edits = s.corrections.length + s.occlusions.length;
    trackBtn.textContent = edits
      ? `Re-run tracking with ${[s.corrections.length ? `${s.corrections.length} correction(s)` : '', s.occlusions.length ? `${s.occlusions.length} occlusion mark(s)` : ''].filter(Boolean).join(' and ')}`
      : 'Track (sprites.track)';
    lockBtn.disabled = !s.tracked;
    downloadTrack.disabled = !s.tracked;
    timeline.corrections = s.corrections;
    timeline.occlusions = s.occlusions;
    timeline.draw();
    view.draw();
    saveDraft();
  }
  trackBtn.addEventListener('click', () => action(trackBtn, trackErr, async () => {
    if (!s.asset) throw new Error('choose a video first');
    const missing = s.initial.findIndex((p) => !p);
    if (missing >= 0) throw new Error(`place all 21 joints on frame 0 first (missing ${missing} ${NAMES[missing]})`);
    const settings = trackForm.value();
    const run = {
      settings: JSON.stringify([settings, s.initial]),
      corrections: s.corrections.map(({ frame, joint, position }) => ({ frame, joint, position })),
      occlusions: s.occlusions.map(({ start, end, joints }) => ({ start, end, joints })),
    };
    const options = {};
    if (run.corrections.length) options.corrections = run.corrections;
    if (run.occlusions.length) options.occlusions = run.occlusions;
    // A re-track after edits from frame k on resumes the last job at k on
    // the server (frames < k are that job's; only k.. is tracked): k is the
    // first edited frame when it holds a correction (a dragged joint), else
    // the latest correction before it; with none, or other settings, the
    // whole clip is tracked again.
    const from = s.tracked ? firstEdited(s.lastRun, run) : 0;
    const k = from > 0 ? resumeFrame(run.corrections, from) : 0;
    const inputs = { video: s.asset.id };
    if (k > 0) {
      options.resume_from = k;
      inputs.previous = s.track.id;
    }
    const params = withOwn(settings, { initial: s.initial, options });
    const job = await runJob({ kind: 'sprites.track', inputs, params }, trackProg);
    s.track = job;
    s.tracked = await api.getJSON(api.outputOf(job, 'skeletons').url);
    s.lastRun = run;
    root.dataset.retrackedFrom = String(k);
    const low = s.tracked.frames.reduce((n, f) => n + (f.confidence || []).filter((c) => c < 0.5).length, 0);
    const t = s.tracked.tracking || {};
    trackInfo.replaceChildren(`Tracked ${t.tracked_frames ?? s.tracked.frames.length} of ${s.tracked.frames.length} frames${k ? ` (re-tracked from frame ${k}; frames 0–${k - 1} kept from the previous run)` : ''}; ${low} joint-frames with low confidence (red).`, warningList(job));
    syncCorrections();
    saveDraft();
    root.dataset.tracked = String(s.tracked.frames.length);
    root.dataset.trackRuns = String(+(root.dataset.trackRuns || 0) + 1);
    view.draw();
    status('Tracking finished: scrub to check the skeleton, drag joints to correct drift');
    // The page opens where tracking first failed.
    showTracking(true);
    preview.load(job, 'preview');
  }));

  // ------------------------------------------------------------ target
  const fileSel = new AssetPicker({ label: 'Motion file (BVH, AMC, COCO/OpenPose JSON)', kind: 'document', accept: '.bvh,.amc,.json,text/plain' });
  const asfSel = new AssetPicker({ label: 'ASF skeleton (for AMC)', kind: 'document', accept: '.asf,text/plain', optional: true });
  // The camera's image size is the source video's (targets and source share a scale).
  const importForm = kindForm('skeleton.import', {
    omit: ['options.camera.width', 'options.camera.height'],
    labels: { options: 'Import settings', 'options.camera': 'Camera (BVH, AMC)' },
  });
  const importBtn = el('button', { type: 'button' }, 'Import (skeleton.import)');
  const importProg = new JobProgress();
  const importErr = errorSlot();
  const importWarn = el('div');
  importBtn.addEventListener('click', () => action(importBtn, importErr, async () => {
    if (!fileSel.asset) throw new Error('choose or upload a motion file');
    const inputs = { file: fileSel.asset.id };
    if (asfSel.asset) inputs.asf = asfSel.asset.id;
    // Project into the source video's frame so targets and source share a scale.
    const own = s.asset && s.asset.video ? { options: { camera: { width: s.asset.video.width, height: s.asset.video.height } } } : {};
    const job = await runJob({ kind: 'skeleton.import', inputs, params: withOwn(importForm.value(), own) }, importProg);
    setTarget(await api.getJSON(api.outputOf(job, 'skeletons').url), 'imported');
    importWarn.replaceChildren(warningList(job));
  }));

  // draw target poses on a frame backdrop
  const poseView = new FrameView({
    label: 'Target pose backdrop',
    overlay: (ctx, n, v) => {
      s.keyposes.forEach((k) => drawSkeleton(ctx, k, { scale: v.scale, alpha: 0.25, color: '#9ab' }));
      if (s.editPose) drawSkeleton(ctx, s.editPose, { scale: v.scale, selected: poseEditor.selected });
    },
  });
  const poseEditor = new JointEditor({
    label: 'Target pose joints',
    getJoints: () => s.editPose,
    setJoint: (j, p) => {
      if (!s.editPose) s.editPose = new Array(J).fill(null);
      s.editPose[j] = [p[0], p[1]];
    },
    onChange: () => poseView.draw(),
  });
  poseView.pointer = poseEditor.pointer(poseView);
  const startPose = el('button', { type: 'button' }, 'Start from the skeleton on this frame');
  const addPose = el('button', { type: 'button' }, 'Add key pose');
  const clearPoses = el('button', { type: 'button' }, 'Clear key poses');
  const poseFrames = numberInput(30, { min: 2, max: 2000, step: 1 });
  const poseFps = numberInput(24, { min: 1, max: 240, step: 1 });
  const usePoses = el('button', { type: 'button' }, 'Use key poses as target');
  const poseErr = errorSlot();
  const poseInfo = el('p', { class: 'hint', 'aria-live': 'polite' });
  startPose.addEventListener('click', () => {
    const src = jointsAt(poseView.n);
    s.editPose = src.map((p) => p && [...p]);
    poseEditor.refresh();
    poseView.draw();
  });
  addPose.addEventListener('click', () => {
    showError(poseErr, null);
    if (!s.editPose || s.editPose.some((p) => !p)) return showError(poseErr, new Error('a key pose needs all 21 joints (start from a skeleton, then drag joints)'));
    s.keyposes.push(s.editPose.map((p) => [...p]));
    poseInfo.textContent = `${s.keyposes.length} key pose(s)`;
    poseView.draw();
  });
  clearPoses.addEventListener('click', () => {
    s.keyposes = [];
    poseInfo.textContent = '0 key poses';
    poseView.draw();
  });
  usePoses.addEventListener('click', () => {
    showError(poseErr, null);
    if (s.keyposes.length < 1) return showError(poseErr, new Error('add at least one key pose'));
    const frames = interpolatePoses(s.keyposes, +poseFrames.value || 30).map((j) => ({ joints: roundJoints(j) }));
    setTarget({ topology: 'human21', fps: +poseFps.value || 24, frames }, 'drawn');
  });

  const targetCanvas = el('canvas', { class: 'target-canvas', width: 320, height: 240, role: 'img', 'aria-label': 'Target skeleton animation' });
  const targetInfo = el('p', { class: 'hint', 'aria-live': 'polite' });
  const targetSlider = el('input', { type: 'range', min: 0, max: 0, value: 0, step: 1 });
  targetSlider.addEventListener('input', () => drawTarget(+targetSlider.value));
  function setTarget(doc, how) {
    s.target = doc;
    targetSlider.max = String(Math.max(0, doc.frames.length - 1));
    targetInfo.textContent = `Target: ${doc.frames.length} frames at ${doc.fps} fps (${how})`;
    root.dataset.target = String(doc.frames.length);
    drawTarget(0);
  }
  function drawTarget(i) {
    const c = targetCanvas;
    if (s.asset && s.asset.video) {
      c.width = s.asset.video.width;
      c.height = s.asset.video.height;
    }
    const ctx = c.getContext('2d');
    ctx.fillStyle = '#111826';
    ctx.fillRect(0, 0, c.width, c.height);
    if (!s.target || !s.target.frames.length) return;
    const f = s.target.frames[Math.min(i, s.target.frames.length - 1)];
    const pts = f.joints.filter(Boolean);
    if (!pts.length) return;
    // Fit the target into the canvas (imports are in their own coordinates).
    const all = s.target.frames.flatMap((g) => g.joints.filter(Boolean));
    const ax = all.map((p) => p[0]);
    const ay = all.map((p) => p[1]);
    const [x0, x1, y0, y1] = [Math.min(...ax), Math.max(...ax), Math.min(...ay), Math.max(...ay)];
    const k = Math.min((c.width * 0.9) / Math.max(1, x1 - x0), (c.height * 0.9) / Math.max(1, y1 - y0));
    const fit = f.joints.map((p) => p && [(p[0] - (x0 + x1) / 2) * k + c.width / 2, (p[1] - (y0 + y1) / 2) * k + c.height / 2]);
    drawSkeleton(ctx, fit, { scale: c.width / 320 });
    ctx.fillStyle = '#ccd';
    ctx.font = `${12 * (c.width / 320)}px sans-serif`;
    ctx.fillText(`target ${i}`, 6, 14 * (c.width / 320));
  }

  // ------------------------------------------------------------ animate
  const animateForm = kindForm('sprites.animate', {
    omit: ['source_skeletons', 'target_skeletons'],
    labels: { options: 'Matching settings (α, β, locks)', synthesize_above: 'Synthesise frames costing above' },
  });
  const animateBtn = el('button', { type: 'button', class: 'primary' }, 'Animate (sprites.animate)');
  const animateProg = new JobProgress();
  const animateErr = errorSlot();
  const results = el('div', { class: 'figs' });
  const player = new Player({ label: 'Animated sprite video' });
  player.video.addEventListener('timeupdate', () => drawTarget(player.frameIndex));
  player.video.addEventListener('seeked', () => drawTarget(player.frameIndex));
  animateBtn.addEventListener('click', () => action(animateBtn, animateErr, async () => {
    if (!s.asset) throw new Error('choose a video first');
    if (!s.tracked) throw new Error('track the source video first (its skeletons are the source poses)');
    if (!s.target) throw new Error('import or draw a target motion first');
    const source = { topology: s.tracked.topology, fps: s.tracked.fps, frames: s.tracked.frames.map((f, i) => ({ joints: jointsAt(i) })) };
    const params = withOwn(animateForm.value(), { source_skeletons: source, target_skeletons: s.target });
    const job = await runJob({ kind: 'sprites.animate', inputs: { video: s.asset.id }, params }, animateProg);
    results.replaceChildren(figure('Frame-order plot (chosen source frame per target frame)', api.outputOf(job, 'plot').url));
    const order = await api.getJSON(api.outputOf(job, 'frame_order').url);
    results.append(el('p', { class: 'hint' }, `Total cost ${Number(order.total_cost).toFixed(3)}, longest freeze ${order.max_freeze_frames} frames.`));
    const rows = order.frames || [];
    const xs = rows.map((r) => r.target);
    results.append(
      linePlot({ title: 'Frame order: the source frame shown at each target frame', xs, series: [{ name: 'source frame', ys: rows.map((r) => r.source), colour: '#f2d13a' }], xlabel: 'target frame', ylabel: 'source frame', markers: true }),
      linePlot({ title: 'Pose cost per target frame (chosen vs best)', xs, series: [{ name: 'chosen', ys: rows.map((r) => r.cost), colour: '#ff8a3d' }, { name: 'best', ys: rows.map((r) => r.best_cost), colour: '#4aa8ff' }], xlabel: 'target frame', ylabel: 'cost' }),
      warningList(job));
    root.dataset.animated = job.id;
    // Not awaited: the button is free once the job is done; the player shows its own loading and errors.
    player.load(job, 'video');
  }));

  const side = el('div', { class: 'side-by-side' }, player.root, el('div', {}, targetCanvas, field('Target frame', targetSlider).wrap, targetInfo));
  const targetTabs = el('div', { class: 'cols' },
    section('Import motion capture', fileSel.root, asfSel.root,
      importForm.root, el('div', { class: 'row' }, importBtn), importProg.root, importErr, importWarn),
    section('Or draw target poses', poseView.root,
      el('div', { class: 'row' }, startPose, addPose, clearPoses), poseEditor.current, poseInfo,
      el('details', {}, el('summary', {}, 'Target joint list'), poseEditor.list),
      el('div', { class: 'row' }, field('Frames', poseFrames).wrap, field('Frame rate', poseFps).wrap, usePoses), poseErr));

  root.append(
    el('h2', {}, 'Articulated video sprites'),
    needs('a video of one articulated figure (a person, a puppet) seen whole and from the side it moves across, and a target motion (a BVH or AMC file, COCO/OpenPose keypoints, or poses drawn here).', 'demo-out/puppet.y4m'),
    el('div', { class: 'cols' },
      section('1 · Video and joints', picker.root, view.root, timeline.root, frameInfo, draft.info),
      section('Joints on frame 0', editor.root, initialJson.wrap, el('div', { class: 'row' }, applyInitial, clearInitial), initErr)),
    section('2 · Tracking',
      trackForm.root, el('div', { class: 'row' }, trackBtn), trackProg.root, trackErr, trackInfo,
      el('h4', {}, 'Corrections and locks'), corrList, el('div', { class: 'row' }, lockBtn, downloadTrack), lockErr,
      el('h4', {}, 'Occlusion marks'),
      el('p', { class: 'hint' }, 'Drag over a joint’s row of the confidence timeline (Shift+drag, or choose the drag mode under it) to mark the joint occluded in those frames: the tracker interpolates it there. Edit or delete the marks here.'),
      occList, el('details', {}, el('summary', {}, 'Tracking preview (skeleton drawn by the server)'), preview.root)),
    section('3 · Target motion', targetTabs),
    section('4 · Animation',
      animateForm.root, el('div', { class: 'row' }, animateBtn),
      animateProg.root, animateErr, results, side),
  );
  syncInitial();
  syncCorrections();
  poseView.setSource(null);
}

/**
 * The frame a re-track whose first edit is at `from` resumes at: the latest
 * frame <= `from` (and > 0) with a correction, 0 when there is none (track
 * the whole clip). The server needs a correction at the frame it resumes from.
 */
export function resumeFrame(corrections, from) {
  const frames = corrections.map((c) => c.frame).filter((f) => f > 0 && f <= from);
  return frames.length ? Math.max(...frames) : 0;
}

/**
 * The first frame where the edits of `run` differ from those of `last` (the
 * run that produced the shown result): a changed correction's frame or a
 * changed occlusion mark's start; 0 when the settings or initial joints
 * changed (everything is re-tracked) or there was no earlier run.
 */
export function firstEdited(last, run) {
  if (!last || last.settings !== run.settings) return 0;
  const key = (x) => JSON.stringify(x);
  const diff = (a, b) => a.filter((x) => !b.some((y) => key(y) === key(x)));
  const frames = [
    ...diff(run.corrections, last.corrections), ...diff(last.corrections, run.corrections),
  ].map((c) => c.frame).concat([
    ...diff(run.occlusions, last.occlusions), ...diff(last.occlusions, run.occlusions),
  ].map((o) => o.start));
  return frames.length ? Math.min(...frames) : 0;
}
