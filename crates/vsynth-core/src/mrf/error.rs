//! Errors of the MRF solver.

use crate::CoreError;

/// Errors from building an MRF graph or solving it.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MrfError {
    /// A node was given no labels: every node needs at least one.
    #[error("node {node} has no labels: expected at least 1")]
    NoLabels { node: usize },
    /// An edge names a node that does not exist or joins a node to itself.
    #[error("edge {edge} ({a}, {b}) is invalid: expected two distinct nodes below {nodes}")]
    InvalidEdge {
        edge: usize,
        a: usize,
        b: usize,
        nodes: usize,
    },
    /// A grid dimension or parameter is outside what the solver accepts.
    #[error("invalid `{field}`: expected {expected}, got {got}")]
    InvalidParam {
        field: &'static str,
        expected: String,
        got: String,
    },
    /// A labelling passed to [`super::energy`] does not fit the graph.
    #[error("labelling invalid at node {node}: expected a label below {expected}, got {got}")]
    InvalidLabel {
        node: usize,
        expected: usize,
        got: usize,
    },
    /// A labelling passed to [`super::energy`] has the wrong length.
    #[error("labelling has {got} entries: expected one per node ({expected})")]
    LabelCount { expected: usize, got: usize },
    /// A potential returned NaN (infinite costs are allowed and mean "forbidden").
    #[error("potential is NaN at {what}")]
    NanPotential { what: String },
    /// The caller canceled the work through its progress handle.
    #[error("canceled")]
    Canceled,
}

impl From<MrfError> for CoreError {
    fn from(e: MrfError) -> Self {
        match e {
            MrfError::Canceled => CoreError::Canceled,
            other => CoreError::invalid("mrf", "a valid MRF problem", other),
        }
    }
}

impl MrfError {
    pub(crate) fn param(
        field: &'static str,
        expected: impl Into<String>,
        got: impl ToString,
    ) -> Self {
        MrfError::InvalidParam {
            field,
            expected: expected.into(),
            got: got.to_string(),
        }
    }
}
