//! Content-addressed blob store on the local file system.
//!
//! Blobs live at `<root>/blobs/<sha[0..2]>/<sha>`; they are written under
//! `<root>/tmp` first and renamed into place, so a crash never leaves a
//! half-written blob visible. Derived data (frame caches, transcodes) lives
//! under `<root>/cache` and can always be rebuilt.

use std::io::Read;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

#[derive(Debug, Clone)]
pub struct BlobStore {
    root: PathBuf,
}

impl BlobStore {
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
        Ok(())
    }

    /// Folder for data derived from blob `sha` (frame caches, conversions).
    pub fn cache_dir(&self, sha: &str) -> PathBuf {
        self.root.join("cache").join(sha)
    }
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
