// Job-params forms rendered from a kind's JSON Schema (served by GET
// /v1/kinds, generated from the structs the server deserialises), so the
// studio never hard-codes a kind's parameters, defaults or bounds.
//
// number/integer → number input with min/max/default; boolean → checkbox
// (a default/true/false select when the value may be null); enum → select;
// string → text; nested objects → a collapsed <details> of their own fields;
// arrays and anything else → JSON text. `value()` returns the params object:
// only the values that differ from the schema's defaults (and the required
// ones), so a job carries what the user chose and the server fills in the rest.
// `set(params)` puts a params object (a saved draft) back into the controls.
// A page that supplies some params itself (drawn annotations, clicked joints,
// a scenario timeline) omits them by path (`options.corrections`) and merges
// its own values in with `withOwn`.

import * as api from './api.js';
import { el, nextId } from './ui.js';

let kindsPromise = null;

/** Every kind of GET /v1/kinds (fetched once per page; retried after a failure). */
export function kinds() {
  if (!kindsPromise) {
    kindsPromise = api.getJSON('/v1/kinds').then((r) => r.kinds, (e) => {
      kindsPromise = null;
      throw e;
    });
  }
  return kindsPromise;
}

/** The params JSON Schema of `kind`. */
export async function kindSchema(kind) {
  const k = (await kinds()).find((x) => x.name === kind);
  if (!k) throw new Error(`the server has no job kind ${kind}`);
  return k.params;
}

/** `schema` with nullable unions and single-variant `oneOf` wrappers resolved: {schema, nullable}. */
function normalize(schema) {
  let s = schema || {};
  let nullable = false;
  if (Array.isArray(s.oneOf)) {
    const variants = s.oneOf.filter((v) => v.type !== 'null');
    nullable = variants.length < s.oneOf.length;
    const consts = variants.filter((v) => v.type === 'string' && Array.isArray(v.enum) && v.enum.length === 1);
    if (variants.length && consts.length === variants.length) {
      s = { ...s, type: 'string', enum: consts.map((v) => v.enum[0]) };
    } else if (variants.length === 1) {
      const { oneOf, ...outer } = s;
      s = { ...variants[0], ...outer, description: outer.description || variants[0].description };
    }
  }
  if (Array.isArray(s.type)) {
    const types = s.type.filter((t) => t !== 'null');
    nullable = nullable || types.length < s.type.length;
    s = { ...s, type: types.length === 1 ? types[0] : undefined };
  }
  if (s.enum && s.enum.includes(null)) {
    nullable = true;
    s = { ...s, enum: s.enum.filter((v) => v !== null) };
  }
  return { schema: s, nullable };
}

const same = (a, b) => JSON.stringify(a) === JSON.stringify(b);
const labelOf = (name) => name.replace(/_/g, ' ');

function hintOf(s) {
  const parts = [];
  if (s.description) parts.push(s.description.split('\n\n')[0].replace(/\n/g, ' '));
  const lo = s.minimum ?? s.exclusiveMinimum;
  const hi = s.maximum ?? s.exclusiveMaximum;
  // A bare `≥ 0` (an unsigned field) says nothing the input does not.
  if ((lo !== undefined && !(lo === 0 && s.exclusiveMinimum === undefined)) || hi !== undefined) {
    const l = lo === undefined ? '' : `${lo}${s.exclusiveMinimum !== undefined ? ' <' : ' ≤'} `;
    const h = hi === undefined ? '' : ` ${s.exclusiveMaximum !== undefined ? '<' : '≤'} ${hi}`;
    parts.push(`(${l}value${h})`);
  }
  return parts.join(' ');
}

/** One control for property `path` → {root, value(): [present, v]}. */
function control(path, raw, required, depth, opts) {
  const { schema: s, nullable } = normalize(raw);
  const name = path[path.length - 1];
  const key = path.join('.');
  const id = nextId('kf');
  const def = s.default;
  const optional = !required || nullable || def !== undefined;
  const hint = hintOf(s);
  const label = (opts.labels && opts.labels[key]) || labelOf(name);
  const wrap = (input, cls = 'field') => {
    input.id = id;
    input.dataset.param = key;
    const root = input.type === 'checkbox'
      ? el('div', { class: cls }, el('label', { for: id, class: 'check' }, input, label))
      : el('div', { class: cls }, el('label', { for: id }, label), input);
    if (hint) {
      const hid = nextId('h');
      input.setAttribute('aria-describedby', hid);
      root.append(el('small', { id: hid, class: 'hint' }, hint));
    }
    return root;
  };
  const fieldErr = (msg) => new Error(`params.${key} ${msg}`);

  if (s.type === 'object' && s.properties && depth < 4) {
    const sub = form(s.properties, s.required || [], path, depth + 1, opts);
    if (!sub.count) return null; // every field is the page's own
    const details = el('details', { class: 'kindform-object', dataset: { param: key }, open: (opts.open || []).includes(key) },
      el('summary', {}, label), hint ? el('small', { class: 'hint' }, hint) : null, sub.root);
    return {
      root: details,
      value: () => {
        const v = sub.value();
        return [Object.keys(v).length > 0 || (required && !nullable && def === undefined), v];
      },
      set: (v) => {
        sub.set(v && typeof v === 'object' ? v : {});
        if (v && typeof v === 'object' && Object.keys(v).length) details.open = true;
      },
    };
  }
  if (s.type === 'boolean' && !nullable) {
    const input = el('input', { type: 'checkbox', checked: def === true });
    const root = wrap(input);
    return {
      root,
      value: () => [!optional || input.checked !== (def === true), input.checked],
      set: (v) => {
        input.checked = typeof v === 'boolean' ? v : def === true;
      },
    };
  }
  if (s.type === 'boolean' || (Array.isArray(s.enum) && s.enum.length)) {
    const choices = s.type === 'boolean' ? [true, false] : s.enum;
    const select = el('select', {},
      optional ? el('option', { value: '' }, def === undefined || def === null ? 'default' : `default (${def})`) : null,
      ...choices.map((c) => el('option', { value: JSON.stringify(c) }, String(c))));
    if (!optional && choices.length) select.value = JSON.stringify(choices[0]);
    return {
      root: wrap(select),
      value: () => {
        if (select.value === '') return [false, undefined];
        const v = JSON.parse(select.value);
        return [!optional || !same(v, def), v];
      },
      set: (v) => {
        const want = v === undefined || v === null ? '' : JSON.stringify(v);
        if ([...select.options].some((o) => o.value === want)) select.value = want;
        else if (optional) select.value = '';
      },
    };
  }
  if (s.type === 'integer' || s.type === 'number') {
    const integer = s.type === 'integer';
    const input = el('input', {
      type: 'number', inputmode: integer ? 'numeric' : 'decimal', step: integer ? '1' : 'any',
      min: s.minimum ?? s.exclusiveMinimum, max: s.maximum ?? s.exclusiveMaximum,
      value: typeof def === 'number' ? String(def) : '',
      placeholder: def === null || def === undefined ? (optional ? 'default' : 'required') : undefined,
    });
    return {
      root: wrap(input),
      value: () => {
        if (input.value.trim() === '') {
          if (!optional) throw fieldErr('is required');
          return [false, undefined];
        }
        const v = Number(input.value);
        if (!Number.isFinite(v)) throw fieldErr('must be a number');
        if (integer && !Number.isInteger(v)) throw fieldErr('must be an integer');
        if (s.minimum !== undefined && v < s.minimum) throw fieldErr(`must be ≥ ${s.minimum}`);
        if (s.maximum !== undefined && v > s.maximum) throw fieldErr(`must be ≤ ${s.maximum}`);
        if (s.exclusiveMinimum !== undefined && v <= s.exclusiveMinimum) throw fieldErr(`must be > ${s.exclusiveMinimum}`);
        if (s.exclusiveMaximum !== undefined && v >= s.exclusiveMaximum) throw fieldErr(`must be < ${s.exclusiveMaximum}`);
        return [!optional || v !== def, v];
      },
      set: (v) => {
        input.value = typeof v === 'number' ? String(v) : typeof def === 'number' ? String(def) : '';
      },
    };
  }
  if (s.type === 'string') {
    const input = el('input', { type: 'text', value: typeof def === 'string' ? def : '', placeholder: optional ? 'default' : 'required' });
    return {
      root: wrap(input),
      value: () => {
        if (input.value === '') {
          if (!optional) throw fieldErr('is required');
          return [false, undefined];
        }
        return [!optional || input.value !== def, input.value];
      },
      set: (v) => {
        input.value = typeof v === 'string' ? v : typeof def === 'string' ? def : '';
      },
    };
  }
  // Arrays, unions and free-form objects: JSON text.
  const text = el('textarea', { rows: 2, spellcheck: false, class: 'json', placeholder: optional ? 'default (JSON)' : 'JSON' });
  text.value = def === undefined || def === null ? '' : JSON.stringify(def);
  return {
    root: wrap(text),
    value: () => {
      if (text.value.trim() === '') {
        if (!optional) throw fieldErr('is required');
        return [false, undefined];
      }
      let v;
      try {
        v = JSON.parse(text.value);
      } catch (e) {
        throw fieldErr(`is not valid JSON (${e.message})`);
      }
      return [!optional || !same(v, def), v];
    },
    set: (v) => {
      const x = v === undefined ? def : v;
      text.value = x === undefined || x === null ? '' : JSON.stringify(x);
    },
  };
}

function form(properties, required, path, depth, opts) {
  const omit = opts.omit || [];
  const controls = Object.entries(properties || {})
    .filter(([name]) => !omit.includes([...path, name].join('.')))
    .map(([name, s]) => [name, control([...path, name], s, required.includes(name), depth, opts)])
    .filter(([, c]) => c);
  const plain = controls.filter(([, c]) => c.root.tagName !== 'DETAILS');
  const nested = controls.filter(([, c]) => c.root.tagName === 'DETAILS');
  const root = el('div', { class: 'kindform' },
    plain.length ? el('div', { class: 'row' }, ...plain.map(([, c]) => c.root)) : null,
    ...nested.map(([, c]) => c.root));
  return {
    root,
    count: controls.length,
    value: () => {
      const out = {};
      for (const [name, c] of controls) {
        const [present, v] = c.value();
        if (present) out[name] = v;
      }
      return out;
    },
    /** Put `v` (a params object) into the controls; absent fields go back to their defaults. */
    set: (v) => {
      for (const [name, c] of controls) c.set(v ? v[name] : undefined);
    },
  };
}

const isObject = (v) => v !== null && typeof v === 'object' && !Array.isArray(v);

/**
 * `formValue` (a form's params) with the page's own values `own` merged in,
 * nested objects merged field by field: `withOwn({options: {lk: …}}, {initial,
 * options: {corrections}})`. The page's values win.
 */
export function withOwn(formValue, own) {
  const out = { ...formValue };
  for (const [k, v] of Object.entries(own || {})) {
    if (v === undefined) continue;
    out[k] = isObject(v) && isObject(out[k]) ? withOwn(out[k], v) : v;
  }
  return out;
}

/**
 * A form for the params `schema` (a kind's JSON Schema from /v1/kinds).
 * Options: `omit`, the params the page supplies itself (drawn annotations,
 * clicked joints, a keyframe timeline), as paths (`vehicles`,
 * `options.corrections`); `open`, nested objects shown expanded
 * (`options`); `labels`, a label per path instead of the field name.
 * Returns {root, value(), set(params)}; `value()` throws an Error naming the
 * `params.<field>` that is out of bounds.
 */
export function paramsForm(schema, { omit = [], open = [], labels = {} } = {}) {
  const required = (schema.required || []).filter((n) => !omit.includes(n));
  return form(schema.properties || {}, required, [], 0, { omit, open, labels });
}

/**
 * [`paramsForm`] for job kind `kind`, filled in when /v1/kinds answers.
 * Returns {root, ready (a promise), value(), set(params)}; `value()` before
 * the schema arrived throws; `set()` before it is applied when it arrives.
 * `onChange()` runs when the user edits a control (e.g. to save a draft).
 */
export function kindForm(kind, opts = {}) {
  const root = el('div', { class: 'kindform-host', dataset: { kind } }, el('small', { class: 'hint' }, `loading the ${kind} parameters…`));
  let inner = null;
  let wanted = null;
  if (opts.onChange) {
    root.addEventListener('input', () => opts.onChange());
    root.addEventListener('change', () => opts.onChange());
  }
  const ready = kindSchema(kind).then((schema) => {
    inner = paramsForm(schema, opts);
    if (wanted) inner.set(wanted);
    root.replaceChildren(inner.root);
    root.dataset.ready = 'true';
  }, (e) => {
    root.replaceChildren(el('p', { class: 'error', role: 'alert' }, `could not load the ${kind} parameters: ${e.message}`));
  });
  return {
    root,
    ready,
    value: () => {
      if (!inner) throw new Error(`the ${kind} parameters are not loaded yet`);
      return inner.value();
    },
    /** The params to show (a restored draft); unknown fields are ignored. */
    set: (params) => {
      wanted = params || {};
      if (inner) inner.set(wanted);
    },
    /** The form's params, or `{}` when they are not loaded or invalid (for drafts). */
    draft: () => {
      try {
        return inner ? inner.value() : wanted || {};
      } catch {
        return wanted || {};
      }
    },
  };
}
