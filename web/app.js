// Studio shell: sign-in, tab routing, the live asset and job lists.

import * as api from './api.js';
import { $, el, assets, jobs, showError, status, assetLabel, AssetPicker, FrameView, assetSource, section, action, errorSlot } from './ui.js';

const PAGES = {
  library: () => Promise.resolve({ mount: mountLibrary }),
  traffic: () => import('./traffic.js'),
  sprites: () => import('./sprites.js'),
  pose: () => import('./pose.js'),
  panorama: () => import('./panorama.js'),
};
const mounted = new Map();

function signedIn(on) {
  $('#signin').hidden = on;
  $('#signed-in').hidden = !on;
  document.body.classList.toggle('authed', on);
  if (on) {
    const k = api.getKey();
    $('#who').textContent = `Signed in · key ${k.slice(0, 8)}…`;
  }
}

async function signIn(key) {
  api.setKey(key);
  try {
    await api.getJSON('/v1/assets?limit=1');
  } catch (e) {
    api.setKey('');
    throw e;
  }
  signedIn(true);
  jobs.start();
  await Promise.all([assets.refresh(), jobs.refresh()]);
  route();
}

function signOut() {
  api.setKey('');
  assets.list = [];
  assets.emit([]);
  jobs.clear();
  for (const [, p] of mounted) p.root.remove();
  mounted.clear();
  signedIn(false);
  $('#welcome').hidden = false;
  $('#api-key').focus();
}

async function route() {
  const name = (location.hash || '#library').slice(1);
  const page = PAGES[name] ? name : 'library';
  for (const a of document.querySelectorAll('#tabs a')) {
    if (a.dataset.page === page) a.setAttribute('aria-current', 'page');
    else a.removeAttribute('aria-current');
  }
  if (!api.getKey()) return;
  $('#welcome').hidden = true;
  if (!mounted.has(page)) {
    const mod = await PAGES[page]();
    const root = el('div', { class: 'page', id: `page-${page}` });
    $('#page').append(root);
    mounted.set(page, { root });
    mod.mount(root);
  }
  for (const [n, p] of mounted) p.root.hidden = n !== page;
  $('#page').scrollTop = 0;
  document.title = `vsynth studio · ${page}`;
}

function renderAssets(list) {
  const ul = $('#asset-list');
  ul.replaceChildren(...list.slice(0, 60).map((a) => el('li', { class: 'item', title: a.id },
    el('span', { class: 'kind' }, a.kind === 'video' ? (a.video && a.video.frame_count > 1 ? 'video' : 'image') : 'doc'), ' ', assetLabel(a))));
  if (!list.length) ul.append(el('li', { class: 'empty' }, 'No assets yet'));
}

function jobItem(j) {
  const p = j.progress || {};
  const frac = j.status === 'succeeded' ? 1 : p.fraction || 0;
  const bar = el('progress', { max: 1, value: frac, 'aria-label': `${j.kind} progress` });
  const li = el('li', { class: `item job ${j.status}`, dataset: { id: j.id, status: j.status }, title: j.id },
    el('span', { class: 'job-kind' }, j.kind), ' ', el('span', { class: `badge ${j.status}` }, j.status), bar,
    el('small', {}, p.stage && p.stage !== j.status ? `${p.stage} ${Math.round(frac * 100)}%` : `${Math.round(frac * 100)}%`));
  if (!api.isTerminal(j)) {
    const b = el('button', { type: 'button', class: 'small', 'aria-label': `Cancel ${j.kind} job` }, '✕');
    const slot = errorSlot();
    b.addEventListener('click', () => action(b, slot, () => api.request(`/v1/jobs/${j.id}/cancel`, { method: 'POST' })));
    li.append(b, slot);
  }
  if (j.status === 'failed' && j.error) li.append(el('small', { class: 'error-text' }, j.error.detail));
  return li;
}

let jobsQueued = false;
function renderJobs() {
  if (jobsQueued) return;
  jobsQueued = true;
  requestAnimationFrame(() => {
    jobsQueued = false;
    const ul = $('#job-list');
    const list = jobs.list.slice(0, 40);
    ul.replaceChildren(...list.map(jobItem));
    if (!list.length) ul.append(el('li', { class: 'empty' }, 'No jobs yet'));
  });
}

/** Library: upload anything, scrub any video, see asset metadata. */
function mountLibrary(root) {
  const view = new FrameView({ label: 'Library frame' });
  const meta = el('pre', { class: 'meta' });
  const picker = new AssetPicker({
    label: 'Asset', kind: 'any', accept: 'video/*,image/*,.y4m,.zip,.tar,.json,.bvh,.amc,.asf',
    onChange: (a) => {
      meta.textContent = a ? JSON.stringify(a, null, 2) : '';
      view.setSource(a && a.video ? assetSource(a) : null);
    },
  });
  const del = el('button', { type: 'button' }, 'Delete asset');
  const slot = errorSlot();
  del.addEventListener('click', () => action(del, slot, async () => {
    const a = picker.asset;
    if (!a) throw new Error('choose an asset first');
    await api.request(`/v1/assets/${a.id}`, { method: 'DELETE' });
    await assets.refresh();
    picker.set('');
    status('Asset deleted');
  }));
  root.append(el('h2', {}, 'Library'),
    el('div', { class: 'cols' },
      section('Upload and inspect', el('p', {}, 'Videos (MP4, MOV, MKV, WebM, AVI, Y4M, ZIP/TAR of frames), images, JSON, BVH/ASF/AMC. Scrub videos frame by frame with the slider or ←/→ on the frame.'), picker.root, el('div', { class: 'row' }, del, slot), meta),
      section('Frames', view.root)));
}

function init() {
  $('#signin').addEventListener('submit', async (e) => {
    e.preventDefault();
    const btn = $('#signin-btn');
    btn.disabled = true;
    showError($('#signin-error'), null);
    try {
      await signIn($('#api-key').value.trim());
      $('#api-key').value = '';
      status('Signed in');
    } catch (err) {
      showError($('#signin-error'), err);
    } finally {
      btn.disabled = false;
    }
  });
  $('#signout').addEventListener('click', signOut);
  $('#assets-refresh').addEventListener('click', () => assets.refresh().catch((e) => status(e.text || e.message)));
  $('#jobs-refresh').addEventListener('click', () => jobs.refresh().catch((e) => status(e.text || e.message)));
  assets.on(renderAssets);
  jobs.on(renderJobs);
  renderAssets([]);
  renderJobs();
  window.addEventListener('hashchange', route);
  window.addEventListener('unhandledrejection', (e) => status(`Error: ${(e.reason && (e.reason.text || e.reason.message)) || e.reason}`));
  if (api.getKey()) {
    signIn(api.getKey()).catch((e) => {
      signedIn(false);
      showError($('#signin-error'), e);
    });
  } else {
    signedIn(false);
    route();
  }
}

init();
