//! Content-addressed blob store.
//!
//! Blobs live at `<root>/blobs/<sha[0..2]>/<sha>`; they are written under
//! `<root>/tmp` first and renamed into place, so a crash never leaves a
//! half-written blob visible. Derived data (frame indexes of videos) lives
//! under `<root>/cache` and can always be rebuilt.
//!
//! With a shared object store (`--storage s3://…` or `file:///…`) the object
//! store is the truth and `<root>/blobs` is this machine's cache of it: blobs
//! are uploaded (multipart, streamed from disk) before the database row that
//! names them is written, and fetched on first use by any other process.
//!
//! What is only cache (derived data, and local copies of shared objects) has
//! a byte cap with LRU eviction that skips blobs in use: see [`cache`].

pub mod cache;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use futures_util::StreamExt;
use object_store::{path::Path as ObjectPath, ObjectStore, WriteMultipart};
use sha2::{Digest, Sha256};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

pub use cache::{CacheLedger, CacheStats, Pin};

#[derive(Debug, Clone)]
pub struct BlobStore {
    root: PathBuf,
    remote: Option<Remote>,
    ledger: Arc<CacheLedger>,
}

/// A blob's local path, kept from eviction while this lives.
#[derive(Debug)]
pub struct Fetched {
    path: PathBuf,
    _pin: Pin,
}

impl Fetched {
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The path and the pin, for a caller that hands the path on (keep the
    /// pin alive as long as the path is used).
    pub fn into_parts(self) -> (PathBuf, Pin) {
        (self.path, self._pin)
    }
}

impl std::ops::Deref for Fetched {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<Path> for Fetched {
    fn as_ref(&self) -> &Path {
        &self.path
    }
}

/// The shared object store and the key prefix of this deployment's blobs.
#[derive(Debug, Clone)]
struct Remote {
    store: Arc<dyn ObjectStore>,
    prefix: String,
}

/// Parse `--storage`: `s3://bucket[/prefix]` (AWS_* environment) or `file:///folder`.
pub fn open_remote(url: &str) -> std::io::Result<(Arc<dyn ObjectStore>, String)> {
    let bad = |why: String| std::io::Error::new(std::io::ErrorKind::InvalidInput, why);
    if let Some(rest) = url.strip_prefix("s3://") {
        let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
        if bucket.is_empty() {
            return Err(bad(format!("storage URL {url:?} names no bucket")));
        }
        let store = object_store::aws::AmazonS3Builder::from_env()
            .with_bucket_name(bucket)
            .build()
            .map_err(|e| bad(format!("storage {url:?}: {e}")))?;
        Ok((Arc::new(store), prefix.trim_matches('/').to_string()))
    } else if let Some(dir) = url.strip_prefix("file://") {
        std::fs::create_dir_all(dir)?;
        let store = object_store::local::LocalFileSystem::new_with_prefix(dir)
            .map_err(|e| bad(format!("storage {url:?}: {e}")))?;
        Ok((Arc::new(store), String::new()))
    } else {
        Err(bad(format!(
            "unsupported storage URL {url:?}: use s3://bucket/prefix or file:///folder"
        )))
    }
}

fn object_error(e: object_store::Error) -> std::io::Error {
    match e {
        object_store::Error::NotFound { .. } => {
            std::io::Error::new(std::io::ErrorKind::NotFound, e.to_string())
        }
        other => std::io::Error::other(other.to_string()),
    }
}

impl BlobStore {
    /// Open the store, with an optional shared object store behind the local cache.
    /// The cache cap is [`cache::default_cap`] (see [`Self::open_capped`]).
    pub fn open_with(root: &Path, storage: Option<&str>) -> std::io::Result<Self> {
        Self::open_capped(root, storage, None)
    }

    /// [`Self::open_with`] with the cache capped at `cap` bytes (default
    /// [`cache::default_cap`]); what does not fit is evicted now.
    pub fn open_capped(
        root: &Path,
        storage: Option<&str>,
        cap: Option<u64>,
    ) -> std::io::Result<Self> {
        let mut s = Self::open(root)?;
        if let Some(url) = storage {
            let (store, prefix) = open_remote(url)?;
            s.remote = Some(Remote { store, prefix });
        }
        let cap = cap.unwrap_or_else(|| cache::default_cap(root));
        s.ledger = Arc::new(CacheLedger::scan(root, cap, s.remote.is_some()));
        Ok(s)
    }

    /// Size, cap and evictions of the cache.
    pub fn cache_stats(&self) -> CacheStats {
        self.ledger.stats()
    }

    /// Bytes of derived data kept for blob `sha`.
    pub fn derived_bytes(&self, sha: &str) -> u64 {
        self.ledger.derived_bytes(sha)
    }

    /// Record that `cache/<sha>/` was written (an index saved).
    pub fn derived_changed(&self, sha: &str) {
        self.ledger.derived_changed(sha);
    }

    /// Keep blob `sha` (and its derived data) from eviction while the pin lives.
    pub fn pin(&self, sha: &str) -> Pin {
        self.ledger.pin(sha)
    }

    /// Whether blobs live in a shared object store.
    pub fn is_shared(&self) -> bool {
        self.remote.is_some()
    }

    fn key(remote: &Remote, sha: &str) -> ObjectPath {
        let prefix = sha.get(0..2).unwrap_or("xx");
        if remote.prefix.is_empty() {
            ObjectPath::from(format!("blobs/{prefix}/{sha}"))
        } else {
            ObjectPath::from(format!("{}/blobs/{prefix}/{sha}", remote.prefix))
        }
    }

    /// Upload local blob `sha` to the shared store (no-op without one, or when
    /// it is there already). Streams the file in 8 MiB multipart chunks.
    pub async fn share(&self, sha: &str) -> std::io::Result<()> {
        let Some(remote) = &self.remote else {
            return Ok(());
        };
        let key = Self::key(remote, sha);
        let local = self.path(sha);
        match remote.store.head(&key).await {
            Ok(_) => {}
            Err(object_store::Error::NotFound { .. }) => {
                put_file(remote.store.as_ref(), &key, &local).await?
            }
            Err(e) => return Err(object_error(e)),
        }
        // Safe in the store: the local file is now a copy the cap may evict.
        if let Ok(m) = tokio::fs::metadata(&local).await {
            self.ledger.copy_stored(sha, m.len());
        }
        Ok(())
    }

    fn upload_part_key(remote: &Remote, upload: &str, offset: i64) -> ObjectPath {
        let p = if remote.prefix.is_empty() {
            String::new()
        } else {
            format!("{}/", remote.prefix)
        };
        ObjectPath::from(format!("{p}uploads/{upload}/{offset:020}"))
    }

    /// Store the bytes a resumable-upload PATCH received at `offset` as a part
    /// in the shared store (any API process may take the next PATCH).
    pub async fn put_upload_part(
        &self,
        upload: &str,
        offset: i64,
        path: &Path,
    ) -> std::io::Result<()> {
        let Some(remote) = &self.remote else {
            return Ok(());
        };
        put_file(
            remote.store.as_ref(),
            &Self::upload_part_key(remote, upload, offset),
            path,
        )
        .await
    }

    /// Concatenate the parts of upload `upload` (0..length, following their
    /// offsets) into the local file `dst`; then delete the parts.
    pub async fn assemble_upload(
        &self,
        upload: &str,
        length: i64,
        dst: &Path,
    ) -> std::io::Result<()> {
        let Some(remote) = &self.remote else {
            return Ok(());
        };
        let mut out = tokio::fs::File::create(dst).await?;
        let mut offset = 0i64;
        while offset < length {
            let got = remote
                .store
                .get(&Self::upload_part_key(remote, upload, offset))
                .await
                .map_err(object_error)?;
            let mut stream = got.into_stream();
            let start = offset;
            while let Some(chunk) = stream.next().await {
                let chunk = chunk.map_err(object_error)?;
                offset += chunk.len() as i64;
                out.write_all(&chunk).await?;
            }
            if offset == start {
                return Err(std::io::Error::other(format!(
                    "upload part at {start} is empty"
                )));
            }
        }
        out.flush().await?;
        if offset != length {
            return Err(std::io::Error::other(format!(
                "upload parts add up to {offset} bytes, not {length}"
            )));
        }
        self.remove_upload_parts(upload).await
    }

    /// Delete every stored part of upload `upload`.
    pub async fn remove_upload_parts(&self, upload: &str) -> std::io::Result<()> {
        let Some(remote) = &self.remote else {
            return Ok(());
        };
        let dir = Self::upload_part_key(remote, upload, 0);
        let prefix = ObjectPath::from(dir.as_ref().rsplit_once('/').map(|(d, _)| d).unwrap_or(""));
        let mut listing = remote.store.list(Some(&prefix));
        let mut keys = Vec::new();
        while let Some(meta) = listing.next().await {
            keys.push(meta.map_err(object_error)?.location);
        }
        drop(listing);
        for k in keys {
            match remote.store.delete(&k).await {
                Ok(()) | Err(object_store::Error::NotFound { .. }) => {}
                Err(e) => return Err(object_error(e)),
            }
        }
        Ok(())
    }

    /// The local path of blob `sha`, downloading it from the shared store into
    /// this machine's cache first when needed.
    /// The blob is pinned (not evicted) while the returned value lives.
    pub async fn fetch(&self, sha: &str) -> std::io::Result<Fetched> {
        let pin = self.ledger.pin(sha);
        let dst = self.path(sha);
        if dst.is_file() {
            return Ok(Fetched {
                path: dst,
                _pin: pin,
            });
        }
        let Some(remote) = &self.remote else {
            return Err(std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!("blob {sha} is not stored"),
            ));
        };
        let got = remote
            .store
            .get(&Self::key(remote, sha))
            .await
            .map_err(object_error)?;
        let tmp = self.temp_path("fetch");
        let mut out = tokio::fs::File::create(&tmp).await?;
        let mut stream = got.into_stream();
        let written: std::io::Result<()> = async {
            while let Some(chunk) = stream.next().await {
                out.write_all(&chunk.map_err(object_error)?).await?;
            }
            out.flush().await?;
            out.sync_all().await
        }
        .await;
        if let Err(e) = written {
            let _ = tokio::fs::remove_file(&tmp).await;
            return Err(e);
        }
        let store = self.clone();
        let sha2 = sha.to_string();
        let path = tokio::task::spawn_blocking(move || store.ingest(&tmp, &sha2))
            .await
            .map_err(std::io::Error::other)??;
        if let Ok(m) = tokio::fs::metadata(&path).await {
            self.ledger.copy_stored(sha, m.len());
        }
        Ok(Fetched { path, _pin: pin })
    }

    /// Size of blob `sha` in the shared store, when it is there and not in
    /// this machine's cache (a ranged read can then go to the store directly).
    pub async fn remote_only_len(&self, sha: &str) -> std::io::Result<Option<u64>> {
        let Some(remote) = &self.remote else {
            return Ok(None);
        };
        if self.exists(sha) {
            return Ok(None);
        }
        let meta = remote
            .store
            .head(&Self::key(remote, sha))
            .await
            .map_err(object_error)?;
        Ok(Some(meta.size))
    }

    /// Bytes `start..=end` of blob `sha`, streamed by a ranged GET from the
    /// shared store (no download of the whole object).
    pub async fn remote_range(
        &self,
        sha: &str,
        start: u64,
        end: u64,
    ) -> std::io::Result<futures_util::stream::BoxStream<'static, std::io::Result<bytes::Bytes>>>
    {
        let remote = self
            .remote
            .as_ref()
            .ok_or_else(|| std::io::Error::other("no shared store"))?;
        let opts = object_store::GetOptions {
            range: Some(object_store::GetRange::Bounded(start..end + 1)),
            ..Default::default()
        };
        let got = remote
            .store
            .get_opts(&Self::key(remote, sha), opts)
            .await
            .map_err(object_error)?;
        Ok(got.into_stream().map(|c| c.map_err(object_error)).boxed())
    }

    /// Remove blob `sha` here and from the shared store.
    pub async fn remove_everywhere(&self, sha: &str) -> std::io::Result<()> {
        let store = self.clone();
        let s = sha.to_string();
        tokio::task::spawn_blocking(move || store.remove(&s))
            .await
            .map_err(std::io::Error::other)??;
        if let Some(remote) = &self.remote {
            match remote.store.delete(&Self::key(remote, sha)).await {
                Ok(()) | Err(object_store::Error::NotFound { .. }) => {}
                Err(e) => return Err(object_error(e)),
            }
        }
        Ok(())
    }

    /// Every stored blob with its age in seconds (the shared store when there
    /// is one, else the local folder): input to garbage collection.
    pub async fn list(&self) -> std::io::Result<Vec<(String, u64)>> {
        let now = std::time::SystemTime::now();
        if let Some(remote) = &self.remote {
            let prefix = if remote.prefix.is_empty() {
                ObjectPath::from("blobs")
            } else {
                ObjectPath::from(format!("{}/blobs", remote.prefix))
            };
            let mut out = Vec::new();
            let mut listing = remote.store.list(Some(&prefix));
            while let Some(meta) = listing.next().await {
                let meta = meta.map_err(object_error)?;
                let age = (chrono_like_age(meta.last_modified.timestamp_millis(), now)) / 1000;
                if let Some(name) = meta.location.filename() {
                    out.push((name.to_string(), age));
                }
            }
            return Ok(out);
        }
        let root = self.root.join("blobs");
        tokio::task::spawn_blocking(move || {
            let mut out = Vec::new();
            for d in std::fs::read_dir(&root)?.flatten() {
                for f in std::fs::read_dir(d.path())?.flatten() {
                    let age = f
                        .metadata()
                        .and_then(|m| m.modified())
                        .ok()
                        .and_then(|t| now.duration_since(t).ok())
                        .map(|d| d.as_secs())
                        .unwrap_or(0);
                    out.push((f.file_name().to_string_lossy().into_owned(), age));
                }
            }
            Ok(out)
        })
        .await
        .map_err(std::io::Error::other)?
    }

    /// Open the store, creating its folders and clearing stale temporaries.
    pub fn open(root: &Path) -> std::io::Result<Self> {
        for d in ["blobs", "tmp", "cache", "uploads"] {
            std::fs::create_dir_all(root.join(d))?;
        }
        // Temporaries belong to requests or job attempts that died with the last process.
        if let Ok(entries) = std::fs::read_dir(root.join("tmp")) {
            for e in entries.flatten() {
                let p = e.path();
                let _ = if p.is_dir() {
                    std::fs::remove_dir_all(&p)
                } else {
                    std::fs::remove_file(&p)
                };
            }
        }
        Ok(Self {
            root: root.to_path_buf(),
            remote: None,
            // Measured by `open_capped`, which `open_with` calls: one scan.
            ledger: Arc::new(CacheLedger::empty(root)),
        })
    }

    /// A fresh path under the temporary folder (not created).
    pub fn temp_path(&self, hint: &str) -> PathBuf {
        self.root
            .join("tmp")
            .join(format!("{hint}-{}", uuid::Uuid::new_v4()))
    }

    /// Where the bytes of resumable upload `id` accumulate (kept across restarts).
    pub fn upload_path(&self, id: &str) -> PathBuf {
        self.root.join("uploads").join(id)
    }

    pub fn path(&self, sha: &str) -> PathBuf {
        let prefix = sha.get(0..2).unwrap_or("xx");
        self.root.join("blobs").join(prefix).join(sha)
    }

    pub fn exists(&self, sha: &str) -> bool {
        self.path(sha).is_file()
    }

    /// Move a finished temporary file into the store under its hash.
    pub fn ingest(&self, tmp: &Path, sha: &str) -> std::io::Result<PathBuf> {
        let dst = self.path(sha);
        if dst.is_file() {
            std::fs::remove_file(tmp)?;
            return Ok(dst);
        }
        if let Some(parent) = dst.parent() {
            std::fs::create_dir_all(parent)?;
        }
        std::fs::rename(tmp, &dst)?;
        Ok(dst)
    }

    /// Hash a finished file and move it into the store; returns (sha, bytes).
    pub fn ingest_file(&self, tmp: &Path) -> std::io::Result<(String, u64)> {
        let (sha, bytes) = sha256_file(tmp)?;
        self.ingest(tmp, &sha)?;
        Ok((sha, bytes))
    }

    pub fn remove(&self, sha: &str) -> std::io::Result<()> {
        match std::fs::remove_file(self.path(sha)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e),
            _ => {}
        }
        let cache = self.cache_dir(sha);
        if cache.exists() {
            std::fs::remove_dir_all(cache)?;
        }
        self.ledger.forget(sha);
        Ok(())
    }

    /// Folder for data derived from blob `sha` (its frame index).
    pub fn cache_dir(&self, sha: &str) -> PathBuf {
        self.root.join("cache").join(sha)
    }
}

/// Whether an I/O error means the disk (or the user's quota) is full:
/// ENOSPC/EDQUOT from our own writes, or ffmpeg's account of one (an encoder
/// subprocess reports it in its message).
pub fn disk_full(e: &std::io::Error) -> bool {
    matches!(e.raw_os_error(), Some(libc::ENOSPC) | Some(libc::EDQUOT))
        || e.kind() == std::io::ErrorKind::StorageFull
        || e.to_string().contains("No space left on device")
}

/// Bytes of all files below `dir` (0 when it does not exist).
pub fn dir_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.flatten()
                .map(|e| match e.metadata() {
                    Ok(m) if m.is_dir() => dir_bytes(&e.path()),
                    Ok(m) => m.len(),
                    Err(_) => 0,
                })
                .sum()
        })
        .unwrap_or(0)
}

/// Upload a local file to `key`, streamed in 8 MiB multipart chunks (at most
/// 4 in flight); a failed upload is aborted so no partial object appears.
async fn put_file(store: &dyn ObjectStore, key: &ObjectPath, path: &Path) -> std::io::Result<()> {
    let mut file = tokio::fs::File::open(path).await?;
    let upload = store.put_multipart(key).await.map_err(object_error)?;
    let mut w = WriteMultipart::new_with_chunk_size(upload, 8 << 20);
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = match file.read(&mut buf).await {
            Ok(n) => n,
            Err(e) => {
                let _ = w.abort().await;
                return Err(e);
            }
        };
        if n == 0 {
            break;
        }
        if let Err(e) = w.wait_for_capacity(4).await {
            return Err(object_error(e));
        }
        w.write(&buf[..n]);
    }
    w.finish().await.map_err(object_error)?;
    Ok(())
}

/// Milliseconds between a Unix-epoch timestamp and `now`.
fn chrono_like_age(ms: i64, now: std::time::SystemTime) -> u64 {
    let now_ms = now
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0);
    (now_ms - ms).max(0) as u64
}

/// SHA-256 (hex) and length of a file.
pub fn sha256_file(path: &Path) -> std::io::Result<(String, u64)> {
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut total = 0u64;
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        total += n as u64;
        h.update(&buf[..n]);
    }
    Ok((hex::encode(h.finalize()), total))
}
