//! Progress reporting and cooperative cancellation for long algorithms.
//!
//! Algorithms take `&dyn Progress`, call [`Progress::report`] as they go and
//! [`checkpoint`] at least every ~100 ms of work so a cancel takes effect fast.

use crate::CoreError;

/// A sink for progress reports that also carries a cancellation flag.
pub trait Progress: Send + Sync {
    /// Report that `stage` is `fraction` (0..=1) done.
    fn report(&self, stage: &str, fraction: f64, message: &str);
    /// True once the caller asked the work to stop.
    fn is_canceled(&self) -> bool;
    /// Record a non-fatal issue the algorithm met (shown to the user with the result).
    fn warn(&self, _message: &str) {}
}

/// A progress handle that ignores reports and never cancels.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn report(&self, _: &str, _: f64, _: &str) {}
    fn is_canceled(&self) -> bool {
        false
    }
}

/// A progress handle that ignores reports, never cancels and keeps the warnings
/// (for callers outside the server that want to show or count them).
#[derive(Debug, Default)]
pub struct WarningLog(std::sync::Mutex<Vec<String>>);

impl WarningLog {
    /// The warnings so far, oldest first.
    pub fn warnings(&self) -> Vec<String> {
        self.0.lock().map(|w| w.clone()).unwrap_or_default()
    }
}

impl Progress for WarningLog {
    fn report(&self, _: &str, _: f64, _: &str) {}
    fn is_canceled(&self) -> bool {
        false
    }
    fn warn(&self, message: &str) {
        if let Ok(mut w) = self.0.lock() {
            w.push(message.to_string());
        }
    }
}

/// Return `Err(CoreError::Canceled)` when the work was canceled.
pub fn checkpoint(progress: &dyn Progress) -> Result<(), CoreError> {
    if progress.is_canceled() {
        Err(CoreError::Canceled)
    } else {
        Ok(())
    }
}

/// Maps a sub-task's 0..1 progress into the range `[start, end]` of its parent.
pub struct SubProgress<'a> {
    parent: &'a dyn Progress,
    start: f64,
    end: f64,
}

impl<'a> SubProgress<'a> {
    pub fn new(parent: &'a dyn Progress, start: f64, end: f64) -> Self {
        Self { parent, start, end }
    }
}

impl Progress for SubProgress<'_> {
    fn report(&self, stage: &str, fraction: f64, message: &str) {
        let f = self.start + (self.end - self.start) * fraction.clamp(0.0, 1.0);
        self.parent.report(stage, f, message);
    }
    fn is_canceled(&self) -> bool {
        self.parent.is_canceled()
    }
    fn warn(&self, message: &str) {
        self.parent.warn(message);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    struct Recorder(Mutex<Vec<f64>>);
    impl Progress for Recorder {
        fn report(&self, _: &str, f: f64, _: &str) {
            self.0.lock().unwrap().push(f);
        }
        fn is_canceled(&self) -> bool {
            true
        }
    }

    #[test]
    fn sub_progress_maps_fractions_into_its_range_and_forwards_cancel() {
        let r = Recorder(Mutex::new(vec![]));
        let s = SubProgress::new(&r, 0.5, 1.0);
        s.report("x", 0.0, "");
        s.report("x", 0.5, "");
        s.report("x", 2.0, "");
        assert_eq!(*r.0.lock().unwrap(), vec![0.5, 0.75, 1.0]);
        assert!(matches!(checkpoint(&s), Err(CoreError::Canceled)));
        assert!(checkpoint(&NoProgress).is_ok());
    }
}
