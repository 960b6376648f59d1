//! The typed adapter every built-in kind goes through: its params are one
//! struct, parsed here (unknown fields rejected, `params.<path>` on a bad
//! value), checked by the kind against the probed inputs, normalised with
//! defaults filled in, and parsed again for the run. A kind only says what
//! its params are, how they are checked and what the run does.

use std::collections::BTreeMap;

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;

use crate::error::ApiError;
use crate::jobs::{InputFile, InputSpec, JobContext, JobFailure, JobKind};
use crate::json_path::parse_params;

/// A job kind with typed params; every `TypedKind` is a [`JobKind`].
pub trait TypedKind: Send + Sync + 'static {
    /// The params the kind deserialises (unknown fields denied, defaults
    /// documented); its JSON Schema is what `GET /v1/kinds` and the OpenAPI
    /// document show.
    type Params: DeserializeOwned + Serialize + utoipa::ToSchema;

    /// The kind's name, e.g. `background.median`.
    fn name(&self) -> &'static str;
    /// One line for the docs.
    fn summary(&self) -> &'static str;
    fn inputs(&self) -> &'static [InputSpec];
    /// Names of the outputs a successful run stores (some are conditional).
    fn outputs(&self) -> &'static [&'static str];
    /// Check parsed params (calling the crate's `validate`, the only check
    /// of its bounds) and the probed inputs. Errors name the field as
    /// `params.x` / `inputs.x`.
    fn check(
        &self,
        params: &Self::Params,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<(), ApiError>;
    /// Run the job with its checked params.
    fn execute(&self, params: Self::Params, ctx: &mut JobContext) -> Result<(), JobFailure>;
    /// See [`JobKind::memory_estimate`]; `None` = the default estimate.
    fn memory_estimate(&self, _inputs: &BTreeMap<String, InputFile>) -> Option<u64> {
        None
    }
}

impl<T: TypedKind> JobKind for T {
    fn name(&self) -> &'static str {
        TypedKind::name(self)
    }
    fn summary(&self) -> &'static str {
        TypedKind::summary(self)
    }
    fn inputs(&self) -> &'static [InputSpec] {
        TypedKind::inputs(self)
    }
    fn outputs(&self) -> &'static [&'static str] {
        TypedKind::outputs(self)
    }
    fn params_schema(&self) -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        <T::Params as utoipa::PartialSchema>::schema()
    }
    fn params_schemas(
        &self,
        out: &mut Vec<(
            String,
            utoipa::openapi::RefOr<utoipa::openapi::schema::Schema>,
        )>,
    ) {
        <T::Params as utoipa::ToSchema>::schemas(out);
    }
    fn validate(
        &self,
        params: &Value,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<Value, ApiError> {
        let p: T::Params = parse_params(params)?;
        self.check(&p, inputs)?;
        serde_json::to_value(p).map_err(ApiError::internal)
    }
    fn run(&self, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let p: T::Params = ctx.params()?;
        self.execute(p, ctx)
    }
    fn memory_estimate(&self, _params: &Value, inputs: &BTreeMap<String, InputFile>) -> u64 {
        TypedKind::memory_estimate(self, inputs)
            .unwrap_or_else(|| crate::jobs::default_memory_estimate(inputs))
    }
}
