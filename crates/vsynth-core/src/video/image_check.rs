//! Safe handling of PNG/JPEG frames from untrusted files: the declared size
//! is read from the header and checked before any pixel is decoded, and the
//! decoder runs with matching allocation limits (decompression bombs).

use std::io::{Cursor, Read};

use image::{ImageFormat, ImageReader};

use super::limits::check_size;
use super::MediaLimits;
use crate::{CoreError, Frame};

/// Header prefixes tried in turn: PNG needs 33 bytes, JPEG may put its size
/// after large EXIF/ICC segments.
const PREFIXES: [u64; 3] = [4 << 10, 256 << 10, 4 << 20];

/// Declared `(format, width, height)` of an image, reading only a prefix.
/// `fetch(n)` returns the image's first `n` bytes (fewer at its end).
pub(crate) fn header_dimensions(
    name: &str,
    mut fetch: impl FnMut(u64) -> Result<Vec<u8>, CoreError>,
    limits: &MediaLimits,
) -> Result<(ImageFormat, u32, u32), CoreError> {
    let mut last_err = String::new();
    for &n in &PREFIXES {
        let buf = fetch(n)?;
        let complete = (buf.len() as u64) < n;
        match dimensions_of(&buf) {
            Ok((fmt, w, h)) => {
                check_size(w, h, limits).map_err(|e| name_err(name, e))?;
                return Ok((fmt, w, h));
            }
            Err(e) => last_err = e,
        }
        if complete {
            break;
        }
    }
    Err(CoreError::Corrupt(format!("`{name}`: {last_err}")))
}

/// The first `n` bytes of a fresh reader.
pub(crate) fn prefix(r: impl Read, n: u64) -> Result<Vec<u8>, CoreError> {
    let mut buf = Vec::new();
    r.take(n).read_to_end(&mut buf)?;
    Ok(buf)
}

fn dimensions_of(buf: &[u8]) -> Result<(ImageFormat, u32, u32), String> {
    let reader = ImageReader::new(Cursor::new(buf))
        .with_guessed_format()
        .map_err(|e| e.to_string())?;
    let fmt = match reader.format() {
        Some(f @ (ImageFormat::Png | ImageFormat::Jpeg)) => f,
        _ => return Err("not a PNG or JPEG image".into()),
    };
    let (w, h) = reader.into_dimensions().map_err(|e| e.to_string())?;
    Ok((fmt, w, h))
}

fn name_err(name: &str, e: CoreError) -> CoreError {
    match e {
        CoreError::LimitExceeded { what, limit, got } => CoreError::LimitExceeded {
            what: format!("`{name}` {what}"),
            limit,
            got,
        },
        other => other,
    }
}

/// Hard ceiling on a single image decode's allocations.
const MAX_DECODE_ALLOC: u64 = 4 << 30;

/// Upper bound on the encoded size of a `w`×`h` frame we are willing to
/// buffer: 16-bit RGBA stored uncompressed is 8 bytes per pixel, plus slack.
pub(crate) fn max_encoded_bytes(width: u32, height: u32) -> u64 {
    u64::from(width) * u64::from(height) * 9 + (1 << 20)
}

/// Decode an image already known (from its header) to be `width`×`height`.
pub(crate) fn decode_checked(
    name: &str,
    bytes: &[u8],
    width: u32,
    height: u32,
) -> Result<Frame, CoreError> {
    let mut reader = ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| CoreError::Corrupt(format!("`{name}`: {e}")))?;
    let mut lim = image::Limits::default();
    lim.max_image_width = Some(width);
    lim.max_image_height = Some(height);
    // Room for a 16-bit RGBA decode plus the RGB8 conversion, never more
    // than a hard ceiling whatever the configured size limits.
    lim.max_alloc =
        Some((u64::from(width) * u64::from(height) * 12 + (16 << 20)).min(MAX_DECODE_ALLOC));
    reader.limits(lim);
    let img = reader
        .decode()
        .map_err(|e| CoreError::Corrupt(format!("`{name}`: {e}")))?
        .into_rgb8();
    if img.dimensions() != (width, height) {
        return Err(CoreError::Corrupt(format!(
            "`{name}` decoded to {}x{}, its header says {width}x{height}",
            img.width(),
            img.height()
        )));
    }
    Ok(img)
}

/// Read a whole entry, refusing more than `max` bytes.
pub(crate) fn read_bounded(name: &str, r: impl Read, max: u64) -> Result<Vec<u8>, CoreError> {
    let mut buf = Vec::new();
    r.take(max + 1).read_to_end(&mut buf)?;
    if buf.len() as u64 > max {
        return Err(CoreError::LimitExceeded {
            what: format!("`{name}` encoded size"),
            limit: max,
            got: buf.len() as u64,
        });
    }
    Ok(buf)
}
