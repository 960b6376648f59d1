//! The crate's one error type.

use vsynth_core::{Classify, CoreError, ErrorKind};

/// Errors from the traffic analysis, proposal and synthesis stages.
#[derive(Debug, thiserror::Error)]
pub enum TrafficError {
    /// An input or parameter is outside what the algorithm accepts.
    /// `vehicle` names the offending vehicle (annotation or scenario instance index) when there is one.
    #[error("invalid {}`{field}`: expected {expected}, got {got}", vehicle.as_ref().map(|v| format!("vehicle {v} ")).unwrap_or_default())]
    InvalidInput {
        vehicle: Option<String>,
        field: String,
        expected: String,
        got: String,
    },
    /// A numerical step failed (e.g. a trajectory fit with a pole inside the time span).
    #[error("numerical failure{}: {message}", vehicle.as_ref().map(|v| format!(" for vehicle {v}")).unwrap_or_default())]
    Numerical {
        vehicle: Option<String>,
        message: String,
    },
    /// A stored scene blob is damaged or of an unknown version.
    #[error("corrupt scene data: {0}")]
    CorruptScene(String),
    /// The caller canceled the work.
    #[error("canceled")]
    Canceled,
    /// An error from vsynth-core (media, background estimation).
    #[error(transparent)]
    Core(CoreError),
    /// The frame sink passed to synthesis returned an error.
    #[error("frame sink failed: {0}")]
    Sink(String),
}

impl From<CoreError> for TrafficError {
    fn from(e: CoreError) -> Self {
        match e {
            CoreError::Canceled => TrafficError::Canceled,
            e => TrafficError::Core(e),
        }
    }
}

impl TrafficError {
    /// An [`TrafficError::InvalidInput`] not tied to a vehicle.
    pub fn invalid(
        field: impl Into<String>,
        expected: impl Into<String>,
        got: impl ToString,
    ) -> Self {
        TrafficError::InvalidInput {
            vehicle: None,
            field: field.into(),
            expected: expected.into(),
            got: got.to_string(),
        }
    }

    /// An [`TrafficError::InvalidInput`] naming vehicle `vehicle`.
    pub fn invalid_vehicle(
        vehicle: impl ToString,
        field: impl Into<String>,
        expected: impl Into<String>,
        got: impl ToString,
    ) -> Self {
        TrafficError::InvalidInput {
            vehicle: Some(vehicle.to_string()),
            field: field.into(),
            expected: expected.into(),
            got: got.to_string(),
        }
    }
}

impl Classify for TrafficError {
    /// A vehicle's field is `[<vehicle>].<field>` (relative to the list the
    /// vehicle indexes: annotations or scenario instances).
    fn kind(&self) -> ErrorKind {
        match self {
            TrafficError::InvalidInput { vehicle, field, .. } => ErrorKind::field(match vehicle {
                Some(v) => format!("[{v}].{field}"),
                None => field.clone(),
            }),
            TrafficError::Canceled => ErrorKind::Canceled,
            TrafficError::Core(c) => c.kind(),
            TrafficError::Numerical { .. }
            | TrafficError::CorruptScene(_)
            | TrafficError::Sink(_) => ErrorKind::invalid(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_classify_with_the_vehicle_index_in_the_field_path_and_one_canceled() {
        assert_eq!(
            TrafficError::invalid_vehicle(3, "window", "inside", "outside").kind(),
            ErrorKind::field("[3].window")
        );
        assert_eq!(
            TrafficError::invalid("components", "1..=64", 0).kind(),
            ErrorKind::field("components")
        );
        assert!(matches!(
            TrafficError::from(CoreError::Canceled),
            TrafficError::Canceled
        ));
        assert_eq!(
            TrafficError::from(CoreError::FfmpegMissing).kind(),
            ErrorKind::Dependency
        );
    }
}
