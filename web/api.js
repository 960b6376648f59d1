// The vsynth REST client used by the studio: Bearer key from session storage,
// RFC 9457 problem+json errors, resumable tus uploads (de-duplicated by
// sha256), SSE job events read with fetch streaming (EventSource cannot send
// an Authorization header): one tenant-wide stream for all jobs, drafts;
// media by signed URL (played and downloaded by the browser, never buffered
// whole in the tab).

const KEY = 'vsynth.apiKey';
// Signed media URLs by path (cleared when the key changes).
const signedCache = new Map();

export function getKey() {
  return sessionStorage.getItem(KEY) || '';
}

export function setKey(key) {
  signedCache.clear();
  if (key) sessionStorage.setItem(KEY, key);
  else sessionStorage.removeItem(KEY);
}

/** An API error carrying the problem document (`title`, `detail`, `field`, `status`, `type`). */
export class ApiError extends Error {
  constructor(problem) {
    super(problem.detail || problem.title || 'request failed');
    this.problem = problem;
    this.status = problem.status || 0;
    this.title = problem.title || 'Error';
    this.detail = problem.detail || '';
    this.field = problem.field || null;
    this.type = problem.type || '';
  }
  /** The human text shown next to a control. */
  get text() {
    const t = this.title && this.detail && this.title !== this.detail ? `${this.title}: ${this.detail}` : (this.detail || this.title);
    return this.field ? `${t} (field ${this.field})` : t;
  }
}

/** Problem document of a failed response (or a synthesised one for non-problem bodies). */
export async function problemOf(resp) {
  let body = null;
  try {
    const text = await resp.text();
    body = text ? JSON.parse(text) : null;
  } catch {
    body = null;
  }
  if (body && typeof body === 'object' && (body.title || body.detail)) {
    return new ApiError({ status: resp.status, ...body });
  }
  return new ApiError({ status: resp.status, title: `HTTP ${resp.status}`, detail: resp.statusText || 'request failed' });
}

/** A failed job as an ApiError (its `error` is a problem without a title). */
export function jobError(job) {
  const e = job.error || {};
  const kind = (e.type || '').split('/').pop() || job.status;
  return new ApiError({
    title: `Job ${job.status}`,
    detail: e.detail || `the ${job.kind} job ${job.status}`,
    field: e.field,
    type: e.type || kind,
  });
}

function authHeaders(extra = {}) {
  const h = { ...extra };
  const k = getKey();
  if (k) h.Authorization = `Bearer ${k}`;
  return h;
}

/** fetch with the key; throws ApiError on 4xx/5xx; returns the Response. */
export async function request(path, { method = 'GET', json, body, headers = {}, signal, keepalive } = {}) {
  const h = authHeaders(headers);
  let b = body;
  if (json !== undefined) {
    h['Content-Type'] = 'application/json';
    b = JSON.stringify(json);
  }
  let resp;
  try {
    resp = await fetch(path, { method, headers: h, body: b, signal, keepalive });
  } catch (e) {
    if (e.name === 'AbortError') throw e;
    throw new ApiError({ title: 'Network error', detail: `could not reach the server (${e.message})` });
  }
  if (!resp.ok && resp.status !== 304) throw await problemOf(resp);
  return resp;
}

export async function getJSON(path, opts) {
  return (await request(path, opts)).json();
}

export async function postJSON(path, json, opts = {}) {
  return (await request(path, { ...opts, method: 'POST', json })).json();
}

/** Submit a job; returns the job resource (202 queued). */
export async function submitJob(body, { idempotencyKey } = {}) {
  const headers = {};
  if (idempotencyKey) headers['Idempotency-Key'] = idempotencyKey;
  return postJSON('/v1/jobs', body, { headers });
}

/**
 * A signed URL of a media path (`POST /v1/signed-urls`): `<video src>`,
 * `<img src>` and download links cannot send the Authorization header, so
 * they get a short-lived URL for that one path instead of the bytes fetched
 * into a blob: URL. `query` (e.g. `format=mp4`) is appended; a URL is reused
 * until 5 minutes before it expires.
 */
export async function signedURL(path, { query = '' } = {}) {
  const [bare, q0] = path.split('?');
  const extra = [q0, query].filter(Boolean).join('&');
  let hit = signedCache.get(bare);
  if (!hit || hit.expires_at * 1000 - Date.now() < 300000) {
    hit = await postJSON('/v1/signed-urls', { path: bare });
    signedCache.set(bare, hit);
  }
  return extra ? `${hit.url}&${extra}` : hit.url;
}

/** An image (ImageBitmap) from an authenticated URL. */
export async function fetchImage(path, { signal } = {}) {
  const resp = await request(path, { signal });
  return createImageBitmap(await resp.blob());
}

const TYPES = {
  mp4: 'video/mp4', m4v: 'video/mp4', mov: 'video/quicktime', mkv: 'video/x-matroska', webm: 'video/webm',
  avi: 'video/x-msvideo', y4m: 'video/x-yuv4mpeg', zip: 'application/zip', tar: 'application/x-tar',
  png: 'image/png', jpg: 'image/jpeg', jpeg: 'image/jpeg', json: 'application/json',
  bvh: 'text/plain', amc: 'text/plain', asf: 'text/plain', txt: 'text/plain', csv: 'text/csv', xml: 'application/xml',
};

/** The Content-Type the API wants for a file (by extension first; browsers guess poorly). */
export function contentTypeOf(file) {
  const ext = (file.name || '').split('.').pop().toLowerCase();
  return TYPES[ext] || file.type || 'application/octet-stream';
}

/**
 * Upload a File/Blob as a new asset with XMLHttpRequest (for upload progress).
 * onProgress(fraction). Resolves to the asset; rejects with ApiError.
 */
export function uploadAsset(file, { onProgress, filename, contentType } = {}) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    const name = filename || file.name || 'upload';
    // reuse=true: the same bytes uploaded again come back as the existing asset (200).
    xhr.open('POST', `/v1/assets?reuse=true&filename=${encodeURIComponent(name)}`);
    const k = getKey();
    if (k) xhr.setRequestHeader('Authorization', `Bearer ${k}`);
    xhr.setRequestHeader('Content-Type', contentType || contentTypeOf(file));
    xhr.upload.onprogress = (e) => {
      if (e.lengthComputable && onProgress) onProgress(e.loaded / e.total);
    };
    xhr.onload = () => {
      let body = null;
      try {
        body = JSON.parse(xhr.responseText);
      } catch {
        body = null;
      }
      if ((xhr.status === 201 || xhr.status === 200) && body) {
        if (onProgress) onProgress(1);
        // `reused`: the server already had these bytes as this asset.
        resolve(xhr.status === 200 ? { ...body, reused: true } : body);
      } else if (body && (body.title || body.detail)) {
        reject(new ApiError({ status: xhr.status, ...body }));
      } else {
        reject(new ApiError({ status: xhr.status, title: `HTTP ${xhr.status}`, detail: 'the upload failed' }));
      }
    };
    xhr.onerror = () => reject(new ApiError({ title: 'Network error', detail: 'the upload was interrupted' }));
    xhr.send(file);
  });
}

const TUS = { 'Tus-Resumable': '1.0.0' };
/** Bytes per tus PATCH: a dropped connection costs at most one chunk. */
export const TUS_CHUNK = 2 << 20;
const b64 = (t) => btoa(String.fromCharCode(...new TextEncoder().encode(t)));
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/**
 * Upload a File/Blob as an asset through tus (`/v1/uploads`), in chunks of
 * TUS_CHUNK bytes. A dropped connection is retried from the server's offset
 * (HEAD) `retries` times; after that the upload URL stays in localStorage
 * (keyed by name, size, date and type), so choosing the same file again —
 * after a reload too — resumes where the server stopped. With `reuse` the
 * server returns the tenant's existing asset with the same bytes.
 * onProgress(fraction, {offset, resumedFrom}). Resolves to the asset (with
 * `reused: true` when it already existed).
 */
export async function tusUpload(file, { onProgress, filename, contentType, retries = 3, retryDelay = 500 } = {}) {
  const name = filename || file.name || 'upload';
  const type = contentType || contentTypeOf(file);
  const slot = `vsynth.tus:${name}:${file.size}:${file.lastModified || 0}:${type}`;
  const offsetOf = (r) => Number(r.headers.get('Upload-Offset'));
  let url = localStorage.getItem(slot);
  let offset = 0;
  let assetId = null;
  let duplicate = null;
  if (url) {
    try {
      const r = await request(url, { method: 'HEAD', headers: TUS });
      offset = offsetOf(r);
      assetId = r.headers.get('Vsynth-Asset-Id');
    } catch {
      url = null;
    }
  }
  const resumedFrom = offset;
  if (!url) {
    const meta = `filename ${b64(name)},filetype ${b64(type)},reuse ${b64('true')}`;
    const r = await request('/v1/uploads', { method: 'POST', headers: { ...TUS, 'Upload-Length': String(file.size), 'Upload-Metadata': meta } });
    url = r.headers.get('Location');
    localStorage.setItem(slot, url);
  }
  const report = () => onProgress && onProgress(file.size ? offset / file.size : 1, { offset, resumedFrom });
  report();
  let failures = 0;
  while (!assetId && offset < file.size) {
    const end = Math.min(file.size, offset + TUS_CHUNK);
    try {
      const r = await request(url, {
        method: 'PATCH',
        headers: { ...TUS, 'Upload-Offset': String(offset), 'Content-Type': 'application/offset+octet-stream' },
        body: file.slice(offset, end),
      });
      offset = offsetOf(r);
      assetId = r.headers.get('Vsynth-Asset-Id');
      duplicate = r.headers.get('Vsynth-Duplicate-Of');
      failures = 0;
      report();
    } catch (e) {
      // A refusal (bad media, quota, gone) is final; a network error or a 5xx is retried.
      const final = e instanceof ApiError && e.status >= 400 && e.status < 500 && e.status !== 409 && e.status !== 429;
      if (final) {
        if (e.status === 404 || e.status === 415 || e.status === 422) localStorage.removeItem(slot);
        throw e;
      }
      if (++failures > retries) {
        throw new ApiError({
          title: 'Upload interrupted',
          detail: `${offset} of ${file.size} bytes are on the server; choose the same file again to resume (${e.detail || e.message})`,
        });
      }
      await sleep(retryDelay * 2 ** (failures - 1));
      try {
        offset = offsetOf(await request(url, { method: 'HEAD', headers: TUS }));
      } catch {
        /* keep the last known offset; the next PATCH answers 409 if it is wrong */
      }
    }
  }
  localStorage.removeItem(slot);
  if (!assetId) throw new ApiError({ title: 'Upload failed', detail: 'the server did not name the new asset' });
  const asset = await getJSON(`/v1/assets/${assetId}`);
  return duplicate ? { ...asset, reused: true } : asset;
}

const TERMINAL = ['succeeded', 'failed', 'canceled'];
export const isTerminal = (job) => TERMINAL.includes(job.status);

/** Parse a text/event-stream body, calling onEvent({event, data, id}) per event. */
async function readSSE(resp, onEvent, signal) {
  const reader = resp.body.getReader();
  const dec = new TextDecoder();
  let buf = '';
  for (;;) {
    if (signal && signal.aborted) {
      reader.cancel().catch(() => {});
      return;
    }
    const { value, done } = await reader.read();
    if (done) break;
    buf += dec.decode(value, { stream: true });
    let cut;
    while ((cut = buf.search(/\r?\n\r?\n/)) >= 0) {
      const raw = buf.slice(0, cut);
      buf = buf.slice(cut).replace(/^\r?\n\r?\n/, '');
      const ev = { event: 'message', data: '', id: null };
      const data = [];
      for (const line of raw.split(/\r?\n/)) {
        if (!line || line.startsWith(':')) continue;
        const i = line.indexOf(':');
        const f = i < 0 ? line : line.slice(0, i);
        const v = i < 0 ? '' : line.slice(i + 1).replace(/^ /, '');
        if (f === 'event') ev.event = v;
        else if (f === 'data') data.push(v);
        else if (f === 'id') ev.id = v;
      }
      ev.data = data.join('\n');
      if (data.length) onEvent(ev);
    }
  }
}

/**
 * Follow a job until it is terminal: SSE (`/v1/jobs/{id}/events`) via fetch,
 * falling back to long polls (`?wait=30`) if the stream breaks.
 * onUpdate(job) on every change. Resolves to the final job.
 */
export async function watchJob(id, onUpdate, { signal } = {}) {
  let last = null;
  const see = (job) => {
    last = job;
    if (onUpdate) onUpdate(job);
  };
  // Stop reading as soon as the job is terminal (the caller's button is free at once).
  const stop = new AbortController();
  const both = signal ? AbortSignal.any([signal, stop.signal]) : stop.signal;
  try {
    const resp = await request(`/v1/jobs/${id}/events`, { headers: { Accept: 'text/event-stream' }, signal: both });
    await readSSE(resp, (ev) => {
      if (ev.event !== 'job') return;
      try {
        see(JSON.parse(ev.data));
      } catch {
        /* ignore a malformed event */
      }
      if (last && isTerminal(last)) stop.abort();
    }, both);
  } catch (e) {
    if (last && isTerminal(last)) return last;
    if (e.name === 'AbortError') throw e;
    if (e instanceof ApiError && e.status === 404) throw e;
  }
  while (!last || !isTerminal(last)) {
    if (signal && signal.aborted) throw new DOMException('aborted', 'AbortError');
    const job = await getJSON(`/v1/jobs/${id}?wait=30`, { signal });
    see(job);
  }
  return last;
}

/**
 * Follow every job of the tenant over one SSE connection (`/v1/events`),
 * reconnecting after a dropped stream. onJob(job) per event; onOpen() after
 * each (re)connect. Returns a function that stops it.
 */
export function watchTenant(onJob, { onOpen } = {}) {
  const ctl = new AbortController();
  (async () => {
    let delay = 500;
    while (!ctl.signal.aborted) {
      try {
        const resp = await request('/v1/events', { headers: { Accept: 'text/event-stream' }, signal: ctl.signal });
        delay = 500;
        if (onOpen) onOpen();
        await readSSE(resp, (ev) => {
          if (ev.event !== 'job') return;
          try {
            onJob(JSON.parse(ev.data));
          } catch {
            /* ignore a malformed event */
          }
        }, ctl.signal);
      } catch (e) {
        if (e.name === 'AbortError' || ctl.signal.aborted) return;
        if (e instanceof ApiError && e.status === 401) return;
      }
      await new Promise((r) => setTimeout(r, delay));
      delay = Math.min(10000, delay * 2);
    }
  })();
  return () => ctl.abort();
}

/** Save a draft (any JSON) under `key` for this tenant. */
export async function putDraft(key, doc, { keepalive = false } = {}) {
  return (await request(`/v1/drafts/${encodeURIComponent(key)}`, { method: 'PUT', json: doc, keepalive })).json();
}

/** A saved draft, or null when there is none. */
export async function getDraft(key) {
  try {
    return await getJSON(`/v1/drafts/${encodeURIComponent(key)}`);
  } catch (e) {
    if (e instanceof ApiError && e.status === 404) return null;
    throw e;
  }
}

export async function deleteDraft(key) {
  try {
    await request(`/v1/drafts/${encodeURIComponent(key)}`, { method: 'DELETE' });
  } catch (e) {
    if (!(e instanceof ApiError && e.status === 404)) throw e;
  }
}

/** The URL of output `name` of a job resource (or null). */
export function outputOf(job, name) {
  return (job.outputs || []).find((o) => o.name === name) || null;
}
