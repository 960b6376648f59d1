//! Job kinds and the machinery that runs them.
//!
//! A job kind is a thin adapter: it validates its params at submission, and at
//! run time reads its inputs through a [`JobContext`], calls an algorithm crate
//! with the context's progress handle, and stages its outputs. The runner
//! publishes staged outputs atomically with the job's success.

pub mod context;
pub mod kinds;
pub mod progress;
pub mod runner;
pub mod webhooks;

use std::collections::BTreeMap;
use std::sync::Arc;

use serde_json::Value;
use vsynth_core::{Classify, CoreError, ErrorKind};

pub use context::{InputFile, JobContext, OutputSettings, VideoContent};

/// What kind of asset an input must be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputKind {
    /// Anything with frames: a video, an image sequence or a single image.
    Video,
    /// A JSON or text document (annotations, motion capture).
    Document,
    /// An output of an earlier succeeded job of the tenant: the client passes
    /// that job's id (e.g. a `traffic.analyze` job's `scene`).
    JobOutput {
        kind: &'static str,
        output: &'static str,
    },
}

/// One named input of a job kind.
#[derive(Debug, Clone, Copy)]
pub struct InputSpec {
    pub name: &'static str,
    pub kind: InputKind,
    pub required: bool,
}

/// Why a job attempt did not succeed.
#[derive(Debug, thiserror::Error)]
pub enum JobFailure {
    #[error("canceled")]
    Canceled,
    /// The inputs or params are unusable; retrying will not help.
    #[error("{detail}")]
    Invalid {
        detail: String,
        field: Option<String>,
    },
    /// A required tool (ffmpeg) is missing.
    #[error("{0}")]
    Dependency(String),
    /// The attempt ran longer than its kind's maximum runtime.
    #[error("the job ran longer than its limit of {0} s and was stopped")]
    TimedOut(u64),
    /// The data dir's disk (or quota) is full: the job stopped, its partial
    /// outputs are gone, and it may succeed once space is freed.
    #[error("{0}")]
    StorageFull(String),
    /// An unexpected failure (I/O, bug); logged in full, shown briefly.
    #[error("{0}")]
    Internal(String),
}

impl JobFailure {
    pub fn invalid(field: impl Into<String>, detail: impl Into<String>) -> Self {
        JobFailure::Invalid {
            detail: detail.into(),
            field: Some(field.into()),
        }
    }

    /// The error document stored with a failed job.
    pub fn to_json(&self) -> Value {
        let (kind, field) = match self {
            JobFailure::Canceled => ("canceled", None),
            JobFailure::Invalid { field, .. } => ("invalid-input", field.clone()),
            JobFailure::Dependency(_) => ("dependency-missing", None),
            JobFailure::TimedOut(_) => ("timed-out", None),
            JobFailure::StorageFull(_) => ("insufficient-storage", None),
            JobFailure::Internal(_) => ("internal", None),
        };
        let mut v = serde_json::json!({
            "type": crate::error::problem_type(kind),
            "detail": self.to_string(),
        });
        if let Some(f) = field {
            v["field"] = Value::String(f);
        }
        v
    }
}

impl JobFailure {
    /// Any crate error by its [`Classify`] kind. An invalid-input field path
    /// is joined under `base` (`params`, `params.options`) when given, kept
    /// as the crate names it otherwise.
    pub fn classified<E: Classify>(e: &E, base: Option<&str>) -> Self {
        match e.kind() {
            ErrorKind::Canceled => JobFailure::Canceled,
            ErrorKind::Dependency => JobFailure::Dependency(e.to_string()),
            ErrorKind::Internal => JobFailure::Internal(e.to_string()),
            ErrorKind::Invalid { field } => JobFailure::Invalid {
                detail: e.to_string(),
                field: match base {
                    Some(b) => field.map(|f| join_field(b, &f)),
                    None => field,
                },
            },
        }
    }
}

/// `base.field`, or `base[i]...` when the field path starts with an index.
pub fn join_field(base: &str, field: &str) -> String {
    if field.starts_with('[') {
        format!("{base}{field}")
    } else {
        format!("{base}.{field}")
    }
}

impl From<CoreError> for JobFailure {
    fn from(e: CoreError) -> Self {
        match e {
            // A full disk is its own failure (see `From<std::io::Error>`).
            CoreError::Io(io) => io.into(),
            other => JobFailure::classified(&other, None),
        }
    }
}

impl From<std::io::Error> for JobFailure {
    fn from(e: std::io::Error) -> Self {
        if crate::storage::disk_full(&e) {
            return JobFailure::StorageFull(format!(
                "the data directory is full ({e}); the job's partial outputs were removed"
            ));
        }
        JobFailure::Internal(format!("i/o error: {e}"))
    }
}

/// A job kind: validation at submission, execution on the CPU pool.
pub trait JobKind: Send + Sync + 'static {
    /// The kind's name, e.g. `background.median`.
    fn name(&self) -> &'static str;
    /// One line for the docs.
    fn summary(&self) -> &'static str;
    fn inputs(&self) -> &'static [InputSpec];
    /// Check `params` (and the probed inputs) at submission and return them
    /// normalised with defaults filled in. Errors name the field as `params.x`.
    fn validate(
        &self,
        params: &Value,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<Value, crate::error::ApiError>;
    /// Run the job. Long work must call `ctx.progress` often (≤ ~100 ms apart).
    fn run(&self, ctx: &mut JobContext) -> Result<(), JobFailure>;
    /// Longest one attempt may run before it is stopped and failed
    /// (`--max-runtime kind=secs` overrides it).
    fn max_runtime(&self) -> std::time::Duration {
        std::time::Duration::from_secs(2 * 3600)
    }
    /// Peak memory the job is expected to need, in bytes, from its probed
    /// inputs: a job above a worker's budget is refused at submission. The
    /// default assumes the whole of each input video may be held decoded
    /// (RGB8), as the pipelines that build backgrounds and models do, plus a
    /// fixed working set; kinds that stream frames say less.
    fn memory_estimate(&self, _params: &Value, inputs: &BTreeMap<String, InputFile>) -> u64 {
        default_memory_estimate(inputs)
    }
    /// Names of the outputs a successful run stores (some are conditional).
    fn outputs(&self) -> &'static [&'static str] {
        &[]
    }
    /// JSON Schema of the params (an open object unless the kind is typed).
    fn params_schema(&self) -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        utoipa::openapi::ObjectBuilder::new().into()
    }
    /// The named schemas the params schema refers to.
    fn params_schemas(
        &self,
        _out: &mut Vec<(
            String,
            utoipa::openapi::RefOr<utoipa::openapi::schema::Schema>,
        )>,
    ) {
    }
}

/// The default memory estimate: the whole of each input video may be held
/// decoded (RGB8), plus a fixed working set (see [`JobKind::memory_estimate`]).
pub fn default_memory_estimate(inputs: &BTreeMap<String, InputFile>) -> u64 {
    let frames: u64 = inputs
        .values()
        .filter_map(|i| i.video.as_ref())
        .map(|v| v.width as u64 * v.height as u64 * 3 * v.frame_count)
        .sum();
    (256 << 20) + frames
}

/// Memory estimate of a kind that streams its video inputs from the decoder
/// (traffic, background median, transcode): 256 MiB, plus per video input
/// at most the 1 GiB median budget and 32 frames in flight, never more than
/// all its frames.
pub fn streaming_memory_estimate(inputs: &BTreeMap<String, InputFile>) -> u64 {
    let per_input: u64 = inputs
        .values()
        .filter_map(|i| i.video.as_ref())
        .map(|v| {
            let frame = v.width as u64 * v.height as u64 * 3;
            (frame * v.frame_count).min((1 << 30) + 32 * frame)
        })
        .sum();
    (256 << 20) + per_input
}

/// All job kinds this build knows, by name.
pub struct Registry {
    kinds: BTreeMap<&'static str, Arc<dyn JobKind>>,
}

impl Registry {
    pub fn builtin() -> Self {
        let mut kinds: BTreeMap<&'static str, Arc<dyn JobKind>> = BTreeMap::new();
        for k in kinds::all() {
            kinds.insert(k.name(), k);
        }
        Self { kinds }
    }

    pub fn get(&self, name: &str) -> Option<Arc<dyn JobKind>> {
        self.kinds.get(name).cloned()
    }

    pub fn names(&self) -> Vec<&'static str> {
        self.kinds.keys().copied().collect()
    }
}
