//! Writer for a ZIP of `000000.png`, `000001.png`, ... frames.
//!
//! PNG data is already deflated, so entries are stored (no second
//! compression pass); PNGs use fast compression with adaptive filtering.

use std::io::Write;
use std::path::{Path, PathBuf};

use zip::write::SimpleFileOptions;

use super::y4m_write::temp_beside;
use super::FrameSink;
use crate::{CoreError, Frame};

pub(crate) struct ZipPngWriter {
    zip: zip::ZipWriter<std::io::BufWriter<tempfile::NamedTempFile>>,
    path: PathBuf,
    width: u32,
    height: u32,
    count: u64,
    png: Vec<u8>,
}

impl ZipPngWriter {
    pub(crate) fn create(path: &Path, width: u32, height: u32) -> Result<Self, CoreError> {
        let tmp = temp_beside(path)?;
        Ok(Self {
            zip: zip::ZipWriter::new(std::io::BufWriter::with_capacity(1 << 20, tmp)),
            path: path.to_path_buf(),
            width,
            height,
            count: 0,
            png: Vec::new(),
        })
    }
}

fn zip_io(e: zip::result::ZipError) -> CoreError {
    match e {
        zip::result::ZipError::Io(e) => CoreError::Io(e),
        other => CoreError::Io(std::io::Error::other(other.to_string())),
    }
}

impl FrameSink for ZipPngWriter {
    fn push(&mut self, frame: &Frame) -> Result<(), CoreError> {
        if frame.dimensions() != (self.width, self.height) {
            return Err(CoreError::invalid(
                "frame",
                format!("{}x{}", self.width, self.height),
                format!("{}x{}", frame.width(), frame.height()),
            ));
        }
        self.png.clear();
        crate::png::encode_fast_into(frame, &mut self.png)?;
        let opts = SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored)
            .large_file(self.png.len() as u64 >= u32::MAX as u64);
        self.zip
            .start_file(format!("{:06}.png", self.count), opts)
            .map_err(zip_io)?;
        self.zip.write_all(&self.png)?;
        self.count += 1;
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<(), CoreError> {
        let buf = self.zip.finish().map_err(zip_io)?;
        let tmp = buf
            .into_inner()
            .map_err(|e| CoreError::Io(e.into_error()))?;
        tmp.as_file().sync_data()?;
        tmp.persist(&self.path)
            .map_err(|e| CoreError::Io(e.error))?;
        Ok(())
    }
}
