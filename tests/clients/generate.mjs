// Generate the TypeScript types of the vsynth API from openapi/openapi.json
// (openapi-typescript), into generated/vsynth.d.ts (not committed):
//
//   node tests/clients/generate.mjs [openapi.json] [out.d.ts]
//
// The one option: `format: binary` strings (upload bodies, PNG frames) are
// typed `Blob`, as openapi-typescript's documentation recommends, so a client
// passes a file rather than a string.
import fs from "node:fs";
import path from "node:path";
import { fileURLToPath } from "node:url";
import openapiTS, { astToString } from "openapi-typescript";
import ts from "typescript";

const here = path.dirname(fileURLToPath(import.meta.url));
const input = path.resolve(process.argv[2] ?? path.join(here, "../../openapi/openapi.json"));
const output = path.resolve(process.argv[3] ?? path.join(here, "generated/vsynth.d.ts"));

const BLOB = ts.factory.createTypeReferenceNode(ts.factory.createIdentifier("Blob"));
const ast = await openapiTS(new URL(`file://${input}`), {
  transform(schemaObject) {
    if (schemaObject.format === "binary") return BLOB;
  },
});
fs.mkdirSync(path.dirname(output), { recursive: true });
fs.writeFileSync(output, astToString(ast));
console.log(`generated ${path.relative(process.cwd(), output)}`);
