//! `/v1/kinds`: every job kind with its inputs, output names and the JSON
//! Schema of its params, generated from the structs the kind deserialises.
//! The same schemas type `CreateJob` in the OpenAPI document (a `oneOf`
//! discriminated by `kind`, see [`typed_create_job`]).
//!
//! A params field that is itself a params struct carries `#[schema(default)]`
//! (no value), which keeps the container's `serde(default)` from putting the
//! whole nested object in a `default` on the `$ref`: client generators
//! (openapi-python-client) cannot model an object default and drop the
//! schema, and the nested schema documents each of its fields' defaults.

use std::collections::BTreeMap;

use axum::extract::State;
use axum::Json;
use serde::Serialize;
use serde_json::{json, Value};
use utoipa::openapi::schema::{
    AdditionalProperties, Discriminator, ObjectBuilder, OneOfBuilder, Schema, Type,
};
use utoipa::openapi::{OpenApi, Ref, RefOr};
use utoipa::ToSchema;
use utoipa_axum::{router::OpenApiRouter, routes};

use crate::error::ApiResult;
use crate::extract::Tenant;
use crate::jobs::{InputKind, JobKind, Registry};
use crate::state::AppState;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(list_kinds))
}

/// One named input of a kind.
#[derive(Debug, Serialize, ToSchema)]
pub struct KindInput {
    pub name: String,
    /// `video` (a video, image sequence or image asset), `document` (a JSON
    /// or text asset) or `job_output` (the id of an earlier job).
    pub kind: String,
    pub required: bool,
    /// For `job_output`: the kind of the job whose output is read.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub job_kind: Option<String>,
    /// For `job_output`: the output of that job that is read.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub output: Option<String>,
}

/// A job kind.
#[derive(Debug, Serialize, ToSchema)]
pub struct KindInfo {
    /// The `kind` of a `CreateJob`, e.g. `background.median`.
    pub name: String,
    pub summary: String,
    pub inputs: Vec<KindInput>,
    /// Outputs a successful job stores (some only with certain params).
    pub outputs: Vec<String>,
    /// JSON Schema (2020-12, self-contained) of the kind's `params`.
    #[schema(value_type = Object)]
    pub params: Value,
}

/// The kinds this server runs.
#[derive(Debug, Serialize, ToSchema)]
pub struct KindList {
    pub kinds: Vec<KindInfo>,
}

/// Every job kind with its inputs, outputs and params schema.
#[utoipa::path(get, path = "/v1/kinds", tag = "jobs",
    responses((status = 200, body = KindList)),
    security(("bearer" = [])))]
async fn list_kinds(State(state): State<AppState>, _tenant: Tenant) -> ApiResult<Json<KindList>> {
    Ok(Json(kind_list(&state.kinds)))
}

/// What `GET /v1/kinds` serves.
pub fn kind_list(registry: &Registry) -> KindList {
    let kinds = registry
        .names()
        .into_iter()
        .filter_map(|n| registry.get(n))
        .map(|k| KindInfo {
            name: k.name().to_string(),
            summary: k.summary().to_string(),
            inputs: inputs(k.as_ref()),
            outputs: k.outputs().iter().map(|o| o.to_string()).collect(),
            params: params_json_schema(k.as_ref()),
        })
        .collect();
    KindList { kinds }
}

fn inputs(kind: &dyn JobKind) -> Vec<KindInput> {
    kind.inputs()
        .iter()
        .map(|i| {
            let (k, job_kind, output) = match i.kind {
                InputKind::Video => ("video", None, None),
                InputKind::Document => ("document", None, None),
                InputKind::JobOutput { kind, output } => (
                    "job_output",
                    Some(kind.to_string()),
                    Some(output.to_string()),
                ),
            };
            KindInput {
                name: i.name.to_string(),
                kind: k.to_string(),
                required: i.required,
                job_kind,
                output,
            }
        })
        .collect()
}

/// The named schemas a kind's params refer to, as JSON.
fn named_schemas(kind: &dyn JobKind) -> BTreeMap<String, Value> {
    let mut out = Vec::new();
    kind.params_schemas(&mut out);
    out.into_iter()
        .map(|(n, s)| (n, serde_json::to_value(s).unwrap_or(Value::Null)))
        .collect()
}

/// Replace every `#/components/schemas/X` reference by the schema of `X`.
fn inline(v: &mut Value, named: &BTreeMap<String, Value>, depth: usize) {
    match v {
        Value::Object(map) => {
            let target = map
                .get("$ref")
                .and_then(|r| r.as_str())
                .and_then(|r| r.strip_prefix("#/components/schemas/"))
                .and_then(|n| named.get(n));
            if let (Some(t), true) = (target, depth < 16) {
                let mut t = t.clone();
                inline(&mut t, named, depth + 1);
                map.remove("$ref");
                if let Value::Object(t) = t {
                    for (k, x) in t {
                        map.entry(k).or_insert(x);
                    }
                }
            } else {
                for x in map.values_mut() {
                    inline(x, named, depth);
                }
            }
        }
        Value::Array(a) => {
            for x in a {
                inline(x, named, depth);
            }
        }
        _ => {}
    }
}

/// A kind's params as one self-contained JSON Schema.
pub fn params_json_schema(kind: &dyn JobKind) -> Value {
    let named = named_schemas(kind);
    let mut v = serde_json::to_value(kind.params_schema()).unwrap_or(Value::Null);
    inline(&mut v, &named, 0);
    if let Value::Object(m) = &mut v {
        m.insert(
            "$schema".into(),
            json!("https://json-schema.org/draft/2020-12/schema"),
        );
        m.insert("title".into(), json!(format!("{} params", kind.name())));
    }
    v
}

/// `CreateJob` as a `oneOf` discriminated by `kind`: per kind, its inputs
/// (asset or job ids by name) and its params schema (the named component
/// `Params.<kind>`, from the struct the kind deserialises). Also the job
/// status enum.
pub fn typed_create_job(spec: &mut OpenApi) {
    let registry = Registry::builtin();
    let Some(components) = spec.components.as_mut() else {
        return;
    };
    let schemas = &mut components.schemas;
    // The envelope properties every variant shares: all but kind, inputs, params.
    let common: Vec<(String, RefOr<Schema>)> = match schemas.get("CreateJob") {
        Some(RefOr::T(Schema::Object(o))) => o
            .properties
            .iter()
            .filter(|(k, _)| !["kind", "inputs", "params"].contains(&k.as_str()))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect(),
        _ => Vec::new(),
    };
    let closed = || Some(AdditionalProperties::<Schema>::FreeForm(false));
    let mut one_of = OneOfBuilder::new();
    let mut mapping = Vec::new();
    for name in registry.names() {
        let Some(kind) = registry.get(name) else {
            continue;
        };
        let mut nested = Vec::new();
        kind.params_schemas(&mut nested);
        for (n, s) in nested {
            schemas.entry(n).or_insert(s);
        }
        let params_name = format!("Params.{name}");
        schemas.insert(params_name.clone(), kind.params_schema());
        let mut input_obj = ObjectBuilder::new()
            .schema_type(Type::Object)
            .additional_properties(closed());
        let mut any_required = false;
        for i in inputs(kind.as_ref()) {
            let what = match (i.kind.as_str(), &i.job_kind, &i.output) {
                ("job_output", Some(k), Some(o)) => {
                    format!("Id of a succeeded `{k}` job (its `{o}` output is read).")
                }
                ("document", ..) => "Asset id of a JSON or text document.".to_string(),
                _ => "Asset id of a video, image sequence or image.".to_string(),
            };
            input_obj = input_obj.property(
                &i.name,
                ObjectBuilder::new()
                    .schema_type(Type::String)
                    .description(Some(what)),
            );
            if i.required {
                input_obj = input_obj.required(&i.name);
                any_required = true;
            }
        }
        let mut variant = ObjectBuilder::new()
            .schema_type(Type::Object)
            .title(Some(name))
            .description(Some(format!("Outputs: {}.", kind.outputs().join(", "))))
            .property(
                "kind",
                ObjectBuilder::new()
                    .schema_type(Type::String)
                    .enum_values(Some([name]))
                    .description(Some(kind.summary())),
            )
            .required("kind")
            .property("inputs", input_obj)
            .property("params", Ref::from_schema_name(&params_name))
            .additional_properties(closed());
        if any_required {
            variant = variant.required("inputs");
        }
        for (k, v) in &common {
            variant = variant.property(k, v.clone());
        }
        let variant_name = format!("CreateJob.{name}");
        schemas.insert(variant_name.clone(), variant.into());
        one_of = one_of.item(Ref::from_schema_name(&variant_name));
        mapping.push((
            name.to_string(),
            format!("#/components/schemas/{variant_name}"),
        ));
    }
    let create = one_of
        .description(Some(
            "A job submission: `kind` selects the variant, which fixes the `inputs` and the `params` schema (also served by `GET /v1/kinds`).",
        ))
        .discriminator(Some(Discriminator::with_mapping("kind", mapping)))
        .examples([json!({"kind": "background.median", "inputs": {"video": "<asset id>"}, "params": {"step": 2}})]);
    schemas.insert("CreateJob".into(), create.into());
    if let Some(RefOr::T(Schema::Object(job))) = schemas.get_mut("Job") {
        if let Some(RefOr::T(Schema::Object(status))) = job.properties.get_mut("status") {
            status.enum_values = Some(
                ["queued", "running", "succeeded", "failed", "canceled"]
                    .into_iter()
                    .map(Value::from)
                    .collect(),
            );
        }
    }
}
