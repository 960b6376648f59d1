// End-to-end test of the studio for real work, in headless Chromium against a
// real `vsynth serve` (started by tests/studio.rs): zoom into the shared
// pedestrian clip and place 21 joints, reload and find them again (a draft on
// the server), re-upload the same file and get the existing asset back, and
// watch seven jobs at once over the one tenant-wide event stream; a tus
// upload resumed after dropped connections, and a long output played by
// signed URL with ranges (no blob: URL, the heap does not grow with it).
//
// Env: STUDIO_URL, STUDIO_KEY, CHROMIUM, PEDESTRIAN_CLIP (the shared
// pedestrians_vtest.avi), SCREENSHOT_DIR.

import assert from 'node:assert/strict';
import crypto from 'node:crypto';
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
    '--disable-background-networking', '--disable-component-update', '--disable-sync',
    '--js-flags=--expose-gc', '--enable-precise-memory-info'],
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

  // ------------------------------------------------ a tus upload survives a dropped connection
  // Every PATCH after the first is cut off (the network drops) until the
  // page gives up; choosing the file again resumes from the server's offset.
  const clipSha = crypto.createHash('sha256').update(fs.readFileSync(CLIP)).digest('hex');
  const patches = [];
  let cut = true;
  await page.route('**/v1/uploads/*', async (route) => {
    const req = route.request();
    if (req.method() !== 'PATCH') return route.continue();
    const offset = +req.headers()['upload-offset'];
    patches.push({ offset, cut: cut && offset > 0 });
    if (cut && offset > 0) return route.abort('connectionreset');
    return route.continue();
  });
  await sprites.getByLabel('Upload sprite video').setInputFiles(CLIP);
  await page.waitForFunction(() => /Upload interrupted/.test(document.querySelector('#page-sprites .picker .error').textContent), null, { timeout: 60000 });
  const why = await sprites.locator('.picker .error').first().textContent();
  assert.match(why, /Upload interrupted/, `the page says the upload stopped: ${why}`);
  const dropped = patches.filter((p) => p.cut).length;
  assert.ok(dropped >= 2, `the dropped PATCH was retried (${JSON.stringify(patches)})`);
  await shot('upload-interrupted');
  cut = false;
  await sprites.getByLabel('Upload sprite video').setInputFiles(CLIP);
  await page.waitForFunction(() => document.querySelector('#page-sprites .picker select').value !== '', null, { timeout: 120000 });
  await page.unroute('**/v1/uploads/*');
  const resumedFrom = +(await sprites.locator('.picker').first().getAttribute('data-resumed-from'));
  assert.ok(resumedFrom > 0, `the second choice resumed at byte ${resumedFrom}, not 0`);
  assert.equal(patches.filter((p) => !p.cut && p.offset === 0).length, 1, 'byte 0 was sent once');
  const uploadedId = await sprites.locator('.picker select').first().inputValue();
  const uploaded = (await api('GET', `/v1/assets/${uploadedId}`)).body;
  assert.equal(uploaded.sha256, clipSha, 'the resumed asset has the file\'s sha256');
  assert.equal(uploaded.bytes, fs.statSync(CLIP).size);
  log(`tus upload resumed at byte ${resumedFrom} after ${dropped} dropped PATCHes; sha256 matches`);

  // ------------------------------------------------ zoom and place 21 joints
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

  // ------------------------------------------------ a long output streams, never as a blob
  // The whole clip as H.264 MP4 (~32 s): the player's <video> reads it by a
  // signed URL with ranges; nothing is fetched into the tab.
  const tr = await api('POST', '/v1/jobs', JSON.stringify({ kind: 'media.transcode', inputs: { video: assetId }, params: { format: 'mp4' } }), { 'Content-Type': 'application/json' });
  assert.equal(tr.status, 202, JSON.stringify(tr.body));
  let long = tr.body;
  for (let i = 0; i < 240 && !['succeeded', 'failed', 'canceled'].includes(long.status); i++) {
    long = (await api('GET', `/v1/jobs/${long.id}?wait=2`)).body;
  }
  assert.equal(long.status, 'succeeded', JSON.stringify(long));
  const longOut = long.outputs.find((o) => o.name === 'video');
  const media = [];
  page.on('request', (r) => {
    if (r.url().includes(`/v1/jobs/${long.id}/outputs/video`)) media.push({ url: r.url(), range: r.headers().range, auth: r.headers().authorization });
  });
  const media206 = [];
  page.on('response', (r) => {
    if (r.url().includes(`/v1/jobs/${long.id}/outputs/video`)) media206.push(r.status());
  });
  const heap0 = await page.evaluate(() => {
    window.__blobURLs = 0;
    const orig = URL.createObjectURL;
    URL.createObjectURL = (...a) => {
      window.__blobURLs++;
      return orig.apply(URL, a);
    };
    if (window.gc) window.gc();
    return performance.memory ? performance.memory.usedJSHeapSize : 0;
  });
  await page.evaluate(async (job) => {
    const ui = await import('/studio/ui.js');
    const p = new ui.Player({ label: 'long output' });
    p.root.id = 'long-player';
    document.querySelector('#page').append(p.root);
    await p.load(job, 'video');
  }, long);
  assert.equal(await page.locator('#long-player').getAttribute('data-fallback'), null, 'the browser plays the MP4 itself');
  await page.waitForFunction(() => document.querySelector('#long-player video').readyState >= 2, null, { timeout: 60000 });
  const dur = await page.locator('#long-player video').evaluate((v) => v.duration);
  assert.ok(dur > 25, `the long output lasts ${dur} s`);
  // Play fast to near the end, then seek back into the middle.
  await page.locator('#long-player video').evaluate((v) => { v.playbackRate = 16; return v.play(); });
  await page.waitForFunction((d) => document.querySelector('#long-player video').currentTime > 0.8 * d, dur, { timeout: 60000 });
  await page.locator('#long-player video').evaluate((v) => { v.currentTime = v.duration / 2; });
  await page.waitForFunction(() => document.querySelector('#long-player video').readyState >= 2, null, { timeout: 30000 });
  await page.locator('#long-player').scrollIntoViewIfNeeded();
  await shot('long-output-streaming');
  const [src, blobs, heap1] = await page.evaluate(() => {
    if (window.gc) window.gc();
    const v = document.querySelector('#long-player video');
    return [v.currentSrc, window.__blobURLs, performance.memory ? performance.memory.usedJSHeapSize : 0];
  });
  assert.ok(!src.startsWith('blob:'), `played from ${src}`);
  assert.match(src, /\/outputs\/video\?kid=[^&]+&exp=\d+&sig=[0-9a-f]{64}/, 'a signed URL of the output');
  assert.equal(blobs, 0, 'no blob: URL was created');
  assert.ok(media.length >= 1 && media.every((m) => !m.auth), `the media element's own requests: ${JSON.stringify(media)}`);
  assert.ok(media.some((m) => m.range && m.range.startsWith('bytes=')), `the video asked for ranges: ${JSON.stringify(media)}`);
  assert.ok(media206.includes(206), `the server answered with partial content: ${media206}`);
  const grew = heap1 - heap0;
  assert.ok(grew < longOut.bytes / 2, `the JS heap grew ${grew} B while playing a ${longOut.bytes} B output`);
  log(`long output (${longOut.bytes} B, ${dur.toFixed(1)} s) streamed by signed URL in ${media.length} requests; heap grew ${grew} B`);
  // Stop it (it loops at 16×, decoding costs a core) before the next steps.
  await page.evaluate(() => {
    const v = document.querySelector('#long-player video');
    v.pause();
    v.removeAttribute('src');
    v.load();
    document.querySelector('#long-player').remove();
  });

  // ------------------------------------------------ correct a tracking failure
  // Track the walker for 40 frames: the page opens where tracking first
  // failed, the timeline shows per-joint confidence, "next low-confidence
  // frame" steps through the bad frames; drag a lost joint back and re-track.
  await page.locator('#page-sprites').getByLabel('Track frames').fill('40');
  await page.locator('#page-sprites').getByRole('button', { name: /^Track/ }).click();
  await page.waitForFunction(() => document.querySelector('#page-sprites').dataset.trackRuns === '1', null, { timeout: 180000 });
  const sp = page.locator('#page-sprites');
  const canvas = sp.locator('.frame-canvas').first();
  const tl = sp.locator('.confidence-timeline');
  assert.equal(await tl.isVisible(), true, 'the confidence timeline is shown under the video');
  const jobsList = (await api('GET', '/v1/jobs?kind=sprites.track&limit=1')).body.jobs;
  const run1 = (await api('GET', new URL(jobsList[0].outputs.find((o) => o.name === 'skeletons').url, BASE).pathname)).body;
  const firsts = Object.values(run1.tracking.first_failure).filter((f) => f != null);
  assert.ok(firsts.length > 0, `tracking the real walker fails somewhere: ${JSON.stringify(run1.tracking)}`);
  const f0 = Math.min(...firsts);
  assert.equal(await sp.getAttribute('data-first-failure'), String(f0));
  const atFrame = async (n, what) => {
    await page.waitForFunction((m) => document.querySelector('#page-sprites .frame-canvas').dataset.frame === String(m), n, { timeout: 20000 })
      .catch(async () => assert.fail(`${what}: frame ${await canvas.getAttribute('data-frame')}, wanted ${n}`));
  };
  await atFrame(f0, 'the page opened at the first failure');
  assert.equal(await tl.locator('canvas').getAttribute('data-frame'), String(f0), 'the timeline marks the current frame');
  const lows = run1.frames.map((f, n) => (n > 0 && f.confidence.some((c) => c < 0.5) ? n : -1)).filter((n) => n >= 0);
  assert.equal(+(await tl.getAttribute('data-low')), lows.length);
  await sp.getByRole('button', { name: 'Next low-confidence frame' }).click();
  const want = lows.find((n) => n > f0) ?? lows[0];
  await atFrame(want, 'next low-confidence frame');
  // Clicking the timeline seeks.
  await tl.locator('canvas').scrollIntoViewIfNeeded();
  const tb = await tl.locator('canvas').boundingBox();
  await page.mouse.click(tb.x + ((f0 + 0.5) / run1.frames.length) * tb.width, tb.y + tb.height / 2);
  await atFrame(f0, 'a click on the timeline goes to that frame');
  await shot('tracking-first-failure');
  // The lost joint to fix: one that failed at f0, not on top of another joint.
  const names = Object.keys(run1.tracking.first_failure);
  const order = ['pelvis', 'spine', 'neck', 'head', 'head_top', 'left_shoulder', 'left_elbow', 'left_wrist', 'left_hand',
    'right_shoulder', 'right_elbow', 'right_wrist', 'right_hand', 'left_hip', 'left_knee', 'left_ankle', 'left_foot',
    'right_hip', 'right_knee', 'right_ankle', 'right_foot'];
  assert.equal(names.length, 21);
  const js = run1.frames[f0].joints;
  const clear = (j) => js.every((q, k) => k === j || Math.hypot(q[0] - js[j][0], q[1] - js[j][1]) > 3);
  const lost = order.map((n, j) => j).filter((j) => run1.tracking.first_failure[order[j]] === f0);
  const j = lost.find(clear) ?? order.map((n, k) => k).find((k) => clear(k) && run1.frames[f0].confidence[k] < 0.5);
  assert.ok(j != null, 'a low-confidence joint that can be grabbed');
  await canvas.scrollIntoViewIfNeeded();
  q = await toPage(canvas, js[j]);
  await page.mouse.move(q[0], q[1]);
  for (let i = 0; i < 6; i++) await page.mouse.wheel(0, -200);
  await page.waitForFunction(() => +document.querySelector('#page-sprites .frame-canvas').dataset.zoom >= 3);
  const target = [Math.round((js[j][0] + 3) * 10) / 10, Math.round((js[j][1] - 2) * 10) / 10];
  const from = await toPage(canvas, js[j]);
  const to = await toPage(canvas, target);
  await page.mouse.move(from[0], from[1]);
  await page.mouse.down();
  await page.mouse.move(to[0], to[1], { steps: 5 });
  await page.mouse.up();
  const retrack = sp.getByRole('button', { name: /Re-run tracking with 1 correction/ });
  await retrack.waitFor({ timeout: 5000 });
  await retrack.click();
  await page.waitForFunction(() => document.querySelector('#page-sprites').dataset.trackRuns === '2', null, { timeout: 180000 });
  const run2Id = (await api('GET', '/v1/jobs?kind=sprites.track&limit=1')).body.jobs[0].id;
  const run2Job = (await api('GET', `/v1/jobs/${run2Id}`)).body;
  assert.notEqual(run2Job.id, jobsList[0].id);
  const corr = run2Job.params.options.corrections;
  assert.equal(corr.length, 1);
  assert.equal(corr[0].joint, j, `the dragged joint is the one corrected (${order[j]})`);
  assert.equal(corr[0].frame, f0);
  const run2 = (await api('GET', new URL(run2Job.outputs.find((o) => o.name === 'skeletons').url, BASE).pathname)).body;
  const p2 = run2.frames[f0].joints[j];
  assert.ok(Math.hypot(p2[0] - corr[0].position[0], p2[1] - corr[0].position[1]) < 0.05, `the re-track puts ${order[j]} where it was dragged: ${p2} vs ${corr[0].position}`);
  assert.ok(Math.hypot(p2[0] - target[0], p2[1] - target[1]) < 1.0, `the drop point ${target} vs ${p2}`);
  assert.equal(run2.frames[f0].confidence[j], 1, 'a corrected joint has confidence 1');
  // The server re-tracked from the corrected frame only, continuing run 1:
  // frames before it are run 1's exactly; after it the joint follows the correction.
  assert.equal(run2Job.params.options.resume_from, f0, 'the job that ran resumed at the corrected frame');
  assert.equal(run2Job.inputs.previous, jobsList[0].id, 'it continues the first tracking job');
  assert.equal(run2.tracking.tracked_frames, run1.frames.length - f0, `only frames ${f0}– were tracked`);
  for (let n = 0; n < f0; n++) assert.deepEqual(run2.frames[n], run1.frames[n], `frame ${n} before the correction is unchanged`);
  const moved = run2.frames.slice(f0 + 1, f0 + 6).map((f, i) => Math.hypot(f.joints[j][0] - run1.frames[f0 + 1 + i].joints[j][0], f.joints[j][1] - run1.frames[f0 + 1 + i].joints[j][1]));
  assert.ok(moved.some((d) => d > 0.5), `the re-track moved ${order[j]} after frame ${f0}: ${moved.map((d) => d.toFixed(2))}`);
  await shot('tracking-corrected');
  log(`tracking failure at frame ${f0} (${order[j]}) corrected by drag; re-track moved it by up to ${Math.max(...moved).toFixed(1)} px`);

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
  }), ids, { timeout: 420000, polling: 200 });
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
