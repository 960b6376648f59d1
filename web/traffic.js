// Traffic (thesis ch. 2): annotate vehicles (window + mask polygon on three
// or more keyframes, or accept traffic.propose proposals), traffic.analyze,
// inspect background / occlusion map / vehicle previews, edit and upload the
// occlusion map, compose a scenario (preset or timeline), traffic.synthesize,
// and play the result with its ground-truth boxes. The params of each step
// are rendered from the kind's JSON Schema (GET /v1/kinds, kindform.js); the
// page supplies only what it draws: the vehicles and the scenario timeline.

import * as api from './api.js';
import {
  el, field, numberInput, errorSlot, showError, action, status, section, figure,
  AssetPicker, FrameView, assetSource, Player, JobProgress, runJob, assets, downloadButton, nextId,
  Draft, lastChoice, rememberChoice, warningList, needs,
} from './ui.js';
import { barChart } from './plots.js';
import { kindForm, withOwn } from './kindform.js';

const COLORS = ['#ffd400', '#00d1ff', '#ff5ad1', '#7dff5a', '#ff8a3d', '#b48cff', '#3dffc5', '#ff3d5a'];
const color = (i) => COLORS[i % COLORS.length];

export function mount(root) {
  const s = {
    asset: null,
    vehicles: [],
    cur: -1,
    tool: 'window',
    pending: { window: null, mask: [] },
    dragStart: null,
    analysis: null,
    scene: null,
    synth: null,
    truth: null,
  };

  // ------------------------------------------------------------ annotate
  const view = new FrameView({
    label: 'Traffic frame',
    overlay: (ctx, n, v) => drawAnnotations(ctx, n, v.scale),
    pointer: {
      down: (p) => {
        if (!s.asset) return false;
        if (s.tool === 'window') {
          s.dragStart = p;
          s.pending.window = rect(p, p);
        } else {
          // The API wants the mask inside the window: keep vertices there.
          const q = clampPt(p);
          const w = s.pending.window;
          if (w) {
            q[0] = Math.min(w.x1, Math.max(w.x0, q[0]));
            q[1] = Math.min(w.y1, Math.max(w.y0, q[1]));
          }
          s.pending.mask.push(q);
        }
        return true;
      },
      move: (p) => {
        if (s.tool !== 'window' || !s.dragStart) return false;
        s.pending.window = rect(s.dragStart, p);
        return true;
      },
      up: (p) => {
        if (s.tool !== 'window' || !s.dragStart) return false;
        s.pending.window = rect(s.dragStart, p);
        s.dragStart = null;
        const w = s.pending.window;
        if (w.x1 - w.x0 < 2 || w.y1 - w.y0 < 2) s.pending.window = null;
        else setTool('mask');
        pendingInfo();
        return true;
      },
      key: (e) => {
        if (e.key === 'Backspace' && s.tool === 'mask') {
          s.pending.mask.pop();
          view.draw();
          pendingInfo();
          e.preventDefault();
        } else if (e.key === 'Enter') {
          saveKeyframe();
          e.preventDefault();
        }
      },
    },
  });

  function clampPt(p) {
    const w = s.asset.video.width;
    const h = s.asset.video.height;
    return [Math.round(Math.min(w - 0.5, Math.max(-0.5, p[0])) * 10) / 10, Math.round(Math.min(h - 0.5, Math.max(-0.5, p[1])) * 10) / 10];
  }
  function rect(a, b) {
    const [p, q] = [clampPt(a), clampPt(b)];
    return { x0: Math.min(p[0], q[0]), y0: Math.min(p[1], q[1]), x1: Math.max(p[0], q[0]), y1: Math.max(p[1], q[1]) };
  }

  function drawPoly(ctx, pts, close) {
    if (!pts.length) return;
    ctx.beginPath();
    ctx.moveTo(pts[0][0] + 0.5, pts[0][1] + 0.5);
    for (const p of pts.slice(1)) ctx.lineTo(p[0] + 0.5, p[1] + 0.5);
    if (close) ctx.closePath();
  }

  function drawAnnotations(ctx, n, sc) {
    // Only this frame's keyframes; the others (ghosts) on demand.
    const ghosts = showAll.checked;
    let drawn = 0;
    s.vehicles.forEach((v, i) => {
      for (const k of v.keyframes) {
        const here = k.frame === n;
        if (!here && !ghosts) continue;
        if (here) drawn++;
        ctx.save();
        ctx.globalAlpha = here ? 1 : 0.25;
        ctx.strokeStyle = color(i);
        ctx.lineWidth = (i === s.cur ? 3 : 1.2) * sc;
        if (i === s.cur && here) {
          // The selected vehicle: a white halo under its colour.
          ctx.save();
          ctx.strokeStyle = '#fff';
          ctx.lineWidth = 5 * sc;
          ctx.globalAlpha = 0.6;
          drawPoly(ctx, k.mask, true);
          ctx.stroke();
          ctx.restore();
        }
        const w = k.window;
        ctx.strokeRect(w.x0 + 0.5, w.y0 + 0.5, w.x1 - w.x0, w.y1 - w.y0);
        drawPoly(ctx, k.mask, true);
        ctx.fillStyle = color(i) + '44';
        ctx.fill();
        ctx.stroke();
        if (here) {
          ctx.fillStyle = color(i);
          ctx.font = `${11 * sc}px sans-serif`;
          ctx.fillText(v.id || `#${i}`, w.x0 + 2, w.y0 - 3 * sc);
        }
        ctx.restore();
      }
    });
    ctx.canvas.dataset.polygons = String(drawn);
    const pw = s.pending.window;
    ctx.save();
    ctx.strokeStyle = '#fff';
    ctx.setLineDash([4 * sc, 3 * sc]);
    ctx.lineWidth = 1.5 * sc;
    if (pw) ctx.strokeRect(pw.x0 + 0.5, pw.y0 + 0.5, pw.x1 - pw.x0, pw.y1 - pw.y0);
    ctx.setLineDash([]);
    if (s.pending.mask.length) {
      drawPoly(ctx, s.pending.mask, s.pending.mask.length > 2);
      ctx.strokeStyle = '#ff3';
      ctx.stroke();
      ctx.fillStyle = '#ff3';
      for (const p of s.pending.mask) ctx.fillRect(p[0] - 1.5 * sc, p[1] - 1.5 * sc, 3 * sc, 3 * sc);
    }
    ctx.restore();
  }

  const showAll = el('input', { type: 'checkbox', onchange: () => view.draw() });
  const showAllLabel = el('label', { class: 'check' }, showAll, ' show every keyframe (all frames, faint)');

  /** Copy the selected vehicle's previous keyframe (its shape) into the drawing, moved to the drawn window. */
  function snapToPrevious() {
    showError(kfError, null);
    const v = s.vehicles[s.cur];
    // The latest keyframe before this frame, else the nearest after it.
    const others = v ? v.keyframes.filter((k) => k.frame !== view.n) : [];
    const before = others.filter((k) => k.frame < view.n);
    const prev = before.length ? before[before.length - 1] : others[0];
    if (!prev) return showError(kfError, new Error('the selected vehicle has no other keyframe to copy'));
    const pw = prev.window;
    const w = s.pending.window || pw;
    const dx = (w.x0 + w.x1) / 2 - (pw.x0 + pw.x1) / 2;
    const dy = (w.y0 + w.y1) / 2 - (pw.y0 + pw.y1) / 2;
    const moved = rect([pw.x0 + dx, pw.y0 + dy], [pw.x1 + dx, pw.y1 + dy]);
    s.pending = {
      window: moved,
      mask: prev.mask.map((p) => {
        const q = clampPt([p[0] + dx, p[1] + dy]);
        return [Math.min(moved.x1, Math.max(moved.x0, q[0])), Math.min(moved.y1, Math.max(moved.y0, q[1]))];
      }),
    };
    setTool('mask');
    view.draw();
    pendingInfo();
    status(`Copied the shape of frame ${prev.frame}; adjust it and press Save keyframe`);
  }
  const snapBtn = el('button', { type: 'button', onclick: () => snapToPrevious(), title: 'Copy the previous keyframe of this vehicle (moved to the drawn window, if any)' }, 'Snap to previous keyframe');

  const toolName = nextId('tool');
  const toolWindow = el('input', { type: 'radio', name: toolName, value: 'window', checked: true });
  const toolMask = el('input', { type: 'radio', name: toolName, value: 'mask' });
  for (const r of [toolWindow, toolMask]) r.addEventListener('change', () => setTool(r.value));
  const tools = el('fieldset', { class: 'tools' }, el('legend', {}, 'Drawing tool'),
    el('label', {}, toolWindow, ' Window (drag a rectangle)'), el('label', {}, toolMask, ' Mask polygon (click vertices; Backspace undoes)'));
  function setTool(t) {
    s.tool = t;
    toolWindow.checked = t === 'window';
    toolMask.checked = t === 'mask';
    view.canvas.dataset.tool = t;
  }

  const vehicleSel = el('select', { onchange: () => selectVehicle(+vehicleSel.value) });
  const vehicleId = el('input', { type: 'text', placeholder: 'optional, e.g. red-car' });
  const vehicleLane = el('input', { type: 'number', min: 0, step: 1, placeholder: 'auto' });
  vehicleId.addEventListener('change', () => {
    if (s.cur >= 0) s.vehicles[s.cur].id = vehicleId.value.trim() || undefined;
    syncVehicles();
  });
  vehicleLane.addEventListener('change', () => {
    if (s.cur >= 0) s.vehicles[s.cur].lane = vehicleLane.value === '' ? undefined : +vehicleLane.value;
    syncVehicles();
  });
  const addVehicle = el('button', { type: 'button', onclick: () => {
    s.vehicles.push({ keyframes: [] });
    selectVehicle(s.vehicles.length - 1);
  } }, 'Add vehicle');
  const delVehicle = el('button', { type: 'button', onclick: () => {
    if (s.cur < 0) return;
    s.vehicles.splice(s.cur, 1);
    selectVehicle(Math.min(s.cur, s.vehicles.length - 1));
  } }, 'Delete vehicle');
  const saveKf = el('button', { type: 'button', class: 'primary', onclick: () => saveKeyframe() }, 'Save keyframe');
  const clearKf = el('button', { type: 'button', onclick: () => {
    s.pending = { window: null, mask: [] };
    setTool('window');
    view.draw();
    pendingInfo();
  } }, 'Clear drawing');
  const kfError = errorSlot();
  const pendingText = el('p', { class: 'hint', 'aria-live': 'polite' });
  const kfList = el('ul', { class: 'kf-list', 'aria-label': 'Keyframes of the selected vehicle' });

  function pendingInfo() {
    const w = s.pending.window;
    pendingText.textContent = `Frame ${view.n}: ${w ? `window ${Math.round(w.x1 - w.x0)}×${Math.round(w.y1 - w.y0)}` : 'no window'}, mask ${s.pending.mask.length} vertices` +
      (s.cur >= 0 ? ` · vehicle ${vehicleName(s.cur)} has ${s.vehicles[s.cur].keyframes.length} keyframe(s) (≥ 3 needed)` : ' · add a vehicle first');
  }
  const vehicleName = (i) => s.vehicles[i].id || `#${i}`;

  function saveKeyframe() {
    showError(kfError, null);
    if (!s.asset) return showError(kfError, new Error('choose a video first'));
    if (s.cur < 0) {
      s.vehicles.push({ keyframes: [] });
      s.cur = s.vehicles.length - 1;
    }
    const w = s.pending.window;
    if (!w) return showError(kfError, new Error('draw a window (drag a rectangle) first'));
    if (s.pending.mask.length < 3) return showError(kfError, new Error('the mask polygon needs at least 3 vertices'));
    const v = s.vehicles[s.cur];
    v.keyframes = v.keyframes.filter((k) => k.frame !== view.n);
    v.keyframes.push({ frame: view.n, window: { ...w }, mask: s.pending.mask.map((p) => [...p]) });
    v.keyframes.sort((a, b) => a.frame - b.frame);
    s.pending = { window: null, mask: [] };
    setTool('window');
    syncVehicles();
    status(`Keyframe at frame ${view.n} saved for vehicle ${vehicleName(s.cur)}`);
  }

  function selectVehicle(i) {
    s.cur = i;
    syncVehicles();
  }

  function syncVehicles() {
    vehicleSel.replaceChildren(...s.vehicles.map((v, i) => el('option', { value: String(i) }, `${vehicleName(i)} · ${v.keyframes.length} keyframes`)));
    if (s.cur >= s.vehicles.length) s.cur = s.vehicles.length - 1;
    vehicleSel.value = String(s.cur);
    vehicleSel.disabled = !s.vehicles.length;
    delVehicle.disabled = s.cur < 0;
    const v = s.vehicles[s.cur];
    vehicleId.value = v && v.id ? v.id : '';
    vehicleLane.value = v && v.lane !== undefined && v.lane !== null ? String(v.lane) : '';
    kfList.replaceChildren(...(v ? v.keyframes : []).map((k, ki) => el('li', {},
      `frame ${k.frame}: window ${Math.round(k.window.x1 - k.window.x0)}×${Math.round(k.window.y1 - k.window.y0)}, ${k.mask.length}-gon `,
      el('button', { type: 'button', class: 'small', onclick: () => view.seek(k.frame) }, 'Go to'),
      el('button', { type: 'button', class: 'small', onclick: () => {
        s.pending = { window: { ...k.window }, mask: k.mask.map((p) => [...p]) };
        v.keyframes.splice(ki, 1);
        view.seek(k.frame, true);
        syncVehicles();
      } }, 'Edit'),
      el('button', { type: 'button', class: 'small', onclick: () => {
        v.keyframes.splice(ki, 1);
        syncVehicles();
      } }, 'Delete'))));
    json.input.value = JSON.stringify(annotations(), null, 1);
    saveDraft();
    root.dataset.vehicles = String(s.vehicles.length);
    root.dataset.keyframes = String(s.vehicles.reduce((n, v2) => n + v2.keyframes.length, 0));
    pendingInfo();
    view.draw();
  }

  const annotations = () => s.vehicles.map((v) => {
    const o = { keyframes: v.keyframes };
    if (v.id) o.id = v.id;
    if (v.lane !== undefined && v.lane !== null) o.lane = v.lane;
    return o;
  });

  const json = field('Annotations (JSON, editable)', el('textarea', { rows: 4, spellcheck: 'false', class: 'json' }));
  const applyJson = el('button', { type: 'button' }, 'Apply JSON');
  const jsonError = errorSlot();
  applyJson.addEventListener('click', () => {
    showError(jsonError, null);
    try {
      const v = JSON.parse(json.input.value || '[]');
      if (!Array.isArray(v)) throw new Error('expected an array of vehicles');
      s.vehicles = v.map((x) => ({ ...x, keyframes: x.keyframes || [] }));
      s.cur = s.vehicles.length ? 0 : -1;
      syncVehicles();
    } catch (e) {
      showError(jsonError, e);
    }
  });

  // propose
  const proposeForm = kindForm('traffic.propose', { onChange: () => saveDraft() });
  const proposeBtn = el('button', { type: 'button' }, 'Propose vehicles (traffic.propose)');
  const proposeProg = new JobProgress();
  const proposeErr = errorSlot();
  const proposeWarn = el('div');
  proposeBtn.addEventListener('click', () => action(proposeBtn, proposeErr, async () => {
    if (!s.asset) throw new Error('choose a video first');
    const job = await runJob({ kind: 'traffic.propose', inputs: { video: s.asset.id }, params: proposeForm.value() }, proposeProg);
    const doc = await api.getJSON(api.outputOf(job, 'proposals').url);
    s.vehicles = (doc.vehicles || []).map((v) => ({ ...v }));
    s.cur = s.vehicles.length ? 0 : -1;
    syncVehicles();
    proposeWarn.replaceChildren(warningList(job));
    status(`${s.vehicles.length} vehicle(s) proposed; edit or delete them before the analysis`);
  }));

  // Work that survives a reload: vehicles and the timeline, per video, on the server.
  const draft = new Draft(root);
  function timelineRows() {
    try {
      return timeline.rows.map((r) => r.value());
    } catch {
      return [];
    }
  }
  function saveDraft() {
    // Only into this video's draft (not while switching or restoring).
    if (!s.asset || s.restoring || draft.key !== `traffic.${s.asset.id}`) return;
    draft.save(() => ({
      vehicles: annotations(),
      timeline: timelineRows(),
      params: { propose: proposeForm.draft(), analyze: analyzeForm.draft(), synthesize: synthForm.draft() },
    }));
  }
  const picker = new AssetPicker({
    label: 'Traffic video', kind: 'video', accept: 'video/*,.y4m,.zip,.tar,.avi,.mkv',
    onChange: async (a) => {
      s.asset = a;
      s.pending = { window: null, mask: [] };
      if (a) rememberChoice('traffic.video', a.id);
      await view.setSource(assetSource(a));
      const doc = await draft.open(a ? `traffic.${a.id}` : null);
      if (doc && Array.isArray(doc.vehicles) && s.asset === a) {
        s.restoring = true;
        s.vehicles = doc.vehicles.map((v) => ({ ...v, keyframes: v.keyframes || [] }));
        s.cur = s.vehicles.length ? 0 : -1;
        if (Array.isArray(doc.timeline) && doc.timeline.length) timeline.load(doc.timeline);
        const ps = doc.params || {};
        proposeForm.set(ps.propose);
        analyzeForm.set(ps.analyze);
        synthForm.set(ps.synthesize);
        syncVehicles();
        s.restoring = false;
        status(`Restored the saved draft of ${a.filename || a.id}: ${s.vehicles.length} vehicle(s)`);
      }
      pendingInfo();
    },
  });
  lastChoice('traffic.video').then((id) => {
    if (id && !s.asset && assets.get(id)) picker.set(id);
  });
  view.onFrame = () => pendingInfo();

  // ------------------------------------------------------------ analyze
  const occPicker = new AssetPicker({ label: 'Edited occlusion map (optional PNG)', kind: 'image', accept: 'image/png', optional: true });
  // Vehicles from a CVAT export instead of drawn ones (the `cvat` input of traffic.analyze).
  const cvatPicker = new AssetPicker({ label: 'CVAT annotations (optional, CVAT for video 1.1 XML)', kind: 'document', accept: '.xml,application/xml,text/xml', optional: true });
  const cvatHint = el('p', { class: 'hint' }, 'With a CVAT file the vehicles come from its polygon tracks (every keyframe of each track) and the vehicles drawn above are not sent. Export from CVAT as “CVAT for video 1.1”.');
  const analyzeBtn = el('button', { type: 'button', class: 'primary' }, 'Run analysis (traffic.analyze)');
  // Everything but the vehicles (drawn above): CVAT import settings and the analysis options.
  const analyzeForm = kindForm('traffic.analyze', {
    omit: ['vehicles'],
    labels: { cvat: 'CVAT import settings', options: 'Analysis settings (traffic.analyze)' },
    onChange: () => saveDraft(),
  });
  const analyzeProg = new JobProgress();
  const analyzeErr = errorSlot();
  const sceneBox = el('div', { class: 'scene' });
  analyzeBtn.addEventListener('click', () => action(analyzeBtn, analyzeErr, () => analyze()));

  async function analyze() {
    if (!s.asset) throw new Error('choose a video first');
    const inputs = { video: s.asset.id };
    if (occPicker.asset) inputs.occlusion_map = occPicker.asset.id;
    if (cvatPicker.asset) inputs.cvat = cvatPicker.asset.id;
    const params = withOwn(analyzeForm.value(), { vehicles: cvatPicker.asset ? [] : annotations() });
    const job = await runJob({ kind: 'traffic.analyze', inputs, params }, analyzeProg);
    s.analysis = job;
    await showScene(job);
  }

  async function showScene(job) {
    const scene = await api.getJSON(`/v1/traffic/scenes/${job.id}`);
    s.scene = scene;
    sceneBox.replaceChildren(warningList(job));
    const st = scene.stats || {};
    sceneBox.append(el('p', {}, `Scene ${job.id.slice(0, 13)}…: ${scene.width}×${scene.height}, ${scene.frame_count} frames at ${scene.fps} fps, ${scene.vehicles.length} vehicle model(s)` +
      (st.compression_ratio ? `, compression ${Number(st.compression_ratio).toFixed(3)}` : '')));
    const figs = el('div', { class: 'figs' }, figure('Background', scene.background_url), figure('Occlusion map (black = static: background or occluder, never drawn over; white = where vehicles may appear)', scene.occlusion_map_url));
    sceneBox.append(figs);
    const table = el('table', { class: 'vehicles' }, el('caption', {}, 'Vehicle models'),
      el('thead', {}, el('tr', {}, ...['Vehicle', 'Lane', 'Frames', 'Components', 'PSNR dB', 'Mean', 'At model time'].map((h) => el('th', { scope: 'col' }, h)))));
    const tb = el('tbody');
    for (const v of scene.vehicles) {
      const t = numberInput(Math.round((v.first_frame + v.last_frame) / 2), { min: v.first_frame, max: v.last_frame, step: 1 });
      t.setAttribute('aria-label', `model time of vehicle ${v.id || v.index}`);
      const at = el('div', { class: 'at' }, t);
      const slot = errorSlot();
      const upd = async () => {
        showError(slot, null);
        try {
          const url = await api.signedURL(`/v1/traffic/scenes/${job.id}/vehicles/${v.index}/preview`, { query: `t=${t.value}` });
          const img = at.querySelector('img') || el('img', { class: 'sprite', alt: `vehicle ${v.index} at t` });
          img.src = url;
          at.append(img);
        } catch (e) {
          showError(slot, e);
        }
      };
      t.addEventListener('change', upd);
      upd();
      const mean = el('td');
      api.signedURL(`/v1/traffic/scenes/${job.id}/vehicles/${v.index}/preview`).then((u) => mean.append(el('img', { src: u, class: 'sprite', alt: `mean appearance of vehicle ${v.index}` }))).catch((e) => mean.append(String(e.text || e)));
      tb.append(el('tr', {}, el('td', {}, v.id || `#${v.index}`), el('td', {}, String(v.lane)), el('td', {}, `${v.first_frame}–${v.last_frame}`),
        el('td', {}, String(v.components)), el('td', {}, Number(v.recon_psnr_db).toFixed(1)), mean, el('td', {}, at, slot)));
    }
    table.append(tb);
    sceneBox.append(table);
    sceneBox.append(barChart({
      title: 'Reconstruction PSNR per vehicle (PCA model vs the observed vehicle)',
      labels: scene.vehicles.map((v) => v.id || `#${v.index}`),
      values: scene.vehicles.map((v) => Number(v.recon_psnr_db)),
      unit: 'dB',
    }));
    occEditor.load(scene.occlusion_map_url, scene.width, scene.height);
    fillVehicleOptions();
    root.dataset.scene = job.id;
  }

  // occlusion map editor (brush) → upload as PNG → re-run analysis with it
  const occEditor = new OcclusionEditor(async (blob) => {
    const a = await api.uploadAsset(blob, { filename: 'occlusion-edited.png', contentType: 'image/png' });
    assets.add(a);
    occPicker.set(a.id);
    status('Edited occlusion map uploaded; it is used by the next analysis');
    return a;
  }, () => analyze());

  // ------------------------------------------------------------ scenario
  const modeName = nextId('mode');
  const modePreset = el('input', { type: 'radio', name: modeName, value: 'preset', checked: true });
  const modeTimeline = el('input', { type: 'radio', name: modeName, value: 'timeline' });
  // The preset names (the schema's `preset` is a string); its settings and the
  // rendering options come from the traffic.synthesize schema.
  const preset = el('select', {}, ...['normal', 'jam', 'sudden_stop', 'reverse'].map((p) => el('option', { value: p }, p)));
  preset.value = 'sudden_stop';
  const synthForm = kindForm('traffic.synthesize', {
    omit: ['preset', 'scenario'],
    open: ['preset_options'],
    labels: { preset_options: 'Preset settings', 'preset_options.duration_s': 'Duration (s)', options: 'Rendering settings' },
    onChange: () => saveDraft(),
  });
  // The timeline scenario's own fields (an explicit scenario is the page's).
  const duration = numberInput(4, { min: 0.5, max: 3600, step: 0.5 });
  const fps = numberInput('', { min: 1, max: 240, step: 1 });
  fps.placeholder = 'scene fps';
  const seed = numberInput(7, { min: 0, step: 1 });
  const allowOverlap = el('input', { type: 'checkbox' });
  const timeline = new Timeline(() => (s.scene ? s.scene.vehicles : []), () => +duration.value || 4, () => saveDraft());
  duration.addEventListener('input', () => timeline.draw());
  function fillVehicleOptions() {
    timeline.refresh();
  }
  const renderBtn = el('button', { type: 'button', class: 'primary' }, 'Render (traffic.synthesize)');
  const renderProg = new JobProgress();
  const renderErr = errorSlot();
  const toTimeline = el('button', { type: 'button', disabled: true }, 'Edit the rendered scenario on the timeline');
  const toTimelineErr = errorSlot();
  const renderWarn = el('div');
  const player = new Player({ label: 'Synthesised traffic video', overlay: (ctx, n) => drawTruth(ctx, n) });
  const gtLinks = el('p', { class: 'links' });
  const truthInfo = el('p', { class: 'hint', 'aria-live': 'polite' });

  renderBtn.addEventListener('click', () => action(renderBtn, renderErr, async () => {
    if (!s.analysis) throw new Error('run the analysis first');
    const form = synthForm.value();
    let params;
    if (modeTimeline.checked) {
      delete form.preset_options;
      params = withOwn(form, { scenario: { duration_s: +duration.value, fps: +fps.value || s.scene.fps, seed: +seed.value || 0, allow_overlap: allowOverlap.checked, instances: timeline.instances() } });
    } else {
      params = withOwn(form, { preset: preset.value });
    }
    const job = await runJob({ kind: 'traffic.synthesize', inputs: { scene: s.analysis.id }, params }, renderProg);
    s.synth = job;
    s.truth = await api.getJSON(api.outputOf(job, 'ground_truth').url);
    root.dataset.synth = job.id;
    const boxes = s.truth.reduce((n, f) => n + f.objects.filter((o) => o.bbox).length, 0);
    truthInfo.textContent = `${s.truth.length} frames, ${boxes} ground-truth boxes. Boxes: solid = visible part, dashed = full vehicle; red = stopped, magenta = reversing.`;
    gtLinks.replaceChildren(downloadButton('Ground truth (MOT CSV)', api.outputOf(job, 'ground_truth_mot').url, 'gt_mot.txt'), ' ',
      downloadButton('Ground truth (COCO JSON)', api.outputOf(job, 'ground_truth_coco').url, 'gt_coco.json'), ' ',
      downloadButton('Per-frame truth (JSON)', api.outputOf(job, 'ground_truth').url, 'ground_truth.json'));
    toTimeline.disabled = false;
    renderWarn.replaceChildren(warningList(job));
    // Not awaited: the button is free once the job is done; the player shows its own loading and errors.
    player.load(job, 'video');
  }));
  toTimeline.addEventListener('click', () => action(toTimeline, toTimelineErr, async () => {
    const sum = await api.getJSON(api.outputOf(s.synth, 'summary').url);
    const sc = sum.scenario;
    duration.value = String(sc.duration_s);
    fps.value = String(sc.fps);
    seed.value = String(sc.seed || 0);
    allowOverlap.checked = !!sc.allow_overlap;
    timeline.load(sc.instances);
    modeTimeline.checked = true;
  }));

  function drawTruth(ctx, n) {
    if (!s.truth) return;
    const f = s.truth[n];
    ctx.canvas.dataset.boxes = String(f ? f.objects.filter((o) => o.bbox).length : 0);
    if (!f) return;
    ctx.lineWidth = 2;
    ctx.font = '11px sans-serif';
    for (const o of f.objects) {
      const c = o.stopped ? '#ff2d2d' : o.reversing ? '#ff3df5' : color(o.track_id);
      ctx.strokeStyle = c;
      ctx.setLineDash([4, 3]);
      ctx.lineWidth = 1;
      const fb = o.full_bbox;
      ctx.strokeRect(fb[0], fb[1], fb[2], fb[3]);
      ctx.setLineDash([]);
      if (!o.bbox) continue;
      ctx.lineWidth = 2;
      const b = o.bbox;
      ctx.strokeRect(b[0], b[1], b[2] + 1, b[3] + 1);
      ctx.fillStyle = c;
      ctx.fillText(`${o.track_id} ${o.vehicle}${o.stopped ? ' stop' : ''}${o.reversing ? ' rev' : ''} ${Math.round(o.visible_fraction * 100)}%`, b[0], Math.max(10, b[1] - 3));
    }
  }

  // ------------------------------------------------------------ layout
  const presetFields = el('div', { class: 'row' }, field('Preset', preset).wrap);
  const timelineFields = el('div', { class: 'row' }, field('Timeline length (s)', duration).wrap, field('Timeline frame rate', fps).wrap,
    field('Timeline seed', seed).wrap, el('label', { class: 'check' }, allowOverlap, ' allow overlap'));
  root.append(
    el('h2', {}, 'Traffic synthesis'),
    needs('a video from a static camera over a road with vehicles (Y4M, a ZIP/TAR of frames, AVI, MP4 or MKV); annotate three or more keyframes per vehicle, or let traffic.propose find them.', 'demo-out/road.y4m'),
    el('div', { class: 'cols' },
      section('1 · Video and annotation', picker.root, view.root, tools,
        el('div', { class: 'row' }, saveKf, snapBtn, clearKf, showAllLabel), kfError, pendingText, draft.info),
      section('Vehicles',
        el('p', { class: 'hint' }, 'Per vehicle: on three or more frames drag a window around the car and its shadow, click the mask polygon, press Save keyframe (or Enter on the frame). Or let traffic.propose find vehicles and edit them.'),
        el('div', { class: 'row' }, addVehicle, delVehicle),
        field('Selected vehicle', vehicleSel).wrap,
        el('div', { class: 'row' }, field('Vehicle id', vehicleId).wrap, field('Lane', vehicleLane).wrap),
        kfList, el('details', {}, el('summary', {}, 'Proposal settings (traffic.propose)'), proposeForm.root),
        el('div', { class: 'row' }, proposeBtn), proposeProg.root, proposeErr, proposeWarn,
        json.wrap, el('div', { class: 'row' }, applyJson), jsonError)),
    section('2 · Analysis', occPicker.root, cvatPicker.root, cvatHint, analyzeForm.root, el('div', { class: 'row' }, analyzeBtn), analyzeProg.root, analyzeErr, sceneBox, occEditor.root),
    section('3 · Scenario and rendering',
      el('fieldset', { class: 'tools' }, el('legend', {}, 'Scenario'),
        el('label', {}, modePreset, ' Preset scenario'), el('label', {}, modeTimeline, ' Timeline scenario (below)')),
      presetFields, synthForm.root,
      timelineFields, timeline.root,
      el('div', { class: 'row' }, renderBtn, toTimeline), renderProg.root, renderErr, renderWarn, toTimelineErr,
      player.root, truthInfo, gtLinks),
  );
  syncVehicles();
  setTool('window');
}

/**
 * Brush editor for the occlusion map, with the server's semantics
 * (vsynth-traffic `OcclusionMap::from_image`): ≥ 128 (white) = possibly
 * foreground, where vehicles are drawn; black = static, where the background
 * (and any occluder in it) always stays on top. Paint occluders black.
 */
class OcclusionEditor {
  constructor(upload, rerun) {
    this.canvas = el('canvas', { class: 'occ-canvas', width: 320, height: 240, 'aria-label': 'Occlusion map editor (paint with the mouse)', role: 'img' });
    const name = nextId('brush');
    this.paintBlack = el('input', { type: 'radio', name, value: 'black', checked: true });
    this.paintWhite = el('input', { type: 'radio', name, value: 'white' });
    this.size = numberInput(6, { min: 1, max: 64, step: 1 });
    this.error = errorSlot();
    const up = el('button', { type: 'button' }, 'Upload edited map');
    const upRun = el('button', { type: 'button', class: 'primary' }, 'Upload and re-run analysis');
    const reset = el('button', { type: 'button' }, 'Reset');
    up.addEventListener('click', () => action(up, this.error, async () => upload(await this.blob())));
    upRun.addEventListener('click', () => action(upRun, this.error, async () => {
      await upload(await this.blob());
      await rerun();
    }));
    reset.addEventListener('click', () => this.url && this.load(this.url, this.canvas.width, this.canvas.height));
    let down = false;
    const paint = (e) => {
      const r = this.canvas.getBoundingClientRect();
      const x = ((e.clientX - r.left) / r.width) * this.canvas.width;
      const y = ((e.clientY - r.top) / r.height) * this.canvas.height;
      const ctx = this.canvas.getContext('2d');
      ctx.fillStyle = this.paintWhite.checked ? '#fff' : '#000';
      ctx.beginPath();
      ctx.arc(x, y, +this.size.value || 4, 0, Math.PI * 2);
      ctx.fill();
    };
    this.canvas.addEventListener('pointerdown', (e) => {
      down = true;
      this.canvas.setPointerCapture(e.pointerId);
      paint(e);
    });
    this.canvas.addEventListener('pointermove', (e) => down && paint(e));
    this.canvas.addEventListener('pointerup', () => (down = false));
    this.root = el('details', { class: 'occ-editor' }, el('summary', {}, 'Edit the occlusion map'),
      el('p', { class: 'hint' }, 'Black = static: the background stays on top there, so vehicles pass behind it. Paint black over static objects (signs, trees, bridges, poles) that hide vehicles; white = possibly foreground, where vehicles are drawn (the road). The next analysis uses the uploaded map. Or download it, edit it elsewhere (≥ 128 counts as white), and upload it with the picker above.'),
      this.canvas,
      el('div', { class: 'row' }, el('label', {}, this.paintBlack, ' occluder / static (black)'), el('label', {}, this.paintWhite, ' road / vehicles may appear (white)'), field('Brush radius', this.size).wrap),
      el('div', { class: 'row' }, reset, up, upRun), this.error);
  }
  async load(url, w, h) {
    this.url = url;
    this.canvas.width = w;
    this.canvas.height = h;
    const img = await api.fetchImage(url);
    const ctx = this.canvas.getContext('2d');
    ctx.drawImage(img, 0, 0, w, h);
  }
  blob() {
    return new Promise((res, rej) => this.canvas.toBlob((b) => (b ? res(b) : rej(new Error('could not encode the map'))), 'image/png'));
  }
}

/**
 * Scenario timeline: one row per vehicle instance (model, entry time, start
 * fraction, initial speed) with its speed phases (stop / resume / reverse /
 * speed change, each ending at a span fraction, after some seconds, or never),
 * and a drawing of the entries on a time axis.
 */
class Timeline {
  constructor(vehicles, duration, onChange) {
    this.vehicles = vehicles;
    this.duration = duration;
    this.onChange = onChange;
    this.rows = [];
    this.list = el('ol', { class: 'timeline-rows', 'aria-label': 'Vehicle instances' });
    this.canvas = el('canvas', { class: 'timeline', width: 800, height: 60, role: 'img', 'aria-label': 'Timeline of vehicle entries' });
    const add = el('button', { type: 'button', onclick: () => this.addRow({}) }, 'Add vehicle instance');
    const presetName = nextId('tp');
    const presetSel = el('select', { id: presetName }, ...['sudden_stop', 'jam', 'reversing', 'normal'].map((p) => el('option', { value: p }, p)));
    const fill = el('button', { type: 'button', onclick: () => this.fillPreset(presetSel.value) }, 'Fill timeline from preset');
    this.error = errorSlot();
    this.root = el('details', { class: 'timeline-editor' }, el('summary', {}, 'Timeline: vehicles, entry times, stop / resume / reverse points'),
      el('div', { class: 'row' }, add, field('Timeline preset', presetSel).wrap, fill), this.list, this.canvas, this.error);
  }
  refresh() {
    for (const r of this.rows) r.fillVehicles();
    this.draw();
  }
  fillPreset(name) {
    const vs = this.vehicles();
    if (!vs.length) return showError(this.error, new Error('run the analysis first: the timeline needs vehicle models'));
    showError(this.error, null);
    this.rows = [];
    this.list.replaceChildren();
    const d = this.duration();
    const ref = (i) => (vs[i % vs.length].id || `#${vs[i % vs.length].index}`);
    if (name === 'sudden_stop') {
      this.addRow({ vehicle: ref(0), entry_s: 0, profile: { initial: 1, phases: [{ target: 1, ramp_s: 0, until: { fraction: 0.45 } }, { target: 0, ramp_s: 0.4, until: { seconds: d / 3 } }, { target: 1, ramp_s: 1, until: 'forever' }] } });
      this.addRow({ vehicle: ref(1), entry_s: d * 0.15 });
    } else if (name === 'jam') {
      for (let i = 0; i < 4; i++) this.addRow({ vehicle: ref(i), entry_s: i * (d / 8), profile: { initial: 0.5, phases: [{ target: 0.5, ramp_s: 0, until: { fraction: 0.5 } }, { target: 0, ramp_s: 1, until: { seconds: d / 4 } }, { target: 0.4, ramp_s: 1, until: 'forever' }] } });
    } else if (name === 'reversing') {
      this.addRow({ vehicle: ref(0), entry_s: 0, profile: { initial: 1, phases: [{ target: 1, ramp_s: 0, until: { fraction: 0.6 } }, { target: -0.6, ramp_s: 1, until: { seconds: d / 3 } }, { target: 1, ramp_s: 1, until: 'forever' }] } });
    } else {
      vs.forEach((_, i) => this.addRow({ vehicle: ref(i), entry_s: (i * d) / Math.max(1, vs.length) }));
    }
    this.draw();
  }
  load(instances) {
    this.rows = [];
    this.list.replaceChildren();
    for (const inst of instances || []) this.addRow(inst);
    this.root.open = true;
    this.draw();
  }
  addRow(inst) {
    const row = new InstanceRow(inst, this.vehicles, () => {
      this.rows = this.rows.filter((r) => r !== row);
      row.root.remove();
      this.draw();
    }, () => this.draw());
    this.rows.push(row);
    this.list.append(row.root);
    this.root.open = true;
    this.draw();
  }
  instances() {
    if (!this.rows.length) throw new Error('the timeline has no vehicle instances: add one or fill it from a preset');
    return this.rows.map((r) => r.value());
  }
  draw() {
    if (this.onChange) this.onChange();
    const c = this.canvas;
    const w = c.width;
    const ctx = c.getContext('2d');
    const d = Math.max(0.1, this.duration());
    c.height = Math.max(40, 20 + this.rows.length * 14);
    ctx.clearRect(0, 0, w, c.height);
    ctx.fillStyle = '#9aa4b8';
    ctx.font = '10px sans-serif';
    for (let t = 0; t <= d + 1e-9; t += Math.max(0.5, Math.round(d / 10))) {
      const x = 10 + (t / d) * (w - 20);
      ctx.fillRect(x, 0, 1, 6);
      ctx.fillText(`${t}s`, x + 2, 10);
    }
    this.rows.forEach((r, i) => {
      let v;
      try {
        v = r.value();
      } catch {
        return;
      }
      const y = 16 + i * 14;
      const x = 10 + (Math.min(d, v.entry_s) / d) * (w - 20);
      ctx.fillStyle = COLORS[i % COLORS.length];
      ctx.fillRect(x, y, w - 10 - x, 8);
      ctx.fillStyle = '#111';
      ctx.fillText(`${v.vehicle} ${v.profile.phases.map((p) => (p.target === 0 ? 'stop' : p.target < 0 ? 'reverse' : `×${p.target}`)).join('→')}`, x + 3, y + 7);
    });
  }
}

const PHASES = {
  stop: () => ({ target: 0, ramp_s: 0.5, until: { seconds: 2 } }),
  resume: () => ({ target: 1, ramp_s: 1, until: 'forever' }),
  reverse: () => ({ target: -0.5, ramp_s: 1, until: { seconds: 2 } }),
  drive: () => ({ target: 1, ramp_s: 0, until: { fraction: 0.5 } }),
};

class InstanceRow {
  constructor(inst, vehicles, remove, changed) {
    this.vehicles = vehicles;
    this.changed = changed;
    this.vehicle = el('select', { onchange: changed });
    this.entry = numberInput(inst.entry_s ?? 0, { min: 0, step: 0.1 });
    this.start = numberInput(inst.start_fraction ?? 0, { min: 0, max: 1, step: 0.05 });
    this.initial = numberInput(inst.profile ? inst.profile.initial : 1, { step: 0.1 });
    for (const i of [this.entry, this.start, this.initial]) i.addEventListener('input', changed);
    this.phases = el('ol', { class: 'phases', 'aria-label': 'Speed phases' });
    this.want = inst.vehicle;
    this.fillVehicles();
    const addBtns = Object.keys(PHASES).map((k) => el('button', { type: 'button', class: 'small', onclick: () => this.addPhase(PHASES[k]()) }, `+ ${k}`));
    this.root = el('li', { class: 'instance' },
      el('div', { class: 'row' }, field('Vehicle', this.vehicle).wrap, field('Entry (s)', this.entry).wrap, field('Start fraction', this.start).wrap,
        field('Initial speed ×', this.initial).wrap, el('button', { type: 'button', class: 'small', onclick: remove, 'aria-label': 'Remove this instance' }, 'Remove')),
      this.phases, el('div', { class: 'row' }, ...addBtns));
    for (const p of (inst.profile && inst.profile.phases) || []) this.addPhase(p);
  }
  fillVehicles() {
    const cur = this.vehicle.value || this.want;
    const vs = this.vehicles();
    const opts = vs.map((v) => v.id || `#${v.index}`);
    if (cur && !opts.includes(cur)) opts.push(cur);
    this.vehicle.replaceChildren(...opts.map((o) => el('option', { value: o }, o)));
    if (cur) this.vehicle.value = cur;
  }
  addPhase(p) {
    const target = numberInput(p.target, { step: 0.1 });
    const ramp = numberInput(p.ramp_s || 0, { min: 0, step: 0.1 });
    const kind = el('select', {}, el('option', { value: 'fraction' }, 'at span fraction'), el('option', { value: 'seconds' }, 'after seconds'), el('option', { value: 'forever' }, 'never (last)'));
    const u = p.until;
    kind.value = u === 'forever' ? 'forever' : 'fraction' in u ? 'fraction' : 'seconds';
    const amount = numberInput(u === 'forever' ? 0 : u.fraction ?? u.seconds, { step: 0.05 });
    const li = el('li', { class: 'phase row' }, field('Speed × (0 stop, < 0 back)', target).wrap, field('Ramp (s)', ramp).wrap, field('Ends', kind).wrap, field('At', amount).wrap,
      el('button', { type: 'button', class: 'small', onclick: () => {
        li.remove();
        this.changed();
      } }, 'Remove phase'));
    li.phaseValue = () => ({ target: +target.value, ramp_s: +ramp.value, until: kind.value === 'forever' ? 'forever' : { [kind.value]: +amount.value } });
    for (const i of [target, ramp, kind, amount]) i.addEventListener('input', this.changed);
    this.phases.append(li);
    this.changed();
  }
  value() {
    return {
      vehicle: this.vehicle.value,
      entry_s: +this.entry.value || 0,
      start_fraction: +this.start.value || 0,
      profile: { initial: +this.initial.value, phases: [...this.phases.children].map((li) => li.phaseValue()) },
    };
  }
}
