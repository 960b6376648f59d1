// Image-based pose synthesis (thesis §3.4): pick 2–8 photos (with masks, a
// plate or a chroma key), place a skeleton on each, drag a target skeleton,
// run pose.synthesize, and compare the result with the inputs. The synthesis
// settings form is rendered from the kind's JSON Schema (GET /v1/kinds).

import * as api from './api.js';
import {
  el, field, numberInput, errorSlot, showError, action, section, figure,
  AssetPicker, FrameView, assetSource, JobProgress, runJob, nextId,
  summaryTable, warningList,
} from './ui.js';
import { J, drawSkeleton, JointEditor, roundJoints } from './skeleton.js';
import { kindForm } from './kindform.js';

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
    this.photo = new AssetPicker({ label: `Photo ${i}`, kind: 'image', accept: 'image/png,image/jpeg', onChange: (a) => this.view.setSource(assetSource(a)) });
    this.mask = new AssetPicker({ label: `Mask ${i} (optional)`, kind: 'image', accept: 'image/png', optional: true });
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
      } catch (e) {
        showError(this.err, e);
      }
    });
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
    const c = new PhotoCard(cards.length + 1, () => {});
    cards.push(c);
    grid.append(c.root);
  };
  addPhoto.addEventListener('click', add);
  removePhoto.addEventListener('click', () => {
    if (cards.length <= 2) return;
    cards.pop().root.remove();
  });
  add();
  add();

  // cut-out
  const cutName = nextId('cut');
  const cutMask = el('input', { type: 'radio', name: cutName, value: 'mask', checked: true });
  const cutPlate = el('input', { type: 'radio', name: cutName, value: 'plate' });
  const cutChroma = el('input', { type: 'radio', name: cutName, value: 'chroma' });
  const plate = new AssetPicker({ label: 'Shared background plate', kind: 'image', accept: 'image/png,image/jpeg', optional: true });
  const chroma = el('input', { type: 'color', value: '#00ff00' });
  const tolerance = numberInput(60, { min: 0, max: 442, step: 1 });
  const background = new AssetPicker({ label: 'Background to composite over (optional)', kind: 'image', accept: 'image/png,image/jpeg', optional: true });
  // Everything but what the page draws and picks: skeletons, target, chroma key, topology.
  const settings = kindForm('pose.synthesize', { omit: ['skeletons', 'target', 'chroma', 'topology'] });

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
    onChange: () => tview.draw(),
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
    el('div', { class: 'row' }, addPhoto, removePhoto), grid,
    el('div', { class: 'cols' },
      section('Cut-out and background',
        el('fieldset', { class: 'tools' }, el('legend', {}, 'Cut the person out by'),
          el('label', {}, cutMask, ' per-photo masks'), el('label', {}, cutPlate, ' a clean plate'), el('label', {}, cutChroma, ' chroma key')),
        plate.root, el('div', { class: 'row' }, field('Key colour', chroma).wrap, field('Tolerance', tolerance).wrap), background.root),
      section('Target skeleton', tview.root, el('div', { class: 'row' }, fromPhoto), teditor.current, terr)),
    section('Result', el('details', {}, el('summary', {}, 'Synthesis settings'), settings.root), el('div', { class: 'row' }, runBtn), prog.root, err, results));
}
