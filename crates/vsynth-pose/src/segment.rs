//! Sprite segmentation (thesis §3.4: background subtraction [McIvor 00],
//! chroma keying, or a user mask): the input's foreground as a binary mask,
//! cleaned by a morphological opening and reduced to its largest component.

use crate::PoseError;
use image::{GrayImage, RgbImage};
use vsynth_core::geometry::{connected_components, open, BinaryMask};

/// How to get an input's sprite.
#[derive(Debug, Clone)]
pub enum SpriteSource {
    /// A clean background plate of the same size: foreground = pixels whose
    /// largest channel difference exceeds `threshold` (0–255).
    Plate { plate: RgbImage, threshold: f32 },
    /// Chroma key: foreground = pixels farther than `tolerance` (Euclidean RGB) from `key`.
    Chroma { key: [u8; 3], tolerance: f32 },
    /// A mask of the same size: foreground = values above 127.
    Mask(GrayImage),
}

/// The foreground mask of input `input` (its index, used in errors).
pub fn segment(
    input: usize,
    image: &RgbImage,
    source: &SpriteSource,
) -> Result<BinaryMask, PoseError> {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let size_err = |field: &'static str, got: (u32, u32)| PoseError::InputMismatch {
        input,
        field,
        expected: format!("{w}x{h} (the image size)"),
        got: format!("{}x{}", got.0, got.1),
    };
    let (raw, method) = match source {
        SpriteSource::Plate { plate, threshold } => {
            if plate.dimensions() != image.dimensions() {
                return Err(size_err("plate", plate.dimensions()));
            }
            let m = BinaryMask::from_fn(w, h, |x, y| {
                let (a, b) = (
                    image.get_pixel(x as u32, y as u32),
                    plate.get_pixel(x as u32, y as u32),
                );
                (0..3)
                    .map(|i| (a[i] as f32 - b[i] as f32).abs())
                    .fold(0.0, f32::max)
                    > *threshold
            });
            (open(&m, 1), "background plate")
        }
        SpriteSource::Chroma { key, tolerance } => {
            let m = BinaryMask::from_fn(w, h, |x, y| {
                let a = image.get_pixel(x as u32, y as u32);
                let d2: f32 = (0..3).map(|i| (a[i] as f32 - key[i] as f32).powi(2)).sum();
                d2.sqrt() > *tolerance
            });
            (open(&m, 1), "chroma key")
        }
        SpriteSource::Mask(mask) => {
            if mask.dimensions() != image.dimensions() {
                return Err(size_err("mask", mask.dimensions()));
            }
            (
                BinaryMask::from_fn(w, h, |x, y| mask.get_pixel(x as u32, y as u32)[0] > 127),
                "mask",
            )
        }
    };
    let (labels, comps) = connected_components(&raw, true);
    let Some(big) = comps.iter().max_by_key(|c| c.area) else {
        return Err(PoseError::EmptySprite { input, method });
    };
    let keep = big.label;
    Ok(BinaryMask {
        width: w,
        height: h,
        data: labels.iter().map(|&l| l == keep).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use vsynth_scenes::wardrobe;

    #[test]
    fn plate_subtraction_recovers_the_true_silhouette() {
        let s = wardrobe::scene(100, 120, 2);
        let shot = &s.inputs[0];
        let src = SpriteSource::Plate {
            plate: s.background.clone(),
            threshold: 20.0,
        };
        let m = segment(0, &shot.image, &src).unwrap();
        let truth = shot.mask.pixels().filter(|p| p[0] > 127).count();
        let agree = m
            .data
            .iter()
            .zip(shot.mask.pixels())
            .filter(|(a, p)| **a == (p[0] > 127))
            .count();
        let wrong = m.data.len() - agree;
        assert!(wrong * 10 < truth, "{wrong} wrong of {truth}");
    }

    #[test]
    fn a_mask_of_another_size_and_an_empty_sprite_name_the_input() {
        let img = RgbImage::new(10, 8);
        let e = segment(3, &img, &SpriteSource::Mask(GrayImage::new(9, 8))).unwrap_err();
        assert!(matches!(
            e,
            PoseError::InputMismatch {
                input: 3,
                field: "mask",
                ..
            }
        ));
        let e = segment(1, &img, &SpriteSource::Mask(GrayImage::new(10, 8))).unwrap_err();
        assert!(matches!(e, PoseError::EmptySprite { input: 1, .. }));
    }
}
