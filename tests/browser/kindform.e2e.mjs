// Job forms rendered from GET /v1/kinds (web/kindform.js) in headless
// Chromium, against a real `vsynth serve` (started by tests/studio.rs):
// every kind's params schema renders a form whose untouched value is `{}`
// (the server's defaults); a changed param is validated against the schema's
// bounds in the page; the panorama page's register form, rendered from the
// schema, sends exactly the changed params and the server stores them; the
// pose page's settings form comes from the schema as well.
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
  await pano.locator('.kindform-host[data-kind="panorama.register"][data-ready="true"]').waitFor({ timeout: 10000 });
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
  await card.locator('.error:not(:empty)').first().waitFor({ timeout: 10000 });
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
  await page.screenshot({ path: path.join(SHOTS, 'kindform-panorama.png') });
  log(`submitted ${job.id} with ${JSON.stringify(job.params)}`);

  // The pose page's settings come from the schema too, less what it draws itself.
  await page.getByRole('link', { name: 'Pose' }).click();
  await page.locator('#page-pose summary', { hasText: 'Synthesis settings' }).click();
  const pose = page.locator('#page-pose .kindform-host[data-kind="pose.synthesize"][data-ready="true"]');
  await pose.waitFor({ timeout: 10000 });
  const fusion = await pose.locator('[data-param="fusion"] option').allTextContents();
  assert.deepEqual(fusion, ['default', 'mrf', 'average'], 'the fusion enum is a select');
  for (const own of ['skeletons', 'target', 'chroma', 'topology']) {
    assert.equal(await pose.locator(`[data-param="${own}"]`).count(), 0, `${own} is the page's own control`);
  }
  log('pose settings from the schema');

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
