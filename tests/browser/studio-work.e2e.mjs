// End-to-end test of the studio for real work, in headless Chromium against a
// real `vsynth serve` (started by tests/studio.rs): zoom into the shared
// pedestrian clip and place 21 joints, reload and find them again (a draft on
// the server), re-upload the same file and get the existing asset back, and
// watch seven jobs at once over the one tenant-wide event stream.
//
// Env: STUDIO_URL, STUDIO_KEY, CHROMIUM, PEDESTRIAN_CLIP (the shared
// pedestrians_vtest.avi), SCREENSHOT_DIR.

import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { chromium } from 'playwright-core';

const env = (k, d) => {
  const v = process.env[k] ?? d;
  if (v === undefined) throw new Error(`${k} is not set`);
  return v;
};
const BASE = env('STUDIO_URL').replace(/\/$/, '');
const KEY = env('STUDIO_KEY');
const SHOTS = env('SCREENSHOT_DIR', 'studio-screenshots');
const CLIP = env('PEDESTRIAN_CLIP');
fs.mkdirSync(SHOTS, { recursive: true });

const t0 = Date.now();
const log = (...a) => console.log(`[${((Date.now() - t0) / 1000).toFixed(1)}s]`, ...a);

const browser = await chromium.launch({
  executablePath: env('CHROMIUM', '/usr/bin/chromium'),
  headless: true,
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync'],
});
const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
const pageErrors = [];
page.on('pageerror', (e) => pageErrors.push(e));
page.on('console', (m) => {
  if (m.type() === 'error' || m.type() === 'warning') log(`console.${m.type()}:`, m.text());
});
const requests = [];
page.on('request', (r) => requests.push(new URL(r.url()).pathname));
let shotN = 20;
async function shot(name) {
  const file = path.join(SHOTS, `${String(++shotN).padStart(2, '0')}-${name}.png`);
  await page.screenshot({ path: file });
  log('screenshot', file);
}

/** Page position of image point p on a frame view canvas, at its current zoom and pan. */
async function toPage(canvas, p) {
  const box = await canvas.boundingBox();
  const [w, h, z, ox, oy] = await canvas.evaluate((c) => [c.width, c.height, +c.dataset.zoom, +c.dataset.ox, +c.dataset.oy]);
  const cx = (p[0] + 0.5 - ox) * z;
  const cy = (p[1] + 0.5 - oy) * z;
  return [box.x + (cx / w) * box.width, box.y + (cy / h) * box.height];
}

const api = async (method, p, body, headers = {}) => {
  const r = await fetch(`${BASE}${p}`, { method, body, headers: { Authorization: `Bearer ${KEY}`, ...headers } });
  const text = await r.text();
  return { status: r.status, headers: r.headers, body: text ? JSON.parse(text) : null };
};

let failed = false;
try {
  await page.goto(`${BASE}/#sprites`);
  await page.getByLabel('API key').fill(KEY);
  await page.getByRole('button', { name: 'Sign in', exact: true }).click();
  await page.locator('body.authed').waitFor();
  const sprites = page.locator('#page-sprites');
  await sprites.waitFor();

  // ------------------------------------------------ zoom and place 21 joints
  await sprites.getByLabel('Upload sprite video').setInputFiles(CLIP);
  const sc = sprites.locator('.frame-canvas').first();
  await sprites.locator('.frame-canvas[data-frame="0"]').first().waitFor({ timeout: 120000 });
  const [W, H] = await sc.evaluate((c) => [c.width, c.height]);
  assert.deepEqual([W, H], [768, 576], 'the pedestrian clip at its size');
  log('pedestrian clip uploaded');
  await sc.scrollIntoViewIfNeeded();
  // The man standing on the left of frame 0, about 84 px tall (head top near
  // y = 222, feet near y = 306, x ≈ 267): zoom in with the wheel on him.
  const centre = [267, 264];
  let q = await toPage(sc, centre);
  await page.mouse.move(q[0], q[1]);
  for (let i = 0; i < 6; i++) await page.mouse.wheel(0, -200);
  await page.waitForFunction(() => +document.querySelector('#page-sprites .frame-canvas').dataset.zoom >= 3);
  const z1 = +(await sc.getAttribute('data-zoom'));
  // The image point under the cursor stays under it.
  const under = await sc.evaluate((c, pt) => {
    const r = c.getBoundingClientRect();
    const cx = ((pt[0] - r.left) / r.width) * c.width;
    const cy = ((pt[1] - r.top) / r.height) * c.height;
    return [+c.dataset.ox + cx / +c.dataset.zoom - 0.5, +c.dataset.oy + cy / +c.dataset.zoom - 0.5];
  }, q);
  // (Within about one CSS pixel: wheel events carry whole-pixel positions.)
  assert.ok(Math.hypot(under[0] - centre[0], under[1] - centre[1]) < 1.6, `wheel zoom keeps the point under the cursor: ${under}`);
  // Keyboard: + zooms in, arrows pan, − zooms out.
  await sc.focus();
  await page.keyboard.press('+');
  const z2 = +(await sc.getAttribute('data-zoom'));
  assert.ok(z2 > z1, `+ zooms in (${z1} → ${z2})`);
  const ox0 = +(await sc.getAttribute('data-ox'));
  await page.keyboard.press('ArrowRight');
  assert.ok(+(await sc.getAttribute('data-ox')) > ox0, 'ArrowRight pans when zoomed in');
  await page.keyboard.press('ArrowLeft');
  await page.keyboard.press('-');
  assert.ok(+(await sc.getAttribute('data-zoom')) < z2, '− zooms out');
  assert.equal(await sc.getAttribute('data-frame'), '0', 'arrows panned instead of stepping frames');
  log(`zoom ${await sc.getAttribute('data-zoom')}`);

  // His 21 joints (a stick figure over him, head top to feet), clicked at the zoom.
  const [cx, cy] = centre;
  const targets = [
    [cx, cy], [cx, cy - 12], [cx, cy - 24], [cx, cy - 30], [cx, cy - 37],
    [cx - 6, cy - 22], [cx - 9, cy - 10], [cx - 11, cy + 1], [cx - 12, cy + 4],
    [cx + 6, cy - 22], [cx + 9, cy - 10], [cx + 11, cy + 1], [cx + 12, cy + 4],
    [cx - 4, cy + 2], [cx - 5, cy + 20], [cx - 6, cy + 37], [cx - 9, cy + 40],
    [cx + 4, cy + 2], [cx + 5, cy + 20], [cx + 6, cy + 37], [cx + 9, cy + 40],
  ];
  for (const p of targets) {
    q = await toPage(sc, p);
    await page.mouse.click(q[0], q[1]);
  }
  assert.equal(await sprites.getAttribute('data-placed'), '21', 'all joints placed at the zoom');
  const placed = JSON.parse(await sprites.getByLabel('Initial joints (JSON, 21 [x, y])').inputValue());
  placed.forEach((p, j) => assert.ok(Math.hypot(p[0] - targets[j][0], p[1] - targets[j][1]) < 0.6, `joint ${j} at ${p}, wanted ${targets[j]}`));
  // Markers keep their screen size: the scale (image px per CSS px) shrinks with the zoom.
  const markerPx = await sc.evaluate((c) => {
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let i = 0; i < d.length; i += 4) if (d[i] > 200 && d[i + 1] > 180 && d[i + 2] < 90) n++;
    return n;
  });
  assert.ok(markerPx > 50, `skeleton drawn at the zoom (${markerPx} px)`);
  await shot('pedestrian-zoomed-joints');
  log('21 joints placed at the zoom');

  // ------------------------------------------------ the draft survives a reload
  await page.waitForFunction(() => document.querySelector('#page-sprites').dataset.draft === 'saved', null, { timeout: 15000 });
  const assetId = await sprites.locator('.picker select').first().inputValue();
  const stored = await api('GET', `/v1/drafts/sprites.${assetId}`);
  assert.equal(stored.status, 200, 'the draft is on the server');
  assert.equal(stored.body.initial.filter(Boolean).length, 21);
  await page.reload();
  await page.locator('body.authed').waitFor();
  await page.waitForFunction(() => {
    const p = document.querySelector('#page-sprites');
    return p && p.dataset.placed === '21' && p.dataset.draft === 'restored';
  }, null, { timeout: 60000 });
  const again = JSON.parse(await page.locator('#page-sprites').getByLabel('Initial joints (JSON, 21 [x, y])').inputValue());
  assert.deepEqual(again, placed, 'the same joints after the reload');
  assert.equal(await page.locator('#page-sprites .picker select').first().inputValue(), assetId, 'the same video is chosen again');
  await page.locator('#page-sprites .frame-canvas[data-frame="0"]').first().waitFor({ timeout: 60000 });
  await shot('pedestrian-after-reload');
  log('draft restored after reload');

  // ------------------------------------------------ re-upload: the existing asset
  const before = (await api('GET', '/v1/assets?limit=200')).body.assets.length;
  await page.locator('#page-sprites').getByLabel('Upload sprite video').setInputFiles(CLIP);
  await page.waitForFunction((id) => document.querySelector('#page-sprites .picker').dataset.reused === id, assetId, { timeout: 120000 });
  const after = (await api('GET', '/v1/assets?limit=200')).body.assets.length;
  assert.equal(after, before, 'no duplicate asset was stored');
  const options = await page.locator('#page-sprites .picker select').first().locator('option').allTextContents();
  assert.equal(options.filter((o) => o.includes('pedestrians_vtest.avi')).length, 1, `one entry in the picker: ${options}`);
  log('re-upload reused the existing asset');

  // ------------------------------------------------ seven jobs, one stream
  const seen = requests.length;
  await page.evaluate(() => {
    window.__jobSeen = {};
    const ul = document.querySelector('#job-list');
    const record = () => {
      for (const li of ul.querySelectorAll('li[data-id]')) {
        const bar = li.querySelector('progress');
        const k = `${li.dataset.status}:${bar ? bar.value : ''}`;
        const s = (window.__jobSeen[li.dataset.id] ||= []);
        if (s[s.length - 1] !== k) s.push(k);
      }
    };
    new MutationObserver(record).observe(ul, { childList: true, subtree: true, attributes: true });
  });
  const ids = [];
  for (let i = 0; i < 7; i++) {
    const r = await api('POST', '/v1/jobs', JSON.stringify({ kind: 'background.median', inputs: { video: assetId }, params: { step: 1, max_frames: 120 } }), { 'Content-Type': 'application/json' });
    assert.equal(r.status, 202, JSON.stringify(r.body));
    ids.push(r.body.id);
  }
  await page.waitForFunction((want) => want.every((id) => {
    const li = document.querySelector(`#job-list li[data-id="${id}"]`);
    return li && li.dataset.status === 'succeeded';
  }), ids, { timeout: 240000, polling: 200 });
  const history = await page.evaluate(() => window.__jobSeen);
  for (const id of ids) {
    const h = history[id] || [];
    assert.ok(h.length >= 2, `job ${id}: its bar moved (${h.join(' → ')})`);
    assert.equal(h[h.length - 1], 'succeeded:1', `job ${id} ends full`);
  }
  const later = requests.slice(seen);
  assert.equal(later.filter((p) => /^\/v1\/jobs\/[^/]+\/events$/.test(p)).length, 0, 'no per-job event streams');
  assert.ok(requests.filter((p) => p === '/v1/events').length <= 2, 'one tenant event stream per page load');
  await page.locator('#job-list').scrollIntoViewIfNeeded();
  await shot('seven-jobs');
  log(`seven jobs watched over one stream: ${ids.map((id) => history[id].length).join(', ')} states`);

  assert.deepEqual(pageErrors.map(String), [], 'no uncaught page errors');
  log('studio work e2e passed');
} catch (e) {
  failed = true;
  console.error(e);
  await shot('work-failure').catch(() => {});
} finally {
  await browser.close();
}
process.exit(failed ? 1 : 0);
