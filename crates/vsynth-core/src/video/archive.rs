//! ZIP and TAR archives of numbered PNG/JPEG frames.
//!
//! Frames are the regular-file entries with a `.png`, `.jpg` or `.jpeg`
//! name, in natural order of their full entry name; directories, dotfiles
//! and `__MACOSX` metadata are skipped. Any entry name that is absolute or
//! climbs with `..` makes the archive [`CoreError::Corrupt`] (we never
//! extract, but such an archive is hostile). Every frame's declared size is
//! read from its header at open time and checked against the limits and
//! against the first frame before any pixels are decoded; a ZIP entry whose
//! declared uncompressed size exceeds what such a frame can need
//! (a decompression bomb) is refused at open.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use super::image_check::{
    decode_checked, header_dimensions, max_encoded_bytes, prefix, read_bounded,
};
use super::limits::check_frames;
use super::natural::natural_cmp;
use super::{FrameSource, MediaLimits, VideoInfo};
use crate::{CoreError, Frame};

/// Frame rate reported for image sequences, which carry none.
const SEQUENCE_FPS: f64 = 25.0;

/// Where an entry's bytes live.
#[derive(Debug, Clone, Copy)]
enum Locator {
    /// Index in the ZIP central directory.
    Zip(usize),
    /// Data offset and length in the TAR file.
    Tar { offset: u64, size: u64 },
}

#[derive(Debug, Clone)]
struct Entry {
    name: String,
    loc: Locator,
    dims: (u32, u32),
}

enum Backing {
    Zip(Box<zip::ZipArchive<BufReader<File>>>),
    Tar(File),
}

/// Random access over the frames of an archive.
pub(crate) struct ArchiveSource {
    backing: Backing,
    entries: Vec<Entry>,
    info: VideoInfo,
}

impl ArchiveSource {
    pub(crate) fn open_zip(path: &Path, limits: &MediaLimits) -> Result<Self, CoreError> {
        let mut zip = zip::ZipArchive::new(BufReader::new(File::open(path)?)).map_err(zip_err)?;
        let mut entries = Vec::new();
        for i in 0..zip.len() {
            let (name, is_dir, declared) = {
                let f = zip.by_index_raw(i).map_err(zip_err)?;
                (f.name().to_owned(), f.is_dir(), f.size())
            };
            check_name(&name)?;
            if is_dir || !is_frame_name(&name) {
                continue;
            }
            check_frames(entries.len() as u64 + 1, limits)?;
            // Each attempt re-opens the entry and inflates only the prefix asked for.
            let (_, w, h) = header_dimensions(
                &name,
                |n| prefix(zip.by_index(i).map_err(zip_err)?, n),
                limits,
            )?;
            // A decompression bomb declares its inflated size in the central
            // directory: refuse it now rather than when a frame is read (which
            // stops at the same bound whatever the directory claims).
            let max = max_encoded_bytes(w, h);
            if declared > max {
                return Err(CoreError::LimitExceeded {
                    what: format!("`{name}` uncompressed size for a {w}x{h} frame"),
                    limit: max,
                    got: declared,
                });
            }
            entries.push(Entry {
                name,
                loc: Locator::Zip(i),
                dims: (w, h),
            });
        }
        Self::finish(Backing::Zip(Box::new(zip)), entries, "zip")
    }

    pub(crate) fn open_tar(path: &Path, limits: &MediaLimits) -> Result<Self, CoreError> {
        let mut ar = tar::Archive::new(File::open(path)?);
        let mut entries = Vec::new();
        for e in ar.entries_with_seek().map_err(tar_err)? {
            let mut e = e.map_err(tar_err)?;
            let name = String::from_utf8_lossy(&e.path_bytes()).into_owned();
            check_name(&name)?;
            let kind = e.header().entry_type();
            if !(kind.is_file() || kind == tar::EntryType::Continuous) || !is_frame_name(&name) {
                continue;
            }
            check_frames(entries.len() as u64 + 1, limits)?;
            let (offset, size) = (e.raw_file_position(), e.size());
            // The entry streams once: keep its prefix and let every probe read from it.
            let mut head = Vec::new();
            let (_, w, h) = header_dimensions(
                &name,
                |n| {
                    // The entry streams once: grow one buffer as longer prefixes are asked for.
                    let have = head.len() as u64;
                    if have < n {
                        e.by_ref().take(n - have).read_to_end(&mut head)?;
                    }
                    Ok(head[..head.len().min(n as usize)].to_vec())
                },
                limits,
            )?;
            entries.push(Entry {
                name,
                loc: Locator::Tar { offset, size },
                dims: (w, h),
            });
        }
        Self::finish(Backing::Tar(File::open(path)?), entries, "tar")
    }

    fn finish(
        backing: Backing,
        mut entries: Vec<Entry>,
        container: &str,
    ) -> Result<Self, CoreError> {
        entries.sort_by(|a, b| natural_cmp(&a.name, &b.name));
        let first = entries.first().ok_or(CoreError::NoFrames)?;
        let (w, h) = first.dims;
        if let Some(bad) = entries.iter().find(|e| e.dims != (w, h)) {
            return Err(CoreError::Corrupt(format!(
                "frame `{}` is {}x{} but `{}` is {w}x{h}: all frames must share one size",
                bad.name, bad.dims.0, bad.dims.1, first.name
            )));
        }
        Ok(Self {
            backing,
            info: VideoInfo {
                width: w,
                height: h,
                frame_count: entries.len() as u64,
                fps: SEQUENCE_FPS,
                container: container.into(),
                codec: None,
            },
            entries,
        })
    }
}

impl FrameSource for ArchiveSource {
    fn info(&self) -> &VideoInfo {
        &self.info
    }

    fn frame(&mut self, index: u64) -> Result<Frame, CoreError> {
        let entry = usize::try_from(index)
            .ok()
            .and_then(|i| self.entries.get(i))
            .ok_or(CoreError::FrameOutOfRange {
                index,
                count: self.info.frame_count,
            })?;
        let (w, h) = entry.dims;
        let max = max_encoded_bytes(w, h);
        let bytes = match (&mut self.backing, entry.loc) {
            (Backing::Zip(zip), Locator::Zip(i)) => {
                read_bounded(&entry.name, zip.by_index(i).map_err(zip_err)?, max)?
            }
            (Backing::Tar(file), Locator::Tar { offset, size }) => {
                file.seek(SeekFrom::Start(offset))?;
                let bytes = read_bounded(&entry.name, file.by_ref().take(size), max)?;
                if (bytes.len() as u64) < size {
                    return Err(CoreError::Corrupt(format!("`{}` is truncated", entry.name)));
                }
                bytes
            }
            _ => return Err(CoreError::Corrupt("archive index mismatch".into())),
        };
        decode_checked(&entry.name, &bytes, w, h)
    }
}

/// Reject absolute and parent-climbing entry names.
fn check_name(name: &str) -> Result<(), CoreError> {
    let bytes = name.as_bytes();
    let absolute = name.starts_with('/')
        || name.starts_with('\\')
        || (bytes.len() >= 2 && bytes[1] == b':' && bytes[0].is_ascii_alphabetic());
    if absolute || name.split(['/', '\\']).any(|c| c == "..") || name.contains('\0') {
        return Err(CoreError::Corrupt(format!(
            "archive entry `{name}` has an unsafe path (absolute or `..`)"
        )));
    }
    Ok(())
}

/// True for image entries that are frames (not metadata or hidden files).
fn is_frame_name(name: &str) -> bool {
    let hidden = name
        .split(['/', '\\'])
        .any(|c| c.starts_with('.') || c == "__MACOSX");
    let lower = name.to_ascii_lowercase();
    !hidden && (lower.ends_with(".png") || lower.ends_with(".jpg") || lower.ends_with(".jpeg"))
}

fn zip_err(e: zip::result::ZipError) -> CoreError {
    match e {
        zip::result::ZipError::Io(e) => CoreError::Io(e),
        zip::result::ZipError::UnsupportedArchive(m) => {
            CoreError::Unsupported(format!("zip archive: {m}"))
        }
        other => CoreError::Corrupt(format!("zip archive: {other}")),
    }
}

fn tar_err(e: std::io::Error) -> CoreError {
    CoreError::Corrupt(format!("tar archive: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_zip_entry_inflating_far_beyond_its_frame_size_is_refused_at_open() {
        // A valid 4x4 PNG followed by 64 MiB of zeros (~64 KB deflated):
        // before, probing accepted it and every frame read inflated it.
        let mut png = Vec::new();
        image::RgbImage::new(4, 4)
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bomb.zip");
        let mut z = zip::ZipWriter::new(File::create(&path).unwrap());
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated);
        z.start_file("000.png", opts).unwrap();
        std::io::Write::write_all(&mut z, &png).unwrap();
        let zeros = vec![0u8; 1 << 20];
        for _ in 0..64 {
            std::io::Write::write_all(&mut z, &zeros).unwrap();
        }
        z.finish().unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() < 1 << 20);
        let e = ArchiveSource::open_zip(&path, &MediaLimits::default())
            .err()
            .expect("refused");
        assert!(matches!(e, CoreError::LimitExceeded { .. }), "{e}");
    }

    #[test]
    fn unsafe_entry_names_are_rejected_and_metadata_is_not_a_frame() {
        for bad in [
            "../x.png",
            "a/../../x.png",
            "/etc/x.png",
            "C:\\x.png",
            "a\\..\\x.png",
        ] {
            assert!(
                matches!(check_name(bad), Err(CoreError::Corrupt(_))),
                "{bad}"
            );
        }
        check_name("frames/001.png").unwrap();
        check_name("a..b.png").unwrap();
        assert!(is_frame_name("frames/001.PNG"));
        assert!(is_frame_name("x.jpeg"));
        assert!(!is_frame_name("__MACOSX/._001.png"));
        assert!(!is_frame_name(".hidden/001.png"));
        assert!(!is_frame_name("readme.txt"));
    }
}
