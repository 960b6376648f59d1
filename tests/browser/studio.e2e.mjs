// End-to-end test of the vsynth web studio in headless Chromium, driven by
// playwright-core against a real `vsynth serve` (started by tests/studio.rs).
//
// Env: STUDIO_URL, STUDIO_KEY, TRAFFIC_CLIP, TRAFFIC_ANNOTATIONS (the exact
// vehicle annotations, drawn here with the mouse), PUPPET_CLIP, PUPPET_JOINTS
// (21 [x, y] of frame 0, clicked here), SCREENSHOT_DIR, CHROMIUM.
//
// The sprites part also runs the correction workflow: a joint dragged at
// frame k re-tracks from k only (the server resumes the last job: the job
// that ran has `options.resume_from` = k and `inputs.previous`, and its
// result keeps frames < k exactly; the page shows it as it is),
// an occlusion mark dragged on the confidence timeline and a lock reach the
// tracker as `options.occlusions` / `options.corrections`, and the marked
// frames come back interpolated.
//
// Run by hand: node tests/browser/studio.e2e.mjs with those variables set.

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
const vehicles = JSON.parse(fs.readFileSync(env('TRAFFIC_ANNOTATIONS'), 'utf8'));
const joints = JSON.parse(fs.readFileSync(env('PUPPET_JOINTS'), 'utf8'));
fs.mkdirSync(SHOTS, { recursive: true });

const t0 = Date.now();
const log = (...a) => console.log(`[${((Date.now() - t0) / 1000).toFixed(1)}s]`, ...a);

const browser = await chromium.launch({
  executablePath: env('CHROMIUM', '/usr/bin/chromium'),
  headless: true,
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync', '--autoplay-policy=no-user-gesture-required'],
});
const page = await browser.newPage({ viewport: { width: 1280, height: 720 } });
const pageErrors = [];
page.on('pageerror', (e) => pageErrors.push(e));
page.on('console', (m) => {
  if (m.type() === 'error' || m.type() === 'warning') log(`console.${m.type()}:`, m.text());
});
let shotN = 0;
async function shot(name, opts = {}) {
  const file = path.join(SHOTS, `${String(++shotN).padStart(2, '0')}-${name}.png`);
  await page.screenshot({ path: file, ...opts });
  log('screenshot', file);
}

/** Scroll a canvas to the middle of the viewport (mouse events need it on screen). */
const centre = (canvas) => canvas.evaluate((c) => c.scrollIntoView({ block: 'center', inline: 'nearest' }));

/** Page coordinates of image point p on a canvas. */
async function toPage(canvas, p) {
  const box = await canvas.boundingBox();
  const size = await canvas.evaluate((c) => [c.width, c.height]);
  return [box.x + ((p[0] + 0.5) / size[0]) * box.width, box.y + ((p[1] + 0.5) / size[1]) * box.height];
}

async function seek(root, n) {
  const num = root.locator('.frame-view .frame-num').first();
  await num.fill(String(n));
  await num.press('Enter');
  await num.dispatchEvent('change');
  await root.locator(`.frame-canvas[data-frame="${n}"]`).first().waitFor({ timeout: 20000 });
}

let failed = false;
try {
  // ---------------------------------------------------------------- sign in
  await page.goto(`${BASE}/`);
  await page.getByLabel('API key').fill('vsk_wrong');
  await page.getByRole('button', { name: 'Sign in', exact: true }).click();
  await page.locator('#signin-error:not(:empty)').waitFor();
  assert.match(await page.locator('#signin-error').textContent(), /key/i, 'a wrong key shows the problem text');
  await page.getByLabel('API key').fill(KEY);
  await page.getByRole('button', { name: 'Sign in', exact: true }).click();
  await page.locator('body.authed').waitFor();
  assert.equal(await page.evaluate(() => sessionStorage.getItem('vsynth.apiKey')), KEY, 'key kept in session storage');
  await shot('signed-in');
  log('signed in');

  // ---------------------------------------------------------------- traffic
  await page.getByRole('link', { name: 'Traffic' }).click();
  const traffic = page.locator('#page-traffic');
  await traffic.waitFor();
  await traffic.getByLabel('Upload traffic video').setInputFiles(env('TRAFFIC_CLIP'));
  const canvas = traffic.locator('.frame-canvas').first();
  await traffic.locator('.frame-canvas[data-frame="0"]').first().waitFor({ timeout: 30000 });
  log('traffic clip uploaded');

  // An API error appears next to the control that caused it.
  await traffic.getByRole('button', { name: /Run analysis/ }).click();
  const analysisCard = traffic.locator('section', { has: page.getByRole('button', { name: /Run analysis/ }) });
  await analysisCard.locator('.error:not(:empty)').first().waitFor({ timeout: 10000 });
  assert.match(await analysisCard.locator('.error:not(:empty)').first().textContent(), /at least one vehicle/);
  // Starting another step clears that stale message (and shows its own).
  await traffic.getByRole('button', { name: /Render/ }).click();
  const renderCard = traffic.locator('section', { has: page.getByRole('button', { name: /Render/ }) });
  await renderCard.locator('.error:not(:empty)').first().waitFor({ timeout: 10000 });
  assert.equal(await analysisCard.locator('.error:not(:empty)').count(), 0, 'the old analysis error is gone once a later step starts');

  for (const [vi, v] of vehicles.entries()) {
    await traffic.getByRole('button', { name: 'Add vehicle', exact: true }).click();
    for (const k of v.keyframes) {
      await seek(traffic, k.frame);
      await centre(canvas);
      const a = await toPage(canvas, [k.window.x0, k.window.y0]);
      const b = await toPage(canvas, [k.window.x1, k.window.y1]);
      await page.mouse.move(a[0], a[1]);
      await page.mouse.down();
      await page.mouse.move((a[0] + b[0]) / 2, (a[1] + b[1]) / 2, { steps: 3 });
      await page.mouse.move(b[0], b[1], { steps: 3 });
      await page.mouse.up();
      assert.equal(await canvas.getAttribute('data-tool'), 'mask', 'after a window the mask tool is active');
      for (const p of k.mask) {
        const q = await toPage(canvas, p);
        await page.mouse.click(q[0], q[1]);
      }
      await traffic.getByRole('button', { name: 'Save keyframe' }).click();
    }
    log(`vehicle ${vi}: ${v.keyframes.length} keyframes drawn`);
  }
  const kfs = vehicles.reduce((n, v) => n + v.keyframes.length, 0);
  assert.equal(await traffic.getAttribute('data-keyframes'), String(kfs));
  // Only the current frame's polygons are drawn (no ghosts of other keyframes).
  {
    const k0 = vehicles[0].keyframes[0].frame;
    await seek(traffic, k0);
    const here = vehicles.filter((v) => v.keyframes.some((k) => k.frame === k0)).length;
    assert.equal(await canvas.getAttribute('data-polygons'), String(here), `polygons drawn on keyframe ${k0}`);
    const frames = new Set(vehicles.flatMap((v) => v.keyframes.map((k) => k.frame)));
    let empty = 0;
    while (frames.has(empty)) empty++;
    await seek(traffic, empty);
    assert.equal(await canvas.getAttribute('data-polygons'), '0', `no polygons on frame ${empty}, which has no keyframe`);
  }
  await shot('traffic-annotated');

  await traffic.getByRole('button', { name: /Run analysis/ }).click();
  await page.waitForFunction(() => document.querySelector('#page-traffic').dataset.scene, null, { timeout: 120000 });
  await traffic.locator('figure.result img').nth(1).waitFor({ timeout: 20000 });
  await traffic.locator('table.vehicles img.sprite').first().waitFor({ timeout: 20000 });
  assert.equal(await analysisCard.locator('.error:not(:empty)').count(), 0, 'no error after the analysis');
  // The summary as a picture: one PSNR bar per vehicle, with the scene's numbers.
  {
    const sceneId = await traffic.getAttribute('data-scene');
    const scene = await page.evaluate(async ([id, key]) => (await fetch(`/v1/traffic/scenes/${id}`, { headers: { Authorization: `Bearer ${key}` } })).json(), [sceneId, KEY]);
    const plot = analysisCard.locator('figure.plot', { hasText: 'Reconstruction PSNR per vehicle' });
    assert.equal(await plot.getAttribute('data-points'), String(scene.vehicles.length), 'one bar per vehicle');
    assert.equal(await plot.locator('svg rect').count(), scene.vehicles.length);
    const shown = await plot.locator('table.plot-data tbody tr td:nth-child(2)').allTextContents();
    assert.deepEqual(shown.map(Number).map((v) => v.toFixed(1)), scene.vehicles.map((v) => Number(v.recon_psnr_db).toFixed(1)), 'the bars are the scene\'s PSNR');
  }
  await traffic.locator('figure.result').first().scrollIntoViewIfNeeded();
  await shot('traffic-analysis');
  log('analysis done');

  await traffic.getByLabel('Preset', { exact: true }).selectOption('sudden_stop');
  await traffic.getByLabel('Duration (s)').fill('3');
  await traffic.getByRole('button', { name: /Render/ }).click();
  await page.waitForFunction(() => document.querySelector('#page-traffic').dataset.synth, null, { timeout: 120000 });
  log('synthesis done');
  const player = traffic.locator('.player').first();
  const fallback = await player.getAttribute('data-fallback');
  if (fallback) {
    log(`note: frame-by-frame fallback: ${fallback}`);
    await player.locator('.frame-canvas[data-frame="0"]').waitFor({ timeout: 20000 });
  } else {
    const video = player.locator('video');
    await page.waitForFunction(() => {
      const v = document.querySelector('#page-traffic .player video');
      return v && v.readyState >= 2 && v.currentTime > 0.3 && !v.paused;
    }, null, { timeout: 30000 });
    const [w, d] = await video.evaluate((v) => [v.videoWidth, v.duration]);
    assert.equal(w, 320, 'the video decodes at its size');
    assert.ok(d > 2.5, `video duration ${d}`);
    log(`video plays (duration ${d.toFixed(2)} s)`);
  }
  // Ground-truth boxes on the overlay canvas over the <video> (or on the frame canvas in fallback).
  const boxed = await page.waitForFunction((fb) => {
    const c = fb ? document.querySelector('#page-traffic .player .frame-canvas') : document.querySelector('#page-traffic .player canvas.overlay');
    if (!c || !c.width || !(+c.dataset.boxes > 0)) return 0;
    if (fb) return 1000;
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let i = 3; i < d.length; i += 4) if (d[i] > 0) n++;
    return n > 40 ? n : 0;
  }, !!fallback, { timeout: 30000, polling: 100 });
  log(`overlay box pixels: ${await boxed.jsonValue()}`);
  await player.scrollIntoViewIfNeeded();
  await shot('traffic-synthesis');
  // The render button is free as soon as the job is terminal.
  assert.equal(await traffic.getByRole('button', { name: /Render/ }).isDisabled(), false, 'render button not busy after the job');

  // ---------------------------------------------------------------- occluder
  // Paint a static occluder (black, as the server reads the map: < 128 = static)
  // as a disc on the path of vehicle 0 (its middle keyframe's centre), re-run
  // the analysis with it and render again: no vehicle pixel may appear in the
  // disc, while the first render had vehicles crossing it.
  const firstSynth = await traffic.getAttribute('data-synth');
  const firstScene = await traffic.getAttribute('data-scene');
  await traffic.locator('details.occ-editor summary').click();
  const occ = traffic.locator('canvas.occ-canvas');
  await occ.scrollIntoViewIfNeeded();
  assert.match(await traffic.locator('details.occ-editor').textContent(), /Black = static/, 'the legend says black is static');
  assert.equal(await traffic.getByLabel(/occluder \/ static \(black\)/).isChecked(), true, 'the occluder brush is the default');
  const RADIUS = 9;
  await traffic.getByLabel('Brush radius').fill(String(RADIUS));
  const mid = vehicles[0].keyframes[Math.floor(vehicles[0].keyframes.length / 2)].window;
  const SIGN = [Math.round((mid.x0 + mid.x1) / 2), Math.round((mid.y0 + mid.y1) / 2)];
  const HALF = 5; // the checked square: well inside the disc
  const occBox = await occ.boundingBox();
  const [ow, oh] = await occ.evaluate((c) => [c.width, c.height]);
  const q = [occBox.x + (SIGN[0] / ow) * occBox.width, occBox.y + (SIGN[1] / oh) * occBox.height];
  await page.mouse.click(q[0], q[1]);
  const painted = await occ.evaluate((c, [sx, sy, h]) => {
    const d = c.getContext('2d').getImageData(sx - h, sy - h, 2 * h + 1, 2 * h + 1).data;
    let black = 0;
    for (let i = 0; i < d.length; i += 4) if (d[i] < 128) black++;
    return black / (d.length / 4);
  }, [SIGN[0], SIGN[1], HALF]);
  assert.ok(painted > 0.99, `the sign is painted black on the editor (${painted})`);
  await traffic.getByRole('button', { name: 'Upload and re-run analysis' }).click();
  await page.waitForFunction((old) => {
    const d = document.querySelector('#page-traffic').dataset.scene;
    return d && d !== old;
  }, firstScene, { timeout: 120000 });
  await traffic.getByRole('button', { name: /Render/ }).click();
  await page.waitForFunction((old) => {
    const d = document.querySelector('#page-traffic').dataset.synth;
    return d && d !== old;
  }, firstSynth, { timeout: 120000 });
  const secondSynth = await traffic.getAttribute('data-synth');
  const secondScene = await traffic.getAttribute('data-scene');
  // Per render: over frames, the largest fraction of the sign's pixels that differ
  // from the background by more than 40 in some channel (the MP4 is lossy).
  const bandChange = await page.evaluate(async ({ key, jobs, scene, sign, half }) => {
    const h = { Authorization: `Bearer ${key}` };
    const img = async (url) => {
      const b = await (await fetch(url, { headers: h })).blob();
      const bm = await createImageBitmap(b);
      const c = new OffscreenCanvas(bm.width, bm.height);
      const ctx = c.getContext('2d');
      ctx.drawImage(bm, 0, 0);
      return ctx.getImageData(0, 0, bm.width, bm.height);
    };
    const sc = await (await fetch(`/v1/traffic/scenes/${scene}`, { headers: h })).json();
    const bg = await img(sc.background_url);
    const out = [];
    for (const id of jobs) {
      const job = await (await fetch(`/v1/jobs/${id}`, { headers: h })).json();
      const o = job.outputs.find((x) => x.name === 'video');
      let worst = 0;
      for (let n = 0; n < o.video.frame_count; n += 3) {
        const f = await img(`${o.url}/frames/${n}`);
        let changed = 0;
        let total = 0;
        for (let y = sign[1] - half; y <= sign[1] + half; y++) {
          for (let x = sign[0] - half; x <= sign[0] + half; x++) {
            const i = 4 * (y * f.width + x);
            const d = Math.max(Math.abs(f.data[i] - bg.data[i]), Math.abs(f.data[i + 1] - bg.data[i + 1]), Math.abs(f.data[i + 2] - bg.data[i + 2]));
            if (d > 40) changed++;
            total++;
          }
        }
        worst = Math.max(worst, changed / total);
      }
      out.push(worst);
    }
    return out;
  }, { key: KEY, jobs: [firstSynth, secondSynth], scene: secondScene, sign: SIGN, half: HALF });
  log(`sign pixels changed by vehicles at ${SIGN}: without occluder ${bandChange[0].toFixed(4)}, with ${bandChange[1].toFixed(4)}`);
  assert.ok(bandChange[0] > 0.1, `vehicles cross the sign's place without the occluder (${bandChange[0]})`);
  assert.ok(bandChange[1] < 0.01, `no vehicle is drawn over the painted occluder (${bandChange[1]})`);
  await player.scrollIntoViewIfNeeded();
  await shot('traffic-occluder-render');

  // ---------------------------------------------------------------- CVAT import
  // The same vehicles as a CVAT export: the analysis takes them from the file.
  const beforeCvat = await traffic.getAttribute('data-scene');
  await traffic.getByLabel(/^Upload cvat annotations/).setInputFiles(env('TRAFFIC_CVAT'));
  await page.waitForFunction(() => [...document.querySelectorAll('#page-traffic .picker select')].some((s) => s.selectedOptions[0] && /road-cvat\.xml/.test(s.selectedOptions[0].textContent)), null, { timeout: 30000 });
  await traffic.getByRole('button', { name: /Run analysis/ }).click();
  await page.waitForFunction((old) => {
    const d = document.querySelector('#page-traffic').dataset.scene;
    return d && d !== old;
  }, beforeCvat, { timeout: 120000 });
  const cvatJobId = await traffic.getAttribute('data-scene');
  const cvatJob = await page.evaluate(async ([key, id]) => (await fetch(`/v1/jobs/${id}`, { headers: { Authorization: `Bearer ${key}` } })).json(), [KEY, cvatJobId]);
  assert.ok(cvatJob.inputs && JSON.stringify(cvatJob.inputs).includes('cvat'), `the analysis had the cvat input: ${JSON.stringify(cvatJob.inputs)}`);
  assert.deepEqual(cvatJob.params.vehicles, [], 'drawn vehicles are not sent with a CVAT file');
  const cvatScene = await page.evaluate(async ([key, id]) => (await fetch(`/v1/traffic/scenes/${id}`, { headers: { Authorization: `Bearer ${key}` } })).json(), [KEY, cvatJobId]);
  assert.deepEqual(cvatScene.vehicles.map((v) => v.id), ['car-0', 'car-1'], 'the vehicles come from the CVAT tracks');
  await traffic.locator('table.vehicles').first().scrollIntoViewIfNeeded();
  await shot('traffic-cvat-analysis');
  log('CVAT import analysed from the traffic page');

  // ---------------------------------------------------------------- sprites
  await page.getByRole('link', { name: 'Sprites' }).click();
  const sprites = page.locator('#page-sprites');
  await sprites.waitFor();
  await sprites.getByLabel('Upload sprite video').setInputFiles(env('PUPPET_CLIP'));
  const sc = sprites.locator('.frame-canvas').first();
  await sprites.locator('.frame-canvas[data-frame="0"]').first().waitFor({ timeout: 30000 });
  await centre(sc);
  for (const p of joints) {
    const q = await toPage(sc, p);
    await page.mouse.click(q[0], q[1]);
  }
  assert.equal(await sprites.getAttribute('data-placed'), '21', 'all joints placed');
  await shot('sprites-joints');
  log('21 joints placed');

  await sprites.getByRole('button', { name: /^Track/ }).click();
  await page.waitForFunction(() => document.querySelector('#page-sprites').dataset.tracked, null, { timeout: 120000 });
  assert.equal(await sprites.getAttribute('data-tracked'), '24');
  await seek(sprites, 12);
  assert.equal(await sc.getAttribute('data-joints'), '21', 'the tracked skeleton is drawn on frame 12');
  // The skeleton overlay is really on the canvas: bone colours (green/orange/yellow) near the pelvis.
  const coloured = await sc.evaluate((c) => {
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let i = 0; i < d.length; i += 4) {
      const [r, g, b] = [d[i], d[i + 1], d[i + 2]];
      if ((r > 200 && g > 180 && b < 90) || (r < 90 && g > 170 && b < 130) || (r > 200 && g < 130 && b < 90)) n++;
    }
    return n;
  });
  assert.ok(coloured > 100, `skeleton pixels on the tracked frame: ${coloured}`);
  await centre(sc);
  await shot('sprites-tracked');
  log(`tracked; skeleton pixels ${coloured}`);

  // Correct a joint by dragging it on frame 12, then re-run the tracking from there.
  const lastTrack = () => page.evaluate(async (key) => {
    const jobs = await (await fetch('/v1/jobs?kind=sprites.track&limit=1', { headers: { Authorization: `Bearer ${key}` } })).json();
    const out = jobs.jobs[0].outputs.find((o) => o.name === 'skeletons');
    const doc = await (await fetch(out.url, { headers: { Authorization: `Bearer ${key}` } })).json();
    return { job: jobs.jobs[0], doc };
  }, KEY);
  const { job: job1, doc: run1 } = await lastTrack();
  const tracked12 = run1.frames[12].joints;
  /** The tracking result the page shows, as its download. */
  const pageResult = async () => {
    const [dl] = await Promise.all([page.waitForEvent('download'), sprites.getByRole('button', { name: 'Download the skeletons (JSON)' }).click()]);
    return JSON.parse(fs.readFileSync(await dl.path(), 'utf8'));
  };
  await centre(sc);
  const from = await toPage(sc, tracked12[11]);
  const to = await toPage(sc, [tracked12[11][0] + 4, tracked12[11][1] + 3]);
  await page.mouse.move(from[0], from[1]);
  await page.mouse.down();
  await page.mouse.move(to[0], to[1], { steps: 4 });
  await page.mouse.up();
  await sprites.getByRole('button', { name: /Re-run tracking with 1 correction/ }).waitFor({ timeout: 5000 });
  await sprites.getByRole('button', { name: /Re-run tracking with 1 correction/ }).click();
  await page.waitForFunction(() => document.querySelector('#page-sprites').dataset.trackRuns === '2', null, { timeout: 120000 });
  assert.equal(await sc.getAttribute('data-joints'), '21');
  await centre(sc);
  await shot('sprites-corrected');
  // Re-tracked from frame 12 only, on the server: the job resumed the first
  // one at 12, tracked 12 frames, and every earlier frame is the first result, exactly.
  assert.equal(await sprites.getAttribute('data-retracked-from'), '12');
  const { job: job2, doc: run2 } = await lastTrack();
  assert.notEqual(job2.id, job1.id);
  assert.equal(job2.params.options.resume_from, 12, 'the job that ran resumed at the corrected frame');
  assert.equal(job2.inputs.previous, job1.id, 'it continues the first tracking job');
  assert.equal(run2.tracking.resumed_from, 12);
  assert.equal(run2.tracking.tracked_frames, 12, 'only frames 12–23 were tracked');
  assert.ok(run2.tracking.decoded_before_resume.every((f) => f < 12), 'frames read before 12: the tracker state only');
  assert.equal(run2.frames.length, 24);
  for (let n = 0; n < 12; n++) {
    assert.deepEqual(run2.frames[n], run1.frames[n], `frame ${n} before the correction is unchanged`);
    assert.deepEqual(run2.sources[n], run1.sources[n], `frame ${n}: sources unchanged`);
  }
  const shown2 = await pageResult();
  assert.deepEqual(shown2.frames, run2.frames, 'the page shows the job\'s result as it is (it merges nothing)');
  const c12 = shown2.frames[12].joints[11];
  assert.ok(Math.hypot(c12[0] - tracked12[11][0] - 4, c12[1] - tracked12[11][1] - 3) < 1.5, `the corrected joint is where it was dropped: ${c12}`);
  log('re-tracked from the corrected frame only');

  // Occlusion mark and lock from the confidence timeline.
  const tl = sprites.locator('.confidence-timeline canvas');
  await sprites.getByLabel('Dragging on the timeline').selectOption('joint');
  await tl.scrollIntoViewIfNeeded();
  const tb = await tl.boundingBox();
  const [tw, th] = await tl.evaluate((c) => [c.width, c.height]);
  const KNEE = 14;
  const at = (f, j) => [tb.x + ((f + 0.5) / 24) * tb.width, tb.y + ((2 + j * 6 + 2.5) / th) * tb.height];
  const m0 = at(16, KNEE);
  const m1 = at(19, KNEE);
  await page.mouse.move(m0[0], m0[1]);
  await page.mouse.down();
  await page.mouse.move(m1[0], m1[1], { steps: 4 });
  await page.mouse.up();
  assert.equal(await tl.getAttribute('data-occlusions'), '1', `an occlusion mark from the drag (timeline ${tw}×${th})`);
  assert.equal(await sprites.getByLabel('first occluded frame of mark 1').inputValue(), '16');
  assert.equal(await sprites.getByLabel('last occluded frame of mark 1').inputValue(), '19');
  await seek(sprites, 20);
  await sprites.locator('.joint-editor button.joint[data-joint="3"]').first().click();
  await sprites.getByRole('button', { name: 'Lock the selected joint here' }).click();
  const head20 = shown2.frames[20].joints[3].map((v) => Math.round(v * 10) / 10);
  const rerun = sprites.getByRole('button', { name: /Re-run tracking with 2 correction\(s\) and 1 occlusion mark/ });
  await rerun.waitFor({ timeout: 5000 });
  await rerun.click();
  await page.waitForFunction(() => document.querySelector('#page-sprites').dataset.trackRuns === '3', null, { timeout: 120000 });
  const { job: job3, doc: run3 } = await lastTrack();
  assert.deepEqual(job3.params.options.occlusions, [{ start: 16, end: 19, joints: [KNEE] }], 'the mark reaches the tracker');
  assert.deepEqual(job3.params.options.corrections.find((c) => c.frame === 20), { frame: 20, joint: 3, position: head20 }, 'the lock is a correction at the shown position');
  for (let n = 16; n <= 19; n++) {
    assert.ok(['interpolated', 'held'].includes(run3.sources[n][KNEE]), `frame ${n}: the marked knee is filled in, not tracked (${run3.sources[n][KNEE]})`);
    assert.ok(run3.frames[n].confidence[KNEE] < 0.5, `frame ${n}: the marked knee has low confidence`);
  }
  assert.ok([16, 17, 18, 19].some((n) => run2.sources[n][KNEE] === 'tracked'), 'before the mark the knee was tracked there');
  assert.equal(run3.frames[20].confidence[3], 1, 'the locked head has confidence 1');
  // The first edit is the mark at 16, which holds no correction: the server
  // resumes at the latest correction before it (12, unchanged since run 2).
  assert.equal(await sprites.getAttribute('data-retracked-from'), '12', 'the re-track resumes at the correction before the first edit');
  assert.equal(job3.params.options.resume_from, 12);
  assert.equal(job3.inputs.previous, job2.id);
  assert.equal(run3.tracking.tracked_frames, 12);
  for (let n = 0; n < 12; n++) assert.deepEqual(run3.frames[n], run2.frames[n], `frame ${n} before the resume is unchanged`);
  const shown3 = await pageResult();
  assert.deepEqual(shown3.frames, run3.frames, 'the page shows the job\'s result as it is');
  await tl.scrollIntoViewIfNeeded();
  await shot('sprites-occlusion-and-lock');
  log('occlusion mark and lock re-tracked from frame 12 (the correction before the mark)');

  // Animate into a drawn target: the frame order as a plot, with the job's numbers.
  await sprites.getByRole('button', { name: 'Start from the skeleton on this frame' }).click();
  await sprites.getByRole('button', { name: 'Add key pose' }).click();
  await sprites.getByLabel('Frames', { exact: true }).fill('8');
  await sprites.getByRole('button', { name: 'Use key poses as target' }).click();
  assert.equal(await sprites.getAttribute('data-target'), '8');
  await sprites.getByRole('button', { name: /^Animate/ }).click();
  await page.waitForFunction(() => document.querySelector('#page-sprites').dataset.animated, null, { timeout: 180000 });
  const order = await page.evaluate(async ([id, key]) => {
    const h = { headers: { Authorization: `Bearer ${key}` } };
    const job = await (await fetch(`/v1/jobs/${id}`, h)).json();
    return (await fetch(job.outputs.find((o) => o.name === 'frame_order').url, h)).json();
  }, [await sprites.getAttribute('data-animated'), KEY]);
  const orderPlot = sprites.locator('figure.plot', { hasText: 'Frame order' });
  assert.equal(await orderPlot.getAttribute('data-points'), String(order.frames.length), 'one point per target frame');
  const plotted = await orderPlot.locator('table.plot-data tbody tr td:nth-child(2)').allTextContents();
  assert.deepEqual(plotted.map(Number), order.frames.map((f) => f.source), 'the plot is the job\'s frame order');
  assert.equal(await sprites.locator('figure.plot', { hasText: 'Pose cost per target frame' }).count(), 1);
  await orderPlot.scrollIntoViewIfNeeded();
  await shot('sprites-animated-plots');
  log(`animated: frame order of ${order.frames.length} target frames plotted`);

  assert.deepEqual(pageErrors.map(String), [], 'no uncaught page errors');
  log('studio e2e passed');
} catch (e) {
  failed = true;
  console.error(e);
  await shot('failure').catch(() => {});
} finally {
  await browser.close();
}
process.exit(failed ? 1 : 0);
