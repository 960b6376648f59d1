// Job forms rendered from GET /v1/kinds (web/kindform.js) in headless
// Chromium, against a real `vsynth serve` (started by tests/studio.rs):
// every kind's params schema renders a form whose untouched value is `{}`
// (the server's defaults); a changed param is validated against the schema's
// bounds in the page; the panorama page's register form, rendered from the
// schema, sends exactly the changed params and the server stores them; the
// pose page's settings form comes from the schema as well. The traffic and
// sprites pages render every params field of their kinds from the schema too
// (the page keeps only what it draws: vehicles, joints, corrections, the
// scenario), and send the changed params merged with their own. Drafts: the
// panorama page's video, camera keyframes and params, the pose page's photos,
// skeletons and settings, and the traffic and sprites params come back after a
// reload.
//
// Env: STUDIO_URL, STUDIO_KEY, PAN_ASSET (an uploaded video asset id),
// SCREENSHOT_DIR, CHROMIUM.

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
const ASSET = env('PAN_ASSET');
const SHOTS = env('SCREENSHOT_DIR', 'studio-screenshots');
fs.mkdirSync(SHOTS, { recursive: true });
const log = (...a) => console.log('[kindform]', ...a);

const browser = await chromium.launch({
  executablePath: env('CHROMIUM', '/usr/bin/chromium'),
  headless: true,
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync'],
});
const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
const pageErrors = [];
page.on('pageerror', (e) => pageErrors.push(e));
page.on('console', (m) => {
  if (m.type() === 'error') log('console.error:', m.text());
});

async function api(p) {
  const r = await fetch(`${BASE}${p}`, { headers: { authorization: `Bearer ${KEY}` } });
  assert.equal(r.status, 200, `GET ${p}`);
  return r.json();
}
const shot = (name) => page.screenshot({ path: path.join(SHOTS, `kindform-${name}.png`), fullPage: false });

/** The newest job of `kind` once it exists (the page submits it). */
async function newestJob(kind, not = null) {
  for (let i = 0; i < 100; i++) {
    const j = (await api(`/v1/jobs?kind=${kind}&limit=1`)).jobs[0];
    if (j && j.id !== not) return j;
    await new Promise((r) => setTimeout(r, 100));
  }
  assert.fail(`no ${kind} job was submitted`);
}

/** The body of the next POST /v1/jobs that `click` causes. */
async function submitted(click) {
  const sent = page.waitForRequest((r) => r.method() === 'POST' && r.url().endsWith('/v1/jobs'), { timeout: 10000 });
  await click();
  return JSON.parse((await sent).postData());
}

/**
 * Every field of `schema` (a kind's params) that the form must show: the
 * top-level properties, and those of the nested objects named in `nested`,
 * as `data-param` paths, less the page's own (`omit`).
 */
function fieldsOf(schema, nested = [], omit = []) {
  const out = [];
  for (const [name, s] of Object.entries(schema.properties || {})) {
    if (omit.includes(name)) continue;
    out.push(name);
    if (nested.includes(name)) {
      const inner = s.properties ? s : (s.oneOf || []).find((v) => v.properties) || {};
      for (const sub of Object.keys(inner.properties || {})) if (!omit.includes(`${name}.${sub}`)) out.push(`${name}.${sub}`);
    }
  }
  return out;
}

/** Assert that `host` (a kind form) has a control for every field and none for the page's own. */
async function assertFields(host, schema, { nested = [], omit = [] }) {
  const want = fieldsOf(schema, nested, omit);
  const have = await host.evaluate((h) => [...h.querySelectorAll('[data-param]')].map((e) => e.dataset.param));
  for (const f of want) assert.ok(have.includes(f), `${await host.getAttribute('data-kind')}: ${f} is rendered from the schema (${have})`);
  for (const o of omit) assert.ok(!have.includes(o), `${await host.getAttribute('data-kind')}: ${o} is the page's own control`);
  return have.length;
}

let failed = false;
try {
  await page.goto(`${BASE}/`);
  await page.getByLabel('API key').fill(KEY);
  await page.getByRole('button', { name: 'Sign in', exact: true }).click();
  await page.locator('body.authed').waitFor();

  // Every kind's schema renders, and an untouched form asks for nothing but
  // its required params (the server fills in the defaults).
  const rendered = await page.evaluate(async () => {
    const kf = await import('/studio/kindform.js');
    const out = {};
    for (const k of await kf.kinds()) {
      const form = kf.paramsForm(k.params);
      const required = k.params.required || [];
      let value;
      try {
        value = form.value();
      } catch (e) {
        value = { error: e.message };
      }
      out[k.name] = { controls: form.root.querySelectorAll('[data-param]').length, value, required };
    }
    return out;
  });
  const kinds = Object.keys(rendered);
  assert.ok(kinds.length >= 10, `kinds rendered: ${kinds}`);
  for (const [name, r] of Object.entries(rendered)) {
    if (r.required.length === 0) {
      assert.deepEqual(r.value, {}, `${name}: an untouched form is the server's defaults`);
    }
  }
  assert.ok(rendered['panorama.register'].controls >= 6, JSON.stringify(rendered['panorama.register']));
  log(`${kinds.length} kinds rendered`);

  // The bounds come from the schema: background.median's step is ≥ 1.
  const bounds = await page.evaluate(async () => {
    const kf = await import('/studio/kindform.js');
    const form = kf.paramsForm(await kf.kindSchema('background.median'));
    document.body.append(form.root);
    const step = form.root.querySelector('[data-param="step"]');
    const res = { min: step.min, value: step.value };
    step.value = '0';
    try {
      form.value();
      res.error = null;
    } catch (e) {
      res.error = e.message;
    }
    step.value = '3';
    res.changed = form.value();
    form.root.remove();
    return res;
  });
  assert.deepEqual(bounds, { min: '1', value: '1', error: 'params.step must be ≥ 1', changed: { step: 3 } });
  log('bounds from the schema');

  // The panorama page's register form comes from /v1/kinds.
  await page.getByRole('link', { name: 'Panorama' }).click();
  const pano = page.locator('#page-panorama');
  await pano.waitFor();
  await pano.locator('.kindform-host[data-kind="panorama.register"][data-ready="true"]').waitFor({ state: 'attached', timeout: 10000 });
  await pano.locator('select').first().selectOption(ASSET);
  const reg = pano.locator('.kindform-host[data-kind="panorama.register"]');
  const width = reg.locator('[data-param="preview_width"]');
  assert.equal(await width.inputValue(), '1600', 'the schema default is shown');
  assert.equal(await width.getAttribute('max'), '8192', 'the schema maximum is the input max');
  const before = (await api('/v1/jobs?kind=panorama.register')).jobs.length;
  // Out of bounds: the form says which param, and nothing is submitted.
  await width.fill('10');
  await pano.getByRole('button', { name: /Register/ }).click();
  const card = pano.locator('section', { has: page.getByRole('button', { name: /Register/ }) });
  await card.locator('.error:not(:empty)').first().waitFor({ state: 'attached', timeout: 10000 });
  assert.match(await card.locator('.error:not(:empty)').first().textContent(), /params\.preview_width must be ≥ 64/);
  assert.equal((await api('/v1/jobs?kind=panorama.register')).jobs.length, before, 'an invalid form submits nothing');
  // Changed values are what the server receives.
  await width.fill('320');
  await reg.locator('[data-param="bundle_adjust"]').uncheck();
  const sent = page.waitForRequest((r) => r.method() === 'POST' && r.url().endsWith('/v1/jobs'));
  await pano.getByRole('button', { name: /Register/ }).click();
  const body = JSON.parse((await sent).postData());
  assert.deepEqual(body.params, { preview_width: 320, bundle_adjust: false }, 'the form sends the changed params only');
  let job;
  for (let i = 0; i < 100 && !job; i++) {
    job = (await api('/v1/jobs?kind=panorama.register')).jobs[0];
    if (!job) await new Promise((r) => setTimeout(r, 100));
  }
  assert.ok(job, 'the register job was submitted');
  // The server stores the params it deserialised: the changed values, its defaults for the rest.
  assert.equal(job.params.preview_width, 320, JSON.stringify(job.params));
  assert.equal(job.params.bundle_adjust, false, JSON.stringify(job.params));
  assert.equal(job.params.relink, true, JSON.stringify(job.params));
  assert.equal(job.inputs.video, ASSET);
  log(`submitted ${job.id} with ${JSON.stringify(job.params)}`);
  // The registration as a picture, its warnings next to the step (a static camera is warned about).
  await page.waitForFunction(() => document.querySelector('#page-panorama').dataset.registered, null, { timeout: 120000 });
  const done = await api(`/v1/jobs/${job.id}`);
  const regDoc = await api(new URL(done.outputs.find((o) => o.name === 'registration').url, BASE).pathname + new URL(done.outputs.find((o) => o.name === 'registration').url, BASE).search);
  const topo = pano.locator('figure.plot', { hasText: 'Registration topology' });
  const registered = regDoc.homographies.filter(Boolean).length;
  assert.equal(await topo.getAttribute('data-points'), String(registered), 'one point per registered frame');
  assert.equal(await topo.locator('svg circle').count(), registered);
  assert.equal(await topo.locator('table.plot-data tbody tr').count(), regDoc.edges.length, 'one row per link');
  const warned = [...new Set([...(regDoc.warnings || []), ...(done.warnings || [])])];
  assert.ok(warned.length > 0, `a static camera is warned about: ${JSON.stringify(done.warnings)}`);
  const shownWarnings = await card.locator('ul.warnings li').allTextContents();
  assert.deepEqual(shownWarnings.map((w) => w.replace(/^⚠ /, '')), warned, 'every warning is shown next to the registration step');
  await topo.scrollIntoViewIfNeeded();
  await shot('panorama');
  log(`registration drawn: ${registered} frames, ${regDoc.edges.length} links, ${warned.length} warning(s)`);

  // The pose page's settings come from the schema too, less what it draws itself.
  await page.getByRole('link', { name: 'Pose' }).click();
  await page.locator('#page-pose summary', { hasText: 'Synthesis settings' }).click();
  const pose = page.locator('#page-pose .kindform-host[data-kind="pose.synthesize"][data-ready="true"]');
  await pose.waitFor({ state: 'attached', timeout: 10000 });
  const fusion = await pose.locator('[data-param="fusion"] option').allTextContents();
  assert.deepEqual(fusion, ['default', 'mrf', 'average'], 'the fusion enum is a select');
  for (const own of ['skeletons', 'target', 'chroma', 'topology']) {
    assert.equal(await pose.locator(`[data-param="${own}"]`).count(), 0, `${own} is the page's own control`);
  }
  log('pose settings from the schema');

  const schemas = Object.fromEntries((await api('/v1/kinds')).kinds.map((k) => [k.name, k.params]));

  // ---------------------------------------------------------------- traffic
  // Every params field of propose / analyze / synthesize comes from the schema;
  // the vehicles (drawn) and the preset name and scenario (the timeline) are the page's.
  await page.getByRole('link', { name: 'Traffic' }).click();
  const traffic = page.locator('#page-traffic');
  const host = (root, kind) => root.locator(`.kindform-host[data-kind="${kind}"][data-ready="true"]`);
  for (const k of ['traffic.propose', 'traffic.analyze', 'traffic.synthesize']) await host(traffic, k).waitFor({ state: 'attached', timeout: 10000 });
  await assertFields(host(traffic, 'traffic.propose'), schemas['traffic.propose'], {});
  await assertFields(host(traffic, 'traffic.analyze'), schemas['traffic.analyze'], { nested: ['options', 'cvat'], omit: ['vehicles'] });
  await assertFields(host(traffic, 'traffic.synthesize'), schemas['traffic.synthesize'], { nested: ['options', 'preset_options'], omit: ['preset', 'scenario'] });
  assert.equal(await traffic.getByLabel('Duration (s)', { exact: true }).inputValue(), String(schemas['traffic.synthesize'].properties.preset_options.properties.duration_s.default),
    'the preset duration shown is the schema default');
  await traffic.locator('.picker select').first().selectOption(ASSET);
  await traffic.locator('summary', { hasText: 'Proposal settings' }).click();
  await host(traffic, 'traffic.propose').locator('[data-param="max_proposals"]').fill('3');
  let sentBody = await submitted(() => traffic.getByRole('button', { name: /Propose vehicles/ }).click());
  assert.deepEqual(sentBody, { kind: 'traffic.propose', inputs: { video: ASSET }, params: { max_proposals: 3 } }, 'propose sends the changed param');
  const propose = await newestJob('traffic.propose');
  assert.equal(propose.params.max_proposals, 3, JSON.stringify(propose.params));
  assert.equal(propose.params.min_area, schemas['traffic.propose'].properties.min_area.default, 'the server fills in its defaults');
  await host(traffic, 'traffic.analyze').locator('summary', { hasText: 'Analysis settings' }).click();
  await host(traffic, 'traffic.analyze').locator('[data-param="options.components"]').fill('4');
  sentBody = await submitted(() => traffic.getByRole('button', { name: /Run analysis/ }).click());
  assert.deepEqual(sentBody.params.options, { components: 4 }, 'analyze sends the changed nested param');
  assert.ok(Array.isArray(sentBody.params.vehicles), 'and the drawn vehicles, the page\'s own');
  assert.deepEqual(Object.keys(sentBody.params).sort(), ['options', 'vehicles']);
  await page.waitForFunction(() => document.querySelector('#page-traffic').dataset.draft === 'saved', null, { timeout: 10000 });
  await shot('traffic');
  log('traffic forms from the schema');

  // ---------------------------------------------------------------- sprites
  await page.getByRole('link', { name: 'Sprites' }).click();
  const sprites = page.locator('#page-sprites');
  for (const k of ['sprites.track', 'sprites.animate', 'skeleton.import']) await host(sprites, k).waitFor({ state: 'attached', timeout: 10000 });
  const trackHost = host(sprites, 'sprites.track');
  await assertFields(trackHost, schemas['sprites.track'], { nested: ['options'], omit: ['initial', 'topology', 'options.corrections', 'options.occlusions', 'options.resume_from'] });
  await assertFields(host(sprites, 'sprites.animate'), schemas['sprites.animate'], { nested: ['options'], omit: ['source_skeletons', 'target_skeletons'] });
  await assertFields(host(sprites, 'skeleton.import'), schemas['skeleton.import'], { nested: ['options'] });
  assert.deepEqual(await host(sprites, 'skeleton.import').locator('[data-param="format"] option').allTextContents(), schemas['skeleton.import'].properties.format.enum,
    'the import formats are the schema enum');
  for (const own of ['options.camera.width', 'options.camera.height']) {
    assert.equal(await host(sprites, 'skeleton.import').locator(`[data-param="${own}"]`).count(), 0, `${own} is the source video's size`);
  }
  await sprites.locator('.picker select').first().selectOption(ASSET);
  await sprites.locator('.frame-canvas[data-frame="0"]').first().waitFor({ timeout: 20000 });
  const joints = Array.from({ length: 21 }, (_, j) => [10 + (j % 7) * 10, 10 + Math.floor(j / 7) * 15]);
  await sprites.getByLabel('Initial joints (JSON, 21 [x, y])').fill(JSON.stringify(joints));
  await sprites.getByRole('button', { name: 'Apply joints JSON' }).click();
  await sprites.getByLabel('Track frames').fill('4');
  await trackHost.locator('[data-param="options.predict_velocity"]').uncheck();
  sentBody = await submitted(() => sprites.getByRole('button', { name: /^Track/ }).click());
  assert.deepEqual(sentBody.params, { initial: joints, options: { max_frames: 4, predict_velocity: false } }, 'track sends the joints and the changed params');
  const track = await newestJob('sprites.track');
  assert.equal(track.params.options.max_frames, 4, JSON.stringify(track.params));
  assert.equal(track.params.options.predict_velocity, false);
  assert.equal(track.params.options.max_limb_stretch, schemas['sprites.track'].properties.options.properties.max_limb_stretch.default);
  await page.waitForFunction(() => document.querySelector('#page-sprites').dataset.tracked === '4', null, { timeout: 60000 });
  await page.waitForFunction(() => document.querySelector('#page-sprites').dataset.draft === 'saved', null, { timeout: 10000 });
  await shot('sprites');
  log(`sprites forms from the schema; tracked with ${JSON.stringify(sentBody.params.options)}`);

  // ---------------------------------------------------------------- drafts
  // Panorama: the video, a camera keyframe and the params.
  await page.getByRole('link', { name: 'Panorama' }).click();
  await pano.getByRole('button', { name: 'Add keyframe at the current frame' }).click();
  await pano.getByLabel('pan (°)').first().fill('12');
  await page.waitForFunction(() => document.querySelector('#page-panorama').dataset.draft === 'saved', null, { timeout: 10000 });
  // Pose: photo 1, its skeleton, the cut-out and a setting.
  await page.getByRole('link', { name: 'Pose' }).click();
  const poseRoot = page.locator('#page-pose');
  await poseRoot.locator('.picker select').first().selectOption(ASSET);
  await poseRoot.locator('summary', { hasText: 'Joint list and JSON' }).first().click();
  await poseRoot.getByLabel('Skeleton 1 (JSON)').fill(JSON.stringify(joints));
  await poseRoot.getByRole('button', { name: 'Apply JSON' }).first().click();
  await poseRoot.getByLabel('a clean plate').check();
  await pose.locator('[data-param="plate_threshold"]').fill('40');
  await page.waitForFunction(() => document.querySelector('#page-pose').dataset.draft === 'saved', null, { timeout: 10000 });
  const stored = (await api('/v1/drafts/pose.page'));
  assert.equal(stored.photos[0].photo, ASSET, JSON.stringify(stored));

  await page.reload();
  await page.locator('body.authed').waitFor();
  const restored = (id) => page.waitForFunction((i) => document.querySelector(`#page-${i}`) && document.querySelector(`#page-${i}`).dataset.draft === 'restored', id, { timeout: 20000 });
  await restored('pose');
  const pose2 = page.locator('#page-pose');
  assert.equal(await pose2.locator('.picker select').first().inputValue(), ASSET, 'photo 1 is chosen again');
  assert.deepEqual(JSON.parse(await pose2.getByLabel('Skeleton 1 (JSON)').inputValue()), joints, 'its skeleton is back');
  assert.equal(await pose2.getByLabel('a clean plate').isChecked(), true, 'the cut-out choice is back');
  await pose2.locator('.kindform-host[data-kind="pose.synthesize"][data-ready="true"]').waitFor({ state: 'attached', timeout: 10000 });
  assert.equal(await pose2.locator('[data-param="plate_threshold"]').inputValue(), '40', 'the setting is back');
  await pose2.locator('summary', { hasText: 'Synthesis settings' }).click();
  await shot('pose-restored');

  await page.getByRole('link', { name: 'Panorama' }).click();
  await restored('panorama');
  const pano2 = page.locator('#page-panorama');
  assert.equal(await pano2.locator('select').first().inputValue(), ASSET, 'the panorama video is chosen again');
  assert.equal(await pano2.getByLabel('pan (°)').count(), 1, 'one camera keyframe');
  assert.equal(await pano2.getByLabel('pan (°)').first().inputValue(), '12', 'the camera keyframe is back');
  await pano2.locator('.kindform-host[data-kind="panorama.register"][data-ready="true"]').waitFor({ state: 'attached', timeout: 10000 });
  assert.equal(await pano2.locator('[data-param="preview_width"]').inputValue(), '320', 'the register params are back');
  assert.equal(await pano2.locator('[data-param="bundle_adjust"]').isChecked(), false);
  await page.waitForFunction((id) => document.querySelector('#page-panorama').dataset.registered === id, job.id, { timeout: 20000 });
  assert.equal(await pano2.locator('figure.plot', { hasText: 'Registration topology' }).count(), 1, 'the registration is back, drawn');
  await shot('panorama-restored');

  await page.getByRole('link', { name: 'Traffic' }).click();
  await restored('traffic');
  const traffic2 = page.locator('#page-traffic');
  await host(traffic2, 'traffic.analyze').waitFor({ state: 'attached', timeout: 10000 });
  assert.equal(await traffic2.locator('[data-param="options.components"]').inputValue(), '4', 'the analysis params are back');
  assert.equal(await traffic2.locator('[data-param="max_proposals"]').inputValue(), '3', 'the proposal params are back');

  await page.getByRole('link', { name: 'Sprites' }).click();
  await restored('sprites');
  const sprites2 = page.locator('#page-sprites');
  await host(sprites2, 'sprites.track').waitFor({ state: 'attached', timeout: 10000 });
  assert.equal(await sprites2.getByLabel('Track frames').inputValue(), '4', 'the tracker params are back');
  assert.equal(await sprites2.locator('[data-param="options.predict_velocity"]').isChecked(), false);
  await page.waitForFunction(() => document.querySelector('#page-sprites').dataset.tracked === '4', null, { timeout: 20000 });
  log('drafts restored after a reload: panorama, pose, traffic and sprites params');

  // Each page says what input it needs, with the file `vsynth demo` writes for it.
  for (const [id, file] of [['traffic', 'road.y4m'], ['sprites', 'puppet.y4m'], ['pose', 'photo1.png'], ['panorama', 'pan.y4m']]) {
    const text = await page.locator(`#page-${id} p.needs`).textContent();
    assert.match(text, /vsynth demo/, `${id}: ${text}`);
    assert.ok(text.includes(`demo-out/`) && text.includes(file), `${id} names its demo input ${file}: ${text}`);
  }

  assert.deepEqual(pageErrors.map(String), [], 'no uncaught page errors');
  log('kindform e2e passed');
} catch (e) {
  failed = true;
  console.error(e);
  await page.screenshot({ path: path.join(SHOTS, 'kindform-failure.png') }).catch(() => {});
} finally {
  await browser.close();
}
process.exit(failed ? 1 : 0);
