//! Per-frame 16-bit instance-mask PNGs (pixel = [`ObjectTruth::public_id`],
//! 0 = background), streamed into a ZIP archive one frame at a time
//! (`000000.png`, `000001.png`, … by 0-based frame index), so a long 1080p
//! synthesis never holds more than one mask.
//!
//! [`ObjectTruth::public_id`]: super::ObjectTruth::public_id

use std::io::{Seek, Write};

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ImageBuffer, Luma};
use vsynth_core::CoreError;

use super::FrameTruth;
use crate::TrafficError;

/// The instance mask of a frame as a 16-bit grey image (ids above 65535 saturate).
pub fn mask_image(t: &FrameTruth) -> ImageBuffer<Luma<u16>, Vec<u16>> {
    let n = t.width as usize * t.height as usize;
    let mut px: Vec<u16> = t
        .instance_mask
        .iter()
        .take(n)
        .map(|v| (*v).min(65535) as u16)
        .collect();
    px.resize(n, 0);
    // `px` has exactly width × height samples.
    ImageBuffer::from_raw(t.width, t.height, px)
        .unwrap_or_else(|| ImageBuffer::new(t.width, t.height))
}

/// Encode the instance mask of `t` as a 16-bit grey PNG into `out`.
pub fn write_mask_png<W: Write>(t: &FrameTruth, out: W) -> Result<(), TrafficError> {
    let enc = PngEncoder::new_with_quality(out, CompressionType::Fast, FilterType::Sub);
    mask_image(t)
        .write_with_encoder(enc)
        .map_err(|e| io_error(e.to_string()))
}

/// File name of a frame's mask inside the archive.
pub fn mask_file_name(frame: u64) -> String {
    format!("{frame:06}.png")
}

/// Writes one PNG per pushed frame into a ZIP archive.
pub struct MaskZipWriter<W: Write + Seek> {
    zip: zip::ZipWriter<W>,
    frames: u64,
}

impl<W: Write + Seek> MaskZipWriter<W> {
    pub fn new(out: W) -> Self {
        Self {
            zip: zip::ZipWriter::new(out),
            frames: 0,
        }
    }

    /// Append the mask of one frame (PNGs are already deflated: stored as is).
    pub fn push(&mut self, t: &FrameTruth) -> Result<(), TrafficError> {
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored)
            .large_file(false);
        self.zip
            .start_file(mask_file_name(t.frame), opts)
            .map_err(zip_error)?;
        write_mask_png(t, &mut self.zip)?;
        self.frames += 1;
        Ok(())
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Write the central directory and return the underlying writer.
    pub fn finish(self) -> Result<W, TrafficError> {
        self.zip.finish().map_err(zip_error)
    }
}

pub(crate) fn zip_error(e: zip::result::ZipError) -> TrafficError {
    match e {
        zip::result::ZipError::Io(e) => TrafficError::Core(CoreError::Io(e)),
        other => io_error(other.to_string()),
    }
}

fn io_error(m: String) -> TrafficError {
    TrafficError::Core(CoreError::Io(std::io::Error::other(m)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::truth::tests::truth;
    use std::io::Read;

    #[test]
    fn masks_are_streamed_into_a_zip_one_png_per_frame() {
        let mut w = MaskZipWriter::new(std::io::Cursor::new(Vec::new()));
        let mut a = truth();
        w.push(&a).unwrap();
        a.frame = 5;
        a.instance_mask.iter_mut().for_each(|v| *v = 0);
        w.push(&a).unwrap();
        assert_eq!(w.frames(), 2);
        let bytes = w.finish().unwrap().into_inner();
        let mut z = zip::ZipArchive::new(std::io::Cursor::new(bytes)).unwrap();
        assert_eq!(z.len(), 2);
        let mut png = Vec::new();
        z.by_name("000004.png")
            .unwrap()
            .read_to_end(&mut png)
            .unwrap();
        let img = image::load_from_memory(&png).unwrap().into_luma16();
        let ids: u64 = img.pixels().filter(|p| p.0[0] == 3).count() as u64;
        assert_eq!(ids, 30);
        assert!(z.by_name("000005.png").is_ok());
    }
}
