// Image-based pose synthesis (thesis §3.4): pick 2–8 photos (with masks, a
// plate or a chroma key), place a skeleton on each, drag a target skeleton,
// run pose.synthesize, and compare the result with the inputs. The synthesis
// settings form is rendered from the kind's JSON Schema (GET /v1/kinds).
// The chosen photos, masks and plate, every skeleton, the target and the
// settings are a draft on the server, restored after a reload.

import * as api from './api.js';
import {
  el, field, numberInput, errorSlot, showError, action, section, figure,
  AssetPicker, FrameView, assetSource, JobProgress, runJob, nextId,
  summaryTable, warningList, Draft, assets, status, needs,
} from './ui.js';
import { J, drawSkeleton, JointEditor, roundJoints } from './skeleton.js';
import { kindForm } from './kindform.js';

const DRAFT = 'pose.page';

class PhotoCard {
  constructor(i, onChange) {
    this.i = i;
    this.joints = new Array(J).fill(null);
    this.view = new FrameView({
      label: `Photo ${i}`,
      overlay: (ctx, n, v) => drawSkeleton(ctx, this.joints, { scale: v.scale, selected: this.editor.selected }),
    });
    this.editor = new JointEditor({
      label: `Joints of photo ${i}`,
      getJoints: () => this.joints,
      setJoint: (j, p) => {
        this.joints[j] = [Math.round(p[0] * 10) / 10, Math.round(p[1] * 10) / 10];
      },
      onChange: () => {
        this.view.draw();
        this.json.input.value = JSON.stringify(roundJoints(this.joints));
        onChange();
      },
    });
    this.view.pointer = this.editor.pointer(this.view);
    this.photo = new AssetPicker({ label: `Photo ${i}`, kind: 'image', accept: 'image/png,image/jpeg', onChange: (a) => {
      this.view.setSource(assetSource(a));
      onChange();
    } });
    this.mask = new AssetPicker({ label: `Mask ${i} (optional)`, kind: 'image', accept: 'image/png', optional: true, onChange: () => onChange() });
    this.json = field(`Skeleton ${i} (JSON)`, el('textarea', { rows: 2, spellcheck: 'false', class: 'json' }));
    this.err = errorSlot();
    const apply = el('button', { type: 'button', class: 'small' }, 'Apply JSON');
    apply.addEventListener('click', () => {
      showError(this.err, null);
      try {
        const v = JSON.parse(this.json.input.value);
        if (!Array.isArray(v) || v.length !== J) throw new Error(`expected ${J} [x, y] pairs`);
        this.joints = v;
        this.editor.refresh();
        this.view.draw();
        onChange();
      } catch (e) {
        showError(this.err, e);
      }
    });
    this.onChange = onChange;
    this.root = section(`Photo ${i}`, this.photo.root, this.mask.root, this.view.root, this.editor.current,
      el('details', {}, el('summary', {}, 'Joint list and JSON'), this.editor.list, this.json.wrap, apply), this.err);
  }
}

export function mount(root) {
  const cards = [];
  const grid = el('div', { class: 'photo-grid' });
  const addPhoto = el('button', { type: 'button' }, 'Add photo');
  const removePhoto = el('button', { type: 'button' }, 'Remove last photo');
  const add = () => {
    if (cards.length >= 8) return;
    const c = new PhotoCard(cards.length + 1, () => saveDraft());
    cards.push(c);
    grid.append(c.root);
  };
  addPhoto.addEventListener('click', () => {
    add();
    saveDraft();
  });
  removePhoto.addEventListener('click', () => {
    if (cards.length <= 2) return;
    cards.pop().root.remove();
    saveDraft();
  });
  add();
  add();

  // cut-out
  const cutName = nextId('cut');
  const cutMask = el('input', { type: 'radio', name: cutName, value: 'mask', checked: true });
  const cutPlate = el('input', { type: 'radio', name: cutName, value: 'plate' });
  const cutChroma = el('input', { type: 'radio', name: cutName, value: 'chroma' });
  const plate = new AssetPicker({ label: 'Shared background plate', kind: 'image', accept: 'image/png,image/jpeg', optional: true, onChange: () => saveDraft() });
  const chroma = el('input', { type: 'color', value: '#00ff00' });
  const tolerance = numberInput(60, { min: 0, max: 442, step: 1 });
  const background = new AssetPicker({ label: 'Background to composite over (optional)', kind: 'image', accept: 'image/png,image/jpeg', optional: true, onChange: () => saveDraft() });
  for (const i of [cutMask, cutPlate, cutChroma, chroma, tolerance]) i.addEventListener('change', () => saveDraft());
  // Everything but what the page draws and picks: skeletons, target, chroma key, topology.
  const settings = kindForm('pose.synthesize', { omit: ['skeletons', 'target', 'chroma', 'topology'], onChange: () => saveDraft() });

  // target
  let target = null;
  const tview = new FrameView({
    label: 'Target skeleton',
    overlay: (ctx, n, v) => {
      if (cards[0]) drawSkeleton(ctx, cards[0].joints, { scale: v.scale, alpha: 0.3, color: '#9ab' });
      drawSkeleton(ctx, target, { scale: v.scale, selected: teditor.selected });
    },
  });
  const teditor = new JointEditor({
    label: 'Target joints',
    getJoints: () => target,
    setJoint: (j, p) => {
      if (!target) target = new Array(J).fill(null);
      target[j] = [Math.round(p[0] * 10) / 10, Math.round(p[1] * 10) / 10];
    },
    onChange: () => {
      tview.draw();
      saveDraft();
    },
  });
  tview.pointer = teditor.pointer(tview);
  const fromPhoto = el('button', { type: 'button' }, 'Start from photo 1 skeleton');
  const terr = errorSlot();
  fromPhoto.addEventListener('click', () => {
    showError(terr, null);
    const c = cards[0];
    if (!c.photo.asset) return showError(terr, new Error('choose photo 1 first'));
    target = c.joints.map((p) => p && [...p]);
    tview.setSource(assetSource(c.photo.asset));
    teditor.refresh();
    saveDraft();
  });

  // Work that survives a reload: one draft for the page.
  const draft = new Draft(root);
  let restoring = false;
  const ids = (p) => (p.asset ? p.asset.id : null);
  function saveDraft() {
    if (restoring || draft.key !== DRAFT) return;
    draft.save(() => ({
      photos: cards.map((c) => ({ photo: ids(c.photo), mask: ids(c.mask), joints: c.joints })),
      cut: cutPlate.checked ? 'plate' : cutChroma.checked ? 'chroma' : 'mask',
      plate: ids(plate),
      chroma: chroma.value,
      tolerance: +tolerance.value,
      background: ids(background),
      target,
      params: settings.draft(),
    }));
  }
  const pick = (picker, id) => id && assets.get(id) && picker.set(id);
  const joints = (v) => (Array.isArray(v) && v.length === J ? v.map((p) => (Array.isArray(p) ? [+p[0], +p[1]] : null)) : new Array(J).fill(null));
  draft.open(DRAFT).then((doc) => {
    if (!doc) return;
    restoring = true;
    try {
      const photos = Array.isArray(doc.photos) ? doc.photos.slice(0, 8) : [];
      while (cards.length < photos.length) add();
      photos.forEach((p, k) => {
        const c = cards[k];
        pick(c.photo, p.photo);
        pick(c.mask, p.mask);
        c.joints = joints(p.joints);
        c.json.input.value = JSON.stringify(roundJoints(c.joints));
        c.editor.refresh();
        c.view.draw();
      });
      ({ plate: cutPlate, chroma: cutChroma }[doc.cut] || cutMask).checked = true;
      pick(plate, doc.plate);
      pick(background, doc.background);
      if (typeof doc.chroma === 'string') chroma.value = doc.chroma;
      if (Number.isFinite(doc.tolerance)) tolerance.value = String(doc.tolerance);
      settings.set(doc.params);
      if (Array.isArray(doc.target)) {
        target = joints(doc.target);
        if (cards[0].photo.asset) tview.setSource(assetSource(cards[0].photo.asset));
        teditor.refresh();
        tview.draw();
      }
    } finally {
      restoring = false;
    }
    root.dataset.restored = String(cards.filter((c) => c.joints.some(Boolean)).length);
    status(`Restored the saved pose draft: ${cards.length} photo(s)${target ? ', the target skeleton' : ''}`);
  });

  const runBtn = el('button', { type: 'button', class: 'primary' }, 'Synthesise (pose.synthesize)');
  const prog = new JobProgress();
  const err = errorSlot();
  const results = el('div', { class: 'figs' });
  runBtn.addEventListener('click', () => action(runBtn, err, async () => {
    const inputs = {};
    const skeletons = [];
    cards.forEach((c, k) => {
      const i = k + 1;
      if (!c.photo.asset) throw new Error(`choose photo ${i}`);
      inputs[`photo${i}`] = c.photo.asset.id;
      if (cutMask.checked && c.mask.asset) inputs[`mask${i}`] = c.mask.asset.id;
      skeletons.push(c.joints);
    });
    if (cutPlate.checked) {
      if (!plate.asset) throw new Error('choose the background plate');
      inputs.plate = plate.asset.id;
    }
    if (background.asset) inputs.background = background.asset.id;
    if (!target) throw new Error('place the target skeleton (start from photo 1 and drag joints)');
    const params = { ...settings.value(), skeletons, target };
    if (cutChroma.checked) {
      const h = chroma.value;
      params.chroma = { key: [1, 3, 5].map((o) => parseInt(h.slice(o, o + 2), 16)), tolerance: +tolerance.value };
    }
    const job = await runJob({ kind: 'pose.synthesize', inputs, params }, prog);
    results.replaceChildren();
    for (const name of ['composite', 'sprite', 'parts', 'fusion_labels']) {
      const o = api.outputOf(job, name);
      if (o) results.append(figure(name === 'sprite' ? 'Result sprite (RGBA)' : name, o.url));
    }
    cards.forEach((c, k) => c.photo.asset && results.append(figure(`Input photo ${k + 1}`, `/v1/assets/${c.photo.asset.id}/frames/0`)));
    const r = api.outputOf(job, 'result');
    if (r) {
      const doc = await api.getJSON(r.url);
      results.append(summaryTable(doc, 'Result'));
    }
    results.append(warningList(job));
  }));

  root.append(el('h2', {}, 'Image-based pose synthesis'),
    el('p', { class: 'hint' }, 'Pick 2–8 photos of the person, click the 21 joints on each, then drag a target skeleton into the new pose. Parts of the photos are chosen, deformed and fused into the new pose.'),
    needs('2–8 photos (PNG or JPEG) of the same person in different poses, each with a mask (white = person), or one clean background plate, or a chroma-key backdrop; optionally a background to composite over.', 'demo-out/pose-inputs/photo1.png … photo3.png with mask1.png … mask3.png (and background.png)'),
    el('div', { class: 'row' }, addPhoto, removePhoto), draft.info, grid,
    el('div', { class: 'cols' },
      section('Cut-out and background',
        el('fieldset', { class: 'tools' }, el('legend', {}, 'Cut the person out by'),
          el('label', {}, cutMask, ' per-photo masks'), el('label', {}, cutPlate, ' a clean plate'), el('label', {}, cutChroma, ' chroma key')),
        plate.root, el('div', { class: 'row' }, field('Key colour', chroma).wrap, field('Tolerance', tolerance).wrap), background.root),
      section('Target skeleton', tview.root, el('div', { class: 'row' }, fromPhoto), teditor.current, terr)),
    section('Result', el('details', {}, el('summary', {}, 'Synthesis settings'), settings.root), el('div', { class: 'row' }, runBtn), prog.root, err, results));
}
