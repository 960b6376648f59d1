//! PNG encoding, in one place: [`encode`] for outputs, plots and maps
//! (the `image` crate's default compression), [`encode_fast_into`] where
//! speed matters more than a few bytes (frame archives, frames served over
//! HTTP). Both encode the same pixels.

use std::ops::Deref;

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ImageBuffer, ImageEncoder, Pixel, PixelWithColorType};

use crate::{CoreError, Frame};

fn encode_with(
    frame: &Frame,
    out: &mut Vec<u8>,
    compression: CompressionType,
    filter: FilterType,
) -> Result<(), CoreError> {
    PngEncoder::new_with_quality(out, compression, filter)
        .write_image(
            frame.as_raw(),
            frame.width(),
            frame.height(),
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| CoreError::Io(std::io::Error::other(e.to_string())))
}

/// PNG bytes of an 8-bit image (RGB frames, but also grey maps and RGBA
/// sprites) as the `image` crate writes them by default
/// (`write_to(…, ImageFormat::Png)`, the bytes outputs always had).
pub fn encode<P, C>(image: &ImageBuffer<P, C>) -> Result<Vec<u8>, CoreError>
where
    P: Pixel<Subpixel = u8> + PixelWithColorType,
    C: Deref<Target = [u8]>,
{
    let mut out = std::io::Cursor::new(Vec::new());
    image
        .write_to(&mut out, image::ImageFormat::Png)
        .map_err(|e| CoreError::Io(std::io::Error::other(e.to_string())))?;
    Ok(out.into_inner())
}

/// PNG bytes of an RGB frame with fast compression, appended to `out`: a
/// 1080p frame in tens of milliseconds, not hundreds (the bytes are a little
/// larger; the pixels are the same). The Paeth filter on every row gives the
/// bytes the adaptive choice gives on natural footage at about half its time
/// (a 1080p frame: 15 against 26 ms, 817 kB both; `examples/png_speed.rs`).
pub fn encode_fast_into(frame: &Frame, out: &mut Vec<u8>) -> Result<(), CoreError> {
    encode_with(frame, out, CompressionType::Fast, FilterType::Paeth)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_encodings_decode_to_the_same_pixels_and_default_matches_write_to() {
        let f = Frame::from_fn(37, 21, |x, y| {
            image::Rgb([x as u8 * 7, y as u8 * 11, (x ^ y) as u8])
        });
        let a = encode(&f).unwrap();
        let mut b = Vec::new();
        encode_fast_into(&f, &mut b).unwrap();
        for bytes in [&a, &b] {
            let back = image::load_from_memory(bytes).unwrap().to_rgb8();
            assert_eq!(back, f);
        }
        let mut c = std::io::Cursor::new(Vec::new());
        f.write_to(&mut c, image::ImageFormat::Png).unwrap();
        assert_eq!(a, c.into_inner());
    }
}
