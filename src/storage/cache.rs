//! The byte cap of this machine's cache, with least-recently-used eviction.
//!
//! What is cache here can always be had again: the derived data under
//! `cache/<sha>/` (frame indexes, rebuilt by one decode pass) and, with a
//! shared object store, the local copies under `blobs/` of objects that are
//! safely in the store (fetched again on the next use). Uploads and outputs
//! that have not reached the shared store, and every blob of a store without
//! one, are the truth and are never evicted.
//!
//! A blob in use is *pinned* ([`Pin`]: a job's inputs for the whole job, a
//! request's blob for the request); eviction skips pinned entries, so the cap
//! can be exceeded while everything is in use, and the excess goes as soon as
//! the pins are released. The ledger is per process: every process has its
//! own data dir.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};

use super::dir_bytes;

/// The cap when `--cache-max-bytes` is not given: 10 % of the free space of
/// the data dir's file system at startup, at least 256 MiB.
pub fn default_cap(data_dir: &Path) -> u64 {
    free_bytes(data_dir).map_or(10 << 30, |free| (free / 10).max(256 << 20))
}

/// Free bytes of the file system holding `path` (for unprivileged users).
fn free_bytes(path: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes()).ok()?;
    let mut st = std::mem::MaybeUninit::<libc::statvfs>::uninit();
    // SAFETY: `c` is a valid NUL-terminated path and `st` is writable memory
    // of the right type; statvfs only writes into it.
    let rc = unsafe { libc::statvfs(c.as_ptr(), st.as_mut_ptr()) };
    if rc != 0 {
        return None;
    }
    // SAFETY: statvfs returned 0, so it filled `st`.
    let st = unsafe { st.assume_init() };
    #[allow(clippy::unnecessary_cast)] // the field types differ between targets
    Some(st.f_bavail as u64 * st.f_frsize as u64)
}

#[derive(Debug, Default, Clone)]
struct Entry {
    /// Bytes of the local copy of a blob that is safe in the shared store
    /// (0 when the local file is the truth or absent).
    copy_bytes: u64,
    /// Bytes of `cache/<sha>/`.
    derived_bytes: u64,
    /// Logical clock of the last use (larger is more recent).
    last_use: u64,
    pins: u32,
}

#[derive(Debug, Default)]
struct Inner {
    entries: HashMap<String, Entry>,
    total: u64,
    clock: u64,
    evictions: u64,
}

impl Inner {
    fn entry(&mut self, sha: &str) -> &mut Entry {
        self.clock += 1;
        let clock = self.clock;
        let e = self.entries.entry(sha.to_string()).or_default();
        e.last_use = clock;
        e
    }
}

/// Sizes, uses and pins of everything evictable in one data dir.
#[derive(Debug)]
pub struct CacheLedger {
    root: PathBuf,
    cap: u64,
    inner: Mutex<Inner>,
}

/// What `/metrics` shows of the cache.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CacheStats {
    pub bytes: u64,
    pub cap: u64,
    pub evictions: u64,
}

impl CacheLedger {
    /// The ledger of the data dir `root`, from what is on disk: every
    /// derived folder, and (`copies_evictable`, with a shared store) every
    /// local blob, oldest modification first in the LRU order.
    pub fn scan(root: &Path, cap: u64, copies_evictable: bool) -> Self {
        let mut found: Vec<(std::time::SystemTime, String, u64, u64)> = Vec::new();
        let mut add = |sha: String, copy: u64, derived: u64, t: std::time::SystemTime| {
            found.push((t, sha, copy, derived));
        };
        if let Ok(rd) = std::fs::read_dir(root.join("cache")) {
            for e in rd.flatten() {
                let t = e.metadata().and_then(|m| m.modified()).ok();
                let sha = e.file_name().to_string_lossy().into_owned();
                add(
                    sha,
                    0,
                    dir_bytes(&e.path()),
                    t.unwrap_or(std::time::UNIX_EPOCH),
                );
            }
        }
        if copies_evictable {
            for shard in std::fs::read_dir(root.join("blobs"))
                .into_iter()
                .flatten()
                .flatten()
            {
                for e in std::fs::read_dir(shard.path())
                    .into_iter()
                    .flatten()
                    .flatten()
                {
                    let Ok(m) = e.metadata() else { continue };
                    let sha = e.file_name().to_string_lossy().into_owned();
                    add(
                        sha,
                        m.len(),
                        0,
                        m.modified().unwrap_or(std::time::UNIX_EPOCH),
                    );
                }
            }
        }
        found.sort_by_key(|f| f.0);
        let mut inner = Inner::default();
        for (_, sha, copy, derived) in found {
            let e = inner.entry(&sha);
            e.copy_bytes += copy;
            e.derived_bytes += derived;
            inner.total += copy + derived;
        }
        let ledger = Self {
            root: root.to_path_buf(),
            cap,
            inner: Mutex::new(inner),
        };
        ledger.evict();
        ledger
    }

    /// A ledger that knows nothing yet and evicts nothing.
    pub fn empty(root: &Path) -> Self {
        Self {
            root: root.to_path_buf(),
            cap: u64::MAX,
            inner: Mutex::new(Inner::default()),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // A panic while holding the lock leaves sizes that are at worst stale.
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Pin `sha` (recording a use) until the returned guard drops.
    pub fn pin(self: &Arc<Self>, sha: &str) -> Pin {
        self.lock().entry(sha).pins += 1;
        Pin {
            ledger: Some(self.clone()),
            sha: sha.to_string(),
        }
    }

    /// The local copy of `sha` is safe in the shared store: it may go.
    pub fn copy_stored(&self, sha: &str, bytes: u64) {
        {
            let mut inner = self.lock();
            let e = inner.entry(sha);
            let old = std::mem::replace(&mut e.copy_bytes, bytes);
            inner.total = inner.total - old + bytes;
        }
        self.evict();
    }

    /// Re-measure `cache/<sha>/` after something was written there.
    pub fn derived_changed(&self, sha: &str) {
        let bytes = dir_bytes(&self.root.join("cache").join(sha));
        {
            let mut inner = self.lock();
            let e = inner.entry(sha);
            let old = std::mem::replace(&mut e.derived_bytes, bytes);
            inner.total = inner.total - old + bytes;
        }
        self.evict();
    }

    /// Forget `sha` (its blob and derived data were deleted).
    pub fn forget(&self, sha: &str) {
        let mut inner = self.lock();
        if let Some(e) = inner.entries.remove(sha) {
            inner.total -= e.copy_bytes + e.derived_bytes;
        }
    }

    /// Bytes of derived data kept for `sha` (quota accounting).
    pub fn derived_bytes(&self, sha: &str) -> u64 {
        self.lock().entries.get(sha).map_or(0, |e| e.derived_bytes)
    }

    pub fn stats(&self) -> CacheStats {
        let inner = self.lock();
        CacheStats {
            bytes: inner.total,
            cap: self.cap,
            evictions: inner.evictions,
        }
    }

    /// Remove least-recently-used unpinned entries until the total fits the
    /// cap. Files are removed under the lock, so nothing can pin an entry
    /// between its choice and its removal.
    fn evict(&self) {
        let mut inner = self.lock();
        if inner.total <= self.cap {
            return;
        }
        let mut victims: Vec<(u64, String)> = inner
            .entries
            .iter()
            .filter(|(_, e)| e.pins == 0 && e.copy_bytes + e.derived_bytes > 0)
            .map(|(sha, e)| (e.last_use, sha.clone()))
            .collect();
        victims.sort();
        for (_, sha) in victims {
            if inner.total <= self.cap {
                break;
            }
            let Some(e) = inner.entries.get(&sha).cloned() else {
                continue;
            };
            let mut freed = 0;
            if e.derived_bytes > 0 {
                let dir = self.root.join("cache").join(&sha);
                if remove_dir(&dir) {
                    freed += e.derived_bytes;
                }
            }
            if e.copy_bytes > 0 {
                let prefix = sha.get(0..2).unwrap_or("xx");
                let file = self.root.join("blobs").join(prefix).join(&sha);
                if remove_file(&file) {
                    freed += e.copy_bytes;
                }
            }
            if freed > 0 {
                inner.evictions += 1;
                inner.total -= freed;
                tracing::debug!(sha = %sha, bytes = freed, "evicted from the cache");
            }
            inner.entries.remove(&sha);
        }
    }
}

fn remove_dir(dir: &Path) -> bool {
    match std::fs::remove_dir_all(dir) {
        Ok(()) => true,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => true,
        Err(e) => {
            tracing::warn!(path = %dir.display(), error = %e, "could not evict");
            false
        }
    }
}

fn remove_file(file: &Path) -> bool {
    match std::fs::remove_file(file) {
        Ok(()) => true,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => true,
        Err(e) => {
            tracing::warn!(path = %file.display(), error = %e, "could not evict");
            false
        }
    }
}

/// A blob in use: not evicted until this drops. Dropping re-measures the
/// blob's derived data (a reader may have built its frame index).
#[derive(Debug)]
pub struct Pin {
    ledger: Option<Arc<CacheLedger>>,
    sha: String,
}

impl Pin {
    /// A pin of nothing (tests, stores without a ledger).
    pub fn none() -> Self {
        Self {
            ledger: None,
            sha: String::new(),
        }
    }
}

impl Drop for Pin {
    fn drop(&mut self) {
        if let Some(ledger) = self.ledger.take() {
            {
                let mut inner = ledger.lock();
                if let Some(e) = inner.entries.get_mut(&self.sha) {
                    e.pins = e.pins.saturating_sub(1);
                }
            }
            ledger.derived_changed(&self.sha);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn put(root: &Path, sha: &str, derived: usize, copy: Option<usize>) {
        let d = root.join("cache").join(sha);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("frames.idx.json"), vec![b'x'; derived]).unwrap();
        if let Some(n) = copy {
            let b = root.join("blobs").join(&sha[0..2]);
            std::fs::create_dir_all(&b).unwrap();
            std::fs::write(b.join(sha), vec![0u8; n]).unwrap();
        }
    }

    #[test]
    fn the_least_recently_used_entry_goes_first_and_a_pinned_one_never() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        let ledger = Arc::new(CacheLedger::scan(root, 250, true));
        for sha in ["aa1", "bb2", "cc3"] {
            put(root, sha, 100, None);
        }
        let pin_a = ledger.pin("aa1");
        ledger.derived_changed("aa1");
        ledger.derived_changed("bb2");
        // aa1 (pinned) and bb2 fit; cc3 makes 300 > 250: bb2 is the oldest unpinned.
        ledger.derived_changed("cc3");
        assert!(
            root.join("cache/aa1").exists(),
            "a pinned entry was evicted"
        );
        assert!(!root.join("cache/bb2").exists(), "the LRU entry stayed");
        assert!(root.join("cache/cc3").exists());
        assert_eq!(ledger.stats().bytes, 200);
        assert_eq!(ledger.stats().evictions, 1);
        drop(pin_a);
        // A use makes cc3 the most recent; the next insertion evicts aa1.
        let _c = ledger.pin("cc3");
        put(root, "dd4", 100, None);
        ledger.derived_changed("dd4");
        assert!(!root.join("cache/aa1").exists());
        assert!(root.join("cache/cc3").exists() && root.join("cache/dd4").exists());
    }

    #[test]
    fn local_copies_count_only_once_they_are_safe_in_the_shared_store() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        let ledger = Arc::new(CacheLedger::scan(root, 1000, true));
        put(root, "ab12", 10, Some(5000));
        // Not yet stored remotely: the truth, not counted, never evicted.
        ledger.derived_changed("ab12");
        assert!(root.join("blobs/ab/ab12").exists());
        assert_eq!(ledger.stats().bytes, 10);
        // Once stored it is over the cap, unpinned, and goes.
        ledger.copy_stored("ab12", 5000);
        assert!(!root.join("blobs/ab/ab12").exists());
        assert_eq!(ledger.stats().bytes, 0);
    }

    #[test]
    fn a_scan_of_an_overfull_cache_evicts_down_to_the_cap_oldest_first() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        put(root, "old1", 600, None);
        std::thread::sleep(std::time::Duration::from_millis(20));
        put(root, "new2", 600, None);
        let ledger = CacheLedger::scan(root, 700, false);
        assert!(!root.join("cache/old1").exists() && root.join("cache/new2").exists());
        assert_eq!(ledger.stats().bytes, 600);
    }
}
