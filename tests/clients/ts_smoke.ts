// Smoke test of the TypeScript client generated from openapi/openapi.json
// (openapi-typescript types + openapi-fetch), against a live server. Run by
// tests/clients.rs after `node generate.mjs` and `tsc --noEmit` (which
// type-checks this file against the generated types):
//
//   VSYNTH_URL=http://127.0.0.1:PORT VSYNTH_KEY=vsk_... VSYNTH_CLIP=clip.y4m \
//   npx tsx ts_smoke.ts
//
// Only the generated client talks to the server: upload an asset, submit a
// `background.median` job, wait for it, fetch its output, and read a problem
// (a 422 naming its `field`). Prints one `ok ...` line per step; any surprise
// throws (exit status 1).
import fs from "node:fs";
import path from "node:path";
import createClient from "openapi-fetch";
import type { components, paths } from "./generated/vsynth.d.ts";

type Job = components["schemas"]["Job"];
type CreateJob = components["schemas"]["CreateJob"];
type Problem = components["schemas"]["Problem"];

function check(ok: boolean, what: string, detail?: unknown): asserts ok {
  if (!ok) throw new Error(`${what}: ${JSON.stringify(detail)}`);
}

const env = (name: string): string => {
  const v = process.env[name];
  check(v !== undefined, `${name} is not set`);
  return v;
};

const client = createClient<paths>({
  baseUrl: env("VSYNTH_URL"),
  headers: { authorization: `Bearer ${env("VSYNTH_KEY")}` },
});
const clip = env("VSYNTH_CLIP");

// Upload: the body is the file's bytes (`format: binary`, typed Blob).
const bytes = fs.readFileSync(clip);
const upload = await client.POST("/v1/assets", {
  params: { query: { filename: path.basename(clip) } },
  body: new Blob([bytes]),
  bodySerializer: (b) => b,
  headers: { "content-type": "application/octet-stream" },
});
check(upload.response.status === 201 && upload.data !== undefined, "upload", upload.error);
const asset = upload.data;
check(asset.bytes === bytes.length, "uploaded size", asset);
console.log(`ok upload ${asset.id} ${asset.bytes} bytes`);

const kinds = await client.GET("/v1/kinds");
check(kinds.data !== undefined, "kinds", kinds.error);
const median = kinds.data.kinds.find((k) => k.name === "background.median");
check(median?.outputs.join() === "background", "background.median kind", median);
console.log(`ok kinds ${kinds.data.kinds.length}`);

const body: CreateJob = {
  kind: "background.median",
  inputs: { video: asset.id },
  params: { step: 2 },
};
const submitted = await client.POST("/v1/jobs", { body });
check(submitted.data !== undefined, "submit", submitted.error);
let job: Job = submitted.data;
check((job.params as { step?: number }).step === 2, "stored params", job.params);
console.log(`ok submit ${job.id} ${job.status}`);

const deadline = Date.now() + 120_000;
while (!["succeeded", "failed", "canceled"].includes(job.status)) {
  check(Date.now() < deadline, "job did not finish", job);
  const r = await client.GET("/v1/jobs/{id}", {
    params: { path: { id: job.id }, query: { wait: 5 } },
  });
  check(r.data !== undefined, "get job", r.error);
  job = r.data;
}
check(job.status === "succeeded", "job status", job);
console.log(`ok wait ${job.status}`);

const out = job.outputs.find((o) => o.name === "background");
check(out !== undefined, "background output", job.outputs);
const fetched = await client.GET("/v1/jobs/{id}/outputs/{name}", {
  params: { path: { id: job.id, name: "background" } },
  parseAs: "arrayBuffer",
});
check(fetched.response.status === 200 && fetched.data !== undefined, "output", fetched.error);
const png = new Uint8Array(fetched.data);
check(png.length === out.bytes, "output size", { got: png.length, want: out.bytes });
check(png[0] === 0x89 && png[1] === 0x50 && png[2] === 0x4e && png[3] === 0x47, "PNG magic");
console.log(`ok output background ${png.length} bytes ${out.media_type}`);

const bad = await client.POST("/v1/jobs", {
  body: { kind: "background.median", inputs: { video: asset.id }, params: { step: 0 } },
});
check(bad.response.status === 422 && bad.error !== undefined, "bad params", bad.data);
const problem: Problem = bad.error;
check(problem.field === "params.step", "problem field", problem);
check(problem.type.endsWith("/validation"), "problem type", problem);
console.log(`ok problem 422 ${problem.field}`);
