//! The progress/cancel handle a running job's algorithm sees.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use vsynth_core::Progress;

/// Latest progress of one running job, polled by the runner to persist it.
#[derive(Default)]
pub struct RunProgress {
    latest: Mutex<Option<(String, f64, String)>>,
    dirty: AtomicBool,
    canceled: AtomicBool,
    warnings: Mutex<Vec<String>>,
}

impl RunProgress {
    pub fn cancel(&self) {
        self.canceled.store(true, Ordering::SeqCst);
    }

    /// The latest report if it changed since the last call.
    pub fn take_update(&self) -> Option<(String, f64, String)> {
        if self.dirty.swap(false, Ordering::AcqRel) {
            self.latest.lock().ok().and_then(|l| l.clone())
        } else {
            None
        }
    }

    pub fn warnings(&self) -> Vec<String> {
        self.warnings.lock().map(|w| w.clone()).unwrap_or_default()
    }
}

impl Progress for RunProgress {
    fn report(&self, stage: &str, fraction: f64, message: &str) {
        if let Ok(mut l) = self.latest.lock() {
            *l = Some((
                stage.to_string(),
                fraction.clamp(0.0, 1.0),
                message.to_string(),
            ));
            self.dirty.store(true, Ordering::Release);
        }
    }

    fn is_canceled(&self) -> bool {
        self.canceled.load(Ordering::Relaxed)
    }

    fn warn(&self, message: &str) {
        if let Ok(mut w) = self.warnings.lock() {
            // Algorithms may warn per frame; keep the list readable.
            if w.len() < 100 && !w.iter().any(|m| m == message) {
                w.push(message.to_string());
            }
        }
    }
}
