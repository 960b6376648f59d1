//! Rate-limited progress reports: long loops call [`Reporter::report`] on
//! every item, and at most one report per interval reaches the (possibly
//! expensive) progress sink.

use std::time::{Duration, Instant};

use crate::Progress;

/// Minimum time between two forwarded reports.
const INTERVAL: Duration = Duration::from_millis(100);

pub(crate) struct Reporter<'a> {
    progress: &'a dyn Progress,
    stage: &'a str,
    last: Option<Instant>,
}

impl<'a> Reporter<'a> {
    pub(crate) fn new(progress: &'a dyn Progress, stage: &'a str) -> Self {
        Self {
            progress,
            stage,
            last: None,
        }
    }

    /// Forward the report if the interval has passed (the first always is).
    pub(crate) fn report(&mut self, fraction: f64, message: &str) {
        let now = Instant::now();
        if self.last.is_none_or(|t| now.duration_since(t) >= INTERVAL) {
            self.last = Some(now);
            self.progress.report(self.stage, fraction, message);
        }
    }

    /// Forward unconditionally (for the final report).
    pub(crate) fn done(&mut self, message: &str) {
        self.progress.report(self.stage, 1.0, message);
    }
}
