//! Open frame sources kept between frame requests (`GET …/frames/{n}`).
//!
//! Opening a video costs the container probe, the decoder's start-up and the
//! frame index read; a request for the next frame of a clip being scrubbed
//! then decodes one picture instead of its whole reference chain again. A
//! few sources are kept and dropped after a short idle time, so memory stays
//! bounded. A kept source does not pin its blob: the cache may evict the
//! file, and the source is closed within seconds when its file is gone (the
//! sweep), so an evicted file's disk space is not held. One request uses a
//! source at a time: it is taken out of the pool and put back when the frame
//! is decoded.

use std::path::PathBuf;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use vsynth_core::video::FrameSource;

/// How many open sources are kept (all assets together).
const MAX_OPEN: usize = 4;
/// How long an unused source is kept.
const IDLE: Duration = Duration::from_secs(30);

/// An open source of one blob and the local file it reads.
pub struct PooledSource {
    pub source: Box<dyn FrameSource>,
    pub path: PathBuf,
}

struct Entry {
    sha: String,
    item: PooledSource,
    used: Instant,
}

#[derive(Default)]
pub struct SourcePool {
    entries: Mutex<Vec<Entry>>,
}

impl SourcePool {
    /// The most recently used open source of `sha`, if one is idle.
    pub fn take(&self, sha: &str) -> Option<PooledSource> {
        let mut entries = self.entries.lock().ok()?;
        expire(&mut entries, Instant::now());
        let best = entries
            .iter()
            .enumerate()
            .filter(|(_, e)| e.sha == sha)
            .max_by_key(|(_, e)| e.used)
            .map(|(i, _)| i)?;
        Some(entries.swap_remove(best).item)
    }

    /// Keep `item` for the next request of `sha`; the least recently used
    /// source goes when the pool is full.
    pub fn put(&self, sha: &str, item: PooledSource) {
        let Ok(mut entries) = self.entries.lock() else {
            return;
        };
        let now = Instant::now();
        expire(&mut entries, now);
        if entries.len() >= MAX_OPEN {
            if let Some(oldest) = entries
                .iter()
                .enumerate()
                .min_by_key(|(_, e)| e.used)
                .map(|(i, _)| i)
            {
                entries.swap_remove(oldest);
            }
        }
        entries.push(Entry {
            sha: sha.to_string(),
            item,
            used: now,
        });
    }

    /// Drop the sources of `sha` (its asset or output was deleted).
    pub fn forget(&self, sha: &str) {
        if let Ok(mut entries) = self.entries.lock() {
            entries.retain(|e| e.sha != sha);
        }
    }

    /// Drop the sources idle for longer than the idle time, and those whose
    /// file the cache evicted.
    pub fn sweep(&self) {
        if let Ok(mut entries) = self.entries.lock() {
            expire(&mut entries, Instant::now());
        }
    }

    /// How many sources are open and idle.
    pub fn len(&self) -> usize {
        self.entries.lock().map_or(0, |e| e.len())
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

fn expire(entries: &mut Vec<Entry>, now: Instant) {
    entries.retain(|e| now.duration_since(e.used) < IDLE && e.item.path.exists());
}

#[cfg(test)]
mod tests {
    use super::*;
    use vsynth_core::video::MemorySource;
    use vsynth_core::Frame;

    fn source(tag: u8) -> PooledSource {
        source_at(tag, std::env::temp_dir())
    }

    fn source_at(tag: u8, path: PathBuf) -> PooledSource {
        let frame = Frame::from_pixel(2, 2, image::Rgb([tag, 0, 0]));
        PooledSource {
            source: Box::new(MemorySource::new(vec![frame], 25.0).expect("one frame")),
            path,
        }
    }

    fn tag(item: &mut PooledSource) -> u8 {
        item.source.frame(0).map_or(255, |f| f.get_pixel(0, 0)[0])
    }

    #[test]
    fn a_source_put_back_is_taken_again_for_the_same_blob_only() {
        let pool = SourcePool::default();
        pool.put("a", source(1));
        assert!(pool.take("b").is_none());
        let mut got = pool.take("a").expect("the source of a");
        assert_eq!(tag(&mut got), 1);
        assert!(
            pool.take("a").is_none(),
            "a source is used by one request at a time"
        );
    }

    #[test]
    fn the_pool_keeps_at_most_a_few_sources_and_drops_the_least_recently_used() {
        let pool = SourcePool::default();
        for i in 0..(MAX_OPEN as u8 + 2) {
            pool.put(&format!("s{i}"), source(i));
            std::thread::sleep(Duration::from_millis(2));
        }
        assert_eq!(pool.len(), MAX_OPEN);
        assert!(pool.take("s0").is_none() && pool.take("s1").is_none());
        assert!(pool.take(&format!("s{}", MAX_OPEN + 1)).is_some());
    }

    #[test]
    fn forgetting_a_blob_closes_its_sources() {
        let pool = SourcePool::default();
        pool.put("a", source(1));
        pool.put("a", source(2));
        pool.put("b", source(3));
        pool.forget("a");
        assert!(pool.take("a").is_none());
        assert_eq!(pool.len(), 1);
    }

    #[test]
    fn a_source_whose_file_was_evicted_is_closed() {
        let dir = tempfile::tempdir().expect("temp dir");
        let file = dir.path().join("blob");
        std::fs::write(&file, b"x").expect("write");
        let pool = SourcePool::default();
        pool.put("a", source_at(1, file.clone()));
        pool.sweep();
        assert_eq!(pool.len(), 1);
        std::fs::remove_file(&file).expect("remove");
        pool.sweep();
        assert!(pool.is_empty());
    }

    #[test]
    fn expiry_drops_sources_idle_longer_than_the_idle_time() {
        let mut entries = vec![Entry {
            sha: "a".into(),
            item: source(1),
            used: Instant::now(),
        }];
        expire(&mut entries, Instant::now() + IDLE + Duration::from_secs(1));
        assert!(entries.is_empty());
    }
}
